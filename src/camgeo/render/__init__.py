"""Rendering: meshes (``mesh.py``), exact per-pixel ray casting through any camera (``raster.py``).
Lives here: ``Mesh`` and its builders, ``render_mesh``/``render_scene``, ``overlay``, textures, I/O.
Not here: camera models (``camgeo.camera``), image sampling and warps (``camgeo.imaging``).
"""

from camgeo.render._overlay import overlay
from camgeo.render.io import load_mesh, mesh_from_trimesh, mesh_to_trimesh
from camgeo.render.mesh import DEFAULT_COLOR, Mesh, box, plane, sphere, textured_board
from camgeo.render.raster import Rendering, render_mesh, render_scene
from camgeo.render.rays import PixelRays, pixel_rays
from camgeo.render.textures import checkerboard_texture, random_texture

__all__ = [
    "DEFAULT_COLOR",
    "Mesh",
    "PixelRays",
    "Rendering",
    "box",
    "checkerboard_texture",
    "load_mesh",
    "mesh_from_trimesh",
    "mesh_to_trimesh",
    "overlay",
    "pixel_rays",
    "plane",
    "random_texture",
    "render_mesh",
    "render_scene",
    "sphere",
    "textured_board",
]

"""Loading meshes with their colors and textures (OBJ, PLY, glTF/GLB, ...) through trimesh.

trimesh is an optional extra (``pip install "camgeo[mesh]"``): it is imported
only when a function here is called, and its absence raises an ImportError
that says how to install it. Vertices come as the file stores them (glTF
files are y-up, OpenGL axes); convert them with
:func:`camgeo.conventions.convert_mesh` where they follow another convention.
Texture coordinates follow trimesh's (OBJ's) convention, which is the one of
:class:`~camgeo.render.Mesh`: trimesh flips glTF's on loading.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from camgeo.render.mesh import Mesh

__all__ = ["load_mesh", "mesh_from_trimesh", "mesh_to_trimesh"]

INSTALL_HINT = 'loading meshes needs trimesh: pip install "camgeo[mesh]" (or pip install trimesh)'


def _trimesh():
    try:
        # trimesh is optional (camgeo[mesh])
        import trimesh
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return trimesh


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Read a triangle mesh file (OBJ, PLY, STL, OFF, glTF, GLB, ...) with its colors.

    Parameters
    ----------
    path : str or os.PathLike
        The file; a file of several meshes (a glTF scene) is merged into one
        mesh in the scene's frame, which keeps vertex or face colors but not
        several textures (trimesh bakes those into colors per vertex).

    Returns
    -------
    Mesh
        With the file's texture and texture coordinates, or its vertex or face
        colors (uint8 RGBA becomes RGB on the scale [0, 1]; alpha is dropped),
        or the material's main color, else :data:`~camgeo.render.mesh.DEFAULT_COLOR`.

    Raises
    ------
    ImportError
        If trimesh is not installed (with the command that installs it).
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file holds no triangles, or a malformed mesh (naming the file).
    """
    trimesh = _trimesh()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"no mesh file at {path}")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many kinds for a malformed file
        raise ValueError(f"{path}: cannot be read as a mesh ({error})") from error
    try:
        return mesh_from_trimesh(loaded)
    except (ValueError, TypeError) as error:
        raise ValueError(f"{path}: {error}") from error


def mesh_from_trimesh(mesh: Any) -> Mesh:
    """A :class:`~camgeo.render.Mesh` from a ``trimesh.Trimesh``, colors and texture included.

    Examples
    --------
    >>> import trimesh
    >>> mesh = mesh_from_trimesh(trimesh.creation.box())
    >>> mesh.num_faces, mesh.color_source
    (12, 'constant')
    """
    trimesh = _trimesh()
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh; got {type(mesh).__name__}")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if faces.size == 0:
        raise ValueError("the mesh holds no triangles (faces must have F >= 1; got F=0)")
    visual = mesh.visual
    kind = getattr(visual, "kind", None)
    if kind == "texture":
        uv = getattr(visual, "uv", None)
        material = getattr(visual, "material", None)
        image = _material_image(material)
        if uv is not None and image is not None:
            return Mesh(vertices, faces, uv=np.asarray(uv, dtype=np.float64), texture=image)
        color = _material_color(material)
        return Mesh(vertices, faces, color=color)
    if kind == "vertex":
        colors = np.asarray(visual.vertex_colors)[:, :3]
        return Mesh(vertices, faces, vertex_colors=colors)
    if kind == "face":
        colors = np.asarray(visual.face_colors)[:, :3]
        return Mesh(vertices, faces, face_colors=colors)
    return Mesh(vertices, faces)


def _material_image(material: Any) -> np.ndarray | None:
    if material is None:
        return None
    image = getattr(material, "image", None)
    if image is None:
        image = getattr(material, "baseColorTexture", None)
    if image is None:
        return None
    array = np.asarray(image.convert("RGB") if hasattr(image, "convert") else image)
    return np.ascontiguousarray(array[..., :3] if array.ndim == 3 else array)


def _material_color(material: Any) -> np.ndarray | None:
    for name in ("main_color", "baseColorFactor", "diffuse"):
        value = getattr(material, name, None)
        if value is not None:
            color = np.asarray(value)
            if color.dtype.kind == "f" and color.max() <= 1.0:
                return color[:3]
            return color[:3].astype(np.uint8)
    return None


def mesh_to_trimesh(mesh: Mesh) -> Any:
    """The ``trimesh.Trimesh`` of a :class:`~camgeo.render.Mesh` (to export it, or ray-cast it).

    Vertex and face colors become uint8 RGBA; a texture becomes trimesh's
    ``TextureVisuals`` with a PIL image (3-channel uint8 textures only).

    Examples
    --------
    >>> from camgeo.render import box
    >>> mesh_to_trimesh(box(2.0)).extents.tolist()
    [2.0, 2.0, 2.0]
    """
    trimesh = _trimesh()
    if not isinstance(mesh, Mesh):
        raise TypeError(f"mesh must be a Mesh; got {type(mesh).__name__}")

    def rgba(colors):
        colors = np.clip(np.rint(np.asarray(colors) * 255.0), 0, 255).astype(np.uint8)
        if colors.shape[-1] == 1:
            colors = np.repeat(colors, 3, axis=-1)
        if colors.shape[-1] == 3:
            alpha = np.full(colors.shape[:-1] + (1,), 255, np.uint8)
            colors = np.concatenate([colors, alpha], axis=-1)
        return colors

    result = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy(), process=False)
    source = mesh.color_source
    if source == "vertex":
        result.visual = trimesh.visual.ColorVisuals(result, vertex_colors=rgba(mesh.vertex_colors))
    elif source == "face":
        result.visual = trimesh.visual.ColorVisuals(result, face_colors=rgba(mesh.face_colors))
    elif source == "texture":
        # Pillow (a matplotlib dependency) loads only to read a texture file
        from PIL import Image

        texture = mesh.texture
        if texture.dtype != np.uint8 or texture.shape[2] != 3:
            raise ValueError(
                "mesh_to_trimesh exports uint8 RGB textures only; "
                f"got {texture.dtype} with {texture.shape[2]} channels"
            )
        material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(texture))
        result.visual = trimesh.visual.TextureVisuals(uv=mesh.uv.copy(), material=material)
    else:
        result.visual = trimesh.visual.ColorVisuals(
            result, face_colors=np.tile(rgba(mesh.color), (mesh.num_faces, 1))
        )
    return result

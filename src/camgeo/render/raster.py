"""Rendering triangle meshes through any central camera model, with exact per-pixel depth.

:func:`render_scene` (several meshes, each with its pose) and :func:`render_mesh` (one)
return a :class:`Rendering`: colors, z-depth, distance along the ray, mask, mesh and
triangle ids and barycentric weights. Every pixel casts its exact ray (the model's
``unproject`` of the pixel centre) and meets the nearest triangle by the Plucker form
of the signed volumes, so distorted and fisheye lenses render exactly.

See docs/render.md, "The ray caster" (why ray casting, the exact test, tiles and cones).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import check_choice
from camgeo.camera.camera import Camera
from camgeo.imaging.sampling import sample_image
from camgeo.lie.se3 import Pose
from camgeo.render import _reference
from camgeo.render._layout import CONE_COLUMNS, TRI_COLUMNS
from camgeo.render.mesh import Mesh, color_scale, pose_arrays
from camgeo.render.rays import PixelRays, check_camera, pixel_rays

__all__ = ["Rendering", "render_mesh", "render_scene", "METHODS", "SHADINGS"]

METHODS = ("tiled", "brute_force")
SHADINGS = ("none", "headlight")

#: Texture dtypes the compiled shading reads as they are (others go through float64).
_TEXTURE_DTYPES = (
    np.dtype(np.uint8),
    np.dtype(np.uint16),
    np.dtype(np.float32),
    np.dtype(np.float64),
)

#: Headlight shading: color * (AMBIENT + (1 - AMBIENT) |cos|), the angle between ray and face.
AMBIENT = 0.25


@dataclass(frozen=True, repr=False, eq=False)
class Rendering:
    """What :func:`render_scene` sees at each pixel centre of the camera.

    Arrays are NumPy, ``(H, W, ...)`` with rows from the top (the camera's
    ``image_size`` is ``(W, H)``); pixel ``[v, u]`` is the ray through the
    pixel centre ``(u, v)``.

    Attributes
    ----------
    color : ndarray, shape (H, W, C), float64
        Colors on the scale [0, 1] (the meshes' colors; the background where
        ``mask`` is False).
    depth : ndarray, shape (H, W), float64
        z-depth: the z coordinate of the hit in the camera frame (OpenCV axes,
        z forward), in the unit of the meshes; 0 where ``mask`` is False. For a
        fisheye ray past 90 degrees from the axis the hit lies behind the
        camera plane and ``depth`` is negative or zero: use ``distance``.
    distance : ndarray, shape (H, W), float64
        The range: distance from the camera centre to the hit along the
        pixel's ray (``depth = distance * ray_z``); 0 where ``mask`` is False.
    mask : ndarray of bool, shape (H, W)
        True where the pixel's ray hits a triangle.
    mesh_id : ndarray of int32, shape (H, W)
        Which object of the scene (index into ``objects``) was hit; -1 where none.
    triangle_id : ndarray of int32, shape (H, W)
        Which triangle of that mesh (index into its ``faces``); -1 where none.
    barycentric : ndarray, shape (H, W, 3), float64
        Weights of the triangle's vertices at the hit (sum 1); 0 where none.
    num_degenerate : int
        Zero-area triangles that were skipped (see ``Mesh.degenerate``).
    rays : PixelRays
        The camera's pixel rays (for :attr:`points_cam`).
    """

    color: np.ndarray
    depth: np.ndarray
    distance: np.ndarray
    mask: np.ndarray
    mesh_id: np.ndarray
    triangle_id: np.ndarray
    barycentric: np.ndarray
    num_degenerate: int
    rays: PixelRays

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.rays.image_size

    @property
    def points_cam(self) -> np.ndarray:
        """The hit points (H, W, 3) in the camera frame, ``distance * ray``; 0 where no hit."""
        return self.distance[..., None] * self.rays.rays_cam

    def to_uint8(self) -> np.ndarray:
        """``color`` as a uint8 image (H, W, C): ``round(255 color)``, clipped to [0, 255]."""
        return np.clip(np.rint(self.color * 255.0), 0, 255).astype(np.uint8)

    def __repr__(self) -> str:
        width, height = self.image_size
        return (
            f"Rendering(image_size=({width}, {height}), channels={self.color.shape[2]}, "
            f"covered={int(self.mask.sum())}, num_degenerate={self.num_degenerate})"
        )


def _objects(objects: Any) -> list[tuple[Mesh, Pose | None, str]]:
    """(mesh, world_from_object, name of the pose for errors) for each object."""
    if isinstance(objects, Mesh) or not isinstance(objects, Sequence) or isinstance(objects, str):
        raise TypeError(
            "objects must be a sequence of Mesh or (Mesh, world_from_object) pairs; "
            f"got {type(objects).__name__}"
        )
    if len(objects) == 0:
        raise ValueError("objects must hold at least one mesh; got 0")
    result = []
    for index, item in enumerate(objects):
        if isinstance(item, Mesh):
            result.append((item, None, f"objects[{index}]"))
            continue
        if (
            isinstance(item, Sequence)
            and len(item) == 2
            and isinstance(item[0], Mesh)
            and (item[1] is None or isinstance(item[1], Pose))
        ):
            result.append((item[0], item[1], f"objects[{index}] world_from_object"))
            continue
        raise TypeError(
            f"objects[{index}] must be a Mesh or a (Mesh, world_from_object Pose) pair; "
            f"got {type(item).__name__}"
        )
    return result


def _background(background: Any, channels: int, size: tuple[int, int]) -> np.ndarray:
    """The background as (H, W, C) float64 on the scale [0, 1]."""
    width, height = size
    array = np.asarray(
        _backend.to_numpy(background) if _backend.is_torch(background) else background
    )
    if array.dtype == bool or array.dtype.kind not in "iuf":
        raise TypeError(f"background must be a number, a color or an image; got {array.dtype}")
    values = array.astype(np.float64) * color_scale(array.dtype)
    if not np.isfinite(values).all():
        raise ValueError("background must be finite; got NaN or infinite values")
    if values.ndim == 0 or (values.ndim == 1 and values.shape[0] == channels):
        return np.broadcast_to(values, (height, width, channels))
    if values.ndim == 2 and values.shape == (height, width):
        return np.broadcast_to(values[..., None], (height, width, channels))
    if values.ndim == 3 and values.shape[:2] == (height, width) and values.shape[2] == channels:
        return values
    raise ValueError(
        f"background must be a number, a color (C,) or an image (H, W) or (H, W, C) with "
        f"(H, W, C) = ({height}, {width}, {channels}); got shape {tuple(array.shape)}"
    )


def _texture_colors(mesh: Mesh, uv: np.ndarray) -> np.ndarray:
    """Bilinear texture samples (N, C) on the scale [0, 1] at texture coordinates (N, 2)."""
    texture = mesh.texture
    height, width = texture.shape[:2]
    pixels = np.empty_like(uv)
    pixels[:, 0] = uv[:, 0] * width - 0.5
    pixels[:, 1] = (1.0 - uv[:, 1]) * height - 0.5
    values = sample_image(
        texture, pixels, padding="edge", output_dtype="float64", exact=True, check_finite=False
    )
    values = np.asarray(values, dtype=np.float64).reshape(uv.shape[0], -1)
    return values * mesh.texture_scale


def _mesh_colors(mesh: Mesh, local: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Colors (N, C) of the hits on triangles ``local`` (N,) with barycentric ``weights`` (N, 3)."""
    source = mesh.color_source
    if source == "constant":
        return np.broadcast_to(mesh.color, (local.shape[0], mesh.color.shape[0]))
    if source == "face":
        return mesh.face_colors[local]
    corners = mesh.faces[local]
    if source == "vertex":
        values = mesh.vertex_colors
    else:
        values = mesh.uv
    mixed = (
        weights[:, 0, None] * values[corners[:, 0]]
        + weights[:, 1, None] * values[corners[:, 1]]
        + weights[:, 2, None] * values[corners[:, 2]]
    )
    return mixed if source == "vertex" else _texture_colors(mesh, mixed)


def render_scene(
    camera: Camera,
    objects: Sequence[Mesh | tuple[Mesh, Pose | None]],
    *,
    background: Any = 0.0,
    cull_backfaces: bool = False,
    shading: str = "none",
    rays: PixelRays | None = None,
    method: str = "tiled",
) -> Rendering:
    """Render several meshes, each at its own pose, into one camera, z-buffered.

    Parameters
    ----------
    camera : Camera
        One camera of any model with an ``image_size``, placed by its
        ``cam_from_world`` (computed in float64 NumPy; not differentiable).
    objects : sequence of Mesh or (Mesh, Pose) pairs
        The meshes and their ``world_from_object`` poses (None: identity).
    background : float, array_like (C,), or image (H, W) / (H, W, C)
        What pixels without a hit show: a gray level, a color or an image of
        the camera's size, floats on the scale [0, 1] or uint8 (divided by 255).
    cull_backfaces : bool
        Skip triangles whose back faces the camera (winding: ``Mesh``).
    shading : {"none", "headlight"}
        ``"none"``: the meshes' colors as they are; ``"headlight"``: a light
        at the camera, ``0.25 + 0.75 |cos|`` of the ray-normal angle.
    rays : PixelRays, optional
        ``pixel_rays(camera)``, given to skip even the cache look-up.
    method : {"tiled", "brute_force"}
        The compiled tile-and-cone search, or the NumPy reference (same answers).

    Returns
    -------
    Rendering
        Color, z-depth, distance along the ray, mask, mesh and triangle ids,
        barycentric weights, the number of degenerate triangles skipped.

    Raises
    ------
    TypeError
        If ``camera`` is not a Camera or an object is not a Mesh (or pair).
    ValueError
        For a batched camera or one without an image size, no objects, a
        non-finite pose, meshes with different channel counts, a background of
        the wrong shape, or an unknown option.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> from camgeo.render import box, plane
    >>> camera = create_camera(fx=40.0, image_size=(32, 24),
    ...                        cam_from_world=Pose(np.eye(3), [0.0, 0.0, 4.0]))
    >>> wall = (plane(8.0, 6.0, color=(0.0, 0.0, 1.0)), Pose(np.eye(3), [0.0, 0.0, 2.0]))
    >>> rendering = render_scene(camera, [box(1.0), wall], background=1.0)
    >>> rendering
    Rendering(image_size=(32, 24), channels=3, covered=768, num_degenerate=0)
    >>> float(rendering.depth[12, 16]), float(rendering.depth[0, 0])  # the box's front, the wall
    (3.5, 6.0)

    See docs/render.md, "render_scene".
    """
    check_camera(camera)
    check_choice("shading", shading, SHADINGS)
    check_choice("method", method, METHODS)
    items = _objects(objects)
    if rays is None:
        rays = pixel_rays(camera)
    elif not isinstance(rays, PixelRays):
        raise TypeError(f"rays must be PixelRays (from pixel_rays); got {type(rays).__name__}")
    elif rays.image_size != camera.image_size:
        raise ValueError(
            f"rays must be for the camera's image_size {camera.image_size}; got {rays.image_size}"
        )
    channels = {mesh.num_channels for mesh, _, _ in items}
    if len(channels) > 1:
        raise ValueError(
            f"objects must have the same number of color channels; got {sorted(channels)}"
        )
    num_channels = channels.pop()
    back = _background(background, num_channels, camera.image_size)
    cam_rotation, cam_translation = pose_arrays("camera.cam_from_world", camera.cam_from_world)

    vertices, faces, skip = [], [], []
    face_starts, vertex_start = [0], 0
    for mesh, world_from_object, name in items:
        rotation, translation = cam_rotation, cam_translation
        if world_from_object is not None:
            object_rotation, object_translation = pose_arrays(name, world_from_object)
            rotation = cam_rotation @ object_rotation
            translation = cam_rotation @ object_translation + cam_translation
        vertices.append(mesh.vertices @ rotation.T + translation)
        faces.append(mesh.faces + vertex_start)
        skip.append(mesh.degenerate)
        vertex_start += mesh.num_vertices
        face_starts.append(face_starts[-1] + mesh.num_faces)
    vertices_cam = np.ascontiguousarray(np.concatenate(vertices))
    all_faces = np.ascontiguousarray(np.concatenate(faces))
    all_skip = np.ascontiguousarray(np.concatenate(skip))

    starts = np.asarray(face_starts, dtype=np.int64)
    meshes = [mesh for mesh, _, _ in items]
    trace = _render_tiled if method == "tiled" else _render_reference
    result = trace(
        rays,
        vertices_cam,
        all_faces,
        all_skip,
        bool(cull_backfaces),
        starts,
        meshes,
        back,
        shading == "headlight",
    )
    return Rendering(**result, num_degenerate=int(all_skip.sum()), rays=rays)


def _render_tiled(rays, vertices_cam, faces, skip, cull, starts, meshes, back, headlight):
    """The compiled path: set-up, binning, tracing, then per-pixel outputs and colors."""
    kernels = _compiled.core("render")
    num_faces = faces.shape[0]
    tri = np.empty((num_faces, TRI_COLUMNS))
    cone = np.empty((num_faces, CONE_COLUMNS))
    status = np.empty(num_faces, np.int8)
    kernels.setup_triangles(vertices_cam, faces, skip, cull, tri, cone, status)
    offsets, candidates = kernels.bin_triangles(
        cone, status, rays._nodes, rays._level_offsets, rays._level_dims, rays._tiles.shape[0]
    )
    width, height = rays.image_size
    distance = np.empty((height, width))
    depth = np.empty((height, width))
    mesh_id = np.empty((height, width), np.int32)
    triangle_id = np.empty((height, width), np.int32)
    weights = np.empty((height, width, 3))
    light = np.empty((height, width) if headlight else (1, 1))
    owner = np.repeat(np.arange(len(meshes), dtype=np.int64), np.diff(starts))
    kernels.trace_tiles(
        rays._tiles,
        offsets,
        candidates,
        tri,
        owner,
        starts,
        rays._grid[0],
        headlight,
        AMBIENT,
        distance,
        depth,
        mesh_id,
        triangle_id,
        weights,
        light,
    )
    color = np.array(back, dtype=np.float64, order="C")
    for index, mesh in enumerate(meshes):
        source = mesh.color_source
        if source == "vertex":
            colors = np.ascontiguousarray(mesh.vertex_colors, dtype=np.float64)
            kernels.shade_vertex(mesh_id, triangle_id, weights, index, mesh.faces, colors, color)
        elif source == "face":
            colors = np.ascontiguousarray(mesh.face_colors, dtype=np.float64)
            kernels.shade_face(mesh_id, triangle_id, index, colors, color)
        elif source == "texture":
            texture = mesh.texture
            if texture.dtype not in _TEXTURE_DTYPES:  # exact: every such value is a float64
                texture = np.ascontiguousarray(texture, dtype=np.float64)
            kernels.shade_texture(
                mesh_id,
                triangle_id,
                weights,
                index,
                mesh.faces,
                mesh.uv,
                texture,
                mesh.texture_scale,
                color,
            )
        else:
            color[mesh_id == index] = mesh.color
    if headlight:
        color *= light[..., None]
    return dict(
        color=color,
        depth=depth,
        distance=distance,
        mask=mesh_id >= 0,
        mesh_id=mesh_id,
        triangle_id=triangle_id,
        barycentric=weights,
    )


def _render_reference(rays, vertices_cam, faces, skip, cull, starts, meshes, back, headlight):
    """The NumPy reference: every triangle against every ray, colors through ``sample_image``."""
    rays_cam = rays.rays_cam
    width, height = rays.image_size
    flat_t, flat_f, flat_w = _reference.trace(
        rays_cam.reshape(-1, 3), vertices_cam, faces, skip, cull
    )
    triangle = flat_f.reshape(height, width)
    weights = flat_w.reshape(height, width, 3)
    mask = triangle >= 0
    distance = np.where(mask, flat_t.reshape(height, width), 0.0)
    depth = distance * rays_cam[..., 2]
    mesh_id = np.where(mask, np.searchsorted(starts, triangle, side="right") - 1, -1)
    triangle_id = np.where(mask, triangle - starts[np.maximum(mesh_id, 0)], -1)
    mesh_id, triangle_id = mesh_id.astype(np.int32), triangle_id.astype(np.int32)
    color = np.array(back, dtype=np.float64)
    hit_rows, hit_cols = np.nonzero(mask)
    hit_mesh = mesh_id[hit_rows, hit_cols]
    for index, mesh in enumerate(meshes):
        select = hit_mesh == index
        if not select.any():
            continue
        rows, cols = hit_rows[select], hit_cols[select]
        values = _mesh_colors(mesh, triangle_id[rows, cols], weights[rows, cols])
        if headlight:
            light = _headlight(vertices_cam, faces, triangle[rows, cols], rays_cam[rows, cols])
            values = values * light[:, None]
        color[rows, cols] = values
    return dict(
        color=color,
        depth=depth,
        distance=distance,
        mask=mask,
        mesh_id=mesh_id,
        triangle_id=triangle_id,
        barycentric=weights,
    )


def _headlight(vertices_cam, faces, triangles, ray) -> np.ndarray:
    """``AMBIENT + (1 - AMBIENT) |cos|`` of the angle between each hit's ray and its triangle."""
    corners = vertices_cam[faces[triangles]]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    cosine = np.abs(np.einsum("nk,nk->n", normal, ray))
    return AMBIENT + (1.0 - AMBIENT) * cosine


def render_mesh(
    camera: Camera,
    mesh: Mesh,
    world_from_object: Pose | None = None,
    *,
    background: Any = 0.0,
    cull_backfaces: bool = False,
    shading: str = "none",
    rays: PixelRays | None = None,
    method: str = "tiled",
) -> Rendering:
    """Render one mesh at the pose ``world_from_object`` into ``camera``.

    The same as ``render_scene(camera, [(mesh, world_from_object)], ...)``;
    see :func:`render_scene` for every argument and the result. The camera
    carries its own pose (``camera.cam_from_world``); ``world_from_object``
    None means the mesh's vertices are world coordinates.

    Raises
    ------
    TypeError
        If ``mesh`` is not a Mesh or ``world_from_object`` not a Pose.
    ValueError
        If ``world_from_object`` has NaN or infinite values (and as
        :func:`render_scene`).

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> from camgeo.camera import Camera
    >>> from camgeo.render import sphere
    >>> camera = Camera.from_fov(fov_deg=90.0, image_size=(40, 30))
    >>> rendering = render_mesh(camera, sphere(1.0), Pose(np.eye(3), [0.0, 0.0, 3.0]))
    >>> bool(rendering.mask[15, 20]), round(float(rendering.distance[15, 20]), 3)
    (True, 2.0)
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"mesh must be a Mesh; got {type(mesh).__name__}")
    if world_from_object is not None and not isinstance(world_from_object, Pose):
        raise TypeError(f"world_from_object must be a Pose; got {type(world_from_object).__name__}")
    if world_from_object is not None:
        pose_arrays("world_from_object", world_from_object)
    return render_scene(
        camera,
        [(mesh, world_from_object)],
        background=background,
        cull_backfaces=cull_backfaces,
        shading=shading,
        rays=rays,
        method=method,
    )

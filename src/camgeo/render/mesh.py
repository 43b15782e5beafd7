"""Triangle meshes with colors or a texture, and builders: planes, boxes, spheres, a textured board.

A :class:`Mesh` holds vertices (V, 3) in its object frame, triangles (F, 3) as vertex
indices, and one source of color (per vertex, per face, a texture, or one color), as
floats in ``[0, 1]`` with 1 to 4 channels. The front of ``(v0, v1, v2)`` is the side of
``(v1 - v0) x (v2 - v0)`` (counter-clockwise, as in OpenGL). Texture coordinates follow
trimesh and OBJ: ``(0, 0)`` is the bottom-left corner of the texture.

See docs/render.md, "Meshes".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import (
    as_float_arrays,
    check_finite_pose,
    check_positive,
    shape_error,
)
from camgeo.conventions import check_faces
from camgeo.lie.se3 import Pose
from camgeo.render.textures import random_texture

__all__ = [
    "DEFAULT_COLOR",
    "Mesh",
    "plane",
    "box",
    "sphere",
    "textured_board",
]

#: The color of a mesh that was given none (RGB, a light gray).
DEFAULT_COLOR = (0.7, 0.7, 0.7)

#: A triangle is degenerate when |(v1 - v0) x (v2 - v0)|, twice its area, is at most this
#: fraction of its longest edge squared: the sine of its smallest angle is below ~1e-12
#: (collinear vertices, rounded, leave a cross product of a few 1e-16 of the edges squared).
DEGENERATE_RATIO = 1e-12

#: The colors of the six faces of :func:`box` (+x, -x, +y, -y, +z, -z), RGB.
BOX_COLORS = (
    (0.85, 0.25, 0.2),
    (0.2, 0.7, 0.75),
    (0.3, 0.75, 0.3),
    (0.75, 0.3, 0.75),
    (0.25, 0.35, 0.85),
    (0.85, 0.75, 0.25),
)


def color_scale(dtype: np.dtype) -> float:
    """What values of ``dtype`` are multiplied by to reach the scale [0, 1]."""
    if dtype == np.uint8:
        return 1.0 / 255.0
    if dtype == np.uint16:
        return 1.0 / 65535.0
    return 1.0


def _colors(name: str, value: Any, rows: str | None) -> np.ndarray:
    """Colors (rows, C) or (C,) as float64 on the scale [0, 1]."""
    array = np.asarray(_backend.to_numpy(value) if _backend.is_torch(value) else value)
    if array.dtype == bool or array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a real-valued array; got dtype {array.dtype}")
    scale = color_scale(array.dtype)
    spec = f"({rows}, C)" if rows else "(C,)"
    _, (colors,), sizes = as_float_arrays({name: (array, spec)}, xp=_backend.numpy_xp)
    channels = colors.shape[-1]
    if not 1 <= channels <= 4:
        raise ValueError(f"{name} must have 1 to 4 channels (C); got C={channels}")
    return colors * scale if scale != 1.0 else colors


def _check_faces(faces: Any, num_vertices: int) -> np.ndarray:
    array = np.asarray(_backend.to_numpy(faces) if _backend.is_torch(faces) else faces)
    if array.shape == (0, 3):  # of any dtype: say what is wrong with it first
        raise ValueError("faces must have F >= 1 (the mesh is empty); got F=0")
    return np.ascontiguousarray(check_faces(array, num_vertices), dtype=np.int64)


def _check_texture(texture: Any) -> np.ndarray:
    array = np.asarray(_backend.to_numpy(texture) if _backend.is_torch(texture) else texture)
    if array.dtype == bool or array.dtype.kind not in "iuf":
        raise TypeError(f"texture must be a real-valued image; got dtype {array.dtype}")
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3 or not 1 <= array.shape[2] <= 4 or 0 in array.shape:
        raise shape_error(
            "texture", "(H, W) or (H, W, C) with C in 1..4 and H, W >= 1", np.asarray(texture)
        )
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        count = int((~np.isfinite(array)).sum())
        raise ValueError(f"texture must be finite; got {count} NaN or infinite values")
    return np.ascontiguousarray(array)


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Which triangles have (almost) zero area, shape (F,) bool (see ``DEGENERATE_RATIO``)."""
    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    e1, e2, e3 = v1 - v0, v2 - v0, v2 - v1
    twice_area = np.linalg.norm(np.cross(e1, e2), axis=-1)
    longest = np.max(
        np.stack([np.einsum("fk,fk->f", e, e) for e in (e1, e2, e3)], axis=-1), axis=-1
    )
    return twice_area <= DEGENERATE_RATIO * longest


class Mesh:
    """A triangle mesh in its object frame, with one source of color.

    Parameters
    ----------
    vertices : array_like, shape (V, 3)
        Vertex positions in the object frame; any length unit. Must be finite.
    faces : array_like of int, shape (F, 3)
        Vertex indices of each triangle, in ``[0, V)``; ``F >= 1``.
    vertex_colors : array_like, shape (V, C), optional
        A color per vertex, interpolated across each triangle with the
        barycentric coordinates of the rendered point. C in 1..4; uint8 values
        are divided by 255, uint16 by 65535, floats kept.
    face_colors : array_like, shape (F, C), optional
        One color per triangle instead.
    uv : array_like, shape (V, 2), optional
        Texture coordinates per vertex (origin at the bottom-left corner of
        the texture, v up, as OBJ and trimesh; see docs/render.md, "Meshes").
    texture : ndarray, shape (H, W) or (H, W, C), optional
        The texture image (rows from the top), uint8, uint16 or float; needs ``uv``.
    color : array_like, shape (C,), optional
        One color for the whole mesh. Without any color source the mesh is
        :data:`DEFAULT_COLOR`.

    Raises
    ------
    ValueError
        For an empty mesh (V or F = 0), a face index outside ``[0, V)``, NaN or
        infinite vertices, a texture without ``uv``, mismatched sizes (``uv``
        with another V), more than one color source, or a wrong shape.
    TypeError
        For faces that are not integers, or colors that are not numbers.

    Notes
    -----
    Degenerate triangles (zero area; see :data:`DEGENERATE_RATIO`) are kept
    in the mesh but never rendered; :attr:`degenerate` marks them and the
    renderer reports how many it skipped.

    Examples
    --------
    >>> import numpy as np
    >>> mesh = Mesh([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], [[0, 1, 2], [0, 1, 3]],
    ...             vertex_colors=np.eye(4)[:, :3])
    >>> mesh
    Mesh(V=4, F=2, colors=vertex (C=3), degenerate=1)
    >>> Mesh([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])
    Traceback (most recent call last):
    ...
    ValueError: faces must index vertices in [0, 2] (V=3); got index 3
    """

    __slots__ = (
        "_vertices",
        "_faces",
        "_vertex_colors",
        "_face_colors",
        "_uv",
        "_texture",
        "_texture_scale",
        "_color",
        "_degenerate",
    )

    def __init__(
        self,
        vertices: Any,
        faces: Any,
        *,
        vertex_colors: Any = None,
        face_colors: Any = None,
        uv: Any = None,
        texture: Any = None,
        color: Any = None,
    ):
        args = {"vertices": (vertices, "(V, 3)")}
        if uv is not None:
            args["uv"] = (uv, "(V, 2)")
        _, arrays, sizes = as_float_arrays(args, xp=_backend.numpy_xp)
        self._vertices = np.ascontiguousarray(arrays[0], dtype=np.float64)
        self._uv = np.ascontiguousarray(arrays[1], dtype=np.float64) if uv is not None else None
        num_vertices = sizes["V"]
        self._faces = _check_faces(faces, num_vertices)
        sources = [
            name
            for name, value in (
                ("vertex_colors", vertex_colors),
                ("face_colors", face_colors),
                ("texture", texture),
                ("color", color),
            )
            if value is not None
        ]
        if len(sources) > 1:
            raise ValueError(
                f"a mesh takes one color source (vertex_colors, face_colors, texture or color); "
                f"got {' and '.join(sources)}"
            )
        self._vertex_colors = self._face_colors = self._texture = self._color = None
        self._texture_scale = 1.0
        if vertex_colors is not None:
            colors = _colors("vertex_colors", vertex_colors, "V")
            if colors.shape[0] != num_vertices:
                raise ValueError(
                    f"vertex_colors has V={colors.shape[0]} but vertices has V={num_vertices}"
                )
            self._vertex_colors = np.ascontiguousarray(colors)
        elif face_colors is not None:
            colors = _colors("face_colors", face_colors, "F")
            if colors.shape[0] != self._faces.shape[0]:
                raise ValueError(
                    f"face_colors has F={colors.shape[0]} but faces has F={self._faces.shape[0]}"
                )
            self._face_colors = np.ascontiguousarray(colors)
        elif texture is not None:
            if uv is None:
                raise ValueError(
                    "texture needs uv (texture coordinates per vertex, shape (V, 2)); got uv=None"
                )
            self._texture = _check_texture(texture)
            self._texture_scale = color_scale(self._texture.dtype)
        else:
            self._color = _colors("color", DEFAULT_COLOR if color is None else color, None)
        self._degenerate = degenerate_faces(self._vertices, self._faces)

    # Properties ---------------------------------------------------------------------

    @property
    def vertices(self) -> np.ndarray:
        """Vertex positions (V, 3), float64, object frame."""
        return self._vertices

    @property
    def faces(self) -> np.ndarray:
        """Triangles (F, 3), int64 vertex indices."""
        return self._faces

    @property
    def vertex_colors(self) -> np.ndarray | None:
        """Colors per vertex (V, C) on the scale [0, 1], or None."""
        return self._vertex_colors

    @property
    def face_colors(self) -> np.ndarray | None:
        """Colors per triangle (F, C) on the scale [0, 1], or None."""
        return self._face_colors

    @property
    def uv(self) -> np.ndarray | None:
        """Texture coordinates (V, 2) (origin bottom-left, v up), or None."""
        return self._uv

    @property
    def texture(self) -> np.ndarray | None:
        """The texture image (H, W, C) in its own dtype, or None."""
        return self._texture

    @property
    def texture_scale(self) -> float:
        """What texture values are multiplied by to reach the scale [0, 1] (1/255 for uint8)."""
        return self._texture_scale

    @property
    def color(self) -> np.ndarray | None:
        """The one color (C,) of a mesh without per-vertex, per-face or texture colors."""
        return self._color

    @property
    def color_source(self) -> str:
        """``"vertex"``, ``"face"``, ``"texture"`` or ``"constant"``."""
        if self._vertex_colors is not None:
            return "vertex"
        if self._face_colors is not None:
            return "face"
        if self._texture is not None:
            return "texture"
        return "constant"

    @property
    def num_vertices(self) -> int:
        return int(self._vertices.shape[0])

    @property
    def num_faces(self) -> int:
        return int(self._faces.shape[0])

    @property
    def num_channels(self) -> int:
        """C, the number of color channels."""
        for colors in (self._vertex_colors, self._face_colors, self._texture, self._color):
            if colors is not None:
                return int(colors.shape[-1])
        raise AssertionError("unreachable: a mesh always has a color source")  # pragma: no cover

    @property
    def degenerate(self) -> np.ndarray:
        """Which triangles have zero area, shape (F,) bool (never rendered)."""
        return self._degenerate

    @property
    def num_degenerate(self) -> int:
        return int(self._degenerate.sum())

    def __repr__(self) -> str:
        return (
            f"Mesh(V={self.num_vertices}, F={self.num_faces}, colors={self.color_source} "
            f"(C={self.num_channels}), degenerate={self.num_degenerate})"
        )

    def _replace(self, vertices: np.ndarray) -> Mesh:
        mesh = object.__new__(Mesh)
        for name in Mesh.__slots__:
            setattr(mesh, name, getattr(self, name))
        mesh._vertices = vertices
        mesh._degenerate = degenerate_faces(vertices, self._faces)
        return mesh

    def transformed(self, b_from_object: Pose) -> Mesh:
        """The same mesh with its vertices mapped by a pose: ``vertices_b = b_from_object @ v``.

        Examples
        --------
        >>> import numpy as np
        >>> moved = plane(2.0, 1.0).transformed(Pose(np.eye(3), [0.0, 0.0, 5.0]))
        >>> moved.vertices[:, 2]
        array([5., 5., 5., 5.])
        """
        rotation, translation = pose_arrays("b_from_object", b_from_object)
        return self._replace(np.ascontiguousarray(self._vertices @ rotation.T + translation))

    @classmethod
    def concatenate(cls, meshes: list[Mesh]) -> Mesh:
        """One mesh of several with per-vertex or per-face colors (textures cannot be merged).

        Every mesh becomes per-face colors when their sources differ; all must
        have the same number of channels.
        """
        meshes = list(meshes)
        if not meshes or not all(isinstance(mesh, Mesh) for mesh in meshes):
            raise TypeError("meshes must be a non-empty list of Mesh")
        if any(mesh.texture is not None for mesh in meshes):
            raise ValueError("meshes with a texture cannot be concatenated; render them together")
        channels = {mesh.num_channels for mesh in meshes}
        if len(channels) > 1:
            raise ValueError(
                f"meshes must have the same number of channels; got {sorted(channels)}"
            )
        offsets = np.cumsum([0] + [mesh.num_vertices for mesh in meshes])
        vertices = np.concatenate([mesh.vertices for mesh in meshes])
        faces = np.concatenate(
            [mesh.faces + start for mesh, start in zip(meshes, offsets[:-1], strict=True)]
        )
        if all(mesh.color_source == "vertex" for mesh in meshes):
            colors = np.concatenate([mesh.vertex_colors for mesh in meshes])
            return cls(vertices, faces, vertex_colors=colors)
        colors = np.concatenate([mesh.face_color_array() for mesh in meshes])
        return cls(vertices, faces, face_colors=colors)

    def face_color_array(self) -> np.ndarray:
        """A color per triangle (F, C): face colors, the mean of vertex colors, or the color."""
        if self._face_colors is not None:
            return self._face_colors
        if self._vertex_colors is not None:
            return self._vertex_colors[self._faces].mean(axis=1)
        if self._color is not None:
            return np.broadcast_to(self._color, (self.num_faces, self._color.shape[0])).copy()
        raise ValueError("a textured mesh has no color per face")


def pose_arrays(name: str, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) float64 NumPy of one Pose, checked finite; ValueError naming it."""
    if not isinstance(pose, Pose):
        raise TypeError(f"{name} must be a Pose; got {type(pose).__name__}")
    if pose.shape != ():
        raise ValueError(f"{name} must be one pose (batch shape ()); got batch shape {pose.shape}")
    check_finite_pose(name, pose)
    rotation = np.asarray(_backend.to_numpy(pose.rotation), dtype=np.float64)
    translation = np.asarray(_backend.to_numpy(pose.translation), dtype=np.float64)
    return rotation, translation


# Builders -------------------------------------------------------------------------------


def _segments(name: str, value: Any) -> tuple[int, int]:
    pair = (value, value) if isinstance(value, int) else tuple(value)
    if len(pair) != 2 or not all(isinstance(n, int) and not isinstance(n, bool) for n in pair):
        raise TypeError(f"{name} must be an int or a pair of ints; got {value!r}")
    if min(pair) < 1:
        raise ValueError(f"{name} must be >= 1; got {value!r}")
    return pair


def plane(
    width: float = 1.0,
    height: float = 1.0,
    *,
    segments: int | tuple[int, int] = 1,
    texture: Any = None,
    color: Any = None,
) -> Mesh:
    """A rectangle in the plane z = 0, centred at the origin, facing -z.

    Parameters
    ----------
    width, height : float
        Its extent along x and y (any length unit), > 0.
    segments : int or (int, int)
        Cells along x and y (each cell two triangles).
    texture : ndarray, shape (H, W) or (H, W, C), optional
        Stretched over the rectangle: texture columns along +x, rows along +y,
        so a camera on the -z side looking along +z with its y axis along +y
        (an OpenCV camera in front of a calibration board) sees it upright and
        unmirrored. The texture pixel ``(x, y)`` lies at
        ``(-width / 2 + (x + 0.5) width / W, -height / 2 + (y + 0.5) height / H, 0)``.
    color : array_like, shape (C,), optional
        One color instead of a texture.

    Returns
    -------
    Mesh
        ``(sx + 1) (sy + 1)`` vertices, ``2 sx sy`` triangles with normals -z.

    Examples
    --------
    >>> mesh = plane(4.0, 3.0, segments=(2, 1))
    >>> mesh.num_vertices, mesh.num_faces, mesh.vertices[[0, -1]].tolist()
    (6, 4, [[-2.0, -1.5, 0.0], [2.0, 1.5, 0.0]])
    """
    width = check_positive("width", width)
    height = check_positive("height", height)
    sx, sy = _segments("segments", segments)
    xs = np.linspace(-width / 2, width / 2, sx + 1)
    ys = np.linspace(-height / 2, height / 2, sy + 1)
    x, y = np.meshgrid(xs, ys)
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=-1)
    uv = np.stack([(x.ravel() + width / 2) / width, 1.0 - (y.ravel() + height / 2) / height], -1)
    i, j = np.meshgrid(np.arange(sx), np.arange(sy))
    p00 = (j * (sx + 1) + i).ravel()
    p10, p01, p11 = p00 + 1, p00 + sx + 1, p00 + sx + 2
    # (p00, p11, p10) and (p00, p01, p11): (v1 - v0) x (v2 - v0) points to -z.
    faces = np.concatenate([np.stack([p00, p11, p10], -1), np.stack([p00, p01, p11], -1)])
    if texture is not None:
        return Mesh(vertices, faces, uv=uv, texture=texture)
    return Mesh(vertices, faces, uv=uv, color=color)


def box(
    size: float | tuple[float, float, float] = 1.0,
    *,
    face_colors: Any = None,
    texture: Any = None,
) -> Mesh:
    """An axis-aligned box centred at the origin, normals pointing out.

    Parameters
    ----------
    size : float or (float, float, float)
        Edge lengths along x, y and z (one number: a cube), > 0.
    face_colors : array_like, shape (6, C), optional
        A color per side, in the order +x, -x, +y, -y, +z, -z. Default
        :data:`BOX_COLORS` (six distinct colors) unless a texture is given.
    texture : ndarray, shape (H, W) or (H, W, C), optional
        An atlas of 3 x 2 cells: side k (order above) shows cell
        ``(k % 3, k // 3)`` (column, row), so one random texture gives six
        different sides.

    Returns
    -------
    Mesh
        24 vertices (four per side, so that sides keep their own colors and
        texture coordinates), 12 triangles.

    Examples
    --------
    >>> mesh = box((2.0, 1.0, 0.5))
    >>> mesh.num_faces, mesh.vertices.min(axis=0).tolist(), mesh.vertices.max(axis=0).tolist()
    (12, [-1.0, -0.5, -0.25], [1.0, 0.5, 0.25])
    """
    sizes = (size,) * 3 if isinstance(size, int | float) else tuple(size)
    if len(sizes) != 3:
        raise ValueError(f"size must be a number or three numbers; got {size!r}")
    half = np.array([check_positive("size", s) for s in sizes]) / 2
    vertices, uv, faces = [], [], []
    # (axis, sign): the two tangent axes (b, c) with b x c = sign * axis, so that the
    # corners (-,-), (+,-), (+,+), (-,+) in (b, c) wind counter-clockwise seen from outside.
    tangents = {0: (1, 2), 1: (2, 0), 2: (0, 1)}
    inset = 0.0
    if texture is not None:
        tex = _check_texture(texture)
        # Keep bilinear samples half a texel inside each cell of the atlas.
        inset = 0.5 / min(tex.shape[0] / 2, tex.shape[1] / 3)
    for side, (axis, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))):
        b, c = tangents[axis]
        if sign < 0:
            b, c = c, b
        base = len(vertices)
        col, row = side % 3, side // 3
        for sb, sc in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            point = np.zeros(3)
            point[axis] = sign * half[axis]
            point[b] = sb * half[b]
            point[c] = sc * half[c]
            vertices.append(point)
            fu = (sb + 1) / 2 * (1 - 2 * inset * 3) + inset * 3
            fv = (sc + 1) / 2 * (1 - 2 * inset * 2) + inset * 2
            uv.append(((col + fu) / 3, 1.0 - (row + 1 - fv) / 2))
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    vertices, uv, faces = np.array(vertices), np.array(uv), np.array(faces)
    if texture is not None:
        return Mesh(vertices, faces, uv=uv, texture=texture)
    colors = np.asarray(BOX_COLORS if face_colors is None else face_colors)
    if colors.ndim != 2 or colors.shape[0] != 6:
        raise shape_error("face_colors", "(6, C)", colors)
    return Mesh(vertices, faces, uv=uv, face_colors=np.repeat(colors, 2, axis=0))


def sphere(
    radius: float = 1.0,
    *,
    segments: tuple[int, int] = (32, 16),
    texture: Any = None,
    color: Any = None,
) -> Mesh:
    """A UV sphere centred at the origin: poles on the y axis, normals pointing out.

    Parameters
    ----------
    radius : float
        > 0; every vertex lies on the sphere (the triangles inside it).
    segments : (int, int)
        ``(longitudes, latitudes)``: the number of slices around the y axis
        (>= 3) and of bands from pole to pole (>= 2); ``2 n_lon (n_lat - 1)``
        triangles (a fan of one triangle per slice at each pole: none is degenerate).
    texture : ndarray, optional
        An equirectangular texture: u = longitude / 2 pi (from +x towards +z),
        v = 1 at the north pole (-y, "up" in OpenCV's axes), 0 at the south pole.
    color : array_like, shape (C,), optional

    Examples
    --------
    >>> mesh = sphere(2.0, segments=(8, 4))
    >>> mesh.num_faces, bool(np.allclose(np.linalg.norm(mesh.vertices, axis=1), 2.0))
    (48, True)
    """
    radius = check_positive("radius", radius)
    n_lon, n_lat = _segments("segments", segments)
    if n_lon < 3 or n_lat < 2:
        raise ValueError(f"segments must be at least (3, 2); got {segments!r}")
    polar = np.pi * np.arange(1, n_lat) / n_lat  # rings between the poles
    azimuth = 2 * np.pi * np.arange(n_lon + 1) / n_lon  # the seam column twice (for uv)
    p, a = np.meshgrid(polar, azimuth, indexing="ij")
    ring = np.stack([np.sin(p) * np.cos(a), -np.cos(p), np.sin(p) * np.sin(a)], -1)
    ring_uv = np.stack([a / (2 * np.pi), 1.0 - p / np.pi], -1)
    centres = 2 * np.pi * (np.arange(n_lon) + 0.5) / n_lon
    north = np.tile([0.0, -1.0, 0.0], (n_lon, 1))
    south = np.tile([0.0, 1.0, 0.0], (n_lon, 1))
    vertices = radius * np.concatenate([ring.reshape(-1, 3), north, south])
    uv = np.concatenate(
        [
            ring_uv.reshape(-1, 2),
            np.stack([centres / (2 * np.pi), np.ones(n_lon)], -1),
            np.stack([centres / (2 * np.pi), np.zeros(n_lon)], -1),
        ]
    )
    stride = n_lon + 1
    north_start = (n_lat - 1) * stride
    south_start = north_start + n_lon
    j = np.arange(n_lon)
    # Seen from outside above the north (-y) pole, growing azimuth (from x towards z) turns
    # counter-clockwise, so (pole, j, j + 1) and the quads below wind counter-clockwise
    # seen from outside: the normals point out.
    faces = [np.stack([north_start + j, j, j + 1], -1)]
    for k in range(n_lat - 2):
        top, bottom = k * stride + j, (k + 1) * stride + j
        faces.append(np.stack([top, bottom + 1, top + 1], -1))
        faces.append(np.stack([top, bottom, bottom + 1], -1))
    last = (n_lat - 2) * stride + j
    faces.append(np.stack([last, south_start + j, last + 1], -1))
    faces = np.concatenate(faces)
    if texture is not None:
        return Mesh(vertices, faces, uv=uv, texture=texture)
    return Mesh(vertices, faces, uv=uv, color=color)


def textured_board(
    width: float = 1.0,
    height: float = 0.75,
    *,
    texture: Any = None,
    rng: Any = None,
    texture_size: tuple[int, int] = (640, 480),
) -> Mesh:
    """A flat board (:func:`plane`) with a texture rich in corners and blobs, for matching.

    Parameters
    ----------
    width, height : float
        The board's extent along x and y, > 0 (z = 0, facing -z).
    texture : ndarray, optional
        Its image; default :func:`~camgeo.render.textures.random_texture` of
        ``texture_size`` ``(width, height)`` drawn from ``rng``.
    rng : numpy.random.Generator, int or None
        The randomness of the default texture.

    Examples
    --------
    >>> board = textured_board(rng=0, texture_size=(64, 48))
    >>> board.texture.shape, board.texture.dtype.name
    ((48, 64, 3), 'uint8')
    """
    if texture is None:
        texture = random_texture(texture_size, rng=rng)
    return plane(width, height, texture=texture)

"""Axis, pose, mesh and pixel conventions, and the explicit converters between them.

camgeo's own: the OpenCV camera frame (+x right, +y down, +z forward); pixels ``(u, v)``
with ``(0, 0)`` the centre of the top-left pixel; poses named ``b_from_a``. Other
software uses other axes and pixel origins, and nothing converts silently: name the
conventions (:class:`Convention`, :data:`OPENCV`, :data:`OPENGL`, :data:`UNITY`,
:data:`ROS_BODY`, ...) and call a converter (:func:`basis_change`, :func:`convert_points`,
:func:`convert_pose`, :func:`convert_mesh`, :func:`pixels_from_colmap`, ...). Quaternion
order and Euler angles are converted in :mod:`camgeo.lie.so3`.

See docs/conventions.md, "The conventions module", and the rest of that page.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import array_api_compat
import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_choice, check_positive, shape_error
from camgeo.lie.se3 import Pose
from camgeo.lie.so3 import rotation_matrix_tolerance

__all__ = [
    "Convention",
    "convention",
    "CONVENTIONS",
    "DIRECTIONS",
    "OPENCV",
    "COLMAP",
    "ROS_OPTICAL",
    "OPENGL",
    "BLENDER_CAMERA",
    "PYRENDER",
    "ARKIT",
    "UNITY",
    "ROS_BODY",
    "PYTORCH3D",
    "basis_change",
    "opengl_from_opencv",
    "opencv_from_opengl",
    "convert_points",
    "convert_pose",
    "convert_mesh",
    "pixels_from_colmap",
    "colmap_from_pixels",
    "pixels_from_opengl_window",
    "opengl_window_from_pixels",
    "pixels_from_opengl_ndc",
    "opengl_ndc_from_pixels",
]

#: The words an axis may point to, as unit vectors in camgeo's camera frame
#: (OpenCV: x right, y down, z forward). For a world or body frame read them
#: as seen by someone standing in it and looking forward.
DIRECTIONS: Mapping[str, tuple[int, int, int]] = MappingProxyType(
    {
        "right": (1, 0, 0),
        "left": (-1, 0, 0),
        "down": (0, 1, 0),
        "up": (0, -1, 0),
        "forward": (0, 0, 1),
        "backward": (0, 0, -1),
    }
)


@dataclass(frozen=True, repr=False)
class Convention:
    """A named axis convention: where its +x, +y and +z point, in words.

    Parameters
    ----------
    name : str
        Lower-case name, e.g. ``"opencv"``.
    axes : tuple of 3 str
        The directions of the convention's +x, +y, +z, each one of
        ``right, left, up, down, forward, backward`` (:data:`DIRECTIONS`),
        e.g. ``("right", "down", "forward")`` for OpenCV.
    handedness : {"right", "left"}, optional
        Checked against ``axes`` (a typo in either is caught); derived from
        ``axes`` when omitted.
    description : str
        Who uses it and where it differs from camgeo's frame.

    Raises
    ------
    ValueError
        If an axis word is unknown, two axes share a line, or ``handedness``
        contradicts ``axes``.

    Notes
    -----
    The change of basis to camgeo's OpenCV frame follows from ``axes``: the
    columns of ``opencv_from_this`` are the direction vectors of the axes,
    so it is a signed permutation matrix, a rotation (det +1) for a
    right-handed convention and a reflection (det -1) for a left-handed one.
    See :func:`basis_change`.

    Examples
    --------
    >>> from camgeo.conventions import Convention, basis_change, OPENCV
    >>> ned = Convention("ned_body", ("forward", "right", "down"), "right", "aircraft body")
    >>> basis_change(OPENCV, ned)
    array([[0., 1., 0.],
           [0., 0., 1.],
           [1., 0., 0.]])
    """

    name: str
    axes: tuple[str, str, str]
    handedness: str | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"name must be a non-empty str; got {self.name!r}")
        axes = tuple(self.axes)
        if len(axes) != 3:
            raise ValueError(f"axes must name 3 directions (for +x, +y, +z); got {axes!r}")
        for word in axes:
            check_choice("axes", word, tuple(DIRECTIONS))
        matrix = np.array([DIRECTIONS[word] for word in axes], dtype=np.float64).T
        det = round(float(np.linalg.det(matrix)))
        if det == 0:
            raise ValueError(f"axes must point along three different lines; got {axes!r}")
        derived = "right" if det > 0 else "left"
        if self.handedness is not None:
            check_choice("handedness", self.handedness, ("right", "left"))
            if self.handedness != derived:
                raise ValueError(
                    f"handedness={self.handedness!r} contradicts axes={axes!r}, "
                    f"which form a {derived}-handed frame"
                )
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "handedness", derived)
        matrix.setflags(write=False)
        object.__setattr__(self, "_opencv_from_this", matrix)

    @property
    def is_right_handed(self) -> bool:
        """True for a right-handed convention (OpenCV, OpenGL, ROS), False for Unity."""
        return self.handedness == "right"

    def __repr__(self) -> str:
        axes = ", ".join(f"{axis}={word}" for axis, word in zip("xyz", self.axes, strict=True))
        return f"Convention({self.name!r}: {axes}, {self.handedness}-handed)"


OPENCV = Convention(
    "opencv",
    ("right", "down", "forward"),
    "right",
    "camgeo's camera frame; OpenCV, COLMAP, Kornia, PoseLib and the ROS optical frame "
    "(REP 103 '_optical' suffix): the camera looks along +z.",
)
COLMAP = OPENCV
ROS_OPTICAL = OPENCV

OPENGL = Convention(
    "opengl",
    ("right", "up", "backward"),
    "right",
    "OpenGL eye space, Blender cameras, pyrender, ARKit cameras, NeRF: the camera looks "
    "along -z with +y up.",
)
BLENDER_CAMERA = OPENGL
PYRENDER = OPENGL
ARKIT = OPENGL

UNITY = Convention(
    "unity",
    ("right", "up", "forward"),
    "left",
    "Unity's world and Transform axes: left-handed, +y up, +z forward; front faces wind "
    "clockwise. (Unity's Camera.worldToCameraMatrix uses OpenGL camera axes.)",
)

ROS_BODY = Convention(
    "ros_body",
    ("forward", "left", "up"),
    "right",
    "ROS body frames (REP 103: base_link, camera_link): x forward, y left, z up.",
)

PYTORCH3D = Convention(
    "pytorch3d",
    ("left", "up", "forward"),
    "right",
    "PyTorch3D's camera view frame: +x left, +y up, +z into the scene.",
)

#: Every known name (aliases included) to its convention, for :func:`convention`.
CONVENTIONS: Mapping[str, Convention] = MappingProxyType(
    {
        "opencv": OPENCV,
        "colmap": COLMAP,
        "ros_optical": ROS_OPTICAL,
        "opengl": OPENGL,
        "blender_camera": BLENDER_CAMERA,
        "pyrender": PYRENDER,
        "arkit": ARKIT,
        "unity": UNITY,
        "ros_body": ROS_BODY,
        "pytorch3d": PYTORCH3D,
    }
)


def convention(name: str | Convention, *, argument: str = "convention") -> Convention:
    """The :class:`Convention` called ``name`` (case-insensitive); a Convention is returned as is.

    Parameters
    ----------
    name : str or Convention
        One of the keys of :data:`CONVENTIONS`: ``opencv, colmap, ros_optical,
        opengl, blender_camera, pyrender, arkit, unity, ros_body, pytorch3d``.
    argument : str
        The argument name used in error messages (``src``, ``dst``).

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    TypeError
        If ``name`` is neither a str nor a Convention.

    Examples
    --------
    >>> from camgeo.conventions import convention, OPENGL
    >>> convention("Blender_Camera") is OPENGL
    True
    """
    if isinstance(name, Convention):
        return name
    if not isinstance(name, str):
        raise TypeError(
            f"{argument} must be a Convention or a convention name; got {type(name).__name__}"
        )
    key = name.strip().lower()
    check_choice(argument, key, tuple(CONVENTIONS))
    return CONVENTIONS[key]


def _opencv_from(conv: Convention) -> np.ndarray:
    return conv._opencv_from_this  # type: ignore[attr-defined]


def basis_change(dst: str | Convention, src: str | Convention) -> np.ndarray:
    """The 3x3 change of basis ``dst_from_src`` between two axis conventions.

    Parameters
    ----------
    dst, src : str or Convention
        The conventions to map to and from (names as in :func:`convention`);
        ``dst`` comes first, as in the name ``dst_from_src``.

    Returns
    -------
    dst_from_src : ndarray, shape (3, 3), float64
        A signed permutation matrix: ``v_dst = dst_from_src @ v_src`` for the
        coordinates of one vector (a point, a direction, a normal) written in
        ``src`` axes and in ``dst`` axes, both frames at the same origin. Its
        inverse is its transpose; its determinant is -1 exactly when the two
        conventions differ in handedness (then it is a reflection, not a
        rotation, and can be no :class:`~camgeo.lie.Pose`).

    Notes
    -----
    ``dst_from_src = opencv_from_dst.T @ opencv_from_src``, where the columns
    of ``opencv_from_c`` are the directions of convention ``c``'s axes in
    camgeo's OpenCV frame. Basis changes chain like poses:
    ``basis_change(a, b) @ basis_change(b, c) == basis_change(a, c)``.

    Examples
    --------
    >>> from camgeo.conventions import basis_change
    >>> basis_change("ros_body", "opencv")  # body_from_optical in ROS
    array([[ 0.,  0.,  1.],
           [-1.,  0.,  0.],
           [ 0., -1.,  0.]])
    >>> round(float(np.linalg.det(basis_change("unity", "opencv"))))
    -1
    """
    dst = convention(dst, argument="dst")
    src = convention(src, argument="src")
    return _opencv_from(dst).T @ _opencv_from(src)


#: ``opengl_from_opencv``: camgeo/OpenCV camera axes to OpenGL/Blender/pyrender
#: camera axes (negate y and z). Read-only; it is its own inverse.
opengl_from_opencv: np.ndarray = basis_change(OPENGL, OPENCV)
opengl_from_opencv.setflags(write=False)
#: ``opencv_from_opengl``, the same matrix (the flip is an involution).
opencv_from_opengl: np.ndarray = basis_change(OPENCV, OPENGL)
opencv_from_opengl.setflags(write=False)


def _signed_permutation(matrix: np.ndarray) -> list[tuple[int, float]]:
    """For each output axis, the input axis it copies and the sign."""
    rows = []
    for row in matrix:
        (index,) = np.flatnonzero(row)
        rows.append((int(index), float(row[index])))
    return rows


def _apply_basis_change(xp, matrix: np.ndarray, vectors):
    # Gather and negate instead of a matmul: exact, cheaper, keeps inf/NaN in
    # their own coordinate (0 * inf would spread a NaN to the other two).
    columns = []
    for index, sign in _signed_permutation(matrix):
        column = vectors[..., index]
        # 0.0 - x rather than -x: no -0.0 in outputs where the input had 0.0.
        columns.append(column if sign > 0 else 0.0 - column)
    return xp.stack(columns, axis=-1)


def convert_points(points, src: str | Convention, dst: str | Convention, *, check_finite=True):
    """Rewrite 3-D points (or directions) given in ``src`` axes in ``dst`` axes.

    Parameters
    ----------
    points : array_like, shape (..., N, 3)
        Coordinates in the ``src`` convention: points, rays, normals or
        any vectors. Any length unit. NumPy arrays, lists or torch tensors.
    src, dst : str or Convention
        The conventions (see :func:`convention`).
    check_finite : bool
        Refuse NaN and infinities (the default).

    Returns
    -------
    points_dst : ndarray or Tensor, shape (..., N, 3)
        ``basis_change(dst, src) @ p`` for every point, in the input's
        backend, device and dtype (integers become float64); differentiable
        in torch. Exact: the basis change only reorders and negates.

    Raises
    ------
    ValueError
        If ``points`` is not (..., N, 3), N = 0, a value is not finite, or a
        convention name is unknown.

    Notes
    -----
    This changes only the axes of one frame; the origin stays. Moving
    points between frames is a pose's job (:meth:`camgeo.lie.Pose.apply`).
    A handedness change mirrors the coordinates, which is right for points
    and vectors; triangle meshes also need their winding reversed, see
    :func:`convert_mesh`.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.conventions import convert_points
    >>> convert_points(np.array([[1.0, 2.0, 3.0]]), src="opencv", dst="ros_body")
    array([[ 3., -1., -2.]])
    """
    matrix = basis_change(dst, src)
    xp, (array,), _ = as_float_arrays(
        {"points": (points, "(..., N, 3)")}, check_finite=check_finite
    )
    return _apply_basis_change(xp, matrix, array)


def _check_rigid_matrix(xp, matrix, expected_det: int, src_text: str) -> None:
    # The rotation checks' tolerance (1e-6 in float64, 1e-4 in float32): loose enough for
    # matrices printed with ~7 digits (Unity logs, JSON), tight enough to refuse a scaled one.
    atol = rotation_matrix_tolerance(matrix.dtype)
    bottom = matrix[..., 3, :]
    last_row = _backend.convert(np.array([0.0, 0.0, 0.0, 1.0]), xp, matrix.dtype, _device(matrix))
    bottom_error = float(xp.max(xp.abs(bottom - last_row)))
    if bottom_error > atol:
        raise ValueError(
            f"b_from_a must be a rigid 4x4 matrix with last row [0, 0, 0, 1]; "
            f"got a last row off by {bottom_error:.3g}"
        )
    block = matrix[..., :3, :3]
    eye = _backend.convert(np.eye(3), xp, matrix.dtype, _device(matrix))
    gram = xp.matmul(xp.matrix_transpose(block), block)
    ortho_error = float(xp.max(xp.abs(gram - eye)))
    if ortho_error > atol:
        raise ValueError(
            f"b_from_a must have an orthonormal 3x3 block (a rotation or a reflection); "
            f"got R.T @ R off the identity by {ortho_error:.3g}"
        )
    dets = xp.linalg.det(block)
    wrong = dets < 0 if expected_det > 0 else dets > 0
    if bool(xp.any(wrong)):
        if expected_det > 0:
            why = "it has det -1 (a reflection), but src pairs frames of the same handedness"
        else:
            why = "it has det +1 (a rotation), but src pairs frames of opposite handedness"
        raise ValueError(f"b_from_a does not match src={src_text}: {why}")


def _device(array):
    return array_api_compat.device(array) if _backend.is_torch(array) else None


def _as_pair(name: str, value: Any) -> tuple[Convention, Convention]:
    if isinstance(value, str | Convention) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(
            f"{name} must be a pair of conventions (to-frame, from-frame), in the order of the "
            f"pose's name; got {value!r}"
        )
    return convention(value[0], argument=name), convention(value[1], argument=name)


def _pair_text(pair: tuple[Convention, Convention]) -> str:
    return f"({pair[0].name}, {pair[1].name})"


def convert_pose(b_from_a, *, src, dst, assume_valid: bool = False, check_finite: bool = True):
    """Rewrite a pose ``b_from_a`` whose two frames change axis conventions.

    Parameters
    ----------
    b_from_a : Pose or array_like, shape (..., 4, 4)
        Maps frame ``a`` coordinates to frame ``b``: a :class:`~camgeo.lie.Pose`
        or 4x4 matrices (a reflection where ``src`` mixes handedness).
    src : pair of str or Convention
        ``(convention of b, convention of a)``: the to-frame first, in the
        order of the pose's name, as in ``Pose(..., frames=("world", "cam"))``.
    dst : pair of str or Convention
        The conventions to express ``b`` and ``a`` in, in the same order.
    assume_valid : bool
        Skip the check that a matrix is rigid (orthonormal block, last row
        ``[0, 0, 0, 1]``) with the determinant ``src`` implies.
    check_finite : bool
        Refuse NaN and infinities in a matrix (the default).

    Returns
    -------
    b_from_a_dst : Pose or ndarray or Tensor
        A Pose (frame names kept) for a Pose, else (..., 4, 4) matrices in the
        input's backend, device and dtype; differentiable in torch.

    Raises
    ------
    ValueError
        If ``dst`` pairs frames of opposite handedness (no rigid motion can
        be the result), a Pose comes with a mixed-handedness ``src``, a
        matrix's determinant contradicts ``src`` or it is not rigid, or a
        name is unknown.
    TypeError
        If ``src`` or ``dst`` is not a pair.

    Notes
    -----
    ``b_from_a' = Cb @ b_from_a @ Ca`` with ``Cb = basis_change(dst[0], src[0])``,
    ``Ca = basis_change(src[1], dst[1])``; frame origins do not move.

    Examples
    --------
    An OpenGL camera's ``world_from_cam`` in camgeo's camera axes:

    >>> from camgeo.conventions import convert_pose
    >>> world_from_cam_gl = np.eye(4)
    >>> world_from_cam_gl[:3, 3] = [0.0, 0.0, 5.0]  # at z=5, looking down -z
    >>> convert_pose(world_from_cam_gl, src=("opengl", "opengl"), dst=("opengl", "opencv"))
    array([[ 1.,  0.,  0.,  0.],
           [ 0., -1.,  0.,  0.],
           [ 0.,  0., -1.,  5.],
           [ 0.,  0.,  0.,  1.]])

    See docs/conventions.md, "convert_pose".
    """
    src_pair = _as_pair("src", src)
    dst_pair = _as_pair("dst", dst)
    src_text, dst_text = _pair_text(src_pair), _pair_text(dst_pair)
    if src_pair[0].handedness != dst_pair[0].handedness:
        changed = "to-frame"
    elif src_pair[1].handedness != dst_pair[1].handedness:
        changed = "from-frame"
    else:
        changed = ""
    if dst_pair[0].handedness != dst_pair[1].handedness:
        raise ValueError(
            f"convert_pose: dst={dst_text} pairs a {dst_pair[0].handedness}-handed to-frame with "
            f"a {dst_pair[1].handedness}-handed from-frame, so the result would be a reflection "
            f"(det -1), not a rotation: no rigid motion maps one handedness onto the other"
            + (f" (src={src_text}: only the {changed} changes handedness)" if changed else "")
            + ". Give both frames conventions of the same handedness (e.g. dst=(opencv, opencv)),"
            " and mirror points and meshes with convert_points and convert_mesh."
        )
    cb = basis_change(dst_pair[0], src_pair[0])
    ca = basis_change(src_pair[1], dst_pair[1])

    if isinstance(b_from_a, Pose):
        if src_pair[0].handedness != src_pair[1].handedness:
            raise ValueError(
                f"convert_pose: src={src_text} pairs frames of opposite handedness, but a Pose "
                f"holds a rotation (det +1), which cannot map between them; pass the 4x4 matrix "
                f"(with its det -1 block) instead"
            )
        rotation, translation = b_from_a.rotation, b_from_a.translation
        xp = _backend.namespace(rotation)
        cb_x = _backend.convert(cb, xp, rotation.dtype, _device(rotation))
        ca_x = _backend.convert(ca, xp, rotation.dtype, _device(rotation))
        new_rotation = xp.matmul(xp.matmul(cb_x, rotation), ca_x)
        new_translation = _apply_basis_change(xp, cb, translation)
        return Pose(new_rotation, new_translation, frames=b_from_a.frames, assume_valid=True)

    xp, (matrix,), _ = as_float_arrays(
        {"b_from_a": (b_from_a, "(..., 4, 4)")}, check_finite=check_finite
    )
    if not assume_valid:
        expected = 1 if src_pair[0].handedness == src_pair[1].handedness else -1
        _check_rigid_matrix(xp, matrix, expected, src_text)
    cb4 = np.eye(4)
    cb4[:3, :3] = cb
    ca4 = np.eye(4)
    ca4[:3, :3] = ca
    device = _device(matrix)
    left = _backend.convert(cb4, xp, matrix.dtype, device)
    right = _backend.convert(ca4, xp, matrix.dtype, device)
    return xp.matmul(xp.matmul(left, matrix), right)


def _is_integer_array(value) -> bool:
    if _backend.is_torch(value):
        kind = str(value.dtype)
        return not (value.is_floating_point() or value.is_complex() or kind == "torch.bool")
    return isinstance(value, np.ndarray) and value.dtype.kind in "iu"


def check_faces(faces, num_vertices: int):
    """Triangle indices (F, 3) of an integer dtype, each in ``[0, num_vertices)``.

    Returns ``faces`` (a NumPy array or torch tensor, as given); ``F = 0`` is
    accepted. TypeError for another dtype, ValueError for another shape or an
    index out of range. ``camgeo.render`` checks its meshes' faces with it.
    """
    if not (_backend.is_torch(faces) or isinstance(faces, np.ndarray)):
        faces = np.asarray(faces)
    if not _is_integer_array(faces):
        raise TypeError(
            f"faces must be an integer array of vertex indices; got dtype {faces.dtype}"
        )
    shape = tuple(faces.shape)
    if len(shape) != 2 or shape[1] != 3:
        raise shape_error("faces", "(F, 3)", shape)
    if shape[0] > 0:
        low, high = int(faces.min()), int(faces.max())
        if low < 0 or high >= num_vertices:
            bad = low if low < 0 else high
            raise ValueError(
                f"faces must index vertices in [0, {num_vertices - 1}] (V={num_vertices}); "
                f"got index {bad}"
            )
    return faces


def convert_mesh(
    vertices,
    faces,
    src: str | Convention,
    dst: str | Convention,
    *,
    normals=None,
    check_finite: bool = True,
):
    """Rewrite a triangle mesh given in ``src`` axes in ``dst`` axes, winding included.

    Parameters
    ----------
    vertices : array_like, shape (..., V, 3)
        Vertex coordinates in the ``src`` convention. NumPy or torch.
    faces : array_like of int, shape (F, 3)
        Vertex indices of each triangle, front faces wound as the ``src``
        software expects. NumPy or torch.
    src, dst : str or Convention
        The conventions (see :func:`convention`).
    normals : array_like, shape (..., M, 3), optional
        Vertex or face normals in ``src`` axes, converted like vertices.
    check_finite : bool
        Refuse NaN and infinities in ``vertices`` and ``normals``.

    Returns
    -------
    vertices_dst : ndarray or Tensor, shape (..., V, 3)
        ``basis_change(dst, src) @ v``, in the backend and dtype of ``vertices``.
    faces_dst : ndarray or Tensor of int, shape (F, 3)
        ``faces`` when both conventions have the same handedness, else each
        triangle ``(i, j, k)`` reversed to ``(i, k, j)``; same type as ``faces``.
    normals_dst : ndarray or Tensor, shape (..., M, 3)
        Only when ``normals`` is given: the same unit directions in ``dst``
        axes (an outward normal stays outward).

    Raises
    ------
    ValueError
        For wrong shapes, an index outside ``[0, V)``, a non-finite value or
        an unknown convention name.
    TypeError
        If ``faces`` is not an integer array.

    Examples
    --------
    >>> from camgeo.conventions import convert_mesh
    >>> vertices = np.array([[0.0, 0, 1], [1, 0, 1], [0, 1, 1]])
    >>> faces = np.array([[0, 1, 2]])
    >>> vertices_u, faces_u = convert_mesh(vertices, faces, src="opengl", dst="unity")
    >>> vertices_u  # z flips (OpenGL +z is backward, Unity +z forward)
    array([[ 0.,  0., -1.],
           [ 1.,  0., -1.],
           [ 0.,  1., -1.]])
    >>> faces_u
    array([[0, 2, 1]])

    See docs/conventions.md, "convert_mesh".
    """
    src_c = convention(src, argument="src")
    dst_c = convention(dst, argument="dst")
    matrix = basis_change(dst_c, src_c)
    args = {"vertices": (vertices, "(..., V, 3)")}
    if normals is not None:
        args["normals"] = (normals, "(..., M, 3)")
    xp, arrays, sizes = as_float_arrays(args, check_finite=check_finite)
    faces = check_faces(faces, sizes["V"])
    vertices_dst = _apply_basis_change(xp, matrix, arrays[0])
    if src_c.handedness != dst_c.handedness:
        faces_xp = array_api_compat.array_namespace(faces)
        faces = faces_xp.stack([faces[:, 0], faces[:, 2], faces[:, 1]], axis=-1)
    if normals is None:
        return vertices_dst, faces
    return vertices_dst, faces, _apply_basis_change(xp, matrix, arrays[1])


# ---------------------------------------------------------------------------
# Pixel conventions. camgeo: (u, v), u right, v down, (0, 0) the centre of the
# top-left pixel, so the image covers [-0.5, W - 0.5] x [-0.5, H - 0.5].


def pixels_from_colmap(uv_colmap, *, check_finite: bool = True):
    """COLMAP image coordinates to camgeo pixels: subtract 0.5.

    Parameters
    ----------
    uv_colmap : array_like, shape (..., 2)
        (x, y) in COLMAP's convention: origin at the top-left *corner* of the
        image, so the centre of the top-left pixel is (0.5, 0.5). Also
        COLMAP's principal point ``(cx, cy)``.

    Returns
    -------
    uv : ndarray or Tensor, shape (..., 2)
        camgeo (OpenCV) pixels, integer values at pixel centres; same
        backend and dtype.

    Examples
    --------
    >>> from camgeo.conventions import pixels_from_colmap
    >>> pixels_from_colmap([[0.5, 0.5], [320.0, 240.0]])
    array([[  0. ,   0. ],
           [319.5, 239.5]])
    """
    _, (uv,), _ = as_float_arrays({"uv_colmap": (uv_colmap, "(..., 2)")}, check_finite=check_finite)
    return uv - 0.5


def colmap_from_pixels(uv, *, check_finite: bool = True):
    """camgeo pixels to COLMAP image coordinates: add 0.5 (see :func:`pixels_from_colmap`).

    Examples
    --------
    >>> from camgeo.conventions import colmap_from_pixels
    >>> colmap_from_pixels([[0.0, 0.0]])
    array([[0.5, 0.5]])
    """
    _, (array,), _ = as_float_arrays({"uv": (uv, "(..., 2)")}, check_finite=check_finite)
    return array + 0.5


def _flip_v(xp, uv, offset_u: float, total_v: float):
    # (u, v) -> (u + offset_u, total_v - v); the v map is its own inverse.
    return xp.stack([uv[..., 0] + offset_u, total_v - uv[..., 1]], axis=-1)


def pixels_from_opengl_window(xy_window, height, *, check_finite: bool = True):
    """OpenGL window coordinates (origin bottom-left, centres at +0.5) to camgeo pixels.

    Parameters
    ----------
    xy_window : array_like, shape (..., 2)
        Window coordinates as ``gl_FragCoord.xy`` reports them: origin at the
        bottom-left corner of the window, y up, the bottom-left pixel's centre
        at (0.5, 0.5).
    height : float
        Image (viewport) height in pixels, > 0.

    Returns
    -------
    uv : ndarray or Tensor, shape (..., 2)
        ``u = x - 0.5``, ``v = height - 0.5 - y``.

    Notes
    -----
    Pixel column c, row r (rows counted from the top) has its centre at
    camgeo ``(c, r)`` and at window ``(c + 0.5, (height - 1 - r) + 0.5)``:
    the row counted from the bottom is ``height - 1 - r``, plus the
    half-pixel. Hence ``u = x - 0.5``, ``v = height - 0.5 - y``; the top
    edge ``y = height`` lands on ``v = -0.5``, as it should.

    Examples
    --------
    >>> from camgeo.conventions import pixels_from_opengl_window
    >>> pixels_from_opengl_window([[0.5, 0.5], [0.5, 479.5]], height=480)  # bottom, top
    array([[  0.,  479.],
           [  0.,    0.]])
    """
    height = check_positive("height", height)
    xp, (xy,), _ = as_float_arrays(
        {"xy_window": (xy_window, "(..., 2)")}, check_finite=check_finite
    )
    return _flip_v(xp, xy, -0.5, height - 0.5)


def opengl_window_from_pixels(uv, height, *, check_finite: bool = True):
    """camgeo pixels to OpenGL window coordinates: ``x = u + 0.5``, ``y = height - 0.5 - v``.

    The inverse of :func:`pixels_from_opengl_window`.

    Examples
    --------
    >>> from camgeo.conventions import opengl_window_from_pixels
    >>> opengl_window_from_pixels([[0.0, 0.0]], height=480)  # top-left pixel
    array([[  0.5, 479.5]])
    """
    height = check_positive("height", height)
    xp, (array,), _ = as_float_arrays({"uv": (uv, "(..., 2)")}, check_finite=check_finite)
    return _flip_v(xp, array, 0.5, height - 0.5)


def _image_size(size) -> tuple[float, float]:
    if isinstance(size, str) or not hasattr(size, "__len__") or len(size) != 2:
        raise TypeError(f"image_size must be (width, height); got {size!r}")
    if not all(isinstance(n, numbers.Real) for n in size):
        raise TypeError(f"image_size must be (width, height) numbers; got {size!r}")
    return check_positive("image_size width", size[0]), check_positive("image_size height", size[1])


def pixels_from_opengl_ndc(xy_ndc, image_size, *, check_finite: bool = True):
    """OpenGL normalized device coordinates (x, y in [-1, 1], y up) to camgeo pixels.

    Parameters
    ----------
    xy_ndc : array_like, shape (..., 2)
        NDC x and y, with (-1, -1) the bottom-left and (1, 1) the top-right
        *corner* of a viewport that covers the whole image.
    image_size : (width, height)
        In pixels.

    Returns
    -------
    uv : ndarray or Tensor, shape (..., 2)
        ``u = (x + 1) W / 2 - 0.5``, ``v = (1 - y) H / 2 - 0.5``: window
        coordinates ``(x + 1) W / 2``, ``(y + 1) H / 2`` (``glViewport(0, 0,
        W, H)``), then :func:`pixels_from_opengl_window`.

    Examples
    --------
    >>> from camgeo.conventions import pixels_from_opengl_ndc
    >>> pixels_from_opengl_ndc([[-1.0, 1.0], [0.0, 0.0]], image_size=(640, 480))
    array([[ -0.5,  -0.5],
           [319.5, 239.5]])
    """
    width, height = _image_size(image_size)
    xp, (xy,), _ = as_float_arrays({"xy_ndc": (xy_ndc, "(..., 2)")}, check_finite=check_finite)
    u = (xy[..., 0] + 1.0) * (width / 2.0) - 0.5
    v = (1.0 - xy[..., 1]) * (height / 2.0) - 0.5
    return xp.stack([u, v], axis=-1)


def opengl_ndc_from_pixels(uv, image_size, *, check_finite: bool = True):
    """camgeo pixels to OpenGL NDC: the inverse of :func:`pixels_from_opengl_ndc`.

    Examples
    --------
    >>> from camgeo.conventions import opengl_ndc_from_pixels
    >>> opengl_ndc_from_pixels([[-0.5, 479.5]], image_size=(640, 480))  # bottom-left corner
    array([[-1., -1.]])
    """
    width, height = _image_size(image_size)
    xp, (array,), _ = as_float_arrays({"uv": (uv, "(..., 2)")}, check_finite=check_finite)
    x = (array[..., 0] + 0.5) * (2.0 / width) - 1.0
    y = 1.0 - (array[..., 1] + 0.5) * (2.0 / height)
    return xp.stack([x, y], axis=-1)

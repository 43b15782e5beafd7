"""Rigid motions in 3D: the batched, frame-aware :class:`Pose` (SE(3)).

A pose named ``b_from_a`` maps coordinates expressed in frame ``a`` to frame
``b``: ``p_b = R @ p_a + t``, so that names chain,
``c_from_a = c_from_b @ b_from_a``. One implementation serves NumPy arrays
and torch tensors (differentiable); the batch axes of the rotation
``(..., 3, 3)`` and the translation ``(..., 3)`` broadcast.
"""

from __future__ import annotations

from typing import Any

from camgeo import _backend
from camgeo._validation import as_float_arrays, broadcast_batch
from camgeo.lie import so3

__all__ = ["Pose"]

Frames = tuple[str, str] | None


def _check_frames(frames: Any) -> Frames:
    if frames is None:
        return None
    if (
        not isinstance(frames, tuple | list)
        or len(frames) != 2
        or not all(isinstance(name, str) and name for name in frames)
    ):
        raise TypeError(
            f"frames must be None or a pair of names (to_frame, from_frame); got {frames!r}"
        )
    return (frames[0], frames[1])


def _pose_name(frames: Frames) -> str:
    return "an unnamed pose" if frames is None else f"{frames[0]}_from_{frames[1]}"


class Pose:
    """A rigid motion ``b_from_a``: ``p_b = rotation @ p_a + translation``.

    Parameters
    ----------
    rotation : array_like, shape (..., 3, 3)
        Rotation matrix (orthonormal, det +1).
    translation : array_like, shape (..., 3)
        Translation, in the length unit of the points the pose applies to.
        The batch axes of ``rotation`` and ``translation`` broadcast.
    frames : (str, str), optional
        Names of the frames in the order of the pose's name, ``(to, from)``:
        ``frames=("world", "cam")`` for ``world_from_cam``. Compositions whose
        frames do not chain raise a ValueError.
    assume_valid : bool
        Skip the check that ``rotation`` is a rotation matrix (fast path).
    project : bool
        Replace ``rotation`` by the nearest rotation matrix instead of
        refusing one that is not orthonormal.

    Notes
    -----
    NumPy and torch inputs both work; the pose keeps the backend, device and
    dtype it was given (integers become float64, float32 stays float32), and
    every operation on a torch pose is differentiable.

    Examples
    --------
    >>> import numpy as np
    >>> world_from_cam = Pose(np.eye(3), [0.0, 0.0, 1.0], frames=("world", "cam"))
    >>> world_from_cam.apply([[0.0, 0.0, 2.0]])
    array([[0., 0., 3.]])
    >>> world_from_cam.inverse().frames
    ('cam', 'world')
    """

    __slots__ = ("_rotation", "_translation", "_frames")
    __array_ufunc__ = None  # so that ``ndarray @ pose`` defers to Pose.__rmatmul__

    def __init__(
        self,
        rotation: Any,
        translation: Any,
        *,
        frames: Frames = None,
        assume_valid: bool = False,
        project: bool = False,
    ):
        xp, (rotation, translation), _ = as_float_arrays(
            {"rotation": (rotation, "(..., 3, 3)"), "translation": (translation, "(..., 3)")}
        )
        if project:
            rotation = so3.project_to_so3(rotation)
        elif not assume_valid:
            so3.check_rotation_matrix("rotation", rotation, xp=xp)
        shape = _broadcast_batch(xp, rotation, translation)
        self._rotation = xp.broadcast_to(rotation, shape + (3, 3))
        self._translation = xp.broadcast_to(translation, shape + (3,))
        self._frames = _check_frames(frames)

    @classmethod
    def _trusted(cls, rotation, translation, frames: Frames) -> Pose:
        """Construct without checks from arrays of one namespace and batch shape."""
        pose = object.__new__(cls)
        pose._rotation = rotation
        pose._translation = translation
        pose._frames = frames
        return pose

    # Constructors -----------------------------------------------------------

    @classmethod
    def identity(cls, shape: tuple[int, ...] = (), *, frames: Frames = None, like: Any = None):
        """The identity pose, batch shape ``shape``, in the backend/dtype of ``like``."""
        xp, dtype, device = _backend.common(*(() if like is None else (like,)))
        eye = xp.eye(3, dtype=dtype, device=device)
        zero = xp.zeros((3,), dtype=dtype, device=device)
        shape = tuple(shape)
        return cls._trusted(
            xp.broadcast_to(eye, shape + (3, 3)),
            xp.broadcast_to(zero, shape + (3,)),
            _check_frames(frames),
        )

    @classmethod
    def from_matrix(
        cls,
        matrix: Any,
        *,
        frames: Frames = None,
        assume_valid: bool = False,
        project: bool = False,
    ) -> Pose:
        """A pose from homogeneous matrices, shape (..., 4, 4).

        The last row must be ``[0, 0, 0, 1]`` (a ValueError otherwise).

        Examples
        --------
        >>> import numpy as np
        >>> Pose.from_matrix(np.eye(4)).translation
        array([0., 0., 0.])
        """
        xp, (matrix,), _ = as_float_arrays({"matrix": (matrix, "(..., 4, 4)")})
        bottom = xp.asarray([0.0, 0.0, 0.0, 1.0], dtype=matrix.dtype, device=_device(matrix))
        if not bool(xp.all(matrix[..., 3, :] == bottom)):
            raise ValueError("matrix must have the last row [0, 0, 0, 1]; got another last row")
        return cls(
            matrix[..., :3, :3],
            matrix[..., :3, 3],
            frames=frames,
            assume_valid=assume_valid,
            project=project,
        )

    @classmethod
    def from_rvec_tvec(cls, rvec: Any, tvec: Any, *, frames: Frames = None) -> Pose:
        """A pose from OpenCV's ``rvec, tvec`` (what ``cv2.solvePnP`` returns).

        OpenCV's pair is ``cam_from_world``: ``p_cam = Rodrigues(rvec) @ p_world + tvec``.
        This is the one place where that conversion lives.

        Parameters
        ----------
        rvec : array_like, shape (..., 3) or OpenCV's (3, 1)
            Rotation vector (axis times angle, radians).
        tvec : array_like, shape (..., 3) or OpenCV's (3, 1)
            Translation.

        Examples
        --------
        >>> import numpy as np
        >>> cam_from_world = Pose.from_rvec_tvec([0.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0])
        >>> cam_from_world.apply([[1.0, 0.0, 0.0]]).round(12)
        array([[1., 1., 0.]])
        """
        # Finite float64 ndarrays (3,) or (3, 1): the compiled kernel (None otherwise).
        lie = so3._fast_rooms.lie
        if lie is not None and (pair := lie.from_rvec_tvec(rvec, tvec)) is not None:
            return cls._trusted(pair[0], pair[1], _check_frames(frames))
        rvec, tvec = _squeeze_opencv_column(rvec), _squeeze_opencv_column(tvec)
        xp, (rvec, tvec), _ = as_float_arrays(
            {"rvec": (rvec, "(..., 3)"), "tvec": (tvec, "(..., 3)")}
        )
        rotation = so3.exp(rvec)
        shape = _broadcast_batch(xp, rotation, tvec)
        return cls._trusted(
            xp.broadcast_to(rotation, shape + (3, 3)),
            xp.broadcast_to(tvec, shape + (3,)),
            _check_frames(frames),
        )

    def to_rvec_tvec(self):
        """OpenCV's ``(rvec, tvec)``, shapes (..., 3) each (``reshape(3, 1)`` gives its column)."""
        return so3.log(self._rotation, assume_valid=True), self._translation

    @classmethod
    def from_quat_wxyz(cls, quat_wxyz: Any, translation: Any, *, frames: Frames = None) -> Pose:
        """A pose from a Hamilton quaternion (w, x, y, z) (..., 4) and a translation (..., 3).

        The quaternion is normalized; a zero quaternion raises a ValueError.
        """
        return cls(
            so3.matrix_from_quat_wxyz(quat_wxyz), translation, frames=frames, assume_valid=True
        )

    @classmethod
    def from_quat_xyzw(cls, quat_xyzw: Any, translation: Any, *, frames: Frames = None) -> Pose:
        """A pose from a quaternion in SciPy/ROS/Unity order (x, y, z, w) and a translation."""
        return cls(
            so3.matrix_from_quat_xyzw(quat_xyzw), translation, frames=frames, assume_valid=True
        )

    def to_quat_wxyz(self):
        """``(quat_wxyz (..., 4) with w >= 0, translation (..., 3))``."""
        return so3.quat_wxyz_from_matrix(self._rotation, assume_valid=True), self._translation

    def to_quat_xyzw(self):
        """``(quat_xyzw (..., 4) with w >= 0, translation (..., 3))``."""
        return so3.quat_xyzw_from_matrix(self._rotation, assume_valid=True), self._translation

    @classmethod
    def exp(cls, twist: Any, *, frames: Frames = None) -> Pose:
        """The SE(3) exponential of twists ``(v, omega)``, shape (..., 6), translation part first.

        ``exp([v, omega]) = [[exp(omega), J_l(omega) @ v], [0, 1]]`` with ``J_l`` the left
        Jacobian of SO(3) (:func:`camgeo.lie.so3.left_jacobian`); the order is Sophus'.

        Examples
        --------
        >>> import numpy as np
        >>> pose = Pose.exp([0.1, -0.2, 0.3, 0.4, 0.5, -0.6])
        >>> bool(np.allclose(pose.log(), [0.1, -0.2, 0.3, 0.4, 0.5, -0.6]))
        True
        """
        xp, (twist,), _ = as_float_arrays({"twist": (twist, "(..., 6)")})
        v, omega = twist[..., :3], twist[..., 3:]
        translation = _matvec(xp, so3.left_jacobian(omega), v)
        return cls._trusted(so3.exp(omega), translation, _check_frames(frames))

    def log(self):
        """The twist ``(v, omega)``, shape (..., 6), with ``Pose.exp(pose.log()) == pose``."""
        xp = self._xp
        omega = so3.log(self._rotation, assume_valid=True)
        v = _matvec(xp, so3.left_jacobian_inverse(omega), self._translation)
        return xp.concat([v, omega], axis=-1)

    @classmethod
    def stack(cls, poses: list[Pose], axis: int = 0) -> Pose:
        """Stack poses of equal batch shape into one batched pose (frames must agree)."""
        if not poses:
            raise ValueError("poses must hold at least one pose; got an empty sequence")
        frames = poses[0].frames
        for pose in poses[1:]:
            if pose.frames != frames:
                raise ValueError(
                    f"poses must all have frames {frames}; got {_pose_name(pose.frames)}"
                )
        xp = poses[0]._xp
        axis_r = axis if axis >= 0 else axis - 2
        axis_t = axis if axis >= 0 else axis - 1
        return cls._trusted(
            xp.stack([pose._rotation for pose in poses], axis=axis_r),
            xp.stack([pose._translation for pose in poses], axis=axis_t),
            frames,
        )

    # Properties ---------------------------------------------------------------

    @property
    def rotation(self):
        """Rotation matrices, shape (..., 3, 3)."""
        return self._rotation

    @property
    def translation(self):
        """Translations, shape (..., 3)."""
        return self._translation

    @property
    def frames(self) -> Frames:
        """``(to_frame, from_frame)``, or None for an unnamed pose."""
        return self._frames

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape: ``()`` for a single pose."""
        return tuple(self._translation.shape[:-1])

    @property
    def dtype(self):
        """The floating dtype of the rotation and translation."""
        return self._translation.dtype

    @property
    def _xp(self):
        return _backend.namespace(self._translation)

    def with_frames(self, frames: Frames) -> Pose:
        """The same motion with other frame names (None removes them)."""
        return Pose._trusted(self._rotation, self._translation, _check_frames(frames))

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("len() of an unbatched Pose")
        return self.shape[0]

    def __getitem__(self, index) -> Pose:
        if not self.shape:
            raise IndexError("an unbatched Pose cannot be indexed")
        index = index if isinstance(index, tuple) else (index,)
        return Pose._trusted(
            self._rotation[index + (..., slice(None), slice(None))],
            self._translation[index + (..., slice(None))],
            self._frames,
        )

    # Group operations ---------------------------------------------------------

    def __matmul__(self, other: Pose) -> Pose:
        """Composition: ``c_from_a = c_from_b @ b_from_a``."""
        if not isinstance(other, Pose):
            raise TypeError(
                f"Pose @ {type(other).__name__} is not defined: compose with a Pose, "
                "or map points with pose.apply(points)"
            )
        frames = None
        if self._frames is not None and other._frames is not None:
            if self._frames[1] != other._frames[0]:
                raise ValueError(
                    f"cannot compose {_pose_name(self._frames)} @ {_pose_name(other._frames)}: "
                    f"frame {self._frames[1]!r} does not chain with frame {other._frames[0]!r}"
                )
            frames = (self._frames[0], other._frames[1])
        # Two single float64 NumPy poses: the compiled kernel (None otherwise).
        lie = so3._fast_rooms.lie
        if lie is not None:
            pair = lie.compose(
                self._rotation, self._translation, other._rotation, other._translation
            )
            if pair is not None:
                return Pose._trusted(pair[0], pair[1], frames)
        xp = _backend.namespace(self._translation, other._translation)
        r1, t1 = self._rotation, self._translation
        r2, t2 = other._rotation, other._translation
        if _backend.is_torch(r1) != _backend.is_torch(r2):
            r1, t1, r2, t2 = _same_backend(xp, r1, t1, r2, t2)
        rotation = r1 @ r2
        translation = _matvec(xp, r1, t2) + t1
        shape = _broadcast_batch(xp, rotation, translation)
        return Pose._trusted(
            xp.broadcast_to(rotation, shape + (3, 3)),
            xp.broadcast_to(translation, shape + (3,)),
            frames,
        )

    def __rmatmul__(self, other):
        raise TypeError(
            f"{type(other).__name__} @ Pose is not defined: use pose.matrix() for a 4x4 matrix"
        )

    def inverse(self) -> Pose:
        """The inverse motion ``a_from_b``: rotation ``R^T``, translation ``-R^T t``."""
        frames = None if self._frames is None else (self._frames[1], self._frames[0])
        # A single float64 NumPy pose: the compiled kernel (None otherwise).
        lie = so3._fast_rooms.lie
        if lie is not None and (pair := lie.inverse(self._rotation, self._translation)) is not None:
            return Pose._trusted(pair[0], pair[1], frames)
        xp = self._xp
        rotation_t = xp.matrix_transpose(self._rotation)
        return Pose._trusted(rotation_t, -_matvec(xp, rotation_t, self._translation), frames)

    def matrix(self):
        """Homogeneous matrices, shape (..., 4, 4)."""
        xp = self._xp
        top = xp.concat([self._rotation, self._translation[..., None]], axis=-1)
        bottom = xp.zeros(self.shape + (1, 4), dtype=self.dtype, device=_device(self._translation))
        bottom = xp.where(
            xp.arange(4, device=_device(self._translation)) == 3, xp.ones_like(bottom), bottom
        )
        return xp.concat([top, bottom], axis=-2)

    def apply(self, points: Any, *, check_finite: bool = True):
        """Map points from the pose's ``from`` frame to its ``to`` frame.

        Parameters
        ----------
        points : array_like, shape (..., N, 3)
            Points in the ``from`` frame (``points_a`` for ``b_from_a``).
            Their batch axes broadcast with the pose's.
        check_finite : bool
            Refuse NaN and infinities (skip for speed on trusted data).

        Returns
        -------
        ndarray or Tensor, shape broadcast(pose.shape, points.shape[:-2]) + (N, 3)
            ``points_b = R @ points_a + t``.
        """
        # A single float64 NumPy pose and up to 16 float64 points (N, 3): the compiled kernel,
        # which returns None for anything else (or non-finite values, with check_finite).
        lie = so3._fast_rooms.lie
        if lie is not None:
            moved = lie.apply(self._rotation, self._translation, points, check_finite)
            if moved is not None:
                return moved
        xp, (rotation, translation, points), _ = as_float_arrays(
            {
                "rotation": (self._rotation, None),
                "translation": (self._translation, None),
                "points": (points, "(..., N, 3)"),
            },
            check_finite=check_finite,
        )
        return _apply(xp, rotation, translation, points)

    def rotate(self, vectors: Any, *, check_finite: bool = True):
        """Rotate direction vectors (..., N, 3), without translating them (rays, normals)."""
        xp, (rotation, vectors), _ = as_float_arrays(
            {"rotation": (self._rotation, None), "vectors": (vectors, "(..., N, 3)")},
            check_finite=check_finite,
        )
        return xp.matrix_transpose(rotation @ xp.matrix_transpose(vectors))

    # Comparison and interpolation ---------------------------------------------

    def rotation_angle_to(self, other: Pose):
        """Angle in radians of the rotation between the two poses, shape (...)."""
        xp = _backend.namespace(self._rotation, other._rotation)
        r1, _, r2, _ = _same_backend(
            xp, self._rotation, self._translation, other._rotation, other._translation
        )
        return so3.rotation_angle(xp.matrix_transpose(r1) @ r2, assume_valid=True)

    def translation_distance_to(self, other: Pose):
        """Euclidean distance between the two translations, shape (...)."""
        xp = _backend.namespace(self._translation, other._translation)
        _, t1, _, t2 = _same_backend(
            xp, self._rotation, self._translation, other._rotation, other._translation
        )
        return xp.linalg.vector_norm(t1 - t2, axis=-1)

    def isclose(self, other: Pose, *, rot_atol_rad: float = 1e-9, trans_atol: float = 1e-9):
        """Per batch element: angle <= ``rot_atol_rad`` and distance <= ``trans_atol``."""
        return (self.rotation_angle_to(other) <= rot_atol_rad) & (
            self.translation_distance_to(other) <= trans_atol
        )

    def allclose(
        self, other: Pose, *, rot_atol_rad: float = 1e-9, trans_atol: float = 1e-9
    ) -> bool:
        """True when every batch element is close (see :meth:`isclose`) and the frames agree."""
        if self._frames != other._frames:
            return False
        xp = _backend.namespace(self._translation, other._translation)
        return bool(xp.all(self.isclose(other, rot_atol_rad=rot_atol_rad, trans_atol=trans_atol)))

    def interpolate(self, other: Pose, fraction: Any) -> Pose:
        """Poses between ``self`` (fraction 0) and ``other`` (fraction 1).

        The rotation follows the geodesic of SO(3) (slerp:
        ``R0 @ exp(f * log(R0^T R1))``) and the translation the straight line,
        so a camera's centre does not bulge off the line between its two
        positions as it would under SE(3)'s screw motion. ``fraction`` may be
        an array whose shape broadcasts with the poses' batch shape; values
        outside [0, 1] extrapolate.

        Examples
        --------
        >>> import numpy as np
        >>> start = Pose.identity()
        >>> end = Pose.from_rvec_tvec([0.0, 0.0, np.pi / 2], [2.0, 0.0, 0.0])
        >>> middle = start.interpolate(end, 0.5)
        >>> middle.translation, float(np.degrees(middle.rotation_angle_to(start)).round(9))
        (array([1., 0., 0.]), 45.0)
        """
        if self._frames != other._frames:
            raise ValueError(
                f"cannot interpolate {_pose_name(self._frames)} with {_pose_name(other._frames)}"
            )
        xp, (r0, t0, r1, t1, fraction), _ = as_float_arrays(
            {
                "rotation": (self._rotation, None),
                "translation": (self._translation, None),
                "other_rotation": (other._rotation, None),
                "other_translation": (other._translation, None),
                "fraction": (fraction, None),
            }
        )
        delta = so3.log(xp.matrix_transpose(r0) @ r1, assume_valid=True)
        f = fraction[..., None]
        rotation = r0 @ so3.exp(f * delta)
        translation = (1 - f) * t0 + f * t1
        shape = _broadcast_batch(xp, rotation, translation)
        return Pose._trusted(
            xp.broadcast_to(rotation, shape + (3, 3)),
            xp.broadcast_to(translation, shape + (3,)),
            self._frames,
        )

    def __repr__(self) -> str:
        name = _pose_name(self._frames)
        if self.shape:
            return f"Pose({name}, shape={self.shape}, dtype={self.dtype})"
        rvec, tvec = self.to_rvec_tvec()
        rvec, tvec = _backend.to_numpy(rvec), _backend.to_numpy(tvec)
        rot = ", ".join(f"{x:.6g}" for x in rvec)
        trans = ", ".join(f"{x:.6g}" for x in tvec)
        return f"Pose({name}, rotvec=[{rot}], translation=[{trans}])"


# Helpers ----------------------------------------------------------------------


def _device(array):
    return array.device if _backend.is_torch(array) else None


def _broadcast_batch(xp, rotation, translation) -> tuple[int, ...]:
    return broadcast_batch({"rotation": rotation.shape[:-2], "translation": translation.shape[:-1]})


def _matvec(xp, matrix, vector):
    """``matrix @ vector`` over batches: (..., 3, 3) and (..., 3) -> (..., 3)."""
    return (matrix @ vector[..., None])[..., 0]


def _apply(xp, rotation, translation, points):
    """``R @ p + t`` for row vectors (..., N, 3), written ``(R @ P^T)^T + t``.

    That order hands BLAS one (3, 3) x (3, N) product, which NumPy computes
    about twice as fast as the (N, 3) x (3, 3) product of ``P @ R^T``.
    """
    return xp.matrix_transpose(rotation @ xp.matrix_transpose(points)) + translation[..., None, :]


def _same_backend(xp, *arrays):
    dtype = _backend.float_dtype(xp, *arrays)
    device = next((a.device for a in arrays if _backend.is_torch(a)), None)
    return tuple(_backend.convert(a, xp, dtype, device) for a in arrays)


def _squeeze_opencv_column(value: Any) -> Any:
    """Accept OpenCV's (3, 1) column vectors as (3,)."""
    shape = getattr(value, "shape", None)
    if shape is not None and tuple(shape) == (3, 1):
        return value[:, 0]
    return value

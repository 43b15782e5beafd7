"""Rotations in 3-D, the group SO(3): exp/log, conversions, Jacobians.

Lives here: the rotation-vector exponential and logarithm (Rodrigues), conversions
between rotation matrices, rotation vectors, Hamilton quaternions (``wxyz`` and ``xyzw``,
the order always in the name) and Euler angles, the Jacobians of ``exp``, the geodesic
angle, the projection onto SO(3) and the rotation check. Rigid motions live in
``lie/se3.py``. ``p_b = R @ p_a`` for a rotation ``b_from_a``; rotation vectors are
``angle * axis`` in radians. NumPy and torch alike; torch gradients stay finite at 0.

See docs/conventions.md, "The rotations module" (conventions and numerical notes).
"""

from __future__ import annotations

import math

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_array, as_float_arrays, check_shape

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "matrix_from_rotvec",
    "rotvec_from_matrix",
    "matrix_from_quat_wxyz",
    "quat_wxyz_from_matrix",
    "matrix_from_quat_xyzw",
    "quat_xyzw_from_matrix",
    "quat_wxyz_from_rotvec",
    "rotvec_from_quat_wxyz",
    "quat_wxyz_from_xyzw",
    "quat_xyzw_from_wxyz",
    "quat_multiply_wxyz",
    "matrix_from_euler_extrinsic",
    "matrix_from_euler_intrinsic",
    "euler_extrinsic_from_matrix",
    "euler_intrinsic_from_matrix",
    "left_jacobian",
    "right_jacobian",
    "left_jacobian_inverse",
    "right_jacobian_inverse",
    "rotation_angle",
    "project_to_so3",
    "check_rotation_matrix",
    "rotation_matrix_tolerance",
]

# --------------------------------------------------------------------------------------
# Series thresholds (squared angle u = t**2) and coefficients.
#
# sin(t)/t, (1 - cos t)/t**2 (as 2 (sin(t/2)/t)**2), sin(t/2)/t and cos(t/2) have no
# cancellation in closed form, and neither have the gradients torch takes of them at the
# scale they enter R (the error of d/dt sin(t)/t, eps/t, multiplies entries of size t);
# only 0/0 at t = 0 needs a series. Below u = 1e-8 (t < 1e-4) two terms are exact to
# rounding: the first dropped term is below 1e-18 (u**2/120 for sin(t)/t).
_SMALL_U = 1e-8
_SINC = (1.0, -1.0 / 6)  # sin(t)/t
_COSC = (1.0 / 2, -1.0 / 24)  # (1 - cos t)/t**2
_HALF_SINC = (1.0 / 2, -1.0 / 48)  # sin(t/2)/t
_HALF_COS = (1.0, -1.0 / 8)  # cos(t/2)
# (t - sin t)/t**3 and 1/t**2 - cot(t/2)/(2t) lose about eps/u to cancellation in
# closed form, so they use their series up to u = 0.25 (t = 0.5), where the closed
# form's relative error is below 1e-14; eight terms keep the dropped term below 2e-18.
_JAC_U = 0.25
_SINC3 = tuple((-1.0) ** n / math.factorial(2 * n + 3) for n in range(8))  # (t - sin t)/t^3
# 1/t^2 - cot(t/2)/(2t) = sum_{n>=1} |B_2n| t^(2n-2) / (2n)!  (Bernoulli numbers B_2n)
_BERNOULLI_2N = (1 / 6, 1 / 30, 1 / 42, 1 / 30, 5 / 66, 691 / 2730, 7 / 6, 3617 / 510)
_COTC = tuple(b / math.factorial(2 * n + 2) for n, b in enumerate(_BERNOULLI_2N))
# log: angle/sin(angle) = atan(s/c)/s for c > 0, as a series in r = s^2/c^2:
# (1 - r/3 + r^2/5 - r^3/7 + r^4/9)/c, used for s^2 < 1e-4 and c > 0.5 (r < 4e-4, the
# dropped term r^5/11 is below 1e-18).
_LOG_SMALL_U = 1e-4
_ATANC = (1.0, -1.0 / 3, 1.0 / 5, -1.0 / 7, 1.0 / 9)

# Orthonormality tolerance of check_rotation_matrix, by dtype: max |R^T R - I|.
# float64: 1e-6 accepts matrices that were stored as text with ~7 significant digits
# or composed from thousands of products (error ~ sqrt(n) * 1e-16), and still refuses
# anything that is not a rotation (a scaled, sheared or transposed-and-scaled matrix,
# an intrinsic matrix). float32: its rounding is 6e-8 per entry and grows over a chain
# of products, so the bound is 1e-4.
_TOLERANCE = {"float64": 1e-6, "float32": 1e-4}

_AXES = "xyz"


class _LazyFastRooms:
    """``camgeo._compiled.fast``, imported on first use (``import camgeo.lie`` stays light).

    The first lookup replaces this module's ``_fast_rooms`` by ``_compiled.fast`` itself,
    so that the single-item fast paths pay one attribute lookup from then on.
    """

    def __getattr__(self, room):
        global _fast_rooms
        # imported here, not at the top: import camgeo.lie loads no more (tests/test_layers.py)
        from camgeo import _compiled

        _fast_rooms = _compiled.fast
        return getattr(_fast_rooms, room)


_fast_rooms = _LazyFastRooms()


def _poly(u, coeffs):
    """Horner evaluation of sum_k coeffs[k] * u**k."""
    result = coeffs[-1]
    for coeff in reversed(coeffs[:-1]):
        result = result * u + coeff
    return result


def _components(xp, vectors):
    return vectors[..., 0], vectors[..., 1], vectors[..., 2]


def _stack(xp, entries, tail):
    """Stack scalar fields of one batch shape into an array ending in ``tail``."""
    stacked = xp.stack(entries, axis=-1)
    return xp.reshape(stacked, (*stacked.shape[:-1], *tail))


def _entries(matrix):
    """The nine entries of ``(..., 3, 3)`` as ``(...,)`` views, row by row."""
    return [matrix[..., i, j] for i in range(3) for j in range(3)]


def _compose(xp, x, y, z, diag, skew, outer):
    """``diag * I + skew * hat(v) + outer * v v^T`` for ``v = (x, y, z)``: 9 fields.

    A generator, so that the NumPy path writes each entry and frees it before the next
    (fewer live temporaries; see ``_map``).
    """
    ox, oy = outer * x, outer * y
    oxy, oxz, oyz = ox * y, ox * z, oy * z
    sx, sy, sz = skew * x, skew * y, skew * z
    yield diag + ox * x
    yield oxy - sz
    yield oxz + sy
    yield oxy + sz
    yield diag + oy * y
    yield oyz - sx
    yield oxz - sy
    yield oyz + sx
    yield diag + outer * z * z


def _angle_terms(xp, u):
    """``(small, safe_t)``: the small-angle mask and sqrt(u) with u replaced by 1 there."""
    small = u < _SMALL_U
    return small, xp.sqrt(xp.where(small, 1.0, u))


def _sinc_cosc(xp, u):
    """``sin(t)/t`` and ``(1 - cos t)/t**2`` of ``t = sqrt(u)``, stable at 0."""
    small, t = _angle_terms(xp, u)
    half_sinc = xp.sin(0.5 * t) / t  # sin(t/2)/t
    sinc = xp.where(small, _poly(u, _SINC), xp.sin(t) / t)
    cosc = xp.where(small, _poly(u, _COSC), 2.0 * half_sinc * half_sinc)
    return sinc, cosc


def _squared_norm(x, y, z):
    return x * x + y * y + z * z


def _validated(name, value, spec):
    return as_float_array(name, value, spec)


# Rotations per block on the NumPy path. A few dozen elementwise passes over 100,000
# rotations make temporaries of 800 kB each, which malloc maps and the kernel zeroes
# afresh on every call; in blocks of 8192 they are 64 kB, stay in cache and are reused,
# and each block's fields are written straight into the output. That halves the time
# at N = 100,000 (benchmarks/bench_geometry.py). Torch runs the whole batch at once.
_BLOCK = 8192


def _map(xp, fn, array, core, tail):
    """Evaluate ``fn(xp, array)`` (a list of fields) into an array of shape ``batch + tail``.

    ``array`` has shape ``batch + (core dims)``; ``fn`` returns the ``prod(tail)``
    output fields in C order, each of the batch shape. Torch stacks them; NumPy
    evaluates ``fn`` over blocks of the flattened batch (the same maths, a smaller
    working set) and writes the fields into one preallocated array (never a scalar).
    """
    if _backend.is_torch(array):
        return _stack(xp, list(fn(xp, array)), tail)
    batch = array.shape[: array.ndim - core]
    count = math.prod(batch)
    flat = np.reshape(array, (count, *array.shape[array.ndim - core :]))
    out = np.empty((count, math.prod(tail)), dtype=array.dtype)
    for start in range(0, count, _BLOCK):
        stop = start + _BLOCK
        for k, field in enumerate(fn(xp, flat[start:stop])):
            out[start:stop, k] = field
    return np.reshape(out, (*batch, *tail))


# --------------------------------------------------------------------------------------
# Rotation-matrix check


def rotation_matrix_tolerance(dtype) -> float:
    """The orthonormality tolerance ``max |R^T R - I|`` that rotation checks use.

    Parameters
    ----------
    dtype : NumPy or torch floating dtype
        The dtype of the matrices checked.

    Returns
    -------
    tolerance : float
        1e-6 for float64 (accepts matrices stored with ~7 significant digits
        or composed thousands of times; refuses scaled, sheared or otherwise
        wrong matrices); 1e-4 for float32 (its rounding grows over a chain of
        products from 6e-8 per entry).

    Examples
    --------
    >>> rotation_matrix_tolerance(np.float64), rotation_matrix_tolerance(np.float32)
    (1e-06, 0.0001)
    """
    text = str(dtype).removeprefix("torch.")
    return _TOLERANCE.get(text, _TOLERANCE["float64"])


def _defects(xp, matrix):
    """The fields ``max |R^T R - I|`` and ``det R`` of each matrix."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _entries(matrix)
    g00 = r00 * r00 + r10 * r10 + r20 * r20 - 1.0
    g11 = r01 * r01 + r11 * r11 + r21 * r21 - 1.0
    g22 = r02 * r02 + r12 * r12 + r22 * r22 - 1.0
    g01 = r00 * r01 + r10 * r11 + r20 * r21
    g02 = r00 * r02 + r10 * r12 + r20 * r22
    g12 = r01 * r02 + r11 * r12 + r21 * r22
    error = xp.abs(g00)
    for entry in (g11, g22, g01, g02, g12):
        error = xp.maximum(error, xp.abs(entry))
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    return [error, det]


def check_rotation_matrix(name, matrix, *, xp=None) -> None:
    """Raise a ValueError naming ``name`` unless every matrix is a rotation.

    The public functions that read rotation matrices call this unless given
    ``assume_valid=True``; ``Pose`` calls it too. It reads the values only
    (no gradient flows through it).

    Parameters
    ----------
    name : str
        The argument's name, used in the message.
    matrix : array_like, shape (..., 3, 3)
        Matrices, usually as the validation helpers return them (a NumPy
        array or a torch tensor; anything else is read with NumPy).
    xp : namespace, optional
        The array namespace of ``matrix``; found from it when omitted.

    Raises
    ------
    ValueError
        If the shape is not ``(..., 3, 3)``, if any matrix is not orthonormal
        within :func:`rotation_matrix_tolerance` of its dtype
        (``max |R^T R - I|``), or if its determinant is not positive
        (a reflection). The message gives the worst deviation and how many
        matrices fail; :func:`project_to_so3` repairs such matrices.

    Examples
    --------
    >>> check_rotation_matrix("matrix", np.eye(3))
    >>> check_rotation_matrix("matrix", np.diag([1.0, 1.0, 1.03]))
    Traceback (most recent call last):
    ...
    ValueError: matrix must be a rotation matrix (orthonormal, det +1); got max |R^T R - I| = 6.1e-02 (tolerance 1e-06 for float64); project_to_so3 gives the nearest rotation
    """  # noqa: E501
    if _backend.is_torch(matrix):
        matrix = matrix.detach()
    elif not isinstance(matrix, np.ndarray):
        matrix = np.asarray(matrix, dtype=np.float64)
    check_shape(name, tuple(matrix.shape), "(..., 3, 3)")
    if xp is None:
        xp = _backend.namespace(matrix)
    defects = _map(xp, _defects, matrix, 2, (2,))
    error, det = defects[..., 0], defects[..., 1]
    tolerance = rotation_matrix_tolerance(matrix.dtype)
    # Written so that NaN fails too (for callers that skipped the finiteness check).
    not_orthonormal = ~(error <= tolerance)
    reflection = ~(det > 0)
    bad = not_orthonormal | reflection
    if not bool(xp.any(bad)):
        return
    count = int(xp.sum(xp.astype(bad, xp.int64)))
    total = math.prod(tuple(matrix.shape[:-2]))
    where = f" in {count} of {total} matrices" if total > 1 else ""
    dtype = str(matrix.dtype).removeprefix("torch.")
    if bool(xp.any(not_orthonormal)):
        worst = float(xp.max(error))
        got = f"max |R^T R - I| = {worst:.1e} (tolerance {tolerance:.0e} for {dtype})"
    else:
        worst = float(xp.min(det))
        got = f"det = {worst:.3g} (a reflection)"
    raise ValueError(
        f"{name} must be a rotation matrix (orthonormal, det +1); got {got}{where}; "
        "project_to_so3 gives the nearest rotation"
    )


def _rotation_argument(name, matrix, assume_valid):
    xp, matrix = _validated(name, matrix, "(..., 3, 3)")
    if not assume_valid:
        check_rotation_matrix(name, matrix, xp=xp)
    return xp, matrix


# --------------------------------------------------------------------------------------
# hat / vee


def hat(vectors):
    """The skew-symmetric matrix of a 3-vector: ``hat(v) @ w == cross(v, w)``.

    Parameters
    ----------
    vectors : array_like, shape (..., 3)
        Any 3-vectors (rotation vectors, angular velocities); any unit.

    Returns
    -------
    matrices : array, shape (..., 3, 3)
        ``[[0, -z, y], [z, 0, -x], [-y, x, 0]]``, same backend and dtype.

    Examples
    --------
    >>> hat([1.0, 2.0, 3.0])
    array([[ 0., -3.,  2.],
           [ 3.,  0., -1.],
           [-2.,  1.,  0.]])
    """
    xp, vectors = _validated("vectors", vectors, "(..., 3)")
    return _stack(xp, _hat_fields(xp, vectors), (3, 3))


def _hat_fields(xp, vectors):
    x, y, z = _components(xp, vectors)
    zero = xp.zeros_like(x)
    return [zero, -z, y, z, zero, -x, -y, x, zero]


def vee(matrices):
    """The 3-vector of a skew-symmetric matrix, the inverse of :func:`hat`.

    Parameters
    ----------
    matrices : array_like, shape (..., 3, 3)
        Skew-symmetric matrices. A matrix that is not skew-symmetric gives the
        vector of its skew-symmetric part ``(M - M^T) / 2`` (no error).

    Returns
    -------
    vectors : array, shape (..., 3)
        ``(M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]) / 2``.

    Examples
    --------
    >>> vee(hat([1.0, 2.0, 3.0]))
    array([1., 2., 3.])
    """
    xp, matrices = _validated("matrices", matrices, "(..., 3, 3)")
    m = matrices
    return xp.stack(
        [
            0.5 * (m[..., 2, 1] - m[..., 1, 2]),
            0.5 * (m[..., 0, 2] - m[..., 2, 0]),
            0.5 * (m[..., 1, 0] - m[..., 0, 1]),
        ],
        axis=-1,
    )


# --------------------------------------------------------------------------------------
# exp / log


def _exp(xp, rotvec):
    x, y, z = _components(xp, rotvec)
    u = _squared_norm(x, y, z)
    sinc, cosc = _sinc_cosc(xp, u)
    return _compose(xp, x, y, z, 1.0 - cosc * u, sinc, cosc)


def exp(rotvec):
    """Rotation matrices from rotation vectors (Rodrigues' formula).

    Parameters
    ----------
    rotvec : array_like, shape (..., 3)
        Rotation vectors ``angle * axis``, angle in radians (any magnitude;
        the right-hand rule gives the sense).

    Returns
    -------
    matrix : array, shape (..., 3, 3)
        ``R = I + sin(t)/t K + (1 - cos t)/t^2 K^2`` with ``K = hat(rotvec)``,
        ``t = |rotvec|``; same backend and dtype (integers become float64).

    Raises
    ------
    ValueError
        If ``rotvec`` does not end in 3 or is not finite.

    Notes
    -----
    ``(1 - cos t)/t^2`` is evaluated as ``(sin(t/2)/(t/2))^2 / 2``, which has no
    cancellation; both ratios switch to their Taylor series for ``t < 1e-4``,
    so the result and its gradient are accurate to rounding at and near 0.
    Also available as :data:`matrix_from_rotvec`.

    Examples
    --------
    >>> exp([0.0, 0.0, np.pi / 2]).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    # One finite float64 ndarray (3,): the compiled kernel, the same formula (None otherwise).
    lie = _fast_rooms.lie
    if lie is not None and (matrix := lie.exp(rotvec)) is not None:
        return matrix
    xp, rotvec = _validated("rotvec", rotvec, "(..., 3)")
    return _map(xp, _exp, rotvec, 1, (3, 3))


def _skew_and_angle(xp, entries):
    """``(vx, vy, vz)`` = vee of the skew part (sin(t) * axis), cos(t), sin(t)^2, t."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = entries
    vx = 0.5 * (r21 - r12)
    vy = 0.5 * (r02 - r20)
    vz = 0.5 * (r10 - r01)
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    u = _squared_norm(vx, vy, vz)
    positive = u > 0
    s = xp.where(positive, xp.sqrt(xp.where(positive, u, xp.ones_like(u))), xp.zeros_like(u))
    return (vx, vy, vz), c, u, s, xp.atan2(s, c)


def _angle(xp, matrix):
    return [_skew_and_angle(xp, _entries(matrix))[-1]]


def _log(xp, matrix):
    entries = _entries(matrix)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = entries
    (vx, vy, vz), c, u, s, angle = _skew_and_angle(xp, entries)
    one = xp.ones_like(u)

    # Away from pi: rotvec = angle / sin(angle) * v, with the series near 0.
    small = (u < _LOG_SMALL_U) & (c > 0.5)
    c_safe = xp.where(small, c, one)
    ratio = _poly(u / (c_safe * c_safe), _ATANC) / c_safe
    regular = c >= 0
    s_safe = xp.where(regular & ~small & (s > 0), s, one)
    factor = xp.where(small, ratio, angle / s_safe)

    # Near pi (c < 0): R + R^T - 2c I = 2 (1 - c) a a^T; take its column with the
    # largest diagonal entry (its norm is at least 2 (1 - c) / sqrt(3) >= 1.15), the
    # sign from the skew part v = sin(angle) a.
    d0, d1, d2 = 2.0 * (r00 - c), 2.0 * (r11 - c), 2.0 * (r22 - c)
    s01, s02, s12 = r01 + r10, r02 + r20, r12 + r21
    pick0 = (r00 >= r11) & (r00 >= r22)
    pick1 = ~pick0 & (r11 >= r22)
    ax = xp.where(pick0, d0, xp.where(pick1, s01, s02))
    ay = xp.where(pick0, s01, xp.where(pick1, d1, s12))
    az = xp.where(pick0, s02, xp.where(pick1, s12, d2))
    norm2 = xp.where(regular, one, _squared_norm(ax, ay, az))
    flip = (ax * vx + ay * vy + az * vz) < 0
    scale = xp.where(flip, -angle, angle) / xp.sqrt(norm2)

    return [
        xp.where(regular, factor * vx, scale * ax),
        xp.where(regular, factor * vy, scale * ay),
        xp.where(regular, factor * vz, scale * az),
    ]


def log(matrix, *, assume_valid=False):
    """Rotation vectors from rotation matrices, the inverse of :func:`exp`.

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Rotation matrices.
    assume_valid : bool, default False
        Skip the check that ``matrix`` is a rotation (see
        :func:`check_rotation_matrix`).

    Returns
    -------
    rotvec : array, shape (..., 3)
        ``angle * axis`` with angle in ``[0, pi]`` radians; same backend and
        dtype. At exactly ``pi``, ``rotvec`` and ``-rotvec`` are the same
        rotation and either may be returned.

    Raises
    ------
    ValueError
        If ``matrix`` is not ``(..., 3, 3)``, not finite, or (unless
        ``assume_valid``) not a rotation.

    Notes
    -----
    The angle is ``atan2(|v|, (tr R - 1) / 2)`` with ``v = vee(R - R^T) / 2 =
    sin(angle) axis``, accurate at 0 and at pi. For angles up to ``pi / 2``,
    ``rotvec = angle / sin(angle) v`` (a series near 0). Beyond, dividing by
    ``sin(angle)`` would lose the axis near pi, so the axis is read from the
    symmetric part ``R + R^T = 2 cos(angle) I + 2 (1 - cos(angle)) a a^T`` (its
    column with the largest diagonal entry) and its sign from ``v``. Also
    available as :data:`rotvec_from_matrix`.

    Examples
    --------
    >>> log(exp([0.1, -0.2, 0.3]))
    array([ 0.1, -0.2,  0.3])
    >>> log(np.diag([1.0, -1.0, -1.0]))
    array([3.14159265, 0.        , 0.        ])
    """
    # One finite float64 ndarray (3, 3) that passes the rotation check (unless assume_valid):
    # the compiled kernel, the same formula (None otherwise, and the checks below raise).
    lie = _fast_rooms.lie
    if lie is not None and (rotvec := lie.log(matrix, assume_valid)) is not None:
        return rotvec
    xp, matrix = _rotation_argument("matrix", matrix, assume_valid)
    return _map(xp, _log, matrix, 2, (3,))


matrix_from_rotvec = exp
rotvec_from_matrix = log


def rotation_angle(matrix, *, assume_valid=False):
    """The geodesic angle of rotation matrices (the norm of their rotation vector).

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Rotation matrices. For the angle between two rotations ``R1`` and
        ``R2``, pass ``R1^T @ R2``.
    assume_valid : bool, default False
        Skip the rotation check (see :func:`check_rotation_matrix`).

    Returns
    -------
    angle : array, shape (...,)
        Radians in ``[0, pi]``.

    Notes
    -----
    ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``: accurate to rounding at 0
    and at pi, where ``acos((tr R - 1) / 2)`` loses half the digits. The
    gradient is finite everywhere (zero at the identity, where the angle has
    a kink).

    Examples
    --------
    >>> rotation_angle(exp([0.0, 0.3, 0.4]))
    array(0.5)
    """
    xp, matrix = _rotation_argument("matrix", matrix, assume_valid)
    return _map(xp, _angle, matrix, 2, ())


# --------------------------------------------------------------------------------------
# Quaternions (Hamilton, scalar first in the wxyz functions)


def _normalized_quaternion(name, value):
    """Validate a quaternion argument; return ``(xp, quat, squared_norm)``."""
    xp, quat = _validated(name, value, "(..., 4)")
    norm2 = xp.sum(quat * quat, axis=-1)
    zero = norm2 == 0
    if bool(xp.any(zero)):
        count = int(xp.sum(xp.astype(zero, xp.int64)))
        raise ValueError(
            f"{name} must have a nonzero norm to represent a rotation; "
            f"got {count} quaternion{'s' if count > 1 else ''} of norm 0"
        )
    return xp, quat, norm2


def _matrix_from_quat_wxyz(xp, quat):
    return _matrix_from_quat(xp, *(quat[..., k] for k in range(4)))


def _matrix_from_quat_xyzw(xp, quat):
    x, y, z, w = (quat[..., k] for k in range(4))
    return _matrix_from_quat(xp, w, x, y, z)


def _matrix_from_quat(xp, w, x, y, z):
    # R of q / |q|, with the normalization folded into the factor 2 / |q|^2 (no sqrt).
    s = 2.0 / (w * w + _squared_norm(x, y, z))
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    entries = [
        1.0 - yy - zz,
        xy - wz,
        xz + wy,
        xy + wz,
        1.0 - xx - zz,
        yz - wx,
        xz - wy,
        yz + wx,
        1.0 - xx - yy,
    ]
    return entries


def matrix_from_quat_wxyz(quat_wxyz):
    """Rotation matrices from Hamilton quaternions stored scalar first.

    Parameters
    ----------
    quat_wxyz : array_like, shape (..., 4)
        ``(w, x, y, z)``; normalized here (any nonzero norm), ``q`` and
        ``-q`` give the same matrix.

    Returns
    -------
    matrix : array, shape (..., 3, 3)
        The rotation ``R`` with ``R p = q p q*``.

    Raises
    ------
    ValueError
        If the shape does not end in 4, a value is not finite, or a
        quaternion has norm 0.

    Examples
    --------
    >>> matrix_from_quat_wxyz([0.0, 0.0, 0.0, 2.0])
    array([[-1.,  0.,  0.],
           [ 0., -1.,  0.],
           [ 0.,  0.,  1.]])
    """
    xp, quat, _ = _normalized_quaternion("quat_wxyz", quat_wxyz)
    return _map(xp, _matrix_from_quat_wxyz, quat, 1, (3, 3))


def matrix_from_quat_xyzw(quat_xyzw):
    """Rotation matrices from quaternions stored scalar last (SciPy, ROS).

    :func:`matrix_from_quat_wxyz` of ``(w, x, y, z)``, for ``quat_xyzw``
    (array_like, shape ``(..., 4)``) holding ``(x, y, z, w)``: the same result
    (an array of shape ``(..., 3, 3)``) and the same ``ValueError``.

    Examples
    --------
    >>> matrix_from_quat_xyzw([0.0, 2.0, 0.0, 0.0])
    array([[-1.,  0.,  0.],
           [ 0.,  1.,  0.],
           [ 0.,  0., -1.]])
    """
    xp, quat, _ = _normalized_quaternion("quat_xyzw", quat_xyzw)
    return _map(xp, _matrix_from_quat_xyzw, quat, 1, (3, 3))


def _canonical(xp, w, x, y, z):
    """Flip ``q`` to ``w > 0``; at ``w == 0`` the first nonzero of x, y, z positive."""
    flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    return [xp.where(flip, -part, part) for part in (w, x, y, z)]


def _quat_from_matrix(xp, matrix):
    """Unit quaternions ``[w, x, y, z]`` (canonical, w >= 0), Shepperd's method."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _entries(matrix)
    trace = r00 + r11 + r22
    # Each candidate is 4 q_k q for one component k; the one with the largest q_k^2
    # (the largest of trace, r00, r11, r22) has norm 4 |q_k| >= 2, so dividing by its
    # norm never loses digits.
    pick_w = (trace >= r00) & (trace >= r11) & (trace >= r22)
    pick_x = ~pick_w & (r00 >= r11) & (r00 >= r22)
    pick_y = ~pick_w & ~pick_x & (r11 >= r22)
    ws, xs, ys = r21 - r12, r02 - r20, r10 - r01
    s01, s02, s12 = r01 + r10, r02 + r20, r12 + r21
    candidates = [
        (1.0 + trace, ws, xs, ys),
        (ws, 1.0 + r00 - r11 - r22, s01, s02),
        (xs, s01, 1.0 - r00 + r11 - r22, s12),
        (ys, s02, s12, 1.0 - r00 - r11 + r22),
    ]
    parts = []
    for k in range(4):
        parts.append(
            xp.where(
                pick_w,
                candidates[0][k],
                xp.where(
                    pick_x, candidates[1][k], xp.where(pick_y, candidates[2][k], candidates[3][k])
                ),
            )
        )
    inverse_norm = 1.0 / xp.sqrt(_squared_norm(*parts[1:]) + parts[0] * parts[0])
    return _canonical(xp, *(part * inverse_norm for part in parts))


def _quat_xyzw_from_matrix(xp, matrix):
    w, x, y, z = _quat_from_matrix(xp, matrix)
    return [x, y, z, w]


def quat_wxyz_from_matrix(matrix, *, assume_valid=False):
    """Unit Hamilton quaternions, scalar first, from rotation matrices.

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Rotation matrices.
    assume_valid : bool, default False
        Skip the rotation check (see :func:`check_rotation_matrix`).

    Returns
    -------
    quat_wxyz : array, shape (..., 4)
        ``(w, x, y, z)`` of unit norm, canonical: ``w >= 0`` (at ``w == 0``,
        the first nonzero of ``x, y, z`` is positive).

    Notes
    -----
    Shepperd's method: of the four expressions of ``4 q_k q`` in the matrix
    entries, the one of the largest component is used, so no branch loses
    precision (Shepperd, "Quaternion from rotation matrix", J. Guidance and
    Control 1(3), 1978).

    Examples
    --------
    >>> quat_wxyz_from_matrix(np.diag([-1.0, -1.0, 1.0]))
    array([0., 0., 0., 1.])
    """
    xp, matrix = _rotation_argument("matrix", matrix, assume_valid)
    return _map(xp, _quat_from_matrix, matrix, 2, (4,))


def quat_xyzw_from_matrix(matrix, *, assume_valid=False):
    """Unit quaternions, scalar last (SciPy, ROS), from rotation matrices.

    :func:`quat_wxyz_from_matrix` reordered to ``(x, y, z, w)``: the same
    arguments, canonical form and method; the result has shape ``(..., 4)``.

    Examples
    --------
    >>> quat_xyzw_from_matrix(np.diag([-1.0, -1.0, 1.0]))
    array([0., 0., 1., 0.])
    """
    xp, matrix = _rotation_argument("matrix", matrix, assume_valid)
    return _map(xp, _quat_xyzw_from_matrix, matrix, 2, (4,))


def quat_wxyz_from_rotvec(rotvec):
    """Unit Hamilton quaternions, scalar first, from rotation vectors.

    Parameters
    ----------
    rotvec : array_like, shape (..., 3)
        ``angle * axis``, radians.

    Returns
    -------
    quat_wxyz : array, shape (..., 4)
        ``(cos(t/2), sin(t/2) axis)``, ``t = |rotvec|``. It has ``w >= 0`` for
        angles up to ``pi``; beyond, ``w < 0`` (the map is kept smooth rather
        than canonical).

    Examples
    --------
    >>> quat_wxyz_from_rotvec([np.pi, 0.0, 0.0]).round(12)
    array([0., 1., 0., 0.])
    """
    xp, rotvec = _validated("rotvec", rotvec, "(..., 3)")
    return _map(xp, _quat_from_rotvec, rotvec, 1, (4,))


def _quat_from_rotvec(xp, rotvec):
    x, y, z = _components(xp, rotvec)
    u = _squared_norm(x, y, z)
    small, t = _angle_terms(xp, u)
    half_sinc = xp.where(small, _poly(u, _HALF_SINC), xp.sin(0.5 * t) / t)
    w = xp.where(small, _poly(u, _HALF_COS), xp.cos(0.5 * t))
    return [w, half_sinc * x, half_sinc * y, half_sinc * z]


def rotvec_from_quat_wxyz(quat_wxyz):
    """Rotation vectors from Hamilton quaternions stored scalar first.

    Parameters
    ----------
    quat_wxyz : array_like, shape (..., 4)
        ``(w, x, y, z)``; normalized here (any nonzero norm); ``q`` and ``-q``
        give the same result.

    Returns
    -------
    rotvec : array, shape (..., 3)
        ``angle * axis``, angle in ``[0, pi]`` radians.

    Raises
    ------
    ValueError
        If the shape does not end in 4, a value is not finite, or a
        quaternion has norm 0.

    Notes
    -----
    ``angle = 2 atan2(|v|, |w|)`` for the vector part ``v``; the ratio
    ``angle / |v|`` uses its series in ``|v|^2 / w^2`` near 0.

    Examples
    --------
    >>> rotvec_from_quat_wxyz([-np.cos(0.25), 0.0, -np.sin(0.25), 0.0])
    array([0. , 0.5, 0. ])
    """
    xp, quat, _ = _normalized_quaternion("quat_wxyz", quat_wxyz)
    return _map(xp, _rotvec_from_quat, quat, 1, (3,))


def _rotvec_from_quat(xp, quat):
    w, x, y, z = (quat[..., k] for k in range(4))
    inverse_norm = 1.0 / xp.sqrt(w * w + _squared_norm(x, y, z))
    # The sign that makes w >= 0 (angle <= pi), folded into the normalization.
    inverse_norm = xp.where(w < 0, -inverse_norm, inverse_norm)
    w, x, y, z = w * inverse_norm, x * inverse_norm, y * inverse_norm, z * inverse_norm
    u = _squared_norm(x, y, z)
    small = (u < _LOG_SMALL_U) & (w > 0.5)
    one = xp.ones_like(u)
    w_safe = xp.where(small, w, one)
    ratio = 2.0 * _poly(u / (w_safe * w_safe), _ATANC) / w_safe
    u_safe = xp.where(small, one, u)
    s = xp.sqrt(u_safe)
    factor = xp.where(small, ratio, 2.0 * xp.atan2(s, w) / s)
    return [factor * x, factor * y, factor * z]


def quat_wxyz_from_xyzw(quat_xyzw):
    """Reorder quaternions from scalar last ``(x, y, z, w)`` to scalar first.

    Parameters
    ----------
    quat_xyzw : array_like, shape (..., 4)
        Quaternions ``(x, y, z, w)`` (SciPy, ROS, Eigen's storage).

    Returns
    -------
    quat_wxyz : array, shape (..., 4)
        The same values as ``(w, x, y, z)``; a pure reordering (not
        normalized, not canonicalized).

    Examples
    --------
    >>> quat_wxyz_from_xyzw([1.0, 2.0, 3.0, 4.0])
    array([4., 1., 2., 3.])
    """
    xp, quat = _validated("quat_xyzw", quat_xyzw, "(..., 4)")
    return xp.concat([quat[..., 3:], quat[..., :3]], axis=-1)


def quat_xyzw_from_wxyz(quat_wxyz):
    """Reorder quaternions from scalar first ``(w, x, y, z)`` to scalar last.

    The inverse of :func:`quat_wxyz_from_xyzw`: ``quat_wxyz`` (array_like,
    shape ``(..., 4)``, the order of camgeo, COLMAP and Eigen's constructor)
    comes back as ``(x, y, z, w)``, the same values in an array of the same
    shape, neither normalized nor canonicalized.

    >>> quat_xyzw_from_wxyz([4.0, 1.0, 2.0, 3.0])
    array([1., 2., 3., 4.])
    """
    xp, quat = _validated("quat_wxyz", quat_wxyz, "(..., 4)")
    return xp.concat([quat[..., 1:], quat[..., :1]], axis=-1)


def quat_multiply_wxyz(quat1_wxyz, quat2_wxyz):
    """The Hamilton product ``q1 q2`` of scalar-first quaternions: rotate by q2, then q1.

    Parameters
    ----------
    quat1_wxyz, quat2_wxyz : array_like, shape (..., 4)
        ``(w, x, y, z)``; each is normalized first (any nonzero norm). Batch
        axes broadcast against each other.

    Returns
    -------
    quat_wxyz : array, shape (broadcast batch shape, 4)
        The unit quaternion with ``matrix(q1 q2) = matrix(q1) @ matrix(q2)``;
        its sign is not canonicalized.

    Raises
    ------
    ValueError
        If a shape does not end in 4, the batch shapes do not broadcast, a
        value is not finite, or a quaternion has norm 0.

    Examples
    --------
    >>> quarter_turn_z = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    >>> quat_multiply_wxyz(quarter_turn_z, quarter_turn_z).round(12)
    array([0., 0., 0., 1.])
    """
    xp, (p, q), _ = as_float_arrays(
        {"quat1_wxyz": (quat1_wxyz, "(..., 4)"), "quat2_wxyz": (quat2_wxyz, "(..., 4)")}
    )
    _check_broadcast(("quat1_wxyz", p), ("quat2_wxyz", q), core=1)
    _, p, p_norm2 = _normalized_quaternion("quat1_wxyz", p)
    _, q, q_norm2 = _normalized_quaternion("quat2_wxyz", q)
    p = p / xp.sqrt(p_norm2)[..., None]
    q = q / xp.sqrt(q_norm2)[..., None]
    pw, px, py, pz = (p[..., k] for k in range(4))
    qw, qx, qy, qz = (q[..., k] for k in range(4))
    return xp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def _check_broadcast(*named, core):
    shapes = [tuple(array.shape[: array.ndim - core]) for _, array in named]
    try:
        np.broadcast_shapes(*shapes)
    except ValueError:
        listed = " and ".join(
            f"{name} has batch shape {shape}"
            for (name, _), shape in zip(named, shapes, strict=True)
        )
        raise ValueError(f"batch shapes do not broadcast: {listed}") from None


# --------------------------------------------------------------------------------------
# Euler angles


def _axis_indices(axes):
    """Validate an axis sequence such as ``"xyz"`` or ``"zxz"``; return its indices."""
    ok = (
        isinstance(axes, str)
        and len(axes) == 3
        and all(letter in _AXES for letter in axes)
        and axes[0] != axes[1]
        and axes[1] != axes[2]
    )
    if not ok:
        hint = ""
        if isinstance(axes, str) and axes.lower() != axes:
            hint = (
                " (letter case has no meaning in camgeo: say intrinsic or extrinsic "
                "through the function's name)"
            )
        raise ValueError(
            "axes must be 3 lowercase letters from 'xyz' with no two consecutive letters "
            f"equal, e.g. 'xyz', 'zyx' or 'zxz'; got {axes!r}{hint}"
        )
    return tuple(_AXES.index(letter) for letter in axes)


def _axis_rotation(xp, axis, angle):
    """Rotation matrices about coordinate axis ``axis`` (0, 1, 2) by ``angle``: (..., 3, 3)."""
    c, s = xp.cos(angle), xp.sin(angle)
    one, zero = xp.ones_like(angle), xp.zeros_like(angle)
    b, d = (axis + 1) % 3, (axis + 2) % 3
    entries = [[zero] * 3 for _ in range(3)]
    entries[axis][axis] = one
    entries[b][b], entries[d][d] = c, c
    entries[d][b], entries[b][d] = s, -s
    return _stack(xp, [entry for row in entries for entry in row], (3, 3))


def _euler_angles(axes, angles, degrees):
    indices = _axis_indices(axes)
    xp, angles = _validated("angles", angles, "(..., 3)")
    if degrees:
        angles = angles * (math.pi / 180)
    return xp, indices, [_axis_rotation(xp, axis, angles[..., k]) for k, axis in enumerate(indices)]


def matrix_from_euler_extrinsic(axes, angles, *, degrees=False):
    """Rotation matrices from extrinsic Euler angles (rotations about fixed axes).

    Parameters
    ----------
    axes : str
        Three lowercase letters from ``"xyz"``, no two consecutive equal:
        Tait-Bryan (``"xyz"``, ``"zyx"``, ...) or proper Euler (``"zxz"``, ...).
        The first rotation is about the first axis.
    angles : array_like, shape (..., 3)
        Angles about ``axes[0]``, ``axes[1]``, ``axes[2]``, in radians (degrees
        with ``degrees=True``).
    degrees : bool, default False
        Read ``angles`` in degrees.

    Returns
    -------
    matrix : array, shape (..., 3, 3)
        ``R = R_{axes[2]}(angles[2]) @ R_{axes[1]}(angles[1]) @ R_{axes[0]}(angles[0])``:
        rotate about the fixed first axis, then about the fixed second, then
        about the fixed third. (SciPy writes this sequence in lowercase:
        ``Rotation.from_euler("xyz", ...)``.)

    Raises
    ------
    ValueError
        If ``axes`` is not such a string (uppercase included), or ``angles``
        does not end in 3 or is not finite.

    Examples
    --------
    >>> matrix_from_euler_extrinsic("xyz", [0.0, 0.0, 90.0], degrees=True).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    xp, _, (first, second, third) = _euler_angles(axes, angles, degrees)
    return xp.matmul(third, xp.matmul(second, first))


def matrix_from_euler_intrinsic(axes, angles, *, degrees=False):
    """Rotation matrices from intrinsic Euler angles (rotations about moving axes).

    ``axes`` (``"zyx"`` is yaw-pitch-roll), ``angles``, ``degrees`` and the
    ``ValueError`` are those of :func:`matrix_from_euler_extrinsic`; only the
    order of the product differs.

    Returns
    -------
    matrix : array, shape (..., 3, 3)
        ``R = R_{axes[0]}(angles[0]) @ R_{axes[1]}(angles[1]) @ R_{axes[2]}(angles[2])``:
        each rotation is about an axis of the frame the previous ones
        produced. (SciPy writes this sequence in uppercase:
        ``Rotation.from_euler("XYZ", ...)``.) Intrinsic ``"xyz"`` equals
        extrinsic ``"zyx"`` with the angles reversed.

    Examples
    --------
    >>> yaw_pitch_roll = matrix_from_euler_intrinsic("zyx", [90.0, 0.0, 0.0], degrees=True)
    >>> yaw_pitch_roll.round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    xp, _, (first, second, third) = _euler_angles(axes, angles, degrees)
    return xp.matmul(first, xp.matmul(second, third))


def _wrap(xp, angle):
    return xp.remainder(angle + math.pi, 2 * math.pi) - math.pi


def _euler_from_quat(xp, quat, indices, zero_first):
    """Extrinsic angles for axes ``indices`` from quaternions ``[w, x, y, z]``.

    Bernardes & Viollet, "Quaternion to Euler angles conversion: A direct,
    general and computationally efficient method", PLoS ONE 17(11), 2022 (the
    method SciPy uses). At gimbal lock the first (``zero_first``) or the last
    extrinsic angle is set to 0.
    """
    w, qv = quat[0], quat[1:]
    i, j, k = indices
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # +1 for an even permutation of xyz, -1 odd
    if proper:
        a, b, c, d = w, qv[i], qv[j], sign * qv[k]
    else:
        a, b, c, d = w - qv[j], qv[i] + sign * qv[k], qv[j] + w, sign * qv[k] - qv[i]
    n_ab, n_cd = a * a + b * b, c * c + d * d
    # Gimbal lock: the middle angle is within ~64 eps of 0 or pi, so that one of the
    # half-angle sums is undefined; the result still reproduces the matrix to rounding.
    tolerance = (64 * float(xp.finfo(quat[0].dtype).eps)) ** 2
    lock_zero = n_cd <= tolerance * n_ab
    lock_pi = n_ab <= tolerance * n_cd
    zero, one = xp.zeros_like(a), xp.ones_like(a)

    def safe_sqrt(value):
        positive = value > 0
        return xp.where(positive, xp.sqrt(xp.where(positive, value, one)), zero)

    middle = 2.0 * xp.atan2(safe_sqrt(n_cd), safe_sqrt(n_ab))
    half_sum = xp.atan2(xp.where(lock_pi, zero, b), xp.where(lock_pi, one, a))
    half_diff = xp.atan2(xp.where(lock_zero, zero, d), xp.where(lock_zero, one, c))
    first = half_sum - half_diff
    third = half_sum + half_diff
    if zero_first:
        third = xp.where(lock_zero, 2.0 * half_sum, xp.where(lock_pi, 2.0 * half_diff, third))
        first = xp.where(lock_zero | lock_pi, zero, first)
    else:
        first = xp.where(lock_zero, 2.0 * half_sum, xp.where(lock_pi, -2.0 * half_diff, first))
        third = xp.where(lock_zero | lock_pi, zero, third)
    if not proper:
        third = sign * third
        middle = middle - math.pi / 2
    return _wrap(xp, first), middle, _wrap(xp, third)


def _euler_from_matrix(axes, matrix, degrees, assume_valid, intrinsic):
    indices = _axis_indices(axes)
    xp, matrix = _rotation_argument("matrix", matrix, assume_valid)

    def core(xp, matrix):
        quat = _quat_from_matrix(xp, matrix)
        if intrinsic:
            third, middle, first = _euler_from_quat(xp, quat, indices[::-1], zero_first=True)
        else:
            first, middle, third = _euler_from_quat(xp, quat, indices, zero_first=False)
        return [first, middle, third]

    angles = _map(xp, core, matrix, 2, (3,))
    return angles * (180 / math.pi) if degrees else angles


def euler_extrinsic_from_matrix(axes, matrix, *, degrees=False, assume_valid=False):
    """Extrinsic Euler angles (about fixed axes) of rotation matrices.

    Parameters
    ----------
    axes : str
        Three lowercase letters from ``"xyz"``, no two consecutive equal
        (``"xyz"``, ``"zyx"``, ``"zxz"``, ...), as for
        :func:`matrix_from_euler_extrinsic`.
    matrix : array_like, shape (..., 3, 3)
        Rotation matrices.
    degrees : bool, default False
        Return degrees.
    assume_valid : bool, default False
        Skip the rotation check (see :func:`check_rotation_matrix`).

    Returns
    -------
    angles : array, shape (..., 3)
        Angles about ``axes[0]``, ``axes[1]``, ``axes[2]`` with
        ``matrix_from_euler_extrinsic(axes, angles) == matrix``. The first and
        third are in ``[-pi, pi)``; the second in ``[-pi/2, pi/2]`` for
        Tait-Bryan sequences and ``[0, pi]`` for proper Euler sequences.

    Notes
    -----
    Gimbal lock (second angle within ~64 machine epsilons of ``+-pi/2`` for
    Tait-Bryan, of 0 or ``pi`` for proper sequences): only the sum or the
    difference of the first and third angles is defined; the third angle is
    set to 0 and the first carries the rotation, so the angles still
    reproduce the matrix. Near (not at) gimbal lock the first and third angles
    are ill-conditioned individually but always reproduce the matrix. Computed
    from the quaternion (Bernardes & Viollet, PLoS ONE 17(11), 2022), as SciPy
    does; SciPy's own gimbal-lock band is wider (1e-7 rad).

    Examples
    --------
    >>> R = matrix_from_euler_extrinsic("xyz", [10.0, 20.0, 30.0], degrees=True)
    >>> euler_extrinsic_from_matrix("xyz", R, degrees=True)
    array([10., 20., 30.])
    """
    return _euler_from_matrix(axes, matrix, degrees, assume_valid, intrinsic=False)


def euler_intrinsic_from_matrix(axes, matrix, *, degrees=False, assume_valid=False):
    """Intrinsic Euler angles (about moving axes) of rotation matrices.

    The arguments are those of :func:`euler_extrinsic_from_matrix`, with
    ``axes`` read as for :func:`matrix_from_euler_intrinsic` (``"zyx"`` for
    yaw-pitch-roll): the result, shape ``(..., 3)``, has
    ``matrix_from_euler_intrinsic(axes, angles) == matrix``, in the same
    ranges. At gimbal lock the third angle is set to 0 and the first carries
    the rotation, so the angles still reproduce the matrix.

    Examples
    --------
    >>> R = matrix_from_euler_intrinsic("zyx", [30.0, -20.0, 10.0], degrees=True)
    >>> euler_intrinsic_from_matrix("zyx", R, degrees=True)
    array([ 30., -20.,  10.])
    """
    return _euler_from_matrix(axes, matrix, degrees, assume_valid, intrinsic=True)


# --------------------------------------------------------------------------------------
# Jacobians of exp


def _jacobian_terms(xp, u):
    """``sin(t)/t``, ``(1 - cos t)/t^2``, ``(t - sin t)/t^3`` of ``t = sqrt(u)``."""
    sinc, cosc = _sinc_cosc(xp, u)
    series = u < _JAC_U
    t = xp.sqrt(xp.where(series, xp.ones_like(u), u))
    sinc3 = xp.where(series, _poly(u, _SINC3), (t - xp.sin(t)) / (t * t * t))
    return sinc, cosc, sinc3


def _jacobian(rotvec, sense):
    xp, rotvec = _validated("rotvec", rotvec, "(..., 3)")
    return _map(xp, lambda xp, phi: _jacobian_core(xp, phi, sense), rotvec, 1, (3, 3))


def _jacobian_core(xp, rotvec, sense):
    x, y, z = _components(xp, rotvec)
    u = _squared_norm(x, y, z)
    sinc, cosc, sinc3 = _jacobian_terms(xp, u)
    return _compose(xp, x, y, z, sinc, sense * cosc, sinc3)


def _jacobian_inverse(rotvec, sense):
    xp, rotvec = _validated("rotvec", rotvec, "(..., 3)")
    return _map(xp, lambda xp, phi: _jacobian_inverse_core(xp, phi, sense), rotvec, 1, (3, 3))


def _jacobian_inverse_core(xp, rotvec, sense):
    x, y, z = _components(xp, rotvec)
    u = _squared_norm(x, y, z)
    series = u < _JAC_U
    t = xp.sqrt(xp.where(series, xp.ones_like(u), u))
    half = 0.5 * t
    closed = 1.0 / (t * t) - xp.cos(half) / (2.0 * t * xp.sin(half))
    cotc = xp.where(series, _poly(u, _COTC), closed)
    return _compose(xp, x, y, z, 1.0 - cotc * u, sense * 0.5, cotc)


# The sections the four Jacobians share, filled into their docstrings below.
_JACOBIAN_SECTIONS = {
    "parameters": """Parameters
    ----------
    rotvec : array_like, shape (..., 3)
        Rotation vectors ``phi``, radians; ``|phi| < 2 pi`` for the inverses.

    Returns
    -------""",
    "notes": """Notes
    -----
    The left and right Jacobians of ``exp`` relate a perturbation of the
    rotation vector to a perturbation of the rotation, to first order in
    ``d``::

        exp(phi + d) = exp(J_l(phi) d) @ exp(phi)     (left: perturbation in the outer frame)
        exp(phi + d) = exp(phi) @ exp(J_r(phi) d)     (right: perturbation in the inner frame)

    with ``K = hat(phi)``, ``t = |phi|``::

        J_l = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2,      J_r(phi) = J_l(-phi)
        J_l^-1 = I - K/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) K^2,  J_r^-1(phi) = J_l^-1(-phi)

    (Barfoot, "State Estimation for Robotics", 2017, ch. 7; Sola et al., "A
    micro Lie theory for state estimation in robotics", 2018, eqs. 143-146.)
    Equivalently, ``log(exp(e) @ exp(phi)) = phi + J_l^-1(phi) e`` to first
    order in ``e``. The coefficients use their Taylor series for ``t < 0.5``,
    so the Jacobians are exact to rounding at and near 0. The inverses are singular
    at ``t = 2 pi`` (and beyond that are unused: ``log`` returns ``t <= pi``).

    Examples
    --------""",
}


def left_jacobian(rotvec):
    """The left Jacobian ``J_l`` of the SO(3) exponential.

    {parameters}
    jacobian : array, shape (..., 3, 3)
        ``J_l(phi)``, with ``exp(phi + d) ~= exp(J_l(phi) d) @ exp(phi)``.

    {notes}
    >>> left_jacobian([0.0, 0.0, 0.0])
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    return _jacobian(rotvec, 1.0)


def right_jacobian(rotvec):
    """The right Jacobian ``J_r`` of the SO(3) exponential.

    {parameters}
    jacobian : array, shape (..., 3, 3)
        ``J_r(phi) = J_l(-phi) = J_l(phi)^T``, with
        ``exp(phi + d) ~= exp(phi) @ exp(J_r(phi) d)``.

    {notes}
    >>> np.allclose(right_jacobian([0.1, 0.2, 0.3]), left_jacobian([-0.1, -0.2, -0.3]))
    True
    """
    return _jacobian(rotvec, -1.0)


def left_jacobian_inverse(rotvec):
    """The inverse of the left Jacobian of the SO(3) exponential.

    {parameters}
    jacobian_inverse : array, shape (..., 3, 3)
        ``J_l(phi)^-1``, with ``log(exp(e) @ exp(phi)) ~= phi + J_l(phi)^-1 e``.

    {notes}
    >>> phi = [0.1, 0.2, 0.3]
    >>> np.allclose(left_jacobian_inverse(phi) @ left_jacobian(phi), np.eye(3))
    True
    """
    return _jacobian_inverse(rotvec, -1.0)


def right_jacobian_inverse(rotvec):
    """The inverse of the right Jacobian of the SO(3) exponential.

    {parameters}
    jacobian_inverse : array, shape (..., 3, 3)
        ``J_r(phi)^-1 = J_l(-phi)^-1``, with
        ``log(exp(phi) @ exp(e)) ~= phi + J_r(phi)^-1 e``.

    {notes}
    >>> phi = [0.1, 0.2, 0.3]
    >>> np.allclose(right_jacobian_inverse(phi) @ right_jacobian(phi), np.eye(3))
    True
    """
    return _jacobian_inverse(rotvec, 1.0)


for _function in (left_jacobian, right_jacobian, left_jacobian_inverse, right_jacobian_inverse):
    for _name, _section in _JACOBIAN_SECTIONS.items():
        if _function.__doc__:  # None under python -OO
            _function.__doc__ = _function.__doc__.replace("{" + _name + "}", _section)
del _function, _name, _section


# --------------------------------------------------------------------------------------
# Projection onto SO(3)


def project_to_so3(matrix):
    """The nearest rotation matrices (in the Frobenius norm) to 3x3 matrices.

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 3)
        Any finite matrices, e.g. rotations that drifted after many products,
        or a rotation estimated linearly (DLT, 8-point).

    Returns
    -------
    rotation : array, shape (..., 3, 3)
        ``U diag(1, 1, det(U V^T)) V^T`` from the SVD ``M = U S V^T``: the
        rotation that maximizes ``tr(R^T M)``; a rotation is returned as it is
        (to rounding). It is unique unless ``M`` has rank below 2 or has
        ``det M < 0`` with its two smallest singular values equal; then it is
        one of the nearest rotations. Differentiable in torch wherever it is
        unique, rotations included (whose equal singular values would give the
        plain SVD backward NaN gradients).

    Raises
    ------
    ValueError
        If ``matrix`` is not ``(..., 3, 3)`` or not finite.

    Examples
    --------
    >>> project_to_so3(np.diag([2.0, 1.0, 0.5]))
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    >>> project_to_so3(np.diag([1.0, 2.0, -3.0]))  # a reflection: flip the weakest axis
    array([[-1.,  0.,  0.],
           [ 0.,  1.,  0.],
           [ 0.,  0., -1.]])
    """
    xp, matrix = _validated("matrix", matrix, "(..., 3, 3)")
    if not (_backend.is_torch(matrix) and matrix.requires_grad):
        return _project(xp, matrix)
    # Torch: the SVD's own backward divides by differences of singular values, all
    # equal for a matrix near a rotation, which is the usual input; so the value comes
    # from the SVD without a graph and the derivative from the optimality condition,
    # skew(R^T M) = 0 (implicit differentiation): R(M + dM) = R (I + hat(w)) with
    # (tr(H) I - H) w = vee(R^T dM - dM^T R), H = sym(R^T M). Adding w - w (the second
    # term detached) keeps the value exact and gives the graph that derivative.
    rotation = _project(xp, matrix.detach())
    rotation_t = xp.matrix_transpose(rotation)
    h = xp.matmul(rotation_t, matrix.detach())
    h = 0.5 * (h + xp.matrix_transpose(h))
    trace = h[..., 0, 0] + h[..., 1, 1] + h[..., 2, 2]
    system = trace[..., None, None] * xp.eye(3, dtype=h.dtype, device=h.device) - h
    skew = xp.matmul(rotation_t, matrix) - xp.matmul(xp.matrix_transpose(matrix), rotation)
    rhs = xp.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)
    omega = xp.linalg.solve(system, rhs[..., None])[..., 0]
    omega = omega - omega.detach()
    return rotation + xp.matmul(rotation, _stack(xp, _hat_fields(xp, omega), (3, 3)))


def _project(xp, matrix):
    u, _, vt = xp.linalg.svd(matrix, full_matrices=False)
    det = xp.linalg.det(xp.matmul(u, vt))
    one = xp.ones_like(det)
    scale = xp.stack([one, one, xp.where(det < 0, -one, one)], axis=-1)
    return xp.matmul(u * scale[..., None, :], vt)

"""Homogeneous coordinates, 2D transforms as 3x3 matrices, and the normalized DLT homography.

Lives here: conversion to and from homogeneous coordinates, the 2D rotation,
translation, scaling and similarity matrices, applying a 3x3 homography or affine map
to 2D points, and the normalized DLT homography fit. Robust homography estimation lives
in ``epipolar/``. NumPy and torch alike (array API); leading batch axes broadcast. A
3x3 matrix ``dst_from_src`` maps ``p_dst ~ dst_from_src @ p_src``.

See docs/warping.md, "Homogeneous coordinates and 2D transforms".
"""

from __future__ import annotations

import math

import numpy as np

from camgeo._validation import as_float_arrays, broadcast_batch, shape_text

__all__ = [
    "to_homogeneous",
    "from_homogeneous",
    "rotation_2d",
    "translation_2d",
    "scaling_2d",
    "similarity_2d",
    "apply_homography",
    "homography_dlt",
]

# A mapped point's w counts as zero when it is no larger than this many units
# of rounding of the products it is summed from (|h31 x| + |h32 y| + |h33|):
# the error bound of a 3-term dot product is about 3 eps, and the rounding of
# the input point adds one more; 8 leaves a margin.
_W_ROUNDING_UNITS = 8.0


def _matrix3(xp, entries):
    """Stack 9 arrays of one batch shape, row-major, into (..., 3, 3)."""
    stacked = xp.stack(entries, axis=-1)
    return xp.reshape(stacked, tuple(stacked.shape[:-1]) + (3, 3))


def _dehomogenize(xp, points, w_terms=None):
    """Divide by the last coordinate; a placeholder 0 and valid=False where w is (almost) 0."""
    w = points[..., -1:]
    eps = xp.finfo(points.dtype).eps
    largest = xp.max(xp.abs(points), axis=-1, keepdims=True)
    valid = xp.abs(w) > eps * largest
    if w_terms is not None:
        valid = valid & (xp.abs(w) > _W_ROUNDING_UNITS * eps * w_terms)
    # The "safe input" trick: never divide by a w that is about to be discarded, so that
    # gradients through the discarded branch stay 0 instead of NaN.
    safe_w = xp.where(valid, w, xp.ones_like(w))
    coords = points[..., :-1]
    return xp.where(valid, coords / safe_w, xp.zeros_like(coords)), valid[..., 0]


def to_homogeneous(points, *, check_finite=True):
    """Append a homogeneous coordinate ``w = 1`` to points of any dimension.

    Parameters
    ----------
    points : array_like, shape (..., N, D)
        Points in any frame and unit (pixels, metres, ...), D >= 1.
    check_finite : bool, optional
        Refuse NaN and infinities (default). False skips the check for speed.

    Returns
    -------
    points_h : ndarray or Tensor, shape (..., N, D + 1)
        The same points with a last coordinate 1, in the frame and unit they came in.

    Raises
    ------
    ValueError
        If ``points`` has fewer than 2 axes, N = 0, or non-finite values.

    Examples
    --------
    >>> to_homogeneous([[2.0, 3.0]])
    array([[2., 3., 1.]])
    """
    xp, (points,), _ = as_float_arrays(
        {"points": (points, "(..., N, D)")}, check_finite=check_finite
    )
    return xp.concat([points, xp.ones_like(points[..., :1])], axis=-1)


def from_homogeneous(points, *, check_finite=True):
    """Divide homogeneous points by their last coordinate.

    Parameters
    ----------
    points : array_like, shape (..., N, D + 1)
        Homogeneous points ``(x_1, ..., x_D, w)`` in any frame and unit, D >= 1.
    check_finite : bool, optional
        Refuse NaN and infinities (default). False skips the check for speed
        (a NaN ``w`` then gives ``valid=False``).

    Returns
    -------
    points : ndarray or Tensor, shape (..., N, D)
        ``(x_1 / w, ..., x_D / w)``, in the frame and unit of the input. Entries
        where ``valid`` is False hold the finite placeholder 0, never NaN.
    valid : ndarray or Tensor of bool, shape (..., N)
        False for points at infinity: ``|w| <= eps * max_i |x_i|`` (including
        ``w``), with ``eps`` the machine epsilon of the dtype (2.2e-16 for
        float64, 1.2e-7 for float32), i.e. where ``w`` is below the rounding
        unit of the point's largest coordinate. The threshold is scale-free, as
        homogeneous coordinates are, and it keeps every valid result below
        ``1 / eps`` in magnitude (4.5e15 in float64, 8.4e6 in float32), so
        never infinite.

    Raises
    ------
    ValueError
        If ``points`` has fewer than 2 axes or a last axis below 2, N = 0, or
        non-finite values.

    Notes
    -----
    The sign of ``w`` is not examined: ``(x, -w)`` and ``(-x, w)`` give the
    same point, as they do projectively.

    Examples
    --------
    >>> points, valid = from_homogeneous([[4.0, 6.0, 2.0], [1.0, 0.0, 0.0]])
    >>> points
    array([[2., 3.],
           [0., 0.]])
    >>> valid
    array([ True, False])
    """
    xp, (points,), _ = as_float_arrays(
        {"points": (points, "(..., N, D)")}, check_finite=check_finite, min_sizes={"D": 2}
    )
    return _dehomogenize(xp, points)


def rotation_2d(angle_rad):
    """The 3x3 matrix that rotates 2D points about the origin.

    Parameters
    ----------
    angle_rad : array_like, shape (...)
        Rotation angle in radians; a scalar or any batch shape.

    Returns
    -------
    dst_from_src : ndarray or Tensor, shape (..., 3, 3)
        ``[[cos a, -sin a, 0], [sin a, cos a, 0], [0, 0, 1]]``: maps homogeneous
        ``src`` coordinates to ``dst`` coordinates, ``p_dst = dst_from_src @ p_src``.

    Raises
    ------
    ValueError
        If ``angle_rad`` is not finite.

    Notes
    -----
    A positive angle turns the x axis towards the y axis. In pixel
    coordinates (``v`` pointing down) that is *clockwise* on the screen; in a
    y-up frame it is counter-clockwise. ``rotation_2d(a) @ rotation_2d(b) ==
    rotation_2d(a + b)`` and the inverse is ``rotation_2d(-a)``.

    Examples
    --------
    >>> import numpy as np
    >>> rotation_2d(np.pi / 2).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    xp, (angle,), _ = as_float_arrays({"angle_rad": (angle_rad, "(...)")})
    c, s = xp.cos(angle), xp.sin(angle)
    zero, one = xp.zeros_like(angle), xp.ones_like(angle)
    return _matrix3(xp, [c, -s, zero, s, c, zero, zero, zero, one])


def translation_2d(translation):
    """The 3x3 matrix that translates 2D points.

    Parameters
    ----------
    translation : array_like, shape (..., 2)
        ``(tx, ty)`` added to every point, in the points' unit (e.g. pixels).

    Returns
    -------
    dst_from_src : ndarray or Tensor, shape (..., 3, 3)
        ``[[1, 0, tx], [0, 1, ty], [0, 0, 1]]``: ``p_dst = p_src + t``. The
        inverse is ``translation_2d(-translation)``.

    Raises
    ------
    ValueError
        If ``translation`` does not end in 2 or is not finite.

    Examples
    --------
    >>> translation_2d([10.0, -5.0])
    array([[ 1.,  0., 10.],
           [ 0.,  1., -5.],
           [ 0.,  0.,  1.]])
    """
    xp, (t,), _ = as_float_arrays({"translation": (translation, "(..., 2)")})
    tx, ty = t[..., 0], t[..., 1]
    zero, one = xp.zeros_like(tx), xp.ones_like(tx)
    return _matrix3(xp, [one, zero, tx, zero, one, ty, zero, zero, one])


def _check_nonzero(name, xp, array):
    zeros = array == 0
    if bool(xp.any(zeros)):
        count = int(xp.sum(xp.astype(zeros, xp.int64)))
        raise ValueError(f"{name} must be nonzero; got {count} zero values")


def scaling_2d(scale):
    """The 3x3 matrix that scales 2D points about the origin.

    Parameters
    ----------
    scale : array_like, scalar or shape (..., 1) or (..., 2)
        A scalar scales both axes alike. An array's last axis holds
        ``(sx, sy)`` (anisotropic) or a single ``s`` (isotropic; so a batch of
        isotropic scales is given as shape ``(..., 1)``). Unitless; negative
        values mirror the axis, zero is refused.

    Returns
    -------
    dst_from_src : ndarray or Tensor, shape (..., 3, 3)
        ``[[sx, 0, 0], [0, sy, 0], [0, 0, 1]]``: ``p_dst = (sx x, sy y)``. The
        inverse is ``scaling_2d(1 / scale)``.

    Raises
    ------
    ValueError
        If the last axis of ``scale`` is neither 1 nor 2, or a scale is zero
        or not finite.

    Examples
    --------
    >>> scaling_2d([2.0, 0.5])
    array([[2. , 0. , 0. ],
           [0. , 0.5, 0. ],
           [0. , 0. , 1. ]])
    """
    xp, (s,), _ = as_float_arrays({"scale": (scale, None)})
    if s.ndim == 0:
        s = xp.reshape(s, (1,))
    if s.shape[-1] not in (1, 2):
        raise ValueError(
            f"scale must be a scalar or have shape (..., 1) or (..., 2); got {shape_text(s.shape)}"
        )
    _check_nonzero("scale", xp, s)
    sx, sy = s[..., 0], s[..., -1]
    zero, one = xp.zeros_like(sx), xp.ones_like(sx)
    return _matrix3(xp, [sx, zero, zero, zero, sy, zero, zero, zero, one])


def similarity_2d(angle_rad, translation, scale=1.0):
    """The 3x3 matrix of a 2D similarity: scale, then rotate, then translate.

    Parameters
    ----------
    angle_rad : array_like, shape (...)
        Rotation angle in radians (see :func:`rotation_2d` for its sense).
    translation : array_like, shape (..., 2)
        ``(tx, ty)``, in the points' unit, added after rotating and scaling.
    scale : array_like, shape (...), optional
        Isotropic scale > 0, unitless (default 1: a rigid 2D transform).

    Returns
    -------
    dst_from_src : ndarray or Tensor, shape (..., 3, 3)
        ``[[s R, t], [0, 0, 1]]``: ``p_dst = s R(angle) p_src + t``, that is
        ``translation_2d(t) @ rotation_2d(angle) @ scaling_2d(s)``. The batch
        shape is the broadcast of ``angle_rad.shape``,
        ``translation.shape[:-1]`` and ``scale.shape``.

    Raises
    ------
    ValueError
        If ``translation`` does not end in 2, the batch shapes do not
        broadcast, ``scale <= 0``, or a value is not finite.

    Notes
    -----
    The inverse is ``similarity_2d(-angle, -R(-angle) t / s, 1 / s)``.

    Examples
    --------
    >>> import numpy as np
    >>> similarity_2d(np.pi / 2, [1.0, 2.0], 2.0).round(12)
    array([[ 0., -2.,  1.],
           [ 2.,  0.,  2.],
           [ 0.,  0.,  1.]])
    """
    xp, (angle, t, s), _ = as_float_arrays(
        {
            "angle_rad": (angle_rad, "(...)"),
            "translation": (translation, "(..., 2)"),
            "scale": (scale, "(...)"),
        }
    )
    if bool(xp.any(s <= 0)):
        count = int(xp.sum(xp.astype(s <= 0, xp.int64)))
        raise ValueError(f"scale must be > 0; got {count} values <= 0")
    batch = broadcast_batch(
        {"angle_rad": angle.shape, "translation": t.shape[:-1], "scale": s.shape}
    )
    angle = xp.broadcast_to(angle, batch)
    s = xp.broadcast_to(s, batch)
    t = xp.broadcast_to(t, batch + (2,))
    c, si = s * xp.cos(angle), s * xp.sin(angle)
    zero, one = xp.zeros_like(c), xp.ones_like(c)
    return _matrix3(xp, [c, -si, t[..., 0], si, c, t[..., 1], zero, zero, one])


def apply_homography(dst_from_src, points_src, *, check_finite=True):
    """Map 2D points through a 3x3 homography (or affine or similarity) matrix.

    Parameters
    ----------
    dst_from_src : array_like, shape (..., 3, 3)
        Maps homogeneous ``src`` coordinates to ``dst`` coordinates,
        ``p_dst ~ dst_from_src @ p_src``. Any scale; batch axes broadcast with
        those of ``points_src``.
    points_src : array_like, shape (..., N, 2)
        Points in the ``src`` frame (e.g. pixels of the source image).
    check_finite : bool, optional
        Refuse NaN and infinities (default). False skips the check for speed.

    Returns
    -------
    points_dst : ndarray or Tensor, shape broadcast(H batch, points batch) + (N, 2)
        The mapped points in the ``dst`` frame. Entries where ``valid`` is
        False hold the finite placeholder 0, never NaN.
    valid : ndarray or Tensor of bool, shape broadcast(H batch, points batch) + (N,)
        False where the mapped point goes to infinity (``p_src`` lies on the
        line that ``dst_from_src`` sends to infinity): where the mapped ``w``
        is no larger than 8 units of rounding of the terms it is summed from,
        ``|w| <= 8 eps (|h31 x| + |h32 y| + |h33|)``, or no larger than the
        rounding unit of the mapped point, ``|w| <= eps max(|x'|, |y'|, |w|)``
        (``eps`` is the machine epsilon of the dtype). Affine maps (last row
        ``(0, 0, 1)``) are valid everywhere.

    Raises
    ------
    ValueError
        If the shapes are wrong, the batch shapes do not broadcast, N = 0, or
        a value is not finite.

    Notes
    -----
    Convention:

    - The sign of ``w`` is not examined: a point mapped with ``w < 0`` is
      returned as valid. For a plain projective map ``H`` and ``-H`` are the
      same map, so the sign carries no meaning. Where it does (a homography
      induced by a plane seen by two cameras, whose points must lie in front
      of both), the caller checks it, e.g. with ``to_homogeneous(points_src)
      @ dst_from_src[..., 2:, :].mT``.
    - Pixel coordinates follow camgeo's convention: ``(u, v)``, ``(0, 0)`` at
      the centre of the top-left pixel.

    Examples
    --------
    >>> points_dst, valid = apply_homography([[2.0, 0, 1], [0, 2.0, 0], [0, 0, 1]], [[1.0, 1.0]])
    >>> points_dst, valid
    (array([[3., 2.]]), array([ True]))
    """
    xp, (h, points), _ = as_float_arrays(
        {"dst_from_src": (dst_from_src, "(..., 3, 3)"), "points_src": (points_src, "(..., N, 2)")},
        check_finite=check_finite,
    )
    broadcast_batch({"dst_from_src": h.shape[:-2], "points_src": points.shape[:-2]})
    points_h = xp.concat([points, xp.ones_like(points[..., :1])], axis=-1)
    mapped = points_h @ xp.matrix_transpose(h)
    w_terms = xp.abs(points_h) @ xp.matrix_transpose(xp.abs(h[..., 2:, :]))
    return _dehomogenize(xp, mapped, w_terms)


def _hartley(xp, points, rtol):
    """Hartley normalization: centroid to the origin, mean distance to it sqrt(2).

    Returns the normalized points (..., N, 2), the centroid (..., 1, 2), the
    scale (..., 1, 1) and a mask (...,) that is False where the spread of the
    points is below ``rtol`` times their largest coordinate (all points repeated).
    """
    centroid = xp.mean(points, axis=-2, keepdims=True)
    centred = points - centroid
    r2 = xp.sum(centred * centred, axis=-1, keepdims=True)
    # sqrt has an infinite derivative at 0 (a point on the centroid): keep it out of the graph.
    positive = r2 > 0
    r = xp.where(positive, xp.sqrt(xp.where(positive, r2, xp.ones_like(r2))), xp.zeros_like(r2))
    spread = xp.mean(r, axis=-2, keepdims=True)
    largest = xp.max(xp.max(xp.abs(points), axis=-1, keepdims=True), axis=-2, keepdims=True)
    spread_ok = spread > rtol * largest
    scale = math.sqrt(2.0) / xp.where(spread_ok, spread, xp.ones_like(spread))
    return centred * scale, centroid, scale, spread_ok[..., 0, 0]


def _double_area(a, b, c):
    """Twice the signed area of the triangles ``a b c``, each (..., 2) -> (...)."""
    ab, ac = b - a, c - a
    return ab[..., 0] * ac[..., 1] - ab[..., 1] * ac[..., 0]


def homography_dlt(points_src, points_dst, *, check_finite=True):
    """Fit the homography ``dst_from_src`` to point correspondences with the normalized DLT.

    Parameters
    ----------
    points_src : array_like, shape (..., N, 2)
        Points in the ``src`` frame (e.g. pixels of the source image), N >= 4.
    points_dst : array_like, shape (..., N, 2)
        The corresponding points in the ``dst`` frame. Batch axes broadcast;
        each batch item is one independent fit.
    check_finite : bool, optional
        Refuse NaN and infinities (default). False skips the check for speed.

    Returns
    -------
    dst_from_src : ndarray or Tensor, shape broadcast(batch) + (3, 3)
        The homography, ``p_dst ~ dst_from_src @ p_src``, scaled to
        ``H[2, 2] = 1`` (unit norm where that is near 0). Not to be used where
        ``valid`` is False.
    valid : ndarray or Tensor of bool, shape broadcast(batch)
        False for a degenerate configuration (repeated or collinear points).

    Raises
    ------
    ValueError
        If the shapes are wrong, N < 4 ("points_src must have N >= 4"), the
        two N differ, the batch shapes do not broadcast, or a value is not
        finite.

    Notes
    -----
    Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., alg. 4.2.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> dst_from_src, valid = homography_dlt(square, 2.0 * square + 3.0)
    >>> bool(valid)
    True
    >>> dst_from_src.round(12) + 0.0
    array([[2., 0., 3.],
           [0., 2., 3.],
           [0., 0., 1.]])

    See docs/warping.md, "homography_dlt".
    """
    xp, (src, dst), sizes = as_float_arrays(
        {"points_src": (points_src, "(..., N, 2)"), "points_dst": (points_dst, "(..., N, 2)")},
        check_finite=check_finite,
        min_sizes={"N": 4},
    )
    n = sizes["N"]
    batch = broadcast_batch({"points_src": src.shape[:-2], "points_dst": dst.shape[:-2]})
    src = xp.broadcast_to(src, batch + (n, 2))
    dst = xp.broadcast_to(dst, batch + (n, 2))
    rtol = math.sqrt(float(xp.finfo(src.dtype).eps))

    src_n, c_src, s_src, valid = _hartley(xp, src, rtol)
    dst_n, c_dst, s_dst, dst_ok = _hartley(xp, dst, rtol)
    valid = valid & dst_ok

    x, y = src_n[..., 0], src_n[..., 1]
    u, v = dst_n[..., 0], dst_n[..., 1]
    zero, one = xp.zeros_like(x), xp.ones_like(x)
    row_u = xp.stack([-x, -y, -one, zero, zero, zero, u * x, u * y, u], axis=-1)
    row_v = xp.stack([zero, zero, zero, -x, -y, -one, v * x, v * y, v], axis=-1)
    system = xp.reshape(xp.stack([row_u, row_v], axis=-2), batch + (2 * n, 9))
    if 2 * n < 9:
        system = xp.concat([system, xp.zeros_like(system[..., :1, :])], axis=-2)
    _, singular, vh = xp.linalg.svd(system, full_matrices=False)
    h_n = xp.reshape(vh[..., -1, :], batch + (3, 3))

    valid = valid & (singular[..., 7] > rtol * singular[..., 0])
    valid = valid & (xp.abs(xp.linalg.det(h_n)) > rtol / math.sqrt(27.0))
    if n == 4:
        for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
            for p in (src_n, dst_n):
                area = _double_area(p[..., i, :], p[..., j, :], p[..., k, :])
                valid = valid & (xp.abs(area) > rtol)

    # dst_from_src = inv(T_dst) @ H_n @ T_src, with T = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]].
    s1, cx1, cy1 = s_src[..., 0, 0], c_src[..., 0, 0], c_src[..., 0, 1]
    s2, cx2, cy2 = s_dst[..., 0, 0], c_dst[..., 0, 0], c_dst[..., 0, 1]
    zero, one = xp.zeros_like(s1), xp.ones_like(s1)
    t_src = _matrix3(xp, [s1, zero, -s1 * cx1, zero, s1, -s1 * cy1, zero, zero, one])
    t_dst_inv = _matrix3(xp, [1.0 / s2, zero, cx2, zero, 1.0 / s2, cy2, zero, zero, one])
    h = t_dst_inv @ h_n @ t_src

    h22 = h[..., 2, 2]
    norm = xp.sqrt(xp.sum(xp.reshape(h * h, batch + (9,)), axis=-1))
    by_h22 = xp.abs(h22) > rtol * norm
    sign = xp.where(h22 < 0, -one, one)
    scale = xp.where(by_h22, h22, sign * norm)
    # NumPy turns 0-d results into scalars; hand back arrays for an unbatched call too.
    if isinstance(valid, np.generic):
        valid = np.asarray(valid)
    return h / scale[..., None, None], valid

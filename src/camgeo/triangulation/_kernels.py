"""Compiled kernels of triangulation (numba; imported only when used).

One pass over the points, each reading its observations through a counting
sort by point (``group_by_index``): the rays of its usable views, rotated to
the world, and the centres of their cameras. Per point the work is a few
3 x 3 symmetric solves in closed form (cofactors), never an SVD:

- ``midpoint``: the point nearest to all rays in the least-squares sense,
  ``sum_k (I - d_k d_k^T) (X - C_k) = 0``: one 3 x 3 solve.
- ``linear``: the homogeneous DLT on the rays (Hartley & Zisserman sec. 12.2,
  "Linear-Eigen" in Hartley & Sturm 1997): the unit null vector of the rows
  ``(I - y_k y_k^T) [R_k | t_k]``, i.e. the smallest eigenvector of their
  4 x 4 normal matrix ``M = [[A, b], [b^T, c]]``. It satisfies
  ``(A - mu I) X = -b`` with ``mu`` the smallest eigenvalue, found by three
  Rayleigh-quotient steps from the midpoint (``mu`` is of the order of the
  squared ray noise, far below ``A``'s eigenvalues, so it converges to
  machine precision; ``tests/triangulation`` holds it to an SVD).
  Everything is computed in a frame centred on the point's camera centres and
  scaled by their spread, so that the result does not depend on the world's
  origin or unit.
- ``optimal`` (points with exactly two usable views): Lindstrom's niter2
  ("Triangulation made easy", CVPR 2010) on the normalized image planes
  scaled by each camera's focal lengths, i.e. the correction of smallest
  squared pixel distance, for undistorted pinhole cameras, that puts the two
  measurements on their epipolar lines; then the (now intersecting) rays are
  intersected by the midpoint method. A ray at or beyond 90 degrees from its
  camera's axis (fisheye) has no normalized-plane coordinate: that point,
  and points with other than two views, are triangulated by ``linear``.

Counting the work (100,000 two-view points): ~60 flops per view to rotate
and accumulate, ~120 for the three 3 x 3 solves: ~2.5e7 flops, a few ms.
A batched NumPy SVD of the (6, 4) DLT matrices makes ~30 passes over
(N, 6, 4) arrays and LAPACK calls per point: ~300 ms.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

#: Status codes shared with ``multi_view`` (which names them).
OK = 0
TOO_FEW_VIEWS = 1
DEGENERATE = 2

METHOD_LINEAR = 0
METHOD_MIDPOINT = 1
METHOD_OPTIMAL = 2

# det(A) / (trace(A) / 3)^3 below this: the rays are parallel (for two views it is
# 0.84 sin^2 of their angle: sin < 1.1e-12, the threshold of ``two_view``).
_PARALLEL_DET = 1e-24
# Camera centres closer to their centroid than this fraction of its distance from the
# origin: zero baseline.
_ZERO_BASELINE = 1e-12
_EIGEN_STEPS = 20  # the most Newton steps; 1 or 2 at ordinary noise


@_jit
def group_by_index(indices, count):
    """A stable counting sort: (order, offsets), ``order[offsets[j]:offsets[j + 1]]``
    are the positions holding index j, increasing (indices in [0, count))."""
    m = indices.shape[0]
    offsets = np.zeros(count + 1, dtype=np.int64)
    for k in range(m):
        offsets[indices[k] + 1] += 1
    for j in range(count):
        offsets[j + 1] += offsets[j]
    fill = offsets[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for k in range(m):
        j = indices[k]
        order[fill[j]] = k
        fill[j] += 1
    return order, offsets


@_inline
def _solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2):
    """x = A^-1 b for a symmetric 3 x 3 A (cofactors) and det(A)."""
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det
    x0 = (c00 * b0 + c01 * b1 + c02 * b2) * inv
    x1 = (c01 * b0 + c11 * b1 + c12 * b2) * inv
    x2 = (c02 * b0 + c12 * b1 + c22 * b2) * inv
    return x0, x1, x2, det


@_inline
def _niter2(u1x, u1y, u2x, u2y, f):
    """Lindstrom's niter2: the corrected (u1, u2) with u2^T F u1 = 0 (F is 3 x 3, row-major)."""
    # Lindstrom writes x^T E x' = 0; here x = u2, x' = u1, E = F.
    n0 = f[0, 0] * u1x + f[0, 1] * u1y + f[0, 2]  # S F x'
    n1 = f[1, 0] * u1x + f[1, 1] * u1y + f[1, 2]
    m0 = f[0, 0] * u2x + f[1, 0] * u2y + f[2, 0]  # S F^T x
    m1 = f[0, 1] * u2x + f[1, 1] * u2y + f[2, 1]
    e00, e01, e10, e11 = f[0, 0], f[0, 1], f[1, 0], f[1, 1]
    a = n0 * (e00 * m0 + e01 * m1) + n1 * (e10 * m0 + e11 * m1)
    b = 0.5 * (n0 * n0 + n1 * n1 + m0 * m0 + m1 * m1)
    c = u2x * n0 + u2y * n1 + (f[2, 0] * u1x + f[2, 1] * u1y + f[2, 2])
    d = math.sqrt(max(b * b - a * c, 0.0))
    if b + d <= 0.0:
        return u1x, u1y, u2x, u2y
    lam = c / (b + d)
    dx0, dx1 = lam * n0, lam * n1  # correction of u2
    dy0, dy1 = lam * m0, lam * m1  # correction of u1
    n0, n1 = n0 - (e00 * dy0 + e01 * dy1), n1 - (e10 * dy0 + e11 * dy1)
    m0, m1 = m0 - (e00 * dx0 + e10 * dx1), m1 - (e01 * dx0 + e11 * dx1)
    norm = n0 * n0 + n1 * n1 + m0 * m0 + m1 * m1
    if norm > 0.0:
        lam = lam * 2.0 * d / norm
    return u1x - lam * m0, u1y - lam * m1, u2x - lam * n0, u2y - lam * n1


@_jit
def triangulate(rays_cam, usable, image_idx, order, offsets, rotations, centres, focal, method):
    """Points (P, 3) (NaN where not triangulated) and status (P,) int8 codes.

    ``rays_cam`` (M, 3): each observation's ray in its camera (nonzero);
    ``usable`` (M,): rays to use; ``rotations`` (C, 3, 3): cam_from_world;
    ``centres`` (C, 3): camera centres in the world; ``focal`` (C, 2): fx, fy.
    """
    num_points = offsets.shape[0] - 1
    points = np.full((num_points, 3), np.nan)
    status = np.full(num_points, TOO_FEW_VIEWS, dtype=np.int8)
    dirs = np.empty((8, 3))
    cams = np.empty(8, dtype=np.int64)
    ys = np.empty((8, 3))
    f = np.empty((3, 3))
    for p in range(num_points):
        n = 0
        for q in range(offsets[p], offsets[p + 1]):
            k = order[q]
            if not usable[k]:
                continue
            if n == dirs.shape[0]:
                dirs = np.concatenate((dirs, np.empty_like(dirs)))
                ys = np.concatenate((ys, np.empty_like(ys)))
                cams = np.concatenate((cams, np.empty_like(cams)))
            i = image_idx[k]
            y0, y1, y2 = rays_cam[k, 0], rays_cam[k, 1], rays_cam[k, 2]
            inv = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
            y0, y1, y2 = y0 * inv, y1 * inv, y2 * inv
            ys[n, 0], ys[n, 1], ys[n, 2] = y0, y1, y2
            dirs[n, 0] = rotations[i, 0, 0] * y0 + rotations[i, 1, 0] * y1 + rotations[i, 2, 0] * y2
            dirs[n, 1] = rotations[i, 0, 1] * y0 + rotations[i, 1, 1] * y1 + rotations[i, 2, 1] * y2
            dirs[n, 2] = rotations[i, 0, 2] * y0 + rotations[i, 1, 2] * y1 + rotations[i, 2, 2] * y2
            cams[n] = i
            n += 1
        if n < 2:
            continue
        # The frame of this point: centred on its camera centres, scaled by their spread.
        g0 = g1 = g2 = 0.0
        for v in range(n):
            i = cams[v]
            g0 += centres[i, 0]
            g1 += centres[i, 1]
            g2 += centres[i, 2]
        g0, g1, g2 = g0 / n, g1 / n, g2 / n
        spread = 0.0
        for v in range(n):
            i = cams[v]
            e0, e1, e2 = centres[i, 0] - g0, centres[i, 1] - g1, centres[i, 2] - g2
            spread += e0 * e0 + e1 * e1 + e2 * e2
        scale = math.sqrt(spread / n)
        if not scale > _ZERO_BASELINE * math.sqrt(g0 * g0 + g1 * g1 + g2 * g2):
            status[p] = DEGENERATE
            continue
        eigen = method == METHOD_LINEAR
        if method == METHOD_OPTIMAL:  # the corrected rays meet: their midpoint is exact
            eigen = not (n == 2 and _optimal_rays(ys, dirs, cams, rotations, centres, focal, f))
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0
        b0 = b1 = b2 = cc = 0.0
        inv_scale = 1.0 / scale
        for v in range(n):
            i = cams[v]
            u0 = (centres[i, 0] - g0) * inv_scale
            u1 = (centres[i, 1] - g1) * inv_scale
            u2 = (centres[i, 2] - g2) * inv_scale
            d0, d1, d2 = dirs[v, 0], dirs[v, 1], dirs[v, 2]
            a00 += 1.0 - d0 * d0
            a01 -= d0 * d1
            a02 -= d0 * d2
            a11 += 1.0 - d1 * d1
            a12 -= d1 * d2
            a22 += 1.0 - d2 * d2
            du = d0 * u0 + d1 * u1 + d2 * u2
            b0 -= u0 - d0 * du  # b = -sum (I - d d^T) u
            b1 -= u1 - d1 * du
            b2 -= u2 - d2 * du
            cc += u0 * u0 + u1 * u1 + u2 * u2 - du * du
        x0, x1, x2, det = _solve3(a00, a01, a02, a11, a12, a22, -b0, -b1, -b2)
        trace = a00 + a11 + a22
        if not det > _PARALLEL_DET * (trace / 3.0) ** 3:
            status[p] = DEGENERATE
            continue
        if eigen:
            # Newton on the secular equation f(mu) = c - mu - b^T (A - mu I)^-1 b = 0 from
            # mu = 0 (the midpoint); each step is the Rayleigh quotient of (x, 1). f is
            # decreasing and concave left of A's smallest eigenvalue (its pole): the first
            # step overshoots the root, the next ones come back to it monotonically. A step
            # past the pole (det(A - mu I) <= 0) is halved.
            # Converged when the step moves x by < 1e-12 relative: |step| / lambda_min(A),
            # with lambda_min(A) >= det / (lambda_1 lambda_2) >= 4 det / trace^2.
            tolerance = 4e-12 * det / (trace * trace)
            mu = 0.0
            for _ in range(_EIGEN_STEPS):
                xx = x0 * x0 + x1 * x1 + x2 * x2
                step = (cc - mu + b0 * x0 + b1 * x1 + b2 * x2) / (1.0 + xx)
                for _ in range(60):
                    y0, y1, y2, det_mu = _solve3(
                        a00 - mu - step, a01, a02, a11 - mu - step, a12, a22 - mu - step,
                        -b0, -b1, -b2,
                    )  # fmt: skip
                    if det_mu > 0.0:
                        break
                    step *= 0.5
                mu += step
                x0, x1, x2 = y0, y1, y2
                if not abs(step) > tolerance:
                    break
        points[p, 0] = g0 + scale * x0
        points[p, 1] = g1 + scale * x1
        points[p, 2] = g2 + scale * x2
        if math.isfinite(points[p, 0] + points[p, 1] + points[p, 2]):
            status[p] = OK
        else:
            points[p, 0] = points[p, 1] = points[p, 2] = np.nan
            status[p] = DEGENERATE
    return points, status


@_inline
def _set_direction(dirs, v, r, y0, y1):
    """dirs[v] = R^T y for the ray through (y0, y1, 1), normalized."""
    inv = 1.0 / math.sqrt(y0 * y0 + y1 * y1 + 1.0)
    y0, y1, y2 = y0 * inv, y1 * inv, inv
    dirs[v, 0] = r[0, 0] * y0 + r[1, 0] * y1 + r[2, 0] * y2
    dirs[v, 1] = r[0, 1] * y0 + r[1, 1] * y1 + r[2, 1] * y2
    dirs[v, 2] = r[0, 2] * y0 + r[1, 2] * y1 + r[2, 2] * y2


@_inline
def _optimal_rays(ys, dirs, cams, rotations, centres, focal, f):
    """Replace the two world directions by niter2's corrected rays and return True; leave
    them and return False if a ray has z <= 0 in its camera (no normalized-plane
    coordinate) or the baseline is zero. ``f``: 3 x 3 scratch."""
    z1, z2 = ys[0, 2], ys[1, 2]
    if not (z1 > 1e-12 and z2 > 1e-12):
        return False
    i1, i2 = cams[0], cams[1]
    r1, r2 = rotations[i1], rotations[i2]
    b0 = centres[i2, 0] - centres[i1, 0]
    b1 = centres[i2, 1] - centres[i1, 1]
    b2 = centres[i2, 2] - centres[i1, 2]
    fx1, fy1, fx2, fy2 = focal[i1, 0], focal[i1, 1], focal[i2, 0], focal[i2, 1]
    # E = R2 [b]_x R1^T maps camera 1's normalized points to camera 2's epipolar lines;
    # column j of [b]_x R1^T is b x (row j of R1). F = diag(s2)^-1 E diag(s1)^-1.
    norm = 0.0
    for j in range(3):
        m0 = b1 * r1[j, 2] - b2 * r1[j, 1]
        m1 = b2 * r1[j, 0] - b0 * r1[j, 2]
        m2 = b0 * r1[j, 1] - b1 * r1[j, 0]
        s1 = fx1 if j == 0 else (fy1 if j == 1 else 1.0)
        for a in range(3):
            s2 = fx2 if a == 0 else (fy2 if a == 1 else 1.0)
            f[a, j] = (r2[a, 0] * m0 + r2[a, 1] * m1 + r2[a, 2] * m2) / (s2 * s1)
            norm += f[a, j] * f[a, j]
    if not norm > 0.0:
        return False
    u1x, u1y = fx1 * ys[0, 0] / z1, fy1 * ys[0, 1] / z1
    u2x, u2y = fx2 * ys[1, 0] / z2, fy2 * ys[1, 1] / z2
    u1x, u1y, u2x, u2y = _niter2(u1x, u1y, u2x, u2y, f)
    _set_direction(dirs, 0, r1, u1x / fx1, u1y / fy1)
    _set_direction(dirs, 1, r2, u2x / fx2, u2y / fy2)
    return True


@_jit
def reduce_per_point(order, offsets, used, image_idx, squared_error, in_front, points, centres):
    """Per point: RMS and max reprojection error, all views in front, the largest angle
    (degrees) between the rays from its cameras' centres to it, over the used views."""
    num_points = offsets.shape[0] - 1
    rms = np.full(num_points, np.nan)
    worst = np.full(num_points, np.nan)
    front = np.zeros(num_points, dtype=np.bool_)
    angle = np.full(num_points, np.nan)
    vec = np.empty((8, 3))
    for p in range(num_points):
        if not math.isfinite(points[p, 0]):
            continue
        n = 0
        total = 0.0
        largest = 0.0
        all_front = True
        for q in range(offsets[p], offsets[p + 1]):
            k = order[q]
            if not used[k]:
                continue
            if n == vec.shape[0]:
                vec = np.concatenate((vec, np.empty_like(vec)))
            total += squared_error[k]
            largest = max(largest, squared_error[k])
            all_front = all_front and in_front[k]
            i = image_idx[k]  # atan2(|u x v|, u . v) needs no unit vectors
            vec[n, 0] = points[p, 0] - centres[i, 0]
            vec[n, 1] = points[p, 1] - centres[i, 1]
            vec[n, 2] = points[p, 2] - centres[i, 2]
            n += 1
        if n == 0:
            continue
        rms[p] = math.sqrt(total / n)
        worst[p] = math.sqrt(largest)
        front[p] = all_front
        best = 0.0  # the largest angle through atan2(|u x v|, u . v): exact near 0 and pi
        for v in range(n):
            for w in range(v + 1, n):
                c0 = vec[v, 1] * vec[w, 2] - vec[v, 2] * vec[w, 1]
                c1 = vec[v, 2] * vec[w, 0] - vec[v, 0] * vec[w, 2]
                c2 = vec[v, 0] * vec[w, 1] - vec[v, 1] * vec[w, 0]
                dot = vec[v, 0] * vec[w, 0] + vec[v, 1] * vec[w, 1] + vec[v, 2] * vec[w, 2]
                best = max(best, math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), dot))
        angle[p] = math.degrees(best)
    return rms, worst, front, angle


@_jit
def to_camera(points, point_idx, obs, rotation, translation):
    """``R X + t`` (K, 3) for the points of the observations ``obs`` (K,)."""
    out = np.empty((obs.shape[0], 3))
    for q in range(obs.shape[0]):
        j = point_idx[obs[q]]
        x0, x1, x2 = points[j, 0], points[j, 1], points[j, 2]
        for a in range(3):
            out[q, a] = (
                rotation[a, 0] * x0 + rotation[a, 1] * x1 + rotation[a, 2] * x2 + translation[a]
            )
    return out


@_jit
def to_cameras(points, point_idx, image_idx, obs, rotations, translations):
    """``R_c X + t_c`` (K, 3) for the points of the observations ``obs`` (K,), each in its
    own image's camera ``c = image_idx[obs[q]]``."""
    out = np.empty((obs.shape[0], 3))
    for q in range(obs.shape[0]):
        j = point_idx[obs[q]]
        c = image_idx[obs[q]]
        x0, x1, x2 = points[j, 0], points[j, 1], points[j, 2]
        for a in range(3):
            out[q, a] = (
                rotations[c, a, 0] * x0
                + rotations[c, a, 1] * x1
                + rotations[c, a, 2] * x2
                + translations[c, a]
            )
    return out


@_jit
def observation_checks(evaluated, residuals, projected, rays, points_cam):
    """Per observation: squared reprojection error (inf where the camera cannot project
    the point) and in front (projected, positive depth along its ray), where evaluated."""
    size = evaluated.shape[0]
    squared = np.full(size, np.inf)
    front = np.zeros(size, dtype=np.bool_)
    for k in range(size):
        if evaluated[k] and projected[k]:
            squared[k] = residuals[k, 0] ** 2 + residuals[k, 1] ** 2
            depth = (
                rays[k, 0] * points_cam[k, 0] + rays[k, 1] * points_cam[k, 1]
                + rays[k, 2] * points_cam[k, 2]
            )  # fmt: skip
            front[k] = depth > 0.0
    return squared, front


@_jit
def normal_equations(point_idx, evaluated, image_idx, residuals, projected, d_cam, rotations, size):
    """Per point (size,): ``J^T J`` (3, 3), ``J^T r`` (3,) and ``sum |r|^2`` (inf where a
    camera cannot project it), with ``J = d_pixels/d_points_cam @ R`` per observation."""
    hessian = np.zeros((size, 3, 3))
    gradient = np.zeros((size, 3))
    cost = np.zeros(size)
    jac = np.empty((2, 3))
    for k in range(evaluated.shape[0]):
        if not evaluated[k]:
            continue
        p = point_idx[k]
        if not projected[k]:
            cost[p] = np.inf
            continue
        i = image_idx[k]
        for a in range(2):
            for b in range(3):
                jac[a, b] = (
                    d_cam[k, a, 0] * rotations[i, 0, b] + d_cam[k, a, 1] * rotations[i, 1, b]
                    + d_cam[k, a, 2] * rotations[i, 2, b]
                )  # fmt: skip
        r0, r1 = residuals[k, 0], residuals[k, 1]
        cost[p] += r0 * r0 + r1 * r1
        for b in range(3):
            gradient[p, b] += jac[0, b] * r0 + jac[1, b] * r1
            for c in range(3):
                hessian[p, b, c] += jac[0, b] * jac[0, c] + jac[1, b] * jac[1, c]
    return hessian, gradient, cost


@_jit
def two_view_valid(points, y1, y2, rotation, translation, parallel_sin):
    """In front of both cameras along the rays, rays not parallel, finite: (N,) bool."""
    n = points.shape[0]
    valid = np.zeros(n, dtype=np.bool_)
    for p in range(n):
        x0, x1, x2 = points[p, 0], points[p, 1], points[p, 2]
        if not math.isfinite(x0 + x1 + x2):
            continue
        a0, a1, a2 = y1[p, 0], y1[p, 1], y1[p, 2]
        b0, b1, b2 = y2[p, 0], y2[p, 1], y2[p, 2]
        # ray 2 in camera 1: R^T y2
        d0 = rotation[0, 0] * b0 + rotation[1, 0] * b1 + rotation[2, 0] * b2
        d1 = rotation[0, 1] * b0 + rotation[1, 1] * b1 + rotation[2, 1] * b2
        d2 = rotation[0, 2] * b0 + rotation[1, 2] * b1 + rotation[2, 2] * b2
        c0, c1, c2 = a1 * d2 - a2 * d1, a2 * d0 - a0 * d2, a0 * d1 - a1 * d0
        norms = math.sqrt((a0 * a0 + a1 * a1 + a2 * a2) * (b0 * b0 + b1 * b1 + b2 * b2))
        if not math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) > parallel_sin * norms:
            continue
        depth2 = 0.0
        for a in range(3):
            xc = rotation[a, 0] * x0 + rotation[a, 1] * x1 + rotation[a, 2] * x2 + translation[a]
            depth2 += xc * y2[p, a]
        valid[p] = a0 * x0 + a1 * x1 + a2 * x2 > 0.0 and depth2 > 0.0
    return valid


@_jit
def damped_steps(hessian, gradient, damping, idx):
    """Levenberg-Marquardt steps of the points ``idx``: ``(H + lambda diag(H)) s = -g``
    (K, 3), and the decrease the Gauss-Newton model predicts, ``-g.s - s^T H s / 2`` (K,)."""
    steps = np.empty((idx.shape[0], 3))
    predicted = np.empty(idx.shape[0])
    for q in range(idx.shape[0]):
        p = idx[q]
        h = hessian[p]
        g0, g1, g2 = gradient[p, 0], gradient[p, 1], gradient[p, 2]
        lam = damping[p]
        s0, s1, s2, _ = _solve3(
            h[0, 0] + lam * max(h[0, 0], 1e-12), h[0, 1], h[0, 2],
            h[1, 1] + lam * max(h[1, 1], 1e-12), h[1, 2],
            h[2, 2] + lam * max(h[2, 2], 1e-12), -g0, -g1, -g2,
        )  # fmt: skip
        steps[q, 0], steps[q, 1], steps[q, 2] = s0, s1, s2
        hs0 = h[0, 0] * s0 + h[0, 1] * s1 + h[0, 2] * s2
        hs1 = h[1, 0] * s0 + h[1, 1] * s1 + h[1, 2] * s2
        hs2 = h[2, 0] * s0 + h[2, 1] * s1 + h[2, 2] * s2
        predicted[q] = -(g0 * s0 + g1 * s1 + g2 * s2) - 0.5 * (s0 * hs0 + s1 * hs1 + s2 * hs2)
    return steps, predicted


@_jit
def accept_steps(
    idx, steps, predicted, points, hessian, gradient, cost, new_hessian, new_gradient, new_cost,
    damping, active, step_tol, cost_tol, damping_max,
):  # fmt: skip
    """Take the steps that lower their point's cost (dividing its damping by 10), refuse
    the others (multiplying it by 10), and stop the points that converged (in place)."""
    for q in range(idx.shape[0]):
        p = idx[q]
        s0, s1, s2 = steps[q, 0], steps[q, 1], steps[q, 2]
        if new_cost[p] < cost[p]:
            decrease = cost[p] - new_cost[p]
            previous = cost[p]
            points[p, 0] += s0
            points[p, 1] += s1
            points[p, 2] += s2
            hessian[p] = new_hessian[p]
            gradient[p] = new_gradient[p]
            cost[p] = new_cost[p]
            damping[p] = max(damping[p] / 10.0, 1e-12)
            if decrease <= cost_tol * previous:
                active[p] = False
        else:
            damping[p] *= 10.0
            if damping[p] > damping_max:
                active[p] = False
        size = math.sqrt(points[p, 0] ** 2 + points[p, 1] ** 2 + points[p, 2] ** 2)
        if math.sqrt(s0 * s0 + s1 * s1 + s2 * s2) <= step_tol * (size + step_tol):
            active[p] = False
        if predicted[q] <= cost_tol * cost[p]:
            active[p] = False

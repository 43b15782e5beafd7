"""Compiled kernels of bundle adjustment (numba): reprojection residuals and their Jacobians.

One pass over the observations computes, for the pinhole family without
skew or tilt (0, 4, 5, 8 or 12 of OpenCV's coefficients), the residual
``pixel(cam_from_world, point_world, intrinsics) - observed`` and its
Jacobians with respect to the pose step (left SE(3) update, ``(v, omega)``),
the world point and the refined intrinsics, in one loop without temporaries.
The equations are those of ``camera/models/pinhole.py`` (its module
docstring); ``tests/reconstruction/test_bundle.py`` holds this kernel to
``PinholeModel.project_with_jacobians`` and to central differences.

Why compiled: the vectorized chain rule (projection Jacobians, then the
pose and point products) makes ~60 temporaries of M x 2 x 6 numbers; for
250,000 observations that is ~120 ms per evaluation against ~6 ms here.

Absent coefficients are passed as zeros, which leaves every formula exact.
``refined`` lists the columns of the intrinsics Jacobian: a parameter column
(0 = fx, 1 = fy, 2 = cx, 3 = cy, 4 + i = the i-th coefficient) or ``TIED_F``
for a focal length shared by fx and fy (the sum of both columns).
"""

from __future__ import annotations

import numba

__all__ = [
    "TIED_F",
    "pinhole_reprojection",
    "pinhole_residuals",
    "pinhole_residuals_and_depths",
]

#: ``refined`` code of a tied focal length fx = fy = f.
TIED_F = -1

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

# A point this close to (or behind) the camera plane divides by this depth
# instead: its residual is huge but finite, so the optimizer rejects the
# step that put it there instead of stopping on a NaN.
_MIN_DEPTH = 1e-12


@_inline
def _safe_depth(z):
    if abs(z) < _MIN_DEPTH:
        return _MIN_DEPTH
    return z


@_inline
def _residual(points, rotations, translations, params, j, i, u, v):
    """``(pixel - (u, v), depth)`` of world point j in camera i."""
    r = rotations[i]
    px = points[j, 0]
    py = points[j, 1]
    pz = points[j, 2]
    qx = r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + translations[i, 0]
    qy = r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + translations[i, 1]
    depth = r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + translations[i, 2]
    qz = _safe_depth(depth)
    k = params[i]
    x = qx / qz
    y = qy / qz
    s = x * x + y * y
    num = 1.0 + s * (k[4] + s * (k[5] + s * k[8]))
    den = 1.0 + s * (k[9] + s * (k[10] + s * k[11]))
    f = num / den
    xy2 = 2.0 * x * y
    xpp = x * f + k[6] * xy2 + k[7] * (s + 2.0 * x * x) + s * (k[12] + k[13] * s)
    ypp = y * f + k[6] * (s + 2.0 * y * y) + k[7] * xy2 + s * (k[14] + k[15] * s)
    return k[0] * xpp + k[2] - u, k[1] * ypp + k[3] - v, depth


@_jit
def pinhole_residuals(points, rotations, translations, params, point_idx, image_idx, pixels, out):
    """Residuals (M, 2) only (the cost of a rejected step needs nothing more)."""
    for o in range(point_idx.shape[0]):
        out[o, 0], out[o, 1], _ = _residual(
            points, rotations, translations, params, point_idx[o], image_idx[o], pixels[o, 0],
            pixels[o, 1],
        )  # fmt: skip


@_jit
def pinhole_residuals_and_depths(
    points, rotations, translations, params, point_idx, image_idx, pixels, out, depths
):
    """Residuals (M, 2) and the depth (z in the camera frame) of each observation's point (M,)."""
    for o in range(point_idx.shape[0]):
        out[o, 0], out[o, 1], depths[o] = _residual(
            points, rotations, translations, params, point_idx[o], image_idx[o], pixels[o, 0],
            pixels[o, 1],
        )  # fmt: skip


@_jit
def pinhole_reprojection(
    points,
    rotations,
    translations,
    params,
    point_idx,
    image_idx,
    pixels,
    refined,
    residuals,
    d_pose,
    d_point,
    d_intrinsics,
):
    """Residuals (M, 2) and Jacobians: pose (M, 2, 6), point (M, 2, 3), intrinsics (M, 2, K).

    ``params`` (N, 16) holds per camera ``fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4``
    (zeros where absent); ``refined`` (K,) the intrinsics columns (module docstring).
    """
    m = point_idx.shape[0]
    num_refined = refined.shape[0]
    for o in range(m):
        j = point_idx[o]
        i = image_idx[o]
        r = rotations[i]
        px = points[j, 0]
        py = points[j, 1]
        pz = points[j, 2]
        qx = r[0, 0] * px + r[0, 1] * py + r[0, 2] * pz + translations[i, 0]
        qy = r[1, 0] * px + r[1, 1] * py + r[1, 2] * pz + translations[i, 1]
        qz = _safe_depth(r[2, 0] * px + r[2, 1] * py + r[2, 2] * pz + translations[i, 2])
        k = params[i]
        fx = k[0]
        fy = k[1]
        k1 = k[4]
        k2 = k[5]
        p1 = k[6]
        p2 = k[7]
        k3 = k[8]
        k4 = k[9]
        k5 = k[10]
        k6 = k[11]
        s1 = k[12]
        s2 = k[13]
        s3 = k[14]
        s4 = k[15]
        inv_z = 1.0 / qz
        x = qx * inv_z
        y = qy * inv_z
        s = x * x + y * y
        num = 1.0 + s * (k1 + s * (k2 + s * k3))
        inv_den = 1.0 / (1.0 + s * (k4 + s * (k5 + s * k6)))
        f = num * inv_den
        num_p = k1 + s * (2.0 * k2 + 3.0 * k3 * s)
        den_p = k4 + s * (2.0 * k5 + 3.0 * k6 * s)
        fp = (num_p - f * den_p) * inv_den
        xy2 = 2.0 * x * y
        xpp = x * f + p1 * xy2 + p2 * (s + 2.0 * x * x) + s * (s1 + s2 * s)
        ypp = y * f + p1 * (s + 2.0 * y * y) + p2 * xy2 + s * (s3 + s4 * s)
        residuals[o, 0] = fx * xpp + k[2] - pixels[o, 0]
        residuals[o, 1] = fy * ypp + k[3] - pixels[o, 1]
        # d (x", y") / d (x, y)
        two_fp = 2.0 * fp
        cross = fp * xy2 + 2.0 * (p1 * x + p2 * y)
        q1 = 2.0 * s1 + 4.0 * s2 * s
        q3 = 2.0 * s3 + 4.0 * s4 * s
        j11 = f + two_fp * x * x + 2.0 * p1 * y + 6.0 * p2 * x + q1 * x
        j12 = cross + q1 * y
        j21 = cross + q3 * x
        j22 = f + two_fp * y * y + 6.0 * p1 * y + 2.0 * p2 * x + q3 * y
        # d pixel / d (x, y), then / d point_cam through x = X / Z, y = Y / Z.
        a11 = fx * j11 * inv_z
        a12 = fx * j12 * inv_z
        a21 = fy * j21 * inv_z
        a22 = fy * j22 * inv_z
        b13 = -(a11 * x + a12 * y)
        b23 = -(a21 * x + a22 * y)
        # d point_cam / d point_world = R; d point_cam / d (v, omega) = [I | -hat(p_cam)].
        for c in range(3):
            d_point[o, 0, c] = a11 * r[0, c] + a12 * r[1, c] + b13 * r[2, c]
            d_point[o, 1, c] = a21 * r[0, c] + a22 * r[1, c] + b23 * r[2, c]
        d_pose[o, 0, 0] = a11
        d_pose[o, 0, 1] = a12
        d_pose[o, 0, 2] = b13
        d_pose[o, 1, 0] = a21
        d_pose[o, 1, 1] = a22
        d_pose[o, 1, 2] = b23
        # -hat(q) = [[0, qz, -qy], [-qz, 0, qx], [qy, -qx, 0]]
        d_pose[o, 0, 3] = -a12 * qz + b13 * qy
        d_pose[o, 0, 4] = a11 * qz - b13 * qx
        d_pose[o, 0, 5] = -a11 * qy + a12 * qx
        d_pose[o, 1, 3] = -a22 * qz + b23 * qy
        d_pose[o, 1, 4] = a21 * qz - b23 * qx
        d_pose[o, 1, 5] = -a21 * qy + a22 * qx
        for c in range(num_refined):
            column = refined[c]
            du = 0.0
            dv = 0.0
            if column == TIED_F:
                du = xpp
                dv = ypp
            elif column == 0:
                du = xpp
            elif column == 1:
                dv = ypp
            elif column == 2:
                du = 1.0
            elif column == 3:
                dv = 1.0
            else:
                dx = 0.0
                dy = 0.0
                coefficient = column - 4
                if coefficient == 0:  # k1
                    dx = x * s * inv_den
                    dy = y * s * inv_den
                elif coefficient == 1:  # k2
                    dx = x * s * s * inv_den
                    dy = y * s * s * inv_den
                elif coefficient == 2:  # p1
                    dx = xy2
                    dy = s + 2.0 * y * y
                elif coefficient == 3:  # p2
                    dx = s + 2.0 * x * x
                    dy = xy2
                elif coefficient == 4:  # k3
                    dx = x * s * s * s * inv_den
                    dy = y * s * s * s * inv_den
                elif coefficient <= 7:  # k4, k5, k6: -f s^n / D
                    power = s ** (coefficient - 4)
                    dx = -x * f * power * inv_den
                    dy = -y * f * power * inv_den
                elif coefficient == 8:  # s1
                    dx = s
                elif coefficient == 9:  # s2
                    dx = s * s
                elif coefficient == 10:  # s3
                    dy = s
                elif coefficient == 11:  # s4
                    dy = s * s
                du = fx * dx
                dv = fy * dy
            d_intrinsics[o, 0, c] = du
            d_intrinsics[o, 1, c] = dv

"""The renderer's NumPy reference: every triangle against every pixel ray, no binning.

The same formulas as the C++ kernels (``cpp/render/``), written as
plain element-wise NumPy in the same order of operations, so the two agree
to the last bit: the edge normals ``n0 = v1 x v2``, ``n1 = v2 x v0``,
``n2 = v0 x v1`` and ``n = (v1 - v0) x (v2 - v0)`` times ``sign(D)``, the test
``d . n_i >= 0``, ``d . n > 0`` and the distance ``t = |D| / (d . n)``; the
nearest hit wins, the smaller triangle index on a tie. Its cost is
pixels x triangles: for tiny images in tests
(``render_scene(..., method="brute_force")``).
"""

from __future__ import annotations

import numpy as np

from camgeo.render._layout import ACTIVE, CULLED, DEGENERATE, EDGE_ON

#: Pixels per block: a block costs 5 (pixels x triangles) float64 temporaries.
_BLOCK = 256


def _cross(a, b):
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def setup(vertices_cam, faces, skip, cull_backfaces):
    """Signed normals (F, 4, 3), |D| (F,) and status (F,), as ``setup_triangles`` (C++)."""
    v0, v1, v2 = vertices_cam[faces[:, 0]], vertices_cam[faces[:, 1]], vertices_cam[faces[:, 2]]
    n0, n1, n2 = _cross(v1, v2), _cross(v2, v0), _cross(v0, v1)
    n = _cross(v1 - v0, v2 - v0)
    d = v0[:, 0] * n[:, 0] + v0[:, 1] * n[:, 1] + v0[:, 2] * n[:, 2]
    status = np.full(faces.shape[0], ACTIVE, np.int8)
    status[d == 0.0] = EDGE_ON
    if cull_backfaces:
        status[(d > 0.0) & (status == ACTIVE)] = CULLED
    status[skip] = DEGENERATE
    sign = np.where(d > 0.0, 1.0, -1.0)[:, None, None]
    normals = sign * np.stack([n0, n1, n2, n], axis=1)
    return normals, np.abs(d), status


def _dot(rays, normals):
    """d . n for every (pixel, triangle): (P, F), in the kernels' order of operations."""
    x, y, z = rays[:, 0, None], rays[:, 1, None], rays[:, 2, None]
    return x * normals[None, :, 0] + y * normals[None, :, 1] + z * normals[None, :, 2]


def trace(rays, vertices_cam, faces, skip, cull_backfaces):
    """Nearest hit per ray: distance (P,) (inf where none), triangle (P,) (-1), weights (P, 3).

    ``rays`` (P, 3) unit rays in the camera frame, ``(0, 0, 0)`` for pixels
    without a ray.
    """
    normals, abs_d, status = setup(vertices_cam, faces, skip, cull_backfaces)
    active = np.flatnonzero(status == ACTIVE)
    normals, abs_d = normals[active], abs_d[active]
    count = rays.shape[0]
    best_t = np.full(count, np.inf)
    best_f = np.full(count, -1, np.int64)
    weights = np.zeros((count, 3))
    if active.size == 0:
        return best_t, best_f, weights
    with np.errstate(divide="ignore", invalid="ignore"):
        for start in range(0, count, _BLOCK):
            block = rays[start : start + _BLOCK]
            s0 = _dot(block, normals[:, 0])
            s1 = _dot(block, normals[:, 1])
            s2 = _dot(block, normals[:, 2])
            s = _dot(block, normals[:, 3])
            t = abs_d[None, :] / s
            hit = (s0 >= 0.0) & (s1 >= 0.0) & (s2 >= 0.0) & (s > 0.0)
            t = np.where(hit, t, np.inf)
            nearest = np.argmin(t, axis=1)  # the first of equal minima: the smaller index
            rows = np.arange(block.shape[0])
            found = np.isfinite(t[rows, nearest])
            best_t[start : start + _BLOCK] = np.where(found, t[rows, nearest], np.inf)
            best_f[start : start + _BLOCK] = np.where(found, active[nearest], -1)
            b = np.stack([s0[rows, nearest], s1[rows, nearest], s2[rows, nearest]], axis=-1)
            total = b[:, 0] + b[:, 1] + b[:, 2]
            total = np.where(total > 0.0, total, 1.0)
            weights[start : start + _BLOCK] = np.where(found[:, None], b / total[:, None], 0.0)
    return best_t, best_f, weights

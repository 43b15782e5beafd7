"""The compiled triangulation kernels (``cpp/triangulation/``) against NumPy oracles.

The oracles are plain NumPy (SVD, ``lstsq``, ``solve``, ``np.add.at``) or a direct
transcription of a kernel's rule (Lindstrom's niter2, the accept/refuse rule); the
public behaviour of the kernels is tested in ``test_multi_view.py`` and
``test_two_view.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.lie import so3

kernels = _compiled.core("triangulation")


def _scene(rng, num_points=300, num_cameras=6, noise=1e-3):
    """Rays (M, 3) of points seen by 1 to num_cameras cameras each, shuffled."""
    rotations = np.stack([np.asarray(so3.exp(rng.normal(0, 0.3, 3))) for _ in range(num_cameras)])
    centres = rng.normal(0.0, 1.0, (num_cameras, 3))
    points = rng.normal(0.0, 1.0, (num_points, 3)) + [0.0, 0.0, 6.0]
    point_idx, image_idx = [], []
    for p in range(num_points):
        cams = rng.choice(num_cameras, size=rng.integers(1, num_cameras + 1), replace=False)
        point_idx += [p] * len(cams)
        image_idx += list(cams)
    perm = rng.permutation(len(point_idx))
    point_idx = np.array(point_idx, dtype=np.int64)[perm]
    image_idx = np.array(image_idx, dtype=np.int64)[perm]
    rays = np.einsum("mij,mj->mi", rotations[image_idx], points[point_idx] - centres[image_idx])
    rays += rng.normal(0.0, noise, rays.shape)
    usable = rng.random(len(rays)) > 0.1
    focal = rng.uniform(300.0, 800.0, (num_cameras, 2))
    return rays, usable, point_idx, image_idx, rotations, centres, focal


def _views(point_idx, usable, p):
    return np.flatnonzero((point_idx == p) & usable)


def test_group_by_index_is_a_stable_counting_sort(rng):
    indices = rng.integers(0, 50, 1000)
    order, offsets = kernels.group_by_index(indices, 60)
    np.testing.assert_array_equal(order, np.argsort(indices, kind="stable"))
    np.testing.assert_array_equal(
        offsets, np.concatenate([[0], np.cumsum(np.bincount(indices, minlength=60))])
    )
    order, offsets = kernels.group_by_index(np.zeros(0, dtype=np.int64), 3)
    assert order.shape == (0,) and offsets.tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("method", ["linear", "midpoint"])
def test_triangulate_matches_svd_and_least_squares(rng, method):
    rays, usable, point_idx, image_idx, rotations, centres, focal = _scene(rng)
    order, offsets = kernels.group_by_index(point_idx, 300)
    code = kernels.METHOD_LINEAR if method == "linear" else kernels.METHOD_MIDPOINT
    points, status = kernels.triangulate(
        rays, usable, image_idx, order, offsets, rotations, centres, focal, code
    )
    translations = -np.einsum("cij,cj->ci", rotations, centres)
    for p in range(300):
        k = _views(point_idx, usable, p)
        if len(k) < 2:
            assert status[p] == kernels.TOO_FEW_VIEWS and np.isnan(points[p]).all()
            continue
        assert status[p] == kernels.OK
        y = rays[k] / np.linalg.norm(rays[k], axis=1, keepdims=True)
        c = image_idx[k]
        if method == "linear":  # H&Z 12.2 on rays, in the frame of the point's cameras
            g = centres[c].mean(axis=0)
            s = np.sqrt(np.mean(np.sum((centres[c] - g) ** 2, axis=1)))
            blocks = []
            for yk, ck in zip(y, c, strict=True):
                proj = np.hstack(
                    [rotations[ck], (rotations[ck] @ g + translations[ck])[:, None] / s]
                )
                blocks.append((np.eye(3) - np.outer(yk, yk)) @ proj)
            h = np.linalg.svd(np.vstack(blocks))[2][-1]
            expected = g + s * h[:3] / h[3]
        else:  # sum_k (I - d d^T)(X - C_k) = 0
            d = np.einsum("kji,kj->ki", rotations[c], y)
            proj = np.eye(3) - np.einsum("ki,kj->kij", d, d)
            expected = np.linalg.solve(proj.sum(0), np.einsum("kij,kj->i", proj, centres[c]))
        np.testing.assert_allclose(points[p], expected, rtol=1e-9, atol=1e-9)


def _niter2(u1, u2, f):
    """Lindstrom's niter2 (CVPR 2010, Listing 3), vectorized: x = u2, x' = u1, E = F."""
    x, xp = np.column_stack([u2, np.ones(len(u2))]), np.column_stack([u1, np.ones(len(u1))])
    s = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    e_tilde = f[:2, :2]
    n = xp @ f.T @ s.T
    m = x @ f @ s.T
    a = np.einsum("ni,ij,nj->n", n, e_tilde, m)
    b = 0.5 * (np.sum(n * n, 1) + np.sum(m * m, 1))
    c = np.einsum("ni,ij,nj->n", x, f, xp)
    d = np.sqrt(np.maximum(b * b - a * c, 0.0))
    lam = c / (b + d)
    dx, dxp = lam[:, None] * n, lam[:, None] * m
    n = n - dxp @ e_tilde.T
    m = m - dx @ e_tilde
    lam = lam * 2.0 * d / (np.sum(n * n, 1) + np.sum(m * m, 1))
    return u1 - lam[:, None] * m, u2 - lam[:, None] * n


def test_triangulate_optimal_is_niter2_then_the_midpoint(rng):
    rays, usable, point_idx, image_idx, rotations, centres, focal = _scene(rng, num_cameras=2)
    usable[:] = True
    order, offsets = kernels.group_by_index(point_idx, 300)
    args = (rays, usable, image_idx, order, offsets, rotations, centres, focal)
    optimal, status = kernels.triangulate(*args, kernels.METHOD_OPTIMAL)
    linear, _ = kernels.triangulate(*args, kernels.METHOD_LINEAR)
    b = centres[1] - centres[0]
    skew = np.array([[0.0, -b[2], b[1]], [b[2], 0.0, -b[0]], [-b[1], b[0], 0.0]])
    essential = rotations[1] @ skew @ rotations[0].T
    s1, s2 = np.array([*focal[0], 1.0]), np.array([*focal[1], 1.0])
    fundamental = essential / np.outer(s2, s1)
    for p in range(300):
        k = order[offsets[p] : offsets[p + 1]]
        if len(k) == 1:
            continue
        k = k[np.argsort(image_idx[k])]  # camera 0 first, as the kernel reads them
        assert status[p] == kernels.OK
        u1 = focal[0] * rays[k[0], :2] / rays[k[0], 2]
        u2 = focal[1] * rays[k[1], :2] / rays[k[1], 2]
        c1, c2 = _niter2(u1[None], u2[None], fundamental)
        assert abs(np.r_[c2[0], 1.0] @ fundamental @ np.r_[c1[0], 1.0]) < 1e-12
        dirs = [
            rotations[i].T @ np.r_[c[0] / focal[i], 1.0] for i, c in ((0, c1), (1, c2))
        ]  # the corrected rays meet: their midpoint is their intersection
        a = np.column_stack([dirs[0], -dirs[1]])
        depth = np.linalg.lstsq(a, b, rcond=None)[0]
        expected = centres[0] + depth[0] * dirs[0]
        np.testing.assert_allclose(optimal[p], expected, rtol=1e-8, atol=1e-8)
        assert np.linalg.norm(optimal[p] - linear[p]) < 0.05


def test_triangulate_marks_degenerate_geometry():
    rays = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    order, offsets = kernels.group_by_index(np.array([0, 0]), 1)
    rotations = np.stack([np.eye(3), np.eye(3)])
    for centres in (np.zeros((2, 3)), [[0.0, 0, 0], [1.0, 0, 0]], [[5.0, 5, 5], [5.0, 5, 5]]):
        for method in (0, 1, 2):
            points, status = kernels.triangulate(
                rays, np.ones(2, bool), np.array([0, 1]), order, offsets, rotations,
                np.asarray(centres, dtype=float), np.ones((2, 2)), method,
            )  # fmt: skip
            assert status.tolist() == [kernels.DEGENERATE] and np.isnan(points).all()


def test_per_observation_and_per_point_checks(rng):
    rays, usable, point_idx, image_idx, rotations, centres, focal = _scene(rng)
    translations = -np.einsum("cij,cj->ci", rotations, centres)
    order, offsets = kernels.group_by_index(point_idx, 300)
    points, _ = kernels.triangulate(
        rays, usable, image_idx, order, offsets, rotations, centres, focal, 0
    )
    obs = np.flatnonzero(usable)
    cam = kernels.to_cameras(points, point_idx, image_idx, obs, rotations, translations)
    expected = np.einsum("kij,kj->ki", rotations[image_idx[obs]], points[point_idx[obs]])
    np.testing.assert_allclose(cam, expected + translations[image_idx[obs]], rtol=1e-15, atol=1e-14)

    m = len(rays)
    points_cam = kernels.to_cameras(
        points, point_idx, image_idx, np.arange(m), rotations, translations
    )
    residuals = rng.normal(size=(m, 2))
    projected = rng.random(m) > 0.1
    squared, front = kernels.observation_checks(usable, residuals, projected, rays, points_cam)
    ok = usable & projected
    np.testing.assert_array_equal(squared[ok], np.sum(residuals[ok] ** 2, axis=1))
    assert np.isinf(squared[~ok]).all() and not front[~ok].any()
    np.testing.assert_array_equal(front[ok], np.sum(rays * points_cam, axis=1)[ok] > 0)

    rms, worst, in_front, angle = kernels.reduce_per_point(
        order, offsets, usable, image_idx, squared, front, points, centres
    )
    for p in range(300):
        k = _views(point_idx, usable, p)
        if not np.isfinite(points[p, 0]):
            assert np.isnan([rms[p], worst[p], angle[p]]).all() and not in_front[p]
            continue
        np.testing.assert_allclose(rms[p], np.sqrt(np.mean(squared[k])), rtol=1e-14)
        np.testing.assert_allclose(worst[p], np.sqrt(np.max(squared[k])), rtol=1e-14)
        assert in_front[p] == front[k].all()
        v = points[p] - centres[image_idx[k]]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        cosines = np.clip(v @ v.T, -1.0, 1.0)
        np.testing.assert_allclose(angle[p], np.degrees(np.arccos(cosines.min())), atol=1e-6)


def test_two_view_valid(rng):
    n = 2000
    rotation = np.asarray(so3.exp([0.1, -0.2, 0.05]))
    translation = np.array([-1.0, 0.1, 0.0])
    points = rng.normal(size=(n, 3)) * [2, 2, 4]
    y1 = points + rng.normal(0, 0.3, (n, 3))
    y2 = points @ rotation.T + translation + rng.normal(0, 0.3, (n, 3))
    y2[::9] = y1[::9] @ rotation.T  # parallel rays
    points[::13] = np.nan
    valid = kernels.two_view_valid(points, y1, y2, rotation, translation, 1e-12)
    sin = np.linalg.norm(np.cross(y1, y2 @ rotation), axis=1)
    sin /= np.linalg.norm(y1, axis=1) * np.linalg.norm(y2, axis=1)
    expected = (
        np.isfinite(points).all(axis=1)
        & (sin > 1e-12)
        & (np.sum(y1 * points, axis=1) > 0)
        & (np.sum(y2 * (points @ rotation.T + translation), axis=1) > 0)
    )
    np.testing.assert_array_equal(valid, expected)
    assert 0 < valid.sum() < n


def test_normal_equations_and_damped_steps(rng):
    m, p, c = 500, 120, 4
    point_idx = rng.integers(0, p - 5, m)  # the last points have no observation
    image_idx = rng.integers(0, c, m)
    evaluated = rng.random(m) > 0.2
    projected = rng.random(m) > 0.05
    residuals = rng.normal(size=(m, 2))
    d_cam = rng.normal(size=(m, 2, 3))
    rotations = np.stack([np.asarray(so3.exp(rng.normal(size=3))) for _ in range(c)])
    hessian, gradient, cost = kernels.normal_equations(
        point_idx, evaluated, image_idx, residuals, projected, d_cam, rotations, p
    )
    jac = d_cam @ rotations[image_idx]
    ok = evaluated & projected
    h = np.zeros((p, 3, 3))
    g = np.zeros((p, 3))
    e = np.zeros(p)
    np.add.at(h, point_idx[ok], np.einsum("kai,kaj->kij", jac[ok], jac[ok]))
    np.add.at(g, point_idx[ok], np.einsum("kai,ka->ki", jac[ok], residuals[ok]))
    np.add.at(e, point_idx[ok], np.sum(residuals[ok] ** 2, axis=1))
    e[point_idx[evaluated & ~projected]] = np.inf
    np.testing.assert_allclose(hessian, h, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(gradient, g, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cost, e, rtol=1e-12)

    damping = rng.uniform(1e-4, 1.0, p)
    idx = np.flatnonzero(np.isfinite(cost) & (cost > 0))
    steps, predicted = kernels.damped_steps(hessian, gradient, damping, idx)
    for q, i in enumerate(idx):
        diag = np.maximum(np.diag(hessian[i]), 1e-12)
        expected = np.linalg.solve(hessian[i] + damping[i] * np.diag(diag), -gradient[i])
        np.testing.assert_allclose(steps[q], expected, rtol=1e-8, atol=1e-12)
        model = -gradient[i] @ steps[q] - 0.5 * steps[q] @ hessian[i] @ steps[q]
        np.testing.assert_allclose(predicted[q], model, rtol=1e-8, atol=1e-14)


def test_accept_steps_follows_the_rule(rng):
    p = 200
    points = rng.normal(size=(p, 3))
    hessian = rng.normal(size=(p, 3, 3))
    gradient = rng.normal(size=(p, 3))
    cost = rng.uniform(1.0, 2.0, p)
    new_cost = cost * rng.choice([0.5, 1.0 - 1e-13, 1.5], p)
    damping = rng.choice([1e-3, 1e-12, 1e9, 1e10], p)
    idx = np.flatnonzero(rng.random(p) > 0.2)
    steps = rng.normal(size=(len(idx), 3)) * rng.choice([1.0, 1e-12], (len(idx), 1))
    predicted = rng.choice([1.0, 1e-14], len(idx))
    state = [points.copy(), hessian.copy(), gradient.copy(), cost.copy(), damping.copy()]
    active = np.ones(p, dtype=bool)
    new_h, new_g = rng.normal(size=(p, 3, 3)), rng.normal(size=(p, 3))
    kernels.accept_steps(
        idx, steps, predicted, *state[:4], new_h, new_g, new_cost, state[4], active,
        1e-9, 1e-12, 1e10,
    )  # fmt: skip
    x, h, g, c, d = state
    for q, i in enumerate(idx):
        better = new_cost[i] < cost[i]
        np.testing.assert_array_equal(x[i], points[i] + steps[q] if better else points[i])
        np.testing.assert_array_equal(h[i], new_h[i] if better else hessian[i])
        np.testing.assert_array_equal(g[i], new_g[i] if better else gradient[i])
        assert c[i] == (new_cost[i] if better else cost[i])
        assert d[i] == (max(damping[i] / 10, 1e-12) if better else damping[i] * 10)
        stop = (better and cost[i] - new_cost[i] <= 1e-12 * cost[i]) or (not better and d[i] > 1e10)
        stop |= np.linalg.norm(steps[q]) <= 1e-9 * (np.linalg.norm(x[i]) + 1e-9)
        stop |= predicted[q] <= 1e-12 * c[i]
        assert active[i] == (not stop)
    untouched = np.setdiff1d(np.arange(p), idx)
    np.testing.assert_array_equal(x[untouched], points[untouched])
    assert active[untouched].all()

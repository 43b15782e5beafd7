"""The compiled two-view kernels (C++, ``camgeo._core.epipolar``) against their references."""

from __future__ import annotations

import numpy as np
import pytest

import camgeo.epipolar.solvers._relpose_5pt as relpose_module
from camgeo import _compiled
from camgeo.epipolar import find_essential_matrix, find_fundamental_matrix, find_homography
from camgeo.epipolar.estimators import (
    EssentialEstimator,
    FundamentalEstimator,
    HomographyEstimator,
    fundamental_refit,
    homography_normal_dlt,
)
from camgeo.epipolar.solvers import homography_4pt
from camgeo.epipolar.solvers._fundamental_7pt import _solve as solve_7pt_reference
from camgeo.homogeneous import homography_dlt

kernels = _compiled.core("epipolar")
MIX = np.ascontiguousarray(relpose_module._MIX)


@pytest.fixture
def reference():
    """The estimators take the vectorized reference inside ``with reference():``."""
    return _compiled.references


def _same_solutions(models, counts, reference_models, reference_counts, atol):
    """Each reference solution is a compiled one up to sign (orders may differ)."""
    np.testing.assert_array_equal(counts, reference_counts)
    for k in range(len(counts)):
        for a in range(reference_counts[k]):
            gap = min(
                min(np.abs(models[k, b] - reference_models[k, a]).max(),
                    np.abs(models[k, b] + reference_models[k, a]).max())
                for b in range(counts[k])
            )  # fmt: skip
            assert gap < atol, (k, a, gap)


def test_seven_point_kernel_matches_the_reference(rng):
    s = 1500
    p1, p2 = rng.normal(size=(s, 7, 2)), rng.normal(size=(s, 7, 2))
    p1[:5, 3] = p1[:5, 2]  # a repeated point: degenerate for both
    p2[:5, 3] = p2[:5, 2]
    eye = np.eye(3)
    models, counts = np.empty((s, 3, 3, 3)), np.empty(s, dtype=np.int64)
    samples = np.arange(7 * s).reshape(s, 7)
    kernels.fundamental_7pt_batch(p1.reshape(-1, 2), p2.reshape(-1, 2), samples, eye, eye,
                                  models, counts)  # fmt: skip
    reference_models, reference_counts = solve_7pt_reference(p1, p2)
    assert not counts[:5].any()
    assert counts.sum() > 1.5 * s  # one to three solutions each
    _same_solutions(models, counts, reference_models, reference_counts, atol=1e-6)
    gaps = [
        min(min(np.abs(models[k, b] - reference_models[k, a]).max(),
                np.abs(models[k, b] + reference_models[k, a]).max()) for b in range(counts[k]))
        for k in range(s) for a in range(reference_counts[k])
    ]  # fmt: skip
    assert np.quantile(gaps, 0.998) < 1e-9
    assert np.all(models[np.arange(3)[None] >= counts[:, None]] == 0.0)


def test_four_point_kernel_matches_homography_4pt(rng):
    s = 1500
    src, dst = rng.uniform(0, 640, (s, 4, 2)), rng.uniform(0, 480, (s, 4, 2))
    src[:5, 2] = 0.5 * (src[:5, 0] + src[:5, 1])  # three collinear points
    dst[5:10, 3] = dst[5:10, 0]  # a repeated point
    h, valid = np.empty((s, 3, 3)), np.empty(s, dtype=bool)
    kernels.homography_4pt_batch(src, dst, h, valid)
    reference, reference_valid = homography_4pt(src, dst)
    np.testing.assert_array_equal(valid, reference_valid)
    assert not valid[:10].any() and valid[10:].mean() > 0.99
    scale = np.abs(reference).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose((h / scale)[valid], (reference / scale)[valid], rtol=0, atol=1e-9)


def _models_and_data(rng, two_view, kind):
    view = two_view(n=300, noise_px=0.5, outlier_ratio=0.4, planar=kind == "H")
    if kind == "F":
        estimator = FundamentalEstimator(view.pixels1, view.pixels2)
    elif kind == "H":
        estimator = HomographyEstimator(view.pixels1, view.pixels2)
    else:
        usable = rng.random(300) > 0.05
        estimator = EssentialEstimator(view.rays1, view.rays2, 500.0, usable=usable,
                                       image_area_px=640.0 * 480)  # fmt: skip
    samples = rng.integers(0, 300, (40, estimator.sample_size))
    samples[:, 1:] = (samples[:, :1] + np.arange(1, estimator.sample_size)) % 300
    true = np.flatnonzero(~view.is_outlier)[None, : estimator.sample_size]
    with_true = np.concatenate([samples, true])
    models, valid = estimator.solve(with_true)
    valid = np.asarray(valid)
    if valid.dtype != bool:
        valid = np.arange(models.shape[1]) < valid[:, None]
    models = models[valid]
    models[0] = np.nan  # a NaN model: every point an outlier
    return estimator, models


@pytest.mark.parametrize("kind", ["F", "H", "E"])
def test_score_and_error_kernels_match_the_reference(rng, two_view, reference, kind):
    estimator, models = _models_and_data(rng, two_view, kind)
    indices = rng.permutation(300)[:150]
    t2 = 4.0
    errors_all = estimator.squared_errors(models)
    errors = estimator.squared_errors(models, indices)
    counts, costs = estimator.score(models, indices, t2)
    all_counts, all_costs = estimator.score(models, None, t2)
    with reference():
        reference_errors_all = estimator.squared_errors(models)
        reference_errors = estimator.squared_errors(models, indices)
        reference_counts, reference_costs = estimator.score(models, indices, t2)
        reference_all = estimator.score(models, None, t2)
    np.testing.assert_allclose(errors, reference_errors, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(errors_all, reference_errors_all, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(counts, reference_counts)
    np.testing.assert_allclose(costs, reference_costs, rtol=1e-10)
    np.testing.assert_array_equal(all_counts, reference_all[0])
    np.testing.assert_allclose(all_costs, reference_all[1], rtol=1e-10)
    assert counts[0] == 0 and costs[0] == pytest.approx(150 * t2)
    assert all_counts.max() > 50  # a model of the true inliers is there
    # A bound stops the cost where it reaches it: the model with the least cost is unchanged
    # (few models: scored one by one, stopping; many: all exactly).
    for few in (slice(0, 5), slice(None)):
        some = np.concatenate([models[few], models[np.argmin(all_costs)][None]])
        exact = np.concatenate([all_costs[few], [all_costs.min()]])
        bound = float(np.partition(exact, 1)[1])
        _, bounded = estimator.score(some, None, t2, bound)
        assert np.all(bounded[exact >= bound] >= bound)
        np.testing.assert_allclose(bounded[exact < bound], exact[exact < bound])


def test_normal_matrix_refits_match_the_references(rng, two_view, reference):
    view = two_view(n=400, noise_px=0.5)
    inliers = rng.permutation(400)[:250]
    fundamental, valid = fundamental_refit(view.pixels1, view.pixels2, inliers)
    with reference():
        fundamental_ref, valid_ref = fundamental_refit(view.pixels1, view.pixels2, inliers)
    assert valid and valid_ref
    sign = np.sign(np.sum(fundamental * fundamental_ref))
    np.testing.assert_allclose(fundamental, sign * fundamental_ref, rtol=0, atol=1e-10)
    planar = two_view(n=400, noise_px=0.5, planar=True)
    estimator = HomographyEstimator(planar.pixels1, planar.pixels2)
    h = estimator.refine(None, inliers)
    h_normal, ok = homography_normal_dlt(planar.pixels1[inliers], planar.pixels2[inliers])
    h_svd, ok_svd = homography_dlt(planar.pixels1[inliers], planar.pixels2[inliers])
    assert ok and bool(ok_svd)
    np.testing.assert_allclose(h, h_normal, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h_normal, h_svd, rtol=0, atol=1e-8)
    with reference():
        assert np.allclose(estimator.refine(None, inliers), h_normal, rtol=0, atol=1e-9)
    # Degenerate: all points repeated.
    same = np.repeat(planar.pixels1[:1], 10, axis=0)
    assert estimator.__class__(same, same).refine(None, np.arange(10)) is None


def test_estimates_agree_with_the_reference_path(rng, two_view, reference):
    """The compiled and the vectorized paths give the same estimates on one seed."""
    view = two_view(n=300, noise_px=0.5, outlier_ratio=0.4)
    planar = two_view(n=300, noise_px=0.5, outlier_ratio=0.4, planar=True)

    def run():
        return (
            find_fundamental_matrix(view.pixels1, view.pixels2, rng=7),
            find_essential_matrix(view.pixels1, view.pixels2, view.camera, rng=7),
            find_homography(planar.pixels1, planar.pixels2, rng=7),
        )

    compiled = run()
    with reference():
        vectorized = run()
    for a, b in zip(compiled, vectorized, strict=True):
        assert a.success and b.success
        agree = np.mean(a.inlier_mask == b.inlier_mask)
        assert agree > 0.98, (type(a).__name__, agree)
    assert np.mean(compiled[0].inlier_mask[~view.is_outlier]) > 0.9
    assert np.mean(compiled[2].inlier_mask[~planar.is_outlier]) > 0.9


def _relative_pose_samples(rng, s):
    from camgeo.lie import so3

    points = rng.uniform(-1.0, 1.0, (s, 5, 3)) + [0.0, 0.0, 5.0]
    rotation = np.asarray(so3.exp(rng.normal(0.0, 0.3, (s, 3))))
    moved = np.einsum("sij,snj->sni", rotation, points) + rng.normal(size=(s, 1, 3))
    return points, moved


def test_five_point_kernel_matches_the_reference(rng):
    """Same solution counts; the same solutions, but for a few of ill-conditioned samples."""
    s = 1000
    rays1, rays2 = _relative_pose_samples(rng, s)
    rays1[:3, 4] = rays1[:3, 3]  # a repeated ray pair: degenerate for both
    rays2[:3, 4] = rays2[:3, 3]
    models, counts = np.empty((s, 10, 3, 3)), np.empty(s, dtype=np.int64)
    kernels.relpose_5pt_batch(rays1, rays2, MIX, models, counts)
    reference_models, reference_counts = relpose_module._solve(rays1, rays2)
    np.testing.assert_array_equal(counts, reference_counts)
    assert not counts[:3].any() and counts.sum() > 3 * s
    gaps = [
        min(min(np.abs(models[k, b] - reference_models[k, a]).max(),
                np.abs(models[k, b] + reference_models[k, a]).max()) for b in range(counts[k]))
        for k in range(s) for a in range(reference_counts[k])
    ]  # fmt: skip
    assert np.quantile(gaps, 0.99) < 1e-8 and np.mean(np.array(gaps) > 1e-6) < 0.01
    # Every solution satisfies the epipolar and the essential constraints.
    unit1 = rays1 / np.linalg.norm(rays1, axis=-1, keepdims=True)
    unit2 = rays2 / np.linalg.norm(rays2, axis=-1, keepdims=True)
    valid = np.arange(10)[None] < counts[:, None]
    epipolar = np.abs(np.einsum("sni,skij,snj->skn", unit2, models, unit1)).max(axis=-1)
    eet = models @ np.swapaxes(models, -1, -2)
    trace = np.trace(eet, axis1=-2, axis2=-1)[..., None, None]
    cubic = np.abs(2 * eet @ models - trace * models).max(axis=(-2, -1))
    assert np.quantile(np.maximum(epipolar, cubic)[valid], 0.99) < 1e-8
    # Pure translation (a skew-symmetric E) is not a special case.
    points = np.random.default_rng(0).uniform(-1, 1, (1, 5, 3)) + [0, 0, 5]
    kernels.relpose_5pt_batch(points, points + [1.0, 0, 0], MIX, models[:1],
                              counts[:1])  # fmt: skip
    truth = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]]) / np.sqrt(2)
    assert min(min(np.abs(e - truth).max(), np.abs(e + truth).max())
               for e in models[0, : counts[0]]) < 1e-9  # fmt: skip


def test_real_roots_of_polynomials(rng):
    """Descending-derivative root finding against numpy's companion eigenvalues."""
    for _ in range(200):
        known = np.sort(rng.uniform(-3.0, 3.0, rng.integers(1, 8)))
        poly = np.polynomial.polynomial.polyfromroots(known)
        quadratic = np.array([1.0 + rng.random(), 0.3, 1.0])  # no real root
        poly = np.polynomial.polynomial.polymul(poly, quadratic) * rng.uniform(0.1, 10)
        roots = np.empty(10)
        count = kernels.real_roots(np.ascontiguousarray(poly), roots)
        close = np.min(np.abs(np.diff(known))) if len(known) > 1 else 1.0
        if close < 1e-2:
            continue
        assert count == len(known)
        np.testing.assert_allclose(roots[:count], known, rtol=0, atol=1e-6)
    # A vanishing leading coefficient drops the root at infinity.
    roots = np.empty(10)
    assert kernels.real_roots(np.array([-2.0, 1.0, 0.0]), roots) == 1 and roots[0] == 2.0


def test_compiled_levenberg_marquardt_matches_camgeo_optim(rng, two_view, reference):
    """The private loop of ``refine_essential`` (C++, kept for RANSAC's local optimization)
    converges where ``camgeo.optim`` does on the same cost (its path under ``reference()``)."""
    from camgeo.epipolar.estimators import refine_essential
    from camgeo.lie import so3

    view = two_view(n=300, noise_px=0.5)
    truth = so3.hat(np.asarray(view.cam2_from_cam1.translation)) @ np.asarray(
        view.cam2_from_cam1.rotation
    )
    start = truth / np.linalg.norm(truth) + 1e-3 * rng.normal(size=(3, 3))
    weights = rng.uniform(0.5, 1.0, 300)
    compiled = refine_essential(start, view.rays1, view.rays2, weights=weights)
    with reference():
        optimized = refine_essential(start, view.rays1, view.rays2, weights=weights)
    np.testing.assert_allclose(compiled, optimized, rtol=0, atol=1e-9)
    sign = np.sign(np.sum(compiled * truth))
    assert np.abs(compiled - sign * truth / np.linalg.norm(truth)).max() < 0.02


def test_jacobi_eigen_decomposition_matches_numpy(rng):
    for n in (3, 9):
        for _ in range(20):
            a = rng.normal(size=(n, n))
            a = a @ a.T
            a[:, 0] *= 1e-6  # a wide range of eigenvalues, as a normal matrix has
            a[0, :] *= 1e-6
            values, vectors = np.empty(n), np.empty((n, n))
            kernels.symmetric_eigh(a, values, vectors)
            reference_values, reference_vectors = np.linalg.eigh(a)
            np.testing.assert_allclose(values, reference_values, rtol=0, atol=1e-12 * values[-1])
            np.testing.assert_allclose(np.abs(vectors.T @ reference_vectors), np.eye(n), atol=1e-6)


@pytest.mark.parametrize("kind", ["F", "H", "E"])
def test_kernels_take_strided_models_and_any_integer_indices(rng, two_view, reference, kind):
    """The estimators hand the C++ kernels contiguous float64 / int64 copies where needed."""
    estimator, models = _models_and_data(rng, two_view, kind)
    strided = models[1::2]
    indices = rng.permutation(300)[:150].astype(np.int32)[::-1]
    counts, costs = estimator.score(strided, indices, 4.0)
    errors = estimator.squared_errors(strided, indices)
    with reference():
        reference_counts, reference_costs = estimator.score(strided, indices, 4.0)
        reference_errors = estimator.squared_errors(strided, indices)
    np.testing.assert_array_equal(counts, reference_counts)
    np.testing.assert_allclose(costs, reference_costs, rtol=1e-10)
    np.testing.assert_allclose(errors, reference_errors, rtol=1e-9, atol=1e-12)


def test_test_hooks_refuse_sizes_beyond_their_work_space():
    """real_roots and symmetric_eigh work in fixed-size arrays: larger inputs are refused."""
    assert kernels.real_roots(np.ones(17), np.empty(16)) == -1
    assert not kernels.symmetric_eigh(np.eye(10), np.empty(10), np.empty((10, 10)))

"""The RANSAC engine on a problem-independent estimator (2D lines): the loop's contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo.robust._ransac as ransac_module
from camgeo.robust import RansacResult, ransac, required_iterations


class LineEstimator:
    """Lines a x + b y + c = 0 (a^2 + b^2 = 1) through 2D points; counts solve calls."""

    sample_size = 2

    def __init__(self, points, *, refine=True):
        self.points = np.asarray(points, dtype=float)
        self.num_data = len(self.points)
        self.solved = 0
        if not refine:
            self.refine = None

    def solve(self, samples):
        self.solved += len(samples)
        p, q = self.points[samples[:, 0]], self.points[samples[:, 1]]
        normal = np.stack([p[:, 1] - q[:, 1], q[:, 0] - p[:, 0]], axis=-1)
        length = np.linalg.norm(normal, axis=-1)
        ok = length > 1e-12
        normal = normal / np.where(ok, length, 1.0)[:, None]
        c = -np.sum(normal * p, axis=-1)
        return np.concatenate([normal, c[:, None]], axis=-1)[:, None], ok.astype(int)

    def squared_errors(self, models, indices=None):
        points = self.points if indices is None else self.points[indices]
        return (models[:, :2] @ points.T + models[:, 2:]) ** 2

    def refine(self, model, inliers):
        points = self.points[inliers]
        centre = points.mean(axis=0)
        normal = np.linalg.svd(points - centre)[2][-1]
        return np.append(normal, -normal @ centre)


def _line_data(rng, num=400, outlier_ratio=0.5, noise=0.002):
    x = rng.uniform(-1.0, 1.0, num)
    points = np.stack([x, -0.3 * x + 0.1 + rng.normal(0.0, noise, num)], axis=-1)
    outliers = rng.random(num) < outlier_ratio
    points[outliers] = rng.uniform(-1.0, 1.0, (int(outliers.sum()), 2))
    return points, outliers


def _slope_intercept(model):
    a, b, c = model
    return -a / b, -c / b


@pytest.mark.parametrize("outlier_ratio", [0.0, 0.5, 0.8])
def test_ransac_recovers_line(rng, outlier_ratio):
    points, outliers = _line_data(rng, outlier_ratio=outlier_ratio)
    result = ransac(LineEstimator(points), threshold=0.01, rng=rng)
    assert result.success, result.reason
    slope, intercept = _slope_intercept(result.model)
    assert abs(slope + 0.3) < 0.01 and abs(intercept - 0.1) < 0.01
    recall = np.mean(result.inlier_mask[~outliers])
    assert recall > 0.99
    # Outliers close to the line are inliers too; few of the others are.
    assert np.count_nonzero(result.inlier_mask[outliers]) <= 0.05 * max(outliers.sum(), 1)
    assert result.num_inliers == int(result.inlier_mask.sum())
    assert result.stop_reason == "confidence"


def test_ransac_result_fields(rng):
    points, _ = _line_data(rng)
    estimator = LineEstimator(points)
    result = ransac(estimator, threshold=0.01, rng=rng)
    assert isinstance(result, RansacResult)
    assert result.num_iterations == estimator.solved
    assert result.num_models <= result.num_iterations
    assert result.num_rejected <= result.num_models
    assert result.num_local_optimizations >= 1
    errors = estimator.squared_errors(result.model[None])[0]
    assert result.score == pytest.approx(float(np.sum(np.minimum(errors, 1e-4))))
    np.testing.assert_array_equal(result.inlier_mask, errors < 1e-4)
    assert "success" in repr(result) and "iterations=" in repr(result)


def test_ransac_reproducible_with_seed(rng):
    points, _ = _line_data(rng)
    first = ransac(LineEstimator(points), threshold=0.01, rng=7)
    second = ransac(LineEstimator(points), threshold=0.01, rng=7)
    np.testing.assert_array_equal(first.model, second.model)
    np.testing.assert_array_equal(first.inlier_mask, second.inlier_mask)
    assert first.num_iterations == second.num_iterations


def test_ransac_adaptive_stopping(rng):
    """It stops once the samples drawn reach what the confidence asks for the inliers found."""
    points, _ = _line_data(rng, num=500, outlier_ratio=0.6)
    result = ransac(LineEstimator(points, refine=False), threshold=0.01, rng=rng)
    needed = required_iterations(result.num_inliers, 500, 2, 0.9999)
    assert result.num_iterations >= needed
    # ... and overshoots by less than a batch.
    assert result.num_iterations < needed + ransac_module._MAX_BATCH + ransac_module._FIRST_BATCH
    more = ransac(LineEstimator(points, refine=False), threshold=0.01, rng=rng, confidence=0.999999)
    assert more.num_iterations > result.num_iterations


def test_ransac_min_and_max_iterations(rng):
    points, _ = _line_data(rng, outlier_ratio=0.0)
    few = ransac(LineEstimator(points), threshold=0.01, rng=rng, min_iterations=700)
    assert few.num_iterations >= 700
    capped = ransac(LineEstimator(points), threshold=1e-9, rng=rng, max_iterations=100)
    assert capped.num_iterations == 100
    assert capped.stop_reason == "max_iterations"


def test_ransac_early_rejection_keeps_the_answer(rng):
    points, _ = _line_data(rng, num=2000, outlier_ratio=0.7)
    fast = ransac(LineEstimator(points), threshold=0.01, rng=1)
    slow = ransac(LineEstimator(points), threshold=0.01, rng=1, early_rejection=False)
    assert fast.num_rejected > 0.5 * fast.num_models
    assert slow.num_rejected == 0
    assert abs(fast.num_inliers - slow.num_inliers) <= 0.01 * slow.num_inliers
    np.testing.assert_allclose(fast.model, slow.model, atol=1e-3)


def test_ransac_local_optimization_lowers_the_cost(rng):
    points, _ = _line_data(rng, num=1000, outlier_ratio=0.5, noise=0.004)
    with_lo = ransac(LineEstimator(points), threshold=0.012, rng=2)
    without = ransac(LineEstimator(points), threshold=0.012, rng=2, local_optimization=False)
    assert without.num_local_optimizations == 0
    assert with_lo.score <= without.score


def test_ransac_all_samples_degenerate():
    """Coincident points: every sample is degenerate, skipped and counted."""
    points = np.ones((40, 2))  # C(40, 2) = 780 samples: a random search, not exhaustive
    result = ransac(LineEstimator(points), threshold=0.01, rng=0, max_iterations=200)
    assert not result.success
    assert "degenerate" in result.reason
    assert result.num_degenerate == result.num_iterations == 200
    assert result.model is None and not result.inlier_mask.any()
    assert math.isinf(result.score)


def test_ransac_searches_small_problems_exhaustively(rng):
    """A problem of at most a few hundred distinct samples draws each once: the best is found."""
    x = np.linspace(-1.0, 1.0, 9)
    points = np.r_[np.c_[x, 0.5 * x + 0.1], rng.uniform(-1.0, 1.0, (3, 2))]
    result = ransac(LineEstimator(points), threshold=1e-6, rng=rng, max_iterations=10_000)
    assert result.num_iterations == math.comb(12, 2) and result.confidence == 1.0
    assert result.success and result.inlier_mask[:9].all()
    capped = ransac(LineEstimator(points), threshold=1e-6, rng=rng, max_iterations=30)
    assert capped.num_iterations <= 30


def test_ransac_too_few_inliers(rng):
    points = rng.uniform(-1.0, 1.0, (30, 2))
    result = ransac(LineEstimator(points), threshold=1e-6, rng=rng, max_iterations=300)
    assert not result.success
    assert "inliers" in result.reason


def test_ransac_rejects_chance_models(rng):
    """With the chance probability, a line through random points is no success."""
    points = rng.uniform(-1.0, 1.0, (300, 2))
    estimator = LineEstimator(points)
    # A band of half-width t across the square covers about a fraction t of it.
    estimator.chance_inlier_probability = lambda threshold: min(1.0, 2.2 * threshold)
    result = ransac(estimator, threshold=0.01, rng=rng, max_iterations=2000)
    assert not result.success
    assert "chance" in result.reason
    line, _ = _line_data(rng, num=300, outlier_ratio=0.5)
    estimator = LineEstimator(line)
    estimator.chance_inlier_probability = lambda threshold: min(1.0, 2.2 * threshold)
    assert ransac(estimator, threshold=0.01, rng=rng).success


def test_log_binomial_tail_exact():
    for k, n, p in [(0, 10, 0.3), (3, 10, 0.3), (10, 10, 0.3), (11, 10, 0.3), (5, 40, 0.01)]:
        exact = sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k, n + 1))
        got = ransac_module._log_binomial_tail(k, n, p)
        assert math.exp(got) == pytest.approx(exact, rel=1e-12, abs=1e-300)
    # Far in the tail it stays finite in log space.
    assert ransac_module._log_binomial_tail(500, 1000, 1e-4) < -3000


def test_binomial_lower_quantile():
    for n, w, alpha in [(32, 0.2, 1e-3), (128, 0.5, 1e-3), (512, 0.05, 1e-3)]:
        k = ransac_module._binomial_lower_quantile(n, w, alpha)
        cdf = [
            sum(math.comb(n, j) * w**j * (1 - w) ** (n - j) for j in range(i + 1))
            for i in (k, k + 1)
        ]
        assert k == -1 or cdf[0] < alpha
        assert cdf[1] >= alpha


def test_required_iterations():
    assert required_iterations(2, 100, 3, 0.99) == math.inf
    assert required_iterations(100, 100, 3, 0.99) == 1.0
    p = (50 / 100) * (49 / 99) * (48 / 98)
    assert required_iterations(50, 100, 3, 0.99) == pytest.approx(math.log(0.01) / math.log(1 - p))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"threshold": 0.0}, "threshold must be > 0"),
        ({"threshold": -1.0}, "threshold must be > 0"),
        ({"threshold": 0.1, "confidence": 1.0}, r"confidence must be in \(0, 1\)"),
        ({"threshold": 0.1, "confidence": 0.0}, r"confidence must be in \(0, 1\)"),
        ({"threshold": 0.1, "max_iterations": 0}, "max_iterations must be >= 1"),
        ({"threshold": 0.1, "min_iterations": -1}, "min_iterations must be >= 0"),
        ({"threshold": 0.1, "lo_threshold_factor": 0.5}, "lo_threshold_factor must be >= 1"),
        ({"threshold": 0.1, "lo_inner_samples": -1}, "lo_inner_samples must be >= 0"),
    ],
)
def test_ransac_rejects_bad_options(rng, kwargs, match):
    points, _ = _line_data(rng, num=20)
    with pytest.raises(ValueError, match=match):
        ransac(LineEstimator(points), rng=rng, **kwargs)


def test_ransac_rejects_bad_estimators(rng):
    with pytest.raises(TypeError, match="estimator must have"):
        ransac(object(), threshold=0.1)
    with pytest.raises(ValueError, match="num_data >= sample_size"):
        ransac(LineEstimator(np.zeros((1, 2))), threshold=0.1)
    with pytest.raises(TypeError, match="max_iterations must be an integer"):
        ransac(LineEstimator(np.zeros((5, 2))), threshold=0.1, max_iterations=10.5)


class ScoredLineEstimator(LineEstimator):
    """LineEstimator with the protocol's optional ``score``; records the bounds it is given."""

    def __init__(self, points):
        super().__init__(points)
        self.bounds = []

    def score(self, models, indices, threshold_sq, bound=math.inf):
        self.bounds.append(bound)
        errors = self.squared_errors(models, indices)
        costs = np.cumsum(np.fmin(errors, threshold_sq), axis=1)
        # Stop where the cost reaches the bound, as a compiled score may.
        stop = np.minimum(np.argmax(costs >= bound, axis=1), errors.shape[1] - 1)
        stopped = costs[np.arange(len(models)), stop] >= bound
        last = np.where(stopped, stop, errors.shape[1] - 1)
        inliers = np.cumsum(errors < threshold_sq, axis=1)[np.arange(len(models)), last]
        return inliers, costs[np.arange(len(models)), last]


def test_ransac_score_hook_gives_the_same_run(rng):
    """An estimator's ``score`` replaces the engine's own counting: the same run, seed for seed."""
    points, _ = _line_data(rng, num=1500, outlier_ratio=0.6)
    plain = ransac(LineEstimator(points), threshold=0.01, rng=3)
    estimator = ScoredLineEstimator(points)
    scored = ransac(estimator, threshold=0.01, rng=3)
    assert estimator.bounds and all(b == math.inf for b in estimator.bounds)
    assert scored.num_iterations == plain.num_iterations
    assert scored.num_rejected == plain.num_rejected
    np.testing.assert_array_equal(scored.inlier_mask, plain.inlier_mask)
    np.testing.assert_allclose(scored.model, plain.model, rtol=0, atol=1e-12)
    assert scored.score == pytest.approx(plain.score, rel=1e-12)


def test_ransac_wide_local_optimization_and_inner_samples(rng):
    """The LO options: inner samples are scored with the cost to beat as bound; never worse."""
    points, _ = _line_data(rng, num=1000, outlier_ratio=0.6, noise=0.004)
    base = ransac(LineEstimator(points), threshold=0.01, rng=4)
    estimator = ScoredLineEstimator(points)
    wide = ransac(estimator, threshold=0.01, rng=4, lo_threshold_factor=3.0, lo_inner_samples=10)
    assert wide.success and wide.num_local_optimizations >= 1
    assert any(math.isfinite(b) for b in estimator.bounds)  # the inner samples' scoring
    assert wide.score <= base.score * 1.01
    np.testing.assert_allclose(_slope_intercept(wide.model), (-0.3, 0.1), atol=0.01)


def test_ransac_wide_local_optimization_only_for_meaningful_models(rng):
    """On structureless data with the chance probability, the wide LO does not run at all."""
    points = rng.uniform(-1.0, 1.0, (300, 2))
    estimator = ScoredLineEstimator(points)
    estimator.chance_inlier_probability = lambda threshold: min(1.0, 2.2 * threshold)
    result = ransac(estimator, threshold=0.01, rng=5, max_iterations=500,
                    lo_threshold_factor=3.0, lo_inner_samples=10)  # fmt: skip
    assert not result.success and "chance" in result.reason
    assert all(b == math.inf for b in estimator.bounds)

"""Covariances from the final Gauss-Newton Hessian: exact on linear models, gauge freedoms
reported, fixed coordinates zero, and the spread of repeated noisy fits predicted."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares
from camgeo.optim import lm as lm_module
from camgeo.testing import optim_problems


def linear_problem(rng, fixed=False):
    design = rng.normal(size=(30, 4))
    observed = design @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.1 * rng.normal(size=30)

    def model(x):
        return design @ x - observed, [design]

    return Problem(
        [ParameterBlock("x", np.zeros(4), fixed=fixed)], [ResidualGroup("m", model, ["x"])]
    ), design


def test_covariance_of_a_linear_model_is_exact(rng):
    problem, design = linear_problem(rng)
    result = solve_least_squares(problem)
    expected = np.linalg.inv(design.T @ design)
    covariance = result.covariance()
    assert covariance.success and covariance.rank == 4 and covariance.num_gauge_freedoms == 0
    np.testing.assert_allclose(covariance.matrix, expected, rtol=1e-10)
    estimated = result.covariance("x", residual_variance="estimate")
    sigma2 = 2 * result.final_cost / (30 - 4)
    assert estimated.residual_variance == pytest.approx(sigma2, rel=1e-12)
    np.testing.assert_allclose(estimated.matrix, sigma2 * expected, rtol=1e-10)
    np.testing.assert_allclose(estimated.std, np.sqrt(np.diag(sigma2 * expected)), rtol=1e-10)
    assert covariance.labels == tuple(("x", 0, e) for e in range(4))


def test_covariance_fixed_coordinates_are_zero_and_the_rest_conditional(rng):
    fixed = np.array([False, True, False, False])
    problem, design = linear_problem(rng, fixed=fixed)
    result = solve_least_squares(problem)
    matrix = result.covariance().matrix
    assert not matrix[1].any() and not matrix[:, 1].any()
    free = ~fixed
    expected = np.linalg.inv(design[:, free].T @ design[:, free])
    np.testing.assert_allclose(matrix[np.ix_(free, free)], expected, rtol=1e-10)


def test_covariance_reports_the_gauge_freedoms_of_a_bundle_adjustment():
    free = optim_problems.bundle_adjustment_like(1, num_cameras=5, num_points=30, fix_gauge=False)
    result = solve_least_squares(free.problem)
    covariance = result.covariance({"cameras": [1, 2]})
    assert covariance.success
    assert covariance.num_gauge_freedoms == 7  # rotation, translation, scale of the scene
    assert covariance.rank == covariance.dimension - 7
    assert covariance.null_space.shape == (12, 7)
    assert "7 gauge freedoms" in covariance.reason and "7" in repr(covariance)
    assert covariance.block("cameras", 2).shape == (6, 6)
    fixed = optim_problems.bundle_adjustment_like(1, num_cameras=5, num_points=30, fix_gauge=True)
    fixed_covariance = solve_least_squares(fixed.problem).covariance({"cameras": [1, 2]})
    assert fixed_covariance.num_gauge_freedoms == 0
    assert fixed_covariance.rank == fixed_covariance.dimension
    # The fixed scale coordinate of camera 1 (t_z) has no variance.
    assert fixed_covariance.block("cameras", 1)[5, 5] == 0.0


def test_covariance_sparse_path_agrees_with_the_dense_one(monkeypatch):
    sample = optim_problems.bundle_adjustment_like(2, num_cameras=5, num_points=30)
    result = solve_least_squares(sample.problem)
    dense = result.covariance({"cameras": [2], "points": [0, 7]})
    monkeypatch.setattr(lm_module, "DENSE_COVARIANCE_LIMIT", 10)
    sparse = result.covariance({"cameras": [2], "points": [0, 7]})
    assert sparse.success and sparse.rank is None
    np.testing.assert_allclose(sparse.matrix, dense.matrix, rtol=1e-7, atol=1e-14)


def test_covariance_predicts_the_spread_of_repeated_fits():
    sigma = 0.05
    estimates, predicted = [], None
    for seed in range(150):
        sample = optim_problems.curve_fit(seed, num_samples=40, noise=sigma)
        result = solve_least_squares(sample.problem)
        assert result.success
        estimates.append(result.values["coeffs"])
        if predicted is None:
            predicted = result.covariance(residual_variance=sigma**2).matrix
    spread = np.cov(np.array(estimates).T)
    np.testing.assert_allclose(np.sqrt(np.diag(spread)), np.sqrt(np.diag(predicted)), rtol=0.2)


def test_covariance_bad_requests():
    problem = Problem(
        [ParameterBlock("x", [0.0]), ParameterBlock("unused", [1.0])],
        [ResidualGroup("m", lambda x: (x - 1.0, [np.ones((1, 1))]), ["x"])],
    )
    result = solve_least_squares(problem)
    with pytest.raises(ValueError, match="blocks must name blocks"):
        result.covariance("y")
    with pytest.raises(ValueError, match=r"block indices in \[0, 1\)"):
        result.covariance({"x": [1]})
    with pytest.raises(ValueError, match="residual_variance"):
        result.covariance(residual_variance="guess")
    unconstrained = result.covariance("unused")
    assert not unconstrained.success and "'unused'" in unconstrained.reason
    too_few = result.covariance("x", residual_variance="estimate")
    assert not too_few.success and "residual variance" in too_few.reason

"""camgeo.optim against scipy.optimize.least_squares on the same residuals and the same start.

Both minimize ``0.5 * sum rho(f**2)`` with ``rho(z) = C**2 rho_0(z / C**2)`` (SciPy's
``f_scale=C`` is camgeo's ``loss_scale``); SciPy applies its loss to each scalar residual,
camgeo to the squared norm of each residual vector, so the robust comparisons use
one-dimensional residuals. Both run to tight tolerances; the final costs must agree to 1e-8
relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares
from camgeo.testing import optim_problems

pytestmark = pytest.mark.reference

TIGHT = {"ftol": 1e-14, "xtol": 1e-14, "gtol": 1e-14}


def scipy_cost(problem, method="trf", dense=False, **kwargs):
    flat = optim_problems.scipy_functions(problem)
    jac = (lambda x: flat.jac(x).toarray()) if dense or method == "lm" else flat.jac
    result = least_squares(flat.fun, flat.x0, jac=jac, method=method, **TIGHT, **kwargs)
    return result, flat


@pytest.mark.parametrize("loss", ["linear", "huber", "soft_l1", "cauchy", "arctan"])
@pytest.mark.parametrize("scale", [0.05, 0.5])
def test_robust_curve_fit_matches_scipy(loss, scale):
    sample = optim_problems.curve_fit(7, num_samples=60, noise=0.02, outlier_ratio=0.15)
    plain = solve_least_squares(sample.problem).values["coeffs"]  # both start here
    function = sample.problem.groups[0].function
    problem = Problem(
        [ParameterBlock("coeffs", plain)],
        [ResidualGroup("samples", function, ["coeffs"], loss=loss, loss_scale=scale)],
    )
    ours = solve_least_squares(problem, function_tolerance=1e-14)
    theirs, _ = scipy_cost(problem, loss=loss, f_scale=scale)
    assert ours.success, ours.reason
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8)
    # The minimum is flat (1e-5 in the parameters is 1e-11 in the cost): no closer
    # parameter comparison is meaningful, and camgeo's cost is never the higher one.
    np.testing.assert_allclose(ours.values["coeffs"], theirs.x, rtol=1e-3)
    assert ours.final_cost <= theirs.cost * (1 + 1e-12)


def test_weighted_curve_fit_matches_scipy():
    sample = optim_problems.curve_fit(8, noise=0.05)
    weights = np.linspace(0.2, 3.0, 50)
    problem = Problem(
        [ParameterBlock("coeffs", [1.0, 1.0, 0.0])],
        [ResidualGroup("samples", sample.problem.groups[0].function, ["coeffs"], weights=weights)],
    )
    ours = solve_least_squares(problem)
    theirs, _ = scipy_cost(problem, method="lm")
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8)


def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]]), [np.array([[-20 * x[0], 10], [-1, 0]])]


def freudenstein_roth(x):
    r = np.array(
        [-13 + x[0] + ((5 - x[1]) * x[1] - 2) * x[1], -29 + x[0] + ((x[1] + 1) * x[1] - 14) * x[1]]
    )
    j = np.array([[1, 10 * x[1] - 3 * x[1] ** 2 - 2], [1, 3 * x[1] ** 2 + 2 * x[1] - 14]])
    return r, [j]


@pytest.mark.parametrize(
    ("function", "start"), [(rosenbrock, [-1.2, 1.0]), (freudenstein_roth, [0.5, -2.0])]
)
def test_classic_problems_match_scipy_lm(function, start):
    problem = Problem([ParameterBlock("x", start)], [ResidualGroup("f", function, ["x"])])
    ours = solve_least_squares(problem)
    theirs, _ = scipy_cost(problem, method="lm")
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8, abs=1e-20)
    np.testing.assert_allclose(ours.values["x"], theirs.x, rtol=1e-5)


@pytest.mark.parametrize("method", ["lm", "trf"])
def test_calibration_like_problem_matches_scipy(method):
    sample = optim_problems.calibration_like(9, num_views=8, noise_px=0.3)
    ours = solve_least_squares(sample.problem)
    theirs, flat = scipy_cost(sample.problem, method=method, dense=True)
    assert ours.success, ours.reason
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8)
    np.testing.assert_allclose(
        ours.values["intrinsics"], flat.values(theirs.x)["intrinsics"], rtol=1e-4, atol=1e-6
    )


def test_calibration_with_se3_poses_reaches_scipy_rvec_minimum():
    """Same residuals, poses updated on SE(3) here and as rotation vectors in SciPy."""
    se3 = optim_problems.calibration_like(10, num_views=8, noise_px=0.3, poses="se3")
    rvec = optim_problems.calibration_like(10, num_views=8, noise_px=0.3, poses="rvec")
    ours = solve_least_squares(se3.problem)
    theirs, _ = scipy_cost(rvec.problem, method="lm")
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8)


def test_bundle_adjustment_like_problem_matches_scipy():
    sample = optim_problems.bundle_adjustment_like(
        11, num_cameras=8, num_points=80, views_per_point=4, noise_px=0.5
    )
    ours = solve_least_squares(sample.problem, linear_solver="sparse")
    theirs, _ = scipy_cost(sample.problem, method="trf", dense=True)
    assert ours.success, ours.reason
    assert ours.final_cost == pytest.approx(theirs.cost, rel=1e-8)

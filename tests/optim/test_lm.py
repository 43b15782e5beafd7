"""Levenberg-Marquardt: classic problems, curve fits, multi-block problems, robust losses,
fixed parameters, failures and the result's report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camgeo.lie import Pose, so3
from camgeo.optim import (
    ParameterBlock,
    Problem,
    ResidualGroup,
    SE3Manifold,
    Termination,
    check_jacobians,
    solve_least_squares,
)
from camgeo.testing import assert_pose_close, make_scene, optim_problems


def single_block_problem(function, start, **group):
    return Problem([ParameterBlock("x", start)], [ResidualGroup("f", function, ["x"], **group)])


# Classic test problems (Moré, Garbow and Hillstrom, "Testing unconstrained optimization
# software", ACM TOMS 7, 1981): residuals, Jacobian, start, solution, cost at the solution.


def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]]), [np.array([[-20 * x[0], 10], [-1, 0]])]


def powell_singular(x):
    r = np.array(
        [x[0] + 10 * x[1], math.sqrt(5) * (x[2] - x[3]), (x[1] - 2 * x[2]) ** 2,
         math.sqrt(10) * (x[0] - x[3]) ** 2]
    )  # fmt: skip
    a, b = 2 * (x[1] - 2 * x[2]), 2 * math.sqrt(10) * (x[0] - x[3])
    j = np.array(
        [[1, 10, 0, 0], [0, 0, math.sqrt(5), -math.sqrt(5)], [0, a, -2 * a, 0], [b, 0, 0, -b]]
    )
    return r, [j]


def helical_valley(x):
    radius2 = x[0] ** 2 + x[1] ** 2
    theta = math.atan(x[1] / x[0]) / (2 * math.pi) + (0.5 if x[0] < 0 else 0.0)  # MGH's branch
    r = np.array([10 * (x[2] - 10 * theta), 10 * (math.sqrt(radius2) - 1), x[2]])
    d_theta = np.array([-x[1], x[0]]) / (2 * math.pi * radius2)
    j = np.array(
        [[-100 * d_theta[0], -100 * d_theta[1], 10],
         [10 * x[0] / math.sqrt(radius2), 10 * x[1] / math.sqrt(radius2), 0], [0, 0, 1]]
    )  # fmt: skip
    return r, [j]


def brown_badly_scaled(x):
    r = np.array([x[0] - 1e6, x[1] - 2e-6, x[0] * x[1] - 2])
    return r, [np.array([[1, 0], [0, 1], [x[1], x[0]]])]


def freudenstein_roth(x):
    r = np.array(
        [-13 + x[0] + ((5 - x[1]) * x[1] - 2) * x[1], -29 + x[0] + ((x[1] + 1) * x[1] - 14) * x[1]]
    )
    j = np.array([[1, 10 * x[1] - 3 * x[1] ** 2 - 2], [1, 3 * x[1] ** 2 + 2 * x[1] - 14]])
    return r, [j]


CLASSICS = {
    "rosenbrock": (rosenbrock, [-1.2, 1.0], [1.0, 1.0], 0.0),
    "helical_valley": (helical_valley, [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0),
    "brown_badly_scaled": (brown_badly_scaled, [1.0, 1.0], [1e6, 2e-6], 0.0),
    # A local minimum with nonzero residuals (sum of squares 48.9842...).
    "freudenstein_roth": (
        freudenstein_roth,
        [0.5, -2.0],
        [11.41277903, -0.89680525],
        24.4921268396,
    ),
}


@pytest.mark.parametrize("name", CLASSICS)
def test_solve_least_squares_classic_problems(name):
    function, start, solution, cost = CLASSICS[name]
    problem = single_block_problem(function, start)
    assert check_jacobians(problem).ok
    result = solve_least_squares(problem)
    assert result.success, result.reason
    x = result.values["x"]
    # The Freudenstein-Roth minimum lies in a flat valley: 1e-6 in x is 1e-12 in the cost.
    np.testing.assert_allclose(x, solution, rtol=1e-6 if cost else 1e-9, atol=1e-11)
    # Zero-residual problems: the cost falls by 25 orders of magnitude at least.
    assert result.final_cost == pytest.approx(cost, rel=1e-10, abs=1e-25 * result.initial_cost)
    assert result.final_cost <= result.initial_cost


def test_solve_least_squares_powell_singular_converges_despite_singular_jacobian():
    """The Jacobian is singular at the solution 0: convergence is linear, not quadratic."""
    result = solve_least_squares(single_block_problem(powell_singular, [3.0, -1.0, 0.0, 1.0]))
    assert result.final_cost < 1e-20
    assert np.max(np.abs(result.values["x"])) < 1e-4
    assert result.final_cost <= result.initial_cost


def test_solve_least_squares_curve_fit_recovers_exact_parameters():
    sample = optim_problems.curve_fit(0)
    result = solve_least_squares(sample.problem)
    assert result.success, result.reason
    np.testing.assert_allclose(result.values["coeffs"], sample.truth["coeffs"], rtol=1e-10)
    assert result.final_cost < 1e-20


def test_solve_least_squares_curve_fit_with_noise_is_within_its_covariance(rng):
    sigma = 0.02
    sample = optim_problems.curve_fit(rng, num_samples=80, noise=sigma)
    result = solve_least_squares(sample.problem)
    assert result.success, result.reason
    covariance = result.covariance("coeffs", residual_variance=sigma**2).matrix
    error = result.values["coeffs"] - sample.truth["coeffs"]
    mahalanobis = float(error @ np.linalg.solve(covariance, error))
    assert mahalanobis < 25.0  # chi-square with 3 dof: P(> 25) = 1.6e-5
    # The estimated residual variance is near the true one.
    assert 2 * result.final_cost / (80 - 3) == pytest.approx(sigma**2, rel=0.35)


@pytest.mark.parametrize("poses", ["rvec", "se3"])
def test_solve_least_squares_calibration_like_recovers_truth_without_noise(poses):
    sample = optim_problems.calibration_like(1, poses=poses)
    assert check_jacobians(sample.problem, max_blocks=3).ok
    result = solve_least_squares(sample.problem)
    assert result.success, result.reason
    np.testing.assert_allclose(
        result.values["intrinsics"][:4], sample.truth["intrinsics"][:4], rtol=1e-9
    )
    np.testing.assert_allclose(
        result.values["intrinsics"][4:], sample.truth["intrinsics"][4:], atol=1e-9
    )
    estimated = result.values["poses"]
    if poses == "rvec":
        estimated = Pose.from_rvec_tvec(
            estimated[:, :3], estimated[:, 3:], frames=("cam", "target")
        )
    assert_pose_close(estimated, sample.truth["poses"], rot_atol_rad=1e-9, trans_atol=1e-9)


def test_solve_least_squares_calibration_like_with_noise_is_within_its_covariance():
    sigma = 0.3
    sample = optim_problems.calibration_like(2, noise_px=sigma, poses="se3")
    result = solve_least_squares(sample.problem)
    assert result.success, result.reason
    covariance = result.covariance("intrinsics", residual_variance=sigma**2)
    assert covariance.success and covariance.rank == covariance.dimension
    error = result.values["intrinsics"] - sample.truth["intrinsics"]
    assert float(error @ np.linalg.solve(covariance.matrix, error)) < 40.0  # chi2(9): P = 7e-6
    rms = math.sqrt(2 * result.final_cost / result.num_residuals)
    assert rms == pytest.approx(sigma, rel=0.1)


def pinhole_pose_problem(scene, start: Pose, side="left", loss=None, loss_scale=None):
    """Refine one camera's cam_from_world against the scene's pixels (its first camera)."""
    K = scene.K
    observations = scene.observations
    mask = observations.image_idx == 0
    points = scene.points_world[observations.point_idx[mask]]
    pixels = observations.pixels[mask]

    def reprojection(pose):
        points_cam = np.asarray(pose.apply(points, check_finite=False))
        z = points_cam[:, 2]
        x, y = points_cam[:, 0] / z, points_cam[:, 1] / z
        projected = np.stack([K[0, 0] * x + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)
        d_pixel = np.zeros((len(z), 2, 3))
        d_pixel[:, 0, 0] = K[0, 0] / z
        d_pixel[:, 1, 1] = K[1, 1] / z
        d_pixel[:, 0, 2] = -K[0, 0] * x / z
        d_pixel[:, 1, 2] = -K[1, 1] * y / z
        d_point = np.zeros((len(z), 3, 6))
        if side == "left":  # d (exp(delta) T p) = [I, -hat(T p)]
            d_point[:, :, :3] = np.eye(3)
            d_point[:, :, 3:] = -so3.hat(points_cam)
        else:  # d (T exp(delta) p) = [R, -R hat(p)]
            rotation = np.asarray(pose.rotation)
            d_point[:, :, :3] = rotation
            d_point[:, :, 3:] = -rotation @ so3.hat(points)
        return projected - pixels, [d_pixel @ d_point]

    block = ParameterBlock("cam_from_world", start, manifold=SE3Manifold(side))
    group = ResidualGroup(
        "reprojection", reprojection, ["cam_from_world"], loss=loss, loss_scale=loss_scale
    )
    return Problem([block], [group])


def perturbed(pose: Pose, rng, angle=0.05, shift=0.2) -> Pose:
    step = np.concatenate([rng.normal(0, shift, 3), rng.normal(0, angle, 3)])
    return (Pose.exp(step) @ pose).with_frames(pose.frames)


@pytest.mark.parametrize("side", ["left", "right"])
def test_solve_least_squares_pose_refinement_recovers_truth_without_noise(rng, side):
    scene = make_scene(rng, num_points=60, num_cameras=1)
    truth = scene.cams_from_world[0]
    problem = pinhole_pose_problem(scene, perturbed(truth, rng), side=side)
    assert check_jacobians(problem).ok
    result = solve_least_squares(problem)
    assert result.success, result.reason
    assert_pose_close(result.values["cam_from_world"], truth, rot_atol_rad=1e-9, trans_atol=1e-9)
    assert result.values["cam_from_world"].frames == ("cam", "world")


def test_solve_least_squares_pose_refinement_with_noise_is_within_its_covariance(rng):
    sigma = 0.5
    scene = make_scene(rng, num_points=200, num_cameras=1, noise_px=sigma)
    truth = scene.cams_from_world[0]
    result = solve_least_squares(pinhole_pose_problem(scene, perturbed(truth, rng)))
    assert result.success, result.reason
    covariance = result.covariance(residual_variance=sigma**2).matrix
    # Left update: estimate = exp(delta) @ truth.
    delta = np.asarray((result.values["cam_from_world"] @ truth.inverse()).log())
    assert float(delta @ np.linalg.solve(covariance, delta)) < 35.0  # chi2(6): P = 4e-6


def test_solve_least_squares_robust_losses_reject_outliers(rng):
    sample = optim_problems.curve_fit(rng, num_samples=100, noise=0.01, outlier_ratio=0.2)
    truth = sample.truth["coeffs"]
    plain = solve_least_squares(sample.problem)
    assert np.max(np.abs(plain.values["coeffs"] - truth)) > 0.1
    for loss in ["huber", "soft_l1", "cauchy", "arctan", "tukey"]:
        # From the plain fit, with the scale at 2 sigma of the inliers' noise.
        group = ResidualGroup(
            "samples", sample.problem.groups[0].function, ["c"], loss=loss, loss_scale=0.02
        )
        result = solve_least_squares(
            Problem([ParameterBlock("c", plain.values["coeffs"])], [group])
        )
        assert result.success, (loss, result.reason)
        np.testing.assert_allclose(result.values["c"], truth, atol=0.03, err_msg=loss)


def test_solve_least_squares_pose_refinement_robust_to_outliers(rng):
    scene = make_scene(rng, num_points=150, num_cameras=1, noise_px=0.3, outlier_ratio=0.3)
    truth = scene.cams_from_world[0]
    start = perturbed(truth, rng, angle=0.01, shift=0.05)
    plain = solve_least_squares(pinhole_pose_problem(scene, start))
    robust = solve_least_squares(pinhole_pose_problem(scene, start, loss="cauchy", loss_scale=1.0))
    assert robust.success, robust.reason
    plain_angle = float(plain.values["cam_from_world"].rotation_angle_to(truth))
    robust_angle = float(robust.values["cam_from_world"].rotation_angle_to(truth))
    assert robust_angle < 2e-3 < plain_angle


def test_solve_least_squares_weights_equal_scaled_residuals():
    sample = optim_problems.curve_fit(3, noise=0.1)
    group = sample.problem.groups[0]
    weights = np.linspace(0.5, 2.0, 50)

    def scaled(coeffs):
        residuals, (jacobian,) = group.function(coeffs)
        root = np.sqrt(weights)
        return residuals * root, [jacobian * root[:, None]]

    weighted = solve_least_squares(
        Problem([ParameterBlock("c", [1.0, 1.0, 0.0])],
                [ResidualGroup("w", group.function, ["c"], weights=weights)])
    )  # fmt: skip
    by_hand = solve_least_squares(single_block_problem(scaled, [1.0, 1.0, 0.0]))
    np.testing.assert_allclose(weighted.values["c"], by_hand.values["x"], rtol=1e-12)
    assert weighted.final_cost == pytest.approx(by_hand.final_cost, rel=1e-12)


# Fixed parameters --------------------------------------------------------------------------


def test_solve_least_squares_fixed_entries_stay_bit_identical():
    sample = optim_problems.calibration_like(4, noise_px=0.2)
    blocks = sample.problem.blocks
    start = np.array(blocks["intrinsics"].value)
    start[6] = -0.0  # a negative zero must stay a negative zero
    fixed = np.zeros(9, bool)
    fixed[[2, 3, 6, 7]] = True  # principal point and tangential terms
    pose_fixed = np.zeros((20, 6), bool)
    pose_fixed[3] = True  # one whole view
    pose_fixed[5, [0, 4]] = True  # two entries of another
    problem = Problem(
        [ParameterBlock("intrinsics", start, fixed=fixed),
         ParameterBlock("poses", blocks["poses"].value, fixed=pose_fixed)],
        sample.problem.groups,
    )  # fmt: skip
    result = solve_least_squares(problem)
    assert result.success, result.reason
    intrinsics, poses = result.values["intrinsics"], result.values["poses"]
    assert intrinsics[fixed].tobytes() == start[fixed].tobytes()
    assert np.signbit(intrinsics[6])
    assert poses[pose_fixed].tobytes() == blocks["poses"].value[pose_fixed].tobytes()
    assert not np.array_equal(intrinsics[~fixed], start[~fixed])
    assert result.num_free == 9 - 4 + 120 - 8


def test_solve_least_squares_fixed_pose_blocks_stay_bit_identical():
    sample = optim_problems.bundle_adjustment_like(5, num_cameras=8, num_points=60, poses="se3")
    cameras = sample.problem.blocks["cameras"]
    result = solve_least_squares(sample.problem)
    assert result.success, result.reason
    moved = result.values["cameras"]
    # Camera 0 is wholly fixed by the gauge fixing: rotation and translation, bit for bit.
    assert (
        np.asarray(moved.rotation[0]).tobytes() == np.asarray(cameras.value.rotation[0]).tobytes()
    )
    assert (
        np.asarray(moved.translation[0]).tobytes()
        == np.asarray(cameras.value.translation[0]).tobytes()
    )
    assert moved.frames == cameras.value.frames


def test_solve_least_squares_wholly_fixed_block_is_returned_untouched():
    sample = optim_problems.calibration_like(6, noise_px=0.2)
    blocks = sample.problem.blocks
    intrinsics = ParameterBlock("intrinsics", sample.truth["intrinsics"], fixed=True)
    problem = Problem([intrinsics, blocks["poses"]], sample.problem.groups)
    result = solve_least_squares(problem)
    assert result.success, result.reason
    assert result.values["intrinsics"] is intrinsics.value
    assert result.num_free == 120


def test_solve_least_squares_everything_fixed_stops_at_once():
    problem = Problem(
        [ParameterBlock("x", [-1.2, 1.0], fixed=True)], [ResidualGroup("f", rosenbrock, ["x"])]
    )
    result = solve_least_squares(problem)
    assert result.num_iterations == 0 and result.final_cost == result.initial_cost
    assert result.success


# Failures and the report ------------------------------------------------------------------


def test_solve_least_squares_nan_during_the_run_stops_with_the_group_named():
    def blows_up(x):  # NaN beyond x = 2, which the first step crosses
        value = np.where(x[0] < 2.0, x[0] - 5.0, np.nan)
        return np.array([value]), [np.array([[1.0]])]

    result = solve_least_squares(single_block_problem(blows_up, [0.0]))
    assert not result.success
    assert result.termination is Termination.NON_FINITE
    assert "'f'" in result.reason and "non-finite residuals" in result.reason
    assert result.final_cost == result.initial_cost == 12.5
    np.testing.assert_array_equal(result.values["x"], [0.0])


def test_solve_least_squares_nan_jacobian_at_the_start_is_reported():
    def bad(x):
        return np.array([x[0]]), [np.array([[np.nan]])]

    result = solve_least_squares(single_block_problem(bad, [1.0]))
    assert not result.success
    assert "'f'" in result.reason and "Jacobian for block 'x'" in result.reason
    assert math.isnan(result.final_cost)


def test_solve_least_squares_never_returns_a_worse_result():
    def wrong_jacobian(x):  # the sign of the Jacobian is wrong: no step can decrease the cost
        return np.array([x[0] - 3.0]), [np.array([[-1.0]])]

    result = solve_least_squares(single_block_problem(wrong_jacobian, [0.0]))
    assert result.final_cost <= result.initial_cost
    np.testing.assert_array_equal(result.values["x"], [0.0])
    assert not any(record.accepted for record in result.history)


def test_solve_least_squares_maximum_iterations_is_not_a_success():
    result = solve_least_squares(single_block_problem(rosenbrock, [-1.2, 1.0]), max_iterations=3)
    assert not result.success
    assert result.termination is Termination.MAX_ITERATIONS
    assert result.num_iterations == 3
    assert "3 reached" in result.reason


def test_solve_least_squares_history_and_repr():
    result = solve_least_squares(single_block_problem(rosenbrock, [-1.2, 1.0]))
    costs = [record.cost for record in result.history]
    assert all(later <= earlier for earlier, later in zip(costs, costs[1:], strict=False))
    assert result.history[-1].cost == result.final_cost
    assert result.accepted_iterations == sum(record.accepted for record in result.history)
    text = repr(result)
    assert text.startswith("LeastSquaresResult(success: converged") and "x (2,)" in text
    assert result.termination.converged


def test_solve_least_squares_progress_lines_and_callback(capsys):
    problem = single_block_problem(rosenbrock, [-1.2, 1.0])
    result = solve_least_squares(problem, progress=True)
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == result.num_iterations
    assert lines[0].startswith("iteration    1  cost")
    seen = []
    solve_least_squares(problem, progress=seen.append)
    assert [record.iteration for record in seen] == list(range(1, len(seen) + 1))
    solve_least_squares(problem, progress="tqdm")  # the bar closes without error


def test_solve_least_squares_rejects_bad_options():
    problem = single_block_problem(rosenbrock, [-1.2, 1.0])
    with pytest.raises(ValueError, match="max_iterations"):
        solve_least_squares(problem, max_iterations=-1)
    with pytest.raises(ValueError, match="function_tolerance"):
        solve_least_squares(problem, function_tolerance=-1.0)
    with pytest.raises(ValueError, match="linear_solver"):
        solve_least_squares(problem, linear_solver="qr")
    with pytest.raises(TypeError, match="progress"):
        solve_least_squares(problem, progress="loud")
    with pytest.raises(TypeError, match="problem"):
        solve_least_squares({"x": 1})

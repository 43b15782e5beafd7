"""check_jacobians: passes correct Jacobians, catches wrong derivatives and wrong indices."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.optim import ParameterBlock, Problem, ResidualGroup, check_jacobians
from camgeo.testing import optim_problems


def test_check_jacobians_passes_correct_jacobians_on_every_manifold():
    for sample in (
        optim_problems.calibration_like(0, num_views=4, poses="rvec"),
        optim_problems.calibration_like(0, num_views=4, poses="se3"),
        optim_problems.bundle_adjustment_like(0, num_cameras=5, num_points=20, poses="se3"),
    ):
        report = check_jacobians(sample.problem, max_blocks=3)
        assert report.ok, report
        assert all(error.max_error <= 1e-5 * error.scale for error in report.errors)


def test_check_jacobians_catches_a_wrong_derivative():
    sample = optim_problems.calibration_like(0, num_views=3)
    group = sample.problem.groups[0]

    def wrong(intrinsics, poses):
        residuals, (d_intrinsics, d_poses) = group.function(intrinsics, poses)
        d_intrinsics = d_intrinsics.copy()
        d_intrinsics[:, 0, 5] *= 1.01  # d u / d k2 off by 1 %
        return residuals, [d_intrinsics, d_poses]

    problem = Problem(
        list(sample.problem.blocks.values()),
        [ResidualGroup("corners", wrong, group.blocks, indices=group.indices)],
    )
    report = check_jacobians(problem)
    assert not report.ok
    by_block = {error.block: error for error in report.errors}
    assert not by_block["intrinsics"].ok and by_block["poses"].ok
    assert by_block["intrinsics"].worst[1:] == (0, 0, 5)  # component u, block 0, coordinate k2
    assert "WRONG" in repr(report) and "'intrinsics'" in repr(report)


def test_check_jacobians_catches_wrong_indices():
    """Rows say they read block 0 but the function reads block 1: caught per row."""
    target = np.array([[1.0], [2.0]])

    def reads_block_one(x):
        return x[[1, 1]] - target, [np.ones((2, 1, 1))]

    problem = Problem(
        [ParameterBlock("x", np.zeros((2, 1)))],
        [ResidualGroup("g", reads_block_one, ["x"], indices=[np.array([0, 0])])],
    )
    assert not check_jacobians(problem).ok


def test_check_jacobians_options_and_errors():
    sample = optim_problems.curve_fit(0)
    assert check_jacobians(sample.problem, {"coeffs": [2.0, 1.0, 0.3]}, groups=["samples"]).ok
    with pytest.raises(ValueError, match="groups must name groups"):
        check_jacobians(sample.problem, groups=["nope"])
    with pytest.raises(ValueError, match="step must be > 0"):
        check_jacobians(sample.problem, step=0.0)
    with pytest.raises(TypeError, match="problem must be a Problem"):
        check_jacobians(None)

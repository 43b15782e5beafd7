"""The seeded random problem generators: shapes, true inlier masks, each degeneracy (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.lie import so3
from camgeo.testing import make_pnp_problem, make_two_view_problem
from camgeo.testing.problems import (
    PNP_DEGENERACIES,
    TWO_VIEW_DEGENERACIES,
    PnPProblem,
    TwoViewProblem,
    outlier_margin_px,
)

SEEDS = range(5)


def _project(camera, points_cam):
    pixels, valid = camera.model.project(points_cam)
    assert np.all(valid)
    return np.asarray(pixels)


def _two_view_errors(problem):
    """Per correspondence: distances of pixels1, pixels2 to the true points' projections."""
    camera, pose = problem.camera, problem.cam2_from_cam1
    first = np.linalg.norm(problem.pixels1 - _project(camera, problem.points_cam1), axis=1)
    second = _project(camera, pose.apply(problem.points_cam1))
    return first, np.linalg.norm(problem.pixels2 - second, axis=1)


def _epipolar_distances(problem):
    K = np.asarray(problem.camera.K)
    K_inv = np.linalg.inv(K)
    pose = problem.cam2_from_cam1
    x1 = np.column_stack([problem.pixels1, np.ones(len(problem.pixels1))])
    x2 = np.column_stack([problem.pixels2, np.ones(len(problem.pixels2))])
    if problem.degeneracy == "pure_rotation":
        mapped = x1 @ (K @ np.asarray(pose.rotation) @ K_inv).T
        return np.linalg.norm(problem.pixels2 - mapped[:, :2] / mapped[:, 2:], axis=1)
    F = K_inv.T @ so3.hat(np.asarray(pose.translation)) @ np.asarray(pose.rotation) @ K_inv
    lines = x1 @ F.T
    return np.abs(np.sum(lines * x2, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)


@pytest.mark.parametrize("degeneracy", TWO_VIEW_DEGENERACIES)
@pytest.mark.parametrize("seed", SEEDS)
def test_two_view_problem_shapes_and_inlier_mask(seed, degeneracy):
    sigma = 0.5
    problem = make_two_view_problem(
        seed, num_points=80, outlier_ratio=0.3, noise_px=sigma, degeneracy=degeneracy
    )
    assert isinstance(problem, TwoViewProblem)
    assert problem.pixels1.shape == problem.pixels2.shape == (80, 2)
    assert problem.points_cam1.shape == (80, 3) and problem.inlier_mask.shape == (80,)
    assert problem.inlier_mask.dtype == bool and int((~problem.inlier_mask).sum()) == 24
    assert problem.cam2_from_cam1.frames == ("cam2", "cam1")
    inliers = problem.inlier_mask
    first, second = _two_view_errors(problem)
    assert np.all(first < 5 * sigma)  # the first pixel of every correspondence is true
    assert np.all(second[inliers] < 5 * sigma)  # within a few sigma (2-D Gaussian)
    assert np.all(_epipolar_distances(problem)[~inliers] >= outlier_margin_px(sigma))
    assert np.all(np.asarray(problem.camera.in_image(problem.pixels2)))
    with pytest.raises(AttributeError):
        problem.noise_px = 1.0  # frozen


@pytest.mark.parametrize("degeneracy", PNP_DEGENERACIES)
@pytest.mark.parametrize("seed", SEEDS)
def test_pnp_problem_shapes_and_inlier_mask(seed, degeneracy):
    sigma = 1.0
    problem = make_pnp_problem(
        seed, num_points=60, outlier_ratio=0.5, noise_px=sigma, degeneracy=degeneracy
    )
    assert isinstance(problem, PnPProblem)
    assert problem.points_world.shape == (60, 3) and problem.pixels.shape == (60, 2)
    assert int(problem.inlier_mask.sum()) == 30
    assert problem.cam_from_world.frames == ("cam", "world")
    points_cam = problem.cam_from_world.apply(problem.points_world)
    errors = np.linalg.norm(problem.pixels - _project(problem.camera, points_cam), axis=1)
    assert np.all(errors[problem.inlier_mask] < 5 * sigma)
    assert np.all(errors[~problem.inlier_mask] >= outlier_margin_px(sigma))


def test_problems_are_reproducible_with_a_seed():
    a, b = make_two_view_problem(7, outlier_ratio=0.4), make_two_view_problem(7, outlier_ratio=0.4)
    np.testing.assert_array_equal(a.pixels2, b.pixels2)
    np.testing.assert_array_equal(a.inlier_mask, b.inlier_mask)
    c = make_two_view_problem(8, outlier_ratio=0.4)
    assert not np.array_equal(a.pixels2, c.pixels2)
    p, q = make_pnp_problem(3), make_pnp_problem(3)
    np.testing.assert_array_equal(p.points_world, q.points_world)


def test_each_degeneracy_is_what_it_says():
    baseline = np.linalg.norm(make_two_view_problem(0).cam2_from_cam1.translation)
    assert baseline == pytest.approx(1.0)
    rotation = make_two_view_problem(0, degeneracy="pure_rotation").cam2_from_cam1
    assert np.all(np.asarray(rotation.translation) == 0)
    assert float(so3.rotation_angle(rotation.rotation)) >= 0.05
    tiny = make_two_view_problem(0, degeneracy="tiny_baseline")
    depth = np.median(tiny.points_cam1[:, 2])
    assert np.linalg.norm(tiny.cam2_from_cam1.translation) / depth < 1e-2 * 0.5
    for problem in (
        make_two_view_problem(1, degeneracy="planar").points_cam1,
        make_pnp_problem(1, degeneracy="planar").points_world,
    ):
        centred = problem - problem.mean(axis=0)
        singular = np.linalg.svd(centred, compute_uv=False)
        assert singular[2] < 1e-9 * singular[0]  # one plane
    full = make_pnp_problem(1).points_world
    assert np.linalg.svd(full - full.mean(axis=0), compute_uv=False)[2] > 0.1
    pnp = make_pnp_problem(2, num_points=12, degeneracy="duplicates", noise_px=0.0)
    assert len(np.unique(pnp.points_world, axis=0)) == 3
    assert len(np.unique(pnp.pixels, axis=0)) == 3
    two = make_two_view_problem(2, num_points=20, degeneracy="duplicates", outlier_ratio=0.25)
    inlier_pairs = np.hstack([two.pixels1, two.pixels2])[two.inlier_mask]
    assert len(np.unique(inlier_pairs, axis=0)) <= 4


def test_noise_free_inliers_are_exact():
    problem = make_pnp_problem(4, noise_px=0.0)
    points_cam = problem.cam_from_world.apply(problem.points_world)
    np.testing.assert_allclose(problem.pixels, _project(problem.camera, points_cam), atol=1e-9)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="degeneracy must be one of"):
        make_two_view_problem(0, degeneracy="collinear")
    with pytest.raises(ValueError, match="degeneracy must be one of 'none', 'planar', 'dup"):
        make_pnp_problem(0, degeneracy="pure_rotation")
    with pytest.raises(ValueError, match=r"outlier_ratio must be in \[0, 1\)"):
        make_pnp_problem(0, outlier_ratio=1.0)
    with pytest.raises(ValueError, match="noise_px must be >= 0"):
        make_two_view_problem(0, noise_px=-1.0)
    with pytest.raises(ValueError, match="num_points must be >= 1"):
        make_pnp_problem(0, num_points=0)


def test_the_estimators_read_the_problems_in_camgeo_conventions():
    """The truth is in the estimators' own conventions: cam_from_world, cam2_from_cam1."""
    from camgeo import find_camera_pose
    from camgeo.epipolar import find_essential_matrix

    pnp = make_pnp_problem(0, num_points=100, outlier_ratio=0.3)
    found = find_camera_pose(pnp.points_world, pnp.pixels, pnp.camera, rng=0)
    assert found.success
    assert float(found.cam_from_world.rotation_angle_to(pnp.cam_from_world)) < 5e-3
    assert np.array_equal(found.inlier_mask, pnp.inlier_mask)
    two = make_two_view_problem(0, num_points=200, outlier_ratio=0.3)
    essential = find_essential_matrix(two.pixels1, two.pixels2, two.camera, rng=0)
    assert essential.success
    assert float(essential.cam2_from_cam1.rotation_angle_to(two.cam2_from_cam1)) < 1e-2
    direction = np.asarray(essential.cam2_from_cam1.translation)
    assert float(direction @ np.asarray(two.cam2_from_cam1.translation)) > 0.99

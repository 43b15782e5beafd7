"""The absolute-pose estimator (`camgeo.pose.estimators`) in the RANSAC engine: pixels, refits."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import Pose, create_camera
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares
from camgeo.pose import AbsolutePoseEstimator, estimators
from camgeo.robust import Estimator, ransac
from camgeo.testing import make_scene
from camgeo.testing.cameras import random_pinhole_model


def _scene(seed, *, num_points=300, outlier_ratio=0.0, noise_px=0.5):
    scene = make_scene(
        seed, num_points=num_points, num_cameras=1, noise_px=noise_px, outlier_ratio=outlier_ratio
    )
    obs = scene.observations
    camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
    return scene, scene.points_world[obs.point_idx], obs.pixels, camera


def test_estimator_follows_the_protocol():
    _, points, pixels, camera = _scene(0, num_points=20)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    assert isinstance(estimator, Estimator)
    assert estimator.sample_size == 3 and estimator.num_data == len(points)
    models, valid = estimator.solve(np.array([[0, 1, 2], [3, 4, 5]]))
    assert models.shape == (2, 4, 3, 4) and valid.shape == (2, 4) and valid.dtype == bool
    errors = estimator.squared_errors(models[valid])
    assert errors.shape == (int(valid.sum()), len(points))
    assert estimator.squared_errors(models[valid], np.array([0, 5])).shape == (int(valid.sum()), 2)


def test_squared_errors_are_pixels_through_any_model(rng):
    """For small errors the residual is the reprojection error in pixels (distortion included)."""
    model, size = random_pinhole_model(rng, 8)
    camera = create_camera(model, image_size=size)
    truth = Pose.from_rvec_tvec([0.1, -0.2, 0.05], [0.1, 0.0, 4.0])
    pixels = rng.uniform([100, 100], [size[0] - 100, size[1] - 100], (200, 2))
    rays, _ = model.unproject(pixels)
    points_cam = np.asarray(rays) * rng.uniform(3.0, 6.0, (200, 1))
    points = np.asarray(truth.inverse().apply(points_cam))
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    assert np.all(estimator.squared_errors(estimator.model(truth)[None])[0] < 1e-16)
    moved = Pose.exp([0.002, -0.001, 0.003, 0.0004, -0.0003, 0.0002]) @ truth
    errors = np.sqrt(estimator.squared_errors(estimator.model(moved)[None])[0])
    projected, _ = model.project(moved.apply(points))
    exact = np.linalg.norm(np.asarray(projected) - pixels, axis=1)
    assert 0.3 < np.median(exact) < 5.0
    np.testing.assert_allclose(errors, exact, rtol=0.02, atol=1e-3)


def test_points_behind_the_camera_are_never_inliers():
    scene, points, pixels, camera = _scene(1, num_points=30)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    truth = scene.cams_from_world[0]
    flipped = Pose(truth.rotation, -np.asarray(truth.translation))
    assert np.all(np.isinf(estimator.squared_errors(estimator.model(flipped)[None])))


def test_refine_converges_to_the_truth():
    scene, points, pixels, camera = _scene(2, num_points=100, noise_px=0.0)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    truth = scene.cams_from_world[0]
    start = Pose.exp([0.05, -0.03, 0.1, 0.01, 0.02, -0.01]) @ truth
    model = estimator.model(start)
    for _ in range(4):
        model = estimator.refine(model, np.arange(len(points)))
    pose = estimator.pose(model)
    assert float(pose.rotation_angle_to(truth)) < 1e-10
    assert float(pose.translation_distance_to(truth)) < 1e-9


def _tangent_residuals(rows, points):
    """The estimator's residuals for camgeo.optim: ``(q0, q1) / q2``, ``q = rows_i (R x_i + t)``."""

    def residuals(pose):
        points_cam = points @ np.asarray(pose.rotation).T + np.asarray(pose.translation)
        q = np.einsum("nij,nj->ni", rows, points_cam)
        r = q[:, :2] / q[:, 2:]
        # d r / d X_cam = (rows_a - r_a rows_2) / q2; the left update gives [I | -hat(X_cam)].
        d_cam = (rows[:, :2] - r[:, :, None] * rows[:, 2:]) / q[:, 2:, None]
        return r, [np.concatenate([d_cam, np.cross(points_cam[:, None, :], d_cam)], axis=-1)]

    return residuals


def test_refine_reaches_the_minimum_camgeo_optim_finds():
    """The private Gauss-Newton (kept for the speed of RANSAC's refits) agrees with camgeo.optim."""
    scene, points, pixels, camera = _scene(3, num_points=80, noise_px=1.0)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    start = Pose.exp([0.02, -0.01, 0.03, 0.01, 0.02, -0.01]) @ scene.cams_from_world[0]
    inliers = np.arange(len(points))
    model = estimator.model(start)
    for _ in range(5):
        model = estimator.refine(model, inliers)
    group = ResidualGroup("tangent", _tangent_residuals(estimator._rows, points), ["pose"])
    result = solve_least_squares(Problem([ParameterBlock("pose", start)], [group]))
    assert result.success
    expected = result.values["pose"]
    refined = estimator.pose(model)
    # Both stop at the minimum to within its rounding (about 4e-12 rad here).
    assert float(refined.rotation_angle_to(expected)) < 1e-10
    assert float(refined.translation_distance_to(expected)) < 1e-9
    # Not the start: the refinement moved it to the minimum.
    assert float(start.rotation_angle_to(expected)) > 1e-3


@pytest.mark.parametrize("outlier_ratio", [0.0, 0.5, 0.8])
def test_ransac_pose_with_outliers(outlier_ratio):
    for seed in range(3):
        scene, points, pixels, camera = _scene(seed, num_points=400, outlier_ratio=outlier_ratio)
        estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
        result = ransac(estimator, threshold=3.0, rng=seed)
        assert result.success, result.reason
        pose = estimator.pose(result.model)
        assert float(np.degrees(pose.rotation_angle_to(scene.cams_from_world[0]))) < 0.5
        assert np.mean(result.inlier_mask[~scene.is_outlier]) > 0.99
        if outlier_ratio:
            assert np.mean(result.inlier_mask[scene.is_outlier]) < 0.02
            assert result.num_rejected > 0


def test_ransac_pose_reproducible():
    _, points, pixels, camera = _scene(3, outlier_ratio=0.5)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    first = ransac(estimator, threshold=3.0, rng=11)
    second = ransac(estimator, threshold=3.0, rng=11)
    np.testing.assert_array_equal(first.model, second.model)
    assert first.num_iterations == second.num_iterations


def test_ransac_pose_all_outliers_fails():
    """100 % outliers: the best model's support is what chance gives."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        points = rng.uniform(-1.0, 1.0, (500, 3))
        pixels = rng.uniform([0.0, 0.0], [639.0, 479.0], (500, 2))
        camera = create_camera(fx=500.0, image_size=(640, 480))
        estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
        result = ransac(estimator, threshold=3.0, rng=seed, max_iterations=3000)
        assert not result.success
        assert "chance" in result.reason or "inliers" in result.reason
        assert result.model is None


def test_ransac_pose_degenerate_samples_are_counted():
    """Collinear world points: every P3P sample is degenerate."""
    rng = np.random.default_rng(0)
    points = np.outer(rng.uniform(-1.0, 1.0, 50), [1.0, 0.5, 0.2]) + [0.0, 0.0, 5.0]
    camera = create_camera(fx=500.0, image_size=(640, 480))
    pixels, _ = camera.project(points)
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    result = ransac(estimator, threshold=2.0, rng=0, max_iterations=200)
    assert not result.success and "degenerate" in result.reason
    assert result.num_degenerate == result.num_iterations


def test_ransac_pose_fisheye_camera(rng):
    """A Kannala-Brandt camera with rays past 90 degrees: scored in its own pixels."""
    camera = create_camera(
        "kannala_brandt", fx=280.0, image_size=(1200, 1200), distortion=[0.02, -0.01, 0.002, 0.0]
    )
    truth = Pose.from_rvec_tvec([0.3, -0.1, 0.2], [0.1, 0.2, 0.3])
    directions = rng.normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions[np.arccos(directions[:, 2]) < np.radians(100)]
    points_cam = directions * rng.uniform(2.0, 8.0, (len(directions), 1))
    pixels, valid = camera.model.project(points_cam)
    assert valid.all()
    pixels = np.asarray(pixels) + rng.normal(0.0, 0.5, pixels.shape)
    outliers = rng.random(len(pixels)) < 0.4
    pixels[outliers] = rng.uniform(0.0, 1199.0, (int(outliers.sum()), 2))
    points = np.asarray(truth.inverse().apply(points_cam))
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    result = ransac(estimator, threshold=3.0, rng=0)
    assert result.success
    assert float(np.degrees(estimator.pose(result.model).rotation_angle_to(truth))) < 0.3
    assert np.mean(result.inlier_mask[~outliers]) > 0.98


def test_estimator_rejects_bad_input():
    camera = create_camera(fx=500.0, image_size=(640, 480))
    with pytest.raises(ValueError, match="pixels has N=4 but points_world has N=5"):
        AbsolutePoseEstimator.from_camera(np.zeros((5, 3)), np.zeros((4, 2)), camera)
    with pytest.raises(ValueError, match="AbsolutePoseEstimator needs at least 3"):
        AbsolutePoseEstimator(np.ones((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="pixels_per_tangent"):
        AbsolutePoseEstimator(
            np.ones((4, 3)), np.zeros((4, 3)), pixels_per_tangent=np.zeros((3, 2, 2))
        )


def test_the_old_module_name_warns_and_gives_the_same_class():
    """Issue 15: ``pose/ransac.py`` became ``pose/estimators.py``; the old name stays a release."""
    import camgeo.pose.ransac as old  # the deprecated alias is what this test is about

    with pytest.warns(DeprecationWarning, match="camgeo.pose.estimators"):
        estimator_class = old.AbsolutePoseEstimator
    assert estimator_class is estimators.AbsolutePoseEstimator is AbsolutePoseEstimator
    with pytest.raises(AttributeError):
        old.not_a_name  # noqa: B018

"""calibrate_camera against cv2.calibrateCamera and cv2.fisheye.calibrate on the same corners.

Both sides get the same float64 corners; OpenCV runs with tight stopping
criteria (1000 iterations, eps 1e-15). They minimize the same sum of squared
reprojection errors, so on well-determined problems they reach the same
minimum: intrinsics to 1e-5 relative, distortion to 1e-5 absolute, RMS within
1e-9 px of OpenCV's or lower, and the same standard deviations as
``cv2.calibrateCameraExtended``. On synthetic views camgeo is at least as close
to the true camera as OpenCV. The rational model's coefficients are poorly
determined, so there the RMS and the projection map over the corners are
compared, not the coefficients.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from camgeo.calibration import calibrate_camera
from camgeo.calibration.calibrate import _project_unbounded
from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.lie import Pose
from camgeo.testing.calibration_views import default_fisheye, make_calibration_views
from camgeo.testing.cameras import image_grid, random_fisheye_model
from camgeo.testing.data import data_path

cv2 = pytest.importorskip("cv2")

pytestmark = pytest.mark.reference

CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-15)
FLAGS = {5: 0, 8: cv2.CALIB_RATIONAL_MODEL}


def _opencv_with_poses(points, pixels, size, num_distortion=5):
    """OpenCV's RMS, parameters, their standard deviations and ``cams_from_target`` (V,)."""
    rms, K, dist, rvecs, tvecs, std, _, _ = cv2.calibrateCameraExtended(
        [p.reshape(-1, 1, 3) for p in points],
        [p.reshape(-1, 1, 2) for p in pixels],
        size,
        None,
        None,
        flags=FLAGS[num_distortion],
        criteria=CRITERIA,
    )
    params = np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist.ravel()[:num_distortion]]
    poses = Pose.from_rvec_tvec(np.reshape(rvecs, (-1, 3)), np.reshape(tvecs, (-1, 3)))
    return rms, params, std.ravel()[: 4 + num_distortion], poses


def _opencv(points, pixels, size, num_distortion=5):
    return _opencv_with_poses(points, pixels, size, num_distortion)[:3]


def _assert_same_calibration(result, rms, params):
    ours = np.asarray(result.camera.model.params)
    assert result.success, result.reason
    assert np.all(np.abs(ours[:4] - params[:4]) <= 1e-5 * np.abs(params[:4]))
    assert np.all(np.abs(ours[4:] - params[4:]) <= 1e-5)
    assert result.rms_px <= rms + 1e-9


def _chessboard_views(side):
    stored = json.loads(data_path("opencv-chessboard-stereo", "corners.json").read_text())
    points = np.array(stored["board"]["object_points"])
    names = sorted(name for name in stored["corners"] if name.startswith(side))
    return [points] * len(names), [np.array(stored["corners"][name]) for name in names]


@pytest.mark.data("opencv-chessboard-stereo")
@pytest.mark.parametrize("side", ["left", "right"])
def test_calibrate_camera_matches_opencv_on_the_stereo_chessboards(side):
    points, pixels = _chessboard_views(side)
    rms, params, std = _opencv(points, pixels, (640, 480))
    result = calibrate_camera(points, pixels, (640, 480))
    _assert_same_calibration(result, rms, params)
    assert np.allclose(result.std, std, rtol=1e-3)


@pytest.mark.data("opencv-charuco")
def test_calibrate_camera_matches_opencv_on_the_charuco_tutorial_views():
    stored = json.loads(data_path("opencv-charuco", "corners.json").read_text())
    table = np.array(stored["board"]["charuco_corner_object_points_by_id"])
    names = [f"img_0{i}.jpg" for i in range(4)]
    points = [table[stored["detections"][name]["charuco_ids"]] for name in names]
    pixels = [np.array(stored["detections"][name]["charuco_corners"]) for name in names]
    rms, params, _ = _opencv(points, pixels, (640, 480))
    # Tight tolerances as OpenCV's: the data determine k3 to +-2.2 only, so that
    # the default tolerances stop within 2e-4 of OpenCV's k3 (at an RMS 3e-12 px above).
    tight = dict(function_tolerance=1e-15, gradient_tolerance=1e-15, parameter_tolerance=1e-15)
    result = calibrate_camera(points, pixels, (640, 480), **tight)
    _assert_same_calibration(result, rms, params)
    # Four similar views: the data determine the camera poorly, and the result says so.
    assert any("poorly determined" in warning for warning in result.warnings)


def _map_error(truth: Camera, model) -> float:
    """RMS distance over a grid of the image between where ``truth`` and ``model`` see its rays."""
    pixels = image_grid(truth.image_size, 40.0)
    rays, valid = truth.model.unproject(pixels)
    projected, ok = model.project(rays[valid])
    assert valid.all() and ok.all()
    return float(np.sqrt(np.mean(np.sum((projected - pixels) ** 2, axis=-1))))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_calibrate_camera_matches_opencv_on_synthetic_views_and_is_as_close_to_the_truth(seed):
    views = make_calibration_views(seed, num_views=15, noise_px=0.2)
    rms, params, _ = _opencv(views.points_target, views.pixels, views.image_size)
    result = calibrate_camera(views.points_target, views.pixels, views.image_size)
    _assert_same_calibration(result, rms, params)
    truth = np.asarray(views.model.params)
    ours = np.abs(np.asarray(result.camera.model.params) - truth)
    theirs = np.abs(params - truth)
    assert np.all(ours <= theirs + 1e-6 * np.maximum(np.abs(truth), 1.0))
    opencv_model = PinholeModel(params)
    assert (
        _map_error(views.camera, result.camera.model)
        <= _map_error(views.camera, opencv_model) + 1e-6
    )


def _fisheye_opencv(views, start=None):
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    K, D = None, None
    if start is not None:
        flags |= cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
        K = np.asarray(start.K, dtype=np.float64).copy()
        D = np.asarray(start.distortion, dtype=np.float64).copy()
    rms, K, D, _, _ = cv2.fisheye.calibrate(
        [p.reshape(-1, 1, 3) for p in views.points_target],
        [p.reshape(-1, 1, 2) for p in views.pixels],
        views.image_size,
        K,
        D,
        flags=flags,
        criteria=CRITERIA,
    )
    return rms, np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], D.ravel()]


@pytest.mark.parametrize("seed", [0, 2, 5])
def test_calibrate_camera_matches_opencv_fisheye(seed):
    lens, size = random_fisheye_model(seed)
    views = make_calibration_views(
        seed,
        num_views=12,
        camera=Camera(lens, image_size=size),
        noise_px=0.2,
        coverage=(0.3, 0.9),
        max_tilt_deg=55,
    )
    try:
        rms, params = _fisheye_opencv(views)
    except cv2.error:  # OpenCV's own start fails on some wide lenses; start it from the truth
        rms, params = _fisheye_opencv(views, start=lens)
    result = calibrate_camera(
        views.points_target, views.pixels, views.image_size, model="kannala_brandt"
    )
    assert isinstance(result.camera.model, KannalaBrandtModel)
    _assert_same_calibration(result, rms, params)


def test_opencv_fisheye_default_start_fails_where_camgeo_converges():
    """The issue's robustness bullet: wide lenses where cv2.fisheye.calibrate's start fails."""
    failures = 0
    for seed in range(10):
        lens, size = random_fisheye_model(seed)
        views = make_calibration_views(
            seed,
            num_views=12,
            camera=Camera(lens, image_size=size),
            noise_px=0.2,
            coverage=(0.3, 0.9),
            max_tilt_deg=55,
        )
        try:
            _fisheye_opencv(views)
        except cv2.error:
            failures += 1
        result = calibrate_camera(
            views.points_target, views.pixels, views.image_size, model="kannala_brandt"
        )
        assert result.success and result.rms_px <= 0.4
        assert abs(float(result.camera.model.params[0] / lens.params[0]) - 1) < 0.01
    assert failures >= 3  # OpenCV 5.1: 5 of these 10 raise in its extrinsic initialization


def test_calibrate_camera_matches_opencv_fisheye_on_the_default_lens():
    views = make_calibration_views(
        7,
        num_views=15,
        camera=default_fisheye(),
        noise_px=0.2,
        coverage=(0.3, 0.8),
        max_tilt_deg=50,
    )
    rms, params = _fisheye_opencv(views)
    result = calibrate_camera(
        views.points_target, views.pixels, views.image_size, model="kannala_brandt"
    )
    _assert_same_calibration(result, rms, params)


# The rational model --------------------------------------------------------------------


def _map_difference(result, params, points):
    """Pixel distances between camgeo's and OpenCV's projections of camgeo's corner rays."""
    rays = np.concatenate([result.cams_from_target[i].apply(p) for i, p in enumerate(points)])
    model = result.camera.model
    ours = _project_unbounded(model, np.asarray(model.params), rays)[0]
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    theirs = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, params[4:])[0].reshape(-1, 2)
    return np.linalg.norm(ours - theirs, axis=1)


@pytest.mark.data("opencv-chessboard-stereo")
def test_calibrate_camera_rational_model_matches_opencv_rms_and_map_on_right_views():
    points, pixels = _chessboard_views("right")
    rms, params, _ = _opencv(points, pixels, (640, 480), num_distortion=8)
    result = calibrate_camera(points, pixels, (640, 480), num_distortion=8)
    assert result.success and result.rms_px <= rms + 1e-9
    assert _map_difference(result, params, points).max() < 1e-3


def _opencv_pixels(params, poses, points):
    """Where OpenCV's calibration puts the corners (its own poses), (M, 2)."""
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    rvecs, tvecs = poses.to_rvec_tvec()
    return np.concatenate(
        [
            cv2.projectPoints(p, np.asarray(r), np.asarray(t), K, params[4:])[0].reshape(-1, 2)
            for p, r, t in zip(points, rvecs, tvecs, strict=True)
        ]
    )


# OpenCV's answer on left*.jpg is no minimum: the rational factor (1 + k1 r^2 + k2 r^4 +
# k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6) carries a pole and a zero that nearly cancel at
# a normalized radius of 0.288, inside the corners (out to 0.56), and the cost keeps
# falling as the pair narrows onto single corners. OpenCV's RMS is where its 1000
# iterations stop (0.40039 px after 300, 0.39981 after 1000, 0.39509 after 10000), and
# its map folds over there. camgeo minimizes the same function: the same cost at
# OpenCV's parameters, lower from there, and from its own start at or below OpenCV's
# RMS within 2000 iterations (500 to 1100 here, as 1e-9 px changes in the corners
# move the path) with the corners where OpenCV puts them.


@pytest.mark.data("opencv-chessboard-stereo")
def test_calibrate_camera_rational_model_on_left_views_goes_below_opencvs_answer():
    points, pixels = _chessboard_views("left")
    rms, params, _, poses = _opencv_with_poses(points, pixels, (640, 480), num_distortion=8)
    opencv_model = PinholeModel(params)
    assert float(opencv_model.max_normalized_radius) < 0.3
    # The same objective: camgeo's projection at OpenCV's intrinsics and poses (to
    # 1e-8 px: beside the near-pole the map magnifies rounding by 1e4).
    rays = np.concatenate([poses[i].apply(p) for i, p in enumerate(points)])
    ours = _project_unbounded(opencv_model, params, rays)[0]
    assert np.allclose(ours, _opencv_pixels(params, poses, points), rtol=0, atol=1e-8)
    residuals = ours - np.concatenate(pixels)
    assert abs(np.sqrt(np.mean(np.sum(residuals**2, axis=-1))) - rms) < 1e-9
    # Started from OpenCV's intrinsics (poses from their rays), camgeo goes below it.
    result = calibrate_camera(points, pixels, (640, 480), guess=opencv_model, max_iterations=300)
    assert result.rms_px < rms - 1e-4


@pytest.mark.data("opencv-chessboard-stereo")
def test_calibrate_camera_rational_model_reaches_opencv_rms_on_left_views():
    points, pixels = _chessboard_views("left")
    rms, params, _, poses = _opencv_with_poses(points, pixels, (640, 480), num_distortion=8)
    tight = dict(function_tolerance=1e-15, gradient_tolerance=1e-15, parameter_tolerance=1e-15)
    result = calibrate_camera(
        points, pixels, (640, 480), num_distortion=8, max_iterations=2000, **tight
    )
    assert result.rms_px <= rms + 1e-9
    # The projection maps over the region the boards cover, where each calibration puts
    # the corners (with its own poses: the poses and intrinsics trade off along the
    # valley): 0.02 to 0.07 px RMS apart, a median under 0.02 px, the most (0.4 px) at
    # the corners the pole sits on; the farther camgeo goes below OpenCV, the more.
    ours = np.concatenate(pixels) + np.concatenate(result.residuals)
    placed = np.linalg.norm(ours - _opencv_pixels(params, poses, points), axis=-1)
    assert np.sqrt(np.mean(placed**2)) < 0.1 and np.median(placed) < 0.03
    # And it says that the lens folds and the rational factor nearly has a pole there.
    assert any("folds over inside the corners" in warning for warning in result.warnings)
    assert any("denominator" in warning and "0.288" in warning for warning in result.warnings)

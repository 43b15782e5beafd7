"""Zhang's closed form and the fisheye start: exact, bounded with noise, degenerate cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from camgeo.calibration import Chessboard, initialize_fisheye, initialize_pinhole
from camgeo.calibration.init import _points_cam, _radial_pinhole
from camgeo.camera import Camera, PinholeModel
from camgeo.lie import Pose, so3
from camgeo.testing import assert_pose_close
from camgeo.testing.calibration_views import default_fisheye, make_calibration_views
from camgeo.testing.data import data_path

TRUTH = (800.0, 810.0, 612.3, 371.8)


def _camera(skew=None, distortion=()):
    model = PinholeModel.from_intrinsics(*TRUTH, distortion, skew=skew)
    return Camera(model, image_size=(1280, 720))


def _relative(actual, expected):
    return np.abs(np.asarray(actual) - expected) / np.abs(expected)


def test_initialize_pinhole_is_exact_on_clean_views(rng):
    views = make_calibration_views(rng, num_views=5, camera=_camera())
    start = initialize_pinhole(views.points_target, views.pixels, views.image_size, num_radial=0)
    assert start.success and start.reason == "" and start.method == "zhang (zero skew)"
    assert np.all(_relative(start.camera.model.params[:4], TRUTH) < 1e-8)
    assert start.camera.image_size == (1280, 720)
    assert start.cams_from_target.frames == ("cam", "target")
    assert_pose_close(
        start.cams_from_target, views.cams_from_target, rot_atol_rad=1e-8, trans_atol=1e-8
    )
    assert start.rms_px < 1e-8 and start.rms_per_view_px.shape == (5,)
    # The homographies are img_from_target: they map the board onto its pixels.
    h = start.homographies[2]
    mapped = np.c_[views.points_target[2][:, :2], np.ones(54)] @ h.T
    assert np.allclose(mapped[:, :2] / mapped[:, 2:], views.pixels[2], atol=1e-8)


def test_initialize_pinhole_options_are_exact_too(rng):
    skewed = make_calibration_views(rng, num_views=4, camera=_camera(skew=2.5))
    start = initialize_pinhole(
        skewed.points_target, skewed.pixels, skewed.image_size, zero_skew=False, num_radial=0
    )
    assert start.camera.model.has_skew
    assert np.all(_relative(start.camera.model.params[:5], (*TRUTH, 2.5)) < 1e-8)

    views = make_calibration_views(rng, num_views=3, camera=_camera())
    aspect = initialize_pinhole(
        views.points_target, views.pixels, views.image_size, aspect_ratio=810 / 800, num_radial=0
    )
    assert np.all(_relative(aspect.camera.model.params[:4], TRUTH) < 1e-8)
    assert "fy / fx" in aspect.method
    # A known principal point: one tilted view is enough.
    one = initialize_pinhole(
        views.points_target[:1],
        views.pixels[:1],
        views.image_size,
        principal_point=TRUTH[2:],
        num_radial=0,
    )
    assert one.success and np.all(_relative(one.camera.model.params[:4], TRUTH) < 1e-8)


def test_initialize_pinhole_with_noise_is_within_statistical_bounds():
    # 0.2 px of noise on 12 views of 54 corners: over seeds the closed form has a
    # spread of about 0.7 px in the focal lengths and 0.4 px in the principal point.
    errors = []
    for seed in range(10):
        views = make_calibration_views(seed, num_views=12, camera=_camera(), noise_px=0.2)
        start = initialize_pinhole(
            views.points_target, views.pixels, views.image_size, num_radial=0
        )
        errors.append(np.asarray(start.camera.model.params[:4]) - TRUTH)
        angles = start.cams_from_target.rotation_angle_to(views.cams_from_target)
        assert np.max(angles) < np.radians(0.3)
    errors = np.array(errors)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    assert np.all(rms[:2] < 1.5) and np.all(rms[2:] < 1.0)
    assert np.all(np.abs(errors.mean(axis=0)) < 0.8)


def test_radial_estimate_is_exact_with_the_true_camera_and_poses(rng):
    camera = _camera(distortion=(-0.2, 0.05, 0.0, 0.0, 0.0))
    views = make_calibration_views(rng, num_views=6, camera=camera)
    K = np.asarray(camera.model.K)
    points_cam = _points_cam(views.cams_from_target, views.points_target)
    assert np.allclose(_radial_pinhole(K, points_cam, views.pixels, 2), [-0.2, 0.05], atol=1e-10)
    # On real (biased) homographies the linear estimate still lowers the error.
    with_k = initialize_pinhole(views.points_target, views.pixels, views.image_size)
    without = initialize_pinhole(views.points_target, views.pixels, views.image_size, num_radial=0)
    assert with_k.rms_px < without.rms_px


@pytest.mark.data("opencv-chessboard-stereo")
def test_initialize_pinhole_on_real_chessboards_starts_near_opencv():
    import cv2

    stored = json.loads(data_path("opencv-chessboard-stereo", "corners.json").read_text())
    points = np.array(stored["board"]["object_points"])
    for side in ("left", "right"):
        names = sorted(name for name in stored["corners"] if name.startswith(side))
        pixels = [np.array(stored["corners"][name]) for name in names]
        _, K, _, _, _ = cv2.calibrateCamera(
            [points.reshape(-1, 1, 3)] * len(pixels),
            [p.reshape(-1, 1, 2) for p in pixels],
            (640, 480),
            None,
            None,
        )
        opencv = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        for principal_point in (None, (319.5, 239.5)):
            start = initialize_pinhole(
                [points] * len(pixels), pixels, (640, 480), principal_point=principal_point
            )
            assert start.success
            params = np.asarray(start.camera.model.params)
            # Distortion (k1 = -0.27) biases the homographies: focal lengths within 3 %,
            # the principal point within 100 px (Zhang's) or the image centre's offset.
            assert np.all(_relative(params[:2], opencv[:2]) < 0.03)
            assert np.all(np.abs(params[2:4] - opencv[2:4]) < 100)
            assert start.rms_px < 5.0


def test_initialize_fisheye_finds_the_focal_length_without_a_guess():
    for seed in range(4):
        views = make_calibration_views(
            seed,
            num_views=10,
            camera=default_fisheye(),
            noise_px=0.2,
            coverage=(0.3, 0.8),
            max_tilt_deg=50,
        )
        start = initialize_fisheye(views.points_target, views.pixels, views.image_size)
        assert start.success and start.method == "equidistant focal-length search"
        fx = float(start.camera.model.params[0])
        assert abs(fx / 480.0 - 1) < 0.05
        assert start.rms_px < 5.0
        angles = start.cams_from_target.rotation_angle_to(views.cams_from_target)
        assert np.max(angles) < np.radians(3.0)


# Degenerate views: results that say so --------------------------------------------------


def _flat_views(rng, rotations, camera=None):
    camera = _camera() if camera is None else camera
    board = Chessboard((9, 6), 0.04)
    points = board.points_target
    centre = points.mean(axis=0)
    poses = Pose(
        np.stack(rotations),
        np.stack([np.array([0.0, 0.0, 0.8]) - r @ centre for r in rotations]),
        frames=("cam", "target"),
    )
    pixels = [
        np.asarray(camera.model.project(poses[i].apply(points))[0]) for i in range(len(rotations))
    ]
    return [points] * len(rotations), pixels


def test_initialize_pinhole_fronto_parallel_views_fail_with_a_reason(rng):
    rotations = [so3.exp(np.array([0.0, 0.0, angle])) for angle in (0.0, 0.7, 2.0, -1.0)]
    points, pixels = _flat_views(rng, rotations)
    for options in ({}, {"principal_point": TRUTH[2:]}):
        start = initialize_pinhole(points, pixels, (1280, 720), num_radial=0, **options)
        assert not start.success and start.camera is None and start.cams_from_target is None
        assert (
            "do not determine the intrinsics" in start.reason or "positive definite" in start.reason
        )
        assert np.isnan(start.rms_px)


def test_initialize_pinhole_identical_views_fail_with_a_reason(rng):
    tilted = so3.exp(np.array([0.5, 0.3, 0.1]))
    points, pixels = _flat_views(rng, [tilted] * 4)
    start = initialize_pinhole(points, pixels, (1280, 720))
    assert not start.success and "do not determine the intrinsics" in start.reason
    # With the principal point known, one view (or four copies of it) is enough.
    known = initialize_pinhole(points, pixels, (1280, 720), principal_point=TRUTH[2:], num_radial=0)
    assert known.success and np.all(_relative(known.camera.model.params[:2], TRUTH[:2]) < 1e-8)


def test_initialize_pinhole_collinear_points_and_too_few_views(rng):
    views = make_calibration_views(rng, num_views=3, camera=_camera())
    points = list(views.points_target)
    pixels = list(views.pixels)
    points[1], pixels[1] = points[1][:9], pixels[1][:9]  # one row of corners: a line
    start = initialize_pinhole(points, pixels, views.image_size)
    assert not start.success and "view(s) 1" in start.reason and "collinear" in start.reason
    fisheye = initialize_fisheye(points, pixels, views.image_size)
    assert not fisheye.success and "view(s) 1" in fisheye.reason
    one = initialize_pinhole(views.points_target[:1], views.pixels[:1], views.image_size)
    assert not one.success and "at least 2 views" in one.reason
    skew = initialize_pinhole(
        views.points_target[:2], views.pixels[:2], views.image_size, zero_skew=False
    )
    assert not skew.success and "at least 3 views" in skew.reason


# Broken contracts raise ------------------------------------------------------------------


def test_initialize_rejects_bad_input(rng):
    views = make_calibration_views(rng, num_views=3, camera=_camera())
    points, pixels, size = views.points_target, views.pixels, views.image_size
    with pytest.raises(ValueError, match="pixels has 2 views but points_target has 3"):
        initialize_pinhole(points, pixels[:2], size)
    with pytest.raises(ValueError, match=r"pixels\[1\] has N=53 but points_target\[1\] has N=54"):
        initialize_pinhole(points, [pixels[0], pixels[1][:53], pixels[2]], size)
    bad = [p.copy() for p in pixels]
    bad[2][5, 0] = np.nan
    with pytest.raises(ValueError, match=r"pixels\[2\] must be finite"):
        initialize_fisheye(points, bad, size)
    with pytest.raises(ValueError, match=r"points_target\[0\] must have N >= 4; got N=3"):
        initialize_pinhole([points[0][:3]], [pixels[0][:3]], size)
    lifted = [p.copy() for p in points]
    lifted[1][:, 2] = 0.1
    with pytest.raises(
        ValueError, match=r"points_target\[1\] must lie in the target's plane z = 0"
    ):
        initialize_pinhole(lifted, pixels, size)
    with pytest.raises(ValueError, match=r"points_target\[0\] must have shape \(N, 3\)"):
        initialize_pinhole([p[:, :2] for p in points], pixels, size)
    with pytest.raises(TypeError, match="image_size must be two integers"):
        initialize_pinhole(points, pixels, (1280.0, 720))
    with pytest.raises(ValueError, match="image_size must be given"):
        initialize_pinhole(points, pixels, None)
    with pytest.raises(ValueError, match="aspect_ratio needs zero_skew=True"):
        initialize_pinhole(points, pixels, size, zero_skew=False, aspect_ratio=1.0)
    with pytest.raises(ValueError, match="num_radial must be in 0..3"):
        initialize_pinhole(points, pixels, size, num_radial=4)
    with pytest.raises(ValueError, match="principal_point must be two finite numbers"):
        initialize_pinhole(points, pixels, size, principal_point=(1.0, np.nan))
    with pytest.raises(ValueError, match="aspect_ratio must be > 0"):
        initialize_fisheye(points, pixels, size, aspect_ratio=-1.0)
    # Arrays of stacked views work as lists do.
    stacked = initialize_pinhole(np.stack(points), np.stack(pixels), size, num_radial=0)
    assert stacked.success and np.all(_relative(stacked.camera.model.params[:4], TRUTH) < 1e-8)

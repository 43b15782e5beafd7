"""calibrate_stereo and stereo_rectify on synthetic stereo views whose truth is known."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.calibration.stereo import _problem, calibrate_stereo, stereo_rectify
from camgeo.camera import Camera, PinholeModel
from camgeo.imaging.undistort import undistortion_maps
from camgeo.lie import Pose
from camgeo.optim import check_jacobians
from camgeo.testing.calibration_views import default_pinhole, make_calibration_views

# 99.9 % quantile of chi-square with 6 degrees of freedom.
CHI2_6_999 = 22.458

TRUTH = Pose.exp([-0.12, 0.004, 0.01, 0.01, -0.03, 0.005], frames=("cam2", "cam1"))


def _second_camera():
    # A larger image than the first camera's, so that the corners of views made for the
    # first (up to 250 px off the second's side: it looks from 0.12 m aside) lie in its image.
    model = PinholeModel.from_intrinsics(780.0, 785.0, 880.0, 415.0, (-0.2, 0.05, -1e-3, 2e-4, 0.0))
    return Camera(model, image_size=(1780, 820))


def _stereo_views(rng, noise_px=0.0, num_views=8):
    views = make_calibration_views(rng, num_views=num_views, noise_px=noise_px)
    camera2 = _second_camera()
    pixels2 = []
    for points, pose in zip(views.points_target, views.cams_from_target, strict=True):
        pixels, valid = camera2.model.project(
            (TRUTH @ pose.with_frames(("cam1", "t"))).apply(points)
        )
        assert np.all(np.asarray(valid))
        pixels2.append(np.asarray(pixels) + noise_px * rng.standard_normal((len(points), 2)))
    return views, camera2, pixels2


def test_noise_free_recovers_truth(rng):
    views, camera2, pixels2 = _stereo_views(rng)
    result = calibrate_stereo(views.points_target, views.pixels, pixels2, views.camera, camera2)
    assert result.success, result.reason
    assert result.cam2_from_cam1.frames == ("cam2", "cam1")
    assert float(result.cam2_from_cam1.rotation_angle_to(TRUTH)) <= 1e-9
    assert float(result.cam2_from_cam1.translation_distance_to(TRUTH)) <= 1e-9
    assert result.cams1_from_target.shape == (len(views.pixels),)
    assert result.cams1_from_target.allclose(
        views.cams_from_target.with_frames(("cam1", "target")), rot_atol_rad=1e-9, trans_atol=1e-9
    )
    assert result.rms_px <= 1e-9 and result.rms1_px <= 1e-9 and result.rms2_px <= 1e-9
    assert result.camera1 is views.camera and result.camera2 is camera2


def test_noisy_within_statistical_bounds(rng):
    noise = 0.3
    views, camera2, pixels2 = _stereo_views(rng, noise_px=noise, num_views=10)
    result = calibrate_stereo(views.points_target, views.pixels, pixels2, views.camera, camera2)
    assert result.success, result.reason
    # The RMS of the fit is the noise level (per coordinate noise * sqrt(2)) less the fit's dof.
    assert abs(result.rms_px / (noise * np.sqrt(2.0)) - 1.0) < 0.1
    assert result.rms1_px > 0 and result.rms2_px > 0
    # The error in the tangent of the left update, against the covariance.
    error = np.asarray((result.cam2_from_cam1 @ TRUTH.inverse()).log())
    covariance = result.covariance
    assert np.allclose(covariance, covariance.T)
    mahalanobis = float(error @ np.linalg.solve(covariance, error))
    assert mahalanobis <= CHI2_6_999
    # The covariance is not vacuous: a few standard deviations, no more.
    assert np.all(np.abs(error) <= 5 * np.sqrt(np.diag(covariance)))
    assert np.all(np.sqrt(np.diag(covariance)) < 0.01)


def test_refine_intrinsics_recovers_truth(rng):
    views, camera2, pixels2 = _stereo_views(rng)
    params1 = np.asarray(views.camera.model.params) * (1 + 0.002 * rng.standard_normal(9))
    params2 = np.asarray(camera2.model.params) * (1 + 0.002 * rng.standard_normal(9))
    start1 = Camera(views.camera.model.with_params(params1), image_size=views.image_size)
    start2 = Camera(camera2.model.with_params(params2), image_size=camera2.image_size)
    fixed = calibrate_stereo(views.points_target, views.pixels, pixels2, start1, start2)
    assert fixed.rms_px > 1e-3  # wrong intrinsics held fixed leave residuals
    result = calibrate_stereo(
        views.points_target, views.pixels, pixels2, start1, start2, refine_intrinsics=True
    )
    assert result.success, result.reason
    assert result.rms_px <= 1e-8
    assert float(result.cam2_from_cam1.rotation_angle_to(TRUTH)) <= 1e-8
    assert float(result.cam2_from_cam1.translation_distance_to(TRUTH)) <= 1e-8
    np.testing.assert_allclose(
        result.camera1.model.params, views.camera.model.params, rtol=1e-7, atol=1e-9
    )
    np.testing.assert_allclose(
        result.camera2.model.params, camera2.model.params, rtol=1e-7, atol=1e-9
    )


def test_analytic_jacobians(rng):
    views, camera2, pixels2 = _stereo_views(rng, noise_px=0.5, num_views=3)
    start = Pose.exp(0.01 * rng.standard_normal(6)) @ TRUTH
    poses = Pose.exp(0.01 * rng.standard_normal((3, 6))) @ views.cams_from_target
    problem = _problem(
        [np.asarray(p) for p in views.points_target],
        views.pixels,
        pixels2,
        views.camera.model,
        camera2.model,
        start.with_frames(("cam2", "cam1")),
        poses.with_frames(("cam1", "target")),
        True,
    )
    assert check_jacobians(problem).ok


def test_rectification_aligns_rows(rng):
    views, camera2, pixels2 = _stereo_views(rng)
    rect = stereo_rectify(views.camera, camera2, TRUTH, alpha=0.5)
    for r in (rect.rect1_from_cam1, rect.rect2_from_cam2):
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
    k1, k2 = np.asarray(rect.new_camera1.model.K), np.asarray(rect.new_camera2.model.K)
    np.testing.assert_array_equal(k1, k2)
    assert k1[0, 0] == k1[1, 1]
    baseline = np.linalg.norm(np.asarray(TRUTH.translation))
    np.testing.assert_allclose(rect.rect2_from_rect1.translation, [-baseline, 0, 0], atol=1e-12)
    # rect2 p2 = rect1 p1 + (b, 0, 0): the rectified frames differ by the baseline along x only.
    points = np.random.default_rng(1).uniform([-1, -1, 2], [1, 1, 5], (50, 3))
    rect1 = points @ rect.rect1_from_cam1.T
    rect2 = TRUTH.apply(points) @ rect.rect2_from_cam2.T
    np.testing.assert_allclose(
        rect2 - rect1, np.broadcast_to([-baseline, 0, 0], (50, 3)), atol=1e-12
    )
    # The corners' rows, through undistort -> rotate -> new camera, agree.
    for pixels1, view_pixels2 in zip(views.pixels, pixels2, strict=True):
        rows = []
        for camera, rect_from_cam, new, pixels in (
            (views.camera, rect.rect1_from_cam1, rect.new_camera1, pixels1),
            (camera2, rect.rect2_from_cam2, rect.new_camera2, view_pixels2),
        ):
            rays, _ = camera.model.unproject(pixels)
            rows.append(np.asarray(new.model.project(np.asarray(rays) @ rect_from_cam.T)[0])[:, 1])
        assert np.max(np.abs(rows[0] - rows[1])) <= 1e-6


def test_rectify_alpha_scales(rng):
    camera1, camera2 = default_pinhole(), _second_camera()
    f0 = stereo_rectify(camera1, camera2, TRUTH, alpha=0.0).new_camera1.model.params[0]
    f1 = stereo_rectify(camera1, camera2, TRUTH, alpha=1.0).new_camera1.model.params[0]
    assert f1 < f0  # keeping every source pixel zooms out
    with pytest.raises(ValueError, match="alpha"):
        stereo_rectify(camera1, camera2, TRUTH, alpha=1.5)
    with pytest.raises(ValueError, match="cam2_from_cam1"):
        stereo_rectify(camera1, camera2, Pose.identity())
    with pytest.raises(TypeError, match="camera2"):
        stereo_rectify(camera1, "camera", TRUTH)


def test_bad_input_raises(rng):
    views, camera2, pixels2 = _stereo_views(rng, num_views=3)
    points, pixels1 = views.points_target, views.pixels
    with pytest.raises(ValueError, match="pixels2 has 2 views"):
        calibrate_stereo(points, pixels1, pixels2[:2], views.camera, camera2)
    with pytest.raises(ValueError, match="pixels1 has 2 views"):
        calibrate_stereo(points, pixels1[:2], pixels2, views.camera, camera2)
    bad = [p.copy() for p in pixels2]
    bad[1][3, 0] = np.nan
    with pytest.raises(ValueError, match=r"pixels2\[1\]"):
        calibrate_stereo(points, pixels1, bad, views.camera, camera2)
    bad = [p.copy() for p in pixels1]
    bad[2][0, 1] = np.nan
    with pytest.raises(ValueError, match=r"pixels1\[2\]"):
        calibrate_stereo(points, bad, pixels2, views.camera, camera2)
    with pytest.raises(ValueError, match=r"pixels2\[0\]"):
        calibrate_stereo(points, pixels1, [pixels2[0][:-1]] + pixels2[1:], views.camera, camera2)
    with pytest.raises(TypeError, match="camera1"):
        calibrate_stereo(points, pixels1, pixels2, views.camera.model, camera2)


def test_degenerate_data_fails_with_reason(rng):
    views, camera2, pixels2 = _stereo_views(rng, num_views=3)
    # All target points on one line: no view determines its pose.
    collinear = [p * np.array([1.0, 0.0, 0.0]) for p in views.points_target]
    result = calibrate_stereo(collinear, views.pixels, pixels2, views.camera, camera2)
    assert not result.success
    assert result.reason


def test_rectification_maps_through_undistortion_maps():
    camera1, camera2 = default_pinhole(), _second_camera()
    rect = stereo_rectify(camera1, camera2, TRUTH, alpha=0.0)
    for camera, cam_from_rect, new in (
        (camera1, rect.cam1_from_rect1, rect.new_camera1),
        (camera2, rect.cam2_from_rect2, rect.new_camera2),
    ):
        maps = undistortion_maps(camera, new, src_cam_from_new_cam=cam_from_rect)
        # alpha = 0: every rectified pixel sees its source image.
        assert np.all(np.asarray(maps.in_image)[5:-5, 5:-5])
        # A rectified pixel's source pixel rectifies back to it.
        ys, xs = np.mgrid[0:720:97, 0:1280:131]
        source = np.stack([maps.map_x[ys, xs], maps.map_y[ys, xs]], -1).reshape(-1, 2)
        rays, _ = camera.model.unproject(source.astype(np.float64))
        back = np.asarray(new.model.project(np.asarray(rays) @ cam_from_rect)[0])
        expected = np.stack([xs, ys], -1).reshape(-1, 2)
        np.testing.assert_allclose(back, expected, atol=1e-3)

"""calibrate_camera: ground truth, uncertainty, models, fixed parameters, warnings, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.calibration import FIX_GROUPS, Chessboard, calibrate_camera
from camgeo.calibration.calibrate import _Corners, _project_unbounded, _rational_pole
from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.lie import Pose, so3
from camgeo.optim import check_jacobians
from camgeo.testing import assert_pose_close
from camgeo.testing.calibration_views import default_pinhole, make_calibration_views
from camgeo.testing.cameras import image_grid, random_fisheye_model, random_pinhole_model


def _views(seed, **options):
    return make_calibration_views(seed, **options)


def _calibrate(views, **options):
    return calibrate_camera(views.points_target, views.pixels, views.image_size, **options)


def test_calibrate_camera_recovers_the_truth_without_noise():
    views = _views(1, num_views=8)
    result = _calibrate(views)
    assert result.success and result.reason == "" and result.warnings == ()
    truth = np.asarray(views.model.params)
    params = np.asarray(result.camera.model.params)
    assert np.all(np.abs(params[:4] - truth[:4]) < 1e-8 * truth[:4])
    assert np.all(np.abs(params[4:] - truth[4:]) < 1e-9)
    assert result.camera.image_size == views.image_size
    assert_pose_close(
        result.cams_from_target, views.cams_from_target, rot_atol_rad=1e-9, trans_atol=1e-9
    )
    assert result.rms_px < 1e-8 and np.all(result.rms_per_view_px < 1e-8)
    assert result.param_names == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    assert result.initial.success and result.optimization.success
    assert repr(result).startswith("CalibrationResult(success") and result.num_views == 8


def test_calibrate_camera_result_parts_agree(rng):
    views = _views(rng, num_views=6, noise_px=0.3)
    result = _calibrate(views)
    assert len(result.residuals) == 6 and result.residuals[2].shape == (54, 2)
    # The residuals are projected minus observed pixels, and the RMS is theirs.
    projected, _ = result.camera.model.project(
        result.cams_from_target[2].apply(views.points_target[2])
    )
    assert np.allclose(result.residuals[2], projected - views.pixels[2], atol=1e-9)
    squared = np.concatenate([np.sum(r**2, axis=1) for r in result.residuals])
    assert result.rms_px == pytest.approx(np.sqrt(squared.mean()), rel=1e-12)
    assert result.rms_per_view_px[2] == pytest.approx(
        np.sqrt(np.mean(np.sum(result.residuals[2] ** 2, 1)))
    )
    assert result.covariance.shape == (9, 9) and np.allclose(result.covariance, result.covariance.T)
    assert np.allclose(np.sqrt(np.diag(result.covariance)), result.std)
    assert set(result.std_by_name) == set(result.param_names)
    assert 0.2 < result.rms_px < 0.5 and result.fixed == ()


def test_calibrate_camera_standard_deviations_match_the_spread_of_estimates():
    # Over seeds, (estimate - truth) / std must look like a unit normal.
    truth = np.asarray(default_pinhole().model.params)
    scores = []
    for seed in range(12):
        views = _views(100 + seed, num_views=10, noise_px=0.3)
        result = _calibrate(views)
        assert result.success
        scores.append((np.asarray(result.camera.model.params) - truth) / result.std)
    rms = np.sqrt(np.mean(np.square(scores), axis=0))
    assert np.all(rms > 0.4) and np.all(rms < 1.8), rms


@pytest.mark.parametrize("num_distortion", [0, 4, 8, 12, 14])
def test_calibrate_camera_fits_every_pinhole_coefficient_count(num_distortion):
    model, size = random_pinhole_model(num_distortion, num_distortion)
    views = _views(num_distortion, num_views=12, camera=Camera(model, image_size=size))
    result = _calibrate(views, num_distortion=num_distortion, max_iterations=300)
    assert result.camera.model.num_distortion == num_distortion
    assert result.rms_px < 1e-6
    # The projection map over the region the boards cover (not the coefficients,
    # which the rational terms determine poorly) is the truth's.
    corners = np.concatenate(views.pixels)
    rays, _ = model.unproject(corners)
    projected, valid = result.camera.model.project(rays)
    assert valid.all() and np.abs(projected - corners).max() < 1e-5


def test_calibrate_camera_kannala_brandt_exact_and_robust_without_a_guess():
    model, size = random_fisheye_model(3)
    views = _views(3, num_views=10, camera=Camera(model, image_size=size), coverage=(0.3, 0.8))
    exact = _calibrate(views, model="kannala_brandt")
    assert exact.success and isinstance(exact.camera.model, KannalaBrandtModel)
    assert np.allclose(exact.camera.model.params, model.params, rtol=1e-8, atol=1e-9)
    # Wide-angle boards on ten lenses: every seed converges from no guess, to the noise level.
    for seed in range(10):
        lens, size = random_fisheye_model(seed)
        views = _views(
            seed,
            num_views=12,
            camera=Camera(lens, image_size=size),
            noise_px=0.2,
            coverage=(0.3, 0.9),
            max_tilt_deg=55,
        )
        result = _calibrate(views, model="kannala_brandt")
        assert result.success, (seed, result.reason)
        assert result.rms_px <= 0.4
        assert abs(float(result.camera.model.params[0] / lens.params[0]) - 1) < 0.01


def test_calibrate_camera_holds_fixed_parameters():
    views = _views(2, num_views=8, noise_px=0.2)
    width, height = views.image_size
    centre = ((width - 1) / 2, (height - 1) / 2)
    fixed = _calibrate(views, fix=["principal_point", "tangential", "k3"])
    params = dict(zip(fixed.param_names, np.asarray(fixed.camera.model.params), strict=True))
    assert (params["cx"], params["cy"]) == centre
    assert params["p1"] == params["p2"] == params["k3"] == 0.0
    assert set(fixed.fixed) == {"cx", "cy", "p1", "p2", "k3"}
    std = fixed.std_by_name
    assert std["cx"] == std["p1"] == std["k3"] == 0.0 and std["fx"] > 0
    square = _calibrate(views, fix="aspect_ratio")
    fx, fy = np.asarray(square.camera.model.params[:2])
    assert fx == fy and "aspect_ratio" in square.fixed
    assert square.std[0] == pytest.approx(square.std[1])
    # From a guess, fixed values are the guess's, and so is the aspect ratio.
    guess = PinholeModel.from_intrinsics(790.0, 820.0, 630.0, 350.0, (0.0, 0.0, 0.0, 0.0, 0.0))
    held = _calibrate(views, guess=guess, fix=["cx", "aspect_ratio"])
    values = np.asarray(held.camera.model.params)
    assert values[2] == 630.0 and values[0] / values[1] == pytest.approx(790.0 / 820.0, rel=1e-15)
    with pytest.raises(ValueError, match="whose value needs a guess"):
        _calibrate(views, fix=["fx"])
    assert set(FIX_GROUPS["principal_point"]) == {"cx", "cy"}


def test_calibrate_camera_from_a_guess_and_with_skew():
    camera = Camera(
        PinholeModel.from_intrinsics(800.0, 805.0, 630.0, 365.0, (-0.1, 0.02, 0, 0, 0), skew=1.5),
        image_size=(1280, 720),
    )
    views = _views(4, num_views=10, camera=camera)
    skewed = _calibrate(views, skew=True)
    assert skewed.camera.model.has_skew
    assert np.allclose(skewed.camera.model.params, camera.model.params, rtol=1e-8, atol=1e-9)
    start = PinholeModel(
        np.asarray(camera.model.params) * [1.05, 0.95, 1.02, 0.98, 0, 1, 1, 1, 1, 1], skew=True
    )
    from_guess = _calibrate(views, guess=start)
    assert from_guess.initial is None and from_guess.camera.model.has_skew
    assert np.allclose(from_guess.camera.model.params, camera.model.params, rtol=1e-8, atol=1e-9)


def test_calibrate_camera_robust_loss_resists_misdetected_corners():
    views = _views(5, num_views=10, noise_px=0.2)
    pixels = [p.copy() for p in views.pixels]
    pixels[3][:6] += 25.0  # six corners of one view misdetected
    plain = calibrate_camera(views.points_target, pixels, views.image_size)
    robust = calibrate_camera(
        views.points_target, pixels, views.image_size, loss="huber", loss_scale=1.0
    )
    truth = np.asarray(views.model.params)
    error_plain = np.abs(np.asarray(plain.camera.model.params)[:4] - truth[:4]).max()
    error_robust = np.abs(np.asarray(robust.camera.model.params)[:4] - truth[:4]).max()
    assert error_robust < 0.3 * error_plain and error_robust < 2.0
    assert any("outlier views: 3 " in w for w in plain.warnings)
    assert np.all(np.linalg.norm(robust.residuals[3][:6], axis=1) > 15.0)


def test_calibrate_camera_warns_about_weak_data():
    flat = _views(6, num_views=8, noise_px=0.2, max_tilt_deg=6.0)
    result = _calibrate(flat)
    assert any("nearly fronto-parallel" in w for w in result.warnings)
    assert any("poorly determined" in w for w in result.warnings)
    # Boards only in the top-left part of the image.
    views = _views(7, num_views=60, noise_px=0.2, coverage=(0.2, 0.25))
    keep = [
        i for i, p in enumerate(views.pixels) if p.max(axis=0)[0] < 640 and p.max(axis=0)[1] < 400
    ]
    assert len(keep) >= 4
    corner = calibrate_camera(
        [views.points_target[i] for i in keep], [views.pixels[i] for i in keep], views.image_size
    )
    assert any("cover" in w and "% of the image" in w for w in corner.warnings)


# Degenerate data: results that say so -------------------------------------------------


def _copies_of_one_view(num_views=4):
    camera = Camera(
        PinholeModel.from_intrinsics(800.0, 810.0, 640.0, 360.0), image_size=(1280, 720)
    )
    points = Chessboard((9, 6), 0.04).points_target
    pose = Pose(so3.exp(np.array([0.4, 0.3, 0.1])), np.array([-0.15, -0.1, 0.6]))
    pixels = np.asarray(camera.model.project(pose.apply(points))[0])
    return [points] * num_views, [pixels] * num_views


def test_calibrate_camera_degenerate_views_give_a_reason():
    points, pixels = _copies_of_one_view()
    identical = calibrate_camera(points, pixels, (1280, 720))
    assert not identical.success and "do not determine the parameters" in identical.reason
    flat_rotations = [so3.exp(np.array([0.0, 0.0, a])) for a in (0.0, 0.5, 1.5, -1.0)]
    board = Chessboard((9, 6), 0.04).points_target
    model = PinholeModel.from_intrinsics(800.0, 810.0, 640.0, 360.0)
    centred = board - [0.16, 0.1, 0.0]  # turned about its centre, the board stays in the image
    flat = [np.asarray(model.project(centred @ r.T + [0.0, 0.0, 0.7])[0]) for r in flat_rotations]
    fronto = calibrate_camera([board] * 4, flat, (1280, 720))
    assert not fronto.success and "do not determine the parameters" in fronto.reason
    assert not fronto.initial.success and repr(fronto).startswith("CalibrationResult(failure: ")
    assert any("the closed form failed" in w for w in fronto.warnings)
    views = _views(8, num_views=3)
    line = [views.points_target[0][:9]] + views.points_target[1:]
    line_pixels = [views.pixels[0][:9]] + views.pixels[1:]
    collinear = calibrate_camera(line, line_pixels, views.image_size)
    assert not collinear.success and "collinear" in collinear.reason
    few = calibrate_camera([board[:4]] * 2, [views.pixels[0][:4]] * 2, views.image_size)
    assert not few.success and "equations for" in few.reason


def _miscounted_board_views():
    """A 9x6 board's corners given as an 8x6 board's: the first 48 corners, labelled 8 a row."""
    views = make_calibration_views(0, num_views=10, target=Chessboard((9, 6), 0.025), noise_px=0.2)
    wrong = Chessboard((8, 6), 0.025).points_target
    return [wrong] * 10, [pixels[:48] for pixels in views.pixels], views.image_size


def test_corners_that_fit_no_camera_are_a_failure_with_the_reason():
    """Issue 14: a wrong board size ended in 'stopped: maximum iterations' (or, here, a
    'success' with an RMS error of 257 px)."""
    points, pixels, size = _miscounted_board_views()
    result = calibrate_camera(points, pixels, size)
    assert not result.success and result.rms_px > 10
    assert "the corners found do not fit one camera" in result.reason
    assert "9x6 board given as 8x6" in result.reason


# Broken contracts raise -----------------------------------------------------------------


def test_calibrate_camera_refuses_corners_outside_the_image():
    """Issue 14: image_size (100, 100) with corners out to x = 500 calibrated with cx = 321."""
    from camgeo.calibration import initialize_pinhole

    views = _views(9, num_views=3)
    points, pixels = views.points_target, views.pixels
    assert max(float(p[:, 0].max()) for p in pixels) > 100
    pattern = r"pixels\[0\] must lie in the image of image_size \(100, 100\).*image_size"
    with pytest.raises(ValueError, match=pattern):
        calibrate_camera(points, pixels, (100, 100))
    with pytest.raises(ValueError, match=pattern):
        initialize_pinhole(points, pixels, (100, 100))
    # Corners on the image's border (to half a pixel) are in it.
    width, height = views.image_size
    edge = [p.copy() for p in pixels]
    edge[0][0] = (-0.5, height - 0.5)
    assert calibrate_camera(points, edge, views.image_size).camera is not None


def test_calibrate_camera_rejects_bad_input():
    views = _views(9, num_views=3)
    points, pixels, size = views.points_target, views.pixels, views.image_size
    with pytest.raises(ValueError, match="pixels has 2 views but points_target has 3"):
        calibrate_camera(points, pixels[:2], size)
    with pytest.raises(ValueError, match=r"pixels\[0\] has N=50 but points_target\[0\] has N=54"):
        calibrate_camera(points, [pixels[0][:50]] + pixels[1:], size)
    bad = [p.copy() for p in pixels]
    bad[1][0, 1] = np.inf
    with pytest.raises(ValueError, match=r"pixels\[1\] must be finite"):
        calibrate_camera(points, bad, size)
    with pytest.raises(ValueError, match=r"points_target\[0\] must have N >= 4"):
        calibrate_camera([points[0][:3]], [pixels[0][:3]], size)
    with pytest.raises(ValueError, match="model must be one of"):
        calibrate_camera(points, pixels, size, model="fisheye")
    with pytest.raises(ValueError, match="num_distortion must be one of 0, 4, 5, 8, 12, 14"):
        calibrate_camera(points, pixels, size, num_distortion=6)
    with pytest.raises(ValueError, match="num_distortion must be 4"):
        calibrate_camera(points, pixels, size, model="kannala_brandt", num_distortion=5)
    with pytest.raises(ValueError, match="fix must name some of"):
        calibrate_camera(points, pixels, size, fix=["k9"])
    with pytest.raises(ValueError, match="fix names 'tangential', which this model does not have"):
        calibrate_camera(points, pixels, size, model="kannala_brandt", fix="tangential")
    with pytest.raises(TypeError, match="guess must be a Camera or a CameraModel"):
        calibrate_camera(points, pixels, size, guess=np.eye(3))
    with pytest.raises(ValueError, match="model is 'kannala_brandt' but guess is a 'pinhole'"):
        calibrate_camera(points, pixels, size, model="kannala_brandt", guess=views.model)
    with pytest.raises(ValueError, match="num_distortion is 8 but guess has 5"):
        calibrate_camera(points, pixels, size, num_distortion=8, guess=views.model)
    with pytest.raises(TypeError, match="image_size must be two integers"):
        calibrate_camera(points, pixels, [1280.5, 720])
    with pytest.raises(TypeError, match="skew must be a bool"):
        calibrate_camera(points, pixels, size, skew=1)


def test_unbounded_projection_matches_the_model_where_it_is_valid(rng):
    for num_distortion in (5, 8, 12, 14):
        model, size = random_pinhole_model(rng, num_distortion)
        rays, _ = model.unproject(image_grid(size, 97.0, margin=40.0))
        points = rays * rng.uniform(0.5, 3.0, (len(rays), 1))
        expected = model.project_with_jacobians(points)
        actual = _project_unbounded(model, np.asarray(model.params), points)
        valid = expected[1]
        assert valid.all() and np.array_equal(actual[1], valid)
        for a, b in zip(actual[::2] + actual[3:], expected[::2] + expected[3:], strict=True):
            assert np.allclose(a, b, rtol=1e-13, atol=1e-10)
    # Beyond the fold the formula goes on (where the model's own mask stops).
    folding = PinholeModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, (-0.6, 0.0, 0.0, 0.0, 0.0))
    beyond = np.array([[0.9, 0.0, 1.0]])  # r^2 = 0.81 > 1 / (3 * 0.6)
    assert not folding.project(beyond)[1][0]
    pixels, valid, _, _ = _project_unbounded(folding, np.asarray(folding.params), beyond)
    assert valid[0] and pixels[0, 0] == pytest.approx(320.0 + 500.0 * 0.9 * (1 - 0.6 * 0.81))


@pytest.mark.parametrize(("num_distortion", "aspect"), [(8, None), (5, 1.01)])
def test_corner_residuals_have_the_jacobians_of_their_board_centred_poses(num_distortion, aspect):
    truth = default_pinhole()
    model = PinholeModel.from_intrinsics(
        *np.asarray(truth.model.params)[:4], [-0.2, 0.05, 1e-3, -5e-4, 0.01, 0.02, 0.01, 0.003]
    )
    camera = Camera(
        PinholeModel(np.asarray(model.params)[: 4 + num_distortion]), image_size=truth.image_size
    )
    views = _views(3, num_views=4, camera=camera)
    corners = _Corners(
        PinholeModel, num_distortion, False, views.points_target, views.pixels, aspect
    )
    params = np.asarray(camera.model.params)
    mask = np.zeros(len(params), bool)
    problem = corners.problem(params, mask, views.cams_from_target)
    report = check_jacobians(problem, rtol=1e-6)
    assert report.ok, report
    # The board-centred poses are the views' poses moved to their corners' centroids.
    centred = problem.blocks["cams_from_target"].value
    assert_pose_close(
        corners.uncentred(centred), views.cams_from_target, rot_atol_rad=1e-12, trans_atol=1e-12
    )
    assert np.allclose(
        corners.points_cam(centred),
        np.concatenate(
            [views.cams_from_target[i].apply(p) for i, p in enumerate(views.points_target)]
        ),
    )


def test_rational_pole_warning_names_a_near_pole_inside_the_corners():
    names = PinholeModel.param_names_for(8)
    points = np.array([[0.1, 0.0, 1.0], [0.0, -0.5, 1.0]])  # normalized radii out to 0.5
    # The denominator 1 - 12.5 r^2 vanishes at r^2 = 0.08, r = 0.283.
    params = np.r_[500.0, 500.0, 320.0, 240.0, -12.0, 0.0, 0.0, 0.0, 0.0, -12.5, 0.0, 0.0]
    (warning,) = _rational_pole(params, names, points)
    assert "radius 0.283" in warning and "out to 0.5" in warning
    # Beyond the corners, or a denominator that stays away from zero: no warning.
    assert _rational_pole(params, names, points * [0.5, 0.5, 1.0]) == []
    mild = params.copy()
    mild[-3:] = [0.05, 0.01, 0.002]
    assert _rational_pole(mild, names, points) == []
    assert _rational_pole(params[:9], PinholeModel.param_names_for(5), points) == []


def test_calibrate_camera_takes_torch_and_float32_inputs():
    torch = pytest.importorskip("torch")
    views = _views(10, num_views=5)
    reference = _calibrate(views)
    tensors = calibrate_camera(
        torch.tensor(np.stack(views.points_target)),
        [torch.tensor(p) for p in views.pixels],
        views.image_size,
    )
    assert isinstance(tensors.camera.model.params, np.ndarray)
    assert np.allclose(tensors.camera.model.params, reference.camera.model.params)
    single = calibrate_camera(
        [p.astype(np.float32) for p in views.points_target],
        [p.astype(np.float32) for p in views.pixels],
        views.image_size,
    )
    assert single.camera.model.params.dtype == np.float64 and single.rms_px < 1e-3

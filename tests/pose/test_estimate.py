"""find_camera_pose and refine_camera_pose: the pipeline, its methods and its bad input."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import Pose, create_camera
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, check_jacobians
from camgeo.pose import (
    CameraPoseResult,
    find_camera_pose,
    refine_camera_pose,
    square_corners,
)
from camgeo.pose.refine import _reprojection
from camgeo.testing import data_path, make_scene
from camgeo.testing.cameras import random_pinhole_model

# The bad-input and robustness checks hold on the compiled and the generic path.
pytestmark = pytest.mark.usefixtures("estimator_path")


def _inputs(seed, *, num_points=200, planar=False, noise_px=0.0, outlier_ratio=0.0, camera=None):
    scene = make_scene(
        seed,
        num_points=num_points,
        num_cameras=1,
        planar=planar,
        noise_px=noise_px,
        outlier_ratio=outlier_ratio,
    )
    obs = scene.observations
    camera = camera or create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
    return scene, scene.points_world[obs.point_idx], obs.pixels, camera


@pytest.mark.parametrize(
    ("planar", "method", "expected"),
    [
        (False, "auto", "sqpnp"),
        (True, "auto", "ippe"),
        (False, "epnp", "epnp"),
        (True, "epnp", "epnp"),
        (True, "ippe", "ippe"),
        (False, "dlt", "dlt"),
        (False, "p3p_ransac", "p3p_ransac"),
        (True, "p3p_ransac", "p3p_ransac"),
    ],
)
def test_find_camera_pose_noise_free(planar, method, expected):
    """Noise-free: every method and the refinement recover the pose to 1e-9."""
    scene, points, pixels, camera = _inputs(0, planar=planar)
    truth = scene.cams_from_world[0]
    result = find_camera_pose(points, pixels, camera, method=method, rng=0)
    assert isinstance(result, CameraPoseResult)
    assert result.success, result.reason
    assert result.method == expected
    assert result.cam_from_world.frames == ("cam", "world")
    assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-9
    distance = float(result.cam_from_world.translation_distance_to(truth))
    assert distance < 1e-9 * float(np.linalg.norm(truth.translation))
    assert result.inlier_mask.all() and result.rms_error_px < 1e-6
    assert result.camera.cam_from_world is result.cam_from_world
    assert result.camera.image_size == camera.image_size
    if planar:
        assert len(result.candidates) == 2
        assert result.candidate_errors_px[0] <= result.candidate_errors_px[1]
    else:
        assert result.candidates == ()


def test_find_camera_pose_with_outliers_switches_to_ransac():
    scene, points, pixels, camera = _inputs(1, num_points=400, noise_px=0.5, outlier_ratio=0.5)
    result = find_camera_pose(points, pixels, camera, rng=0)
    assert result.success and result.method == "p3p_ransac"
    assert result.ransac is not None and result.ransac.success
    assert (
        float(np.degrees(result.cam_from_world.rotation_angle_to(scene.cams_from_world[0]))) < 0.2
    )
    assert np.all(result.inlier_mask[~scene.is_outlier])
    assert np.mean(result.inlier_mask[scene.is_outlier]) < 0.02
    assert 0.4 < result.rms_error_px < 1.2  # 0.5 px per axis: about 0.7 px
    assert "p3p_ransac" in repr(result)


def test_find_camera_pose_planar_reports_the_flip():
    """A small, far plane: both candidates are reported with their errors."""
    scene, points, pixels, camera = _inputs(2, num_points=40, planar=True, noise_px=1.0)
    result = find_camera_pose(points, pixels, camera)
    assert result.method == "ippe" and len(result.candidates) == 2
    assert result.cam_from_world is result.candidates[0]
    assert result.candidate_errors_px[0] == pytest.approx(result.rms_error_px)
    assert float(result.candidates[0].rotation_angle_to(result.candidates[1])) > 1e-3
    assert "candidate_errors_px" in repr(result)


def test_find_camera_pose_ippe_square():
    camera = create_camera(fx=800.0, image_size=(1280, 720))
    truth = Pose.from_rvec_tvec([0.4, -0.3, 0.2], [0.05, -0.02, 0.6])
    corners = square_corners(0.1)
    pixels, _ = camera.project(truth.apply(corners))
    result = find_camera_pose(corners, pixels, camera, method="ippe_square", square_length=0.1)
    assert result.success and len(result.candidates) == 2
    assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-9


def test_find_camera_pose_distorted_camera(rng):
    model, size = random_pinhole_model(rng, 8)
    camera = create_camera(model, image_size=size)
    truth = Pose.from_rvec_tvec([0.05, 0.1, -0.02], [0.2, -0.1, 5.0])
    pixels = rng.uniform([50, 50], [size[0] - 50, size[1] - 50], (300, 2))
    rays, _ = model.unproject(pixels)
    points = np.asarray(truth.inverse().apply(np.asarray(rays) * rng.uniform(3.0, 7.0, (300, 1))))
    noisy = pixels + rng.normal(0.0, 0.3, pixels.shape)
    noisy[:60] = rng.uniform([0, 0], size, (60, 2))
    result = find_camera_pose(points, noisy, camera, rng=0)
    assert result.success and result.method == "p3p_ransac"
    assert float(np.degrees(result.cam_from_world.rotation_angle_to(truth))) < 0.05
    assert result.inlier_mask[60:].all()


def test_find_camera_pose_refinement_beats_the_linear_solver():
    errors = {True: [], False: []}
    for seed in range(8):
        scene, points, pixels, camera = _inputs(seed, num_points=60, noise_px=1.0)
        for refine in (True, False):
            result = find_camera_pose(points, pixels, camera, method="dlt", refine=refine)
            errors[refine].append(result.rms_error_px)
            assert np.isnan(result.covariance).all() != refine
    assert np.mean(errors[True]) < np.mean(errors[False])


def test_refine_camera_pose_covariance_is_calibrated():
    """With the true noise, e^T C^-1 e over seeds averages the 6 of a chi-squared."""
    values = []
    for seed in range(40):
        scene, points, pixels, camera = _inputs(seed, num_points=60, noise_px=1.0)
        truth = scene.cams_from_world[0]
        refined = refine_camera_pose(points, pixels, camera, truth, noise_px=1.0)
        assert refined.success
        delta = (refined.cam_from_world @ truth.inverse()).log()  # the left-update tangent
        values.append(float(delta @ np.linalg.solve(refined.covariance, delta)))
    assert 4.0 < np.mean(values) < 8.5


def test_refine_camera_pose_jacobian_against_finite_differences(rng):
    model, size = random_pinhole_model(rng, 5)
    truth = Pose.from_rvec_tvec([0.1, 0.2, -0.1], [0.0, 0.1, 4.0])
    points = rng.uniform(-1.0, 1.0, (30, 3))
    pixels, _ = model.project(truth.apply(points))
    function = _reprojection(points, np.asarray(pixels) + 0.3, model)
    problem = Problem(
        [ParameterBlock("cam_from_world", Pose.exp([0.01, 0.0, 0.02, 0.003, 0.0, 0.01]) @ truth)],
        [ResidualGroup("pixels", function, ["cam_from_world"])],
    )
    assert check_jacobians(problem).ok


def test_refine_camera_pose_robust_loss(rng):
    scene, points, pixels, camera = _inputs(4, num_points=200, noise_px=0.5)
    truth = scene.cams_from_world[0]
    corrupted = pixels.copy()
    corrupted[:20] += rng.uniform(20.0, 40.0, (20, 2))
    linear = refine_camera_pose(points, corrupted, camera, truth)
    robust = refine_camera_pose(points, corrupted, camera, truth, loss="cauchy", loss_scale_px=1.0)
    assert float(robust.cam_from_world.rotation_angle_to(truth)) < 0.3 * float(
        linear.cam_from_world.rotation_angle_to(truth)
    )


def test_refine_camera_pose_too_few_points():
    scene, points, pixels, camera = _inputs(0, num_points=20)
    mask = np.zeros(len(points), dtype=bool)
    mask[:2] = True
    refined = refine_camera_pose(points, pixels, camera, scene.cams_from_world[0], mask=mask)
    assert not refined.success and "3 needed" in refined.reason


def test_find_camera_pose_degenerate_data():
    camera = create_camera(fx=500.0, image_size=(640, 480))
    rng = np.random.default_rng(0)
    collinear = np.outer(rng.uniform(-1.0, 1.0, 20), [1.0, 0.3, 0.1]) + [0.0, 0.0, 5.0]
    pixels, _ = camera.project(collinear)
    result = find_camera_pose(collinear, pixels, camera)
    assert not result.success and "collinear" in result.reason
    assert result.cam_from_world is None and not result.inlier_mask.any()
    coincident = np.tile([0.0, 0.0, 5.0], (10, 1))
    result = find_camera_pose(coincident, np.full((10, 2), 320.0), camera)
    assert not result.success and "coincident" in result.reason
    # Points behind the camera: a pinhole images them through its centre, at (x/z, y/z),
    # where the mirror image of the points (in front) falls.
    scene, points, pixels, camera = _inputs(3, num_points=40)
    truth = scene.cams_from_world[0]
    behind = np.asarray(truth.inverse().apply(-np.asarray(truth.apply(points))))
    for method in ("epnp", "dlt"):
        result = find_camera_pose(behind, pixels, camera, method=method)
        assert not result.success and "behind the camera" in result.reason, method
    # Every pixel the same: the rays do not determine a pose.
    result = find_camera_pose(points, np.full((40, 2), 300.0), camera, method="epnp")
    assert not result.success and "same direction" in result.reason
    # 100 % outliers.
    pixels = rng.uniform([0.0, 0.0], [639.0, 479.0], (300, 2))
    points = rng.uniform(-1.0, 1.0, (300, 3))
    result = find_camera_pose(points, pixels, camera, rng=0, max_iterations=2000)
    assert not result.success and result.method == "p3p_ransac"
    assert result.ransac is not None and "failure" in repr(result)


@pytest.mark.parametrize(
    ("method", "minimum"), [("auto", 4), ("epnp", 4), ("dlt", 6), ("p3p_ransac", 4)]
)
def test_find_camera_pose_rejects_too_few_points(method, minimum):
    camera = create_camera(fx=500.0, image_size=(640, 480))
    with pytest.raises(
        ValueError, match=f"{method} needs at least {minimum} correspondences; got {minimum - 1}"
    ):
        find_camera_pose(
            np.zeros((minimum - 1, 3)), np.zeros((minimum - 1, 2)), camera, method=method
        )


def test_find_camera_pose_rejects_bad_input():
    camera = create_camera(fx=500.0, image_size=(640, 480))
    points, pixels = np.random.default_rng(0).normal(size=(10, 3)), np.zeros((10, 2))
    with pytest.raises(ValueError, match="pixels has N=9 but points_world has N=10"):
        find_camera_pose(points, pixels[:9], camera)
    bad = pixels.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="pixels must be finite"):
        find_camera_pose(points, bad, camera)
    with pytest.raises(ValueError, match="threshold_px must be > 0"):
        find_camera_pose(points, pixels, camera, threshold_px=0.0)
    with pytest.raises(ValueError, match=r"confidence must be in \(0, 1\)"):
        find_camera_pose(points, pixels, camera, confidence=1.5)
    with pytest.raises(ValueError, match="method must be one of"):
        find_camera_pose(points, pixels, camera, method="magic")
    with pytest.raises(ValueError, match="square_length must be given"):
        find_camera_pose(points[:4], pixels[:4], camera, method="ippe_square")
    with pytest.raises(ValueError, match="ippe_square needs exactly 4"):
        find_camera_pose(points, pixels, camera, method="ippe_square", square_length=1.0)
    with pytest.raises(TypeError, match="camera must be a Camera or a CameraModel"):
        find_camera_pose(points, pixels, np.eye(3))


def _tless():
    lines = data_path("tless-pnp-scene", "pnp_scene_from_tless.txt").read_text().split("\n")
    K = np.array([[float(v) for v in lines[i].split()] for i in (1, 2, 3)])
    rt = np.array([[float(v) for v in lines[i].split()] for i in (5, 6, 7)])
    n = int(lines[8])
    rows = np.array([[float(v) for v in line.split()] for line in lines[9 : 9 + n]])
    return K, Pose(rt[:, :3], rt[:, 3], project=True), rows[:, :2], rows[:, 2:5]


@pytest.mark.data("tless-pnp-scene")
@pytest.mark.reference
def test_find_camera_pose_tless_against_opencv():
    """The real T-LESS problem: at least as close to the ground truth as OpenCV's RANSAC.

    Closeness is the ADD error of T-LESS and BOP (the mean distance, in mm,
    between the object's points under the estimate and under the ground
    truth), median over seeds at the 2 px threshold of the data's README
    (about 21 % inliers there).
    """
    cv2 = pytest.importorskip("cv2")
    K, truth, pixels, points = _tless()
    camera = create_camera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])

    def add(pose):
        return float(np.mean(np.linalg.norm(pose.apply(points) - truth.apply(points), axis=1)))

    ours = []
    for seed in range(5):
        result = find_camera_pose(points, pixels, camera, threshold_px=2.0, rng=seed)
        assert result.success and result.method == "p3p_ransac"
        ours.append(add(result.cam_from_world))
    ok, rvec, tvec, _ = cv2.solvePnPRansac(
        points,
        pixels,
        K,
        None,
        reprojectionError=2.0,
        iterationsCount=10_000,
        confidence=0.9999,
        flags=cv2.SOLVEPNP_P3P,
    )
    theirs = add(Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel()))
    assert ok and np.median(ours) <= theirs


@pytest.mark.parametrize("method", ["auto", "epnp", "dlt", "p3p_ransac"])
def test_unchecked_nan_pixel_is_a_failure_not_a_linalg_error(method):
    """Issue 14: check_finite=False with a NaN pixel raised numpy.linalg.LinAlgError."""
    _, points, pixels, camera = _inputs(3, num_points=40)
    pixels = pixels.copy()
    pixels[5, 0] = np.nan
    result = find_camera_pose(points, pixels, camera, method=method, check_finite=False, rng=0)
    assert not result.success and result.cam_from_world is None
    assert "1 of 40 correspondences hold NaN or infinite values" in result.reason
    with pytest.raises(ValueError, match="pixels must be finite"):
        find_camera_pose(points, pixels, camera, method=method, rng=0)


def _tless_errors(threshold, seeds):
    """Rotation errors (degrees) and ADD (mm) of find_camera_pose on T-LESS over seeds."""
    K, truth, pixels, points = _tless()
    camera = create_camera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
    rotations, adds = [], []
    for seed in seeds:
        result = find_camera_pose(
            points, pixels, camera, threshold_px=threshold, loss="sigma_consensus", rng=seed
        )
        assert result.success and result.method == "p3p_ransac"
        pose = result.cam_from_world
        rotations.append(float(np.degrees(pose.rotation_angle_to(truth))))
        adds.append(
            float(np.mean(np.linalg.norm(pose.apply(points) - truth.apply(points), axis=1)))
        )
    return np.median(rotations), np.median(adds)


@pytest.mark.data("tless-pnp-scene")
@pytest.mark.parametrize("threshold", [2.0, 5.0])
def test_find_camera_pose_tless_sigma_consensus_accuracy(threshold):
    """The real T-LESS problem (heavy-tailed noise), loss="sigma_consensus": 2.8 deg, 8 mm.

    Least squares over the inliers (the default) lands 3.2 degrees / 8.1 mm off at 2 px
    and 4.5 degrees / 9.2 mm at 5 px (the wide errors within the threshold pull it); the
    sigma-consensus refinement lands 2.3 / 6.9 and 2.5 / 7.6.
    """
    rotation, add = _tless_errors(threshold, range(5))
    assert rotation <= 2.8 and add <= 8.0


def _heavy_tailed(seed, *, wide_ratio=0.4, outlier_ratio=0.2):
    """A PnP problem whose inlier noise is a mixture: 0.5 px, and 3 px for ``wide_ratio``."""
    scene, points, pixels, camera = _inputs(seed, num_points=300)
    rng = np.random.default_rng(seed + 1000)
    kind = rng.random(len(pixels))
    sigma = np.where(kind < wide_ratio, 3.0, 0.5)
    pixels = pixels + rng.normal(size=pixels.shape) * sigma[:, None]
    outlier = kind > 1.0 - outlier_ratio
    pixels[outlier] = rng.uniform((0, 0), scene.image_size, size=(int(outlier.sum()), 2))
    return scene.cams_from_world[0], points, pixels, camera


@pytest.mark.parametrize("threshold", [3.0, 8.0])
def test_find_camera_pose_heavy_tailed_noise_beats_least_squares(threshold):
    """Mixed 0.5 / 3 px noise and 20 % outliers: loss="sigma_consensus" beats least squares.

    Least squares on the same inliers from the same start is the default refinement.
    """
    ours, least_squares = [], []
    for seed in range(12):
        truth, points, pixels, camera = _heavy_tailed(seed)
        result = find_camera_pose(
            points, pixels, camera, threshold_px=threshold, loss="sigma_consensus", rng=seed
        )
        assert result.success and result.method == "p3p_ransac"
        refit = refine_camera_pose(
            points, pixels, camera, result.cam_from_world, mask=result.ransac.inlier_mask
        )
        ours.append(float(np.degrees(result.cam_from_world.rotation_angle_to(truth))))
        least_squares.append(float(np.degrees(refit.cam_from_world.rotation_angle_to(truth))))
    assert np.median(ours) < 0.8 * np.median(least_squares)
    assert np.median(ours) < 0.15


def test_find_camera_pose_refines_with_the_loss_asked_for():
    """The default is least squares, direct fit or RANSAC; a named loss is kept after RANSAC."""
    scene, points, pixels, camera = _inputs(4, num_points=60, noise_px=0.5)
    direct = find_camera_pose(points, pixels, camera, threshold_px=4.0)
    refit = refine_camera_pose(points, pixels, camera, direct.cam_from_world)
    assert direct.method == "sqpnp"
    assert direct.cam_from_world.rotation_angle_to(refit.cam_from_world) < 1e-9
    truth, points, pixels, camera = _heavy_tailed(0)
    huber = find_camera_pose(points, pixels, camera, threshold_px=8.0, loss="huber", rng=0)
    start = find_camera_pose(points, pixels, camera, threshold_px=8.0, refine=False, rng=0)
    again = refine_camera_pose(
        points,
        pixels,
        camera,
        start.cam_from_world,
        mask=start.ransac.inlier_mask,
        loss="huber",
        loss_scale_px=4.0,
    )
    assert huber.cam_from_world.rotation_angle_to(again.cam_from_world) < 1e-9

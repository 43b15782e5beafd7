"""The robust two-view estimators: ground truth, degenerate data, bad input, real data."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import create_camera
from camgeo.epipolar import (
    decompose_homography,
    find_essential_matrix,
    find_fundamental_matrix,
    find_homography,
    fundamental_from_essential,
    recover_relative_pose,
    sampson_distance,
)
from camgeo.testing import data_path


def _recall(mask, is_outlier):
    return mask[~is_outlier].mean()


def test_find_essential_matrix_recovers_pose_with_noise_and_outliers(two_view, rng):
    problem = two_view(n=400, noise_px=0.5, outlier_ratio=0.5)
    result = find_essential_matrix(
        problem.pixels1, problem.pixels2, problem.camera, threshold_px=1.5, rng=rng
    )
    assert result.success, result.reason
    truth = problem.cam2_from_cam1
    assert float(result.cam2_from_cam1.rotation_angle_to(truth)) < 5e-3
    t = np.asarray(result.cam2_from_cam1.translation)
    assert abs(np.linalg.norm(t) - 1.0) < 1e-12  # unit norm: the scale is unknown
    t_true = np.asarray(truth.translation) / np.linalg.norm(truth.translation)
    assert np.degrees(np.arccos(np.clip(t @ t_true, -1, 1))) < 2.0
    assert _recall(result.inlier_mask, problem.is_outlier) > 0.9
    assert result.inlier_mask[problem.is_outlier].mean() < 0.05
    assert result.degeneracy == ""
    assert "success" in repr(result)


def test_find_essential_matrix_exact_data_is_exact(two_view, rng):
    problem = two_view(n=60)
    result = find_essential_matrix(problem.pixels1, problem.pixels2, problem.camera, rng=rng)
    assert result.success and result.inlier_mask.all()
    assert float(result.cam2_from_cam1.rotation_angle_to(problem.cam2_from_cam1)) < 1e-8


def test_find_essential_matrix_works_through_a_fisheye_model(rng):
    from camgeo.testing.cameras import example_fisheye_lens

    fisheye = example_fisheye_lens()
    model = fisheye[0] if isinstance(fisheye, tuple) else fisheye
    model = getattr(model, "model", model)
    points = rng.uniform(-3, 3, (300, 3)) + [0.0, 0.0, 5.0]
    from camgeo.lie import Pose, so3

    cam2_from_cam1 = Pose(np.asarray(so3.exp([0.05, -0.1, 0.02])), [0.8, 0.1, 0.0])
    pixels1, ok1 = model.project(points)
    pixels2, ok2 = model.project(np.asarray(cam2_from_cam1.apply(points)))
    ok = np.asarray(ok1) & np.asarray(ok2)
    p1 = np.asarray(pixels1)[ok] + rng.normal(0, 0.3, (ok.sum(), 2))
    p2 = np.asarray(pixels2)[ok] + rng.normal(0, 0.3, (ok.sum(), 2))
    result = find_essential_matrix(p1, p2, model, threshold_px=1.5, rng=rng)
    assert result.success, result.reason
    assert float(result.cam2_from_cam1.rotation_angle_to(cam2_from_cam1)) < 5e-3


def test_find_essential_matrix_pure_rotation_fails_with_reason(two_view, rng):
    problem = two_view(n=200, noise_px=0.3, baseline=0.0)
    result = find_essential_matrix(problem.pixels1, problem.pixels2, problem.camera, rng=rng)
    assert not result.success
    assert "zero baseline" in result.reason and result.degeneracy == "pure rotation"
    assert result.essential is None and not result.inlier_mask.any()


def test_find_essential_matrix_identical_points_and_all_outliers(two_view, rng):
    problem = two_view(n=100)
    result = find_essential_matrix(problem.pixels1, problem.pixels1, problem.camera, rng=rng)
    assert not result.success and "identical" in result.reason
    noise = rng.uniform([0, 0], [639, 479], (300, 2))
    result = find_essential_matrix(
        noise, rng.uniform([0, 0], [639, 479], (300, 2)), problem.camera, rng=rng
    )
    assert not result.success and result.reason


def test_find_essential_matrix_planar_scene_succeeds_and_says_planar(two_view, rng):
    problem = two_view(n=200, noise_px=0.3, planar=True)
    result = find_essential_matrix(problem.pixels1, problem.pixels2, problem.camera, rng=rng)
    assert result.success and result.degeneracy == "planar"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(pixels1=np.ones((5, 2)), pixels2=np.ones((5, 2))), "N >= 6"),
        (dict(pixels1=np.ones((10, 2)), pixels2=np.ones((11, 2))), "pixels2"),
        (dict(pixels1=np.full((10, 2), np.nan), pixels2=np.ones((10, 2))), "pixels1"),
        (dict(threshold_px=0.0), "threshold_px"),
        (dict(pixels1=np.ones((10, 3))), "pixels1"),
    ],
)
def test_find_essential_matrix_rejects_bad_input(two_view, kwargs, match):
    problem = two_view(n=10)
    args = dict(pixels1=problem.pixels1, pixels2=problem.pixels2, threshold_px=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        find_essential_matrix(args["pixels1"], args["pixels2"], problem.camera,
                              threshold_px=args["threshold_px"])  # fmt: skip


def test_find_essential_matrix_rejects_a_non_camera(two_view):
    problem = two_view(n=10)
    with pytest.raises(TypeError, match="camera1"):
        find_essential_matrix(problem.pixels1, problem.pixels2, "pinhole")


def test_find_fundamental_matrix_recovers_epipolar_geometry(two_view, rng):
    problem = two_view(n=400, noise_px=0.5, outlier_ratio=0.5)
    result = find_fundamental_matrix(problem.pixels1, problem.pixels2, threshold_px=1.0, rng=rng)
    assert result.success, result.reason
    assert np.linalg.matrix_rank(result.fundamental, tol=1e-10) == 2
    assert _recall(result.inlier_mask, problem.is_outlier) > 0.85
    assert result.inlier_mask[problem.is_outlier].mean() < 0.05
    # The true F explains the noise-free geometry: compare the two on the true inliers.
    truth = fundamental_from_essential(
        np.asarray(_essential(problem.cam2_from_cam1)), problem.K, problem.K
    )
    good = ~problem.is_outlier
    d_est = sampson_distance(result.fundamental, problem.pixels1[good], problem.pixels2[good])
    d_true = sampson_distance(truth, problem.pixels1[good], problem.pixels2[good])
    assert np.median(d_est) < 1.2 * np.median(d_true) + 0.05


def _essential(pose):
    from camgeo.epipolar import essential_from_pose

    return essential_from_pose(pose)


def test_find_fundamental_matrix_degenerate_cases(two_view, rng):
    planar = two_view(n=200, noise_px=0.2, planar=True)
    result = find_fundamental_matrix(planar.pixels1, planar.pixels2, rng=rng)
    assert not result.success and "planar" in result.reason
    assert result.degeneracy == "planar or pure rotation"
    rotation = two_view(n=200, noise_px=0.2, baseline=0.0)
    result = find_fundamental_matrix(rotation.pixels1, rotation.pixels2, rng=rng)
    assert not result.success and "pure rotation" in result.reason
    result = find_fundamental_matrix(planar.pixels1, planar.pixels1, rng=rng)
    assert not result.success and "identical" in result.reason
    noise = rng.uniform([0, 0], [639, 479], (300, 2))
    result = find_fundamental_matrix(noise, rng.uniform([0, 0], [639, 479], (300, 2)), rng=rng)
    assert not result.success and result.reason


def test_find_fundamental_matrix_rejects_bad_input():
    with pytest.raises(ValueError, match="N >= 8"):
        find_fundamental_matrix(np.ones((7, 2)), np.ones((7, 2)))
    with pytest.raises(ValueError, match="threshold_px"):
        find_fundamental_matrix(np.ones((9, 2)), np.ones((9, 2)), threshold_px=-1.0)
    with pytest.raises(ValueError, match="pixels2"):
        find_fundamental_matrix(np.ones((9, 2)), np.full((9, 2), np.inf))


def test_find_homography_and_decomposition_on_a_plane(two_view, rng):
    problem = two_view(n=300, noise_px=0.3, outlier_ratio=0.4, planar=True)
    result = find_homography(problem.pixels1, problem.pixels2, threshold_px=1.5, rng=rng)
    assert result.success, result.reason
    assert _recall(result.inlier_mask, problem.is_outlier) > 0.9
    assert result.rms_error_px < 1.0
    mask = result.inlier_mask
    decomposition = decompose_homography(
        result.homography, problem.K, pixels1=problem.pixels1[mask], pixels2=problem.pixels2[mask]
    )
    assert 1 <= decomposition.num_solutions <= 2
    angles = np.asarray(decomposition.cams2_from_cam1.rotation_angle_to(problem.cam2_from_cam1))
    assert angles.min() < 0.01
    unfiltered = decompose_homography(result.homography, problem.K)
    assert unfiltered.num_solutions == 4


def test_find_homography_rejects_bad_input_and_fails_on_noise(rng):
    with pytest.raises(ValueError, match="N >= 4"):
        find_homography(np.ones((3, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="threshold_px"):
        find_homography(np.ones((5, 2)), np.ones((5, 2)), threshold_px=0)
    noise = rng.uniform(0, 640, (300, 2))
    result = find_homography(noise, rng.uniform(0, 640, (300, 2)), threshold_px=1.0, rng=rng)
    assert not result.success and result.reason and result.homography is None


def test_recover_relative_pose_picks_the_decomposition_in_front(two_view):
    problem = two_view(n=50)
    essential = _essential(problem.cam2_from_cam1)
    result = recover_relative_pose(essential, problem.pixels1, problem.pixels2, problem.camera)
    assert result.success and result.num_in_front == 50
    assert float(result.cam2_from_cam1.rotation_angle_to(problem.cam2_from_cam1)) < 1e-9
    t = np.asarray(problem.cam2_from_cam1.translation)
    assert np.allclose(result.cam2_from_cam1.translation, t / np.linalg.norm(t))
    # Points come back at the scale of a unit baseline.
    scale = np.linalg.norm(t)
    assert np.allclose(result.points_cam1 * scale, problem.points_cam1, atol=1e-8)
    masked = recover_relative_pose(
        essential, problem.pixels1, problem.pixels2, problem.camera,
        inlier_mask=np.arange(50) < 10,
    )  # fmt: skip
    assert masked.num_in_front == 10
    with pytest.raises(ValueError, match="inlier_mask"):
        recover_relative_pose(essential, problem.pixels1, problem.pixels2, problem.camera,
                              inlier_mask=np.ones(3, dtype=bool))  # fmt: skip
    with pytest.raises(ValueError, match="essential"):
        recover_relative_pose(np.eye(2), problem.pixels1, problem.pixels2, problem.camera)


@pytest.mark.data("leuven-two-view")
def test_leuven_essential_matrix_against_opencv():
    cv2 = pytest.importorskip("cv2")
    folder = data_path("leuven-two-view")
    K = np.loadtxt(folder / "leuvenK.txt")
    pts = np.loadtxt(folder / "leuven_pts.txt", skiprows=1)
    p1, p2 = pts[:, :2], pts[:, 2:]
    camera = create_camera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], image_size=(3264, 2448))
    result = find_essential_matrix(p1, p2, camera, threshold_px=1.0, rng=0)
    assert result.success, result.reason
    _, mask_ransac = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    e_magsac, mask = cv2.findEssentialMat(p1, p2, K, method=cv2.USAC_MAGSAC, prob=0.9999,
                                          threshold=1.0)  # fmt: skip
    _, rotation, _, _ = cv2.recoverPose(e_magsac, p1, p2, K, mask=mask.copy())
    from camgeo.lie import Pose

    angle = float(result.cam2_from_cam1.rotation_angle_to(Pose(rotation, np.zeros(3))))
    assert result.num_inliers >= int(mask_ransac.sum())
    assert np.degrees(angle) < 0.3


def test_refine_relative_pose_through_optim_recovers_truth(two_view):
    from camgeo.epipolar import refine_relative_pose
    from camgeo.lie import Pose as _Pose

    problem = two_view(n=150, noise_px=0.0)
    truth = problem.cam2_from_cam1
    t = np.asarray(truth.translation) / np.linalg.norm(truth.translation)
    start = _Pose.exp([0.02, -0.01, 0.03, 0.01, 0.005, -0.01]) @ _Pose(truth.rotation, t)
    refined = refine_relative_pose(problem.rays1, problem.rays2, start, focal_px=500.0)
    assert float(refined.rotation_angle_to(truth)) < 1e-8
    assert np.allclose(refined.translation, t, atol=1e-7)
    assert refined.frames == ("cam2", "cam1")
    with pytest.raises(ValueError, match="N >= 6"):
        refine_relative_pose(problem.rays1[:5], problem.rays2[:5], start, focal_px=500.0)
    with pytest.raises(ValueError, match="focal_px"):
        refine_relative_pose(problem.rays1, problem.rays2, start, focal_px=0.0)
    with pytest.raises(TypeError, match="cam2_from_cam1 must be a Pose"):
        refine_relative_pose(problem.rays1, problem.rays2, np.eye(4), focal_px=500.0)


def test_estimators_follow_the_engine_protocol(two_view):
    from camgeo.epipolar.estimators import (
        EssentialEstimator,
        FundamentalEstimator,
        HomographyEstimator,
    )
    from camgeo.robust import Estimator, draw_samples

    problem = two_view(n=40, noise_px=0.2)
    estimators = [
        FundamentalEstimator(problem.pixels1, problem.pixels2),
        EssentialEstimator(problem.rays1, problem.rays2, 500.0, image_area_px=640.0 * 480.0),
        HomographyEstimator(problem.pixels1, problem.pixels2),
    ]
    for estimator in estimators:
        assert isinstance(estimator, Estimator)
        samples = draw_samples(np.random.default_rng(0), 40, estimator.sample_size, 8)
        models, counts = estimator.solve(samples)
        assert models.shape[:1] == (8,) and models.shape[-2:] == (3, 3)
        counts = np.asarray(counts)
        valid = counts if counts.dtype == bool else np.arange(models.shape[1]) < counts[:, None]
        flat = models[valid]
        errors = estimator.squared_errors(flat)
        subset = np.array([3, 7, 11])
        assert errors.shape == (len(flat), 40)
        assert np.allclose(estimator.squared_errors(flat, subset), errors[:, subset])
        assert 0.0 < estimator.chance_inlier_probability(1.0) < 1.0


def test_find_functions_accept_torch_and_float32(two_view):
    torch = pytest.importorskip("torch")
    problem = two_view(n=80, noise_px=0.2)
    p1 = torch.tensor(problem.pixels1, dtype=torch.float32)
    p2 = torch.tensor(problem.pixels2, dtype=torch.float64)
    result = find_essential_matrix(p1, p2, problem.camera, rng=0)
    assert result.success and isinstance(result.essential, np.ndarray)
    assert result.essential.dtype == np.float64
    assert find_fundamental_matrix(p1, p2, rng=0).success


@pytest.mark.data("leuven-two-view")
def test_leuven_fundamental_matrix_against_opencv():
    cv2 = pytest.importorskip("cv2")
    pts = np.loadtxt(data_path("leuven-two-view") / "leuven_pts.txt", skiprows=1)
    p1, p2 = pts[:, :2], pts[:, 2:]
    result = find_fundamental_matrix(p1, p2, threshold_px=1.0, rng=0)
    assert result.success and result.degeneracy == ""
    _, mask = cv2.findFundamentalMat(p1, p2, cv2.FM_RANSAC, 1.0, 0.999)
    assert result.num_inliers >= int(mask.sum())

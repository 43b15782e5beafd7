"""Issue 14 (B1-B4, the epnp mask, the robustness suite): never a wrong answer called success.

Each B case of the issue is pinned by its reproducer; a seeded random-problem run (the private
generator of ``benchmarks/bench_robustness.py``) asserts that no result marked success is grossly
wrong, and that chance-only problems are not significant (NFA > 1).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from camgeo import Pose, create_camera, so3
from camgeo.epipolar import find_essential_matrix, find_fundamental_matrix
from camgeo.pose import find_camera_pose
from camgeo.testing import make_two_view_problem

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_robustness as suite  # noqa: E402

# The bad-input and robustness checks hold on the compiled and the generic path.
pytestmark = pytest.mark.usefixtures("estimator_path")

CAMERA = create_camera(fx=500.0, image_size=(640, 480))


def _rotation_pair(sigma, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1.5, 1.5, (100, 3)) + [0, 0, 6.0]
    rotation = so3.exp([0.05, -0.10, 0.08])
    x1 = CAMERA.project(pts)[0] + sigma * rng.standard_normal((100, 2))
    x2 = CAMERA.project(pts @ rotation.T)[0] + sigma * rng.standard_normal((100, 2))
    return x1, x2


@pytest.mark.parametrize(
    "sigma",
    [
        0.2,
        0.35,
        0.5,
        1.0,
    ],
)  # fmt: skip
def test_b1_pure_rotation_is_not_success_at_any_noise(sigma):
    """Issue 14 B1: pure rotation was success at sigma >= 0.35 px (the fixed 90 % transfer rule)."""
    x1, x2 = _rotation_pair(sigma)
    e = find_essential_matrix(x1, x2, CAMERA, rng=0)
    f = find_fundamental_matrix(x1, x2, rng=0)
    assert not e.success and e.degeneracy == "pure rotation" and "rotation" in e.reason
    assert not f.success and f.degeneracy == "planar or pure rotation" and f.reason


def test_b1_planar_scene_gives_the_right_pose_or_both_candidates():
    """Issue 14 B1: a planar scene (baseline 1) gave E a 9.75 degree error and F a wrong epipole."""
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-2, 2, (100, 2)), np.full(100, 6.0)]
    rotation, translation = so3.exp([0.02, -0.05, 0.03]), np.array([1.0, 0.1, 0.05])
    truth = Pose(rotation, translation)
    x1 = CAMERA.project(pts)[0] + 0.5 * rng.standard_normal((100, 2))
    x2 = CAMERA.project(pts @ rotation.T + translation)[0] + 0.5 * rng.standard_normal((100, 2))
    e = find_essential_matrix(x1, x2, CAMERA, rng=0)
    assert e.degeneracy == "planar" and 1 <= len(e.candidates) <= 2
    errors = [np.degrees(float(p.rotation_angle_to(truth))) for p, _ in e.candidates]
    assert min(errors) < 2.0
    scores = [score for _, score in e.candidates]
    assert scores == sorted(scores, reverse=True)
    if e.success:
        assert np.degrees(float(e.cam2_from_cam1.rotation_angle_to(truth))) < 2.0
    f = find_fundamental_matrix(x1, x2, rng=0)
    assert not f.success and f.degeneracy == "planar or pure rotation"


@pytest.mark.parametrize(("degeneracy", "most"), [("pure_rotation", 1), ("planar", 3)])
def test_b1_degeneracy_is_found_among_many_outliers(degeneracy, most):
    """Issue 14 B1 at 80 % outliers: the homography search drew from all pairs and missed the
    plane, and the few outliers within E's threshold outvoted it in GRIC. E was success on 16
    of these 20 pure rotations and, 2-13 degrees off, on 11 of the 20 planes. Open: the
    planes where E fits a subset of the plane more tightly than the homography does."""
    wrong = []
    for seed in range(20):
        problem = make_two_view_problem(
            seed, num_points=70, outlier_ratio=0.8, noise_px=1.6, degeneracy=degeneracy
        )
        e = find_essential_matrix(problem.pixels1, problem.pixels2, CAMERA, threshold_px=4.0, rng=0)
        if e.success and (
            degeneracy == "pure_rotation"
            or np.degrees(float(e.cam2_from_cam1.rotation_angle_to(problem.cam2_from_cam1))) > 2.0
        ):
            wrong.append(seed)
    assert len(wrong) <= most, wrong


@pytest.mark.parametrize("seed", [20, 160, 180, 259])
def test_the_final_fit_leaves_the_basin_ransac_stopped_in(seed):
    """Issue 14's 5x rule: E's final fit descended from RANSAC's hypothesis into a basin of the
    Sampson cost 1.3-8.9 degrees off, where the same pairs hold a pose of lower MSAC cost within
    0.6 degrees of the truth (the same estimator on the true inliers lands 0.1-0.5 off)."""
    problem = suite.make_problem("essential", seed)
    assert suite.outcome(problem, suite.camgeo_side)[0] == "correct"


def test_b2_results_report_nfa_and_confidence():
    """Issue 14 B2: every robust result reports log10_nfa and confidence; success needs both."""
    problem = suite.make_problem("essential", 3, kind="none", ratio=0.3)
    e = find_essential_matrix(problem["x1"], problem["x2"], CAMERA, rng=0)
    f = find_fundamental_matrix(problem["x1"], problem["x2"], rng=0)
    for result in (e, f, e.ransac):
        assert np.isfinite(result.log10_nfa) and 0.0 <= result.confidence <= 1.0
        if result.success:
            assert result.log10_nfa <= 0.0 and result.confidence >= 0.9999
    pnp = suite.make_problem("pnp", 3, kind="none", ratio=0.5)
    r = find_camera_pose(pnp["points"], pnp["pixels"], CAMERA, rng=0)
    assert r.success and r.log10_nfa <= 0.0 and r.confidence >= 0.9999


def test_b2_high_outlier_ratio_is_an_honest_failure_when_the_search_is_cut_short():
    """Issue 14 B2: 300 pairs at 90 % outliers gave success with a 155 degree error."""
    problem = suite.make_problem("essential", 6, kind="none", ratio=0.9)
    r = find_essential_matrix(problem["x1"], problem["x2"], CAMERA, threshold_px=1.0, rng=0)
    if r.success:
        assert np.degrees(float(r.cam2_from_cam1.rotation_angle_to(problem["pose"]))) < 10.0
    else:
        assert r.reason


@pytest.mark.parametrize("seed", range(5))
def test_b3_duplicated_points_are_refused(seed):
    """Issue 14 B3: four copies of three points gave an 80 degree wrong pose, rms 0."""
    rng = np.random.default_rng(seed)
    points = np.tile(rng.uniform(-1, 1, (3, 3)) + [0, 0, 5], (4, 1))
    pixels = CAMERA.project(points)[0]
    for method in ("auto", "p3p_ransac", "epnp"):
        r = find_camera_pose(points, pixels, CAMERA, method=method, rng=seed)
        assert not r.success and "distinct" in r.reason


@pytest.mark.parametrize("seed", range(10))
def test_b4_pnp_on_eight_points_of_noise_is_not_success(seed):
    """Issue 14 B4: PnP on 8 points of pure noise gave inliers=4/8, success."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1, 1, (8, 3)) + [0, 0, 5]
    r = find_camera_pose(points, rng.uniform([0, 0], [640, 480], (8, 2)), CAMERA, rng=seed)
    assert not r.success and r.reason


def test_b4_fundamental_on_eight_random_pairs_is_not_success():
    """Issue 14 B4: F on 8 random pairs gave inliers=8/8, success (3 of 120 seeds)."""
    for seed in range(120):
        rng = np.random.default_rng(seed)
        p1, p2 = rng.uniform(0, 640, (8, 2)), rng.uniform(0, 640, (8, 2))
        assert not find_fundamental_matrix(p1, p2, rng=seed).success, seed


def test_epnp_mask_honours_threshold_px():
    """Issue 14: method="epnp" reported inliers=5/5 at rms_error_px=207.9 (no threshold)."""
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (30, 3)) + [0, 0, 5]
    pixels = CAMERA.project(points)[0] + 0.3 * rng.standard_normal((30, 2))
    pixels[:5] += 10.0  # five 14 px from their points
    r = find_camera_pose(points, pixels, CAMERA, method="epnp", threshold_px=4.0)
    assert r.success
    errors = np.linalg.norm(r.camera.project(points)[0] - pixels, axis=1)
    assert np.array_equal(r.inlier_mask, errors < 4.0) and not r.inlier_mask.all()
    pixels[:5] += 30.0  # 56 px: the fit of all points leaves none within the threshold
    far = find_camera_pose(points, pixels, CAMERA, method="epnp", threshold_px=4.0)
    assert not far.success and "threshold_px" in far.reason
    noise = rng.uniform([0, 0], [640, 480], (5, 2))
    bad = find_camera_pose(points[:5], noise, CAMERA, method="epnp")
    assert not bad.success or bad.rms_error_px < 4.0


def _suite_failures():
    """The problems of the 200-problem run whose camgeo answer is a wrong success, with the
    rotation error (degrees; H: px) and the noise-level error (the same on the true inliers)."""
    wrong = []
    for estimator in suite.ESTIMATORS:
        for seed in range(50):
            problem = suite.make_problem(estimator, 1000 + seed)
            result, _ = suite.outcome(problem, suite.camgeo_side)
            if result == "wrong":
                _, model = suite.camgeo_side(problem)
                ok, oracle = suite.camgeo_side(problem, problem["inliers"])
                error = suite.model_error(problem, model)
                reference = suite.model_error(problem, oracle) if ok else float("inf")
                wrong.append((estimator, seed, problem["kind"], problem["ratio"], error, reference,
                              problem["answerable"]))  # fmt: skip
    return wrong


@pytest.fixture(scope="module")
def suite_failures():
    return _suite_failures()


def test_random_problems_no_gross_error_marked_success(suite_failures):
    """Issue 14 suite: 200 seeded problems (0-95 % outliers, 0.1-2 px noise, planar, pure
    rotation, duplicates and chance-only mixed in) across PnP, E, F and H: no success on a
    problem without an answer, and none more than 10 degrees (H: 20 px) off."""
    gross = [
        w for w in suite_failures if not w[6] or w[4] > (20.0 if w[0] == "homography" else 10.0)
    ]
    assert not gross


def test_random_problems_within_five_times_the_noise_level_error(suite_failures):
    """Issue 14 suite: no success over 5x the noise-level error and over 1 degree."""
    assert not suite_failures


def test_chance_only_problems_are_not_significant():
    """Issue 14 B2: NFA > 1 on pure noise in at least 99 % of chance-only problems."""
    significant = total = 0
    for estimator in suite.ESTIMATORS:
        for seed in range(25):
            problem = suite.make_problem(estimator, 2000 + seed, kind="chance")
            if estimator == "pnp":
                r = find_camera_pose(problem["points"], problem["pixels"], CAMERA,
                                     threshold_px=problem["threshold"], rng=seed)  # fmt: skip
            else:
                fn = {"essential": lambda a, b, **k: find_essential_matrix(a, b, CAMERA, **k),
                      "fundamental": find_fundamental_matrix}.get(estimator)  # fmt: skip
                if fn is None:
                    from camgeo.epipolar import find_homography as fn
                r = fn(problem["x1"], problem["x2"], threshold_px=problem["threshold"], rng=seed)
            total += 1
            significant += bool(r.log10_nfa <= 0.0)
            assert not r.success
    assert significant <= 0.01 * total

"""The robustness suite (issue 14): is a result marked success ever grossly wrong?

Seeded random problems per estimator (PnP, E, F, H): 6-400 points, 0-95 %
outliers, noise 0.1-2 px (threshold ``max(1, 2.5 sigma)``), with planar,
pure-rotation, duplicated-point and chance-only (pure noise) problems mixed
in. Each goes through camgeo, OpenCV (``solvePnPRansac`` /
``findEssentialMat`` / ``findFundamentalMat`` / ``findHomography``, with
USAC_MAGSAC and RANSAC) and PoseLib. Each answer is one of:

- ``correct``: success, and not grossly wrong; for a problem that has no
  answer (pure rotation for E and F, planar for F, chance-only, three
  distinct points or fewer than four true inliers for PnP), an honest failure counts as correct;
- ``honest``: an honest failure (``success=False``) on a problem that has an
  answer;
- ``wrong``: success with a grossly wrong answer, or success on a problem
  that has no answer.

Grossly wrong (the issue's definition): a rotation error over 10 degrees, or
over 5x the noise-level error and over 1 degree, the noise-level error being
the rotation error of the same library run on the true inliers alone. For F
the rotation is the one recovered from ``K^T F K`` on the true inliers; for
H, the RMS transfer error of the noise-free inlier points stands for the
rotation error, in pixels (over 20 px, or over 5x the noise-level error and
over 2 px). OpenCV's and PoseLib's estimators report no failure for most of
these problems: whatever model they return counts as their success.

``python benchmarks/bench_robustness.py [--num N]`` prints the full table (counts per estimator,
library and outlier ratio); the harness (``run.py``) gets one row per estimator and library:
the wrong-success count as the error, the median time per problem. The generator
(:func:`make_problem`) is private to this suite until ``camgeo.testing`` has its own;
``tests/robust/test_robustness.py`` runs a seeded subset of it.
"""

from __future__ import annotations

import math
import sys
import time
from collections import defaultdict

import numpy as np

from camgeo import Pose, create_camera, so3

CAMERA = create_camera(fx=500.0, image_size=(640, 480))
K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
OUTLIER_RATIOS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95)
ESTIMATORS = ("pnp", "essential", "fundamental", "homography")
KINDS = ("none",) * 12 + ("planar", "pure_rotation", "duplicates", "chance")


def make_problem(estimator: str, seed: int, *, kind: str | None = None, ratio=None) -> dict:
    """A seeded random problem: inputs, ground truth, true inlier mask, what it is.

    ``kind``: ``"none"``, ``"planar"``, ``"pure_rotation"``, ``"duplicates"``, ``"chance"``
    (drawn when None; PnP and H draw no pure rotation). Returns a dict with ``x1``/``x2``
    (two-view) or ``points``/``pixels`` (PnP), ``pose`` (cam2_from_cam1 or cam_from_world),
    ``H`` (the true homography, for H), ``inliers`` (N,), ``sigma``, ``threshold``,
    ``ratio``, ``kind`` and ``answerable`` (False where no answer exists).
    """
    rng = np.random.default_rng([seed, ESTIMATORS.index(estimator)])
    if kind is None:
        kind = str(rng.choice(KINDS))
        if kind == "pure_rotation" and estimator in ("pnp", "homography"):
            kind = "none"
        if kind == "planar" and estimator == "homography":
            kind = "none"
    ratio = float(rng.choice(OUTLIER_RATIOS)) if ratio is None else float(ratio)
    sigma = float(rng.uniform(0.1, 2.0))
    n = int(round(math.exp(rng.uniform(math.log(6), math.log(400)))))
    n = max(n, {"pnp": 6, "essential": 6, "fundamental": 8, "homography": 5}[estimator])
    num_out = int(round(ratio * n)) if kind != "chance" else n
    num_in = n - num_out
    threshold = max(1.0, 2.5 * sigma)
    out = dict(kind=kind, ratio=ratio, sigma=sigma, threshold=threshold, estimator=estimator)
    inliers = np.zeros(n, dtype=bool)
    inliers[:num_in] = True
    if estimator == "pnp":
        points = rng.uniform(-1.5, 1.5, (n, 3)) + [0.0, 0.0, 6.0]
        if kind == "planar":
            points[:, 2] = 6.0 + 0.3 * points[:, 0]
        if kind == "duplicates":
            points = np.tile(points[:3], (n // 3 + 1, 1))[:n]
        cam_from_world = Pose(so3.exp(rng.normal(0, 0.2, 3)), rng.normal(0, 0.3, 3))
        pixels = np.asarray(CAMERA.model.project(cam_from_world.apply(points))[0])
        pixels = pixels + sigma * rng.standard_normal((n, 2))
        pixels[num_in:] = rng.uniform([0, 0], [640, 480], (num_out, 2))
        out.update(points=points, pixels=pixels, pose=cam_from_world, inliers=inliers)
        # Three correspondences admit up to four exact poses: as for the two-view problems, a
        # model needs one inlier beyond its minimal sample (P3P's 3) to be checked at all.
        out["answerable"] = kind not in ("duplicates", "chance") and num_in > 3
        return out
    # Two views: camera 1 at the origin, points 4-8 units ahead.
    points = np.c_[rng.uniform(-2, 2, (n, 2)), rng.uniform(4, 8, n)]
    if kind == "planar" or estimator == "homography":
        normal = np.array([rng.normal(0, 0.3), rng.normal(0, 0.3), 1.0])
        normal /= np.linalg.norm(normal)
        points = points * (6.0 / (points @ normal))[:, None]  # on the plane n . X = 6
    rotation = so3.exp(rng.normal(0, 0.1, 3))
    direction = rng.normal(0, 1, 3)
    translation = direction / np.linalg.norm(direction) * rng.uniform(0.3, 1.0)
    if kind == "pure_rotation":
        translation = np.zeros(3)
    if kind == "duplicates":
        points = np.tile(points[:5], (n // 5 + 1, 1))[:n]
    x1 = np.asarray(CAMERA.model.project(points)[0])
    x2 = np.asarray(CAMERA.model.project(points @ np.asarray(rotation).T + translation)[0])
    clean1, clean2 = x1.copy(), x2.copy()
    x1 = x1 + sigma * rng.standard_normal((n, 2))
    x2 = x2 + sigma * rng.standard_normal((n, 2))
    x1[num_in:] = rng.uniform([0, 0], [640, 480], (num_out, 2))
    x2[num_in:] = rng.uniform([0, 0], [640, 480], (num_out, 2))
    out.update(x1=x1, x2=x2, clean1=clean1, clean2=clean2, inliers=inliers)
    out["pose"] = Pose(rotation, translation)
    if estimator == "homography":
        normal_d = normal / 6.0
        out["H"] = K @ (np.asarray(rotation) + np.outer(translation, normal_d)) @ np.linalg.inv(K)
    # Five distinct pairs fix a homography (one to spare) but not E (up to 10 solutions) or F.
    answerable = kind != "chance" and (kind != "duplicates" or estimator == "homography")
    if estimator == "essential" and kind == "pure_rotation":
        answerable = False
    if estimator == "fundamental" and kind in ("pure_rotation", "planar"):
        answerable = False
    # A model needs one inlier beyond its minimal sample to be checked at all.
    minimal = {"essential": 5, "fundamental": 7, "homography": 4}[estimator]
    distinct = min(num_in, 5) if kind == "duplicates" else num_in
    out["answerable"] = answerable and distinct > minimal
    return out


# The libraries: each returns (success, model) for a problem (model: a Pose, F or H). ---------


def camgeo_side(problem, subset=None):
    from camgeo.epipolar import find_essential_matrix, find_fundamental_matrix, find_homography
    from camgeo.pose import find_camera_pose

    est, t = problem["estimator"], problem["threshold"]
    s = slice(None) if subset is None else subset
    if est == "pnp":
        r = find_camera_pose(problem["points"][s], problem["pixels"][s], CAMERA, threshold_px=t,
                             rng=0)  # fmt: skip
        return r.success, r.cam_from_world
    x1, x2 = problem["x1"][s], problem["x2"][s]
    if est == "essential":
        r = find_essential_matrix(x1, x2, CAMERA, threshold_px=t, rng=0)
        return r.success, r.cam2_from_cam1
    if est == "fundamental":
        r = find_fundamental_matrix(x1, x2, threshold_px=t, rng=0)
        return r.success, r.fundamental
    r = find_homography(x1, x2, threshold_px=t, rng=0)
    return r.success, r.homography


def opencv_side(method_name):
    import cv2

    method = {"USAC_MAGSAC": cv2.USAC_MAGSAC, "RANSAC": cv2.RANSAC}[method_name]

    def run(problem, subset=None):
        cv2.setRNGSeed(0)
        est, t = problem["estimator"], problem["threshold"]
        s = slice(None) if subset is None else subset
        try:
            if est == "pnp":
                flags = {"USAC_MAGSAC": cv2.USAC_MAGSAC, "RANSAC": cv2.SOLVEPNP_ITERATIVE}
                ok, rvec, tvec, _ = cv2.solvePnPRansac(
                    problem["points"][s], problem["pixels"][s], K, None,
                    reprojectionError=t, confidence=0.9999, iterationsCount=10000,
                    flags=flags[method_name],
                )  # fmt: skip
                return bool(ok), Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel()) if ok else None
            x1, x2 = problem["x1"][s], problem["x2"][s]
            if est == "essential":
                e, mask = cv2.findEssentialMat(x1, x2, K, method=method, prob=0.9999, threshold=t)
                if e is None or e.shape[0] < 3:
                    return False, None
                _, r, tr, _ = cv2.recoverPose(e[:3], x1, x2, K, mask=mask.copy())
                return True, Pose(r, tr.ravel(), project=True)
            if est == "fundamental":
                f, _ = cv2.findFundamentalMat(x1, x2, method, t, 0.9999, 10000)
                if f is None or f.shape[0] < 3:
                    return False, None
                return True, f[:3]
            h, _ = cv2.findHomography(x1, x2, method, t, maxIters=10000, confidence=0.9999)
            return (h is not None), h
        except cv2.error:
            return False, None

    return run


def poselib_side(problem, subset=None):
    import poselib

    est, t = problem["estimator"], problem["threshold"]
    s = slice(None) if subset is None else subset
    cam = {"model": "PINHOLE", "width": 640, "height": 480, "params": [500.0, 500.0, 319.5, 239.5]}
    try:
        if est == "pnp":
            pose, info = poselib.estimate_absolute_pose(
                problem["pixels"][s], problem["points"][s], cam,
                {"max_reproj_error": t, "seed": 0}, {},
            )  # fmt: skip
            ok = info["num_inliers"] >= 4
            return ok, Pose(pose.R, pose.t, project=True)
        x1, x2 = problem["x1"][s], problem["x2"][s]
        if est == "essential":
            pose, info = poselib.estimate_relative_pose(
                x1, x2, cam, cam, {"max_epipolar_error": t, "seed": 0}, {}
            )
            return info["num_inliers"] >= 6, Pose(pose.R, pose.t, project=True)
        if est == "fundamental":
            f, info = poselib.estimate_fundamental(x1, x2, {"max_epipolar_error": t, "seed": 0})
            return info["num_inliers"] >= 8, np.asarray(f)
        h, info = poselib.estimate_homography(x1, x2, {"max_reproj_error": t, "seed": 0})
        return info["num_inliers"] >= 5, np.asarray(h)
    except Exception:  # noqa: BLE001 - PoseLib raises RuntimeError on too few points
        return False, None


# Errors and outcomes ------------------------------------------------------------------------


def model_error(problem, model) -> float:
    """Rotation error (degrees; H: RMS transfer error of the clean inliers, px) of a model."""
    if model is None:
        return math.inf
    est = problem["estimator"]
    if est == "homography":
        keep = problem["inliers"]
        h = np.asarray(model, dtype=float)
        mapped = np.c_[problem["clean1"][keep], np.ones(keep.sum())] @ h.T
        with np.errstate(all="ignore"):
            d = mapped[:, :2] / mapped[:, 2:] - problem["clean2"][keep]
        value = float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if keep.any() else math.inf
        return value if np.isfinite(value) else math.inf
    if est == "fundamental":
        from camgeo.epipolar import recover_relative_pose

        keep = problem["inliers"]
        e = K.T @ np.asarray(model, dtype=float) @ K
        if not keep.any():
            return math.inf
        r = recover_relative_pose(e, problem["x1"][keep], problem["x2"][keep], CAMERA)
        if not r.success:
            return math.inf
        model = r.cam2_from_cam1
    truth = problem["pose"]
    return float(np.degrees(model.rotation_angle_to(truth)))


def is_gross(problem, error, reference_error) -> bool:
    big, small = (20.0, 2.0) if problem["estimator"] == "homography" else (10.0, 1.0)
    if not np.isfinite(reference_error):
        reference_error = 0.0
    return error > big or (error > 5.0 * reference_error and error > small)


def outcome(problem, run) -> tuple[str, float]:
    """``("correct" | "honest" | "wrong", seconds)`` of one library on one problem."""
    start = time.perf_counter()
    success, model = run(problem)
    seconds = time.perf_counter() - start
    if not problem["answerable"]:
        return ("wrong" if success else "correct"), seconds
    if not success:
        return "honest", seconds
    error = model_error(problem, model)
    if error <= (2.0 if problem["estimator"] == "homography" else 1.0):
        return "correct", seconds
    ok, ref = run(problem, problem["inliers"])
    reference = model_error(problem, ref) if ok else math.inf
    return ("wrong" if is_gross(problem, error, reference) else "correct"), seconds


def libraries() -> dict:
    sides = {"camgeo": camgeo_side}
    try:
        import cv2  # noqa: F401

        sides["cv2 USAC_MAGSAC"] = opencv_side("USAC_MAGSAC")
        sides["cv2 RANSAC"] = opencv_side("RANSAC")
    except ImportError:
        pass
    try:
        import poselib  # noqa: F401

        sides["poselib"] = poselib_side
    except ImportError:
        pass
    return sides


def run_suite(num: int, estimators=ESTIMATORS, sides=None):
    """Counts ``{(estimator, library, ratio): {outcome: n}}`` and times over ``num`` problems."""
    sides = libraries() if sides is None else sides
    counts = defaultdict(lambda: defaultdict(int))
    times = defaultdict(list)
    for est in estimators:
        for seed in range(num):
            problem = make_problem(est, seed)
            for name, run in sides.items():
                result, seconds = outcome(problem, run)
                counts[(est, name, problem["ratio"])][result] += 1
                times[(est, name)].append(seconds)
    return counts, times


def format_table(counts, times) -> str:
    lines = ["| estimator | library | outliers | correct | honest failure | wrong success |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    totals = defaultdict(lambda: defaultdict(int))
    for (est, name, ratio), c in sorted(counts.items()):
        lines.append(f"| {est} | {name} | {ratio:.0%} | {c['correct']} | {c['honest']} | "
                     f"{c['wrong']} |")  # fmt: skip
        for key, value in c.items():
            totals[(est, name)][key] += value
    lines += ["", "| estimator | library | correct | honest failure | wrong success | median ms |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for (est, name), c in sorted(totals.items()):
        ms = 1e3 * float(np.median(times[(est, name)]))
        lines.append(f"| {est} | {name} | {c['correct']} | {c['honest']} | {c['wrong']} | "
                     f"{ms:.2f} |")  # fmt: skip
    return "\n".join(lines)


def _bench(estimator):
    def bench(quick: bool):
        from _harness import Row

        counts, times = run_suite(5 if quick else 2000, (estimator,))
        rows = []
        wrong = defaultdict(int)
        for (_, name, _), c in counts.items():
            wrong[name] += c["wrong"]
        cg = float(np.median(times[(estimator, "camgeo")]))
        for name in wrong:
            if name == "camgeo":
                continue
            rows.append(Row(f"robustness {estimator}: wrong successes", f"{5 if quick else 2000}",
                            cg, name, float(np.median(times[(estimator, name)])),
                            float(wrong["camgeo"]), float(wrong[name]), "count"))  # fmt: skip
        return rows

    bench.__name__ = f"bench_robustness_{estimator}"
    return bench


BENCHMARKS = [_bench(e) for e in ESTIMATORS]


if __name__ == "__main__":
    num = int(sys.argv[sys.argv.index("--num") + 1]) if "--num" in sys.argv else 2000
    only = [e for e in ESTIMATORS if f"--{e}" in sys.argv] or list(ESTIMATORS)
    for estimator in only:  # one table per estimator as it finishes (a full run is long)
        counts, times = run_suite(num, (estimator,))
        print(format_table(counts, times), "\n", flush=True)

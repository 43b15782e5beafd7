"""Latency over problem size: camgeo against the fastest reference at least as accurate.

One sweep over N in {10, 100, 1,000, 10,000, 100,000} (``quick``: N <= 1,000), each problem
built once from a pinned seed and given to every side in this process:

- ``Camera.project`` and ``Camera.backproject`` of a pinhole camera with 5 distortion
  coefficients against ``cv2.projectPoints``, ``cv2.undistortPoints`` (its default
  5 iterations, and with tight criteria). Error: the largest pixel error, or ray
  angle, against an extended-precision (``longdouble``) evaluation of the model.
- ``find_camera_pose`` (``make_pnp_problem``, 0.5 px noise), clean and at 50 % and 80 %
  outliers, a 3 px threshold for everyone, against ``cv2.solvePnP`` (ITERATIVE, EPNP,
  SQPNP; on clean data only: IPPE needs a planar object, these scenes are not),
  ``cv2.solvePnPRansac`` (P3P, AP3P, USAC_MAGSAC; 10,000 iterations, confidence 0.9999)
  and ``poselib.estimate_absolute_pose``. Error: rotation error in degrees.
- ``find_essential_matrix`` with its pose, ``find_fundamental_matrix`` and ``find_homography``
  (``make_two_view_problem``; planar for the homography), at 0 % and 50 % outliers,
  against OpenCV's RANSAC and USAC variants and PoseLib. Error: the rotation error
  (degrees), the median Sampson error and the median transfer error (pixels) of the
  noise-free true correspondences.
- ``triangulate_points`` of two views (the ``Observations`` it takes built in the timed
  call) against ``cv2.triangulatePoints``. Error: the median distance to the true points.
- ``recover_relative_pose`` of the true essential matrix and 0.5 px noisy pixels against
  ``cv2.recoverPose`` on the same matrix and pixels. Error: rotation error in degrees.
- Single items: ``so3.exp`` and ``so3.log`` against ``cv2.Rodrigues`` and SciPy
  ``Rotation``; ``Pose`` compose (``@``) against ``cv2.composeRT`` and NumPy; ``Pose.apply``
  of one point against NumPy.

The reference of each row is the fastest candidate whose error is at most camgeo's
times ``1 + REL_TOL`` plus ``ABS_TOL`` of the unit; when no candidate is as accurate, the
most accurate one is shown, marked. The reference column names the winner and how many
candidates qualified. The size column carries the floor: the time of the same camgeo
call on its smallest valid input (N = the minimal count of the estimator, one point for
the camera and triangulation rows), the argument checks and the result building with
little work between; a single-item row is its own floor.

Times are medians of repeated warm calls (``_harness.median_time``): 15 repeats up to
N = 1,000 after one untimed call, 3 at 10,000 and 1 at 100,000, where the smaller sizes
already warmed every side up.
"""

from __future__ import annotations

import math

import numpy as np
from _harness import Row, median_time

from camgeo import Camera, create_camera
from camgeo.epipolar import (
    essential_from_pose,
    find_essential_matrix,
    find_fundamental_matrix,
    find_homography,
    recover_relative_pose,
)
from camgeo.lie import Pose, so3
from camgeo.observations import Observations
from camgeo.pose import find_camera_pose
from camgeo.testing import make_pnp_problem, make_two_view_problem
from camgeo.triangulation import triangulate_points

SIZES = (10, 100, 1_000, 10_000, 100_000)
QUICK_MAX_N = 1_000
SEED = 20240716
REL_TOL = 0.1
ABS_TOL = {"px": 1e-4, "rad": 1e-12, "deg": 1e-5, "units": 1e-9, "": 1e-12}
PNP_THRESHOLD_PX = 3.0
EPIPOLAR_THRESHOLD_PX = 1.0
HOMOGRAPHY_THRESHOLD_PX = 3.0
ITERATIONS = 10_000
CONFIDENCE = 0.9999
#: OpenCV 5.1's USAC_ACCURATE (graph-cut local optimization) crashed the process in
#: findEssentialMat on 100,000 pairs: above this N the variant is left out of every two-view row.
USAC_ACCURATE_MAX_N = 10_000
DISTORTION = np.array([-0.2, 0.05, 0.001, -0.001, 0.01])  # k1, k2, p1, p2, k3


def _sizes(quick: bool) -> tuple[int, ...]:
    return tuple(n for n in SIZES if not quick or n <= QUICK_MAX_N)


def _time(fn, n: int, quick: bool) -> float:
    if n <= 1_000:
        return median_time(fn, quick=quick, repeat=15, warmup=1)
    return median_time(fn, quick=quick, repeat=3 if n <= 10_000 else 1, warmup=0)


def _measure(fn, error, n: int, quick: bool) -> tuple[float, float]:
    """(median time, error of one call's result); a call that raises has an infinite error."""
    try:
        result = fn()
    except Exception:  # a reference that refuses the input does not count
        return math.inf, math.inf
    return _time(fn, n, quick), float(error(result))


def _floor(fn, quick: bool) -> float:
    """The warm median time of a call on the smallest valid input (warm in quick mode too)."""
    return median_time(fn, quick=False, repeat=5 if quick else 15, warmup=2)


def _has_poselib() -> bool:
    try:
        import poselib  # noqa: F401
    except ImportError:
        return False
    return True


def _format_seconds(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def _row(operation, size, mine, references, unit, floor_s=None) -> Row:
    """One row: camgeo ``mine = (time, error)`` against the fastest reference as accurate."""
    camgeo_s, camgeo_error = mine
    bound = camgeo_error * (1.0 + REL_TOL) + ABS_TOL[unit]
    accurate = {k: v for k, v in references.items() if v[1] <= bound and math.isfinite(v[0])}
    if accurate:
        name = min(accurate, key=lambda k: accurate[k][0])
        label = f"{name} ({len(accurate)}/{len(references)} as accurate)"
    else:
        name = min(references, key=lambda k: (references[k][1], references[k][0]))
        label = f"{name} (none of {len(references)} as accurate: the most accurate)"
    floor = "its own floor" if floor_s is None else f"floor {_format_seconds(floor_s)}"
    reference_s, reference_error = references[name]
    return Row(
        operation,
        f"{size}; {floor}",
        camgeo_s,
        label,
        reference_s,
        camgeo_error,
        reference_error,
        unit,
    )


# --- Camera.project and Camera.backproject ------------------------------------------


def _project_ld(points: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """OpenCV's 5-coefficient pinhole projection in extended precision, shape (N, 2)."""
    p = points.astype(np.longdouble)
    k1, k2, p1, p2, k3 = dist.astype(np.longdouble)
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = K.astype(np.longdouble)
    return np.column_stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]])


def _camera_points(n: int, seed: int = SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.6, -0.45], [0.6, 0.45], (n, 2))
    depth = rng.uniform(2.0, 8.0, (n, 1))
    return np.column_stack([xy, np.ones(n)]) * depth


def _ray_angle(directions: np.ndarray, truth: np.ndarray) -> float:
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    cross = np.linalg.norm(np.cross(d, truth), axis=1)
    return float(np.max(np.arctan2(cross, np.sum(d * truth, axis=1))))


def bench_camera(quick: bool) -> list[Row]:
    """Camera.project and backproject (5 distortion coefficients) vs cv2, over N."""
    import cv2

    camera = create_camera(fx=500.0, image_size=(640, 480), distortion=DISTORTION)
    K, dist = np.asarray(camera.K), DISTORTION.copy()
    zero = np.zeros(3)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    floor_points = _camera_points(1)
    floor_project = _floor(lambda: camera.project(floor_points), quick)
    floor_pixels = np.asarray(_project_ld(floor_points, K, dist), dtype=np.float64)
    floor_backproject = _floor(lambda: camera.backproject(floor_pixels), quick)
    rows = []
    for n in _sizes(quick):
        points = _camera_points(n)
        truth_ld = _project_ld(points, K, dist)
        pixels = np.asarray(truth_ld, dtype=np.float64)
        pixels_cv = np.ascontiguousarray(pixels.reshape(-1, 1, 2))
        directions = points / np.linalg.norm(points, axis=1, keepdims=True)

        def pixel_error(found, truth_ld=truth_ld):
            return float(np.max(np.abs(np.asarray(found, dtype=np.longdouble) - truth_ld)))

        mine = _measure(
            lambda points=points: camera.project(points),
            lambda out: pixel_error(out[0]),
            n,
            quick,
        )
        theirs = {
            "cv2.projectPoints": _measure(
                lambda points=points: cv2.projectPoints(points, zero, zero, K, dist),
                lambda out: pixel_error(out[0].reshape(-1, 2)),
                n,
                quick,
            )
        }
        rows.append(_row("Camera.project", f"N={n:,}", mine, theirs, "px", floor_project))

        def normalized_error(out, directions=directions):
            xy = out.reshape(-1, 2)
            return _ray_angle(np.column_stack([xy, np.ones(len(xy))]), directions)

        mine = _measure(
            lambda pixels=pixels: camera.backproject(pixels),
            lambda out, directions=directions: _ray_angle(np.asarray(out[1]), directions),
            n,
            quick,
        )
        theirs = {
            "cv2.undistortPoints": _measure(
                lambda p=pixels_cv: cv2.undistortPoints(p, K, dist), normalized_error, n, quick
            ),
            "cv2.undistortPoints (criteria: 100 iterations, eps 1e-14)": _measure(
                lambda p=pixels_cv: cv2.undistortPoints(p, K, dist, None, None, None, criteria),
                normalized_error,
                n,
                quick,
            ),
        }
        rows.append(_row("Camera.backproject", f"N={n:,}", mine, theirs, "rad", floor_backproject))
    return rows


# --- find_camera_pose ----------------------------------------------------------------


def _degrees(pose, truth) -> float:
    return 180.0 if pose is None else float(np.degrees(pose.rotation_angle_to(truth)))


def _cv2_pose(ok, rvec, tvec):
    return Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel()) if ok else None


def _pnp_references(problem, clean: bool) -> dict:
    """name -> function() returning the pose (or None) on ``problem``."""
    import cv2

    points, pixels = problem.points_world, problem.pixels
    K = np.asarray(problem.camera.K)
    refs = {}
    if clean:
        for flag in ("ITERATIVE", "EPNP", "SQPNP"):
            code = getattr(cv2, f"SOLVEPNP_{flag}")
            refs[f"cv2.solvePnP {flag}"] = lambda code=code: _cv2_pose(
                *cv2.solvePnP(points, pixels, K, None, flags=code)
            )
    for flag in ("P3P", "AP3P"):
        code = getattr(cv2, f"SOLVEPNP_{flag}")

        def ransac(code=code):
            cv2.setRNGSeed(SEED)
            ok, rvec, tvec, _ = cv2.solvePnPRansac(
                points,
                pixels,
                K,
                None,
                iterationsCount=ITERATIONS,
                reprojectionError=PNP_THRESHOLD_PX,
                confidence=CONFIDENCE,
                flags=code,
            )
            return _cv2_pose(ok, rvec, tvec)

        refs[f"cv2.solvePnPRansac {flag}"] = ransac

    def magsac():
        cv2.setRNGSeed(SEED)
        params = cv2.UsacParams()
        params.sampler = cv2.SAMPLING_UNIFORM
        params.score = cv2.SCORE_METHOD_MAGSAC
        params.threshold = PNP_THRESHOLD_PX
        params.confidence = CONFIDENCE
        params.maxIterations = ITERATIONS
        params.loMethod = cv2.LOCAL_OPTIM_SIGMA
        ok, _, rvec, tvec, _ = cv2.solvePnPRansac(points, pixels, K, None, params=params)
        return _cv2_pose(ok, rvec, tvec)

    refs["cv2.solvePnPRansac USAC_MAGSAC"] = magsac
    if _has_poselib():
        import poselib

        fx, fy, cx, cy = (float(v) for v in np.asarray(problem.camera.model.params)[:4])
        width, height = problem.camera.image_size
        camera = {"model": "PINHOLE", "width": width, "height": height, "params": [fx, fy, cx, cy]}
        options = {"max_reproj_error": PNP_THRESHOLD_PX, "seed": SEED}

        def poselib_side():
            pose, _ = poselib.estimate_absolute_pose(pixels, points, camera, options, {})
            return Pose(pose.R, pose.t, project=True)

        refs["poselib.estimate_absolute_pose"] = poselib_side
    return refs


def _camgeo_pnp(problem):
    def call():
        result = find_camera_pose(
            problem.points_world,
            problem.pixels,
            problem.camera,
            threshold_px=PNP_THRESHOLD_PX,
            rng=SEED,
        )
        return result.cam_from_world if result.success else None

    return call


def bench_camera_pose(quick: bool) -> list[Row]:
    """find_camera_pose clean, 50 % and 80 % outliers vs cv2.solvePnP(Ransac) and PoseLib."""
    floor = _floor(_camgeo_pnp(make_pnp_problem(SEED, num_points=4)), quick)
    rows = []
    for rate in (0.0, 0.5, 0.8):
        for n in _sizes(quick):
            if round(n * (1.0 - rate)) < 6:  # too few inliers to find a pose from
                continue
            problem = make_pnp_problem(SEED, num_points=n, outlier_ratio=rate, noise_px=0.5)
            truth = problem.cam_from_world

            def error(pose, truth=truth):
                return _degrees(pose, truth)

            mine = _measure(_camgeo_pnp(problem), error, n, quick)
            theirs = {
                name: _measure(fn, error, n, quick)
                for name, fn in _pnp_references(problem, rate == 0.0).items()
            }
            size = f"N={n:,}, {rate:.0%} outliers"
            rows.append(_row("find_camera_pose", size, mine, theirs, "deg", floor))
    return rows


# --- two views -----------------------------------------------------------------------


def _noise_free(problem) -> tuple[np.ndarray, np.ndarray]:
    """The true inliers' pixels without noise in both images, each (M, 2)."""
    points = problem.points_cam1[problem.inlier_mask]
    model = problem.camera.model
    p1, _ = model.project(points)
    p2, _ = model.project(np.asarray(problem.cam2_from_cam1.apply(points)))
    return np.asarray(p1, dtype=np.float64), np.asarray(p2, dtype=np.float64)


def _homogeneous(x: np.ndarray) -> np.ndarray:
    return np.column_stack([x, np.ones(len(x))])


def _sampson_px(F, p1, p2) -> float:
    if F is None or not np.all(np.isfinite(F)):
        return math.inf
    x1, x2 = _homogeneous(p1), _homogeneous(p2)
    Fx1, Ftx2 = x1 @ np.asarray(F).T, x2 @ np.asarray(F)
    num = np.sum(x2 * Fx1, axis=1) ** 2
    den = Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2
    return float(np.median(np.sqrt(num / den)))


def _transfer_px(H, p1, p2) -> float:
    if H is None or not np.all(np.isfinite(H)):
        return math.inf
    y = _homogeneous(p1) @ np.asarray(H).T
    return float(np.median(np.linalg.norm(y[:, :2] / y[:, 2:] - p2, axis=1)))


def _poselib_camera(camera):
    fx, fy, cx, cy = (float(v) for v in np.asarray(camera.model.params)[:4])
    width, height = camera.image_size
    return {"model": "PINHOLE", "width": width, "height": height, "params": [fx, fy, cx, cy]}


def _essential_sides(problem):
    import cv2

    p1, p2, camera = problem.pixels1, problem.pixels2, problem.camera
    K = np.asarray(camera.K)

    def mine():
        result = find_essential_matrix(p1, p2, camera, threshold_px=EPIPOLAR_THRESHOLD_PX, rng=SEED)
        return result.cam2_from_cam1 if result.success else None

    def opencv(method):
        def run():
            cv2.setRNGSeed(SEED)
            e, mask = cv2.findEssentialMat(
                p1, p2, K, method=method, prob=CONFIDENCE, threshold=EPIPOLAR_THRESHOLD_PX
            )
            if e is None:
                return None
            _, r, t, _ = cv2.recoverPose(e[:3], p1, p2, K, mask=mask.copy())
            return Pose(r, t.ravel())

        return run

    refs = {
        f"cv2.findEssentialMat {name} + recoverPose": opencv(getattr(cv2, name))
        for name in ("RANSAC", "USAC_DEFAULT", "USAC_ACCURATE", "USAC_MAGSAC")
        if name != "USAC_ACCURATE" or len(p1) <= USAC_ACCURATE_MAX_N
    }
    if _has_poselib():
        import poselib

        pl_camera = _poselib_camera(camera)
        options = {"max_epipolar_error": EPIPOLAR_THRESHOLD_PX, "seed": SEED}

        def poselib_side():
            pose, _ = poselib.estimate_relative_pose(p1, p2, pl_camera, pl_camera, options, {})
            return Pose(pose.R, pose.t)

        refs["poselib.estimate_relative_pose"] = poselib_side
    return mine, refs


def _fundamental_sides(problem):
    import cv2

    p1, p2 = problem.pixels1, problem.pixels2

    def mine():
        result = find_fundamental_matrix(p1, p2, threshold_px=EPIPOLAR_THRESHOLD_PX, rng=SEED)
        return result.fundamental if result.success else None

    def opencv(method):
        def run():
            cv2.setRNGSeed(SEED)
            F, _ = cv2.findFundamentalMat(
                p1, p2, method, EPIPOLAR_THRESHOLD_PX, CONFIDENCE, ITERATIONS
            )
            return None if F is None else F[:3]

        return run

    refs = {
        f"cv2.findFundamentalMat {name}": opencv(getattr(cv2, name))
        for name in ("FM_RANSAC", "USAC_DEFAULT", "USAC_ACCURATE", "USAC_MAGSAC")
        if name != "USAC_ACCURATE" or len(p1) <= USAC_ACCURATE_MAX_N
    }
    if _has_poselib():
        import poselib

        options = {"max_epipolar_error": EPIPOLAR_THRESHOLD_PX, "seed": SEED}
        refs["poselib.estimate_fundamental"] = lambda: poselib.estimate_fundamental(
            p1, p2, options, {}
        )[0]
    return mine, refs


def _homography_sides(problem):
    import cv2

    p1, p2 = problem.pixels1, problem.pixels2

    def mine():
        result = find_homography(p1, p2, threshold_px=HOMOGRAPHY_THRESHOLD_PX, rng=SEED)
        return result.homography if result.success else None

    def opencv(method):
        def run():
            cv2.setRNGSeed(SEED)
            H, _ = cv2.findHomography(
                p1,
                p2,
                method,
                HOMOGRAPHY_THRESHOLD_PX,
                maxIters=ITERATIONS,
                confidence=CONFIDENCE,
            )
            return H

        return run

    refs = {
        f"cv2.findHomography {name}": opencv(getattr(cv2, name))
        for name in ("RANSAC", "RHO", "USAC_DEFAULT", "USAC_ACCURATE", "USAC_MAGSAC")
        if name != "USAC_ACCURATE" or len(p1) <= USAC_ACCURATE_MAX_N
    }
    if _has_poselib():
        import poselib

        options = {"max_reproj_error": HOMOGRAPHY_THRESHOLD_PX, "seed": SEED}
        refs["poselib.estimate_homography"] = lambda: poselib.estimate_homography(
            p1, p2, options, {}
        )[0]
    return mine, refs


#: operation -> (the sides' builder, the minimal count, degeneracy, unit, error(model, problem))
TWO_VIEW = {
    "find_essential_matrix + pose": (
        _essential_sides,
        6,
        "none",
        "deg",
        lambda pose, problem: _degrees(pose, problem.cam2_from_cam1),
    ),
    "find_fundamental_matrix": (
        _fundamental_sides,
        8,
        "none",
        "px",
        lambda F, problem: _sampson_px(F, *_noise_free(problem)),
    ),
    "find_homography": (
        _homography_sides,
        4,
        "planar",
        "px",
        lambda H, problem: _transfer_px(H, *_noise_free(problem)),
    ),
}


def bench_two_view(quick: bool) -> list[Row]:
    """E with its pose, F and H at 0 % and 50 % outliers vs OpenCV's variants and PoseLib."""
    rows = []
    for operation, (sides, minimal, degeneracy, unit, metric) in TWO_VIEW.items():
        smallest = make_two_view_problem(SEED, num_points=minimal, degeneracy=degeneracy)
        floor = _floor(sides(smallest)[0], quick)
        for rate in (0.0, 0.5):
            for n in _sizes(quick):
                if round(n * (1.0 - rate)) < minimal + 2:
                    continue
                problem = make_two_view_problem(
                    SEED, num_points=n, outlier_ratio=rate, noise_px=0.5, degeneracy=degeneracy
                )

                def error(model, problem=problem, metric=metric):
                    return metric(model, problem)

                mine, refs = sides(problem)
                mine = _measure(mine, error, n, quick)
                theirs = {name: _measure(fn, error, n, quick) for name, fn in refs.items()}
                size = f"N={n:,}, {rate:.0%} outliers"
                rows.append(_row(operation, size, mine, theirs, unit, floor))
    return rows


# --- triangulation -------------------------------------------------------------------


def bench_triangulation(quick: bool) -> list[Row]:
    """triangulate_points of two views (Observations built in the call) vs cv2.triangulatePoints."""
    import cv2

    def sides(problem):
        n = len(problem.pixels1)
        model = problem.camera.model
        cameras = [Camera(model), Camera(model, cam_from_world=problem.cam2_from_cam1)]
        point_idx = np.concatenate([np.arange(n), np.arange(n)])
        image_idx = np.repeat([0, 1], n)
        pixels = np.concatenate([problem.pixels1, problem.pixels2])

        def mine():
            observations = Observations(point_idx, image_idx, pixels)
            return triangulate_points(cameras, observations).points_world

        K = np.asarray(problem.camera.K)
        pose = problem.cam2_from_cam1
        P1 = K @ np.eye(3, 4)
        P2 = K @ np.column_stack([np.asarray(pose.rotation), np.asarray(pose.translation)])
        x1, x2 = np.ascontiguousarray(problem.pixels1.T), np.ascontiguousarray(problem.pixels2.T)

        def theirs():
            X = cv2.triangulatePoints(P1, P2, x1, x2)
            return (X[:3] / X[3]).T

        return mine, theirs

    floor = _floor(sides(make_two_view_problem(SEED, num_points=1))[0], quick)
    rows = []
    for n in _sizes(quick):
        problem = make_two_view_problem(SEED, num_points=n, noise_px=0.5)

        def error(points, problem=problem):
            return float(np.median(np.linalg.norm(points - problem.points_cam1, axis=1)))

        mine, theirs = sides(problem)
        mine = _measure(mine, error, n, quick)
        refs = {"cv2.triangulatePoints": _measure(theirs, error, n, quick)}
        rows.append(_row("triangulate_points, 2 views", f"N={n:,}", mine, refs, "units", floor))
    return rows


def bench_relative_pose(quick: bool) -> list[Row]:
    """recover_relative_pose of the true E vs cv2.recoverPose on the same E and pixels."""
    import cv2

    def sides(problem):
        p1, p2, camera = problem.pixels1, problem.pixels2, problem.camera
        essential = essential_from_pose(problem.cam2_from_cam1)
        K = np.asarray(camera.K)

        def mine():
            return recover_relative_pose(essential, p1, p2, camera).cam2_from_cam1

        def theirs():
            _, r, t, _ = cv2.recoverPose(essential, p1, p2, K)
            return Pose(r, t.ravel())

        return mine, theirs

    floor = _floor(sides(make_two_view_problem(SEED, num_points=1))[0], quick)
    rows = []
    for n in _sizes(quick):
        problem = make_two_view_problem(SEED, num_points=n, noise_px=0.5)

        def error(pose, problem=problem):
            return _degrees(pose, problem.cam2_from_cam1)

        mine, theirs = sides(problem)
        mine = _measure(mine, error, n, quick)
        refs = {"cv2.recoverPose": _measure(theirs, error, n, quick)}
        rows.append(_row("recover_relative_pose", f"N={n:,}", mine, refs, "deg", floor))
    return rows


# --- single items --------------------------------------------------------------------


def _exp_ld(rotvec: np.ndarray) -> np.ndarray:
    v = rotvec.astype(np.longdouble)
    t = np.sqrt(np.sum(v * v))
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]], dtype=np.longdouble)
    return np.eye(3, dtype=np.longdouble) + np.sin(t) / t * k + (1 - np.cos(t)) / t**2 * (k @ k)


def _max_error(found, truth) -> float:
    return float(
        np.max(np.abs(np.asarray(found, dtype=np.longdouble).reshape(truth.shape) - truth))
    )


def bench_single_items(quick: bool) -> list[Row]:
    """so3.exp and log of one rotation, Pose compose and apply of one point vs cv2, SciPy, NumPy."""
    import cv2
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(SEED)
    rotvec = rng.normal(0.0, 0.8, 3)
    rotvec_cv = rotvec.reshape(3, 1).copy()
    truth_exp = _exp_ld(rotvec)
    matrix = np.asarray(truth_exp, dtype=np.float64)
    truth_log = rotvec.astype(np.longdouble)

    def timed(fn, error):
        return _measure(fn, error, 1, quick)

    def exp_error(out):
        return _max_error(out, truth_exp)

    def log_error(out):
        return _max_error(out, truth_log)

    rows = [
        _row(
            "so3.exp",
            "one rotation vector",
            timed(lambda: so3.exp(rotvec), exp_error),
            {
                "cv2.Rodrigues": timed(lambda: cv2.Rodrigues(rotvec_cv)[0], exp_error),
                "scipy Rotation.from_rotvec().as_matrix()": timed(
                    lambda: Rotation.from_rotvec(rotvec).as_matrix(), exp_error
                ),
            },
            "",
        ),
        _row(
            "so3.log",
            "one rotation matrix",
            timed(lambda: so3.log(matrix), log_error),
            {
                "cv2.Rodrigues": timed(lambda: cv2.Rodrigues(matrix)[0], log_error),
                "scipy Rotation.from_matrix().as_rotvec()": timed(
                    lambda: Rotation.from_matrix(matrix).as_rotvec(), log_error
                ),
            },
            "rad",
        ),
    ]

    rotvec2, t1, t2 = rng.normal(0.0, 0.8, 3), rng.normal(size=3), rng.normal(size=3)
    R1, R2 = matrix, np.asarray(_exp_ld(rotvec2), dtype=np.float64)
    a, b = Pose(R1, t1), Pose(R2, t2)
    ld = np.longdouble
    truth_compose = np.column_stack([R1.astype(ld) @ R2.astype(ld), R1.astype(ld) @ t2 + t1])
    r1_cv, r2_cv = rotvec_cv, rotvec2.reshape(3, 1).copy()
    t1_cv, t2_cv = t1.reshape(3, 1).copy(), t2.reshape(3, 1).copy()

    def compose_error(out):
        rotation, translation = out
        return _max_error(np.column_stack([rotation, np.ravel(translation)]), truth_compose)

    def composed(pose):
        return np.asarray(pose.rotation), np.asarray(pose.translation)

    def compose_rt():
        r, t = cv2.composeRT(r2_cv, t2_cv, r1_cv, t1_cv)[:2]  # (r2, t2) first, then (r1, t1)
        return cv2.Rodrigues(r)[0], t

    rows.append(
        _row(
            "Pose compose (a @ b)",
            "one pose each",
            timed(lambda: a @ b, lambda out: compose_error(composed(out))),
            {
                "numpy (R1 @ R2, R1 @ t2 + t1)": timed(
                    lambda: (R1 @ R2, R1 @ t2 + t1), compose_error
                ),
                "cv2.composeRT (+ Rodrigues of the result)": timed(compose_rt, compose_error),
            },
            "",
        )
    )

    point = rng.normal(size=(1, 3)) + [0.0, 0.0, 5.0]
    truth_apply = point.astype(ld) @ R1.astype(ld).T + t1.astype(ld)

    def apply_error(out):
        return _max_error(out, truth_apply)

    rows.append(
        _row(
            "Pose.apply",
            "one point",
            timed(lambda: a.apply(point), apply_error),
            {"numpy (point @ R.T + t)": timed(lambda: point @ R1.T + t1, apply_error)},
            "units",
        )
    )
    return rows


BENCHMARKS = [
    bench_camera,
    bench_camera_pose,
    bench_two_view,
    bench_triangulation,
    bench_relative_pose,
    bench_single_items,
]

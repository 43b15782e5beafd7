"""Absolute pose: camgeo's solvers and RANSAC against OpenCV and PoseLib on the same inputs.

- P3P throughput: camgeo's Lambda Twist, batched over samples (one C++ call), against
  ``poselib.p3p`` and ``cv2.solveP3P`` (one sample per call, in a loop, as a
  Python RANSAC would call them). Error: the median over problems of the
  smallest rotation error of a solution to the ground truth (noise-free).
- EPnP and IPPE: camgeo on unprojected rays against ``cv2.solvePnP``
  (``SOLVEPNP_EPNP``, ``SOLVEPNP_IPPE``) on the pixels; 0.5 px noise; error:
  the median rotation error over seeds.
- SQPnP: camgeo's ``sqpnp`` (one C++ call) against ``cv2.solvePnP`` ``SOLVEPNP_SQPNP`` on
  the same rays (OpenCV gets them as normalized image points, K = I), 10, 100 and 1,000
  points, 0.5 px noise; error: the median rotation error over seeds.
- The outlier sweep (the issue's protocol): 1,000 correspondences, 0.5 px
  noise, 0 %, 10 %, 50 % and 80 % outliers, 10 seeds each, a 3 px
  threshold for everyone, success = rotation error < 1 degree. camgeo's
  engine alone (``ransac`` with ``AbsolutePoseEstimator``) and the whole
  ``find_camera_pose`` (RANSAC, then LM refinement through ``camgeo.optim``
  and the covariance) against ``cv2.solvePnPRansac`` (P3P with 10,000
  iterations and confidence 0.9999, and ``USAC_MAGSAC``) and
  ``poselib.estimate_absolute_pose`` (its defaults, which include a final
  bundle adjustment). The size column carries the success counts, the
  median inlier recall and the median translation error of both sides;
  the error columns the median rotation error in degrees. Times are
  medians over seeds of the median of repeated calls.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import Pose, create_camera
from camgeo.pose import AbsolutePoseEstimator, epnp, find_camera_pose, ippe, p3p, sqpnp
from camgeo.pose.solvers._p3p import p3p_kernel
from camgeo.robust import ransac
from camgeo.testing import make_scene, random_pose

THRESHOLD_PX = 3.0


def _p3p_problems(num: int, seed: int = 20240611):
    rng = np.random.default_rng(seed)
    truth = random_pose(rng, (num,), translation_scale=0.5)
    rotation = np.asarray(truth.rotation)
    translation = np.asarray(truth.translation) + [0.0, 0.0, 6.0]
    points = rng.uniform(-1.0, 1.0, (num, 3, 3))
    points_cam = np.einsum("sij,snj->sni", rotation, points) + translation[:, None]
    rays = points_cam / np.linalg.norm(points_cam, axis=-1, keepdims=True)
    return rotation, translation, points, rays


def _min_rotation_error(rotation_true, candidates) -> float:
    if not candidates:
        return np.inf
    return min(
        float(np.arccos(np.clip((np.trace(rotation_true.T @ r) - 1.0) / 2.0, -1.0, 1.0)))
        for r in candidates
    )


def bench_p3p(quick: bool) -> list[Row]:
    """P3P on S problems: camgeo batched (C++) vs poselib.p3p and cv2.solveP3P in a loop."""
    import cv2
    import poselib

    num = 200 if quick else 10_000
    rotation, _, points, rays = _p3p_problems(num)
    loop = {"repeat": 3, "warmup": 1}
    normalized = [np.ascontiguousarray(r[:, :2] / r[:, 2:]) for r in rays]
    points_c = [np.ascontiguousarray(p) for p in points]
    rays_c = [np.ascontiguousarray(r) for r in rays]
    eye = np.eye(3)

    def camgeo_kernel():
        return p3p_kernel(rays, points)

    def camgeo_public():
        return p3p(rays, points)

    def poselib_loop():
        return [poselib.p3p(r, p) for r, p in zip(rays_c, points_c, strict=True)]

    def cv2_loop():
        return [
            cv2.solveP3P(p, m, eye, None, flags=cv2.SOLVEPNP_P3P)
            for p, m in zip(points_c, normalized, strict=True)
        ]

    t_kernel = median_time(camgeo_kernel, quick=quick)
    t_public = median_time(camgeo_public, quick=quick)
    t_poselib = median_time(poselib_loop, quick=quick, **loop)
    t_cv2 = median_time(cv2_loop, quick=quick, **loop)

    models, valid = camgeo_kernel()
    e_camgeo = np.median(
        [_min_rotation_error(rotation[s], list(models[s][valid[s]][:, :, :3])) for s in range(num)]
    )
    e_poselib = np.median(
        [
            _min_rotation_error(rotation[s], [c.R for c in sols])
            for s, sols in enumerate(poselib_loop())
        ]
    )
    cv2_out = cv2_loop()
    e_cv2 = np.median(
        [
            _min_rotation_error(rotation[s], [cv2.Rodrigues(v)[0] for v in out[1]])
            for s, out in enumerate(cv2_out)
        ]
    )
    size = f"S={num:,} problems"
    return [
        Row(
            "p3p (Lambda Twist), p3p_kernel",
            size,
            t_kernel,
            "poselib.p3p, loop",
            t_poselib,
            e_camgeo,
            e_poselib,
            "rad",
        ),
        Row(
            "p3p (Lambda Twist), p3p()",
            size,
            t_public,
            "poselib.p3p, loop",
            t_poselib,
            e_camgeo,
            e_poselib,
            "rad",
        ),
        Row(
            "p3p (Lambda Twist), p3p_kernel",
            size,
            t_kernel,
            "cv2.solveP3P (P3P), loop",
            t_cv2,
            e_camgeo,
            e_cv2,
            "rad",
        ),
    ]


def _pnp_inputs(seed: int, num: int, planar: bool, noise_px: float = 0.5):
    scene = make_scene(seed, num_points=num, num_cameras=1, noise_px=noise_px, planar=planar)
    obs = scene.observations
    camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
    return scene, scene.points_world[obs.point_idx], obs.pixels, camera


def _time_and_error(ours, theirs, truth, quick, lists) -> None:
    """Append the times and rotation errors of camgeo's solver and cv2.solvePnP to ``lists``."""
    t_c, t_r, e_c, e_r = lists
    t_c.append(median_time(ours, quick=quick))
    t_r.append(median_time(theirs, quick=quick))
    e_c.append(float(ours().cam_from_world.rotation_angle_to(truth)))
    _, rvec, tvec = theirs()
    e_r.append(float(Pose.from_rvec_tvec(rvec[:, 0], tvec[:, 0]).rotation_angle_to(truth)))


def bench_epnp_ippe(quick: bool) -> list[Row]:
    """EPnP and IPPE on unprojected rays vs cv2.solvePnP on the pixels."""
    import cv2

    num = 100 if quick else 1_000
    seeds = range(1 if quick else 5)
    rows = []
    for name, solver, flag, planar in (
        ("epnp", epnp, cv2.SOLVEPNP_EPNP, False),
        ("ippe", ippe, cv2.SOLVEPNP_IPPE, True),
    ):
        t_c, t_r, e_c, e_r = [], [], [], []
        for seed in seeds:
            scene, points, pixels, camera = _pnp_inputs(seed, num, planar)
            truth = scene.cams_from_world[0]

            def ours(points=points, pixels=pixels, camera=camera, solver=solver):
                rays, _ = camera.model.unproject(pixels)
                return solver(rays, points)

            def theirs(points=points, pixels=pixels, scene=scene, flag=flag):
                return cv2.solvePnP(points, pixels, scene.K, None, flags=flag)

            _time_and_error(ours, theirs, truth, quick, (t_c, t_r, e_c, e_r))
        rows.append(
            Row(
                f"{name} (rays from unproject, included)",
                f"N={num:,}, 0.5 px noise{', planar' if planar else ''}",
                float(np.median(t_c)),
                f"cv2.solvePnP {'SOLVEPNP_EPNP' if name == 'epnp' else 'SOLVEPNP_IPPE'}",
                float(np.median(t_r)),
                float(np.median(e_c)),
                float(np.median(e_r)),
                "rad",
            )
        )
    return rows


def bench_sqpnp(quick: bool) -> list[Row]:
    """SQPnP: camgeo's sqpnp vs cv2.solvePnP SOLVEPNP_SQPNP on the same rays."""
    import cv2

    rows = []
    for num in (10, 100) if quick else (10, 100, 1_000):
        t_c, t_r, e_c, e_r = [], [], [], []
        for seed in range(1 if quick else 5):
            scene, points, pixels, camera = _pnp_inputs(seed, num, False)
            truth = scene.cams_from_world[0]
            rays = np.asarray(camera.model.unproject(pixels)[0])
            normalized = np.ascontiguousarray(rays[:, :2] / rays[:, 2:])
            eye = np.eye(3)

            def ours(rays=rays, points=points):
                return sqpnp(rays, points)

            def theirs(normalized=normalized, points=points, eye=eye):
                return cv2.solvePnP(points, normalized, eye, None, flags=cv2.SOLVEPNP_SQPNP)

            _time_and_error(ours, theirs, truth, quick, (t_c, t_r, e_c, e_r))
        rows.append(
            Row(
                "sqpnp (on rays)",
                f"N={num:,}, 0.5 px noise",
                float(np.median(t_c)),
                "cv2.solvePnP SOLVEPNP_SQPNP",
                float(np.median(t_r)),
                float(np.median(e_c)),
                float(np.median(e_r)),
                "rad",
            )
        )
    return rows


def _camgeo_engine(points, pixels, camera, seed):
    estimator = AbsolutePoseEstimator.from_camera(points, pixels, camera)
    result = ransac(estimator, THRESHOLD_PX, rng=seed)
    pose = estimator.pose(result.model) if result.success else None
    return pose, result.inlier_mask


def _camgeo_find(points, pixels, camera, seed):
    result = find_camera_pose(
        points, pixels, camera, method="p3p_ransac", threshold_px=THRESHOLD_PX, rng=seed
    )
    return result.cam_from_world, result.inlier_mask


def _opencv(flag):
    import cv2

    def run(points, pixels, camera, seed):
        cv2.setRNGSeed(seed)
        K = np.asarray(camera.K)
        if flag == "magsac":
            params = cv2.UsacParams()
            params.sampler = cv2.SAMPLING_UNIFORM
            params.score = cv2.SCORE_METHOD_MAGSAC
            params.threshold = THRESHOLD_PX
            params.confidence = 0.9999
            params.maxIterations = 10_000
            params.loMethod = cv2.LOCAL_OPTIM_SIGMA
            ok, _, rvec, tvec, inliers = cv2.solvePnPRansac(points, pixels, K, None, params=params)
        else:
            ok, rvec, tvec, inliers = cv2.solvePnPRansac(
                points,
                pixels,
                K,
                None,
                iterationsCount=10_000,
                reprojectionError=THRESHOLD_PX,
                confidence=0.9999,
                flags=cv2.SOLVEPNP_P3P,
            )
        mask = np.zeros(len(points), dtype=bool)
        if not ok or inliers is None:
            return None, mask
        mask[inliers.ravel()] = True
        return Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel()), mask

    return run


def _poselib(points, pixels, camera, seed):
    import poselib

    fx, fy, cx, cy = (float(v) for v in np.asarray(camera.model.params)[:4])
    width, height = camera.image_size
    camera_dict = {"model": "PINHOLE", "width": width, "height": height, "params": [fx, fy, cx, cy]}
    pose, info = poselib.estimate_absolute_pose(
        pixels, points, camera_dict, {"max_reproj_error": THRESHOLD_PX, "seed": seed}, {}
    )
    return Pose(pose.R, pose.t, project=True), np.asarray(info["inliers"], dtype=bool)


def _sweep_side(run, inputs, quick):
    times, rot, trans, recall, ok = [], [], [], [], 0
    for seed, (scene, points, pixels, camera) in inputs:

        def call(points=points, pixels=pixels, camera=camera, seed=seed):
            return run(points, pixels, camera, seed)

        times.append(median_time(call, quick=quick, repeat=5, warmup=1))
        pose, mask = run(points, pixels, camera, seed)
        truth = scene.cams_from_world[0]
        inlier = ~scene.is_outlier
        recall.append(float(np.mean(mask[inlier])))
        if pose is None:
            rot.append(180.0)
            trans.append(np.inf)
            continue
        rot.append(float(np.degrees(pose.rotation_angle_to(truth))))
        trans.append(float(pose.translation_distance_to(truth)))
        ok += rot[-1] < 1.0
    return {
        "time": float(np.median(times)),
        "rot": float(np.median(rot)),
        "trans": float(np.median(trans)),
        "recall": float(np.median(recall)),
        "ok": ok,
    }


def bench_outlier_sweep(quick: bool) -> list[Row]:
    """PnP with 0-80 % outliers: camgeo vs cv2.solvePnPRansac and poselib, same inputs."""
    num = 200 if quick else 1_000
    seeds = range(1 if quick else 10)
    rates = (0.5,) if quick else (0.0, 0.1, 0.5, 0.8)
    references = {
        "poselib.estimate_absolute_pose": _poselib,
        "cv2.solvePnPRansac P3P, 10k iterations": _opencv("p3p"),
        "cv2.solvePnPRansac USAC_MAGSAC": _opencv("magsac"),
    }
    rows = []
    for rate in rates:
        inputs = []
        for seed in seeds:
            scene = make_scene(
                seed, num_points=num, num_cameras=1, noise_px=0.5, outlier_ratio=rate or 0.0
            )
            obs = scene.observations
            camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
            inputs.append((seed, (scene, scene.points_world[obs.point_idx], obs.pixels, camera)))
        mine = {
            "engine (ransac + AbsolutePoseEstimator)": _sweep_side(_camgeo_engine, inputs, quick),
            "find_camera_pose (ransac, LM refine, covariance)": _sweep_side(
                _camgeo_find, inputs, quick
            ),
        }
        theirs = {name: _sweep_side(run, inputs, quick) for name, run in references.items()}
        for label, c in mine.items():
            for name, r in theirs.items():
                size = (
                    f"N={num:,}, {rate:.0%} out, {len(seeds)} seeds; ok {c['ok']}/{r['ok']}; "
                    f"recall {c['recall']:.3f}/{r['recall']:.3f}; "
                    f"trans {c['trans']:.1e}/{r['trans']:.1e}"
                )
                rows.append(
                    Row(f"PnP {label}", size, c["time"], name, r["time"], c["rot"], r["rot"], "deg")
                )
    return rows


BENCHMARKS = [bench_p3p, bench_epnp_ippe, bench_sqpnp, bench_outlier_sweep]

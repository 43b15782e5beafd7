"""Absolute pose on the real T-LESS scene: camgeo against OpenCV and PoseLib, accuracy first.

The data: ``tless-pnp-scene`` (688 network-predicted 2D-3D matches of one object, K and the
ground-truth pose; only ~21 % of the matches reproject within 2 px of the truth), found
through ``CAMGEO_DATA`` (``camgeo.testing.data``); the benchmark is skipped without it.
The sweep: thresholds 2, 3, 5 and 8 px, 10 seeds each (``--quick``: 2 px, one seed), for
``find_camera_pose``, ``cv2.solvePnPRansac`` with ``USAC_MAGSAC``, with P3P, with P3P
followed by ``solvePnP`` ITERATIVE on its inliers (as OpenCV users refine), with
ITERATIVE, and ``poselib.estimate_absolute_pose``. One row per reference and threshold,
and one over all 40 runs: the error columns give the median rotation error (degrees)
against the truth, the size column the median ADD (mm: the mean distance between the
model points under the truth and under the estimate) of both sides. Times are medians
over the runs.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import Pose, create_camera
from camgeo.pose import find_camera_pose
from camgeo.testing.data import data_path, has_data

THRESHOLDS_PX = (2.0, 3.0, 5.0, 8.0)
SEEDS = 10
FILE = ("tless-pnp-scene", "pnp_scene_from_tless.txt")


def load_tless():
    """``(K (3, 3), truth Pose, pixels (N, 2), points (N, 3) in mm)`` of the T-LESS scene."""
    lines = data_path(*FILE).read_text().split("\n")
    K = np.array([[float(v) for v in lines[i].split()] for i in (1, 2, 3)])
    rt = np.array([[float(v) for v in lines[i].split()] for i in (5, 6, 7)])
    n = int(lines[8])
    rows = np.array([[float(v) for v in line.split()] for line in lines[9 : 9 + n]])
    pixels, points = np.ascontiguousarray(rows[:, :2]), np.ascontiguousarray(rows[:, 2:5])
    return K, Pose(rt[:, :3], rt[:, 3], project=True), pixels, points


def _camgeo(loss):
    def run(K, pixels, points, threshold, seed):
        camera = create_camera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
        result = find_camera_pose(
            points, pixels, camera, threshold_px=threshold, loss=loss, rng=seed
        )
        return result.cam_from_world if result.success else None

    return run


def _opencv(kind):
    import cv2

    def run(K, pixels, points, threshold, seed):
        cv2.setRNGSeed(seed)
        if kind == "magsac":
            params = cv2.UsacParams()
            params.sampler = cv2.SAMPLING_UNIFORM
            params.score = cv2.SCORE_METHOD_MAGSAC
            params.threshold = threshold
            params.confidence = 0.9999
            params.maxIterations = 10_000
            params.loMethod = cv2.LOCAL_OPTIM_SIGMA
            ok, _, rvec, tvec, inliers = cv2.solvePnPRansac(points, pixels, K, None, params=params)
        else:
            flag = cv2.SOLVEPNP_ITERATIVE if kind == "iterative" else cv2.SOLVEPNP_P3P
            ok, rvec, tvec, inliers = cv2.solvePnPRansac(
                points,
                pixels,
                K,
                None,
                iterationsCount=10_000,
                reprojectionError=threshold,
                confidence=0.9999,
                flags=flag,
            )
            if ok and kind == "p3p+iterative" and inliers is not None:
                idx = inliers.ravel()
                ok, rvec, tvec = cv2.solvePnP(
                    points[idx], pixels[idx], K, None, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE
                )
        return Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel()) if ok else None

    return run


def _poselib(K, pixels, points, threshold, seed):
    import poselib

    camera = {"model": "PINHOLE", "width": 640, "height": 480, "params": [K[0, 0], K[1, 1]]}
    camera["params"] += [K[0, 2], K[1, 2]]
    pose, _ = poselib.estimate_absolute_pose(
        pixels, points, camera, {"max_reproj_error": threshold, "seed": seed}, {}
    )
    return Pose(pose.R, pose.t, project=True)


def _errors(pose, truth, points):
    """Rotation error (degrees) and ADD (mm) of ``pose`` against ``truth``; 180, inf if None."""
    if pose is None:
        return 180.0, float("inf")
    rotation = float(np.degrees(pose.rotation_angle_to(truth)))
    add = float(np.mean(np.linalg.norm(pose.apply(points) - truth.apply(points), axis=1)))
    return rotation, add


def _side(run, data, thresholds, seeds, quick):
    """Per threshold: the (time s, rotation deg, ADD mm) of each seed."""
    K, truth, pixels, points = data
    out = {}
    for threshold in thresholds:
        runs = []
        for seed in seeds:

            def call(threshold=threshold, seed=seed):
                return run(K, pixels, points, threshold, seed)

            seconds = median_time(call, quick=quick, repeat=3, warmup=1)
            runs.append((seconds, *_errors(call(), truth, points)))
        out[threshold] = np.array(runs)
    return out


def bench_tless_sweep(quick: bool) -> list[Row]:
    """find_camera_pose vs OpenCV and PoseLib on the T-LESS scene, 2-8 px, 10 seeds each."""
    if not has_data(*FILE):
        return []
    data = load_tless()
    thresholds = THRESHOLDS_PX[:1] if quick else THRESHOLDS_PX
    seeds = range(1 if quick else SEEDS)
    references = {
        "cv2.solvePnPRansac USAC_MAGSAC": _opencv("magsac"),
        "cv2.solvePnPRansac P3P": _opencv("p3p"),
        "cv2.solvePnPRansac P3P + solvePnP ITERATIVE": _opencv("p3p+iterative"),
        "cv2.solvePnPRansac ITERATIVE": _opencv("iterative"),
        "poselib.estimate_absolute_pose": _poselib,
    }
    ours = {
        "PnP find_camera_pose, T-LESS": _side(_camgeo("linear"), data, thresholds, seeds, quick),
        "PnP find_camera_pose loss='sigma_consensus', T-LESS": _side(
            _camgeo("sigma_consensus"), data, thresholds, seeds, quick
        ),
    }
    rows = []
    for name, run in references.items():
        theirs = _side(run, data, thresholds, seeds, quick)
        rows += _rows(ours, name, theirs, thresholds)
    return rows


def _rows(ours, name, theirs, thresholds) -> list[Row]:
    """Each camgeo variant against one reference: a row per threshold and one over all."""
    rows = []
    for operation, mine in ours.items():
        groups = [(f"{t:g} px", [t]) for t in thresholds]
        if len(thresholds) > 1:
            groups.append((f"{', '.join(f'{t:g}' for t in thresholds)} px", list(thresholds)))
        for label, keys in groups:
            c = np.concatenate([mine[t] for t in keys])
            r = np.concatenate([theirs[t] for t in keys])
            size = (
                f"T-LESS, {label}, {len(c)} runs; "
                f"ADD {np.median(c[:, 2]):.2f}/{np.median(r[:, 2]):.2f} mm"
            )
            rows.append(
                Row(
                    operation,
                    size,
                    float(np.median(c[:, 0])),
                    name,
                    float(np.median(r[:, 0])),
                    float(np.median(c[:, 1])),
                    float(np.median(r[:, 1])),
                    "deg",
                )
            )
    return rows


BENCHMARKS = [bench_tless_sweep]

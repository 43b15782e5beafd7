"""Rotations and poses: camgeo against OpenCV and SciPy on the same inputs.

Rodrigues (rotation vector <-> matrix): camgeo's vectorized NumPy path against
``cv2.Rodrigues`` called in a Python loop (OpenCV takes one rotation per call)
and against ``scipy.spatial.transform.Rotation``, which is vectorized.

Ground truth, for the accuracy columns: the rotation vectors are drawn in
float64 (random axes, angles uniform in [0, pi)); their matrices are evaluated
in extended precision (``np.longdouble``, 64-bit mantissa on x86) with the
closed form ``I + sin(t)/t K + 2 (sin(t/2)/t)^2 K^2``, which has no
cancellation and so is exact to ~1e-19 there. ``exp`` is scored against those
matrices; ``log`` takes them rounded to float64 and is scored against the
rotation vectors they came from, so every library also carries the ~1e-16
that the rounding of its input costs.
"""

from __future__ import annotations

import gc
import time

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled
from camgeo.lie import Pose, so3


def _rodrigues_inputs(n: int, seed: int = 20240611):
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rotvecs = axes * rng.uniform(0.0, np.pi, size=(n, 1))
    exact = rotvecs.astype(np.longdouble)
    angle = np.sqrt(np.sum(exact * exact, axis=1))
    safe = np.where(angle > 0, angle, 1)
    sinc = np.where(angle > 0, np.sin(safe) / safe, 1)
    cosc = np.where(angle > 0, 2 * (np.sin(safe / 2) / safe) ** 2, 0.5)
    x, y, z = exact.T
    hat = np.zeros((n, 3, 3), dtype=np.longdouble)
    hat[:, 0, 1], hat[:, 0, 2], hat[:, 1, 2] = -z, y, -x
    hat[:, 1, 0], hat[:, 2, 0], hat[:, 2, 1] = z, -y, x
    matrices = np.eye(3) + sinc[:, None, None] * hat + cosc[:, None, None] * (hat @ hat)
    return rotvecs, matrices


def _max_error(result, truth) -> float:
    return float(np.max(np.abs(np.asarray(result, dtype=np.longdouble) - truth)))


def bench_rodrigues(quick: bool) -> list[Row]:
    """exp and log of N rotations: camgeo vs cv2.Rodrigues (loop) and SciPy Rotation."""
    import cv2
    from scipy.spatial.transform import Rotation

    n = 1_000 if quick else 100_000
    size = f"N={n:,}"
    rotvecs, matrices_exact = _rodrigues_inputs(n)
    matrices = matrices_exact.astype(np.float64)
    rotvecs_cv = [np.ascontiguousarray(r.reshape(3, 1)) for r in rotvecs]
    matrices_cv = [np.ascontiguousarray(m) for m in matrices]
    loop = {"repeat": 3, "warmup": 1}  # 100,000 OpenCV calls take a while

    def cv2_exp():
        return np.stack([cv2.Rodrigues(r)[0] for r in rotvecs_cv])

    def cv2_log():
        return np.stack([cv2.Rodrigues(m)[0][:, 0] for m in matrices_cv])

    def scipy_exp():
        return Rotation.from_rotvec(rotvecs).as_matrix()

    def scipy_log():
        return Rotation.from_matrix(matrices).as_rotvec()

    def camgeo_exp():
        return so3.exp(rotvecs)

    def camgeo_log():
        return so3.log(matrices)

    def camgeo_log_unchecked():
        return so3.log(matrices, assume_valid=True)

    def scipy_log_unchecked():
        return Rotation.from_matrix(matrices, assume_valid=True).as_rotvec()

    exp_s = median_time(camgeo_exp, quick=quick)
    log_s = median_time(camgeo_log, quick=quick)
    exp_error = _max_error(camgeo_exp(), matrices_exact)
    log_error = _max_error(camgeo_log(), rotvecs)
    unit = "max abs error"
    exp_op, log_op = "so3.exp (rotvec -> matrix)", "so3.log (matrix -> rotvec)"
    return [
        Row(
            exp_op,
            size,
            exp_s,
            "cv2.Rodrigues, Python loop",
            median_time(cv2_exp, quick=quick, **loop),
            exp_error,
            _max_error(cv2_exp(), matrices_exact),
            unit,
        ),
        Row(
            exp_op,
            size,
            exp_s,
            "scipy Rotation.from_rotvec().as_matrix()",
            median_time(scipy_exp, quick=quick),
            exp_error,
            _max_error(scipy_exp(), matrices_exact),
            unit,
        ),
        Row(
            log_op,
            size,
            log_s,
            "cv2.Rodrigues, Python loop",
            median_time(cv2_log, quick=quick, **loop),
            log_error,
            _max_error(cv2_log(), rotvecs),
            unit,
        ),
        Row(
            log_op + ", rotation check on",
            size,
            log_s,
            "scipy Rotation.from_matrix().as_rotvec()",
            median_time(scipy_log, quick=quick),
            log_error,
            _max_error(scipy_log(), rotvecs),
            unit,
        ),
        Row(
            log_op + ", assume_valid=True",
            size,
            median_time(camgeo_log_unchecked, quick=quick),
            "scipy Rotation.from_matrix(assume_valid=True).as_rotvec()",
            median_time(scipy_log_unchecked, quick=quick),
            _max_error(camgeo_log_unchecked(), rotvecs),
            _max_error(scipy_log_unchecked(), rotvecs),
            unit,
        ),
    ]


def bench_pose_apply(quick: bool) -> list[Row]:
    """Pose.apply on N points against plain NumPy: ``points @ R.T + t`` and ``(R @ P.T).T + t``.

    The first is how the product is usually written; the second is the same
    product in the order BLAS serves best, the floor for any implementation.
    Accuracy: max abs error against the product in extended precision.
    ``Pose.apply`` validates its input (shape, finite values) by default; the
    ``check_finite=False`` rows skip the finite check, as trusted inner loops may.
    """
    n = 10_000 if quick else 1_000_000
    rng = np.random.default_rng(7)
    pose = Pose.from_rvec_tvec(rng.normal(size=3), rng.normal(size=3))
    points = rng.normal(size=(n, 3))
    rotation, translation = pose.rotation, pose.translation
    exact = points.astype(np.longdouble) @ rotation.T.astype(np.longdouble) + translation
    references = {
        "numpy points @ R.T + t": lambda: points @ rotation.T + translation,
        "numpy (R @ points.T).T + t": lambda: (rotation @ points.T).T + translation,
    }
    rows = []
    for label, kwargs in (
        ("Pose.apply", {}),
        ("Pose.apply, check_finite=False", {"check_finite": False}),
    ):
        for name, reference in references.items():
            mine = median_time(lambda kwargs=kwargs: pose.apply(points, **kwargs), quick=quick)
            rows.append(
                Row(
                    operation=label,
                    size=f"N={n:,}",
                    camgeo_s=mine,
                    reference=name,
                    reference_s=median_time(reference, quick=quick),
                    camgeo_error=_max_error(pose.apply(points, **kwargs), exact),
                    reference_error=_max_error(reference(), exact),
                    error_unit="abs",
                )
            )
    return rows


def per_call_time(fn, *, quick: bool, calls: int = 2_000, repeat: int = 25) -> float:
    """Seconds per call of ``fn()``: the least over ``repeat`` loops of ``calls`` calls.

    For calls of about a microsecond, where one timed call is mostly the timer's own
    cost and a shared machine's interruptions only ever add time: the minimum of many
    loops is the stable figure. Garbage collection is paused; ``quick`` runs one short loop.
    """
    if quick:
        calls, repeat = 10, 1
    fn()
    best = float("inf")
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            best = min(best, (time.perf_counter() - start) / calls)
    finally:
        if enabled:
            gc.enable()
    return best


def _generic(fn):
    """``fn`` on the array-API path (the single-item kernels switched off)."""

    def call():
        with _compiled.references():
            return fn()

    return call


def _camera_cases(cv2, rotvec, translation):
    """Camera.project of one point against cv2.projectPoints, for 0, 5 and 14 coefficients.

    Accuracy: the pixel error (px) against the projection in extended precision.
    """
    from camgeo.camera import create_camera

    point = np.array([[0.1, -0.2, 1.5]])
    cases = []
    for distortion in ((), (-0.2, 0.05, 1e-3, -2e-3, 0.01), (-0.2, 0.05, 1e-3, -2e-3, 0.01,
                       0.02, -0.01, 5e-3, 1e-3, -1e-3, 2e-3, -2e-3, 0.01, -0.02)):  # fmt: skip
        camera = create_camera(
            fx=600.0,
            image_size=(640, 480),
            distortion=distortion,
            cam_from_world=Pose.from_rvec_tvec(rotvec, translation),
        )
        K, dist = np.asarray(camera.K), np.asarray(distortion) if distortion else None
        truth = _projection_exact(point, pose=camera.cam_from_world, K=K, distortion=distortion)
        cases.append(
            (
                f"Camera.project, 1 point, {len(distortion)} coefficients",
                lambda camera=camera: camera.project(point)[0],
                truth,
                [
                    (
                        "cv2.projectPoints",
                        lambda K=K, dist=dist: cv2.projectPoints(
                            point, rotvec, translation, K, dist
                        )[0].reshape(-1, 2),
                    )
                ],
            )
        )
    return cases


def _projection_exact(points, *, pose, K, distortion):
    """OpenCV's projection in extended precision (np.longdouble), (N, 2)."""
    ld = np.longdouble
    cam = points.astype(ld) @ pose.rotation.T.astype(ld) + pose.translation.astype(ld)
    x, y = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
    k = np.zeros(14, dtype=ld)
    k[: len(distortion)] = distortion
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y = k
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r2 * r2
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + s3 * r2 + s4 * r2 * r2
    cx_, sx_ = np.cos(tau_x), np.sin(tau_x)
    cy_, sy_ = np.cos(tau_y), np.sin(tau_y)
    w = sy_ * xd - sx_ * cy_ * yd + cx_ * cy_
    xd, yd = cx_ * xd / w, (-sx_ * sy_ * xd + cy_ * yd) / w
    u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
    return np.stack([u, K[1, 1] * yd + K[1, 2]], axis=-1)


def bench_single_items(quick: bool) -> list[Row]:
    """One item: so3.exp/log, Pose compose/inverse/apply/from_rvec_tvec, Camera.project.

    camgeo's single-item fast path (and, as the "generic path" rows, the array-API
    path it replaces, timed inside ``_compiled.references()``, whose switch costs
    about a microsecond) against ``cv2.Rodrigues``, SciPy ``Rotation`` and plain
    NumPy, and ``Camera.project`` of one point against ``cv2.projectPoints``, on the
    same float64 inputs. Per-call times are the least of many loops
    (``per_call_time``). Accuracy: max abs error against extended precision (pixels
    for the projections).
    """
    import cv2
    from scipy.spatial.transform import Rotation

    rotvecs, matrices_exact = _rodrigues_inputs(2)
    rotvec, rotvec2 = rotvecs
    matrix = matrices_exact[0].astype(np.float64)
    exact_exp = matrices_exact[0]
    pose = Pose.from_rvec_tvec(rotvec, np.array([0.1, -0.2, 2.0]))
    other = Pose.from_rvec_tvec(rotvec2, np.array([-0.3, 0.4, 1.0]))
    rotation, translation = pose.rotation, pose.translation
    r2, t2 = other.rotation, other.translation
    t = translation
    points = np.random.default_rng(3).normal(size=(4, 3))
    exact_apply = points.astype(np.longdouble) @ rotation.T.astype(np.longdouble) + translation
    exact_compose = rotation.astype(np.longdouble) @ r2.astype(np.longdouble)
    cases = [
        ("so3.exp", lambda: so3.exp(rotvec), exact_exp, [
            ("cv2.Rodrigues", lambda: cv2.Rodrigues(rotvec)[0]),
            ("scipy Rotation.from_rotvec().as_matrix()",
             lambda: Rotation.from_rotvec(rotvec).as_matrix()),
        ]),
        ("so3.log", lambda: so3.log(matrix), rotvec.astype(np.longdouble), [
            ("cv2.Rodrigues", lambda: cv2.Rodrigues(matrix)[0][:, 0]),
            ("scipy Rotation.from_matrix().as_rotvec()",
             lambda: Rotation.from_matrix(matrix).as_rotvec()),
        ]),
        ("Pose.from_rvec_tvec", lambda: Pose.from_rvec_tvec(rotvec, translation).rotation,
         exact_exp, [("cv2.Rodrigues", lambda: cv2.Rodrigues(rotvec)[0])]),
        ("Pose @ Pose", lambda: (pose @ other).rotation, exact_compose, [
            ("numpy R1 @ R2, R1 @ t2 + t1", lambda: (rotation @ r2, rotation @ t2 + t)[0]),
        ]),
        ("Pose.inverse", lambda: pose.inverse().rotation, rotation.T.astype(np.longdouble), [
            ("numpy R.T, -(R.T @ t)", lambda: (rotation.T, -(rotation.T @ translation))[0]),
        ]),
        ("Pose.apply, 4 points", lambda: pose.apply(points), exact_apply, [
            ("numpy points @ R.T + t", lambda: points @ rotation.T + translation),
        ]),
    ]  # fmt: skip
    cases += _camera_cases(cv2, rotvec, translation)
    rows = []
    for operation, mine, truth, references in cases:
        for label, fn in ((operation, mine), (f"{operation}, generic path", _generic(mine))):
            camgeo_s = per_call_time(fn, quick=quick)
            for name, reference in references:
                rows.append(
                    Row(
                        operation=label,
                        size="one item",
                        camgeo_s=camgeo_s,
                        reference=name,
                        reference_s=per_call_time(reference, quick=quick),
                        camgeo_error=_max_error(fn(), truth),
                        reference_error=_max_error(reference(), truth),
                        error_unit="abs",
                    )
                )
    return rows


BENCHMARKS = [bench_rodrigues, bench_pose_apply, bench_single_items]

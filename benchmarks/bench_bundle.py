"""Bundle adjustment: camgeo.reconstruction.bundle_adjust against pycolmap (Ceres) and SciPy.

The same start, the same pixels, the same residuals for all three:

- synthetic (``camgeo.testing.bundle_scenes``, seeded): 20 cameras x 5,000
  points and 100 cameras x 50,000 points around a scene, each point seen by
  up to 8 cameras, 0.5 px noise, a perturbed start; poses and points refined,
  intrinsics fixed. The work per iteration: M = 40,000 / 400,000
  observations with 2 x 6 pose and 2 x 3 point Jacobians; the Schur
  complement sums ``sum_j k_j^2`` (k_j the track length, 8 here) 6 x 6 products
  into a dense 120- / 600-column reduced camera system.
- BAL ladybug-49 (``../shared/data/bal-ladybug-49``, read with
  ``camgeo.io.bal.read_bal``): the 1,800-point subset and the full problem
  (7,776 points, 31,843 observations), with f, k1, k2 refined per camera
  (the reduced system then has 49 x 9 columns).

pycolmap runs ``create_default_bundle_adjuster(...).solve()`` on a
reconstruction built from the same cameras (COLMAP's pixels are camgeo's +
0.5, so its reprojection errors are the same numbers); its time is the
solve alone (Ceres' preprocessing included; camgeo's includes its input
checks). The two run alternately, 7 times each (3 for solves over 0.5 s,
once over 3 s), and the medians are compared (``_interleaved``). SciPy runs
``least_squares(method="trf", tr_solver="lsmr", x_scale="jac")`` with the
analytic sparse Jacobian of the same residuals (poses as rotation vector +
translation, the first camera fixed), once, to its default tolerances (in
one BLAS thread, as camgeo: OpenBLAS threads spin on busy cores); it is
skipped on the full BAL problem (minutes). The accuracy columns give each
side's final cost relative to the lower of the two, ``(cost - best) / best``:
0 for the winner.
"""

from __future__ import annotations

import gc
import time
import warnings

import numpy as np
import scipy.sparse
from _harness import Row
from scipy.optimize import least_squares

from camgeo import _compiled
from camgeo.lie import so3
from camgeo.optim.schur import SingleThreadedBlas
from camgeo.reconstruction.bundle import _kernel_params, bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene, pycolmap_bundle_adjust
from camgeo.testing.data import data_path, has_data

# SciPy takes ~19 s on 100 x 50,000 here (400,000 observations) and ~30 s on the
# BAL subset, where its lsmr steps converge slowly; on the full BAL problem it
# would take minutes, beyond this benchmark's ~3-minute budget: skipped there.
SCIPY_MAX_OBSERVATIONS = 500_000

kernels = _compiled.core("reconstruction")


def _interleaved(first, second, repeat: int) -> tuple[float, float]:
    """Median times of two timed callables (each returns its seconds), run alternately.

    Alternating, rather than timing one ``repeat`` times and then the other
    (``median_time``), gives both the same machine: on the shared 2-core
    machine measured, the load changed within seconds and moved a
    back-to-back ratio by +-30 %. Garbage collection is paused as there.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        times = [(first(), second()) for _ in range(repeat)]
    finally:
        if enabled:
            gc.enable()
    return float(np.median([a for a, _ in times])), float(np.median([b for _, b in times]))


def _relative_excess(a: float, b: float) -> tuple[float, float]:
    best = min(a, b)
    return (a - best) / best, (b - best) / best


def _scipy_solve(cameras, points_world, observations, used, refine: bool):
    """SciPy trf on the same residuals; returns (final cost, seconds)."""
    cams = np.flatnonzero(np.bincount(observations.image_idx[used], minlength=len(cameras)) > 0)
    rows = np.flatnonzero(used)
    cam_of = np.full(len(cameras), -1, np.int64)
    cam_of[cams] = np.arange(len(cams))
    cam = cam_of[observations.image_idx[rows]]
    pt = observations.point_idx[rows]
    pixels = np.ascontiguousarray(observations.pixels[rows])
    params = np.stack([np.asarray(cameras[i].model.params, dtype=np.float64) for i in cams])
    base = _kernel_params(params)
    rvec0 = np.stack([so3.log(np.asarray(cameras[i].cam_from_world.rotation)) for i in cams])
    t0 = np.stack([np.asarray(cameras[i].cam_from_world.translation) for i in cams])
    nc, npt, m = len(cams), len(points_world), len(rows)
    k = 3 if refine else 0
    refined = np.array([kernels.TIED_F, 4, 5] if refine else [], np.int64)
    # x = [poses of cameras 1.. (rvec, t)], [points], [f, k1, k2 per camera]
    n_pose, n_points = 6 * (nc - 1), 3 * npt
    x0 = np.concatenate(
        [
            np.concatenate([rvec0[1:], t0[1:]], axis=1).ravel(),
            points_world.ravel(),
            (params[:, [0, 4, 5]].ravel() if refine else np.zeros(0)),
        ]
    )
    # The sparsity: per observation two rows; pose columns (when not camera 0), point, intrinsics.
    pose_cols = n_pose and (6 * (cam - 1))[:, None] + np.arange(6)
    point_cols = n_pose + 3 * pt[:, None] + np.arange(3)
    cols = [np.where(cam[:, None] > 0, pose_cols, -1), point_cols]
    if refine:
        cols.append(n_pose + n_points + 3 * cam[:, None] + np.arange(3))
    cols = np.concatenate(cols, axis=1)  # (m, 6 + 3 + k)
    keep = np.repeat(cols >= 0, 2, axis=0).ravel()
    col_index = np.repeat(cols, 2, axis=0).ravel()[keep]
    row_index = np.repeat(np.arange(2 * m), cols.shape[1])[keep]
    order = np.lexsort((col_index, row_index))
    width = len(x0)

    def unpack(x):
        rvec = np.concatenate([rvec0[:1], x[:n_pose].reshape(-1, 6)[:, :3]])
        t = np.concatenate([t0[:1], x[:n_pose].reshape(-1, 6)[:, 3:]])
        points = x[n_pose : n_pose + n_points].reshape(-1, 3)
        table = base.copy()
        if refine:
            intrinsics = x[n_pose + n_points :].reshape(-1, 3)
            table[:, 0] = table[:, 1] = intrinsics[:, 0]
            table[:, 4:6] = intrinsics[:, 1:]
        return rvec, np.ascontiguousarray(t), np.ascontiguousarray(points), table

    def fun(x):
        rvec, t, points, table = unpack(x)
        out = np.empty((m, 2))
        kernels.pinhole_residuals(points, so3.exp(rvec), t, table, pt, cam, pixels, out)
        return out.ravel()

    def jac(x):
        rvec, t, points, table = unpack(x)
        rotations = so3.exp(rvec)
        out = [np.empty((m, 2)), np.empty((m, 2, 6)), np.empty((m, 2, 3)), np.empty((m, 2, k))]
        kernels.pinhole_reprojection(points, rotations, t, table, pt, cam, pixels, refined, *out)
        d_cam = out[1][:, :, :3]  # d r / d p_cam
        rotated = np.einsum("mij,mj->mi", rotations[cam], points[pt])
        d_rvec = d_cam @ (-so3.hat(rotated) @ so3.left_jacobian(rvec)[cam])
        blocks = np.concatenate([d_rvec, d_cam, out[2], out[3]], axis=2)  # (m, 2, 12 or 9)
        data = blocks.reshape(-1)[keep]
        matrix = scipy.sparse.csr_matrix(
            (
                data[order],
                col_index[order],
                np.searchsorted(row_index[order], np.arange(2 * m + 1)),
            ),
            shape=(2 * m, width),
        )
        return matrix

    start = time.perf_counter()
    with SingleThreadedBlas():  # as camgeo's solve: OpenBLAS threads spin on busy cores
        solution = least_squares(fun, x0, jac=jac, method="trf", tr_solver="lsmr", x_scale="jac")
    return float(solution.cost), time.perf_counter() - start


def _rows(label, size, cameras, points, observations, *, refine, quick, scipy_too):
    """Rows against Ceres and SciPy; ``scipy_too=None`` reports SciPy as skipped."""
    options = {}
    if refine:
        options = {"refine_intrinsics": ("f", "k1", "k2"), "intrinsics_groups": "per_camera"}
    theirs = {}

    def camgeo():
        start = time.perf_counter()
        theirs["ours"] = bundle_adjust(cameras, points, observations, **options)
        return time.perf_counter() - start

    def colmap():
        theirs["run"] = pycolmap_bundle_adjust(
            cameras, points, observations, refine_focal_length=refine, refine_extra_params=refine
        )
        return theirs["run"][3]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BAL's start has points behind cameras: masked
        # Warm-up (imports, the first solve's set-up); it sets the repeats: 7 for
        # the sub-second solves, whose ratio the load moves most, fewer for long ones.
        warmup_s = camgeo()
        repeat = 1 if quick or warmup_s > 3.0 else (7 if warmup_s < 0.5 else 3)
        camgeo_s, colmap_s = _interleaved(camgeo, colmap, repeat)
    ours = theirs["ours"]
    ceres = theirs["run"][2].ceres_summary
    ours_error, theirs_error = _relative_excess(ours.final_cost, ceres.final_cost)
    detail = (
        f"{size}; cost {ours.final_cost:.7g} vs {ceres.final_cost:.7g}, "
        f"rms {ours.final_rms_px:.4f} px, {ours.num_iterations} vs "
        f"{ceres.num_successful_steps + ceres.num_unsuccessful_steps} iterations"
    )
    rows = [
        Row(label, detail, camgeo_s, "pycolmap.bundle_adjustment (Ceres)", colmap_s,
            ours_error, theirs_error, "rel. cost"),
    ]  # fmt: skip
    if scipy_too and len(observations) <= SCIPY_MAX_OBSERVATIONS:
        cost, scipy_s = _scipy_solve(cameras, points, observations, ours.used, refine)
        ours_error, theirs_error = _relative_excess(ours.final_cost, cost)
        rows.append(
            Row(label, f"{size}; cost {cost:.7g}", camgeo_s, "scipy trf (sparse J, lsmr)",
                scipy_s, ours_error, theirs_error, "rel. cost")
        )  # fmt: skip
    elif scipy_too is None or scipy_too:
        rows.append(
            Row(label, f"{size}; scipy skipped (30 s on the subset, minutes on the full here)",
                camgeo_s,
                "scipy trf (sparse J, lsmr)", float("nan"))
        )  # fmt: skip
    return rows


def bench_bundle_synthetic(quick: bool) -> list[Row]:
    """20 x 5,000 and 100 x 50,000, poses and points: camgeo vs Ceres and SciPy."""
    sizes = [(6, 300)] if quick else [(20, 5000), (100, 50000)]
    rows = []
    for cameras, points in sizes:
        scene = make_bundle_scene(0, num_cameras=cameras, num_points=points)
        size = f"{cameras} cams x {points:,} pts, {len(scene.observations):,} obs"
        rows += _rows(
            "bundle_adjust poses+points", size, scene.cameras_start, scene.points_start,
            scene.observations, refine=False, quick=quick, scipy_too=True,
        )  # fmt: skip
    return rows


def bench_bundle_bal(quick: bool) -> list[Row]:
    """BAL ladybug-49 (1,800-point subset, full) with f, k1, k2: camgeo vs Ceres and SciPy."""
    if not has_data("bal-ladybug-49"):
        return []
    from camgeo.io.bal import read_bal

    files = ["problem-49-7776-pre-shrink-1800.txt"]
    if not quick:
        files.append("problem-49-7776-pre.txt")
    rows = []
    for name in files:
        problem = read_bal(data_path("bal-ladybug-49", name))
        size = (
            f"BAL {problem.num_images} cams x {problem.num_points:,} pts, "
            f"{len(problem.observations):,} obs, f k1 k2"
        )
        rows += _rows(
            "bundle_adjust BAL ladybug", size, problem.cameras, problem.points_world,
            problem.observations, refine=True, quick=quick,
            scipy_too=("1800" in name and not quick) or None,
        )  # fmt: skip
    return rows


BENCHMARKS = [bench_bundle_synthetic, bench_bundle_bal]

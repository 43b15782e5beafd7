"""The compiled core against the numba kernels it replaces: triangulation, same inputs.

Runs only while the numba kernels (``camgeo.triangulation._kernels``) still exist: the
port keeps them until this comparison is recorded in ``RESULTS.md``. Every kernel runs at
1,000 and 100,000 points seen by 2 and 5 cameras (M = points x views observations, in
image order as ``Observations`` holds them), with 0.5 px of noise on the rays. The
C++ kernels that split over points (``triangulate``, ``reduce_per_point``) run on
``camgeo.get_num_threads()`` threads; numba runs on one, and a second row at 100,000
points times the C++ kernel on one thread as well. Error: the largest difference
between the two outputs (0: identical to the last bit; NaN where both are NaN counts
as equal). Times: the fastest of three alternating medians of each side.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled
from camgeo.lie import so3

SIZES = [(1_000, 2), (1_000, 5), (100_000, 2), (100_000, 5)]


def _scene(num_points, num_views, seed=0):
    """Rays (M, 3), indices, poses, focal lengths and a per-observation state."""
    rng = np.random.default_rng(seed)
    rotations = np.stack([np.asarray(so3.exp(rng.normal(0.0, 0.1, 3))) for _ in range(num_views)])
    centres = np.column_stack(
        [np.linspace(-1.0, 1.0, num_views), rng.normal(0, 0.1, (num_views, 2))]
    )
    translations = -np.einsum("cij,cj->ci", rotations, centres)
    points = rng.uniform(-1.0, 1.0, (num_points, 3)) + [0.0, 0.0, 6.0]
    point_idx = np.tile(np.arange(num_points, dtype=np.int64), num_views)
    image_idx = np.repeat(np.arange(num_views, dtype=np.int64), num_points)
    rays = (
        np.einsum("mij,mj->mi", rotations[image_idx], points[point_idx]) + translations[image_idx]
    )
    rays = rays / rays[:, 2:] + np.column_stack(
        [rng.normal(0, 1e-3, (len(rays), 2)), np.zeros(len(rays))]
    )
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    m = len(rays)
    return {
        "rng": rng,
        "rays": np.ascontiguousarray(rays),
        "usable": np.ones(m, dtype=bool),
        "point_idx": point_idx,
        "image_idx": image_idx,
        "rotations": rotations,
        "translations": np.ascontiguousarray(translations),
        "centres": np.ascontiguousarray(centres),
        "focal": np.full((num_views, 2), 500.0),
        "points": points,
    }


def _difference(ours, theirs) -> float:
    ours = ours if isinstance(ours, tuple) else (ours,)
    theirs = theirs if isinstance(theirs, tuple) else (theirs,)
    worst = 0.0
    for a, b in zip(ours, theirs, strict=True):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        both_nan = np.isnan(a) & np.isnan(b)
        same = (a == b) | both_nan
        if not same.all():
            diff = np.abs(a - b)[~same]
            worst = max(worst, float(np.nanmax(diff)) if np.isfinite(diff).any() else np.inf)
    return worst


def _row(name, size, ours, theirs, quick, difference=None):
    # Three alternating rounds, the fastest median of each side: on a shared machine a
    # burst of load then falls on both sides alike.
    repeat = 7 if "100,000" in size else 21
    t_ours, t_theirs = float("inf"), float("inf")
    for _ in range(1 if quick else 3):
        t_ours = min(t_ours, median_time(ours, quick=quick, repeat=repeat))
        t_theirs = min(t_theirs, median_time(theirs, quick=quick, repeat=repeat))
    error = _difference(ours(), theirs()) if difference is None else difference()
    return Row(f"{name} (C++ vs numba)", size, t_ours, "numba", t_theirs, error, 0.0, "max diff")


def bench_triangulation_kernels(quick: bool) -> list[Row]:
    rows = []
    for num_points, num_views in SIZES:
        rows.extend(_kernel_rows(min(num_points, 200) if quick else num_points, num_views, quick))
    return rows


def _kernel_rows(num_points: int, num_views: int, quick: bool) -> list[Row]:
    import camgeo
    from camgeo.triangulation import _kernels as nk

    ck = _compiled.core("triangulation")
    rows = []
    s = _scene(num_points, num_views)
    rng = s["rng"]
    size = f"{num_points:,} points, {num_views} views"
    big = num_points >= 100_000
    pi, ii, rays, usable = s["point_idx"], s["image_idx"], s["rays"], s["usable"]
    rot, cen, tr, foc = s["rotations"], s["centres"], s["translations"], s["focal"]
    m = len(pi)

    rows.append(
        _row(
            "group_by_index",
            size,
            lambda: ck.group_by_index(pi, num_points),
            lambda: nk.group_by_index(pi, num_points),
            quick,
        )
    )
    order, offsets = ck.group_by_index(pi, num_points)
    for label, code in (("linear", 0), ("midpoint", 1), ("optimal", 2)):
        if code == 2 and num_views != 2:
            label = "optimal (falls back to linear)"
        args = (rays, usable, ii, order, offsets, rot, cen, foc, code)
        rows.append(
            _row(
                f"triangulate, {label}",
                size,
                lambda args=args: ck.triangulate(*args),
                lambda args=args: nk.triangulate(*args),
                quick,
            )
        )
        if big and code == 0:
            threads = camgeo.get_num_threads()
            camgeo.set_num_threads(1)
            try:
                rows.append(
                    _row(
                        f"triangulate, {label}, 1 thread",
                        size,
                        lambda args=args: ck.triangulate(*args),
                        lambda args=args: nk.triangulate(*args),
                        quick,
                    )
                )
            finally:
                camgeo.set_num_threads(threads)
    points, _ = ck.triangulate(rays, usable, ii, order, offsets, rot, cen, foc, 0)

    obs = np.arange(m, dtype=np.int64)
    rows.append(
        _row(
            "to_cameras",
            size,
            lambda: ck.to_cameras(points, pi, ii, obs, rot, tr),
            lambda: nk.to_cameras(points, pi, ii, obs, rot, tr),
            quick,
        )
    )
    points_cam = ck.to_cameras(points, pi, ii, obs, rot, tr)
    evaluated = np.ones(m, dtype=bool)
    projected = points_cam[:, 2] > 0
    residuals = rng.normal(0.0, 0.5, (m, 2))
    rows.append(
        _row(
            "observation_checks",
            size,
            lambda: ck.observation_checks(evaluated, residuals, projected, rays, points_cam),
            lambda: nk.observation_checks(evaluated, residuals, projected, rays, points_cam),
            quick,
        )
    )
    squared, front = ck.observation_checks(evaluated, residuals, projected, rays, points_cam)
    reduce_args = (order, offsets, evaluated, ii, squared, front, points, cen)
    rows.append(
        _row(
            "reduce_per_point",
            size,
            lambda: ck.reduce_per_point(*reduce_args),
            lambda: nk.reduce_per_point(*reduce_args),
            quick,
        )
    )
    if big:
        threads = camgeo.get_num_threads()
        camgeo.set_num_threads(1)
        try:
            rows.append(
                _row(
                    "reduce_per_point, 1 thread",
                    size,
                    lambda: ck.reduce_per_point(*reduce_args),
                    lambda: nk.reduce_per_point(*reduce_args),
                    quick,
                )
            )
        finally:
            camgeo.set_num_threads(threads)

    d_cam = np.ascontiguousarray(rng.normal(0.0, 100.0, (m, 2, 3)))
    normal_args = (pi, evaluated, ii, residuals, projected, d_cam, rot, num_points)
    rows.append(
        _row(
            "normal_equations",
            size,
            lambda: ck.normal_equations(*normal_args),
            lambda: nk.normal_equations(*normal_args),
            quick,
        )
    )
    hessian, gradient, cost = ck.normal_equations(*normal_args)
    damping = np.full(num_points, 1e-3)
    idx = np.flatnonzero(rng.random(num_points) < 0.9)
    rows.append(
        _row(
            "damped_steps",
            size,
            lambda: ck.damped_steps(hessian, gradient, damping, idx),
            lambda: nk.damped_steps(hessian, gradient, damping, idx),
            quick,
        )
    )
    steps, predicted = ck.damped_steps(hessian, gradient, damping, idx)
    new_cost = cost * rng.uniform(0.5, 1.5, num_points)
    new_h, new_g = hessian * 1.01, gradient * 0.99
    # In place: each side updates its own copy of one state, the same number of times.
    states = [
        [
            points.copy(),
            hessian.copy(),
            gradient.copy(),
            cost.copy(),
            damping.copy(),
            np.ones(num_points, dtype=bool),
        ]
        for _ in range(2)
    ]

    def accept(kernels, state):
        x, h, g, c, d, active = state
        kernels.accept_steps(
            idx,
            steps,
            predicted,
            x,
            h,
            g,
            c,
            new_h,
            new_g,
            new_cost,
            d,
            active,
            1e-9,
            1e-12,
            1e10,
        )

    rows.append(
        _row(
            "accept_steps",
            size,
            lambda: accept(ck, states[0]),
            lambda: accept(nk, states[1]),
            quick,
            difference=lambda: _difference(tuple(states[0]), tuple(states[1])),
        )
    )
    if num_views == 2:
        y1 = np.ascontiguousarray(rays[:num_points])
        y2 = np.ascontiguousarray(rays[num_points:])
        r2 = np.ascontiguousarray(rot[1] @ rot[0].T)
        t2 = tr[1] - r2 @ tr[0]
        cam1 = np.einsum("ij,nj->ni", rot[0], points) + tr[0]
        rows.append(
            _row(
                "two_view_valid",
                size,
                lambda: ck.two_view_valid(cam1, y1, y2, r2, t2, 1e-12),
                lambda: nk.two_view_valid(cam1, y1, y2, r2, t2, 1e-12),
                quick,
            )
        )
    return rows


BENCHMARKS = [bench_triangulation_kernels]

"""The compiled core against the numba kernel it replaces: Lambda Twist P3P, same problems.

Runs only while the numba kernel (``camgeo.pose.solvers._p3p_kernels``) still exists:
the port keeps it until this comparison is recorded in ``RESULTS.md``. Both sides fill
preallocated outputs from the same unit rays and world points (noise-free, well-posed
problems as in ``bench_pose.py``), at batch sizes from one problem (a single call) to
RANSAC batches and 10,000 problems; the C++ kernel on the default threads, and on one
thread at 10,000 (numba's kernel runs on one). Error: the largest absolute entry difference of
the solutions between the two (0 means identical bits; inf where they disagree on which
slots hold a solution).
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

import camgeo
from camgeo import _compiled
from camgeo.testing import random_pose


def _problems(num: int, seed: int = 20240611):
    rng = np.random.default_rng(seed)
    truth = random_pose(rng, (num,), translation_scale=0.5)
    rotation = np.asarray(truth.rotation)
    translation = np.asarray(truth.translation) + [0.0, 0.0, 6.0]
    points = rng.uniform(-1.0, 1.0, (num, 3, 3))
    points_cam = np.einsum("sij,snj->sni", rotation, points) + translation[:, None]
    rays = points_cam / np.linalg.norm(points_cam, axis=-1, keepdims=True)
    return np.ascontiguousarray(rays), np.ascontiguousarray(points)


def _difference(ours, theirs) -> float:
    (models, valid), (their_models, their_valid) = ours, theirs
    if not np.array_equal(valid, their_valid):
        return float("inf")
    if not valid.any():
        return 0.0
    return float(np.max(np.abs(models[valid] - their_models[valid])))


def _row(numba_kernels, num: int, threads: int | None, quick: bool) -> Row:
    kernel = _compiled.core("pose").p3p_batch
    rays, points = _problems(num)
    ours = (np.empty((num, 4, 3, 4)), np.empty((num, 4), dtype=bool))
    theirs = (np.empty((num, 4, 3, 4)), np.empty((num, 4), dtype=bool))
    repeat = 201 if num <= 64 else 31
    previous = camgeo.get_num_threads()
    if threads is not None:
        camgeo.set_num_threads(threads)
    try:
        kernel(rays, points, *ours)
        numba_kernels.p3p_batch(rays, points, *theirs)
        t_ours = median_time(lambda: kernel(rays, points, *ours), quick=quick, repeat=repeat)
        t_theirs = median_time(
            lambda: numba_kernels.p3p_batch(rays, points, *theirs), quick=quick, repeat=repeat
        )
    finally:
        camgeo.set_num_threads(previous)
    return Row(
        "p3p_batch (C++ vs numba)",
        f"S={num:,}" + (f", {threads} thread" if threads else ""),
        t_ours,
        "numba",
        t_theirs,
        _difference(ours, theirs),
        0.0,
        "max abs diff",
    )


def bench_p3p_batch(quick: bool) -> list[Row]:
    from camgeo.pose.solvers import _p3p_kernels as numba_kernels

    cases = [(1, None), (64, None), (1000, None), (10_000, None), (10_000, 1)]
    return [
        _row(numba_kernels, min(num, 10) if quick else num, threads, quick)
        for num, threads in cases
    ]


BENCHMARKS = [bench_p3p_batch]

"""The compiled core against the numba kernels it replaces: the two-view solvers, scores, refits.

Runs only while the numba kernels (``camgeo.epipolar.solvers._kernels``) still exist: the
port keeps them until this comparison is recorded in ``RESULTS.md``. Both sides get the
same inputs; error = the largest absolute difference between their outputs (0: identical
to the last bit), counts and flags included.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])


def _numba():
    from camgeo.epipolar.solvers import _kernels

    return _kernels


def _scene(n, seed=0, planar=False, outliers=0.5):
    """Pixels and unit rays of n correspondences (two views, 0.5 px noise, outliers)."""
    from camgeo.lie import so3

    rng = np.random.default_rng(seed)
    rotation = np.asarray(so3.exp(rng.normal(0, 0.15, 3)))
    points = rng.uniform(-2.5, 2.5, (n, 3)) + [0.0, 0.0, 6.0]
    if planar:
        points[:, 2] = 6.0 + 0.2 * points[:, 0]
    moved = points @ rotation.T + [1.0, 0.1, 0.0]
    p1, p2 = points @ K.T, moved @ K.T
    p1, p2 = p1[:, :2] / p1[:, 2:], p2[:, :2] / p2[:, 2:]
    p1 = p1 + rng.normal(0, 0.5, p1.shape)
    p2 = p2 + rng.normal(0, 0.5, p2.shape)
    outlier = rng.random(n) < outliers
    p2[outlier] = rng.uniform([0, 0], [639, 479], (outlier.sum(), 2))
    inv = np.linalg.inv(K)
    r1 = np.c_[p1, np.ones(n)] @ inv.T
    r2 = np.c_[p2, np.ones(n)] @ inv.T
    r1 /= np.linalg.norm(r1, axis=1, keepdims=True)
    r2 /= np.linalg.norm(r2, axis=1, keepdims=True)
    return rng, p1, p2, r1, r2


def _gap(ours, theirs):
    return float(max(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)), initial=0.0)
                     for a, b in zip(ours, theirs, strict=True)))  # fmt: skip


def _row(name, size, ours, theirs, quick, repeat=15):
    """Run both once (outputs compared), then time each."""
    mine, other = ours(), theirs()
    return Row(
        f"{name} (C++ vs numba)",
        size,
        median_time(ours, quick=quick, repeat=repeat),
        "numba",
        median_time(theirs, quick=quick, repeat=repeat),
        _gap(mine, other),
        0.0,
        "max |difference|",
    )


def bench_minimal_solvers(quick: bool) -> list[Row]:
    """7-point F, 4-point H and 5-point E on 1,000 minimal samples each."""
    core, numba_kernels = _compiled.core("epipolar"), _numba()
    from camgeo.epipolar.solvers.fundamental_8pt import hartley_normalization
    from camgeo.epipolar.solvers.relpose_5pt import _MIX

    s = 10 if quick else 1000
    rng, p1, p2, r1, r2 = _scene(2000)
    rows = []
    n1, t1 = hartley_normalization(p1)
    n2, t2 = hartley_normalization(p2)
    n1, n2, t1, t2 = (np.ascontiguousarray(a) for a in (n1, n2, t1, t2))
    samples = np.ascontiguousarray(np.argsort(rng.random((s, 2000)), axis=1)[:, :7], dtype=np.int64)

    def seven(kernels):
        out, counts = np.empty((s, 3, 3, 3)), np.empty(s, dtype=np.int64)
        return lambda: (kernels.fundamental_7pt_batch(n1, n2, samples, t1, t2, out, counts),
                        out, counts)[1:]  # fmt: skip

    rows.append(_row("fundamental_7pt_batch", f"{s:,} samples", seven(core), seven(numba_kernels),
                     quick))  # fmt: skip
    src, dst = np.ascontiguousarray(p1[samples[:, :4]]), np.ascontiguousarray(p2[samples[:, :4]])

    def four(kernels):
        out, valid = np.empty((s, 3, 3)), np.empty(s, dtype=bool)
        return lambda: (kernels.homography_4pt_batch(src, dst, out, valid), out, valid)[1:]

    rows.append(_row("homography_4pt_batch", f"{s:,} samples", four(core), four(numba_kernels),
                     quick))  # fmt: skip
    rays1 = np.ascontiguousarray(r1[samples[:, :5]])
    rays2 = np.ascontiguousarray(r2[samples[:, :5]])
    mix = np.ascontiguousarray(_MIX)

    def five(kernels):
        out, counts = np.empty((s, 10, 3, 3)), np.empty(s, dtype=np.int64)
        return lambda: (kernels.relpose_5pt_batch(rays1, rays2, mix, out, counts), out,
                        counts)[1:]  # fmt: skip

    rows.append(_row("relpose_5pt_batch", f"{s:,} samples", five(core), five(numba_kernels),
                     quick))  # fmt: skip
    return rows


def _models(rng, kind, m, p1, p2, r1, r2):
    """m models of the kind from minimal samples of the scene (as RANSAC scores them)."""
    from camgeo.epipolar.estimators import (
        EssentialEstimator,
        FundamentalEstimator,
        HomographyEstimator,
    )

    if kind == "F":
        estimator = FundamentalEstimator(p1, p2)
    elif kind == "H":
        estimator = HomographyEstimator(p1, p2)
    else:
        estimator = EssentialEstimator(r1, r2, 500.0)
    samples = np.argsort(rng.random((4 * m, len(p1))), axis=1)[:, : estimator.sample_size]
    models, valid = estimator.solve(samples)
    valid = np.asarray(valid)
    if valid.dtype != bool:
        valid = np.arange(models.shape[1]) < valid[:, None]
    return np.ascontiguousarray(models[valid][:m])


def bench_scores(quick: bool) -> list[Row]:
    """Scores and errors of 100 models on 2,000 pairs; with a bound, 5 models a call."""
    core, numba_kernels = _compiled.core("epipolar"), _numba()
    n = 200 if quick else 2000
    m = 10 if quick else 100
    rows = []
    indices = np.arange(n, dtype=np.int64)
    t2 = 1.0
    for kind, name, planar in [("F", "sampson", False), ("H", "transfer", True),
                               ("E", "ray_sampson", False)]:  # fmt: skip
        rng, p1, p2, r1, r2 = _scene(n, seed=1, planar=planar)
        models = _models(rng, kind, m, p1, p2, r1, r2)
        usable = np.ones(n, dtype=bool)
        data = (r1, r2, usable, 500.0**2) if kind == "E" else (p1, p2)

        def score(kernels, bound, per_call, name=name, data=data, models=models):
            kernel = getattr(kernels, f"{name}_score")
            counts, costs = np.empty(len(models), dtype=np.int64), np.empty(len(models))

            def run():
                for start in range(0, len(models), per_call):
                    chunk = slice(start, start + per_call)
                    kernel(models[chunk], *data, indices, t2, bound, counts[chunk], costs[chunk])
                return counts, costs

            return run

        def errors(kernels, name=name, data=data, models=models):
            kernel = getattr(kernels, f"{name}_errors")
            out = np.empty((len(models), n))
            return lambda: (kernel(models, *data, indices, out), out)[1:]

        counts, costs = score(core, np.inf, len(models))()
        bound = float(np.min(costs))  # the best model's cost: the others stop early
        size = f"{n:,} pairs x {len(models)} models"
        rows.append(_row(f"{name}_score", size, score(core, np.inf, len(models)),
                         score(numba_kernels, np.inf, len(models)), quick))  # fmt: skip
        rows.append(_row(f"{name}_score, bound, 5 a call", size, score(core, bound, 5),
                         score(numba_kernels, bound, 5), quick))  # fmt: skip
        rows.append(_row(f"{name}_errors", size, errors(core), errors(numba_kernels), quick))
    return rows


def bench_refits(quick: bool) -> list[Row]:
    """The 8-point and DLT refits and the Levenberg-Marquardt of E on 1,000 inliers."""
    core, numba_kernels = _compiled.core("epipolar"), _numba()
    from camgeo.epipolar.estimators import _LM_DAMPING, _LM_DIFF_STEP, _LM_ROT_STEPS
    from camgeo.epipolar.solvers.fundamental_8pt import DEGENERATE_RTOL

    n = 100 if quick else 1000
    rows = []
    _, p1, p2, r1, r2 = _scene(n, seed=2, outliers=0.0)
    _, q1, q2, _, _ = _scene(n, seed=2, planar=True, outliers=0.0)
    indices = np.arange(n, dtype=np.int64)

    def fundamental(kernels):
        out = np.empty((3, 3))
        return lambda: (kernels.fundamental_refit(p1, p2, indices, DEGENERATE_RTOL, out), out)

    def homography(kernels):
        out = np.empty((3, 3))
        return lambda: (kernels.homography_refit(q1, q2, indices, out), out)

    rows.append(_row("fundamental_refit", f"{n:,} pairs", fundamental(core),
                     fundamental(numba_kernels), quick))  # fmt: skip
    rows.append(_row("homography_refit", f"{n:,} pairs", homography(core),
                     homography(numba_kernels), quick))  # fmt: skip
    # Start E: the truth's rotation factors, perturbed.
    from camgeo.lie import so3

    rng = np.random.default_rng(2)
    rotation = np.asarray(so3.exp(rng.normal(0, 0.15, 3)))
    t = np.array([1.0, 0.1, 0.0])
    skew = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    u, _, vt = np.linalg.svd(skew @ rotation + 1e-3 * rng.normal(size=(3, 3)))
    u, v = u * np.sign(np.linalg.det(u)), vt.T * np.sign(np.linalg.det(vt))
    weights = np.ones(n)

    def lm(kernels):
        if kernels is core:
            out = np.empty((3, 3))

            def run():
                uu, vv = u.copy(), v.copy()
                kernels.refine_essential_lm(uu, vv, r1, r2, weights, _LM_ROT_STEPS, 10,
                                            _LM_DIFF_STEP, _LM_DAMPING, out)  # fmt: skip
                return (out,)

            return run

        def run():
            return (kernels.refine_essential_lm(u.copy(), v.copy(), r1, r2, weights,
                                                _LM_ROT_STEPS, 10, _LM_DIFF_STEP,
                                                _LM_DAMPING),)  # fmt: skip

        return run

    rows.append(_row("refine_essential_lm", f"{n:,} ray pairs, 10 iterations", lm(core),
                     lm(numba_kernels), quick))  # fmt: skip
    return rows


BENCHMARKS = [bench_minimal_solvers, bench_scores, bench_refits]

"""Levenberg-Marquardt: camgeo.optim against scipy.optimize.least_squares on the same residuals.

Two problem shapes from ``camgeo.testing.optim_problems`` (seeded, with ground truth):

- calibration-shaped: one shared block of 9 intrinsics (fx, fy, cx, cy, k1, k2,
  p1, p2, k3) and 20 poses of 6, 20 views x 54 corners, 0.2 px noise. The work:
  J is 2,160 x 129 with 32,400 nonzeros (15 per row); J^T J is 129 x 129, dense
  enough that a dense Cholesky is the right solver.
- bundle-adjustment-shaped: 200 poses of 6 and 2,000 points of 3, 10,000
  observations (5 per point), 0.5 px noise, gauge fixed (camera 0 and the scale).
  J is 20,000 x 7,193 with 180,000 nonzeros; J^T J has 385,000 nonzeros, but its
  camera part (1,194 columns) fills in completely when the points are
  eliminated, so a direct solve is a dense 1,194-column factorization at least.

SciPy gets the analytic Jacobian as a sparse matrix (``jac`` returns CSR; its
``jac_sparsity`` would only matter for finite differences): ``method="trf"``
with ``tr_solver="lsmr"`` and ``x_scale="jac"`` (its sparse path), and for the
calibration also ``method="lm"`` on the dense Jacobian (MINPACK), its fastest
on a problem that small. The poses are Euclidean ``(rotvec, t)`` for both
sides so that both minimize the same function of the same numbers; one more
row runs camgeo with SE(3) poses (the left multiplicative update). Each side
runs to its default tolerances; the accuracy columns give each one's final cost
relative to the lower of the two, ``(cost - best) / best``: 0 for the winner.
"""

from __future__ import annotations

from _harness import Row, median_time
from scipy.optimize import least_squares

from camgeo.optim import solve_least_squares
from camgeo.testing import optim_problems


def _relative_excess(a: float, b: float) -> tuple[float, float]:
    best = min(a, b)
    return (a - best) / best, (b - best) / best


def _rows(label, size, problem_camgeo, problem_scipy, references, quick, repeat):
    flat = optim_problems.scipy_functions(problem_scipy)
    ours = solve_least_squares(problem_camgeo)
    camgeo_s = median_time(lambda: solve_least_squares(problem_camgeo), quick=quick, repeat=repeat)
    rows = []
    for name, kwargs in references:
        jac = (lambda x: flat.jac(x).toarray()) if kwargs.get("method") == "lm" else flat.jac

        def run(jac=jac, kwargs=kwargs):
            return least_squares(flat.fun, flat.x0, jac=jac, **kwargs)

        theirs = run()
        reference_s = median_time(run, quick=quick, repeat=repeat)
        ours_error, theirs_error = _relative_excess(ours.final_cost, theirs.cost)
        rows.append(
            Row(label, size, camgeo_s, name, reference_s, ours_error, theirs_error, "rel. cost")
        )
    return rows


def bench_calibration_shaped(quick: bool) -> list[Row]:
    """9 shared intrinsics + 20 poses, 20 x 54 corners: camgeo vs SciPy lm and trf."""
    views = 4 if quick else 20
    rvec = optim_problems.calibration_like(0, num_views=views, noise_px=0.2, poses="rvec")
    se3 = optim_problems.calibration_like(0, num_views=views, noise_px=0.2, poses="se3")
    size = f"9 + {views}x6 params, {views}x54 corners"
    references = [
        ("scipy lm (dense J)", {"method": "lm"}),
        ("scipy trf (sparse J, lsmr)", {"method": "trf", "tr_solver": "lsmr", "x_scale": "jac"}),
    ]
    if quick:
        references = references[:1]
    rows = _rows("LM calibration-shaped", size, rvec.problem, rvec.problem, references, quick, 7)
    rows += _rows(
        "LM calibration-shaped, SE(3) poses", size, se3.problem, rvec.problem, references[:1],
        quick, 7,
    )  # fmt: skip
    return rows


def bench_bundle_adjustment_shaped(quick: bool) -> list[Row]:
    """200 poses + 2,000 points, 10,000 observations: camgeo ("auto": the Schur complement) vs
    SciPy trf (lsmr)."""
    cameras, points = (20, 200) if quick else (200, 2000)
    sample = optim_problems.bundle_adjustment_like(0, num_cameras=cameras, num_points=points)
    size = f"{cameras}x6 + {points}x3 params, {points * 5:,} obs"
    references = [
        ("scipy trf (sparse J, lsmr)", {"method": "trf", "tr_solver": "lsmr", "x_scale": "jac"})
    ]
    return _rows(
        "LM bundle-adjustment-shaped", size, sample.problem, sample.problem, references, quick, 3
    )


BENCHMARKS = [bench_calibration_shaped, bench_bundle_adjustment_shaped]

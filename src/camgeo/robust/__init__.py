"""Robust estimation: the RANSAC engine (``ransac``, the ``Estimator`` protocol) and sampling.
Lives here: the problem-independent loop (batched hypotheses, MSAC, early rejection, LO, stopping).
Not here: each problem's estimator, beside its solvers (``camgeo.pose``, ``camgeo.epipolar``).
"""

from camgeo.robust._ransac import (
    Estimator,
    RansacResult,
    achieved_confidence,
    ransac,
    required_iterations,
)
from camgeo.robust.sampling import draw_samples

__all__ = [
    "Estimator",
    "RansacResult",
    "achieved_confidence",
    "draw_samples",
    "ransac",
    "required_iterations",
]

"""Absolute-pose solvers on clean data: P3P (batched over samples, C++), EPnP, IPPE, DLT.
Lives here: one solver per file, on unit rays (any camera model), returning ``cam_from_world``.
Not here: the RANSAC estimator, refinement and ``find_camera_pose`` (``camgeo.pose``).

How to add a solver (the recipe, after PoseLib's ``solvers/``):

1. Write ``pose/solvers/_<name>.py`` (private, so that the function exported
   here does not hide the module: ``camgeo.pose.solvers._<name>`` stays
   reachable): open it with the equation it solves, the paper and its
   preconditions, then the one public function. It takes
   ``rays_cam`` and ``points_world`` (validated with
   ``_common.check_correspondences``, which raises "<name> needs exactly k
   correspondences; got m") and returns ``cam_from_world`` poses: a minimal
   solver vectorized over samples returns :class:`PoseSolutions` (padded,
   with ``num_solutions``) and offers a ``<name>_kernel`` for the RANSAC
   estimators (a C++ kernel goes in ``cpp/pose/<name>.{h,cpp}``, opened the
   same way, and is bound in ``cpp/pose/bindings.cpp``); a non-minimal one
   returns :class:`PnPResult` (``success``, ``reason`` for degenerate data,
   never an exception).
2. Export it here and add its row to ``docs/solvers.md`` (correspondences,
   maximum number of solutions, assumptions, reference, measured time).
3. Test it in ``tests/pose/test_solvers.py`` the PoseLib way (ground truth
   among the solutions, every solution satisfies the constraints, the count
   within the documented maximum, degenerate data), against OpenCV or
   PoseLib in ``tests/reference/``, and time it in ``benchmarks/bench_pose.py``.
"""

from camgeo.pose.solvers._common import PnPResult, PoseSolutions
from camgeo.pose.solvers._dlt import dlt
from camgeo.pose.solvers._epnp import epnp
from camgeo.pose.solvers._ippe import ippe, ippe_square, square_corners
from camgeo.pose.solvers._p3p import p3p

__all__ = [
    "PnPResult",
    "PoseSolutions",
    "dlt",
    "epnp",
    "ippe",
    "ippe_square",
    "p3p",
    "square_corners",
]

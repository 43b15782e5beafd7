"""Absolute-pose solvers on clean data: P3P (batched, C++), SQPnP (C++), EPnP, IPPE, DLT.
Lives here: one solver per file, on unit rays (any camera model), returning ``cam_from_world``.
Not here: the RANSAC estimator, refinement and ``find_camera_pose`` (``camgeo.pose``).

How to add a solver (after PoseLib's ``solvers/``):

1. Write ``pose/solvers/_<name>.py``, opened with the equation, the paper and the
   preconditions, then the one public function (``rays_cam``, ``points_world`` in;
   :class:`PoseSolutions` or :class:`PnPResult` out).
2. Export it here and add its row to ``docs/solvers.md``.
3. Test it in ``tests/pose/test_solvers.py`` the PoseLib way and time it in
   ``benchmarks/bench_pose.py``.

See docs/solvers.md, "Adding an absolute-pose solver", for the whole recipe.
"""

from camgeo.pose.solvers._common import PnPResult, PoseSolutions
from camgeo.pose.solvers._dlt import dlt
from camgeo.pose.solvers._epnp import epnp
from camgeo.pose.solvers._ippe import ippe, ippe_square, square_corners
from camgeo.pose.solvers._p3p import p3p
from camgeo.pose.solvers._sqpnp import sqpnp

__all__ = [
    "PnPResult",
    "PoseSolutions",
    "dlt",
    "epnp",
    "ippe",
    "ippe_square",
    "p3p",
    "sqpnp",
    "square_corners",
]

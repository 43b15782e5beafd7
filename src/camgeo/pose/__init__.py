"""Absolute pose: where a camera is from 2D-3D correspondences (``find_camera_pose``).
Lives here: solvers on rays (``solvers/``), the P3P RANSAC estimator, refinement, the pipeline.
Not here: the generic RANSAC loop (``camgeo.robust``), least squares (``camgeo.optim``), two views.
"""

from camgeo.pose.estimate import METHODS, CameraPoseResult, find_camera_pose
from camgeo.pose.estimators import AbsolutePoseEstimator
from camgeo.pose.refine import PoseRefinement, refine_camera_pose
from camgeo.pose.solvers import (
    PnPResult,
    PoseSolutions,
    dlt,
    epnp,
    ippe,
    ippe_square,
    p3p,
    sqpnp,
    square_corners,
)

__all__ = [
    "METHODS",
    "AbsolutePoseEstimator",
    "CameraPoseResult",
    "PnPResult",
    "PoseRefinement",
    "PoseSolutions",
    "dlt",
    "epnp",
    "find_camera_pose",
    "ippe",
    "ippe_square",
    "p3p",
    "refine_camera_pose",
    "sqpnp",
    "square_corners",
]

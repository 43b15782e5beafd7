"""Relative-pose refinement on inliers: Levenberg-Marquardt on SE(3) via ``camgeo.optim``.

Residual: the signed Sampson error of a ray pair under ``E = [t]_x R``, in pixels through
the focal length; ``cam2_from_cam1`` is one ``SE3`` block (left update). The scale of the
translation is not observable: damping keeps the step finite along it, and the result is
renormalized to a unit translation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo._validation import check_positive
from camgeo.epipolar.decompose import CAM2_FROM_CAM1
from camgeo.epipolar.estimators import _signed_sampson
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares
from camgeo.triangulation.two_view import ray_pairs_and_pose

__all__ = ["refine_relative_pose"]

# Forward-difference step (radians and baseline units, translation of norm 1): about
# sqrt(eps) for residuals of order 1 once divided by the focal length.
_DIFF_STEP = 1e-7


def refine_relative_pose(
    rays1: Any,
    rays2: Any,
    cam2_from_cam1: Pose,
    *,
    focal_px: float,
    loss: str = "cauchy",
    loss_scale_px: float = 1.0,
    max_iterations: int = 30,
) -> Pose:
    """Refine ``cam2_from_cam1`` on ray pairs by minimizing robust Sampson errors in pixels.

    Parameters
    ----------
    rays1, rays2 : array_like, shape (N, 3)
        Unit rays of the pairs (camera 1, camera 2), N >= 6.
    cam2_from_cam1 : Pose
        The start (e.g. from :func:`camgeo.epipolar.recover_relative_pose`).
    focal_px : float
        Pixels per radian, which makes the residuals pixels.
    loss, loss_scale_px : str, float
        A :mod:`camgeo.optim` robust loss and its scale in pixels.

    Returns
    -------
    Pose
        The refined ``cam2_from_cam1``, translation of norm 1 (its scale is
        unknown from two views).

    Raises
    ------
    ValueError
        N < 6, different N, non-finite rays, a batch of poses, focal_px <= 0.
    TypeError
        If ``cam2_from_cam1`` is not a Pose.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.lie import so3
    >>> rng = np.random.default_rng(0)
    >>> truth = Pose(np.asarray(so3.exp([0.05, -0.02, 0.1])), [0.8, 0.6, 0.0])
    >>> points = rng.uniform(-2, 2, (100, 3)) + [0, 0, 6]
    >>> rays1 = points / np.linalg.norm(points, axis=1, keepdims=True)
    >>> p2 = np.asarray(truth.apply(points))
    >>> rays2 = p2 / np.linalg.norm(p2, axis=1, keepdims=True)
    >>> start = Pose(np.asarray(so3.exp([0.06, -0.02, 0.1])), [0.78, 0.62, 0.05])
    >>> refined = refine_relative_pose(rays1, rays2, start, focal_px=500.0)
    >>> bool(refined.rotation_angle_to(truth) < 1e-8)
    True
    """
    y1, y2, rotation, translation = ray_pairs_and_pose(rays1, rays2, cam2_from_cam1, min_pairs=6)
    focal = check_positive("focal_px", focal_px)
    y1 = y1 / np.linalg.norm(y1, axis=1, keepdims=True)
    y2 = y2 / np.linalg.norm(y2, axis=1, keepdims=True)
    steps = Pose.exp(_DIFF_STEP * np.eye(6))
    d_rot = np.asarray(steps.rotation)
    d_trans = np.asarray(steps.translation)

    def sampson(pose):
        rotation = np.asarray(pose.rotation)
        translation = np.asarray(pose.translation)
        base = so3.hat(translation) @ rotation
        moved = so3.hat(d_rot @ translation + d_trans) @ (d_rot @ rotation)  # (6, 3, 3)
        values = _signed_sampson(np.concatenate([base[None], moved]), y1, y2) * focal
        jac = (values[1:] - values[0]) / _DIFF_STEP  # (6, N)
        return values[0], [jac.T]

    start = Pose(rotation, translation, frames=CAM2_FROM_CAM1)
    problem = Problem(
        [ParameterBlock("cam2_from_cam1", start)],
        [
            ResidualGroup(
                "sampson", sampson, ["cam2_from_cam1"], loss=loss, loss_scale=float(loss_scale_px)
            )
        ],
    )
    result = solve_least_squares(problem, max_iterations=max_iterations)
    pose = result.values["cam2_from_cam1"]
    translation = np.asarray(pose.translation)
    norm = np.linalg.norm(translation)
    if not result.success or not np.isfinite(norm) or norm == 0:
        return start
    return Pose._trusted(np.asarray(pose.rotation), translation / norm, CAM2_FROM_CAM1)

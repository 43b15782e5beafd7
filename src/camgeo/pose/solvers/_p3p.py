"""P3P: the camera pose from three rays and the three world points they observe.

Solves ``lambda_i * y_i = R @ x_i + t``, i = 1, 2, 3, with positive depths ``lambda_i``,
``y_i`` unit rays in the camera frame and ``x_i`` world points; ``(R, t)`` is returned as
``cam_from_world``, a :class:`~camgeo.lie.Pose`. Up to four real solutions.

Method: Lambda Twist (M. Persson and K. Nordberg, "Lambda Twist: An Accurate Fast
Robust Perspective Three Point (P3P) Solver", ECCV 2018), in C++ (``cpp/pose/p3p.cpp``).

Preconditions: the world points not collinear, the rays distinct directions of any
length (they are normalized); else no solution. Vectorized over samples.

See docs/solvers.md, "P3P".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _compiled
from camgeo.pose.solvers._common import PoseSolutions, check_correspondences

__all__ = ["p3p", "MAX_SOLUTIONS"]

#: The most real solutions a P3P problem has.
MAX_SOLUTIONS = 4


def p3p(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PoseSolutions:
    """Every camera pose that puts three world points on three rays (Lambda Twist).

    Parameters
    ----------
    rays_cam : array_like, shape (..., 3, 3)
        Three rays (rows) in the camera frame (x right, y down, z forward),
        e.g. ``camera.model.unproject(pixels)[0]``; any nonzero length.
        Leading axes are a batch of independent problems (RANSAC samples).
    points_world : array_like, shape (..., 3, 3)
        The three world points (rows) the rays observe; batch axes as
        ``rays_cam`` (they must match).
    check_finite : bool
        Refuse NaN and infinities.

    Returns
    -------
    PoseSolutions
        ``cam_from_world`` (Pose, shape (..., 4)) padded, ``num_solutions``
        (...) in [0, 4], ``valid`` (..., 4); ``to_list()`` on an unbatched
        problem gives ``list[Pose]``. A degenerate problem (collinear points)
        has 0 solutions.

    Raises
    ------
    ValueError
        Wrong shapes, NaN, zero rays, or a number of correspondences other
        than 3 ("p3p needs exactly 3 correspondences; got 4").

    Notes
    -----
    Solves ``lambda_i y_i = R x_i + t`` (see docs/solvers.md, "P3P" for the method
    and its reference). Every solution has positive depths and satisfies the
    three distance equations to rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> points_world = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    >>> cam_from_world = Pose.from_rvec_tvec([0.1, -0.2, 0.05], [0.2, -0.1, 4.0])
    >>> rays_cam = cam_from_world.apply(points_world)
    >>> solutions = p3p(rays_cam, points_world)
    >>> int(solutions.num_solutions) <= 4
    True
    >>> any(pose.allclose(cam_from_world.with_frames(("cam", "world")), rot_atol_rad=1e-10,
    ...                   trans_atol=1e-10) for pose in solutions.to_list())
    True
    """
    rays, points = check_correspondences(
        "p3p", rays_cam, points_world, exact=3, batched=True, check_finite=check_finite
    )
    if rays.shape != points.shape:
        raise ValueError(
            f"rays_cam has batch shape {rays.shape[:-2]} but points_world has batch shape "
            f"{points.shape[:-2]}"
        )
    batch = rays.shape[:-2]
    models, valid = p3p_kernel(rays.reshape(-1, 3, 3), points.reshape(-1, 3, 3))
    order = np.argsort(~valid, axis=1, kind="stable")
    valid = np.take_along_axis(valid, order, axis=1)
    models = np.take_along_axis(models, order[..., None, None], axis=1)
    rotation = np.where(valid[..., None, None], models[..., :3], np.eye(3))
    translation = np.where(valid[..., None], models[..., 3], 0.0)
    return PoseSolutions(
        rotation.reshape(batch + (4, 3, 3)),
        translation.reshape(batch + (4, 3)),
        np.count_nonzero(valid, axis=1).reshape(batch),
    )


def p3p_kernel(rays: np.ndarray, points: np.ndarray):
    """Lambda Twist on S problems: unit rays (S, 3, 3), points (S, 3, 3) -> padded solutions.

    Returns ``models (S, 4, 3, 4)``, each ``[R | t]`` of ``cam_from_world``,
    and ``valid (S, 4)``, which slots hold a solution (in any order; invalid
    slots hold ``[I | 0]``). No input checks: the RANSAC estimators call it
    with unit rays (float64 NumPy). One call of the compiled kernel
    (``cpp/pose/p3p.cpp``), about 0.4 us per problem.
    """
    rays = np.ascontiguousarray(rays, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    models = np.empty((rays.shape[0], 4, 3, 4))
    valid = np.empty((rays.shape[0], 4), dtype=bool)
    _compiled.core("pose").p3p_batch(rays, points, models, valid)
    return models, valid

"""EPnP: the camera pose from n >= 4 rays and world points, planar or not, in O(n).

Solves ``lambda_i * y_i = R @ x_i + t`` for ``(R, t)`` (returned as ``cam_from_world``),
in least squares for n > 4 and noisy data, with ``y_i`` rays in the camera frame.

Method: V. Lepetit, F. Moreno-Noguer and P. Fua, "EPnP: An Accurate O(n) Solution to
the PnP Problem", IJCV 81(2), 2009, on rays (any camera model), with Gauss-Newton on
the betas.

Preconditions: n >= 4, the world points neither coincident nor collinear (else
``success=False``); planar targets are detected and use three control points.

Computed in C++ (``cpp/pose/epnp.cpp``), one call.

See docs/solvers.md, "EPnP".
"""

from __future__ import annotations

from typing import Any

from camgeo.pose.solvers._common import (
    PnPResult,
    check_correspondences,
    shared_parameters,
    solve_compiled,
)

__all__ = ["epnp"]

_GAUSS_NEWTON_STEPS = 10


@shared_parameters
def epnp(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """The camera pose from n >= 4 rays and the world points they observe (EPnP).

    {parameters_rays_cam}
    points_world : array_like, shape (N, 3)
        The world points the rays observe, N >= 4; planar or not.
    {check_finite}

    Returns
    -------
    PnPResult
        ``cam_from_world`` (frames ``("cam", "world")``) and its RMS angular
        error; ``success=False`` with a ``reason`` for coincident or
        collinear points, or when the best fit puts the points behind the
        camera.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, zero rays, fewer than 4
        correspondences ("epnp needs at least 4 correspondences; got 3").

    Notes
    -----
    The method, its reference and preconditions are in docs/solvers.md, "EPnP".
    On noise-free data with N >= 5 it recovers the pose to rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=20, num_cameras=1)
    >>> cam_from_world = scene.cams_from_world[0]
    >>> rays_cam = cam_from_world.apply(scene.points_world)
    >>> result = epnp(rays_cam, scene.points_world)
    >>> result.success, bool(result.cam_from_world.rotation_angle_to(cam_from_world) < 1e-10)
    (True, True)
    """
    rays, points = check_correspondences(
        "epnp", rays_cam, points_world, minimum=4, check_finite=check_finite
    )
    return solve_compiled("epnp", rays, points)

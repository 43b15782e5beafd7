"""DLT: the camera pose from n >= 6 rays and non-coplanar world points, linearly.

Solves ``lambda_i * y_i = P @ [x_i; 1]`` for the 3 x 4 matrix ``P`` up to scale, then
``P ~ [R | t]`` gives ``cam_from_world``, a :class:`~camgeo.lie.Pose`.

Method: the direct linear transformation (Hartley & Zisserman, *Multiple View
Geometry*, 2nd ed., sec. 7.1) on calibrated rays; it minimizes an algebraic error.

Preconditions: n >= 6 points not on one plane; ``success=False`` for coplanar, collinear
or coincident points, a rank-deficient system, or a fit behind the camera.

Computed in C++ (``cpp/pose/dlt.cpp``), one call.

See docs/solvers.md, "DLT".
"""

from __future__ import annotations

from typing import Any

from camgeo.pose.solvers._common import (
    PnPResult,
    check_correspondences,
    shared_parameters,
    solve_compiled,
)

__all__ = ["dlt"]


@shared_parameters
def dlt(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """The camera pose from n >= 6 rays and non-coplanar world points (linear DLT).

    {parameters_rays_cam}
    points_world : array_like, shape (N, 3)
        The world points the rays observe, N >= 6, not all on one plane.
    {check_finite}

    Returns
    -------
    PnPResult
        ``cam_from_world`` and its RMS angular error; ``success=False`` with a
        ``reason`` for coplanar, collinear or coincident points, a
        rank-deficient system, or points behind the camera.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, zero rays, fewer than 6
        correspondences ("dlt needs at least 6 correspondences; got 5").

    Examples
    --------
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=20, num_cameras=1)
    >>> cam_from_world = scene.cams_from_world[0]
    >>> result = dlt(cam_from_world.apply(scene.points_world), scene.points_world)
    >>> result.success, bool(result.cam_from_world.rotation_angle_to(cam_from_world) < 1e-10)
    (True, True)
    """
    rays, points = check_correspondences(
        "dlt", rays_cam, points_world, minimum=6, check_finite=check_finite
    )
    return solve_compiled("dlt", rays, points)

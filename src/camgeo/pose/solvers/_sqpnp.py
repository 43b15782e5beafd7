"""SQPnP: the globally optimal camera pose from n >= 3 rays and world points, planar or not.

Minimizes ``sum_i |P_i (R @ x_i + t)|^2`` over rotations, ``P_i = I - y_i y_i^T`` the
projector onto the orthogonal complement of unit ray ``y_i`` (the squared distance of each
point from its ray's line), and returns ``(R, t)`` as ``cam_from_world``.

Method: G. Terzakis and M. Lourakis, "A Consistently Fast and Globally Optimal Solution to
the Perspective-n-Point Problem", ECCV 2020 (OpenCV's ``SOLVEPNP_SQPNP``), on rays: any
camera model, fisheye rays beyond 90 degrees included. One C++ call (``cpp/pose/sqpnp.cpp``).

Preconditions: n >= 3, the world points neither coincident nor collinear (else
``success=False``).

See docs/solvers.md, "SQPnP".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _compiled
from camgeo.pose.solvers._common import (
    PnPResult,
    check_correspondences,
    make_pose,
    shared_parameters,
)

__all__ = ["sqpnp"]

# The failure codes of camgeo::sqpnp (cpp/pose/sqpnp.h, SqpnpStatus) and their reasons.
SQPNP_REASONS = {
    1: "the world points are coincident: the pose is not determined",
    2: "the world points are collinear: the pose is not determined",
    3: "every ray has the same direction: the pose is not determined",
    4: "every minimum of the cost puts most points behind the camera",
    5: "the correspondences hold NaN or infinite values",
}


@shared_parameters
def sqpnp(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """The globally optimal camera pose from n >= 3 rays and the world points they observe.

    {parameters_rays_cam}
    points_world : array_like, shape (N, 3)
        The world points the rays observe, N >= 3; planar or not.
    {check_finite}

    Returns
    -------
    PnPResult
        ``cam_from_world`` (frames ``("cam", "world")``), the least-cost pose
        with most points in front of the camera, and its RMS angular error;
        ``success=False`` with a ``reason`` for coincident or collinear
        points, rays of one direction, or when every minimum puts the points
        behind the camera.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, zero rays, fewer than 3
        correspondences ("sqpnp needs at least 3 correspondences; got 2").

    Notes
    -----
    The cost is the squared distance of each camera-frame point from its
    ray's line (object space), the cost of OpenCV's ``SOLVEPNP_SQPNP``; the
    method, its reference and preconditions are in docs/solvers.md, "SQPnP".
    With N = 3 any of the up to four exact poses may be returned.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=20, num_cameras=1)
    >>> cam_from_world = scene.cams_from_world[0]
    >>> rays_cam = cam_from_world.apply(scene.points_world)
    >>> result = sqpnp(rays_cam, scene.points_world)
    >>> result.success, bool(result.cam_from_world.rotation_angle_to(cam_from_world) < 1e-10)
    (True, True)
    """
    rays, points = check_correspondences(
        "sqpnp", rays_cam, points_world, minimum=3, check_finite=check_finite
    )
    rotation, translation = np.empty((3, 3)), np.empty(3)
    status, rms_error_rad = _compiled.core("pose").sqpnp(
        np.ascontiguousarray(rays), np.ascontiguousarray(points), rotation, translation
    )
    if status:
        return PnPResult(None, False, SQPNP_REASONS[status])
    return PnPResult(make_pose(rotation, translation), True, "", rms_error_rad)

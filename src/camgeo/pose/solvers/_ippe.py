"""IPPE: the two candidate poses of a planar target from n >= 4 rays, and the square-marker case.

Solves ``lambda_i * y_i = R @ x_i + t`` for world points ``x_i`` on a plane, ``y_i`` unit
rays in the camera frame; ``(R, t)`` is returned as ``cam_from_world``. Both poses of the
flip ambiguity are returned, ranked by RMS angular error.

Method: T. Collins and A. Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV
109(3), 2014, in a virtual camera whose axis is the mean ray (fisheye rays work), in C++
(``cpp/pose/ippe.cpp``).

Preconditions: at least 4 coplanar, non-collinear points (else ``success=False``); every
ray within 90 degrees of the mean ray. ``ippe_square`` takes a square marker's corners
in OpenCV's ``SOLVEPNP_IPPE_SQUARE`` order.

See docs/solvers.md, "IPPE".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_positive
from camgeo.pose.solvers._common import (
    PnPResult,
    check_correspondences,
    shared_parameters,
    solve_compiled,
)

__all__ = ["ippe", "ippe_square", "square_corners"]


@shared_parameters
def ippe(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """Both candidate poses of a planar target, ranked by error (IPPE).

    {parameters_rays_cam}
    points_world : array_like, shape (N, 3)
        The coplanar world points the rays observe, N >= 4, in any plane.
    {check_finite}

    Returns
    -------
    PnPResult
        ``cam_from_world`` (the better candidate), ``candidates`` (both,
        best first) and ``candidate_errors_rad``; compare the two errors to
        judge the flip ambiguity. ``success=False`` with a ``reason`` for
        points that are not coplanar, collinear or coincident, a degenerate
        homography, rays spread over more than a hemisphere, or a best fit
        with the points behind the camera.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, zero rays, fewer than 4
        correspondences.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=12, num_cameras=1, planar=True)
    >>> cam_from_world = scene.cams_from_world[0]
    >>> result = ippe(cam_from_world.apply(scene.points_world), scene.points_world)
    >>> error = float(result.cam_from_world.rotation_angle_to(cam_from_world))
    >>> len(result.candidates), error < 1e-10
    (2, True)
    """
    rays, points = check_correspondences(
        "ippe", rays_cam, points_world, minimum=4, check_finite=check_finite
    )
    return solve_compiled("ippe", rays, points)


def square_corners(square_length: float) -> np.ndarray:
    """The four corners (4, 3) of a square marker in OpenCV's ``SOLVEPNP_IPPE_SQUARE`` order.

    ``(-s/2, s/2, 0)``, ``(s/2, s/2, 0)``, ``(s/2, -s/2, 0)``, ``(-s/2, -s/2, 0)``
    in the marker's frame (the world frame of :func:`ippe_square`).
    """
    half = 0.5 * check_positive("square_length", square_length)
    return np.array(
        [[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]]
    )


@shared_parameters
def ippe_square(rays_cam: Any, square_length: float, *, check_finite: bool = True) -> PnPResult:
    """Both candidate poses of a square marker from the rays through its four corners.

    Parameters
    ----------
    rays_cam : array_like, shape (4, 3)
        Rays in the camera frame through the corners, in the order of
        :func:`square_corners` (OpenCV's ``SOLVEPNP_IPPE_SQUARE`` order).
    square_length : float
        The side of the square, > 0, in the length unit of the returned
        translation.
    {check_finite}

    Returns
    -------
    PnPResult
        As :func:`ippe`: ``cam_from_world`` of the marker frame (the world
        here), both candidates ranked by error. The homography comes from
        the closed form of the square-to-quadrilateral map (Heckbert 1989)
        instead of a DLT.

    Raises
    ------
    ValueError
        Wrong shape, NaN, zero rays, a count other than 4, ``square_length <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> cam_from_marker = Pose.from_rvec_tvec([0.3, -0.2, 0.1], [0.05, -0.02, 0.8])
    >>> rays_cam = cam_from_marker.apply(square_corners(0.1))
    >>> result = ippe_square(rays_cam, 0.1)
    >>> bool(result.cam_from_world.translation_distance_to(cam_from_marker) < 1e-12)
    True
    """
    rays, points = check_square(rays_cam, square_length, check_finite=check_finite)
    return solve_compiled("ippe_square", rays, points, float(square_length))


def check_square(rays_cam: Any, square_length: float, *, check_finite: bool):
    """The input checks of :func:`ippe_square`: unit rays (4, 3) and the corners (4, 3)."""
    corners = square_corners(square_length)
    _, (rays_raw,), _ = as_float_arrays(
        {"rays_cam": (rays_cam, "(N, 3)")}, check_finite=check_finite, xp=_backend.numpy_xp
    )
    if rays_raw.shape[0] != 4:
        raise ValueError(f"ippe_square needs exactly 4 correspondences; got {rays_raw.shape[0]}")
    return check_correspondences("ippe_square", rays_raw, corners, check_finite=False)

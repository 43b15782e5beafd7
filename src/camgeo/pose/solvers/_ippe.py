"""IPPE: the two candidate poses of a planar target from n >= 4 rays, and the square-marker case.

Solves ``lambda_i * y_i = R @ x_i + t`` for world points ``x_i`` on a plane, ``y_i`` unit
rays in the camera frame; ``(R, t)`` is returned as ``cam_from_world``. Both poses of the
flip ambiguity are returned, ranked by RMS angular error.

Method: T. Collins and A. Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV
109(3), 2014, in a virtual camera whose axis is the mean ray (fisheye rays work).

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
from camgeo.homogeneous import homography_dlt
from camgeo.pose.solvers._common import (
    PnPResult,
    candidate_result,
    check_correspondences,
    check_points_and_shape,
    shared_parameters,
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
    rays, points, (centre, axes, spreads), shape = check_points_and_shape(
        "ippe", rays_cam, points_world, minimum=4, check_finite=check_finite
    )
    if shape != "planar":
        what = "not coplanar (use epnp)" if shape == "general" else shape
        return PnPResult(None, False, f"the world points are {what}: IPPE needs a plane")
    # plane_from_world: p_plane = axes @ (p_world - centre); the plane is z = 0.
    plane_xy = (points - centre) @ axes[:2].T
    virtual, reason = _virtual_camera(rays)
    if reason:
        return PnPResult(None, False, reason)
    rays_v = rays @ virtual.T
    normalized = rays_v[:, :2] / rays_v[:, 2:]
    homography, valid = homography_dlt(plane_xy, normalized, check_finite=False)
    if not bool(valid):
        return PnPResult(None, False, "the plane-to-image homography is degenerate")
    return _finish(rays, points, rays_v, virtual, np.asarray(homography), plane_xy, centre, axes)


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
    corners = square_corners(square_length)
    _, (rays_raw,), _ = as_float_arrays(
        {"rays_cam": (rays_cam, "(N, 3)")}, check_finite=check_finite, xp=_backend.numpy_xp
    )
    if rays_raw.shape[0] != 4:
        raise ValueError(f"ippe_square needs exactly 4 correspondences; got {rays_raw.shape[0]}")
    rays, points = check_correspondences("ippe_square", rays_raw, corners, check_finite=False)
    virtual, reason = _virtual_camera(rays)
    if reason:
        return PnPResult(None, False, reason)
    rays_v = rays @ virtual.T
    normalized = rays_v[:, :2] / rays_v[:, 2:]
    homography = _square_homography(normalized, float(square_length))
    if homography is None:
        return PnPResult(
            None, False, "the corners' image is degenerate (three of them on one line)"
        )
    return _finish(rays, points, rays_v, virtual, homography, points[:, :2], np.zeros(3), np.eye(3))


# Helpers ------------------------------------------------------------------------------------


def _virtual_camera(rays: np.ndarray):
    """The rotation ``virtual_from_cam`` whose optical axis is the mean ray, or a reason."""
    mean = rays.mean(axis=0)
    length = np.linalg.norm(mean)
    if length < 1e-9:
        return None, "the rays spread over the whole sphere: no image plane sees them all"
    axis = mean / length
    if np.min(rays @ axis) <= 1e-9:
        return None, "the rays spread over more than a hemisphere: no image plane sees them all"
    return _rotation_to_axis(axis).T, ""


def _rotation_to_axis(direction: np.ndarray) -> np.ndarray:
    """The rotation that takes the optical axis (0, 0, 1) to a unit ``direction``, shortest arc.

    Rodrigues with axis ``e_z x d`` and ``cos = d_z``, written so that it is
    exact at ``d = e_z`` and continuous elsewhere except at ``d = -e_z``
    (which the callers exclude: it is where ``1 + d_z`` vanishes).
    """
    x, y, z = direction
    k = 1.0 / (1.0 + z)
    return np.array(
        [
            [1.0 - k * x * x, -k * x * y, x],
            [-k * x * y, 1.0 - k * y * y, y],
            [-x, -y, z],
        ]
    )


def _finish(rays, points, rays_v, virtual, homography, plane_xy, centre, axes) -> PnPResult:
    """IPPE's two rotations from the homography at the plane origin, their translations, ranked."""
    h = homography / homography[2, 2]
    v = h[:2, 2]
    jac = h[:2, :2] - np.outer(v, h[2, :2])
    rotation_v = _rotation_to_axis(np.append(v, 1.0) / np.sqrt(1.0 + v @ v))
    b_matrix = np.hstack([np.eye(2), -v[:, None]]) @ rotation_v[:, :2]
    a_matrix = np.linalg.solve(b_matrix, jac)
    gamma = np.linalg.svd(a_matrix, compute_uv=False)[0]
    if not gamma > 0:
        return PnPResult(None, False, "the plane-to-image homography is degenerate")
    r22 = a_matrix / gamma
    rest = np.eye(2) - r22.T @ r22
    b = np.array([np.sqrt(max(rest[0, 0], 0.0)), np.sqrt(max(rest[1, 1], 0.0))])
    if rest[0, 1] < 0:
        b[1] = -b[1]
    # Least squares on the rays' lines: t = -(sum P_i)^-1 sum P_i R x_i, P_i = I - y_i y_i^T.
    projector_sum = len(rays_v) * np.eye(3) - rays_v.T @ rays_v
    plane_points = np.hstack([plane_xy, np.zeros((len(plane_xy), 1))])
    candidates = []
    for sign in (1.0, -1.0):
        col1 = np.append(r22[:, 0], sign * b[0])
        col2 = np.append(r22[:, 1], sign * b[1])
        rotation_plane = rotation_v @ np.column_stack([col1, col2, np.cross(col1, col2)])
        rotated = plane_points @ rotation_plane.T
        along = np.sum(rotated * rays_v, axis=1)
        rhs = rotated.sum(axis=0) - rays_v.T @ along
        translation_v = -np.linalg.solve(projector_sum, rhs)
        # cam_from_world = cam_from_virtual @ virtual_from_plane @ plane_from_world.
        rotation = virtual.T @ rotation_plane @ axes
        translation = virtual.T @ translation_v - rotation @ centre
        candidates.append((rotation, translation))
    return candidate_result(rays, points, candidates, "no candidate pose", keep_candidates=True)


def _square_homography(corners_px: np.ndarray, side: float):
    """Closed-form homography from the square of :func:`square_corners` to four image points.

    Heckbert's unit-square-to-quadrilateral map ("Fundamentals of Texture
    Mapping and Image Warping", 1989, sec. 2.2.3) composed with the
    similarity from the marker square to the unit square. None when three
    image points are collinear.
    """
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = corners_px
    sx, sy = x0 - x1 + x2 - x3, y0 - y1 + y2 - y3
    dx1, dx2, dy1, dy2 = x1 - x2, x3 - x2, y1 - y2, y3 - y2
    den = dx1 * dy2 - dx2 * dy1
    scale = max(np.abs(corners_px).max(), 1.0) ** 2
    if abs(den) <= 1e-12 * scale:
        return None
    g = (sx * dy2 - dx2 * sy) / den
    h = (dx1 * sy - sx * dy1) / den
    unit = np.array(
        [
            [x1 - x0 + g * x1, x3 - x0 + h * x3, x0],
            [y1 - y0 + g * y1, y3 - y0 + h * y3, y0],
            [g, h, 1.0],
        ]
    )
    # Marker (x, y) -> unit square (u, v): u = x / s + 1/2, v = -y / s + 1/2.
    to_unit = np.array([[1.0 / side, 0.0, 0.5], [0.0, -1.0 / side, 0.5], [0.0, 0.0, 1.0]])
    homography = unit @ to_unit
    if abs(np.linalg.det(homography)) <= 1e-12 * np.abs(homography).max() ** 3:
        return None
    return homography

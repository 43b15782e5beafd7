"""DLT: the camera pose from n >= 6 rays and non-coplanar world points, linearly.

Solves ``lambda_i * y_i = P @ [x_i; 1]`` for the 3 x 4 matrix ``P`` up to scale, then
``P ~ [R | t]`` gives ``cam_from_world``, a :class:`~camgeo.lie.Pose`.

Method: the direct linear transformation (Hartley & Zisserman, *Multiple View
Geometry*, 2nd ed., sec. 7.1) on calibrated rays; it minimizes an algebraic error.

Preconditions: n >= 6 points not on one plane; ``success=False`` for coplanar, collinear
or coincident points, a rank-deficient system, or a fit behind the camera.

See docs/solvers.md, "DLT".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo.pose.solvers._common import (
    PnPResult,
    candidate_result,
    check_points_and_shape,
    shared_parameters,
    tangent_bases,
)

__all__ = ["dlt"]

# Second-smallest over largest singular value of the normalized system below which the
# null space is not one-dimensional (a family of solutions): sqrt(eps) for float64.
_RANK_TOL = 1.5e-8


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
    rays, points, _, shape = check_points_and_shape(
        "dlt", rays_cam, points_world, minimum=6, check_finite=check_finite
    )
    if shape != "general":
        what = "coplanar (use ippe or epnp)" if shape == "planar" else shape
        return PnPResult(None, False, f"the world points are {what}: the DLT needs depth")
    centre = points.mean(axis=0)
    scale = np.sqrt(3.0) / np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1)))
    homogeneous = np.hstack([(points - centre) * scale, np.ones((len(points), 1))])  # (N, 4)
    bases = tangent_bases(rays)  # (N, 2, 3)
    system = (bases[:, :, :, None] * homogeneous[:, None, None, :]).reshape(2 * len(points), 12)
    r_factor = np.linalg.qr(system, mode="r")
    _, singular, vt = np.linalg.svd(r_factor)
    if singular[-2] <= _RANK_TOL * singular[0]:
        return PnPResult(None, False, "the DLT system is rank deficient: the pose is not unique")
    normalized = vt[-1].reshape(3, 4)
    # Undo the normalization: P = P_n @ [[s I, -s c], [0, 1]].
    projection = np.hstack(
        [normalized[:, :3] * scale, normalized[:, 3:] - scale * normalized[:, :3] @ centre[:, None]]
    )
    if np.linalg.det(projection[:, :3]) < 0:
        projection = -projection
    u, s, vt3 = np.linalg.svd(projection[:, :3])
    rotation = u @ vt3
    translation = projection[:, 3] / np.mean(s)
    return candidate_result(rays, points, [(rotation, translation)], "no pose", bases=bases)

"""Refine a camera pose on its pixels: reprojection error through the camera model, by LM.

Minimizes ``0.5 * sum_i rho(|project(cam_from_world @ x_i) - u_i|^2)`` over
``cam_from_world`` with :func:`camgeo.optim.solve_least_squares`, where
``project`` is the camera model's own projection (any distortion, fisheye
included) and ``rho`` a robust loss of :mod:`camgeo.optim.losses` (plain
least squares by default). The Jacobian is the model's analytic
``d pixel / d point`` times ``d point / d step = [I | -hat(p_cam)]`` of the
pose's left update ``cam_from_world <- Pose.exp((v, w)) @ cam_from_world``.

The covariance of the pose is ``sigma^2 (J^T J)^-1`` at the solution, over
the same tangent coordinates ``(v, w)`` (translation first, in the length
unit of the points, then rotation in radians, both in the camera frame), with
``sigma`` the pixel noise: given, or estimated from the residuals
(``2 cost / (2 N - 6)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._compiled import fast
from camgeo._validation import as_float_arrays, check_positive, shape_error
from camgeo.camera._lens import lens_spec
from camgeo.lie.se3 import Pose

# The losses of camgeo._core.pose.refine_camera_pose by code: optim.LOSSES in its order
# (held to it by tests/pose/test_compiled_pose.py; importing optim here would load SciPy).
LOSS_CODES = {
    name: k
    for k, name in enumerate(
        ("linear", "huber", "soft_l1", "cauchy", "arctan", "tukey", "sigma_consensus")
    )
}
# Its termination codes below this one are optim.Termination's converged ones.
_CONVERGED_CODES = 4

__all__ = ["PoseRefinement", "refine_camera_pose"]


@dataclass(frozen=True, repr=False)
class PoseRefinement:
    """The refined pose, its uncertainty and how well it fits.

    Attributes
    ----------
    cam_from_world : Pose
        The refined extrinsics, frames ``("cam", "world")``.
    covariance : ndarray, shape (6, 6)
        Covariance of the left-update tangent ``(v, w)`` at the solution (see
        the module docstring); NaN where the points do not determine the pose.
    residuals_px : ndarray, shape (N, 2)
        ``project(points) - pixels`` at the solution (0 for points left out).
    used : ndarray of bool, shape (N,)
        The points in the problem: the ``mask`` given, less those behind the
        camera at the start.
    rms_error_px : float
        RMS reprojection error (the norm of each residual) over ``used``.
    success : bool
        The optimizer converged and every used point stayed in front.
    reason : str
    num_iterations : int
    """

    cam_from_world: Pose
    covariance: np.ndarray
    residuals_px: np.ndarray
    used: np.ndarray
    rms_error_px: float
    success: bool
    reason: str
    num_iterations: int

    def __repr__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        return (
            f"PoseRefinement({head}, cam_from_world={self.cam_from_world!r}, "
            f"rms_error_px={self.rms_error_px:.4g}, points={int(self.used.sum())})"
        )


def refine_camera_pose(
    points_world: Any,
    pixels: Any,
    camera: Any,
    cam_from_world: Pose | None = None,
    *,
    mask: Any = None,
    loss: str = "linear",
    loss_scale_px: float = 1.0,
    noise_px: float | None = None,
    max_iterations: int = 50,
    check_finite: bool = True,
) -> PoseRefinement:
    """Refine ``cam_from_world`` by minimizing the reprojection error through the camera model.

    Parameters
    ----------
    points_world : array_like, shape (N, 3)
        World points.
    pixels : array_like, shape (N, 2)
        Their observed pixels (camgeo's convention: integer coordinates are
        pixel centres).
    camera : Camera or CameraModel
        The intrinsics (any registered model); a Camera's pose is the start
        unless ``cam_from_world`` is given.
    cam_from_world : Pose, optional
        The starting extrinsics.
    mask : array_like of bool, shape (N,), optional
        The points to use (the inliers of a robust estimate); all by default.
    loss : str or Loss
        A loss of :mod:`camgeo.optim.losses` (``"linear"``, ``"huber"``,
        ``"cauchy"``, ...) on each point's squared pixel error, or a Loss
        instance (with its own scale).
    loss_scale_px : float
        The scale in pixels of a loss given by name, > 0.
    noise_px : float, optional
        The pixel noise (standard deviation per coordinate) for the
        covariance; estimated from the residuals when None.
    max_iterations : int
        Most LM iterations.
    check_finite : bool
        Refuse NaN and infinities.

    Returns
    -------
    PoseRefinement
        Always; ``success=False`` with a reason when fewer than 3 points are
        usable or the optimizer did not converge.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, a non-positive scale or noise.
    TypeError
        A camera that is neither a Camera nor a CameraModel.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose, create_camera
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=50, num_cameras=1, noise_px=0.5)
    >>> camera = create_camera(fx=500.0, image_size=scene.image_size)
    >>> truth = scene.cams_from_world[0]
    >>> start = Pose.exp([0.05, 0.0, -0.05, 0.01, -0.02, 0.01]) @ truth
    >>> obs = scene.observations
    >>> refined = refine_camera_pose(scene.points_world[obs.point_idx], obs.pixels, camera, start)
    >>> refined.success, bool(refined.cam_from_world.rotation_angle_to(truth) < 0.005)
    (True, True)
    >>> refined.covariance.shape
    (6, 6)
    """
    model = getattr(camera, "model", camera)
    if not hasattr(model, "project_with_jacobians"):
        raise TypeError(f"camera must be a Camera or a CameraModel; got {type(camera).__name__}")
    if cam_from_world is None:
        if not hasattr(camera, "cam_from_world"):
            raise TypeError("cam_from_world must be given with a CameraModel (it has no pose)")
        cam_from_world = camera.cam_from_world
    if not isinstance(cam_from_world, Pose):
        raise TypeError(f"cam_from_world must be a Pose; got {type(cam_from_world).__name__}")
    loss_scale_px = check_positive("loss_scale_px", loss_scale_px)
    if noise_px is not None:
        noise_px = check_positive("noise_px", noise_px)
    _, (points, pixels), sizes = as_float_arrays(
        {"points_world": (points_world, "(N, 3)"), "pixels": (pixels, "(N, 2)")},
        check_finite=check_finite,
        xp=_backend.numpy_xp,
    )
    points, pixels = np.asarray(points), np.asarray(pixels)
    n = sizes["N"]
    used = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).copy()
    if used.shape != (n,):
        raise shape_error("mask", f"({n},)", used)
    # A Pose is a rotation by construction (checked there unless the caller vouched for it).
    start = Pose._trusted(
        _backend.to_numpy(cam_from_world.rotation).astype(np.float64),
        _backend.to_numpy(cam_from_world.translation).astype(np.float64),
        ("cam", "world"),
    )
    compiled = _compiled_refinement(
        model, points, pixels, used, start, loss, loss_scale_px, noise_px, max_iterations
    )
    if compiled is not None:
        return compiled
    # the optimizer (and SciPy's sparse matrices) load only when the generic path refines
    from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares

    _, front = model.project(start.apply(points, check_finite=False), check_finite=False)
    used &= _backend.to_numpy(front)
    idx = np.flatnonzero(used)
    nan6 = np.full((6, 6), np.nan)
    if len(idx) < 3:
        return _too_few(start, used, len(idx))
    sub_points, sub_pixels = points[idx], pixels[idx]
    group = ResidualGroup(
        "pixels",
        _reprojection(sub_points, sub_pixels, model),
        ["cam_from_world"],
        loss=loss,
        loss_scale=loss_scale_px if isinstance(loss, str) else None,  # a Loss has its own
    )
    problem = Problem([ParameterBlock("cam_from_world", start)], [group])
    result = solve_least_squares(problem, max_iterations=max_iterations)
    pose = result.values["cam_from_world"].with_frames(("cam", "world"))
    variance = "estimate" if noise_px is None else noise_px * noise_px
    covariance = result.covariance(residual_variance=variance)
    matrix = covariance.matrix if covariance.success and covariance.rank == 6 else nan6
    projected, front = model.project(pose.apply(sub_points, check_finite=False), check_finite=False)
    residuals = np.zeros((n, 2))
    residuals[idx] = _backend.to_numpy(projected) - sub_pixels
    rms = float(np.sqrt(np.mean(np.sum(residuals[idx] ** 2, axis=1))))
    success, reason = bool(result.success), result.reason if not result.success else ""
    if not np.all(_backend.to_numpy(front)):
        success, reason = False, _BEHIND
    return PoseRefinement(
        pose, np.asarray(matrix), residuals, used, rms, success, reason, result.num_iterations
    )


_BEHIND = "the refined pose puts some of the points behind the camera"


def _too_few(start: Pose, used: np.ndarray, count: int) -> PoseRefinement:
    """The failure for fewer than 3 usable points (nothing is refined)."""
    reason = f"{count} usable points (in the mask and in front of the camera); 3 needed"
    n = len(used)
    return PoseRefinement(
        start, np.full((6, 6), np.nan), np.zeros((n, 2)), used, float("nan"), False, reason, 0
    )


def _compiled_refinement(
    model, points, pixels, used, start, loss, loss_scale_px, noise_px, max_iterations
) -> PoseRefinement | None:
    """The refinement in one compiled call (camgeo._core.pose), or None for the generic path.

    Taken for a camera model that camera/lens.h computes (``lens_spec``), a loss named in
    ``optim.LOSSES`` and a valid ``max_iterations``; the loop is optim's, on the same
    problem (tests/pose/test_compiled_pose.py holds the two to 1e-9).
    """
    kernels = fast.pose
    if kernels is None or not isinstance(loss, str) or loss not in LOSS_CODES:
        return None
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int):
        return None
    if max_iterations < 0:
        return None
    spec = lens_spec(model)
    if spec is None:
        return None
    n = len(points)
    residuals = np.empty((n, 2))
    out = kernels.refine_camera_pose(
        *spec,
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(pixels, dtype=np.float64),
        used,
        start.rotation,
        start.translation,
        LOSS_CODES[loss],
        float(loss_scale_px),
        max_iterations,
        -1.0 if noise_px is None else float(noise_px),
        residuals,
    )
    count = out[0]
    if count < 3:
        return _too_few(start, used, count)
    (
        _,
        rotation,
        translation,
        code,
        iterations,
        failed_at,
        jacobian,
        solver,
        covariance,
        front,
        rms,
    ) = out
    success = code < _CONVERGED_CODES
    reason = "" if success else _reason(code, max_iterations, failed_at, jacobian, solver)
    if not front:
        success, reason = False, _BEHIND
    pose = Pose._trusted(rotation, translation, ("cam", "world"))
    return PoseRefinement(pose, covariance, residuals, used, rms, success, reason, iterations)


def _reason(code, max_iterations, failed_at, jacobian, solver) -> str:
    """optim's reason text for a refinement that did not converge (termination ``code``)."""
    # optim (and SciPy) load only for a failure's text
    from camgeo.optim.lm import MAX_DAMPING, Termination

    termination = tuple(Termination)[code]
    if termination is Termination.MAX_ITERATIONS:
        detail = f"({max_iterations} reached)"
    elif termination is Termination.NO_DECREASE:
        detail = (
            "(the linear solver failed)"
            if solver
            else f"(damping above {MAX_DAMPING:g}; check the Jacobians with check_jacobians)"
        )
    else:
        what = (
            "a non-finite Jacobian for block 'cam_from_world'"
            if jacobian
            else ("non-finite residuals")
        )
        where = "the start" if failed_at == 0 else f"iteration {failed_at}"
        detail = f"(residual group 'pixels' returned {what} at {where})"
    return f"{termination.value} {detail}"


def _reprojection(points, pixels, model):
    """The residual group's function: pixel errors (M, 2) and their Jacobian (M, 2, 6).

    ``d pixel / d step = (d pixel / d p_cam) [I | -hat(p_cam)]`` for the left
    update of ``cam_from_world`` (the SE3 manifold of :mod:`camgeo.optim`).
    """

    def reprojection(pose):
        rotation, translation = np.asarray(pose.rotation), np.asarray(pose.translation)
        points_cam = points @ rotation.T + translation
        projected, _, d_pixel, _ = model.project_with_jacobians(points_cam, check_finite=False)
        projected = _backend.to_numpy(projected)
        d_pixel = _backend.to_numpy(d_pixel)  # (M, 2, 3)
        jacobian = np.empty(d_pixel.shape[:2] + (6,))
        jacobian[..., :3] = d_pixel
        # Row g of d pixel / d p_cam times -hat(p_cam) is p_cam x g.
        jacobian[..., 3:] = np.cross(points_cam[:, None, :], d_pixel)
        return projected - pixels, [jacobian]

    return reprojection

"""Triangulation of many points from two or more views each: :func:`triangulate_points`.

Every point of an :class:`~camgeo.observations.Observations` is triangulated
in one call, each from the images that see it (points may be seen by
different subsets of the cameras). The pixels are unprojected by each
camera's own model (``model.unproject``: any model, distorted pinhole or
fisheye), so the closed-form methods work on rays; the optional refinement
minimizes the reprojection error in pixels through ``model.project``.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._results import Result
from camgeo._validation import check_choice, check_open_interval, check_positive
from camgeo.camera._lens import PINHOLE, lens_spec
from camgeo.camera.camera import Camera, as_camera_list
from camgeo.observations import Observations
from camgeo.triangulation.refine import (
    Views,
    contiguous,
    evaluate_points,
    model_groups,
    normal_equations,
    refine_points,
)

__all__ = ["REASONS", "TriangulationResult", "triangulate_points"]

#: What ``TriangulationResult.status`` codes mean, by code.
REASONS = (
    "ok",
    "too few views",  # fewer than 2 views whose pixel the camera model can unproject
    "degenerate",  # parallel rays (a point at infinity) or zero baseline
    "behind camera",  # not in front of every camera that sees it
    "small angle",  # triangulation angle below min_angle_deg
    "large error",  # a reprojection error above max_error_px
)
_OK, _TOO_FEW, _DEGENERATE, _BEHIND, _SMALL_ANGLE, _LARGE_ERROR = range(6)
_METHODS = ("linear", "midpoint", "optimal")


@dataclass(frozen=True, repr=False)
class TriangulationResult(Result):
    """Triangulated points and, per point, how well they are determined.

    Attributes
    ----------
    points_world : ndarray, shape (P, 3)
        The points in the world frame (the cameras' length unit). NaN where
        no position was computed (status "too few views" or "degenerate");
        points that were computed but failed a check (behind a camera, small
        angle, large error) keep their position, with ``valid`` False.
    valid : ndarray of bool, shape (P,)
        ``status == 0``: triangulated and every check passed.
    status : ndarray of int8, shape (P,)
        Index into :data:`REASONS` (0 "ok"; see ``reason_counts``).
    reprojection_error_px : ndarray, shape (P,)
        RMS over the point's views of the pixel distance between the
        projection and the observation; inf where a camera cannot project
        the point (behind a pinhole camera), NaN where not computed.
    max_reprojection_error_px : ndarray, shape (P,)
        The largest of those distances.
    triangulation_angle_deg : ndarray, shape (P,)
        The largest angle between the rays from the cameras' centres to the
        point, in degrees; NaN where not computed.
    in_front : ndarray of bool, shape (P,)
        The point lies in front of every camera of its views: the camera
        model projects it and its depth along the observed ray is positive.
    num_views : ndarray of int64, shape (P,)
        Views used: observations whose pixel the camera model can unproject.
    covariance : ndarray, shape (P, 3, 3), or None
        ``sigma^2 (J^T J)^-1`` at the point (J: the pixels' derivative with
        respect to the point), world units squared, when a pixel noise sigma
        was given; NaN for points that are not ``valid``.
    method : str
        The closed-form method used ("linear", "midpoint" or "optimal").
    refined : bool
        Whether the points were refined by Levenberg-Marquardt.
    num_iterations : int
        Refinement iterations run (the most of any point; 0 without refinement).
    success : bool
        At least one point is ``valid``.
    reason : str
        Why no point is ("" when one is); ``reasons`` gives each point's.
    """

    points_world: np.ndarray
    valid: np.ndarray
    status: np.ndarray
    reprojection_error_px: np.ndarray
    max_reprojection_error_px: np.ndarray
    triangulation_angle_deg: np.ndarray
    in_front: np.ndarray
    num_views: np.ndarray
    covariance: np.ndarray | None
    method: str
    refined: bool
    num_iterations: int

    @property
    def num_valid(self) -> int:
        return int(np.count_nonzero(self.valid))

    @property
    def success(self) -> bool:
        return self.num_valid > 0

    @property
    def reason(self) -> str:
        if self.success:
            return ""
        return "no point passed the checks" if self.valid.size else "no points"

    @property
    def reasons(self) -> np.ndarray:
        """The reason of each point as text, shape (P,)."""
        return np.asarray(REASONS, dtype=object)[self.status]

    @property
    def reason_counts(self) -> dict[str, int]:
        """How many points have each status, for the statuses that occur: ``{"ok": 98, ...}``."""
        counts = np.bincount(self.status, minlength=len(REASONS))
        return {REASONS[code]: int(n) for code, n in enumerate(counts) if n}

    def _repr_fields(self) -> str:
        errors = self.reprojection_error_px[self.valid]
        median = f"{np.median(errors):.3g} px" if errors.size else "-"
        bad = ", ".join(f"{k}={v}" for k, v in self.reason_counts.items() if k != "ok")
        return (
            f"method={self.method!r}, refined={self.refined}, "
            f"valid={self.num_valid}/{self.valid.size}, median error={median}"
            + (f", invalid: {bad}" if bad else "")
        )


def triangulate_points(
    cameras: Any,
    observations: Observations,
    *,
    method: str = "linear",
    refine: bool = False,
    max_iterations: int = 20,
    min_angle_deg: float = 0.0,
    max_error_px: float | None = None,
    covariance_sigma_px: float | None = None,
) -> TriangulationResult:
    """Triangulate every point of ``observations`` from the cameras that see it.

    Parameters
    ----------
    cameras : sequence of Camera, or Camera of shape (num_images,)
        One camera per image, any model, with ``cam_from_world``.
    observations : Observations
        Point ``point_idx[k]`` seen in image ``image_idx[k]`` at ``pixels[k]``
        (camgeo's pixel convention). A point may be seen by any subset.
    method : {"linear", "midpoint", "optimal"}
        The DLT on the rays (H&Z sec. 12.2), the point nearest all rays, or
        Lindstrom's niter2 for two-view points (others fall back to linear).
    refine : bool
        Refine each point by Levenberg-Marquardt on its reprojection error.
    max_iterations : int
        The most refinement iterations (>= 1).
    min_angle_deg : float
        Points whose triangulation angle is below this (degrees, in
        [0, 180)) are marked "small angle" (0: no check; COLMAP uses 1.5).
    max_error_px : float, optional
        Points with a reprojection error above this in any view are marked
        "large error" (> 0; None: no check).
    covariance_sigma_px : float, optional
        Standard deviation of the pixel noise (per coordinate, > 0); when
        given, the result carries each point's covariance.

    Returns
    -------
    TriangulationResult
        Per point: ``points_world`` (P, 3), ``valid``, ``status`` and the
        checks; ``reason_counts`` counts the reasons.

    Raises
    ------
    TypeError
        ``observations`` not an :class:`Observations`, a camera not a
        :class:`Camera`, an option of the wrong type.
    ValueError
        Not one camera per image, an unknown method, an option out of range.

    Examples
    --------
    >>> from camgeo import Camera, create_camera
    >>> from camgeo.lie import Pose
    >>> from camgeo.observations import Observations
    >>> model = create_camera(fx=500.0, image_size=(640, 480)).model
    >>> cameras = [Camera(model), Camera(model, Pose(np.eye(3), [-1.0, 0.0, 0.0]))]
    >>> point = np.array([0.5, 0.2, 4.0])
    >>> pixels = [cam.project(point[None])[0][0] for cam in cameras]
    >>> obs = Observations([0, 0], [0, 1], pixels)
    >>> result = triangulate_points(cameras, obs)
    >>> np.round(result.points_world, 9) + 0.0, result.valid
    (array([[0.5, 0.2, 4. ]]), array([ True]))

    See docs/triangulation.md, "triangulate_points".
    """
    if not isinstance(observations, Observations):
        raise TypeError(f"observations must be an Observations; got {type(observations).__name__}")
    check_choice("method", method, _METHODS)
    if not isinstance(refine, bool):
        raise TypeError(f"refine must be a bool; got {type(refine).__name__}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, numbers.Integral):
        raise TypeError(f"max_iterations must be an int; got {type(max_iterations).__name__}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1; got {max_iterations}")
    min_angle = _nonnegative_angle(min_angle_deg)
    max_error = None if max_error_px is None else check_positive("max_error_px", max_error_px)
    sigma = (
        None
        if covariance_sigma_px is None
        else check_positive("covariance_sigma_px", covariance_sigma_px)
    )
    compiled = _compiled_triangulate(
        cameras, observations, method, refine, max_iterations, min_angle, max_error, sigma
    )
    if compiled is not None:
        return compiled
    camera_list = as_camera_list("cameras", cameras, observations.num_images)
    rotations, translations, focal = _camera_arrays(camera_list)
    centres = -np.einsum("cji,cj->ci", rotations, translations)  # -R^T t

    kernels = _compiled.core("triangulation")
    point_idx, image_idx, pixels = (
        observations.point_idx,
        observations.image_idx,
        observations.pixels,
    )
    num_points = observations.num_points
    image_order, image_offsets = kernels.group_by_index(image_idx, len(camera_list))
    rays, usable = _unproject(camera_list, pixels, image_order, image_offsets)
    order, offsets = kernels.group_by_index(point_idx, num_points)
    code = {"linear": kernels.METHOD_LINEAR, "midpoint": kernels.METHOD_MIDPOINT}.get(
        method, kernels.METHOD_OPTIMAL
    )
    points, status = kernels.triangulate(
        rays, usable, image_idx, order, offsets, rotations, centres, focal, code
    )
    num_views = np.bincount(point_idx[usable], minlength=num_points).astype(np.int64)

    by_image = [
        image_order[a:b][usable[image_order[a:b]]]
        for a, b in zip(image_offsets[:-1], image_offsets[1:], strict=True)
    ]
    views = Views(camera_list, rotations, translations, point_idx, image_idx, pixels, by_image)
    iterations = 0
    if refine:
        points, iterations = refine_points(views, points, status == _OK, max_iterations)

    # The checks, over the usable views of every triangulated point.
    located = status == _OK
    evaluated, residuals, projected, d_cam, points_cam = evaluate_points(
        views, points, located, jacobians=sigma is not None
    )
    squared, front = kernels.observation_checks(evaluated, residuals, projected, rays, points_cam)
    rms, worst, in_front, angle = kernels.reduce_per_point(
        order, offsets, evaluated, image_idx, squared, front, points, centres
    )
    status = status.copy()
    status[located & ~in_front] = _BEHIND
    status[(status == _OK) & (angle < min_angle)] = _SMALL_ANGLE
    if max_error is not None:
        status[(status == _OK) & (worst > max_error)] = _LARGE_ERROR
    valid = status == _OK

    covariance = None
    if sigma is not None:
        hessian, _, _ = normal_equations(views, evaluated, residuals, projected, d_cam, num_points)
        covariance = np.full((num_points, 3, 3), np.nan)
        determinant = np.linalg.det(hessian[valid])
        invertible = np.flatnonzero(valid)[np.abs(determinant) > 1e-300]
        covariance[invertible] = sigma**2 * np.linalg.inv(hessian[invertible])
    return TriangulationResult(
        points_world=points,
        valid=valid,
        status=status,
        reprojection_error_px=rms,
        max_reprojection_error_px=worst,
        triangulation_angle_deg=angle,
        in_front=in_front,
        num_views=num_views,
        covariance=covariance,
        method=method,
        refined=refine,
        num_iterations=iterations,
    )


def _compiled_triangulate(
    cameras, observations, method, refine, max_iterations, min_angle, max_error, sigma
) -> TriangulationResult | None:
    """triangulate_points in one compiled call (triangulation/triangulate_problem.h), or None.

    Taken for a list or tuple of unbatched cameras, one per image, whose models camera/lens.h
    computes, with finite float64 NumPy parameters and poses; the generic path takes the rest
    (and raises its errors). The pixels are unprojected by each model here, except where every
    camera is a pinhole without distortion (then in the same call). The same steps on the same
    kernels (tests/triangulation/test_compiled_triangulation.py holds the paths together).
    """
    kernels = _compiled.fast.triangulation
    if kernels is None or type(cameras) not in (list, tuple):
        return None
    count = len(cameras)
    if count != observations.num_images:
        return None
    specs = []
    rotations, translations, focal = (
        np.empty((count, 3, 3)),
        np.empty((count, 3)),
        np.empty((count, 2)),
    )
    lens_free = True
    for i, camera in enumerate(cameras):
        spec = lens_spec(camera.model) if type(camera) is Camera else None
        if spec is None:
            return None
        pose = camera.cam_from_world
        rotation, translation = pose.rotation, pose.translation
        if type(rotation) is not np.ndarray or type(translation) is not np.ndarray:
            return None
        if rotation.shape != (3, 3) or translation.shape != (3,):
            return None
        rotations[i], translations[i], focal[i] = rotation, translation, spec[1][:2]
        specs.append(spec)
        lens_free = lens_free and spec[0] == PINHOLE and spec[2][0] == 0
    # One finiteness test of every parameter and pose (any failure takes the generic path).
    if not np.isfinite(
        np.concatenate([rotations.ravel(), translations.ravel(), *(spec[1] for spec in specs)])
    ).all():
        return None
    point_idx, image_idx, pixels = (
        observations.point_idx,
        observations.image_idx,
        observations.pixels,
    )
    rays = usable = None
    if not lens_free:
        image_order, image_offsets = kernels.group_by_index(image_idx, count)
        rays, usable = _unproject(cameras, pixels, image_order, image_offsets)
    code = {"linear": kernels.METHOD_LINEAR, "midpoint": kernels.METHOD_MIDPOINT}.get(
        method, kernels.METHOD_OPTIMAL
    )
    points, status, rms, worst, angle, in_front, num_views, covariance, iterations = (
        kernels.triangulate_problem(
            specs,
            rotations,
            translations,
            focal,
            point_idx,
            image_idx,
            pixels,
            rays,
            usable,
            observations.num_points,
            code,
            refine,
            int(max_iterations),
            min_angle,
            0.0 if max_error is None else max_error,
            0.0 if sigma is None else sigma,
        )
    )
    valid = status == _OK
    return TriangulationResult(
        points, valid, status, rms, worst, angle, in_front, num_views, covariance, method,
        refine, iterations,
    )  # fmt: skip


def _nonnegative_angle(value: Any) -> float:
    if isinstance(value, numbers.Real) and not isinstance(value, bool) and value == 0:
        return 0.0
    return check_open_interval("min_angle_deg", value, 0.0, 180.0)


def _camera_arrays(cameras):
    """Rotations (C, 3, 3), translations (C, 3) of cam_from_world and focal lengths (C, 2)."""
    count = len(cameras)
    rotations = np.empty((count, 3, 3))
    translations = np.empty((count, 3))
    focal = np.empty((count, 2))
    for i, camera in enumerate(cameras):
        rotations[i] = _backend.to_numpy(camera.cam_from_world.rotation)
        translations[i] = _backend.to_numpy(camera.cam_from_world.translation)
        focal[i] = _backend.to_numpy(camera.model.params)[:2]
    return rotations, translations, focal


def _unproject(cameras, pixels, image_order, image_offsets):
    """Each observation's unit ray in its camera (M, 3) and whether it is valid (M,)."""
    rays = np.zeros((len(pixels), 3))
    usable = np.zeros(len(pixels), dtype=bool)
    by_image = [
        image_order[a:b] for a, b in zip(image_offsets[:-1], image_offsets[1:], strict=True)
    ]
    for model, obs in model_groups(cameras, by_image):
        obs = contiguous(obs)
        image_rays, valid = model.unproject(pixels[obs], check_finite=False)
        rays[obs] = _backend.to_numpy(image_rays)
        usable[obs] = _backend.to_numpy(valid)
    # A placeholder ray of an invalid pixel is never used; keep it nonzero for the kernels.
    rays[~usable] = (0.0, 0.0, 1.0)
    return rays, usable

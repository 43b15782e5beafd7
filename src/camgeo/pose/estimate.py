"""``find_camera_pose``: where a camera is, from 2D-3D correspondences, with outliers or not.

The pipeline: unproject the pixels through the camera model (any model); pick a solver;
run it, robustly where outliers are expected; refine the pose on its inliers
(:func:`camgeo.pose.refine.refine_camera_pose`); report the pose, the inliers, the RMS
error, the covariance and, for a planar target, both IPPE candidates.

See docs/solvers.md, "find_camera_pose, the pipeline" (what ``method="auto"`` does).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._compiled import fast
from camgeo._results import Result
from camgeo._validation import (
    as_float_arrays,
    check_choice,
    check_finite_params,
    check_open_interval,
    check_positive,
)
from camgeo.camera._lens import lens_spec
from camgeo.camera.camera import Camera
from camgeo.camera.model import CameraModel
from camgeo.lie.se3 import Pose
from camgeo.pose.estimators import AbsolutePoseEstimator
from camgeo.pose.refine import LOSS_CODES, refine_camera_pose
from camgeo.pose.solvers import PnPResult, dlt, epnp, ippe, ippe_square, sqpnp
from camgeo.pose.solvers._common import plane_frame, shape_of, solver_reason
from camgeo.pose.solvers._sqpnp import SQPNP_REASONS
from camgeo.robust._ransac import (
    ESTIMATOR_MAX_LOG10_NFA,
    RansacResult,
    SearchOutcome,
    _log10_nfa,
    compiled_seed,
    ransac,
)

__all__ = ["CameraPoseResult", "find_camera_pose", "METHODS"]

#: The methods of :func:`find_camera_pose` and the fewest correspondences each needs.
METHODS = {
    "auto": 4,
    "p3p_ransac": 4,
    "epnp": 4,
    "sqpnp": 4,
    "ippe": 4,
    "ippe_square": 4,
    "dlt": 6,
}


@dataclass(frozen=True, repr=False)
class CameraPoseResult(Result):
    """The pose of a camera, how well it fits and how sure it is.

    Attributes
    ----------
    cam_from_world : Pose or None
        The extrinsics (world -> camera frame, OpenCV axes), frames
        ``("cam", "world")``; None when ``success`` is False.
    camera : Camera or None
        The given intrinsics with that pose (and the given image size).
    inlier_mask : ndarray of bool, shape (N,)
        The correspondences within ``threshold_px`` of their pixels under
        the final pose, whatever the method (a method without RANSAC fits
        all correspondences, then reports those within the threshold).
    rms_error_px : float
        RMS reprojection error over the inliers, in pixels.
    covariance : ndarray, shape (6, 6)
        Covariance of the pose's left-update tangent ``(v, w)``
        (:mod:`camgeo.pose.refine`); NaN without refinement.
    method : str
        The method that produced the pose (``"auto"`` resolved).
    success : bool
    reason : str
        Why ``success`` is False ("" when it is True).
    candidates : tuple of Pose
        For a planar target, both IPPE candidates, best first, each refined
        (the second as it came from IPPE where refining it leads back to the
        first: the flip is then no separate minimum); the flip ambiguity is
        real when their errors are close.
    candidate_errors_px : tuple of float
        The RMS reprojection error of each candidate over the inliers.
    ransac : RansacResult or None
        The robust stage's report (iterations, why it stopped), where it ran.
    log10_nfa : float
        log10 of the a-contrario number of false alarms of the inliers
        (:class:`camgeo.robust.RansacResult`): the expected number of poses,
        among those tested (the RANSAC hypotheses, or the one direct fit),
        that would explain as many correspondences were the pixels
        unrelated to the points (spread over their bounding box). ``success``
        requires it <= -2 (NFA <= 0.01, ``ESTIMATOR_MAX_LOG10_NFA``).
    confidence : float
        The probability that the search drew an all-inlier sample
        (RANSAC's stopping rule read backwards); 1 for a direct fit of all
        correspondences, which samples nothing.
    """

    cam_from_world: Pose | None
    camera: Camera | None
    inlier_mask: np.ndarray
    rms_error_px: float
    covariance: np.ndarray
    method: str
    success: bool
    reason: str = ""
    candidates: tuple[Pose, ...] = field(default=())
    candidate_errors_px: tuple[float, ...] = field(default=())
    ransac: RansacResult | None = None
    log10_nfa: float = float("nan")
    confidence: float = 0.0

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def _repr_fields(self) -> str:
        if not self.success:
            return f"method={self.method!r}"
        extra = ""
        if self.candidates:
            extra = (
                ", candidate_errors_px=["
                + ", ".join(f"{e:.3g}" for e in self.candidate_errors_px)
                + "]"
            )
        return (
            f"cam_from_world={self.cam_from_world!r}, method={self.method!r}, "
            f"inliers={self.num_inliers}/{self.inlier_mask.size}, "
            f"rms_error_px={self.rms_error_px:.4g}{extra}, log10_nfa={self.log10_nfa:.3g}, "
            f"confidence={self.confidence:.3g}"
        )


def find_camera_pose(
    points_world: Any,
    pixels: Any,
    camera: Camera | CameraModel,
    *,
    method: str = "auto",
    threshold_px: float = 4.0,
    confidence: float = 0.9999,
    max_iterations: int = 10_000,
    refine: bool = True,
    loss: str = "linear",
    square_length: float | None = None,
    rng: Any = None,
    check_finite: bool = True,
) -> CameraPoseResult:
    """The extrinsics ``cam_from_world`` of a camera from world points and their pixels.

    Parameters
    ----------
    points_world : array_like, shape (N, 3)
        World points (any length unit: the translation comes out in it).
    pixels : array_like, shape (N, 2)
        Their pixels ``(x, y)``, (0, 0) the centre of the top-left pixel.
    camera : Camera or CameraModel
        The intrinsics, any registered model; a Camera's own pose is ignored.
    method : str
        ``"auto"``, ``"p3p_ransac"``, ``"epnp"``, ``"sqpnp"``, ``"ippe"``,
        ``"ippe_square"`` (with ``square_length``) or ``"dlt"``.
    threshold_px : float
        Inlier threshold in pixels, > 0.
    confidence : float
        In (0, 1): the RANSAC stopping confidence.
    max_iterations : int
        Most RANSAC samples.
    refine : bool
        Refine the pose on the inliers through the camera model (LM); the
        covariance needs it.
    loss : str
        The refinement's loss (``"linear"``, ``"huber"``, ``"cauchy"``, ...),
        with the scale ``threshold_px / 2``; ``"sigma_consensus"`` (MAGSAC++,
        scale ``threshold_px``) for heavy-tailed noise (docs/solvers.md).
    square_length : float, optional
        The side of the square marker, for ``method="ippe_square"``.
    rng : numpy.random.Generator, int or None
        The randomness of RANSAC; a seed reproduces the result.
    check_finite : bool
        Refuse NaN and infinities (default); False gives ``success=False`` instead.

    Returns
    -------
    CameraPoseResult
        ``success=False`` and a ``reason`` for degenerate data (collinear
        points, all outliers, inliers that chance explains, ...).

    Raises
    ------
    ValueError
        Fewer correspondences than the method needs, mismatched lengths,
        NaN, ``threshold_px <= 0``, ``confidence`` outside (0, 1), an unknown
        method, ``ippe_square`` without ``square_length`` or with N != 4.
    TypeError
        A camera that is neither a Camera nor a CameraModel.

    Examples
    --------
    >>> from camgeo import create_camera
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=300, num_cameras=1, noise_px=0.5, outlier_ratio=0.4)
    >>> camera = create_camera(fx=500.0, image_size=scene.image_size)
    >>> obs = scene.observations
    >>> result = find_camera_pose(scene.points_world[obs.point_idx], obs.pixels, camera, rng=0)
    >>> result.method, result.success
    ('p3p_ransac', True)
    >>> bool(result.cam_from_world.rotation_angle_to(scene.cams_from_world[0]) < 0.01)
    True

    See docs/solvers.md, "find_camera_pose".
    """
    check_choice("method", method, tuple(METHODS))
    threshold_px = check_positive("threshold_px", threshold_px)
    confidence = check_open_interval("confidence", confidence, 0.0, 1.0)
    model, image_size = _camera_model(camera)
    points, pixels = _correspondences(points_world, pixels, model, method, check_finite)
    if method == "ippe_square":
        square_length = _square_length(square_length, len(points))
    options = _Options(
        method, threshold_px, confidence, max_iterations, refine, loss, square_length, rng
    )
    compiled = _compiled_find(points, pixels, model, image_size, options, check_finite)
    if compiled is not None:
        return compiled
    problem = _problem(points, pixels, model, threshold_px, method, check_finite)
    if isinstance(problem, str):
        return _failure(len(points), problem, method)
    start, inliers, used, ransac_result = _initial_pose(
        problem, method, square_length, confidence, max_iterations, rng
    )
    if not start.success:
        return _failure(problem.n, start.reason, used, ransac_result)
    seeds = _seeds(problem, start, inliers, used)
    poses, errors, covariances = _refined(problem, seeds, inliers, refine, loss)
    return _report(problem, image_size, poses, errors, covariances, used, ransac_result)


@dataclass(frozen=True)
class _Problem:
    """The checked data of one call: correspondences, their rays, the shape of the points."""

    points: np.ndarray  # (N, 3) world points
    pixels: np.ndarray  # (N, 2)
    model: CameraModel
    threshold_px: float
    rays: np.ndarray  # (N, 3) unprojected pixels (meaningless where not valid)
    valid: np.ndarray  # (N,) bool: the pixel could be unprojected
    planar: bool
    groups: np.ndarray  # (N,) int, equal for repeated world points (_distinct_groups)

    @property
    def n(self) -> int:
        return len(self.points)


def _camera_model(camera) -> tuple[CameraModel, Any]:
    """The unbatched model and image size (None for a bare model) of a Camera or CameraModel."""
    if isinstance(camera, Camera):
        model, image_size = camera.model, camera.image_size
    elif isinstance(camera, CameraModel):
        model, image_size = camera, None
    else:
        raise TypeError(f"camera must be a Camera or a CameraModel; got {type(camera).__name__}")
    if model.shape:
        raise ValueError(f"camera must be unbatched; got a model of batch shape {model.shape}")
    return model, image_size


def _correspondences(points_world, pixels, model, method, check_finite):
    """Points (N, 3) and pixels (N, 2) as float64, N checked against what ``method`` needs."""
    if _plain_pairs(points_world, pixels, check_finite):  # as_float_arrays would keep them
        points, pixels, sizes = points_world, pixels, {"N": len(pixels)}
    else:
        _, (points, pixels), sizes = as_float_arrays(
            {"points_world": (points_world, "(N, 3)"), "pixels": (pixels, "(N, 2)")},
            check_finite=check_finite,
            xp=_backend.numpy_xp,
        )
    if check_finite:  # the intrinsics only: the camera's own pose is not used
        check_finite_params("camera", model.params, model.param_names)
    points, pixels = np.asarray(points, dtype=np.float64), np.asarray(pixels, dtype=np.float64)
    n = sizes["N"]
    minimum = METHODS[method]
    if n < minimum:
        raise ValueError(f"{method} needs at least {minimum} correspondences; got {n}")
    return points, pixels


def _plain_pairs(points, pixels, check_finite) -> bool:
    """Whether points and pixels are float64 NumPy arrays (N, 3) and (N, 2), N >= 1, finite
    where checked: the common case, which needs none of as_float_arrays' conversions."""
    for array, width in ((points, 3), (pixels, 2)):
        if type(array) is not np.ndarray or array.dtype != np.float64:
            return False
        if array.ndim != 2 or array.shape[1] != width:
            return False
    if not 0 < len(points) == len(pixels):
        return False
    return not check_finite or bool(np.isfinite(points).all() and np.isfinite(pixels).all())


def _square_length(square_length, n) -> float:
    """The checked side of the square marker of ``method="ippe_square"``."""
    if square_length is None:
        raise ValueError("square_length must be given for method='ippe_square'; got None")
    if n != 4:
        raise ValueError(f"ippe_square needs exactly 4 correspondences; got {n}")
    return check_positive("square_length", square_length)


def _failure(n, reason, method, ransac_result=None, log10_nfa=float("nan"), confidence=0.0):
    """A CameraPoseResult with ``success=False`` (the robust stage's NFA and confidence, if any)."""
    if ransac_result is not None:
        log10_nfa, confidence = ransac_result.log10_nfa, ransac_result.confidence
    return CameraPoseResult(
        None,
        None,
        np.zeros(n, dtype=bool),
        float("nan"),
        np.full((6, 6), np.nan),
        method,
        False,
        reason,
        ransac=ransac_result,
        log10_nfa=log10_nfa,
        confidence=confidence,
    )


def _accepted(result: CameraPoseResult) -> CameraPoseResult:
    """``result`` (a pose, its inliers, their NFA), or a failure when chance explains them."""
    if result.log10_nfa <= ESTIMATOR_MAX_LOG10_NFA:
        return result
    n, count = result.inlier_mask.size, result.num_inliers
    reason = (
        f"the {count} inliers of {n} are what chance gives "
        f"(log10 NFA = {result.log10_nfa:.3g} > {ESTIMATOR_MAX_LOG10_NFA:g})"
    )
    nfa, conf = result.log10_nfa, result.confidence
    return _failure(n, reason, result.method, result.ransac, nfa, conf)


_BEHIND = "every point lies behind the camera under the best pose"


def _few_distinct_reason(count: int, n: int) -> str:
    """Too few distinct world points among the ``n`` correspondences."""
    return (
        f"only {count} distinct world points among {n} correspondences (the others "
        "repeat them): "
        f"at least {_MIN_DISTINCT} are needed, as three points admit up to four exact poses"
    )


def _few_distinct_inliers_reason(count: int, threshold_px: float) -> str:
    """Too few distinct world points among the inliers of the best pose."""
    return (
        f"{count} distinct world points lie within threshold_px={threshold_px:g} "
        f"of the best pose; at least {_MIN_DISTINCT} are needed"
    )


def _problem(points, pixels, model, threshold_px, method, check_finite) -> _Problem | str:
    """The rays and the shape of the points, or the reason (str) the data admit no pose."""
    n = len(points)
    if not check_finite:
        # The check was skipped for speed, but a NaN must not reach the solvers' SVDs
        # (LinAlgError): it is reported as a failure, which costs one pass over the data.
        finite = np.isfinite(points).all(axis=1) & np.isfinite(pixels).all(axis=1)
        if not finite.all():
            return (
                f"{int((~finite).sum())} of {n} correspondences hold NaN or infinite values "
                "(check_finite=False skipped the check that refuses them)"
            )
        if not np.isfinite(_backend.to_numpy(model.params)).all():
            return "the camera's parameters hold NaN or infinite values"
    rays, valid = model.unproject(pixels, check_finite=False)
    rays, valid = _backend.to_numpy(rays).astype(np.float64), _backend.to_numpy(valid)
    if not np.all(valid) and method not in ("auto", "p3p_ransac"):
        return f"{int((~valid).sum())} pixels lie where the camera model cannot unproject them"
    _, _, spreads = plane_frame(points)
    shape = shape_of(points, spreads)
    if shape in ("coincident", "collinear"):
        return f"the world points are {shape}: the pose is not determined"
    groups = _distinct_groups(points)
    num_distinct = int(groups.max()) + 1
    if num_distinct < _MIN_DISTINCT:
        return _few_distinct_reason(num_distinct, n)
    return _Problem(points, pixels, model, threshold_px, rays, valid, shape == "planar", groups)


def _initial_pose(problem, method, square_length, confidence, max_iterations, rng):
    """The method choice: ``(start, inliers, used method, RansacResult or None)``.

    ``"auto"`` keeps the direct fit (IPPE or SQPnP) when it leaves every correspondence
    within ``threshold_px``, and runs P3P RANSAC otherwise; ``start`` is a PnPResult.
    """
    rays, points, n = problem.rays, problem.points, problem.n
    if method == "ippe_square":
        return ippe_square(rays, square_length, check_finite=False), np.ones(n, bool), method, None
    if method in ("epnp", "sqpnp", "ippe", "dlt"):
        solver = {"epnp": epnp, "sqpnp": sqpnp, "ippe": ippe, "dlt": dlt}[method]
        return solver(rays, points, check_finite=False), np.ones(n, dtype=bool), method, None
    if method == "auto" and np.all(problem.valid):
        direct = (ippe if problem.planar else sqpnp)(rays, points, check_finite=False)
        if direct.success:
            errors = _pixel_errors(problem.model, direct.cam_from_world, points, problem.pixels)
            if np.all(errors < problem.threshold_px):
                used = "ippe" if problem.planar else "sqpnp"
                return direct, np.ones(n, dtype=bool), used, None
    start, ransac_result = _ransac_pose(problem, confidence, max_iterations, rng)
    return start, ransac_result.inlier_mask, "p3p_ransac", ransac_result


def _ransac_pose(problem, confidence, max_iterations, rng) -> tuple[PnPResult, RansacResult]:
    """The robust estimation: P3P RANSAC with pixel residuals through the camera model."""
    estimator = AbsolutePoseEstimator.from_camera(
        problem.points, problem.pixels, problem.model, check_finite=False
    )
    ransac_result = ransac(
        estimator,
        problem.threshold_px,
        confidence=confidence,
        max_iterations=max_iterations,
        max_log10_nfa=ESTIMATOR_MAX_LOG10_NFA,
        rng=rng,
    )
    if not ransac_result.success:
        return PnPResult(None, False, ransac_result.reason), ransac_result
    return PnPResult(estimator.pose(ransac_result.model), True), ransac_result


def _seeds(problem, start, inliers, used) -> list[Pose]:
    """The poses to refine: the start, and for a planar target the IPPE flip candidate."""
    seeds = [start.cam_from_world]
    if problem.planar and int(inliers.sum()) >= 4:
        planar_result = (
            start
            if start.candidates
            else ippe(problem.rays[inliers], problem.points[inliers], check_finite=False)
        )
        if planar_result.success and len(planar_result.candidates) == 2:
            best, other = planar_result.candidates
            # Keep the robust stage's pose as the first seed; add the flip candidate.
            flip = (
                other
                if used != "p3p_ransac" or _closer(start.cam_from_world, best, other)
                else best
            )
            seeds = [start.cam_from_world, flip]
    return seeds


def _refined(problem, seeds, inliers, refine, loss):
    """The refinement: each seed's pose, RMS error over the inliers (px) and covariance.

    The loss's scale is ``threshold_px / 2``, or ``threshold_px`` for ``"sigma_consensus"``
    (whose scale is the threshold: the 0.99 quantile of an inlier's residual at the
    largest noise).
    """
    points, pixels, model = problem.points, problem.pixels, problem.model
    scale = problem.threshold_px if loss == "sigma_consensus" else problem.threshold_px / 2.0
    poses, errors, covariances = [], [], []
    for k, seed in enumerate(seeds):
        if refine:
            refined = refine_camera_pose(
                points,
                pixels,
                model,
                seed,
                mask=inliers,
                loss=loss,
                loss_scale_px=scale,
                check_finite=False,
            )
            pose, covariance = refined.cam_from_world, refined.covariance
        else:
            pose, covariance = seed.with_frames(("cam", "world")), np.full((6, 6), np.nan)
        if k == 1 and float(pose.rotation_angle_to(poses[0])) < 1e-6:
            # The flip is no separate minimum: it refines into the best pose. Report the
            # IPPE candidate itself, whose larger error shows the ambiguity is weak.
            pose, covariance = seed.with_frames(("cam", "world")), np.full((6, 6), np.nan)
        poses.append(pose)
        covariances.append(covariance)
        errors.append(_rms(_pixel_errors(model, pose, points, pixels)[inliers]))
    return poses, errors, covariances


def _report(problem, image_size, poses, errors, covariances, used, ransac_result):
    """The best pose's result, or a failure when its inliers are too few or what chance gives."""
    n, pixels, model, threshold_px = problem.n, problem.pixels, problem.model, problem.threshold_px
    order = sorted(range(len(poses)), key=lambda i: errors[i])
    best = order[0]
    cam_from_world = poses[best]
    pixel_errors = _pixel_errors(model, cam_from_world, problem.points, pixels)
    inlier_mask = pixel_errors < threshold_px
    if not np.isfinite(pixel_errors).any():
        return _failure(n, _BEHIND, used, ransac_result)
    if ransac_result is not None:
        log10_nfa, conf = ransac_result.log10_nfa, ransac_result.confidence
    else:
        # A direct fit is one test: its inliers against chance, the pose fixed by 3 points.
        extent = np.maximum(np.ptp(pixels, axis=0), 1.0)
        p0 = min(1.0, np.pi * threshold_px**2 / float(extent[0] * extent[1]))
        count = int(np.count_nonzero(inlier_mask))
        log10_nfa = _log10_nfa(count, n, 3, p0, 1) if count >= 3 else float("inf")
        conf = 1.0
    distinct_inliers = len(np.unique(problem.groups[inlier_mask]))
    if distinct_inliers < _MIN_DISTINCT:
        reason = _few_distinct_inliers_reason(distinct_inliers, threshold_px)
        return _failure(n, reason, used, ransac_result, log10_nfa, conf)
    candidates, candidate_errors = (), ()
    if len(poses) == 2:
        candidates = tuple(poses[i] for i in order)
        candidate_errors = tuple(errors[i] for i in order)
    return _accepted(
        CameraPoseResult(
            cam_from_world,
            Camera._trusted(model, cam_from_world, image_size),
            inlier_mask,
            _rms(pixel_errors[inlier_mask]),
            covariances[best],
            used,
            True,
            "",
            candidates,
            candidate_errors,
            ransac_result,
            log10_nfa,
            conf,
        )
    )


# World points closer than this (relative to the size of the point set) are one point repeated:
# copies observed at the same or at different pixels are repeated measurements of one point and
# add no constraint that decides between the poses of the distinct points.
_DISTINCT_RTOL = 1e-7
# Distinct correspondences a pose needs: three admit up to four exact poses (P3P), a fourth
# decides between them.
_MIN_DISTINCT = 4


def _distinct_groups(points) -> np.ndarray:
    """An id (N,) int per world point, equal for repeats (to a tolerance), 0..K-1."""
    scale = max(float(np.ptp(points, axis=0).max()), float(np.abs(points).max()), 1e-300)
    _, groups = np.unique(np.round(points / (_DISTINCT_RTOL * scale)), axis=0, return_inverse=True)
    return groups.reshape(-1)


def _pixel_errors(model, cam_from_world, points, pixels) -> np.ndarray:
    """Reprojection error (px) of each point; inf behind the camera or outside the model."""
    projected, valid = model.project(
        cam_from_world.apply(points, check_finite=False), check_finite=False
    )
    errors = np.linalg.norm(_backend.to_numpy(projected) - pixels, axis=1)
    return np.where(_backend.to_numpy(valid), errors, np.inf)


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors * errors))) if len(errors) else float("nan")


def _closer(pose, first, second) -> bool:
    """True when ``pose`` is closer (in rotation) to ``first`` than to ``second``."""
    return float(pose.rotation_angle_to(first)) <= float(pose.rotation_angle_to(second))


# The compiled pipeline ------------------------------------------------------------------

# The method codes of camgeo._core.pose.find_camera_pose (pose/find_pose.h's PoseMethod).
_METHOD_CODES = {name: k for k, name in enumerate(METHODS)}
_METHOD_NAMES = tuple(METHODS)


@dataclass(frozen=True)
class _Options:
    """The checked options of one find_camera_pose call, as the compiled path takes them."""

    method: str
    threshold_px: float
    confidence: float
    max_iterations: Any
    refine: bool
    loss: Any
    square_length: float | None
    rng: Any


def _compiled_find(
    points, pixels, model, image_size, options, check_finite
) -> CameraPoseResult | None:
    """find_camera_pose in one compiled call (pose/find_pose.h), or None for the generic path.

    Taken for a camera that camera/lens.h computes, a loss of ``optim.LOSSES`` and the
    options the generic path accepts; the same steps and rules, on the same problem
    (tests/pose/test_compiled_pose.py holds the two paths to the same results).
    """
    kernels, loss, max_iterations = fast.pose, options.loss, options.max_iterations
    if kernels is None or not isinstance(loss, str) or loss not in LOSS_CODES:
        return None
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        return None
    if max_iterations < 1 or options.method not in _METHOD_CODES:
        return None
    spec = lens_spec(model)
    if spec is None:
        return None
    if not check_finite and not (np.isfinite(points).all() and np.isfinite(pixels).all()):
        return None  # the generic path reports it
    seed = compiled_seed(options.rng)
    rays, valid = model.unproject(pixels, check_finite=False)
    rays, valid = np.asarray(rays, dtype=np.float64), np.asarray(valid, dtype=bool)
    if not valid.all():
        rays = np.where(valid[:, None], rays, np.array([0.0, 0.0, 1.0]))
    n = len(points)
    ransac_mask, inlier_mask = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    out = kernels.find_camera_pose(
        *spec,
        np.ascontiguousarray(points),
        np.ascontiguousarray(pixels),
        np.ascontiguousarray(rays),
        np.ascontiguousarray(valid),
        _METHOD_CODES[options.method],
        options.threshold_px,
        options.confidence,
        int(max_iterations),
        bool(options.refine),
        LOSS_CODES[loss],
        0.0 if options.square_length is None else float(options.square_length),
        seed,
        ransac_mask,
        inlier_mask,
    )
    return _compiled_result(out, pixels, model, image_size, options, ransac_mask, inlier_mask)


def _compiled_result(out, pixels, model, image_size, options, ransac_mask, inlier_mask):
    """The CameraPoseResult of the compiled pipeline's report (its codes made reasons)."""
    n, method, threshold_px = len(pixels), options.method, options.threshold_px
    confidence, max_iterations = options.confidence, options.max_iterations
    failure, count, status, used_code, _planar, ransac_report, rotations, translations = out[:8]
    errors, covariances, rms, direct_nfa = out[8:]
    used = _METHOD_NAMES[used_code]
    ransac_result = None
    if ransac_report is not None:
        found, rotation, translation, *counts = ransac_report
        matrix = np.concatenate([rotation, translation[:, None]], axis=1) if found else None
        extent = np.ptp(pixels, axis=0)
        p0 = min(1.0, np.pi * threshold_px**2 / float(max(extent[0], 1.0) * max(extent[1], 1.0)))
        ransac_result = SearchOutcome(matrix, ransac_mask, *counts, p0, 3).result(
            confidence,
            max_iterations,
            0,
            min_inliers=4,
            max_log10_nfa=ESTIMATOR_MAX_LOG10_NFA,
            require_confidence=True,
        )
    if failure:
        reason, before = _compiled_reason(
            failure, count, status, n, method, threshold_px, ransac_result
        )
        if before:
            return _failure(n, reason, method)
        nfa = direct_nfa if ransac_result is None else float("nan")
        conf = 1.0 if ransac_result is None else 0.0
        return _failure(n, reason, used, ransac_result, nfa, conf)
    if ransac_result is not None:
        log10_nfa, conf = ransac_result.log10_nfa, ransac_result.confidence
    else:
        log10_nfa, conf = direct_nfa, 1.0
    poses = [
        Pose._trusted(r, t, ("cam", "world")) for r, t in zip(rotations, translations, strict=True)
    ]
    candidates, candidate_errors = (), ()
    if len(poses) == 2:
        candidates, candidate_errors = tuple(poses), (float(errors[0]), float(errors[1]))
    return _accepted(
        CameraPoseResult(
            poses[0],
            Camera._trusted(model, poses[0], image_size),
            inlier_mask,
            rms,
            covariances[0],
            used,
            True,
            "",
            candidates,
            candidate_errors,
            ransac_result,
            log10_nfa,
            conf,
        )
    )


def _compiled_reason(failure, count, status, n, method, threshold_px, ransac_result):
    """``(reason, before)``: the text of a failure code, and whether it came before a method."""
    if failure == 1:
        return f"{count} pixels lie where the camera model cannot unproject them", True
    if failure in (2, 3):
        shape = "coincident" if failure == 2 else "collinear"
        return f"the world points are {shape}: the pose is not determined", True
    if failure == 4:
        return _few_distinct_reason(count, n), True
    if failure == 5:
        if method == "sqpnp":
            return SQPNP_REASONS[status], False
        return solver_reason(method, status, count, n), False
    if failure == 6:
        reason = ransac_result.reason or "the robust search found no significant pose"
        return reason, False
    if failure == 7:
        return _BEHIND, False
    return _few_distinct_inliers_reason(count, threshold_px), False

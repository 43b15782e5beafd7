"""Calibrating one camera from views of a planar target: ``calibrate_camera``.

Minimizes, over the intrinsics ``theta`` and one pose ``cam_from_target`` ``T_v`` per view
(OpenCV's ``calibrateCamera``, Zhang's maximum likelihood estimate),

    sum over views v, corners n of  rho(| project(theta, T_v X_n) - u_vn |^2)

from Zhang's closed form (or the caller's ``guess``), by ``camgeo.optim``. Degenerate data
come back with ``success=False`` and a ``reason``; broken contracts raise.

See docs/calibration.md, "Calibrating one camera".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo._results import Result
from camgeo._validation import check_choice
from camgeo.calibration._views import check_image_size, check_pixels_in_image, check_views
from camgeo.calibration.init import (
    InitialCalibration,
    _initialize_fisheye,
    _initialize_pinhole,
    _poses_from_columns_positive,
    _ray_homographies,
)
from camgeo.camera.camera import Camera
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import DISTORTION_COUNTS, DISTORTION_NAMES, PinholeModel
from camgeo.lie.se3 import Pose
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, SE3Manifold, solve_least_squares
from camgeo.optim.lm import LeastSquaresResult

__all__ = ["CalibrationResult", "calibrate_camera", "MODELS", "FIX_GROUPS"]

#: The models ``calibrate_camera`` fits, by registry name.
MODELS = ("pinhole", "kannala_brandt")

#: Names that ``fix`` accepts besides parameter names, and what they stand for.
FIX_GROUPS = {
    "focal_length": ("fx", "fy"),
    "principal_point": ("cx", "cy"),
    "tangential": ("p1", "p2"),
    "radial": ("k1", "k2", "k3", "k4", "k5", "k6"),
    "thin_prism": ("s1", "s2", "s3", "s4"),
    "tilt": ("tau_x", "tau_y"),
    "distortion": DISTORTION_NAMES,
}
_ASPECT = "aspect_ratio"

# Warnings. A view is an outlier when its RMS is 3 times the median view's and
# 0.3 px above it; the views are nearly fronto-parallel when none is tilted by
# more than 10 degrees (the focal length then hardly changes the image of a
# plane); the corners cover too little of the image when they fall in fewer
# than a third of the cells of an 8 x 8 grid over it.
_OUTLIER_FACTOR, _OUTLIER_MARGIN_PX = 3.0, 0.3
_MIN_TILT_DEG = 10.0
_COVERAGE_CELLS, _MIN_COVERAGE = 8, 1.0 / 3.0
# Poorly determined: a focal length with a relative standard deviation above 2 %,
# a principal point coordinate with a standard deviation above 5 % of the image.
_FOCAL_RSTD, _PRINCIPAL_STD = 0.02, 0.05
# A near pole of the rational model: its denominator (1 at the centre) falls
# below this inside the corners.
_POLE_DEPTH = 1e-2
# The corners do not fit one camera when the RMS error left is above this: detected
# corners carry sub-pixel noise, and a lens model too poor for its lens leaves a few
# pixels; tens to hundreds of pixels mean the corners are not the board given (a board
# size miscounted, 9x6 given as 8x6, labels the corners wrongly) or were misdetected.
_NO_FIT_RMS_PX = 10.0


@dataclass(frozen=True, repr=False)
class CalibrationResult(Result):
    """The outcome of :func:`calibrate_camera`.

    Attributes
    ----------
    camera : Camera or None
        The calibrated camera: its model and ``image_size`` (extrinsics the
        identity); None where the calibration failed before refinement.
    cams_from_target : Pose or None
        Per-view poses, shape (V,), frames ``("cam", "target")``: ``p_cam =
        cams_from_target[v].apply(p_target)``.
    rms_px : float
        Root mean square reprojection error over all corners,
        ``sqrt(mean |residual|^2)`` in pixels (what OpenCV returns).
    rms_per_view_px : ndarray, shape (V,)
    residuals : list of ndarray, shape (N_v, 2)
        Projected minus observed pixels of every corner, per view.
    param_names : tuple of str
        The model's parameters, the order of ``std`` and ``covariance``.
    std : ndarray, shape (P,)
        Standard deviations of the intrinsics (0 for fixed ones).
    covariance : ndarray, shape (P, P)
        Their covariance, marginal over the poses.
    fixed : tuple of str
        The parameters held fixed (``"aspect_ratio"`` when ``fx / fy`` was).
    success : bool
    reason : str
    warnings : tuple of str
        Outlier views, nearly fronto-parallel views, poor coverage of the
        image, poorly determined parameters, a lens map that folds over
        inside the corners, a rational model whose denominator (nearly)
        vanishes there.
    initial : InitialCalibration or None
        The closed-form start (None when a guess was given).
    optimization : LeastSquaresResult or None
        The optimizer's report (iterations, costs, why it stopped).
    """

    camera: Camera | None
    cams_from_target: Pose | None
    rms_px: float
    rms_per_view_px: np.ndarray
    residuals: list
    param_names: tuple[str, ...]
    std: np.ndarray
    covariance: np.ndarray
    fixed: tuple[str, ...]
    success: bool
    reason: str
    warnings: tuple[str, ...]
    initial: InitialCalibration | None
    optimization: LeastSquaresResult | None
    _extra: dict = field(default_factory=dict, compare=False)

    @property
    def model(self) -> CameraModel | None:
        return None if self.camera is None else self.camera.model

    @property
    def std_by_name(self) -> dict[str, float]:
        """``{parameter name: standard deviation}``."""
        return {name: float(s) for name, s in zip(self.param_names, self.std, strict=True)}

    @property
    def num_views(self) -> int:
        return len(self.rms_per_view_px)

    @property
    def num_iterations(self) -> int:
        return 0 if self.optimization is None else self.optimization.num_iterations

    def _repr_fields(self) -> str:
        if self.camera is None:
            return ""
        text = f"{self.model!r}, rms {self.rms_px:.4g} px"
        text += f", {self.num_views} views, {self.num_iterations} iterations"
        if self.warnings:
            text += f", {len(self.warnings)} warning(s)"
        return text


# Options -------------------------------------------------------------------------------


def _structure(model, num_distortion, skew, guess):
    """(class, num_distortion or None, skew, guess model or None) from the arguments."""
    guess_model = None
    if guess is not None:
        if isinstance(guess, Camera):
            guess_model = guess.model
        elif isinstance(guess, CameraModel):
            guess_model = guess
        else:
            raise TypeError(f"guess must be a Camera or a CameraModel; got {type(guess).__name__}")
        if guess_model.shape:
            raise ValueError(f"guess must be one camera; got a batch of shape {guess_model.shape}")
        if model is not None and model != guess_model.name:
            raise ValueError(f"model is {model!r} but guess is a {guess_model.name!r} model")
        model = guess_model.name
    model = "pinhole" if model is None else model
    if not isinstance(model, str):
        raise TypeError(f"model must be a model name; got {type(model).__name__}")
    check_choice("model", model, MODELS)
    if guess_model is not None:
        has_skew = bool(guess_model.has_skew)
        if skew is not None and skew != has_skew:
            raise ValueError(f"skew is {skew} but guess has skew={has_skew}")
        skew = has_skew
    skew = False if skew is None else skew
    if not isinstance(skew, bool):
        raise TypeError(f"skew must be a bool; got {type(skew).__name__}")
    if model == "pinhole":
        if guess_model is not None:
            if num_distortion is not None and num_distortion != guess_model.num_distortion:
                raise ValueError(
                    f"num_distortion is {num_distortion} but guess has "
                    f"{guess_model.num_distortion} coefficients"
                )
            num_distortion = guess_model.num_distortion
        num_distortion = 5 if num_distortion is None else num_distortion
        if isinstance(num_distortion, bool) or num_distortion not in DISTORTION_COUNTS:
            raise ValueError(
                f"num_distortion must be one of 0, 4, 5, 8, 12, 14; got {num_distortion!r}"
            )
        return PinholeModel, int(num_distortion), skew, guess_model
    if num_distortion not in (None, 4):
        raise ValueError(
            "num_distortion must be 4 (k1..k4) or None for 'kannala_brandt'; "
            f"got {num_distortion!r}"
        )
    return KannalaBrandtModel, None, skew, guess_model


def _param_names(cls, num_distortion, skew) -> tuple[str, ...]:
    if cls is PinholeModel:
        return PinholeModel.param_names_for(num_distortion, skew=skew)
    return KannalaBrandtModel.param_names_for(skew=skew)


def _build(cls, num_distortion, skew, params):
    if cls is PinholeModel:
        return PinholeModel(params, num_distortion=num_distortion, skew=skew)
    return KannalaBrandtModel(params, skew=skew)


def _fixed_names(fix: Any, names: tuple[str, ...]) -> tuple[list[str], bool]:
    if fix is None:
        return [], False
    items = [fix] if isinstance(fix, str) else fix
    if not isinstance(items, Iterable):
        raise TypeError(f"fix must be a name or a collection of names; got {type(fix).__name__}")
    fixed: list[str] = []
    aspect = False
    accepted = (*names, _ASPECT, *FIX_GROUPS)
    for item in items:
        if not isinstance(item, str):
            raise TypeError(f"fix must hold parameter names; got {item!r}")
        if item == _ASPECT:
            aspect = True
            continue
        if item in FIX_GROUPS:
            members = [name for name in FIX_GROUPS[item] if name in names]
            if not members:
                raise ValueError(f"fix names {item!r}, which this model does not have ({names})")
        elif item in names:
            members = [item]
        else:
            raise ValueError(f"fix must name some of {', '.join(accepted)}; got {item!r}")
        fixed += [name for name in members if name not in fixed]
    return fixed, aspect


# Starts --------------------------------------------------------------------------------


def _poses_from_guess(model: CameraModel, points, pixels):
    """``cam_from_target`` (V,) from the guess's rays through the pixels, or (None, reason)."""
    rays_per_view, points_per_view = [], []
    for i, (view_points, view_pixels) in enumerate(zip(points, pixels, strict=True)):
        rays, valid = model.unproject(view_pixels, check_finite=False)
        rays = np.asarray(rays)
        valid = np.asarray(valid)
        if valid.sum() < 4:
            return None, f"the guess cannot unproject the pixels of view {i}"
        rays_per_view.append(rays[valid])
        points_per_view.append(view_points[valid])
    homographies = _ray_homographies(points_per_view, rays_per_view)
    return _poses_from_columns_positive(homographies), ""


def _start(cls, num_distortion, skew, names, guess_model, fixed, aspect, points, pixels, size):
    """Start parameters (P,), poses (V,), the initialization, and a failure reason."""
    width, height = size
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    if guess_model is not None:
        params = np.asarray(guess_model.params, dtype=np.float64).copy()
        poses, reason = _poses_from_guess(guess_model, points, pixels)
        return params, poses, None, reason
    for name in ("fx", "fy"):
        if name in fixed:
            raise ValueError(f"fix holds {name!r}, whose value needs a guess; got guess=None")
    aspect_ratio = 1.0 if aspect else None
    if cls is PinholeModel:
        free_radial = [n for n in ("k1", "k2", "k3") if n in names and n not in fixed]
        num_radial = 2 if {"k1", "k2"} <= set(free_radial) else 0
        # The principal point starts at the image centre, as in OpenCV: Zhang's
        # estimate of it absorbs the lens distortion (80 px off on OpenCV's
        # right*.jpg) and can lead the refinement to another minimum (it does on
        # the four ChArUco views of OpenCV's tutorial), while the focal length
        # that one tilted view determines with the centre fixed is a safe start.
        init = _initialize_pinhole(points, pixels, size, not skew, aspect_ratio, centre, num_radial)
        if not init.success and "collinear" not in init.reason:
            # Nearly fronto-parallel views: the closed form finds no positive definite
            # B. Start from a 53-degree lens (f = the larger image side) and let the
            # refinement and its covariance say how well the data determine it.
            fallback = PinholeModel(
                np.r_[max(size), max(size), centre, np.zeros(len(names) - 4)],
                num_distortion=num_distortion,
                skew=skew,
            )
            poses, reason = _poses_from_guess(fallback, points, pixels)
            if poses is not None:
                note = f"the closed form failed ({init.reason}); started from f = {max(size)} px"
                return np.asarray(fallback.params), poses, init, note
        if not init.success:
            return None, None, init, init.reason
        start = np.asarray(init.camera.model.params, dtype=np.float64)
        params = np.zeros(len(names))
        params[:4] = start[:4]
        if skew:
            params[4] = start[4]
        initial_k = dict(zip(("k1", "k2", "p1", "p2", "k3"), start[-5:], strict=True))
        for name, value in initial_k.items():
            if name in names and name not in fixed:
                params[names.index(name)] = value
    else:
        init = _initialize_fisheye(points, pixels, size, aspect_ratio, None, 2)
        if not init.success:
            return None, None, init, init.reason
        start = np.asarray(init.camera.model.params, dtype=np.float64)
        params = np.zeros(len(names))
        params[:4] = start[:4]
        for j, name in enumerate(("k1", "k2", "k3", "k4")):
            if name not in fixed:
                params[names.index(name)] = start[4 + j]
    return params, init.cams_from_target, init, ""


# The residuals -------------------------------------------------------------------------


def _project_unbounded(model: PinholeModel, params: np.ndarray, points_cam: np.ndarray):
    """``project_with_jacobians`` of a pinhole model without its fold bound.

    The public projection marks points beyond the radius where the lens map
    folds over invalid (placeholder pixels, zero Jacobians). OpenCV's
    objective has no such bound, and the rational models it fits often fold
    inside the corners (on OpenCV's own left*.jpg, at a normalized radius of
    0.29 with corners out to 0.45): to minimize the same function, the
    calibration evaluates the lens formula everywhere in front of the camera
    (the model's own hook with no radius limit, which also skips finding the
    fold radius, polynomial roots, at every iteration) and reports a solution
    that folds in a warning. ``tests/calibration/test_calibrate.py`` holds this
    to ``project_with_jacobians`` wherever the latter is valid.
    """
    terms = model._terms(np, params[None, :])
    return model._project_jacobians_block(np, terms, None, points_cam, None)


class _Corners:
    """All corners of all views as one residual group.

    See docs/calibration.md, "Calibrating one camera".
    """

    def __init__(self, cls, num_distortion, skew, points, pixels, aspect: float | None):
        self.cls, self.num_distortion, self.skew = cls, num_distortion, skew
        self.view_idx = np.repeat(np.arange(len(points)), [len(p) for p in points])
        # Each view's corners relative to their centroid (still on z = 0).
        self.centres = np.stack([np.mean(p, axis=0) for p in points])
        self.points = np.concatenate(points) - self.centres[self.view_idx]
        self.pixels = np.concatenate(pixels)
        self.aspect = aspect
        self.valid = None
        self.structure = None

    def params(self, intrinsics: np.ndarray) -> np.ndarray:
        if self.aspect is None:
            return intrinsics
        params = intrinsics.copy()
        params[0] = self.aspect * params[1]
        return params

    def problem(self, params, mask, cams_from_target: Pose, loss="linear", loss_scale=1.0):
        """The least-squares problem: intrinsics (P,) with ``mask`` fixed, board-centred poses."""
        return Problem(
            [
                ParameterBlock("intrinsics", params, fixed=mask),
                ParameterBlock(
                    "cams_from_target",
                    self.centred(cams_from_target.with_frames(("cam", "target"))),
                    manifold=SE3Manifold("right"),
                ),
            ],
            [
                ResidualGroup(
                    "corners",
                    self,
                    ["intrinsics", "cams_from_target"],
                    indices={"cams_from_target": self.view_idx},
                    loss=loss,
                    loss_scale=loss_scale,
                )
            ],
        )

    def centred(self, cams_from_target: Pose) -> Pose:
        """``T_v (I, c_v)``: the poses of the board-centred target frames, (V,)."""
        return self._shifted(cams_from_target, 1.0)

    def uncentred(self, centred: Pose) -> Pose:
        """``cam_from_target`` back from the board-centred poses, (V,)."""
        return self._shifted(centred, -1.0)

    def _shifted(self, poses: Pose, sign: float) -> Pose:
        rotation = np.asarray(poses.rotation)
        moved = np.asarray(poses.translation) + sign * np.einsum(
            "vij,vj->vi", rotation, self.centres
        )
        return Pose(rotation, moved, frames=poses.frames, assume_valid=True)

    def points_cam(self, poses: Pose, rotation: np.ndarray | None = None) -> np.ndarray:
        """The corners in the camera frame (M, 3) from the board-centred poses (V,).

        ``rotation`` is the poses' rotations gathered per corner (M, 3, 3) where
        the caller has them.
        """
        # The target points lie on z = 0: p_cam = x r1 + y r2 + t, gathered per corner.
        if rotation is None:
            rotation = np.asarray(poses.rotation)[self.view_idx]
        translation = np.asarray(poses.translation)[self.view_idx]
        x, y = self.points[:, 0:1], self.points[:, 1:2]
        return rotation[:, :, 0] * x + rotation[:, :, 1] * y + translation

    def __call__(self, intrinsics, poses):
        params = self.params(intrinsics)
        rotation = np.asarray(poses.rotation)[self.view_idx]
        p_cam = self.points_cam(poses, rotation)
        if self.cls is PinholeModel:
            # The model's structure (coefficient count, skew) is all the hook reads
            # from it; the values come from ``params``.
            if self.structure is None:
                self.structure = _build(self.cls, self.num_distortion, self.skew, params)
            pixels, valid, d_point, d_params = _project_unbounded(self.structure, params, p_cam)
        else:
            model = _build(self.cls, self.num_distortion, self.skew, params)
            pixels, valid, d_point, d_params = model.project_with_jacobians(
                p_cam, check_finite=False
            )
        self.valid = valid
        if self.aspect is not None:
            d_params = d_params.copy()
            d_params[..., 1] += self.aspect * d_params[..., 0]
            d_params[..., 0] = 0.0
        # d p_cam / d (v, omega) = [R | -R hat(q)] (the right update, q = (x, y, 0)
        # the centred target point); a row g of d_point gives h = g R for the
        # translation part and h (-hat(q)) = (q x h)^T = (y h_z, -x h_z, x h_y - y h_x)
        # for the rotation part (written out: np.cross on these small broadcast
        # shapes costs more than the projection).
        d_pose = np.empty(d_point.shape[:-1] + (6,))
        h = np.matmul(d_point, rotation, out=d_pose[..., :3])
        x, y = self.points[:, None, 0], self.points[:, None, 1]
        hx, hy, hz = h[..., 0], h[..., 1], h[..., 2]
        np.multiply(y, hz, out=d_pose[..., 3])
        np.multiply(-x, hz, out=d_pose[..., 4])
        d_pose[..., 5] = x * hy - y * hx
        return pixels - self.pixels, [d_params, d_pose]


# Checks on the result ------------------------------------------------------------------


def _warnings(result_views, poses: Pose, pixels, size, std, params, names) -> list[str]:
    found = []
    rms = result_views
    median = float(np.median(rms))
    outliers = [
        f"{i} ({value:.3g} px)"
        for i, value in enumerate(rms)
        if value > _OUTLIER_FACTOR * median and value > median + _OUTLIER_MARGIN_PX
    ]
    if outliers:
        found.append(
            f"outlier views: {', '.join(outliers)} against a median of {median:.3g} px per view "
            "(a misdetected board, motion blur, or a moved target)"
        )
    rotation = np.asarray(poses.rotation)
    tilt = np.degrees(np.arccos(np.clip(np.abs(rotation[:, 2, 2]), 0.0, 1.0)))
    if tilt.max() < _MIN_TILT_DEG:
        found.append(
            f"all views are nearly fronto-parallel (the most tilted by {tilt.max():.1f} degrees): "
            "the focal length is poorly determined; tilt the board by 20 to 45 degrees"
        )
    width, height = size
    every = np.concatenate(pixels)
    cells_u = np.clip((every[:, 0] + 0.5) / width * _COVERAGE_CELLS, 0, _COVERAGE_CELLS - 1)
    cells_v = np.clip((every[:, 1] + 0.5) / height * _COVERAGE_CELLS, 0, _COVERAGE_CELLS - 1)
    covered = len(set(zip(cells_u.astype(int).tolist(), cells_v.astype(int).tolist(), strict=True)))
    fraction = covered / _COVERAGE_CELLS**2
    if fraction < _MIN_COVERAGE:
        found.append(
            f"the corners cover {100 * fraction:.0f} % of the image (cells of an 8 x 8 grid): "
            "the distortion away from them is extrapolated; show the board near the edges too"
        )
    poorly = []
    for i, name in enumerate(names[:4]):
        limit = _FOCAL_RSTD * abs(params[i]) if i < 2 else _PRINCIPAL_STD * size[i - 2]
        if std[i] > limit:
            poorly.append(f"{name} = {params[i]:.6g} +- {std[i]:.3g}")
    if poorly:
        found.append(f"poorly determined: {', '.join(poorly)} (too few or too similar views)")
    return found


def _split(values: np.ndarray, counts: list[int]) -> list[np.ndarray]:
    return np.split(values, np.cumsum(counts)[:-1])


def _failed(reason, names, num_views, fixed, init) -> CalibrationResult:
    size = len(names)
    return CalibrationResult(
        None,
        None,
        math.nan,
        np.full(num_views, np.nan),
        [],
        names,
        np.full(size, np.nan),
        np.full((size, size), np.nan),
        tuple(fixed),
        False,
        reason,
        (),
        init,
        None,
    )


def calibrate_camera(
    points_target: Any,
    pixels: Any,
    image_size: tuple[int, int],
    *,
    model: str | None = None,
    num_distortion: int | None = None,
    skew: bool | None = None,
    fix: Any = (),
    guess: Camera | CameraModel | None = None,
    loss: str = "linear",
    loss_scale: float = 1.0,
    max_iterations: int = 100,
    function_tolerance: float = 1e-10,
    gradient_tolerance: float = 1e-10,
    parameter_tolerance: float = 1e-12,
    check_finite: bool = True,
    progress: bool | str = False,
) -> CalibrationResult:
    """Calibrate a camera from views of a planar target: intrinsics, poses, their uncertainty.

    Parameters
    ----------
    points_target : list of array_like, shape (N_v, 3) each
        Per view, the corners in the target frame, on z = 0 (the poses'
        length unit); or a (V, N, 3) array. As ``detect_corners`` gives them.
    pixels : list of array_like, shape (N_v, 2) each
        The corners' pixels ((0, 0) the centre of the top-left pixel).
    image_size : (int, int)
        ``(width, height)`` in pixels.
    model : {"pinhole", "kannala_brandt"}, optional
        OpenCV's pinhole or fisheye model. Default: the guess's, else pinhole.
    num_distortion : int, optional
        Pinhole only: 0, 4, 5 (default, Brown-Conrady), 8, 12 or 14.
    skew : bool, optional
        Estimate ``K[0, 1]`` too (False by default, as OpenCV).
    fix : str or collection of str
        Parameters held at their start values: parameter names (``"cx"``),
        groups of :data:`FIX_GROUPS`, or ``"aspect_ratio"``.
    guess : Camera or CameraModel, optional
        The start; its structure is used when ``model`` is not given.
    loss : str
        ``"linear"`` (default) or a robust loss of ``camgeo.optim``, with
        ``loss_scale`` in pixels.
    max_iterations, function_tolerance, gradient_tolerance, parameter_tolerance
        The optimizer's stopping rules (``camgeo.optim.solve_least_squares``).
    check_finite : bool
        Refuse NaN and infinities (default).
    progress : bool or "tqdm"
        Report the optimizer's iterations.

    Returns
    -------
    CalibrationResult
        The camera, per-view poses ``cam_from_target``, RMS and per-corner
        errors, the intrinsics' covariance, ``success``/``reason``.
        ``success=False`` for degenerate views or no convergence.

    Raises
    ------
    ValueError
        Mismatched counts, fewer than 4 points in a view, NaN, points off
        z = 0, pixels outside ``image_size``, an unknown model, count or name,
        or a fixed focal length without a guess.
    TypeError
        Arguments of the wrong type.

    Examples
    --------
    >>> from camgeo.testing.calibration_views import make_calibration_views
    >>> views = make_calibration_views(0, num_views=10, noise_px=0.2)
    >>> result = calibrate_camera(views.points_target, views.pixels, views.image_size)
    >>> result.success, round(result.rms_px, 2)
    (True, 0.27)
    >>> np.round(result.camera.model.params[:4], 0)  # the truth: 800, 810, 639.5, 359.5
    array([800., 810., 639., 359.])

    See docs/calibration.md, "calibrate_camera".
    """
    points, observed = check_views(points_target, pixels, check_finite=check_finite)
    size = check_image_size(image_size)
    check_pixels_in_image("pixels", observed, size)
    cls, nd, has_skew, guess_model = _structure(model, num_distortion, skew, guess)
    names = _param_names(cls, nd, has_skew)
    fixed, aspect = _fixed_names(fix, names)
    if aspect and "fy" in fixed and "fx" not in fixed:
        fixed.append("fx")
    num_views = len(points)
    counts = [len(p) for p in points]
    reason = _too_few_corners(counts, names, fixed, aspect)
    if reason:
        return _failed(reason, names, num_views, fixed, None)
    params, poses, init, reason = _start(
        cls, nd, has_skew, names, guess_model, fixed, aspect, points, observed, size
    )
    if params is None or poses is None:
        return _failed(reason, names, num_views, fixed, init)
    start_notes = [reason] if reason else []
    ratio, mask = _hold_fixed(params, names, fixed, aspect, size, guess_model is not None)
    corners = _Corners(cls, nd, has_skew, points, observed, ratio)
    problem = corners.problem(params, mask, poses, loss, loss_scale)
    solved = solve_least_squares(
        problem,
        max_iterations=max_iterations,
        function_tolerance=function_tolerance,
        gradient_tolerance=gradient_tolerance,
        parameter_tolerance=parameter_tolerance,
        progress=progress,
    )
    final = corners.params(np.asarray(solved.values["intrinsics"], dtype=np.float64))
    centred_poses = solved.values["cams_from_target"]
    final_poses = corners.uncentred(centred_poses)
    camera = Camera(_build(cls, nd, has_skew, final), image_size=size)
    residuals = np.asarray(solved.residuals["corners"])
    squared = np.sum(residuals**2, axis=-1)
    rms = math.sqrt(float(np.mean(squared)))
    per_view = np.array([math.sqrt(float(np.mean(s))) for s in _split(squared, counts)])
    points_cam = corners.points_cam(centred_poses)
    _, valid = camera.model.project(points_cam, check_finite=False)
    covariance, matrix = _intrinsics_covariance(solved, corners, problem, ~mask, ratio, fixed)
    std = np.sqrt(np.maximum(np.diag(matrix), 0.0))
    success, reason = _verdict(solved, rms, covariance, names)
    warnings = start_notes + _fold_warnings(
        np.asarray(valid), camera.model, final, names, points_cam
    )
    warnings += _warnings(per_view, final_poses, observed, size, std, final, names)
    fixed_out = tuple(fixed) + ((_ASPECT,) if aspect else ())
    return CalibrationResult(
        camera,
        final_poses,
        rms,
        per_view,
        _split(residuals, counts),
        names,
        std,
        matrix,
        fixed_out,
        bool(success),
        reason,
        tuple(warnings),
        init,
        solved,
    )


def _too_few_corners(counts: list[int], names, fixed, aspect) -> str:
    """Why the corners cannot determine the unknowns ("" when they can)."""
    free_intrinsics = len(names) - len(fixed) - (1 if aspect and "fx" not in fixed else 0)
    num_unknowns = free_intrinsics + 6 * len(counts)
    if 2 * sum(counts) >= num_unknowns:
        return ""
    return (
        f"{sum(counts)} corners give {2 * sum(counts)} equations for {num_unknowns} unknowns "
        f"({free_intrinsics} intrinsics, 6 per view)"
    )


def _hold_fixed(params: np.ndarray, names, fixed, aspect: bool, size, has_guess: bool):
    """Set the fixed parameters' start values in ``params`` (in place).

    Without a guess a fixed principal point is the image centre and any other
    fixed parameter but the focal lengths is 0. Returns ``fx / fy`` where the
    aspect ratio is held (else None) and the mask (P,) of the parameters the
    optimizer holds.
    """
    if not has_guess:
        defaults = {"cx": (size[0] - 1) / 2, "cy": (size[1] - 1) / 2}
        for name in fixed:
            if name in defaults:
                params[names.index(name)] = defaults[name]
            elif name not in ("fx", "fy"):
                params[names.index(name)] = 0.0
    ratio = None
    if aspect:
        ratio = params[0] / params[1] if has_guess else 1.0
        params[0] = ratio * params[1]
    mask = np.array([name in fixed for name in names])
    if aspect:
        mask[0] = True
    return ratio, mask


def _intrinsics_covariance(solved, corners, problem, free, ratio, fixed):
    """The intrinsics' covariance (its rank and gauge freedoms) and its (P, P) matrix."""
    if problem.groups[0].loss.is_trivial:
        poses = solved.values["cams_from_target"]
        sum_squares = 2.0 * solved.final_cost
        covariance = _schur_covariance(
            corners, solved.values["intrinsics"], poses, free, sum_squares
        )
    else:
        covariance = solved.covariance("intrinsics", residual_variance="estimate")
    matrix = np.array(covariance.matrix, dtype=np.float64)
    if ratio is not None and "fx" not in fixed:
        matrix[0, :] = ratio * matrix[1, :]
        matrix[:, 0] = ratio * matrix[:, 1]
    return covariance, matrix


def _verdict(solved, rms: float, covariance, names) -> tuple[bool, str]:
    """``success`` and ``reason``: the optimizer's, unless the corners do not fit one camera or
    the views leave directions of the parameters free."""
    success, reason = solved.success, "" if solved.success else solved.reason
    if rms > _NO_FIT_RMS_PX:
        success = False
        reason = (
            f"the corners found do not fit one camera: RMS {rms:.3g} px is left "
            f"({solved.reason or 'the refinement converged'}); the target given does not "
            "match the board in the images (its size miscounted, e.g. a 9x6 board given as "
            "8x6), the corners were misdetected, or the lens model cannot describe the lens "
            "(a fisheye needs model='kannala_brandt')"
        )
    if success and covariance.rank is not None and covariance.num_gauge_freedoms:
        undetermined = _undetermined(covariance, names)
        success = False
        reason = (
            f"the views do not determine the parameters ({covariance.num_gauge_freedoms} free "
            f"direction(s), mostly {undetermined}): too few views, identical views, or all "
            "fronto-parallel; fix some parameters or add views"
        )
    return success, reason


def _fold_warnings(valid: np.ndarray, model, params, names, points_cam) -> list[str]:
    """Warnings where the lens model is not invertible over the corners (``valid`` (N,))."""
    fold = []
    if not np.all(valid):
        fold.append(
            f"the lens model folds over inside the corners: {int(np.sum(~valid))} of "
            f"{len(valid)} corners lie beyond the radius where it stops being invertible"
            + _fold_radius(model)
            + "; it projects them, but pixels there cannot be undistorted (fit fewer "
            "coefficients, or fix some)"
        )
    return fold + _rational_pole(params, names, points_cam)


@dataclass(frozen=True)
class _Covariance:
    """The intrinsics' covariance: what ``camgeo.optim.Covariance`` reports, for one block."""

    matrix: np.ndarray
    rank: int
    dimension: int
    null_space: np.ndarray

    @property
    def num_gauge_freedoms(self) -> int:
        return self.dimension - self.rank


def _schur_covariance(corners, intrinsics, poses, free, sum_squares) -> _Covariance:
    """``sigma^2 S^-1`` over the free intrinsics, ``S`` the Schur complement of the poses.

    The Gauss-Newton Hessian has an arrow shape: the intrinsics block ``A``,
    one 6 x 6 block ``D_v`` per view and their couplings ``B_v``; the marginal
    covariance of the intrinsics is the inverse of ``S = A - sum_v B_v D_v^-1 B_v^T``
    (linear in the number of views, where a dense inverse of the whole Hessian
    is cubic). ``S`` is scaled to unit diagonal and eigendecomposed; eigenvalues
    below ``F eps`` times the largest count as zero (the rank), and the
    covariance is the pseudo-inverse. ``sigma^2 = sum_squares / (2 M - rank - 6 V)``.
    """
    _, (d_params, d_pose) = corners(np.asarray(intrinsics, dtype=np.float64), poses)
    size = d_params.shape[-1]
    index = np.flatnonzero(free)
    matrix = np.zeros((size, size))
    if index.size == 0:
        return _Covariance(matrix, 0, 0, np.zeros((size, 0)))
    jp = d_params[:, :, index]
    starts = np.flatnonzero(np.r_[True, np.diff(corners.view_idx) != 0])
    A = np.einsum("mri,mrj->ij", jp, jp)
    B = np.add.reduceat(np.einsum("mri,mrj->mij", jp, d_pose), starts, axis=0)
    D = np.add.reduceat(np.einsum("mri,mrj->mij", d_pose, d_pose), starts, axis=0)
    pose_rank = 6 * len(starts)
    try:
        S = A - np.einsum("vij,vjk->ik", B, np.linalg.solve(D, np.swapaxes(B, 1, 2)))
    except np.linalg.LinAlgError:  # a view whose pose the corners do not determine
        S = np.zeros_like(A)
    scale = np.sqrt(np.maximum(np.diag(S), 0.0))
    safe = np.where(scale > 0, scale, 1.0)
    values, vectors = np.linalg.eigh(S / np.outer(safe, safe))
    top = max(float(values.max(initial=0.0)), np.finfo(float).tiny)
    keep = values > index.size * np.finfo(float).eps * top
    rank = int(keep.sum())
    inverse = (vectors[:, keep] / values[keep]) @ vectors[:, keep].T / np.outer(safe, safe)
    dof = d_params.shape[0] * d_params.shape[1] - rank - pose_rank
    variance = sum_squares / dof if dof > 0 else 0.0
    matrix[np.ix_(index, index)] = variance * inverse
    null = np.zeros((size, index.size - rank))
    null[index] = vectors[:, ~keep]
    return _Covariance(matrix, rank, index.size, null)


def _fold_radius(model) -> str:
    radius = getattr(model, "max_normalized_radius", None)
    if radius is None or not np.isfinite(radius):
        return ""
    return f" (normalized radius {float(radius):.3g})"


def _rational_pole(params, names, points_cam) -> list[str]:
    """A warning where the rational model's denominator (nearly) vanishes inside the corners.

    The radial factor ``(1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3)``,
    ``s = r^2``, has a pole where the denominator has a root ``s > 0`` (and
    nearly one where a complex pair of roots lies close to the real axis). A fit
    that puts one inside the corners has a numerator root beside it (else the
    corners there would land far off): the pair nearly cancels, the
    coefficients are not determined, and the cost keeps falling as the pair
    narrows onto single corners (OpenCV's own left*.jpg: a pair at r = 0.288,
    corners out to 0.56, neither OpenCV nor camgeo reaching a minimum).
    """
    if "k6" not in names:
        return []
    k4, k5, k6 = (float(params[names.index(name)]) for name in ("k4", "k5", "k6"))
    z = points_cam[:, 2]
    reach = float(np.max((points_cam[:, 0] ** 2 + points_cam[:, 1] ** 2) / (z * z)))
    # The denominator's roots (complex ones near the real axis count: the
    # denominator then dips close to zero at their real part).
    roots = np.roots(np.trim_zeros([k6, k5, k4, 1.0], "f"))
    dips = [float(root.real) for root in roots if 0.0 < root.real <= reach]
    depth = [abs(1.0 + k4 * t + k5 * t * t + k6 * t**3) for t in dips]
    inside = [t for t, d in zip(dips, depth, strict=True) if d <= _POLE_DEPTH]
    if not inside:
        return []
    return [
        f"the rational model's denominator 1 + k4 r^2 + k5 r^4 + k6 r^6 (1 at the centre) "
        f"falls to {min(depth):.1e} at normalized radius {math.sqrt(min(inside)):.3g}, inside "
        f"the corners (out to {math.sqrt(reach):.3g}): "
        "a pole and a zero that nearly cancel, coefficients the data do not determine, and a "
        "cost that keeps falling as the pair narrows onto single corners (fit 5 coefficients, "
        "or fix k4, k5, k6)"
    ]


def _undetermined(covariance, names) -> str:
    """The intrinsics that weigh most in the null space of the Hessian."""
    null = np.asarray(covariance.null_space)
    weight = np.sum(null**2, axis=1)
    order = np.argsort(-weight)
    chosen = [names[i] for i in order[:3] if weight[i] > 1e-3 * weight.max()]
    return ", ".join(chosen) if chosen else "the poses"

"""Robust two-view estimation: ``find_fundamental_matrix``, ``find_essential_matrix``,
``find_homography`` and ``recover_relative_pose``.

They validate once (broken contracts raise, naming the argument), run the
RANSAC engine (:func:`camgeo.robust.ransac`) on the estimators of
:mod:`camgeo.epipolar.estimators`, and return frozen result dataclasses.
Degenerate data is a result with ``success=False`` and a ``reason``:
identical points, zero baseline (pure rotation), all outliers, a planar
scene for the fundamental matrix. Where a homography explains the inliers
(a planar scene or a pure rotation) the result says so in ``degeneracy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, as_rng, check_open_interval, check_positive
from camgeo.epipolar.decompose import CAM2_FROM_CAM1, poses_from_essential
from camgeo.epipolar.estimators import (
    EssentialEstimator,
    FundamentalEstimator,
    HomographyEstimator,
    fundamental_refit,
    refine_essential,
)
from camgeo.lie.se3 import Pose
from camgeo.robust.ransac import RansacResult, ransac
from camgeo.triangulation.two_view import triangulate_rays

__all__ = [
    "FundamentalResult",
    "EssentialResult",
    "HomographyResult",
    "RelativePoseResult",
    "find_fundamental_matrix",
    "find_essential_matrix",
    "find_homography",
    "recover_relative_pose",
]

# A homography (or a rotation) "explains the data" when at least this fraction of the
# epipolar inliers are its inliers at the same threshold: then F is not determined
# (a planar scene or a pure rotation), and E's translation is not when a rotation does.
_DEGENERATE_FRACTION = 0.9
# The homography check of the fundamental estimator runs on at most this many inliers, with
# at most this many samples: if a homography explains >= 90 % of them, a 4-point sample is
# all-inlier with probability >= 0.65, and 30 samples miss it with probability < 1e-13; the
# fraction of 200 pairs is within 5 % of the true one (2.5 standard deviations).
_DEGENERACY_SUBSET = 200
_DEGENERACY_ITERATIONS = 30
# The local optimization of the fundamental estimator: an inner RANSAC of 10 7-point samples
# among the points within 2 thresholds, then refits that shrink that threshold to 1. Noisy
# 7-point models, and those of samples with one outlier, agree with the true F only near their
# sample (often with a third of the true inliers); refits on those inliers alone stay there
# (the subset is nearly degenerate for F), which at 70 % outliers left a third of the runs at
# ~60 % recall within 10,000 samples; the inner samples spread over the wider set escape.
_FUNDAMENTAL_LO = {"lo_threshold_factor": 2.0, "lo_inner_samples": 10}


def _pairs(pixels1, pixels2, minimum, check_finite):
    _, (p1, p2), sizes = as_float_arrays(
        {"pixels1": (pixels1, "(N, 2)"), "pixels2": (pixels2, "(N, 2)")},
        check_finite=check_finite,
        xp=_backend.numpy_xp,
    )
    n = sizes["N"]
    if n < minimum:
        raise ValueError(f"pixels1 must have N >= {minimum}; got N={n}")
    return np.asarray(p1, dtype=np.float64), np.asarray(p2, dtype=np.float64)


def _ransac_options(threshold_px, confidence, max_iterations):
    threshold_px = check_positive("threshold_px", threshold_px)
    confidence = check_open_interval("confidence", confidence, 0.0, 1.0)
    return threshold_px, dict(confidence=confidence, max_iterations=max_iterations)


@dataclass(frozen=True, repr=False)
class FundamentalResult:
    """The fundamental matrix of two views and its inliers.

    Attributes
    ----------
    fundamental : ndarray, shape (3, 3), or None
        ``F`` with ``x2^T F x1 = 0`` for pixels (unit norm, rank 2); None
        when ``success`` is False.
    inlier_mask : ndarray of bool, shape (N,)
        Correspondences whose Sampson distance is below the threshold.
    success : bool
    reason : str
        Why ``success`` is False ("" otherwise).
    degeneracy : str
        ``""``, or ``"planar or pure rotation"`` when a homography explains
        the inliers (then ``success`` is False: F is not determined).
    ransac : RansacResult or None
        The engine's counts.
    """

    fundamental: np.ndarray | None
    inlier_mask: np.ndarray
    success: bool
    reason: str = ""
    degeneracy: str = ""
    ransac: RansacResult | None = None

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def __repr__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        return f"FundamentalResult({head}, inliers={self.num_inliers}/{self.inlier_mask.size})"


@dataclass(frozen=True, repr=False)
class HomographyResult:
    """A homography ``img2_from_img1`` (``x2 ~ H x1``) and its inliers.

    Attributes
    ----------
    homography : ndarray, shape (3, 3), or None
    inlier_mask : ndarray of bool, shape (N,)
        Correspondences whose transfer error in image 2 is below the threshold.
    rms_error_px : float
        RMS transfer error of the inliers (inf on failure).
    success : bool
    reason : str
    ransac : RansacResult or None
    """

    homography: np.ndarray | None
    inlier_mask: np.ndarray
    rms_error_px: float
    success: bool
    reason: str = ""
    ransac: RansacResult | None = None

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def __repr__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        return (
            f"HomographyResult({head}, inliers={self.num_inliers}/{self.inlier_mask.size}, "
            f"rms_error_px={self.rms_error_px:.3g})"
        )


@dataclass(frozen=True, repr=False)
class RelativePoseResult:
    """The relative pose chosen among the four decompositions of ``E`` by cheirality.

    Attributes
    ----------
    cam2_from_cam1 : Pose or None
        ``X_cam2 = R X_cam1 + t``; the translation has norm 1 (two views
        cannot tell the scale of the scene: it is unknown).
    points_cam1 : ndarray, shape (N, 3)
        The triangulated points in camera 1 (unit baseline), 0 where not
        ``in_front``.
    in_front : ndarray of bool, shape (N,)
        Points (among the considered correspondences) in front of both
        cameras under the chosen pose.
    success : bool
    reason : str
    """

    cam2_from_cam1: Pose | None
    points_cam1: np.ndarray
    in_front: np.ndarray
    success: bool
    reason: str = ""

    @property
    def num_in_front(self) -> int:
        return int(np.count_nonzero(self.in_front))

    def __repr__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        return f"RelativePoseResult({head}, in_front={self.num_in_front}/{self.in_front.size})"


@dataclass(frozen=True, repr=False)
class EssentialResult:
    """The essential matrix of two calibrated views, its relative pose and inliers.

    Attributes
    ----------
    essential : ndarray, shape (3, 3), or None
        ``E`` with ``y2^T E y1 = 0`` for rays (singular values (1, 1, 0) / sqrt 2).
    cam2_from_cam1 : Pose or None
        The relative pose recovered from ``E`` by cheirality on the inliers,
        with a translation of norm 1 (its scale is unknown).
    inlier_mask : ndarray of bool, shape (N,)
        Correspondences within the threshold (in pixels) whose triangulated
        point lies in front of both cameras.
    success : bool
    reason : str
    degeneracy : str
        ``""``, ``"planar"`` (a homography explains the inliers: E is still
        determined, by the 5-point solver) or ``"pure rotation"`` (then
        ``success`` is False: the baseline is zero).
    ransac : RansacResult or None
    """

    essential: np.ndarray | None
    cam2_from_cam1: Pose | None
    inlier_mask: np.ndarray
    success: bool
    reason: str = ""
    degeneracy: str = ""
    ransac: RansacResult | None = None

    @property
    def num_inliers(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def __repr__(self) -> str:
        head = "success" if self.success else f"failure: {self.reason}"
        extra = f", degeneracy={self.degeneracy!r}" if self.degeneracy else ""
        return f"EssentialResult({head}, inliers={self.num_inliers}/{self.inlier_mask.size}{extra})"


# Fundamental ---------------------------------------------------------------------------------


def find_fundamental_matrix(
    pixels1: Any,
    pixels2: Any,
    *,
    threshold_px: float = 1.0,
    confidence: float = 0.9999,
    max_iterations: int = 10_000,
    rng: Any = None,
    check_finite: bool = True,
) -> FundamentalResult:
    """Robustly fit the fundamental matrix of pixel correspondences (7-point LO-RANSAC).

    Parameters
    ----------
    pixels1, pixels2 : array_like, shape (N, 2)
        Corresponding pixels of image 1 and image 2 (x, y), N >= 8.
    threshold_px : float
        Inlier threshold on the Sampson distance, pixels, > 0.
    confidence : float
        In (0, 1), the engine's stopping confidence.
    max_iterations : int
        Most minimal samples.
    rng : numpy.random.Generator, int or None
        The randomness; a seed reproduces the run.

    Returns
    -------
    FundamentalResult
        ``success=False`` with a ``reason`` for all outliers, identical
        points, a planar scene or a pure rotation (a homography explains the
        inliers: F is not determined).

    Raises
    ------
    ValueError
        N < 8, different N, non-finite values, threshold_px <= 0.

    Notes
    -----
    Minimal samples: :func:`camgeo.epipolar.solvers.fundamental_7pt` on
    Hartley-normalized pixels; local optimization: an inner RANSAC of 10
    7-point samples among the pairs within 2 thresholds of a new best
    hypothesis, then the normalized 8-point
    (:func:`~camgeo.epipolar.solvers.fundamental_8pt`) on the pairs within a
    threshold shrinking from 2 thresholds to 1, rank 2 enforced; the final
    fit: the 8-point on the inliers; MSAC scoring on the Sampson distance.

    Examples
    --------
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=200, noise_px=0.3, outlier_ratio=0.3)
    >>> obs = scene.observations
    >>> both = [obs.pixels[obs.image_idx == i] for i in (0, 1)]  # points seen in both views
    >>> seen = [obs.point_idx[obs.image_idx == i] for i in (0, 1)]
    >>> common, i1, i2 = np.intersect1d(*seen, return_indices=True)
    >>> result = find_fundamental_matrix(both[0][i1], both[1][i2], threshold_px=1.0, rng=0)
    >>> result.success
    True
    """
    p1, p2 = _pairs(pixels1, pixels2, 8, check_finite)
    threshold_px, options = _ransac_options(threshold_px, confidence, max_iterations)
    n = len(p1)
    rng = as_rng(rng)
    fail_mask = np.zeros(n, dtype=bool)
    if _identical(p1, p2):
        return FundamentalResult(None, fail_mask, False, "identical points in both views")
    estimator = FundamentalEstimator(p1, p2)
    result = ransac(estimator, threshold_px, rng=rng, **options, **_FUNDAMENTAL_LO)
    if not result.success:
        return FundamentalResult(None, fail_mask, False, result.reason, ransac=result)
    fundamental, mask = result.model, result.inlier_mask
    refit, valid = _fundamental_final(estimator, fundamental, mask, threshold_px)
    if refit is not None:
        fundamental = refit
        mask = estimator.squared_errors(fundamental[None])[0] < threshold_px**2
    h_fraction = _homography_fraction(p1[mask], p2[mask], threshold_px, rng)
    if h_fraction >= _DEGENERATE_FRACTION or not valid:
        return FundamentalResult(
            None,
            fail_mask,
            False,
            f"a planar scene or a pure rotation: a homography explains {100 * h_fraction:.0f} % "
            "of the inliers, so the fundamental matrix is not determined",
            degeneracy="planar or pure rotation",
            ransac=result,
        )
    return FundamentalResult(fundamental, mask, True, ransac=result)


def _fundamental_final(estimator, fundamental, mask, threshold_px):
    inliers = np.flatnonzero(mask)
    if len(inliers) < 8:
        return None, True
    refit, valid = fundamental_refit(estimator.pixels1, estimator.pixels2, inliers)
    if not valid:
        return None, False
    _, (old, new) = estimator.score(np.stack([fundamental, refit]), None, threshold_px**2)
    return (refit if new < old else None), True


def _identical(p1, p2) -> bool:
    """All pairs equal (to rounding): no motion at all, nothing to estimate."""
    scale = max(float(np.abs(p1).max()), 1.0)
    return bool(np.all(np.abs(p1 - p2) <= 1e-9 * scale))


def _homography_fraction(p1, p2, threshold_px, rng) -> float:
    """The fraction of the pairs that a robust homography explains within the threshold."""
    if len(p1) < 5:
        return 1.0
    if len(p1) > _DEGENERACY_SUBSET:
        keep = rng.choice(len(p1), _DEGENERACY_SUBSET, replace=False)
        p1, p2 = p1[keep], p2[keep]
    estimator = HomographyEstimator(p1, p2)
    result = ransac(estimator, threshold_px, max_iterations=_DEGENERACY_ITERATIONS, rng=rng)
    return result.num_inliers / len(p1) if result.success else 0.0


# Homography ----------------------------------------------------------------------------------


def find_homography(
    pixels1: Any,
    pixels2: Any,
    *,
    threshold_px: float = 3.0,
    confidence: float = 0.9999,
    max_iterations: int = 10_000,
    rng: Any = None,
    check_finite: bool = True,
) -> HomographyResult:
    """Robustly fit the homography ``img2_from_img1`` (``x2 ~ H x1``) with 4-point LO-RANSAC.

    Parameters
    ----------
    pixels1, pixels2 : array_like, shape (N, 2)
        Corresponding pixels (x, y) of image 1 and image 2, N >= 4.
    threshold_px : float
        Inlier threshold on the transfer error in image 2, pixels, > 0.

    Returns
    -------
    HomographyResult
        ``success=False`` with a ``reason`` for all outliers or degenerate
        data (collinear points).

    Raises
    ------
    ValueError
        N < 4, different N, non-finite values, threshold_px <= 0.

    Notes
    -----
    Samples and refits use :func:`camgeo.homogeneous.homography_dlt`
    (normalized DLT, batched over samples); the final model is the DLT on
    all inliers when it lowers the MSAC cost.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> pixels1 = rng.uniform(0, 640, (100, 2))
    >>> H = np.array([[1.1, 0.05, 10.0], [-0.02, 0.95, -5.0], [1e-4, 0.0, 1.0]])
    >>> mapped = np.c_[pixels1, np.ones(100)] @ H.T
    >>> pixels2 = mapped[:, :2] / mapped[:, 2:]
    >>> result = find_homography(pixels1, pixels2, rng=0)
    >>> result.success, bool(np.allclose(result.homography, H))
    (True, True)
    """
    p1, p2 = _pairs(pixels1, pixels2, 4, check_finite)
    threshold_px, options = _ransac_options(threshold_px, confidence, max_iterations)
    n = len(p1)
    estimator = HomographyEstimator(p1, p2)
    result = ransac(estimator, threshold_px, rng=rng, **options)
    if not result.success:
        return HomographyResult(None, np.zeros(n, dtype=bool), np.inf, False, result.reason,
                                ransac=result)  # fmt: skip
    h, mask = result.model, result.inlier_mask
    errors = estimator.squared_errors(h[None])[0]
    rms = float(np.sqrt(np.mean(errors[mask])))
    return HomographyResult(h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h, mask, rms, True,
                            ransac=result)  # fmt: skip


# Essential -----------------------------------------------------------------------------------


def _camera_rays(name, camera, pixels):
    """Unit rays (N, 3), usable mask (N,) and mean focal length of a Camera or CameraModel."""
    model = getattr(camera, "model", camera)
    if not hasattr(model, "unproject") or not hasattr(model, "fx"):
        raise TypeError(f"{name} must be a Camera or CameraModel; got {type(camera).__name__}")
    if tuple(model.shape) != ():
        raise ValueError(f"{name} must be a single camera; got batch shape {tuple(model.shape)}")
    rays, valid = model.unproject(pixels, check_finite=False)
    rays = _backend.to_numpy(rays).astype(np.float64)
    valid = _backend.to_numpy(valid).astype(bool)
    rays = np.where(valid[:, None], rays, np.array([0.0, 0.0, 1.0]))
    focal = 0.5 * (float(_backend.to_numpy(model.fx)) + float(_backend.to_numpy(model.fy)))
    return rays, valid, focal


def find_essential_matrix(
    pixels1: Any,
    pixels2: Any,
    camera1: Any,
    camera2: Any | None = None,
    *,
    threshold_px: float = 1.0,
    confidence: float = 0.9999,
    max_iterations: int = 10_000,
    rng: Any = None,
    check_finite: bool = True,
) -> EssentialResult:
    """Robustly fit the essential matrix and relative pose of two calibrated views (5-point).

    Parameters
    ----------
    pixels1, pixels2 : array_like, shape (N, 2)
        Corresponding pixels (x, y) of image 1 and image 2, N >= 6.
    camera1 : Camera or CameraModel
        Camera 1's model, any (pinhole with distortion, fisheye, ...): the
        pixels are unprojected to unit rays, and the estimator works on them.
    camera2 : Camera or CameraModel, optional
        Camera 2's model (default: ``camera1``).
    threshold_px : float
        Inlier threshold in pixels, > 0, on the ray-space Sampson error
        converted through the mean focal length of the two cameras.

    Returns
    -------
    EssentialResult
        ``E``, ``cam2_from_cam1`` (unit-norm translation: its scale is
        unknown), the inliers; ``success=False`` with a ``reason`` for all
        outliers, identical points, zero baseline (pure rotation).

    Raises
    ------
    ValueError
        N < 6, different N, non-finite values, threshold_px <= 0.
    TypeError
        A camera that is not a Camera or CameraModel.

    Examples
    --------
    >>> from camgeo import create_camera
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(1, num_points=200, noise_px=0.3, outlier_ratio=0.3)
    >>> camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
    >>> obs = scene.observations
    >>> seen = [obs.point_idx[obs.image_idx == i] for i in (0, 1)]
    >>> _, i1, i2 = np.intersect1d(*seen, return_indices=True)
    >>> px = [obs.pixels[obs.image_idx == i] for i in (0, 1)]
    >>> result = find_essential_matrix(px[0][i1], px[1][i2], camera, rng=0)
    >>> truth = scene.cams_from_world[1] @ scene.cams_from_world[0].inverse()
    >>> result.success, bool(result.cam2_from_cam1.rotation_angle_to(truth) < 0.03)
    (True, True)
    """
    p1, p2 = _pairs(pixels1, pixels2, 6, check_finite)
    camera2 = camera1 if camera2 is None else camera2
    threshold_px, options = _ransac_options(threshold_px, confidence, max_iterations)
    rays1, ok1, f1 = _camera_rays("camera1", camera1, p1)
    rays2, ok2, f2 = _camera_rays("camera2", camera2, p2)
    n = len(p1)
    fail_mask = np.zeros(n, dtype=bool)
    if _identical(p1, p2):
        return EssentialResult(None, None, fail_mask, False,
                               "identical points in both views: zero baseline",
                               degeneracy="pure rotation")  # fmt: skip
    focal = 0.5 * (f1 + f2)
    extent = np.maximum(np.ptp(np.concatenate([p1, p2]), axis=0), 1.0)
    estimator = EssentialEstimator(
        rays1, rays2, focal, usable=ok1 & ok2, image_area_px=float(extent[0] * extent[1])
    )
    rng = as_rng(rng)
    result = ransac(estimator, threshold_px, rng=rng, **options)
    if not result.success:
        return EssentialResult(None, None, fail_mask, False, result.reason, ransac=result)
    essential, mask = _final_essential(estimator, result.model, result.inlier_mask, threshold_px)
    inliers = np.flatnonzero(mask)
    t_angle = threshold_px / focal
    rot_fraction = _rotation_fraction(rays1[inliers], rays2[inliers], t_angle)
    if rot_fraction >= _DEGENERATE_FRACTION:
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"zero baseline (pure rotation): a rotation explains {100 * rot_fraction:.0f} % of "
            "the inliers, so the translation is not determined",
            degeneracy="pure rotation",
            ransac=result,
        )
    pose = _recover_from_rays(essential, rays1[inliers], rays2[inliers])
    if not pose.success:
        return EssentialResult(None, None, fail_mask, False, pose.reason, ransac=result)
    cam2_from_cam1 = pose.cam2_from_cam1
    mask = mask.copy()
    mask[inliers] = pose.in_front
    if pose.num_in_front <= EssentialEstimator.sample_size:
        return EssentialResult(None, None, fail_mask, False,
                               f"only {pose.num_in_front} inliers lie in front of both cameras",
                               ransac=result)  # fmt: skip
    h_fraction = _ray_homography_fraction(rays1[mask], rays2[mask], t_angle)
    degeneracy = "planar" if h_fraction >= _DEGENERATE_FRACTION else ""
    return EssentialResult(essential, cam2_from_cam1, mask, True, degeneracy=degeneracy,
                           ransac=result)  # fmt: skip


# Final refinement: iteratively reweighted Levenberg-Marquardt on the pairs within
# _FINAL_SUPPORT thresholds, with Cauchy weights 1 / (1 + (e / threshold)^2). A hard 1 px
# threshold on 0.5 px noise cuts the tails of the true inliers and biases a plain refit to
# the kept ones; soft weights (as MAGSAC's final fit) use them all and fade the outliers out.
_FINAL_ROUNDS = 3
_FINAL_ITERATIONS = 10
_FINAL_SUPPORT = 3.0
_FINAL_KEEP = 0.95


def _final_essential(estimator, essential, mask, threshold_px):
    """Refit ``E`` to the pairs near it (robust weights).

    The refit minimizes a soft cost, not the MSAC cost, so it is kept unless it
    loses more than _FINAL_KEEP of the inliers (a refit dragged off by outliers).
    """
    t2 = threshold_px**2
    errors = estimator.squared_errors(essential[None])[0]
    count = int(np.count_nonzero(mask))
    best = (essential, mask)
    for _ in range(_FINAL_ROUNDS):
        near = np.flatnonzero(errors < (_FINAL_SUPPORT**2) * t2)
        weights = 1.0 / (1.0 + errors[near] / t2)
        refit = refine_essential(essential, estimator.rays1[near], estimator.rays2[near],
                                 iterations=_FINAL_ITERATIONS, weights=weights)  # fmt: skip
        if refit is None:
            break
        essential = refit
        errors = estimator.squared_errors(refit[None])[0]
        if np.count_nonzero(errors < t2) >= _FINAL_KEEP * count:
            best = (refit, errors < t2)
    return best


def _rotation_fraction(rays1, rays2, t_angle) -> float:
    """Fraction of ray pairs a single rotation ``y2 = R y1`` explains (Kabsch on all pairs)."""
    if len(rays1) < 3:
        return 1.0
    u, _, vt = np.linalg.svd(rays2.T @ rays1)
    d = np.sign(np.linalg.det(u @ vt))
    rotation = u @ np.diag([1.0, 1.0, d]) @ vt
    angle = np.linalg.norm(np.cross(rays1 @ rotation.T, rays2), axis=1)
    return float(np.mean(angle < t_angle))


def _ray_homography_fraction(rays1, rays2, t_angle) -> float:
    """Fraction of ray pairs a homography ``y2 ~ H y1`` (linear fit on all pairs) explains."""
    if len(rays1) < 8:
        return 0.0
    rows = []
    for k in range(3):  # y2 x (H y1) = 0
        a, b = (k + 1) % 3, (k + 2) % 3
        row = np.zeros((len(rays1), 3, 3))
        row[:, b] = rays2[:, a : a + 1] * rays1
        row[:, a] = -rays2[:, b : b + 1] * rays1
        rows.append(row.reshape(-1, 9))
    system = np.concatenate(rows)
    h = np.linalg.svd(system.T @ system)[2][-1].reshape(3, 3)
    mapped = rays1 @ h.T
    mapped /= np.linalg.norm(mapped, axis=1, keepdims=True).clip(1e-300)
    sin = np.linalg.norm(np.cross(mapped, rays2), axis=1)
    return float(np.mean(sin < t_angle))


# Relative pose -------------------------------------------------------------------------------


def _recover_from_rays(essential, rays1, rays2) -> RelativePoseResult:
    """Cheirality votes by midpoint triangulation (closed form); the points by the linear one."""
    candidates = poses_from_essential(essential)
    best = None
    for k in range(4):
        rotation = np.asarray(candidates.rotation[k])
        translation = np.asarray(candidates.translation[k])
        _, valid = triangulate_rays(rays1, rays2, rotation, translation, "midpoint")
        count = int(np.count_nonzero(valid))
        if best is None or count > best[0]:
            best = (count, rotation, translation)
    _, rotation, translation = best
    points, valid = triangulate_rays(rays1, rays2, rotation, translation)
    count = int(np.count_nonzero(valid))
    if count == 0:
        reason = "no decomposition puts any point in front of both cameras"
        return RelativePoseResult(None, points, valid, False, reason)
    pose = Pose._trusted(rotation.copy(), translation.copy(), CAM2_FROM_CAM1)
    return RelativePoseResult(pose, points, valid, True)


def recover_relative_pose(
    essential: Any,
    pixels1: Any,
    pixels2: Any,
    camera1: Any,
    camera2: Any | None = None,
    *,
    inlier_mask: Any = None,
    check_finite: bool = True,
) -> RelativePoseResult:
    """Pick the relative pose of an essential matrix that puts the points in front of both cameras.

    Parameters
    ----------
    essential : array_like, shape (3, 3)
        ``E`` with ``y2^T E y1 = 0`` for rays of camera 1 and camera 2.
    pixels1, pixels2 : array_like, shape (N, 2)
        Corresponding pixels of image 1 and image 2.
    camera1, camera2 : Camera or CameraModel
        The models that unproject them (``camera2`` defaults to ``camera1``).
    inlier_mask : array_like of bool, shape (N,), optional
        Only these correspondences vote (default all).

    Returns
    -------
    RelativePoseResult
        ``cam2_from_cam1`` among the four decompositions of ``E`` (Hartley &
        Zisserman result 9.19), the one with the most points triangulated
        (linear, on rays) in front of both cameras. Its translation has norm
        1: two views determine it only up to scale. ``success=False`` when
        no decomposition puts a point in front.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import create_camera
    >>> camera = create_camera(fx=500.0, image_size=(640, 480))
    >>> rng = np.random.default_rng(0)
    >>> points_cam1 = rng.uniform(-1, 1, (30, 3)) + [0, 0, 5]
    >>> points_cam2 = points_cam1 - [1.0, 0, 0]            # camera 2 one unit to the right
    >>> pixels1, _ = camera.model.project(points_cam1)
    >>> pixels2, _ = camera.model.project(points_cam2)
    >>> E = np.array([[0.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # [t]_x with t = (-1, 0, 0)
    >>> result = recover_relative_pose(E, pixels1, pixels2, camera)
    >>> np.round(result.cam2_from_cam1.translation, 9) + 0.0, result.num_in_front
    (array([-1.,  0.,  0.]), 30)
    """
    _, (e,), _ = as_float_arrays({"essential": (essential, "(3, 3)")}, xp=_backend.numpy_xp)
    p1, p2 = _pairs(pixels1, pixels2, 1, check_finite)
    camera2 = camera1 if camera2 is None else camera2
    rays1, ok1, _ = _camera_rays("camera1", camera1, p1)
    rays2, ok2, _ = _camera_rays("camera2", camera2, p2)
    use = ok1 & ok2
    if inlier_mask is not None:
        mask = np.asarray(inlier_mask, dtype=bool)
        if mask.shape != (len(p1),):
            raise ValueError(f"inlier_mask must have shape ({len(p1)},); got {mask.shape}")
        use &= mask
    idx = np.flatnonzero(use)
    n = len(p1)
    points = np.zeros((n, 3))
    in_front = np.zeros(n, dtype=bool)
    if len(idx) == 0:
        return RelativePoseResult(None, points, in_front, False, "no usable correspondence")
    inner = _recover_from_rays(np.asarray(e, dtype=np.float64), rays1[idx], rays2[idx])
    points[idx], in_front[idx] = inner.points_cam1, inner.in_front
    return RelativePoseResult(inner.cam2_from_cam1, points, in_front, inner.success, inner.reason)

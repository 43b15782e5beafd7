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

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._compiled import fast
from camgeo._results import InlierCount, Result
from camgeo._validation import (
    as_float_arrays,
    as_rng,
    check_open_interval,
    check_positive,
    shape_error,
)
from camgeo.camera._lens import PINHOLE, lens_spec
from camgeo.epipolar import _model_selection as selection
from camgeo.epipolar.decompose import (
    CAM2_FROM_CAM1,
    decompose_homography,
    essential_from_pose,
    poses_from_essential,
)
from camgeo.epipolar.estimators import (
    EssentialEstimator,
    FundamentalEstimator,
    HomographyEstimator,
    fundamental_chance_probability,
    fundamental_refit,
    refine_essential,
)
from camgeo.lie.se3 import Pose
from camgeo.robust._ransac import (
    _FIRST_BATCH,
    ESTIMATOR_MAX_LOG10_NFA,
    RansacResult,
    SearchOutcome,
    _log10_nfa,
    compiled_seed,
    ransac,
)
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

# Whether a homography or a rotation explains the inliers of E or F (a planar scene, a pure
# rotation) is decided by Torr's GRIC (:mod:`camgeo.epipolar._model_selection`): a comparison of
# the models' residuals in units of the noise, sound at any noise level.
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
    return threshold_px, dict(
        confidence=confidence, max_iterations=max_iterations, max_log10_nfa=ESTIMATOR_MAX_LOG10_NFA
    )


@dataclass(frozen=True, repr=False)
class FundamentalResult(InlierCount, Result):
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
        the inliers at least as well as F (Torr's GRIC): then ``success`` is
        False, as F is not determined (a one-parameter family of F fits, and
        the epipole of any one of them is arbitrary); the caller can fit a
        homography instead (:func:`find_homography`).
    ransac : RansacResult or None
        The engine's counts.
    log10_nfa : float
        log10 of the a-contrario number of false alarms of the consensus
        (:class:`camgeo.robust.RansacResult`); success needs it <= -2
        (NFA <= 0.01).
    confidence : float
        The probability that the search drew an all-inlier sample (the
        stopping rule read backwards); success needs the one asked for.
    """

    fundamental: np.ndarray | None
    inlier_mask: np.ndarray
    success: bool
    reason: str = ""
    degeneracy: str = ""
    ransac: RansacResult | None = None
    log10_nfa: float = float("nan")
    confidence: float = 0.0


@dataclass(frozen=True, repr=False)
class HomographyResult(InlierCount, Result):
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
    log10_nfa, confidence : float
        As in :class:`FundamentalResult`: the a-contrario significance of
        the consensus and the probability of an all-inlier sample.
    """

    homography: np.ndarray | None
    inlier_mask: np.ndarray
    rms_error_px: float
    success: bool
    reason: str = ""
    ransac: RansacResult | None = None
    log10_nfa: float = float("nan")
    confidence: float = 0.0

    def _repr_fields(self) -> str:
        return f"{super()._repr_fields()}, rms_error_px={self.rms_error_px:.3g}"


@dataclass(frozen=True, repr=False)
class RelativePoseResult(Result):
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

    def _repr_fields(self) -> str:
        return f"in_front={self.num_in_front}/{self.in_front.size}"


@dataclass(frozen=True, repr=False)
class EssentialResult(InlierCount, Result):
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
        ``""``, ``"planar"`` or ``"pure rotation"``, as Torr's GRIC selects
        among E, a homography and a rotation on the inliers. ``"pure
        rotation"``: ``success`` is False (zero baseline: the translation
        is not determined). ``"planar"``: a homography explains the inliers
        as well as E, and the relative pose comes from its decomposition,
        which has a two-fold ambiguity: both candidates are in
        ``candidates``; ``success`` is True only when points off the plane
        decide between them (a sign test on the pairs one explains and the
        other does not, or cheirality leaves one), and False with the
        reason when both remain.
    ransac : RansacResult or None
    candidates : tuple of (Pose, float)
        For ``degeneracy="planar"``: the two best physically valid
        decompositions of the homography, ``(cam2_from_cam1, score)`` pairs
        best first (unit-norm translations), the score the number of pairs
        each one's essential matrix explains (within the threshold, in front
        of both cameras) over the best one's. Empty otherwise.
    log10_nfa, confidence : float
        As in :class:`FundamentalResult`: the a-contrario significance of
        the consensus (success needs NFA <= 0.01) and the probability that
        an all-inlier sample was drawn (success needs the one asked for).
    """

    essential: np.ndarray | None
    cam2_from_cam1: Pose | None
    inlier_mask: np.ndarray
    success: bool
    reason: str = ""
    degeneracy: str = ""
    ransac: RansacResult | None = None
    candidates: tuple = ()
    log10_nfa: float = float("nan")
    confidence: float = 0.0

    def _repr_fields(self) -> str:
        extra = f", degeneracy={self.degeneracy!r}" if self.degeneracy else ""
        return f"inliers={self.num_inliers}/{self.inlier_mask.size}{extra}"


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
    NumPy float64 pixels run, after the argument checks, in one compiled call
    (``cpp/epipolar/find_fundamental.h``), with the same rules.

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
    compiled = _compiled_fundamental(p1, p2, threshold_px, options, rng)
    if compiled is not None:
        return compiled
    result, p0, fit = _fundamental_search(p1, p2, threshold_px, options, rng)
    honesty = dict(ransac=result, log10_nfa=result.log10_nfa, confidence=result.confidence)
    if not result.success:
        return FundamentalResult(None, fail_mask, False, result.reason, **honesty)
    fundamental, mask, valid, errors = fit
    sample_size = FundamentalEstimator.sample_size
    few = _few_distinct_pairs(p1, p2, mask, threshold_px, sample_size, p0, result.num_models)
    if few:
        return FundamentalResult(None, fail_mask, False, few, **honesty)
    planar = None
    if valid:
        planar = _fundamental_is_planar(p1, p2, errors, threshold_px, rng, p0, result.num_models)
    if planar is not None or not valid:
        return _planar_fundamental(planar, n, honesty)
    return FundamentalResult(fundamental, mask, True, **honesty)


def _planar_fundamental(detail, n, honesty) -> FundamentalResult:
    """The failure of a planar scene or a pure rotation; ``detail`` None: the 8-point fit of
    the inliers is degenerate, else why a homography explains them."""
    detail = "the inliers are degenerate for the 8-point fit" if detail is None else detail
    return FundamentalResult(
        None,
        np.zeros(n, dtype=bool),
        False,
        f"a planar scene or a pure rotation: {detail}, so the fundamental matrix (and its "
        "epipole) is not determined",
        degeneracy="planar or pure rotation",
        **honesty,
    )


def _fundamental_search(p1, p2, threshold_px, options, rng):
    """``(ransac result, p0, (F, mask, valid, errors) or None)``: the generic search and fit.

    The 7-point LO-RANSAC, then the best start and the final 8-point fit of a success;
    ``errors`` (N,) are the squared Sampson distances under the final F, ``valid`` False
    where the 8-point fit of its inliers is degenerate.
    """
    estimator = FundamentalEstimator(p1, p2)
    p0 = estimator.chance_inlier_probability(threshold_px)
    result = ransac(estimator, threshold_px, rng=rng, **options, **_FUNDAMENTAL_LO)
    if not result.success:
        return result, p0, None
    fundamental, mask = _best_start(
        estimator, result.model, result.inlier_mask, threshold_px, rng, estimator.refine
    )
    refit, valid = _fundamental_final(estimator, fundamental, mask, threshold_px)
    if refit is not None:
        fundamental = refit
    errors = estimator.squared_errors(fundamental[None])[0]
    if refit is not None:
        mask = errors < threshold_px**2
    return result, p0, (fundamental, mask, valid, errors)


# The failure codes of camgeo._core.epipolar.find_fundamental_matrix (find_fundamental.h).
_F_RANSAC, _F_FEW_DISTINCT, _F_CHANCE_DISTINCT, _F_DEGENERATE, _F_PLANAR = 1, 2, 3, 4, 5


def _compiled_fundamental(p1, p2, threshold_px, options, rng):
    """find_fundamental_matrix after its checks in one compiled call
    (cpp/epipolar/find_fundamental.h: the search, final fit, distinct pairs and planar
    test), or None for the generic path (inside ``_compiled.references()``, non-finite
    pixels, an iteration count the generic path refuses).

    The same steps and rules on the same kernels; its searches draw from a seed taken from
    ``rng``; the reasons and the RansacResult are written here.
    tests/epipolar/test_compiled_fundamental.py holds the two paths to the same results.
    """
    kernels = _compiled.fast_path("epipolar")
    max_iterations = options["max_iterations"]
    if kernels is None or isinstance(max_iterations, bool):
        return None
    if not isinstance(max_iterations, int | np.integer) or max_iterations < 1:
        return None
    if not (np.isfinite(p1).all() and np.isfinite(p2).all()):
        return None
    n = len(p1)
    p0 = fundamental_chance_probability(p1, p2, threshold_px)
    seed = int(rng.integers(0, 2**63))
    ransac_model, fundamental = np.empty((3, 3)), np.empty((3, 3))
    ransac_mask, mask = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    failure, distinct, total, distinct_nfa, close, gric_h, gric_f, sigma_sq, found, *counts = (
        kernels.find_fundamental_matrix(
            np.ascontiguousarray(p1),
            np.ascontiguousarray(p2),
            threshold_px,
            options["confidence"],
            int(max_iterations),
            float(_FUNDAMENTAL_LO["lo_threshold_factor"]),
            int(_FUNDAMENTAL_LO["lo_inner_samples"]),
            p0,
            _FIRST_BATCH,
            seed,
            ransac_model,
            ransac_mask,
            fundamental,
            mask,
        )
    )
    m = FundamentalEstimator.sample_size
    outcome = SearchOutcome(ransac_model if found else None, ransac_mask, *counts, p0, m)
    result = outcome.result(
        options["confidence"],
        int(max_iterations),
        0,
        min_inliers=m + 1,
        max_log10_nfa=options["max_log10_nfa"],
        require_confidence=True,
    )
    honesty = dict(ransac=result, log10_nfa=result.log10_nfa, confidence=result.confidence)
    fail_mask = np.zeros(n, dtype=bool)
    if failure == _F_RANSAC or not result.success:
        reason = result.reason or "the robust search found no significant fundamental matrix"
        return FundamentalResult(None, fail_mask, False, reason, **honesty)
    if failure in (_F_FEW_DISTINCT, _F_CHANCE_DISTINCT):
        radius = _DISTINCT_RADIUS * threshold_px
        args = () if failure == _F_FEW_DISTINCT else (total, distinct_nfa)
        inliers = int(np.count_nonzero(mask))
        reason = _distinct_reason(inliers, distinct, m + 1, radius, *args)
        return FundamentalResult(None, fail_mask, False, reason, **honesty)
    if failure == _F_DEGENERATE:
        return _planar_fundamental(None, n, honesty)
    if failure == _F_PLANAR:
        return _planar_fundamental(_planar_detail(close, gric_h, gric_f, sigma_sq), n, honesty)
    return FundamentalResult(fundamental, mask, True, **honesty)


def _fundamental_is_planar(p1, p2, errors_f, threshold_px, rng, p0, num_tests):
    """The reason when a homography explains the pairs near F as well as F does (GRIC), or None.

    The homography search draws from the pairs near F, then refits to every pair near the
    homography: on a planar scene the 7-point search can stop at an F that explains part of
    the plane, which the homography explains whole. Both models are compared on the pairs
    near either (:func:`~camgeo.epipolar._model_selection.select_model`).
    """
    lower = selection.lower_homography(errors_f, p1, p2, threshold_px, rng)
    if lower is None:
        return None
    _, errors_h, close, sigma_sq = lower
    near = np.flatnonzero(close)
    winner, grics = selection.select_model(
        errors_f, (3, 7), {"planar": (errors_h, 2, 8)}, close, threshold_px, sigma_sq, p0, num_tests
    )
    if winner == "":
        return None
    return _planar_detail(len(near), grics["planar"], grics[""], sigma_sq)


def _planar_detail(close, gric_h, gric_f, sigma_sq) -> str:
    """Why a homography explains the ``close`` pairs near F or near it (the GRIC vote)."""
    return (
        f"a homography explains the {close} pairs near F or near it as well as F does "
        f"(GRIC {gric_h:.1f} <= {gric_f:.1f}, noise {np.sqrt(sigma_sq):.2g} px)"
    )


def _fundamental_final(estimator, fundamental, mask, threshold_px):
    inliers = np.flatnonzero(mask)
    if len(inliers) < 8:
        return None, True
    refit, valid = fundamental_refit(estimator.pixels1, estimator.pixels2, inliers)
    if not valid:
        return None, False
    _, (old, new) = estimator.score(np.stack([fundamental, refit]), None, threshold_px**2)
    return (refit if new < old else None), True


# Pairs closer than this many thresholds (in both images) to a pair counted before are repeats
# of it: noisy copies of one point differ by about sqrt(2) sigma per coordinate, and the
# threshold is about 2.5 sigma.
_DISTINCT_RADIUS = 2.0


def _distinct_count(p1, p2, radius) -> int:
    """How many distinct pairs (N, 2) + (N, 2) there are, greedily: a pair within ``radius``
    pixels (in both images) of a pair counted before it is a repeat.

    Repeated measurements of one point (a duplicated match, a point tracked twice, each with
    its own noise) add no constraint at the scale of the threshold: five distinct pairs
    repeated four times leave E with up to ten exact solutions. Greedy rather than connected
    components, so that dense matches do not chain into one cluster.
    """
    from scipy.spatial import cKDTree  # loaded on first use: it costs a few hundred ms

    n = len(p1)
    pairs = cKDTree(np.concatenate([p1, p2], axis=1)).query_pairs(
        radius, p=np.inf, output_type="ndarray"
    )
    if len(pairs) == 0:
        return n
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    kept = np.ones(n, dtype=bool)
    for i, j in pairs.tolist():
        if kept[i]:
            kept[j] = False
    return int(np.count_nonzero(kept))


def _few_distinct(estimator, result, p1, p2, mask, threshold_px) -> str:
    """:func:`_few_distinct_pairs` with the estimator's sample size and chance probability."""
    p0 = estimator.chance_inlier_probability(threshold_px)
    sample_size = estimator.sample_size
    return _few_distinct_pairs(p1, p2, mask, threshold_px, sample_size, p0, result.num_models)


def _few_distinct_pairs(p1, p2, mask, threshold_px, sample_size, p0, num_models) -> str:
    """The reason when the inliers ``mask`` are too few distinct pairs, else "".

    Too few: fewer than a minimal sample (``sample_size``) and one more, or so few that
    chance explains them once repeats are counted once (the NFA of
    :func:`camgeo.robust.ransac` on the distinct counts, chance inlier probability ``p0``,
    ``num_models`` tested: copies of one point inflate the inlier count without adding
    evidence).
    """
    radius = _DISTINCT_RADIUS * threshold_px
    count = _distinct_count(p1[mask], p2[mask], radius)
    needed = sample_size + 1
    inliers = int(np.count_nonzero(mask))
    if count < needed:
        return _distinct_reason(inliers, count, needed, radius)
    if count == inliers:
        return ""
    total = _distinct_count(p1, p2, radius)
    p0 = min(max(float(p0), 0.0), 1.0)
    log10_nfa = _log10_nfa(count, total, sample_size, p0, num_models)
    if log10_nfa > ESTIMATOR_MAX_LOG10_NFA:
        return _distinct_reason(inliers, count, needed, radius, total, log10_nfa)
    return ""


def _distinct_reason(inliers, count, needed, radius, total=None, log10_nfa=None) -> str:
    """The reason of :func:`_few_distinct`: too few distinct pairs, or (with ``total``, the
    distinct pairs of all, and the ``log10_nfa`` of ``count`` of them) what chance gives."""
    if total is None:
        return (
            f"the {inliers} inliers are {count} distinct pairs (the others "
            f"repeat them within {radius:g} px): at least {needed} are needed"
        )
    return (
        f"the {inliers} inliers are {count} distinct pairs of {total}, "
        f"what chance gives (log10 NFA {log10_nfa:.3g} > {ESTIMATOR_MAX_LOG10_NFA:g})"
    )


def _identical(p1, p2) -> bool:
    """All pairs equal (to rounding): no motion at all, nothing to estimate."""
    scale = max(float(np.abs(p1).max()), 1.0)
    return bool(np.all(np.abs(p1 - p2) <= 1e-9 * scale))


# Homography ----------------------------------------------------------------------------------


def find_homography(
    pixels1: Any,
    pixels2: Any,
    *,
    threshold_px: float = 3.0,
    confidence: float = 0.9999,
    max_iterations: int = 100_000,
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
    confidence : float
        The probability of drawing an all-inlier sample at which the search stops.
    max_iterations : int
        The most samples drawn. 100,000 (PoseLib's default), ten times the other
        estimators': a 4-point hypothesis is the cheapest of them, and at 90 % outliers
        an all-inlier sample needs about 92,000 draws for 0.9999. A search stopped here
        before its confidence fails (``reason``).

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
    all inliers, refitted while that lowers the MSAC cost until the inliers
    stop changing. NumPy float64 pixels run in one compiled call
    (``cpp/epipolar/find_homography.h``), with the same rules.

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
    if _takes_compiled_path(pixels1, pixels2, p1, p2, max_iterations, check_finite):
        return _compiled_homography(
            p1, p2, threshold_px, options["confidence"], max_iterations, rng
        )
    n = len(p1)
    estimator = HomographyEstimator(p1, p2)
    result = ransac(estimator, threshold_px, rng=rng, **options)
    honesty = dict(ransac=result, log10_nfa=result.log10_nfa, confidence=result.confidence)
    if not result.success:
        return HomographyResult(
            None, np.zeros(n, dtype=bool), np.inf, False, result.reason, **honesty
        )
    h, mask = _final_homography(estimator, result.model, result.inlier_mask, threshold_px)
    few = _few_distinct(estimator, result, p1, p2, mask, threshold_px)
    if few:
        return HomographyResult(None, np.zeros(n, dtype=bool), np.inf, False, few, **honesty)
    errors = estimator.squared_errors(h[None])[0]
    rms = float(np.sqrt(np.mean(errors[mask])))
    return HomographyResult(h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h, mask, rms, True, **honesty)


# The final fit: the DLT refitted to the inliers while that lowers the MSAC cost, until the
# inliers stop changing (a model that is the DLT of its own inliers), at most these many
# times. The search's local optimization stops after a few refits, wherever its sample
# led; this carries the model on to the fit of its inliers, which does not depend on the
# samples drawn.
_FINAL_H_ROUNDS = 10


def _final_homography(estimator, model, mask, threshold_px):
    """``(H, inliers)``: the search's ``model`` refitted to its inliers ``mask`` (see above)."""
    t2 = threshold_px**2
    cost = float(np.sum(np.fmin(estimator.squared_errors(model[None])[0], t2)))
    for _ in range(_FINAL_H_ROUNDS):
        inliers = np.flatnonzero(mask)
        refit = estimator.refine(model, inliers) if len(inliers) > estimator.sample_size else None
        if refit is None:
            break
        errors = estimator.squared_errors(refit[None])[0]
        refit_cost = float(np.sum(np.fmin(errors, t2)))
        if not refit_cost < cost:
            break
        model, cost, previous, mask = refit, refit_cost, mask, errors < t2
        if np.array_equal(mask, previous):
            break
    return model, mask


def _takes_compiled_path(pixels1, pixels2, p1, p2, max_iterations, check_finite) -> bool:
    """Whether find_homography runs in one compiled call: NumPy float64 pixels, the kernels
    loaded (not inside ``_compiled.references()``) and options the generic path accepts
    (else it raises, or reports non-finite pixels, as it does)."""
    if fast.epipolar is None:
        return False
    for given in (pixels1, pixels2):
        if type(given) is not np.ndarray or given.dtype != np.float64:
            return False
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        return False
    if max_iterations < 1:
        return False
    return check_finite or bool(np.isfinite(p1).all() and np.isfinite(p2).all())


# The failure codes of camgeo._core.epipolar.find_homography (epipolar/find_homography.h).
_H_RANSAC, _H_FEW_DISTINCT, _H_CHANCE_DISTINCT = 1, 2, 3


def _compiled_homography(p1, p2, threshold_px, confidence, max_iterations, rng):
    """find_homography in one compiled call (epipolar/find_homography.h): the same steps and
    rules as the generic path (tests/epipolar/test_compiled_homography.py holds the two to
    the same results); the reasons and the RansacResult are written here."""
    seed = compiled_seed(rng)
    n = len(p1)
    mask, inlier_mask = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    model, homography = np.empty((3, 3)), np.empty((3, 3))
    failure, distinct, total, distinct_nfa, p0, rms, found, *counts = fast.epipolar.find_homography(
        np.ascontiguousarray(p1),
        np.ascontiguousarray(p2),
        threshold_px,
        confidence,
        int(max_iterations),
        seed,
        mask,
        model,
        inlier_mask,
        homography,
    )
    search = SearchOutcome(model if found else None, mask, *counts, p0, 4)
    result = search.result(
        confidence,
        max_iterations,
        0,
        min_inliers=HomographyEstimator.sample_size + 1,
        max_log10_nfa=ESTIMATOR_MAX_LOG10_NFA,
        require_confidence=True,
    )
    honesty = dict(ransac=result, log10_nfa=result.log10_nfa, confidence=result.confidence)
    no_inliers = np.zeros(n, dtype=bool)
    if failure == _H_RANSAC or not result.success:
        reason = result.reason or "the robust search found no significant homography"
        return HomographyResult(None, no_inliers, np.inf, False, reason, **honesty)
    if failure:
        radius, needed = _DISTINCT_RADIUS * threshold_px, HomographyEstimator.sample_size + 1
        args = () if failure == _H_FEW_DISTINCT else (total, distinct_nfa)
        inliers = int(np.count_nonzero(inlier_mask))
        reason = _distinct_reason(inliers, distinct, needed, radius, *args)
        return HomographyResult(None, no_inliers, np.inf, False, reason, **honesty)
    return HomographyResult(homography, inlier_mask, rms, True, **honesty)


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
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            "identical points in both views: zero baseline",
            degeneracy="pure rotation",
        )
    focal = 0.5 * (f1 + f2)
    extent = np.maximum(np.ptp(np.concatenate([p1, p2]), axis=0), 1.0)
    estimator = EssentialEstimator(
        rays1, rays2, focal, usable=ok1 & ok2, image_area_px=float(extent[0] * extent[1])
    )
    rng = as_rng(rng)
    result = ransac(estimator, threshold_px, rng=rng, **options)
    honesty = dict(ransac=result, log10_nfa=result.log10_nfa, confidence=result.confidence)
    if not result.success:
        return EssentialResult(None, None, fail_mask, False, result.reason, **honesty)
    start, start_mask = _best_start(
        estimator, result.model, result.inlier_mask, threshold_px, rng, estimator.refine
    )
    essential, mask = _final_essential(estimator, start, start_mask, threshold_px)
    few = _few_distinct(estimator, result, p1, p2, mask, threshold_px)
    if few:
        return EssentialResult(None, None, fail_mask, False, few, **honesty)
    selected = _essential_selection(estimator, essential, threshold_px, rng, result.num_models)
    if selected is not None and selected[0] == "pure rotation":
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"zero baseline (pure rotation): {selected[1]}, so the translation is not determined",
            degeneracy="pure rotation",
            **honesty,
        )
    inliers = np.flatnonzero(mask)
    pose = _recover_from_rays(essential, estimator.rays1[inliers], estimator.rays2[inliers])
    if not pose.success:
        return EssentialResult(None, None, fail_mask, False, pose.reason, **honesty)
    cam2_from_cam1 = pose.cam2_from_cam1
    mask = mask.copy()
    mask[inliers] = pose.in_front
    if selected is not None:
        planar = _planar_essential(
            estimator, selected, threshold_px, fail_mask, honesty, (essential, cam2_from_cam1, mask)
        )
        few = planar.success and _few_distinct(
            estimator, result, p1, p2, planar.inlier_mask, threshold_px
        )
        if few:
            return EssentialResult(
                None,
                None,
                fail_mask,
                False,
                few,
                degeneracy="planar",
                candidates=planar.candidates,
                **honesty,
            )
        return planar
    if pose.num_in_front <= EssentialEstimator.sample_size:
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"only {pose.num_in_front} inliers lie in front of both cameras",
            **honesty,
        )
    return EssentialResult(essential, cam2_from_cam1, mask, True, **honesty)


def _pseudo_pixels(rays, focal):
    """``focal * (x / z, y / z)`` (N, 2) of rays (N, 3) (z > 0 where used): a pinhole's pixels."""
    z = np.where(rays[:, 2] > 1e-12, rays[:, 2], 1e-12)
    return focal * rays[:, :2] / z[:, None]


def _essential_selection(estimator, essential, threshold_px, rng, num_tests):
    """GRIC among E, a rotation and a homography on the pairs near E or near the homography.

    Returns None when E wins, ``("pure rotation", detail)`` or ``("planar", detail, h, near)``
    with the homography ``h`` of the pseudo-pixels (:func:`_pseudo_pixels`) and the pairs
    ``near`` (indices) it was compared on. The homography is fitted to the pairs in front of
    both cameras, its search seeded by the pairs near E (as in :func:`_fundamental_is_planar`),
    the rotation to the pairs near the homography.
    """
    rays1, rays2, focal = estimator.rays1, estimator.rays2, estimator.focal_px
    errors_e = estimator.squared_errors(essential[None])[0]
    bound_sq = (selection.SUPPORT * threshold_px) ** 2
    front = np.flatnonzero((rays1[:, 2] > 1e-6) & (rays2[:, 2] > 1e-6))
    if len(front) < 8:
        return None
    q1, q2 = _pseudo_pixels(rays1[front], focal), _pseudo_pixels(rays2[front], focal)
    errors_e = errors_e[front]
    lower = selection.lower_homography(errors_e, q1, q2, threshold_px, rng)
    if lower is None:
        return None
    h, errors_h, close, sigma_sq = lower
    if np.count_nonzero(close) < 8:
        return None
    near_h = errors_h < bound_sq
    rotation = selection.fit_rotation(
        rays1[front][near_h], rays2[front][near_h], threshold_px / focal
    )
    k, k_inv = np.diag([focal, focal, 1.0]), np.diag([1.0 / focal, 1.0 / focal, 1.0])
    errors_r = selection.homography_sampson_sq(k @ rotation @ k_inv, q1, q2)
    lower = {"pure rotation": (errors_r, 2, 3), "planar": (errors_h, 2, 8)}
    p0 = estimator.chance_inlier_probability(threshold_px)
    winner, grics = selection.select_model(
        errors_e, (3, 5), lower, close, threshold_px, sigma_sq, p0, num_tests
    )
    if winner == "":
        return None
    detail = (
        f"a {'rotation' if winner == 'pure rotation' else 'homography'} explains the "
        f"{int(np.count_nonzero(close))} pairs near E or near it as well as E does (GRIC "
        f"{grics[winner]:.1f} <= {grics['']:.1f}, noise {np.sqrt(sigma_sq):.2g} px)"
    )
    if winner == "pure rotation":
        return (winner, detail)
    return (winner, detail, h, front[close])


def _planar_essential(estimator, selected, threshold_px, fail_mask, honesty, found):
    """The result of a planar scene: the decompositions of the homography, ranked.

    Each physically valid decomposition (points in front of both cameras) is scored by the
    pairs its essential matrix explains (within the threshold, in front). On a planar scene
    the two best explain the same pairs; points off the plane decide between them. The
    decision is a sign test: of the pairs that one explains and the other does not, the
    best must hold so many that a fair coin would give as many with probability below
    ``_PLANAR_SIGN_LEVEL``; otherwise the ambiguity stands and ``success`` is False.
    ``found`` is the RANSAC result (E, pose, inliers), kept when its pose is the best
    candidate's (it is fitted to every inlier, off the plane too).
    """
    _, detail, h, near = selected
    rays1, rays2, focal = estimator.rays1, estimator.rays2, estimator.focal_px
    decomposition = decompose_homography(h, np.diag([focal, focal, 1.0]))
    scored = []
    for index in range(decomposition.num_solutions):
        rotation = np.asarray(decomposition.cams2_from_cam1.rotation[index])
        translation = np.asarray(decomposition.cams2_from_cam1.translation[index])
        norm = float(np.linalg.norm(translation))
        if not norm > 1e-12:
            continue
        translation = translation / norm
        pose = Pose._trusted(rotation.copy(), translation.copy(), CAM2_FROM_CAM1)
        errors = estimator.squared_errors(essential_from_pose(pose)[None])[0]
        mask = errors < threshold_px**2
        idx = np.flatnonzero(mask)
        _, valid = triangulate_rays(rays1[idx], rays2[idx], rotation, translation, "midpoint")
        mask[idx] = valid
        if np.count_nonzero(mask) == 0:
            continue
        scored.append((pose, mask))
    scored.sort(key=lambda item: -int(np.count_nonzero(item[1])))
    if not scored:
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"a planar scene ({detail}) whose homography has no decomposition "
            "with points in front of both cameras",
            degeneracy="planar",
            **honesty,
        )
    total = float(np.count_nonzero(scored[0][1]))
    candidates = tuple((pose, float(np.count_nonzero(m)) / total) for pose, m in scored[:2])
    decided = len(scored) == 1
    if not decided:
        only_best = int(np.count_nonzero(scored[0][1] & ~scored[1][1]))
        only_second = int(np.count_nonzero(scored[1][1] & ~scored[0][1]))
        tail = _log_binomial_half_tail(only_best, only_best + only_second)
        decided = tail < np.log(_PLANAR_SIGN_LEVEL)
    if not decided:
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"a planar scene ({detail}): two relative poses explain it (the "
            "two-fold ambiguity of a homography; no points off the plane "
            "decide), see candidates",
            degeneracy="planar",
            candidates=candidates,
            **honesty,
        )
    best_pose, best_mask = scored[0]
    essential, pose, mask = found
    if np.count_nonzero(mask) < np.count_nonzero(best_mask):
        # The search stopped at the other candidate, or short of the plane: refit from the best.
        essential, mask = _final_essential(
            estimator, essential_from_pose(best_pose), best_mask, threshold_px
        )
        inliers = np.flatnonzero(mask)
        recovered = _recover_from_rays(essential, rays1[inliers], rays2[inliers])
        if not recovered.success or (
            float(recovered.cam2_from_cam1.rotation_angle_to(best_pose))
            > np.radians(_PLANAR_AGREE_DEG)
        ):
            essential, pose, mask = essential_from_pose(best_pose), best_pose, best_mask
        else:
            pose = recovered.cam2_from_cam1
            mask = mask.copy()
            mask[inliers] = recovered.in_front
    if np.count_nonzero(mask) <= EssentialEstimator.sample_size:
        return EssentialResult(
            None,
            None,
            fail_mask,
            False,
            f"a planar scene ({detail}) whose best relative pose leaves "
            f"{int(np.count_nonzero(mask))} inliers",
            degeneracy="planar",
            candidates=candidates,
            **honesty,
        )
    return EssentialResult(
        essential, pose, mask, True, degeneracy="planar", candidates=candidates, **honesty
    )


# The sign test of a planar scene's two candidates, and the angle within which a refit from the
# best candidate must stay to be reported instead of it (fitted to all inliers, it is the more
# accurate).
_PLANAR_SIGN_LEVEL = 1e-3
_PLANAR_AGREE_DEG = 2.0


def _log_binomial_half_tail(k: int, n: int) -> float:
    """``log P(X >= k)`` for ``X ~ Binomial(n, 1/2)``."""
    if k <= 0:
        return 0.0
    j = np.arange(k, n + 1)
    logs = [math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) for i in j]
    logs = np.array(logs) - n * math.log(2.0)
    top = float(logs.max())
    return top + math.log(float(np.sum(np.exp(logs - top))))


# The start of the final fit: RANSAC's local optimization descends from one hypothesis, drawn
# with outliers; on a flat valley of the Sampson cost its basin can hold a pose degrees from the
# one of least cost on the same data. _FINAL_STARTS minimal samples of the inliers (nearly all
# all-inlier) give other starts; the _FINAL_DESCENTS of least MSAC cost are refitted to their
# inliers (_DESCENT_ROUNDS times), and the one of least MSAC cost is kept (never worse than
# RANSAC's). On 500 seeded problems of bench_robustness, E's wrong successes went from 14 to 6;
# 2 descents of 1 round left 10.
_FINAL_STARTS = 10
_FINAL_DESCENTS = 3
_DESCENT_ROUNDS = 2


def _best_start(estimator, model, mask, threshold_px, rng, refit):
    """``(model, mask)``: RANSAC's model or a refitted sample of its inliers, whichever scores best.

    ``refit(model, indices)`` fits a model to the pairs ``indices`` (None when it cannot). Costs
    are taken on the pairs within ``_FINAL_SUPPORT`` thresholds of RANSAC's model (the others
    cost every candidate near it the same).
    """
    t2 = threshold_px**2
    inliers = np.flatnonzero(mask)
    m = estimator.sample_size
    if len(inliers) <= m:
        return model, mask
    near = np.flatnonzero(estimator.squared_errors(model[None])[0] < _FINAL_SUPPORT**2 * t2)
    keys = rng.random((_FINAL_STARTS, len(inliers)))
    models, counts = estimator.solve(inliers[np.argpartition(keys, m, axis=1)[:, :m]])
    candidates = np.concatenate([models[s, :c] for s, c in enumerate(counts)] + [model[None]])
    _, costs = estimator.score(candidates, near, t2)
    best, best_cost = model, float(costs[-1])
    for candidate in candidates[np.argsort(costs[:-1], kind="stable")[:_FINAL_DESCENTS]]:
        for _ in range(_DESCENT_ROUNDS):
            support = near[estimator.squared_errors(candidate[None], near)[0] < t2]
            candidate = refit(candidate, support) if len(support) > m else None
            if candidate is None:
                break
        if candidate is None:
            continue
        cost = float(estimator.score(candidate[None], near, t2)[1][0])
        if cost < best_cost:
            best, best_cost = candidate, cost
    if best is model:
        return model, mask
    return best, estimator.squared_errors(best[None])[0] < t2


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
        refit = refine_essential(
            essential,
            estimator.rays1[near],
            estimator.rays2[near],
            iterations=_FINAL_ITERATIONS,
            weights=weights,
        )
        if refit is None:
            break
        essential = refit
        errors = estimator.squared_errors(refit[None])[0]
        if np.count_nonzero(errors < t2) >= _FINAL_KEEP * count:
            best = (refit, errors < t2)
    # Then least squares on the inliers alone: the soft weights leave the pairs just beyond
    # the threshold (outliers, mostly) a pull that a flat valley of the cost turns into degrees.
    essential, mask = best
    for _ in range(_FINAL_ROUNDS):
        inliers = np.flatnonzero(mask)
        refit = refine_essential(
            essential,
            estimator.rays1[inliers],
            estimator.rays2[inliers],
            iterations=_FINAL_ITERATIONS,
        )
        if refit is None:
            break
        errors = estimator.squared_errors(refit[None])[0]
        if np.count_nonzero(errors < t2) < _FINAL_KEEP * count:
            break
        essential, mask = refit, errors < t2
    return essential, mask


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


def _compiled_rays(camera, pixels):
    """``(rays, valid, intrinsics, has_skew)`` of a pinhole or Kannala-Brandt camera for the
    compiled recover_relative_pose: rays from its model, or for a pinhole without
    distortion empty rays and its (5,) intrinsics (the call fills the rays); None otherwise."""
    model = getattr(camera, "model", camera)
    spec = lens_spec(model)
    if spec is None or not np.isfinite(spec[1]).all():
        return None
    kind, params, extras = spec
    if kind == PINHOLE and extras[0] == 0:
        has_skew = bool(extras[1])
        intrinsics = np.zeros(5)
        intrinsics[: 5 if has_skew else 4] = params[: 5 if has_skew else 4]
        return np.empty((len(pixels), 3)), None, intrinsics, has_skew
    rays, valid = model.unproject(pixels, check_finite=False)
    rays, valid = np.asarray(rays, dtype=np.float64), np.asarray(valid, dtype=bool)
    if not valid.all():
        rays = np.where(valid[:, None], rays, np.array([0.0, 0.0, 1.0]))
    return np.ascontiguousarray(rays), valid, None, False


def _compiled_recover(essential, pixels1, pixels2, camera1, camera2, inlier_mask):
    """recover_relative_pose in one compiled call (epipolar/recover_pose.h), or None.

    Taken for float64 NumPy arguments, all finite, of the documented shapes and cameras
    that camera/lens.h computes; the generic path takes the rest (and raises its errors).
    tests/epipolar/test_compiled_recover.py holds the two paths to the same results.
    """
    kernels = _compiled.fast.epipolar
    if kernels is None:
        return None
    for array in (essential, pixels1, pixels2):
        if type(array) is not np.ndarray or array.dtype != np.float64:
            return None
    n = pixels1.shape[0] if pixels1.ndim == 2 else 0
    if essential.shape != (3, 3) or pixels1.shape != (n, 2) or pixels2.shape != (n, 2) or n < 1:
        return None
    if not (np.isfinite(essential).all() and np.isfinite(pixels1).all()):
        return None
    if not np.isfinite(pixels2).all():
        return None
    use = np.ones(n, dtype=bool)
    if inlier_mask is not None:
        use = np.asarray(inlier_mask, dtype=bool)
        if use.shape != (n,):
            return None
    pixels1, pixels2 = np.ascontiguousarray(pixels1), np.ascontiguousarray(pixels2)
    first, second = _compiled_rays(camera1, pixels1), _compiled_rays(camera2, pixels2)
    if first is None or second is None:
        return None
    for valid in (first[1], second[1]):
        if valid is not None:
            use = use & valid
    points, in_front = np.empty((n, 3)), np.empty(n, dtype=bool)
    rotation, translation = np.empty((3, 3)), np.empty(3)
    count = kernels.recover_relative_pose(
        np.ascontiguousarray(essential),
        pixels1,
        pixels2,
        first[0],
        second[0],
        np.ascontiguousarray(use),
        first[2],
        first[3],
        second[2],
        second[3],
        points,
        in_front,
        rotation,
        translation,
    )
    if count == 0:
        reason = (
            "no decomposition puts any point in front of both cameras"
            if use.any()
            else "no usable correspondence"
        )
        return RelativePoseResult(None, points, in_front, False, reason)
    pose = Pose._trusted(rotation, translation, CAM2_FROM_CAM1)
    return RelativePoseResult(pose, points, in_front, True)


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
    camera2 = camera1 if camera2 is None else camera2
    compiled = _compiled_recover(essential, pixels1, pixels2, camera1, camera2, inlier_mask)
    if compiled is not None:
        return compiled
    _, (e,), _ = as_float_arrays({"essential": (essential, "(3, 3)")}, xp=_backend.numpy_xp)
    p1, p2 = _pairs(pixels1, pixels2, 1, check_finite)
    rays1, ok1, _ = _camera_rays("camera1", camera1, p1)
    rays2, ok2, _ = _camera_rays("camera2", camera2, p2)
    use = ok1 & ok2
    if inlier_mask is not None:
        mask = np.asarray(inlier_mask, dtype=bool)
        if mask.shape != (len(p1),):
            raise shape_error("inlier_mask", f"({len(p1)},)", mask)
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

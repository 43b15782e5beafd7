"""Two-view model selection: does a homography or a rotation explain what E or F explains?

A planar scene or a pure rotation leaves F undetermined, and a pure rotation the
translation of E; the data then fits a model of lower dimension about as well. The
choice is Torr's GRIC (P. Torr, "An assessment of information criteria for motion model
selection", CVPR 1997), as in Pollefeys' and ORB-SLAM's initializers::

    GRIC = sum_i min(e_i^2 / sigma^2, lambda3 (r - d)) + lambda1 d n + lambda2 k

See docs/solvers.md, "Two-view model selection (GRIC)".
"""

from __future__ import annotations

import math

import numpy as np

from camgeo.epipolar.estimators import HomographyEstimator
from camgeo.robust._ransac import _log_binomial_tail, ransac

__all__ = [
    "gric",
    "noise_sigma_sq",
    "homography_sampson_sq",
    "fit_homography",
    "lower_homography",
    "fit_rotation",
    "off_model_evidence",
    "select_model",
]

# The pairs whose GRIC is compared: within this many thresholds of the general model.
SUPPORT = 3.0
# Torr's constants: lambda3 caps an outlier's cost at lambda3 (r - d).
_R = 4
_LAMBDA3 = 2.0
#: lambda1 of the comparison of E with a rotation
#: (docs/solvers.md, "Two-view model selection (GRIC)").
LAMBDA1_ROTATION = 2.0


def gric(
    errors_sq: np.ndarray, sigma_sq: float, d: int, k: int, lambda1: float = math.log(_R)
) -> float:
    """Torr's GRIC of squared manifold distances (n,), noise variance, dimension d, k params."""
    n = len(errors_sq)
    rho = np.minimum(errors_sq / sigma_sq, _LAMBDA3 * (_R - d))
    return float(np.sum(rho) + lambda1 * d * n + math.log(_R * max(n, 1)) * k)


def _chi2_1_cdf(x: float) -> float:
    return math.erf(math.sqrt(max(x, 0.0) / 2.0))


def noise_sigma_sq(errors_sq: np.ndarray, bound_sq: float) -> float:
    """The noise variance ``s`` of squared Sampson distances ``s chi^2(1)`` seen below a bound.

    Solves ``F(m / s) = F(bound_sq / s) / 2`` by bisection, with ``m`` the median of
    ``errors_sq`` (n,) and F the chi^2(1) CDF: the median of a chi-square truncated at the
    bound. When even ``s = bound_sq`` leaves the median too high (the errors look uniform
    below the bound: the noise is at least the bound's scale), returns ``bound_sq``.
    """
    m = float(np.median(errors_sq)) if len(errors_sq) else 0.0
    if not m > 0.0:
        return max(bound_sq * 1e-6, 1e-12)

    def excess(s):  # > 0 while s is too small
        return _chi2_1_cdf(m / s) - 0.5 * _chi2_1_cdf(bound_sq / s)

    lo, hi = m / 10.0, bound_sq
    if excess(hi) > 0.0:
        return bound_sq
    for _ in range(50):
        mid = math.sqrt(lo * hi)
        if excess(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def homography_sampson_sq(h: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Squared Sampson distances (n,) in R^4 of pairs (n, 2) to ``x2 ~ H x1``.

    The residual ``r = pi(H x1) - x2`` (2,) has the Jacobian ``[A, -I]`` in
    ``(x1, x2)``, ``A = d pi(H x1) / d x1``; the first-order distance is
    ``r^T (I + A A^T)^-1 r``. ``inf`` where ``H x1`` is at infinity.
    """
    hx = p1 @ h[:2, :2].T + h[:2, 2]
    w = p1 @ h[2, :2] + h[2, 2]
    ok = np.abs(w) > 1e-12
    w = np.where(ok, w, 1.0)
    u = hx / w[:, None]
    r = u - p2
    a = (h[None, :2, :2] - u[:, :, None] * h[None, 2:3, :2]) / w[:, None, None]  # (n, 2, 2)
    m = np.eye(2) + a @ np.swapaxes(a, 1, 2)
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    q = m[:, 1, 1] * r[:, 0] ** 2 - 2 * m[:, 0, 1] * r[:, 0] * r[:, 1] + m[:, 0, 0] * r[:, 1] ** 2
    return np.where(ok, q / det, np.inf)


def fit_homography(p1, p2, threshold_px, rng, seed=None):
    """A robust homography of pairs (n, 2), refitted to its inliers; None when none is found.

    LO-RANSAC on the transfer error at ``SUPPORT`` thresholds (the transfer error carries the
    noise of both images), then least-squares refits on the pairs of small Sampson distance.
    ``seed`` (indices, optional): the pairs near the general model. The search draws from
    them first (on a degenerate scene they are the plane's, so nearly all are inliers where
    the whole set may hold 90 % outliers), then from all pairs if that finds nothing; the
    refits take every pair near the homography either way.
    """
    if len(p1) < 5:
        return None
    estimator = HomographyEstimator(p1, p2)
    result = None
    if seed is not None and len(seed) >= 5:
        result = ransac(
            HomographyEstimator(p1[seed], p2[seed]),
            SUPPORT * threshold_px,
            max_iterations=300,
            require_confidence=False,
            rng=rng,
        )
    if result is None or result.model is None:
        result = ransac(
            estimator, SUPPORT * threshold_px, max_iterations=300, require_confidence=False, rng=rng
        )
    if result.model is None:
        return None
    h = result.model
    for _ in range(3):
        near = np.flatnonzero(homography_sampson_sq(h, p1, p2) < (SUPPORT * threshold_px) ** 2)
        if len(near) < 5:
            break
        refit = estimator.refine(h, near)
        if refit is None:
            break
        h = refit
    return h


def lower_homography(errors_general_sq, p1, p2, threshold_px, rng):
    """The homography that E or F is compared with, and what the comparison is on.

    ``errors_general_sq`` (n,): squared Sampson distances of the pairs (n, 2) ``p1``, ``p2``
    to the general model. The homography search is seeded by the pairs within ``SUPPORT``
    thresholds of it (:func:`fit_homography`). Returns None without a homography, else
    ``(h, errors_h (n,), close (n,) bool: near either model, sigma_sq)``, the noise variance
    estimated from the general model's near residuals (:func:`noise_sigma_sq`).
    """
    bound_sq = (SUPPORT * threshold_px) ** 2
    near = errors_general_sq < bound_sq
    h = fit_homography(p1, p2, threshold_px, rng, seed=np.flatnonzero(near))
    if h is None:
        return None
    errors_h = homography_sampson_sq(h, p1, p2)
    sigma_sq = noise_sigma_sq(errors_general_sq[near], bound_sq)
    return h, errors_h, near | (errors_h < bound_sq), sigma_sq


def fit_rotation(rays1, rays2, t_angle):
    """A rotation ``y2 = R y1`` of unit ray pairs (n, 3): Kabsch, refitted to the near pairs."""
    use = np.arange(len(rays1))
    rotation = np.eye(3)
    for _ in range(4):
        if len(use) < 3:
            break
        u, _, vt = np.linalg.svd(rays2[use].T @ rays1[use])
        d = np.sign(np.linalg.det(u @ vt))
        rotation = u @ np.diag([1.0, 1.0, d]) @ vt
        angle = np.linalg.norm(np.cross(rays1 @ rotation.T, rays2), axis=1)
        use = np.flatnonzero(angle < SUPPORT * t_angle)
    return rotation


# Off-model evidence: an inlier of E or F farther than OFF_MODEL thresholds from the homography
# (or the rotation) is off the plane (or shows parallax): noise puts a point of the plane there
# with probability exp(-OFF_MODEL^2 t^2 / (2 sigma^2)), below 1e-5 for t >= 2.5 sigma. Such
# points must be more than chance explains (an outlier falls within the threshold of E or F
# with the estimator's chance probability) at this level for E or F to stand.
OFF_MODEL = 2.0
OFF_MODEL_SIGMA = 5.0
_OFF_MODEL_LOG10_NFA = -2.0


def off_model_evidence(errors_general_sq, errors_low_sq, threshold_px, sigma_sq, p0, num_tests):
    """Whether inliers of the general model (E or F) far from the lower one prove it needed.

    ``errors_general_sq``, ``errors_low_sq`` (n,): squared Sampson distances of every pair to
    both models. Counts the inliers of the general model farther than ``OFF_MODEL``
    thresholds and ``OFF_MODEL_SIGMA`` noise levels (``sigma_sq``, for a threshold below the
    noise) from the lower one, and tests them against chance: ``num_tests`` times the
    probability that as many of the pairs far from the lower model fall within the threshold
    of the general one by chance (``p0`` each). GRIC weighs every pair alike, so a dominant
    plane with a few dozen points off it reads as planar; these points decide it is not (the
    sign of parallax that COLMAP's and ORB-SLAM's initializers look for).
    """
    far = _far(errors_low_sq, threshold_px, sigma_sq)
    count = int(np.count_nonzero(far & (errors_general_sq < threshold_px * threshold_px)))
    candidates = int(np.count_nonzero(far))
    if count < 2:
        return False
    p0 = min(max(float(p0), 1e-300), 1.0)
    log10_nfa = math.log10(max(num_tests, 1)) + _log_binomial_tail(
        count, candidates, p0
    ) / math.log(10.0)
    return log10_nfa <= _OFF_MODEL_LOG10_NFA


def _far(errors_low_sq, threshold_px, sigma_sq):
    """Pairs farther than ``OFF_MODEL`` thresholds and ``OFF_MODEL_SIGMA`` noise levels."""
    t2 = threshold_px * threshold_px
    return errors_low_sq > max(OFF_MODEL * OFF_MODEL * t2, OFF_MODEL_SIGMA**2 * sigma_sq)


def select_model(errors_general_sq, general, lower, close, threshold_px, sigma_sq, p0, num_tests):
    """The GRIC winner among a general model and lower ones: ``(name, grics)``, "" the general.

    ``errors_general_sq`` (n,) and, in ``lower``, ``{name: (errors_sq (n,), d, k)}`` are the
    squared distances of every pair to each model; ``general`` is its ``(d, k)``; the vote is
    on the pairs ``close`` (bool, n). Inliers of the general model far from every lower model
    that chance explains (:func:`off_model_evidence` fails: a few outliers that fell within
    the threshold) do not vote, so that they cannot outvote a plane. A lower winner stands
    unless the inliers far from it (and from the lower models with fewer parameters, its
    special cases) are more than chance explains.
    """

    def vote(use):
        grics = {"": gric(errors_general_sq[use], sigma_sq, *general, LAMBDA1_ROTATION)}
        for name, (errors, d, k) in lower.items():
            grics[name] = gric(errors[use], sigma_sq, d, k, LAMBDA1_ROTATION)
        return min(grics, key=grics.get), grics

    winner, grics = vote(close)
    lowest = np.minimum.reduce([errors for errors, _, _ in lower.values()])
    evidence = off_model_evidence(errors_general_sq, lowest, threshold_px, sigma_sq, p0, num_tests)
    if winner == "":
        chance = close & _far(lowest, threshold_px, sigma_sq)
        chance &= errors_general_sq < threshold_px * threshold_px
        if evidence or not chance.any():
            return winner, grics
        winner, grics = vote(close & ~chance)
        if winner == "":
            return winner, grics
    k = lower[winner][2]
    low = np.minimum.reduce([e for e, _, kk in lower.values() if kk <= k])
    if off_model_evidence(errors_general_sq, low, threshold_px, sigma_sq, p0, num_tests):
        return "", grics
    return winner, grics

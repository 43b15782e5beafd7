"""The RANSAC engine: vectorized hypotheses, MSAC scoring, early rejection, LO, adaptive stopping.

One loop serves every robust estimator of camgeo (absolute pose, and the essential,
fundamental and homography estimators of ``camgeo.epipolar``). What is specific to a
problem lives in an estimator that follows the :class:`Estimator` protocol
(``sample_size``, ``num_data``, ``solve``, ``squared_errors``; optionally ``refine``,
``score``, ``chance_inlier_probability``); the loop sees only index, model and
residual arrays. Methods: MSAC scoring, Capel's bail-out test (BMVC 2005), Lebeda et
al.'s LO-RANSAC, adaptive stopping at ``confidence``, and the a contrario test of
Moisan & Stival's ORSA where the estimator gives a chance inlier probability.

See docs/solvers.md, "The RANSAC engine" (the protocol with a sample estimator, the loop).
"""

from __future__ import annotations

import functools
import itertools
import math
import random
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from camgeo._results import Result
from camgeo._validation import as_rng, check_open_interval, check_positive
from camgeo.robust.sampling import draw_samples

__all__ = ["Estimator", "RansacResult", "achieved_confidence", "ransac", "required_iterations"]

#: The ``max_log10_nfa`` of camgeo's find_* estimators (NFA <= 0.01; see :func:`ransac`).
ESTIMATOR_MAX_LOG10_NFA = -2.0

# Batches: the first holds _FIRST_BATCH samples (before any model is known, the number
# needed is unknown); later ones hold the samples still needed, between _MIN_BATCH and
# _MAX_BATCH. Larger batches amortize the Python overhead of a batch (about 0.1 ms) but
# overshoot the stopping point by up to a batch.
_FIRST_BATCH = 64
_MIN_BATCH = 16
# Problems with at most this many distinct minimal samples are searched exhaustively.
_EXHAUSTIVE = 300
_MAX_BATCH = 512
# Early rejection: hypotheses are scored on growing prefixes of a random permutation of the
# data (these many points), and after each, those whose inlier count is below the ALPHA
# quantile of Binomial(points, w), w the best inlier ratio, are dropped. A hypothesis as
# good as the best survives the (at most four) tests with probability >= 1 - 4 ALPHA.
_CHECKPOINTS = (32, 128, 512, 2048)
_BAIL_OUT_ALPHA = 1e-3
# Hypotheses of one batch scored on all points, at most: the best on the subset.
_MAX_SURVIVORS = 16
# Local optimization: refits per new best, while the cost decreases; with a wide threshold,
# these many refits shrink it to the threshold before those.
_LO_ITERATIONS = 4
_LO_WIDE_ITERATIONS = 2
# A hypothesis with more inliers than any before it is not refitted when this fraction of its
# inliers are inliers of the last local optimization's model (it lies in the same basin).
_LO_SAME_BASIN = 0.95


@runtime_checkable
class Estimator(Protocol):
    """What the RANSAC engine needs of a problem.

    Each member, with a sample estimator: docs/solvers.md, "The RANSAC engine".
    """

    sample_size: int
    num_data: int

    def solve(self, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Models (S, K, *model_shape) and a mask (S, K) or counts (S,) for samples (S, m)."""
        ...

    def squared_errors(self, models: np.ndarray, indices: np.ndarray | None = None) -> np.ndarray:
        """Squared residuals (M, n) of the points ``indices`` (or all) under models (M, ...)."""
        ...


@dataclass(frozen=True, repr=False)
class RansacResult(Result):
    """What a RANSAC run found and why it stopped.

    Attributes
    ----------
    model : ndarray or None
        The best model (shape the estimator's ``model_shape``), after local
        optimization; None when ``success`` is False.
    inlier_mask : ndarray of bool, shape (N,)
        The points whose squared error under ``model`` is below the
        threshold squared (all False when ``success`` is False).
    num_inliers : int
        ``inlier_mask.sum()``.
    score : float
        The MSAC cost of ``model``, ``sum_i min(e_i^2, threshold^2)`` in the
        threshold's unit squared (lower is better; inf without a model).
    num_iterations : int
        Minimal samples drawn.
    num_models : int
        Hypotheses the minimal solver returned.
    num_degenerate : int
        Samples that gave no model (degenerate configurations), skipped.
    num_rejected : int
        Hypotheses dropped early, on the subset, without a full score.
    num_local_optimizations : int
        Refits of the local optimization that lowered the cost.
    stop_reason : str
        ``"confidence"`` (enough samples for the requested confidence) or
        ``"max_iterations"``.
    success : bool
        A model was found, with at least ``min_inliers`` inliers, its
        consensus is significant against chance (``log10_nfa <= max_log10_nfa``,
        0 by default, where
        the estimator gives the chance inlier probability) and the search
        reached its confidence (``confidence`` at least the one asked for,
        where ``require_confidence``).
    reason : str
        Why ``success`` is False ("" when it is True).
    log10_nfa : float
        log10 of the a-contrario *number of false alarms* of the best
        consensus (Moisan & Stival's ORSA, 2004; AC-RANSAC of Moulon et al.,
        2012): the expected number of hypotheses, among the ``num_models``
        tested, that would have as many inliers as the best one (counted on
        the hypothesis as the solver returned it) if every data point were
        an outlier spread over the image, ``(N - m) * num_models *
        P(Binomial(N - m, p0) >= k - m)`` (ORSA's factor ``N - m`` for the
        count read off the data) with ``p0`` the estimator's chance inlier
        probability. At most 0 (NFA <= 1): chance does not explain the
        consensus; the lower, the more significant. NaN where the estimator
        gives no chance probability; ``inf`` without a model.
    confidence : float
        The probability, under RANSAC's sampling model, that at least one
        of the ``num_iterations`` samples drawn held only inliers of the
        returned model: ``1 - (1 - P)^num_iterations`` with ``P = prod_{i<m}
        (k - i) / (N - i)`` for its k inliers of N (the stopping rule read
        backwards). Below the requested confidence, a better model may have
        been missed. 0 without a model.
    """

    model: np.ndarray | None
    inlier_mask: np.ndarray
    num_inliers: int
    score: float
    num_iterations: int
    num_models: int
    num_degenerate: int
    num_rejected: int
    num_local_optimizations: int
    stop_reason: str
    success: bool
    reason: str
    log10_nfa: float = math.nan
    confidence: float = 0.0

    def _repr_fields(self) -> str:
        return (
            f"inliers={self.num_inliers}/{self.inlier_mask.size}, "
            f"score={self.score:.6g}, iterations={self.num_iterations}, "
            f"models={self.num_models}, degenerate={self.num_degenerate}, "
            f"rejected_early={self.num_rejected}, lo={self.num_local_optimizations}, "
            f"stop_reason={self.stop_reason!r}, log10_nfa={self.log10_nfa:.3g}, "
            f"confidence={self.confidence:.3g}"
        )


def required_iterations(
    num_inliers: int, num_data: int, sample_size: int, confidence: float
) -> float:
    """Samples needed to draw one all-inlier sample with probability ``confidence``.

    ``log(1 - confidence) / log(1 - P)`` with ``P = prod_{i<m} (k - i) / (N - i)``
    the probability that a sample of m distinct points holds only inliers (k
    of N). Returns ``inf`` when ``k < m`` and 1 when every point is an inlier.

    Examples
    --------
    >>> round(required_iterations(500, 1000, 3, 0.9999))  # 50 % outliers, P3P
    69
    """
    k, n, m = int(num_inliers), int(num_data), int(sample_size)
    if k < m:
        return math.inf
    p_good = 1.0
    for i in range(m):
        p_good *= (k - i) / (n - i)
    if p_good >= 1.0:
        return 1.0
    if p_good <= 0.0:
        return math.inf
    return math.log1p(-confidence) / math.log1p(-p_good)


def achieved_confidence(num_inliers: int, num_data: int, sample_size: int, samples: int) -> float:
    """The probability that ``samples`` minimal samples held one all-inlier sample.

    ``1 - (1 - P)^samples`` with ``P = prod_{i<m} (k - i) / (N - i)``: the
    inverse of :func:`required_iterations`. 0 when ``k < m``.

    Examples
    --------
    >>> round(achieved_confidence(500, 1000, 3, 69), 4)  # 50 % outliers, P3P
    0.9999
    """
    k, n, m = int(num_inliers), int(num_data), int(sample_size)
    if k < m or samples <= 0:
        return 0.0
    p_good = 1.0
    for i in range(m):
        p_good *= (k - i) / (n - i)
    if p_good >= 1.0:
        return 1.0
    return -math.expm1(samples * math.log1p(-p_good))


def ransac(
    estimator: Any,
    threshold: float,
    *,
    confidence: float = 0.9999,
    max_iterations: int = 10_000,
    min_iterations: int = 0,
    min_inliers: int | None = None,
    local_optimization: bool = True,
    early_rejection: bool = True,
    lo_threshold_factor: float = 1.0,
    lo_inner_samples: int = 0,
    require_confidence: bool = True,
    max_log10_nfa: float = 0.0,
    rng: Any = None,
) -> RansacResult:
    """Find the model most data agree with, robustly to outliers (LO-MSAC).

    Parameters
    ----------
    estimator : Estimator
        The problem: data, minimal solver, residuals (the protocol of the
        docs/solvers.md, "The RANSAC engine").
    threshold : float
        Inlier threshold, > 0, in the unit of the estimator's residuals
        (pixels for the pose and epipolar estimators).
    confidence : float
        In (0, 1): the probability with which the loop wants to have drawn
        one all-inlier sample before it stops.
    max_iterations : int
        Most minimal samples drawn, >= 1.
    min_iterations : int
        Fewest minimal samples drawn, >= 0 (the loop never stops earlier).
    min_inliers : int, optional
        Fewest inliers of a successful model; default ``sample_size + 1``
        (support beyond the sample itself).
    local_optimization : bool
        Refit each new best model to its inliers (needs ``estimator.refine``).
    early_rejection : bool
        Drop hypotheses that fail the bail-out test on a subset before
        scoring them on every point.
    lo_threshold_factor : float
        >= 1. Above 1, the local optimization starts from the points within
        this many thresholds and shrinks that to the threshold.
    lo_inner_samples : int
        >= 0. Minimal samples of the local optimization's inner RANSAC (0: none).
    require_confidence : bool
        A run that stops at ``max_iterations`` before reaching ``confidence``
        is no success (default); False reports it as one anyway.
    max_log10_nfa : float
        The most ``log10_nfa`` of a success (default 0: ORSA's NFA <= 1).
    rng : numpy.random.Generator, int or None
        The randomness; a seed reproduces the run.

    Returns
    -------
    RansacResult
        The model, its inliers, the counts of the run and why it stopped.
        Degenerate data (every sample degenerate, all points outliers, too
        few inliers) gives ``success=False`` and a ``reason``, never an
        exception.

    Raises
    ------
    ValueError
        A threshold <= 0, a confidence outside (0, 1), iteration counts out
        of range, or an estimator with fewer data points than a sample needs.
    TypeError
        An estimator without the protocol's members.

    See docs/solvers.md, "ransac" and "The RANSAC engine".
    """
    if not isinstance(estimator, Estimator):
        raise TypeError(
            "estimator must have sample_size, num_data, solve(samples) and "
            f"squared_errors(models, indices); got {type(estimator).__name__}"
        )
    threshold = check_positive("threshold", threshold)
    confidence = check_open_interval("confidence", confidence, 0.0, 1.0)
    max_iterations = _check_count("max_iterations", max_iterations, minimum=1)
    min_iterations = _check_count("min_iterations", min_iterations, minimum=0)
    m, n = int(estimator.sample_size), int(estimator.num_data)
    if not 1 <= m <= n:
        raise ValueError(
            f"estimator must have num_data >= sample_size; got num_data={n}, sample_size={m}"
        )
    min_inliers = m + 1 if min_inliers is None else _check_count("min_inliers", min_inliers, 1)
    lo_threshold_factor = float(lo_threshold_factor)
    if not lo_threshold_factor >= 1.0:
        raise ValueError(f"lo_threshold_factor must be >= 1; got {lo_threshold_factor}")
    lo_options = (lo_threshold_factor, _check_count("lo_inner_samples", lo_inner_samples, 0))
    search = _Search(
        estimator,
        threshold,
        refine=getattr(estimator, "refine", None) if local_optimization else None,
        lo_options=lo_options,
        early_rejection=early_rejection,
        rng=as_rng(rng),
    )
    search.run(confidence, max_iterations, min_iterations)
    return search.result(
        confidence,
        max_iterations,
        min_iterations,
        min_inliers=min_inliers,
        max_log10_nfa=float(max_log10_nfa),
        require_confidence=require_confidence,
    )


class _Search:
    """One LO-MSAC search: the best model so far and the counts of the run."""

    def __init__(self, estimator, threshold, *, refine, lo_options, early_rejection, rng):
        self.estimator = estimator
        self.m, self.n = int(estimator.sample_size), int(estimator.num_data)
        self.threshold = threshold
        self.t2 = threshold * threshold
        self.refine = refine
        self.lo_options = lo_options
        self.early_rejection = early_rejection
        self.rng = rng
        score_fn = getattr(estimator, "score", None)
        if score_fn is None:
            score_fn = functools.partial(_score_from_errors, estimator)
        self.score_fn = score_fn
        chance = getattr(estimator, "chance_inlier_probability", None)
        self.p0 = None if chance is None else min(max(float(chance(threshold)), 0.0), 1.0)
        self.order = rng.permutation(self.n)
        self.best_model: np.ndarray | None = None
        self.best_score = math.inf
        self.best_mask = np.zeros(self.n, dtype=bool)
        self.best_count = 0
        # The most inliers of a hypothesis as the solver returned it: what decides when to
        # run the local optimization, and the reference of the early rejection (raw
        # hypotheses are compared with raw hypotheses; a refitted model has more inliers
        # than any of them).
        self.best_raw_count = 0
        self.lo_mask = None  # the inliers of the last local optimization's result
        self.needed = math.inf
        self.drawn = self.num_models = self.num_degenerate = 0
        self.num_rejected = self.num_lo = 0
        self.exhaustive = False

    def run(self, confidence: float, max_iterations: int, min_iterations: int) -> None:
        """Draw batches of minimal samples until the stopping rule holds."""
        n, m = self.n, self.m
        total = math.comb(n, m)
        if total <= min(_EXHAUSTIVE, max_iterations):
            # A small problem: every sample once, in a random order; the search is complete.
            samples = np.array(list(itertools.combinations(range(n), m)), dtype=np.int64)
            samples = samples[self.rng.permutation(total)]
            for start in range(0, total, _MAX_BATCH):
                self._draw(samples[start : start + _MAX_BATCH], confidence)
            self.exhaustive = True
            return
        while self.drawn < max_iterations and (
            self.drawn < min_iterations or self.drawn < self.needed
        ):
            if self.best_model is None:
                size = _FIRST_BATCH
            else:
                wanted = math.ceil(max(self.needed, min_iterations)) - self.drawn
                size = min(max(wanted, _MIN_BATCH), _MAX_BATCH)
            size = min(size, max_iterations - self.drawn)
            self._draw(draw_samples(self.rng, n, m, size), confidence)

    def _draw(self, samples: np.ndarray, confidence: float) -> None:
        """Solve, score and consider one batch of samples (S, m)."""
        self.drawn += len(samples)
        hypotheses, degenerate = _valid_models(self.estimator, samples)
        self.num_degenerate += degenerate
        self.num_models += len(hypotheses)
        if len(hypotheses) == 0:
            return
        if self.early_rejection:
            hypotheses, dropped = _bail_out(
                self.score_fn, hypotheses, self.order, self.best_raw_count, self.n, self.t2
            )
            self.num_rejected += dropped
            if len(hypotheses) == 0:
                return
        if self._consider(hypotheses):
            self.best_count = int(np.count_nonzero(self.best_mask))
            self.needed = required_iterations(self.best_count, self.n, self.m, confidence)

    def _consider(self, hypotheses: np.ndarray) -> bool:
        """Score a batch's hypotheses, refit the most promising; whether the best changed."""
        estimator, t2 = self.estimator, self.t2
        counts, scores = self.score_fn(hypotheses, None, t2)
        i = int(np.argmin(scores))
        changed = False
        if scores[i] < self.best_score:
            self.best_model, self.best_score = hypotheses[i], float(scores[i])
            self.best_mask = _inlier_mask(estimator, self.best_model, t2)
            changed = True
        # Local optimization of the hypothesis with the most inliers so far (PoseLib's rule:
        # a refitted best would otherwise shut out every raw hypothesis of a better basin).
        j = int(np.argmax(counts))
        if self.refine is not None and counts[j] > self.best_raw_count:
            if j == i and changed:
                mask_j = self.best_mask
            else:
                mask_j = _inlier_mask(estimator, hypotheses[j], t2)
            if not _same_basin(mask_j, self.lo_mask):
                changed |= self._optimize_locally(
                    hypotheses[j], int(counts[j]), float(scores[j]), mask_j
                )
        self.best_raw_count = max(self.best_raw_count, int(counts[j]))
        return changed

    def _optimize_locally(self, model, count: int, score: float, mask) -> bool:
        """The local optimization of ``model``; whether its result became the best."""
        # The wide refits and inner samples only for a hypothesis that chance cannot
        # explain: on data without structure they would fit a model to noise.
        options = self.lo_options
        if options != (1.0, 0) and self.p0 is not None:
            if _log10_nfa(count, self.n, self.m, self.p0, self.num_models) >= 0.0:
                options = (1.0, 0)
        model, lo_score, lo_mask, improved = _local_optimization(
            self.estimator,
            self.refine,
            model,
            score,
            mask,
            self.t2,
            options,
            self.rng,
            self.score_fn,
        )
        self.num_lo += improved
        self.lo_mask = lo_mask
        if lo_score < self.best_score:
            self.best_model, self.best_score, self.best_mask = model, lo_score, lo_mask
            return True
        return False

    def result(self, confidence: float, max_iterations: int, min_iterations: int, **rules):
        """The best model, or the reason it is no success, with the counts of the run."""
        outcome = SearchOutcome(
            self.best_model,
            self.best_mask,
            self.best_count,
            self.best_score,
            self.best_raw_count,
            self.drawn,
            self.num_models,
            self.num_degenerate,
            self.num_rejected,
            self.num_lo,
            self.exhaustive,
            self.needed,
            self.p0,
            self.m,
        )
        return outcome.result(confidence, max_iterations, min_iterations, **rules)


@dataclass(frozen=True)
class SearchOutcome:
    """What one search found and counted: the ``_Search`` loop's, or a compiled estimator's.

    ``p0`` is the chance inlier probability (None where the estimator gives none), ``m``
    the sample size; :meth:`result` applies the success rules and writes the reasons.
    """

    model: Any
    mask: np.ndarray
    count: int
    score: float
    raw_count: int
    drawn: int
    num_models: int
    num_degenerate: int
    num_rejected: int
    num_lo: int
    exhaustive: bool
    needed: float
    p0: float | None
    m: int

    def result(
        self,
        confidence: float,
        max_iterations: int,
        min_iterations: int,
        *,
        min_inliers: int,
        max_log10_nfa: float,
        require_confidence: bool,
    ) -> RansacResult:
        """The RansacResult: the best model, or the reason it is no success."""
        n, m, best_count = len(self.mask), self.m, self.count
        found = self.model is not None
        drawn_enough = self.exhaustive or (
            self.drawn >= self.needed and self.drawn >= min_iterations
        )
        stop_reason = "confidence" if drawn_enough else "max_iterations"
        log10_nfa = math.inf if not found else math.nan
        if found and self.p0 is not None:
            log10_nfa = _log10_nfa(self.raw_count, n, m, self.p0, self.num_models)
        reason = _failure(self, min_inliers, n, max_log10_nfa, log10_nfa)
        reached = 0.0
        if found:
            reached = 1.0 if self.exhaustive else achieved_confidence(best_count, n, m, self.drawn)
        if not reason and require_confidence and reached < confidence:
            reason = (
                f"the search stopped at max_iterations={max_iterations} before reaching its "
                f"confidence: with the best model's {best_count} inliers of {n}, an all-inlier "
                f"sample was drawn with probability {reached:.3g} (asked: {confidence:g}); "
                "a better model may exist (raise max_iterations)"
            )
        counts_kw = dict(
            num_iterations=self.drawn,
            num_models=self.num_models,
            num_degenerate=self.num_degenerate,
            num_rejected=self.num_rejected,
            num_local_optimizations=self.num_lo,
            stop_reason=stop_reason,
            log10_nfa=log10_nfa,
            confidence=reached,
        )
        if reason:
            no_inliers = np.zeros(n, dtype=bool)
            return RansacResult(
                None, no_inliers, 0, math.inf, success=False, reason=reason, **counts_kw
            )
        return RansacResult(
            self.model, self.mask, best_count, self.score, success=True, reason="", **counts_kw
        )


def compiled_seed(rng: Any) -> int:
    """A 64-bit seed for a compiled search (cpp/robust/random.h) from ``rng``.

    None draws one from Python's ``random`` (no Generator is built); a non-negative int is
    the seed itself, so that it reproduces the run; a Generator gives one draw.
    """
    if rng is None:
        return random.getrandbits(64)
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and rng >= 0:
        return int(rng) & (2**64 - 1)
    return int(as_rng(rng).integers(0, 2**63))


def _valid_models(estimator, samples: np.ndarray) -> tuple[np.ndarray, int]:
    """The models the solver gives for ``samples`` (S, m), and how many samples gave none."""
    models, valid = estimator.solve(samples)
    valid = np.asarray(valid)
    if valid.dtype != bool:
        valid = np.arange(models.shape[1]) < valid[:, None]
    return models[valid], int(np.count_nonzero(~valid.any(axis=1)))


# Helpers ------------------------------------------------------------------------------------


def _check_count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer; got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}; got {int(value)}")
    return int(value)


def _same_basin(mask, lo_mask):
    """Whether the inliers ``mask`` are nearly all (``_LO_SAME_BASIN``) inliers of the last
    local optimization's model: refitting them would land on that model again."""
    if lo_mask is None:
        return False
    count = int(np.count_nonzero(mask))
    return int(np.count_nonzero(mask & lo_mask)) >= _LO_SAME_BASIN * count


def _score_from_errors(estimator, models, indices, t2, bound=math.inf):
    """The protocol's ``score`` from ``squared_errors``: inlier counts and MSAC costs (M,)."""
    errors = estimator.squared_errors(models, indices)
    return np.count_nonzero(errors < t2, axis=1), np.sum(np.fmin(errors, t2), axis=1)


def _inlier_mask(estimator, model, t2):
    """The inliers (N,) bool of one model."""
    return estimator.squared_errors(np.asarray(model)[None])[0] < t2


def _bail_out(score_fn, hypotheses, order, best_count, n, t2):
    """Capel's bail-out test at growing checkpoints: the survivors, and how many were dropped.

    ``score_fn`` is the estimator's ``score`` (see the protocol); ``best_count`` is the inlier count
    of the best hypothesis so far (unrefined).
    """
    count = np.zeros(len(hypotheses), dtype=np.int64)
    partial = np.zeros(len(hypotheses))
    alive = np.arange(len(hypotheses))
    start = 0
    for stop in _checkpoints(best_count / n):
        stop = min(stop, n)
        block_counts, block_costs = score_fn(hypotheses[alive], order[start:stop], t2)
        count[alive] += block_counts
        partial[alive] += block_costs
        # The reference ratio: the best model's, or this batch's best on the points so far.
        w = max(best_count / n, int(count[alive].max()) / stop)
        alive = alive[count[alive] > _binomial_lower_quantile(stop, w, _BAIL_OUT_ALPHA)]
        start = stop
        if stop == n or len(alive) <= _MAX_SURVIVORS:
            break
    if len(alive) > _MAX_SURVIVORS:
        alive = alive[np.argpartition(partial[alive], _MAX_SURVIVORS - 1)[:_MAX_SURVIVORS]]
    return hypotheses[alive], len(hypotheses) - len(alive)


@functools.lru_cache(maxsize=1024)
def _checkpoints(w: float) -> tuple[int, ...]:
    """The checkpoints of the bail-out test for the best (unrefined) inlier ratio ``w``.

    ``_CHECKPOINTS``, with the first doubled while it is too short for the test to drop
    anything: a hypothesis as good as the best has no inlier among b points with
    probability ``(1 - w)^b``, which must be below ``_BAIL_OUT_ALPHA``. At 70 % outliers
    the raw ratio is near 0.12: 32 points test nothing, 64 drop most bad hypotheses.
    """
    first, rest = _CHECKPOINTS[0], _CHECKPOINTS[1:]
    if 0.0 < w < 1.0:
        needed = math.log(_BAIL_OUT_ALPHA) / math.log1p(-w)
        while first < needed and 2 * first < rest[0]:
            first *= 2
    return (first, *rest)


@functools.lru_cache(maxsize=4096)
def _binomial_lower_quantile(n: int, w: float, alpha: float) -> int:
    """The largest k with ``P(Binomial(n, w) <= k) < alpha`` (-1 when there is none)."""
    w = min(max(w, 1e-9), 1.0 - 1e-9)
    j = np.arange(n)
    log_pmf = n * math.log1p(-w) + np.concatenate(
        [[0.0], np.cumsum(np.log(n - j) - np.log(j + 1) + (math.log(w) - math.log1p(-w)))]
    )
    cdf = np.cumsum(np.exp(log_pmf))
    below = np.flatnonzero(cdf < alpha)
    return int(below[-1]) if len(below) else -1


def _local_optimization(estimator, refine, model, score, mask, t2, options, rng, score_fn):
    """Refit to the inliers while the MSAC cost decreases (Lebeda et al. 2012, LO').

    ``options`` is ``(factor, inner)``. With ``inner`` > 0, first an inner RANSAC: that
    many minimal samples drawn among the points within ``factor`` thresholds of the
    model, solved and scored on all points; the best of them (by MSAC cost) seeds the
    refits when it beats the model (Chum et al.'s LO-RANSAC). With ``factor`` > 1,
    the refits take the points within a threshold that shrinks from ``factor`` times
    the threshold to the threshold (Lebeda et al.'s iterative least squares), whatever
    their cost: from a rough model (a noisy or contaminated sample) the wide set holds
    more of the true inliers. The refits at the threshold itself stop when the cost
    stops decreasing. Returns the best model by MSAC cost, its cost and inliers, and
    how many refits lowered the cost.
    """
    factor, inner = options
    improved = 0
    current, current_errors = model, None
    if factor > 1.0 or inner > 0:
        current_errors = estimator.squared_errors(np.asarray(model)[None])[0]
    if inner > 0:
        pool = np.flatnonzero(current_errors < factor * factor * t2)
        m = estimator.sample_size
        if len(pool) > m:
            samples = pool[draw_samples(rng, len(pool), m, inner)]
            hypotheses, _ = _valid_models(estimator, samples)
            if len(hypotheses):
                _, costs = score_fn(hypotheses, None, t2, score)
                i = int(np.argmin(costs))
                if costs[i] < score:
                    current = hypotheses[i]
                    current_errors = estimator.squared_errors(current[None])[0]
                    model, score, mask = current, float(costs[i]), current_errors < t2
                    improved += 1
    steps = _LO_ITERATIONS if factor <= 1.0 else _LO_ITERATIONS + _LO_WIDE_ITERATIONS
    for step in range(steps):
        k = max(factor + (1.0 - factor) * step / max(_LO_WIDE_ITERATIONS, 1), 1.0)
        wide = k > 1.0
        if wide:
            inliers = np.flatnonzero(current_errors < k * k * t2)
        else:
            current, inliers = model, np.flatnonzero(mask)
        if len(inliers) <= estimator.sample_size:
            break
        candidate = refine(current, inliers)
        if candidate is None:
            break
        candidate = np.asarray(candidate)
        errors = estimator.squared_errors(candidate[None])[0]
        candidate_score = float(np.sum(np.fmin(errors, t2)))
        current, current_errors = candidate, errors
        if candidate_score < score:
            model, score, mask = candidate, candidate_score, errors < t2
            improved += 1
        elif not wide:
            break
    return model, score, mask, improved


def _failure(
    outcome: SearchOutcome, min_inliers: int, n: int, max_log10_nfa: float, log10_nfa: float
) -> str:
    """Why the best model is not a success ("" when it is one); ``log10_nfa`` is that of
    its ``raw_count`` (:func:`_log10_nfa`).

    The test against chance counts ``raw_count``, the most inliers of a hypothesis as the
    solver returned it: the ``num_models`` tests are of those; a refit to the inliers of
    one of them is no new test, and on structureless data it gains inliers by fitting
    the noise (a 7-point model refitted to the ~10 points that one of 20,000 hypotheses
    explains by chance explains ~18 of 300).
    """
    if outcome.model is None:
        return "no minimal sample gave a model: every sample was degenerate"
    count, raw_count, p0 = outcome.count, outcome.raw_count, outcome.p0
    if count < min_inliers:
        return f"the best model has {count} inliers; at least {min_inliers} needed"
    if p0 is not None:
        num_models = outcome.num_models
        if log10_nfa > max_log10_nfa:
            return (
                f"the best hypothesis' {raw_count} inliers of {n} are what chance gives: "
                f"{num_models} models tested with a chance inlier probability of {p0:.3g} "
                f"would give one as good {10.0 ** min(log10_nfa, 300.0):.3g} times"
            )
    return ""


def _log10_nfa(count: int, n: int, m: int, p0: float, num_models: int) -> float:
    """log10 of the number of false alarms: ``(n - m) x models x P(Binomial(n - m, p0) >=
    count - m)``.

    The tests are the models tried, each at every count of inliers it could have been
    reported with (ORSA's factor ``n - m``, Moisan & Stival 2004: the count is read
    off the data, not fixed before): the union bound over them all makes ``NFA <= eps`` a
    false alarm on pure noise with probability at most ``eps`` (without the factor, 7 of 100
    chance-only problems of the robustness suite reached NFA <= 1).
    """
    if p0 >= 1.0:
        return math.inf
    if p0 <= 0.0:
        return -math.inf
    log_tail = _log_binomial_tail(count - m, n - m, p0)
    tests = max(num_models, 1) * max(n - m, 1)
    return math.log10(tests) + log_tail / math.log(10.0)


# The binomial tail past its mode: the most terms summed one by one, and the relative size of
# the rest at which the sum stops (below the rounding of the total).
_TAIL_TERMS, _TAIL_EPS = 64, 1e-17


def _log_binomial_tail(k: int, n: int, p: float) -> float:
    """``log P(X >= k)`` for ``X ~ Binomial(n, p)``, exact in log space (no underflow).

    The terms ``C(n, j) p^j (1 - p)^(n - j)`` for ``j = k..n`` follow from the
    first by the ratio ``(n - j) / (j + 1) * p / (1 - p)``; a log-sum-exp adds
    them. O(n - k), and no SciPy import (``scipy.stats`` takes half a second). At or past
    the mode (``k >= (n + 1) p``, the usual case of a consensus tested against chance) the
    ratios are below 1 and fall, so the terms after one of ratio ``r`` sum to less than
    ``r / (1 - r)`` times it: the sum stops where that is below double precision, after a
    few terms, without NumPy.
    """
    if k <= 0:
        return 0.0
    if k > n:
        return -math.inf
    first = (
        math.lgamma(n + 1)
        - math.lgamma(k + 1)
        - math.lgamma(n - k + 1)
        + k * math.log(p)
        + (n - k) * math.log1p(-p)
    )
    if k >= (n + 1) * p:
        odds, total, term = p / (1.0 - p), 1.0, 1.0
        for j in range(k, min(n, k + _TAIL_TERMS)):
            ratio = (n - j) / (j + 1) * odds
            term *= ratio
            total += term
            if term * ratio < _TAIL_EPS * total * (1.0 - ratio):
                return first + math.log(total)
        if k + _TAIL_TERMS >= n:
            return first + math.log(total)
    j = np.arange(k, n)
    ratios = np.log(n - j) - np.log(j + 1) + (math.log(p) - math.log1p(-p))
    logs = first + np.concatenate([[0.0], np.cumsum(ratios)])
    top = float(logs.max())
    return top + math.log(float(np.sum(np.exp(logs - top))))

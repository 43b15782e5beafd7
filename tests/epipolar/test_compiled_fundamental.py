"""The compiled find_fundamental_matrix (camgeo._core.epipolar) against the generic path.

For NumPy float64 pixels the search, the best start and the final 8-point fit run in one
compiled call (cpp/epipolar/find_fundamental.h); inside ``_compiled.references()`` the same
call takes the Python loop of camgeo.robust.ransac on the NumPy references. The two draw
different samples, so they are held to each other where the problem decides the answer: where
two generic runs of different seeds agree (success, reason), the compiled run must agree
with them, with the same inliers up to a few pairs at the threshold and (from 40 pairs) an F that
explains them as well (the final F is one of several equally good fits of them: the 8-point refit,
or a refitted minimal sample where that scores lower; on exact data it is the same F).
Degenerate and edge cases (repeats, noise, few iterations) give the same outcome; errors
for bad input are the same.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.epipolar import find_fundamental_matrix, sampson_distance
from camgeo.testing import make_two_view_problem

_DEGENERACIES = ("none", "none", "planar", "pure_rotation")


def _generic(*args, **kwargs):
    with _compiled.references():
        return find_fundamental_matrix(*args, **kwargs)


def _words(reason: str) -> str:
    """A reason with its numbers masked: the searches' counts differ."""
    return re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", reason)


def _outcome(result):
    return result.success, _words(result.reason), result.degeneracy


def _rms_sampson(result, p1, p2, mask):
    distances = np.asarray(sampson_distance(result.fundamental, p1, p2))
    return float(np.sqrt(np.mean(distances[mask] ** 2)))


def _problem(seed):
    rng = np.random.default_rng(seed)
    num_points = int(rng.choice([7, 8, 9, 12, 20, 40, 100, 300]))
    outliers = float(rng.choice([0.0, 0.2, 0.5, 0.8]))
    if num_points * (1.0 - outliers) < 10:
        outliers = 0.0
    noise = float(rng.choice([0.0, 0.3, 1.0]))
    problem = make_two_view_problem(
        seed,
        num_points=max(num_points, 8),
        outlier_ratio=outliers,
        noise_px=noise,
        degeneracy=_DEGENERACIES[seed % len(_DEGENERACIES)],
    )
    return problem.pixels1, problem.pixels2, max(1.0, 2.5 * noise)


@pytest.mark.parametrize("seed", range(60))
def test_random_problems_match_the_generic_path(seed):
    p1, p2, threshold = _problem(seed)
    slow = _generic(p1, p2, threshold_px=threshold, rng=seed)
    other = _generic(p1, p2, threshold_px=threshold, rng=seed + 7919)
    fast = find_fundamental_matrix(p1, p2, threshold_px=threshold, rng=seed)
    assert (fast.ransac is None) == (slow.ransac is None)
    if _outcome(slow) != _outcome(other):
        # The answer depends on the samples drawn; a third draw, the compiled one, may
        # differ. It must still be one of the generic path's kinds of outcome.
        assert _words(fast.reason) in {_words(slow.reason), _words(other.reason)} or (
            fast.degeneracy in {slow.degeneracy, other.degeneracy} and not fast.success
        )
        return
    assert _outcome(fast) == _outcome(slow), (fast.reason, slow.reason)
    if fast.success and len(p1) >= 40:  # below, seven-point fits of a few pairs vary widely
        mask = slow.inlier_mask
        differ = int(np.count_nonzero(fast.inlier_mask != mask))
        assert differ <= 2 + 0.1 * np.count_nonzero(mask)
        fast_rms, slow_rms = (_rms_sampson(r, p1, p2, mask) for r in (fast, slow))
        assert fast_rms <= 1.15 * slow_rms + 1e-9
    if fast.success:
        assert fast.log10_nfa <= -2 and fast.confidence >= 0.9999


def test_the_random_problems_are_decided_mostly():
    """The comparison above is not vacuous: most of its problems are decided."""
    decided = 0
    for seed in range(0, 60, 3):
        p1, p2, threshold = _problem(seed)
        a = _generic(p1, p2, threshold_px=threshold, rng=seed)
        b = _generic(p1, p2, threshold_px=threshold, rng=seed + 7919)
        decided += _outcome(a) == _outcome(b)
    assert decided >= 15


def test_exact_data_gives_the_same_fundamental_matrix():
    problem = make_two_view_problem(3, num_points=50, noise_px=0.0)
    fast = find_fundamental_matrix(problem.pixels1, problem.pixels2, rng=0)
    slow = _generic(problem.pixels1, problem.pixels2, rng=0)
    assert fast.success and slow.success and fast.inlier_mask.all()
    sign = np.sign(np.sum(fast.fundamental * slow.fundamental))
    np.testing.assert_allclose(sign * fast.fundamental, slow.fundamental, atol=1e-9)


def _degenerate_cases():
    rng = np.random.default_rng(4)
    good = make_two_view_problem(4, num_points=40, noise_px=0.3)
    p1, p2 = good.pixels1, good.pixels2
    noise = rng.uniform([0, 0], [640, 480], (2, 60, 2))
    line = np.stack([np.linspace(0, 600, 30), np.linspace(10, 400, 30)], axis=1)
    return {
        "identical": (p1, p1.copy(), {}),
        "noise": (noise[0], noise[1], {}),
        "eight-random": (noise[0][:8], noise[1][:8], {}),
        "collinear": (line, line[::-1] + 3.0, {}),
        "repeated": (np.repeat(p1[:4], 5, axis=0), np.repeat(p2[:4], 5, axis=0), {}),
        "one-iteration": (
            np.where(np.arange(40)[:, None] < 20, noise[0][:40], p1),
            p2,
            dict(max_iterations=1),
        ),
        "tight": (p1, p2, dict(threshold_px=0.01)),
        "planar": (*_plane(), {}),
        "pure-rotation": (*_rotation(), {}),
    }


def _plane():
    problem = make_two_view_problem(8, num_points=80, noise_px=0.5, degeneracy="planar")
    return problem.pixels1, problem.pixels2


def _rotation():
    problem = make_two_view_problem(9, num_points=80, noise_px=0.5, degeneracy="pure_rotation")
    return problem.pixels1, problem.pixels2


@pytest.mark.parametrize("name", sorted(_degenerate_cases()))
def test_degenerate_cases_match_the_generic_path(name):
    p1, p2, kwargs = _degenerate_cases()[name]
    fast = find_fundamental_matrix(p1, p2, rng=1, **kwargs)
    slow = _generic(p1, p2, rng=1, **kwargs)
    assert fast.success == slow.success, (fast.reason, slow.reason)
    assert _words(fast.reason) == _words(slow.reason)
    assert fast.degeneracy == slow.degeneracy
    np.testing.assert_array_equal(fast.inlier_mask, slow.inlier_mask)


def test_non_finite_pixels_take_the_generic_path():
    """Unchecked NaN pixels are left to the Python loop (on the kernels): a failure, not a crash."""
    problem = make_two_view_problem(5, num_points=40, noise_px=0.3)
    p1 = problem.pixels1.copy()
    p1[0] = np.nan
    result = find_fundamental_matrix(p1, problem.pixels2, rng=0, check_finite=False)
    assert not result.success and result.reason


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(threshold_px=0.0),
        dict(threshold_px=-1.0),
        dict(confidence=1.0),
        dict(max_iterations=0),
        dict(max_iterations=2.5),
        dict(max_iterations=True),
        dict(rng="nope"),
    ],
)
def test_bad_arguments_raise_as_the_generic_path(kwargs):
    problem = make_two_view_problem(2, num_points=30, outlier_ratio=0.3)

    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            find_fundamental_matrix(problem.pixels1, problem.pixels2, **kwargs)
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast


@pytest.mark.parametrize(
    "pixels",
    [np.zeros((7, 2)), np.zeros((9, 3)), np.full((9, 2), np.inf), np.zeros((0, 2))],
    ids=["seven", "three-columns", "infinite", "empty"],
)
def test_bad_pixels_raise_as_the_generic_path(pixels):
    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            find_fundamental_matrix(pixels, pixels.copy(), rng=0)
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast

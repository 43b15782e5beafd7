"""The compiled find_fundamental_matrix (camgeo._core.epipolar) against the generic path.

For NumPy float64 pixels all of it after the argument checks (the search, the best start, the
final 8-point fit, the distinct pairs, the GRIC planar test) runs in one compiled call
(cpp/epipolar/find_fundamental.h, model_selection.h); inside ``_compiled.references()`` the same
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
from camgeo.epipolar import _model_selection as selection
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


# The planar / pure-rotation test and the distinct pairs run in the compiled call too
# (cpp/epipolar/model_selection.h): its kernels against _model_selection, then whole scenes.


def test_homography_sampson_errors_match_the_reference():
    rng = np.random.default_rng(11)
    kernels = _compiled.fast.epipolar
    for _ in range(30):
        h = np.eye(3) + 0.1 * rng.standard_normal((3, 3))
        h[2, :2] *= 1e-3
        p1 = rng.uniform(0, 640, (50, 2))
        p2 = p1 + rng.normal(0, 3.0, (50, 2))
        out = np.empty(50)
        kernels.homography_sampson_errors(h, p1, p2, out)
        np.testing.assert_allclose(out, selection.homography_sampson_sq(h, p1, p2), rtol=1e-9)
    h = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, -5.0]])  # x1 = 5 maps to infinity
    p1 = np.array([[5.0, 1.0], [6.0, 2.0]])
    out = np.empty(2)
    kernels.homography_sampson_errors(h, p1, p1.copy(), out)
    np.testing.assert_allclose(out, selection.homography_sampson_sq(h, p1, p1))
    assert out[0] == np.inf


@pytest.mark.parametrize("count", [0, 1, 2, 7, 40, 41])
def test_noise_sigma_sq_matches_the_reference(count):
    rng = np.random.default_rng(count)
    bound_sq = 9.0
    cases = [
        rng.chisquare(1, count) * 0.3,  # chi-square noise, truncated below
        rng.uniform(0, bound_sq, count),  # uniform: the noise is at the bound's scale
        np.zeros(count),
    ]
    for errors in cases:
        errors = errors[errors < bound_sq]
        expected = selection.noise_sigma_sq(errors, bound_sq)
        got = _compiled.fast.epipolar.noise_sigma_sq(np.ascontiguousarray(errors), bound_sq)
        assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed", range(40))
def test_the_gric_vote_matches_select_model(seed):
    """Random residuals of F and H around every branch of select_model."""
    rng = np.random.default_rng(seed)
    n, threshold = int(rng.integers(20, 300)), float(rng.choice([0.5, 1.0, 3.0]))
    sigma_sq = float(rng.uniform(0.05, 2.0)) * threshold**2
    errors_f = rng.chisquare(1, n) * sigma_sq
    errors_h = rng.chisquare(1, n) * sigma_sq * float(rng.choice([0.5, 1.0, 2.0, 10.0]))
    off = rng.random(n) < float(rng.choice([0.0, 0.02, 0.1, 0.4]))  # off the plane
    errors_h[off] = rng.uniform(4.0, 400.0, off.sum()) * threshold**2
    far = rng.random(n) < 0.3  # outliers of both
    errors_f[far] = rng.uniform(0.0, 100.0, far.sum()) * threshold**2
    errors_h[far] = np.where(rng.random(far.sum()) < 0.1, np.inf, errors_f[far] * 3.0)
    bound_sq = (selection.SUPPORT * threshold) ** 2
    close = (errors_f < bound_sq) | (errors_h < bound_sq)
    p0, num_tests = float(rng.choice([1e-3, 1e-2, 0.1])), int(rng.integers(1, 5000))
    winner, grics = selection.select_model(
        errors_f, (3, 7), {"planar": (errors_h, 2, 8)}, close, threshold, sigma_sq, p0, num_tests
    )
    planar, gric_h, gric_f = _compiled.fast.epipolar.select_planar(
        errors_f, errors_h, close, threshold, sigma_sq, p0, num_tests
    )
    assert planar == (winner == "planar")
    if planar:
        assert gric_h == pytest.approx(grics["planar"], rel=1e-9)
        assert gric_f == pytest.approx(grics[""], rel=1e-9)


def _generic_outcomes(p1, p2, threshold, seed):
    """The outcomes of two generic runs of different seeds."""
    return [
        _outcome(_generic(p1, p2, threshold_px=threshold, rng=rng)) for rng in (seed, seed + 7919)
    ]


_SCENES = [
    (degeneracy, noise, seed)
    for degeneracy, noises in (
        ("planar", (0.0, 0.3, 1.0)),
        ("pure_rotation", (0.2, 0.35, 0.5, 1.0, 2.0)),
        ("duplicates", (0.3, 1.0)),
    )
    for noise in noises
    for seed in range(3)
]


@pytest.mark.parametrize(("degeneracy", "noise", "seed"), _SCENES)
def test_degenerate_scenes_match_the_generic_path(degeneracy, noise, seed):
    problem = make_two_view_problem(
        100 + seed, num_points=120, outlier_ratio=0.2, noise_px=noise, degeneracy=degeneracy
    )
    threshold = max(1.0, 2.5 * noise)
    p1, p2 = problem.pixels1, problem.pixels2
    fast = _outcome(find_fundamental_matrix(p1, p2, threshold_px=threshold, rng=seed))
    slow, other = _generic_outcomes(p1, p2, threshold, seed)
    if fast in (slow, other):
        return
    # Else an outcome of the generic path on other samples: on repeated pairs with outliers
    # a search may settle on a consensus whose 8-point fit is degenerate (both paths, a few
    # seeds in 30); never an outcome that the generic path does not give.
    seeds = range(seed + 1, seed + 41)
    outcomes = (_outcome(_generic(p1, p2, threshold_px=threshold, rng=s)) for s in seeds)
    assert fast in outcomes, (fast, slow, other)


@pytest.mark.parametrize("seed", range(8))
def test_noise_only_fails_on_both_paths(seed):
    rng = np.random.default_rng(seed)
    num_points = int(rng.choice([8, 12, 30, 100, 300]))
    p1, p2 = rng.uniform([0, 0], [640, 480], (2, num_points, 2))
    fast = find_fundamental_matrix(p1, p2, rng=seed)
    slow = _generic(p1, p2, rng=seed)
    assert not fast.success and not slow.success
    assert fast.degeneracy == slow.degeneracy


def test_planar_scenes_are_flagged_on_both_paths():
    """Not vacuous: the planar and pure-rotation scenes above are caught by the compiled call."""
    flagged = 0
    for seed in range(6):
        degeneracy = ("planar", "pure_rotation")[seed % 2]
        problem = make_two_view_problem(seed, num_points=100, noise_px=0.5, degeneracy=degeneracy)
        fast = find_fundamental_matrix(problem.pixels1, problem.pixels2, threshold_px=1.25, rng=0)
        flagged += fast.degeneracy == "planar or pure rotation"
        assert not fast.success
    assert flagged >= 5

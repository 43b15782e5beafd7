"""find_homography's compiled pipeline (camgeo._core.epipolar) against the generic path.

NumPy float64 pixels take one compiled call (cpp/epipolar/find_homography.h); inside
``_compiled.references()`` the same call takes the RANSAC engine of camgeo.robust on the
NumPy references of the estimator. Both must give the same successes, inlier masks and
reasons (numbers masked: the two searches draw different samples), the same homography
to a tight tolerance, and the same errors for bad input. The random problems put the
threshold at 6 or more times the noise (0.5 px), as the pose tests do: there the inliers
are determined by the data; at 3 sigma a pair near the threshold can be in or out of two
fits that are each the DLT of their own inliers, whichever the samples reach first.
"""

from __future__ import annotations

import contextlib
import re

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.epipolar import find_homography
from camgeo.testing import make_two_view_problem


def _generic(*args, **kwargs):
    with _compiled.references():
        return find_homography(*args, **kwargs)


def _words(reason: str) -> str:
    """A reason with its numbers masked: a search's counts differ between the two loops."""
    return re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", reason)


def _same(fast, slow, confidence=0.9999):
    assert fast.success == slow.success, (fast.reason, slow.reason)
    assert _words(fast.reason) == _words(slow.reason)
    np.testing.assert_array_equal(fast.inlier_mask, slow.inlier_mask)
    assert fast.inlier_mask.dtype == bool
    assert (fast.ransac is None) == (slow.ransac is None)
    assert fast.ransac.success == slow.ransac.success
    assert fast.ransac.stop_reason == slow.ransac.stop_reason
    if not fast.success:
        assert fast.homography is None and slow.homography is None
        assert fast.rms_error_px == slow.rms_error_px == np.inf
        assert not fast.inlier_mask.any()
        return
    assert fast.homography.shape == (3, 3) and fast.homography.dtype == np.float64
    scale = np.abs(slow.homography).max()
    np.testing.assert_allclose(fast.homography, slow.homography, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(fast.rms_error_px, slow.rms_error_px, rtol=1e-9)
    # The searches test different numbers of hypotheses (one at a time, or batches).
    assert fast.log10_nfa <= -2 and slow.log10_nfa <= -2
    assert fast.confidence >= confidence and slow.confidence >= confidence
    np.testing.assert_array_equal(fast.ransac.inlier_mask, fast.inlier_mask)
    assert fast.ransac.num_inliers == fast.num_inliers


def _both(p1, p2, **kwargs):
    fast = find_homography(p1, p2, **kwargs)
    slow = _generic(p1, p2, **kwargs)
    _same(fast, slow, kwargs.get("confidence", 0.9999))
    return fast, slow


def _homography_problem(seed, n, outliers, noise_px=0.5):
    """Pixels (n, 2) of image 1, their images under a random homography with noise, and the
    first ``round(outliers n)`` pairs replaced by uniform pixels of image 2."""
    rng = np.random.default_rng(seed)
    p1 = rng.uniform([0, 0], [640, 480], (n, 2))
    h = np.eye(3) + np.diag([0.1, 0.1, 0.0]) @ rng.normal(size=(3, 3))
    h[2, :2] = rng.normal(0.0, 2e-4, 2)
    mapped = np.c_[p1, np.ones(n)] @ h.T
    p2 = mapped[:, :2] / mapped[:, 2:] + rng.normal(0.0, noise_px, (n, 2))
    k = int(round(outliers * n))
    p2[:k] = rng.uniform([0, 0], [640, 480], (k, 2))
    return p1, p2


@pytest.mark.parametrize("seed", range(48))
def test_random_problems_match_the_generic_path(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.choice([4, 5, 6, 8, 10, 12, 20, 40, 100, 300]))
    outliers = float(rng.choice([0.0, 0.2, 0.5, 0.8]))
    if outliers == 0.8:
        n = max(n, 40)  # fewer true pairs are what chance gives, on both paths
    p1, p2 = _homography_problem(seed, n, outliers)
    threshold = float(rng.choice([3.0, 4.0]))
    fast, _ = _both(p1, p2, threshold_px=threshold, rng=seed)
    if n >= 12 and outliers <= 0.5:
        assert fast.success, fast.reason


@pytest.mark.parametrize("seed", range(12))
def test_planar_scenes_match_the_generic_path(seed):
    rng = np.random.default_rng(2000 + seed)
    n = int(rng.choice([8, 30, 150, 600]))
    outliers = float(rng.choice([0.0, 0.3, 0.5]))
    problem = make_two_view_problem(
        seed, num_points=n, outlier_ratio=outliers, noise_px=0.5, degeneracy="planar"
    )
    fast, _ = _both(problem.pixels1, problem.pixels2, threshold_px=3.0, rng=seed)
    if n >= 30:
        assert fast.success, fast.reason


def _degenerate_cases():
    """(name, pixels1, pixels2, kwargs) of inputs the pipeline must fail on, or pass."""
    rng = np.random.default_rng(7)
    p1, p2 = _homography_problem(7, 60, 0.0)
    line = np.outer(np.linspace(0, 1, 30), [400.0, 300.0]) + [50.0, 20.0]
    four = np.repeat(p1[:4], 6, axis=0) + rng.normal(0.0, 0.1, (24, 2))
    four2 = np.repeat(p2[:4], 6, axis=0) + rng.normal(0.0, 0.1, (24, 2))
    three = np.repeat(p1[:3], 4, axis=0)
    three2 = np.repeat(p2[:3], 4, axis=0)
    noise1 = rng.uniform([0, 0], [640, 480], (80, 2))
    noise2 = rng.uniform([0, 0], [640, 480], (80, 2))
    # Six distinct pairs, each repeated 8 times, among 200 uniform outliers: the 48
    # inliers are what chance gives once the repeats count once.
    copies1 = np.concatenate([np.repeat(p1[:6], 8, axis=0), rng.uniform(0, 480, (200, 2))])
    copies2 = np.concatenate([np.repeat(p2[:6], 8, axis=0), rng.uniform(0, 480, (200, 2))])
    mixed = p2.copy()
    mixed[:30] = rng.uniform([0, 0], [640, 480], (30, 2))
    return [
        ("collinear", line, line * 1.1 + 3.0, {}),
        ("collinear-both-ways", line, line[::-1].copy(), {}),
        ("identical", np.tile([[10.0, 20.0]], (12, 1)), np.tile([[30.0, 5.0]], (12, 1)), {}),
        ("few-distinct", four, four2, {}),
        ("three-distinct", three, three2, {}),
        ("noise", noise1, noise2, dict(max_iterations=3000)),
        ("copies-and-noise", copies1, copies2, dict(max_iterations=20000)),
        ("four-pairs", p1[:4], p2[:4], {}),
        ("few-iterations", p1, mixed, dict(max_iterations=60)),
        ("tight", p1, p2, dict(threshold_px=1e-3, max_iterations=2000)),
        ("low-confidence", p1, mixed, dict(confidence=0.5)),
        ("clean", p1, p2, {}),
    ]


_CASE_NAMES = [
    "collinear",
    "collinear-both-ways",
    "identical",
    "few-distinct",
    "three-distinct",
    "noise",
    "copies-and-noise",
    "four-pairs",
    "few-iterations",
    "tight",
    "low-confidence",
    "clean",
]


def test_the_case_names_are_the_cases():
    assert [case[0] for case in _degenerate_cases()] == _CASE_NAMES


@pytest.mark.parametrize("name", _CASE_NAMES)
def test_degenerate_and_edge_cases_match_the_generic_path(name):
    _, p1, p2, kwargs = dict((c[0], c) for c in _degenerate_cases())[name]
    fast, slow = _both(p1, p2, rng=3, **kwargs)
    expected = {
        "collinear": "every sample was degenerate",
        "collinear-both-ways": "every sample was degenerate",
        "identical": "every sample was degenerate",
        "few-distinct": "distinct pairs",
        "three-distinct": "every sample was degenerate",
        "noise": "what chance gives",
        "copies-and-noise": "distinct pairs of",
        "four-pairs": "at least 5 needed",
        "few-iterations": "max_iterations=60",
        "tight": None,  # fails, for a reason the samples decide (on both paths)
        "low-confidence": "",
        "clean": "",
    }[name]
    assert fast.success == (expected == "")
    assert expected is None or expected in fast.reason


def test_the_compiled_path_is_taken_for_numpy_float64_only(monkeypatch):
    p1, p2 = _homography_problem(3, 50, 0.2)
    calls = []
    kernels = _compiled.core("epipolar")

    class Spy:
        def __getattr__(self, name):
            if name == "find_homography":
                calls.append(name)
            return getattr(kernels, name)

    monkeypatch.setattr(_compiled.fast, "epipolar", Spy(), raising=False)
    find_homography(p1, p2, rng=0)
    assert calls == ["find_homography"]
    find_homography(p1.tolist(), p2, rng=0)
    find_homography(p1.astype(np.float32), p2, rng=0)
    assert calls == ["find_homography"]


def test_other_inputs_take_the_generic_path_with_the_same_results():
    p1, p2 = _homography_problem(4, 80, 0.3)
    fast = find_homography(p1, p2, rng=2)
    for other in (p1.tolist(), p1.astype(np.float32).astype(np.float64).tolist()):
        slow = find_homography(other, p2, rng=2)
        assert slow.success == fast.success
        np.testing.assert_array_equal(slow.inlier_mask, fast.inlier_mask)


def test_non_finite_pixels_without_the_check_take_the_generic_path(monkeypatch):
    p1, p2 = _homography_problem(5, 40, 0.0)
    p1[3] = np.nan
    kernels = _compiled.core("epipolar")
    monkeypatch.setattr(_compiled.fast, "epipolar", kernels, raising=False)
    monkeypatch.setattr(kernels, "find_homography", None, raising=False)
    with contextlib.suppress(np.linalg.LinAlgError):  # NaN reaches NumPy's solvers
        find_homography(p1, p2, rng=0, check_finite=False)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(threshold_px=0.0),
        dict(threshold_px=-1.0),
        dict(confidence=1.0),
        dict(confidence=0.0),
        dict(max_iterations=0),
        dict(max_iterations=2.5),
        dict(max_iterations=True),
        dict(rng="nope"),
        dict(rng=-3),
    ],
)
def test_bad_options_raise_as_the_generic_path(kwargs):
    p1, p2 = _homography_problem(2, 30, 0.3)

    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            find_homography(p1, p2, **{"rng": 0, **kwargs})
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast


@pytest.mark.parametrize(
    "pixels",
    [
        (np.ones((3, 2)), np.ones((3, 2))),
        (np.ones((10, 2)), np.ones((9, 2))),
        (np.ones((10, 3)), np.ones((10, 3))),
        (np.ones(10), np.ones(10)),
        (np.full((10, 2), np.nan), np.ones((10, 2))),
        (np.full((10, 2), np.inf), np.ones((10, 2))),
    ],
    ids=["too-few", "different-n", "not-2d-pixels", "one-dimensional", "nan", "inf"],
)
def test_bad_pixels_raise_as_the_generic_path(pixels):
    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            find_homography(*pixels, rng=0)
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast


def test_a_seed_reproduces_the_compiled_run():
    p1, p2 = _homography_problem(9, 200, 0.6)
    first = find_homography(p1, p2, rng=11)
    again = find_homography(p1, p2, rng=11)
    np.testing.assert_array_equal(first.homography, again.homography)
    assert first.ransac.num_iterations == again.ransac.num_iterations
    generator = find_homography(p1, p2, rng=np.random.default_rng(11))
    assert generator.success

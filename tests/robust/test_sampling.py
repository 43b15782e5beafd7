"""Minimal samples: distinct indices, uniform over subsets, reproducible."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from camgeo.robust import draw_samples


@pytest.mark.parametrize(("num_data", "sample_size"), [(3, 3), (10, 3), (50, 5), (1000, 7)])
def test_draw_samples_distinct_in_range(rng, num_data, sample_size):
    samples = draw_samples(rng, num_data, sample_size, 2000)
    assert samples.shape == (2000, sample_size)
    assert samples.dtype == np.int64
    assert samples.min() >= 0 and samples.max() < num_data
    ordered = np.sort(samples, axis=1)
    assert np.all(ordered[:, 1:] > ordered[:, :-1])


def test_draw_samples_uniform_over_subsets(rng):
    """Every 3-subset of 6 indices appears equally often (chi-squared, 19 dof)."""
    num = 60_000
    samples = np.sort(draw_samples(rng, 6, 3, num), axis=1)
    subsets = {s: i for i, s in enumerate(itertools.combinations(range(6), 3))}
    codes = np.array([subsets[tuple(row)] for row in samples.tolist()])
    counts = np.bincount(codes, minlength=len(subsets))
    expected = num / len(subsets)
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    # The 99.99 % quantile of chi-squared with 19 degrees of freedom is 49.
    assert chi2 < 49.0


def test_draw_samples_uniform_over_positions(rng):
    """Each position of a sample is uniform over the indices (ordered sampling)."""
    samples = draw_samples(rng, 5, 2, 50_000)
    for k in range(2):
        counts = np.bincount(samples[:, k], minlength=5)
        assert np.all(np.abs(counts - 10_000) < 5 * math.sqrt(10_000))


def test_draw_samples_reproducible():
    first = draw_samples(np.random.default_rng(3), 100, 4, 50)
    second = draw_samples(np.random.default_rng(3), 100, 4, 50)
    np.testing.assert_array_equal(first, second)


def test_draw_samples_zero_samples(rng):
    assert draw_samples(rng, 10, 3, 0).shape == (0, 3)


@pytest.mark.parametrize(
    ("num_data", "sample_size", "num_samples"), [(2, 3, 1), (5, 0, 1), (5, 2, -1)]
)
def test_draw_samples_rejects_bad_sizes(rng, num_data, sample_size, num_samples):
    with pytest.raises(ValueError, match="sample_size|num_samples"):
        draw_samples(rng, num_data, sample_size, num_samples)


def _oracle_draw_samples(rng, num_data, sample_size, num_samples):
    """Vectorized sequential sampling: the oracle of the compiled shifting (same integers)."""
    samples = np.empty((num_samples, sample_size), dtype=np.int64)
    taken_sorted = np.empty((num_samples, 0), dtype=np.int64)
    for k in range(sample_size):
        r = rng.integers(0, num_data - k, size=num_samples, dtype=np.int64)
        for j in range(k):
            r += r >= taken_sorted[:, j]
        samples[:, k] = r
        taken_sorted = np.sort(samples[:, : k + 1], axis=1)
    return samples


def test_draw_samples_compiled_matches_the_oracle():
    """The compiled shifting draws the same samples from the same seed as the oracle."""
    for num_data, sample_size, num in [(7, 7, 50), (1000, 7, 700), (30, 3, 1000), (5, 1, 10)]:
        compiled = draw_samples(np.random.default_rng(3), num_data, sample_size, num)
        oracle = _oracle_draw_samples(np.random.default_rng(3), num_data, sample_size, num)
        np.testing.assert_array_equal(compiled, oracle)

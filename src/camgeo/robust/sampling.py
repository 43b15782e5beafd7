"""Minimal samples for RANSAC: many sets of distinct indices drawn at once.

:func:`draw_samples` returns ``S`` rows of ``m`` distinct indices in
``[0, N)``, each row uniform over the ``m``-subsets, in ``O(S m^2)`` array
operations and without rejection, so that a RANSAC batch of thousands of
samples costs one compiled pass (``cpp/robust/sampling.cpp``) over random
integers drawn in one NumPy call. ``tests/robust/test_sampling.py`` holds it
to a vectorized oracle on the same integers.
"""

from __future__ import annotations

import numpy as np

from camgeo import _compiled

__all__ = ["draw_samples"]


def draw_samples(rng: np.random.Generator, num_data: int, sample_size: int, num_samples: int):
    """Draw ``num_samples`` minimal samples of ``sample_size`` distinct indices.

    Parameters
    ----------
    rng : numpy.random.Generator
        The randomness (the engine passes its own, so a seed reproduces a run).
    num_data : int
        N, the number of data points; indices lie in ``[0, N)``.
    sample_size : int
        m, the size of one sample, ``1 <= m <= N``.
    num_samples : int
        S, the number of samples.

    Returns
    -------
    samples : ndarray of int64, shape (S, m)
        Each row holds m distinct indices, in the order they were drawn (each
        ordered m-tuple of distinct indices is equally likely).

    Raises
    ------
    ValueError
        If ``sample_size`` is not in ``[1, num_data]`` or ``num_samples < 0``.

    Notes
    -----
    Sequential sampling without replacement: the k-th index is drawn
    uniformly from the ``N - k`` indices not taken yet, as an integer
    ``r`` in ``[0, N - k)`` that is then shifted past the k indices already
    taken, visited in increasing order (``r += (r >= taken_j)``). The map
    from ``r`` to the free indices is a bijection, so every free index is
    equally likely and no draw is rejected.

    Examples
    --------
    >>> samples = draw_samples(np.random.default_rng(0), 10, 3, 1000)
    >>> ordered = np.sort(samples, axis=1)
    >>> samples.shape, bool((ordered[:, 1:] > ordered[:, :-1]).all())
    ((1000, 3), True)
    """
    num_data, sample_size, num_samples = int(num_data), int(sample_size), int(num_samples)
    if not 1 <= sample_size <= num_data:
        raise ValueError(
            f"sample_size must be in [1, num_data={num_data}]; got sample_size={sample_size}"
        )
    if num_samples < 0:
        raise ValueError(f"num_samples must be >= 0; got {num_samples}")
    # The k-th index of every sample from one integer in [0, N - k), all drawn in one call.
    high = (num_data - np.arange(sample_size, dtype=np.int64))[:, None]
    draws = rng.integers(0, high, size=(sample_size, num_samples), dtype=np.int64)
    samples = np.empty((num_samples, sample_size), dtype=np.int64)
    _compiled.core("robust").shift_draws(draws, samples)
    return samples

"""Compiled fast path of :func:`camgeo.robust.sampling.draw_samples` (numba; imported when used).

The same sequential sampling without replacement as the vectorized reference,
on the same random integers (drawn by the caller in one call, in the order
the reference draws them): each draw ``r`` is shifted past the indices
already taken, visited in increasing order, then inserted among them. The
reference needs ``m`` sorts and ``m (m - 1) / 2`` array passes per batch
(~100 us for 512 samples of 7); this loop, a few microseconds.
``tests/robust/test_sampling.py`` holds the two to the same samples.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def shift_draws(draws, samples):
    """``samples`` (S, m) from ``draws`` (m, S), ``draws[k]`` uniform in ``[0, N - k)``."""
    m, s = draws.shape
    taken = np.empty(m, dtype=np.int64)
    for i in range(s):
        for k in range(m):
            r = draws[k, i]
            j = 0
            while j < k and r >= taken[j]:
                r += 1
                j += 1
            # r is now past the j smallest taken indices and below the next: insert it at j.
            for t in range(k, j, -1):
                taken[t] = taken[t - 1]
            taken[j] = r
            samples[i, k] = r

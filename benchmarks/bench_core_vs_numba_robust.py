"""The compiled core against the numba kernel it replaces: RANSAC sampling, same draws.

Runs only while the numba kernel (``camgeo.robust._sampling_kernels``) still exists:
the port keeps it until this comparison is recorded in ``RESULTS.md``. Both sides
shift the same integers into the same samples (checked before timing); error = 0
means identical samples.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled


def bench_shift_draws(quick: bool) -> list[Row]:
    from camgeo.robust import _sampling_kernels as numba_kernels

    rows = []
    for num_data, sample_size, num_samples in [(300, 3, 1000), (2000, 7, 10_000)]:
        if quick:
            num_samples = 10
        rng = np.random.default_rng(0)
        high = (num_data - np.arange(sample_size, dtype=np.int64))[:, None]
        draws = rng.integers(0, high, size=(sample_size, num_samples), dtype=np.int64)
        ours = np.empty((num_samples, sample_size), dtype=np.int64)
        theirs = np.empty_like(ours)
        kernel = _compiled.core("robust").shift_draws
        kernel(draws, ours)
        numba_kernels.shift_draws(draws, theirs)
        mismatch = float(np.count_nonzero(ours != theirs))
        rows.append(
            Row(
                "shift_draws (C++ vs numba)",
                f"{num_samples} x {sample_size} of {num_data}",
                median_time(lambda k=kernel, d=draws, o=ours: k(d, o), quick=quick, repeat=51),
                "numba",
                median_time(
                    lambda d=draws, o=theirs: numba_kernels.shift_draws(d, o),
                    quick=quick,
                    repeat=51,
                ),
                mismatch,
                0.0,
                "differing indices",
            )
        )
    return rows


BENCHMARKS = [bench_shift_draws]

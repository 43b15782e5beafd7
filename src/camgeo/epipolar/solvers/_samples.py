"""The argument check the minimal solvers share: one sample ``(k, d)`` or a batch ``(S, k, d)``."""

from __future__ import annotations

import numpy as np

__all__ = ["sample_pairs"]


def sample_pairs(names, first, second, size, dim):
    """``(first, second, single)``: both as float64 ``(S, size, dim)``, single for ``(size, dim)``.

    Raises
    ------
    ValueError
        Naming the argument, when one is not ``(S, size, dim)`` or ``(size, dim)``, or the
        two S differ.
    """
    first = np.asarray(first, dtype=np.float64)
    second = np.asarray(second, dtype=np.float64)
    single = first.ndim == 2
    if single:
        first, second = first[None], second[None]
    for name, array in zip(names, (first, second), strict=True):
        if array.ndim != 3 or array.shape[1:] != (size, dim):
            raise ValueError(
                f"{name} must have shape (S, {size}, {dim}) or ({size}, {dim}); got {array.shape}"
            )
    if first.shape != second.shape:
        raise ValueError(
            f"{names[0]} has S={first.shape[0]} but {names[1]} has S={second.shape[0]}"
        )
    return first, second, single

"""What the minimal solvers share: the argument check of one sample ``(k, d)`` or a batch
``(S, k, d)``, and the padded layout of their solutions."""

from __future__ import annotations

import numpy as np

from camgeo._validation import shape_error

__all__ = ["padded_solutions", "sample_pairs"]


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
            raise shape_error(name, f"(S, {size}, {dim}) or ({size}, {dim})", array)
    if first.shape != second.shape:
        raise ValueError(
            f"{names[0]} has S={first.shape[0]} but {names[1]} has S={second.shape[0]}"
        )
    return first, second, single


def padded_solutions(candidates, real):
    """Unit-norm real solutions in the leading slots: ``(out (S, K, 3, 3), counts (S,))``.

    ``candidates`` (S, K, 3, 3) are the solutions of each sample, ``real`` (S, K) marks those
    that count; a zero matrix never counts. Slots past ``counts`` hold zeros.
    """
    norms = np.linalg.norm(candidates.reshape(candidates.shape[:2] + (9,)), axis=-1)
    real = real & (norms > 0)
    candidates = candidates / np.where(real, norms, 1.0)[..., None, None]
    order = np.argsort(~real, axis=1, kind="stable")
    out = np.take_along_axis(candidates, order[..., None, None], axis=1)
    counts = real.sum(axis=1)
    out[np.arange(candidates.shape[1])[None, :] >= counts[:, None]] = 0.0
    return out, counts

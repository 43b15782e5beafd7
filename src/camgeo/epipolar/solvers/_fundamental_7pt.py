"""The seven-point fundamental matrix solver (up to 3 rank-2 matrices from 7 pixel pairs).

Solves ``x2_i^T F x1_i = 0`` (i = 1..7) with ``det F = 0``: ``F = a F1 + (1 - a) F2``
over the 2-D null space ``F1, F2`` of the 7 x 9 system, and ``det F(a) = 0`` is a
cubic in ``a`` (Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., sec. 11.1.2).
``x1`` are homogeneous points of image 1, ``x2`` of image 2; ``F`` maps a point of
image 1 to its epipolar line in image 2, ``l2 = F x1``.

Preconditions: points normalized (centroid near 0, spread near 1, as the
estimators do) for conditioning; seven correspondences per sample in general
position. Up to 3 real solutions. Degenerate samples (a null space of
dimension > 2) have none. Vectorized over samples.
"""

from __future__ import annotations

import numpy as np

from camgeo.epipolar.solvers._samples import padded_solutions, sample_pairs

__all__ = ["fundamental_7pt", "MAX_SOLUTIONS"]

MAX_SOLUTIONS = 3
# The 7 x 9 system is degenerate when its 7th singular value is below this fraction of the
# largest (then the 2-D null-space parametrization does not hold).
_RANK_RTOL = 1e-10
# Roots with an imaginary part below this (relative) are real.
_IMAG_RTOL = 1e-8


def fundamental_7pt(points1, points2):
    """Fundamental matrices of seven 2D correspondences, for S samples at once.

    Parameters
    ----------
    points1, points2 : array_like, shape (S, 7, 2) or (7, 2)
        Points of image 1 and image 2 (preferably normalized coordinates).

    Returns
    -------
    fundamentals : ndarray, shape (S, 3, 3, 3) (or (3, 3, 3))
        Padded rank-2 candidates with unit Frobenius norm, ``x2^T F x1 = 0``.
    num_solutions : ndarray of int, shape (S,) (or ())
        Slots holding a solution (0 to 3).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> points = rng.uniform(-1, 1, (7, 3)) + [0, 0, 4]
    >>> x1 = points[:, :2] / points[:, 2:]
    >>> moved = points + [0.5, 0.1, 0.0]
    >>> x2 = moved[:, :2] / moved[:, 2:]
    >>> fundamentals, count = fundamental_7pt(x1, x2)
    >>> h1, h2 = np.c_[x1, np.ones(7)], np.c_[x2, np.ones(7)]
    >>> bool(count >= 1 and np.abs(np.einsum("ni,ij,nj->n", h2, fundamentals[0], h1)).max() < 1e-9)
    True
    """
    points1, points2, single = sample_pairs(("points1", "points2"), points1, points2, 7, 2)
    out, counts = _solve(points1, points2)
    return (out[0], counts[0]) if single else (out, counts)


def epipolar_system(points1, points2):
    """Rows (..., N, 9) of ``x2^T F x1 = 0`` for row-major ``F``, homogeneous w = 1."""
    ones = np.ones(points1.shape[:-1] + (1,))
    h1 = np.concatenate([points1, ones], axis=-1)
    h2 = np.concatenate([points2, ones], axis=-1)
    return (h2[..., :, None] * h1[..., None, :]).reshape(points1.shape[:-1] + (9,))


def _solve(points1, points2):
    s = points1.shape[0]
    system = epipolar_system(points1, points2)
    _, sv, vt = np.linalg.svd(system, full_matrices=True)
    ok = np.all(np.isfinite(sv), axis=-1) & (sv[:, 6] > _RANK_RTOL * sv[:, 0])
    f1, f2 = vt[:, 7].reshape(s, 3, 3), vt[:, 8].reshape(s, 3, 3)
    # det(a F1 + (1 - a) F2) = det(F2 + a D), D = F1 - F2: a cubic, from 4 samples of a.
    d = f1 - f2
    samples = np.array([0.0, 1.0, -1.0, 2.0])
    values = np.linalg.det(f2[:, None] + samples[None, :, None, None] * d[:, None])  # (S, 4)
    vander = np.vander(samples, 4)  # columns a^3, a^2, a, 1
    coeffs = values @ np.linalg.inv(vander).T  # (S, 4): c3, c2, c1, c0
    scale = np.abs(coeffs).max(axis=1)
    ok &= scale > 0
    coeffs = coeffs / np.where(ok, scale, 1.0)[:, None]
    # A cubic with a vanishing leading coefficient has a root at a = inf, i.e. F = D: the
    # roots in a of the remaining quadratic come from the companion matrix with a tiny lead.
    lead = coeffs[:, 0]
    cubic = np.abs(lead) > 1e-12
    safe = np.where(cubic, lead, 1.0)
    companion = np.zeros((s, 3, 3))
    companion[:, 0, :] = -coeffs[:, 1:] / safe[:, None]
    companion[:, 1, 0] = companion[:, 2, 1] = 1.0
    companion[~(ok & cubic)] = 0.0
    roots = np.linalg.eigvals(companion)
    real = (np.abs(roots.imag) <= _IMAG_RTOL * (np.abs(roots) + 1.0)) & (ok & cubic)[:, None]
    a = roots.real
    cands = f2[:, None] + a[:, :, None, None] * d[:, None]
    return padded_solutions(cands, real)

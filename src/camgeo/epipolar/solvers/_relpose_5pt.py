"""The calibrated five-point relative pose solver (essential matrices from 5 ray pairs).

Solves ``y2_i^T E y1_i = 0`` (i = 1..5) with ``E`` essential, ``E = [t]_x R`` for
``X_cam2 = R X_cam1 + t`` (``cam2_from_cam1``). Up to 10 real solutions.

Method: H. Stewenius, C. Engels, D. Nister, "Recent developments on direct relative
orientation", ISPRS J. Photogrammetry 60(4), 2006; constraints of D. Nister, PAMI 26(6), 2004.

Preconditions: rays of any nonzero length (fisheye rays work), five correspondences per
sample in general position; degenerate samples have no solution. Vectorized over samples.

See docs/solvers.md, "The five-point solver".
"""

from __future__ import annotations

import numpy as np

from camgeo.epipolar.solvers import _poly
from camgeo.epipolar.solvers._samples import padded_solutions, sample_pairs

__all__ = ["relpose_5pt", "MAX_SOLUTIONS"]

MAX_SOLUTIONS = 10
# Basis B = MONOMIALS[10:] = x^2, xy, y^2, xz, yz, z^2, x, y, z, 1. Multiplication by x maps
# B_i to a cubic (reduced by the eliminated rows) or to another B_j: these are the indices.
_X_TIMES_B_CUBIC = {0: 0, 1: 1, 2: 2, 3: 4, 4: 5, 5: 7}  # x * B_i = cubic monomial k
_X_TIMES_B_BASIS = {6: 0, 7: 1, 8: 3, 9: 6}  # x * B_i = B_j
# An eigenvalue is real when its imaginary part is below this fraction of its modulus (plus
# a floor): the eigenvalues of a 10 x 10 real matrix carry about 1e-12 relative rounding; a
# looser bound admits near-real pairs that the RANSAC scoring rejects anyway.
_IMAG_RTOL = 1e-8
# A sample is degenerate when its 5 x 9 system has a 5th singular value below this fraction
# of the largest (repeated or coplanar-through-the-centre rays).
_RANK_RTOL = 1e-10
# The null-space basis from the SVD is mixed by this fixed orthogonal 4 x 4 matrix before the
# constraints are built: for special motions (a pure translation, where E is skew-symmetric)
# the SVD's basis aligns with E's structure and the 10 x 10 cubic block is exactly singular;
# any fixed generic mix of the basis spans the same null space and avoids that.
_MIX = np.linalg.qr(np.random.default_rng(5).standard_normal((4, 4)))[0]


def relpose_5pt(rays1, rays2):
    """Essential matrices of five ray correspondences, for S samples at once.

    Parameters
    ----------
    rays1, rays2 : array_like, shape (S, 5, 3) or (5, 3)
        Rays in camera 1 and camera 2 frames (x right, y down, z forward),
        any nonzero length, with ``y2^T E y1 = 0``.

    Returns
    -------
    essentials : ndarray, shape (S, 10, 3, 3) (or (10, 3, 3) unbatched)
        Padded candidates, unit Frobenius norm, each satisfying the
        constraints; ``E = [t]_x R`` for ``cam2_from_cam1``.
    num_solutions : ndarray of int, shape (S,) (or ())
        How many leading slots hold a solution (0 to 10); 0 for a degenerate
        sample.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> points_cam1 = rng.uniform(-1, 1, (5, 3)) + [0, 0, 5]
    >>> points_cam2 = points_cam1 + [1.0, 0.0, 0.0]   # cam2_from_cam1: R = I, t = (1, 0, 0)
    >>> essentials, count = relpose_5pt(points_cam1, points_cam2)
    >>> truth = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]]) / np.sqrt(2)
    >>> bool(min(min(np.abs(e - truth).max(), np.abs(e + truth).max())
    ...          for e in essentials[:count]) < 1e-9)
    True
    """
    rays1, rays2, single = sample_pairs(("rays1", "rays2"), rays1, rays2, 5, 3)
    essentials, counts = _solve(rays1, rays2)
    if single:
        return essentials[0], counts[0]
    return essentials, counts


def _solve(rays1, rays2):
    s = rays1.shape[0]
    out = np.zeros((s, MAX_SOLUTIONS, 3, 3))
    counts = np.zeros(s, dtype=np.int64)
    if s == 0:
        return out, counts
    r1 = rays1 / np.linalg.norm(rays1, axis=-1, keepdims=True).clip(1e-300)
    r2 = rays2 / np.linalg.norm(rays2, axis=-1, keepdims=True).clip(1e-300)
    # Rows of y2^T E y1 = 0 for row-major E: outer(y2, y1).
    system = (r2[..., :, None] * r1[..., None, :]).reshape(s, 5, 9)
    # The null space from a complete QR of the 9 x 5 transpose (cheaper than an SVD): the last
    # four columns of Q; the rank test on the diagonal of R.
    q, r = np.linalg.qr(np.swapaxes(system, -1, -2), mode="complete")
    diag = np.abs(np.diagonal(r, axis1=-2, axis2=-1))
    ok = np.all(np.isfinite(diag), axis=-1) & (diag.min(axis=-1) > _RANK_RTOL * diag.max(axis=-1))
    basis = (_MIX @ np.swapaxes(q[:, :, 5:], -1, -2)).reshape(s, 4, 3, 3)  # X, Y, Z, W
    # E entries as linear polynomials over (x, y, z, 1): (S, 3, 3, 4).
    e = np.moveaxis(basis, 1, -1)
    constraints = _constraints(e)  # (S, 10, 20)
    lead, rest = constraints[..., :10], constraints[..., 10:]
    reduced, solved = _batched_solve(lead, rest, ok)
    ok &= solved
    action = np.zeros((s, 10, 10))
    for i, k in _X_TIMES_B_CUBIC.items():
        action[:, i] = -reduced[:, k]
    for i, j in _X_TIMES_B_BASIS.items():
        action[:, i, j] = 1.0
    ok &= np.all(np.isfinite(action), axis=(-1, -2))
    action[~ok] = 0.0
    eigenvalues, eigenvectors = np.linalg.eig(action)
    real = np.abs(eigenvalues.imag) <= _IMAG_RTOL * (np.abs(eigenvalues) + 1.0)
    vectors = eigenvectors.real  # (S, 10 components, 10 solutions)
    w = vectors[:, 9]
    real &= np.abs(w) > 1e-12 * np.abs(vectors).max(axis=1)
    real &= ok[:, None]
    safe_w = np.where(real, w, 1.0)
    xyz = vectors[:, 6:9] / safe_w[:, None]  # (S, 3, 10)
    coeffs = np.concatenate([xyz, np.ones((s, 1, MAX_SOLUTIONS))], axis=1)  # (S, 4, 10)
    candidates = np.einsum("sak,saij->skij", coeffs, basis)
    return padded_solutions(candidates, real)


def _constraints(e):
    """The 10 cubic constraints (S, 10, 20): det E, then 2 E E^T E - tr(E E^T) E (halved)."""
    s = e.shape[0]
    # E E^T as quadratics (S, 3, 3, 10).
    eet = np.zeros((s, 3, 3, 10))
    for k in range(3):
        eet += _poly.mul_lin_lin(e[:, :, None, k], e[:, None, :, k])
    trace = eet[:, 0, 0] + eet[:, 1, 1] + eet[:, 2, 2]  # (S, 10)
    # (E E^T) E - tr/2 E, cubic (S, 3, 3, 20).
    cubic = np.zeros((s, 3, 3, 20))
    for k in range(3):
        cubic += _poly.mul_quad_lin(eet[:, :, k, None], e[:, None, k, :])
    cubic -= 0.5 * _poly.mul_quad_lin(trace[:, None, None], e)
    cof = np.stack(
        [
            _poly.mul_lin_lin(e[:, 1, 1], e[:, 2, 2]) - _poly.mul_lin_lin(e[:, 1, 2], e[:, 2, 1]),
            _poly.mul_lin_lin(e[:, 1, 2], e[:, 2, 0]) - _poly.mul_lin_lin(e[:, 1, 0], e[:, 2, 2]),
            _poly.mul_lin_lin(e[:, 1, 0], e[:, 2, 1]) - _poly.mul_lin_lin(e[:, 1, 1], e[:, 2, 0]),
        ],
        axis=1,
    )  # (S, 3, 10): cofactors of row 0
    det = sum(_poly.mul_quad_lin(cof[:, j], e[:, 0, j]) for j in range(3))
    return np.concatenate([det[:, None], cubic.reshape(s, 9, 20)], axis=1)


def _batched_solve(lead, rest, ok):
    """``lead^-1 rest`` for a batch, with False for the singular systems (never raises)."""
    s = lead.shape[0]
    result = np.zeros_like(rest)
    solved = np.zeros(s, dtype=bool)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return result, solved
    try:
        result[idx] = np.linalg.solve(lead[idx], rest[idx])
    except np.linalg.LinAlgError:  # an exactly singular system: solve one by one
        for i in idx:
            try:
                result[i] = np.linalg.solve(lead[i], rest[i])
            except np.linalg.LinAlgError:
                continue
    # A nearly singular system gives huge (or non-finite) entries: a reduced row of size
    # beyond 1 / sqrt(eps) relative to the constraints carries no digits.
    scale = np.abs(rest[idx]).max(axis=(-2, -1)) / np.abs(lead[idx]).max(axis=(-2, -1))
    size = np.abs(result[idx]).max(axis=(-2, -1))
    solved[idx] = np.isfinite(size) & (size > 0) & (size < 1e8 * np.maximum(scale, 1e-300))
    return result, solved

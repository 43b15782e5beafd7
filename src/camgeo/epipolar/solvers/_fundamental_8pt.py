"""The normalized eight-point fundamental matrix (linear least squares, rank 2 enforced).

Solves ``x2_i^T F x1_i = 0`` (i = 1..N, N >= 8) in the least-squares sense
over ``||F|| = 1``, then replaces ``F`` by the nearest rank-2 matrix (its
smallest singular value set to 0). R. Hartley, "In defense of the eight-point
algorithm", PAMI 19(6), 1997: each image's points are first moved to their
centroid and scaled to a mean distance of sqrt(2) from it.

Preconditions: N >= 8 correspondences not all on one plane in the scene
(a planar scene or a pure rotation leaves a null space of dimension >= 2:
degenerate, reported as ``valid=False``). Batched over leading axes.
"""

from __future__ import annotations

import numpy as np

from camgeo._validation import shape_error
from camgeo.epipolar.solvers._fundamental_7pt import epipolar_system

__all__ = ["fundamental_8pt", "hartley_normalization"]

# The system is degenerate when the second smallest singular value (of the normalized
# N x 9 system) is below this fraction of the largest: a planar scene or pure rotation makes
# it (close to) 0, noise alone keeps it well above for well-spread points.
DEGENERATE_RTOL = 1e-6


def hartley_normalization(points):
    """Similarities ``T`` (..., 3, 3): centroid to the origin, mean distance sqrt(2).

    Returns ``(normalized_points, T)`` with ``normalized ~ T @ [points; 1]``;
    coincident points get the identity scale.
    """
    centre = points.mean(axis=-2, keepdims=True)
    spread = np.linalg.norm(points - centre, axis=-1).mean(axis=-1)
    scale = np.sqrt(2.0) / np.where(spread > 0, spread, 1.0)
    normalized = (points - centre) * scale[..., None, None]
    t = np.zeros(points.shape[:-2] + (3, 3))
    t[..., 0, 0] = t[..., 1, 1] = scale
    t[..., :2, 2] = -centre[..., 0, :] * scale[..., None]
    t[..., 2, 2] = 1.0
    return normalized, t


def fundamental_8pt(points1, points2):
    """Fit ``F`` (``x2^T F x1 = 0``) to N >= 8 correspondences with the normalized 8-point method.

    Parameters
    ----------
    points1, points2 : array_like, shape (..., N, 2)
        Pixels (or any 2D coordinates) of image 1 and image 2, N >= 8.

    Returns
    -------
    fundamental : ndarray, shape (..., 3, 3)
        Rank 2, unit Frobenius norm, in the coordinates given.
    valid : ndarray of bool, shape (...)
        False for degenerate data (a planar scene, a pure rotation,
        repeated points): the null space of the system is not 1-D.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> points = rng.uniform(-1, 1, (20, 3)) + [0, 0, 4]
    >>> x1 = 500 * points[:, :2] / points[:, 2:] + 320
    >>> moved = points + [0.5, 0.1, 0.0]
    >>> x2 = 500 * moved[:, :2] / moved[:, 2:] + 320
    >>> fundamental, valid = fundamental_8pt(x1, x2)
    >>> h1, h2 = np.c_[x1, np.ones(20)], np.c_[x2, np.ones(20)]
    >>> bool(valid), bool(np.abs(np.einsum("ni,ij,nj->n", h2, fundamental, h1)).max() < 1e-9)
    (True, True)
    """
    points1 = np.asarray(points1, dtype=np.float64)
    points2 = np.asarray(points2, dtype=np.float64)
    for name, pts in (("points1", points1), ("points2", points2)):
        if pts.ndim < 2 or pts.shape[-1] != 2:
            raise shape_error(name, "(..., N, 2)", pts)
    if points1.shape[-2] != points2.shape[-2]:
        raise ValueError(f"points1 has N={points1.shape[-2]} but points2 has N={points2.shape[-2]}")
    if points1.shape[-2] < 8:
        raise ValueError(f"points1 must have N >= 8; got N={points1.shape[-2]}")
    n1, t1 = hartley_normalization(points1)
    n2, t2 = hartley_normalization(points2)
    system = epipolar_system(n1, n2)
    # The 9 x 9 normal matrix has the same right singular vectors and is cheaper for large N.
    normal = np.swapaxes(system, -1, -2) @ system
    eigenvalues, eigenvectors = np.linalg.eigh(normal)
    sv = np.sqrt(np.clip(eigenvalues, 0.0, None))  # ascending
    valid = np.isfinite(sv).all(axis=-1) & (sv[..., 1] > DEGENERATE_RTOL * sv[..., -1])
    f = eigenvectors[..., :, 0].reshape(eigenvectors.shape[:-2] + (3, 3))
    u, s, vt = np.linalg.svd(f)
    s[..., 2] = 0.0
    f = (u * s[..., None, :]) @ vt
    f = np.swapaxes(t2, -1, -2) @ f @ t1
    norm = np.linalg.norm(f, axis=(-2, -1), keepdims=True)
    return f / np.where(norm > 0, norm, 1.0), valid

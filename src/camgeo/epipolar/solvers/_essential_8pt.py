"""The linear eight-point essential matrix on rays, projected onto the essential manifold.

Solves ``y2_i^T E y1_i = 0`` (i = 1..N, N >= 8) in the least-squares sense over
``||E|| = 1`` (the null vector of the 9 x 9 normal matrix), then replaces ``E`` by the
nearest essential matrix, singular values ``(1, 1, 0) / sqrt(2)`` (Hartley & Zisserman,
*Multiple View Geometry*, 2nd ed., sec. 11.1 and result 9.17 on rays).

Preconditions: N >= 8 pairs of rays (unit or any nonzero length) not all on one plane of
the scene; a null space of dimension > 1 (a planar scene, a pure rotation, repeated pairs)
is reported as ``valid=False``. Unbatched.
"""

from __future__ import annotations

import numpy as np

__all__ = ["essential_8pt"]

# The null space is 1-D when the second smallest singular value of the N x 9 system is
# above this fraction of the largest.
_NULL_SPACE_RTOL = 1e-6


def essential_8pt(rays1, rays2):
    """Least-squares essential matrix of N >= 8 ray pairs, projected to singular values (1, 1, 0).

    Parameters
    ----------
    rays1, rays2 : ndarray, shape (N, 3)
        Rays of camera 1 and camera 2, ``y2^T E y1 = 0``.

    Returns
    -------
    essential : ndarray, shape (3, 3)
        ``E`` with unit Frobenius norm, ``E = [t]_x R`` for ``cam2_from_cam1`` up to sign.
    valid : bool
        False when the null space of the system is not 1-D.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> points_cam1 = rng.uniform(-1, 1, (8, 3)) + [0, 0, 5]
    >>> points_cam2 = points_cam1 + [1.0, 0.0, 0.0]   # R = I, t = (1, 0, 0)
    >>> essential, valid = essential_8pt(points_cam1, points_cam2)
    >>> truth = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]]) / np.sqrt(2)
    >>> valid, bool(min(np.abs(essential - truth).max(), np.abs(essential + truth).max()) < 1e-9)
    (True, True)
    """
    system = (rays2[:, :, None] * rays1[:, None, :]).reshape(-1, 9)
    eigenvalues, vectors = np.linalg.eigh(system.T @ system)
    sv = np.sqrt(np.clip(eigenvalues, 0.0, None))
    valid = bool(np.all(np.isfinite(sv)) and sv[1] > _NULL_SPACE_RTOL * sv[-1])
    u, _, vt = np.linalg.svd(vectors[:, 0].reshape(3, 3))
    e = u @ np.diag([1.0, 1.0, 0.0]) @ vt / np.sqrt(2.0)
    return e, valid

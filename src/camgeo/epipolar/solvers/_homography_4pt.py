"""The four-point homography: the normalized DLT on minimal samples, batched.

Solves ``x2_i ~ H x1_i`` (i = 1..4) for ``H = img2_from_img1``: two rows of ``A h = 0``
per pair, ``h`` the null vector of the 8 x 9 system on Hartley-normalized points
(Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., alg. 4.2), by
:func:`camgeo.homogeneous.homography_dlt`.

Preconditions: four pairs per sample, no three collinear in either image (a degenerate
sample is reported as ``valid=False``). One solution per sample. Vectorized over samples.
"""

from __future__ import annotations

from camgeo.epipolar.solvers._samples import sample_pairs
from camgeo.homogeneous import homography_dlt

__all__ = ["homography_4pt"]


def homography_4pt(pixels1, pixels2):
    """Homographies ``img2_from_img1`` of four 2D correspondences, for S samples at once.

    Parameters
    ----------
    pixels1, pixels2 : array_like, shape (S, 4, 2) or (4, 2)
        Points (x, y) of image 1 and image 2, finite.

    Returns
    -------
    homographies : ndarray, shape (S, 3, 3) (or (3, 3))
        ``x2 ~ H x1``, scaled to ``H[2, 2] = 1`` (as :func:`camgeo.homogeneous.homography_dlt`).
    valid : ndarray of bool, shape (S,) (or ())
        False for a degenerate sample (repeated or collinear points).

    Raises
    ------
    ValueError
        If an argument is not (S, 4, 2) or (4, 2), or the two S differ.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> homography, valid = homography_4pt(square, 2.0 * square + [3.0, 1.0])
    >>> np.round(homography, 12) + 0.0, bool(valid)
    (array([[2., 0., 3.],
           [0., 2., 1.],
           [0., 0., 1.]]), True)
    """
    pixels1, pixels2, single = sample_pairs(("pixels1", "pixels2"), pixels1, pixels2, 4, 2)
    homographies, valid = _solve(pixels1, pixels2)
    return (homographies[0], valid[0]) if single else (homographies, valid)


def _solve(pixels1, pixels2):
    """The unchecked solver on float64 samples (S, 4, 2): ``(H (S, 3, 3), valid (S,))``."""
    return homography_dlt(pixels1, pixels2, check_finite=False)

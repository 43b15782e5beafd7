"""The two-view estimators of the RANSAC engine: fundamental, essential, homography.

Each follows :class:`camgeo.robust.Estimator`: vectorized minimal solvers in ``solve``,
squared residuals in pixels in ``squared_errors``, a least-squares refit in ``refine`` and
the chance inlier probability. :class:`FundamentalEstimator`: Hartley-normalized pixels,
7-point samples, Sampson distance. :class:`EssentialEstimator`: unit rays of any camera
model, 5-point samples, the ray-space Sampson error scaled to pixels.
:class:`HomographyEstimator`: 4-point DLT samples, the transfer error in image 2.

See docs/solvers.md, "The two-view estimators".
"""

from __future__ import annotations

import numpy as np

from camgeo import _compiled
from camgeo.epipolar.metrics import ray_sampson_squared
from camgeo.epipolar.solvers._essential_8pt import essential_8pt
from camgeo.epipolar.solvers._fundamental_7pt import _solve as _solve_7pt
from camgeo.epipolar.solvers._fundamental_8pt import (
    DEGENERATE_RTOL,
    fundamental_8pt,
    hartley_normalization,
)
from camgeo.epipolar.solvers._homography_4pt import _solve as _solve_4pt
from camgeo.epipolar.solvers._relpose_5pt import _MIX as MIX_5PT
from camgeo.epipolar.solvers._relpose_5pt import MAX_SOLUTIONS as MAX_5PT_SOLUTIONS
from camgeo.epipolar.solvers._relpose_5pt import _solve as _solve_5pt
from camgeo.lie import so3
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares

__all__ = ["FundamentalEstimator", "EssentialEstimator", "HomographyEstimator", "essential_8pt"]

# The null-space mix of the 5-point solver, as the kernel takes it (C-contiguous).
_MIX_5PT = np.ascontiguousarray(MIX_5PT, dtype=np.float64)


def _kernels():
    """The compiled kernels (``camgeo._core.epipolar``), or None inside
    ``with camgeo._compiled.references():`` (the vectorized reference)."""
    return _compiled.fast_path("epipolar")


def _indices(indices, num_data):
    """``indices`` (or all pairs) as the kernels take them: C-contiguous int64."""
    if indices is None:
        return np.arange(num_data, dtype=np.int64)
    return np.ascontiguousarray(indices, dtype=np.int64)


def _reference_score(estimator, models, indices, threshold_sq, bound=np.inf):
    """Inlier counts (M,) and MSAC costs (M,) from ``squared_errors`` (the reference score)."""
    errors = estimator.squared_errors(models, indices)
    counts = np.count_nonzero(errors < threshold_sq, axis=1)
    return counts, np.sum(np.fmin(errors, threshold_sq), axis=1)


def _compiled_errors(kernel, models, indices, num_data, *data):
    """Run an errors kernel of ``camgeo._core.epipolar``: squared errors (M, n)."""
    models = np.ascontiguousarray(models, dtype=np.float64)
    indices = _indices(indices, num_data)
    out = np.empty((len(models), len(indices)))
    kernel(models, *data, indices, out)
    return out


def _compiled_score(kernel, models, indices, num_data, threshold_sq, bound, *data):
    """Run a score kernel of ``camgeo._core.epipolar`` on contiguous float64 models."""
    models = np.ascontiguousarray(models, dtype=np.float64)
    indices = _indices(indices, num_data)
    counts = np.empty(len(models), dtype=np.int64)
    costs = np.empty(len(models))
    kernel(models, *data, indices, float(threshold_sq), float(bound), counts, costs)
    return counts, costs


class _CompiledScoring:
    """``squared_errors`` and ``score`` of an estimator, by the kernels of ``camgeo._core.epipolar``
    named ``_errors_kernel`` and ``_score_kernel`` on ``_kernel_data()``, or by the subclass's
    ``_reference_errors`` inside ``with camgeo._compiled.references():``."""

    _errors_kernel = ""
    _score_kernel = ""

    def _kernel_data(self):
        return self.pixels1, self.pixels2

    def squared_errors(self, models, indices=None):
        """Squared residuals (M, n) in pixels^2 of models (M, 3, 3) on ``indices`` (or all)."""
        kernels = _kernels()
        if kernels is None:
            return self._reference_errors(models, indices)
        kernel = getattr(kernels, self._errors_kernel)
        return _compiled_errors(kernel, models, indices, self.num_data, *self._kernel_data())

    def score(self, models, indices, threshold_sq, bound=np.inf):
        """Inlier counts (M,) and MSAC costs (M,) of models (M, 3, 3) on ``indices`` (or all)."""
        kernels = _kernels()
        if kernels is None:
            return _reference_score(self, models, indices, threshold_sq)
        kernel = getattr(kernels, self._score_kernel)
        data = self._kernel_data()
        return _compiled_score(kernel, models, indices, self.num_data, threshold_sq, bound, *data)


def _sampson_squared_pixels(fundamentals, h1, h2):
    """Squared Sampson distances (M, n) of homogeneous pixels (n, 3) under F (M, 3, 3)."""
    l2 = fundamentals @ h1.T  # (M, 3, n): F x1
    l1 = np.swapaxes(fundamentals, -1, -2) @ h2.T
    e = np.einsum("min,ni->mn", l2, h2)
    den = l2[:, 0] ** 2 + l2[:, 1] ** 2 + l1[:, 0] ** 2 + l1[:, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, e * e / np.where(den > 0, den, 1.0), np.inf)


def _band_probability(threshold, area, diagonal):
    """Chance that a random point of the image lies within ``threshold`` of a line across it.

    The Sampson distance splits the error over both images: a point of image 2
    is within Sampson distance t of its epipolar line when its distance to
    the line is below about ``sqrt(2) t``, so the band is ``2 sqrt(2) t`` wide;
    its length is at most the diagonal (an over-estimate: the conservative side).
    """
    return min(1.0, 2.0 * np.sqrt(2.0) * threshold * diagonal / area)


def _pixel_extent(pixels1, pixels2):
    """``(area, diagonal)`` of the box around the pixels (N, 2) of both images (sides >= 1)."""
    lo = np.minimum(pixels1.min(0), pixels2.min(0))
    hi = np.maximum(pixels1.max(0), pixels2.max(0))
    extent = np.maximum(hi - lo, 1.0)
    return float(extent[0] * extent[1]), float(np.hypot(*extent))


def fundamental_chance_probability(pixels1, pixels2, threshold):
    """The chance inlier probability of :class:`FundamentalEstimator` on pixels (N, 2)."""
    return _band_probability(threshold, *_pixel_extent(pixels1, pixels2))


def fundamental_refit(pixels1, pixels2, indices):
    """The normalized 8-point fit ``(F, valid)`` of the pairs ``indices`` of pixels (N, 2).

    :func:`~camgeo.epipolar.solvers.fundamental_8pt` on ``pixels[indices]``, by the
    compiled kernel (C++, ``cpp/epipolar/refit.h``): the normal matrix accumulated and
    solved without the N x 9 system, by Jacobi eigen-decompositions.
    """
    kernels = _kernels()
    if kernels is None:
        fundamental, valid = fundamental_8pt(pixels1[indices], pixels2[indices])
        return fundamental, bool(valid)
    fundamental = np.empty((3, 3))
    valid = kernels.fundamental_refit(
        np.ascontiguousarray(pixels1, dtype=np.float64),
        np.ascontiguousarray(pixels2, dtype=np.float64),
        _indices(indices, len(pixels1)),
        DEGENERATE_RTOL,
        fundamental,
    )
    return fundamental, bool(valid)


class FundamentalEstimator(_CompiledScoring):
    """Pixel correspondences for :func:`camgeo.robust.ransac`: 7-point samples, Sampson errors.

    Models are ``F`` (3, 3) in pixels, ``x2^T F x1 = 0``, unit norm, rank 2.
    """

    sample_size = 7
    _errors_kernel = "sampson_errors"
    _score_kernel = "sampson_score"

    def __init__(self, pixels1: np.ndarray, pixels2: np.ndarray):
        self.pixels1 = np.ascontiguousarray(pixels1, dtype=np.float64)
        self.pixels2 = np.ascontiguousarray(pixels2, dtype=np.float64)
        self.num_data = len(pixels1)
        self._n1, self._t1 = (np.ascontiguousarray(a) for a in hartley_normalization(self.pixels1))
        self._n2, self._t2 = (np.ascontiguousarray(a) for a in hartley_normalization(self.pixels2))
        ones = np.ones((self.num_data, 1))
        self._h1 = np.concatenate([pixels1, ones], 1)
        self._h2 = np.concatenate([pixels2, ones], 1)
        self._area, self._diagonal = _pixel_extent(pixels1, pixels2)

    def solve(self, samples):
        kernels = _kernels()
        if kernels is not None:
            models = np.empty((len(samples), 3, 3, 3))
            counts = np.empty(len(samples), dtype=np.int64)
            samples = np.ascontiguousarray(samples, dtype=np.int64)
            kernels.fundamental_7pt_batch(
                self._n1, self._n2, samples, self._t1, self._t2, models, counts
            )
            return models, counts
        models, counts = _solve_7pt(self._n1[samples], self._n2[samples])
        models = self._t2.T @ models @ self._t1
        models /= np.linalg.norm(models, axis=(-2, -1), keepdims=True).clip(1e-300)
        return models, counts

    def _reference_errors(self, models, indices):
        if indices is None:
            return _sampson_squared_pixels(models, self._h1, self._h2)
        return _sampson_squared_pixels(models, self._h1[indices], self._h2[indices])

    def refine(self, model, inliers):
        fundamental, valid = fundamental_refit(self.pixels1, self.pixels2, inliers)
        return fundamental if valid else None

    def chance_inlier_probability(self, threshold):
        return _band_probability(threshold, self._area, self._diagonal)


# Levenberg-Marquardt of refine_essential: iterations, the step of the forward differences
# (in radians: about sqrt(eps) for residuals of order 1), and the initial damping.
_LM_ITERATIONS = 10
_LM_DIFF_STEP = 1e-7
_LM_DAMPING = 1e-4
# The rotations (6, 2, 3, 3) of the 6 forward-difference steps (of U, then of V).
_LM_ROT_STEPS = np.ascontiguousarray(so3.exp((_LM_DIFF_STEP * np.eye(6)).reshape(6, 2, 3)))
_ESSENTIAL_DIAG = np.diag([1.0, 1.0, 0.0]) / np.sqrt(2.0)


def _signed_sampson(essentials, rays1, rays2):
    """Signed Sampson residuals (M, n) in radians, ``e / sqrt(gradient norm^2)``."""
    ey1 = essentials @ rays1.T
    ety2 = np.swapaxes(essentials, -1, -2) @ rays2.T
    e = np.einsum("min,ni->mn", ey1, rays2)
    den = np.einsum("min,min->mn", ey1, ey1) + np.einsum("min,min->mn", ety2, ety2) - 2 * e * e
    return e / np.sqrt(np.where(den > 1e-300, den, 1e-300))


def refine_essential(essential, rays1, rays2, iterations=_LM_ITERATIONS, weights=None):
    """Minimize the squared Sampson errors of ray pairs over the essential manifold.

    ``E = U diag(1, 1, 0) V^T`` with ``U, V`` rotations, updated as
    ``U exp(a), V exp(b)`` (6 parameters for the 5 degrees of freedom: the
    damping of Levenberg-Marquardt takes care of the redundant direction).
    The Jacobian is taken by forward differences, evaluated for the 6
    perturbed models at once. ``weights`` (n,), optional, weigh the squared
    residuals (iteratively reweighted least squares). At most ``iterations``
    rounds of up to 4 damped solves. Returns the refined ``E`` (unit norm), or
    None for fewer than 6 pairs.
    """
    sqrt_w = 1.0 if weights is None else np.sqrt(weights)
    if len(rays1) < 6:
        return None
    u, _, vt = np.linalg.svd(essential)
    if np.linalg.det(u) < 0:
        u = -u
    v = vt.T
    if np.linalg.det(v) < 0:
        v = -v
    kernels = _kernels()
    if kernels is None:
        return _refine_essential_optim(u, v, rays1, rays2, 4 * int(iterations), weights)
    # A private loop (C++, cpp/epipolar/refine_essential.cpp) for speed: RANSAC's local
    # optimization calls it per hypothesis, where building a camgeo.optim Problem costs more
    # than the fit; tests/epipolar/test_kernels.py holds it to camgeo.optim.
    sqrt_w = np.broadcast_to(np.asarray(sqrt_w, dtype=np.float64), (len(rays1),))
    out = np.empty((3, 3))
    kernels.refine_essential_lm(
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(v, dtype=np.float64),
        np.ascontiguousarray(rays1, dtype=np.float64),
        np.ascontiguousarray(rays2, dtype=np.float64),
        np.ascontiguousarray(sqrt_w),
        _LM_ROT_STEPS,
        int(iterations),
        _LM_DIFF_STEP,
        _LM_DAMPING,
        out,
    )
    return out


def _refine_essential_optim(u, v, rays1, rays2, max_iterations, weights=None):
    """The reference of :func:`refine_essential`: the same cost and Jacobian, by camgeo.optim.

    The parameters are the step ``(a, b)`` (6,) from the start, ``E = U exp(a) D (V exp(b))^T``.
    """
    steps = _LM_DIFF_STEP * np.eye(6)

    def essentials(deltas):
        rot = so3.exp(deltas.reshape(-1, 2, 3))
        return (u @ rot[:, 0]) @ _ESSENTIAL_DIAG @ np.swapaxes(v @ rot[:, 1], -1, -2)

    def sampson(delta):
        moved = essentials(np.concatenate([delta[None], delta + steps]))
        values = _signed_sampson(moved, rays1, rays2)
        return values[0], [((values[1:] - values[0]) / _LM_DIFF_STEP).T]

    problem = Problem(
        [ParameterBlock("step", np.zeros(6))],
        [ResidualGroup("sampson", sampson, ["step"], weights=weights)],
    )
    result = solve_least_squares(problem, max_iterations=max_iterations)
    return essentials(np.asarray(result.values["step"])[None])[0]


class EssentialEstimator(_CompiledScoring):
    """Ray pairs for :func:`camgeo.robust.ransac`: 5-point samples, Sampson errors in pixels.

    Parameters
    ----------
    rays1, rays2 : ndarray, shape (N, 3)
        Unit rays of cameras 1 and 2 (any camera model).
    focal_px : float
        The focal length (pixels per radian near the axis) that turns the
        ray-space Sampson error into pixels.
    usable : ndarray of bool, shape (N,), optional
        False for pairs that must never count as inliers.
    image_area_px : float, optional
        The image area for the chance inlier probability.
    """

    sample_size = 5
    _errors_kernel = "ray_sampson_errors"
    _score_kernel = "ray_sampson_score"

    def __init__(self, rays1, rays2, focal_px, *, usable=None, image_area_px=None):
        self.rays1 = np.ascontiguousarray(rays1, dtype=np.float64)
        self.rays2 = np.ascontiguousarray(rays2, dtype=np.float64)
        self.num_data = len(rays1)
        self._usable_all = None
        self.focal_px = float(focal_px)
        self._f2 = self.focal_px**2
        self._usable = usable
        self._area = image_area_px

    def solve(self, samples):
        kernels = _kernels()
        if kernels is not None:
            models = np.empty((len(samples), MAX_5PT_SOLUTIONS, 3, 3))
            counts = np.empty(len(samples), dtype=np.int64)
            rays1 = np.ascontiguousarray(self.rays1[samples])
            rays2 = np.ascontiguousarray(self.rays2[samples])
            kernels.relpose_5pt_batch(rays1, rays2, _MIX_5PT, models, counts)
            return models, counts
        return _solve_5pt(self.rays1[samples], self.rays2[samples])

    def _kernel_data(self):
        return self.rays1, self.rays2, self._usable_mask(), self._f2

    def _reference_errors(self, models, indices):
        if indices is None:
            errors = ray_sampson_squared(models, self.rays1, self.rays2) * self._f2
            usable = self._usable
        else:
            errors = ray_sampson_squared(models, self.rays1[indices], self.rays2[indices])
            errors *= self._f2
            usable = None if self._usable is None else self._usable[indices]
        if usable is not None:
            errors[:, ~usable] = np.inf
        return errors

    def _usable_mask(self):
        if self._usable_all is None:
            self._usable_all = (
                np.ones(self.num_data, dtype=bool)
                if self._usable is None
                else np.ascontiguousarray(self._usable, dtype=bool)
            )
        return self._usable_all

    def refine(self, model, inliers):
        """Levenberg-Marquardt on the Sampson errors of ``inliers``, from ``model``."""
        return refine_essential(model, self.rays1[inliers], self.rays2[inliers])

    def chance_inlier_probability(self, threshold):
        if self._area is None:
            return 0.0
        return _band_probability(threshold, self._area, np.sqrt(2.0 * self._area))


_H_RTOL = float(np.sqrt(np.finfo(np.float64).eps))


def homography_normal_dlt(points_src, points_dst):
    """The normalized DLT of N >= 4 pairs (N, 2) through its 9 x 9 normal matrix.

    The same fit, degeneracy tests and scaling as :func:`camgeo.homogeneous.homography_dlt`
    (repeated points, a rank-deficient system, a singular solution; ``H[2, 2] = 1``), with
    the null vector from ``eigh`` of ``A^T A`` instead of an SVD of the 2N x 9 system ``A``:
    several times cheaper for N = 1000, and as accurate on Hartley-normalized points.
    Returns ``(H, valid)``.
    """
    params = []
    normalized = []
    for points in (points_src, points_dst):
        centre = points.mean(axis=0)
        centred = points - centre
        spread = np.sqrt(np.sum(centred * centred, axis=1)).mean()
        scale = np.sqrt(2.0) / (spread if spread > 0 else 1.0)
        params += [centre[0], centre[1], scale, spread, np.abs(points).max()]
        normalized.append(centred * scale)
    src, dst = normalized
    n = len(src)
    system = np.zeros((2 * n, 9))
    system[:n, 0:2], system[:n, 2] = -src, -1.0
    system[n:, 3:5], system[n:, 5] = -src, -1.0
    system[:n, 6:8], system[:n, 8] = dst[:, :1] * src, dst[:, 0]
    system[n:, 6:8], system[n:, 8] = dst[:, 1:] * src, dst[:, 1]
    return _homography_from_normal(system.T @ system, params)


def _homography_from_normal(normal, params):
    """``(H, valid)`` of the DLT normal matrix (9, 9) and the normalization ``params`` (10,).

    ``params``: centroid, scale,
    spread and largest |coordinate| of the source points, then of the destination points.
    """
    c1x, c1y, s1, spread1, largest1, c2x, c2y, s2, spread2, largest2 = (float(p) for p in params)
    eigenvalues, vectors = np.linalg.eigh(normal)
    sv = np.sqrt(np.clip(eigenvalues, 0.0, None))
    h_n = vectors[:, 0].reshape(3, 3)
    valid = spread1 > _H_RTOL * largest1 and spread2 > _H_RTOL * largest2
    valid = valid and bool(np.all(np.isfinite(sv))) and sv[1] > _H_RTOL * sv[-1]
    valid = valid and abs(np.linalg.det(h_n)) > _H_RTOL / np.sqrt(27.0)
    t_src = np.array([[s1, 0.0, -s1 * c1x], [0.0, s1, -s1 * c1y], [0.0, 0.0, 1.0]])
    inv_dst = np.array([[1.0 / s2, 0.0, c2x], [0.0, 1.0 / s2, c2y], [0.0, 0.0, 1.0]])
    h = inv_dst @ h_n @ t_src
    norm = np.linalg.norm(h)
    h22 = h[2, 2]
    return h / (h22 if abs(h22) > _H_RTOL * norm else np.copysign(norm, h22)), bool(valid)


class HomographyEstimator(_CompiledScoring):
    """Pixel correspondences for :func:`camgeo.robust.ransac`: 4-point DLT, transfer errors.

    Models are ``img2_from_img1`` (3, 3); the residual is the distance in
    pixels in image 2 between ``H x1`` and ``x2`` (``inf`` where ``H x1`` is at
    infinity).
    """

    sample_size = 4
    _errors_kernel = "transfer_errors"
    _score_kernel = "transfer_score"

    def __init__(self, pixels1, pixels2):
        self.pixels1 = np.ascontiguousarray(pixels1, dtype=np.float64)
        self.pixels2 = np.ascontiguousarray(pixels2, dtype=np.float64)
        self.num_data = len(pixels1)
        self._h1 = np.concatenate([pixels1, np.ones((self.num_data, 1))], 1)
        extent = np.maximum(np.ptp(pixels2, axis=0), 1.0)
        self._area = float(extent[0] * extent[1])

    def solve(self, samples):
        kernels = _kernels()
        if kernels is not None:
            h = np.empty((len(samples), 3, 3))
            valid = np.empty(len(samples), dtype=bool)
            src = np.ascontiguousarray(self.pixels1[samples])
            dst = np.ascontiguousarray(self.pixels2[samples])
            kernels.homography_4pt_batch(src, dst, h, valid)
            return h[:, None], valid[:, None]
        h, valid = _solve_4pt(self.pixels1[samples], self.pixels2[samples])
        return np.asarray(h)[:, None], np.asarray(valid)[:, None]

    def _reference_errors(self, models, indices):
        h1 = self._h1 if indices is None else self._h1[indices]
        p2 = self.pixels2 if indices is None else self.pixels2[indices]
        mapped = models @ h1.T  # (M, 3, n)
        w = mapped[:, 2]
        ok = np.abs(w) > 1e-12 * np.abs(mapped).max(axis=1)
        safe = np.where(ok, w, 1.0)
        dx = mapped[:, 0] / safe - p2[:, 0]
        dy = mapped[:, 1] / safe - p2[:, 1]
        return np.where(ok, dx * dx + dy * dy, np.inf)

    def refine(self, model, inliers):
        kernels = _kernels()
        if kernels is None:
            h, valid = homography_normal_dlt(self.pixels1[inliers], self.pixels2[inliers])
        else:
            h = np.empty((3, 3))
            indices = _indices(inliers, self.num_data)
            valid = kernels.homography_refit(self.pixels1, self.pixels2, indices, h)
        return h if valid else None

    def chance_inlier_probability(self, threshold):
        return min(1.0, np.pi * threshold * threshold / self._area)

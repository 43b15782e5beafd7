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
from camgeo.epipolar.solvers._fundamental_7pt import _solve as _solve_7pt
from camgeo.epipolar.solvers._fundamental_8pt import (
    DEGENERATE_RTOL,
    fundamental_8pt,
    hartley_normalization,
)
from camgeo.epipolar.solvers._relpose_5pt import _MIX as MIX_5PT
from camgeo.epipolar.solvers._relpose_5pt import MAX_SOLUTIONS as MAX_5PT_SOLUTIONS
from camgeo.epipolar.solvers._relpose_5pt import _solve as _solve_5pt
from camgeo.homogeneous import homography_dlt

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


class FundamentalEstimator:
    """Pixel correspondences for :func:`camgeo.robust.ransac`: 7-point samples, Sampson errors.

    Models are ``F`` (3, 3) in pixels, ``x2^T F x1 = 0``, unit norm, rank 2.
    """

    sample_size = 7

    def __init__(self, pixels1: np.ndarray, pixels2: np.ndarray):
        self.pixels1 = np.ascontiguousarray(pixels1, dtype=np.float64)
        self.pixels2 = np.ascontiguousarray(pixels2, dtype=np.float64)
        self.num_data = len(pixels1)
        self._n1, self._t1 = (np.ascontiguousarray(a) for a in hartley_normalization(self.pixels1))
        self._n2, self._t2 = (np.ascontiguousarray(a) for a in hartley_normalization(self.pixels2))
        ones = np.ones((self.num_data, 1))
        self._h1 = np.concatenate([pixels1, ones], 1)
        self._h2 = np.concatenate([pixels2, ones], 1)
        lo = np.minimum(pixels1.min(0), pixels2.min(0))
        hi = np.maximum(pixels1.max(0), pixels2.max(0))
        extent = np.maximum(hi - lo, 1.0)
        self._area, self._diagonal = float(extent[0] * extent[1]), float(np.hypot(*extent))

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

    def squared_errors(self, models, indices=None):
        kernels = _kernels()
        if kernels is not None:
            return _compiled_errors(
                kernels.sampson_errors, models, indices, self.num_data, self.pixels1, self.pixels2
            )
        if indices is None:
            return _sampson_squared_pixels(models, self._h1, self._h2)
        return _sampson_squared_pixels(models, self._h1[indices], self._h2[indices])

    def score(self, models, indices, threshold_sq, bound=np.inf):
        """Inlier counts (M,) and MSAC costs (M,) of models (M, 3, 3) on ``indices`` (or all)."""
        kernels = _kernels()
        if kernels is None:
            return _reference_score(self, models, indices, threshold_sq)
        return _compiled_score(
            kernels.sampson_score,
            models,
            indices,
            self.num_data,
            threshold_sq,
            bound,
            self.pixels1,
            self.pixels2,
        )

    def refine(self, model, inliers):
        fundamental, valid = fundamental_refit(self.pixels1, self.pixels2, inliers)
        return fundamental if valid else None

    def chance_inlier_probability(self, threshold):
        return _band_probability(threshold, self._area, self._diagonal)


def essential_8pt(rays1, rays2):
    """Least-squares essential matrix of N >= 8 ray pairs, projected to singular values (1, 1, 0).

    Returns ``(E, valid)``; ``valid`` is False when the null space is not 1-D.
    """
    system = (rays2[:, :, None] * rays1[:, None, :]).reshape(-1, 9)
    eigenvalues, vectors = np.linalg.eigh(system.T @ system)
    sv = np.sqrt(np.clip(eigenvalues, 0.0, None))
    valid = bool(np.all(np.isfinite(sv)) and sv[1] > 1e-6 * sv[-1])
    u, _, vt = np.linalg.svd(vectors[:, 0].reshape(3, 3))
    e = u @ np.diag([1.0, 1.0, 0.0]) @ vt / np.sqrt(2.0)
    return e, valid


def _so3_exp(w):
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues)."""
    angle = np.linalg.norm(w, axis=-1)[..., None, None]
    k = np.zeros(w.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


# Levenberg-Marquardt of refine_essential: iterations, the step of the forward differences
# (in radians: about sqrt(eps) for residuals of order 1), and the initial damping.
_LM_ITERATIONS = 10
_LM_DIFF_STEP = 1e-7
_LM_DAMPING = 1e-4
# The rotations (6, 2, 3, 3) of the 6 forward-difference steps (of U, then of V).
_LM_ROT_STEPS = np.ascontiguousarray(_so3_exp((_LM_DIFF_STEP * np.eye(6)).reshape(6, 2, 3)))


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
    residuals (iteratively reweighted least squares). Returns the refined
    ``E`` (unit norm), or None for fewer than 6 pairs.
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
    diag = np.diag([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    rot_steps = _LM_ROT_STEPS
    kernels = _kernels()
    if kernels is not None:  # the same loop, compiled
        sqrt_w = np.broadcast_to(np.asarray(sqrt_w, dtype=np.float64), (len(rays1),))
        out = np.empty((3, 3))
        kernels.refine_essential_lm(
            np.ascontiguousarray(u, dtype=np.float64),
            np.ascontiguousarray(v, dtype=np.float64),
            np.ascontiguousarray(rays1, dtype=np.float64),
            np.ascontiguousarray(rays2, dtype=np.float64),
            np.ascontiguousarray(sqrt_w),
            rot_steps,
            int(iterations),
            _LM_DIFF_STEP,
            _LM_DAMPING,
            out,
        )
        return out

    def model(u, v):
        return u @ diag @ v.T

    r = _signed_sampson(model(u, v)[None], rays1, rays2)[0] * sqrt_w
    cost = float(r @ r)
    damping = _LM_DAMPING
    for _ in range(iterations):
        us = u @ rot_steps[:, 0]
        vs = v @ rot_steps[:, 1]
        moved = _signed_sampson(us @ diag @ np.swapaxes(vs, -1, -2), rays1, rays2) * sqrt_w
        jac = (moved - r) / (_LM_DIFF_STEP)  # (6, n)
        jtj = jac @ jac.T
        g = jac @ r
        improved = False
        for _ in range(4):
            delta = -np.linalg.solve(jtj + damping * (np.diag(np.diag(jtj)) + 1e-12 * np.eye(6)), g)
            rot = _so3_exp(delta.reshape(2, 3))
            nu, nv = u @ rot[0], v @ rot[1]
            nr = _signed_sampson(model(nu, nv)[None], rays1, rays2)[0] * sqrt_w
            new_cost = float(nr @ nr)
            if new_cost < cost:
                u, v, r = nu, nv, nr
                improved = cost - new_cost > 1e-10 * cost
                cost = new_cost
                damping *= 0.3
                break
            damping *= 10.0
        if not improved:
            break
    return model(u, v)


class EssentialEstimator:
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

    def squared_errors(self, models, indices=None):
        kernels = _kernels()
        if kernels is not None:
            data = (self.rays1, self.rays2, self._usable_mask(), self._f2)
            return _compiled_errors(
                kernels.ray_sampson_errors, models, indices, self.num_data, *data
            )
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

    def score(self, models, indices, threshold_sq, bound=np.inf):
        """Inlier counts (M,) and MSAC costs (M,) of models (M, 3, 3) on ``indices`` (or all)."""
        kernels = _kernels()
        if kernels is None:
            return _reference_score(self, models, indices, threshold_sq)
        return _compiled_score(
            kernels.ray_sampson_score,
            models,
            indices,
            self.num_data,
            threshold_sq,
            bound,
            self.rays1,
            self.rays2,
            self._usable_mask(),
            self._f2,
        )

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


class HomographyEstimator:
    """Pixel correspondences for :func:`camgeo.robust.ransac`: 4-point DLT, transfer errors.

    Models are ``img2_from_img1`` (3, 3); the residual is the distance in
    pixels in image 2 between ``H x1`` and ``x2`` (``inf`` where ``H x1`` is at
    infinity).
    """

    sample_size = 4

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
        h, valid = homography_dlt(self.pixels1[samples], self.pixels2[samples], check_finite=False)
        return np.asarray(h)[:, None], np.asarray(valid)[:, None]

    def score(self, models, indices, threshold_sq, bound=np.inf):
        """Inlier counts (M,) and MSAC costs (M,) of models (M, 3, 3) on ``indices`` (or all)."""
        kernels = _kernels()
        if kernels is None:
            return _reference_score(self, models, indices, threshold_sq)
        return _compiled_score(
            kernels.transfer_score,
            models,
            indices,
            self.num_data,
            threshold_sq,
            bound,
            self.pixels1,
            self.pixels2,
        )

    def squared_errors(self, models, indices=None):
        kernels = _kernels()
        if kernels is not None:
            return _compiled_errors(
                kernels.transfer_errors, models, indices, self.num_data, self.pixels1, self.pixels2
            )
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

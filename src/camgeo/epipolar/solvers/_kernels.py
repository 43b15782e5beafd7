"""Compiled NumPy fast path of the two-view RANSAC hot spots (numba; imported only when used).

Per sample or per (model, point), the same algorithms as the vectorized
references, which stay the reference and are what runs without numba:

- :func:`fundamental_7pt_batch`: the seven-point solver of
  ``fundamental_7pt._solve`` (null space of the 7 x 9 system, the cubic
  ``det(F2 + a (F1 - F2)) = 0``, the same tolerances), with the 2-D null
  space from Gaussian elimination (row pivoting; full pivoting where that
  is ill-conditioned) instead of an SVD and the cubic's real roots in
  closed form (polished by Newton) instead of a companion eigenproblem;
  then the denormalization ``T2^T F T1`` of the estimator. Any basis of the
  null space spans the same pencil: the solutions agree with the reference
  up to sign and order.
- :func:`homography_4pt_batch`: ``camgeo.homogeneous.homography_dlt`` on
  four points (Hartley normalization, the same degeneracy tests), with the
  homography in closed form through the projective basis of each point set
  (``H = M2 M1^-1``, ``M`` mapping the canonical frame to the four points)
  instead of an 8 x 9 SVD.
- :func:`relpose_5pt_batch`: the constraints of ``relpose_5pt`` and Nister's
  degree-10 polynomial (see the function) instead of the 10 x 10 action
  matrix's eigenproblem.
- :func:`sampson_score`, :func:`transfer_score`, :func:`ray_sampson_score`
  (and the ``*_errors`` kernels of the same residuals): the inlier count
  and MSAC cost (``sum min(e^2, t^2)``) of many models on a set of points,
  the residuals of ``estimators._sampson_squared_pixels``,
  ``HomographyEstimator.squared_errors`` and ``metrics.ray_sampson_squared``
  (the same formulas, inf where they give inf, NaN an outlier), without the
  (models x points) temporaries. Many models are scored with the loop over
  the models inside, which LLVM vectorizes; a few with a finite ``bound``,
  model by model, each stopping at the point where its cost reaches the
  bound (it cannot beat a model of that cost: MSAC costs only grow), so that
  its cost is then only known to be ``>= bound``.
- The refits: the normal matrices of the normalized 8-point and DLT
  systems, the whole 8-point refit (Jacobi eigen-decompositions), and the
  Levenberg-Marquardt loop of ``estimators.refine_essential``.

Why compiled: the references make a few dozen array passes per RANSAC batch
and per checkpoint of the early rejection, and the batched SVDs of tiny
matrices cost ~9 us per sample in LAPACK; these loops cost well under a
microsecond per sample or per hundred residuals.
``tests/epipolar/test_kernels.py`` holds each kernel to its reference.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from camgeo.epipolar.solvers import _poly

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

# The tolerances of the references (fundamental_7pt._RANK_RTOL and the 1e-12 lead of its
# cubic; homography_dlt's sqrt(eps)).
_RANK_RTOL_7PT = 1e-10
_LEAD_TOL = 1e-12
_H_RTOL = math.sqrt(np.finfo(np.float64).eps)
_NEWTON_STEPS = 2
# The scores loop over the models inside (vectorized, about 1.3 ns per residual) rather than
# stop each model at the bound (about 5 ns per residual) from this many models on: the
# bound saves fewer than three quarters of the residuals of the inner samples.
_VECTOR_MODELS = 8


# Linear algebra ------------------------------------------------------------------------------


@_jit
def _null_space(a, rows, cols, rtol, basis, perm, x):
    """Null space of ``a[:rows, :cols]`` by Gaussian elimination with full pivoting.

    ``a`` is overwritten; ``perm`` (cols,) int and ``x`` (cols,) are work space. Writes
    the ``cols - rows`` vectors with a 1 in one free coordinate and 0 in the others into
    ``basis[:cols - rows, :cols]``; returns False when a pivot falls below ``rtol`` times
    the first (largest) one: rank below ``rows``.
    """
    for j in range(cols):
        perm[j] = j
    first = 0.0
    for k in range(rows):
        best, bi, bj = -1.0, k, k
        for i in range(k, rows):
            for j in range(k, cols):
                v = abs(a[i, j])
                if v > best:
                    best, bi, bj = v, i, j
        if k == 0:
            first = best
        if not (best > rtol * first) or not (best > 0.0):
            return False
        if bi != k:
            for j in range(k, cols):
                a[k, j], a[bi, j] = a[bi, j], a[k, j]
        if bj != k:
            for i in range(rows):
                a[i, k], a[i, bj] = a[i, bj], a[i, k]
            perm[k], perm[bj] = perm[bj], perm[k]
        inv = 1.0 / a[k, k]
        for i in range(k + 1, rows):
            f = a[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, cols):
                    a[i, j] -= f * a[k, j]
    for q in range(cols - rows):
        for j in range(rows, cols):
            x[j] = 0.0
        x[rows + q] = 1.0
        for i in range(rows - 1, -1, -1):
            total = a[i, rows + q]
            for j in range(i + 1, rows):
                total += a[i, j] * x[j]
            x[i] = -total / a[i, i]
        for j in range(cols):
            basis[q, perm[j]] = x[j]
    return True


@_jit
def _null_space_rows(a, rows, cols, rtol, basis, perm, x):
    """:func:`_null_space` with row pivoting only (columns in order), falling back to full
    pivoting when a pivot is below 1e-2 of the largest so far (from a copy of ``a``).

    Twice as fast on the 7 x 9 epipolar systems; the fallback keeps the accuracy of full
    pivoting on the ill-conditioned orders (the solutions agree with the SVD reference to
    1e-9 but for one sample in a thousand, to 1e-7).
    """
    saved = a.copy()
    largest = 0.0
    for k in range(rows):
        p = k
        for i in range(k + 1, rows):
            if abs(a[i, k]) > abs(a[p, k]):
                p = i
        pivot = abs(a[p, k])
        largest = max(largest, pivot)
        if not (pivot > 1e-2 * largest):
            return _null_space(saved, rows, cols, rtol, basis, perm, x)
        if p != k:
            for j in range(k, cols):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        inv = 1.0 / a[k, k]
        for i in range(k + 1, rows):
            f = a[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, cols):
                    a[i, j] -= f * a[k, j]
    for q in range(cols - rows):
        for j in range(rows, cols):
            x[j] = 0.0
        x[rows + q] = 1.0
        for i in range(rows - 1, -1, -1):
            total = a[i, rows + q]
            for j in range(i + 1, rows):
                total += a[i, j] * x[j]
            x[i] = -total / a[i, i]
        for j in range(cols):
            basis[q, j] = x[j]
    return True


@_jit
def _det3(m):
    return (
        m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
        - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
        + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
    )


@_jit
def _adjugate3(m, out):
    out[0, 0] = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    out[0, 1] = m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]
    out[0, 2] = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    out[1, 0] = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    out[1, 1] = m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
    out[1, 2] = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    out[2, 0] = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    out[2, 1] = m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]
    out[2, 2] = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]


@_jit
def _trace_product(a, b):
    """trace(a @ b) of 3 x 3 matrices."""
    total = 0.0
    for i in range(3):
        for j in range(3):
            total += a[i, j] * b[j, i]
    return total


@_jit
def _cubic_roots(c3, c2, c1, c0, roots):
    """Real roots of ``c3 a^3 + c2 a^2 + c1 a + c0`` (c3 != 0), Newton-polished; their count."""
    p, q, r = c2 / c3, c1 / c3, c0 / c3
    big_q = (p * p - 3.0 * q) / 9.0
    big_r = (2.0 * p * p * p - 9.0 * p * q + 27.0 * r) / 54.0
    count = 0
    if big_r * big_r < big_q * big_q * big_q:
        theta = math.acos(min(max(big_r / math.sqrt(big_q * big_q * big_q), -1.0), 1.0))
        s = -2.0 * math.sqrt(big_q)
        for k in range(3):
            roots[k] = s * math.cos((theta + 2.0 * math.pi * k) / 3.0) - p / 3.0
        count = 3
    else:
        a = -math.copysign(1.0, big_r) * (abs(big_r) + math.sqrt(big_r * big_r - big_q**3)) ** (
            1.0 / 3.0
        )
        b = big_q / a if a != 0.0 else 0.0
        roots[0] = a + b - p / 3.0
        count = 1
    for k in range(count):
        x = roots[k]
        for _ in range(_NEWTON_STEPS):
            f = ((x + p) * x + q) * x + r
            df = (3.0 * x + 2.0 * p) * x + q
            if df == 0.0:
                break
            x -= f / df
        roots[k] = x
    return count


# Seven-point fundamental matrix --------------------------------------------------------------


@_jit
def fundamental_7pt_batch(points1, points2, samples, t1, t2, out, counts):
    """Fundamentals ``out`` (S, 3, 3, 3) and counts (S,) of the samples (S, 7) of indices
    into the points (N, 2) of both images.

    The solutions are for the points as given, then mapped by ``T2^T F T1`` (pass
    identities for none) and scaled to unit Frobenius norm; the unused slots are 0.
    """
    s = samples.shape[0]
    system = np.empty((7, 9))
    basis = np.empty((2, 9))
    perm = np.empty(9, dtype=np.int64)
    work = np.empty(9)
    f1 = np.empty((3, 3))
    d = np.empty((3, 3))
    adj = np.empty((3, 3))
    cand = np.empty((3, 3))
    tmp = np.empty((3, 3))
    roots = np.empty(3)
    for k in range(s):
        for i in range(7):
            idx = samples[k, i]
            x1, y1 = points1[idx, 0], points1[idx, 1]
            x2, y2 = points2[idx, 0], points2[idx, 1]
            system[i, 0], system[i, 1], system[i, 2] = x2 * x1, x2 * y1, x2
            system[i, 3], system[i, 4], system[i, 5] = y2 * x1, y2 * y1, y2
            system[i, 6], system[i, 7], system[i, 8] = x1, y1, 1.0
        out[k] = 0.0
        counts[k] = 0
        if not _null_space_rows(system, 7, 9, _RANK_RTOL_7PT, basis, perm, work):
            continue
        # F2 = basis[1], D = F1 - F2; det(F2 + a D) = c3 a^3 + c2 a^2 + c1 a + c0.
        for i in range(3):
            for j in range(3):
                f1[i, j] = basis[1, 3 * i + j]
                d[i, j] = basis[0, 3 * i + j] - basis[1, 3 * i + j]
        c0 = _det3(f1)
        c3 = _det3(d)
        _adjugate3(f1, adj)
        c1 = _trace_product(adj, d)
        _adjugate3(d, adj)
        c2 = _trace_product(adj, f1)
        scale = max(max(abs(c0), abs(c1)), max(abs(c2), abs(c3)))
        if not (scale > 0.0) or not (abs(c3) > _LEAD_TOL * scale):
            continue
        num = _cubic_roots(c3, c2, c1, c0, roots)
        for r in range(num):
            a = roots[r]
            if not math.isfinite(a):
                continue
            for i in range(3):
                for j in range(3):
                    cand[i, j] = f1[i, j] + a * d[i, j]
            # T2^T F T1
            for i in range(3):
                for j in range(3):
                    tmp[i, j] = (
                        cand[i, 0] * t1[0, j] + cand[i, 1] * t1[1, j] + cand[i, 2] * t1[2, j]
                    )
            norm = 0.0
            c = counts[k]
            for i in range(3):
                for j in range(3):
                    v = t2[0, i] * tmp[0, j] + t2[1, i] * tmp[1, j] + t2[2, i] * tmp[2, j]
                    out[k, c, i, j] = v
                    norm += v * v
            if not (norm > 0.0) or not math.isfinite(norm):
                out[k, c] = 0.0
                continue
            inv = 1.0 / math.sqrt(norm)
            for i in range(3):
                for j in range(3):
                    out[k, c, i, j] *= inv
            counts[k] = c + 1


# Four-point homography -----------------------------------------------------------------------


@_jit
def _hartley4(points, k, out):
    """Hartley-normalize the 4 points ``points[k]`` into ``out`` (4, 2); centroid, scale, ok."""
    cx = 0.25 * (points[k, 0, 0] + points[k, 1, 0] + points[k, 2, 0] + points[k, 3, 0])
    cy = 0.25 * (points[k, 0, 1] + points[k, 1, 1] + points[k, 2, 1] + points[k, 3, 1])
    spread = 0.0
    largest = 0.0
    for i in range(4):
        dx, dy = points[k, i, 0] - cx, points[k, i, 1] - cy
        spread += math.sqrt(dx * dx + dy * dy)
        largest = max(largest, max(abs(points[k, i, 0]), abs(points[k, i, 1])))
    spread *= 0.25
    ok = spread > _H_RTOL * largest
    scale = math.sqrt(2.0) / (spread if ok else 1.0)
    for i in range(4):
        out[i, 0] = (points[k, i, 0] - cx) * scale
        out[i, 1] = (points[k, i, 1] - cy) * scale
    return cx, cy, scale, ok


@_jit
def _basis_map(p, m):
    """``m`` (3, 3) with columns ``l_i p_i`` mapping e1, e2, e3, (1, 1, 1) to the 4 points."""
    for i in range(3):
        m[0, i], m[1, i], m[2, i] = p[i, 0], p[i, 1], 1.0
    det = _det3(m)
    adj = np.empty((3, 3))
    _adjugate3(m, adj)
    for i in range(3):
        lam = (adj[i, 0] * p[3, 0] + adj[i, 1] * p[3, 1] + adj[i, 2]) / det
        for r in range(3):
            m[r, i] *= lam


@_jit
def _collinear(p):
    """Whether three of the 4 normalized points are collinear (twice an area <= rtol)."""
    for a in range(4):
        i, j, k = (a + 1) % 4, (a + 2) % 4, (a + 3) % 4
        area = (p[j, 0] - p[i, 0]) * (p[k, 1] - p[i, 1]) - (p[j, 1] - p[i, 1]) * (p[k, 0] - p[i, 0])
        if abs(area) <= _H_RTOL:
            return True
    return False


@_jit
def homography_4pt_batch(src, dst, out, valid):
    """Homographies ``out`` (S, 3, 3) (``dst ~ H src``) and ``valid`` (S,) of samples (S, 4, 2).

    Scaled as ``homography_dlt`` scales them: ``H[2, 2] = 1`` where
    ``|H[2, 2]| > sqrt(eps) ||H||_F``, else unit norm with ``H[2, 2] >= 0``.
    """
    s = src.shape[0]
    ps = np.empty((4, 2))
    pd = np.empty((4, 2))
    ms = np.empty((3, 3))
    md = np.empty((3, 3))
    inv = np.empty((3, 3))
    hn = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for k in range(s):
        cxs, cys, ss, ok_s = _hartley4(src, k, ps)
        cxd, cyd, sd, ok_d = _hartley4(dst, k, pd)
        ok = ok_s and ok_d and not _collinear(ps) and not _collinear(pd)
        if ok:
            _basis_map(ps, ms)
            _basis_map(pd, md)
            _adjugate3(ms, inv)  # ms^-1 up to scale
            norm = 0.0
            for i in range(3):
                for j in range(3):
                    v = md[i, 0] * inv[0, j] + md[i, 1] * inv[1, j] + md[i, 2] * inv[2, j]
                    hn[i, j] = v
                    norm += v * v
            ok = norm > 0.0 and math.isfinite(norm)
        if ok:
            norm = math.sqrt(norm)
            for i in range(3):
                for j in range(3):
                    hn[i, j] /= norm
            ok = abs(_det3(hn)) > _H_RTOL / math.sqrt(27.0)
        if not ok:
            for i in range(3):
                for j in range(3):
                    out[k, i, j] = 1.0 if i == j else 0.0
            valid[k] = False
            continue
        # H = T_dst^-1 Hn T_src, T = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]].
        for i in range(3):
            tmp[i, 0] = hn[i, 0] * ss
            tmp[i, 1] = hn[i, 1] * ss
            tmp[i, 2] = hn[i, 2] - ss * (hn[i, 0] * cxs + hn[i, 1] * cys)
        for j in range(3):
            out[k, 0, j] = tmp[0, j] / sd + cxd * tmp[2, j]
            out[k, 1, j] = tmp[1, j] / sd + cyd * tmp[2, j]
            out[k, 2, j] = tmp[2, j]
        norm = 0.0
        for i in range(3):
            for j in range(3):
                norm += out[k, i, j] * out[k, i, j]
        norm = math.sqrt(norm)
        h22 = out[k, 2, 2]
        div = h22 if abs(h22) > _H_RTOL * norm else (norm if h22 >= 0.0 else -norm)
        for i in range(3):
            for j in range(3):
                out[k, i, j] /= div
        valid[k] = True


# Scoring -------------------------------------------------------------------------------------


@_jit
def _sampson_parts(f, pixels1, pixels2, idx):
    """Numerator ``e^2`` and denominator of the squared Sampson distance of pair ``idx``."""
    x1, y1 = pixels1[idx, 0], pixels1[idx, 1]
    x2, y2 = pixels2[idx, 0], pixels2[idx, 1]
    a2 = f[0, 0] * x1 + f[0, 1] * y1 + f[0, 2]
    b2 = f[1, 0] * x1 + f[1, 1] * y1 + f[1, 2]
    c2 = f[2, 0] * x1 + f[2, 1] * y1 + f[2, 2]
    a1 = f[0, 0] * x2 + f[1, 0] * y2 + f[2, 0]
    b1 = f[0, 1] * x2 + f[1, 1] * y2 + f[2, 1]
    e = a2 * x2 + b2 * y2 + c2
    return e * e, a2 * a2 + b2 * b2 + a1 * a1 + b1 * b1


@_jit
def _sampson(f, pixels1, pixels2, idx):
    num, den = _sampson_parts(f, pixels1, pixels2, idx)
    return num / den if den > 0.0 else np.inf


@_jit
def _transfer_parts(h, pixels1, pixels2, idx):
    """``|H x1 - w x2|^2`` and ``w^2`` (the squared transfer error times ``w^2``); ``w^2``
    is 0 where ``|w| <= 1e-12 max |H x1|`` (a point mapped to infinity)."""
    x, y = pixels1[idx, 0], pixels1[idx, 1]
    u = h[0, 0] * x + h[0, 1] * y + h[0, 2]
    v = h[1, 0] * x + h[1, 1] * y + h[1, 2]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    if abs(w) > 1e-12 * max(abs(u), max(abs(v), abs(w))):
        dx = u - w * pixels2[idx, 0]
        dy = v - w * pixels2[idx, 1]
        return dx * dx + dy * dy, w * w
    return 1.0, 0.0


@_jit
def _transfer(h, pixels1, pixels2, idx):
    x, y = pixels1[idx, 0], pixels1[idx, 1]
    u = h[0, 0] * x + h[0, 1] * y + h[0, 2]
    v = h[1, 0] * x + h[1, 1] * y + h[1, 2]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    if abs(w) > 1e-12 * max(abs(u), max(abs(v), abs(w))):
        dx = u / w - pixels2[idx, 0]
        dy = v / w - pixels2[idx, 1]
        return dx * dx + dy * dy
    return np.inf


@_jit
def _ray_sampson_parts(e, rays1, rays2, usable, scale, idx):
    """Numerator (times ``scale``) and denominator of the ray Sampson error of ``idx``."""
    if not usable[idx]:
        return 1.0, 0.0
    p0, p1, p2 = rays1[idx, 0], rays1[idx, 1], rays1[idx, 2]
    q0, q1, q2 = rays2[idx, 0], rays2[idx, 1], rays2[idx, 2]
    l0 = e[0, 0] * p0 + e[0, 1] * p1 + e[0, 2] * p2
    l1 = e[1, 0] * p0 + e[1, 1] * p1 + e[1, 2] * p2
    l2 = e[2, 0] * p0 + e[2, 1] * p1 + e[2, 2] * p2
    k0 = e[0, 0] * q0 + e[1, 0] * q1 + e[2, 0] * q2
    k1 = e[0, 1] * q0 + e[1, 1] * q1 + e[2, 1] * q2
    k2 = e[0, 2] * q0 + e[1, 2] * q1 + e[2, 2] * q2
    alg = l0 * q0 + l1 * q1 + l2 * q2
    alg2 = alg * alg
    den = l0 * l0 + l1 * l1 + l2 * l2 + k0 * k0 + k1 * k1 + k2 * k2 - 2.0 * alg2
    return alg2 * scale, den


@_jit
def _ray_sampson(e, rays1, rays2, usable, scale, idx):
    num, den = _ray_sampson_parts(e, rays1, rays2, usable, scale, idx)
    return num / den if den > 0.0 else np.inf


@_jit
def _score_point(num, den, t2, count, cost):
    """The count and cost after the error ``num / den`` (inf for ``den <= 0``).

    Tested as ``num < t2 den``: the division only for inliers (most points of most
    hypotheses are outliers).
    """
    if den > 0.0 and num < t2 * den:
        return count + 1, cost + num / den
    return count, cost + t2


@_jit
def _sampson_score_all(models, pixels1, pixels2, indices, t2, counts, costs):
    """``sampson_score`` without a bound: points outside, models inside.

    Each point is loaded once for all models, and the loop over the models (their
    entries as 9 contiguous rows) has no branch: LLVM vectorizes it.
    """
    num_models = models.shape[0]
    f = _soa(models, counts, costs)
    f00, f01, f02, f10, f11, f12, f20, f21, f22 = (
        f[0],
        f[1],
        f[2],
        f[3],
        f[4],
        f[5],
        f[6],
        f[7],
        f[8],
    )
    for idx in indices:
        x1, y1 = pixels1[idx, 0], pixels1[idx, 1]
        x2, y2 = pixels2[idx, 0], pixels2[idx, 1]
        for m in range(num_models):
            a2 = f00[m] * x1 + f01[m] * y1 + f02[m]
            b2 = f10[m] * x1 + f11[m] * y1 + f12[m]
            c2 = f20[m] * x1 + f21[m] * y1 + f22[m]
            a1 = f00[m] * x2 + f10[m] * y2 + f20[m]
            b1 = f01[m] * x2 + f11[m] * y2 + f21[m]
            e = a2 * x2 + b2 * y2 + c2
            num = e * e
            den = a2 * a2 + b2 * b2 + a1 * a1 + b1 * b1
            inlier = (den > 0.0) & (num < t2 * den)
            counts[m] += inlier
            costs[m] += num / den if inlier else t2


@_jit
def sampson_score(models, pixels1, pixels2, indices, t2, bound, counts, costs):
    """Inliers and MSAC cost of fundamentals (M, 3, 3) on the pairs ``indices`` (n,).

    The squared Sampson distance of ``estimators._sampson_squared_pixels`` (inf where the
    gradient vanishes); ``counts`` (M,) and ``costs`` (M,) are overwritten.
    """
    if bound == np.inf or models.shape[0] >= _VECTOR_MODELS:
        _sampson_score_all(models, pixels1, pixels2, indices, t2, counts, costs)
        return
    for m in range(models.shape[0]):
        f = models[m]
        count, cost = 0, 0.0
        for idx in indices:
            num, den = _sampson_parts(f, pixels1, pixels2, idx)
            count, cost = _score_point(num, den, t2, count, cost)
            if cost >= bound:
                break
        counts[m], costs[m] = count, cost


@_jit
def sampson_errors(models, pixels1, pixels2, indices, out):
    """Squared Sampson distances ``out`` (M, n) of fundamentals (M, 3, 3) on ``indices``."""
    for m in range(models.shape[0]):
        for k in range(len(indices)):
            out[m, k] = _sampson(models[m], pixels1, pixels2, indices[k])


@_jit
def _soa(models, counts, costs):
    """The entries of models (M, 3, 3) as 9 contiguous rows (9, M); zeroes the totals."""
    f = np.empty((9, models.shape[0]))
    for m in range(models.shape[0]):
        for i in range(3):
            for j in range(3):
                f[3 * i + j, m] = models[m, i, j]
        counts[m] = 0
        costs[m] = 0.0
    return f


@_jit
def _transfer_score_all(models, pixels1, pixels2, indices, t2, counts, costs):
    """``transfer_score`` without a bound: points outside, models inside (vectorized)."""
    f = _soa(models, counts, costs)
    h00, h01, h02, h10, h11, h12, h20, h21, h22 = (
        f[0],
        f[1],
        f[2],
        f[3],
        f[4],
        f[5],
        f[6],
        f[7],
        f[8],
    )
    for idx in indices:
        x, y = pixels1[idx, 0], pixels1[idx, 1]
        px, py = pixels2[idx, 0], pixels2[idx, 1]
        for m in range(models.shape[0]):
            u = h00[m] * x + h01[m] * y + h02[m]
            v = h10[m] * x + h11[m] * y + h12[m]
            w = h20[m] * x + h21[m] * y + h22[m]
            finite = abs(w) > 1e-12 * max(abs(u), max(abs(v), abs(w)))
            dx = u - w * px
            dy = v - w * py
            num = dx * dx + dy * dy
            den = w * w
            inlier = finite & (num < t2 * den)
            counts[m] += inlier
            costs[m] += num / den if inlier else t2


@_jit
def transfer_score(models, pixels1, pixels2, indices, t2, bound, counts, costs):
    """Inliers and MSAC cost of homographies (M, 3, 3) on ``indices``: squared transfer errors.

    As ``HomographyEstimator.squared_errors``: inf where ``|w| <= 1e-12 max |H x1|``.
    """
    if bound == np.inf or models.shape[0] >= _VECTOR_MODELS:
        _transfer_score_all(models, pixels1, pixels2, indices, t2, counts, costs)
        return
    for m in range(models.shape[0]):
        h = models[m]
        count, cost = 0, 0.0
        for idx in indices:
            num, den = _transfer_parts(h, pixels1, pixels2, idx)
            count, cost = _score_point(num, den, t2, count, cost)
            if cost >= bound:
                break
        counts[m], costs[m] = count, cost


@_jit
def transfer_errors(models, pixels1, pixels2, indices, out):
    """Squared transfer errors ``out`` (M, n) of homographies (M, 3, 3) on ``indices``."""
    for m in range(models.shape[0]):
        for k in range(len(indices)):
            out[m, k] = _transfer(models[m], pixels1, pixels2, indices[k])


@_jit
def _ray_sampson_score_all(models, rays1, rays2, usable, scale, indices, t2, counts, costs):
    """``ray_sampson_score`` without a bound: points outside, models inside (vectorized)."""
    f = _soa(models, counts, costs)
    e00, e01, e02, e10, e11, e12, e20, e21, e22 = (
        f[0],
        f[1],
        f[2],
        f[3],
        f[4],
        f[5],
        f[6],
        f[7],
        f[8],
    )
    for idx in indices:
        if not usable[idx]:
            for m in range(models.shape[0]):
                costs[m] += t2
            continue
        p0, p1, p2 = rays1[idx, 0], rays1[idx, 1], rays1[idx, 2]
        q0, q1, q2 = rays2[idx, 0], rays2[idx, 1], rays2[idx, 2]
        for m in range(models.shape[0]):
            l0 = e00[m] * p0 + e01[m] * p1 + e02[m] * p2
            l1 = e10[m] * p0 + e11[m] * p1 + e12[m] * p2
            l2 = e20[m] * p0 + e21[m] * p1 + e22[m] * p2
            k0 = e00[m] * q0 + e10[m] * q1 + e20[m] * q2
            k1 = e01[m] * q0 + e11[m] * q1 + e21[m] * q2
            k2 = e02[m] * q0 + e12[m] * q1 + e22[m] * q2
            alg = l0 * q0 + l1 * q1 + l2 * q2
            alg2 = alg * alg
            den = l0 * l0 + l1 * l1 + l2 * l2 + k0 * k0 + k1 * k1 + k2 * k2 - 2.0 * alg2
            num = alg2 * scale
            inlier = (den > 0.0) & (num < t2 * den)
            counts[m] += inlier
            costs[m] += num / den if inlier else t2


@_jit
def ray_sampson_score(models, rays1, rays2, usable, scale, indices, t2, bound, counts, costs):
    """Inliers and MSAC cost of essentials (M, 3, 3) on ``indices``: ray Sampson errors.

    ``metrics.ray_sampson_squared`` times ``scale`` (the focal length squared); pairs
    with ``usable`` False are outliers (inf).
    """
    if bound == np.inf or models.shape[0] >= _VECTOR_MODELS:
        _ray_sampson_score_all(models, rays1, rays2, usable, scale, indices, t2, counts, costs)
        return
    for m in range(models.shape[0]):
        e = models[m]
        count, cost = 0, 0.0
        for idx in indices:
            num, den = _ray_sampson_parts(e, rays1, rays2, usable, scale, idx)
            count, cost = _score_point(num, den, t2, count, cost)
            if cost >= bound:
                break
        counts[m], costs[m] = count, cost


@_jit
def ray_sampson_errors(models, rays1, rays2, usable, scale, indices, out):
    """Ray Sampson errors ``out`` (M, n) (times ``scale``) of essentials (M, 3, 3)."""
    for m in range(models.shape[0]):
        for k in range(len(indices)):
            out[m, k] = _ray_sampson(models[m], rays1, rays2, usable, scale, indices[k])


# Least-squares refits: normal matrices of the inliers ------------------------------------------


@_jit
def _hartley_subset(points, indices):
    """Centroid, mean distance to it and largest |coordinate| of ``points[indices]``."""
    n = len(indices)
    cx = 0.0
    cy = 0.0
    largest = 0.0
    for idx in indices:
        cx += points[idx, 0]
        cy += points[idx, 1]
        largest = max(largest, max(abs(points[idx, 0]), abs(points[idx, 1])))
    cx /= n
    cy /= n
    spread = 0.0
    for idx in indices:
        dx, dy = points[idx, 0] - cx, points[idx, 1] - cy
        spread += math.sqrt(dx * dx + dy * dy)
    spread /= n
    return cx, cy, spread, largest


@_jit
def _accumulate_normal(row, normal):
    for i in range(9):
        ri = row[i]
        for j in range(i, 9):
            normal[i, j] += ri * row[j]


@_jit
def _symmetrize(normal):
    for i in range(9):
        for j in range(i):
            normal[i, j] = normal[j, i]


@_jit
def fundamental_normal_matrix(pixels1, pixels2, indices, normal, transforms):
    """The 9 x 9 normal matrix of the normalized 8-point system of ``indices``.

    As ``fundamental_8pt`` builds it (``hartley_normalization`` of each image's points,
    rows ``x2 (x) x1``): ``normal`` (9, 9) gets ``A^T A`` and ``transforms`` (2, 3, 3)
    the similarities ``T1, T2``.
    """
    c1x, c1y, spread1, largest1 = _hartley_subset(pixels1, indices)
    c2x, c2y, spread2, largest2 = _hartley_subset(pixels2, indices)
    s1 = math.sqrt(2.0) / (spread1 if spread1 > 0.0 else 1.0)
    s2 = math.sqrt(2.0) / (spread2 if spread2 > 0.0 else 1.0)
    normal[:] = 0.0
    row = np.empty(9)
    for idx in indices:
        x1 = (pixels1[idx, 0] - c1x) * s1
        y1 = (pixels1[idx, 1] - c1y) * s1
        x2 = (pixels2[idx, 0] - c2x) * s2
        y2 = (pixels2[idx, 1] - c2y) * s2
        row[0], row[1], row[2] = x2 * x1, x2 * y1, x2
        row[3], row[4], row[5] = y2 * x1, y2 * y1, y2
        row[6], row[7], row[8] = x1, y1, 1.0
        _accumulate_normal(row, normal)
    _symmetrize(normal)
    transforms[:] = 0.0
    transforms[0, 0, 0] = transforms[0, 1, 1] = s1
    transforms[0, 0, 2], transforms[0, 1, 2] = -c1x * s1, -c1y * s1
    transforms[1, 0, 0] = transforms[1, 1, 1] = s2
    transforms[1, 0, 2], transforms[1, 1, 2] = -c2x * s2, -c2y * s2
    transforms[0, 2, 2] = transforms[1, 2, 2] = 1.0


@_jit
def homography_normal_matrix(pixels1, pixels2, indices, normal, params):
    """The 9 x 9 normal matrix of the normalized DLT of ``indices`` (``homography_normal_dlt``).

    ``params`` (10,) gets ``(c1x, c1y, s1, spread1, largest1)`` and the same of image 2:
    the centroids, scales, mean distances to the centroid and largest |coordinates| of
    the Hartley normalizations, with ``s = sqrt(2) / spread`` (1 where spread is 0).
    """
    c1x, c1y, spread1, largest1 = _hartley_subset(pixels1, indices)
    c2x, c2y, spread2, largest2 = _hartley_subset(pixels2, indices)
    s1 = math.sqrt(2.0) / (spread1 if spread1 > 0.0 else 1.0)
    s2 = math.sqrt(2.0) / (spread2 if spread2 > 0.0 else 1.0)
    normal[:] = 0.0
    row = np.empty(9)
    for idx in indices:
        x = (pixels1[idx, 0] - c1x) * s1
        y = (pixels1[idx, 1] - c1y) * s1
        u = (pixels2[idx, 0] - c2x) * s2
        v = (pixels2[idx, 1] - c2y) * s2
        row[0], row[1], row[2] = -x, -y, -1.0
        row[3], row[4], row[5] = 0.0, 0.0, 0.0
        row[6], row[7], row[8] = u * x, u * y, u
        _accumulate_normal(row, normal)
        row[0], row[1], row[2] = 0.0, 0.0, 0.0
        row[3], row[4], row[5] = -x, -y, -1.0
        row[6], row[7], row[8] = v * x, v * y, v
        _accumulate_normal(row, normal)
    _symmetrize(normal)
    params[0], params[1], params[2], params[3], params[4] = c1x, c1y, s1, spread1, largest1
    params[5], params[6], params[7], params[8], params[9] = c2x, c2y, s2, spread2, largest2


# Levenberg-Marquardt of the essential matrix on signed Sampson residuals ----------------------


@_jit
def _signed_sampson(e, rays1, rays2, i):
    """``estimators._signed_sampson`` of one pair: ``e / sqrt(max(den, 1e-300))``."""
    p0, p1, p2 = rays1[i, 0], rays1[i, 1], rays1[i, 2]
    q0, q1, q2 = rays2[i, 0], rays2[i, 1], rays2[i, 2]
    l0 = e[0, 0] * p0 + e[0, 1] * p1 + e[0, 2] * p2
    l1 = e[1, 0] * p0 + e[1, 1] * p1 + e[1, 2] * p2
    l2 = e[2, 0] * p0 + e[2, 1] * p1 + e[2, 2] * p2
    k0 = e[0, 0] * q0 + e[1, 0] * q1 + e[2, 0] * q2
    k1 = e[0, 1] * q0 + e[1, 1] * q1 + e[2, 1] * q2
    k2 = e[0, 2] * q0 + e[1, 2] * q1 + e[2, 2] * q2
    alg = l0 * q0 + l1 * q1 + l2 * q2
    den = l0 * l0 + l1 * l1 + l2 * l2 + k0 * k0 + k1 * k1 + k2 * k2 - 2.0 * alg * alg
    return alg / math.sqrt(den if den > 1e-300 else 1e-300)


@_jit
def sampson_cost(model, rays1, rays2, sqrt_weights):
    """``sum (w_i r_i)^2`` of the signed Sampson residuals of all pairs under ``model``."""
    cost = 0.0
    for i in range(rays1.shape[0]):
        r = _signed_sampson(model, rays1, rays2, i) * sqrt_weights[i]
        cost += r * r
    return cost


@_jit
def sampson_normal_equations(models, rays1, rays2, sqrt_weights, step, jtj, g):
    """Forward-difference Gauss-Newton system of the signed Sampson residuals.

    ``models`` (7, 3, 3): the model, then its 6 perturbations by ``step``; ``jtj`` (6, 6)
    and ``g`` (6,) get ``J^T J`` and ``J^T r`` with ``J_k = (r(model_k) - r) / step``.
    Returns the cost ``r^T r`` of the model.
    """
    jtj[:] = 0.0
    g[:] = 0.0
    jac = np.empty(6)
    cost = 0.0
    for i in range(rays1.shape[0]):
        w = sqrt_weights[i]
        r = _signed_sampson(models[0], rays1, rays2, i) * w
        cost += r * r
        for k in range(6):
            jac[k] = (_signed_sampson(models[k + 1], rays1, rays2, i) * w - r) / step
        for a in range(6):
            g[a] += jac[a] * r
            for b in range(a, 6):
                jtj[a, b] += jac[a] * jac[b]
    for a in range(6):
        for b in range(a):
            jtj[a, b] = jtj[b, a]
    return cost


@_jit
def _so3_exp(w0, w1, w2, out):
    """Rodrigues, as ``estimators._so3_exp`` (its small-angle series below 1e-8 rad)."""
    angle = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if angle < 1e-8:
        a = 1.0 - angle * angle / 6.0
        b = 0.5 - angle * angle / 24.0
    else:
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / (angle * angle)
    k = np.zeros((3, 3))
    k[0, 1], k[0, 2], k[1, 2] = -w2, w1, -w0
    k[1, 0], k[2, 0], k[2, 1] = w2, -w1, w0
    for i in range(3):
        for j in range(3):
            kk = k[i, 0] * k[0, j] + k[i, 1] * k[1, j] + k[i, 2] * k[2, j]
            out[i, j] = (1.0 if i == j else 0.0) + a * k[i, j] + b * kk


@_jit
def _matmul3(a, b, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@_jit
def _essential_of(u, v, out):
    """``u diag(1, 1, 0) v^T / sqrt(2)``."""
    c = 1.0 / math.sqrt(2.0)
    for i in range(3):
        for j in range(3):
            out[i, j] = (u[i, 0] * v[j, 0] + u[i, 1] * v[j, 1]) * c


@_jit
def _cholesky_solve(a, b, x):
    """``x = -a^-1 b`` for a symmetric positive definite ``a`` (n, n), overwritten by its
    Cholesky factor; False when ``a`` is not positive definite (numerically)."""
    n = a.shape[0]
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if not (d > 0.0):
            return False
        d = math.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, n):
            v = a[i, j]
            for k in range(j):
                v -= a[i, k] * a[j, k]
            a[i, j] = v / d
    for i in range(n):
        v = -b[i]
        for k in range(i):
            v -= a[i, k] * x[k]
        x[i] = v / a[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= a[k, i] * x[k]
        x[i] = v / a[i, i]
    return True


@_jit
def refine_essential_lm(u, v, rays1, rays2, sqrt_weights, rot_steps, iterations, step, damping):
    """The Levenberg-Marquardt loop of ``estimators.refine_essential``, step for step.

    ``u, v`` (3, 3) rotations of ``E = u diag(1, 1, 0) v^T / sqrt(2)`` (updated in place),
    ``rot_steps`` (6, 2, 3, 3) the rotations of the 6 forward-difference steps. Returns E.
    """
    models = np.empty((7, 3, 3))
    trial = np.empty((3, 3))
    rot_u = np.empty((3, 3))
    rot_v = np.empty((3, 3))
    jtj = np.empty((6, 6))
    g = np.empty(6)
    system = np.empty((6, 6))
    delta = np.empty(6)
    nu = np.empty((3, 3))
    nv = np.empty((3, 3))
    _essential_of(u, v, trial)
    cost = sampson_cost(trial, rays1, rays2, sqrt_weights)
    for _ in range(iterations):
        _essential_of(u, v, models[0])
        for k in range(6):
            _matmul3(u, rot_steps[k, 0], nu)
            _matmul3(v, rot_steps[k, 1], nv)
            _essential_of(nu, nv, models[k + 1])
        sampson_normal_equations(models, rays1, rays2, sqrt_weights, step, jtj, g)
        improved = False
        for _ in range(4):
            for a in range(6):
                for c in range(6):
                    system[a, c] = jtj[a, c]
                system[a, a] += damping * (jtj[a, a] + 1e-12)
            if not _cholesky_solve(system, g, delta):
                damping *= 10.0
                continue
            _so3_exp(delta[0], delta[1], delta[2], rot_u)
            _so3_exp(delta[3], delta[4], delta[5], rot_v)
            _matmul3(u, rot_u, nu)
            _matmul3(v, rot_v, nv)
            _essential_of(nu, nv, trial)
            new_cost = sampson_cost(trial, rays1, rays2, sqrt_weights)
            if new_cost < cost:
                u[:] = nu
                v[:] = nv
                improved = cost - new_cost > 1e-10 * cost
                cost = new_cost
                damping *= 0.3
                break
            damping *= 10.0
        if not improved:
            break
    _essential_of(u, v, trial)
    return trial


# Five-point essential matrix (Nister's degree-10 polynomial, Sturm sequences) -----------------

# Products of the polynomials of ``_poly``: linear (x, y, z, 1) x linear -> quadratic index
# (of MONOMIALS[10:]), quadratic x linear -> cubic index (of MONOMIALS).
_LIN_LIN = np.ascontiguousarray(np.argmax(_poly.LIN_LIN, axis=1).reshape(4, 4))
_QUAD_LIN = np.ascontiguousarray(np.argmax(_poly.QUAD_LIN, axis=1).reshape(10, 4))
# Nister's monomial order (x^3, y^3, x^2 y, x y^2, x^2 z, x^2, y^2 z, y^2, x y z, x y | x z^2,
# x z, x, y z^2, y z, y, z^3, z^2, z, 1) as columns of _poly.MONOMIALS: the first ten are
# eliminated, the last ten are x, y, 1 times polynomials in z.
_NISTER_ORDER = np.array([_poly.INDEX[m] for m in (
    (3, 0, 0), (0, 3, 0), (2, 1, 0), (1, 2, 0), (2, 0, 1), (2, 0, 0), (0, 2, 1), (0, 2, 0),
    (1, 1, 1), (1, 1, 0), (1, 0, 2), (1, 0, 1), (1, 0, 0), (0, 1, 2), (0, 1, 1), (0, 1, 0),
    (0, 0, 3), (0, 0, 2), (0, 0, 1), (0, 0, 0),
)])  # fmt: skip
_RANK_RTOL_5PT = 1e-10
_SOLVE_RTOL = 1e8  # relpose_5pt._batched_solve's bound on the reduced rows


@_jit
def _mul_lin_lin(a, b, out, sign):
    """``out += sign * a * b`` for linear polynomials a, b (4,) into a quadratic (10,)."""
    for i in range(4):
        for j in range(4):
            out[_LIN_LIN[i, j]] += sign * a[i] * b[j]


@_jit
def _mul_quad_lin(a, b, out, sign):
    """``out += sign * a * b`` for a quadratic a (10,) and a linear b (4,) into a cubic (20,)."""
    for i in range(10):
        for j in range(4):
            out[_QUAD_LIN[i, j]] += sign * a[i] * b[j]


@_jit
def _five_point_constraints(e, out):
    """The 10 x 20 constraints of ``relpose_5pt._constraints`` for ``e`` (3, 3, 4)."""
    eet = np.zeros((3, 3, 10))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                _mul_lin_lin(e[i, k], e[j, k], eet[i, j], 1.0)
    trace = eet[0, 0] + eet[1, 1] + eet[2, 2]
    out[:] = 0.0
    for i in range(3):
        for j in range(3):
            row = out[1 + 3 * i + j]
            for k in range(3):
                _mul_quad_lin(eet[i, k], e[k, j], row, 1.0)
            _mul_quad_lin(trace, e[i, j], row, -0.5)
    cof = np.zeros((3, 10))
    _mul_lin_lin(e[1, 1], e[2, 2], cof[0], 1.0)
    _mul_lin_lin(e[1, 2], e[2, 1], cof[0], -1.0)
    _mul_lin_lin(e[1, 2], e[2, 0], cof[1], 1.0)
    _mul_lin_lin(e[1, 0], e[2, 2], cof[1], -1.0)
    _mul_lin_lin(e[1, 0], e[2, 1], cof[2], 1.0)
    _mul_lin_lin(e[1, 1], e[2, 0], cof[2], -1.0)
    for j in range(3):
        _mul_quad_lin(cof[j], e[0, j], out[0], 1.0)


@_jit
def _gauss_jordan(m, rows, cols):
    """Reduce ``m[:rows, :rows]`` to the identity (partial pivoting), rows of ``m`` along.

    Returns False for a (numerically) singular block.
    """
    first = 0.0
    for k in range(rows):
        p = k
        for i in range(k + 1, rows):
            if abs(m[i, k]) > abs(m[p, k]):
                p = i
        if k == 0:
            first = abs(m[p, k])
        if not (abs(m[p, k]) > 1e-14 * first) or not (first > 0.0):
            return False
        if p != k:
            for j in range(cols):
                m[k, j], m[p, j] = m[p, j], m[k, j]
        inv = 1.0 / m[k, k]
        for j in range(cols):
            m[k, j] *= inv
        for i in range(rows):
            if i != k:
                f = m[i, k]
                if f != 0.0:
                    for j in range(cols):
                        m[i, j] -= f * m[k, j]
    return True


@_jit
def _poly_mul(a, na, b, nb, out):
    """``out[:na + nb - 1] = a[:na] * b[:nb]`` (ascending coefficients)."""
    for i in range(na + nb - 1):
        out[i] = 0.0
    for i in range(na):
        for j in range(nb):
            out[i + j] += a[i] * b[j]


@_jit
def _poly_eval(p, n, x):
    """``p[:n]`` (ascending) at x, Horner."""
    value = 0.0
    for i in range(n - 1, -1, -1):
        value = value * x + p[i]
    return value


@_jit
def _refine_root(p, n, lo, hi, f_lo, f_hi, rtol):
    """The root of ``p[:n]`` in (lo, hi), where p changes sign: Illinois regula falsi.

    Superlinear from any bracket (no derivative, no start point far from the root); stops
    when the bracket is below ``rtol`` relative.
    """
    side = 0
    x = lo
    for _ in range(100):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not (lo < x < hi):
            x = 0.5 * (lo + hi)
        f = _poly_eval(p, n, x)
        if f == 0.0 or hi - lo <= 4e-16 * (1.0 + abs(x)):
            return x
        if (f > 0.0) == (f_lo > 0.0):
            lo, f_lo = x, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, f_hi = x, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        if hi - lo <= rtol * (1.0 + abs(x)):
            return x
    return x


@_jit
def _real_roots(p, n, roots):
    """Real roots of ``p[:n]`` (ascending, degree n - 1) in increasing order; their count.

    By descending derivatives: the roots of ``p^(k+1)`` split the line into intervals
    where ``p^(k)`` is monotonic, so that each holds at most one of its roots, found by
    regula falsi where the sign changes (all derivatives' roots lie within the
    Fujiwara bound of p, by Gauss-Lucas); the derivatives' roots, which only bracket,
    to 1e-10 relative, p's to 1e-15. Roots of even multiplicity (no sign change) are
    missed, as a perturbation of the data would make them complex anyway.
    """
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(p[i]))
    while n > 1 and abs(p[n - 1]) <= 1e-14 * scale:
        n -= 1  # a vanishing leading coefficient: roots at infinity
    if n < 2 or not (scale > 0.0):
        return 0
    deg = n - 1
    # derivatives[k] = p^(k) / scale, of degree deg - k.
    derivatives = np.zeros((n, n))
    for i in range(n):
        derivatives[0, i] = p[i] / scale
    for k in range(1, deg):
        for i in range(deg - k + 1):
            derivatives[k, i] = (i + 1) * derivatives[k - 1, i + 1]
    # Fujiwara's bound on the moduli of the roots: 2 max |a_(deg-j) / a_deg|^(1/j), the last
    # term halved; much tighter than Cauchy's for a small leading coefficient.
    bound = 0.0
    lead = derivatives[0, deg]
    for j in range(1, deg + 1):
        ratio = abs(derivatives[0, deg - j] / lead)
        if j == deg:
            ratio *= 0.5
        bound = max(bound, ratio ** (1.0 / j))
    bound = 2.01 * bound + 1e-300
    points = np.empty(n + 1)
    found = np.empty(n)
    count = 0
    # The root of the linear p^(deg - 1).
    line = derivatives[deg - 1]
    if abs(-line[0] / line[1]) < bound:
        found[0] = -line[0] / line[1]
        count = 1
    for k in range(deg - 2, -1, -1):
        q = derivatives[k]
        size = deg - k + 1
        points[0] = -bound
        for i in range(count):
            points[i + 1] = found[i]
        points[count + 1] = bound
        new_count = 0
        f_a = _poly_eval(q, size, points[0])
        for i in range(count + 1):
            a, b = points[i], points[i + 1]
            f_b = _poly_eval(q, size, b)
            if f_b == 0.0:
                if b < bound:
                    found[new_count] = b
                    new_count += 1
            elif f_a != 0.0 and (f_a > 0.0) != (f_b > 0.0) and b > a:
                found[new_count] = _refine_root(q, size, a, b, f_a, f_b, 1e-15 if k == 0 else 1e-10)
                new_count += 1
            f_a = f_b
        count = new_count
    for i in range(min(count, roots.shape[0])):
        roots[i] = found[i]
    return min(count, roots.shape[0])


@_jit
def _row_polys(r, row, px, py, pc):
    """x, y and 1 coefficient polynomials in z (ascending) of reduced row ``row``."""
    px[0], px[1], px[2] = r[row, 2], r[row, 1], r[row, 0]
    py[0], py[1], py[2] = r[row, 5], r[row, 4], r[row, 3]
    pc[0], pc[1], pc[2], pc[3] = r[row, 9], r[row, 8], r[row, 7], r[row, 6]


@_jit
def _minus_z_times(a, na, b, nb, out):
    """``out = a - z b`` (ascending; out has max(na, nb + 1) entries)."""
    size = max(na, nb + 1)
    for i in range(size):
        out[i] = (a[i] if i < na else 0.0) - (b[i - 1] if 1 <= i <= nb else 0.0)


@_jit
def _nister_polynomial(rays1, rays2, mix, e, b, poly):
    """``e`` (3, 3, 4), ``B(z)`` (3, 3, 5) and ``det B`` (11,) of one sample (5, 3) of rays.

    Returns False for a degenerate sample (rank-deficient system, singular elimination).
    """
    system = np.empty((5, 9))
    null = np.empty((4, 9))
    for i in range(5):
        n1 = math.sqrt(rays1[i, 0] ** 2 + rays1[i, 1] ** 2 + rays1[i, 2] ** 2)
        n2 = math.sqrt(rays2[i, 0] ** 2 + rays2[i, 1] ** 2 + rays2[i, 2] ** 2)
        n1 = n1 if n1 > 1e-300 else 1e-300
        n2 = n2 if n2 > 1e-300 else 1e-300
        for a in range(3):
            for c in range(3):
                system[i, 3 * a + c] = (rays2[i, a] / n2) * (rays1[i, c] / n1)
    perm = np.empty(9, dtype=np.int64)
    if not _null_space(system, 5, 9, _RANK_RTOL_5PT, null, perm, np.empty(9)):
        return False
    # Orthonormalize (modified Gram-Schmidt), then mix as the reference mixes its basis.
    for q in range(4):
        for p in range(q):
            dot = 0.0
            for j in range(9):
                dot += null[q, j] * null[p, j]
            for j in range(9):
                null[q, j] -= dot * null[p, j]
        norm = 0.0
        for j in range(9):
            norm += null[q, j] * null[q, j]
        norm = math.sqrt(norm)
        for j in range(9):
            null[q, j] /= norm
    for i in range(3):
        for j in range(3):
            for q in range(4):
                total = 0.0
                for p in range(4):
                    total += mix[q, p] * null[p, 3 * i + j]
                e[i, j, q] = total
    constraints = np.empty((10, 20))
    _five_point_constraints(e, constraints)
    m = np.empty((10, 20))
    lead_scale = 0.0
    rest_scale = 0.0
    for i in range(10):
        for j in range(20):
            v = constraints[i, _NISTER_ORDER[j]]
            m[i, j] = v
            if j < 10:
                lead_scale = max(lead_scale, abs(v))
            else:
                rest_scale = max(rest_scale, abs(v))
    if not _gauss_jordan(m, 10, 20):
        return False
    size = 0.0
    for i in range(10):
        for j in range(10, 20):
            v = m[i, j]
            if not math.isfinite(v):
                return False
            size = max(size, abs(v))
    if not (size > 0.0) or not (size < _SOLVE_RTOL * max(rest_scale / lead_scale, 1e-300)):
        return False
    r = m[:, 10:]
    ax, ay, ac = np.empty(3), np.empty(3), np.empty(4)
    bx, by, bc = np.empty(3), np.empty(3), np.empty(4)
    # B(z): k = <e> - z <f>, l = <g> - z <h>, m = <i> - z <j> (reduced rows 4..9).
    b[:] = 0.0
    for t in range(3):
        _row_polys(r, 4 + 2 * t, ax, ay, ac)
        _row_polys(r, 5 + 2 * t, bx, by, bc)
        _minus_z_times(ax, 3, bx, 3, b[t, 0])
        _minus_z_times(ay, 3, by, 3, b[t, 1])
        _minus_z_times(ac, 4, bc, 4, b[t, 2])
    # det B = sum over columns of b[0, col] times its cofactor.
    tmp1 = np.empty(9)
    tmp2 = np.empty(9)
    minor = np.empty(9)
    poly[:] = 0.0
    for col in range(3):
        c1 = (col + 1) % 3
        c2 = (col + 2) % 3
        n_c1 = 5 if c1 == 2 else 4
        n_c2 = 5 if c2 == 2 else 4
        _poly_mul(b[1, c1], n_c1, b[2, c2], n_c2, tmp1)
        _poly_mul(b[1, c2], n_c2, b[2, c1], n_c1, tmp2)
        n_minor = n_c1 + n_c2 - 1
        for i in range(n_minor):
            minor[i] = tmp1[i] - tmp2[i]
        n_col = 5 if col == 2 else 4
        _poly_mul(b[0, col], n_col, minor, n_minor, tmp1)
        for i in range(n_col + n_minor - 1):
            poly[i] += tmp1[i]
    return True


@_jit
def relpose_5pt_batch(rays1, rays2, mix, out, counts):
    """Essentials ``out`` (S, 10, 3, 3) and counts (S,) of ray samples (S, 5, 3).

    The constraints of ``relpose_5pt`` (``E = x X + y Y + z Z + W`` over a null-space basis
    mixed by ``mix``), then Nister's elimination: the 10 x 10 block of the monomials
    without a z-free factor is reduced, three differences of its rows give a 3 x 3 matrix
    ``B(z)`` with ``B(z) (x, y, 1) = 0``, ``det B(z)`` is of degree 10, its real roots come
    from a Sturm chain and (x, y) from the null vector of ``B(z)``.
    """
    s = rays1.shape[0]
    e = np.empty((3, 3, 4))
    b = np.zeros((3, 3, 5))  # B(z): rows k, l, m; columns x, y, 1; coefficients in z
    poly = np.zeros(11)
    roots = np.empty(10)
    bz = np.empty((3, 3))
    for k in range(s):
        counts[k] = 0
        out[k] = 0.0
        if not _nister_polynomial(rays1[k], rays2[k], mix, e, b, poly):
            continue
        num = _real_roots(poly, 11, roots)
        for t in range(num):
            z = roots[t]
            for row in range(3):
                for col in range(3):
                    bz[row, col] = _poly_eval(b[row, col], 5 if col == 2 else 4, z)
            best = 0.0
            vx = vy = vw = 0.0
            for pair in range(3):
                i, j = (pair + 1) % 3, (pair + 2) % 3
                cx = bz[i, 1] * bz[j, 2] - bz[i, 2] * bz[j, 1]
                cy = bz[i, 2] * bz[j, 0] - bz[i, 0] * bz[j, 2]
                cw = bz[i, 0] * bz[j, 1] - bz[i, 1] * bz[j, 0]
                if abs(cw) > best:
                    best, vx, vy, vw = abs(cw), cx, cy, cw
            if not (best > 0.0):
                continue
            x = vx / vw
            y = vy / vw
            c = counts[k]
            norm = 0.0
            for i in range(3):
                for j in range(3):
                    v = x * e[i, j, 0] + y * e[i, j, 1] + z * e[i, j, 2] + e[i, j, 3]
                    out[k, c, i, j] = v
                    norm += v * v
            if not (norm > 0.0) or not math.isfinite(norm):
                out[k, c] = 0.0
                continue
            inv = 1.0 / math.sqrt(norm)
            for i in range(3):
                for j in range(3):
                    out[k, c, i, j] *= inv
            counts[k] = c + 1


@_jit
def nister_polynomial(rays1, rays2, mix, poly):
    """``det B(z)`` (11,) of one sample, for tests (see :func:`relpose_5pt_batch`)."""
    return _nister_polynomial(rays1, rays2, mix, np.empty((3, 3, 4)), np.zeros((3, 3, 5)), poly)


@_jit
def real_roots(poly, roots):
    """The distinct real roots of ``poly`` (ascending) into ``roots``; their count (tests)."""
    return _real_roots(poly, len(poly), roots)


@_jit
def _jacobi_eigh(a, values, vectors):
    """Eigen-decomposition of a symmetric ``a`` (n, n) (overwritten) by cyclic Jacobi.

    ``values`` (n,) ascending and ``vectors`` (n, n) by columns, as ``numpy.linalg.eigh``
    gives them (to rounding; the signs of the vectors may differ).
    """
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            vectors[i, j] = 1.0 if i == j else 0.0
    for _ in range(50):
        off = 0.0
        total = 0.0
        for i in range(n):
            total += a[i, i] * a[i, i]
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off <= 1e-32 * total:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = vectors[k, p], vectors[k, q]
                    vectors[k, p] = c * vkp - s * vkq
                    vectors[k, q] = s * vkp + c * vkq
    for i in range(n):
        values[i] = a[i, i]
    # Sort ascending (insertion sort of n <= 9 pairs).
    for i in range(1, n):
        j = i
        while j > 0 and values[j - 1] > values[j]:
            values[j - 1], values[j] = values[j], values[j - 1]
            for k in range(n):
                vectors[k, j - 1], vectors[k, j] = vectors[k, j], vectors[k, j - 1]
            j -= 1


@_jit
def symmetric_eigh(a, values, vectors):
    """``numpy.linalg.eigh`` of a small symmetric matrix by Jacobi (``a`` is kept; tests)."""
    _jacobi_eigh(a.copy(), values, vectors)


@_jit
def fundamental_refit(pixels1, pixels2, indices, rtol, out):
    """``fundamental_8pt`` of ``indices`` into ``out`` (3, 3); whether it is valid.

    The normal matrix of :func:`fundamental_normal_matrix`, then the steps of
    ``fundamental_8pt`` with Jacobi eigen-decompositions for LAPACK's: the eigenvector
    of the smallest eigenvalue, degenerate when the second smallest singular value is
    below ``rtol`` times the largest; rank 2 by removing the direction of ``F``'s
    smallest singular value (the last eigenvector of ``F^T F``); ``T2^T F T1``, unit
    norm.
    """
    normal = np.empty((9, 9))
    transforms = np.empty((2, 3, 3))
    fundamental_normal_matrix(pixels1, pixels2, indices, normal, transforms)
    values = np.empty(9)
    vectors = np.empty((9, 9))
    _jacobi_eigh(normal, values, vectors)
    sv1 = math.sqrt(max(values[1], 0.0))
    sv_top = math.sqrt(max(values[8], 0.0))
    valid = math.isfinite(sv1) and math.isfinite(sv_top) and sv1 > rtol * sv_top
    f = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            f[i, j] = vectors[3 * i + j, 0]
    ftf = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            ftf[i, j] = f[0, i] * f[0, j] + f[1, i] * f[1, j] + f[2, i] * f[2, j]
    values3 = np.empty(3)
    vectors3 = np.empty((3, 3))
    _jacobi_eigh(ftf, values3, vectors3)
    rank2 = np.empty((3, 3))
    for i in range(3):
        fv = f[i, 0] * vectors3[0, 0] + f[i, 1] * vectors3[1, 0] + f[i, 2] * vectors3[2, 0]
        for j in range(3):
            rank2[i, j] = f[i, j] - fv * vectors3[j, 0]
    t1 = transforms[0]
    t2 = transforms[1]
    tmp = np.empty((3, 3))
    _matmul3(rank2, t1, tmp)
    norm = 0.0
    for i in range(3):
        for j in range(3):
            v = t2[0, i] * tmp[0, j] + t2[1, i] * tmp[1, j] + t2[2, i] * tmp[2, j]
            out[i, j] = v
            norm += v * v
    norm = math.sqrt(norm)
    if norm > 0.0:
        for i in range(3):
            for j in range(3):
                out[i, j] /= norm
    return valid


@_jit
def homography_refit(pixels1, pixels2, indices, out):
    """``estimators.homography_normal_dlt`` of ``indices`` into ``out`` (3, 3); validity.

    The normal matrix of :func:`homography_normal_matrix`, its null vector by Jacobi,
    the degeneracy tests and the scaling of ``estimators._homography_from_normal``.
    """
    normal = np.empty((9, 9))
    params = np.empty(10)
    homography_normal_matrix(pixels1, pixels2, indices, normal, params)
    c1x, c1y, s1, spread1, largest1 = params[0], params[1], params[2], params[3], params[4]
    c2x, c2y, s2, spread2, largest2 = params[5], params[6], params[7], params[8], params[9]
    values = np.empty(9)
    vectors = np.empty((9, 9))
    _jacobi_eigh(normal, values, vectors)
    sv1 = math.sqrt(max(values[1], 0.0))
    sv_top = math.sqrt(max(values[8], 0.0))
    hn = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            hn[i, j] = vectors[3 * i + j, 0]
    valid = spread1 > _H_RTOL * largest1 and spread2 > _H_RTOL * largest2
    valid = valid and math.isfinite(sv1) and math.isfinite(sv_top) and sv1 > _H_RTOL * sv_top
    valid = valid and abs(_det3(hn)) > _H_RTOL / math.sqrt(27.0)
    # H = T_dst^-1 Hn T_src.
    tmp = np.empty((3, 3))
    for i in range(3):
        tmp[i, 0] = hn[i, 0] * s1
        tmp[i, 1] = hn[i, 1] * s1
        tmp[i, 2] = hn[i, 2] - s1 * (hn[i, 0] * c1x + hn[i, 1] * c1y)
    for j in range(3):
        out[0, j] = tmp[0, j] / s2 + c2x * tmp[2, j]
        out[1, j] = tmp[1, j] / s2 + c2y * tmp[2, j]
        out[2, j] = tmp[2, j]
    norm = 0.0
    for i in range(3):
        for j in range(3):
            norm += out[i, j] * out[i, j]
    norm = math.sqrt(norm)
    h22 = out[2, 2]
    div = h22 if abs(h22) > _H_RTOL * norm else math.copysign(norm, h22)
    for i in range(3):
        for j in range(3):
            out[i, j] /= div
    return valid

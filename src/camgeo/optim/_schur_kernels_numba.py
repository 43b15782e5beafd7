"""The former numba kernels of ``schur.py``, kept only while ``bench_core_vs_numba_bundle.py``
compares the C++ port with them (deleted with numba). Not used by camgeo itself."""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def _pair_records(ent_ptr, ent_block, ent_row, ent_col, ent_dim, nrb, batch, num_records):
    """``block_pairs``: bucket each point's block pairs by (batch, pair) without sorting."""
    num_points = ent_ptr.shape[0] - 1
    slot = np.full(nrb * nrb, -1, np.int64)
    touched = np.empty(num_records, np.int64)
    group_key = np.empty(num_records, np.int64)
    group_a = np.empty(num_records, np.int64)
    group_b = np.empty(num_records, np.int64)
    group_count = np.zeros(num_records, np.int64)
    rec_a = np.empty(num_records, np.int64)
    rec_b = np.empty(num_records, np.int64)
    num_groups = 0
    position = 0
    batch_ptr = np.zeros((num_points + batch - 1) // batch + 1, np.int64)
    for start in range(0, num_points, batch):
        stop = min(start + batch, num_points)
        first_group = num_groups
        num_touched = 0
        for j in range(start, stop):
            for a in range(ent_ptr[j], ent_ptr[j + 1]):
                for b in range(ent_ptr[j], a + 1):
                    key = ent_block[a] * nrb + ent_block[b]
                    if slot[key] < 0:
                        slot[key] = num_groups
                        group_key[num_groups] = key
                        group_a[num_groups] = a
                        group_b[num_groups] = b
                        touched[num_touched] = key
                        num_touched += 1
                        num_groups += 1
                    group_count[slot[key]] += 1
        # Offsets of this batch's groups, then the records in place.
        offsets = np.empty(num_groups - first_group + 1, np.int64)
        offsets[0] = position
        for g in range(first_group, num_groups):
            offsets[g - first_group + 1] = offsets[g - first_group] + group_count[g]
        fill = offsets[:-1].copy()
        for j in range(start, stop):
            for a in range(ent_ptr[j], ent_ptr[j + 1]):
                for b in range(ent_ptr[j], a + 1):
                    g = slot[ent_block[a] * nrb + ent_block[b]] - first_group
                    rec_a[fill[g]] = ent_row[a]
                    rec_b[fill[g]] = ent_row[b]
                    fill[g] += 1
        position = offsets[-1]
        batch_ptr[start // batch + 1] = num_groups
        for k in range(num_touched):
            slot[touched[k]] = -1
    pair_ptr = np.empty(num_groups + 1, np.int64)
    pair_ptr[0] = 0
    for g in range(num_groups):
        pair_ptr[g + 1] = pair_ptr[g] + group_count[g]
    pair_col = np.empty((num_groups, 2), np.int64)
    pair_dim = np.empty((num_groups, 2), np.int64)
    for g in range(num_groups):
        pair_col[g, 0] = ent_col[group_a[g]]
        pair_col[g, 1] = ent_col[group_b[g]]
        pair_dim[g, 0] = ent_dim[group_a[g]]
        pair_dim[g, 1] = ent_dim[group_b[g]]
    return pair_ptr, pair_col, pair_dim, rec_a, rec_b, batch_ptr


@_jit
def _invert_point_blocks(c_blocks, inverse, lower_inverse):
    """``inverse[j] = C_j^-1`` and ``lower_inverse[j] = L_j^-1`` (``C_j = L_j L_j^T``, Cholesky).

    Returns False if a block is not positive definite.
    """
    n, d, _ = c_blocks.shape
    lower = np.zeros((d, d))
    y = np.zeros(d)
    for j in range(n):
        c = c_blocks[j]
        for p in range(d):
            for q in range(p + 1):
                total = c[p, q]
                for k in range(q):
                    total -= lower[p, k] * lower[q, k]
                if p == q:
                    if not total > 0.0:
                        return False
                    lower[p, p] = np.sqrt(total)
                else:
                    lower[p, q] = total / lower[q, q]
        # inverse = L^-T L^-1, column by column of the identity.
        out = inverse[j]
        li = lower_inverse[j]
        for col in range(d):
            for p in range(d):
                total = 1.0 if p == col else 0.0
                for k in range(p):
                    total -= lower[p, k] * y[k]
                y[p] = total / lower[p, p]
                li[p, col] = y[p]
            for p in range(d - 1, -1, -1):
                total = y[p]
                for k in range(p + 1, d):
                    total -= lower[k, p] * out[k, col]
                out[p, col] = total / lower[p, p]
    return True


@_jit
def _gather_rows(row_ptr, row_col, ent_src, ent_row, ent_dim, src, transposed, l_inv, b_e, v, rhs):
    """``V = W L_j^-T`` (d_e, K) from the coupling blocks, and ``rhs -= B C^-1 b_e``.

    ``src`` holds the blocks ``B_a`` in the pairs' order, ``(E, d, d_e)``,
    or ``(E, d_e, d)`` when ``transposed``; W are their rows, sorted. With
    ``C_j = L_j L_j^T``, a point's share of S is ``V V^T``, of the rhs
    ``V (L_j^-1 b_e)``, and the back-substitution needs V alone, so that W
    is never stored. ``v`` is stored transposed, so that the pair kernel
    reads consecutive rows of a block as consecutive numbers.
    """
    de = l_inv.shape[1]
    point = 0
    y = np.zeros(de)
    for e in range(ent_src.shape[0]):
        r0 = ent_row[e]
        while r0 >= row_ptr[point + 1]:
            point += 1
        li = l_inv[point]
        block = src[ent_src[e]]
        for q in range(de):
            value = 0.0
            for k in range(q + 1):
                value += li[q, k] * b_e[point, k]
            y[q] = value
        for p in range(ent_dim[e]):
            row = r0 + p
            total = 0.0
            for q in range(de):
                value = 0.0
                for k in range(q + 1):
                    value += (block[k, p] if transposed else block[p, k]) * li[q, k]
                v[q, row] = value
                total += value * y[q]
            rhs[row_col[row]] -= total


@_jit
def _pair_products(s_matrix, pair_ptr, pair_col, pair_dim, rec_a, rec_b, batch_ptr, t, w):
    """``S[a, b] -= sum over shared points of V_a V_b^T`` (``t``, ``w``: V), pair by pair.

    Each (rest block a, rest block b) pair sums the products of the points
    of a batch that see both (the records), so that S is written once per
    pair and batch instead of once per point and pair, while the batch's
    rows stay in the cache (measured: 2x faster than point by point). (The
    pairs of one batch are distinct blocks of S, which threads could share
    out; numba's prange made it 10x slower on the loaded 2-core machine
    measured, so the loop is serial.)
    """
    de = t.shape[0]
    size = pair_dim.max() if pair_dim.size else 1
    acc = np.zeros((size, size))
    for pair in range(pair_ptr.shape[0] - 1):
        _pair_block(s_matrix, pair, pair_ptr, pair_col, pair_dim, rec_a, rec_b, t, w, de, acc)


@_inline
def _pair_block(s_matrix, pair, pair_ptr, pair_col, pair_dim, rec_a, rec_b, t, w, de, acc):
    """One block of S: ``S[a, b] -= sum_r t_a(r) w_b(r)^T`` over the group's records."""
    ca = pair_col[pair, 0]
    cb = pair_col[pair, 1]
    da = pair_dim[pair, 0]
    db = pair_dim[pair, 1]
    acc[:da, :db] = 0.0
    if de == 3 and db == 6:
        # Three rows of the block at a time, the eighteen sums in registers (measured
        # 10 % faster than two rows, 40 % faster than a 6 x 6 array of sums).
        lo = pair_ptr[pair]
        hi = pair_ptr[pair + 1]
        v0 = t[0]
        v1 = t[1]
        v2 = t[2]
        u0 = w[0]
        u1 = w[1]
        u2 = w[2]
        full = da - da % 3
        for p in range(0, full, 3):
            a0 = a1 = a2 = a3 = a4 = a5 = 0.0
            b0 = b1 = b2 = b3 = b4 = b5 = 0.0
            c0 = c1 = c2 = c3 = c4 = c5 = 0.0
            for r in range(lo, hi):
                ra = rec_a[r] + p
                rb = rec_b[r]
                x0, x1, x2 = v0[ra], v1[ra], v2[ra]
                y0, y1, y2 = v0[ra + 1], v1[ra + 1], v2[ra + 1]
                z0, z1, z2 = v0[ra + 2], v1[ra + 2], v2[ra + 2]
                w0, w1, w2 = u0[rb], u1[rb], u2[rb]
                a0 += x0 * w0 + x1 * w1 + x2 * w2
                b0 += y0 * w0 + y1 * w1 + y2 * w2
                c0 += z0 * w0 + z1 * w1 + z2 * w2
                w0, w1, w2 = u0[rb + 1], u1[rb + 1], u2[rb + 1]
                a1 += x0 * w0 + x1 * w1 + x2 * w2
                b1 += y0 * w0 + y1 * w1 + y2 * w2
                c1 += z0 * w0 + z1 * w1 + z2 * w2
                w0, w1, w2 = u0[rb + 2], u1[rb + 2], u2[rb + 2]
                a2 += x0 * w0 + x1 * w1 + x2 * w2
                b2 += y0 * w0 + y1 * w1 + y2 * w2
                c2 += z0 * w0 + z1 * w1 + z2 * w2
                w0, w1, w2 = u0[rb + 3], u1[rb + 3], u2[rb + 3]
                a3 += x0 * w0 + x1 * w1 + x2 * w2
                b3 += y0 * w0 + y1 * w1 + y2 * w2
                c3 += z0 * w0 + z1 * w1 + z2 * w2
                w0, w1, w2 = u0[rb + 4], u1[rb + 4], u2[rb + 4]
                a4 += x0 * w0 + x1 * w1 + x2 * w2
                b4 += y0 * w0 + y1 * w1 + y2 * w2
                c4 += z0 * w0 + z1 * w1 + z2 * w2
                w0, w1, w2 = u0[rb + 5], u1[rb + 5], u2[rb + 5]
                a5 += x0 * w0 + x1 * w1 + x2 * w2
                b5 += y0 * w0 + y1 * w1 + y2 * w2
                c5 += z0 * w0 + z1 * w1 + z2 * w2
            acc[p, 0], acc[p, 1], acc[p, 2] = a0, a1, a2
            acc[p, 3], acc[p, 4], acc[p, 5] = a3, a4, a5
            acc[p + 1, 0], acc[p + 1, 1], acc[p + 1, 2] = b0, b1, b2
            acc[p + 1, 3], acc[p + 1, 4], acc[p + 1, 5] = b3, b4, b5
            acc[p + 2, 0], acc[p + 2, 1], acc[p + 2, 2] = c0, c1, c2
            acc[p + 2, 3], acc[p + 2, 4], acc[p + 2, 5] = c3, c4, c5
        for p in range(full, da):
            for r in range(lo, hi):
                ra = rec_a[r] + p
                rb = rec_b[r]
                for q in range(6):
                    acc[p, q] += v0[ra] * u0[rb + q] + v1[ra] * u1[rb + q] + v2[ra] * u2[rb + q]
    else:
        for r in range(pair_ptr[pair], pair_ptr[pair + 1]):
            ra = rec_a[r]
            rb = rec_b[r]
            for p in range(da):
                for q in range(db):
                    total = 0.0
                    for k in range(de):
                        total += t[k, ra + p] * w[k, rb + q]
                    acc[p, q] += total
    for p in range(da):
        for q in range(db):
            s_matrix[ca + p, cb + q] -= acc[p, q]


@_jit
def _back_substitute(x_r, row_ptr, row_col, v, l_inv, b_e, x_e):
    """``x_e[j] = C_j^-1 (b_e[j] - W_j^T x_r) = L_j^-T (L_j^-1 b_e[j] - V_j^T x_r)``."""
    num_points = row_ptr.shape[0] - 1
    de = l_inv.shape[1]
    u = np.zeros(de)
    for j in range(num_points):
        li = l_inv[j]
        for q in range(de):
            value = 0.0
            for k in range(q + 1):
                value += li[q, k] * b_e[j, k]
            u[q] = value
        for p in range(row_ptr[j], row_ptr[j + 1]):
            value = x_r[row_col[p]]
            for k in range(de):
                u[k] -= v[k, p] * value
        for p in range(de):
            total = 0.0
            for k in range(p, de):
                total += li[k, p] * u[k]
            x_e[j, p] = total


@_jit
def _implicit_product(x, row_ptr, row_col, v, out):
    """``out -= B C^-1 B^T x = V (V^T x)`` (the point part of ``S x``)."""
    num_points = row_ptr.shape[0] - 1
    de = v.shape[0]
    u = np.zeros(de)
    for j in range(num_points):
        for k in range(de):
            u[k] = 0.0
        for p in range(row_ptr[j], row_ptr[j + 1]):
            value = x[row_col[p]]
            for k in range(de):
                u[k] += v[k, p] * value
        for p in range(row_ptr[j], row_ptr[j + 1]):
            total = 0.0
            for k in range(de):
                total += v[k, p] * u[k]
            out[row_col[p]] -= total


@_jit
def _diagonal_blocks(row_ptr, row_block, row_pos, w, t, out):
    """``out[block] -= W_a C_j^-1 W_a^T``: the point part of S's diagonal blocks."""
    num_points = row_ptr.shape[0] - 1
    de = w.shape[0]
    for j in range(num_points):
        lo = row_ptr[j]
        for p in range(lo, row_ptr[j + 1]):
            q = p
            while q >= lo and row_block[q] == row_block[p]:
                total = 0.0
                for k in range(de):
                    total += t[k, p] * w[k, q]
                target = out[row_block[p]]
                target[row_pos[p], row_pos[q]] -= total
                if q != p:
                    target[row_pos[q], row_pos[p]] -= total
                q -= 1

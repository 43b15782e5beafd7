"""Compiled reductions of the assembly (numba; imported only for large groups).

The same sums as ``assembly.py``'s NumPy path, in one pass over the rows
and without the (M, t_k, t_l) temporaries of the batched products: each
row's small product goes straight into its destination block.
"""

from __future__ import annotations

import numba

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def accumulate_symmetric(target, slots, x):
    """``target[slots[m]] += x[m]^T x[m]``: each product of the upper triangle, added twice."""
    m_rows, r, a = x.shape
    if r != 2:
        accumulate_products(target, slots, x, x)
        return
    for m in range(m_rows):
        block = target[slots[m]]
        x0 = x[m, 0]
        x1 = x[m, 1]
        for i in range(a):
            u0 = x0[i]
            u1 = x1[i]
            block[i, i] += u0 * u0 + u1 * u1
            for j in range(i + 1, a):
                total = u0 * x0[j] + u1 * x1[j]
                block[i, j] += total
                block[j, i] += total


@_jit
def accumulate_products(target, slots, x, y):
    """``target[slots[m]] += x[m]^T y[m]`` for every row m; x (M, r, a), y (M, r, b)."""
    m_rows, r, a = x.shape
    b = y.shape[2]
    if r == 2:  # reprojection errors: the two rows written out, which LLVM vectorizes
        for m in range(m_rows):
            block = target[slots[m]]
            x0 = x[m, 0]
            x1 = x[m, 1]
            y0 = y[m, 0]
            y1 = y[m, 1]
            for i in range(a):
                u0 = x0[i]
                u1 = x1[i]
                row = block[i]
                for j in range(b):
                    row[j] += u0 * y0[j] + u1 * y1[j]
        return
    for m in range(m_rows):
        block = target[slots[m]]
        for i in range(a):
            for j in range(b):
                total = 0.0
                for k in range(r):
                    total += x[m, k, i] * y[m, k, j]
                block[i, j] += total


@_jit
def accumulate_gradient(target, slots, jacobian, residuals):
    """``target[slots[m]] += jacobian[m]^T residuals[m]``; jacobian (M, r, t), residuals (M, r)."""
    m_rows, r, t = jacobian.shape
    for m in range(m_rows):
        row = target[slots[m]]
        for i in range(t):
            total = 0.0
            for k in range(r):
                total += jacobian[m, k, i] * residuals[m, k]
            row[i] += total


@_jit
def accumulate_step(product, jacobian, step, index):
    """``product[m] += jacobian[m] @ step[index[m]]``; product (M, r), step (n, t)."""
    m_rows, r, t = jacobian.shape
    for m in range(m_rows):
        s = step[index[m]]
        for k in range(r):
            total = 0.0
            for i in range(t):
                total += jacobian[m, k, i] * s[i]
            product[m, k] += total

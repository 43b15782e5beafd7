"""The Schur-complement linear solver: eliminate the block-diagonal family (the points).

With the eliminated family ``e`` (each block couples only with itself) last::

    [A B; B^T C] [x_r; x_e] = [b_r; b_e],   S = A - B C^-1 B^T
    S x_r = b_r - B C^-1 b_e,               x_e = C^-1 (b_e - B^T x_r)

(Triggs et al., "Bundle adjustment - a modern synthesis", 2000, sec. 6.1.) ``S`` is
factored densely up to ``SCHUR_DENSE_LIMIT`` columns, else solved by block-Jacobi
conjugate gradients; the kernels are C++ and threaded, with thread-independent results.

See docs/optim.md, "The Schur-complement solver".
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse

from camgeo import _compiled
from camgeo._blas import SingleThreadedBlas
from camgeo.optim.linear import DENSE_LIMIT, solve_dense, solve_sparse

__all__ = [
    "solve_schur",
    "make_schur_solver",
    "schur_complement",
    "back_substitute",
    "point_covariances",
    "SCHUR_DENSE_LIMIT",
]

#: The reduced system is formed and factored densely up to this many columns
#: (measured here: the Cholesky of 1,500 columns takes ~40 ms on one core);
#: above, conjugate gradients on the implicit Schur complement.
SCHUR_DENSE_LIMIT = 1500
#: Conjugate gradients stop at this residual, relative to the right-hand side,
#: or after PCG_MAX_ITERATIONS.
PCG_TOLERANCE = 1e-10
PCG_MAX_ITERATIONS = 1000

#: The Schur complement sums the products of a batch of points at a time, block
#: pair by block pair: the batch's rows (24 bytes each) stay in the L2 cache
#: (1 MB of it) while S is written once per pair and batch instead of once per
#: point and pair.
BATCH_BYTES = 1 << 20


class _Structure:
    """What one solve needs to know about the pattern, found once.

    See docs/optim.md, "The Schur-complement solver".

    The coupling blocks ``B_a`` (rest block a x point j, ``d_a x d_e``) are
    *entries*, sorted by point and, within a point, by column; their rows
    (row ``p`` of ``B_a`` has column ``col_a + p`` in the reduced system)
    are numbered in that order (``ent_row``), so that the kernels run over
    plain arrays whatever the families' dimensions. Each iteration the
    rows W are read once, into ``V = W L_j^-T`` (d_e, K) with
    ``C_j = L_j L_j^T`` (the ``gather_rows`` kernel): the point's share of S is
    then ``V V^T``.
    """

    def __init__(self, pattern, eliminate: str | None = None):
        layout = pattern.layout
        candidates = []
        for a, family in enumerate(layout):
            rows, cols = pattern.pairs.get((a, a), (None, None))
            if rows is not None and len(rows) and np.all(rows == cols):
                if eliminate is None or family.name == eliminate:
                    candidates.append(a)
        self.eliminated = None
        if not candidates or len(layout) < 2:
            return
        # The largest block-diagonal family (by columns) unless one is named.
        e = max(candidates, key=lambda a: (layout[a].size, -layout[a].dim))
        rest = [a for a in range(len(layout)) if a != e]
        self.eliminated = e
        fam_e = layout[e]
        self.dim_e = fam_e.dim
        self.num_e = fam_e.num_blocks
        rest_offset, block_base, offset, base = {}, {}, 0, 0
        for a in rest:
            rest_offset[a], block_base[a] = offset, base
            offset += layout[a].size
            base += layout[a].num_blocks
        self.rest_size = offset
        self.num_rest_blocks = base
        self.rest_columns = np.concatenate(
            [np.arange(layout[a].size) + layout[a].offset for a in rest]
        )
        self.e_columns = np.arange(fam_e.size) + fam_e.offset
        self.block_dims = np.concatenate(
            [np.full(layout[a].num_blocks, layout[a].dim, np.int64) for a in rest]
        )
        self.block_columns = np.concatenate(
            [rest_offset[a] + np.arange(layout[a].num_blocks) * layout[a].dim for a in rest]
        )
        self.dmax = max((layout[a].dim for a in rest), default=1)
        self.c_rows = pattern.pairs[(e, e)][0]
        # The rest-rest blocks, at their flat positions in S (and the transposes).
        n = self.rest_size
        self.rest_pairs = {}
        for (a, b), (rows, cols) in pattern.pairs.items():
            if a == e or b == e:
                continue
            la, lb = layout[a], layout[b]
            rr = rest_offset[a] + rows[:, None] * la.dim + np.arange(la.dim)
            cc = rest_offset[b] + cols[:, None] * lb.dim + np.arange(lb.dim)
            pos = (rr[:, :, None] * n + cc[:, None, :]).ravel()
            pos_t = None if a == b else (cc[:, None, :] * n + rr[:, :, None]).ravel()
            self.rest_pairs[(a, b)] = (pos, pos_t, rr, cc)
        # The coupling entries, in the pairs' order, then sorted by (point, column).
        self.couplings = []
        points, columns, blocks, dims = [], [], [], []
        for (a, b), (rows, cols) in pattern.pairs.items():
            if (a == e) == (b == e):
                continue
            other, transpose = (a, False) if b == e else (b, True)
            block_rows, point = (rows, cols) if b == e else (cols, rows)
            d = layout[other].dim
            self.couplings.append(((a, b), transpose, d))
            points.append(point)
            columns.append(rest_offset[other] + block_rows * d)
            blocks.append(block_base[other] + block_rows)
            dims.append(np.full(len(rows), d, np.int64))
        if points:
            point = np.concatenate(points).astype(np.int64)
            column = np.concatenate(columns).astype(np.int64)
            key = point * (n + 1) + column
            if len(key) < 2 or np.all(key[1:] > key[:-1]):
                order = np.arange(len(key))  # already sorted (points first in the layout)
            else:
                order = np.argsort(key, kind="stable")
            self.ent_src = order.astype(np.int64)
            self.ent_col = column[order]
            self.ent_block = np.concatenate(blocks)[order].astype(np.int64)
            self.ent_dim = np.concatenate(dims)[order]
            counts = np.bincount(point, minlength=self.num_e)
        else:
            self.ent_src = self.ent_col = self.ent_block = self.ent_dim = np.zeros(0, np.int64)
            counts = np.zeros(self.num_e, np.int64)
        self.ent_ptr = np.zeros(self.num_e + 1, np.int64)
        np.cumsum(counts, out=self.ent_ptr[1:])
        self.ent_row = np.zeros(len(self.ent_dim) + 1, np.int64)
        np.cumsum(self.ent_dim, out=self.ent_row[1:])
        self.num_rows = int(self.ent_row[-1])
        self.row_ptr = self.ent_row[self.ent_ptr]
        # Per row: its column, its rest block and its position in the block.
        entry_of_row = np.repeat(np.arange(len(self.ent_dim)), self.ent_dim)
        self.row_pos = np.arange(self.num_rows) - self.ent_row[entry_of_row]
        self.row_col = self.ent_col[entry_of_row] + self.row_pos
        self.row_block = self.ent_block[entry_of_row]
        self.ent_row = self.ent_row[:-1]
        self.single = len(self.couplings) == 1
        self._pairs = None

    def block_pairs(self):
        """The block pairs of S that points couple, and the records summed into each.

        Returns ``(pair_ptr, pair_col (n, 2), pair_dim (n, 2), rec_a, rec_b, batch_ptr)``:
        for each batch of points (``BATCH_BYTES`` of rows of V) and each pair of
        rest blocks (a >= b by column) seen together by a point of the batch,
        the first columns and dimensions of a and b, and for each such point the
        first rows of a and of b; ``batch_ptr`` delimits each batch's groups
        (distinct pairs). Built on first use, in linear time:
        ``sum_j k_j (k_j + 1) / 2`` records for k_j blocks per point.
        """
        if self._pairs is None:
            counts = np.diff(self.ent_ptr)
            num_records = int(np.sum(counts * (counts + 1) // 2))
            row_bytes = 8 * self.dim_e * max(self.num_rows / max(self.num_e, 1), 1.0)
            batch = max(16, int(BATCH_BYTES / row_bytes))
            num_batches = -(-self.num_e // batch)
            pair_ptr = np.empty(num_records + 1, np.int64)
            pair_col = np.empty((num_records, 2), np.int64)
            pair_dim = np.empty((num_records, 2), np.int64)
            rec_a = np.empty(num_records, np.int64)
            rec_b = np.empty(num_records, np.int64)
            batch_ptr = np.zeros(num_batches + 1, np.int64)
            num_groups = _compiled.core("optim").pair_records(
                self.ent_ptr,
                self.ent_block,
                self.ent_row,
                self.ent_col,
                self.ent_dim,
                self.num_rest_blocks,
                batch,
                pair_ptr,
                pair_col,
                pair_dim,
                rec_a,
                rec_b,
                batch_ptr,
            )
            self._pairs = (
                pair_ptr[: num_groups + 1],
                pair_col[:num_groups],
                pair_dim[:num_groups],
                rec_a,
                rec_b,
                batch_ptr,
            )
        return self._pairs

    def source(self, values: dict):
        """The coupling blocks as one array for the ``gather_rows`` kernel, and whether transposed.

        One coupling family (poses and points): its assembled blocks as they
        are, ``(E, d, d_e)`` or ``(E, d_e, d)``; several: stacked, padded and
        transposed to ``(E, dmax, d_e)``.
        """
        if self.single:
            pair, transpose, _ = self.couplings[0]
            return values[pair], transpose
        parts = []
        for pair, transpose, d in self.couplings:
            block = values[pair]
            if transpose:
                block = block.transpose(0, 2, 1)
            if d < self.dmax:
                padded = np.zeros((block.shape[0], self.dmax, self.dim_e))
                padded[:, :d] = block
                block = padded
            parts.append(block)
        return np.ascontiguousarray(np.concatenate(parts)), False


def _structure(pattern, eliminate: str | None = None) -> _Structure:
    key = ("schur", eliminate)
    if key not in pattern.cache:
        pattern.cache[key] = _Structure(pattern, eliminate)
    return pattern.cache[key]


# The solver ------------------------------------------------------------------------


class _Parts:
    """The numbers of one system split for the elimination, with the reduced rhs."""

    def __init__(self, structure: _Structure, equations):
        s = structure
        values = equations._values
        shift = equations.shift
        b = -equations.gradient
        e = s.eliminated
        de, ne = s.dim_e, s.num_e
        c_blocks = np.zeros((ne, de, de))
        c_blocks[s.c_rows] = values[(e, e)]
        diagonal = shift[s.e_columns].reshape(ne, de)
        c_blocks[:, np.arange(de), np.arange(de)] += diagonal
        kernels = _compiled.core("optim")
        self.c_inv = np.empty_like(c_blocks)
        self.l_inv = np.zeros_like(c_blocks)
        if not kernels.invert_point_blocks(c_blocks, self.c_inv, self.l_inv):
            raise np.linalg.LinAlgError("a point block of the damped system is not positive")
        self.b_r = b[s.rest_columns]
        self.b_e = np.ascontiguousarray(b[s.e_columns].reshape(ne, de))
        self.shift_r = shift[s.rest_columns]
        self.values = values
        self.v = np.empty((de, s.num_rows))
        self.rhs = self.b_r.copy()  # b_r - B C^-1 b_e
        src, transposed = s.source(values)
        kernels.gather_rows(
            s.row_ptr,
            s.row_col,
            s.ent_src,
            s.ent_row,
            s.ent_dim,
            np.ascontiguousarray(src, dtype=np.float64),
            transposed,
            self.l_inv,
            self.b_e,
            self.v,
            self.rhs,
        )


def _rest_matrix(structure: _Structure, parts: _Parts) -> np.ndarray:
    """``A`` with the shift on its diagonal, dense (rest_size, rest_size)."""
    n = structure.rest_size
    matrix = np.zeros(n * n)
    for pair, (pos, pos_t, _, _) in structure.rest_pairs.items():
        values = parts.values[pair].reshape(-1)
        matrix[pos] = values
        if pos_t is not None:
            matrix[pos_t] = values
    matrix = matrix.reshape(n, n)
    matrix[np.diag_indices(n)] += parts.shift_r
    return matrix


def _reduced_lower(structure: _Structure, parts: _Parts):
    """``S`` (its lower triangle is right; the upper is A's alone) and the reduced rhs."""
    s = structure
    s_matrix = _rest_matrix(s, parts)
    pair_ptr, pair_col, pair_dim, rec_a, rec_b, batch_ptr = s.block_pairs()
    _compiled.core("optim").pair_products(
        s_matrix, pair_ptr, pair_col, pair_dim, rec_a, rec_b, batch_ptr, parts.v, parts.v
    )
    return s_matrix, parts.rhs


def schur_complement(equations, eliminate: str | None = None):
    """The reduced camera system of ``equations`` (damped as given), dense.

    Returns
    -------
    S : ndarray, shape (n_r, n_r)
        ``A - B C^-1 B^T`` over the columns ``rest_columns`` (symmetric).
    rhs : ndarray, shape (n_r,)
        ``b_r - B C^-1 b_e`` with ``b = -gradient``.
    rest_columns : ndarray of int, shape (n_r,)
        The columns of the system the reduced one keeps (every family but the eliminated).
    context : object
        What :func:`back_substitute` and :func:`point_covariances` need.

    Raises
    ------
    ValueError
        If the system has no block-diagonal family to eliminate.
    numpy.linalg.LinAlgError
        If a point block is not positive definite.
    """
    structure = _structure(equations.pattern, eliminate)
    if structure.eliminated is None:
        raise ValueError("equations must have a block-diagonal family to eliminate; got none")
    parts = _Parts(structure, equations)
    s_matrix, rhs = _reduced_lower(structure, parts)
    lower = np.tril(s_matrix)
    s_matrix = lower + np.tril(s_matrix, -1).T
    return s_matrix, rhs, structure.rest_columns, (structure, parts)


def back_substitute(context, x_r: np.ndarray) -> np.ndarray:
    """The whole step (n,) from the reduced solution ``x_r`` (see :func:`schur_complement`)."""
    structure, parts = context
    x_r = np.ascontiguousarray(x_r, dtype=np.float64)
    x_e = np.empty((structure.num_e, structure.dim_e))
    _compiled.core("optim").back_substitute(
        x_r,
        structure.row_ptr,
        structure.row_col,
        parts.v,
        parts.l_inv,
        parts.b_e,
        x_e,
    )
    size = len(structure.rest_columns) + len(structure.e_columns)
    step = np.empty(size)
    step[structure.rest_columns] = x_r
    step[structure.e_columns] = x_e.reshape(-1)
    return step


def point_covariances(context, s_inverse: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Marginal covariances (k, d_e, d_e) of chosen eliminated blocks from ``S^-1``.

    ``Cov(x_e_j) = C_j^-1 + C_j^-1 W_j^T S^-1 W_j C_j^-1`` with ``W_j`` the
    coupling rows of block j over the rest's columns.
    """
    structure, parts = context
    out = np.empty((len(points), structure.dim_e, structure.dim_e))
    for n, j in enumerate(points):
        lo, hi = structure.row_ptr[j], structure.row_ptr[j + 1]
        columns = structure.row_col[lo:hi]
        t = parts.v[:, lo:hi].T @ parts.l_inv[j]  # W C_j^-1 = V L_j^-1
        out[n] = parts.c_inv[j] + t.T @ s_inverse[np.ix_(columns, columns)] @ t
    return out


def _solve_iterative(structure: _Structure, parts: _Parts) -> np.ndarray:
    """PCG on ``S x = rhs`` with block-Jacobi preconditioning, ``S`` never formed."""
    s = structure
    n = s.rest_size
    rows, cols, data = [], [], []
    for pair, (_, _, rr, cc) in s.rest_pairs.items():
        values = parts.values[pair]
        r = np.broadcast_to(rr[:, :, None], values.shape).ravel()
        c = np.broadcast_to(cc[:, None, :], values.shape).ravel()
        rows.append(r)
        cols.append(c)
        data.append(values.ravel())
        if pair[0] != pair[1]:
            rows.append(c)
            cols.append(r)
            data.append(values.ravel())
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    data.append(parts.shift_r)
    a_matrix = scipy.sparse.csr_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    rhs = parts.rhs

    kernels = _compiled.core("optim")

    def product(v):
        out = np.ascontiguousarray(a_matrix @ v)
        kernels.implicit_product(v, s.row_ptr, s.row_col, parts.v, out)
        return out

    # Block-Jacobi: the diagonal blocks of S, inverted.
    d = s.dmax
    dims = s.block_dims
    starts = s.block_columns
    blocks = np.zeros((s.num_rest_blocks, d, d))
    for k in range(d):
        for m in range(d):
            present = (k < dims) & (m < dims)
            entries = a_matrix[starts[present] + k, starts[present] + m]
            blocks[present, k, m] = np.asarray(entries).ravel()
    kernels.diagonal_blocks(s.row_ptr, s.row_block, s.row_pos, parts.v, parts.v, blocks)
    pad = np.arange(d)[None, :] >= dims[:, None]
    padded_block, padded_entry = np.nonzero(pad)
    blocks[padded_block, padded_entry, padded_entry] = 1.0
    try:
        inverses = np.linalg.inv(blocks)
    except np.linalg.LinAlgError:
        inverses = np.zeros_like(blocks)
        diagonal = np.abs(blocks[:, np.arange(d), np.arange(d)])
        inverses[:, np.arange(d), np.arange(d)] = 1.0 / np.maximum(diagonal, 1e-300)
    index = starts[:, None] + np.arange(d)[None, :]
    valid = ~pad

    def precondition(r):
        padded = np.zeros((s.num_rest_blocks, d))
        padded[valid] = r[index[valid]]
        z = np.einsum("bij,bj->bi", inverses, padded)
        out = np.empty(n)
        out[index[valid]] = z[valid]
        return out

    x = np.zeros(n)
    r = rhs.copy()
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    target = PCG_TOLERANCE * float(np.linalg.norm(rhs))
    for _ in range(min(PCG_MAX_ITERATIONS, max(n, 1))):
        if float(np.linalg.norm(r)) <= target:
            break
        q = product(p)
        curvature = float(p @ q)
        if not curvature > 0:
            raise np.linalg.LinAlgError("the reduced system is not positive definite")
        alpha = rz / curvature
        x += alpha * p
        r -= alpha * q
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x


def make_schur_solver(eliminate: str | None = None):
    """A ``solver(equations) -> step`` that eliminates the family named ``eliminate``.

    ``None`` eliminates the largest block-diagonal family (by columns), which
    is what :func:`solve_schur` does; bundle adjustment names its points.
    """

    def solver(equations) -> np.ndarray:
        return solve_schur(equations, eliminate=eliminate)

    return solver


def solve_schur(equations, *, eliminate: str | None = None) -> np.ndarray:
    """Solve the damped normal equations by eliminating a block-diagonal family.

    See docs/optim.md, "The Schur-complement solver": dense Cholesky of the reduced system up to
    ``SCHUR_DENSE_LIMIT`` columns, block-Jacobi preconditioned conjugate
    gradients above. Systems with nothing to eliminate go to the dense (or,
    above ``DENSE_LIMIT`` columns, the sparse) solver. ``eliminate`` names
    the family (default: the largest block-diagonal one).
    """
    structure = _structure(equations.pattern, eliminate)
    if structure.eliminated is None:
        return (solve_dense if equations.size <= DENSE_LIMIT else solve_sparse)(equations)
    parts = _Parts(structure, equations)
    if structure.rest_size <= SCHUR_DENSE_LIMIT:
        if structure.rest_size == 0:
            x_r = np.zeros(0)
        else:
            s_matrix, rhs = _reduced_lower(structure, parts)
            # cho_factor reads the lower triangle only, which is the one filled.
            with SingleThreadedBlas():
                factor = scipy.linalg.cho_factor(
                    s_matrix, lower=True, overwrite_a=True, check_finite=False
                )
                x_r = scipy.linalg.cho_solve(factor, rhs, check_finite=False)
    else:
        x_r = _solve_iterative(structure, parts)
    return back_substitute((structure, parts), x_r)

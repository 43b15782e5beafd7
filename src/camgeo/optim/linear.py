"""The damped normal equations of one Levenberg-Marquardt step, and their solvers.

Each iteration solves ``(H + diag(shift)) step = -gradient`` with ``H = J~^T J~`` (the
Gauss-Newton Hessian of the robustified cost), ``gradient = J~^T r~`` and
``shift = damping * D`` (Marquardt's clamped diagonal), handed to a linear solver as a
:class:`NormalEquations`. A solver is a callable ``solver(equations) -> step`` that raises
``numpy.linalg.LinAlgError`` when it cannot solve; registered: ``"dense"`` (Cholesky),
``"sparse"`` (SuperLU), ``"schur"`` (:mod:`camgeo.optim.schur`).

See docs/optim.md, "The damped normal equations and their solvers" (how to write one).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from camgeo._validation import check_choice

__all__ = [
    "BlockLayout",
    "HessianBlocks",
    "NormalEquations",
    "Pattern",
    "solve_dense",
    "solve_sparse",
    "LINEAR_SOLVERS",
    "DENSE_LIMIT",
    "linear_solver_for",
]

#: ``linear_solver="auto"`` takes the dense Cholesky up to this many columns:
#: measured here, the dense factorization of 1,000 columns takes 13 ms on one
#: core, and problems that small rarely have enough sparsity for SuperLU to win.
DENSE_LIMIT = 1000
#: ``solve_sparse`` keeps the elimination order (block-diagonal families first)
#: when the remaining system, which becomes dense, has at most this many columns.
SPARSE_NATURAL_LIMIT = 4000


@dataclass(frozen=True)
class BlockLayout:
    """One family of blocks in the system: columns ``offset + i * dim + e``."""

    name: str
    num_blocks: int
    dim: int
    offset: int

    @property
    def size(self) -> int:
        return self.num_blocks * self.dim

    @property
    def columns(self) -> slice:
        return slice(self.offset, self.offset + self.size)


@dataclass(frozen=True)
class HessianBlocks:
    """Nonzero blocks of ``H`` between two families: block ``(rows[p], cols[p])`` is ``values[p]``.

    ``values`` has shape ``(P, dim_a, dim_b)``.
    """

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray


class Pattern:
    """The block structure of the normal equations, shared by every iteration of a solve.

    ``layout`` lists the families; ``pairs`` the nonzero block pairs of each
    family pair ``(a, b)`` (layout indices, ``a <= b``) as ``(rows, cols)``;
    ``free`` marks the free coordinates. The dense and sparse index maps are
    built on first use and kept here; solvers may add their own caches in
    ``cache``.
    """

    def __init__(self, layout: tuple[BlockLayout, ...], pairs: dict, free: np.ndarray):
        self.layout = layout
        self.pairs = pairs
        self.free = free
        self.size = int(sum(family.size for family in layout))
        self.cache: dict[str, Any] = {}
        self._dense = None

    def _positions(self):
        """Flat positions ``row * n + col`` of every value of each pair, and of the transposes."""
        n = self.size
        result = {}
        for (a, b), (rows, cols) in self.pairs.items():
            la, lb = self.layout[a], self.layout[b]
            rr = la.offset + rows[:, None] * la.dim + np.arange(la.dim)
            cc = lb.offset + cols[:, None] * lb.dim + np.arange(lb.dim)
            pos = (rr[:, :, None] * n + cc[:, None, :]).ravel()
            pos_t = None if a == b else (cc[:, None, :] * n + rr[:, :, None]).ravel()
            result[(a, b)] = (pos, pos_t)
        return result

    def dense_positions(self):
        if self._dense is None:
            self._dense = self._positions()
        return self._dense

    def elimination_order(self) -> tuple[np.ndarray | None, int]:
        """A column order for sparse factorization: ``(order or None, size of the rest)``.

        Families whose blocks couple only with themselves (each point of a
        bundle adjustment, each pose of a calibration) come first, the
        largest first: eliminating them first creates no fill beyond the
        reduced system of the remaining families, the Schur complement's
        structure, which a fill-reducing ordering of the whole matrix
        misses (measured on 200 cameras and 2,000 points: SuperLU with this
        order 3x faster than with its minimum-degree ordering). None when no
        family qualifies.
        """
        if "elimination_order" not in self.cache:
            candidates = []
            for a in range(len(self.layout)):
                rows, cols = self.pairs.get((a, a), (np.zeros(0), np.zeros(0)))
                if len(rows) and np.all(rows == cols):
                    candidates.append(a)
            # An independent set, greedily from the largest: eliminated families must
            # not couple with each other (points and cameras both qualify alone).
            candidates.sort(key=lambda a: -self.layout[a].size)
            eliminated: list[int] = []
            for a in candidates:
                if all((min(a, b), max(a, b)) not in self.pairs for b in eliminated):
                    eliminated.append(a)
            rest = [a for a in range(len(self.layout)) if a not in eliminated]
            if not eliminated or not rest:
                self.cache["elimination_order"] = (None, self.size)
            else:
                order = np.concatenate(
                    [
                        np.arange(self.layout[a].size) + self.layout[a].offset
                        for a in eliminated + rest
                    ]
                )
                rest_size = int(sum(self.layout[a].size for a in rest))
                self.cache["elimination_order"] = (order, rest_size)
        return self.cache["elimination_order"]

    def sparse_structure(self, order: np.ndarray | None = None):
        """``(indptr, indices, {pair: (map, map_t)}, diag_map)`` of the CSR matrix ``H + diag``.

        With ``order`` (new column -> old column), of the permuted matrix
        ``A[order][:, order]``.
        """
        key = "sparse" if order is None else "sparse_ordered"
        if key not in self.cache:
            n = self.size
            positions = self.dense_positions()
            rank = None
            if order is not None:
                rank = np.empty(n, np.int64)
                rank[order] = np.arange(n)
            keys = []
            for pos, pos_t in positions.values():
                keys.append(pos if rank is None else rank[pos // n] * n + rank[pos % n])
                if pos_t is not None:
                    keys.append(pos_t if rank is None else rank[pos_t // n] * n + rank[pos_t % n])
            keys.append(np.arange(n, dtype=np.int64) * (n + 1))
            unique, inverse = np.unique(np.concatenate(keys), return_inverse=True)
            rows = unique // n
            indices = (unique % n).astype(np.int32 if n < 2**31 else np.int64)
            indptr = np.zeros(n + 1, dtype=indices.dtype)
            np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
            maps, start = {}, 0
            for pair, (pos, pos_t) in positions.items():
                stop = start + len(pos)
                if pos_t is None:
                    maps[pair] = (inverse[start:stop], None)
                    start = stop
                else:
                    maps[pair] = (inverse[start:stop], inverse[stop : stop + len(pos)])
                    start = stop + len(pos)
            self.cache[key] = (indptr, indices, maps, inverse[start:])
        return self.cache[key]


class NormalEquations:
    """``(H + diag(shift)) step = -gradient`` for one iteration, in block form.

    Attributes
    ----------
    pattern : Pattern
        The block structure (the same object for every iteration of a solve).
    layout : tuple of BlockLayout
        The families of blocks, in column order.
    blocks : mapping of (str, str) to HessianBlocks
        The nonzero blocks of ``H`` (see docs/optim.md, "The damped normal
        equations and their solvers").
    gradient : ndarray, shape (n,)
        ``J~^T r~``, zero at fixed coordinates.
    shift : ndarray, shape (n,)
        Added to the diagonal of ``H``: ``damping * diagonal`` at free
        coordinates, 1 at fixed ones.
    damping : float
        The Levenberg-Marquardt parameter ``lambda``.
    diagonal : ndarray, shape (n,)
        Marquardt's scaling ``D``: the diagonal of ``H`` clamped to
        ``[1e-6, 1e32]`` (as Ceres clamps it).
    """

    def __init__(self, pattern: Pattern, values: dict, gradient, shift, damping, diagonal):
        self.pattern = pattern
        self._values = values
        self.gradient = gradient
        self.shift = shift
        self.damping = float(damping)
        self.diagonal = diagonal

    @property
    def layout(self) -> tuple[BlockLayout, ...]:
        return self.pattern.layout

    @property
    def size(self) -> int:
        return self.pattern.size

    @property
    def free(self) -> np.ndarray:
        """Free coordinates, (n,) bool."""
        return self.pattern.free

    @property
    def blocks(self) -> dict[tuple[str, str], HessianBlocks]:
        layout = self.pattern.layout
        return {
            (layout[a].name, layout[b].name): HessianBlocks(rows, cols, self._values[(a, b)])
            for (a, b), (rows, cols) in self.pattern.pairs.items()
        }

    def family(self, name: str) -> BlockLayout:
        """The layout of one family by name."""
        for family in self.pattern.layout:
            if family.name == name:
                return family
        names = [family.name for family in self.pattern.layout]
        raise ValueError(f"name must be one of {names}; got {name!r}")

    def split(self, vector: np.ndarray) -> dict[str, np.ndarray]:
        """A vector (n,) as views ``(num_blocks, dim)`` per family name."""
        return {
            family.name: vector[family.columns].reshape(family.num_blocks, family.dim)
            for family in self.pattern.layout
        }

    def join(self, parts: Mapping[str, np.ndarray]) -> np.ndarray:
        """The inverse of :meth:`split`: one vector (n,) from ``(num_blocks, dim)`` per family."""
        return np.concatenate(
            [np.asarray(parts[family.name]).reshape(-1) for family in self.pattern.layout]
        )

    def dense(self, *, damped: bool = True) -> np.ndarray:
        """``H + diag(shift)`` (or ``H`` alone), an (n, n) ndarray."""
        n = self.size
        matrix = np.zeros(n * n)
        for pair, (pos, pos_t) in self.pattern.dense_positions().items():
            values = self._values[pair].reshape(-1)
            matrix[pos] = values
            if pos_t is not None:
                matrix[pos_t] = values
        matrix = matrix.reshape(n, n)
        if damped:
            matrix[np.diag_indices(n)] += self.shift
        return matrix

    def sparse(self, *, damped: bool = True, order: np.ndarray | None = None):
        """``H + diag(shift)`` (or ``H`` alone) as a SciPy CSR matrix (n, n).

        With ``order`` (``pattern.elimination_order()[0]``), the permuted
        matrix ``A[order][:, order]``, built directly.
        """
        indptr, indices, maps, diag_map = self.pattern.sparse_structure(order)
        data = np.zeros(len(indices))
        for pair, (where, where_t) in maps.items():
            values = self._values[pair].reshape(-1)
            data[where] = values
            if where_t is not None:
                data[where_t] = values
        if damped:
            data[diag_map] += self.shift if order is None else self.shift[order]
        n = self.size
        return scipy.sparse.csr_matrix((data, indices, indptr), shape=(n, n))

    def hessian_matvec(self, vector: np.ndarray) -> np.ndarray:
        """``H @ vector`` from the blocks (undamped)."""
        parts = self.split(vector)
        out = {family.name: np.zeros((family.num_blocks, family.dim)) for family in self.layout}
        layout = self.pattern.layout
        for (a, b), (rows, cols) in self.pattern.pairs.items():
            values = self._values[(a, b)]
            name_a, name_b = layout[a].name, layout[b].name
            _scatter_rows(out[name_a], rows, np.einsum("pij,pj->pi", values, parts[name_b][cols]))
            if a != b:
                _scatter_rows(
                    out[name_b], cols, np.einsum("pij,pi->pj", values, parts[name_a][rows])
                )
        return self.join(out)


def _scatter_rows(target: np.ndarray, rows: np.ndarray, values: np.ndarray) -> None:
    n, d = target.shape
    flat = (rows[:, None] * d + np.arange(d)).ravel()
    target += np.bincount(flat, weights=values.ravel(), minlength=n * d).reshape(n, d)


def solve_dense(equations: NormalEquations) -> np.ndarray:
    """Dense Cholesky (LAPACK, ``scipy.linalg.cho_factor``); for up to a few thousand columns."""
    matrix = equations.dense()
    factor = scipy.linalg.cho_factor(matrix, lower=True, overwrite_a=True, check_finite=False)
    return scipy.linalg.cho_solve(factor, -equations.gradient, check_finite=False)


def solve_sparse(equations: NormalEquations) -> np.ndarray:
    """Sparse LU (SuperLU through ``scipy.sparse.linalg.splu``) of the symmetric system.

    SciPy has no sparse Cholesky (and scikit-sparse's CHOLMOD is not a
    dependency), so this is SuperLU in symmetric mode: a fill-reducing
    minimum-degree ordering of ``A + A^T`` and no off-diagonal pivoting,
    which for a positive definite matrix gives the Cholesky factor's
    sparsity at about twice its work. The CSR arrays of a symmetric matrix
    are its CSC arrays, so no conversion is needed.
    """
    order, rest = equations.pattern.elimination_order()
    matrix = equations.sparse(order=order)
    csc = scipy.sparse.csc_matrix((matrix.data, matrix.indices, matrix.indptr), shape=matrix.shape)
    # With the block-diagonal families first and a small rest, the given order is
    # the good one; otherwise SuperLU's minimum-degree ordering of A + A^T.
    spec = "NATURAL" if order is not None and rest <= SPARSE_NATURAL_LIMIT else "MMD_AT_PLUS_A"
    try:
        factor = scipy.sparse.linalg.splu(
            csc, permc_spec=spec, diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )
    except RuntimeError as error:  # "Factor is exactly singular"
        raise np.linalg.LinAlgError(str(error)) from None
    rhs = -equations.gradient
    if order is None:
        return factor.solve(rhs)
    step = np.empty_like(rhs)
    step[order] = factor.solve(rhs[order])
    return step


def _solve_schur(equations: NormalEquations) -> np.ndarray:
    """``camgeo.optim.schur.solve_schur``, imported on first use (it imports scipy.linalg)."""
    # schur imports this module: at the top this import would be circular
    from camgeo.optim.schur import solve_schur

    return solve_schur(equations)


#: The linear solvers by name.
LINEAR_SOLVERS: dict[str, Callable[[NormalEquations], np.ndarray]] = {
    "dense": solve_dense,
    "sparse": solve_sparse,
    "schur": _solve_schur,
}


def linear_solver_for(spec: Any, pattern: Pattern) -> Callable[[NormalEquations], np.ndarray]:
    """The solver for ``linear_solver=spec``: a name, ``"auto"`` or a callable.

    ``"auto"``: dense up to ``DENSE_LIMIT`` columns; above, the Schur complement
    where a family couples only with itself (the points of a bundle adjustment:
    measured on 200 cameras and 2,000 points, 4x faster than SuperLU), else
    sparse.
    """
    if callable(spec):
        return spec
    check_choice("linear_solver", spec, ("auto", *LINEAR_SOLVERS))
    if spec == "auto":
        if pattern.size <= DENSE_LIMIT:
            spec = "dense"
        else:
            spec = "schur" if pattern.elimination_order()[0] is not None else "sparse"
    return LINEAR_SOLVERS[spec]

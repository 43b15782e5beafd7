"""Assembling ``J^T J`` and ``J^T r`` block by block, without forming ``J``.

Each row's products ``J_k^T J_l`` are summed into their destination block by one of
three reductions chosen once per solve (one GEMM, a scatter, or a sparse indicator
product); the pattern is found once per solve and each iteration fills in numbers.
Groups of at least ``COMPILED_ROWS`` rows take compiled loops
(``cpp/optim/assembly_kernels.cpp``).

See docs/optim.md, "Assembling the normal equations" (why this method, measured).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse

from camgeo import _compiled
from camgeo.optim.linear import BlockLayout, NormalEquations, Pattern

__all__ = ["Assembly"]

# Marquardt's diagonal is clamped as Ceres clamps it (min_lm_diagonal,
# max_lm_diagonal): a coordinate no residual depends on gets a tiny but
# positive diagonal, so the damped system stays positive definite.
MIN_DIAGONAL = 1e-6
MAX_DIAGONAL = 1e32
#: Groups with at least this many rows are reduced by the compiled kernels.
COMPILED_ROWS = 1024


def _kernels():
    return _compiled.core("optim")


def _contiguous(array):
    return np.ascontiguousarray(array, dtype=np.float64)


class _Reducer:
    """Sums rows ``(M, ...)`` into destination slots given per row (the three modes above)."""

    __slots__ = ("mode", "slots", "indicator", "row_slots", "compiled")

    def __init__(self, slot_of_row: np.ndarray):
        first = slot_of_row[0]
        self.indicator = None
        self.row_slots = np.ascontiguousarray(slot_of_row, dtype=np.int64)
        self.compiled = (
            len(slot_of_row) >= COMPILED_ROWS and _compiled.fast_path("optim") is not None
        )
        if np.all(slot_of_row == first):
            self.mode, self.slots = "sum", int(first)
            return
        if self.compiled:
            # The kernels need the slot of each row only: no indicator matrix.
            counts = np.bincount(self.row_slots)
            self.mode = "scatter" if counts.max() == 1 else "indicator"
            self.slots = slot_of_row
            return
        unique, inverse = np.unique(slot_of_row, return_inverse=True)
        if len(unique) == len(slot_of_row):
            self.mode, self.slots = "scatter", slot_of_row
            return
        m = len(slot_of_row)
        self.mode, self.slots = "indicator", unique
        self.indicator = scipy.sparse.csr_matrix(
            (np.ones(m), (inverse, np.arange(m))), shape=(len(unique), m)
        )

    def add_into(self, target: np.ndarray, rows: np.ndarray) -> None:
        """``target[slot_of_row[m]] += rows[m]`` for every m."""
        if self.mode == "sum":
            target[self.slots] += rows.sum(axis=0)
        elif self.mode == "scatter":
            target[self.slots] += rows
        else:
            m = rows.shape[0]
            reduced = self.indicator @ rows.reshape(m, -1)
            target[self.slots] += reduced.reshape((-1,) + rows.shape[1:])


def _unique_keys(keys: list, total: int):
    """The sorted distinct keys of a pair, and a lookup key -> slot where that is cheaper.

    Where the key space is not much larger than the keys (camera-point pairs
    of a bundle adjustment), a mark array replaces the sort: linear time,
    measured 4x faster than ``np.unique`` and ``searchsorted`` on 400,000 keys.
    """
    joined = np.concatenate(keys)
    if total <= max(8 * len(joined), 1 << 16) and total < 2**31:
        present = np.zeros(total, bool)
        present[joined] = True
        unique = np.flatnonzero(present)
        rank = np.empty(total, np.int64)
        rank[unique] = np.arange(len(unique))
        return unique, rank
    return np.unique(joined), None


@dataclass
class _Term:
    group: int
    k: int  # the two block references of the group whose product this is
    l: int
    transpose: bool  # store (J_k^T J_l)^T = J_l^T J_k
    pair: tuple[int, int]
    reducer: _Reducer | None = None


@dataclass
class _Ref:
    group: int
    k: int
    family: int  # index in the layout
    index: np.ndarray  # (M,) block of the family each row reads
    reducer: _Reducer


class Assembly:
    """The symbolic structure of a problem's normal equations, and the numeric fill.

    Parameters
    ----------
    families : list of (name, num_blocks, dim, free (num_blocks, dim))
        The families in the system (referenced by a group, not wholly fixed),
        in column order.
    group_refs : list (per group) of list of (k, family or -1, index (M,))
        Each group's block references; family -1 marks a reference outside
        the system (a wholly fixed block), which is skipped.
    """

    def __init__(self, families, group_refs):
        layout, offset = [], 0
        for name, num_blocks, dim, _ in families:
            layout.append(BlockLayout(name, num_blocks, dim, offset))
            offset += num_blocks * dim
        self.layout = tuple(layout)
        self.free_blocks = [free for *_, free in families]
        free = (
            np.concatenate([f.reshape(-1) for f in self.free_blocks])
            if families
            else np.zeros(0, bool)
        )
        self.free = free
        self.refs: list[list[_Ref]] = []
        terms: list[tuple[_Term, np.ndarray, np.ndarray]] = []
        for g, refs in enumerate(group_refs):
            inside = [(k, fam, idx) for k, fam, idx in refs if fam >= 0]
            self.refs.append([_Ref(g, k, fam, idx, _Reducer(idx)) for k, fam, idx in inside])
            for p, (k, fa, ia) in enumerate(inside):
                for l, fb, ib in inside[p:]:
                    a, b, rows, cols, transpose = fa, fb, ia, ib, False
                    if a > b:
                        a, b, rows, cols, transpose = fb, fa, ib, ia, True
                    terms.append((_Term(g, k, l, transpose, (a, b)), rows, cols))
                    if k != l and a == b:
                        terms.append((_Term(g, k, l, not transpose, (a, b)), cols, rows))
        pairs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        keys_of_pair: dict[tuple[int, int], list[np.ndarray]] = {}
        for term, rows, cols in terms:
            n_b = self.layout[term.pair[1]].num_blocks
            keys_of_pair.setdefault(term.pair, []).append(rows * n_b + cols)
        ranks = {}
        for pair, keys in keys_of_pair.items():
            n_b = self.layout[pair[1]].num_blocks
            unique, rank = _unique_keys(keys, self.layout[pair[0]].num_blocks * n_b)
            ranks[pair] = (unique, rank)
            pairs[pair] = (unique // n_b, unique % n_b)
        self.terms = []
        for term, rows, cols in terms:
            n_b = self.layout[term.pair[1]].num_blocks
            unique, rank = ranks[term.pair]
            keys = rows * n_b + cols
            slots = rank[keys] if rank is not None else np.searchsorted(unique, keys)
            term.reducer = _Reducer(slots)
            self.terms.append(term)
        self.pattern = Pattern(self.layout, pairs, free)
        # Fixed coordinates: zero their rows and columns of H (a mask per pair,
        # only where a family is partly fixed) and their gradient.
        # Only the blocks that touch a fixed coordinate are stored (with the gauge of
        # a bundle adjustment, a few of the camera-point blocks).
        self.masks = {}
        for (a, b), (rows, cols) in pairs.items():
            fa, fb = self.free_blocks[a], self.free_blocks[b]
            if fa.all() and fb.all():
                continue
            touched = np.flatnonzero(~fa[rows].all(axis=1) | ~fb[cols].all(axis=1))
            mask = fa[rows[touched]][:, :, None] & fb[cols[touched]][:, None, :]
            self.masks[(a, b)] = (touched, mask)
        # Where the diagonal blocks sit, for Marquardt's diagonal.
        self.diagonal_slots = []
        for a in range(len(self.layout)):
            rows, cols = pairs.get((a, a), (np.zeros(0, np.int64), np.zeros(0, np.int64)))
            on_diagonal = np.flatnonzero(rows == cols)
            self.diagonal_slots.append((on_diagonal, rows[on_diagonal]))

    @property
    def size(self) -> int:
        return self.pattern.size

    def build(self, outputs) -> tuple[dict, np.ndarray]:
        """Block values ``{pair: (P, t_a, t_b)}`` and the gradient (n,) from whitened outputs.

        ``outputs[g]`` is ``(residuals~ (M, r), jacobians~ list)`` of group g.
        """
        values = {
            pair: np.zeros((len(rows), self.layout[pair[0]].dim, self.layout[pair[1]].dim))
            for pair, (rows, _) in self.pattern.pairs.items()
        }
        for term in self.terms:
            jacobians = outputs[term.group][1]
            x, y = jacobians[term.k], jacobians[term.l]
            if x is None or y is None:
                continue
            if term.transpose:
                x, y = y, x
            target = values[term.pair]
            reducer = term.reducer
            if reducer.compiled and reducer.mode != "sum":
                if term.k == term.l:  # J_k^T J_k: symmetric, half the products
                    _kernels().accumulate_symmetric(target, reducer.row_slots, _contiguous(x))
                else:
                    _kernels().accumulate_products(
                        target, reducer.row_slots, _contiguous(x), _contiguous(y)
                    )
            elif reducer.mode == "sum":
                target[reducer.slots] += x.reshape(-1, x.shape[2]).T @ y.reshape(-1, y.shape[2])
            else:
                reducer.add_into(target, np.matmul(x.transpose(0, 2, 1), y))
        gradients = [np.zeros((family.num_blocks, family.dim)) for family in self.layout]
        for refs in self.refs:
            for ref in refs:
                residuals, jacobians = outputs[ref.group]
                jacobian = jacobians[ref.k]
                if jacobian is None:
                    continue
                if ref.reducer.compiled:
                    _kernels().accumulate_gradient(
                        gradients[ref.family],
                        ref.reducer.row_slots,
                        _contiguous(jacobian),
                        _contiguous(residuals),
                    )
                    continue
                rows = np.einsum("mrt,mr->mt", jacobian, residuals)
                ref.reducer.add_into(gradients[ref.family], rows)
        for pair, (touched, mask) in self.masks.items():
            values[pair][touched] *= mask
        gradient = np.concatenate([g.reshape(-1) for g in gradients]) if gradients else np.zeros(0)
        gradient *= self.free
        return values, gradient

    def hessian_diagonal(self, values: dict) -> np.ndarray:
        """The diagonal of ``H`` (n,) (zero at fixed coordinates)."""
        parts = []
        for a, family in enumerate(self.layout):
            diagonal = np.zeros((family.num_blocks, family.dim))
            slots, blocks = self.diagonal_slots[a]
            if len(slots):
                diagonal[blocks] = np.einsum("pii->pi", values[(a, a)][slots])
            parts.append(diagonal.reshape(-1))
        return np.concatenate(parts) if parts else np.zeros(0)

    def equations(self, values, gradient, damping: float, diagonal=None) -> NormalEquations:
        """The damped system: Marquardt's clamped diagonal times ``damping``, 1 where fixed.

        ``diagonal`` is ``hessian_diagonal(values)`` where the caller has it already.
        """
        diagonal = self.hessian_diagonal(values) if diagonal is None else diagonal
        diagonal = np.clip(diagonal, MIN_DIAGONAL, MAX_DIAGONAL)
        shift = np.where(self.free, damping * diagonal, 1.0)
        return NormalEquations(self.pattern, values, gradient, shift, damping, diagonal)

    def model_curvature(self, outputs, step: np.ndarray) -> float:
        """``step^T H step`` as ``sum |J~ step|^2``, from the Jacobians (no matrix needed)."""
        parts = [
            step[family.columns].reshape(family.num_blocks, family.dim) for family in self.layout
        ]
        total = 0.0
        for refs in self.refs:
            if not refs:
                continue
            residuals, jacobians = outputs[refs[0].group]
            product = np.zeros(residuals.shape)
            for ref in refs:
                jacobian = jacobians[ref.k]
                if jacobian is None:
                    continue
                if ref.reducer.compiled:
                    _kernels().accumulate_step(
                        product,
                        _contiguous(jacobian),
                        _contiguous(parts[ref.family]),
                        ref.reducer.row_slots,
                    )
                    continue
                product += np.matmul(jacobian, parts[ref.family][ref.index][:, :, None])[:, :, 0]
            total += float(np.sum(product * product))
        return total

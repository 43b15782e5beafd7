"""A least-squares problem: named parameter blocks and vectorized residual groups.

A :class:`ParameterBlock` holds one block or a family of blocks of one kind (``(n, d)``
vectors, a ``Pose`` of shape ``(n,)``). A :class:`ResidualGroup` is one vectorized
function over many residuals at once, returning residuals ``(M, r)`` and one Jacobian
``(M, r, tangent_dim)`` per block it names. The cost is ``0.5 * sum rho(s_m)``,
``s_m = sum_i w_mi r_mi**2``: SciPy's and Ceres' convention.

See docs/optim.md, "Blocks and residual groups".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo._validation import shape_error, shape_text
from camgeo.optim.losses import Loss, make_loss
from camgeo.optim.manifolds import Manifold, default_manifold

__all__ = ["ParameterBlock", "ResidualGroup", "Problem", "Evaluation"]


def _check_name(kind: str, name: Any) -> str:
    if not isinstance(name, str) or not name:
        raise TypeError(f"{kind} name must be a non-empty string; got {name!r}")
    return name


class ParameterBlock:
    """A named parameter block, or a family of blocks of one kind, with its update rule.

    Parameters
    ----------
    name : str
        The key of the block in the problem and in the result's ``values``.
    value : array_like or Pose
        The initial value: for a Euclidean block a vector ``(d,)`` (one
        block) or ``(n, d)`` (n blocks, e.g. the 3D points of a
        reconstruction); for ``SO3Manifold`` rotation matrices ``(3, 3)`` or
        ``(n, 3, 3)``; for ``SE3Manifold`` a ``Pose`` of shape ``()`` or ``(n,)``.
        Copied and converted to float64 NumPy (torch tensors included).
    manifold : Manifold, optional
        The update rule (:mod:`camgeo.optim.manifolds`): ``SE3Manifold()`` for a
        ``Pose``, ``Euclidean()`` otherwise.
    fixed : bool or array_like of bool
        Which tangent coordinates are held fixed: True for the whole
        block, or a mask that broadcasts to ``(n, tangent_dim)``: shape
        ``(tangent_dim,)`` for the same entries of every block, ``(n, 1)``
        for whole blocks, ``(n, tangent_dim)`` for any subset. Fixed
        entries of a Euclidean block, and fixed blocks of any kind, keep
        their initial values bit for bit.

    Examples
    --------
    >>> import numpy as np
    >>> fixed = np.array([[True], [False], [False], [False]])  # the first point, whole
    >>> block = ParameterBlock("points", np.zeros((4, 3)), fixed=fixed)
    >>> block
    ParameterBlock('points', 4 blocks of dim 3, Euclidean(), 3 of 12 entries fixed)
    """

    __slots__ = ("name", "value", "manifold", "num_blocks", "single", "tangent_dim", "fixed")

    def __init__(self, name: str, value: Any, *, manifold: Manifold | None = None, fixed=False):
        self.name = _check_name("parameter block", name)
        manifold = default_manifold(value) if manifold is None else manifold
        if not isinstance(manifold, Manifold):
            raise TypeError(f"manifold must be a Manifold; got {type(manifold).__name__}")
        self.manifold = manifold
        self.value, self.num_blocks, self.single = manifold.prepare(name, value)
        self.tangent_dim = int(manifold.tangent_dim(self.value))
        self.fixed = _fixed_mask(name, fixed, self.num_blocks, self.tangent_dim, self.single)

    @property
    def free(self) -> np.ndarray:
        """``~fixed``, shape (num_blocks, tangent_dim)."""
        return ~self.fixed

    def with_value(self, value: Any) -> ParameterBlock:
        """The same block (manifold, fixed mask) with another value of the same shape."""
        block = ParameterBlock(self.name, value, manifold=self.manifold, fixed=False)
        if (block.num_blocks, block.single) != (self.num_blocks, self.single):
            raise ValueError(
                f"values[{self.name!r}] must have {self.num_blocks} blocks like the initial value; "
                f"got {block.num_blocks}"
            )
        block.fixed = self.fixed
        return block

    def __repr__(self) -> str:
        count = "1 block" if self.single else f"{self.num_blocks} blocks"
        fixed = int(self.fixed.sum())
        total = self.fixed.size
        state = (
            "free"
            if fixed == 0
            else "fixed"
            if fixed == total
            else f"{fixed} of {total} entries fixed"
        )
        dim = self.tangent_dim
        return f"ParameterBlock({self.name!r}, {count} of dim {dim}, {self.manifold!r}, {state})"


def _fixed_mask(name: str, fixed: Any, num_blocks: int, dim: int, single: bool) -> np.ndarray:
    if isinstance(fixed, bool | np.bool_):
        mask = np.full((num_blocks, dim), bool(fixed))
    else:
        array = np.asarray(fixed)
        if array.dtype != np.bool_:
            raise TypeError(f"fixed must be a bool or a boolean mask; got dtype {array.dtype}")
        expected = (
            f"({dim},)" if single else f"({dim},), ({num_blocks}, 1) or ({num_blocks}, {dim})"
        )
        if array.ndim > 2 or (single and array.ndim > 1):
            raise shape_error("fixed", expected, array)
        try:
            mask = np.broadcast_to(array, (num_blocks, dim))
        except ValueError:
            hint = " (use shape (n, 1) to fix whole blocks)" if array.ndim == 1 else ""
            raise shape_error("fixed", expected, array, hint) from None
    mask = np.array(mask, dtype=bool)
    mask.flags.writeable = False
    return mask


class ResidualGroup:
    """A vectorized residual function over M residuals of dimension r, with its loss.

    Parameters
    ----------
    name : str
        Named in every error and in the result's per-group ``residuals``.
    function : callable
        ``function(*values) -> (residuals, jacobians)``, called with the
        current values of the blocks named in ``blocks``, in that order,
        each whole (a family ``(n, d)`` is passed as ``(n, d)``: index it
        with the same ``indices`` given here). It returns ``residuals``
        ``(M, r)`` and ``jacobians``, a sequence with one entry per name in
        ``blocks``: ``(M, r, tangent_dim)``, the derivative of row m with
        respect to the step of block ``indices[k][m]`` (see
        :mod:`camgeo.optim.manifolds`), or None where the residuals do not
        depend on that block. One-dimensional residuals may be returned as
        ``(M,)`` with Jacobians ``(M, tangent_dim)``.
    blocks : sequence of str
        Names of the parameter blocks the function reads. A name may appear
        twice (a relative pose between two views of one family).
    indices : sequence or mapping, optional
        For each name in ``blocks`` (a sequence in the same order, or a
        mapping by name when names are unique): which block of the family
        each residual row depends on, an int array ``(M,)`` or one int for
        every row. Not needed for single blocks or families of one block.
    loss : str or Loss, optional
        The robust loss (``"linear"``, ``"huber"``, ``"soft_l1"``,
        ``"cauchy"``, ``"arctan"``, ``"tukey"``, or a :class:`Loss`);
        plain least squares by default.
    loss_scale : float, optional
        The loss's scale in the unit of the residuals (default 1); with a
        :class:`Loss` instance, give the scale to it instead.
    weights : array_like, shape (M,) or (M, r), optional
        Weights of the squared residuals (the diagonal of the information
        matrix: ``1 / sigma**2``), applied before the loss. A full
        information matrix is applied in ``function`` by whitening: return
        ``L @ r`` and ``L @ J`` with ``L.T @ L`` the information.

    Examples
    --------
    >>> import numpy as np
    >>> samples = np.array([1.0, 2.0, 6.0])
    >>> def offsets(mean):  # residuals (3,), d residuals / d mean (3, 1)
    ...     return mean - samples, [np.ones((3, 1))]
    >>> ResidualGroup("offsets", offsets, ["mean"], loss="huber")
    ResidualGroup('offsets', blocks=['mean'], loss=HuberLoss(scale=1))
    """

    __slots__ = ("name", "function", "blocks", "indices", "loss", "weights")

    def __init__(
        self,
        name: str,
        function: Callable,
        blocks: Sequence[str],
        *,
        indices: Sequence[Any] | Mapping[str, Any] | None = None,
        loss: str | Loss | None = None,
        loss_scale: float | None = None,
        weights: Any = None,
    ):
        self.name = _check_name("residual group", name)
        if not callable(function):
            raise TypeError(f"function of residual group {name!r} must be callable")
        self.function = function
        if isinstance(blocks, str) or not isinstance(blocks, Sequence) or not blocks:
            raise TypeError(
                f"blocks of residual group {name!r} must be a non-empty sequence of block names; "
                f"got {blocks!r}"
            )
        self.blocks = tuple(_check_name("parameter block", block) for block in blocks)
        self.indices = _group_indices(name, self.blocks, indices)
        self.loss = make_loss(loss, loss_scale)
        if weights is None:
            self.weights = None
        else:
            array = np.array(weights, dtype=np.float64)
            if array.ndim not in (1, 2) or array.shape[0] == 0:
                raise shape_error(f"weights of residual group {name!r}", "(M,) or (M, r)", array)
            if not np.all(np.isfinite(array)) or np.any(array < 0):
                raise ValueError(f"weights of residual group {name!r} must be finite and >= 0")
            array.flags.writeable = False
            self.weights = array

    @property
    def num_rows(self) -> int | None:
        """M when the indices or weights fix it, else None (known at the first call)."""
        for index in self.indices:
            if isinstance(index, np.ndarray):
                return len(index)
        return None if self.weights is None else self.weights.shape[0]

    def __repr__(self) -> str:
        return f"ResidualGroup({self.name!r}, blocks={list(self.blocks)}, loss={self.loss!r})"


def _group_indices(name: str, blocks: tuple[str, ...], indices: Any) -> tuple[Any, ...]:
    if indices is None:
        return (None,) * len(blocks)
    if isinstance(indices, Mapping):
        if len(set(blocks)) != len(blocks):
            raise TypeError(
                f"indices of residual group {name!r} must be a sequence (in the order of blocks) "
                "when a block is named twice"
            )
        unknown = [key for key in indices if key not in blocks]
        if unknown:
            raise ValueError(
                f"indices of residual group {name!r} name blocks it does not use: {unknown}; "
                f"it uses {list(blocks)}"
            )
        indices = [indices.get(block) for block in blocks]
    if isinstance(indices, str) or not isinstance(indices, Sequence) or len(indices) != len(blocks):
        raise ValueError(
            f"indices of residual group {name!r} must have one entry per block ({len(blocks)}); "
            f"got {indices!r}"
        )
    result = []
    lengths = set()
    for block, index in zip(blocks, indices, strict=True):
        if index is None:
            result.append(None)
            continue
        array = np.asarray(index)
        if array.dtype.kind not in "iu":
            raise TypeError(
                f"indices of residual group {name!r} for block {block!r} must be integers; "
                f"got dtype {array.dtype}"
            )
        if array.ndim == 0:
            result.append(int(array))
            continue
        if array.ndim != 1 or len(array) == 0:
            raise shape_error(
                f"indices of residual group {name!r} for block {block!r}", "(M,)", array
            )
        array = np.array(array, dtype=np.int64)
        array.flags.writeable = False
        lengths.add(len(array))
        result.append(array)
    if len(lengths) > 1:
        raise ValueError(
            f"indices of residual group {name!r} must all have the same length M; "
            f"got lengths {sorted(lengths)}"
        )
    return tuple(result)


@dataclass(frozen=True)
class Evaluation:
    """The cost of a problem at some values, with each group's share and residuals.

    ``residuals`` are the functions' raw residuals ``(M, r)`` (before
    weights and loss), by group name.
    """

    cost: float
    group_costs: Mapping[str, float]
    residuals: Mapping[str, np.ndarray]


class Problem:
    """Parameter blocks and the residual groups that read them.

    Parameters
    ----------
    blocks : sequence of ParameterBlock
        Unique names.
    groups : sequence of ResidualGroup
        Unique names; each names only blocks of ``blocks``, with indices
        inside each family.

    Raises
    ------
    ValueError
        For an empty problem, duplicate or unknown names, missing or
        out-of-range indices, or groups whose lengths disagree.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> def line(coeffs):
    ...     residuals = coeffs[0] * t + coeffs[1] - 2.0 * t
    ...     return residuals, [np.stack([t, np.ones_like(t)], axis=-1)]
    >>> problem = Problem([ParameterBlock("coeffs", [0.0, 0.0])],
    ...                   [ResidualGroup("line", line, ["coeffs"])])
    >>> problem.evaluate().cost  # 0.5 * sum((2 t)**2)
    3.75
    """

    def __init__(self, blocks: Sequence[ParameterBlock], groups: Sequence[ResidualGroup]):
        for name, items in (("blocks", blocks), ("groups", groups)):
            if isinstance(items, ParameterBlock | ResidualGroup) or not hasattr(items, "__iter__"):
                raise TypeError(f"{name} must be a sequence; got {type(items).__name__}")
        blocks, groups = list(blocks), list(groups)
        if not blocks:
            raise ValueError("blocks must hold at least one ParameterBlock; got none")
        if not groups:
            raise ValueError("groups must hold at least one ResidualGroup; got none")
        self.blocks: dict[str, ParameterBlock] = {}
        for block in blocks:
            if not isinstance(block, ParameterBlock):
                raise TypeError(f"blocks must be ParameterBlocks; got {type(block).__name__}")
            if block.name in self.blocks:
                raise ValueError(f"blocks must have unique names; got {block.name!r} twice")
            self.blocks[block.name] = block
        names = set()
        for group in groups:
            if not isinstance(group, ResidualGroup):
                raise TypeError(f"groups must be ResidualGroups; got {type(group).__name__}")
            if group.name in names:
                raise ValueError(f"groups must have unique names; got {group.name!r} twice")
            names.add(group.name)
            self._check_group(group)
        self.groups: tuple[ResidualGroup, ...] = tuple(groups)

    def _check_group(self, group: ResidualGroup) -> None:
        rows = group.num_rows
        if group.weights is not None and rows is not None and group.weights.shape[0] != rows:
            raise ValueError(
                f"weights of residual group {group.name!r} has M={group.weights.shape[0]} "
                f"but its indices have M={rows}"
            )
        for block_name, index in zip(group.blocks, group.indices, strict=True):
            block = self.blocks.get(block_name)
            if block is None:
                raise ValueError(
                    f"residual group {group.name!r} names an unknown block {block_name!r}; "
                    f"the blocks are {list(self.blocks)}"
                )
            n = block.num_blocks
            if index is None:
                if n > 1:
                    raise ValueError(
                        f"residual group {group.name!r} must give indices for block "
                        f"{block_name!r}, which holds {n} blocks"
                    )
                continue
            low, high = (index, index) if isinstance(index, int) else (index.min(), index.max())
            if low < 0 or high >= n:
                bad = low if low < 0 else high
                raise ValueError(
                    f"indices of residual group {group.name!r} for block {block_name!r} must be "
                    f"in [0, {n}); got {bad}"
                )

    @property
    def values(self) -> dict[str, Any]:
        """The blocks' current (initial) values, by name."""
        return {name: block.value for name, block in self.blocks.items()}

    def with_values(self, values: Mapping[str, Any]) -> Problem:
        """The same problem started from other values (a mapping by block name, any subset)."""
        unknown = [name for name in values if name not in self.blocks]
        if unknown:
            raise ValueError(
                f"values name unknown blocks {unknown}; the blocks are {list(self.blocks)}"
            )
        blocks = [
            block.with_value(values[name]) if name in values else block
            for name, block in self.blocks.items()
        ]
        return Problem(blocks, self.groups)

    def evaluate(self, values: Mapping[str, Any] | None = None) -> Evaluation:
        """The cost (and each group's raw residuals) at ``values`` (default: the blocks' own).

        Raises a ValueError where a group returns arrays of the wrong shape
        or non-finite residuals.
        """
        problem = self if not values else self.with_values(values)
        group_costs, residuals = {}, {}
        for group in problem.groups:
            args = [problem.blocks[name].value for name in group.blocks]
            dims = [problem.blocks[name].tangent_dim for name in group.blocks]
            out = call_group(group, args, dims, group.num_rows)
            if not out.finite:
                raise ValueError(f"residual group {group.name!r} returned {out.finite_error}")
            cost, _, _ = whiten(group, out.residuals, None)
            group_costs[group.name] = cost
            residuals[group.name] = out.residuals
        return Evaluation(math.fsum(group_costs.values()), group_costs, residuals)


# Calling groups (shared by the optimizer and the Jacobian check) -------------------


@dataclass
class GroupOutput:
    residuals: np.ndarray  # (M, r)
    jacobians: list  # (M, r, t) or None, one per block reference
    finite: bool = True
    finite_error: str = ""


def _all_finite(array: np.ndarray) -> bool:
    # One pass without temporaries: a finite sum proves every element finite;
    # only a non-finite sum (which overflow of huge values also gives) pays for the exact test.
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.sum(array)):
            return True
    return bool(np.all(np.isfinite(array)))


def call_group(
    group: ResidualGroup, args: list, dims: list[int], num_rows: int | None, *, jacobians=True
) -> GroupOutput:
    """Call a group's function, check what it returned against the contract."""
    out = group.function(*args)
    if not isinstance(out, tuple | list) or len(out) != 2:
        raise TypeError(
            f"residual group {group.name!r} must return (residuals, jacobians); "
            f"got {type(out).__name__}"
        )
    residuals, jacs = out
    residuals = np.asarray(residuals, dtype=np.float64)
    one_dim = residuals.ndim == 1
    if one_dim:
        residuals = residuals[:, None]
    rows_text = "M" if num_rows is None else str(num_rows)
    if residuals.ndim != 2 or (num_rows is not None and residuals.shape[0] != num_rows):
        raise ValueError(
            f"residual group {group.name!r} must return residuals with shape ({rows_text}, r); "
            f"got {shape_text(np.shape(out[0]))}"
        )
    if residuals.shape[0] == 0 or residuals.shape[1] == 0:
        raise ValueError(
            f"residual group {group.name!r} must return at least one residual; "
            f"got shape {shape_text(np.shape(out[0]))}"
        )
    m, r = residuals.shape
    if group.weights is not None:
        w = group.weights
        if w.shape[0] != m or (w.ndim == 2 and w.shape[1] != r):
            expected = f"({m},)" if w.ndim == 1 else f"({m}, {r})"
            raise shape_error(
                f"weights of residual group {group.name!r}",
                f"{expected} to match its residuals {shape_text((m, r))}",
                w,
            )
    result = GroupOutput(residuals, [])
    if not _all_finite(residuals):
        result.finite, result.finite_error = False, "non-finite residuals"
    if not jacobians:
        return result
    if isinstance(jacs, np.ndarray) or not isinstance(jacs, Sequence) or len(jacs) != len(dims):
        raise ValueError(
            f"residual group {group.name!r} must return a sequence of {len(dims)} Jacobians "
            f"(one per block in {list(group.blocks)}); got {type(jacs).__name__}"
            + (f" of length {len(jacs)}" if isinstance(jacs, Sequence) else "")
        )
    for k, (jac, dim) in enumerate(zip(jacs, dims, strict=True)):
        if jac is None:
            result.jacobians.append(None)
            continue
        array = np.asarray(jac, dtype=np.float64)
        if one_dim and array.ndim == 2:
            array = array[:, None, :]
        expected = (m, dim) if one_dim else (m, r, dim)
        if array.shape != (m, r, dim):
            raise ValueError(
                f"residual group {group.name!r} must return jacobians[{k}] (block "
                f"{group.blocks[k]!r}) with shape {shape_text(expected)}; "
                f"got {shape_text(np.shape(jac))}"
            )
        if result.finite and not _all_finite(array):
            result.finite = False
            result.finite_error = f"a non-finite Jacobian for block {group.blocks[k]!r}"
        result.jacobians.append(array)
    return result


def whiten(group: ResidualGroup, residuals: np.ndarray, jacobians: list | None):
    """Apply weights and the robust loss: ``(cost, residuals~, jacobians~)``.

    Returns the group's cost ``0.5 * sum rho(s_m)`` and the residuals and
    Jacobians scaled so that ``J~^T r~`` is the gradient of the cost and
    ``J~^T J~`` its Gauss-Newton Hessian. The scaling is Ceres'
    ``Corrector`` (Triggs et al., "Bundle adjustment - a modern synthesis",
    2000, sec. 4.3): with ``rho'' > 0`` the Triggs correction
    ``J~ = sqrt(rho') (I - alpha r r^T / |r|^2) J``; where ``rho'' <= 0``,
    which holds for every loss in :mod:`~camgeo.optim.losses`, the
    correction would make the model's curvature negative, and the scaling
    is the IRLS one, ``r~ = sqrt(rho') r``, ``J~ = sqrt(rho') J``. SciPy
    instead scales a one-dimensional residual by ``rho' + 2 rho'' s``
    clamped at a tiny value; both give the same gradient and the same
    minimum.
    """
    if group.weights is not None:
        root = np.sqrt(group.weights)
        root = root[:, None] if root.ndim == 1 else root
        residuals = residuals * root
        if jacobians is not None:
            jacobians = [None if j is None else j * root[:, :, None] for j in jacobians]
    loss = group.loss
    if loss.is_trivial:
        return 0.5 * float(np.sum(residuals * residuals)), residuals, jacobians
    s = np.sum(residuals * residuals, axis=1)
    rho, rho1, rho2 = loss.evaluate(s)
    cost = 0.5 * float(np.sum(rho))
    sqrt_rho1 = np.sqrt(np.maximum(rho1, 0.0))
    triggs = (s > 0) & (rho2 > 0) & (rho1 > 0)
    if not np.any(triggs):
        scaled = residuals * sqrt_rho1[:, None]
        if jacobians is not None:
            jacobians = [None if j is None else j * sqrt_rho1[:, None, None] for j in jacobians]
        return cost, scaled, jacobians
    safe_s = np.where(triggs, s, 1.0)
    safe_rho1 = np.where(triggs, rho1, 1.0)
    alpha = np.where(triggs, 1.0 - np.sqrt(1.0 + 2.0 * safe_s * rho2 / safe_rho1), 0.0)
    scaled = residuals * (sqrt_rho1 / (1.0 - alpha))[:, None]
    if jacobians is not None:
        # J~ = sqrt(rho') (J - (alpha / s) r (r^T J))
        coefficient = (alpha / safe_s)[:, None, None]
        corrected = []
        for j in jacobians:
            if j is None:
                corrected.append(None)
                continue
            r_t_j = np.einsum("mr,mrt->mt", residuals, j)[:, None, :]
            corrected.append(
                sqrt_rho1[:, None, None] * (j - coefficient * residuals[:, :, None] * r_t_j)
            )
        jacobians = corrected
    return cost, scaled, jacobians

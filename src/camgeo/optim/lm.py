"""Levenberg-Marquardt on block-sparse problems: :func:`solve_least_squares`.

Each iteration assembles the damped normal equations (:mod:`camgeo.optim.assembly`),
solves them (:mod:`camgeo.optim.linear`) and moves every block by its manifold's ``plus``.
A step is taken only when the cost decreases; the damping follows Nielsen's rule
(Madsen, Nielsen and Tingleff, 2004, eq. 3.16) on Marquardt's scaling. A NaN or
infinity ends the run with ``success=False`` and a reason that names the group.

See docs/optim.md, "The Levenberg-Marquardt loop".
"""

from __future__ import annotations

import enum
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from camgeo._blas import with_one_blas_thread
from camgeo._results import Result
from camgeo._validation import check_positive, shape_text
from camgeo.optim.assembly import Assembly
from camgeo.optim.linear import NormalEquations, linear_solver_for
from camgeo.optim.manifolds import Euclidean
from camgeo.optim.problem import Problem, _all_finite, call_group, whiten

__all__ = [
    "solve_least_squares",
    "LeastSquaresResult",
    "IterationRecord",
    "Termination",
    "Covariance",
]

# A step is accepted when actual / predicted decrease exceeds this (Ceres'
# min_relative_decrease), and the damping stays within these bounds (the
# inverses of Ceres' max and min trust region radii).
MIN_RATIO = 1e-3
MIN_DAMPING = 1e-16
MAX_DAMPING = 1e32
# Covariances of up to this many free coordinates use a dense eigendecomposition
# (a rank report and a pseudo-inverse); larger ones a sparse factorization.
DENSE_COVARIANCE_LIMIT = 2000


class Termination(enum.StrEnum):
    """Why a solve stopped; ``converged`` tells the successful ones apart."""

    FUNCTION_TOLERANCE = "converged: function tolerance"
    GRADIENT_TOLERANCE = "converged: gradient tolerance"
    PARAMETER_TOLERANCE = "converged: parameter tolerance"
    ZERO_COST = "converged: zero cost"
    MAX_ITERATIONS = "stopped: maximum iterations"
    NO_DECREASE = "failed: no step decreased the cost"
    NON_FINITE = "failed: non-finite residuals or Jacobians"

    @property
    def converged(self) -> bool:
        return self.value.startswith("converged")


@dataclass(frozen=True)
class IterationRecord:
    """One iteration: the step tried, what it gave, and whether it was taken.

    ``cost`` is the cost after the iteration (the candidate's if accepted);
    ``damping`` the lambda the step was solved with; ``ratio`` the actual
    over the predicted decrease (NaN where no step was evaluated);
    ``gradient`` the scaled gradient measure before the step (see
    ``gradient_tolerance`` in :func:`solve_least_squares`).
    """

    iteration: int
    cost: float
    candidate_cost: float
    damping: float
    step_norm: float
    gradient: float
    ratio: float
    accepted: bool
    seconds: float


@dataclass(frozen=True, repr=False)
class LeastSquaresResult(Result):
    """The outcome of :func:`solve_least_squares`.

    Attributes
    ----------
    values : mapping of str to ndarray or Pose
        The optimized blocks by name, in the shapes given (a ``Pose`` for
        SE3Manifold blocks). Fixed blocks are the initial objects themselves.
    success : bool
        True when a convergence test was met (``termination.converged``).
    termination : Termination
        Why it stopped; ``reason`` says it with the numbers.
    reason : str
    initial_cost, final_cost : float
        ``0.5 * sum rho(s)`` at the start and at ``values``;
        ``final_cost <= initial_cost`` always.
    num_iterations : int
        Linear solves (accepted and rejected steps).
    history : tuple of IterationRecord
    residuals : mapping of str to ndarray (M, r)
        Each group's raw residuals at ``values`` (before weights and loss).
    num_residuals : int
        Scalar residuals, ``sum M * r`` over the groups.
    num_free : int
        Free tangent coordinates.
    seconds : float
        Wall time of the solve.
    """

    values: Mapping[str, Any]
    success: bool
    termination: Termination
    reason: str
    initial_cost: float
    final_cost: float
    num_iterations: int
    history: tuple[IterationRecord, ...]
    residuals: Mapping[str, np.ndarray]
    num_residuals: int
    num_free: int
    seconds: float
    _final: Any = field(default=None, compare=False)

    def _repr_fields(self) -> str:
        blocks = ", ".join(
            f"{name} {shape_text(_shape_of(value))}" for name, value in self.values.items()
        )
        return (
            f"cost {self.initial_cost:.6g} -> {self.final_cost:.6g} in "
            f"{self.num_iterations} iterations, blocks: {blocks}"
        )

    @property
    def accepted_iterations(self) -> int:
        return sum(record.accepted for record in self.history)

    def covariance(
        self,
        blocks: str | Sequence[str] | Mapping[str, Any] | None = None,
        *,
        residual_variance: float | str = 1.0,
    ) -> Covariance:
        """The covariance of chosen blocks' tangent coordinates at the solution.

        Parameters
        ----------
        blocks : str, sequence of str, or mapping of str to int or sequence of int
            The blocks: names (every block of each family) or, by name,
            which blocks of a family (``{"poses": [0, 3]}``). All blocks in
            the optimization by default.
        residual_variance : float or "estimate"
            ``sigma^2`` multiplying ``(J~^T J~)^-1``: 1 when the residuals are
            already whitened (weights are their information), or
            ``"estimate"`` for ``2 * final_cost / (num_residuals - rank)``, the
            residual variance at the solution.

        Returns
        -------
        Covariance
            ``matrix`` over the chosen coordinates, in the order of
            ``labels``; rows and columns of fixed coordinates are zero.

        Notes
        -----
        The Gauss-Newton Hessian ``H = J~^T J~`` over all free coordinates is
        inverted (the marginal covariance of the chosen blocks is a block
        of ``H^-1``, not the inverse of ``H``'s block). Up to
        ``DENSE_COVARIANCE_LIMIT`` free coordinates, ``H`` is scaled to unit
        diagonal and eigendecomposed: eigenvalues below ``n * eps`` times the
        largest count as zero, ``rank`` reports how many are left, and the
        covariance is the pseudo-inverse in those scaled coordinates. A
        rank deficit is a *gauge freedom*, a direction in which the cost
        does not change (bundle adjustment without fixed cameras has 7:
        rotation, translation and scale of the whole scene), and
        ``null_space`` holds those directions restricted to the chosen
        coordinates; fix blocks (``ParameterBlock(fixed=...)``) to remove
        them. Larger problems use a sparse LU factorization and report
        ``success=False`` where ``H`` is singular.
        """
        return _covariance(self, blocks, residual_variance)


def _shape_of(value) -> tuple[int, ...]:
    shape = getattr(value, "shape", ())
    return tuple(shape)


@dataclass(frozen=True, repr=False)
class Covariance:
    """Covariance of chosen blocks (see :meth:`LeastSquaresResult.covariance`).

    Attributes
    ----------
    matrix : ndarray, shape (k, k)
        Over the tangent coordinates of the chosen blocks, in the order of
        ``labels``; zero rows and columns at fixed coordinates.
    labels : tuple of (str, int, int)
        ``(block name, block index, coordinate)`` of each row.
    rank : int or None
        Rank of the Gauss-Newton Hessian over all free coordinates (None
        where the sparse path was taken).
    dimension : int
        The number of free coordinates.
    residual_variance : float
        The ``sigma^2`` applied.
    null_space : ndarray, shape (k, dimension - rank)
        The gauge directions, restricted to the chosen coordinates.
    success : bool
    reason : str
    """

    matrix: np.ndarray
    labels: tuple[tuple[str, int, int], ...]
    rank: int | None
    dimension: int
    residual_variance: float
    null_space: np.ndarray
    success: bool
    reason: str

    @property
    def num_gauge_freedoms(self) -> int:
        return 0 if self.rank is None else self.dimension - self.rank

    @property
    def std(self) -> np.ndarray:
        """Standard deviations, sqrt of the diagonal, shape (k,)."""
        return np.sqrt(np.maximum(np.diag(self.matrix), 0.0))

    def block(self, name: str, index: int | None = None) -> np.ndarray:
        """The covariance of one family (all its chosen blocks) or of one block of it."""
        rows = [
            i
            for i, (block, number, _) in enumerate(self.labels)
            if block == name and (index is None or number == index)
        ]
        if not rows:
            raise ValueError(f"name and index must select chosen blocks; got {name!r}, {index!r}")
        return self.matrix[np.ix_(rows, rows)]

    def __repr__(self) -> str:
        names = sorted({name for name, _, _ in self.labels})
        rank = "unknown" if self.rank is None else f"{self.rank} of {self.dimension}"
        return (
            f"Covariance(success={self.success}, {len(self.labels)} coordinates of {names}, "
            f"rank {rank}, gauge freedoms {self.num_gauge_freedoms}, reason={self.reason!r})"
        )


# The solve -------------------------------------------------------------------------


@dataclass
class _State:
    values: dict  # block name -> value
    outputs: list  # per group: GroupOutput (raw)
    whitened: list  # per group: (residuals~, jacobians~)
    cost: float
    residual_norm: float


class _Compiled:
    """The fixed structure of one solve: which blocks move, the assembly, the rows."""

    def __init__(self, problem: Problem, first_outputs):
        self.problem = problem
        blocks = problem.blocks
        referenced = {name for group in problem.groups for name in group.blocks}
        self.system = [
            name for name, block in blocks.items() if name in referenced and not block.fixed.all()
        ]
        family_of = {name: a for a, name in enumerate(self.system)}
        families = [
            (name, blocks[name].num_blocks, blocks[name].tangent_dim, blocks[name].free)
            for name in self.system
        ]
        group_refs = []
        self.num_residuals = 0
        for group, out in zip(problem.groups, first_outputs, strict=True):
            m = out.residuals.shape[0]
            self.num_residuals += out.residuals.size
            refs = []
            for k, (name, index) in enumerate(zip(group.blocks, group.indices, strict=True)):
                if index is None:
                    index = np.zeros(m, np.int64)
                elif isinstance(index, int):
                    index = np.full(m, index, np.int64)
                refs.append((k, family_of.get(name, -1), index))
            group_refs.append(refs)
        self.assembly = Assembly(families, group_refs)
        self.free = self.assembly.free
        # Blocks of a family with at least one free coordinate move; the others
        # are restored bit for bit after each plus.
        self.moving = {name: blocks[name].free.any(axis=1) for name in self.system}

    def plus(self, values: dict, step: np.ndarray) -> dict:
        moved = dict(values)
        for family in self.assembly.layout:
            block = self.problem.blocks[family.name]
            delta = step[family.columns].reshape(family.num_blocks, family.dim)
            new = block.manifold.plus(values[family.name], delta)
            moving = self.moving[family.name]
            if isinstance(block.manifold, Euclidean):
                # Fixed entries keep their numbers bit for bit (x + 0.0 would turn -0.0 into 0.0).
                old = values[family.name]
                new = np.where(block.fixed.reshape(old.shape), old, new)
            elif not moving.all():
                new = block.manifold.select(~moving, values[family.name], new)
            moved[family.name] = new
        return moved

    def coordinate_scale(self, values: dict) -> np.ndarray:
        """The size of the value along each coordinate of the system, (n,)."""
        parts = [
            self.problem.blocks[name].manifold.coordinate_scale(values[name]).reshape(-1)
            for name in self.system
        ]
        return np.concatenate(parts) if parts else np.zeros(0)


def _evaluate(problem: Problem, values: dict, num_rows: list) -> tuple[list, str]:
    outputs = []
    for g, group in enumerate(problem.groups):
        args = [values[name] for name in group.blocks]
        dims = [problem.blocks[name].tangent_dim for name in group.blocks]
        out = call_group(group, args, dims, num_rows[g])
        if not out.finite:
            return outputs, f"residual group {group.name!r} returned {out.finite_error}"
        outputs.append(out)
    return outputs, ""


def _whiten_all(problem: Problem, outputs: list) -> tuple[list, float, float]:
    whitened, costs, squares = [], [], 0.0
    for group, out in zip(problem.groups, outputs, strict=True):
        cost, residuals, jacobians = whiten(group, out.residuals, out.jacobians)
        whitened.append((residuals, jacobians))
        costs.append(cost)
        squares += float(np.sum(residuals * residuals))
    return whitened, math.fsum(costs), math.sqrt(squares)


def _progress_printer(progress: Any, max_iterations: int):
    if progress is False or progress is None:
        return None, None
    if callable(progress):
        return progress, None
    if progress == "tqdm":
        # tqdm loads only when a progress bar is asked for
        from tqdm import tqdm

        bar = tqdm(total=max_iterations, desc="least squares", unit="it", leave=False)

        def update(record: IterationRecord) -> None:
            bar.update(1)
            bar.set_postfix(cost=f"{record.cost:.6g}", damping=f"{record.damping:.1e}")

        return update, bar
    if progress is True:

        def show(record: IterationRecord) -> None:
            mark = "accepted" if record.accepted else "rejected"
            print(
                f"iteration {record.iteration:4d}  cost {record.cost:.9e}  "
                f"step {record.step_norm:.2e}  damping {record.damping:.1e}  "
                f"ratio {record.ratio:.3f}  gradient {record.gradient:.1e}  {mark}",
                file=sys.stdout,
            )

        return show, None
    raise TypeError(f"progress must be False, True, 'tqdm' or a callable; got {progress!r}")


@with_one_blas_thread
def solve_least_squares(
    problem: Problem,
    *,
    max_iterations: int = 100,
    function_tolerance: float = 1e-10,
    gradient_tolerance: float = 1e-10,
    parameter_tolerance: float = 1e-12,
    initial_damping: float = 1e-4,
    linear_solver: str | Callable[[NormalEquations], np.ndarray] = "auto",
    progress: bool | str | Callable[[IterationRecord], None] = False,
) -> LeastSquaresResult:
    """Minimize ``0.5 * sum rho(|r|^2)`` of a :class:`~camgeo.optim.Problem` by Levenberg-Marquardt.

    Parameters
    ----------
    problem : Problem
        Parameter blocks (their values are the start) and residual groups.
    max_iterations : int
        Most linear solves (accepted and rejected steps).
    function_tolerance : float
        Converged when an accepted step lowers the cost by no more than
        this fraction of it.
    gradient_tolerance : float
        Converged when ``max_i |g_i| / (sqrt(H_ii) * |r~|) <= gradient_tolerance``,
        the cosine between the residual vector and each column of the
        Jacobian (MINPACK's test): independent of the units of parameters
        and residuals.
    parameter_tolerance : float
        Converged when ``|D step| <= parameter_tolerance * (|D x| + parameter_tolerance)``,
        with ``D`` the square root of Marquardt's diagonal (the norms of the
        Jacobian's columns) and ``x`` the size of the value along each
        coordinate (``|x_i|`` for vectors, 1 radian for rotations, ``|t|`` for
        a pose's translation): MINPACK's test, in the units of the residuals,
        so that a large parameter does not hide the steps of a small one.
        Tighter than the other two by default: it is the test that stops
        zero-residual problems, where quadratic convergence makes the extra
        digits cost about one iteration.
    initial_damping : float
        The first lambda, relative to Marquardt's diagonal (Ceres' initial
        trust region radius of 1e4 is lambda = 1e-4: nearly Gauss-Newton).
    linear_solver : {"auto", "dense", "sparse", "schur"} or callable
        ``"dense"``: Cholesky of the assembled matrix; ``"sparse"``: SuperLU
        on a CSR matrix; ``"schur"``: the Schur complement on the families
        that remain once a block-diagonal one (points) is eliminated
        (:mod:`camgeo.optim.schur`); ``"auto"``: dense up to ``DENSE_LIMIT``
        (1000) columns, else Schur where a family couples only with itself,
        else sparse; a callable ``solver(equations) -> step``
        (:mod:`camgeo.optim.linear` says how to write one).
    progress : bool, "tqdm" or callable
        True prints one line per iteration; ``"tqdm"`` shows a progress
        bar; a callable receives each :class:`IterationRecord`. Off by default.

    Returns
    -------
    LeastSquaresResult
        Always; ``success=False`` with a ``reason`` where it did not converge
        (maximum iterations, no decreasing step, a non-finite residual).

    Raises
    ------
    ValueError, TypeError
        Where a group returns arrays of the wrong shape or type (the
        message names the group and the shape expected), or for bad options.
    """
    start_time = time.perf_counter()
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem; got {type(problem).__name__}")
    if (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, int)
        or max_iterations < 0
    ):
        raise ValueError(f"max_iterations must be an int >= 0; got {max_iterations!r}")
    for name, value in (
        ("function_tolerance", function_tolerance),
        ("gradient_tolerance", gradient_tolerance),
        ("parameter_tolerance", parameter_tolerance),
    ):
        if value != 0:
            check_positive(name, value)
    damping = check_positive("initial_damping", initial_damping)
    report, bar = _progress_printer(progress, max_iterations)

    values = dict(problem.values)
    num_rows = [group.num_rows for group in problem.groups]
    outputs, failure = _evaluate(problem, values, num_rows)
    if failure:
        return _failed_at_start(problem, values, failure, start_time)
    num_rows = [out.residuals.shape[0] for out in outputs]
    compiled = _Compiled(problem, outputs)
    assembly = compiled.assembly
    solver = linear_solver_for(linear_solver, assembly.pattern)
    whitened, cost, residual_norm = _whiten_all(problem, outputs)
    state = _State(values, outputs, whitened, cost, residual_norm)
    initial_cost = cost
    hessian, gradient = assembly.build(whitened)
    diagonal = assembly.hessian_diagonal(hessian)
    scale = compiled.coordinate_scale(values)
    history: list[IterationRecord] = []
    factor = 2.0
    termination, detail = Termination.MAX_ITERATIONS, f"({max_iterations} reached)"
    if assembly.size == 0 or not compiled.free.any():
        termination, detail = Termination.PARAMETER_TOLERANCE, "(every parameter is fixed)"
        max_iterations = 0
    elif state.cost == 0.0:
        termination, detail = Termination.ZERO_COST, ""
        max_iterations = 0

    def record_rejected(step_norm: float) -> None:
        """History (and progress) for an iteration whose step was not tried or not taken."""
        record = IterationRecord(
            iteration, state.cost, math.nan, damping, step_norm, gradient_measure,
            math.nan, False, time.perf_counter() - tick,
        )  # fmt: skip
        history.append(record)
        if report:
            report(record)

    try:
        iteration = 0
        while iteration < max_iterations:
            gradient_measure = _gradient_measure(diagonal, gradient, state.residual_norm)
            if gradient_measure <= gradient_tolerance:
                termination = Termination.GRADIENT_TOLERANCE
                detail = f"(scaled gradient {gradient_measure:.2e} <= {gradient_tolerance:g})"
                break
            iteration += 1
            tick = time.perf_counter()
            equations = assembly.equations(hessian, gradient, damping, diagonal)
            try:
                step = np.asarray(solver(equations), dtype=np.float64)
                if step.shape != (assembly.size,):
                    raise ValueError(
                        f"linear_solver must return a step of shape ({assembly.size},); "
                        f"got {shape_text(step.shape)}"
                    )
                solved = _all_finite(step)
            except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
                solved = False
            if not solved:
                record_rejected(math.nan)
                damping, factor = damping * factor, factor * 2.0
                if damping > MAX_DAMPING:
                    termination, detail = Termination.NO_DECREASE, "(the linear solver failed)"
                    break
                continue
            step = np.where(compiled.free, step, 0.0)
            step_norm = float(np.linalg.norm(step))
            # MINPACK's test in the units of the residuals: |D step| <= tol (|D x| + tol).
            root = np.sqrt(equations.diagonal)
            scaled_step = float(np.linalg.norm(root * step))
            scaled_x = float(np.linalg.norm(root * scale * compiled.free))
            if scaled_step <= parameter_tolerance * (scaled_x + parameter_tolerance):
                termination = Termination.PARAMETER_TOLERANCE
                detail = (
                    f"(scaled step {scaled_step:.2e} <= {parameter_tolerance:g} * "
                    f"({scaled_x:.2e} + tolerance))"
                )
                record_rejected(step_norm)
                break
            curvature = assembly.model_curvature(state.whitened, step)
            predicted = -(float(gradient @ step) + 0.5 * curvature)
            candidate_values = compiled.plus(state.values, step)
            candidate_outputs, failure = _evaluate(problem, candidate_values, num_rows)
            if failure:
                termination, detail = (
                    Termination.NON_FINITE,
                    f"({failure} at iteration {iteration})",
                )
                record_rejected(step_norm)
                break
            candidate_whitened, candidate_cost, candidate_norm = _whiten_all(
                problem, candidate_outputs
            )
            actual = state.cost - candidate_cost
            ratio = actual / predicted if predicted > 0 else (math.inf if actual > 0 else -math.inf)
            accepted = actual > 0 and (predicted <= 0 or ratio > MIN_RATIO)
            record = IterationRecord(
                iteration,
                candidate_cost if accepted else state.cost,
                candidate_cost,
                damping,
                step_norm,
                gradient_measure,
                ratio,
                accepted,
                0.0,
            )
            if accepted:
                old_cost = state.cost
                state = _State(
                    candidate_values,
                    candidate_outputs,
                    candidate_whitened,
                    candidate_cost,
                    candidate_norm,
                )
                hessian, gradient = assembly.build(candidate_whitened)
                diagonal = assembly.hessian_diagonal(hessian)
                scale = compiled.coordinate_scale(candidate_values)
                damping = max(
                    MIN_DAMPING, damping * max(1.0 / 3.0, 1.0 - (2.0 * min(ratio, 1.0) - 1.0) ** 3)
                )
                factor = 2.0
            else:
                damping, factor = damping * factor, factor * 2.0
            record = _with_seconds(record, time.perf_counter() - tick)
            history.append(record)
            if report:
                report(record)
            if accepted:
                if state.cost == 0.0:
                    termination, detail = Termination.ZERO_COST, ""
                    break
                if actual <= function_tolerance * old_cost:
                    termination = Termination.FUNCTION_TOLERANCE
                    detail = (
                        f"(relative decrease {actual / old_cost:.2e} <= {function_tolerance:g})"
                    )
                    break
            elif damping > MAX_DAMPING:
                termination = Termination.NO_DECREASE
                detail = (
                    f"(damping above {MAX_DAMPING:g}; check the Jacobians with check_jacobians)"
                )
                break
    finally:
        if bar is not None:
            bar.close()

    final = (compiled, hessian, gradient, state.cost)
    return LeastSquaresResult(
        values=MappingProxyType(dict(state.values)),
        success=termination.converged,
        termination=termination,
        reason=f"{termination.value} {detail}".strip(),
        initial_cost=initial_cost,
        final_cost=state.cost,
        num_iterations=len(history),
        history=tuple(history),
        residuals=MappingProxyType(
            {
                group.name: out.residuals
                for group, out in zip(problem.groups, state.outputs, strict=True)
            }
        ),
        num_residuals=compiled.num_residuals,
        num_free=int(compiled.free.sum()),
        seconds=time.perf_counter() - start_time,
        _final=final,
    )


def _with_seconds(record: IterationRecord, seconds: float) -> IterationRecord:
    return IterationRecord(**{**record.__dict__, "seconds": seconds})


def _gradient_measure(diagonal: np.ndarray, gradient: np.ndarray, norm: float) -> float:
    """MINPACK's ``max_i |g_i| / (|J_i| |r|)``: the cosine between r and each column of J."""
    if norm == 0.0:
        return 0.0
    used = diagonal > 0
    if not used.any():
        return 0.0
    return float(np.max(np.abs(gradient[used]) / np.sqrt(diagonal[used]))) / norm


def _failed_at_start(problem: Problem, values: dict, failure: str, start_time: float):
    return LeastSquaresResult(
        values=MappingProxyType(dict(values)),
        success=False,
        termination=Termination.NON_FINITE,
        reason=f"{Termination.NON_FINITE.value} ({failure} at the start)",
        initial_cost=math.nan,
        final_cost=math.nan,
        num_iterations=0,
        history=(),
        residuals=MappingProxyType({}),
        num_residuals=0,
        num_free=0,
        seconds=time.perf_counter() - start_time,
        _final=None,
    )


# Covariance ------------------------------------------------------------------------


def _chosen(compiled: _Compiled, blocks) -> list[tuple[str, np.ndarray]]:
    problem = compiled.problem
    if blocks is None:
        names = {name: None for name in compiled.system}
    elif isinstance(blocks, str):
        names = {blocks: None}
    elif isinstance(blocks, Mapping):
        names = dict(blocks)
    else:
        names = {name: None for name in blocks}
    chosen = []
    for name, which in names.items():
        if name not in problem.blocks:
            raise ValueError(
                f"blocks must name blocks of the problem {list(problem.blocks)}; got {name!r}"
            )
        n = problem.blocks[name].num_blocks
        index = np.arange(n) if which is None else np.atleast_1d(np.asarray(which, dtype=np.int64))
        if index.ndim != 1 or np.any(index < 0) or np.any(index >= n):
            raise ValueError(f"blocks[{name!r}] must hold block indices in [0, {n}); got {which!r}")
        chosen.append((name, index))
    return chosen


def _covariance(result: LeastSquaresResult, blocks, residual_variance) -> Covariance:
    if result._final is None:
        raise ValueError("covariance needs a solve that evaluated its start; this one failed there")
    compiled, hessian, gradient, cost = result._final
    assembly = compiled.assembly
    problem = compiled.problem
    chosen = _chosen(compiled, blocks)
    layout = {family.name: family for family in assembly.layout}
    labels, columns = [], []  # columns: index in the system or -1 (fixed / outside)
    unconstrained = []
    for name, index in chosen:
        block = problem.blocks[name]
        for i in index:
            for e in range(block.tangent_dim):
                labels.append((name, int(i), e))
                if name in layout and block.free[i, e]:
                    columns.append(layout[name].offset + int(i) * block.tangent_dim + e)
                else:
                    columns.append(-1)
                    if not block.fixed[i, e] and name not in layout:
                        unconstrained.append(name)
    columns = np.asarray(columns, dtype=np.int64)
    k = len(labels)
    free_columns = np.flatnonzero(compiled.free)
    dimension = len(free_columns)
    position = np.full(assembly.size, -1, np.int64)
    position[free_columns] = np.arange(dimension)
    chosen_free = np.flatnonzero(columns >= 0)
    sub = position[columns[chosen_free]]
    equations = assembly.equations(hessian, gradient, 0.0)
    matrix = np.zeros((k, k))
    if unconstrained:
        reason = f"no residual depends on block {sorted(set(unconstrained))[0]!r}"
        return Covariance(
            matrix, tuple(labels), None, dimension, math.nan, np.zeros((k, 0)), False, reason
        )
    rank = None
    null_space = np.zeros((k, 0))
    if dimension <= DENSE_COVARIANCE_LIMIT:
        h = equations.dense(damped=False)[np.ix_(free_columns, free_columns)]
        diagonal = np.diag(h).copy()
        scale = np.where(diagonal > 0, 1.0 / np.sqrt(np.where(diagonal > 0, diagonal, 1.0)), 0.0)
        scaled = h * scale[:, None] * scale[None, :]
        eigenvalues, vectors = np.linalg.eigh(scaled)
        top = eigenvalues[-1] if dimension else 0.0
        keep = eigenvalues > max(top, 0.0) * dimension * np.finfo(float).eps
        rank = int(keep.sum())
        kept = vectors[:, keep] * scale[:, None]
        inverse = (kept[sub] / eigenvalues[keep]) @ kept[sub].T
        null = vectors[:, ~keep] * scale[:, None]
        null_space = np.zeros((k, dimension - rank))
        null_space[chosen_free] = null[sub]
        reason = (
            "full rank"
            if rank == dimension
            else (
                f"rank {rank} of {dimension}: {dimension - rank} gauge freedoms (directions of "
                "unchanged cost); the covariance is the pseudo-inverse in unit-diagonal coordinates"
            )
        )
    else:
        h = equations.sparse(damped=False)[free_columns][:, free_columns].tocsc()
        try:
            factor = scipy.sparse.linalg.splu(h, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError:
            return Covariance(
                matrix, tuple(labels), None, dimension, math.nan, null_space, False,
                "the Gauss-Newton Hessian is singular (gauge freedom?): fix blocks to remove it",
            )  # fmt: skip
        unit = np.zeros((dimension, len(sub)))
        unit[sub, np.arange(len(sub))] = 1.0
        inverse = factor.solve(unit)[sub]
        reason = "sparse factorization (rank not computed)"
    dof_rank = dimension if rank is None else rank
    if residual_variance == "estimate":
        dof = compiled.num_residuals - dof_rank
        if dof <= 0:
            return Covariance(
                matrix, tuple(labels), rank, dimension, math.nan, null_space, False,
                f"cannot estimate the residual variance with {compiled.num_residuals} residuals "
                f"and {dof_rank} parameters",
            )  # fmt: skip
        sigma2 = 2.0 * cost / dof
    elif isinstance(residual_variance, str):
        raise ValueError(
            f"residual_variance must be a float or 'estimate'; got {residual_variance!r}"
        )
    else:
        sigma2 = check_positive("residual_variance", residual_variance)
    matrix[np.ix_(chosen_free, chosen_free)] = sigma2 * inverse
    return Covariance(matrix, tuple(labels), rank, dimension, sigma2, null_space, True, reason)

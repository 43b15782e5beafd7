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
    solver = linear_solver_for(linear_solver, compiled.assembly.pattern)
    whitened, cost, residual_norm = _whiten_all(problem, outputs)
    run = _Iterations(
        compiled,
        solver,
        num_rows,
        _State(values, outputs, whitened, cost, residual_norm),
        damping,
        _Tolerances(function_tolerance, gradient_tolerance, parameter_tolerance),
        report,
    )
    try:
        termination, detail = run.until_stopped(max_iterations)
    finally:
        if bar is not None:
            bar.close()
    return run.result(termination, detail, initial_cost=cost, start_time=start_time)


@dataclass(frozen=True)
class _Tolerances:
    function: float
    gradient: float
    parameter: float


class _Iterations:
    """One Levenberg-Marquardt run: the current point, its normal equations and the damping."""

    def __init__(self, compiled, solver, num_rows, state, damping, tolerances, report):
        self.compiled = compiled
        self.problem = compiled.problem
        self.assembly = compiled.assembly
        self.solver = solver
        self.num_rows = num_rows
        self.damping = damping
        self.factor = 2.0  # what a rejected step multiplies the damping by; doubles each time
        self.tolerances = tolerances
        self.report = report
        self.history: list[IterationRecord] = []
        self.gradient_measure = math.nan
        self._move_to(state)

    def _move_to(self, state: _State) -> None:
        """Take ``state`` as the current point and linearize there."""
        self.state = state
        self.hessian, self.gradient = self.assembly.build(state.whitened)
        self.diagonal = self.assembly.hessian_diagonal(self.hessian)
        self.scale = self.compiled.coordinate_scale(state.values)

    def until_stopped(self, max_iterations: int) -> tuple[Termination, str]:
        """Iterate until a stopping rule holds: the termination and its detail."""
        if self.assembly.size == 0 or not self.compiled.free.any():
            return Termination.PARAMETER_TOLERANCE, "(every parameter is fixed)"
        if self.state.cost == 0.0:
            return Termination.ZERO_COST, ""
        tolerance = self.tolerances.gradient
        for iteration in range(1, max_iterations + 1):
            self.gradient_measure = _gradient_measure(
                self.diagonal, self.gradient, self.state.residual_norm
            )
            if self.gradient_measure <= tolerance:
                detail = f"(scaled gradient {self.gradient_measure:.2e} <= {tolerance:g})"
                return Termination.GRADIENT_TOLERANCE, detail
            stop = self._iterate(iteration)
            if stop is not None:
                return stop
        return Termination.MAX_ITERATIONS, f"({max_iterations} reached)"

    def _iterate(self, iteration: int) -> tuple[Termination, str] | None:
        """One linear solve and the step it gives, taken or not; a termination, or None."""
        tick = time.perf_counter()
        equations = self.assembly.equations(
            self.hessian, self.gradient, self.damping, self.diagonal
        )
        step = self._solve(equations)
        if step is None:
            self._record_rejected(iteration, math.nan, tick)
            self._reject()
            if self.damping > MAX_DAMPING:
                return Termination.NO_DECREASE, "(the linear solver failed)"
            return None
        step = np.where(self.compiled.free, step, 0.0)
        step_norm = float(np.linalg.norm(step))
        stop = self._small_step(equations, step)
        if stop is not None:
            self._record_rejected(iteration, step_norm, tick)
            return stop
        curvature = self.assembly.model_curvature(self.state.whitened, step)
        predicted = -(float(self.gradient @ step) + 0.5 * curvature)
        candidate_values = self.compiled.plus(self.state.values, step)
        candidate_outputs, failure = _evaluate(self.problem, candidate_values, self.num_rows)
        if failure:
            self._record_rejected(iteration, step_norm, tick)
            return Termination.NON_FINITE, f"({failure} at iteration {iteration})"
        candidate_whitened, candidate_cost, candidate_norm = _whiten_all(
            self.problem, candidate_outputs
        )
        old_cost = self.state.cost
        actual = old_cost - candidate_cost
        ratio = actual / predicted if predicted > 0 else (math.inf if actual > 0 else -math.inf)
        accepted = actual > 0 and (predicted <= 0 or ratio > MIN_RATIO)
        record = IterationRecord(
            iteration,
            candidate_cost if accepted else old_cost,
            candidate_cost,
            self.damping,
            step_norm,
            self.gradient_measure,
            ratio,
            accepted,
            0.0,
        )
        if accepted:
            candidate = _State(
                candidate_values,
                candidate_outputs,
                candidate_whitened,
                candidate_cost,
                candidate_norm,
            )
            self._accept(candidate, ratio)
        else:
            self._reject()
        self._record(_with_seconds(record, time.perf_counter() - tick))
        return self._stopping_rule(accepted, actual, old_cost)

    def _solve(self, equations: NormalEquations) -> np.ndarray | None:
        """The linear solver's step, or None where it failed or gave a non-finite step."""
        size = self.assembly.size
        try:
            step = np.asarray(self.solver(equations), dtype=np.float64)
            if step.shape != (size,):
                raise ValueError(
                    f"linear_solver must return a step of shape ({size},); "
                    f"got {shape_text(step.shape)}"
                )
            solved = _all_finite(step)
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
            solved = False
        return step if solved else None

    def _small_step(self, equations: NormalEquations, step: np.ndarray):
        """MINPACK's test in the units of the residuals: |D step| <= tol (|D x| + tol)."""
        tolerance = self.tolerances.parameter
        root = np.sqrt(equations.diagonal)
        scaled_step = float(np.linalg.norm(root * step))
        scaled_x = float(np.linalg.norm(root * self.scale * self.compiled.free))
        if scaled_step <= tolerance * (scaled_x + tolerance):
            detail = (
                f"(scaled step {scaled_step:.2e} <= {tolerance:g} * ({scaled_x:.2e} + tolerance))"
            )
            return Termination.PARAMETER_TOLERANCE, detail
        return None

    def _accept(self, candidate: _State, ratio: float) -> None:
        """Move to ``candidate``; Nielsen's rule shrinks the damping by the gain ratio."""
        self._move_to(candidate)
        self.damping = max(
            MIN_DAMPING, self.damping * max(1.0 / 3.0, 1.0 - (2.0 * min(ratio, 1.0) - 1.0) ** 3)
        )
        self.factor = 2.0

    def _reject(self) -> None:
        self.damping, self.factor = self.damping * self.factor, self.factor * 2.0

    def _stopping_rule(self, accepted: bool, actual: float, old_cost: float):
        """The termination after a step (``actual``: its decrease of ``old_cost``), or None."""
        if accepted:
            if self.state.cost == 0.0:
                return Termination.ZERO_COST, ""
            tolerance = self.tolerances.function
            if actual <= tolerance * old_cost:
                return (
                    Termination.FUNCTION_TOLERANCE,
                    f"(relative decrease {actual / old_cost:.2e} <= {tolerance:g})",
                )
        elif self.damping > MAX_DAMPING:
            return (
                Termination.NO_DECREASE,
                f"(damping above {MAX_DAMPING:g}; check the Jacobians with check_jacobians)",
            )
        return None

    def _record_rejected(self, iteration: int, step_norm: float, tick: float) -> None:
        """History (and progress) for an iteration whose step was not tried or not taken."""
        self._record(
            IterationRecord(
                iteration,
                self.state.cost,
                math.nan,
                self.damping,
                step_norm,
                self.gradient_measure,
                math.nan,
                False,
                time.perf_counter() - tick,
            )
        )

    def _record(self, record: IterationRecord) -> None:
        self.history.append(record)
        if self.report:
            self.report(record)

    def result(self, termination, detail, *, initial_cost, start_time) -> LeastSquaresResult:
        state, compiled = self.state, self.compiled
        return LeastSquaresResult(
            values=MappingProxyType(dict(state.values)),
            success=termination.converged,
            termination=termination,
            reason=f"{termination.value} {detail}".strip(),
            initial_cost=initial_cost,
            final_cost=state.cost,
            num_iterations=len(self.history),
            history=tuple(self.history),
            residuals=MappingProxyType(
                {
                    group.name: out.residuals
                    for group, out in zip(self.problem.groups, state.outputs, strict=True)
                }
            ),
            num_residuals=compiled.num_residuals,
            num_free=int(compiled.free.sum()),
            seconds=time.perf_counter() - start_time,
            _final=(compiled, self.hessian, self.gradient, state.cost),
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
    labels, columns, unconstrained = _covariance_columns(compiled, _chosen(compiled, blocks))
    labels = tuple(labels)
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
            matrix, labels, None, dimension, math.nan, np.zeros((k, 0)), False, reason
        )
    rank = None
    null_space = np.zeros((k, 0))
    if dimension <= DENSE_COVARIANCE_LIMIT:
        inverse, rank, null, reason = _dense_pseudo_inverse(equations, free_columns, sub)
        null_space = np.zeros((k, dimension - rank))
        null_space[chosen_free] = null
    else:
        inverse = _sparse_inverse(equations, free_columns, sub)
        if inverse is None:
            return Covariance(
                matrix,
                labels,
                None,
                dimension,
                math.nan,
                null_space,
                False,
                "the Gauss-Newton Hessian is singular (gauge freedom?): fix blocks to remove it",
            )
        reason = "sparse factorization (rank not computed)"
    dof_rank = dimension if rank is None else rank
    if residual_variance == "estimate":
        dof = compiled.num_residuals - dof_rank
        if dof <= 0:
            return Covariance(
                matrix,
                labels,
                rank,
                dimension,
                math.nan,
                null_space,
                False,
                f"cannot estimate the residual variance with {compiled.num_residuals} residuals "
                f"and {dof_rank} parameters",
            )
        sigma2 = 2.0 * cost / dof
    elif isinstance(residual_variance, str):
        raise ValueError(
            f"residual_variance must be a float or 'estimate'; got {residual_variance!r}"
        )
    else:
        sigma2 = check_positive("residual_variance", residual_variance)
    matrix[np.ix_(chosen_free, chosen_free)] = sigma2 * inverse
    return Covariance(matrix, labels, rank, dimension, sigma2, null_space, True, reason)


def _covariance_columns(compiled: _Compiled, chosen):
    """Per chosen coordinate: its label, its column in the system (or -1), unconstrained blocks.

    A coordinate outside the system is fixed, or belongs to a block no residual
    depends on: that block's name goes into the third list.
    """
    problem = compiled.problem
    layout = {family.name: family for family in compiled.assembly.layout}
    labels, columns, unconstrained = [], [], []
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
    return labels, np.asarray(columns, dtype=np.int64), unconstrained


def _dense_pseudo_inverse(equations: NormalEquations, free_columns, sub):
    """The pseudo-inverse of the Hessian on the free columns, rows and columns ``sub``.

    Returns the inverse, its rank, the null space's rows ``sub`` and the reason
    text; computed in unit-diagonal coordinates, so that the rank does not
    depend on the units of the parameters.
    """
    dimension = len(free_columns)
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
    reason = (
        "full rank"
        if rank == dimension
        else (
            f"rank {rank} of {dimension}: {dimension - rank} gauge freedoms (directions of "
            "unchanged cost); the covariance is the pseudo-inverse in unit-diagonal coordinates"
        )
    )
    return inverse, rank, null[sub], reason


def _sparse_inverse(equations: NormalEquations, free_columns, sub) -> np.ndarray | None:
    """Rows and columns ``sub`` of the free Hessian's inverse by SuperLU; None if singular."""
    dimension = len(free_columns)
    h = equations.sparse(damped=False)[free_columns][:, free_columns].tocsc()
    try:
        factor = scipy.sparse.linalg.splu(h, permc_spec="MMD_AT_PLUS_A")
    except RuntimeError:
        return None
    unit = np.zeros((dimension, len(sub)))
    unit[sub, np.arange(len(sub))] = 1.0
    return factor.solve(unit)[sub]

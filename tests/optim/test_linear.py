"""The normal equations and their solvers: assembly against an explicit Jacobian, dense and
sparse solvers, and a Schur-complement solver written against the plug-in interface."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import scipy.linalg

from camgeo.optim import (
    NormalEquations,
    ParameterBlock,
    Problem,
    ResidualGroup,
    Termination,
    solve_dense,
    solve_least_squares,
    solve_sparse,
)
from camgeo.optim.lm import _Compiled, _evaluate, _whiten_all
from camgeo.testing import optim_problems


def equations_at_start(problem: Problem, damping: float = 1e-3) -> NormalEquations:
    outputs, failure = _evaluate(
        problem, dict(problem.values), [g.num_rows for g in problem.groups]
    )
    assert not failure
    compiled = _Compiled(problem, outputs)
    whitened, _, _ = _whiten_all(problem, outputs)
    hessian, gradient = compiled.assembly.build(whitened)
    return compiled.assembly.equations(hessian, gradient, damping)


def explicit(problem: Problem):
    """J (m, n_free) and r (m,) from SciPy's flat view of the problem (Euclidean blocks)."""
    flat = optim_problems.scipy_functions(problem)
    return flat.jac(flat.x0).toarray(), flat.fun(flat.x0)


def small_bundle(**kwargs):
    return optim_problems.bundle_adjustment_like(
        0, num_cameras=6, num_points=40, views_per_point=3, **kwargs
    )


@pytest.mark.parametrize("loss", [None, "cauchy"])
def test_normal_equations_match_the_explicit_jacobian(loss):
    problem = small_bundle(loss=loss, loss_scale=2.0).problem
    equations = equations_at_start(problem)
    free = equations.free
    hessian = equations.dense(damped=False)
    if loss is None:
        jacobian, residuals = explicit(problem)
        np.testing.assert_allclose(hessian[np.ix_(free, free)], jacobian.T @ jacobian, atol=1e-8)
        np.testing.assert_allclose(equations.gradient[free], jacobian.T @ residuals, atol=1e-8)
    # Fixed coordinates: zero rows and columns, zero gradient, a shift of 1.
    assert not hessian[~free].any() and not hessian[:, ~free].any()
    assert not equations.gradient[~free].any()
    np.testing.assert_array_equal(equations.shift[~free], 1.0)
    diagonal = np.clip(np.diag(hessian), 1e-6, None)
    np.testing.assert_allclose(equations.shift[free], 1e-3 * diagonal[free])


def test_normal_equations_dense_sparse_blocks_and_matvec_agree(rng):
    equations = equations_at_start(small_bundle().problem)
    dense = equations.dense()
    np.testing.assert_allclose(equations.sparse().toarray(), dense, atol=0)
    order, _ = equations.pattern.elimination_order()
    assert order is not None  # points (block-diagonal) go first
    assert equations.layout[int(np.argmax([f.size for f in equations.layout]))].name == "points"
    np.testing.assert_array_equal(order[: 40 * 3], np.arange(6 * 6, 6 * 6 + 40 * 3))
    np.testing.assert_allclose(equations.sparse(order=order).toarray(), dense[np.ix_(order, order)])
    vector = rng.normal(size=equations.size)
    np.testing.assert_allclose(
        equations.hessian_matvec(vector), equations.dense(damped=False) @ vector, atol=1e-9
    )
    blocks = equations.blocks
    assert set(blocks) == {("cameras", "cameras"), ("cameras", "points"), ("points", "points")}
    points = blocks[("points", "points")]
    np.testing.assert_array_equal(points.rows, points.cols)  # block diagonal
    assert points.values.shape == (40, 3, 3)
    parts = equations.split(equations.gradient)
    assert parts["cameras"].shape == (6, 6) and parts["points"].shape == (40, 3)
    np.testing.assert_array_equal(equations.join(parts), equations.gradient)


def test_solvers_give_the_same_step():
    for sample in (small_bundle(), optim_problems.calibration_like(0, num_views=5, noise_px=0.3)):
        equations = equations_at_start(sample.problem)
        expected = np.linalg.solve(equations.dense(), -equations.gradient)
        np.testing.assert_allclose(solve_dense(equations), expected, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(solve_sparse(equations), expected, rtol=1e-9, atol=1e-12)


def schur_solver(equations: NormalEquations) -> np.ndarray:
    """Eliminate the points (block-diagonal) and solve the reduced camera system densely.

    Written only against the public interface: the blocks by family pair, the
    layout, the gradient and the shift.
    """
    blocks = equations.blocks
    cameras, points = equations.family("cameras"), equations.family("points")
    gradient = equations.split(equations.gradient)
    shift = equations.split(equations.shift)
    c = np.zeros((points.num_blocks, 3, 3))
    pp = blocks[("points", "points")]
    c[pp.rows] = pp.values
    c[:, np.arange(3), np.arange(3)] += shift["points"]
    c_inv = np.linalg.inv(c)
    size = cameras.size
    reduced = np.zeros((size, size))
    cc = blocks[("cameras", "cameras")]
    for row, col, value in zip(cc.rows, cc.cols, cc.values, strict=True):
        reduced[row * 6 : row * 6 + 6, col * 6 : col * 6 + 6] += value
    reduced[np.diag_indices(size)] += shift["cameras"].reshape(-1)
    cp = blocks[("cameras", "points")]
    e = np.zeros((size, points.size))  # dense E, fine at test size
    for row, col, value in zip(cp.rows, cp.cols, cp.values, strict=True):
        e[row * 6 : row * 6 + 6, col * 3 : col * 3 + 3] = value
    c_inv_dense = scipy.linalg.block_diag(*c_inv)
    reduced -= e @ c_inv_dense @ e.T
    rhs = -gradient["cameras"].reshape(-1) + e @ c_inv_dense @ gradient["points"].reshape(-1)
    step_cameras = np.linalg.solve(reduced, rhs)
    step_points = c_inv_dense @ (-gradient["points"].reshape(-1) - e.T @ step_cameras)
    return equations.join({"cameras": step_cameras, "points": step_points})


def test_a_schur_complement_solver_plugs_in():
    sample = small_bundle(noise_px=0.5)
    equations = equations_at_start(sample.problem)
    np.testing.assert_allclose(
        schur_solver(equations), solve_dense(equations), rtol=1e-8, atol=1e-12
    )
    with_schur = solve_least_squares(sample.problem, linear_solver=schur_solver)
    with_dense = solve_least_squares(sample.problem, linear_solver="dense")
    assert with_schur.success, with_schur.reason
    assert with_schur.final_cost == pytest.approx(with_dense.final_cost, rel=1e-10)


def test_a_failing_linear_solver_rejects_the_step_and_raises_the_damping():
    sample = optim_problems.curve_fit(0, noise=0.01)
    calls = []

    def flaky(equations):
        calls.append(equations.damping)
        if len(calls) <= 2:
            raise np.linalg.LinAlgError("not positive definite")
        return solve_dense(equations)

    result = solve_least_squares(sample.problem, linear_solver=flaky)
    assert result.success, result.reason
    assert calls[1] == 2 * calls[0] and calls[2] == 4 * calls[1]
    assert not result.history[0].accepted and not result.history[1].accepted

    def broken(equations):
        raise np.linalg.LinAlgError("never")

    failed = solve_least_squares(sample.problem, linear_solver=broken, max_iterations=200)
    assert not failed.success and failed.termination is Termination.NO_DECREASE
    assert "linear solver failed" in failed.reason
    assert failed.final_cost == failed.initial_cost


def test_a_linear_solver_returning_the_wrong_shape_raises():
    sample = optim_problems.curve_fit(0)
    with pytest.raises(ValueError, match=r"linear_solver must return a step of shape \(3,\)"):
        solve_least_squares(sample.problem, linear_solver=lambda equations: np.zeros(2))


def test_a_family_named_twice_in_one_group_assembles_correctly():
    """Relative residuals x[j] - x[i] - d (a pose graph on a line) couple blocks of one family."""
    i = np.array([0, 1, 2, 0, 3])
    j = np.array([1, 2, 3, 2, 3])  # the last row reads block 3 twice
    d = np.array([[1.0], [1.0], [1.0], [2.0], [0.0]])

    def relative(x, y):
        ones = np.ones((5, 1, 1))
        return y[j] - x[i] - d, [-ones, ones]

    anchor = ResidualGroup(
        "anchor", lambda x: (x[:1] - 0.0, [np.ones((1, 1, 1))]), ["x"], indices=[0]
    )
    problem = Problem(
        [ParameterBlock("x", np.array([[0.3], [0.5], [2.5], [2.0]]))],
        [ResidualGroup("relative", relative, ["x", "x"], indices=[i, j]), anchor],
    )
    jacobian, residuals = explicit(problem)
    equations = equations_at_start(problem)
    np.testing.assert_allclose(equations.dense(damped=False), jacobian.T @ jacobian, atol=1e-12)
    np.testing.assert_allclose(equations.gradient, jacobian.T @ residuals, atol=1e-12)
    result = solve_least_squares(problem, linear_solver="sparse")
    np.testing.assert_allclose(result.values["x"][:, 0], [0, 1, 2, 3], atol=1e-9)


@pytest.mark.parametrize("poses", ["rvec", "se3"])
def test_compiled_assembly_matches_the_numpy_reference(poses):
    """Groups of COMPILED_ROWS rows and more take the C++ reductions; NumPy is the reference."""
    from camgeo import _compiled
    from camgeo.optim import assembly

    problem = optim_problems.bundle_adjustment_like(
        3, num_cameras=12, num_points=400, views_per_point=4, poses=poses, loss="cauchy"
    ).problem
    assert problem.groups[0].num_rows >= assembly.COMPILED_ROWS
    compiled = equations_at_start(problem)
    with _compiled.references():
        reference = equations_at_start(problem)
    np.testing.assert_allclose(
        compiled.dense(),
        reference.dense(),
        rtol=1e-12,
        atol=1e-12 * np.abs(reference.dense()).max(),
    )
    np.testing.assert_allclose(
        compiled.gradient,
        reference.gradient,
        rtol=1e-12,
        atol=1e-12 * np.abs(reference.gradient).max(),
    )
    # The model curvature |J step|^2, through the C++ step products and through NumPy.
    outputs, _ = _evaluate(problem, dict(problem.values), [g.num_rows for g in problem.groups])
    whitened, _, _ = _whiten_all(problem, outputs)
    step = np.random.default_rng(0).standard_normal(compiled.size)
    curvatures = []
    for use_references in (False, True):
        with _compiled.references() if use_references else contextlib.nullcontext():
            curvatures.append(_Compiled(problem, outputs).assembly.model_curvature(whitened, step))
    assert curvatures[0] == pytest.approx(curvatures[1], rel=1e-12)

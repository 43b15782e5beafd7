"""The Schur-complement solver: the same step as the dense solver on the same NormalEquations."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.optim import LINEAR_SOLVERS, ParameterBlock, Problem, ResidualGroup, schur, solve_dense
from camgeo.optim.linear import solve_sparse
from camgeo.reconstruction.bundle import bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene


def _captured(scene, **options):
    """The NormalEquations of the first iterations of a bundle adjustment."""
    captured = []

    def recorder(equations):
        captured.append(equations)
        return solve_dense(equations)

    bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, linear_solver=recorder,
        max_iterations=3, **options,
    )  # fmt: skip
    return captured


@pytest.fixture(scope="module")
def equations():
    scene = make_bundle_scene(
        4, num_cameras=5, num_points=60, distortion=(0.0, 0.0, 0.0, 0.0), intrinsics_noise=0.01
    )
    # Intrinsics per camera (a second rest family coupled with the points), a fixed
    # camera and fixed points (zero rows with a shift of 1).
    return _captured(
        scene,
        refine_intrinsics=("f", "k1"),
        intrinsics_groups="per_camera",
        fixed_cameras=[0],
        fixed_points=[2, 3],
    )


def test_schur_step_equals_the_dense_step(equations):
    for eq in equations:
        dense = solve_dense(eq)
        step = schur.solve_schur(eq)
        np.testing.assert_allclose(step, dense, rtol=1e-9, atol=1e-9 * np.abs(dense).max())


def test_schur_is_registered():
    assert "schur" in LINEAR_SOLVERS
    scene = make_bundle_scene(1, num_cameras=4, num_points=40)
    (eq, *_) = _captured(scene)
    np.testing.assert_allclose(LINEAR_SOLVERS["schur"](eq), solve_dense(eq), rtol=1e-9, atol=1e-12)


def test_schur_iterative_step_equals_the_dense_step(equations, monkeypatch):
    monkeypatch.setattr(schur, "SCHUR_DENSE_LIMIT", 0)
    for eq in equations:
        dense = solve_dense(eq)
        step = schur.solve_schur(eq)
        np.testing.assert_allclose(step, dense, rtol=1e-6, atol=1e-7 * np.abs(dense).max())


def test_schur_eliminates_a_named_family(equations):
    eq = equations[0]
    by_name = schur.make_schur_solver("points_world")(eq)
    np.testing.assert_allclose(by_name, solve_dense(eq), rtol=1e-9, atol=1e-12)
    s_matrix, rhs, rest, _ = schur.schur_complement(eq, "points_world")
    assert s_matrix.shape == (len(rest), len(rest)) == (5 * 6 + 5 * 2,) * 2
    np.testing.assert_allclose(s_matrix, s_matrix.T, atol=1e-9 * np.abs(s_matrix).max())


def test_schur_without_a_block_diagonal_family_falls_back():
    t = np.linspace(0.0, 1.0, 20)

    def line(coeffs):
        return coeffs[0] * t + coeffs[1] - 2.0 * t, [np.stack([t, np.ones_like(t)], axis=-1)]

    problem = Problem(
        [ParameterBlock("coeffs", [0.0, 0.0])], [ResidualGroup("l", line, ["coeffs"])]
    )
    captured = []

    def recorder(eq):
        captured.append(eq)
        return schur.solve_schur(eq)

    from camgeo.optim import solve_least_squares

    result = solve_least_squares(problem, linear_solver=recorder)
    assert result.success
    np.testing.assert_allclose(result.values["coeffs"], [2.0, 0.0], atol=1e-9)
    with pytest.raises(ValueError, match="block-diagonal"):
        schur.schur_complement(captured[0])
    np.testing.assert_allclose(schur.solve_schur(captured[0]), solve_sparse(captured[0]))


def test_schur_raises_linalg_error_on_a_singular_point_block(equations):
    eq = equations[0]
    eq_bad = type(eq)(
        eq.pattern, eq._values, eq.gradient, np.zeros_like(eq.shift), 0.0, eq.diagonal
    )
    # Undamped, the fixed points' blocks are zero: not positive definite.
    with pytest.raises(np.linalg.LinAlgError):
        schur.solve_schur(eq_bad)


def test_schur_complement_equals_the_dense_elimination(equations):
    """The C++ kernels (pair products, point inversions, gathered rows) against dense algebra."""
    for eq in equations:
        s_matrix, rhs, rest, _ = schur.schur_complement(eq, "points_world")
        dense = eq.dense()
        b = -eq.gradient
        points = np.setdiff1d(np.arange(eq.size), rest)
        h_rr = dense[np.ix_(rest, rest)]
        h_re = dense[np.ix_(rest, points)]
        h_ee = dense[np.ix_(points, points)]
        expected = h_rr - h_re @ np.linalg.solve(h_ee, h_re.T)
        expected_rhs = b[rest] - h_re @ np.linalg.solve(h_ee, b[points])
        scale = np.abs(expected).max()
        np.testing.assert_allclose(s_matrix, expected, rtol=1e-9, atol=1e-10 * scale)
        np.testing.assert_allclose(
            rhs, expected_rhs, rtol=1e-9, atol=1e-10 * np.abs(expected_rhs).max()
        )


@pytest.fixture(scope="module")
def larger_equations():
    # Enough products (~1.3 million) for the pair products to split across two threads.
    scene = make_bundle_scene(5, num_cameras=12, num_points=1200)
    return _captured(scene)[0]


def test_schur_does_not_depend_on_the_thread_count(larger_equations):
    """1 thread and 2 threads: the same bits (each block of S summed by one thread in order)."""
    import camgeo

    previous = camgeo.get_num_threads()
    results = []
    try:
        for count in (1, 2):
            camgeo.set_num_threads(count)
            s_matrix, rhs, _, _ = schur.schur_complement(larger_equations, "points_world")
            results.append((s_matrix, rhs, schur.solve_schur(larger_equations)))
    finally:
        camgeo.set_num_threads(previous)
    for one, two in zip(*results, strict=True):
        np.testing.assert_array_equal(one, two)


def test_schur_iterative_does_not_depend_on_the_thread_count(larger_equations, monkeypatch):
    import camgeo

    monkeypatch.setattr(schur, "SCHUR_DENSE_LIMIT", 0)
    previous = camgeo.get_num_threads()
    steps = []
    try:
        for count in (1, 2):
            camgeo.set_num_threads(count)
            steps.append(schur.solve_schur(larger_equations))
    finally:
        camgeo.set_num_threads(previous)
    np.testing.assert_array_equal(steps[0], steps[1])

"""Problems: blocks, groups, evaluation, and the errors for broken contracts."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.lie import Pose
from camgeo.optim import (
    Euclidean,
    ParameterBlock,
    Problem,
    ResidualGroup,
    SE3Manifold,
    SO3Manifold,
    solve_least_squares,
)


def linear(x):
    """Two residuals per row of a 2-block family: r = x[idx] - target."""
    return x[INDEX] - TARGET, [np.broadcast_to(np.eye(2), (len(INDEX), 2, 2))]


INDEX = np.array([0, 1, 1, 2])
TARGET = np.arange(8.0).reshape(4, 2)


def make(**group):
    return Problem(
        [ParameterBlock("x", np.zeros((3, 2)))],
        [ResidualGroup("g", linear, ["x"], indices={"x": INDEX}, **group)],
    )


def test_problem_evaluate_cost_and_residuals():
    evaluation = make().evaluate()
    assert evaluation.cost == pytest.approx(0.5 * np.sum(TARGET**2))
    np.testing.assert_array_equal(evaluation.residuals["g"], -TARGET)
    assert evaluation.group_costs == {"g": evaluation.cost}
    moved = make().evaluate({"x": np.array([[0.0, 1.0], [3.0, 4.0], [6.0, 7.0]])})
    assert moved.cost == pytest.approx(0.5 * (1 + 1 + 1 + 1))


def test_problem_solves_a_family_with_shared_rows():
    result = solve_least_squares(make())
    np.testing.assert_allclose(result.values["x"], [[0, 1], [3, 4], [6, 7]], atol=1e-12)


def test_problem_with_values_keeps_fixed_masks():
    problem = Problem(
        [ParameterBlock("x", np.zeros((3, 2)), fixed=np.array([[True], [False], [False]]))],
        [ResidualGroup("g", linear, ["x"], indices=[INDEX])],
    )
    moved = problem.with_values({"x": np.ones((3, 2))})
    assert moved.blocks["x"].fixed[0].all() and not moved.blocks["x"].fixed[1:].any()
    np.testing.assert_array_equal(moved.blocks["x"].value, np.ones((3, 2)))
    with pytest.raises(ValueError, match="unknown blocks"):
        problem.with_values({"y": 1.0})
    with pytest.raises(ValueError, match="3 blocks"):
        problem.with_values({"x": np.ones((2, 2))})


def test_parameter_block_copies_its_value_and_accepts_torch():
    torch = pytest.importorskip("torch")
    value = np.array([1.0, 2.0])
    block = ParameterBlock("a", value)
    value[0] = 5.0
    assert block.value[0] == 1.0 and not block.value.flags.writeable
    from_torch = ParameterBlock("b", torch.tensor([[1.0, 2.0]], dtype=torch.float32))
    assert isinstance(from_torch.value, np.ndarray) and from_torch.value.dtype == np.float64


def test_parameter_block_manifolds_and_repr():
    assert isinstance(ParameterBlock("p", Pose.identity()).manifold, SE3Manifold)
    assert ParameterBlock("p", Pose.identity((4,))).num_blocks == 4
    rotations = ParameterBlock("r", np.broadcast_to(np.eye(3), (2, 3, 3)), manifold=SO3Manifold())
    assert (rotations.num_blocks, rotations.tangent_dim) == (2, 3)
    assert "2 blocks of dim 3" in repr(rotations)
    assert "fixed" in repr(ParameterBlock("c", [1.0], fixed=True))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"value": np.zeros((2, 2, 2))}, ValueError, r"x must have shape \(d,\) or \(n, d\)"),
        ({"value": np.zeros((0, 2))}, ValueError, "x must have shape"),
        ({"value": [np.nan, 1.0]}, ValueError, "x must be finite"),
        ({"value": "abc"}, TypeError, "x must be a real-valued array"),
        ({"value": np.zeros(3), "manifold": SO3Manifold()}, ValueError, r"\(\.\.\., 3, 3\)"),
        ({"value": 2 * np.eye(3), "manifold": SO3Manifold()}, ValueError, "x"),
        ({"value": np.zeros(3), "manifold": "se3"}, TypeError, "manifold must be a Manifold"),
        ({"value": np.zeros((4, 3)), "fixed": np.ones(4, bool)}, ValueError, r"\(n, 1\)"),
        ({"value": np.zeros(3), "fixed": [1, 0, 0]}, TypeError, "boolean mask"),
        ({"value": np.zeros(3), "fixed": np.ones((1, 3), bool)}, ValueError, "fixed must have"),
    ],
)
def test_parameter_block_rejects_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        ParameterBlock("x", **kwargs)


def test_pose_block_rejects_a_matrix():
    from camgeo.optim import SE3Manifold

    with pytest.raises(TypeError, match="x must be a Pose"):
        ParameterBlock("x", np.eye(4), manifold=SE3Manifold())
    assert isinstance(ParameterBlock("y", np.zeros(2), manifold=Euclidean()).manifold, Euclidean)


def test_problem_rejects_broken_structure():
    block = ParameterBlock("x", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="blocks must hold at least one"):
        Problem([], [ResidualGroup("g", linear, ["x"])])
    with pytest.raises(ValueError, match="groups must hold at least one"):
        Problem([block], [])
    with pytest.raises(ValueError, match="unique names; got 'x' twice"):
        Problem([block, block], [ResidualGroup("g", linear, ["x"], indices=[INDEX])])
    with pytest.raises(ValueError, match="unknown block 'y'; the blocks are \\['x'\\]"):
        Problem([block], [ResidualGroup("g", linear, ["y"])])
    with pytest.raises(ValueError, match="must give indices for block 'x', which holds 3"):
        Problem([block], [ResidualGroup("g", linear, ["x"])])
    with pytest.raises(ValueError, match=r"must be in \[0, 3\); got 3"):
        Problem([block], [ResidualGroup("g", linear, ["x"], indices=[np.array([0, 3])])])
    with pytest.raises(ValueError, match=r"must be in \[0, 3\); got -1"):
        Problem([block], [ResidualGroup("g", linear, ["x"], indices=[-1])])
    with pytest.raises(ValueError, match="groups must have unique names"):
        group = ResidualGroup("g", linear, ["x"], indices=[INDEX])
        Problem([block], [group, group])
    with pytest.raises(TypeError, match="ParameterBlocks"):
        Problem([np.zeros(2)], [ResidualGroup("g", linear, ["x"])])


def test_residual_group_rejects_bad_arguments():
    with pytest.raises(TypeError, match="must be callable"):
        ResidualGroup("g", 3, ["x"])
    with pytest.raises(TypeError, match="non-empty sequence of block names"):
        ResidualGroup("g", linear, "x")
    with pytest.raises(TypeError, match="non-empty string"):
        ResidualGroup("", linear, ["x"])
    with pytest.raises(ValueError, match="one entry per block"):
        ResidualGroup("g", linear, ["x"], indices=[INDEX, INDEX])
    with pytest.raises(ValueError, match="name blocks it does not use"):
        ResidualGroup("g", linear, ["x"], indices={"z": INDEX})
    with pytest.raises(TypeError, match="must be integers"):
        ResidualGroup("g", linear, ["x"], indices=[INDEX.astype(float)])
    with pytest.raises(ValueError, match="same length M"):
        ResidualGroup("g", linear, ["x", "x"], indices=[INDEX, INDEX[:2]])
    with pytest.raises(TypeError, match="sequence .* when a block is named twice"):
        ResidualGroup("g", linear, ["x", "x"], indices={"x": INDEX})
    with pytest.raises(ValueError, match="loss must be one of"):
        ResidualGroup("g", linear, ["x"], loss="l2")
    with pytest.raises(ValueError, match="loss_scale must be None"):
        from camgeo.optim import HuberLoss

        ResidualGroup("g", linear, ["x"], loss=HuberLoss(2.0), loss_scale=3.0)
    with pytest.raises(ValueError, match="scale must be > 0"):
        ResidualGroup("g", linear, ["x"], loss="huber", loss_scale=0.0)
    with pytest.raises(ValueError, match="finite and >= 0"):
        ResidualGroup("g", linear, ["x"], weights=[1.0, -1.0])
    with pytest.raises(ValueError, match="weights of residual group 'g' has M=2"):
        Problem(
            [ParameterBlock("x", np.zeros((3, 2)))],
            [ResidualGroup("g", linear, ["x"], indices=[INDEX], weights=[1.0, 2.0])],
        )


def returning(residuals, jacobians=None):
    """A group function returning fixed outputs (a bare array when jacobians is None)."""

    def function(x):
        return residuals if jacobians is None else (residuals, jacobians)

    return function


@pytest.mark.parametrize(
    ("function", "match"),
    [
        (returning(np.zeros((4, 2))), r"must return \(residuals, jacobians\)"),
        (
            returning(np.zeros((3, 2)), [np.zeros((3, 2, 2))]),
            r"residuals with shape \(4, r\); got \(3, 2\)",
        ),
        (returning(np.zeros((4, 2, 1)), [np.zeros((4, 2, 2))]), r"residuals with shape \(4, r\)"),
        (returning(np.zeros((4, 0)), [np.zeros((4, 0, 2))]), "at least one residual"),
        (
            returning(np.zeros((4, 2)), [np.zeros((4, 2, 3))]),
            r"jacobians\[0\] \(block 'x'\) with shape \(4, 2, 2\); got \(4, 2, 3\)",
        ),
        (returning(np.zeros((4, 2)), [np.zeros((4, 2, 2))] * 2), "sequence of 1 Jacobians"),
        (returning(np.zeros((4, 2)), np.zeros((4, 2, 2))), "sequence of 1 Jacobians"),
        (
            returning(np.zeros(4), [np.zeros((4, 3))]),
            r"jacobians\[0\] \(block 'x'\) with shape \(4, 2\)",
        ),
    ],
)
def test_solve_least_squares_rejects_wrong_group_outputs(function, match):
    problem = Problem(
        [ParameterBlock("x", np.zeros((3, 2)))],
        [ResidualGroup("g", function, ["x"], indices=[INDEX])],
    )
    with pytest.raises((ValueError, TypeError), match=match):
        solve_least_squares(problem)
    with pytest.raises((ValueError, TypeError), match="'g'"):
        problem.evaluate()


def test_solve_least_squares_rejects_weights_of_the_wrong_width():
    problem = Problem(
        [ParameterBlock("x", np.zeros((3, 2)))],
        [ResidualGroup("g", linear, ["x"], indices=[INDEX], weights=np.ones((4, 3)))],
    )
    with pytest.raises(ValueError, match=r"weights of residual group 'g' must have shape \(4, 2\)"):
        solve_least_squares(problem)


def test_one_dimensional_residuals_and_none_jacobians():
    t = np.linspace(0, 1, 7)

    def line(a, unused):
        return a[0] * t - 3 * t, [t[:, None], None]

    problem = Problem(
        [ParameterBlock("a", [0.0]), ParameterBlock("unused", [1.0, 2.0])],
        [ResidualGroup("line", line, ["a", "unused"])],
    )
    result = solve_least_squares(problem)
    np.testing.assert_allclose(result.values["a"], [3.0], rtol=1e-12)
    assert result.residuals["line"].shape == (7, 1)
    np.testing.assert_array_equal(result.values["unused"], [1.0, 2.0])

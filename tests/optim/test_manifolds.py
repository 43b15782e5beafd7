"""Manifolds: the update each one applies, which side, and bit-identical selection."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from camgeo.lie import Pose, so3
from camgeo.optim import Euclidean, ParameterBlock, SE3Manifold, SO3Manifold
from camgeo.testing import random_pose, random_rotation


def test_euclidean_plus_and_select():
    manifold = Euclidean()
    value, n, single = manifold.prepare("x", [[1.0, 2.0], [3.0, 4.0]])
    assert (n, single) == (2, False) and manifold.tangent_dim(value) == 2
    moved = manifold.plus(value, np.ones((2, 2)))
    np.testing.assert_array_equal(moved, [[2, 3], [4, 5]])
    kept = manifold.select(np.array([True, False]), value, moved)
    np.testing.assert_array_equal(kept, [[1, 2], [4, 5]])
    np.testing.assert_array_equal(manifold.coordinate_scale(-value), value)


@pytest.mark.parametrize("side", ["left", "right"])
def test_so3_plus_applies_the_documented_side(side, rng):
    manifold = SO3Manifold(side)
    rotations = random_rotation(rng, (3,))
    value, n, _ = manifold.prepare("r", rotations)
    delta = rng.normal(size=(3, 3)) * 0.1
    moved = manifold.plus(value, delta)
    step = so3.exp(delta)
    expected = step @ rotations if side == "left" else rotations @ step
    np.testing.assert_allclose(moved, expected, atol=1e-15)
    assert manifold.tangent_dim(value) == 3 and n == 3
    assert repr(manifold) == f"SO3Manifold(side={side!r})"


@pytest.mark.parametrize("side", ["left", "right"])
def test_se3_plus_applies_the_documented_side_and_keeps_frames(side, rng):
    manifold = SE3Manifold(side)
    poses = random_pose(rng, (4,), frames=("cam", "world"))
    value, n, single = manifold.prepare("T", poses)
    assert (n, single) == (4, False)
    delta = rng.normal(size=(4, 6)) * 0.1
    moved = manifold.plus(value, delta)
    step = Pose.exp(delta)
    expected = step @ poses.with_frames(None) if side == "left" else poses.with_frames(None) @ step
    assert moved.frames == ("cam", "world")
    np.testing.assert_allclose(moved.matrix(), expected.matrix(), atol=1e-14)
    kept = manifold.select(np.array([True, False, True, False]), value, moved)
    assert np.asarray(kept.rotation[0]).tobytes() == np.asarray(value.rotation[0]).tobytes()
    np.testing.assert_array_equal(kept.translation[1], moved.translation[1])
    scale = manifold.coordinate_scale(value)
    np.testing.assert_allclose(scale[:, 0], np.linalg.norm(poses.translation, axis=-1))
    np.testing.assert_array_equal(scale[:, 3:], 1.0)


def test_single_blocks_and_inferred_manifolds():
    block = ParameterBlock("T", Pose.identity())
    assert isinstance(block.manifold, SE3Manifold) and block.single and block.tangent_dim == 6
    moved = block.manifold.plus(block.value, np.zeros((1, 6)))
    assert moved.shape == ()
    rotation = ParameterBlock("R", np.eye(3), manifold=SO3Manifold())
    assert rotation.single and rotation.manifold.plus(rotation.value, np.zeros((1, 3))).shape == (
        3,
        3,
    )
    with pytest.raises(ValueError, match="side must be one of 'left', 'right'"):
        SE3Manifold("middle")
    with pytest.raises(ValueError, match=r"shape \(\) or \(n,\)"):
        ParameterBlock("T", Pose.identity((2, 2)))


@pytest.mark.parametrize(
    ("module", "old", "new"),
    [
        ("camgeo.optim", "SO3", "SO3Manifold"),
        ("camgeo.optim", "SE3", "SE3Manifold"),
        ("camgeo.optim.manifolds", "SO3", "SO3Manifold"),
        ("camgeo.optim.manifolds", "SE3", "SE3Manifold"),
    ],
)
def test_old_manifold_names_warn_and_alias_the_new(module, old, new):
    namespace = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=new):
        alias = getattr(namespace, old)
    assert alias is getattr(namespace, new)
    assert old not in namespace.__all__


def test_unknown_optim_attribute_still_raises():
    manifolds = importlib.import_module("camgeo.optim.manifolds")
    with pytest.raises(AttributeError, match="SO4"):
        manifolds.SO4  # noqa: B018

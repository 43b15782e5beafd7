"""How a parameter block is updated by a step: Euclidean vectors, rotations, poses.

A manifold gives the value the residual functions receive, the dimension of the step
(the tangent dimension) and how a step moves a value (``plus``). Jacobians are taken
with respect to that step at ``delta = 0``: ``J = d residual(plus(value, delta)) / d delta``.
:class:`Euclidean` adds the step; :class:`SO3Manifold` and :class:`SE3Manifold` update
rotations and poses multiplicatively through ``camgeo.lie``, on the left by default (the
step in the frame the pose maps to). ``SO3`` and ``SE3`` are deprecated aliases.

See docs/optim.md, "Manifolds: how a block moves".
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from camgeo._backend import numpy_xp
from camgeo._validation import as_float_arrays, check_choice, shape_error, shape_text
from camgeo.lie import Pose, so3

__all__ = ["Manifold", "Euclidean", "SO3Manifold", "SE3Manifold"]


class Manifold:
    """The interface of a block's update rule (see docs/optim.md, "Manifolds: how a block moves").

    A subclass implements:

    - ``prepare(name, value) -> (value, num_blocks, single)``: validate and
      convert the user's value (float64 NumPy, or a NumPy ``Pose``);
      ``single`` is True for one block given without a block axis.
    - ``tangent_dim(value) -> int``: the dimension of one block's step.
    - ``plus(value, delta) -> value``: the value moved by ``delta``, shape
      ``(num_blocks, tangent_dim)``.
    - ``select(keep, old, new) -> value``: ``old`` where ``keep`` (num_blocks,)
      is True, else ``new`` (so that fixed blocks stay bit-identical).
    - ``flat(value) -> ndarray (num_blocks, k)``: the numbers of the value.
    - ``coordinate_scale(value) -> ndarray (num_blocks, tangent_dim)``: the
      size of the value along each tangent coordinate, which the parameter
      tolerance compares steps with (``|x|`` for vectors, 1 radian for
      rotations, ``|t|`` for the translation part of a pose).
    """

    def prepare(self, name: str, value: Any):
        raise NotImplementedError

    def tangent_dim(self, value: Any) -> int:
        raise NotImplementedError

    def plus(self, value: Any, delta: np.ndarray):
        raise NotImplementedError

    def select(self, keep: np.ndarray, old: Any, new: Any):
        raise NotImplementedError

    def flat(self, value: Any) -> np.ndarray:
        raise NotImplementedError

    def coordinate_scale(self, value: Any) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Euclidean(Manifold):
    """Plain vectors: one block (d,) or n blocks (n, d); ``plus`` adds the step."""

    def prepare(self, name: str, value: Any):
        _, (array,), _ = as_float_arrays({name: (value, None)}, xp=numpy_xp)
        array = np.array(array, dtype=np.float64)  # a private copy: users cannot alter it
        if array.ndim not in (1, 2) or array.shape[-1] == 0 or array.shape[0] == 0:
            raise shape_error(name, "(d,) or (n, d)", array)
        array.flags.writeable = False
        if array.ndim == 1:
            return array, 1, True
        return array, array.shape[0], False

    def tangent_dim(self, value: np.ndarray) -> int:
        return value.shape[-1]

    def plus(self, value: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return value + delta.reshape(value.shape)

    def select(self, keep: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
        keep = keep.reshape((-1, 1) if old.ndim == 2 else (1,))
        return np.where(keep, old, new)

    def flat(self, value: np.ndarray) -> np.ndarray:
        return value.reshape(-1, value.shape[-1])

    def coordinate_scale(self, value: np.ndarray) -> np.ndarray:
        return np.abs(value.reshape(-1, value.shape[-1]))


def _check_side(side: str) -> str:
    return check_choice("side", side, ("left", "right"))


class SO3Manifold(Manifold):
    """Rotation matrices, one (3, 3) or n (n, 3, 3), updated by ``so3.exp`` of a 3-vector.

    Parameters
    ----------
    side : {"left", "right"}
        ``"left"``: ``R <- so3.exp(delta) @ R`` (the step rotates about axes
        of the frame the rotation maps *to*); ``"right"``:
        ``R <- R @ so3.exp(delta)`` (axes of the frame it maps *from*).
    """

    tangent = 3

    def __init__(self, side: str = "left"):
        self.side = _check_side(side)

    def __repr__(self) -> str:
        return f"SO3Manifold(side={self.side!r})"

    def prepare(self, name: str, value: Any):
        _, (array,), _ = as_float_arrays({name: (value, "(..., 3, 3)")}, xp=numpy_xp)
        if array.ndim not in (2, 3) or array.shape[0] == 0:
            raise shape_error(name, "(3, 3) or (n, 3, 3)", array)
        so3.check_rotation_matrix(name, array)
        array = np.array(array, dtype=np.float64)
        array.flags.writeable = False
        if array.ndim == 2:
            return array, 1, True
        return array, array.shape[0], False

    def tangent_dim(self, value: np.ndarray) -> int:
        return 3

    def plus(self, value: np.ndarray, delta: np.ndarray) -> np.ndarray:
        step = so3.exp(delta.reshape(value.shape[:-2] + (3,)))
        return step @ value if self.side == "left" else value @ step

    def select(self, keep: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
        keep = keep.reshape((-1, 1, 1) if old.ndim == 3 else (1, 1))
        return np.where(keep, old, new)

    def flat(self, value: np.ndarray) -> np.ndarray:
        return value.reshape(-1, 9)

    def coordinate_scale(self, value: np.ndarray) -> np.ndarray:
        return np.ones((self.flat(value).shape[0], 3))


class SE3Manifold(Manifold):
    """Rigid motions as ``Pose`` (shape () or (n,)), updated by ``Pose.exp`` of a twist.

    Parameters
    ----------
    side : {"left", "right"}
        ``"left"``: ``T <- Pose.exp(delta) @ T``; ``"right"``:
        ``T <- T @ Pose.exp(delta)``. ``delta = (v, omega)``, translation part
        first, as ``Pose.exp`` takes it. The pose keeps its frame names.
    """

    def __init__(self, side: str = "left"):
        self.side = _check_side(side)

    def __repr__(self) -> str:
        return f"SE3Manifold(side={self.side!r})"

    def prepare(self, name: str, value: Any):
        if not isinstance(value, Pose):
            raise TypeError(
                f"{name} must be a Pose for an SE3Manifold block; got {type(value).__name__}"
            )
        if len(value.shape) > 1 or value.shape == (0,):
            raise ValueError(
                f"{name} must be a Pose of shape () or (n,); got shape {shape_text(value.shape)}"
            )
        _, (rotation, translation), _ = as_float_arrays(
            {
                f"{name}.rotation": (value.rotation, None),
                f"{name}.translation": (value.translation, None),
            },
            xp=numpy_xp,
        )
        rotation = np.array(rotation, dtype=np.float64)
        translation = np.array(translation, dtype=np.float64)
        rotation.flags.writeable = False
        translation.flags.writeable = False
        pose = Pose(rotation, translation, frames=value.frames, assume_valid=True)
        if not value.shape:
            return pose, 1, True
        return pose, value.shape[0], False

    def tangent_dim(self, value: Pose) -> int:
        return 6

    def plus(self, value: Pose, delta: np.ndarray) -> Pose:
        step = Pose.exp(delta.reshape(value.shape + (6,)))
        moved = step @ value if self.side == "left" else value @ step
        return moved.with_frames(value.frames)

    def select(self, keep: np.ndarray, old: Pose, new: Pose) -> Pose:
        shape = old.shape
        keep_r = keep.reshape(shape + (1, 1)) if shape else keep.reshape(1, 1)
        keep_t = keep.reshape(shape + (1,)) if shape else keep.reshape(1)
        return Pose(
            np.where(keep_r, old.rotation, new.rotation),
            np.where(keep_t, old.translation, new.translation),
            frames=old.frames,
            assume_valid=True,
        )

    def flat(self, value: Pose) -> np.ndarray:
        rotation = np.asarray(value.rotation).reshape(-1, 9)
        translation = np.asarray(value.translation).reshape(-1, 3)
        return np.concatenate([rotation, translation], axis=1)

    def coordinate_scale(self, value: Pose) -> np.ndarray:
        norm = np.linalg.norm(np.asarray(value.translation).reshape(-1, 3), axis=1)
        return np.concatenate([np.repeat(norm[:, None], 3, 1), np.ones((len(norm), 3))], 1)


def default_manifold(value: Any) -> Manifold:
    """SE3Manifold for a ``Pose``, Euclidean for anything else."""
    return SE3Manifold() if isinstance(value, Pose) else Euclidean()


# Deprecated names (the manifolds were called after the groups of camgeo.lie).
_DEPRECATED = {"SO3": "SO3Manifold", "SE3": "SE3Manifold"}


def __getattr__(name: str):
    if name in _DEPRECATED:
        new = _DEPRECATED[name]
        warnings.warn(
            f"camgeo.optim.{name} is deprecated; use camgeo.optim.{new}",
            DeprecationWarning,
            stacklevel=2,
        )
        return globals()[new]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

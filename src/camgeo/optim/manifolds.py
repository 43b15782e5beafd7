"""How a parameter block is updated by a step: Euclidean vectors, rotations, poses.

A manifold tells the optimizer three things about a parameter block: the
value the residual functions receive, the dimension of the step (the
*tangent* dimension) and how a step ``delta`` moves a value (``plus``). The
Jacobians that residual functions return are always taken with respect to
that step, at ``delta = 0``:

    J = d residual(plus(value, delta)) / d delta  at delta = 0

For a Euclidean block that is the ordinary Jacobian. For rotations and
poses the step is a multiplicative update through ``camgeo.lie``; the
default is the *left* update, in which the step is expressed in the
frame the pose maps *to* (for ``cam_from_world``, the camera frame):

===============  ======================  ==========================================
manifold         value given to f        ``plus(value, delta)``
===============  ======================  ==========================================
``Euclidean()``  ndarray (d,) or (n, d)  ``value + delta``
``SO3()``        ndarray (3, 3) or       ``so3.exp(delta) @ R``
                 (n, 3, 3)               (``side="right"``: ``R @ so3.exp(delta)``)
``SE3()``        ``Pose`` of shape ()    ``Pose.exp(delta) @ T``
                 or (n,)                 (``side="right"``: ``T @ Pose.exp(delta)``),
                                         ``delta = (v, omega)``, translation first
===============  ======================  ==========================================

With the left SE(3) update, a point ``p_cam = R @ p_world + t`` moves by
``d p_cam / d delta = [I | -hat(p_cam)]`` (3 x 6), and with the right
update by ``[R | -R @ hat(p_world)]``; with the left SO(3) update,
``d (R @ p) / d omega = -hat(R @ p)``.

A pose whose translation must stay bit-identical in some coordinates (for
gauge fixing, say) is best written as two blocks, an ``SO3`` rotation and a
Euclidean translation: the per-entry fixed mask of a block acts on its
tangent coordinates, and only for Euclidean blocks are those the stored
numbers themselves.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo._backend import numpy_xp
from camgeo._validation import as_float_arrays, check_choice, shape_error, shape_text
from camgeo.lie import Pose, so3

__all__ = ["Manifold", "Euclidean", "SO3", "SE3"]


class Manifold:
    """The interface of a block's update rule (see the module docstring).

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


class SO3(Manifold):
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
        return f"SO3(side={self.side!r})"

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


class SE3(Manifold):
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
        return f"SE3(side={self.side!r})"

    def prepare(self, name: str, value: Any):
        if not isinstance(value, Pose):
            raise TypeError(f"{name} must be a Pose for an SE3 block; got {type(value).__name__}")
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
    """SE3 for a ``Pose``, Euclidean for anything else."""
    return SE3() if isinstance(value, Pose) else Euclidean()

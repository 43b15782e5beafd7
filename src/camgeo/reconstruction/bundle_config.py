"""What a bundle adjustment refines: :class:`BundleAdjustmentConfig`.

Every camera pose and every point is variable unless fixed, the intrinsics are
fixed unless named, and the gauge is removed unless told not to (after COLMAP's
``BundleAdjustmentConfig``). :func:`~camgeo.reconstruction.bundle.bundle_adjust`
takes one as ``config=``, or builds one from its keywords. See
``docs/bundle_adjustment.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from camgeo._validation import check_choice, shape_error

__all__ = ["BundleAdjustmentConfig"]

_GAUGES = ("auto", "none")
_GROUPINGS = ("shared", "per_camera")


@dataclass(frozen=True, eq=False, repr=False)
class BundleAdjustmentConfig:
    """Which poses, points and intrinsics :func:`bundle_adjust` refines, and the gauge.

    Indices count the ``cameras`` and ``points_world`` given to
    :func:`bundle_adjust`; they are checked against them there. A config is
    immutable: each builder method returns a new one, so they chain::

        config = (
            BundleAdjustmentConfig()
            .fix_camera_poses(0)
            .fix_points([3, 7])
            .refine("f", "k1")
            .group_intrinsics("shared")
        )

    Parameters
    ----------
    refine_intrinsics : sequence of str
        Model parameters to refine by name (``"fx"``, ``"cx"``, ``"k1"``, ...),
        or ``"f"`` for one focal length with ``fx = fy``. Empty: intrinsics fixed.
    intrinsics_groups : None, "shared", "per_camera" or array_like of int, shape (N,)
        Which cameras share refined intrinsics: None, cameras whose models
        are identical; ``"shared"``, one set for all; ``"per_camera"``, one
        each; or a group id per camera.
    fixed_cameras, fixed_points : None, array_like of int or bool mask
        Cameras whose poses, and points, stay as given.
    gauge : {"auto", "none"}
        ``"auto"`` removes the similarity gauge where nothing fixed does.

    Raises
    ------
    ValueError
        If ``refine_intrinsics`` repeats a name or names ``"f"`` with
        ``"fx"`` or ``"fy"``, or ``gauge`` or ``intrinsics_groups`` is not
        one of the choices.
    TypeError
        If ``fixed_cameras`` or ``fixed_points`` is neither a boolean mask
        nor integer indices.

    Examples
    --------
    >>> config = BundleAdjustmentConfig().fix_camera_poses([0, 1]).refine("f")
    >>> config
    BundleAdjustmentConfig(refine_intrinsics=('f',), fixed_cameras=[0, 1])
    >>> config.free_camera_poses(1).fixed_cameras
    array([0])
    """

    refine_intrinsics: tuple[str, ...] = ()
    intrinsics_groups: Any = None
    fixed_cameras: Any = None
    fixed_points: Any = None
    gauge: str = "auto"

    def __post_init__(self) -> None:
        refine = tuple(self.refine_intrinsics)
        if "f" in refine and ("fx" in refine or "fy" in refine):
            raise ValueError(f"refine_intrinsics must not name 'f' with 'fx' or 'fy'; got {refine}")
        if len(set(refine)) != len(refine):
            raise ValueError(f"refine_intrinsics must not repeat a name; got {refine}")
        check_choice("gauge", self.gauge, _GAUGES)
        object.__setattr__(self, "refine_intrinsics", refine)
        object.__setattr__(self, "intrinsics_groups", _as_grouping(self.intrinsics_groups))
        object.__setattr__(
            self, "fixed_cameras", _as_selection("fixed_cameras", self.fixed_cameras)
        )
        object.__setattr__(self, "fixed_points", _as_selection("fixed_points", self.fixed_points))

    # Builders: each returns a new config ------------------------------------------------

    def fix_camera_poses(self, cameras: Any) -> BundleAdjustmentConfig:
        """Hold the poses of ``cameras`` (an index or indices) as given."""
        fixed = _with_indices("cameras", self.fixed_cameras, cameras, True)
        return replace(self, fixed_cameras=fixed)

    def free_camera_poses(self, cameras: Any) -> BundleAdjustmentConfig:
        """Refine the poses of ``cameras`` (an index or indices) again."""
        fixed = _with_indices("cameras", self.fixed_cameras, cameras, False)
        return replace(self, fixed_cameras=fixed)

    def fix_points(self, points: Any) -> BundleAdjustmentConfig:
        """Hold ``points`` (an index or indices into ``points_world``) as given."""
        return replace(self, fixed_points=_with_indices("points", self.fixed_points, points, True))

    def free_points(self, points: Any) -> BundleAdjustmentConfig:
        """Refine ``points`` (an index or indices into ``points_world``) again."""
        return replace(self, fixed_points=_with_indices("points", self.fixed_points, points, False))

    def refine(self, *names: str) -> BundleAdjustmentConfig:
        """Also refine the intrinsics ``names`` (``"fx"``, ``"k1"``, ..., or ``"f"``)."""
        added = tuple(name for name in names if name not in self.refine_intrinsics)
        return replace(self, refine_intrinsics=self.refine_intrinsics + added)

    def fix_intrinsics(self, *names: str) -> BundleAdjustmentConfig:
        """Hold the intrinsics ``names`` as given again; with no names, all of them."""
        kept = tuple(name for name in self.refine_intrinsics if names and name not in names)
        return replace(self, refine_intrinsics=kept)

    def group_intrinsics(self, groups: Any) -> BundleAdjustmentConfig:
        """Share refined intrinsics by ``groups``: None, "shared", "per_camera" or ids (N,)."""
        return replace(self, intrinsics_groups=groups)

    def with_gauge(self, gauge: str) -> BundleAdjustmentConfig:
        """Remove the gauge (``"auto"``) or leave it to the damping (``"none"``)."""
        return replace(self, gauge=gauge)

    # Value semantics --------------------------------------------------------------------

    def _key(self) -> tuple:
        return (
            self.refine_intrinsics,
            _array_key(self.intrinsics_groups),
            _array_key(self.fixed_cameras),
            _array_key(self.fixed_points),
            self.gauge,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BundleAdjustmentConfig):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        parts = []
        if self.refine_intrinsics:
            parts.append(f"refine_intrinsics={self.refine_intrinsics!r}")
        if self.intrinsics_groups is not None:
            parts.append(f"intrinsics_groups={_array_text(self.intrinsics_groups)}")
        for name in ("fixed_cameras", "fixed_points"):
            value = getattr(self, name)
            if value is not None:
                parts.append(f"{name}={_array_text(value)}")
        if self.gauge != "auto":
            parts.append(f"gauge={self.gauge!r}")
        return f"BundleAdjustmentConfig({', '.join(parts)})"


# Normalizing and resolving the fields ---------------------------------------------------


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array)
    array.flags.writeable = False
    return array


def _as_selection(name: str, value: Any) -> np.ndarray | None:
    """None, a boolean mask, or integer indices (1-D), as a read-only array.

    A mask's length and the indices' range are checked by :func:`_index_set`,
    once the number of cameras or points is known.
    """
    if value is None:
        return None
    array = np.asarray(value)
    if array.dtype == bool:
        return _read_only(array)
    if array.size == 0:
        return _read_only(np.zeros(0, np.int64))
    if array.dtype.kind not in "iu" or array.ndim > 1:
        raise TypeError(f"{name} must be a boolean mask or integer indices; got {array.dtype}")
    return _read_only(array.reshape(-1))


def _as_grouping(value: Any) -> Any:
    if value is None:
        return None
    if isinstance(value, str):
        return check_choice("intrinsics_groups", value, _GROUPINGS)
    return _read_only(np.asarray(value))  # its shape is checked against the cameras


def _with_indices(name: str, current: np.ndarray | None, value: Any, fix: bool):
    """``current`` (None, mask or indices) with the indices ``value`` fixed or freed."""
    add = np.asarray(value)
    if add.size and (add.dtype.kind not in "iu" or add.ndim > 1):
        raise TypeError(f"{name} must be an index or 1-D integer indices; got {add.dtype}")
    add = add.reshape(-1).astype(np.int64)
    if add.size and add.min() < 0:
        raise ValueError(f"{name} must hold indices >= 0; got {add.min()}")
    if current is None:
        return np.unique(add) if fix else None
    if current.dtype == bool:
        if add.size and add.max() >= len(current):
            raise ValueError(
                f"{name} must hold indices in [0, {len(current)}) (the length of the mask "
                f"already set); got {add.max()}"
            )
        mask = current.copy()
        mask[add] = fix
        return mask
    return np.union1d(current, add) if fix else np.setdiff1d(current, add)


def _index_set(name: str, value: Any, count: int) -> np.ndarray:
    """A boolean mask (count,) from None, a mask or indices."""
    mask = np.zeros(count, bool)
    if value is None:
        return mask
    array = np.asarray(value)
    if array.dtype == bool:
        if array.shape != (count,):
            raise shape_error(name, f"({count},) as a mask", array)
        return array.copy()
    if array.size == 0:
        return mask
    if array.dtype.kind not in "iu" or array.ndim > 1:
        raise TypeError(f"{name} must be a boolean mask or integer indices; got {array.dtype}")
    array = array.reshape(-1)
    if array.min() < 0 or array.max() >= count:
        bad = array.min() if array.min() < 0 else array.max()
        raise ValueError(f"{name} must hold indices in [0, {count}); got {bad}")
    mask[array] = True
    return mask


def _intrinsics_groups(spec: Any, models: list, num: int) -> np.ndarray:
    """Group ids (num,) from a config's ``intrinsics_groups``."""
    if spec is None:
        # Cameras whose models are identical (structure and values) share intrinsics.
        keys: dict = {}
        groups = np.empty(num, np.int64)
        for i, model in enumerate(models):
            groups[i] = keys.setdefault(model.identity_key(), len(keys))
        return groups
    if isinstance(spec, str):
        check_choice("intrinsics_groups", spec, _GROUPINGS)
        return np.zeros(num, np.int64) if spec == "shared" else np.arange(num)
    array = np.asarray(spec)
    if array.shape != (num,) or array.dtype.kind not in "iu":
        raise ValueError(
            f"intrinsics_groups must be 'shared', 'per_camera' or integer group ids of shape "
            f"({num},); got {array!r}"
        )
    _, groups = np.unique(array, return_inverse=True)
    return groups.astype(np.int64)


def _array_key(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return (value.dtype.kind == "b", value.shape, tuple(value.reshape(-1).tolist()))
    return value


def _array_text(value: Any) -> str:
    if not isinstance(value, np.ndarray):
        return repr(value)
    if value.dtype == bool:
        return f"mask of {value.size} ({int(value.sum())} set)"
    return repr(value.tolist())


# The keywords of bundle_adjust that a config holds, with their defaults.
_KEYWORDS = {
    "refine_intrinsics": (),
    "intrinsics_groups": None,
    "fixed_cameras": None,
    "fixed_points": None,
    "gauge": "auto",
}


def _is_default(name: str, value: Any) -> bool:
    default = _KEYWORDS[name]
    if default is None:
        return value is None
    if name == "refine_intrinsics":
        return len(tuple(value)) == 0
    return isinstance(value, str) and value == default


def config_from(config: Any, **keywords: Any) -> BundleAdjustmentConfig:
    """``config``, or one built from the keywords of :func:`bundle_adjust`.

    Raises
    ------
    TypeError
        If ``config`` is neither None nor a :class:`BundleAdjustmentConfig`.
    ValueError
        If ``config`` is given with a keyword it holds set to other than its default.
    """
    if config is None:
        return BundleAdjustmentConfig(**keywords)
    if not isinstance(config, BundleAdjustmentConfig):
        raise TypeError(
            f"config must be a BundleAdjustmentConfig or None; got {type(config).__name__}"
        )
    for name, value in keywords.items():
        if not _is_default(name, value):
            raise ValueError(
                f"{name} was given both as a keyword and in config; set it in config alone "
                f"(the keyword must keep its default {_KEYWORDS[name]!r})"
            )
    return config

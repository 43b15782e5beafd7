"""The one switch between camgeo's compiled kernels (``camgeo._core``, C++) and references.

``core(room)`` is a room's kernels (``camgeo._core.<room>``: ``camera``, ``lie``, ``imaging``,
``robust``, ``pose``, ``epipolar``, ``triangulation``, ``optim``, ``reconstruction``,
``render``). Where an array-API path exists besides the kernel (for torch, batches or
custom models), ``fast_path(room)`` gives the kernels, or None inside
``with references():``, which tests use to hold each kernel to that path
(``fast.<room>`` is the same as an attribute, for the single-item fast paths). Kernels take
C-contiguous float64 / int64 / bool NumPy arrays of the documented shapes and trust
them: callers check arguments first. ``set_num_threads`` sets the threads of the
kernels that split work (default: ``CAMGEO_NUM_THREADS``, else the cores this process
may use). Importing this module imports no compiled code; the first ``core`` call loads
the extension (a few milliseconds).
"""

from __future__ import annotations

import contextlib
import os
from types import ModuleType

__all__ = ["core", "fast", "fast_path", "get_num_threads", "references", "set_num_threads"]

_ROOMS = (
    "camera",
    "lie",
    "imaging",
    "robust",
    "pose",
    "epipolar",
    "triangulation",
    "optim",
    "reconstruction",
    "render",
)
_state = {"module": None, "references": 0}


def _extension() -> ModuleType:
    module = _state["module"]
    if module is None:
        try:
            # the extension loads on first use: import camgeo loads no compiled code
            from camgeo import _core as module
        except ImportError as error:  # a source tree whose extension was never built
            raise ImportError(
                "camgeo's compiled core (camgeo._core) is not built: install camgeo with "
                "'pip install .' (or 'pip install -e .'), or run 'bash tools/build_core.sh' "
                f"in a source checkout ({error})"
            ) from error
        module.set_num_threads(_default_num_threads())
        _state["module"] = module
    return module


def _default_num_threads() -> int:
    value = os.environ.get("CAMGEO_NUM_THREADS", "").strip()
    if value:
        try:
            count = int(value)
        except ValueError:
            count = 0
        if count < 1:
            raise ValueError(f"CAMGEO_NUM_THREADS must be a whole number >= 1; got {value!r}")
        return count
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def core(room: str) -> ModuleType:
    """The compiled kernels of ``room`` (``camgeo._core.<room>``)."""
    if room not in _ROOMS:
        raise ValueError(f"room must be one of {_ROOMS}; got {room!r}")
    return getattr(_extension(), room)


def fast_path(room: str) -> ModuleType | None:
    """The kernels of ``room``, or None inside ``with references():`` (the reference path)."""
    if _state["references"]:
        return None
    return core(room)


class _FastRooms:
    """``fast.<room>`` is ``fast_path(room)`` at the cost of an attribute lookup.

    For the single-item fast paths (one rotation, one pose, a few points), where a
    function call is a noticeable part of the time. The room is loaded on first use
    and cached; ``references()`` clears the cache, and inside it every room is None.
    """

    def __getattr__(self, room: str) -> ModuleType | None:
        if room.startswith("_"):
            raise AttributeError(room)
        kernels = fast_path(room)
        if kernels is not None:
            setattr(self, room, kernels)
        return kernels


fast = _FastRooms()


@contextlib.contextmanager
def references():
    """Inside the block, calls with a reference path take it instead of the kernels."""
    _state["references"] += 1
    vars(fast).clear()
    try:
        yield
    finally:
        _state["references"] -= 1


def set_num_threads(n: int) -> None:
    """Set the number of threads of the kernels that split work (bundle adjustment, rendering).

    Parameters
    ----------
    n : int
        At least 1. The default is ``CAMGEO_NUM_THREADS`` or the cores this process may use.

    Examples
    --------
    >>> import camgeo
    >>> previous = camgeo.get_num_threads()
    >>> camgeo.set_num_threads(1)
    >>> camgeo.get_num_threads()
    1
    >>> camgeo.set_num_threads(previous)
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a whole number >= 1; got {n!r}")
    _extension().set_num_threads(n)


def get_num_threads() -> int:
    """The number of threads of the kernels that split work."""
    return int(_extension().num_threads())

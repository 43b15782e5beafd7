"""The one place that checks the arguments of public functions.

Every public function validates its inputs here, once, at the boundary, so
that every broken contract reads the same way (docs/architecture.md, "Bad input")::

    ValueError: points_world must have shape (..., N, 3); got (100, 2)
    ValueError: pixels has N=99 but points_world has N=100
    ValueError: points_world must have N >= 1; got N=0
    ValueError: points_world must be finite; got 2 NaN or infinite values
    ValueError: cameras[1].fx must be finite; got nan
    ValueError: world_from_object.translation must be finite; got 1 NaN or infinite values
    TypeError: points_world must be a real-valued array; got dtype complex128

Degenerate *data* is not handled here: estimators report it in their result
(``success=False``, ``reason``), and per-point problems get a validity mask.
"""

from __future__ import annotations

import functools
import math
import numbers
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from camgeo import _backend

__all__ = [
    "shape_text",
    "broadcast_batch",
    "as_float_arrays",
    "as_float_array",
    "check_shape",
    "shape_error",
    "check_same_size",
    "check_real",
    "check_positive",
    "check_open_interval",
    "check_at_least",
    "check_count",
    "check_choice",
    "as_rng",
    "check_finite",
    "check_finite_params",
    "check_finite_pose",
    "check_finite_camera",
]

_SPEC = re.compile(r"^\((.*)\)$")


@functools.lru_cache(maxsize=256)
@functools.lru_cache(maxsize=512)
def _parse(spec: str) -> tuple[bool, tuple[str, ...]]:
    match = _SPEC.match(spec.replace(" ", ""))
    if match is None:
        raise RuntimeError(f"malformed shape spec {spec!r}")
    tokens = [token for token in match.group(1).split(",") if token]
    batched = bool(tokens) and tokens[0] == "..."
    return batched, tuple(tokens[1:] if batched else tokens)


def shape_text(shape) -> str:
    """A shape as Python writes it: ``(100, 2)``, ``(3,)``."""
    return "(" + ", ".join(str(int(n)) for n in shape) + ("," if len(shape) == 1 else "") + ")"


def shape_error(name: str, expected: str, got: Any, hint: str = "") -> ValueError:
    """The error for an argument of the wrong shape, to raise: the module's one format.

    ``shape_error("pixels", "(N, 2)", array)`` reads ``pixels must have shape
    (N, 2); got (100, 3)``. ``expected`` is the shape as the docstring writes
    it, with any condition after it (``"(P, 3) with P=5"``); ``got`` is the
    array, its shape, or a phrase (``"a scalar"``); ``hint`` follows the shape.
    """
    if not isinstance(got, str):
        got = shape_text(tuple(getattr(got, "shape", got)))
    return ValueError(f"{name} must have shape {expected}; got {got}{hint}")


def check_shape(name: str, shape: tuple[int, ...], spec: str) -> dict[str, int]:
    """Check ``shape`` against ``spec`` such as ``"(..., N, 3)"``; return the named sizes.

    ``...`` (first only) stands for any number of leading batch axes, digits
    for exact sizes, and names (``N``, ``M``, ``H``) for sizes that are
    returned and must be at least 1.
    """
    batched, core = _parse(spec)
    shape = tuple(int(n) for n in shape)
    ok = len(shape) >= len(core) if batched else len(shape) == len(core)
    tail = shape[len(shape) - len(core) :] if ok else ()
    named: dict[str, int] = {}
    if ok:
        for token, size in zip(core, tail, strict=True):
            if token.isdigit():
                ok = ok and size == int(token)
            elif token in named:
                ok = ok and named[token] == size
            else:
                named[token] = size
    if not ok:
        raise shape_error(name, spec, shape)
    for token, size in named.items():
        if size < 1:
            raise ValueError(f"{name} must have {token} >= 1; got {token}=0")
    return named


def broadcast_batch(named_shapes: Mapping[str, tuple[int, ...]]) -> tuple[int, ...]:
    """The broadcast of ``{argument: batch shape}``, or a ValueError naming the arguments."""
    result: tuple[int, ...] = ()
    first = None
    for name, shape in named_shapes.items():
        try:
            result = tuple(np.broadcast_shapes(result, tuple(int(n) for n in shape)))
        except ValueError:
            raise ValueError(
                f"{name} has batch shape {shape_text(shape)}, which does not broadcast with "
                f"{first}'s batch shape {shape_text(result)}"
            ) from None
        first = name if first is None else f"{first} and {name}"
    return result


def check_same_size(sizes: Mapping[str, Mapping[str, int]]) -> dict[str, int]:
    """Cross-check named sizes across arguments: ``{arg: {"N": 100}, ...}``."""
    seen: dict[str, tuple[str, int]] = {}
    for arg, named in sizes.items():
        for dim, size in named.items():
            if dim in seen and seen[dim][1] != size:
                first, first_size = seen[dim]
                raise ValueError(f"{arg} has {dim}={size} but {first} has {dim}={first_size}")
            seen.setdefault(dim, (arg, size))
    return {dim: size for dim, (_, size) in seen.items()}


def _check_kind(name: str, value: Any) -> None:
    if isinstance(value, np.ndarray):  # the common case first: no string formatting
        if value.dtype.kind in "iuf":
            return
        raise TypeError(f"{name} must be a real-valued array; got dtype {value.dtype}")
    if _backend.is_torch(value):
        dtype = value.dtype
        if dtype.is_floating_point or not (dtype.is_complex or str(dtype) == "torch.bool"):
            return
        raise TypeError(f"{name} must be a real-valued array; got dtype {str(dtype)[6:]}")
    if isinstance(value, str | bytes) or value is None:
        raise TypeError(f"{name} must be a real-valued array; got {type(value).__name__}")
    try:
        dtype = np.asarray(value).dtype
    except (ValueError, TypeError):
        raise TypeError(
            f"{name} must be a real-valued array; got a ragged or non-numeric "
            f"{type(value).__name__}"
        ) from None
    if dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a real-valued array; got dtype {dtype}")


def _check_finite(name: str, xp, array) -> None:
    # One pass, no temporaries: a finite sum proves every element finite (a NaN
    # or an infinity makes the sum NaN or infinite). Only a non-finite sum,
    # which huge finite values may also give by overflow, pays for the exact count.
    size = math.prod(array.shape)
    if size == 0:
        return
    if isinstance(array, np.ndarray):
        if size <= 4096:  # small: the elementwise test is cheaper than the error state
            if np.isfinite(array).all():
                return
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                if np.isfinite(np.sum(array)):
                    return
    elif bool(xp.isfinite(xp.sum(array))):
        return
    count = int(xp.sum(xp.astype(~xp.isfinite(array), xp.int64)))
    if count:
        raise ValueError(f"{name} must be finite; got {count} NaN or infinite values")


def check_finite(name: str, array: Any, xp=None) -> None:
    """Refuse NaN and infinities in ``array`` (a NumPy array or a torch tensor), naming ``name``."""
    _check_finite(name, xp if xp is not None else _backend.namespace(array), array)


def check_finite_params(name: str, params: Any, param_names, xp=None) -> None:
    """Refuse a NaN or infinite parameter of a vector ``(..., P)``, naming the parameter.

    ``name`` is what holds the parameters (``"cameras[1]"``, or ``""`` for a
    model's own call): ``cameras[1].fx must be finite; got nan``, with the batch
    index where the parameters are batched.
    """
    xp = xp if xp is not None else _backend.namespace(params)
    try:
        _check_finite("params", xp, params)
        return
    except ValueError:
        pass
    values = np.asarray(_backend.to_numpy(params), dtype=np.float64)
    first = np.argwhere(~np.isfinite(values))[0]
    *where, j = (int(i) for i in first)
    at = f" at index {tuple(where)}" if where else ""
    label = f"{name}.{param_names[j]}" if name else param_names[j]
    raise ValueError(f"{label} must be finite; got {values[tuple(first)]}{at}")


def check_finite_pose(name: str, pose: Any) -> None:
    """Refuse NaN and infinities in a ``Pose``: ``world_from_object.translation must be finite``."""
    for part in ("rotation", "translation"):
        check_finite(f"{name}.{part}", getattr(pose, part))


def check_finite_camera(name: str, camera: Any) -> None:
    """Refuse NaN and infinities in a ``Camera``'s parameters or pose, naming the element.

    ``cameras[1].fx must be finite; got nan``, ``camera.cam_from_world.rotation must be ...``.
    """
    model = camera.model
    check_finite_params(name, model.params, model.param_names)
    check_finite_pose(f"{name}.cam_from_world", camera.cam_from_world)


def as_float_arrays(
    args: Mapping[str, tuple[Any, str | None]],
    *,
    check_finite: bool = True,
    min_sizes: Mapping[str, int] | None = None,
    xp=None,
):
    """Validate and convert several arguments of one call together.

    Parameters
    ----------
    args : mapping of str to (value, spec)
        Argument name to its value and shape spec (``"(..., N, 3)"``, or None
        for any shape). Sizes with the same name must agree across arguments.
    check_finite : bool
        Refuse NaN and infinities.
    min_sizes : mapping of str to int, optional
        Smallest allowed value of a named size, e.g. ``{"N": 4}``.
    xp : namespace, optional
        Force the namespace and float64 (estimators pass NumPy: they
        compute in float64 and return NumPy); else the call's own.

    Returns
    -------
    xp, arrays, sizes
        The namespace, the arrays in the order given (one dtype and device),
        and the named sizes.
    """
    values = [value for value, _ in args.values()]
    if xp is _backend.numpy_xp and all(
        type(value) is np.ndarray and value.dtype == np.float64 for value in values
    ):  # the estimators' common case: already what they compute in
        call_xp, arrays = xp, values
    else:
        for name, value in zip(args, values, strict=True):
            _check_kind(name, value)
        call_xp, dtype, device = _backend.common(*values)
        if xp is not None:  # a forced namespace is the estimators' NumPy: always float64
            call_xp, dtype, device = xp, xp.float64, None
        arrays = [_backend.convert(value, call_xp, dtype, device) for value in values]
    sizes: dict[str, dict[str, int]] = {}
    for (name, (_, spec)), array in zip(args.items(), arrays, strict=True):
        if spec is not None:
            sizes[name] = check_shape(name, tuple(array.shape), spec)
        if check_finite:
            _check_finite(name, call_xp, array)
    named = check_same_size(sizes)
    for dim, minimum in (min_sizes or {}).items():
        for name, arg_sizes in sizes.items():
            if dim in arg_sizes and arg_sizes[dim] < minimum:
                raise ValueError(f"{name} must have {dim} >= {minimum}; got {dim}={arg_sizes[dim]}")
    return call_xp, arrays, named


def as_float_array(name: str, value: Any, spec: str | None = None, *, check_finite: bool = True):
    """One argument: ``(xp, array)``; see :func:`as_float_arrays`."""
    xp, (array,), _ = as_float_arrays({name: (value, spec)}, check_finite=check_finite)
    return xp, array


def check_real(name: str, value: Any) -> float:
    """``value`` as a float, refusing non-real types (bools included) and NaN or infinities."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number; got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite; got {value}")
    return value


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float, refusing anything that is not > 0."""
    value = check_real(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be > 0; got {value:g}")
    return value


def check_open_interval(name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a float, refusing anything outside ``(low, high)``."""
    value = check_real(name, value)
    if not low < value < high:
        raise ValueError(f"{name} must be in ({low:g}, {high:g}); got {value:g}")
    return value


def check_at_least(name: str, value: Any, low: float) -> float:
    """``value`` as a float, refusing anything below ``low``."""
    value = check_real(name, value)
    if value < low:
        raise ValueError(f"{name} must be >= {low:g}; got {value:g}")
    return value


def check_count(name: str, value: Any, minimum: int = 0) -> int:
    """``value`` as an int, refusing bools, non-integers and anything below ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int; got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}; got {value}")
    return int(value)


def check_choice(name: str, value: Any, choices) -> Any:
    """``value`` if it is one of ``choices``; else a ValueError listing them."""
    if value not in choices:
        listed = ", ".join(repr(choice) for choice in choices)
        raise ValueError(f"{name} must be one of {listed}; got {value!r}")
    return value


def as_rng(rng: Any) -> np.random.Generator:
    """A ``numpy.random.Generator`` from a generator, a seed or None: a seed reproduces."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, numbers.Integral) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise TypeError(
        f"rng must be a numpy.random.Generator, an int seed or None; got {type(rng).__name__}"
    )

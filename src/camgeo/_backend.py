"""NumPy / PyTorch dispatch through the array API (``array-api-compat``).

Lives here: choosing the namespace of a call's arrays, dtype promotion and
moving values into one namespace. Validation of shapes and values lives in
``_validation``; the maths lives in the modules that use these helpers.

Rules (docs/architecture.md, "Precision and backends"):

- A call with any torch tensor runs in torch, on that tensor's device; NumPy
  arrays, lists and scalars given beside it are converted to it. Otherwise
  the call runs in NumPy.
- Integers and booleans-as-numbers are refused elsewhere; integer arrays are
  promoted to float64. float32 stays float32 when every floating input is
  float32; any float64 input makes the computation float64. Lists and Python
  scalars adopt the floating dtype of the arrays beside them (float64 alone).
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import array_api_compat.numpy as numpy_xp
import numpy as np

__all__ = [
    "numpy_xp",
    "common",
    "namespace",
    "is_torch",
    "to_numpy",
    "float_dtype",
    "convert",
]


def is_torch(value: Any) -> bool:
    """True when ``value`` is a torch tensor (without importing torch)."""
    return array_api_compat.is_torch_array(value)


def _is_array(value: Any) -> bool:
    return isinstance(value, np.ndarray) or is_torch(value)


def namespace(*values: Any):
    """The array namespace of a call: torch if any value is a tensor, else NumPy."""
    for value in values:
        if is_torch(value):
            return array_api_compat.array_namespace(value)
    return numpy_xp


def _device(values: tuple[Any, ...]):
    for value in values:
        if is_torch(value):
            return value.device
    return None


def _float_bits(value: Any) -> int | None:
    """32 or 64 for a floating array or tensor, None for anything else."""
    if isinstance(value, np.ndarray):
        return value.dtype.itemsize * 8 if value.dtype.kind == "f" else None
    if is_torch(value):
        return value.dtype.itemsize * 8 if value.dtype.is_floating_point else None
    return None


def float_dtype(xp, *values: Any):
    """The floating dtype a call computes in (see the module docstring)."""
    bits = [b for b in map(_float_bits, values) if b is not None]
    if bits and all(b == 32 for b in bits):
        return xp.float32
    return xp.float64


def convert(value: Any, xp, dtype, device=None):
    """``value`` as an array of ``xp`` with ``dtype`` (on ``device`` for torch).

    Tensors keep their autograd graph: a tensor that already has the dtype and
    device is returned as it is.
    """
    if is_torch(value) and xp is numpy_xp:
        value = value.detach().cpu().numpy()
    if xp is numpy_xp:
        return np.asarray(value, dtype=dtype)
    # torch is optional (camgeo[torch]); a tensor argument means it is installed
    import torch

    if isinstance(value, torch.Tensor):
        if value.dtype != dtype or (device is not None and value.device != device):
            value = value.to(dtype=dtype, device=device)
        return value
    array = np.asarray(value)
    if not array.flags.writeable:  # torch cannot share read-only memory (e.g. broadcast views)
        array = array.copy()
    return torch.as_tensor(array, dtype=dtype, device=device)


def common(*values: Any):
    """``(xp, dtype, device)`` for a call made with ``values``."""
    xp = namespace(*values)
    return xp, float_dtype(xp, *values), _device(values)


def to_numpy(value: Any) -> np.ndarray:
    """``value`` as a NumPy array (tensors are detached and copied to the CPU)."""
    if is_torch(value):
        return value.detach().cpu().numpy()
    return np.asarray(value)

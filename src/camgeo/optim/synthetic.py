"""Deprecated: the sample problems moved to :mod:`camgeo.testing.optim_problems`.

They are test data, not optimizer code; this alias goes in the next release.
"""

import importlib
import warnings

_MOVED_TO = "camgeo.testing.optim_problems"


def __getattr__(name: str):
    # pytest and doctest probe for dunder names: no import and no warning for them
    if name.startswith("__"):
        raise AttributeError(name)
    # the new home sits in testing/, above this layer (docs/architecture.md): looked up by
    # name on first use, so that importing this module loads nothing above it
    moved = importlib.import_module(_MOVED_TO)
    if name not in moved.__all__:  # the old module held what the new one exports
        raise AttributeError(name)
    warnings.warn(
        f"camgeo.optim.synthetic is deprecated; use {_MOVED_TO}", DeprecationWarning, stacklevel=2
    )
    return getattr(moved, name)

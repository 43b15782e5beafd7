"""Deprecated: the sample problems moved to :mod:`camgeo.testing.optim_problems`.

They are test data, not optimizer code; this alias goes in the next release.
"""

import importlib
import warnings

_MOVED_TO = "camgeo.testing.optim_problems"
# what the old module held
_MOVED_NAMES = [
    "SampleProblem",
    "ScipyFunctions",
    "scipy_functions",
    "curve_fit",
    "calibration_like",
    "bundle_adjustment_like",
    "project_brown_conrady",
]


def __getattr__(name: str):
    # the new home sits in testing/, above this layer (docs/architecture.md): looked up by
    # name on first use, so that importing this module loads nothing above it
    if name not in _MOVED_NAMES:  # pytest and doctest probe for other names: no warning for them
        raise AttributeError(name)
    warnings.warn(
        f"camgeo.optim.synthetic is deprecated; use {_MOVED_TO}", DeprecationWarning, stacklevel=2
    )
    return getattr(importlib.import_module(_MOVED_TO), name)

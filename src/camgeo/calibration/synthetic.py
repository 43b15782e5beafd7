"""Deprecated: the synthetic views moved to :mod:`camgeo.testing.calibration_views`.

They are test data, not calibration code; this alias goes in the next release.
"""

import importlib
import warnings

_MOVED_TO = "camgeo.testing.calibration_views"
# what the old module held
_MOVED_NAMES = ["CalibrationViews", "make_calibration_views", "default_pinhole", "default_fisheye"]


def __getattr__(name: str):
    # the new home sits in testing/, above this layer (docs/architecture.md): looked up by
    # name on first use, so that importing this module loads nothing above it
    if name not in _MOVED_NAMES:  # pytest and doctest probe for other names: no warning for them
        raise AttributeError(name)
    warnings.warn(
        f"camgeo.calibration.synthetic is deprecated; use {_MOVED_TO}",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(importlib.import_module(_MOVED_TO), name)

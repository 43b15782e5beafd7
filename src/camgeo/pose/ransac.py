"""Deprecated: the absolute-pose estimator moved to :mod:`camgeo.pose.estimators`.

``estimate.py`` holds the ``find_*`` functions and ``estimators.py`` the ``Estimator``
classes, in ``pose`` as in ``epipolar``; this alias goes in the next release.
"""

import warnings

from camgeo.pose import estimators as _estimators

_MOVED_TO = "camgeo.pose.estimators"
# what the old module held
_MOVED_NAMES = ["AbsolutePoseEstimator"]


def __getattr__(name: str):
    if name not in _MOVED_NAMES:  # pytest and doctest probe for other names: no warning for them
        raise AttributeError(name)
    warnings.warn(
        f"camgeo.pose.ransac is deprecated; use {_MOVED_TO}", DeprecationWarning, stacklevel=2
    )
    return getattr(_estimators, name)

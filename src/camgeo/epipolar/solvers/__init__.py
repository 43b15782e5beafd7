"""Minimal and linear two-view solvers, one per file, each vectorized over samples.
Lives here: relpose_5pt and essential_8pt (essential), fundamental_7pt, fundamental_8pt
(normalized, rank 2), homography_4pt. Not here: RANSAC (``camgeo.robust``) and the robust
``find_*`` functions (``epipolar/estimate.py``).

Recipe to add a solver: write ``solvers/_<name>.py`` (private, so that the function exported here
does not hide the module) opening with the equation, the paper and the preconditions; export it
here; add its row to ``docs/solvers.md``; add it to ``tests/epipolar/test_solvers.py``.
The estimators' compiled twins (C++) live in ``cpp/epipolar/`` (one file each, bound in
``cpp/epipolar/bindings.cpp``); ``tests/epipolar/test_kernels.py`` holds them to these solvers.
"""

from camgeo.epipolar.solvers._essential_8pt import essential_8pt
from camgeo.epipolar.solvers._fundamental_7pt import fundamental_7pt
from camgeo.epipolar.solvers._fundamental_8pt import fundamental_8pt
from camgeo.epipolar.solvers._homography_4pt import homography_4pt
from camgeo.epipolar.solvers._relpose_5pt import relpose_5pt

__all__ = ["essential_8pt", "fundamental_7pt", "fundamental_8pt", "homography_4pt", "relpose_5pt"]

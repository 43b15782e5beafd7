"""Two-view geometry: fundamental, essential and homography estimation, relative pose, metrics.
Minimal solvers live in ``solvers/``, the robust ``find_*`` functions in ``estimate.py`` (on
``robust/``); closed-form maths beside them (``decompose.py``, distances in ``metrics.py``).
"""

from camgeo.epipolar.decompose import (
    HomographyDecomposition,
    decompose_homography,
    essential_from_pose,
    fundamental_from_essential,
    poses_from_essential,
)
from camgeo.epipolar.estimate import (
    EssentialResult,
    FundamentalResult,
    HomographyResult,
    RelativePoseResult,
    find_essential_matrix,
    find_fundamental_matrix,
    find_homography,
    recover_relative_pose,
)
from camgeo.epipolar.metrics import (
    epipolar_lines,
    sampson_distance,
    symmetric_epipolar_distance,
)
from camgeo.epipolar.refine import refine_relative_pose
from camgeo.epipolar.solvers import fundamental_7pt, fundamental_8pt, relpose_5pt

__all__ = [
    "EssentialResult",
    "FundamentalResult",
    "HomographyDecomposition",
    "HomographyResult",
    "RelativePoseResult",
    "decompose_homography",
    "epipolar_lines",
    "essential_from_pose",
    "find_essential_matrix",
    "find_fundamental_matrix",
    "find_homography",
    "fundamental_7pt",
    "fundamental_8pt",
    "fundamental_from_essential",
    "poses_from_essential",
    "recover_relative_pose",
    "refine_relative_pose",
    "relpose_5pt",
    "sampson_distance",
    "symmetric_epipolar_distance",
]

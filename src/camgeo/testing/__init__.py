"""Ground truth for tests and benchmarks: synthetic scenes, asserts, the data locator.

Lives here: seeded scene generators (``scenes``, ``bundle_scenes``), seeded random
estimation problems (``problems``), ``assert_pose_close``, the real-data locator
(``data``) and hypothesis strategies (``strategies``, imported on demand since it
needs hypothesis). Not here: the tests themselves (``tests/``) and benchmark drivers
(``benchmarks/``).

The problem generators, for tests and benchmarks of the robust estimators:
``make_two_view_problem(rng, num_points=, outlier_ratio=, noise_px=, degeneracy=)``
and ``make_pnp_problem(...)`` return a small frozen dataclass (``TwoViewProblem``:
``pixels1``, ``pixels2``, ``camera``, ``cam2_from_cam1``, ``points_cam1``;
``PnPProblem``: ``points_world``, ``pixels``, ``camera``, ``cam_from_world``; both
with the true ``inlier_mask``, ``noise_px`` and ``degeneracy``). The degeneracy is
one of ``"none"``, ``"planar"``, ``"pure_rotation"``, ``"tiny_baseline"`` and
``"duplicates"`` (the PnP generator takes the first, second and last). Inliers
are the true projections plus Gaussian noise of ``noise_px``; outliers lie at
least ``max(8 noise_px, 4)`` px from anything consistent with the truth (the
point's projection, or the epipolar line); the ``problems`` module says how each
degeneracy is built.

>>> from camgeo.testing import make_two_view_problem
>>> problem = make_two_view_problem(0, num_points=100, outlier_ratio=0.5,
...                                 degeneracy="pure_rotation")
>>> int(problem.inlier_mask.sum()), problem.cam2_from_cam1.translation.tolist()
(50, [0.0, 0.0, 0.0])
"""

from camgeo.testing.asserts import assert_pose_close
from camgeo.testing.bundle_scenes import BundleScene, make_bundle_scene
from camgeo.testing.data import data_path, data_root, has_data
from camgeo.testing.problems import (
    PnPProblem,
    TwoViewProblem,
    make_pnp_problem,
    make_two_view_problem,
)
from camgeo.testing.scenes import (
    SyntheticScene,
    look_at,
    make_scene,
    pinhole_intrinsics,
    project_pinhole,
    random_points_in_box,
    random_pose,
    random_rotation,
)

__all__ = [
    "BundleScene",
    "assert_pose_close",
    "data_path",
    "data_root",
    "has_data",
    "SyntheticScene",
    "look_at",
    "make_bundle_scene",
    "make_pnp_problem",
    "make_scene",
    "make_two_view_problem",
    "PnPProblem",
    "TwoViewProblem",
    "pinhole_intrinsics",
    "project_pinhole",
    "random_points_in_box",
    "random_pose",
    "random_rotation",
]

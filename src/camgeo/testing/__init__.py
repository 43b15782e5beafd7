"""Ground truth for tests and benchmarks: synthetic scenes, asserts, the data locator.

Lives here: seeded scene generators (``scenes``, ``bundle_scenes``), seeded random
estimation problems (``problems``: ``make_two_view_problem``, ``make_pnp_problem``),
``assert_pose_close``, the real-data locator (``data``) and hypothesis strategies
(``strategies``, imported on demand since it needs hypothesis). Not here: the tests
themselves (``tests/``) and benchmark drivers (``benchmarks/``).

See docs/testing.md, "The testing package".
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

"""bundle_adjust against COLMAP's bundle adjustment (Ceres) on the same start and pixels.

COLMAP's pixels are camgeo's plus half a pixel (``camgeo.camera.colmap``), so
the reprojection errors, and the costs ``0.5 * sum |r|^2``, are the same
numbers in both; camgeo must end no higher than Ceres (1e-6 relative).
"""

from __future__ import annotations

import pytest

from camgeo.reconstruction.bundle import bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene, pycolmap_bundle_adjust
from camgeo.testing.data import data_path

pycolmap = pytest.importorskip("pycolmap")

pytestmark = pytest.mark.reference


def _compare(cameras, points, observations, refine=False, **options):
    result = bundle_adjust(cameras, points, observations, **options)
    _, colmap_points, summary, _ = pycolmap_bundle_adjust(
        cameras, points, observations, refine_focal_length=refine, refine_extra_params=refine
    )
    ceres = summary.ceres_summary
    # The same start: the same initial cost.
    assert result.initial_cost == pytest.approx(ceres.initial_cost, rel=1e-9)
    assert result.success, result.reason
    assert result.final_cost <= ceres.final_cost * (1 + 1e-6)
    return result, ceres, colmap_points


def test_bundle_adjust_matches_pycolmap_on_poses_and_points():
    scene = make_bundle_scene(21, num_cameras=8, num_points=300)
    result, ceres, colmap_points = _compare(
        scene.cameras_start, scene.points_start, scene.observations
    )
    assert result.final_cost == pytest.approx(ceres.final_cost, rel=1e-6)


def test_bundle_adjust_matches_pycolmap_with_focal_and_radial_distortion():
    scene = make_bundle_scene(
        22, num_cameras=8, num_points=300, distortion=(-0.05, 0.01, 0.0, 0.0), intrinsics_noise=0.01
    )
    result, ceres, _ = _compare(
        scene.cameras_start,
        scene.points_start,
        scene.observations,
        refine=True,
        refine_intrinsics=("f", "k1", "k2"),
        intrinsics_groups="per_camera",
    )
    assert result.final_cost == pytest.approx(ceres.final_cost, rel=1e-4)


@pytest.mark.data("bal-ladybug-49")
@pytest.mark.filterwarnings("ignore:.*(behind their camera|fewer than two):UserWarning")
def test_bundle_adjust_matches_pycolmap_on_bal_ladybug_subset():
    from camgeo.io.bal import read_bal

    problem = read_bal(data_path("bal-ladybug-49", "problem-49-7776-pre-shrink-1800.txt"))
    _compare(
        problem.cameras,
        problem.points_world,
        problem.observations,
        refine=True,
        refine_intrinsics=("f", "k1", "k2"),
        intrinsics_groups="per_camera",
    )

"""BundleAdjustmentConfig: building, validation, and bundle_adjust through it or its keywords."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

import camgeo
from camgeo.observations import Observations
from camgeo.reconstruction import BundleAdjustmentConfig, bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene


@pytest.fixture(scope="module")
def scene():
    return make_bundle_scene(3, num_cameras=6, num_points=150)


@pytest.fixture(scope="module")
def rough_scene():
    return make_bundle_scene(
        1, num_cameras=6, num_points=200, intrinsics_noise=0.02, distortion=(0.0, 0.0, 0.0, 0.0)
    )


def _run(scene, **kwargs):
    return bundle_adjust(scene.cameras_start, scene.points_start, scene.observations, **kwargs)


def _assert_same_result(a, b):
    """Bit-identical cameras, points, residuals and report."""
    assert repr(a) == repr(b)
    assert a.gauge == b.gauge
    np.testing.assert_array_equal(a.points_world, b.points_world)
    np.testing.assert_array_equal(a.residuals, b.residuals)
    for camera_a, camera_b in zip(a.cameras, b.cameras, strict=True):
        np.testing.assert_array_equal(camera_a.model.params, camera_b.model.params)
        np.testing.assert_array_equal(
            camera_a.cam_from_world.rotation, camera_b.cam_from_world.rotation
        )
        np.testing.assert_array_equal(
            camera_a.cam_from_world.translation, camera_b.cam_from_world.translation
        )


# Building ---------------------------------------------------------------------------------


def test_config_defaults_refine_poses_and_points_only():
    config = BundleAdjustmentConfig()
    assert config.refine_intrinsics == ()
    assert config.intrinsics_groups is None
    assert config.fixed_cameras is None and config.fixed_points is None
    assert config.gauge == "auto"
    assert repr(config) == "BundleAdjustmentConfig()"


def test_config_builders_chain_and_leave_the_original_unchanged():
    base = BundleAdjustmentConfig()
    config = (
        base.fix_camera_poses(2)
        .fix_camera_poses([0, 2])
        .fix_points([7, 3])
        .refine("f", "k1")
        .refine("k1")
        .group_intrinsics("shared")
        .with_gauge("none")
    )
    assert base == BundleAdjustmentConfig()
    assert config.fixed_cameras.tolist() == [0, 2]
    assert config.fixed_points.tolist() == [3, 7]
    assert config.refine_intrinsics == ("f", "k1")
    assert config.intrinsics_groups == "shared"
    assert config.gauge == "none"
    assert config == BundleAdjustmentConfig(
        refine_intrinsics=("f", "k1"),
        intrinsics_groups="shared",
        fixed_cameras=[0, 2],
        fixed_points=[3, 7],
        gauge="none",
    )
    assert hash(config) == hash(config.with_gauge("none"))
    assert "fixed_cameras=[0, 2]" in repr(config) and "gauge='none'" in repr(config)
    with pytest.raises(AttributeError):
        config.gauge = "auto"
    with pytest.raises(ValueError, match="read-only"):
        config.fixed_cameras[0] = 5


def test_config_free_and_fix_intrinsics_undo_the_builders():
    config = BundleAdjustmentConfig().fix_camera_poses([0, 1, 4]).fix_points(9).refine("fx", "cx")
    assert config.free_camera_poses([1, 4]).fixed_cameras.tolist() == [0]
    assert config.free_points(9).fixed_points.tolist() == []
    assert BundleAdjustmentConfig().free_points(3).fixed_points is None
    assert config.fix_intrinsics("fx").refine_intrinsics == ("cx",)
    assert config.fix_intrinsics().refine_intrinsics == ()


def test_config_builders_update_a_mask_in_place_of_indices():
    mask = np.array([True, False, False, False])
    config = BundleAdjustmentConfig(fixed_cameras=mask).fix_camera_poses(2).free_camera_poses(0)
    assert config.fixed_cameras.dtype == bool
    assert config.fixed_cameras.tolist() == [False, False, True, False]
    assert mask.tolist() == [True, False, False, False]  # the caller's mask is copied


def test_config_is_exported_where_bundle_adjust_is():
    from camgeo.reconstruction.bundle import BundleAdjustmentConfig as from_bundle

    assert camgeo.BundleAdjustmentConfig is BundleAdjustmentConfig is from_bundle
    assert "BundleAdjustmentConfig" in camgeo.__all__


# Validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"refine_intrinsics": ("f", "fx")}, ValueError, "refine_intrinsics must not name 'f'"),
        ({"refine_intrinsics": ("k1", "k1")}, ValueError, "refine_intrinsics must not repeat"),
        ({"gauge": "first"}, ValueError, "gauge must be one of"),
        ({"intrinsics_groups": "all"}, ValueError, "intrinsics_groups must be one of"),
        ({"fixed_cameras": [0.5]}, TypeError, "fixed_cameras must be a boolean mask or integer"),
        ({"fixed_points": np.zeros((2, 2), int)}, TypeError, "fixed_points must be a boolean"),
    ],
)
def test_config_rejects_bad_fields(kwargs, error, match):
    with pytest.raises(error, match=match):
        BundleAdjustmentConfig(**kwargs)


def test_config_builders_reject_bad_indices():
    config = BundleAdjustmentConfig()
    with pytest.raises(ValueError, match="cameras must hold indices >= 0; got -1"):
        config.fix_camera_poses(-1)
    with pytest.raises(TypeError, match="points must be an index or 1-D integer indices"):
        config.fix_points(1.5)
    with pytest.raises(ValueError, match="refine_intrinsics must not name 'f'"):
        config.refine("f").refine("fy")
    with pytest.raises(ValueError, match="gauge must be one of"):
        config.with_gauge("off")
    masked = BundleAdjustmentConfig(fixed_points=np.zeros(4, bool))
    with pytest.raises(ValueError, match=r"points must hold indices in \[0, 4\)"):
        masked.fix_points(4)


def test_config_indices_are_checked_against_the_scene(scene):
    with pytest.raises(ValueError, match=r"fixed_cameras must hold indices in \[0, 6\); got 6"):
        _run(scene, config=BundleAdjustmentConfig().fix_camera_poses(6))
    with pytest.raises(ValueError, match=r"fixed_points must have shape \(150,\) as a mask"):
        _run(scene, config=BundleAdjustmentConfig(fixed_points=np.zeros(3, bool)))
    with pytest.raises(ValueError, match="intrinsics_groups must be 'shared', 'per_camera'"):
        _run(scene, config=BundleAdjustmentConfig().group_intrinsics([0, 1]))
    with pytest.raises(ValueError, match="refine_intrinsics must name parameters"):
        _run(scene, config=BundleAdjustmentConfig().refine("zoom"))


def test_bundle_adjust_rejects_a_config_of_another_type(scene):
    with pytest.raises(TypeError, match="config must be a BundleAdjustmentConfig"):
        _run(scene, config={"fixed_cameras": [0]})


@pytest.mark.parametrize(
    ("keyword", "value"),
    [
        ("refine_intrinsics", ("f",)),
        ("intrinsics_groups", "shared"),
        ("fixed_cameras", [0]),
        ("fixed_points", [0]),
        ("gauge", "none"),
    ],
)
def test_bundle_adjust_refuses_a_keyword_beside_a_config(scene, keyword, value):
    config = BundleAdjustmentConfig().fix_camera_poses(0)
    with pytest.raises(ValueError, match=f"{keyword} was given both as a keyword and in config"):
        _run(scene, config=config, **{keyword: value})


def test_bundle_adjust_takes_a_config_beside_default_keywords(scene):
    config = BundleAdjustmentConfig().fix_camera_poses(0)
    explicit = _run(
        scene,
        config=config,
        refine_intrinsics=(),
        intrinsics_groups=None,
        fixed_cameras=None,
        fixed_points=None,
        gauge="auto",
    )
    _assert_same_result(explicit, _run(scene, config=config))


# Equivalence with the keywords, and what fixing does --------------------------------------


@pytest.mark.parametrize(
    ("keywords", "config"),
    [
        ({}, BundleAdjustmentConfig()),
        ({"fixed_cameras": [0]}, BundleAdjustmentConfig().fix_camera_poses(0)),
        ({"fixed_cameras": [0, 2]}, BundleAdjustmentConfig().fix_camera_poses([2, 0])),
        ({"fixed_points": [1, 5, 9]}, BundleAdjustmentConfig().fix_points(9).fix_points([1, 5])),
        ({"gauge": "none"}, BundleAdjustmentConfig().with_gauge("none")),
        (
            {"fixed_cameras": np.arange(6) == 1},
            BundleAdjustmentConfig(fixed_cameras=np.arange(6) == 1),
        ),
    ],
)
def test_config_matches_the_keyword_path(scene, keywords, config):
    _assert_same_result(_run(scene, config=config), _run(scene, **keywords))


def test_config_matches_the_keyword_path_with_intrinsics(rough_scene):
    keywords = {
        "refine_intrinsics": ("f", "k1"),
        "intrinsics_groups": [0, 0, 1, 1, 2, 2],
        "fixed_cameras": [0, 1],
    }
    config = (
        BundleAdjustmentConfig()
        .refine("f", "k1")
        .group_intrinsics([0, 0, 1, 1, 2, 2])
        .fix_camera_poses([0, 1])
    )
    by_config = _run(rough_scene, config=config, loss="huber", loss_scale=2.0)
    _assert_same_result(by_config, _run(rough_scene, loss="huber", loss_scale=2.0, **keywords))
    assert by_config.success
    focal = [float(camera.model.fx) for camera in by_config.cameras]
    assert focal[0] == focal[1] and focal[2] == focal[3] and focal[0] != focal[2]


def test_freeing_everything_again_is_the_default(scene):
    config = BundleAdjustmentConfig().fix_camera_poses([0, 3]).free_camera_poses([0, 3])
    _assert_same_result(_run(scene, config=config), _run(scene))


def test_config_fixes_points(scene):
    fixed = [2, 40, 77, 120]
    result = _run(scene, config=BundleAdjustmentConfig().fix_points(fixed))
    assert result.success
    np.testing.assert_array_equal(result.points_world[fixed], scene.points_start[fixed])
    free = np.setdiff1d(np.arange(150), fixed)
    assert np.all(np.any(result.points_world[free] != scene.points_start[free], axis=1))
    # Four fixed points and no fixed camera fix the gauge themselves.
    assert result.gauge == "none"


def test_config_fixes_a_camera_pose(scene):
    result = _run(scene, config=BundleAdjustmentConfig().fix_camera_poses(3))
    assert result.success
    start = scene.cameras_start[3].cam_from_world
    np.testing.assert_array_equal(result.cameras[3].cam_from_world.rotation, start.rotation)
    np.testing.assert_array_equal(result.cameras[3].cam_from_world.translation, start.translation)
    for i in (0, 1, 2, 4, 5):
        assert not np.array_equal(
            result.cameras[i].cam_from_world.translation,
            scene.cameras_start[i].cam_from_world.translation,
        )
    # One fixed camera: only the scale is left to fix, on the next free camera.
    assert re.fullmatch(r"translation step [xyz] of camera 0 fixed \(scale\)", result.gauge)


def test_bundle_adjust_warnings_point_at_the_caller(scene):
    """The set-up moved out of bundle_adjust; its warnings still name the caller's line."""
    keep = scene.observations.image_idx != 5
    obs = scene.observations
    observations = Observations(
        obs.point_idx[keep], obs.image_idx[keep], obs.pixels[keep], num_points=150, num_images=6
    )
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        bundle_adjust(scene.cameras_start, scene.points_start, observations)
    assert any("cameras without observations" in str(w.message) for w in record)
    assert all(w.filename == __file__ for w in record)

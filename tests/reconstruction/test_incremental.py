"""The incremental driver: synthetic scenes with known intrinsics, recovered up to a similarity."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import create_camera
from camgeo.alignment import align_points
from camgeo.camera import Camera
from camgeo.observations import Observations
from camgeo.reconstruction import bundle_adjust, reconstruct
from camgeo.testing import make_scene


@pytest.fixture(scope="module")
def scene():
    return make_scene(
        3, num_points=400, num_cameras=8, noise_px=0.5, outlier_ratio=0.03, spread_rad=0.8
    )


def test_reconstruct_recovers_cameras_and_points_up_to_similarity(scene):
    camera = create_camera(fx=500.0, image_size=scene.image_size)
    result = reconstruct(scene.observations, [camera] * 8, threshold_px=2.0, rng=0)
    assert result.success, result.reason
    assert result.num_registered == 8 and result.unregistered == {}
    assert result.final_rms_px < 0.8  # the noise is 0.5 px per coordinate: 0.71 px RMS
    valid = result.point_valid
    assert valid.sum() > 0.9 * 400
    alignment = align_points(result.points_world[valid], scene.points_world[valid])
    error = np.linalg.norm(
        alignment.apply(result.points_world[valid]) - scene.points_world[valid], axis=-1
    )
    # As close to the truth as bundle adjustment started from the truth on the inliers.
    cameras_true = [
        Camera(camera.model, scene.cams_from_world[k], scene.image_size) for k in range(8)
    ]
    best = bundle_adjust(
        cameras_true, scene.points_world, scene.observations.subset(~scene.is_outlier)
    )
    best_alignment = align_points(best.points_world, scene.points_world)
    best_error = np.linalg.norm(
        best_alignment.apply(best.points_world) - scene.points_world, axis=-1
    )
    assert np.median(error) < 1.2 * np.median(best_error)
    centres = np.stack([c.center_world for c in result.cameras])
    true_centres = scene.cams_from_world.inverse().translation
    np.testing.assert_allclose(alignment.apply(centres), true_centres, atol=0.02)
    # The outliers are left out of the final observations.
    used = set(zip(result.observations.point_idx, result.observations.image_idx, strict=True))
    obs = scene.observations
    outliers = set(
        zip(obs.point_idx[scene.is_outlier], obs.image_idx[scene.is_outlier], strict=True)
    )
    assert len(used & outliers) <= 0.05 * len(outliers)
    model, image_ids, point_ids = result.to_reconstruction()
    assert len(model.cameras) == 8 and len(point_ids) == valid.sum()
    assert "registered=8/8" in repr(result)


def test_reconstruct_reports_images_it_cannot_register(scene):
    obs = scene.observations
    # Image 7 keeps only three observations: too few for PnP.
    keep = (obs.image_idx != 7) | (np.cumsum(obs.image_idx == 7) <= 3)
    camera = create_camera(fx=500.0, image_size=scene.image_size)
    result = reconstruct(obs.subset(keep), [camera] * 8, rng=0)
    assert result.success
    assert not result.registered[7] and result.cameras[7] is None
    assert "fewer than 6" in result.unregistered[7]


def test_reconstruct_fails_cleanly_without_an_initial_pair():
    obs = Observations([0, 1, 2], [0, 1, 2], np.zeros((3, 2)))
    camera = create_camera(fx=500.0, image_size=(640, 480))
    result = reconstruct(obs, [camera] * 3)
    assert not result.success and "no image pair shares" in result.reason
    assert result.num_registered == 0


def test_reconstruct_rejects_bad_input(scene):
    camera = create_camera(fx=500.0, image_size=scene.image_size)
    with pytest.raises(TypeError, match="observations must be Observations"):
        reconstruct([1, 2], [camera] * 8)
    with pytest.raises(ValueError, match=r"num_images=8\); got 2"):
        reconstruct(scene.observations, [camera] * 2)
    with pytest.raises(ValueError, match="threshold_px"):
        reconstruct(scene.observations, [camera] * 8, threshold_px=0.0)
    with pytest.raises(ValueError, match="min_angle_deg must be >= 0; got -1"):
        reconstruct(scene.observations, [camera] * 8, min_angle_deg=-1.0)
    with pytest.raises(ValueError, match="min_pair_points must be >= 6; got 5"):
        reconstruct(scene.observations, [camera] * 8, min_pair_points=5)
    with pytest.raises(TypeError, match="min_register_points must be an int; got float"):
        reconstruct(scene.observations, [camera] * 8, min_register_points=6.0)
    with pytest.raises(ValueError, match="growth must be > 1; got 1"):
        reconstruct(scene.observations, [camera] * 8, growth=1.0)
    with pytest.raises(ValueError, match="loss must be one of"):
        reconstruct(scene.observations, [camera] * 8, loss="squared")

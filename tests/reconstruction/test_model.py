"""Reconstruction: validation of its parts, reprojection errors, repr."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from camgeo.camera import Camera, PinholeModel
from camgeo.observations import Observations
from camgeo.reconstruction.model import Reconstruction
from camgeo.testing import make_scene, project_pinhole


def scene_model(seed=0, noise_px=0.0, **kwargs):
    scene = make_scene(seed, num_points=60, num_cameras=4, noise_px=noise_px)
    model = PinholeModel.from_K(scene.K)
    cameras = [Camera(model, scene.cams_from_world[i], scene.image_size) for i in range(4)]
    return scene, Reconstruction(cameras, scene.points_world, scene.observations, **kwargs)


def test_reconstruction_stores_validated_copies():
    scene, model = scene_model()
    assert len(model.cameras) == model.num_images == 4
    assert isinstance(model.cameras, tuple)
    assert model.num_points == 60
    assert model.points_world.dtype == np.float64
    assert not model.points_world.flags.writeable
    points = np.array(scene.points_world)
    copy = Reconstruction(model.cameras, points, scene.observations)
    points[0] = 99.0
    assert np.array_equal(copy.points_world, scene.points_world)


def test_reconstruction_accepts_a_batched_camera():
    scene = make_scene(1, num_points=20, num_cameras=3)
    batched = Camera(PinholeModel.from_K(scene.K), scene.cams_from_world, scene.image_size)
    model = Reconstruction(batched, scene.points_world, scene.observations)
    assert len(model.cameras) == 3 and all(camera.shape == () for camera in model.cameras)
    assert model.rms < 1e-9


def test_reprojection_errors_match_an_independent_projection():
    scene, model = scene_model(2, noise_px=0.5)
    errors, valid = model.reprojection_errors()
    obs = scene.observations
    points_cam = scene.cams_from_world.apply(scene.points_world)  # (C, P, 3)
    pixels, _ = project_pinhole(points_cam[obs.image_idx, obs.point_idx][:, None, :], scene.K)
    expected = np.linalg.norm(pixels[:, 0] - obs.pixels, axis=-1)
    assert valid.all()
    np.testing.assert_allclose(errors, expected, rtol=0, atol=1e-9)
    assert model.rms == pytest.approx(np.sqrt(np.mean(expected**2)), rel=1e-12)
    # 0.5 px per axis: the RMS distance is about 0.5 * sqrt(2).
    assert 0.5 < model.rms < 0.9


def test_reprojection_errors_mask_points_behind_a_camera():
    scene, model = scene_model(3)
    points = np.array(model.points_world)
    first = int(model.observations.point_idx[0])
    camera = model.cameras[int(model.observations.image_idx[0])]
    # Mirror the point through the camera centre: it lies behind that camera.
    centre = camera.center_world
    points[first] = 2 * centre - points[first]
    moved = dataclasses.replace(model, points_world=points)
    errors, valid = moved.reprojection_errors()
    assert not valid[0] and np.isnan(errors[0])
    assert valid[1:].sum() >= len(valid) - 1 - 4  # at most its other views change
    assert np.isfinite(moved.rms)
    assert "not projectable=" in repr(moved)


def test_reconstruction_repr_names_counts_and_rms():
    _, model = scene_model(4)
    text = repr(model)
    assert text.startswith("Reconstruction(images=4, points=60, observations=")
    assert "mean track length=" in text and "rms=" in text


def test_reconstruction_keeps_colors_and_names():
    colors = np.tile(np.array([[10, 200, 255]]), (60, 1)).astype(np.int64)
    names = [f"img{i}.png" for i in range(4)]
    _, model = scene_model(5, point_colors=colors, image_names=names)
    assert model.point_colors.dtype == np.uint8 and not model.point_colors.flags.writeable
    assert model.point_colors[0].tolist() == [10, 200, 255]
    assert model.image_names == tuple(names)


def test_reconstruction_allows_no_points():
    scene, model = scene_model(6)
    empty = Observations([], [], [], num_points=0, num_images=4)
    cameras_only = Reconstruction(model.cameras, np.zeros((0, 3)), empty)
    assert cameras_only.num_points == 0 and np.isnan(cameras_only.rms)


def test_reconstruction_rejects_wrong_camera_count():
    scene, model = scene_model(7)
    with pytest.raises(ValueError, match="cameras"):
        Reconstruction(model.cameras[:3], scene.points_world, scene.observations)
    with pytest.raises(TypeError, match=r"cameras\[1\]"):
        Reconstruction(
            [model.cameras[0], "camera", *model.cameras[2:]], scene.points_world, scene.observations
        )


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (np.zeros((60, 2)), r"points_world must have shape \(P, 3\)"),
        (np.zeros((59, 3)), "num_points=60 but points_world has P=59"),
        (np.full((60, 3), np.nan), "points_world must be finite"),
    ],
)
def test_reconstruction_rejects_bad_points(points, match):
    scene, model = scene_model(8)
    with pytest.raises(ValueError, match=match):
        Reconstruction(model.cameras, points, scene.observations)


def test_reconstruction_rejects_bad_observations_colors_and_names():
    scene, model = scene_model(9)
    with pytest.raises(TypeError, match="observations"):
        Reconstruction(model.cameras, scene.points_world, [(0, 0, 1.0, 2.0)])
    with pytest.raises(TypeError, match="point_colors"):
        dataclasses.replace(model, point_colors=np.zeros((60, 3)))
    with pytest.raises(ValueError, match="point_colors must have shape"):
        dataclasses.replace(model, point_colors=np.zeros((59, 3), dtype=int))
    with pytest.raises(ValueError, match=r"point_colors must lie in \[0, 255\]"):
        dataclasses.replace(model, point_colors=np.full((60, 3), 256))
    with pytest.raises(ValueError, match="image_names"):
        dataclasses.replace(model, image_names=["a", "b"])
    with pytest.raises(TypeError, match=r"image_names\[2\]"):
        dataclasses.replace(model, image_names=["a", "b", 3, "d"])

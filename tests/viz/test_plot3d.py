"""3D plots of cameras and points: frustum geometry, what is drawn, saving a PNG."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.reconstruction.model import Reconstruction
from camgeo.testing import data_path, make_scene
from camgeo.viz import camera_frustum, plot_cameras, plot_reconstruction, save_figure
from camgeo.viz.plot3d import FRUSTUMS_GID, POINTS_GID


def scene_cameras(num_cameras=5, seed=0):
    scene = make_scene(seed, num_points=80, num_cameras=num_cameras)
    model = PinholeModel([500.0, 500.0, 319.5, 239.5, -0.2, 0.05, 0.0, 0.0])
    cameras = [Camera(model, scene.cams_from_world[i], (640, 480)) for i in range(num_cameras)]
    return scene, cameras


def by_gid(ax, gid):
    return [c for c in ax.collections if c.get_gid() == gid]


def test_camera_frustum_passes_through_the_image_corners():
    _, cameras = scene_cameras()
    camera = cameras[2]
    frustum = camera_frustum(camera, 0.7)
    assert frustum.shape == (5, 3)
    np.testing.assert_allclose(frustum[0], camera.center_world, atol=1e-12)
    corners_cam = camera.cam_from_world.apply(frustum[1:])
    np.testing.assert_allclose(corners_cam[:, 2], 0.7, atol=1e-12)
    pixels, valid = camera.project(frustum[1:])
    assert valid.all()
    np.testing.assert_allclose(
        pixels, [[-0.5, -0.5], [639.5, -0.5], [639.5, 479.5], [-0.5, 479.5]], atol=1e-6
    )


def test_camera_frustum_falls_back_to_a_default_field_of_view():
    no_size = Camera(PinholeModel([500.0, 500.0, 0.0, 0.0]))
    frustum = camera_frustum(no_size, 2.0, default_fov_deg=90.0)
    # 90 degrees across at depth 2: half-width 2, half-height 2 / (4 / 3).
    np.testing.assert_allclose(frustum[1], [-2.0, -1.5, 2.0], atol=1e-12)
    np.testing.assert_allclose(frustum[3], [2.0, 1.5, 2.0], atol=1e-12)
    # A fisheye whose image corners lie beyond 90 degrees: the default, with the image's aspect.
    fisheye = Camera(KannalaBrandtModel([100.0, 100.0, 319.5, 239.5, 0, 0, 0, 0]), None, (640, 480))
    frustum = camera_frustum(fisheye, 1.0, default_fov_deg=90.0)
    np.testing.assert_allclose(frustum[1], [-1.0, -0.75, 1.0], atol=1e-12)
    with pytest.raises(ValueError, match="depth"):
        camera_frustum(no_size, 0.0)
    with pytest.raises(ValueError, match="default_fov_deg"):
        camera_frustum(no_size, 1.0, default_fov_deg=180.0)


def test_plot_cameras_draws_frustums_points_and_labels(tmp_path):
    scene, cameras = scene_cameras()
    ax = plot_cameras(cameras, scene.points_world, labels=True, title="scene")
    ax.figure.canvas.draw()
    (frustums,) = by_gid(ax, FRUSTUMS_GID)
    assert len(frustums.get_segments()) == 8 * 5
    (points,) = by_gid(ax, POINTS_GID)
    assert len(points.get_offsets()) == 80
    assert [text.get_text() for text in ax.texts] == ["0", "1", "2", "3", "4"]
    assert ax.get_title() == "scene"
    # Equal scales: the three axes span the same length.
    spans = [np.ptp(limits) for limits in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-9)
    path = save_figure(tmp_path / "cameras.png", ax.figure)
    image = cv2.imread(str(path))
    assert image is not None and image.shape[:2] == (600, 700)
    assert image.std() > 5  # something is drawn


def test_plot_cameras_colors_points_by_depth_or_as_given():
    scene, cameras = scene_cameras()
    ax = plot_cameras(cameras, scene.points_world)
    (points,) = by_gid(ax, POINTS_GID)
    depth = points.get_array()
    assert depth is not None and len(depth) == 80 and np.ptp(depth) > 0.5
    colors = np.random.default_rng(0).integers(0, 256, (80, 3), dtype=np.uint8)
    ax = plot_cameras(cameras, scene.points_world, point_colors=colors)
    ax.figure.canvas.draw()  # matplotlib lists the colors of 3D points once drawn (depth-sorted)
    (points,) = by_gid(ax, POINTS_GID)
    drawn = points.get_facecolors()[:, :3]
    np.testing.assert_allclose(
        np.unique(drawn, axis=0), np.unique(colors / 255.0, axis=0), atol=1e-9
    )


def test_plot_cameras_draws_into_given_axes_and_without_points():
    _, cameras = scene_cameras(3)
    ax = plot_cameras(cameras[:2], frustum_size=0.5)
    plot_cameras(cameras[2:], ax=ax, camera_color="tab:blue")
    assert len(by_gid(ax, FRUSTUMS_GID)) == 2 and not by_gid(ax, POINTS_GID)


def test_plot_cameras_rejects_bad_arguments():
    scene, cameras = scene_cameras(2)
    with pytest.raises(ValueError, match="labels must have one text per camera"):
        plot_cameras(cameras, labels=["a"])
    with pytest.raises(ValueError, match="frustum_size"):
        plot_cameras(cameras, frustum_size=-1.0)
    with pytest.raises(ValueError, match="points_world"):
        plot_cameras(cameras, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="point_colors"):
        plot_cameras(cameras, scene.points_world, point_colors=np.zeros((3, 3)))
    with pytest.raises(TypeError, match="cameras"):
        plot_cameras(["camera"])


def test_plot_reconstruction_uses_names_and_colors():
    scene, cameras = scene_cameras(4)
    colors = np.full((80, 3), 200, dtype=np.uint8)
    names = [f"view{i}" for i in range(4)]
    model = Reconstruction(cameras, scene.points_world, scene.observations, colors, names)
    ax = plot_reconstruction(model, labels=True)
    assert [text.get_text() for text in ax.texts] == names
    assert ax.get_title().startswith("4 images, 80 points, RMS")
    ax.figure.canvas.draw()
    (points,) = by_gid(ax, POINTS_GID)
    assert len(points.get_facecolors()) == 80
    np.testing.assert_allclose(points.get_facecolors()[:, :3], 200 / 255.0)
    with pytest.raises(TypeError, match="reconstruction"):
        plot_reconstruction(cameras)


@pytest.mark.data("bal-ladybug-49")
def test_plot_reconstruction_of_a_bal_problem(tmp_path):
    from camgeo.io.bal import read_bal

    model = read_bal(data_path("bal-ladybug-49", "problem-49-7776-pre-shrink-1800.txt"))
    ax = plot_reconstruction(model)
    ax.figure.canvas.draw()
    (frustums,) = by_gid(ax, FRUSTUMS_GID)
    assert len(frustums.get_segments()) == 8 * 49
    assert save_figure(tmp_path / "ladybug.png", ax.figure).stat().st_size > 10_000

"""COLMAP's text model: round trips, pycolmap reading camgeo's files and the reverse, bad files."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
from hypothesis import given, settings

from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.camera.colmap import model_from_colmap
from camgeo.io.colmap_model import COLMAP_MODEL_FILES, read_colmap_model, write_colmap_model
from camgeo.observations import Observations
from camgeo.reconstruction.model import Reconstruction
from camgeo.testing import assert_pose_close, make_scene
from camgeo.testing.strategies import poses


def synthetic_model(seed=0, **kwargs):
    """Four images: two share a SIMPLE_RADIAL lens, one OPENCV, one OPENCV_FISHEYE."""
    rng = np.random.default_rng(seed)
    scene = make_scene(rng, num_points=50, num_cameras=4, noise_px=0.5)
    shared = PinholeModel([520.0, 520.0, 319.5, 239.5, -0.08, 0.0, 0.0, 0.0])
    opencv = PinholeModel([510.0, 515.0, 321.0, 238.0, -0.1, 0.02, 1e-3, -5e-4])
    fisheye = KannalaBrandtModel([300.0, 301.0, 320.0, 240.0, 0.05, -0.01, 0.002, 0.0])
    poses = [scene.cams_from_world[i].with_frames(None) for i in range(4)]
    cameras = [
        Camera(model, pose, (640, 480))
        for model, pose in zip((shared, shared, opencv, fisheye), poses, strict=True)
    ]
    defaults = {
        "point_colors": rng.integers(0, 256, (50, 3)),
        "image_names": [f"frame_{i}.jpg" for i in range(4)],
    }
    return Reconstruction(cameras, scene.points_world, scene.observations, **(defaults | kwargs))


def assert_same_model(actual, expected, *, pixel_atol=1e-12, pose_atol=1e-14):
    assert actual.num_images == expected.num_images
    assert actual.num_points == expected.num_points
    for camera, other in zip(actual.cameras, expected.cameras, strict=True):
        assert type(camera.model) is type(other.model)
        assert camera.image_size == other.image_size
        np.testing.assert_allclose(camera.model.params, other.model.params, rtol=1e-15, atol=1e-12)
        assert_pose_close(
            camera.cam_from_world, other.cam_from_world, rot_atol_rad=pose_atol, trans_atol=1e-12
        )
    np.testing.assert_array_equal(actual.points_world, expected.points_world)
    a, b = actual.observations, expected.observations
    np.testing.assert_array_equal(a.point_idx, b.point_idx)
    np.testing.assert_array_equal(a.image_idx, b.image_idx)
    np.testing.assert_allclose(a.pixels, b.pixels, rtol=0, atol=pixel_atol)


def test_colmap_model_round_trip(tmp_path):
    model = synthetic_model(1)
    assert write_colmap_model(tmp_path, model) == tmp_path
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(COLMAP_MODEL_FILES)
    again = read_colmap_model(tmp_path)
    assert_same_model(again, model)
    np.testing.assert_array_equal(again.point_colors, model.point_colors)
    assert again.image_names == model.image_names
    assert again.rms == pytest.approx(model.rms, rel=1e-9)


def test_write_colmap_model_shares_cameras_and_shifts_pixels(tmp_path):
    model = synthetic_model(2)
    write_colmap_model(tmp_path, model)
    cameras = [
        line.split()
        for line in (tmp_path / "cameras.txt").read_text().splitlines()
        if not line.startswith("#")
    ]
    assert [line[1] for line in cameras] == ["SIMPLE_RADIAL", "OPENCV", "OPENCV_FISHEYE"]
    # COLMAP's principal point is camgeo's plus half a pixel.
    assert [float(v) for v in cameras[0][4:]] == [520.0, 320.0, 240.0, -0.08]
    lines = [
        line
        for line in (tmp_path / "images.txt").read_text().splitlines()
        if not line.startswith("#")
    ]
    assert [line.split()[8] for line in lines[0::2]] == ["1", "1", "2", "3"]
    first = np.array(lines[1].split(), dtype=float).reshape(-1, 3)
    point_idx, pixels = model.observations.for_image(0)
    np.testing.assert_allclose(first[:, :2], pixels + 0.5, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(first[:, 2], point_idx + 1)


def test_write_colmap_model_defaults_names_and_colors(tmp_path):
    model = synthetic_model(3, point_colors=None, image_names=None)
    write_colmap_model(tmp_path, model)
    again = read_colmap_model(tmp_path)
    assert again.image_names == tuple(f"image_{i:05d}" for i in range(4))
    assert not again.point_colors.any()


def test_write_colmap_model_refuses_what_colmap_cannot_hold(tmp_path):
    model = synthetic_model(4)
    cameras = list(model.cameras)
    cameras[2] = Camera(cameras[2].model, cameras[2].cam_from_world)
    no_size = Reconstruction(cameras, model.points_world, model.observations)
    with pytest.raises(ValueError, match=r"cameras\[2\] must have an image size"):
        write_colmap_model(tmp_path, no_size)
    cameras[2] = Camera(
        PinholeModel([500.0, 500.0, 320.0, 240.0, 1.5], skew=True), None, (640, 480)
    )
    skewed = Reconstruction(cameras, model.points_world, model.observations)
    with pytest.raises(ValueError, match=r"cameras\[2\]: .*skew"):
        write_colmap_model(tmp_path, skewed)
    named = Reconstruction(
        model.cameras, model.points_world, model.observations, image_names=["a", "b c", "d", "e"]
    )
    with pytest.raises(ValueError, match=r"image_names\[1\] must be non-empty and without"):
        write_colmap_model(tmp_path, named)
    assert not any(tmp_path.iterdir())
    with pytest.raises(TypeError, match="reconstruction"):
        write_colmap_model(tmp_path, "model")
    with pytest.raises(FileNotFoundError, match="folder"):
        write_colmap_model(tmp_path / "missing", model)


HANDWRITTEN = {
    "cameras.txt": "# a comment\n1 SIMPLE_RADIAL 640 480 500 320 240 0.01\n",
    "images.txt": (
        "# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
        "\n"
        "7 2 0 0 0 0.1 0.2 3 1 b.png\n"
        "10.5 20.5 5 30 40 -1\n"
        "3 0.9 0.1 0 0 0.1 0.2 3 1 a.png\n"
        "\n"
    ),
    "points3D.txt": "5 0.1 0.2 0.3 10 20 30 0.5 7 0\n",
}


def write_files(folder, files):
    for name, text in files.items():
        (folder / name).write_text(text)


def test_read_colmap_model_of_a_handwritten_folder(tmp_path):
    write_files(tmp_path, HANDWRITTEN)
    model = read_colmap_model(tmp_path)
    # Images in IMAGE_ID order; the keypoint with POINT3D_ID -1 is no observation.
    assert model.image_names == ("a.png", "b.png")
    assert len(model.observations) == 1
    np.testing.assert_array_equal(model.observations.image_idx, [1])
    np.testing.assert_array_equal(model.observations.pixels, [[10.0, 20.0]])
    np.testing.assert_array_equal(model.cameras[0].model.params[:4], [500, 500, 319.5, 239.5])
    # The quaternion (2, 0, 0, 0) is normalized to the identity.
    np.testing.assert_array_equal(model.cameras[1].cam_from_world.rotation, np.eye(3))
    np.testing.assert_array_equal(model.point_colors, [[10, 20, 30]])


def replaced(name, old, new):
    files = dict(HANDWRITTEN)
    assert old in files[name]
    files[name] = files[name].replace(old, new)
    return name, files


@pytest.mark.parametrize(
    ("name_files", "match"),
    [
        (replaced("cameras.txt", "SIMPLE_RADIAL", "FOV"), "line 2: MODEL must be one of"),
        (replaced("cameras.txt", " 0.01", ""), "line 2: PARAMS: params must have 4 values"),
        (replaced("cameras.txt", "500", "-500"), "line 2: PARAMS: fx must be > 0"),
        (replaced("cameras.txt", "640", "wide"), "line 2: WIDTH must be an integer; got 'wide'"),
        (replaced("images.txt", "3 1 b.png", "3 2 b.png"), "line 3: CAMERA_ID 2 is not in"),
        (replaced("images.txt", "7 2 0 0 0", "7 0 0 0 0"), "line 3: QW QX QY QZ must not all"),
        (replaced("images.txt", "3 1 a.png", "3 1 a b.png"), "line 5: must be IMAGE_ID"),
        (replaced("images.txt", "20.5 5", "20.5 6"), "line 4: POINT3D_ID 6 is not in"),
        (replaced("images.txt", "20.5 5 30", "x 5 30"), "line 4: POINTS2D X Y must be numbers"),
        (replaced("images.txt", "40 -1", "40"), "line 4: POINTS2D must be .* triples"),
        (replaced("points3D.txt", "0.3 10", "nan 10"), "line 1: X Y Z must be finite"),
        (replaced("points3D.txt", "10 20 30", "10 20 300"), r"line 1: R G B must lie in \[0"),
        (replaced("points3D.txt", "7 0", "7 1"), "line 1: TRACK of POINT3D_ID 5 disagrees"),
        (replaced("points3D.txt", "7 0", "8 0"), "line 1: TRACK names IMAGE_ID 8"),
        (replaced("points3D.txt", "7 0", "7"), "line 1: must be POINT3D_ID"),
    ],
)
def test_read_colmap_model_refuses_malformed_files(tmp_path, name_files, match):
    name, files = name_files
    write_files(tmp_path, files)
    with pytest.raises(ValueError, match=rf"{name}: {match}"):
        read_colmap_model(tmp_path)


def test_read_colmap_model_needs_all_three_files(tmp_path):
    write_files(tmp_path, {k: v for k, v in HANDWRITTEN.items() if k != "points3D.txt"})
    with pytest.raises(FileNotFoundError, match="points3D.txt"):
        read_colmap_model(tmp_path)


# pycolmap reads what camgeo writes, and camgeo reads what pycolmap writes ------------------


def pycolmap_or_skip():
    return pytest.importorskip("pycolmap")


@pytest.mark.reference
def test_pycolmap_reads_what_camgeo_writes(tmp_path):
    pycolmap = pycolmap_or_skip()
    model = synthetic_model(5)
    write_colmap_model(tmp_path, model)
    theirs = pycolmap.Reconstruction(str(tmp_path))
    assert theirs.num_images() == 4 and theirs.num_points3D() == 50
    assert theirs.num_cameras() == 3
    obs = model.observations
    for i, image_id in enumerate(sorted(theirs.images)):
        image = theirs.images[image_id]
        assert image.name == model.image_names[i]
        pose = image.cam_from_world()
        np.testing.assert_allclose(
            pose.rotation.matrix(), model.cameras[i].cam_from_world.rotation, atol=1e-14
        )
        np.testing.assert_allclose(
            pose.translation, model.cameras[i].cam_from_world.translation, atol=1e-14
        )
        camera = theirs.cameras[image.camera_id]
        params = model_from_colmap(camera.model.name, camera.params).params
        np.testing.assert_allclose(params, model.cameras[i].model.params, atol=1e-12)
        # COLMAP's projection, less half a pixel, is camgeo's.
        point_idx, pixels = obs.for_image(i)
        mine, valid = model.cameras[i].project(model.points_world[point_idx])
        assert valid.all()
        for j, expected in zip(point_idx.tolist(), mine, strict=True):
            colmap_pixel = image.project_point(model.points_world[j])
            np.testing.assert_allclose(colmap_pixel - 0.5, expected, atol=1e-8)
        seen = [(p.xy, p.point3D_id) for p in image.points2D]
        np.testing.assert_allclose([xy for xy, _ in seen], pixels + 0.5, atol=1e-12)
        assert [pid for _, pid in seen] == (point_idx + 1).tolist()
    lengths = obs.track_lengths()
    for j in range(model.num_points):
        point = theirs.points3D[j + 1]
        np.testing.assert_array_equal(point.xyz, model.points_world[j])
        np.testing.assert_array_equal(point.color, model.point_colors[j])
        assert point.track.length() == lengths[j]


@pytest.mark.reference
def test_camgeo_reads_what_pycolmap_writes(tmp_path):
    pycolmap = pycolmap_or_skip()
    model = synthetic_model(6)
    (tmp_path / "camgeo").mkdir()
    (tmp_path / "pycolmap").mkdir()
    write_colmap_model(tmp_path / "camgeo", model)
    theirs = pycolmap.Reconstruction(str(tmp_path / "camgeo"))
    theirs.write_text(str(tmp_path / "pycolmap"))
    again = read_colmap_model(tmp_path / "pycolmap")
    # pycolmap writes 17 significant digits: exact to float64; its quaternions are
    # normalized again, so the rotations agree to rounding.
    assert_same_model(again, model, pose_atol=1e-13)
    np.testing.assert_array_equal(again.point_colors, model.point_colors)
    assert again.image_names == model.image_names


@settings(max_examples=40, deadline=None)
@given(cam_from_world=poses())
def test_colmap_round_trip_keeps_any_pose(cam_from_world):
    camera = Camera(PinholeModel([450.0, 460.0, 320.0, 240.0]), cam_from_world, (640, 480))
    point = cam_from_world.inverse().apply(np.array([[0.1, -0.2, 3.0]]))
    pixel, _ = camera.project(point)
    model = Reconstruction([camera], point, Observations([0], [0], pixel, num_images=1))
    with tempfile.TemporaryDirectory() as folder:
        again = read_colmap_model(write_colmap_model(folder, model))
    assert_pose_close(
        again.cameras[0].cam_from_world, cam_from_world, rot_atol_rad=1e-12, trans_atol=1e-12
    )
    assert again.rms < 1e-6


def _listing(folder):
    return {path.name: path.read_bytes() for path in folder.iterdir()}


@pytest.mark.parametrize("fail_at", range(len(COLMAP_MODEL_FILES) + 1))
def test_write_colmap_model_keeps_the_old_model_on_a_full_disk(tmp_path, monkeypatch, fail_at):
    """Issue 14 (B5): a full disk after the k-th file left a mixture of old and new files.

    The writer fails with ENOSPC on its file number ``fail_at`` (half written),
    or, for ``fail_at == 3``, in the rename that swaps the new folder in; the
    old model must read back unchanged and no temporary folder may be left.
    """
    import errno
    import os

    from camgeo.io import colmap_model

    folder = tmp_path / "sparse"
    folder.mkdir()
    old = synthetic_model(1)
    write_colmap_model(folder, old)
    before = _listing(folder)
    real_write, real_rename = colmap_model.write_text_atomic, os.rename
    calls = []

    def full_disk(path, text, **kwargs):
        calls.append(path)
        if len(calls) > fail_at:
            with open(path, "w", encoding="utf-8") as file:
                file.write(text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device", os.fspath(path))
        return real_write(path, text, **kwargs)

    def failing_rename(source, destination):
        if os.path.basename(os.fspath(source)).startswith(".sparse.new-"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_rename(source, destination)

    monkeypatch.setattr(colmap_model, "write_text_atomic", full_disk)
    monkeypatch.setattr(os, "rename", failing_rename)
    with pytest.raises(OSError, match="No space left"):
        write_colmap_model(folder, synthetic_model(2))
    assert _listing(folder) == before
    assert sorted(path.name for path in tmp_path.iterdir()) == ["sparse"]
    assert_same_model(read_colmap_model(folder), old)


def test_write_colmap_model_replaces_the_whole_model_and_keeps_other_files(tmp_path):
    """Stale rigs, frames and binary files go with the old model; other entries stay."""
    folder = tmp_path / "model"
    folder.mkdir()
    write_colmap_model(folder, synthetic_model(1))
    for name in ("rigs.txt", "frames.txt", "cameras.bin", "images.bin", "points3D.bin"):
        (folder / name).write_text("stale")
    (folder / "notes.md").write_text("keep me")
    (folder / "images").mkdir()
    (folder / "images" / "a.jpg").write_bytes(b"jpg")
    folder.chmod(0o750)
    new = synthetic_model(2)
    assert write_colmap_model(folder, new) == folder
    assert sorted(path.name for path in folder.iterdir()) == sorted(
        [*COLMAP_MODEL_FILES, "notes.md", "images"]
    )
    assert (folder / "notes.md").read_text() == "keep me"
    assert (folder / "images" / "a.jpg").read_bytes() == b"jpg"
    assert folder.stat().st_mode & 0o777 == 0o750
    assert sorted(path.name for path in tmp_path.iterdir()) == ["model"]
    assert_same_model(read_colmap_model(folder), new)

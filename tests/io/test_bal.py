"""BAL files: camgeo's conversion against BAL's own formula, round trips, malformed files."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.io.bal import read_bal, write_bal
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.reconstruction.model import Reconstruction
from camgeo.testing import assert_pose_close, data_path, make_scene
from camgeo.testing.strategies import poses

BAL_FILES = {
    "problem-49-7776-pre-shrink-1800.txt": (49, 1800, 10863),
    "problem-49-7776-pre.txt": (49, 7776, 31843),
}


def bal_residuals(path):
    """BAL's residuals by its own formula, parsed independently of camgeo's reader.

    ``P = R(r) X + t``, ``p = -P.xy / P.z``, ``pixel = f (1 + k1 |p|^2 + k2 |p|^4) p``;
    returns (predicted pixels (M, 2), observed (M, 2), P.z (M,)) in BAL's image frame.
    """
    tokens = np.array(open(path).read().split()[3:], dtype=np.float64)
    with open(path) as file:
        num_cameras, num_points, num_observations = map(int, file.readline().split())
    table = tokens[: 4 * num_observations].reshape(-1, 4)
    params = tokens[4 * num_observations : 4 * num_observations + 9 * num_cameras].reshape(-1, 9)
    points = tokens[4 * num_observations + 9 * num_cameras :].reshape(num_points, 3)
    cam, point = table[:, 0].astype(int), table[:, 1].astype(int)
    rvec, t, f, k1, k2 = (
        params[cam, :3],
        params[cam, 3:6],
        params[cam, 6],
        params[cam, 7],
        params[cam, 8],
    )
    # Rodrigues' formula, written out here rather than through camgeo.
    angle = np.linalg.norm(rvec, axis=-1, keepdims=True)
    axis = rvec / angle
    X = points[point]
    cos, sin = np.cos(angle), np.sin(angle)
    P = (
        X * cos
        + np.cross(axis, X) * sin
        + axis * np.sum(axis * X, axis=-1, keepdims=True) * (1 - cos)
    ) + t
    p = -P[:, :2] / P[:, 2:3]
    r2 = np.sum(p**2, axis=-1)
    predicted = (f * (1 + k1 * r2 + k2 * r2**2))[:, None] * p
    return predicted, table[:, 2:], P[:, 2]


@pytest.mark.data("bal-ladybug-49")
@pytest.mark.parametrize("name", sorted(BAL_FILES))
def test_read_bal_reproduces_bal_residuals(name):
    path = data_path("bal-ladybug-49", name)
    model = read_bal(path)
    num_cameras, num_points, num_observations = BAL_FILES[name]
    assert (model.num_images, model.num_points, len(model.observations)) == BAL_FILES[name]
    assert all(camera.image_size is None for camera in model.cameras)
    predicted, observed, depth = bal_residuals(path)
    obs = model.observations
    pixels = np.full((len(obs), 2), np.nan)
    valid = np.zeros(len(obs), dtype=bool)
    for i, camera in enumerate(model.cameras):
        rows = np.flatnonzero(obs.image_idx == i)
        pixels[rows], valid[rows] = camera.project(model.points_world[obs.point_idx[rows]])
    # camgeo's pixel (u, v) is BAL's (x, -y); its observations are BAL's with y negated.
    np.testing.assert_array_equal(obs.pixels, observed * [1.0, -1.0])
    # A point is projectable exactly when it lies in front of the BAL camera (P.z < 0).
    np.testing.assert_array_equal(valid, depth < 0)
    np.testing.assert_allclose(pixels[valid] * [1.0, -1.0], predicted[valid], rtol=0, atol=1e-9)
    errors, error_valid = model.reprojection_errors()
    np.testing.assert_array_equal(error_valid, valid)
    bal_errors = np.linalg.norm(predicted - observed, axis=-1)
    np.testing.assert_allclose(errors[valid], bal_errors[valid], rtol=1e-12, atol=1e-9)
    assert model.rms == pytest.approx(np.sqrt(np.mean(bal_errors[valid] ** 2)), rel=1e-12)


@pytest.mark.data("bal-ladybug-49")
def test_bal_round_trip_of_a_real_file(tmp_path):
    model = read_bal(data_path("bal-ladybug-49", "problem-49-7776-pre-shrink-1800.txt"))
    write_bal(tmp_path / "copy.txt", model)
    again = read_bal(tmp_path / "copy.txt")
    assert again.observations == model.observations
    np.testing.assert_array_equal(again.points_world, model.points_world)
    for camera, other in zip(model.cameras, again.cameras, strict=True):
        np.testing.assert_allclose(other.model.params, camera.model.params, rtol=1e-15, atol=0)
        np.testing.assert_allclose(
            other.cam_from_world.matrix(), camera.cam_from_world.matrix(), rtol=0, atol=1e-12
        )


def synthetic_bal_model(seed=0):
    rng = np.random.default_rng(seed)
    scene = make_scene(rng, num_points=40, num_cameras=5, noise_px=0.3)
    cameras = []
    for i in range(5):
        f, k1, k2 = rng.uniform(400, 900), rng.uniform(-0.2, 0.1), rng.uniform(-0.05, 0.05)
        model = PinholeModel([f, f, 0.0, 0.0, k1, k2, 0.0, 0.0], num_distortion=4)
        cameras.append(Camera(model, scene.cams_from_world[i].with_frames(None)))
    return Reconstruction(cameras, scene.points_world, scene.observations)


def test_write_then_read_bal_recovers_a_synthetic_model(tmp_path):
    model = synthetic_bal_model(1)
    path = write_bal(tmp_path / "problem.txt", model)
    again = read_bal(path)
    assert again.observations == model.observations
    np.testing.assert_array_equal(again.points_world, model.points_world)
    for camera, other in zip(model.cameras, again.cameras, strict=True):
        np.testing.assert_array_equal(other.model.params, camera.model.params)
        assert_pose_close(
            other.cam_from_world, camera.cam_from_world, rot_atol_rad=1e-14, trans_atol=1e-12
        )
    assert again.rms == pytest.approx(model.rms, rel=1e-10)


def test_write_bal_flips_y_and_z_of_the_camera(tmp_path):
    """A camera at the origin looking along +z (OpenCV) is BAL's rotation by pi about x."""
    model = PinholeModel([500.0, 500.0, 0.0, 0.0], num_distortion=0)
    camera = Camera(model)
    point = np.array([[0.2, 0.1, 4.0]])
    pixel, _ = camera.project(point)
    obs_model = Reconstruction([camera], point, Observations([0], [0], pixel, num_images=1))
    write_bal(tmp_path / "one.txt", obs_model)
    numbers = (tmp_path / "one.txt").read_text().split()
    rvec = np.array(numbers[7:10], dtype=float)
    np.testing.assert_allclose(so3.exp(rvec), np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    # BAL's y is up: the observation's y is -v.
    assert float(numbers[5]) == pixel[0, 0] and float(numbers[6]) == -pixel[0, 1]


@pytest.mark.parametrize(
    ("model", "match"),
    [
        (PinholeModel([500.0, 501.0, 0.0, 0.0], num_distortion=0), "fx = 500.0 != fy = 501.0"),
        (PinholeModel([500.0, 500.0, 319.5, 0.0], num_distortion=0), "cx = 319.5"),
        (PinholeModel([500.0, 500.0, 0.0, 0.0, 0.1, 0.0, 1e-3, 0.0]), "p1 = 0.001"),
        (
            PinholeModel([500.0, 500.0, 0, 0, 0.1, 0.0, 0.0, 0.0, 0.01], num_distortion=5),
            "k3 = 0.01",
        ),
        (PinholeModel([500.0, 500.0, 0.0, 0.0, 2.0], skew=True), "skew = 2.0"),
        (KannalaBrandtModel([500.0, 500.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]), "KannalaBrandtModel"),
    ],
)
def test_write_bal_refuses_cameras_bal_cannot_hold(tmp_path, model, match):
    good = synthetic_bal_model(2)
    cameras = list(good.cameras)
    cameras[3] = Camera(model, cameras[3].cam_from_world)
    bad = Reconstruction(cameras, good.points_world, good.observations)
    target = tmp_path / "problem.txt"
    target.write_text("old")
    with pytest.raises(ValueError, match=rf"cameras\[3\] cannot be written to BAL.*{match}"):
        write_bal(target, bad)
    assert target.read_text() == "old"


def test_write_bal_rejects_a_non_reconstruction(tmp_path):
    with pytest.raises(TypeError, match="reconstruction"):
        write_bal(tmp_path / "x.txt", [1, 2, 3])


SMALL = """2 2 3
0 0 -10.5 20.25
1 0 3.0 4.0
1 1 5.0 6.0
0.01
0.02
0.03
0.1
0.2
-5.0
500.0
-0.1
0.01
0.0
0.0
0.0
0.0
0.0
-5.0
600.0
0.0
0.0
1.0
2.0
3.0
-1.0
-2.0
-3.0
"""


def test_read_bal_of_a_small_file(tmp_path):
    path = tmp_path / "small.txt"
    path.write_text(SMALL)
    model = read_bal(path)
    assert (model.num_images, model.num_points, len(model.observations)) == (2, 2, 3)
    np.testing.assert_array_equal(model.observations.pixels, [[-10.5, -20.25], [3, -4], [5, -6]])
    np.testing.assert_array_equal(model.observations.image_idx, [0, 1, 1])
    np.testing.assert_array_equal(model.cameras[1].model.params, [600, 600, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(model.cameras[0].model.params[4:6], [-0.1, 0.01])
    # Camera 1 has r = 0, t = (0, 0, -5): OpenCV's camera frame is BAL's with y, z flipped.
    assert_pose_close(
        model.cameras[1].cam_from_world,
        Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 5.0]),
        rot_atol_rad=0,
        trans_atol=0,
    )


def replace_line(text, line, new):
    lines = text.splitlines()
    lines[line - 1] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "line 1: the header is missing num_cameras"),
        ("2 x 3\n", "line 1: header num_points must be a non-negative integer; got 'x'"),
        (SMALL.rsplit("\n", 3)[0] + "\n", r"line 27: the file ends early: point 1 Y is missing"),
        (SMALL + "7.0\n", "line 29: unexpected value '7.0' after the last point"),
        (
            replace_line(SMALL, 3, "1 0 3.0 abc"),
            "line 3: observation 1 y must be a number; got 'abc'",
        ),
        (replace_line(SMALL, 11, "nan"), "line 11: camera 0 f must be finite; got 'nan'"),
        (
            replace_line(SMALL, 4, "2 1 5.0 6.0"),
            r"line 4: observation 2 camera_index must be an integer in \[0, 2\); got '2'",
        ),
        (
            replace_line(SMALL, 2, "0 0.5 -10.5 20.25"),
            r"line 2: observation 0 point_index must be an integer in \[0, 2\); got '0.5'",
        ),
        (replace_line(SMALL, 20, "-600.0"), "line 20: camera 1 f must be > 0; got '-600.0'"),
        (
            replace_line(SMALL, 4, "1 0 5.0 6.0"),
            "observations: .*must not repeat a \\(point, image\\) pair",
        ),
    ],
)
def test_read_bal_refuses_malformed_files(tmp_path, text, match):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"bad\.txt: {match}"):
        read_bal(path)


@settings(max_examples=40, deadline=None)
@given(cam_from_world=poses())
def test_bal_round_trip_keeps_any_pose(cam_from_world):
    """Edge angles included: BAL's rotation is diag(1, -1, -1) @ R, so R = I becomes a
    rotation by pi and a rotation by pi about x becomes the identity."""
    camera = Camera(PinholeModel([450.0, 450.0, 0.0, 0.0, -0.1, 0.02, 0.0, 0.0]), cam_from_world)
    point = cam_from_world.inverse().apply(np.array([[0.1, -0.2, 3.0]]))
    pixel, _ = camera.project(point)
    model = Reconstruction([camera], point, Observations([0], [0], pixel, num_images=1))
    with tempfile.TemporaryDirectory() as folder:
        again = read_bal(write_bal(Path(folder) / "one.txt", model))
    assert_pose_close(
        again.cameras[0].cam_from_world, cam_from_world, rot_atol_rad=1e-12, trans_atol=1e-9
    )
    assert again.rms < 1e-6

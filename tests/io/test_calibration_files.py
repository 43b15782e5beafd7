"""Calibration files: OpenCV's FileStorage layout and camgeo's JSON, both ways."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from camgeo.camera import Camera, create_camera
from camgeo.camera.models.pinhole import DISTORTION_NAMES
from camgeo.io import CalibrationFile, load_camera, save_camera
from camgeo.lie.se3 import Pose
from camgeo.testing import data_path

SUFFIXES = (".yml", ".yaml", ".xml", ".json")
OPENCV_SUFFIXES = (".yml", ".yaml", ".xml")


def _coefficients(rng, count):
    # Values with full 53-bit mantissas, so that any loss of precision shows.
    return rng.uniform(-0.3, 0.3, count)


def _pinhole(rng, count, *, size=(640, 480)):
    return create_camera(
        "pinhole",
        fx=rng.uniform(300, 900),
        fy=rng.uniform(300, 900),
        cx=rng.uniform(300, 340),
        cy=rng.uniform(220, 260),
        distortion=_coefficients(rng, count),
        image_size=size,
    )


def _fisheye(rng, *, skew=None):
    return create_camera(
        "kannala_brandt",
        fx=rng.uniform(200, 400),
        fy=rng.uniform(200, 400),
        cx=rng.uniform(300, 340),
        cy=rng.uniform(220, 260),
        distortion=rng.uniform(-0.05, 0.05, 4),
        skew=skew,
        image_size=(640, 480),
    )


def _assert_same_camera(loaded: Camera, camera: Camera):
    assert type(loaded.model) is type(camera.model)
    assert loaded.model.param_names == camera.model.param_names
    assert loaded.image_size == camera.image_size
    # Exact to float64: both writers keep every bit.
    np.testing.assert_array_equal(np.asarray(loaded.model.params), np.asarray(camera.model.params))
    np.testing.assert_array_equal(
        np.asarray(loaded.cam_from_world.rotation), np.asarray(camera.cam_from_world.rotation)
    )
    np.testing.assert_array_equal(
        np.asarray(loaded.cam_from_world.translation),
        np.asarray(camera.cam_from_world.translation),
    )


# Round trips ---------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("count", [0, 4, 5, 8, 12, 14])
def test_pinhole_round_trip_is_exact(tmp_path, rng, suffix, count):
    camera = _pinhole(rng, count)
    path = save_camera(tmp_path / f"camera{suffix}", camera, rms_px=rng.uniform(0.1, 0.5))
    loaded = load_camera(path)
    assert isinstance(loaded, CalibrationFile)
    _assert_same_camera(loaded.camera, camera)
    assert loaded.camera.model.param_names[4:] == DISTORTION_NAMES[:count]


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("skew", [None, 0.7])
def test_kannala_brandt_round_trip_is_exact(tmp_path, rng, suffix, skew):
    camera = _fisheye(rng, skew=skew)
    loaded = load_camera(save_camera(tmp_path / f"fish{suffix}", camera))
    _assert_same_camera(loaded.camera, camera)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_extras_poses_and_errors_round_trip(tmp_path, rng, suffix):
    pose = Pose.from_rvec_tvec(rng.normal(size=3), rng.normal(size=3))
    camera = Camera(_pinhole(rng, 5).model, pose, (1280, 720))
    views = Pose.from_rvec_tvec(rng.normal(size=(6, 3)), rng.normal(size=(6, 3)))
    per_view = rng.uniform(0.1, 0.4, 6)
    rms = float(rng.uniform(0.1, 0.4))
    extra = {"info": "the left camera of the rig", "flags": 14, "square_size": 0.025}
    path = save_camera(
        tmp_path / f"rig{suffix}",
        camera,
        rms_px=rms,
        rms_per_view_px=per_view,
        cams_from_target=views,
        extra=extra,
    )
    loaded = load_camera(path)
    _assert_same_camera(loaded.camera, camera)
    assert loaded.rms_px == rms
    np.testing.assert_array_equal(loaded.rms_per_view_px, per_view)
    assert loaded.cams_from_target.shape == (6,)
    assert loaded.cams_from_target.frames == ("cam", "target")
    # OpenCV's layout holds rotation vectors: equal to rounding of Rodrigues; JSON is exact.
    tol = 0 if suffix == ".json" else 1e-14
    np.testing.assert_allclose(loaded.cams_from_target.rotation, views.rotation, rtol=0, atol=tol)
    np.testing.assert_allclose(
        loaded.cams_from_target.translation, views.translation, rtol=0, atol=tol
    )
    assert loaded.extra == extra
    assert loaded.path == path


def test_opencv_extras_keep_their_types(tmp_path, rng):
    extra = {"grid": np.arange(6.0).reshape(2, 3), "label": "1.5", "count": 7, "scale": 0.5}
    loaded = load_camera(save_camera(tmp_path / "e.yml", _pinhole(rng, 4), extra=extra)).extra
    np.testing.assert_array_equal(loaded.pop("grid"), extra.pop("grid"))
    assert loaded == extra


def test_opencv_json_is_read_as_opencv_layout(tmp_path, rng):
    # cv2.FileStorage's own JSON (a .json file with camera_matrix, no camgeo "format").
    camera = _pinhole(rng, 5)
    K, dist, *_ = camera.to_opencv()
    path = tmp_path / "opencv.json"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", K)
    storage.write("distortion_coefficients", dist.reshape(1, -1))
    storage.release()
    _assert_same_camera(load_camera(path).camera, camera)


def test_torch_camera_is_written_from_its_values(tmp_path, rng):
    torch = pytest.importorskip("torch")
    camera = _pinhole(rng, 5)
    torch_camera = Camera(camera.model.with_params(torch.asarray(camera.model.params)))
    loaded = load_camera(save_camera(tmp_path / "t.json", torch_camera)).camera
    np.testing.assert_array_equal(loaded.model.params, camera.model.params)


# OpenCV reads what camgeo writes, and back --------------------------------------------


@pytest.mark.parametrize("suffix", OPENCV_SUFFIXES)
@pytest.mark.parametrize("fisheye", [False, True])
def test_opencv_reads_what_camgeo_writes(tmp_path, rng, suffix, fisheye):
    camera = _fisheye(rng) if fisheye else _pinhole(rng, 8)
    path = save_camera(tmp_path / f"camera{suffix}", camera, rms_px=0.125)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K, dist, _, _, size = camera.to_opencv()
    np.testing.assert_array_equal(storage.getNode("camera_matrix").mat(), K)
    np.testing.assert_array_equal(storage.getNode("distortion_coefficients").mat().ravel(), dist)
    assert (storage.getNode("image_width").real(), storage.getNode("image_height").real()) == size
    assert storage.getNode("avg_reprojection_error").real() == 0.125
    assert int(storage.getNode("fisheye_model").real()) == int(fisheye)
    storage.release()


def test_yaml_has_opencv_header(tmp_path, rng):
    text = save_camera(tmp_path / "c.yml", _pinhole(rng, 5)).read_text()
    assert text.startswith("%YAML:1.0\n---\n")
    assert "camera_matrix: !!opencv-matrix" in text


@pytest.mark.parametrize("suffix", OPENCV_SUFFIXES)
def test_camgeo_reads_what_opencv_writes(tmp_path, rng, suffix):
    K = np.array([[612.25, 0.0, 321.125], [0.0, 611.0625, 238.875], [0.0, 0.0, 1.0]])
    dist = _coefficients(rng, 5).reshape(1, 5)
    path = tmp_path / f"opencv{suffix}"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("calibration_time", "today")
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", K)
    storage.write("distortion_coefficients", dist)
    storage.write("avg_reprojection_error", 0.2)
    storage.release()
    loaded = load_camera(path)
    expected = Camera.from_opencv(K, dist, image_size=(640, 480))
    _assert_same_camera(loaded.camera, expected)
    assert loaded.rms_px == 0.2
    assert loaded.extra == {"calibration_time": "today"}


def test_opencv_fisheye_tutorial_marker_is_read(tmp_path, rng):
    # OpenCV's calibration tutorial writes ``fisheye_model: 1`` and no distortion_model.
    camera = _fisheye(rng)
    K, dist, *_ = camera.to_opencv()
    path = tmp_path / "fisheye.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("fisheye_model", 1)
    storage.write("camera_matrix", K)
    storage.write("distortion_coefficients", dist.reshape(4, 1))
    storage.release()
    _assert_same_camera(load_camera(path).camera, camera)


@pytest.mark.data("opencv-charuco")
def test_opencv_tutorial_file_loads():
    loaded = load_camera(data_path("opencv-charuco", "tutorial_camera_charuco.yml"))
    camera = loaded.camera
    assert camera.image_size == (640, 480)
    assert camera.model.param_names == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    expected = [
        4.5251072219637672e02,
        4.5676707935146891e02,
        3.1770297317353277e02,
        2.7775155919135995e02,
        1.2136925618707872e-01,
        -1.0854664722560681e00,
        1.1786843796668460e-04,
        -4.6240686046485508e-04,
        2.9542589406810080e00,
    ]
    np.testing.assert_array_equal(camera.model.params, expected)
    assert loaded.rms_px == 1.8234905535936044e-01
    assert loaded.extra["flags"] == 0
    assert loaded.extra["info"].startswith("The camera calibration parameters")


# Malformed files -------------------------------------------------------------------------


_GOOD_YAML = """%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.1, -0.2, 0., 0., 0.05 ]
"""

_K_3x2 = """camera_matrix: !!opencv-matrix
   rows: 3
   cols: 2
   dt: d
   data: [ 500., 0., 0., 500., 0., 0. ]
"""


def _without(text, field, rows=5):
    lines = text.splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.startswith(field))
    return "".join(lines[:start] + lines[start + rows :])


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (_without(_GOOD_YAML, "camera_matrix"), r"bad\.yml: camera_matrix is missing"),
        (
            _without(_GOOD_YAML, "camera_matrix") + _K_3x2,
            r"bad\.yml: camera_matrix must be a 3x3 matrix; got 3x2",
        ),
        (
            _GOOD_YAML.replace("500., 0., 320.", "-500., 0., 320."),
            r"bad\.yml: camera_matrix\[0, 0\] \(fx\) must be > 0",
        ),
        (
            _GOOD_YAML.replace("cols: 5", "cols: 3").replace("0.1, -0.2, 0., 0., 0.05", "1, 2, 3"),
            r"bad\.yml: distortion_coefficients must hold 0, 4, 5, 8, 12, 14 coefficients",
        ),
        (
            _without(_GOOD_YAML, "camera_matrix") + 'camera_matrix: "not a matrix"\n',
            r"bad\.yml: camera_matrix must be a numeric matrix; got a string",
        ),
        (
            _GOOD_YAML.replace("500., 0., 320.", "a, 0., 320."),
            r"bad\.yml: camera_matrix must be a numeric matrix; its data hold a non-numeric value",
        ),
        (
            _GOOD_YAML.replace("0., 0., 1. ]", "0., 0. ]"),
            r"bad\.yml: camera_matrix must be a numeric matrix; rows x cols = 3x3 needs 9 values "
            r"but its data hold 8",
        ),
        (
            _GOOD_YAML.replace("image_width: 640", "image_width: wide"),
            r"bad\.yml: image_width must be a positive integer; got 'wide'",
        ),
        (
            _GOOD_YAML.replace("image_height: 480\n", ""),
            r"bad\.yml: image_height is missing",
        ),
        (
            _GOOD_YAML + "distortion_model: polynomial\n",
            r"bad\.yml: distortion_model must be one of .*; got 'polynomial'",
        ),
        (
            _GOOD_YAML + "distortion_model: fisheye\n",
            r"bad\.yml: distortion_coefficients must hold 4 coefficients for the "
            r"'kannala_brandt' model; got 5",
        ),
        (
            _GOOD_YAML + "distortion_model: pinhole\nfisheye_model: 1\n",
            r"bad\.yml: fisheye_model is 1 but distortion_model says 'pinhole'",
        ),
        (
            _GOOD_YAML[: _GOOD_YAML.index("data: [ 0.1")] + "data: [ 0.1, -0.2,",
            r"bad\.yml: not a readable OpenCV FileStorage file",
        ),
        ("", r"bad\.yml: "),
    ],
    ids=[
        "missing",
        "shape",
        "focal",
        "count",
        "string",
        "non-numeric-data",
        "data-count",
        "non-numeric-size",
        "missing-height",
        "unknown-model",
        "fisheye-count",
        "markers-disagree",
        "truncated",
        "empty",
    ],
)
def test_malformed_opencv_files_are_refused(tmp_path, text, pattern):
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(ValueError, match=pattern):
        load_camera(path)


def test_good_yaml_fixture_loads(tmp_path):
    # The malformed cases above are each one edit away from this file.
    path = tmp_path / "good.yml"
    path.write_text(_GOOD_YAML)
    camera = load_camera(path).camera
    assert camera.model.param_names[4:] == ("k1", "k2", "p1", "p2", "k3")
    assert camera.image_size == (640, 480)


def _good_json():
    return {
        "format": "camgeo.camera",
        "version": 1,
        "model": "pinhole",
        "image_size": [640, 480],
        "params": {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0},
    }


def _edited(**changes):
    document = _good_json()
    for key, value in changes.items():
        if value is None:
            del document[key]
        else:
            document[key] = value
    return json.dumps(document)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (_edited(params=None), r"bad\.json: params is missing"),
        (_edited(model=None), r"bad\.json: model is missing"),
        (_edited(model="polynomial"), r"bad\.json: model must be one of .*; got 'polynomial'"),
        (
            _edited(params={"fx": "big", "fy": 1.0, "cx": 0.0, "cy": 0.0}),
            r"bad\.json: params\.fx must be a number; got 'big'",
        ),
        (
            _edited(params={"fx": 0.0, "fy": 1.0, "cx": 0.0, "cy": 0.0}),
            r"bad\.json: fx must be > 0; got 0",
        ),
        (
            _edited(params={"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0, "k1": 0.1}),
            r"bad\.json: params must hold 0, 4, 5, 8, 12 or 14 distortion coefficients; got 1",
        ),
        (
            _edited(params={"fy": 1.0, "fx": 1.0, "cx": 0.0, "cy": 0.0}),
            r"bad\.json: params must be fx, fy, cx, cy for the 'pinhole' model",
        ),
        (
            _edited(params={"fx": 500.0, "cx": 320.0, "cy": 240.0}),
            r"bad\.json: params\.fy is missing \(the 'pinhole' model needs fx, fy, cx, cy\)",
        ),
        (
            _edited(params={"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0, "zz": 1.0}),
            r"bad\.json: params\.zz is not a parameter of the 'pinhole' model",
        ),
        (
            _edited(params={"fx": 500.0, "fy": 500.0, "cx": 5000.0, "cy": 240.0}),
            r"bad\.json: cx must lie in the image, \[-0\.5, 639\.5\] for width 640; got 5000",
        ),
        (_edited(image_size=[640]), r"bad\.json: image_size must be \[width, height\]"),
        (
            _edited(cam_from_world={"rotation": [[1, 0], [0, 1]], "translation": [0, 0, 0]}),
            r"bad\.json: cam_from_world\.rotation must have shape 3x3; got 2x2",
        ),
        (_edited(format="other"), r"bad\.json: format must be 'camgeo.camera'"),
        (_edited(colour="red"), r"bad\.json: colour is not a field of the layout"),
        (_edited()[:-20], r"bad\.json: not valid JSON"),
        ("[1, 2]", r"bad\.json: must hold a JSON object"),
    ],
    ids=[
        "missing-params",
        "missing-model",
        "unknown-model",
        "non-numeric",
        "focal",
        "count",
        "order",
        "missing-fy",
        "unknown-param",
        "principal-point",
        "size",
        "pose-shape",
        "format",
        "unknown-field",
        "truncated",
        "not-object",
    ],
)
def test_malformed_json_files_are_refused(tmp_path, text, pattern):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=pattern):
        load_camera(path)


def test_load_camera_validates_as_create_camera_does(tmp_path):
    """Issue 14: cx = 5000 in a 640 x 480 image loaded, though create_camera refuses it."""
    with pytest.raises(ValueError, match="cx must lie in the image") as created:
        create_camera(fx=500.0, cx=5000.0, cy=240.0, image_size=(640, 480))
    path = tmp_path / "bad.json"
    path.write_text(_edited(params={"fx": 500.0, "fy": 500.0, "cx": 5000.0, "cy": 240.0}))
    with pytest.raises(ValueError) as loaded:
        load_camera(path)
    assert str(loaded.value) == f"{path}: {created.value}"


def test_good_json_fixture_loads(tmp_path):
    path = tmp_path / "good.json"
    path.write_text(_edited())
    camera = load_camera(path).camera
    assert camera.model.param_names == ("fx", "fy", "cx", "cy")
    assert camera.image_size == (640, 480)


# Saving: contracts and atomicity ------------------------------------------------------


def test_bad_arguments_are_refused(tmp_path, rng):
    camera = _pinhole(rng, 5)
    with pytest.raises(ValueError, match="path must end in one of"):
        save_camera(tmp_path / "camera.txt", camera)
    with pytest.raises(ValueError, match="path must end in one of"):
        load_camera(tmp_path / "camera.txt")
    with pytest.raises(TypeError, match="camera must be a Camera"):
        save_camera(tmp_path / "camera.yml", camera.model)
    with pytest.raises(ValueError, match="rms_px must be finite and >= 0"):
        save_camera(tmp_path / "camera.yml", camera, rms_px=float("nan"))
    with pytest.raises(ValueError, match="extra must not reuse the layout's field 'camera_matrix'"):
        save_camera(tmp_path / "camera.yml", camera, extra={"camera_matrix": 1})
    batched = Camera(camera.model.with_params(np.stack([camera.model.params] * 2)))
    with pytest.raises(ValueError, match="camera must be unbatched; got shape"):
        save_camera(tmp_path / "camera.json", batched)
    (tmp_path / "binary.yml").write_bytes(b"\xff\xfe\x00camera")
    with pytest.raises(ValueError, match=r"binary\.yml: not a text file"):
        load_camera(tmp_path / "binary.yml")
    (tmp_path / "binary.yml").unlink()
    # A skewed pinhole camera keeps its skew in K[0, 1] (which OpenCV's pinhole functions ignore).
    skewed = create_camera(fx=500.0, skew=0.5, distortion=[0.1, 0.0, 0.0, 0.0], image_size=(64, 48))
    for suffix in (".json", ".yml"):
        loaded = load_camera(save_camera(tmp_path / f"skew{suffix}", skewed)).camera
        _assert_same_camera(loaded, skewed)
        assert loaded.model.param_names[:5] == ("fx", "fy", "cx", "cy", "skew")
    assert not list(tmp_path.glob("camera.*"))


def test_failed_write_leaves_the_old_file_intact(tmp_path, rng):
    path = save_camera(tmp_path / "camera.json", _pinhole(rng, 5), rms_px=0.25)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="extra must hold JSON values"):
        save_camera(path, _pinhole(rng, 8), extra={"bad": float("nan")})
    with pytest.raises(TypeError, match="extra\\['bad'\\] must be a str, a number"):
        save_camera(path.with_suffix(".yml"), _pinhole(rng, 8), extra={"bad": object()})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera.json"]


def test_writer_failure_mid_write_keeps_old_file(tmp_path, rng, monkeypatch):
    # A failure inside the atomic writer (a full disk, say) leaves the old file and no debris.
    import camgeo.io.atomic as atomic

    path = save_camera(tmp_path / "camera.yml", _pinhole(rng, 5))
    before = path.read_bytes()

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        save_camera(path, _pinhole(rng, 14))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera.yml"]


def test_save_camera_into_a_missing_folder_names_the_target(tmp_path, rng):
    """Issue 14: the error named the hidden temporary file beside the target."""
    target = tmp_path / "missing" / "camera.json"
    with pytest.raises(FileNotFoundError) as raised:
        save_camera(target, _pinhole(rng, 5))
    assert str(target) in str(raised.value) and ".tmp" not in str(raised.value)

"""Tests of ``camgeo calibrate`` through ``main([...])``, in-process."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from camgeo.cli import main
from camgeo.io.calibration_files import load_camera
from camgeo.testing.data import data_path

STEREO = "opencv-chessboard-stereo"


def _left_images():
    return sorted(str(path) for path in data_path(STEREO).glob("left*.jpg"))


def _opencv_calibration(paths):
    """OpenCV's own pipeline on the same images: SB detector, calibrateCamera, 5 coefficients."""
    pattern = (9, 6)
    grid = np.zeros((54, 3), np.float32)
    grid[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.025
    objects, corners, size = [], [], None
    for path in paths:
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        size = gray.shape[::-1]
        found, points = cv2.findChessboardCornersSB(gray, pattern)
        if found:
            objects.append(grid)
            corners.append(points)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, K, dist, _, _ = cv2.calibrateCamera(objects, corners, size, None, None, criteria=criteria)
    return rms, K, dist.ravel()


def _one_error_line(captured) -> str:
    lines = [line for line in captured.err.splitlines() if line.startswith("camgeo: error:")]
    assert len(lines) == 1, captured.err
    return lines[0]


@pytest.mark.data(STEREO)
def test_calibrate_real_images(tmp_path, capsys):
    paths = _left_images()
    code = main(["calibrate", *paths, "--board", "chessboard:9x6:25mm", "--output", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "RMS reprojection error" in captured.out and "fx" in captured.out
    assert "detecting" in captured.err  # the progress bar, on stderr

    calibration = load_camera(tmp_path / "calibration.yml")
    model = calibration.camera.model
    values = dict(zip(model.param_names, np.asarray(model.params).ravel(), strict=True))
    rms, K, dist = _opencv_calibration(paths)
    assert values["fx"] == pytest.approx(K[0, 0], rel=5e-3)
    assert values["fy"] == pytest.approx(K[1, 1], rel=5e-3)
    assert values["cx"] == pytest.approx(K[0, 2], abs=2.0)
    assert values["cy"] == pytest.approx(K[1, 2], abs=2.0)
    # The corners differ a little (camgeo's detection refines its own way): RMS alike, not equal.
    assert 0.0 < calibration.rms_px < 1.2 * rms
    assert len(calibration.rms_per_view_px) == len(paths)

    report = cv2.imread(str(tmp_path / "calibration_report.png"), cv2.IMREAD_COLOR)
    assert report is not None and report.std() > 10


@pytest.mark.data(STEREO)
def test_image_without_the_board_is_named(tmp_path, capsys):
    paths = _left_images()[:6]
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    code = main(
        [
            "calibrate",
            *paths,
            str(blank),
            "--board",
            "chessboard:9x6:25mm",
            "--output",
            str(tmp_path / "out"),
            "--no-report",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"{blank}: board not found" in captured.err
    assert "board found in 6 of 7 images" in captured.out
    assert (tmp_path / "out" / "calibration.yml").is_file()
    assert not (tmp_path / "out" / "calibration_report.png").exists()


@pytest.mark.data(STEREO)
def test_missing_file_is_named(tmp_path, capsys):
    missing = tmp_path / "nope.jpg"
    code = main(["calibrate", _left_images()[0], str(missing), "--board", "chessboard:9x6:25mm"])
    line = _one_error_line(capsys.readouterr())
    assert code == 1
    assert str(missing) in line


def test_no_board_in_any_image_exits_1(tmp_path, capsys):
    paths = []
    for index in range(3):
        path = tmp_path / f"gray{index}.png"
        cv2.imwrite(str(path), np.full((120, 160), 60 * index, np.uint8))
        paths.append(str(path))
    code = main(["calibrate", *paths, "--board", "chessboard:9x6:25mm", "--output", str(tmp_path)])
    captured = capsys.readouterr()
    line = _one_error_line(captured)
    assert code == 1
    assert "calibration failed" in line
    for path in paths:
        assert f"{path}: board not found" in captured.err
    assert not (tmp_path / "calibration.yml").exists()


@pytest.mark.parametrize(
    "spec", ["chessboard:9x6", "chess:9x6:25mm", "chessboard:9x6:25in", "charuco:5x7:4cm:5cm"]
)
def test_bad_board_spec_exits_2_with_one_line(spec, capsys):
    code = main(["calibrate", "image.jpg", "--board", spec])
    captured = capsys.readouterr()
    assert code == 2
    line = _one_error_line(captured)
    assert "cannot be parsed" in line and "--board" in line


def test_usage_errors(capsys):
    assert main(["calibrate", "image.jpg"]) == 1  # IMAGES without --board
    assert "--board SPEC is needed" in _one_error_line(capsys.readouterr())
    assert main(["calibrate"]) == 1
    assert "--demo" in _one_error_line(capsys.readouterr())
    assert main(["calibrate", "--demo", "image.jpg"]) == 1
    _one_error_line(capsys.readouterr())
    assert main(["calibrate", "--demo", "--model", "nope"]) == 2
    _one_error_line(capsys.readouterr())


def test_help_documents_the_board_grammar(capsys):
    assert main(["calibrate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "chessboard:COLSxROWS:SQUARE" in out
    assert "charuco:COLSxROWS:SQUARE:MARKER[:DICT][:legacy]" in out
    assert "mm, cm or m" in out


def test_demo_recovers_the_truth_and_writes_its_files(tmp_path, capsys):
    code = main(["calibrate", "--demo", "--output", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rows = {}
    for line in captured.out.splitlines():
        fields = line.split()
        if len(fields) == 5 and fields[4] in ("rel", "abs"):
            rows[fields[0]] = [float(value) for value in fields[1:4]]
    assert set(rows) >= {"fx", "fy", "cx", "cy", "k1"}
    estimate, truth, error = rows["fx"]
    assert abs(estimate - truth) / truth < 0.01
    assert error == pytest.approx(abs(estimate - truth) / truth, rel=0.02)

    calibration = load_camera(tmp_path / "calibration.yml")
    fx = float(np.asarray(calibration.camera.model.params).ravel()[0])
    assert fx == pytest.approx(truth, rel=0.01)
    report = cv2.imread(str(tmp_path / "calibration_report.png"), cv2.IMREAD_COLOR)
    assert report is not None and report.std() > 10


def test_output_must_be_a_folder(tmp_path, capsys):
    file = tmp_path / "file.txt"
    file.write_text("x")
    assert main(["calibrate", "--demo", "--output", str(file), "--no-report"]) == 1
    assert "--output must be a folder" in _one_error_line(capsys.readouterr())


def test_demo_output_created(tmp_path, capsys):
    target = tmp_path / "new" / "folder"
    assert main(["calibrate", "--demo", "--output", str(target), "--no-report"]) == 0
    capsys.readouterr()
    assert (target / "calibration.yml").is_file()
    shutil.rmtree(target)


def test_a_full_disk_names_the_file_being_written(tmp_path, monkeypatch, capsys):
    """Issue 14: the disk-full message names calibration.yml, not a hidden temporary file."""
    import errno
    from types import SimpleNamespace

    from camgeo import create_camera
    from camgeo.cli import calibrate as calibrate_command
    from camgeo.io import atomic

    def write_demo(args):
        result = SimpleNamespace(
            camera=create_camera(fx=500.0, image_size=(640, 480)),
            rms_px=0.3,
            rms_per_view_px=np.array([0.3]),
            cams_from_target=None,
        )
        calibrate_command._write(args, result, None, None)
        return 0

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(calibrate_command, "_run_demo", write_demo)
    monkeypatch.setattr(atomic.os, "fsync", full)
    code = main(["calibrate", "--demo", "--no-report", "--output", str(tmp_path)])
    line = _one_error_line(capsys.readouterr())
    assert code == 1
    assert "No space left on device" in line and str(tmp_path / "calibration.yml") in line
    assert ".tmp" not in line
    assert list(tmp_path.iterdir()) == []


def test_a_wrong_board_size_suggests_the_board_spec(tmp_path, monkeypatch, capsys):
    """Issue 14: a 9x6 board given as 8x6 ended in 'calibration failed: stopped: maximum
    iterations (100 reached)'. The detector is replaced by corners labelled as a detector
    that found an 8x6 grid in a 9x6 board would label them."""
    import camgeo.calibration as calibration
    from camgeo.calibration import Chessboard
    from camgeo.testing.calibration_views import make_calibration_views

    views = make_calibration_views(0, num_views=10, target=Chessboard((9, 6), 0.025), noise_px=0.2)
    wrong = Chessboard((8, 6), 0.025).points_target

    class Detections:
        unreadable, not_found, success, reason = (), (), True, ""
        found = list(range(10))
        points_target = [wrong] * 10
        pixels = [pixels[:48] for pixels in views.pixels]
        image_size = views.image_size

        def __len__(self):
            return 10

    monkeypatch.setattr(calibration, "detect_corners", lambda *args, **kwargs: Detections())
    paths = []
    for index in range(2):
        path = tmp_path / f"view{index}.png"
        path.write_bytes(b"")
        paths.append(str(path))
    code = main(["calibrate", *paths, "--board", "chessboard:8x6:25mm", "--output", str(tmp_path)])
    line = _one_error_line(capsys.readouterr())
    assert code == 1
    assert "the corners found do not fit one camera" in line
    assert "check --board" in line and "inner_corners=(8, 6)" in line
    assert "chessboard:9x6" in line and "maximum iterations" not in line
    assert not (tmp_path / "calibration.yml").exists()

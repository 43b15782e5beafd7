"""``camgeo calibrate``: detect a board in images, calibrate the camera, write the file and report.

``camgeo calibrate IMAGES... --board SPEC`` detects the board (a progress bar
on stderr), names the images where it was not found, calibrates, prints a
summary and writes ``calibration.yml`` (OpenCV's FileStorage layout) and
``calibration_report.png`` into ``--output``. ``camgeo calibrate --demo``
does the same on synthetic images of a ChArUco board rendered with a known
camera (:mod:`camgeo.calibration.demo`) and prints the estimate beside the truth.
Exit codes: 0 on success, 1 when calibration fails or the input is bad, 2
for usage errors.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from camgeo.calibration.board_spec import BOARD_GRAMMAR

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "run"]

HELP = "calibrate a camera from images of a chessboard or ChArUco board"
DESCRIPTION = (
    "Detect a calibration board in IMAGES, calibrate the camera, print a summary and write "
    "calibration.yml (OpenCV's FileStorage layout) and calibration_report.png into --output. "
    "--demo runs the same on synthetic images of a ChArUco board rendered with a known "
    f"camera. Board grammar: {BOARD_GRAMMAR}."
)

CALIBRATION_NAME = "calibration.yml"
REPORT_NAME = "calibration_report.png"


def _board(text: str):
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.calibration.board_spec import parse_board_spec

    try:
        return parse_board_spec(text)
    except (ValueError, TypeError) as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``camgeo calibrate``."""
    parser.add_argument("images", nargs="*", metavar="IMAGES", help="the image files")
    parser.add_argument(
        "--board",
        type=_board,
        metavar="SPEC",
        help=f"the board in the images: {BOARD_GRAMMAR}",
    )
    parser.add_argument(
        "--model",
        choices=("pinhole", "kannala_brandt"),
        default="pinhole",
        help="the camera model: OpenCV's pinhole model, or its fisheye (default: pinhole)",
    )
    parser.add_argument(
        "--coefficients",
        type=int,
        choices=(0, 4, 5, 8, 12, 14),
        default=5,
        metavar="N",
        help="pinhole distortion coefficients: 0, 4, 5 (default), 8, 12 or 14",
    )
    parser.add_argument(
        "--output",
        metavar="DIR",
        type=Path,
        default=Path("."),
        help=f"where to write {CALIBRATION_NAME} and {REPORT_NAME} (default: here)",
    )
    parser.add_argument("--no-report", action="store_true", help=f"do not draw {REPORT_NAME}")
    parser.add_argument(
        "--demo",
        action="store_true",
        help="calibrate synthetic images of a ChArUco board and compare with the true camera",
    )


def _output_folder(path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"--output must be a folder; got the file {path}")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _format_camera(camera) -> list[str]:
    model = camera.model
    names = list(model.param_names)
    values = np.asarray(model.params, dtype=np.float64).reshape(-1)
    head = ", ".join(f"{n} {v:.3f}" for n, v in zip(names[:4], values[:4], strict=True))
    rest = ", ".join(f"{n} {v:+.5f}" for n, v in zip(names[4:], values[4:], strict=True))
    return [f"  {head}", f"  distortion: {rest or 'none'}"]


def _summary(result, detections) -> list[str]:
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.calibration.report import OUTLIER_FACTOR, outlier_views

    names = [view.name for view in detections.found]
    lines = [f"camera ({result.camera.model.name}, {len(names)} views):"]
    lines += _format_camera(result.camera)
    lines.append(f"  RMS reprojection error: {float(result.rms_px):.4f} px")
    outliers = outlier_views(result, names)
    if outliers:
        lines.append(f"  outlier views (RMS > {OUTLIER_FACTOR:g} x overall):")
        lines += [f"    {name}: {rms:.3f} px" for name, rms in outliers]
    for warning in result.warnings:
        lines.append(f"  warning: {warning}")
    return lines


def _write(args, result, detections, images) -> list[str]:
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.io.calibration_files import save_camera

    output = _output_folder(args.output)
    written = [
        save_camera(
            output / CALIBRATION_NAME,
            result.camera,
            rms_px=float(result.rms_px),
            rms_per_view_px=np.asarray(result.rms_per_view_px),
            cams_from_target=result.cams_from_target,
        )
    ]
    if not args.no_report:
        # imported when the subcommand runs, so that camgeo --help loads none of it
        from camgeo.calibration.report import save_calibration_report

        written.append(save_calibration_report(output / REPORT_NAME, result, detections, images))
    return [f"wrote {path}" for path in written]


def _run_images(args) -> int:
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.calibration import calibrate_camera, detect_corners

    paths = [str(path) for path in args.images]
    missing = [path for path in paths if not Path(path).is_file()]
    if missing:
        raise FileNotFoundError(f"no such image file: {', '.join(missing)}")
    detections = detect_corners(paths, args.board, progress=True)
    for name in detections.unreadable:
        print(f"{name}: unreadable", file=sys.stderr)
    for name in detections.not_found:
        print(f"{name}: board not found", file=sys.stderr)
    if not detections.success:
        raise ValueError(f"calibration failed: {detections.reason}")
    print(f"board found in {len(detections.found)} of {len(detections)} images")
    result = calibrate_camera(
        detections.points_target,
        detections.pixels,
        detections.image_size,
        model=args.model,
        num_distortion=args.coefficients if args.model == "pinhole" else None,
    )
    if not result.success or result.camera is None:
        hint = ""
        if "do not fit one camera" in result.reason:
            hint = (
                f"; check --board (read as {args.board!r}) against the board in the images: "
                "chessboard:COLSxROWS counts its inner corners (a board of 10 x 7 squares is "
                "chessboard:9x6), charuco:COLSxROWS its squares"
            )
        raise ValueError(f"calibration failed: {result.reason}{hint}")
    print("\n".join(_summary(result, detections)))
    print("\n".join(_write(args, result, detections, paths)))
    return 0


def _run_demo(args) -> int:
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.calibration.demo import run_calibration_demo

    demo = run_calibration_demo(progress=True)
    result = demo.result
    if not result.success or result.camera is None:
        raise ValueError(f"calibration failed: {result.reason}")
    print(
        f"demo: {len(demo.data.images)} synthetic {demo.data.camera.image_size[0]}x"
        f"{demo.data.camera.image_size[1]} images of {demo.data.board!r}"
    )
    print(f"  {'':>4} {'estimate':>12} {'truth':>12} {'error':>10}")
    for name, estimate, truth in zip(demo.param_names, demo.estimate, demo.truth, strict=True):
        error = demo.relative_error(name)
        kind = "rel" if truth != 0 else "abs"
        print(f"  {name:>4} {estimate:12.5f} {truth:12.5f} {error:9.2e} {kind}")
    print("\n".join(_summary(result, demo.detections)))
    print("\n".join(_write(args, result, demo.detections, demo.data.images)))
    return 0


def run(args: argparse.Namespace) -> int:
    """``camgeo calibrate``: 0 on success; raises ValueError (exit 1) when calibration fails."""
    if args.demo:
        if args.images or args.board is not None:
            raise ValueError("--demo takes no IMAGES and no --board")
        return _run_demo(args)
    if not args.images:
        raise ValueError("give IMAGES and --board SPEC, or --demo")
    if args.board is None:
        raise ValueError("--board SPEC is needed with IMAGES; " + BOARD_GRAMMAR)
    return _run_images(args)

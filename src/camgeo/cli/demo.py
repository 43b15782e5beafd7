"""``camgeo demo``: a short tour of the foundation, printed as a report.

Four small scenes, each using one piece of the library: poses composed
through a :class:`~camgeo.FrameGraph` (outside-in tracking, projected with an
inline pinhole K), a pose converted from the OpenCV to the OpenGL camera
convention, a homography fitted to four points, and a rotation vector taken
through ``so3.exp`` and back. ``--output DIR`` also draws the frames in 3D.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camgeo._results import Result

__all__ = ["HELP", "DemoResult", "add_arguments", "run", "run_demo", "format_report"]

HELP = "a short tour of what camgeo does, printed as a report"
DESCRIPTION = (
    "Compose poses through a frame graph (outside-in tracking), convert a camera pose "
    "to OpenGL's convention, fit a homography and round-trip a rotation vector; with "
    "--output DIR, also draw the frames in 3D to DIR/demo_frames.png."
)

#: The user's camera: an inline pinhole matrix, pixels, for a 640 x 480 image.
K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
IMAGE_SIZE = (640, 480)  # (width, height)
FIGURE_NAME = "demo_frames.png"


@dataclass(frozen=True, repr=False)
class DemoResult(Result):
    """What the demo computed (the report prints it; the tests check it).

    ``success`` is always True and ``reason`` empty: a failed step raises.
    """

    success = True
    reason = ""

    path: list[str]
    cam_from_tool_tip: object
    tool_tip_pixel: np.ndarray
    tool_tip_pixel_direct: np.ndarray
    world_from_cam_opengl: np.ndarray
    dst_from_src: np.ndarray
    homography_error_px: float
    rvec: np.ndarray
    rvec_roundtrip_error: float
    rodrigues_difference: float
    figure: Path | None


def tracking_scene():
    """The outside-in tracking scene: the poses a tracker measures and two calibrations.

    The tracking camera defines ``world`` (OpenCV axes: x right, y down, z
    forward). It measures the marker on the user's camera and the marker on
    a tool as OpenCV ``rvec, tvec`` pairs (``world_from_marker``, what
    ``cv2.solvePnP`` on a marker returns); the hand-eye calibration gives
    ``marker_cam_from_cam`` and the tool calibration ``marker_tool_from_tool_tip``.
    """
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.lie import Pose

    world_from_marker_cam = Pose.from_rvec_tvec(
        [0.0, 0.45, 0.0], [-0.55, 0.1, 2.0], frames=("world", "marker_cam")
    )
    # The camera sits 6 cm below its marker (y points down), looking the same way.
    marker_cam_from_cam = Pose(np.eye(3), [0.0, 0.06, 0.0], frames=("marker_cam", "cam"))
    world_from_marker_tool = Pose.from_rvec_tvec(
        [0.2, -0.6, 0.1], [0.1, 0.05, 2.9], frames=("world", "marker_tool")
    )
    # The tip is 12 cm along the tool marker's z axis.
    marker_tool_from_tool_tip = Pose(
        np.eye(3), [0.0, 0.0, 0.12], frames=("marker_tool", "tool_tip")
    )
    return [
        world_from_marker_cam,
        marker_cam_from_cam,
        world_from_marker_tool,
        marker_tool_from_tool_tip,
    ]


def _project(K, points_cam):
    homogeneous = points_cam @ K.T
    return homogeneous[..., :2] / homogeneous[..., 2:]


def run_demo(output: str | Path | None = None) -> DemoResult:
    """Run the four scenes (and draw the figure into ``output`` if given)."""
    # imported when the subcommand runs, so that camgeo --help loads none of it
    import cv2

    # imported when the subcommand runs, so that camgeo --help loads none of it
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo import conventions
    from camgeo.frames import FrameGraph
    from camgeo.homogeneous import apply_homography, homography_dlt
    from camgeo.lie import so3

    # 1. Outside-in tracking: compose along the graph, project with K.
    edges = tracking_scene()
    graph = FrameGraph()
    for pose in edges:
        graph.add(*pose.frames, pose)
    cam_from_tool_tip = graph.pose("cam", "tool_tip")
    tip_cam = cam_from_tool_tip.apply(np.zeros((1, 3)))
    tool_tip_pixel = _project(K, tip_cam)[0]
    # The same by hand: the 4x4 matrices, by frame pair, multiplied along the chain.
    matrix = {pose.frames: np.asarray(pose.matrix()) for pose in edges}
    world_from_cam_4x4 = matrix["world", "marker_cam"] @ matrix["marker_cam", "cam"]
    world_from_tool_tip_4x4 = matrix["world", "marker_tool"] @ matrix["marker_tool", "tool_tip"]
    direct = np.linalg.inv(world_from_cam_4x4) @ world_from_tool_tip_4x4
    tool_tip_pixel_direct = _project(K, direct[:3, 3])

    # 2. Conventions: the user's camera pose for an OpenGL / pyrender / Blender renderer.
    world_from_cam = graph.pose("world", "cam")
    # The world keeps its (OpenCV) axes; only the camera frame changes to OpenGL's.
    world_from_cam_opengl = conventions.convert_pose(
        world_from_cam, src=("opencv", "opencv"), dst=("opencv", "opengl")
    )

    # 3. A homography from four points: a unit square seen in perspective.
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    corners_px = np.array([[210.0, 120.0], [450.0, 140.0], [470.0, 380.0], [190.0, 350.0]])
    dst_from_src, valid = homography_dlt(square, corners_px)
    if not bool(valid):
        raise RuntimeError("homography_dlt reported the demo's four points as degenerate")
    mapped_px, _ = apply_homography(dst_from_src, square)
    homography_error_px = float(np.abs(mapped_px - corners_px).max())

    # 4. so3.exp / so3.log round trip, checked against OpenCV's Rodrigues.
    rvec = np.array([0.3, -0.2, 0.9])
    rotation = so3.exp(rvec)
    rvec_roundtrip_error = float(np.abs(so3.log(rotation) - rvec).max())
    rodrigues_difference = float(np.abs(rotation - cv2.Rodrigues(rvec)[0]).max())

    figure = None
    if output is not None:
        if Path(output).exists() and not Path(output).is_dir():
            raise NotADirectoryError(f"--output must be a folder; got the file {output}")
        figure = _draw_frames(graph, Path(output) / FIGURE_NAME)
    return DemoResult(
        path=graph.path("cam", "tool_tip"),
        cam_from_tool_tip=cam_from_tool_tip,
        tool_tip_pixel=np.asarray(tool_tip_pixel),
        tool_tip_pixel_direct=np.asarray(tool_tip_pixel_direct),
        world_from_cam_opengl=np.asarray(world_from_cam_opengl.matrix()),
        dst_from_src=np.asarray(dst_from_src),
        homography_error_px=homography_error_px,
        rvec=rvec,
        rvec_roundtrip_error=rvec_roundtrip_error,
        rodrigues_difference=rodrigues_difference,
        figure=figure,
    )


def _matrix_lines(matrix, indent: str) -> list[str]:
    text = np.array2string(np.asarray(matrix) + 0.0, precision=3, suppress_small=True)
    return [indent + line for line in text.splitlines()]


def format_report(result: DemoResult, version: str) -> str:
    """The report that ``camgeo demo`` prints."""
    u, v = result.tool_tip_pixel
    agree = float(np.abs(result.tool_tip_pixel - result.tool_tip_pixel_direct).max())
    width, height = IMAGE_SIZE
    inside = 0 <= u <= width - 1 and 0 <= v <= height - 1
    viewing_direction = result.world_from_cam_opengl[:3, :3] @ np.array([0.0, 0.0, -1.0])
    lines = [
        f"camgeo {version}: a tour of the foundation",
        "",
        "1. Outside-in tracking (FrameGraph)",
        "   A tracking camera ('world') sees a marker on the user's camera ('marker_cam')",
        "   and a marker on a tool ('marker_tool'); calibrations give cam and tool_tip.",
        f"   path: {' -> '.join(result.path)}",
        "   cam_from_tool_tip = graph.pose('cam', 'tool_tip'):",
        f"     {result.cam_from_tool_tip!r}",
        f"   tool tip in the user's {width}x{height} image: (u, v) = ({u:.2f}, {v:.2f}) px"
        + ("" if inside else " (outside the image)"),
        f"   a direct product of the 4x4 matrices gives the same pixel to {agree:.1e} px",
        "",
        "2. Conventions: the user's camera for an OpenGL renderer",
        "   world_from_cam_opengl (x right, y up, z backward):",
        *_matrix_lines(result.world_from_cam_opengl, "     "),
        "   its -z axis in the world, the viewing direction (the OpenCV camera's +z): "
        + np.array2string(viewing_direction, precision=3, suppress_small=True),
        "",
        "3. Homography (normalized DLT) from a unit square to four pixels",
        "   dst_from_src =",
        *_matrix_lines(result.dst_from_src, "     "),
        f"   largest reprojection error: {result.homography_error_px:.1e} px",
        "",
        "4. Rotation vector -> so3.exp -> so3.log",
        f"   rvec {np.array2string(result.rvec)} rad: back to"
        f" {result.rvec_roundtrip_error:.1e} rad; cv2.Rodrigues agrees to"
        f" {result.rodrigues_difference:.1e}",
    ]
    if result.figure is not None:
        lines += ["", f"Figure of the frames: {result.figure}"]
    return "\n".join(lines)


def _draw_frames(graph, path: Path) -> Path:
    """Draw every frame of ``graph`` as axes in the world, and the user's view of the tip."""
    # imported when the subcommand runs, so that camgeo --help loads none of it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # imported when the subcommand runs, so that camgeo --help loads none of it
    from camgeo.io import atomic_write

    path.parent.mkdir(parents=True, exist_ok=True)
    figure = Figure(figsize=(7.0, 5.5), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(projection="3d")

    def shown(points_world):
        # Plot OpenCV world coordinates with "up" (-y) up: (x, z, -y).
        points_world = np.asarray(points_world)
        return points_world[..., 0], points_world[..., 2], -points_world[..., 1]

    length = 0.15
    centres = []
    for frame in graph.frames:
        world_from_frame = graph.pose("world", frame)
        origin = np.asarray(world_from_frame.translation)
        rotation = np.asarray(world_from_frame.rotation)
        centres.append(origin)
        for axis, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
            tip = origin + length * rotation[:, axis]
            axes.plot(*shown(np.stack([origin, tip])), color=colour, linewidth=2)
        # Markers are labelled above their frame, the rest below (they sit close together).
        lift = -0.1 if frame.startswith("marker") else 0.22
        axes.text(*shown(origin + [0.0, lift, 0.0]), frame, fontsize=9, ha="center")

    # The user's camera frustum (depth 0.3) and its line of sight to the tool tip.
    width, height = IMAGE_SIZE
    corners_px = np.array(
        [[0, 0, 1], [width - 1, 0, 1], [width - 1, height - 1, 1], [0, height - 1, 1]]
    )
    corners_cam = 0.3 * corners_px @ np.linalg.inv(K).T
    world_from_cam = graph.pose("world", "cam")
    corners_world = np.asarray(world_from_cam.apply(corners_cam))
    cam_centre = np.asarray(world_from_cam.translation)
    for corner in corners_world:
        axes.plot(*shown(np.stack([cam_centre, corner])), color="0.35", linewidth=0.8)
    axes.plot(*shown(np.vstack([corners_world, corners_world[:1]])), color="0.35", linewidth=0.8)
    tip_world = np.asarray(graph.pose("world", "tool_tip").translation)
    axes.plot(*shown(np.stack([cam_centre, tip_world])), color="tab:orange", linestyle="--")

    # Limits around the scene, at least 1 m along each axis, with equal scales.
    points = np.array(centres + [tip_world, *corners_world])
    middle = (points.min(axis=0) + points.max(axis=0)) / 2
    half = np.maximum((points.max(axis=0) - points.min(axis=0)) / 2 + 0.15, 0.5)
    low, high = middle - half, middle + half
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[2], high[2])
    axes.set_zlim(-high[1], -low[1])
    axes.set_box_aspect(tuple(2 * half[[0, 2, 1]]), zoom=0.9)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("z, forward (m)")
    axes.set_zlabel("-y, up (m)")
    axes.set_title(
        "camgeo demo: the frames of the outside-in tracking scene\n"
        "(world = the tracking camera; x red, y green, z blue; dashed: cam to tool tip)",
        fontsize=10,
    )
    axes.view_init(elev=28, azim=-28)
    figure.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.92)
    with atomic_write(path, "wb") as file:
        figure.savefig(file, format="png")
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``camgeo demo``."""
    parser.add_argument(
        "--output",
        metavar="DIR",
        type=Path,
        help=f"also write {FIGURE_NAME}, a 3D figure of the frames, into DIR (created if needed)",
    )


def run(args: argparse.Namespace) -> int:
    """``camgeo demo``: print the report; 0 on success."""
    # cli/__init__ imports this module: at the top this import would be circular
    from camgeo.cli import version

    print(format_report(run_demo(args.output), version()))
    return 0

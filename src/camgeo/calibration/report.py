"""The calibration report: one PNG with the per-view errors, residuals, coverage, corners drawn.

Lives here: :func:`calibration_report_figure` (a matplotlib Figure) and
:func:`save_calibration_report` (the PNG, written atomically). Not here: the
calibration (:func:`~camgeo.calibration.calibrate_camera`), the command
(``camgeo.cli.calibrate``).

Panels: the RMS reprojection error of each view as bars (views above
:data:`OUTLIER_FACTOR` times the overall RMS in red), the residuals (dx, dy)
of every corner as a scatter, a coverage map of where the corners fell in
the image, and the detected corners drawn on up to ``max_images`` images.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from camgeo.calibration.calibrate import CalibrationResult
from camgeo.calibration.detection import Detections
from camgeo.viz import draw_points, save_figure

__all__ = [
    "OUTLIER_FACTOR",
    "calibration_report_figure",
    "outlier_views",
    "save_calibration_report",
]

#: A view whose RMS exceeds this many times the overall RMS is an outlier.
OUTLIER_FACTOR = 2.0


def outlier_views(result: CalibrationResult, names: list[str]) -> list[tuple[str, float]]:
    """``(name, rms_px)`` of the views whose RMS exceeds ``OUTLIER_FACTOR`` times the overall.

    ``names`` name the calibrated views, in order (``detections.found``'s names).
    """
    per_view = np.asarray(result.rms_per_view_px, dtype=np.float64).reshape(-1)
    limit = OUTLIER_FACTOR * float(result.rms_px)
    return [(name, float(rms)) for name, rms in zip(names, per_view, strict=True) if rms > limit]


def _image(item: Any) -> np.ndarray | None:
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    if isinstance(item, np.ndarray):
        image = item
    else:
        image = cv2.imread(os.fspath(item), cv2.IMREAD_COLOR)
        if image is None:
            return None
    if image.dtype != np.uint8:
        scale = 255.0 if image.dtype.kind == "f" and image.max() <= 1.0 else 1.0
        image = np.clip(image.astype(np.float64) * scale, 0, 255).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return image[:, :, :3]


def calibration_report_figure(
    result: CalibrationResult,
    detections: Detections,
    images: Any = None,
    *,
    title: str | None = None,
    max_images: int = 3,
):
    """The report as a matplotlib Figure (Agg canvas; nothing shown on screen).

    Parameters
    ----------
    result : CalibrationResult
        From :func:`calibrate_camera` on ``detections``' found views, in order.
    detections : Detections
        What :func:`detect_corners` found.
    images : sequence of path or ndarray, optional
        The images detected, in ``detections``' order (what was passed to
        :func:`detect_corners`); without them the panels of drawn corners are left out.
    title : str, optional
        The figure's title (default: the RMS and the number of views).
    max_images : int
        At most this many images with their corners drawn (the first found ones).

    Returns
    -------
    matplotlib.figure.Figure
    """
    # matplotlib loads on first use: it costs a few hundred ms
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    found = list(detections.found)
    names = [view.name for view in found]
    short = [Path(name).name for name in names]
    per_view = np.asarray(result.rms_per_view_px, dtype=np.float64).reshape(-1)
    if len(per_view) != len(found):
        raise ValueError(
            f"result must hold one RMS per found view ({len(found)}); got {len(per_view)}"
        )
    width, height = detections.image_size or (1, 1)

    drawn = []
    if images is not None:
        items = list(images) if not isinstance(images, np.ndarray) else [images]
        by_name = dict(zip(detections.names, items, strict=True))
        for view in found[: max(0, max_images)]:
            image = _image(by_name[view.name]) if view.name in by_name else None
            if image is not None:
                radius = max(2.0, image.shape[1] / 250)
                drawn.append(
                    (view, draw_points(image, view.pixels, color=(0, 220, 255), radius=radius))
                )

    rows = 2 if drawn else 1
    figure = Figure(figsize=(15.0, 4.6 * rows + 0.6), dpi=100)
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(rows, max(3, len(drawn)))
    limit = OUTLIER_FACTOR * float(result.rms_px)

    bars = figure.add_subplot(grid[0, 0])
    colours = ["tab:red" if rms > limit else "tab:blue" for rms in per_view]
    positions = np.arange(len(per_view))
    bars.bar(positions, per_view, color=colours)
    bars.axhline(float(result.rms_px), color="k", linestyle="--", linewidth=1, label="overall")
    bars.axhline(limit, color="tab:red", linestyle=":", linewidth=1, label="outlier limit")
    bars.set_xticks(positions)
    bars.set_xticklabels(short, rotation=70, fontsize=7)
    bars.set_ylabel("RMS reprojection error (px)")
    bars.set_title("per-view RMS error")
    bars.legend(fontsize=8)

    scatter = figure.add_subplot(grid[0, 1])
    residuals = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in result.residuals]
    for index, residual in enumerate(residuals):
        scatter.scatter(residual[:, 0], residual[:, 1], s=4, alpha=0.6, color=f"C{index % 10}")
    everything = np.concatenate(residuals) if residuals else np.zeros((0, 2))
    reach = float(np.abs(everything).max()) * 1.1 if everything.size else 1.0
    scatter.set_xlim(-reach, reach)
    scatter.set_ylim(reach, -reach)  # y down, as in the image
    scatter.set_aspect("equal")
    scatter.axhline(0.0, color="0.6", linewidth=0.8)
    scatter.axvline(0.0, color="0.6", linewidth=0.8)
    scatter.set_xlabel("dx (px)")
    scatter.set_ylabel("dy (px)")
    scatter.set_title("residuals (projected - detected), one colour per view")

    coverage = figure.add_subplot(grid[0, 2])
    for index, view in enumerate(found):
        coverage.scatter(view.pixels[:, 0], view.pixels[:, 1], s=4, color=f"C{index % 10}")
    coverage.add_patch(
        _rectangle(-0.5, -0.5, width, height, fill=False, edgecolor="k", linewidth=1)
    )
    coverage.set_xlim(-0.5 - 0.02 * width, width - 0.5 + 0.02 * width)
    coverage.set_ylim(height - 0.5 + 0.02 * height, -0.5 - 0.02 * height)
    coverage.set_aspect("equal")
    coverage.set_xlabel("u (px)")
    coverage.set_ylabel("v (px)")
    coverage.set_title(f"coverage: the corners in the {width} x {height} image")

    for column, (view, image) in enumerate(drawn):
        axes = figure.add_subplot(grid[1, column])
        axes.imshow(image[:, :, ::-1])  # BGR -> RGB
        axes.set_title(f"{Path(view.name).name}: {view.num_corners} corners", fontsize=9)
        axes.axis("off")

    if title is None:
        title = f"calibration: RMS {float(result.rms_px):.3f} px over {len(found)} views"
        if detections.not_found or detections.unreadable:
            title += (
                f" ({len(detections.not_found)} without the board,"
                f" {len(detections.unreadable)} unreadable)"
            )
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def _rectangle(*args, **kwargs):
    # matplotlib loads on first use: it costs a few hundred ms
    from matplotlib.patches import Rectangle

    return Rectangle((args[0], args[1]), args[2], args[3], **kwargs)


def save_calibration_report(
    path: str | os.PathLike,
    result: CalibrationResult,
    detections: Detections,
    images: Any = None,
    *,
    title: str | None = None,
    max_images: int = 3,
) -> Path:
    """Write the report (:func:`calibration_report_figure`) as a PNG to ``path``, atomically.

    Returns the path written.
    """
    figure = calibration_report_figure(
        result, detections, images, title=title, max_images=max_images
    )
    return save_figure(Path(path), figure)

"""Captions, panels and atomic saving of images (NumPy, OpenCV's BGR order) and figures."""

from __future__ import annotations

import io
import os
from pathlib import Path

import cv2
import numpy as np

from camgeo._validation import shape_error
from camgeo.io import write_bytes_atomic

__all__ = ["caption", "side_by_side", "save_image", "save_figure"]


def _as_bgr(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise shape_error("image", "(H, W), (H, W, 3) or (H, W, 4)", image)
    return image[:, :, :3]


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """A copy of ``image`` (H, W[, 3]) uint8 with ``text`` in white on a black band at the top.

    The text size follows the image width, so that captions read alike
    whatever the panel size.
    """
    out = np.ascontiguousarray(_as_bgr(image)).copy()
    size = max(0.4, out.shape[1] / 900)
    cv2.rectangle(out, (0, 0), (out.shape[1], int(30 * size) + 6), (0, 0, 0), -1)
    cv2.putText(
        out,
        text,
        (6, int(26 * size)),
        cv2.FONT_HERSHEY_SIMPLEX,
        size,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return out


def side_by_side(images, *, height: int | None = None, gap: int = 4) -> np.ndarray:
    """Images (a sequence of (H, W[, 3]) uint8) in one row, scaled to one height, gaps black.

    ``height`` defaults to the tallest image's.

    Examples
    --------
    >>> import numpy as np
    >>> side_by_side([np.zeros((10, 20), np.uint8), np.zeros((5, 5, 3), np.uint8)]).shape
    (10, 34, 3)
    """
    panels = [_as_bgr(image) for image in images]
    if not panels:
        raise ValueError("images must hold at least one image; got none")
    height = height or max(panel.shape[0] for panel in panels)
    scaled = []
    for panel in panels:
        width = max(1, round(panel.shape[1] * height / panel.shape[0]))
        if panel.shape[:2] != (height, width):
            panel = cv2.resize(panel, (width, height), interpolation=cv2.INTER_AREA)
        scaled.append(panel)
    spacer = np.zeros((height, gap, 3), dtype=scaled[0].dtype)
    row = [scaled[0]]
    for panel in scaled[1:]:
        row += [spacer, panel]
    return np.hstack(row)


def save_image(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an image (BGR, as OpenCV) to ``path`` atomically; the suffix picks the format."""
    path = Path(path)
    try:
        ok, encoded = cv2.imencode(path.suffix or ".png", np.asarray(image))
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"path must end in an image format OpenCV can write; got {path.name}")
    write_bytes_atomic(path, encoded.tobytes())
    return path


def save_figure(path: str | os.PathLike, figure, *, dpi: int = 100) -> Path:
    """Write a matplotlib figure to ``path`` atomically (the suffix picks the format)."""
    path = Path(path)
    buffer = io.BytesIO()
    figure.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    write_bytes_atomic(path, buffer.getvalue())
    return path

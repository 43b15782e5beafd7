"""Texture images for synthetic scenes: a checkerboard and a seeded texture rich in features.

Both return uint8 RGB images ``(H, W, 3)`` with rows from the top; sizes are
``(width, height)`` as everywhere in camgeo.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo._validation import as_rng

__all__ = ["checkerboard_texture", "random_texture"]


def _size(name: str, value: Any) -> tuple[int, int]:
    pair = tuple(value) if not isinstance(value, int) else (value, value)
    if len(pair) != 2 or not all(isinstance(n, int | np.integer) for n in pair):
        raise TypeError(f"{name} must be (width, height) integers; got {value!r}")
    if min(pair) < 1:
        raise ValueError(f"{name} must be positive; got {value!r}")
    return int(pair[0]), int(pair[1])


def checkerboard_texture(
    squares: tuple[int, int] = (8, 6),
    square_px: int = 32,
    *,
    colors: tuple[Any, Any] = ((20, 20, 20), (235, 235, 235)),
) -> np.ndarray:
    """A checkerboard of ``squares`` ``(columns, rows)``, each ``square_px`` pixels wide.

    The top-left square has ``colors[0]``.

    Examples
    --------
    >>> texture = checkerboard_texture((2, 1), 2)
    >>> texture[:, :, 0]
    array([[ 20,  20, 235, 235],
           [ 20,  20, 235, 235]], dtype=uint8)
    """
    columns, rows = _size("squares", squares)
    side = _size("square_px", square_px)[0]
    ys, xs = np.mgrid[0 : rows * side, 0 : columns * side]
    parity = ((xs // side + ys // side) % 2).astype(bool)
    palette = np.asarray(colors, dtype=np.uint8)
    return np.where(parity[..., None], palette[1], palette[0])


def random_texture(size: tuple[int, int] = (640, 480), *, rng: Any = None) -> np.ndarray:
    """A seeded uint8 RGB texture with smooth shading, corners, edges and blobs.

    Good for feature matching: multi-scale noise for texture everywhere, and
    filled polygons, rectangles and discs of random colors for sharp corners.

    Parameters
    ----------
    size : (int, int)
        ``(width, height)`` in pixels.
    rng : numpy.random.Generator, int or None
        The same seed gives the same image.

    Examples
    --------
    >>> texture = random_texture((64, 48), rng=1)
    >>> texture.shape, bool((texture == random_texture((64, 48), rng=1)).all())
    ((48, 64, 3), True)
    """
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    width, height = _size("size", size)
    rng = as_rng(rng)
    image = np.full((height, width, 3), 128.0)
    for cells, amplitude in ((4, 50.0), (16, 30.0), (64, 18.0)):
        coarse = rng.uniform(-1.0, 1.0, (cells, cells, 3)).astype(np.float32)
        image += amplitude * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    image = np.clip(image, 0, 255).astype(np.uint8)
    scale = max(width, height)
    count = max(8, int(40 * width * height / 640 / 480))
    for _ in range(count):
        color = tuple(int(c) for c in rng.integers(0, 256, 3))
        kind = rng.integers(0, 3)
        centre = rng.uniform([0, 0], [width, height])
        extent = rng.uniform(0.02, 0.08) * scale
        if kind == 0:
            cv2.circle(image, tuple(int(c) for c in centre), max(1, int(extent)), color, -1)
        elif kind == 1:
            corner = np.round(centre - extent).astype(int)
            other = np.round(centre + extent * rng.uniform(0.5, 1.5, 2)).astype(int)
            cv2.rectangle(
                image, tuple(int(c) for c in corner), tuple(int(c) for c in other), color, -1
            )
        else:
            points = centre + extent * rng.uniform(-1.5, 1.5, (3, 2))
            cv2.fillPoly(image, [np.round(points).astype(np.int32)], color)
    return image

"""The checks every calibration function makes on its views (one message format)."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays

# A target point counts as being on the plane z = 0 when |z| is at most this
# times the extent of the view's points (float32 corner tables included).
_PLANE_RTOL = 1e-6


def _as_list(name: str, value: Any) -> list:
    if isinstance(value, str | bytes) or value is None:
        raise TypeError(
            f"{name} must be a list of arrays (one per view); got {type(value).__name__}"
        )
    if _backend.is_torch(value) or isinstance(value, np.ndarray):
        if value.ndim != 3:
            raise ValueError(
                f"{name} must be a list of (N, d) arrays or one (V, N, d) array; "
                f"got shape {tuple(value.shape)}"
            )
        return [value[i] for i in range(value.shape[0])]
    try:
        return list(value)
    except TypeError:
        raise TypeError(
            f"{name} must be a list of arrays (one per view); got {type(value).__name__}"
        ) from None


def check_views(points_target: Any, pixels: Any, *, check_finite: bool = True, min_views: int = 1):
    """Validate per-view target points and pixels: lists of float64 arrays (N_v, 3), (N_v, 2).

    Raises a ValueError naming the view (``points_target[3]``) for a wrong
    shape, a count that differs from the pixels', fewer than 4 points,
    NaN or infinity, or target points off the plane z = 0.
    """
    points_list = _as_list("points_target", points_target)
    pixels_list = _as_list("pixels", pixels)
    if len(pixels_list) != len(points_list):
        raise ValueError(
            f"pixels has {len(pixels_list)} views but points_target has {len(points_list)}"
        )
    if len(points_list) < min_views:
        raise ValueError(
            f"points_target must have at least {min_views} view(s); got {len(points_list)}"
        )
    points_out, pixels_out = [], []
    for i, (points, image_points) in enumerate(zip(points_list, pixels_list, strict=True)):
        _, (points, image_points), _ = as_float_arrays(
            {f"points_target[{i}]": (points, "(N, 3)"), f"pixels[{i}]": (image_points, "(N, 2)")},
            check_finite=check_finite,
            min_sizes={"N": 4},
            xp=_backend.numpy_xp,
        )
        points = np.asarray(points, dtype=np.float64)
        extent = float(np.abs(points[:, :2]).max(initial=0.0))
        off_plane = float(np.abs(points[:, 2]).max(initial=0.0))
        if off_plane > _PLANE_RTOL * max(extent, np.finfo(float).tiny):
            raise ValueError(
                f"points_target[{i}] must lie in the target's plane z = 0; got |z| up to "
                f"{off_plane:g}"
            )
        points_out.append(points)
        pixels_out.append(np.asarray(image_points, dtype=np.float64))
    return points_out, pixels_out


def check_image_size(value: Any, *, required: bool = True) -> tuple[int, int] | None:
    """``(width, height)`` as two positive ints (a TypeError or ValueError naming image_size)."""
    if value is None:
        if required:
            raise ValueError("image_size must be given as (width, height); got None")
        return None
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(f"image_size must be two integers (width, height); got {value!r}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, numbers.Integral):
            raise TypeError(f"image_size must be two integers (width, height); got {value!r}")
        if item <= 0:
            raise ValueError(f"image_size must be positive; got {tuple(value)!r}")
        out.append(int(item))
    return out[0], out[1]


def check_pixels_in_image(name: str, pixels: list[np.ndarray], size: tuple[int, int]) -> None:
    """Refuse detected corners outside the image (a wrong ``image_size``, or wrong units).

    The image covers ``[-0.5, width - 0.5] x [-0.5, height - 0.5]`` (pixel centres at
    integers); corners found in an image lie in it, so one outside means that
    ``image_size`` is not the size of the images the corners come from.
    """
    width, height = size
    for i, view in enumerate(pixels):
        outside = (
            (view[:, 0] < -0.5)
            | (view[:, 0] > width - 0.5)
            | (view[:, 1] < -0.5)
            | (view[:, 1] > height - 0.5)
        )
        if outside.any():
            k = int(np.argmax(outside))
            raise ValueError(
                f"{name}[{i}] must lie in the image of image_size ({width}, {height}), "
                f"u in [-0.5, {width - 0.5:g}] and v in [-0.5, {height - 0.5:g}]; got "
                f"({view[k, 0]:g}, {view[k, 1]:g}) at row {k} ({int(outside.sum())} of them "
                "outside: is image_size the (width, height) of the images?)"
            )

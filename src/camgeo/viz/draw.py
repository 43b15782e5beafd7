"""Drawing geometry onto images: a frame's axes and points, projected through any camera model.

Both functions return a new image (the input is never modified) in its own
dtype and channel order; colors are given in that order, which for images
read by OpenCV is BGR. Pixels follow camgeo's convention (integer coordinates
are pixel centres, (0, 0) the centre of the top-left pixel), which is also
OpenCV's drawing convention, and lines are drawn with sub-pixel precision
(anti-aliased on uint8 images; OpenCV draws other dtypes aliased).

Lines are drawn as polylines of many projected samples, so a distorted lens
(barrel distortion, a fisheye) bends them as it bends the real edges; samples
behind the camera or outside the model's valid set are left out, and a line
is broken where they are.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_array, check_positive, shape_error, shape_text
from camgeo.camera.camera import Camera
from camgeo.camera.model import CameraModel
from camgeo.lie.se3 import Pose

__all__ = ["draw_axes", "draw_points"]

_SHIFT = 4  # sub-pixel bits of OpenCV's drawing functions: coordinates in 1/16 px
_FAR_PX = 1e5  # samples farther than this from the image are not drawn (int overflow)

# x red, y green, z blue, in BGR (OpenCV's order) and RGB.
_AXIS_COLORS_BGR = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))


def _color_scale(dtype: np.dtype) -> float:
    if np.issubdtype(dtype, np.integer):
        return float(np.iinfo(dtype).max)
    return 1.0


def _canvas(image: Any) -> np.ndarray:
    """A contiguous copy of ``image`` with 3 or 4 channels (a 2-D image becomes 3)."""
    if not isinstance(image, np.ndarray) and not _backend.is_torch(image):
        raise TypeError(f"image must be an array; got {type(image).__name__}")
    image = np.asarray(_backend.to_numpy(image))
    if image.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        raise TypeError(f"image must be uint8, uint16, float32 or float64; got {image.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or min(image.shape[:2]) < 1:
        raise shape_error("image", "(H, W), (H, W, 3) or (H, W, 4)", image)
    return np.ascontiguousarray(image).copy()


def _check_size(image: np.ndarray, camera: Camera | CameraModel) -> None:
    size = camera.image_size if isinstance(camera, Camera) else None
    if size is not None and tuple(size) != (image.shape[1], image.shape[0]):
        raise ValueError(
            f"image must be of the camera's size {size[0]} x {size[1]} (width x height); "
            f"got {image.shape[1]} x {image.shape[0]}"
        )


def _check_camera(name: str, camera: Any) -> None:
    if not isinstance(camera, Camera | CameraModel):
        raise TypeError(f"{name} must be a Camera or a CameraModel; got {type(camera).__name__}")
    if camera.shape != ():
        raise ValueError(f"{name} must be one camera (batch shape ()); got {camera.shape}")


def _project(camera: Camera | CameraModel, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) and validity (N,) of points (N, 3): world points for a Camera (its pose),
    camera-frame points for a CameraModel; non-finite and far-off pixels count as invalid."""
    pixels, valid = camera.project(points)
    pixels = np.asarray(_backend.to_numpy(pixels), dtype=np.float64)
    valid = np.asarray(_backend.to_numpy(valid), dtype=bool)
    valid = valid & np.isfinite(pixels).all(axis=-1) & (np.abs(pixels) < _FAR_PX).all(axis=-1)
    return pixels, valid


def _color(name: str, color: Any, channels: int, scale: float) -> tuple[float, ...]:
    values = np.asarray(color, dtype=np.float64).reshape(-1)
    if values.size not in (1, 3, 4) or not np.isfinite(values).all():
        raise ValueError(f"{name} must be 1, 3 or 4 finite numbers; got {color!r}")
    if values.size == 1:
        values = np.repeat(values, 3)
    if values.size == 3 and channels == 4:
        values = np.append(values, scale)
    return tuple(float(v) for v in values[:channels])


def _fixed(pixels: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) as OpenCV's fixed-point integer coordinates (``_SHIFT`` fractional bits)."""
    return np.round(pixels * (1 << _SHIFT)).astype(np.int32)


def _runs(valid: np.ndarray) -> list[slice]:
    """The maximal runs of consecutive True values of a 1-D mask, each at least 2 long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(np.int8), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= 2]


def axes_polylines(
    camera: Camera | CameraModel,
    world_from_axes: Pose | None = None,
    *,
    length: float,
    samples: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """The projected samples of a frame's three axes, what :func:`draw_axes` draws.

    Returns
    -------
    pixels : ndarray, shape (3, samples, 2)
        Axis ``k`` (x, y, z) sampled from the frame's origin (index 0) to its
        tip ``length`` along the axis (index -1), evenly in 3D.
    valid : ndarray of bool, shape (3, samples)
        False for samples behind the camera, outside the model's valid set,
        or non-finite.
    """
    _check_camera("camera", camera)
    length = check_positive("length", length)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
        raise ValueError(f"samples must be an int >= 2; got {samples!r}")
    if world_from_axes is not None and not isinstance(world_from_axes, Pose):
        raise TypeError(f"world_from_axes must be a Pose; got {type(world_from_axes).__name__}")
    if world_from_axes is not None and world_from_axes.shape != ():
        raise ValueError(
            f"world_from_axes must be one pose (batch shape ()); got {world_from_axes.shape}"
        )
    steps = np.linspace(0.0, length, samples)
    points_axes = np.eye(3)[:, None, :] * steps[None, :, None]  # (3, samples, 3)
    points = points_axes.reshape(-1, 3)
    if world_from_axes is not None:
        rotation = np.asarray(_backend.to_numpy(world_from_axes.rotation), dtype=np.float64)
        translation = np.asarray(_backend.to_numpy(world_from_axes.translation), dtype=np.float64)
        if not (np.isfinite(rotation).all() and np.isfinite(translation).all()):
            raise ValueError("world_from_axes must be finite; got NaN or infinite values")
        points = points @ rotation.T + translation
    pixels, valid = _project(camera, points)
    return pixels.reshape(3, samples, 2), valid.reshape(3, samples)


def draw_axes(
    image: Any,
    camera: Camera | CameraModel,
    world_from_axes: Pose | None = None,
    *,
    length: float,
    thickness: int = 2,
    samples: int = 64,
    rgb: bool = False,
) -> np.ndarray:
    """A copy of ``image`` with a frame's x, y and z axes drawn in red, green and blue.

    Parameters
    ----------
    image : ndarray, shape (H, W), (H, W, 3) or (H, W, 4)
        uint8, uint16 or float (on [0, 1]); a 2-D image comes back with 3 channels.
    camera : Camera or CameraModel
        Any camera model (distortion, fisheye). A Camera projects world
        points through its ``cam_from_world``; a bare CameraModel takes the
        world frame to be the camera frame. A Camera's ``image_size``, when
        known, must be the image's.
    world_from_axes : Pose, optional
        The frame to draw (e.g. an object's pose); None draws the world frame.
    length : float
        Length of each axis in the frame's unit (that of the pose's translation), > 0.
    thickness : int
        Line width in pixels, >= 1.
    samples : int
        Points per axis (>= 2); the axis is the polyline through their
        projections, so distortion bends it as it bends straight edges.
    rgb : bool
        False (default): the image is in OpenCV's BGR order and x is drawn
        as (0, 0, 255); True: the image is RGB and x is (255, 0, 0).

    Returns
    -------
    ndarray, shape (H, W, 3) or (H, W, 4), the dtype of ``image``
        x, then y, then z drawn (as ``cv2.drawFrameAxes`` does); samples
        behind the camera or outside the model's valid set are left out (the
        line breaks there). A 4-channel image gets full opacity along the axes.

    Raises
    ------
    TypeError
        If ``image`` is not an array of a supported dtype, ``camera`` not a
        Camera or CameraModel, or ``world_from_axes`` not a Pose.
    ValueError
        For an image of the wrong shape or of another size than the camera's,
        a batched camera or pose, ``length <= 0``, ``thickness < 1`` or ``samples < 2``.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=50.0, image_size=(65, 49),
    ...                        cam_from_world=Pose(np.eye(3), [0.0, 0.0, 2.0]))
    >>> out = draw_axes(np.zeros((49, 65, 3), np.uint8), camera, length=1.0, thickness=3)
    >>> out[24, 40].tolist(), out[34, 32].tolist()  # on the x axis (red), on the y axis (green)
    ([0, 0, 255], [0, 255, 0])
    """
    canvas = _canvas(image)
    pixels, valid = axes_polylines(camera, world_from_axes, length=length, samples=samples)
    _check_size(canvas, camera)
    if isinstance(thickness, bool) or not isinstance(thickness, int) or thickness < 1:
        raise ValueError(f"thickness must be an int >= 1; got {thickness!r}")
    scale = _color_scale(canvas.dtype)
    for axis in range(3):
        bgr = np.array(_AXIS_COLORS_BGR[axis]) * scale
        color = _color("color", bgr[::-1] if rgb else bgr, canvas.shape[2], scale)
        fixed = _fixed(pixels[axis])
        lines = [fixed[run].reshape(-1, 1, 2) for run in _runs(valid[axis])]
        if lines:
            cv2.polylines(canvas, lines, False, color, thickness, cv2.LINE_AA, _SHIFT)
    return canvas


def draw_points(
    image: Any,
    camera_or_pixels: Any,
    points_world: Any = None,
    *,
    color: Any = (0, 0, 255),
    radius: float = 3.0,
    thickness: int = -1,
    mask: Any = None,
) -> np.ndarray:
    """A copy of ``image`` with a disc (or a ring) at each pixel, or at each projected 3D point.

    Parameters
    ----------
    image : ndarray
        As for :func:`draw_axes`: (H, W), (H, W, 3) or (H, W, 4), uint8, uint16
        or float (on [0, 1]); a 2-D image comes back with 3 channels.
    camera_or_pixels : Camera, CameraModel or array_like, shape (N, 2)
        Pixels to draw (camgeo's convention, x right, y down), or the camera
        that projects ``points_world`` (a Camera through its pose, a bare
        CameraModel taking the points in its own frame).
    points_world : array_like, shape (N, 3), optional
        The 3D points, with a camera; must be None with pixels.
    color : sequence of 1, 3 or 4 numbers
        In the image's channel order and scale (default (0, 0, 255): red in
        BGR for a uint8 image).
    radius : float
        Radius in pixels, > 0 (sub-pixel: drawn in fixed point).
    thickness : int
        -1 (default) fills the discs; >= 1 draws rings of that width.
    mask : array_like of bool, shape (N,), optional
        Only the points where it is True.

    Returns
    -------
    ndarray, shape (H, W, 3) or (H, W, 4), the dtype of ``image``
        Points behind the camera, outside the model's valid set or with
        non-finite pixels are not drawn.

    Raises
    ------
    TypeError
        If ``image`` is not an array of a supported dtype.
    ValueError
        For pixels not of shape (N, 2), points not of shape (N, 3), a camera
        without ``points_world`` or pixels with it, an image of another size
        than the camera's, a mask of another length, ``radius <= 0``, a bad
        ``color`` or ``thickness``.

    Examples
    --------
    >>> import numpy as np
    >>> out = draw_points(np.zeros((10, 10, 3), np.uint8), [[2.0, 7.0]], radius=1.0)
    >>> out[7, 2].tolist(), out[2, 7].tolist()
    ([0, 0, 255], [0, 0, 0])
    """
    canvas = _canvas(image)
    if isinstance(camera_or_pixels, Camera | CameraModel):
        _check_camera("camera_or_pixels", camera_or_pixels)
        _check_size(canvas, camera_or_pixels)
        if points_world is None:
            raise ValueError("points_world must be given with a camera; got None")
        _, points = as_float_array("points_world", points_world, "(N, 3)", check_finite=False)
        points = np.asarray(_backend.to_numpy(points), dtype=np.float64)
        finite = np.isfinite(points).all(axis=-1)
        pixels, valid = _project(camera_or_pixels, np.where(finite[:, None], points, 0.0))
        valid &= finite
    else:
        if points_world is not None:
            raise ValueError("points_world must be None when pixels are given; got points")
        _, pixels = as_float_array(
            "camera_or_pixels", camera_or_pixels, "(N, 2)", check_finite=False
        )
        pixels = np.asarray(_backend.to_numpy(pixels), dtype=np.float64)
        valid = np.isfinite(pixels).all(axis=-1) & (np.abs(pixels) < _FAR_PX).all(axis=-1)
    if mask is not None:
        mask = np.asarray(_backend.to_numpy(mask))
        if mask.dtype != bool or mask.shape != valid.shape:
            raise ValueError(
                f"mask must be bool of shape ({len(valid)},); got {mask.dtype} "
                f"{shape_text(mask.shape)}"
            )
        valid &= mask
    radius = check_positive("radius", radius)
    if (
        isinstance(thickness, bool)
        or not isinstance(thickness, int)
        or not (thickness == -1 or thickness >= 1)
    ):
        raise ValueError(f"thickness must be -1 (filled) or an int >= 1; got {thickness!r}")
    fill = _color("color", color, canvas.shape[2], _color_scale(canvas.dtype))
    fixed_radius = max(1, int(round(radius * (1 << _SHIFT))))
    for x, y in _fixed(pixels[valid]):
        cv2.circle(canvas, (int(x), int(y)), fixed_radius, fill, thickness, cv2.LINE_AA, _SHIFT)
    return canvas

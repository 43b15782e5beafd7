"""Undistorting images and resampling them as seen by other (virtual) cameras.

Lives here: :func:`undistortion_maps`, :class:`UndistortionMaps`, :func:`apply_maps`,
:func:`undistort_image` and :func:`optimal_new_camera` (OpenCV's ``alpha`` and its
fisheye ``balance``). Virtual cameras over a ground plane live in ``virtual.py``;
sampling itself in ``sampling.py``. For each pixel ``p_new`` of the new camera::

    ray_new, ok_new = new_camera.model.unproject(p_new)
    p_src, ok_src = camera.model.project(src_cam_from_new_cam @ ray_new)
    valid = ok_new & ok_src

See docs/cameras.md, "Undistortion maps".
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import as_float_arrays, shape_text
from camgeo.camera.camera import Camera
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.imaging import sampling as _s
from camgeo.lie.se3 import Pose
from camgeo.lie.so3 import check_rotation_matrix

__all__ = [
    "UndistortionMaps",
    "undistortion_maps",
    "apply_maps",
    "undistort_image",
    "optimal_new_camera",
]

# Where an invalid map entry points: far enough outside every image that a bilinear
# sample there is all border, so that cv2.remap's BORDER_CONSTANT gives the fill.
_SENTINEL = -16.0
# A Pose given as src_cam_from_new_cam must be a pure rotation: its translation may
# only be the rounding of a composition of two poses that share a centre (relative
# 1e-15 of the coordinates of cameras millions of units from the origin).
_TRANSLATION_ATOL = {"float64": 1e-6, "float32": 1e-2}
# optimal_new_camera: a pixel on the source's border counts as usable when its ray
# lies this far in front of the new camera's image plane (z of the unit ray).
_MIN_Z = 1e-6
# Bisection steps (on [0, 1]) of the border search and of the inner rectangle's shrink.
_BISECTIONS = 48

# The maps ------------------------------------------------------------------------------


class UndistortionMaps:
    """Where every pixel of a new camera samples the source image; computed once, reused.

    Made by :func:`undistortion_maps`; applied by :func:`apply_maps` or by
    calling it: ``maps(image)``. Holds, for the new image of
    ``output_size = (width, height)``:

    - the source pixel of each output pixel, ``(x, y)`` in pixels of the
      source image: NumPy maps hold them as two float32 arrays ``map_x``,
      ``map_y`` (height, width), what ``cv2.remap`` takes (float32 keeps
      6e-5 px at 2000 px, below remap's 1/32 px fixed point); maps built from
      torch cameras hold ``pixels`` (height, width, 2) in the cameras' dtype
      and device, differentiable with respect to their parameters;
    - ``valid`` (height, width) bool: the output pixel's ray has a source
      pixel (inside both models' valid regions; see docs/cameras.md, "Undistortion maps").
      Invalid entries point far outside the source image;
    - ``in_image`` (height, width) bool: valid, and the source pixel lies in
      the source image box ``-0.5 <= x <= W - 0.5``, ``-0.5 <= y <= H - 0.5``
      (the box of :func:`~camgeo.imaging.sample_image`'s ``"mask"``): the
      output pixels that show image content.

    ``source_size`` is the source image's ``(width, height)``, which every
    image given to the maps must have.
    """

    __slots__ = ("_map_x", "_map_y", "_pixels", "_valid", "_in_image", "_source", "_output")
    __array_ufunc__ = None

    def __init__(
        self,
        *,
        map_x=None,
        map_y=None,
        pixels=None,
        valid,
        in_image,
        source_size: tuple[int, int],
        output_size: tuple[int, int],
    ):
        self._map_x = map_x
        self._map_y = map_y
        self._pixels = pixels
        self._valid = valid
        self._in_image = in_image
        self._source = tuple(source_size)
        self._output = tuple(output_size)

    @property
    def is_torch(self) -> bool:
        """Whether the maps are torch tensors (built from a torch camera)."""
        return self._pixels is not None

    @property
    def map_x(self):
        """Source x (column) of every output pixel, (height, width), float32 for NumPy maps."""
        return self._pixels[..., 0] if self._pixels is not None else self._map_x

    @property
    def map_y(self):
        """Source y (row) of every output pixel, (height, width)."""
        return self._pixels[..., 1] if self._pixels is not None else self._map_y

    @property
    def pixels(self):
        """Source pixels (height, width, 2) of the output pixels (a new array for NumPy maps)."""
        if self._pixels is not None:
            return self._pixels
        return np.stack([self._map_x, self._map_y], axis=-1)

    @property
    def valid(self):
        """(height, width) bool: the output pixel's ray has a source pixel."""
        return self._valid

    @property
    def in_image(self):
        """(height, width) bool: valid, and its source pixel lies inside the source image."""
        return self._in_image

    @property
    def source_size(self) -> tuple[int, int]:
        """``(width, height)`` of the source images these maps sample."""
        return self._source

    @property
    def output_size(self) -> tuple[int, int]:
        """``(width, height)`` of the images these maps produce."""
        return self._output

    def __call__(self, image, **options):
        """``apply_maps(image, self, **options)``."""
        return apply_maps(image, self, **options)

    def __repr__(self) -> str:
        valid = _backend.to_numpy(self._valid)
        shown = _backend.to_numpy(self._in_image)
        kind = "torch" if self.is_torch else "NumPy float32"
        return (
            f"UndistortionMaps({kind}, source_size={self._source}, output_size={self._output}, "
            f"valid={valid.mean():.1%}, in_image={shown.mean():.1%})"
        )


# Argument checks -------------------------------------------------------------------------


def _check_camera(name: str, camera: Any) -> Camera:
    if not isinstance(camera, Camera):
        raise TypeError(f"{name} must be a Camera; got {type(camera).__name__}")
    if camera.shape:
        raise ValueError(f"{name} must be one camera (unbatched); got shape {camera.shape}")
    if camera.image_size is None:
        raise ValueError(
            f"{name}.image_size must be known (width, height) to map its pixels; got None "
            "(build the camera with an image_size)"
        )
    return camera


def _check_rotation(value: Any, name: str = "src_cam_from_new_cam", *, check_finite: bool = True):
    """``value`` (None, a rotation matrix (3, 3), or a Pose with zero translation) as a matrix."""
    if value is None:
        return None
    if isinstance(value, Pose):
        if value.shape:
            raise ValueError(f"{name} must be one pose; got a batch of shape {value.shape}")
        translation = np.asarray(_backend.to_numpy(value.translation), dtype=np.float64)
        dtype = str(value.dtype).removeprefix("torch.")
        tolerance = _TRANSLATION_ATOL.get(dtype, _TRANSLATION_ATOL["float64"])
        size = float(np.linalg.norm(translation))
        if not size <= tolerance:
            raise ValueError(
                f"{name} must be a pure rotation (the two cameras share their centre: an "
                f"undistortion map cannot translate without depth); got a Pose with a "
                f"translation of length {size:.3g}"
            )
        return value.rotation
    if isinstance(value, str | bytes) or value is None:
        raise TypeError(f"{name} must be a rotation matrix (3, 3) or a Pose; got {value!r}")
    _, (matrix,), _ = as_float_arrays({name: (value, "(3, 3)")}, check_finite=check_finite)
    check_rotation_matrix(name, matrix)
    return matrix


def _is_identity(matrix) -> bool:
    return matrix is None or bool(np.array_equal(_backend.to_numpy(matrix), np.eye(3)))


def _undistorted_camera(camera: Camera) -> Camera:
    """The pinhole camera with the source's ``K`` (skew included), size and pose."""
    model = camera.model
    params = model.params
    xp = _backend.namespace(params)
    skew = model.K[..., 0, 1]
    has_skew = bool(np.any(_backend.to_numpy(skew) != 0))
    columns = [params[..., 0], params[..., 1], params[..., 2], params[..., 3]]
    if has_skew:
        columns.append(skew)
    pinhole = PinholeModel(xp.stack(columns, axis=-1), num_distortion=0, skew=has_skew)
    return Camera(pinhole, camera.cam_from_world, camera.image_size)


def _image_size_of(image, name: str = "image") -> tuple[int, int]:
    """``(width, height)`` of a validated image (NumPy (H, W[, C]) or torch (..., C, H, W))."""
    shape = tuple(int(n) for n in image.shape)
    if _backend.is_torch(image):
        return shape[-1], shape[-2]
    return shape[1], shape[0]


def _check_image_matches(image, size: tuple[int, int], what: str) -> None:
    got = _image_size_of(image)
    if got != tuple(size):
        layout = "(..., C, H, W)" if _backend.is_torch(image) else "(H, W[, C])"
        raise ValueError(
            f"image has size {got} (width, height; shape {shape_text(tuple(image.shape))} as "
            f"{layout}) but {what} is {tuple(size)}"
        )


# Building the maps -------------------------------------------------------------------------


def undistortion_maps(
    camera: Camera,
    new_camera: Camera | None = None,
    *,
    src_cam_from_new_cam: Any = None,
    check_finite: bool = True,
) -> UndistortionMaps:
    """The maps that resample images of ``camera`` as ``new_camera`` would see them.

    Each ``new_camera`` pixel's ray is rotated into the source frame and
    projected by ``camera``: any model into any other (undistort, rotate,
    re-distort). Pixels are ``(x, y)``; sizes ``(width, height)``.

    Parameters
    ----------
    camera : Camera
        The source camera (one, unbatched), with an ``image_size``; pose unused.
    new_camera : Camera, optional
        The output camera, with an ``image_size``; pose unused. Default: the
        pinhole camera with ``camera``'s ``K`` and size, no distortion.
    src_cam_from_new_cam : array_like (3, 3) or Pose, optional
        ``ray_src = R @ ray_new``: a rotation, or a ``Pose`` with zero
        translation. Identity by default. OpenCV's ``R`` is its transpose.
    check_finite : bool
        Refuse a non-finite rotation matrix.

    Returns
    -------
    maps : UndistortionMaps
        Float32 ``map_x``, ``map_y`` (height, width) for NumPy cameras; torch
        maps in the cameras' dtype, differentiable. ``valid``: the ray has a
        source pixel; ``in_image``: that pixel lies in the source image.

    Raises
    ------
    TypeError
        If a camera is not a ``Camera``, or the rotation is not an array or a Pose.
    ValueError
        If a camera is batched or has no ``image_size``, or the rotation is not a
        rotation (shape, orthonormality, determinant, a non-zero translation).

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=400.0, image_size=(640, 480), distortion={"k1": -0.3})
    >>> maps = undistortion_maps(camera)
    >>> maps.map_x.shape, maps.map_x.dtype, bool(maps.valid.all())
    ((480, 640), dtype('float32'), True)

    See docs/cameras.md, "undistortion_maps".
    """
    camera = _check_camera("camera", camera)
    new_camera = (
        _undistorted_camera(camera)
        if new_camera is None
        else _check_camera("new_camera", new_camera)
    )
    rotation = _check_rotation(src_cam_from_new_cam, check_finite=check_finite)
    xp = _backend.namespace(camera.model.params, new_camera.model.params, rotation)
    if xp is _backend.numpy_xp and _compiled_applies(camera, new_camera):
        return _compiled_maps(camera, new_camera, None if _is_identity(rotation) else rotation)
    return _reference_maps(xp, camera, new_camera, rotation)


def _compiled_applies(camera: Camera, new_camera: Camera) -> bool:
    new_model, model = new_camera.model, camera.model
    return (
        isinstance(new_model, PinholeModel)
        and new_model.num_distortion == 0
        and isinstance(model, PinholeModel | KannalaBrandtModel)
        and np.dtype(model.dtype) == np.float64
        and np.dtype(new_model.dtype) == np.float64
        and _compiled.fast_path("imaging") is not None
    )


def _compiled_maps(camera: Camera, new_camera: Camera, rotation) -> UndistortionMaps:
    name, arguments = _map_kernel_arguments(camera, new_camera, rotation)
    width, height = new_camera.image_size
    map_x = np.empty((height, width), dtype=np.float32)
    map_y = np.empty((height, width), dtype=np.float32)
    valid = np.empty((height, width), dtype=bool)
    in_image = np.empty((height, width), dtype=bool)
    getattr(_compiled.core("imaging"), name)(*arguments, map_x, map_y, valid, in_image)
    return UndistortionMaps(
        map_x=map_x,
        map_y=map_y,
        valid=valid,
        in_image=in_image,
        source_size=camera.image_size,
        output_size=new_camera.image_size,
    )


def _map_kernel_arguments(camera: Camera, new_camera: Camera, rotation) -> tuple[str, tuple]:
    """The map kernel (``pinhole_map`` or ``fisheye_map``) and its arguments before the outputs."""
    width, height = new_camera.image_size
    K_new = np.asarray(new_camera.model.K, dtype=np.float64)
    fx_n, skew_n, cx_n = K_new[0, 0], K_new[0, 1], K_new[0, 2]
    fy_n, cy_n = K_new[1, 1], K_new[1, 2]
    # K'^-1 [u, v, 1]: y = (v - cy') / fy', x = (u - cx') / fx' - (skew' / fx') y.
    a_u = (np.arange(width, dtype=np.float64) - cx_n) / fx_n
    y_v = (np.arange(height, dtype=np.float64) - cy_n) / fy_n
    skew_c = float(-skew_n / fx_n)
    has_rotation = rotation is not None
    matrix = np.eye(3) if rotation is None else np.ascontiguousarray(rotation, dtype=np.float64)
    model = camera.model
    params = np.asarray(model.params, dtype=np.float64)
    K = np.asarray(model.K, dtype=np.float64)
    intrinsics = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]])
    source_size = np.asarray(camera.image_size, dtype=np.float64)
    grid = (a_u, y_v, skew_c, matrix, has_rotation, intrinsics)
    if isinstance(model, PinholeModel):
        nd = model.num_distortion
        k = np.zeros(14)
        k[:nd] = params[params.shape[-1] - nd :] if nd else ()
        tilt = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 1.0])
        if nd == 14:
            cos_x, sin_x = math.cos(k[12]), math.sin(k[12])
            cos_y, sin_y = math.cos(k[13]), math.sin(k[13])
            tilt = np.array([cos_x, -sin_x * sin_y, cos_y, sin_y, -sin_x * cos_y, cos_x * cos_y])
        flags = np.array([nd >= 8, nd >= 12, nd == 14], dtype=bool)
        radius = float(np.asarray(model.max_normalized_radius))
        s_max = radius * radius if math.isfinite(radius) else math.inf
        return "pinhole_map", (*grid, k, tilt, flags, s_max, source_size)
    k = np.ascontiguousarray(params[-4:], dtype=np.float64)
    theta_max = float(np.asarray(model.max_angle))
    return "fisheye_map", (*grid, k, theta_max, source_size)


def _reference_maps(xp, camera: Camera, new_camera: Camera, rotation) -> UndistortionMaps:
    """The array-API maps: unproject, rotate, project (NumPy or torch, differentiable)."""
    _, dtype, device = _backend.common(camera.model.params, new_camera.model.params, rotation)
    width, height = new_camera.image_size
    us = _s.arange(xp, width, dtype, device)
    vs = _s.arange(xp, height, dtype, device)
    grid_u = xp.broadcast_to(xp.reshape(us, (1, width)), (height, width))
    grid_v = xp.broadcast_to(xp.reshape(vs, (height, 1)), (height, width))
    grid = xp.reshape(xp.stack([grid_u, grid_v], axis=-1), (height * width, 2))
    new_params = _backend.convert(new_camera.model.params, xp, dtype, device)
    new_model = new_camera.model.with_params(new_params)
    rays, valid = new_model.unproject(grid, check_finite=False)
    if rotation is not None and not _is_identity(rotation):
        matrix = _backend.convert(rotation, xp, dtype, device)
        # ray_src = R @ ray_new for row vectors: rays @ R^T.
        rays = rays @ xp.matrix_transpose(matrix)
    params = _backend.convert(camera.model.params, xp, dtype, device)
    model = camera.model.with_params(params)
    pixels, valid_src = model.project(rays, check_finite=False)
    valid = valid & valid_src
    sentinel = xp.full_like(pixels, _SENTINEL)
    pixels = xp.where(valid[..., None], pixels, sentinel)
    src_w, src_h = camera.image_size
    u, v = pixels[..., 0], pixels[..., 1]
    in_image = valid & (u >= -0.5) & (u <= src_w - 0.5) & (v >= -0.5) & (v <= src_h - 0.5)
    valid = xp.reshape(valid, (height, width))
    in_image = xp.reshape(in_image, (height, width))
    pixels = xp.reshape(pixels, (height, width, 2))
    if xp is _backend.numpy_xp:
        return UndistortionMaps(
            map_x=np.ascontiguousarray(pixels[..., 0], dtype=np.float32),
            map_y=np.ascontiguousarray(pixels[..., 1], dtype=np.float32),
            valid=valid,
            in_image=in_image,
            source_size=camera.image_size,
            output_size=new_camera.image_size,
        )
    return UndistortionMaps(
        pixels=pixels,
        valid=valid,
        in_image=in_image,
        source_size=camera.image_size,
        output_size=new_camera.image_size,
    )


# Applying the maps -------------------------------------------------------------------------


def apply_maps(
    image,
    maps: UndistortionMaps,
    *,
    interpolation: str = "bilinear",
    padding: str = "constant",
    fill: float = 0.0,
    output_dtype=None,
    exact: bool = False,
):
    """Resample ``image`` with precomputed maps (the same maps for every frame of a video).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        A source image of ``maps.source_size`` (width W, height H), any
        integer or floating dtype.
    maps : UndistortionMaps
        From :func:`undistortion_maps`. Torch maps need a torch image (on
        their device); NumPy maps serve both (they become float32 tensors).
    interpolation : {"bilinear", "nearest"}
        As for :func:`~camgeo.imaging.sample_image`.
    padding : {"constant", "edge", "mask"}
        Source pixels outside the source image: ``"constant"`` blends with
        ``fill`` (``cv2.BORDER_CONSTANT``), ``"edge"`` repeats the edge
        pixels, ``"mask"`` as ``"edge"`` inside the image box, ``fill``
        outside, and returns ``maps.in_image`` beside the values. Under every
        padding, output pixels whose ray has no source (``~maps.valid``) take
        ``fill``.
    fill : float
        The value of invalid and outside pixels, converted to the image's dtype.
    output_dtype : {None, "float32", "float64"}
        As for :func:`~camgeo.imaging.sample_image`.
    exact : bool
        NumPy images: False (default) samples with ``cv2.remap`` where it
        applies (uint8, uint16, int16, float32 images of at most 4 channels),
        within the tolerance :func:`~camgeo.imaging.sample_image` states;
        True uses the exact bilinear kernel. Torch is always exact and
        differentiable with respect to the image (and, for torch maps, to the
        cameras' parameters).

    Returns
    -------
    resampled : ndarray, shape (h, w) or (h, w, C); or Tensor, shape (..., C, h, w)
        The image as the new camera sees it, ``(w, h) = maps.output_size``.
    in_image : bool array (h, w), only with ``padding="mask"``
        Where the output pixel shows a pixel of the source image.

    Raises
    ------
    ValueError
        If the image's size is not ``maps.source_size``, or an option is unknown.
    TypeError
        If ``maps`` is not an :class:`UndistortionMaps`, or torch maps come with a
        NumPy image.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=100.0, image_size=(64, 48), distortion={"k1": -0.2})
    >>> maps = undistortion_maps(camera)
    >>> frames = [np.full((48, 64), value, dtype=np.uint8) for value in (10, 200)]
    >>> [int(maps(frame)[24, 32]) for frame in frames]  # one map, every frame
    [10, 200]
    """
    if not isinstance(maps, UndistortionMaps):
        raise TypeError(f"maps must be UndistortionMaps; got {type(maps).__name__}")
    _s.check_options(interpolation, padding)
    fill = _s.check_fill(fill)
    output_kind = _s.check_output_dtype(output_dtype)
    xp, image = _s.check_image(image)
    _check_image_matches(image, maps.source_size, "maps.source_size")
    layout = _s.image_layout(xp, image)
    width, height = maps.output_size
    if not layout.is_torch:
        if maps.is_torch:
            raise TypeError(
                "maps were built from a torch camera but the image is a NumPy array: pass a "
                "torch image (..., C, H, W), or build the maps from a NumPy camera"
            )
        if (
            not exact
            and _s.remap_applies(layout, output_kind)
            and max(width, height) <= _s._REMAP_MAX_SIDE
        ):
            return _apply_remap(layout, image, maps, interpolation, padding, fill, output_kind)
        pixels = maps.pixels
        valid_in = maps.valid
        batch = ()
    else:
        pixels, valid_in = _torch_maps(xp, maps, layout)
        lead = (1,) * len(layout.batch)
        pixels = xp.reshape(pixels, lead + tuple(pixels.shape))
        valid_in = xp.reshape(valid_in, lead + tuple(valid_in.shape))
        batch = layout.batch
    values, valid = _s.sample_batched(
        layout,
        pixels,
        batch,
        (height, width),
        interpolation=interpolation,
        padding=padding,
        fill=fill,
        output_kind=output_kind,
        valid_in=valid_in,
    )
    if padding == "mask":
        return values, valid
    return values


def _torch_maps(xp, maps: UndistortionMaps, layout):
    """The maps' pixels and validity as tensors on the image's device."""
    # torch is optional (camgeo[torch]); a tensor argument means it is installed
    import torch

    if maps.is_torch:
        pixels = maps.pixels
        if pixels.device != layout.device:
            raise ValueError(f"maps are on {pixels.device} but the image is on {layout.device}")
        return pixels, maps.valid
    pixels = torch.as_tensor(maps.pixels, device=layout.device)
    valid = torch.as_tensor(maps.valid, device=layout.device)
    return pixels, valid


def _apply_remap(layout, image, maps, interpolation, padding, fill, output_kind):
    """cv2.remap with the float32 maps; invalid entries point outside, so constant gives fill."""
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    src, flag, border, fill_value = _s.opencv_source(
        layout, image, interpolation, padding, fill, output_kind
    )
    values = cv2.remap(
        src, maps.map_x, maps.map_y, flag, borderMode=border, borderValue=(fill_value,) * 4
    )
    width, height = maps.output_size
    shape = (height, width) if layout.gray else (height, width, layout.channels)
    values = values.reshape(shape)
    if padding == "constant":
        return values
    keep = maps.valid if padding == "edge" else maps.in_image
    if not keep.all():
        mask = keep if layout.gray else keep[..., None]
        values = np.where(mask, values, np.asarray(fill_value, dtype=values.dtype))
    if padding == "mask":
        return values, maps.in_image
    return values


def undistort_image(
    image,
    camera: Camera,
    new_camera: Camera | None = None,
    *,
    src_cam_from_new_cam: Any = None,
    interpolation: str = "bilinear",
    padding: str = "constant",
    fill: float = 0.0,
    output_dtype=None,
    exact: bool = False,
    maps: UndistortionMaps | None = None,
):
    """Remove the distortion of an image, or resample it as a rotated virtual camera sees it.

    ``undistortion_maps(camera, new_camera, src_cam_from_new_cam=...)``, then
    :func:`apply_maps`. For a video, build the maps once and pass them
    (``maps=``), or call them: ``maps(frame)``.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        An image taken by ``camera``: its size must be ``camera.image_size``.
    camera : Camera
        The source camera, with an ``image_size``.
    new_camera : Camera, optional
        The output camera: default the undistorted pinhole with ``camera``'s
        ``K`` and size; :func:`optimal_new_camera` chooses one that keeps only
        valid pixels (``alpha=0``), all source pixels (``alpha=1``) or
        follows OpenCV's fisheye ``balance``.
    src_cam_from_new_cam : array_like (3, 3) or Pose, optional
        Rotation from the new camera's frame to the source's (see
        :func:`undistortion_maps`).
    interpolation, padding, fill, output_dtype, exact
        As for :func:`apply_maps`.
    maps : UndistortionMaps, optional
        Precomputed maps of ``camera`` (then ``new_camera`` and
        ``src_cam_from_new_cam`` are not given).

    Returns
    -------
    undistorted : same backend as ``image``
        NumPy (h, w[, C]) or torch (..., C, h, w), ``(w, h)`` the new camera's size.
    in_image : bool array (h, w), only with ``padding="mask"``

    Raises
    ------
    ValueError
        If the image's size is not ``camera.image_size`` (the message names
        both), the camera has no image size, or an argument is invalid (see
        :func:`undistortion_maps`).
    TypeError
        If ``maps`` comes with ``new_camera`` or ``src_cam_from_new_cam``.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=300.0, image_size=(320, 240), distortion={"k1": -0.25})
    >>> image = np.zeros((240, 320), dtype=np.uint8)
    >>> image[:, 300:] = 255  # a band near the right edge of the distorted image
    >>> undistorted = undistort_image(image, camera)
    >>> undistorted.shape, int(undistorted[120, 319])
    ((240, 320), 255)
    >>> undistort_image(np.zeros((100, 100), dtype=np.uint8), camera)
    Traceback (most recent call last):
    ...
    ValueError: image has size (100, 100) (width, height; shape (100, 100) as (H, W[, C])) but camera.image_size is (320, 240)
    """  # noqa: E501
    camera = _check_camera("camera", camera)
    xp, image = _s.check_image(image)
    _check_image_matches(image, camera.image_size, "camera.image_size")
    if maps is None:
        maps = undistortion_maps(camera, new_camera, src_cam_from_new_cam=src_cam_from_new_cam)
    else:
        if new_camera is not None or src_cam_from_new_cam is not None:
            raise TypeError(
                "give either maps or new_camera / src_cam_from_new_cam (the maps already "
                "hold them), not both"
            )
        if not isinstance(maps, UndistortionMaps):
            raise TypeError(f"maps must be UndistortionMaps; got {type(maps).__name__}")
        if tuple(maps.source_size) != tuple(camera.image_size):
            raise ValueError(
                f"maps.source_size is {maps.source_size} but camera.image_size is "
                f"{camera.image_size}: the maps were made for another camera"
            )
    return apply_maps(
        image,
        maps,
        interpolation=interpolation,
        padding=padding,
        fill=fill,
        output_dtype=output_dtype,
        exact=exact,
    )


# Choosing the new camera ----------------------------------------------------------------


def _check_fraction(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number in [0, 1]; got {type(value).__name__}")
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1]; got {value:g}")
    return value


def _border_pixels(size: tuple[int, int]):
    """Pixel centres along the border of the image's centre box, and the side of each.

    The box ``[0, W - 1] x [0, H - 1]`` (the outermost pixel centres) is walked
    with a step of at most one pixel; ``side`` is 0 top, 1 right, 2 bottom, 3 left.
    """
    width, height = size
    us = np.linspace(0.0, width - 1.0, max(width, 2))
    vs = np.linspace(0.0, height - 1.0, max(height, 2))
    sides = [
        np.stack([us, np.zeros_like(us)], axis=-1),
        np.stack([np.full_like(vs, width - 1.0), vs], axis=-1),
        np.stack([us, np.full_like(us, height - 1.0)], axis=-1),
        np.stack([np.zeros_like(vs), vs], axis=-1),
    ]
    side = np.concatenate([np.full(len(p), i) for i, p in enumerate(sides)])
    return np.concatenate(sides), side


def _numpy_camera(camera: Camera) -> Camera:
    """The camera with NumPy float64 parameters (optimal_new_camera computes in NumPy)."""
    model = camera.model
    params = np.asarray(_backend.to_numpy(model.params), dtype=np.float64)
    return Camera(model.with_params(params), None, camera.image_size)


def _rays_new(model, pixels, rotation):
    """Unit rays through source ``pixels`` in the new camera's frame, and their validity.

    ``rotation`` is ``src_cam_from_new_cam`` (R) or None: ``ray_new = R^T ray_src``,
    which for row vectors is ``rays_src @ R``.
    """
    rays, valid = model.unproject(pixels, check_finite=False)
    if rotation is not None:
        rays = rays @ rotation
    return rays, valid


def _usable_border(model, pixels, centre, rotation):
    """Each border pixel, or where its segment from ``centre`` leaves the usable region.

    A source pixel is usable when it unprojects (inside the lens's valid
    region) to a ray in front of the new camera (``z >= _MIN_Z``). For each
    unusable border pixel the last usable point on the segment from the
    principal point is found by bisection. Returns the points' normalized
    coordinates in the new camera's frame and whether each border pixel was
    usable as it is, and which were cut for lying behind the new camera.
    """
    rays, valid = _rays_new(model, pixels, rotation)
    usable = valid & (rays[:, 2] >= _MIN_Z)
    behind = valid & ~usable
    if not usable.all():
        bad = ~usable
        low = np.zeros(int(bad.sum()))
        high = np.ones_like(low)
        direction = pixels[bad] - centre
        for _ in range(_BISECTIONS):
            middle = 0.5 * (low + high)
            trial = centre + middle[:, None] * direction
            r, ok = _rays_new(model, trial, rotation)
            ok = ok & (r[:, 2] >= _MIN_Z)
            low = np.where(ok, middle, low)
            high = np.where(ok, high, middle)
        moved = centre + low[:, None] * direction
        new_rays, _ = _rays_new(model, moved, rotation)
        rays = rays.copy()
        rays[bad] = new_rays
    normalized = rays[:, :2] / rays[:, 2:]
    return normalized, usable, behind


def _camera_for_rect(rect, size):
    """(fx, fy, cx, cy) mapping the normalized rectangle (x0, x1, y0, y1) onto the centre box."""
    x0, x1, y0, y1 = rect
    width, height = size
    fx = (width - 1) / (x1 - x0)
    fy = (height - 1) / (y1 - y0)
    return np.array([fx, fy, -fx * x0, -fy * y0])


def _rect_fits(model, rect, size, source_size, rotation):
    """Whether every border pixel centre of the camera of ``rect`` samples a valid source pixel
    inside the source's centre box (so that no bilinear sample reaches the fill)."""
    fx, fy, cx, cy = _camera_for_rect(rect, size)
    pixels, _ = _border_pixels(size)
    x = (pixels[:, 0] - cx) / fx
    y = (pixels[:, 1] - cy) / fy
    rays = np.stack([x, y, np.ones_like(x)], axis=-1)
    if rotation is not None:
        rays = rays @ rotation.T
    source, valid = model.project(rays, check_finite=False)
    width, height = source_size
    # A rounding margin: the rectangle's edges come from these very border pixels.
    slack = 1e-7
    inside = (
        (source[:, 0] >= -slack)
        & (source[:, 0] <= width - 1 + slack)
        & (source[:, 1] >= -slack)
        & (source[:, 1] <= height - 1 + slack)
    )
    return bool(np.all(valid & inside))


def _inner_rect(model, normalized, side, size, source_size, rotation, anchor):
    """The inscribed rectangle (OpenCV's construction on the dense border), shrunk until it fits."""
    x, y = normalized[:, 0], normalized[:, 1]
    rect = np.array(
        [x[side == 3].max(), x[side == 1].min(), y[side == 0].max(), y[side == 2].min()]
    )
    if not (rect[1] > rect[0] and rect[3] > rect[2]):
        raise ValueError("the source image has no usable region for alpha < 1")
    if _rect_fits(model, rect, size, source_size, rotation):
        return rect
    # Shrink about the principal point's direction (clipped into the rectangle).
    centre = np.array([np.clip(anchor[0], rect[0], rect[1]), np.clip(anchor[1], rect[2], rect[3])])
    about = np.array([centre[0], centre[0], centre[1], centre[1]])
    low, high = 0.0, 1.0
    for _ in range(_BISECTIONS):
        middle = 0.5 * (low + high)
        if _rect_fits(model, about + middle * (rect - about), size, source_size, rotation):
            low = middle
        else:
            high = middle
    return about + low * (rect - about)


def optimal_new_camera(
    camera: Camera,
    *,
    alpha: float | None = None,
    balance: float | None = None,
    new_image_size: tuple[int, int] | None = None,
    src_cam_from_new_cam: Any = None,
    fov_scale: float = 1.0,
) -> Camera:
    """An undistorted pinhole camera for :func:`undistort_image`: crop, keep everything, or between.

    Give exactly one of ``alpha`` (OpenCV's ``getOptimalNewCameraMatrix``)
    and ``balance`` (OpenCV's ``cv2.fisheye.estimateNewCameraMatrixForUndistortRectify``).

    Parameters
    ----------
    camera : Camera
        The source camera (any model), with an ``image_size``.
    alpha : float in [0, 1], optional
        0: no black border (a crop); 1: every source pixel kept (black
        borders); between: linear, as OpenCV does.
    balance : float in [0, 1], optional
        OpenCV's fisheye rule on the four edge midpoints: 0 a crop, 1 all
        four inside. For fisheyes beyond 90 degrees, where ``alpha`` fails.
    new_image_size : (int, int), optional
        ``(width, height)`` of the new camera; default ``camera.image_size``.
    src_cam_from_new_cam : array_like (3, 3) or Pose, optional
        A rotation of the new camera (see :func:`undistortion_maps`).
    fov_scale : float
        With ``balance``: the new focal length is divided by it (OpenCV's
        ``fov_scale``; above 1 widens the view).

    Returns
    -------
    new_camera : Camera
        A pinhole camera without distortion (NumPy float64), of
        ``new_image_size``, with ``cam_from_world`` = ``camera``'s (rotated
        by ``src_cam_from_new_cam`` when given).

    Raises
    ------
    TypeError
        If not exactly one of ``alpha`` and ``balance`` is given.
    ValueError
        If a value is out of range, ``camera`` has no image size, or
        ``alpha > 0`` is asked of a camera whose image reaches 90 degrees from
        the new axis (use ``balance`` or ``alpha=0``).

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=300.0, image_size=(640, 480), distortion={"k1": -0.2})
    >>> cropped = optimal_new_camera(camera, alpha=0.0)
    >>> everything = optimal_new_camera(camera, alpha=1.0)
    >>> bool(cropped.model.fx > 300.0 > everything.model.fx)
    True
    >>> bool(undistortion_maps(camera, cropped).in_image.all())  # no black border
    True

    See docs/cameras.md, "optimal_new_camera".
    """
    if (alpha is None) == (balance is None):
        raise TypeError("give exactly one of alpha and balance")
    camera = _check_camera("camera", camera)
    size = camera.image_size if new_image_size is None else new_image_size
    if not (
        isinstance(size, tuple | list)
        and len(size) == 2
        and all(isinstance(n, numbers.Integral) and not isinstance(n, bool) for n in size)
    ):
        raise TypeError(f"new_image_size must be (width, height), two integers; got {size!r}")
    size = (int(size[0]), int(size[1]))
    if min(size) < 2:
        raise ValueError(f"new_image_size must be at least 2 x 2 pixels; got {size}")
    rotation = _check_rotation(src_cam_from_new_cam)
    rotation_np = None if _is_identity(rotation) else np.asarray(_backend.to_numpy(rotation), float)
    source = _numpy_camera(camera)
    model = source.model
    K = np.asarray(model.K)
    if alpha is not None:
        alpha = _check_fraction("alpha", alpha)
        if fov_scale != 1.0:
            raise ValueError(f"fov_scale goes with balance, not alpha; got {fov_scale!r}")
        params = _alpha_camera(model, camera.image_size, size, rotation_np, alpha, K)
    else:
        balance = _check_fraction("balance", balance)
        fov_scale = _check_positive_number("fov_scale", fov_scale)
        params = _balance_camera(model, camera.image_size, size, rotation_np, balance, K)
        params[:2] /= fov_scale
        params[2:] = _centre_after_scale(params, size, fov_scale)
    new_model = PinholeModel(params, num_distortion=0)
    source_pose = camera.cam_from_world
    pose = Pose(
        np.asarray(_backend.to_numpy(source_pose.rotation), dtype=np.float64),
        np.asarray(_backend.to_numpy(source_pose.translation), dtype=np.float64),
        assume_valid=True,
    )
    if rotation_np is not None:
        # new_cam_from_world = new_cam_from_src_cam @ src_cam_from_world.
        pose = Pose(rotation_np.T, np.zeros(3), assume_valid=True) @ pose
    return Camera(new_model, pose, size)


def _check_positive_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a positive number; got {type(value).__name__}")
    value = float(value)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"{name} must be > 0 and finite; got {value:g}")
    return value


def _centre_after_scale(params, size, fov_scale):
    """The principal point after dividing the focal lengths by ``fov_scale`` about the centre."""
    width, height = size
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    return centre + (params[2:] - centre) / fov_scale


def _alpha_camera(model, source_size, size, rotation, alpha, K):
    pixels, side = _border_pixels(source_size)
    centre = K[:2, 2]
    ray, ok = _rays_new(model, centre[None], rotation)
    if not (bool(ok[0]) and ray[0, 2] >= _MIN_Z):
        raise ValueError(
            "src_cam_from_new_cam must leave the source's principal point in front of the new "
            "camera (the border search starts there); got a rotation that turns it behind"
        )
    normalized, usable, behind = _usable_border(model, pixels, centre, rotation)
    if alpha > 0 and behind.any():
        rays, _ = _rays_new(model, pixels[behind][:1], rotation)
        angle = math.degrees(math.acos(float(np.clip(rays[0, 2], -1.0, 1.0))))
        raise ValueError(
            f"alpha must be 0 for this camera: {int(behind.sum())} of its border pixels see "
            f"90 degrees or more from the new camera's axis (up to {angle:.0f}), which no "
            "pinhole image keeps; use balance, or alpha=0"
        )
    # The principal point's direction in the new frame (the anchor of the shrink).
    anchor_ray, _ = _rays_new(model, centre[None], rotation)
    anchor = anchor_ray[0, :2] / anchor_ray[0, 2]
    inner = _inner_rect(model, normalized, side, size, source_size, rotation, anchor)
    outer = np.array(
        [
            normalized[:, 0].min(),
            normalized[:, 0].max(),
            normalized[:, 1].min(),
            normalized[:, 1].max(),
        ]
    )
    return (1 - alpha) * _camera_for_rect(inner, size) + alpha * _camera_for_rect(outer, size)


def _balance_camera(model, source_size, size, rotation, balance, K):
    width, height = source_size
    midpoints = np.array(
        [
            [(width - 1) / 2, 0.0],
            [width - 1.0, (height - 1) / 2],
            [(width - 1) / 2, height - 1.0],
            [0.0, (height - 1) / 2],
        ]
    )
    rays, valid = _rays_new(model, midpoints, rotation)
    if not bool(np.all(valid & (rays[:, 2] >= _MIN_Z))):
        raise ValueError(
            "balance needs the midpoints of the four image edges to be in front of the new "
            "camera and inside the lens's valid region; some are not"
        )
    points = rays[:, :2] / rays[:, 2:]
    aspect = K[0, 0] / K[1, 1]  # the new camera keeps the source's pixel aspect fy / fx
    centre = points.mean(axis=0)
    half_w, half_h = (size[0] - 1) / 2, (size[1] - 1) / 2
    # The focal length fx that puts each midpoint on its edge (fy = fx / aspect).
    candidates = np.array(
        [
            half_w / (centre[0] - points[:, 0].min()),
            half_w / (points[:, 0].max() - centre[0]),
            half_h * aspect / (centre[1] - points[:, 1].min()),
            half_h * aspect / (points[:, 1].max() - centre[1]),
        ]
    )
    f = balance * candidates.min() + (1 - balance) * candidates.max()
    fx, fy = f, f / aspect
    return np.array([fx, fy, half_w - fx * centre[0], half_h - fy * centre[1]])

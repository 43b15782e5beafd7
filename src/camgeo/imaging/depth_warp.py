"""Warping a view into another camera with a depth map: inverse (sampling) and forward (splatting).

Lives here: :func:`warp_view_inverse` (the view synthesis of self-supervised depth and
ego-motion training) and :func:`warp_view_forward`, its z-buffered splatting counterpart. For
every destination pixel ``p_dst`` with depth ``d``, the inverse warp unprojects
``p_dst`` through ``camera_dst``, scales the ray to ``d``, moves it by ``src_from_dst`` and
samples ``image_src`` where ``camera_src`` projects it. Sampling is ``sampling.py``, the
2D warps ``warp2d.py``, the photometric loss ``losses.py``.

See docs/warping.md, "The depth warps, step by step".
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import Any

import numpy as np

from camgeo import _backend, _validation
from camgeo._validation import as_float_arrays, broadcast_batch, check_choice, shape_text
from camgeo.camera.camera import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.imaging import sampling as _s
from camgeo.lie.se3 import Pose

__all__ = ["warp_view_inverse", "warp_view_forward", "DEPTH_KINDS", "warp_inverse", "warp_forward"]

#: What a depth map holds: ``"z"`` (along the optical axis) or ``"range"`` (along the ray).
DEPTH_KINDS = ("z", "range")


# Validation -------------------------------------------------------------------------------


def _image_size(xp, image) -> tuple[int, int]:
    """``(width, height)`` of a validated image (NumPy (H, W[, C]); torch (..., C, H, W))."""
    if _backend.is_torch(image):
        return int(image.shape[-1]), int(image.shape[-2])
    return int(image.shape[1]), int(image.shape[0])


def _check_depth(depth, xp, image, name: str):
    """``depth`` as a floating array of the image's backend, shape batch + (H, W).

    Torch: ``(..., 1, H, W)`` when it has as many axes as the image (a
    one-channel image), else ``(..., H, W)``. NumPy: ``(..., H, W)``. Integer
    depths become float64; floating depths keep their dtype.
    """
    if isinstance(depth, str | bytes) or depth is None:
        raise TypeError(f"{name} must be a real-valued array; got {type(depth).__name__}")
    if _backend.is_torch(depth) != _backend.is_torch(image):
        kinds = ("a torch tensor", "a NumPy array")
        given, wanted = kinds if _backend.is_torch(depth) else kinds[::-1]
        raise TypeError(f"{name} is {given} but the image is {wanted}: pass both on one backend")
    if not _backend.is_torch(depth):
        depth = np.asarray(depth)
    shape = tuple(int(n) for n in depth.shape)
    if _backend.is_torch(image) and len(shape) == image.ndim:
        if shape[-3] != 1:
            raise _validation.shape_error(name, "(..., 1, H, W) or (..., H, W)", shape)
        depth = depth[..., 0, :, :]
        shape = shape[:-3] + shape[-2:]
    if len(shape) < 2:
        raise _validation.shape_error(name, "(..., H, W)", shape)
    if any(n == 0 for n in shape):
        raise ValueError(f"{name} must not be empty; got shape {shape_text(shape)}")
    if not (_s.is_float(xp, depth.dtype) or _s.is_int(xp, depth.dtype)):
        dtype = str(depth.dtype).removeprefix("torch.")
        raise TypeError(f"{name} must be a real-valued array; got dtype {dtype}")
    if not _s.is_float(xp, depth.dtype):
        depth = xp.astype(depth, xp.float64)
    return depth


def _check_camera(camera, name: str) -> Camera:
    if not isinstance(camera, Camera):
        raise TypeError(f"{name} must be a Camera; got {type(camera).__name__}")
    as_float_arrays({f"{name}.model.params": (camera.model.params, None)})
    return camera


def _check_size(name: str, size: tuple[int, int], camera: Camera, camera_name: str) -> None:
    if camera.image_size is not None and tuple(camera.image_size) != size:
        raise ValueError(
            f"{name} has size {size} (width, height) but {camera_name}.image_size is "
            f"{tuple(camera.image_size)}"
        )


def _relative_pose(pose, cameras: dict[str, Camera], name: str) -> Pose:
    """``pose`` (named ``to_from_from``) validated, or composed from the cameras' poses."""
    to, frm = name.split("_from_")
    if pose is None:
        for label in (to, frm):
            _check_pose_values(cameras[label].cam_from_world, f"camera_{label}.cam_from_world")
        cam_to = cameras[to].cam_from_world.with_frames(None)
        return cam_to @ cameras[frm].world_from_cam.with_frames(None)
    if not isinstance(pose, Pose):
        hint = " (use Pose.from_matrix for a 4x4 matrix)" if hasattr(pose, "shape") else ""
        raise TypeError(f"{name} must be a Pose or None; got {type(pose).__name__}{hint}")
    _check_pose_values(pose, name)
    return pose


def _check_pose_values(pose: Pose, name: str) -> None:
    as_float_arrays(
        {f"{name}.rotation": (pose.rotation, None), f"{name}.translation": (pose.translation, None)}
    )


def _on(value, xp, dtype, device):
    return _backend.convert(value, xp, dtype, device)


def _pixel_grid(xp, width: int, height: int, dtype, device):
    """Pixel centres of a (width, height) image in raster order, shape (H * W, 2)."""
    u = _s.arange(xp, width, dtype, device)
    v = _s.arange(xp, height, dtype, device)
    u = xp.reshape(xp.broadcast_to(u[None, :], (height, width)), (-1,))
    v = xp.reshape(xp.broadcast_to(v[:, None], (height, width)), (-1,))
    return xp.stack([u, v], axis=-1)


def _points_from_depth(xp, camera: Camera, depth_flat, depth_kind, width, height, dtype, device):
    """Camera-frame points (..., N, 3) of every pixel, and their validity (..., N).

    Invalid where the depth is 0, negative or not finite, where the lens map
    cannot be inverted, and (z-depth) where the ray does not point forward.
    Invalid points hold finite placeholders (depth 1), so that gradients stay finite.
    """
    model = camera.model.with_params(_on(camera.model.params, xp, dtype, device))
    grid = _pixel_grid(xp, width, height, dtype, device)
    rays, valid = model.unproject(grid, check_finite=False)
    depth_ok = (depth_flat > 0) & xp.isfinite(depth_flat)
    one = xp.ones_like(depth_flat)
    safe = xp.where(depth_ok, depth_flat, one)
    if depth_kind == "z":
        rz = rays[..., 2]
        forward = rz > 0
        scale = safe / xp.where(forward, rz, xp.ones_like(rz))
        valid = valid & forward
    else:
        scale = safe
    return rays * scale[..., None], valid & depth_ok


def _transform(xp, pose: Pose, points, dtype, device):
    """``pose.apply(points)`` for points (..., N, 3) whose batch broadcasts with the pose's."""
    rotation = _on(pose.rotation, xp, dtype, device)
    translation = _on(pose.translation, xp, dtype, device)
    return points @ xp.matrix_transpose(rotation) + translation[..., None, :]


def _project(xp, model, points):
    """``model.project(points)``; an undistorted pinhole model takes the plain formula.

    ``u = fx x / z + skew y / z + cx``, ``v = fy y / z + cy``, valid where
    ``z > 0`` (what :class:`PinholeModel` computes without distortion, held
    to it by the tests), in a few array operations instead of the model's
    general lens machinery: the projection is the warp's hot spot.
    """
    if not isinstance(model, PinholeModel) or model.num_distortion != 0:
        return model.project(points, check_finite=False)
    params = model.params[..., None, :]
    z = points[..., 2]
    valid = z > 0
    inv_z = 1.0 / xp.where(valid, z, xp.ones_like(z))
    x, y = points[..., 0] * inv_z, points[..., 1] * inv_z
    u = params[..., 0] * x + params[..., 2]
    if model.has_skew:
        u = u + params[..., 4] * y
    v = params[..., 1] * y + params[..., 3]
    return xp.stack([u, v], axis=-1), valid


def _compute_dtype(xp, depth, image):
    """The dtype the geometry runs in: the depth's, or float64 beside a float64 image."""
    if depth.dtype == xp.float64 or image.dtype == xp.float64:
        return xp.float64
    return depth.dtype if depth.dtype in (xp.float32,) else xp.float64


def _prepare(image, depth, camera_src, camera_dst, pose, depth_kind, depth_of: str):
    """Shared validation: (xp, image, depth, pose, dtype, device, (width, height), image size).

    ``depth_of`` is the view the depth belongs to: ``"dst"`` for the inverse
    warp (the pose is ``src_from_dst``), ``"src"`` for the forward warp
    (``dst_from_src``). The sizes are the depth's and the image's ``(width, height)``.
    """
    image_name, depth_name = "image_src", f"depth_{depth_of}"
    pose_name = "src_from_dst" if depth_of == "dst" else "dst_from_src"
    xp, image = _s.check_image(image, image_name)
    depth = _check_depth(depth, xp, image, depth_name)
    check_choice("depth_kind", depth_kind, DEPTH_KINDS)
    _check_camera(camera_src, "camera_src")
    _check_camera(camera_dst, "camera_dst")
    pose = _relative_pose(pose, {"src": camera_src, "dst": camera_dst}, pose_name)
    device = getattr(image, "device", None)
    if _backend.is_torch(depth) and depth.device != device:
        raise ValueError(f"{depth_name} is on {depth.device} but {image_name} is on {device}")
    size = (int(depth.shape[-1]), int(depth.shape[-2]))
    dtype = _compute_dtype(xp, depth, image)
    return xp, image, depth, pose, dtype, device, size, _image_size(xp, image)


def _batch(xp, image, depth, camera_src, camera_dst, pose):
    image_batch = tuple(int(n) for n in image.shape[:-3]) if _backend.is_torch(image) else ()
    return broadcast_batch(
        {
            "image_src": image_batch,
            "depth": tuple(int(n) for n in depth.shape[:-2]),
            "camera_src": camera_src.shape,
            "camera_dst": camera_dst.shape,
            "pose": pose.shape,
        }
    )


def _layout_for(xp, image, batch):
    """The image's sampling layout with as many batch axes as ``batch`` (torch)."""
    if _backend.is_torch(image) and image.ndim - 3 < len(batch):
        lead = (1,) * (len(batch) - (image.ndim - 3))
        image = xp.reshape(image, lead + tuple(image.shape))
    return _s.image_layout(xp, image)


def _moved_pixels(xp, depth, camera_from, camera_to, pose, depth_kind, dtype, device):
    """Every pixel of ``depth`` (batch + (H, W)) seen from ``camera_to``: both warps' geometry.

    Backprojects each pixel centre of ``camera_from`` with its depth, moves the
    point by ``pose`` (``to_from_from``) and projects it with ``camera_to``'s
    model. Returns the moved points (..., H * W, 3), their pixels (..., H * W, 2)
    and their validity (..., H * W): a depth, and in ``camera_to``'s field of view.
    """
    width, height = int(depth.shape[-1]), int(depth.shape[-2])
    if depth.dtype != dtype:
        depth = xp.astype(depth, dtype)
    depth_flat = xp.reshape(depth, tuple(depth.shape[:-2]) + (width * height,))
    points_from, valid = _points_from_depth(
        xp, camera_from, depth_flat, depth_kind, width, height, dtype, device
    )
    points_to = _transform(xp, pose, points_from, dtype, device)
    model_to = camera_to.model.with_params(_on(camera_to.model.params, xp, dtype, device))
    pixels, in_view = _project(xp, model_to, points_to)
    return points_to, pixels, valid & in_view


# The inverse warp -------------------------------------------------------------------------


def warp_view_inverse(
    image_src: Any,
    depth_dst: Any,
    camera_src: Camera,
    camera_dst: Camera,
    src_from_dst: Pose | None = None,
    *,
    depth_kind: str = "z",
    interpolation: str = "bilinear",
    padding: str = "constant",
    fill: float = 0.0,
    exact: bool = False,
):
    """Synthesize the destination view from the source image and the destination's depth.

    Each destination pixel is backprojected with its depth, moved into the source
    frame, projected by the source camera and sampled there. Pixels are ``(x, y)``.

    Parameters
    ----------
    image_src : ndarray (H_src, W_src) or (H_src, W_src, C); or Tensor (..., C, H_src, W_src)
        The source image, any integer or floating dtype.
    depth_dst : ndarray, shape (..., H, W); or Tensor, shape (..., 1, H, W) or (..., H, W)
        The destination's depth per pixel, in the poses' length unit. 0, negative
        and NaN mean "no depth" (masked). Batch axes broadcast with the image's.
    camera_src, camera_dst : Camera
        The cameras; ``image_size``, where known, ``(W_src, H_src)`` and ``(W, H)``.
    src_from_dst : Pose, optional
        Maps destination-frame points into the source frame. None (default):
        ``camera_src.cam_from_world @ camera_dst.world_from_cam``.
    depth_kind : {"z", "range"}
        z in the destination frame, or distance along the ray (fisheye needs it).
    interpolation : {"bilinear", "nearest"}
        As in :func:`~camgeo.imaging.sample_image`.
    padding : {"constant", "edge", "mask"}
        As in :func:`~camgeo.imaging.sample_image`; the mask is always returned.
    fill : float
        The value of invalid pixels (and of the border for ``"constant"``).
    exact : bool
        Torch only: True forces camgeo's exact kernel over ``grid_sample``.

    Returns
    -------
    warped : ndarray, shape batch + (H, W) (+ (C,)); or Tensor, shape batch + (C, H, W)
        The source image seen from the destination camera, in the image's dtype.
    valid : same backend, bool, shape batch + (H, W)
        True where the pixel has a depth, lies in the source camera's field of
        view and projects into the source image. Occlusions are not detected.

    Raises
    ------
    ValueError
        If a shape, an image size or an option is wrong, the batch shapes do not
        broadcast, or a pose or camera is not finite.
    TypeError
        If the image or depth is not real-valued or on another backend, or a
        camera or pose has the wrong type.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=10.0, image_size=(4, 3))
    >>> image = np.arange(12.0).reshape(3, 4)
    >>> src_from_dst = Pose(np.eye(3), [0.2, 0.0, 0.0])   # 1 px to the right at depth 2
    >>> warped, valid = warp_view_inverse(image, np.full((3, 4), 2.0), camera, camera, src_from_dst)
    >>> warped[0], valid[0]
    (array([1., 2., 3., 0.]), array([ True,  True,  True, False]))

    See docs/warping.md, "warp_view_inverse".
    """
    _s.check_options(interpolation, padding)
    fill = _s.check_fill(fill)
    xp, image, depth, pose, dtype, device, (width, height), src_size = _prepare(
        image_src, depth_dst, camera_src, camera_dst, src_from_dst, depth_kind, "dst"
    )
    _check_size("image_src", src_size, camera_src, "camera_src")
    _check_size("depth_dst", (width, height), camera_dst, "camera_dst")
    if (
        camera_src.image_size is None
        and camera_dst.image_size is None
        and src_size
        != (
            width,
            height,
        )
    ):
        raise ValueError(
            f"image_src has size {src_size} but depth_dst has size {(width, height)} "
            "(width, height); they may differ only where the cameras' image sizes say so"
        )
    batch = _batch(xp, image, depth, camera_src, camera_dst, pose)
    count = width * height
    _, pixels, valid = _moved_pixels(
        xp, depth, camera_dst, camera_src, pose, depth_kind, dtype, device
    )
    pixels = xp.reshape(xp.broadcast_to(pixels, batch + (count, 2)), batch + (height, width, 2))
    valid = xp.reshape(xp.broadcast_to(valid, batch + (count,)), batch + (height, width))
    if not exact and _grid_sample_applies(image, pixels, interpolation, padding, fill):
        return _grid_sample(image, pixels, valid, batch, padding, fill)
    layout = _layout_for(xp, image, batch)
    if layout.is_torch:
        sample_batch, sample_shape = batch, (height, width)
    else:
        sample_batch, sample_shape = (), batch + (height, width)
    with np.errstate(invalid="ignore"):
        return _s.sample_batched(
            layout,
            pixels,
            sample_batch,
            sample_shape,
            interpolation=interpolation,
            padding=padding,
            fill=fill,
            output_kind=None,
            valid_in=valid,
        )


def _grid_sample_applies(image, pixels, interpolation, padding, fill) -> bool:
    if not _backend.is_torch(image) or interpolation != "bilinear":
        return False
    if image.dtype != pixels.dtype or image.shape[-1] < 2 or image.shape[-2] < 2:
        return False
    return padding != "constant" or fill == 0.0


def _grid_sample(image, pixels, valid, batch, padding, fill):
    """Bilinear samples by ``torch.nn.functional.grid_sample``, then the mask.

    ``align_corners=True`` puts the normalized coordinates -1 and +1 on the
    outer pixel centres, camgeo's pixel convention; ``padding_mode="zeros"``
    is the ``"constant"`` padding with fill 0 and ``"border"`` the ``"edge"``
    padding (clamping the coordinates replicates the edge pixels).
    """
    # torch is optional (camgeo[torch]); a tensor argument means it is installed
    import torch

    height_src, width_src = int(image.shape[-2]), int(image.shape[-1])
    channels = int(image.shape[-3])
    height, width = int(pixels.shape[-3]), int(pixels.shape[-2])
    count = math.prod(batch)
    source = torch.broadcast_to(image, batch + tuple(image.shape[-3:]))
    source = source.reshape((count, channels, height_src, width_src))
    x, y = pixels[..., 0], pixels[..., 1]
    grid = torch.stack([x * (2.0 / (width_src - 1)) - 1.0, y * (2.0 / (height_src - 1)) - 1.0], -1)
    grid = grid.reshape((count, height, width, 2))
    mode = "zeros" if padding == "constant" else "border"
    values = torch.nn.functional.grid_sample(
        source, grid, mode="bilinear", padding_mode=mode, align_corners=True
    )
    values = values.reshape(batch + (channels, height, width))
    inside = (x >= -0.5) & (x <= width_src - 0.5) & (y >= -0.5) & (y <= height_src - 0.5)
    keep = valid & inside if padding == "mask" else valid
    fill_value = torch.tensor(fill, dtype=values.dtype, device=values.device)
    return torch.where(keep[..., None, :, :], values, fill_value), valid & inside


# The forward warp -------------------------------------------------------------------------


def warp_view_forward(
    image_src: Any,
    depth_src: Any,
    camera_src: Camera,
    camera_dst: Camera,
    dst_from_src: Pose | None = None,
    *,
    depth_kind: str = "z",
    fill: float = 0.0,
):
    """Splat every source pixel into the destination camera, nearest surface first (z-buffer).

    Each source pixel is backprojected with its depth, moved into the
    destination frame and lands on the nearest destination pixel; the point
    nearest the destination camera wins. Unreached pixels are holes.

    Parameters
    ----------
    image_src : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        The source image, any integer or floating dtype.
    depth_src : ndarray, shape (..., H, W); or Tensor, shape (..., 1, H, W) or (..., H, W)
        The source view's depth (z, or the range along the ray with
        ``depth_kind="range"``), the same (H, W) as ``image_src``; 0, negative
        and NaN mean "no depth": those pixels are not splatted.
    camera_src, camera_dst : Camera
        The cameras; ``camera_src.image_size``, where known, must be ``(W, H)``.
        The destination image has ``camera_dst.image_size`` (``(W, H)`` when None).
    dst_from_src : Pose, optional
        Maps source-frame points into the destination frame. When given, the
        cameras' own poses are not used; when None, it is
        ``camera_dst.cam_from_world @ camera_src.world_from_cam``.
    depth_kind : {"z", "range"}
        What ``depth_src`` holds.
    fill : float
        The value of holes.

    Returns
    -------
    warped : ndarray, shape batch + (H_dst, W_dst) (+ (C,)); or Tensor, batch + (C, H_dst, W_dst)
        The destination image in the source's dtype; holes hold ``fill``.
    valid : same backend, bool, shape batch + (H_dst, W_dst)
        True where a source pixel landed; False marks a hole.

    Raises
    ------
    ValueError, TypeError
        As for :func:`warp_view_inverse`; also if ``image_src`` and ``depth_src``
        differ in size.

    Examples
    --------
    The near pixel (11) and the one after it (12) land on one pixel; 11 wins:

    >>> from camgeo.camera import create_camera
    >>> row = create_camera(fx=10.0, image_size=(4, 1))
    >>> depth = np.array([[2.0, 1.0, 2.0, 2.0]])
    >>> shift = Pose(np.eye(3), [0.2, 0.0, 0.0])
    >>> warp_view_forward(np.array([[10.0, 11.0, 12.0, 13.0]]), depth, row, row, shift)
    (array([[ 0., 10.,  0., 11.]]), array([[False,  True, False,  True]]))

    See docs/warping.md, "warp_view_forward".
    """
    fill = _s.check_fill(fill)
    xp, image, depth, pose, dtype, device, (width, height), src_size = _prepare(
        image_src, depth_src, camera_src, camera_dst, dst_from_src, depth_kind, "src"
    )
    if src_size != (width, height):
        raise ValueError(
            f"image_src has size {src_size} but depth_src has size {(width, height)} "
            "(width, height); they must agree"
        )
    _check_size("image_src", src_size, camera_src, "camera_src")
    width_dst, height_dst = camera_dst.image_size or (width, height)
    batch = _batch(xp, image, depth, camera_src, camera_dst, pose)
    count, count_dst = width * height, width_dst * height_dst
    points_dst, pixels, valid = _moved_pixels(
        xp, depth, camera_src, camera_dst, pose, depth_kind, dtype, device
    )
    distance = xp.linalg.vector_norm(points_dst, axis=-1)
    n_batch = math.prod(batch)
    flat = (n_batch * count,)
    pixels = xp.reshape(xp.broadcast_to(pixels, batch + (count, 2)), flat + (2,))
    valid = xp.reshape(xp.broadcast_to(valid, batch + (count,)), flat)
    distance = xp.reshape(xp.broadcast_to(distance, batch + (count,)), flat)
    # Round half up, as Camera.in_image does: the image covers [-0.5, W - 0.5).
    margin = _s._CLIP_MARGIN
    col = xp.floor(xp.clip(pixels[:, 0], -margin, width_dst + margin) + 0.5)
    row = xp.floor(xp.clip(pixels[:, 1], -margin, height_dst + margin) + 0.5)
    col, row = xp.astype(col, xp.int64), xp.astype(row, xp.int64)
    inside = valid & (col >= 0) & (col < width_dst) & (row >= 0) & (row < height_dst)
    item = xp.reshape(_s.arange(xp, n_batch, xp.int64, device), (-1, 1))
    target_base = xp.reshape(xp.broadcast_to(item * count_dst, (n_batch, count)), (-1,))
    size = n_batch * count_dst
    target = target_base + xp.clip(row, 0, height_dst - 1) * width_dst
    target = target + xp.clip(col, 0, width_dst - 1)
    target = xp.where(inside, target, xp.full_like(target, size))  # a dump slot past the end
    layout = _layout_for(xp, image, batch)
    pixel = xp.reshape(_s.arange(xp, count, xp.int64, device), (1, -1))
    source_rows = xp.reshape(_s.batch_base(layout, batch) + pixel, (-1,))
    fill_value = _s.fill_as_image_value(layout, fill)
    values, covered = _s.splat_nearest(
        layout, source_rows, target, distance, inside, size, fill_value
    )
    if values.dtype != layout.dtype:
        values = xp.astype(values, layout.dtype)
    valid = xp.reshape(covered, batch + (height_dst, width_dst))
    if layout.is_torch:
        values = xp.reshape(values, batch + (height_dst, width_dst, layout.channels))
        return xp.moveaxis(values, -1, -3), valid
    shape = batch + (height_dst, width_dst) + (() if layout.gray else (layout.channels,))
    return xp.reshape(values, shape), valid


# The names before ``warp_view_*`` (deprecated) --------------------------------------------


def _deprecated_alias(function, old_name: str):
    """``function`` under ``old_name``, warning that the name is deprecated on every call."""
    new_name = function.__name__

    @functools.wraps(function)
    def alias(*args, **kwargs):
        warnings.warn(
            f"camgeo.imaging.{old_name} is deprecated and will be removed in the next "
            f"release; use camgeo.imaging.{new_name}",
            DeprecationWarning,
            stacklevel=2,
        )
        return function(*args, **kwargs)

    alias.__name__ = alias.__qualname__ = old_name
    alias.__doc__ = f"Deprecated name of :func:`{new_name}` (removed in the next release)."
    return alias


warp_inverse = _deprecated_alias(warp_view_inverse, "warp_inverse")
warp_forward = _deprecated_alias(warp_view_forward, "warp_forward")

"""Sampling an image at (sub)pixel coordinates: nearest and bilinear, three border rules.

Lives here: :func:`sample_image` and the machinery the warps share with it (image
layouts, the exact bilinear and nearest kernels, the ``cv2.remap`` fast path). The warps
live in ``warp2d.py``. Pixels are ``(x, y)``, integers at pixel centres, ``(0, 0)`` the
centre of the top-left pixel (docs/conventions.md, "Pixels and images"). One array-API
implementation serves NumPy and torch (differentiable); NumPy takes ``cv2.remap`` where
it applies, held to the exact kernel by the tests.

See docs/warping.md, "Sampling an image".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import (
    as_float_arrays,
    broadcast_batch,
    check_choice,
    check_real,
    check_shape,
    shape_error,
    shape_text,
)

__all__ = ["sample_image", "INTERPOLATIONS", "PADDINGS"]

#: The interpolation names :func:`sample_image` and the warps accept.
INTERPOLATIONS = ("nearest", "bilinear")
#: The out-of-bounds rules :func:`sample_image` and the inverse warp accept.
PADDINGS = ("constant", "edge", "mask")

_OUTPUT_DTYPES = ("float32", "float64")

# Image dtypes cv2.remap takes (measured on OpenCV 4.10 and 5.1: int8, int32 and
# float16 are refused; float64 is accepted but its bilinear weights are quantized
# to 1/32 px, so float64 images, whose users ask for precision, take the exact path).
_REMAP_DTYPES = (np.uint8, np.uint16, np.int16, np.float32)
# cv2.remap refuses images and maps with a side of SHRT_MAX (32767) or more.
_REMAP_MAX_SIDE = 32766
# OpenCV 5.1 remaps up to 127 channels correctly, but its border value is a
# 4-entry Scalar and OpenCV 4 documents remap for 1 to 4 channels: images with
# more channels take the exact path.
_REMAP_MAX_CHANNELS = 4
# cv2.remap turns a coordinate into fixed point as round(32 x) in int32: at
# |x| >= 2**26 that overflows, and OpenCV 4.10 then samples the wrong edge
# under BORDER_REPLICATE (measured: x = 7e7 gives column 0 instead of W - 1;
# OpenCV 5.1 saturates correctly). Maps whose coordinates may exceed 2**25 (a
# margin of 2) are clipped to just outside the image first, which changes no
# value: every sample beyond the clip bound is all fill or all edge.
_REMAP_SAFE_COORDINATE = float(2**25)
# Rows of the 2D map a flat list of pixels is folded into for cv2.remap.
_REMAP_FOLD = 1024
# Kernels clip coordinates to [-2, side + 1] before flooring: beyond that every
# neighbour is out of the image, so the value does not change, and the integer
# conversion cannot overflow.
_CLIP_MARGIN = 2.0


@dataclass(frozen=True)
class _Layout:
    """An image seen as rows of channels: ``flat`` is (prod(batch) * H * W, C).

    ``batch`` is the torch image's batch shape (``()`` for NumPy images),
    ``gray`` marks a NumPy (H, W) image (its output has no channel axis) and
    ``dtype`` is the image's own dtype; ``flat`` holds torch uint16, uint32 and
    uint64 images as int64, which torch can gather.
    """

    xp: Any
    is_torch: bool
    flat: Any
    batch: tuple[int, ...]
    height: int
    width: int
    channels: int
    gray: bool
    dtype: Any
    device: Any


# Validation -------------------------------------------------------------------------------


def is_float(xp, dtype) -> bool:
    return bool(xp.isdtype(dtype, "real floating"))


def is_int(xp, dtype) -> bool:
    return bool(xp.isdtype(dtype, "integral"))


def check_image(image, name: str = "image"):
    """Validate an image; return ``(xp, image)``.

    NumPy images (and lists) must be ``(H, W)`` or ``(H, W, C)``, torch images
    ``(..., C, H, W)``, with every side >= 1 and a real dtype (integer or
    floating; bool and complex are refused). Their values are not examined:
    NaN pixels are allowed (a depth map's "no depth") and propagate.
    """
    if isinstance(image, str | bytes) or image is None:
        raise TypeError(f"{name} must be a real-valued array; got {type(image).__name__}")
    if _backend.is_torch(image):
        xp = _backend.namespace(image)
        shape = tuple(image.shape)
        if len(shape) < 3:
            raise shape_error(name, "(..., C, H, W) for a torch tensor", shape)
        check_shape(name, shape, "(..., C, H, W)")
        if any(n == 0 for n in shape):
            raise ValueError(f"{name} must not be empty; got shape {shape_text(shape)}")
    else:
        xp = _backend.numpy_xp
        if not isinstance(image, np.ndarray):
            try:
                image = np.asarray(image)
            except (ValueError, TypeError) as error:
                raise TypeError(f"{name} must be a real-valued array; got {error}") from None
        shape = image.shape
        if image.ndim not in (2, 3):
            raise shape_error(name, "(H, W) or (H, W, C) for a NumPy array", shape)
        if any(n == 0 for n in shape):
            raise ValueError(f"{name} must not be empty; got shape {shape_text(shape)}")
    dtype = image.dtype
    if not (is_int(xp, dtype) or is_float(xp, dtype)):
        raise TypeError(
            f"{name} must be a real-valued array (integer or floating); "
            f"got dtype {str(dtype).removeprefix('torch.')}"
        )
    return xp, image


def check_pixels(pixels, xp, *, device=None, check_finite: bool = True, name: str = "pixels"):
    """Validate ``pixels`` (..., 2) and move them to the image's backend (``xp``).

    A torch image takes NumPy arrays and lists as pixels (moved to its device);
    a NumPy image refuses torch pixels, because the two backends lay images out
    differently. The dtype is the pixels' own floating dtype (float32 is kept;
    integers and lists become float64).
    """
    if xp is _backend.numpy_xp and _backend.is_torch(pixels):
        raise TypeError(
            f"{name} is a torch tensor but the image is a NumPy array: pass both as NumPy "
            "(image (H, W[, C])) or both as torch (image (..., C, H, W))"
        )
    _, (pixels,), _ = as_float_arrays({name: (pixels, "(..., 2)")}, check_finite=False)
    if xp is not _backend.numpy_xp:
        if not _backend.is_torch(pixels):
            dtype = xp.float32 if pixels.dtype == np.float32 else xp.float64
            pixels = _backend.convert(pixels, xp, dtype, device)
        elif pixels.device != device:
            raise ValueError(f"{name} is on {pixels.device} but the image is on {device}")
    if any(int(n) == 0 for n in pixels.shape):
        raise ValueError(f"{name} must not be empty; got shape {shape_text(tuple(pixels.shape))}")
    if check_finite:
        # One namespace, one message format (docs/architecture.md, "Bad input").
        as_float_arrays({name: (pixels, None)}, check_finite=True)
    return pixels


def check_fill(fill) -> float:
    """``fill`` as a finite float (a real scalar)."""
    return check_real("fill", fill)


def check_output_dtype(output_dtype) -> str | None:
    """``None``, ``"float32"`` or ``"float64"`` from a name or a NumPy/torch dtype."""
    if output_dtype is None:
        return None
    if isinstance(output_dtype, str):
        name = output_dtype
    elif type(output_dtype).__module__ == "torch":
        name = str(output_dtype).removeprefix("torch.")
    else:
        try:
            name = np.dtype(output_dtype).name
        except TypeError:
            name = repr(output_dtype)
    if name not in _OUTPUT_DTYPES:
        raise ValueError(
            "output_dtype must be one of None, 'float32', 'float64' (or the matching NumPy or "
            f"torch dtype); got {output_dtype!r}"
        )
    return name


def check_options(interpolation, padding) -> None:
    check_choice("interpolation", interpolation, INTERPOLATIONS)
    check_choice("padding", padding, PADDINGS)


# Layout -----------------------------------------------------------------------------------


def image_layout(xp, image) -> _Layout:
    """The image as rows of channels (see :class:`_Layout`)."""
    if _backend.is_torch(image):
        # torch is optional (camgeo[torch]); a tensor argument means it is installed
        import torch

        batch = tuple(int(n) for n in image.shape[:-3])
        channels, height, width = (int(n) for n in image.shape[-3:])
        flat = xp.reshape(xp.moveaxis(image, -3, -1), (-1, channels))
        if image.dtype in (torch.uint16, torch.uint32, torch.uint64):
            flat = flat.to(torch.int64)
        return _Layout(
            xp, True, flat, batch, height, width, channels, False, image.dtype, image.device
        )
    height, width = image.shape[:2]
    channels = image.shape[2] if image.ndim == 3 else 1
    flat = np.reshape(image, (height * width, channels))
    return _Layout(xp, False, flat, (), height, width, channels, image.ndim == 2, image.dtype, None)


def compute_dtype(layout: _Layout, pixels_dtype, output_kind: str | None):
    """The floating dtype the interpolation runs in.

    float64 where anything asks for it (a float64 image, float64 pixels, a
    float64 output) or where float32 cannot hold the image's integers exactly
    (integers of 4 bytes or more); float32 otherwise, so that uint8, uint16,
    float16 and float32 images sampled at float32 pixels stay in float32.
    """
    xp = layout.xp
    wide_int = is_int(xp, layout.dtype) and _itemsize(layout) >= 4
    if (
        output_kind == "float64"
        or layout.dtype == xp.float64
        or pixels_dtype == xp.float64
        or wide_int
    ):
        return xp.float64
    return xp.float32


def _itemsize(layout: _Layout) -> int:
    if layout.is_torch:
        return layout.dtype.itemsize
    return np.dtype(layout.dtype).itemsize


def fill_as_image_value(layout: _Layout, fill: float) -> float:
    """``fill`` converted to the image's dtype: rounded half to even and clipped for integers.

    The image is extended by this value, as cv2.remap's border value is
    converted to the image type before it is interpolated.
    """
    xp = layout.xp
    if is_int(xp, layout.dtype):
        info = _iinfo(layout)
        return float(min(max(round(fill), info.min), info.max))  # round() is half to even
    if layout.is_torch:
        # torch is optional (camgeo[torch]); a tensor argument means it is installed
        import torch

        return float(torch.tensor(fill, dtype=layout.dtype))
    return float(np.asarray(fill, dtype=layout.dtype))


def _iinfo(layout: _Layout):
    if layout.is_torch:
        # torch is optional (camgeo[torch]); a tensor argument means it is installed
        import torch

        return torch.iinfo(layout.dtype)
    return np.iinfo(layout.dtype)


def to_output(layout: _Layout, values, output_kind: str | None):
    """Cast interpolated floats to the output dtype.

    Integer images without ``output_kind``: rounded half to even, clipped to
    the dtype's range, cast back. Otherwise the requested float dtype, or the
    image's own floating dtype.
    """
    xp = layout.xp
    if output_kind is not None:
        target = getattr(xp, output_kind)
        return values if values.dtype == target else xp.astype(values, target)
    if is_int(xp, layout.dtype):
        info = _iinfo(layout)
        rounded = xp.clip(xp.round(values), float(info.min), float(info.max))
        return xp.astype(rounded, layout.dtype)
    return values if values.dtype == layout.dtype else xp.astype(values, layout.dtype)


def arange(xp, n, dtype, device):
    if device is None:
        return xp.arange(n, dtype=dtype)
    return xp.arange(n, dtype=dtype, device=device)


def batch_base(layout: _Layout, batch: tuple[int, ...]):
    """Row offset into ``layout.flat`` of each item of the broadcast ``batch``: (prod(batch), 1).

    Items of a broadcast image batch share rows (the image is not copied).
    """
    xp = layout.xp
    count = math.prod(layout.batch)
    index = arange(xp, count, xp.int64, layout.device)
    index = xp.reshape(index, layout.batch) if layout.batch else xp.reshape(index, ())
    index = xp.broadcast_to(index, batch)
    return xp.reshape(index, (-1, 1)) * (layout.height * layout.width)


def scatter_min(xp, size: int, index, values, initial):
    """``out[j] = min(initial, min of values[i] with index[i] == j)``, shape (size,)."""
    if xp is _backend.numpy_xp:
        out = np.full(size, initial, dtype=values.dtype)
        np.minimum.at(out, index, values)
        return out
    # torch is optional (camgeo[torch]); a tensor argument means it is installed
    import torch

    out = torch.full((size,), initial, dtype=values.dtype, device=values.device)
    return out.scatter_reduce(0, index, values, reduce="amin", include_self=True)


def splat_nearest(layout: _Layout, source_rows, target, key, inside, size: int, fill_value):
    """The forward warps' z-buffer: each destination slot takes its source with the least key.

    ``target`` (M,) is each source's slot in ``[0, size)`` (``size`` itself where
    it lands nowhere), ``key`` (M,) what ranks the sources landing on one slot
    (of equal keys, the first in order wins), ``inside`` (M,) which sources
    land at all, ``source_rows`` (M,) their rows in ``layout.flat``. Two
    scatter-minimum passes, the key then the order, leave no ties, so the
    result is deterministic. Returns the values (size, C) in the image's
    dtype, ``fill_value`` where nothing landed, and that coverage (size,).
    """
    xp = layout.xp
    if layout.is_torch:
        key = key.detach()  # the z-buffer is a choice, not differentiable
    infinity = float("inf")
    key = xp.where(inside, key, xp.full_like(key, infinity))
    nearest = scatter_min(xp, size + 1, target, key, infinity)
    nobody = int(key.shape[0])
    order = arange(xp, nobody, xp.int64, layout.device)
    contender = inside & (key == xp.take(nearest, target, axis=0))
    contender = xp.where(contender, order, xp.full_like(order, nobody))
    winner = scatter_min(xp, size + 1, target, contender, nobody)[:size]
    covered = winner < nobody
    rows = xp.take(source_rows, xp.where(covered, winner, xp.zeros_like(winner)), axis=0)
    values = gather_rows(layout, xp.reshape(rows, (1, -1)), None)[0]
    fill_array = xp.asarray(fill_value, dtype=values.dtype, **device_kw(layout))
    return xp.where(covered[:, None], values, fill_array), covered


# Kernels (array API: the reference, and the torch path) -------------------------------------


def gather_rows(layout: _Layout, index, cdtype, table=None):
    """Rows of ``table`` (``layout.flat`` by default) at ``index`` (nB, M) -> (nB, M, C)."""
    xp = layout.xp
    table = layout.flat if table is None else table
    rows = xp.take(table, xp.reshape(index, (-1,)), axis=0)
    if cdtype is not None and rows.dtype != cdtype:
        rows = xp.astype(rows, cdtype)
    return xp.reshape(rows, tuple(index.shape) + (layout.channels,))


def _with_fill_row(layout: _Layout, fill_value):
    """``layout.flat`` with one more row, every channel ``fill_value``; and that row's index.

    Out-of-image neighbours gather that row instead of being replaced with a
    ``where`` afterwards: one integer ``where`` per neighbour instead of one
    over all channels, and no multiplication by a mask through which a NaN
    pixel could leak in at weight zero.
    """
    xp = layout.xp
    flat = layout.flat
    row = xp.full((1, layout.channels), fill_value, dtype=flat.dtype, **device_kw(layout))
    return xp.concat([flat, row], axis=0), int(flat.shape[0])


def _bilinear(layout: _Layout, base, x, y, padding, fill_value, cdtype):
    """Exact bilinear samples (nB, M, C) in ``cdtype`` and the in-box mask (nB, M).

    ``x``, ``y`` are (nB, M) in ``cdtype``; ``base`` the batch row offsets (nB, 1).
    """
    xp = layout.xp
    height, width = layout.height, layout.width
    xc = xp.clip(x, -_CLIP_MARGIN, width + _CLIP_MARGIN - 1.0)
    yc = xp.clip(y, -_CLIP_MARGIN, height + _CLIP_MARGIN - 1.0)
    x0f, y0f = xp.floor(xc), xp.floor(yc)
    # floor carries no gradient; the fractions carry the whole gradient in x and y.
    fx, fy = xc - x0f, yc - y0f
    x0, y0 = xp.astype(x0f, xp.int64), xp.astype(y0f, xp.int64)
    x1, y1 = x0 + 1, y0 + 1
    cols = [xp.clip(x0, 0, width - 1), xp.clip(x1, 0, width - 1)]
    rows = [base + xp.clip(y0, 0, height - 1) * width, base + xp.clip(y1, 0, height - 1) * width]
    gx, gy = 1.0 - fx, 1.0 - fy
    weights = [[gx * gy, fx * gy], [gx * fy, fx * fy]]
    table = None
    if padding == "constant":
        table, fill_index = _with_fill_row(layout, fill_value)
        in_x = [(x0 >= 0) & (x0 < width), (x1 >= 0) & (x1 < width)]
        in_y = [(y0 >= 0) & (y0 < height), (y1 >= 0) & (y1 < height)]
    values = None
    for j in range(2):
        for i in range(2):
            index = rows[j] + cols[i]
            if padding == "constant":
                index = xp.where(in_x[i] & in_y[j], index, xp.full_like(index, fill_index))
            term = weights[j][i][..., None] * gather_rows(layout, index, cdtype, table)
            values = term if values is None else values + term
    inside = (x >= -0.5) & (x <= width - 0.5) & (y >= -0.5) & (y <= height - 0.5)
    return values, inside


def _nearest(layout: _Layout, base, x, y, padding, fill_value):
    """Nearest samples (nB, M, C) in the gather dtype and the in-image mask (nB, M).

    The pixel is ``(round(x), round(y))`` with round half to even (as cv2.remap).
    """
    xp = layout.xp
    height, width = layout.height, layout.width
    ix = xp.astype(xp.round(xp.clip(x, -_CLIP_MARGIN, width + _CLIP_MARGIN - 1.0)), xp.int64)
    iy = xp.astype(xp.round(xp.clip(y, -_CLIP_MARGIN, height + _CLIP_MARGIN - 1.0)), xp.int64)
    inside = (ix >= 0) & (ix < width) & (iy >= 0) & (iy < height)
    index = base + xp.clip(iy, 0, height - 1) * width + xp.clip(ix, 0, width - 1)
    table = None
    if padding != "edge":
        table, fill_index = _with_fill_row(layout, fill_value)
        index = xp.where(inside, index, xp.full_like(index, fill_index))
    return gather_rows(layout, index, None, table), inside


def device_kw(layout: _Layout) -> dict:
    return {} if layout.device is None else {"device": layout.device}


def sample_flat(layout, base, x, y, *, interpolation, padding, fill, output_kind, valid_in=None):
    """Sample at (nB, M) coordinates: values (nB, M, C) in the output dtype, valid (nB, M).

    ``valid_in`` (nB, M), optional: samples known to be invalid beforehand (a
    warp's points at infinity) get the fill value and ``valid=False`` under
    every padding.
    """
    xp = layout.xp
    fill_value = fill_as_image_value(layout, fill)
    cdtype = x.dtype
    if interpolation == "nearest":
        values, inside = _nearest(layout, base, x, y, padding, fill_value)
        # No arithmetic happened: only the dtype may change.
        target = layout.dtype if output_kind is None else getattr(xp, output_kind)
        if values.dtype != target:
            values = xp.astype(values, target)
    else:
        values, inside = _bilinear(layout, base, x, y, padding, fill_value, cdtype)
        if padding == "mask":
            fill = xp.asarray(fill_value, dtype=cdtype, **device_kw(layout))
            values = xp.where(inside[..., None], values, fill)
        values = to_output(layout, values, output_kind)
    valid = inside
    if valid_in is not None:
        valid = valid & valid_in
        fill = xp.asarray(fill_value, dtype=values.dtype, **device_kw(layout))
        values = xp.where(valid_in[..., None], values, fill)
    return values, valid


# The cv2.remap fast path (NumPy images) -----------------------------------------------------


def remap_applies(layout: _Layout, output_kind: str | None) -> bool:
    """Whether cv2.remap computes this sampling (see the module constants)."""
    if layout.is_torch:
        return False
    dtype = np.dtype(layout.dtype)
    return (
        any(dtype == d for d in _REMAP_DTYPES)
        and layout.channels <= _REMAP_MAX_CHANNELS
        and max(layout.height, layout.width) <= _REMAP_MAX_SIDE
        and (output_kind is None or output_kind == "float32")
    )


def _cv2():
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    return cv2


def opencv_source(layout: _Layout, image, interpolation, padding, fill, output_kind):
    """What every cv2 fast path passes OpenCV: (source, interpolation flag, border mode, fill).

    The source is contiguous, float32 where ``output_kind`` asks for a float
    output, and 2D for one channel; the fill is the image's value of ``fill``.
    """
    cv2 = _cv2()
    src = image if output_kind is None or image.dtype == np.float32 else image.astype(np.float32)
    if src.ndim == 3 and src.shape[2] == 1:
        src = src[:, :, 0]
    src = np.ascontiguousarray(src)
    flag = cv2.INTER_NEAREST if interpolation == "nearest" else cv2.INTER_LINEAR
    border = cv2.BORDER_CONSTANT if padding == "constant" else cv2.BORDER_REPLICATE
    return src, flag, border, fill_as_image_value(layout, fill)


def _remap_needs_range_guard() -> bool:
    return int(_cv2().__version__.split(".")[0]) < 5


def _map_is_safe(map32: np.ndarray) -> bool:
    """One pass: finite, and every |coordinate| below the fixed-point overflow bound.

    The sum of squares is NaN or infinite if any entry is, and bounds the
    largest entry from above (its square root is at least max |x|).
    """
    flat = map32.reshape(-1)
    with np.errstate(over="ignore", invalid="ignore"):
        total = float(flat @ flat)
    return math.isfinite(total) and total < _REMAP_SAFE_COORDINATE**2


def _remap_2d(image, map32, flag, border, value):
    """cv2.remap of a (rows, cols, 2) map with both sides <= SHRT_MAX - 1."""
    return _cv2().remap(image, map32, None, flag, borderMode=border, borderValue=value)


def _remap_any(image, map32, flag, border, value, channels):
    """cv2.remap over a map of any shape (..., 2); returns (prod(...), C)."""
    shape = map32.shape[:-1]
    count = math.prod(shape)
    if (
        len(shape) >= 2
        and math.prod(shape[:-1]) <= _REMAP_MAX_SIDE
        and shape[-1] <= _REMAP_MAX_SIDE
    ):
        folded = map32.reshape(-1, shape[-1], 2)
        return _remap_2d(image, folded, flag, border, value).reshape(count, channels)
    flat = map32.reshape(-1, 2)
    if count <= _REMAP_MAX_SIDE:
        return _remap_2d(image, flat.reshape(1, count, 2), flag, border, value).reshape(
            count, channels
        )
    # A long list of pixels: fold it into rows of _REMAP_FOLD, in chunks that
    # cv2 accepts, padding the last row with a pixel inside the image.
    rows = -(-count // _REMAP_FOLD)
    padded = np.zeros((rows * _REMAP_FOLD, 2), dtype=np.float32)
    padded[:count] = flat
    padded = padded.reshape(rows, _REMAP_FOLD, 2)
    parts = [
        _remap_2d(image, padded[start : start + _REMAP_MAX_SIDE], flag, border, value).reshape(
            -1, channels
        )
        for start in range(0, rows, _REMAP_MAX_SIDE)
    ]
    return np.concatenate(parts, axis=0)[:count]


def sample_remap(
    layout,
    image,
    pixels,
    *,
    interpolation,
    padding,
    fill,
    output_kind,
    check_finite,
    valid_in=None,
    guard=False,
):
    """The cv2.remap fast path: values (M, C) in the output dtype and valid (M,) or None.

    ``pixels`` (..., 2) NumPy, any float dtype (converted to the float32 map
    cv2 takes; float32 pixels are used as they are). ``check_finite`` refuses
    NaN and infinite pixels; ``guard`` (implied by ``check_finite`` and by
    OpenCV 4) clips coordinates beyond the fixed-point range first.
    """
    src, flag, border, fill_value = opencv_source(
        layout, image, interpolation, padding, fill, output_kind
    )
    with np.errstate(over="ignore"):  # float64 beyond float32's range: clipped below
        map32 = np.ascontiguousarray(pixels, dtype=np.float32)
    guard = guard or check_finite or _remap_needs_range_guard()
    if guard and not _map_is_safe(map32):
        if check_finite:
            # Raises the one-format message if anything is not finite.
            as_float_arrays({"pixels": (pixels, None)}, check_finite=True)
        # Finite float64 beyond float32's range became infinite: clip those first.
        bound = max(layout.height, layout.width) + _CLIP_MARGIN
        map32 = np.clip(pixels, -_CLIP_MARGIN, bound).astype(np.float32)
    values = _remap_any(src, map32, flag, border, (fill_value,) * 4, layout.channels)
    valid = None
    if padding == "mask" or valid_in is not None:
        flat = pixels.reshape(-1, 2)
        x, y = flat[:, 0], flat[:, 1]
        if interpolation == "nearest":
            x, y = np.round(x), np.round(y)
            low, high_x, high_y = 0.0, layout.width - 1.0, layout.height - 1.0
        else:
            low, high_x, high_y = -0.5, layout.width - 0.5, layout.height - 0.5
        valid = (x >= low) & (x <= high_x) & (y >= low) & (y <= high_y)
        if valid_in is not None:
            valid &= valid_in.reshape(-1)
        # Under "mask" every invalid sample holds fill; under "constant" and "edge"
        # only the samples known to be invalid beforehand (valid_in) do.
        replace = valid if padding == "mask" else valid_in.reshape(-1)
        if not replace.all():
            values = np.where(replace[:, None], values, np.asarray(fill_value, values.dtype))
    return values, valid


# The public function ----------------------------------------------------------------------


def sample_image(
    image,
    pixels,
    *,
    interpolation: str = "bilinear",
    padding: str = "constant",
    fill: float = 0.0,
    output_dtype=None,
    exact: bool = False,
    check_finite: bool = True,
):
    """Sample an image at (sub)pixel coordinates, nearest or bilinear.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        Any integer or floating dtype (not bool or complex); NumPy channels-last,
        torch channels-first with leading batch axes. NaN pixels propagate.
    pixels : array_like, shape (..., 2)
        Finite ``(x, y)`` positions: ``x`` the column, ``y`` the row, integers at
        pixel centres, ``(0, 0)`` the top-left centre. Torch: the first ``k`` axes
        broadcast with the image's ``k`` batch axes; the rest are sample axes.
    interpolation : {"bilinear", "nearest"}
        ``"nearest"`` rounds half to even, as cv2.remap does.
    padding : {"constant", "edge", "mask"}
        Outside the image: ``fill`` (``BORDER_CONSTANT``), the edge pixels
        (``BORDER_REPLICATE``), or ``fill`` and a validity mask.
    fill : float
        The outside value for ``"constant"`` and ``"mask"``, in the image's dtype.
    output_dtype : {None, "float32", "float64"} or the matching dtype
        None: the image's dtype (integers rounded half to even, then clipped).
    exact : bool
        NumPy only: False (default) uses cv2.remap where it applies; True, the
        exact kernel. Torch is always exact.
    check_finite : bool
        Refuse NaN and infinite pixels (default). False skips that scan.

    Returns
    -------
    values : ndarray, shape pixels.shape[:-1] (+ (C,)); or Tensor, shape
        broadcast(image batch, pixels batch) + (C,) + sample shape
        The samples, in the image's dtype unless ``output_dtype`` says otherwise.
    valid : same backend, bool, shape that of ``values`` without C
        Only with ``padding="mask"``: True inside ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.

    Raises
    ------
    ValueError
        If a shape is wrong or empty, a pixel or ``fill`` is not finite, an option
        is not one of its choices, or the batch shapes do not broadcast.
    TypeError
        If ``image`` is not real-valued, ``fill`` is not a number, or ``pixels``
        is a torch tensor for a NumPy image.

    Examples
    --------
    >>> image = np.array([[0, 10], [20, 30]], dtype=np.uint8)
    >>> sample_image(image, [[0.5, 0.5], [0.0, 1.0], [1.0, 0.25]])
    array([15, 20, 15], dtype=uint8)

    See docs/warping.md, "sample_image".
    """
    check_options(interpolation, padding)
    fill = check_fill(fill)
    output_kind = check_output_dtype(output_dtype)
    xp, image = check_image(image)
    layout = image_layout(xp, image)
    use_remap = not exact and remap_applies(layout, output_kind)
    pixels = check_pixels(
        pixels, xp, device=layout.device, check_finite=check_finite and not use_remap
    )
    sample_shape = tuple(int(n) for n in pixels.shape[:-1])
    options = {
        "interpolation": interpolation,
        "padding": padding,
        "fill": fill,
        "output_kind": output_kind,
    }
    if use_remap:
        return remap_result(
            layout, image, pixels, sample_shape, check_finite=check_finite, **options
        )
    if layout.is_torch:
        k = len(layout.batch)
        if len(sample_shape) < k:
            raise shape_error(
                "pixels",
                f"(..., 2) with the image's {k} batch axes first "
                f"(image batch shape {shape_text(layout.batch)})",
                pixels,
            )
        batch = broadcast_batch({"image": layout.batch, "pixels": sample_shape[:k]})
        sample_shape = sample_shape[k:]
    else:
        batch = ()
    return masked_result(*sample_batched(layout, pixels, batch, sample_shape, **options), padding)


def masked_result(values, valid, padding):
    """The public samplers' and warps' result: ``(values, valid)`` for ``"mask"``, else values."""
    return (values, valid) if padding == "mask" else values


def remap_result(layout, image, pixels, sample_shape, **options):
    """:func:`sample_remap` of ``pixels`` (sample_shape + (2,)), returned as the public
    functions return it: values sample_shape (+ (C,)), and valid sample_shape for ``"mask"``."""
    values, valid = sample_remap(layout, image, pixels, **options)
    values = values.reshape(sample_shape if layout.gray else sample_shape + (layout.channels,))
    if options["padding"] != "mask":
        return values  # valid may be None: only the mask padding computes it
    return values, valid.reshape(sample_shape)


def sample_batched(
    layout, pixels, batch, sample_shape, *, interpolation, padding, fill, output_kind, valid_in=None
):
    """The array-API path: shape the coordinates (nB, M), sample, shape the output.

    ``pixels`` has shape ``batch_like + sample_shape + (2,)`` where
    ``batch_like`` broadcasts to ``batch``; ``valid_in`` likewise without the 2.
    Returns values in the output layout and valid (batch + sample_shape).
    """
    xp = layout.xp
    count = math.prod(sample_shape)
    cdtype = compute_dtype(layout, pixels.dtype, output_kind)
    if pixels.dtype != cdtype:
        pixels = xp.astype(pixels, cdtype)
    full = batch + sample_shape
    x = xp.reshape(xp.broadcast_to(pixels[..., 0], full), (-1, count))
    y = xp.reshape(xp.broadcast_to(pixels[..., 1], full), (-1, count))
    if valid_in is not None:
        valid_in = xp.reshape(xp.broadcast_to(valid_in, full), (-1, count))
    base = batch_base(layout, batch)
    # With check_finite=False a NaN coordinate gives an unspecified value; NumPy's
    # warning about casting it to an index says nothing more.
    with np.errstate(invalid="ignore"):
        values, valid = sample_flat(
            layout,
            base,
            x,
            y,
            interpolation=interpolation,
            padding=padding,
            fill=fill,
            output_kind=output_kind,
            valid_in=valid_in,
        )
    return shape_output(layout, values, batch, sample_shape), xp.reshape(valid, full)


def shape_output(layout: _Layout, values, batch, sample_shape):
    """(nB, M, C) -> torch (*batch, C, *sample_shape); NumPy sample_shape (+ (C,))."""
    xp = layout.xp
    if layout.is_torch:
        values = xp.reshape(values, batch + (-1, layout.channels))
        values = xp.moveaxis(values, -1, -2)
        return xp.reshape(values, batch + (layout.channels,) + sample_shape)
    if layout.gray:
        return xp.reshape(values, batch + sample_shape)
    return xp.reshape(values, batch + sample_shape + (layout.channels,))

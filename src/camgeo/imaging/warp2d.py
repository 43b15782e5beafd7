"""Warping an image by a 3x3 transform: inverse (sampling, no holes) and forward (splatting).

Lives here: :func:`warp_image_inverse` and :func:`warp_image_forward`; the transforms come
from ``camgeo.homogeneous`` or anywhere else, sampling from ``sampling.py``.
``dst_from_src`` maps homogeneous source pixels to destination pixels,
``p_dst ~ dst_from_src @ p_src`` (``cv2.warpPerspective`` without ``WARP_INVERSE_MAP``).
Pixels are ``(x, y)`` = (column, row), integers at pixel centres; sizes ``(width, height)``.

See docs/warping.md, "Warping by a 3x3 transform" (inverse against forward).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, broadcast_batch, check_choice
from camgeo.imaging import sampling as _s

__all__ = ["warp_image_inverse", "warp_image_forward"]

# A mapped point's w counts as zero (the point maps to infinity) when it is no
# larger than this many units of rounding of the terms it is summed from, as in
# camgeo.homogeneous.apply_homography.
_W_ROUNDING_UNITS = 8.0
# dst_from_src counts as singular when its smallest singular value is below
# this many float64 rounding units of its largest (condition number > 7e13):
# its inverse would then have no correct digit in float32 and few in float64.
_SINGULAR_ROUNDING_UNITS = 64.0


def _check_output_size(output_size) -> tuple[int, int]:
    ok = (
        isinstance(output_size, tuple | list)
        and len(output_size) == 2
        and all(isinstance(n, numbers.Integral) and not isinstance(n, bool) for n in output_size)
    )
    if not ok or min(int(n) for n in output_size) < 1:
        raise ValueError(
            f"output_size must be (width, height), two positive integers; got {output_size!r}"
        )
    return int(output_size[0]), int(output_size[1])


def _check_transform(dst_from_src, layout, *, check_finite: bool):
    """``dst_from_src`` (..., 3, 3) on the image's backend; refuses singular matrices.

    Its dtype: float32 if it is given as float32 (array or tensor), float64 if
    as float64; a list or an integer array takes the image's floating dtype
    (float64 for integer images).
    """
    xp = layout.xp
    if xp is _backend.numpy_xp and _backend.is_torch(dst_from_src):
        raise TypeError(
            "dst_from_src is a torch tensor but the image is a NumPy array: pass both as NumPy "
            "or both as torch"
        )
    given = getattr(dst_from_src, "dtype", None)
    _, (matrix,), _ = as_float_arrays(
        {"dst_from_src": (dst_from_src, "(..., 3, 3)")}, check_finite=check_finite
    )
    if given is not None and "float" in str(given):
        dtype = xp.float32 if str(matrix.dtype).endswith("float32") else xp.float64
    elif layout.dtype in (xp.float32, xp.float64):
        dtype = layout.dtype
    else:
        dtype = xp.float64
    if xp is not _backend.numpy_xp:
        if _backend.is_torch(matrix) and matrix.device != layout.device:
            raise ValueError(
                f"dst_from_src is on {matrix.device} but the image is on {layout.device}"
            )
        matrix = _backend.convert(matrix, xp, dtype, layout.device)
    elif matrix.dtype != dtype:
        matrix = matrix.astype(dtype)
    singular = _backend.to_numpy(matrix).astype(np.float64).reshape(-1, 3, 3)
    values = np.linalg.svd(singular, compute_uv=False)
    bad = ~(values[:, 2] > _SINGULAR_ROUNDING_UNITS * np.finfo(np.float64).eps * values[:, 0])
    if bad.any():
        count = int(bad.sum())
        what = "a singular matrix" if count == 1 else f"{count} singular matrices"
        raise ValueError(f"dst_from_src must be invertible; got {what}")
    return matrix


def _map_grid(xp, matrix, width, height, device):
    """Map the pixel grid (height, width) through ``matrix`` (..., 3, 3).

    Returns ``x``, ``y`` with shape (..., height, width) and ``valid`` (False
    where the point maps to infinity; ``x``, ``y`` hold 0 there). Separable in
    x and y: no (H * W, 3) temporary.
    """
    dtype = matrix.dtype
    xs = xp.reshape(_s.arange(xp, width, dtype, device), (1, width))
    ys = xp.reshape(_s.arange(xp, height, dtype, device), (height, 1))

    def entry(i, j):
        return matrix[..., i, j][..., None, None]

    num_x = entry(0, 0) * xs + entry(0, 1) * ys + entry(0, 2)
    num_y = entry(1, 0) * xs + entry(1, 1) * ys + entry(1, 2)
    w = entry(2, 0) * xs + entry(2, 1) * ys + entry(2, 2)
    terms = xp.abs(entry(2, 0) * xs) + xp.abs(entry(2, 1) * ys) + xp.abs(entry(2, 2))
    eps = xp.finfo(dtype).eps
    largest = xp.maximum(xp.maximum(xp.abs(num_x), xp.abs(num_y)), xp.abs(w))
    valid = (xp.abs(w) > _W_ROUNDING_UNITS * eps * terms) & (xp.abs(w) > eps * largest)
    # Never divide by a w that is about to be discarded: gradients stay finite.
    safe_w = xp.where(valid, w, xp.ones_like(w))
    zero = xp.zeros_like(w)
    x = xp.where(valid, num_x / safe_w, zero)
    y = xp.where(valid, num_y / safe_w, zero)
    return x, y, valid


def _batches(layout, matrix):
    """The broadcast batch of the image (torch) and the transform."""
    batch_t = tuple(int(n) for n in matrix.shape[:-2])
    if layout.is_torch:
        return broadcast_batch({"image": layout.batch, "dst_from_src": batch_t})
    return batch_t


def _prepare(image, dst_from_src, output_size, fill, output_dtype, check_finite):
    """The checks both warps share: (fill, output kind, output size, xp, image, layout,
    the transform, the broadcast batch)."""
    fill = _s.check_fill(fill)
    output_kind = _s.check_output_dtype(output_dtype)
    size = _check_output_size(output_size)
    xp, image = _s.check_image(image)
    layout = _s.image_layout(xp, image)
    matrix = _check_transform(dst_from_src, layout, check_finite=check_finite)
    return fill, output_kind, size, xp, image, layout, matrix, _batches(layout, matrix)


def warp_image_inverse(
    image,
    dst_from_src,
    output_size,
    *,
    interpolation: str = "bilinear",
    padding: str = "constant",
    fill: float = 0.0,
    output_dtype=None,
    exact: bool = False,
    check_finite: bool = True,
):
    """Warp an image by a 3x3 transform, sampling the source at every destination pixel.

    For each destination pixel ``p_dst``, ``p_src ~ inv(dst_from_src) @ p_dst``
    is sampled with :func:`~camgeo.imaging.sample_image`: every destination
    pixel gets a value, so the result has no holes.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        The source image, any integer or floating dtype.
    dst_from_src : array_like, shape (..., 3, 3)
        Maps homogeneous source pixels to destination pixels, ``p_dst ~
        dst_from_src @ p_src`` (any scale); invertible. Batch axes broadcast
        with a torch image's; with a NumPy image they lead the output.
    output_size : (int, int)
        ``(width, height)`` of the destination image, in pixels.
    interpolation, padding, fill, output_dtype, exact, check_finite
        As for :func:`~camgeo.imaging.sample_image` (``check_finite`` checks
        ``dst_from_src``). Pixels whose source point is at infinity take ``fill``.

    Returns
    -------
    warped : ndarray, shape batch + (height, width) (+ (C,)); or Tensor,
        shape broadcast(image batch, transform batch) + (C, height, width)
        The destination image, in the source's dtype unless ``output_dtype``
        says otherwise.
    valid : bool, shape that of ``warped`` without C
        Only with ``padding="mask"``: True where the source point lies in the
        source image (see :func:`~camgeo.imaging.sample_image`).

    Raises
    ------
    ValueError
        If a shape is wrong, ``output_size`` is not two positive integers,
        ``dst_from_src`` is not finite or singular, or a name is not one of
        the choices.
    TypeError
        If ``image`` is not a real-valued array, or a NumPy image comes with
        a torch transform.

    Examples
    --------
    >>> from camgeo.homogeneous import translation_2d
    >>> image = np.arange(12, dtype=np.uint8).reshape(3, 4)
    >>> warp_image_inverse(image, translation_2d([1.0, 0.0]), (4, 3))
    array([[ 0,  0,  1,  2],
           [ 0,  4,  5,  6],
           [ 0,  8,  9, 10]], dtype=uint8)

    See docs/warping.md, "warp_image_inverse".
    """
    _s.check_options(interpolation, padding)
    fill, output_kind, (width_out, height_out), xp, image, layout, matrix, batch = _prepare(
        image, dst_from_src, output_size, fill, output_dtype, check_finite
    )
    src_from_dst = xp.linalg.inv(matrix)
    fast = not exact and _s.remap_applies(layout, output_kind)
    if fast and padding != "mask" and max(width_out, height_out) <= _s._REMAP_MAX_SIDE:
        warped = _warp_opencv(
            layout,
            image,
            src_from_dst,
            (width_out, height_out),
            interpolation,
            padding,
            fill,
            output_kind,
        )
        if warped is not None:
            return warped
    x, y, mapped = _map_grid(xp, src_from_dst, width_out, height_out, layout.device)
    pixels = xp.stack([x, y], axis=-1)  # transform batch + (height, width, 2)
    sample_shape = (height_out, width_out)
    options = {
        "interpolation": interpolation,
        "padding": padding,
        "fill": fill,
        "output_kind": output_kind,
        "valid_in": mapped,
    }
    if fast:
        full = batch + sample_shape
        return _s.remap_result(
            layout, image, pixels, full, check_finite=False, guard=True, **options
        )
    if layout.is_torch:
        # Leading 1s so that pixels carry exactly the broadcast batch axes.
        lead = (1,) * (len(batch) - (pixels.ndim - 3))
        pixels = xp.reshape(pixels, lead + tuple(pixels.shape))
        options["valid_in"] = xp.reshape(mapped, lead + tuple(mapped.shape))
        image_lead = (1,) * (len(batch) - len(layout.batch))
        if image_lead:
            layout = _s.image_layout(xp, xp.reshape(image, image_lead + tuple(image.shape)))
    return _s.masked_result(
        *_s.sample_batched(layout, pixels, batch, sample_shape, **options), padding
    )


def _finite_over_the_grid(src_from_dst, width, height) -> bool:
    """Whether every destination pixel centre maps to a point of the source plane.

    ``w = a20 x + a21 y + a22`` is affine, so over the grid of pixel centres
    it lies between its values at the four corner centres: when those share
    one sign and stay above the rounding rule of :func:`_map_grid`, no centre
    maps to infinity; and the mapped coordinates, ratios of affine numerators
    to that ``w``, stay below ``1e12`` when the corners' largest numerator over
    their smallest ``w`` does (far inside float64's range, and far outside
    any image, where OpenCV and the exact path both take the border rule).
    """
    corners = np.array(
        [[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1], [width - 1, height - 1, 1]],
        dtype=np.float64,
    )
    mapped = corners @ src_from_dst.T
    w = mapped[:, 2]
    terms = np.abs(src_from_dst[2, 0]) * (width - 1) + np.abs(src_from_dst[2, 1]) * (height - 1)
    terms += np.abs(src_from_dst[2, 2])
    same_sign = bool(np.all(w > 0) or np.all(w < 0))
    smallest = float(np.min(np.abs(w)))
    eps = np.finfo(np.float64).eps
    return (
        same_sign
        and smallest > 1e3 * _W_ROUNDING_UNITS * eps * terms
        and float(np.max(np.abs(mapped[:, :2]))) < 1e12 * smallest
    )


def _warp_opencv(layout, image, src_from_dst, size, interpolation, padding, fill, output_kind):
    """cv2.warpAffine / cv2.warpPerspective (WARP_INVERSE_MAP) for each transform, or None.

    None where a transform sends a destination pixel centre to infinity (the
    exact rule gives those the fill; OpenCV would sample pixel (0, 0)): the
    caller then builds the map. OpenCV computes each source coordinate in
    float64 and quantizes it to 1/32 px as cv2.remap does: the same tolerance.
    """
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    matrices = np.asarray(src_from_dst, dtype=np.float64)
    batch = matrices.shape[:-2]
    matrices = matrices.reshape(-1, 3, 3)
    if not all(_finite_over_the_grid(m, *size) for m in matrices):
        return None
    src, flags, border, fill_value = _s.opencv_source(
        layout, image, interpolation, padding, fill, output_kind
    )
    flags |= cv2.WARP_INVERSE_MAP
    results = []
    for m in matrices:
        kwargs = {"flags": flags, "borderMode": border, "borderValue": (fill_value,) * 4}
        if m[2, 0] == 0 and m[2, 1] == 0:
            warped = cv2.warpAffine(src, m[:2] / m[2, 2], size, **kwargs)
        else:
            warped = cv2.warpPerspective(src, m, size, **kwargs)
        results.append(warped)
    shape = batch + (size[1], size[0]) + (() if layout.gray else (layout.channels,))
    # One transform: cv2's own output, no copy.
    return results[0].reshape(shape) if len(results) == 1 else np.stack(results).reshape(shape)


def _scatter_add(xp, size, index, values):
    """``out[index[i]] += values[i]`` into zeros (size,) + values.shape[1:]; duplicates add."""
    if xp is _backend.numpy_xp:
        if values.ndim == 1:
            return np.bincount(index, weights=values, minlength=size).astype(values.dtype)
        columns = [
            np.bincount(index, weights=values[:, c], minlength=size) for c in range(values.shape[1])
        ]
        return np.stack(columns, axis=-1).astype(values.dtype)
    # torch is optional (camgeo[torch]); a tensor argument means it is installed
    import torch

    out = torch.zeros((size,) + tuple(values.shape[1:]), dtype=values.dtype, device=values.device)
    return out.index_add(0, index, values)  # out of place: differentiable in values


def warp_image_forward(
    image,
    dst_from_src,
    output_size,
    *,
    interpolation: str = "nearest",
    fill: float = 0.0,
    output_dtype=None,
    check_finite: bool = True,
):
    """Warp an image by a 3x3 transform, splatting every source pixel into the destination.

    Each source pixel centre ``p_src`` goes to ``p_dst ~ dst_from_src @
    p_src``. Destination pixels that no source pixel reaches are holes: they
    hold ``fill`` and weight 0.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C); or Tensor, shape (..., C, H, W)
        The source image, any integer or floating dtype.
    dst_from_src : array_like, shape (..., 3, 3)
        Maps homogeneous source pixels to destination pixels (any scale).
        Batch axes as for :func:`warp_image_inverse`.
    output_size : (int, int)
        ``(width, height)`` of the destination image, in pixels.
    interpolation : {"nearest", "bilinear"}
        ``"nearest"``: each source pixel lands on the nearest destination
        pixel, the closest mapped centre winning collisions. ``"bilinear"``:
        spread over four pixels, each the weighted mean of what it received.
    fill : float
        The value of holes, converted to the image's dtype as in sampling.
    output_dtype : {None, "float32", "float64"} or the matching dtype
        As for :func:`~camgeo.imaging.sample_image`.
    check_finite : bool
        Refuse a non-finite ``dst_from_src`` (default).

    Returns
    -------
    warped : ndarray, shape batch + (height, width) (+ (C,)); or Tensor,
        shape broadcast(image batch, transform batch) + (C, height, width)
        The destination image, in the source's dtype unless ``output_dtype``
        says otherwise (integer images: bilinear means rounded half to even).
    weight : same backend, float, shape that of ``warped`` without C
        The count (``"nearest"``) or bilinear weight sum each destination
        pixel received; 0 marks a hole. float64, or float32 for small inputs.

    Raises
    ------
    ValueError, TypeError
        As for :func:`warp_image_inverse`.

    Examples
    --------
    >>> from camgeo.homogeneous import scaling_2d
    >>> image = np.array([[1, 2], [3, 4]], dtype=np.uint8)
    >>> warped, weight = warp_image_forward(image, scaling_2d(2.0), (4, 4))
    >>> warped
    array([[1, 0, 2, 0],
           [0, 0, 0, 0],
           [3, 0, 4, 0],
           [0, 0, 0, 0]], dtype=uint8)
    >>> int((weight == 0).sum())  # holes
    12

    See docs/warping.md, "warp_image_forward".
    """
    check_choice("interpolation", interpolation, _s.INTERPOLATIONS)
    fill, output_kind, (width_out, height_out), xp, image, layout, matrix, batch = _prepare(
        image, dst_from_src, output_size, fill, output_dtype, check_finite
    )
    device = layout.device
    height, width = layout.height, layout.width
    source_count, target_count = height * width, height_out * width_out
    x, y, mapped = _map_grid(xp, matrix, width, height, device)  # transform batch + (H, W)
    cdtype = _s.compute_dtype(layout, x.dtype, output_kind)
    full = batch + (height, width)
    n_batch = math.prod(batch)
    x = xp.reshape(xp.broadcast_to(xp.astype(x, cdtype), full), (-1,))
    y = xp.reshape(xp.broadcast_to(xp.astype(y, cdtype), full), (-1,))
    mapped = xp.reshape(xp.broadcast_to(mapped, full), (-1,))
    if layout.is_torch and len(layout.batch) < len(batch):
        lead = (1,) * (len(batch) - len(layout.batch))
        layout = _s.image_layout(xp, xp.reshape(image, lead + tuple(image.shape)))
    # Row of each (batch item, source pixel) in layout.flat, and the batch item's
    # first destination row; a dump slot past the end takes what falls outside.
    item = xp.reshape(_s.arange(xp, n_batch, xp.int64, device), (-1, 1))
    pixel = xp.reshape(_s.arange(xp, source_count, xp.int64, device), (1, -1))
    source_rows = xp.reshape(_s.batch_base(layout, batch) + pixel, (-1,))
    target_base = xp.reshape(xp.broadcast_to(item * target_count, (n_batch, source_count)), (-1,))
    size = n_batch * target_count
    dump = size
    fill_value = _s.fill_as_image_value(layout, fill)
    xc = xp.clip(x, -_s._CLIP_MARGIN, width_out + _s._CLIP_MARGIN - 1.0)
    yc = xp.clip(y, -_s._CLIP_MARGIN, height_out + _s._CLIP_MARGIN - 1.0)

    def target(ix, iy):
        inside = mapped & (ix >= 0) & (ix < width_out) & (iy >= 0) & (iy < height_out)
        index = (
            target_base + xp.clip(iy, 0, height_out - 1) * width_out + xp.clip(ix, 0, width_out - 1)
        )
        return xp.where(inside, index, xp.full_like(index, dump)), inside

    if interpolation == "nearest":
        rx, ry = xp.round(xc), xp.round(yc)
        index, inside = target(xp.astype(rx, xp.int64), xp.astype(ry, xp.int64))
        distance = (xc - rx) ** 2 + (yc - ry) ** 2
        values, _ = _s.splat_nearest(layout, source_rows, index, distance, inside, size, fill_value)
        target_dtype = layout.dtype if output_kind is None else getattr(xp, output_kind)
        if values.dtype != target_dtype:
            values = xp.astype(values, target_dtype)
        weight = _scatter_add(xp, size + 1, index, xp.astype(inside, cdtype))[:size]
    else:
        sources = _s.gather_rows(layout, xp.reshape(source_rows, (1, -1)), cdtype)[0]
        x0f, y0f = xp.floor(xc), xp.floor(yc)
        fx, fy = xc - x0f, yc - y0f
        x0, y0 = xp.astype(x0f, xp.int64), xp.astype(y0f, xp.int64)
        total = None
        weight = None
        zero_values = xp.zeros_like(sources)
        for dy, wy in ((0, 1.0 - fy), (1, fy)):
            for dx, wx in ((0, 1.0 - fx), (1, fx)):
                index, inside = target(x0 + dx, y0 + dy)
                w = xp.where(inside, wx * wy, xp.zeros_like(wx))
                # where, not a product with the mask: NaN sources outside stay out.
                contribution = w[:, None] * xp.where(inside[:, None], sources, zero_values)
                part = _scatter_add(xp, size + 1, index, contribution)
                part_weight = _scatter_add(xp, size + 1, index, w)
                total = part if total is None else total + part
                weight = part_weight if weight is None else weight + part_weight
        total, weight = total[:size], weight[:size]
        covered = weight > 0
        safe = xp.where(covered, weight, xp.ones_like(weight))
        fill_array = xp.asarray(fill_value, dtype=cdtype, **_s.device_kw(layout))
        values = xp.where(covered[:, None], total / safe[:, None], fill_array)
        values = _s.to_output(layout, values, output_kind)
    values = xp.reshape(values, (n_batch, target_count, layout.channels))
    warped = _s.shape_output(layout, values, batch, (height_out, width_out))
    return warped, xp.reshape(weight, batch + (height_out, width_out))

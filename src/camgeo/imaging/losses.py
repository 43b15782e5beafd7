"""The photometric loss of view synthesis: a mix of L1 and SSIM, masked, on NumPy and torch.

Lives here: :func:`photometric_loss` and the SSIM map it uses, :func:`ssim`.
The warps that produce the synthesized view are ``depth_warp.py``.

Images are NumPy ``(H, W)`` or ``(H, W, C)`` arrays, or torch ``(..., C, H, W)``
tensors (docs/conventions.md, "Pixels and images"); one array-API implementation serves both, and
the torch path is differentiable.
"""

from __future__ import annotations

from typing import Any

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_choice, shape_error, shape_text

__all__ = ["photometric_loss", "ssim"]


def _channels_first(xp, image, name):
    """(xp-array (..., C, H, W), is_numpy_gray) of an image of either layout."""
    if _backend.is_torch(image):
        if image.ndim < 3:
            raise shape_error(name, "(..., C, H, W)", image)
        return image
    if image.ndim == 2:
        return image[None]
    if image.ndim == 3:
        return xp.moveaxis(image, -1, 0)
    raise shape_error(name, "(H, W) or (H, W, C)", image)


def _box_mean(xp, image, radius: int):
    """Mean over a (2r + 1)^2 window, the image extended by reflection at its border."""
    if radius == 0:
        return image
    left = xp.flip(image[..., :, 1 : radius + 1], axis=-1)
    right = xp.flip(image[..., :, -radius - 1 : -1], axis=-1)
    padded = xp.concat([left, image, right], axis=-1)
    top = xp.flip(padded[..., 1 : radius + 1, :], axis=-2)
    bottom = xp.flip(padded[..., -radius - 1 : -1, :], axis=-2)
    padded = xp.concat([top, padded, bottom], axis=-2)
    height, width = int(image.shape[-2]), int(image.shape[-1])
    size = 2 * radius + 1
    rows = sum(padded[..., i : i + height, :] for i in range(size))
    total = sum(rows[..., :, j : j + width] for j in range(size))
    return total / float(size * size)


def _prepare(image_a, image_b, window):
    if not isinstance(window, int) or isinstance(window, bool) or window < 1 or window % 2 == 0:
        raise ValueError(f"window must be an odd integer >= 1; got {window!r}")
    xp, (a, b), _ = as_float_arrays(
        {"image_a": (image_a, None), "image_b": (image_b, None)}, check_finite=False
    )
    if tuple(a.shape) != tuple(b.shape):
        raise ValueError(
            f"image_b must have the shape of image_a {shape_text(a.shape)}; "
            f"got {shape_text(b.shape)}"
        )
    a, b = _channels_first(xp, a, "image_a"), _channels_first(xp, b, "image_b")
    if min(int(a.shape[-1]), int(a.shape[-2])) <= window // 2:
        raise ValueError(
            f"image_a must be larger than window // 2 = {window // 2} on each side; "
            f"got {shape_text(a.shape)}"
        )
    return xp, a, b


def _ssim(xp, a, b, window, data_range):
    radius = window // 2
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    mu_a, mu_b = _box_mean(xp, a, radius), _box_mean(xp, b, radius)
    var_a = _box_mean(xp, a * a, radius) - mu_a * mu_a
    var_b = _box_mean(xp, b * b, radius) - mu_b * mu_b
    cov = _box_mean(xp, a * b, radius) - mu_a * mu_b
    numerator = (2 * mu_a * mu_b + c1) * (2 * cov + c2)
    denominator = (mu_a * mu_a + mu_b * mu_b + c1) * (var_a + var_b + c2)
    return numerator / denominator


def ssim(image_a: Any, image_b: Any, *, window: int = 3, data_range: float = 1.0):
    """The structural similarity map of two images, per pixel and channel.

    Parameters
    ----------
    image_a, image_b : array_like, shape (H, W), (H, W, C) or Tensor (..., C, H, W)
        Two images of one shape, floating values spanning ``data_range``.
    window : int
        Side of the square averaging window (odd); the images are extended
        by reflection at the border.
    data_range : float
        The range of the values (1 for images in [0, 1], 255 for 8-bit ones):
        ``C1 = (0.01 L)^2``, ``C2 = (0.03 L)^2``.

    Returns
    -------
    array, shape of the inputs (NumPy (H, W) or (H, W, C); torch (..., C, H, W))
        SSIM in [-1, 1], 1 where the windows are identical.

    Notes
    -----
    Wang et al., "Image quality assessment: from error visibility to
    structural similarity", IEEE TIP 2004, with a box window as Monodepth2
    uses it for view synthesis.

    Examples
    --------
    >>> import numpy as np
    >>> image = np.linspace(0.0, 1.0, 20).reshape(4, 5)
    >>> float(ssim(image, image).min())
    1.0
    """
    xp, a, b = _prepare(image_a, image_b, window)
    result = _ssim(xp, a, b, window, float(data_range))
    if _backend.is_torch(result):
        return result
    if _backend.to_numpy(image_a).ndim == 2:
        return result[0]
    return xp.moveaxis(result, 0, -1)


def photometric_loss(
    image_a: Any,
    image_b: Any,
    valid: Any = None,
    *,
    ssim_weight: float = 0.85,
    window: int = 3,
    data_range: float = 1.0,
    reduction: str = "mean",
):
    """``ssim_weight * (1 - SSIM) / 2 + (1 - ssim_weight) * |a - b| / data_range``, masked.

    Parameters
    ----------
    image_a, image_b : array_like, shape (H, W), (H, W, C) or Tensor (..., C, H, W)
        The synthesized and the target image, one shape; floating values
        spanning ``data_range``.
    valid : array_like of bool, shape (H, W) or Tensor (..., H, W), optional
        Where the loss counts (a warp's validity mask); batch axes broadcast.
        None: everywhere.
    ssim_weight : float
        The weight of the SSIM term, in [0, 1] (0.85 as in Monodepth2).
    window : int
        The SSIM window (odd).
    data_range : float
        The range of the values (see :func:`ssim`); the L1 term is divided by it.
    reduction : {"mean", "none"}
        ``"mean"``: one scalar, the mean over the valid pixels of every batch
        item (0 when no pixel is valid). ``"none"``: the per-pixel loss,
        averaged over the channels, shape (H, W) or (..., H, W), 0 where not valid.

    Returns
    -------
    array
        The loss; torch tensors are differentiable in both images.

    Notes
    -----
    The SSIM windows near invalid pixels still see their values (the fill of
    the warp): the mask removes those pixels from the mean, not from their
    neighbours' windows.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.linspace(0.0, 1.0, 20).reshape(4, 5)
    >>> float(photometric_loss(a, a)), round(float(photometric_loss(a, a + 0.1, ssim_weight=0)), 6)
    (0.0, 0.1)
    """
    check_choice("reduction", reduction, ("mean", "none"))
    weight = float(ssim_weight)
    if not 0.0 <= weight <= 1.0:
        raise ValueError(f"ssim_weight must lie in [0, 1]; got {ssim_weight!r}")
    xp, a, b = _prepare(image_a, image_b, window)
    data_range = float(data_range)
    l1 = xp.mean(xp.abs(a - b), axis=-3) / data_range
    dssim = xp.clip((1.0 - _ssim(xp, a, b, window, data_range)) / 2.0, 0.0, 1.0)
    loss = weight * xp.mean(dssim, axis=-3) + (1.0 - weight) * l1
    if valid is None:
        mask = xp.ones(loss.shape, dtype=xp.bool, **_device(loss))
    else:
        mask = _backend.convert(valid, xp, xp.bool, getattr(loss, "device", None))
        if tuple(mask.shape[-2:]) != tuple(loss.shape[-2:]):
            raise shape_error(
                "valid", f"(..., H, W) = (..., {loss.shape[-2]}, {loss.shape[-1]})", mask
            )
    loss, mask = xp.broadcast_arrays(loss, mask) if mask.shape != loss.shape else (loss, mask)
    masked = xp.where(mask, loss, xp.zeros_like(loss))
    if reduction == "none":
        return masked
    count = xp.sum(xp.astype(mask, loss.dtype))
    return xp.sum(masked) / xp.maximum(count, xp.ones_like(count))


def _device(array) -> dict:
    return {"device": array.device} if _backend.is_torch(array) else {}

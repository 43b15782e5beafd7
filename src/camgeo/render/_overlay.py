"""Compositing a rendering onto a photograph: the augmented-reality step.

A model rendered into the tracked camera (with the pose a tracker or
``find_camera_pose`` gives) is blended onto the camera's image where the
model covers it: ``out = (1 - w) image + w rendering`` with the weight
``w = alpha * mask``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import shape_error
from camgeo.render.raster import Rendering

__all__ = ["overlay"]


def overlay(image: Any, rendering: Rendering, *, alpha: Any = 1.0, mask: Any = None) -> np.ndarray:
    """Blend ``rendering`` onto ``image`` where it covers it.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        The photograph, of the rendering's size ``(W, H)``; uint8 (0..255),
        uint16, or float on the scale [0, 1] (the rendering's scale). A 2-D
        image takes a one-channel rendering; a (H, W, C) image a C-channel one.
    rendering : Rendering
        From :func:`~camgeo.render.render_scene` with the photograph's camera.
    alpha : float or array_like, shape (H, W)
        Opacity in [0, 1] of the rendering: 1 replaces the pixels it covers,
        0.5 blends half and half; an image of weights fades per pixel.
    mask : array_like of bool, shape (H, W), optional
        Where to blend; default ``rendering.mask`` (the pixels a mesh covers).
        Pass e.g. ``rendering.mesh_id == 2`` to show one object only.

    Returns
    -------
    ndarray, the shape and dtype of ``image``
        ``(1 - w) image + w rendering`` with ``w = alpha * mask``; integer
        images are rounded (half to even) and clipped to their range.

    Raises
    ------
    TypeError
        If ``rendering`` is not a Rendering or ``image`` is not a real-valued array.
    ValueError
        For an image of another size or channel count, ``alpha`` outside
        [0, 1] or of the wrong shape, or a mask of the wrong shape.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo import Pose
    >>> from camgeo.render import box, render_mesh
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=20.0, image_size=(16, 12))
    >>> rendering = render_mesh(camera, box(1.0, face_colors=np.ones((6, 3))),
    ...                         Pose(np.eye(3), [0.0, 0.0, 3.0]))
    >>> photo = np.zeros((12, 16, 3), np.uint8)
    >>> out = overlay(photo, rendering, alpha=0.5)
    >>> int(out[6, 8, 0]), int(out[0, 0, 0])  # half white on the box, the photo elsewhere
    (128, 0)
    """
    if not isinstance(rendering, Rendering):
        raise TypeError(f"rendering must be a Rendering; got {type(rendering).__name__}")
    picture = np.asarray(_backend.to_numpy(image) if _backend.is_torch(image) else image)
    if picture.dtype == bool or picture.dtype.kind not in "iuf":
        raise TypeError(f"image must be a real-valued image; got dtype {picture.dtype}")
    width, height = rendering.image_size
    channels = rendering.color.shape[2]
    flat = picture.ndim == 2
    if picture.shape[:2] != (height, width) or not (
        (flat and channels == 1) or (picture.ndim == 3 and picture.shape[2] == channels)
    ):
        expected = f"({height}, {width})" if channels == 1 else f"({height}, {width}, {channels})"
        raise shape_error("image", f"{expected} (the rendering's size and channels)", picture)
    weight = np.asarray(alpha, dtype=np.float64)
    if weight.ndim not in (0, 2) or (weight.ndim == 2 and weight.shape != (height, width)):
        raise ValueError(f"alpha must be a number or shape ({height}, {width}); got {weight.shape}")
    if not (np.isfinite(weight).all() and (weight >= 0).all() and (weight <= 1).all()):
        raise ValueError("alpha must be in [0, 1]; got values outside")
    where = rendering.mask if mask is None else np.asarray(mask)
    if where.shape != (height, width) or where.dtype != bool:
        raise ValueError(
            f"mask must be a bool array of shape ({height}, {width}); "
            f"got {where.dtype} {tuple(where.shape)}"
        )
    weight = (weight * where)[..., None]
    if picture.dtype.kind in "iu":
        info = np.iinfo(picture.dtype)
        scale = float(info.max)
    else:
        scale = 1.0
    base = picture.astype(np.float64)
    base = base[..., None] if flat else base
    blended = (1.0 - weight) * base + weight * (rendering.color * scale)
    blended = blended[..., 0] if flat else blended
    if picture.dtype.kind in "iu":
        return np.clip(np.rint(blended), info.min, info.max).astype(picture.dtype)
    return blended.astype(picture.dtype)

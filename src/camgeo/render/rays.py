"""The rays of every pixel of a camera, computed once, and the ray cones of its pixel tiles.

The renderer intersects the exact ray of each pixel centre, as the camera
model's ``unproject`` gives it, with the triangles. Those rays depend only on
the intrinsics and the image size, not on the pose, so :func:`pixel_rays`
computes them once per camera (and keeps the last few in a small cache),
together with what the renderer uses to find candidate triangles quickly:
the image is cut into tiles of 8 x 8 pixels, and every tile, and every 2 x 2
block of tiles up to the whole image (a quadtree), gets the *bounding cone*
of its rays, the smallest cap of directions around their mean that holds
them all. A triangle can cover a pixel of a tile only if its own cone of
directions meets the tile's cone. This holds for every central camera
whatever its lens: distortion, and fisheye fields of view past 90 degrees.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo.camera.camera import Camera
from camgeo.render._layout import CONE_MARGIN, TILE

__all__ = ["PixelRays", "pixel_rays"]

#: How many cameras' rays :func:`pixel_rays` keeps (1920 x 1080 takes 50 MB).
CACHE_SIZE = 4

_CACHE: OrderedDict[tuple, PixelRays] = OrderedDict()


class PixelRays:
    """Unit rays through the pixel centres of one camera, in tiles, with their cones.

    Build it with :func:`pixel_rays`; the renderer accepts it as ``rays=``.

    Attributes
    ----------
    image_size : (int, int)
        ``(width, height)`` in pixels.
    valid : ndarray of bool, shape (H, W)
        False where the camera model cannot unproject the pixel (past the fold
        of a distortion, outside a fisheye's field of view): no ray, nothing
        is rendered there.
    """

    __slots__ = (
        "image_size",
        "valid",
        "_tiles",
        "_nodes",
        "_level_offsets",
        "_level_dims",
        "_grid",
    )

    def __init__(self, rays_cam: np.ndarray, valid: np.ndarray):
        """``rays_cam`` (H, W, 3) unit rays in the camera frame, ``valid`` (H, W) bool."""
        height, width = valid.shape
        self.image_size = (int(width), int(height))
        self.valid = valid
        tiles_x, tiles_y = -(-width // TILE), -(-height // TILE)
        self._grid = (tiles_x, tiles_y)
        padded = np.zeros((tiles_y * TILE, tiles_x * TILE, 3))
        padded[:height, :width] = np.where(valid[..., None], rays_cam, 0.0)
        # tiles[k, axis, p]: tile k = ty * tiles_x + tx, pixel p = row * TILE + col in the tile.
        tiles = padded.reshape(tiles_y, TILE, tiles_x, TILE, 3).transpose(0, 2, 4, 1, 3)
        self._tiles = np.ascontiguousarray(tiles.reshape(tiles_y * tiles_x, 3, TILE * TILE))
        self._build_tree()

    def _build_tree(self):
        """Cones of the leaf tiles from their rays, then of each 2 x 2 block up to one root.

        A leaf's axis is the normalized mean of its rays, its half-angle the
        largest angle from the axis to one of them. A parent's axis is the
        normalized sum of its children's axes (weighted by their ray counts)
        and its half-angle the largest ``angle(axis, child axis) + child
        half-angle``: conservative, every ray of the parent lies inside.
        """
        tiles_x, tiles_y = self._grid
        rays = self._tiles  # (T, 3, P)
        has_ray = np.any(rays != 0.0, axis=1)  # (T, P)
        counts = has_ray.sum(axis=1).astype(np.float64)
        axis = rays.sum(axis=2)
        axis = _normalized(axis)
        cosines = np.einsum("tk,tkp->tp", axis, rays)
        cosines = np.where(has_ray, cosines, 1.0)
        theta = np.arccos(np.clip(cosines.min(axis=1), -1.0, 1.0)) + CONE_MARGIN
        theta = np.where(counts > 0, theta, -1.0)
        shape = (tiles_y, tiles_x)
        levels = [(axis.reshape(shape + (3,)), theta.reshape(shape), counts.reshape(shape))]
        while levels[-1][1].shape != (1, 1):
            levels.append(_parent_level(*levels[-1]))
        nodes, offsets, dims = [], [], []
        start = 0
        for axes, angles, _ in levels:
            ny, nx = angles.shape
            angles = angles.reshape(-1)
            clipped = np.clip(angles, 0.0, np.pi)
            block = np.concatenate(
                [
                    axes.reshape(-1, 3),
                    angles[:, None],
                    np.cos(clipped)[:, None],
                    np.sin(clipped)[:, None],
                ],
                axis=1,
            )
            nodes.append(block)
            offsets.append(start)
            dims.append((nx, ny))
            start += block.shape[0]
        self._nodes = np.ascontiguousarray(np.concatenate(nodes, axis=0))
        self._level_offsets = np.asarray(offsets, dtype=np.int64)
        self._level_dims = np.asarray(dims, dtype=np.int64)

    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def rays_cam(self) -> np.ndarray:
        """The unit rays, shape (H, W, 3), camera frame; ``(0, 0, 0)`` where not ``valid``."""
        return self.from_tiles(self._tiles.transpose(0, 2, 1))

    def from_tiles(self, values: np.ndarray) -> np.ndarray:
        """Per-tile values (T, P) or (T, P, C) back to an image (H, W) or (H, W, C)."""
        tiles_x, tiles_y = self._grid
        tail = values.shape[2:]
        image = values.reshape((tiles_y, tiles_x, TILE, TILE) + tail)
        image = image.transpose((0, 2, 1, 3) + tuple(range(4, 4 + len(tail))))
        image = image.reshape((tiles_y * TILE, tiles_x * TILE) + tail)
        return np.ascontiguousarray(image[: self.height, : self.width])

    def __repr__(self) -> str:
        width, height = self.image_size
        return (
            f"PixelRays(image_size=({width}, {height}), valid={int(self.valid.sum())}/"
            f"{width * height}, tiles={self._grid[0]}x{self._grid[1]} of {TILE}x{TILE})"
        )


def _normalized(vectors: np.ndarray) -> np.ndarray:
    """Unit vectors along ``vectors``; +z where a vector is (almost) zero.

    Any unit axis bounds the rays correctly, since the half-angles are then
    measured from it: a sum of rays that cancels (a fisheye's whole field of
    view) gets +z and a half-angle near pi.
    """
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    small = norms <= 1e-9
    unit = vectors / np.where(small, 1.0, norms)
    return np.where(small, np.array([0.0, 0.0, 1.0]), unit)


def _parent_level(axes: np.ndarray, angles: np.ndarray, counts: np.ndarray):
    """The cones of the 2 x 2 blocks of a level (axes (ny, nx, 3), angles, counts (ny, nx))."""
    ny, nx = angles.shape
    py, px = -(-ny // 2), -(-nx // 2)
    pad_axes = np.zeros((2 * py, 2 * px, 3))
    pad_angles = np.full((2 * py, 2 * px), -1.0)
    pad_counts = np.zeros((2 * py, 2 * px))
    pad_axes[:ny, :nx], pad_angles[:ny, :nx], pad_counts[:ny, :nx] = axes, angles, counts
    child_axes = pad_axes.reshape(py, 2, px, 2, 3).transpose(0, 2, 1, 3, 4).reshape(py, px, 4, 3)
    child_angles = pad_angles.reshape(py, 2, px, 2).transpose(0, 2, 1, 3).reshape(py, px, 4)
    child_counts = pad_counts.reshape(py, 2, px, 2).transpose(0, 2, 1, 3).reshape(py, px, 4)
    parent_counts = child_counts.sum(axis=-1)
    parent_axes = _normalized(np.einsum("yxc,yxck->yxk", child_counts, child_axes))
    cosines = np.einsum("yxk,yxck->yxc", parent_axes, child_axes)
    spread = np.arccos(np.clip(cosines, -1.0, 1.0)) + child_angles + CONE_MARGIN
    spread = np.where(child_counts > 0, spread, -1.0)
    parent_angles = spread.max(axis=-1)
    parent_angles = np.where(parent_counts > 0, np.minimum(parent_angles, np.pi), -1.0)
    return parent_axes, parent_angles, parent_counts


def pixel_rays(camera: Camera | Any) -> PixelRays:
    """The unit rays of every pixel centre of ``camera`` (computed once per intrinsics).

    Parameters
    ----------
    camera : Camera
        One camera (batch shape ``()``) with a known ``image_size``; only its
        model and size matter (the rays are in the camera frame).

    Returns
    -------
    PixelRays
        ``rays_cam`` (H, W, 3) from ``camera.model.unproject`` at the pixel
        centres ``(u, v)``, ``u = 0 .. W - 1``, ``v = 0 .. H - 1``, in float64,
        ``valid`` (H, W), and the tile cones the renderer bins triangles with.
        The last few results are cached by model type, parameters and size, so
        a moving camera reuses them.

    Raises
    ------
    TypeError
        If ``camera`` is not a Camera.
    ValueError
        If it is batched or has no image size.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> rays = pixel_rays(create_camera(fx=100.0, image_size=(64, 48)))
    >>> rays
    PixelRays(image_size=(64, 48), valid=3072/3072, tiles=8x6 of 8x8)
    >>> rays.rays_cam[0, 0].round(4)  # the top-left pixel centre (0, 0)
    array([-0.2932, -0.2187,  0.9307])
    >>> rays is pixel_rays(create_camera(fx=100.0, image_size=(64, 48)))
    True
    """
    check_camera(camera)
    size = camera.image_size
    key = (camera.model.identity_key(), size)
    cached = _CACHE.get(key)
    if cached is not None:
        _CACHE.move_to_end(key)
        return cached
    width, height = size
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], axis=-1)
    model = camera.model
    if _backend.is_torch(model.params) or model.dtype != np.float64:
        model = model.with_params(np.asarray(_backend.to_numpy(model.params), dtype=np.float64))
    rays_cam, valid = model.unproject(pixels, check_finite=False)
    rays = PixelRays(
        np.asarray(rays_cam, dtype=np.float64).reshape(height, width, 3),
        np.asarray(valid, dtype=bool).reshape(height, width),
    )
    _CACHE[key] = rays
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return rays


def check_camera(camera: Any) -> None:
    """The renderer's camera contract: one Camera with an image size."""
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a Camera; got {type(camera).__name__}")
    if camera.shape != ():
        raise ValueError(
            f"camera must be one camera (batch shape ()); got batch shape {camera.shape}"
        )
    if camera.image_size is None:
        raise ValueError("camera must have an image_size to render into; got None")

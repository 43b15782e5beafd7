"""A sparse model: the cameras of the images, the 3D points, and which image sees which point.

:class:`Reconstruction` is what the file readers (``camgeo.io.bal``,
``camgeo.io.colmap_model``) return and what the reconstruction driver will
return; ``bundle_adjust(cameras, points_world, observations)`` takes its
parts. It is plain bookkeeping with checks: the numbers must agree (one
camera per image, one row of ``points_world`` per point), and it can say how
well the points reproject.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, shape_error
from camgeo.camera.camera import Camera, as_camera_list
from camgeo.observations import Observations

__all__ = ["Reconstruction"]


@dataclass(frozen=True, eq=False, repr=False)
class Reconstruction:
    """Cameras, 3D points and their observations: a sparse 3D model.

    Parameters
    ----------
    cameras : sequence of Camera, or a Camera batched over images
        One unbatched camera per image (intrinsics, ``cam_from_world``, size);
        stored as a tuple.
    points_world : array_like, shape (P, 3)
        The 3D points in the world frame; stored as a read-only float64 copy.
        P = 0 (an array of shape (0, 3)) is a model of cameras only.
    observations : Observations
        Which point is seen in which image at which pixel, with
        ``num_images == len(cameras)`` and ``num_points == P``.
    point_colors : array_like of int, shape (P, 3), optional
        RGB colors in [0, 255]; stored as a read-only uint8 copy.
    image_names : sequence of str, optional
        One name per image (e.g. the image file names); stored as a tuple.

    Raises
    ------
    TypeError
        If ``observations`` is not an :class:`Observations`, a camera is not a
        :class:`Camera`, ``point_colors`` is not an integer array, or a name is
        not a str.
    ValueError
        If ``points_world`` is not (P, 3) or not finite, or a count disagrees:
        the message names the field (``observations has num_points=10 but
        points_world has P=9``).

    Examples
    --------
    >>> from camgeo import create_camera
    >>> camera = create_camera(fx=500.0, image_size=(640, 480))
    >>> obs = Observations([0], [0], [[319.5, 239.5]], num_images=1)
    >>> model = Reconstruction([camera], [[0.0, 0.0, 2.0]], obs)
    >>> model
    Reconstruction(images=1, points=1, observations=1, mean track length=1.00, rms=0 px)
    >>> model.reprojection_errors()
    (array([0.]), array([ True]))
    """

    cameras: tuple[Camera, ...]
    points_world: np.ndarray
    observations: Observations
    point_colors: np.ndarray | None = None
    image_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        observations = self.observations
        if not isinstance(observations, Observations):
            raise TypeError(
                f"observations must be an Observations; got {type(observations).__name__}"
            )
        cameras = tuple(as_camera_list("cameras", self.cameras))
        if len(cameras) != observations.num_images:
            raise ValueError(
                f"cameras has {len(cameras)} cameras but observations has "
                f"num_images={observations.num_images}"
            )
        points = _points(self.points_world)
        if points.shape[0] != observations.num_points:
            raise ValueError(
                f"observations has num_points={observations.num_points} but points_world "
                f"has P={points.shape[0]}"
            )
        object.__setattr__(self, "cameras", cameras)
        object.__setattr__(self, "points_world", points)
        if self.point_colors is not None:
            object.__setattr__(self, "point_colors", _colors(self.point_colors, len(points)))
        if self.image_names is not None:
            object.__setattr__(self, "image_names", _names(self.image_names, len(cameras)))

    @property
    def num_images(self) -> int:
        """The number of images (and cameras)."""
        return len(self.cameras)

    @property
    def num_points(self) -> int:
        """P, the number of 3D points."""
        return int(self.points_world.shape[0])

    def reprojection_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """The pixel distance between each observation and its point's projection.

        Returns
        -------
        errors : ndarray of float64, shape (M,)
            ``|camera.project(point) - pixel|`` in pixels, in the order of the
            observations; NaN where ``valid`` is False.
        valid : ndarray of bool, shape (M,)
            False where the point cannot be projected by its camera (behind
            it, or outside its model's valid region).
        """
        obs = self.observations
        errors = np.full(len(obs), np.nan)
        valid = np.zeros(len(obs), dtype=bool)
        order = np.argsort(obs.image_idx, kind="stable")
        offsets = np.concatenate([[0], np.cumsum(obs.counts_per_image())])
        for i, camera in enumerate(self.cameras):
            rows = order[offsets[i] : offsets[i + 1]]
            if rows.size == 0:
                continue
            points = self.points_world[obs.point_idx[rows]]
            pixels, ok = camera.project(points, check_finite=False)
            pixels = np.asarray(_backend.to_numpy(pixels), dtype=np.float64)
            ok = np.asarray(_backend.to_numpy(ok), dtype=bool)
            distance = np.linalg.norm(pixels - obs.pixels[rows], axis=-1)
            errors[rows] = np.where(ok, distance, np.nan)
            valid[rows] = ok
        return errors, valid

    @property
    def rms(self) -> float:
        """Root mean square reprojection error in pixels over the projectable observations.

        NaN when no observation can be projected (or there are none).
        """
        errors, valid = self.reprojection_errors()
        if not valid.any():
            return float("nan")
        return float(np.sqrt(np.mean(errors[valid] ** 2)))

    def __repr__(self) -> str:
        """The counts, the mean track length and the RMS reprojection error."""
        obs = self.observations
        errors, valid = self.reprojection_errors()
        observed = int(np.count_nonzero(obs.track_lengths()))
        mean = len(obs) / observed if observed else 0.0
        rms = float(np.sqrt(np.mean(errors[valid] ** 2))) if valid.any() else float("nan")
        unprojectable = len(obs) - int(valid.sum())
        tail = f", not projectable={unprojectable}" if unprojectable else ""
        return (
            f"Reconstruction(images={self.num_images}, points={self.num_points}, "
            f"observations={len(obs)}, mean track length={mean:.2f}, rms={rms:.4g} px{tail})"
        )


def _points(value: Any) -> np.ndarray:
    """A read-only float64 (P, 3) copy; P = 0 is allowed (a model without points)."""
    if isinstance(value, np.ndarray) and value.size == 0 and value.shape in ((0,), (0, 3)):
        points = np.zeros((0, 3))
    else:
        _, (points,), _ = as_float_arrays({"points_world": (value, "(P, 3)")}, xp=_backend.numpy_xp)
        points = np.array(points, dtype=np.float64, copy=True)
    points.flags.writeable = False
    return points


def _colors(value: Any, num_points: int) -> np.ndarray:
    name = "point_colors"
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be an integer array; got {type(value).__name__}")
    colors = np.asarray(_backend.to_numpy(value))
    if colors.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array (RGB in [0, 255]); got {colors.dtype}")
    if colors.shape != (num_points, 3):
        raise shape_error(name, f"(P, 3) with P={num_points}", colors)
    if colors.size and (colors.min() < 0 or colors.max() > 255):
        raise ValueError(
            f"{name} must lie in [0, 255]; got values in [{colors.min()}, {colors.max()}]"
        )
    result = colors.astype(np.uint8, copy=True)
    result.flags.writeable = False
    return result


def _names(value: Any, num_images: int) -> tuple[str, ...]:
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise TypeError(f"image_names must be a sequence of str; got {type(value).__name__}")
    names = tuple(value)
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise TypeError(f"image_names[{i}] must be a str; got {type(name).__name__}")
    if len(names) != num_images:
        raise ValueError(
            f"image_names must have one name per image (num_images={num_images}); got {len(names)}"
        )
    return names

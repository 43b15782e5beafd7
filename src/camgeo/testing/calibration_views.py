"""Synthetic calibration views with ground truth, for tests, benchmarks and examples.

:func:`make_calibration_views` puts a target in front of a known camera at
seeded random poses (tilted up to ``max_tilt_deg`` about random axes, turned
about its normal, anywhere in the image) and projects its corners through
the camera model, adding Gaussian pixel noise. Every view shows the whole
board inside the image (a chessboard detector needs that), so the views
differ in tilt, distance and where they cover the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from camgeo._validation import as_rng
from camgeo.calibration.targets import CharucoBoard, Chessboard
from camgeo.camera.camera import Camera
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose

__all__ = ["CalibrationViews", "make_calibration_views", "default_pinhole", "default_fisheye"]


def default_pinhole() -> Camera:
    """A 1280 x 720 camera with 5 coefficients: fx 800, fy 810, k1 -0.25, k2 0.08, small p's."""
    model = PinholeModel.from_intrinsics(
        800.0, 810.0, 639.5, 359.5, (-0.25, 0.08, 1e-3, -5e-4, -0.01)
    )
    return Camera(model, image_size=(1280, 720))


def default_fisheye() -> Camera:
    """A 1280 x 960 Kannala-Brandt lens that sees 190 degrees along its diagonal (fx = fy = 480)."""
    model = KannalaBrandtModel.from_intrinsics(
        480.0, 480.0, 641.2, 478.7, (0.03, -0.01, 0.004, -0.001)
    )
    return Camera(model, image_size=(1280, 960))


@dataclass(frozen=True, repr=False)
class CalibrationViews:
    """Views of a target with their truth.

    Attributes
    ----------
    points_target : list of ndarray (N, 3)
        The target's corners per view (all of them: every view sees the whole board).
    pixels : list of ndarray (N, 2)
        Their pixels with noise.
    pixels_true : list of ndarray (N, 2)
        Without noise.
    camera : Camera
        The true camera (model and image size).
    cams_from_target : Pose, shape (V,)
        The true poses.
    target : Chessboard or CharucoBoard
    noise_px : float
    """

    points_target: list
    pixels: list
    pixels_true: list
    camera: Camera
    cams_from_target: Pose
    target: Chessboard | CharucoBoard
    noise_px: float

    @property
    def image_size(self) -> tuple[int, int]:
        return self.camera.image_size

    @property
    def model(self) -> CameraModel:
        return self.camera.model

    def __repr__(self) -> str:
        return (
            f"CalibrationViews({len(self.pixels)} views of {self.target!r}, "
            f"noise {self.noise_px:g} px, {self.camera.model!r})"
        )


def _axis_angle(rng, max_angle: float) -> np.ndarray:
    axis = rng.standard_normal(3)
    axis[2] = 0.0  # tilt about an axis in the board's plane
    axis /= np.linalg.norm(axis)
    return axis * rng.uniform(0.2 * max_angle, max_angle)


def make_calibration_views(
    rng=None,
    *,
    num_views: int = 12,
    camera: Camera | None = None,
    target: Chessboard | CharucoBoard | None = None,
    noise_px: float = 0.0,
    max_tilt_deg: float = 40.0,
    coverage: tuple[float, float] = (0.35, 0.6),
    margin_px: float = 5.0,
) -> CalibrationViews:
    """Seeded views of a target seen by a known camera.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
    num_views : int
    camera : Camera, optional
        The true camera (a model and an image size); :func:`default_pinhole` by default.
    target : Chessboard or CharucoBoard, optional
        A 9 x 6 chessboard of 4 cm squares by default.
    noise_px : float
        Standard deviation of the Gaussian noise per pixel coordinate.
    max_tilt_deg : float
        Largest angle between the board's normal and the view direction.
    coverage : (float, float)
        The range of the board's size relative to the image width (set by its
        distance: the board's width over the width that the focal length sees).
    margin_px : float
        Every corner lies at least this far inside the image.

    Examples
    --------
    >>> views = make_calibration_views(0, num_views=3, noise_px=0.2)
    >>> len(views.pixels), views.pixels[0].shape, views.image_size
    (3, (54, 2), (1280, 720))
    """
    rng = as_rng(rng)
    camera = default_pinhole() if camera is None else camera
    target = Chessboard((9, 6), 0.04) if target is None else target
    model = camera.model
    width, height = camera.image_size
    points = target.points_target
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    board_width = float(np.ptp(points[:, 0]))
    focal = float(np.asarray(model.params)[0])
    max_tilt = math.radians(max_tilt_deg)
    rotations, translations, projected = [], [], []
    attempts = 0
    while len(rotations) < num_views:
        attempts += 1
        if attempts > 1000 * num_views:
            raise RuntimeError("no pose keeps the whole target in the image; shrink coverage")
        tilt = so3.exp(_axis_angle(rng, max_tilt))
        roll = so3.exp(np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)]))
        rotation = tilt @ roll
        pixel = rng.uniform([0.1 * width, 0.1 * height], [0.9 * width, 0.9 * height])
        rays, ok = model.unproject(pixel[None])
        if not ok[0]:
            continue
        ray = rays[0]
        distance = focal * board_width / (rng.uniform(*coverage) * width)
        translation = distance * ray / ray[2] - rotation @ centre
        if translation[2] <= 0:
            continue
        pixels, valid = model.project(points @ rotation.T + translation)
        inside = (
            valid
            & (pixels[:, 0] >= margin_px - 0.5)
            & (pixels[:, 0] <= width - 0.5 - margin_px)
            & (pixels[:, 1] >= margin_px - 0.5)
            & (pixels[:, 1] <= height - 0.5 - margin_px)
        )
        if not inside.all():
            continue
        rotations.append(rotation)
        translations.append(translation)
        projected.append(pixels)
    poses = Pose(np.stack(rotations), np.stack(translations), frames=("cam", "target"))
    noisy = [p + noise_px * rng.standard_normal(p.shape) for p in projected]
    return CalibrationViews(
        [points.copy() for _ in projected], noisy, projected, camera, poses, target, float(noise_px)
    )

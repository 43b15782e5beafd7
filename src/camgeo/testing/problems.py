"""Seeded random estimation problems with their ground truth: two-view and PnP.

Each problem is drawn from a seed with a point count, an outlier ratio, a noise level and
a degeneracy, and returns the inputs an estimator takes, the true pose and the true
inlier mask, for the tests and benchmarks of the robust estimators. Outliers lie at
least ``max(8 noise_px, 4)`` px from anything consistent with the truth.

See docs/testing.md, "Random estimation problems" (the camera, the outliers, each degeneracy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camgeo._validation import as_rng, check_at_least, check_choice, check_count, check_positive
from camgeo.camera.camera import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.testing.scenes import random_pose

__all__ = [
    "TWO_VIEW_DEGENERACIES",
    "PNP_DEGENERACIES",
    "TwoViewProblem",
    "PnPProblem",
    "make_two_view_problem",
    "make_pnp_problem",
]

TWO_VIEW_DEGENERACIES = ("none", "planar", "pure_rotation", "tiny_baseline", "duplicates")
PNP_DEGENERACIES = ("none", "planar", "duplicates")

_DEPTH = (4.0, 8.0)  # the range of the points' depths in the (first) camera
_MARGIN_PX = 10.0  # inlier pixels are drawn this far inside the image
_BASELINE = {"none": 1.0, "planar": 1.0, "duplicates": 1.0, "tiny_baseline": 0.01}
_MAX_ROTATION_RAD = 0.2
_MAX_TILT_RAD = np.deg2rad(40.0)
_DISTINCT = {"pnp": 3, "two_view": 4}  # distinct correspondences of "duplicates"


def outlier_margin_px(noise_px: float) -> float:
    """How far an outlier lies at least from any pixel consistent with the truth."""
    return max(8.0 * noise_px, 4.0)


def _problem_repr(problem) -> str:
    """The repr of a problem with ``inlier_mask``, ``noise_px`` and ``degeneracy``."""
    return (
        f"{type(problem).__name__}({len(problem.inlier_mask)} correspondences, "
        f"{int(problem.inlier_mask.sum())} inliers, noise {problem.noise_px:g} px, "
        f"degeneracy={problem.degeneracy!r})"
    )


@dataclass(frozen=True, repr=False)
class TwoViewProblem:
    """Correspondences between two views of one camera, with the truth.

    Attributes
    ----------
    pixels1, pixels2 : ndarray, shape (N, 2)
        The correspondences, pixels of the first and second image.
    camera : Camera
        The intrinsics and image size of both views (its pose is the identity:
        the first camera's frame).
    cam2_from_cam1 : Pose
        The true relative pose, frames ``("cam2", "cam1")``; zero translation
        for ``"pure_rotation"``.
    points_cam1 : ndarray, shape (N, 3)
        The true points in the first camera's frame (for outliers, the point
        whose second pixel was replaced).
    inlier_mask : ndarray of bool, shape (N,)
        The true inliers.
    noise_px : float
    degeneracy : str
    """

    pixels1: np.ndarray
    pixels2: np.ndarray
    camera: Camera
    cam2_from_cam1: Pose
    points_cam1: np.ndarray
    inlier_mask: np.ndarray
    noise_px: float
    degeneracy: str

    __repr__ = _problem_repr


@dataclass(frozen=True, repr=False)
class PnPProblem:
    """World points and their pixels in one camera, with the truth.

    Attributes
    ----------
    points_world : ndarray, shape (N, 3)
    pixels : ndarray, shape (N, 2)
    camera : Camera
        The intrinsics and image size (its pose is the identity; the truth is
        ``cam_from_world``).
    cam_from_world : Pose
        The true extrinsics, frames ``("cam", "world")``.
    inlier_mask : ndarray of bool, shape (N,)
    noise_px : float
    degeneracy : str
    """

    points_world: np.ndarray
    pixels: np.ndarray
    camera: Camera
    cam_from_world: Pose
    inlier_mask: np.ndarray
    noise_px: float
    degeneracy: str

    __repr__ = _problem_repr


def _options(num_points, outlier_ratio, noise_px, image_size, focal_px):
    num_points = check_count("num_points", num_points, 1)
    outlier_ratio = check_at_least("outlier_ratio", outlier_ratio, 0.0)
    if outlier_ratio >= 1.0:
        raise ValueError(f"outlier_ratio must be in [0, 1); got {outlier_ratio:g}")
    noise_px = check_at_least("noise_px", noise_px, 0.0)
    focal_px = check_positive("focal_px", focal_px)
    width, height = (check_count(name, n, 1) for name, n in zip("wh", image_size, strict=True))
    model = PinholeModel([focal_px, focal_px, (width - 1) / 2, (height - 1) / 2])
    camera = Camera(model, image_size=(width, height)).validate()
    return num_points, outlier_ratio, noise_px, camera


def _rays(rng, camera: Camera, count: int) -> np.ndarray:
    """Directions (count, 3), z = 1, through pixels uniform over the image less the margin."""
    width, height = camera.image_size
    pixels = rng.uniform(
        [_MARGIN_PX, _MARGIN_PX], [width - 1 - _MARGIN_PX, height - 1 - _MARGIN_PX], (count, 2)
    )
    fx, fy, cx, cy = np.asarray(camera.model.params, dtype=np.float64)
    return np.column_stack([(pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy, np.ones(count)])


def _points(rng, camera: Camera, count: int, planar: bool) -> np.ndarray:
    """Points (count, 3) in the camera's frame, in its frustum, on a plane when ``planar``."""
    rays = _rays(rng, camera, count)
    if not planar:
        return rays * rng.uniform(*_DEPTH, (count, 1))
    tilt = rng.uniform(0.0, _MAX_TILT_RAD)
    azimuth = rng.uniform(0.0, 2 * np.pi)
    normal = np.array(
        [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)]
    )
    anchor = np.array([0.0, 0.0, np.mean(_DEPTH)])
    depth = (normal @ anchor) / (rays @ normal)  # where each ray meets the plane
    return rays * depth[:, None]


def _project(camera: Camera, points_cam: np.ndarray) -> np.ndarray:
    pixels, _ = camera.model.project(points_cam)
    return np.asarray(pixels, dtype=np.float64)


def _in_image(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    width, height = camera.image_size
    return (
        (pixels[:, 0] >= 0)
        & (pixels[:, 0] <= width - 1)
        & (pixels[:, 1] >= 0)
        & (pixels[:, 1] <= height - 1)
    )


def _outlier_positions(rng, num_points: int, outlier_ratio: float) -> np.ndarray:
    mask = np.zeros(num_points, dtype=bool)
    count = int(round(outlier_ratio * num_points))
    mask[rng.choice(num_points, size=count, replace=False)] = True
    return mask


def _far_pixels(rng, camera: Camera, count: int, distance_fn, margin: float) -> np.ndarray:
    """``count`` pixels uniform over the image whose ``distance_fn(pixels, rows)`` >= margin."""
    width, height = camera.image_size
    out = np.empty((count, 2))
    todo = np.arange(count)
    for _ in range(1000):
        if todo.size == 0:
            return out
        out[todo] = rng.uniform([-0.5, -0.5], [width - 0.5, height - 0.5], (todo.size, 2))
        todo = todo[distance_fn(out[todo], todo) < margin]
    raise RuntimeError("no pixel of the image lies far enough from the truth for an outlier")


def _duplicated(rng, count: int, distinct: int) -> np.ndarray:
    """Indices (count,) into ``distinct`` items, each used at least once where count allows."""
    index = np.arange(count) % distinct
    rng.shuffle(index)
    return index


def make_two_view_problem(
    rng=None,
    *,
    num_points: int = 100,
    outlier_ratio: float = 0.0,
    noise_px: float = 0.5,
    degeneracy: str = "none",
    image_size: tuple[int, int] = (640, 480),
    focal_px: float = 500.0,
) -> TwoViewProblem:
    """A seeded two-view problem: correspondences, the true relative pose, the true inliers.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
    num_points : int
        The number of correspondences N, >= 1.
    outlier_ratio : float
        The fraction of them that are outliers, in [0, 1).
    noise_px : float
        The standard deviation of the inliers' noise per pixel coordinate, >= 0.
    degeneracy : {"none", "planar", "pure_rotation", "tiny_baseline", "duplicates"}
        See docs/testing.md, "Random estimation problems".
    image_size : (int, int)
    focal_px : float

    Returns
    -------
    TwoViewProblem

    Examples
    --------
    >>> problem = make_two_view_problem(0, num_points=50, outlier_ratio=0.2)
    >>> problem
    TwoViewProblem(50 correspondences, 40 inliers, noise 0.5 px, degeneracy='none')
    >>> problem.pixels1.shape, problem.cam2_from_cam1.frames
    ((50, 2), ('cam2', 'cam1'))
    """
    rng = as_rng(rng)
    check_choice("degeneracy", degeneracy, TWO_VIEW_DEGENERACIES)
    num_points, outlier_ratio, noise_px, camera = _options(
        num_points, outlier_ratio, noise_px, image_size, focal_px
    )
    axis = rng.standard_normal(3)
    rotation = so3.exp(axis / np.linalg.norm(axis) * rng.uniform(0.05, _MAX_ROTATION_RAD))
    if degeneracy == "pure_rotation":
        translation = np.zeros(3)
    else:
        direction = rng.standard_normal(3)
        translation = _BASELINE[degeneracy] * direction / np.linalg.norm(direction)
    cam2_from_cam1 = Pose(rotation, translation, frames=("cam2", "cam1"))

    distinct = _DISTINCT["two_view"] if degeneracy == "duplicates" else num_points
    points = np.empty((0, 3))
    while len(points) < distinct:  # keep the points the second camera sees too
        drawn = _points(rng, camera, 2 * distinct, planar=degeneracy == "planar")
        seen = cam2_from_cam1.apply(drawn)
        keep = (seen[:, 2] > 0) & _in_image(camera, _project(camera, seen))
        points = np.concatenate([points, drawn[keep]])[:distinct]
    pixels1 = _project(camera, points) + noise_px * rng.standard_normal((distinct, 2))
    pixels2 = _project(camera, cam2_from_cam1.apply(points))
    pixels2 = pixels2 + noise_px * rng.standard_normal((distinct, 2))
    if degeneracy == "duplicates":
        index = _duplicated(rng, num_points, distinct)
        points, pixels1, pixels2 = points[index], pixels1[index], pixels2[index]

    outliers = _outlier_positions(rng, num_points, outlier_ratio)
    K = np.asarray(camera.K, dtype=np.float64)
    K_inv = np.linalg.inv(K)
    if degeneracy == "pure_rotation":
        H = K @ rotation @ K_inv  # the infinite homography: x2 ~ H x1

        def distance(candidates, rows):
            x1 = np.column_stack([pixels1[outliers][rows], np.ones(len(rows))])
            mapped = x1 @ H.T
            return np.linalg.norm(candidates - mapped[:, :2] / mapped[:, 2:], axis=1)

    else:
        F = K_inv.T @ so3.hat(translation) @ rotation @ K_inv

        def distance(candidates, rows):
            lines = np.column_stack([pixels1[outliers][rows], np.ones(len(rows))]) @ F.T
            x2 = np.column_stack([candidates, np.ones(len(rows))])
            return np.abs(np.sum(lines * x2, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)

    pixels2 = pixels2.copy()
    pixels2[outliers] = _far_pixels(
        rng, camera, int(outliers.sum()), distance, outlier_margin_px(noise_px)
    )
    return TwoViewProblem(
        pixels1, pixels2, camera, cam2_from_cam1, points, ~outliers, noise_px, degeneracy
    )


def make_pnp_problem(
    rng=None,
    *,
    num_points: int = 100,
    outlier_ratio: float = 0.0,
    noise_px: float = 0.5,
    degeneracy: str = "none",
    image_size: tuple[int, int] = (640, 480),
    focal_px: float = 500.0,
) -> PnPProblem:
    """A seeded PnP problem: world points, their pixels, the true pose, the true inliers.

    The arguments are those of :func:`make_two_view_problem` (the same
    defaults and ranges), but for ``degeneracy``, one of ``"none"``,
    ``"planar"`` and ``"duplicates"`` (``"pure_rotation"`` and
    ``"tiny_baseline"`` are two-view notions). Returns a :class:`PnPProblem`.

    Examples
    --------
    >>> problem = make_pnp_problem(0, num_points=40, outlier_ratio=0.5, degeneracy="planar")
    >>> problem
    PnPProblem(40 correspondences, 20 inliers, noise 0.5 px, degeneracy='planar')
    """
    rng = as_rng(rng)
    check_choice("degeneracy", degeneracy, PNP_DEGENERACIES)
    num_points, outlier_ratio, noise_px, camera = _options(
        num_points, outlier_ratio, noise_px, image_size, focal_px
    )
    cam_from_world = random_pose(rng, translation_scale=3.0, frames=("cam", "world"))
    distinct = _DISTINCT["pnp"] if degeneracy == "duplicates" else num_points
    points_cam = _points(rng, camera, distinct, planar=degeneracy == "planar")
    pixels = _project(camera, points_cam) + noise_px * rng.standard_normal((distinct, 2))
    if degeneracy == "duplicates":
        index = _duplicated(rng, num_points, distinct)
        points_cam, pixels = points_cam[index], pixels[index]
    points_world = np.asarray(cam_from_world.inverse().apply(points_cam), dtype=np.float64)
    outliers = _outlier_positions(rng, num_points, outlier_ratio)
    true_pixels = _project(camera, points_cam[outliers]) if outliers.any() else None

    def distance(candidates, rows):
        return np.linalg.norm(candidates - true_pixels[rows], axis=1)

    pixels = pixels.copy()
    pixels[outliers] = _far_pixels(
        rng, camera, int(outliers.sum()), distance, outlier_margin_px(noise_px)
    )
    return PnPProblem(points_world, pixels, camera, cam_from_world, ~outliers, noise_px, degeneracy)

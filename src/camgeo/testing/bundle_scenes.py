"""Seeded bundle-adjustment problems with ground truth, and the same problem in pycolmap.

:func:`make_bundle_scene` builds cameras around (or along) a scene, points
seen by subsets of them with Gaussian pixel noise, and a perturbed start;
:func:`pycolmap_bundle_adjust` runs COLMAP's bundle adjustment (Ceres) on
the same start, for the reference test and the benchmark.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from camgeo._validation import as_rng, check_choice, check_positive
from camgeo.camera.camera import Camera
from camgeo.camera.colmap import colmap_from_model, model_from_colmap
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.testing.scenes import look_at, random_points_in_box

__all__ = ["BundleScene", "make_bundle_scene", "pycolmap_bundle_adjust"]


@dataclass(frozen=True, repr=False)
class BundleScene:
    """A bundle-adjustment problem with its ground truth.

    Attributes
    ----------
    cameras_true, cameras_start : list of Camera
        The true cameras and the perturbed start (poses, and intrinsics when
        ``intrinsics_noise`` was given).
    points_true, points_start : ndarray, shape (P, 3)
        World points, true and perturbed.
    observations : Observations
        The true projections plus Gaussian noise of ``noise_px`` per coordinate.
    noise_px : float
    """

    cameras_true: list
    cameras_start: list
    points_true: np.ndarray
    points_start: np.ndarray
    observations: Observations
    noise_px: float

    def __repr__(self) -> str:
        return (
            f"BundleScene({len(self.cameras_true)} cameras, {len(self.points_true)} points, "
            f"{len(self.observations)} observations, noise {self.noise_px:g} px)"
        )


def make_bundle_scene(
    rng=None,
    *,
    num_cameras: int = 10,
    num_points: int = 500,
    layout: str = "around",
    image_size: tuple[int, int] = (640, 480),
    focal_px: float = 500.0,
    distortion=(),
    noise_px: float = 0.5,
    max_views: int | None = 8,
    rotation_noise_rad: float = 0.01,
    translation_noise: float = 0.05,
    point_noise: float = 0.05,
    intrinsics_noise: float = 0.0,
) -> BundleScene:
    """A seeded bundle-adjustment problem: cameras, points, noisy pixels, a perturbed start.

    Parameters
    ----------
    layout : {"around", "along"}
        ``"around"``: cameras on a ring of radius 6 around a cube of points
        of half-size 1 (heights within +-1), looking at its centre.
        ``"along"``: cameras on a line along x, looking forward (+y) at
        points in a slab 4 to 8 units ahead (a street).
    distortion : sequence of float
        OpenCV's coefficients of the shared pinhole model (0, 4, 5, 8, 12 or 14).
    max_views : int or None
        Each point is observed by a random subset of at most this many of
        the cameras that see it (in front, inside the image); points seen
        by fewer than two cameras are not used.
    rotation_noise_rad, translation_noise, point_noise : float
        The start: each pose is moved by a random rotation of about this
        angle and a translation of this standard deviation per axis
        (camera 0 is left at its true pose); each point by this standard
        deviation per axis.
    intrinsics_noise : float
        Relative perturbation of the focal lengths of the start (0: exact).

    Examples
    --------
    >>> scene = make_bundle_scene(0, num_cameras=4, num_points=50)
    >>> scene
    BundleScene(4 cameras, 50 points, ... observations, noise 0.5 px)
    """
    rng = as_rng(rng)
    check_choice("layout", layout, ("around", "along"))
    check_positive("focal_px", focal_px)
    width, height = image_size
    model = PinholeModel.from_intrinsics(
        focal_px, focal_px, (width - 1) / 2, (height - 1) / 2, tuple(distortion)
    )
    if layout == "around":
        angle = 2 * np.pi * np.arange(num_cameras) / num_cameras + rng.uniform(
            -0.1, 0.1, num_cameras
        )
        eyes = np.stack(
            [6.0 * np.cos(angle), 6.0 * np.sin(angle), rng.uniform(-1.0, 1.0, num_cameras)], -1
        )
        poses = look_at(eyes, rng.uniform(-0.2, 0.2, (num_cameras, 3)), up=(0.0, 0.0, 1.0))
        candidates = random_points_in_box(rng, 4 * num_points + 100)
    else:
        x = np.linspace(0.0, 0.5 * num_cameras, num_cameras)
        eyes = np.stack([x, np.zeros(num_cameras), rng.uniform(-0.1, 0.1, num_cameras)], -1)
        targets = eyes + np.array([0.0, 6.0, 0.0]) + rng.uniform(-1.0, 1.0, (num_cameras, 3))
        poses = look_at(eyes, targets, up=(0.0, 0.0, 1.0))
        length = 0.5 * num_cameras
        candidates = random_points_in_box(
            rng,
            4 * num_points + 100,
            half_size=(0.5 * length + 2.0, 2.0, 2.0),
            center=(0.5 * length, 6.0, 0.0),
        )
    rotations = np.asarray(poses.rotation)
    translations = np.asarray(poses.translation)
    points_cam = np.einsum("cij,pj->cpi", rotations, candidates) + translations[:, None, :]
    pixels, valid = model.project(points_cam)
    pixels, valid = np.asarray(pixels), np.asarray(valid)
    inside = (
        valid
        & (pixels[..., 0] >= -0.5)
        & (pixels[..., 0] <= width - 0.5)
        & (pixels[..., 1] >= -0.5)
        & (pixels[..., 1] <= height - 0.5)
    )  # (C, candidates)
    if max_views is not None:
        # A random subset of at most max_views of the cameras that see each point.
        ranks = np.argsort(np.argsort(rng.random(inside.shape) + ~inside, axis=0), axis=0)
        inside &= ranks < max_views
    seen = np.flatnonzero(inside.sum(axis=0) >= 2)
    if len(seen) < num_points:
        raise ValueError(
            f"num_points must be at most the {len(seen)} points this layout sees twice; "
            f"got {num_points}"
        )
    chosen = seen[:num_points]
    points = candidates[chosen]
    image_idx, point_idx = np.nonzero(inside[:, chosen])
    order = np.lexsort((image_idx, point_idx))
    image_idx, point_idx = image_idx[order], point_idx[order]
    measured = pixels[image_idx, chosen[point_idx]] + noise_px * rng.standard_normal(
        (len(image_idx), 2)
    )
    observations = Observations(
        point_idx, image_idx, measured, num_points=num_points, num_images=num_cameras
    )
    cameras_true = [Camera(model, poses[i], tuple(image_size)) for i in range(num_cameras)]
    # The start: camera 0 exact (where a gauge is fixed), the others and the points moved.
    delta_rotation = so3.exp(rotation_noise_rad * rng.standard_normal((num_cameras, 3)))
    delta_translation = translation_noise * rng.standard_normal((num_cameras, 3))
    delta_rotation[0] = np.eye(3)
    delta_translation[0] = 0.0
    start_poses = Pose(
        delta_rotation @ rotations,
        translations + delta_translation,
        frames=poses.frames,
        assume_valid=True,
    )
    start_model = model
    if intrinsics_noise:
        params = np.asarray(model.params).copy()
        params[:2] *= 1.0 + intrinsics_noise * rng.standard_normal()
        params[1] = params[0]
        start_model = model.with_params(params)
    cameras_start = [
        Camera(start_model, start_poses[i], tuple(image_size)) for i in range(num_cameras)
    ]
    points_start = points + point_noise * rng.standard_normal(points.shape)
    return BundleScene(cameras_true, cameras_start, points, points_start, observations, noise_px)


def pycolmap_bundle_adjust(
    cameras,
    points_world,
    observations: Observations,
    *,
    refine_focal_length: bool = False,
    refine_extra_params: bool = False,
    max_iterations: int = 100,
    gauge: bool = True,
):
    """COLMAP's bundle adjustment (Ceres) of the same problem, in camgeo's conventions.

    Each camera becomes a COLMAP camera of its own (``colmap_from_model``:
    RADIAL for a pinhole with ``fx = fy`` and k1, k2, ...; half-pixel shift
    applied), each image a trivial rig and frame, each observation a 2D
    point (pixels + 0.5). ``refine_extra_params`` refines the distortion
    coefficients, ``refine_focal_length`` the focal length; the principal
    point stays. ``gauge`` fixes COLMAP's ``TWO_CAMS_FROM_WORLD`` gauge.

    Returns
    -------
    cameras : list of Camera
        The optimized cameras (camgeo's conventions).
    points_world : ndarray, shape (P, 3)
    summary : pycolmap.CeresBundleAdjustmentSummary-like
        ``summary.ceres_summary`` holds Ceres' costs (``0.5 * sum r^2``).
    seconds : float
        Wall time of the solve alone (not of building the reconstruction).
    """
    # pycolmap is optional, a test dependency only
    import pycolmap

    points_world = np.asarray(points_world, dtype=np.float64)
    reconstruction = pycolmap.Reconstruction()
    keypoints = []
    for i, camera in enumerate(cameras):
        name, params = colmap_from_model(camera.model)
        size = camera.image_size or (1, 1)  # BAL has no image size; COLMAP's BA ignores it
        reconstruction.add_camera_with_trivial_rig(
            pycolmap.Camera(
                model=name, width=int(size[0]), height=int(size[1]), params=params, camera_id=i + 1
            )
        )
        point_idx, pixels = observations.for_image(i)
        keypoints.append((point_idx, pixels))
    for i, camera in enumerate(cameras):
        point_idx, pixels = keypoints[i]
        pose = camera.cam_from_world
        rigid = pycolmap.Rigid3d(
            pycolmap.Rotation3d(np.asarray(pose.rotation, dtype=np.float64)),
            np.asarray(pose.translation, dtype=np.float64),
        )
        image = pycolmap.Image(
            name=f"{i}",
            keypoints=np.asarray(pixels, dtype=np.float64).reshape(-1, 2) + 0.5,
            camera_id=i + 1,
            image_id=i + 1,
        )
        reconstruction.add_image_with_trivial_frame(image, rigid)
    order = np.argsort(observations.point_idx, kind="stable")
    # The position of each observation among its image's keypoints.
    position = np.empty(len(observations), np.int64)
    for i in range(len(cameras)):
        rows = np.flatnonzero(observations.image_idx == i)
        position[rows] = np.arange(len(rows))
    point_ids = {}
    tracks: dict[int, list] = {}
    for k in order:
        tracks.setdefault(int(observations.point_idx[k]), []).append(
            (int(observations.image_idx[k]) + 1, int(position[k]))
        )
    for j, elements in tracks.items():
        track = pycolmap.Track()
        for image_id, point2d in elements:
            track.add_element(image_id, point2d)
        point_ids[j] = reconstruction.add_point3D(points_world[j], track)
    options = pycolmap.BundleAdjustmentOptions()
    options.print_summary = False
    options.refine_focal_length = refine_focal_length
    options.refine_extra_params = refine_extra_params
    options.refine_principal_point = False
    options.ceres.solver_options.max_num_iterations = max_iterations
    config = pycolmap.BundleAdjustmentConfig()
    for i in range(len(cameras)):
        config.add_image(i + 1)
    if gauge:
        config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    adjuster = pycolmap.create_default_bundle_adjuster(options, config, reconstruction)
    start = time.perf_counter()
    summary = adjuster.solve()
    seconds = time.perf_counter() - start
    result_cameras = []
    for i, camera in enumerate(cameras):
        image = reconstruction.image(i + 1)
        colmap_camera = reconstruction.camera(i + 1)
        name, _ = colmap_from_model(camera.model)
        model = model_from_colmap(name, list(colmap_camera.params))
        if model.num_params != camera.model.num_params:
            model = camera.model.with_params(_padded(camera.model, model))
        rigid = image.cam_from_world()
        pose = Pose(
            np.asarray(rigid.rotation.matrix()),
            np.asarray(rigid.translation),
            frames=camera.cam_from_world.frames,
        )
        result_cameras.append(Camera(model, pose, camera.image_size))
    points = points_world.copy()
    for j, point_id in point_ids.items():
        points[j] = reconstruction.point3D(point_id).xyz
    return result_cameras, points, summary, seconds


def _padded(template, model) -> np.ndarray:
    """``model``'s parameters in the layout of ``template`` (zeros for absent coefficients)."""
    params = np.zeros(template.num_params)
    for k, name in enumerate(template.param_names):
        if name in model.param_names:
            params[k] = float(model.param(name))
    return params

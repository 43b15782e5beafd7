"""Incremental reconstruction from tracks and known intrinsics: ``reconstruct``.

The driver of the common case where only the intrinsics are known (what COLMAP's mapper
and OpenCV's ``sfm`` module do, in short): an initial pair by the 5-point LO-RANSAC,
then in turn register the image that sees the most triangulated points (P3P RANSAC),
triangulate the tracks with two registered views, and bundle-adjust as the model grows.

See docs/reconstruction.md, "The incremental driver" (each step and its thresholds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse

from camgeo._results import Result
from camgeo._validation import as_rng, check_at_least, check_count, check_positive
from camgeo.camera import Camera, as_camera_list
from camgeo.epipolar.estimate import find_essential_matrix
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.optim.losses import make_loss
from camgeo.pose.estimate import find_camera_pose
from camgeo.reconstruction.bundle import bundle_adjust
from camgeo.reconstruction.model import Reconstruction
from camgeo.triangulation import triangulate_points, triangulate_two_view

__all__ = ["ReconstructionResult", "reconstruct"]


@dataclass(frozen=True, repr=False)
class ReconstructionResult(Result):
    """What :func:`reconstruct` built, in the indexing of its input.

    Attributes
    ----------
    cameras : tuple of (Camera or None)
        Per image, the given intrinsics with the estimated ``cam_from_world``;
        None where the image is not registered.
    points_world : ndarray, shape (P, 3)
        Per track, its point; NaN where it was not triangulated.
    point_valid : ndarray of bool, shape (P,)
    observations : Observations
        The observations the final model uses (inliers of registered images
        on valid points), same point and image indices as the input.
    registered : ndarray of bool, shape (num_images,)
    unregistered : dict of int to str
        Why each image that is not registered could not be.
    initial_pair : (int, int) or None
    initial_rms_px, final_rms_px : float
        RMS reprojection error of the final bundle adjustment's start and end.
    bundle_rms_px : tuple of (float, float)
        Each bundle adjustment's RMS reprojection error at its start and end, in order
        (the first on the initial pair).
    success : bool
    reason : str
    """

    cameras: tuple[Camera | None, ...]
    points_world: np.ndarray
    point_valid: np.ndarray
    observations: Observations
    registered: np.ndarray
    unregistered: dict[int, str]
    initial_pair: tuple[int, int] | None
    initial_rms_px: float
    final_rms_px: float
    bundle_rms_px: tuple[tuple[float, float], ...]
    success: bool
    reason: str = ""
    history: tuple[str, ...] = field(default=())

    @property
    def bundle_adjustments(self) -> int:
        """How many bundle adjustments ran."""
        return len(self.bundle_rms_px)

    @property
    def num_registered(self) -> int:
        return int(np.count_nonzero(self.registered))

    @property
    def num_points(self) -> int:
        return int(np.count_nonzero(self.point_valid))

    def to_reconstruction(self) -> tuple[Reconstruction, np.ndarray, np.ndarray]:
        """The registered images and valid points alone, renumbered from 0.

        Returns ``(reconstruction, image_ids, point_ids)``: entry ``k`` of
        each is the input index of the reconstruction's image / point ``k``.
        """
        image_ids = np.flatnonzero(self.registered)
        point_ids = np.flatnonzero(self.point_valid)
        new_image = np.full(len(self.registered), -1)
        new_image[image_ids] = np.arange(len(image_ids))
        new_point = np.full(len(self.point_valid), -1)
        new_point[point_ids] = np.arange(len(point_ids))
        obs = self.observations
        observations = Observations(
            new_point[obs.point_idx],
            new_image[obs.image_idx],
            obs.pixels,
            num_points=len(point_ids),
            num_images=len(image_ids),
        )
        cameras = [self.cameras[i] for i in image_ids]
        return (
            Reconstruction(cameras, self.points_world[point_ids], observations),
            image_ids,
            point_ids,
        )

    def _repr_fields(self) -> str:
        return (
            f"registered={self.num_registered}/"
            f"{len(self.registered)}, points={self.num_points}/{len(self.point_valid)}, "
            f"observations={len(self.observations)}, rms_px={self.final_rms_px:.4g}"
        )


class _Model:
    """The growing model: poses of registered images, points, inlier observations."""

    def __init__(self, observations: Observations, cameras: list[Camera], threshold_px: float):
        self.obs = observations
        self.cameras = cameras
        self.threshold = threshold_px
        self.poses: dict[int, Pose] = {}
        self.points = np.full((observations.num_points, 3), np.nan)
        self.valid = np.zeros(observations.num_points, bool)
        self.inlier = np.ones(len(observations), bool)  # observations not rejected
        self.order: list[int] = []  # registration order; order[0] is the world frame
        # Images whose given intrinsics are identical share them when they are refined.
        keys: dict = {}
        self.group = np.array([keys.setdefault(c.model.identity_key(), len(keys)) for c in cameras])

    def in_registered(self) -> np.ndarray:
        """Observations in registered images, (M,) bool."""
        registered = np.zeros(self.obs.num_images, bool)
        registered[self.order] = True
        return registered[self.obs.image_idx]

    def used(self) -> np.ndarray:
        """Observations in registered images not rejected, (M,) bool."""
        return self.in_registered() & self.inlier

    def camera(self, image: int) -> Camera:
        model = self.cameras[image]
        return Camera(model.model, self.poses[image], model.image_size)

    def register(self, image: int, pose: Pose) -> None:
        self.poses[image] = pose
        self.order.append(image)

    def triangulate_new(self, min_angle_deg: float, rounds: int = 3) -> int:
        """Triangulate the tracks that have >= 2 registered views and no point yet.

        A track that fails only because some view does not fit loses its worst
        observation and is tried again, up to ``rounds`` times (a robust
        triangulation for the few outliers a track carries).
        """
        total = 0
        candidates = np.ones(self.obs.num_points, bool)
        for _ in range(rounds + 1):
            use = self.used() & ~self.valid[self.obs.point_idx] & candidates[self.obs.point_idx]
            views = np.bincount(self.obs.point_idx[use], minlength=self.obs.num_points)
            candidates &= views >= 2
            use &= candidates[self.obs.point_idx]
            if not use.any():
                break
            sub, images = self._sub_observations(use)
            cameras = [self.camera(i) for i in images]
            result = triangulate_points(cameras, sub, refine=True)
            fits = result.max_reprojection_error_px <= self.threshold
            good = (
                candidates
                & result.valid
                & result.in_front
                & (result.triangulation_angle_deg >= min_angle_deg)
                & fits
            )
            accepted = np.flatnonzero(good)
            self.points[accepted] = result.points_world[accepted]
            self.valid[accepted] = True
            total += len(accepted)
            # Retry the tracks whose position exists but some view does not fit, without it.
            retry = candidates & ~good & ~fits & (views >= 3)
            retry &= np.all(np.isfinite(result.points_world), axis=-1)
            rows = np.flatnonzero(use & retry[self.obs.point_idx])
            if len(rows) == 0:
                break
            errors = self._errors_at(rows, result.points_world)
            worst = np.full(self.obs.num_points, -1.0)
            np.maximum.at(worst, self.obs.point_idx[rows], errors)
            drop = rows[errors >= worst[self.obs.point_idx[rows]]]
            self.inlier[drop] = False
            candidates = retry
        return int(total)

    def _errors_at(self, rows: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Reprojection errors (px) of observations ``rows`` for the points ``points`` (P, 3)."""
        errors = np.full(len(rows), np.inf)
        images = self.obs.image_idx[rows]
        rotations = np.stack([np.asarray(self.poses[i].rotation) for i in self.order])
        translations = np.stack([np.asarray(self.poses[i].translation) for i in self.order])
        slot = np.full(self.obs.num_images, -1)
        slot[self.order] = np.arange(len(self.order))
        for group in np.unique(self.group[images]):
            here = np.flatnonzero(self.group[images] == group)
            at = rows[here]
            cams = slot[images[here]]
            points_cam = np.einsum("nij,nj->ni", rotations[cams], points[self.obs.point_idx[at]])
            points_cam += translations[cams]
            model = self.cameras[int(images[here[0]])].model
            pixels, ok = model.project(points_cam)
            error = np.linalg.norm(pixels - self.obs.pixels[at], axis=-1)
            errors[here] = np.where(ok, error, np.inf)
        return errors

    def _sub_observations(self, mask: np.ndarray) -> tuple[Observations, np.ndarray]:
        """The observations in ``mask``, with images renumbered (points keep their ids)."""
        images = np.unique(self.obs.image_idx[mask])
        new_image = np.full(self.obs.num_images, -1)
        new_image[images] = np.arange(len(images))
        sub = Observations(
            self.obs.point_idx[mask],
            new_image[self.obs.image_idx[mask]],
            self.obs.pixels[mask],
            num_points=self.obs.num_points,
            num_images=len(images),
        )
        return sub, images

    def errors(self) -> np.ndarray:
        """Reprojection error (px) of every observation of a registered image on a valid point
        (rejected ones too); inf elsewhere."""
        errors = np.full(len(self.obs), np.inf)
        rows = np.flatnonzero(self.in_registered() & self.valid[self.obs.point_idx])
        errors[rows] = self._errors_at(rows, self.points)
        return errors

    def filter(self) -> None:
        """Keep the observations within the threshold (rejected ones come back when they fit
        again). A point left with fewer than two, or rejected by most of its registered views
        (a track triangulated on an outlier), is dropped, to be triangulated again."""
        errors = self.errors()
        use = self.in_registered() & self.valid[self.obs.point_idx]
        self.inlier[use] = errors[use] <= self.threshold
        count = self.obs.num_points
        fit = np.bincount(self.obs.point_idx[use & self.inlier], minlength=count)
        misfit = np.bincount(self.obs.point_idx[use & ~self.inlier], minlength=count)
        lost = self.valid & ((fit < 2) | (misfit > fit))
        self.valid[lost] = False
        self.points[lost] = np.nan
        self.inlier[lost[self.obs.point_idx] & self.in_registered()] = True

    def bundle(self, loss: str, refine_intrinsics: tuple[str, ...] = ()) -> Any:
        """Bundle-adjust all registered cameras (the first stays the world frame) and points,
        and the named intrinsics (shared by the images whose given intrinsics are equal)."""
        use = self.used() & self.valid[self.obs.point_idx]
        # Cameras in registration order, so that the gauge (the first camera's pose and
        # the distance to the second) is the initial pair's.
        order = np.asarray(self.order)
        new_image = np.full(self.obs.num_images, -1)
        new_image[order] = np.arange(len(order))
        points = np.flatnonzero(self.valid)
        new_point = np.full(self.obs.num_points, -1)
        new_point[points] = np.arange(len(points))
        sub = Observations(
            new_point[self.obs.point_idx[use]],
            new_image[self.obs.image_idx[use]],
            self.obs.pixels[use],
            num_points=len(points),
            num_images=len(order),
        )
        cameras = [self.camera(i) for i in order]
        result = bundle_adjust(
            cameras,
            self.points[points],
            sub,
            refine_intrinsics=refine_intrinsics,
            intrinsics_groups=self.group[order],
            loss=loss,
            loss_scale=self.threshold,
        )
        refined = {}
        for k, image in enumerate(order):
            self.poses[image] = result.cameras[k].cam_from_world
            refined.setdefault(self.group[image], result.cameras[k])
        if refine_intrinsics:  # every image of a group, registered or not, takes its refinement
            for image, group in enumerate(self.group):
                if group in refined:
                    self.cameras[image] = Camera(
                        refined[group].model, None, refined[group].image_size
                    )
        self.points[points] = result.points_world
        return result


def _shared_counts(observations: Observations) -> scipy.sparse.csr_matrix:
    """``C[i, j]``: how many points images i and j both observe (upper triangle)."""
    seen = scipy.sparse.csr_matrix(
        (np.ones(len(observations)), (observations.image_idx, observations.point_idx)),
        shape=(observations.num_images, observations.num_points),
    )
    return scipy.sparse.triu(seen @ seen.T, k=1).tocsr()


def _pair_pixels(observations: Observations, i: int, j: int):
    points_i, pixels_i = observations.for_image(i)
    points_j, pixels_j = observations.for_image(j)
    common, where_i, where_j = np.intersect1d(points_i, points_j, return_indices=True)
    return common, pixels_i[where_i], pixels_j[where_j]


def _initial_pair(model: _Model, min_points: int, max_pairs: int, min_angle_deg: float, rng):
    """The best initial pair and its relative pose and points, or a reason."""
    counts = _shared_counts(model.obs).tocoo()
    enough = counts.data >= min_points
    rows, cols, shared = counts.row[enough], counts.col[enough], counts.data[enough]
    if len(rows) == 0:
        return None, f"no image pair shares {min_points} points"
    # Most shared points first; among equals, the pair farthest apart in the
    # input order (a video's wide baselines).
    order = np.lexsort((-(cols - rows), -shared))[:max_pairs]
    best = None
    for k in order:
        i, j = int(rows[k]), int(cols[k])
        common, pixels_i, pixels_j = _pair_pixels(model.obs, i, j)
        camera_i, camera_j = model.cameras[i], model.cameras[j]
        found = find_essential_matrix(
            pixels_i, pixels_j, camera_i, camera_j, threshold_px=model.threshold, rng=rng
        )
        if not found.success:
            continue
        rays_i, _ = camera_i.model.unproject(pixels_i)
        rays_j, _ = camera_j.model.unproject(pixels_j)
        pose = found.cam2_from_cam1
        points, valid = triangulate_two_view(rays_i, rays_j, pose)
        valid &= found.inlier_mask
        angles = np.zeros(len(points))
        centre_j = -pose.rotation.T @ pose.translation
        to_i = points[valid] / np.linalg.norm(points[valid], axis=-1, keepdims=True)
        to_j = points[valid] - centre_j
        to_j /= np.linalg.norm(to_j, axis=-1, keepdims=True)
        angles[valid] = np.degrees(np.arccos(np.clip(np.sum(to_i * to_j, axis=-1), -1.0, 1.0)))
        usable = valid & (angles >= min_angle_deg)
        score = int(np.count_nonzero(usable))
        if score >= min_points and (best is None or score > best[0]):
            best = (score, i, j, pose, common[usable], points[usable])
    if best is None:
        return None, (
            f"no image pair among the {len(order)} tried has {min_points} inliers "
            f"triangulated at {min_angle_deg:g} degrees or more"
        )
    return best[1:], ""


def reconstruct(
    observations: Observations,
    cameras: Any,
    *,
    threshold_px: float = 2.0,
    min_angle_deg: float = 1.5,
    min_pair_points: int = 15,
    min_register_points: int = 6,
    max_initial_pairs: int = 30,
    loss: str = "huber",
    refine_intrinsics: tuple[str, ...] = (),
    growth: float = 1.25,
    rng: Any = None,
    progress: bool = False,
) -> ReconstructionResult:
    """Reconstruct cameras and points from tracks, knowing only the intrinsics.

    Parameters
    ----------
    observations : Observations
        The tracks: point ``point_idx[k]`` seen in image ``image_idx[k]`` at
        ``pixels[k]`` (e.g. from :func:`find_image_correspondences`).
    cameras : sequence of Camera, or a Camera batched over images
        The intrinsics of each image (their poses are ignored).
    threshold_px : float
        Inlier threshold in pixels, > 0, for the essential matrix, PnP,
        triangulation and the rejection of observations after each bundle
        adjustment (and the scale of its robust loss).
    min_angle_deg : float
        Smallest triangulation angle of a new point (and of the initial
        pair's inliers that count).
    min_pair_points, min_register_points : int
        Points an initial pair must share (and triangulate well) / an image
        must see among the triangulated points to be registered.
    max_initial_pairs : int
        How many candidate pairs (most shared points first) are tried.
    loss : str
        The bundle adjustments' robust loss (``"linear"``, ``"huber"``, ...).
    refine_intrinsics : sequence of str
        Intrinsics the bundle adjustments refine once three images are
        registered (names as in :func:`bundle_adjust`, e.g. ``("f",)``), shared
        by the images whose given intrinsics are equal: for intrinsics known
        only roughly.
    growth : float
        Bundle-adjust every time the number of registered images has grown
        by this factor (and at the end).
    rng : numpy.random.Generator, int or None
        The randomness of the RANSAC stages.
    progress : bool
        Print a line per registered image.

    Returns
    -------
    ReconstructionResult
        ``success=False`` with a reason when no initial pair works. The
        scale of the reconstruction is fixed by the initial pair's unit
        baseline; the first image of that pair is the world frame.
    """
    if not isinstance(observations, Observations):
        raise TypeError(f"observations must be Observations; got {type(observations).__name__}")
    cameras = as_camera_list("cameras", cameras, observations.num_images)
    check_positive("threshold_px", threshold_px)
    check_at_least("min_angle_deg", min_angle_deg, 0.0)
    check_count("min_pair_points", min_pair_points, 6)  # what the 5-point RANSAC needs
    check_count("min_register_points", min_register_points, 4)  # what P3P RANSAC needs
    check_count("max_initial_pairs", max_initial_pairs, 1)
    if check_positive("growth", growth) <= 1.0:
        raise ValueError(f"growth must be > 1; got {growth:g}")
    make_loss(loss, threshold_px)  # refuse an unknown loss before any work
    options = _Options(
        threshold_px=threshold_px,
        min_angle_deg=min_angle_deg,
        min_register_points=min_register_points,
        loss=loss,
        refine_intrinsics=tuple(refine_intrinsics),
        growth=growth,
        progress=progress,
    )
    rng = as_rng(rng)
    model = _Model(observations, cameras, float(threshold_px))
    found, reason = _initial_pair(model, min_pair_points, max_initial_pairs, min_angle_deg, rng)
    if found is None:
        return _failure(model, reason)
    mapper = _Mapper(model, options, rng)
    mapper.start(*found)
    mapper.grow()
    mapper.finish()
    return mapper.result()


@dataclass(frozen=True)
class _Options:
    """The options of :func:`reconstruct` that the registration and adjustment rounds read."""

    threshold_px: float
    min_angle_deg: float
    min_register_points: int
    loss: str
    refine_intrinsics: tuple[str, ...]
    growth: float
    progress: bool


class _Mapper:
    """The rounds of :func:`reconstruct` after the initial pair: register, triangulate, adjust."""

    def __init__(self, model: _Model, options: _Options, rng: np.random.Generator):
        self.model = model
        self.options = options
        self.rng = rng
        self.history: list[str] = []
        self.unregistered: dict[int, str] = {}
        self.rms: list[tuple[float, float]] = []  # each bundle adjustment's start and end
        self.pair: tuple[int, int] | None = None

    def start(self, i: int, j: int, pose: Pose, point_ids: np.ndarray, points: np.ndarray):
        """Register the initial pair (image ``i`` is the world frame) and adjust it."""
        model, observations = self.model, self.model.obs
        model.register(i, Pose(np.eye(3), np.zeros(3)))
        model.register(j, Pose(pose.rotation, pose.translation))
        model.points[point_ids] = points
        model.valid[point_ids] = True
        # Only the initial pair's inliers vote at first: the other observations of its
        # points in these two images are rejected.
        pair_rows = np.isin(observations.image_idx, [i, j])
        inlier_point = np.zeros(observations.num_points, bool)
        inlier_point[point_ids] = True
        model.inlier[pair_rows & ~inlier_point[observations.point_idx]] = False
        self.history.append(f"initial pair ({i}, {j}): {len(point_ids)} points")
        self.pair = (i, j)
        self.adjust()

    def adjust(self) -> None:
        """Bundle-adjust (intrinsics too once three images are registered), then filter."""
        refine = self.options.refine_intrinsics if len(self.model.order) >= 3 else ()
        result = self.model.bundle(self.options.loss, refine)
        self.rms.append((float(result.initial_rms_px), float(result.final_rms_px)))
        self.model.filter()

    def grow(self) -> None:
        """Register images one by one while one can be; adjust each time the model grew."""
        last_size = 2
        failed: set[int] = set()
        while (chosen := self._next_image(failed)) is not None:
            if not self._register(*chosen):
                failed.add(chosen[0])
                continue
            failed.clear()  # new points may let a failed image register now
            if len(self.model.order) >= self.options.growth * last_size:
                self.adjust()
                last_size = len(self.model.order)

    def _next_image(self, failed: set[int]) -> tuple[int, np.ndarray] | None:
        """The unregistered image (not in ``failed``) that sees the most triangulated
        points, with the rows of those observations; None if none sees enough."""
        model, observations = self.model, self.model.obs
        registered = np.zeros(observations.num_images, bool)
        registered[model.order] = True
        seen = model.valid[observations.point_idx] & model.inlier
        counts = np.bincount(observations.image_idx[seen], minlength=observations.num_images)
        counts[registered] = -1
        counts[list(failed)] = -1
        image = int(np.argmax(counts)) if len(counts) else -1
        if image < 0 or counts[image] < self.options.min_register_points:
            return None
        return image, np.flatnonzero(seen & (observations.image_idx == image))

    def _register(self, image: int, rows: np.ndarray) -> bool:
        """Register ``image`` by P3P + RANSAC on the observations ``rows``, then triangulate
        what it adds; False (and the reason kept) if PnP fails."""
        model, observations, options = self.model, self.model.obs, self.options
        result = find_camera_pose(
            model.points[observations.point_idx[rows]],
            observations.pixels[rows],
            model.cameras[image],
            method="p3p_ransac",
            threshold_px=options.threshold_px,
            rng=self.rng,
        )
        if not result.success or result.num_inliers < options.min_register_points:
            why = result.reason if not result.success else f"{result.num_inliers} PnP inliers"
            self.unregistered[image] = f"PnP failed: {why}"
            return False
        model.register(image, result.cam_from_world)
        model.inlier[rows[~result.inlier_mask]] = False
        self.unregistered.pop(image, None)
        added = model.triangulate_new(options.min_angle_deg)
        line = f"registered image {image} ({result.num_inliers} inliers), {added} new points"
        self.history.append(line)
        if options.progress:
            print(line)
        return True

    def finish(self) -> None:
        """What the last registrations added, once more after the points that the last
        filter dropped are triangulated again."""
        for _ in range(2):
            self.model.triangulate_new(self.options.min_angle_deg)
            self.adjust()

    def result(self) -> ReconstructionResult:
        model, observations = self.model, self.model.obs
        registered = np.zeros(observations.num_images, bool)
        registered[model.order] = True
        for image in np.flatnonzero(~registered):
            self.unregistered.setdefault(
                int(image), f"sees fewer than {self.options.min_register_points} points"
            )
        final = model.used() & model.valid[observations.point_idx]
        return ReconstructionResult(
            cameras=tuple(
                model.camera(k) if registered[k] else None for k in range(len(registered))
            ),
            points_world=model.points.copy(),
            point_valid=model.valid.copy(),
            observations=observations.subset(final),
            registered=registered,
            unregistered=dict(sorted(self.unregistered.items())),
            initial_pair=self.pair,
            initial_rms_px=self.rms[-1][0],
            final_rms_px=self.rms[-1][1],
            bundle_rms_px=tuple(self.rms),
            success=True,
            reason="",
            history=tuple(self.history),
        )


def _failure(model: _Model, reason: str) -> ReconstructionResult:
    """The result when no initial pair works: nothing registered, ``reason`` for every image."""
    observations = model.obs
    return ReconstructionResult(
        cameras=tuple(None for _ in model.cameras),
        points_world=model.points,
        point_valid=model.valid,
        observations=observations.subset(np.zeros(len(observations), bool)),
        registered=np.zeros(observations.num_images, bool),
        unregistered={i: reason for i in range(observations.num_images)},
        initial_pair=None,
        initial_rms_px=float("nan"),
        final_rms_px=float("nan"),
        bundle_rms_px=(),
        success=False,
        reason=reason,
    )

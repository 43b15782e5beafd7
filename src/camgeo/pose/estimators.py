"""The absolute-pose estimator for the RANSAC engine: P3P samples, pixel residuals, LO refits.

:class:`AbsolutePoseEstimator` follows :class:`camgeo.robust.Estimator`: it holds N rays
(from any camera model) and their world points, solves minimal samples with the batched
P3P (C++), scores poses in pixels through the camera's local Jacobian at each ray, and
refits a pose to its inliers by Gauss-Newton. Models are ``[R | t]`` arrays (3, 4) of
``cam_from_world``; :meth:`AbsolutePoseEstimator.pose` turns one into a ``Pose``.

See docs/solvers.md, "The absolute-pose estimator" (the residual, for any camera model).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, shape_error
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.pose.solvers._common import (
    CAM_FROM_WORLD,
    check_correspondences,
    pose_features,
    tangent_bases,
)
from camgeo.pose.solvers._p3p import p3p_kernel

__all__ = ["AbsolutePoseEstimator"]

# Gauss-Newton steps of one refit (the engine repeats refits while the MSAC cost drops).
_REFINE_STEPS = 3


class AbsolutePoseEstimator:
    """2D-3D correspondences for :func:`camgeo.robust.ransac`: P3P samples, pixel residuals.

    Parameters
    ----------
    rays_cam : array_like, shape (N, 3)
        Observed rays in the camera frame (x right, y down, z forward); any
        nonzero length. N >= 3.
    points_world : array_like, shape (N, 3)
        The world points they observe.
    pixels_per_tangent : array_like, shape (N, 2, 2), optional
        Per ray, the camera's Jacobian from tangent-plane coordinates (in the
        ray's :func:`~camgeo.pose.solvers._common.tangent_bases`) to pixels,
        which makes the residuals pixels; :meth:`from_camera` computes it.
        Without it residuals are in tangent-plane units (about radians).
    image_area : float, optional
        The area (in the residuals' unit squared) over which outliers spread,
        for the engine's test against chance (``chance_inlier_probability``).
    usable : array_like of bool, shape (N,), optional
        False for correspondences that must never count as inliers (pixels
        the camera model cannot unproject): their residual is ``inf``.

    Notes
    -----
    ``sample_size`` is 3, ``models`` are ``[R | t]`` (3, 4) of
    ``cam_from_world``, up to 4 per sample. ``refine`` runs Gauss-Newton on
    the pixel residuals of the inliers (the left update ``R <- exp(w) R,
    t <- exp(w) t + v``). See docs/solvers.md, "The absolute-pose estimator" for the residuals.

    Examples
    --------
    >>> from camgeo import create_camera
    >>> from camgeo.robust import ransac
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=200, num_cameras=1, noise_px=0.5, outlier_ratio=0.5)
    >>> camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
    >>> obs = scene.observations
    >>> estimator = AbsolutePoseEstimator.from_camera(
    ...     scene.points_world[obs.point_idx], obs.pixels, camera)
    >>> result = ransac(estimator, threshold=3.0, rng=0)
    >>> cam_from_world = estimator.pose(result.model)
    >>> result.success, bool(cam_from_world.rotation_angle_to(scene.cams_from_world[0]) < 0.01)
    (True, True)
    """

    sample_size = 3
    max_models_per_sample = 4

    def __init__(
        self,
        rays_cam: Any,
        points_world: Any,
        *,
        pixels_per_tangent: Any = None,
        image_area: float | None = None,
        usable: Any = None,
        check_finite: bool = True,
    ):
        rays, points = check_correspondences(
            "AbsolutePoseEstimator", rays_cam, points_world, minimum=3, check_finite=check_finite
        )
        n = len(rays)
        bases = tangent_bases(rays)  # (N, 2, 3)
        if pixels_per_tangent is not None:
            _, (jac,), _ = as_float_arrays(
                {"pixels_per_tangent": (pixels_per_tangent, "(N, 2, 2)")},
                check_finite=check_finite,
                xp=_backend.numpy_xp,
            )
            jac = np.asarray(jac)
            if len(jac) != n:
                raise ValueError(f"pixels_per_tangent has N={len(jac)} but rays_cam has N={n}")
            sides = jac @ bases  # (N, 2, 3): rows J B
        else:
            sides = bases
        rows = np.concatenate([sides, rays[:, None, :]], axis=1)  # (N, 3, 3)
        if usable is not None:
            usable = np.asarray(usable, dtype=bool)
            if usable.shape != (n,):
                raise shape_error("usable", f"({n},)", usable)
            rows = np.where(usable[:, None, None], rows, 0.0)
        self.num_data = n
        self.rays = rays
        self.points = points
        self._rows = rows
        self._features = pose_features(rows, points)  # (12, 3, N)
        self._features_flat = self._features.reshape(12, 3 * n)
        self._image_area = None if image_area is None else float(image_area)

    @classmethod
    def from_camera(
        cls, points_world: Any, pixels: Any, camera: Any, *, check_finite: bool = True
    ) -> AbsolutePoseEstimator:
        """An estimator whose residuals are pixels of ``camera`` (a Camera or CameraModel).

        ``pixels`` (N, 2) are unprojected through the camera's model (its
        pose is ignored: the estimator finds it); pixels the model cannot
        unproject never count as inliers. The spread of the pixels (their
        bounding box) is the area used by the test against chance.
        """
        model = getattr(camera, "model", camera)
        _, (points, pixels), _ = as_float_arrays(
            {"points_world": (points_world, "(N, 3)"), "pixels": (pixels, "(N, 2)")},
            check_finite=check_finite,
            xp=_backend.numpy_xp,
        )
        pixels = np.asarray(pixels, dtype=np.float64)
        rays, valid = model.unproject(pixels, check_finite=False)
        rays = _backend.to_numpy(rays).astype(np.float64)
        valid = _backend.to_numpy(valid)
        rays = np.where(valid[:, None], rays, np.array([0.0, 0.0, 1.0]))
        _, _, d_pixels, _ = model.project_with_jacobians(rays, check_finite=False)
        d_pixels = _backend.to_numpy(d_pixels).astype(np.float64)  # (N, 2, 3)
        bases = tangent_bases(rays)
        jac = d_pixels @ np.swapaxes(bases, -1, -2)  # (N, 2, 2): d pixel / d tangent
        extent = np.ptp(pixels, axis=0) if len(pixels) else np.zeros(2)
        return cls(
            rays,
            np.asarray(points),
            pixels_per_tangent=jac,
            image_area=float(max(extent[0], 1.0) * max(extent[1], 1.0)),
            usable=valid,
            check_finite=False,
        )

    # The estimator protocol -------------------------------------------------------------

    def solve(self, samples: np.ndarray):
        """P3P on every sample at once: models (S, 4, 3, 4) and their validity (S, 4)."""
        return p3p_kernel(self.rays[samples], self.points[samples])

    def squared_errors(self, models: np.ndarray, indices: np.ndarray | None = None) -> np.ndarray:
        """Squared residuals (M, n), in pixels squared with a camera; ``inf`` behind it."""
        if indices is None:
            features, n = self._features_flat, self.num_data
        else:
            n = len(indices)
            features = self._features[:, :, indices].reshape(12, 3 * n)
        q = (models.reshape(-1, 12) @ features).reshape(-1, 3, n)
        depth = q[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            errors = (q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) / (depth * depth)
        errors[~(depth > 0)] = np.inf
        return errors

    def refine(self, model: np.ndarray, inliers: np.ndarray) -> np.ndarray | None:
        """Gauss-Newton on the residuals of ``inliers`` from ``model``; None if it fails."""
        return _gauss_newton(model, self._rows[inliers], self.points[inliers], _REFINE_STEPS)

    def chance_inlier_probability(self, threshold: float) -> float:
        """``pi threshold^2 / image_area``: how often an unrelated point falls within threshold."""
        if self._image_area is None:
            return 0.0
        return min(1.0, np.pi * threshold * threshold / self._image_area)

    # Conversions -------------------------------------------------------------------------

    @staticmethod
    def pose(model: np.ndarray) -> Pose:
        """The ``cam_from_world`` Pose of a model ``[R | t]`` (3, 4)."""
        model = np.asarray(model, dtype=np.float64)
        return Pose._trusted(model[:, :3].copy(), model[:, 3].copy(), CAM_FROM_WORLD)

    @staticmethod
    def model(cam_from_world: Pose) -> np.ndarray:
        """The model ``[R | t]`` (3, 4) of a ``cam_from_world`` Pose."""
        rotation = _backend.to_numpy(cam_from_world.rotation).astype(np.float64)
        translation = _backend.to_numpy(cam_from_world.translation).astype(np.float64)
        return np.concatenate([rotation, translation[:, None]], axis=1)


# Not camgeo.optim, for speed: RANSAC refits each new best model; optim's set-up costs 5x that.
def _gauss_newton(model, rows, points, steps):
    """Minimize the squared residuals ``(q0, q1) / q2``, ``q = rows_i (R x_i + t)``, over (R, t).

    Gauss-Newton with the left update ``R <- exp(w) R``, ``t <- exp(w) t + v``
    (so ``d X_cam / d (v, w) = [I | -hat(X_cam)]``); it stops early when the
    cost rises (keeping the previous pose), a point falls behind the camera
    (returning the last pose with every point in front, or None), or a step
    is below 1e-12. Written on component arrays: the Jacobian of n points is
    assembled in one (2 n, 6) array for one BLAS product.
    """
    rotation, translation = model[:, :3], model[:, 3]
    n = len(points)
    w = rows.transpose(1, 2, 0)  # (3 rows, 3 components, n)
    jac = np.empty((2, n, 6))
    cost = None
    previous = None
    for _ in range(steps):
        p = points @ rotation.T + translation
        p0, p1, p2 = p[:, 0], p[:, 1], p[:, 2]
        q = [w[a, 0] * p0 + w[a, 1] * p1 + w[a, 2] * p2 for a in range(3)]
        depth = q[2]
        if not np.all(depth > 0):
            return _previous_model(previous, cost)
        inv = 1.0 / depth
        r = (q[0] * inv, q[1] * inv)
        new_cost = float(np.dot(r[0], r[0]) + np.dot(r[1], r[1]))
        if cost is not None and new_cost > cost:
            rotation, translation = previous
            break
        cost = new_cost
        for a in range(2):
            # d r_a / d X_cam = (w_a - r_a w_2) / depth, and for the rotation X_cam x that.
            g0 = (w[a, 0] - r[a] * w[2, 0]) * inv
            g1 = (w[a, 1] - r[a] * w[2, 1]) * inv
            g2 = (w[a, 2] - r[a] * w[2, 2]) * inv
            jac[a, :, 0], jac[a, :, 1], jac[a, :, 2] = g0, g1, g2
            jac[a, :, 3] = p1 * g2 - p2 * g1
            jac[a, :, 4] = p2 * g0 - p0 * g2
            jac[a, :, 5] = p0 * g1 - p1 * g0
        flat = jac.reshape(2 * n, 6)
        residual = np.concatenate(r)
        try:
            step = -np.linalg.solve(flat.T @ flat, flat.T @ residual)
        except np.linalg.LinAlgError:
            break
        if not np.isfinite(step).all():  # a near-singular system: keep this pose
            break
        previous = (rotation, translation)
        update = so3.exp(step[3:])
        rotation = update @ rotation
        translation = update @ translation + step[:3]
        if np.linalg.norm(step) < 1e-12:
            break
    return np.concatenate([rotation, translation[:, None]], axis=1)


def _previous_model(previous, cost):
    """The last pose that had every point in front, or None when there is none."""
    if previous is None or cost is None:
        return None
    rotation, translation = previous
    return np.concatenate([rotation, translation[:, None]], axis=1)

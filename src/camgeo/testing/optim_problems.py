"""Seeded sample problems with ground truth, for the optimizer's tests, docs and benchmarks.

Each builder returns a :class:`SampleProblem`: the :class:`~camgeo.optim.Problem`, the
true values, and (for all-Euclidean problems) the same residuals for
``scipy.optimize.least_squares`` through :func:`scipy_functions`. The builders:
:func:`curve_fit`, :func:`calibration_like` and :func:`bundle_adjustment_like`.

See docs/testing.md, "Sample least-squares problems".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse

from camgeo._validation import as_rng, check_choice
from camgeo.lie import Pose, so3
from camgeo.optim.manifolds import Euclidean
from camgeo.optim.problem import ParameterBlock, Problem, ResidualGroup, call_group
from camgeo.testing.scenes import look_at, pinhole_intrinsics

__all__ = [
    "SampleProblem",
    "ScipyFunctions",
    "scipy_functions",
    "curve_fit",
    "calibration_like",
    "bundle_adjustment_like",
    "project_brown_conrady",
]


@dataclass(frozen=True)
class SampleProblem:
    """A sample problem, the truth it was made from, and what it measures."""

    problem: Problem
    truth: dict[str, Any]
    info: dict[str, Any]


# Flat functions for SciPy --------------------------------------------------------------


@dataclass(frozen=True)
class ScipyFunctions:
    """``fun(x) -> (m,)``, ``jac(x) -> csr (m, n)``, the start ``x0`` and ``values(x)``.

    ``x`` stacks the free entries of the problem's Euclidean blocks, in
    block order; ``fun`` returns the whitened residuals (weights applied,
    the loss left to SciPy), so ``0.5 * sum(fun(x)**2)`` is the problem's
    cost for a trivial loss.
    """

    x0: np.ndarray
    fun: Any
    jac: Any
    values: Any
    jac_sparsity: scipy.sparse.csr_matrix


def scipy_functions(problem: Problem) -> ScipyFunctions:
    """The problem's residuals and Jacobian as flat functions of the free entries.

    Only for problems whose blocks are all Euclidean (SciPy has no manifolds).
    """
    for block in problem.blocks.values():
        if not isinstance(block.manifold, Euclidean):
            raise ValueError(
                f"problem must have only Euclidean blocks for SciPy; block {block.name!r} "
                f"is {block.manifold!r}"
            )
    blocks = list(problem.blocks.values())
    column = {}
    offset = 0
    for block in blocks:
        free = block.free.reshape(-1)
        index = np.full(free.size, -1, np.int64)
        index[free] = offset + np.arange(int(free.sum()))
        offset += int(free.sum())
        column[block.name] = index.reshape(block.num_blocks, block.tangent_dim)
    n = offset
    x0 = np.concatenate([block.value.reshape(-1)[block.free.reshape(-1)] for block in blocks])

    def values(x):
        result = {}
        for block in blocks:
            flat = np.array(block.value, dtype=np.float64).reshape(-1)
            flat[block.free.reshape(-1)] = x[column[block.name].reshape(-1)[block.free.reshape(-1)]]
            result[block.name] = flat.reshape(block.value.shape)
        return result

    def evaluate(x, jacobians):
        current = values(x)
        outputs = []
        for group in problem.groups:
            dims = [problem.blocks[name].tangent_dim for name in group.blocks]
            args = [current[name] for name in group.blocks]
            out = call_group(group, args, dims, group.num_rows, jacobians=jacobians)
            root = None
            if group.weights is not None:
                root = np.sqrt(group.weights)
                root = root[:, None] if root.ndim == 1 else root
            outputs.append((group, out, root))
        return outputs

    def fun(x):
        parts = []
        for _, out, root in evaluate(x, False):
            residuals = out.residuals if root is None else out.residuals * root
            parts.append(residuals.reshape(-1))
        return np.concatenate(parts)

    def jac(x):
        rows, cols, data = [], [], []
        start = 0
        for group, out, root in evaluate(x, True):
            m, r = out.residuals.shape
            row = start + np.arange(m * r).reshape(m, r)
            for k, name in enumerate(group.blocks):
                jacobian = out.jacobians[k]
                if jacobian is None:
                    continue
                if root is not None:
                    jacobian = jacobian * root[:, :, None]
                index = group.indices[k]
                index = np.zeros(m, np.int64) if index is None else np.broadcast_to(index, (m,))
                col = column[name][index]  # (m, t)
                rr = np.broadcast_to(row[:, :, None], jacobian.shape)
                cc = np.broadcast_to(col[:, None, :], jacobian.shape)
                keep = cc >= 0
                rows.append(rr[keep])
                cols.append(cc[keep])
                data.append(jacobian[keep])
            start += m * r
        matrix = scipy.sparse.coo_matrix(
            (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(start, n)
        )
        return matrix.tocsr()

    pattern = jac(x0)
    sparsity = scipy.sparse.csr_matrix(
        (np.ones_like(pattern.data), pattern.indices, pattern.indptr), shape=pattern.shape
    )
    return ScipyFunctions(x0, fun, jac, values, sparsity)


# Curve fit -------------------------------------------------------------------------------


def curve_fit(
    rng=None, *, num_samples: int = 50, noise: float = 0.0, outlier_ratio: float = 0.0, **group
) -> SampleProblem:
    """Fit ``y = a * exp(-b * t) + c`` to samples at ``t`` in [0, 4]; truth (2, 1.3, 0.5).

    Outliers add ``+-(2..4)`` to a fraction of the samples. Extra keyword
    arguments go to the :class:`ResidualGroup` (``loss``, ``loss_scale``, ``weights``).
    """
    rng = as_rng(rng)
    truth = np.array([2.0, 1.3, 0.5])
    t = np.linspace(0.0, 4.0, num_samples)
    y = truth[0] * np.exp(-truth[1] * t) + truth[2] + noise * rng.standard_normal(num_samples)
    outliers = rng.random(num_samples) < outlier_ratio
    y[outliers] += rng.choice([-1.0, 1.0], outliers.sum()) * rng.uniform(2.0, 4.0, outliers.sum())

    def residuals(coeffs):
        a, b, c = coeffs
        decay = np.exp(-b * t)
        jacobian = np.stack([decay, -a * t * decay, np.ones_like(t)], axis=-1)
        return a * decay + c - y, [jacobian]

    problem = Problem(
        [ParameterBlock("coeffs", [1.0, 1.0, 0.0])],
        [ResidualGroup("samples", residuals, ["coeffs"], **group)],
    )
    return SampleProblem(problem, {"coeffs": truth}, {"t": t, "y": y, "outliers": outliers})


# Projection with Brown-Conrady distortion --------------------------------------------------


def project_brown_conrady(intrinsics: np.ndarray, points_cam: np.ndarray, *, jacobians=True):
    """Pixels (N, 2) of camera-frame points (N, 3) through fx, fy, cx, cy, k1, k2, p1, p2, k3.

    Returns the pixels, ``d pixels / d intrinsics`` (N, 2, 9) and
    ``d pixels / d points_cam`` (N, 2, 3) (OpenCV's 5-coefficient model:
    ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)``, and
    ``y_d`` with the roles of p1, p2 swapped).
    """
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = intrinsics
    z = points_cam[:, 2]
    x, y = points_cam[:, 0] / z, points_cam[:, 1] / z
    r2 = x * x + y * y
    r4 = r2 * r2
    radial = 1.0 + k1 * r2 + k2 * r4 + k3 * r4 * r2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    pixels = np.stack([fx * xd + cx, fy * yd + cy], axis=-1)
    if not jacobians:
        return pixels, None, None
    n = len(z)
    zero, one = np.zeros(n), np.ones(n)
    d_intrinsics = np.empty((n, 2, 9))
    d_intrinsics[:, 0] = np.stack(
        [
            xd,
            zero,
            one,
            zero,
            fx * x * r2,
            fx * x * r4,
            fx * 2 * x * y,
            fx * (r2 + 2 * x * x),
            fx * x * r4 * r2,
        ],
        axis=-1,
    )
    d_intrinsics[:, 1] = np.stack(
        [
            zero,
            yd,
            zero,
            one,
            fy * y * r2,
            fy * y * r4,
            fy * (r2 + 2 * y * y),
            fy * 2 * x * y,
            fy * y * r4 * r2,
        ],
        axis=-1,
    )
    d_radial = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4  # d radial / d r2
    dxd_dx = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x
    dxd_dy = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
    dyd_dx = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y
    dyd_dy = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x
    d_normalized = np.stack(
        [np.stack([fx * dxd_dx, fx * dxd_dy], -1), np.stack([fy * dyd_dx, fy * dyd_dy], -1)], 1
    )  # (n, 2, 2)
    inv_z = 1.0 / z
    d_xy_d_point = np.zeros((n, 2, 3))
    d_xy_d_point[:, 0, 0] = inv_z
    d_xy_d_point[:, 1, 1] = inv_z
    d_xy_d_point[:, 0, 2] = -x * inv_z
    d_xy_d_point[:, 1, 2] = -y * inv_z
    return pixels, d_intrinsics, d_normalized @ d_xy_d_point


def _rvec_pose_jacobian(rvec: np.ndarray, rotated: np.ndarray) -> np.ndarray:
    """``d p_cam / d (rvec, t)`` (N, 3, 6) of ``p_cam = R p + t``; ``rotated = R p``.

    ``exp(rvec + d) ~= exp(J_l(rvec) d) exp(rvec)`` so ``d p_cam / d rvec = -hat(R p) J_l(rvec)``.
    """
    out = np.empty(rotated.shape[:-1] + (3, 6))
    out[..., :3] = -so3.hat(rotated) @ so3.left_jacobian(rvec)
    out[..., 3:] = np.eye(3)
    return out


def _se3_left_jacobian(points_cam: np.ndarray) -> np.ndarray:
    """``d p_cam / d (v, omega)`` (N, 3, 6) for the left update ``Pose.exp(delta) @ cam_from_x``."""
    out = np.empty(points_cam.shape[:-1] + (3, 6))
    out[..., :3] = np.eye(3)
    out[..., 3:] = -so3.hat(points_cam)
    return out


def _pose_parts(poses: str, value):
    """Rotation matrices and translations of a pose block, either kind."""
    if poses == "se3":
        return np.asarray(value.rotation), np.asarray(value.translation)
    return so3.exp(value[..., :3]), value[..., 3:]


def _pose_block(name: str, pose: Pose, poses: str, **kwargs) -> ParameterBlock:
    if poses == "se3":
        return ParameterBlock(name, pose, **kwargs)
    rvec, tvec = pose.to_rvec_tvec()
    return ParameterBlock(name, np.concatenate([rvec, tvec], axis=-1), **kwargs)


# Calibration-shaped ---------------------------------------------------------------------


def calibration_like(
    rng=None,
    *,
    num_views: int = 20,
    grid: tuple[int, int] = (9, 6),
    noise_px: float = 0.0,
    poses: str = "rvec",
    perturb: bool = True,
    **group,
) -> SampleProblem:
    """Intrinsics (9) shared by ``num_views`` poses of a planar grid of corners (a calibration).

    The target is a ``grid`` of corners 40 mm apart in its plane z = 0; each
    view sees all of it from 0.45 to 0.7 m, tilted by up to 35 degrees, in a
    640 x 480 image with moderate barrel distortion. The start perturbs the
    intrinsics by a few percent and each pose by about 2 degrees and 2 cm.
    """
    rng = as_rng(rng)
    check_choice("poses", poses, ("rvec", "se3"))
    columns, rows = grid
    u, v = np.meshgrid(np.arange(columns) - (columns - 1) / 2, np.arange(rows) - (rows - 1) / 2)
    points_target = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=-1) * 0.04
    intrinsics = np.array([520.0, 515.0, 322.0, 241.0, -0.28, 0.09, 0.001, -0.0015, -0.012])
    tilt = rng.uniform(-0.6, 0.6, (num_views, 2))
    rvec = np.concatenate([tilt, rng.uniform(-0.3, 0.3, (num_views, 1))], axis=1)
    translation = np.stack(
        [
            rng.uniform(-0.08, 0.08, num_views),
            rng.uniform(-0.06, 0.06, num_views),
            rng.uniform(0.45, 0.7, num_views),
        ],
        axis=-1,
    )
    cam_from_target = Pose.from_rvec_tvec(rvec, translation, frames=("cam", "target"))
    points_cam = cam_from_target.apply(points_target)  # (V, N, 3)
    pixels, _, _ = project_brown_conrady(intrinsics, points_cam.reshape(-1, 3), jacobians=False)
    pixels = pixels + noise_px * rng.standard_normal(pixels.shape)
    n = len(points_target)
    view_idx = np.repeat(np.arange(num_views), n)
    corner_idx = np.tile(np.arange(n), num_views)
    start_intrinsics = intrinsics.copy()
    start_poses = cam_from_target
    if perturb:
        start_intrinsics = intrinsics * (1 + np.array([0.03, -0.03, 0.01, -0.01, 0, 0, 0, 0, 0]))
        start_intrinsics[4:] = [-0.2, 0.0, 0.0, 0.0, 0.0]
        step = np.concatenate(
            [rng.normal(0.0, 0.01, (num_views, 3)), rng.normal(0.0, 0.035, (num_views, 3))], axis=1
        )
        start_poses = Pose.exp(step) @ cam_from_target
        start_poses = start_poses.with_frames(("cam", "target"))

    def reprojection(intr, pose_block):
        rotation, tvec = _pose_parts(poses, pose_block)
        rotated = (rotation[view_idx] @ points_target[corner_idx][:, :, None])[:, :, 0]
        points = rotated + tvec[view_idx]
        projected, d_intr, d_point = project_brown_conrady(intr, points)
        if poses == "se3":
            d_pose = d_point @ _se3_left_jacobian(points)
        else:
            d_pose = d_point @ _rvec_pose_jacobian(pose_block[view_idx, :3], rotated)
        return projected - pixels, [d_intr, d_pose]

    problem = Problem(
        [
            ParameterBlock("intrinsics", start_intrinsics),
            _pose_block("poses", start_poses, poses),
        ],
        [
            ResidualGroup(
                "corners",
                reprojection,
                ["intrinsics", "poses"],
                indices={"poses": view_idx},
                **group,
            )
        ],
    )
    truth = {"intrinsics": intrinsics, "poses": cam_from_target}
    return SampleProblem(
        problem, truth, {"points_target": points_target, "pixels": pixels, "view_idx": view_idx}
    )


# Bundle-adjustment-shaped -----------------------------------------------------------------


def bundle_adjustment_like(
    rng=None,
    *,
    num_cameras: int = 200,
    num_points: int = 2000,
    views_per_point: int = 5,
    noise_px: float = 0.5,
    poses: str = "rvec",
    fix_gauge: bool = True,
    **group,
) -> SampleProblem:
    """Poses and points seen by a pinhole camera (f = 500 px, 640 x 480): a bundle adjustment.

    Points fill a cube of half-size 1; cameras sit 6 units from its centre
    within 0.6 rad of the -z axis, looking at it; each point is observed by
    ``views_per_point`` cameras drawn at random, so there are
    ``num_points * views_per_point`` observations. The start perturbs the
    poses by about 0.6 degrees and 3 cm and the points by 3 cm. With
    ``fix_gauge`` the first camera is fixed and so is the x translation of
    the second's z translation (the scale), which removes the 7 gauge freedoms.
    """
    rng = as_rng(rng)
    check_choice("poses", poses, ("rvec", "se3"))
    points = rng.uniform(-1.0, 1.0, (num_points, 3))
    polar = rng.uniform(0.0, 0.6, num_cameras)
    azimuth = rng.uniform(0.0, 2 * np.pi, num_cameras)
    eyes = 6.0 * np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), -np.cos(polar)], -1
    )
    cams_from_world = look_at(eyes, np.zeros(3), up=np.array([0.0, -1.0, 0.0]))
    K = pinhole_intrinsics(500.0, (640, 480))
    focal, centre = K[0, 0], K[:2, 2]
    choice = np.argsort(rng.random((num_points, num_cameras)), axis=1)[:, :views_per_point]
    point_idx = np.repeat(np.arange(num_points), views_per_point)
    camera_idx = choice.reshape(-1)
    rotation = np.asarray(cams_from_world.rotation)
    translation = np.asarray(cams_from_world.translation)
    points_cam = (rotation[camera_idx] @ points[point_idx][:, :, None])[:, :, 0]
    points_cam += translation[camera_idx]
    pixels = focal * points_cam[:, :2] / points_cam[:, 2:] + centre
    pixels += noise_px * rng.standard_normal(pixels.shape)
    step = np.concatenate(
        [rng.normal(0.0, 0.01, (num_cameras, 3)), rng.normal(0.0, 0.03, (num_cameras, 3))], axis=1
    )
    start_poses = (Pose.exp(step) @ cams_from_world).with_frames(cams_from_world.frames)
    start_points = points + rng.normal(0.0, 0.03, points.shape)
    fixed = np.zeros((num_cameras, 6), bool)
    if fix_gauge:
        start_poses = Pose.stack(
            [cams_from_world[0]] + [start_poses[i] for i in range(1, num_cameras)]
        )
        fixed[0] = True
        # The scale moves the second camera's translation along its own z axis (it looks
        # at the centre): fix t_z, or v_z of the left SE(3) update.
        fixed[1, 5 if poses == "rvec" else 2] = True
        start_poses = start_poses.with_frames(cams_from_world.frames)

    def reprojection(camera_block, point_block):
        rotation, tvec = _pose_parts(poses, camera_block)
        rotated = (rotation[camera_idx] @ point_block[point_idx][:, :, None])[:, :, 0]
        p = rotated + tvec[camera_idx]
        inv_z = 1.0 / p[:, 2]
        x, y = p[:, 0] * inv_z, p[:, 1] * inv_z
        d_point = np.zeros((len(p), 2, 3))
        d_point[:, 0, 0] = focal * inv_z
        d_point[:, 1, 1] = focal * inv_z
        d_point[:, 0, 2] = -focal * x * inv_z
        d_point[:, 1, 2] = -focal * y * inv_z
        if poses == "se3":
            d_camera = d_point @ _se3_left_jacobian(p)
        else:
            d_camera = d_point @ _rvec_pose_jacobian(camera_block[camera_idx, :3], rotated)
        d_world = d_point @ rotation[camera_idx]
        residuals = np.stack([focal * x, focal * y], -1) + centre - pixels
        return residuals, [d_camera, d_world]

    problem = Problem(
        [
            _pose_block("cameras", start_poses, poses, fixed=fixed),
            ParameterBlock("points", start_points),
        ],
        [
            ResidualGroup(
                "observations",
                reprojection,
                ["cameras", "points"],
                indices=[camera_idx, point_idx],
                **group,
            )
        ],
    )
    truth = {"cameras": cams_from_world, "points": points}
    return SampleProblem(
        problem, truth, {"camera_idx": camera_idx, "point_idx": point_idx, "pixels": pixels}
    )

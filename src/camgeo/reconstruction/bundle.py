"""Sparse bundle adjustment: :func:`bundle_adjust` over camera poses, 3D points and intrinsics.

Minimizes the (robustified) reprojection error

    cost = 0.5 * sum over observations m of rho(|pixel_m(cam_from_world_i, X_j, K_g) - u_m|^2)

with ``i = image_idx[m]``, ``j = point_idx[m]`` and ``g`` the intrinsics group
of camera ``i``, through :func:`camgeo.optim.solve_least_squares`
(Levenberg-Marquardt): the poses are one ``SE3`` family (left update
``T <- exp(delta) T``, ``delta = (v, omega)`` in the camera frame), the points
one Euclidean family, each model structure's refined intrinsics one
Euclidean family of groups. Each iteration solves the normal equations by
the Schur complement on the cameras (:mod:`camgeo.optim.schur`): the points
are eliminated block by block and the reduced camera system is factored
densely (up to 250 cameras) or solved by block-Jacobi conjugate gradients,
so that an iteration costs time linear in the observations.

The residuals and their Jacobians (pose, point, intrinsics) of the pinhole
family without skew or tilt come from one compiled pass (C++,
``cpp/reconstruction/pinhole_reprojection.cpp``); other models
(Kannala-Brandt, skew, tilt) use their ``project_with_jacobians``.

Gauge. Reprojection errors do not change under a similarity of the whole
scene (7 freedoms). With ``gauge="auto"`` and nothing that fixes it (no
fixed camera, no fixed point), the first camera that
observes anything keeps its pose, and the second keeps the coordinate of
its translation step along which the first camera's centre lies (the
largest component of that centre in the second camera's frame): that
removes the scale (the step ``v`` of a camera's pose moves its
translation, and scaling the scene about the fixed camera moves the second
camera's translation along exactly that vector). With one fixed camera and
no fixed point, only the scale coordinate is fixed; with one or two fixed
points and no fixed camera nothing is (fixing a camera would remove more
than the gauge), nor with more fixed. ``result.gauge`` says
what was fixed; ``gauge="none"`` fixes nothing (the damping keeps the
steps finite, but covariances are then singular).

Threads. The solve runs NumPy's and SciPy's OpenBLAS on one thread
(:class:`camgeo._blas.SingleThreadedBlas`, restored afterwards): its
dense pieces are small and the heavy loops compiled, and OpenBLAS's worker
threads spin on busy cores (measured: 4x slower solves on a loaded machine).
The compiled kernels that split work (the Schur complement's pair products,
and the reprojection, in chunks of 32,768 observations or more) run on
``camgeo.set_num_threads`` threads; their results do not depend on the count.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo import _compiled
from camgeo._backend import numpy_xp
from camgeo._blas import SingleThreadedBlas
from camgeo._validation import as_float_arrays, check_choice, check_positive
from camgeo.camera.camera import Camera, as_camera_list
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations, check_observation_counts
from camgeo.optim import (
    ParameterBlock,
    Problem,
    ResidualGroup,
    Termination,
    solve_least_squares,
)
from camgeo.optim.schur import (
    make_schur_solver,
    point_covariances,
    schur_complement,
)

__all__ = ["bundle_adjust", "BundleAdjustmentResult", "BundleCovariance"]

# The distortion counts the compiled kernel serves (no tilt: its projective map
# is left to the model's own Jacobians).
_KERNEL_DISTORTIONS = (0, 4, 5, 8, 12)
_KERNEL_PARAMS = 16
_POSES = "cam_from_world"
#: Covariances invert the reduced camera system densely, up to this many columns
#: (1,000 cameras: 6,000 columns, a 288 MB matrix).
COVARIANCE_LIMIT = 6000
_POINTS = "points_world"


@dataclass(frozen=True, repr=False)
class BundleCovariance:
    """Marginal covariances at the solution, from the Schur complement (not a dense inverse).

    Attributes
    ----------
    camera_indices : ndarray of int, shape (k,)
    cameras : ndarray, shape (k, 6, 6)
        Of each chosen camera's pose step ``(v, omega)`` (left update, camera
        frame; translation in the scene's unit, rotation in radians). Zero
        rows and columns for fixed coordinates (the gauge included).
    point_indices : ndarray of int, shape (l,)
    points : ndarray, shape (l, 3, 3)
        Of each chosen world point, in the scene's unit squared.
    residual_variance : float
        The ``sigma^2`` (px^2) the inverse Hessian was scaled by.
    success : bool
    reason : str
    """

    camera_indices: np.ndarray
    cameras: np.ndarray
    point_indices: np.ndarray
    points: np.ndarray
    residual_variance: float
    success: bool
    reason: str

    def __repr__(self) -> str:
        return (
            f"BundleCovariance(success={self.success}, {len(self.camera_indices)} cameras, "
            f"{len(self.point_indices)} points, residual_variance={self.residual_variance:.3g}, "
            f"reason={self.reason!r})"
        )


@dataclass(frozen=True, repr=False)
class BundleAdjustmentResult:
    """The outcome of :func:`bundle_adjust`.

    Attributes
    ----------
    cameras : list of Camera
        One per image, optimized (cameras left out keep their start).
    points_world : ndarray, shape (P, 3)
        Optimized points (points left out keep their start).
    success : bool
        True when the solver converged; False when it stopped on the
        iteration limit or failed (``reason`` says which).
    termination : Termination
    reason : str
    initial_cost, final_cost : float
        ``0.5 * sum rho(|r|^2)`` over the observations used, in px^2;
        ``final_cost <= initial_cost`` always.
    initial_rms_px, final_rms_px : float
        ``sqrt(mean |r|^2)`` over the observations used (no loss), in pixels.
    residuals : ndarray, shape (M, 2)
        ``pixel - observed`` of every observation at the result (also those
        left out), in pixels; NaN where the point cannot be projected (behind
        its camera).
    used : ndarray of bool, shape (M,)
        The observations in the optimization.
    masked_observations : ndarray of int
        Observations left out because their point was behind the camera (or
        outside the model's valid region) at the start.
    excluded_points : ndarray of int
        Points left out: seen by fewer than two used observations (free
        points), or by none.
    excluded_cameras : ndarray of int
        Cameras left out: no used observation.
    num_iterations : int
    gauge : str
        What was fixed to remove the gauge freedom.
    covariance : BundleCovariance or None
    seconds : float
        Wall time of the solve.
    history : tuple of IterationRecord
        Each iteration's cost, damping and step.
    solver_result : LeastSquaresResult
        The optimizer's own result, over the cameras and points used (in
        their compressed order; its ``covariance`` is the dense one).
    """

    cameras: list
    points_world: np.ndarray
    success: bool
    termination: Termination
    reason: str
    initial_cost: float
    final_cost: float
    initial_rms_px: float
    final_rms_px: float
    residuals: np.ndarray
    used: np.ndarray
    masked_observations: np.ndarray
    excluded_points: np.ndarray
    excluded_cameras: np.ndarray
    num_iterations: int
    gauge: str
    covariance: BundleCovariance | None = None
    seconds: float = 0.0
    history: tuple = field(default=(), compare=False)
    solver_result: Any = field(default=None, compare=False)

    def __repr__(self) -> str:
        return (
            f"BundleAdjustmentResult(success={self.success}, reason={self.reason!r}, "
            f"cost {self.initial_cost:.6g} -> {self.final_cost:.6g}, "
            f"rms {self.initial_rms_px:.4g} -> {self.final_rms_px:.4g} px, "
            f"{self.num_iterations} iterations, {len(self.cameras)} cameras, "
            f"{len(self.points_world)} points, {int(self.used.sum())} of {len(self.used)} "
            "observations used)"
        )


# Model structures and intrinsics -----------------------------------------------------


def _structure_key(model) -> tuple:
    return (type(model), model.param_names)


def _kernel_ready(model) -> bool:
    return (
        isinstance(model, PinholeModel)
        and not model.has_skew
        and model.num_distortion in _KERNEL_DISTORTIONS
    )


def _index_set(name: str, value: Any, count: int) -> np.ndarray:
    """A boolean mask (count,) from None, a mask or indices."""
    mask = np.zeros(count, bool)
    if value is None:
        return mask
    array = np.asarray(value)
    if array.dtype == bool:
        if array.shape != (count,):
            raise ValueError(f"{name} must have shape ({count},) as a mask; got {array.shape}")
        return array.copy()
    if array.size == 0:
        return mask
    if array.dtype.kind not in "iu" or array.ndim > 1:
        raise TypeError(f"{name} must be a boolean mask or integer indices; got {array.dtype}")
    array = array.reshape(-1)
    if array.min() < 0 or array.max() >= count:
        bad = array.min() if array.min() < 0 else array.max()
        raise ValueError(f"{name} must hold indices in [0, {count}); got {bad}")
    mask[array] = True
    return mask


def _intrinsics_groups(spec: Any, models: list, num: int) -> np.ndarray:
    if spec is None:
        # Cameras whose models are identical (structure and values) share intrinsics.
        keys: dict = {}
        groups = np.empty(num, np.int64)
        for i, model in enumerate(models):
            groups[i] = keys.setdefault(model.identity_key(), len(keys))
        return groups
    if isinstance(spec, str):
        check_choice("intrinsics_groups", spec, ("shared", "per_camera"))
        return np.zeros(num, np.int64) if spec == "shared" else np.arange(num)
    array = np.asarray(spec)
    if array.shape != (num,) or array.dtype.kind not in "iu":
        raise ValueError(
            f"intrinsics_groups must be 'shared', 'per_camera' or integer group ids of shape "
            f"({num},); got {array!r}"
        )
    _, groups = np.unique(array, return_inverse=True)
    return groups.astype(np.int64)


class _Structure:
    """The cameras of one model structure and their refined intrinsics."""

    def __init__(self, template, cameras: np.ndarray, params: np.ndarray, refine, groups):
        self.template = template
        self.cameras = cameras  # indices (into the used cameras) of this structure
        self.params = params  # (len(cameras), P) start values
        names = template.param_names
        self.kernel = _kernel_ready(template)
        columns = []
        for name in refine:
            if name == "f":
                columns.append(-1)
            elif name in names:
                columns.append(names.index(name))
            else:
                raise ValueError(
                    f"refine_intrinsics must name parameters of {type(template).__name__} "
                    f"({', '.join(names)}) or 'f'; got {name!r}"
                )
        self.columns = np.asarray(columns, np.int64)
        # Intrinsics groups of this structure, numbered 0..G-1.
        unique, local = np.unique(groups, return_inverse=True)
        self.group_of = local.astype(np.int64)  # per camera of the structure
        self.num_groups = len(unique)
        self.values = None
        if len(columns):
            values = np.empty((self.num_groups, len(columns)))
            for g in range(self.num_groups):
                members = np.flatnonzero(self.group_of == g)
                picked = self._refined(params[members])
                if not np.all(picked == picked[:1]):
                    raise ValueError(
                        "cameras of one intrinsics group must start with the same refined "
                        f"intrinsics {tuple(refine)}; cameras {members.tolist()} differ"
                    )
                values[g] = picked[0]
            self.values = values

    def _refined(self, params: np.ndarray) -> np.ndarray:
        return np.stack([params[:, 0] if c == -1 else params[:, c] for c in self.columns], -1)

    def camera_params(self, values: np.ndarray | None) -> np.ndarray:
        """(len(cameras), P): the start values with the refined ones from ``values`` (G, K)."""
        params = self.params.copy()
        if values is not None and len(self.columns):
            per_camera = values[self.group_of]
            for c, column in enumerate(self.columns):
                if column == -1:
                    params[:, 0] = params[:, 1] = per_camera[:, c]
                else:
                    params[:, column] = per_camera[:, c]
        return params


# Residuals --------------------------------------------------------------------------


def _generic_reprojection(template, params, rotations, translations, points, cam, pt, pixels):
    """Residuals and Jacobians (pose, point, params (M, 2, P)) through the model itself.

    One unbatched model per camera (a model computes its valid region once,
    from its parameters), its observations in one call.
    """
    r = rotations[cam]
    p_cam = np.einsum("mij,mj->mi", r, points[pt]) + translations[cam]
    m, num_params = len(cam), params.shape[1]
    projected = np.empty((m, 2))
    valid = np.empty(m, bool)
    d_pixel = np.empty((m, 2, 3))
    d_params = np.empty((m, 2, num_params))
    order = np.argsort(cam, kind="stable")
    bounds = np.flatnonzero(np.diff(cam[order])) + 1
    for rows in np.split(order, bounds):
        if not len(rows):
            continue
        model = template.with_params(params[cam[rows[0]]])
        out = model.project_with_jacobians(p_cam[rows], check_finite=False)
        projected[rows], valid[rows], d_pixel[rows], d_params[rows] = out
    residuals = projected - pixels
    d_pose = np.concatenate([d_pixel, -d_pixel @ so3.hat(p_cam)], axis=-1)
    d_point = d_pixel @ r
    return residuals, d_pose, d_point, d_params, valid


def _kernel_params(params: np.ndarray) -> np.ndarray:
    """Per-camera parameters in the kernel's layout (N, 16); only kernel-ready rows are read."""
    out = np.zeros((len(params), _KERNEL_PARAMS))
    width = min(params.shape[1], _KERNEL_PARAMS)
    out[:, :width] = params[:, :width]
    return out


class _Residuals:
    """One model structure's residual function over its observations."""

    def __init__(self, structure: _Structure, cam, pt, pixels, num_cameras):
        self.s = structure
        # Observations index the used cameras; the structure's rows by camera.
        row_of_camera = np.full(num_cameras, -1, np.int64)
        row_of_camera[structure.cameras] = np.arange(len(structure.cameras))
        self.cam = cam
        self.row = row_of_camera[cam]
        self.pt = pt
        self.pixels = np.ascontiguousarray(pixels)
        self.num_cameras = num_cameras
        self.group = structure.group_of[self.row]

    def params_of_all(self, values) -> np.ndarray:
        """(num_cameras, P) per used camera (rows of other structures are zeros)."""
        params = np.zeros((self.num_cameras, self.s.params.shape[1]))
        params[self.s.cameras] = self.s.camera_params(values)
        return params

    def __call__(self, poses: Pose, points: np.ndarray, values=None):
        params = self.params_of_all(values)
        rotations = np.ascontiguousarray(poses.rotation)
        translations = np.ascontiguousarray(poses.translation)
        m = len(self.cam)
        k = len(self.s.columns)
        if self.s.kernel:
            residuals = np.empty((m, 2))
            d_pose = np.empty((m, 2, 6))
            d_point = np.empty((m, 2, 3))
            d_intrinsics = np.empty((m, 2, k))
            _compiled.core("reconstruction").pinhole_reprojection(
                np.ascontiguousarray(points, dtype=np.float64),
                rotations,
                translations,
                _kernel_params(params),
                self.pt,
                self.cam,
                self.pixels,
                self.s.columns,
                residuals,
                d_pose,
                d_point,
                d_intrinsics,
            )
        else:
            residuals, d_pose, d_point, d_params, _ = _generic_reprojection(
                self.s.template, params, rotations, translations, points, self.cam, self.pt,
                self.pixels,
            )  # fmt: skip
            columns = [
                d_params[..., 0] + d_params[..., 1] if c == -1 else d_params[..., c]
                for c in self.s.columns
            ]
            d_intrinsics = np.stack(columns, -1) if columns else np.zeros((m, 2, 0))
        jacobians = [d_pose, d_point]
        if k:
            jacobians.append(d_intrinsics)
        return residuals, jacobians


def _project_all(structures, models_params, rotations, translations, points, cam, pt, pixels):
    """Residuals (M, 2) and validity (M,) of observations through each camera's model.

    For the compiled pinhole family a point is valid in front of the camera
    (its polynomial lens is evaluated wherever, as in Ceres and COLMAP);
    other models use their own valid region. Invalid residuals are NaN.
    """
    residuals = np.full((len(cam), 2), np.nan)
    valid = np.zeros(len(cam), bool)
    for template, cameras in structures:
        rows = np.flatnonzero(np.isin(cam, cameras))
        if not len(rows):
            continue
        if _kernel_ready(template):
            r = np.empty((len(rows), 2))
            depth = np.empty(len(rows))
            _compiled.core("reconstruction").pinhole_residuals_and_depths(
                np.ascontiguousarray(points, dtype=np.float64),
                np.ascontiguousarray(rotations, dtype=np.float64),
                np.ascontiguousarray(translations, dtype=np.float64),
                _kernel_params(models_params), pt[rows], cam[rows],
                np.ascontiguousarray(pixels[rows], dtype=np.float64), r, depth,
            )  # fmt: skip
            ok = depth > 0
        else:
            r, _, _, _, ok = _generic_reprojection(
                template, models_params, rotations, translations, points, cam[rows], pt[rows],
                pixels[rows],
            )  # fmt: skip
        residuals[rows] = np.where(ok[:, None], r, np.nan)
        valid[rows] = ok
    return residuals, valid


# The public function ----------------------------------------------------------------


def bundle_adjust(  # noqa: C901
    cameras: Any,
    points_world: Any,
    observations: Observations,
    *,
    refine_intrinsics: Sequence[str] = (),
    intrinsics_groups: Any = None,
    fixed_cameras: Any = None,
    fixed_points: Any = None,
    gauge: str = "auto",
    loss: Any = "linear",
    loss_scale: float = 1.0,
    max_iterations: int = 100,
    function_tolerance: float = 1e-8,
    gradient_tolerance: float = 1e-10,
    parameter_tolerance: float = 1e-12,
    linear_solver: Any = "schur",
    progress: Any = False,
    covariance: Any = None,
    residual_variance: float | str = "estimate",
) -> BundleAdjustmentResult:
    """Jointly refine camera poses, 3D points and optionally intrinsics by reprojection error.

    Parameters
    ----------
    cameras : sequence of Camera, or a Camera batched over images
        One per image (``observations.image_idx`` indexes them): each a
        camera model and its extrinsics ``cam_from_world`` (OpenCV axes).
    points_world : array_like, shape (P, 3)
        The start of the world points (``observations.point_idx`` indexes them).
    observations : Observations
        Which point is seen in which image at which pixel (camgeo's pixel convention).
    refine_intrinsics : sequence of str
        Model parameters to refine by name (``"fx"``, ``"cx"``, ``"k1"``, ...,
        as in ``model.param_names``), or ``"f"`` for one focal length with
        ``fx = fy`` (as BAL and COLMAP's SIMPLE_RADIAL; the cameras must start
        with ``fx == fy``). Empty (default): intrinsics fixed.
    intrinsics_groups : None, "shared", "per_camera" or array_like of int, shape (N,)
        Which cameras share refined intrinsics: by default cameras whose
        models are identical (structure and values) share them; ``"shared"``
        one set for all; ``"per_camera"`` one each; or a group id per camera.
        Cameras of a group must start with the same refined values.
    fixed_cameras, fixed_points : array_like of int or bool mask, optional
        Cameras whose poses, and points, that stay as given.
    gauge : {"auto", "none"}
        ``"auto"`` removes the similarity gauge where nothing else does (see
        the module docstring); ``result.gauge`` says what was fixed.
    loss : str or Loss
        Robust loss on the squared reprojection error of each observation
        (``"huber"``, ``"cauchy"``, ... see :mod:`camgeo.optim.losses`).
    loss_scale : float
        Its scale in pixels.
    max_iterations, function_tolerance, gradient_tolerance, parameter_tolerance
        The stopping rules of :func:`camgeo.optim.solve_least_squares`. An
        accepted step that lowers the cost by at most ``function_tolerance``
        (relative) ends the solve; 1e-8 (SciPy's default) because real
        problems can converge linearly for a long time (BAL ladybug-49:
        with 1e-6 the solve stops 3e-6 above the minimum, with 1e-8 within 5e-8).
    linear_solver : str or callable
        ``"schur"`` (default; :mod:`camgeo.optim.schur`, eliminating the
        points) or any solver ``solve_least_squares`` takes.
    progress : bool, "tqdm" or callable
        Show each iteration and its cost (see ``solve_least_squares``).
    covariance : None, True or dict
        Also compute marginal covariances: True for every camera, or
        ``{"cameras": indices, "points": indices}``.
    residual_variance : float or "estimate"
        ``sigma^2`` in px^2 for the covariance; ``"estimate"`` uses
        ``2 * final_cost / (2 M - free parameters)``.

    Returns
    -------
    BundleAdjustmentResult

    Raises
    ------
    ValueError
        If observations name cameras or points that do not exist, a value is
        not finite, lengths mismatch, or an option is invalid (naming it).
    TypeError
        If ``observations`` is not an :class:`~camgeo.observations.Observations`.

    Warns
    -----
    UserWarning
        When observations of points behind their camera at the start are
        masked out, and when points seen fewer than twice or cameras without
        observations are left out (all reported in the result).

    Examples
    --------
    >>> from camgeo.testing.bundle_scenes import make_bundle_scene
    >>> scene = make_bundle_scene(0, num_cameras=5, num_points=100)
    >>> result = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations)
    >>> result.success, result.final_rms_px < 0.6 < result.initial_rms_px
    (True, True)
    """
    if not isinstance(observations, Observations):
        raise TypeError(f"observations must be Observations; got {type(observations).__name__}")
    _, (points_world,), _ = as_float_arrays({"points_world": (points_world, "(P, 3)")}, xp=numpy_xp)
    points_world = np.array(points_world, dtype=np.float64)
    camera_list = as_camera_list("cameras", cameras)
    num_cameras, num_points = len(camera_list), len(points_world)
    point_idx, image_idx, pixels = (
        observations.point_idx,
        observations.image_idx,
        observations.pixels,
    )
    if len(observations) == 0:
        raise ValueError("observations must hold at least one observation; got M=0")
    if image_idx.max() >= num_cameras:
        k = int(np.argmax(image_idx >= num_cameras))
        raise ValueError(
            f"observations.image_idx must be < the number of cameras ({num_cameras}); "
            f"got {image_idx[k]} at position {k}"
        )
    if point_idx.max() >= num_points:
        k = int(np.argmax(point_idx >= num_points))
        raise ValueError(
            f"observations.point_idx must be < the number of points in points_world "
            f"({num_points}); got {point_idx[k]} at position {k}"
        )
    check_observation_counts(observations, num_points=num_points, num_images=num_cameras)
    check_choice("gauge", gauge, ("auto", "none"))
    check_positive("loss_scale", loss_scale)
    refine = tuple(refine_intrinsics)
    if "f" in refine and ("fx" in refine or "fy" in refine):
        raise ValueError(f"refine_intrinsics must not name 'f' with 'fx' or 'fy'; got {refine}")
    if len(set(refine)) != len(refine):
        raise ValueError(f"refine_intrinsics must not repeat a name; got {refine}")
    models = [camera.model for camera in camera_list]
    all_params = []
    rotations = np.empty((num_cameras, 3, 3))
    translations = np.empty((num_cameras, 3))
    for i, camera in enumerate(camera_list):
        params = np.asarray(camera.model.params, dtype=np.float64)
        pose = camera.cam_from_world
        rotations[i] = np.asarray(pose.rotation, dtype=np.float64)
        translations[i] = np.asarray(pose.translation, dtype=np.float64)
        if "f" in refine and params[0] != params[1]:
            raise ValueError(
                f"refine_intrinsics 'f' ties fx = fy, so cameras must start with fx == fy; "
                f"cameras[{i}] has fx={params[0]:g}, fy={params[1]:g}"
            )
        all_params.append(params)
    fixed_camera_mask = _index_set("fixed_cameras", fixed_cameras, num_cameras)
    fixed_point_mask = _index_set("fixed_points", fixed_points, num_points)
    groups = _intrinsics_groups(intrinsics_groups, models, num_cameras)
    structures_by_key: dict = {}
    for i, model in enumerate(models):
        structures_by_key.setdefault(_structure_key(model), []).append(i)
    for g in np.unique(groups):
        keys = {_structure_key(models[i]) for i in np.flatnonzero(groups == g)}
        if len(keys) > 1:
            raise ValueError(
                "intrinsics_groups must group cameras of one model structure; group "
                f"{int(g)} mixes {sorted(k[0].__name__ + str(len(k[1])) for k in keys)}"
            )
    max_p = max(len(p) for p in all_params)
    params_table = np.zeros((num_cameras, max_p))
    for i, params in enumerate(all_params):
        params_table[i, : len(params)] = params
    structures_all = [
        (models[members[0]], np.asarray(members)) for members in structures_by_key.values()
    ]

    # Observations of points behind their camera (or outside the model's valid set).
    start_residuals, valid = _project_all(
        structures_all, params_table, rotations, translations, points_world, image_idx,
        point_idx, pixels,
    )  # fmt: skip
    masked = np.flatnonzero(~valid)
    if len(masked):
        warnings.warn(
            f"{len(masked)} observations of points behind their camera (or outside its "
            "model's valid region) at the start were masked out (result.masked_observations)",
            UserWarning,
            stacklevel=2,
        )
    used = valid.copy()
    counts = np.bincount(point_idx[used], minlength=num_points)
    drop_points = (counts < 2) & ~(fixed_point_mask & (counts >= 1))
    excluded_points = np.flatnonzero(drop_points)
    used &= ~drop_points[point_idx]
    seen_points = np.bincount(point_idx, minlength=num_points) > 0
    if np.any(drop_points & seen_points) or np.any(~seen_points):
        warnings.warn(
            f"{len(excluded_points)} points seen by fewer than two cameras were left out "
            "(result.excluded_points)",
            UserWarning,
            stacklevel=2,
        )
    camera_counts = np.bincount(image_idx[used], minlength=num_cameras)
    excluded_cameras = np.flatnonzero(camera_counts == 0)
    if len(excluded_cameras):
        warnings.warn(
            f"{len(excluded_cameras)} cameras without observations were left out "
            "(result.excluded_cameras)",
            UserWarning,
            stacklevel=2,
        )

    used_rows = np.flatnonzero(used)
    used_cameras = np.flatnonzero(camera_counts > 0)
    used_points = np.flatnonzero(~drop_points)
    if len(used_rows) == 0:
        raise ValueError("observations must leave at least one usable observation; got none")
    camera_map = np.full(num_cameras, -1, np.int64)
    camera_map[used_cameras] = np.arange(len(used_cameras))
    point_map = np.full(num_points, -1, np.int64)
    point_map[used_points] = np.arange(len(used_points))
    cam = camera_map[image_idx[used_rows]]
    pt = point_map[point_idx[used_rows]]
    obs_pixels = pixels[used_rows]

    # Gauge.
    nu = len(used_cameras)
    pose_fixed = np.zeros((nu, 6), bool)
    pose_fixed[fixed_camera_mask[used_cameras]] = True
    point_fixed = fixed_point_mask[used_points]
    n_fixed_cams = int(fixed_camera_mask[used_cameras].sum())
    n_fixed_points = int(point_fixed.sum())
    gauge_text = "none"
    if gauge == "auto":
        first = None
        if n_fixed_cams == 0 and n_fixed_points == 0:
            first = 0
            pose_fixed[0] = True
            gauge_text = f"camera {used_cameras[0]} fixed"
        elif n_fixed_cams == 0 and n_fixed_points < 3:
            # One or two fixed points leave 4 or 1 gauge freedoms: fixing a camera
            # would remove more than the gauge, so leave them to the damping.
            gauge_text = f"none ({n_fixed_points} fixed points leave a gauge freedom)"
        elif n_fixed_cams == 1 and n_fixed_points == 0:
            first = int(np.flatnonzero(fixed_camera_mask[used_cameras])[0])
            gauge_text = "(a camera is fixed)"
        if first is not None:
            free = [c for c in range(nu) if not pose_fixed[c].any()]
            if free:
                second = free[0]
                i0, i1 = used_cameras[first], used_cameras[second]
                centre = -rotations[i0].T @ translations[i0]
                q = rotations[i1] @ centre + translations[i1]
                axis = int(np.argmax(np.abs(q)))
                pose_fixed[second, axis] = True
                gauge_text = (
                    f"camera {i0} fixed, translation step {'xyz'[axis]} of camera {i1} "
                    "fixed (scale)"
                    if n_fixed_cams == 0
                    else f"translation step {'xyz'[axis]} of camera {i1} fixed (scale)"
                )

    poses = Pose(
        rotations[used_cameras],
        translations[used_cameras],
        frames=camera_list[0].cam_from_world.frames,
        assume_valid=True,
    )
    blocks = [
        ParameterBlock(_POSES, poses, fixed=pose_fixed),
        ParameterBlock(_POINTS, points_world[used_points], fixed=point_fixed[:, None]),
    ]
    residual_groups, structures = [], []
    for s, members in enumerate(structures_by_key.values()):
        members = np.asarray(members)
        members = members[camera_map[members] >= 0]
        if not len(members):
            continue
        template = models[members[0]]
        structure = _Structure(
            template,
            camera_map[members],
            np.stack([all_params[i] for i in members]),
            refine if refine else (),
            groups[members],
        )
        rows = np.flatnonzero(np.isin(cam, camera_map[members]))
        if not len(rows):
            continue
        function = _Residuals(structure, cam[rows], pt[rows], obs_pixels[rows], nu)
        names = [_POSES, _POINTS]
        indices = [cam[rows], pt[rows]]
        intrinsics_name = "intrinsics" if len(structures_by_key) == 1 else f"intrinsics_{s}"
        if len(structure.columns):
            blocks.append(ParameterBlock(intrinsics_name, structure.values))
            names.append(intrinsics_name)
            indices.append(function.group)
        residual_groups.append(
            ResidualGroup(
                f"reprojection_{s}",
                function,
                names,
                indices=indices,
                loss=loss,
                loss_scale=None if not isinstance(loss, str) else loss_scale,
            )
        )
        structures.append((structure, intrinsics_name, members, rows))
    problem = Problem(blocks, residual_groups)
    solver = make_schur_solver(_POINTS) if linear_solver == "schur" else linear_solver
    # One BLAS thread for the solve (see SingleThreadedBlas: its threads spin on busy cores).
    with SingleThreadedBlas():
        result = solve_least_squares(
            problem,
            max_iterations=max_iterations,
            function_tolerance=function_tolerance,
            gradient_tolerance=gradient_tolerance,
            parameter_tolerance=parameter_tolerance,
            linear_solver=solver,
            progress=progress,
        )

    # The result in the caller's terms.
    values = result.values
    new_poses = values[_POSES]
    new_rotations = rotations.copy()
    new_translations = translations.copy()
    new_rotations[used_cameras] = np.asarray(new_poses.rotation)
    new_translations[used_cameras] = np.asarray(new_poses.translation)
    new_points = points_world.copy()
    new_points[used_points] = values[_POINTS]
    new_params = [p.copy() for p in all_params]
    for structure, intrinsics_name, members, _ in structures:
        if not len(structure.columns):
            continue
        updated = structure.camera_params(values[intrinsics_name])
        for row, i in enumerate(members):
            new_params[i] = updated[row]
        # Cameras left out that share a group with used ones take its intrinsics too.
        for i in excluded_cameras:
            if _structure_key(models[i]) == _structure_key(structure.template):
                partners = np.flatnonzero(groups[members] == groups[i])
                if len(partners):
                    new_params[i] = _with_refined(all_params[i], structure, updated[partners[0]])
    out_cameras = []
    for i, camera in enumerate(camera_list):
        model = camera.model
        if not np.array_equal(new_params[i], all_params[i]):
            model = model.with_params(new_params[i])
        pose = camera.cam_from_world
        if camera_map[i] >= 0:
            pose = Pose(
                new_rotations[i], new_translations[i], frames=pose.frames, assume_valid=True
            )
        out_cameras.append(Camera(model, pose, camera.image_size))
    final_table = np.zeros_like(params_table)
    for i, params in enumerate(new_params):
        final_table[i, : len(params)] = params
    final_residuals, _ = _project_all(
        structures_all, final_table, new_rotations, new_translations, new_points, image_idx,
        point_idx, pixels,
    )  # fmt: skip
    initial_rms = _rms(start_residuals[used])
    final_rms = _rms(final_residuals[used])
    success = result.success and result.final_cost <= result.initial_cost
    reason = result.reason
    if result.termination is Termination.MAX_ITERATIONS:
        reason = f"{reason}; the cost decreased but the solve did not converge"
    cov = None
    if covariance is not None and covariance is not False:
        cov = _covariance(
            result, covariance, camera_map, point_map, num_cameras, residual_variance,
            2 * len(used_rows),
        )  # fmt: skip
    return BundleAdjustmentResult(
        cameras=out_cameras,
        points_world=new_points,
        success=bool(success),
        termination=result.termination,
        reason=reason,
        initial_cost=float(result.initial_cost),
        final_cost=float(result.final_cost),
        initial_rms_px=initial_rms,
        final_rms_px=final_rms,
        residuals=final_residuals,
        used=used,
        masked_observations=masked,
        excluded_points=excluded_points,
        excluded_cameras=excluded_cameras,
        num_iterations=result.num_iterations,
        gauge=gauge_text,
        covariance=cov,
        seconds=result.seconds,
        history=result.history,
        solver_result=result,
    )


def _with_refined(params: np.ndarray, structure: _Structure, source: np.ndarray) -> np.ndarray:
    out = params.copy()
    for column in structure.columns:
        if column == -1:
            out[0], out[1] = source[0], source[1]
        else:
            out[column] = source[column]
    return out


def _rms(residuals: np.ndarray) -> float:
    if not len(residuals):
        return math.nan
    return float(np.sqrt(np.mean(np.sum(residuals * residuals, axis=1))))


def _covariance(result, spec, camera_map, point_map, num_cameras, residual_variance, num_res):
    if spec is True:
        camera_indices = np.arange(num_cameras)
        point_indices = np.zeros(0, np.int64)
    elif isinstance(spec, dict):
        unknown = set(spec) - {"cameras", "points"}
        if unknown:
            raise ValueError(
                f"covariance must have keys 'cameras', 'points'; got {sorted(unknown)}"
            )
        camera_indices = np.flatnonzero(
            _index_set("covariance['cameras']", spec.get("cameras"), num_cameras)
        )
        point_indices = np.flatnonzero(
            _index_set("covariance['points']", spec.get("points"), len(point_map))
        )
    else:
        raise TypeError(f"covariance must be None, True or a dict; got {type(spec).__name__}")
    compiled, hessian, gradient, cost = result._final
    assembly = compiled.assembly
    equations = assembly.equations(hessian, gradient, 0.0)
    empty_c = np.zeros((len(camera_indices), 6, 6))
    empty_p = np.zeros((len(point_indices), 3, 3))
    rest = assembly.size - (
        assembly.layout[[f.name for f in assembly.layout].index(_POINTS)].size
        if _POINTS in [f.name for f in assembly.layout]
        else 0
    )
    if rest > COVARIANCE_LIMIT:
        return BundleCovariance(
            camera_indices, empty_c, point_indices, empty_p, math.nan, False,
            f"the reduced camera system has {rest} columns, more than COVARIANCE_LIMIT="
            f"{COVARIANCE_LIMIT} that its dense inverse allows",
        )  # fmt: skip
    try:
        s_matrix, _, rest_columns, context = schur_complement(equations, _POINTS)
        s_inverse = np.linalg.inv(s_matrix)
    except (np.linalg.LinAlgError, ValueError) as error:
        return BundleCovariance(
            camera_indices, empty_c, point_indices, empty_p, math.nan, False,
            f"the Gauss-Newton Hessian could not be inverted ({error})",
        )  # fmt: skip
    free = assembly.free
    free_rest = free[rest_columns]
    s_inverse *= free_rest[:, None] & free_rest[None, :]
    dof = num_res - int(free.sum())
    if residual_variance == "estimate":
        sigma2 = 2.0 * cost / dof if dof > 0 else math.nan
    else:
        sigma2 = check_positive("residual_variance", residual_variance)
    position = np.full(assembly.size, -1, np.int64)
    position[rest_columns] = np.arange(len(rest_columns))
    family = {f.name: f for f in assembly.layout}
    cams = np.zeros((len(camera_indices), 6, 6))
    if _POSES in family:
        poses = family[_POSES]
        for n, i in enumerate(camera_indices):
            c = camera_map[i]
            if c < 0:
                continue
            cols = position[poses.offset + 6 * c + np.arange(6)]
            cams[n] = s_inverse[np.ix_(cols, cols)]
    pts = np.zeros((len(point_indices), 3, 3))
    if len(point_indices):
        rows = point_map[point_indices]
        inside = rows >= 0
        pts[inside] = point_covariances(context, s_inverse, rows[inside])
        points_free = free[family[_POINTS].columns].reshape(-1, 3)
        pts *= (
            points_free[np.maximum(rows, 0)][:, :, None]
            & points_free[np.maximum(rows, 0)][:, None, :]
        ) & inside[:, None, None]
    return BundleCovariance(
        camera_indices, sigma2 * cams, point_indices, sigma2 * pts, sigma2, True,
        "marginal covariances from the Schur complement",
    )  # fmt: skip

"""Sparse bundle adjustment: :func:`bundle_adjust` over camera poses, 3D points and intrinsics.

Minimizes the (robustified) reprojection error

    cost = 0.5 * sum over observations m of rho(|pixel_m(cam_from_world_i, X_j, K_g) - u_m|^2)

with ``i = image_idx[m]``, ``j = point_idx[m]`` and ``g`` the intrinsics group of camera
``i``, by :func:`camgeo.optim.solve_least_squares` with the Schur complement on the
cameras, so that an iteration costs time linear in the observations.

See docs/bundle_adjustment.md, "How bundle_adjust works".
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo._blas import SingleThreadedBlas
from camgeo._results import Result
from camgeo._validation import check_positive
from camgeo.camera.camera import Camera
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.optim import Termination, solve_least_squares
from camgeo.optim.schur import make_schur_solver, point_covariances, schur_complement
from camgeo.reconstruction._bundle_problem import (
    POINTS,
    POSES,
    BundleProblem,
    _Structure,
    params_table,
    read_scene,
    resolve,
    select,
    structure_key,
)

# benchmarks/bench_bundle.py reads the kernel's parameter layout from here.
from camgeo.reconstruction._bundle_problem import _kernel_params as _kernel_params
from camgeo.reconstruction.bundle_config import BundleAdjustmentConfig, _index_set, config_from

__all__ = ["bundle_adjust", "BundleAdjustmentConfig", "BundleAdjustmentResult", "BundleCovariance"]

#: Covariances invert the reduced camera system densely, up to this many columns
#: (1,000 cameras: 6,000 columns, a 288 MB matrix).
COVARIANCE_LIMIT = 6000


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
        parts = (
            f"success={self.success}",
            f"{len(self.camera_indices)} cameras",
            f"{len(self.point_indices)} points",
            f"residual_variance={self.residual_variance:.3g}",
            f"reason={self.reason!r}",
        )
        return f"BundleCovariance({', '.join(parts)})"


@dataclass(frozen=True, repr=False)
class BundleAdjustmentResult(Result):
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

    def _repr_fields(self) -> str:
        return (
            f"cost {self.initial_cost:.6g} -> {self.final_cost:.6g}, "
            f"rms {self.initial_rms_px:.4g} -> {self.final_rms_px:.4g} px, "
            f"{self.num_iterations} iterations, {len(self.cameras)} cameras, "
            f"{len(self.points_world)} points, {int(self.used.sum())} of {len(self.used)} "
            "observations used"
        )


# The public function ----------------------------------------------------------------


def bundle_adjust(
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
    config: BundleAdjustmentConfig | None = None,
) -> BundleAdjustmentResult:
    """Jointly refine camera poses, 3D points and optionally intrinsics by reprojection error.

    Parameters
    ----------
    cameras : sequence of Camera, or a Camera batched over images
        One per image (``observations.image_idx``), with ``cam_from_world``.
    points_world : array_like, shape (P, 3)
        The start of the world points (``observations.point_idx``).
    observations : Observations
        Which point is seen in which image at which pixel (camgeo's pixel convention).
    refine_intrinsics : sequence of str
        Model parameters to refine by name (``model.param_names``), or ``"f"``
        for one focal length ``fx = fy``. Empty (default): intrinsics fixed.
    intrinsics_groups : None, "shared", "per_camera" or array_like of int, shape (N,)
        Which cameras share refined intrinsics; by default those whose models
        are identical. A group's cameras must start with the same values.
    fixed_cameras, fixed_points : array_like of int or bool mask, optional
        Cameras whose poses, and points, that stay as given.
    gauge : {"auto", "none"}
        ``"auto"`` removes the similarity gauge where nothing else does.
    loss : str or Loss
        Robust loss on each squared reprojection error (:mod:`camgeo.optim.losses`).
    loss_scale : float
        Its scale in pixels.
    max_iterations, function_tolerance, gradient_tolerance, parameter_tolerance
        The stopping rules of :func:`camgeo.optim.solve_least_squares`
        (``function_tolerance`` 1e-8, SciPy's default; see the docs).
    linear_solver : str or callable
        ``"schur"`` (default, eliminating the points) or any other solver.
    progress : bool, "tqdm" or callable
        Show each iteration and its cost (see ``solve_least_squares``).
    covariance : None, True or dict
        Marginal covariances: True for every camera, or ``{"cameras": ..., "points": ...}``.
    residual_variance : float or "estimate"
        ``sigma^2`` in px^2 for the covariance, or estimated from the final cost.
    config : BundleAdjustmentConfig, optional
        What is refined, fixed and shared, built up beforehand; the keywords
        it holds must then keep their defaults.

    Returns
    -------
    BundleAdjustmentResult

    Raises
    ------
    ValueError
        If observations name missing cameras or points, a value is not finite,
        lengths mismatch, an option is invalid, or ``config`` meets its keywords.
    TypeError
        If ``observations`` is not an :class:`~camgeo.observations.Observations`,
        or ``config`` is not a :class:`BundleAdjustmentConfig`.

    Warns
    -----
    UserWarning
        When observations behind their camera, points seen once or cameras
        without observations are left out (reported in the result).

    Examples
    --------
    >>> from camgeo.testing.bundle_scenes import make_bundle_scene
    >>> scene = make_bundle_scene(0, num_cameras=5, num_points=100)
    >>> result = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations)
    >>> result.success, result.final_rms_px < 0.6 < result.initial_rms_px
    (True, True)

    See docs/bundle_adjustment.md, "bundle_adjust".
    """
    scene = read_scene(cameras, points_world, observations)
    config = config_from(
        config,
        refine_intrinsics=refine_intrinsics,
        intrinsics_groups=intrinsics_groups,
        fixed_cameras=fixed_cameras,
        fixed_points=fixed_points,
        gauge=gauge,
    )
    check_positive("loss_scale", loss_scale)
    variables = resolve(config, scene)
    selection = select(scene, variables)
    for message in selection.warnings:
        warnings.warn(message, UserWarning, stacklevel=2)
    problem = BundleProblem(scene, variables, selection, loss=loss, loss_scale=loss_scale)
    solver = make_schur_solver(POINTS) if linear_solver == "schur" else linear_solver
    # One BLAS thread for the solve (see SingleThreadedBlas: its threads spin on busy cores).
    with SingleThreadedBlas():
        result = solve_least_squares(
            problem.problem,
            max_iterations=max_iterations,
            function_tolerance=function_tolerance,
            gradient_tolerance=gradient_tolerance,
            parameter_tolerance=parameter_tolerance,
            linear_solver=solver,
            progress=progress,
        )
    return _result(problem, result, covariance, residual_variance)


# The result in the caller's terms -----------------------------------------------------


def _result(problem: BundleProblem, result, covariance, residual_variance):
    """The :class:`BundleAdjustmentResult` of the solver's ``result``, in the input indexing."""
    scene, selection = problem.scene, problem.selection
    rotations, translations, points, params = _refined(problem, result.values)
    final_residuals, _ = scene.project(params_table(params), rotations, translations, points)
    success = result.success and result.final_cost <= result.initial_cost
    reason = result.reason
    if result.termination is Termination.MAX_ITERATIONS:
        reason = f"{reason}; the cost decreased but the solve did not converge"
    cov = None
    if covariance is not None and covariance is not False:
        cov = _covariance(
            result,
            covariance,
            selection,
            scene.num_cameras,
            residual_variance,
            2 * len(selection.used_rows),
        )
    return BundleAdjustmentResult(
        cameras=_cameras(scene, selection, rotations, translations, params),
        points_world=points,
        success=bool(success),
        termination=result.termination,
        reason=reason,
        initial_cost=float(result.initial_cost),
        final_cost=float(result.final_cost),
        initial_rms_px=_rms(selection.start_residuals[selection.used]),
        final_rms_px=_rms(final_residuals[selection.used]),
        residuals=final_residuals,
        used=selection.used,
        masked_observations=selection.masked,
        excluded_points=selection.excluded_points,
        excluded_cameras=selection.excluded_cameras,
        num_iterations=result.num_iterations,
        gauge=problem.gauge,
        covariance=cov,
        seconds=result.seconds,
        history=result.history,
        solver_result=result,
    )


def _refined(problem: BundleProblem, values: dict):
    """Rotations (N, 3, 3), translations (N, 3), points (P, 3) and per-camera parameters
    at the solver's ``values``; cameras and points left out keep their start."""
    scene, selection = problem.scene, problem.selection
    new_poses = values[POSES]
    rotations = scene.rotations.copy()
    translations = scene.translations.copy()
    rotations[selection.used_cameras] = np.asarray(new_poses.rotation)
    translations[selection.used_cameras] = np.asarray(new_poses.translation)
    points = scene.points_world.copy()
    points[selection.used_points] = values[POINTS]
    params = [p.copy() for p in scene.params]
    groups = problem.variables.groups
    for part in problem.structures:
        structure = part.structure
        if not len(structure.columns):
            continue
        updated = structure.camera_params(values[part.intrinsics])
        for row, i in enumerate(part.members):
            params[i] = updated[row]
        # Cameras left out that share a group with used ones take its intrinsics too.
        for i in selection.excluded_cameras:
            if structure_key(scene.models[i]) == structure_key(structure.template):
                partners = np.flatnonzero(groups[part.members] == groups[i])
                if len(partners):
                    params[i] = _with_refined(scene.params[i], structure, updated[partners[0]])
    return rotations, translations, points, params


def _cameras(scene, selection, rotations, translations, params) -> list[Camera]:
    """The output cameras: a new model where its parameters changed, a new pose where used."""
    out = []
    for i, camera in enumerate(scene.cameras):
        model = camera.model
        if not np.array_equal(params[i], scene.params[i]):
            model = model.with_params(params[i])
        pose = camera.cam_from_world
        if selection.camera_map[i] >= 0:
            pose = Pose(rotations[i], translations[i], frames=pose.frames, assume_valid=True)
        out.append(Camera(model, pose, camera.image_size))
    return out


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


# Covariances --------------------------------------------------------------------------


def _covariance_indices(spec, num_cameras: int, num_points: int):
    """The cameras and points (input indices) whose covariances ``spec`` asks for."""
    if spec is True:
        return np.arange(num_cameras), np.zeros(0, np.int64)
    if not isinstance(spec, dict):
        raise TypeError(f"covariance must be None, True or a dict; got {type(spec).__name__}")
    unknown = set(spec) - {"cameras", "points"}
    if unknown:
        raise ValueError(f"covariance must have keys 'cameras', 'points'; got {sorted(unknown)}")
    cameras = _index_set("covariance['cameras']", spec.get("cameras"), num_cameras)
    points = _index_set("covariance['points']", spec.get("points"), num_points)
    return np.flatnonzero(cameras), np.flatnonzero(points)


def _covariance(result, spec, selection, num_cameras, residual_variance, num_res):
    """Marginal covariances of the chosen cameras and points, from the Schur complement."""
    camera_map, point_map = selection.camera_map, selection.point_map
    camera_indices, point_indices = _covariance_indices(spec, num_cameras, len(point_map))
    compiled, hessian, gradient, cost = result._final
    assembly = compiled.assembly
    equations = assembly.equations(hessian, gradient, 0.0)
    family = {f.name: f for f in assembly.layout}

    def failed(reason: str) -> BundleCovariance:
        empty_c = np.zeros((len(camera_indices), 6, 6))
        empty_p = np.zeros((len(point_indices), 3, 3))
        return BundleCovariance(
            camera_indices, empty_c, point_indices, empty_p, math.nan, False, reason
        )

    rest = assembly.size - (family[POINTS].size if POINTS in family else 0)
    if rest > COVARIANCE_LIMIT:
        return failed(
            f"the reduced camera system has {rest} columns, more than COVARIANCE_LIMIT="
            f"{COVARIANCE_LIMIT} that its dense inverse allows"
        )
    try:
        s_matrix, _, rest_columns, context = schur_complement(equations, POINTS)
        s_inverse = np.linalg.inv(s_matrix)
    except (np.linalg.LinAlgError, ValueError) as error:
        return failed(f"the Gauss-Newton Hessian could not be inverted ({error})")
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
    cams = np.zeros((len(camera_indices), 6, 6))
    if POSES in family:
        poses = family[POSES]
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
        points_free = free[family[POINTS].columns].reshape(-1, 3)[np.maximum(rows, 0)]
        pts *= (points_free[:, :, None] & points_free[:, None, :]) & inside[:, None, None]
    return BundleCovariance(
        camera_indices,
        sigma2 * cams,
        point_indices,
        sigma2 * pts,
        sigma2,
        True,
        "marginal covariances from the Schur complement",
    )

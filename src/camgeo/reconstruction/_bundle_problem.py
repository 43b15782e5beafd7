"""The set-up of a bundle adjustment: the scene, what is used, the gauge, the problem.

:func:`~camgeo.reconstruction.bundle.bundle_adjust` runs these in order:
:func:`read_scene` (the caller's cameras, points and observations as arrays),
:func:`resolve` (a :class:`BundleAdjustmentConfig` against that scene),
:func:`select` (which observations, cameras and points the solve can use),
and :class:`BundleProblem` (the parameter blocks, manifolds, gauge and
residual groups of :mod:`camgeo.optim`). The residuals of the pinhole family
come from the compiled kernel, other models' from their own Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camgeo import _compiled
from camgeo._backend import numpy_xp
from camgeo._validation import as_float_arrays
from camgeo.camera.camera import Camera, as_camera_list
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations, check_observation_counts
from camgeo.optim import ParameterBlock, Problem, ResidualGroup
from camgeo.reconstruction.bundle_config import (
    BundleAdjustmentConfig,
    _index_set,
    _intrinsics_groups,
)

# The distortion counts the compiled kernel serves (no tilt: its projective map
# is left to the model's own Jacobians).
_KERNEL_DISTORTIONS = (0, 4, 5, 8, 12)
_KERNEL_PARAMS = 16
POSES = "cam_from_world"
POINTS = "points_world"


# Model structures and intrinsics -----------------------------------------------------


def structure_key(model) -> tuple:
    return (type(model), model.param_names)


def _kernel_ready(model) -> bool:
    return (
        isinstance(model, PinholeModel)
        and not model.has_skew
        and model.num_distortion in _KERNEL_DISTORTIONS
    )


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
                self.s.template,
                params,
                rotations,
                translations,
                points,
                self.cam,
                self.pt,
                self.pixels,
            )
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
                _kernel_params(models_params),
                pt[rows],
                cam[rows],
                np.ascontiguousarray(pixels[rows], dtype=np.float64),
                r,
                depth,
            )
            ok = depth > 0
        else:
            r, _, _, _, ok = _generic_reprojection(
                template,
                models_params,
                rotations,
                translations,
                points,
                cam[rows],
                pt[rows],
                pixels[rows],
            )
        residuals[rows] = np.where(ok[:, None], r, np.nan)
        valid[rows] = ok
    return residuals, valid


# The scene ----------------------------------------------------------------------------


class Scene:
    """The caller's cameras, points and observations, as float64 arrays.

    ``rotations`` (N, 3, 3) and ``translations`` (N, 3) are the cameras'
    ``cam_from_world``, ``params`` each camera's model parameters (P_i,).
    ``structures`` groups the cameras by model structure (type and parameter
    names): ``(template model, camera indices)`` in order of first appearance.
    ``params_table`` (N, max P) holds each camera's parameters, zero-padded.
    """

    def __init__(self, cameras: list[Camera], points_world: np.ndarray, observations):
        self.cameras = cameras
        self.points_world = points_world  # (P, 3)
        self.image_idx = observations.image_idx
        self.point_idx = observations.point_idx
        self.pixels = observations.pixels
        self.models = [camera.model for camera in cameras]
        self.params = [np.asarray(model.params, dtype=np.float64) for model in self.models]
        self.rotations = np.empty((len(cameras), 3, 3))
        self.translations = np.empty((len(cameras), 3))
        for i, camera in enumerate(cameras):
            self.rotations[i] = np.asarray(camera.cam_from_world.rotation, dtype=np.float64)
            self.translations[i] = np.asarray(camera.cam_from_world.translation, dtype=np.float64)
        by_key: dict = {}
        for i, model in enumerate(self.models):
            by_key.setdefault(structure_key(model), []).append(i)
        self.structures = [
            (self.models[members[0]], np.asarray(members)) for members in by_key.values()
        ]
        self.params_table = params_table(self.params)

    @property
    def num_cameras(self) -> int:
        return len(self.cameras)

    @property
    def num_points(self) -> int:
        return len(self.points_world)

    def project(self, params_table, rotations, translations, points):
        """Residuals (M, 2) and validity (M,) of every observation at these values."""
        return _project_all(
            self.structures,
            params_table,
            rotations,
            translations,
            points,
            self.image_idx,
            self.point_idx,
            self.pixels,
        )


def read_scene(cameras, points_world, observations) -> Scene:
    """Check ``bundle_adjust``'s first three arguments and hold them as arrays."""
    if not isinstance(observations, Observations):
        raise TypeError(f"observations must be Observations; got {type(observations).__name__}")
    _, (points_world,), _ = as_float_arrays({"points_world": (points_world, "(P, 3)")}, xp=numpy_xp)
    points_world = np.array(points_world, dtype=np.float64)
    camera_list = as_camera_list("cameras", cameras)
    num_cameras, num_points = len(camera_list), len(points_world)
    point_idx, image_idx = observations.point_idx, observations.image_idx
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
    return Scene(camera_list, points_world, observations)


def params_table(all_params: list[np.ndarray]) -> np.ndarray:
    """(N, max P): each camera's parameters, zero-padded."""
    table = np.zeros((len(all_params), max(len(p) for p in all_params)))
    for i, params in enumerate(all_params):
        table[i, : len(params)] = params
    return table


# The config against the scene ---------------------------------------------------------


@dataclass(frozen=True)
class Variables:
    """A config resolved against a scene: masks and intrinsics group ids."""

    refine: tuple[str, ...]
    gauge: str
    fixed_cameras: np.ndarray  # (N,) bool
    fixed_points: np.ndarray  # (P,) bool
    groups: np.ndarray  # (N,) int, intrinsics group of each camera


def resolve(config: BundleAdjustmentConfig, scene: Scene) -> Variables:
    """Check ``config`` against ``scene`` (indices in range, groups of one structure)."""
    refine = config.refine_intrinsics
    if "f" in refine:
        for i, params in enumerate(scene.params):
            if params[0] != params[1]:
                raise ValueError(
                    f"refine_intrinsics 'f' ties fx = fy, so cameras must start with fx == fy; "
                    f"cameras[{i}] has fx={params[0]:g}, fy={params[1]:g}"
                )
    fixed_cameras = _index_set("fixed_cameras", config.fixed_cameras, scene.num_cameras)
    fixed_points = _index_set("fixed_points", config.fixed_points, scene.num_points)
    groups = _intrinsics_groups(config.intrinsics_groups, scene.models, scene.num_cameras)
    for g in np.unique(groups):
        keys = {structure_key(scene.models[i]) for i in np.flatnonzero(groups == g)}
        if len(keys) > 1:
            raise ValueError(
                "intrinsics_groups must group cameras of one model structure; group "
                f"{int(g)} mixes {sorted(k[0].__name__ + str(len(k[1])) for k in keys)}"
            )
    return Variables(refine, config.gauge, fixed_cameras, fixed_points, groups)


# What the solve uses ------------------------------------------------------------------


@dataclass(frozen=True)
class Selection:
    """The observations, cameras and points the solve uses, and why others are left out.

    ``camera_map`` (N,) and ``point_map`` (P,) give each camera's and point's
    index among the used ones, -1 if left out; ``cam``, ``pt`` and ``pixels``
    are the used observations in those indices.
    """

    start_residuals: np.ndarray  # (M, 2)
    used: np.ndarray  # (M,) bool
    masked: np.ndarray
    excluded_points: np.ndarray
    excluded_cameras: np.ndarray
    used_rows: np.ndarray
    used_cameras: np.ndarray
    used_points: np.ndarray
    camera_map: np.ndarray
    point_map: np.ndarray
    cam: np.ndarray
    pt: np.ndarray
    pixels: np.ndarray
    warnings: tuple[str, ...]


def select(scene: Scene, variables: Variables) -> Selection:
    """Leave out observations behind their camera, then points seen fewer than twice
    (unless fixed and seen), then cameras without observations; ``warnings`` says so."""
    start_residuals, valid = scene.project(
        scene.params_table, scene.rotations, scene.translations, scene.points_world
    )
    point_idx, image_idx = scene.point_idx, scene.image_idx
    messages = []
    masked = np.flatnonzero(~valid)
    if len(masked):
        messages.append(
            f"{len(masked)} observations of points behind their camera (or outside its "
            "model's valid region) at the start were masked out (result.masked_observations)"
        )
    used = valid.copy()
    counts = np.bincount(point_idx[used], minlength=scene.num_points)
    drop_points = (counts < 2) & ~(variables.fixed_points & (counts >= 1))
    excluded_points = np.flatnonzero(drop_points)
    used &= ~drop_points[point_idx]
    seen_points = np.bincount(point_idx, minlength=scene.num_points) > 0
    if np.any(drop_points & seen_points) or np.any(~seen_points):
        messages.append(
            f"{len(excluded_points)} points seen by fewer than two cameras were left out "
            "(result.excluded_points)"
        )
    camera_counts = np.bincount(image_idx[used], minlength=scene.num_cameras)
    excluded_cameras = np.flatnonzero(camera_counts == 0)
    if len(excluded_cameras):
        messages.append(
            f"{len(excluded_cameras)} cameras without observations were left out "
            "(result.excluded_cameras)"
        )
    used_rows = np.flatnonzero(used)
    used_cameras = np.flatnonzero(camera_counts > 0)
    used_points = np.flatnonzero(~drop_points)
    camera_map = np.full(scene.num_cameras, -1, np.int64)
    camera_map[used_cameras] = np.arange(len(used_cameras))
    point_map = np.full(scene.num_points, -1, np.int64)
    point_map[used_points] = np.arange(len(used_points))
    return Selection(
        start_residuals=start_residuals,
        used=used,
        masked=masked,
        excluded_points=excluded_points,
        excluded_cameras=excluded_cameras,
        used_rows=used_rows,
        used_cameras=used_cameras,
        used_points=used_points,
        camera_map=camera_map,
        point_map=point_map,
        cam=camera_map[image_idx[used_rows]],
        pt=point_map[point_idx[used_rows]],
        pixels=scene.pixels[used_rows],
        warnings=tuple(messages),
    )


# The gauge ----------------------------------------------------------------------------


def fix_gauge(scene: Scene, variables: Variables, selection: Selection):
    """The fixed pose coordinates (nu, 6) of the used cameras, and what fixes the gauge.

    See the module docstring of :mod:`camgeo.reconstruction.bundle`.
    """
    used_cameras = selection.used_cameras
    nu = len(used_cameras)
    fixed_cameras = variables.fixed_cameras[used_cameras]
    pose_fixed = np.zeros((nu, 6), bool)
    pose_fixed[fixed_cameras] = True
    n_fixed_cams = int(fixed_cameras.sum())
    n_fixed_points = int(variables.fixed_points[selection.used_points].sum())
    if variables.gauge != "auto":
        return pose_fixed, "none"
    first, text = None, "none"
    if n_fixed_cams == 0 and n_fixed_points == 0:
        first = 0
        pose_fixed[0] = True
        text = f"camera {used_cameras[0]} fixed"
    elif n_fixed_cams == 0 and n_fixed_points < 3:
        # One or two fixed points leave 4 or 1 gauge freedoms: fixing a camera
        # would remove more than the gauge, so leave them to the damping.
        text = f"none ({n_fixed_points} fixed points leave a gauge freedom)"
    elif n_fixed_cams == 1 and n_fixed_points == 0:
        first = int(np.flatnonzero(fixed_cameras)[0])
        text = "(a camera is fixed)"
    if first is None:
        return pose_fixed, text
    free = [c for c in range(nu) if not pose_fixed[c].any()]
    if free:
        # The scale: the second camera's translation step along the first camera's centre.
        second = free[0]
        i0, i1 = used_cameras[first], used_cameras[second]
        centre = -scene.rotations[i0].T @ scene.translations[i0]
        q = scene.rotations[i1] @ centre + scene.translations[i1]
        axis = int(np.argmax(np.abs(q)))
        pose_fixed[second, axis] = True
        text = f"translation step {'xyz'[axis]} of camera {i1} fixed (scale)"
        if n_fixed_cams == 0:
            text = f"camera {i0} fixed, {text}"
    return pose_fixed, text


# The problem --------------------------------------------------------------------------


@dataclass(frozen=True)
class StructureBlock:
    """One model structure's part of the problem: its intrinsics and observations.

    ``members`` are the (input) indices of its used cameras, ``rows`` its
    observations among the used ones; ``intrinsics`` names its parameter
    block (present when ``structure.columns`` is not empty).
    """

    structure: _Structure
    intrinsics: str
    members: np.ndarray
    rows: np.ndarray


class BundleProblem:
    """The least-squares problem of a bundle adjustment, over the used cameras and points.

    Parameter blocks: the poses (one ``SE3Manifold`` family, gauge coordinates
    fixed), the points (Euclidean) and, per model structure with refined
    intrinsics, its groups' intrinsics; one residual group per structure.

    Raises
    ------
    ValueError
        If no observation is left to use.
    """

    def __init__(self, scene, variables, selection, *, loss, loss_scale) -> None:
        if len(selection.used_rows) == 0:
            raise ValueError("observations must leave at least one usable observation; got none")
        self.scene, self.variables, self.selection = scene, variables, selection
        pose_fixed, self.gauge = fix_gauge(scene, variables, selection)
        poses = Pose(
            scene.rotations[selection.used_cameras],
            scene.translations[selection.used_cameras],
            frames=scene.cameras[0].cam_from_world.frames,
            assume_valid=True,
        )
        point_fixed = variables.fixed_points[selection.used_points]
        blocks = [
            ParameterBlock(POSES, poses, fixed=pose_fixed),
            ParameterBlock(
                POINTS, scene.points_world[selection.used_points], fixed=point_fixed[:, None]
            ),
        ]
        residual_groups, self.structures = [], []
        for s, (template, members) in enumerate(scene.structures):
            part = self._structure_block(s, template, members)
            if part is None:
                continue
            function = _Residuals(
                part.structure,
                selection.cam[part.rows],
                selection.pt[part.rows],
                selection.pixels[part.rows],
                len(selection.used_cameras),
            )
            names = [POSES, POINTS]
            indices = [selection.cam[part.rows], selection.pt[part.rows]]
            if len(part.structure.columns):
                blocks.append(ParameterBlock(part.intrinsics, part.structure.values))
                names.append(part.intrinsics)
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
            self.structures.append(part)
        self.problem = Problem(blocks, residual_groups)

    def _structure_block(self, s: int, template, members: np.ndarray) -> StructureBlock | None:
        """Structure ``s``'s used cameras and observations; None if it has none."""
        camera_map, cam = self.selection.camera_map, self.selection.cam
        members = members[camera_map[members] >= 0]
        if not len(members):
            return None
        structure = _Structure(
            self.scene.models[members[0]],
            camera_map[members],
            np.stack([self.scene.params[i] for i in members]),
            self.variables.refine if self.variables.refine else (),
            self.variables.groups[members],
        )
        rows = np.flatnonzero(np.isin(cam, camera_map[members]))
        if not len(rows):
            return None
        several = len(self.scene.structures) > 1
        return StructureBlock(
            structure, f"intrinsics_{s}" if several else "intrinsics", members, rows
        )

"""Nonlinear refinement of triangulated points: reprojection error in pixels, per point.

Each point is refined on its own (its cameras are fixed), so the problem
splits into P independent 3-parameter least squares,
``min_X sum_k |project_k(R_k X + t_k) - pixel_k|^2``, solved together:
Levenberg-Marquardt with one damping per point, the residuals and Jacobians
of every point at once through each camera's
``model.project_with_jacobians`` (one call per distinct camera model and iteration,
never a loop over points), then the 3 x 3 normal equations accumulated, solved and
the steps accepted or refused per point in compiled passes (``cpp/triangulation/``).
"""

from __future__ import annotations

import numpy as np

from camgeo import _backend, _compiled

__all__ = [
    "Views",
    "contiguous",
    "evaluate_points",
    "model_groups",
    "normal_equations",
    "refine_points",
]

_LAMBDA_START = 1e-3
_LAMBDA_MAX = 1e10
# A point stops when its step is below this, relative to its distance from the origin.
_STEP_TOL = 1e-9
# ... or when its cost decrease, or the decrease its step predicts, is below this fraction.
_COST_TOL = 1e-12


class Views:
    """The observations of a call grouped by image, with each camera's pose as NumPy."""

    def __init__(self, cameras, rotations, translations, point_idx, image_idx, pixels, by_image):
        self.cameras = cameras
        self.rotations = rotations
        self.translations = translations
        self.point_idx = point_idx
        self.image_idx = image_idx
        self.pixels = pixels
        self.by_image = by_image  # per image, the positions of its usable observations
        self.groups = model_groups(cameras, by_image)


def model_groups(cameras, by_image) -> list:
    """``[(model, positions)]``: the observations ``by_image`` of the images that share one
    camera model (type and parameters), so that each model projects once per pass."""
    groups: dict = {}
    for i, obs in enumerate(by_image):
        if obs.size == 0:
            continue
        model = cameras[i].model
        groups.setdefault(model.identity_key(), (model, []))[1].append(obs)
    return [(model, np.sort(np.concatenate(parts))) for model, parts in groups.values()]


def evaluate_points(views: Views, points: np.ndarray, selected: np.ndarray, *, jacobians: bool):
    """Residuals of the usable observations of the ``selected`` points (P,) bool.

    Returns arrays over all M observations, meaningful where ``evaluated``:
    ``(evaluated (M,), residuals (M, 2), valid (M,), d_cam (M, 2, 3) or None,
    points_cam (M, 3))``: projected minus measured pixels, the projection's
    mask, the derivative of each pixel with respect to its camera-frame
    point, the point in the camera frame.
    """
    kernels = _compiled.core("triangulation")
    size = len(views.point_idx)
    evaluated = np.zeros(size, dtype=bool)
    residuals = np.empty((size, 2))
    valid = np.zeros(size, dtype=bool)
    d_cam = np.empty((size, 2, 3)) if jacobians else None
    points_cam = np.empty((size, 3))
    everything = bool(selected.all())
    for model, obs in views.groups:
        if not everything:
            obs = obs[selected[views.point_idx[obs]]]
        if obs.size == 0:
            continue
        at = contiguous(obs)
        cam = kernels.to_cameras(
            points, views.point_idx, views.image_idx, obs, views.rotations, views.translations
        )
        if jacobians:
            pixels, ok, d_points, _ = model.project_with_jacobians(cam, check_finite=False)
            d_cam[at] = _backend.to_numpy(d_points)
        else:
            pixels, ok = model.project(cam, check_finite=False)
        residuals[at] = _backend.to_numpy(pixels) - views.pixels[at]
        valid[at] = _backend.to_numpy(ok)
        points_cam[at] = cam
        evaluated[at] = True
    return evaluated, residuals, valid, d_cam, points_cam


def normal_equations(views: Views, evaluated, residuals, valid, d_cam, num_points):
    """Per point: ``J^T J`` (P, 3, 3), ``J^T r`` (P, 3) and the cost ``sum |r|^2`` (P,)
    over the ``evaluated`` observations (inf for a point with an observation its camera
    cannot project)."""
    kernels = _compiled.core("triangulation")
    return kernels.normal_equations(
        views.point_idx,
        evaluated,
        views.image_idx,
        residuals,
        valid,
        d_cam,
        views.rotations,
        num_points,
    )


def contiguous(obs: np.ndarray):
    """``obs`` (increasing positions) as a slice where it is a run, for cheap indexing."""
    if obs.size and obs[-1] - obs[0] + 1 == obs.size:
        return slice(int(obs[0]), int(obs[-1]) + 1)
    return obs


def refine_points(views: Views, points: np.ndarray, active: np.ndarray, max_iterations: int):
    """Levenberg-Marquardt on each ``active`` point; returns ``(points, iterations)``.

    A step is taken only where it lowers the point's cost, so no point ends
    worse than it started; a point stops when its step falls below 1e-9 of
    its distance from the origin, its cost decrease (or the decrease its step
    predicts) below 1e-12 of its cost, or its damping grows past 1e10.
    """
    # A private loop, not camgeo.optim, for speed: P independent 3 x 3 problems step together in
    # compiled passes; tests/triangulation/test_multi_view.py holds it to camgeo.optim.
    kernels = _compiled.core("triangulation")
    num_points = len(points)
    points = points.copy()
    active = active.copy()
    evaluation = evaluate_points(views, points, active, jacobians=True)
    hessian, gradient, cost = normal_equations(views, *evaluation[:4], num_points)
    active &= np.isfinite(cost)
    damping = np.full(num_points, _LAMBDA_START)
    iterations = 0
    while iterations < max_iterations and active.any():
        iterations += 1
        idx = np.flatnonzero(active)
        step, predicted = kernels.damped_steps(hessian, gradient, damping, idx)
        trial = points.copy()
        trial[idx] += step
        evaluation = evaluate_points(views, trial, active, jacobians=True)
        new_h, new_g, new_cost = normal_equations(views, *evaluation[:4], num_points)
        kernels.accept_steps(
            idx,
            step,
            predicted,
            points,
            hessian,
            gradient,
            cost,
            new_h,
            new_g,
            new_cost,
            damping,
            active,
            _STEP_TOL,
            _COST_TOL,
            _LAMBDA_MAX,
        )
    return points, iterations

"""EPnP: the camera pose from n >= 4 rays and world points, planar or not, in O(n).

Solves ``lambda_i * y_i = R @ x_i + t`` for ``(R, t)`` (returned as ``cam_from_world``),
in least squares for n > 4 and noisy data, with ``y_i`` rays in the camera frame.

Method: V. Lepetit, F. Moreno-Noguer and P. Fua, "EPnP: An Accurate O(n) Solution to
the PnP Problem", IJCV 81(2), 2009, on rays (any camera model), with Gauss-Newton on
the betas.

Preconditions: n >= 4, the world points neither coincident nor collinear (else
``success=False``); planar targets are detected and use three control points.

See docs/solvers.md, "EPnP".
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np

from camgeo.pose.solvers._common import (
    PnPResult,
    candidate_result,
    check_points_and_shape,
    shared_parameters,
    tangent_bases,
)

__all__ = ["epnp"]

_GAUSS_NEWTON_STEPS = 10


@shared_parameters
def epnp(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """The camera pose from n >= 4 rays and the world points they observe (EPnP).

    {parameters_rays_cam}
    points_world : array_like, shape (N, 3)
        The world points the rays observe, N >= 4; planar or not.
    {check_finite}

    Returns
    -------
    PnPResult
        ``cam_from_world`` (frames ``("cam", "world")``) and its RMS angular
        error; ``success=False`` with a ``reason`` for coincident or
        collinear points, or when the best fit puts the points behind the
        camera.

    Raises
    ------
    ValueError
        Wrong shapes, mismatched N, NaN, zero rays, fewer than 4
        correspondences ("epnp needs at least 4 correspondences; got 3").

    Notes
    -----
    The method, its reference and preconditions are in docs/solvers.md, "EPnP".
    On noise-free data with N >= 5 it recovers the pose to rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.testing import make_scene
    >>> scene = make_scene(0, num_points=20, num_cameras=1)
    >>> cam_from_world = scene.cams_from_world[0]
    >>> rays_cam = cam_from_world.apply(scene.points_world)
    >>> result = epnp(rays_cam, scene.points_world)
    >>> result.success, bool(result.cam_from_world.rotation_angle_to(cam_from_world) < 1e-10)
    (True, True)
    """
    rays, points, (centre, axes, spreads), shape = check_points_and_shape(
        "epnp", rays_cam, points_world, minimum=4, check_finite=check_finite
    )
    if shape in ("coincident", "collinear"):
        return PnPResult(None, False, f"the world points are {shape}: the pose is not determined")
    planar = shape == "planar"
    k = 3 if planar else 4
    # Control points c_0 = centre, c_j = centre + spread_j axis_j; barycentric alphas.
    control = np.vstack([centre, centre + spreads[: k - 1, None] * axes[: k - 1]])
    local = (points - centre) @ axes[: k - 1].T / spreads[: k - 1]
    alphas = np.hstack([1.0 - local.sum(axis=1, keepdims=True), local])  # (N, k)

    bases = tangent_bases(rays)  # (N, 2, 3)
    system = (alphas[:, None, :, None] * bases[:, :, None, :]).reshape(2 * len(points), 3 * k)
    # The null space from the SVD of the triangular factor: the accuracy of an SVD of the
    # system itself (the normal equations would square its condition number).
    r_factor = np.linalg.qr(system, mode="r")
    _, _, vt = np.linalg.svd(r_factor)
    kernel = vt[::-1][:k].reshape(k, k, 3)  # kernel[m] is the m-th vector, as k points

    pairs = list(combinations(range(k), 2))
    rho = np.array([np.sum((control[a] - control[b]) ** 2) for a, b in pairs])
    diffs = np.stack([kernel[:, a] - kernel[:, b] for a, b in pairs])  # (P, k vectors, 3)
    gram = np.einsum("pki,pli->pkl", diffs, diffs)  # (P, k, k): S_k . S_l per pair

    # Absolute orientation of every candidate from the control points alone: with
    # p_i = sum_j alpha_ij c_j^cam and x_i = sum_j alpha_ij c_j, the centroids and the
    # cross-covariance of the N point pairs are (mean alpha) C and C_cam^T G C with
    # G = sum_i (alpha_i - mean)(alpha_i - mean)^T, so each costs O(k^2), not O(N).
    mean_alpha = alphas.mean(axis=0)
    centred = alphas - mean_alpha
    weights = centred.T @ centred
    centre_world = mean_alpha @ control
    candidates = []
    for betas in _initial_betas(gram, rho, k):
        betas = _gauss_newton(betas, gram, rho)
        control_cam = np.einsum("m,mji->ji", betas, kernel)
        cross = control_cam.T @ weights @ control
        centre_cam = mean_alpha @ control_cam
        for sign in (1.0, -1.0):
            rotation = _nearest_rotation(sign * cross)
            candidates.append((rotation, sign * centre_cam - rotation @ centre_world))
    return candidate_result(rays, points, candidates, "no candidate pose", bases=bases)


def _initial_betas(gram: np.ndarray, rho: np.ndarray, k: int) -> list[np.ndarray]:
    """The paper's closed-form betas for 1, 2 (and, non-planar, 3) kernel vectors, padded to k."""
    out = []
    # N = 1: |beta S_1|^2 = rho in least squares on the distances.
    norms = np.sqrt(np.maximum(gram[:, 0, 0], 0.0))
    beta1 = float(np.sum(norms * np.sqrt(rho)) / max(np.sum(norms * norms), 1e-300))
    out.append(np.array([beta1] + [0.0] * (k - 1)))
    # N = 2, 3: linear in the products beta_a beta_b (a <= b).
    for n in (2, 3) if k == 4 else (2,):
        terms = [(a, b) for a in range(n) for b in range(a, n)]
        design = np.stack([gram[:, a, b] * (1.0 if a == b else 2.0) for a, b in terms], axis=1)
        products, *_ = np.linalg.lstsq(design, rho, rcond=None)
        squares = {a: products[terms.index((a, a))] for a in range(n)}
        beta = np.zeros(k)
        beta[0] = np.sqrt(abs(squares[0]))
        for a in range(1, n):
            cross = products[terms.index((0, a))]
            beta[a] = np.sqrt(abs(squares[a])) * (np.sign(cross) if beta[0] > 0 else 1.0)
        out.append(beta)
    if k == 4:
        # N = 4 with the products beta_1 beta_a only (the original EPnP code's first
        # approximation): beta_1 = sqrt(beta_11), beta_a = beta_1a / beta_1.
        design = np.stack([gram[:, 0, a] * (1.0 if a == 0 else 2.0) for a in range(4)], axis=1)
        products, *_ = np.linalg.lstsq(design, rho, rcond=None)
        beta1 = np.sqrt(abs(products[0]))
        out.append(np.concatenate([[beta1], products[1:] / max(beta1, 1e-300)]))
    return out


def _gauss_newton(betas: np.ndarray, gram: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Refine betas on ``beta^T G_p beta = rho_p`` for every pair p (Lepetit et al., sec. 3.4).

    Gauss-Newton on the normal equations (k <= 4 unknowns, 3 or 6 equations);
    it stops after a step below 1e-10 of the betas (on exact data it converges
    quadratically, so the error after that step is at rounding) or where the
    normal matrix is singular.
    """
    for _ in range(_GAUSS_NEWTON_STEPS):
        jacobian = 2.0 * (gram @ betas)  # (P, k)
        residual = 0.5 * jacobian @ betas - rho
        normal = jacobian.T @ jacobian
        try:
            step = np.linalg.solve(normal, -(jacobian.T @ residual))
        except np.linalg.LinAlgError:
            break
        betas = betas + step
        if np.linalg.norm(step) <= 1e-10 * max(np.linalg.norm(betas), 1e-300):
            break
    return betas


def _nearest_rotation(cross: np.ndarray) -> np.ndarray:
    """The rotation R maximizing trace(R^T cross) (Kabsch): U diag(1, 1, det) V^T."""
    u, _, vt = np.linalg.svd(cross)
    d = 1.0 if np.linalg.det(u @ vt) >= 0 else -1.0
    return (u * np.array([1.0, 1.0, d])) @ vt

"""The non-minimal PnP solvers in NumPy: the oracle the C++ solvers are held to.

EPnP, IPPE (and its square-marker case) and the DLT as camgeo.pose.solvers computed them
before ``cpp/pose/{epnp,ippe,dlt,pnp_common}.cpp`` (the same steps, choices and
tolerances): ``tests/pose/test_pnp_kernels.py`` compares the two on many random problems.
Inputs are checked as the public solvers check them; the results are ``PnPResult``s.
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np

from camgeo.homogeneous import homography_dlt
from camgeo.pose.solvers._common import (
    PnPResult,
    check_correspondences,
    make_pose,
    plane_frame,
    pose_features,
    shape_of,
    tangent_bases,
)
from camgeo.pose.solvers._ippe import check_square

_SAME_RAY = 1e-12
_GAUSS_NEWTON_STEPS = 10
_RANK_TOL = 1.5e-8


def check_points_and_shape(
    solver: str, rays_cam: Any, points_world: Any, *, minimum: int, check_finite: bool
):
    """The input checks of a non-minimal solver, then the principal frame of the world points.

    Returns unit ``rays (N, 3)``, ``points (N, 3)``, ``frame = (centre, axes, spreads)``
    of :func:`plane_frame` and the ``shape`` of :func:`shape_of` ("coincident",
    "collinear", "planar" or "general"); raises as :func:`check_correspondences`.
    """
    rays, points = check_correspondences(
        solver, rays_cam, points_world, minimum=minimum, check_finite=check_finite
    )
    frame = plane_frame(points)
    return rays, points, frame, shape_of(points, frame[2])


def theta(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The row-major entries of ``[R | t]`` for poses (..., 3, 3) and (..., 3): (..., 12)."""
    matrix = np.concatenate([rotation, translation[..., None]], axis=-1)
    return matrix.reshape(rotation.shape[:-2] + (12,))


def candidate_result(
    rays,
    points,
    candidates,
    reason_if_none: str,
    *,
    keep_candidates: bool = False,
    bases: np.ndarray | None = None,
) -> PnPResult:
    """Pick among candidate ``(R, t)`` pairs; fail when the best fit puts the points behind.

    The candidate whose lines fit best (the sine of the angle between each
    ray's line and its point, blind to the side of the camera) is the
    algebraic answer; of candidates that fit equally well (to a relative
    1e-6: a planar target and its mirror image through the camera centre fit
    the same lines), the one with most points in front. When it puts most
    points behind the camera, no pose explains the rays with the points in
    front, and the result says so instead of returning a worse pose that
    happens to face them. With ``keep_candidates``, every candidate with most
    points in front is returned too, ranked by RMS angular error (IPPE's two
    poses). ``bases`` are the rays' :func:`tangent_bases`, when already computed.
    """
    if not candidates:
        return PnPResult(None, False, reason_if_none)
    if float(np.max(np.ptp(rays, axis=0))) <= _SAME_RAY:
        return PnPResult(
            None, False, "every ray has the same direction: the pose is not determined"
        )
    rotations = np.stack([r for r, _ in candidates])
    translations = np.stack([t for _, t in candidates])
    # Coordinates of every point in its ray's frame (b1, b2, ray), for every candidate.
    if bases is None:
        bases = tangent_bases(rays)
    features = pose_features(np.concatenate([bases, rays[:, None, :]], axis=1), points)
    q = (theta(rotations, translations) @ features.reshape(12, -1)).reshape(-1, 3, len(points))
    side2 = q[:, 0] ** 2 + q[:, 1] ** 2
    sine = np.sqrt(side2 / np.maximum(side2 + q[:, 2] ** 2, 1e-300))
    angle = np.arctan2(np.sqrt(side2), q[:, 2])
    line_rms = np.sqrt(np.mean(sine * sine, axis=1))
    angle_rms = np.sqrt(np.mean(angle * angle, axis=1))
    front = np.mean(q[:, 2] > 0, axis=1)
    tied = np.flatnonzero(line_rms <= line_rms.min() * (1.0 + 1e-6) + 1e-15)
    best = int(tied[np.argmax(front[tied])])
    if front[best] <= 0.5:
        behind = round((1.0 - front[best]) * len(points))
        return PnPResult(
            None,
            False,
            f"{behind} of {len(points)} points lie behind the camera under the best-fitting pose",
        )
    if not keep_candidates:
        return PnPResult(
            make_pose(rotations[best], translations[best]), True, "", float(angle_rms[best])
        )
    order = [int(i) for i in np.argsort(angle_rms, kind="stable") if front[i] > 0.5]
    poses = tuple(make_pose(rotations[i], translations[i]) for i in order)
    errors = tuple(float(angle_rms[i]) for i in order)
    return PnPResult(poses[0], True, "", errors[0], poses, errors)


def epnp(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """EPnP (Lepetit et al. 2009) on rays: what camgeo.pose.epnp returns."""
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


def ippe(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """IPPE (Collins and Bartoli 2014): what camgeo.pose.ippe returns."""
    rays, points, (centre, axes, spreads), shape = check_points_and_shape(
        "ippe", rays_cam, points_world, minimum=4, check_finite=check_finite
    )
    if shape != "planar":
        what = "not coplanar (use epnp)" if shape == "general" else shape
        return PnPResult(None, False, f"the world points are {what}: IPPE needs a plane")
    # plane_from_world: p_plane = axes @ (p_world - centre); the plane is z = 0.
    plane_xy = (points - centre) @ axes[:2].T
    virtual, reason = _virtual_camera(rays)
    if reason:
        return PnPResult(None, False, reason)
    rays_v = rays @ virtual.T
    normalized = rays_v[:, :2] / rays_v[:, 2:]
    homography, valid = homography_dlt(plane_xy, normalized, check_finite=False)
    if not bool(valid):
        return PnPResult(None, False, "the plane-to-image homography is degenerate")
    return _finish(rays, points, rays_v, virtual, np.asarray(homography), plane_xy, centre, axes)


def ippe_square(rays_cam: Any, square_length: float, *, check_finite: bool = True) -> PnPResult:
    """IPPE of a square marker: what camgeo.pose.ippe_square returns."""
    rays, points = check_square(rays_cam, square_length, check_finite=check_finite)
    virtual, reason = _virtual_camera(rays)
    if reason:
        return PnPResult(None, False, reason)
    rays_v = rays @ virtual.T
    normalized = rays_v[:, :2] / rays_v[:, 2:]
    homography = _square_homography(normalized, float(square_length))
    if homography is None:
        return PnPResult(
            None, False, "the corners' image is degenerate (three of them on one line)"
        )
    return _finish(rays, points, rays_v, virtual, homography, points[:, :2], np.zeros(3), np.eye(3))


def _virtual_camera(rays: np.ndarray):
    """The rotation ``virtual_from_cam`` whose optical axis is the mean ray, or a reason."""
    mean = rays.mean(axis=0)
    length = np.linalg.norm(mean)
    if length < 1e-9:
        return None, "the rays spread over the whole sphere: no image plane sees them all"
    axis = mean / length
    if np.min(rays @ axis) <= 1e-9:
        return None, "the rays spread over more than a hemisphere: no image plane sees them all"
    return _rotation_to_axis(axis).T, ""


def _rotation_to_axis(direction: np.ndarray) -> np.ndarray:
    """The rotation that takes the optical axis (0, 0, 1) to a unit ``direction``, shortest arc.

    Rodrigues with axis ``e_z x d`` and ``cos = d_z``, written so that it is
    exact at ``d = e_z`` and continuous elsewhere except at ``d = -e_z``
    (which the callers exclude: it is where ``1 + d_z`` vanishes).
    """
    x, y, z = direction
    k = 1.0 / (1.0 + z)
    return np.array(
        [
            [1.0 - k * x * x, -k * x * y, x],
            [-k * x * y, 1.0 - k * y * y, y],
            [-x, -y, z],
        ]
    )


def _finish(rays, points, rays_v, virtual, homography, plane_xy, centre, axes) -> PnPResult:
    """IPPE's two rotations from the homography at the plane origin, their translations, ranked."""
    h = homography / homography[2, 2]
    v = h[:2, 2]
    jac = h[:2, :2] - np.outer(v, h[2, :2])
    rotation_v = _rotation_to_axis(np.append(v, 1.0) / np.sqrt(1.0 + v @ v))
    b_matrix = np.hstack([np.eye(2), -v[:, None]]) @ rotation_v[:, :2]
    a_matrix = np.linalg.solve(b_matrix, jac)
    gamma = np.linalg.svd(a_matrix, compute_uv=False)[0]
    if not gamma > 0:
        return PnPResult(None, False, "the plane-to-image homography is degenerate")
    r22 = a_matrix / gamma
    rest = np.eye(2) - r22.T @ r22
    b = np.array([np.sqrt(max(rest[0, 0], 0.0)), np.sqrt(max(rest[1, 1], 0.0))])
    if rest[0, 1] < 0:
        b[1] = -b[1]
    # Least squares on the rays' lines: t = -(sum P_i)^-1 sum P_i R x_i, P_i = I - y_i y_i^T.
    projector_sum = len(rays_v) * np.eye(3) - rays_v.T @ rays_v
    plane_points = np.hstack([plane_xy, np.zeros((len(plane_xy), 1))])
    candidates = []
    for sign in (1.0, -1.0):
        col1 = np.append(r22[:, 0], sign * b[0])
        col2 = np.append(r22[:, 1], sign * b[1])
        rotation_plane = rotation_v @ np.column_stack([col1, col2, np.cross(col1, col2)])
        rotated = plane_points @ rotation_plane.T
        along = np.sum(rotated * rays_v, axis=1)
        rhs = rotated.sum(axis=0) - rays_v.T @ along
        translation_v = -np.linalg.solve(projector_sum, rhs)
        # cam_from_world = cam_from_virtual @ virtual_from_plane @ plane_from_world.
        rotation = virtual.T @ rotation_plane @ axes
        translation = virtual.T @ translation_v - rotation @ centre
        candidates.append((rotation, translation))
    return candidate_result(rays, points, candidates, "no candidate pose", keep_candidates=True)


def _square_homography(corners_px: np.ndarray, side: float):
    """Closed-form homography from the square of :func:`square_corners` to four image points.

    Heckbert's unit-square-to-quadrilateral map ("Fundamentals of Texture
    Mapping and Image Warping", 1989, sec. 2.2.3) composed with the
    similarity from the marker square to the unit square. None when three
    image points are collinear.
    """
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = corners_px
    sx, sy = x0 - x1 + x2 - x3, y0 - y1 + y2 - y3
    dx1, dx2, dy1, dy2 = x1 - x2, x3 - x2, y1 - y2, y3 - y2
    den = dx1 * dy2 - dx2 * dy1
    scale = max(np.abs(corners_px).max(), 1.0) ** 2
    if abs(den) <= 1e-12 * scale:
        return None
    g = (sx * dy2 - dx2 * sy) / den
    h = (dx1 * sy - sx * dy1) / den
    unit = np.array(
        [
            [x1 - x0 + g * x1, x3 - x0 + h * x3, x0],
            [y1 - y0 + g * y1, y3 - y0 + h * y3, y0],
            [g, h, 1.0],
        ]
    )
    # Marker (x, y) -> unit square (u, v): u = x / s + 1/2, v = -y / s + 1/2.
    to_unit = np.array([[1.0 / side, 0.0, 0.5], [0.0, -1.0 / side, 0.5], [0.0, 0.0, 1.0]])
    homography = unit @ to_unit
    if abs(np.linalg.det(homography)) <= 1e-12 * np.abs(homography).max() ** 3:
        return None
    return homography


def dlt(rays_cam: Any, points_world: Any, *, check_finite: bool = True) -> PnPResult:
    """The linear DLT on rays: what camgeo.pose.dlt returns."""
    rays, points, _, shape = check_points_and_shape(
        "dlt", rays_cam, points_world, minimum=6, check_finite=check_finite
    )
    if shape != "general":
        what = "coplanar (use ippe or epnp)" if shape == "planar" else shape
        return PnPResult(None, False, f"the world points are {what}: the DLT needs depth")
    centre = points.mean(axis=0)
    scale = np.sqrt(3.0) / np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1)))
    homogeneous = np.hstack([(points - centre) * scale, np.ones((len(points), 1))])  # (N, 4)
    bases = tangent_bases(rays)  # (N, 2, 3)
    system = (bases[:, :, :, None] * homogeneous[:, None, None, :]).reshape(2 * len(points), 12)
    r_factor = np.linalg.qr(system, mode="r")
    _, singular, vt = np.linalg.svd(r_factor)
    if singular[-2] <= _RANK_TOL * singular[0]:
        return PnPResult(None, False, "the DLT system is rank deficient: the pose is not unique")
    normalized = vt[-1].reshape(3, 4)
    # Undo the normalization: P = P_n @ [[s I, -s c], [0, 1]].
    projection = np.hstack(
        [normalized[:, :3] * scale, normalized[:, 3:] - scale * normalized[:, :3] @ centre[:, None]]
    )
    if np.linalg.det(projection[:, :3]) < 0:
        projection = -projection
    u, s, vt3 = np.linalg.svd(projection[:, :3])
    rotation = u @ vt3
    translation = projection[:, 3] / np.mean(s)
    return candidate_result(rays, points, [(rotation, translation)], "no pose", bases=bases)

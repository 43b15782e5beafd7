"""Closed-form starting points for calibration: Zhang's method, and a fisheye search.

:func:`initialize_pinhole` follows Z. Zhang, "A flexible new technique for camera
calibration", IEEE TPAMI 22(11), 2000: per-view homographies ``H ~ K [r1 r2 t]``,
``B = K^-T K^-1`` from the orthonormality of ``r1, r2``, the poses, then radial
distortion by linear least squares. :func:`initialize_fisheye` searches the focal length
of the equidistant model. Degenerate views (collinear points, too few views, views that
do not determine the intrinsics) give ``success=False`` with a ``reason``.

See docs/calibration.md, "Closed-form starting points".
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo._validation import check_positive
from camgeo.calibration._views import check_image_size, check_pixels_in_image, check_views
from camgeo.camera.camera import Camera
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.homogeneous import homography_dlt
from camgeo.lie.se3 import Pose

__all__ = ["InitialCalibration", "initialize_pinhole", "initialize_fisheye"]

# The null vector of Zhang's system must be unique: the second smallest
# singular value above this fraction of the largest (exactly degenerate views,
# such as identical or fronto-parallel ones, give ~1e-16; nearly degenerate
# noisy ones usually fail the positive-definiteness of B instead).
_RANK_RTOL = 1e-9
# Fisheye search: half diagonal fields of view (radians) of the focal-length grid.
_FOV_MIN, _FOV_MAX, _FOV_STEPS = math.radians(10.0), math.radians(150.0), 29
# Golden-section steps inside the grid's bracket (two grid steps, 0.19 in log f):
# 20 steps narrow it to 1e-5 relative, ample for a start that is refined after.
_GOLDEN_STEPS = 20


@dataclass(frozen=True, repr=False)
class InitialCalibration:
    """A closed-form calibration: the start that :func:`calibrate_camera` refines.

    Attributes
    ----------
    camera : Camera or None
        The intrinsics (a ``PinholeModel`` with 5 coefficients ``k1 k2 p1 p2 k3``
        of which the radial ones are estimated, or a ``KannalaBrandtModel``)
        and the image size; None where ``success`` is False.
    cams_from_target : Pose or None
        Per-view poses, shape (V,), frames ``("cam", "target")``.
    homographies : ndarray, shape (V, 3, 3)
        ``img_from_target`` of each view (pinhole) or ``rays_from_target`` (fisheye).
    rms_px : float
        Root mean square reprojection error of all corners (pixels); NaN on failure.
    rms_per_view_px : ndarray, shape (V,)
    success : bool
    reason : str
        Why it failed, or ``""``.
    method : str
        What was solved, e.g. ``"zhang (zero skew)"``.
    """

    camera: Camera | None
    cams_from_target: Pose | None
    homographies: np.ndarray
    rms_px: float
    rms_per_view_px: np.ndarray
    success: bool
    reason: str
    method: str
    _details: dict = field(default_factory=dict, compare=False)

    def __repr__(self) -> str:
        if not self.success:
            return f"InitialCalibration(success=False, reason={self.reason!r})"
        return (
            f"InitialCalibration({self.camera.model!r}, {len(self.homographies)} views, "
            f"rms {self.rms_px:.3g} px, method={self.method!r})"
        )


def _failure(reason: str, num_views: int, method: str, homographies=None) -> InitialCalibration:
    if homographies is None:
        homographies = np.full((num_views, 3, 3), np.nan)
    return InitialCalibration(
        None, None, homographies, math.nan, np.full(num_views, np.nan), False, reason, method
    )


# Homographies ---------------------------------------------------------------------------


def _homographies(points: list[np.ndarray], pixels: list[np.ndarray]):
    """``img_from_target`` (V, 3, 3) and validity (V,), one batched DLT per point count."""
    num_views = len(points)
    homographies = np.zeros((num_views, 3, 3))
    valid = np.zeros(num_views, dtype=bool)
    groups: dict[int, list[int]] = defaultdict(list)
    for i, view in enumerate(points):
        groups[len(view)].append(i)
    for indices in groups.values():
        src = np.stack([points[i][:, :2] for i in indices])
        dst = np.stack([pixels[i] for i in indices])
        result, ok = homography_dlt(src, dst, check_finite=False)
        homographies[indices] = result
        valid[indices] = ok
    return homographies, valid


def _collinear_reason(valid: np.ndarray) -> str:
    bad = np.flatnonzero(~valid)
    listed = ", ".join(str(i) for i in bad[:10]) + (", ..." if len(bad) > 10 else "")
    return (
        f"no homography fits view(s) {listed}: their points are collinear or repeated "
        "(a board seen edge-on, or a line of corners)"
    )


# Intrinsics from homographies (Zhang) ----------------------------------------------------


def _zhang_rows(h: np.ndarray) -> np.ndarray:
    """Zhang's two equations per view in b = (B11, B12, B22, B13, B23, B33): (2V, 6)."""

    def v(a, b):
        return np.stack(
            [
                a[:, 0] * b[:, 0],
                a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0],
                a[:, 1] * b[:, 1],
                a[:, 2] * b[:, 0] + a[:, 0] * b[:, 2],
                a[:, 2] * b[:, 1] + a[:, 1] * b[:, 2],
                a[:, 2] * b[:, 2],
            ],
            axis=-1,
        )

    h1, h2 = h[:, :, 0], h[:, :, 1]
    return np.concatenate([v(h1, h2), v(h1, h1) - v(h2, h2)])


def _intrinsics(
    homographies: np.ndarray,
    image_size: tuple[int, int],
    zero_skew: bool,
    aspect_ratio: float | None,
    principal_point: np.ndarray | None,
):
    """K (3, 3) from the homographies, or (None, reason)."""
    width, height = image_size
    scale = 0.5 * (width + height)
    centre = np.array([(width - 1) / 2, (height - 1) / 2])
    # Normalized image coordinates: centred, of unit size; a known principal point
    # is moved to the origin.
    origin = centre if principal_point is None else principal_point
    norm_from_img = np.array(
        [[1 / scale, 0, -origin[0] / scale], [0, 1 / scale, -origin[1] / scale], [0, 0, 1.0]]
    )
    h = norm_from_img @ homographies
    h = h / np.linalg.norm(h, axis=(1, 2), keepdims=True)
    rows = _zhang_rows(h)
    # b = C beta: the unknowns left by the options.
    columns = []
    if aspect_ratio is None:
        columns += [np.eye(6)[0], np.eye(6)[2]]
    else:
        columns.append(np.eye(6)[0] + np.eye(6)[2] / aspect_ratio**2)
    if not zero_skew:
        columns.append(np.eye(6)[1])
    if principal_point is None:
        columns += [np.eye(6)[3], np.eye(6)[4]]
    columns.append(np.eye(6)[5])
    C = np.stack(columns, axis=-1)
    system = rows @ C
    unknowns = C.shape[1]
    needed = math.ceil((unknowns - 1) / 2)
    num_views = len(homographies)
    if num_views < needed:
        return None, (
            f"{unknowns - 1} unknowns of the intrinsics need at least {needed} views; "
            f"got {num_views}"
        )
    if system.shape[0] < unknowns:
        system = np.concatenate([system, np.zeros((unknowns - system.shape[0], unknowns))])
    _, singular, vh = np.linalg.svd(system)
    if not singular[-2] > _RANK_RTOL * singular[0]:
        return None, (
            "the views do not determine the intrinsics: they are too alike (identical, or "
            "all nearly fronto-parallel); add views with the board tilted differently, or fix "
            "the principal point"
        )
    b = C @ vh[-1]
    B = np.array([[b[0], b[1], b[3]], [b[1], b[2], b[4]], [b[3], b[4], b[5]]])
    if B[0, 0] < 0:
        B = -B
    try:
        lower = np.linalg.cholesky(B)
    except np.linalg.LinAlgError:
        return None, (
            "the homographies fit no camera (B = K^-T K^-1 is not positive definite): the "
            "views are nearly fronto-parallel, too noisy, or not of one camera"
        )
    K_norm = np.linalg.inv(lower.T)
    K_norm = K_norm / K_norm[2, 2]
    K = np.linalg.inv(norm_from_img) @ K_norm
    K = K / K[2, 2]
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    if zero_skew:
        K[0, 1] = 0.0
    if aspect_ratio is not None:
        K[1, 1] = aspect_ratio * K[0, 0]
    if principal_point is not None:
        K[:2, 2] = principal_point
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        return None, "the homographies fit no camera (a focal length came out non-positive)"
    return K, ""


def _nearest_rotation(matrices: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(matrices)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt


def _poses_from_homographies(K: np.ndarray, homographies: np.ndarray) -> Pose:
    """``cam_from_target`` (V,) from ``H ~ K [r1 r2 t]`` (Zhang's sec. 3.1)."""
    a = np.linalg.solve(K, homographies)  # (V, 3, 3) ~ [r1 r2 t]
    return _poses_from_columns(a)


def _poses_from_columns(a: np.ndarray) -> Pose:
    scale = 0.5 * (np.linalg.norm(a[:, :, 0], axis=-1) + np.linalg.norm(a[:, :, 1], axis=-1))
    a = a / scale[:, None, None]
    # The board is in front of the camera: its origin has z > 0.
    a = a * np.where(a[:, 2, 2] < 0, -1.0, 1.0)[:, None, None]
    r1, r2 = a[:, :, 0], a[:, :, 1]
    rotation = _nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=-1))
    return Pose(rotation, a[:, :, 2], frames=("cam", "target"), assume_valid=True)


def _points_cam(poses: Pose, points: list[np.ndarray]) -> list[np.ndarray]:
    rotation, translation = np.asarray(poses.rotation), np.asarray(poses.translation)
    return [p @ rotation[i].T + translation[i] for i, p in enumerate(points)]


def _split(values: np.ndarray, points: list[np.ndarray]) -> list[np.ndarray]:
    return np.split(values, np.cumsum([len(p) for p in points])[:-1])


def _radial_pinhole(K, points_cam, pixels, num_radial: int) -> np.ndarray:
    """k1..k_num_radial by linear least squares (Zhang's eq. 13)."""
    if num_radial == 0:
        return np.zeros(0)
    cam = np.concatenate(points_cam)
    observed = np.concatenate(pixels)
    normalized = cam[:, :2] / cam[:, 2:]
    ideal = normalized @ K[:2, :2].T + K[:2, 2]
    s = np.sum(normalized**2, axis=-1)
    powers = np.stack([s ** (j + 1) for j in range(num_radial)], axis=-1)  # (M, k)
    offset = ideal - K[:2, 2]  # (M, 2)
    design = (offset[:, :, None] * powers[:, None, :]).reshape(-1, num_radial)
    target = (observed - ideal).reshape(-1)
    k, *_ = np.linalg.lstsq(design, target, rcond=None)
    return k


def _pinhole_model(K: np.ndarray, radial: np.ndarray, zero_skew: bool) -> PinholeModel:
    distortion = np.zeros(5)
    for j, value in enumerate(radial):
        distortion[(0, 1, 4)[j]] = value
    return PinholeModel.from_intrinsics(
        K[0, 0], K[1, 1], K[0, 2], K[1, 2], distortion, skew=None if zero_skew else K[0, 1]
    )


def _rms(model, poses: Pose, points: list[np.ndarray], pixels: list[np.ndarray]):
    """Overall and per-view RMS reprojection error (inf where a corner is not projectable)."""
    projected, valid = model.project(np.concatenate(_points_cam(poses, points)), check_finite=False)
    squared = np.sum((np.asarray(projected) - np.concatenate(pixels)) ** 2, axis=-1)
    squared = np.where(np.asarray(valid), squared, np.inf)
    per_view = np.array([math.sqrt(np.mean(view)) for view in _split(squared, points)])
    return math.sqrt(float(np.mean(squared))), per_view


def _check_options(image_size, aspect_ratio, principal_point, num_radial, max_radial):
    size = check_image_size(image_size)
    if aspect_ratio is not None:
        aspect_ratio = check_positive("aspect_ratio", aspect_ratio)
    if principal_point is not None:
        principal_point = np.asarray(principal_point, dtype=np.float64)
        if principal_point.shape != (2,) or not np.all(np.isfinite(principal_point)):
            raise ValueError(
                f"principal_point must be two finite numbers (cx, cy); got {principal_point!r}"
            )
    if isinstance(num_radial, bool) or not isinstance(num_radial, int):
        raise TypeError(f"num_radial must be an int; got {type(num_radial).__name__}")
    if not 0 <= num_radial <= max_radial:
        raise ValueError(f"num_radial must be in 0..{max_radial}; got {num_radial}")
    return size, aspect_ratio, principal_point


def initialize_pinhole(
    points_target: Any,
    pixels: Any,
    image_size: tuple[int, int],
    *,
    zero_skew: bool = True,
    aspect_ratio: float | None = None,
    principal_point: Any = None,
    num_radial: int = 2,
    refinements: int = 1,
    check_finite: bool = True,
) -> InitialCalibration:
    """Zhang's closed-form calibration of a pinhole camera from views of a planar target.

    Parameters
    ----------
    points_target : list of array_like, shape (N_v, 3) each
        Per view, the corners in the target frame; they must lie in its plane
        z = 0 (any length unit). A (V, N, 3) array works where every view has N.
    pixels : list of array_like, shape (N_v, 2) each
        The corners' pixels (integer coordinates at pixel centres).
    image_size : (int, int)
        ``(width, height)`` in pixels.
    zero_skew : bool
        Assume ``K[0, 1] = 0`` (default; as OpenCV does).
    aspect_ratio : float, optional
        A known ``fy / fx`` (needs ``zero_skew``).
    principal_point : (float, float), optional
        A known ``(cx, cy)`` in pixels: then one tilted view is enough.
    num_radial : int
        Radial coefficients to estimate, 0 to 3 (``k1``, ``k2``, ``k3``).
    refinements : int
        How often to undistort the pixels with the estimate and solve again.
    check_finite : bool
        Refuse NaN and infinities (default).

    Returns
    -------
    InitialCalibration
        ``camera`` (a 5-coefficient ``PinholeModel`` and ``image_size``),
        ``cams_from_target`` (V,), the homographies and the RMS reprojection
        error; ``success=False`` with a ``reason`` for degenerate views.

    Raises
    ------
    ValueError
        Mismatched view or point counts, fewer than 4 points in a view, NaN,
        points off the plane z = 0, a bad option.

    Examples
    --------
    Without noise or distortion the closed form is exact:

    >>> from camgeo.testing.calibration_views import make_calibration_views
    >>> from camgeo.camera import Camera, PinholeModel
    >>> model = PinholeModel.from_intrinsics(800.0, 810.0, 639.5, 359.5)
    >>> views = make_calibration_views(0, num_views=4, camera=Camera(model, image_size=(1280, 720)))
    >>> start = initialize_pinhole(
    ...     views.points_target, views.pixels, views.image_size, num_radial=0
    ... )
    >>> start.success, np.round(start.camera.model.params[:4], 9) + 0.0
    (True, array([800. , 810. , 639.5, 359.5]))
    """
    points, observed = check_views(points_target, pixels, check_finite=check_finite)
    size, aspect_ratio, principal_point = _check_options(
        image_size, aspect_ratio, principal_point, num_radial, 3
    )
    check_pixels_in_image("pixels", observed, size)
    if not isinstance(zero_skew, bool):
        raise TypeError(f"zero_skew must be a bool; got {type(zero_skew).__name__}")
    if aspect_ratio is not None and not zero_skew:
        raise ValueError("aspect_ratio needs zero_skew=True")
    if isinstance(refinements, bool) or not isinstance(refinements, int) or refinements < 0:
        raise ValueError(f"refinements must be an int >= 0; got {refinements!r}")
    return _initialize_pinhole(
        points, observed, size, zero_skew, aspect_ratio, principal_point, num_radial, refinements
    )


def _initialize_pinhole(
    points, observed, size, zero_skew, aspect_ratio, principal_point, num_radial, refinements=1
) -> InitialCalibration:
    """:func:`initialize_pinhole` on validated views and options."""
    options = ["zero skew" if zero_skew else "skew"]
    if aspect_ratio is not None:
        options.append(f"fy / fx = {aspect_ratio:g}")
    if principal_point is not None:
        options.append("principal point fixed")
    method = f"zhang ({', '.join(options)})"
    num_views = len(points)

    homographies, valid = _homographies(points, observed)
    if not valid.all():
        return _failure(_collinear_reason(valid), num_views, method, homographies)
    K, reason = _intrinsics(homographies, size, zero_skew, aspect_ratio, principal_point)
    if K is None:
        return _failure(reason, num_views, method, homographies)
    poses = _poses_from_homographies(K, homographies)
    radial = _radial_pinhole(K, _points_cam(poses, points), observed, num_radial)
    model = _pinhole_model(K, radial, zero_skew)
    rms, per_view = _rms(model, poses, points, observed)
    for _ in range(refinements if num_radial else 0):
        # Zhang's alternation: undistort with the estimate, solve again; kept only
        # while it lowers the error (with strong distortion it can drift away).
        rays, ok = model.unproject(np.concatenate(observed), check_finite=False)
        if not np.all(ok):
            break
        rays = np.asarray(rays)
        undistorted = _split(rays[:, :2] / rays[:, 2:] @ K[:2, :2].T + K[:2, 2], points)
        again, valid = _homographies(points, undistorted)
        if not valid.all():
            break
        K_again, _ = _intrinsics(again, size, zero_skew, aspect_ratio, principal_point)
        if K_again is None:
            break
        poses_again = _poses_from_homographies(K_again, again)
        radial_again = _radial_pinhole(
            K_again, _points_cam(poses_again, points), observed, num_radial
        )
        model_again = _pinhole_model(K_again, radial_again, zero_skew)
        rms_again, per_view_again = _rms(model_again, poses_again, points, observed)
        if not rms_again < rms:
            break
        K, poses, model, homographies = K_again, poses_again, model_again, again
        rms, per_view = rms_again, per_view_again
    return InitialCalibration(
        Camera(model, image_size=size), poses, homographies, rms, per_view, True, "", method
    )


# Fisheye --------------------------------------------------------------------------------


def _ray_homographies(points: list[np.ndarray], rays: list[np.ndarray]) -> np.ndarray:
    """``rays_from_target`` (V, 3, 3): the DLT of ``ray x (H [x, y, 1]) = 0`` per view.

    Batched over the views of each point count: the target points are
    normalized (Hartley), the cross-product rows stacked, and ``h`` is the
    eigenvector of the smallest eigenvalue of the 9 x 9 normal matrix.
    """
    out = np.zeros((len(points), 3, 3))
    groups: dict[int, list[int]] = defaultdict(list)
    for i, view in enumerate(points):
        groups[len(view)].append(i)
    for indices in groups.values():
        p = np.stack([points[i][:, :2] for i in indices])  # (G, N, 2)
        r = np.stack([rays[i] for i in indices])  # (G, N, 3)
        centre = p.mean(axis=1, keepdims=True)
        spread = np.sqrt(np.mean(np.sum((p - centre) ** 2, axis=-1), axis=1))
        scale = math.sqrt(2.0) / np.maximum(spread, np.finfo(float).tiny)  # (G,)
        q = np.concatenate(
            [(p - centre) * scale[:, None, None], np.ones(p.shape[:2] + (1,))], axis=-1
        )
        zero = np.zeros_like(q)
        x, y, z = r[..., 0:1], r[..., 1:2], r[..., 2:3]
        # ray x (H q) = 0: the three rows of the cross product (two are independent).
        rows = np.concatenate(
            [
                np.concatenate([zero, -z * q, y * q], axis=-1),
                np.concatenate([z * q, zero, -x * q], axis=-1),
                np.concatenate([-y * q, x * q, zero], axis=-1),
            ],
            axis=1,
        )
        _, vectors = np.linalg.eigh(np.swapaxes(rows, 1, 2) @ rows)
        T = np.zeros((len(indices), 3, 3))
        T[:, 0, 0] = T[:, 1, 1] = scale
        T[:, :2, 2] = -scale[:, None] * centre[:, 0, :]
        T[:, 2, 2] = 1.0
        H = vectors[:, :, 0].reshape(-1, 3, 3) @ T
        # Scale so that the rays and H q point the same way (rays past 90 degrees too).
        homogeneous = np.concatenate([p, np.ones(p.shape[:2] + (1,))], axis=-1)
        agreement = np.sum((homogeneous @ np.swapaxes(H, 1, 2)) * r, axis=(1, 2))
        out[indices] = H * np.where(agreement < 0, -1.0, 1.0)[:, None, None]
    return out


def _equidistant_rays(pixels: np.ndarray, f: np.ndarray, c: np.ndarray) -> np.ndarray:
    m = (pixels - c) / f
    theta = np.linalg.norm(m, axis=-1, keepdims=True)
    safe = np.where(theta > 0, theta, 1.0)
    return np.concatenate([np.sin(theta) * m / safe, np.cos(theta)], axis=-1)


def _poses_from_columns_positive(a: np.ndarray) -> Pose:
    # The sign of each homography is already fixed by its rays (they may look
    # backwards, past 90 degrees), so only the scale is removed here.
    scale = 0.5 * (np.linalg.norm(a[:, :, 0], axis=-1) + np.linalg.norm(a[:, :, 1], axis=-1))
    a = a / scale[:, None, None]
    r1, r2 = a[:, :, 0], a[:, :, 1]
    rotation = _nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=-1))
    return Pose(rotation, a[:, :, 2], frames=("cam", "target"), assume_valid=True)


class _EquidistantSearch:
    """The cost of a focal length under the equidistant model, all views at once."""

    def __init__(self, points: list[np.ndarray], pixels: list[np.ndarray], c: np.ndarray):
        self.points, self.c = points, c
        self.view_idx = np.repeat(np.arange(len(points)), [len(p) for p in points])
        self.all_points = np.concatenate(points)
        self.all_pixels = np.concatenate(pixels)

    def poses(self, f: np.ndarray):
        rays = _split(_equidistant_rays(self.all_pixels, f, self.c), self.points)
        homographies = _ray_homographies(self.points, rays)
        return _poses_from_columns_positive(homographies), homographies

    def cost(self, f: np.ndarray) -> float:
        poses, _ = self.poses(f)
        rotation = np.asarray(poses.rotation)[self.view_idx]
        translation = np.asarray(poses.translation)[self.view_idx]
        x, y = self.all_points[:, 0:1], self.all_points[:, 1:2]
        p_cam = rotation[:, :, 0] * x + rotation[:, :, 1] * y + translation
        r = np.linalg.norm(p_cam[:, :2], axis=-1)
        theta = np.arctan2(r, p_cam[:, 2])
        ratio = np.where(r > 0, theta / np.where(r > 0, r, 1.0), 0.0)
        projected = f * ratio[:, None] * p_cam[:, :2] + self.c
        total = float(np.sum((projected - self.all_pixels) ** 2))
        return total if np.isfinite(total) else math.inf


def _radial_fisheye(f, c, points_cam, pixels, num_radial: int) -> np.ndarray:
    if num_radial == 0:
        return np.zeros(0)
    cam = np.concatenate(points_cam)
    observed = np.concatenate(pixels)
    r = np.linalg.norm(cam[:, :2], axis=-1)
    theta = np.arctan2(r, cam[:, 2])
    direction = cam[:, :2] / np.where(r > 0, r, 1.0)[:, None]
    ideal = f * theta[:, None] * direction + c
    powers = np.stack([theta ** (2 * j + 3) for j in range(num_radial)], axis=-1)
    design = ((f * direction)[:, :, None] * powers[:, None, :]).reshape(-1, num_radial)
    k, *_ = np.linalg.lstsq(design, (observed - ideal).reshape(-1), rcond=None)
    return k


def initialize_fisheye(
    points_target: Any,
    pixels: Any,
    image_size: tuple[int, int],
    *,
    aspect_ratio: float | None = None,
    principal_point: Any = None,
    num_radial: int = 2,
    check_finite: bool = True,
) -> InitialCalibration:
    """A Kannala-Brandt (OpenCV fisheye) start from views of a planar target, with no guess.

    Parameters
    ----------
    points_target, pixels : lists of array_like, shapes (N_v, 3) and (N_v, 2)
        As for :func:`initialize_pinhole` (target points on z = 0).
    image_size : (int, int)
        ``(width, height)``; the focal-length search spans half diagonal fields
        of view from 10 to 150 degrees.
    aspect_ratio : float, optional
        ``fy / fx`` (1 by default).
    principal_point : (float, float), optional
        ``(cx, cy)``; the image centre ``((w - 1) / 2, (h - 1) / 2)`` by default.
    num_radial : int
        Coefficients ``k1..k4`` to estimate after the search, 0 to 4.
    check_finite : bool

    Returns
    -------
    InitialCalibration
        ``camera`` with a ``KannalaBrandtModel``; ``success=False`` where a
        view's points are collinear.

    Notes
    -----
    The equidistant cost of a focal length (docs/calibration.md, "Closed-form
    starting points") is smooth and has one minimum near the true focal
    length for the lenses the model serves, so a coarse grid brackets it and
    golden-section search refines it; this replaces the user guess that
    ``cv2.fisheye.calibrate`` needs on wide-angle lenses.
    """
    points, observed = check_views(points_target, pixels, check_finite=check_finite)
    size, aspect_ratio, principal_point = _check_options(
        image_size, aspect_ratio, principal_point, num_radial, 4
    )
    check_pixels_in_image("pixels", observed, size)
    return _initialize_fisheye(points, observed, size, aspect_ratio, principal_point, num_radial)


def _initialize_fisheye(
    points, observed, size, aspect_ratio, principal_point, num_radial
) -> InitialCalibration:
    """:func:`initialize_fisheye` on validated views and options."""
    aspect = 1.0 if aspect_ratio is None else aspect_ratio
    width, height = size
    c = (
        np.array([(width - 1) / 2, (height - 1) / 2])
        if principal_point is None
        else principal_point
    )
    method = "equidistant focal-length search"
    num_views = len(points)
    _, valid = _homographies(points, observed)
    if not valid.all():
        return _failure(_collinear_reason(valid), num_views, method)
    half_diagonal = 0.5 * math.hypot(width, height)

    search = _EquidistantSearch(points, observed, c)

    def cost(log_f: float) -> float:
        f = math.exp(log_f)
        return search.cost(np.array([f, aspect * f]))

    grid = np.log(half_diagonal / np.geomspace(_FOV_MAX, _FOV_MIN, _FOV_STEPS))
    costs = np.array([cost(g) for g in grid])
    best = int(np.argmin(costs))
    low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    ratio = (math.sqrt(5.0) - 1) / 2
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    cost_a, cost_b = cost(a), cost(b)
    for _ in range(_GOLDEN_STEPS):
        if cost_a < cost_b:
            high, b, cost_b = b, a, cost_a
            a = high - ratio * (high - low)
            cost_a = cost(a)
        else:
            low, a, cost_a = a, b, cost_b
            b = low + ratio * (high - low)
            cost_b = cost(b)
    f = math.exp(0.5 * (low + high))
    focal = np.array([f, aspect * f])
    poses, homographies = search.poses(focal)
    radial = _radial_fisheye(focal, c, _points_cam(poses, points), observed, num_radial)
    k = np.zeros(4)
    k[:num_radial] = radial
    model = KannalaBrandtModel(np.array([focal[0], focal[1], c[0], c[1], *k]))
    rms, per_view = _rms(model, poses, points, observed)
    if not math.isfinite(rms):
        # The estimated k made the angle polynomial fold inside the corners: keep k = 0.
        model = KannalaBrandtModel(np.array([focal[0], focal[1], c[0], c[1], 0, 0, 0, 0]))
        rms, per_view = _rms(model, poses, points, observed)
    return InitialCalibration(
        Camera(model, image_size=size), poses, homographies, rms, per_view, True, "", method
    )

"""Stereo calibration and rectification: ``calibrate_stereo``, ``stereo_rectify``.

Minimizes over ``S = cam2_from_cam1`` and one ``T_v = cam1_from_target`` per view (and
optionally both cameras' intrinsics), as OpenCV's ``stereoCalibrate``,

    sum over v, n of |project1(T_v X_n) - u1_vn|^2 + |project2(S T_v X_n) - u2_vn|^2

from the chordal mean of the per-view relative poses, by ``camgeo.optim``. Rectification
is Bouguet's: both rectified pinhole cameras share ``f``, ``cx``, ``cy`` and the rows.

See docs/calibration.md, "Stereo calibration and rectification".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._results import Result
from camgeo._validation import as_float_arrays
from camgeo.calibration._views import check_views
from camgeo.calibration.calibrate import calibrate_camera
from camgeo.camera.camera import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares
from camgeo.optim.lm import LeastSquaresResult

__all__ = ["StereoCalibrationResult", "StereoRectification", "calibrate_stereo", "stereo_rectify"]


@dataclass(frozen=True, repr=False)
class StereoCalibrationResult(Result):
    """The outcome of :func:`calibrate_stereo`.

    Attributes
    ----------
    cam2_from_cam1 : Pose or None
        The relative pose, frames ``("cam2", "cam1")``: ``p_cam2 =
        cam2_from_cam1.apply(p_cam1)``; translation in the target's unit.
    covariance : ndarray, shape (6, 6)
        Covariance of ``cam2_from_cam1`` in the tangent of the left update
        ``S <- Pose.exp(delta) @ S``, ``delta = (v, omega)`` (translation
        first), marginal over the view poses (and intrinsics when refined),
        scaled by the residual variance at the solution.
    cams1_from_target : Pose or None
        Per-view poses of camera 1, shape (V,), frames ``("cam1", "target")``.
    rms_px : float
        Root mean square reprojection error over every corner of both cameras.
    rms1_px, rms2_px : float
        The same per camera.
    residuals1, residuals2 : list of ndarray, shape (N_v, 2)
        Projected minus observed pixels per view, in pixels.
    camera1, camera2 : Camera
        The cameras (refined when ``refine_intrinsics``, else the inputs').
    success : bool
    reason : str
        Why it failed ("" on success).
    optimization : LeastSquaresResult or None
        The optimizer's report.
    """

    cam2_from_cam1: Pose | None
    covariance: np.ndarray
    cams1_from_target: Pose | None
    rms_px: float
    rms1_px: float
    rms2_px: float
    residuals1: list
    residuals2: list
    camera1: Camera
    camera2: Camera
    success: bool
    reason: str
    optimization: LeastSquaresResult | None

    @property
    def num_views(self) -> int:
        """The number of views V."""
        return len(self.residuals1)

    def _repr_fields(self) -> str:
        return f"rms_px={self.rms_px:.4g}, views={self.num_views}"


@dataclass(frozen=True)
class StereoRectification:
    """The outcome of :func:`stereo_rectify`.

    Attributes
    ----------
    rect1_from_cam1, rect2_from_cam2 : ndarray, shape (3, 3)
        The rectifying rotations (OpenCV's ``R1``, ``R2``): ``ray_rect =
        R @ ray_cam``. ``undistort_image(image, camera1, new_camera1,
        src_cam_from_new_cam=rect1_from_cam1.T)`` gives the rectified image.
    new_camera1, new_camera2 : Camera
        Distortion-free pinhole cameras with one ``fx = fy``, ``cx``, ``cy``
        and camera 1's image size (OpenCV's ``P1``, ``P2`` without their
        translation column).
    rect2_from_rect1 : Pose
        The rectified pair's relative pose: identity rotation, translation
        ``(b, 0, 0)`` with ``|b|`` the baseline.
    """

    rect1_from_cam1: np.ndarray
    rect2_from_cam2: np.ndarray
    new_camera1: Camera
    new_camera2: Camera
    rect2_from_rect1: Pose

    @property
    def cam1_from_rect1(self) -> np.ndarray:
        """``rect1_from_cam1.T``, the ``src_cam_from_new_cam`` of camera 1's resampling."""
        return self.rect1_from_cam1.T

    @property
    def cam2_from_rect2(self) -> np.ndarray:
        """``rect2_from_cam2.T``, the ``src_cam_from_new_cam`` of camera 2's resampling."""
        return self.rect2_from_cam2.T


# Validation ----------------------------------------------------------------------------


def _check_camera(name: str, camera: Any) -> Camera:
    if not isinstance(camera, Camera):
        raise TypeError(f"{name} must be a Camera; got {type(camera).__name__}")
    if camera.shape != ():
        raise ValueError(f"{name} must be one camera; got a batch of shape {camera.shape}")
    if camera.image_size is None:
        raise ValueError(f"{name} must have an image_size; got None")
    return camera


def _check_second(pixels2: Any, points: list, check_finite: bool) -> list:
    if isinstance(pixels2, np.ndarray) and pixels2.ndim == 3:
        pixels2 = list(pixels2)
    if not isinstance(pixels2, (list, tuple)):
        raise TypeError(f"pixels2 must be a list of (N_v, 2) arrays; got {type(pixels2).__name__}")
    if len(pixels2) != len(points):
        raise ValueError(f"pixels2 has {len(pixels2)} views but points_target has {len(points)}")
    out = []
    for i, (view_pixels, view_points) in enumerate(zip(pixels2, points, strict=True)):
        _, (array,), sizes = as_float_arrays(
            {f"pixels2[{i}]": (view_pixels, "(N, 2)")},
            check_finite=check_finite,
            xp=_backend.numpy_xp,
        )
        if sizes["N"] != len(view_points):
            raise ValueError(
                f"pixels2[{i}] has {sizes['N']} points but points_target[{i}] has "
                f"{len(view_points)}"
            )
        out.append(np.asarray(array, dtype=np.float64))
    return out


def _check_first(points_target, pixels1, check_finite):
    try:
        return check_views(points_target, pixels1, check_finite=check_finite)
    except (ValueError, TypeError) as error:
        # check_views names its second argument "pixels"; here it is pixels1.
        message = str(error).replace("pixels[", "pixels1[").replace("pixels has", "pixels1 has")
        if message.startswith("pixels "):
            message = "pixels1" + message[len("pixels") :]
        raise type(error)(message) from None


# The residuals ---------------------------------------------------------------------------


def _d_pose(d_point: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``d_point @ [I | -hat(p)]``: (M, 2, 3), (M, 3) -> (M, 2, 6)."""
    return np.concatenate([d_point, d_point @ -np.asarray(so3.hat(p))], axis=-1)


class _Corners:
    """One camera's corners of all views as one residual group."""

    def __init__(self, model, points, pixels, second: bool):
        self.model = model
        self.view_idx = np.repeat(np.arange(len(points)), [len(p) for p in points])
        self.points = np.concatenate(points)
        self.pixels = np.concatenate(pixels)
        self.second = second

    def points_cam1(self, poses: Pose) -> np.ndarray:
        rotation = np.asarray(poses.rotation)[self.view_idx]
        translation = np.asarray(poses.translation)[self.view_idx]
        return np.einsum("mij,mj->mi", rotation, self.points) + translation

    def __call__(self, intrinsics, *poses):
        model = self.model.with_params(np.asarray(intrinsics, dtype=np.float64))
        if self.second:
            relative, views = poses
            rotation = np.asarray(relative.rotation)
            p1 = self.points_cam1(views)
            p_cam = p1 @ rotation.T + np.asarray(relative.translation)
        else:
            (views,) = poses
            p_cam = self.points_cam1(views)
        pixels, _, d_point, d_params = model.project_with_jacobians(p_cam, check_finite=False)
        pixels, d_point, d_params = (np.asarray(a) for a in (pixels, d_point, d_params))
        residuals = pixels - self.pixels
        if self.second:
            d_relative = _d_pose(d_point, p_cam)
            d_views = _d_pose(d_point @ rotation, p1)
            return residuals, [d_params, d_relative, d_views]
        return residuals, [d_params, _d_pose(d_point, p_cam)]


# Calibration -----------------------------------------------------------------------------


def _failed(reason, camera1, camera2, num_views) -> StereoCalibrationResult:
    empty = [np.zeros((0, 2)) for _ in range(num_views)]
    nan = float("nan")
    return StereoCalibrationResult(
        None,
        np.full((6, 6), np.nan),
        None,
        nan,
        nan,
        nan,
        empty,
        empty,
        camera1,
        camera2,
        False,
        reason,
        None,
    )


def _mean_relative(poses1: Pose, poses2: Pose) -> Pose:
    """The chordal mean of ``T2_v T1_v^-1`` (rotation) and its mean translation."""
    r1, t1 = np.asarray(poses1.rotation), np.asarray(poses1.translation)
    r2, t2 = np.asarray(poses2.rotation), np.asarray(poses2.translation)
    rotations = r2 @ np.swapaxes(r1, -1, -2)
    translations = t2 - np.einsum("vij,vj->vi", rotations, t1)
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    d = np.sign(np.linalg.det(u @ vt))
    rotation = u @ np.diag([1.0, 1.0, d]) @ vt
    return Pose(rotation, translations.mean(axis=0), frames=("cam2", "cam1"), project=True)


def _problem(points, observed1, observed2, model1, model2, relative, views1, refine_intrinsics):
    """The joint problem: intrinsics (fixed unless refined), ``cam2_from_cam1``, the views."""
    corners1 = _Corners(model1, points, observed1, second=False)
    corners2 = _Corners(model2, points, observed2, second=True)
    fixed = not refine_intrinsics
    return Problem(
        [
            ParameterBlock("intrinsics1", np.asarray(model1.params, np.float64), fixed=fixed),
            ParameterBlock("intrinsics2", np.asarray(model2.params, np.float64), fixed=fixed),
            ParameterBlock("cam2_from_cam1", relative),
            ParameterBlock("cams1_from_target", views1),
        ],
        [
            ResidualGroup(
                "corners1",
                corners1,
                ["intrinsics1", "cams1_from_target"],
                indices={"cams1_from_target": corners1.view_idx},
            ),
            ResidualGroup(
                "corners2",
                corners2,
                ["intrinsics2", "cam2_from_cam1", "cams1_from_target"],
                indices={"cams1_from_target": corners2.view_idx},
            ),
        ],
    )


def calibrate_stereo(
    points_target: Any,
    pixels1: Any,
    pixels2: Any,
    camera1: Camera,
    camera2: Camera,
    *,
    refine_intrinsics: bool = False,
    max_iterations: int = 100,
    function_tolerance: float = 1e-14,
    gradient_tolerance: float = 1e-14,
    parameter_tolerance: float = 1e-14,
    check_finite: bool = True,
) -> StereoCalibrationResult:
    """Calibrate the relative pose of two cameras that see the same target views.

    Parameters
    ----------
    points_target : list of array_like, shape (N_v, 3) each
        Per view, the target's corners in the target frame, on its plane
        z = 0 (their unit is the unit of the translations); seen by both cameras.
    pixels1, pixels2 : list of array_like, shape (N_v, 2) each
        The corners' pixels in camera 1 and camera 2, in the order of
        ``points_target`` (pixel centres at integer coordinates, as OpenCV).
    camera1, camera2 : Camera
        The cameras' intrinsics (any model with ``project_with_jacobians``)
        and image sizes; their poses play no part.
    refine_intrinsics : bool
        Refine both cameras' parameters too (False: they stay fixed, OpenCV's
        ``CALIB_FIX_INTRINSIC``).
    max_iterations, function_tolerance, gradient_tolerance, parameter_tolerance
        The optimizer's stopping rules (``camgeo.optim.solve_least_squares``).
    check_finite : bool
        Refuse NaN or infinite inputs.

    Returns
    -------
    StereoCalibrationResult
        ``success=False`` with a ``reason`` where the per-camera poses cannot
        be found or the solve fails.

    Raises
    ------
    ValueError, TypeError
        Mismatched view or point counts, NaN, fewer than 4 points in a view,
        points off the plane z = 0, a camera without an image size.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.calibration import Chessboard
    >>> from camgeo.camera.camera import Camera
    >>> from camgeo.camera.models.pinhole import PinholeModel
    >>> from camgeo.lie import Pose
    >>> board = Chessboard((6, 5), 0.05)
    >>> points = np.asarray(board.points_target)
    >>> cam = Camera(PinholeModel([500.0, 500.0, 319.5, 239.5]), image_size=(640, 480))
    >>> truth = Pose.exp([-0.1, 0.0, 0.0, 0.0, 0.05, 0.0])
    >>> views = [Pose.exp([-0.1, -0.1, 0.6 + 0.05 * i, 0.2 * i - 0.2, 0.1, 0.0]) for i in range(3)]
    >>> px1 = [np.asarray(cam.model.project(v.apply(points))[0]) for v in views]
    >>> px2 = [np.asarray(cam.model.project((truth @ v).apply(points))[0]) for v in views]
    >>> result = calibrate_stereo([points] * 3, px1, px2, cam, cam)
    >>> result.success, bool(result.cam2_from_cam1.isclose(truth, trans_atol=1e-9))
    (True, True)
    """
    camera1 = _check_camera("camera1", camera1)
    camera2 = _check_camera("camera2", camera2)
    points, observed1 = _check_first(points_target, pixels1, check_finite)
    observed2 = _check_second(pixels2, points, check_finite)
    num_views = len(points)
    model1, model2 = camera1.model, camera2.model

    starts = []
    for camera, observed in ((camera1, observed1), (camera2, observed2)):
        mono = calibrate_camera(
            points,
            observed,
            camera.image_size,
            guess=camera,
            fix=camera.model.param_names,
            check_finite=False,
        )
        if mono.cams_from_target is None or not np.all(np.isfinite(mono.rms_per_view_px)):
            which = "camera1" if camera is camera1 else "camera2"
            return _failed(
                f"the views of {which} cannot be posed: {mono.reason}", camera1, camera2, num_views
            )
        starts.append(mono.cams_from_target)
    relative = _mean_relative(*starts)
    views1 = Pose(starts[0].rotation, starts[0].translation, frames=("cam1", "target"))

    problem = _problem(
        points, observed1, observed2, model1, model2, relative, views1, refine_intrinsics
    )
    solved = solve_least_squares(
        problem,
        max_iterations=max_iterations,
        function_tolerance=function_tolerance,
        gradient_tolerance=gradient_tolerance,
        parameter_tolerance=parameter_tolerance,
    )
    values = solved.values
    camera1_out = camera1
    camera2_out = camera2
    if refine_intrinsics:
        camera1_out = Camera(
            model1.with_params(values["intrinsics1"]), image_size=camera1.image_size
        )
        camera2_out = Camera(
            model2.with_params(values["intrinsics2"]), image_size=camera2.image_size
        )
    res1 = np.asarray(solved.residuals["corners1"])
    res2 = np.asarray(solved.residuals["corners2"])
    sq1, sq2 = np.sum(res1**2, axis=-1), np.sum(res2**2, axis=-1)
    counts = np.cumsum([len(p) for p in points])[:-1]
    covariance = solved.covariance("cam2_from_cam1", residual_variance="estimate")
    success, reason = bool(solved.success), "" if solved.success else solved.reason
    if success and covariance.rank is not None and covariance.num_gauge_freedoms:
        success = False
        reason = (
            f"the views do not determine the relative pose ({covariance.num_gauge_freedoms} "
            "free direction(s)): add views or fix parameters"
        )
    return StereoCalibrationResult(
        values["cam2_from_cam1"],
        np.array(covariance.matrix, dtype=np.float64),
        values["cams1_from_target"],
        math.sqrt(float(np.mean(np.concatenate([sq1, sq2])))),
        math.sqrt(float(np.mean(sq1))),
        math.sqrt(float(np.mean(sq2))),
        np.split(res1, counts),
        np.split(res2, counts),
        camera1_out,
        camera2_out,
        success,
        reason,
        solved,
    )


# Rectification ---------------------------------------------------------------------------


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-15:
        return np.eye(3)
    return np.asarray(so3.exp(axis / sin * math.atan2(sin, cos)))


def _border(camera: Camera, count: int = 16) -> tuple[np.ndarray, ...]:
    """Pixels along the image border: left, right, top, bottom edges (count, 2) each."""
    width, height = camera.image_size
    xs, ys = np.linspace(0.0, width - 1.0, count), np.linspace(0.0, height - 1.0, count)
    return (
        np.stack([np.zeros(count), ys], -1),
        np.stack([np.full(count, width - 1.0), ys], -1),
        np.stack([xs, np.zeros(count)], -1),
        np.stack([xs, np.full(count, height - 1.0)], -1),
    )


def _rectified_border(camera: Camera, rect_from_cam: np.ndarray):
    """Normalized rectified coordinates of each border edge (list of (k, 2))."""
    edges = []
    for pixels in _border(camera):
        rays, valid = camera.model.unproject(pixels, check_finite=False)
        rays = np.asarray(rays) @ rect_from_cam.T
        keep = np.asarray(valid) & (rays[:, 2] > 1e-9)
        edges.append(rays[keep, :2] / rays[keep, 2:])
    return edges


def stereo_rectify(
    camera1: Camera, camera2: Camera, cam2_from_cam1: Pose, *, alpha: float = 0.0
) -> StereoRectification:
    """Rectifying rotations and new cameras for a calibrated stereo pair (Bouguet).

    Parameters
    ----------
    camera1, camera2 : Camera
        The cameras (any models, with image sizes); their poses play no part.
    cam2_from_cam1 : Pose
        ``p_cam2 = cam2_from_cam1.apply(p_cam1)``, e.g. from :func:`calibrate_stereo`.
    alpha : float
        In [0, 1]: 0 scales the new cameras so that every rectified pixel of
        both images sees the source images (no empty border), 1 so that every
        source pixel of both images stays in view, values between interpolate
        (the focal length and the principal point), as OpenCV's ``alpha``.

    Returns
    -------
    StereoRectification
        The rotations ``rect_from_cam`` (3, 3) and the new pinhole cameras
        (camera 1's image size), whose rows agree: a scene point projects to
        the same ``y`` in both rectified images.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.camera.camera import Camera
    >>> from camgeo.camera.models.pinhole import PinholeModel
    >>> from camgeo.lie import Pose
    >>> cam = Camera(PinholeModel([500.0, 500.0, 319.5, 239.5]), image_size=(640, 480))
    >>> relative = Pose.exp([-0.1, 0.01, 0.0, 0.0, 0.05, 0.01])
    >>> rect = stereo_rectify(cam, cam, relative)
    >>> baseline = np.linalg.norm(np.asarray(relative.translation))
    >>> bool(np.allclose(rect.rect2_from_rect1.translation, [-baseline, 0.0, 0.0]))
    True
    """
    camera1 = _check_camera("camera1", camera1)
    camera2 = _check_camera("camera2", camera2)
    if not isinstance(cam2_from_cam1, Pose) or cam2_from_cam1.shape != ():
        raise TypeError(f"cam2_from_cam1 must be one Pose; got {type(cam2_from_cam1).__name__}")
    alpha = float(alpha)
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1]; got {alpha}")
    rotation = np.asarray(_backend.to_numpy(cam2_from_cam1.rotation), dtype=np.float64)
    translation = np.asarray(_backend.to_numpy(cam2_from_cam1.translation), dtype=np.float64)
    if not (np.all(np.isfinite(rotation)) and np.all(np.isfinite(translation))):
        raise ValueError("cam2_from_cam1 must be finite; got NaN or infinity")
    baseline = float(np.linalg.norm(translation))
    if baseline == 0.0:
        raise ValueError("cam2_from_cam1 must have a nonzero translation (the baseline); got 0")
    # Half the rotation each way: mid1 = H p1, mid2 = H^T p2 = mid1 + H^T t.
    half = np.asarray(so3.exp(0.5 * np.asarray(so3.log(rotation))))
    t_mid = half.T @ translation
    direction = t_mid / baseline
    target = np.array([1.0 if direction[0] >= 0 else -1.0, 0.0, 0.0])
    align = _rotation_between(direction, target)
    rect1 = align @ half
    rect2 = align @ half.T
    # The new cameras: fx = fy = f, shared (cx, cy); f and the centre of the
    # covered region from the rectified image borders of both cameras.
    edges = [_rectified_border(camera1, rect1), _rectified_border(camera2, rect2)]
    inner, outer = [], []
    for left, right, top, bottom in edges:
        if min(len(left), len(right), len(top), len(bottom)) == 0:
            raise ValueError("camera1/camera2: the image borders cannot be unprojected")
        inner.append([left[:, 0].max(), right[:, 0].min(), top[:, 1].max(), bottom[:, 1].min()])
        every = np.concatenate([left, right, top, bottom])
        outer.append([every[:, 0].min(), every[:, 0].max(), every[:, 1].min(), every[:, 1].max()])
    inner, outer = np.array(inner), np.array(outer)
    inside = [inner[:, 0].max(), inner[:, 1].min(), inner[:, 2].max(), inner[:, 3].min()]
    around = [outer[:, 0].min(), outer[:, 1].max(), outer[:, 2].min(), outer[:, 3].max()]
    if inside[1] <= inside[0] or inside[3] <= inside[2]:
        inside = around
    width, height = camera1.image_size
    f_in = max((width - 1) / (inside[1] - inside[0]), (height - 1) / (inside[3] - inside[2]))
    f_out = min((width - 1) / (around[1] - around[0]), (height - 1) / (around[3] - around[2]))
    focal = (1.0 - alpha) * f_in + alpha * f_out
    mid_x = (1.0 - alpha) * (inside[0] + inside[1]) / 2 + alpha * (around[0] + around[1]) / 2
    mid_y = (1.0 - alpha) * (inside[2] + inside[3]) / 2 + alpha * (around[2] + around[3]) / 2
    cx, cy = (width - 1) / 2 - focal * mid_x, (height - 1) / 2 - focal * mid_y
    model = PinholeModel([focal, focal, cx, cy])
    new1 = Camera(model, image_size=(width, height))
    new2 = Camera(PinholeModel([focal, focal, cx, cy]), image_size=(width, height))
    rect_translation = rect2 @ translation
    rect_translation[1:] = 0.0
    return StereoRectification(
        rect1,
        rect2,
        new1,
        new2,
        Pose(np.eye(3), rect_translation, frames=("rect2", "rect1")),
    )

"""What the absolute-pose solvers share: input checks, the result type, ray geometry.

Every solver takes unit rays in the camera frame (``rays_cam``, from any
camera model's ``unproject``) and the world points they observe, and returns
``cam_from_world`` as a :class:`~camgeo.lie.Pose`: ``points_cam =
cam_from_world.apply(points_world)`` lies on ``rays_cam`` (OpenCV axes:
x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._results import Result
from camgeo._validation import as_float_arrays
from camgeo.lie.se3 import Pose

__all__ = ["PnPResult", "PoseSolutions"]

CAM_FROM_WORLD = ("cam", "world")

# The docstring parts the non-minimal solvers share, which ``shared_parameters`` fills in:
# ``{parameters_rays_cam}`` (the Parameters heading and the ``rays_cam`` entry) and
# ``{check_finite}``.
_SHARED_PARAMETERS = {
    "parameters_rays_cam": """Parameters
    ----------
    rays_cam : array_like, shape (N, 3)
        Rays in the camera frame (x right, y down, z forward), e.g.
        ``camera.model.unproject(pixels)[0]``; any nonzero length.""",
    "check_finite": """check_finite : bool
        Refuse NaN and infinities.""",
}


def shared_parameters(function):
    """Decorator: fill the shared parameter entries into ``function``'s docstring."""
    if function.__doc__:  # None under python -OO
        for name, entry in _SHARED_PARAMETERS.items():
            function.__doc__ = function.__doc__.replace("{" + name + "}", entry)
    return function


@dataclass(frozen=True, repr=False)
class PnPResult(Result):
    """The pose a non-minimal solver found, or why it found none.

    Attributes
    ----------
    cam_from_world : Pose or None
        The extrinsics (world -> camera frame), frames ``("cam", "world")``;
        None when ``success`` is False.
    success : bool
        False for degenerate data (collinear points, coplanar points for a
        method that needs depth, every point behind the camera); then
        ``reason`` says which.
    reason : str
        "" on success.
    rms_error_rad : float
        Root mean square of the angle between each ray and the direction of
        its point under ``cam_from_world`` (radians; NaN without a pose).
    candidates : tuple of Pose
        Every pose the solver considered, best first (IPPE: its two
        candidates, the flip ambiguity of a planar target); empty for
        solvers with one answer.
    candidate_errors_rad : tuple of float
        The RMS angular error of each candidate, in the same order.
    """

    cam_from_world: Pose | None
    success: bool
    reason: str = ""
    rms_error_rad: float = float("nan")
    candidates: tuple[Pose, ...] = field(default=())
    candidate_errors_rad: tuple[float, ...] = field(default=())

    def _repr_fields(self) -> str:
        if not self.success:
            return ""
        extra = ""
        if self.candidates:
            errors = ", ".join(f"{e:.3g}" for e in self.candidate_errors_rad)
            extra = f", candidate_errors_rad=[{errors}]"
        return (
            f"cam_from_world={self.cam_from_world!r}, rms_error_rad={self.rms_error_rad:.3g}{extra}"
        )


class PoseSolutions:
    """The solutions of a batched minimal solver: padded poses and their counts.

    Attributes
    ----------
    cam_from_world : Pose, shape (..., S)
        The solutions of each problem in its first ``num_solutions`` slots,
        the remaining slots padded with the identity (never use them: read
        ``valid``). Frames ``("cam", "world")``.
    num_solutions : ndarray of int, shape (...)
        The number of real solutions of each problem (0 for a degenerate one).
    valid : ndarray of bool, shape (..., S)
        ``arange(S) < num_solutions[..., None]``.

    ``matrices()`` gives the padded ``(..., S, 4, 4)`` array and
    ``to_list()`` the solutions of an unbatched problem as ``list[Pose]``.
    """

    __slots__ = ("cam_from_world", "num_solutions", "valid")

    def __init__(self, rotation: np.ndarray, translation: np.ndarray, num_solutions: np.ndarray):
        self.cam_from_world = Pose._trusted(rotation, translation, CAM_FROM_WORLD)
        self.num_solutions = num_solutions
        self.valid = np.arange(rotation.shape[-3]) < num_solutions[..., None]

    def matrices(self) -> np.ndarray:
        """The padded homogeneous matrices, shape (..., S, 4, 4)."""
        return self.cam_from_world.matrix()

    def to_list(self) -> list[Pose]:
        """The solutions of an unbatched problem, a list of ``num_solutions`` poses."""
        if self.num_solutions.ndim:
            raise ValueError(
                "to_list needs an unbatched problem; got num_solutions of shape "
                f"{self.num_solutions.shape} (index cam_from_world with valid instead)"
            )
        return [self.cam_from_world[i] for i in range(int(self.num_solutions))]

    def __repr__(self) -> str:
        if self.num_solutions.ndim:
            return f"PoseSolutions(shape={self.num_solutions.shape}, max={self.valid.shape[-1]})"
        return f"PoseSolutions(num_solutions={int(self.num_solutions)})"


def check_correspondences(
    solver: str,
    rays_cam: Any,
    points_world: Any,
    *,
    exact: int | None = None,
    minimum: int | None = None,
    batched: bool = False,
    check_finite: bool = True,
):
    """Validate rays and points: NumPy float64 arrays, unit rays, the count the solver needs.

    Raises the one-format ValueError for shapes, mismatched N and NaN, and
    ``"p3p needs exactly 3 correspondences; got 4"`` for a wrong count.
    """
    spec = "(..., N, 3)" if batched else "(N, 3)"
    _, (rays, points), sizes = as_float_arrays(
        {"rays_cam": (rays_cam, spec), "points_world": (points_world, spec)},
        check_finite=check_finite,
        xp=_backend.numpy_xp,
    )
    n = sizes["N"]
    if exact is not None and n != exact:
        raise ValueError(f"{solver} needs exactly {exact} correspondences; got {n}")
    if minimum is not None and n < minimum:
        raise ValueError(f"{solver} needs at least {minimum} correspondences; got {n}")
    rays = np.asarray(rays, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    norms = np.linalg.norm(rays, axis=-1)
    zero = int(np.count_nonzero(norms == 0))
    if zero:
        raise ValueError(f"rays_cam must be nonzero directions; got {zero} zero vectors")
    return rays / norms[..., None], points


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


def tangent_bases(rays: np.ndarray) -> np.ndarray:
    """Two unit vectors orthogonal to each unit ray and to each other, shape (..., N, 2, 3).

    ``(b1, b2, ray)`` is a right-handed orthonormal frame, from the
    branch-free formula of Duff et al. ("Building an Orthonormal Basis,
    Revisited", JCGT 6(1), 2017), continuous except across z = 0 and exact
    to rounding for every unit ray. A point ``X`` lies on the ray's line
    exactly when ``b1 . X = b2 . X = 0``; ``(b1 . X, b2 . X) / (ray . X)`` is
    where ``X`` meets the plane tangent to the unit sphere at the ray, in
    that basis (the normalized image plane when the ray is the optical axis).
    """
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    sign = np.where(z >= 0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    out = np.empty(rays.shape[:-1] + (2, 3))
    out[..., 0, 0] = 1.0 + sign * x * x * a
    out[..., 0, 1] = sign * b
    out[..., 0, 2] = -sign * x
    out[..., 1, 0] = b
    out[..., 1, 1] = sign + y * y * a
    out[..., 1, 2] = -y
    return out


def pose_features(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Features that turn ``rows_i @ (R x_i + t)`` into one matrix product over poses.

    With ``theta`` the row-major entries of ``[R | t]`` (12 numbers,
    :func:`theta`), the a-th row of ``rows_i`` (N, A, 3) dotted with
    ``R x_i + t`` is ``theta @ F[:, a, i]``, with ``F[4 j + k, a, i] =
    rows_i[a, j] x_i[k]`` (k < 3) and ``F[4 j + 3, a, i] = rows_i[a, j]``. So C
    poses are scored on N points by one (C, 12) x (12, A N) product, which
    BLAS computes at full speed, instead of C transforms of N points.

    Returns ``F`` of shape (12, A, N).
    """
    n, a = rows.shape[0], rows.shape[1]
    features = np.empty((12, a, n))
    rows_t = rows.transpose(2, 1, 0)  # (3, A, N)
    for j in range(3):
        for k in range(3):
            features[4 * j + k] = rows_t[j] * points[:, k]
        features[4 * j + 3] = rows_t[j]
    return features


def theta(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The row-major entries of ``[R | t]`` for poses (..., 3, 3) and (..., 3): (..., 12)."""
    matrix = np.concatenate([rotation, translation[..., None]], axis=-1)
    return matrix.reshape(rotation.shape[:-2] + (12,))


def angular_errors(rays: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Angle (radians) between each unit ray and the direction of its camera-frame point."""
    cross = np.linalg.norm(np.cross(rays, points_cam), axis=-1)
    return np.arctan2(cross, np.sum(rays * points_cam, axis=-1))


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values * values)))


def apply(rotation: np.ndarray, translation: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``R @ p + t`` for row vectors (N, 3)."""
    return points @ rotation.T + translation


def procrustes(points_world: np.ndarray, points_cam: np.ndarray):
    """The rotation and translation that best map ``points_world`` onto ``points_cam``.

    Least squares over ``sum |R x_i + t - p_i|^2`` with ``det R = +1`` (Kabsch
    1976; Umeyama 1991 without the scale). Returns ``(R (3, 3), t (3,))``.
    """
    cw, cc = points_world.mean(axis=0), points_cam.mean(axis=0)
    cov = (points_cam - cc).T @ (points_world - cw)
    u, _, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rotation = u @ np.diag([1.0, 1.0, d]) @ vt
    return rotation, cc - rotation @ cw


def plane_frame(points: np.ndarray):
    """The principal frame of points (N, 3): centroid, axes (rows, by decreasing spread), spreads.

    ``axes[2]`` is the normal of the best-fitting plane; ``spreads`` are the
    singular values of the centred points divided by sqrt(N) (RMS extents).
    The axes form a right-handed frame.
    """
    centre = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centre, full_matrices=False)
    if np.linalg.det(vt) < 0:
        vt[2] = -vt[2]
    return centre, vt, s / np.sqrt(len(points))


# Shape tests on the spreads of the points, relative to the largest (RMS extents):
# below _COINCIDENT the points are one point, below _FLAT a spread is zero. 1e-9 sits far
# above float64 rounding of centred coordinates (1e-16 relative) and far below any real
# target's thickness.
_COINCIDENT = 1e-12
_FLAT = 1e-9
# Unit rays whose components all agree to this are one direction (1e-12 rad apart).
_SAME_RAY = 1e-12


def shape_of(points: np.ndarray, spreads: np.ndarray | None = None) -> str:
    """ "coincident", "collinear", "planar" or "general" for points (N, 3).

    ``spreads`` are those of :func:`plane_frame`, when already computed.
    """
    if spreads is None:
        _, _, spreads = plane_frame(points)
    scale = max(float(np.max(np.abs(points))), 1e-300)
    if spreads[0] <= _COINCIDENT * scale:
        return "coincident"
    if spreads[1] <= _FLAT * spreads[0]:
        return "collinear"
    if spreads[2] <= _FLAT * spreads[0]:
        return "planar"
    return "general"


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> Pose:
    """A ``cam_from_world`` Pose from a rotation that is orthonormal to rounding."""
    return Pose._trusted(
        np.ascontiguousarray(rotation), np.ascontiguousarray(translation), CAM_FROM_WORLD
    )


def line_errors(rays: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Sine of the angle between each ray's line and its point's direction (either side)."""
    cross = np.linalg.norm(np.cross(rays, points_cam), axis=-1)
    return cross / np.maximum(np.linalg.norm(points_cam, axis=-1), 1e-300)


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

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

from camgeo import _backend, _compiled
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
    The axes form a right-handed frame, with signs that do not depend on the
    SVD's: ``axes[0]`` and ``axes[1]`` have their largest-magnitude component
    positive, ``axes[2]`` is their cross product (``cpp/pose/pnp_common.cpp``
    computes the same frame, and EPnP's control points depend on the signs).
    """
    centre = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centre, full_matrices=False)
    for j in range(2):
        if vt[j, np.argmax(np.abs(vt[j]))] < 0:
            vt[j] = -vt[j]
    vt[2] = np.cross(vt[0], vt[1])
    return centre, vt, s / np.sqrt(len(points))


# Shape tests on the spreads of the points, relative to the largest (RMS extents):
# below _COINCIDENT the points are one point, below _FLAT a spread is zero. 1e-9 sits far
# above float64 rounding of centred coordinates (1e-16 relative) and far below any real
# target's thickness.
_COINCIDENT = 1e-12
_FLAT = 1e-9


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


# The reason texts of camgeo::PnPStatus (cpp/pose/pnp_solvers.h), by status; "{shape}" and
# "{behind}", "{n}" are filled in, and the coincident / collinear texts end per solver.
_STATUS_COINCIDENT, _STATUS_COLLINEAR, _STATUS_BEHIND = 1, 2, 6
_REASONS = {
    3: "the world points are coplanar (use ippe or epnp): the DLT needs depth",
    4: "the world points are not coplanar (use epnp): IPPE needs a plane",
    5: "every ray has the same direction: the pose is not determined",
    _STATUS_BEHIND: "{behind} of {n} points lie behind the camera under the best-fitting pose",
    7: "the DLT system is rank deficient: the pose is not unique",
    8: "the rays spread over the whole sphere: no image plane sees them all",
    9: "the rays spread over more than a hemisphere: no image plane sees them all",
    10: "the plane-to-image homography is degenerate",
    11: "the corners' image is degenerate (three of them on one line)",
}
_SHAPE_ENDINGS = {
    "epnp": "the pose is not determined",
    "dlt": "the DLT needs depth",
    "ippe": "IPPE needs a plane",
}


def solver_reason(method: str, status: int, count: int, n: int) -> str:
    """The reason text of a compiled solver's failure (camgeo::PnPStatus ``status``) on n points."""
    if status in (_STATUS_COINCIDENT, _STATUS_COLLINEAR):
        shape = "coincident" if status == _STATUS_COINCIDENT else "collinear"
        return f"the world points are {shape}: {_SHAPE_ENDINGS[method]}"
    return _REASONS[status].format(behind=count, n=n)


def solve_compiled(
    method: str, rays: np.ndarray, points: np.ndarray, square_length: float = 0.0
) -> PnPResult:
    """One call of ``camgeo._core.pose.solve_pnp`` on checked unit rays and points (N, 3).

    ``method`` is "epnp", "ippe", "ippe_square" (the points are its corners) or
    "dlt"; the status becomes the reason text of the solver, the candidates
    ``Pose``s (IPPE keeps both as ``candidates``).
    """
    status, count, rotations, translations, errors = _compiled.core("pose").solve_pnp(
        method, np.ascontiguousarray(rays), np.ascontiguousarray(points), float(square_length)
    )
    if status:
        return PnPResult(None, False, solver_reason(method, status, count, len(points)))
    if not method.startswith("ippe"):
        return PnPResult(make_pose(rotations[0], translations[0]), True, "", float(errors[0]))
    poses = tuple(make_pose(r, t) for r, t in zip(rotations, translations, strict=True))
    errors = tuple(float(e) for e in errors)
    return PnPResult(poses[0], True, "", errors[0], poses, errors)

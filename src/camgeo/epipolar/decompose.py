"""Closed-form decompositions: essential matrix to poses, homography to (R, t, n) candidates.

Clean-data maths (no RANSAC): ``essential_from_pose``, ``fundamental_from_essential``,
``poses_from_essential`` (the four candidates) and ``decompose_homography``
(up to four ``(cam2_from_cam1, normal_cam1)`` candidates, filtered by
visibility). The relative pose is always ``cam2_from_cam1``:
``X_cam2 = R X_cam1 + t``, and ``E = [t]_x R`` so that ``y2^T E y1 = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays
from camgeo.lie import so3
from camgeo.lie.se3 import Pose

__all__ = [
    "essential_from_pose",
    "fundamental_from_essential",
    "poses_from_essential",
    "HomographyDecomposition",
    "decompose_homography",
]

CAM2_FROM_CAM1 = ("cam2", "cam1")


def _np(value):
    return _backend.to_numpy(value).astype(np.float64)


def essential_from_pose(cam2_from_cam1: Pose) -> np.ndarray:
    """The essential matrix ``E = [t]_x R`` (..., 3, 3) of a relative pose ``cam2_from_cam1``.

    ``y2^T E y1 = 0`` for rays ``y1`` (camera 1) and ``y2`` (camera 2) of one
    point. Not normalized: its scale is that of the translation.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.lie import Pose
    >>> essential_from_pose(Pose(np.eye(3), [1.0, 0.0, 0.0])) + 0.0
    array([[ 0.,  0.,  0.],
           [ 0.,  0., -1.],
           [ 0.,  1.,  0.]])
    """
    if not isinstance(cam2_from_cam1, Pose):
        raise TypeError(f"cam2_from_cam1 must be a Pose; got {type(cam2_from_cam1).__name__}")
    return so3.hat(_np(cam2_from_cam1.translation)) @ _np(cam2_from_cam1.rotation)


def fundamental_from_essential(essential: Any, K1: Any, K2: Any) -> np.ndarray:
    """``F = K2^-T E K1^-1`` (..., 3, 3), unit Frobenius norm, for pinhole intrinsics.

    Examples
    --------
    >>> import numpy as np
    >>> K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    >>> E = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    >>> F = fundamental_from_essential(E, K, K)
    >>> bool(abs(np.array([330.0, 250, 1]) @ F @ np.array([100.0, 250, 1])) < 1e-12)
    True
    """
    xp = _backend.numpy_xp
    _, (e, k1, k2), _ = as_float_arrays(
        {
            "essential": (essential, "(..., 3, 3)"),
            "K1": (K1, "(..., 3, 3)"),
            "K2": (K2, "(..., 3, 3)"),
        },
        xp=xp,
    )
    f = (
        np.swapaxes(np.linalg.inv(np.asarray(k2)), -1, -2)
        @ np.asarray(e)
        @ np.linalg.inv(np.asarray(k1))
    )
    return f / np.linalg.norm(f, axis=(-2, -1), keepdims=True)


def poses_from_essential(essential: Any) -> Pose:
    """The four relative poses ``cam2_from_cam1`` of an essential matrix, shape (4,).

    ``(R1, t), (R1, -t), (R2, t), (R2, -t)`` with ``R1 = U W V^T``,
    ``R2 = U W^T V^T`` and ``t = U[:, 2]`` of unit norm (Hartley & Zisserman,
    result 9.19). The translation's scale is unknown: it is returned with
    norm 1. Cheirality (points in front of both cameras) picks one:
    :func:`camgeo.epipolar.recover_relative_pose`.

    Examples
    --------
    >>> import numpy as np
    >>> poses = poses_from_essential(np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]]))
    >>> poses.shape, np.round(np.abs(poses.translation[:, 0]), 12)
    ((4,), array([1., 1., 1., 1.]))
    """
    _, (e,), _ = as_float_arrays({"essential": (essential, "(3, 3)")}, xp=_backend.numpy_xp)
    u, _, vt = np.linalg.svd(np.asarray(e, dtype=np.float64))
    if np.linalg.det(u) < 0:
        u = -u
    if np.linalg.det(vt) < 0:
        vt = -vt
    w = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    r1, r2 = u @ w @ vt, u @ w.T @ vt
    t = u[:, 2]
    rotations = np.stack([r1, r1, r2, r2])
    translations = np.stack([t, -t, t, -t])
    return Pose._trusted(rotations, translations, CAM2_FROM_CAM1)


@dataclass(frozen=True, repr=False)
class HomographyDecomposition:
    """Candidates ``(cam2_from_cam1, normal_cam1)`` of a calibrated homography.

    Attributes
    ----------
    cams2_from_cam1 : Pose, shape (K,)
        Relative poses; the translation is ``t / d`` (in units of the plane's
        distance ``d`` from camera 1).
    normals_cam1 : ndarray, shape (K, 3)
        Unit plane normals in camera 1, the plane ``n . X_cam1 = d``.
    num_solutions : int
        K, 0 to 4 (1 for a pure rotation, whose normal is undefined: zeros).
    """

    cams2_from_cam1: Pose
    normals_cam1: np.ndarray
    num_solutions: int

    def __repr__(self) -> str:
        return f"HomographyDecomposition(num_solutions={self.num_solutions})"


def decompose_homography(
    homography: Any,
    K1: Any,
    K2: Any | None = None,
    *,
    pixels1: Any = None,
    pixels2: Any = None,
) -> HomographyDecomposition:
    """Decompose ``H`` (pixels of image 1 to image 2) into rotations, translations, plane normals.

    Parameters
    ----------
    homography : array_like, shape (3, 3)
        ``img2_from_img1``: ``x2 ~ H x1`` for pixels on the plane.
    K1, K2 : array_like, shape (3, 3)
        Pinhole intrinsics (``K2`` defaults to ``K1``).
    pixels1, pixels2 : array_like, shape (N, 2), optional
        Correspondences on the plane (the homography's inliers). With them,
        the sign of ``H`` is fixed by ``x2^T H x1 > 0`` and only the
        candidates that put every point in front of both cameras are kept
        (OpenCV's ``filterHomographyDecompByVisibleRefpoints`` does the same):
        usually 2 remain. Without them, all four are returned.

    Returns
    -------
    HomographyDecomposition
        ``H_cal = K2^-1 H K1 ~ R + (t / d) n^T``.

    Notes
    -----
    Ma, Soatto, Kosecka & Sastry, *An Invitation to 3-D Vision*, sec. 5.3.3:
    ``H_cal`` is scaled to a second singular value of 1; from the
    eigenvectors ``v1, v2, v3`` of ``H^T H`` (eigenvalues ``s1 >= 1 >= s3``)
    ``u1,2 = (sqrt(1 - s3) v1 +- sqrt(s1 - 1) v3) / sqrt(s1 - s3)`` give the two
    solutions ``R = [H v2, H u, H v2 x H u] [v2, u, v2 x u]^T``,
    ``n = v2 x u``, ``t/d = (H - R) n``, and their twins ``(R, -t, -n)``.

    Examples
    --------
    >>> import numpy as np
    >>> K = np.diag([500.0, 500.0, 1.0])
    >>> n, t = np.array([0.0, 0.0, 1.0]), np.array([0.2, 0.0, 0.0])  # plane z = 1
    >>> H = K @ (np.eye(3) + np.outer(t, n)) @ np.linalg.inv(K)
    >>> result = decompose_homography(H, K)
    >>> result.num_solutions
    4
    >>> bool(np.min(np.linalg.norm(result.cams2_from_cam1.translation - t, axis=1)) < 1e-9)
    True
    """
    xp = _backend.numpy_xp
    K2 = K1 if K2 is None else K2
    _, (h, k1, k2), _ = as_float_arrays(
        {"homography": (homography, "(3, 3)"), "K1": (K1, "(3, 3)"), "K2": (K2, "(3, 3)")},
        xp=xp,
    )
    h, k1, k2 = (np.asarray(a, dtype=np.float64) for a in (h, k1, k2))
    hc = np.linalg.inv(k2) @ h @ k1
    sv = np.linalg.svd(hc, compute_uv=False)
    if not sv[1] > 0:
        empty = Pose._trusted(np.zeros((0, 3, 3)), np.zeros((0, 3)), CAM2_FROM_CAM1)
        return HomographyDecomposition(empty, np.zeros((0, 3)), 0)
    hc = hc / sv[1]
    rays1 = rays2 = None
    if pixels1 is not None and pixels2 is not None:
        _, (p1, p2), _ = as_float_arrays(
            {"pixels1": (pixels1, "(N, 2)"), "pixels2": (pixels2, "(N, 2)")}, xp=xp
        )
        ones = np.ones((len(p1), 1))
        rays1 = np.concatenate([np.asarray(p1), ones], 1) @ np.linalg.inv(k1).T
        rays2 = np.concatenate([np.asarray(p2), ones], 1) @ np.linalg.inv(k2).T
        if np.sum(np.einsum("ni,ij,nj->n", rays2, hc, rays1)) < 0:
            hc = -hc
    elif np.linalg.det(hc) < 0:
        hc = -hc
    eigenvalues, v = np.linalg.eigh(hc.T @ hc)
    s3, _, s1 = eigenvalues
    v3, v2, v1 = v[:, 0], v[:, 1], v[:, 2]
    # A pure rotation: H^T H = I up to rounding; one solution, no plane.
    if s1 - s3 < 1e-12:
        u, _, vt = np.linalg.svd(hc)
        rotation = u @ vt
        pose = Pose._trusted(rotation[None], np.zeros((1, 3)), CAM2_FROM_CAM1)
        return HomographyDecomposition(pose, np.zeros((1, 3)), 1)
    a, b, c = np.sqrt(max(1.0 - s3, 0.0)), np.sqrt(max(s1 - 1.0, 0.0)), np.sqrt(s1 - s3)
    rotations, translations, normals = [], [], []
    for u in ((a * v1 + b * v3) / c, (a * v1 - b * v3) / c):
        big_u = np.stack([v2, u, np.cross(v2, u)], axis=1)
        hv2, hu = hc @ v2, hc @ u
        big_w = np.stack([hv2, hu, np.cross(hv2, hu)], axis=1)
        rotation = big_w @ big_u.T
        normal = np.cross(v2, u)
        translation = (hc - rotation) @ normal
        for sign in (1.0, -1.0):
            rotations.append(rotation)
            translations.append(sign * translation)
            normals.append(sign * normal)
    rotations, translations, normals = (
        np.stack(rotations),
        np.stack(translations),
        np.stack(normals),
    )
    if rays1 is not None:
        # Depth along ray 1 of the plane n . X = 1 is 1 / (n . y1); in camera 2,
        # X2 = R X1 + t, and y2 . X2 > 0 puts it in front.
        keep = []
        for rotation, translation, normal in zip(rotations, translations, normals, strict=True):
            along = rays1 @ normal
            with np.errstate(divide="ignore"):
                depth1 = 1.0 / along
            points2 = (rays1 * depth1[:, None]) @ rotation.T + translation
            keep.append(bool(np.all(along > 0) and np.all(np.sum(points2 * rays2, 1) > 0)))
        keep = np.array(keep)
        rotations, translations, normals = rotations[keep], translations[keep], normals[keep]
    pose = Pose._trusted(rotations, translations, CAM2_FROM_CAM1)
    return HomographyDecomposition(pose, normals, len(rotations))

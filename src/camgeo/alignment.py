"""Similarity alignment of point sets and of camera trajectories (Umeyama).

A reconstruction from images alone has a free gauge (where the world frame
sits) and, from a single camera, a free scale. To compare it with the truth,
find the similarity ``p_dst = scale * R @ p_src + t`` that best maps one onto
the other, then measure what is left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays
from camgeo.lie.se3 import Pose

__all__ = ["SimilarityAlignment", "align_points", "align_camera_centers"]


@dataclass(frozen=True, repr=False)
class SimilarityAlignment:
    """The similarity ``dst_from_src``: ``p_dst = scale * rotation @ p_src + translation``.

    Attributes
    ----------
    dst_from_src : Pose
        Its rotation and translation (the translation already includes the scale).
    scale : float
        1.0 when the alignment was rigid (``with_scale=False``).
    rms_error : float
        Root-mean-square distance between the aligned source and the target,
        in the target's length unit.
    success : bool
        False when the points do not determine a rotation (all on a line or
        at one place); the pose is then the best translation-only alignment.
    reason : str
        Why it failed, empty on success.
    """

    dst_from_src: Pose
    scale: float
    rms_error: float
    success: bool
    reason: str = ""

    def apply(self, points_src):
        """Map points (..., N, 3) from the source frame into the target frame."""
        return self.scale * self.dst_from_src.rotate(points_src) + self.dst_from_src.translation

    def apply_to_poses(self, cams_from_src: Pose) -> Pose:
        """Re-express camera extrinsics ``cam_from_src`` as ``cam_from_dst`` (scale included).

        With ``p_dst = s R p_src + t``, a camera's frame scales with the
        scene: ``p_cam' = s p_cam``, so ``cam_from_dst`` has rotation
        ``R_cam R^T`` and translation ``s t_cam - R_cam R^T t``.
        """
        rotation = self.dst_from_src.rotation
        cam_rotation = _backend.to_numpy(cams_from_src.rotation) @ rotation.T
        cam_translation = self.scale * _backend.to_numpy(cams_from_src.translation) - (
            cam_rotation @ self.dst_from_src.translation
        )
        frames = None
        if cams_from_src.frames is not None and self.dst_from_src.frames is not None:
            frames = (cams_from_src.frames[0], self.dst_from_src.frames[0])
        return Pose(cam_rotation, cam_translation, frames=frames, assume_valid=True)

    def __repr__(self) -> str:
        fit = f"scale={self.scale:.6g}, rms_error={self.rms_error:.3g}"
        status = "success" if self.success else f"failed: {self.reason}"
        return f"SimilarityAlignment({fit}, {status}, dst_from_src={self.dst_from_src!r})"


def align_points(
    points_src,
    points_dst,
    *,
    with_scale: bool = True,
    weights=None,
    frames: tuple[str, str] | None = None,
) -> SimilarityAlignment:
    """The similarity that best maps ``points_src`` onto ``points_dst`` (least squares).

    Parameters
    ----------
    points_src, points_dst : array_like, shape (N, 3)
        Corresponding points, N >= 3 (NumPy, lists or tensors; computed in float64).
    with_scale : bool
        Estimate a scale too (a similarity); False gives the best rigid motion.
    weights : array_like, shape (N,), optional
        Non-negative weight per correspondence.
    frames : (str, str), optional
        ``(dst, src)`` names for the returned pose.

    Returns
    -------
    SimilarityAlignment
        ``success=False`` with a reason when the points are collinear or
        coincide, so that the rotation is not determined.

    Notes
    -----
    Umeyama, "Least-squares estimation of transformation parameters between
    two point patterns", TPAMI 1991: with centred points and
    ``Sigma = dst_c^T W src_c``, ``U D V^T = svd(Sigma)``, ``S = diag(1, 1,
    sign(det U det V))``: ``R = U S V^T``, ``scale = tr(D S) / var(src)``,
    ``t = mean_dst - scale R mean_src``.

    Examples
    --------
    >>> import numpy as np
    >>> src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> dst = 2.0 * src + [1.0, 2.0, 3.0]
    >>> alignment = align_points(src, dst)
    >>> round(alignment.scale, 12), alignment.dst_from_src.translation.round(12)
    (2.0, array([1., 2., 3.]))
    """
    args = {"points_src": (points_src, "(N, 3)"), "points_dst": (points_dst, "(N, 3)")}
    if weights is not None:
        args["weights"] = (weights, "(N,)")
    _, arrays, _ = as_float_arrays(args, min_sizes={"N": 3}, xp=_backend.numpy_xp)
    src, dst = arrays[0], arrays[1]
    w = arrays[2] if weights is not None else np.ones(len(src))
    if np.any(w < 0) or not np.any(w > 0):
        raise ValueError("weights must be non-negative with at least one > 0; got other values")
    w = w / w.sum()
    mean_src, mean_dst = w @ src, w @ dst
    src_c, dst_c = src - mean_src, dst - mean_dst
    var_src = float(w @ np.einsum("ij,ij->i", src_c, src_c))
    sigma = (dst_c * w[:, None]).T @ src_c
    u, d, vt = np.linalg.svd(sigma)
    # The rotation is determined when the source spans at least a plane: two
    # non-zero singular values. Relative threshold: well above rounding noise
    # of a well-scaled problem (1e-16 relative) and below real flat scenes.
    success, reason = True, ""
    if var_src <= 0 or d[1] <= 1e-10 * max(d[0], np.finfo(float).tiny):
        success = False
        reason = "the points are collinear or coincide: the rotation is not determined"
    sign = np.ones(3)
    sign[2] = np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0
    rotation = (u * sign) @ vt if success else np.eye(3)
    scale = float((d * sign).sum() / var_src) if (with_scale and success) else 1.0
    translation = mean_dst - scale * rotation @ mean_src
    residual = dst - (scale * src @ rotation.T + translation)
    rms = float(np.sqrt(w @ np.einsum("ij,ij->i", residual, residual)))
    pose = Pose(rotation, translation, frames=frames, assume_valid=True)
    return SimilarityAlignment(pose, scale, rms, success, reason)


def align_camera_centers(
    cams_from_world_src: Pose,
    cams_from_world_dst: Pose,
    *,
    with_scale: bool = True,
) -> SimilarityAlignment:
    """The similarity that maps one trajectory's camera centres onto another's.

    Parameters
    ----------
    cams_from_world_src, cams_from_world_dst : Pose, shape (N,)
        The extrinsics of the same N >= 3 cameras in two reconstructions
        (e.g. estimated and true); the centres are ``-R^T t``.

    Returns
    -------
    SimilarityAlignment
        ``dst_world_from_src_world``; use :meth:`SimilarityAlignment.apply_to_poses`
        to bring the source cameras into the target's frame before comparing.
    """
    for name, poses in (
        ("cams_from_world_src", cams_from_world_src),
        ("cams_from_world_dst", cams_from_world_dst),
    ):
        if not isinstance(poses, Pose):
            raise TypeError(f"{name} must be a Pose; got {type(poses).__name__}")
    centers_src = cams_from_world_src.inverse().translation
    centers_dst = cams_from_world_dst.inverse().translation
    return align_points(
        _backend.to_numpy(centers_src), _backend.to_numpy(centers_dst), with_scale=with_scale
    )

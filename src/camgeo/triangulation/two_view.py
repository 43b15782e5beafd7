"""Two-view triangulation on unprojected rays: linear (DLT on rays) and midpoint.

Both work on rays of any camera model (unit bearings from ``unproject``),
take the relative pose ``cam2_from_cam1`` (``X_cam2 = R X_cam1 + t``) and
return points in camera 1's frame with a validity mask (the points come from
the compiled kernel of :func:`~camgeo.triangulation.triangulate_points`): a point is valid
when it lies in front of both cameras along its rays (positive depth
``y . X``, which also holds for fisheye rays that point sideways) and the
two rays are not parallel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import as_float_arrays, check_choice
from camgeo.lie.se3 import Pose

__all__ = ["triangulate_two_view"]

# Rays whose directions (as seen from camera 1) have |sin angle| below this are parallel:
# the point is at infinity (or the baseline is zero) and its position is undefined.
_PARALLEL_SIN = 1e-12


def triangulate_two_view(
    rays1: Any,
    rays2: Any,
    cam2_from_cam1: Pose,
    *,
    method: str = "linear",
    check_finite: bool = True,
):
    """Triangulate N points from their rays in two cameras.

    Parameters
    ----------
    rays1 : array_like, shape (N, 3)
        Rays in camera 1's frame (x right, y down, z forward), nonzero.
    rays2 : array_like, shape (N, 3)
        The corresponding rays in camera 2's frame.
    cam2_from_cam1 : Pose
        The relative pose; the points come out in its length unit (unit
        baseline for a pose from :func:`camgeo.epipolar.recover_relative_pose`).
    method : {"linear", "midpoint"}
        ``"linear"``: the homogeneous least squares of ``y_k x (P_k X) = 0``
        (Hartley & Zisserman sec. 12.2, on unit rays instead of pixels, in a
        frame centred between the cameras and scaled by the baseline);
        ``"midpoint"``: the midpoint of the shortest segment between the two
        rays (sec. 12.5's midpoint method).

    Returns
    -------
    points_cam1 : ndarray, shape (N, 3)
        The points in camera 1's frame; 0 where ``valid`` is False.
    valid : ndarray of bool, shape (N,)
        In front of both cameras, rays not parallel, finite.

    Raises
    ------
    ValueError
        Wrong shapes, different N, non-finite values, an unknown method.

    Examples
    --------
    >>> import numpy as np
    >>> from camgeo.lie import Pose
    >>> cam2_from_cam1 = Pose(np.eye(3), [-1.0, 0.0, 0.0])   # camera 2 one unit to the right
    >>> point = np.array([[0.5, 0.2, 4.0]])
    >>> points, valid = triangulate_two_view(point, point - [1.0, 0, 0], cam2_from_cam1)
    >>> np.round(points, 12) + 0.0, valid
    (array([[0.5, 0.2, 4. ]]), array([ True]))
    """
    check_choice("method", method, ("linear", "midpoint"))
    y1, y2, rotation, translation = ray_pairs_and_pose(
        rays1, rays2, cam2_from_cam1, check_finite=check_finite
    )
    return triangulate_rays(y1, y2, rotation, translation, method)


def ray_pairs_and_pose(rays1, rays2, cam2_from_cam1, *, min_pairs=None, check_finite=True):
    """The checked arguments of a two-view function on rays: ``(y1, y2, rotation, translation)``.

    ``y1, y2`` (N, 3) float64 NumPy (N >= ``min_pairs`` where given); the single pose
    ``cam2_from_cam1`` as its rotation (3, 3) and translation (3,), float64 NumPy.

    Raises
    ------
    TypeError
        If ``cam2_from_cam1`` is not a Pose.
    ValueError
        Wrong shapes, different N, too few pairs, non-finite values, a batch of poses.
    """
    if not isinstance(cam2_from_cam1, Pose):
        raise TypeError(f"cam2_from_cam1 must be a Pose; got {type(cam2_from_cam1).__name__}")
    _, (y1, y2), _ = as_float_arrays(
        {"rays1": (rays1, "(N, 3)"), "rays2": (rays2, "(N, 3)")},
        check_finite=check_finite,
        min_sizes=None if min_pairs is None else {"N": min_pairs},
        xp=_backend.numpy_xp,
    )
    y1, y2 = np.asarray(y1, dtype=np.float64), np.asarray(y2, dtype=np.float64)
    rotation = _backend.to_numpy(cam2_from_cam1.rotation).astype(np.float64)
    translation = _backend.to_numpy(cam2_from_cam1.translation).astype(np.float64)
    if rotation.shape != (3, 3):
        raise ValueError(f"cam2_from_cam1 must be a single Pose; got shape {rotation.shape[:-2]}")
    return y1, y2, rotation, translation


def triangulate_rays(y1, y2, rotation, translation, method="linear"):
    """The unchecked kernel of :func:`triangulate_two_view` (NumPy arrays, one pose).

    The points come from the compiled kernel of :func:`~camgeo.triangulation.triangulate_points`
    (camera 1 as the world, camera 2 at ``cam2_from_cam1``), assembled here inside
    ``_compiled.references()``, else in one compiled call.
    """
    y1, y2 = np.ascontiguousarray(y1, np.float64), np.ascontiguousarray(y2, np.float64)
    rotation = np.ascontiguousarray(rotation, np.float64)
    translation = np.ascontiguousarray(translation, np.float64)
    kernels = _compiled.fast.triangulation
    if kernels is not None:  # the steps below in one call (triangulation/two_view_rays.h)
        code = kernels.METHOD_MIDPOINT if method == "midpoint" else kernels.METHOD_LINEAR
        return kernels.triangulate_two_view_rays(y1, y2, rotation, translation, code)
    kernels = _compiled.core("triangulation")
    n = len(y1)
    rotations = np.stack([np.eye(3), rotation])
    centres = np.stack([np.zeros(3), -rotation.T @ translation])
    rays = np.concatenate([y1, y2])
    image_idx = np.repeat(np.array([0, 1], dtype=np.int64), n)
    order = np.stack([np.arange(n), np.arange(n, 2 * n)], axis=1).reshape(-1)
    offsets = np.arange(0, 2 * n + 1, 2, dtype=np.int64)
    code = kernels.METHOD_MIDPOINT if method == "midpoint" else kernels.METHOD_LINEAR
    points, _ = kernels.triangulate(
        rays,
        np.ones(2 * n, dtype=bool),
        image_idx,
        order,
        offsets,
        rotations,
        centres,
        np.ones((2, 2)),
        code,
    )
    valid = kernels.two_view_valid(points, y1, y2, rotation, translation, _PARALLEL_SIN)
    points[~valid] = 0.0
    return points, valid

"""Virtual cameras over a ground plane: a bird's-eye view, by rotation or by a plane homography.

Lives here: :func:`top_down_camera` (a pinhole camera at the source camera's centre
looking straight down, whose image is a metric map of the plane) and
:func:`ground_plane_homography` (the homography from an undistorted pinhole image to the
same map). ``plane_from_world`` puts the plane at ``z = 0``; the map covers ``extent`` at
``pixels_per_meter``, north up. Undistortion maps live in ``undistort.py``.

See docs/cameras.md, "Virtual cameras over a ground plane".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from camgeo import _backend
from camgeo._validation import check_real
from camgeo.camera.camera import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie.se3 import Pose

__all__ = ["GroundPlaneMap", "ground_plane_homography", "top_down_camera"]

# The camera centre must lie off the plane by more than this many rounding units of
# its coordinates: on the plane, the plane's image is a line and the homography singular.
_PLANE_ROUNDING_UNITS = 64.0


class GroundPlaneMap(NamedTuple):
    """The metric top-down map of a plane and the homography that fills it.

    ``map_from_img`` (3, 3) maps homogeneous pixels of the (undistorted
    pinhole) camera's image to map pixels: the ``dst_from_src`` of
    :func:`~camgeo.imaging.warp_image_inverse`, scaled so that its last entry
    is 1. ``map_size`` is the map's ``(width, height)``. ``map_from_plane``
    (3, 3) maps plane coordinates ``(x, y, 1)`` to map pixels (an affine map).
    ``in_front`` (height, width) bool: the plane point of each map pixel lies
    in front of the camera (``z > 0`` in its frame); elsewhere the homography
    still maps it, to the point-mirrored pixel of a point behind the camera,
    and the warp shows content that is not there.
    """

    map_from_img: np.ndarray
    map_from_plane: np.ndarray
    map_size: tuple[int, int]
    in_front: np.ndarray


def _check_map(pixels_per_meter: Any, extent: Any):
    """(ppm, (x_min, x_max, y_min, y_max), (width, height), map_from_plane)."""
    ppm = check_real("pixels_per_meter", pixels_per_meter)
    if ppm <= 0:
        raise ValueError(f"pixels_per_meter must be > 0; got {ppm:g}")
    if isinstance(extent, str | bytes) or not hasattr(extent, "__len__") or len(extent) != 4:
        raise TypeError(f"extent must be (x_min, x_max, y_min, y_max); got {extent!r}")
    x_min, x_max, y_min, y_max = (
        check_real(f"extent[{i}]", value) for i, value in enumerate(extent)
    )
    if not (x_max > x_min and y_max > y_min):
        raise ValueError(
            f"extent must have x_max > x_min and y_max > y_min; got {(x_min, x_max, y_min, y_max)}"
        )
    width = math.floor((x_max - x_min) * ppm + 0.5)
    height = math.floor((y_max - y_min) * ppm + 0.5)
    if width < 1 or height < 1:
        raise ValueError(
            f"extent at pixels_per_meter={ppm:g} must cover at least one pixel; got "
            f"{(x_max - x_min) * ppm:g} x {(y_max - y_min) * ppm:g} pixels"
        )
    # u = (x - x_min) ppm - 0.5, v = (y_max - y) ppm - 0.5.
    map_from_plane = np.array(
        [[ppm, 0.0, -x_min * ppm - 0.5], [0.0, -ppm, y_max * ppm - 0.5], [0.0, 0.0, 1.0]]
    )
    return ppm, (x_min, x_max, y_min, y_max), (width, height), map_from_plane


def _check_camera(camera: Any) -> Camera:
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a Camera; got {type(camera).__name__}")
    if camera.shape:
        raise ValueError(f"camera must be one camera (unbatched); got shape {camera.shape}")
    return camera


def _plane_pose(plane_from_world: Any) -> Pose:
    if plane_from_world is None:
        return Pose(np.eye(3), np.zeros(3))
    if not isinstance(plane_from_world, Pose):
        raise TypeError(f"plane_from_world must be a Pose or None; got {type(plane_from_world)}")
    if plane_from_world.shape:
        raise ValueError(f"plane_from_world must be one pose; got shape {plane_from_world.shape}")
    return _numpy_pose(plane_from_world)


def _numpy_pose(pose: Pose) -> Pose:
    return Pose(
        np.asarray(_backend.to_numpy(pose.rotation), dtype=np.float64),
        np.asarray(_backend.to_numpy(pose.translation), dtype=np.float64),
        assume_valid=True,
    )


def _cam_from_plane(camera: Camera, plane_from_world: Pose) -> Pose:
    return _numpy_pose(camera.cam_from_world) @ plane_from_world.inverse()


def _height(camera: Camera, plane_from_world: Pose) -> tuple[np.ndarray, float]:
    """The camera centre in the plane frame and whether it lies off the plane (its height)."""
    cam_from_plane = _cam_from_plane(camera, plane_from_world)
    centre = -(cam_from_plane.rotation.T @ cam_from_plane.translation)
    scale = float(np.abs(centre).max()) + float(np.abs(plane_from_world.translation).max()) + 1.0
    if not abs(centre[2]) > _PLANE_ROUNDING_UNITS * np.finfo(np.float64).eps * scale:
        raise ValueError(
            "camera must lie off the plane (its centre has z = 0 in plane_from_world's frame, "
            "where the plane's image is a line)"
        )
    return centre, float(centre[2])


def top_down_camera(
    camera: Camera,
    *,
    pixels_per_meter: float,
    extent: tuple[float, float, float, float],
    plane_from_world: Pose | None = None,
) -> Camera:
    """A virtual pinhole camera at ``camera``'s centre looking straight down at the plane.

    Its image is the metric map of ``extent`` at ``pixels_per_meter`` (see
    docs/cameras.md, "Virtual cameras over a ground plane"): the plane point
    ``(x, y)`` appears at map pixel ``((x - x_min) ppm - 0.5, (y_max - y) ppm - 0.5)``. Resample any
    camera's image as it sees it with a rotation only::

        virtual = top_down_camera(camera, pixels_per_meter=20.0, extent=(-5, 5, 0, 20))
        src_cam_from_new_cam = camera.cam_from_world @ virtual.world_from_cam
        maps = undistortion_maps(camera, virtual, src_cam_from_new_cam=src_cam_from_new_cam)
        top_down = maps(image)

    Parameters
    ----------
    camera : Camera
        The source camera (any model; only its pose is used), above the plane.
    pixels_per_meter : float
        Map pixels per unit of length of the world.
    extent : (float, float, float, float)
        ``(x_min, x_max, y_min, y_max)`` of the mapped part of the plane, in
        the plane's frame. The map has ``round((x_max - x_min) ppm)`` columns
        and ``round((y_max - y_min) ppm)`` rows, starting at ``(x_min, y_max)``.
    plane_from_world : Pose, optional
        World coordinates to the plane's frame (plane ``z = 0``, ``+z``
        towards the viewer). Default: identity (the world's ``z = 0``, ``z`` up).

    Returns
    -------
    virtual : Camera
        Pinhole (no distortion, NumPy float64), ``fx = fy = ppm * height``
        (``height`` the camera's ``z`` in the plane frame), the principal
        point at the map pixel below the camera (it may lie outside the map),
        image size the map's, ``cam_from_world`` with the same centre as
        ``camera`` and axes ``x = +x``, ``y = -y``, ``z = -z`` of the plane.

    Raises
    ------
    ValueError
        If the camera is not above the plane, or the extent or scale is invalid.

    Examples
    --------
    >>> from camgeo import Pose
    >>> from camgeo.camera import create_camera
    >>> from camgeo.testing import look_at
    >>> camera = create_camera(fx=300.0, image_size=(640, 480),
    ...                        cam_from_world=look_at([0.0, 0.0, 2.0], [0.0, 5.0, 0.0]))
    >>> virtual = top_down_camera(camera, pixels_per_meter=10.0, extent=(-5.0, 5.0, 0.0, 20.0))
    >>> virtual.image_size, float(virtual.model.fx)
    ((100, 200), 20.0)
    >>> pixels, _ = virtual.project(np.array([[1.0, 3.0, 0.0]]))  # a point on the ground
    >>> pixels.round(9)
    array([[ 59.5, 169.5]])
    """
    camera = _check_camera(camera)
    ppm, (x_min, _, _, y_max), size, _ = _check_map(pixels_per_meter, extent)
    plane = _plane_pose(plane_from_world)
    centre, height = _height(camera, plane)
    if height <= 0:
        raise ValueError(
            f"camera must be above the plane (z > 0 in plane_from_world's frame) to look down "
            f"at it; got z = {height:g}"
        )
    focal = ppm * height
    cx = (centre[0] - x_min) * ppm - 0.5
    cy = (y_max - centre[1]) * ppm - 0.5
    model = PinholeModel(np.array([focal, focal, cx, cy]), num_distortion=0)
    down_from_plane = np.diag([1.0, -1.0, -1.0])
    # p_virtual = D (p_plane - centre), then through plane_from_world.
    virtual_from_plane = Pose(down_from_plane, -(down_from_plane @ centre), assume_valid=True)
    return Camera(model, virtual_from_plane @ plane, size)


def ground_plane_homography(
    camera: Camera,
    *,
    pixels_per_meter: float,
    extent: tuple[float, float, float, float],
    plane_from_world: Pose | None = None,
) -> GroundPlaneMap:
    """The homography from an undistorted pinhole image to the metric top-down map of a plane.

    For plane points ``(x, y, 0)``, a pinhole camera with ``K`` and
    ``cam_from_plane = (R, t)`` sees ``img ~ K [r1 r2 t] (x, y, 1)``; the map
    pixel is ``map_from_plane (x, y, 1)``, so ``map_from_img = map_from_plane
    @ inv(K [r1 r2 t])``. Fill the map with
    ``warp_image_inverse(image, result.map_from_img, result.map_size)``.

    Parameters
    ----------
    camera : Camera
        An undistorted pinhole camera (``PinholeModel`` without distortion
        coefficients): for a distorted camera, undistort the image first
        (:func:`~camgeo.imaging.undistort_image`) and pass the new camera,
        whose ``cam_from_world`` is the source's.
    pixels_per_meter, extent, plane_from_world
        The map, as for :func:`top_down_camera`.

    Returns
    -------
    GroundPlaneMap
        ``map_from_img`` (3, 3), ``map_from_plane`` (3, 3), ``map_size``
        ``(width, height)`` and ``in_front`` (height, width) (NumPy float64
        and bool).

    Raises
    ------
    ValueError
        If the camera is distorted or batched, its centre lies on the plane,
        or the extent or scale is invalid.

    Examples
    --------
    >>> from camgeo.camera import create_camera
    >>> from camgeo.homogeneous import apply_homography
    >>> from camgeo.testing import look_at
    >>> camera = create_camera(fx=300.0, image_size=(640, 480),
    ...                        cam_from_world=look_at([0.0, 0.0, 2.0], [0.0, 5.0, 0.0]))
    >>> ground = ground_plane_homography(camera, pixels_per_meter=10.0, extent=(-5, 5, 0, 20))
    >>> pixel, _ = camera.project(np.array([[1.0, 3.0, 0.0]]))
    >>> apply_homography(ground.map_from_img, pixel)[0].round(6), ground.map_size
    (array([[ 59.5, 169.5]]), (100, 200))
    """
    camera = _check_camera(camera)
    model = camera.model
    if not isinstance(model, PinholeModel) or model.num_distortion != 0:
        raise ValueError(
            "camera must be an undistorted pinhole camera (a homography maps the plane to "
            f"straight-line images only); got {type(model).__name__} with "
            f"{getattr(model, 'num_distortion', 4)} distortion coefficients (undistort the "
            "image first and pass the new camera)"
        )
    _, _, size, map_from_plane = _check_map(pixels_per_meter, extent)
    plane = _plane_pose(plane_from_world)
    _height(camera, plane)
    cam_from_plane = _cam_from_plane(camera, plane)
    rotation, translation = cam_from_plane.rotation, cam_from_plane.translation
    K = np.asarray(_backend.to_numpy(model.K), dtype=np.float64)
    cam_from_plane_xy1 = np.stack([rotation[:, 0], rotation[:, 1], translation], axis=-1)
    img_from_plane = K @ cam_from_plane_xy1
    map_from_img = map_from_plane @ np.linalg.inv(img_from_plane)
    map_from_img = map_from_img / map_from_img[2, 2] if map_from_img[2, 2] != 0 else map_from_img
    # In front: z_cam = (R (x, y, 0) + t)_z > 0 at each map pixel's plane point.
    width, height = size
    plane_from_map = np.linalg.inv(map_from_plane)
    us = np.arange(width, dtype=np.float64)
    vs = np.arange(height, dtype=np.float64)
    xs = plane_from_map[0, 0] * us + plane_from_map[0, 2]
    ys = plane_from_map[1, 1] * vs + plane_from_map[1, 2]
    depth = rotation[2, 0] * xs[None, :] + rotation[2, 1] * ys[:, None] + translation[2]
    return GroundPlaneMap(map_from_img, map_from_plane, size, depth > 0)

"""3D plots of cameras (as frustums) and points with matplotlib, on an Agg canvas.

:func:`plot_cameras` draws each camera as a pyramid from its centre to the
corners of its image at a chosen depth, and the points as a scatter colored
by depth or by given colors, in a 3D axes with equal scales on the three
axes; :func:`plot_reconstruction` does so for a
:class:`~camgeo.reconstruction.model.Reconstruction`. The frustum of a camera
with a known image size passes through its image corners as its model
unprojects them (distortion included); one without a size (BAL's cameras), or
whose corners do not unproject in front of it (a wide fisheye), gets a default
field of view. The axes are the world's: nothing is flipped (a world whose
y axis points down, as a camera-centred one does, looks upside down until
``ax.view_init`` turns it). Figures are created without pyplot, so nothing is
shown on screen; save them with :func:`camgeo.viz.save_figure`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_open_interval, check_positive, shape_error
from camgeo.camera.camera import Camera, as_camera_list

__all__ = ["camera_frustum", "plot_cameras", "plot_reconstruction"]

#: The ``gid`` of the collections that :func:`plot_cameras` adds (for finding them again).
FRUSTUMS_GID = "camgeo-frustums"
POINTS_GID = "camgeo-points"

# Share of the scene's extent that a frustum's depth takes by default: large
# enough to read the direction, small enough not to hide the points.
_FRUSTUM_FRACTION = 0.05
# Percentiles of the points that set the scene's extent, so that a few far
# outliers (common in sparse models) do not shrink everything else.
_EXTENT_PERCENTILES = (1.0, 99.0)
_DEFAULT_ASPECT = 4 / 3


def _numpy(value: Any) -> np.ndarray:
    return np.asarray(_backend.to_numpy(value), dtype=np.float64)


def camera_frustum(camera: Camera, depth: float, *, default_fov_deg: float = 60.0) -> np.ndarray:
    """The apex and the four image corners of a camera's frustum, in the world.

    Parameters
    ----------
    camera : Camera
        Unbatched. With an image size, the corners are the unprojections of
        the image's outer corners ``(-0.5, -0.5)``, ``(w - 0.5, -0.5)``,
        ``(w - 0.5, h - 0.5)``, ``(-0.5, h - 0.5)`` (camgeo's pixel convention).
    depth : float
        Depth of the corners along the camera's z axis (world length units), > 0.
    default_fov_deg : float
        Horizontal field of view in degrees, in (0, 180), used when the image
        size is unknown or a corner does not unproject in front of the camera;
        the aspect is the image's, else 4:3, centred on the optical axis.

    Returns
    -------
    ndarray, shape (5, 3)
        The camera centre, then the corners at top left, top right, bottom
        right, bottom left (as the image shows them), in world coordinates.

    Examples
    --------
    >>> from camgeo import create_camera
    >>> camera = create_camera(fx=320.0, image_size=(640, 480))
    >>> camera_frustum(camera, 1.0).round(3)
    array([[ 0.  ,  0.  ,  0.  ],
           [-1.  , -0.75,  1.  ],
           [ 1.  , -0.75,  1.  ],
           [ 1.  ,  0.75,  1.  ],
           [-1.  ,  0.75,  1.  ]])
    """
    if not isinstance(camera, Camera) or camera.shape != ():
        raise TypeError(f"camera must be an unbatched Camera; got {camera!r}")
    depth = check_positive("depth", depth)
    check_open_interval("default_fov_deg", default_fov_deg, 0.0, 180.0)
    corners_cam = None
    if camera.image_size is not None:
        width, height = camera.image_size
        pixels = np.array(
            [[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]]
        )
        rays, valid = camera.model.unproject(pixels)
        rays, valid = _numpy(rays), np.asarray(_backend.to_numpy(valid), dtype=bool)
        if valid.all() and np.all(rays[:, 2] > 1e-6):
            corners_cam = rays / rays[:, 2:3]
    if corners_cam is None:
        aspect = _DEFAULT_ASPECT if camera.image_size is None else width / height
        x = math.tan(math.radians(default_fov_deg) / 2)
        y = x / aspect
        corners_cam = np.array([[-x, -y, 1.0], [x, -y, 1.0], [x, y, 1.0], [-x, y, 1.0]])
    pose = camera.world_from_cam
    rotation, translation = _numpy(pose.rotation), _numpy(pose.translation)
    corners_world = (depth * corners_cam) @ rotation.T + translation
    return np.vstack([_numpy(camera.center_world)[None, :], corners_world])


def _scene_extent(centres: np.ndarray, points: np.ndarray | None) -> float:
    parts = [centres]
    if points is not None and len(points):
        low, high = np.percentile(points, _EXTENT_PERCENTILES, axis=0)
        parts.append(np.stack([low, high]))
    coordinates = np.vstack(parts)
    extent = float(np.linalg.norm(coordinates.max(axis=0) - coordinates.min(axis=0)))
    return extent if extent > 0 else 1.0


def _rgb(point_colors: Any, num_points: int) -> Any:
    """Colors for matplotlib: an (P, 3) array in [0, 1] from uint8 or floats, or as given."""
    if isinstance(point_colors, str):
        return point_colors
    colors = np.asarray(_backend.to_numpy(point_colors))
    if colors.shape != (num_points, 3):
        raise shape_error("point_colors", f"(P, 3) with P={num_points} or be a color name", colors)
    if colors.dtype.kind in "iu":
        return colors.astype(np.float64) / 255.0
    return np.clip(colors.astype(np.float64), 0.0, 1.0)


def _new_axes():
    # matplotlib loads on first use: it costs a few hundred ms
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7.0, 6.0), dpi=100)
    FigureCanvasAgg(figure)
    return figure.add_subplot(projection="3d")


def plot_cameras(
    cameras: Any,
    points_world: Any = None,
    *,
    ax: Any = None,
    point_colors: Any = None,
    frustum_size: float | None = None,
    labels: Any = None,
    camera_color: Any = "tab:red",
    point_size: float = 2.0,
    default_fov_deg: float = 60.0,
    title: str | None = None,
):
    """Draw cameras as frustums, and optionally 3D points, in a matplotlib 3D axes.

    Parameters
    ----------
    cameras : sequence of Camera, or a Camera batched over images
        The cameras to draw (``cam_from_world`` places them in the world).
    points_world : array_like, shape (P, 3), optional
        Points in the world frame.
    ax : mpl_toolkits.mplot3d.Axes3D, optional
        The axes to draw into; a new figure (Agg canvas, no window) otherwise.
    point_colors : array_like, shape (P, 3), or a color, optional
        RGB per point (integers in [0, 255] or floats in [0, 1]) or one
        matplotlib color. None colors them by depth (viridis, near is dark).
    frustum_size : float, optional
        Depth of the frustums in world units; by default 5 % of the scene's extent.
    labels : bool or sequence of str, optional
        True writes each camera's index beside it, a sequence one text per
        camera; None or False writes nothing.
    camera_color : matplotlib color
        Color of the frustums.
    point_size : float
        Marker area of the points (points squared, as ``scatter``'s ``s``).
    default_fov_deg : float
        Horizontal field of view of a camera without an image size (see
        :func:`camera_frustum`).
    title : str, optional
        Title of the axes.

    Returns
    -------
    mpl_toolkits.mplot3d.Axes3D
        The axes, with equal scales. The frustums are one ``Line3DCollection``
        (``gid="camgeo-frustums"``, 8 segments a camera), the points one
        scatter (``gid="camgeo-points"``).

    Raises
    ------
    TypeError, ValueError
        For cameras that are not Cameras, points that are not (P, 3) or not
        finite, colors of the wrong shape, labels of the wrong length, a
        ``frustum_size`` <= 0.

    Examples
    --------
    >>> from camgeo import create_camera
    >>> from camgeo.testing import look_at
    >>> eyes = np.array([[3.0, 0.0, 1.0], [0.0, 3.0, 1.0]])
    >>> cameras = [create_camera(fx=500.0, image_size=(640, 480),
    ...                          cam_from_world=look_at(eye, np.zeros(3))) for eye in eyes]
    >>> ax = plot_cameras(cameras, np.random.default_rng(0).normal(size=(50, 3)))
    >>> ax.figure.canvas.draw()  # matplotlib projects the 3D segments when it draws
    >>> [len(c.get_segments()) for c in ax.collections if c.get_gid() == "camgeo-frustums"]
    [16]

    See docs/reconstruction.md, "plot_cameras".
    """
    # matplotlib loads on first use: it costs a few hundred ms
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    cameras = as_camera_list("cameras", cameras)
    points = None
    if points_world is not None and np.size(_backend.to_numpy(points_world)) == 0:
        points_world = None  # a model without points: cameras only
    if points_world is not None:
        _, (points,), _ = as_float_arrays(
            {"points_world": (points_world, "(P, 3)")}, xp=_backend.numpy_xp
        )
        points = np.asarray(points)
    if labels is True:
        labels = [str(i) for i in range(len(cameras))]
    elif labels is False:
        labels = None
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(cameras):
            raise ValueError(
                f"labels must have one text per camera ({len(cameras)}); got {len(labels)}"
            )
    centres = np.array([_numpy(camera.center_world) for camera in cameras]).reshape(-1, 3)
    if frustum_size is None:
        frustum_size = _FRUSTUM_FRACTION * _scene_extent(centres, points)
    frustum_size = check_positive("frustum_size", frustum_size)
    if ax is None:
        ax = _new_axes()

    frustums = [
        camera_frustum(camera, frustum_size, default_fov_deg=default_fov_deg) for camera in cameras
    ]
    segments = []
    for apex, *corners in frustums:
        for k in range(4):
            segments.append([apex, corners[k]])
            segments.append([corners[k], corners[(k + 1) % 4]])
    lines = Line3DCollection(segments, colors=camera_color, linewidths=1.0)
    lines.set_gid(FRUSTUMS_GID)
    ax.add_collection3d(lines)
    shown = [centres] + [frustum for frustum in frustums]

    if points is not None and len(points):
        limits = {}
        if point_colors is None:
            colors = _depth(points, cameras, centres)
            cmap = "viridis"
            # The color range follows the bulk of the points, not a few far outliers.
            low, high = np.percentile(colors, (2.0, 98.0))
            limits = {"vmin": low, "vmax": high} if high > low else {}
        else:
            colors, cmap = _rgb(point_colors, len(points)), None
        scatter = ax.scatter(
            points[:, 0],
            points[:, 1],
            points[:, 2],
            c=colors,
            cmap=cmap,
            s=point_size,
            depthshade=False,
            linewidths=0,
            **limits,
        )
        scatter.set_gid(POINTS_GID)
        low, high = np.percentile(points, _EXTENT_PERCENTILES, axis=0)
        shown.append(np.stack([low, high]))
    if labels is not None:
        for centre, text in zip(centres, labels, strict=True):
            ax.text(*centre, str(text), fontsize=8, color=camera_color)

    _equal_aspect(ax, np.vstack(shown))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    if title is not None:
        ax.set_title(title)
    return ax


def _depth(points: np.ndarray, cameras: list[Camera], centres: np.ndarray) -> np.ndarray:
    """Distance of each point from the mean camera centre along the mean viewing direction."""
    axes = np.array([_numpy(camera.cam_from_world.rotation)[2] for camera in cameras])
    direction = axes.mean(axis=0)
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 1e-9 else axes[0]
    return (points - centres.mean(axis=0)) @ direction


def _equal_aspect(ax, coordinates: np.ndarray) -> None:
    low, high = coordinates.min(axis=0), coordinates.max(axis=0)
    centre = (low + high) / 2
    half = max(float(np.max(high - low)) / 2, 1e-9) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def plot_reconstruction(reconstruction, *, ax: Any = None, labels: Any = None, **kwargs: Any):
    """Draw a reconstruction's cameras and points (see :func:`plot_cameras`).

    Parameters
    ----------
    reconstruction : Reconstruction
        Its points are colored by its ``point_colors`` when it has them, else
        by depth (a ``point_colors`` keyword overrides either).
    ax : mpl_toolkits.mplot3d.Axes3D, optional
        As for :func:`plot_cameras`.
    labels : bool or sequence of str, optional
        True labels the cameras with the image names (their indices when the
        reconstruction has none).
    **kwargs
        Passed on to :func:`plot_cameras` (``frustum_size``, ``point_size``, ...).
        The title defaults to the counts and the RMS reprojection error.

    Returns
    -------
    mpl_toolkits.mplot3d.Axes3D
    """
    # reconstruction/__init__ loads the whole pipeline; only plot_reconstruction needs it
    from camgeo.reconstruction.model import Reconstruction

    if not isinstance(reconstruction, Reconstruction):
        raise TypeError(
            f"reconstruction must be a Reconstruction; got {type(reconstruction).__name__}"
        )
    if labels is True and reconstruction.image_names is not None:
        labels = reconstruction.image_names
    kwargs.setdefault("point_colors", reconstruction.point_colors)
    kwargs.setdefault(
        "title",
        f"{reconstruction.num_images} images, {reconstruction.num_points} points, "
        f"RMS {reconstruction.rms:.3g} px",
    )
    return plot_cameras(
        reconstruction.cameras, reconstruction.points_world, ax=ax, labels=labels, **kwargs
    )

"""Textured synthetic scenes with known geometry, rendered from seeded cameras of any model.

For the tests of matching, two-view geometry, pose estimation and warping, and for the
examples: every scene is a set of textured meshes at known poses, so each rendered pixel
comes with its exact depth, its 3D point and where it lands in another view
(:func:`textured_plane_scene`, :func:`textured_box_scene`, :func:`random_camera_poses`,
:func:`render_views`, :func:`make_rendered_scene`, :func:`transfer_pixels`).

See docs/testing.md, "Rendered scenes".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo._validation import as_rng, check_choice
from camgeo.camera.camera import Camera
from camgeo.camera.model import CameraModel
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.render.mesh import Mesh, box, plane
from camgeo.render.raster import Rendering, render_scene
from camgeo.render.textures import random_texture
from camgeo.testing.scenes import look_at

__all__ = [
    "TexturedScene",
    "RenderedView",
    "RenderedScene",
    "textured_plane_scene",
    "textured_box_scene",
    "random_camera_poses",
    "render_views",
    "make_rendered_scene",
    "transfer_pixels",
]

#: Turns an object whose front faces -z (``plane``) to face +z, up in a z-up world.
_FACE_UP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class TexturedScene:
    """Textured meshes at known poses in a world with z up.

    Attributes
    ----------
    objects : tuple of (Mesh, Pose)
        Each mesh with its ``world_from_object``; what ``render_scene`` takes.
    names : tuple of str
        A name per object (``"ground"``, ``"box0"``, ...).
    center_world : ndarray, shape (3,)
        Where cameras should look.
    radius : float
        The scene's size: every object lies within this distance of the centre.
    """

    objects: tuple[tuple[Mesh, Pose], ...]
    names: tuple[str, ...]
    center_world: np.ndarray
    radius: float

    def render(self, camera: Camera, **options: Any) -> Rendering:
        """``render_scene(camera, self.objects, **options)``."""
        return render_scene(camera, self.objects, **options)


def _pose(rotation, translation, name: str) -> Pose:
    return Pose(np.asarray(rotation, float), np.asarray(translation, float), frames=("world", name))


def textured_plane_scene(
    rng: Any = None,
    *,
    size: tuple[float, float] = (2.0, 1.5),
    texture_size: tuple[int, int] = (800, 600),
) -> TexturedScene:
    """One textured board in the world plane z = 0, centred at the origin, facing up (+z).

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
        Draws the texture (:func:`~camgeo.render.textures.random_texture`).
    size : (float, float)
        The board's extent along world x and y.
    texture_size : (int, int)
        ``(width, height)`` of the texture in pixels.

    Notes
    -----
    The board's texture column axis runs along world +x and its row axis
    along world -y (it is a :func:`~camgeo.render.plane` turned by 180
    degrees about x to face up).

    Examples
    --------
    >>> scene = textured_plane_scene(0, texture_size=(80, 60))
    >>> scene.names, scene.radius
    (('board',), 1.25)
    """
    rng = as_rng(rng)
    width, height = size
    board = plane(width, height, texture=random_texture(texture_size, rng=rng))
    pose = _pose(_FACE_UP, [0.0, 0.0, 0.0], "board")
    return TexturedScene(((board, pose),), ("board",), np.zeros(3), float(np.hypot(*size) / 2))


def textured_box_scene(
    rng: Any = None,
    *,
    num_boxes: int = 3,
    ground_size: float = 6.0,
    texture_size: int = 1024,
) -> TexturedScene:
    """A textured ground (z = 0, facing up) with textured boxes standing on it.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
        Draws the textures and the boxes: sizes in [0.4, 1.0] per side, yaw
        uniform, centres within 1.5 of the origin, boxes that overlap redrawn.
    num_boxes : int
        How many boxes (>= 0).
    ground_size : float
        The ground's side length.
    texture_size : int
        Side of each (square) texture in pixels; every box has its own (one
        atlas cell per side, see :func:`~camgeo.render.box`).

    Examples
    --------
    >>> scene = textured_box_scene(0, num_boxes=2, texture_size=64)
    >>> scene.names
    ('ground', 'box0', 'box1')
    >>> [mesh.num_faces for mesh, _ in scene.objects]
    [2, 12, 12]
    """
    rng = as_rng(rng)
    if not isinstance(num_boxes, int) or num_boxes < 0:
        raise ValueError(f"num_boxes must be an int >= 0; got {num_boxes!r}")
    side = (texture_size, texture_size)
    ground = plane(ground_size, ground_size, texture=random_texture(side, rng=rng))
    objects = [(ground, _pose(_FACE_UP, [0.0, 0.0, 0.0], "ground"))]
    names = ["ground"]
    placed: list[tuple[np.ndarray, float]] = []
    for index in range(num_boxes):
        for _ in range(100):
            sizes = rng.uniform(0.4, 1.0, 3)
            centre = np.append(rng.uniform(-1.5, 1.5, 2), sizes[2] / 2)
            reach = float(np.hypot(sizes[0], sizes[1]) / 2)
            if all(np.linalg.norm(centre[:2] - c[:2]) > reach + r for c, r in placed):
                break
        placed.append((centre, reach))
        yaw = rng.uniform(-np.pi, np.pi)
        rotation = so3.exp(np.array([0.0, 0.0, yaw]))
        mesh = box(tuple(sizes), texture=random_texture((texture_size, texture_size), rng=rng))
        objects.append((mesh, _pose(rotation, centre, f"box{index}")))
        names.append(f"box{index}")
    return TexturedScene(tuple(objects), tuple(names), np.array([0.0, 0.0, 0.3]), 2.5)


def random_camera_poses(
    scene: TexturedScene,
    rng: Any = None,
    num_views: int = 2,
    *,
    distance: tuple[float, float] = (1.6, 2.2),
    elevation_deg: tuple[float, float] = (35.0, 70.0),
    azimuth_spread_deg: float = 60.0,
    max_roll_deg: float = 10.0,
    jitter: float = 0.1,
) -> list[Pose]:
    """Seeded extrinsics ``cam_from_world`` looking at the scene's centre from above.

    Parameters
    ----------
    scene : TexturedScene
    rng : numpy.random.Generator, int or None
    num_views : int
        How many poses.
    distance : (float, float)
        Range of the distance from the centre, in multiples of ``scene.radius``.
    elevation_deg : (float, float)
        Range of the angle above the ground (world z up).
    azimuth_spread_deg : float
        The views' azimuths lie within this of one seeded azimuth, so that
        they see the same side of the scene (a baseline for two-view tests).
    max_roll_deg : float
        Each camera is rolled about its axis by up to this.
    jitter : float
        The look-at target moves by up to this fraction of the radius.

    Returns
    -------
    list of Pose
        OpenCV camera axes (x right, y down, z forward), frames ``("cam", "world")``.

    Examples
    --------
    >>> scene = textured_plane_scene(0, texture_size=(80, 60))
    >>> poses = random_camera_poses(scene, 1, num_views=3)
    >>> len(poses), poses[0].frames
    (3, ('cam', 'world'))
    """
    rng = as_rng(rng)
    base = rng.uniform(-np.pi, np.pi)
    poses = []
    for _ in range(num_views):
        azimuth = base + np.radians(rng.uniform(-0.5, 0.5) * azimuth_spread_deg)
        elevation = np.radians(rng.uniform(*elevation_deg))
        reach = scene.radius * rng.uniform(*distance)
        direction = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        eye = scene.center_world + reach * direction
        target = scene.center_world + jitter * scene.radius * rng.uniform(-1.0, 1.0, 3)
        cam_from_world = look_at(eye, target, up=(0.0, 0.0, 1.0))
        roll = so3.exp(np.array([0.0, 0.0, np.radians(rng.uniform(-1.0, 1.0) * max_roll_deg)]))
        rolled = Pose(roll, np.zeros(3), assume_valid=True) @ cam_from_world.with_frames(None)
        poses.append(rolled.with_frames(("cam", "world")))
    return poses


@dataclass(frozen=True)
class RenderedView:
    """One camera's view of a scene, with its ground truth.

    Attributes
    ----------
    camera : Camera
        Intrinsics, ``cam_from_world`` and image size.
    image : ndarray, shape (H, W, 3), uint8
        The rendered RGB image.
    depth : ndarray, shape (H, W)
        z-depth in the camera frame (0 where no surface).
    distance : ndarray, shape (H, W)
        Distance along each pixel's ray (0 where no surface).
    mask : ndarray of bool, shape (H, W)
        Where a surface was hit.
    rendering : Rendering
        Everything else: mesh and triangle ids, barycentric weights, points.
    """

    camera: Camera
    image: np.ndarray
    depth: np.ndarray
    distance: np.ndarray
    mask: np.ndarray
    rendering: Rendering

    @property
    def points_world(self) -> np.ndarray:
        """The surface point of each pixel (H, W, 3) in the world; 0 where ``mask`` is False."""
        points_cam = self.rendering.points_cam
        world = self.camera.world_from_cam.apply(points_cam.reshape(-1, 3)).reshape(
            points_cam.shape
        )
        return np.where(self.mask[..., None], world, 0.0)


@dataclass(frozen=True)
class RenderedScene:
    """A scene and its views."""

    scene: TexturedScene
    views: tuple[RenderedView, ...]


def render_views(
    scene: TexturedScene, cameras: list[Camera], *, background: Any = 0.0
) -> tuple[RenderedView, ...]:
    """Render ``scene`` into each camera (exact depth, any camera model).

    Examples
    --------
    >>> scene = textured_plane_scene(0, texture_size=(80, 60))
    >>> camera = Camera.from_fov(fov_deg=60.0, image_size=(64, 48),
    ...                          cam_from_world=random_camera_poses(scene, 0)[0])
    >>> (view,) = render_views(scene, [camera])
    >>> view.image.shape, view.image.dtype.name, bool(view.mask.any())
    ((48, 64, 3), 'uint8', True)
    """
    views = []
    for camera in cameras:
        rendering = scene.render(camera, background=background)
        views.append(
            RenderedView(
                camera=camera,
                image=rendering.to_uint8(),
                depth=rendering.depth,
                distance=rendering.distance,
                mask=rendering.mask,
                rendering=rendering,
            )
        )
    return tuple(views)


def make_rendered_scene(
    rng: Any = None,
    *,
    kind: str = "boxes",
    model: CameraModel | None = None,
    image_size: tuple[int, int] = (640, 480),
    num_views: int = 2,
    **pose_options: Any,
) -> RenderedScene:
    """A seeded textured scene rendered from ``num_views`` seeded cameras.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
    kind : {"boxes", "plane"}
        :func:`textured_box_scene` (three boxes) or :func:`textured_plane_scene`.
    model : CameraModel, optional
        The intrinsics of every view, for ``image_size``; default a pinhole
        camera with a 60-degree horizontal field of view.
    image_size : (int, int)
        ``(width, height)``.
    num_views : int
    **pose_options
        Passed to :func:`random_camera_poses`.

    Examples
    --------
    >>> from camgeo.testing.cameras import example_fisheye_lens
    >>> lens, size = example_fisheye_lens()
    >>> scene = make_rendered_scene(0, kind="plane", model=lens, image_size=size, num_views=1)
    >>> scene.views[0].image.shape, bool(scene.views[0].mask.any())
    ((1024, 1280, 3), True)
    """
    rng = as_rng(rng)
    check_choice("kind", kind, ("boxes", "plane"))
    scene = textured_box_scene(rng) if kind == "boxes" else textured_plane_scene(rng)
    poses = random_camera_poses(scene, rng, num_views, **pose_options)
    if model is None:
        template = Camera.from_fov(fov_deg=60.0, image_size=image_size)
        model = template.model
    cameras = [Camera(model, pose, image_size) for pose in poses]
    return RenderedScene(scene, render_views(scene, cameras))


def transfer_pixels(
    view_from: RenderedView,
    view_to: RenderedView,
    pixels: Any,
    *,
    occlusion_tolerance: float = 0.01,
):
    """Where integer pixels of one view land in another: ground-truth correspondences.

    Parameters
    ----------
    view_from, view_to : RenderedView
        Two views of the same scene.
    pixels : array_like of int, shape (N, 2)
        ``(u, v)`` pixel centres of ``view_from``.
    occlusion_tolerance : float
        A transferred point counts as visible in ``view_to`` when the rendered
        distance at its nearest pixel there is within this fraction of its own
        distance from that camera (so a surface in front hides it).

    Returns
    -------
    pixels_to : ndarray, shape (N, 2)
        The exact projection into ``view_to`` of each pixel's surface point.
    valid : ndarray of bool, shape (N,)
        False where ``view_from`` sees no surface at the pixel, the point
        projects outside ``view_to``'s image or lens, or it is hidden there.

    Examples
    --------
    >>> rendered = make_rendered_scene(0, kind="plane", image_size=(64, 48))
    >>> pixels_to, valid = transfer_pixels(*rendered.views, [[32, 24], [0, 0]])
    >>> valid.tolist()  # the corner of the first view sees no board
    [True, False]
    """
    pixels = np.asarray(pixels)
    if pixels.ndim != 2 or pixels.shape[1] != 2 or pixels.dtype.kind not in "iu":
        raise ValueError(
            f"pixels must be integers of shape (N, 2); got {pixels.dtype} {pixels.shape}"
        )
    width, height = view_from.camera.image_size
    u, v = pixels[:, 0], pixels[:, 1]
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    uc, vc = np.clip(u, 0, width - 1), np.clip(v, 0, height - 1)
    seen = inside & view_from.mask[vc, uc]
    points_world = view_from.points_world[vc, uc]
    projected, in_lens = view_to.camera.project(points_world)
    in_image = view_to.camera.in_image(projected)
    to_width, to_height = view_to.camera.image_size
    col = np.clip(np.floor(projected[:, 0] + 0.5).astype(np.int64), 0, to_width - 1)
    row = np.clip(np.floor(projected[:, 1] + 0.5).astype(np.int64), 0, to_height - 1)
    own = np.linalg.norm(points_world - view_to.camera.center_world, axis=-1)
    rendered = view_to.distance[row, col]
    visible = view_to.mask[row, col] & (np.abs(rendered - own) <= occlusion_tolerance * own)
    return projected, seen & in_lens & in_image & visible

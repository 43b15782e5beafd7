"""The embedded calibration demo: a ChArUco board rendered into a known camera, then calibrated.

Lives here: :func:`demo_images` (the synthetic photographs, the camera that
took them and its poses) and :func:`run_calibration_demo` (detect, calibrate,
compare with the truth). ``camgeo calibrate --demo`` prints and reports it.
Not here: the printing (``camgeo.cli.calibrate``), the report's figure
(:mod:`camgeo.calibration.report`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camgeo.calibration.calibrate import CalibrationResult, calibrate_camera
from camgeo.calibration.detection import Detections, detect_corners
from camgeo.calibration.targets import CharucoBoard
from camgeo.camera import Camera, create_camera
from camgeo.lie.se3 import Pose
from camgeo.render import plane, render_scene
from camgeo.testing.scenes import look_at

__all__ = ["DemoCalibration", "DemoImages", "demo_board", "demo_images", "run_calibration_demo"]

#: ``(width, height)`` of the demo's images: small, so that the demo runs in about a second.
DEMO_IMAGE_SIZE = (480, 360)


def demo_board() -> CharucoBoard:
    """The demo's target: 7 x 5 squares of 40 mm, 30 mm markers from ``DICT_5X5_100``."""
    return CharucoBoard((7, 5), 0.04, 0.03, "DICT_5X5_100")


def demo_camera(cam_from_world: Pose | None = None) -> Camera:
    """The demo's true camera: 480 x 360 pixels, barrel distortion, 5 coefficients."""
    width, height = DEMO_IMAGE_SIZE
    return create_camera(
        fx=0.9 * width,
        fy=0.9 * width * 1.01,
        cx=(width - 1) / 2 + 3.5,
        cy=(height - 1) / 2 - 2.5,
        image_size=DEMO_IMAGE_SIZE,
        distortion={"k1": -0.25, "k2": 0.08, "p1": 1e-3, "p2": -5e-4, "k3": 0.0},
        cam_from_world=cam_from_world,
    )


@dataclass(frozen=True, repr=False)
class DemoImages:
    """The demo's synthetic photographs and what made them.

    Attributes
    ----------
    images : list of ndarray, shape (H, W, 3) uint8
        BGR renderings of the board, with Gaussian pixel noise.
    names : list of str
        ``"demo_00"``, ``"demo_01"``, ...
    camera : Camera
        The true camera (its ``cam_from_world`` the identity).
    cams_from_target : list of Pose
        The true pose of the camera for each image, frames ``("cam", "target")``.
    board : CharucoBoard
    """

    images: list
    names: list
    camera: Camera
    cams_from_target: list
    board: CharucoBoard

    def __repr__(self) -> str:
        return f"DemoImages({len(self.images)} images of {self.board!r})"


def _board_mesh(board: CharucoBoard):
    """The board as a textured plane and its pose ``target_from_plane`` (z = 0 the board)."""
    target = board.render(pixels_per_square=40)
    texture = np.repeat(target.image[:, :, None], 3, axis=2)  # gray -> BGR
    width_px, height_px = target.image_size
    scale = target.img_from_target[0, 0]  # texture pixels per metre
    offset = target.img_from_target[:2, 2]  # the texture pixel of the board's origin
    width, height = width_px / scale, height_px / scale
    # plane(): texture pixel x at -width / 2 + (x + 0.5) / scale; the board: (x - offset) / scale.
    shift = np.array([width / 2, height / 2]) - (offset + 0.5) / scale
    return plane(width, height, texture=texture), Pose(np.eye(3), [*shift, 0.0])


def demo_images(num_views: int = 9, *, noise: float = 2.0, seed: int = 0) -> DemoImages:
    """Render the demo board into the demo camera from ``num_views`` seeded poses.

    The camera circles the board's centre at about 0.38 m, tilted by up to
    about 20 degrees, so that the views constrain the focal lengths.

    Parameters
    ----------
    num_views : int
        How many images, >= 3.
    noise : float
        Standard deviation of the Gaussian noise added to each pixel, in gray
        levels (0-255).
    seed : int
        Seeds the poses and the noise.

    Returns
    -------
    DemoImages
    """
    if num_views < 3:
        raise ValueError(f"num_views must be >= 3; got {num_views}")
    rng = np.random.default_rng(seed)
    board = demo_board()
    mesh, target_from_plane = _board_mesh(board)
    centre = board.points_target.mean(axis=0)
    images, poses = [], []
    for view in range(num_views):
        angle = 2 * np.pi * view / num_views
        ring = np.array([np.cos(angle), np.sin(angle), 0.0])
        # The camera off to one side, looking past the centre the other way: the board
        # lands near the image's edges, where the distortion shows.
        eye = centre + ring * np.array([0.14, 0.10, 0.0]) + [0.0, 0.0, -0.36]
        eye = eye + rng.normal(0.0, 0.015, 3)
        look = centre - ring * np.array([0.17, 0.12, 0.0]) + rng.normal(0.0, 0.01, 3) * [1, 1, 0]
        cam_from_target = look_at(eye, look, up=(0.0, -1.0, 0.0))
        camera = demo_camera(cam_from_target)
        image = render_scene(camera, [(mesh, target_from_plane)], background=0.4).to_uint8()
        noisy = image.astype(np.float64) + rng.normal(0.0, noise, image.shape)
        images.append(np.clip(np.rint(noisy), 0, 255).astype(np.uint8))
        poses.append(cam_from_target)
    names = [f"demo_{view:02d}" for view in range(num_views)]
    return DemoImages(images, names, demo_camera(), poses, board)


@dataclass(frozen=True, repr=False)
class DemoCalibration:
    """The outcome of :func:`run_calibration_demo`.

    Attributes
    ----------
    data : DemoImages
        The images and the truth.
    detections : Detections
    result : CalibrationResult
        The calibration from the detected corners.
    param_names : tuple of str
        The names of ``estimate`` and ``truth``.
    estimate, truth : ndarray, shape (P,)
        The calibrated and the true parameters (pixels for fx fy cx cy).
    """

    data: DemoImages
    detections: Detections
    result: CalibrationResult
    param_names: tuple
    estimate: np.ndarray
    truth: np.ndarray

    def relative_error(self, name: str) -> float:
        """``|estimate - truth| / |truth|`` of one parameter (absolute where the truth is 0)."""
        index = self.param_names.index(name)
        truth = self.truth[index]
        error = abs(self.estimate[index] - truth)
        return float(error / abs(truth)) if truth != 0 else float(error)

    def __repr__(self) -> str:
        return f"DemoCalibration(rms_px={self.result.rms_px:.3f}, success={self.result.success})"


def run_calibration_demo(
    num_views: int = 9, *, noise: float = 2.0, seed: int = 0, progress: bool = False
) -> DemoCalibration:
    """Render the demo images, detect the board, calibrate, and set the estimate by the truth.

    Examples
    --------
    >>> demo = run_calibration_demo()
    >>> bool(demo.result.success), demo.relative_error("fx") < 0.01
    (True, True)
    """
    data = demo_images(num_views, noise=noise, seed=seed)
    detections = detect_corners(data.images, data.board, names=data.names, progress=progress)
    if not detections.success:
        raise RuntimeError(f"the demo board was not found: {detections.reason}")
    truth_model = data.camera.model
    result = calibrate_camera(
        detections.points_target,
        detections.pixels,
        detections.image_size,
        model="pinhole",
        num_distortion=truth_model.num_distortion,
    )
    names = tuple(truth_model.param_names)
    truth = np.asarray(truth_model.params, dtype=np.float64)
    if result.camera is not None:
        estimate = np.asarray(result.camera.model.params, dtype=np.float64)
    else:
        estimate = np.full_like(truth, np.nan)
    return DemoCalibration(data, detections, result, names, estimate, truth)

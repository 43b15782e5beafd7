"""Track a textured object frame by frame: detect it once, then render, match and refine each frame.

A bumpy textured blob (5,000 triangles, about a quarter of a 640x480 frame)
moves along a known smooth trajectory (up to 2 degrees and 1 cm per frame) in
front of a camera with 5 OpenCV distortion coefficients; every frame is
rendered by camgeo's ray caster over a textured background, with Gaussian
noise of 2 grey levels. The first frame is found by detection: ORB features
of the frame matched against those of the model's rendered views (lifted to
3D with the renderer's depth), then ``find_camera_pose`` (P3P RANSAC). Every
later frame is tracked from the previous pose: the model is rendered at that
pose (at half resolution, through the same lens), KLT flow carries the
render's corners (3D from its depth) into the frame, and
``refine_camera_pose`` (Huber loss) refines the previous pose on them. It
prints the median and worst latency of each stage (wall-clock and CPU time)
and the pose error against the truth, and draws the trajectory, the errors
and latencies over time and the last frame with the tracked outline.

    python examples/object_tracking.py [--quick] [--output DIR]
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _example import example_arguments  # noqa: E402

from camgeo import Pose  # noqa: E402
from camgeo.camera import Camera, create_camera  # noqa: E402
from camgeo.pose import find_camera_pose, refine_camera_pose  # noqa: E402
from camgeo.render import Mesh, pixel_rays, random_texture, render_mesh, sphere  # noqa: E402
from camgeo.testing.scenes import look_at  # noqa: E402
from camgeo.viz import draw_axes, save_figure  # noqa: E402

SIZE = (640, 480)
FOCAL = 520.0
DISTORTION = [-0.25, 0.08, 0.001, -0.0008, -0.01]  # k1, k2, p1, p2, k3 (OpenCV's order)
RADIUS = 0.1  # the blob's mean radius (metres)
DISTANCE = 0.34  # the trajectory's mean depth
NOISE = 2.0  # grey levels
SCALE = 2  # the tracker renders at 1 / SCALE of the frame's resolution


def blob(texture: np.ndarray) -> Mesh:
    """A textured bumpy sphere of 5,000 triangles (radius ``RADIUS`` within +-12 %)."""
    ball = sphere(RADIUS, segments=(50, 51), texture=texture)
    x, y, z = (ball.vertices / RADIUS).T
    bumps = 1.0 + 0.08 * np.sin(3 * x + 1) * np.cos(2 * y) + 0.04 * np.sin(5 * z + 2 * x)
    return Mesh(ball.vertices * bumps[:, None], ball.faces, uv=ball.uv, texture=texture)


def trajectory(num_frames: int) -> list[Pose]:
    """``cam_from_object`` per frame: a smooth loop in front of the camera while it turns."""
    t = np.arange(num_frames) / 20.0
    centres = np.stack(
        [0.06 * np.sin(2.0 * t), 0.03 * np.sin(3.0 * t + 0.5), DISTANCE + 0.04 * np.sin(1.5 * t)],
        axis=-1,
    )
    # The angular velocity turns and changes pace slowly: 1.2 to 1.8 degrees per frame.
    rate = np.stack([np.cos(0.7 * t), np.sin(0.5 * t), 0.6 * np.cos(0.3 * t)], axis=-1)
    speed = np.radians(1.5 + 0.3 * np.sin(0.8 * t))
    rate *= (speed / np.linalg.norm(rate, axis=-1))[:, None]
    poses, rotation = [], Pose.exp([0.0, 0.0, 0.0, 0.4, -0.9, 0.3]).rotation
    for centre, step in zip(centres, rate, strict=True):
        poses.append(Pose(rotation, centre))
        rotation = Pose.exp(np.concatenate([np.zeros(3), step])).rotation @ rotation
    return poses


def noisy_frames(camera, mesh, poses, rng) -> list[np.ndarray]:
    """The input: each pose rendered over a textured background, plus noise, as uint8 BGR."""
    background = random_texture(SIZE, rng=rng) / 255.0 * 0.6 + 0.2
    rays = pixel_rays(camera)
    frames = []
    for pose in poses:
        color = render_mesh(camera, mesh, pose, background=background, rays=rays).color
        noisy = 255.0 * color + rng.normal(0.0, NOISE, color.shape)
        frames.append(np.clip(np.rint(noisy), 0, 255).astype(np.uint8))
    return frames


@dataclass
class Views:
    """The detection database: ORB descriptors of rendered views, each with its 3D point."""

    descriptors: np.ndarray  # (M, 32) uint8
    points_object: np.ndarray  # (M, 3)


def lift(rendering, pixels: np.ndarray, object_from_cam: Pose, margin: int = 2) -> tuple:
    """3D points (object frame) under ``pixels`` of a rendering, and which were kept.

    A pixel is kept where every pixel within ``margin`` of it hits the mesh
    (corners on the silhouette belong to the background too).
    """
    cells = np.rint(pixels).astype(int)
    solid = cv2.erode(rendering.mask.astype(np.uint8), np.ones((2 * margin + 1,) * 2, np.uint8))
    height, width = solid.shape
    inside = np.all((cells >= 0) & (cells < [width, height]), axis=1)
    keep = np.zeros(len(pixels), bool)
    keep[inside] = solid[cells[inside, 1], cells[inside, 0]] > 0
    points_cam = rendering.points_cam[cells[keep, 1], cells[keep, 0]]
    return object_from_cam.apply(points_cam), keep


def model_views(camera, mesh, orb, num_views: int) -> Views:
    """Render the model from ``num_views`` directions spread over the sphere; keep ORB features."""
    golden = np.pi * (3.0 - np.sqrt(5.0))
    descriptors, points = [], []
    rays = pixel_rays(camera)
    for k in range(num_views):
        y = 1.0 - 2.0 * (k + 0.5) / num_views  # a Fibonacci sphere of directions
        ring = np.sqrt(1.0 - y * y)
        direction = np.array([ring * np.cos(golden * k), y, ring * np.sin(golden * k)])
        up = (0.0, 1.0, 0.0) if abs(y) < 0.9 else (0.0, 0.0, 1.0)
        cam_from_object = look_at(DISTANCE * direction, np.zeros(3), up=up)
        rendering = render_mesh(camera, mesh, cam_from_object, rays=rays, cull_backfaces=True)
        image = rendering.to_uint8()[..., 0]
        keypoints, found = orb.detectAndCompute(image, rendering.mask.astype(np.uint8))
        if found is None:
            continue
        pixels = np.array([kp.pt for kp in keypoints])
        points_object, keep = lift(rendering, pixels, cam_from_object.inverse())
        descriptors.append(found[keep])
        points.append(points_object)
    return Views(np.concatenate(descriptors), np.concatenate(points))


def detect(frame_grey, views: Views, camera, orb, rng) -> Pose:
    """The first pose: ORB matches of the frame against the views, then P3P RANSAC."""
    keypoints, found = orb.detectAndCompute(frame_grey, None)
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(found, views.descriptors, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < 0.8 * n.distance]
    pixels = np.array([keypoints[m.queryIdx].pt for m in good])
    points = views.points_object[[m.trainIdx for m in good]]
    result = find_camera_pose(
        points, pixels, camera, method="p3p_ransac", threshold_px=3.0, rng=rng
    )
    if not result.success:
        raise RuntimeError(f"the object was not detected: {result.reason}")
    print(f"detection: {len(good)} ORB matches, {result.num_inliers} inliers")
    return result.cam_from_world


def clock() -> np.ndarray:
    """(wall-clock, CPU) seconds now: the CPU time (all threads) reads through a busy machine."""
    return np.array([time.perf_counter(), time.process_time()])


class Tracker:
    """The tracking step: render at the previous pose, KLT into the frame, refine the pose."""

    def __init__(self, camera: Camera, mesh: Mesh):
        self.camera = camera  # the frame's camera
        width, height = camera.image_size
        # The same lens at 1 / SCALE resolution (its default principal point is the same point).
        self.small = create_camera(
            fx=FOCAL / SCALE, image_size=(width // SCALE, height // SCALE), distortion=DISTORTION
        )
        self.mesh = mesh  # the model (grey)
        self.rays = pixel_rays(self.small)
        self.rays_cam = self.rays.rays_cam  # (H, W, 3), built once

    def step(self, frame_bgr: np.ndarray, previous: Pose) -> tuple[Pose, np.ndarray, int]:
        """(pose, seconds, correspondences) for one frame.

        ``seconds`` is (2, 3): wall-clock and CPU time of the rendering, the
        matching (the frame's grey conversion included) and the pose.
        """
        stamps = [clock()]
        grey = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY)
        grey = cv2.resize(grey, self.small.image_size, interpolation=cv2.INTER_AREA)
        stamps.append(clock())
        # Over the frame itself: no false edge at the silhouette in KLT's coarse levels.
        rendering = render_mesh(
            self.small, self.mesh, previous, background=grey, rays=self.rays, cull_backfaces=True
        )
        stamps.append(clock())
        image = rendering.to_uint8()[..., 0]
        solid = cv2.erode(rendering.mask.astype(np.uint8), np.ones((5, 5), np.uint8))
        corners = cv2.goodFeaturesToTrack(image, 100, 0.01, 6, mask=solid, blockSize=5)
        if corners is None:
            raise RuntimeError("track lost: the model is out of view")
        corners = corners.reshape(-1, 2)  # at pixel centres: their depth is the rendering's
        rows, cols = corners[:, 1].astype(int), corners[:, 0].astype(int)
        points_cam = rendering.distance[rows, cols, None] * self.rays_cam[rows, cols]
        points = (points_cam - previous.translation) @ previous.rotation  # object frame
        moved, status, _ = cv2.calcOpticalFlowPyrLK(
            image, grey, corners, None, winSize=(13, 13), maxLevel=2
        )
        ok = status.ravel() == 1
        # (0, 0) is a pixel centre in both images: x = SCALE x_small + (SCALE - 1) / 2.
        pixels = SCALE * moved[ok].astype(np.float64) + (SCALE - 1) / 2
        stamps.append(clock())
        refined = refine_camera_pose(
            points[ok], pixels, self.camera, previous, loss="huber", loss_scale_px=1.0
        )
        stamps.append(clock())
        pose = refined.cam_from_world if refined.success else previous
        grey_s, render_s, match_s, pose_s = np.diff(np.array(stamps), axis=0)
        return pose, np.stack([render_s, grey_s + match_s, pose_s], axis=-1), int(ok.sum())


def pose_error(estimate: Pose, truth: Pose) -> tuple[float, float]:
    """(rotation error in degrees, translation error in mm)."""
    angle = np.degrees(float(estimate.rotation_angle_to(truth)))
    return float(angle), 1e3 * float(estimate.translation_distance_to(truth))


def outline(image: np.ndarray, camera: Camera, mesh: Mesh, pose: Pose) -> np.ndarray:
    """The frame with the model's silhouette at ``pose`` (yellow) and its axes drawn."""
    mask = render_mesh(camera, mesh, pose, cull_backfaces=True).mask.astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    drawn = cv2.drawContours(image.copy(), contours, -1, (0, 220, 255), 2)
    return draw_axes(drawn, camera, pose, length=1.2 * RADIUS, thickness=2)


def plot(path, truth, tracked, errors, latency, picture, quick: bool) -> Path:
    """Trajectory, errors and latencies (F - 1, 3 s) over time, and the last frame drawn."""
    frames = np.arange(len(truth))
    figure, axes = plt.subplots(2, 2, figsize=(12, 8))
    offset = [0.0, 0.0, DISTANCE]
    true_xyz = 1e3 * (np.array([pose.translation for pose in truth]) - offset)
    found_xyz = 1e3 * (np.array([pose.translation for pose in tracked]) - offset)
    names = ("x", "y", f"z - {1e3 * DISTANCE:.0f}")
    for axis, name, color in zip(range(3), names, "rgb", strict=True):
        axes[0, 0].plot(frames, true_xyz[:, axis], color=color, label=f"{name} true")
        axes[0, 0].plot(frames, found_xyz[:, axis], "--", color="k", linewidth=0.8)
    axes[0, 0].set(title="object centre in the camera (dashed: tracked)", ylabel="mm")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 1].plot(frames, errors[:, 0], color="tab:blue")
    axes[0, 1].set(title="pose error", xlabel="frame", ylabel="rotation (deg)")
    twin = axes[0, 1].twinx()
    twin.plot(frames, errors[:, 1], color="tab:orange")
    twin.set_ylabel("translation (mm)", color="tab:orange")
    ms = 1e3 * latency  # (F - 1, 3): the first frame is detected, not tracked
    bottom = np.zeros(len(ms))
    for stage, name in enumerate(("render", "match", "pose")):
        axes[1, 0].bar(frames[1:], ms[:, stage], bottom=bottom, label=name, width=1.0)
        bottom += ms[:, stage]
    axes[1, 0].axhline(1e3 / 60, color="k", linestyle=":", label="60 fps")
    axes[1, 0].set(title="tracking step latency", xlabel="frame", ylabel="ms")
    axes[1, 0].legend(loc="upper right", fontsize=8)
    axes[1, 1].imshow(picture[..., ::-1])
    axes[1, 1].set(title=f"frame {len(truth) - 1}: tracked outline and axes")
    axes[1, 1].axis("off")
    figure.tight_layout()
    written = save_figure(path, figure, dpi=70 if quick else 100)
    plt.close(figure)
    return written


def summary(seconds: np.ndarray, errors: np.ndarray, counts: list[int]) -> None:
    """Print the median and max of each stage's latency (and CPU time), and of the pose errors."""
    print(f"detection error {errors[0, 0]:.3f} deg, {errors[0, 1]:.2f} mm")
    print("tracking step (ms)  median     max  median CPU")
    stages = np.concatenate([seconds, seconds.sum(axis=2, keepdims=True)], axis=2)
    for k, name in enumerate(("render", "match", "pose (refine)", "total")):
        wall, cpu = 1e3 * stages[:, 0, k], 1e3 * stages[:, 1, k]
        print(f"  {name:16s} {np.median(wall):7.2f} {wall.max():7.2f} {np.median(cpu):11.2f}")
    tracked = errors[1:]
    print(
        f"pose error over {len(tracked)} tracked frames: rotation median "
        f"{np.median(tracked[:, 0]):.3f} deg (max {tracked[:, 0].max():.3f}), translation "
        f"median {np.median(tracked[:, 1]):.2f} mm (max {tracked[:, 1].max():.2f}); "
        f"{int(np.median(counts))} KLT points per frame"
    )


def run(quick: bool, output: Path) -> dict:
    num_frames = 8 if quick else 200
    rng = np.random.default_rng(0)
    camera = create_camera(fx=FOCAL, image_size=SIZE, distortion=DISTORTION)
    # Tiles of small textures: features at the scale of a few pixels of the frame.
    tiles = [random_texture((256, 256), rng=rng) for _ in range(8)]
    texture = np.concatenate([np.concatenate(tiles[:4], 1), np.concatenate(tiles[4:], 1)], 0)
    mesh = blob(texture)
    model = Mesh(
        mesh.vertices, mesh.faces, uv=mesh.uv, texture=cv2.cvtColor(texture, cv2.COLOR_BGR2GRAY)
    )
    truth = trajectory(num_frames)
    frames = noisy_frames(camera, mesh, truth, rng)
    coverage = render_mesh(camera, mesh, truth[0]).mask.mean()
    steps = [pose_error(a, b) for a, b in zip(truth[1:], truth[:-1], strict=True)]
    print(
        f"{mesh.num_faces} triangles covering {100 * coverage:.0f} % of the frame; "
        f"{num_frames} frames, steps up to {max(s[0] for s in steps):.2f} deg and "
        f"{max(s[1] for s in steps):.1f} mm"
    )

    orb = cv2.ORB_create(nfeatures=1500)
    views = model_views(camera, model, orb, num_views=16)
    first = cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY)
    tracked = [detect(first, views, camera, orb, rng)]
    tracker = Tracker(camera, model)
    seconds, counts = [], []  # per tracked frame: (2, 3) wall and CPU times, KLT points
    for frame in frames[1:]:
        pose, spent, count = tracker.step(frame, tracked[-1])
        tracked.append(pose)
        seconds.append(spent)
        counts.append(count)
    seconds = np.array(seconds)  # (F - 1, 2, 3)
    errors = np.array([pose_error(a, b) for a, b in zip(tracked, truth, strict=True)])
    summary(seconds, errors, counts)
    picture = outline(frames[-1], camera, model, tracked[-1])
    path = plot(
        output / "object_tracking.png", truth, tracked, errors, seconds[:, 0], picture, quick
    )
    print(f"wrote {path}")
    return {"errors": errors, "seconds": seconds}


if __name__ == "__main__":
    run(*example_arguments(__doc__))

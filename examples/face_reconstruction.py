"""Rebuild a face-like object from many views of its 2D landmarks, then track it in new views.

A known 3D shape (68 landmarks laid out like the iBUG face annotation: jaw,
brows, nose, eyes, mouth, on a curved face with a protruding nose) is seen
by a dozen cameras around its front; each view measures the landmarks with
0.5 px noise, and a few measurements are gross outliers (a detector's
mistakes). The pipeline:

1. choose the most frontal view as the reference;
2. treat the landmarks as planar: a homography (RANSAC, loose threshold)
   maps the reference view to each other view, and IPPE on its inliers, for
   the reference's landmarks put on a fronto-parallel plane, gives a first
   pose of every view against the reference;
3. triangulate every landmark from all views; drop the observations that
   reproject far away (the outliers, and the planar guess's worst errors);
4. refine: each pose by PnP on the triangulated points, each point by
   nonlinear triangulation, twice;
5. bundle-adjust poses and points (robust Huber loss), drop observations
   beyond 2 px, bundle-adjust again;
6. track: estimate the pose of three new views by P3P + RANSAC against the
   model.

It prints the errors against the truth after a similarity alignment (the
reconstruction's scale is the planar guess's, arbitrary) and writes
``face_reconstruction.png``: the model seen from the front, colored by
depth, and a 3D plot of the cameras and the landmarks.

    python examples/face_reconstruction.py [--quick] [--output DIR]
"""

from __future__ import annotations

import sys

import numpy as np
from _example import example_arguments

from camgeo import Pose, create_camera
from camgeo.alignment import align_points
from camgeo.camera import Camera
from camgeo.epipolar import find_homography
from camgeo.lie import so3
from camgeo.observations import Observations
from camgeo.pose import find_camera_pose
from camgeo.reconstruction import Reconstruction, bundle_adjust
from camgeo.testing.scenes import look_at
from camgeo.triangulation import triangulate_points
from camgeo.viz import save_figure
from camgeo.viz.plot3d import plot_cameras

IMAGE_SIZE = (640, 480)
FOCAL_PX = 800.0
NOISE_PX = 0.5
OUTLIER_FRACTION = 0.03


def face_landmarks() -> np.ndarray:
    """68 landmarks (metres, x right, y down, z away from the viewer) of a face-like shape."""
    phi = np.linspace(-1.9, 1.9, 17)  # from the chin, around to the ears
    jaw = np.stack([0.07 * np.sin(phi), 0.085 * np.cos(phi) - 0.005, 0 * phi], -1)
    brow = np.linspace(0.015, 0.06, 5)
    brows = np.concatenate(
        [
            np.stack(
                [-brow[::-1], -0.045 - 0.008 * np.sin(np.linspace(0, np.pi, 5)), 0 * brow], -1
            ),
            np.stack([brow, -0.045 - 0.008 * np.sin(np.linspace(0, np.pi, 5)), 0 * brow], -1),
        ]
    )
    bridge = np.stack([np.zeros(4), np.linspace(-0.03, 0.0, 4), np.zeros(4)], -1)
    nostrils = np.stack([np.linspace(-0.015, 0.015, 5), np.full(5, 0.01), np.zeros(5)], -1)
    angles = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    eye = np.stack([0.012 * np.cos(angles), 0.005 * np.sin(angles), 0 * angles], -1)
    eyes = np.concatenate([eye + [-0.035, -0.025, 0], eye + [0.035, -0.025, 0]])
    outer = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    inner = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    mouth = np.concatenate(
        [
            np.stack([0.025 * np.cos(outer), 0.035 + 0.01 * np.sin(outer), 0 * outer], -1),
            np.stack([0.017 * np.cos(inner), 0.035 + 0.004 * np.sin(inner), 0 * inner], -1),
        ]
    )
    points = np.concatenate([jaw, brows, bridge, nostrils, eyes, mouth])
    # A curved face: the sides recede; the nose protrudes along its ridge.
    x, y = points[:, 0], points[:, 1]
    depth = 4.0 * x**2 + 1.5 * y**2
    nose = 0.025 * np.exp(-(x**2) / 0.0002) * np.clip(1.0 - np.abs(y + 0.01) / 0.035, 0.0, 1.0)
    points[:, 2] = depth - nose
    return points


def make_views(rng, num_views: int, distance: float = 0.5) -> list[Pose]:
    """Camera poses ``cam_from_world`` around the front of the face, looking at it."""
    azimuth = rng.uniform(-0.9, 0.9, num_views)
    elevation = rng.uniform(-0.35, 0.35, num_views)
    azimuth[0] = elevation[0] = 0.0  # one frontal view
    eyes = distance * np.stack(
        [
            np.sin(azimuth) * np.cos(elevation),
            np.sin(elevation),
            -np.cos(azimuth) * np.cos(elevation),
        ],
        -1,
    )
    poses = look_at(eyes, np.zeros(3), up=np.array([0.0, -1.0, 0.0]))
    return [poses[k] for k in range(num_views)]


def measure(rng, camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The landmarks' pixels in one view (noise, and a few gross outliers) and which are wrong."""
    pixels, _ = camera.project(points)
    pixels = pixels + NOISE_PX * rng.standard_normal(pixels.shape)
    wrong = rng.random(len(points)) < OUTLIER_FRACTION
    pixels[wrong] += rng.uniform(25.0, 60.0, (wrong.sum(), 2)) * rng.choice(
        [-1, 1], (wrong.sum(), 2)
    )
    return pixels, wrong


def rotation_error_deg(a: Pose, b: Pose) -> float:
    return float(np.degrees(np.linalg.norm(so3.log(a.rotation @ b.rotation.T))))


def main() -> int:
    quick, output = example_arguments(__doc__)
    rng = np.random.default_rng(7)
    truth = face_landmarks()
    num_views = 8 if quick else 14
    poses_true = make_views(rng, num_views + 3)
    intrinsics = create_camera(fx=FOCAL_PX, image_size=IMAGE_SIZE)
    cameras_true = [Camera(intrinsics.model, pose, IMAGE_SIZE) for pose in poses_true]
    measured = [measure(rng, camera, truth) for camera in cameras_true]
    pixels = np.stack([p for p, _ in measured])  # (V, 68, 2)
    wrong = np.concatenate([w for _, w in measured[:num_views]])
    track, new = range(num_views), range(num_views, num_views + 3)
    count = len(truth)
    observations = Observations(
        np.tile(np.arange(count), num_views),
        np.repeat(np.arange(num_views), count),
        pixels[:num_views].reshape(-1, 2),
    )

    # 1-2. The frontal reference, and each view's pose against it from the planar guess.
    reference = 0
    rays, _ = intrinsics.model.unproject(pixels[reference])
    planar = rays / rays[:, 2:] * 0.5  # on the plane z = 0.5 (the scale is arbitrary)
    poses = []
    for view in track:
        if view == reference:
            poses.append(Pose(np.eye(3), np.zeros(3)))
            continue
        homography = find_homography(pixels[reference], pixels[view], threshold_px=12.0, rng=0)
        inliers = homography.inlier_mask
        found = find_camera_pose(planar[inliers], pixels[view][inliers], intrinsics, method="ippe")
        poses.append(found.cam_from_world)
    cameras = [Camera(intrinsics.model, pose, IMAGE_SIZE) for pose in poses]

    # 3. Triangulate all landmarks; drop what reprojects far away.
    first = triangulate_points(cameras, observations)
    errors = _errors(cameras, first.points_world, observations)
    keep = errors < 15.0
    # 4. Refine poses by PnP and points by nonlinear triangulation, twice.
    points = first.points_world
    for _ in range(2):
        for view in track:
            rows = np.flatnonzero(keep & (observations.image_idx == view))
            if view == reference:
                continue
            found = find_camera_pose(
                points[observations.point_idx[rows]],
                observations.pixels[rows],
                intrinsics,
                method="p3p_ransac",
                threshold_px=4.0,
                rng=0,
            )
            cameras[view] = Camera(intrinsics.model, found.cam_from_world, IMAGE_SIZE)
        refined = triangulate_points(cameras, observations.subset(keep), refine=True)
        points = refined.points_world
        keep = _errors(cameras, points, observations) < 6.0
    rms_refined = _rms(cameras, points, observations.subset(keep))

    # 5. Bundle adjustment (robust), drop the observations beyond 2 px, again.
    adjusted = bundle_adjust(
        cameras, points, observations.subset(keep), loss="huber", loss_scale=1.0
    )
    keep &= _errors(adjusted.cameras, adjusted.points_world, observations) < 2.0
    adjusted = bundle_adjust(adjusted.cameras, adjusted.points_world, observations.subset(keep))
    cameras, points = adjusted.cameras, adjusted.points_world
    dropped = np.flatnonzero(~keep)

    # Errors against the truth after a similarity alignment.
    alignment = align_points(points, truth)
    landmark_error_mm = 1000 * np.linalg.norm(alignment.apply(points) - truth, axis=-1)
    aligned = [alignment.apply_to_poses(camera.cam_from_world) for camera in cameras]
    rotation_errors = [rotation_error_deg(p, poses_true[k]) for k, p in enumerate(aligned)]
    print(f"{num_views} views x {count} landmarks, {OUTLIER_FRACTION:.0%} gross outliers")
    caught = np.count_nonzero(wrong[dropped])
    print(
        f"dropped observations: {len(dropped)}, of which {caught} of the "
        f"{np.count_nonzero(wrong)} gross outliers"
    )
    print(
        f"RMS reprojection error: after refinement {rms_refined:.3f} px, "
        f"after bundle adjustment {adjusted.final_rms_px:.3f} px"
    )
    print(
        f"landmark error after alignment: median {np.median(landmark_error_mm):.2f} mm, "
        f"max {landmark_error_mm.max():.2f} mm (face width 150 mm)"
    )
    print(f"camera rotation error: max {max(rotation_errors):.3f} deg")

    # 6. Track: new views by P3P + RANSAC against the model (in the model's frame).
    model_points = alignment.apply(points)  # in the true frame, to compare poses directly
    tracked_errors = []
    for view in new:
        found = find_camera_pose(
            model_points, pixels[view], intrinsics, method="p3p_ransac", threshold_px=3.0, rng=0
        )
        error = rotation_error_deg(found.cam_from_world, poses_true[view])
        centre_error = 1000 * np.linalg.norm(
            found.camera.center_world - cameras_true[view].center_world
        )
        tracked_errors.append(error)
        print(
            f"new view {view}: {found.num_inliers}/{count} inliers, rotation error "
            f"{error:.3f} deg, centre error {centre_error:.2f} mm"
        )

    path = output / "face_reconstruction.png"
    save_figure(path, _figure(points, cameras, alignment))
    print(f"wrote {path}")
    ok = np.median(landmark_error_mm) < 2.0 and max(rotation_errors + tracked_errors) < 1.0
    return 0 if ok else 1


def _errors(cameras, points, observations) -> np.ndarray:
    """Each observation's reprojection error in pixels (inf where it cannot be projected)."""
    errors, valid = Reconstruction(cameras, points, observations).reprojection_errors()
    return np.where(valid, errors, np.inf)


def _rms(cameras, points, observations) -> float:
    return Reconstruction(cameras, points, observations).rms


def _figure(points, cameras, alignment):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(12, 5.5))
    FigureCanvasAgg(figure)
    front = figure.add_subplot(1, 2, 1)
    aligned = alignment.apply(points)
    scatter = front.scatter(
        aligned[:, 0] * 1000, aligned[:, 1] * 1000, c=aligned[:, 2] * 1000, cmap="viridis", s=40
    )
    front.invert_yaxis()
    front.set_aspect("equal")
    front.set_xlabel("x (mm)")
    front.set_ylabel("y (mm)")
    front.set_title("reconstructed landmarks, front view")
    figure.colorbar(scatter, ax=front, label="depth (mm)")
    space = figure.add_subplot(1, 2, 2, projection="3d")
    plot_cameras(cameras, points, ax=space)
    space.set_title("cameras and landmarks (reconstruction frame)")
    return figure


if __name__ == "__main__":
    sys.exit(main())

"""Camera trajectory from real feature tracks: OpenCV's ``sfm`` desktop sequence, reconstructed.

``../shared/data/sfm-desktop-tracks/desktop_tracks.txt`` holds 26 feature
tracks over 250 frames of a 1280x720 video; OpenCV's ``sfm`` tutorial runs
it with f = 1914 px and the principal point (640, 360). With that focal
length the tracks do not fit one rigid scene (the bundle adjustment's
residuals stay at several pixels), so :func:`reconstruct` starts from it
and refines the focal length and one radial coefficient, shared by all
frames, in its bundle adjustments (``refine_intrinsics=("f", "k1")``): it
finds the initial pair, registers every frame by P3P + RANSAC,
triangulates and bundle-adjusts. The example prints the RMS reprojection
error before and after bundle adjustment (the first and the last), the refined
intrinsics and the frames that could not be registered, and writes
``sfm_desktop.png``: the camera trajectory and the points in 3D. The scale
is the initial pair's unit baseline (the data has no ground truth).

    python examples/sfm_desktop.py [--quick] [--output DIR]
"""

from __future__ import annotations

import sys

import numpy as np
from _example import example_arguments

from camgeo import create_camera
from camgeo.observations import Observations
from camgeo.reconstruction import reconstruct
from camgeo.testing import data_path, has_data
from camgeo.viz import save_figure
from camgeo.viz.plot3d import plot_cameras

IMAGE_SIZE = (1280, 720)


def read_tracks(path) -> Observations:
    """One track per line, ``x y`` per frame, ``-1 -1`` where the track is absent."""
    tracks = []
    for line in path.read_text().split("\n"):
        if line.strip():
            values = np.array(line.split(), dtype=float).reshape(-1, 2)
            tracks.append({k: tuple(xy) for k, xy in enumerate(values) if xy[0] >= 0})
    return Observations.from_tracks(tracks)


def main() -> int:
    quick, output = example_arguments(__doc__)
    if not has_data("sfm-desktop-tracks"):
        print("skipped: ../shared/data/sfm-desktop-tracks is not here")
        return 0
    observations = read_tracks(data_path("sfm-desktop-tracks", "desktop_tracks.txt"))
    if quick:  # every fifth frame
        keep = observations.image_idx % 5 == 0
        observations = Observations(
            observations.point_idx[keep],
            observations.image_idx[keep] // 5,
            observations.pixels[keep],
            num_points=observations.num_points,
        )
    camera = create_camera(
        fx=1914.0, cx=640.0, cy=360.0, distortion=np.zeros(4), image_size=IMAGE_SIZE
    )
    cameras = [camera] * observations.num_images
    result = reconstruct(
        observations, cameras, threshold_px=2.0, refine_intrinsics=("f", "k1"), rng=0
    )
    print(result)
    if not result.success:
        return 1
    print(f"initial pair: frames {result.initial_pair}")
    first, final = result.bundle_rms_px[0], result.bundle_rms_px[-1]
    print(
        f"bundle adjustment ({result.bundle_adjustments} runs): RMS {first[0]:.3f} -> "
        f"{first[1]:.3f} px on the initial pair, {final[0]:.3f} -> {final[1]:.3f} px at the end"
    )
    model = result.cameras[result.initial_pair[0]].model
    print(f"intrinsics: f {model.fx:.1f} px (from 1914), k1 {model.param('k1'):.4f}")
    print(f"used {len(result.observations)} of {len(observations)} observations")
    if result.unregistered:
        print(f"not registered: {result.unregistered}")
    model, image_ids, _ = result.to_reconstruction()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 7))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(projection="3d")
    centres = np.stack([camera.center_world for camera in model.cameras])
    ax.plot(*centres.T, color="tab:red", linewidth=1.0)  # the trajectory
    every = max(1, len(model.cameras) // 12)  # a frustum every few frames
    plot_cameras(model.cameras[::every], model.points_world, ax=ax, point_size=25.0)
    ax.set_title(
        f"{len(image_ids)} frames (a frustum every {every}), {len(model.points_world)} points"
    )
    path = output / "sfm_desktop.png"
    save_figure(path, figure)
    print(f"wrote {path}")
    return 0 if result.final_rms_px < 1.0 and result.num_registered >= 0.9 * len(cameras) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Relative pose from two rendered views, matched from the images themselves (SIFT).

Renders a seeded textured scene (a ground plane with three boxes, known
cameras and depth) from two pinhole cameras, matches the two images with
SIFT (ratio test, mutual, verified by a fundamental matrix at 1 px), fits
the essential matrix (5-point LO-RANSAC, 1 px) and recovers the relative
pose ``cam2_from_cam1`` by cheirality. It prints the rotation error and the
translation-direction error against the rendered cameras (two views fix the
translation only up to scale) and exits with status 1 if the rotation is
off by more than 1 degree or the translation direction by more than 3.

It writes ``two_view_synthetic.png``: on top inlier matches across the two
images; below, for a dozen inliers, the epipolar line of each point in
the other image (``F x1`` in B, ``F^T x2`` in A, with ``F`` from ``E`` and
the intrinsics), which passes through its match.

    python examples/two_view_synthetic.py [--quick] [--output DIR]
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
from _example import example_arguments

from camgeo.epipolar import (
    epipolar_lines,
    find_essential_matrix,
    fundamental_from_essential,
    recover_relative_pose,
)
from camgeo.reconstruction import find_image_correspondences
from camgeo.testing.render_scenes import make_rendered_scene
from camgeo.viz import caption, save_image, side_by_side

COLORS = [
    (int(b), int(g), int(r)) for b, g, r in np.random.default_rng(3).integers(60, 256, (12, 3))
]
GAP = 4  # pixels between the panels of a row (side_by_side's gap)


def line_ends(line, width, height):
    """The two ends of the line ``a x + b y + c = 0`` across a ``width`` x ``height`` image."""
    a, b, c = line
    if abs(b) > abs(a):
        return [(0.0, -c / b), (width - 1.0, -(c + a * (width - 1.0)) / b)]
    return [(-c / a, 0.0), (-(c + b * (height - 1.0)) / a, height - 1.0)]


def point(xy):
    return tuple(int(round(v)) for v in xy)


def main() -> None:
    quick, output = example_arguments(__doc__)
    size = (480, 360) if quick else (1280, 960)
    rendered = make_rendered_scene(2, kind="boxes", image_size=size, num_views=2)
    view1, view2 = rendered.views
    width, height = size
    # The renderer gives RGB; OpenCV (matching, drawing, writing) works in BGR.
    image1 = np.ascontiguousarray(view1.image[..., ::-1])
    image2 = np.ascontiguousarray(view2.image[..., ::-1])

    found = find_image_correspondences([image1, image2], threshold_px=1.0, rng=0)
    pairs = found.matches[(0, 1)]
    pixels1, pixels2 = found.keypoints[0][pairs[:, 0]], found.keypoints[1][pairs[:, 1]]
    print(f"{len(found.keypoints[0])} and {len(found.keypoints[1])} SIFT keypoints, "
          f"{len(pairs)} verified matches")  # fmt: skip

    essential = find_essential_matrix(
        pixels1, pixels2, view1.camera, view2.camera, threshold_px=1.0, rng=0
    )
    print(essential)
    if not essential.success:
        sys.exit(f"the essential matrix failed: {essential.reason}")
    relative = recover_relative_pose(
        essential.essential,
        pixels1,
        pixels2,
        view1.camera,
        view2.camera,
        inlier_mask=essential.inlier_mask,
    )
    print(relative)
    if not relative.success:
        sys.exit(f"the relative pose failed: {relative.reason}")

    truth = (view2.camera.cam_from_world @ view1.camera.cam_from_world.inverse()).with_frames(None)
    estimate = relative.cam2_from_cam1.with_frames(None)
    rotation_error = np.degrees(float(estimate.rotation_angle_to(truth)))
    direction = truth.translation / np.linalg.norm(truth.translation)
    cosine = np.clip(direction @ estimate.translation / np.linalg.norm(estimate.translation), -1, 1)
    translation_error = np.degrees(float(np.arccos(cosine)))
    print(f"rotation error {rotation_error:.3f} deg, "
          f"translation-direction error {translation_error:.3f} deg")  # fmt: skip

    # Top row: inlier matches (at most 80, evenly picked), a line from A to B across the gap.
    inliers = np.flatnonzero(essential.inlier_mask)
    top = side_by_side([image1, image2], gap=GAP)
    shift = np.array([width + GAP, 0.0])
    shown = inliers[np.linspace(0, len(inliers) - 1, min(80, len(inliers))).astype(int)]
    for k, index in enumerate(shown):
        color = COLORS[k % len(COLORS)]
        start, end = point(pixels1[index]), point(pixels2[index] + shift)
        cv2.line(top, start, end, color, 1, cv2.LINE_AA)
        cv2.circle(top, start, 3, color, -1)
        cv2.circle(top, end, 3, color, -1)
    top[:, :width] = caption(
        top[:, :width], f"A: {len(shown)} of the {len(inliers)} inliers ({len(pairs)} matches)"
    )
    top[:, width + GAP :] = caption(
        top[:, width + GAP :],
        f"B: errors {rotation_error:.2f} deg (R), {translation_error:.2f} deg (t)",
    )

    # Bottom row: a dozen inliers spread over image A (the first in each cell of a 4 x 3 grid)
    # and the epipolar line of each point in the other image.
    cells = (pixels1[inliers] // [width / 4, height / 3]).astype(int)
    _, first = np.unique(cells[:, 0] * 3 + cells[:, 1], return_index=True)
    chosen = inliers[first][:12]
    K1, K2 = np.asarray(view1.camera.K), np.asarray(view2.camera.K)
    fundamental = fundamental_from_essential(essential.essential, K1, K2)
    lines_in_2 = epipolar_lines(fundamental, pixels1[chosen], image=1)
    lines_in_1 = epipolar_lines(fundamental, pixels2[chosen], image=2)
    panel1, panel2 = image1.copy(), image2.copy()
    for k, index in enumerate(chosen):
        color = COLORS[k]
        for panel, line, own in (
            (panel2, lines_in_2[k], pixels2),
            (panel1, lines_in_1[k], pixels1),
        ):
            cv2.line(panel, *[point(end) for end in line_ends(line, width, height)], color, 2)
            cv2.circle(panel, point(own[index]), 5, color, -1)
    bottom = side_by_side(
        [caption(panel1, "A: epipolar lines F^T x2"), caption(panel2, "B: epipolar lines F x1")],
        gap=GAP,
    )
    picture = np.vstack([top, np.zeros((GAP, top.shape[1], 3), np.uint8), bottom])
    path = save_image(output / "two_view_synthetic.png", picture)
    print(f"wrote {path}")

    if rotation_error > 1.0 or translation_error > 3.0:
        sys.exit(
            f"relative pose off: rotation {rotation_error:.3f} deg (limit 1), "
            f"translation direction {translation_error:.3f} deg (limit 3)"
        )


if __name__ == "__main__":
    main()

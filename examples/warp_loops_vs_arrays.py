"""The same depth warp as a per-pixel Python loop and vectorized: times and identical results.

A rendered view A of a textured box scene is warped into view B with B's
exact depth, once by a loop over B's pixels (backproject with the pinhole
intrinsics, move into A's frame, project, sample A bilinearly by hand) and
once by ``warp_view_inverse``, which does every pixel at once with arrays. Both
are timed and their results compared (equal to rounding). The PNG puts side
by side: view B, the inverse warp with nearest and with bilinear sampling,
and the forward warp (``warp_view_forward``, z-buffered splatting), whose holes
(magenta) the inverse warp does not have.

    python examples/warp_loops_vs_arrays.py [--quick] [--output DIR]
"""

from __future__ import annotations

import math
import time

import numpy as np
from _example import example_arguments

from camgeo.imaging import warp_view_forward, warp_view_inverse
from camgeo.testing.render_scenes import make_rendered_scene
from camgeo.viz import caption, save_image, side_by_side

HOLE = np.array([255, 0, 255], dtype=np.uint8)  # BGR magenta


def warp_loop(image_src, depth_dst, K_src, K_dst, rotation, translation):
    """The inverse warp pixel by pixel: (H, W, C) float warped image and (H, W) mask."""
    height, width = depth_dst.shape
    src_height, src_width = image_src.shape[:2]
    warped = np.zeros((height, width, image_src.shape[2]))
    valid = np.zeros((height, width), dtype=bool)
    fx, fy, cx, cy = K_dst[0, 0], K_dst[1, 1], K_dst[0, 2], K_dst[1, 2]
    for v in range(height):
        for u in range(width):
            d = depth_dst[v, u]
            if not d > 0:  # 0 or NaN: no depth
                continue
            point = np.array([(u - cx) / fx * d, (v - cy) / fy * d, d])
            x, y, z = rotation @ point + translation
            if z <= 0:
                continue
            us = K_src[0, 0] * x / z + K_src[0, 2]
            vs = K_src[1, 1] * y / z + K_src[1, 2]
            if not (-0.5 <= us <= src_width - 0.5 and -0.5 <= vs <= src_height - 0.5):
                continue
            u0, v0 = math.floor(us), math.floor(vs)
            a, b = us - u0, vs - v0
            total = np.zeros(image_src.shape[2])
            for dv, wv in ((0, 1 - b), (1, b)):
                for du, wu in ((0, 1 - a), (1, a)):
                    # Inside the image's box, neighbours past the edge repeat the edge pixels.
                    r = min(max(v0 + dv, 0), src_height - 1)
                    c = min(max(u0 + du, 0), src_width - 1)
                    total = total + wu * wv * image_src[r, c]
            warped[v, u] = total
            valid[v, u] = True
    return warped, valid


def main() -> None:
    quick, output = example_arguments(__doc__)
    size = (48, 36) if quick else (160, 120)
    view_a, view_b = make_rendered_scene(2, kind="boxes", image_size=size).views
    image_a = view_a.image.astype(np.float64)
    src_from_dst = view_a.camera.cam_from_world @ view_b.camera.world_from_cam
    start = time.perf_counter()
    looped, looped_valid = warp_loop(
        image_a,
        view_b.depth,
        view_a.camera.K,
        view_b.camera.K,
        src_from_dst.rotation,
        src_from_dst.translation,
    )
    loop_s = time.perf_counter() - start
    start = time.perf_counter()
    warped, valid = warp_view_inverse(
        image_a, view_b.depth, view_a.camera, view_b.camera, padding="mask"
    )
    array_s = time.perf_counter() - start
    difference = float(np.abs(warped - looped).max())
    print(
        f"{size[0]}x{size[1]} pixels: loop {loop_s * 1e3:.1f} ms, arrays {array_s * 1e3:.2f} ms "
        f"({loop_s / array_s:.0f}x faster)"
    )
    print(f"largest difference {difference:.2e}; same mask: {np.array_equal(valid, looped_valid)}")
    assert difference < 1e-9 and np.array_equal(valid, looped_valid)
    nearest, _ = warp_view_inverse(
        view_a.image, view_b.depth, view_a.camera, view_b.camera, interpolation="nearest"
    )
    bilinear, _ = warp_view_inverse(view_a.image, view_b.depth, view_a.camera, view_b.camera)
    forward, covered = warp_view_forward(view_a.image, view_a.depth, view_a.camera, view_b.camera)
    forward = np.where(covered[..., None], forward[..., ::-1], HOLE)
    print(f"forward warp: {100 * (1 - covered[view_b.mask].mean()):.1f}% holes on B's surfaces")
    panels = [
        caption(view_b.image[..., ::-1].copy(), "view B"),
        caption(nearest[..., ::-1].copy(), "inverse, nearest"),
        caption(bilinear[..., ::-1].copy(), "inverse, bilinear"),
        caption(np.ascontiguousarray(forward), "forward (holes magenta)"),
    ]
    scale = 1 if quick else 2
    path = save_image(
        output / "warp_loops_vs_arrays.png", side_by_side(panels, height=size[1] * scale)
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""Recover a small relative pose by gradient descent on the photometric loss through the warp.

Two views of a textured box scene are rendered with exact depth. Starting
from the true relative pose ``src_from_dst`` perturbed by a few degrees and
centimetres, the pose is refined by Adam on a twist ``delta``
(``src_from_dst = Pose.exp(delta) @ initial``): view A is warped into view B
with B's depth (``warp_view_inverse``, differentiable in torch) and compared with
B by the masked L1 / SSIM loss (``photometric_loss``). The pose error is
printed as it falls; the PNG shows view B, A warped into B with the initial
and the final pose, and the error of each.

    python examples/photometric_pose.py [--quick] [--output DIR]
"""

from __future__ import annotations

import numpy as np
import torch
from _example import example_arguments

from camgeo import Pose
from camgeo.imaging import photometric_loss, warp_view_inverse
from camgeo.testing.render_scenes import make_rendered_scene
from camgeo.viz import caption, save_image, side_by_side


def pose_error(estimate: Pose, truth: Pose) -> tuple[float, float]:
    """(rotation error in degrees, translation error) between two poses."""
    angle = float(np.degrees(float(estimate.rotation_angle_to(truth))))
    return angle, float(estimate.translation_distance_to(truth))


def main() -> None:
    quick, output = example_arguments(__doc__)
    size = (96, 72) if quick else (320, 240)
    steps = 30 if quick else 200
    scene = make_rendered_scene(4, kind="boxes", image_size=size, azimuth_spread_deg=15.0)
    view_a, view_b = scene.views
    to_tensor = lambda image: torch.tensor(np.moveaxis(image, -1, 0) / 255.0)[None]  # noqa: E731
    image_a, image_b = to_tensor(view_a.image), to_tensor(view_b.image)
    depth_b = torch.tensor(view_b.depth)[None, None]
    truth = view_a.camera.cam_from_world @ view_b.camera.world_from_cam
    truth = Pose(torch.tensor(truth.rotation), torch.tensor(truth.translation))
    twist = torch.tensor([0.03, -0.02, 0.02, 0.02, -0.015, 0.01], dtype=torch.float64)
    perturbation = Pose.exp(twist)
    initial = perturbation @ truth
    delta = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([delta], lr=0.003)

    def warp(pose):
        return warp_view_inverse(image_a, depth_b, view_a.camera, view_b.camera, pose)

    start = pose_error(initial, truth)
    print(f"step    0: rotation error {start[0]:.3f} deg, translation error {start[1]:.4f}")
    for step in range(1, steps + 1):
        optimizer.zero_grad()
        warped, valid = warp(Pose.exp(delta) @ initial)
        loss = photometric_loss(warped, image_b, valid & torch.tensor(view_b.mask))
        loss.backward()
        optimizer.step()
        if step % max(1, steps // 10) == 0 or step == steps:
            with torch.no_grad():
                angle, distance = pose_error(Pose.exp(delta) @ initial, truth)
            print(
                f"step {step:4d}: loss {loss.item():.4f}, rotation error {angle:.3f} deg, "
                f"translation error {distance:.4f}"
            )
    with torch.no_grad():
        final = Pose.exp(delta) @ initial
        end = pose_error(final, truth)
        panels = [caption(view_b.image[..., ::-1].copy(), "view B")]
        for name, pose in (("initial", initial), ("final", final)):
            warped, valid = warp(pose)
            image = np.moveaxis(warped[0].numpy(), 0, -1)
            error = np.abs(image - view_b.image / 255.0).mean(-1) * valid[0].numpy()
            to_u8 = lambda x: np.clip(x * 255, 0, 255).astype(np.uint8)  # noqa: E731
            panels.append(caption(to_u8(image)[..., ::-1].copy(), f"A warped, {name} pose"))
            heat = np.repeat(to_u8(np.clip(error * 4, 0, 1))[..., None], 3, axis=-1)
            panels.append(caption(heat, f"|error| x4, {name}"))
    print(f"rotation error {start[0]:.3f} -> {end[0]:.3f} deg")
    assert end[0] < start[0] and end[1] < start[1], "the pose error did not fall"
    path = save_image(output / "photometric_pose.png", side_by_side(panels))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""camgeo's inverse depth warp against Kornia's warp_frame_depth and depth_to_3d_v2 (pinhole).

Same inputs in float64. Kornia samples with ``grid_sample(align_corners=True,
padding_mode="zeros")``: pixel centres at integer coordinates, as camgeo's
convention, and zeros outside, camgeo's ``padding="constant"`` with ``fill=0``.
Compared where camgeo's mask is True (Kornia has no mask).
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.camera import Camera, create_camera
from camgeo.imaging import warp_view_inverse
from camgeo.lie import Pose

torch = pytest.importorskip("torch")
kornia = pytest.importorskip("kornia")


def _inputs(seed=3, batch=2, height=24, width=32):
    generator = torch.Generator().manual_seed(seed)
    image = torch.rand(batch, 3, height, width, generator=generator, dtype=torch.float64)
    depth = 2.0 + torch.rand(batch, 1, height, width, generator=generator, dtype=torch.float64)
    params = torch.tensor([[30.0, 31.0, 15.2, 11.7], [28.0, 28.5, 16.1, 11.1]], dtype=torch.float64)
    camera = Camera(
        create_camera(fx=30.0, image_size=(width, height)).model.with_params(params),
        None,
        (width, height),
    )
    twist = torch.tensor(
        [[0.1, -0.05, 0.08, 0.02, -0.03, 0.04], [-0.08, 0.06, -0.1, -0.03, 0.02, 0.01]],
        dtype=torch.float64,
    )
    return image, depth, camera, Pose.exp(twist)


@pytest.mark.parametrize("exact", [False, True])
def test_warp_frame_depth_agrees(exact):
    image, depth, camera, src_from_dst = _inputs()
    warped, valid = warp_view_inverse(image, depth, camera, camera, src_from_dst, exact=exact)
    reference = kornia.geometry.depth.warp_frame_depth(
        image, depth, src_from_dst.matrix(), camera.K
    )
    assert valid.float().mean() > 0.5
    mask = valid[:, None].expand_as(warped)
    torch.testing.assert_close(warped[mask], reference[mask], rtol=0, atol=1e-9)


def test_depth_to_3d_agrees():
    _, depth, camera, _ = _inputs()
    height, width = depth.shape[-2:]
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    pixels = torch.tensor(np.stack([u, v], -1).reshape(-1, 2))
    _, directions, valid = camera.backproject(pixels)
    points = directions / directions[..., 2:] * depth.reshape(2, -1, 1)
    reference = kornia.geometry.depth.depth_to_3d_v2(depth[:, 0], camera.K)
    assert valid.all()
    torch.testing.assert_close(points.reshape(2, height, width, 3), reference, rtol=0, atol=1e-9)

"""Inverse depth warping, forward and backward: camgeo's ``warp_view_inverse`` against Kornia's.

A batch of 4 x 3 x 480 x 640 float32 images is warped with a float32 depth
map, a pinhole camera (shared intrinsics) and per-item relative poses from
``Pose.exp(twist)``; one call computes the warp and the backward pass of
its sum with respect to the image, the depth and the twist (torch, CPU).
The reference is ``kornia.geometry.depth.warp_frame_depth`` on the same
inputs (its pose as ``Pose.exp(twist).matrix()``), ``grid_sample`` with
``align_corners=True`` and zeros padding, which camgeo's default
(``exact=False``, ``padding="constant"``, ``fill=0``) matches. Goal:
camgeo / Kornia <= 1.0. A second row times camgeo's exact array-API kernel
(``exact=True``) against the same reference.

Accuracy: the largest difference of the warped values from a float64 run of
the same warp, where camgeo's mask is True, for each library.
Without Kornia the reference columns read "-".
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import Pose
from camgeo.camera import create_camera
from camgeo.imaging import warp_view_inverse


def _inputs(torch, quick: bool, dtype):
    batch, height, width = (2, 48, 64) if quick else (4, 480, 640)
    generator = torch.Generator().manual_seed(11)
    image = torch.rand(batch, 3, height, width, generator=generator, dtype=torch.float64)
    depth = 2.0 + 2.0 * torch.rand(
        batch, 1, height, width, generator=generator, dtype=torch.float64
    )
    twist = torch.tensor([[0.05, -0.02, 0.03, 0.01, -0.02, 0.01]] * batch, dtype=torch.float64)
    twist = twist * torch.linspace(0.5, 1.5, batch, dtype=torch.float64)[:, None]
    focal = 0.8 * width
    camera = create_camera(
        fx=torch.tensor(focal, dtype=dtype),
        cx=torch.tensor((width - 1) / 2, dtype=dtype),
        cy=torch.tensor((height - 1) / 2, dtype=dtype),
        image_size=(width, height),
    )
    size = f"{batch}x3x{height}x{width} float32, fwd+bwd"
    return image.to(dtype), depth.to(dtype), twist.to(dtype), camera, size


def bench_inverse_warp(quick: bool) -> list[Row]:
    import torch

    try:
        import kornia
    except ImportError:
        kornia = None
    image, depth, twist, camera, size = _inputs(torch, quick, torch.float32)
    image64, depth64, twist64, camera64, _ = _inputs(torch, quick, torch.float64)
    truth, valid = warp_view_inverse(image64, depth64, camera64, camera64, Pose.exp(twist64))
    mask = valid[:, None].expand_as(truth)

    def run(warp):
        i, d = image.clone().requires_grad_(), depth.clone().requires_grad_()
        t = twist.clone().requires_grad_()
        out = warp(i, d, Pose.exp(t))
        out.sum().backward()
        return out.detach()

    def camgeo(exact):
        return lambda: run(
            lambda i, d, p: warp_view_inverse(i, d, camera, camera, p, exact=exact)[0]
        )

    def reference():
        K = camera.K.to(image.dtype)[None].expand(image.shape[0], 3, 3)
        return run(lambda i, d, p: kornia.geometry.depth.warp_frame_depth(i, d, p.matrix(), K))

    def error(out):
        return float((out.double() - truth)[mask].abs().max())

    rows = []
    ref_s, ref_error = float("nan"), float("nan")
    for name, exact in (
        ("warp_view_inverse (grid_sample)", False),
        ("warp_view_inverse (exact)", True),
    ):
        functions = [camgeo(exact)] + ([reference] if kornia is not None else [])
        times = _paired_times(functions, quick=quick)
        if kornia is not None:
            ref_s, ref_error = times[1], error(reference())
        rows.append(
            Row(
                name,
                size,
                times[0],
                "kornia warp_frame_depth" if kornia is not None else "-",
                ref_s,
                error(camgeo(exact)()),
                ref_error,
                "max abs vs float64",
            )
        )
    return rows


def _paired_times(functions, *, quick: bool, rounds: int = 5, repeat: int = 3) -> list[float]:
    """Median times measured in alternating rounds (the machine is shared)."""
    if quick:
        return [median_time(f, quick=True) for f in functions]
    samples = [[] for _ in functions]
    for _ in range(rounds):
        for times, function in zip(samples, functions, strict=True):
            times.append(median_time(function, quick=False, repeat=repeat, warmup=1))
    return [float(np.median(times)) for times in samples]


BENCHMARKS = [bench_inverse_warp]

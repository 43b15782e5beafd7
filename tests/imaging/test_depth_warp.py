"""Depth-based view warping: rendered ground truth, masks, bad input, batching and gradients."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.camera import Camera, create_camera
from camgeo.imaging import depth_warp as dw
from camgeo.imaging import warp_view_forward, warp_view_inverse
from camgeo.lie import Pose
from camgeo.testing.cameras import example_fisheye_lens
from camgeo.testing.render_scenes import make_rendered_scene, transfer_pixels

torch = pytest.importorskip("torch")

SHIFT = Pose(np.eye(3), [0.2, 0.0, 0.0])  # 1 px to the right at depth 2 with fx = 10


def _camera(width=8, height=6, fx=10.0, **kwargs):
    return create_camera(fx=fx, image_size=(width, height), **kwargs)


def _ramp(height=6, width=8):
    return np.arange(height * width, dtype=float).reshape(height, width)


# Rendered scenes: the inverse warp of view A into view B is view B -----------------------------


def _fisheye():
    lens, size = example_fisheye_lens()
    return Camera(lens, None, size).scaled(0.25)


CASES = {
    "pinhole": lambda: (None, (160, 120), "boxes", "z", {}),
    "distorted": lambda: (
        create_camera(fx=150.0, image_size=(160, 120), distortion={"k1": -0.2, "k2": 0.05}).model,
        (160, 120),
        "boxes",
        "z",
        {},
    ),
    "fisheye": lambda: (
        _fisheye().model,
        _fisheye().image_size,
        "plane",
        "range",
        {"distance": (0.5, 0.7)},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_inverse_warp_reproduces_the_rendered_view(case):
    model, size, kind, depth_kind, options = CASES[case]()
    scene = make_rendered_scene(
        3, kind=kind, model=model, image_size=size, num_views=2, azimuth_spread_deg=20.0, **options
    )
    view_a, view_b = scene.views
    width, height = size
    pixels = np.stack(np.meshgrid(np.arange(width), np.arange(height)), -1).reshape(-1, 2)
    expected_pixels, visible = transfer_pixels(view_b, view_a, pixels)
    visible = visible.reshape(height, width)
    depth = view_b.depth if depth_kind == "z" else view_b.distance
    # The geometry: warping a coordinate ramp gives the exact transferred pixel.
    columns = np.broadcast_to(np.arange(width, dtype=float), (height, width))
    warped_u, valid = warp_view_inverse(
        columns, depth, view_a.camera, view_b.camera, depth_kind=depth_kind
    )
    interior = visible & valid & (expected_pixels[:, 0].reshape(height, width) < width - 1.5)
    interior &= expected_pixels[:, 0].reshape(height, width) > 0.5
    assert interior.mean() > 0.1
    np.testing.assert_allclose(
        warped_u[interior], expected_pixels[:, 0].reshape(height, width)[interior], atol=1e-9
    )
    # The colours, where B's surface is visible from A: the error is the bilinear
    # resampling of a rendered texture; a pose off by 0.01 rad does clearly worse.
    image_a = view_a.image.astype(float)
    warped, valid = warp_view_inverse(
        image_a, depth, view_a.camera, view_b.camera, depth_kind=depth_kind
    )
    mask = valid & visible
    assert np.array_equal(valid & view_b.mask, valid)  # no depth -> masked
    error = np.abs(warped - view_b.image)[mask].mean(axis=-1)
    assert np.median(error) < 1.0
    src_from_dst = view_a.camera.cam_from_world @ view_b.camera.world_from_cam
    off = Pose.exp(np.array([0.0, 0.0, 0.0, 0.0, 0.01, 0.0])) @ src_from_dst
    wrong, wrong_valid = warp_view_inverse(
        image_a, depth, view_a.camera, view_b.camera, off, depth_kind=depth_kind
    )
    wrong_error = np.abs(wrong - view_b.image)[mask & wrong_valid].mean(axis=-1)
    assert error.mean() < 0.8 * wrong_error.mean()


# Small exact cases -------------------------------------------------------------------------------


def test_identity_pose_gives_the_image_back(backend):
    image = backend.asarray(_ramp()[None, None] if backend.name == "torch" else _ramp())
    depth = backend.asarray(np.full((6, 8), 3.0))
    camera = _camera(distortion={"k1": -0.1})
    warped, valid = warp_view_inverse(image, depth, camera, camera)
    np.testing.assert_allclose(backend.to_numpy(warped).reshape(6, 8), _ramp(), atol=1e-9)
    assert backend.to_numpy(valid).all()


def test_shift_and_border():
    warped, valid = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), _camera(), _camera(), SHIFT)
    np.testing.assert_allclose(warped[:, :-1], _ramp()[:, 1:])
    assert valid[:, :-1].all() and not valid[:, -1].any()
    assert (warped[:, -1] == 0).all()
    edge, valid_edge = warp_view_inverse(
        _ramp(), np.full((6, 8), 2.0), _camera(), _camera(), SHIFT, padding="edge", fill=-1.0
    )
    np.testing.assert_array_equal(valid_edge, valid)
    np.testing.assert_array_equal(edge[:, -1], _ramp()[:, -1])  # outside: the padding rule
    depth = np.full((6, 8), 2.0)
    depth[0, 0] = np.nan
    masked, _ = warp_view_inverse(
        _ramp(), depth, _camera(), _camera(), SHIFT, padding="mask", fill=-1
    )
    assert (masked[:, -1] == -1).all() and masked[0, 0] == -1
    edge, _ = warp_view_inverse(
        _ramp(), depth, _camera(), _camera(), SHIFT, padding="edge", fill=-1
    )
    assert edge[0, 0] == -1  # no depth: fill under every padding


def test_depth_without_value_is_masked_not_raised():
    depth = np.full((6, 8), 2.0)
    depth[1, 2], depth[2, 3], depth[3, 4] = 0.0, np.nan, -1.0
    warped, valid = warp_view_inverse(_ramp(), depth, _camera(), _camera(), SHIFT, fill=-5.0)
    assert not valid[1, 2] and not valid[2, 3] and not valid[3, 4]
    assert warped[1, 2] == warped[2, 3] == warped[3, 4] == -5.0
    assert valid.sum() == 6 * 7 - 3
    assert np.isfinite(warped).all()


def test_points_behind_the_source_camera_are_masked():
    behind = Pose(np.eye(3), [0.0, 0.0, -5.0])  # every point (depth 2) is behind the source
    warped, valid = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), _camera(), _camera(), behind)
    assert not valid.any() and (warped == 0).all()


def test_given_pose_ignores_the_cameras_poses():
    far = Pose.exp(np.array([5.0, -3.0, 2.0, 0.3, 0.2, -0.1]))
    moved_src = Camera(_camera().model, far, (8, 6))
    moved_dst = Camera(_camera().model, far.inverse(), (8, 6))
    given = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), moved_src, moved_dst, SHIFT)
    plain = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), _camera(), _camera(), SHIFT)
    for a, b in zip(given, plain, strict=True):
        np.testing.assert_array_equal(a, b)


def test_composed_pose_from_the_cameras():
    camera_dst = Camera(
        _camera().model, Pose.exp(np.array([0.1, 0.0, 0.2, 0.0, 0.05, 0.0])), (8, 6)
    )
    camera_src = Camera(_camera().model, SHIFT @ camera_dst.cam_from_world, (8, 6))
    composed = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), camera_src, camera_dst)
    plain = warp_view_inverse(_ramp(), np.full((6, 8), 2.0), _camera(), _camera(), SHIFT)
    np.testing.assert_allclose(composed[0], plain[0], atol=1e-9)
    np.testing.assert_array_equal(composed[1], plain[1])


def test_range_depth_matches_z_depth():
    camera = _camera(distortion={"k1": 0.05})
    depth_z = np.full((6, 8), 2.0)
    rays, _ = camera.model.unproject(dw._pixel_grid(np, 8, 6, np.float64, None))
    depth_range = (depth_z.reshape(-1) / rays[:, 2]).reshape(6, 8)
    pose = Pose.exp(np.array([0.05, 0.02, 0.0, 0.01, 0.02, 0.0]))
    z = warp_view_inverse(_ramp(), depth_z, camera, camera, pose)
    r = warp_view_inverse(_ramp(), depth_range, camera, camera, pose, depth_kind="range")
    np.testing.assert_allclose(z[0], r[0], atol=1e-9)
    np.testing.assert_array_equal(z[1], r[1])


def test_nearest_and_dtypes():
    image = (_ramp() * 4).astype(np.uint8)
    pose = Pose(np.eye(3), [0.23, 0.0, 0.0])  # 1.15 px
    warped, valid = warp_view_inverse(
        image, np.full((6, 8), 2.0), _camera(), _camera(), pose, interpolation="nearest"
    )
    assert warped.dtype == np.uint8
    np.testing.assert_array_equal(warped[:, :-1], image[:, 1:])
    image32 = torch.tensor(_ramp(), dtype=torch.float32)[None, None]
    depth32 = torch.full((1, 1, 6, 8), 2.0, dtype=torch.float32)
    warped32, valid32 = warp_view_inverse(image32, depth32, _camera(), _camera(), SHIFT)
    assert warped32.dtype == torch.float32 and valid32.dtype == torch.bool
    np.testing.assert_allclose(warped32[0, 0, :, :-1].numpy(), _ramp()[:, 1:], atol=1e-4)


def test_undistorted_pinhole_projection_matches_the_model(rng):
    for camera in (_camera(), create_camera(fx=10.0, fy=12.0, cx=3.0, cy=2.0, skew=0.5)):
        points = rng.normal(size=(2, 50, 3))
        points[0, :5, 2] = [0.0, -1.0, 1e-3, -0.0, 2.0]
        pixels, valid = dw._project(np, camera.model, points)
        expected, expected_valid = camera.model.project(points)
        np.testing.assert_array_equal(valid, expected_valid)
        np.testing.assert_allclose(pixels[valid], expected[valid], rtol=1e-13, atol=1e-9)


# Bad input ---------------------------------------------------------------------------------------


def test_bad_input_raises():
    depth = np.full((6, 8), 2.0)
    with pytest.raises(ValueError, match="depth_dst has size \\(7, 6\\).*camera_dst.image_size"):
        warp_view_inverse(_ramp(), np.full((6, 7), 2.0), _camera(), _camera())
    with pytest.raises(ValueError, match="image_src has size \\(8, 6\\).*camera_src.image_size"):
        warp_view_inverse(_ramp(), depth, _camera(9, 6), _camera())
    unsized = Camera(_camera().model)
    with pytest.raises(ValueError, match="image_src has size \\(8, 6\\) but depth_dst has size"):
        warp_view_inverse(_ramp(), np.full((5, 8), 2.0), unsized, unsized)
    with pytest.raises(ValueError, match="image_src has size \\(8, 6\\) but depth_src has size"):
        warp_view_forward(_ramp(), np.full((6, 7), 2.0), unsized, unsized)
    # A pose gone NaN (as from a diverged optimizer; the Pose constructor refuses NaN).
    nan_pose = Pose._trusted(np.eye(3), np.array([np.nan, 0.0, 0.0]), None)
    with pytest.raises(ValueError, match="src_from_dst.translation"):
        warp_view_inverse(_ramp(), depth, _camera(), _camera(), nan_pose)
    with pytest.raises(ValueError, match="dst_from_src.translation"):
        warp_view_forward(_ramp(), depth, _camera(), _camera(), nan_pose)
    with pytest.raises(ValueError, match="camera_dst.cam_from_world"):
        warp_view_inverse(_ramp(), depth, _camera(), Camera(_camera().model, nan_pose, (8, 6)))
    with pytest.raises(ValueError, match="depth_kind"):
        warp_view_inverse(_ramp(), depth, _camera(), _camera(), depth_kind="disparity")
    with pytest.raises(TypeError, match="depth_dst is a torch tensor"):
        warp_view_inverse(_ramp(), torch.tensor(depth), _camera(), _camera())
    with pytest.raises(TypeError, match="camera_src must be a Camera"):
        warp_view_inverse(_ramp(), depth, _camera().model, _camera())
    with pytest.raises(TypeError, match="src_from_dst must be a Pose"):
        warp_view_inverse(_ramp(), depth, _camera(), _camera(), np.eye(4))
    with pytest.raises(ValueError, match="must have shape \\(..., 1, H, W\\)"):
        warp_view_inverse(torch.zeros(1, 2, 6, 8), torch.ones(1, 2, 6, 8), _camera(), _camera())
    with pytest.raises(ValueError, match="batch shape"):
        warp_view_inverse(torch.zeros(2, 1, 6, 8), torch.ones(3, 1, 6, 8), _camera(), _camera())


# Batches, the grid_sample path and gradients ------------------------------------------------


def _batched_inputs(dtype=torch.float64, height=6, width=8):
    generator = torch.Generator().manual_seed(7)
    image = torch.rand(2, 2, height, width, generator=generator, dtype=dtype)
    depth = 2.0 + torch.rand(2, 1, height, width, generator=generator, dtype=dtype)
    params = torch.tensor([[10.0, 10.5, 3.6, 2.4], [9.0, 9.5, 3.4, 2.6]], dtype=dtype)
    model = _camera(width, height).model.with_params(params)
    camera = Camera(model, None, (width, height))
    twist = torch.tensor(
        [[0.05, -0.03, 0.02, 0.01, -0.02, 0.03], [-0.04, 0.02, 0.01, 0.0, 0.03, 0.0]], dtype=dtype
    )
    return image, depth, camera, twist


def test_batch_equals_items():
    image, depth, camera, twist = _batched_inputs()
    warped, valid = warp_view_inverse(image, depth, camera, camera, Pose.exp(twist))
    assert warped.shape == (2, 2, 6, 8) and valid.shape == (2, 6, 8)
    for b in range(2):
        item, item_valid = warp_view_inverse(
            image[b], depth[b], camera[b], camera[b], Pose.exp(twist[b])
        )
        torch.testing.assert_close(warped[b], item, rtol=0, atol=1e-12)
        assert torch.equal(valid[b], item_valid)
    # One image for a batch of cameras broadcasts.
    shared, _ = warp_view_inverse(image[0], depth[0], camera, camera, Pose.exp(twist))
    assert shared.shape == (2, 2, 6, 8)


@pytest.mark.parametrize("padding", ["constant", "edge", "mask"])
def test_grid_sample_path_matches_the_exact_kernel(padding):
    image, depth, camera, twist = _batched_inputs()
    pose = Pose.exp(twist * 4)  # pixels beyond the border too
    fast = warp_view_inverse(image, depth, camera, camera, pose, padding=padding)
    exact = warp_view_inverse(image, depth, camera, camera, pose, padding=padding, exact=True)
    assert exact[1].any() and not exact[1].all()
    torch.testing.assert_close(fast[0], exact[0], rtol=0, atol=1e-12)
    assert torch.equal(fast[1], exact[1])
    image32, depth32 = image.float(), depth.float()
    fast32 = warp_view_inverse(image32, depth32, camera, camera, pose, padding=padding)
    torch.testing.assert_close(fast32[0].double(), exact[0], rtol=0, atol=1e-4)


@pytest.mark.parametrize("exact", [False, True])
def test_gradcheck_every_input(exact):
    image, depth, camera, twist = _batched_inputs()
    image, depth, twist = image[:1], depth[:1], twist[:1] * 0.3
    params = camera.model.params[:1]
    template = camera.model

    def warp(image, depth, twist, params):
        cam = Camera(template.with_params(params), None, (8, 6))
        warped, _ = warp_view_inverse(image, depth, cam, cam, Pose.exp(twist), exact=exact)
        return warped

    inputs = [image, depth, twist, params]
    for index in range(4):

        def only(x, index=index):
            args = list(inputs)
            args[index] = x
            return warp(*args)

        x = inputs[index].clone().requires_grad_()
        assert torch.autograd.gradcheck(only, (x,), eps=1e-6, atol=1e-6), index


def test_nearest_has_no_gradient_in_the_coordinates():
    image, depth, camera, twist = _batched_inputs()
    depth = depth.clone().requires_grad_()
    image = image.clone().requires_grad_()
    warped, _ = warp_view_inverse(
        image, depth, camera, camera, Pose.exp(twist), interpolation="nearest"
    )
    warped.sum().backward()
    assert depth.grad is None or torch.count_nonzero(depth.grad) == 0
    assert torch.count_nonzero(image.grad) > 0


def test_torch_matches_numpy():
    image, depth, camera, twist = _batched_inputs()
    warped, valid = warp_view_inverse(image[0], depth[0], camera[0], camera[0], Pose.exp(twist[0]))
    np_camera = Camera(camera.model[0].with_params(camera.model.params[0].numpy()), None, (8, 6))
    np_warped, np_valid = warp_view_inverse(
        np.moveaxis(image[0].numpy(), 0, -1),
        depth[0, 0].numpy(),
        np_camera,
        np_camera,
        Pose.exp(twist[0].numpy()),
    )
    np.testing.assert_allclose(np.moveaxis(warped.numpy(), 0, -1), np_warped, atol=1e-12)
    np.testing.assert_array_equal(valid.numpy(), np_valid)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="torch sees no GPU")
def test_gpu_matches_cpu():
    image, depth, camera, twist = _batched_inputs()
    cuda = Camera(camera.model.with_params(camera.model.params.cuda()), None, (8, 6))
    twist_cuda = twist.cuda().requires_grad_()
    warped, valid = warp_view_inverse(image.cuda(), depth.cuda(), cuda, cuda, Pose.exp(twist_cuda))
    warped.sum().backward()
    cpu, cpu_valid = warp_view_inverse(image, depth, camera, camera, Pose.exp(twist))
    assert warped.device.type == "cuda" and twist_cuda.grad is not None
    torch.testing.assert_close(warped.cpu(), cpu, rtol=0, atol=1e-10)
    assert torch.equal(valid.cpu(), cpu_valid)


# The forward warp --------------------------------------------------------------------------------


def test_forward_shift_and_holes():
    warped, valid = warp_view_forward(_ramp(), np.full((6, 8), 2.0), _camera(), _camera(), SHIFT)
    np.testing.assert_array_equal(warped[:, 1:], _ramp()[:, :-1])
    assert valid[:, 1:].all() and not valid[:, 0].any()
    # Magnification: a camera with twice the focal length sees holes.
    big = _camera(16, 12, fx=20.0)
    warped, valid = warp_view_forward(
        _ramp(), np.full((6, 8), 2.0), _camera(), big, Pose.identity()
    )
    assert warped.shape == (12, 16) and 0.2 < valid.mean() < 0.3


def test_forward_z_buffer_keeps_the_nearest_surface():
    depth = np.full((6, 8), 4.0)
    depth[:, 4:] = 2.0  # the right half is nearer
    # Moving the destination to the right by 0.4 shifts the near half by 2 px, the far by 1 px.
    pose = Pose(np.eye(3), [-0.4, 0.0, 0.0])
    warped, valid = warp_view_forward(_ramp(), depth, _camera(), _camera(), pose)
    # Column 3 receives the far pixel 4 and nothing nearer; column 2 far pixel 3 ... the near
    # pixels (columns 4..7) land on 2..5 and hide the far ones that land there.
    np.testing.assert_array_equal(warped[:, 2:6], _ramp()[:, 4:8])
    np.testing.assert_array_equal(warped[:, 0:2], _ramp()[:, 1:3])
    assert not valid[:, 6:].any()


def test_forward_torch_matches_numpy_and_is_differentiable_in_the_image():
    image, depth, camera, twist = _batched_inputs()
    image = image.clone().requires_grad_()
    warped, valid = warp_view_forward(image, depth, camera, camera, Pose.exp(twist))
    assert warped.shape == (2, 2, 6, 8) and valid.shape == (2, 6, 8)
    warped.sum().backward()
    assert image.grad.sum() == valid.sum() * 2
    np_camera = Camera(
        camera.model[1].with_params(camera.model.params[1].detach().numpy()), None, (8, 6)
    )
    np_warped, np_valid = warp_view_forward(
        np.moveaxis(image[1].detach().numpy(), 0, -1),
        depth[1, 0].numpy(),
        np_camera,
        np_camera,
        Pose.exp(twist[1].numpy()),
    )
    np.testing.assert_array_equal(np.moveaxis(warped[1].detach().numpy(), 0, -1), np_warped)
    np.testing.assert_array_equal(valid[1].numpy(), np_valid)


def test_forward_then_inverse_agree_where_both_see():
    camera = _camera(distortion={"k1": -0.05})
    pose = Pose.exp(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]))
    depth = np.full((6, 8), 2.0)
    forward, fvalid = warp_view_forward(_ramp(), depth, camera, camera, pose, fill=-1)
    inverse, ivalid = warp_view_inverse(
        _ramp(), depth, camera, camera, pose.inverse(), interpolation="nearest"
    )
    both = fvalid & ivalid
    assert both.mean() > 0.5
    np.testing.assert_array_equal(forward[both], inverse[both])

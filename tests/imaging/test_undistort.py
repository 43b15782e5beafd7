"""Undistortion maps, undistort_image, optimal_new_camera and the ground-plane virtual cameras.

What is checked: the compiled map kernel against the array-API reference
(same maps, same masks), every valid map entry sending the output ray to the
source pixel that sees it (any model into any other, with rotations), round
trips of an image of a known function, straight lines after undistortion,
reuse of the maps, the validity masks (past a fold, outside a field of view),
NumPy / torch parity and gradients, the choice of the new camera (alpha,
balance), the bird's-eye views, and bad input. The agreement with OpenCV's
maps and images lives in ``tests/reference/test_opencv_undistort_image.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel, undistort_pixels
from camgeo.homogeneous import apply_homography
from camgeo.imaging import (
    UndistortionMaps,
    apply_maps,
    ground_plane_homography,
    optimal_new_camera,
    sample_image,
    top_down_camera,
    undistort_image,
    undistortion_maps,
    warp_image_inverse,
)
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.testing import look_at
from camgeo.testing.cameras import (
    example_fisheye_lens,
    folding_lens,
    random_fisheye_model,
    random_pinhole_model,
    strong_rational_lens,
)


def camera_of(made, scale=1.0) -> Camera:
    model, size = made
    camera = Camera(model, None, size)
    return camera if scale == 1.0 else camera.scaled(scale)


def pinhole(fx, size, *, cx=None, cy=None, skew=None) -> Camera:
    width, height = size
    cx = (width - 1) / 2 if cx is None else cx
    cy = (height - 1) / 2 if cy is None else cy
    return Camera(PinholeModel.from_intrinsics(fx, fx, cx, cy, skew=skew), None, size)


def rotation(rotvec) -> np.ndarray:
    return so3.exp(np.asarray(rotvec, dtype=np.float64))


def exact_source_pixels(camera, new_camera, src_cam_from_new_cam=None):
    """float64 source pixels (H, W, 2) and validity (H, W), straight from the models."""
    width, height = new_camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    grid = np.stack([us.ravel(), vs.ravel()], axis=-1)
    rays, valid = new_camera.model.unproject(grid)
    if src_cam_from_new_cam is not None:
        rays = rays @ np.asarray(src_cam_from_new_cam).T
    pixels, valid_src = camera.model.project(rays)
    return pixels.reshape(height, width, 2), (valid & valid_src).reshape(height, width)


def reference_maps(*args, **kwargs) -> UndistortionMaps:
    with _compiled.references():
        return undistortion_maps(*args, **kwargs)


def render(camera, colour_of_normalized, supersample=1):
    """The image (float64, H x W) a camera takes of a function of normalized coordinates.

    ``colour_of_normalized(xy)`` gives the value seen along the direction
    (x, y, 1) of the camera frame; pixels whose ray does not meet z = 1 get 0.
    """
    width, height = camera.image_size
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    total = np.zeros((height, width))
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    for dv in offsets:
        for du in offsets:
            pixels = np.stack([(us + du).ravel(), (vs + dv).ravel()], axis=-1)
            normalized, valid = undistort_pixels(pixels, camera)
            values = np.where(valid, colour_of_normalized(normalized), 0.0)
            total += values.reshape(height, width)
    return total / supersample**2


def smooth(xy):
    return 0.5 + 0.4 * np.sin(3.0 * xy[:, 0] + 1.0) * np.cos(2.0 * xy[:, 1] - 0.5)


def eroded(mask, steps):
    out = mask.copy()
    for _ in range(steps):
        out[1:-1, 1:-1] &= out[:-2, 1:-1] & out[2:, 1:-1] & out[1:-1, :-2] & out[1:-1, 2:]
        out[0, :] = out[-1, :] = out[:, 0] = out[:, -1] = False
    return out


# The compiled kernel against the reference ---------------------------------------------------

KERNEL_CASES = {
    "pinhole-0": lambda: pinhole(200.0, (96, 64)),
    "pinhole-4": lambda: camera_of(random_pinhole_model(1, 4, (96, 64))),
    "pinhole-5-skew": lambda: camera_of(random_pinhole_model(2, 5, (96, 64), skew=True)),
    "pinhole-8": lambda: camera_of(random_pinhole_model(3, 8, (96, 64))),
    "pinhole-12": lambda: camera_of(random_pinhole_model(4, 12, (96, 64))),
    "pinhole-14": lambda: camera_of(random_pinhole_model(5, 14, (96, 64))),
    "strong-rational": lambda: camera_of(strong_rational_lens(), 0.1),
    "folding": lambda: camera_of(folding_lens(), 0.1),
    "fisheye": lambda: camera_of(example_fisheye_lens(), 0.1),
    "fisheye-random-skew": lambda: camera_of(random_fisheye_model(6, (96, 80), skew=True)),
}


@pytest.mark.parametrize("case", sorted(KERNEL_CASES))
@pytest.mark.parametrize("rotated", [False, True])
def test_undistortion_maps_compiled_kernel_matches_the_reference(case, rotated):
    camera = KERNEL_CASES[case]()
    width, height = camera.image_size
    # A new camera with skew and an off-centre principal point, wider than the source.
    new_camera = pinhole(
        0.6 * float(camera.model.fx), (width + 7, height - 5), cx=40.3, cy=33.1, skew=1.5
    )
    turn = rotation([0.3, -0.5, 0.2]) if rotated else None
    fast = undistortion_maps(camera, new_camera, src_cam_from_new_cam=turn)
    slow = reference_maps(camera, new_camera, src_cam_from_new_cam=turn)
    assert fast.map_x.dtype == np.float32 and fast.map_x.shape == (height - 5, width + 7)
    np.testing.assert_array_equal(fast.valid, slow.valid)
    np.testing.assert_array_equal(fast.in_image, slow.in_image)
    assert fast.valid.any()
    # float32 rounding of the same float64 values (a few ulps at most).
    for a, b in ((fast.map_x, slow.map_x), (fast.map_y, slow.map_y)):
        np.testing.assert_allclose(a[fast.valid], b[fast.valid], rtol=4e-7, atol=2e-5)
        np.testing.assert_array_equal(a[~fast.valid], b[~fast.valid])
    exact, valid = exact_source_pixels(camera, new_camera, turn)
    np.testing.assert_array_equal(valid, fast.valid)
    # float32 storage: half an ulp, 6e-8 relative (entries far outside the image are large).
    error = np.abs(fast.pixels - exact)[valid]
    assert (error <= 6e-8 * np.abs(exact[valid]) + 1e-9).all()


def test_undistortion_maps_default_new_camera_is_the_pinhole_with_the_same_K():
    camera = camera_of(random_pinhole_model(7, 5, (80, 60), skew=True))
    maps = undistortion_maps(camera)
    K = np.asarray(camera.model.K)
    explicit = Camera(PinholeModel.from_K(K), None, camera.image_size)
    same = undistortion_maps(camera, explicit)
    np.testing.assert_array_equal(maps.map_x, same.map_x)
    np.testing.assert_array_equal(maps.map_y, same.map_y)
    assert maps.source_size == maps.output_size == (80, 60)
    assert maps.pixels.shape == (60, 80, 2) and maps.valid.dtype == bool
    assert "UndistortionMaps(NumPy float32" in repr(maps)


# Any model into any other ---------------------------------------------------------------------

PAIRS = {
    "rational->pinhole": lambda: (camera_of(strong_rational_lens(), 0.1), None, None),
    "fisheye->rotated-pinhole": lambda: (
        camera_of(example_fisheye_lens(), 0.1),
        Camera.from_fov(fov_deg=70.0, image_size=(60, 50)),
        rotation([0.0, 1.2, 0.0]),  # 69 degrees to the side, past the image's edge at 0 deg
    ),
    "pinhole->fisheye": lambda: (
        pinhole(40.0, (96, 64)),
        Camera.from_fov(fov_deg=200.0, image_size=(80, 80), model="kannala_brandt"),
        None,
    ),
    "fisheye->rotated-fisheye": lambda: (
        camera_of(example_fisheye_lens(), 0.1),
        camera_of(random_fisheye_model(8, (70, 60))),
        rotation([0.4, 0.1, -0.3]),
    ),
    "distorted->distorted": lambda: (
        camera_of(random_pinhole_model(9, 8, (96, 64))),
        camera_of(random_pinhole_model(10, 12, (90, 70))),
        rotation([0.05, -0.1, 0.02]),
    ),
}


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_undistortion_maps_send_each_ray_to_the_source_pixel_that_sees_it(pair):
    camera, new_camera, turn = PAIRS[pair]()
    if new_camera is None:
        new_camera = Camera(
            PinholeModel.from_K(np.asarray(camera.model.K)), None, camera.image_size
        )
    maps = undistortion_maps(camera, new_camera, src_cam_from_new_cam=turn)
    width, height = new_camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays_new, _ = new_camera.model.unproject(np.stack([us.ravel(), vs.ravel()], axis=-1))
    expected = rays_new if turn is None else rays_new @ turn.T
    seen, ok = camera.model.unproject(maps.pixels.reshape(-1, 2).astype(np.float64))
    valid = maps.valid.ravel()
    assert valid.sum() > 0.3 * valid.size
    assert ok[valid].all()
    angle = np.arccos(np.clip(np.sum(seen * expected, axis=-1), -1.0, 1.0))[valid]
    # float32 map entries: 1e-5 px over focal lengths of 20 px and more.
    assert angle.max() < 2e-5


def test_pinhole_into_a_rotated_pinhole_is_the_rotation_homography():
    camera = pinhole(120.0, (160, 120))
    new_camera = pinhole(100.0, (150, 110), cx=60.0, cy=50.0)
    turn = rotation([0.2, 1.1, -0.1])  # 63 degrees: part of the view is behind the source
    maps = undistortion_maps(camera, new_camera, src_cam_from_new_cam=turn)
    src_from_new = np.asarray(camera.model.K) @ turn @ np.linalg.inv(np.asarray(new_camera.K))
    width, height = new_camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    grid = np.stack([us.ravel(), vs.ravel()], axis=-1)
    expected, _ = apply_homography(src_from_new, grid)
    z = (np.concatenate([grid, np.ones((len(grid), 1))], axis=1) @ src_from_new.T)[:, 2]
    valid = maps.valid.ravel()
    np.testing.assert_array_equal(valid, z > 0)  # behind the source: no source pixel
    assert 0.1 < valid.mean() < 0.9
    np.testing.assert_allclose(maps.pixels.reshape(-1, 2)[valid], expected[valid], atol=2e-4)


# Round trips and straight lines ---------------------------------------------------------------


@pytest.mark.parametrize("exact", [False, True])
def test_undistort_image_of_a_known_function_gives_the_function_back(exact):
    camera = camera_of(strong_rational_lens(), 0.25)  # 480 x 270, 76 degrees at the corners
    source = render(camera, smooth).astype(np.float32)
    new_camera = optimal_new_camera(camera, alpha=0.0)
    result = undistort_image(source, camera, new_camera, exact=exact)
    width, height = new_camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    fx, fy, cx, cy = (float(v) for v in new_camera.model.params[:4])
    normalized = np.stack([((us - cx) / fx).ravel(), ((vs - cy) / fy).ravel()], axis=-1)
    expected = smooth(normalized).reshape(height, width)
    inside = eroded(undistortion_maps(camera, new_camera).in_image, 1)
    assert inside.mean() > 0.95
    # Bilinear interpolation of a function that changes by < 0.01 per source pixel, plus
    # remap's 1/32 px fixed point on the fast path.
    assert np.abs(result - expected)[inside].max() < 2e-3


def test_undistort_image_then_distort_back_is_the_image_away_from_borders():
    camera = camera_of(random_pinhole_model(11, 8, (160, 120)))
    source = render(camera, smooth)
    wide = optimal_new_camera(camera, alpha=1.0, new_image_size=(320, 240))
    undistorted = undistort_image(source, camera, wide, exact=True)
    back = undistort_image(undistorted, wide, camera, exact=True)  # the pinhole into the lens
    inside = eroded(undistortion_maps(wide, camera).in_image, 2)
    assert inside.mean() > 0.9
    assert np.abs(back - source)[inside].max() < 2e-3


def checkerboard(squares=(10, 7), size=0.2):
    """A board of squares on the normalized plane, centred on the axis, with a white margin."""
    cols, rows = squares

    def colour(xy):
        i = np.floor(xy[:, 0] / size + cols / 2)
        j = np.floor(xy[:, 1] / size + rows / 2)
        on_board = (i >= 0) & (i < cols) & (j >= 0) & (j < rows)
        margin = (i >= -1) & (i <= cols) & (j >= -1) & (j <= rows)
        return np.where(on_board, 255.0 * ((i + j) % 2), np.where(margin, 255.0, 128.0))

    corners_x = (np.arange(1, cols) - cols / 2) * size
    corners_y = (np.arange(1, rows) - rows / 2) * size
    cx, cy = np.meshgrid(corners_x, corners_y)  # rows of corners, (rows - 1, cols - 1)
    return colour, np.stack([cx, cy], axis=-1)


def line_residuals(points):
    """Largest distance of each row of points (R, N, 2) from its least-squares line."""
    out = []
    for row in points:
        centred = row - row.mean(axis=0)
        _, s, _ = np.linalg.svd(centred, full_matrices=False)
        normal_spread = s[-1] / np.sqrt(len(row))
        out.append(normal_spread)
    # Also the largest single distance, through the line's normal.
    worst = []
    for row in points:
        centred = row - row.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        worst.append(np.abs(centred @ vt[-1]).max())
    return np.array(worst)


def test_straight_lines_stay_straight_after_undistortion():
    cv2 = pytest.importorskip("cv2")
    camera = camera_of(strong_rational_lens(), 1 / 3)  # 640 x 360
    colour, corners_normalized = checkerboard()
    # 5 x 5 supersampling: the source's antialiased edges, which the periphery of this lens
    # compresses by half, carry the sub-pixel edge positions that the undistortion restores
    # (with 3 x 3 the box filter's aliasing alone bends the detected rows by 0.15 px).
    source = render(camera, colour, supersample=5)
    new_camera = Camera(PinholeModel.from_K(np.asarray(camera.model.K)), None, camera.image_size)
    undistorted = undistort_image(np.round(source).astype(np.uint8), camera, new_camera)
    found, corners = cv2.findChessboardCornersSB(undistorted, (9, 6))
    assert found
    corners = corners.reshape(6, 9, 2)
    if corners[0, 0, 0] > corners[0, -1, 0]:
        corners = corners[:, ::-1]
    if corners[0, 0, 1] > corners[-1, 0, 1]:
        corners = corners[::-1]
    # Where the pinhole camera sees the corners, and the rows and columns are straight.
    flat = corners_normalized.reshape(-1, 2)
    expected, _ = new_camera.model.project(np.concatenate([flat, np.ones((len(flat), 1))], 1))
    # Measured: 0.10 px from the pinhole projection, 0.06 px from a straight line (the
    # detector on an ideal rendering of the pinhole view: 0.11 and 0.02).
    assert np.abs(corners.reshape(-1, 2) - expected).max() < 0.2
    assert line_residuals(corners).max() < 0.1
    assert line_residuals(np.swapaxes(corners, 0, 1)).max() < 0.1
    # The test can fail: in the distorted image the same rows bend by pixels.
    distorted, _ = camera.model.project(np.concatenate([flat, np.ones((len(flat), 1))], 1))
    assert line_residuals(distorted.reshape(6, 9, 2)).max() > 5.0


# Reuse ---------------------------------------------------------------------------------------


def test_maps_are_computed_once_and_reused_for_every_frame(rng):
    camera = camera_of(random_pinhole_model(12, 5, (64, 48)))
    new_camera = optimal_new_camera(camera, alpha=0.5)
    maps = undistortion_maps(camera, new_camera)
    for _ in range(3):
        frame = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
        first = maps(frame)
        np.testing.assert_array_equal(first, maps(frame))
        np.testing.assert_array_equal(first, apply_maps(frame, maps))
        np.testing.assert_array_equal(first, undistort_image(frame, camera, maps=maps))
        np.testing.assert_array_equal(first, undistort_image(frame, camera, new_camera))
        assert first.shape == (48, 64, 3) and first.dtype == np.uint8


def test_apply_maps_keeps_dtypes_channels_and_layouts(rng):
    camera = camera_of(random_pinhole_model(13, 4, (40, 30)))
    maps = undistortion_maps(camera)
    for dtype in ("uint8", "uint16", "int16", "float32", "float64"):
        for shape in ((30, 40), (30, 40, 1), (30, 40, 3), (30, 40, 6)):
            image = (rng.uniform(0, 200, size=shape)).astype(dtype)
            out = maps(image)
            assert out.shape == shape and out.dtype == np.dtype(dtype)
            exact = maps(image, exact=True)
            assert exact.shape == shape and exact.dtype == np.dtype(dtype)
            floats = maps(image, output_dtype="float64", exact=True)
            assert floats.dtype == np.float64


# Validity masks ------------------------------------------------------------------------------


def test_validity_mask_past_the_fold_of_the_source_lens():
    camera = camera_of(folding_lens(), 0.5)  # 640 x 360, the fold 189 px from the centre
    maps = undistortion_maps(camera)
    width, height = camera.image_size
    fx, fy, cx, cy = (float(v) for v in camera.model.params[:4])
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    radius = np.hypot((us - cx) / fx, (vs - cy) / fy)
    r_max = float(camera.model.max_normalized_radius)
    np.testing.assert_array_equal(maps.valid, radius < r_max)
    assert 0.3 < maps.valid.mean() < 0.95
    image = np.full((height, width), 200, dtype=np.uint8)
    for padding in ("constant", "edge", "mask"):
        result = undistort_image(image, camera, padding=padding, fill=7)
        values, mask = result if padding == "mask" else (result, None)
        assert (values[~maps.valid] == 7).all()
        assert (values[eroded(maps.valid, 1)] == 200).all()
        if mask is not None:
            np.testing.assert_array_equal(mask, maps.in_image)


def test_validity_mask_past_the_fold_of_the_new_lens():
    source = pinhole(300.0, (640, 360))
    folding = camera_of(folding_lens(), 0.5)
    maps = undistortion_maps(source, folding)  # re-distort: the pinhole as the folding lens sees
    width, height = folding.image_size
    fx, fy, cx, cy = (float(v) for v in folding.model.params[:4])
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    distorted_radius = np.hypot((us - cx) / fx, (vs - cy) / fy)
    np.testing.assert_array_equal(
        maps.valid, distorted_radius < float(folding.model.max_distorted_radius)
    )


def test_validity_mask_outside_the_source_field_of_view():
    # A 200-degree fisheye virtual camera over a pinhole: rays 90 degrees or more from the
    # pinhole's axis have no source pixel.
    source = pinhole(60.0, (200, 200))
    fisheye = Camera.from_fov(fov_deg=200.0, image_size=(101, 101), model="kannala_brandt")
    maps = undistortion_maps(source, fisheye)
    width, height = fisheye.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays, _ = fisheye.model.unproject(np.stack([us.ravel(), vs.ravel()], axis=-1))
    np.testing.assert_array_equal(maps.valid.ravel(), rays[:, 2] > 0)
    assert 0.4 < maps.valid.mean() < 0.95
    # A pinhole turned away from the source sees nothing of it.
    away = undistortion_maps(
        source, pinhole(60.0, (50, 40)), src_cam_from_new_cam=rotation([0.0, np.pi, 0.0])
    )
    assert not away.valid.any()
    out = away(np.full((200, 200), 9, dtype=np.uint8), fill=3)
    assert (out == 3).all()


# Torch ----------------------------------------------------------------------------------------


def torch_camera(camera, torch, requires_grad=False):
    params = torch.tensor(
        np.asarray(camera.model.params), dtype=torch.float64, requires_grad=requires_grad
    )
    return Camera(camera.model.with_params(params), None, camera.image_size), params


@pytest.mark.torch
def test_torch_maps_match_numpy_and_apply_exactly(monkeypatch):
    torch = pytest.importorskip("torch")
    camera = camera_of(random_pinhole_model(14, 8, (48, 36)))
    new_camera = optimal_new_camera(camera, alpha=0.3)
    turn = rotation([0.02, -0.03, 0.01])
    numpy_maps = undistortion_maps(camera, new_camera, src_cam_from_new_cam=turn)
    torch_source, _ = torch_camera(camera, torch)
    maps = undistortion_maps(torch_source, new_camera, src_cam_from_new_cam=turn)
    assert maps.is_torch and maps.pixels.dtype == torch.float64
    exact, valid = exact_source_pixels(camera, new_camera, turn)
    np.testing.assert_array_equal(maps.valid.numpy(), valid)
    np.testing.assert_allclose(maps.pixels.numpy()[valid], exact[valid], atol=1e-9)
    np.testing.assert_allclose(numpy_maps.pixels[valid], exact[valid], atol=1e-4)
    image = np.random.default_rng(0).uniform(0, 1, size=(36, 48, 3))
    expected = apply_maps(image, numpy_maps, exact=True)
    tensor = torch.tensor(np.moveaxis(image, -1, 0))
    for given in (maps, numpy_maps):
        result = apply_maps(tensor, given)
        assert result.shape == (3, 36, 48) and result.dtype == torch.float64
        np.testing.assert_allclose(np.moveaxis(result.numpy(), 0, -1), expected, atol=1e-4)
    # A batch of images (B, C, H, W) with one map.
    batch = torch.stack([tensor, 2 * tensor])
    out = maps(batch)
    assert out.shape == (2, 3, 36, 48)
    torch.testing.assert_close(out[1], 2 * out[0])
    values, mask = maps(tensor, padding="mask")
    assert mask.shape == (36, 48) and mask.dtype == torch.bool


@pytest.mark.torch
def test_torch_undistortion_is_differentiable_in_the_image_and_the_camera():
    torch = pytest.importorskip("torch")
    camera = camera_of(random_pinhole_model(15, 5, (12, 10)))
    torch_source, params = torch_camera(camera, torch, requires_grad=True)
    maps = undistortion_maps(torch_source, pinhole(float(camera.model.fx), (11, 9)))
    image = torch.rand(2, 10, 12, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda im: apply_maps(im, maps), (image,))
    # The camera: a smooth image, so that the derivative in the pixels is not zero.
    ys, xs = torch.meshgrid(torch.arange(10.0), torch.arange(12.0), indexing="ij")
    smooth_image = torch.sin(xs / 3.0 + ys / 5.0)[None].to(torch.float64)
    undistort_image(smooth_image, torch_source).sum().backward()
    assert torch.isfinite(params.grad).all() and (params.grad != 0).any()


# optimal_new_camera ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "made",
    [
        lambda: camera_of(random_pinhole_model(16, 5, (160, 120))),
        lambda: camera_of(strong_rational_lens(), 0.1),
        lambda: camera_of(folding_lens(), 0.125),
        lambda: camera_of(random_pinhole_model(17, 14, (120, 100), skew=True)),
    ],
    ids=["mild", "strong-rational", "folding", "tilt-skew"],
)
def test_optimal_new_camera_alpha_0_has_no_border_and_alpha_1_keeps_every_pixel(made):
    camera = made()
    width, height = camera.image_size
    cropped = optimal_new_camera(camera, alpha=0.0)
    maps = undistortion_maps(camera, cropped)
    assert maps.valid.all()
    pixels = maps.pixels
    tolerance = 1e-4  # float32 map entries
    assert pixels[..., 0].min() >= -tolerance and pixels[..., 0].max() <= width - 1 + tolerance
    assert pixels[..., 1].min() >= -tolerance and pixels[..., 1].max() <= height - 1 + tolerance
    everything = optimal_new_camera(camera, alpha=1.0)
    # Every usable source pixel centre lands inside the new image's centre box.
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays, valid = camera.model.unproject(np.stack([us.ravel(), vs.ravel()], axis=-1))
    seen, ok = everything.model.project(rays[valid])
    assert ok.all()
    assert seen[:, 0].min() >= -1e-6 and seen[:, 0].max() <= width - 1 + 1e-6
    assert seen[:, 1].min() >= -1e-6 and seen[:, 1].max() <= height - 1 + 1e-6
    # Tight: some source pixel reaches each side of the new image (where the lens folds,
    # the last pixel centres lie short of the fold, which the rectangle includes).
    if not np.isfinite(getattr(camera.model, "max_distorted_radius", np.inf)):
        assert seen[:, 0].min() < 1.0 and seen[:, 1].max() > height - 2.0
    middle = optimal_new_camera(camera, alpha=0.5)
    np.testing.assert_allclose(
        middle.model.params, 0.5 * (cropped.model.params + everything.model.params)
    )
    assert cropped.image_size == everything.image_size == camera.image_size


def test_optimal_new_camera_new_size_and_rotation():
    camera = camera_of(random_pinhole_model(18, 5, (160, 120)))
    camera = Camera(camera.model, look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]), camera.image_size)
    turn = rotation([0.0, 0.15, 0.0])
    new = optimal_new_camera(camera, alpha=0.0, new_image_size=(90, 70), src_cam_from_new_cam=turn)
    assert new.image_size == (90, 70)
    # The pose: the source's, turned by the rotation, same centre.
    np.testing.assert_allclose(new.center_world, camera.center_world, atol=1e-12)
    relative = camera.cam_from_world @ new.world_from_cam
    np.testing.assert_allclose(relative.rotation, turn, atol=1e-12)
    maps = undistortion_maps(camera, new, src_cam_from_new_cam=relative)
    assert maps.in_image.all()
    # alpha = 1 in the rotated frame: every source pixel lands in the new image, and the
    # extremes reach its edges.
    everything = optimal_new_camera(camera, alpha=1.0, src_cam_from_new_cam=turn)
    us, vs = np.meshgrid(np.arange(160.0), np.arange(120.0))
    rays, _ = camera.model.unproject(np.stack([us.ravel(), vs.ravel()], axis=-1))
    seen, ok = everything.model.project(rays @ turn)  # ray_new = R^T ray_src
    assert ok.all()
    assert -1e-6 <= seen[:, 0].min() < 1.0 and 118.0 < seen[:, 1].max() <= 119 + 1e-6
    assert seen[:, 0].max() <= 159 + 1e-6 and seen[:, 1].min() >= -1e-6


def test_optimal_new_camera_balance_puts_the_edge_midpoints_on_the_edges():
    k = (0.02, -0.01, 0.003, 0.0)
    model = KannalaBrandtModel.from_intrinsics(150.0, 153.0, 160.3, 119.8, k)
    camera = Camera(model, None, (320, 240))  # 62 degrees at the sides
    midpoints = np.array([[159.5, 0.0], [319.0, 119.5], [159.5, 239.0], [0.0, 119.5]])
    rays, _ = camera.model.unproject(midpoints)
    results = {}
    for balance in (0.0, 1.0):
        new = optimal_new_camera(camera, balance=balance)
        seen, _ = new.model.project(rays)
        # Distance of each midpoint beyond its own edge (positive: outside the image).
        beyond = np.array([-seen[0, 1], seen[1, 0] - 319.0, seen[2, 1] - 239.0, -seen[3, 0]])
        results[balance] = beyond
        assert abs(float(new.model.fy / new.model.fx) - 153.0 / 150.0) < 1e-12
        # The mean of the four (undistorted) midpoints is the image centre.
        normalized = rays[:, :2] / rays[:, 2:]
        centre, _ = new.model.project(np.append(normalized.mean(axis=0), 1.0)[None])
        np.testing.assert_allclose(centre[0], [159.5, 119.5], atol=1e-9)
    assert np.isclose(results[0.0].min(), 0.0, atol=1e-9) and (results[0.0] >= -1e-9).all()
    assert np.isclose(results[1.0].max(), 0.0, atol=1e-9) and (results[1.0] <= 1e-9).all()
    wider = optimal_new_camera(camera, balance=0.5, fov_scale=2.0)
    half = optimal_new_camera(camera, balance=0.5)
    assert np.isclose(float(wider.model.fx), float(half.model.fx) / 2)


def test_optimal_new_camera_refuses_alpha_above_0_when_a_pinhole_cannot_keep_the_view():
    camera = camera_of(example_fisheye_lens(), 0.25)  # 119 degrees at the sides
    with pytest.raises(ValueError, match="alpha must be 0 for this camera"):
        optimal_new_camera(camera, alpha=1.0)
    cropped = optimal_new_camera(camera, alpha=0.0)
    assert undistortion_maps(camera, cropped).in_image.all()
    with pytest.raises(ValueError, match="balance needs the midpoints"):
        optimal_new_camera(camera, balance=0.0)


def test_optimal_new_camera_rejects_bad_input():
    camera = pinhole(100.0, (64, 48))
    with pytest.raises(TypeError, match="exactly one of alpha and balance"):
        optimal_new_camera(camera)
    with pytest.raises(TypeError, match="exactly one of alpha and balance"):
        optimal_new_camera(camera, alpha=0.0, balance=0.0)
    with pytest.raises(ValueError, match=r"alpha must be in \[0, 1\]; got 1.5"):
        optimal_new_camera(camera, alpha=1.5)
    with pytest.raises(ValueError, match=r"balance must be in \[0, 1\]"):
        optimal_new_camera(camera, balance=-0.1)
    with pytest.raises(ValueError, match="fov_scale goes with balance"):
        optimal_new_camera(camera, alpha=0.0, fov_scale=2.0)
    with pytest.raises(ValueError, match="new_image_size must be at least 2 x 2"):
        optimal_new_camera(camera, alpha=0.0, new_image_size=(1, 10))
    with pytest.raises(ValueError, match="camera.image_size must be known"):
        optimal_new_camera(Camera(camera.model), alpha=0.0)
    with pytest.raises(ValueError, match="principal point in front of the new camera"):
        optimal_new_camera(camera, alpha=0.0, src_cam_from_new_cam=rotation([0.0, np.pi, 0.0]))
    with pytest.raises(TypeError, match="new_image_size must be"):
        optimal_new_camera(camera, alpha=0.0, new_image_size=(64.0, 48))


# Bad input -----------------------------------------------------------------------------------


def test_undistort_image_rejects_an_image_of_another_size():
    camera = pinhole(100.0, (64, 48))
    with pytest.raises(ValueError, match=r"image has size \(48, 64\).* camera.image_size is \(64"):
        undistort_image(np.zeros((64, 48), dtype=np.uint8), camera)
    maps = undistortion_maps(camera)
    with pytest.raises(ValueError, match=r"image has size \(10, 10\).* maps.source_size"):
        maps(np.zeros((10, 10)))
    torch = pytest.importorskip("torch")
    with pytest.raises(ValueError, match=r"image has size \(48, 64\)"):
        undistort_image(torch.zeros(3, 64, 48), camera)


def test_undistortion_maps_rejects_cameras_without_image_size_and_batches():
    camera = pinhole(100.0, (64, 48))
    unsized = Camera(camera.model)
    with pytest.raises(ValueError, match="camera.image_size must be known"):
        undistortion_maps(unsized)
    with pytest.raises(ValueError, match="new_camera.image_size must be known"):
        undistortion_maps(camera, unsized)
    with pytest.raises(ValueError, match="camera.image_size must be known"):
        undistort_image(np.zeros((48, 64)), unsized)
    batch = Camera(camera.model.with_params(np.stack([camera.model.params] * 2)), None, (64, 48))
    with pytest.raises(ValueError, match=r"camera must be one camera \(unbatched\)"):
        undistortion_maps(batch)
    with pytest.raises(TypeError, match="camera must be a Camera; got PinholeModel"):
        undistortion_maps(camera.model)


def test_undistortion_maps_rejects_a_rotation_that_is_not_one():
    camera = pinhole(100.0, (64, 48))
    with pytest.raises(ValueError, match="src_cam_from_new_cam must be a rotation matrix"):
        undistortion_maps(camera, src_cam_from_new_cam=np.diag([1.0, 1.0, 1.1]))
    with pytest.raises(ValueError, match="src_cam_from_new_cam must be a rotation matrix"):
        undistortion_maps(camera, src_cam_from_new_cam=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"src_cam_from_new_cam must have shape \(3, 3\)"):
        undistortion_maps(camera, src_cam_from_new_cam=np.eye(4))
    with pytest.raises(ValueError, match="src_cam_from_new_cam must be finite"):
        undistortion_maps(camera, src_cam_from_new_cam=np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="must be a pure rotation"):
        undistortion_maps(camera, src_cam_from_new_cam=Pose(np.eye(3), [0.0, 0.1, 0.0]))
    # A Pose of two cameras with one centre is a rotation (to rounding).
    a = look_at([3.0, -1.0, 2.0], [0.0, 0.0, 0.0])
    b = look_at([3.0, -1.0, 2.0], [1.0, 0.5, 0.0])
    maps = undistortion_maps(camera, src_cam_from_new_cam=a @ b.inverse())
    direct = undistortion_maps(camera, src_cam_from_new_cam=(a @ b.inverse()).rotation)
    np.testing.assert_array_equal(maps.map_x, direct.map_x)


def test_undistort_image_rejects_maps_beside_cameras_and_mixed_backends():
    camera = pinhole(100.0, (64, 48))
    maps = undistortion_maps(camera)
    with pytest.raises(TypeError, match="give either maps or new_camera"):
        undistort_image(np.zeros((48, 64)), camera, camera, maps=maps)
    with pytest.raises(ValueError, match="the maps were made for another camera"):
        undistort_image(np.zeros((10, 12)), pinhole(10.0, (12, 10)), maps=maps)
    with pytest.raises(TypeError, match="maps must be UndistortionMaps"):
        apply_maps(np.zeros((48, 64)), {"map_x": 0})
    with pytest.raises(ValueError, match="padding must be one of"):
        maps(np.zeros((48, 64)), padding="wrap")
    torch = pytest.importorskip("torch")
    torch_maps = undistortion_maps(torch_camera(camera, torch)[0])
    with pytest.raises(TypeError, match="maps were built from a torch camera"):
        torch_maps(np.zeros((48, 64)))


# Ground plane: the bird's-eye view -----------------------------------------------------------


def ground_texture(xy):
    """A smooth ground pattern (values in [0.1, 0.9]) at plane coordinates in metres."""
    return 0.5 + 0.4 * np.sin(0.9 * xy[:, 0]) * np.cos(0.6 * xy[:, 1] + 0.3)


def render_ground(camera):
    """What ``camera`` sees of the textured plane z = 0 (0 where its ray misses it)."""
    width, height = camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    origins, directions, valid = camera.backproject(np.stack([us.ravel(), vs.ravel()], axis=-1))
    hits = valid & (directions[:, 2] < -1e-9)
    depth = np.where(hits, -origins[:, 2] / np.where(hits, directions[:, 2], -1.0), 0.0)
    points = origins + depth[:, None] * directions
    return np.where(hits, ground_texture(points[:, :2]), 0.0).reshape(height, width)


OBLIQUE = look_at([0.5, -1.0, 2.0], [0.0, 6.0, 0.0])
EXTENT = (-3.0, 3.0, 1.5, 9.0)


def test_top_down_camera_sees_the_metric_map_of_the_plane(rng):
    camera = Camera(PinholeModel.from_intrinsics(200.0, 200.0, 159.5, 119.5), OBLIQUE, (320, 240))
    virtual = top_down_camera(camera, pixels_per_meter=20.0, extent=EXTENT)
    assert virtual.image_size == (120, 150)
    np.testing.assert_allclose(virtual.center_world, camera.center_world, atol=1e-12)
    ground = ground_plane_homography(camera, pixels_per_meter=20.0, extent=EXTENT)
    points = np.concatenate([rng.uniform(-3, 3, (50, 1)), rng.uniform(1.5, 9, (50, 1))], axis=1)
    expected, _ = apply_homography(ground.map_from_plane, points)
    np.testing.assert_allclose(expected[:, 0], (points[:, 0] + 3.0) * 20.0 - 0.5)
    np.testing.assert_allclose(expected[:, 1], (9.0 - points[:, 1]) * 20.0 - 0.5)
    seen, valid = virtual.project(np.concatenate([points, np.zeros((50, 1))], axis=1))
    assert valid.all()
    np.testing.assert_allclose(seen, expected, atol=1e-9)
    # The homography takes the oblique camera's pixels of those points to the same map pixels.
    pixels, _ = camera.project(np.concatenate([points, np.zeros((50, 1))], axis=1))
    mapped, _ = apply_homography(ground.map_from_img, pixels)
    np.testing.assert_allclose(mapped, expected, atol=1e-8)
    assert ground.in_front.all()


def test_birds_eye_view_by_rotation_and_by_homography_reproduce_the_ground():
    lens = PinholeModel.from_intrinsics(220.0, 220.0, 161.0, 118.0, (-0.28, 0.07, 0.0, 0.0))
    camera = Camera(lens, OBLIQUE, (320, 240))
    oblique = render_ground(camera)
    ppm = 10.0
    virtual = top_down_camera(camera, pixels_per_meter=ppm, extent=EXTENT)
    relative = camera.cam_from_world @ virtual.world_from_cam
    top_a, shown_a = undistort_image(
        oblique, camera, virtual, src_cam_from_new_cam=relative, padding="mask", exact=True
    )
    # (b): undistort (same K), then the ground-plane homography.
    undistorted_camera = Camera(PinholeModel.from_K(np.asarray(lens.K)), OBLIQUE, (320, 240))
    undistorted = undistort_image(oblique, camera, undistorted_camera, exact=True)
    ground = ground_plane_homography(undistorted_camera, pixels_per_meter=ppm, extent=EXTENT)
    top_b, shown_b = warp_image_inverse(
        undistorted, ground.map_from_img, ground.map_size, padding="mask", exact=True
    )
    assert top_a.shape == top_b.shape == (75, 60)
    width, height = ground.map_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    plane, _ = apply_homography(
        np.linalg.inv(ground.map_from_plane), np.stack([us.ravel(), vs.ravel()], axis=-1)
    )
    truth = ground_texture(plane).reshape(height, width)
    # Compare where both sample inside the oblique image and away from its border.
    inside = eroded(shown_a, 2) & eroded(shown_b, 2)
    assert inside.mean() > 0.5
    assert np.abs(top_a - truth)[inside].max() < 0.02
    assert np.abs(top_b - truth)[inside].max() < 0.03
    # The two ways are one map: virtual pixel -> oblique pixel.
    maps = undistortion_maps(camera, virtual, src_cam_from_new_cam=relative)
    img_from_map = np.linalg.inv(ground.map_from_img)
    through_homography, _ = apply_homography(img_from_map, np.stack([us.ravel(), vs.ravel()], -1))
    rays, _ = undistorted_camera.model.unproject(through_homography)
    expected, _ = lens.project(rays)
    valid = maps.valid.ravel()
    np.testing.assert_allclose(maps.pixels.reshape(-1, 2)[valid], expected[valid], atol=2e-4)


def test_ground_plane_functions_reject_bad_input():
    camera = Camera(PinholeModel.from_intrinsics(200.0, 200.0, 159.5, 119.5), OBLIQUE, (320, 240))
    distorted = Camera(
        PinholeModel.from_intrinsics(200.0, 200.0, 159.5, 119.5, (-0.1, 0.0, 0.0, 0.0)),
        OBLIQUE,
        (320, 240),
    )
    with pytest.raises(ValueError, match="camera must be an undistorted pinhole camera"):
        ground_plane_homography(distorted, pixels_per_meter=10.0, extent=EXTENT)
    below = Camera(camera.model, look_at([0.0, 0.0, -2.0], [0.0, 5.0, 0.0]), (320, 240))
    with pytest.raises(ValueError, match="camera must be above the plane"):
        top_down_camera(below, pixels_per_meter=10.0, extent=EXTENT)
    on_plane = Camera(camera.model, look_at([0.0, 0.0, 0.0], [0.0, 5.0, 1.0]), (320, 240))
    with pytest.raises(ValueError, match="camera must lie off the plane"):
        ground_plane_homography(on_plane, pixels_per_meter=10.0, extent=EXTENT)
    with pytest.raises(ValueError, match="pixels_per_meter must be > 0"):
        top_down_camera(camera, pixels_per_meter=0.0, extent=EXTENT)
    with pytest.raises(ValueError, match="extent must have x_max > x_min"):
        top_down_camera(camera, pixels_per_meter=10.0, extent=(3.0, -3.0, 0.0, 1.0))
    with pytest.raises(TypeError, match=r"extent must be \(x_min, x_max, y_min, y_max\)"):
        top_down_camera(camera, pixels_per_meter=10.0, extent=(0.0, 1.0))
    # A plane other than the world's z = 0: the wall x = 4 seen from the origin.
    facing = Camera(camera.model, look_at([0.0, 0.0, 1.0], [4.0, 0.0, 1.0]), (320, 240))
    # The plane's x is the world's -y, its y the world's z, its z (towards the camera) -x.
    plane_from_world = Pose(
        np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]]), [0.0, 0.0, 4.0]
    )
    virtual = top_down_camera(
        facing,
        pixels_per_meter=10.0,
        extent=(-2.0, 2.0, -1.0, 3.0),
        plane_from_world=plane_from_world,
    )
    wall_point = np.array([[4.0, 0.5, 1.5]])
    seen, valid = virtual.project(wall_point)
    in_plane = plane_from_world.apply(wall_point)
    np.testing.assert_allclose(in_plane[0, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(
        seen[0], [(in_plane[0, 0] + 2.0) * 10 - 0.5, (3.0 - in_plane[0, 1]) * 10 - 0.5], atol=1e-9
    )
    assert valid.all()


def test_sample_image_and_maps_agree_on_the_exact_path(rng):
    """apply_maps(exact=True) is sample_image at the map's pixels, invalid entries filled."""
    camera = camera_of(folding_lens(), 0.1)
    maps = undistortion_maps(camera)
    image = rng.uniform(0, 1, size=(72, 128))
    expected = sample_image(image, maps.pixels.astype(np.float64), exact=True, fill=0.5)
    expected = np.where(maps.valid, expected, 0.5)
    got = maps(image, exact=True, fill=0.5)
    np.testing.assert_allclose(got, expected, atol=1e-6)  # float32 map coordinates


def test_undistort_pixels_and_maps_are_inverse_of_each_other():
    """The source pixel of the map undistorts back to the new camera's normalized point."""
    camera = camera_of(strong_rational_lens(), 0.05)
    maps = undistortion_maps(camera)
    normalized, valid = undistort_pixels(maps.pixels.reshape(-1, 2).astype(np.float64), camera)
    fx, fy, cx, cy = (float(v) for v in camera.model.params[:4])
    width, height = camera.image_size
    us, vs = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    expected = np.stack([((us - cx) / fx).ravel(), ((vs - cy) / fy).ravel()], axis=-1)
    assert valid.all()
    np.testing.assert_allclose(normalized, expected, atol=2e-6)

"""The Kannala-Brandt fisheye model: closed form, Jacobians, inversion, validity, backends."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.testing.cameras import example_fisheye_lens, image_grid, random_fisheye_model

# camgeo.testing.cameras.example_fisheye_lens(): a fisheye lens whose polynomial
# keeps increasing up to pi; its 1280x1024 image sees 112 degrees from the axis
# at the top edge and 124 degrees in the corners.
WIDE = (285.0, 285.3, 641.2, 509.7, -0.013, 0.042, -0.039, 0.0072)
WIDE_SIZE = (1280, 1024)
# A lens whose polynomial turns at 132 degrees, inside the image (its corners
# lie beyond the largest distorted radius).
FOLDING = (285.0, 285.3, 641.2, 509.7, 0.021, -0.012, 0.0031, -0.0004)


def closed_form(params, points, skew=0.0):
    """The model evaluated term by term, in extended precision."""
    fx, fy, cx, cy, k1, k2, k3, k4 = (np.longdouble(p) for p in params)
    x, y, z = np.moveaxis(np.asarray(points, dtype=np.longdouble), -1, 0)
    r = np.sqrt(x * x + y * y)
    theta = np.arctan2(r, z)
    theta_d = theta * (1 + k1 * theta**2 + k2 * theta**4 + k3 * theta**6 + k4 * theta**8)
    scale = np.where(r > 0, theta_d / np.where(r > 0, r, 1), 1 / z)
    xd, yd = scale * x, scale * y
    return np.stack([fx * xd + np.longdouble(skew) * yd + cx, fy * yd + cy], axis=-1)


def directions(rng, n, max_deg, min_deg=0.0):
    """Unit vectors at angles uniform in [min_deg, max_deg] from the optical axis."""
    theta = np.deg2rad(rng.uniform(min_deg, max_deg, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def random_params(rng):
    f = rng.uniform(200, 800)
    return np.array(
        [
            f,
            f * rng.uniform(0.98, 1.02),
            rng.uniform(300, 700),
            rng.uniform(200, 500),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.02, 0.02),
            rng.uniform(-0.005, 0.005),
            rng.uniform(-0.001, 0.001),
        ]
    )


def pixel_grid(size, step):
    u, v = np.meshgrid(np.arange(0, size[0], step), np.arange(0, size[1], step))
    return np.stack([u.ravel(), v.ravel()], -1).astype(np.float64)


def numeric_jacobian(fn, x0, step):
    """Central differences of fn (..., N, 2) with respect to the last axis of x0."""
    columns = []
    for i in range(x0.shape[-1]):
        delta = np.zeros_like(x0)
        delta[..., i] = step[i] if np.ndim(step) else step
        columns.append((fn(x0 + delta) - fn(x0 - delta)) / (2 * delta[..., i : i + 1]))
    return np.stack(columns, axis=-1)


# The closed form ------------------------------------------------------------------


def test_project_matches_closed_form_on_both_hemispheres(rng):
    for _ in range(10):
        params = random_params(rng)
        model = KannalaBrandtModel(params)
        points = directions(rng, 300, 179.0) * rng.uniform(0.1, 20, (300, 1))
        pixels, valid = model.project(points)
        expected = closed_form(params, points).astype(np.float64)
        inside = np.degrees(np.arctan2(np.hypot(points[:, 0], points[:, 1]), points[:, 2]))
        inside = inside < np.degrees(model.max_angle)
        np.testing.assert_array_equal(valid, inside)
        np.testing.assert_allclose(pixels, expected, rtol=0, atol=1e-9)


def test_project_with_skew_adds_skew_times_yd(rng):
    params = random_params(rng)
    skewed = np.insert(params, 4, 1.7)
    points = directions(rng, 50, 120.0) * 3.0
    pixels, _ = KannalaBrandtModel(skewed, skew=True).project(points)
    expected = closed_form(params, points, skew=1.7).astype(np.float64)
    np.testing.assert_allclose(pixels, expected, rtol=0, atol=1e-9)


def test_project_is_exact_on_the_optical_axis_and_continuous_near_it():
    model = KannalaBrandtModel(WIDE)
    z = 2.5
    pixels, valid = model.project(np.array([[0.0, 0.0, z]]))
    assert valid.all()
    np.testing.assert_array_equal(pixels, [[WIDE[2], WIDE[3]]])
    # Across the switch from the series to the closed form (t = r / z = 1e-2).
    t = np.array([1e-300, 1e-150, 1e-12, 1e-8, 1e-4, 0.00999999, 0.01, 0.01000001, 0.1])
    points = np.stack([t * z * 0.6, t * z * 0.8, np.full_like(t, z)], -1)
    pixels, _ = model.project(points)
    expected = closed_form(WIDE, points).astype(np.float64)
    np.testing.assert_allclose(pixels, expected, rtol=0, atol=1e-10)
    _, _, d_points, d_params = model.project_with_jacobians(points)
    below, above = d_points[5], d_points[7]
    np.testing.assert_allclose(below, above, rtol=0, atol=1e-5 * np.abs(below).max())
    # On the axis: d(u, v)/d(x, y) = diag(fx, fy) / z, and no dependence on z or the k_i.
    on_axis = model.project_with_jacobians(np.array([[0.0, 0.0, z]]))
    np.testing.assert_allclose(
        on_axis[2][0], [[WIDE[0] / z, 0, 0], [0, WIDE[1] / z, 0]], rtol=1e-15, atol=0
    )
    np.testing.assert_array_equal(on_axis[3][0][:, 4:], 0.0)


def test_project_shapes_broadcast_model_and_point_batches(rng):
    params = np.stack([random_params(rng) for _ in range(3)])
    model = KannalaBrandtModel(params)
    assert model.shape == (3,)
    points = directions(rng, 7, 100.0)
    pixels, valid = model.project(points)
    assert pixels.shape == (3, 7, 2) and valid.shape == (3, 7)
    for b in range(3):
        np.testing.assert_allclose(pixels[b], KannalaBrandtModel(params[b]).project(points)[0])
    batched_points = np.stack([points, 2 * points, 3 * points])
    pixels2, _ = model.project(batched_points)
    assert pixels2.shape == (3, 7, 2)
    np.testing.assert_allclose(pixels2, pixels, rtol=0, atol=1e-9)  # depth does not matter
    outer, _ = model.project(batched_points[:, None])  # (3, 1, 7, 3) with (3,) -> (3, 3, 7, 2)
    assert outer.shape == (3, 3, 7, 2)
    rays, valid = model.unproject(pixels)
    assert rays.shape == (3, 7, 3) and valid.shape == (3, 7)
    jac = model.project_with_jacobians(points)
    assert jac[2].shape == (3, 7, 2, 3) and jac[3].shape == (3, 7, 2, 8)
    assert model[1].shape == () and np.allclose(model[1].params, params[1])


# Jacobians -----------------------------------------------------------------------


@pytest.mark.parametrize("skew", [False, True])
def test_jacobians_match_central_differences(rng, skew):
    params = random_params(rng)
    if skew:
        params = np.insert(params, 4, -2.3)
    model = KannalaBrandtModel(params, skew=skew)
    points = np.concatenate(
        [
            directions(rng, 40, 175.0) * rng.uniform(0.5, 5, (40, 1)),
            [[1e-4, -2e-4, 1.5], [0.02, 0.01, 1.0], [0.3, -0.2, 0.0], [0.1, 0.2, -3.0]],
        ]
    )
    _, _, d_points, d_params = model.project_with_jacobians(points)
    numeric = numeric_jacobian(lambda p: model.project(p)[0], points, 1e-6)
    scale = np.abs(numeric).max(axis=(-2, -1), keepdims=True)
    np.testing.assert_allclose(d_points, numeric, rtol=0, atol=1e-6 * scale.max())
    assert np.all(np.abs(d_points - numeric) <= 1e-6 * scale)
    # Pixels are linear in every parameter: large steps have no truncation error.
    steps = 1e-3 * np.maximum(np.abs(params), 1.0)

    def project_with(p):
        return np.stack(
            [
                KannalaBrandtModel(pi, skew=skew).project(points)[0]
                for pi in p.reshape(-1, p.shape[-1])
            ]
        )

    columns = []
    for i in range(params.size):
        delta = np.zeros_like(params)
        delta[i] = steps[i]
        columns.append(
            (project_with(params + delta)[0] - project_with(params - delta)[0]) / (2 * steps[i])
        )
    numeric = np.stack(columns, axis=-1)
    # Relative to each point's derivative, with a floor at the rounding noise of
    # the differences (eps * |pixel| / step, below 1e-9 here).
    scale = np.abs(numeric).max(axis=-2, keepdims=True)
    assert np.all(np.abs(d_params - numeric) <= 1e-6 * scale + 1e-8)


def test_jacobians_pixels_equal_project(rng):
    model = KannalaBrandtModel(WIDE)
    points = directions(rng, 100, 170.0)
    pixels, valid = model.project(points)
    pixels2, valid2, _, _ = model.project_with_jacobians(points)
    np.testing.assert_array_equal(pixels, pixels2)
    np.testing.assert_array_equal(valid, valid2)


# Inversion -----------------------------------------------------------------------


def test_unproject_round_trips_a_dense_grid_over_the_whole_fisheye_image():
    model, size = example_fisheye_lens()
    np.testing.assert_array_equal(model.params, WIDE)
    pixels = image_grid(size, 1.0, margin=0.5)  # every pixel centre, the image borders
    rays, valid = model.unproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, rtol=0, atol=1e-15)
    assert (rays[:, 2] < 0).any(), "the image sees past 90 degrees"
    back, valid_back = model.project(rays)
    assert valid_back.all()
    assert np.abs(back - pixels).max() <= 1e-9


@pytest.mark.parametrize("skew", [False, True])
def test_random_fisheye_models_round_trip_over_their_images(rng, skew):
    for _ in range(5):
        model, size = random_fisheye_model(rng, skew=skew)
        assert model.has_skew == skew
        pixels = image_grid(size, 16.0)
        rays, valid = model.unproject(pixels)
        assert valid.all()
        back, valid = model.project(rays)
        assert valid.all()
        assert np.abs(back - pixels).max() <= 1e-9


def test_unproject_masks_exactly_the_pixels_past_the_largest_radius():
    model = KannalaBrandtModel(FOLDING)
    assert np.degrees(model.max_angle) < 140
    pixels = pixel_grid(WIDE_SIZE, 4.0)
    rays, valid = model.unproject(pixels)
    xd = (pixels[:, 0] - FOLDING[2]) / FOLDING[0]
    yd = (pixels[:, 1] - FOLDING[3]) / FOLDING[1]
    np.testing.assert_array_equal(valid, np.hypot(xd, yd) < model.max_distorted_radius)
    assert 0 < (~valid).sum() < valid.size
    assert np.isfinite(rays).all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-15)
    # Placeholders point at the edge of the field of view, in the pixel's direction.
    angles = np.arccos(np.clip(rays[~valid, 2], -1, 1))
    np.testing.assert_allclose(angles, model.max_angle, atol=1e-9)
    back, valid_back = model.project(rays[valid])
    assert valid_back.all()
    assert np.abs(back - pixels[valid]).max() <= 1e-9


def test_unproject_is_exact_close_to_the_largest_radius():
    model = KannalaBrandtModel(FOLDING)
    radius = float(model.max_distorted_radius)
    fraction = 1 - np.array([1e-1, 1e-3, 1e-6, 1e-9, 1e-12])
    pixels = np.stack([FOLDING[2] + FOLDING[0] * radius * fraction, np.full(5, FOLDING[3])], -1)
    rays, valid = model.unproject(pixels)
    assert valid.all()
    back, _ = model.project(rays)
    assert np.abs(back - pixels).max() <= 1e-9


def test_unproject_project_returns_the_ray_of_the_point(rng):
    model = KannalaBrandtModel(FOLDING)
    limit = np.degrees(model.max_angle)
    points = directions(rng, 500, limit - 0.5) * rng.uniform(0.2, 30, (500, 1))
    pixels, valid = model.project(points)
    assert valid.all()
    rays, valid = model.unproject(pixels)
    assert valid.all()
    expected = points / np.linalg.norm(points, axis=-1, keepdims=True)
    np.testing.assert_allclose(rays, expected, rtol=0, atol=1e-12)
    assert (rays[:, 2] < 0).any()


def test_unproject_at_the_principal_point_is_the_optical_axis():
    model = KannalaBrandtModel(WIDE)
    rays, valid = model.unproject(np.array([[WIDE[2], WIDE[3]]]))
    assert valid.all()
    np.testing.assert_array_equal(rays, [[0.0, 0.0, 1.0]])


def test_unproject_with_skew_inverts_project(rng):
    params = np.insert(np.array(WIDE), 4, 3.1)
    model = KannalaBrandtModel(params, skew=True)
    points = directions(rng, 200, 120.0)
    pixels, _ = model.project(points)
    rays, valid = model.unproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(rays, points, rtol=0, atol=1e-12)


# The field of view ------------------------------------------------------------------


def test_max_angle_is_the_first_turning_point_of_the_polynomial():
    model = KannalaBrandtModel(FOLDING)
    theta_max = float(model.max_angle)
    k1, k2, k3, k4 = FOLDING[4:]
    theta = np.linspace(0, theta_max, 10_000)
    slope = 1 + 3 * k1 * theta**2 + 5 * k2 * theta**4 + 7 * k3 * theta**6 + 9 * k4 * theta**8
    assert np.all(slope[:-1] > 0)
    assert abs(slope[-1]) < 1e-12
    theta_d = theta_max * (1 + k1 * theta_max**2 + k2 * theta_max**4 + k3 * theta_max**6)
    theta_d += theta_max * k4 * theta_max**8
    np.testing.assert_allclose(model.max_distorted_radius, theta_d, rtol=1e-14)


@pytest.mark.parametrize(
    "k", [(0, 0, 0, 0), (0.1, 0, 0, 0), (-0.03, 0.01, -0.002, 0.0), WIDE[4:], (-0.2, 0, 0, 0)]
)
def test_max_angle_for_varied_polynomials(k):
    model = KannalaBrandtModel((300.0, 300.0, 320.0, 240.0) + tuple(k))
    theta = np.linspace(1e-6, np.pi, 200_001)
    w = theta**2
    slope = 1 + 3 * k[0] * w + 5 * k[1] * w**2 + 7 * k[2] * w**3 + 9 * k[3] * w**4
    first = theta[np.argmax(slope <= 0)] if np.any(slope <= 0) else np.pi
    np.testing.assert_allclose(model.max_angle, first, atol=2e-5)


def test_points_past_the_field_of_view_are_masked_with_finite_pixels():
    model = KannalaBrandtModel(FOLDING)
    theta = np.array([model.max_angle - 1e-6, model.max_angle + 1e-6, 3.0, np.pi])
    points = np.stack([np.sin(theta), np.zeros(4), np.cos(theta)], -1)
    points = np.concatenate([points, [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]]])
    pixels, valid = model.project(points)
    np.testing.assert_array_equal(valid, [True, False, False, False, False, False])
    assert np.isfinite(pixels).all()
    _, valid_j, d_points, d_params = model.project_with_jacobians(points)
    np.testing.assert_array_equal(valid_j, valid)
    assert np.isfinite(d_points).all() and np.isfinite(d_params).all()


def test_a_monotone_lens_sees_up_to_but_not_including_pi():
    model = KannalaBrandtModel(WIDE)
    assert float(model.max_angle) == np.pi
    theta = np.array([np.pi - 1e-3, np.pi - 1e-9])
    points = np.stack([np.sin(theta), np.zeros(2), np.cos(theta)], -1)
    pixels, valid = model.project(points)
    assert valid.all()
    rays, valid = model.unproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(rays, points, atol=1e-9)


# distort / undistort ---------------------------------------------------------------


def test_distort_equals_projection_of_the_plane_point(rng):
    model = KannalaBrandtModel(WIDE)
    normalized = rng.uniform(-5, 5, (200, 2))
    distorted, valid = model.distort(normalized)
    assert valid.all()
    points = np.concatenate([normalized, np.ones((200, 1))], -1)
    pixels, _ = model.project(points)
    fx, fy, cx, cy = WIDE[:4]
    np.testing.assert_allclose(distorted * [fx, fy] + [cx, cy], pixels, rtol=0, atol=1e-9)
    back, valid = model.undistort(distorted)
    assert valid.all()
    np.testing.assert_allclose(back, normalized, rtol=1e-11, atol=1e-12)


def test_undistort_marks_directions_at_or_past_90_degrees():
    model = KannalaBrandtModel(WIDE)
    k = np.array(WIDE[4:])
    theta = np.array([0.0, 1.0, np.pi / 2 - 1e-4, np.pi / 2 + 1e-4, 2.5])
    radius = theta * (1 + k[0] * theta**2 + k[1] * theta**4 + k[2] * theta**6 + k[3] * theta**8)
    distorted = np.stack([radius, np.zeros(5)], -1)
    normalized, valid = model.undistort(distorted)
    np.testing.assert_array_equal(valid, [True, True, True, False, False])
    assert np.isfinite(normalized).all()
    np.testing.assert_allclose(normalized[:3, 0], np.tan(theta[:3]), rtol=1e-10)


# Backends ------------------------------------------------------------------------


def _all_outputs(model, points, pixels, normalized, distorted):
    return [
        *model.project(points),
        *model.project_with_jacobians(points),
        *model.unproject(pixels),
        *model.distort(normalized),
        *model.undistort(distorted),
    ]


@pytest.mark.parametrize("skew", [False, True])
def test_numpy_and_torch_agree(backend, rng, skew):
    params = np.array(FOLDING) if not skew else np.insert(np.array(FOLDING), 4, 0.8)
    points = np.concatenate([directions(rng, 50, 170.0), [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    pixels = pixel_grid(WIDE_SIZE, 97.0)
    normalized = rng.uniform(-3, 3, (20, 2))
    distorted = rng.uniform(-2, 2, (20, 2))
    reference = _all_outputs(
        KannalaBrandtModel(params, skew=skew), points, pixels, normalized, distorted
    )
    model = KannalaBrandtModel(backend.asarray(params), skew=skew)
    inputs = [backend.asarray(a) for a in (points, pixels, normalized, distorted)]
    results = _all_outputs(model, *inputs)
    for result, expected in zip(results, reference, strict=True):
        result = backend.to_numpy(result)
        assert result.dtype == expected.dtype and result.shape == expected.shape
        np.testing.assert_allclose(result, expected, rtol=1e-12, atol=1e-10)


def test_float32_stays_float32(backend, rng):
    model = KannalaBrandtModel(backend.asarray(WIDE, "float32"))
    points = backend.asarray(directions(rng, 50, 115.0), "float32")
    pixels, valid = model.project(points)
    pixels = backend.to_numpy(pixels)
    assert pixels.dtype == np.float32
    expected = closed_form(WIDE, backend.to_numpy(points).astype(np.float64)).astype(np.float64)
    np.testing.assert_allclose(pixels, expected, rtol=0, atol=2e-3)
    rays, valid = model.unproject(backend.asarray(pixels, "float32"))
    rays = backend.to_numpy(rays)
    assert rays.dtype == np.float32 and backend.to_numpy(valid).all()
    np.testing.assert_allclose(rays, backend.to_numpy(points), atol=2e-5)
    jac = model.project_with_jacobians(points)
    assert all(backend.to_numpy(j).dtype in (np.float32, np.bool_) for j in jac)


@pytest.mark.torch
def test_gradcheck_project_and_unproject(rng):
    torch = pytest.importorskip("torch")
    params = torch.tensor(FOLDING, dtype=torch.float64, requires_grad=True)
    points_np = np.concatenate([directions(rng, 5, 125.0) * 2, [[0.0, 0.0, 1.5], [1e-5, 0, 2.0]]])
    points = torch.tensor(points_np, requires_grad=True)
    pixels_np = np.array([[641.2, 509.7], [900.0, 300.0], [200.0, 700.0], [641.2, 200.0]])
    pixels = torch.tensor(pixels_np, requires_grad=True)
    distorted = torch.tensor([[0.0, 0.0], [0.3, -0.5], [1.2, 0.1]], dtype=torch.float64)
    distorted.requires_grad_(True)

    def project(p, x):
        return KannalaBrandtModel(p).project(x)[0]

    def unproject(p, q):
        return KannalaBrandtModel(p).unproject(q)[0]

    def undistort(p, q):
        return KannalaBrandtModel(p).undistort(q)[0]

    def distort(p, q):
        return KannalaBrandtModel(p).distort(q)[0]

    assert KannalaBrandtModel(FOLDING).project(points_np)[1].all()
    assert KannalaBrandtModel(FOLDING).unproject(pixels_np)[1].all()
    assert torch.autograd.gradcheck(project, (params, points))
    assert torch.autograd.gradcheck(unproject, (params, pixels))
    assert torch.autograd.gradcheck(undistort, (params, distorted))
    assert torch.autograd.gradcheck(distort, (params, distorted))


@pytest.mark.torch
def test_torch_gradients_are_finite_on_the_axis_and_match_the_jacobians():
    torch = pytest.importorskip("torch")
    model = KannalaBrandtModel(torch.tensor(WIDE, dtype=torch.float64))
    points = torch.tensor([[0.0, 0.0, 2.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    points.requires_grad_(True)
    pixels, _ = model.project(points)
    pixels[:, 0].sum().backward()
    assert torch.isfinite(points.grad).all()
    _, _, d_points, _ = model.project_with_jacobians(points.detach())
    np.testing.assert_allclose(points.grad[0].numpy(), d_points[0, 0].numpy(), rtol=1e-15)
    pixels = torch.tensor([[WIDE[2], WIDE[3]]], dtype=torch.float64, requires_grad=True)
    rays, _ = model.unproject(pixels)
    rays.sum().backward()
    np.testing.assert_allclose(pixels.grad.numpy(), [[1 / WIDE[0], 1 / WIDE[1]]], rtol=1e-14)
    # Pixels past the largest radius (masked) have finite gradients too.
    folding = KannalaBrandtModel(torch.tensor(FOLDING, dtype=torch.float64, requires_grad=True))
    pixels = torch.tensor([[0.0, 0.0], [1279.0, 1023.0], [641.2, 509.7]], dtype=torch.float64)
    pixels.requires_grad_(True)
    rays, valid = folding.unproject(pixels)
    assert valid.tolist() == [False, False, True]
    rays.sum().backward()
    assert torch.isfinite(pixels.grad).all() and torch.isfinite(folding.params.grad).all()


# Construction and bad input --------------------------------------------------------


def test_opencv_intrinsics_round_trip():
    params = np.insert(np.array(WIDE), 4, 2.0)
    model = KannalaBrandtModel(params, skew=True)
    K, D, alpha = model.to_opencv()
    np.testing.assert_allclose(K, [[285.0, 2.0, 641.2], [0, 285.3, 509.7], [0, 0, 1]])
    np.testing.assert_allclose(D, WIDE[4:])
    assert alpha == pytest.approx(2.0 / 285.0)
    back = KannalaBrandtModel.from_K(K, D)
    assert back.has_skew and back.param_names == model.param_names
    np.testing.assert_allclose(back.params, params)
    plain = KannalaBrandtModel.from_K(K * [[1, 0, 1], [1, 1, 1], [1, 1, 1]], D)
    assert not plain.has_skew and plain.num_params == 8
    forced = KannalaBrandtModel.from_K(plain.K, D, skew=True)
    assert forced.has_skew and float(forced.param("skew")) == 0.0


def test_from_intrinsics_broadcasts_batches():
    model = KannalaBrandtModel.from_intrinsics([280.0, 300.0], 290.0, 640.0, 512.0, WIDE[4:])
    assert model.shape == (2,)
    np.testing.assert_allclose(model.params[:, 0], [280.0, 300.0])
    np.testing.assert_allclose(model.params[:, 4:], [WIDE[4:], WIDE[4:]])
    np.testing.assert_array_equal(KannalaBrandtModel.from_intrinsics(1, 1, 0, 0).distortion, 0)
    assert model.max_angle.shape == (2,) and model.max_distorted_radius.shape == (2,)


def test_param_names_and_registry():
    from camgeo.camera.registry import model_class

    assert model_class("kannala_brandt") is KannalaBrandtModel
    assert KannalaBrandtModel(WIDE).param_names == ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
    assert KannalaBrandtModel.param_names_for(skew=True)[4] == "skew"
    model = KannalaBrandtModel(WIDE)
    assert float(model.param("k3")) == WIDE[6]
    np.testing.assert_allclose(model.K, [[285.0, 0, 641.2], [0, 285.3, 509.7], [0, 0, 1]])
    assert "KannalaBrandtModel(fx=285" in repr(model)


def test_rejects_bad_input():
    model = KannalaBrandtModel(WIDE)
    with pytest.raises(
        ValueError, match=r"points_cam must have shape \(\.\.\., N, 3\); got \(4, 2\)"
    ):
        model.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="points_cam must have N >= 1"):
        model.project(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="points_cam must be finite; got 1 NaN"):
        model.project(np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="points_cam must be finite"):
        model.project_with_jacobians(np.array([[0.0, np.inf, 1.0]]))
    with pytest.raises(ValueError, match="pixels must have shape"):
        model.unproject(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="pixels must have N >= 1"):
        model.unproject(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="pixels must be finite"):
        model.unproject(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="normalized must have shape"):
        model.distort(np.zeros(2))
    with pytest.raises(ValueError, match="distorted must be finite"):
        model.undistort(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match=r"params must have 8 values \(fx, fy, cx, cy, k1"):
        KannalaBrandtModel(WIDE[:7])
    with pytest.raises(ValueError, match="params must have 9 values"):
        KannalaBrandtModel(WIDE, skew=True)
    with pytest.raises(ValueError, match="fx must be > 0; got 0"):
        KannalaBrandtModel.from_intrinsics(0.0, 300.0, 320.0, 240.0)
    with pytest.raises(ValueError, match=r"fy must be > 0; got -1 at index \(1,\)"):
        KannalaBrandtModel.from_intrinsics(300.0, [2.0, -1.0], 320.0, 240.0)
    with pytest.raises(ValueError, match="fx must be > 0; got -3"):
        KannalaBrandtModel([-3.0, 300.0, 320.0, 240.0, 0, 0, 0, 0]).validate()
    with pytest.raises(ValueError, match="fx must be finite; got nan"):
        KannalaBrandtModel([np.nan, 300.0, 320.0, 240.0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="distortion must be finite"):
        KannalaBrandtModel.from_intrinsics(300.0, 300.0, 320.0, 240.0, (0.0, np.nan, 0, 0))
    with pytest.raises(ValueError, match=r"distortion must have shape \(\.\.\., 4\); got \(5,\)"):
        KannalaBrandtModel.from_K(np.eye(3), [0.1, 0.2, 0.3, 0.4, 0.5])
    with pytest.raises(ValueError, match=r"K must have shape \(\.\.\., 3, 3\)"):
        KannalaBrandtModel.from_K(np.eye(2))
    with pytest.raises(ValueError, match="K must have the form"):
        KannalaBrandtModel.from_K(np.ones((3, 3)))
    with pytest.raises(ValueError, match="non-zero K"):
        KannalaBrandtModel.from_K([[300.0, 1.0, 320.0], [0, 300.0, 240.0], [0, 0, 1]], skew=False)
    with pytest.raises(ValueError, match="model must be unbatched"):
        KannalaBrandtModel(np.stack([WIDE, WIDE])).to_opencv()
    with pytest.raises(TypeError, match="points_cam must be a real-valued array"):
        model.project(np.zeros((2, 3), dtype=complex))


def test_check_finite_false_skips_the_check():
    model = KannalaBrandtModel(WIDE)
    pixels, valid = model.project(np.array([[0.1, 0.2, 1.0]]), check_finite=False)
    assert valid.all() and np.isfinite(pixels).all()


def test_numpy_blocks_give_the_one_piece_results_bit_for_bit(rng):
    """NumPy runs the hooks over blocks of points (a cache optimization): the same answers,
    bit for bit for the closed forms; the inverse stops its iteration per block, which
    moves the last bit."""
    from camgeo import _backend

    params = np.stack([np.array(FOLDING), np.array(WIDE)])
    model = KannalaBrandtModel(params)
    n = 70_001  # more than two blocks, the last one short
    points = directions(rng, n, 150.0) * rng.uniform(0.5, 5, (n, 1))
    pixels = rng.uniform(-200, 1500, (n, 2))
    plane = rng.uniform(-3, 3, (n, 2))
    xp = _backend.numpy_xp
    p = model.params[..., None, :]
    cases = [
        (model.project, model._project_block, points, 0),
        (model.project_with_jacobians, model._project_jacobians_block, points, 0),
        (model.distort, model._distort_block, plane, 0),
        (model.unproject, model._unproject_block, pixels, 1e-15),
        (model.undistort, model._undistort_block, plane, 1e-11),  # tan near 90 degrees
    ]
    for public, block, data, tolerance in cases:
        for blocked, whole in zip(public(data), block(xp, data, p), strict=True):
            assert blocked.shape == whole.shape and blocked.shape[:2] == (2, n)
            if blocked.dtype == bool or tolerance == 0:
                np.testing.assert_array_equal(blocked, whole)
            else:
                np.testing.assert_allclose(blocked, whole, rtol=tolerance, atol=tolerance)


# The compiled kernels (cpp/camera/kannala_brandt.h) against the array-API path ----------
#
# NumPy float64 calls on one set of intrinsics run the C++ kernels; inside
# ``_compiled.references()`` the same calls take the array-API path (torch's, and that of
# batched models). Same formulas in the same order: the closed forms differ only where
# NumPy's SIMD atan2 / tan and the C library's round differently (an ulp, which the
# polynomial's cancellation at wide angles and tan near 90 degrees amplify), the inverse
# also where a point stops its iteration on its own rather than with its block.

KERNEL_LENSES = {
    "wide": (WIDE, False),
    "folding": (FOLDING, False),
    "folding_skew": (np.insert(np.array(FOLDING), 4, 1.3), True),
    "equidistant": ((300.0, 301.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0), False),
    "barrel": ((400.0, 400.0, 639.5, 511.5, -0.2, 0.0, 0.0, 0.0), False),
}


def assert_close(fast, reference, rtol, condition=1.0):
    """|fast - reference| <= rtol times the largest entry of each point's reference times
    the point's ``condition`` number (the Jacobians of points a hair off the negative axis
    are infinite or NaN on both paths)."""
    assert fast.shape == reference.shape and fast.dtype == reference.dtype
    if fast.dtype == bool:
        np.testing.assert_array_equal(fast, reference)
        return
    axes = tuple(range(1, reference.ndim))
    scale = np.maximum(np.abs(reference).max(axis=axes, keepdims=True), 1e-300)
    scale = scale * np.reshape(condition, (-1,) + (1,) * len(axes))
    with np.errstate(invalid="ignore"):
        same = (fast == reference) | (np.isnan(fast) & np.isnan(reference))
        error = np.where(same, 0.0, np.abs(fast - reference) / scale)
    assert error.max() <= rtol, f"{error.max():.3g} at point {np.argmax(error.max(axis=axes))}"


def inverse_condition(model, theta, *, plane=False):
    """How much the angle of a distorted radius, and with ``plane`` its tangent, amplify
    a relative change: theta_d / (theta theta_d'), at least 1 (it grows without bound
    at the largest radius, where theta_d' = 0)."""
    k1, k2, k3, k4 = (float(v) for v in model.distortion)
    w = theta * theta
    poly = 1 + w * (k1 + w * (k2 + w * (k3 + w * k4)))
    slope = 1 + w * (3 * k1 + w * (5 * k2 + w * (7 * k3 + w * (9 * k4))))
    condition = np.maximum(1.0, poly / np.maximum(np.abs(slope), 1e-300))
    if plane:
        sin_cos = np.abs(np.sin(theta) * np.cos(theta))
        condition = condition * np.maximum(1.0, theta / np.maximum(sin_cos, 1e-300))
    return condition


def kernel_points(rng, model):
    """Points all around the camera and the edge cases of the closed form."""
    limit = float(model.max_angle)
    theta = np.concatenate(
        [
            rng.uniform(0, np.pi, 20_000),
            limit * (1 + np.array([-1e-6, -1e-9, -1e-12, 1e-12, 1e-9, 1e-6])),
            np.pi - np.array([1e-3, 1e-9, 0.0]),
        ]
    )
    theta = theta[theta <= np.pi]
    phi = rng.uniform(0, 2 * np.pi, theta.size)
    directions = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    points = directions.T * rng.uniform(0.01, 100, (theta.size, 1))
    # Across the switch from the series to the closed form (t = r / z = 1e-2), on and
    # about the axis, the camera centre, straight behind.
    t = np.array([0.0, 1e-300, 1e-150, 1e-12, 1e-8, 1e-4, 0.00999999, 0.01, 0.01000001, 0.1])
    near = np.stack([t * 0.6, t * -0.8, np.ones_like(t)], -1) * 2.5
    special = [[0, 0, 1.0], [0, 0, 1e-200], [0, 0, 0], [0, 0, -1.0], [1e-300, 0, -1.0]]
    special += [[1.0, 0, 0], [0, -3.0, 0], [1e-5, 1e-5, -1.0], [3.0, 4.0, 1e-12]]
    return np.concatenate([points, near, -near, special])


def kernel_pixels(rng, model, points):
    """Pixels over and past the image, at and beyond the largest radius, the centre."""
    fx, fy, cx, cy = (float(v) for v in model.params[:4])
    radius = float(model.max_distorted_radius)
    angle = rng.uniform(0, 2 * np.pi, 200)
    edge = radius * (
        1 + np.concatenate([[-1e-6, -1e-12, 0.0, 1e-12, 1e-6], rng.uniform(-1, 1, 195)])
    )
    on_edge = np.stack([cx + fx * edge * np.cos(angle), cy + fy * edge * np.sin(angle)], -1)
    wide = rng.uniform(-4000, 5000, (5000, 2))
    pixels, _ = model.project(points)
    return np.concatenate([pixels, on_edge, wide, [[cx, cy], [cx + 1e-12, cy]]])


def both_paths(method, *args):
    fast = method(*args)
    # (NumPy warns of the overflow to the infinite Jacobians of kernel_points' points
    # a hair off the negative axis.)
    with _compiled.references(), np.errstate(over="ignore", invalid="ignore"):
        reference = method(*args)
    return fast, reference


@pytest.mark.parametrize("lens", KERNEL_LENSES)
def test_kernels_equal_the_array_api_path(rng, lens):
    params, skew = KERNEL_LENSES[lens]
    model = KannalaBrandtModel(params, skew=skew)
    points = kernel_points(rng, model)
    pixels = kernel_pixels(rng, model, points)
    plane = np.concatenate(
        [rng.uniform(-6, 6, (10_000, 2)), [[0.0, 0.0], [1e-300, 0.0], [1e-8, -1e-8]]]
    )
    distorted, _ = model.distort(plane)
    distorted = np.concatenate([distorted, rng.uniform(-3, 3, (10_000, 2))])
    rays, _ = model.unproject(pixels)
    angle = np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2])
    normalized, _ = model.undistort(distorted)
    plane_angle = np.arctan(np.hypot(normalized[:, 0], normalized[:, 1]))
    cases = [
        ("project", points, 1e-12, 1.0),
        ("project_with_jacobians", points, 1e-12, 1.0),
        ("distort", plane, 1e-13, 1.0),
        ("unproject", pixels, 1e-13, inverse_condition(model, angle)),
        ("undistort", distorted, 1e-13, inverse_condition(model, plane_angle, plane=True)),
    ]
    for name, data, rtol, condition in cases:
        fast, reference = both_paths(getattr(model, name), data)
        assert model._kernel_cache is not None
        assert len(fast) == len(reference)
        for a, b in zip(fast, reference, strict=True):
            assert_close(a, b, rtol, condition)
    # Every kind of point and pixel is there.
    _, valid = model.project(points)
    assert valid.any() and (not valid.all() or float(model.max_angle) == np.pi)
    _, valid = model.unproject(pixels)
    assert valid.any() and not valid.all()


def test_kernels_invert_to_rounding_like_the_array_api_path(rng):
    model = KannalaBrandtModel(FOLDING)
    limit = np.degrees(model.max_angle)
    points = directions(rng, 20_000, limit - 0.5)  # (closer, the angle is ill-conditioned)
    pixels, valid = model.project(points)
    assert valid.all()
    for path in (None, _compiled.references):
        with path() if path else contextlib.nullcontext():
            rays, valid = model.unproject(pixels)
        assert valid.all()
        np.testing.assert_allclose(rays, points, rtol=0, atol=1e-12)


def test_kernel_table_equals_the_array_api_table():
    for params, skew in KERNEL_LENSES.values():
        model = KannalaBrandtModel(params, skew=skew)
        model.unproject(np.array([[300.0, 200.0]]))
        _, reference = model._inverse_numpy()
        table = np.empty(reference.shape)
        model._kernel_cache.table(table)
        # A few ulps apart where the lens is ill-conditioned: each entry stops on its own.
        np.testing.assert_allclose(table, reference, rtol=1e-14, atol=0)
        assert table[-1] == float(model.max_angle)


def test_kernels_treat_each_point_on_its_own(rng):
    """The inverse runs points in lockstep lanes and threads split the work: neither
    changes a single bit of any point's result."""
    from camgeo import get_num_threads, set_num_threads

    model = KannalaBrandtModel(FOLDING)
    pixels = kernel_pixels(rng, model, kernel_points(rng, model))[:70_001]
    plane = rng.uniform(-3, 3, (70_001, 2))
    rays, valid = model.unproject(pixels)
    normalized, valid_plane = model.undistort(plane)
    for i in rng.choice(len(pixels), 50, replace=False):
        one, one_valid = model.unproject(pixels[i : i + 1])
        np.testing.assert_array_equal(one[0], rays[i])
        assert one_valid[0] == valid[i]
        one, one_valid = model.undistort(plane[i : i + 1])
        np.testing.assert_array_equal(one[0], normalized[i])
        assert one_valid[0] == valid_plane[i]
    previous = get_num_threads()
    try:
        for threads in (1, 3):
            set_num_threads(threads)
            for name, data, expected in (
                ("unproject", pixels, (rays, valid)),
                ("undistort", plane, (normalized, valid_plane)),
            ):
                for a, b in zip(getattr(model, name)(data), expected, strict=True):
                    np.testing.assert_array_equal(a, b)
            jacobians = model.project_with_jacobians(pixels[:, :1] * [[1, 0, 0]] + [0, 0.5, 1])
            set_num_threads(previous)
            again = model.project_with_jacobians(pixels[:, :1] * [[1, 0, 0]] + [0, 0.5, 1])
            for a, b in zip(jacobians, again, strict=True):
                np.testing.assert_array_equal(a, b)
    finally:
        set_num_threads(previous)


def test_kernels_take_point_batches_views_and_lists(rng):
    model = KannalaBrandtModel(np.insert(np.array(WIDE), 4, -0.7), skew=True)
    points = directions(rng, 60, 170.0).reshape(3, 4, 5, 3)
    cases = [
        points,  # batches of points on one model
        np.asfortranarray(points[0, 0]),  # not C-contiguous
        points[0, :, ::2],  # a strided view
        points[0, 0].tolist(),  # not an array: the checked path, then the kernel
        points[0, 0].astype(np.int64),
        points[0, 0].astype(">f8"),  # not native: the array-API path
    ]
    for data in cases:
        batch = np.shape(data)[:-1]
        fast, reference = both_paths(model.project_with_jacobians, data)
        for a, b in zip(fast, reference, strict=True):
            assert a.shape[: len(batch)] == batch
            trailing = a.shape[len(batch) :]
            assert_close(a.reshape((-1,) + trailing), b.reshape((-1,) + trailing), 1e-12)
    pixels, _ = model.project(points)
    fast, reference = both_paths(model.unproject, pixels)
    assert fast[0].shape == (3, 4, 5, 3) and fast[1].shape == (3, 4, 5)
    assert_close(fast[0].reshape(-1, 3), reference[0].reshape(-1, 3), 1e-13)


def test_a_model_with_kernels_pickles_and_copies():
    import copy
    import pickle

    model = KannalaBrandtModel(FOLDING)
    pixels = np.array([[300.0, 200.0], [0.0, 0.0]])
    rays, valid = model.unproject(pixels)
    assert model._kernel_cache is not None
    for clone in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model), copy.copy(model)):
        assert clone._kernel_cache is None
        np.testing.assert_array_equal(clone.params, model.params)
        np.testing.assert_array_equal(clone.unproject(pixels)[0], rays)
        np.testing.assert_array_equal(clone.unproject(pixels)[1], valid)
    assert model._kernel_cache is not None


def test_kernels_refuse_non_finite_input_with_the_checked_path_errors():
    model = KannalaBrandtModel(FOLDING)
    for name, width in (
        ("project", 3),
        ("project_with_jacobians", 3),
        ("unproject", 2),
        ("distort", 2),
        ("undistort", 2),
    ):
        for bad in (np.nan, np.inf, -np.inf):
            data = np.ones((40_000, width))
            data[31_234, width - 1] = bad
            with pytest.raises(ValueError, match="must be finite; got 1 NaN or infinite"):
                getattr(model, name)(data)
            results = getattr(model, name)(data, check_finite=False)
            assert results[0].shape[0] == 40_000
            # The other points are unaffected.
            for a, b in zip(results, getattr(model, name)(data[:2]), strict=True):
                np.testing.assert_array_equal(a[:2], b)


# The field of view in C++ (kannala_brandt_limits) against its former NumPy twin ---------


def max_angles(k: np.ndarray) -> np.ndarray:
    """First root in (0, pi) of d theta_d / d theta for each row of k (..., 4); pi if none.

    The vectorized NumPy computation that the compiled kannala_brandt_limits replaced
    (the oracle it is held to).

    In v = 1 / theta^2 the slope polynomial 1 + 3 k1 w + 5 k2 w^2 + 7 k3 w^3
    + 9 k4 w^4 becomes the monic v^4 + 3 k1 v^3 + 5 k2 v^2 + 7 k3 v + 9 k4, whose
    roots are the eigenvalues of its companion matrix (batched, and well defined
    whatever coefficients vanish). The smallest positive w is the largest v;
    a few Newton steps on the slope polish it.
    """
    batch = k.shape[:-1]
    k = k.reshape(-1, 4).astype(np.float64)
    count = k.shape[0]
    companion = np.zeros((count, 4, 4))
    companion[:, 0, :] = -np.stack([3 * k[:, 0], 5 * k[:, 1], 7 * k[:, 2], 9 * k[:, 3]], -1)
    companion[:, 1, 0] = companion[:, 2, 1] = companion[:, 3, 2] = 1.0
    roots = np.linalg.eigvals(companion)
    # A root is real when its imaginary part is at rounding level; a double root
    # (a slope that touches zero) may come out with an imaginary part of order
    # sqrt(eps), which is still taken as the end of the monotone range.
    real = np.abs(roots.imag) <= 1e-6 * np.maximum(np.abs(roots), 1e-300)
    v = np.where(real & (roots.real > 1 / np.pi**2), roots.real, -np.inf)
    v_max = np.max(v, axis=-1)
    has_root = np.isfinite(v_max)
    theta = np.where(has_root, 1 / np.sqrt(np.where(has_root, v_max, 1.0)), np.pi)
    k1, k2, k3, k4 = k.T
    for _ in range(4):
        w = theta * theta
        slope = 1 + w * (3 * k1 + w * (5 * k2 + w * (7 * k3 + w * (9 * k4))))
        curvature = theta * (6 * k1 + w * (20 * k2 + w * (42 * k3 + w * (72 * k4))))
        step = slope / np.where(curvature != 0, curvature, 1.0)
        ok = has_root & (curvature != 0) & (np.abs(step) < 1e-3 * theta)
        theta = np.where(ok, theta - step, theta)
    return np.minimum(theta, np.pi).reshape(batch)


def test_limits_equal_the_numpy_oracle(rng):
    k = np.concatenate(
        [
            rng.uniform(-1, 1, (20_000, 4)) * [0.1, 0.03, 0.005, 0.001],
            rng.uniform(-1, 1, (2_000, 4)),
            [[0, 0, 0, 0], [0.1, 0, 0, 0], [-0.2, 0, 0, 0], [0, 0, 0, -1e-3], [0, 0, 0, 1e-9]],
            [WIDE[4:], FOLDING[4:], (-0.03, 0.01, -0.002, 0.0)],
        ]
    )
    model = KannalaBrandtModel(np.concatenate([np.tile(WIDE[:4], (len(k), 1)), k], axis=1))
    expected = max_angles(k)
    # Four Newton steps polish both to the root: an ulp or two apart (LAPACK's and
    # Eigen's eigenvalues differ in the last bits).
    np.testing.assert_allclose(model.max_angle, expected, rtol=5e-15, atol=0)
    w = expected * expected
    radius = expected * (1 + w * (k[:, 0] + w * (k[:, 1] + w * (k[:, 2] + w * k[:, 3]))))
    np.testing.assert_allclose(model.max_distorted_radius, radius, rtol=5e-15, atol=0)
    assert (expected == np.pi).any() and (expected < np.pi).any()
    single = KannalaBrandtModel(FOLDING)
    assert single.max_angle.shape == ()
    np.testing.assert_allclose(single.max_angle, max_angles(k[-2]), rtol=5e-15, atol=0)

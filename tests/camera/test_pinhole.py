"""PinholeModel: OpenCV's distortion family, exact undistortion, validity, Jacobians, backends.

The formula is checked here against an independent scalar transcription of
OpenCV's equations (the tilt through its rotation matrices, as
``computeTiltProjectionMatrix`` builds it); ``tests/reference/test_opencv_pinhole.py``
compares with OpenCV itself.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo.camera.models.pinhole as pinhole
from camgeo import _compiled
from camgeo.camera.models.pinhole import DISTORTION_COUNTS, PinholeModel
from camgeo.camera.registry import model_class
from camgeo.testing.cameras import (
    folding_lens,
    image_grid,
    random_pinhole_model,
    strong_rational_lens,
)

COUNTS = list(DISTORTION_COUNTS)


@pytest.fixture(params=["compiled", "reference"])
def path(request):
    """The compiled NumPy kernel of the inversion (camgeo._core.camera), or the array-API
    reference it is held to (what torch runs), for the whole test."""
    if request.param == "reference":
        with _compiled.references():
            yield request.param
    else:
        yield request.param


def opencv_formula(points, fx, fy, cx, cy, skew, k):
    """OpenCV's projection, transcribed independently (one point at a time)."""
    k = list(k) + [0.0] * (14 - len(k))
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y = k
    rot_x = np.array(
        [[1, 0, 0], [0, math.cos(tau_x), math.sin(tau_x)], [0, -math.sin(tau_x), math.cos(tau_x)]]
    )
    rot_y = np.array(
        [[math.cos(tau_y), 0, -math.sin(tau_y)], [0, 1, 0], [math.sin(tau_y), 0, math.cos(tau_y)]]
    )
    rot = rot_y @ rot_x
    proj_z = np.array([[rot[2, 2], 0, -rot[0, 2]], [0, rot[2, 2], -rot[1, 2]], [0, 0, 1]])
    tilt = proj_z @ rot
    pixels = []
    for X, Y, Z in points:
        x, y = X / Z, Y / Z
        r2 = x * x + y * y
        radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r2**2
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + s3 * r2 + s4 * r2**2
        a, b, w = tilt @ np.array([xd, yd, 1.0])
        pixels.append([fx * a / w + skew * b / w + cx, fy * b / w + cy])
    return np.array(pixels)


def points_in_view(rng, model, size, n=200, fraction=0.9):
    """Camera-frame points whose pixels lie in the central ``fraction`` of the image."""
    width, height = size
    low = np.array([0.5 - fraction / 2, 0.5 - fraction / 2]) * [width, height]
    high = np.array([0.5 + fraction / 2, 0.5 + fraction / 2]) * [width, height]
    rays, valid = model.unproject(rng.uniform(low, high, size=(n, 2)))
    assert valid.all()
    return rays * rng.uniform(0.5, 20.0, size=(n, 1))


def numeric_jacobians(model, points, step=1e-6):
    """Central differences of the pixels with respect to the points and the params."""
    params = np.asarray(model.params, dtype=np.float64)
    d_points = np.zeros(points.shape[:-1] + (2, 3))
    for i in range(3):
        h = step * np.maximum(1.0, np.abs(points[..., i : i + 1]))
        plus, minus = points.copy(), points.copy()
        plus[..., i : i + 1] += h
        minus[..., i : i + 1] -= h
        d_points[..., i] = (model.project(plus)[0] - model.project(minus)[0]) / (2 * h)
    d_params = np.zeros(points.shape[:-1] + (2, params.shape[-1]))
    for j in range(params.shape[-1]):
        h = step * max(1.0, abs(params[j]))
        plus, minus = params.copy(), params.copy()
        plus[j] += h
        minus[j] -= h
        d_params[..., j] = (
            model.with_params(plus).project(points)[0] - model.with_params(minus).project(points)[0]
        ) / (2 * h)
    return d_points, d_params


# Construction --------------------------------------------------------------------------


def test_registry_and_names():
    assert model_class("pinhole") is PinholeModel
    assert PinholeModel.param_names_for(0) == ("fx", "fy", "cx", "cy")
    assert PinholeModel.param_names_for(5, skew=True)[4:] == ("skew", "k1", "k2", "p1", "p2", "k3")
    names = PinholeModel.param_names_for(14)
    assert names[4:] == tuple("k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 tau_x tau_y".split())


@pytest.mark.parametrize("nd", COUNTS)
def test_constructors_agree(nd, rng):
    coefficients = rng.uniform(-0.01, 0.01, nd)
    a = PinholeModel.from_intrinsics(800.0, 810.0, 320.0, 240.0, coefficients)
    b = PinholeModel(np.concatenate([[800.0, 810.0, 320.0, 240.0], coefficients]))
    c = PinholeModel.from_K([[800.0, 0, 320.0], [0, 810.0, 240.0], [0, 0, 1]], coefficients)
    for model in (b, c):
        np.testing.assert_array_equal(model.params, a.params)
        assert model.num_distortion == nd and not model.has_skew
    np.testing.assert_array_equal(a.distortion, coefficients)
    np.testing.assert_array_equal(a.K, [[800.0, 0, 320.0], [0, 810.0, 240.0], [0, 0, 1]])
    assert a.with_params(a.params * 1.0).param_names == a.param_names
    assert "PinholeModel(fx=800" in repr(a)


def test_skew_parameter():
    model = PinholeModel.from_K([[800.0, 3.0, 320.0], [0, 810.0, 240.0], [0, 0, 1]], (0.1, 0, 0, 0))
    assert model.has_skew and model.param_names[4] == "skew"
    np.testing.assert_array_equal(model.K[0], [800.0, 3.0, 320.0])
    assert float(model.skew) == 3.0
    pixels, _ = model.project([[0.1, 0.2, 1.0]])
    np.testing.assert_allclose(
        pixels[0], opencv_formula([[0.1, 0.2, 1.0]], 800, 810, 320, 240, 3.0, (0.1, 0, 0, 0))[0]
    )
    assert not PinholeModel.from_intrinsics(1, 1, 0, 0).has_skew
    assert PinholeModel.from_intrinsics(1, 1, 0, 0, skew=0.0).has_skew
    assert float(PinholeModel.from_intrinsics(1, 1, 0, 0).skew) == 0.0


def test_batched_constructor():
    model = PinholeModel.from_intrinsics([800.0, 900.0], 800.0, 320.0, 240.0, np.zeros((2, 5)))
    assert model.shape == (2,) and model.params.shape == (2, 9)
    assert model[1].shape == () and float(model[1].fx) == 900.0


@pytest.mark.parametrize("count", [1, 2, 3, 6, 7, 9, 10, 11, 13, 15])
def test_rejects_wrong_coefficient_counts(count):
    with pytest.raises(ValueError, match="params must have 4 \\+ 0, 4, 5, 8, 12 or 14"):
        PinholeModel(np.ones(4 + count))
    with pytest.raises(ValueError, match="distortion must have 0, 4, 5, 8, 12 or 14"):
        PinholeModel.from_intrinsics(800, 800, 320, 240, np.zeros(count))
    with pytest.raises(ValueError, match="num_distortion must be one of 0, 4, 5, 8, 12, 14"):
        PinholeModel(np.ones(4 + count), num_distortion=count)


def test_rejects_bad_params():
    with pytest.raises(ValueError, match="fy must be finite; got nan"):
        PinholeModel([800.0, np.nan, 320.0, 240.0])
    with pytest.raises(ValueError, match="fx must be finite"):
        PinholeModel.from_intrinsics(np.inf, 800.0, 320.0, 240.0)
    with pytest.raises(ValueError, match="params must have shape"):
        PinholeModel(800.0)
    with pytest.raises(ValueError, match="params must have 8 values"):
        PinholeModel(np.ones(9), num_distortion=4)
    with pytest.raises(TypeError, match="skew must be a bool"):
        PinholeModel(np.ones(4), skew=1)
    with pytest.raises(ValueError, match="K must have the form"):
        PinholeModel.from_K([[800.0, 0, 320.0], [1.0, 800.0, 240.0], [0, 0, 1]])
    with pytest.raises(ValueError, match="K has a non-zero"):
        PinholeModel.from_K([[800.0, 2.0, 320.0], [0, 800.0, 240.0], [0, 0, 1]], skew=False)


def test_validate_refuses_non_positive_focal_lengths():
    assert PinholeModel([800.0, 800.0, 1.0, 1.0]).validate().fx == 800.0
    with pytest.raises(ValueError, match="fx must be > 0; got 0"):
        PinholeModel([0.0, 800.0, 1.0, 1.0]).validate()
    with pytest.raises(ValueError, match="fy must be > 0; got -5"):
        PinholeModel([800.0, -5.0, 1.0, 1.0]).validate()
    with pytest.raises(ValueError, match=r"fx must be > 0; got -1 at index \(1,\)"):
        PinholeModel([[800.0, 800.0, 1.0, 1.0], [-1.0, 800.0, 1.0, 1.0]]).validate()


# Projection ----------------------------------------------------------------------------


@pytest.mark.parametrize("skew", [False, True])
@pytest.mark.parametrize("nd", COUNTS)
def test_project_matches_the_formula(nd, skew, rng):
    model, size = random_pinhole_model(rng, nd, skew=skew)
    points = points_in_view(rng, model, size, n=50)
    pixels, valid = model.project(points)
    assert valid.all()
    p = np.asarray(model.params)
    expected = opencv_formula(points, *p[:4], p[4] if skew else 0.0, model.distortion)
    np.testing.assert_allclose(pixels, expected, rtol=0, atol=1e-9)


def test_project_shapes_and_broadcasting(rng):
    model, size = random_pinhole_model(rng, 8)
    points = points_in_view(rng, model, size, n=12).reshape(3, 4, 3)
    pixels, valid = model.project(points)
    assert pixels.shape == (3, 4, 2) and valid.shape == (3, 4)
    np.testing.assert_array_equal(pixels[1], model.project(points[1])[0])
    batched = model.with_params(np.stack([model.params, np.asarray(model.params) * 1.01]))
    out, ok = batched.project(points[0])
    assert out.shape == (2, 4, 2) and ok.shape == (2, 4)
    np.testing.assert_allclose(out[1], batched[1].project(points[0])[0], atol=1e-12)
    wide = model.with_params(np.stack([model.params] * 2)[:, None, :])  # shape (2, 1)
    out, ok = wide.project(points)  # (2, 1) with (3,) -> (2, 3)
    assert out.shape == (2, 3, 4, 2) and ok.shape == (2, 3, 4)


def test_project_single_point_shape():
    model = PinholeModel.from_intrinsics(800, 800, 320, 240, (0.1, 0.01, 0, 0))
    pixels, valid = model.project([[0.0, 0.0, 1.0]])
    assert pixels.shape == (1, 2) and valid.shape == (1,)
    np.testing.assert_array_equal(pixels, [[320.0, 240.0]])


@pytest.mark.parametrize("bad", [np.zeros((5, 2)), np.zeros(3), np.zeros((2, 5, 4))])
def test_project_rejects_wrong_shapes(bad):
    model = PinholeModel.from_intrinsics(800, 800, 320, 240, (0.1, 0.01, 0, 0))
    with pytest.raises(ValueError, match=r"points_cam must have shape \(\.\.\., N, 3\)"):
        model.project(bad)
    with pytest.raises(ValueError, match=r"points_cam must have shape \(\.\.\., N, 3\)"):
        model.project_with_jacobians(bad)


def test_rejects_empty_and_non_finite_input():
    model = PinholeModel.from_intrinsics(800, 800, 320, 240, (0.1, 0.01, 0, 0))
    with pytest.raises(ValueError, match="points_cam must have N >= 1; got N=0"):
        model.project(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="pixels must have N >= 1; got N=0"):
        model.unproject(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="points_cam must be finite; got 1 NaN"):
        model.project([[0.0, np.nan, 1.0]])
    with pytest.raises(ValueError, match="pixels must be finite; got 2 NaN"):
        model.unproject([[np.nan, np.inf]])
    with pytest.raises(ValueError, match="normalized must be finite"):
        model.distort([[np.nan, 0.0]])
    with pytest.raises(ValueError, match="distorted must have shape"):
        model.undistort([[0.0, 0.0, 1.0]])
    with pytest.raises(TypeError, match="pixels must be a real-valued array"):
        model.unproject("pixels")


@pytest.mark.parametrize("nd", COUNTS)
def test_points_behind_the_camera_are_masked(nd, rng):
    model, _ = random_pinhole_model(rng, nd, skew=True)
    points = np.array([[0.1, 0.1, -1.0], [0.1, 0.1, 0.0], [3e5, -2e5, -1e-300], [0.0, 0.0, 1.0]])
    pixels, valid = model.project(points)
    np.testing.assert_array_equal(valid, [False, False, False, True])
    assert np.isfinite(pixels).all()
    principal = np.asarray(model.params[2:4])
    np.testing.assert_allclose(pixels[:3], np.broadcast_to(principal, (3, 2)))
    pixels_j, valid_j, d_points, d_params = model.project_with_jacobians(points)
    np.testing.assert_array_equal(valid_j, valid)
    np.testing.assert_array_equal(pixels_j, pixels)
    assert np.all(d_points[:3] == 0) and np.all(d_params[:3] == 0)
    assert np.isfinite(d_points).all() and np.isfinite(d_params).all()


def test_points_past_the_fold_are_masked():
    model, _ = folding_lens()
    r_max = float(model.max_normalized_radius)
    radii = r_max * np.array([0.5, 0.999999, 1.000001, 1.5, 3.0, 1e6])
    points = np.stack([radii, np.zeros_like(radii), np.ones_like(radii)], axis=-1)
    pixels, valid = model.project(points)
    np.testing.assert_array_equal(valid, [True, True, False, False, False, False])
    assert np.isfinite(pixels).all()


# The valid region --------------------------------------------------------------------------


def test_fold_radius_of_a_radial_lens_is_the_turning_point():
    model, _ = folding_lens()
    k1, k2 = -0.45, 0.08
    # g(r) = r (1 + k1 r^2 + k2 r^4); g'(r) = 1 + 3 k1 s + 5 k2 s^2 = 0 at s = r^2
    s = (-3 * k1 - math.sqrt(9 * k1 * k1 - 20 * k2)) / (10 * k2)
    assert float(model.max_normalized_radius) == pytest.approx(math.sqrt(s), rel=1e-13)
    rho = math.sqrt(s) * (1 + k1 * s + k2 * s * s)
    assert float(model.max_distorted_radius) == pytest.approx(rho, rel=1e-13)


def test_vanishing_denominator_bounds_the_valid_disc():
    # f = 1 / (1 - 0.5 s): the denominator vanishes at r = sqrt(2), where g grows without bound
    model = PinholeModel.from_intrinsics(500, 500, 0, 0, (0, 0, 0, 0, 0, -0.5, 0, 0))
    assert float(model.max_normalized_radius) == pytest.approx(math.sqrt(2), rel=1e-14)
    assert float(model.max_distorted_radius) == math.inf
    radii = np.array([0.5, 1.4, 1.4143, 2.0, 10.0])
    _, valid = model.project(np.stack([radii, 0 * radii, 1 + 0 * radii], axis=-1))
    np.testing.assert_array_equal(valid, [True, True, False, False, False])
    pixels = np.array([[0.0, 0.0], [100.0, 0.0], [1e4, -2e3], [-3e3, 7e3]])
    rays, valid = model.unproject(pixels)  # every pixel has its preimage inside the disc
    assert valid.all()
    back, ok = model.project(rays)
    assert ok.all()
    assert np.abs(back - pixels).max() < 1e-9
    # Far out the map is so steep that float64 cannot certify the residual: such pixels
    # are marked invalid, and those that are certified come back to 1e-13 relative.
    far = np.array([[3e4, 0.0], [1e5, 0.0], [0.0, 7e4], [1e6, 1e6]])
    rays, valid = model.unproject(far)
    assert not valid[-1]
    back, _ = model.project(rays[valid])
    np.testing.assert_allclose(back, far[valid], rtol=1e-13)


def test_no_fold_means_an_infinite_disc():
    model = PinholeModel.from_intrinsics(500, 500, 0, 0, (-0.2, 0.05, 0, 0))  # g' > 0 for all r
    assert float(model.max_normalized_radius) == math.inf


@pytest.mark.parametrize("nd", [8, 12])
def test_conservative_disc_has_a_positive_definite_jacobian(nd, rng):
    """Inside the disc of a lens with tangential/prism terms, sym(J) > 0 (so it is one-to-one)."""
    coefficients = np.zeros(nd)
    coefficients[:5] = (-0.45, 0.08, 4e-3, -3e-3, 0.0)
    if nd == 12:
        coefficients[8:] = (3e-3, -1e-3, 2e-3, 1e-3)
    model = PinholeModel.from_intrinsics(600, 600, 0, 0, coefficients)
    radius = float(model.max_normalized_radius)
    radial = float(
        PinholeModel.from_intrinsics(600, 600, 0, 0, (-0.45, 0.08, 0, 0)).max_normalized_radius
    )
    assert 0.9 * radial < radius < radial
    theta = np.linspace(0, 2 * np.pi, 721)
    r = radius * np.sqrt(rng.uniform(0, 1, 4000))
    phi = rng.uniform(0, 2 * np.pi, 4000)
    samples = np.concatenate(
        [
            np.stack([r * np.cos(phi), r * np.sin(phi)], -1),
            0.9999999 * radius * np.stack([np.cos(theta), np.sin(theta)], -1),
        ]
    )
    points = np.concatenate([samples, np.ones((len(samples), 1))], axis=-1)
    _, valid, d_points, _ = model.project_with_jacobians(points)
    assert valid.all()
    jacobian = d_points[..., :2] / 600.0  # d distorted / d normalized at z = 1
    symmetric = 0.5 * (jacobian + np.swapaxes(jacobian, -1, -2))
    assert np.linalg.eigvalsh(symmetric).min() > 0


# Jacobians ------------------------------------------------------------------------------


@pytest.mark.parametrize("skew", [False, True])
@pytest.mark.parametrize("nd", COUNTS)
def test_jacobians_match_finite_differences(nd, skew, rng):
    model, size = random_pinhole_model(rng, nd, skew=skew)
    points = points_in_view(rng, model, size, n=40)
    pixels, valid, d_points, d_params = model.project_with_jacobians(points)
    assert valid.all()
    np.testing.assert_allclose(pixels, model.project(points)[0], rtol=0, atol=1e-12)
    assert d_points.shape == (40, 2, 3) and d_params.shape == (40, 2, model.num_params)
    numeric_points, numeric_params = numeric_jacobians(model, points)
    scale_points = np.abs(d_points).max(axis=(-1, -2), keepdims=True)
    scale_params = np.abs(d_params).max(axis=-1, keepdims=True)
    np.testing.assert_allclose(d_points, numeric_points, rtol=1e-6, atol=1e-6 * scale_points.max())
    for column in range(model.num_params):
        # each parameter's column relative to its own size (tilt and prism columns are small)
        scale = np.abs(d_params[..., column]).max() + 1e-12 * scale_params.max()
        np.testing.assert_allclose(
            d_params[..., column], numeric_params[..., column], rtol=1e-6, atol=1e-6 * scale
        )


def test_jacobians_of_a_strong_lens_and_a_batch(rng):
    model, size = strong_rational_lens()
    points = points_in_view(rng, model, size, n=30, fraction=1.0)
    _, _, d_points, d_params = model.project_with_jacobians(points)
    numeric_points, numeric_params = numeric_jacobians(model, points, step=1e-7)
    np.testing.assert_allclose(
        d_points, numeric_points, rtol=1e-6, atol=1e-6 * np.abs(d_points).max()
    )
    for column in range(model.num_params):
        scale = np.abs(d_params[..., column]).max()
        np.testing.assert_allclose(
            d_params[..., column], numeric_params[..., column], rtol=1e-6, atol=1e-6 * scale
        )
    batched = model.with_params(np.stack([model.params, np.asarray(model.params) * 1.01]))
    out = batched.project_with_jacobians(points)
    for b in range(2):
        single = batched[b].project_with_jacobians(points)
        for got, want in zip(out, single, strict=True):
            np.testing.assert_allclose(got[b], want, rtol=1e-13, atol=1e-13)


def test_blocked_evaluation_matches_one_block(rng, monkeypatch):
    """NumPy evaluates large inputs in blocks; the result must not depend on the block size."""
    model, size = random_pinhole_model(rng, 14, skew=True)
    points = points_in_view(rng, model, size, n=300)
    points[::7, 2] *= -1  # some invalid points
    big = model.project_with_jacobians(points)
    monkeypatch.setattr(pinhole, "_BLOCK", 64)
    blocked = model.project_with_jacobians(points)
    for got, want in zip(blocked, big, strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(model.project(points)[0], big[0])
    pixels = big[0][big[1]]
    with _compiled.references():
        blocked_rays = model.unproject(pixels)
        monkeypatch.setattr(pinhole, "_BLOCK", 8192)
        for got, want in zip(blocked_rays, model.unproject(pixels), strict=True):
            np.testing.assert_array_equal(got, want)


# Undistortion and unprojection --------------------------------------------------------------


def test_strong_rational_lens_round_trip_on_every_pixel(path):
    model, size = strong_rational_lens()
    if path == "reference":
        pixels = image_grid(size, 3.0)
    else:
        pixels = image_grid(size, 1.0)  # every pixel of the 1920 x 1080 image
    rays, valid = model.unproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, rtol=0, atol=1e-15)
    back, ok = model.project(rays)
    assert ok.all()
    assert np.abs(back - pixels).max() < 1e-9


def test_folding_lens_mask_is_exactly_the_fold(path):
    model, size = folding_lens()
    pixels = image_grid(size, 2.0, margin=40)  # beyond the image too: not an error
    rays, valid = model.unproject(pixels)
    rho = np.hypot(*((pixels - [639.5, 359.5]) / 600.0).T)
    rho_max = float(model.max_distorted_radius)
    sure = np.abs(rho / rho_max - 1) > 1e-9
    np.testing.assert_array_equal(valid[sure], rho[sure] < rho_max)
    assert 0.3 < valid.mean() < 0.7  # the fold lies well inside the image
    np.testing.assert_array_equal(
        rays[~valid], np.broadcast_to([0.0, 0.0, 1.0], rays[~valid].shape)
    )
    back, ok = model.project(rays[valid])
    assert ok.all()
    assert np.abs(back - pixels[valid]).max() < 1e-9


def test_pixels_just_inside_the_fold_round_trip():
    model, _ = folding_lens()
    rho_max = float(model.max_distorted_radius)
    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for fraction in (1 - 1e-4, 1 - 1e-7, 1 - 1e-9):
        radius = 600.0 * rho_max * fraction
        pixels = np.stack([639.5 + radius * np.cos(angles), 359.5 + radius * np.sin(angles)], -1)
        rays, valid = model.unproject(pixels)
        assert valid.all()
        back, ok = model.project(rays)
        assert ok.all() and np.abs(back - pixels).max() < 1e-9
    radius = 600.0 * rho_max * (1 + 1e-9)
    pixels = np.stack([639.5 + radius * np.cos(angles), 359.5 + radius * np.sin(angles)], -1)
    assert not model.unproject(pixels)[1].any()


def test_folding_lens_with_tangential_terms_is_a_bijection_on_its_valid_sets(path, rng):
    """project and unproject invert each other on their valid sets (2-D Newton, the disc)."""
    model = PinholeModel.from_intrinsics(
        600.0, 600.0, 639.5, 359.5, (-0.45, 0.08, 4e-3, -3e-3, 0.0, 0.0, 0.0, 0.0, 3e-3, 0, 2e-3, 0)
    )
    pixels = image_grid((1280, 720), 4.0)
    rays, valid = model.unproject(pixels)
    assert 0.2 < valid.mean() < 0.7
    back, ok = model.project(rays[valid])
    assert ok.all() and np.abs(back - pixels[valid]).max() < 1e-9
    # every point inside the valid disc comes back from its pixel
    radius = float(model.max_normalized_radius)
    r = radius * np.sqrt(rng.uniform(0, 1, 3000)) * 0.999999
    phi = rng.uniform(0, 2 * np.pi, 3000)
    points = np.stack([r * np.cos(phi), r * np.sin(phi), np.ones_like(r)], axis=-1)
    px, ok = model.project(points)
    assert ok.all()
    rays, valid = model.unproject(px)
    assert valid.all()
    np.testing.assert_allclose(rays / rays[:, 2:], points, rtol=0, atol=1e-10)


@pytest.mark.parametrize("skew", [False, True])
@pytest.mark.parametrize("nd", COUNTS)
def test_random_models_round_trip(nd, skew, rng):
    model, size = random_pinhole_model(rng, nd, skew=skew)
    pixels = image_grid(size, 16.0, margin=64)
    rays, valid = model.unproject(pixels)
    assert valid.all()  # random_pinhole_model is invertible beyond its image
    back, ok = model.project(rays)
    assert ok.all() and np.abs(back - pixels).max() < 1e-9
    normalized = rays[:, :2] / rays[:, 2:]
    distorted, ok = model.distort(normalized)
    assert ok.all()
    undistorted, ok = model.undistort(distorted)
    assert ok.all()
    np.testing.assert_allclose(undistorted, normalized, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("nd", [4, 5, 8, 12, 14])
def test_compiled_kernel_matches_the_reference(nd, rng):
    model, size = random_pinhole_model(rng, nd, skew=nd == 12)
    pixels = image_grid(size, 8.0, margin=200)
    fold = folding_lens()[0]
    for lens, px in ((model, pixels), (fold, image_grid((1280, 720), 4.0, margin=50))):
        compiled = lens.unproject(px)
        distorted = rng.uniform(-1.5, 1.5, (500, 2))
        compiled_und = lens.undistort(distorted)
        with _compiled.references():
            reference = lens.unproject(px)
            reference_und = lens.undistort(distorted)
        for got, want in ((compiled, reference), (compiled_und, reference_und)):
            np.testing.assert_array_equal(got[1], want[1])
            np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-13)


def test_uncertified_pixels_are_invalid_never_wrong(monkeypatch):
    """With the Newton iterations cut short, pixels are marked invalid, not returned wrong."""
    monkeypatch.setattr(pinhole, "_RADIAL_STEPS", 0)
    monkeypatch.setattr(pinhole, "_PLANE_STEPS", 0)
    monkeypatch.setattr(pinhole, "_BRACKET_STEPS", 0)
    monkeypatch.setattr(pinhole, "_DAMPED_STEPS", 0)
    for model, size in (strong_rational_lens(), folding_lens()):
        pixels = image_grid(size, 16.0)
        with _compiled.references():
            rays, valid = model.unproject(pixels)
        assert valid.mean() < 0.2  # the table guess alone is not within the tolerance
        if valid.any():
            back, _ = model.project(rays[valid])
            assert np.abs(back - pixels[valid]).max() < 1e-9


def test_compiled_kernel_without_fallback_marks_invalid(monkeypatch):
    """The kernel's main pass alone: what it cannot certify near the fold is invalid."""
    monkeypatch.setattr(pinhole, "_BRACKET_STEPS", 0)
    monkeypatch.setattr(pinhole, "_DAMPED_STEPS", 0)
    model, size = folding_lens()
    pixels = image_grid(size, 0.5)
    rays, valid = model.with_params(model.params).unproject(pixels)  # fresh kernel arguments
    monkeypatch.undo()
    reference_valid = model.with_params(model.params).unproject(pixels)[1]
    assert np.all(valid <= reference_valid) and valid.sum() < reference_valid.sum()
    back, _ = model.project(rays[valid])
    assert np.abs(back - pixels[valid]).max() < 1e-9


def test_tilted_sensor_horizon_is_masked():
    # a strong tilt puts the horizon W = 0 at a distorted x of cot(tau_y) ~ 2.7
    model = PinholeModel.from_intrinsics(
        100.0, 100.0, 0.0, 0.0, (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, 0.35)
    )
    points = np.array([[-1.0, 0, 1.0], [2.0, 0, 1.0], [-5.0, 0, 1.0], [-50.0, 0, 1.0]])
    pixels, valid = model.project(points)
    np.testing.assert_array_equal(valid, [True, True, False, False])
    assert np.isfinite(pixels).all()
    rays, ok = model.unproject(pixels[valid])
    assert ok.all()
    np.testing.assert_allclose(rays / rays[:, 2:], points[valid], atol=1e-12)
    _, ok = model.unproject([[-300.0, 0.0], [1e5, 0.0]])
    assert ok[0] and not ok[1]  # the second pixel is beyond the horizon of the tilt


def test_batched_models_unproject_with_their_own_tables():
    lenses = [strong_rational_lens()[0], folding_lens()[0]]
    params = np.stack([np.asarray(m.params)[:8] for m in lenses[1:]] * 3)
    params[1, 4] = -0.3  # k1: another fold
    params[2, 5] = 0.02  # k2
    model = PinholeModel(params)
    pixels = image_grid((1280, 720), 10.0, margin=30)
    for context in (contextlib.nullcontext, _compiled.references):
        with context():
            rays, valid = model.unproject(pixels)
            for b in range(3):
                single_rays, single_valid = model[b].unproject(pixels)
                np.testing.assert_array_equal(valid[b], single_valid)
                np.testing.assert_allclose(rays[b], single_rays, rtol=0, atol=1e-14)
    assert len({int(v.sum()) for v in valid}) == 3


def test_distort_and_undistort_map_between_the_planes():
    model, _ = folding_lens()
    r_max = float(model.max_normalized_radius)
    normalized = np.array([[0.1, -0.2], [0.6, 0.5], [r_max * 1.01, 0.0], [-3.0, 1.0]])
    distorted, valid = model.distort(normalized)
    np.testing.assert_array_equal(valid, [True, True, False, False])
    np.testing.assert_allclose(
        distorted[:2],
        normalized[:2]
        * (
            1
            - 0.45 * (normalized[:2] ** 2).sum(-1, keepdims=True)
            + 0.08 * (normalized[:2] ** 2).sum(-1, keepdims=True) ** 2
        ),
    )
    back, ok = model.undistort(distorted[valid])
    assert ok.all()
    np.testing.assert_allclose(back, normalized[valid], atol=1e-13)
    none = PinholeModel([500.0, 500.0, 0.0, 0.0])
    out, ok = none.distort(normalized)
    np.testing.assert_array_equal(out, normalized)
    assert ok.all()


# Backends ------------------------------------------------------------------------------------


@pytest.mark.parametrize("nd", [0, 5, 8, 14])
def test_backends_agree(backend, nd, rng):
    model, size = random_pinhole_model(rng, nd, skew=nd == 14)
    points = points_in_view(rng, model, size, n=30)
    points[3, 2] = -1.0
    pixels_np = model.project(points)[0]
    model_b = model.with_params(backend.asarray(model.params))
    points_b = backend.asarray(points)
    pixels, valid = model_b.project(points_b)
    np.testing.assert_allclose(backend.to_numpy(pixels), pixels_np, rtol=0, atol=1e-10)
    assert not backend.to_numpy(valid)[3]
    for got, want in zip(
        model_b.project_with_jacobians(points_b), model.project_with_jacobians(points), strict=True
    ):
        np.testing.assert_allclose(backend.to_numpy(got), want, rtol=1e-12, atol=1e-12)
    pixels_in = backend.asarray(image_grid(size, 40.0, margin=20))
    rays, ok = model_b.unproject(pixels_in)
    want_rays, want_ok = model.unproject(backend.to_numpy(pixels_in))
    np.testing.assert_array_equal(backend.to_numpy(ok), want_ok)
    np.testing.assert_allclose(backend.to_numpy(rays), want_rays, rtol=0, atol=1e-13)
    distorted, ok = model_b.distort(backend.asarray(want_rays[:, :2] / want_rays[:, 2:]))
    und, ok2 = model_b.undistort(distorted)
    assert backend.to_numpy(ok).all() and backend.to_numpy(ok2).all()
    np.testing.assert_allclose(
        backend.to_numpy(und), want_rays[:, :2] / want_rays[:, 2:], atol=1e-12
    )


@pytest.mark.parametrize("nd", [5, 8, 14])
def test_float32_is_kept(backend, nd, rng):
    model, size = random_pinhole_model(rng, nd)
    points = points_in_view(rng, model, size, n=20)
    model32 = model.with_params(backend.asarray(model.params, "float32"))
    pixels, _ = model32.project(backend.asarray(points, "float32"))
    assert str(pixels.dtype).endswith("float32")
    np.testing.assert_allclose(backend.to_numpy(pixels), model.project(points)[0], atol=1e-2)
    pixels64 = model.project(points)[0]
    rays, valid = model32.unproject(backend.asarray(pixels64, "float32"))
    assert str(rays.dtype).endswith("float32") and backend.to_numpy(valid).all()
    back, _ = model.project(backend.to_numpy(rays).astype(np.float64))
    assert np.abs(back - pixels64).max() < 5e-3


@pytest.mark.torch
@pytest.mark.parametrize("nd,skew", [(0, False), (4, False), (8, False), (12, False), (14, True)])
def test_gradcheck_project(nd, skew, rng):
    import torch

    model, size = random_pinhole_model(rng, nd, skew=skew)
    points = torch.tensor(points_in_view(rng, model, size, n=6), requires_grad=True)
    params = torch.tensor(np.asarray(model.params), requires_grad=True)

    def project(points, params):
        return model.with_params(params).project(points)[0]

    assert torch.autograd.gradcheck(project, (points, params), eps=1e-6, atol=1e-5)
    # and the analytic Jacobians are the autograd ones
    pixels, _, d_points, d_params = model.with_params(params).project_with_jacobians(points)
    auto = torch.autograd.functional.jacobian(project, (points, params))
    diag = torch.arange(points.shape[0])
    np.testing.assert_allclose(
        auto[0][diag, :, diag].detach(), d_points.detach(), rtol=1e-10, atol=1e-9
    )
    np.testing.assert_allclose(auto[1].detach(), d_params.detach(), rtol=1e-10, atol=1e-9)


@pytest.mark.torch
def test_gradients_stay_finite_at_masked_points():
    import torch

    model, _ = folding_lens()
    params = torch.tensor(np.asarray(model.params), requires_grad=True)
    points = torch.tensor(
        [[0.1, 0.0, 0.0], [0.2, 0.1, -1.0], [5.0, 0.0, 1.0], [0.1, 0.2, 1.0]], requires_grad=True
    )
    pixels, valid = model.with_params(params).project(points)
    pixels.sum().backward()
    assert valid.tolist() == [False, False, False, True]
    assert torch.isfinite(points.grad).all() and torch.isfinite(params.grad).all()
    assert (points.grad[:3] == 0).all()
    pixels_in = torch.tensor([[639.5, 359.5], [2000.0, 359.5], [700.0, 400.0]], requires_grad=True)
    rays, valid = model.with_params(params).unproject(pixels_in)
    rays.sum().backward()
    assert valid.tolist() == [True, False, True]
    assert torch.isfinite(pixels_in.grad).all() and (pixels_in.grad[1] == 0).all()


@pytest.mark.torch
@pytest.mark.parametrize("nd,skew", [(5, False), (8, False), (14, True)])
def test_gradcheck_unproject(nd, skew, rng):
    import torch

    model, size = random_pinhole_model(rng, nd, skew=skew)
    pixels = torch.tensor(
        rng.uniform([50, 50], [size[0] - 50, size[1] - 50], (5, 2)), requires_grad=True
    )
    params = torch.tensor(np.asarray(model.params), requires_grad=True)

    def unproject(pixels, params):
        rays, valid = model.with_params(params).unproject(pixels)
        assert bool(valid.all())
        return rays

    def undistort(distorted, params):
        return model.with_params(params).undistort(distorted)[0]

    assert torch.autograd.gradcheck(unproject, (pixels, params), eps=1e-6, atol=1e-6)
    distorted = torch.tensor(rng.uniform(-0.4, 0.4, (4, 2)), requires_grad=True)
    assert torch.autograd.gradcheck(undistort, (distorted, params), eps=1e-6, atol=1e-6)


@pytest.mark.torch
def test_gradcheck_unproject_strong_lens(rng):
    import torch

    model, size = strong_rational_lens()
    pixels = torch.tensor(
        [[0.0, 0.0], [1919.0, 1079.0], [960.0, 100.0]], dtype=torch.float64, requires_grad=True
    )
    params = torch.tensor(np.asarray(model.params), requires_grad=True)

    def unproject(pixels, params):
        return model.with_params(params).unproject(pixels)[0]

    assert torch.autograd.gradcheck(unproject, (pixels, params), eps=1e-7, atol=1e-6, rtol=1e-4)


# Properties ---------------------------------------------------------------------------------


@settings(max_examples=30)
@given(seed=st.integers(0, 2**32 - 1), nd=st.sampled_from(COUNTS), skew=st.booleans())
def test_unproject_of_project_lies_on_the_ray(seed, nd, skew):
    rng = np.random.default_rng(seed)
    model, size = random_pinhole_model(rng, nd, skew=skew)
    points = points_in_view(rng, model, size, n=20, fraction=1.0)
    pixels, valid = model.project(points)
    assert valid.all()
    rays, ok = model.unproject(pixels)
    assert ok.all()
    directions = points / np.linalg.norm(points, axis=-1, keepdims=True)
    np.testing.assert_allclose(rays, directions, rtol=0, atol=1e-12)

"""camgeo::Lens (cpp/camera/lens.h) and camera._lens.lens_spec, which packs a model for it.

The lens is held to each model's ``project_with_jacobians`` on many random cameras
(every pinhole coefficient count with and without skew, strong distortion, strong
tilt; Kannala-Brandt with and without skew, with a limited view) and on points in
front, behind, at the camera centre, at and across the edge of the valid region: the
same masks, the pinhole pixels and derivatives bit for bit, Kannala-Brandt's bit for bit
with its compiled kernel and to 1e-12 with its array-API path (NumPy's SIMD atan2 and
the C library's round differently by an ulp); the derivatives also against central
differences.
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.camera import CameraModel, KannalaBrandtModel, PinholeModel
from camgeo.camera._lens import KANNALA_BRANDT, PINHOLE, lens_spec
from camgeo.camera.models.pinhole import DISTORTION_COUNTS
from camgeo.testing.cameras import (
    example_fisheye_lens,
    example_pinhole_lens,
    folding_lens,
    random_fisheye_model,
    random_pinhole_model,
    strong_rational_lens,
)

# Half-widths of the coefficient draws of strong_pinhole, in OpenCV's order: several
# times what calibrations of ordinary lenses give (testing.cameras._RANGES).
_STRONG = (0.8, 0.4, 0.03, 0.03, 0.2, 0.8, 0.4, 0.1, 0.02, 0.005, 0.02, 0.005, 0.35, 0.35)


def lens_project(model, points):
    kind, params, extras = lens_spec(model)
    return _compiled.core("camera").lens_project(kind, params, extras, points)


def strong_pinhole(rng, num_distortion, skew):
    """A random pinhole model with strong distortion and tilt (its disc may be small)."""
    fx = rng.uniform(200.0, 1500.0)
    head = [fx, fx * rng.uniform(0.9, 1.1), rng.uniform(200, 700), rng.uniform(150, 500)]
    if skew:
        head.append(rng.uniform(-5.0, 5.0))
    coefficients = [rng.uniform(-w, w) for w in _STRONG[:num_distortion]]
    return PinholeModel(np.array(head + coefficients), num_distortion=num_distortion, skew=skew)


def strong_fisheye(rng, skew):
    """A random Kannala-Brandt model; k1 < 0 mostly turns theta_d inside (0, pi)."""
    head = [rng.uniform(150.0, 600.0), rng.uniform(150.0, 600.0), 640.0, 512.0]
    if skew:
        head.append(rng.uniform(-3.0, 3.0))
    k = [rng.uniform(-0.35, 0.1), rng.uniform(-0.05, 0.05), rng.uniform(-0.01, 0.01)]
    return KannalaBrandtModel(np.array(head + k + [rng.uniform(-0.002, 0.002)]), skew=skew)


def on_rays(rng, directions, count_per_ray=1):
    """Points at random depths (0.05 to 20) along ``directions`` (M, 3)."""
    depth = rng.uniform(0.05, 20.0, (directions.shape[0], count_per_ray, 1))
    return (directions[:, None, :] * depth).reshape(-1, 3)


def pinhole_points(rng, model):
    """Points in front (inside and past the valid disc), at its edge, behind, at z = 0."""
    nd = model.num_distortion
    s_max = float(model.max_normalized_radius) ** 2 if nd else np.inf
    reach = min(1.6 * np.sqrt(s_max), 4.0) if np.isfinite(s_max) else 4.0
    angle = rng.uniform(0, 2 * np.pi, 400)
    radius = reach * np.sqrt(rng.uniform(0, 1, 400))
    plane = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.ones(400)], -1)
    pieces = [on_rays(rng, plane)]
    if np.isfinite(s_max):  # at the edge of the disc, both sides, to the last bits
        edge = np.sqrt(s_max) * np.array([1 - 1e-9, 1 - 4e-16, 1.0, 1 + 4e-16, 1 + 1e-9])
        phi = rng.uniform(0, 2 * np.pi, edge.size)
        pieces.append(np.stack([edge * np.cos(phi), edge * np.sin(phi), np.ones(edge.size)], -1))
    behind = rng.normal(size=(40, 3))
    behind[:, 2] = -np.abs(behind[:, 2])
    behind[:5, 2] = 0.0
    behind[5, 2] = -0.0
    pieces += [behind, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -2.0]])]
    return np.concatenate(pieces)


def fisheye_points(rng, model):
    """Directions from the axis to straight behind, across max_angle, at the centre."""
    theta_max = float(model.max_angle)
    theta = np.concatenate(
        [
            rng.uniform(0, np.pi, 400),
            theta_max * np.array([1 - 1e-9, 1 - 1e-15, 1.0, 1 + 1e-15, 1 + 1e-9]),
            [0.0, 1e-9, 3e-3, 1e-2, np.pi],  # on the axis, the series, both sides of its end
        ]
    )
    theta = theta[theta <= np.pi]
    phi = rng.uniform(0, 2 * np.pi, theta.size)
    rays = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    return np.concatenate([on_rays(rng, rays), np.zeros((1, 3)), [[0.0, 0.0, -1.0]]])


def reference(model, points):
    """The model's array-API path (pixels, valid, d_points)."""
    with _compiled.references():
        pixels, valid, d_points, _ = model.project_with_jacobians(points)
    return pixels, valid, d_points


def assert_close_per_point(actual, expected, rtol):
    """|actual - expected| <= rtol times the largest entry of each point's expected value."""
    axes = tuple(range(1, expected.ndim))
    scale = np.maximum(np.abs(expected).max(axis=axes, keepdims=True), 1e-300)
    error = np.abs(actual - expected) / scale
    assert error.max() <= rtol, f"{error.max():.3g} at point {np.argmax(error.max(axis=axes))}"


def pinhole_cases():
    cases = []
    for nd in DISTORTION_COUNTS:
        for skew in (False, True):
            cases += [("random", nd, skew), ("strong", nd, skew)]
    return cases


@pytest.mark.parametrize(("draw", "num_distortion", "skew"), pinhole_cases())
def test_pinhole_lens_is_the_model_bit_for_bit(draw, num_distortion, skew):
    rng = np.random.default_rng([num_distortion, skew, draw == "strong"])
    for seed in range(12):
        if draw == "random":
            model, _ = random_pinhole_model(rng, num_distortion, skew=skew)
        else:
            model = strong_pinhole(rng, num_distortion, skew)
        points = pinhole_points(rng, model)
        pixels, valid, d_points = lens_project(model, points)
        expected = reference(model, points)
        assert not valid.all() and valid.any(), seed
        np.testing.assert_array_equal(valid, expected[1])
        np.testing.assert_array_equal(pixels, expected[0])
        np.testing.assert_array_equal(d_points, expected[2])


@pytest.mark.parametrize(
    "lens",
    [
        example_pinhole_lens(14, skew=True, scale=3.0)[0],  # folds near the corners
        strong_rational_lens()[0],
        folding_lens()[0],
        PinholeModel(  # strong tilt: the horizon W = 0 inside the valid disc
            np.array([500, 480, 320, 240, 0.1, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.2, -1.0]),
            num_distortion=14,
        ),
    ],
    ids=["folding_14_skew", "strong_rational", "folding", "steep_tilt"],
)
def test_hard_pinhole_lenses_are_the_model_bit_for_bit(lens):
    rng = np.random.default_rng(7)
    points = pinhole_points(rng, lens)
    pixels, valid, d_points = lens_project(lens, points)
    expected = reference(lens, points)
    np.testing.assert_array_equal(valid, expected[1])
    np.testing.assert_array_equal(pixels, expected[0])
    np.testing.assert_array_equal(d_points, expected[2])


def test_steep_tilt_masks_points_behind_the_sensor():
    model = PinholeModel(
        np.array([500.0, 480.0, 320.0, 240.0] + [0.0] * 12 + [1.2, -1.0]), num_distortion=14
    )
    # W = d x + e y + g with d = sin(tau_y) < 0, e = -sin(tau_x) cos(tau_y) < 0, g > 0.
    points = np.array([[0.0, 0.0, 1.0], [0.05, 0.05, 1.0], [3.0, 3.0, 1.0]])
    _, valid, d_points = lens_project(model, points)
    np.testing.assert_array_equal(valid, [True, True, False])
    np.testing.assert_array_equal(d_points[2], 0.0)


@pytest.mark.parametrize("skew", [False, True])
@pytest.mark.parametrize("draw", ["random", "strong"])
def test_kannala_brandt_lens_is_the_model(draw, skew):
    rng = np.random.default_rng([skew, draw == "strong", 16])
    limited = 0
    for seed in range(16):
        if draw == "random":
            model, _ = random_fisheye_model(rng, skew=skew)
        else:
            model = strong_fisheye(rng, skew)
        limited += float(model.max_angle) < np.pi
        points = fisheye_points(rng, model)
        pixels, valid, d_points = lens_project(model, points)
        # The model's compiled kernel: the same per-point code.
        compiled = model.project_with_jacobians(points)
        for actual, expected in zip((pixels, valid, d_points), compiled[:3], strict=True):
            np.testing.assert_array_equal(actual, expected)
        expected = reference(model, points)
        np.testing.assert_array_equal(valid, expected[1])
        assert not valid.all() and valid.any(), seed
        assert_close_per_point(pixels, expected[0], 1e-12)
        # Off the negative axis, where theta / r and its derivatives are finite.
        away = np.hypot(points[:, 0], points[:, 1]) > 1e-3 * np.abs(points[:, 2])
        assert_close_per_point(d_points[away], expected[2][away], 1e-12)
    assert draw == "random" or limited >= 8  # the strong draws test a limited view


def test_example_fisheye_lens_is_the_model():
    model, _ = example_fisheye_lens()
    rng = np.random.default_rng(3)
    points = fisheye_points(rng, model)
    actual = lens_project(model, points)
    for a, e in zip(actual, model.project_with_jacobians(points)[:3], strict=True):
        np.testing.assert_array_equal(a, e)


def central_differences(model, points, step):
    """d pixel / d point (N, 2, 3) by central differences of the lens."""
    columns = []
    for axis in range(3):
        offset = np.zeros(3)
        offset[axis] = 1.0
        h = step[:, None] * offset
        plus, plus_ok, _ = lens_project(model, points + h)
        minus, minus_ok, _ = lens_project(model, points - h)
        columns.append(((plus - minus) / (2 * step[:, None]), plus_ok & minus_ok))
    d_points = np.stack([c[0] for c in columns], axis=-1)
    return d_points, np.logical_and.reduce([c[1] for c in columns])


@pytest.mark.parametrize(
    "model",
    [
        strong_pinhole(np.random.default_rng(5), 14, True),
        strong_pinhole(np.random.default_rng(6), 12, False),
        strong_pinhole(np.random.default_rng(8), 8, True),
        example_pinhole_lens(5)[0],
        example_pinhole_lens(0, skew=True)[0],
        strong_rational_lens()[0],
        strong_fisheye(np.random.default_rng(9), True),
        example_fisheye_lens()[0],
    ],
    ids=["strong14", "strong12", "strong8", "example5", "skew0", "rational", "kb", "kb_wide"],
)
def test_d_points_match_central_differences(model):
    rng = np.random.default_rng(11)
    if isinstance(model, PinholeModel):
        points = pinhole_points(rng, model)[:400]  # the random ones, in front
    else:
        points = fisheye_points(rng, model)[:400]
    step = 1e-7 * np.linalg.norm(points, axis=-1)
    numeric, ok = central_differences(model, points, step)
    _, valid, d_points = lens_project(model, points)
    use = valid & ok
    assert use.sum() > 100
    assert_close_per_point(d_points[use], numeric[use], 1e-6)


def test_lens_spec_packs_the_model():
    pinhole, _ = example_pinhole_lens(14, skew=True)
    kind, params, extras = lens_spec(pinhole)
    assert kind == PINHOLE and params.dtype == np.float64 and params.flags.c_contiguous
    np.testing.assert_array_equal(params, pinhole.params)
    assert extras.shape == (9,) and tuple(extras[:2]) == (14, 1)
    assert np.sqrt(extras[2]) == float(pinhole.max_normalized_radius)  # the valid disc
    tau_x, tau_y = pinhole.params[-2:]
    np.testing.assert_allclose(extras[3:5], [np.cos(tau_x), -np.sin(tau_x) * np.sin(tau_y)])
    assert not params.flags.writeable and not extras.flags.writeable
    assert lens_spec(pinhole) is lens_spec(pinhole)  # made once per model
    kind, _, extras = lens_spec(PinholeModel(np.array([500.0, 500.0, 320.0, 240.0])))
    assert kind == PINHOLE and tuple(extras[:3]) == (0, 0, np.inf)
    fisheye, _ = example_fisheye_lens()
    kind, params, extras = lens_spec(fisheye)
    assert kind == KANNALA_BRANDT and params.shape == (8,)
    np.testing.assert_array_equal(extras, [float(fisheye.max_angle)])


class _Pinhole(PinholeModel):
    """A subclass: it may change what projection means."""


class _Custom(CameraModel):
    name = "custom_for_lens_spec"

    def __init__(self):
        super().__init__(np.array([500.0, 500.0, 320.0, 240.0]), ("fx", "fy", "cx", "cy"))


def test_lens_spec_is_none_for_other_models():
    params = example_pinhole_lens(5)[0].params
    fisheye = example_fisheye_lens()[0].params
    models = [
        _Custom(),
        _Pinhole(params),
        PinholeModel(np.stack([params, params])),  # batched
        KannalaBrandtModel(np.stack([fisheye, fisheye])),
        PinholeModel(params.astype(np.float32)),
        KannalaBrandtModel(fisheye.astype(np.float32)),
    ]
    for model in models:
        assert lens_spec(model) is None, model
        assert lens_spec(model) is None, model  # and again, from the cache
    assert lens_spec(None) is None


def test_lens_spec_is_none_for_torch_models():
    torch = pytest.importorskip("torch")
    params = torch.as_tensor(example_pinhole_lens(8)[0].params)
    assert lens_spec(PinholeModel(params)) is None
    fisheye = torch.as_tensor(example_fisheye_lens()[0].params)
    assert lens_spec(KannalaBrandtModel(fisheye)) is None

"""Camera: model + extrinsics + image size; its constructors, maps, resampled cameras, backends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camgeo.camera import (
    MODELS,
    Camera,
    CameraModel,
    KannalaBrandtModel,
    PinholeModel,
    create_camera,
    undistort_pixels,
)
from camgeo.lie.se3 import Pose
from camgeo.testing import look_at, random_pose
from camgeo.testing.cameras import folding_lens, image_grid, random_pinhole_model
from camgeo.testing.strategies import poses

SIZE = (640, 480)


# Sample models, one factory per registered model: the tests that must hold for
# every model (scaling, cropping, batching) run over the whole registry, and a
# model registered without a factory here fails test_every_model_has_a_sample.


def _pinhole(rng, skew=True):
    model, _ = random_pinhole_model(rng, 14, SIZE, skew=skew)
    return model


def _kannala_brandt(rng, skew=True):
    f = rng.uniform(300, 360)  # the image corners stay below 90 degrees from the axis
    values = [
        f,
        f * rng.uniform(0.98, 1.02),
        319.5 + rng.uniform(-8, 8),
        239.5 + rng.uniform(-8, 8),
    ]
    if skew:
        values.append(rng.uniform(-1.0, 1.0))
    values += [
        rng.uniform(-0.05, 0.05),
        rng.uniform(-0.02, 0.02),
        rng.uniform(-0.005, 0.005),
        rng.uniform(-0.001, 0.001),
    ]
    return KannalaBrandtModel(np.array(values), skew=skew)


SAMPLES = {"pinhole": _pinhole, "kannala_brandt": _kannala_brandt}


def test_every_model_has_a_sample():
    # camgeo's own models; a test elsewhere may register a toy model of its own.
    ours = {name for name, cls in MODELS.items() if cls.__module__.startswith("camgeo.")}
    assert {"pinhole", "kannala_brandt"} <= ours
    assert ours <= set(SAMPLES), f"add a sample for {ours - set(SAMPLES)}"


def points_in_view(rng, camera, n=50, depth=(1.0, 10.0)):
    """World points that project into the image of an unbatched camera."""
    pixels = rng.uniform([20, 20], [camera.width - 21, camera.height - 21], (n, 2))
    origins, directions, valid = camera.backproject(pixels)
    assert valid.all()
    return origins + rng.uniform(*depth, (n, 1)) * directions


def posed(model, rng):
    cam_from_world = look_at(rng.normal(0, 3, 3) + [0, 0, -8], rng.normal(0, 0.5, 3))
    return Camera(model, cam_from_world, SIZE)


# Construction -------------------------------------------------------------------------


def test_direct_construction_defaults():
    model = PinholeModel([500.0, 500.0, 319.5, 239.5])
    camera = Camera(model)
    assert camera.model is model
    assert camera.image_size is None and camera.width is None and camera.height is None
    assert camera.shape == ()
    np.testing.assert_array_equal(camera.cam_from_world.matrix(), np.eye(4))
    np.testing.assert_array_equal(camera.K, model.K)
    np.testing.assert_array_equal(camera.center_world, np.zeros(3))


def test_direct_construction_is_the_fast_path_without_value_checks():
    # A negative focal length is a value problem: direct construction leaves it to create_camera.
    camera = Camera(PinholeModel([-500.0, 500.0, 319.5, 239.5]), image_size=SIZE)
    assert camera.model.fx == -500.0
    with pytest.raises(ValueError, match="fx must be > 0; got -500"):
        create_camera(camera.model, image_size=SIZE)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"model": np.eye(3)}, TypeError, "model must be a CameraModel; got ndarray"),
        (
            {"cam_from_world": np.eye(4)},
            TypeError,
            "cam_from_world must be a Pose.*Pose.from_matrix",
        ),
        ({"image_size": (640.0, 480)}, TypeError, "image_size must be .*width 640.0 of type float"),
        ({"image_size": (640, 480, 3)}, TypeError, "image_size must be \\(width, height\\)"),
        ({"image_size": "640x480"}, TypeError, "image_size must be \\(width, height\\)"),
        ({"image_size": (640, 0)}, ValueError, "image_size must be positive; got height 0"),
        ({"image_size": (True, 480)}, TypeError, "image_size must be"),
        (
            {"cam_from_world": Pose.identity((3,))},
            ValueError,
            "cam_from_world has batch shape \\(3,\\) but model has batch shape \\(2,\\)",
        ),
        (
            {"cam_from_world": Pose.identity(frames=("world", "cam"))},
            ValueError,
            "world_from_cam \\(pass its inverse\\)",
        ),
    ],
)
def test_camera_rejects(kwargs, error, match):
    model = kwargs.pop("model", PinholeModel(np.tile([500.0, 500.0, 319.5, 239.5], (2, 1))))
    with pytest.raises(error, match=match):
        Camera(model, **kwargs)


def test_create_camera_defaults_and_keywords():
    camera = create_camera(fx=500.0, image_size=SIZE)
    assert isinstance(camera.model, PinholeModel)
    np.testing.assert_array_equal(camera.model.params, [500.0, 500.0, 319.5, 239.5])
    camera = create_camera(fx=500.0, fy=510.0, cx=300.0, cy=200.0, skew=0.5)
    assert camera.image_size is None and camera.model.param_names[4] == "skew"
    np.testing.assert_array_equal(camera.K, [[500.0, 0.5, 300.0], [0.0, 510.0, 200.0], [0, 0, 1]])
    # A mapping of coefficients picks the shortest of OpenCV's lists that holds them.
    for names, count in (
        ({"k1": 0.1}, 4),
        ({"k3": 0.01}, 5),
        ({"k6": 0.01}, 8),
        ({"s2": 1e-4}, 12),
    ):
        model = create_camera(fx=500.0, image_size=SIZE, distortion=names).model
        assert model.num_distortion == count
        name = next(iter(names))
        assert model.param(name) == names[name]
    model = create_camera(
        "kannala_brandt", fx=300.0, image_size=SIZE, distortion={"k2": 0.01}
    ).model
    assert isinstance(model, KannalaBrandtModel)
    np.testing.assert_array_equal(model.distortion, [0.0, 0.01, 0.0, 0.0])
    # An existing model, checked and used as it is.
    model = KannalaBrandtModel([300.0, 300.0, 319.5, 239.5, 0.01, 0, 0, 0])
    pose = Pose.from_rvec_tvec([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    camera = create_camera(model, image_size=SIZE, cam_from_world=pose)
    assert camera.model is model and camera.cam_from_world is pose


def test_create_camera_batched_values():
    camera = create_camera(
        fx=np.array([400.0, 500.0, 600.0]), image_size=SIZE, distortion=[0.1, 0, 0, 0]
    )
    assert camera.shape == (3,) and camera.model.params.shape == (3, 8)
    np.testing.assert_array_equal(camera.model.fx, [400.0, 500.0, 600.0])
    np.testing.assert_array_equal(camera.model.cx, [319.5] * 3)
    with pytest.raises(ValueError, match=r"fx must be > 0; got 0 at index \(1,\)"):
        create_camera(fx=np.array([400.0, 0.0, 600.0]), image_size=SIZE)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"fx": 0.0}, ValueError, "fx must be > 0; got 0"),
        ({"fx": -500.0}, ValueError, "fx must be > 0; got -500"),
        ({"fx": 500.0, "fy": -1.0}, ValueError, "fy must be > 0; got -1"),
        ({"fx": float("nan")}, ValueError, "fx must be finite; got 1 NaN or infinite values"),
        ({"fx": 500.0, "cy": float("inf")}, ValueError, "cy must be finite"),
        ({"fx": 500.0, "skew": float("nan")}, ValueError, "skew must be finite"),
        (
            {"fx": 500.0, "distortion": [0.1, 0.0, float("nan"), 0.0]},
            ValueError,
            "distortion must be finite",
        ),
        (
            {"fx": 500.0, "distortion": [0.1, 0.0, 0.0]},
            ValueError,
            "distortion must have 0, 4, 5, 8, 12 or 14 coefficients for the 'pinhole' model; got 3",
        ),
        ({"fx": 500.0, "distortion": 0.1}, ValueError, "distortion must have shape \\(..., D\\)"),
        (
            {"fx": 500.0, "distortion": {"k7": 0.1}},
            ValueError,
            "distortion must name coefficients of the 'pinhole' model .*got 'k7'",
        ),
        (
            {"model": "kannala_brandt", "fx": 300.0, "distortion": [0.1, 0.0, 0.0, 0.0, 0.0]},
            ValueError,
            "distortion must have 4 coefficients for the 'kannala_brandt' model; got 5",
        ),
        (
            {"model": "fisheye", "fx": 300.0},
            ValueError,
            "model must be one of 'kannala_brandt', 'pinhole'; got 'fisheye'",
        ),
        (
            {"model": 3, "fx": 300.0},
            TypeError,
            "model must be a model name or a CameraModel; got int",
        ),
        ({"fx": 500.0, "image_size": (640.5, 480)}, TypeError, "image_size must be .*two integers"),
        (
            {"fx": 500.0, "image_size": (640, -480)},
            ValueError,
            "image_size must be positive; got height -480",
        ),
        (
            {"fx": 500.0, "image_size": (0, 480)},
            ValueError,
            "image_size must be positive; got width 0",
        ),
        ({}, ValueError, "fx must be given"),
        ({"fx": 500.0, "image_size": None}, ValueError, "cx must be given when image_size is None"),
        (
            {"fx": 500.0, "image_size": None, "cx": 1.0},
            ValueError,
            "cy must be given when image_size is None",
        ),
        (
            {"fx": 500.0, "cx": 700.0},
            ValueError,
            r"cx must lie in the image, \[-0.5, 639.5\] for width 640; got 700",
        ),
        ({"fx": 500.0, "cy": -1.0}, ValueError, r"cy must lie in the image, \[-0.5, 479.5\]"),
        ({"fx": 500.0, "cam_from_world": np.eye(4)}, TypeError, "cam_from_world must be a Pose"),
        (
            {"model": PinholeModel([500.0, 500.0, 319.5, 239.5]), "fx": 500.0},
            ValueError,
            "fx cannot be given with a CameraModel instance",
        ),
        (
            {"model": PinholeModel([500.0, 0.0, 319.5, 239.5])},
            ValueError,
            "fy must be > 0; got 0",
        ),
    ],
)
def test_create_camera_rejects(kwargs, error, match):
    kwargs = {"image_size": SIZE, **kwargs}
    with pytest.raises(error, match=match):
        create_camera(**kwargs)


def test_repr_is_readable():
    camera = create_camera(fx=500.0, image_size=SIZE, distortion={"k1": -0.1})
    assert repr(camera) == (
        "Camera(PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5, k1=-0.1, k2=0, p1=0, p2=0), "
        "image_size=(640, 480), cam_from_world=identity)"
    )
    posed_camera = Camera(camera.model, Pose.from_rvec_tvec([0, 0, 0.5], [1, 2, 3]), None)
    text = repr(posed_camera)
    assert "image_size=None" in text and "rotvec=[0, 0, 0.5], translation=[1, 2, 3]" in text
    batched = Camera(PinholeModel(np.tile(camera.model.params, (2, 1))), image_size=SIZE)
    text = repr(batched)
    assert text.startswith("Camera(shape=(2,), PinholeModel(shape=(2,)")
    assert text.endswith("image_size=(640, 480), cam_from_world=identity)")
    batched = Camera(camera.model, Pose.identity((3,)), SIZE)
    assert "cam_from_world=Pose(an unnamed pose, shape=(3,)" in repr(batched)


# Projection and backprojection ----------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_project_is_model_after_pose(rng, name):
    camera = posed(SAMPLES[name](rng), rng)
    points_world = points_in_view(rng, camera)
    pixels, valid = camera.project(points_world)
    expected, expected_valid = camera.model.project(camera.cam_from_world.apply(points_world))
    np.testing.assert_allclose(pixels, expected, rtol=0, atol=1e-12)
    assert valid.all() and expected_valid.all()


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_backproject_rays_pass_through_the_points(rng, name):
    camera = posed(SAMPLES[name](rng), rng)
    pixels = image_grid(SIZE, 40.0)
    origins, directions, valid = camera.backproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(np.linalg.norm(directions, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(origins, np.broadcast_to(camera.center_world, origins.shape), atol=0)
    np.testing.assert_allclose(camera.center_world, camera.world_from_cam.translation, atol=1e-12)
    for depth in (0.5, 7.0):
        again, ok = camera.project(origins + depth * directions)
        assert ok.all()
        np.testing.assert_allclose(again, pixels, rtol=0, atol=1e-8)


def test_points_behind_a_pinhole_camera_are_masked():
    camera = create_camera(
        fx=500.0, image_size=SIZE, cam_from_world=Pose(np.eye(3), [0.0, 0.0, 1.0])
    )
    points_world = np.array([[0.1, 0.1, 1.0], [0.1, 0.1, -1.0], [0.0, 0.0, -1.0], [0.3, 0.2, -3.0]])
    pixels, valid = camera.project(points_world)
    # z_cam = z_world + 1: 2, 0, 0 and -2; only the first is in front.
    np.testing.assert_array_equal(valid, [True, False, False, False])
    assert np.isfinite(pixels).all()


def test_pixels_outside_the_image_are_fine():
    camera = create_camera(fx=500.0, image_size=SIZE)
    pixels, valid = camera.project(np.array([[-2.0, 0.0, 1.0], [3.0, 4.0, 1.0]]))
    assert valid.all()
    np.testing.assert_allclose(pixels, [[-680.5, 239.5], [1819.5, 2239.5]])
    assert not camera.in_image(pixels).any()
    origins, directions, valid = camera.backproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(directions / directions[:, 2:], [[-2.0, 0.0, 1.0], [3.0, 4.0, 1.0]])


def test_pixels_past_the_fold_are_masked():
    model, size = folding_lens()
    camera = Camera(model, image_size=size)
    pixels = np.array([[639.5, 359.5], [639.5 + 300, 359.5], [1279.0, 719.0]])
    _, _, valid = camera.backproject(pixels)
    np.testing.assert_array_equal(valid, [True, True, False])
    _, valid = undistort_pixels(pixels, camera)
    np.testing.assert_array_equal(valid, [True, True, False])


def test_fisheye_backprojects_past_90_degrees():
    camera = create_camera("kannala_brandt", fx=200.0, image_size=SIZE)  # equidistant
    theta = np.radians([0.0, 45.0, 100.0])
    pixels = np.stack([319.5 + 200.0 * theta, np.full(3, 239.5)], axis=-1)
    _, directions, valid = camera.backproject(pixels)
    assert valid.all()
    np.testing.assert_allclose(np.arccos(directions[:, 2]), theta, atol=1e-12)
    normalized, valid = undistort_pixels(pixels, camera)
    np.testing.assert_array_equal(valid, [True, True, False])  # 100 degrees misses z = 1
    np.testing.assert_allclose(normalized[:2, 0], np.tan(theta[:2]), atol=1e-12)


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_undistort_pixels_lands_on_the_normalized_plane(rng, name):
    model = SAMPLES[name](rng)
    camera = posed(model, rng)
    pixels = image_grid(SIZE, 40.0)
    normalized, valid = undistort_pixels(pixels, camera)
    assert valid.all()
    _, directions, _ = camera.backproject(pixels)
    rays_cam = camera.cam_from_world.rotate(directions)
    np.testing.assert_allclose(normalized, rays_cam[:, :2] / rays_cam[:, 2:], rtol=0, atol=1e-10)
    again, _ = model.project(np.concatenate([normalized, np.ones((len(pixels), 1))], axis=-1))
    np.testing.assert_allclose(again, pixels, rtol=0, atol=1e-8)
    # The model alone does the same (the pose plays no part).
    same, _ = undistort_pixels(pixels, model)
    np.testing.assert_array_equal(same, normalized)


@pytest.mark.parametrize(
    ("method", "args", "match"),
    [
        (
            "project",
            (np.zeros((5, 2)),),
            r"points_world must have shape \(\.\.\., N, 3\); got \(5, 2\)",
        ),
        ("project", (np.zeros((0, 3)),), "points_world must have N >= 1; got N=0"),
        ("project", (np.array([[0.0, np.nan, 1.0]]),), "points_world must be finite"),
        (
            "project",
            (np.ones((3, 5, 3)),),
            r"points_world has batch shape \(3,\) but the camera has shape \(2,\)",
        ),
        (
            "backproject",
            (np.zeros((5, 3)),),
            r"pixels must have shape \(\.\.\., N, 2\); got \(5, 3\)",
        ),
        ("backproject", (np.zeros((0, 2)),), "pixels must have N >= 1"),
        ("backproject", (np.array([[np.inf, 1.0]]),), "pixels must be finite"),
        ("in_image", (np.zeros((4, 3)),), "pixels must have shape"),
        ("in_image", (np.array([[np.nan, 1.0]]),), "pixels must be finite"),
    ],
)
def test_maps_reject_bad_input(method, args, match):
    camera = create_camera(fx=np.array([500.0, 600.0]), image_size=SIZE)
    with pytest.raises(ValueError, match=match):
        getattr(camera, method)(*args)


def test_undistort_pixels_rejects_bad_input():
    camera = create_camera(fx=500.0, image_size=SIZE)
    with pytest.raises(ValueError, match="pixels must have shape"):
        undistort_pixels(np.zeros(2), camera)
    with pytest.raises(ValueError, match="pixels must be finite"):
        undistort_pixels(np.array([[np.nan, 0.0]]), camera)
    with pytest.raises(TypeError, match="camera must be a Camera or a CameraModel; got ndarray"):
        undistort_pixels(np.zeros((1, 2)), np.eye(3))


def test_check_finite_false_skips_the_check():
    camera = create_camera(fx=500.0, image_size=SIZE)
    pixels, _ = camera.project(np.array([[np.nan, 0.0, 1.0], [0.0, 0.0, 1.0]]), check_finite=False)
    np.testing.assert_array_equal(pixels[1], [319.5, 239.5])


def test_in_image_uses_the_pixel_centre_convention():
    camera = create_camera(fx=500.0, image_size=(4, 3))
    pixels = np.array(
        [[-0.5, -0.5], [3.4999, 2.4999], [3.5, 0.0], [0.0, 2.5], [-0.5001, 0.0], [1.0, -0.51]]
    )
    np.testing.assert_array_equal(camera.in_image(pixels), [True, True, False, False, False, False])
    # Rounding a position inside gives the index of a pixel of the image.
    inside = np.random.default_rng(0).uniform(-0.5, 3.5, (100, 2)) * [1.0, 2.5 / 3.5]
    mask = camera.in_image(inside)
    index = np.floor(inside[mask] + 0.5).astype(int)
    assert ((index >= 0) & (index < [4, 3])).all()
    with pytest.raises(ValueError, match="image_size must be known for in_image; got None"):
        Camera(camera.model).in_image(pixels)


# Hypothesis: the round trip on random poses -------------------------------------------


@settings(max_examples=25)
@given(cam_from_world=poses(max_translation=5.0), seed=st.integers(0, 2**32 - 1))
def test_backproject_project_round_trip(cam_from_world, seed):
    rng = np.random.default_rng(seed)
    model, size = random_pinhole_model(rng, 5, SIZE)
    camera = Camera(model, cam_from_world, size)
    pixels = rng.uniform(-0.5, [size[0] - 0.5, size[1] - 0.5], (20, 2))
    origins, directions, valid = camera.backproject(pixels)
    assert valid.all()
    again, ok = camera.project(origins + rng.uniform(0.1, 50.0, (20, 1)) * directions)
    assert ok.all()
    np.testing.assert_allclose(again, pixels, rtol=0, atol=1e-7)


# Batches ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_batched_camera_matches_a_loop(rng, name):
    models = [SAMPLES[name](rng) for _ in range(3)]
    params = np.stack([m.params for m in models])
    model = models[0].with_params(params)
    cam_from_world = Pose.stack(
        [look_at(rng.normal(0, 2, 3) + [0, 0, -6], [0, 0, 0]) for _ in range(3)]
    )
    camera = Camera(model, cam_from_world, SIZE)
    assert camera.shape == (3,) and len(camera) == 3
    points_world = rng.normal(0, 1, (3, 40, 3))
    shared_points = rng.normal(0, 1, (40, 3))
    pixels_in = rng.uniform(0, 400, (3, 30, 2))
    pixels, valid = camera.project(points_world)
    shared, shared_valid = camera.project(shared_points)
    origins, directions, ray_valid = camera.backproject(pixels_in)
    normalized, norm_valid = undistort_pixels(pixels_in, camera)
    assert (
        pixels.shape == (3, 40, 2) and shared.shape == (3, 40, 2) and directions.shape == (3, 30, 3)
    )
    for i in range(3):
        element = camera[i]
        assert element.shape == () and element.image_size == SIZE
        np.testing.assert_array_equal(element.model.params, models[i].params)
        p, v = element.project(points_world[i])
        np.testing.assert_allclose(pixels[i], p, atol=1e-12)
        np.testing.assert_array_equal(valid[i], v)
        p, v = element.project(shared_points)
        np.testing.assert_allclose(shared[i], p, atol=1e-12)
        np.testing.assert_array_equal(shared_valid[i], v)
        o, d, v = element.backproject(pixels_in[i])
        np.testing.assert_allclose(origins[i], o, atol=1e-12)
        np.testing.assert_allclose(directions[i], d, atol=1e-12)
        np.testing.assert_array_equal(ray_valid[i], v)
        n, v = undistort_pixels(pixels_in[i], element)
        np.testing.assert_allclose(normalized[i], n, atol=1e-12)
        np.testing.assert_array_equal(norm_valid[i], v)
    np.testing.assert_allclose(camera.center_world[1], camera[1].center_world, atol=1e-12)
    assert camera[1:].shape == (2,)


def test_batched_camera_broadcasts_model_and_pose(rng):
    model = PinholeModel([500.0, 500.0, 319.5, 239.5])
    cam_from_world = random_pose(rng, (4,), translation_scale=0.1)
    camera = Camera(model, cam_from_world, SIZE)  # one model, four poses
    assert camera.shape == (4,)
    points_world = rng.normal(0, 0.2, (10, 3)) + [0, 0, 5]
    pixels, _ = camera.project(points_world)
    for i in range(4):
        np.testing.assert_allclose(camera[i].project(points_world)[0], pixels[i], atol=1e-12)
        np.testing.assert_array_equal(camera[i].model.params, model.params)
    with pytest.raises(IndexError, match="unbatched Camera"):
        Camera(model)[0]
    with pytest.raises(TypeError, match="len\\(\\) of an unbatched Camera"):
        len(Camera(model))


# Scaled and cropped cameras --------------------------------------------------------------


def coordinate_image(size):
    """A float64 image whose two channels hold each pixel's own (u, v)."""
    u, v = np.meshgrid(np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64))
    return np.stack([u, v], axis=-1)


@pytest.mark.parametrize("factor", [0.5, 2.0, 0.75, (0.5, 0.25), (1.6, 1.25)])
def test_scaled_camera_matches_a_resized_image(rng, factor):
    """cv2.resize (pixel-centre mapping) tells where each new pixel samples the old image."""
    cv2 = pytest.importorskip("cv2")
    camera = posed(_pinhole(rng), rng)
    small = camera.scaled(factor)
    sx, sy = (factor, factor) if np.isscalar(factor) else factor
    assert small.image_size == (round(SIZE[0] * sx), round(SIZE[1] * sy))
    resized = cv2.resize(coordinate_image(SIZE), small.image_size, interpolation=cv2.INTER_LINEAR)
    # Inside, away from the border clamping: the value is the old position the new pixel sees.
    new_pixels = image_grid(small.image_size, 7.0)
    interior = (new_pixels >= 3).all(-1) & (new_pixels < np.array(small.image_size) - 3).all(-1)
    new_pixels = new_pixels[interior]
    source = resized[new_pixels[:, 1].astype(int), new_pixels[:, 0].astype(int)]
    origins, directions, valid = small.backproject(new_pixels)
    assert valid.all()
    seen, ok = camera.project(origins + 3.0 * directions)
    assert ok.all()
    np.testing.assert_allclose(seen, source, rtol=0, atol=1e-3)  # cv2's float32 positions
    # The rule without the pixel-centre shift, cx' = s cx, is visibly off: the test can tell.
    names = camera.model.param_names
    naive = small.model.params.copy()
    naive[names.index("cx")] = camera.model.cx * sx
    naive[names.index("cy")] = camera.model.cy * sy
    naive_camera = Camera(small.model.with_params(naive), small.cam_from_world, small.image_size)
    origins, directions, _ = naive_camera.backproject(new_pixels)
    wrong, _ = camera.project(origins + 3.0 * directions)
    assert np.abs(wrong - source).max() > 0.1


@pytest.mark.parametrize("name", sorted(SAMPLES))
@pytest.mark.parametrize("factor", [0.5, (3.0, 1.5), 0.3])
def test_scaled_pixel_centres_map_to_the_same_rays(rng, name, factor):
    """For every model: only fx, fy, cx, cy (and skew) change; the distortion stays."""
    camera = posed(SAMPLES[name](rng), rng)
    scaled = camera.scaled(factor)
    sx = scaled.image_size[0] / SIZE[0]
    sy = scaled.image_size[1] / SIZE[1]
    new_pixels = image_grid(scaled.image_size, 11.0)
    old_pixels = (new_pixels + 0.5) / [sx, sy] - 0.5
    _, d_new, v_new = scaled.backproject(new_pixels)
    _, d_old, v_old = camera.backproject(old_pixels)
    assert v_new.all() and v_old.all()
    np.testing.assert_allclose(d_new, d_old, rtol=0, atol=1e-12)
    names = camera.model.param_names
    for i, param in enumerate(names):
        if param not in ("fx", "fy", "cx", "cy", "skew"):
            assert scaled.model.params[i] == camera.model.params[i], param
    assert scaled.cam_from_world is camera.cam_from_world


def test_scaled_sizes_round_half_up_and_the_factors_follow_the_size():
    camera = create_camera(fx=500.0, image_size=(641, 481))
    half = camera.scaled(0.5)
    assert half.image_size == (321, 241)  # 320.5 and 240.5 round up
    np.testing.assert_allclose(half.model.fx, 500.0 * 321 / 641)
    np.testing.assert_allclose(half.model.cx, (320.0 + 0.5) * 321 / 641 - 0.5)
    assert half.model.param("cx") == camera.resized((321, 241)).model.param("cx")
    # Without an image size the factor is used as given.
    free = Camera(camera.model).scaled(0.5)
    assert free.image_size is None
    np.testing.assert_allclose(free.model.params, [250.0, 250.0, 159.75, 119.75])
    with pytest.raises(ValueError, match="factor must be > 0; got -2"):
        camera.scaled(-2.0)
    with pytest.raises(TypeError, match=r"factor must be a number or \(sx, sy\)"):
        camera.scaled((1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="factor must leave at least one pixel"):
        camera.scaled(1e-4)
    with pytest.raises(ValueError, match="image_size must be known to resize"):
        Camera(camera.model).resized((10, 10))


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_cropped_camera_matches_a_cropped_image(rng, name):
    camera = posed(SAMPLES[name](rng), rng)
    x0, y0, width, height = 100, 37, 300, 200
    crop = camera.cropped(x0, y0, width, height)
    assert crop.image_size == (width, height)
    window = coordinate_image(SIZE)[y0 : y0 + height, x0 : x0 + width]
    pixels = image_grid(crop.image_size, 13.0)
    source = window[pixels[:, 1].astype(int), pixels[:, 0].astype(int)]
    _, d_crop, v_crop = crop.backproject(pixels)
    _, d_full, v_full = camera.backproject(source)
    assert v_crop.all() and v_full.all()
    np.testing.assert_allclose(d_crop, d_full, rtol=0, atol=1e-13)
    # Padding (a window reaching past the image) follows the same rule.
    padded = camera.cropped(-10, -20, 700, 520)
    np.testing.assert_allclose(padded.model.cx, camera.model.cx + 10)
    with pytest.raises(TypeError, match="x0 must be an integer pixel offset; got 1.5"):
        camera.cropped(1.5, 0, 10, 10)
    with pytest.raises(ValueError, match=r"\(width, height\) must be positive; got width 0"):
        camera.cropped(0, 0, 0, 10)


# From a field of view, from millimetres ---------------------------------------------


@pytest.mark.parametrize("model", ["pinhole", "kannala_brandt"])
@pytest.mark.parametrize("axis", ["horizontal", "vertical", "diagonal"])
def test_from_fov_puts_the_half_angle_on_the_image_border(model, axis):
    size = (800, 450)
    fov = math.radians(150.0 if model == "kannala_brandt" else 70.0)
    camera = Camera.from_fov(fov, size, axis=axis, model=model)
    same = Camera.from_fov(fov_deg=math.degrees(fov), image_size=size, axis=axis, model=model)
    np.testing.assert_allclose(same.model.params, camera.model.params, rtol=1e-15)
    w, h = size
    # The border pixel of the axis: half the image (to the pixel's outer edge) from the centre.
    half_extent = (
        np.array({"horizontal": (w, 0.0), "vertical": (0.0, h), "diagonal": (w, h)}[axis]) / 2
    )
    direction = half_extent / np.linalg.norm(half_extent)
    point = np.array([[*(math.sin(fov / 2) * direction), math.cos(fov / 2)]])
    pixels, valid = camera.project(point)
    assert valid.all()
    expected = np.array([(w - 1) / 2, (h - 1) / 2]) + half_extent
    np.testing.assert_allclose(pixels[0], expected, rtol=0, atol=1e-9)
    assert camera.model.fx == camera.model.fy


def test_from_fov_rejects():
    with pytest.raises(TypeError, match="exactly one of fov_rad and fov_deg"):
        Camera.from_fov(1.0, SIZE, fov_deg=60.0)
    with pytest.raises(TypeError, match="exactly one of fov_rad and fov_deg"):
        Camera.from_fov(image_size=SIZE)
    with pytest.raises(
        ValueError, match="fov_deg must be < 180 degrees for a pinhole camera; got 180"
    ):
        Camera.from_fov(fov_deg=180.0, image_size=SIZE)
    with pytest.raises(ValueError, match="fov_rad must be > 0"):
        Camera.from_fov(0.0, SIZE)
    with pytest.raises(ValueError, match="axis must be one of"):
        Camera.from_fov(1.0, SIZE, axis="width")
    with pytest.raises(TypeError, match="image_size must be"):
        Camera.from_fov(1.0)


def test_from_focal_length_mm():
    camera = Camera.from_focal_length_mm(50.0, (36.0, 24.0), image_size=(6000, 4000))
    np.testing.assert_allclose(
        camera.model.params, [50 * 6000 / 36, 50 * 4000 / 24, 2999.5, 1999.5]
    )
    square = Camera.from_focal_length_mm(4.0, 6.4, image_size=SIZE)
    np.testing.assert_allclose(square.model.params, [400.0, 400.0, 319.5, 239.5])
    with pytest.raises(ValueError, match="focal_mm must be > 0; got 0"):
        Camera.from_focal_length_mm(0.0, 6.4, image_size=SIZE)
    with pytest.raises(ValueError, match="sensor_size_mm\\[1\\] must be > 0; got -4.8"):
        Camera.from_focal_length_mm(4.0, (6.4, -4.8), image_size=SIZE)
    with pytest.raises(ValueError, match="sensor_size_mm must be a width or"):
        Camera.from_focal_length_mm(4.0, (6.4, 4.8, 1.0), image_size=SIZE)


# OpenCV interop (the agreement with cv2 lives in tests/reference/test_opencv_camera.py) ------


K = np.array([[800.0, 0.0, 639.5], [0.0, 810.0, 359.5], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("count", [0, 4, 5, 8, 12, 14])
@pytest.mark.parametrize("layout", ["flat", "row", "column"])
def test_from_opencv_to_opencv_round_trip(rng, count, layout):
    dist = rng.uniform(-0.01, 0.01, count)
    given = {"flat": dist, "row": dist[None, :], "column": dist[:, None]}[layout]
    axis = rng.normal(0, 1, (3, 1))
    rvec = axis / np.linalg.norm(axis) * rng.uniform(0, 3.0)  # an angle below pi comes back
    tvec = rng.normal(0, 1, (3, 1))
    camera = Camera.from_opencv(K, given, rvec, tvec, (1280, 720))
    assert isinstance(camera.model, PinholeModel) and camera.model.num_distortion == count
    result = camera.to_opencv()
    K2, dist2, rvec2, tvec2, size = result
    assert K2.dtype == dist2.dtype == rvec2.dtype == tvec2.dtype == np.float64
    np.testing.assert_array_equal(K2, K)
    np.testing.assert_array_equal(dist2, dist)
    np.testing.assert_array_equal(tvec2, tvec[:, 0])
    np.testing.assert_allclose(rvec2, rvec[:, 0], rtol=0, atol=1e-14)  # through a rotation matrix
    assert size == (1280, 720) and result.image_size == size and result.alpha == 0.0


def test_from_opencv_fisheye_and_defaults():
    dist = np.array([0.01, -0.002, 0.0005, -0.0001])
    K_skew = K.copy()
    K_skew[0, 1] = 0.8
    camera = Camera.from_opencv(K_skew, dist.reshape(1, 4), fisheye=True, image_size=(1280, 720))
    assert isinstance(camera.model, KannalaBrandtModel) and camera.model.has_skew
    result = camera.to_opencv()
    np.testing.assert_array_equal(result.K, K_skew)
    np.testing.assert_array_equal(result.dist, dist)
    assert result.alpha == 0.8 / 800.0
    np.testing.assert_array_equal(result.rvec, np.zeros(3))
    np.testing.assert_array_equal(result.tvec, np.zeros(3))
    plain = Camera.from_opencv(K)  # no distortion, no pose, no size
    assert plain.model.num_distortion == 0 and plain.image_size is None
    only_t = Camera.from_opencv(K, None, tvec=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(only_t.cam_from_world.translation, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(only_t.cam_from_world.rotation, np.eye(3))


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "match"),
    [
        ((np.eye(4),), {}, ValueError, r"K must have shape \(3, 3\); got \(4, 4\)"),
        ((K * [[1], [1], [2]],), {}, ValueError, "K must have the form"),
        (
            (K + [[0, 1.0, 0], [0, 0, 0], [0, 0, 0]],),
            {},
            ValueError,
            "K\\[0, 1\\] must be 0 for OpenCV's pinhole model",
        ),
        (
            (K, np.zeros(6)),
            {},
            ValueError,
            "distortion must have 0, 4, 5, 8, 12 or 14 coefficients",
        ),
        (
            (K, np.zeros((2, 4))),
            {},
            ValueError,
            r"dist must have shape \(N,\), \(1, N\) or \(N, 1\); got \(2, 4\)",
        ),
        (
            (K, np.zeros(5)),
            {"fisheye": True},
            ValueError,
            "dist must have 4 coefficients .* fisheye model; got 5",
        ),
        ((K, None, np.zeros(4)), {}, ValueError, "rvec must have 3 values; got 4"),
        ((K, None, None, [0, np.nan, 0]), {}, ValueError, "tvec must be finite"),
        (
            (K * [[-1], [1], [1]] + [[0, 0, 1279.0], [0, 0, 0], [0, 0, 0]],),
            {},
            ValueError,
            "fx must be > 0",
        ),
        ((K, None, None, None, (320, 240)), {}, ValueError, "cx must lie in the image"),
        ((K,), {"fisheye": 1}, TypeError, "fisheye must be a bool"),
    ],
)
def test_from_opencv_rejects(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        Camera.from_opencv(*args, **kwargs)


def test_to_opencv_rejects():
    batched = create_camera(fx=np.array([500.0, 600.0]), image_size=SIZE)
    with pytest.raises(ValueError, match=r"to_opencv needs an unbatched camera; got shape \(2,\)"):
        batched.to_opencv()
    skewed = create_camera(fx=500.0, image_size=SIZE, skew=1.5)
    with pytest.raises(ValueError, match="skew must be 0 for OpenCV's pinhole model"):
        skewed.to_opencv()
    # A skew parameter that is zero is fine.
    assert create_camera(fx=500.0, image_size=SIZE, skew=0.0).to_opencv().K[0, 1] == 0.0

    class Other(CameraModel):
        name = ""

    with pytest.raises(ValueError, match="to_opencv needs a 'pinhole' or 'kannala_brandt' model"):
        Camera(Other(np.zeros(4), ("fx", "fy", "cx", "cy"))).to_opencv()


# Backends: one implementation for NumPy and torch ---------------------------------------


@pytest.mark.parametrize("name", sorted(SAMPLES))
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_backend_parity(rng, backend, name, dtype):
    model = SAMPLES[name](rng)
    reference = posed(model, rng)
    params = backend.asarray(model.params, dtype)
    pose = reference.cam_from_world
    cam_from_world = Pose(
        backend.asarray(pose.rotation, dtype),
        backend.asarray(pose.translation, dtype),
        assume_valid=True,
    )
    camera = Camera(model.with_params(params), cam_from_world, SIZE)
    points_world = points_in_view(rng, reference, 20)
    pixels_in = image_grid(SIZE, 80.0)
    tol = {"float64": 1e-9, "float32": 2e-3}[dtype]  # pixels ~1e3: float32 rounding ~1e-4

    pixels, valid = camera.project(backend.asarray(points_world, dtype))
    expected, expected_valid = reference.project(points_world)
    assert pixels.dtype == params.dtype
    np.testing.assert_allclose(backend.to_numpy(pixels), expected, rtol=0, atol=tol)
    np.testing.assert_array_equal(backend.to_numpy(valid), expected_valid)

    origins, directions, valid = camera.backproject(backend.asarray(pixels_in, dtype))
    e_origins, e_directions, e_valid = reference.backproject(pixels_in)
    assert directions.dtype == params.dtype and origins.dtype == params.dtype
    ray_tol = {"float64": 1e-12, "float32": 1e-4}[dtype]
    np.testing.assert_allclose(backend.to_numpy(directions), e_directions, rtol=0, atol=ray_tol)
    np.testing.assert_allclose(backend.to_numpy(origins), e_origins, rtol=0, atol=ray_tol * 10)
    np.testing.assert_array_equal(backend.to_numpy(valid), e_valid)

    normalized, valid = undistort_pixels(backend.asarray(pixels_in, dtype), camera)
    e_normalized, e_valid = undistort_pixels(pixels_in, reference)
    assert normalized.dtype == params.dtype
    np.testing.assert_allclose(
        backend.to_numpy(normalized), e_normalized, rtol=ray_tol * 10, atol=ray_tol
    )
    np.testing.assert_array_equal(backend.to_numpy(valid), e_valid)

    inside = camera.in_image(backend.asarray(pixels_in - 20.0, dtype))
    np.testing.assert_array_equal(backend.to_numpy(inside), reference.in_image(pixels_in - 20.0))
    center = camera.center_world
    np.testing.assert_allclose(backend.to_numpy(center), reference.center_world, atol=ray_tol * 100)
    scaled = camera.scaled(0.5).cropped(3, 4, 100, 100)
    e_scaled = reference.scaled(0.5).cropped(3, 4, 100, 100)
    assert scaled.model.params.dtype == params.dtype
    np.testing.assert_allclose(
        backend.to_numpy(scaled.model.params), e_scaled.model.params, rtol=1e-6
    )


def torch_pose(torch, pose):
    return Pose(torch.tensor(pose.rotation), torch.tensor(pose.translation), assume_valid=True)


@pytest.mark.torch
def test_numpy_camera_projects_torch_points():
    torch = pytest.importorskip("torch")
    camera = create_camera(fx=500.0, image_size=SIZE, cam_from_world=Pose.exp([0.1] * 6))
    points = torch.tensor([[0.1, 0.2, 3.0]], dtype=torch.float64)
    pixels, _ = camera.project(points)
    assert isinstance(pixels, torch.Tensor)
    np.testing.assert_allclose(pixels.numpy(), camera.project(points.numpy())[0], atol=1e-12)


@pytest.mark.torch
def test_create_camera_keeps_torch_and_its_gradients():
    torch = pytest.importorskip("torch")
    fx = torch.tensor(500.0, dtype=torch.float64, requires_grad=True)
    k1 = torch.tensor(-0.1, dtype=torch.float64, requires_grad=True)
    camera = create_camera(fx=fx, image_size=SIZE, distortion={"k1": k1})
    assert (
        isinstance(camera.model.params, torch.Tensor)
        and camera.cam_from_world.dtype == torch.float64
    )
    pixels, _ = camera.scaled(0.5).project(torch.tensor([[0.2, 0.1, 1.0]], dtype=torch.float64))
    pixels[0, 0].backward()
    s = 0.2 * (1 - 0.1 * 0.05)  # d u' / d fx = 0.5 * x_d
    assert math.isclose(float(fx.grad), 0.5 * s, rel_tol=1e-12)
    assert math.isclose(float(k1.grad), 0.5 * 500.0 * 0.2 * 0.05, rel_tol=1e-12)


@pytest.mark.torch
@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_project_gradcheck(rng, name):
    torch = pytest.importorskip("torch")
    model = SAMPLES[name](rng)
    reference = posed(model, rng)
    points = torch.tensor(
        points_in_view(rng, reference, 6), dtype=torch.float64, requires_grad=True
    )
    params = torch.tensor(np.asarray(model.params), dtype=torch.float64, requires_grad=True)
    twist = torch.tensor(rng.normal(0, 0.01, 6), dtype=torch.float64, requires_grad=True)
    cam_from_world = torch_pose(torch, reference.cam_from_world)

    def project(points, params, twist):
        pose = Pose.exp(twist) @ cam_from_world
        return Camera(model.with_params(params), pose, SIZE).project(points)[0]

    assert torch.autograd.gradcheck(
        project, (points, params, twist), eps=1e-6, atol=1e-5, rtol=1e-6
    )


@pytest.mark.torch
@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_backproject_gradcheck(rng, name):
    torch = pytest.importorskip("torch")
    model = SAMPLES[name](rng)
    reference = posed(model, rng)
    pixels = torch.tensor(rng.uniform(50, 400, (5, 2)), dtype=torch.float64, requires_grad=True)
    params = torch.tensor(np.asarray(model.params), dtype=torch.float64, requires_grad=True)
    twist = torch.tensor(rng.normal(0, 0.01, 6), dtype=torch.float64, requires_grad=True)
    cam_from_world = torch_pose(torch, reference.cam_from_world)

    def backproject(pixels, params, twist):
        pose = Pose.exp(twist) @ cam_from_world
        origins, directions, _ = Camera(model.with_params(params), pose, SIZE).backproject(pixels)
        return origins, directions

    assert torch.autograd.gradcheck(backproject, (pixels, params, twist), eps=1e-6, atol=1e-6)


def test_as_camera_list_accepts_sequences_and_batches_and_names_problems():
    from camgeo.camera import as_camera_list

    camera = create_camera(fx=500.0, image_size=(640, 480))
    assert len(as_camera_list("cameras", [camera, camera], num_images=2)) == 2
    batched = Camera(camera.model, Pose.from_rvec_tvec(np.zeros((3, 3)), np.eye(3)))
    listed = as_camera_list("cameras", batched)
    assert [c.shape for c in listed] == [(), (), ()]
    np.testing.assert_allclose(listed[2].cam_from_world.translation, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"num_images=3\); got 2"):
        as_camera_list("cameras", [camera, camera], num_images=3)
    with pytest.raises(TypeError, match=r"cameras\[1\] must be a Camera; got int"):
        as_camera_list("cameras", [camera, 3])
    with pytest.raises(ValueError, match=r"cameras\[0\] must be an unbatched camera"):
        as_camera_list("cameras", [batched])
    with pytest.raises(TypeError, match="must be a sequence of Camera; got str"):
        as_camera_list("cameras", "abc")


def test_identity_key_tells_equal_intrinsics():
    a = create_camera(fx=500.0, image_size=(640, 480)).model
    same = create_camera(fx=500.0, image_size=(640, 480)).model
    other = create_camera(fx=501.0, image_size=(640, 480)).model
    distorted = create_camera(fx=500.0, distortion=np.zeros(4), image_size=(640, 480)).model
    assert a.identity_key() == same.identity_key()
    assert hash(a.identity_key()) == hash(same.identity_key())
    assert a.identity_key() != other.identity_key()
    assert a.identity_key() != distorted.identity_key()  # same values, other structure


def test_validate_runs_create_camera_checks_on_a_direct_camera():
    """Issue 14: Camera(PinholeModel([-500, ...])) projected a mirrored image without complaint."""
    mirrored = Camera(PinholeModel([-500.0, 500.0, 319.5, 239.5]), image_size=(640, 480))
    assert mirrored.project(np.array([[0.1, 0.0, 1.0]]))[0][0, 0] < 319.5  # unchecked: mirrored
    with pytest.raises(ValueError, match="fx must be > 0; got -500"):
        mirrored.validate()
    with pytest.raises(ValueError, match="fx must be > 0"):
        create_camera(mirrored.model, image_size=(640, 480))
    crop = Camera(PinholeModel([500.0, 500.0, 900.0, 239.5]), image_size=(640, 480))
    with pytest.raises(ValueError, match="cx must lie in the image"):
        crop.validate()
    assert Camera(crop.model).validate().image_size is None  # no size: no principal-point check
    params = np.array([500.0, 500.0, 319.5, 239.5])
    mutated = Camera(PinholeModel(params))
    params[2] = np.inf
    with pytest.raises(ValueError, match="cx must be finite"):
        mutated.validate()
    broken = Pose._trusted(np.eye(3), np.array([0.0, np.nan, 0.0]), None)
    with pytest.raises(ValueError, match="cam_from_world.translation must be finite"):
        Camera(PinholeModel([500.0, 500.0, 319.5, 239.5]), broken).validate()
    good = create_camera(fx=500.0, image_size=(640, 480))
    assert good.validate() is good

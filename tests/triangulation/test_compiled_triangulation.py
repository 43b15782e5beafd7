"""The compiled triangulate_points (one camgeo._core call) against the generic path.

Cameras that camera/lens.h computes, with float64 NumPy parameters and poses, take
``triangulate_problem`` (cpp/triangulation/triangulate_problem.h); inside
``_compiled.references()`` the same call takes the Python steps (multi_view.py, refine.py).
Both must give the same points, statuses, errors, angles, masks, covariances and
iterations (to 1e-9 relative), and the same errors for bad input.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from camgeo import Camera, _compiled
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import Pose
from camgeo.observations import Observations
from camgeo.testing import make_scene
from camgeo.testing.cameras import example_pinhole_lens, random_fisheye_model, random_pinhole_model
from camgeo.triangulation import triangulate_points, triangulate_two_view
from camgeo.triangulation.multi_view import _compiled_triangulate

METHODS = ["linear", "midpoint", "optimal"]
KINDS = ["plain", "skew", "distorted", "tilted", "fisheye"]


def _model(kind, seed=0):
    if kind == "plain":
        return PinholeModel.from_K([[500.0, 0, 319.5], [0, 480.0, 239.5], [0, 0, 1]]), (640, 480)
    if kind == "skew":
        return example_pinhole_lens(0, skew=True)
    if kind == "distorted":
        return random_pinhole_model(seed, num_distortion=8)
    if kind == "tilted":
        return random_pinhole_model(seed, num_distortion=14, image_size=(640, 480))
    return random_fisheye_model(seed)


def _scene(seed, kind, *, num_points=40, num_cameras=2, noise_px=0.5):
    """make_scene's points seen through ``kind``'s model wherever it projects them."""
    scene = make_scene(seed, num_points=num_points, num_cameras=num_cameras)
    model = _model(kind, seed)[0]
    cameras = [Camera(model, pose) for pose in scene.cams_from_world[:num_cameras]]
    rng = np.random.default_rng(seed + 1)
    seen = [np.asarray(c.project(scene.points_world)[1]) for c in cameras]
    point_idx = np.concatenate([np.flatnonzero(mask) for mask in seen])
    image_idx = np.concatenate([np.full(mask.sum(), i) for i, mask in enumerate(seen)])
    uv = [
        np.asarray(c.project(scene.points_world)[0])[m] for c, m in zip(cameras, seen, strict=True)
    ]
    pixels = np.concatenate(uv) + noise_px * rng.standard_normal((len(point_idx), 2))
    obs = Observations(point_idx, image_idx, pixels, num_points=num_points, num_images=num_cameras)
    return cameras, obs


def _generic(fn, *args, **kwargs):
    with _compiled.references():
        return fn(*args, **kwargs)


def _close(a, b, rtol=1e-9, atol=1e-9):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol, equal_nan=True)


def _same(fast, slow):
    assert fast.status.dtype == slow.status.dtype and fast.status.tolist() == slow.status.tolist()
    assert fast.valid.tolist() == slow.valid.tolist()
    assert fast.in_front.tolist() == slow.in_front.tolist()
    assert fast.num_views.tolist() == slow.num_views.tolist()
    assert fast.num_views.dtype == slow.num_views.dtype
    _close(fast.points_world, slow.points_world)
    _close(fast.reprojection_error_px, slow.reprojection_error_px, atol=1e-7)
    _close(fast.max_reprojection_error_px, slow.max_reprojection_error_px, atol=1e-7)
    _close(fast.triangulation_angle_deg, slow.triangulation_angle_deg)
    assert (fast.covariance is None) == (slow.covariance is None)
    if fast.covariance is not None:
        scale = np.nanmax(np.abs(slow.covariance)) if np.isfinite(slow.covariance).any() else 1.0
        _close(fast.covariance, slow.covariance, rtol=1e-7, atol=1e-9 * scale)
    assert (fast.method, fast.refined) == (slow.method, slow.refined)
    assert fast.num_iterations == slow.num_iterations
    assert (fast.success, fast.reason) == (slow.success, slow.reason)


def _both(cameras, obs, **options):
    assert _compiled_triangulate(cameras, obs, "linear", False, 20, 0.0, None, None) is not None
    fast = triangulate_points(cameras, obs, **options)
    slow = _generic(triangulate_points, cameras, obs, **options)
    _same(fast, slow)
    return fast


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method", METHODS)
def test_compiled_path_matches_the_generic_path(kind, method):
    for seed in range(4):
        cameras, obs = _scene(seed, kind, num_cameras=2 + seed % 3)
        _both(cameras, obs, method=method)
        _both(cameras, obs, method=method, refine=True, covariance_sigma_px=0.5)


@pytest.mark.parametrize("kind", ["plain", "distorted", "fisheye"])
def test_compiled_path_matches_with_thresholds_and_few_iterations(kind):
    cameras, obs = _scene(7, kind, num_points=80, noise_px=1.5)
    plain = _both(cameras, obs)
    angle = float(np.nanmedian(plain.triangulation_angle_deg))
    error = float(np.nanmedian(plain.max_reprojection_error_px))
    result = _both(cameras, obs, min_angle_deg=angle, max_error_px=error)
    assert {"small angle", "large error"} <= set(result.reason_counts)
    for iterations in (1, 2, 50):
        _both(cameras, obs, refine=True, max_iterations=iterations)


def _two_cameras():
    """Two cameras of one lens-free pinhole, camera 2 one unit to the right."""
    model = PinholeModel.from_K([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    return [Camera(model), Camera(model, Pose(np.eye(3), [-1.0, 0.0, 0.0]))]


def _pixels_of(point, cameras):
    """The pixels of ``point`` by the bare perspective formula (behind a camera too)."""
    k = np.asarray(cameras[0].model.K)
    poses = [c.cam_from_world for c in cameras]
    local = [np.asarray(p.rotation) @ point + np.asarray(p.translation) for p in poses]
    return [(k @ (x / x[2]))[:2] for x in local]


@pytest.mark.parametrize("method", METHODS)
def test_degenerate_points_get_the_same_statuses(method):
    """Behind the cameras, seen once, never seen, parallel rays (at infinity), zero baseline."""
    cameras = _two_cameras()
    cameras.append(Camera(cameras[0].model, Pose(np.eye(3), [-1.0, 0.0, 0.0])))
    good = _pixels_of(np.array([0.2, -0.1, 5.0]), cameras[:2])
    behind = _pixels_of(np.array([0.3, 0.1, -4.0]), cameras[:2])
    same = [np.array([300.0, 200.0])] * 2
    obs = Observations(
        [0, 0, 1, 2, 2, 3, 3, 5, 5], [0, 1, 0, 0, 1, 1, 2, 0, 1],
        [good[0], good[1], good[0], same[0], same[1], good[1], good[1] + 3.0, *behind],
        num_points=6, num_images=3,
    )  # fmt: skip
    for refine in (False, True):
        result = _both(cameras, obs, method=method, refine=refine, covariance_sigma_px=1.0)
        assert result.reasons.tolist() == [
            "ok",
            "too few views",
            "degenerate",
            "degenerate",
            "too few views",
            "behind camera",
        ]


def test_tiny_and_empty_problems():
    cameras = _two_cameras()
    point = np.array([0.5, 0.2, 4.0])
    one = Observations([0, 0], [0, 1], _pixels_of(point, cameras))
    result = _both(cameras, one, refine=True, covariance_sigma_px=0.3)
    np.testing.assert_allclose(result.points_world, [point], atol=1e-9)
    _both(cameras, Observations([0], [1], [[10.0, 20.0]], num_images=2))
    empty = Observations(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)), num_images=2)
    result = _both(cameras, empty, refine=True, covariance_sigma_px=1.0)
    assert result.points_world.shape == (0, 3) and result.reason == "no points"


def test_pixels_the_lens_cannot_unproject_are_not_used():
    model = PinholeModel.from_intrinsics(500.0, 500.0, 319.5, 239.5, [0.5, 0.0, 0.0, 0.0, -2.0])
    folds = float(model.max_distorted_radius) * 500.0 * 1.5  # beyond the fold: no ray
    cameras = [Camera(model), Camera(model, Pose(np.eye(3), [-1.0, 0.0, 0.0]))]
    point = np.array([0.1, 0.05, 5.0])
    pixels = [np.asarray(c.project(point[None])[0][0]) for c in cameras]
    obs = Observations([0, 0, 1, 1], [0, 1, 0, 1], pixels + [pixels[0], [319.5 + folds, 239.5]])
    result = _both(cameras, obs, refine=True)
    assert result.reasons.tolist() == ["ok", "too few views"]


def test_the_generic_path_serves_what_the_compiled_one_does_not():
    cameras, obs = _scene(3, "plain", num_cameras=2)
    batched = Camera(cameras[0].model, Pose(np.stack([np.eye(3)] * 2), np.zeros((2, 3))))
    for other in (batched, (c for c in cameras), [cameras[0], "camera"], cameras[:1]):
        assert _compiled_triangulate(other, obs, "linear", False, 20, 0.0, None, None) is None
    with _compiled.references():
        assert _compiled_triangulate(cameras, obs, "linear", False, 20, 0.0, None, None) is None


def _raised(fn, *args, **kwargs):
    with pytest.raises((TypeError, ValueError)) as info:
        fn(*args, **kwargs)
    return type(info.value), str(info.value)


def test_bad_input_raises_the_same_errors():
    cameras, obs = _scene(14, "plain", num_points=10)
    bad_calls = [
        ((cameras, (obs.point_idx, obs.image_idx, obs.pixels)), {}),
        ((cameras[:1], obs), {}),
        (([cameras[0], "camera"], obs), {}),
        ((cameras, obs), {"method": "dlt"}),
        ((cameras, obs), {"refine": 1}),
        ((cameras, obs), {"max_iterations": 2.5}),
        ((cameras, obs), {"max_iterations": 0}),
        ((cameras, obs), {"min_angle_deg": 180.0}),
        ((cameras, obs), {"max_error_px": 0.0}),
        ((cameras, obs), {"covariance_sigma_px": -1.0}),
    ]
    for args, kwargs in bad_calls:
        fast = _raised(triangulate_points, *args, **kwargs)
        assert fast == _raised(_generic, triangulate_points, *args, **kwargs)
    # A camera whose values are not finite (made without checks) is refused by both paths.
    model = cameras[0].model
    nan_pose = Pose._trusted(np.eye(3), np.array([np.nan, 0.0, 0.0]), ("cam", "world"))
    broken = [cameras[0], Camera(model, nan_pose)]
    fast = _raised(triangulate_points, broken, obs)
    assert fast == _raised(_generic, triangulate_points, broken, obs)
    assert re.search("cameras\\[1\\]", fast[1])


@pytest.mark.parametrize("method", ["linear", "midpoint"])
def test_two_view_rays_match_the_assembled_kernels(method):
    rng = np.random.default_rng(5)
    pose = Pose.exp(rng.normal(0.0, 0.2, 6))
    points = rng.uniform(-1, 1, (50, 3)) + [0, 0, 4]
    points[:5, 2] *= -1  # behind camera 1
    rays1 = points + rng.normal(0, 1e-3, points.shape)
    rays2 = np.asarray(pose.apply(points))
    rays2[5:8] = rays1[5:8] @ np.asarray(pose.rotation).T  # parallel to ray 1
    fast = triangulate_two_view(rays1, rays2, pose, method=method)
    slow = _generic(triangulate_two_view, rays1, rays2, pose, method=method)
    assert fast[1].tolist() == slow[1].tolist()
    _close(fast[0], slow[0], rtol=1e-12, atol=1e-12)

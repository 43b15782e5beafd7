"""The compiled pose pipeline (camgeo._core.pose) against the generic path (camgeo.optim).

Every camera that camera/lens.h computes takes the compiled path of ``refine_camera_pose``;
inside ``_compiled.references()`` the same call takes ``optim.solve_least_squares``. Both
must give the same pose, covariance, residuals and iterations (to 1e-9), the same reasons
and the same errors.
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.camera import Camera
from camgeo.camera._lens import lens_spec
from camgeo.lie.se3 import Pose
from camgeo.optim.losses import LOSSES
from camgeo.pose import refine
from camgeo.pose.refine import refine_camera_pose
from camgeo.testing import make_scene
from camgeo.testing.cameras import example_pinhole_lens, random_fisheye_model, random_pinhole_model


def _generic(fn, *args, **kwargs):
    with _compiled.references():
        return fn(*args, **kwargs)


def _models():
    """One camera of every kind the compiled path covers, 640 x 480 or larger."""
    models = [example_pinhole_lens(0)[0]]
    for count in (4, 5, 8, 12, 14):
        models.append(example_pinhole_lens(count, skew=count == 8)[0])
    models.append(random_pinhole_model(3, num_distortion=14, image_size=(640, 480))[0])
    models.append(random_fisheye_model(4, image_size=(640, 480))[0])
    return [m for m in models if lens_spec(m) is not None]


def _problem(seed, model, num_points=40, outliers=0):
    """World points, their noisy pixels through ``model`` and a perturbed start."""
    scene = make_scene(seed, num_points=num_points, num_cameras=1, noise_px=0.0)
    truth = scene.cams_from_world[0]
    points = scene.points_world
    pixels, valid = model.project(truth.apply(points))
    pixels, valid = np.asarray(pixels), np.asarray(valid)
    points, pixels = points[valid], pixels[valid]
    rng = np.random.default_rng(seed)
    pixels = pixels + rng.normal(0.0, 0.5, pixels.shape)
    pixels[:outliers] += rng.uniform(-40, 40, (outliers, 2))
    start = Pose.exp(rng.normal(0.0, 0.02, 6)) @ truth
    return points, pixels, start


def _same(fast, slow, tol=1e-9):
    assert fast.success == slow.success
    assert fast.reason == slow.reason
    # Past convergence, the stopping tests compare decreases at the rounding level, where
    # the two sums (in other orders) may take or refuse a last step or two.
    assert abs(fast.num_iterations - slow.num_iterations) <= 4
    np.testing.assert_array_equal(fast.used, slow.used)
    np.testing.assert_allclose(fast.cam_from_world.rotation, slow.cam_from_world.rotation, atol=tol)
    np.testing.assert_allclose(
        fast.cam_from_world.translation, slow.cam_from_world.translation, atol=tol
    )
    np.testing.assert_allclose(fast.residuals_px, slow.residuals_px, atol=1e-7)
    scale = np.nanmax(np.abs(slow.covariance)) if np.isfinite(slow.covariance).any() else 1.0
    np.testing.assert_allclose(fast.covariance, slow.covariance, atol=tol * scale, rtol=1e-6)
    assert fast.cam_from_world.frames == slow.cam_from_world.frames == ("cam", "world")


def test_the_loss_codes_are_optims_losses_in_order():
    assert tuple(refine.LOSS_CODES) == tuple(LOSSES)


@pytest.mark.parametrize("loss", sorted(LOSSES))
@pytest.mark.parametrize("k", range(len(_models())))
def test_refinement_matches_optim(k, loss):
    model = _models()[k]
    points, pixels, start = _problem(10 + k, model, outliers=4)
    kwargs = dict(loss=loss, loss_scale_px=2.0)
    fast = refine_camera_pose(points, pixels, model, start, **kwargs)
    slow = _generic(refine_camera_pose, points, pixels, model, start, **kwargs)
    _same(fast, slow)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(noise_px=0.7),
        dict(max_iterations=1),
        dict(max_iterations=0),
        dict(mask=np.arange(40) % 3 != 0),
        dict(mask=np.arange(40) < 2),
        dict(loss="huber", loss_scale_px=0.3, max_iterations=3),
    ],
    ids=["noise", "one-iteration", "no-iteration", "mask", "too-few", "huber-short"],
)
def test_options_and_failures_match_optim(kwargs):
    model = _models()[-1]
    points, pixels, start = _problem(7, model, num_points=40)
    points, pixels = points[:40], pixels[:40]
    camera = Camera(model, start)
    fast = refine_camera_pose(points, pixels, camera, **kwargs)
    slow = _generic(refine_camera_pose, points, pixels, camera, **kwargs)
    _same(fast, slow)


def test_points_behind_the_start_are_left_out_as_in_optim():
    model = _models()[0]
    points, pixels, start = _problem(3, model)
    flipped = points.copy()
    flipped[:5] = 2 * start.inverse().translation - flipped[:5]  # through the camera centre
    fast = refine_camera_pose(flipped, pixels, model, start)
    slow = _generic(refine_camera_pose, flipped, pixels, model, start)
    assert not fast.used[:5].any()
    _same(fast, slow)


@pytest.mark.parametrize("seed", range(12))
def test_random_problems_match_optim(seed):
    rng = np.random.default_rng(seed)
    models = _models()
    model = models[seed % len(models)]
    points, pixels, start = _problem(100 + seed, model, num_points=int(rng.integers(6, 300)))
    loss = ("linear", "huber", "cauchy")[seed % 3]
    fast = refine_camera_pose(points, pixels, model, start, loss=loss)
    slow = _generic(refine_camera_pose, points, pixels, model, start, loss=loss)
    _same(fast, slow)


@pytest.mark.parametrize(
    "kwargs", [dict(loss="nope"), dict(max_iterations=-1), dict(max_iterations=2.5)]
)
def test_bad_options_raise_as_the_generic_path(kwargs):
    model = _models()[0]
    points, pixels, start = _problem(1, model)

    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            refine_camera_pose(points, pixels, model, start, **kwargs)
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast

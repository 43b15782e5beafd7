"""The compiled pose pipeline (camgeo._core.pose) against the generic path (camgeo.optim).

Every camera that camera/lens.h computes takes the compiled path of ``refine_camera_pose``;
inside ``_compiled.references()`` the same call takes ``optim.solve_least_squares``. Both
must give the same pose, covariance, residuals and iterations (to 1e-9), the same reasons
and the same errors.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.camera import Camera
from camgeo.camera._lens import lens_spec
from camgeo.lie.se3 import Pose
from camgeo.optim.losses import LOSSES
from camgeo.pose import find_camera_pose, refine
from camgeo.pose.refine import refine_camera_pose
from camgeo.testing import make_pnp_problem, make_scene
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


# find_camera_pose ---------------------------------------------------------------------------


def _words(reason: str) -> str:
    """A reason with its numbers masked: a search's counts differ between the two loops."""
    return re.sub(r"[-+]?\d[\d.]*(e[-+]?\d+)?", "#", reason)


def _same_pose_result(fast, slow, tol=1e-7):
    assert fast.success == slow.success, (fast.reason, slow.reason)
    assert _words(fast.reason) == _words(slow.reason)
    assert fast.method == slow.method
    np.testing.assert_array_equal(fast.inlier_mask, slow.inlier_mask)
    if not fast.success:
        return
    for a, b in [(fast.cam_from_world, slow.cam_from_world)] + list(
        zip(fast.candidates, slow.candidates, strict=True)
    ):
        np.testing.assert_allclose(a.rotation, b.rotation, atol=tol)
        np.testing.assert_allclose(a.translation, b.translation, atol=tol * 10)
    np.testing.assert_allclose(fast.rms_error_px, slow.rms_error_px, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        fast.candidate_errors_px, slow.candidate_errors_px, rtol=1e-6, atol=1e-9
    )
    if fast.ransac is None:  # one test, the same on both paths
        np.testing.assert_allclose(fast.log10_nfa, slow.log10_nfa, rtol=1e-9, atol=1e-9)
        assert fast.confidence == slow.confidence == 1.0
    else:  # the searches test different numbers of hypotheses (one at a time, or batches)
        assert fast.log10_nfa <= -2 and slow.log10_nfa <= -2
        assert fast.confidence >= 0.9999 and slow.confidence >= 0.9999
    finite = np.isfinite(slow.covariance)
    np.testing.assert_array_equal(np.isfinite(fast.covariance), finite)
    np.testing.assert_allclose(
        fast.covariance[finite], slow.covariance[finite], rtol=1e-5, atol=1e-12
    )
    assert (fast.ransac is None) == (slow.ransac is None)
    if fast.ransac is not None:
        assert fast.ransac.success and slow.ransac.success
    assert fast.camera.image_size == slow.camera.image_size


def _both(*args, **kwargs):
    fast = find_camera_pose(*args, **kwargs)
    slow = _generic(find_camera_pose, *args, **kwargs)
    return fast, slow


@pytest.mark.parametrize("seed", range(40))
def test_find_camera_pose_matches_the_generic_path(seed):
    rng = np.random.default_rng(seed)
    num_points = int(rng.choice([6, 12, 40, 150, 600]))
    outliers = float(rng.choice([0.0, 0.0, 0.3, 0.6]))
    degeneracy = "planar" if seed % 4 == 3 else "none"
    problem = make_pnp_problem(
        seed, num_points=num_points, outlier_ratio=outliers, degeneracy=degeneracy
    )
    method = ("auto", "p3p_ransac", "sqpnp", "epnp" if degeneracy == "none" else "ippe")[seed % 4]
    if method not in ("auto", "p3p_ransac") and outliers:
        method = "auto"
    loss = ("linear", "huber", "cauchy")[seed % 3]
    fast, slow = _both(
        problem.points_world,
        problem.pixels,
        problem.camera,
        method=method,
        loss=loss,
        rng=seed,
        threshold_px=3.0,
    )
    _same_pose_result(fast, slow)


def _degenerate_cases():
    """(name, points, pixels, camera, kwargs) of inputs the pipeline must fail on, or pass."""
    model = example_pinhole_lens(5)[0]
    rng = np.random.default_rng(5)
    problem = make_pnp_problem(5, num_points=30)
    points, pixels, camera = problem.points_world, problem.pixels, problem.camera
    line = np.outer(np.linspace(-1, 1, 10), [1.0, 0.5, 0.2]) + [0, 0, 5]
    one = np.tile([[0.1, 0.2, 5.0]], (10, 1))
    repeated = np.repeat(points[:3], 4, axis=0)
    noise = rng.uniform([0, 0], [640, 480], (30, 2))
    behind = points.copy()
    behind[:, 2] *= -1
    far = np.asarray(model.project(problem.cam_from_world.apply(points))[0]).copy()
    far[0] = [1e7, 1e7]  # beyond the lens's valid disc
    square = np.array([[-1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, -1.0, 0.0]])
    pose = Pose.exp([0.1, -0.1, 6.0, 0.2, -0.1, 0.05])
    square_px = np.asarray(model.project(pose.apply(square))[0])
    return [
        ("collinear", line, pixels[:10], camera, {}),
        ("coincident", one, pixels[:10], camera, {}),
        ("repeated", repeated, pixels[:12], camera, {}),
        ("noise", points, noise, camera, {}),
        ("noise-epnp", points, noise, camera, dict(method="epnp")),
        ("behind", behind, pixels, camera, dict(method="epnp")),
        ("unprojectable-epnp", points, far, model, dict(method="epnp")),
        ("unprojectable-auto", points, far, model, {}),
        (
            "few-iterations",
            points,
            np.where(np.arange(30)[:, None] < 20, noise, pixels),
            camera,
            dict(max_iterations=3),
        ),
        ("no-refine", points, pixels, camera, dict(refine=False)),
        ("dlt", points, pixels, camera, dict(method="dlt")),
        ("sqpnp-collinear", line, pixels[:10], camera, dict(method="sqpnp")),
        ("sqpnp-behind", behind, pixels, camera, dict(method="sqpnp")),
        ("ippe-general", points, pixels, camera, dict(method="ippe")),
        ("ippe-square", square, square_px, model, dict(method="ippe_square", square_length=2.0)),
        ("tight", points, pixels, camera, dict(threshold_px=0.05)),
    ]


_CASE_NAMES = [
    "collinear",
    "coincident",
    "repeated",
    "noise",
    "noise-epnp",
    "behind",
    "unprojectable-epnp",
    "unprojectable-auto",
    "few-iterations",
    "no-refine",
    "dlt",
    "sqpnp-collinear",
    "sqpnp-behind",
    "ippe-general",
    "ippe-square",
    "tight",
]


def test_the_case_names_are_the_cases():
    assert [case[0] for case in _degenerate_cases()] == _CASE_NAMES


# By name: cameras built at collection would live until the interpreter's exit.
@pytest.mark.parametrize("name", _CASE_NAMES)
def test_degenerate_and_edge_cases_match_the_generic_path(name):
    _, points, pixels, camera, kwargs = dict((c[0], c) for c in _degenerate_cases())[name]
    fast, slow = _both(points, pixels, camera, rng=1, **kwargs)
    _same_pose_result(fast, slow)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(method="nope"),
        dict(threshold_px=0.0),
        dict(confidence=1.0),
        dict(method="ippe_square"),
        dict(max_iterations=0),
        dict(loss="nope"),
    ],
)
def test_bad_arguments_raise_as_the_generic_path(kwargs):
    problem = make_pnp_problem(2, num_points=20, outlier_ratio=0.3)

    def raised():
        with pytest.raises((ValueError, TypeError)) as info:
            find_camera_pose(problem.points_world, problem.pixels, problem.camera, rng=0, **kwargs)
        return type(info.value), str(info.value)

    fast = raised()
    with _compiled.references():
        assert raised() == fast

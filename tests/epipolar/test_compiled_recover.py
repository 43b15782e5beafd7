"""The compiled recover_relative_pose (one camgeo._core call) against the generic path.

Float64 NumPy arguments and cameras that camera/lens.h computes take
``camgeo._core.epipolar.recover_relative_pose`` (cpp/epipolar/recover_pose.h); inside
``_compiled.references()`` the same call takes the Python steps (poses_from_essential,
triangulate_rays). Both must choose the same pose and give the same points, masks and
reasons (to 1e-9), and raise the same errors for bad input.
"""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import Camera, _compiled
from camgeo.epipolar import essential_from_pose, recover_relative_pose
from camgeo.epipolar.estimate import _compiled_recover
from camgeo.lie import Pose
from camgeo.testing import make_two_view_problem
from camgeo.testing.cameras import example_pinhole_lens, random_fisheye_model, random_pinhole_model


def _generic(fn, *args, **kwargs):
    with _compiled.references():
        return fn(*args, **kwargs)


def _same(fast, slow):
    assert (fast.success, fast.reason) == (slow.success, slow.reason)
    assert fast.in_front.tolist() == slow.in_front.tolist()
    # The two SVDs of E differ by rounding; a point's error grows with its distance (in
    # baselines): 1e-9 relative at 10, in proportion beyond.
    distance = np.linalg.norm(slow.points_cam1, axis=1, keepdims=True)
    error = np.abs(fast.points_cam1 - slow.points_cam1)
    assert (error <= 1e-9 + 1e-9 * distance * np.maximum(1.0, distance / 10.0)).all()
    assert (fast.cam2_from_cam1 is None) == (slow.cam2_from_cam1 is None)
    if fast.cam2_from_cam1 is not None:
        assert fast.cam2_from_cam1.frames == slow.cam2_from_cam1.frames
        np.testing.assert_allclose(
            fast.cam2_from_cam1.rotation, slow.cam2_from_cam1.rotation, atol=1e-9
        )
        np.testing.assert_allclose(
            fast.cam2_from_cam1.translation, slow.cam2_from_cam1.translation, atol=1e-9
        )


def _both(essential, pixels1, pixels2, camera1, camera2=None, **kwargs):
    camera2 = camera1 if camera2 is None else camera2
    taken = _compiled_recover(essential, pixels1, pixels2, camera1, camera2, None)
    assert taken is not None
    fast = recover_relative_pose(essential, pixels1, pixels2, camera1, camera2, **kwargs)
    slow = _generic(recover_relative_pose, essential, pixels1, pixels2, camera1, camera2, **kwargs)
    _same(fast, slow)
    return fast


def _lens_problem(seed, model, n=40, noise_px=0.5):
    """Pixels of points in front of both cameras through ``model``, and the true E."""
    rng = np.random.default_rng(seed)
    pose = Pose.exp(np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.5, 3)]))
    points = rng.uniform(-1.5, 1.5, (4 * n, 3)) + [0, 0, 5]
    pixels1, ok1 = model.project(points)
    pixels2, ok2 = model.project(np.asarray(pose.apply(points)))
    keep = np.flatnonzero(np.asarray(ok1) & np.asarray(ok2))[:n]
    p1 = np.asarray(pixels1)[keep] + rng.normal(0, noise_px, (keep.size, 2))
    p2 = np.asarray(pixels2)[keep] + rng.normal(0, noise_px, (keep.size, 2))
    return essential_from_pose(pose), p1, p2


@pytest.mark.parametrize("n", [1, 2, 5, 10, 100, 1000])
def test_compiled_path_matches_on_random_problems(n):
    for seed in range(5):
        problem = make_two_view_problem(seed, num_points=n, noise_px=0.5)
        e = essential_from_pose(problem.cam2_from_cam1)
        e = e + np.random.default_rng(seed).normal(0, 1e-3, (3, 3))  # a noisy estimate
        result = _both(e, problem.pixels1, problem.pixels2, problem.camera)
        mask = np.arange(n) % 3 != 0
        _both(e, problem.pixels1, problem.pixels2, problem.camera, inlier_mask=mask)
        assert result.success or n < 3


@pytest.mark.parametrize("kind", ["skew", "distorted", "fisheye"])
def test_compiled_path_matches_through_lenses(kind):
    if kind == "skew":
        model = example_pinhole_lens(0, skew=True)[0]
    elif kind == "distorted":
        model = random_pinhole_model(2, num_distortion=8)[0]
    else:
        model = random_fisheye_model(3)[0]
    for seed in range(4):
        e, p1, p2 = _lens_problem(seed, model)
        result = _both(e, p1, p2, model)
        assert result.num_in_front >= 0.8 * len(p1)
        _both(e, p1, p2, Camera(model), model)


def test_degenerate_problems_get_the_same_results():
    problem = make_two_view_problem(4, num_points=30, noise_px=0.0)
    camera, p1, p2 = problem.camera, problem.pixels1, problem.pixels2
    e = essential_from_pose(problem.cam2_from_cam1)
    # Zero baseline: E = 0 (its decompositions are arbitrary, the same ones in both paths).
    _both(np.zeros((3, 3)), p1, p2, camera)
    # Points at infinity: the same pixel in both images under a pure translation.
    sideways = essential_from_pose(Pose(np.eye(3), [1.0, 0.0, 0.0]))
    result = _both(sideways, p1, p1, camera)
    assert not result.success and result.num_in_front == 0
    # Every point behind: pixels swapped puts them behind under the true pose.
    _both(e, p2, p1, camera)
    # No correspondence votes.
    result = _both(e, p1, p2, camera, inlier_mask=np.zeros(len(p1), dtype=bool))
    assert result.reason == "no usable correspondence"
    # Pixels that the lens cannot unproject are not used.
    from camgeo.camera.models.pinhole import PinholeModel

    model = PinholeModel.from_intrinsics(500.0, 500.0, 319.5, 239.5, [0.5, 0.0, 0.0, 0.0, -2.0])
    folds = float(model.max_distorted_radius) * 500.0 * 1.5
    e, q1, q2 = _lens_problem(1, model, n=10)
    q1[0] = [319.5 + folds, 239.5]
    result = _both(e, q1, q2, model)
    assert not result.in_front[0] and result.num_in_front >= 5
    far = q1.copy()
    far[:] = [319.5 + folds, 239.5]
    assert _both(e, far, q2, model).reason == "no usable correspondence"


def test_the_generic_path_serves_what_the_compiled_one_does_not():
    e, p1, p2, camera = _clean(0)
    for args in (
        (e.tolist(), p1, p2, camera, camera, None),
        (e, p1.astype(np.float32), p2, camera, camera, None),
        (e, p1, p2, "camera", camera, None),
        (e, p1, p2[:5], camera, camera, None),
        (e, p1, p2, camera, camera, np.ones(3, dtype=bool)),
    ):
        assert _compiled_recover(*args) is None
    with _compiled.references():
        assert _compiled_recover(e, p1, p2, camera, camera, None) is None
    _same(
        recover_relative_pose(e.tolist(), p1.tolist(), p2, camera),
        recover_relative_pose(e, p1, p2, camera),
    )


def _clean(seed):
    """(E, pixels1, pixels2, camera) of a noise-free problem of 10 pairs."""
    problem = make_two_view_problem(seed, num_points=10)
    e = essential_from_pose(problem.cam2_from_cam1)
    return e, problem.pixels1, problem.pixels2, problem.camera


def _raised(fn, *args, **kwargs):
    with pytest.raises((TypeError, ValueError)) as info:
        fn(*args, **kwargs)
    return type(info.value), str(info.value)


def test_bad_input_raises_the_same_errors():
    e, p1, p2, camera = _clean(1)
    nan_e = e.copy()
    nan_e[0, 0] = np.nan
    nan_p = p1.copy()
    nan_p[2, 1] = np.inf
    calls = [
        ((np.eye(2), p1, p2, camera), {}),
        ((nan_e, p1, p2, camera), {}),
        ((e, nan_p, p2, camera), {}),
        ((e, p1, nan_p, camera), {}),
        ((e, p1, p2[:4], camera), {}),
        ((e, p1[:0], p2[:0], camera), {}),
        ((e, p1, p2, "camera"), {}),
        ((e, p1, p2, camera), {"inlier_mask": np.ones(3, dtype=bool)}),
    ]
    for args, kwargs in calls:
        fast = _raised(recover_relative_pose, *args, **kwargs)
        assert fast == _raised(_generic, recover_relative_pose, *args, **kwargs)

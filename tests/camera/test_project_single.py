"""Camera.project of one float64 pinhole camera (the compiled single-camera path).

Held to the generic array-API path (inside ``_compiled.references()``) for every
coefficient count, with and without skew, on points in front, behind and past the
valid disc; bad input raises the same errors on both paths.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camgeo import _compiled
from camgeo.camera import PinholeModel
from camgeo.camera.camera import Camera
from camgeo.lie.se3 import Pose
from camgeo.testing.cameras import example_pinhole_lens
from camgeo.testing.strategies import rotvecs

_finite = {"allow_nan": False, "allow_infinity": False}


def _camera(num_distortion, skew, rotvec, translation, scale=1.0):
    model, _ = example_pinhole_lens(num_distortion, skew=skew, scale=scale)
    return Camera(model, Pose.from_rvec_tvec(rotvec, translation))


points = st.lists(
    st.lists(st.floats(-3, 3, **_finite), min_size=3, max_size=3), min_size=1, max_size=6
).map(np.array)


@given(
    st.sampled_from((0, 4, 5, 8, 12, 14)),
    st.booleans(),
    rotvecs(max_angle=0.5),
    points,
    st.sampled_from([0.0]) | st.floats(1e-3, 3.0, **_finite),
)
def test_project_matches_the_generic_path(num_distortion, skew, rotvec, points_world, scale):
    camera = _camera(num_distortion, skew, rotvec, np.array([0.0, 0.0, 2.0]), scale)
    fast = camera._project_single(points_world, True)
    assert fast is not None  # the kernel serves this call
    with _compiled.references():
        generic = camera.project(points_world)
    pixels, valid = camera.project(points_world)
    assert pixels.shape == points_world.shape[:-1] + (2,) and valid.dtype == bool
    np.testing.assert_array_equal(valid, generic[1])
    np.testing.assert_allclose(pixels, generic[0], rtol=1e-13, atol=1e-9)


def test_points_behind_and_past_the_disc_are_invalid_as_before():
    camera = _camera(4, False, np.zeros(3), np.zeros(3), scale=3.0)
    points_world = np.array([[0.0, 0.0, -1.0], [5.0, 5.0, 1.0], [0.1, 0.1, 1.0], [1, 1, 0.0]])
    pixels, valid = camera.project(points_world)
    with _compiled.references():
        expected = camera.project(points_world)
    np.testing.assert_array_equal(valid, [False, False, True, False])
    np.testing.assert_array_equal(valid, expected[1])
    np.testing.assert_allclose(pixels, expected[0], rtol=1e-13, atol=1e-9)


@pytest.mark.parametrize(
    "points_world",
    [np.array([[0.0, np.nan, 1.0]]), np.zeros((0, 3)), np.zeros((2, 2)), np.zeros(3), "x"],
    ids=["nan", "empty", "shape", "flat", "str"],
)
def test_bad_points_raise_as_the_generic_path(points_world):
    camera = _camera(5, False, np.zeros(3), np.ones(3))
    with pytest.raises((ValueError, TypeError)) as fast:
        camera.project(points_world)
    with _compiled.references(), pytest.raises((ValueError, TypeError)) as generic:
        camera.project(points_world)
    assert (type(fast.value), str(fast.value)) == (type(generic.value), str(generic.value))


def test_unchecked_nan_points_match_the_generic_path():
    camera = _camera(8, True, np.array([0.1, 0.0, 0.0]), np.ones(3))
    points_world = np.array([[0.0, np.nan, 1.0], [0.1, 0.2, 3.0]])
    pixels, valid = camera.project(points_world, check_finite=False)
    with _compiled.references():
        expected = camera.project(points_world, check_finite=False)
    np.testing.assert_array_equal(valid, expected[1])
    np.testing.assert_allclose(pixels, expected[0], rtol=1e-13, atol=1e-9)


def test_batched_and_float32_cameras_take_the_generic_path():
    camera = _camera(4, False, np.zeros(3), np.ones(3))
    batched = Camera(camera.model, Pose.from_rvec_tvec(np.zeros((2, 3)), np.ones((2, 3))))
    assert batched._project_single(np.ones((1, 3)), True) is None
    assert batched.project(np.ones((1, 3)))[0].shape == (2, 1, 2)
    float32 = Camera(PinholeModel(np.float32(camera.model.params)))
    assert float32.project(np.ones((1, 3), dtype=np.float32))[0].dtype == np.float32

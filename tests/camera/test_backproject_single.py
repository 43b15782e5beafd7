"""Camera.backproject and PinholeModel.unproject of a few pixels (the compiled path).

Held to the generic path with its kernel (the fast paths bypassed) for every coefficient
count, with and without skew: the same rays and masks to the bit, world directions and
origins within 1e-15; bad input raises the same errors on both paths.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camgeo.camera import PinholeModel
from camgeo.camera.camera import Camera
from camgeo.lie.se3 import Pose
from camgeo.testing.cameras import example_pinhole_lens
from camgeo.testing.strategies import rotvecs

_finite = {"allow_nan": False, "allow_infinity": False}


def _camera(num_distortion, skew, rotvec, translation, scale=1.0):
    model, _ = example_pinhole_lens(num_distortion, skew=skew, scale=scale)
    return Camera(model, Pose.from_rvec_tvec(rotvec, translation))


def _generic_backproject(camera, pixels, **kwargs):
    """Camera.backproject through the generic path (its kernel included)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Camera, "_backproject_single", lambda *args: None)
        patch.setattr(PinholeModel, "_single_inverse", lambda self: None)
        return camera.backproject(pixels, **kwargs)


def _generic_unproject(model, pixels, **kwargs):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(PinholeModel, "_single_inverse", lambda self: None)
        return model.unproject(pixels, **kwargs)


pixel_lists = st.lists(
    st.lists(st.floats(-2000, 2500, **_finite), min_size=2, max_size=2), min_size=1, max_size=16
).map(np.array)


@given(
    st.sampled_from((0, 4, 5, 8, 12, 14)),
    st.booleans(),
    rotvecs(max_angle=3.0),
    st.lists(st.floats(-3, 3, **_finite), min_size=3, max_size=3).map(np.array),
    pixel_lists,
    st.sampled_from([0.0]) | st.floats(1e-3, 3.0, **_finite),
)
def test_backproject_matches_the_generic_path(
    num_distortion, skew, rotvec, translation, pixels, scale
):
    camera = _camera(num_distortion, skew, rotvec, translation, scale)
    assert camera._backproject_single(pixels, True) is not None  # the kernel serves this call
    origins, directions, valid = camera.backproject(pixels)
    expected = _generic_backproject(camera, pixels)
    assert origins.shape == directions.shape == pixels.shape[:-1] + (3,)
    assert valid.dtype == bool and valid.shape == pixels.shape[:-1]
    np.testing.assert_array_equal(valid, expected[2])
    np.testing.assert_allclose(directions, expected[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(origins, expected[0], rtol=1e-15, atol=1e-15)

    rays, rays_valid = camera.model.unproject(pixels)
    generic_rays, generic_valid = _generic_unproject(camera.model, pixels)
    np.testing.assert_array_equal(rays_valid, generic_valid)
    np.testing.assert_array_equal(rays, generic_rays)  # the same kernel: the same bits


def test_pixels_past_the_fold_are_invalid_as_before():
    camera = _camera(4, False, np.zeros(3), np.zeros(3), scale=3.0)
    pixels = np.array([[319.5, 239.5], [5000.0, 5000.0], [400.0, 300.0]])
    origins, directions, valid = camera.backproject(pixels)
    expected = _generic_backproject(camera, pixels)
    np.testing.assert_array_equal(valid, [True, False, True])
    np.testing.assert_array_equal(valid, expected[2])
    np.testing.assert_array_equal(directions, expected[1])
    np.testing.assert_array_equal(origins, expected[0])


@pytest.mark.parametrize("num_distortion", [0, 5])
@pytest.mark.parametrize(
    "pixels",
    [
        np.array([[0.0, np.nan]]),
        np.array([[np.inf, 1.0]]),
        np.zeros((0, 2)),
        np.zeros((2, 3)),
        np.zeros(2),
        "x",
    ],
    ids=["nan", "inf", "empty", "shape", "flat", "str"],
)
def test_bad_pixels_raise_as_the_generic_path(num_distortion, pixels):
    camera = _camera(num_distortion, False, np.zeros(3), np.ones(3))
    for fast_call, generic_call in (
        (lambda: camera.backproject(pixels), lambda: _generic_backproject(camera, pixels)),
        (
            lambda: camera.model.unproject(pixels),
            lambda: _generic_unproject(camera.model, pixels),
        ),
    ):
        with pytest.raises((ValueError, TypeError)) as fast:
            fast_call()
        with pytest.raises((ValueError, TypeError)) as generic:
            generic_call()
        assert (type(fast.value), str(fast.value)) == (type(generic.value), str(generic.value))


@pytest.mark.parametrize("num_distortion", [0, 8])
def test_unchecked_nan_pixels_match_the_generic_path(num_distortion):
    camera = _camera(num_distortion, True, np.array([0.1, 0.0, 0.0]), np.ones(3))
    pixels = np.array([[0.0, np.nan], [100.0, 200.0]])
    result = camera.backproject(pixels, check_finite=False)
    expected = _generic_backproject(camera, pixels, check_finite=False)
    np.testing.assert_array_equal(result[2], expected[2])
    for got, want in zip(result[:2], expected[:2], strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)  # NaN where NaN
    rays = camera.model.unproject(pixels, check_finite=False)
    generic = _generic_unproject(camera.model, pixels, check_finite=False)
    for got, want in zip(rays, generic, strict=True):
        np.testing.assert_array_equal(got, want)


def test_more_points_batches_and_float32_take_the_generic_path():
    camera = _camera(4, False, np.zeros(3), np.ones(3))
    assert camera._backproject_single(np.ones((17, 2)), True) is None
    assert camera.backproject(np.ones((17, 2)))[0].shape == (17, 3)
    batched = Camera(camera.model, Pose.from_rvec_tvec(np.zeros((2, 3)), np.ones((2, 3))))
    assert batched._backproject_single(np.ones((1, 2)), True) is None
    assert batched.backproject(np.ones((1, 2)))[1].shape == (2, 1, 3)
    float32 = Camera(PinholeModel(np.float32(camera.model.params), num_distortion=4))
    assert float32.backproject(np.ones((1, 2), dtype=np.float32))[1].dtype == np.float32
    assert float32.model.unproject(np.ones((1, 2), dtype=np.float32))[0].dtype == np.float32
    assert camera.model.unproject(np.ones((3, 1, 2)))[0].shape == (3, 1, 3)

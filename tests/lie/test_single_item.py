"""The single-item fast paths of so3 and Pose (camgeo._core.lie) against the generic path.

One float64 rotation, pose or a few points take the compiled kernels; inside
``_compiled.references()`` the same calls take the array-API path. Both must agree to
rounding and raise the same errors.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camgeo import _compiled
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.testing.strategies import EDGE_ANGLES, rotvecs, unit_vectors

_finite = {"allow_nan": False, "allow_infinity": False}
lie = _compiled.core("lie")


def _generic(fn, *args, **kwargs):
    with _compiled.references():
        return fn(*args, **kwargs)


def _raised(fn, *args, **kwargs):
    """(type, message) of the error ``fn`` raises."""
    with pytest.raises((ValueError, TypeError)) as info:
        fn(*args, **kwargs)
    return type(info.value), str(info.value)


def _same_error(fn, *args, **kwargs):
    fast = _raised(fn, *args, **kwargs)
    with _compiled.references():
        assert _raised(fn, *args, **kwargs) == fast


def test_references_switch_the_fast_room_off():
    assert _compiled.fast.lie is _compiled.core("lie")
    with _compiled.references():
        assert _compiled.fast.lie is None
    assert _compiled.fast.lie is _compiled.core("lie")


@st.composite
def any_rotvecs(draw):
    """Rotation vectors with angles up to 4 pi: the edges, near pi and beyond."""
    angle = draw(
        st.one_of(
            st.sampled_from(EDGE_ANGLES + (np.pi + 1e-8, 2 * np.pi, 3 * np.pi - 1e-6)),
            st.floats(0.0, 4 * np.pi, **_finite),
        )
    )
    return draw(unit_vectors()) * angle


@given(any_rotvecs())
def test_exp_fast_path_matches_the_generic_path(rotvec):
    assert lie.exp(rotvec) is not None  # the kernel serves this call
    fast = so3.exp(rotvec)
    assert type(fast) is np.ndarray and fast.shape == (3, 3) and fast.dtype == np.float64
    np.testing.assert_allclose(fast, _generic(so3.exp, rotvec), rtol=0, atol=1e-15)


@given(rotvecs())
def test_log_fast_path_matches_the_generic_path(rotvec):
    matrix = so3.exp(rotvec)
    assert lie.log(matrix, False) is not None
    fast = so3.log(matrix)
    assert fast.shape == (3,) and fast.dtype == np.float64
    np.testing.assert_allclose(fast, _generic(so3.log, matrix), rtol=0, atol=1e-15)


@given(rotvecs(), st.floats(-1e-7, 1e-7, **_finite))
def test_log_of_a_nearly_orthonormal_matrix_matches(rotvec, noise):
    matrix = so3.exp(rotvec) + noise * np.arange(9.0).reshape(3, 3) / 9
    for assume_valid in (False, True):
        fast = so3.log(matrix, assume_valid=assume_valid)
        generic = _generic(so3.log, matrix, assume_valid=assume_valid)
        np.testing.assert_allclose(fast, generic, rtol=0, atol=1e-15)


@pytest.mark.parametrize("matrix", [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])])
def test_log_at_exactly_pi_matches(matrix):
    np.testing.assert_array_equal(so3.log(matrix), _generic(so3.log, matrix))


@pytest.mark.parametrize(
    "value",
    [
        np.array([np.nan, 0.0, 0.0]),
        np.array([0.0, np.inf, 0.0]),
        np.zeros(4),
        np.zeros((3, 1)),
        np.zeros(()),
        "abc",
        None,
        np.zeros(3, dtype=complex),
    ],
    ids=["nan", "inf", "shape-4", "column", "scalar", "str", "none", "complex"],
)
def test_exp_bad_input_raises_as_the_generic_path(value):
    assert lie.exp(value) is None
    _same_error(so3.exp, value)


@pytest.mark.parametrize(
    "value",
    [
        np.full((3, 3), np.nan),
        np.diag([1.0, 1.0, 1.03]),
        np.diag([1.0, 1.0, -1.0]),
        2 * np.eye(3),
        np.eye(4),
        np.eye(3)[:, :2],
    ],
    ids=["nan", "scaled-axis", "reflection", "scaled", "4x4", "3x2"],
)
def test_log_bad_input_raises_as_the_generic_path(value):
    assert lie.log(value, False) is None
    _same_error(so3.log, value)


def test_other_inputs_take_the_generic_path(rng):
    rotvec = rng.normal(size=3)
    as_list = so3.exp(list(rotvec))
    np.testing.assert_allclose(as_list, so3.exp(rotvec), rtol=0, atol=1e-15)
    float32 = so3.exp(rotvec.astype(np.float32))
    assert float32.dtype == np.float32
    strided = np.repeat(rotvec, 2)[::2]
    np.testing.assert_array_equal(so3.exp(strided), so3.exp(rotvec))
    batch = rng.normal(size=(2, 3))
    assert so3.exp(batch).shape == (2, 3, 3)
    assert so3.log(so3.exp(batch)).shape == (2, 3)


def _pose(rotvec, translation, frames=None):
    return Pose(so3.exp(rotvec), translation, frames=frames)


vectors = st.lists(st.floats(-10, 10, **_finite), min_size=3, max_size=3).map(np.array)


def _assert_same_pose(fast, generic):
    assert fast.frames == generic.frames and fast.shape == generic.shape == ()
    np.testing.assert_allclose(fast.rotation, generic.rotation, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fast.translation, generic.translation, rtol=0, atol=1e-14)
    so3.check_rotation_matrix("rotation", fast.rotation)


@given(rotvecs(), vectors, rotvecs(), vectors)
def test_compose_and_inverse_match_the_generic_path(w1, t1, w2, t2):
    c_from_b = _pose(w1, t1, ("c", "b"))
    b_from_a = _pose(w2, t2, ("b", "a"))
    parts = (c_from_b.rotation, c_from_b.translation, b_from_a.rotation, b_from_a.translation)
    assert lie.compose(*parts) is not None
    _assert_same_pose(c_from_b @ b_from_a, _generic(c_from_b.__matmul__, b_from_a))
    _assert_same_pose(c_from_b.inverse(), _generic(c_from_b.inverse))
    assert (c_from_b @ b_from_a).frames == ("c", "a")


def test_compose_keeps_the_frame_check():
    pose = _pose(np.array([0.1, 0.2, 0.3]), np.zeros(3), ("c", "b"))
    _same_error(pose.__matmul__, pose)
    _same_error(pose.__matmul__, np.eye(4))


@given(rotvecs(), vectors, st.lists(vectors, min_size=1, max_size=8).map(np.stack))
def test_apply_matches_the_generic_path(rotvec, translation, points):
    pose = _pose(rotvec, translation)
    fast = pose.apply(points)
    assert fast.shape == points.shape
    np.testing.assert_allclose(fast, _generic(pose.apply, points), rtol=0, atol=1e-14)


def test_apply_bad_input_raises_as_the_generic_path():
    pose = _pose(np.array([0.1, 0.2, 0.3]), np.ones(3))
    nan_points = np.array([[0.0, np.nan, 1.0]])
    for points in (nan_points, np.zeros((0, 3)), np.zeros((2, 2)), np.zeros(3)):
        _same_error(pose.apply, points)
    many = np.ones((17, 3))  # more than a few points: the generic path, the same values
    assert lie.apply(pose.rotation, pose.translation, many, True) is None
    np.testing.assert_array_equal(pose.apply(many), _generic(pose.apply, many))
    trusted = Pose._trusted(pose.rotation, np.array([0.0, np.nan, 0.0]), None)
    _same_error(trusted.apply, np.ones((1, 3)))
    unchecked = pose.apply(nan_points, check_finite=False)
    np.testing.assert_array_equal(unchecked, _generic(pose.apply, nan_points, check_finite=False))


@given(any_rotvecs(), vectors, st.booleans())
def test_from_rvec_tvec_matches_the_generic_path(rvec, tvec, column):
    if column:
        rvec, tvec = rvec.reshape(3, 1), tvec.reshape(3, 1)
    fast = Pose.from_rvec_tvec(rvec, tvec, frames=("cam", "world"))
    generic = _generic(Pose.from_rvec_tvec, rvec, tvec, frames=("cam", "world"))
    _assert_same_pose(fast, generic)


def test_from_rvec_tvec_bad_input_raises_as_the_generic_path():
    good = np.array([0.1, 0.2, 0.3])
    _same_error(Pose.from_rvec_tvec, np.array([np.nan, 0.0, 0.0]), good)
    _same_error(Pose.from_rvec_tvec, good, np.array([np.inf, 0.0, 0.0]))
    _same_error(Pose.from_rvec_tvec, good, np.zeros(4))
    _same_error(Pose.from_rvec_tvec, good, good, frames="cam")

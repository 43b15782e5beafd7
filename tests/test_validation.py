"""The validation layer names the element that is wrong (issue 14, "Errors name the element")."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo import Camera, Pose, create_camera, find_camera_pose
from camgeo._validation import (
    check_finite,
    check_finite_camera,
    check_finite_params,
    check_finite_pose,
    check_real,
    check_shape,
    shape_error,
)
from camgeo.camera import PinholeModel
from camgeo.imaging.sampling import check_fill
from camgeo.observations import Observations
from camgeo.reconstruction import bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene
from camgeo.triangulation import triangulate_points


def _nan_pose():
    # Pose() refuses a NaN where it is built; one can still arrive (an array mutated in
    # place, a pose composed from a NaN), so the consumers check and name it.
    return Pose._trusted(np.eye(3), np.array([np.nan, 0.0, 0.0]), None)


def _with_nan_fx(camera):
    params = np.array(camera.model.params, dtype=np.float64)
    model = PinholeModel(params)
    params[0] = np.nan  # the model holds the caller's array: mutated after the checks
    return Camera(model, camera.cam_from_world, camera.image_size)


def test_helpers_name_the_element():
    with pytest.raises(ValueError, match=r"^x must be finite; got 1 NaN or infinite values$"):
        check_finite("x", np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match=r"^cameras\[1\]\.cy must be finite; got nan$"):
        check_finite_params("cameras[1]", np.array([1.0, 1.0, 0.0, np.nan]), "fx fy cx cy".split())
    with pytest.raises(ValueError, match=r"^fy must be finite; got inf at index \(1,\)$"):
        check_finite_params("", np.array([[1.0] * 4, [1.0, np.inf, 0, 0]]), "fx fy cx cy".split())
    with pytest.raises(ValueError, match=r"^src_from_dst\.translation must be finite"):
        check_finite_pose("src_from_dst", _nan_pose())
    camera = create_camera(fx=500.0, image_size=(640, 480))
    check_finite_camera("camera", camera)
    with pytest.raises(ValueError, match=r"^camera\.cam_from_world\.translation must be finite"):
        check_finite_camera("camera", Camera(camera.model, _nan_pose(), camera.image_size))


def test_a_nan_in_one_of_the_cameras_is_named():
    """A NaN in cameras[1] said 'cameras[1] must be finite' or 'params must be finite'."""
    scene = make_bundle_scene(0, num_cameras=3, num_points=30)
    cameras = list(scene.cameras_start)
    cameras[1] = _with_nan_fx(cameras[1])
    with pytest.raises(ValueError, match=r"^cameras\[1\]\.fx must be finite; got nan$"):
        bundle_adjust(cameras, scene.points_start, scene.observations)
    with pytest.raises(ValueError, match=r"^cameras\[1\]\.fx must be finite; got nan$"):
        triangulate_points(cameras, scene.observations)
    cameras = list(scene.cameras_start)
    cameras[2] = Camera(cameras[2].model, _nan_pose(), cameras[2].image_size)
    with pytest.raises(
        ValueError, match=r"^cameras\[2\]\.cam_from_world\.translation must be finite"
    ):
        bundle_adjust(cameras, scene.points_start, scene.observations)


def test_a_camera_and_its_model_name_the_parameter():
    camera = _with_nan_fx(create_camera(fx=500.0, image_size=(640, 480)))
    points = np.array([[0.0, 0.0, 2.0]])
    for call in (
        lambda: camera.project(points),
        lambda: camera.backproject(np.zeros((1, 2))),
        lambda: camera.model.project(points),
        lambda: create_camera(camera.model, image_size=(640, 480)),
    ):
        with pytest.raises(ValueError, match=r"^fx must be finite; got nan$"):
            call()
    with pytest.raises(ValueError, match=r"^fy must be finite; got nan$"):
        PinholeModel([500.0, np.nan, 320.0, 240.0])
    posed = Camera(create_camera(fx=500.0, image_size=(640, 480)).model, _nan_pose())
    with pytest.raises(ValueError, match=r"^cam_from_world\.translation must be finite"):
        posed.project(points)
    pixels = np.random.default_rng(0).uniform(0, 400, (10, 2))
    world = np.random.default_rng(1).uniform(-1, 1, (10, 3)) + [0, 0, 5]
    with pytest.raises(ValueError, match=r"^camera\.fx must be finite; got nan$"):
        find_camera_pose(world, pixels, camera)


def test_shape_error_is_the_one_shape_message():
    """Issue 15, "One way to refuse a shape": every shape check reads as ``check_shape``'s."""
    error = shape_error("pixels", "(N, 2)", np.zeros((100, 3)))
    assert isinstance(error, ValueError)
    assert str(error) == "pixels must have shape (N, 2); got (100, 3)"
    with pytest.raises(ValueError) as raised:
        check_shape("pixels", (100, 3), "(N, 2)")
    assert str(raised.value) == str(error)
    assert str(shape_error("mask", "(4,)", (3,))) == "mask must have shape (4,); got (3,)"
    assert (
        str(shape_error("d", "(..., D)", "a scalar")) == "d must have shape (..., D); got a scalar"
    )
    hinted = shape_error("fixed", "(3,)", np.zeros((2, 2)), " (use shape (n, 1))")
    assert str(hinted) == "fixed must have shape (3,); got (2, 2) (use shape (n, 1))"


def test_a_hand_written_shape_check_names_argument_expected_and_got():
    with pytest.raises(ValueError, match=r"^pixels must have shape \(M, 2\); got \(2, 3\)$"):
        Observations([0, 1], [0, 0], np.zeros((2, 3)))


def test_check_real_refuses_what_is_not_a_finite_real():
    assert check_real("x", 2) == 2.0 and isinstance(check_real("x", np.float32(0.5)), float)
    with pytest.raises(TypeError, match=r"^x must be a real number; got bool$"):
        check_real("x", True)
    with pytest.raises(TypeError, match=r"^x must be a real number; got str$"):
        check_real("x", "1")
    with pytest.raises(ValueError, match=r"^x must be finite; got nan$"):
        check_real("x", float("nan"))
    # imaging's checks go through it, with their own argument names
    assert check_fill(0) == 0.0
    with pytest.raises(ValueError, match=r"^fill must be finite; got inf$"):
        check_fill(np.inf)

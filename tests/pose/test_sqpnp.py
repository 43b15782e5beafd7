"""SQPnP (the C++ kernel ``cpp/pose/sqpnp.cpp``): truth, OpenCV, global optimality, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from camgeo import create_camera
from camgeo.pose import find_camera_pose, p3p, sqpnp
from camgeo.pose.solvers._common import angular_errors
from camgeo.testing import make_scene, random_pose

FOCAL = 500.0


def _exact(cam_from_world, points_world):
    return np.asarray(cam_from_world.apply(points_world))


def _noisy_rays(rng, cam_from_world, points_world, noise_px):
    """Rays through pixels of a focal-500 pinhole camera with Gaussian pixel noise."""
    points_cam = _exact(cam_from_world, points_world)
    uv = points_cam[:, :2] / points_cam[:, 2:] + rng.normal(
        0.0, noise_px / FOCAL, (len(points_cam), 2)
    )
    return np.hstack([uv, np.ones((len(uv), 1))])


def _cost(rays, points, rotation, translation):
    """The object-space cost: squared distances of the camera points from the rays' lines."""
    y = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    p = points @ rotation.T + translation
    return float(np.sum((p - np.sum(p * y, axis=1, keepdims=True) * y) ** 2))


def _best_translation(rays, points, rotation):
    """The translation minimizing the cost for a fixed rotation (linear least squares)."""
    y = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    proj = np.eye(3) - y[:, :, None] * y[:, None, :]  # (N, 3, 3)
    rhs = -np.einsum("nij,nj->i", proj, points @ rotation.T)
    return np.linalg.solve(proj.sum(axis=0), rhs)


def _result_cost(rays, points, result):
    pose = result.cam_from_world
    return _cost(rays, points, np.asarray(pose.rotation), np.asarray(pose.translation))


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("num_points", [5, 6, 12, 200, 2000])
def test_sqpnp_recovers_ground_truth(planar, num_points):
    """Noise-free: the pose to 1e-9 rad and 1e-9 relative in translation."""
    for seed in range(10):
        scene = make_scene(seed, num_points=num_points, num_cameras=1, planar=planar)
        truth = scene.cams_from_world[0]
        result = sqpnp(_exact(truth, scene.points_world), scene.points_world)
        assert result.success, result.reason
        assert result.cam_from_world.frames == ("cam", "world")
        scale = float(np.linalg.norm(truth.translation))
        assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-9
        assert float(result.cam_from_world.translation_distance_to(truth)) < 1e-9 * scale
        assert result.rms_error_rad < 1e-10


def test_sqpnp_four_points():
    """n = 4 (planar or not): the truth, to the conditioning of four points."""
    for seed in range(20):
        for planar in (False, True):
            scene = make_scene(seed, num_points=4, num_cameras=1, planar=planar)
            truth = scene.cams_from_world[0]
            result = sqpnp(_exact(truth, scene.points_world), scene.points_world)
            assert result.success, result.reason
            assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-6
            assert result.rms_error_rad < 1e-9


def test_sqpnp_three_points_gives_an_exact_pose():
    """n = 3: one of the (up to four) exact poses, the points in front: a P3P solution."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        truth = random_pose(rng, translation_scale=0.5)
        points = rng.uniform(-1.0, 1.0, (3, 3)) + np.asarray(truth.inverse().translation)
        points = np.asarray(truth.inverse().apply(np.asarray(truth.apply(points)) + [0, 0, 5.0]))
        rays = _exact(truth, points)
        result = sqpnp(rays, points)
        assert result.success, result.reason
        assert result.rms_error_rad < 1e-8
        solutions = p3p(rays / np.linalg.norm(rays, axis=1, keepdims=True), points).to_list()
        assert min(float(result.cam_from_world.rotation_angle_to(s)) for s in solutions) < 1e-6
        depth = np.sum(rays * _exact(result.cam_from_world, points), axis=1)
        assert np.all(depth > 0)


@pytest.mark.parametrize("planar", [False, True])
def test_sqpnp_noisy_within_statistical_bounds(planar):
    """1 px noise, 100 points: RMS angular error near sqrt(2) sigma, rotation error small."""
    sigma = 1.0 / FOCAL
    rng = np.random.default_rng(11)
    rotation_errors, rms = [], []
    for seed in range(12):
        scene = make_scene(seed, num_points=100, num_cameras=1, planar=planar)
        truth = scene.cams_from_world[0]
        rays = _noisy_rays(rng, truth, scene.points_world, 1.0)
        result = sqpnp(rays, scene.points_world)
        assert result.success, result.reason
        rotation_errors.append(float(result.cam_from_world.rotation_angle_to(truth)))
        rms.append(result.rms_error_rad / sigma)
    assert 1.0 < np.median(rms) < 1.7
    assert np.median(rotation_errors) < (0.02 if planar else 0.01)


def _fisheye_problem(rng, num):
    camera = create_camera(
        "kannala_brandt", fx=300.0, image_size=(1000, 1000), distortion=[0.05, -0.01, 0.0, 0.0]
    )
    truth = random_pose(rng, translation_scale=0.2)
    directions = rng.normal(size=(num, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions[np.arccos(directions[:, 2]) < np.radians(110)]
    points_cam = directions * rng.uniform(2.0, 5.0, (len(directions), 1))
    points_world = np.asarray(truth.inverse().apply(points_cam))
    pixels, valid = camera.model.project(points_cam)
    assert valid.all() and np.any(points_cam[:, 2] < 0)
    return camera, truth, pixels, points_world


def test_sqpnp_works_on_fisheye_rays_beyond_90_degrees(rng):
    """A Kannala-Brandt camera's rays up to 110 degrees off axis (z < 0): no image plane."""
    camera, truth, pixels, points_world = _fisheye_problem(rng, 80)
    rays, _ = camera.model.unproject(pixels)
    result = sqpnp(rays, points_world)
    assert result.success, result.reason
    assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-9
    noisy, _ = camera.model.unproject(pixels + rng.normal(0.0, 0.5, pixels.shape))
    result = sqpnp(noisy, points_world)
    assert result.success, result.reason
    assert float(result.cam_from_world.rotation_angle_to(truth)) < 0.01


def test_sqpnp_rms_error_is_the_angular_error(rng):
    scene = make_scene(4, num_points=50, num_cameras=1)
    rays = _noisy_rays(rng, scene.cams_from_world[0], scene.points_world, 2.0)
    result = sqpnp(rays, scene.points_world)
    unit = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    errors = angular_errors(unit, _exact(result.cam_from_world, scene.points_world))
    assert result.rms_error_rad == pytest.approx(float(np.sqrt(np.mean(errors**2))), rel=1e-12)


def _rotation_cost(rays, points):
    """The cost as a function of a rotation vector, with the best translation for it."""

    def cost(rotvec):
        rotation = Rotation.from_rotvec(rotvec).as_matrix()
        return _cost(rays, points, rotation, _best_translation(rays, points, rotation))

    return cost


def _refined_rotation(rays, points, rotation):
    """The local minimum of the cost from a rotation (BFGS on the rotation vector)."""
    found = minimize(
        _rotation_cost(rays, points),
        Rotation.from_matrix(rotation).as_rotvec(),
        method="BFGS",
        options={"gtol": 1e-14},
    )
    return Rotation.from_rotvec(found.x).as_matrix()


def _local_minima(rays, points, rng, num_starts):
    """Costs of local minima from random rotations (BFGS on the rotation vector), front only."""
    costs = []
    y = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    cost = _rotation_cost(rays, points)
    for rotvec in Rotation.random(num_starts, random_state=rng).as_rotvec():
        found = minimize(cost, rotvec, method="BFGS", options={"gtol": 1e-12})
        rotation = Rotation.from_rotvec(found.x).as_matrix()
        translation = _best_translation(rays, points, rotation)
        front = np.sum(np.sum(y * (points @ rotation.T + translation), axis=1) > 0)
        if 2 * front > len(points):
            costs.append(found.fun)
    return costs


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("num_points", [4, 6, 20])
def test_sqpnp_is_globally_optimal(planar, num_points):
    """The cost at SQPnP's pose is at most that of any minimum found from 40 random starts."""
    rng = np.random.default_rng(100 + num_points + planar)
    for seed in range(6):
        scene = make_scene(seed, num_points=num_points, num_cameras=1, planar=planar)
        rays = _noisy_rays(rng, scene.cams_from_world[0], scene.points_world, 5.0)
        result = sqpnp(rays, scene.points_world)
        assert result.success, result.reason
        ours = _result_cost(rays, scene.points_world, result)
        others = _local_minima(rays, scene.points_world, rng, 40)
        assert others
        assert ours <= min(others) * (1.0 + 1e-9) + 1e-18


def _cv2_sqpnp():
    cv2 = pytest.importorskip("cv2")
    if not hasattr(cv2, "SOLVEPNP_SQPNP"):
        pytest.skip("this OpenCV has no SOLVEPNP_SQPNP")
    return cv2


def _opencv_pose(cv2, rays, points):
    """cv2.solvePnP SQPNP on the same rays, as normalized image points (K = I)."""
    uv = np.ascontiguousarray(rays[:, :2] / rays[:, 2:])
    ok, rvec, tvec = cv2.solvePnP(points, uv, np.eye(3), None, flags=cv2.SOLVEPNP_SQPNP)
    assert ok
    return cv2.Rodrigues(rvec)[0], tvec[:, 0]


@pytest.mark.reference
@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize(("num_points", "noise_px"), [(6, 1.0), (10, 0.5), (100, 0.5), (100, 3.0)])
def test_sqpnp_matches_opencv(planar, num_points, noise_px):
    """The same inputs as cv2.solvePnP SQPNP: never a higher cost, the same global minimum.

    OpenCV stops its SQP once a step is below 1e-5 (squared 1e-10); camgeo polishes the
    chosen minimum to 1e-13, so its cost is at most OpenCV's. Where OpenCV's cost is within
    1e-3 of camgeo's, both reached the one global minimum: OpenCV's pose is within 3e-3 rad
    (its convergence along the flattest direction of the cost), and refined to convergence
    it is camgeo's to 1e-6 rad.
    """
    cv2 = _cv2_sqpnp()
    rng = np.random.default_rng(7 * num_points + planar)
    same = 0
    for seed in range(10):
        scene = make_scene(seed, num_points=num_points, num_cameras=1, planar=planar)
        rays = _noisy_rays(rng, scene.cams_from_world[0], scene.points_world, noise_px)
        result = sqpnp(rays, scene.points_world)
        assert result.success, result.reason
        rotation, translation = _opencv_pose(cv2, rays, scene.points_world)
        ours = _result_cost(rays, scene.points_world, result)
        theirs = _cost(rays, scene.points_world, rotation, translation)
        assert ours <= theirs * (1.0 + 1e-12) + 1e-20
        if theirs <= ours * (1.0 + 1e-3):
            same += 1
            ours_rotation = np.asarray(result.cam_from_world.rotation)
            assert Rotation.from_matrix(rotation.T @ ours_rotation).magnitude() < 3e-3
            polished = _refined_rotation(rays, scene.points_world, rotation)
            assert Rotation.from_matrix(polished.T @ ours_rotation).magnitude() < 1e-6
    assert same >= 8


@pytest.mark.reference
def test_sqpnp_matches_opencv_noise_free():
    cv2 = _cv2_sqpnp()
    for seed in range(10):
        scene = make_scene(seed, num_points=30, num_cameras=1, planar=seed % 2 == 0)
        truth = scene.cams_from_world[0]
        rays = _exact(truth, scene.points_world)
        result = sqpnp(rays, scene.points_world)
        rotation, _ = _opencv_pose(cv2, rays, scene.points_world)
        angle = Rotation.from_matrix(rotation.T @ np.asarray(result.cam_from_world.rotation))
        assert angle.magnitude() < 1e-8
        assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-10


@settings(max_examples=40)
@given(
    seed=st.integers(0, 2**31 - 1),
    num_points=st.integers(5, 40),
    planar=st.booleans(),
    distance=st.floats(2.0, 50.0),
)
def test_sqpnp_property_exact_data(seed, num_points, planar, distance):
    """Noise-free, any pose, any distance: the truth to 1e-8 rad."""
    rng = np.random.default_rng(seed)
    truth = random_pose(rng, translation_scale=0.3)
    points_cam = rng.uniform(-1.0, 1.0, (num_points, 3))
    if planar:
        points_cam[:, 2] = points_cam[:, :2] @ rng.uniform(-0.5, 0.5, 2)
    points_cam[:, 2] += distance
    points_world = np.asarray(truth.inverse().apply(points_cam))
    result = sqpnp(points_cam * rng.uniform(0.1, 10.0, (num_points, 1)), points_world)
    assert result.success, result.reason
    assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-8 * distance


def test_sqpnp_degenerate_inputs_fail_with_a_reason(rng):
    rays = rng.normal(size=(10, 3)) + [0, 0, 5.0]
    collinear = np.outer(np.linspace(-1, 1, 10), [1.0, 2.0, 3.0]) + [0.5, 0.0, 4.0]
    result = sqpnp(rays, collinear)
    assert not result.success and "collinear" in result.reason
    assert result.cam_from_world is None and np.isnan(result.rms_error_rad)
    coincident = np.tile([1.0, 2.0, 3.0], (10, 1))
    result = sqpnp(rays, coincident)
    assert not result.success and "coincident" in result.reason
    result = sqpnp(np.tile([0.1, 0.2, 1.0], (10, 1)), rng.normal(size=(10, 3)))
    assert not result.success and "same direction" in result.reason


def test_sqpnp_never_returns_a_pose_with_most_points_behind():
    """Rays pointing away from their points (negated): the exact fit is behind the camera."""
    for seed in range(10):
        scene = make_scene(seed, num_points=30, num_cameras=1)
        rays = -_exact(scene.cams_from_world[0], scene.points_world)
        result = sqpnp(rays, scene.points_world)
        if result.success:
            depth = np.sum(rays * _exact(result.cam_from_world, scene.points_world), axis=1)
            assert 2 * np.sum(depth > 0) > len(depth)
            assert result.rms_error_rad > 0.01  # not the exact fit behind the camera
        else:
            assert "behind" in result.reason


def test_sqpnp_planar_mirror_is_not_chosen():
    """A planar target fits the mirror pose (behind the camera) as well: the front one wins."""
    for seed in range(10):
        scene = make_scene(seed, num_points=20, num_cameras=1, planar=True)
        truth = scene.cams_from_world[0]
        result = sqpnp(_exact(truth, scene.points_world), scene.points_world)
        assert float(result.cam_from_world.rotation_angle_to(truth)) < 1e-9


def test_sqpnp_rejects_bad_input(rng):
    points = rng.normal(size=(5, 3))
    with pytest.raises(ValueError, match="sqpnp needs at least 3 correspondences; got 2"):
        sqpnp(rng.normal(size=(2, 3)), points[:2])
    with pytest.raises(ValueError, match="rays_cam"):
        sqpnp(rng.normal(size=(5, 2)), points)
    with pytest.raises(ValueError, match="N=4"):
        sqpnp(rng.normal(size=(4, 3)), points)
    rays = rng.normal(size=(5, 3))
    rays[0] = 0.0
    with pytest.raises(ValueError, match="nonzero"):
        sqpnp(rays, points)
    bad = points.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="points_world"):
        sqpnp(rng.normal(size=(5, 3)), bad)
    result = sqpnp(rng.normal(size=(5, 3)), bad, check_finite=False)
    assert not result.success and "NaN" in result.reason


def test_find_camera_pose_with_sqpnp():
    """method="sqpnp": SQPnP on all correspondences, then the refinement."""
    for planar in (False, True):
        scene = make_scene(5, num_points=60, num_cameras=1, noise_px=0.5, planar=planar)
        obs = scene.observations
        camera = create_camera(fx=scene.K[0, 0], image_size=scene.image_size)
        result = find_camera_pose(
            scene.points_world[obs.point_idx], obs.pixels, camera, method="sqpnp"
        )
        assert result.success and result.method == "sqpnp"
        assert float(result.cam_from_world.rotation_angle_to(scene.cams_from_world[0])) < 0.01
        assert result.rms_error_px < 1.0

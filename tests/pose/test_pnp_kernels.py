"""The C++ EPnP, IPPE and DLT (camgeo._core.pose.solve_pnp) held to their NumPy oracle.

The oracle, ``tests/pose/_numpy_solvers.py``, is the solvers' former NumPy code. On many
random problems (general, planar, near-degenerate, noisy, few and many points, wide rays,
points behind) both give the same success, reason and poses to 1e-9, and every failure
reason of the C++ status codes is reached and worded as the oracle words it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from camgeo import Pose
from camgeo.pose import dlt, epnp, ippe, ippe_square, square_corners
from camgeo.testing import random_pose


def _load_oracle():
    """tests/pose/_numpy_solvers.py (the tests are not a package: loaded by its path)."""
    path = Path(__file__).with_name("_numpy_solvers.py")
    spec = importlib.util.spec_from_file_location("_numpy_solvers", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


oracle = _load_oracle()
SOLVERS = {"epnp": (epnp, oracle.epnp), "ippe": (ippe, oracle.ippe), "dlt": (dlt, oracle.dlt)}
# Poses agree to this (radians; relative to the translation's length); so do the errors.
# Four coplanar points leave EPnP's system (8 x 9) with close small singular values:
# there the normal matrix's eigenvectors differ from the SVD's by up to 1e-8.
TOL = 1e-9
TOL_FOUR_COPLANAR = 2e-8


def _assert_same(result, expected, scale=1.0, tol=TOL):
    """The same success, reason, poses (rotation angle, translation distance) and errors."""
    assert result.success == expected.success
    assert result.reason == expected.reason
    if not expected.success:
        assert result.cam_from_world is None and np.isnan(result.rms_error_rad)
        return 0.0
    poses = result.candidates or (result.cam_from_world,)
    expected_poses = expected.candidates or (expected.cam_from_world,)
    assert len(poses) == len(expected_poses)
    assert result.cam_from_world.frames == ("cam", "world")
    worst = 0.0
    for pose, truth in zip(poses, expected_poses, strict=True):
        angle = float(pose.rotation_angle_to(truth))
        distance = float(pose.translation_distance_to(truth)) / scale
        worst = max(worst, angle, distance)
    errors = result.candidate_errors_rad or (result.rms_error_rad,)
    expected_errors = expected.candidate_errors_rad or (expected.rms_error_rad,)
    np.testing.assert_allclose(errors, expected_errors, rtol=1e-7, atol=TOL)
    assert worst < tol, worst
    return worst


def _problem(rng, n, *, planar=False, thickness=0.0, noise=0.0, wide=False, distance=None):
    """Random rays (any length) and world points of one camera, in front of it."""
    cam_from_world = random_pose(rng, translation_scale=0.5)
    spread = rng.uniform(0.3, 3.0)
    points_cam = rng.uniform(-1.0, 1.0, (n, 3)) * spread
    if planar:
        # A tilted plane through the cloud's middle, thickened by `thickness`.
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        points_cam -= np.outer(points_cam @ normal, normal)
        points_cam += np.outer(rng.normal(size=n) * thickness * spread, normal)
    depth = distance if distance is not None else rng.uniform(2.0, 8.0) * spread
    if wide:  # fisheye-like rays, up to about 70 degrees off the axis
        points_cam[:, :2] *= 2.5
    points_cam[:, 2] += depth
    world_from_cam = cam_from_world.inverse()
    points_world = np.asarray(world_from_cam.apply(points_cam))
    rays = points_cam * rng.uniform(0.5, 2.0, (n, 1))
    rays = rays + noise * np.linalg.norm(rays, axis=1, keepdims=True) * rng.normal(size=(n, 3))
    return rays, points_world, float(np.linalg.norm(cam_from_world.translation)) + depth


# Non-planar EPnP on 4 or 5 points is left out: its system (2n x 12) has an exact null space
# of dimension 12 - 2n >= 2, whose basis is the SVD's arbitrary choice, so NumPy and C++
# start from different kernel vectors (test_compiled_epnp_on_four_and_five_points).
CASES = [
    # name, planar, n values
    ("epnp", False, (6, 7, 10, 50, 300)),
    ("epnp", True, (4, 5, 10, 50, 300)),
    ("ippe", True, (4, 5, 10, 50, 300)),
    ("dlt", False, (6, 7, 10, 50, 300)),
]


@pytest.mark.parametrize(("name", "planar", "sizes"), CASES)
@pytest.mark.parametrize("noise", [0.0, 1e-3, 1e-2])
def test_compiled_solver_matches_the_oracle(rng, name, planar, sizes, noise):
    """Random problems, exact and noisy, few and many points, narrow and wide rays."""
    solver, reference = SOLVERS[name]
    worst = 0.0
    for n in sizes:
        for trial in range(12):
            rays, points, scale = _problem(rng, n, planar=planar, noise=noise, wide=trial % 3 == 0)
            tol = TOL_FOUR_COPLANAR if n == 4 else TOL
            result, expected = solver(rays, points), reference(rays, points)
            worst = max(worst, _assert_same(result, expected, scale, tol))


@pytest.mark.parametrize("n", [4, 5])
def test_compiled_epnp_on_four_and_five_points(rng, n):
    """Where the basis of the null space is arbitrary: as often right, errors as small."""
    successes, ratios = [0, 0], []
    for trial in range(150):
        rays, points, _ = _problem(rng, n, noise=1e-3 * (trial % 2), wide=trial % 3 == 0)
        result, expected = epnp(rays, points), oracle.epnp(rays, points)
        successes[0] += result.success
        successes[1] += expected.success
        if result.success and expected.success:
            ratios.append(result.rms_error_rad / max(expected.rms_error_rad, 1e-300))
    assert abs(successes[0] - successes[1]) <= 10
    assert 0.8 < np.median(ratios) < 1.25


@pytest.mark.parametrize("name", ["epnp", "dlt"])
def test_compiled_solver_matches_the_oracle_on_many_points(rng, name):
    solver, reference = SOLVERS[name]
    for noise in (0.0, 2e-3):
        rays, points, scale = _problem(rng, 3000, noise=noise)
        _assert_same(solver(rays, points), reference(rays, points), scale)
    rays, points, scale = _problem(rng, 3000, planar=True, noise=2e-3)
    _assert_same(ippe(rays, points), oracle.ippe(rays, points), scale)


@pytest.mark.parametrize(("name", "planar"), [("epnp", False), ("epnp", True), ("dlt", False)])
@pytest.mark.parametrize("thickness", [1e-3, 1e-6, 1e-8, 1e-10])
def test_compiled_solver_matches_the_oracle_near_a_plane(rng, name, planar, thickness):
    """Nearly planar points: the shape test and the solution agree on either side of 1e-9."""
    solver, reference = SOLVERS[name]
    for _ in range(10):
        rays, points, scale = _problem(rng, 20, planar=True, thickness=thickness, noise=1e-4)
        result, expected = solver(rays, points), reference(rays, points)
        # Nearly planar data are ill-posed for a volume method: the oracle's and the C++'s
        # rounding differ by more than 1e-9 there, so only success and reason are held.
        assert result.success == expected.success and result.reason == expected.reason
        if thickness >= 1e-3 and expected.success:
            _assert_same(result, expected, scale * 1e3)
    for _ in range(5):
        rays, points, _ = _problem(rng, 20, planar=True, thickness=thickness)
        assert ippe(rays, points).reason == oracle.ippe(rays, points).reason


@pytest.mark.parametrize("name", ["epnp", "ippe", "dlt"])
def test_compiled_solver_matches_the_oracle_behind_the_camera(rng, name):
    """Points behind (negated rays) and half behind: the same poses or the same count."""
    solver, reference = SOLVERS[name]
    planar = name == "ippe"
    for n in (8, 30):
        for _ in range(6):
            rays, points, scale = _problem(rng, n, planar=planar, noise=1e-3)
            _assert_same(solver(-rays, points), reference(-rays, points), scale)
            rays[: n // 2] *= -1.0
            _assert_same(solver(rays, points), reference(rays, points), scale)


def test_compiled_ippe_square_matches_the_oracle(rng):
    for trial in range(200):
        side = rng.uniform(0.01, 2.0)
        cam_from_marker = random_pose(rng, max_angle_rad=1.2, translation_scale=0.2 * side)
        cam_from_marker = Pose(
            cam_from_marker.rotation,
            np.asarray(cam_from_marker.translation) + [0.0, 0.0, rng.uniform(2.0, 20.0) * side],
        )
        rays = np.asarray(cam_from_marker.apply(square_corners(side)))
        rays += (trial % 3) * 1e-3 * rng.normal(size=(4, 3)) * np.linalg.norm(rays, axis=1)[:, None]
        scale = float(np.linalg.norm(cam_from_marker.translation))
        _assert_same(ippe_square(rays, side), oracle.ippe_square(rays, side), scale)


def _collinear(rng, n):
    return np.outer(rng.uniform(-1.0, 1.0, n), rng.normal(size=3)) + rng.normal(size=3)


def test_every_failure_reason(rng):
    """Each C++ status reaches its reason, worded as the oracle words it."""
    pose = Pose.from_rvec_tvec([0.1, 0.2, 0.3], [0.0, 0.0, 6.0])
    volume = rng.normal(size=(12, 3))
    plane = np.column_stack([rng.normal(size=(12, 2)), np.zeros(12)])
    line = _collinear(rng, 12)
    same = np.ones((12, 3))
    rays_of = lambda points: np.asarray(pose.apply(points))  # noqa: E731
    one_direction = np.tile([0.1, 0.2, 1.0], (12, 1))
    wrapped = np.vstack([np.eye(3), -np.eye(3), np.eye(3), -np.eye(3)])
    hemisphere = np.vstack([np.tile([0.0, 0.0, 1.0], (11, 1)), [0.0, 0.0, -1.0]])
    hemisphere[:, 0] += np.linspace(0.0, 0.5, 12)
    cases = [
        ("epnp", rays_of(same), same, "the world points are coincident: the pose is not"),
        ("epnp", rays_of(line), line, "the world points are collinear: the pose is not"),
        ("dlt", rays_of(same), same, "the world points are coincident: the DLT needs depth"),
        ("dlt", rays_of(line), line, "the world points are collinear: the DLT needs depth"),
        ("dlt", rays_of(plane), plane, "the world points are coplanar (use ippe or epnp)"),
        ("ippe", rays_of(same), same, "the world points are coincident: IPPE needs a plane"),
        ("ippe", rays_of(line), line, "the world points are collinear: IPPE needs a plane"),
        ("ippe", rays_of(volume), volume, "the world points are not coplanar (use epnp)"),
        ("epnp", one_direction, volume, "every ray has the same direction"),
        ("dlt", one_direction, volume, "the DLT system is rank deficient"),
        ("ippe", one_direction, plane, "the plane-to-image homography is degenerate"),
        ("epnp", -rays_of(volume + [0, 0, 9]), volume + [0, 0, 9], "12 of 12 points lie behind"),
        ("dlt", -rays_of(volume + [0, 0, 9]), volume + [0, 0, 9], "12 of 12 points lie behind"),
        ("ippe", wrapped, plane, "the rays spread over the whole sphere"),
        ("ippe", hemisphere, plane, "the rays spread over more than a hemisphere"),
    ]
    for name, rays, points, reason in cases:
        solver, reference = SOLVERS[name]
        result = solver(rays, points)
        assert not result.success and result.reason.startswith(reason), (name, result.reason)
        _assert_same(result, reference(rays, points))
    # Rank deficient: the six points and the camera centre on one twisted cubic (a
    # one-parameter family of cameras fits them), here t -> (t, t^2, t^3) through the origin.
    t = np.array([-1.5, -0.7, 0.4, 1.1, 1.6, 2.2])
    cubic = np.column_stack([t, t * t, t**3])
    centre_on_cubic = Pose.from_rvec_tvec([0.2, -0.1, 0.05], [0.0, 0.0, 0.0])
    rays = np.asarray(centre_on_cubic.apply(cubic))
    rays *= np.sign(rays[:, 2:])
    result = dlt(rays, cubic)
    assert result.reason == oracle.dlt(rays, cubic).reason
    assert "rank deficient" in result.reason, result.reason
    # A degenerate homography: three of four plane points' rays on one line.
    square = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    rays = rays_of(square)
    rays[2] = rays[0] + 2.0 * (rays[1] - rays[0])  # collinear images, points not collinear
    square[2] = [1.0, 1.0, 0.0]
    result = ippe(rays, square)
    assert result.reason == oracle.ippe(rays, square).reason
    assert result.reason == "the plane-to-image homography is degenerate"
    # ippe_square: three corners' images on one line.
    rays = np.asarray(pose.apply(square_corners(0.2)))
    rays[2] = 2.0 * rays[1] - rays[0]
    result = ippe_square(rays, 0.2)
    assert result.reason == oracle.ippe_square(rays, 0.2).reason
    assert "three of them on one line" in result.reason


def test_plane_frame_signs_are_canonical(rng):
    """The frame EPnP's control points come from does not depend on the SVD's signs."""
    from camgeo.pose.solvers._common import plane_frame

    for _ in range(20):
        points = rng.normal(size=(15, 3)) * [3.0, 2.0, 1.0]
        _, axes, _ = plane_frame(points)
        for j in range(2):
            assert axes[j, np.argmax(np.abs(axes[j]))] > 0
        np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(axes) > 0

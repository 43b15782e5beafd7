"""bundle_adjust: ground truth, the compiled kernel, fixing, gauge, losses, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from camgeo import _compiled
from camgeo.alignment import align_points
from camgeo.camera.camera import Camera
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.reconstruction._bundle_problem import _generic_reprojection, _kernel_params
from camgeo.reconstruction.bundle import bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene

kernels = _compiled.core("reconstruction")


@pytest.fixture(scope="module")
def scene():
    return make_bundle_scene(3, num_cameras=6, num_points=150)


def _cost_at(cameras, points, observations):
    total = 0.0
    for i, camera in enumerate(cameras):
        point_idx, pixels = observations.for_image(i)
        projected, _ = camera.project(points[point_idx])
        total += 0.5 * float(np.sum((projected - pixels) ** 2))
    return total


def test_bundle_adjust_recovers_ground_truth(scene):
    result = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations)
    assert result.success, result.reason
    assert result.final_cost < result.initial_cost
    # At the noise floor: no higher than the cost of the truth, and 2 cost / dof ~ sigma^2.
    truth_cost = _cost_at(scene.cameras_true, scene.points_true, scene.observations)
    assert result.final_cost <= truth_cost
    m = len(scene.observations)
    dof = 2 * m - (6 * 6 + 3 * 150 - 7)
    assert 2 * result.final_cost / dof == pytest.approx(scene.noise_px**2, rel=0.2)
    assert result.final_rms_px < 0.75 < result.initial_rms_px
    # Points and camera centres after a similarity alignment: within the noise.
    alignment = align_points(result.points_world, scene.points_true)
    assert alignment.rms_error < 0.01
    centres = np.stack([c.center_world for c in result.cameras])
    true_centres = np.stack([c.center_world for c in scene.cameras_true])
    moved = alignment.apply(centres)
    assert np.max(np.linalg.norm(moved - true_centres, axis=1)) < 0.03
    assert result.residuals.shape == (m, 2)
    assert result.used.all()
    np.testing.assert_allclose(0.5 * np.sum(result.residuals**2), result.final_cost, rtol=1e-9)


def test_bundle_adjust_dense_and_schur_agree(scene):
    schur = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations)
    dense = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, linear_solver="dense"
    )
    assert schur.final_cost == pytest.approx(dense.final_cost, rel=1e-9)
    np.testing.assert_allclose(schur.points_world, dense.points_world, atol=1e-7)


def _random_problem(rng, num_distortion):
    coefficients = np.zeros(num_distortion)
    if num_distortion:
        coefficients[:] = 0.01 * rng.standard_normal(num_distortion)
        coefficients[0] = -0.1
    model = PinholeModel.from_intrinsics(520.0, 510.0, 320.0, 240.0, coefficients)
    poses = Pose.exp(
        np.concatenate([0.2 * rng.standard_normal((3, 3)), 0.1 * rng.standard_normal((3, 3))], -1)
    )
    points = rng.uniform(-0.5, 0.5, (10, 3)) + [0.0, 0.0, 4.0]
    point_idx = np.tile(np.arange(10), 3)
    image_idx = np.repeat(np.arange(3), 10)
    pixels = rng.uniform(0, 600, (30, 2))
    return model, poses, points, point_idx, image_idx, pixels


@pytest.mark.parametrize("num_distortion", [0, 4, 8, 12])
def test_kernel_matches_the_models_jacobians(num_distortion):
    rng = np.random.default_rng(num_distortion)
    model, poses, points, point_idx, image_idx, pixels = _random_problem(rng, num_distortion)
    params = np.tile(np.asarray(model.params), (3, 1))
    rotations, translations = np.asarray(poses.rotation), np.asarray(poses.translation)
    refined = np.arange(model.num_params)
    m, k = len(point_idx), len(refined)
    out = [np.empty((m, 2)), np.empty((m, 2, 6)), np.empty((m, 2, 3)), np.empty((m, 2, k))]
    kernels.pinhole_reprojection(
        points, rotations, translations, _kernel_params(params), point_idx, image_idx, pixels,
        refined, *out,
    )  # fmt: skip
    residuals, d_pose, d_point, d_params, valid = _generic_reprojection(
        model, params, rotations, translations, points, image_idx, point_idx, pixels
    )
    assert valid.all()
    np.testing.assert_allclose(out[0], residuals, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(out[1], d_pose, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(out[2], d_point, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(out[3], d_params, rtol=1e-10, atol=1e-8)
    only = np.empty((m, 2))
    kernels.pinhole_residuals(
        points, rotations, translations, _kernel_params(params), point_idx, image_idx, pixels, only
    )
    np.testing.assert_allclose(only, residuals, rtol=1e-12, atol=1e-9)


def test_kernel_jacobians_match_central_differences():
    rng = np.random.default_rng(7)
    model, poses, points, point_idx, image_idx, pixels = _random_problem(rng, 4)
    params = np.tile(np.asarray(model.params), (3, 1))
    params[:, 1] = params[:, 0]  # a tied focal length
    refined = np.array([kernels.TIED_F, 2, 4, 5])
    m = len(point_idx)

    def run(rotations, translations, points, params):
        out = [np.empty((m, 2)), np.empty((m, 2, 6)), np.empty((m, 2, 3)), np.empty((m, 2, 4))]
        kernels.pinhole_reprojection(
            points, rotations, translations, _kernel_params(params), point_idx, image_idx,
            pixels, refined, *out,
        )  # fmt: skip
        return out

    rotations, translations = np.asarray(poses.rotation), np.asarray(poses.translation)
    _, d_pose, d_point, d_intrinsics = run(rotations, translations, points, params)
    h = 1e-6
    for e in range(6):
        delta = np.zeros((3, 6))
        delta[:, e] = h
        plus, minus = Pose.exp(delta) @ poses, Pose.exp(-delta) @ poses
        r_plus = run(np.asarray(plus.rotation), np.asarray(plus.translation), points, params)[0]
        r_minus = run(np.asarray(minus.rotation), np.asarray(minus.translation), points, params)[0]
        np.testing.assert_allclose(
            (r_plus - r_minus) / (2 * h), d_pose[:, :, e], rtol=1e-5, atol=1e-4
        )
    for e in range(3):
        step = np.zeros(3)
        step[e] = h
        r_plus = run(rotations, translations, points + step, params)[0]
        r_minus = run(rotations, translations, points - step, params)[0]
        np.testing.assert_allclose(
            (r_plus - r_minus) / (2 * h), d_point[:, :, e], rtol=1e-5, atol=1e-4
        )
    for c, column in enumerate(refined):
        columns = [0, 1] if column == kernels.TIED_F else [column]
        scale = 1e-3 if column in (kernels.TIED_F, 2) else 1e-7
        up, down = params.copy(), params.copy()
        up[:, columns] += scale
        down[:, columns] -= scale
        r_plus = run(rotations, translations, points, up)[0]
        r_minus = run(rotations, translations, points, down)[0]
        np.testing.assert_allclose(
            (r_plus - r_minus) / (2 * scale), d_intrinsics[:, :, c], rtol=1e-5, atol=1e-4
        )


def test_bundle_adjust_fixes_cameras_and_points(scene):
    result = bundle_adjust(
        scene.cameras_start,
        scene.points_start,
        scene.observations,
        fixed_cameras=[0, 2],
        fixed_points=np.arange(150) < 2,
    )
    assert result.success
    assert result.gauge == "none"
    for i in (0, 2):
        assert np.array_equal(
            result.cameras[i].cam_from_world.matrix(),
            scene.cameras_start[i].cam_from_world.matrix(),
        )
    assert np.array_equal(result.points_world[:2], scene.points_start[:2])
    assert not np.array_equal(result.points_world[2:], scene.points_start[2:])


def test_bundle_adjust_fixes_the_gauge(scene):
    result = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations)
    assert result.gauge.startswith("camera 0 fixed")
    assert "scale" in result.gauge
    assert np.array_equal(
        result.cameras[0].cam_from_world.matrix(), scene.cameras_start[0].cam_from_world.matrix()
    )
    # With the gauge fixed the Hessian is regular: the dense covariance has full rank.
    dense = result.solver_result.covariance(residual_variance=1.0)
    assert dense.num_gauge_freedoms == 0
    free = bundle_adjust(scene.cameras_start, scene.points_start, scene.observations, gauge="none")
    assert free.gauge == "none"
    assert free.final_cost == pytest.approx(result.final_cost, rel=1e-6)


def test_bundle_adjust_fixes_only_the_scale_next_to_one_fixed_camera(scene):
    result = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, fixed_cameras=[2]
    )
    assert result.gauge.startswith("translation step") and "scale" in result.gauge
    assert result.solver_result.covariance(residual_variance=1.0).num_gauge_freedoms == 0
    one_point = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, fixed_points=[0]
    )
    assert one_point.gauge.startswith("none")
    assert one_point.final_cost == pytest.approx(result.final_cost, rel=1e-6)


def test_bundle_adjust_covariance_matches_the_dense_inverse(scene):
    result = bundle_adjust(
        scene.cameras_start,
        scene.points_start,
        scene.observations,
        covariance={"cameras": [1, 4], "points": [0, 7]},
        residual_variance=0.25,
    )
    covariance = result.covariance
    assert covariance.success
    dense = result.solver_result.covariance(
        {"cam_from_world": [1, 4], "points_world": [0, 7]}, residual_variance=0.25
    )
    np.testing.assert_allclose(
        covariance.cameras[1], dense.block("cam_from_world", 4), rtol=1e-6, atol=1e-14
    )
    np.testing.assert_allclose(
        covariance.points[1], dense.block("points_world", 7), rtol=1e-6, atol=1e-14
    )
    everything = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, covariance=True
    )
    assert everything.covariance.cameras.shape == (6, 6, 6)
    assert np.all(everything.covariance.cameras[0] == 0)  # the gauge camera is fixed


def test_bundle_adjust_refuses_a_covariance_too_large(scene, monkeypatch):
    from camgeo.reconstruction import bundle

    monkeypatch.setattr(bundle, "COVARIANCE_LIMIT", 10)
    result = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, covariance=True
    )
    assert result.success
    assert not result.covariance.success
    assert "COVARIANCE_LIMIT" in result.covariance.reason


def test_bundle_adjust_robust_loss_resists_outliers():
    scene = make_bundle_scene(5, num_cameras=6, num_points=150)
    rng = np.random.default_rng(1)
    pixels = scene.observations.pixels.copy()
    outliers = rng.random(len(pixels)) < 0.05
    pixels[outliers] += rng.uniform(-40, 40, (outliers.sum(), 2))
    observations = Observations(scene.observations.point_idx, scene.observations.image_idx, pixels)
    errors = {}
    for loss in ("linear", "cauchy"):
        result = bundle_adjust(
            scene.cameras_start, scene.points_start, observations, loss=loss, loss_scale=1.0
        )
        errors[loss] = align_points(result.points_world, scene.points_true).rms_error
    assert errors["cauchy"] < 0.5 * errors["linear"]


def test_bundle_adjust_refines_a_tied_focal_length():
    scene = make_bundle_scene(
        11, num_cameras=6, num_points=200, intrinsics_noise=0.03, distortion=(0.0, 0.0, 0.0, 0.0)
    )
    assert scene.cameras_start[0].model.fx != scene.cameras_true[0].model.fx
    result = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, refine_intrinsics=("f",)
    )
    assert result.success
    fx = [float(c.model.fx) for c in result.cameras]
    fy = [float(c.model.fy) for c in result.cameras]
    assert fx == fy and len(set(fx)) == 1  # shared: the cameras start identical
    assert fx[0] == pytest.approx(500.0, rel=0.01)
    per_camera = bundle_adjust(
        scene.cameras_start,
        scene.points_start,
        scene.observations,
        refine_intrinsics=("f", "k1"),
        intrinsics_groups="per_camera",
    )
    assert per_camera.success
    assert len({float(c.model.fx) for c in per_camera.cameras}) == 6
    assert all(float(c.model.fx) == float(c.model.fy) for c in per_camera.cameras)
    assert per_camera.final_cost <= result.final_cost


def test_bundle_adjust_with_a_fisheye_model():
    scene = make_bundle_scene(2, num_cameras=5, num_points=80, noise_px=0.0)
    model = KannalaBrandtModel([400.0, 400.0, 319.5, 239.5, 0.01, -0.002, 0.0, 0.0])
    cameras_true = [Camera(model, c.cam_from_world, c.image_size) for c in scene.cameras_true]
    cameras_start = [Camera(model, c.cam_from_world, c.image_size) for c in scene.cameras_start]
    obs = scene.observations
    pixels = np.empty_like(obs.pixels)
    for i, camera in enumerate(cameras_true):
        rows = np.flatnonzero(obs.image_idx == i)
        pixels[rows] = camera.project(scene.points_true[obs.point_idx[rows]])[0]
    observations = Observations(obs.point_idx, obs.image_idx, pixels)
    result = bundle_adjust(
        cameras_start, scene.points_start, observations, refine_intrinsics=("fx", "fy", "k1")
    )
    assert result.success
    assert result.final_rms_px < 1e-4
    assert float(result.cameras[0].model.params[4]) == pytest.approx(0.01, abs=1e-5)


def test_bundle_adjust_says_when_it_did_not_converge(scene):
    result = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, max_iterations=1
    )
    assert not result.success
    assert "maximum iterations" in result.reason
    assert result.final_cost <= result.initial_cost


def test_bundle_adjust_shows_progress(scene):
    records = []
    result = bundle_adjust(
        scene.cameras_start, scene.points_start, scene.observations, progress=records.append
    )
    assert len(records) == result.num_iterations
    assert records[-1].cost == pytest.approx(result.final_cost)


def test_bundle_adjust_leaves_out_points_seen_once_and_idle_cameras(scene):
    obs = scene.observations
    keep = ~((obs.point_idx == 3) & (obs.image_idx != obs.image_idx[obs.point_idx == 3][0]))
    keep &= obs.image_idx != 5
    observations = obs.subset(keep)
    with pytest.warns(UserWarning) as record:
        result = bundle_adjust(scene.cameras_start, scene.points_start, observations)
    messages = " ".join(str(w.message) for w in record)
    assert "fewer than two" in messages and "without observations" in messages
    assert 3 in result.excluded_points
    assert result.excluded_cameras.tolist() == [5]
    assert np.array_equal(result.points_world[3], scene.points_start[3])
    assert np.array_equal(
        result.cameras[5].cam_from_world.matrix(), scene.cameras_start[5].cam_from_world.matrix()
    )
    assert not result.used[observations.point_idx == 3].any()
    assert result.success


def test_bundle_adjust_masks_points_behind_a_camera(scene):
    points = scene.points_start.copy()
    obs = scene.observations
    camera = scene.cameras_start[1]
    # Move point 4 behind camera 1 (mirror it through the camera centre).
    centre = np.asarray(camera.center_world)
    points[4] = centre - (points[4] - centre)
    assert obs.for_point(4)[0].tolist().count(1) == 1
    with pytest.warns(UserWarning, match="behind"):
        result = bundle_adjust(scene.cameras_start, points, obs)
    masked = result.masked_observations
    assert len(masked) >= 1
    assert all(obs.point_idx[k] == 4 for k in masked)
    assert (obs.image_idx[masked] == 1).any()
    assert not result.used[masked].any()


def test_bundle_adjust_rejects_unknown_cameras_and_points(scene):
    obs = scene.observations
    with pytest.raises(ValueError, match="image_idx"):
        bundle_adjust(scene.cameras_start[:3], scene.points_start, obs)
    with pytest.raises(ValueError, match="point_idx"):
        bundle_adjust(scene.cameras_start, scene.points_start[:100], obs)


def test_bundle_adjust_refuses_observation_counts_that_disagree():
    """Issue 14: Observations(num_points=25, num_images=5) for 20 points and 3 cameras passed."""
    small = make_bundle_scene(3, num_cameras=3, num_points=20, max_views=None)
    obs = small.observations
    declared = Observations(obs.point_idx, obs.image_idx, obs.pixels, num_points=25, num_images=3)
    with pytest.raises(
        ValueError, match="observations.num_points=25 but points_world has 20 points"
    ):
        bundle_adjust(small.cameras_start, small.points_start, declared)
    declared = Observations(obs.point_idx, obs.image_idx, obs.pixels, num_points=20, num_images=5)
    with pytest.raises(ValueError, match="observations.num_images=5 but cameras has 3 cameras"):
        bundle_adjust(small.cameras_start, small.points_start, declared)
    # An inferred count (max index + 1) may fall short: the last point is simply not observed.
    seen = obs.point_idx < 19
    inferred = Observations(obs.point_idx[seen], obs.image_idx[seen], obs.pixels[seen])
    assert inferred.num_points == 19
    with pytest.warns(UserWarning, match="left out"):
        assert bundle_adjust(small.cameras_start, small.points_start, inferred).success


def test_bundle_adjust_rejects_non_finite_and_bad_shapes(scene):
    obs = scene.observations
    points = scene.points_start.copy()
    points[0, 1] = np.nan
    with pytest.raises(ValueError, match="points_world"):
        bundle_adjust(scene.cameras_start, points, obs)
    with pytest.raises(ValueError, match="points_world"):
        bundle_adjust(scene.cameras_start, scene.points_start[:, :2], obs)
    with pytest.raises(TypeError, match="observations"):
        bundle_adjust(scene.cameras_start, scene.points_start, obs.pixels)


def test_bundle_adjust_rejects_bad_options(scene):
    args = (scene.cameras_start, scene.points_start, scene.observations)
    with pytest.raises(ValueError, match="refine_intrinsics"):
        bundle_adjust(*args, refine_intrinsics=("focal",))
    with pytest.raises(ValueError, match="refine_intrinsics"):
        bundle_adjust(*args, refine_intrinsics=("f", "fx"))
    with pytest.raises(ValueError, match="fixed_cameras"):
        bundle_adjust(*args, fixed_cameras=[10])
    with pytest.raises(ValueError, match="intrinsics_groups"):
        bundle_adjust(*args, intrinsics_groups=[0, 1])
    with pytest.raises(ValueError, match="gauge"):
        bundle_adjust(*args, gauge="first")
    cameras = list(scene.cameras_start)
    params = np.asarray(cameras[0].model.params).copy()
    params[1] += 1.0
    cameras[0] = Camera(cameras[0].model.with_params(params), cameras[0].cam_from_world)
    with pytest.raises(ValueError, match="fx == fy"):
        bundle_adjust(cameras, scene.points_start, scene.observations, refine_intrinsics=("f",))
    with pytest.raises(ValueError, match="same refined"):
        bundle_adjust(
            cameras, scene.points_start, scene.observations, refine_intrinsics=("fy",),
            intrinsics_groups="shared",
        )  # fmt: skip


def test_bundle_adjust_takes_a_batched_camera(scene):
    model = scene.cameras_start[0].model
    poses = Pose.stack([c.cam_from_world for c in scene.cameras_start])
    batched = Camera(model, poses, scene.cameras_start[0].image_size)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = bundle_adjust(batched, scene.points_start, scene.observations)
    assert result.success and len(result.cameras) == 6


def test_kernel_does_not_depend_on_the_thread_count():
    """Observations split across threads (above 8,192 per thread): the same bits on 1 and 2."""
    import camgeo

    rng = np.random.default_rng(11)
    model, poses, points, _, _, _ = _random_problem(rng, 8)
    m = 40_000
    point_idx = rng.integers(0, len(points), m)
    image_idx = rng.integers(0, 3, m)
    pixels = rng.uniform(0, 600, (m, 2))
    params = _kernel_params(np.tile(np.asarray(model.params), (3, 1)))
    rotations, translations = np.asarray(poses.rotation), np.asarray(poses.translation)
    refined = np.array([kernels.TIED_F, 2, 4, 5, 8])
    previous = camgeo.get_num_threads()
    runs = []
    try:
        for count in (1, 2):
            camgeo.set_num_threads(count)
            out = [np.empty((m, 2)), np.empty((m, 2, 6)), np.empty((m, 2, 3)), np.empty((m, 2, 5))]
            kernels.pinhole_reprojection(
                points, rotations, translations, params, point_idx, image_idx, pixels, refined,
                *out,
            )  # fmt: skip
            depths = np.empty(m)
            kernels.pinhole_residuals_and_depths(
                points, rotations, translations, params, point_idx, image_idx, pixels,
                residuals := np.empty((m, 2)), depths,
            )  # fmt: skip
            runs.append([*out, residuals, depths])
    finally:
        camgeo.set_num_threads(previous)
    for one, two in zip(*runs, strict=True):
        np.testing.assert_array_equal(one, two)
    np.testing.assert_allclose(runs[0][4], runs[0][0], rtol=1e-12, atol=1e-9)

"""triangulate_points: ground truth for every method and model, noise, checks, covariance."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camgeo import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import Pose, so3
from camgeo.observations import Observations
from camgeo.testing import make_scene
from camgeo.testing.cameras import (
    example_fisheye_lens,
    random_fisheye_model,
    random_pinhole_model,
)
from camgeo.testing.strategies import rotvecs
from camgeo.triangulation import REASONS, TriangulationResult, triangulate_points

METHODS = ["linear", "midpoint", "optimal"]


def _model(kind, seed=0):
    if kind == "pinhole":
        return PinholeModel.from_K([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]), (640, 480)
    if kind == "distorted":
        return random_pinhole_model(seed, num_distortion=8)
    return random_fisheye_model(seed)


def _scene(seed, kind="pinhole", *, num_points=60, num_cameras=2, noise_px=0.0):
    """Points and poses of make_scene, observed through ``kind``'s model inside its image."""
    scene = make_scene(seed, num_points=num_points, num_cameras=num_cameras)
    model, (width, height) = _model(kind, seed)
    cameras = [Camera(model, scene.cams_from_world[i]) for i in range(num_cameras)]
    rng = np.random.default_rng(seed + 1)
    point_idx, image_idx, pixels = [], [], []
    for i, camera in enumerate(cameras):
        uv, valid = camera.project(scene.points_world)
        inside = valid & (uv[:, 0] > 0) & (uv[:, 0] < width - 1) & (uv[:, 1] > 0)
        inside &= uv[:, 1] < height - 1
        seen = np.flatnonzero(inside)
        point_idx.append(seen)
        image_idx.append(np.full(seen.size, i))
        pixels.append(uv[seen] + noise_px * rng.standard_normal((seen.size, 2)))
    obs = Observations(
        np.concatenate(point_idx), np.concatenate(image_idx), np.concatenate(pixels),
        num_points=num_points, num_images=num_cameras,
    )  # fmt: skip
    return scene.points_world, cameras, obs


def _seen_twice(result, obs):
    return obs.track_lengths() >= 2


@pytest.mark.parametrize("kind", ["pinhole", "distorted", "fisheye"])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("num_cameras", [2, 4])
def test_triangulate_points_recovers_ground_truth(kind, method, num_cameras):
    points, cameras, obs = _scene(3, kind, num_cameras=num_cameras)
    result = triangulate_points(cameras, obs, method=method)
    seen = _seen_twice(result, obs)
    assert seen.sum() > 40
    assert result.valid.tolist() == seen.tolist()
    assert np.abs(result.points_world[seen] - points[seen]).max() < 1e-8
    assert result.reprojection_error_px[seen].max() < 1e-6
    assert np.isnan(result.points_world[~seen]).all()
    assert result.num_views.tolist() == obs.track_lengths().tolist()
    assert result.in_front[seen].all() and (result.triangulation_angle_deg[seen] > 1).all()
    refined = triangulate_points(cameras, obs, method=method, refine=True)
    assert np.abs(refined.points_world[seen] - points[seen]).max() < 1e-8


def test_triangulate_points_shapes_and_batched_cameras():
    points, cameras, obs = _scene(1, num_cameras=3)
    batched = Camera(cameras[0].model, Pose.stack([camera.cam_from_world for camera in cameras]))
    a = triangulate_points(cameras, obs)
    b = triangulate_points(batched, obs)
    assert isinstance(a, TriangulationResult)
    assert a.points_world.shape == (60, 3) and a.valid.shape == (60,) and a.covariance is None
    assert a.status.dtype == np.int8 and a.num_views.dtype == np.int64
    np.testing.assert_array_equal(a.points_world, b.points_world)
    text = repr(a)
    assert text.startswith("TriangulationResult(success, method='linear', refined=False, valid=")


@pytest.mark.torch
def test_triangulate_points_takes_torch_cameras():
    torch = pytest.importorskip("torch")
    points, cameras, obs = _scene(2, "distorted", num_cameras=3, noise_px=0.5)
    as_torch = [
        Camera(
            c.model.with_params(torch.tensor(np.asarray(c.model.params))),
            Pose(*(torch.tensor(np.asarray(v)) for v in (c.cam_from_world.rotation,
                                                        c.cam_from_world.translation))),
        )
        for c in cameras
    ]  # fmt: skip
    a = triangulate_points(cameras, obs, refine=True, covariance_sigma_px=0.5)
    b = triangulate_points(as_torch, obs, refine=True, covariance_sigma_px=0.5)
    assert isinstance(b.points_world, np.ndarray) and b.points_world.dtype == np.float64
    np.testing.assert_allclose(b.points_world, a.points_world, atol=1e-12)
    np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-9)


def _svd_dlt(cameras, obs, point):
    """The homogeneous DLT of one point by SVD, in the kernel's normalized frame."""
    rows, centres = [], []
    for k in np.flatnonzero(obs.point_idx == point):
        camera = cameras[obs.image_idx[k]]
        ray = camera.model.unproject(obs.pixels[k][None])[0][0]
        rotation = np.asarray(camera.cam_from_world.rotation)
        centres.append(-rotation.T @ np.asarray(camera.cam_from_world.translation))
        rows.append((ray, rotation))
    centres = np.array(centres)
    centroid = centres.mean(axis=0)
    scale = np.sqrt(np.mean(np.sum((centres - centroid) ** 2, axis=1)))
    blocks = []
    for (ray, rotation), centre in zip(rows, centres, strict=True):
        projection = np.hstack([rotation, (rotation @ (centroid - centre) / scale)[:, None]])
        blocks.append((np.eye(3) - np.outer(ray, ray)) @ projection)
    h = np.linalg.svd(np.vstack(blocks))[2][-1]
    return centroid + scale * h[:3] / h[3]


def test_linear_is_the_homogeneous_dlt():
    """The closed-form eigenvector (Newton on the secular equation) equals an SVD."""
    points, cameras, obs = _scene(5, "distorted", num_points=30, num_cameras=4, noise_px=3.0)
    result = triangulate_points(cameras, obs)
    for point in np.flatnonzero(result.valid)[:15]:
        expected = _svd_dlt(cameras, obs, point)
        assert np.linalg.norm(result.points_world[point] - expected) < 1e-9 * np.linalg.norm(
            expected
        )


def test_midpoint_is_the_point_nearest_to_the_rays():
    points, cameras, obs = _scene(6, num_points=20, num_cameras=3, noise_px=2.0)
    result = triangulate_points(cameras, obs, method="midpoint")
    for point in np.flatnonzero(result.valid):
        lhs, rhs = np.zeros((3, 3)), np.zeros(3)
        for k in np.flatnonzero(obs.point_idx == point):
            camera = cameras[obs.image_idx[k]]
            origin, direction = (
                np.asarray(v)[0] for v in camera.backproject(obs.pixels[k][None])[:2]
            )
            projector = np.eye(3) - np.outer(direction, direction)
            lhs += projector
            rhs += projector @ origin
        np.testing.assert_allclose(
            result.points_world[point], np.linalg.solve(lhs, rhs), atol=1e-10
        )


def test_refinement_and_optimal_beat_linear_at_half_a_pixel():
    points, cameras, obs = _scene(7, num_points=1500, noise_px=0.5)
    linear = triangulate_points(cameras, obs)
    optimal = triangulate_points(cameras, obs, method="optimal")
    refined = triangulate_points(cameras, obs, refine=True)
    ok = linear.valid & optimal.valid & refined.valid
    assert ok.sum() > 1000
    # Refinement never ends worse than its start; both optimize the same pixel error.
    assert np.all(refined.reprojection_error_px[ok] <= linear.reprojection_error_px[ok] + 1e-12)
    assert refined.reprojection_error_px[ok].mean() < linear.reprojection_error_px[ok].mean()
    # niter2 is the two-view optimum of an undistorted pinhole camera: refinement agrees.
    np.testing.assert_allclose(optimal.points_world[ok], refined.points_world[ok], atol=1e-7)
    error = {name: np.linalg.norm(r.points_world[ok] - points[ok], axis=1).mean()
             for name, r in (("linear", linear), ("refined", refined))}  # fmt: skip
    assert error["refined"] < error["linear"]


def test_optimal_falls_back_to_linear_beyond_two_views():
    points, cameras, obs = _scene(8, num_points=40, num_cameras=3, noise_px=0.5)
    optimal = triangulate_points(cameras, obs, method="optimal")
    linear = triangulate_points(cameras, obs)
    three = obs.track_lengths() == 3
    assert three.sum() > 20
    np.testing.assert_array_equal(optimal.points_world[three], linear.points_world[three])


def test_optimal_falls_back_to_linear_for_rays_beyond_90_degrees():
    model, _ = example_fisheye_lens()
    cameras = [Camera(model), Camera(model, Pose(np.eye(3), [0.0, -0.5, 0.0]))]
    points = np.array([[4.9, 0.3, -0.8], [0.4, 0.2, 5.0]])  # 100 degrees off the axis; ahead
    rng = np.random.default_rng(15)
    pixels = [np.asarray(c.project(points)[0]) + rng.normal(0, 0.5, (2, 2)) for c in cameras]
    obs = Observations([0, 1, 0, 1], [0, 0, 1, 1], np.concatenate(pixels))
    optimal = triangulate_points(cameras, obs, method="optimal")
    linear = triangulate_points(cameras, obs)
    assert optimal.valid.all()
    np.testing.assert_array_equal(optimal.points_world[0], linear.points_world[0])
    assert np.linalg.norm(optimal.points_world[1] - linear.points_world[1]) > 1e-9


def test_refinement_works_through_distortion_and_fisheye():
    for kind in ("distorted", "fisheye"):
        points, cameras, obs = _scene(9, kind, num_points=200, num_cameras=3, noise_px=0.5)
        linear = triangulate_points(cameras, obs, method="optimal")
        refined = triangulate_points(cameras, obs, refine=True)
        ok = linear.valid & refined.valid
        assert np.all(refined.reprojection_error_px[ok] <= linear.reprojection_error_px[ok] + 1e-12)
        assert refined.num_iterations >= 1


@pytest.mark.reference
def test_linear_agrees_with_opencv_triangulate_points():
    cv2 = pytest.importorskip("cv2")
    for noise, tolerance in ((0.0, 1e-9), (0.5, None)):
        points, cameras, obs = _scene(10, num_points=300, noise_px=noise)
        result = triangulate_points(cameras, obs)
        both = result.valid
        k = np.asarray(cameras[0].model.K)
        projections = [
            k @ np.hstack([np.asarray(c.cam_from_world.rotation),
                           np.asarray(c.cam_from_world.translation)[:, None]])
            for c in cameras
        ]  # fmt: skip
        pixels = []
        for i in range(2):
            at = {p: k_ for k_, p in enumerate(obs.point_idx) if obs.image_idx[k_] == i}
            pixels.append(np.array([obs.pixels[at[p]] for p in np.flatnonzero(both)]).T)
        h = cv2.triangulatePoints(projections[0], projections[1], pixels[0], pixels[1])
        theirs = (h[:3] / h[3]).T
        ours = result.points_world[both]
        if tolerance is not None:
            assert np.abs(ours - theirs).max() < tolerance
        else:
            # The same equations, weighted slightly differently: closer to each other
            # than to the truth.
            apart = np.linalg.norm(ours - theirs, axis=1)
            off = np.linalg.norm(theirs - points[both], axis=1)
            assert np.median(apart) < 0.2 * np.median(off)
            error_ours = np.linalg.norm(ours - points[both], axis=1).mean()
            assert error_ours < 1.05 * off.mean()


def _two_cameras():
    model, _ = _model("pinhole")
    return [Camera(model), Camera(model, Pose(np.eye(3), [-1.0, 0.0, 0.0]))]


def _pixels_of(point, cameras):
    """Perspective pixels of ``point`` by the bare formula (also for points behind)."""
    k = np.asarray(cameras[0].model.K)
    out = []
    for camera in cameras:
        p = np.asarray(camera.cam_from_world.apply(point[None]))[0]
        out.append((k @ (p / p[2]))[:2])
    return out


def test_cheirality_flags_points_behind_the_cameras():
    cameras = _two_cameras()
    front = _pixels_of(np.array([0.3, 0.1, 4.0]), cameras)
    behind = _pixels_of(np.array([0.3, 0.1, -4.0]), cameras)  # the rays' lines meet behind
    obs = Observations([0, 0, 1, 1], [0, 1, 0, 1], front + behind)
    for method in METHODS:
        result = triangulate_points(cameras, obs, method=method)
        assert result.in_front.tolist() == [True, False]
        assert result.valid.tolist() == [True, False]
        assert result.reasons.tolist() == ["ok", "behind camera"]
        np.testing.assert_allclose(result.points_world[1], [0.3, 0.1, -4.0], atol=1e-9)


def test_too_few_views_and_degenerate_geometry_are_statuses():
    cameras = _two_cameras() + [Camera(_model("pinhole")[0], Pose(np.eye(3), [-1.0, 0.0, 0.0]))]
    good = _pixels_of(np.array([0.2, -0.1, 5.0]), cameras[:2])
    same = [np.array([300.0, 200.0])] * 2
    # 0: ok; 1: seen once; 2: parallel rays (the same pixel under a pure translation: at
    # infinity); 3: zero baseline (cameras 1 and 2 share their centre); 4: never seen.
    obs = Observations(
        [0, 0, 1, 2, 2, 3, 3], [0, 1, 0, 0, 1, 1, 2],
        [good[0], good[1], good[0], same[0], same[1], good[1], good[1] + 3.0],
        num_points=5, num_images=3,
    )  # fmt: skip
    for method in METHODS:
        result = triangulate_points(cameras, obs, method=method, refine=True)
        assert result.reasons.tolist() == [
            "ok",
            "too few views",
            "degenerate",
            "degenerate",
            "too few views",
        ]
        assert result.num_views.tolist() == [2, 1, 2, 2, 0]
        assert np.isnan(result.points_world[1:]).all()
        assert np.isnan(result.reprojection_error_px[1:]).all()
        assert result.reason_counts == {"ok": 1, "too few views": 2, "degenerate": 2}
        assert "invalid: too few views=2, degenerate=2" in repr(result)


def test_pixels_the_lens_cannot_unproject_are_not_used():
    model = PinholeModel.from_intrinsics(500.0, 500.0, 319.5, 239.5, [0.5, 0.0, 0.0, 0.0, -2.0])
    folds = float(model.max_distorted_radius) * 500.0 * 1.5  # beyond the fold: no ray
    cameras = [Camera(model), Camera(model, Pose(np.eye(3), [-1.0, 0.0, 0.0]))]
    point = np.array([0.1, 0.05, 5.0])
    pixels = [np.asarray(c.project(point[None])[0][0]) for c in cameras]
    obs = Observations([0, 0, 1, 1], [0, 1, 0, 1], pixels + [pixels[0], [319.5 + folds, 239.5]])
    result = triangulate_points(cameras, obs)
    assert result.num_views.tolist() == [2, 1]
    assert result.reasons.tolist() == ["ok", "too few views"]


def test_angle_and_error_thresholds_mark_points():
    points, cameras, obs = _scene(11, num_points=100, noise_px=1.0)
    plain = triangulate_points(cameras, obs)
    angles = plain.triangulation_angle_deg[plain.valid]
    cut = float(np.median(angles))
    by_angle = triangulate_points(cameras, obs, min_angle_deg=cut)
    assert by_angle.reason_counts["small angle"] == int(np.sum(angles < cut))
    worst = plain.max_reprojection_error_px[plain.valid]
    by_error = triangulate_points(cameras, obs, max_error_px=float(np.median(worst)))
    assert by_error.reason_counts["large error"] == int(np.sum(worst > np.median(worst)))
    assert (by_error.max_reprojection_error_px[by_error.valid] <= np.median(worst)).all()
    # The angle is the one between the rays from the camera centres to the point.
    j = int(np.flatnonzero(plain.valid)[0])
    centres = [np.asarray(c.world_from_cam.translation) for c in cameras]
    a, b = (plain.points_world[j] - c for c in centres)
    expected = np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))
    assert abs(plain.triangulation_angle_deg[j] - expected) < 1e-9


def test_covariance_matches_the_spread_over_noise_draws():
    """Each of 4 points repeated 400 times with independent 0.5 px noise, refined: the
    predicted covariance agrees with the empirical one (Mahalanobis mean ~ 3 dof)."""
    rng = np.random.default_rng(12)
    cameras = _two_cameras() + [
        Camera(_model("pinhole")[0], Pose(np.asarray(so3.exp([0, 0.2, 0])), [-0.5, 0.3, 0.2]))
    ]
    truth = np.array([[0.3, 0.1, 4.0], [-0.5, 0.4, 6.0], [0.8, -0.3, 5.0], [0.0, 0.0, 3.0]])
    copies, sigma = 400, 0.5
    point_idx, image_idx, pixels = [], [], []
    for i, camera in enumerate(cameras):
        uv = np.asarray(camera.project(np.repeat(truth, copies, axis=0))[0])
        point_idx.append(np.arange(len(uv)))
        image_idx.append(np.full(len(uv), i))
        pixels.append(uv + sigma * rng.standard_normal(uv.shape))
    obs = Observations(np.concatenate(point_idx), np.concatenate(image_idx), np.concatenate(pixels))
    result = triangulate_points(cameras, obs, refine=True, covariance_sigma_px=sigma)
    assert result.valid.all() and result.covariance.shape == (len(truth) * copies, 3, 3)
    for j in range(len(truth)):
        block = slice(j * copies, (j + 1) * copies)
        errors = result.points_world[block] - truth[j]
        predicted = result.covariance[block].mean(axis=0)
        mahalanobis = np.einsum("ki,ij,kj->k", errors, np.linalg.inv(predicted), errors)
        assert 2.5 < mahalanobis.mean() < 3.5
        ratio = np.trace(np.cov(errors.T)) / np.trace(predicted)
        assert 0.8 < ratio < 1.25


def test_covariance_is_nan_for_invalid_points():
    cameras = _two_cameras()
    obs = Observations(
        [0, 0, 1], [0, 1, 0], _pixels_of(np.array([0.2, 0.1, 4.0]), cameras) + [[1.0, 2.0]]
    )
    result = triangulate_points(cameras, obs, covariance_sigma_px=1.0)
    assert np.isfinite(result.covariance[0]).all() and np.isnan(result.covariance[1]).all()
    assert np.all(np.linalg.eigvalsh(result.covariance[0]) > 0)


@given(
    rotvec=rotvecs(),
    shift=st.lists(st.floats(-50, 50), min_size=3, max_size=3),
    scale=st.floats(1e-3, 1e3),
    method=st.sampled_from(METHODS),
)
def test_linear_methods_commute_with_similarities_of_the_world(rotvec, shift, scale, method):
    """Moving, turning and scaling the whole world moves the triangulated points the same way
    (with noise: the normalized frame makes the closed-form methods similarity-invariant)."""
    points, cameras, obs = _scene(13, num_points=25, num_cameras=3, noise_px=1.0)
    rotation, shift = np.asarray(so3.exp(rotvec)), np.asarray(shift)
    # x_new = scale R x + shift; camera points scaled by `scale` project to the same pixels.
    moved = []
    for camera in cameras:
        r, t = (
            np.asarray(v)
            for v in (camera.cam_from_world.rotation, camera.cam_from_world.translation)
        )
        moved.append(Camera(camera.model, Pose(r @ rotation.T, scale * t - r @ rotation.T @ shift)))
    a = triangulate_points(cameras, obs, method=method)
    b = triangulate_points(moved, obs, method=method)
    assert a.valid.tolist() == b.valid.tolist()
    expected = scale * a.points_world[a.valid] @ rotation.T + shift
    tolerance = 1e-9 * (scale * 10 + np.abs(shift).max())
    np.testing.assert_allclose(b.points_world[b.valid], expected, atol=tolerance)


def test_triangulate_points_rejects_bad_input():
    points, cameras, obs = _scene(14, num_points=10)
    with pytest.raises(TypeError, match="observations"):
        triangulate_points(cameras, (obs.point_idx, obs.image_idx, obs.pixels))
    with pytest.raises(ValueError, match="cameras must have one camera per image"):
        triangulate_points(cameras[:1], obs)
    with pytest.raises(TypeError, match=r"cameras\[1\]"):
        triangulate_points([cameras[0], "camera"], obs)
    with pytest.raises(ValueError, match="method"):
        triangulate_points(cameras, obs, method="dlt")
    with pytest.raises(TypeError, match="refine"):
        triangulate_points(cameras, obs, refine=1)
    with pytest.raises(TypeError, match="max_iterations"):
        triangulate_points(cameras, obs, max_iterations=2.5)
    with pytest.raises(ValueError, match="max_iterations"):
        triangulate_points(cameras, obs, max_iterations=0)
    for angle in (-1.0, 180.0, float("nan")):
        with pytest.raises(ValueError, match="min_angle_deg"):
            triangulate_points(cameras, obs, min_angle_deg=angle)
    with pytest.raises(ValueError, match="max_error_px"):
        triangulate_points(cameras, obs, max_error_px=0.0)
    with pytest.raises(ValueError, match="covariance_sigma_px"):
        triangulate_points(cameras, obs, covariance_sigma_px=-1.0)
    # Non-finite values are refused where they are built, naming the argument.
    with pytest.raises(ValueError, match="fy must be finite; got nan"):
        PinholeModel([500.0, np.nan, 319.5, 239.5])
    with pytest.raises(ValueError, match="translation must be finite"):
        Pose(np.eye(3), [np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="pixels must be finite"):
        Observations([0, 0], [0, 1], [[1.0, np.nan], [2.0, 3.0]])


def test_reasons_are_named():
    assert REASONS[0] == "ok" and len(set(REASONS)) == len(REASONS)


def test_refinement_matches_camgeo_optim_on_the_same_problem():
    """The private per-point loop of ``triangulation/refine.py`` (kept for speed: P independent
    3-parameter problems in compiled passes) lands where ``camgeo.optim`` lands."""
    from camgeo.optim import ParameterBlock, Problem, ResidualGroup, solve_least_squares

    points, cameras, obs = _scene(11, "distorted", num_points=80, num_cameras=3, noise_px=0.5)
    start = triangulate_points(cameras, obs)
    refined = triangulate_points(cameras, obs, refine=True, max_iterations=100)
    seen = start.valid & refined.valid
    assert seen.sum() > 40
    use = seen[obs.point_idx]
    point_idx, image_idx, pixels = obs.point_idx[use], obs.image_idx[use], obs.pixels[use]
    slot = np.cumsum(seen) - 1  # the row of each seen point in the block family

    def reprojection(values):
        residuals = np.empty((len(point_idx), 2))
        jacobians = np.empty((len(point_idx), 2, 3))
        for i, camera in enumerate(cameras):
            rows = np.flatnonzero(image_idx == i)
            rotation = np.asarray(camera.cam_from_world.rotation)
            cam = values[slot[point_idx[rows]]] @ rotation.T
            cam = cam + np.asarray(camera.cam_from_world.translation)
            uv, _, d_cam, _ = camera.model.project_with_jacobians(cam)
            residuals[rows] = np.asarray(uv) - pixels[rows]
            jacobians[rows] = np.asarray(d_cam) @ rotation
        return residuals, [jacobians]

    problem = Problem(
        [ParameterBlock("points", start.points_world[seen])],
        [ResidualGroup("pixels", reprojection, ["points"], indices=[slot[point_idx]])],
    )
    result = solve_least_squares(problem, max_iterations=200)
    assert result.success
    np.testing.assert_allclose(
        refined.points_world[seen], result.values["points"], rtol=0, atol=1e-8
    )

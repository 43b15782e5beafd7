"""Triangulation of 100,000 two-view points: camgeo vs cv2.triangulatePoints, same inputs.

The scene: points in a 2 x 2 x 2 box 6 units in front of two 640 x 480
cameras (f = 500 px) one unit apart, pixels with 0.5 px Gaussian noise.
What each side does:

- ``cv2.triangulatePoints`` takes the projection matrices ``K [R | t]`` and
  the pixels (undistorted, as OpenCV requires), returns homogeneous points;
  its time includes the division by ``w``. With a distorted lens it needs
  ``cv2.undistortPoints`` first (that row times both).
- ``triangulate_points`` takes the cameras and the ``Observations`` (built
  once, outside the timing, as the input structure of every multi-view call;
  one row builds it inside the timing: its checks cost ~13 ms here) and does
  everything: unprojects the pixels through the camera model,
  triangulates, and computes per point the reprojection error, the
  triangulation angle and the cheirality checks.
- ``triangulate_two_view`` takes rays (no unprojection, no reprojection
  error), against cv2 on normalized coordinates: the kernels alone.

Errors: the median distance to the true points, in scene units.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.lie import Pose, so3
from camgeo.observations import Observations
from camgeo.triangulation import triangulate_points, triangulate_two_view

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
DISTORTION = (-0.28, 0.09, 1e-3, -5e-4, -0.01)


def _scene(n, seed=0, distortion=()):
    rng = np.random.default_rng(seed)
    cam2_from_world = Pose(np.asarray(so3.exp([0.02, -0.12, 0.01])), [-1.0, 0.05, 0.1])
    model = PinholeModel.from_K(K, distortion)
    cameras = [Camera(model), Camera(model, cam2_from_world)]
    points = rng.uniform(-1.0, 1.0, (n, 3)) + [0.0, 0.0, 6.0]
    pixels = [np.asarray(cam.project(points)[0]) for cam in cameras]
    pixels = [p + rng.normal(0.0, 0.5, p.shape) for p in pixels]
    observations = Observations(
        np.concatenate([np.arange(n), np.arange(n)]),
        np.repeat([0, 1], n),
        np.concatenate(pixels),
        num_points=n,
        num_images=2,
    )
    return cameras, cam2_from_world, points, pixels, observations


def _error(estimate, truth):
    return float(np.nanmedian(np.linalg.norm(estimate - truth, axis=1)))


def bench_triangulate_points(quick: bool) -> list[Row]:
    import cv2

    n = 2_000 if quick else 100_000
    size = f"{n:,} points, 2 views"
    cameras, pose, points, (pix1, pix2), obs = _scene(n)
    p1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    p2 = K @ np.hstack([np.asarray(pose.rotation), np.asarray(pose.translation)[:, None]])
    a, b = np.ascontiguousarray(pix1.T), np.ascontiguousarray(pix2.T)

    def opencv():
        h = cv2.triangulatePoints(p1, p2, a, b)
        return (h[:3] / h[3]).T

    t_cv = median_time(opencv, quick=quick)
    e_cv = _error(opencv(), points)
    rows = []
    for label, options in (
        ("linear", {}),
        ("optimal", {"method": "optimal"}),
        ("linear + refine", {"refine": True}),
    ):

        def ours(options=options):
            return triangulate_points(cameras, obs, **options).points_world

        t = median_time(ours, quick=quick, repeat=5 if options.get("refine") else 15)
        rows.append(
            Row(
                f"triangulate_points, {label} (pixels in)",
                size,
                t,
                "cv2.triangulatePoints",
                t_cv,
                _error(ours(), points),
                e_cv,
                "units",
            )  # fmt: skip
        )

    def ours_with_observations():
        built = Observations(obs.point_idx, obs.image_idx, obs.pixels, num_points=n, num_images=2)
        return triangulate_points(cameras, built).points_world

    rows.append(
        Row(
            "triangulate_points, linear, Observations built in the timing",
            size,
            median_time(ours_with_observations, quick=quick),
            "cv2.triangulatePoints",
            t_cv,
            _error(ours_with_observations(), points),
            e_cv,
            "units",
        )  # fmt: skip
    )

    # The kernels alone: rays in, camera-1 frame out, against cv2 on normalized coordinates.
    rays1 = np.column_stack([(pix1 - K[:2, 2]) / 500.0, np.ones(n)])
    rays2 = np.column_stack([(pix2 - K[:2, 2]) / 500.0, np.ones(n)])
    n1, n2 = np.ascontiguousarray(rays1[:, :2].T), np.ascontiguousarray(rays2[:, :2].T)
    q1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    q2 = np.linalg.inv(K) @ p2

    def opencv_normalized():
        h = cv2.triangulatePoints(q1, q2, n1, n2)
        return (h[:3] / h[3]).T

    def ours_rays():
        return triangulate_two_view(rays1, rays2, pose)[0]

    t_cv_n = median_time(opencv_normalized, quick=quick)
    t_rays = median_time(ours_rays, quick=quick)
    rows.append(
        Row(
            "triangulate_two_view, linear (rays in)",
            size,
            t_rays,
            "cv2.triangulatePoints (normalized)",
            t_cv_n,
            _error(ours_rays(), points),
            _error(opencv_normalized(), points),
            "units",
        )  # fmt: skip
    )

    # A distorted lens: OpenCV must undistort the pixels first.
    cameras, pose, points, (pix1, pix2), obs = _scene(n, distortion=DISTORTION)
    dist = np.asarray(DISTORTION)
    q1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    q2 = np.hstack([np.asarray(pose.rotation), np.asarray(pose.translation)[:, None]])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-12)

    def opencv_distorted():
        u1 = cv2.undistortPoints(pix1[:, None], K, dist, criteria=criteria)[:, 0].T
        u2 = cv2.undistortPoints(pix2[:, None], K, dist, criteria=criteria)[:, 0].T
        h = cv2.triangulatePoints(q1, q2, u1, u2)
        return (h[:3] / h[3]).T

    def ours_distorted():
        return triangulate_points(cameras, obs).points_world

    rows.append(
        Row(
            "triangulate_points, linear, 5 distortion coefficients",
            size,
            median_time(ours_distorted, quick=quick),
            "cv2.undistortPoints (20 it.) + triangulatePoints",
            median_time(opencv_distorted, quick=quick),
            _error(ours_distorted(), points),
            _error(opencv_distorted(), points),
            "units",
        )  # fmt: skip
    )
    return rows


BENCHMARKS = [bench_triangulate_points]

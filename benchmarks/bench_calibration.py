"""Camera calibration: camgeo.calibration.calibrate_camera against OpenCV on the same corners.

20 synthetic views of a 9 x 6 chessboard (54 corners each, 0.2 px of Gaussian
noise, seeded) seen by a known camera (``camgeo.testing.calibration_views``):

- 5 coefficients (Brown-Conrady), ``cv2.calibrateCamera`` with ``flags=0``;
- 8 coefficients (rational), ``cv2.calibrateCamera`` with ``CALIB_RATIONAL_MODEL``;
- Kannala-Brandt, ``cv2.fisheye.calibrate`` with ``CALIB_RECOMPUTE_EXTRINSIC |
  CALIB_FIX_SKEW`` from its default start (where that start fails, from the
  true camera: the row says so).

Both sides run from nothing (their own initialization) to their default
stopping rules; the time includes the initialization. The accuracy columns
give each one's error against the true camera: the RMS over a 32 px grid of
the image of the pixel distance between where the true camera and the
estimate project the same rays (the projection map, which the coefficients of
a poorly determined rational model do not show).
"""

from __future__ import annotations

import cv2
import numpy as np
from _harness import Row, median_time

from camgeo.calibration import calibrate_camera
from camgeo.camera import Camera, KannalaBrandtModel, PinholeModel
from camgeo.testing.calibration_views import default_fisheye, make_calibration_views
from camgeo.testing.cameras import image_grid

_SEED = 20240501
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, np.finfo(float).eps)


def _map_error(truth: Camera, model) -> float:
    """RMS pixel distance between the true and the estimated projection of the rays of a grid."""
    pixels = image_grid(truth.image_size, 32.0)
    rays, valid = truth.model.unproject(pixels)
    projected, ok = model.project(rays[valid])
    if not np.all(ok):
        return float("inf")
    return float(np.sqrt(np.mean(np.sum((projected - pixels[valid]) ** 2, axis=-1))))


def _rational_camera() -> Camera:
    model = PinholeModel.from_intrinsics(
        800.0, 805.0, 641.0, 357.0, (-0.3, 0.1, 1e-3, -5e-4, -0.01, 0.05, 0.01, 0.002)
    )
    return Camera(model, image_size=(1280, 720))


def _pinhole_rows(quick: bool, num_distortion: int) -> list[Row]:
    camera = None if num_distortion == 5 else _rational_camera()
    views = make_calibration_views(
        _SEED + num_distortion, num_views=6 if quick else 20, camera=camera, noise_px=0.2
    )
    flags = 0 if num_distortion == 5 else cv2.CALIB_RATIONAL_MODEL
    object_points = [p.reshape(-1, 1, 3) for p in views.points_target]
    image_points = [p.reshape(-1, 1, 2) for p in views.pixels]

    def ours():
        return calibrate_camera(
            views.points_target, views.pixels, views.image_size, num_distortion=num_distortion
        )

    def theirs():
        return cv2.calibrateCamera(
            object_points,
            image_points,
            views.image_size,
            None,
            None,
            flags=flags,
            criteria=_CRITERIA,
        )

    result = ours()
    _, K, dist, _, _ = theirs()
    repeat = 9
    camgeo_s = median_time(ours, quick=quick, repeat=repeat)
    opencv_s = median_time(theirs, quick=quick, repeat=repeat)
    opencv_model = PinholeModel.from_K(K, dist.ravel())
    return [
        Row(
            f"calibrate_camera, {num_distortion} coefficients",
            f"{len(views.pixels)} views x 54",
            camgeo_s,
            "cv2.calibrateCamera",
            opencv_s,
            _map_error(views.camera, result.camera.model),
            _map_error(views.camera, opencv_model),
            "px (map RMS)",
        )
    ]


def bench_calibrate_5(quick: bool) -> list[Row]:
    """Brown-Conrady (k1 k2 p1 p2 k3): camgeo vs cv2.calibrateCamera."""
    return _pinhole_rows(quick, 5)


def bench_calibrate_8(quick: bool) -> list[Row]:
    """Rational (k1..k6, p1 p2): camgeo vs cv2.calibrateCamera(CALIB_RATIONAL_MODEL)."""
    return _pinhole_rows(quick, 8)


def bench_calibrate_fisheye(quick: bool) -> list[Row]:
    """Kannala-Brandt: camgeo (no guess) vs cv2.fisheye.calibrate."""
    views = make_calibration_views(
        _SEED,
        num_views=6 if quick else 20,
        camera=default_fisheye(),
        noise_px=0.2,
        coverage=(0.3, 0.8),
        max_tilt_deg=50.0,
    )
    object_points = [p.reshape(-1, 1, 3) for p in views.points_target]
    image_points = [p.reshape(-1, 1, 2) for p in views.pixels]
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    start = "default start"
    K0, D0 = None, None
    try:
        cv2.fisheye.calibrate(
            object_points,
            image_points,
            views.image_size,
            None,
            None,
            flags=flags,
            criteria=_CRITERIA,
        )
    except cv2.error:
        start = "start from the truth"
        K0 = np.asarray(views.camera.model.K, dtype=np.float64)
        D0 = np.asarray(views.camera.model.distortion, dtype=np.float64)
        flags |= cv2.fisheye.CALIB_USE_INTRINSIC_GUESS

    def ours():
        return calibrate_camera(
            views.points_target, views.pixels, views.image_size, model="kannala_brandt"
        )

    def theirs():
        return cv2.fisheye.calibrate(
            object_points,
            image_points,
            views.image_size,
            None if K0 is None else K0.copy(),
            None if D0 is None else D0.copy(),
            flags=flags,
            criteria=_CRITERIA,
        )

    result = ours()
    _, K, D, _, _ = theirs()
    camgeo_s = median_time(ours, quick=quick, repeat=5)
    opencv_s = median_time(theirs, quick=quick, repeat=5)
    opencv_model = KannalaBrandtModel.from_K(K, D.ravel())
    return [
        Row(
            "calibrate_camera, Kannala-Brandt",
            f"{len(views.pixels)} views x 54",
            camgeo_s,
            f"cv2.fisheye.calibrate ({start})",
            opencv_s,
            _map_error(views.camera, result.camera.model),
            _map_error(views.camera, opencv_model),
            "px (map RMS)",
        )
    ]


BENCHMARKS = [bench_calibrate_5, bench_calibrate_8, bench_calibrate_fisheye]

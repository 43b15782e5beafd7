"""Undistorting a 1920x1080 RGB uint8 image: camgeo against cv2.initUndistortRectifyMap + remap.

The camera is ``strong_rational_lens()`` (OpenCV's rational model, k1..k6
and tangential terms, 152 degrees across the diagonal); the new camera its
undistorted pinhole with the same ``K`` (OpenCV: ``newCameraMatrix =
cameraMatrix``). Rows:

- maps included: ``undistort_image(image, camera)`` (the maps built by the
  compiled C++ kernel, then ``cv2.remap``) against ``cv2.initUndistortRectifyMap``
  (CV_32FC1) + ``cv2.remap`` (goal <= 1.2x);
- maps reused: ``maps(image)`` against ``cv2.remap`` with OpenCV's float maps
  (goal <= 1.05x), and, published beside it, against ``cv2.remap`` with the
  fixed-point maps (CV_16SC2) OpenCV recommends for repeated remapping;
- the maps alone, and the array-API reference path (NumPy) that the kernel
  replaces, against ``cv2.initUndistortRectifyMap``;
- the fisheye (``example_fisheye_lens``, 1280x1024) with maps included,
  against ``cv2.fisheye.initUndistortRectifyMap`` + ``cv2.remap``.

Accuracy: for the map rows, the largest distance (px) of the map's source
pixels from the exact ones (float64, ``camera.model.project`` of the new
camera's rays); both sides store float32, so both are float32 rounding. For
the image rows, the largest difference in gray levels from the exact bilinear
(float64) at the exact map.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled
from camgeo.camera import Camera
from camgeo.imaging import sample_image, undistort_image, undistortion_maps
from camgeo.testing.cameras import example_fisheye_lens, strong_rational_lens


def _image(width: int, height: int, seed: int = 20240611) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    image = 127 + 60 * np.sin(xs / 37.0)[..., None] * np.cos(ys / 23.0)[..., None]
    image = image + rng.normal(scale=20, size=(height, width, 3))
    image[(xs.astype(int) // 64 + ys.astype(int) // 64) % 2 == 0] += 40
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def _exact_map(camera: Camera) -> np.ndarray:
    """float64 source pixels (H, W, 2) of the undistorted pinhole with the camera's K."""
    width, height = camera.image_size
    K = np.asarray(camera.model.K)
    us, vs = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    y = (vs - K[1, 2]) / K[1, 1]
    x = (us - K[0, 2] - K[0, 1] * y) / K[0, 0]
    rays = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=-1)
    pixels, _ = camera.model.project(rays)
    return pixels.reshape(height, width, 2)


def _map_error(map_x, map_y, exact) -> float:
    return float(
        max(
            np.max(np.abs(np.asarray(map_x, dtype=np.float64) - exact[..., 0])),
            np.max(np.abs(np.asarray(map_y, dtype=np.float64) - exact[..., 1])),
        )
    )


def _times(functions, quick: bool, rounds: int = 9, repeat: int = 5) -> list[float]:
    """Median times of ``functions``, measured in alternating rounds.

    The machine is shared: timing one function after the other lets a change
    of load fall on one side; alternating short rounds spreads it over all.
    """
    if quick:
        return [median_time(f, quick=True) for f in functions]
    samples = [[] for _ in functions]
    for _ in range(rounds):
        for times, function in zip(samples, functions, strict=True):
            times.append(median_time(function, quick=False, repeat=repeat, warmup=1))
    return [float(np.median(times)) for times in samples]


def bench_undistort_image(quick: bool) -> list[Row]:
    """The strong rational lens, 1080p RGB: maps included, maps reused, maps alone."""
    import cv2

    model, size = strong_rational_lens()
    camera = Camera(model, None, size)
    if quick:
        camera = camera.scaled(0.1)
    width, height = camera.image_size
    label = f"{width}x{height} RGB uint8"
    image = _image(width, height)
    K, D = np.asarray(camera.model.K), np.asarray(camera.model.distortion)
    exact = _exact_map(camera)
    exact_image = sample_image(image, exact, exact=True, output_dtype="float64")

    def opencv_maps():
        return cv2.initUndistortRectifyMap(K, D, None, K, (width, height), cv2.CV_32FC1)

    map_x, map_y = opencv_maps()
    fixed_1, fixed_2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
    maps = undistortion_maps(camera)

    def opencv_full():
        mx, my = opencv_maps()
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def camgeo_full():
        return undistort_image(image, camera)

    def opencv_remap():
        return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def opencv_remap_fixed():
        return cv2.remap(image, fixed_1, fixed_2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def camgeo_reuse():
        return maps(image)

    def camgeo_maps():
        return undistortion_maps(camera)

    def image_error(result) -> float:
        return float(np.max(np.abs(result.astype(np.float64) - exact_image)))

    full_cv, full_cg = _times([opencv_full, camgeo_full], quick)
    # More rounds: the two sides run the same cv2.remap, so the ratio is all noise but
    # the wrapper's ~0.1 ms (validation, the layout), which a shared machine's load swamps.
    reuse_cv, reuse_cg, reuse_fixed = _times(
        [opencv_remap, camgeo_reuse, opencv_remap_fixed], quick, rounds=15
    )
    maps_cv, maps_cg = _times([opencv_maps, camgeo_maps], quick)
    map_error_cg = _map_error(maps.map_x, maps.map_y, exact)
    map_error_cv = _map_error(map_x, map_y, exact)
    rows = [
        Row(
            "undistort_image, maps included",
            label,
            full_cg,
            "cv2.initUndistortRectifyMap + cv2.remap",
            full_cv,
            map_error_cg,
            map_error_cv,
            "px (map)",
        ),
        Row(
            "undistort_image, maps reused (maps(image))",
            label,
            reuse_cg,
            "cv2.remap",
            reuse_cv,
            image_error(camgeo_reuse()),
            image_error(opencv_remap()),
            "gray levels",
        ),
        Row(
            "undistort_image, maps reused (maps(image))",
            label,
            reuse_cg,
            "cv2.remap, CV_16SC2 fixed-point maps",
            reuse_fixed,
            image_error(camgeo_reuse()),
            image_error(opencv_remap_fixed()),
            "gray levels",
        ),
        Row(
            "undistortion_maps (compiled kernel)",
            f"{width}x{height}",
            maps_cg,
            "cv2.initUndistortRectifyMap",
            maps_cv,
            map_error_cg,
            map_error_cv,
            "px (map)",
        ),
    ]
    with _compiled.references():

        def reference_maps():
            return undistortion_maps(camera)

        slow = _times([opencv_maps, reference_maps], quick, rounds=3)
        reference = reference_maps()
    rows.append(
        Row(
            "undistortion_maps (array-API reference, NumPy)",
            f"{width}x{height}",
            slow[1],
            "cv2.initUndistortRectifyMap",
            slow[0],
            _map_error(reference.map_x, reference.map_y, exact),
            map_error_cv,
            "px (map)",
        )
    )
    return rows


def bench_undistort_fisheye(quick: bool) -> list[Row]:
    """The fisheye, maps included, against cv2.fisheye.initUndistortRectifyMap + cv2.remap."""
    import cv2

    model, size = example_fisheye_lens()
    camera = Camera(model, None, size)
    if quick:
        camera = camera.scaled(0.1)
    width, height = camera.image_size
    image = _image(width, height)
    K, D = np.asarray(camera.model.K), np.asarray(camera.model.distortion)
    exact = _exact_map(camera)

    def opencv_full():
        mx, my = cv2.fisheye.initUndistortRectifyMap(K, D, None, K, (width, height), cv2.CV_32FC1)
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def camgeo_full():
        return undistort_image(image, camera)

    full_cv, full_cg = _times([opencv_full, camgeo_full], quick)
    map_x, map_y = cv2.fisheye.initUndistortRectifyMap(K, D, None, K, (width, height), cv2.CV_32FC1)
    maps = undistortion_maps(camera)
    return [
        Row(
            "undistort_image fisheye, maps included",
            f"{width}x{height} RGB uint8",
            full_cg,
            "cv2.fisheye.initUndistortRectifyMap + cv2.remap",
            full_cv,
            _map_error(maps.map_x, maps.map_y, exact),
            _map_error(map_x, map_y, exact),
            "px (map)",
        )
    ]


BENCHMARKS = [bench_undistort_image, bench_undistort_fisheye]

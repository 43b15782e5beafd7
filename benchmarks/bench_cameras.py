"""Camera models: camgeo against OpenCV and a bare NumPy floor, on the same inputs.

Pinhole with OpenCV's distortion (``PinholeModel``):

1. Project 1,000,000 points with the 8-coefficient rational model of
   ``camgeo.testing.strong_rational_lens()`` (k1..k6 and p1, p2): camgeo
   against a bare NumPy evaluation of the formula written inline below (no
   validation, no validity mask: the floor) and against ``cv2.projectPoints``
   (whose binding always builds its 2N x 18 Jacobian).
2. The same with Jacobians (d pixels / d point and d pixels / d params)
   against ``cv2.projectPoints``.
3. Unproject 100,000 pixels of the same lens: camgeo (exact Newton; its
   compiled C++ kernel for NumPy float64, and the array-API reference path
   on its own row) against ``cv2.undistortPoints`` with its
   default criteria (5 fixed-point iterations: fast, not converged on a
   strong lens) and with tight criteria (converged to 1e-11 px, slow). The
   accuracy columns are the largest distance in pixels between each result
   projected back (``cv2.projectPoints``, the same for all) and the input
   pixels.

Ground truth for (1) and (2): the formula evaluated in extended precision
(``np.longdouble``) on the same points.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import _compiled
from camgeo.testing.cameras import strong_rational_lens


def _lens():
    model, size = strong_rational_lens()
    fx, fy, cx, cy = (float(v) for v in model.params[:4])
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return model, size, K, np.asarray(model.distortion, dtype=np.float64)


def _points_in_view(model, size, n, seed):
    """Camera-frame points (n, 3) seen by the lens: rays through random pixels, depths 1..10."""
    rng = np.random.default_rng(seed)
    width, height = size
    pixels = rng.uniform([-0.5, -0.5], [width - 0.5, height - 0.5], size=(n, 2))
    rays, valid = model.unproject(pixels)
    assert valid.all()
    return rays / rays[:, 2:] * rng.uniform(1.0, 10.0, size=(n, 1)), pixels


def _bare_projection(points, fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6):
    """OpenCV's 8-coefficient formula, inline NumPy, no checks: the floor."""
    x = points[:, 0] / points[:, 2]
    y = points[:, 1] / points[:, 2]
    x2 = x * x
    y2 = y * y
    xy = x * y
    r2 = x2 + y2
    r4 = r2 * r2
    r6 = r4 * r2
    radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6)
    xd = x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x2)
    yd = y * radial + p1 * (r2 + 2 * y2) + 2 * p2 * xy
    return np.stack([fx * xd + cx, fy * yd + cy], axis=-1)


def _max_error(result, truth) -> float:
    return float(np.max(np.abs(np.asarray(result, dtype=np.longdouble) - truth)))


def bench_pinhole_project(quick: bool) -> list[Row]:
    """Project N points with the 8-coefficient rational lens, with and without Jacobians."""
    import cv2

    n = 10_000 if quick else 1_000_000
    size_text = f"N={n:,}"
    model, size, K, dist = _lens()
    points, _ = _points_in_view(model, size, n, seed=20240612)
    coefficients = [float(v) for v in model.params]
    truth = _bare_projection(points.astype(np.longdouble), *coefficients)
    zero = np.zeros(3)
    repeat = {"repeat": 7, "warmup": 1}

    def camgeo_project():
        return model.project(points)[0]

    def camgeo_jacobians():
        return model.project_with_jacobians(points)

    def bare():
        return _bare_projection(points, *coefficients)

    def opencv():
        return cv2.projectPoints(points, zero, zero, K, dist)

    t_camgeo = median_time(camgeo_project, quick=quick, **repeat)
    t_bare = median_time(bare, quick=quick, **repeat)
    t_cv = median_time(opencv, quick=quick, **repeat)
    t_jac = median_time(camgeo_jacobians, quick=quick, **repeat)
    e_camgeo = _max_error(camgeo_project(), truth)
    e_bare = _max_error(bare(), truth)
    e_cv = _max_error(opencv()[0].reshape(-1, 2), truth)
    return [
        Row(
            "pinhole project, 8 coefficients",
            size_text,
            t_camgeo,
            "bare NumPy formula",
            t_bare,
            e_camgeo,
            e_bare,
            "px",
        ),
        Row(
            "pinhole project, 8 coefficients",
            size_text,
            t_camgeo,
            "cv2.projectPoints",
            t_cv,
            e_camgeo,
            e_cv,
            "px",
        ),
        Row(
            "pinhole project + Jacobians, 8 coefficients",
            size_text,
            t_jac,
            "cv2.projectPoints (with its Jacobian)",
            t_cv,
            e_camgeo,
            e_cv,
            "px",
        ),
    ]


def bench_pinhole_unproject(quick: bool) -> list[Row]:
    """Unproject N pixels of the strong rational lens: exact Newton vs cv2.undistortPoints."""
    import cv2

    n = 2_000 if quick else 100_000
    size_text = f"N={n:,}"
    model, (width, height), K, dist = _lens()
    rng = np.random.default_rng(20240613)
    pixels = rng.uniform([-0.5, -0.5], [width - 0.5, height - 0.5], size=(n, 2))
    pixels_cv = np.ascontiguousarray(pixels.reshape(-1, 1, 2))
    # Converged to 1e-11 px (OpenCV's EPS is a reprojection error in pixels; below
    # ~1e-12 rounding stops it from ever being met and it runs every iteration).
    tight = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-11)
    zero = np.zeros(3)

    def reprojection_error(normalized) -> float:
        points = np.concatenate([normalized, np.ones((len(normalized), 1))], axis=1)
        back = cv2.projectPoints(points, zero, zero, K, dist)[0].reshape(-1, 2)
        return float(np.max(np.abs(back - pixels)))

    def camgeo_unproject():
        return model.unproject(pixels)

    def opencv_default():
        return cv2.undistortPoints(pixels_cv, K, dist)

    def opencv_tight():
        return cv2.undistortPoints(pixels_cv, K, dist, criteria=tight)

    t_camgeo = median_time(camgeo_unproject, quick=quick)
    t_default = median_time(opencv_default, quick=quick)
    t_tight = median_time(opencv_tight, quick=quick, repeat=5, warmup=1)
    rays, valid = camgeo_unproject()
    assert valid.all()
    e_camgeo = reprojection_error(rays[:, :2] / rays[:, 2:])
    e_default = reprojection_error(opencv_default().reshape(-1, 2))
    e_tight = reprojection_error(opencv_tight().reshape(-1, 2))
    # The array-API reference path (what torch runs).
    with _compiled.references():
        t_reference = median_time(camgeo_unproject, quick=quick)
        rays, valid = camgeo_unproject()
    assert valid.all()
    e_reference = reprojection_error(rays[:, :2] / rays[:, 2:])
    operation = "pinhole unproject, strong rational lens"
    fast = operation + " (C++ kernel)"
    return [
        Row(
            fast,
            size_text,
            t_camgeo,
            "cv2.undistortPoints, default (5 iterations)",
            t_default,
            e_camgeo,
            e_default,
            "px",
        ),
        Row(
            fast,
            size_text,
            t_camgeo,
            "cv2.undistortPoints, tight criteria",
            t_tight,
            e_camgeo,
            e_tight,
            "px",
        ),
        Row(
            operation + " (array-API path)",
            size_text,
            t_reference,
            "cv2.undistortPoints, default (5 iterations)",
            t_default,
            e_reference,
            e_default,
            "px",
        ),
    ]


# Fisheye (KannalaBrandtModel) and torch on the CPU --------------------------------------
#
# 4. Project 1,000, 100,000 and 1,000,000 points less than 90 degrees from the axis
#    (OpenCV's domain: past it cv2.fisheye mirrors them) with
#    camgeo.testing.example_fisheye_lens(), with and without Jacobians, against
#    cv2.fisheye.projectPoints (which always builds its 2N x 15 Jacobian); camgeo's
#    compiled kernel (cpp/camera/kannala_brandt.h) and, on its own rows, the array-API
#    path (what torch and batched models take). Ground truth: the closed form in
#    np.longdouble.
# 5. Unproject 1,000 and 100,000 pixels inside the 89-degree circle of that lens and of a
#    lens on which OpenCV's iteration fails from about 80 degrees on, against
#    cv2.fisheye.undistortPoints (default criteria); the kernel and the array-API path.
#    Accuracy: the largest distance in pixels between each result projected back and the
#    input pixels.
# 6. The same projections (fisheye, and the 8-coefficient rational pinhole of 1.)
#    with torch tensors on the CPU against camgeo's NumPy path, same points.


def _fisheye_truth(points, fx, fy, cx, cy, k1, k2, k3, k4):
    """The Kannala-Brandt projection in extended precision (points off the axis)."""
    x, y, z = (points[:, i].astype(np.longdouble) for i in range(3))
    r = np.sqrt(x * x + y * y)
    theta = np.arctan2(r, z)
    w = theta * theta
    scale = theta * (1 + w * (k1 + w * (k2 + w * (k3 + w * k4)))) / r
    return np.stack([fx * scale * x + cx, fy * scale * y + cy], axis=-1)


def _fisheye_directions(n, max_deg, seed):
    rng = np.random.default_rng(seed)
    theta = np.radians(rng.uniform(0.01, max_deg, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    rays = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    return rays * rng.uniform(0.5, 20.0, (n, 1))


def _kernel_and_array_api_rows(operation, size_text, kernel, array_api, reference):
    """Rows of the compiled kernel and of the array-API path: (time, error) each, against
    ``reference`` = (name, time, error); errors in pixels."""
    name, t_reference, e_reference = reference
    return [
        Row(operation, size_text, kernel[0], name, t_reference, kernel[1], e_reference, "px"),
        Row(
            operation + " (array-API path)",
            size_text,
            array_api[0],
            name,
            t_reference,
            array_api[1],
            e_reference,
            "px",
        ),
    ]


def _fisheye_repeat(n: int) -> dict:
    """Enough repeats that the median of a short call is not one scheduler hiccup."""
    return {"repeat": 7 if n >= 1_000_000 else 15 if n >= 100_000 else 101, "warmup": 3}


def bench_fisheye_project(quick: bool) -> list[Row]:
    """Project N fisheye points (< 90 degrees): camgeo vs cv2.fisheye.projectPoints."""
    import cv2

    from camgeo.testing.cameras import example_fisheye_lens

    model, _ = example_fisheye_lens()
    K, D, alpha = model.to_opencv()
    zero = np.zeros(3)
    rows = []
    for n in (1_000, 10_000) if quick else (1_000, 100_000, 1_000_000):
        size_text = f"N={n:,}"
        points = _fisheye_directions(n, 89.9, seed=20240614)
        points_cv = np.ascontiguousarray(points.reshape(-1, 1, 3))
        truth = _fisheye_truth(points, *(float(v) for v in model.params))
        repeat = _fisheye_repeat(n)

        def camgeo_project(points=points):
            return model.project(points)[0]

        def camgeo_jacobians(points=points):
            return model.project_with_jacobians(points)

        def opencv(points_cv=points_cv):
            return cv2.fisheye.projectPoints(points_cv, zero, zero, K, D, alpha=alpha)

        t_camgeo = median_time(camgeo_project, quick=quick, **repeat)
        t_cv = median_time(opencv, quick=quick, **repeat)
        t_jac = median_time(camgeo_jacobians, quick=quick, **repeat)
        with _compiled.references():
            t_reference = median_time(camgeo_jacobians, quick=quick, **repeat)
            e_reference = _max_error(camgeo_jacobians()[0], truth)
        e_camgeo = _max_error(camgeo_project(), truth)
        e_jac = _max_error(camgeo_jacobians()[0], truth)
        e_cv = _max_error(opencv()[0].reshape(-1, 2), truth)
        reference = "cv2.fisheye.projectPoints (with its Jacobian)"
        rows += [
            Row(
                "fisheye project (Kannala-Brandt)",
                size_text,
                t_camgeo,
                "cv2.fisheye.projectPoints",
                t_cv,
                e_camgeo,
                e_cv,
                "px",
            ),
            *_kernel_and_array_api_rows(
                "fisheye project + Jacobians",
                size_text,
                (t_jac, e_jac),
                (t_reference, e_reference),
                (reference, t_cv, e_cv),
            ),
        ]
    return rows


def bench_fisheye_unproject(quick: bool) -> list[Row]:
    """Unproject N fisheye pixels: exact bracketed Newton vs cv2.fisheye.undistortPoints."""
    import cv2

    from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
    from camgeo.testing.cameras import example_fisheye_lens

    lenses = [
        ("fisheye unproject, example_fisheye_lens", example_fisheye_lens()[0]),
        (
            "fisheye unproject, k1..k4 = 0.045, -0.0013, -0.0087, 0.0049",
            KannalaBrandtModel.from_intrinsics(
                400.0, 400.0, 639.5, 511.5, (0.045, -0.0013, -0.0087, 0.0049)
            ),
        ),
    ]
    rows = []
    for n in (1_000, 2_000) if quick else (1_000, 100_000):
        size_text = f"N={n:,}"
        repeat = _fisheye_repeat(n)
        for operation, model in lenses:
            K, D, _ = model.to_opencv()
            pixels, valid = model.project(_fisheye_directions(n, 89.0, seed=20240615))
            assert valid.all()
            pixels_cv = np.ascontiguousarray(pixels.reshape(-1, 1, 2))

            def reprojection_error(normalized, model=model, pixels=pixels) -> float:
                points = np.concatenate([normalized, np.ones((len(normalized), 1))], axis=1)
                return float(np.max(np.abs(model.project(points)[0] - pixels)))

            def camgeo_unproject(model=model, pixels=pixels):
                return model.unproject(pixels)

            def opencv(K=K, D=D, pixels_cv=pixels_cv):
                return cv2.fisheye.undistortPoints(pixels_cv, K, D)

            t_camgeo = median_time(camgeo_unproject, quick=quick, **repeat)
            t_cv = median_time(opencv, quick=quick, **repeat)
            rays, valid = camgeo_unproject()
            assert valid.all()
            e_camgeo = reprojection_error(rays[:, :2] / rays[:, 2:])
            with _compiled.references():
                t_reference = median_time(camgeo_unproject, quick=quick, **repeat)
                rays, valid = camgeo_unproject()
            assert valid.all()
            e_reference = reprojection_error(rays[:, :2] / rays[:, 2:])
            e_cv = reprojection_error(opencv().reshape(-1, 2))
            reference = "cv2.fisheye.undistortPoints, default criteria"
            rows += _kernel_and_array_api_rows(
                operation,
                size_text,
                (t_camgeo, e_camgeo),
                (t_reference, e_reference),
                (reference, t_cv, e_cv),
            )
    return rows


def bench_torch_cpu_project(quick: bool) -> list[Row]:
    """The same projections with torch tensors (CPU) against camgeo's NumPy path."""
    import torch

    from camgeo.testing.cameras import example_fisheye_lens

    n = 10_000 if quick else 1_000_000
    size_text = f"N={n:,}, {torch.get_num_threads()} threads"
    repeat = {"repeat": 7, "warmup": 1}
    fisheye, _ = example_fisheye_lens()
    fisheye_points = _fisheye_directions(n, 89.9, seed=20240616)
    rational, size, _, _ = _lens()
    rational_points, _ = _points_in_view(rational, size, n, seed=20240617)
    cases = [
        (
            "fisheye project, torch CPU",
            fisheye,
            fisheye_points,
            _fisheye_truth(fisheye_points, *(float(v) for v in fisheye.params)),
        ),
        (
            "pinhole project 8 coefficients, torch CPU",
            rational,
            rational_points,
            _bare_projection(rational_points.astype(np.longdouble), *rational.params.tolist()),
        ),
    ]
    rows = []
    for operation, model, points, truth in cases:
        model_torch = model.with_params(torch.from_numpy(np.asarray(model.params)))
        points_torch = torch.from_numpy(points)

        def numpy_project(model=model, points=points):
            return model.project(points)[0]

        def torch_project(model=model_torch, points=points_torch):
            return model.project(points)[0]

        t_torch = median_time(torch_project, quick=quick, **repeat)
        t_numpy = median_time(numpy_project, quick=quick, **repeat)
        rows.append(
            Row(
                operation,
                size_text,
                t_torch,
                "camgeo, NumPy",
                t_numpy,
                _max_error(torch_project().numpy(), truth),
                _max_error(numpy_project(), truth),
                "px",
            )
        )
    return rows


BENCHMARKS = [
    bench_pinhole_project,
    bench_pinhole_unproject,
    bench_fisheye_project,
    bench_fisheye_unproject,
    bench_torch_cpu_project,
]

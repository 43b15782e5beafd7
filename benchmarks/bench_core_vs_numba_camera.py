"""The compiled core against the numba kernels it replaces: pinhole inversion, undistortion maps.

Runs only while the numba kernels (``camgeo.camera.models._pinhole_kernels``,
``camgeo.imaging._undistort_kernels``) still exist: the port keeps them until this
comparison is recorded in ``RESULTS.md``. Both sides get the same arguments (built by
camgeo's own call sites) and write into preallocated outputs. The kernel rows run the
C++ on one thread, as numba did; the "threads" rows give the C++ camgeo's default
threads (the map kernel's numba twin ran in as many bands on a thread pool). The two
sides are timed in alternation (medians of interleaved calls), so that the load of a
shared machine weighs on both alike; the one-thread rows count the CPU time of the calling
thread (``time.thread_time``: what a loaded machine adds while the thread waits for a core
is not the kernel's), the rows with threads wall time. Errors:
the largest difference between the two outputs (rays, points or map entries), and
beside it the number of differing validity flags.
"""

from __future__ import annotations

import gc
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from _harness import Row

from camgeo import _compiled
from camgeo.camera import Camera
from camgeo.imaging import undistort as _undistort
from camgeo.lie import so3
from camgeo.testing.cameras import (
    example_fisheye_lens,
    image_grid,
    random_pinhole_model,
    strong_rational_lens,
)


def _lenses():
    rational, size = strong_rational_lens()
    tilted, _ = random_pinhole_model(np.random.default_rng(5), 14, size, skew=True)
    return [("strong rational lens", rational, size), ("14 coefficients, tilt", tilted, size)]


def _pixels(size, count):
    grid = image_grid(size, 1.0)
    step = max(1, grid.shape[0] // count)
    return np.ascontiguousarray(grid[::step][:count])


def _paired(ours, theirs, quick: bool, repeat: int = 41, clock=time.perf_counter):
    """Median times of ``ours()`` and ``theirs()``, called in alternation, on ``clock``."""
    if quick:
        repeat = 1
    else:
        ours()
        theirs()
    times = ([], [])
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            for fn, sink in ((ours, times[0]), (theirs, times[1])):
                start = clock()
                fn()
                sink.append(clock() - start)
    finally:
        if enabled:
            gc.enable()
    return tuple(float(np.median(t)) for t in times)


def _one_thread(kernel):
    def run():
        previous = _compiled.get_num_threads()
        _compiled.set_num_threads(1)
        try:
            kernel()
        finally:
            _compiled.set_num_threads(previous)

    return run


def bench_pinhole_inversion(quick: bool) -> list[Row]:
    from camgeo.camera.models import _pinhole_kernels as numba_kernels

    core = _compiled.core("camera")
    threads = _compiled.get_num_threads()
    rows = []
    for name, model, size in _lenses():
        model.unproject(np.zeros((1, 2)))  # builds the table and the kernel arguments
        arguments = model._kernel_arguments
        for count in (1000,) if quick else (1000, 100_000):
            pixels = _pixels(size, count)
            n = pixels.shape[0]
            # Distorted normalized points of the same pixels, for undistort.
            K_inv = np.linalg.inv(np.asarray(model.K))
            distorted = np.ascontiguousarray((pixels @ K_inv[:2, :2].T) + K_inv[:2, 2])
            for label, out_width, ours, theirs, points, args in (
                (
                    "unproject",
                    3,
                    core.pinhole_unproject,
                    numba_kernels.unproject,
                    pixels,
                    arguments,
                ),
                (
                    "undistort",
                    2,
                    core.pinhole_undistort,
                    numba_kernels.undistort,
                    distorted,
                    arguments[1:],
                ),
            ):
                out_c, valid_c = np.empty((n, out_width)), np.empty(n, dtype=bool)
                out_n, valid_n = np.empty((n, out_width)), np.empty(n, dtype=bool)

                def cpp(ours=ours, points=points, args=args, out=out_c, valid=valid_c):
                    ours(points, *args, out, valid)

                def nb(theirs=theirs, points=points, args=args, out=out_n, valid=valid_n):
                    theirs(points, *args, out, valid)

                one = _one_thread(cpp)
                one()
                nb()
                error = float(np.max(np.abs(out_c - out_n)))
                flips = int(np.count_nonzero(valid_c != valid_n))
                t_one, t_numba = _paired(one, nb, quick, clock=time.thread_time)
                rows.append(
                    Row(
                        f"pinhole {label}, {name} (C++ 1 thread vs numba)",
                        f"{n} px",
                        t_one,
                        "numba",
                        t_numba,
                        error,
                        float(flips),
                        "max |diff| / flipped valid",
                    )
                )
                if count >= 100_000 and threads > 1:
                    t_all, t_numba = _paired(cpp, nb, quick)
                    rows.append(
                        Row(
                            f"pinhole {label}, {name} (C++ {threads} threads vs numba)",
                            f"{n} px",
                            t_all,
                            "numba",
                            t_numba,
                            error,
                            float(flips),
                            "max |diff| / flipped valid",
                        )
                    )
    return rows


def _map_cases():
    rational, size = strong_rational_lens()
    tilted, _ = random_pinhole_model(np.random.default_rng(5), 14, (640, 480), skew=True)
    fisheye, fisheye_size = example_fisheye_lens()
    turn = so3.exp(np.array([0.05, -0.1, 0.02]))
    return [
        ("rational", Camera(rational, None, size).scaled(640 / size[0]), None),
        ("14 coefficients, rotated", Camera(tilted, None, (640, 480)), turn),
        ("fisheye", Camera(fisheye, None, fisheye_size).scaled(0.5), None),
    ]


def bench_undistortion_maps(quick: bool) -> list[Row]:
    from camgeo.imaging import _undistort_kernels as numba_kernels

    core = _compiled.core("imaging")
    threads = _compiled.get_num_threads()
    pool = ThreadPoolExecutor(max_workers=threads)
    rows = []
    for name, camera, turn in _map_cases():
        camera = camera.scaled(0.25) if quick else camera
        width, height = camera.image_size
        new_camera = _undistort._undistorted_camera(camera)
        kernel, arguments = _undistort._map_kernel_arguments(camera, new_camera, turn)
        outputs = [
            (
                np.empty((height, width), np.float32),
                np.empty((height, width), np.float32),
                np.empty((height, width), bool),
                np.empty((height, width), bool),
            )
            for _ in range(2)
        ]
        ours = getattr(core, kernel)
        theirs = (
            numba_kernels.pinhole_rows if kernel == "pinhole_map" else numba_kernels.fisheye_rows
        )

        def cpp(ours=ours, arguments=arguments, out=outputs[0]):
            ours(*arguments, *out)

        def nb_rows(start, stop, theirs=theirs, arguments=arguments, out=outputs[1]):
            theirs(start, stop, *arguments, *out)

        def nb(nb_rows=nb_rows, height=height):
            nb_rows(0, height)

        def nb_bands(nb_rows=nb_rows, height=height):
            edges = [round(height * i / threads) for i in range(threads + 1)]
            futures = [
                pool.submit(nb_rows, a, b)
                for a, b in zip(edges[:-1], edges[1:], strict=True)
                if b > a
            ]
            for future in futures:
                future.result()

        one = _one_thread(cpp)
        one()
        nb()
        ok = outputs[0][2]
        error = float(
            max(np.max(np.abs(outputs[0][i][ok] - outputs[1][i][ok]), initial=0.0) for i in (0, 1))
        )
        flips = sum(int(np.count_nonzero(outputs[0][i] != outputs[1][i])) for i in (2, 3))
        size_text = f"{width}x{height}"
        unit = "max |diff| px / flipped masks"
        t_one, t_numba = _paired(one, nb, quick, clock=time.thread_time)
        rows.append(
            Row(
                f"undistortion map ({kernel}), {name} (C++ 1 thread vs numba)",
                size_text,
                t_one,
                "numba",
                t_numba,
                error,
                float(flips),
                unit,
            )
        )
        if threads > 1:
            t_all, t_bands = _paired(cpp, nb_bands, quick)
            rows.append(
                Row(
                    f"undistortion map ({kernel}), {name} (C++ vs numba, {threads} threads)",
                    size_text,
                    t_all,
                    f"numba in {threads} bands",
                    t_bands,
                    error,
                    float(flips),
                    unit,
                )
            )
    pool.shutdown()
    return rows


BENCHMARKS = [bench_pinhole_inversion, bench_undistortion_maps]

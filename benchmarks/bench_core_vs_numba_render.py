"""The compiled core against the numba kernels it replaces: the renderer's six kernels.

Runs only while the numba kernels (``camgeo.render._kernels``) still exist: the port
keeps them until this comparison is recorded in ``RESULTS.md``. Each kernel runs on
the inputs of one 640x480 pinhole render (fx = 500 px) of a UV sphere of about 5,000
and 50,000 triangles filling most of the view (textured, with vertex and face colors for
the three shading kernels); both sides get the same inputs (the C++ set-up and binning
outputs feed both tracers). The C++ rows run on one thread, as numba does; the last
row of each size is the C++ tracer on ``camgeo.get_num_threads()`` threads. The two
sides are timed alternately, call by call, so that on a shared machine both see the
same load (medians of 21 calls each). Error: the
largest absolute difference of the outputs (0 = identical to the last bit), and for
bin_triangles the number of differing candidate entries.
"""

from __future__ import annotations

import gc
import time

import numpy as np
from _harness import Row

import camgeo
from camgeo import Pose, _compiled
from camgeo.camera import create_camera
from camgeo.render import pixel_rays, random_texture, sphere
from camgeo.render._layout import CONE_COLUMNS, TRI_COLUMNS


def _inputs(segments):
    camera = create_camera(fx=500.0, image_size=(640, 480))
    texture = random_texture((1024, 512), rng=20240611)
    mesh = sphere(1.0, segments=segments, texture=texture)
    vertices_cam = np.ascontiguousarray(mesh.transformed(Pose(np.eye(3), [0.0, 0.0, 2.2])).vertices)
    return camera, mesh, vertices_cam, pixel_rays(camera)


def _paired_medians(ours, theirs, *, quick: bool, repeat: int = 21) -> tuple[float, float]:
    """Median times of ``ours()`` and ``theirs()``, called alternately (after two warm-ups
    each) so that both see the same load of a shared machine; gc paused while timing."""
    if quick:
        repeat = 1
    else:
        for _ in range(2):
            ours(), theirs()
    times = ([], [])
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            for fn, record in ((ours, times[0]), (theirs, times[1])):
                start = time.perf_counter()
                fn()
                record.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return tuple(sorted(record)[len(record) // 2] for record in times)


def _max_difference(ours, theirs) -> float:
    return float(
        max(
            np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)))
            for a, b in zip(ours, theirs, strict=True)
        )
    )


def _kernel_rows(segments, quick: bool, threads: int) -> list[Row]:
    """The rows of one mesh size: each kernel on one thread, then the tracer on ``threads``."""
    from camgeo.render import _kernels as numba_kernels

    kernels = _compiled.core("render")
    camera, mesh, vertices_cam, rays = _inputs(segments)
    faces, skip = mesh.faces, mesh.degenerate
    num = faces.shape[0]
    size = f"640x480, {num} triangles"
    rows = []

    def row(name, ours, theirs, error, unit="max abs difference", label=size):
        ours_s, theirs_s = _paired_medians(ours, theirs, quick=quick)
        rows.append(
            Row(f"{name} (C++ vs numba)", label, ours_s, "numba", theirs_s, error, 0.0, unit)
        )

    camgeo.set_num_threads(1)
    tri = np.empty((num, TRI_COLUMNS))
    cone = np.empty((num, CONE_COLUMNS))
    status = np.empty(num, np.int8)

    def setup():
        kernels.setup_triangles(vertices_cam, faces, skip, False, tri, cone, status)

    def numba_setup():
        return numba_kernels.setup_triangles(vertices_cam, faces, skip, False)

    setup()
    row("setup_triangles", setup, numba_setup, _max_difference((tri, cone, status), numba_setup()))

    tree = (rays._nodes, rays._level_offsets, rays._level_dims, rays._tiles.shape[0])
    offsets, candidates = kernels.bin_triangles(cone, status, *tree)
    their_offsets, their_candidates = numba_kernels.bin_triangles(cone, status, *tree)
    mismatch = float(np.count_nonzero(offsets != their_offsets))
    if candidates.shape == their_candidates.shape:
        mismatch += np.count_nonzero(candidates != their_candidates)
    else:
        mismatch += abs(candidates.size - their_candidates.size)
    row(
        "bin_triangles",
        lambda: kernels.bin_triangles(cone, status, *tree),
        lambda: numba_kernels.bin_triangles(cone, status, *tree),
        mismatch,
        "differing entries",
        f"{size}, {candidates.size} candidates",
    )

    height, width = rays.height, rays.width
    owner = np.zeros(num, np.int64)
    starts = np.array([0, num], np.int64)
    ours, theirs = _trace_outputs(height, width), _trace_outputs(height, width)
    args = (rays._tiles, offsets, candidates, tri, owner, starts, rays._grid[0], True, 0.25)

    def trace():
        kernels.trace_tiles(*args, *ours)

    def numba_trace():
        numba_kernels.trace_tiles(*args, *theirs)

    trace()
    numba_trace()
    traced = _max_difference(ours, theirs)
    row("trace_tiles", trace, numba_trace, traced)

    mesh_id, triangle_id, weights = ours[2], ours[3], ours[4]
    rng = np.random.default_rng(0)
    vertex_colors = rng.uniform(0, 1, (mesh.num_vertices, 3))
    face_colors = rng.uniform(0, 1, (num, 3))
    texture_args = (mesh_id, triangle_id, weights, 0, faces, mesh.uv, mesh.texture, 1 / 255)
    shadings = [
        ("shade_vertex", (mesh_id, triangle_id, weights, 0, faces, vertex_colors)),
        ("shade_face", (mesh_id, triangle_id, 0, face_colors)),
        ("shade_texture", texture_args),
    ]
    for name, shade_args in shadings:
        ours_fn, theirs_fn = getattr(kernels, name), getattr(numba_kernels, name)
        mine, other = np.zeros((height, width, 3)), np.zeros((height, width, 3))
        ours_fn(*shade_args, mine)
        theirs_fn(*shade_args, other)
        row(
            name,
            lambda f=ours_fn, a=shade_args, o=mine: f(*a, o),
            lambda f=theirs_fn, a=shade_args, o=other: f(*a, o),
            _max_difference([mine], [other]),
        )

    camgeo.set_num_threads(threads)
    row(f"trace_tiles, {threads} threads", trace, numba_trace, traced)
    return rows


def _trace_outputs(height: int, width: int) -> list[np.ndarray]:
    """distance, depth, mesh_id, triangle_id, weights, light for trace_tiles."""
    return [
        np.empty((height, width)),
        np.empty((height, width)),
        np.empty((height, width), np.int32),
        np.empty((height, width), np.int32),
        np.empty((height, width, 3)),
        np.empty((height, width)),
    ]


def bench_render_kernels(quick: bool) -> list[Row]:
    """Each renderer kernel, C++ against numba, at about 5,000 and 50,000 triangles."""
    previous = camgeo.get_num_threads()
    rows = []
    try:
        for segments in [(10, 11)] if quick else [(50, 51), (158, 159)]:
            rows += _kernel_rows(segments, quick, previous)
    finally:
        camgeo.set_num_threads(previous)
    return rows


BENCHMARKS = [bench_render_kernels]

"""The compiled core against the numba kernels it replaces: bundle adjustment, assembly, Schur.

Runs only while the numba kernels still exist (``reconstruction/_bundle_kernels.py``,
``optim/_assembly_kernels.py``, ``optim/_schur_kernels_numba.py``): the port keeps them
until this comparison is recorded in ``RESULTS.md``. Each kernel runs on the inputs of the
first iteration of a real ``bundle_adjust`` (captured from the assembly and the linear
solver), on two problems:

- synthetic (``camgeo.testing.bundle_scenes``, seed 0): 20 cameras x 5,000 points, poses
  and points (40,000 observations; 120 columns in the reduced camera system);
- BAL ladybug-49, the 1,800-point subset (``camgeo.testing.data``), with f, k1, k2
  refined per camera (a second rest family coupled with the points).

The C++ kernels run on ``camgeo.get_num_threads()`` threads (the cores of this process);
the threaded ones get a second row on one thread. Error: the largest absolute difference
between the two outputs (0 = the same bits).
"""

from __future__ import annotations

import gc
import time
import warnings

import numpy as np
from _harness import Row

import camgeo
from camgeo import _compiled
from camgeo.optim import assembly as assembly_module
from camgeo.optim import schur
from camgeo.reconstruction.bundle import _kernel_params, bundle_adjust
from camgeo.testing.bundle_scenes import make_bundle_scene
from camgeo.testing.data import data_path, has_data


def _problems(quick: bool):
    """(label, cameras, points_world, observations, options) of each problem."""
    sizes = (6, 300) if quick else (20, 5000)
    scene = make_bundle_scene(0, num_cameras=sizes[0], num_points=sizes[1])
    yield (
        f"{sizes[0]} cams x {sizes[1]:,} pts",
        scene.cameras_start,
        scene.points_start,
        scene.observations,
        {},
    )
    if has_data("bal-ladybug-49"):
        from camgeo.io.bal import read_bal

        problem = read_bal(data_path("bal-ladybug-49", "problem-49-7776-pre-shrink-1800.txt"))
        yield (
            f"BAL {problem.num_images} cams x {problem.num_points:,} pts, f k1 k2",
            problem.cameras,
            problem.points_world,
            problem.observations,
            {"refine_intrinsics": ("f", "k1", "k2"), "intrinsics_groups": "per_camera"},
        )


def _capture(cameras, points_world, observations, options):
    """The first assembly with its whitened outputs, and the first NormalEquations."""
    captured = {}
    build = assembly_module.Assembly.build

    def recording_build(self, outputs):
        captured.setdefault("assembly", (self, outputs))
        return build(self, outputs)

    def recorder(equations):
        captured.setdefault("equations", equations)
        return schur.solve_schur(equations, eliminate="points_world")

    assembly_module.Assembly.build = recording_build
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BAL's start has points behind cameras: masked
            bundle_adjust(
                cameras, points_world, observations, linear_solver=recorder, max_iterations=1,
                **options,
            )  # fmt: skip
    finally:
        assembly_module.Assembly.build = build
    return captured["assembly"], captured["equations"]


def _difference(ours, theirs) -> float:
    if isinstance(ours, (tuple, list)):
        return max((_difference(a, b) for a, b in zip(ours, theirs, strict=True)), default=0.0)
    ours, theirs = np.asarray(ours), np.asarray(theirs)
    if ours.shape != theirs.shape:
        return float("inf")
    if ours.size == 0:
        return 0.0
    return float(np.max(np.abs(ours.astype(np.float64) - theirs.astype(np.float64))))


class _Rows:
    """Times a C++ kernel and its numba twin on the same inputs, and appends the rows."""

    def __init__(self, label: str, quick: bool):
        self.label, self.quick, self.rows = label, quick, []

    def add(self, name, setup, *, threaded=False, repeat=21):
        """``setup(cpp: bool) -> (run, outputs)``: a call writing into fresh ``outputs``
        (None: what the call returns).

        Each side runs once on fresh outputs for the error, then is timed (outputs that
        accumulate keep accumulating: the work per call is the same).
        """
        run_cpp, outputs_cpp = setup(True)
        run_numba, outputs_numba = setup(False)
        results_cpp, results_numba = run_cpp(), run_numba()
        error = _difference(
            results_cpp if outputs_cpp is None else outputs_cpp,
            results_numba if outputs_numba is None else outputs_numba,
        )
        counts = [camgeo.get_num_threads()]
        if threaded and counts[0] > 1:
            counts.append(1)
        numba_s, cpp_s = _interleaved(run_numba, run_cpp, counts, 1 if self.quick else repeat)
        for count, seconds in zip(counts, cpp_s, strict=True):
            threads = f"{count} thread" + ("s" if count > 1 else "")
            self.rows.append(
                Row(f"{name} (C++ vs numba)", f"{self.label}; C++ on {threads}", seconds,
                    "numba", numba_s, error, 0.0, "max abs difference")
            )  # fmt: skip


def _interleaved(run_numba, run_cpp, counts, repeat):
    """Median times of numba and of C++ on each thread count, run alternately.

    Alternating gives both sides the same machine: on the shared 2-core machine measured,
    the load changed within seconds (as in ``bench_bundle._interleaved``). Garbage
    collection is paused, and each side runs twice untimed first.
    """
    previous = camgeo.get_num_threads()
    enabled = gc.isenabled()
    gc.disable()
    times = [[] for _ in range(len(counts) + 1)]
    try:
        for _ in range(2 if repeat > 1 else 0):
            run_numba()
            run_cpp()
        for _ in range(repeat):
            start = time.perf_counter()
            run_numba()
            times[0].append(time.perf_counter() - start)
            for k, count in enumerate(counts):
                camgeo.set_num_threads(count)
                start = time.perf_counter()
                run_cpp()
                times[k + 1].append(time.perf_counter() - start)
            camgeo.set_num_threads(previous)
    finally:
        camgeo.set_num_threads(previous)
        if enabled:
            gc.enable()
    medians = [float(np.median(t)) for t in times]
    return medians[0], medians[1:]


def _reprojection_rows(out: _Rows, cameras, points_world, observations, refined):
    from camgeo.reconstruction import _bundle_kernels as numba_kernels

    core = _compiled.core("reconstruction")
    rotations = np.ascontiguousarray(np.stack([c.cam_from_world.rotation for c in cameras]))
    translations = np.ascontiguousarray(np.stack([c.cam_from_world.translation for c in cameras]))
    params = _kernel_params(np.stack([np.asarray(c.model.params) for c in cameras]))
    points = np.ascontiguousarray(points_world, dtype=np.float64)
    pt, cam = observations.point_idx, observations.image_idx
    pixels = np.ascontiguousarray(observations.pixels)
    args = (points, rotations, translations, params, pt, cam, pixels)
    m, k = len(pt), len(refined)

    def reprojection(cpp):
        kernels = core if cpp else numba_kernels
        result = [np.empty((m, 2)), np.empty((m, 2, 6)), np.empty((m, 2, 3)), np.empty((m, 2, k))]
        return lambda: kernels.pinhole_reprojection(*args, refined, *result), result

    def residuals(cpp):
        kernels = core if cpp else numba_kernels
        result = [np.empty((m, 2)), np.empty(m)]
        return lambda: kernels.pinhole_residuals_and_depths(*args, *result), result

    out.add("pinhole_reprojection", reprojection, threaded=True)
    out.add("pinhole_residuals_and_depths", residuals, threaded=True)


def _assembly_rows(out: _Rows, assembly, outputs):
    from camgeo.optim import _assembly_kernels as numba_kernels

    core = _compiled.core("optim")
    symmetric, products = [], []
    for term in assembly.terms:
        reducer = term.reducer
        jacobians = outputs[term.group][1]
        x, y = jacobians[term.k], jacobians[term.l]
        if not reducer.compiled or reducer.mode == "sum" or x is None or y is None:
            continue
        if term.transpose:
            x, y = y, x
        shape = (len(assembly.pattern.pairs[term.pair][0]), x.shape[2], y.shape[2])
        x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
        (symmetric if term.k == term.l else products).append((shape, reducer.row_slots, x, y))
    gradients = []
    steps = []
    for refs in assembly.refs:
        for ref in refs:
            residuals, jacobians = outputs[ref.group]
            jacobian = jacobians[ref.k]
            if jacobian is None or not ref.reducer.compiled:
                continue
            family = assembly.layout[ref.family]
            jacobian, residuals = np.ascontiguousarray(jacobian), np.ascontiguousarray(residuals)
            gradients.append(((family.num_blocks, family.dim), ref.reducer.row_slots, jacobian,
                              residuals))  # fmt: skip
            step = np.random.default_rng(ref.family).standard_normal(
                (family.num_blocks, family.dim)
            )
            steps.append((residuals.shape, jacobian, step, ref.reducer.row_slots))

    def symmetric_setup(cpp):
        kernels = core if cpp else numba_kernels
        targets = [np.zeros(shape) for shape, *_ in symmetric]

        def run():
            for target, (_, slots, x, _) in zip(targets, symmetric, strict=True):
                kernels.accumulate_symmetric(target, slots, x)

        return run, targets

    def products_setup(cpp):
        kernels = core if cpp else numba_kernels
        targets = [np.zeros(shape) for shape, *_ in products]

        def run():
            for target, (_, slots, x, y) in zip(targets, products, strict=True):
                kernels.accumulate_products(target, slots, x, y)

        return run, targets

    def gradient_setup(cpp):
        kernels = core if cpp else numba_kernels
        targets = [np.zeros(shape) for shape, *_ in gradients]

        def run():
            for target, (_, slots, jacobian, residuals) in zip(targets, gradients, strict=True):
                kernels.accumulate_gradient(target, slots, jacobian, residuals)

        return run, targets

    def step_setup(cpp):
        kernels = core if cpp else numba_kernels
        targets = [np.zeros(shape) for shape, *_ in steps]

        def run():
            for target, (_, jacobian, step, index) in zip(targets, steps, strict=True):
                kernels.accumulate_step(target, jacobian, step, index)

        return run, targets

    rows = sum(len(slots) for _, slots, *_ in symmetric)
    out.add(f"accumulate_symmetric ({len(symmetric)} terms, {rows:,} rows)", symmetric_setup)
    rows = sum(len(slots) for _, slots, *_ in products)
    out.add(f"accumulate_products ({len(products)} terms, {rows:,} rows)", products_setup)
    out.add(f"accumulate_gradient ({len(gradients)} blocks refs)", gradient_setup)
    out.add(f"accumulate_step ({len(steps)} blocks refs)", step_setup)


def _schur_rows(out: _Rows, equations):
    from camgeo.optim import _schur_kernels_numba as numba_kernels

    core = _compiled.core("optim")
    s = schur._structure(equations.pattern, "points_world")
    parts = schur._Parts(s, equations)
    counts = np.diff(s.ent_ptr)
    num_records = int(np.sum(counts * (counts + 1) // 2))
    batch = max(16, int(schur.BATCH_BYTES / (8 * s.dim_e * max(s.num_rows / s.num_e, 1.0))))
    ent = (s.ent_ptr, s.ent_block, s.ent_row, s.ent_col, s.ent_dim)

    def records(cpp):
        if not cpp:
            return lambda: numba_kernels._pair_records(
                *ent, s.num_rest_blocks, batch, num_records
            ), None
        num_batches = -(-s.num_e // batch)

        def run():
            pair_ptr = np.empty(num_records + 1, np.int64)
            pair_col = np.empty((num_records, 2), np.int64)
            pair_dim = np.empty((num_records, 2), np.int64)
            rec_a = np.empty(num_records, np.int64)
            rec_b = np.empty(num_records, np.int64)
            batch_ptr = np.zeros(num_batches + 1, np.int64)
            n = core.pair_records(*ent, s.num_rest_blocks, batch, pair_ptr, pair_col, pair_dim,
                                  rec_a, rec_b, batch_ptr)  # fmt: skip
            return pair_ptr[: n + 1], pair_col[:n], pair_dim[:n], rec_a, rec_b, batch_ptr

        return run, None

    de, ne = s.dim_e, s.num_e
    c_blocks = np.zeros((ne, de, de))
    c_blocks[s.c_rows] = equations._values[(s.eliminated, s.eliminated)]
    c_blocks[:, np.arange(de), np.arange(de)] += equations.shift[s.e_columns].reshape(ne, de)

    def invert(cpp):
        result = [np.empty_like(c_blocks), np.zeros_like(c_blocks)]
        kernel = core.invert_point_blocks if cpp else numba_kernels._invert_point_blocks
        return lambda: kernel(c_blocks, *result), result

    src, transposed = s.source(parts.values)
    src = np.ascontiguousarray(src)

    def gather(cpp):
        result = [np.empty((de, s.num_rows)), parts.b_r.copy()]
        kernel = core.gather_rows if cpp else numba_kernels._gather_rows
        args = (s.row_ptr, s.row_col, s.ent_src, s.ent_row, s.ent_dim, src, transposed,
                parts.l_inv, parts.b_e)  # fmt: skip
        return lambda: kernel(*args, *result), result

    pairs = s.block_pairs()
    rest = schur._rest_matrix(s, parts)

    def products(cpp):
        result = [rest.copy()]
        kernel = core.pair_products if cpp else numba_kernels._pair_products
        return lambda: kernel(result[0], *pairs, parts.v, parts.v), result

    rng = np.random.default_rng(1)
    x_r = rng.standard_normal(s.rest_size)

    def back(cpp):
        result = [np.empty((ne, de))]
        kernel = core.back_substitute if cpp else numba_kernels._back_substitute
        args = (x_r, s.row_ptr, s.row_col, parts.v, parts.l_inv, parts.b_e)
        return lambda: kernel(*args, *result), result

    def implicit(cpp):
        result = [np.zeros(s.rest_size)]
        kernel = core.implicit_product if cpp else numba_kernels._implicit_product
        return lambda: kernel(x_r, s.row_ptr, s.row_col, parts.v, *result), result

    def diagonal(cpp):
        result = [np.zeros((s.num_rest_blocks, s.dmax, s.dmax))]
        kernel = core.diagonal_blocks if cpp else numba_kernels._diagonal_blocks
        args = (s.row_ptr, s.row_block, s.row_pos, parts.v, parts.v)
        return lambda: kernel(*args, *result), result

    out.add(f"Schur pair_records ({num_records:,} records)", records)
    out.add(f"Schur invert_point_blocks ({ne:,} blocks)", invert, threaded=True)
    out.add(f"Schur gather_rows ({s.num_rows:,} rows)", gather)
    out.add(
        f"Schur pair_products ({len(pairs[0]) - 1:,} groups, {s.rest_size} columns)",
        products,
        threaded=True,
    )
    out.add("Schur back_substitute", back, threaded=True)
    out.add("Schur implicit_product", implicit)
    out.add("Schur diagonal_blocks", diagonal)


def bench_core_vs_numba_bundle(quick: bool) -> list[Row]:
    rows = []
    for label, cameras, points_world, observations, options in _problems(quick):
        out = _Rows(label, quick)
        (assembly, outputs), equations = _capture(cameras, points_world, observations, options)
        refined = np.array([-1, 4, 5] if options else [], np.int64)
        _reprojection_rows(out, cameras, points_world, observations, refined)
        _assembly_rows(out, assembly, outputs)
        _schur_rows(out, equations)
        rows += out.rows
    return rows


BENCHMARKS = [bench_core_vs_numba_bundle]

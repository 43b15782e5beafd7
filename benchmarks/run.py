"""Run camgeo's benchmarks and print one table of camgeo against the reference libraries.

    python benchmarks/run.py [--only NAME] [--quick] [--json FILE] [--dir DIR]

Imports every ``bench_*.py`` of the benchmarks folder and runs each function
of its ``BENCHMARKS`` list (``f(quick) -> list[Row]``, see ``_harness.py``),
or only those whose ``module.function`` name contains NAME. A full run (no
``--quick``, no ``--only``) writes the table with the machine and the library
versions to ``RESULTS.md`` beside the benchmarks; ``--quick`` runs each once
at a small size to keep them working and never writes RESULTS.md. A
benchmark that raises is reported and makes the run exit 1, after the
others have run. The method is in ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # _harness, and the bench_* modules of the default folder

try:
    import camgeo  # noqa: F401
except ImportError:  # a source checkout that is not installed
    sys.path.insert(0, str(HERE.parent / "src"))

from camgeo.io import atomic_write, write_text_atomic  # noqa: E402

LIBRARIES = {
    "numpy": "numpy",
    "scipy": "scipy",
    "opencv": "opencv-python-headless",
    "torch": "torch",
    "array-api-compat": "array-api-compat",
    "poselib": "poselib",
    "pycolmap": "pycolmap",
    "kornia": "kornia",
    "camgeo": "camgeo",
}
COLUMNS = (
    "operation",
    "size",
    "camgeo",
    "reference",
    "reference time",
    "ratio",
    "camgeo error",
    "reference error",
)


def discover(folder: Path) -> list[str]:
    """The names of the benchmark modules in ``folder``, sorted."""
    return sorted(path.stem for path in folder.glob("bench_*.py"))


def format_ratio(ratio: float) -> str:
    """Two decimals, or two significant digits for ratios too small to show that way."""
    if not math.isfinite(ratio):
        return "-"
    return f"{ratio:.2f}x" if ratio >= 0.01 else f"{ratio:.1e}x"


def format_time(seconds: float) -> str:
    """A duration with a unit that keeps three significant digits readable."""
    if not math.isfinite(seconds):
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def format_error(error: float, unit: str) -> str:
    if error is None or not math.isfinite(error):
        return "-"
    return f"{error:.2g} {unit}".rstrip()


def table(rows: list) -> str:
    """The rows as one Markdown table (printed, and written to RESULTS.md)."""
    cells = [COLUMNS]
    for row in rows:
        ratio = row.camgeo_s / row.reference_s if row.reference_s > 0 else math.nan
        cells.append(
            (
                row.operation,
                row.size,
                format_time(row.camgeo_s),
                row.reference,
                format_time(row.reference_s),
                format_ratio(ratio),
                format_error(row.camgeo_error, row.error_unit),
                format_error(row.reference_error, row.error_unit),
            )
        )
    widths = [max(len(line[i]) for line in cells) for i in range(len(COLUMNS))]

    def line(values):
        return "| " + " | ".join(v.ljust(w) for v, w in zip(values, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule, *(line(values) for values in cells[1:])])


def cpu_model() -> str:
    try:
        for text in Path("/proc/cpuinfo").read_text().splitlines():
            if text.lower().startswith(("model name", "hardware")):
                return text.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def versions() -> dict[str, str]:
    """Installed versions of the libraries the benchmarks compare (read without importing them)."""
    from importlib import metadata

    found = {}
    for name, distribution in LIBRARIES.items():
        try:
            found[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    if found["camgeo"] == "not installed":
        found["camgeo"] = getattr(camgeo, "__version__", "unknown") + " (source)"
    return found


def blas() -> list[str]:
    """The BLAS kernels NumPy runs (threadpoolctl, where installed) and the OpenBLAS overrides."""
    lines = []
    try:
        import numpy  # noqa: F401  (threadpoolctl sees only loaded libraries)
        from threadpoolctl import threadpool_info

        for pool in threadpool_info():
            if pool.get("user_api") == "blas":
                lines.append(
                    f"{pool.get('internal_api')} {pool.get('version')}, "
                    f"kernel {pool.get('architecture')}, {pool.get('num_threads')} threads"
                )
    except ImportError:
        lines.append("threadpoolctl not installed: kernel unknown")
    for variable in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OMP_NUM_THREADS"):
        if os.environ.get(variable):
            lines.append(f"{variable}={os.environ[variable]}")
    return lines


def machine() -> dict[str, object]:
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "blas": blas(),
    }


#: What follows this line in RESULTS.md is kept by a full run: measurements that cannot be
#: rerun (the numba kernels the compiled core replaced), recorded once, with their date.
RECORDED_MARKER = "<!-- recorded once: run.py keeps everything below this line -->"


def recorded_section(page: str) -> str:
    """The part of an earlier RESULTS.md from ``RECORDED_MARKER`` on ("" without one)."""
    position = page.find(RECORDED_MARKER)
    return "" if position < 0 else page[position:]


def results_page(rows: list, seconds: float, recorded: str = "") -> str:
    about = machine()
    lines = [
        "# Benchmark results",
        "",
        "Written by `python benchmarks/run.py` (the method: `benchmarks/README.md`).",
        "Times are medians; ratio = camgeo / reference (below 1: camgeo is faster);",
        "errors are against the ground truth. Do not edit by hand: rerun the script.",
        "",
        table(rows),
        "",
        "## Machine",
        "",
        f"- CPU: {about['cpu']}, {about['cores']} cores",
        f"- OS: {about['os']}",
        f"- Python: {about['python']}",
        *(f"- BLAS: {line}" for line in about["blas"]),
        "",
        "## Libraries",
        "",
        *(f"- {name}: {version}" for name, version in versions().items()),
        "",
        f"Run on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} in {seconds:.0f} s.",
        "",
    ]
    if recorded:
        lines += [recorded.rstrip("\n"), ""]
    return "\n".join(lines)


def _finite_or_none(value):
    return value if isinstance(value, int | str) or math.isfinite(value) else None


def json_rows(rows: list, quick: bool) -> dict:
    return {
        "quick": quick,
        "machine": machine(),
        "versions": versions(),
        "rows": [
            {
                "benchmark": row_name,
                "operation": row.operation,
                "size": row.size,
                "camgeo_s": _finite_or_none(row.camgeo_s),
                "reference": row.reference,
                "reference_s": _finite_or_none(row.reference_s),
                "ratio": _finite_or_none(row.camgeo_s / row.reference_s)
                if row.reference_s > 0
                else None,
                "camgeo_error": _finite_or_none(row.camgeo_error),
                "reference_error": _finite_or_none(row.reference_error),
                "error_unit": row.error_unit,
            }
            for row_name, row in rows
        ],
    }


def run(folder: Path, only: str | None, quick: bool) -> tuple[list, list[str], int]:
    """Run the benchmarks; return ``([(name, row), ...], failures, number run)``."""
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    rows, failures, count = [], [], 0
    for module_name in discover(folder):
        try:
            module = importlib.import_module(module_name)
            benchmarks = list(module.BENCHMARKS)
        except Exception:  # a broken module fails the run, the others still run
            failures.append(module_name)
            print(f"FAILED to import {module_name}:\n{traceback.format_exc()}", file=sys.stderr)
            continue
        for function in benchmarks:
            name = f"{module_name}.{function.__name__}"
            if only is not None and only not in name:
                continue
            count += 1
            print(f"running {name}{' (quick)' if quick else ''} ...", file=sys.stderr, flush=True)
            try:
                rows.extend((name, row) for row in function(quick))
            except Exception:
                failures.append(name)
                print(f"FAILED {name}:\n{traceback.format_exc()}", file=sys.stderr)
    return rows, failures, count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="benchmarks/run.py",
        description="Run camgeo's benchmarks against the reference libraries and print one table.",
    )
    parser.add_argument(
        "--only", metavar="NAME", help="run the benchmarks whose name contains NAME"
    )
    parser.add_argument(
        "--quick", action="store_true", help="once, at a small size; never writes RESULTS.md"
    )
    parser.add_argument("--json", metavar="FILE", type=Path, help="also write the rows as JSON")
    parser.add_argument(
        "--dir",
        metavar="DIR",
        type=Path,
        default=HERE,
        help="the folder of bench_*.py modules (RESULTS.md is written there too)",
    )
    args = parser.parse_args(argv)
    folder = args.dir.resolve()
    start = time.perf_counter()
    rows, failures, count = run(folder, args.only, args.quick)
    seconds = time.perf_counter() - start
    if count == 0 and not failures:
        what = f"whose name contains {args.only!r}" if args.only else "(no BENCHMARKS)"
        print(f"run.py: error: no benchmark {what} in {folder}", file=sys.stderr)
        return 1
    print(table([row for _, row in rows]))
    mode = " (quick)" if args.quick else ""
    print(f"\n{count} benchmarks, {len(rows)} rows, {seconds:.1f} s{mode}")
    if args.json is not None:
        with atomic_write(args.json, "w") as file:
            json.dump(json_rows(rows, args.quick), file, indent=2)
            file.write("\n")
        print(f"wrote {args.json}")
    if failures:
        print(f"FAILED: {', '.join(failures)}", file=sys.stderr)
        return 1
    if args.quick:
        print("quick mode: RESULTS.md not written")
    elif args.only is not None:
        print("--only runs a subset: RESULTS.md not written (run them all to update it)")
    else:
        results = folder / "RESULTS.md"
        recorded = recorded_section(results.read_text(encoding="utf-8")) if results.exists() else ""
        write_text_atomic(results, results_page([row for _, row in rows], seconds, recorded))
        print(f"wrote {results}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""benchmarks/run.py on benchmark modules of our own (the real ones never run in the tests)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUNNER = ROOT / "benchmarks" / "run.py"

FAKE = """
from _harness import Row, median_time


def fast_sum(quick):
    n = 10 if quick else 1000
    data = list(range(n))
    camgeo_s = median_time(lambda: sum(data), quick=quick, repeat=3)
    reference_s = median_time(lambda: sum(data), quick=quick, repeat=3)
    return [Row("sum", f"N={n}", camgeo_s, "builtins", reference_s, 0.0, 1e-16, "rad")]


def no_accuracy(quick):
    return [Row("nothing", "N=1", 2e-6, "numpy", 1e-6)]
"""

BROKEN = """
def explodes(quick):
    raise RuntimeError("this benchmark is broken")
"""


def _run(folder: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
    )
    return subprocess.run(
        [sys.executable, str(RUNNER), "--dir", str(folder), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "bench_fake.py").write_text(FAKE + "\nBENCHMARKS = [fast_sum, no_accuracy]\n")
    return tmp_path


def test_run_quick_prints_one_table_and_writes_no_results(folder):
    done = _run(folder, "--quick")
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.startswith("|")]
    assert lines[0].split("|")[1].strip() == "operation"
    assert len(lines) == 4  # header, rule, two rows
    assert "1.00x" in lines[3] or "2.00x" in lines[3]
    assert "1e-16 rad" in lines[2]
    assert not (folder / "RESULTS.md").exists()


def test_run_full_writes_results_with_machine_and_versions(folder):
    done = _run(folder)
    assert done.returncode == 0, done.stderr
    page = (folder / "RESULTS.md").read_text()
    for text in ("| sum ", "cores", "Python:", "numpy:", "scipy:", "opencv:", "torch:", "camgeo:"):
        assert text in page
    assert [p.name for p in folder.iterdir() if p.name.endswith(".tmp")] == []


def test_run_full_keeps_the_recorded_section(folder):
    recorded = "<!-- recorded once: run.py keeps everything below this line -->\n\n## Kept\n\nx\n"
    (folder / "RESULTS.md").write_text("old table\n\n" + recorded)
    done = _run(folder)
    assert done.returncode == 0, done.stderr
    page = (folder / "RESULTS.md").read_text()
    assert "old table" not in page and "| sum " in page
    assert page.endswith(recorded)


def test_run_only_filters_and_json_writes_the_rows(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "rows.json"
    done = _run(folder, "--quick", "--only", "no_accuracy", "--json", str(out))
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert [row["operation"] for row in data["rows"]] == ["nothing"]
    row = data["rows"][0]
    assert row["benchmark"] == "bench_fake.no_accuracy"
    assert row["ratio"] == pytest.approx(2.0)
    assert row["camgeo_error"] is None  # NaN is not JSON
    assert data["quick"] is True and "numpy" in data["versions"]


def test_run_only_matching_nothing_fails(folder):
    done = _run(folder, "--quick", "--only", "no-such-benchmark")
    assert done.returncode == 1
    assert "no benchmark" in done.stderr


def test_a_failing_benchmark_fails_the_run_after_the_others(folder):
    (folder / "bench_broken.py").write_text(BROKEN + "\nBENCHMARKS = [explodes]\n")
    done = _run(folder)
    assert done.returncode == 1
    assert "| sum " in done.stdout  # the others still ran and printed
    assert "this benchmark is broken" in done.stderr
    assert "FAILED: bench_broken.explodes" in done.stderr
    assert not (folder / "RESULTS.md").exists()


def test_a_module_that_does_not_import_fails_the_run(folder):
    (folder / "bench_typo.py").write_text("import no_such_module_for_camgeo\nBENCHMARKS = []\n")
    done = _run(folder, "--quick")
    assert done.returncode == 1
    assert "bench_typo" in done.stderr
    assert "| sum " in done.stdout


def test_the_table_formats_times_and_errors():
    sys.path.insert(0, str(RUNNER.parent))
    try:
        import run as runner
    finally:
        sys.path.remove(str(RUNNER.parent))
    assert runner.format_time(1.5e-6) == "1.5 µs"
    assert runner.format_time(0.25) == "250 ms"
    assert runner.format_time(3.0) == "3 s"
    assert runner.format_error(float("nan"), "px") == "-"
    assert runner.format_error(2.5e-13, "px") == "2.5e-13 px"

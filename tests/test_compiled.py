"""The compiled core's switch and threads (camgeo._compiled); its kernels are tested per room."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import camgeo
from camgeo import _compiled

SRC = Path(__file__).resolve().parents[1] / "src"


def test_core_gives_each_room():
    for room in _compiled._ROOMS:
        assert _compiled.core(room).__name__ == f"camgeo._core.{room}"


def test_core_rejects_an_unknown_room():
    with pytest.raises(ValueError, match="room must be one of"):
        _compiled.core("nowhere")


def test_references_switch_off_the_fast_path_and_nest():
    assert _compiled.fast_path("camera") is not None
    with _compiled.references():
        assert _compiled.fast_path("camera") is None
        with _compiled.references():
            assert _compiled.fast_path("camera") is None
        assert _compiled.fast_path("camera") is None
    assert _compiled.fast_path("camera") is _compiled.core("camera")


def test_set_num_threads_round_trips():
    previous = camgeo.get_num_threads()
    try:
        camgeo.set_num_threads(3)
        assert camgeo.get_num_threads() == 3
    finally:
        camgeo.set_num_threads(previous)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_set_num_threads_rejects_bad_counts(bad):
    with pytest.raises(ValueError, match="n must be a whole number >= 1"):
        camgeo.set_num_threads(bad)


def _fresh(code: str, **env: str) -> subprocess.CompletedProcess:
    environment = {**os.environ, **env}
    environment["PYTHONPATH"] = os.pathsep.join(
        filter(None, [str(SRC), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=environment, check=False
    )


def test_num_threads_default_reads_the_environment():
    done = _fresh("import camgeo; print(camgeo.get_num_threads())", CAMGEO_NUM_THREADS="5")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "5"


def test_num_threads_environment_must_be_a_count():
    done = _fresh("import camgeo; camgeo.get_num_threads()", CAMGEO_NUM_THREADS="many")
    assert done.returncode != 0
    assert "CAMGEO_NUM_THREADS must be a whole number >= 1; got 'many'" in done.stderr


def test_import_camgeo_loads_no_heavy_module():
    """``import camgeo`` alone imports neither SciPy, OpenCV, a compiler nor the extension."""
    done = _fresh(
        "import sys, camgeo\n"
        "heavy = ('scipy', 'cv2', 'numba', 'llvmlite', 'torch', 'matplotlib', 'camgeo._core')\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy or m in heavy))"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"

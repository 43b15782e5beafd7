#!/usr/bin/env bash
# Rebuild camgeo._core in place (src/camgeo/_core.*.so) for a source checkout run with
# PYTHONPATH=src, without pip: incremental, seconds after a one-file change.
#
#   bash tools/build_core.sh [BUILD_DIR]     (default: build/dev)
#
# Needs cmake, ninja, nanobind and cmeel-eigen in the running Python environment
# (pip install scikit-build-core nanobind cmake ninja cmeel-eigen).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build/dev}"
python="${PYTHON:-python}"
if [[ ! -f "$build/build.ninja" ]]; then
    cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
        -DPython_EXECUTABLE="$(command -v "$python")"
fi
cmake --build "$build"

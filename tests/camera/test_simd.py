"""The compiled kernels' copies per vector width (``cpp/camera/simd.h``) compute the same bits.

The pinhole lens inversion and the undistortion maps run a copy of their loops
compiled for the widest vector unit of the CPU (SSE2, AVX2 or AVX-512), chosen at
run time; ``CAMGEO_SIMD`` caps the choice. Each capped run, in a fresh process, must
give exactly the outputs of this process's (widest) copy.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

import camgeo

_SCRIPT = """
import sys
import numpy as np
from camgeo.camera import Camera
from camgeo.imaging import undistortion_maps
from camgeo.lie import so3
from camgeo.testing.cameras import example_fisheye_lens, folding_lens, image_grid
from camgeo.testing.cameras import random_pinhole_model, strong_rational_lens
out = {}
lenses = [strong_rational_lens(), folding_lens(), random_pinhole_model(7, 14, skew=True)]
for i, (model, size) in enumerate(lenses):
    out[f"rays{i}"], out[f"valid{i}"] = model.unproject(image_grid(size, 7.0, margin=60))
    distorted = np.random.default_rng(i).uniform(-1.5, 1.5, (999, 2))
    out[f"points{i}"], out[f"ok{i}"] = model.undistort(distorted)
turn = so3.exp(np.array([0.3, -0.5, 0.2]))
sources = [random_pinhole_model(5, 14, (96, 64)), strong_rational_lens(), example_fisheye_lens()]
for i, (model, size) in enumerate(sources):
    camera = Camera(model, None, size)
    camera = camera if size[0] < 200 else camera.scaled(0.1)
    for j, rotation in enumerate((None, turn)):
        maps = undistortion_maps(camera, src_cam_from_new_cam=rotation)
        for name in ("map_x", "map_y", "valid", "in_image"):
            out[f"{name}{i}{j}"] = getattr(maps, name)
np.savez(sys.argv[1], **out)
"""


@pytest.mark.parametrize("level", ["sse2", "avx2"])
def test_every_vector_width_computes_the_same_bits(level, tmp_path):
    env = dict(os.environ, CAMGEO_SIMD=level)
    root = str(Path(camgeo.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
    path = tmp_path / "capped.npz"
    done = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    here = tmp_path / "here.npz"
    with mock.patch.object(sys, "argv", ["-c", str(here)]):
        exec(_SCRIPT, {})
    capped, ours = np.load(path), np.load(here)
    assert sorted(capped.files) == sorted(ours.files)
    for name in ours.files:
        np.testing.assert_array_equal(capped[name], ours[name], err_msg=name)

"""Structural test of the compiled core: no main function loads numba or llvmlite.

Issue 13's acceptance: in a fresh process, after calling each main function,
neither ``numba`` nor ``llvmlite`` is in ``sys.modules`` (nothing compiles on a
first call; the kernels were compiled when camgeo was built).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

_CALLS = r"""
import sys
import numpy as np
from camgeo import (Camera, Observations, Pose, bundle_adjust, calibrate_camera, create_camera,
                    find_camera_pose, so3, triangulate_points, undistort_image)
from camgeo.epipolar import find_essential_matrix, find_fundamental_matrix, find_homography
from camgeo.render import render_mesh, sphere

rng = np.random.default_rng(0)
camera = create_camera(fx=500.0, image_size=(640, 480), distortion=(-0.1, 0.01, 0.0, 0.0))
pinhole = create_camera(fx=500.0, image_size=(640, 480))
points = rng.uniform(-1.0, 1.0, (60, 3)) + [0.0, 0.0, 6.0]
cam2_from_cam1 = Pose(so3.exp([0.02, -0.1, 0.03]), [-1.0, 0.1, 0.05])
x1 = np.asarray(pinhole.project(points)[0])
x2 = np.asarray(pinhole.project(cam2_from_cam1.apply(points))[0])
called = []
find_camera_pose(points, np.asarray(camera.project(points)[0]), camera, rng=0)
called.append("find_camera_pose")
find_essential_matrix(x1, x2, pinhole, rng=0)
called.append("find_essential_matrix")
find_fundamental_matrix(x1, x2, rng=0)
called.append("find_fundamental_matrix")
find_homography(x1[:20], x1[:20] * 1.1 + 3.0, rng=0)
called.append("find_homography")
cameras = [Camera(pinhole.model), Camera(pinhole.model, cam2_from_cam1)]
obs = Observations(np.r_[np.arange(60), np.arange(60)], np.repeat([0, 1], 60),
                   np.concatenate([x1, x2]), num_points=60, num_images=2)
triangulate_points(cameras, obs, refine=True)
called.append("triangulate_points")
bundle_adjust([Camera(pinhole.model, c.cam_from_world, (640, 480)) for c in cameras],
              points + 0.01, obs)
called.append("bundle_adjust")
grid = np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 0.03
board = np.concatenate([grid - [0.12, 0.075], np.zeros((54, 1))], axis=1)
views = [Pose(so3.exp(rng.uniform(-0.3, 0.3, 3)), [0.0, 0.0, 0.6]) for _ in range(6)]
pixels = [np.asarray(camera.project(view.apply(board))[0]) for view in views]
calibrate_camera([board] * 6, pixels, (640, 480))
called.append("calibrate_camera")
render_mesh(create_camera(fx=60.0, image_size=(80, 60)), sphere(1.0, segments=(12, 6)),
            Pose(np.eye(3), [0.0, 0.0, 3.0]))
called.append("render_mesh")
undistort_image(np.zeros((480, 640)), camera)
called.append("undistort_image")
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("numba", "llvmlite"))
print(",".join(called))
print("LOADED", loaded)
"""


def test_no_main_function_loads_numba_or_llvmlite():
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join(
        filter(None, [str(SRC), os.environ.get("PYTHONPATH", "")])
    )
    done = subprocess.run(
        [sys.executable, "-c", _CALLS],
        capture_output=True,
        text=True,
        env=environment,
        check=False,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    called, loaded = done.stdout.strip().splitlines()[-2:]
    assert called.split(",") == [
        "find_camera_pose",
        "find_essential_matrix",
        "find_fundamental_matrix",
        "find_homography",
        "triangulate_points",
        "bundle_adjust",
        "calibrate_camera",
        "render_mesh",
        "undistort_image",
    ]
    assert loaded == "LOADED []"

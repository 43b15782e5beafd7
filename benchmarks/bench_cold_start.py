"""What a user meets first: import time, first call and warm call, each in a fresh process.

For each main function, a new Python process (``python -c``) loads the inputs
with NumPy (untimed: both sides need NumPy), then times ``import camgeo`` and
the function's module, the first call, and the median of warm calls. The
reference does the same task in its own fresh process, imports included:
OpenCV for the estimators, calibration, triangulation and undistortion,
pycolmap (Ceres) for bundle adjustment, trimesh's ray caster for rendering
(at 160x120: it is pure NumPy and takes minutes for 640x480).
Compiled-code caches are whatever the installation left (camgeo's core is
compiled at install; nothing is compiled on a first call).

Three rows per function:

- ``import``: importing what the call needs (camgeo and the function's
  module, against ``import cv2`` and the like);
- ``import + first call``: what a script that calls the function once pays
  (goal: at most the reference's, 1.0x);
- ``first call - warm call``: the one-off cost of the first call (goal:
  under 0.5 s).

Errors: each side's answer against the ground truth where the task has one
(rotation error in degrees, point error, or a mean absolute difference).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _harness import Row

from camgeo import Pose, create_camera, so3

HERE = Path(__file__).resolve().parent
#: The source tree, for a checkout that is not installed (the child processes need it too).
SRC = HERE.parent / "src"

_CHILD = """
import json, sys, time
import numpy as np
data = dict(np.load(sys.argv[1]))
start = time.perf_counter()
{imports}
imported = time.perf_counter()
def call():
{call}
result = call()
first = time.perf_counter()
warm = []
for _ in range({repeat}):
    t = time.perf_counter()
    call()
    warm.append(time.perf_counter() - t)
warm.sort()
error = float("nan")
{error}
print("RESULT " + json.dumps({{
    "import": imported - start, "first": first - imported,
    "warm": warm[len(warm) // 2], "error": error}}))
"""


@dataclass(frozen=True)
class Task:
    """One main function and its reference, as code run in fresh processes."""

    name: str
    size: str
    imports: str
    call: str
    error: str
    reference: str
    reference_imports: str
    reference_call: str
    reference_error: str
    error_unit: str


def _run_child(imports: str, call: str, error: str, inputs: Path, repeat: int) -> dict:
    code = _CHILD.format(
        imports=textwrap.dedent(imports).strip(),
        call=textwrap.indent(textwrap.dedent(call).strip(), "    "),
        error=textwrap.dedent(error).strip() or "pass",
        repeat=repeat,
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SRC), env.get("PYTHONPATH", "")]))
    done = subprocess.run(
        [sys.executable, "-c", code, str(inputs)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
        check=False,
    )
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT ") :])
    raise RuntimeError(f"child process failed ({done.returncode}):\n{done.stderr[-3000:]}")


# Inputs ---------------------------------------------------------------------------------

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
DISTORTION = np.array([-0.28, 0.09, 1e-3, -5e-4, -0.01])


def _two_view(rng, n=300, outliers=0.3):
    camera = create_camera(fx=500.0, image_size=(640, 480))
    points = rng.uniform(-1.5, 1.5, (n, 3)) + [0.0, 0.0, 6.0]
    cam2_from_cam1 = Pose(so3.exp([0.02, -0.12, 0.03]), [-1.0, 0.1, 0.05])
    x1 = np.asarray(camera.project(points)[0]) + rng.normal(0.0, 0.5, (n, 2))
    x2 = np.asarray(camera.project(cam2_from_cam1.apply(points))[0])
    x2 = x2 + rng.normal(0.0, 0.5, (n, 2))
    bad = rng.random(n) < outliers
    x2[bad] = rng.uniform([0.0, 0.0], [640.0, 480.0], (int(bad.sum()), 2))
    return {
        "x1": x1,
        "x2": x2,
        "points": points,
        "R": np.asarray(cam2_from_cam1.rotation),
        "t": np.asarray(cam2_from_cam1.translation),
    }


def _pnp(rng, n=300, outliers=1 / 3):
    camera = create_camera(fx=500.0, image_size=(640, 480))
    cam_from_world = Pose(so3.exp([0.1, -0.2, 0.05]), [0.2, -0.1, 6.0])
    points = rng.uniform(-1.5, 1.5, (n, 3))
    pixels = np.asarray(camera.project(cam_from_world.apply(points))[0])
    pixels = pixels + rng.normal(0.0, 0.5, (n, 2))
    bad = rng.random(n) < outliers
    pixels[bad] = rng.uniform([0.0, 0.0], [640.0, 480.0], (int(bad.sum()), 2))
    return {
        "points": points,
        "pixels": pixels,
        "R": np.asarray(cam_from_world.rotation),
        "t": np.asarray(cam_from_world.translation),
    }


def _calibration(rng, views=10):
    from camgeo.testing import look_at

    camera = create_camera(fx=520.0, image_size=(640, 480), distortion=DISTORTION)
    grid = np.stack(np.meshgrid(np.arange(9), np.arange(6)), -1).reshape(-1, 2) * 0.025
    board = np.concatenate([grid, np.zeros((54, 1))], axis=1) - [0.1, 0.0625, 0.0]
    pixels = []
    for _ in range(views):
        eye = rng.uniform([-0.15, -0.15, -0.55], [0.15, 0.15, -0.4])
        cam_from_world = look_at(eye, rng.uniform(-0.02, 0.02, 3), up=(0.0, -1.0, 0.0))
        uv = np.asarray(camera.project(cam_from_world.apply(board))[0])
        pixels.append(uv + rng.normal(0.0, 0.1, uv.shape))
    return {"board": board, "pixels": np.stack(pixels)}


def _bundle(rng):
    from camgeo.testing import make_bundle_scene

    scene = make_bundle_scene(rng, num_cameras=10, num_points=300)
    start = scene.cameras_start
    return {
        "R": np.stack([np.asarray(c.cam_from_world.rotation) for c in start]),
        "t": np.stack([np.asarray(c.cam_from_world.translation) for c in start]),
        "points": np.asarray(scene.points_start),
        "point_idx": scene.observations.point_idx,
        "image_idx": scene.observations.image_idx,
        "pixels": scene.observations.pixels,
        "f": np.array([scene.cameras_true[0].model.params[0]]),
        "c": np.asarray(scene.cameras_true[0].model.params[2:4]),
    }


def _render(rng):
    from camgeo.render import sphere

    mesh = sphere(1.0, segments=(72, 36))
    camera = create_camera(fx=125.0, image_size=(160, 120))
    width, height = camera.image_size
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    origins, directions, _ = camera.backproject(np.stack([u.ravel(), v.ravel()], -1))
    return {
        "vertices": np.asarray(mesh.vertices) + [0.0, 0.0, 3.0],
        "faces": np.asarray(mesh.faces),
        "origins": np.asarray(origins),
        "directions": np.asarray(directions),
    }


def _undistort(rng):
    image = (rng.random((480, 640)) * 255).astype(np.uint8)
    return {"image": image, "K": K, "distortion": DISTORTION}


_ROTATION_ERROR = """
def rotation_error_deg(R, truth):
    c = (np.trace(np.asarray(R).T @ truth) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
"""

TASKS = [
    (
        Task(
            "find_camera_pose",
            "300 points, 1/3 outliers",
            "from camgeo import create_camera, find_camera_pose",
            """
            camera = create_camera(fx=500.0, image_size=(640, 480))
            return find_camera_pose(data["points"], data["pixels"], camera, rng=0)
            """,
            _ROTATION_ERROR
            + "error = rotation_error_deg(result.cam_from_world.rotation, data['R'])",
            "cv2.solvePnPRansac",
            "import cv2",
            """
            K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
            return cv2.solvePnPRansac(data["points"], data["pixels"], K, None,
                                      reprojectionError=4.0)
            """,
            _ROTATION_ERROR + "error = rotation_error_deg(cv2.Rodrigues(result[1])[0], data['R'])",
            "deg",
        ),
        _pnp,
    ),
    (
        Task(
            "find_essential_matrix",
            "300 matches, 30 % outliers",
            "from camgeo import create_camera\nfrom camgeo.epipolar import find_essential_matrix",
            """
            camera = create_camera(fx=500.0, image_size=(640, 480))
            return find_essential_matrix(data["x1"], data["x2"], camera, rng=0)
            """,
            _ROTATION_ERROR
            + "error = rotation_error_deg(result.cam2_from_cam1.rotation, data['R'])",
            "cv2.findEssentialMat + recoverPose",
            "import cv2",
            """
            K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
            E, mask = cv2.findEssentialMat(data["x1"], data["x2"], K, cv2.RANSAC, 0.9999, 1.0)
            return cv2.recoverPose(E, data["x1"], data["x2"], K, mask=mask)
            """,
            _ROTATION_ERROR + "error = rotation_error_deg(result[1], data['R'])",
            "deg",
        ),
        _two_view,
    ),
    (
        Task(
            "find_fundamental_matrix",
            "300 matches, 30 % outliers",
            "from camgeo.epipolar import find_fundamental_matrix",
            "return find_fundamental_matrix(data['x1'], data['x2'], rng=0)",
            "error = float(result.inlier_mask.sum())",
            "cv2.findFundamentalMat RANSAC",
            "import cv2",
            "return cv2.findFundamentalMat(data['x1'], data['x2'], cv2.FM_RANSAC, 1.0, 0.9999)",
            "error = float(result[1].sum())",
            "inliers",
        ),
        _two_view,
    ),
    (
        Task(
            "find_homography",
            "300 matches, 30 % outliers (a plane)",
            "from camgeo.epipolar import find_homography",
            "return find_homography(data['x1'], data['x2'], rng=0)",
            "error = float(result.inlier_mask.sum())",
            "cv2.findHomography RANSAC",
            "import cv2",
            "return cv2.findHomography(data['x1'], data['x2'], cv2.RANSAC, 3.0)",
            "error = float(result[1].sum())",
            "inliers",
        ),
        lambda rng: _planar_two_view(rng),
    ),
    (
        Task(
            "triangulate_points",
            "300 points, 2 views",
            "from camgeo import Camera, Observations, Pose, create_camera, triangulate_points",
            """
            model = create_camera(fx=500.0, image_size=(640, 480)).model
            cameras = [Camera(model), Camera(model, Pose(data["R"], data["t"]))]
            n = len(data["x1"])
            observations = Observations(
                np.concatenate([np.arange(n), np.arange(n)]), np.repeat([0, 1], n),
                np.concatenate([data["x1"], data["x2"]]), num_points=n, num_images=2)
            return triangulate_points(cameras, observations)
            """,
            "error = float(np.median(np.linalg.norm(result.points_world - data['points'], "
            "axis=1)))",
            "cv2.triangulatePoints",
            "import cv2",
            """
            K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
            P1 = K @ np.eye(3, 4)
            P2 = K @ np.concatenate([data["R"], data["t"][:, None]], axis=1)
            X = cv2.triangulatePoints(P1, P2, data["x1"].T, data["x2"].T)
            return (X[:3] / X[3]).T
            """,
            "error = float(np.median(np.linalg.norm(result - data['points'], axis=1)))",
            "median point error",
        ),
        lambda rng: _two_view(rng, outliers=0.0),
    ),
    (
        Task(
            "calibrate_camera",
            "10 views of 9x6 corners, 5 coefficients",
            "from camgeo import calibrate_camera",
            """
            views = len(data["pixels"])
            return calibrate_camera([data["board"]] * views, list(data["pixels"]), (640, 480))
            """,
            "error = abs(float(result.camera.model.params[0]) - 520.0)",
            "cv2.calibrateCamera",
            "import cv2",
            """
            views = len(data["pixels"])
            board = data["board"].astype(np.float32)
            pixels = [p.astype(np.float32) for p in data["pixels"]]
            return cv2.calibrateCamera([board] * views, pixels, (640, 480), None, None)
            """,
            "error = abs(float(result[1][0, 0]) - 520.0)",
            "px focal error",
        ),
        _calibration,
    ),
    (
        Task(
            "bundle_adjust",
            "10 cameras, 300 points",
            "from camgeo import Camera, Observations, Pose, bundle_adjust, create_camera",
            """
            model = create_camera(fx=float(data["f"][0]), cx=float(data["c"][0]),
                                  cy=float(data["c"][1]), image_size=(640, 480)).model
            cameras = [Camera(model, Pose(R, t), (640, 480))
                       for R, t in zip(data["R"], data["t"])]
            observations = Observations(data["point_idx"], data["image_idx"], data["pixels"],
                                        num_points=len(data["points"]), num_images=len(cameras))
            return bundle_adjust(cameras, data["points"], observations)
            """,
            "error = float(result.final_cost)",
            "pycolmap bundle adjustment (Ceres)",
            "import pycolmap",
            """
            rec = pycolmap.Reconstruction()
            f, (cx, cy) = float(data["f"][0]), data["c"]
            for i in range(len(data["R"])):
                rec.add_camera_with_trivial_rig(pycolmap.Camera(
                    model="SIMPLE_PINHOLE", width=640, height=480,
                    params=[f, cx + 0.5, cy + 0.5], camera_id=i + 1))
            for i, (R, t) in enumerate(zip(data["R"], data["t"])):
                rows = np.flatnonzero(data["image_idx"] == i)
                image = pycolmap.Image(name=str(i), keypoints=data["pixels"][rows] + 0.5,
                                       camera_id=i + 1, image_id=i + 1)
                rec.add_image_with_trivial_frame(
                    image, pycolmap.Rigid3d(pycolmap.Rotation3d(R), t))
            position = np.empty(len(data["image_idx"]), np.int64)
            for i in range(len(data["R"])):
                rows = np.flatnonzero(data["image_idx"] == i)
                position[rows] = np.arange(len(rows))
            for j in range(len(data["points"])):
                track = pycolmap.Track()
                for k in np.flatnonzero(data["point_idx"] == j):
                    track.add_element(int(data["image_idx"][k]) + 1, int(position[k]))
                rec.add_point3D(data["points"][j], track)
            options = pycolmap.BundleAdjustmentOptions()
            options.print_summary = False
            options.refine_focal_length = False
            options.refine_extra_params = False
            options.refine_principal_point = False
            config = pycolmap.BundleAdjustmentConfig()
            for i in range(len(data["R"])):
                config.add_image(i + 1)
            config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
            return pycolmap.create_default_bundle_adjuster(options, config, rec).solve()
            """,
            "error = float(result.ceres_summary.final_cost)",
            "final cost",
        ),
        _bundle,
    ),
    (
        Task(
            "render_mesh",
            "160x120, 5,040 triangles",
            "from camgeo import create_camera\nfrom camgeo.render import Mesh, render_mesh",
            """
            camera = create_camera(fx=125.0, image_size=(160, 120))
            return render_mesh(camera, Mesh(data["vertices"], data["faces"]))
            """,
            "error = float(result.mask.sum())",
            "trimesh ray_triangle",
            "import trimesh",
            """
            mesh = trimesh.Trimesh(data["vertices"], data["faces"], process=False)
            intersector = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
            return intersector.intersects_id(data["origins"], data["directions"],
                                             multiple_hits=False, return_locations=True)
            """,
            "error = float(len(result[0]))",
            "pixels hit",
        ),
        _render,
    ),
    (
        Task(
            "undistort_image",
            "640x480, 5 coefficients",
            "from camgeo import create_camera, undistort_image",
            """
            K = data["K"]
            camera = create_camera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2],
                                   image_size=(640, 480), distortion=data["distortion"])
            return undistort_image(data["image"], camera)
            """,
            "",
            "cv2.undistort",
            "import cv2",
            "return cv2.undistort(data['image'], data['K'], data['distortion'])",
            "",
            "",
        ),
        _undistort,
    ),
]


def _planar_two_view(rng, n=300, outliers=0.3):
    camera = create_camera(fx=500.0, image_size=(640, 480))
    plane = np.concatenate([rng.uniform(-1.5, 1.5, (n, 2)), np.full((n, 1), 6.0)], axis=1)
    cam2_from_cam1 = Pose(so3.exp([0.02, -0.12, 0.03]), [-1.0, 0.1, 0.05])
    x1 = np.asarray(camera.project(plane)[0]) + rng.normal(0.0, 0.5, (n, 2))
    x2 = np.asarray(camera.project(cam2_from_cam1.apply(plane))[0]) + rng.normal(0.0, 0.5, (n, 2))
    bad = rng.random(n) < outliers
    x2[bad] = rng.uniform([0.0, 0.0], [640.0, 480.0], (int(bad.sum()), 2))
    return {"x1": x1, "x2": x2}


def bench_import(quick: bool) -> list[Row]:
    """``import camgeo`` against ``import cv2``, each in a fresh process (median of 3)."""
    times = {}
    for name, statement in (("camgeo", "import camgeo"), ("cv2", "import cv2")):
        runs = []
        for _ in range(1 if quick else 3):
            with tempfile.TemporaryDirectory() as folder:
                inputs = Path(folder) / "inputs.npz"
                np.savez(inputs, nothing=np.zeros(1))
                runs.append(_run_child(statement, "return None", "", inputs, repeat=1)["import"])
        times[name] = sorted(runs)[len(runs) // 2]
    return [Row("import camgeo (fresh process)", "-", times["camgeo"], "import cv2", times["cv2"])]


def bench_cold_start(quick: bool) -> list[Row]:
    """Each main function's import, first call and warm call in fresh processes."""
    rows = []
    tasks = TASKS[:3] if quick else TASKS
    repeat = 1 if quick else 5
    for task, make_inputs in tasks:
        with tempfile.TemporaryDirectory() as folder:
            inputs = Path(folder) / "inputs.npz"
            np.savez(inputs, **make_inputs(np.random.default_rng(0)))
            ours = _run_child(task.imports, task.call, task.error, inputs, repeat)
            try:
                theirs = _run_child(
                    task.reference_imports,
                    task.reference_call,
                    task.reference_error,
                    inputs,
                    repeat,
                )
            except RuntimeError:  # the reference library is not installed
                nan = float("nan")
                theirs = {"import": nan, "first": nan, "warm": nan, "error": nan}
        errors = (ours["error"], theirs["error"], task.error_unit)
        rows += [
            Row(
                f"{task.name}: import", task.size, ours["import"], task.reference, theirs["import"]
            ),
            Row(
                f"{task.name}: import + first call",
                task.size,
                ours["import"] + ours["first"],
                task.reference,
                theirs["import"] + theirs["first"],
                *errors,
            ),
            Row(
                f"{task.name}: first call - warm call",
                task.size,
                max(ours["first"] - ours["warm"], 0.0),
                task.reference,
                max(theirs["first"] - theirs["warm"], 0.0),
            ),
        ]
    return rows


BENCHMARKS = [bench_import, bench_cold_start]

"""camgeo: geometric computer vision for Python, on NumPy and PyTorch.

The main names live here; each subpackage documents what it holds:
``camgeo.lie`` (rotations, poses), ``camgeo.camera`` (camera models, ``Camera``),
``camgeo.imaging`` (sampling, warps), ``camgeo.frames`` (frame graphs),
``camgeo.conventions`` (other software's axes), ``camgeo.homogeneous``
(homogeneous coordinates, 2D transforms, the DLT homography),
``camgeo.alignment`` (Umeyama), ``camgeo.observations`` (multi-view
observations), ``camgeo.calibration``, ``camgeo.pose``, ``camgeo.epipolar``
(two views), ``camgeo.triangulation``, ``camgeo.reconstruction`` (bundle
adjustment, the incremental driver), ``camgeo.testing`` (synthetic scenes),
``camgeo.io``, ``camgeo.viz``.
"""

from camgeo._compiled import get_num_threads, set_num_threads
from camgeo.alignment import SimilarityAlignment, align_camera_centers, align_points
from camgeo.calibration import calibrate_camera
from camgeo.camera import Camera, CameraModel, create_camera, undistort_pixels
from camgeo.frames import FrameGraph
from camgeo.imaging import sample_image, undistort_image
from camgeo.lie import Pose, so3
from camgeo.observations import Observations
from camgeo.pose import find_camera_pose

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CameraModel",
    "calibrate_camera",
    "create_camera",
    "find_camera_pose",
    "bundle_adjust",
    "reconstruct",
    "triangulate_points",
    "Reconstruction",
    "sample_image",
    "undistort_image",
    "undistort_pixels",
    "FrameGraph",
    "Observations",
    "Pose",
    "SimilarityAlignment",
    "align_camera_centers",
    "align_points",
    "so3",
    "get_num_threads",
    "set_num_threads",
    "__version__",
]

# Imported on first use: these modules compile numba kernels, and importing numba
# would double the time ``import camgeo`` takes.
_LAZY = {
    "Reconstruction": "camgeo.reconstruction",
    "bundle_adjust": "camgeo.reconstruction",
    "reconstruct": "camgeo.reconstruction",
    "triangulate_points": "camgeo.triangulation",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'camgeo' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

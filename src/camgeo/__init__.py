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

from camgeo._lazy import lazy_attributes

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CameraModel",
    "calibrate_camera",
    "create_camera",
    "find_camera_pose",
    "bundle_adjust",
    "BundleAdjustmentConfig",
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

# Every main name is imported on first use (as SciPy's subpackages are): ``import camgeo``
# loads no NumPy-heavy module, SciPy, OpenCV or compiled code until a name is asked for.
_LAZY = {
    "camgeo._compiled": ("get_num_threads", "set_num_threads"),
    "camgeo.alignment": ("SimilarityAlignment", "align_camera_centers", "align_points"),
    "camgeo.calibration": ("calibrate_camera",),
    "camgeo.camera": ("Camera", "CameraModel", "create_camera", "undistort_pixels"),
    "camgeo.frames": ("FrameGraph",),
    "camgeo.imaging": ("sample_image", "undistort_image"),
    "camgeo.lie": ("Pose", "so3"),
    "camgeo.observations": ("Observations",),
    "camgeo.pose": ("find_camera_pose",),
    "camgeo.reconstruction": (
        "Reconstruction",
        "bundle_adjust",
        "BundleAdjustmentConfig",
        "reconstruct",
    ),
    "camgeo.triangulation": ("triangulate_points",),
}

__getattr__, __dir__ = lazy_attributes("camgeo", _LAZY, globals())
del lazy_attributes

"""Cameras: the ``CameraModel`` interface, its models (``models/``), the registry and ``Camera``.
Lives here: projecting, backprojecting and undistorting pixels; OpenCV and COLMAP parameters.
Not here: images (undistorting, warping, sampling) go in ``camgeo.imaging``, files in ``camgeo.io``.
"""

from camgeo.camera.camera import (
    Camera,
    OpenCVCamera,
    as_camera_list,
    create_camera,
    undistort_pixels,
)
from camgeo.camera.colmap import COLMAP_MODELS, colmap_from_model, model_from_colmap
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.camera.registry import MODELS, model_class, register_model

__all__ = [
    "COLMAP_MODELS",
    "Camera",
    "CameraModel",
    "KannalaBrandtModel",
    "MODELS",
    "OpenCVCamera",
    "as_camera_list",
    "PinholeModel",
    "colmap_from_model",
    "create_camera",
    "model_class",
    "model_from_colmap",
    "register_model",
    "undistort_pixels",
]

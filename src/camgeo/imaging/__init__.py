"""Image resampling: sampling at (sub)pixel coordinates and 2D warps, on NumPy and torch.

Lives here: ``sample_image`` (``sampling.py``), the forward and inverse warps by a 3x3
transform (``warp2d.py``), undistortion maps and images (``undistort.py``) and virtual cameras
over a ground plane (``virtual.py``), depth-based view warping (``depth_warp.py``) and the
photometric loss (``losses.py``). Not here: the transforms themselves
(``camgeo.homogeneous``) and the camera models (``camgeo.camera``).
"""

from camgeo.imaging.depth_warp import (
    DEPTH_KINDS,
    warp_forward,
    warp_inverse,
    warp_view_forward,
    warp_view_inverse,
)
from camgeo.imaging.losses import photometric_loss, ssim
from camgeo.imaging.sampling import INTERPOLATIONS, PADDINGS, sample_image
from camgeo.imaging.undistort import (
    UndistortionMaps,
    apply_maps,
    optimal_new_camera,
    undistort_image,
    undistortion_maps,
)
from camgeo.imaging.virtual import GroundPlaneMap, ground_plane_homography, top_down_camera
from camgeo.imaging.warp2d import warp_image_forward, warp_image_inverse

__all__ = [
    "DEPTH_KINDS",
    "GroundPlaneMap",
    "INTERPOLATIONS",
    "PADDINGS",
    "UndistortionMaps",
    "apply_maps",
    "ground_plane_homography",
    "optimal_new_camera",
    "photometric_loss",
    "sample_image",
    "ssim",
    "top_down_camera",
    "undistort_image",
    "undistortion_maps",
    "warp_image_forward",
    "warp_image_inverse",
    "warp_view_forward",
    "warp_view_inverse",
    "warp_forward",  # deprecated: warp_view_forward
    "warp_inverse",  # deprecated: warp_view_inverse
]

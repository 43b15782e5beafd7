"""Reconstruction from many views: bundle adjustment, the incremental driver, correspondences.
Lives here: ``bundle_adjust`` and ``BundleAdjustmentConfig``, ``reconstruct``, ``Reconstruction``.
Not here: triangulation, the optimizer (``camgeo.optim``), files (``camgeo.io``).
"""

from camgeo.reconstruction.bundle import BundleAdjustmentResult, BundleCovariance, bundle_adjust
from camgeo.reconstruction.bundle_config import BundleAdjustmentConfig
from camgeo.reconstruction.correspondences import CorrespondenceResult, find_image_correspondences
from camgeo.reconstruction.incremental import ReconstructionResult, reconstruct
from camgeo.reconstruction.model import Reconstruction

__all__ = [
    "BundleAdjustmentConfig",
    "BundleAdjustmentResult",
    "BundleCovariance",
    "CorrespondenceResult",
    "Reconstruction",
    "ReconstructionResult",
    "bundle_adjust",
    "find_image_correspondences",
    "reconstruct",
]

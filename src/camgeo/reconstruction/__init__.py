"""Reconstruction from many views: bundle adjustment, the incremental driver, correspondences.
Lives here: ``bundle_adjust``, ``reconstruct``, ``Reconstruction`` (cameras, points, observations).
Not here: triangulation, the optimizer (``camgeo.optim``), files (``camgeo.io``).
"""

from camgeo.reconstruction.correspondences import CorrespondenceResult, find_image_correspondences
from camgeo.reconstruction.model import Reconstruction

__all__ = ["CorrespondenceResult", "Reconstruction", "find_image_correspondences"]

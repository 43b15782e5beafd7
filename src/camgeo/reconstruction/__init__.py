"""Reconstruction from many views: bundle adjustment, the incremental driver, correspondences.
Lives here: ``bundle_adjust``, ``reconstruct``, the ``Reconstruction`` model (cameras, points, observations).
Not here: triangulation (``camgeo.triangulation``), the optimizer (``camgeo.optim``), files (``camgeo.io``).
"""

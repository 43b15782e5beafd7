"""Triangulation: 3D points from their rays in two or more views, with per-point checks.
Lives here: linear (DLT on rays), optimal two-view (niter2), midpoint, per-point refinement of
the reprojection error, validity (cheirality, angle, error) and covariance. Not here: pose
estimation (``camgeo.epipolar``, ``camgeo.pose``) and bundle adjustment (``camgeo.reconstruction``).
"""

from camgeo.triangulation.multi_view import REASONS, TriangulationResult, triangulate_points
from camgeo.triangulation.two_view import triangulate_two_view

__all__ = ["REASONS", "TriangulationResult", "triangulate_points", "triangulate_two_view"]

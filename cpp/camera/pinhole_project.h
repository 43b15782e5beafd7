// Pinhole projection of camera-frame points with OpenCV's distortion (0, 4, 5, 8, 12 or 14
// coefficients, optional skew): the single-camera fast path of Camera.project. The same
// formulas, in the same order of operations, as pinhole.py's _masked_normalized, _lens and
// _pixel_coordinates (docs/cameras.md, "The pinhole model and OpenCV's distortion").
#pragma once

#include <cstdint>

namespace camgeo {

struct PinholeProjection {
  const double* params;  // fx fy cx cy [skew] k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tau_x tau_y]]]]
  int num_distortion;    // 0, 4, 5, 8, 12 or 14
  bool has_skew;
  double s_max;  // the valid disc on the normalized plane, x^2 + y^2 < s_max (with distortion)
};

// Pixel (u, v) of one camera-frame point, and whether it is valid (z > 0, inside the disc,
// in front of the tilted sensor); an invalid point projects the principal point's image.
bool pinhole_project_point(const PinholeProjection& lens, double X, double Y, double Z,
                           double* u, double* v);

}  // namespace camgeo

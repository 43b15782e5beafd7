// Pinhole projection of camera-frame points with OpenCV's distortion (0, 4, 5, 8, 12 or 14
// coefficients, optional skew), with d pixel / d point where asked: the single-camera fast
// path of Camera.project and camgeo::Lens (camera/lens.h). The same formulas, in the same
// order of operations, as pinhole.py's _masked_normalized, _lens, _pixel_coordinates and
// _project_jacobians_block (docs/cameras.md, "The pinhole model and OpenCV's distortion").
#pragma once

namespace camgeo {

// One pinhole lens, unpacked once (pinhole_projection).
struct PinholeProjection {
  double fx, fy, cx, cy, skew;  // skew 0 without one
  bool has_skew;
  int num_distortion;  // 0, 4, 5, 8, 12 or 14
  double k[12];        // k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4; those past num_distortion unread
  double tilt[6];      // (a, b, c, d, e, g) of T = [[a, 0, 0], [b, c, 0], [d, e, g]] (14 only)
  double s_max;        // the valid disc on the normalized plane, x^2 + y^2 < s_max (with
                       // distortion; PinholeModel.max_normalized_radius squared)
};

// The lens of params = fx fy cx cy [skew] k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tau_x tau_y]]]].
// tilt: the six entries of T (what pinhole._Terms computes with NumPy's cos and sin), or
// nullptr to compute them here from tau_x and tau_y (std::cos, std::sin).
PinholeProjection pinhole_projection(const double* params, int num_distortion, bool has_skew,
                                     double s_max, const double* tilt);

// Pixel (u, v) of one camera-frame point, and whether it is valid (z > 0, inside the disc,
// in front of the tilted sensor); an invalid point projects the principal point's image.
bool pinhole_project_point(const PinholeProjection& lens, double X, double Y, double Z,
                           double* u, double* v);

// The same for point (3,) -> pixel (2,), and d pixel / d point into d_point (2x3 row-major)
// unless it is nullptr: zero for an invalid point, as in PinholeModel.project_with_jacobians.
bool pinhole_project_point(const PinholeProjection& lens, const double* point, double* pixel,
                           double* d_point);

}  // namespace camgeo

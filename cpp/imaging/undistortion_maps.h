// The undistortion maps of camgeo.imaging.undistortion_maps for an undistorted pinhole
// new camera: for each pixel (u', v') of the new camera, the source pixel that sees the
// same ray.
//
// The new camera's ray needs no iteration: its normalized coordinates are the separable
// grid x = a_u[u'] + skew_c y, y = y_v[v'] (K'^-1 [u', v', 1]), turned by R =
// src_cam_from_new_cam when given; then one forward projection through the source lens:
//   - OpenCV's pinhole model (up to 14 coefficients, projectPoints' formula: the
//     rational radial factor, tangential, thin-prism and tilt terms); valid where the
//     ray is in front (z > 0), inside the valid disc s < s_max and in front of the tilt's
//     horizon (W > 0);
//   - Kannala-Brandt (OpenCV's fisheye): theta = atan2(r, z), d = theta (1 + k1 theta^2 +
//     ... + k4 theta^8), valid where theta < theta_max (and not on the axis behind).
// Invalid entries get the sentinel -16 (all border for a bilinear sample); in_image marks
// the valid entries whose source pixel lies in [-0.5, size - 0.5].
//
// The same arithmetic, in the same order, as the array-API reference in
// camgeo/imaging/undistort.py (which unprojects, rotates, projects): computed in float64,
// rounded once to float32; tests/imaging/test_undistort.py holds the two to the same masks.
// Rows are split across camgeo's threads.
#pragma once

#include <cstdint>

namespace camgeo {

struct MapGrid {
  const double* a_u;      // (width,): the new camera's x at y = 0, per column
  const double* y_v;      // (height,): the new camera's y, per row
  std::int64_t width, height;
  double skew_c;          // x = a_u[u] + skew_c * y
  const double* rotation; // (3, 3) src_cam_from_new_cam, row-major; nullptr: none
  const double* intrinsics;   // the source's (fx, fy, cx, cy, skew)
  double source_width, source_height;
};

struct MapOut {
  float* map_x;           // (height, width)
  float* map_y;
  bool* valid;
  bool* in_image;
};

// k (14,): the pinhole source's coefficients (absent ones zero); tilt (6,): the tilt
// matrix's (a, b, c, d, e, g); has_denominator (k4..k6), has_prism (s1..s4), has_tilt.
void pinhole_map(const MapGrid& grid, const double* k, const double* tilt, bool has_denominator,
                 bool has_prism, bool has_tilt, double s_max, const MapOut& out);

// k (4,): the Kannala-Brandt source's k1..k4; theta_max its field of view from the axis.
void fisheye_map(const MapGrid& grid, const double* k, double theta_max, const MapOut& out);

}  // namespace camgeo

// The inverse of OpenCV's lens map (pinhole model, up to 14 coefficients): the points
// (x, y) on the normalized plane z = 1 whose distorted image is a given (xd, yd).
//
// Solves  tilt(plane(x, y)) = (xd, yd)  with
//   plane(x, y) = (x f(s) + 2 p1 x y + p2 (s + 2 x^2) + s (s1 + s2 s),
//                  y f(s) + p1 (s + 2 y^2) + 2 p2 x y + s (s3 + s4 s)),
//   f(s) = (1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3),  s = x^2 + y^2,
// (OpenCV's projectPoints model; Brown-Conrady with the rational and thin-prism terms).
// The tilt is inverted in closed form (a point with W <= 0 is invalid); the radial
// scale c = r / rho starts from the inverse-radial table; a radial lens takes two
// Newton steps on h(c) = c N(c^2 rho^2) - D(c^2 rho^2), a 2-D lens removes the
// tangential and prism terms from the target to first order, takes the table again and
// two Newton steps on the 2-D map. A point is valid only where the residual is
// certified (<= tol (1 + |target|)) and the point lies inside the valid disc s < s_max;
// the others continue with a bracketed Newton iteration on c (radial lenses, below
// q_max) or a damped 2-D Newton iteration, and stay invalid (with (0, 0)) if that fails.
//
// The same algorithm and arithmetic, in the same order, as the array-API reference
// camgeo.camera.models.pinhole (_solve): tests/camera/test_pinhole.py holds the two to
// the same masks and to 1e-13 (it matched the compiled kernel it replaced to the bit). Points
// are inverted in blocks of 256 whose branch-free arithmetic loops GCC vectorizes, in one
// copy per vector width (camera/simd.h); the table look-ups run in their own loops.
// Blocks are split across camgeo's threads from 16384 points on.
//
// Preconditions: the Python side built the table (table_size >= 2 entries of the inverse
// radial curve in q = rho^2, slope the per-entry increments, q_scale = position per unit
// q), k holds the 14 coefficients with absent ones zero, tilt the entries
// (a, b, c, d, e, g) of the tilt matrix (identity when has_tilt is false).
#pragma once

#include <cstdint>

namespace camgeo {

struct PinholeLens {
  const double* k;      // (14,): k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 tau_x tau_y
  const double* tilt;   // (6,): a b c d e g
  bool has_tilt;
  bool radial_only;     // no tangential or prism terms
  double s_max;         // the valid disc on the normalized plane, s = x^2 + y^2 < s_max
  double q_max;         // radial lenses: the fold, rho^2 < q_max
  double q_scale;       // table position per unit rho^2
  double tol;           // the certificate's relative tolerance
  const double* table;  // (table_size,)
  const double* slope;  // (table_size,)
  std::int64_t table_size;
  std::int64_t bracket_steps;  // fallbacks: bracketed Newton steps (radial lenses),
  std::int64_t damped_steps;   // damped 2-D Newton steps,
  std::int64_t backtracks;     // and the halvings of each damped step
};

// Unit rays (n, 3) and validity (n,) of pixels (n, 2); intrinsics = (fx, fy, cx, cy, skew).
void pinhole_unproject(const PinholeLens& lens, const double* intrinsics, const double* pixels,
                       std::int64_t n, double* rays, bool* valid);

// Normalized points (n, 2) and validity (n,) of distorted normalized points (n, 2).
void pinhole_undistort(const PinholeLens& lens, const double* distorted, std::int64_t n,
                       double* normalized, bool* valid);

}  // namespace camgeo

// Lindstrom's niter2: the smallest correction of two image points onto an epipolar pair.
//
// Solves min |u1' - u1|^2 + |u2' - u2|^2 subject to (u2', 1)^T F (u1', 1) = 0 by two
// Newton-like steps on the Lagrangian (P. Lindstrom, "Triangulation made easy", CVPR
// 2010, Listing 3 "niter2"; Lindstrom writes x^T E x' = 0 with x = u2, x' = u1, E = F).
// The points and F are in any common pixel-like scale: the correction is optimal in
// that scale (the caller passes normalized coordinates times the focal lengths).
// Preconditions: F (3 x 3, row-major) nonzero. Where the quadratic has no usable root
// (b + d <= 0) the points come back unchanged.
#pragma once

#include <algorithm>
#include <cmath>

namespace camgeo {

struct PointPair {
  double u1x, u1y, u2x, u2y;
};

inline PointPair niter2(double u1x, double u1y, double u2x, double u2y, const double* f) {
  double n0 = f[0] * u1x + f[1] * u1y + f[2];  // S F x'
  double n1 = f[3] * u1x + f[4] * u1y + f[5];
  double m0 = f[0] * u2x + f[3] * u2y + f[6];  // S F^T x
  double m1 = f[1] * u2x + f[4] * u2y + f[7];
  const double e00 = f[0], e01 = f[1], e10 = f[3], e11 = f[4];
  const double a = n0 * (e00 * m0 + e01 * m1) + n1 * (e10 * m0 + e11 * m1);
  const double b = 0.5 * (n0 * n0 + n1 * n1 + m0 * m0 + m1 * m1);
  const double c = u2x * n0 + u2y * n1 + (f[6] * u1x + f[7] * u1y + f[8]);
  const double d = std::sqrt(std::max(b * b - a * c, 0.0));
  if (b + d <= 0.0) return {u1x, u1y, u2x, u2y};
  double lam = c / (b + d);
  const double dx0 = lam * n0, dx1 = lam * n1;  // correction of u2
  const double dy0 = lam * m0, dy1 = lam * m1;  // correction of u1
  const double n0_new = n0 - (e00 * dy0 + e01 * dy1), n1_new = n1 - (e10 * dy0 + e11 * dy1);
  const double m0_new = m0 - (e00 * dx0 + e10 * dx1), m1_new = m1 - (e01 * dx0 + e11 * dx1);
  n0 = n0_new;
  n1 = n1_new;
  m0 = m0_new;
  m1 = m1_new;
  const double norm = n0 * n0 + n1 * n1 + m0 * m0 + m1 * m1;
  if (norm > 0.0) lam = lam * 2.0 * d / norm;
  return {u1x - lam * m0, u1y - lam * m1, u2x - lam * n0, u2y - lam * n1};
}

}  // namespace camgeo

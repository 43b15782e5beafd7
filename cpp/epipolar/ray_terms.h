// The terms of the Sampson error of an essential matrix on a ray pair (y1, y2):
// alg = y2^T E y1 and gradient = |E y1|^2 + |E^T y2|^2, summed in this order; the error with
// the tangent-plane gradient is alg^2 / (gradient - 2 alg^2) (scoring.h, refine_essential.h).
#pragma once

namespace camgeo::epipolar {

inline void epipolar_terms(const double* e, const double* y1, const double* y2, double& alg,
                           double& gradient) {
  const double p0 = y1[0], p1 = y1[1], p2 = y1[2];
  const double q0 = y2[0], q1 = y2[1], q2 = y2[2];
  const double l0 = e[0] * p0 + e[1] * p1 + e[2] * p2;
  const double l1 = e[3] * p0 + e[4] * p1 + e[5] * p2;
  const double l2 = e[6] * p0 + e[7] * p1 + e[8] * p2;
  const double k0 = e[0] * q0 + e[3] * q1 + e[6] * q2;
  const double k1 = e[1] * q0 + e[4] * q1 + e[7] * q2;
  const double k2 = e[2] * q0 + e[5] * q1 + e[8] * q2;
  alg = l0 * q0 + l1 * q1 + l2 * q2;
  gradient = l0 * l0 + l1 * l1 + l2 * l2 + k0 * k0 + k1 * k1 + k2 * k2;
}

}  // namespace camgeo::epipolar

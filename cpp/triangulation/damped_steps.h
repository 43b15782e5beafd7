// Levenberg-Marquardt steps of single points (3 parameters each).
//
// For each point p = idx[q]: (H_p + lambda_p diag(max(H_p, 1e-12))) s = -g_p, solved by
// cofactors (solve3.h; Marquardt's scaling of the damping, with a floor so that a zero
// diagonal entry is still damped), and the decrease the Gauss-Newton model predicts,
// predicted[q] = -g.s - s^T H s / 2. Preconditions: H_p symmetric (only its upper
// triangle is read for the solve).
// Shapes (row-major): hessian (P, 3, 3), gradient (P, 3), damping (P,), idx (K,);
// outputs steps (K, 3), predicted (K,).
#pragma once

#include <cstdint>

namespace camgeo {

void damped_steps(const double* hessian, const double* gradient, const double* damping,
                  const std::int64_t* idx, std::int64_t num_idx, double* steps,
                  double* predicted);

}  // namespace camgeo

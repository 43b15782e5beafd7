// Levenberg-Marquardt refinement of an essential matrix on the Sampson errors of ray pairs.
//
// Minimizes sum_i (w_i r_i)^2, r_i = y2^T E y1 / sqrt(|E y1|^2 + |E^T y2|^2 - 2 (y2^T E y1)^2)
// (the signed Sampson error with the tangent-plane gradient), over the essential manifold
// E = U diag(1, 1, 0) V^T / sqrt(2), U and V rotations updated as U exp(a), V exp(b)
// (6 parameters for 5 degrees of freedom: the damping takes care of the redundant
// direction); the Jacobian by forward differences of `step` radians. The loop of
// camgeo.epipolar.estimators.refine_essential, step for step: at most 4 damped solves
// per iteration (damping x 10 after a refused step, x 0.3 after an accepted one), stop
// when an iteration improves the cost by less than 1e-10 relative.
//
// Preconditions: u, v rotations (3, 3) (updated in place); rays (N, 3) with N >= 6;
// sqrt_weights (N,); rot_steps (6, 2, 3, 3) the rotations of the 6 difference steps
// (of U, then of V). Writes E (unit norm) to out (3, 3).
#pragma once

#include <cstdint>

namespace camgeo::epipolar {

void refine_essential_lm(double* u, double* v, const double* rays1, const double* rays2,
                         std::int64_t num_rays, const double* sqrt_weights,
                         const double* rot_steps, std::int64_t iterations, double step,
                         double damping, double* out);

}  // namespace camgeo::epipolar

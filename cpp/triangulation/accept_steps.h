// The accept/refuse rule of the per-point Levenberg-Marquardt, in place.
//
// For each point p = idx[q] with trial step s_q: if new_cost[p] < cost[p] the step is
// taken (points[p] += s_q; hessian, gradient and cost take the trial's values; damping
// divided by 10, floored at 1e-12) and the point stops when its decrease is at most
// cost_tol of its previous cost; otherwise damping is multiplied by 10 and the point
// stops past damping_max. It also stops when |s_q| <= step_tol (|X| + step_tol) or
// predicted[q] <= cost_tol cost[p] (active[p] = false).
// Shapes (row-major): idx (K,), steps (K, 3), predicted (K,); points (P, 3), hessian and
// new_hessian (P, 3, 3), gradient and new_gradient (P, 3), cost, new_cost, damping,
// active (P,). points, hessian, gradient, cost, damping and active are updated.
#pragma once

#include <cstdint>

namespace camgeo {

void accept_steps(const std::int64_t* idx, std::int64_t num_idx, const double* steps,
                  const double* predicted, double* points, double* hessian, double* gradient,
                  double* cost, const double* new_hessian, const double* new_gradient,
                  const double* new_cost, double* damping, bool* active, double step_tol,
                  double cost_tol, double damping_max);

}  // namespace camgeo

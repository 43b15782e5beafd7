#include "triangulation/accept_steps.h"

#include <algorithm>
#include <cmath>

namespace camgeo {

void accept_steps(const std::int64_t* idx, std::int64_t num_idx, const double* steps,
                  const double* predicted, double* points, double* hessian, double* gradient,
                  double* cost, const double* new_hessian, const double* new_gradient,
                  const double* new_cost, double* damping, bool* active, double step_tol,
                  double cost_tol, double damping_max) {
  for (std::int64_t q = 0; q < num_idx; ++q) {
    const std::int64_t p = idx[q];
    const double s0 = steps[3 * q], s1 = steps[3 * q + 1], s2 = steps[3 * q + 2];
    double* x = points + 3 * p;
    if (new_cost[p] < cost[p]) {
      const double decrease = cost[p] - new_cost[p];
      const double previous = cost[p];
      x[0] += s0;
      x[1] += s1;
      x[2] += s2;
      std::copy(new_hessian + 9 * p, new_hessian + 9 * p + 9, hessian + 9 * p);
      std::copy(new_gradient + 3 * p, new_gradient + 3 * p + 3, gradient + 3 * p);
      cost[p] = new_cost[p];
      damping[p] = std::max(damping[p] / 10.0, 1e-12);
      if (decrease <= cost_tol * previous) active[p] = false;
    } else {
      damping[p] *= 10.0;
      if (damping[p] > damping_max) active[p] = false;
    }
    const double size = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    if (std::sqrt(s0 * s0 + s1 * s1 + s2 * s2) <= step_tol * (size + step_tol)) {
      active[p] = false;
    }
    if (predicted[q] <= cost_tol * cost[p]) active[p] = false;
  }
}

}  // namespace camgeo

#include "triangulation/normal_equations.h"

#include <algorithm>
#include <limits>

namespace camgeo {

void normal_equations(const std::int64_t* point_idx, const bool* evaluated,
                      const std::int64_t* image_idx, const double* residuals,
                      const bool* projected, const double* d_cam, const double* rotations,
                      std::int64_t num_obs, std::int64_t num_points, double* hessian,
                      double* gradient, double* cost) {
  std::fill(hessian, hessian + 9 * num_points, 0.0);
  std::fill(gradient, gradient + 3 * num_points, 0.0);
  std::fill(cost, cost + num_points, 0.0);
  const double inf = std::numeric_limits<double>::infinity();
  for (std::int64_t k = 0; k < num_obs; ++k) {
    if (!evaluated[k]) continue;
    const std::int64_t p = point_idx[k];
    if (!projected[k]) {
      cost[p] = inf;
      continue;
    }
    const double* d = d_cam + 6 * k;
    const double* r = rotations + 9 * image_idx[k];
    double jac[2][3];
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 3; ++b) {
        jac[a][b] = d[3 * a] * r[b] + d[3 * a + 1] * r[3 + b] + d[3 * a + 2] * r[6 + b];
      }
    }
    const double r0 = residuals[2 * k], r1 = residuals[2 * k + 1];
    cost[p] += r0 * r0 + r1 * r1;
    double* g = gradient + 3 * p;
    double* h = hessian + 9 * p;
    for (int b = 0; b < 3; ++b) {
      g[b] += jac[0][b] * r0 + jac[1][b] * r1;
      for (int c = 0; c < 3; ++c) h[3 * b + c] += jac[0][b] * jac[0][c] + jac[1][b] * jac[1][c];
    }
  }
}

}  // namespace camgeo

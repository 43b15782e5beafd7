#include "triangulation/observation_checks.h"

#include <limits>

namespace camgeo {

void observation_checks(const bool* evaluated, const double* residuals, const bool* projected,
                        const double* rays, const double* points_cam, std::int64_t size,
                        double* squared, bool* front) {
  const double inf = std::numeric_limits<double>::infinity();
  for (std::int64_t k = 0; k < size; ++k) {
    squared[k] = inf;
    front[k] = false;
    if (evaluated[k] && projected[k]) {
      const double r0 = residuals[2 * k], r1 = residuals[2 * k + 1];
      squared[k] = r0 * r0 + r1 * r1;
      const double* y = rays + 3 * k;
      const double* x = points_cam + 3 * k;
      front[k] = y[0] * x[0] + y[1] * x[1] + y[2] * x[2] > 0.0;
    }
  }
}

}  // namespace camgeo

#include "triangulation/damped_steps.h"

// GCC's SLP vectorizer packs this 3 x 3 solve into SSE2 pairs with shuffles and spills,
// 10-15% slower than scalar code (measured against the numba kernel it replaced); the arithmetic is
// the same either way.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-tree-slp-vectorize")
#endif

#include <algorithm>

#include "triangulation/solve3.h"

namespace camgeo {

void damped_steps(const double* hessian, const double* gradient, const double* damping,
                  const std::int64_t* idx, std::int64_t num_idx, double* steps,
                  double* predicted) {
  for (std::int64_t q = 0; q < num_idx; ++q) {
    const std::int64_t p = idx[q];
    const double* h = hessian + 9 * p;
    const double g0 = gradient[3 * p], g1 = gradient[3 * p + 1], g2 = gradient[3 * p + 2];
    const double lam = damping[p];
    const Solve3 s = solve3(h[0] + lam * std::max(h[0], 1e-12), h[1], h[2],
                            h[4] + lam * std::max(h[4], 1e-12), h[5],
                            h[8] + lam * std::max(h[8], 1e-12), -g0, -g1, -g2);
    steps[3 * q] = s.x0;
    steps[3 * q + 1] = s.x1;
    steps[3 * q + 2] = s.x2;
    const double hs0 = h[0] * s.x0 + h[1] * s.x1 + h[2] * s.x2;
    const double hs1 = h[3] * s.x0 + h[4] * s.x1 + h[5] * s.x2;
    const double hs2 = h[6] * s.x0 + h[7] * s.x1 + h[8] * s.x2;
    predicted[q] = -(g0 * s.x0 + g1 * s.x1 + g2 * s.x2) -
                   0.5 * (s.x0 * hs0 + s.x1 * hs1 + s.x2 * hs2);
  }
}

}  // namespace camgeo

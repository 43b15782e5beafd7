#include "triangulation/two_view_valid.h"

#include <cmath>

namespace camgeo {

void two_view_valid(const double* points, const double* y1, const double* y2, std::int64_t n,
                    const double* rotation, const double* translation, double parallel_sin,
                    bool* valid) {
  const double* r = rotation;
  // Branch-free per point: the comparisons of the numba kernel's early exits, on the
  // same values; a NaN point fails isfinite, which makes the point invalid.
  for (std::int64_t p = 0; p < n; ++p) {
    const double x0 = points[3 * p], x1 = points[3 * p + 1], x2 = points[3 * p + 2];
    const double a0 = y1[3 * p], a1 = y1[3 * p + 1], a2 = y1[3 * p + 2];
    const double b0 = y2[3 * p], b1 = y2[3 * p + 1], b2 = y2[3 * p + 2];
    // ray 2 in camera 1: R^T y2
    const double d0 = r[0] * b0 + r[3] * b1 + r[6] * b2;
    const double d1 = r[1] * b0 + r[4] * b1 + r[7] * b2;
    const double d2 = r[2] * b0 + r[5] * b1 + r[8] * b2;
    const double c0 = a1 * d2 - a2 * d1, c1 = a2 * d0 - a0 * d2, c2 = a0 * d1 - a1 * d0;
    const double norms =
        std::sqrt((a0 * a0 + a1 * a1 + a2 * a2) * (b0 * b0 + b1 * b1 + b2 * b2));
    const bool apart = std::sqrt(c0 * c0 + c1 * c1 + c2 * c2) > parallel_sin * norms;
    double depth2 = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double xc =
          r[3 * a] * x0 + r[3 * a + 1] * x1 + r[3 * a + 2] * x2 + translation[a];
      depth2 += xc * y2[3 * p + a];
    }
    valid[p] = std::isfinite(x0 + x1 + x2) & apart & (a0 * x0 + a1 * x1 + a2 * x2 > 0.0) &
               (depth2 > 0.0);
  }
}

}  // namespace camgeo

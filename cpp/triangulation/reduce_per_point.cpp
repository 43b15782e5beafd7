#include "triangulation/reduce_per_point.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "common/parallel.h"

namespace camgeo {

void reduce_per_point(const std::int64_t* order, const std::int64_t* offsets,
                      std::int64_t num_points, const bool* used, const std::int64_t* image_idx,
                      const double* squared_error, const bool* in_front, const double* points,
                      const double* centres, double* rms, double* worst, bool* front,
                      double* angle_deg) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double degrees = 180.0 / 3.141592653589793;
  parallel_for(num_points, 4096, [&](std::int64_t begin, std::int64_t end) {
    std::vector<double> vec(8 * 3);  // per used view: X - C; grown (rarely) past 8 views
    for (std::int64_t p = begin; p < end; ++p) {
      rms[p] = worst[p] = angle_deg[p] = nan;
      front[p] = false;
      const double* x = points + 3 * p;
      if (!std::isfinite(x[0])) continue;
      std::int64_t n = 0;
      double total = 0.0, largest = 0.0;
      bool all_front = true;
      for (std::int64_t q = offsets[p]; q < offsets[p + 1]; ++q) {
        const std::int64_t k = order[q];
        if (!used[k]) continue;
        if (static_cast<std::size_t>(3 * n) == vec.size()) vec.resize(2 * vec.size());
        total += squared_error[k];
        largest = std::max(largest, squared_error[k]);
        all_front = all_front && in_front[k];
        const double* c = centres + 3 * image_idx[k];
        vec[3 * n] = x[0] - c[0];
        vec[3 * n + 1] = x[1] - c[1];
        vec[3 * n + 2] = x[2] - c[2];
        ++n;
      }
      if (n == 0) continue;
      rms[p] = std::sqrt(total / static_cast<double>(n));
      worst[p] = std::sqrt(largest);
      front[p] = all_front;
      double best = 0.0;
      for (std::int64_t v = 0; v < n; ++v) {
        const double* a = vec.data() + 3 * v;
        for (std::int64_t w = v + 1; w < n; ++w) {
          const double* b = vec.data() + 3 * w;
          const double c0 = a[1] * b[2] - a[2] * b[1];
          const double c1 = a[2] * b[0] - a[0] * b[2];
          const double c2 = a[0] * b[1] - a[1] * b[0];
          const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
          best = std::max(best, std::atan2(std::sqrt(c0 * c0 + c1 * c1 + c2 * c2), dot));
        }
      }
      angle_deg[p] = best * degrees;
    }
  });
}

}  // namespace camgeo

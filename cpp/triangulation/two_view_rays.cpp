#include "triangulation/two_view_rays.h"

#include <algorithm>
#include <cstdint>
#include <vector>

#include "triangulation/triangulate.h"
#include "triangulation/two_view_valid.h"

namespace camgeo {

void triangulate_two_view_rays(const double* y1, const double* y2, std::int64_t n,
                               const double* rotation, const double* translation, int method,
                               double* points, bool* valid) {
  const double* r = rotation;
  const double* t = translation;
  double rotations[18] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::copy(r, r + 9, rotations + 9);
  double centres[6] = {0, 0, 0, 0, 0, 0};
  for (int j = 0; j < 3; ++j) centres[3 + j] = -(r[j] * t[0] + r[3 + j] * t[1] + r[6 + j] * t[2]);
  const double focal[4] = {1, 1, 1, 1};
  std::vector<double> rays(6 * n);
  std::copy(y1, y1 + 3 * n, rays.begin());
  std::copy(y2, y2 + 3 * n, rays.begin() + 3 * n);
  std::vector<std::int64_t> image_idx(2 * n), order(2 * n), offsets(n + 1);
  for (std::int64_t p = 0; p < n; ++p) {
    image_idx[p] = 0;
    image_idx[n + p] = 1;
    order[2 * p] = p;
    order[2 * p + 1] = n + p;
    offsets[p] = 2 * p;
  }
  offsets[n] = 2 * n;
  const std::vector<char> usable(2 * n, 1);
  std::vector<std::int8_t> status(n);
  triangulate(rays.data(), reinterpret_cast<const bool*>(usable.data()), image_idx.data(),
              order.data(), offsets.data(), n, rotations, centres, focal, method, points,
              status.data());
  two_view_valid(points, y1, y2, n, rotation, translation, kParallelSin, valid);
  for (std::int64_t p = 0; p < n; ++p) {
    if (!valid[p]) points[3 * p] = points[3 * p + 1] = points[3 * p + 2] = 0.0;
  }
}

}  // namespace camgeo

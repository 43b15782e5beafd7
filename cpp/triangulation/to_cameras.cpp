#include "triangulation/to_cameras.h"

namespace camgeo {

void to_cameras(const double* points, const std::int64_t* point_idx,
                const std::int64_t* image_idx, const std::int64_t* obs, std::int64_t num_obs,
                const double* rotations, const double* translations, double* out) {
  for (std::int64_t q = 0; q < num_obs; ++q) {
    const std::int64_t k = obs[q];
    const double* x = points + 3 * point_idx[k];
    const std::int64_t c = image_idx[k];
    const double* r = rotations + 9 * c;
    const double* t = translations + 3 * c;
    const double x0 = x[0], x1 = x[1], x2 = x[2];
    for (int a = 0; a < 3; ++a) {
      out[3 * q + a] = r[3 * a] * x0 + r[3 * a + 1] * x1 + r[3 * a + 2] * x2 + t[a];
    }
  }
}

}  // namespace camgeo

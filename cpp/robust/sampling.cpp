#include "robust/sampling.h"

namespace camgeo {

void shift_draws(const std::int64_t* draws, std::int64_t m, std::int64_t s,
                 std::int64_t* samples) {
  std::int64_t taken[64];
  for (std::int64_t i = 0; i < s; ++i) {
    for (std::int64_t k = 0; k < m; ++k) {
      std::int64_t r = draws[k * s + i];
      std::int64_t j = 0;
      while (j < k && r >= taken[j]) {
        ++r;
        ++j;
      }
      // r is now past the j smallest taken indices and below the next: insert it at j.
      for (std::int64_t t = k; t > j; --t) taken[t] = taken[t - 1];
      taken[j] = r;
      samples[i * m + k] = r;
    }
  }
}

}  // namespace camgeo

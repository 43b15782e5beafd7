// Sequential sampling without replacement, on draws made by the caller.
//
// samples[i, k] = the k-th index of sample i, from draws[k, i] uniform in [0, N - k):
// each draw is shifted past the indices already taken in that sample, visited in
// increasing order, then inserted among them (a bijection onto the free indices, so
// every ordered m-tuple of distinct indices is equally likely). The same samples as
// camgeo.robust.sampling's vectorized reference on the same draws.
#pragma once

#include <cstdint>

namespace camgeo {

// draws: (m, s) row-major; samples: (s, m) row-major; m <= 64.
void shift_draws(const std::int64_t* draws, std::int64_t m, std::int64_t s,
                 std::int64_t* samples);

}  // namespace camgeo

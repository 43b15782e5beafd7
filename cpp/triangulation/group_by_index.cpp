#include "triangulation/group_by_index.h"

#include <algorithm>
#include <vector>

namespace camgeo {

void group_by_index(const std::int64_t* indices, std::int64_t m, std::int64_t count,
                    std::int64_t* order, std::int64_t* offsets) {
  std::fill(offsets, offsets + count + 1, std::int64_t{0});
  for (std::int64_t k = 0; k < m; ++k) ++offsets[indices[k] + 1];
  for (std::int64_t j = 0; j < count; ++j) offsets[j + 1] += offsets[j];
  std::vector<std::int64_t> fill(offsets, offsets + count);
  for (std::int64_t k = 0; k < m; ++k) order[fill[indices[k]]++] = k;
}

}  // namespace camgeo

// A stable counting sort of indices: the positions holding each index, grouped.
//
// order[offsets[j]:offsets[j + 1]] are the positions k with indices[k] == j, increasing.
// Preconditions: every index in [0, count); order has m entries, offsets count + 1.
#pragma once

#include <cstdint>

namespace camgeo {

void group_by_index(const std::int64_t* indices, std::int64_t m, std::int64_t count,
                    std::int64_t* order, std::int64_t* offsets);

}  // namespace camgeo

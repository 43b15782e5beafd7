// Work split for the renderer: items (tiles, triangle blocks, rows) dealt round-robin to
// the threads of camgeo::parallel_for, so that a mesh covering one part of the image
// still keeps every thread busy. Each item is done by exactly one thread, whole, so the
// output never depends on the thread count.
#pragma once

#include <algorithm>
#include <cstdint>

#include "common/parallel.h"

namespace camgeo::render {

// Calls item(i) once for every i in [0, n); item must not throw. Below min_items items
// per thread, fewer threads (at least one).
template <typename Item>
void for_each_interleaved(std::int64_t n, std::int64_t min_items, const Item& item) {
  if (n <= 0) return;
  const std::int64_t by_size = std::max<std::int64_t>(1, n / std::max<std::int64_t>(1, min_items));
  const std::int64_t workers = std::min<std::int64_t>(num_threads(), by_size);
  if (workers <= 1) {
    for (std::int64_t i = 0; i < n; ++i) item(i);
    return;
  }
  parallel_for(workers, 1, [&](std::int64_t first, std::int64_t last) {
    for (std::int64_t w = first; w < last; ++w) {
      for (std::int64_t i = w; i < n; i += workers) item(i);
    }
  });
}

}  // namespace camgeo::render

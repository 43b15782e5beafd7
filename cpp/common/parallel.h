// Threads for the kernels that split work: one setting (camgeo.set_num_threads,
// CAMGEO_NUM_THREADS), read by parallel_for. A kernel calls parallel_for only where
// the work is worth a thread start (tens of microseconds and more); the caller holds
// no GIL (every binding of a long kernel releases it).
#pragma once

#include <cstdint>
#include <functional>

namespace camgeo {

// The number of threads parallel_for uses (>= 1).
int num_threads();
void set_num_threads(int n);

// Calls body(begin, end) on disjoint chunks covering [0, n), on at most num_threads()
// threads (the calling thread takes the first chunk), each chunk at least min_chunk long.
// Returns when every chunk is done. body must not throw.
void parallel_for(std::int64_t n, std::int64_t min_chunk,
                  const std::function<void(std::int64_t, std::int64_t)>& body);

}  // namespace camgeo

#include "camera/simd.h"

#include <cstdlib>
#include <cstring>

namespace camgeo {

namespace {

Simd detect() {
  Simd level = Simd::sse2;
#if CAMGEO_SIMD_DISPATCH
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) level = Simd::avx2;
  if (__builtin_cpu_supports("avx512f")) level = Simd::avx512;
#endif
  const char* cap = std::getenv("CAMGEO_SIMD");
  if (cap != nullptr) {
    Simd limit = level;
    if (std::strcmp(cap, "sse2") == 0) limit = Simd::sse2;
    if (std::strcmp(cap, "avx2") == 0) limit = Simd::avx2;
    if (static_cast<int>(limit) < static_cast<int>(level)) level = limit;
  }
  return level;
}

}  // namespace

Simd simd_level() {
  static const Simd level = detect();
  return level;
}

}  // namespace camgeo

// CPU dispatch for the branch-free loops of the camera and imaging kernels.
//
// The build is portable (baseline x86-64: SSE2), but these kernels are bound by the
// vector width of their arithmetic loops: on a CPU with AVX2 or AVX-512 each kernel runs
// a copy of its loops compiled for that width, chosen once at run time. The copies
// compute the same bits: no FMA contraction in any of them (files that use this header
// turn contraction off, `#pragma GCC optimize("fp-contract=off")`, so the AVX-512 copy,
// whose instruction set includes FMA, multiplies and adds separately as SSE2 does), and
// IEEE add, multiply, divide and square root are exact in every width.
// CAMGEO_SIMD=sse2|avx2|avx512 in the environment caps the choice (tests compare them).
// Only GCC on x86-64 dispatches; other builds run the baseline loops.
#pragma once

#include <cmath>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace camgeo {

enum class Simd { sse2 = 0, avx2 = 1, avx512 = 2 };

// The widest copy this CPU runs, capped by CAMGEO_SIMD (read once).
Simd simd_level();

// The copy of a kernel for simd_level().
template <typename F>
F widest_copy(F sse2, F avx2, F avx512) {
  switch (simd_level()) {
    case Simd::avx512:
      return avx512;
    case Simd::avx2:
      return avx2;
    default:
      return sse2;
  }
}

}  // namespace camgeo

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define CAMGEO_SIMD_DISPATCH 1
#define CAMGEO_TARGET_AVX2 __attribute__((target("avx2")))
#define CAMGEO_TARGET_AVX512 __attribute__((target("avx512f,prefer-vector-width=512")))
#else
// Without dispatch the wide copies compile as baseline code, and simd_level() is sse2.
#define CAMGEO_SIMD_DISPATCH 0
#define CAMGEO_TARGET_AVX2
#define CAMGEO_TARGET_AVX512
#endif

// The loops of a kernel are inlined into each copy (which compiles them for its width).
#define CAMGEO_ALWAYS_INLINE inline __attribute__((always_inline))

namespace camgeo {

// out[j] = sqrt(in[j]) for j < m, two at a time. GCC keeps std::sqrt's errno branch
// (-fmath-errno is its default) and then vectorizes no loop that calls it; sqrtpd gives
// the same bits as std::sqrt for every argument (NaN for a negative one).
CAMGEO_ALWAYS_INLINE void sqrt_loop(const double* __restrict in, int m,
                                    double* __restrict out) {
  int j = 0;
#if defined(__SSE2__)
  for (; j + 2 <= m; j += 2) _mm_storeu_pd(out + j, _mm_sqrt_pd(_mm_loadu_pd(in + j)));
#endif
  for (; j < m; ++j) out[j] = std::sqrt(in[j]);
}

}  // namespace camgeo

#include "imaging/undistortion_maps.h"

#include <algorithm>
#include <cmath>

#include "camera/simd.h"
#include "common/parallel.h"

// The AVX-512 copies must not contract a * b + c into an FMA (see camera/simd.h).
#if CAMGEO_SIMD_DISPATCH
#pragma GCC optimize("fp-contract=off")
#endif

namespace camgeo {
namespace {

// Where an invalid map entry points (undistort._SENTINEL).
constexpr double kSentinel = -16.0;
// Columns per chunk: the scratch arrays of a chunk stay in the L1 cache.
constexpr int kChunk = 256;
// Pixels per thread at least: below that a thread's start costs more than it saves.
constexpr std::int64_t kMinPixelsPerThread = 1 << 15;

struct Rotation {
  double r00, r01, r02, r10, r11, r12, r20, r21, r22;
  explicit Rotation(const double* r)
      : r00(r[0]), r01(r[1]), r02(r[2]), r10(r[3]), r11(r[4]), r12(r[5]), r20(r[6]),
        r21(r[7]), r22(r[8]) {}
};

const double kIdentity[9] = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};

// One chunk of a row in float64: the source pixel (u, v) of each column (the sentinel
// where invalid) and the masks as doubles (1 or 0), so that the arithmetic loop works
// on one element width and vectorizes.
struct Chunk {
  double u[kChunk], v[kChunk];
  double ok[kChunk], inside[kChunk];
};

// Rows [first, last) of the map; fill(chunk, row, col0, m) computes columns
// col0 .. col0 + m of a row, then the chunk is rounded and stored. The conversions run in
// loops of their own: GCC vectorizes neither a select feeding a conversion to float nor
// a comparison stored as bool, but each conversion alone.
template <typename Fill>
CAMGEO_ALWAYS_INLINE void map_rows(const MapGrid& g, const MapOut& out, std::int64_t first, std::int64_t last,
              const Fill& fill) {
  Chunk chunk;
  for (std::int64_t row = first; row < last; ++row) {
    for (std::int64_t col0 = 0; col0 < g.width; col0 += kChunk) {
      const int m = static_cast<int>(std::min<std::int64_t>(kChunk, g.width - col0));
      fill(chunk, row, col0, m);
      const std::int64_t offset = row * g.width + col0;
      float* __restrict map_x = out.map_x + offset;
      float* __restrict map_y = out.map_y + offset;
      bool* __restrict valid = out.valid + offset;
      bool* __restrict in_image = out.in_image + offset;
      for (int j = 0; j < m; ++j) {
        map_x[j] = static_cast<float>(chunk.u[j]);
        map_y[j] = static_cast<float>(chunk.v[j]);
      }
      for (int j = 0; j < m; ++j) valid[j] = static_cast<bool>(static_cast<int>(chunk.ok[j]));
      for (int j = 0; j < m; ++j) {
        in_image[j] = static_cast<bool>(static_cast<int>(chunk.inside[j]));
      }
    }
  }
}

// The source's intrinsics and image bounds.
struct Pixels {
  double fx, fy, cx, cy, skew, high_u, high_v;
  explicit Pixels(const MapGrid& g)
      : fx(g.intrinsics[0]), fy(g.intrinsics[1]), cx(g.intrinsics[2]), cy(g.intrinsics[3]),
        skew(g.intrinsics[4]), high_u(g.source_width - 0.5), high_v(g.source_height - 0.5) {}

  // Column j of the chunk from the distorted point (xd, yd) and its validity.
  CAMGEO_ALWAYS_INLINE void store(Chunk& chunk, int j, double xd, double yd, bool ok) const {
    const double u = fx * xd + skew * yd + cx;
    const double v = fy * yd + cy;
    const bool in = ok & (u >= -0.5) & (u <= high_u) & (v >= -0.5) & (v <= high_v);
    chunk.u[j] = ok ? u : kSentinel;
    chunk.v[j] = ok ? v : kSentinel;
    chunk.ok[j] = ok ? 1.0 : 0.0;
    chunk.inside[j] = in ? 1.0 : 0.0;
  }
};

struct Pinhole {
  double k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4;
  double ta, tb, tc, td, te, tg;
  double s_max;
};

// Columns col0 .. col0 + m of a row through OpenCV's lens map, in one branch-free loop.
// The divisions by z and by the tilt's W are unconditional: where z <= 0 or W <= 0 the
// entry is invalid whatever the quotient (the reference divides by 1 there instead; the
// valid entries get the same bits).
template <bool Rotate, bool Denominator, bool Prism, bool Tilt>
CAMGEO_ALWAYS_INLINE void pinhole_chunk(const MapGrid& g, const Pixels& px, const Pinhole& p, Chunk& chunk,
                   std::int64_t row, std::int64_t col0, int m) {
  const double y0 = g.y_v[row];
  const double shift = g.skew_c * y0;
  const double* __restrict a_u = g.a_u + col0;
  const Rotation r(Rotate ? g.rotation : kIdentity);
  for (int j = 0; j < m; ++j) {
    const double xn = a_u[j] + shift;
    double x = xn;
    double y = y0;
    bool ok = true;
    if (Rotate) {
      const double rz = r.r20 * xn + r.r21 * y0 + r.r22;
      ok = rz > 0;
      const double inv_z = 1.0 / rz;
      x = (r.r00 * xn + r.r01 * y0 + r.r02) * inv_z;
      y = (r.r10 * xn + r.r11 * y0 + r.r12) * inv_z;
    }
    const double s = x * x + y * y;
    ok = ok & (s < p.s_max);
    const double numerator = 1.0 + s * (p.k1 + s * (p.k2 + s * p.k3));
    double f = numerator;
    if (Denominator) f = numerator / (1.0 + s * (p.k4 + s * (p.k5 + s * p.k6)));
    const double xy2 = 2.0 * x * y;
    double xd = x * f + p.p1 * xy2 + p.p2 * (s + 2.0 * x * x);
    double yd = y * f + p.p1 * (s + 2.0 * y * y) + p.p2 * xy2;
    if (Prism) {
      xd += s * (p.s1 + p.s2 * s);
      yd += s * (p.s3 + p.s4 * s);
    }
    if (Tilt) {
      const double w = p.td * xd + p.te * yd + p.tg;
      ok = ok & (w > 0);
      const double inv_w = 1.0 / w;
      yd = (p.tb * xd + p.tc * yd) * inv_w;
      xd = p.ta * xd * inv_w;
    }
    px.store(chunk, j, xd, yd, ok);
  }
}

template <bool Rotate, bool Denominator, bool Prism, bool Tilt>
struct PinholeFill {
  const MapGrid& g;
  const Pixels& px;
  const Pinhole& p;
  CAMGEO_ALWAYS_INLINE void operator()(Chunk& chunk, std::int64_t row, std::int64_t col0,
                                       int m) const {
    pinhole_chunk<Rotate, Denominator, Prism, Tilt>(g, px, p, chunk, row, col0, m);
  }
};

template <bool Rotate, bool Denominator, bool Prism, bool Tilt>
CAMGEO_ALWAYS_INLINE void pinhole_rows(const MapGrid& g, const Pinhole& p, const MapOut& out,
                                       std::int64_t first, std::int64_t last) {
  const Pixels px(g);
  map_rows(g, out, first, last, PinholeFill<Rotate, Denominator, Prism, Tilt>{g, px, p});
}

using PinholeRows = void (*)(const MapGrid&, const Pinhole&, const MapOut&, std::int64_t,
                             std::int64_t);

// One copy of the loops per vector width (camera/simd.h).
#define CAMGEO_MAP_COPY(suffix, target)                                                      \
  template <bool Rotate, bool Denominator, bool Prism, bool Tilt>                            \
  target void pinhole_rows_##suffix(const MapGrid& g, const Pinhole& p, const MapOut& out,    \
                                    std::int64_t first, std::int64_t last) {                  \
    pinhole_rows<Rotate, Denominator, Prism, Tilt>(g, p, out, first, last);                   \
  }

CAMGEO_MAP_COPY(sse2, )
CAMGEO_MAP_COPY(avx2, CAMGEO_TARGET_AVX2)
CAMGEO_MAP_COPY(avx512, CAMGEO_TARGET_AVX512)
#undef CAMGEO_MAP_COPY

template <bool Rotate, bool Denominator, bool Prism, bool Tilt>
PinholeRows pinhole_rows_for() {
  return widest_copy(&pinhole_rows_sse2<Rotate, Denominator, Prism, Tilt>,
                     &pinhole_rows_avx2<Rotate, Denominator, Prism, Tilt>,
                     &pinhole_rows_avx512<Rotate, Denominator, Prism, Tilt>);
}

template <bool Rotate, bool Denominator, bool Prism>
PinholeRows pinhole_rows_for(bool tilt) {
  return tilt ? pinhole_rows_for<Rotate, Denominator, Prism, true>()
              : pinhole_rows_for<Rotate, Denominator, Prism, false>();
}

template <bool Rotate, bool Denominator>
PinholeRows pinhole_rows_for(bool prism, bool tilt) {
  return prism ? pinhole_rows_for<Rotate, Denominator, true>(tilt)
               : pinhole_rows_for<Rotate, Denominator, false>(tilt);
}

template <bool Rotate>
PinholeRows pinhole_rows_for(bool denominator, bool prism, bool tilt) {
  return denominator ? pinhole_rows_for<Rotate, true>(prism, tilt)
                     : pinhole_rows_for<Rotate, false>(prism, tilt);
}

// Columns col0 .. col0 + m of a row through the fisheye projection, in loops GCC
// vectorizes around the scalar one, theta = atan2(r, z) (a libm call). Both quotients
// theta / r and 1 / z are computed, each in a loop of its own, and one selected (the
// reference branches).
struct FisheyeFill {
  const MapGrid& g;
  const Pixels& px;
  const double* k;
  double theta_max;
  CAMGEO_ALWAYS_INLINE void operator()(Chunk& chunk, std::int64_t row, std::int64_t col0,
                                       int m) const {
    const double k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3];
    const double limit = theta_max * theta_max;
    const double y0 = g.y_v[row];
    const double shift = g.skew_c * y0;
    const double* __restrict a_u = g.a_u + col0;
    // The chunk's outputs serve as scratch until the last loop writes them.
    double* __restrict x = chunk.u;
    double* __restrict y = chunk.v;
    double* __restrict z = chunk.ok;
    double* __restrict theta = chunk.inside;
    double radius[kChunk], off_axis[kChunk], on_axis[kChunk];
    if (g.rotation != nullptr) {
      const Rotation r(g.rotation);
      for (int j = 0; j < m; ++j) {
        const double xn = a_u[j] + shift;
        x[j] = r.r00 * xn + r.r01 * y0 + r.r02;
        y[j] = r.r10 * xn + r.r11 * y0 + r.r12;
        z[j] = r.r20 * xn + r.r21 * y0 + r.r22;
      }
    } else {
      for (int j = 0; j < m; ++j) {
        x[j] = a_u[j] + shift;
        y[j] = y0;
        z[j] = 1.0;
      }
    }
    for (int j = 0; j < m; ++j) on_axis[j] = z[j] > 0.0 ? z[j] : 1.0;
    for (int j = 0; j < m; ++j) on_axis[j] = 1.0 / on_axis[j];
    for (int j = 0; j < m; ++j) off_axis[j] = x[j] * x[j] + y[j] * y[j];
    sqrt_loop(off_axis, m, radius);
    for (int j = 0; j < m; ++j) theta[j] = std::atan2(radius[j], z[j]);
    for (int j = 0; j < m; ++j) off_axis[j] = theta[j] / radius[j];
    for (int j = 0; j < m; ++j) {
      const double xj = x[j];
      const double yj = y[j];
      const double zj = z[j];
      const double r2 = xj * xj + yj * yj;
      const double t = theta[j];
      const double w = t * t;
      const bool ok = (w < limit) & !((r2 == 0.0) & (zj <= 0.0));
      // theta / r, and its limit 1 / z on the axis in front.
      const double q = r2 > 0.0 ? off_axis[j] : on_axis[j];
      const double scale = q * (1.0 + w * (k1 + w * (k2 + w * (k3 + w * k4))));
      px.store(chunk, j, scale * xj, scale * yj, ok);
    }
  }
};

CAMGEO_ALWAYS_INLINE void fisheye_rows(const MapGrid& g, const double* k, double theta_max,
                                       const MapOut& out, std::int64_t first,
                                       std::int64_t last) {
  const Pixels px(g);
  map_rows(g, out, first, last, FisheyeFill{g, px, k, theta_max});
}

using FisheyeRows = void (*)(const MapGrid&, const double*, double, const MapOut&, std::int64_t,
                             std::int64_t);

#define CAMGEO_FISHEYE_COPY(suffix, target)                                                  \
  target void fisheye_rows_##suffix(const MapGrid& g, const double* k, double theta_max,      \
                                    const MapOut& out, std::int64_t first,                    \
                                    std::int64_t last) {                                      \
    fisheye_rows(g, k, theta_max, out, first, last);                                          \
  }

CAMGEO_FISHEYE_COPY(sse2, )
CAMGEO_FISHEYE_COPY(avx2, CAMGEO_TARGET_AVX2)
CAMGEO_FISHEYE_COPY(avx512, CAMGEO_TARGET_AVX512)
#undef CAMGEO_FISHEYE_COPY

std::int64_t min_rows_per_thread(std::int64_t width) {
  return std::max<std::int64_t>(1, kMinPixelsPerThread / std::max<std::int64_t>(1, width));
}

}  // namespace

void pinhole_map(const MapGrid& grid, const double* k, const double* tilt, bool has_denominator,
                 bool has_prism, bool has_tilt, double s_max, const MapOut& out) {
  Pinhole p;
  p.k1 = k[0];
  p.k2 = k[1];
  p.p1 = k[2];
  p.p2 = k[3];
  p.k3 = k[4];
  p.k4 = k[5];
  p.k5 = k[6];
  p.k6 = k[7];
  p.s1 = k[8];
  p.s2 = k[9];
  p.s3 = k[10];
  p.s4 = k[11];
  p.ta = tilt[0];
  p.tb = tilt[1];
  p.tc = tilt[2];
  p.td = tilt[3];
  p.te = tilt[4];
  p.tg = tilt[5];
  p.s_max = s_max;
  const PinholeRows rows =
      grid.rotation != nullptr ? pinhole_rows_for<true>(has_denominator, has_prism, has_tilt)
                               : pinhole_rows_for<false>(has_denominator, has_prism, has_tilt);
  parallel_for(grid.height, min_rows_per_thread(grid.width),
               [&](std::int64_t first, std::int64_t last) { rows(grid, p, out, first, last); });
}

void fisheye_map(const MapGrid& grid, const double* k, double theta_max, const MapOut& out) {
  const FisheyeRows rows =
      widest_copy(&fisheye_rows_sse2, &fisheye_rows_avx2, &fisheye_rows_avx512);
  parallel_for(grid.height, min_rows_per_thread(grid.width),
               [&](std::int64_t first, std::int64_t last) {
                 rows(grid, k, theta_max, out, first, last);
               });
}

}  // namespace camgeo

#include "render/trace_tiles.h"

#include <cmath>
#include <limits>

#include "render/interleaved.h"
#include "render/tiles.h"

// The hot loop is compiled for baseline x86-64 (SSE2, 2 doubles a vector) and also for
// AVX2 and AVX-512 (4 and 8), picked at load time by the CPU it runs on (GCC's function
// multiversioning): a portable build that uses the wide vectors where they exist. FMA
// contraction stays off (the AVX-512 target has FMA), so every clone computes the bits of
// the NumPy reference; unroll-and-jam stays off (GCC would jam two triangles into one
// scalar loop instead of vectorizing over the pixels).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define CAMGEO_RENDER_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#define CAMGEO_RENDER_GCC_OPTIONS 1
#else
#define CAMGEO_RENDER_SIMD_CLONES
#endif

namespace camgeo::render {

namespace {

// The z-buffer of one tile over its candidates: branch-free over the 64 pixels, so the
// compiler vectorizes the loop (the triangle index is int32: GCC cannot vectorize a select
// of int64 on a double compare with SSE2 alone).
#ifdef CAMGEO_RENDER_GCC_OPTIONS
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off", "no-loop-unroll-and-jam")
#endif
CAMGEO_RENDER_SIMD_CLONES
void nearest_hits(const double* __restrict dx, const double* __restrict dy,
                  const double* __restrict dz, const std::int64_t* candidates,
                  std::int64_t count, const double* tri, double* __restrict bt,
                  std::int32_t* __restrict bf) {
  for (std::int64_t p = 0; p < kTilePixels; ++p) {
    bt[p] = std::numeric_limits<double>::infinity();
    bf[p] = -1;
  }
  for (std::int64_t k = 0; k < count; ++k) {
    const auto f = static_cast<std::int32_t>(candidates[k]);
    const double* row = tri + f * kTriColumns;
    const double n0x = row[0], n0y = row[1], n0z = row[2];
    const double n1x = row[3], n1y = row[4], n1z = row[5];
    const double n2x = row[6], n2y = row[7], n2z = row[8];
    const double nx = row[9], ny = row[10], nz = row[11];
    const double abs_d = row[12];
    for (std::int64_t p = 0; p < kTilePixels; ++p) {
      const double x = dx[p], y = dy[p], z = dz[p];
      const double s0 = x * n0x + y * n0y + z * n0z;
      const double s1 = x * n1x + y * n1y + z * n1z;
      const double s2 = x * n2x + y * n2y + z * n2z;
      const double s = x * nx + y * ny + z * nz;
      const double t = abs_d / s;
      const bool hit = (s0 >= 0.0) & (s1 >= 0.0) & (s2 >= 0.0) & (s > 0.0) & (t < bt[p]);
      bt[p] = hit ? t : bt[p];
      bf[p] = hit ? f : bf[p];
    }
  }
}
#ifdef CAMGEO_RENDER_GCC_OPTIONS
#pragma GCC pop_options
#endif

// Traces one tile and writes its pixels (those inside the image).
void trace_tile(const double* rays, std::int64_t tile, const std::int64_t* offsets,
                const std::int64_t* triangles, const double* tri, const std::int64_t* owner,
                const std::int64_t* starts, std::int64_t tiles_x, bool headlight,
                double ambient, const TraceOutputs& out, double* bt, std::int32_t* bf) {
  const std::int64_t height = out.height, width = out.width;
  const double* dx = rays + tile * 3 * kTilePixels;
  const double* dy = dx + kTilePixels;
  const double* dz = dy + kTilePixels;
  nearest_hits(dx, dy, dz, triangles + offsets[tile], offsets[tile + 1] - offsets[tile],
               tri, bt, bf);
  const std::int64_t row0 = (tile / tiles_x) * kTile;
  const std::int64_t col0 = (tile % tiles_x) * kTile;
  for (std::int64_t p = 0; p < kTilePixels; ++p) {
    const std::int64_t row = row0 + p / kTile;
    const std::int64_t col = col0 + p % kTile;
    if (row >= height || col >= width) continue;
    const std::int64_t pixel = row * width + col;
    const std::int64_t f = bf[p];
    if (headlight) out.light[pixel] = 1.0;
    double* w = out.weights + 3 * pixel;
    if (f < 0) {
      out.distance[pixel] = 0.0;
      out.depth[pixel] = 0.0;
      out.mesh_id[pixel] = -1;
      out.triangle_id[pixel] = -1;
      w[0] = 0.0, w[1] = 0.0, w[2] = 0.0;
      continue;
    }
    const double x = dx[p], y = dy[p], z = dz[p];
    const double t = bt[p];
    out.distance[pixel] = t;
    out.depth[pixel] = t * z;
    const std::int64_t m = owner[f];
    out.mesh_id[pixel] = static_cast<std::int32_t>(m);
    out.triangle_id[pixel] = static_cast<std::int32_t>(f - starts[m]);
    const double* r = tri + f * kTriColumns;
    const double s0 = x * r[0] + y * r[1] + z * r[2];
    const double s1 = x * r[3] + y * r[4] + z * r[5];
    const double s2 = x * r[6] + y * r[7] + z * r[8];
    double total = s0 + s1 + s2;
    total = total > 0.0 ? total : 1.0;  // unreachable for a hit; no division by 0
    w[0] = s0 / total, w[1] = s1 / total, w[2] = s2 / total;
    if (headlight) {
      const double nx = r[9], ny = r[10], nz = r[11];
      const double cosine = (x * nx + y * ny + z * nz) / std::sqrt(nx * nx + ny * ny + nz * nz);
      out.light[pixel] = ambient + (1.0 - ambient) * std::abs(cosine);
    }
  }
}

}  // namespace

void trace_tiles(const double* rays, std::int64_t num_tiles, const std::int64_t* offsets,
                 const std::int64_t* triangles, const double* tri, const std::int64_t* owner,
                 const std::int64_t* starts, std::int64_t tiles_x, bool headlight,
                 double ambient, const TraceOutputs& out) {
  // Rows of tiles go round-robin to the threads: each thread writes whole image rows, so
  // no two threads share a cache line of the (int32) outputs.
  const std::int64_t tiles_y = num_tiles / tiles_x;
  for_each_interleaved(tiles_y, 2, [&](std::int64_t tile_row) {
    alignas(64) double bt[kTilePixels];
    alignas(64) std::int32_t bf[kTilePixels];
    for (std::int64_t tile = tile_row * tiles_x; tile < (tile_row + 1) * tiles_x; ++tile) {
      trace_tile(rays, tile, offsets, triangles, tri, owner, starts, tiles_x, headlight,
                 ambient, out, bt, bf);
    }
  });
}

}  // namespace camgeo::render

// Tracing: the nearest hit of every pixel ray among its tile's candidate triangles, written
// in image layout.
//
// For each tile (rays (T, 3, P), tiles.h) and each candidate f of
// triangles[offsets[k]:offsets[k + 1]], the ray d hits f iff s_i = d . n_i >= 0 and
// S = d . n > 0 (setup_triangles.h), at t = |D| / S; a z-buffer on t keeps the nearest,
// the smaller triangle index on a tie (candidates come in increasing order). A ray of
// zeros gives S = 0 and t = inf or NaN, which fail the test: no branch per pixel.
// Writes per pixel (H, W): distance t and depth t * d_z (0 where no hit), mesh_id =
// owner[f] and triangle_id = f - starts[mesh_id] (-1 where no hit), weights (H, W, 3) =
// s_i / (s0 + s1 + s2) (0 where no hit), and with headlight, light (H, W) =
// ambient + (1 - ambient) |cos| of the angle between ray and triangle (1 where no hit).
//
// Rows of tiles split over threads; each pixel belongs to one tile, so the output does not
// depend on the thread count. Preconditions: tri from setup_triangles, offsets/triangles
// from bin_triangles over the same tiles, fewer than 2^31 triangles; tiles_x * ceil(H /
// kTile) tiles; outputs C-contiguous.
#pragma once

#include <cstdint>

namespace camgeo::render {

struct TraceOutputs {
  std::int64_t height, width;
  double* distance;
  double* depth;
  std::int32_t* mesh_id;
  std::int32_t* triangle_id;
  double* weights;
  double* light;  // (H, W), written only with headlight
};

void trace_tiles(const double* rays, std::int64_t num_tiles, const std::int64_t* offsets,
                 const std::int64_t* triangles, const double* tri, const std::int64_t* owner,
                 const std::int64_t* starts, std::int64_t tiles_x, bool headlight,
                 double ambient, const TraceOutputs& out);

}  // namespace camgeo::render

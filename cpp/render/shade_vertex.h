// Vertex-color shading: out[pixel] = sum_i w_i colors[faces[f, i]] at the pixels where
// mesh_id == index, with f = triangle_id and w = the barycentric weights (trace_tiles).
//
// Preconditions: mesh_id, triangle_id (H, W); weights (H, W, 3); faces (F, 3) of mesh
// `index` with triangle_id < F where mesh_id == index; colors (V, C); out (H, W, C).
// Rows split over threads (each pixel written by one thread).
#pragma once

#include <cstdint>

namespace camgeo::render {

void shade_vertex(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                  const double* weights, std::int64_t height, std::int64_t width,
                  std::int32_t index, const std::int64_t* faces, const double* colors,
                  std::int64_t channels, double* out);

}  // namespace camgeo::render

// Face-color shading: out[pixel] = colors[triangle_id] at the pixels where
// mesh_id == index.
//
// Preconditions: mesh_id, triangle_id (H, W); colors (F, C) of mesh `index` with
// triangle_id < F where mesh_id == index; out (H, W, C). Rows split over threads.
#pragma once

#include <cstdint>

namespace camgeo::render {

void shade_face(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                std::int64_t height, std::int64_t width, std::int32_t index,
                const double* colors, std::int64_t channels, double* out);

}  // namespace camgeo::render

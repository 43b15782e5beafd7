// Texture shading: bilinear samples of a texture (edge padding) at the texture coordinates
// interpolated with the barycentric weights, where mesh_id == index.
//
// uv (V, 2) has its origin at the texture's bottom-left corner (v up): the texture pixel
// is (x, y) = (u W - 0.5, (1 - v) H - 0.5), clamped to the outer pixel centres (what
// sample_image's padding="edge" does); values are multiplied by scale (1/255 for uint8).
// T is the texture's element type (uint8, uint16, float, double), read as double.
//
// Preconditions: mesh_id, triangle_id (H, W); weights (H, W, 3); faces (F, 3), uv (V, 2)
// of mesh `index`; texture (tex_h, tex_w, C) with tex_h, tex_w >= 1 and finite values;
// out (H, W, C). Rows split over threads (each pixel written by one thread).
#pragma once

#include <cstdint>

namespace camgeo::render {

template <typename T>
void shade_texture(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                   const double* weights, std::int64_t height, std::int64_t width,
                   std::int32_t index, const std::int64_t* faces, const double* uv,
                   const T* texture, std::int64_t tex_h, std::int64_t tex_w,
                   std::int64_t channels, double scale, double* out);

}  // namespace camgeo::render

#include "render/shade_texture.h"

#include <algorithm>
#include <cmath>

#include "render/interleaved.h"

namespace camgeo::render {

template <typename T>
void shade_texture(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                   const double* weights, std::int64_t height, std::int64_t width,
                   std::int32_t index, const std::int64_t* faces, const double* uv,
                   const T* texture, std::int64_t tex_h, std::int64_t tex_w,
                   std::int64_t channels, double scale, double* out) {
  const double w_max = static_cast<double>(tex_w) - 1.0;
  const double h_max = static_cast<double>(tex_h) - 1.0;
  for_each_interleaved(height, 64, [&](std::int64_t row) {
    for (std::int64_t pixel = row * width; pixel < (row + 1) * width; ++pixel) {
      if (mesh_id[pixel] != index) continue;
      const std::int64_t* face = faces + 3 * static_cast<std::int64_t>(triangle_id[pixel]);
      const double* ua = uv + 2 * face[0];
      const double* ub = uv + 2 * face[1];
      const double* uc = uv + 2 * face[2];
      const double w0 = weights[3 * pixel], w1 = weights[3 * pixel + 1],
                   w2 = weights[3 * pixel + 2];
      const double u = w0 * ua[0] + w1 * ub[0] + w2 * uc[0];
      const double v = w0 * ua[1] + w1 * ub[1] + w2 * uc[1];
      // Python's min(max(a, 0), b): NaN-free inputs, so std::min/std::max agree with it.
      const double x = std::min(std::max(u * static_cast<double>(tex_w) - 0.5, 0.0), w_max);
      const double y =
          std::min(std::max((1.0 - v) * static_cast<double>(tex_h) - 0.5, 0.0), h_max);
      const std::int64_t x0 = std::min(static_cast<std::int64_t>(std::floor(x)), tex_w - 1);
      const std::int64_t y0 = std::min(static_cast<std::int64_t>(std::floor(y)), tex_h - 1);
      const std::int64_t x1 = std::min(x0 + 1, tex_w - 1);
      const std::int64_t y1 = std::min(y0 + 1, tex_h - 1);
      const double fx = x - static_cast<double>(x0);
      const double fy = y - static_cast<double>(y0);
      const T* t00 = texture + (y0 * tex_w + x0) * channels;
      const T* t01 = texture + (y0 * tex_w + x1) * channels;
      const T* t10 = texture + (y1 * tex_w + x0) * channels;
      const T* t11 = texture + (y1 * tex_w + x1) * channels;
      double* color = out + pixel * channels;
      for (std::int64_t k = 0; k < channels; ++k) {
        const double top =
            (1.0 - fx) * static_cast<double>(t00[k]) + fx * static_cast<double>(t01[k]);
        const double bottom =
            (1.0 - fx) * static_cast<double>(t10[k]) + fx * static_cast<double>(t11[k]);
        color[k] = scale * ((1.0 - fy) * top + fy * bottom);
      }
    }
  });
}

#define CAMGEO_SHADE_TEXTURE(T)                                                             \
  template void shade_texture<T>(const std::int32_t*, const std::int32_t*, const double*,  \
                                 std::int64_t, std::int64_t, std::int32_t,                  \
                                 const std::int64_t*, const double*, const T*, std::int64_t, \
                                 std::int64_t, std::int64_t, double, double*);
CAMGEO_SHADE_TEXTURE(std::uint8_t)
CAMGEO_SHADE_TEXTURE(std::uint16_t)
CAMGEO_SHADE_TEXTURE(float)
CAMGEO_SHADE_TEXTURE(double)
#undef CAMGEO_SHADE_TEXTURE

}  // namespace camgeo::render

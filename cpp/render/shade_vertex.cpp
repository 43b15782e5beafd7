#include "render/shade_vertex.h"

#include "render/interleaved.h"

namespace camgeo::render {

void shade_vertex(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                  const double* weights, std::int64_t height, std::int64_t width,
                  std::int32_t index, const std::int64_t* faces, const double* colors,
                  std::int64_t channels, double* out) {
  for_each_interleaved(height, 64, [&](std::int64_t row) {
    for (std::int64_t pixel = row * width; pixel < (row + 1) * width; ++pixel) {
      if (mesh_id[pixel] != index) continue;
      const std::int64_t* face = faces + 3 * static_cast<std::int64_t>(triangle_id[pixel]);
      const double* ca = colors + face[0] * channels;
      const double* cb = colors + face[1] * channels;
      const double* cc = colors + face[2] * channels;
      const double w0 = weights[3 * pixel], w1 = weights[3 * pixel + 1],
                   w2 = weights[3 * pixel + 2];
      for (std::int64_t k = 0; k < channels; ++k) {
        out[pixel * channels + k] = w0 * ca[k] + w1 * cb[k] + w2 * cc[k];
      }
    }
  });
}

}  // namespace camgeo::render

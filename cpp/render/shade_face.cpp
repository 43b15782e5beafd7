#include "render/shade_face.h"

#include "render/interleaved.h"

namespace camgeo::render {

void shade_face(const std::int32_t* mesh_id, const std::int32_t* triangle_id,
                std::int64_t height, std::int64_t width, std::int32_t index,
                const double* colors, std::int64_t channels, double* out) {
  for_each_interleaved(height, 64, [&](std::int64_t row) {
    for (std::int64_t pixel = row * width; pixel < (row + 1) * width; ++pixel) {
      if (mesh_id[pixel] != index) continue;
      const double* color = colors + static_cast<std::int64_t>(triangle_id[pixel]) * channels;
      for (std::int64_t k = 0; k < channels; ++k) out[pixel * channels + k] = color[k];
    }
  });
}

}  // namespace camgeo::render

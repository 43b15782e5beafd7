// The rays of pixels through a pinhole camera without distortion: the lens-free case of
// the single-item unprojection and of the whole-problem calls (triangulate_points,
// recover_relative_pose) whose camera needs no lens inversion.
//
// y = (v - cy) / fy, x = (u - cx - skew y) / fx, ray = (x, y, 1) / |(x, y, 1)|: the
// lens-free block of camgeo.camera.models.pinhole's _unproject, in its order of
// operations (every pixel is valid). intrinsics = (fx, fy, cx, cy, skew), skew read only
// with has_skew. Shapes (row-major): pixels (n, 2), rays (n, 3).
#pragma once

#include <cmath>
#include <cstdint>

namespace camgeo {

inline void lens_free_rays(const double* intrinsics, bool has_skew, const double* pixels,
                           std::int64_t n, double* rays) {
  const double fx = intrinsics[0], fy = intrinsics[1], cx = intrinsics[2], cy = intrinsics[3];
  const double skew = intrinsics[4];
  for (std::int64_t m = 0; m < n; ++m) {
    const double y = (pixels[2 * m + 1] - cy) / fy;
    const double x = has_skew ? (pixels[2 * m] - cx - skew * y) / fx : (pixels[2 * m] - cx) / fx;
    const double inv_norm = 1 / std::sqrt(x * x + y * y + 1);
    rays[3 * m] = x * inv_norm;
    rays[3 * m + 1] = y * inv_norm;
    rays[3 * m + 2] = inv_norm;
  }
}

}  // namespace camgeo

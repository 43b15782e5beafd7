// Two-view triangulation of ray pairs under one relative pose: triangulate.h on two
// cameras, then two_view_valid.h.
//
// Camera 1 is the world (identity, centre 0) and camera 2 sits at cam2_from_cam1
// (X_cam2 = R X + t; centre -R^T t); each pair (y1[p], y2[p]) is one point seen by both.
// points (n, 3) come out in camera 1's frame, 0 where not valid; valid: finite, rays not
// parallel (|sin| > parallel_sin), in front of both cameras. The same kernels, on the same
// arrays, as camgeo.triangulation.two_view.triangulate_rays.
// Shapes (row-major): y1, y2 (n, 3) nonzero, rotation (3, 3), translation (3,); method
// kLinear or kMidpoint (triangulate.h).
#pragma once

#include <cstdint>

namespace camgeo {

// |sin| of the angle between two rays below which they are parallel (two_view.py's).
constexpr double kParallelSin = 1e-12;

void triangulate_two_view_rays(const double* y1, const double* y2, std::int64_t n,
                               const double* rotation, const double* translation, int method,
                               double* points, bool* valid);

}  // namespace camgeo

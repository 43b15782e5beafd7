// Validity of two-view points: finite, rays not parallel, in front of both cameras.
//
// For points X (camera 1's frame) from rays y1 (camera 1) and y2 (camera 2), with
// X_cam2 = R X + t: valid = finite X, |y1 x R^T y2| > parallel_sin |y1| |y2|, and the
// depths along the rays y1 . X > 0 and y2 . (R X + t) > 0.
// Shapes (row-major): points, y1, y2 (N, 3), rotation (3, 3), translation (3,);
// valid (N,).
#pragma once

#include <cstdint>

namespace camgeo {

void two_view_valid(const double* points, const double* y1, const double* y2, std::int64_t n,
                    const double* rotation, const double* translation, double parallel_sin,
                    bool* valid);

}  // namespace camgeo

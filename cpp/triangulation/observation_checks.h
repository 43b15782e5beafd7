// Per observation: its squared reprojection error and whether its point is in front.
//
// Where evaluated[k] and projected[k]: squared[k] = |residual_k|^2 and front[k] =
// (y_k . X_cam > 0), the depth along the observed ray (which also holds for fisheye
// rays that point sideways); elsewhere squared[k] = inf, front[k] = false.
// Shapes (row-major): evaluated (M,), residuals (M, 2), projected (M,), rays (M, 3),
// points_cam (M, 3); outputs (M,).
#pragma once

#include <cstdint>

namespace camgeo {

void observation_checks(const bool* evaluated, const double* residuals, const bool* projected,
                        const double* rays, const double* points_cam, std::int64_t size,
                        double* squared, bool* front);

}  // namespace camgeo

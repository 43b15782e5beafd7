// Per point, the Gauss-Newton normal equations of its reprojection error.
//
// For each evaluated observation k of point p = point_idx[k] in camera i = image_idx[k],
// with J_k = d_cam[k] R_i (2 x 3: pixels by world point, d_cam the projection's
// derivative by the camera-frame point): hessian[p] += J_k^T J_k, gradient[p] +=
// J_k^T r_k, cost[p] += |r_k|^2. An evaluated observation its camera cannot project
// (projected[k] false) sets cost[p] = inf and adds nothing else.
// Shapes (row-major): point_idx, evaluated, image_idx, projected (M,), residuals (M, 2),
// d_cam (M, 2, 3), rotations (C, 3, 3); outputs hessian (P, 3, 3), gradient (P, 3),
// cost (P,), set here (zero where a point has no evaluated observation).
#pragma once

#include <cstdint>

namespace camgeo {

void normal_equations(const std::int64_t* point_idx, const bool* evaluated,
                      const std::int64_t* image_idx, const double* residuals,
                      const bool* projected, const double* d_cam, const double* rotations,
                      std::int64_t num_obs, std::int64_t num_points, double* hessian,
                      double* gradient, double* cost);

}  // namespace camgeo

// Reprojection residuals of bundle adjustment for the pinhole family, and their Jacobians.
//
// For observation o of world point X_j in camera i (cam_from_world = (R_i, t_i)):
//   q = R_i X_j + t_i,  (x, y) = (q_x, q_y) / q_z,  s = x^2 + y^2,
//   f = (1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3),
//   x" = x f + 2 p1 x y + p2 (s + 2 x^2) + s1 s + s2 s^2,
//   y" = y f + p1 (s + 2 y^2) + 2 p2 x y + s3 s + s4 s^2,
//   residual = (fx x" + cx, fy y" + cy) - observed
// (OpenCV's pinhole + rational + thin-prism lens without tilt; the equations of
// camera/models/pinhole.py), with the Jacobians with respect to the pose step (left SE(3)
// update, (v, omega): d q = v + omega x q), the world point and the refined intrinsics.
//
// Preconditions (checked by camgeo/reconstruction/bundle.py): params is (N, 16) per camera,
// fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 with zeros where absent (which leaves
// every formula exact); indices are in range; refined holds parameter columns (0 fx, 1 fy,
// 2 cx, 3 cy, 4 + i the i-th coefficient) or kTiedF (a focal length shared by fx and fy,
// the sum of both columns). A point closer to the camera plane than 1e-12 divides by 1e-12
// (a huge but finite residual, which the optimizer rejects). The arithmetic is that of the
// former numba kernel, in the same order.
#pragma once

#include <cstdint>

namespace camgeo {

// The refined-column code of a tied focal length fx = fy = f.
constexpr std::int64_t kTiedF = -1;

struct PinholeObservations {
  const double* points;        // (P, 3)
  const double* rotations;     // (N, 3, 3)
  const double* translations;  // (N, 3)
  const double* params;        // (N, 16)
  const std::int64_t* point_idx;  // (M,)
  const std::int64_t* image_idx;  // (M,)
  const double* pixels;        // (M, 2)
  std::int64_t num_observations;
};

// residuals (M, 2); depths (M,) the z of each point in its camera, or nullptr.
void pinhole_residuals(const PinholeObservations& obs, double* residuals, double* depths);

// residuals (M, 2), d_pose (M, 2, 6), d_point (M, 2, 3), d_intrinsics (M, 2, K).
void pinhole_reprojection(const PinholeObservations& obs, const std::int64_t* refined,
                          std::int64_t num_refined, double* residuals, double* d_pose,
                          double* d_point, double* d_intrinsics);

}  // namespace camgeo

// The relative pose of an essential matrix by cheirality: recover_relative_pose's kernel.
//
// poses_from_essential: E = U diag(s1, s2, 0) V^T (U, V turned to det +1), W = [[0, -1,
// 0], [1, 0, 0], [0, 0, 1]]: the four cam2_from_cam1 (R1, t), (R1, -t), (R2, t), (R2, -t)
// with R1 = U W V^T, R2 = U W^T V^T, t = U[:, 2] (Hartley & Zisserman 2nd ed., result
// 9.19), in camgeo.epipolar.decompose.poses_from_essential's order. recover_pose votes
// among them with the midpoint points in front of both cameras
// (triangulation/two_view_rays.h), the first of the most votes winning, then
// triangulates the winner's points linearly: camgeo.epipolar.estimate._recover_from_rays.
// Shapes (row-major): essential (3, 3); rays1, rays2 (n, 3) nonzero; outputs points
// (n, 3) in camera 1's frame (0 where not in front), in_front (n,).
#pragma once

#include <cstdint>

namespace camgeo {

struct RecoveredPose {
  double rotation[9];
  double translation[3];
  std::int64_t num_in_front;  // 0: no candidate puts a point in front (no pose)
};

// rotations (4, 3, 3) and translations (4, 3) of the four candidates.
void poses_from_essential(const double* essential, double* rotations, double* translations);

RecoveredPose recover_pose(const double* essential, const double* rays1, const double* rays2,
                           std::int64_t n, double* points, bool* in_front);

}  // namespace camgeo

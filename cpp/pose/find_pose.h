// find_camera_pose on one camera in one call: the problem's checks, the method (a direct
// solver, or P3P RANSAC), the seeds (the IPPE flip candidate of a planar target), their
// refinement and the report (pixel errors, inliers, the distinct points among them).
//
// The steps and rules of camgeo.pose.estimate (docs/solvers.md, "find_camera_pose, the
// pipeline"), with its solvers in C++ (pose/pnp_solvers.h, pose/p3p.h, the RANSAC of
// pose/pnp_ransac.h, the refinement of pose/refine_pose.h) and the camera of
// camera/lens.h. What is policy text stays in Python: this returns codes and counts, from
// which estimate.py writes the reasons and the test against chance.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "camera/lens.h"
#include "pose/pnp_ransac.h"
#include "pose/pnp_solvers.h"
#include "pose/refine_pose.h"
#include "pose/sqpnp.h"

namespace camgeo {

// The methods of find_camera_pose, in estimate.METHODS order.
enum class PoseMethod : int { kAuto = 0, kP3PRansac, kEpnp, kSqpnp, kIppe, kIppeSquare, kDlt };

struct FindPoseOptions {
  PoseMethod method = PoseMethod::kAuto;
  double threshold = 4.0;
  double confidence = 0.9999;
  std::int64_t max_iterations = 10000;
  bool refine = true;
  LossKind loss = LossKind::kLinear;
  double square_length = 0.0;
  std::uint64_t seed = 0;
};

// Why no pose was reported; kNone with a pose (the Python side still applies the test
// against chance).
enum class PoseFailure : int {
  kNone = 0,
  kInvalidPixels,     // count: pixels the camera cannot unproject (direct methods)
  kCoincident,        // the world points are coincident
  kCollinear,         // ... collinear
  kFewDistinct,       // count: distinct world points, fewer than 4
  kSolver,            // the direct solver's status and count
  kRansac,            // the RANSAC search found no success (the Python side says why)
  kAllBehind,         // every point lies behind the camera under the best pose
  kFewDistinctInliers,  // count: distinct world points among the inliers, fewer than 4
};

struct FindPoseReport {
  PoseFailure failure = PoseFailure::kNone;
  std::int64_t count = 0;
  int solver_status = 0;  // the direct solver's PnPStatus (sqpnp: its SqpnpStatus)
  PoseMethod used = PoseMethod::kAuto;
  bool planar = false;
  bool ran_ransac = false;
  RansacReport<PoseModel> ransac;
  // The refined seeds, best first (2 for a planar target with its flip candidate).
  int num_poses = 0;
  PoseModel poses[2];
  double errors[2] = {0.0, 0.0};  // RMS pixel error over the inliers
  double covariances[2][36];
  std::vector<bool> inlier_mask;  // within the threshold under the best pose
  std::int64_t num_inliers = 0;
  double rms_error = 0.0;  // over those inliers
  double log10_nfa = std::nan("");  // of a direct fit's inliers (RANSAC: see its report)
};

// points (n, 3), pixels (n, 2), rays (n, 3) (unit; anything where not valid), valid (n,).
FindPoseReport find_pose(const Lens& lens, const double* points, const double* pixels,
                         const double* rays, const bool* valid, std::int64_t n,
                         const FindPoseOptions& options);

// The angle (radians) between two rotations (so3.rotation_angle of R1^T R2).
double rotation_angle_between(const double* R1, const double* R2);

}  // namespace camgeo

// The non-minimal PnP solvers: EPnP, IPPE (any plane, and the square marker) and the DLT.
//
// Each solves lambda_i * y_i = R * x_i + t for (R, t), cam_from_world (the Python side wraps
// it in a Pose, never a bare R, t), from n rays y_i in the camera frame and the world points
// x_i they observe, in least squares:
// - epnp: V. Lepetit, F. Moreno-Noguer and P. Fua, "EPnP: An Accurate O(n) Solution to the
//   PnP Problem", IJCV 81(2), 2009, on rays, with Gauss-Newton on the betas (epnp.cpp);
// - ippe, ippe_square: T. Collins and A. Bartoli, "Infinitesimal Plane-Based Pose
//   Estimation", IJCV 109(3), 2014, in a virtual camera whose axis is the mean ray; both
//   candidates of the flip ambiguity (ippe.cpp);
// - dlt: the direct linear transformation (Hartley & Zisserman, 2nd ed., sec. 7.1) on rays
//   (dlt.cpp).
// The same steps, choices and tolerances as camgeo.pose.solvers' former NumPy solvers (now
// the oracle in tests/pose/_numpy_solvers.py). Preconditions: finite input, nonzero rays,
// n >= 4 (epnp, ippe) or n >= 6 (dlt); degenerate data give a status, never an exception.
#pragma once

#include <cstdint>

#include <Eigen/Core>

namespace camgeo {

// Why a PnP solver found no pose (kOk when it did); the Python side turns each into the
// reason text of the NumPy solvers.
enum class PnPStatus : int {
  kOk = 0,
  kCoincidentPoints = 1,      // the world points are one point
  kCollinearPoints = 2,       // ... on one line
  kCoplanarPoints = 3,        // ... on one plane (dlt: it needs depth)
  kNotCoplanar = 4,           // ... not on one plane (ippe: it needs a plane)
  kSameRayDirection = 5,      // every ray has the same direction
  kPointsBehind = 6,          // the best fit puts most points behind (count: how many)
  kRankDeficient = 7,         // the DLT system has a null space of dimension > 1
  kRaysWholeSphere = 8,       // ippe: the mean ray vanishes
  kRaysBeyondHemisphere = 9,  // ippe: a ray at 90 degrees or more from the mean ray
  kDegenerateHomography = 10, // ippe: the plane-to-image homography is degenerate
  kDegenerateSquareImage = 11 // ippe_square: three corners' images on one line
};

struct PnPCandidate {
  double rotation[9];
  double translation[3];
  double rms_error_rad;
};

struct PnPSolution {
  PnPStatus status = PnPStatus::kOk;
  std::int64_t count = 0;      // the number a reason text needs (points behind, ...), else 0
  int num_candidates = 0;      // 1, or 2 for IPPE's two candidates, best first
  PnPCandidate candidates[2];  // rotation row-major, cam_from_world
};

// rays (n, 3) in the camera frame (any nonzero length), points (n, 3) world, row-major.
PnPSolution epnp(const double* rays, const double* points, std::int64_t n);
PnPSolution ippe(const double* rays, const double* points, std::int64_t n);
PnPSolution ippe_square(const double* rays, double square_length);  // 4 rays
PnPSolution dlt(const double* rays, const double* points, std::int64_t n);

// The shape of a point set, as camgeo.pose.solvers._common.shape_of decides it.
enum class PointShape : int { kCoincident = 0, kCollinear = 1, kPlanar = 2, kGeneral = 3 };

// The principal frame of points (n, 3): centroid, axes (rows, by decreasing spread; a
// right-handed frame, axes 0 and 1 with their largest-magnitude component positive, axis 2
// their cross product; axis 2 is the normal of the best-fitting plane) and spreads (the
// singular values of the centred points over sqrt(n), RMS extents), as
// camgeo.pose.solvers._common.plane_frame. Axes from the eigenvectors of the scatter matrix,
// spreads from the points' projections on them (exact where the scatter's eigenvalues lose
// the small spreads to rounding).
struct PlaneFrame {
  Eigen::Vector3d centre;
  Eigen::Matrix3d axes;  // rows
  Eigen::Vector3d spreads;
};
PlaneFrame plane_frame(const double* points, std::int64_t n);

// Coincident (spread 0 <= 1e-12 of the largest |coordinate|), collinear (spread 1 <= 1e-9
// spread 0), planar (spread 2 <= 1e-9 spread 0) or general.
PointShape shape_of(const double* points, std::int64_t n, const PlaneFrame& frame);

}  // namespace camgeo

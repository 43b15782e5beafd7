// SQPnP: the globally optimal camera pose from n >= 3 rays and the world points they observe.
//
// Minimizes the object-space error sum_i |P_i (R x_i + t)|^2 over rotations R and
// translations t (cam_from_world; the Python side wraps them in a Pose, never a bare R, t),
// with P_i = I - y_i y_i^T / |y_i|^2 the projector onto the orthogonal complement of ray
// y_i: the squared distance of each camera-frame point from its ray's line. On rays, any
// nonzero direction works (fisheye rays beyond 90 degrees included), not only z > 0.
//
// G. Terzakis and M. Lourakis, "A Consistently Fast and Globally Optimal Solution to the
// Perspective-n-Point Problem", ECCV 2020. The translation is linear in r = vec(R)
// (t = -S^-1 B r), so the cost is r^T Omega r with a 9 x 9 Omega accumulated in one pass
// over the points (centred on their centroid). From the nearest rotations of +-sqrt(3) e_k,
// e_k the eigenvectors of Omega's null space (at least one) and of every further
// eigenvalue lambda_k with 3 lambda_k below the best cost found so far, sequential
// quadratic programming on the six orthonormality constraints finds each regional
// minimum; each is projected onto SO(3) (SVD). The answer is the least-cost minimum that
// puts most points in front of the camera (positive depth along their rays), polished by
// further SQP steps to a step of 1e-13.
//
// Preconditions: rows of `rays` nonzero; n >= 3. Coincident or collinear world points
// (the tests of camgeo.pose.solvers._common.shape_of), rays all of one direction and
// non-finite input give no pose (status codes below).
#pragma once

#include <cstdint>

namespace camgeo {

// Why sqpnp found no pose (0: it found one); camgeo/pose/solvers/_sqpnp.py words them.
enum SqpnpStatus : int {
  kSqpnpOk = 0,
  kSqpnpCoincident = 1,    // the world points are one point
  kSqpnpCollinear = 2,     // the world points lie on a line
  kSqpnpSameRay = 3,       // every ray has the same direction
  kSqpnpBehind = 4,        // every minimum found puts most points behind the camera
  kSqpnpNotFinite = 5,     // NaN or infinite input
};

// rays (n, 3) camera frame, points (n, 3) world, row-major; n >= 3. Returns false (and sets
// *status to a nonzero code the Python side turns into a reason) when no pose is found.
// Writes rotation (3, 3) row-major and translation (3) of cam_from_world, and the RMS over
// the points of the angle between each ray and its camera-frame point (radians).
bool sqpnp(const double* rays, const double* points, std::int64_t n, double* rotation /*9*/,
           double* translation /*3*/, double* rms_error_rad, int* status);

}  // namespace camgeo

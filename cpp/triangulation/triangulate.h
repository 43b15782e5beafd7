// Triangulation of many points from the rays of their views, in closed form per point.
//
// Each point p reads its usable observations order[offsets[p]:offsets[p + 1]] (a
// counting sort by point): ray y_k (camera frame, nonzero, normalized here), rotated to
// the world, d_k = R_k^T y_k, from camera centre C_k. All sums are taken in the point's
// own frame, u_k = (C_k - g) / s (g the centroid of its centres, s their RMS spread),
// so the result does not depend on the world's origin or unit. Per method:
//
// - midpoint: the point nearest to all rays in least squares,
//   sum_k (I - d_k d_k^T)(X - u_k) = 0, i.e. A X = -b with A = sum (I - d d^T),
//   b = -sum (I - d d^T) u: one symmetric 3 x 3 solve (cofactors).
// - linear: the homogeneous DLT on the rays (Hartley & Zisserman 2nd ed., sec. 12.2;
//   "Linear-Eigen" of Hartley & Sturm, "Triangulation", CVIU 1997): the unit null
//   vector of the rows (I - y_k y_k^T)[R_k | t_k], the smallest eigenvector of the
//   4 x 4 normal matrix M = [[A, b], [b^T, c]], c = sum |(I - d d^T) u|^2. It solves
//   (A - mu I) X = -b with mu the smallest eigenvalue, the root of the secular equation
//   c - mu - b^T (A - mu I)^-1 b = 0, found by Newton (Rayleigh-quotient) steps from
//   the midpoint (mu = 0); a step past A's smallest eigenvalue is halved.
// - optimal (exactly two usable views): Lindstrom's niter2 (niter2.h) on the two
//   normalized image planes scaled by each camera's focal lengths, with F built from
//   the poses, then the corrected rays' midpoint. Other view counts, a ray with
//   z <= 1e-12 in its camera, or a zero F fall back to linear.
//
// Status per point: 0 ok, 1 too few views (< 2 usable), 2 degenerate (zero baseline,
// parallel rays: det(A) <= 1e-24 (trace(A)/3)^3, or a non-finite result). Points not ok
// are NaN. The arithmetic, in its order, of the numba kernel it replaced (which it
// matched to the last bit).
//
// Shapes (row-major): rays_cam (M, 3), usable (M,), image_idx (M,), order (M,),
// offsets (P + 1,), rotations (C, 3, 3) cam_from_world, centres (C, 3) world,
// focal (C, 2) fx fy; outputs points (P, 3), status (P,). Splits over points.
#pragma once

#include <cstdint>

namespace camgeo {

enum TriangulationMethod : int { kLinear = 0, kMidpoint = 1, kOptimal = 2 };
enum TriangulationStatus : std::int8_t { kOk = 0, kTooFewViews = 1, kDegenerate = 2 };

void triangulate(const double* rays_cam, const bool* usable, const std::int64_t* image_idx,
                 const std::int64_t* order, const std::int64_t* offsets,
                 std::int64_t num_points, const double* rotations, const double* centres,
                 const double* focal, int method, double* points, std::int8_t* status);

}  // namespace camgeo

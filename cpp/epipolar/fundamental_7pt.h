// Seven-point fundamental matrices of a batch of samples (the RANSAC minimal solver).
//
// Solves x2_i^T F x1_i = 0 (i = 1..7) with det F = 0: F = a F1 + (1 - a) F2 over the 2-D
// null space F1, F2 of the 7 x 9 system, det F(a) = 0 a cubic in a (Hartley & Zisserman,
// Multiple View Geometry, 2nd ed., sec. 11.1.2). The null space comes from Gaussian
// elimination (row pivoting; full pivoting where that is ill-conditioned) instead of an
// SVD, the cubic's real roots in closed form (polished by two Newton steps) instead of a
// companion eigenproblem; any basis of the null space spans the same pencil, so the
// solutions agree with camgeo.epipolar.fundamental_7pt up to sign and order. Each
// solution is then mapped by T2^T F T1 and scaled to unit Frobenius norm.
//
// Preconditions: points normalized (centroid near 0, spread near 1) for conditioning.
// Degenerate samples (the 7 x 9 system of rank < 7 to 1e-10 relative, a vanishing cubic)
// get no solution. Up to 3 solutions per sample.
#pragma once

#include <cstdint>

namespace camgeo::epipolar {

// points1, points2: (N, 2); samples: (S, 7) indices into them; t1, t2: (3, 3);
// out: (S, 3, 3, 3), the unused slots 0; counts: (S,).
void fundamental_7pt_batch(const double* points1, const double* points2,
                           const std::int64_t* samples, std::int64_t num_samples,
                           const double* t1, const double* t2, double* out,
                           std::int64_t* counts);

// Real roots of c3 a^3 + c2 a^2 + c1 a + c0 (c3 != 0), Newton-polished, into roots (3,);
// their count (1 or 3).
int cubic_roots(double c3, double c2, double c1, double c0, double* roots);

}  // namespace camgeo::epipolar

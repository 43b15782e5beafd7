// Least-squares refits of the RANSAC loop's local optimization, on the inliers `indices`.
//
// - fundamental_refit: the normalized 8-point algorithm (Hartley, "In defense of the
//   eight-point algorithm", PAMI 1997; Hartley & Zisserman, alg. 11.1), as
//   camgeo.epipolar.fundamental_8pt computes it: Hartley normalization of each image's
//   points, the 9 x 9 normal matrix A^T A of the rows x2 (x) x1 (no N x 9 system), its
//   eigenvector of the smallest eigenvalue by Jacobi, degenerate when the second smallest
//   singular value is below rtol times the largest; rank 2 by removing the direction of
//   F's smallest singular value (the last eigenvector of F^T F); T2^T F T1, unit norm.
// - homography_refit: the normalized DLT (Hartley & Zisserman, alg. 4.2) through its 9 x 9
//   normal matrix, as camgeo.epipolar.estimators.homography_normal_dlt: the same
//   degeneracy tests (repeated points, a rank-deficient system, a singular solution, all
//   to sqrt(eps)) and scaling (H[2, 2] = 1 unless it is tiny) as homography_dlt.
//
// Preconditions: pixels (N, 2), indices (n,) in [0, N), n >= 8 (F) or >= 4 (H).
// Both return whether the fit is valid; out (3, 3) is written either way.
#pragma once

#include <cstdint>

namespace camgeo::epipolar {

bool fundamental_refit(const double* pixels1, const double* pixels2,
                       const std::int64_t* indices, std::int64_t num_indices, double rtol,
                       double* out);

bool homography_refit(const double* pixels1, const double* pixels2,
                      const std::int64_t* indices, std::int64_t num_indices, double* out);

// The Hartley normalization of pixels (n, 2), as camgeo.epipolar.fundamental_8pt's
// hartley_normalization: normalized (n, 2) = T [points; 1] with T (3, 3) moving the
// centroid to the origin and the mean distance to it to sqrt(2) (scale 1 where it is 0).
void hartley_normalize(const double* points, std::int64_t n, double* normalized, double* t);

// numpy.linalg.eigh of a small symmetric a (n x n, n <= 9; a is kept) by Jacobi (tests).
void symmetric_eigh(const double* a, int n, double* values, double* vectors);

}  // namespace camgeo::epipolar

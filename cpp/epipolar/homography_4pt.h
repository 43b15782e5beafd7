// Four-point homographies of a batch of samples (the RANSAC minimal solver).
//
// Solves dst_i ~ H src_i (i = 1..4): camgeo.homogeneous.homography_dlt on four points
// (Hartley normalization of each point set, the same degeneracy tests), with H in closed
// form through the projective basis of each normalized set, H = M2 M1^-1 (M mapping
// e1, e2, e3, (1, 1, 1) to the four points), instead of an 8 x 9 SVD. Scaled as
// homography_dlt scales: H[2, 2] = 1 where |H[2, 2]| > sqrt(eps) ||H||_F, else unit norm
// with H[2, 2] >= 0.
//
// Preconditions: none on the points. Degenerate samples (repeated points, three points
// collinear in either image to sqrt(eps), a singular H) are flagged invalid, H = I.
#pragma once

#include <cstdint>

namespace camgeo::epipolar {

// src, dst: (S, 4, 2); out: (S, 3, 3); valid: (S,).
void homography_4pt_batch(const double* src, const double* dst, std::int64_t num_samples,
                          double* out, bool* valid);

}  // namespace camgeo::epipolar

// Tolerances shared by the homography kernels: homography_dlt's sqrt(eps) (the bound on
// the normalized spread, on collinearity, on the rank of the system and on det H).
#pragma once

namespace camgeo::epipolar {

constexpr double kHomographyRtol = 1.4901161193847656e-08;  // sqrt(2^-52)

}  // namespace camgeo::epipolar

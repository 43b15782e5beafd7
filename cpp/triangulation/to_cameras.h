// Points in the cameras of their observations: R_c X_j + t_c for each selected one.
//
// out[q] = R_c X_j + t_c with j = point_idx[obs[q]], c = image_idx[obs[q]].
// Shapes (row-major): points (P, 3), point_idx (M,), image_idx (M,), obs (K,),
// rotations (C, 3, 3) cam_from_world, translations (C, 3); out (K, 3).
#pragma once

#include <cstdint>

namespace camgeo {

void to_cameras(const double* points, const std::int64_t* point_idx,
                const std::int64_t* image_idx, const std::int64_t* obs, std::int64_t num_obs,
                const double* rotations, const double* translations, double* out);

}  // namespace camgeo

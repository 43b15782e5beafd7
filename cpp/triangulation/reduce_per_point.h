// Per-point summaries of the checks over each point's used views.
//
// For every point p with a finite position, over its observations k (the counting sort
// order/offsets of group_by_index) with used[k]: rms[p] = sqrt(mean squared_error[k]),
// worst[p] = sqrt(max squared_error[k]), front[p] = all in_front[k], angle[p] = the
// largest angle (degrees) between the rays C_i -> X from the views' camera centres,
// atan2(|u x v|, u . v) over the pairs (exact near 0 and 180 degrees; no unit vectors
// needed). Points without used views or position: NaN, NaN, false, NaN.
//
// Shapes (row-major): order (M,), offsets (P + 1,), used (M,), image_idx (M,),
// squared_error (M,), in_front (M,), points (P, 3), centres (C, 3); outputs (P,) each.
// Splits over points.
#pragma once

#include <cstdint>

namespace camgeo {

void reduce_per_point(const std::int64_t* order, const std::int64_t* offsets,
                      std::int64_t num_points, const bool* used, const std::int64_t* image_idx,
                      const double* squared_error, const bool* in_front, const double* points,
                      const double* centres, double* rms, double* worst, bool* front,
                      double* angle_deg);

}  // namespace camgeo

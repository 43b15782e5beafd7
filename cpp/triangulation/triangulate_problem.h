// triangulate_points of one problem in one call: the closed-form points, the optional
// per-point Levenberg-Marquardt, the checks and the covariances.
//
// The steps of camgeo.triangulation.multi_view.triangulate_points (and refine.py's
// refine_points), on the kernels of this room, with the cameras' projections through
// camera/lens.h (pinhole family or Kannala-Brandt, the Python models' pixels, masks and
// derivatives):
//   1. the centres C_c = -R_c^T t_c, the counting sort by point (group_by_index.h), the
//      points and their status (triangulate.h) from the unit rays of the usable
//      observations;
//   2. with refine: LM from damping 1e-3 on each located point's reprojection error,
//      every active point stepping together (damped_steps.h, normal_equations.h,
//      accept_steps.h with step and cost tolerances 1e-9 and 1e-12, damping at most
//      1e10), at most max_iterations rounds;
//   3. the checks over each located point's usable views (observation_checks.h,
//      reduce_per_point.h): "behind camera", then "small angle" (angle < min_angle_deg),
//      then "large error" (worst error > max_error_px);
//   4. with sigma > 0: sigma^2 (J^T J)^-1 of each valid point whose |det(J^T J)| >
//      1e-300, NaN elsewhere.
// Shapes (row-major): lenses (C,), rotations (C, 3, 3) and translations (C, 3)
// cam_from_world, focal (C, 2); point_idx, image_idx (M,) in range, pixels (M, 2),
// rays (M, 3) nonzero and usable (M,) (the models' unprojections).
#pragma once

#include <cstdint>
#include <vector>

#include "camera/lens.h"

namespace camgeo {

// The status codes past triangulate.h's (camgeo.triangulation.REASONS).
enum CheckStatus : std::int8_t { kBehind = 3, kSmallAngle = 4, kLargeError = 5 };

struct TriangulationOptions {
  int method = 0;  // TriangulationMethod
  bool refine = false;
  std::int64_t max_iterations = 20;
  double min_angle_deg = 0.0;
  double max_error_px = 0.0;  // <= 0: no check
  double sigma_px = 0.0;      // <= 0: no covariance
};

// Outputs, each (P,) or (P, 3) / (P, 3, 3) row-major, allocated by the caller.
struct TriangulationOutputs {
  double* points;
  std::int8_t* status;
  double* rms;
  double* worst;
  double* angle_deg;
  bool* in_front;
  std::int64_t* num_views;
  double* covariance;  // nullptr without sigma
};

// Returns the refinement's iterations (0 without refine).
std::int64_t triangulate_problem(const std::vector<Lens>& lenses, const double* rotations,
                                 const double* translations, const double* focal,
                                 const std::int64_t* point_idx, const std::int64_t* image_idx,
                                 const double* pixels, const double* rays, const bool* usable,
                                 std::int64_t num_obs, std::int64_t num_points,
                                 const TriangulationOptions& options,
                                 const TriangulationOutputs& out);

}  // namespace camgeo

// One camera's intrinsics for the whole-problem estimators: the pixel of a camera-frame
// point and d pixel / d point, for OpenCV's pinhole family (0, 4, 5, 8, 12 or 14
// coefficients, optional skew; camera/pinhole_project.h) or Kannala-Brandt (8 parameters,
// 9 with skew; camera/kannala_brandt.h). The formulas are those files' (one copy each),
// in the order of operations of camgeo.camera.models.pinhole and .kannala_brandt, so
// that a point gets PinholeModel / KannalaBrandtModel.project_with_jacobians's pixel,
// mask and d_points.
//
// What camgeo.camera._lens.lens_spec packs (the Python side builds and checks it; C++
// trusts it):
//   kPinhole:       params fx fy cx cy [skew] k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tau_x
//                   tau_y]]]]; extras (9,) = (num_distortion, has_skew, s_max, a, b, c,
//                   d, e, g): the valid disc x^2 + y^2 < s_max on the normalized plane
//                   (inf without distortion) and the tilt matrix's entries (zeros unless
//                   num_distortion is 14).
//   kKannalaBrandt: params fx fy cx cy [skew] k1 k2 k3 k4; extras (1,) = (theta_max,).
#pragma once

#include "camera/kannala_brandt.h"
#include "camera/pinhole_project.h"

namespace camgeo {

// One camera's intrinsics: OpenCV's pinhole family or Kannala-Brandt.
class Lens {
 public:
  enum class Kind : int { kPinhole = 0, kKannalaBrandt = 1 };
  // params, extras: what camgeo.camera._lens.lens_spec packs (above); copied.
  Lens(Kind kind, const double* params, int num_params, const double* extras, int num_extras);
  // The pixel (u, v) of a camera-frame point and d pixel / d point (2x3 row-major; skipped
  // when d_point is nullptr). Returns valid, by the same rules as the Python model's project
  // (in front, inside the model's valid region, ...); an invalid point gets the model's
  // placeholder pixel and, for a pinhole lens, zero derivatives.
  bool project(const double* point, double* pixel, double* d_point) const;

  Kind kind() const { return kind_; }

 private:
  Kind kind_;
  PinholeProjection pinhole_{};
  KannalaBrandtProjection kannala_brandt_{};
};

}  // namespace camgeo

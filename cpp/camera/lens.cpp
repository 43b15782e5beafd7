#include "camera/lens.h"

namespace camgeo {

Lens::Lens(Kind kind, const double* params, int num_params, const double* extras,
           int num_extras)
    : kind_(kind) {
  (void)num_extras;  // fixed by the kind (lens.h)
  if (kind == Kind::kPinhole) {
    pinhole_ = pinhole_projection(params, static_cast<int>(extras[0]), extras[1] != 0,
                                  extras[2], extras + 3);
  } else {
    kannala_brandt_ = kannala_brandt_projection(params, num_params, extras[0]);
  }
}

bool Lens::project(const double* point, double* pixel, double* d_point) const {
  switch (kind_) {
    case Kind::kPinhole:
      return pinhole_project_point(pinhole_, point, pixel, d_point);
    case Kind::kKannalaBrandt:
      return kannala_brandt_.project(point[0], point[1], point[2], pixel, d_point, nullptr);
  }
  return false;
}

}  // namespace camgeo

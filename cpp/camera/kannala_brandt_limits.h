// Where a Kannala-Brandt lens's view ends (camera/kannala_brandt.h has the model).
//
// For each row of k (n, 4) = k1..k4: theta_max, the first root in (0, pi) of
// d theta_d / d theta = 1 + 3 k1 theta^2 + ... + 9 k4 theta^8 (pi when there is none),
// and radius_max = theta_d(theta_max) (KannalaBrandtModel.max_angle and
// max_distorted_radius in camgeo.camera.models.kannala_brandt). In v = 1 / theta^2 the
// slope becomes the monic v^4 + 3 k1 v^3 + 5 k2 v^2 + 7 k3 v + 9 k4, whose roots are the
// eigenvalues of its companion matrix; the largest real v > 1 / pi^2 gives the first
// root, which four Newton steps on the slope polish (a double root, a slope that only
// touches zero, also ends the monotone range). Any finite k.
#pragma once

#include <cstdint>

namespace camgeo {

void kannala_brandt_limits(const double* k, std::int64_t n, double* theta_max,
                           double* radius_max);

}  // namespace camgeo

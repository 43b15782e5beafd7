#include "camera/kannala_brandt_limits.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace camgeo {

void kannala_brandt_limits(const double* k, std::int64_t n, double* theta_max,
                           double* radius_max) {
  constexpr double kPi = 3.141592653589793;
  for (std::int64_t i = 0; i < n; ++i) {
    const double k1 = k[4 * i], k2 = k[4 * i + 1], k3 = k[4 * i + 2], k4 = k[4 * i + 3];
    Eigen::Matrix4d companion = Eigen::Matrix4d::Zero();
    companion.row(0) << -(3 * k1), -(5 * k2), -(7 * k3), -(9 * k4);
    companion(1, 0) = companion(2, 1) = companion(3, 2) = 1.0;
    const Eigen::EigenSolver<Eigen::Matrix4d> solver(companion, false);
    // A root is real when its imaginary part is at rounding level; a double root may
    // come out with an imaginary part of order sqrt(eps), still taken as real.
    double v_max = -std::numeric_limits<double>::infinity();
    for (int j = 0; j < 4; ++j) {
      const std::complex<double> root = solver.eigenvalues()[j];
      const bool real = std::abs(root.imag()) <= 1e-6 * std::max(std::abs(root), 1e-300);
      if (real && root.real() > 1 / (kPi * kPi)) v_max = std::max(v_max, root.real());
    }
    const bool has_root = std::isfinite(v_max);
    double theta = has_root ? 1 / std::sqrt(v_max) : kPi;
    for (int step = 0; step < 4; ++step) {
      const double w = theta * theta;
      const double slope = 1 + w * (3 * k1 + w * (5 * k2 + w * (7 * k3 + w * (9 * k4))));
      const double curvature = theta * (6 * k1 + w * (20 * k2 + w * (42 * k3 + w * (72 * k4))));
      const double delta = slope / (curvature != 0 ? curvature : 1.0);
      if (has_root && curvature != 0 && std::abs(delta) < 1e-3 * theta) theta = theta - delta;
    }
    theta = std::min(theta, kPi);
    theta_max[i] = theta;
    const double w = theta * theta;
    radius_max[i] = theta * (1 + w * (k1 + w * (k2 + w * (k3 + w * k4))));
  }
}

}  // namespace camgeo

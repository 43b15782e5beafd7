#include "pose/pnp_ransac.h"

#include <Eigen/Dense>

#include "lie/single.h"
#include "pose/p3p.h"

namespace camgeo {

int AbsolutePoseProblem::solve(const std::int64_t* sample, PoseModel* models) const {
  double rays[9], points[9], solutions[48];
  bool valid[4];
  for (int k = 0; k < 3; ++k) {
    for (int c = 0; c < 3; ++c) {
      rays[3 * k + c] = rays_[3 * sample[k] + c];
      points[3 * k + c] = points_[3 * sample[k] + c];
    }
  }
  p3p(rays, points, solutions, valid);
  int count = 0;
  for (int s = 0; s < 4; ++s) {
    if (!valid[s]) continue;
    const double* m = solutions + 12 * s;  // [R | t] (3, 4)
    PoseModel& model = models[count++];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) model.rotation[3 * r + c] = m[4 * r + c];
      model.translation[r] = m[4 * r + 3];
    }
  }
  return count;
}

bool AbsolutePoseProblem::refine(const PoseModel& start, const std::int64_t* inliers,
                                 std::int64_t count, PoseModel* out) const {
  constexpr int kSteps = 3;
  PoseModel current = start, previous{};
  bool has_previous = false, has_cost = false;
  double cost = 0.0;
  for (int step = 0; step < kSteps; ++step) {
    Eigen::Matrix<double, 6, 6> normal = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> gradient = Eigen::Matrix<double, 6, 1>::Zero();
    double new_cost = 0.0;
    const double* R = current.rotation;
    const double* t = current.translation;
    for (std::int64_t k = 0; k < count; ++k) {
      const std::int64_t i = inliers[k];
      const double* x = points_ + 3 * i;
      const double* w = rows_ + 9 * i;
      double p[3];
      for (int r = 0; r < 3; ++r) {
        p[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2] + t[r];
      }
      double q[3];
      for (int a = 0; a < 3; ++a) q[a] = w[3 * a] * p[0] + w[3 * a + 1] * p[1] + w[3 * a + 2] * p[2];
      if (!(q[2] > 0)) {  // a point behind: the last pose with every point in front
        if (!has_previous || !has_cost) return false;
        *out = previous;
        return true;
      }
      const double inv = 1.0 / q[2];
      Eigen::Matrix<double, 2, 6> jac;
      double r2[2];
      for (int a = 0; a < 2; ++a) {
        const double r = q[a] * inv;
        r2[a] = r;
        new_cost += r * r;
        const double g0 = (w[3 * a] - r * w[6]) * inv;
        const double g1 = (w[3 * a + 1] - r * w[7]) * inv;
        const double g2 = (w[3 * a + 2] - r * w[8]) * inv;
        jac.row(a) << g0, g1, g2, p[1] * g2 - p[2] * g1, p[2] * g0 - p[0] * g2,
            p[0] * g1 - p[1] * g0;
      }
      normal.noalias() += jac.transpose() * jac;
      gradient.noalias() += jac.transpose() * Eigen::Map<const Eigen::Vector2d>(r2);
    }
    if (has_cost && new_cost > cost) {
      current = previous;
      break;
    }
    cost = new_cost;
    has_cost = true;
    const Eigen::Matrix<double, 6, 1> delta = -normal.partialPivLu().solve(gradient);
    if (!delta.allFinite()) break;
    previous = current;
    has_previous = true;
    double update[9];
    so3_exp(delta.data() + 3, update);
    PoseModel moved;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        moved.rotation[3 * r + c] = update[3 * r] * R[c] + update[3 * r + 1] * R[3 + c] +
                                    update[3 * r + 2] * R[6 + c];
      }
      moved.translation[r] = update[3 * r] * t[0] + update[3 * r + 1] * t[1] +
                             update[3 * r + 2] * t[2] + delta[r];
    }
    current = moved;
    if (delta.norm() < 1e-12) break;
  }
  *out = current;
  return true;
}

}  // namespace camgeo

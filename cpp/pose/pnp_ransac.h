// P3P RANSAC on one camera's correspondences: the absolute-pose estimator of the compiled
// pipeline, in the RANSAC engine of robust/lo_msac.h.
//
// The residual of correspondence i under (R, t) is its pixel error to first order: with
// q = rows_i (R x_i + t), rows_i = [d pixel / d point at the ray, projected onto the plane
// orthogonal to it (2 x 3); the ray], the error is (q0, q1) / q2 (inf where q2 <= 0), as
// camgeo.pose.estimators.AbsolutePoseEstimator scores (docs/solvers.md, "The absolute-pose
// estimator"). Minimal samples go to Lambda Twist P3P (pose/p3p.h); the local optimization
// refits to the inliers by three Gauss-Newton steps on those residuals (the estimator's
// _gauss_newton: the left update R <- exp(w) R, t <- exp(w) t + v).
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "robust/lo_msac.h"

namespace camgeo {

struct PoseModel {
  double rotation[9];  // row-major, cam_from_world
  double translation[3];
};

class AbsolutePoseProblem {
 public:
  static constexpr int kSampleSize = 3;
  static constexpr int kMaxModels = 4;
  using Model = PoseModel;

  // rays (n, 3) unit, points (n, 3), rows (n, 3, 3) as above (zero for correspondences that
  // must never be inliers).
  AbsolutePoseProblem(const double* rays, const double* points, const double* rows,
                      std::int64_t n)
      : rays_(rays), points_(points), rows_(rows), n_(n) {}

  std::int64_t num_data() const { return n_; }
  int solve(const std::int64_t* sample, PoseModel* models) const;
  double squared_error(const PoseModel& model, std::int64_t i) const {
    const double* x = points_ + 3 * i;
    const double* R = model.rotation;
    const double* t = model.translation;
    const double p0 = R[0] * x[0] + R[1] * x[1] + R[2] * x[2] + t[0];
    const double p1 = R[3] * x[0] + R[4] * x[1] + R[5] * x[2] + t[1];
    const double p2 = R[6] * x[0] + R[7] * x[1] + R[8] * x[2] + t[2];
    const double* w = rows_ + 9 * i;
    const double q0 = w[0] * p0 + w[1] * p1 + w[2] * p2;
    const double q1 = w[3] * p0 + w[4] * p1 + w[5] * p2;
    const double q2 = w[6] * p0 + w[7] * p1 + w[8] * p2;
    if (!(q2 > 0)) return std::numeric_limits<double>::infinity();
    return (q0 * q0 + q1 * q1) / (q2 * q2);
  }
  bool refine(const PoseModel& start, const std::int64_t* inliers, std::int64_t count,
              PoseModel* out) const;

 private:
  const double* rays_;
  const double* points_;
  const double* rows_;
  std::int64_t n_;
};

// The residual rows of each correspondence (n, 3, 3) for AbsolutePoseProblem: the lens's
// d pixel / d point at the unit ray, projected onto the plane orthogonal to it, and the ray;
// zero where usable[i] is false.
template <typename Lens>
void pose_residual_rows(const Lens& lens, const double* rays, const bool* usable,
                        std::int64_t n, double* rows) {
  for (std::int64_t i = 0; i < n; ++i) {
    double* w = rows + 9 * i;
    if (!usable[i]) {
      std::fill(w, w + 9, 0.0);
      continue;
    }
    const double* r = rays + 3 * i;
    double pixel[2], d[6];
    lens.project(r, pixel, d);
    for (int a = 0; a < 2; ++a) {
      const double along = d[3 * a] * r[0] + d[3 * a + 1] * r[1] + d[3 * a + 2] * r[2];
      for (int c = 0; c < 3; ++c) w[3 * a + c] = d[3 * a + c] - along * r[c];
    }
    w[6] = r[0];
    w[7] = r[1];
    w[8] = r[2];
  }
}

}  // namespace camgeo

// Refinement of one camera pose on its pixels: Levenberg-Marquardt on the reprojection error
// through the camera model, with a robust loss, and the covariance of the result.
//
// Minimizes 0.5 sum_i rho(|project(R x_i + t) - u_i|^2) over cam_from_world = (R, t) with the
// left update (R, t) <- exp([v, w]) (R, t) (Pose.exp). The loop is camgeo.optim's
// solve_least_squares on this one block (optim/lm.py, docs/optim.md): the loss by IRLS
// scaling (every loss of optim/losses.py has rho'' <= 0), Marquardt's clamped diagonal
// damped by Nielsen's rule, and MINPACK's gradient, parameter and function tests with the
// same tolerances; the covariance is sigma^2 H^-1 with H the Gauss-Newton Hessian at the
// end, its rank taken in unit-diagonal coordinates as optim's dense pseudo-inverse does.
// tests/pose/test_compiled_pose.py holds the two to the same answer (1e-9).
#pragma once

#include <cmath>
#include <algorithm>
#include <cstdint>
#include <vector>

#include <Eigen/Dense>

#include "lie/single.h"

namespace camgeo {

// The losses of camgeo.optim.losses, by their index in LOSSES order.
enum class LossKind : int {
  kLinear = 0,
  kHuber,
  kSoftL1,
  kCauchy,
  kArctan,
  kTukey,
  kSigmaConsensus,
};

// rho(s) and rho'(s) of a loss at scale a (rho'' is not needed: IRLS).
inline void evaluate_loss(LossKind kind, double a2, double s, double* rho, double* rho1) {
  const double z = s / a2;
  double r, d;
  switch (kind) {
    case LossKind::kLinear:
      *rho = s;
      *rho1 = 1.0;
      return;
    case LossKind::kHuber: {
      const bool inlier = z <= 1.0;
      const double root = std::sqrt(inlier ? 1.0 : z);
      r = inlier ? z : 2.0 * root - 1.0;
      d = inlier ? 1.0 : 1.0 / root;
      break;
    }
    case LossKind::kSoftL1: {
      const double root = std::sqrt(1.0 + z);
      r = 2.0 * (root - 1.0);
      d = 1.0 / root;
      break;
    }
    case LossKind::kCauchy:
      r = std::log1p(z);
      d = 1.0 / (1.0 + z);
      break;
    case LossKind::kArctan:
      r = std::atan(z);
      d = 1.0 / (1.0 + z * z);
      break;
    case LossKind::kTukey: {
      const bool inlier = z <= 1.0;
      const double rest = inlier ? 1.0 - z : 0.0;
      r = inlier ? (1.0 - rest * rest * rest) / 3.0 : 1.0 / 3.0;
      d = rest * rest;
      break;
    }
    default: {  // kSigmaConsensus: optim.SigmaConsensusLoss, c = sqrt(-2 ln 0.01) / sqrt 2
      const double c = std::sqrt(-2.0 * std::log(0.01)) / std::sqrt(2.0);
      const double erf_c = std::erf(c);
      const double x = std::sqrt(std::min(std::max(z, 0.0), 1.0));
      const double e = std::erf(c * x);
      const double integral =
          x * x * e - e / (2.0 * c * c) + x * std::exp(-c * c * x * x) / (c * std::sqrt(M_PI));
      r = (x * x * erf_c - integral) / erf_c;
      d = (erf_c - e) / erf_c;
      break;
    }
  }
  *rho = a2 * r;
  *rho1 = d;
}

// Why the loop stopped: optim.Termination, in its order.
enum class Termination : int {
  kFunctionTolerance = 0,
  kGradientTolerance,
  kParameterTolerance,
  kZeroCost,
  kMaxIterations,
  kNoDecrease,
  kNonFinite,
};

inline bool converged(Termination t) { return static_cast<int>(t) <= 3; }

struct RefineOptions {
  LossKind loss = LossKind::kLinear;
  double loss_scale = 1.0;
  int max_iterations = 50;
  double noise = -1.0;  // the pixel noise for the covariance; <= 0: estimated
  double function_tolerance = 1e-10;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-12;
  double initial_damping = 1e-4;
};

struct RefineOutcome {
  double rotation[9];
  double translation[3];
  Termination termination = Termination::kMaxIterations;
  int num_iterations = 0;
  // kNonFinite: the iteration (0 at the start) and whether the Jacobian (not the residuals)
  // was the non-finite output; kNoDecrease: whether the linear solver failed.
  int failed_at = 0;
  bool jacobian_failed = false;
  bool solver_failed = false;
  double covariance[36];  // NaN unless the covariance is determined (rank 6)
};

// p = R x + t (R row-major).
inline void transform(const double* R, const double* t, const double* x, double* p) {
  for (int r = 0; r < 3; ++r) {
    p[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2] + t[r];
  }
}

namespace detail {

// The current point of the loop: cost, |r~|, the Gauss-Newton Hessian and gradient.
struct PoseState {
  double rotation[9];
  double translation[3];
  Eigen::Matrix<double, 6, 6> hessian;
  Eigen::Matrix<double, 6, 1> gradient;
  double cost = 0.0;
  double residual_norm = 0.0;
};

// Evaluate the whitened problem at (R, t) into state; 0 when finite, 1 for non-finite
// residuals, 2 for a non-finite Jacobian.
template <typename Lens>
int evaluate_pose(const Lens& lens, const double* points, const double* pixels, std::int64_t m,
                  const RefineOptions& options, PoseState* state) {
  const double* R = state->rotation;
  const double* t = state->translation;
  const double a2 = options.loss_scale * options.loss_scale;
  double h[21] = {0.0}, g[6] = {0.0};  // the upper triangle of J~^T J~, row by row; J~^T r~
  double cost = 0.0, squares = 0.0, residual_sum = 0.0;
  for (std::int64_t i = 0; i < m; ++i) {
    double p[3], pixel[2], d[6];
    transform(R, t, points + 3 * i, p);
    lens.project(p, pixel, d);
    double res[2] = {pixel[0] - pixels[2 * i], pixel[1] - pixels[2 * i + 1]};
    residual_sum += res[0] + res[1];
    const double s = res[0] * res[0] + res[1] * res[1];
    double w = 1.0;
    if (options.loss == LossKind::kLinear) {
      cost += s;
    } else {
      double rho, rho1;
      evaluate_loss(options.loss, a2, s, &rho, &rho1);
      cost += rho;
      w = std::sqrt(std::max(rho1, 0.0));
      res[0] *= w;
      res[1] *= w;
    }
    squares += res[0] * res[0] + res[1] * res[1];
    for (int a = 0; a < 2; ++a) {
      // Row a of d pixel / d (v, w): g, then p x g (the left update's d p = v + w x p).
      const double g0 = d[3 * a], g1 = d[3 * a + 1], g2 = d[3 * a + 2];
      const double j[6] = {w * g0, w * g1, w * g2, w * (p[1] * g2 - p[2] * g1),
                           w * (p[2] * g0 - p[0] * g2), w * (p[0] * g1 - p[1] * g0)};
      int k = 0;
      for (int r = 0; r < 6; ++r) {
        g[r] += j[r] * res[a];
        for (int c = r; c < 6; ++c) h[k++] += j[r] * j[c];
      }
    }
  }
  // A non-finite Jacobian entry makes the Hessian non-finite (times a zero weight too).
  if (!std::isfinite(residual_sum)) return 1;
  int k = 0;
  for (int r = 0; r < 6; ++r) {
    state->gradient[r] = g[r];
    for (int c = r; c < 6; ++c) {
      state->hessian(r, c) = state->hessian(c, r) = h[k++];
    }
  }
  if (!state->hessian.allFinite() || !state->gradient.allFinite()) return 2;
  state->cost = 0.5 * cost;
  state->residual_norm = std::sqrt(squares);
  return 0;
}

void pose_covariance(const PoseState& state, std::int64_t m, const RefineOptions& options,
                     double* covariance);

}  // namespace detail

// Refine (R, t) on m points (m, 3) and their pixels (m, 2); lens.project(point, pixel, d)
// gives a pixel and its 2x3 Jacobian (camera/lens.h).
template <typename Lens>
RefineOutcome refine_pose(const Lens& lens, const double* points, const double* pixels,
                          std::int64_t m, const double* rotation, const double* translation,
                          const RefineOptions& options) {
  using Vector6 = Eigen::Matrix<double, 6, 1>;
  RefineOutcome out;
  for (double& c : out.covariance) c = std::nan("");
  detail::PoseState state;
  std::copy(rotation, rotation + 9, state.rotation);
  std::copy(translation, translation + 3, state.translation);
  const auto finish = [&](Termination termination) {
    std::copy(state.rotation, state.rotation + 9, out.rotation);
    std::copy(state.translation, state.translation + 3, out.translation);
    out.termination = termination;
    if (termination != Termination::kNonFinite || out.failed_at > 0) {
      detail::pose_covariance(state, m, options, out.covariance);
    }
    return out;
  };
  const int first = detail::evaluate_pose(lens, points, pixels, m, options, &state);
  if (first != 0) {
    out.jacobian_failed = first == 2;
    return finish(Termination::kNonFinite);
  }
  if (state.cost == 0.0) return finish(Termination::kZeroCost);
  double damping = options.initial_damping, factor = 2.0;
  for (int iteration = 1; iteration <= options.max_iterations; ++iteration) {
    Vector6 diagonal = state.hessian.diagonal();
    if (state.residual_norm > 0.0) {  // MINPACK's scaled gradient
      double measure = 0.0;
      for (int k = 0; k < 6; ++k) {
        if (diagonal[k] > 0) {
          measure = std::max(measure, std::abs(state.gradient[k]) / std::sqrt(diagonal[k]));
        }
      }
      if (measure / state.residual_norm <= options.gradient_tolerance) {
        return finish(Termination::kGradientTolerance);
      }
    } else {
      return finish(Termination::kGradientTolerance);
    }
    out.num_iterations = iteration;
    const Vector6 clipped = diagonal.cwiseMax(1e-6).cwiseMin(1e32);
    Eigen::Matrix<double, 6, 6> damped = state.hessian;
    damped.diagonal() += damping * clipped;
    Eigen::LLT<Eigen::Matrix<double, 6, 6>> cholesky(damped);
    Vector6 step;
    bool solved = cholesky.info() == Eigen::Success;
    if (solved) {
      step = cholesky.solve(-state.gradient);
      solved = step.allFinite();
    }
    if (!solved) {
      damping *= factor;
      factor *= 2.0;
      if (damping > 1e32) {
        out.solver_failed = true;
        return finish(Termination::kNoDecrease);
      }
      continue;
    }
    const Vector6 root = clipped.cwiseSqrt();
    const double norm_t = std::sqrt(state.translation[0] * state.translation[0] +
                                    state.translation[1] * state.translation[1] +
                                    state.translation[2] * state.translation[2]);
    Vector6 scale;
    scale << norm_t, norm_t, norm_t, 1.0, 1.0, 1.0;
    const double scaled_step = root.cwiseProduct(step).norm();
    const double scaled_x = root.cwiseProduct(scale).norm();
    const double tolerance = options.parameter_tolerance;
    if (scaled_step <= tolerance * (scaled_x + tolerance)) {
      return finish(Termination::kParameterTolerance);
    }
    const double curvature = step.dot(state.hessian * step);
    const double predicted = -(state.gradient.dot(step) + 0.5 * curvature);
    detail::PoseState candidate;
    double step_r[9], step_t[3];
    se3_exp(step.data(), step_r, step_t);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        candidate.rotation[3 * r + c] = step_r[3 * r] * state.rotation[c] +
                                        step_r[3 * r + 1] * state.rotation[3 + c] +
                                        step_r[3 * r + 2] * state.rotation[6 + c];
      }
      candidate.translation[r] = step_r[3 * r] * state.translation[0] +
                                 step_r[3 * r + 1] * state.translation[1] +
                                 step_r[3 * r + 2] * state.translation[2] + step_t[r];
    }
    const int failure = detail::evaluate_pose(lens, points, pixels, m, options, &candidate);
    if (failure != 0) {
      out.failed_at = iteration;
      out.jacobian_failed = failure == 2;
      return finish(Termination::kNonFinite);
    }
    const double old_cost = state.cost;
    const double actual = old_cost - candidate.cost;
    const double ratio = predicted > 0 ? actual / predicted
                                       : (actual > 0 ? INFINITY : -INFINITY);
    const bool accepted = actual > 0 && (predicted <= 0 || ratio > 1e-3);
    if (accepted) {
      state = candidate;
      const double gain = 2.0 * std::min(ratio, 1.0) - 1.0;
      damping = std::max(1e-16, damping * std::max(1.0 / 3.0, 1.0 - gain * gain * gain));
      factor = 2.0;
      if (state.cost == 0.0) return finish(Termination::kZeroCost);
      if (actual <= options.function_tolerance * old_cost) {
        return finish(Termination::kFunctionTolerance);
      }
    } else {
      damping *= factor;
      factor *= 2.0;
      if (damping > 1e32) return finish(Termination::kNoDecrease);
    }
  }
  return finish(Termination::kMaxIterations);
}

// refine_camera_pose on n points: used (n,) is the mask given, from which the points behind
// the camera (invalid under lens) at the start are dropped; with at least 3 left, the pose
// is refined on them, residuals (n, 2) are project - pixels at the end (0 where not used)
// and *all_in_front whether every used point projects validly there. Returns the number of
// used points (the refinement did not run below 3).
template <typename Lens>
std::int64_t refine_on_mask(const Lens& lens, const double* points, const double* pixels,
                            std::int64_t n, bool* used, const double* rotation,
                            const double* translation, const RefineOptions& options,
                            RefineOutcome* out, double* residuals, bool* all_in_front) {
  std::vector<double> sub_points, sub_pixels;
  std::vector<std::int64_t> index;
  for (std::int64_t i = 0; i < n; ++i) {
    if (!used[i]) continue;
    double p[3], pixel[2];
    transform(rotation, translation, points + 3 * i, p);
    if (!lens.project(p, pixel, nullptr)) {
      used[i] = false;
      continue;
    }
    index.push_back(i);
    sub_points.insert(sub_points.end(), points + 3 * i, points + 3 * i + 3);
    sub_pixels.insert(sub_pixels.end(), pixels + 2 * i, pixels + 2 * i + 2);
  }
  const auto m = static_cast<std::int64_t>(index.size());
  std::fill(residuals, residuals + 2 * n, 0.0);
  *all_in_front = true;
  if (m < 3) return m;
  *out = refine_pose(lens, sub_points.data(), sub_pixels.data(), m, rotation, translation,
                     options);
  for (std::int64_t k = 0; k < m; ++k) {
    double p[3], pixel[2];
    transform(out->rotation, out->translation, sub_points.data() + 3 * k, p);
    if (!lens.project(p, pixel, nullptr)) *all_in_front = false;
    residuals[2 * index[k]] = pixel[0] - sub_pixels[2 * k];
    residuals[2 * index[k] + 1] = pixel[1] - sub_pixels[2 * k + 1];
  }
  return m;
}

}  // namespace camgeo

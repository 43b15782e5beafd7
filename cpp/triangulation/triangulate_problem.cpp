#include "triangulation/triangulate_problem.h"

#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <vector>

#include "triangulation/accept_steps.h"
#include "triangulation/damped_steps.h"
#include "triangulation/group_by_index.h"
#include "triangulation/normal_equations.h"
#include "triangulation/observation_checks.h"
#include "triangulation/reduce_per_point.h"
#include "triangulation/to_cameras.h"
#include "triangulation/triangulate.h"

namespace camgeo {

namespace {

// refine.py's constants.
constexpr double kLambdaStart = 1e-3;
constexpr double kLambdaMax = 1e10;
constexpr double kStepTol = 1e-9;
constexpr double kCostTol = 1e-12;

using Flags = std::unique_ptr<bool[]>;

Flags flags(std::int64_t n, bool value = false) {
  Flags f(new bool[n > 0 ? n : 1]);
  for (std::int64_t i = 0; i < n; ++i) f[i] = value;
  return f;
}

// The cameras, the observations and their rays: what every pass reads.
struct Problem {
  const std::vector<Lens>& lenses;
  const double* rotations;
  const double* translations;
  const std::int64_t* point_idx;
  const std::int64_t* image_idx;
  const double* pixels;
  const bool* usable;
  std::int64_t num_obs;
  std::int64_t num_points;
};

// refine.py's evaluate_points: the usable observations of the selected points projected.
struct Evaluation {
  explicit Evaluation(std::int64_t m, bool jacobians)
      : evaluated(flags(m)),
        projected(flags(m)),
        residuals(2 * m),
        points_cam(3 * m),
        d_cam(jacobians ? 6 * m : 0) {}
  Flags evaluated, projected;
  std::vector<double> residuals, points_cam, d_cam;
};

void evaluate(const Problem& pb, const double* points, const bool* selected, Evaluation& e) {
  std::vector<std::int64_t> obs;
  obs.reserve(pb.num_obs);
  for (std::int64_t k = 0; k < pb.num_obs; ++k) {
    e.evaluated[k] = pb.usable[k] && selected[pb.point_idx[k]];
    if (e.evaluated[k]) obs.push_back(k);
  }
  const auto count = static_cast<std::int64_t>(obs.size());
  std::vector<double> cam(3 * count);
  to_cameras(points, pb.point_idx, pb.image_idx, obs.data(), count, pb.rotations,
             pb.translations, cam.data());
  const bool jacobians = !e.d_cam.empty();
  for (std::int64_t q = 0; q < count; ++q) {
    const std::int64_t k = obs[q];
    const double* x = cam.data() + 3 * q;
    double pixel[2];
    e.projected[k] = pb.lenses[pb.image_idx[k]].project(
        x, pixel, jacobians ? e.d_cam.data() + 6 * k : nullptr);
    e.residuals[2 * k] = pixel[0] - pb.pixels[2 * k];
    e.residuals[2 * k + 1] = pixel[1] - pb.pixels[2 * k + 1];
    for (int a = 0; a < 3; ++a) e.points_cam[3 * k + a] = x[a];
  }
}

struct Normal {
  explicit Normal(std::int64_t p) : hessian(9 * p), gradient(3 * p), cost(p) {}
  std::vector<double> hessian, gradient, cost;
};

void normal(const Problem& pb, const Evaluation& e, Normal& n) {
  normal_equations(pb.point_idx, e.evaluated.get(), pb.image_idx, e.residuals.data(),
                   e.projected.get(), e.d_cam.data(), pb.rotations, pb.num_obs, pb.num_points,
                   n.hessian.data(), n.gradient.data(), n.cost.data());
}

// refine.py's refine_points on `points` in place; returns the iterations.
std::int64_t refine_points(const Problem& pb, double* points, const bool* located,
                           std::int64_t max_iterations) {
  const std::int64_t p = pb.num_points;
  Flags active = flags(p);
  for (std::int64_t i = 0; i < p; ++i) active[i] = located[i];
  Evaluation e(pb.num_obs, true);
  evaluate(pb, points, active.get(), e);
  Normal current(p), trial_normal(p);
  normal(pb, e, current);
  for (std::int64_t i = 0; i < p; ++i) active[i] = active[i] && std::isfinite(current.cost[i]);
  std::vector<double> damping(p, kLambdaStart), trial(3 * p), steps, predicted;
  std::vector<std::int64_t> idx;
  std::int64_t iterations = 0;
  while (iterations < max_iterations) {
    idx.clear();
    for (std::int64_t i = 0; i < p; ++i) {
      if (active[i]) idx.push_back(i);
    }
    if (idx.empty()) break;
    ++iterations;
    const auto k = static_cast<std::int64_t>(idx.size());
    steps.resize(3 * k);
    predicted.resize(k);
    damped_steps(current.hessian.data(), current.gradient.data(), damping.data(), idx.data(), k,
                 steps.data(), predicted.data());
    std::copy(points, points + 3 * p, trial.begin());
    for (std::int64_t q = 0; q < k; ++q) {
      for (int a = 0; a < 3; ++a) trial[3 * idx[q] + a] += steps[3 * q + a];
    }
    evaluate(pb, trial.data(), active.get(), e);
    normal(pb, e, trial_normal);
    accept_steps(idx.data(), k, steps.data(), predicted.data(), points, current.hessian.data(),
                 current.gradient.data(), current.cost.data(), trial_normal.hessian.data(),
                 trial_normal.gradient.data(), trial_normal.cost.data(), damping.data(),
                 active.get(), kStepTol, kCostTol, kLambdaMax);
  }
  return iterations;
}

// sigma^2 H^-1 of a symmetric 3 x 3 H by cofactors, or NaN where |det H| <= 1e-300.
void covariance_of(const double* h, double sigma2, double* out) {
  const double c00 = h[4] * h[8] - h[5] * h[7], c01 = h[5] * h[6] - h[3] * h[8];
  const double c02 = h[3] * h[7] - h[4] * h[6];
  const double det = h[0] * c00 + h[1] * c01 + h[2] * c02;
  if (!(std::abs(det) > 1e-300)) {
    for (int i = 0; i < 9; ++i) out[i] = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  const double adj[9] = {c00,
                         h[2] * h[7] - h[1] * h[8],
                         h[1] * h[5] - h[2] * h[4],
                         c01,
                         h[0] * h[8] - h[2] * h[6],
                         h[2] * h[3] - h[0] * h[5],
                         c02,
                         h[1] * h[6] - h[0] * h[7],
                         h[0] * h[4] - h[1] * h[3]};
  for (int i = 0; i < 9; ++i) out[i] = sigma2 * adj[i] / det;
}

}  // namespace

std::int64_t triangulate_problem(const std::vector<Lens>& lenses, const double* rotations,
                                 const double* translations, const double* focal,
                                 const std::int64_t* point_idx, const std::int64_t* image_idx,
                                 const double* pixels, const double* rays, const bool* usable,
                                 std::int64_t num_obs, std::int64_t num_points,
                                 const TriangulationOptions& options,
                                 const TriangulationOutputs& out) {
  const auto num_cameras = static_cast<std::int64_t>(lenses.size());
  const Problem pb{lenses,    rotations, translations, point_idx, image_idx,
                   pixels,    usable,    num_obs,      num_points};
  std::vector<double> centres(3 * num_cameras);
  for (std::int64_t c = 0; c < num_cameras; ++c) {
    const double* r = rotations + 9 * c;
    const double* t = translations + 3 * c;
    for (int i = 0; i < 3; ++i) {
      centres[3 * c + i] = -(r[i] * t[0] + r[3 + i] * t[1] + r[6 + i] * t[2]);
    }
  }
  std::vector<std::int64_t> order(num_obs), offsets(num_points + 1);
  group_by_index(point_idx, num_obs, num_points, order.data(), offsets.data());
  triangulate(rays, usable, image_idx, order.data(), offsets.data(), num_points, rotations,
              centres.data(), focal, options.method, out.points, out.status);
  for (std::int64_t i = 0; i < num_points; ++i) out.num_views[i] = 0;
  for (std::int64_t k = 0; k < num_obs; ++k) out.num_views[point_idx[k]] += usable[k];

  Flags located = flags(num_points);
  for (std::int64_t i = 0; i < num_points; ++i) located[i] = out.status[i] == kOk;
  std::int64_t iterations = 0;
  if (options.refine) {
    iterations = refine_points(pb, out.points, located.get(), options.max_iterations);
  }

  const bool covariance = out.covariance != nullptr;
  Evaluation e(num_obs, covariance);
  evaluate(pb, out.points, located.get(), e);
  std::vector<double> squared(num_obs);
  Flags front = flags(num_obs);
  observation_checks(e.evaluated.get(), e.residuals.data(), e.projected.get(), rays,
                     e.points_cam.data(), num_obs, squared.data(), front.get());
  reduce_per_point(order.data(), offsets.data(), num_points, e.evaluated.get(), image_idx,
                   squared.data(), front.get(), out.points, centres.data(), out.rms, out.worst,
                   out.in_front, out.angle_deg);
  for (std::int64_t i = 0; i < num_points; ++i) {
    std::int8_t& s = out.status[i];
    if (located[i] && !out.in_front[i]) s = kBehind;
    if (s == kOk && out.angle_deg[i] < options.min_angle_deg) s = kSmallAngle;
    if (options.max_error_px > 0.0 && s == kOk && out.worst[i] > options.max_error_px) {
      s = kLargeError;
    }
  }
  if (covariance) {
    Normal n(num_points);
    normal(pb, e, n);
    const double sigma2 = options.sigma_px * options.sigma_px;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (std::int64_t i = 0; i < num_points; ++i) {
      double* c = out.covariance + 9 * i;
      if (out.status[i] == kOk) {
        covariance_of(n.hessian.data() + 9 * i, sigma2, c);
      } else {
        for (int j = 0; j < 9; ++j) c[j] = nan;
      }
    }
  }
  return iterations;
}

}  // namespace camgeo

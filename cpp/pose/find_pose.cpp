#include "pose/find_pose.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>

#include "robust/lo_msac.h"

namespace camgeo {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// estimate.py's _MIN_DISTINCT and _DISTINCT_RTOL.
constexpr std::int64_t kMinDistinct = 4;
constexpr double kDistinctRtol = 1e-7;

PoseModel model_of(const PnPCandidate& candidate) {
  PoseModel model;
  std::copy(candidate.rotation, candidate.rotation + 9, model.rotation);
  std::copy(candidate.translation, candidate.translation + 3, model.translation);
  return model;
}

// Reprojection error (px) of every point under `pose`; inf where the lens rejects it.
void pixel_errors(const Lens& lens, const PoseModel& pose, const double* points,
                  const double* pixels, std::int64_t n, double* errors) {
  for (std::int64_t i = 0; i < n; ++i) {
    double p[3], pixel[2];
    transform(pose.rotation, pose.translation, points + 3 * i, p);
    if (!lens.project(p, pixel, nullptr)) {
      errors[i] = kInf;
      continue;
    }
    const double dx = pixel[0] - pixels[2 * i], dy = pixel[1] - pixels[2 * i + 1];
    errors[i] = std::sqrt(dx * dx + dy * dy);
  }
}

double rms_over(const std::vector<double>& errors, const std::vector<bool>& mask) {
  double sum = 0.0;
  std::int64_t count = 0;
  for (std::size_t i = 0; i < errors.size(); ++i) {
    if (!mask[i]) continue;
    sum += errors[i] * errors[i];
    ++count;
  }
  return count ? std::sqrt(sum / static_cast<double>(count)) : std::nan("");
}

// An id per world point, equal for repeats (estimate.py's _distinct_groups), and the count.
std::int64_t distinct_groups(const double* points, std::int64_t n, std::vector<std::int64_t>* ids) {
  double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf}, largest = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const double v = points[3 * i + c];
      lo[c] = std::min(lo[c], v);
      hi[c] = std::max(hi[c], v);
      largest = std::max(largest, std::abs(v));
    }
  }
  double scale = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], largest, 1e-300});
  const double step = kDistinctRtol * scale;
  std::vector<std::array<double, 3>> keys(n);
  for (std::int64_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) keys[i][c] = std::nearbyint(points[3 * i + c] / step);
  }
  std::vector<std::int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::int64_t a, std::int64_t b) { return keys[a] < keys[b]; });
  ids->assign(n, 0);
  std::int64_t id = -1;
  for (std::int64_t k = 0; k < n; ++k) {
    if (k == 0 || keys[order[k]] != keys[order[k - 1]]) ++id;
    (*ids)[order[k]] = id;
  }
  return id + 1;
}

std::int64_t distinct_among(const std::vector<std::int64_t>& ids, const std::vector<bool>& mask,
                            std::int64_t num_ids) {
  std::vector<bool> seen(num_ids, false);
  std::int64_t count = 0;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (mask[i] && !seen[ids[i]]) {
      seen[ids[i]] = true;
      ++count;
    }
  }
  return count;
}

PnPSolution solve_direct_pnp(PoseMethod method, const double* rays, const double* points,
                             std::int64_t n, double square_length) {
  switch (method) {
    case PoseMethod::kIppeSquare:
      return ippe_square(rays, square_length);
    case PoseMethod::kIppe:
      return ippe(rays, points, n);
    case PoseMethod::kDlt:
      return dlt(rays, points, n);
    default:
      return epnp(rays, points, n);
  }
}

// A direct solver; status: its PnPStatus, or for SQPnP its SqpnpStatus.
PnPSolution solve_direct(PoseMethod method, const double* rays, const double* points,
                         std::int64_t n, double square_length, int* status) {
  if (method == PoseMethod::kSqpnp) {
    PnPSolution solution;
    PnPCandidate& candidate = solution.candidates[0];
    *status = 0;
    if (sqpnp(rays, points, n, candidate.rotation, candidate.translation,
              &candidate.rms_error_rad, status)) {
      solution.num_candidates = 1;
    } else {
      solution.status = PnPStatus::kRankDeficient;  // any failure: *status says which
    }
    return solution;
  }
  PnPSolution solution = solve_direct_pnp(method, rays, points, n, square_length);
  *status = static_cast<int>(solution.status);
  return solution;
}

}  // namespace

double rotation_angle_between(const double* R1, const double* R2) {
  double M[9];  // R1^T R2
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      M[3 * r + c] = R1[r] * R2[c] + R1[3 + r] * R2[3 + c] + R1[6 + r] * R2[6 + c];
    }
  }
  const double x = M[7] - M[5], y = M[2] - M[6], z = M[3] - M[1];
  return std::atan2(0.5 * std::sqrt(x * x + y * y + z * z), 0.5 * (M[0] + M[4] + M[8] - 1.0));
}

FindPoseReport find_pose(const Lens& lens, const double* points, const double* pixels,
                         const double* rays, const bool* valid, std::int64_t n,
                         const FindPoseOptions& options) {
  FindPoseReport report;
  report.inlier_mask.assign(n, false);
  const PoseMethod method = options.method;
  const bool robust = method == PoseMethod::kAuto || method == PoseMethod::kP3PRansac;
  const std::int64_t invalid = std::count(valid, valid + n, false);
  if (invalid && !robust) {
    report.failure = PoseFailure::kInvalidPixels;
    report.count = invalid;
    return report;
  }
  const PointShape shape = shape_of(points, n, plane_frame(points, n));
  if (shape == PointShape::kCoincident || shape == PointShape::kCollinear) {
    report.failure =
        shape == PointShape::kCoincident ? PoseFailure::kCoincident : PoseFailure::kCollinear;
    return report;
  }
  std::vector<std::int64_t> ids;
  const std::int64_t num_distinct = distinct_groups(points, n, &ids);
  if (num_distinct < kMinDistinct) {
    report.failure = PoseFailure::kFewDistinct;
    report.count = num_distinct;
    return report;
  }
  report.planar = shape == PointShape::kPlanar;

  // The method: a direct solver, or P3P RANSAC.
  std::vector<bool> inliers(n, true);
  std::vector<double> errors(n);
  PnPSolution start;
  bool have_start = false;
  if (!robust) {
    int status = 0;
    start = solve_direct(method, rays, points, n, options.square_length, &status);
    report.used = method;
    if (status != 0) {
      report.failure = PoseFailure::kSolver;
      report.solver_status = status;
      report.count = start.count;
      return report;
    }
    have_start = true;
  } else if (method == PoseMethod::kAuto && invalid == 0) {
    const PoseMethod direct = report.planar ? PoseMethod::kIppe : PoseMethod::kSqpnp;
    int status = 0;
    PnPSolution fit = solve_direct(direct, rays, points, n, 0.0, &status);
    if (status == 0) {
      pixel_errors(lens, model_of(fit.candidates[0]), points, pixels, n, errors.data());
      if (std::all_of(errors.begin(), errors.end(),
                      [&](double e) { return e < options.threshold; })) {
        start = fit;
        report.used = direct;
        have_start = true;
      }
    }
  }
  if (!have_start) {
    report.used = PoseMethod::kP3PRansac;
    report.ran_ransac = true;
    std::vector<double> rows(9 * static_cast<std::size_t>(n));
    pose_residual_rows(lens, rays, valid, n, rows.data());
    const AbsolutePoseProblem problem(rays, points, rows.data(), n);
    RansacOptions ransac_options;
    ransac_options.threshold = options.threshold;
    ransac_options.confidence = options.confidence;
    ransac_options.max_iterations = options.max_iterations;
    ransac_options.seed = options.seed;
    report.ransac = LoMsac<AbsolutePoseProblem>(problem, ransac_options).run();
    const double p0 = pixel_chance_probability(pixels, n, options.threshold);
    if (!search_success(report.ransac, n, 3, p0, options.confidence, 4)) {
      report.failure = PoseFailure::kRansac;
      return report;
    }
    inliers = report.ransac.mask;
    start.num_candidates = 1;
    std::copy(report.ransac.model.rotation, report.ransac.model.rotation + 9,
              start.candidates[0].rotation);
    std::copy(report.ransac.model.translation, report.ransac.model.translation + 3,
              start.candidates[0].translation);
  }

  // The seeds: the start, and for a planar target the IPPE flip candidate.
  PoseModel seeds[2] = {model_of(start.candidates[0]), PoseModel{}};
  int num_seeds = 1;
  const std::int64_t num_start_inliers = std::count(inliers.begin(), inliers.end(), true);
  const bool from_ippe = report.used == PoseMethod::kIppe || report.used == PoseMethod::kIppeSquare;
  if (report.planar && num_start_inliers >= 4) {
    PnPSolution planar = start;
    if (!from_ippe) {
      std::vector<double> sub_rays, sub_points;
      for (std::int64_t i = 0; i < n; ++i) {
        if (!inliers[i]) continue;
        sub_rays.insert(sub_rays.end(), rays + 3 * i, rays + 3 * i + 3);
        sub_points.insert(sub_points.end(), points + 3 * i, points + 3 * i + 3);
      }
      planar = ippe(sub_rays.data(), sub_points.data(), num_start_inliers);
    }
    if (planar.status == PnPStatus::kOk && planar.num_candidates == 2) {
      const PoseModel best = model_of(planar.candidates[0]);
      const PoseModel other = model_of(planar.candidates[1]);
      const bool closer_to_best =
          rotation_angle_between(seeds[0].rotation, best.rotation) <=
          rotation_angle_between(seeds[0].rotation, other.rotation);
      seeds[1] = report.used != PoseMethod::kP3PRansac || closer_to_best ? other : best;
      num_seeds = 2;
    }
  }

  // Each seed refined on the inliers, and its RMS error over them.
  RefineOptions refine_options;
  refine_options.loss = options.loss;
  refine_options.loss_scale = options.threshold / 2.0;
  if (options.loss == LossKind::kSigmaConsensus) {  // its scale is the threshold itself
    refine_options.loss_scale = options.threshold;
  }
  std::vector<double> residuals(2 * static_cast<std::size_t>(n));
  for (int k = 0; k < num_seeds; ++k) {
    PoseModel pose = seeds[k];
    double* covariance = report.covariances[k];
    std::fill(covariance, covariance + 36, std::nan(""));
    if (options.refine) {
      std::unique_ptr<bool[]> used(new bool[n]);
      for (std::int64_t i = 0; i < n; ++i) used[i] = inliers[i];
      RefineOutcome out;
      bool front = true;
      const std::int64_t m = refine_on_mask(lens, points, pixels, n, used.get(), pose.rotation,
                                            pose.translation, refine_options, &out,
                                            residuals.data(), &front);
      if (m >= 3) {
        std::copy(out.rotation, out.rotation + 9, pose.rotation);
        std::copy(out.translation, out.translation + 3, pose.translation);
        std::copy(out.covariance, out.covariance + 36, covariance);
      }
    }
    if (k == 1 && rotation_angle_between(pose.rotation, report.poses[0].rotation) < 1e-6) {
      // The flip is no separate minimum: report the IPPE candidate itself.
      pose = seeds[k];
      std::fill(covariance, covariance + 36, std::nan(""));
    }
    report.poses[k] = pose;
    pixel_errors(lens, pose, points, pixels, n, errors.data());
    report.errors[k] = rms_over(errors, inliers);
  }
  report.num_poses = num_seeds;
  if (num_seeds == 2 && report.errors[1] < report.errors[0]) {
    std::swap(report.poses[0], report.poses[1]);
    std::swap(report.errors[0], report.errors[1]);
    std::swap_ranges(report.covariances[0], report.covariances[0] + 36, report.covariances[1]);
  }

  // The report of the best pose.
  pixel_errors(lens, report.poses[0], points, pixels, n, errors.data());
  if (std::none_of(errors.begin(), errors.end(), [](double e) { return std::isfinite(e); })) {
    report.failure = PoseFailure::kAllBehind;
    return report;
  }
  for (std::int64_t i = 0; i < n; ++i) report.inlier_mask[i] = errors[i] < options.threshold;
  report.num_inliers = std::count(report.inlier_mask.begin(), report.inlier_mask.end(), true);
  report.rms_error = rms_over(errors, report.inlier_mask);
  if (!report.ran_ransac) {  // a direct fit is one test, the pose fixed by 3 points
    report.log10_nfa = report.num_inliers >= 3
                           ? log10_nfa(report.num_inliers, n, 3,
                                       pixel_chance_probability(pixels, n, options.threshold), 1)
                           : kInf;
  }
  const std::int64_t distinct = distinct_among(ids, report.inlier_mask, num_distinct);
  if (distinct < kMinDistinct) {
    report.failure = PoseFailure::kFewDistinctInliers;
    report.count = distinct;
  }
  return report;
}

}  // namespace camgeo

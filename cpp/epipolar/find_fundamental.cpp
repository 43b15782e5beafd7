#include "epipolar/find_fundamental.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <utility>

#include "epipolar/find_homography.h"
#include "epipolar/fundamental_7pt.h"
#include "epipolar/refit.h"
#include "robust/random.h"

namespace camgeo::epipolar {

namespace {

// estimate.py's _FINAL_STARTS, _FINAL_DESCENTS, _DESCENT_ROUNDS and _FINAL_SUPPORT, and
// fundamental_8pt's DEGENERATE_RTOL.
constexpr int kFinalStarts = 10;
constexpr int kFinalDescents = 3;
constexpr int kDescentRounds = 2;
constexpr double kFinalSupport = 3.0;
constexpr double kDegenerateRtol = 1e-6;
constexpr int kM = FundamentalProblem::kSampleSize;
// The stream of the final fit's samples, apart from the search's, and of the planar test's.
constexpr std::uint64_t kFinalStream = 0x6a09e667f3bcc909ULL;
constexpr std::uint64_t kPlanarStream = 0xbb67ae8584caa73bULL;
// The fewest inliers of a success (a sample and one more).
constexpr std::int64_t kMinInliers = kM + 1;

double cost_on(const FundamentalProblem& problem, const FundamentalModel& model,
               const std::vector<std::int64_t>& pairs, double t2) {
  double cost = 0.0;
  for (std::int64_t i : pairs) cost += std::fmin(problem.squared_error(model, i), t2);
  return cost;
}

// _best_start: RANSAC's model or a refitted minimal sample of its inliers, whichever has the
// least MSAC cost on the pairs within kFinalSupport thresholds of RANSAC's model; *mask
// becomes the winner's inliers.
void best_start(const FundamentalProblem& problem, double t2, Random* random,
                FundamentalModel* model, std::vector<bool>* mask) {
  const std::int64_t n = problem.num_data();
  std::vector<std::int64_t> inliers, near;
  for (std::int64_t i = 0; i < n; ++i) {
    if ((*mask)[i]) inliers.push_back(i);
    if (problem.squared_error(*model, i) < kFinalSupport * kFinalSupport * t2) near.push_back(i);
  }
  const auto size = static_cast<std::int64_t>(inliers.size());
  if (size <= kM) return;
  std::vector<FundamentalModel> candidates;
  std::int64_t sample[kM];
  FundamentalModel models[FundamentalProblem::kMaxModels];
  for (int s = 0; s < kFinalStarts; ++s) {
    // A uniform subset of kM inliers: a partial Fisher-Yates shuffle.
    for (int k = 0; k < kM; ++k) {
      std::swap(inliers[k], inliers[k + random->below(size - k)]);
      sample[k] = inliers[k];
    }
    const int count = problem.solve(sample, models);
    candidates.insert(candidates.end(), models, models + count);
  }
  std::vector<double> costs(candidates.size());
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    costs[c] = cost_on(problem, candidates[c], near, t2);
  }
  std::vector<std::size_t> order(candidates.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return costs[a] < costs[b]; });
  FundamentalModel best = *model;
  double best_cost = cost_on(problem, *model, near, t2);
  bool changed = false;
  std::vector<std::int64_t> support;
  const std::size_t descents = std::min<std::size_t>(kFinalDescents, order.size());
  for (std::size_t d = 0; d < descents; ++d) {
    FundamentalModel candidate = candidates[order[d]];
    bool fitted = true;
    for (int round = 0; round < kDescentRounds && fitted; ++round) {
      support.clear();
      for (std::int64_t i : near) {
        if (problem.squared_error(candidate, i) < t2) support.push_back(i);
      }
      fitted = static_cast<std::int64_t>(support.size()) > kM &&
               problem.refine(candidate, support.data(),
                              static_cast<std::int64_t>(support.size()), &candidate);
    }
    if (!fitted) continue;
    const double cost = cost_on(problem, candidate, near, t2);
    if (cost < best_cost) {
      best = candidate;
      best_cost = cost;
      changed = true;
    }
  }
  if (!changed) return;
  *model = best;
  for (std::int64_t i = 0; i < n; ++i) (*mask)[i] = problem.squared_error(best, i) < t2;
}

}  // namespace

FundamentalProblem::FundamentalProblem(const double* pixels1, const double* pixels2,
                                       std::int64_t n)
    : pixels1_(pixels1), pixels2_(pixels2), n_(n), normalized1_(2 * n), normalized2_(2 * n) {
  hartley_normalize(pixels1, n, normalized1_.data(), t1_);
  hartley_normalize(pixels2, n, normalized2_.data(), t2_);
}

int FundamentalProblem::solve(const std::int64_t* sample, FundamentalModel* models) const {
  double out[27];
  std::int64_t count = 0;
  fundamental_7pt_batch(normalized1_.data(), normalized2_.data(), sample, 1, t1_, t2_, out,
                        &count);
  for (std::int64_t k = 0; k < count; ++k) std::copy(out + 9 * k, out + 9 * k + 9, models[k].f);
  return static_cast<int>(count);
}

bool FundamentalProblem::refine(const FundamentalModel&, const std::int64_t* inliers,
                                std::int64_t count, FundamentalModel* out) const {
  return fundamental_refit(pixels1_, pixels2_, inliers, count, kDegenerateRtol, out->f);
}

FindFundamentalReport find_fundamental(const double* pixels1, const double* pixels2,
                                       std::int64_t n, const FindFundamentalOptions& options) {
  const FundamentalProblem problem(pixels1, pixels2, n);
  RansacOptions search;
  search.threshold = options.threshold;
  search.confidence = options.confidence;
  search.max_iterations = options.max_iterations;
  search.seed = options.seed;
  search.lo_threshold_factor = options.lo_threshold_factor;
  search.lo_inner_samples = options.lo_inner_samples;
  search.chance_probability = options.chance_probability;
  search.min_samples = options.min_samples;
  FindFundamentalReport report;
  report.ransac = LoMsac<FundamentalProblem>(problem, search).run();
  report.mask.assign(n, false);
  report.errors.assign(n, std::numeric_limits<double>::infinity());
  const double p0 = std::min(std::max(options.chance_probability, 0.0), 1.0);
  if (!search_success(report.ransac, n, kM, p0, options.confidence, kMinInliers)) {
    report.failure = FundamentalFailure::kRansac;
    return report;
  }
  const double t2 = options.threshold * options.threshold;
  Random random(options.seed ^ kFinalStream);
  FundamentalModel fundamental = report.ransac.model;
  std::vector<bool> mask = report.ransac.mask;
  best_start(problem, t2, &random, &fundamental, &mask);
  // _fundamental_final: the 8-point fit of the inliers, where it lowers the MSAC cost.
  std::vector<std::int64_t> inliers;
  for (std::int64_t i = 0; i < n; ++i) {
    if (mask[i]) inliers.push_back(i);
  }
  if (inliers.size() >= 8) {
    FundamentalModel refit;
    report.valid = fundamental_refit(pixels1, pixels2, inliers.data(),
                                     static_cast<std::int64_t>(inliers.size()), kDegenerateRtol,
                                     refit.f);
    if (report.valid) {
      double old_cost = 0.0, new_cost = 0.0;
      for (std::int64_t i = 0; i < n; ++i) {
        old_cost += std::fmin(problem.squared_error(fundamental, i), t2);
        new_cost += std::fmin(problem.squared_error(refit, i), t2);
      }
      if (new_cost < old_cost) fundamental = refit;
    }
  }
  report.fundamental = fundamental;
  inliers.clear();
  for (std::int64_t i = 0; i < n; ++i) {
    report.errors[i] = problem.squared_error(fundamental, i);
    report.mask[i] = report.errors[i] < t2;
    if (report.mask[i]) inliers.push_back(i);
  }
  // Repeats of a pair add no evidence (estimate.py's _few_distinct_pairs).
  const DistinctCount distinct = count_distinct(
      pixels1, pixels2, n, inliers.data(), static_cast<std::int64_t>(inliers.size()),
      kDistinctRadius * options.threshold, kM, p0, report.ransac.num_models);
  report.distinct = distinct.distinct;
  report.total_distinct = distinct.total_distinct;
  report.distinct_log10_nfa = distinct.log10_nfa;
  if (distinct.verdict != DistinctVerdict::kEnough) {
    report.failure = distinct.verdict == DistinctVerdict::kFew
                         ? FundamentalFailure::kFewDistinct
                         : FundamentalFailure::kChanceDistinct;
    return report;
  }
  if (!report.valid) {
    report.failure = FundamentalFailure::kDegenerate;
    return report;
  }
  report.planar = fundamental_planar_test(pixels1, pixels2, n, report.errors.data(),
                                          options.threshold, options.chance_probability,
                                          report.ransac.num_models, options.seed ^ kPlanarStream);
  if (report.planar.planar) report.failure = FundamentalFailure::kPlanar;
  return report;
}

}  // namespace camgeo::epipolar

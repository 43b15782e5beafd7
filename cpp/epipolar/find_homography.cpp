#include "epipolar/find_homography.h"

#include <algorithm>
#include <numeric>
#include <vector>

#include "epipolar/homography_4pt.h"
#include "epipolar/refit.h"

namespace camgeo::epipolar {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// The fewest inliers of a success, ransac's default min_inliers (a sample and one more).
constexpr std::int64_t kMinInliers = HomographyProblem::kSampleSize + 1;

// The MSAC cost of `model` over all pairs, and its inliers into mask.
double msac_cost(const HomographyProblem& problem, const HomographyModel& model, double t2,
                 std::vector<bool>* mask) {
  double cost = 0.0;
  for (std::int64_t i = 0; i < problem.num_data(); ++i) {
    const double e = problem.squared_error(model, i);
    (*mask)[i] = e < t2;
    cost += std::fmin(e, t2);
  }
  return cost;
}

// The final fit of the search's model and mask (updated), and the indices of its inliers.
void final_fit(const HomographyProblem& problem, double threshold, HomographyModel* model,
               std::vector<bool>* mask, std::vector<std::int64_t>* inliers) {
  const double t2 = threshold * threshold;
  std::vector<bool> candidate_mask(mask->size());
  double cost = msac_cost(problem, *model, t2, &candidate_mask);
  auto collect = [&]() {
    inliers->clear();
    for (std::size_t i = 0; i < mask->size(); ++i) {
      if ((*mask)[i]) inliers->push_back(static_cast<std::int64_t>(i));
    }
  };
  collect();
  for (int round = 0; round < kFinalRounds; ++round) {
    const auto count = static_cast<std::int64_t>(inliers->size());
    HomographyModel refit;
    if (count <= HomographyProblem::kSampleSize ||
        !problem.refine(*model, inliers->data(), count, &refit)) {
      break;
    }
    const double refit_cost = msac_cost(problem, refit, t2, &candidate_mask);
    if (!(refit_cost < cost)) break;
    *model = refit;
    cost = refit_cost;
    const bool same = candidate_mask == *mask;
    mask->swap(candidate_mask);
    collect();
    if (same) break;
  }
}

}  // namespace

int HomographyProblem::solve(const std::int64_t* sample, HomographyModel* models) const {
  double src[8], dst[8];
  for (int k = 0; k < kSampleSize; ++k) {
    for (int c = 0; c < 2; ++c) {
      src[2 * k + c] = pixels1_[2 * sample[k] + c];
      dst[2 * k + c] = pixels2_[2 * sample[k] + c];
    }
  }
  bool valid = false;
  homography_4pt_batch(src, dst, 1, models[0].h, &valid);
  return valid ? 1 : 0;
}

bool HomographyProblem::refine(const HomographyModel& /*start*/, const std::int64_t* inliers,
                               std::int64_t count, HomographyModel* out) const {
  if (static_cast<std::int64_t>(last_inliers_.size()) == count &&
      std::equal(inliers, inliers + count, last_inliers_.begin())) {
    *out = last_refit_;
    return last_valid_;
  }
  last_valid_ = homography_refit(pixels1_, pixels2_, inliers, count, last_refit_.h);
  last_inliers_.assign(inliers, inliers + count);
  *out = last_refit_;
  return last_valid_;
}

std::int64_t distinct_pairs(const double* pixels1, const double* pixels2,
                            const std::int64_t* indices, std::int64_t m, double radius) {
  // The pairs sorted by x in image 1: the candidates of a repeat lie within radius of it.
  auto x_of = [&](std::int64_t k) { return pixels1[2 * indices[k]]; };
  std::vector<std::int64_t> order(m), position(m);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::int64_t a, std::int64_t b) { return x_of(a) < x_of(b); });
  for (std::int64_t r = 0; r < m; ++r) position[order[r]] = r;
  std::vector<char> kept(m, 1);
  auto near = [&](std::int64_t a, std::int64_t b) {
    const double* a1 = pixels1 + 2 * indices[a];
    const double* a2 = pixels2 + 2 * indices[a];
    const double* b1 = pixels1 + 2 * indices[b];
    const double* b2 = pixels2 + 2 * indices[b];
    return std::abs(a1[0] - b1[0]) <= radius && std::abs(a1[1] - b1[1]) <= radius &&
           std::abs(a2[0] - b2[0]) <= radius && std::abs(a2[1] - b2[1]) <= radius;
  };
  std::int64_t count = 0;
  for (std::int64_t k = 0; k < m; ++k) {
    if (!kept[k]) continue;
    ++count;
    const double x = x_of(k);
    for (std::int64_t r = position[k] + 1; r < m && x_of(order[r]) - x <= radius; ++r) {
      if (order[r] > k && near(k, order[r])) kept[order[r]] = 0;
    }
    for (std::int64_t r = position[k] - 1; r >= 0 && x - x_of(order[r]) <= radius; --r) {
      if (order[r] > k && near(k, order[r])) kept[order[r]] = 0;
    }
  }
  return count;
}

DistinctCount count_distinct(const double* pixels1, const double* pixels2, std::int64_t n,
                             const std::int64_t* inliers, std::int64_t count, double radius,
                             int m, double p0, std::int64_t num_models) {
  DistinctCount result;
  result.distinct = distinct_pairs(pixels1, pixels2, inliers, count, radius);
  if (result.distinct < m + 1) {
    result.verdict = DistinctVerdict::kFew;
    return result;
  }
  if (result.distinct == count) return result;
  std::vector<std::int64_t> all(n);
  std::iota(all.begin(), all.end(), std::int64_t{0});
  result.total_distinct = distinct_pairs(pixels1, pixels2, all.data(), n, radius);
  result.log10_nfa = log10_nfa(result.distinct, result.total_distinct, m, p0, num_models);
  if (result.log10_nfa > kEstimatorMaxLog10Nfa) result.verdict = DistinctVerdict::kChance;
  return result;
}

FindHomographyReport find_homography(const double* pixels1, const double* pixels2,
                                     std::int64_t n, const FindHomographyOptions& options) {
  FindHomographyReport report;
  report.inlier_mask.assign(n, false);
  report.p0 = pixel_chance_probability(pixels2, n, options.threshold);
  const HomographyProblem problem(pixels1, pixels2, n);
  RansacOptions ransac_options;
  ransac_options.threshold = options.threshold;
  ransac_options.confidence = options.confidence;
  ransac_options.max_iterations = options.max_iterations;
  ransac_options.seed = options.seed;
  report.ransac = LoMsac<HomographyProblem>(problem, ransac_options).run();
  const RansacReport<HomographyModel>& search = report.ransac;
  if (!search_success(search, n, HomographyProblem::kSampleSize, report.p0, options.confidence,
                      kMinInliers)) {
    report.failure = HomographyFailure::kRansac;
    return report;
  }

  HomographyModel model = search.model;
  std::vector<bool> mask = search.mask;
  std::vector<std::int64_t> inliers;
  final_fit(problem, options.threshold, &model, &mask, &inliers);

  // Repeats of a pair add no evidence: the inliers must be enough distinct pairs, and more
  // than chance gives once repeats count once.
  const auto count = static_cast<std::int64_t>(inliers.size());
  const DistinctCount distinct =
      count_distinct(pixels1, pixels2, n, inliers.data(), count,
                     kDistinctRadius * options.threshold, HomographyProblem::kSampleSize,
                     report.p0, search.num_models);
  report.distinct = distinct.distinct;
  report.total_distinct = distinct.total_distinct;
  report.distinct_log10_nfa = distinct.log10_nfa;
  if (distinct.verdict == DistinctVerdict::kFew) {
    report.failure = HomographyFailure::kFewDistinct;
    return report;
  }
  if (distinct.verdict == DistinctVerdict::kChance) {
    report.failure = HomographyFailure::kChanceDistinct;
    return report;
  }

  double sum = 0.0;
  for (std::int64_t i : inliers) sum += problem.squared_error(model, i);
  report.rms_error = std::sqrt(sum / static_cast<double>(count));
  report.homography = model;
  const double h22 = model.h[8];
  if (std::abs(h22) > 1e-12) {
    for (double& v : report.homography.h) v /= h22;
  }
  report.inlier_mask = std::move(mask);
  return report;
}

}  // namespace camgeo::epipolar

#include "epipolar/model_selection.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "epipolar/find_homography.h"
#include "robust/lo_msac.h"

namespace camgeo::epipolar {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// _model_selection's SUPPORT, _R, _LAMBDA3, LAMBDA1_ROTATION, OFF_MODEL, OFF_MODEL_SIGMA,
// _OFF_MODEL_LOG10_NFA; fit_homography's samples, refits and fewest pairs.
constexpr double kSupport = 3.0;
constexpr double kR = 4.0;
constexpr double kLambda3 = 2.0;
constexpr double kLambda1 = 2.0;
constexpr double kOffModel = 2.0;
constexpr double kOffModelSigma = 5.0;
constexpr double kOffModelLog10Nfa = -2.0;
constexpr std::int64_t kHomographySamples = 300;
constexpr int kHomographyRefits = 3;
constexpr std::int64_t kFewest = 5;
// The generic loop draws a first batch of this many samples before it can stop.
constexpr std::int64_t kFirstBatch = 64;

double chi2_1_cdf(double x) { return std::erf(std::sqrt(std::max(x, 0.0) / 2.0)); }

// Pairs farther than kOffModel thresholds and kOffModelSigma noise levels from the lower model.
double far_bound(double threshold, double sigma_sq) {
  return std::max(kOffModel * kOffModel * threshold * threshold,
                  kOffModelSigma * kOffModelSigma * sigma_sq);
}

// fit_homography's search on the pairs `subset` of pixels1, pixels2: the model of a search
// with at least kFewest inliers and a consensus beyond chance (log10 NFA <= 0), no
// confidence asked.
bool search_homography(const double* pixels1, const double* pixels2,
                       const std::vector<std::int64_t>& subset, double threshold,
                       std::uint64_t seed, HomographyModel* model) {
  const auto m = static_cast<std::int64_t>(subset.size());
  std::vector<double> sub1(2 * m), sub2(2 * m);
  for (std::int64_t k = 0; k < m; ++k) {
    for (int c = 0; c < 2; ++c) {
      sub1[2 * k + c] = pixels1[2 * subset[k] + c];
      sub2[2 * k + c] = pixels2[2 * subset[k] + c];
    }
  }
  const HomographyProblem problem(sub1.data(), sub2.data(), m);
  RansacOptions options;
  options.threshold = threshold;
  options.max_iterations = kHomographySamples;
  options.min_samples = kFirstBatch;
  options.seed = seed;
  const RansacReport<HomographyModel> report = LoMsac<HomographyProblem>(problem, options).run();
  if (!report.found || report.num_inliers < kFewest) return false;
  const double p0 = pixel_chance_probability(sub2.data(), m, threshold);
  if (log10_nfa(report.raw_inliers, m, HomographyProblem::kSampleSize, p0, report.num_models) >
      0.0) {
    return false;
  }
  *model = report.model;
  return true;
}

}  // namespace

double homography_sampson_error(const double* h, const double* x1, const double* x2) {
  const double w = h[6] * x1[0] + h[7] * x1[1] + h[8];
  if (!(std::abs(w) > 1e-12)) return kInf;
  const double u0 = (h[0] * x1[0] + h[1] * x1[1] + h[2]) / w;
  const double u1 = (h[3] * x1[0] + h[4] * x1[1] + h[5]) / w;
  const double r0 = u0 - x2[0], r1 = u1 - x2[1];
  const double a00 = (h[0] - u0 * h[6]) / w, a01 = (h[1] - u0 * h[7]) / w;
  const double a10 = (h[3] - u1 * h[6]) / w, a11 = (h[4] - u1 * h[7]) / w;
  const double m00 = 1.0 + a00 * a00 + a01 * a01;
  const double m01 = a00 * a10 + a01 * a11;
  const double m11 = 1.0 + a10 * a10 + a11 * a11;
  const double det = m00 * m11 - m01 * m01;
  return (m11 * r0 * r0 - 2.0 * m01 * r0 * r1 + m00 * r1 * r1) / det;
}

double noise_sigma_sq(std::vector<double> errors_sq, double bound_sq) {
  double m = 0.0;
  const std::size_t n = errors_sq.size();
  if (n > 0) {  // numpy.median: the mean of the two middle values of an even count
    auto middle = errors_sq.begin() + static_cast<std::ptrdiff_t>(n / 2);
    std::nth_element(errors_sq.begin(), middle, errors_sq.end());
    m = *middle;
    if (n % 2 == 0) m = 0.5 * (m + *std::max_element(errors_sq.begin(), middle));
  }
  if (!(m > 0.0)) return std::max(bound_sq * 1e-6, 1e-12);
  auto excess = [&](double s) { return chi2_1_cdf(m / s) - 0.5 * chi2_1_cdf(bound_sq / s); };
  double lo = m / 10.0, hi = bound_sq;
  if (excess(hi) > 0.0) return bound_sq;
  for (int i = 0; i < 50; ++i) {
    const double mid = std::sqrt(lo * hi);
    if (excess(mid) > 0.0) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return std::sqrt(lo * hi);
}

double gric(const double* errors_sq, const std::vector<bool>& use, double sigma_sq, int d,
            int k) {
  const double cap = kLambda3 * (kR - d);
  double sum = 0.0;
  std::int64_t n = 0;
  for (std::size_t i = 0; i < use.size(); ++i) {
    if (!use[i]) continue;
    sum += std::min(errors_sq[i] / sigma_sq, cap);
    ++n;
  }
  return sum + kLambda1 * d * static_cast<double>(n) +
         std::log(kR * static_cast<double>(std::max<std::int64_t>(n, 1))) * k;
}

bool off_model_evidence(const double* errors_f, const double* errors_h, std::int64_t n,
                        double threshold, double sigma_sq, double p0, std::int64_t num_tests) {
  const double bound = far_bound(threshold, sigma_sq), t2 = threshold * threshold;
  std::int64_t count = 0, candidates = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    if (!(errors_h[i] > bound)) continue;
    ++candidates;
    count += errors_f[i] < t2;
  }
  if (count < 2) return false;
  p0 = std::min(std::max(p0, 1e-300), 1.0);
  const double log10 = std::log10(static_cast<double>(std::max<std::int64_t>(num_tests, 1))) +
                       log_binomial_tail(count, candidates, p0) / std::log(10.0);
  return log10 <= kOffModelLog10Nfa;
}

PlanarVote select_planar(const double* errors_f, const double* errors_h,
                         const std::vector<bool>& close, double threshold, double sigma_sq,
                         double p0, std::int64_t num_tests) {
  const auto n = static_cast<std::int64_t>(close.size());
  auto vote = [&](const std::vector<bool>& use) {
    PlanarVote v;
    v.gric_f = gric(errors_f, use, sigma_sq, 3, 7);
    v.gric_h = gric(errors_h, use, sigma_sq, 2, 8);
    v.planar = v.gric_h < v.gric_f;  // a tie keeps F, as min() over {F, H} does
    return v;
  };
  PlanarVote result = vote(close);
  // The inliers of F far from H prove F needed where chance cannot explain them (then F
  // stands whatever the vote); where it can, they do not vote.
  if (off_model_evidence(errors_f, errors_h, n, threshold, sigma_sq, p0, num_tests)) {
    result.planar = false;
    return result;
  }
  if (result.planar) return result;
  const double bound = far_bound(threshold, sigma_sq), t2 = threshold * threshold;
  std::vector<bool> kept(close);
  bool any = false;
  for (std::int64_t i = 0; i < n; ++i) {
    if (close[i] && errors_h[i] > bound && errors_f[i] < t2) {
      kept[i] = false;
      any = true;
    }
  }
  return any ? vote(kept) : result;
}

PlanarTest fundamental_planar_test(const double* pixels1, const double* pixels2,
                                   std::int64_t n, const double* errors_f, double threshold,
                                   double p0, std::int64_t num_tests, std::uint64_t seed) {
  PlanarTest test;
  const double support = kSupport * threshold, bound_sq = support * support;
  std::vector<std::int64_t> near, all(n);
  std::vector<double> near_errors;
  for (std::int64_t i = 0; i < n; ++i) {
    all[i] = i;
    if (errors_f[i] < bound_sq) {
      near.push_back(i);
      near_errors.push_back(errors_f[i]);
    }
  }
  // lower_homography and fit_homography: the search among the pairs near F, then among all.
  if (n < kFewest) return test;
  HomographyModel model;
  bool found = static_cast<std::int64_t>(near.size()) >= kFewest &&
               search_homography(pixels1, pixels2, near, support, seed, &model);
  if (!found) found = search_homography(pixels1, pixels2, all, support, seed + 1, &model);
  if (!found) return test;
  std::vector<double> errors_h(n);
  auto sampson = [&](const HomographyModel& h) {
    for (std::int64_t i = 0; i < n; ++i) {
      errors_h[i] = homography_sampson_error(h.h, pixels1 + 2 * i, pixels2 + 2 * i);
    }
  };
  const HomographyProblem problem(pixels1, pixels2, n);
  std::vector<std::int64_t> use;
  for (int round = 0; round < kHomographyRefits; ++round) {
    sampson(model);
    use.clear();
    for (std::int64_t i = 0; i < n; ++i) {
      if (errors_h[i] < bound_sq) use.push_back(i);
    }
    if (static_cast<std::int64_t>(use.size()) < kFewest) break;
    HomographyModel refit;
    if (!problem.refine(model, use.data(), static_cast<std::int64_t>(use.size()), &refit)) break;
    model = refit;
  }
  sampson(model);
  test.found = true;
  std::copy(model.h, model.h + 9, test.h);
  test.sigma_sq = noise_sigma_sq(std::move(near_errors), bound_sq);
  std::vector<bool> close(n);
  for (std::int64_t i = 0; i < n; ++i) {
    close[i] = errors_f[i] < bound_sq || errors_h[i] < bound_sq;
    test.close += close[i];
  }
  const PlanarVote vote = select_planar(errors_f, errors_h.data(), close, threshold,
                                        test.sigma_sq, p0, num_tests);
  test.planar = vote.planar;
  test.gric_h = vote.gric_h;
  test.gric_f = vote.gric_f;
  return test;
}

}  // namespace camgeo::epipolar

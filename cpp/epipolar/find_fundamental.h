// find_fundamental_matrix on one problem in one call: the 7-point LO-MSAC search of
// robust/lo_msac.h (with the wide local optimization: inner samples among the pairs within
// two thresholds, refits shrinking that threshold to one), the best start of the final fit
// and the final 8-point fit, on the kernels of this room.
//
// The steps of camgeo.epipolar.estimate.find_fundamental_matrix (docs/solvers.md, "The
// two-view estimators"): minimal samples by fundamental_7pt.h on Hartley-normalized pixels,
// the squared Sampson distance of scoring.h, refits by refit.h's normalized 8-point
// algorithm; then _best_start (10 minimal samples of the inliers and the model, the 3 of
// least MSAC cost on the pairs within 3 thresholds refitted twice to their inliers there,
// the least cost kept) and _fundamental_final (the 8-point fit of the inliers, kept where
// its MSAC cost is lower; degenerate: the inliers do not determine F). Then, for a search
// that is a success by robust/_ransac.py's rules, the rules of the success: the distinct
// inlier pairs (find_homography.h's distinct_pairs at 2 thresholds: a sample and one more,
// and more than chance gives once repeats count once) and the planar / pure-rotation test
// (model_selection.h). What is policy text stays in Python: this returns codes and
// counts, from which estimate.py writes the reasons and the RansacResult.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "epipolar/model_selection.h"
#include "epipolar/scoring.h"
#include "robust/lo_msac.h"

namespace camgeo::epipolar {

struct FundamentalModel {
  double f[9];  // row-major, x2^T F x1 = 0 for pixels, unit norm
};

// Pixel correspondences for LoMsac: 7-point samples, squared Sampson distances (pixels^2).
class FundamentalProblem {
 public:
  static constexpr int kSampleSize = 7;
  static constexpr int kMaxModels = 3;
  using Model = FundamentalModel;

  // pixels1, pixels2 (n, 2), kept by pointer.
  FundamentalProblem(const double* pixels1, const double* pixels2, std::int64_t n);

  std::int64_t num_data() const { return n_; }
  int solve(const std::int64_t* sample, FundamentalModel* models) const;
  double squared_error(const FundamentalModel& model, std::int64_t i) const {
    double num, den;
    sampson_parts(model.f, pixels1_ + 2 * i, pixels2_ + 2 * i, &num, &den);
    return den > 0.0 ? num / den : std::numeric_limits<double>::infinity();
  }
  // The normalized 8-point fit of the pairs `inliers`; false where it is degenerate.
  bool refine(const FundamentalModel& start, const std::int64_t* inliers, std::int64_t count,
              FundamentalModel* out) const;

 private:
  const double* pixels1_;
  const double* pixels2_;
  std::int64_t n_;
  std::vector<double> normalized1_, normalized2_;
  double t1_[9], t2_[9];
};

struct FindFundamentalOptions {
  double threshold = 1.0;  // on the Sampson distance, pixels
  double confidence = 0.9999;
  std::int64_t max_iterations = 10000;
  double lo_threshold_factor = 1.0;
  std::int64_t lo_inner_samples = 0;
  double chance_probability = -1.0;  // of a pair within the threshold by chance
  std::int64_t min_samples = 0;
  std::uint64_t seed = 0;
};

// Why no fundamental matrix was reported.
enum class FundamentalFailure : int {
  kNone = 0,
  kRansac,          // the search found no success (the Python side says why)
  kFewDistinct,     // distinct: the distinct inlier pairs, fewer than a sample and one more
  kChanceDistinct,  // distinct of total_distinct: what chance gives (distinct_log10_nfa)
  kDegenerate,      // the 8-point fit of the inliers is degenerate
  kPlanar,          // a homography explains the pairs near F as well as F does (GRIC)
};

struct FindFundamentalReport {
  FundamentalFailure failure = FundamentalFailure::kNone;
  RansacReport<FundamentalModel> ransac;
  // Where the search found a model: the final F, its inliers and the squared Sampson
  // distances of every pair under it; valid false where the 8-point fit of the inliers is
  // degenerate (a planar scene or a pure rotation).
  FundamentalModel fundamental{};
  std::vector<bool> mask;
  std::vector<double> errors;
  bool valid = true;
  std::int64_t distinct = 0;        // distinct pairs among the final inliers
  std::int64_t total_distinct = 0;  // ... among all pairs (0 where not needed)
  double distinct_log10_nfa = std::numeric_limits<double>::quiet_NaN();
  PlanarTest planar;                // where it ran: the homography and the GRIC vote
};

// pixels1, pixels2 (n, 2), finite, n >= 8; options.chance_probability is the chance inlier
// probability of a pair (fundamental_chance_probability).
FindFundamentalReport find_fundamental(const double* pixels1, const double* pixels2,
                                       std::int64_t n, const FindFundamentalOptions& options);

}  // namespace camgeo::epipolar

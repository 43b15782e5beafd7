// find_homography in one call: the 4-point LO-MSAC search of robust/lo_msac.h on pixel
// pairs, the final fit (the DLT refitted to the inliers while that lowers the MSAC cost,
// until the inliers stop changing, at most kFinalRounds times), the few-distinct-pairs
// rule, the RMS transfer error and the scaling H[2, 2] = 1.
//
// The steps and rules of camgeo.epipolar.estimate.find_homography (docs/solvers.md, "The
// two-view estimators"), with the kernels of camgeo.epipolar.estimators'
// HomographyEstimator: minimal samples by the closed-form 4-point solver
// (homography_4pt.h), the squared transfer error in image 2 (scoring.h), refits by the
// normalized DLT through its normal matrix (refit.h). The chance inlier probability of a
// pair is pi t^2 over the bounding box of the pixels of image 2 (each side at least 1 px).
// Distinct pairs, greedily (estimate.py's _distinct_count): in index order, a pair within
// `radius` pixels in every coordinate of both images (Chebyshev distance in R^4) of a pair
// kept before it is a repeat. What is policy text stays in Python: this returns codes and
// counts, from which estimate.py writes the reasons and the RansacResult.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "epipolar/scoring.h"
#include "robust/lo_msac.h"

namespace camgeo::epipolar {

struct HomographyModel {
  double h[9];  // img2_from_img1, row-major
};

// Pixel pairs for LoMsac: 4-point samples, squared transfer errors, DLT refits. A refit is a
// function of its inliers alone; the last one is kept, so that a refit to the same inliers
// (where the local optimization or the final fit has converged) is not computed again.
class HomographyProblem {
 public:
  static constexpr int kSampleSize = 4;
  static constexpr int kMaxModels = 1;
  using Model = HomographyModel;

  // pixels1, pixels2: (n, 2).
  HomographyProblem(const double* pixels1, const double* pixels2, std::int64_t n)
      : pixels1_(pixels1), pixels2_(pixels2), n_(n) {}

  std::int64_t num_data() const { return n_; }
  int solve(const std::int64_t* sample, HomographyModel* models) const;
  double squared_error(const HomographyModel& model, std::int64_t i) const {
    return transfer_error(model.h, pixels1_ + 2 * i, pixels2_ + 2 * i);
  }
  bool refine(const HomographyModel& start, const std::int64_t* inliers, std::int64_t count,
              HomographyModel* out) const;

 private:
  const double* pixels1_;
  const double* pixels2_;
  std::int64_t n_;
  mutable std::vector<std::int64_t> last_inliers_;  // of the last refit (empty: none yet)
  mutable HomographyModel last_refit_{};
  mutable bool last_valid_ = false;
};

// The most refits of the final fit (estimate.py's _FINAL_H_ROUNDS).
constexpr int kFinalRounds = 10;

struct FindHomographyOptions {
  double threshold = 3.0;
  double confidence = 0.9999;
  std::int64_t max_iterations = 100000;
  std::uint64_t seed = 0;
};

// Why no homography was reported.
enum class HomographyFailure : int {
  kNone = 0,
  kRansac,          // the search found no success (the Python side says why)
  kFewDistinct,     // distinct: the distinct inlier pairs, fewer than a sample and one more
  kChanceDistinct,  // distinct of total_distinct: what chance gives (distinct_log10_nfa)
};

struct FindHomographyReport {
  HomographyFailure failure = HomographyFailure::kNone;
  RansacReport<HomographyModel> ransac;  // the search; its mask: the inliers of its model
  double p0 = 0.0;                       // the chance inlier probability of a pair
  HomographyModel homography{};          // the final fit, H[2, 2] = 1 unless |H[2, 2]| <= 1e-12
  std::vector<bool> inlier_mask;         // its inliers (all false on failure)
  std::int64_t distinct = 0;             // distinct pairs among the inliers
  std::int64_t total_distinct = 0;       // ... among all pairs (0 where not needed)
  double distinct_log10_nfa = std::nan("");
  double rms_error = std::numeric_limits<double>::infinity();  // px, over the inliers
};

// pixels1, pixels2 (n, 2), finite, n >= 4.
FindHomographyReport find_homography(const double* pixels1, const double* pixels2,
                                     std::int64_t n, const FindHomographyOptions& options);

// How many of the pairs `indices` (m, ascending) of pixels1, pixels2 (N, 2) are distinct at
// `radius` (the greedy rule above).
std::int64_t distinct_pairs(const double* pixels1, const double* pixels2,
                            const std::int64_t* indices, std::int64_t m, double radius);

// Pairs closer than this many thresholds to a pair kept before are repeats of it
// (estimate.py's _DISTINCT_RADIUS).
constexpr double kDistinctRadius = 2.0;

// The distinct-pairs rule of a success (estimate.py's _few_distinct_pairs), shared by the
// compiled estimators: the inliers must be at least a sample and one more distinct pairs at
// `radius`, and where some repeat, more than chance gives once repeats count once.
enum class DistinctVerdict : int { kEnough = 0, kFew, kChance };

struct DistinctCount {
  DistinctVerdict verdict = DistinctVerdict::kEnough;
  std::int64_t distinct = 0;        // distinct pairs among the inliers
  std::int64_t total_distinct = 0;  // ... among all n pairs (0 where not needed)
  double log10_nfa = std::nan("");  // of distinct of total_distinct (where computed)
};

// inliers (count,) ascending indices into pixels1, pixels2 (n, 2); sample_size m, chance
// inlier probability p0 in [0, 1], num_models tested.
DistinctCount count_distinct(const double* pixels1, const double* pixels2, std::int64_t n,
                             const std::int64_t* inliers, std::int64_t count, double radius,
                             int m, double p0, std::int64_t num_models);

}  // namespace camgeo::epipolar

// Two-view model selection for the fundamental matrix: does a homography explain the pairs
// near F as well as F does (a planar scene or a pure rotation)?
//
// The arithmetic of camgeo.epipolar._model_selection (docs/solvers.md, "Two-view model
// selection (GRIC)"), with the same constants: Torr's GRIC (P. Torr, "An assessment of
// information criteria for motion model selection", CVPR 1997),
//   GRIC = sum_i min(e_i^2 / sigma^2, lambda3 (r - d)) + lambda1 d n + log(r n) k,
// r = 4, lambda3 = 2, lambda1 = 2, of F (d = 3, k = 7) and H (d = 2, k = 8) on the pairs
// within SUPPORT = 3 thresholds of either; the noise variance from the median of the
// squared Sampson distances below that bound (a truncated chi^2(1), by bisection); the
// off-model evidence (inliers of F farther than 2 thresholds and 5 noise levels from H,
// tested against chance at log10 NFA <= -2), and the vote without the inliers of F that
// chance puts far from H. The homography is lower_homography's: the 4-point LO-MSAC of
// robust/lo_msac.h (HomographyProblem of find_homography.h) at 3 thresholds of the
// transfer error, at most 300 samples, first among the pairs near F, then refitted three
// times to the pairs of small Sampson distance in R^4 (homography_sampson_error).
#pragma once

#include <cstdint>
#include <vector>

namespace camgeo::epipolar {

// The squared first-order (Sampson) distance in R^4 of the pair x1, x2 (2,) to x2 ~ H x1:
// r^T (I + A A^T)^-1 r, r = pi(H x1) - x2, A = d pi(H x1) / d x1; inf where |w| <= 1e-12.
double homography_sampson_error(const double* h, const double* x1, const double* x2);

// _model_selection.noise_sigma_sq of the squared distances errors_sq below bound_sq.
double noise_sigma_sq(std::vector<double> errors_sq, double bound_sq);

// GRIC of the squared distances errors_sq[i] for use[i], noise variance sigma_sq, manifold
// dimension d, k parameters (lambda1 = 2).
double gric(const double* errors_sq, const std::vector<bool>& use, double sigma_sq, int d,
            int k);

// _model_selection.off_model_evidence: whether the inliers of F (errors_f below t^2) far
// from the homography (errors_h) are more than chance (p0 each, num_tests models) gives.
bool off_model_evidence(const double* errors_f, const double* errors_h, std::int64_t n,
                        double threshold, double sigma_sq, double p0, std::int64_t num_tests);

struct PlanarVote {
  bool planar = false;  // the homography wins
  double gric_h = 0.0, gric_f = 0.0;
};

// _model_selection.select_model of F (3, 7) against the homography (2, 8) on the pairs
// `close`, the squared distances errors_f, errors_h (n,) of every pair to both.
PlanarVote select_planar(const double* errors_f, const double* errors_h,
                         const std::vector<bool>& close, double threshold, double sigma_sq,
                         double p0, std::int64_t num_tests);

struct PlanarTest {
  bool found = false;       // a homography was found (else F stands)
  bool planar = false;      // it explains the pairs near F or near it as well as F does
  double h[9] = {};         // the homography, img2_from_img1
  std::int64_t close = 0;   // the pairs voted on
  double gric_h = 0.0, gric_f = 0.0, sigma_sq = 0.0;
};

// estimate.py's _fundamental_is_planar: pixels1, pixels2 (n, 2) with squared Sampson
// distances errors_f (n,) under F; p0 the chance inlier probability of F, num_tests the
// models the search tested; the homography search draws from `seed`.
PlanarTest fundamental_planar_test(const double* pixels1, const double* pixels2,
                                   std::int64_t n, const double* errors_f, double threshold,
                                   double p0, std::int64_t num_tests, std::uint64_t seed);

}  // namespace camgeo::epipolar

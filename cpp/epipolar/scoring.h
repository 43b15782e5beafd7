// Inlier counts and MSAC costs of many two-view models on a set of correspondences, and
// their squared residuals: the scores of the RANSAC loop (camgeo.robust.ransac).
//
// For each model m: counts[m] = #{i : e_i < t2}, costs[m] = sum_i min(e_i, t2) over the
// pairs `indices`, with e_i the squared residual of pair i:
// - sampson: the squared Sampson distance of a fundamental matrix F on pixels,
//   (x2^T F x1)^2 / ((F x1)_0^2 + (F x1)_1^2 + (F^T x2)_0^2 + (F^T x2)_1^2)
//   (Hartley & Zisserman, eq. 11.9), inf where the gradient vanishes;
// - transfer: the squared transfer error |H x1 / w - x2|^2 of a homography, inf where
//   |w| <= 1e-12 max |H x1| (a point mapped to infinity);
// - ray_sampson: the Sampson error of an essential matrix on rays, with the tangent-plane
//   gradient, (y2^T E y1)^2 / (|E y1|^2 + |E^T y2|^2 - 2 (y2^T E y1)^2), times `scale`
//   (the focal length squared: pixels); pairs with usable false are outliers (inf).
// The same formulas as camgeo.epipolar.estimators' NumPy references; NaN is an outlier.
//
// Early rejection: with a finite `bound` and fewer than kVectorModels models, each model
// is scored alone and stops at the pair where its cost reaches the bound (MSAC costs only
// grow: it cannot beat a model of that cost), so that its cost is then only known to be
// >= bound. Otherwise the pairs are looped outside and the models inside (their entries
// as 9 contiguous rows): one load of each pair for all models, a loop the compiler
// vectorizes.
//
// Preconditions: models (M, 3, 3), pixels (N, 2), rays (N, 3), indices in [0, N).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace camgeo::epipolar {

// From this many models on, the scores loop over the models inside (about 1.3 ns per
// residual) rather than stop each model at the bound (about 5 ns per residual): the bound
// saves fewer than three quarters of the residuals of the inner samples.
constexpr std::int64_t kVectorModels = 8;

struct PairSet {
  const double* data1;        // pixels (N, 2) or rays (N, 3) of image 1
  const double* data2;        // the same of image 2
  const bool* usable;         // (N,) or null (ray_sampson only)
  double scale;               // ray_sampson only
  const std::int64_t* indices;
  std::int64_t num_indices;
};

// The squared transfer error |H x1 / w - x2|^2 of one pair, x1 and x2 (2,) pixels; inf
// where |w| <= 1e-12 max |H x1| (the residual of transfer_score and transfer_errors).
inline double transfer_error(const double* h, const double* x1, const double* x2) {
  const double u = h[0] * x1[0] + h[1] * x1[1] + h[2];
  const double v = h[3] * x1[0] + h[4] * x1[1] + h[5];
  const double w = h[6] * x1[0] + h[7] * x1[1] + h[8];
  if (std::abs(w) > 1e-12 * std::max(std::abs(u), std::max(std::abs(v), std::abs(w)))) {
    const double dx = u / w - x2[0];
    const double dy = v / w - x2[1];
    return dx * dx + dy * dy;
  }
  return std::numeric_limits<double>::infinity();
}

void sampson_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                   double t2, double bound, std::int64_t* counts, double* costs);
void transfer_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                    double t2, double bound, std::int64_t* counts, double* costs);
void ray_sampson_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                       double t2, double bound, std::int64_t* counts, double* costs);

// The numerator e^2 and denominator of the squared Sampson distance of one pair of pixels
// p1, p2 (2,) under F (3, 3): the formula of sampson_score and sampson_errors.
inline void sampson_parts(const double* f, const double* p1, const double* p2, double* num,
                          double* den) {
  const double x1 = p1[0], y1 = p1[1], x2 = p2[0], y2 = p2[1];
  const double a2 = f[0] * x1 + f[1] * y1 + f[2];
  const double b2 = f[3] * x1 + f[4] * y1 + f[5];
  const double c2 = f[6] * x1 + f[7] * y1 + f[8];
  const double a1 = f[0] * x2 + f[3] * y2 + f[6];
  const double b1 = f[1] * x2 + f[4] * y2 + f[7];
  const double e = a2 * x2 + b2 * y2 + c2;
  *num = e * e;
  *den = a2 * a2 + b2 * b2 + a1 * a1 + b1 * b1;
}

// Squared residuals out (M, n) of the models on the pairs `indices` (n,).
void sampson_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                    double* out);
void transfer_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                     double* out);
void ray_sampson_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                        double* out);

}  // namespace camgeo::epipolar

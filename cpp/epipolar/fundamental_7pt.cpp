#include "epipolar/fundamental_7pt.h"

#include <algorithm>
#include <cmath>

#include "epipolar/small_linalg.h"

namespace camgeo::epipolar {

namespace {
// The tolerances of the reference (fundamental_7pt._RANK_RTOL and the 1e-12 lead of its
// cubic).
constexpr double kRankRtol = 1e-10;
constexpr double kLeadTol = 1e-12;
constexpr int kNewtonSteps = 2;
constexpr double kPi = 3.141592653589793;
}  // namespace

int cubic_roots(double c3, double c2, double c1, double c0, double* roots) {
  const double p = c2 / c3, q = c1 / c3, r = c0 / c3;
  const double big_q = (p * p - 3.0 * q) / 9.0;
  const double big_r = (2.0 * p * p * p - 9.0 * p * q + 27.0 * r) / 54.0;
  int count = 0;
  if (big_r * big_r < big_q * big_q * big_q) {
    const double ratio = big_r / std::sqrt(big_q * big_q * big_q);
    const double theta = std::acos(std::min(std::max(ratio, -1.0), 1.0));
    const double s = -2.0 * std::sqrt(big_q);
    for (int k = 0; k < 3; ++k) roots[k] = s * std::cos((theta + 2.0 * kPi * k) / 3.0) - p / 3.0;
    count = 3;
  } else {
    const double a = -std::copysign(1.0, big_r) *
                     std::pow(std::abs(big_r) + std::sqrt(big_r * big_r - big_q * big_q * big_q),
                              1.0 / 3.0);
    const double b = a != 0.0 ? big_q / a : 0.0;
    roots[0] = a + b - p / 3.0;
    count = 1;
  }
  for (int k = 0; k < count; ++k) {
    double x = roots[k];
    for (int step = 0; step < kNewtonSteps; ++step) {
      const double f = ((x + p) * x + q) * x + r;
      const double df = (3.0 * x + 2.0 * p) * x + q;
      if (df == 0.0) break;
      x -= f / df;
    }
    roots[k] = x;
  }
  return count;
}

void fundamental_7pt_batch(const double* points1, const double* points2,
                           const std::int64_t* samples, std::int64_t num_samples,
                           const double* t1, const double* t2, double* out,
                           std::int64_t* counts) {
  double system[7][9];
  double basis[2 * 9];
  double f1[9], d[9], adj[9], cand[9], tmp[9], roots[3];
  for (std::int64_t k = 0; k < num_samples; ++k) {
    for (int i = 0; i < 7; ++i) {
      const std::int64_t idx = samples[7 * k + i];
      const double x1 = points1[2 * idx], y1 = points1[2 * idx + 1];
      const double x2 = points2[2 * idx], y2 = points2[2 * idx + 1];
      system[i][0] = x2 * x1, system[i][1] = x2 * y1, system[i][2] = x2;
      system[i][3] = y2 * x1, system[i][4] = y2 * y1, system[i][5] = y2;
      system[i][6] = x1, system[i][7] = y1, system[i][8] = 1.0;
    }
    double* slots = out + 27 * k;
    std::fill(slots, slots + 27, 0.0);
    counts[k] = 0;
    if (!null_space_rows<7, 9>(system, kRankRtol, basis)) continue;
    // F2 = basis[1], D = F1 - F2; det(F2 + a D) = c3 a^3 + c2 a^2 + c1 a + c0.
    for (int i = 0; i < 9; ++i) {
      f1[i] = basis[9 + i];
      d[i] = basis[i] - basis[9 + i];
    }
    const double c0 = det3(f1);
    const double c3 = det3(d);
    adjugate3(f1, adj);
    const double c1 = trace_product(adj, d);
    adjugate3(d, adj);
    const double c2 = trace_product(adj, f1);
    const double scale =
        std::max(std::max(std::abs(c0), std::abs(c1)), std::max(std::abs(c2), std::abs(c3)));
    if (!(scale > 0.0) || !(std::abs(c3) > kLeadTol * scale)) continue;
    const int num = cubic_roots(c3, c2, c1, c0, roots);
    for (int r = 0; r < num; ++r) {
      const double a = roots[r];
      if (!std::isfinite(a)) continue;
      for (int i = 0; i < 9; ++i) cand[i] = f1[i] + a * d[i];
      // T2^T F T1
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          tmp[3 * i + j] = cand[3 * i] * t1[j] + cand[3 * i + 1] * t1[3 + j] +
                           cand[3 * i + 2] * t1[6 + j];
      double* slot = slots + 9 * counts[k];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          slot[3 * i + j] = t2[i] * tmp[j] + t2[3 + i] * tmp[3 + j] + t2[6 + i] * tmp[6 + j];
      if (scale_to_unit(slot)) counts[k] += 1;
    }
  }
}

}  // namespace camgeo::epipolar

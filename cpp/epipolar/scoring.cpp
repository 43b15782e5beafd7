#include "epipolar/scoring.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "epipolar/ray_terms.h"

namespace camgeo::epipolar {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Numerator e^2 and denominator of the squared Sampson distance of pair idx.
struct Sampson {
  const PairSet& p;
  void parts(const double* f, std::int64_t idx, double& num, double& den) const {
    sampson_parts(f, p.data1 + 2 * idx, p.data2 + 2 * idx, &num, &den);
  }
  double error(const double* f, std::int64_t idx) const {
    double num, den;
    parts(f, idx, num, den);
    return den > 0.0 ? num / den : kInf;
  }
};

// |H x1 - w x2|^2 and w^2 (the squared transfer error times w^2); w^2 is 0 where
// |w| <= 1e-12 max |H x1|.
struct Transfer {
  const PairSet& p;
  void parts(const double* h, std::int64_t idx, double& num, double& den) const {
    const double x = p.data1[2 * idx], y = p.data1[2 * idx + 1];
    const double u = h[0] * x + h[1] * y + h[2];
    const double v = h[3] * x + h[4] * y + h[5];
    const double w = h[6] * x + h[7] * y + h[8];
    if (std::abs(w) > 1e-12 * std::max(std::abs(u), std::max(std::abs(v), std::abs(w)))) {
      const double dx = u - w * p.data2[2 * idx];
      const double dy = v - w * p.data2[2 * idx + 1];
      num = dx * dx + dy * dy;
      den = w * w;
      return;
    }
    num = 1.0;
    den = 0.0;
  }
  double error(const double* h, std::int64_t idx) const {
    return transfer_error(h, p.data1 + 2 * idx, p.data2 + 2 * idx);
  }
};

// Numerator (times scale) and denominator of the ray Sampson error of pair idx.
struct RaySampson {
  const PairSet& p;
  void parts(const double* e, std::int64_t idx, double& num, double& den) const {
    if (!p.usable[idx]) {
      num = 1.0;
      den = 0.0;
      return;
    }
    double alg, gradient;
    epipolar_terms(e, p.data1 + 3 * idx, p.data2 + 3 * idx, alg, gradient);
    const double alg2 = alg * alg;
    den = gradient - 2.0 * alg2;
    num = alg2 * p.scale;
  }
  double error(const double* e, std::int64_t idx) const {
    double num, den;
    parts(e, idx, num, den);
    return den > 0.0 ? num / den : kInf;
  }
};

// Model by model, each stopping where its cost reaches the bound. Tested as
// num < t2 den: the division only for inliers (most pairs of most models are outliers).
template <typename Residual>
void score_bounded(const Residual& residual, const double* models, std::int64_t num_models,
                   double t2, double bound, std::int64_t* counts, double* costs) {
  const PairSet& p = residual.p;
  for (std::int64_t m = 0; m < num_models; ++m) {
    const double* f = models + 9 * m;
    std::int64_t count = 0;
    double cost = 0.0;
    for (std::int64_t k = 0; k < p.num_indices; ++k) {
      double num, den;
      residual.parts(f, p.indices[k], num, den);
      if (den > 0.0 && num < t2 * den) {
        count += 1;
        cost += num / den;
      } else {
        cost += t2;
      }
      if (cost >= bound) break;
    }
    counts[m] = count;
    costs[m] = cost;
  }
}

// The loops over the models inside run in AVX-512 or AVX2 where the CPU has them (chosen at
// load time, as the numba kernels they replace used the host's widest vectors), else in the
// baseline's SSE2: the same arithmetic in each (no FMA contraction, no reassociation). They
// may evaluate the comparisons and quotients of every model without branches (no trapping
// math: FP exceptions are never enabled here; the results are the same IEEE values), which
// is what lets the compiler vectorize them.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define CAMGEO_VECTOR_CLONES                                     \
  __attribute__((target_clones("avx512f", "avx2", "default"), \
                 optimize("no-trapping-math", "fp-contract=off")))
#elif defined(__GNUC__) && !defined(__clang__)
#define CAMGEO_VECTOR_CLONES __attribute__((optimize("no-trapping-math", "fp-contract=off")))
#else
#define CAMGEO_VECTOR_CLONES
#endif

// The per-model update of the vectorized loops: the quotient computed for every model and
// selected (no branch), as num / den is only added where the pair is an inlier.
#define CAMGEO_ACCUMULATE(inlier, num, den)        \
  do {                                             \
    const bool in_ = (inlier);                     \
    const double quotient_ = (num) / (den);        \
    counts[m] += in_ ? 1.0 : 0.0;                  \
    costs[m] += in_ ? quotient_ : t2;              \
  } while (0)

// f: the entries of the models as 9 contiguous rows (9, n); counts, costs zeroed.
CAMGEO_VECTOR_CLONES
void sampson_rows(const double* __restrict f, std::int64_t n, const PairSet& p, double t2,
                  double* __restrict counts, double* __restrict costs) {
  for (std::int64_t k = 0; k < p.num_indices; ++k) {
    const std::int64_t idx = p.indices[k];
    const double x1 = p.data1[2 * idx], y1 = p.data1[2 * idx + 1];
    const double x2 = p.data2[2 * idx], y2 = p.data2[2 * idx + 1];
    for (std::int64_t m = 0; m < n; ++m) {
      const double a2 = f[m] * x1 + f[n + m] * y1 + f[2 * n + m];
      const double b2 = f[3 * n + m] * x1 + f[4 * n + m] * y1 + f[5 * n + m];
      const double c2 = f[6 * n + m] * x1 + f[7 * n + m] * y1 + f[8 * n + m];
      const double a1 = f[m] * x2 + f[3 * n + m] * y2 + f[6 * n + m];
      const double b1 = f[n + m] * x2 + f[4 * n + m] * y2 + f[7 * n + m];
      const double e = a2 * x2 + b2 * y2 + c2;
      const double num = e * e;
      const double den = a2 * a2 + b2 * b2 + a1 * a1 + b1 * b1;
      CAMGEO_ACCUMULATE((den > 0.0) & (num < t2 * den), num, den);
    }
  }
}

CAMGEO_VECTOR_CLONES
void transfer_rows(const double* __restrict h, std::int64_t n, const PairSet& p, double t2,
                   double* __restrict counts, double* __restrict costs) {
  for (std::int64_t k = 0; k < p.num_indices; ++k) {
    const std::int64_t idx = p.indices[k];
    const double x = p.data1[2 * idx], y = p.data1[2 * idx + 1];
    const double px = p.data2[2 * idx], py = p.data2[2 * idx + 1];
    for (std::int64_t m = 0; m < n; ++m) {
      const double u = h[m] * x + h[n + m] * y + h[2 * n + m];
      const double v = h[3 * n + m] * x + h[4 * n + m] * y + h[5 * n + m];
      const double w = h[6 * n + m] * x + h[7 * n + m] * y + h[8 * n + m];
      // __builtin_fabs: std::abs is not inlined into a function of other optimize options.
      const double au = __builtin_fabs(u), av = __builtin_fabs(v), aw = __builtin_fabs(w);
      const double vw = av > aw ? av : aw;
      const bool finite = aw > 1e-12 * (au > vw ? au : vw);
      const double dx = u - w * px;
      const double dy = v - w * py;
      const double num = dx * dx + dy * dy;
      const double den = w * w;
      CAMGEO_ACCUMULATE(finite & (num < t2 * den), num, den);
    }
  }
}

CAMGEO_VECTOR_CLONES
void ray_sampson_rows(const double* __restrict e, std::int64_t n, const PairSet& p, double t2,
                      double* __restrict counts, double* __restrict costs) {
  const double scale = p.scale;
  for (std::int64_t k = 0; k < p.num_indices; ++k) {
    const std::int64_t idx = p.indices[k];
    if (!p.usable[idx]) {
      for (std::int64_t m = 0; m < n; ++m) costs[m] += t2;
      continue;
    }
    const double* r1 = p.data1 + 3 * idx;
    const double* r2 = p.data2 + 3 * idx;
    const double p0 = r1[0], p1 = r1[1], p2 = r1[2];
    const double q0 = r2[0], q1 = r2[1], q2 = r2[2];
    for (std::int64_t m = 0; m < n; ++m) {
      const double l0 = e[m] * p0 + e[n + m] * p1 + e[2 * n + m] * p2;
      const double l1 = e[3 * n + m] * p0 + e[4 * n + m] * p1 + e[5 * n + m] * p2;
      const double l2 = e[6 * n + m] * p0 + e[7 * n + m] * p1 + e[8 * n + m] * p2;
      const double k0 = e[m] * q0 + e[3 * n + m] * q1 + e[6 * n + m] * q2;
      const double k1 = e[n + m] * q0 + e[4 * n + m] * q1 + e[7 * n + m] * q2;
      const double k2 = e[2 * n + m] * q0 + e[5 * n + m] * q1 + e[8 * n + m] * q2;
      const double alg = l0 * q0 + l1 * q1 + l2 * q2;
      const double alg2 = alg * alg;
      const double den = l0 * l0 + l1 * l1 + l2 * l2 + k0 * k0 + k1 * k1 + k2 * k2 - 2.0 * alg2;
      const double num = alg2 * scale;
      CAMGEO_ACCUMULATE((den > 0.0) & (num < t2 * den), num, den);
    }
  }
}

#undef CAMGEO_ACCUMULATE

using RowsKernel = void (*)(const double*, std::int64_t, const PairSet&, double, double*,
                            double*);

// Points outside, models inside: the entries of models (M, 3, 3) as 9 contiguous rows, then
// a row of counts (as doubles: exact to 2^53, and one vector type in the loop).
void score_all(RowsKernel kernel, const double* models, std::int64_t num_models,
               const PairSet& p, double t2, std::int64_t* counts, double* costs) {
  std::vector<double> rows(10 * num_models, 0.0);
  for (std::int64_t m = 0; m < num_models; ++m) {
    for (int i = 0; i < 9; ++i) rows[i * num_models + m] = models[9 * m + i];
    costs[m] = 0.0;
  }
  double* inliers = rows.data() + 9 * num_models;
  kernel(rows.data(), num_models, p, t2, inliers, costs);
  for (std::int64_t m = 0; m < num_models; ++m) counts[m] = static_cast<std::int64_t>(inliers[m]);
}

template <typename Residual>
void errors(const Residual& residual, const double* models, std::int64_t num_models,
            double* out) {
  const PairSet& p = residual.p;
  for (std::int64_t m = 0; m < num_models; ++m) {
    for (std::int64_t k = 0; k < p.num_indices; ++k) {
      out[m * p.num_indices + k] = residual.error(models + 9 * m, p.indices[k]);
    }
  }
}

// All models at once (no bound, or many models), else model by model with the bound.
template <typename Residual>
void score(const Residual& residual, RowsKernel rows, const double* models,
           std::int64_t num_models, double t2, double bound, std::int64_t* counts,
           double* costs) {
  if (bound == kInf || num_models >= kVectorModels) {
    score_all(rows, models, num_models, residual.p, t2, counts, costs);
  } else {
    score_bounded(residual, models, num_models, t2, bound, counts, costs);
  }
}

}  // namespace

void sampson_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                   double t2, double bound, std::int64_t* counts, double* costs) {
  score(Sampson{pairs}, sampson_rows, models, num_models, t2, bound, counts, costs);
}

void transfer_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                    double t2, double bound, std::int64_t* counts, double* costs) {
  score(Transfer{pairs}, transfer_rows, models, num_models, t2, bound, counts, costs);
}

void ray_sampson_score(const double* models, std::int64_t num_models, const PairSet& pairs,
                       double t2, double bound, std::int64_t* counts, double* costs) {
  score(RaySampson{pairs}, ray_sampson_rows, models, num_models, t2, bound, counts, costs);
}

void sampson_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                    double* out) {
  errors(Sampson{pairs}, models, num_models, out);
}

void transfer_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                     double* out) {
  errors(Transfer{pairs}, models, num_models, out);
}

void ray_sampson_errors(const double* models, std::int64_t num_models, const PairSet& pairs,
                        double* out) {
  errors(RaySampson{pairs}, models, num_models, out);
}

}  // namespace camgeo::epipolar

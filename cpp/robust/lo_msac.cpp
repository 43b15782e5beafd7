#include "robust/lo_msac.h"

namespace camgeo {

double required_iterations(std::int64_t k, std::int64_t n, int m, double confidence) {
  if (k < m) return std::numeric_limits<double>::infinity();
  double p_good = 1.0;
  for (int i = 0; i < m; ++i) {
    p_good *= static_cast<double>(k - i) / static_cast<double>(n - i);
  }
  if (p_good >= 1.0) return 1.0;
  if (p_good <= 0.0) return std::numeric_limits<double>::infinity();
  return std::log1p(-confidence) / std::log1p(-p_good);
}

std::int64_t binomial_lower_quantile(std::int64_t n, double w, double alpha) {
  w = std::min(std::max(w, 1e-9), 1.0 - 1e-9);
  // log pmf(0) = n log(1 - w); pmf(j + 1) / pmf(j) = (n - j) / (j + 1) w / (1 - w).
  const double odds = std::log(w) - std::log1p(-w);
  double log_pmf = static_cast<double>(n) * std::log1p(-w);
  double cdf = 0.0;
  std::int64_t below = -1;
  for (std::int64_t j = 0; j <= n; ++j) {
    cdf += std::exp(log_pmf);
    if (!(cdf < alpha)) break;
    below = j;
    log_pmf += std::log(static_cast<double>(n - j)) - std::log(static_cast<double>(j + 1)) + odds;
  }
  return below;
}

double achieved_confidence(std::int64_t k, std::int64_t n, int m, std::int64_t samples) {
  if (k < m || samples <= 0) return 0.0;
  double p_good = 1.0;
  for (int i = 0; i < m; ++i) {
    p_good *= static_cast<double>(k - i) / static_cast<double>(n - i);
  }
  if (p_good >= 1.0) return 1.0;
  return -std::expm1(static_cast<double>(samples) * std::log1p(-p_good));
}

double log_binomial_tail(std::int64_t k, std::int64_t n, double p) {
  if (k <= 0) return 0.0;
  if (k > n) return -std::numeric_limits<double>::infinity();
  const double dn = static_cast<double>(n), dk = static_cast<double>(k);
  const double first = std::lgamma(dn + 1) - std::lgamma(dk + 1) - std::lgamma(dn - dk + 1) +
                       dk * std::log(p) + (dn - dk) * std::log1p(-p);
  const double odds = std::log(p) - std::log1p(-p);
  std::vector<double> logs(n - k + 1);
  logs[0] = first;
  double top = first;
  for (std::int64_t j = k; j < n; ++j) {
    const double ratio =
        std::log(static_cast<double>(n - j)) - std::log(static_cast<double>(j + 1)) + odds;
    logs[j - k + 1] = logs[j - k] + ratio;
    top = std::max(top, logs[j - k + 1]);
  }
  double sum = 0.0;
  for (double value : logs) sum += std::exp(value - top);
  return top + std::log(sum);
}

double log10_nfa(std::int64_t count, std::int64_t n, int m, double p0, std::int64_t num_models) {
  if (p0 >= 1.0) return std::numeric_limits<double>::infinity();
  if (p0 <= 0.0) return -std::numeric_limits<double>::infinity();
  const double tail = log_binomial_tail(count - m, n - m, p0);
  const double tests = static_cast<double>(std::max<std::int64_t>(num_models, 1)) *
                       static_cast<double>(std::max<std::int64_t>(n - m, 1));
  return std::log10(tests) + tail / std::log(10.0);
}

double pixel_chance_probability(const double* pixels, std::int64_t n, double threshold) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lo[2] = {kInf, kInf}, hi[2] = {-kInf, -kInf};
  for (std::int64_t i = 0; i < n; ++i) {
    for (int c = 0; c < 2; ++c) {
      lo[c] = std::min(lo[c], pixels[2 * i + c]);
      hi[c] = std::max(hi[c], pixels[2 * i + c]);
    }
  }
  const double area = std::max(hi[0] - lo[0], 1.0) * std::max(hi[1] - lo[1], 1.0);
  return std::min(std::max(M_PI * threshold * threshold / area, 0.0), 1.0);
}

}  // namespace camgeo

#include "epipolar/real_roots.h"

#include <algorithm>
#include <cmath>

namespace camgeo::epipolar {

namespace {

// The root of p[:n] in (lo, hi), where p changes sign: Illinois regula falsi (superlinear
// from any bracket, no derivative); stops when the bracket is below rtol relative.
double refine_root(const double* p, int n, double lo, double hi, double f_lo, double f_hi,
                   double rtol) {
  int side = 0;
  double x = lo;
  for (int it = 0; it < 100; ++it) {
    x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
    if (!(lo < x && x < hi)) x = 0.5 * (lo + hi);
    const double f = poly_eval(p, n, x);
    if (f == 0.0 || hi - lo <= 4e-16 * (1.0 + std::abs(x))) return x;
    if ((f > 0.0) == (f_lo > 0.0)) {
      lo = x;
      f_lo = f;
      if (side == -1) f_hi *= 0.5;
      side = -1;
    } else {
      hi = x;
      f_hi = f;
      if (side == 1) f_lo *= 0.5;
      side = 1;
    }
    if (hi - lo <= rtol * (1.0 + std::abs(x))) return x;
  }
  return x;
}

}  // namespace

int real_roots(const double* p, int n, double* roots, int capacity) {
  double scale = 0.0;
  for (int i = 0; i < n; ++i) scale = std::max(scale, std::abs(p[i]));
  while (n > 1 && std::abs(p[n - 1]) <= 1e-14 * scale) --n;  // roots at infinity
  if (n < 2 || !(scale > 0.0)) return 0;
  const int deg = n - 1;
  // derivatives[k] = p^(k) / scale, of degree deg - k.
  double derivatives[kMaxCoefficients][kMaxCoefficients] = {};
  for (int i = 0; i < n; ++i) derivatives[0][i] = p[i] / scale;
  for (int k = 1; k < deg; ++k)
    for (int i = 0; i < deg - k + 1; ++i) derivatives[k][i] = (i + 1) * derivatives[k - 1][i + 1];
  // Fujiwara's bound on the moduli of the roots: 2 max |a_(deg-j) / a_deg|^(1/j), the last
  // term halved; much tighter than Cauchy's for a small leading coefficient.
  double bound = 0.0;
  const double lead = derivatives[0][deg];
  for (int j = 1; j <= deg; ++j) {
    double ratio = std::abs(derivatives[0][deg - j] / lead);
    if (j == deg) ratio *= 0.5;
    bound = std::max(bound, std::pow(ratio, 1.0 / j));
  }
  bound = 2.01 * bound + 1e-300;
  double points[kMaxCoefficients + 1];
  double found[kMaxCoefficients];
  int count = 0;
  // The root of the linear p^(deg - 1).
  const double* line = derivatives[deg - 1];
  if (std::abs(-line[0] / line[1]) < bound) {
    found[0] = -line[0] / line[1];
    count = 1;
  }
  for (int k = deg - 2; k >= 0; --k) {
    const double* q = derivatives[k];
    const int size = deg - k + 1;
    points[0] = -bound;
    for (int i = 0; i < count; ++i) points[i + 1] = found[i];
    points[count + 1] = bound;
    int new_count = 0;
    double f_a = poly_eval(q, size, points[0]);
    for (int i = 0; i < count + 1; ++i) {
      const double a = points[i], b = points[i + 1];
      const double f_b = poly_eval(q, size, b);
      if (f_b == 0.0) {
        if (b < bound) found[new_count++] = b;
      } else if (f_a != 0.0 && (f_a > 0.0) != (f_b > 0.0) && b > a) {
        found[new_count++] = refine_root(q, size, a, b, f_a, f_b, k == 0 ? 1e-15 : 1e-10);
      }
      f_a = f_b;
    }
    count = new_count;
  }
  const int total = std::min(count, capacity);
  for (int i = 0; i < total; ++i) roots[i] = found[i];
  return total;
}

}  // namespace camgeo::epipolar

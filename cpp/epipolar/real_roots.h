// Real roots of a polynomial of small degree, by descending derivatives (used by the
// 5-point solver on Nister's degree-10 polynomial).
//
// The roots of p^(k+1) split the line into intervals where p^(k) is monotonic, so that
// each holds at most one root of p^(k), found by Illinois regula falsi where the sign
// changes; every derivative's roots lie within Fujiwara's bound on p's (Gauss-Lucas).
// The derivatives' roots, which only bracket, to 1e-10 relative; p's to 1e-15. Roots of
// even multiplicity (no sign change) are missed: a perturbation of the data would make
// them complex anyway. A leading coefficient below 1e-14 of the largest is dropped (a
// root at infinity).
//
// Preconditions: p (n,) ascending coefficients, n <= kMaxCoefficients.
#pragma once

namespace camgeo::epipolar {

constexpr int kMaxCoefficients = 16;

// Writes the real roots of p[:n] in increasing order into roots (at most capacity of them);
// returns their count.
int real_roots(const double* p, int n, double* roots, int capacity);

// p[:n] (ascending) at x, Horner.
inline double poly_eval(const double* p, int n, double x) {
  double value = 0.0;
  for (int i = n - 1; i >= 0; --i) value = value * x + p[i];
  return value;
}

}  // namespace camgeo::epipolar

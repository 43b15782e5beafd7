#include "epipolar/relpose_5pt.h"

#include <algorithm>
#include <cmath>

#include "epipolar/real_roots.h"
#include "epipolar/small_linalg.h"

namespace camgeo::epipolar {

namespace {

constexpr double kRankRtol = 1e-10;
constexpr double kSolveRtol = 1e8;  // relpose_5pt._batched_solve's bound on the reduced rows

// Products of the polynomials of camgeo.epipolar.solvers._poly: linear (x, y, z, 1) x linear
// -> quadratic index (of MONOMIALS[10:]), quadratic x linear -> cubic index (of MONOMIALS).
constexpr int kLinLin[4][4] = {{0, 1, 3, 6}, {1, 2, 4, 7}, {3, 4, 5, 8}, {6, 7, 8, 9}};
constexpr int kQuadLin[10][4] = {{0, 1, 4, 10},   {1, 2, 5, 11},   {2, 3, 6, 12},
                                 {4, 5, 7, 13},   {5, 6, 8, 14},   {7, 8, 9, 15},
                                 {10, 11, 13, 16}, {11, 12, 14, 17}, {13, 14, 15, 18},
                                 {16, 17, 18, 19}};
// Nister's monomial order (x^3, y^3, x^2 y, x y^2, x^2 z, x^2, y^2 z, y^2, x y z, x y | x z^2,
// x z, x, y z^2, y z, y, z^3, z^2, z, 1) as columns of MONOMIALS: the first ten are
// eliminated, the last ten are x, y, 1 times polynomials in z.
constexpr int kNisterOrder[20] = {0, 3,  1, 2,  4, 10, 6,  12, 5,  11,
                                  7, 13, 16, 8, 14, 17, 9, 15, 18, 19};

// out += sign * a * b for linear polynomials a, b (4,) into a quadratic (10,).
inline void mul_lin_lin(const double* a, const double* b, double* out, double sign) {
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) out[kLinLin[i][j]] += sign * a[i] * b[j];
}

// out += sign * a * b for a quadratic a (10,) and a linear b (4,) into a cubic (20,).
inline void mul_quad_lin(const double* a, const double* b, double* out, double sign) {
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 4; ++j) out[kQuadLin[i][j]] += sign * a[i] * b[j];
}

// The 10 x 20 constraints of relpose_5pt._constraints for e (3, 3, 4).
void five_point_constraints(const double (&e)[3][3][4], double (&out)[10][20]) {
  double eet[3][3][10] = {};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) mul_lin_lin(e[i][k], e[j][k], eet[i][j], 1.0);
  double trace[10];
  for (int t = 0; t < 10; ++t) trace[t] = eet[0][0][t] + eet[1][1][t] + eet[2][2][t];
  for (auto& row : out) std::fill(row, row + 20, 0.0);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double* row = out[1 + 3 * i + j];
      for (int k = 0; k < 3; ++k) mul_quad_lin(eet[i][k], e[k][j], row, 1.0);
      mul_quad_lin(trace, e[i][j], row, -0.5);
    }
  }
  double cof[3][10] = {};
  mul_lin_lin(e[1][1], e[2][2], cof[0], 1.0);
  mul_lin_lin(e[1][2], e[2][1], cof[0], -1.0);
  mul_lin_lin(e[1][2], e[2][0], cof[1], 1.0);
  mul_lin_lin(e[1][0], e[2][2], cof[1], -1.0);
  mul_lin_lin(e[1][0], e[2][1], cof[2], 1.0);
  mul_lin_lin(e[1][1], e[2][0], cof[2], -1.0);
  for (int j = 0; j < 3; ++j) mul_quad_lin(cof[j], e[0][j], out[0], 1.0);
}

// Reduce m[:10, :10] to the identity (partial pivoting), the rows of m along; false for a
// (numerically) singular block.
bool gauss_jordan(double (&m)[10][20]) {
  constexpr int rows = 10, cols = 20;
  double first = 0.0;
  for (int k = 0; k < rows; ++k) {
    int p = k;
    for (int i = k + 1; i < rows; ++i) {
      if (std::abs(m[i][k]) > std::abs(m[p][k])) p = i;
    }
    if (k == 0) first = std::abs(m[p][k]);
    if (!(std::abs(m[p][k]) > 1e-14 * first) || !(first > 0.0)) return false;
    if (p != k) {
      for (int j = 0; j < cols; ++j) std::swap(m[k][j], m[p][j]);
    }
    const double inv = 1.0 / m[k][k];
    for (int j = 0; j < cols; ++j) m[k][j] *= inv;
    for (int i = 0; i < rows; ++i) {
      if (i == k) continue;
      const double f = m[i][k];
      if (f != 0.0) {
        for (int j = 0; j < cols; ++j) m[i][j] -= f * m[k][j];
      }
    }
  }
  return true;
}

// out[:na + nb - 1] = a[:na] * b[:nb] (ascending coefficients).
inline void poly_mul(const double* a, int na, const double* b, int nb, double* out) {
  for (int i = 0; i < na + nb - 1; ++i) out[i] = 0.0;
  for (int i = 0; i < na; ++i)
    for (int j = 0; j < nb; ++j) out[i + j] += a[i] * b[j];
}

// out = a - z b (ascending; out has max(na, nb + 1) entries).
inline void minus_z_times(const double* a, int na, const double* b, int nb, double* out) {
  const int size = std::max(na, nb + 1);
  for (int i = 0; i < size; ++i)
    out[i] = (i < na ? a[i] : 0.0) - ((1 <= i && i <= nb) ? b[i - 1] : 0.0);
}

// The number of coefficients in z of column col of B(z): 5 for the constant column.
inline int column_size(int col) { return col == 2 ? 5 : 4; }

// e (3, 3, 4), B(z) (3, 3, 5) and det B (11,) of one sample (5, 3) of rays; false for a
// degenerate sample (rank-deficient system, singular elimination).
bool nister_polynomial(const double* rays1, const double* rays2, const double* mix,
                       double (&e)[3][3][4], double (&b)[3][3][5], double* poly) {
  double system[5][9];
  double null[4 * 9];
  for (int i = 0; i < 5; ++i) {
    const double* r1 = rays1 + 3 * i;
    const double* r2 = rays2 + 3 * i;
    double n1 = std::sqrt(r1[0] * r1[0] + r1[1] * r1[1] + r1[2] * r1[2]);
    double n2 = std::sqrt(r2[0] * r2[0] + r2[1] * r2[1] + r2[2] * r2[2]);
    n1 = n1 > 1e-300 ? n1 : 1e-300;
    n2 = n2 > 1e-300 ? n2 : 1e-300;
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 3; ++c) system[i][3 * a + c] = (r2[a] / n2) * (r1[c] / n1);
  }
  if (!null_space<5, 9>(system, kRankRtol, null)) return false;
  // Orthonormalize (modified Gram-Schmidt), then mix as the reference mixes its basis.
  for (int q = 0; q < 4; ++q) {
    double* nq = null + 9 * q;
    for (int p = 0; p < q; ++p) {
      const double* np_ = null + 9 * p;
      double dot = 0.0;
      for (int j = 0; j < 9; ++j) dot += nq[j] * np_[j];
      for (int j = 0; j < 9; ++j) nq[j] -= dot * np_[j];
    }
    double norm = 0.0;
    for (int j = 0; j < 9; ++j) norm += nq[j] * nq[j];
    norm = std::sqrt(norm);
    for (int j = 0; j < 9; ++j) nq[j] /= norm;
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      for (int q = 0; q < 4; ++q) {
        double total = 0.0;
        for (int p = 0; p < 4; ++p) total += mix[4 * q + p] * null[9 * p + 3 * i + j];
        e[i][j][q] = total;
      }
    }
  }
  double constraints[10][20];
  five_point_constraints(e, constraints);
  double m[10][20];
  double lead_scale = 0.0, rest_scale = 0.0;
  for (int i = 0; i < 10; ++i) {
    for (int j = 0; j < 20; ++j) {
      const double v = constraints[i][kNisterOrder[j]];
      m[i][j] = v;
      if (j < 10) {
        lead_scale = std::max(lead_scale, std::abs(v));
      } else {
        rest_scale = std::max(rest_scale, std::abs(v));
      }
    }
  }
  if (!gauss_jordan(m)) return false;
  double size = 0.0;
  for (int i = 0; i < 10; ++i) {
    for (int j = 10; j < 20; ++j) {
      const double v = m[i][j];
      if (!std::isfinite(v)) return false;
      size = std::max(size, std::abs(v));
    }
  }
  if (!(size > 0.0) || !(size < kSolveRtol * std::max(rest_scale / lead_scale, 1e-300)))
    return false;
  // B(z): k = <e> - z <f>, l = <g> - z <h>, m = <i> - z <j> (reduced rows 4..9); each
  // reduced row's x, y and 1 coefficients as polynomials in z (ascending).
  for (int t = 0; t < 3; ++t) {
    const double* ra = m[4 + 2 * t] + 10;
    const double* rb = m[5 + 2 * t] + 10;
    const double ax[3] = {ra[2], ra[1], ra[0]}, ay[3] = {ra[5], ra[4], ra[3]};
    const double ac[4] = {ra[9], ra[8], ra[7], ra[6]};
    const double bx[3] = {rb[2], rb[1], rb[0]}, by[3] = {rb[5], rb[4], rb[3]};
    const double bc[4] = {rb[9], rb[8], rb[7], rb[6]};
    std::fill(b[t][0], b[t][0] + 5, 0.0);
    std::fill(b[t][1], b[t][1] + 5, 0.0);
    minus_z_times(ax, 3, bx, 3, b[t][0]);
    minus_z_times(ay, 3, by, 3, b[t][1]);
    minus_z_times(ac, 4, bc, 4, b[t][2]);
  }
  // det B = sum over columns of b[0, col] times its cofactor.
  double tmp1[11], tmp2[11], minor[11];
  std::fill(poly, poly + 11, 0.0);
  for (int col = 0; col < 3; ++col) {
    const int c1 = (col + 1) % 3, c2 = (col + 2) % 3;
    const int n_c1 = column_size(c1), n_c2 = column_size(c2);
    poly_mul(b[1][c1], n_c1, b[2][c2], n_c2, tmp1);
    poly_mul(b[1][c2], n_c2, b[2][c1], n_c1, tmp2);
    const int n_minor = n_c1 + n_c2 - 1;
    for (int i = 0; i < n_minor; ++i) minor[i] = tmp1[i] - tmp2[i];
    const int n_col = column_size(col);
    poly_mul(b[0][col], n_col, minor, n_minor, tmp1);
    for (int i = 0; i < n_col + n_minor - 1; ++i) poly[i] += tmp1[i];
  }
  return true;
}

}  // namespace

void relpose_5pt_batch(const double* rays1, const double* rays2, std::int64_t num_samples,
                       const double* mix, double* out, std::int64_t* counts) {
  double e[3][3][4];
  double b[3][3][5] = {};
  double poly[11];
  double roots[kMax5ptSolutions];
  double bz[3][3];
  for (std::int64_t k = 0; k < num_samples; ++k) {
    counts[k] = 0;
    double* slots = out + 90 * k;
    std::fill(slots, slots + 90, 0.0);
    if (!nister_polynomial(rays1 + 15 * k, rays2 + 15 * k, mix, e, b, poly)) continue;
    const int num = real_roots(poly, 11, roots, kMax5ptSolutions);
    for (int t = 0; t < num; ++t) {
      const double z = roots[t];
      for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 3; ++col) bz[row][col] = poly_eval(b[row][col], column_size(col), z);
      double best = 0.0, vx = 0.0, vy = 0.0, vw = 0.0;
      for (int pair = 0; pair < 3; ++pair) {
        const int i = (pair + 1) % 3, j = (pair + 2) % 3;
        const double cx = bz[i][1] * bz[j][2] - bz[i][2] * bz[j][1];
        const double cy = bz[i][2] * bz[j][0] - bz[i][0] * bz[j][2];
        const double cw = bz[i][0] * bz[j][1] - bz[i][1] * bz[j][0];
        if (std::abs(cw) > best) {
          best = std::abs(cw);
          vx = cx;
          vy = cy;
          vw = cw;
        }
      }
      if (!(best > 0.0)) continue;
      const double x = vx / vw, y = vy / vw;
      double* slot = slots + 9 * counts[k];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          slot[3 * i + j] = x * e[i][j][0] + y * e[i][j][1] + z * e[i][j][2] + e[i][j][3];
      if (scale_to_unit(slot)) counts[k] += 1;
    }
  }
}

}  // namespace camgeo::epipolar

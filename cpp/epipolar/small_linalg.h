// Small dense linear algebra shared by the two-view kernels (header only, no allocation).
//
// - null_space: the null space of an R x C system (R < C) by Gaussian elimination with
//   full pivoting; null_space_rows: row pivoting only, falling back to full pivoting where
//   a pivot drops below 1e-2 of the largest so far (twice as fast on the 7 x 9 epipolar
//   systems, the accuracy of full pivoting on the ill-conditioned orders).
// - det3, adjugate3, trace_product, matmul3: 3 x 3 helpers on row-major double[9].
// - jacobi_eigh: the eigen-decomposition of a small symmetric matrix by cyclic Jacobi
//   (ascending values, vectors by columns, as numpy.linalg.eigh gives them to rounding).
// - cholesky_solve: x = -A^-1 b for a symmetric positive definite A.
// The same steps, in the same order, as the numba kernels they replace.
#pragma once

#include <cmath>
#include <cstdint>
#include <utility>

namespace camgeo::epipolar {

// The C - R null vectors of an upper-triangular a[:R, :R] (the free columns after it): a 1
// in one free coordinate, 0 in the others, back-substituted; column j of a is coordinate
// perm[j] of the vectors, written to basis[q * C + perm[j]].
template <int R, int C>
inline void back_substitute(const double (&a)[R][C], const int* perm, double* basis) {
  double x[C];
  for (int q = 0; q < C - R; ++q) {
    for (int j = R; j < C; ++j) x[j] = 0.0;
    x[R + q] = 1.0;
    for (int i = R - 1; i >= 0; --i) {
      double total = a[i][R + q];
      for (int j = i + 1; j < R; ++j) total += a[i][j] * x[j];
      x[i] = -total / a[i][i];
    }
    for (int j = 0; j < C; ++j) basis[q * C + perm[j]] = x[j];
  }
}

// Null space of a[:R, :C] by Gaussian elimination with full pivoting; a is overwritten.
// Writes the C - R vectors with a 1 in one free coordinate and 0 in the others into
// basis[q * C + j]; false when a pivot falls below rtol times the first (largest) one.
template <int R, int C>
inline bool null_space(double (&a)[R][C], double rtol, double* basis) {
  int perm[C];
  for (int j = 0; j < C; ++j) perm[j] = j;
  double first = 0.0;
  for (int k = 0; k < R; ++k) {
    double best = -1.0;
    int bi = k, bj = k;
    for (int i = k; i < R; ++i) {
      for (int j = k; j < C; ++j) {
        const double v = std::abs(a[i][j]);
        if (v > best) {
          best = v;
          bi = i;
          bj = j;
        }
      }
    }
    if (k == 0) first = best;
    if (!(best > rtol * first) || !(best > 0.0)) return false;
    if (bi != k) {
      for (int j = k; j < C; ++j) std::swap(a[k][j], a[bi][j]);
    }
    if (bj != k) {
      for (int i = 0; i < R; ++i) std::swap(a[i][k], a[i][bj]);
      std::swap(perm[k], perm[bj]);
    }
    const double inv = 1.0 / a[k][k];
    for (int i = k + 1; i < R; ++i) {
      const double f = a[i][k] * inv;
      if (f != 0.0) {
        for (int j = k + 1; j < C; ++j) a[i][j] -= f * a[k][j];
      }
    }
  }
  back_substitute<R, C>(a, perm, basis);
  return true;
}

// null_space with row pivoting only (columns in order), falling back to full pivoting
// (from a copy of a) when a pivot is below 1e-2 of the largest so far.
template <int R, int C>
inline bool null_space_rows(double (&a)[R][C], double rtol, double* basis) {
  double saved[R][C];
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < C; ++j) saved[i][j] = a[i][j];
  double largest = 0.0;
  for (int k = 0; k < R; ++k) {
    int p = k;
    for (int i = k + 1; i < R; ++i) {
      if (std::abs(a[i][k]) > std::abs(a[p][k])) p = i;
    }
    const double pivot = std::abs(a[p][k]);
    largest = largest > pivot ? largest : pivot;
    if (!(pivot > 1e-2 * largest)) return null_space<R, C>(saved, rtol, basis);
    if (p != k) {
      for (int j = k; j < C; ++j) std::swap(a[k][j], a[p][j]);
    }
    const double inv = 1.0 / a[k][k];
    for (int i = k + 1; i < R; ++i) {
      const double f = a[i][k] * inv;
      if (f != 0.0) {
        for (int j = k + 1; j < C; ++j) a[i][j] -= f * a[k][j];
      }
    }
  }
  int order[C];
  for (int j = 0; j < C; ++j) order[j] = j;
  back_substitute<R, C>(a, order, basis);
  return true;
}

// Scales the 9 entries of slot to unit norm; false (slot zeroed) where the norm is 0 or not
// finite.
inline bool scale_to_unit(double* slot) {
  double norm = 0.0;
  for (int i = 0; i < 9; ++i) norm += slot[i] * slot[i];
  if (!(norm > 0.0) || !std::isfinite(norm)) {
    for (int i = 0; i < 9; ++i) slot[i] = 0.0;
    return false;
  }
  const double inv = 1.0 / std::sqrt(norm);
  for (int i = 0; i < 9; ++i) slot[i] *= inv;
  return true;
}

// Row-major 3 x 3 matrices: m[3 * i + j].
inline double det3(const double* m) {
  return m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
         m[2] * (m[3] * m[7] - m[4] * m[6]);
}

inline void adjugate3(const double* m, double* out) {
  out[0] = m[4] * m[8] - m[5] * m[7];
  out[1] = m[2] * m[7] - m[1] * m[8];
  out[2] = m[1] * m[5] - m[2] * m[4];
  out[3] = m[5] * m[6] - m[3] * m[8];
  out[4] = m[0] * m[8] - m[2] * m[6];
  out[5] = m[2] * m[3] - m[0] * m[5];
  out[6] = m[3] * m[7] - m[4] * m[6];
  out[7] = m[1] * m[6] - m[0] * m[7];
  out[8] = m[0] * m[4] - m[1] * m[3];
}

// trace(a b) of 3 x 3 matrices.
inline double trace_product(const double* a, const double* b) {
  double total = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) total += a[3 * i + j] * b[3 * j + i];
  return total;
}

inline void matmul3(const double* a, const double* b, double* out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
}

// Eigen-decomposition of a symmetric a (n x n, row-major, overwritten) by cyclic Jacobi:
// values (n,) ascending, vectors (n x n, row-major) by columns; n <= 9.
inline void jacobi_eigh(double* a, int n, double* values, double* vectors) {
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) vectors[i * n + j] = i == j ? 1.0 : 0.0;
  for (int sweep = 0; sweep < 50; ++sweep) {
    double off = 0.0;
    double total = 0.0;
    for (int i = 0; i < n; ++i) {
      total += a[i * n + i] * a[i * n + i];
      for (int j = i + 1; j < n; ++j) off += a[i * n + j] * a[i * n + j];
    }
    if (off <= 1e-32 * total) break;
    for (int p = 0; p < n - 1; ++p) {
      for (int q = p + 1; q < n; ++q) {
        const double apq = a[p * n + q];
        if (apq == 0.0) continue;
        const double theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
        const double t =
            std::copysign(1.0, theta) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0);
        const double s = t * c;
        for (int k = 0; k < n; ++k) {
          const double akp = a[k * n + p], akq = a[k * n + q];
          a[k * n + p] = c * akp - s * akq;
          a[k * n + q] = s * akp + c * akq;
        }
        for (int k = 0; k < n; ++k) {
          const double apk = a[p * n + k], aqk = a[q * n + k];
          a[p * n + k] = c * apk - s * aqk;
          a[q * n + k] = s * apk + c * aqk;
        }
        for (int k = 0; k < n; ++k) {
          const double vkp = vectors[k * n + p], vkq = vectors[k * n + q];
          vectors[k * n + p] = c * vkp - s * vkq;
          vectors[k * n + q] = s * vkp + c * vkq;
        }
      }
    }
  }
  for (int i = 0; i < n; ++i) values[i] = a[i * n + i];
  for (int i = 1; i < n; ++i) {  // insertion sort of n <= 9 pairs
    int j = i;
    while (j > 0 && values[j - 1] > values[j]) {
      std::swap(values[j - 1], values[j]);
      for (int k = 0; k < n; ++k) std::swap(vectors[k * n + j - 1], vectors[k * n + j]);
      --j;
    }
  }
}

// x = -A^-1 b for a symmetric positive definite A (n x n row-major, overwritten by its
// Cholesky factor); false when A is not positive definite (numerically).
inline bool cholesky_solve(double* a, int n, const double* b, double* x) {
  for (int j = 0; j < n; ++j) {
    double d = a[j * n + j];
    for (int k = 0; k < j; ++k) d -= a[j * n + k] * a[j * n + k];
    if (!(d > 0.0)) return false;
    d = std::sqrt(d);
    a[j * n + j] = d;
    for (int i = j + 1; i < n; ++i) {
      double v = a[i * n + j];
      for (int k = 0; k < j; ++k) v -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = v / d;
    }
  }
  for (int i = 0; i < n; ++i) {
    double v = -b[i];
    for (int k = 0; k < i; ++k) v -= a[i * n + k] * x[k];
    x[i] = v / a[i * n + i];
  }
  for (int i = n - 1; i >= 0; --i) {
    double v = x[i];
    for (int k = i + 1; k < n; ++k) v -= a[k * n + i] * x[k];
    x[i] = v / a[i * n + i];
  }
  return true;
}

}  // namespace camgeo::epipolar

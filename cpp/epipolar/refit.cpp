#include "epipolar/refit.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <utility>
#include <vector>

#include "epipolar/small_linalg.h"
#include "epipolar/tolerances.h"

namespace camgeo::epipolar {

namespace {

struct Hartley {
  double cx, cy, spread, largest, scale;  // scale = sqrt(2) / spread (1 where spread is 0)
};

// Centroid, mean distance to it and largest |coordinate| of points[indices].
Hartley hartley_subset(const double* points, const std::int64_t* indices, std::int64_t n) {
  double cx = 0.0, cy = 0.0, largest = 0.0;
  for (std::int64_t k = 0; k < n; ++k) {
    const std::int64_t idx = indices[k];
    cx += points[2 * idx];
    cy += points[2 * idx + 1];
    largest = std::max(largest, std::max(std::abs(points[2 * idx]), std::abs(points[2 * idx + 1])));
  }
  cx /= static_cast<double>(n);
  cy /= static_cast<double>(n);
  double spread = 0.0;
  for (std::int64_t k = 0; k < n; ++k) {
    const std::int64_t idx = indices[k];
    const double dx = points[2 * idx] - cx, dy = points[2 * idx + 1] - cy;
    spread += std::sqrt(dx * dx + dy * dy);
  }
  spread /= static_cast<double>(n);
  return {cx, cy, spread, largest, std::sqrt(2.0) / (spread > 0.0 ? spread : 1.0)};
}

// The upper triangle of normal += row row^T.
inline void accumulate_normal(const double* row, double* normal) {
  for (int i = 0; i < 9; ++i) {
    const double ri = row[i];
    for (int j = i; j < 9; ++j) normal[9 * i + j] += ri * row[j];
  }
}

inline void symmetrize(double* normal) {
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < i; ++j) normal[9 * i + j] = normal[9 * j + i];
}

// The 9 x 9 normal matrix (symmetric) of the rows that add_rows(x1, y1, x2, y2, row, normal)
// accumulates for each pair, on Hartley-normalized coordinates; the two normalizations.
template <typename AddRows>
std::pair<Hartley, Hartley> normal_matrix(const double* pixels1, const double* pixels2,
                                          const std::int64_t* indices, std::int64_t n,
                                          double* normal, AddRows add_rows) {
  const Hartley h1 = hartley_subset(pixels1, indices, n);
  const Hartley h2 = hartley_subset(pixels2, indices, n);
  std::fill(normal, normal + 81, 0.0);
  double row[9];
  for (std::int64_t k = 0; k < n; ++k) {
    const std::int64_t idx = indices[k];
    add_rows((pixels1[2 * idx] - h1.cx) * h1.scale, (pixels1[2 * idx + 1] - h1.cy) * h1.scale,
             (pixels2[2 * idx] - h2.cx) * h2.scale, (pixels2[2 * idx + 1] - h2.cy) * h2.scale,
             row, normal);
  }
  symmetrize(normal);
  return {h1, h2};
}

// The DLT's 9 x 9 normal matrix (symmetric) on Hartley-normalized coordinates, and the two
// normalizations. Each pair adds the rows a = (-x, -y, -1, 0, 0, 0, u x, u y, u) and
// b = (0, 0, 0, -x, -y, -1, v x, v y, v); of the 45 upper entries only 30 sums are
// distinct: the x-y block of b repeats that of a, and the 15 entries where a or b is zero
// get nothing. Each sum adds the same products in the same order as the full a a^T + b b^T
// would (zero products leave a sum unchanged), so the matrix is the same to the bit.
std::pair<Hartley, Hartley> homography_normal(const double* pixels1, const double* pixels2,
                                              const std::int64_t* indices, std::int64_t n,
                                              double* normal) {
  const Hartley h1 = hartley_subset(pixels1, indices, n);
  const Hartley h2 = hartley_subset(pixels2, indices, n);
  // xy: a[i] a[j], i <= j < 3; ua: a[i] a[6 + j]; vb: b[3 + i] b[6 + j]; uv: the lower
  // right block a[6 + i] a[6 + j] + b[6 + i] b[6 + j], i <= j (both row-major).
  double xy[6] = {}, ua[9] = {}, vb[9] = {}, uv[6] = {};
  for (std::int64_t k = 0; k < n; ++k) {
    const std::int64_t idx = indices[k];
    const double x = (pixels1[2 * idx] - h1.cx) * h1.scale;
    const double y = (pixels1[2 * idx + 1] - h1.cy) * h1.scale;
    const double u = (pixels2[2 * idx] - h2.cx) * h2.scale;
    const double v = (pixels2[2 * idx + 1] - h2.cy) * h2.scale;
    const double p[3] = {-x, -y, -1.0};
    const double a[3] = {u * x, u * y, u};
    const double b[3] = {v * x, v * y, v};
    xy[0] += p[0] * p[0], xy[1] += p[0] * p[1], xy[2] += p[0] * p[2];
    xy[3] += p[1] * p[1], xy[4] += p[1] * p[2], xy[5] += p[2] * p[2];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        ua[3 * i + j] += p[i] * a[j];
        vb[3 * i + j] += p[i] * b[j];
      }
    }
    int e = 0;
    for (int i = 0; i < 3; ++i) {
      for (int j = i; j < 3; ++j, ++e) {
        uv[e] += a[i] * a[j];
        uv[e] += b[i] * b[j];
      }
    }
  }
  std::fill(normal, normal + 81, 0.0);
  int e = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j, ++e) {
      normal[9 * i + j] = xy[e];
      normal[9 * (3 + i) + 3 + j] = xy[e];
      normal[9 * (6 + i) + 6 + j] = uv[e];
    }
    for (int j = 0; j < 3; ++j) {
      normal[9 * i + 6 + j] = ua[3 * i + j];
      normal[9 * (3 + i) + 6 + j] = vb[3 * i + j];
    }
  }
  symmetrize(normal);
  return {h1, h2};
}

}  // namespace

bool fundamental_refit(const double* pixels1, const double* pixels2,
                       const std::int64_t* indices, std::int64_t num_indices, double rtol,
                       double* out) {
  double normal[81];
  const auto [h1, h2] = normal_matrix(pixels1, pixels2, indices, num_indices, normal,
                                      [](double x1, double y1, double x2, double y2, double* row,
                                         double* normal_) {
                                        row[0] = x2 * x1, row[1] = x2 * y1, row[2] = x2;
                                        row[3] = y2 * x1, row[4] = y2 * y1, row[5] = y2;
                                        row[6] = x1, row[7] = y1, row[8] = 1.0;
                                        accumulate_normal(row, normal_);
                                      });
  const double s1 = h1.scale, s2 = h2.scale;
  const double t1[9] = {s1, 0.0, -h1.cx * s1, 0.0, s1, -h1.cy * s1, 0.0, 0.0, 1.0};
  const double t2[9] = {s2, 0.0, -h2.cx * s2, 0.0, s2, -h2.cy * s2, 0.0, 0.0, 1.0};
  double values[9], vectors[81];
  jacobi_eigh(normal, 9, values, vectors);
  const double sv1 = std::sqrt(std::max(values[1], 0.0));
  const double sv_top = std::sqrt(std::max(values[8], 0.0));
  const bool valid = std::isfinite(sv1) && std::isfinite(sv_top) && sv1 > rtol * sv_top;
  double f[9];
  for (int i = 0; i < 9; ++i) f[i] = vectors[9 * i];
  double ftf[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      ftf[3 * i + j] = f[i] * f[j] + f[3 + i] * f[3 + j] + f[6 + i] * f[6 + j];
  double values3[3], vectors3[9];
  jacobi_eigh(ftf, 3, values3, vectors3);
  double rank2[9];
  for (int i = 0; i < 3; ++i) {
    const double fv = f[3 * i] * vectors3[0] + f[3 * i + 1] * vectors3[3] + f[3 * i + 2] * vectors3[6];
    for (int j = 0; j < 3; ++j) rank2[3 * i + j] = f[3 * i + j] - fv * vectors3[3 * j];
  }
  double tmp[9];
  matmul3(rank2, t1, tmp);
  double norm = 0.0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double v = t2[i] * tmp[j] + t2[3 + i] * tmp[3 + j] + t2[6 + i] * tmp[6 + j];
      out[3 * i + j] = v;
      norm += v * v;
    }
  }
  norm = std::sqrt(norm);
  if (norm > 0.0) {
    for (int i = 0; i < 9; ++i) out[i] /= norm;
  }
  return valid;
}

bool homography_refit(const double* pixels1, const double* pixels2,
                      const std::int64_t* indices, std::int64_t num_indices, double* out) {
  double normal[81];
  const auto [h1, h2] = homography_normal(pixels1, pixels2, indices, num_indices, normal);
  const double s1 = h1.scale, s2 = h2.scale;
  double values[9], vectors[81];
  jacobi_eigh(normal, 9, values, vectors);
  const double sv1 = std::sqrt(std::max(values[1], 0.0));
  const double sv_top = std::sqrt(std::max(values[8], 0.0));
  double hn[9];
  for (int i = 0; i < 9; ++i) hn[i] = vectors[9 * i];
  bool valid = h1.spread > kHomographyRtol * h1.largest && h2.spread > kHomographyRtol * h2.largest;
  valid = valid && std::isfinite(sv1) && std::isfinite(sv_top) && sv1 > kHomographyRtol * sv_top;
  valid = valid && std::abs(det3(hn)) > kHomographyRtol / std::sqrt(27.0);
  // H = T_dst^-1 Hn T_src.
  double tmp[9];
  for (int i = 0; i < 3; ++i) {
    tmp[3 * i] = hn[3 * i] * s1;
    tmp[3 * i + 1] = hn[3 * i + 1] * s1;
    tmp[3 * i + 2] = hn[3 * i + 2] - s1 * (hn[3 * i] * h1.cx + hn[3 * i + 1] * h1.cy);
  }
  for (int j = 0; j < 3; ++j) {
    out[j] = tmp[j] / s2 + h2.cx * tmp[6 + j];
    out[3 + j] = tmp[3 + j] / s2 + h2.cy * tmp[6 + j];
    out[6 + j] = tmp[6 + j];
  }
  double norm = 0.0;
  for (int i = 0; i < 9; ++i) norm += out[i] * out[i];
  norm = std::sqrt(norm);
  const double h22 = out[8];
  const double div = std::abs(h22) > kHomographyRtol * norm ? h22 : std::copysign(norm, h22);
  for (int i = 0; i < 9; ++i) out[i] /= div;
  return valid;
}

void hartley_normalize(const double* points, std::int64_t n, double* normalized, double* t) {
  std::vector<std::int64_t> all(n);
  std::iota(all.begin(), all.end(), std::int64_t{0});
  const Hartley h = hartley_subset(points, all.data(), n);
  for (std::int64_t i = 0; i < n; ++i) {
    normalized[2 * i] = (points[2 * i] - h.cx) * h.scale;
    normalized[2 * i + 1] = (points[2 * i + 1] - h.cy) * h.scale;
  }
  const double matrix[9] = {h.scale, 0.0, -h.cx * h.scale, 0.0, h.scale, -h.cy * h.scale,
                            0.0,     0.0, 1.0};
  std::copy(matrix, matrix + 9, t);
}

void symmetric_eigh(const double* a, int n, double* values, double* vectors) {
  double copy[81];
  std::copy(a, a + n * n, copy);
  jacobi_eigh(copy, n, values, vectors);
}

}  // namespace camgeo::epipolar

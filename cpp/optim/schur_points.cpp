#include "optim/schur_points.h"

#include <atomic>
#include <cmath>
#include <vector>

#include "common/parallel.h"

namespace camgeo {

namespace {
// Points per thread at least: a 3 x 3 inversion or back-substitution costs ~50 ns.
constexpr std::int64_t kMinPoints = 4096;
}  // namespace

bool invert_point_blocks(const double* c_blocks, std::int64_t n, std::int64_t d,
                         double* inverse, double* lower_inverse) {
  std::atomic<bool> ok{true};
  parallel_for(n, kMinPoints, [&](std::int64_t begin, std::int64_t end) {
    std::vector<double> lower(static_cast<std::size_t>(d * d), 0.0);
    std::vector<double> y(static_cast<std::size_t>(d), 0.0);
    for (std::int64_t j = begin; j < end; ++j) {
      const double* c = c_blocks + j * d * d;
      for (std::int64_t p = 0; p < d; ++p) {
        for (std::int64_t q = 0; q <= p; ++q) {
          double total = c[p * d + q];
          for (std::int64_t k = 0; k < q; ++k) total -= lower[p * d + k] * lower[q * d + k];
          if (p == q) {
            if (!(total > 0.0)) {
              ok.store(false, std::memory_order_relaxed);
              return;
            }
            lower[p * d + p] = std::sqrt(total);
          } else {
            lower[p * d + q] = total / lower[q * d + q];
          }
        }
      }
      // inverse = L^-T L^-1, column by column of the identity.
      double* out = inverse + j * d * d;
      double* li = lower_inverse + j * d * d;
      for (std::int64_t col = 0; col < d; ++col) {
        for (std::int64_t p = 0; p < d; ++p) {
          double total = p == col ? 1.0 : 0.0;
          for (std::int64_t k = 0; k < p; ++k) total -= lower[p * d + k] * y[k];
          y[p] = total / lower[p * d + p];
          li[p * d + col] = y[p];
        }
        for (std::int64_t p = d - 1; p >= 0; --p) {
          double total = y[p];
          for (std::int64_t k = p + 1; k < d; ++k) total -= lower[k * d + p] * out[k * d + col];
          out[p * d + col] = total / lower[p * d + p];
        }
      }
    }
  });
  return ok.load();
}

void gather_rows(const std::int64_t* row_ptr, const std::int64_t* row_col,
                 const std::int64_t* ent_src, const std::int64_t* ent_row,
                 const std::int64_t* ent_dim, std::int64_t num_entries, const double* src,
                 std::int64_t d1, std::int64_t d2, bool transposed, const double* l_inv,
                 const double* b_e, std::int64_t de, double* v, std::int64_t num_rows,
                 double* rhs) {
  std::vector<double> y(static_cast<std::size_t>(de), 0.0);
  std::int64_t point = 0;
  std::int64_t y_point = -1;
  for (std::int64_t e = 0; e < num_entries; ++e) {
    const std::int64_t r0 = ent_row[e];
    while (r0 >= row_ptr[point + 1]) ++point;
    const double* li = l_inv + point * de * de;
    const double* block = src + ent_src[e] * d1 * d2;
    if (point != y_point) {  // y = L_j^-1 b_e[j], once per point
      for (std::int64_t q = 0; q < de; ++q) {
        double value = 0.0;
        for (std::int64_t k = 0; k <= q; ++k) value += li[q * de + k] * b_e[point * de + k];
        y[q] = value;
      }
      y_point = point;
    }
    for (std::int64_t p = 0; p < ent_dim[e]; ++p) {
      const std::int64_t row = r0 + p;
      double total = 0.0;
      for (std::int64_t q = 0; q < de; ++q) {
        double value = 0.0;
        for (std::int64_t k = 0; k <= q; ++k)
          value += (transposed ? block[k * d2 + p] : block[p * d2 + k]) * li[q * de + k];
        v[q * num_rows + row] = value;
        total += value * y[q];
      }
      rhs[row_col[row]] -= total;
    }
  }
}

void back_substitute(const double* x_r, const std::int64_t* row_ptr, std::int64_t num_points,
                     const std::int64_t* row_col, const double* v, std::int64_t num_rows,
                     const double* l_inv, const double* b_e, std::int64_t de, double* x_e) {
  parallel_for(num_points, kMinPoints, [&](std::int64_t begin, std::int64_t end) {
    std::vector<double> u(static_cast<std::size_t>(de), 0.0);
    for (std::int64_t j = begin; j < end; ++j) {
      const double* li = l_inv + j * de * de;
      for (std::int64_t q = 0; q < de; ++q) {
        double value = 0.0;
        for (std::int64_t k = 0; k <= q; ++k) value += li[q * de + k] * b_e[j * de + k];
        u[q] = value;
      }
      for (std::int64_t p = row_ptr[j]; p < row_ptr[j + 1]; ++p) {
        const double value = x_r[row_col[p]];
        for (std::int64_t k = 0; k < de; ++k) u[k] -= v[k * num_rows + p] * value;
      }
      for (std::int64_t p = 0; p < de; ++p) {
        double total = 0.0;
        for (std::int64_t k = p; k < de; ++k) total += li[k * de + p] * u[k];
        x_e[j * de + p] = total;
      }
    }
  });
}

}  // namespace camgeo

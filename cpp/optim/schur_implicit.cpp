#include "optim/schur_implicit.h"

#include <vector>

namespace camgeo {

void implicit_product(const double* x, const std::int64_t* row_ptr, std::int64_t num_points,
                      const std::int64_t* row_col, const double* v, std::int64_t de,
                      std::int64_t num_rows, double* out) {
  std::vector<double> u(static_cast<std::size_t>(de), 0.0);
  for (std::int64_t j = 0; j < num_points; ++j) {
    for (std::int64_t k = 0; k < de; ++k) u[k] = 0.0;
    for (std::int64_t p = row_ptr[j]; p < row_ptr[j + 1]; ++p) {
      const double value = x[row_col[p]];
      for (std::int64_t k = 0; k < de; ++k) u[k] += v[k * num_rows + p] * value;
    }
    for (std::int64_t p = row_ptr[j]; p < row_ptr[j + 1]; ++p) {
      double total = 0.0;
      for (std::int64_t k = 0; k < de; ++k) total += v[k * num_rows + p] * u[k];
      out[row_col[p]] -= total;
    }
  }
}

void diagonal_blocks(const std::int64_t* row_ptr, std::int64_t num_points,
                     const std::int64_t* row_block, const std::int64_t* row_pos,
                     const double* w, const double* t, std::int64_t de, std::int64_t num_rows,
                     double* out, std::int64_t d) {
  for (std::int64_t j = 0; j < num_points; ++j) {
    const std::int64_t lo = row_ptr[j];
    for (std::int64_t p = lo; p < row_ptr[j + 1]; ++p) {
      for (std::int64_t q = p; q >= lo && row_block[q] == row_block[p]; --q) {
        double total = 0.0;
        for (std::int64_t k = 0; k < de; ++k) total += t[k * num_rows + p] * w[k * num_rows + q];
        double* target = out + row_block[p] * d * d;
        target[row_pos[p] * d + row_pos[q]] -= total;
        if (q != p) target[row_pos[q] * d + row_pos[p]] -= total;
      }
    }
  }
}

}  // namespace camgeo

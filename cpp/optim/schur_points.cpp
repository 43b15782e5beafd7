#include "optim/schur_points.h"

#include <atomic>
#include <cmath>
#include <vector>

#include "common/parallel.h"

namespace camgeo {

namespace {

// Points per thread at least: a 3 x 3 inversion or back-substitution costs ~50 ns.
constexpr std::int64_t kMinPoints = 4096;

// Scratch of d numbers: on the stack for the block size known at compile time (D > 0),
// else one heap array per call or thread (never per point).
template <int D>
struct Scratch {
  explicit Scratch(std::int64_t) {}
  double* data() { return values; }
  double values[D * D > 0 ? D * D : 1] = {};
};
template <>
struct Scratch<0> {
  explicit Scratch(std::int64_t size) : values(static_cast<std::size_t>(size), 0.0) {}
  double* data() { return values.data(); }
  std::vector<double> values;
};

// The kernels for points of D coordinates (D > 0: known at compile time, so that the
// small loops unroll; 0: d_rt).
template <int D>
bool invert_range(const double* c_blocks, std::int64_t d_rt, double* inverse,
                  double* lower_inverse, std::int64_t begin, std::int64_t end) {
  const std::int64_t d = D > 0 ? D : d_rt;
  Scratch<D> lower_scratch(d * d), y_scratch(d);
  double* lower = lower_scratch.data();
  double* y = y_scratch.data();
  for (std::int64_t j = begin; j < end; ++j) {
    const double* c = c_blocks + j * d * d;
    for (std::int64_t p = 0; p < d; ++p) {
      for (std::int64_t q = 0; q <= p; ++q) {
        double total = c[p * d + q];
        for (std::int64_t k = 0; k < q; ++k) total -= lower[p * d + k] * lower[q * d + k];
        if (p == q) {
          if (!(total > 0.0)) return false;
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
  return true;
}

template <int DE, bool Transposed>
void gather(const std::int64_t* row_ptr, const std::int64_t* row_col,
            const std::int64_t* ent_src, const std::int64_t* ent_row,
            const std::int64_t* ent_dim, std::int64_t num_entries, const double* src,
            std::int64_t d1, std::int64_t d2, const double* l_inv, const double* b_e,
            std::int64_t de_rt, double* v, std::int64_t num_rows, double* rhs) {
  const std::int64_t de = DE > 0 ? DE : de_rt;
  Scratch<DE> y_scratch(de), value_scratch(de);
  double* y = y_scratch.data();
  double* values = value_scratch.data();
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
      for (std::int64_t q = 0; q < de; ++q) {
        double value = 0.0;
        for (std::int64_t k = 0; k <= q; ++k)
          value += (Transposed ? block[k * d2 + p] : block[p * d2 + k]) * li[q * de + k];
        values[q] = value;
      }
      double total = 0.0;
      for (std::int64_t q = 0; q < de; ++q) {
        v[q * num_rows + row] = values[q];
        total += values[q] * y[q];
      }
      rhs[row_col[row]] -= total;
    }
  }
}

template <int DE>
void back_range(const double* x_r, const std::int64_t* row_ptr, const std::int64_t* row_col,
                const double* v, std::int64_t num_rows, const double* l_inv, const double* b_e,
                std::int64_t de_rt, double* x_e, std::int64_t begin, std::int64_t end) {
  const std::int64_t de = DE > 0 ? DE : de_rt;
  Scratch<DE> u_scratch(de);
  double* u = u_scratch.data();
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
}

}  // namespace

bool invert_point_blocks(const double* c_blocks, std::int64_t n, std::int64_t d,
                         double* inverse, double* lower_inverse) {
  std::atomic<bool> ok{true};
  parallel_for(n, kMinPoints, [&](std::int64_t begin, std::int64_t end) {
    const bool done = d == 3 ? invert_range<3>(c_blocks, d, inverse, lower_inverse, begin, end)
                             : invert_range<0>(c_blocks, d, inverse, lower_inverse, begin, end);
    if (!done) ok.store(false, std::memory_order_relaxed);
  });
  return ok.load();
}

void gather_rows(const std::int64_t* row_ptr, const std::int64_t* row_col,
                 const std::int64_t* ent_src, const std::int64_t* ent_row,
                 const std::int64_t* ent_dim, std::int64_t num_entries, const double* src,
                 std::int64_t d1, std::int64_t d2, bool transposed, const double* l_inv,
                 const double* b_e, std::int64_t de, double* v, std::int64_t num_rows,
                 double* rhs) {
  const auto run = [&](auto kernel) {
    kernel(row_ptr, row_col, ent_src, ent_row, ent_dim, num_entries, src, d1, d2, l_inv, b_e,
           de, v, num_rows, rhs);
  };
  if (de == 3) {
    transposed ? run(gather<3, true>) : run(gather<3, false>);
  } else {
    transposed ? run(gather<0, true>) : run(gather<0, false>);
  }
}

void back_substitute(const double* x_r, const std::int64_t* row_ptr, std::int64_t num_points,
                     const std::int64_t* row_col, const double* v, std::int64_t num_rows,
                     const double* l_inv, const double* b_e, std::int64_t de, double* x_e) {
  parallel_for(num_points, kMinPoints, [&](std::int64_t begin, std::int64_t end) {
    if (de == 3) {
      back_range<3>(x_r, row_ptr, row_col, v, num_rows, l_inv, b_e, de, x_e, begin, end);
    } else {
      back_range<0>(x_r, row_ptr, row_col, v, num_rows, l_inv, b_e, de, x_e, begin, end);
    }
  });
}

}  // namespace camgeo

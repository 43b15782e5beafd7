#include "optim/assembly_kernels.h"

namespace camgeo {

namespace {

// Two residual rows (reprojection errors), with the block sizes known at compile time
// where they are the common ones (A, B > 0), so that the row loop is unrolled and
// vectorized; 0 reads the runtime size.
template <int A, int B>
void products_two_rows(double* target, const std::int64_t* slots, const double* x,
                       const double* y, std::int64_t m_rows, std::int64_t a_rt,
                       std::int64_t b_rt) {
  const std::int64_t a = A > 0 ? A : a_rt;
  const std::int64_t b = B > 0 ? B : b_rt;
  for (std::int64_t m = 0; m < m_rows; ++m) {
    double* block = target + slots[m] * a * b;
    const double* x0 = x + m * 2 * a;
    const double* x1 = x0 + a;
    const double* y0 = y + m * 2 * b;
    const double* y1 = y0 + b;
    for (std::int64_t i = 0; i < a; ++i) {
      const double u0 = x0[i];
      const double u1 = x1[i];
      double* row = block + i * b;
      for (std::int64_t j = 0; j < b; ++j) row[j] += u0 * y0[j] + u1 * y1[j];
    }
  }
}

template <int A>
void symmetric_two_rows(double* target, const std::int64_t* slots, const double* x,
                        std::int64_t m_rows, std::int64_t a_rt) {
  const std::int64_t a = A > 0 ? A : a_rt;
  for (std::int64_t m = 0; m < m_rows; ++m) {
    double* block = target + slots[m] * a * a;
    const double* x0 = x + m * 2 * a;
    const double* x1 = x0 + a;
    for (std::int64_t i = 0; i < a; ++i) {
      const double u0 = x0[i];
      const double u1 = x1[i];
      block[i * a + i] += u0 * u0 + u1 * u1;
      for (std::int64_t j = i + 1; j < a; ++j) {
        const double total = u0 * x0[j] + u1 * x1[j];
        block[i * a + j] += total;
        block[j * a + i] += total;
      }
    }
  }
}

template <int R, int T>
void gradient_rows(double* target, const std::int64_t* slots, const double* jacobian,
                   const double* residuals, std::int64_t m_rows, std::int64_t r_rt,
                   std::int64_t t_rt) {
  const std::int64_t r = R > 0 ? R : r_rt;
  const std::int64_t t = T > 0 ? T : t_rt;
  for (std::int64_t m = 0; m < m_rows; ++m) {
    double* row = target + slots[m] * t;
    const double* jm = jacobian + m * r * t;
    const double* rm = residuals + m * r;
    for (std::int64_t i = 0; i < t; ++i) {
      double total = 0.0;
      for (std::int64_t k = 0; k < r; ++k) total += jm[k * t + i] * rm[k];
      row[i] += total;
    }
  }
}

template <int R, int T>
void step_rows(double* product, const double* jacobian, const double* step,
               const std::int64_t* index, std::int64_t m_rows, std::int64_t r_rt,
               std::int64_t t_rt) {
  const std::int64_t r = R > 0 ? R : r_rt;
  const std::int64_t t = T > 0 ? T : t_rt;
  for (std::int64_t m = 0; m < m_rows; ++m) {
    const double* s = step + index[m] * t;
    const double* jm = jacobian + m * r * t;
    double* pm = product + m * r;
    for (std::int64_t k = 0; k < r; ++k) {
      double total = 0.0;
      for (std::int64_t i = 0; i < t; ++i) total += jm[k * t + i] * s[i];
      pm[k] += total;
    }
  }
}

}  // namespace

void accumulate_products(double* target, const std::int64_t* slots, const double* x,
                         const double* y, std::int64_t m_rows, std::int64_t r, std::int64_t a,
                         std::int64_t b) {
  if (r == 2) {
    if (a == 6 && b == 3) return products_two_rows<6, 3>(target, slots, x, y, m_rows, a, b);
    if (a == 3 && b == 6) return products_two_rows<3, 6>(target, slots, x, y, m_rows, a, b);
    if (a == 6 && b == 6) return products_two_rows<6, 6>(target, slots, x, y, m_rows, a, b);
    if (a == 3 && b == 3) return products_two_rows<3, 3>(target, slots, x, y, m_rows, a, b);
    return products_two_rows<0, 0>(target, slots, x, y, m_rows, a, b);
  }
  for (std::int64_t m = 0; m < m_rows; ++m) {
    double* block = target + slots[m] * a * b;
    const double* xm = x + m * r * a;
    const double* ym = y + m * r * b;
    for (std::int64_t i = 0; i < a; ++i) {
      for (std::int64_t j = 0; j < b; ++j) {
        double total = 0.0;
        for (std::int64_t k = 0; k < r; ++k) total += xm[k * a + i] * ym[k * b + j];
        block[i * b + j] += total;
      }
    }
  }
}

void accumulate_symmetric(double* target, const std::int64_t* slots, const double* x,
                          std::int64_t m_rows, std::int64_t r, std::int64_t a) {
  if (r != 2) return accumulate_products(target, slots, x, x, m_rows, r, a, a);
  if (a == 6) return symmetric_two_rows<6>(target, slots, x, m_rows, a);
  if (a == 3) return symmetric_two_rows<3>(target, slots, x, m_rows, a);
  symmetric_two_rows<0>(target, slots, x, m_rows, a);
}

void accumulate_gradient(double* target, const std::int64_t* slots, const double* jacobian,
                         const double* residuals, std::int64_t m_rows, std::int64_t r,
                         std::int64_t t) {
  if (r == 2 && t == 6) return gradient_rows<2, 6>(target, slots, jacobian, residuals, m_rows, r, t);
  if (r == 2 && t == 3) return gradient_rows<2, 3>(target, slots, jacobian, residuals, m_rows, r, t);
  if (r == 2) return gradient_rows<2, 0>(target, slots, jacobian, residuals, m_rows, r, t);
  gradient_rows<0, 0>(target, slots, jacobian, residuals, m_rows, r, t);
}

void accumulate_step(double* product, const double* jacobian, const double* step,
                     const std::int64_t* index, std::int64_t m_rows, std::int64_t r,
                     std::int64_t t) {
  if (r == 2 && t == 6) return step_rows<2, 6>(product, jacobian, step, index, m_rows, r, t);
  if (r == 2 && t == 3) return step_rows<2, 3>(product, jacobian, step, index, m_rows, r, t);
  step_rows<0, 0>(product, jacobian, step, index, m_rows, r, t);
}

}  // namespace camgeo

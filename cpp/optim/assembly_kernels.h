// The reductions of the least-squares assembly (camgeo/optim/assembly.py) over large groups:
// each row's small product goes straight into its destination block,
//
//   target[slots[m]] += x[m]^T y[m]            (accumulate_products, accumulate_symmetric)
//   gradient[slots[m]] += J[m]^T r[m]          (accumulate_gradient)
//   product[m] += J[m] step[index[m]]          (accumulate_step)
//
// in one pass over the rows, without the (M, t_k, t_l) temporaries of the batched NumPy
// products (assembly.py's NumPy path, the reference). Rows are visited in order, so a block
// that several rows share sums them in the same order as before (the former numba kernels,
// bit for bit). Preconditions (checked by the Python side): C-contiguous arrays, x (M, r, a),
// y (M, r, b), target (P, a, b), slots in [0, P). Serial: rows sharing a block would race.
#pragma once

#include <cstdint>

namespace camgeo {

// target (P, a, b) += x[m]^T y[m] at slots[m]; x (M, r, a), y (M, r, b).
void accumulate_products(double* target, const std::int64_t* slots, const double* x,
                         const double* y, std::int64_t m_rows, std::int64_t r, std::int64_t a,
                         std::int64_t b);

// target (P, a, a) += x[m]^T x[m] at slots[m]: the upper triangle's products, added twice.
void accumulate_symmetric(double* target, const std::int64_t* slots, const double* x,
                          std::int64_t m_rows, std::int64_t r, std::int64_t a);

// target (n, t) += jacobian[m]^T residuals[m] at slots[m]; jacobian (M, r, t), residuals (M, r).
void accumulate_gradient(double* target, const std::int64_t* slots, const double* jacobian,
                         const double* residuals, std::int64_t m_rows, std::int64_t r,
                         std::int64_t t);

// product (M, r) += jacobian[m] step[index[m]]; step (n, t).
void accumulate_step(double* product, const double* jacobian, const double* step,
                     const std::int64_t* index, std::int64_t m_rows, std::int64_t r,
                     std::int64_t t);

}  // namespace camgeo

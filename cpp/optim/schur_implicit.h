// The Schur complement without forming it (camgeo/optim/schur.py's conjugate gradients):
//
//   implicit_product:  out -= B C^-1 B^T x = V (V^T x), point by point (the point part of S x);
//   diagonal_blocks:   out[block] -= W_a C_j^-1 W_a^T (the point part of S's diagonal blocks,
//                      for the block-Jacobi preconditioner), with t = w = V.
//
// V (de, num_rows) as in schur_points.h; rows of point j are row_ptr[j]..row_ptr[j+1],
// row_col their column, row_block their rest block and row_pos their row in it (a block's
// rows consecutive). Serial: points share the entries they subtract from. The arithmetic is
// that of the former numba kernels, in the same order.
#pragma once

#include <cstdint>

namespace camgeo {

void implicit_product(const double* x, const std::int64_t* row_ptr, std::int64_t num_points,
                      const std::int64_t* row_col, const double* v, std::int64_t de,
                      std::int64_t num_rows, double* out);

// out (blocks, d, d).
void diagonal_blocks(const std::int64_t* row_ptr, std::int64_t num_points,
                     const std::int64_t* row_block, const std::int64_t* row_pos,
                     const double* w, const double* t, std::int64_t de, std::int64_t num_rows,
                     double* out, std::int64_t d);

}  // namespace camgeo

// The point side of the Schur complement (camgeo/optim/schur.py): the eliminated blocks.
//
// With C_j = L_j L_j^T (Cholesky of each damped point block, d_e x d_e):
//   invert_point_blocks:  C_j^-1 = L_j^-T L_j^-1 and L_j^-1, point by point;
//   gather_rows:          V = W L_j^-T (d_e, rows) from the coupling blocks B_a (W their rows),
//                         and rhs -= B C^-1 b_e = V (L_j^-1 b_e) summed into the rest's columns;
//   back_substitute:      x_e[j] = C_j^-1 (b_e[j] - W_j^T x_r) = L_j^-T (L_j^-1 b_e[j] - V_j^T x_r).
// (Triggs et al., "Bundle adjustment - a modern synthesis", 2000, sec. 6.1.) The arithmetic
// is that of the former numba kernels, in the same order. Inversion and back-substitution
// split points across threads (each point's outputs written by one thread: results do not
// depend on the thread count); gather_rows sums into shared rhs entries and runs serially.
#pragma once

#include <cstdint>

namespace camgeo {

// c_blocks, inverse, lower_inverse: (n, d, d). Returns false if a block is not positive
// definite (the outputs are then incomplete).
bool invert_point_blocks(const double* c_blocks, std::int64_t n, std::int64_t d,
                         double* inverse, double* lower_inverse);

// Rows of point j: row_ptr[j]..row_ptr[j+1] (row_col their column in the reduced system).
// Entry e (sorted by point) is source block ent_src[e] with first row ent_row[e] and
// ent_dim[e] rows: src is (E, d1, d2), the block's rows B[p, k] = src[e, p, k], or
// src[e, k, p] when transposed. l_inv (points, de, de), b_e (points, de); writes
// v (de, num_rows) and subtracts from rhs.
void gather_rows(const std::int64_t* row_ptr, const std::int64_t* row_col,
                 const std::int64_t* ent_src, const std::int64_t* ent_row,
                 const std::int64_t* ent_dim, std::int64_t num_entries, const double* src,
                 std::int64_t d1, std::int64_t d2, bool transposed, const double* l_inv,
                 const double* b_e, std::int64_t de, double* v, std::int64_t num_rows,
                 double* rhs);

// x_e (points, de) from x_r (rest,), with v (de, num_rows), l_inv (points, de, de), b_e.
void back_substitute(const double* x_r, const std::int64_t* row_ptr, std::int64_t num_points,
                     const std::int64_t* row_col, const double* v, std::int64_t num_rows,
                     const double* l_inv, const double* b_e, std::int64_t de, double* x_e);

}  // namespace camgeo

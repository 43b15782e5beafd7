// The reduced camera system of the Schur complement: S -= sum over points j of V_a V_b^T.
//
// Bundle adjustment's normal equations with the points eliminated (Triggs et al., "Bundle
// adjustment - a modern synthesis", 2000, sec. 6.1; see camgeo/optim/schur.py) reduce to
// S = A - sum_j B_j C_j^-1 B_j^T. With C_j = L_j L_j^T and V = W L_j^-T (the coupling rows
// W of point j, stored transposed as v (d_e, rows)), point j adds V_a V_b^T to each pair
// (a, b) of rest blocks it couples. pair_records buckets those products by (batch of points,
// block pair) once per solve; pair_products sums each bucket and subtracts it from S once per
// pair and batch, so that a batch's rows stay in the cache while S is written.
//
// Threads: each thread owns a band of rows of S (bands of about equal work, one
// parallel_for for the whole product) and runs the groups of its blocks batch by batch.
// Each block of S is written by one thread, its sums in the records' order, so the result
// does not depend on the thread count (and equals the former numba kernel's, bit for bit).
#pragma once

#include <cstdint>

namespace camgeo {

struct PairRecords {
  std::int64_t* pair_ptr;   // (groups + 1,) records of each group
  std::int64_t* pair_col;   // (groups, 2) first column of blocks a and b in S
  std::int64_t* pair_dim;   // (groups, 2) their dimensions
  std::int64_t* rec_a;      // (records,) first row (of v) of block a for each record
  std::int64_t* rec_b;      // (records,) and of block b
  std::int64_t* batch_ptr;  // (batches + 1,) the groups of each batch
};

// Buckets each point's block pairs (a >= b in the point's sorted entries) by (batch, pair)
// without sorting. Entries of point j are ent_ptr[j]..ent_ptr[j+1] (ent_block their rest
// block in [0, nrb), ent_row their first row of v, ent_col their first column in S,
// ent_dim their dimension); num_records = sum_j k_j (k_j + 1) / 2. The outputs hold room for
// num_records groups; returns the number of groups.
std::int64_t pair_records(const std::int64_t* ent_ptr, std::int64_t num_points,
                          const std::int64_t* ent_block, const std::int64_t* ent_row,
                          const std::int64_t* ent_col, const std::int64_t* ent_dim,
                          std::int64_t nrb, std::int64_t batch, std::int64_t num_records,
                          const PairRecords& out);

// S (n, n) row-major: S[a, b] -= sum over the group's records of t_a w_b^T, where t, w are
// (de, num_rows) (both V for the Schur complement). Only the blocks a >= b are written.
// batch_ptr[num_batches] is the number of groups.
void pair_products(double* s_matrix, std::int64_t n, const std::int64_t* pair_ptr,
                   const std::int64_t* pair_col, const std::int64_t* pair_dim,
                   const std::int64_t* rec_a, const std::int64_t* rec_b,
                   const std::int64_t* batch_ptr, std::int64_t num_batches, const double* t,
                   const double* w, std::int64_t de, std::int64_t num_rows);

}  // namespace camgeo

#include "optim/schur_pairs.h"

#include <algorithm>
#include <vector>

#include "common/parallel.h"

namespace camgeo {

std::int64_t pair_records(const std::int64_t* ent_ptr, std::int64_t num_points,
                          const std::int64_t* ent_block, const std::int64_t* ent_row,
                          const std::int64_t* ent_col, const std::int64_t* ent_dim,
                          std::int64_t nrb, std::int64_t batch, std::int64_t num_records,
                          const PairRecords& out) {
  std::vector<std::int64_t> slot(static_cast<std::size_t>(nrb * nrb), -1);
  const auto size = static_cast<std::size_t>(num_records);
  std::vector<std::int64_t> touched(size), group_a(size), group_b(size), group_count(size, 0);
  std::vector<std::int64_t> fill(size + 1);
  std::int64_t num_groups = 0;
  std::int64_t position = 0;
  for (std::int64_t start = 0; start < num_points; start += batch) {
    const std::int64_t stop = std::min(start + batch, num_points);
    const std::int64_t first_group = num_groups;
    std::int64_t num_touched = 0;
    for (std::int64_t j = start; j < stop; ++j) {
      for (std::int64_t a = ent_ptr[j]; a < ent_ptr[j + 1]; ++a) {
        for (std::int64_t b = ent_ptr[j]; b <= a; ++b) {
          const std::int64_t key = ent_block[a] * nrb + ent_block[b];
          if (slot[key] < 0) {
            slot[key] = num_groups;
            group_a[num_groups] = a;
            group_b[num_groups] = b;
            touched[num_touched++] = key;
            ++num_groups;
          }
          ++group_count[slot[key]];
        }
      }
    }
    // The first record of each of this batch's groups, then the records in place.
    std::int64_t offset = position;
    for (std::int64_t g = first_group; g < num_groups; ++g) {
      fill[g - first_group] = offset;
      offset += group_count[g];
    }
    for (std::int64_t j = start; j < stop; ++j) {
      for (std::int64_t a = ent_ptr[j]; a < ent_ptr[j + 1]; ++a) {
        for (std::int64_t b = ent_ptr[j]; b <= a; ++b) {
          const std::int64_t g = slot[ent_block[a] * nrb + ent_block[b]] - first_group;
          out.rec_a[fill[g]] = ent_row[a];
          out.rec_b[fill[g]] = ent_row[b];
          ++fill[g];
        }
      }
    }
    position = offset;
    out.batch_ptr[start / batch + 1] = num_groups;
    for (std::int64_t k = 0; k < num_touched; ++k) slot[touched[k]] = -1;
  }
  out.batch_ptr[0] = 0;
  out.pair_ptr[0] = 0;
  for (std::int64_t g = 0; g < num_groups; ++g) {
    out.pair_ptr[g + 1] = out.pair_ptr[g] + group_count[g];
    out.pair_col[2 * g] = ent_col[group_a[g]];
    out.pair_col[2 * g + 1] = ent_col[group_b[g]];
    out.pair_dim[2 * g] = ent_dim[group_a[g]];
    out.pair_dim[2 * g + 1] = ent_dim[group_b[g]];
  }
  return num_groups;
}

namespace {

// Products (records x block entries) per thread at least: ~1 ns each, a thread start
// ~20 µs.
constexpr double kMinProducts = 200000.0;

// Rows p0 .. p0 + R - 1 of a block whose b side is 6 wide, over d_e = 3: the R x 6 sums
// stay in registers (R = 3: 18 sums, nine SSE2 registers), each record read once per R
// rows, the six columns of a row one vectorized loop.
template <int R>
inline void rows_de3_by6(const std::int64_t* rec_a, const std::int64_t* rec_b, std::int64_t lo,
                         std::int64_t hi, std::int64_t p0, const double* t0, const double* t1,
                         const double* t2, const double* w0, const double* w1,
                         const double* w2, double* acc) {
  double sum[R][6] = {};
  for (std::int64_t r = lo; r < hi; ++r) {
    const std::int64_t ra = rec_a[r] + p0;
    const std::int64_t rb = rec_b[r];
    const double* u0 = w0 + rb;
    const double* u1 = w1 + rb;
    const double* u2 = w2 + rb;
    for (int p = 0; p < R; ++p) {
      const double x0 = t0[ra + p];
      const double x1 = t1[ra + p];
      const double x2 = t2[ra + p];
      for (int q = 0; q < 6; ++q) sum[p][q] += x0 * u0[q] + x1 * u1[q] + x2 * u2[q];
    }
  }
  for (int p = 0; p < R; ++p)
    for (int q = 0; q < 6; ++q) acc[(p0 + p) * 6 + q] = sum[p][q];
}

// One block of S: S[a, b] -= sum_r t_a(r) w_b(r)^T over group g's records. acc holds
// room for da * db sums.
void pair_block(double* s_matrix, std::int64_t n, std::int64_t g, const std::int64_t* pair_ptr,
                const std::int64_t* pair_col, const std::int64_t* pair_dim,
                const std::int64_t* rec_a, const std::int64_t* rec_b, const double* t,
                const double* w, std::int64_t de, std::int64_t num_rows, double* acc) {
  const std::int64_t ca = pair_col[2 * g];
  const std::int64_t cb = pair_col[2 * g + 1];
  const std::int64_t da = pair_dim[2 * g];
  const std::int64_t db = pair_dim[2 * g + 1];
  const std::int64_t lo = pair_ptr[g];
  const std::int64_t hi = pair_ptr[g + 1];
  if (de == 3 && db == 6) {
    const double* t0 = t;
    const double* t1 = t + num_rows;
    const double* t2 = t + 2 * num_rows;
    const double* w0 = w;
    const double* w1 = w + num_rows;
    const double* w2 = w + 2 * num_rows;
    const std::int64_t full = da - da % 3;
    for (std::int64_t p = 0; p < full; p += 3)
      rows_de3_by6<3>(rec_a, rec_b, lo, hi, p, t0, t1, t2, w0, w1, w2, acc);
    for (std::int64_t p = full; p < da; ++p)
      rows_de3_by6<1>(rec_a, rec_b, lo, hi, p, t0, t1, t2, w0, w1, w2, acc);
  } else {
    std::fill(acc, acc + da * db, 0.0);
    for (std::int64_t r = lo; r < hi; ++r) {
      const std::int64_t ra = rec_a[r];
      const std::int64_t rb = rec_b[r];
      for (std::int64_t p = 0; p < da; ++p) {
        for (std::int64_t q = 0; q < db; ++q) {
          double total = 0.0;
          for (std::int64_t k = 0; k < de; ++k)
            total += t[k * num_rows + ra + p] * w[k * num_rows + rb + q];
          acc[p * db + q] += total;
        }
      }
    }
  }
  for (std::int64_t p = 0; p < da; ++p) {
    double* row = s_matrix + (ca + p) * n + cb;
    for (std::int64_t q = 0; q < db; ++q) row[q] -= acc[p * db + q];
  }
}

}  // namespace

void pair_products(double* s_matrix, std::int64_t n, const std::int64_t* pair_ptr,
                   const std::int64_t* pair_col, const std::int64_t* pair_dim,
                   const std::int64_t* rec_a, const std::int64_t* rec_b,
                   const std::int64_t* batch_ptr, std::int64_t num_batches, const double* t,
                   const double* w, std::int64_t de, std::int64_t num_rows) {
  const std::int64_t num_groups = batch_ptr[num_batches];
  std::int64_t size = 1;
  for (std::int64_t g = 0; g < 2 * num_groups; ++g) size = std::max(size, pair_dim[g]);
  // The work of each row of S (the products of the groups whose block starts there).
  std::vector<double> work(static_cast<std::size_t>(n) + 1, 0.0);
  double total = 0.0;
  for (std::int64_t g = 0; g < num_groups; ++g) {
    const double products = static_cast<double>(pair_ptr[g + 1] - pair_ptr[g]) *
                            static_cast<double>(pair_dim[2 * g] * pair_dim[2 * g + 1]);
    work[pair_col[2 * g]] += products;
    total += products;
  }
  const std::int64_t threads = std::max<std::int64_t>(
      1, std::min<std::int64_t>(num_threads(), static_cast<std::int64_t>(total / kMinProducts)));
  std::vector<double> acc(static_cast<std::size_t>(size * size));
  if (threads == 1) {
    for (std::int64_t g = 0; g < num_groups; ++g)
      pair_block(s_matrix, n, g, pair_ptr, pair_col, pair_dim, rec_a, rec_b, t, w, de,
                 num_rows, acc.data());
    return;
  }
  // Thread k owns a band of rows of S of about total / threads products, and runs the
  // groups of its blocks in their order, batch by batch: a batch's rows of V stay in its
  // core's cache while it sums them (bands claimed dynamically instead, each thread
  // streaming all of V per band, measured 75 % more CPU time). Every group of a block of S
  // belongs to the band of the block's first row.
  std::vector<std::int64_t> owner_of_row(static_cast<std::size_t>(n));
  double seen = 0.0;
  for (std::int64_t row = 0; row < n; ++row) {
    const auto owner = static_cast<std::int64_t>(seen / total * static_cast<double>(threads));
    owner_of_row[row] = std::min(owner, threads - 1);
    seen += work[row];
  }
  parallel_for(threads, 1, [&](std::int64_t begin, std::int64_t end) {
    std::vector<double> band_acc(static_cast<std::size_t>(size * size));
    for (std::int64_t g = 0; g < num_groups; ++g) {
      const std::int64_t owner = owner_of_row[pair_col[2 * g]];
      if (owner < begin || owner >= end) continue;
      pair_block(s_matrix, n, g, pair_ptr, pair_col, pair_dim, rec_a, rec_b, t, w, de,
                 num_rows, band_acc.data());
    }
  });
}

}  // namespace camgeo

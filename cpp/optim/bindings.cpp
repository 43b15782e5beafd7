// Bindings of the optim room (camgeo._core.optim): the assembly reductions and the
// Schur-complement kernels. camgeo/optim/assembly.py and schur.py check the arguments.
#include "common/ndarray.h"
#include "optim/assembly_kernels.h"
#include "optim/schur_implicit.h"
#include "optim/schur_pairs.h"
#include "optim/schur_points.h"

namespace camgeo {

namespace {
template <typename Array>
std::int64_t dim(const Array& array, std::size_t axis) {
  return static_cast<std::int64_t>(array.shape(axis));
}
}  // namespace

void bind_optim(nb::module_& m) {
  // The assembly ------------------------------------------------------------------------
  m.def(
      "accumulate_products",
      [](F64 target, CI64 slots, CF64 x, CF64 y) {
        nb::gil_scoped_release release;
        accumulate_products(target.data(), slots.data(), x.data(), y.data(), dim(x, 0),
                            dim(x, 1), dim(x, 2), dim(y, 2));
      },
      nb::arg("target").noconvert(), nb::arg("slots"), nb::arg("x"), nb::arg("y"),
      "target (P, a, b) += x[m]^T y[m] at slots[m] (M,); x (M, r, a), y (M, r, b).");
  m.def(
      "accumulate_symmetric",
      [](F64 target, CI64 slots, CF64 x) {
        nb::gil_scoped_release release;
        accumulate_symmetric(target.data(), slots.data(), x.data(), dim(x, 0), dim(x, 1),
                             dim(x, 2));
      },
      nb::arg("target").noconvert(), nb::arg("slots"), nb::arg("x"),
      "target (P, a, a) += x[m]^T x[m] at slots[m] (M,); x (M, r, a).");
  m.def(
      "accumulate_gradient",
      [](F64 target, CI64 slots, CF64 jacobian, CF64 residuals) {
        nb::gil_scoped_release release;
        accumulate_gradient(target.data(), slots.data(), jacobian.data(), residuals.data(),
                            dim(jacobian, 0), dim(jacobian, 1), dim(jacobian, 2));
      },
      nb::arg("target").noconvert(), nb::arg("slots"), nb::arg("jacobian"),
      nb::arg("residuals"),
      "target (n, t) += jacobian[m]^T residuals[m] at slots[m]; jacobian (M, r, t), "
      "residuals (M, r).");
  m.def(
      "accumulate_step",
      [](F64 product, CF64 jacobian, CF64 step, CI64 index) {
        nb::gil_scoped_release release;
        accumulate_step(product.data(), jacobian.data(), step.data(), index.data(),
                        dim(jacobian, 0), dim(jacobian, 1), dim(jacobian, 2));
      },
      nb::arg("product").noconvert(), nb::arg("jacobian"), nb::arg("step"), nb::arg("index"),
      "product (M, r) += jacobian[m] @ step[index[m]]; jacobian (M, r, t), step (n, t).");

  // The Schur complement ----------------------------------------------------------------
  m.def(
      "pair_records",
      [](CI64 ent_ptr, CI64 ent_block, CI64 ent_row, CI64 ent_col, CI64 ent_dim,
         std::int64_t nrb, std::int64_t batch, I64 pair_ptr, I64 pair_col, I64 pair_dim,
         I64 rec_a, I64 rec_b, I64 batch_ptr) {
        const PairRecords out{pair_ptr.data(), pair_col.data(), pair_dim.data(),
                              rec_a.data(),    rec_b.data(),    batch_ptr.data()};
        const std::int64_t num_records = dim(rec_a, 0);
        nb::gil_scoped_release release;
        return pair_records(ent_ptr.data(), dim(ent_ptr, 0) - 1, ent_block.data(),
                            ent_row.data(), ent_col.data(), ent_dim.data(), nrb, batch,
                            num_records, out);
      },
      nb::arg("ent_ptr"), nb::arg("ent_block"), nb::arg("ent_row"), nb::arg("ent_col"),
      nb::arg("ent_dim"), nb::arg("nrb"), nb::arg("batch"), nb::arg("pair_ptr").noconvert(),
      nb::arg("pair_col").noconvert(), nb::arg("pair_dim").noconvert(),
      nb::arg("rec_a").noconvert(), nb::arg("rec_b").noconvert(),
      nb::arg("batch_ptr").noconvert(),
      "Bucket each point's block pairs by (batch, pair); returns the number of groups G. "
      "rec_a, rec_b (R,) with R = sum k_j (k_j + 1) / 2; pair_ptr (R + 1,), pair_col and "
      "pair_dim (R, 2) (the first G + 1 / G rows written); batch_ptr (ceil(points / batch) + 1,).");
  m.def(
      "pair_products",
      [](F64 s_matrix, CI64 pair_ptr, CI64 pair_col, CI64 pair_dim, CI64 rec_a, CI64 rec_b,
         CI64 batch_ptr, CF64 t, CF64 w) {
        nb::gil_scoped_release release;
        pair_products(s_matrix.data(), dim(s_matrix, 1), pair_ptr.data(), pair_col.data(),
                      pair_dim.data(), rec_a.data(), rec_b.data(), batch_ptr.data(),
                      dim(batch_ptr, 0) - 1, t.data(), w.data(), dim(t, 0), dim(t, 1));
      },
      nb::arg("s_matrix").noconvert(), nb::arg("pair_ptr"), nb::arg("pair_col"),
      nb::arg("pair_dim"), nb::arg("rec_a"), nb::arg("rec_b"), nb::arg("batch_ptr"),
      nb::arg("t"), nb::arg("w"),
      "S (n, n) -= sum over each group's records of t_a w_b^T; t, w (de, rows). Threads share "
      "out the groups of a batch; the result does not depend on their number.");
  m.def(
      "invert_point_blocks",
      [](CF64 c_blocks, F64 inverse, F64 lower_inverse) {
        nb::gil_scoped_release release;
        return invert_point_blocks(c_blocks.data(), dim(c_blocks, 0), dim(c_blocks, 1),
                                   inverse.data(), lower_inverse.data());
      },
      nb::arg("c_blocks"), nb::arg("inverse").noconvert(), nb::arg("lower_inverse").noconvert(),
      "inverse = C^-1 and lower_inverse = L^-1 (C = L L^T) of c_blocks (n, d, d); False if a "
      "block is not positive definite.");
  m.def(
      "gather_rows",
      [](CI64 row_ptr, CI64 row_col, CI64 ent_src, CI64 ent_row, CI64 ent_dim, CF64 src,
         bool transposed, CF64 l_inv, CF64 b_e, F64 v, F64 rhs) {
        nb::gil_scoped_release release;
        gather_rows(row_ptr.data(), row_col.data(), ent_src.data(), ent_row.data(),
                    ent_dim.data(), dim(ent_src, 0), src.data(), dim(src, 1), dim(src, 2),
                    transposed, l_inv.data(), b_e.data(), dim(l_inv, 1), v.data(), dim(v, 1),
                    rhs.data());
      },
      nb::arg("row_ptr"), nb::arg("row_col"), nb::arg("ent_src"), nb::arg("ent_row"),
      nb::arg("ent_dim"), nb::arg("src"), nb::arg("transposed"), nb::arg("l_inv"),
      nb::arg("b_e"), nb::arg("v").noconvert(), nb::arg("rhs").noconvert(),
      "v (de, rows) = W L^-T from the coupling blocks src (E, d, de) (or (E, de, d) when "
      "transposed), and rhs -= B C^-1 b_e.");
  m.def(
      "back_substitute",
      [](CF64 x_r, CI64 row_ptr, CI64 row_col, CF64 v, CF64 l_inv, CF64 b_e, F64 x_e) {
        nb::gil_scoped_release release;
        back_substitute(x_r.data(), row_ptr.data(), dim(row_ptr, 0) - 1, row_col.data(),
                        v.data(), dim(v, 1), l_inv.data(), b_e.data(), dim(l_inv, 1),
                        x_e.data());
      },
      nb::arg("x_r"), nb::arg("row_ptr"), nb::arg("row_col"), nb::arg("v"), nb::arg("l_inv"),
      nb::arg("b_e"), nb::arg("x_e").noconvert(),
      "x_e (points, de) = C_j^-1 (b_e[j] - W_j^T x_r), with v (de, rows), l_inv (points, de, "
      "de).");
  m.def(
      "implicit_product",
      [](CF64 x, CI64 row_ptr, CI64 row_col, CF64 v, F64 out) {
        nb::gil_scoped_release release;
        implicit_product(x.data(), row_ptr.data(), dim(row_ptr, 0) - 1, row_col.data(),
                         v.data(), dim(v, 0), dim(v, 1), out.data());
      },
      nb::arg("x"), nb::arg("row_ptr"), nb::arg("row_col"), nb::arg("v"),
      nb::arg("out").noconvert(), "out (n,) -= V (V^T x); v (de, rows).");
  m.def(
      "diagonal_blocks",
      [](CI64 row_ptr, CI64 row_block, CI64 row_pos, CF64 w, CF64 t, F64 out) {
        nb::gil_scoped_release release;
        diagonal_blocks(row_ptr.data(), dim(row_ptr, 0) - 1, row_block.data(), row_pos.data(),
                        w.data(), t.data(), dim(w, 0), dim(w, 1), out.data(), dim(out, 1));
      },
      nb::arg("row_ptr"), nb::arg("row_block"), nb::arg("row_pos"), nb::arg("w"), nb::arg("t"),
      nb::arg("out").noconvert(),
      "out (blocks, d, d) -= W_a C_j^-1 W_a^T: the point part of S's diagonal blocks.");
}

}  // namespace camgeo

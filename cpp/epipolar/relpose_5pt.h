// Five-point essential matrices of a batch of ray samples (the RANSAC minimal solver).
//
// Solves y2_i^T E y1_i = 0 (i = 1..5) with E essential: det E = 0 and
// 2 E E^T E - tr(E E^T) E = 0. E = x X + y Y + z Z + W over a basis of the null space of
// the 5 x 9 epipolar system (Gaussian elimination, orthonormalized, mixed by `mix` as
// camgeo.epipolar.relpose_5pt mixes its basis); the ten cubic constraints as
// relpose_5pt builds them; then Nister's elimination (D. Nister, "An efficient solution to
// the five-point relative pose problem", PAMI 26(6), 2004, sec. 3.2): the 10 x 10 block of
// the monomials without a z-free factor is reduced by Gauss-Jordan, three differences of
// its rows give a 3 x 3 matrix B(z) with B(z) (x, y, 1) = 0, det B(z) is of degree 10,
// its real roots come from real_roots (descending derivatives) and (x, y) from the null
// vector of B(z) (the best-conditioned cross product of its rows). Instead of
// relpose_5pt's 10 x 10 action-matrix eigenproblem: the same solutions up to sign and
// order, but for a few ill-conditioned samples. E = [t]_x R for cam2_from_cam1.
//
// Preconditions: rays of any nonzero length. Degenerate samples (the 5 x 9 system of rank
// < 5 to 1e-10 relative, a singular elimination, reduced rows beyond 1e8 of the
// constraints' scale) have no solution. Up to 10 solutions, unit Frobenius norm.
#pragma once

#include <cstdint>

namespace camgeo::epipolar {

constexpr int kMax5ptSolutions = 10;

// rays1, rays2: (S, 5, 3); mix: (4, 4); out: (S, 10, 3, 3), unused slots 0; counts: (S,).
void relpose_5pt_batch(const double* rays1, const double* rays2, std::int64_t num_samples,
                       const double* mix, double* out, std::int64_t* counts);

}  // namespace camgeo::epipolar

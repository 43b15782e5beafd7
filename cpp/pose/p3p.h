// P3P: the camera poses that put three world points on three rays (Lambda Twist).
//
// Solves lambda_i * y_i = R * x_i + t, i = 1, 2, 3, with lambda_i > 0, for R and t
// (cam_from_world; the Python side wraps them in a Pose, never a bare R, t): at most four
// real solutions.
//
// M. Persson and K. Nordberg, "Lambda Twist: An Accurate Fast Robust Perspective Three
// Point (P3P) Solver", ECCV 2018. The depths satisfy |lambda_i y_i - lambda_j y_j|^2 =
// |x_i - x_j|^2; the degenerate member D0 = alpha D1 + beta D2 of the pencil of
// D1 = a23 M12 - a12 M23, D2 = a23 M13 - a13 M23 (a root of the cubic det = 0) is a
// pair of planes through the origin of depth space, each cutting the quadrics in two
// directions (two quadratics); two Newton steps on the three distance equations refine
// the depths, and R = Y X^-1 from the world and camera triangles. Unlike the paper,
// every real root of the cubic is tried and the one whose D0 is best conditioned
// (eigenvalues of opposite signs, closest in magnitude) is used. The same steps, in the
// same order of operations, as camgeo.pose.solvers.p3p's former vectorized reference
// (now the oracle in tests/pose/test_p3p.py).
//
// Preconditions: y_i unit rays (rows of `rays`), distinct directions. World points
// collinear to sin^2(angle) < 1e-20 give no solution; so do solutions with a depth <= 0,
// those whose relative residual of the distance equations exceeds 1e-8 after refinement
// (near-degenerate problems), and those with a non-finite entry.
#pragma once

#include <cstdint>

namespace camgeo {

// One problem: rays (3, 3) and points (3, 3) row-major, one correspondence per row.
// Writes models (4, 3, 4) row-major, each [R | t], and valid (4): which slots hold a
// solution (in any order; the others hold [I | 0]). Returns the number of solutions.
int p3p(const double* rays, const double* points, double* models, bool* valid);

// S problems: rays (S, 3, 3), points (S, 3, 3) -> models (S, 4, 3, 4), valid (S, 4).
// Splits the problems over camgeo::num_threads() threads in large batches.
void p3p_batch(const double* rays, const double* points, std::int64_t num_problems,
               double* models, bool* valid);

}  // namespace camgeo

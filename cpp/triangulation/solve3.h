// x = A^-1 b for a symmetric 3 x 3 A, by cofactors, and det(A).
//
// A = [[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]]. No pivoting and no check:
// the caller compares det with its own threshold (det = 0 gives inf/NaN in x).
#pragma once

namespace camgeo {

struct Solve3 {
  double x0, x1, x2, det;
};

inline Solve3 solve3(double a00, double a01, double a02, double a11, double a12, double a22,
                     double b0, double b1, double b2) {
  const double c00 = a11 * a22 - a12 * a12;
  const double c01 = a02 * a12 - a01 * a22;
  const double c02 = a01 * a12 - a02 * a11;
  const double c11 = a00 * a22 - a02 * a02;
  const double c12 = a01 * a02 - a00 * a12;
  const double c22 = a00 * a11 - a01 * a01;
  const double det = a00 * c00 + a01 * c01 + a02 * c02;
  const double inv = 1.0 / det;
  return {(c00 * b0 + c01 * b1 + c02 * b2) * inv, (c01 * b0 + c11 * b1 + c12 * b2) * inv,
          (c02 * b0 + c12 * b1 + c22 * b2) * inv, det};
}

}  // namespace camgeo

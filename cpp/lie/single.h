// One rotation or one rigid motion in float64, the single-item fast paths of camgeo.lie:
// the same formulas, in the same order of operations, as so3.py's exp, log and rotation
// check (see their docstrings and docs/conventions.md, "The rotations module"). Matrices
// are row-major double[9].
#pragma once

namespace camgeo {

// R = exp(hat(w)) (Rodrigues, with the series below |w| = 1e-4).
void so3_exp(const double w[3], double R[9]);

// exp([v, w]) = [[exp(hat(w)), J_l(w) v], [0, 1]] (Pose.exp: the left Jacobian J_l with
// so3.py's series below |w|^2 = 0.25).
void se3_exp(const double twist[6], double R[9], double t[3]);

// w = log(R), angle in [0, pi] (the axis from the symmetric part beyond pi / 2).
void so3_log(const double R[9], double w[3]);

// Whether max |R^T R - I| <= tolerance and det R > 0 (NaN fails).
bool so3_is_rotation(const double R[9], double tolerance);

}  // namespace camgeo

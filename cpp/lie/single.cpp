#include "lie/single.h"

#include <algorithm>
#include <cmath>

namespace camgeo {

namespace {

// so3.py's series thresholds and coefficients (_SMALL_U, _SINC, _COSC, _LOG_SMALL_U, _ATANC).
constexpr double kSmallU = 1e-8;
constexpr double kLogSmallU = 1e-4;
// so3.py's _JAC_U: below it (t - sin t) / t^3 is its series of 8 terms (_SINC3).
constexpr double kJacobianU = 0.25;

// sin(t) / t and (1 - cos t) / t^2 of t = sqrt(u), with the series below kSmallU (so3.py's
// _sinc_cosc).
void sinc_cosc(double u, double* sinc, double* cosc) {
  const bool small = u < kSmallU;
  const double t = std::sqrt(small ? 1.0 : u);
  const double half_sinc = std::sin(0.5 * t) / t;
  *sinc = small ? (-1.0 / 6) * u + 1.0 : std::sin(t) / t;
  *cosc = small ? (-1.0 / 24) * u + 1.0 / 2 : 2.0 * half_sinc * half_sinc;
}

// (t - sin t) / t^3 of t = sqrt(u).
double sinc3(double u) {
  if (u >= kJacobianU) {
    const double t = std::sqrt(u);
    return (t - std::sin(t)) / (t * t * t);
  }
  // (-1)^n / (2 n + 3)!, n = 0..7, by Horner as so3.py's _poly.
  static constexpr double kSeries[8] = {
      1.0 / 6.0,           -1.0 / 120.0,          1.0 / 5040.0,
      -1.0 / 362880.0,     1.0 / 39916800.0,      -1.0 / 6227020800.0,
      1.0 / 1307674368000.0, -1.0 / 355687428096000.0};
  double sum = kSeries[7];
  for (int n = 6; n >= 0; --n) sum = sum * u + kSeries[n];
  return sum;
}

}  // namespace

void so3_exp(const double w[3], double R[9]) {
  const double x = w[0], y = w[1], z = w[2];
  const double u = x * x + y * y + z * z;
  double sinc, cosc;
  sinc_cosc(u, &sinc, &cosc);
  const double diag = 1.0 - cosc * u;
  const double ox = cosc * x, oy = cosc * y;
  const double oxy = ox * y, oxz = ox * z, oyz = oy * z;
  const double sx = sinc * x, sy = sinc * y, sz = sinc * z;
  R[0] = diag + ox * x;
  R[1] = oxy - sz;
  R[2] = oxz + sy;
  R[3] = oxy + sz;
  R[4] = diag + oy * y;
  R[5] = oyz - sx;
  R[6] = oxz - sy;
  R[7] = oyz + sx;
  R[8] = diag + cosc * z * z;
}

void se3_exp(const double twist[6], double R[9], double t[3]) {
  const double* w = twist + 3;
  so3_exp(w, R);
  const double x = w[0], y = w[1], z = w[2];
  const double u = x * x + y * y + z * z;
  double sinc, cosc;
  sinc_cosc(u, &sinc, &cosc);
  const double outer = sinc3(u);
  // J_l = sinc I + cosc hat(w) + outer w w^T, applied to v.
  const double v0 = twist[0], v1 = twist[1], v2 = twist[2];
  const double dot = outer * (x * v0 + y * v1 + z * v2);
  t[0] = sinc * v0 + cosc * (y * v2 - z * v1) + dot * x;
  t[1] = sinc * v1 + cosc * (z * v0 - x * v2) + dot * y;
  t[2] = sinc * v2 + cosc * (x * v1 - y * v0) + dot * z;
}

void so3_log(const double R[9], double w[3]) {
  const double r00 = R[0], r01 = R[1], r02 = R[2];
  const double r10 = R[3], r11 = R[4], r12 = R[5];
  const double r20 = R[6], r21 = R[7], r22 = R[8];
  const double vx = 0.5 * (r21 - r12), vy = 0.5 * (r02 - r20), vz = 0.5 * (r10 - r01);
  const double c = 0.5 * (r00 + r11 + r22 - 1.0);
  const double u = vx * vx + vy * vy + vz * vz;
  const double s = u > 0 ? std::sqrt(u) : 0.0;
  const double angle = std::atan2(s, c);
  if (c >= 0) {  // away from pi: angle / sin(angle) * v, with the series near 0
    const bool small = u < kLogSmallU && c > 0.5;
    double factor;
    if (small) {
      const double r = u / (c * c);
      const double poly = (((1.0 / 9 * r + -1.0 / 7) * r + 1.0 / 5) * r + -1.0 / 3) * r + 1.0;
      factor = poly / c;
    } else {
      factor = angle / (s > 0 ? s : 1.0);
    }
    w[0] = factor * vx;
    w[1] = factor * vy;
    w[2] = factor * vz;
    return;
  }
  // Near pi: the column of R + R^T - 2c I with the largest diagonal entry, signed by v.
  const double d0 = 2.0 * (r00 - c), d1 = 2.0 * (r11 - c), d2 = 2.0 * (r22 - c);
  const double s01 = r01 + r10, s02 = r02 + r20, s12 = r12 + r21;
  const bool pick0 = r00 >= r11 && r00 >= r22;
  const bool pick1 = !pick0 && r11 >= r22;
  const double ax = pick0 ? d0 : (pick1 ? s01 : s02);
  const double ay = pick0 ? s01 : (pick1 ? d1 : s12);
  const double az = pick0 ? s02 : (pick1 ? s12 : d2);
  const double norm2 = ax * ax + ay * ay + az * az;
  const bool flip = (ax * vx + ay * vy + az * vz) < 0;
  const double scale = (flip ? -angle : angle) / std::sqrt(norm2);
  w[0] = scale * ax;
  w[1] = scale * ay;
  w[2] = scale * az;
}

bool so3_is_rotation(const double R[9], double tolerance) {
  const double r00 = R[0], r01 = R[1], r02 = R[2];
  const double r10 = R[3], r11 = R[4], r12 = R[5];
  const double r20 = R[6], r21 = R[7], r22 = R[8];
  const double g[6] = {
      r00 * r00 + r10 * r10 + r20 * r20 - 1.0, r01 * r01 + r11 * r11 + r21 * r21 - 1.0,
      r02 * r02 + r12 * r12 + r22 * r22 - 1.0, r00 * r01 + r10 * r11 + r20 * r21,
      r00 * r02 + r10 * r12 + r20 * r22,       r01 * r02 + r11 * r12 + r21 * r22,
  };
  bool orthonormal = true;
  for (double entry : g) orthonormal = orthonormal && std::fabs(entry) <= tolerance;
  const double det = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) +
                     r02 * (r10 * r21 - r11 * r20);
  return orthonormal && det > 0;
}

}  // namespace camgeo

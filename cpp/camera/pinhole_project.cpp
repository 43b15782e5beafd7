#include "camera/pinhole_project.h"

#include <cmath>

namespace camgeo {

namespace {

// The lens map of pinhole.py (_radial_factor, _plane, _tilt and with kJacobian the
// derivatives of _plane and _tilt_jacobians), the pixel, and d pixel / d point.
template <bool kJacobian>
inline bool project(const PinholeProjection& lens, double X, double Y, double Z, double* u,
                    double* v, double* d_point) {
  const int nd = lens.num_distortion;
  bool valid = Z > 0;
  const double inv_z = 1 / (valid ? Z : 1.0);
  double x = X * inv_z;
  double y = Y * inv_z;
  double s = x * x + y * y;
  if (nd > 0) valid = valid && s < lens.s_max;
  if (!valid) x = y = s = 0.0;
  double xd = x, yd = y;
  // d(xd, yd) / d(x, y) (the identity without distortion).
  double m11 = 1, m12 = 0, m21 = 0, m22 = 1;
  if (nd > 0) {
    const double* k = lens.k;
    const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3];
    double f = nd == 4 ? 1 + s * (k1 + s * k2) : 1 + s * (k1 + s * (k2 + s * k[4]));
    double fp = 0;  // df / ds
    if (kJacobian) fp = nd == 4 ? k1 + 2 * k2 * s : k1 + s * (2 * k2 + 3 * k[4] * s);
    if (nd >= 8) {
      const double inv_d = 1 / (1 + s * (k[5] + s * (k[6] + s * k[7])));
      f = f * inv_d;
      if (kJacobian) fp = (fp - f * (k[5] + s * (2 * k[6] + 3 * k[7] * s))) * inv_d;
    }
    const double xy2 = 2 * x * y;
    double xpp = x * f + p1 * xy2 + p2 * (s + 2 * x * x);
    double ypp = y * f + p1 * (s + 2 * y * y) + p2 * xy2;
    if (nd >= 12) {
      xpp = xpp + s * (k[8] + k[9] * s);
      ypp = ypp + s * (k[10] + k[11] * s);
    }
    if (kJacobian) {
      const double two_fp = 2 * fp;
      const double cross = fp * xy2 + 2 * (p1 * x + p2 * y);
      m11 = f + two_fp * x * x + 2 * p1 * y + 6 * p2 * x;
      m22 = f + two_fp * y * y + 6 * p1 * y + 2 * p2 * x;
      m12 = cross;
      m21 = cross;
      if (nd >= 12) {
        const double q1 = 2 * k[8] + 4 * k[9] * s;
        const double q3 = 2 * k[10] + 4 * k[11] * s;
        m11 = m11 + q1 * x;
        m12 = m12 + q1 * y;
        m21 = m21 + q3 * x;
        m22 = m22 + q3 * y;
      }
    }
    xd = xpp;
    yd = ypp;
    if (nd == 14) {
      const double* t = lens.tilt;
      const double a = t[0], b = t[1], c = t[2], d = t[3], e = t[4], g = t[5];
      const double w = d * xpp + e * ypp + g;
      const bool front = w > 0;
      const double inv_w = front ? 1 / w : 0.0;
      xd = a * xpp * inv_w;
      yd = (b * xpp + c * ypp) * inv_w;
      valid = valid && front;
      if (kJacobian) {
        const double t11 = (a - xd * d) * inv_w, t12 = -xd * e * inv_w;
        const double t21 = (b - yd * d) * inv_w, t22 = (c - yd * e) * inv_w;
        const double j11 = m11, j12 = m12, j21 = m21, j22 = m22;
        m11 = t11 * j11 + t12 * j21;
        m12 = t11 * j12 + t12 * j22;
        m21 = t21 * j11 + t22 * j21;
        m22 = t21 * j12 + t22 * j22;
      }
    }
  }
  *u = lens.has_skew ? lens.fx * xd + lens.skew * yd + lens.cx : lens.fx * xd + lens.cx;
  *v = lens.fy * yd + lens.cy;
  if (kJacobian) {
    // A = [[fx, skew], [0, fy]] M, then through x = X / Z, y = Y / Z; an invalid point
    // (at the principal point, where the lens's derivatives vanish) gets zeros through
    // 1 / Z. Without distortion M is the identity, whose zeros Python leaves out.
    const double iz = valid ? inv_z : 0.0;
    double* j = d_point;
    if (nd == 0) {
      j[0] = lens.fx * iz;
      j[1] = lens.has_skew ? lens.skew * iz : 0.0;
      j[2] = lens.has_skew ? -(j[0] * x + j[1] * y) : -(j[0] * x);
      j[3] = 0.0;
      j[4] = lens.fy * iz;
      j[5] = -(j[4] * y);
    } else {
      double a11 = lens.fx * m11, a12 = lens.fx * m12;
      if (lens.has_skew) {
        a11 = a11 + lens.skew * m21;
        a12 = a12 + lens.skew * m22;
      }
      const double a21 = lens.fy * m21, a22 = lens.fy * m22;
      j[0] = a11 * iz;
      j[1] = a12 * iz;
      j[2] = -(j[0] * x + j[1] * y);
      j[3] = a21 * iz;
      j[4] = a22 * iz;
      j[5] = -(j[3] * x + j[4] * y);
    }
  }
  return valid;
}

}  // namespace

PinholeProjection pinhole_projection(const double* params, int num_distortion, bool has_skew,
                                     double s_max, const double* tilt) {
  PinholeProjection lens{};
  lens.fx = params[0];
  lens.fy = params[1];
  lens.cx = params[2];
  lens.cy = params[3];
  lens.skew = has_skew ? params[4] : 0.0;
  lens.has_skew = has_skew;
  lens.num_distortion = num_distortion;
  const double* k = params + (has_skew ? 5 : 4);
  for (int i = 0; i < num_distortion && i < 12; ++i) lens.k[i] = k[i];
  if (num_distortion == 14) {
    if (tilt != nullptr) {
      for (int i = 0; i < 6; ++i) lens.tilt[i] = tilt[i];
    } else {
      const double cos_x = std::cos(k[12]), sin_x = std::sin(k[12]);
      const double cos_y = std::cos(k[13]), sin_y = std::sin(k[13]);
      const double entries[6] = {cos_x, -sin_x * sin_y, cos_y, sin_y, -sin_x * cos_y,
                                 cos_x * cos_y};
      for (int i = 0; i < 6; ++i) lens.tilt[i] = entries[i];
    }
  }
  lens.s_max = s_max;
  return lens;
}

bool pinhole_project_point(const PinholeProjection& lens, double X, double Y, double Z,
                           double* u, double* v) {
  return project<false>(lens, X, Y, Z, u, v, nullptr);
}

bool pinhole_project_point(const PinholeProjection& lens, const double* point, double* pixel,
                           double* d_point) {
  if (d_point == nullptr) {
    return project<false>(lens, point[0], point[1], point[2], pixel, pixel + 1, nullptr);
  }
  return project<true>(lens, point[0], point[1], point[2], pixel, pixel + 1, d_point);
}

}  // namespace camgeo

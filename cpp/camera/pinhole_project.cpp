#include "camera/pinhole_project.h"

#include <cmath>

namespace camgeo {

bool pinhole_project_point(const PinholeProjection& lens, double X, double Y, double Z,
                           double* u, double* v) {
  const double* p = lens.params;
  const int nd = lens.num_distortion;
  bool valid = Z > 0;
  const double inv_z = 1 / (valid ? Z : 1.0);
  double x = X * inv_z;
  double y = Y * inv_z;
  double s = x * x + y * y;
  if (nd > 0) valid = valid && s < lens.s_max;
  if (!valid) x = y = s = 0.0;
  double xd = x, yd = y;
  if (nd > 0) {
    const double* k = p + (lens.has_skew ? 5 : 4);
    const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3];
    double f = nd == 4 ? 1 + s * (k1 + s * k2) : 1 + s * (k1 + s * (k2 + s * k[4]));
    if (nd >= 8) f = f * (1 / (1 + s * (k[5] + s * (k[6] + s * k[7]))));
    const double xy2 = 2 * x * y;
    double xpp = x * f + p1 * xy2 + p2 * (s + 2 * x * x);
    double ypp = y * f + p1 * (s + 2 * y * y) + p2 * xy2;
    if (nd >= 12) {
      xpp = xpp + s * (k[8] + k[9] * s);
      ypp = ypp + s * (k[10] + k[11] * s);
    }
    xd = xpp;
    yd = ypp;
    if (nd == 14) {  // T = [[a, 0, 0], [b, c, 0], [d, e, g]] of the tilt angles
      const double cos_x = std::cos(k[12]), sin_x = std::sin(k[12]);
      const double cos_y = std::cos(k[13]), sin_y = std::sin(k[13]);
      const double a = cos_x, b = -sin_x * sin_y, c = cos_y, d = sin_y, e = -sin_x * cos_y,
                   g = cos_x * cos_y;
      const double w = d * xpp + e * ypp + g;
      const bool front = w > 0;
      const double inv_w = front ? 1 / w : 0.0;
      xd = a * xpp * inv_w;
      yd = (b * xpp + c * ypp) * inv_w;
      valid = valid && front;
    }
  }
  const double fx = p[0], fy = p[1], cx = p[2], cy = p[3];
  *u = lens.has_skew ? fx * xd + p[4] * yd + cx : fx * xd + cx;
  *v = fy * yd + cy;
  return valid;
}

}  // namespace camgeo

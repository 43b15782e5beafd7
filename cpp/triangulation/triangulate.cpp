#include "triangulation/triangulate.h"

#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "common/parallel.h"
#include "triangulation/niter2.h"
#include "triangulation/solve3.h"

namespace camgeo {

namespace {

// det(A) / (trace(A) / 3)^3 below this: the rays are parallel (for two views it is
// 0.84 sin^2 of their angle: sin < 1.1e-12, the threshold of two_view.py).
constexpr double kParallelDet = 1e-24;
// Camera centres closer to their centroid than this fraction of its distance from the
// origin: zero baseline.
constexpr double kZeroBaseline = 1e-12;
constexpr int kEigenSteps = 20;  // the most Newton steps; 1 or 2 at ordinary noise
constexpr int kHalvings = 60;    // the most halvings of a step past the pole
// Points per thread, at least: a point costs ~0.1 us, a thread start ~20 us.
constexpr std::int64_t kMinChunk = 4096;

// dir = R^T y for the ray through (y0, y1, 1), normalized; r: 3 x 3 row-major.
inline void set_direction(double* dir, const double* r, double y0, double y1) {
  const double inv = 1.0 / std::sqrt(y0 * y0 + y1 * y1 + 1.0);
  const double z0 = y0 * inv, z1 = y1 * inv, z2 = inv;
  dir[0] = r[0] * z0 + r[3] * z1 + r[6] * z2;
  dir[1] = r[1] * z0 + r[4] * z1 + r[7] * z2;
  dir[2] = r[2] * z0 + r[5] * z1 + r[8] * z2;
}

// Replace the two world directions by niter2's corrected rays and return true; leave
// them and return false if a ray has z <= 1e-12 in its camera (no normalized-plane
// coordinate) or F is zero (zero baseline).
bool optimal_rays(const double* ys, double* dirs, const std::int64_t* cams,
                  const double* rotations, const double* centres, const double* focal) {
  const double z1 = ys[2], z2 = ys[5];
  if (!(z1 > 1e-12 && z2 > 1e-12)) return false;
  const std::int64_t i1 = cams[0], i2 = cams[1];
  const double* r1 = rotations + 9 * i1;
  const double* r2 = rotations + 9 * i2;
  const double b0 = centres[3 * i2 + 0] - centres[3 * i1 + 0];
  const double b1 = centres[3 * i2 + 1] - centres[3 * i1 + 1];
  const double b2 = centres[3 * i2 + 2] - centres[3 * i1 + 2];
  const double fx1 = focal[2 * i1], fy1 = focal[2 * i1 + 1];
  const double fx2 = focal[2 * i2], fy2 = focal[2 * i2 + 1];
  // E = R2 [b]_x R1^T maps camera 1's normalized points to camera 2's epipolar lines;
  // column j of [b]_x R1^T is b x (row j of R1). F = diag(s2)^-1 E diag(s1)^-1.
  double f[9];
  double norm = 0.0;
  for (int j = 0; j < 3; ++j) {
    const double m0 = b1 * r1[3 * j + 2] - b2 * r1[3 * j + 1];
    const double m1 = b2 * r1[3 * j + 0] - b0 * r1[3 * j + 2];
    const double m2 = b0 * r1[3 * j + 1] - b1 * r1[3 * j + 0];
    const double s1 = j == 0 ? fx1 : (j == 1 ? fy1 : 1.0);
    for (int a = 0; a < 3; ++a) {
      const double s2 = a == 0 ? fx2 : (a == 1 ? fy2 : 1.0);
      f[3 * a + j] = (r2[3 * a + 0] * m0 + r2[3 * a + 1] * m1 + r2[3 * a + 2] * m2) / (s2 * s1);
      norm += f[3 * a + j] * f[3 * a + j];
    }
  }
  if (!(norm > 0.0)) return false;
  const PointPair c =
      niter2(fx1 * ys[0] / z1, fy1 * ys[1] / z1, fx2 * ys[3] / z2, fy2 * ys[4] / z2, f);
  set_direction(dirs, r1, c.u1x / fx1, c.u1y / fy1);
  set_direction(dirs + 3, r2, c.u2x / fx2, c.u2y / fy2);
  return true;
}

}  // namespace

void triangulate(const double* rays_cam, const bool* usable, const std::int64_t* image_idx,
                 const std::int64_t* order, const std::int64_t* offsets,
                 std::int64_t num_points, const double* rotations, const double* centres,
                 const double* focal, int method, double* points, std::int8_t* status) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  parallel_for(num_points, kMinChunk, [&](std::int64_t begin, std::int64_t end) {
    // Per view of the current point: its unit ray in the camera, its world direction and
    // its camera. Grown (rarely) past 8 views; never shrunk.
    std::vector<double> ys(8 * 3), dirs(8 * 3);
    std::vector<std::int64_t> cams(8);
    for (std::int64_t p = begin; p < end; ++p) {
      double* point = points + 3 * p;
      point[0] = point[1] = point[2] = nan;
      status[p] = kTooFewViews;
      std::int64_t n = 0;
      for (std::int64_t q = offsets[p]; q < offsets[p + 1]; ++q) {
        const std::int64_t k = order[q];
        if (!usable[k]) continue;
        if (static_cast<std::size_t>(n) == cams.size()) {
          ys.resize(2 * ys.size());
          dirs.resize(2 * dirs.size());
          cams.resize(2 * cams.size());
        }
        const std::int64_t i = image_idx[k];
        const double* r = rotations + 9 * i;
        double y0 = rays_cam[3 * k], y1 = rays_cam[3 * k + 1], y2 = rays_cam[3 * k + 2];
        const double inv = 1.0 / std::sqrt(y0 * y0 + y1 * y1 + y2 * y2);
        y0 = y0 * inv;
        y1 = y1 * inv;
        y2 = y2 * inv;
        ys[3 * n] = y0;
        ys[3 * n + 1] = y1;
        ys[3 * n + 2] = y2;
        dirs[3 * n] = r[0] * y0 + r[3] * y1 + r[6] * y2;
        dirs[3 * n + 1] = r[1] * y0 + r[4] * y1 + r[7] * y2;
        dirs[3 * n + 2] = r[2] * y0 + r[5] * y1 + r[8] * y2;
        cams[n] = i;
        ++n;
      }
      if (n < 2) continue;
      // The frame of this point: centred on its camera centres, scaled by their spread.
      double g0 = 0.0, g1 = 0.0, g2 = 0.0;
      for (std::int64_t v = 0; v < n; ++v) {
        const double* c = centres + 3 * cams[v];
        g0 += c[0];
        g1 += c[1];
        g2 += c[2];
      }
      const double count = static_cast<double>(n);
      g0 = g0 / count;
      g1 = g1 / count;
      g2 = g2 / count;
      double spread = 0.0;
      for (std::int64_t v = 0; v < n; ++v) {
        const double* c = centres + 3 * cams[v];
        const double e0 = c[0] - g0, e1 = c[1] - g1, e2 = c[2] - g2;
        spread += e0 * e0 + e1 * e1 + e2 * e2;
      }
      const double scale = std::sqrt(spread / count);
      if (!(scale > kZeroBaseline * std::sqrt(g0 * g0 + g1 * g1 + g2 * g2))) {
        status[p] = kDegenerate;
        continue;
      }
      bool eigen = method == kLinear;
      if (method == kOptimal) {  // the corrected rays meet: their midpoint is exact
        eigen = !(n == 2 &&
                  optimal_rays(ys.data(), dirs.data(), cams.data(), rotations, centres, focal));
      }
      double a00 = 0.0, a01 = 0.0, a02 = 0.0, a11 = 0.0, a12 = 0.0, a22 = 0.0;
      double b0 = 0.0, b1 = 0.0, b2 = 0.0, cc = 0.0;
      const double inv_scale = 1.0 / scale;
      for (std::int64_t v = 0; v < n; ++v) {
        const double* c = centres + 3 * cams[v];
        const double u0 = (c[0] - g0) * inv_scale;
        const double u1 = (c[1] - g1) * inv_scale;
        const double u2 = (c[2] - g2) * inv_scale;
        const double d0 = dirs[3 * v], d1 = dirs[3 * v + 1], d2 = dirs[3 * v + 2];
        a00 += 1.0 - d0 * d0;
        a01 -= d0 * d1;
        a02 -= d0 * d2;
        a11 += 1.0 - d1 * d1;
        a12 -= d1 * d2;
        a22 += 1.0 - d2 * d2;
        const double du = d0 * u0 + d1 * u1 + d2 * u2;
        b0 -= u0 - d0 * du;  // b = -sum (I - d d^T) u
        b1 -= u1 - d1 * du;
        b2 -= u2 - d2 * du;
        cc += u0 * u0 + u1 * u1 + u2 * u2 - du * du;
      }
      const Solve3 mid = solve3(a00, a01, a02, a11, a12, a22, -b0, -b1, -b2);
      double x0 = mid.x0, x1 = mid.x1, x2 = mid.x2;
      const double det = mid.det;
      const double trace = a00 + a11 + a22;
      const double third = trace / 3.0;
      if (!(det > kParallelDet * (third * (third * third)))) {
        status[p] = kDegenerate;
        continue;
      }
      if (eigen) {
        // Newton on the secular equation f(mu) = c - mu - b^T (A - mu I)^-1 b = 0 from
        // mu = 0 (the midpoint); each step is the Rayleigh quotient of (x, 1). f is
        // decreasing and concave left of A's smallest eigenvalue (its pole): the first
        // step overshoots the root, the next ones come back to it monotonically. A step
        // past the pole (det(A - mu I) <= 0) is halved.
        // Converged when the step moves x by < 1e-12 relative: |step| / lambda_min(A),
        // with lambda_min(A) >= det / (lambda_1 lambda_2) >= 4 det / trace^2.
        const double tolerance = 4e-12 * det / (trace * trace);
        double mu = 0.0;
        for (int it = 0; it < kEigenSteps; ++it) {
          const double xx = x0 * x0 + x1 * x1 + x2 * x2;
          double step = (cc - mu + b0 * x0 + b1 * x1 + b2 * x2) / (1.0 + xx);
          Solve3 shifted{};
          for (int h = 0; h < kHalvings; ++h) {
            shifted = solve3(a00 - mu - step, a01, a02, a11 - mu - step, a12, a22 - mu - step,
                             -b0, -b1, -b2);
            if (shifted.det > 0.0) break;
            step *= 0.5;
          }
          mu += step;
          x0 = shifted.x0;
          x1 = shifted.x1;
          x2 = shifted.x2;
          if (!(std::abs(step) > tolerance)) break;
        }
      }
      point[0] = g0 + scale * x0;
      point[1] = g1 + scale * x1;
      point[2] = g2 + scale * x2;
      if (std::isfinite(point[0] + point[1] + point[2])) {
        status[p] = kOk;
      } else {
        point[0] = point[1] = point[2] = nan;
        status[p] = kDegenerate;
      }
    }
  });
}

}  // namespace camgeo

#include "camera/pinhole_inverse.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "camera/simd.h"
#include "common/parallel.h"

// The AVX-512 copies must not contract a * b + c into an FMA (see camera/simd.h).
#if CAMGEO_SIMD_DISPATCH
#pragma GCC optimize("fp-contract=off")
#endif

namespace camgeo {
namespace {

// Points are inverted in blocks of this many: the scratch arrays stay in the L1 cache,
// the table look-ups (gathers: none in SSE2, slow elsewhere) run in their own short
// loops, and the arithmetic loops between them are branch-free so that GCC vectorizes
// them (at each width of camera/simd.h). The few points a block's main pass does not certify go to the fallback.
constexpr int kBlock = 256;
// Blocks per thread at least (16384 points, ~0.4 ms): below that a thread costs more.
constexpr std::int64_t kMinBlocksPerThread = 64;

// The coefficients by name, read once per block (scalars the vectorized loops broadcast).
struct Coefficients {
  double k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4;
  explicit Coefficients(const double* k)
      : k1(k[0]), k2(k[1]), p1(k[2]), p2(k[3]), k3(k[4]), k4(k[5]), k5(k[6]), k6(k[7]),
        s1(k[8]), s2(k[9]), s3(k[10]), s4(k[11]) {}
};

// h(c) = c N(c^2 q) - D(c^2 q), dh/dc and D (see pinhole._radial_h).
CAMGEO_ALWAYS_INLINE void radial_eval(double c, double q, const Coefficients& k, double& h, double& h_prime,
                        double& d) {
  const double s = c * c * q;
  const double n = 1.0 + s * (k.k1 + s * (k.k2 + s * k.k3));
  const double n_prime = k.k1 + s * (2.0 * k.k2 + 3.0 * k.k3 * s);
  d = 1.0 + s * (k.k4 + s * (k.k5 + s * k.k6));
  const double d_prime = k.k4 + s * (2.0 * k.k5 + 3.0 * k.k6 * s);
  h = c * n - d;
  h_prime = n + 2.0 * s * n_prime - 2.0 * c * q * d_prime;
}

// The lens map before the tilt and its Jacobian (see pinhole._plane).
struct PlaneValue {
  double xpp, ypp, j11, j12, j21, j22;
};

CAMGEO_ALWAYS_INLINE PlaneValue plane_eval(double x, double y, const Coefficients& k) {
  const double s = x * x + y * y;
  const double n = 1.0 + s * (k.k1 + s * (k.k2 + s * k.k3));
  const double n_prime = k.k1 + s * (2.0 * k.k2 + 3.0 * k.k3 * s);
  const double inv_d = 1.0 / (1.0 + s * (k.k4 + s * (k.k5 + s * k.k6)));
  const double f = n * inv_d;
  const double d_prime = k.k4 + s * (2.0 * k.k5 + 3.0 * k.k6 * s);
  const double fp = (n_prime - f * d_prime) * inv_d;
  const double xy2 = 2.0 * x * y;
  PlaneValue out;
  out.xpp = x * f + k.p1 * xy2 + k.p2 * (s + 2.0 * x * x) + s * (k.s1 + k.s2 * s);
  out.ypp = y * f + k.p1 * (s + 2.0 * y * y) + k.p2 * xy2 + s * (k.s3 + k.s4 * s);
  const double two_fp = 2.0 * fp;
  const double cross = fp * xy2 + 2.0 * (k.p1 * x + k.p2 * y);
  const double q1 = 2.0 * k.s1 + 4.0 * k.s2 * s;
  const double q3 = 2.0 * k.s3 + 4.0 * k.s4 * s;
  out.j11 = f + two_fp * x * x + 2.0 * k.p1 * y + 6.0 * k.p2 * x + q1 * x;
  out.j12 = cross + q1 * y;
  out.j21 = cross + q3 * x;
  out.j22 = f + two_fp * y * y + 6.0 * k.p1 * y + 2.0 * k.p2 * x + q3 * y;
  return out;
}

// The tangential and prism part of the lens map (see pinhole._tangential).
CAMGEO_ALWAYS_INLINE void tangential(double x, double y, const Coefficients& k, double& dx, double& dy) {
  const double s = x * x + y * y;
  const double xy2 = 2.0 * x * y;
  dx = k.p1 * xy2 + k.p2 * (s + 2.0 * x * x) + s * (k.s1 + k.s2 * s);
  dy = k.p1 * (s + 2.0 * y * y) + k.p2 * xy2 + s * (k.s3 + k.s4 * s);
}

CAMGEO_ALWAYS_INLINE double table_scale(double q, const PinholeLens& lens) {
  const std::int64_t size = lens.table_size;
  double position = std::min(q * lens.q_scale, static_cast<double>(size) - 1.0);
  // Only a NaN target lands here (q >= 0): any entry serves, the certificate fails.
  if (!(position >= 0.0)) position = 0.0;
  const std::int64_t index = std::min(static_cast<std::int64_t>(position), size - 2);
  return lens.table[index] + (position - static_cast<double>(index)) * lens.slope[index];
}

CAMGEO_ALWAYS_INLINE double radial_step(double c, double q, const Coefficients& k) {
  double h, h_prime, d;
  radial_eval(c, q, k, h, h_prime, d);
  return c - h / h_prime;
}

CAMGEO_ALWAYS_INLINE void plane_step(double& x, double& y, double xpp, double ypp, const Coefficients& k) {
  const PlaneValue p = plane_eval(x, y, k);
  const double rx = p.xpp - xpp;
  const double ry = p.ypp - ypp;
  const double inv_det = 1.0 / (p.j11 * p.j22 - p.j12 * p.j21);
  const double nx = x - (p.j22 * rx - p.j12 * ry) * inv_det;
  const double ny = y - (p.j11 * ry - p.j21 * rx) * inv_det;
  x = nx;
  y = ny;
}

// Newton kept inside the bracket [0, r_max / rho] where h is monotone; bisection elsewhere.
bool radial_bracketed(double& c, double q, const Coefficients& k, double s_max, double tol2,
                      std::int64_t steps) {
  const double rho = std::sqrt(q);
  double top;
  if (std::isfinite(s_max)) {
    top = std::sqrt(s_max);
  } else {
    top = 1.0;
    for (int i = 0; i < 64; ++i) {
      double h, h_prime, d;
      radial_eval(top / rho, q, k, h, h_prime, d);
      if (h >= 0) break;
      top *= 2.0;
    }
  }
  double low = 0.0;
  double high = top / rho;
  if (!(c > low && c < high)) c = 0.5 * (low + high);
  for (std::int64_t step = 0; step < steps; ++step) {
    double h, h_prime, d;
    radial_eval(c, q, k, h, h_prime, d);
    if (q * h * h <= tol2 * (1.0 + q) * d * d) return c * c * q < s_max;
    if (h < 0) {
      low = c;
    } else if (h > 0) {
      high = c;
    }
    const double newton =
        h_prime != 0 ? c - h / h_prime : std::numeric_limits<double>::quiet_NaN();
    if (step % 4 != 3 && newton > low && newton < high) {
      c = newton;
    } else {
      c = 0.5 * (low + high);
    }
  }
  return false;
}

// Newton with backtracking on the residual of the 2-D map, from (x, y).
bool plane_damped(double& x, double& y, double tx, double ty, const Coefficients& k,
                  double s_max, double bound, std::int64_t steps, std::int64_t backtracks) {
  if (!(std::isfinite(x) && std::isfinite(y))) {
    x = 0.0;
    y = 0.0;
  }
  PlaneValue p = plane_eval(x, y, k);
  double rx = p.xpp - tx;
  double ry = p.ypp - ty;
  double cost = rx * rx + ry * ry;
  for (std::int64_t step = 0; step < steps; ++step) {
    if (cost <= bound) break;
    const double det = p.j11 * p.j22 - p.j12 * p.j21;
    if (det == 0) break;
    const double dx = (p.j22 * rx - p.j12 * ry) / det;
    const double dy = (p.j11 * ry - p.j21 * rx) / det;
    double alpha = 1.0;
    bool accepted = false;
    for (std::int64_t b = 0; b < backtracks; ++b) {
      const double nx = x - alpha * dx;
      const double ny = y - alpha * dy;
      const PlaneValue e = plane_eval(nx, ny, k);
      const double ex = e.xpp - tx;
      const double ey = e.ypp - ty;
      const double new_cost = ex * ex + ey * ey;
      if (new_cost < cost) {
        x = nx;
        y = ny;
        rx = ex;
        ry = ey;
        cost = new_cost;
        p = e;
        accepted = true;
        break;
      }
      alpha *= 0.5;
    }
    if (!accepted) break;
  }
  return cost <= bound && x * x + y * y < s_max;
}

// The points the main pass did not certify: bracketed or damped Newton.
bool fallback(double xpp, double ypp, const PinholeLens& lens, const Coefficients& k,
              double tol2, double& x, double& y) {
  const double q = xpp * xpp + ypp * ypp;
  double c = table_scale(q, lens);
  if (lens.radial_only) {
    if (!(q < lens.q_max)) {
      x = 0.0;
      y = 0.0;
      return false;
    }
    const bool ok = radial_bracketed(c, q, k, lens.s_max, tol2, lens.bracket_steps);
    x = c * xpp;
    y = c * ypp;
    return ok;
  }
  x = c * xpp;
  y = c * ypp;
  return plane_damped(x, y, xpp, ypp, k, lens.s_max, tol2 * (1.0 + q), lens.damped_steps,
                      lens.backtracks);
}

// The scratch of one block (on the stack of the thread that inverts it).
struct Block {
  double xd[kBlock], yd[kBlock];     // in: the distorted points
  double x[kBlock], y[kBlock];       // out: the points on the normalized plane
  double ok[kBlock];                 // out: 1 where certified, else 0 (x = y = 0); a double
                                     // mask: every loop works on one element width
  double xpp[kBlock], ypp[kBlock];   // the targets of the lens map before the tilt
  double q[kBlock], c[kBlock];       // their squared radius, the radial scale
  double tx[kBlock], ty[kBlock];     // 2-D lenses: the targets less the tangential terms
  double front[kBlock];              // 1 where in front of the tilt's horizon
};

// Invert the lens at b.xd[:m], b.yd[:m] into b.x, b.y, b.ok.
CAMGEO_ALWAYS_INLINE void invert_block(const PinholeLens& lens, Block& b, int m) {
  const Coefficients k(lens.k);
  const double s_max = lens.s_max;
  const double tol2 = lens.tol * lens.tol;
  double* __restrict xpp = b.xpp;
  double* __restrict ypp = b.ypp;
  double* __restrict q = b.q;
  double* __restrict c = b.c;
  double* __restrict tx = b.tx;
  double* __restrict ty = b.ty;
  double* __restrict front = b.front;
  double* __restrict x = b.x;
  double* __restrict y = b.y;
  double* __restrict ok = b.ok;
  const double* __restrict xd = b.xd;
  const double* __restrict yd = b.yd;
  if (lens.has_tilt) {
    const double t0 = lens.tilt[0], t1 = lens.tilt[1], t2 = lens.tilt[2];
    const double t3 = lens.tilt[3], t4 = lens.tilt[4], t5 = lens.tilt[5];
    // The tilt's closed-form inverse (see pinhole._untilt). The division by W is
    // unconditional: behind the horizon (W <= 0) the point is invalid whatever the
    // quotient (the reference divides by 1 there; a division by a select is a branch
    // that GCC does not vectorize).
    for (int j = 0; j < m; ++j) {
      const double mm = xd[j] / t0;
      const double nn = (yd[j] - t1 * mm) / t2;
      const double denominator = 1.0 - t3 * mm - t4 * nn;
      const double w = t5 / denominator;
      xpp[j] = w * mm;
      ypp[j] = w * nn;
      front[j] = denominator > 0 ? 1.0 : 0.0;
    }
  } else {
    for (int j = 0; j < m; ++j) {
      xpp[j] = xd[j];
      ypp[j] = yd[j];
      front[j] = 1.0;
    }
  }
  for (int j = 0; j < m; ++j) q[j] = xpp[j] * xpp[j] + ypp[j] * ypp[j];
  for (int j = 0; j < m; ++j) c[j] = table_scale(q[j], lens);
  if (lens.radial_only) {
    for (int j = 0; j < m; ++j) {
      // Two Newton steps on the radial scale and the certificate.
      const double cj = radial_step(radial_step(c[j], q[j], k), q[j], k);
      double h, h_prime, d;
      radial_eval(cj, q[j], k, h, h_prime, d);
      const bool good = (q[j] * h * h <= tol2 * (1.0 + q[j]) * d * d) &
                        (cj * cj * q[j] < s_max) & (front[j] > 0);
      x[j] = cj * xpp[j];
      y[j] = cj * ypp[j];
      ok[j] = good ? 1.0 : 0.0;
    }
  } else {
    // First-order removal of the tangential and prism terms from the target, then the
    // radial table again: the guess is then good to ~1e-5 and two Newton steps reach
    // rounding.
    for (int j = 0; j < m; ++j) {
      double dx, dy;
      tangential(c[j] * xpp[j], c[j] * ypp[j], k, dx, dy);
      tx[j] = xpp[j] - dx;
      ty[j] = ypp[j] - dy;
    }
    for (int j = 0; j < m; ++j) c[j] = table_scale(tx[j] * tx[j] + ty[j] * ty[j], lens);
    for (int j = 0; j < m; ++j) {
      // Two 2-D Newton steps on the lens map and the certificate.
      double xj = c[j] * tx[j];
      double yj = c[j] * ty[j];
      plane_step(xj, yj, xpp[j], ypp[j], k);
      plane_step(xj, yj, xpp[j], ypp[j], k);
      const PlaneValue p = plane_eval(xj, yj, k);
      const double rx = p.xpp - xpp[j];
      const double ry = p.ypp - ypp[j];
      const bool good = (rx * rx + ry * ry <= tol2 * (1.0 + q[j])) &
                        (xj * xj + yj * yj < s_max) & (front[j] > 0);
      x[j] = xj;
      y[j] = yj;
      ok[j] = good ? 1.0 : 0.0;
    }
  }
  for (int j = 0; j < m; ++j) {
    if (ok[j] > 0) continue;
    bool good = false;
    if (front[j] > 0) good = fallback(xpp[j], ypp[j], lens, k, tol2, x[j], y[j]);
    if (!good) {
      x[j] = 0.0;
      y[j] = 0.0;
    }
    ok[j] = good ? 1.0 : 0.0;
  }
}

// 1 / sqrt(x^2 + y^2 + 1) for j < m (vectorized, camera/simd.h's sqrt_loop).
CAMGEO_ALWAYS_INLINE void inverse_norms(const double* __restrict x, const double* __restrict y,
                                        int m, double* __restrict out) {
  double root[kBlock];
  for (int j = 0; j < m; ++j) out[j] = x[j] * x[j] + y[j] * y[j] + 1.0;
  sqrt_loop(out, m, root);
  for (int j = 0; j < m; ++j) out[j] = 1.0 / root[j];
}

// Unproject the blocks [first, last) of pixels (n, 2).
CAMGEO_ALWAYS_INLINE void unproject_blocks(const PinholeLens& lens, const double* intrinsics,
                                           const double* pixels, std::int64_t n, double* rays,
                                           bool* valid, std::int64_t first, std::int64_t last) {
  const double fx = intrinsics[0], fy = intrinsics[1], cx = intrinsics[2], cy = intrinsics[3];
  const double skew = intrinsics[4];
  Block b;
  double inv_norm[kBlock];
  for (std::int64_t i = first; i < last; ++i) {
    const std::int64_t start = i * kBlock;
    const int m = static_cast<int>(std::min<std::int64_t>(kBlock, n - start));
    const double* __restrict in = pixels + 2 * start;
    for (int j = 0; j < m; ++j) {
      const double yd = (in[2 * j + 1] - cy) / fy;
      b.yd[j] = yd;
      b.xd[j] = (in[2 * j] - cx - skew * yd) / fx;
    }
    invert_block(lens, b, m);
    inverse_norms(b.x, b.y, m, inv_norm);
    double* __restrict out = rays + 3 * start;
    bool* __restrict ok = valid + start;
    for (int j = 0; j < m; ++j) {
      out[3 * j] = b.x[j] * inv_norm[j];
      out[3 * j + 1] = b.y[j] * inv_norm[j];
      out[3 * j + 2] = inv_norm[j];
    }
    for (int j = 0; j < m; ++j) ok[j] = static_cast<bool>(static_cast<int>(b.ok[j]));
  }
}

// Undistort the blocks [first, last) of distorted (n, 2).
CAMGEO_ALWAYS_INLINE void undistort_blocks(const PinholeLens& lens, const double* distorted,
                                           std::int64_t n, double* normalized, bool* valid,
                                           std::int64_t first, std::int64_t last) {
  Block b;
  for (std::int64_t i = first; i < last; ++i) {
    const std::int64_t start = i * kBlock;
    const int m = static_cast<int>(std::min<std::int64_t>(kBlock, n - start));
    const double* __restrict in = distorted + 2 * start;
    for (int j = 0; j < m; ++j) {
      b.xd[j] = in[2 * j];
      b.yd[j] = in[2 * j + 1];
    }
    invert_block(lens, b, m);
    double* __restrict out = normalized + 2 * start;
    bool* __restrict ok = valid + start;
    for (int j = 0; j < m; ++j) {
      out[2 * j] = b.x[j];
      out[2 * j + 1] = b.y[j];
    }
    for (int j = 0; j < m; ++j) ok[j] = static_cast<bool>(static_cast<int>(b.ok[j]));
  }
}

// One copy of the loops per vector width (camera/simd.h).
#define CAMGEO_PINHOLE_COPY(suffix, target)                                                  \
  target void unproject_##suffix(const PinholeLens& lens, const double* intrinsics,           \
                                 const double* pixels, std::int64_t n, double* rays,          \
                                 bool* valid, std::int64_t first, std::int64_t last) {        \
    unproject_blocks(lens, intrinsics, pixels, n, rays, valid, first, last);                  \
  }                                                                                          \
  target void undistort_##suffix(const PinholeLens& lens, const double* distorted,            \
                                 std::int64_t n, double* normalized, bool* valid,             \
                                 std::int64_t first, std::int64_t last) {                     \
    undistort_blocks(lens, distorted, n, normalized, valid, first, last);                     \
  }

CAMGEO_PINHOLE_COPY(sse2, )
CAMGEO_PINHOLE_COPY(avx2, CAMGEO_TARGET_AVX2)
CAMGEO_PINHOLE_COPY(avx512, CAMGEO_TARGET_AVX512)
#undef CAMGEO_PINHOLE_COPY

std::int64_t block_count(std::int64_t n) { return (n + kBlock - 1) / kBlock; }

}  // namespace

void pinhole_unproject(const PinholeLens& lens, const double* intrinsics, const double* pixels,
                       std::int64_t n, double* rays, bool* valid) {
  const auto blocks = widest_copy(&unproject_sse2, &unproject_avx2, &unproject_avx512);
  parallel_for(block_count(n), kMinBlocksPerThread, [&](std::int64_t first, std::int64_t last) {
    blocks(lens, intrinsics, pixels, n, rays, valid, first, last);
  });
}

void pinhole_undistort(const PinholeLens& lens, const double* distorted, std::int64_t n,
                       double* normalized, bool* valid) {
  const auto blocks = widest_copy(&undistort_sse2, &undistort_avx2, &undistort_avx512);
  parallel_for(block_count(n), kMinBlocksPerThread, [&](std::int64_t first, std::int64_t last) {
    blocks(lens, distorted, n, normalized, valid, first, last);
  });
}

}  // namespace camgeo

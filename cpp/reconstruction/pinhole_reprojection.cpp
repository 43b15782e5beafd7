#include "reconstruction/pinhole_reprojection.h"

#include <cmath>

#include "common/parallel.h"

namespace camgeo {

namespace {

// A point this close to (or behind) the camera plane divides by this depth instead: its
// residual is huge but finite, so the optimizer rejects the step that put it there
// instead of stopping on a NaN.
constexpr double kMinDepth = 1e-12;
// Observations per thread at least: one costs 25-50 ns, so that a chunk takes ~1 ms, well
// above a thread start (~20 µs on an idle machine, up to milliseconds on a loaded one,
// measured on the shared 2-core machine: 20 cameras x 5,000 points stay on one thread).
constexpr std::int64_t kMinChunk = 32768;

inline double safe_depth(double z) { return std::abs(z) < kMinDepth ? kMinDepth : z; }

// Observation o's point in its camera, q = R X + t (depth: q_z before safe_depth), with its
// camera's rotation (row-major) and parameters.
struct CameraPoint {
  const double* r;
  const double* k;
  double qx, qy, depth;
};

inline CameraPoint camera_point(const PinholeObservations& obs, std::int64_t o) {
  const std::int64_t j = obs.point_idx[o];
  const std::int64_t i = obs.image_idx[o];
  const double* r = obs.rotations + 9 * i;
  const double* t = obs.translations + 3 * i;
  const double px = obs.points[3 * j];
  const double py = obs.points[3 * j + 1];
  const double pz = obs.points[3 * j + 2];
  return {r, obs.params + 16 * i, r[0] * px + r[1] * py + r[2] * pz + t[0],
          r[3] * px + r[4] * py + r[5] * pz + t[1], r[6] * px + r[7] * py + r[8] * pz + t[2]};
}

void residuals_range(const PinholeObservations& obs, double* out, double* depths,
                     std::int64_t begin, std::int64_t end) {
  for (std::int64_t o = begin; o < end; ++o) {
    const CameraPoint q = camera_point(obs, o);
    const double* k = q.k;
    const double depth = q.depth;
    const double qz = safe_depth(depth);
    const double x = q.qx / qz;
    const double y = q.qy / qz;
    const double s = x * x + y * y;
    const double num = 1.0 + s * (k[4] + s * (k[5] + s * k[8]));
    const double den = 1.0 + s * (k[9] + s * (k[10] + s * k[11]));
    const double f = num / den;
    const double xy2 = 2.0 * x * y;
    const double xpp = x * f + k[6] * xy2 + k[7] * (s + 2.0 * x * x) + s * (k[12] + k[13] * s);
    const double ypp = y * f + k[6] * (s + 2.0 * y * y) + k[7] * xy2 + s * (k[14] + k[15] * s);
    out[2 * o] = k[0] * xpp + k[2] - obs.pixels[2 * o];
    out[2 * o + 1] = k[1] * ypp + k[3] - obs.pixels[2 * o + 1];
    if (depths != nullptr) depths[o] = depth;
  }
}

// s^n for n in 1..3 as exponentiation by squaring computes it (the numba kernel's s ** n).
inline double small_power(double s, std::int64_t n) {
  if (n == 1) return s;
  const double s2 = s * s;
  return n == 2 ? s2 : s * s2;
}

void reprojection_range(const PinholeObservations& obs, const std::int64_t* refined,
                        std::int64_t num_refined, double* residuals, double* d_pose,
                        double* d_point, double* d_intrinsics, std::int64_t begin,
                        std::int64_t end) {
  for (std::int64_t o = begin; o < end; ++o) {
    const CameraPoint q = camera_point(obs, o);
    const double* r = q.r;
    const double* k = q.k;
    const double qx = q.qx;
    const double qy = q.qy;
    const double qz = safe_depth(q.depth);
    const double fx = k[0], fy = k[1];
    const double k1 = k[4], k2 = k[5], p1 = k[6], p2 = k[7], k3 = k[8];
    const double k4 = k[9], k5 = k[10], k6 = k[11];
    const double s1 = k[12], s2 = k[13], s3 = k[14], s4 = k[15];
    const double inv_z = 1.0 / qz;
    const double x = qx * inv_z;
    const double y = qy * inv_z;
    const double s = x * x + y * y;
    const double num = 1.0 + s * (k1 + s * (k2 + s * k3));
    const double inv_den = 1.0 / (1.0 + s * (k4 + s * (k5 + s * k6)));
    const double f = num * inv_den;
    const double num_p = k1 + s * (2.0 * k2 + 3.0 * k3 * s);
    const double den_p = k4 + s * (2.0 * k5 + 3.0 * k6 * s);
    const double fp = (num_p - f * den_p) * inv_den;
    const double xy2 = 2.0 * x * y;
    const double xpp = x * f + p1 * xy2 + p2 * (s + 2.0 * x * x) + s * (s1 + s2 * s);
    const double ypp = y * f + p1 * (s + 2.0 * y * y) + p2 * xy2 + s * (s3 + s4 * s);
    residuals[2 * o] = fx * xpp + k[2] - obs.pixels[2 * o];
    residuals[2 * o + 1] = fy * ypp + k[3] - obs.pixels[2 * o + 1];
    // d (x", y") / d (x, y)
    const double two_fp = 2.0 * fp;
    const double cross = fp * xy2 + 2.0 * (p1 * x + p2 * y);
    const double q1 = 2.0 * s1 + 4.0 * s2 * s;
    const double q3 = 2.0 * s3 + 4.0 * s4 * s;
    const double j11 = f + two_fp * x * x + 2.0 * p1 * y + 6.0 * p2 * x + q1 * x;
    const double j12 = cross + q1 * y;
    const double j21 = cross + q3 * x;
    const double j22 = f + two_fp * y * y + 6.0 * p1 * y + 2.0 * p2 * x + q3 * y;
    // d pixel / d (x, y), then / d point_cam through x = X / Z, y = Y / Z.
    const double a11 = fx * j11 * inv_z;
    const double a12 = fx * j12 * inv_z;
    const double a21 = fy * j21 * inv_z;
    const double a22 = fy * j22 * inv_z;
    const double b13 = -(a11 * x + a12 * y);
    const double b23 = -(a21 * x + a22 * y);
    // d point_cam / d point_world = R; d point_cam / d (v, omega) = [I | -hat(p_cam)].
    double* dp = d_point + 6 * o;
    for (int c = 0; c < 3; ++c) {
      dp[c] = a11 * r[c] + a12 * r[3 + c] + b13 * r[6 + c];
      dp[3 + c] = a21 * r[c] + a22 * r[3 + c] + b23 * r[6 + c];
    }
    double* dq = d_pose + 12 * o;
    dq[0] = a11;
    dq[1] = a12;
    dq[2] = b13;
    dq[6] = a21;
    dq[7] = a22;
    dq[8] = b23;
    // -hat(q) = [[0, qz, -qy], [-qz, 0, qx], [qy, -qx, 0]]
    dq[3] = -a12 * qz + b13 * qy;
    dq[4] = a11 * qz - b13 * qx;
    dq[5] = -a11 * qy + a12 * qx;
    dq[9] = -a22 * qz + b23 * qy;
    dq[10] = a21 * qz - b23 * qx;
    dq[11] = -a21 * qy + a22 * qx;
    double* di = d_intrinsics + 2 * num_refined * o;
    for (std::int64_t c = 0; c < num_refined; ++c) {
      const std::int64_t column = refined[c];
      double du = 0.0;
      double dv = 0.0;
      if (column == kTiedF) {
        du = xpp;
        dv = ypp;
      } else if (column == 0) {
        du = xpp;
      } else if (column == 1) {
        dv = ypp;
      } else if (column == 2) {
        du = 1.0;
      } else if (column == 3) {
        dv = 1.0;
      } else {
        double dx = 0.0;
        double dy = 0.0;
        const std::int64_t coefficient = column - 4;
        if (coefficient == 0) {  // k1
          dx = x * s * inv_den;
          dy = y * s * inv_den;
        } else if (coefficient == 1) {  // k2
          dx = x * s * s * inv_den;
          dy = y * s * s * inv_den;
        } else if (coefficient == 2) {  // p1
          dx = xy2;
          dy = s + 2.0 * y * y;
        } else if (coefficient == 3) {  // p2
          dx = s + 2.0 * x * x;
          dy = xy2;
        } else if (coefficient == 4) {  // k3
          dx = x * s * s * s * inv_den;
          dy = y * s * s * s * inv_den;
        } else if (coefficient <= 7) {  // k4, k5, k6: -f s^n / D
          const double power = small_power(s, coefficient - 4);
          dx = -x * f * power * inv_den;
          dy = -y * f * power * inv_den;
        } else if (coefficient == 8) {  // s1
          dx = s;
        } else if (coefficient == 9) {  // s2
          dx = s * s;
        } else if (coefficient == 10) {  // s3
          dy = s;
        } else if (coefficient == 11) {  // s4
          dy = s * s;
        }
        du = fx * dx;
        dv = fy * dy;
      }
      di[c] = du;
      di[num_refined + c] = dv;
    }
  }
}

}  // namespace

void pinhole_residuals(const PinholeObservations& obs, double* residuals, double* depths) {
  parallel_for(obs.num_observations, kMinChunk, [&](std::int64_t begin, std::int64_t end) {
    residuals_range(obs, residuals, depths, begin, end);
  });
}

void pinhole_reprojection(const PinholeObservations& obs, const std::int64_t* refined,
                          std::int64_t num_refined, double* residuals, double* d_pose,
                          double* d_point, double* d_intrinsics) {
  parallel_for(obs.num_observations, kMinChunk, [&](std::int64_t begin, std::int64_t end) {
    reprojection_range(obs, refined, num_refined, residuals, d_pose, d_point, d_intrinsics,
                       begin, end);
  });
}

}  // namespace camgeo

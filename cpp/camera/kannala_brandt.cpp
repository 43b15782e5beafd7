#include "camera/kannala_brandt.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "common/parallel.h"

namespace camgeo {

namespace {

// Below this t^2 = (r / z)^2, theta / r and its derivative come from their series
// (kannala_brandt._SERIES_T2); below this theta^2, sin, cos and tan over theta do
// (_SERIES_THETA2).
constexpr double kSeriesT2 = 1e-4;
constexpr double kSeriesTheta2 = 1e-4;
constexpr double kHalfPi = 1.5707963267948966;
// Points per thread chunk: tens of microseconds of work, worth a thread start.
constexpr std::int64_t kChunk = 16384;

inline Pair splat(double x) { return Pair{x, x}; }
inline Pair select(Mask m, Pair a, Pair b) {
  return reinterpret_cast<Pair>((reinterpret_cast<Mask>(a) & m) |
                                (reinterpret_cast<Mask>(b) & ~m));
}
inline Pair clamp(Pair x, Pair low, Pair high) {
  return select(x > high, high, select(x < low, low, x));
}
inline Pair magnitude(Pair x) {
  const std::int64_t bits = 0x7fffffffffffffff;
  return reinterpret_cast<Pair>(reinterpret_cast<Mask>(x) & Mask{bits, bits});
}

struct Poly {
  double k1, k2, k3, k4;
  // theta_d / theta = 1 + k1 w + k2 w^2 + k3 w^3 + k4 w^4 (w = theta^2).
  template <typename T>
  T value(T w) const {
    return 1.0 + w * (k1 + w * (k2 + w * (k3 + w * k4)));
  }
  // Its derivative in w.
  double dw(double w) const { return k1 + w * (2 * k2 + w * (3 * k3 + w * (4 * k4))); }
  // d theta_d / d theta.
  template <typename T>
  T slope(T w) const {
    return 1.0 + w * (3 * k1 + w * (5 * k2 + w * (7 * k3 + w * (9 * k4))));
  }
};

// theta / r (q) and theta^2 (w) of a point, and with Jacobians dq / d(r^2), dw / d(r^2);
// exact at r = 0 (series in u = r^2 / z^2 near the positive optical axis).
template <bool kJacobians>
inline void angles(double r2, double z, double z2, double* q, double* w, double* dq,
                   double* dw) {
  if (z > 0 && r2 < kSeriesT2 * z2) {
    const double u = r2 / (z * z);
    const double a = 1 - u * (1.0 / 3 - u * (1.0 / 5 - u / 7));  // atan(t) / t
    *q = a / z;
    *w = u * a * a;
    if (kJacobians) {
      const double da = -1.0 / 3 + u * (2.0 / 5 - u * (3.0 / 7));
      *dq = da / (z * z * z);
      *dw = (a * a + 2 * u * a * da) / (z * z);
    }
  } else {
    const double r2_e = r2 == 0 ? 1.0 : r2;
    const double r_e = std::sqrt(r2_e);
    const double theta = std::atan2(r_e, z);
    const double q_e = theta / r_e;
    *q = q_e;
    *w = theta * theta;
    if (kJacobians) {
      const double rho2_e = r2_e + z2;
      *dq = (z / rho2_e - q_e) / (2 * r2_e);
      *dw = q_e * z / rho2_e;
    }
  }
}

template <bool kJacobians>
inline void project_point(const Poly& k, double theta_max2, double x, double y, double z,
                          double* xd, double* yd, bool* valid, double* q_out, double* w_out,
                          double* scale_out, double* scale_r2, double* scale_z) {
  const double r2 = x * x + y * y;
  const double z2 = z * z;
  double q, w, dq = 0, dw = 0;
  angles<kJacobians>(r2, z, z2, &q, &w, &dq, &dw);
  const double poly = k.value(w);
  const double scale = q * poly;
  *xd = scale * x;
  *yd = scale * y;
  *valid = (w < theta_max2) && !(r2 == 0 && z <= 0);
  if (kJacobians) {
    double rho2 = r2 + z2;
    rho2 = rho2 > 0 ? rho2 : 1.0;
    *q_out = q;
    *w_out = w;
    *scale_out = scale;
    *scale_r2 = dq * poly + q * k.dw(w) * dw;
    *scale_z = -k.slope(w) / rho2;
  }
}

// One point through lens: the pixel, and with kJacobians d pixel / d point into d_point
// (2x3 row-major) and, where pieces is not nullptr, (xd, yd, q, w) for d pixel / d params.
template <bool kJacobians>
inline bool project_one(const KannalaBrandtProjection& lens, double x, double y, double z,
                        double* pixel, double* d_point, double* pieces) {
  const Poly k{lens.k1, lens.k2, lens.k3, lens.k4};
  double xd, yd, q = 0, w = 0, scale = 0, scale_r2 = 0, scale_z = 0;
  bool valid;
  project_point<kJacobians>(k, lens.theta_max2, x, y, z, &xd, &yd, &valid, &q, &w, &scale,
                            &scale_r2, &scale_z);
  const double fx = lens.fx, fy = lens.fy, skew = lens.skew;
  pixel[0] = lens.has_skew ? fx * xd + skew * yd + lens.cx : fx * xd + lens.cx;
  pixel[1] = fy * yd + lens.cy;
  if (kJacobians) {
    // The distorted coordinates with respect to the point: scale = theta_d / r is a
    // function of r^2 and z.
    const double two_r2 = 2 * scale_r2;
    const double dxd_dx = scale + two_r2 * x * x;
    const double dxd_dy = two_r2 * x * y;
    const double dyd_dy = scale + two_r2 * y * y;
    const double dxd_dz = scale_z * x;
    const double dyd_dz = scale_z * y;
    double* dp = d_point;
    if (lens.has_skew) {
      dp[0] = fx * dxd_dx + skew * dxd_dy;
      dp[1] = fx * dxd_dy + skew * dyd_dy;
      dp[2] = fx * dxd_dz + skew * dyd_dz;
    } else {
      dp[0] = fx * dxd_dx;
      dp[1] = fx * dxd_dy;
      dp[2] = fx * dxd_dz;
    }
    dp[3] = fy * dxd_dy;
    dp[4] = fy * dyd_dy;
    dp[5] = fy * dyd_dz;
    if (pieces != nullptr) {
      pieces[0] = xd;
      pieces[1] = yd;
      pieces[2] = q;
      pieces[3] = w;
    }
  }
  return valid;
}

// Runs body(begin, end) on chunks of [0, n) (camgeo::parallel_for); each returns the sum
// of x - x over the inputs it read, 0 exactly when they are all finite (NaN otherwise).
// True when every input was finite.
template <typename Body>
bool run_chunks(std::int64_t n, const Body& body) {
  std::atomic<bool> finite{true};
  parallel_for(n, kChunk, [&](std::int64_t begin, std::int64_t end) {
    if (!(body(begin, end) == 0)) finite.store(false, std::memory_order_relaxed);
  });
  return finite.load(std::memory_order_relaxed);
}

}  // namespace

KannalaBrandtProjection kannala_brandt_projection(const double* params, int num_params,
                                                  double theta_max) {
  KannalaBrandtProjection lens{};
  lens.fx = params[0];
  lens.fy = params[1];
  lens.cx = params[2];
  lens.cy = params[3];
  lens.has_skew = num_params == 9;
  lens.skew = lens.has_skew ? params[4] : 0.0;
  lens.k1 = params[num_params - 4];
  lens.k2 = params[num_params - 3];
  lens.k3 = params[num_params - 2];
  lens.k4 = params[num_params - 1];
  lens.theta_max2 = theta_max * theta_max;
  return lens;
}

bool KannalaBrandtProjection::project(double x, double y, double z, double* pixel,
                                      double* d_point, double* pieces) const {
  if (d_point == nullptr) return project_one<false>(*this, x, y, z, pixel, nullptr, nullptr);
  return project_one<true>(*this, x, y, z, pixel, d_point, pieces);
}

KannalaBrandt::KannalaBrandt(const double* params, int num_params, double theta_max,
                             double radius_max, int max_steps, double tolerance, int table_size)
    : projection_(kannala_brandt_projection(params, num_params, theta_max)),
      fx_(params[0]),
      fy_(params[1]),
      cx_(params[2]),
      cy_(params[3]),
      skew_(num_params == 9 ? params[4] : 0.0),
      has_skew_(num_params == 9),
      num_params_(num_params),
      k1_(params[num_params - 4]),
      k2_(params[num_params - 3]),
      k3_(params[num_params - 2]),
      k4_(params[num_params - 1]),
      theta_max_(theta_max),
      theta_max2_(theta_max * theta_max),
      radius_max_(radius_max),
      max_steps_(max_steps),
      tolerance_(tolerance),
      table_size_(table_size) {}

bool KannalaBrandt::project(const double* points, std::int64_t n, double* pixels,
                            bool* valid) const {
  return run_chunks(n, [&](std::int64_t begin, std::int64_t end) {
    double probe = 0;
    for (std::int64_t i = begin; i < end; ++i) {
      const double* p = points + 3 * i;
      probe += (p[0] - p[0]) + (p[1] - p[1]) + (p[2] - p[2]);
      valid[i] = project_one<false>(projection_, p[0], p[1], p[2], pixels + 2 * i, nullptr,
                                    nullptr);
    }
    return probe;
  });
}

bool KannalaBrandt::project_jacobians(const double* points, std::int64_t n, double* pixels,
                                      bool* valid, double* d_points, double* d_params) const {
  const int np = num_params_;
  const int first = has_skew_ ? 5 : 4;
  return run_chunks(n, [&](std::int64_t begin, std::int64_t end) {
    double probe = 0;
    for (std::int64_t i = begin; i < end; ++i) {
      const double* p = points + 3 * i;
      const double x = p[0], y = p[1], z = p[2];
      probe += (x - x) + (y - y) + (z - z);
      double pieces[4];
      valid[i] = project_one<true>(projection_, x, y, z, pixels + 2 * i, d_points + 6 * i,
                                   pieces);
      const double xd = pieces[0], yd = pieces[1], q = pieces[2], w = pieces[3];
      // With respect to the parameters: d(xd, yd) / dk_i = q w^i (x, y).
      double* du = d_params + 2 * np * i;
      double* dv = du + np;
      du[0] = xd;
      du[1] = 0.0;
      du[2] = 1.0;
      du[3] = 0.0;
      dv[0] = 0.0;
      dv[1] = yd;
      dv[2] = 0.0;
      dv[3] = 1.0;
      if (has_skew_) {
        du[4] = yd;
        dv[4] = 0.0;
      }
      double qw = q;
      for (int j = 0; j < 4; ++j) {
        qw = qw * w;
        du[first + j] = has_skew_ ? (fx_ * x + skew_ * y) * qw : fx_ * qw * x;
        dv[first + j] = fy_ * qw * y;
      }
    }
    return probe;
  });
}

bool KannalaBrandt::distort(const double* normalized, std::int64_t n, double* distorted,
                            bool* valid) const {
  const Poly k{k1_, k2_, k3_, k4_};
  return run_chunks(n, [&](std::int64_t begin, std::int64_t end) {
    double probe = 0;
    for (std::int64_t i = begin; i < end; ++i) {
      const double a = normalized[2 * i], b = normalized[2 * i + 1];
      probe += (a - a) + (b - b);
      project_point<false>(k, theta_max2_, a, b, 1.0, distorted + 2 * i, distorted + 2 * i + 1,
                           valid + i, nullptr, nullptr, nullptr, nullptr, nullptr);
    }
    return probe;
  });
}

// theta in [0, theta_max] with theta_d(theta) = target, from the first guess theta, for
// kLanes points at once where active: Newton inside the bracket [lo, hi] that shrinks
// around the root (bisection where a step would leave it or the slope is not positive),
// each point until its step is at most tolerance relative (kannala_brandt._invert_theta_d,
// point by point). The lanes run in lockstep, a stopped lane frozen: the same result as
// one point at a time, with independent chains for the processor to overlap, and no
// branch on the sign of a residual (a coin toss that a branch mispredicts half the time).
void KannalaBrandt::theta_of_radius(const Pair* target, Pair* theta, Mask* active) const {
  const Poly k{k1_, k2_, k3_, k4_};
  Pair lo[kPairs], hi[kPairs];
  const Pair zero = splat(0.0), one = splat(1.0), half = splat(0.5), tolerance = splat(tolerance_);
  for (int p = 0; p < kPairs; ++p) {
    lo[p] = zero;
    hi[p] = splat(theta_max_);
    theta[p] = clamp(theta[p], lo[p], hi[p]);
  }
  for (int step = 0; step < max_steps_; ++step) {
    Mask any = Mask{0, 0};
    for (int p = 0; p < kPairs; ++p) {
      const Pair x = theta[p];
      const Pair w = x * x;
      const Pair residual = x * k.value(w) - target[p];
      const Pair slope = k.slope(w);
      const Pair low = select(residual < zero, x, lo[p]);
      const Pair high = select(residual > zero, x, hi[p]);
      const Mask positive = slope > zero;
      const Pair newton = x - residual / select(positive, slope, one);
      const Mask outside = ~positive | (newton < low) | (newton > high);
      const Pair next = select(outside, (low + high) * half, newton);  // = (low + high) / 2
      const Mask moving = magnitude(next - x) > tolerance * next;
      theta[p] = select(active[p], next, x);  // a stopped lane keeps its angle (its bracket
      lo[p] = low;                            // is not used again)
      hi[p] = high;
      active[p] = active[p] & moving;
      any = any | active[p];
    }
    if (!(any[0] | any[1])) break;
  }
}

void KannalaBrandt::build_table() {
  std::vector<double> table(static_cast<std::size_t>(table_size_) + kLanes);
  const double spacing = 1.0 / (table_size_ - 1);
  for (int j = 0; j < table_size_; j += kLanes) {
    Pair target[kPairs], theta[kPairs];
    Mask active[kPairs];
    for (int p = 0; p < kPairs; ++p) {
      for (int h = 0; h < 2; ++h) {
        const int at = j + 2 * p + h;
        target[p][h] = at < table_size_ ? radius_max_ * (at * spacing) : 0.0;
        // The first guess: the line through the last two entries (then clamped to
        // [0, theta_max]), a few steps from the root; theta_d = theta at the start.
        theta[p][h] = j < 2 ? std::min(target[p][h], theta_max_)
                            : table[j - 1] + (at - j + 1) * (table[j - 1] - table[j - 2]);
      }
      active[p] = Mask{-1, -1};
    }
    theta_of_radius(target, theta, active);
    for (int p = 0; p < kPairs; ++p) {
      table[j + 2 * p] = theta[p][0];
      table[j + 2 * p + 1] = theta[p][1];
    }
  }
  table.resize(static_cast<std::size_t>(table_size_));
  table[table_size_ - 1] = theta_max_;  // theta_d(theta_max) is a double root there
  table_ = std::move(table);
}

// For kLanes distorted points (xd, yd), in pairs: theta^2 (w), m = theta / theta_d, and
// whether the distorted radius is below radius_max (if not, the placeholder m =
// theta_max / theta_d: the angle theta_max in the point's direction).
void KannalaBrandt::solve_angles(const Pair* xd, const Pair* yd, Pair* w, Pair* m,
                                 Mask* valid) const {
  const Poly k{k1_, k2_, k3_, k4_};
  const Pair zero = splat(0.0), one = splat(1.0);
  const Pair step = splat(radius_max_ / (table_size_ - 1));
  const std::int64_t last = table_size_ - 2;
  Pair rd2[kPairs], radius[kPairs], theta[kPairs];
  for (int p = 0; p < kPairs; ++p) {
    rd2[p] = xd[p] * xd[p] + yd[p] * yd[p];
    radius[p] = Pair{std::sqrt(rd2[p][0]), std::sqrt(rd2[p][1])};
    valid[p] = radius[p] < splat(radius_max_);
    // The first guess: the table of theta at radii uniform on [0, radius_max]
    // (floor(position) by truncation: position >= 0).
    const Pair position = select(valid[p], radius[p] / step, zero);
    for (int h = 0; h < 2; ++h) {
      const std::int64_t index =
          std::min(std::max(static_cast<std::int64_t>(position[h]), std::int64_t{0}), last);
      const double fraction = position[h] - static_cast<double>(index);
      const double low = table_[static_cast<std::size_t>(index)];
      const double high = table_[static_cast<std::size_t>(index) + 1];
      theta[p][h] = low + fraction * (high - low);
    }
  }
  Mask active[kPairs];
  for (int p = 0; p < kPairs; ++p) active[p] = valid[p];
  theta_of_radius(radius, theta, active);
  const Pair theta_max = splat(theta_max_);
  for (int p = 0; p < kPairs; ++p) {
    // The last Newton step, on g(m) = m P(m^2 rd2) - 1 (no division by theta_d).
    const Pair m0 = one / k.value(theta[p] * theta[p]);
    const Pair w0 = m0 * m0 * rd2[p];
    const Pair g = m0 * k.value(w0) - one;
    const Pair slope = k.slope(w0);
    m[p] = m0 - g / select(slope > zero, slope, one);
    if (!(valid[p][0] & valid[p][1])) {
      m[p] = select(valid[p], m[p], theta_max / select(valid[p], one, radius[p]));
    }
    w[p] = m[p] * m[p] * rd2[p];
  }
}

// The inverse over [0, n) in blocks of kLanes points: load(a, b, &xd, &yd) reads points a
// and b as a pair of distorted normalized points and returns their x - x probe (see
// run_chunks); store(i, xd, yd, w, m, valid) writes point i from solve_angles' results.
template <typename Load, typename Store>
bool KannalaBrandt::invert(std::int64_t n, const Load& load, const Store& store) const {
  return run_chunks(n, [&](std::int64_t begin, std::int64_t end) {
    Pair probe = splat(0.0);
    for (std::int64_t i0 = begin; i0 < end; i0 += kLanes) {
      const int count = static_cast<int>(std::min<std::int64_t>(kLanes, end - i0));
      Pair xd[kPairs], yd[kPairs], w[kPairs], m[kPairs];
      Mask ok[kPairs];
      for (int p = 0; p < kPairs; ++p) {
        // A short block repeats its last point.
        probe += load(i0 + std::min(2 * p, count - 1), i0 + std::min(2 * p + 1, count - 1),
                      &xd[p], &yd[p]);
      }
      solve_angles(xd, yd, w, m, ok);
      for (int l = 0; l < count; ++l) {
        const int p = l / 2, h = l % 2;
        store(i0 + l, xd[p][h], yd[p][h], w[p][h], m[p][h], ok[p][h] != 0);
      }
    }
    return probe[0] + probe[1];
  });
}

bool KannalaBrandt::unproject(const double* pixels, std::int64_t n, double* rays,
                              bool* valid) const {
  const Pair c = Pair{cx_, cy_}, skew = splat(skew_), fx = splat(fx_), fy = splat(fy_);
  const auto load = [&](std::int64_t a, std::int64_t b, Pair* xd, Pair* yd) {
    const Pair first = Pair{pixels[2 * a], pixels[2 * a + 1]} - c;
    const Pair second = Pair{pixels[2 * b], pixels[2 * b + 1]} - c;
    *yd = Pair{first[1], second[1]} / fy;
    const Pair u = Pair{first[0], second[0]};
    *xd = has_skew_ ? (u - skew * *yd) / fx : u / fx;
    return (first - first) + (second - second);
  };
  const auto store = [&](std::int64_t i, double xd, double yd, double w, double m, bool ok) {
    double sinc, cos_theta;
    if (w < kSeriesTheta2) {
      sinc = 1 - w / 6 * (1 - w / 20 * (1 - w / 42));
      cos_theta = 1 - w / 2 * (1 - w / 12 * (1 - w / 30));
    } else {
      const double theta = std::sqrt(w);
      sinc = std::sin(theta) / theta;
      cos_theta = std::cos(theta);
    }
    const double factor = sinc * m;  // sin(theta) / theta_d
    rays[3 * i] = factor * xd;
    rays[3 * i + 1] = factor * yd;
    rays[3 * i + 2] = cos_theta;
    valid[i] = ok;
  };
  return invert(n, load, store);
}

bool KannalaBrandt::undistort(const double* distorted, std::int64_t n, double* normalized,
                              bool* valid) const {
  const auto load = [&](std::int64_t a, std::int64_t b, Pair* xd, Pair* yd) {
    *xd = Pair{distorted[2 * a], distorted[2 * b]};
    *yd = Pair{distorted[2 * a + 1], distorted[2 * b + 1]};
    return (*xd - *xd) + (*yd - *yd);
  };
  const auto store = [&](std::int64_t i, double xd, double yd, double w, double m, bool ok) {
    const bool in_plane = ok && w < kHalfPi * kHalfPi;
    // tan(theta) / theta_d; directions at 90 degrees or more keep the distorted point.
    double factor = 1.0;
    if (in_plane) {
      double tanc;
      if (w < kSeriesTheta2) {
        tanc = 1 + w * (1.0 / 3 + w * (2.0 / 15 + w * (17.0 / 315)));
      } else {
        const double theta = std::sqrt(w);
        tanc = std::tan(theta) / theta;
      }
      factor = tanc * m;
    }
    normalized[2 * i] = factor * xd;
    normalized[2 * i + 1] = factor * yd;
    valid[i] = in_plane;
  };
  return invert(n, load, store);
}

}  // namespace camgeo

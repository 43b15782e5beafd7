#include "pose/p3p.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "common/parallel.h"

namespace camgeo {

namespace {

using Eigen::Vector3d;

// A symmetric 3 x 3 matrix as its six entries (d00, d01, d02, d11, d12, d22).
using Sym3 = double[6];

// Relative residual of the three distance equations above which a refined solution is
// discarded (distances scaled to order 1): well-posed problems reach 1e-15.
constexpr double kResidualTol = 1e-8;
// |(x1 - x2) x (x1 - x3)|^2 below this times |x1 - x2|^2 |x1 - x3|^2 means collinear.
constexpr double kCollinearTol = 1e-20;
// Newton steps on the depths: one reaches rounding, the second catches harder samples.
constexpr int kNewtonSteps = 2;
constexpr double kPi = 3.14159265358979323846;

// Each formula keeps the order of operations of the reference (bit-equal results).
double det(const Sym3 d) {
  return d[0] * (d[3] * d[5] - d[4] * d[4]) - d[1] * (d[1] * d[5] - d[4] * d[2]) +
         d[2] * (d[1] * d[4] - d[3] * d[2]);
}

// trace(adj(A) B) for symmetric A, B.
double trace_adj(const Sym3 a, const Sym3 b) {
  double off = (a[2] * a[4] - a[1] * a[5]) * b[1] + (a[1] * a[4] - a[2] * a[3]) * b[2];
  off = off + (a[1] * a[2] - a[0] * a[4]) * b[4];
  return (a[3] * a[5] - a[4] * a[4]) * b[0] + (a[0] * a[5] - a[2] * a[2]) * b[3] +
         (a[0] * a[3] - a[1] * a[1]) * b[5] + 2.0 * off;
}

double principal_minors(const Sym3 d) {
  return (d[0] * d[3] - d[1] * d[1]) + (d[0] * d[5] - d[2] * d[2]) + (d[3] * d[5] - d[4] * d[4]);
}

Vector3d cross(const Vector3d& a, const Vector3d& b) {
  return Vector3d(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                  a[0] * b[1] - a[1] * b[0]);
}

double dot(const Vector3d& a, const Vector3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

Vector3d normalized(const Vector3d& a) {
  const double length = std::sqrt(dot(a, a));
  const double inv = 1.0 / (length > 0 ? length : 1.0);
  return Vector3d(a[0] * inv, a[1] * inv, a[2] * inv);
}

// The unit vector most nearly in the null space of a rank-2 symmetric matrix: the
// longest of the cross products of its rows (the others may vanish where two rows are
// nearly parallel).
Vector3d null_vector(const Sym3 d) {
  const Vector3d r0(d[0], d[1], d[2]), r1(d[1], d[3], d[4]), r2(d[2], d[4], d[5]);
  const Vector3d c01 = cross(r0, r1), c02 = cross(r0, r2), c12 = cross(r1, r2);
  const double n01 = dot(c01, c01), n02 = dot(c02, c02), n12 = dot(c12, c12);
  if (n01 >= n02 && n01 >= n12) return normalized(c01);
  if (n02 >= n12) return normalized(c02);
  return normalized(c12);
}

// u^T M v for a symmetric M.
double form(const Sym3 m, const Vector3d& u, const Vector3d& v) {
  return m[0] * u[0] * v[0] + m[3] * u[1] * v[1] + m[5] * u[2] * v[2] +
         m[1] * (u[0] * v[1] + u[1] * v[0]) + m[2] * (u[0] * v[2] + u[2] * v[0]) +
         m[4] * (u[1] * v[2] + u[2] * v[1]);
}

// Real roots of x^3 + b x^2 + c x + d: closed form (Cardano where one root is real, the
// trigonometric form where three are), then two Newton steps each. Returns how many
// roots were computed; real[i] says which of them are finite.
int cubic_roots(double b, double c, double d, double roots[3], bool real[3]) {
  const double p = c - b * b / 3.0;
  const double q = (2.0 * b * b * b - 9.0 * b * c) / 27.0 + d;
  const double disc = 0.25 * q * q + p * p * p / 27.0;
  int count;
  if (disc > 0) {
    const double sq = std::sqrt(disc);
    const double u = std::cbrt(-0.5 * q - (q >= 0 ? sq : -sq));
    const double v = u != 0 ? -p / (3.0 * u) : 0.0;
    roots[0] = u + v - b / 3.0;
    count = 1;
  } else {
    const double r = std::sqrt(std::max(-p / 3.0, 0.0));
    const double r3 = r > 0 ? r * r * r : 1.0;
    const double phi = std::acos(std::min(std::max(-0.5 * q / r3, -1.0), 1.0)) / 3.0;
    for (int i = 0; i < 3; ++i) {
      roots[i] = 2.0 * r * std::cos(phi - 2.0 * kPi / 3.0 * i) - b / 3.0;
    }
    count = 3;
  }
  for (int i = 0; i < count; ++i) {
    double root = roots[i];
    for (int step = 0; step < 2; ++step) {
      const double f = ((root + b) * root + c) * root + d;
      const double df = (3.0 * root + 2.0 * b) * root + c;
      if (df != 0) root = root - f / df;
    }
    roots[i] = root;
    real[i] = std::isfinite(root);
  }
  return count;
}

void set_identity(double* model) {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) model[i * 4 + j] = i == j ? 1.0 : 0.0;
  }
}

}  // namespace

int p3p(const double* rays, const double* points, double* models, bool* valid) {
  for (int k = 0; k < 4; ++k) {
    valid[k] = false;
    set_identity(models + 12 * k);
  }
  const Vector3d y1(rays[0], rays[1], rays[2]), y2(rays[3], rays[4], rays[5]),
      y3(rays[6], rays[7], rays[8]);
  const Vector3d x1(points[0], points[1], points[2]), x2(points[3], points[4], points[5]),
      x3(points[6], points[7], points[8]);
  const Vector3d d12(x1[0] - x2[0], x1[1] - x2[1], x1[2] - x2[2]);
  const Vector3d d13(x1[0] - x3[0], x1[1] - x3[1], x1[2] - x3[2]);
  const Vector3d d23(x2[0] - x3[0], x2[1] - x3[1], x2[2] - x3[2]);
  double a12 = dot(d12, d12), a13 = dot(d13, d13), a23 = dot(d23, d23);
  const Vector3d normal = cross(d12, d13);
  const double area2 = dot(normal, normal);
  if (!(area2 > kCollinearTol * a12 * a13)) return 0;
  // Distances of order 1: scale the squared distances by their mean.
  const double scale2 = (a12 + a13 + a23) / 3.0;
  a12 = a12 / scale2;
  a13 = a13 / scale2;
  a23 = a23 / scale2;
  const double c12 = dot(y1, y2), c13 = dot(y1, y3), c23 = dot(y2, y3);

  // D1 = a23 M12 - a12 M23 and D2 = a23 M13 - a13 M23, M12 = [[1, -c12, 0], [-c12, 1, 0],
  // [0, 0, 0]] and so on; det(D1 + g D2) = k3 g^3 + k2 g^2 + k1 g + k0.
  const Sym3 q1 = {a23, -a23 * c12, 0.0, a23 - a12, a12 * c23, -a12};
  const Sym3 q2 = {a23, 0.0, -a23 * c13, -a13, a13 * c23, a23 - a13};
  const double k3 = det(q2), k0 = det(q1);
  const double k2 = trace_adj(q2, q1), k1 = trace_adj(q1, q2);
  // Solve for g in D1 + g D2 where |k3| >= |k0|, else for h in h D1 + D2 (the reversed
  // cubic): the leading coefficient is the larger end.
  const bool forward = std::abs(k3) >= std::abs(k0);
  const double lead = forward ? k3 : k0;
  if (lead == 0) return 0;
  double roots[3];
  bool real[3];
  const int num_roots = cubic_roots((forward ? k2 : k1) / lead, (forward ? k1 : k2) / lead,
                                    (forward ? k0 : k3) / lead, roots, real);

  // Of the real roots, the one whose D0 has eigenvalues of opposite signs closest in
  // magnitude: -s+ s- / (s+^2 + s-^2), from the trace and the principal minors (det = 0).
  double best_quality = -std::numeric_limits<double>::infinity();
  Sym3 d0 = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  double best_alpha = 0.0, best_beta = 0.0;
  for (int i = 0; i < num_roots; ++i) {
    if (!real[i]) continue;
    double alpha = forward ? 1.0 : roots[i];
    double beta = forward ? roots[i] : 1.0;
    const double norm = std::max(std::abs(alpha), std::abs(beta));
    alpha = alpha / norm;
    beta = beta / norm;
    Sym3 e;
    for (int j = 0; j < 6; ++j) e[j] = alpha * q1[j] + beta * q2[j];
    const double trace = e[0] + e[3] + e[5];
    const double minors = principal_minors(e);
    const double spread = trace * trace - 2.0 * minors;
    if (!(spread > 0)) continue;
    const double quality = -minors / spread;
    if (quality > best_quality) {
      best_quality = quality;
      std::copy(e, e + 6, d0);
      best_alpha = alpha;
      best_beta = beta;
    }
  }
  if (!(best_quality > 0)) return 0;

  // D0 = s+ e+ e+^T + s- e- e-^T with s+ > 0 > s-, and its null vector v.
  const double trace = d0[0] + d0[3] + d0[5];
  const double minors = principal_minors(d0);
  const double root = std::sqrt(std::max(trace * trace - 4.0 * minors, 0.0));
  const double s_plus = 0.5 * (trace + root), s_minus = 0.5 * (trace - root);
  if (!(s_plus > 0 && s_minus < 0)) return 0;
  const Vector3d v = null_vector(d0);
  const Sym3 shifted = {d0[0] - s_plus, d0[1], d0[2], d0[3] - s_plus, d0[4], d0[5] - s_plus};
  const Vector3d e_plus = null_vector(shifted);
  const Vector3d e_minus = cross(v, e_plus);
  const double w_plus = std::sqrt(std::abs(s_plus));
  const double w_minus = std::sqrt(std::abs(s_minus));
  // Restrict a quadric of the pencil to each plane, L = p v + q w: D1, or D2 where D0 is
  // mostly D1 (the one that dominates D0 nearly cancels on its planes).
  const double* quad = std::abs(best_beta) >= std::abs(best_alpha) ? q1 : q2;
  const double qa = form(quad, v, v);
  const double scale = std::sqrt(scale2);
  const double inv_area = 1.0 / area2;
  // Rows of X^-1, X = [d12, d13, n] (columns): (d13 x n, n x d12, n) / |n|^2.
  const Vector3d row0 = cross(d13, normal) * inv_area;
  const Vector3d row1 = cross(normal, d12) * inv_area;
  const Vector3d row2 = normal * inv_area;
  Vector3d centre;
  for (int j = 0; j < 3; ++j) centre[j] = (x1[j] + x2[j] + x3[j]) / 3.0;

  int count = 0;
  int slot = 0;
  for (const double sign : {-1.0, 1.0}) {
    // The planes sqrt(s+) e+ . L = -+ sqrt(-s-) e- . L; both contain v.
    const Vector3d plane_normal(w_plus * e_plus[0] + sign * w_minus * e_minus[0],
                                w_plus * e_plus[1] + sign * w_minus * e_minus[1],
                                w_plus * e_plus[2] + sign * w_minus * e_minus[2]);
    const Vector3d w = normalized(cross(plane_normal, v));
    const double qb = form(quad, v, w), qc = form(quad, w, w);
    const double disc = qb * qb - qa * qc;
    const double size = std::max(std::max(std::abs(qa), std::abs(qc)), std::abs(qb));
    const bool plane_ok = disc >= -1e-12 * size * size;
    const double sq = std::sqrt(std::max(disc, 0.0));
    const double r1 = -(qb + (qb >= 0 ? sq : -sq));
    // The roots [p : q] = [r1 : qa] and [qc : r1].
    for (int which = 0; which < 2; ++which, ++slot) {
      const double pp = which == 0 ? r1 : qc;
      const double qq = which == 0 ? qa : r1;
      double l1 = pp * v[0] + qq * w[0];
      double l2 = pp * v[1] + qq * w[1];
      double l3 = pp * v[2] + qq * w[2];
      if (l1 + l2 + l3 < 0) {
        l1 = -l1;
        l2 = -l2;
        l3 = -l3;
      }
      // The scale from the sum of the three distance equations (a positive definite form).
      const double quadric =
          2.0 * (l1 * l1 + l2 * l2 + l3 * l3 - c12 * l1 * l2 - c13 * l1 * l3 - c23 * l2 * l3);
      if (!(plane_ok && quadric > 0 && l1 > 0 && l2 > 0 && l3 > 0)) continue;
      const double kk = std::sqrt((a12 + a13 + a23) / quadric);
      l1 = l1 * kk;
      l2 = l2 * kk;
      l3 = l3 * kk;
      for (int step = 0; step < kNewtonSteps; ++step) {
        const double f1 = l1 * (l1 - 2.0 * c12 * l2) + l2 * l2 - a12;
        const double f2 = l1 * (l1 - 2.0 * c13 * l3) + l3 * l3 - a13;
        const double f3 = l2 * (l2 - 2.0 * c23 * l3) + l3 * l3 - a23;
        // Half the Jacobian, [[j11, j12, 0], [j21, 0, j23], [0, j32, j33]], inverted by
        // its adjugate.
        const double j11 = l1 - c12 * l2, j12 = l2 - c12 * l1;
        const double j21 = l1 - c13 * l3, j23 = l3 - c13 * l1;
        const double j32 = l2 - c23 * l3, j33 = l3 - c23 * l2;
        const double jdet = -j11 * j23 * j32 - j12 * j21 * j33;
        if (std::abs(jdet) > 1e-14) {
          const double inv_det = 0.5 / jdet;
          const double dl1 = (-j23 * j32 * f1 - j12 * j33 * f2 + j12 * j23 * f3) * inv_det;
          const double dl2 = (-j21 * j33 * f1 + j11 * j33 * f2 - j11 * j23 * f3) * inv_det;
          const double dl3 = (j21 * j32 * f1 - j11 * j32 * f2 - j12 * j21 * f3) * inv_det;
          l1 = l1 - dl1;
          l2 = l2 - dl2;
          l3 = l3 - dl3;
        }
      }
      const double f1 = l1 * (l1 - 2.0 * c12 * l2) + l2 * l2 - a12;
      const double f2 = l1 * (l1 - 2.0 * c13 * l3) + l3 * l3 - a13;
      const double f3 = l2 * (l2 - 2.0 * c23 * l3) + l3 * l3 - a23;
      const double residual = (std::abs(f1) + std::abs(f2) + std::abs(f3)) / (a12 + a13 + a23);
      if (!(l1 > 0 && l2 > 0 && l3 > 0 && residual <= kResidualTol)) continue;

      // The pose: R = Y X^-1, Y = [e12, e13, e12 x e13] of the camera-frame points.
      const Vector3d p1 = y1 * (l1 * scale), p2 = y2 * (l2 * scale), p3 = y3 * (l3 * scale);
      const Vector3d e12 = p1 - p2, e13 = p1 - p3;
      const Vector3d e3 = cross(e12, e13);
      double* model = models + 12 * slot;
      bool finite = true;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          const double value = e12[i] * row0[j] + e13[i] * row1[j] + e3[i] * row2[j];
          model[i * 4 + j] = value;
          finite = finite && std::isfinite(value);
        }
        const double centre_cam = (p1[i] + p2[i] + p3[i]) / 3.0;
        const double value = centre_cam - (model[i * 4] * centre[0] + model[i * 4 + 1] * centre[1] +
                                           model[i * 4 + 2] * centre[2]);
        model[i * 4 + 3] = value;
        finite = finite && std::isfinite(value);
      }
      valid[slot] = finite;
      if (finite) {
        ++count;
      } else {
        set_identity(model);
      }
    }
  }
  return count;
}

void p3p_batch(const double* rays, const double* points, std::int64_t num_problems,
               double* models, bool* valid) {
  // ~0.5 us a problem: a thread pays off from a few thousand problems on.
  parallel_for(num_problems, 2048, [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t s = begin; s < end; ++s) {
      p3p(rays + 9 * s, points + 9 * s, models + 48 * s, valid + 4 * s);
    }
  });
}

}  // namespace camgeo

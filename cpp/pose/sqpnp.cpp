#include "pose/sqpnp.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>

namespace camgeo {

namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using Matrix9d = Eigen::Matrix<double, 9, 9>;
using Vector9d = Eigen::Matrix<double, 9, 1>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// Shape tests on the singular values of the centred points divided by sqrt(n) (RMS
// extents), as camgeo.pose.solvers._common.shape_of: below kCoincident times the largest
// coordinate the points are one point, below kFlat times the largest extent an extent is
// zero (here: collinear). Unit rays whose components all agree to kSameRay are one
// direction (1e-12 rad apart).
constexpr double kCoincident = 1e-12;
constexpr double kFlat = 1e-9;
constexpr double kSameRay = 1e-12;
// An eigenvalue of Omega below this times its trace is null (noise-free data: 1e-16).
// It only decides which starts are certain to be tried; the 3 lambda_k < cost rule adds
// the others.
constexpr double kNullTol = 1e-10;
// sqrt(3) e_k within this squared Frobenius distance of orthonormal (E E^T = I) is taken
// as one start, its sign set by det: the other sign is a reflection, no rotation near it.
constexpr double kOrthogonalTol = 1e-8;
// SQP from every start stops once a step is shorter than kSearchTol (|r| = sqrt(3)); the
// minimum chosen is then polished to kStepTol (where the cost is flat to rounding). The
// iteration converges linearly on noisy data, quadratically on exact data.
constexpr double kSearchTol = 1e-6;
constexpr double kStepTol = 1e-13;
constexpr int kMaxSqpSteps = 15;
constexpr int kMaxPolishSteps = 100;
// The centred points' covariance (from the moments) decides "not collinear" when its
// second eigenvalue exceeds this times its first (extents 1e-5 apart, far above the
// rounding of the covariance); below, a QR of the centred points decides.
constexpr double kClearlySpread = 1e-10;

// The six entries (00, 01, 02, 11, 12, 22) of a symmetric 3 x 3 matrix as a vector.
constexpr int kSym[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};

Matrix3d as_matrix(const Vector9d& r) {
  Matrix3d m;
  m << r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8];
  return m;
}

Vector9d as_vector(const Matrix3d& m) {
  Vector9d r;
  r << m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2);
  return r;
}

// The rotation nearest a 3 x 3 matrix in the Frobenius norm: U diag(1, 1, det(U V^T)) V^T.
Matrix3d nearest_rotation(const Matrix3d& m) {
  const Eigen::JacobiSVD<Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3d u = svd.matrixU();
  const Matrix3d v = svd.matrixV();
  if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
  return u * v.transpose();
}

// Sequential quadratic programming from a rotation (the paper's section 4): each step
// minimizes (r + d)^T Omega (r + d) subject to h(r) + H d = 0, with h the six
// orthonormality constraints of the rows r_1, r_2, r_3 of R and H their Jacobian (6 x 9).
// Gram-Schmidt on the rows of H gives an orthonormal basis K of their span, with H K = L
// lower triangular; continued on vec([e_i]_x R) (tangent to SO(3) at a rotation), it gives
// a basis N of H's null space. Then d = K a + N b with L a = -h, and b minimizes the cost
// on the tangent: (N^T Omega N) b = -N^T Omega (r + K a). Stops after a step shorter than
// `tol` (|r| = sqrt(3)) or `max_steps` steps; returns the nearest rotation to its last r.
Matrix3d sqp(const Matrix9d& omega, const Matrix3d& start, double tol, int max_steps) {
  Vector9d r = as_vector(start);
  Matrix9d basis;  // columns: the rows of H, then the three tangent directions
  Eigen::Matrix<double, 6, 6> lower;
  Vector6d h;
  for (int step = 0; step < max_steps; ++step) {
    const auto r1 = r.segment<3>(0), r2 = r.segment<3>(3), r3 = r.segment<3>(6);
    h << r1.squaredNorm() - 1.0, r2.squaredNorm() - 1.0, r3.squaredNorm() - 1.0, r1.dot(r2),
        r1.dot(r3), r2.dot(r3);
    basis.setZero();
    basis.col(0).segment<3>(0) = 2.0 * r1;
    basis.col(1).segment<3>(3) = 2.0 * r2;
    basis.col(2).segment<3>(6) = 2.0 * r3;
    basis.col(3) << r2, r1, Vector3d::Zero();
    basis.col(4) << r3, Vector3d::Zero(), r1;
    basis.col(5) << Vector3d::Zero(), r3, r2;
    // vec([e_i]_x R) for i = 0, 1, 2 (rows of [e_i]_x R: combinations of r_1, r_2, r_3).
    basis.col(6) << Vector3d::Zero(), -r3, r2;
    basis.col(7) << r3, Vector3d::Zero(), -r1;
    basis.col(8) << -r2, r1, Vector3d::Zero();
    bool independent = true;
    for (int j = 0; j < 9 && independent; ++j) {  // modified Gram-Schmidt
      for (int i = 0; i < j; ++i) {
        const double c = basis.col(i).dot(basis.col(j));
        basis.col(j) -= c * basis.col(i);
        if (j < 6) lower(j, i) = c;
      }
      const double length = basis.col(j).norm();
      independent = length > 1e-8;
      basis.col(j) /= length;
      if (j < 6) lower(j, j) = length;
    }
    if (!independent) break;
    const Vector6d a = lower.triangularView<Eigen::Lower>().solve(-h);
    const auto k = basis.leftCols<6>();
    const auto null = basis.rightCols<3>();
    const Vector9d along = r + k * a;
    // Coefficient-wise products: Eigen's blocked GEMM costs more at these sizes.
    const Eigen::Matrix<double, 9, 3> omega_null = omega.lazyProduct(null);
    const Matrix3d reduced = null.transpose().lazyProduct(omega_null);
    const Vector3d b = reduced.ldlt().solve(-(omega_null.transpose() * along));
    const Vector9d d = k * a + null * b;
    if (!d.allFinite()) break;
    r += d;
    if (d.norm() <= tol) break;
  }
  return nearest_rotation(as_matrix(r));
}

// What the pass over the points accumulates, with d_i = x_i - x_0 (the first point: an
// origin inside the point set, so that no large offset cancels in Omega): the outer
// products of the projector entries p (6) with d d^T (6 entries) and d (3), the sum of p,
// the sum of d, the largest coordinate and the range of the unit rays.
struct Moments {
  Eigen::Matrix<double, 6, 6> pdd = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 3> pd = Eigen::Matrix<double, 6, 3>::Zero();
  Vector6d p = Vector6d::Zero();
  Vector3d sum = Vector3d::Zero();
  double largest = 0.0;
  Vector3d low = Vector3d::Constant(2.0), high = Vector3d::Constant(-2.0);

  bool finite() const {
    return pdd.allFinite() && pd.allFinite() && p.allFinite() && std::isfinite(largest);
  }
};

Moments accumulate(const double* rays, const double* points, std::int64_t n,
                   const Vector3d& origin) {
  Moments m;
  for (std::int64_t i = 0; i < n; ++i) {
    const Vector3d x = Eigen::Map<const Vector3d>(points + 3 * i);
    const Vector3d y = Eigen::Map<const Vector3d>(rays + 3 * i).normalized();
    const Vector3d d = x - origin;
    Vector6d p, dd;
    p << 1.0 - y[0] * y[0], -y[0] * y[1], -y[0] * y[2], 1.0 - y[1] * y[1], -y[1] * y[2],
        1.0 - y[2] * y[2];
    dd << d[0] * d[0], d[0] * d[1], d[0] * d[2], d[1] * d[1], d[1] * d[2], d[2] * d[2];
    m.pdd.noalias() += p * dd.transpose();
    m.pd.noalias() += p * d.transpose();
    m.p += p;
    m.sum += d;
    m.largest = std::max(m.largest, x.cwiseAbs().maxCoeff());
    m.low = m.low.cwiseMin(y);
    m.high = m.high.cwiseMax(y);
  }
  return m;
}

// Adds a centred point's row to the triangular factor of the centred points' QR (three
// Givens rotations): its singular values are those of the centred points, to rounding.
void givens_update(Matrix3d* triangle, Vector3d v) {
  auto& t = *triangle;
  for (int j = 0; j < 3; ++j) {
    const double radius = std::sqrt(t(j, j) * t(j, j) + v[j] * v[j]);
    if (radius == 0.0) continue;
    const double c = t(j, j) / radius, s = v[j] / radius;
    for (int k = j; k < 3; ++k) {
      const double a = t(j, k), b = v[k];
      t(j, k) = c * a + s * b;
      v[k] = -s * a + c * b;
    }
  }
}

// The RMS extents of the points about their centroid: the singular values of the centred
// points over sqrt(n) (plane_frame's spreads), from the covariance where the points clearly
// spread in two directions, else from a QR of the centred points (accurate to rounding).
Vector3d extents(const Moments& m, const double* points, std::int64_t n,
                 const Vector3d& origin) {
  const double count = static_cast<double>(n);
  const Vector3d mean = m.sum / count;
  // trace(P_i) = 2, so sum_i d_i d_i^T is half the sum of the rows 00, 11 and 22 of pdd.
  const Vector6d dd = 0.5 * (m.pdd.row(0) + m.pdd.row(3) + m.pdd.row(5)).transpose();
  Matrix3d covariance;
  covariance << dd[0], dd[1], dd[2], dd[1], dd[3], dd[4], dd[2], dd[4], dd[5];
  covariance -= count * mean * mean.transpose();
  const Vector3d values =
      Eigen::SelfAdjointEigenSolver<Matrix3d>(covariance, Eigen::EigenvaluesOnly)
          .eigenvalues()
          .reverse();
  if (values[1] > kClearlySpread * values[0]) {
    return values.cwiseMax(0.0).cwiseSqrt() / std::sqrt(count);
  }
  const Vector3d centre = origin + mean;
  Matrix3d triangle = Matrix3d::Zero();
  for (std::int64_t i = 0; i < n; ++i) {
    givens_update(&triangle, Eigen::Map<const Vector3d>(points + 3 * i) - centre);
  }
  return Eigen::JacobiSVD<Matrix3d>(triangle).singularValues() / std::sqrt(count);
}

// atan2(s, c) for s >= 0; a series where the angle is small (c > 0, s < 0.01 c), whose
// truncation (x^11 / 11) lies below rounding, since atan2 costs more than the pass.
double angle_of(double s, double c) {
  if (c > 0.0 && s < 0.01 * c) {
    const double x = s / c, x2 = x * x;
    return x * (1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0 - x2 * (1.0 / 7.0 - x2 / 9.0))));
  }
  return std::atan2(s, c);
}

// The number of points with a positive depth along their rays under (R, t) (frame of d_i).
std::int64_t num_in_front(const double* rays, const double* points, std::int64_t n,
                          const Vector3d& origin, const Matrix3d& r, const Vector3d& t) {
  std::int64_t front = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Vector3d y = Eigen::Map<const Vector3d>(rays + 3 * i);
    front += y.dot(r * (Eigen::Map<const Vector3d>(points + 3 * i) - origin) + t) > 0.0;
  }
  return front;
}

// The RMS angle between each ray and its camera-frame point under (R, t) (frame of d_i).
double rms_angle(const double* rays, const double* points, std::int64_t n,
                 const Vector3d& origin, const Matrix3d& r, const Vector3d& t) {
  double sum_sq = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Vector3d y = Eigen::Map<const Vector3d>(rays + 3 * i);
    const Vector3d p = r * (Eigen::Map<const Vector3d>(points + 3 * i) - origin) + t;
    const double angle = angle_of(y.cross(p).norm(), y.dot(p));
    sum_sq += angle * angle;
  }
  return std::sqrt(sum_sq / static_cast<double>(n));
}

// Omega = sum A_i^T P_i A_i - B^T S^-1 B (r^T Omega r, the cost with the best t for r) and
// the map t = translation_map * r, with A_i r = R d_i, S = sum P_i, B = sum P_i A_i.
void omega_of(const Moments& m, Matrix9d* omega, Eigen::Matrix<double, 3, 9>* translation_map) {
  Matrix9d sum_apa;
  Eigen::Matrix<double, 3, 9> b;
  Matrix3d s;
  for (int j = 0; j < 3; ++j) {
    for (int l = 0; l < 3; ++l) {
      const int jl = kSym[j][l];
      s(j, l) = m.p[jl];
      for (int k = 0; k < 3; ++k) {
        b(j, 3 * l + k) = m.pd(jl, k);
        for (int c = 0; c < 3; ++c) sum_apa(3 * j + k, 3 * l + c) = m.pdd(jl, kSym[k][c]);
      }
    }
  }
  const Eigen::Matrix<double, 3, 9> s_inv_b = s.llt().solve(b);
  *translation_map = -s_inv_b;
  *omega = sum_apa - b.transpose().lazyProduct(s_inv_b);
}

struct Candidate {
  Matrix3d rotation;
  double cost;
};

// The regional minima from the eigenvectors of Omega (section 5 of the paper).
int minima(const Matrix9d& omega, std::array<Candidate, 18>* out) {
  const Eigen::SelfAdjointEigenSolver<Matrix9d> eig(omega);
  const Vector9d& values = eig.eigenvalues();  // ascending
  const double null_tol = kNullTol * std::max(values.sum(), 0.0);
  int num_null = 0;
  while (num_null < 9 && values[num_null] <= null_tol) ++num_null;
  num_null = std::max(num_null, 1);
  int count = 0;
  double best = std::numeric_limits<double>::infinity();
  auto add = [&](const Matrix3d& start) {
    const Matrix3d rotation = sqp(omega, start, kSearchTol, kMaxSqpSteps);
    const Vector9d r = as_vector(rotation);
    const double cost = r.dot(omega * r);
    (*out)[count++] = {rotation, cost};
    best = std::min(best, cost);
  };
  for (int k = 0; k < 9; ++k) {
    if (k >= num_null && !(3.0 * values[k] < best)) break;
    const Matrix3d e = std::sqrt(3.0) * as_matrix(eig.eigenvectors().col(k));
    if ((e * e.transpose() - Matrix3d::Identity()).squaredNorm() < kOrthogonalTol) {
      add(nearest_rotation(e.determinant() < 0 ? Matrix3d(-e) : e));
    } else {
      add(nearest_rotation(e));
      add(nearest_rotation(-e));
    }
  }
  return count;
}

}  // namespace

bool sqpnp(const double* rays, const double* points, std::int64_t n, double* rotation,
           double* translation, double* rms_error_rad, int* status) {
  Eigen::Map<Matrix3d> rotation_out(rotation);  // column-major map of row-major storage
  Eigen::Map<Vector3d> translation_out(translation);
  rotation_out.setIdentity();
  translation_out.setZero();
  *rms_error_rad = std::numeric_limits<double>::quiet_NaN();
  const Vector3d origin = Eigen::Map<const Vector3d>(points);
  const Moments moments = accumulate(rays, points, n, origin);
  if (!origin.allFinite() || !moments.finite()) {
    *status = kSqpnpNotFinite;
    return false;
  }
  const Vector3d spreads = extents(moments, points, n, origin);
  if (spreads[0] <= kCoincident * std::max(moments.largest, 1e-300)) {
    *status = kSqpnpCoincident;
    return false;
  }
  if (spreads[1] <= kFlat * spreads[0]) {
    *status = kSqpnpCollinear;
    return false;
  }
  if ((moments.high - moments.low).maxCoeff() <= kSameRay) {
    *status = kSqpnpSameRay;
    return false;
  }
  Matrix9d omega;
  Eigen::Matrix<double, 3, 9> translation_map;
  omega_of(moments, &omega, &translation_map);
  if (!omega.allFinite()) {
    *status = kSqpnpNotFinite;
    return false;
  }
  std::array<Candidate, 18> candidates;
  const int count = minima(omega, &candidates);
  std::array<int, 18> order;
  for (int c = 0; c < count; ++c) order[c] = c;
  // NaN costs last, so that the order is strict.
  std::sort(order.begin(), order.begin() + count, [&](int a, int b) {
    const double ca = candidates[a].cost, cb = candidates[b].cost;
    return ca < cb || (!std::isnan(ca) && std::isnan(cb));
  });
  if (count == 0 || !std::isfinite(candidates[order[0]].cost)) {
    *status = kSqpnpNotFinite;
    return false;
  }
  // The least-cost minimum, polished, with most points in front (positive depth along
  // their rays), as the paper's cheirality test on every point.
  for (int c = 0; c < count && std::isfinite(candidates[order[c]].cost); ++c) {
    const Matrix3d& start = candidates[order[c]].rotation;
    if (2 * num_in_front(rays, points, n, origin, start, translation_map * as_vector(start)) <= n) {
      continue;
    }
    const Matrix3d r = sqp(omega, start, kStepTol, kMaxPolishSteps);
    const Vector3d t = translation_map * as_vector(r);  // in the frame of d_i
    const Vector3d t_world = t - r * origin;
    if (!r.allFinite() || !t_world.allFinite()) break;
    rotation_out = r.transpose();  // row-major storage of r
    translation_out = t_world;
    *rms_error_rad = rms_angle(rays, points, n, origin, r, t);
    *status = kSqpnpOk;
    return true;
  }
  *status = kSqpnpBehind;
  return false;
}

}  // namespace camgeo

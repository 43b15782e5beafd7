// What the non-minimal PnP solvers share (pnp_common.cpp): unit rays, the candidate picking of
// camgeo.pose.solvers._common.candidate_result, and the least-squares null space of a tall
// linear system accumulated one row at a time.
//
// The null space comes from the normal matrix A^T A where its squared condition number costs
// little (its eigenvectors then agree with the SVD's to 1e-10 or better), else from the SVD
// of the triangular factor of A, built in blocks of rows (Householder QR), as the NumPy
// solvers compute it: both without memory proportional to the number of rows.
#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>

#include "pose/pnp_solvers.h"

namespace camgeo::pnp {

inline Eigen::Vector3d unit_ray(const double* rays, std::int64_t i) {
  const Eigen::Vector3d ray(rays[3 * i], rays[3 * i + 1], rays[3 * i + 2]);
  return ray / ray.norm();
}

inline Eigen::Vector3d point_at(const double* points, std::int64_t i) {
  return Eigen::Vector3d(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
}

struct Candidate {
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
};

// The most candidates a solver proposes (EPnP: 4 beta sets, each with both signs).
constexpr int kMaxCandidates = 8;

// candidate_result: the candidate whose lines fit best (ties to a relative 1e-6 go to the
// one with most points in front); kPointsBehind when it has half the points or more behind,
// kSameRayDirection when every ray is one direction (components within 1e-12). With
// keep_candidates, every candidate with most points in front, by RMS angular error (IPPE).
PnPSolution pick_candidate(const double* rays, const double* points, std::int64_t n,
                           const Candidate* candidates, int num, bool keep_candidates);

// The status of a point shape that a solver cannot take (kOk for one it can): `planar` and
// `general` say which it takes.
PnPStatus shape_status(PointShape shape, bool planar, bool general);

// The rotation R maximizing trace(R^T m) (Kabsch): U diag(1, 1, det) V^T.
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& m);

// Singular values (decreasing) and right singular vectors (columns) of a system.
template <int Cols>
struct NullSpace {
  Eigen::Matrix<double, Cols, 1> singular;
  Eigen::Matrix<double, Cols, Cols> v;
};

// Of a system given by its normal matrix: from its eigen-decomposition.
template <int Cols>
NullSpace<Cols> null_space_from_normal(const Eigen::Matrix<double, Cols, Cols>& normal) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, Cols, Cols>> eig(normal);
  NullSpace<Cols> out;
  for (int j = 0; j < Cols; ++j) {
    out.singular(j) = std::sqrt(std::max(eig.eigenvalues()(Cols - 1 - j), 0.0));
    out.v.col(j) = eig.eigenvectors().col(Cols - 1 - j);
  }
  return out;
}

// Whether the normal matrix's null vectors are accurate: the squared condition number of the
// system's retained part costs at most eps / ratio^2 (1e-10 for ratio 1e-3).
constexpr double kNormalRatio = 1e-3;

// The triangular factor R of a system added row by row (A^T A = R^T R), in blocks.
template <int Cols>
class StreamingR {
 public:
  StreamingR() { buffer_.setZero(); }
  void add(const Eigen::Matrix<double, 1, Cols>& row) {
    buffer_.row(rows_++) = row;
    if (rows_ == kRows) fold();
  }
  // The SVD of R: that of the system.
  NullSpace<Cols> svd() {
    fold();
    const Eigen::Matrix<double, Cols, Cols> r = buffer_.template topRows<Cols>();
    Eigen::JacobiSVD<Eigen::Matrix<double, Cols, Cols>> decomposition(r, Eigen::ComputeFullV);
    return {decomposition.singularValues(), decomposition.matrixV()};
  }

 private:
  static constexpr int kRows = 5 * Cols;
  void fold() {
    Eigen::HouseholderQR<Eigen::Matrix<double, kRows, Cols>> qr(buffer_);
    const Eigen::Matrix<double, Cols, Cols> r =
        qr.matrixQR().template topRows<Cols>().template triangularView<Eigen::Upper>();
    buffer_.setZero();
    buffer_.template topRows<Cols>() = r;
    rows_ = Cols;
  }
  Eigen::Matrix<double, kRows, Cols> buffer_;
  int rows_ = Cols;
};

}  // namespace camgeo::pnp

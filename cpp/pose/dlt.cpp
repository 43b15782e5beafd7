// DLT: the camera pose from n >= 6 rays and non-coplanar world points, linearly.
//
// The direct linear transformation (Hartley & Zisserman, Multiple View Geometry, 2nd ed.,
// sec. 7.1) on calibrated rays: b1, b2 . P [x_i; 1] = 0 for the tangent basis b1, b2 of each
// ray and the world points centred and scaled to RMS distance sqrt(3); P, the 3 x 4 null
// vector of that 2n x 12 system, up to scale, then P ~ [R | t] by the SVD of its left block.
// Fails for coplanar, collinear or coincident points, and where the second-smallest singular
// value is at most 1.5e-8 (sqrt(eps)) of the largest (a family of solutions).
#include <Eigen/LU>

#include "pose/pnp_common.h"

namespace camgeo {

namespace {

constexpr double kRankTol = 1.5e-8;

}  // namespace

PnPSolution dlt(const double* rays, const double* points, std::int64_t n) {
  PnPSolution out;
  const PlaneFrame frame = plane_frame(points, n);
  out.status = pnp::shape_status(shape_of(points, n, frame), false, true);
  if (out.status != PnPStatus::kOk) return out;
  const Eigen::Vector3d& centre = frame.centre;
  double spread2 = 0.0;
  for (std::int64_t i = 0; i < n; ++i)
    spread2 += (pnp::point_at(points, i) - centre).squaredNorm();
  const double scale = std::sqrt(3.0) / std::sqrt(spread2 / static_cast<double>(n));
  // Row (c, m) of the system: b[c] h[m], h = [(x - centre) scale; 1].
  const auto homogeneous = [&](std::int64_t i) {
    Eigen::Vector4d h;
    h << (pnp::point_at(points, i) - centre) * scale, 1.0;
    return h;
  };
  Eigen::Matrix<double, 12, 12> normal = Eigen::Matrix<double, 12, 12>::Zero();
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector4d h = homogeneous(i);
    const Eigen::Vector3d ray = pnp::unit_ray(rays, i);
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - ray * ray.transpose();
    const Eigen::Matrix4d outer = h * h.transpose();
    for (int a = 0; a < 3; ++a)
      for (int b = a; b < 3; ++b) normal.block<4, 4>(4 * a, 4 * b) += projector(a, b) * outer;
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < a; ++b) normal.block<4, 4>(4 * a, 4 * b) = normal.block<4, 4>(4 * b, 4 * a);
  auto space = pnp::null_space_from_normal<12>(normal);
  if (space.singular(10) < pnp::kNormalRatio * space.singular(0)) {
    // Near a family of solutions: the SVD of the system itself (through its R factor).
    pnp::StreamingR<12> system;
    for (std::int64_t i = 0; i < n; ++i) {
      const Eigen::Vector4d h = homogeneous(i);
      const Eigen::Vector3d ray = pnp::unit_ray(rays, i);
      // The tangent basis of camgeo.pose.solvers._common.tangent_bases (Duff et al. 2017).
      const double sign = ray(2) >= 0 ? 1.0 : -1.0;
      const double a = -1.0 / (sign + ray(2));
      const double b = ray(0) * ray(1) * a;
      const Eigen::Vector3d b1(1.0 + sign * ray(0) * ray(0) * a, sign * b, -sign * ray(0));
      const Eigen::Vector3d b2(b, sign + ray(1) * ray(1) * a, -ray(1));
      for (const Eigen::Vector3d& basis : {b1, b2}) {
        Eigen::Matrix<double, 1, 12> row;
        for (int c = 0; c < 3; ++c) row.segment<4>(4 * c) = basis(c) * h.transpose();
        system.add(row);
      }
    }
    space = system.svd();
  }
  if (space.singular(10) <= kRankTol * space.singular(0)) {
    out.status = PnPStatus::kRankDeficient;
    return out;
  }
  Eigen::Matrix<double, 3, 4> normalized;
  for (int r = 0; r < 3; ++r) normalized.row(r) = space.v.col(11).segment<4>(4 * r).transpose();
  // Undo the normalization: P = P_n [[s I, -s c], [0, 1]].
  Eigen::Matrix<double, 3, 4> projection;
  projection.leftCols<3>() = normalized.leftCols<3>() * scale;
  projection.col(3) = normalized.col(3) - scale * normalized.leftCols<3>() * centre;
  if (projection.leftCols<3>().determinant() < 0) projection = -projection;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(projection.leftCols<3>(),
                                        Eigen::ComputeFullU | Eigen::ComputeFullV);
  pnp::Candidate candidate;
  candidate.rotation = svd.matrixU() * svd.matrixV().transpose();
  candidate.translation = projection.col(3) / svd.singularValues().mean();
  return pnp::pick_candidate(rays, points, n, &candidate, 1, false);
}

}  // namespace camgeo

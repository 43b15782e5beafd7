// The principal frame and shape of a point set, and the candidate picking of the
// non-minimal PnP solvers (camgeo.pose.solvers._common's plane_frame, shape_of and
// candidate_result, in one pass over the points per step).
#include "pose/pnp_common.h"

#include <algorithm>
#include <array>

namespace camgeo {

namespace {

// shape_of's tolerances on the spreads (camgeo.pose.solvers._common): below kCoincident of
// the largest |coordinate| the points are one point, below kFlat of the largest spread a
// spread is zero. Unit rays whose components all agree to kSameRay are one direction.
constexpr double kCoincident = 1e-12;
constexpr double kFlat = 1e-9;
constexpr double kSameRay = 1e-12;

// The sign that makes the largest-magnitude component of `axis` positive (the first of equals).
double canonical_sign(const Eigen::Vector3d& axis) {
  int largest = 0;
  for (int i = 1; i < 3; ++i)
    if (std::abs(axis(i)) > std::abs(axis(largest))) largest = i;
  return axis(largest) < 0 ? -1.0 : 1.0;
}

}  // namespace

PlaneFrame plane_frame(const double* points, std::int64_t n) {
  PlaneFrame frame;
  frame.centre.setZero();
  for (std::int64_t i = 0; i < n; ++i) frame.centre += pnp::point_at(points, i);
  frame.centre /= static_cast<double>(n);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = pnp::point_at(points, i) - frame.centre;
    scatter.noalias() += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  for (int j = 0; j < 2; ++j) {
    const Eigen::Vector3d axis = eig.eigenvectors().col(2 - j);
    frame.axes.row(j) = canonical_sign(axis) * axis.transpose();
  }
  frame.axes.row(2) = frame.axes.row(0).cross(frame.axes.row(1));
  // The spreads from the projections: the eigenvalues hold the small ones only to
  // eps * the largest, the planar test needs them to 1e-9 of it.
  Eigen::Vector3d squares = Eigen::Vector3d::Zero();
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d local = frame.axes * (pnp::point_at(points, i) - frame.centre);
    squares += local.cwiseProduct(local);
  }
  frame.spreads = (squares / static_cast<double>(n)).cwiseSqrt();
  return frame;
}

PointShape shape_of(const double* points, std::int64_t n, const PlaneFrame& frame) {
  double scale = 0.0;
  for (std::int64_t i = 0; i < 3 * n; ++i) scale = std::max(scale, std::abs(points[i]));
  scale = std::max(scale, 1e-300);
  const Eigen::Vector3d& s = frame.spreads;
  if (s(0) <= kCoincident * scale) return PointShape::kCoincident;
  if (s(1) <= kFlat * s(0)) return PointShape::kCollinear;
  if (s(2) <= kFlat * s(0)) return PointShape::kPlanar;
  return PointShape::kGeneral;
}

namespace pnp {

PnPStatus shape_status(PointShape shape, bool planar, bool general) {
  switch (shape) {
    case PointShape::kCoincident:
      return PnPStatus::kCoincidentPoints;
    case PointShape::kCollinear:
      return PnPStatus::kCollinearPoints;
    case PointShape::kPlanar:
      return planar ? PnPStatus::kOk : PnPStatus::kCoplanarPoints;
    case PointShape::kGeneral:
      break;
  }
  return general ? PnPStatus::kOk : PnPStatus::kNotCoplanar;
}

Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  const Eigen::Matrix3d v = svd.matrixV();
  if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
  return u * v.transpose();
}

PnPSolution pick_candidate(const double* rays, const double* points, std::int64_t n,
                           const Candidate* candidates, int num, bool keep_candidates) {
  PnPSolution out;
  Eigen::Vector3d low = Eigen::Vector3d::Constant(INFINITY);
  Eigen::Vector3d high = Eigen::Vector3d::Constant(-INFINITY);
  std::array<double, kMaxCandidates> sine2{}, angle2{};
  std::array<std::int64_t, kMaxCandidates> front{};
  // The lines' fit and the sides of every candidate first; the angles (atan2, the costly
  // part) then only of the candidates returned.
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d ray = unit_ray(rays, i);
    low = low.cwiseMin(ray);
    high = high.cwiseMax(ray);
    const Eigen::Vector3d x = point_at(points, i);
    for (int c = 0; c < num; ++c) {
      const Eigen::Vector3d p = candidates[c].rotation * x + candidates[c].translation;
      // |y x p| is the distance of p from the ray's line (y a unit ray), exact to rounding
      // where p lies on it (|p|^2 - (y . p)^2 would lose it).
      const double side2 = ray.cross(p).squaredNorm();
      const double along = ray.dot(p);
      sine2[c] += side2 / std::max(side2 + along * along, 1e-300);
      front[c] += along > 0;
    }
  }
  if ((high - low).maxCoeff() <= kSameRay) {
    out.status = PnPStatus::kSameRayDirection;
    return out;
  }
  const double count = static_cast<double>(n);
  std::array<double, kMaxCandidates> line_rms{}, angle_rms{}, front_share{};
  double best_line = INFINITY;
  for (int c = 0; c < num; ++c) {
    line_rms[c] = std::sqrt(sine2[c] / count);
    front_share[c] = static_cast<double>(front[c]) / count;
    best_line = std::min(best_line, line_rms[c]);
  }
  // A planar target and its mirror image through the camera centre fit the same lines.
  int best = -1;
  for (int c = 0; c < num; ++c) {
    if (line_rms[c] > best_line * (1.0 + 1e-6) + 1e-15) continue;
    if (best < 0 || front_share[c] > front_share[best]) best = c;
  }
  if (front_share[best] <= 0.5) {
    out.status = PnPStatus::kPointsBehind;
    out.count = n - front[best];
    return out;
  }
  std::array<int, kMaxCandidates> order{};
  int kept = 0;
  if (keep_candidates) {
    for (int c = 0; c < num; ++c)
      if (front_share[c] > 0.5) order[kept++] = c;
  } else {
    order[kept++] = best;
  }
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d ray = unit_ray(rays, i);
    const Eigen::Vector3d x = point_at(points, i);
    for (int k = 0; k < kept; ++k) {
      const Candidate& c = candidates[order[k]];
      const Eigen::Vector3d p = c.rotation * x + c.translation;
      const double angle = std::atan2(std::sqrt(ray.cross(p).squaredNorm()), ray.dot(p));
      angle2[order[k]] += angle * angle;
    }
  }
  for (int k = 0; k < kept; ++k) angle_rms[order[k]] = std::sqrt(angle2[order[k]] / count);
  // By RMS angular error, ties in the candidates' order (a stable sort).
  std::stable_sort(order.begin(), order.begin() + kept,
                   [&](int a, int b) { return angle_rms[a] < angle_rms[b]; });
  kept = std::min(kept, 2);
  out.num_candidates = kept;
  for (int k = 0; k < kept; ++k) {
    const Candidate& c = candidates[order[k]];
    PnPCandidate& slot = out.candidates[k];
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) slot.rotation[3 * r + col] = c.rotation(r, col);
      slot.translation[r] = c.translation(r);
    }
    slot.rms_error_rad = angle_rms[order[k]];
  }
  return out;
}

}  // namespace pnp

}  // namespace camgeo

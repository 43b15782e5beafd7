// IPPE: the two candidate poses of a planar target from n >= 4 rays, and the square marker.
//
// T. Collins and A. Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 109(3), 2014,
// in a virtual camera whose optical axis is the mean ray (so fisheye rays work): the
// plane-to-image homography (the normalized DLT of camgeo.homogeneous.homography_dlt, or for
// ippe_square Heckbert's closed form of the square-to-quadrilateral map, "Fundamentals of
// Texture Mapping and Image Warping", 1989, sec. 2.2.3), its Jacobian at the plane origin
// gives the two rotations of the flip ambiguity, and each translation is the least-squares
// fit to the rays' lines. Preconditions: every ray within 90 degrees of the mean ray.
#include <Eigen/LU>

#include "pose/pnp_common.h"

namespace camgeo {

namespace {

// homography_dlt's tolerance: sqrt(eps) for float64.
constexpr double kRtol = 1.4901161193847656e-08;

// The rotation that takes the optical axis (0, 0, 1) to a unit `d`, shortest arc (Rodrigues,
// exact at d = e_z; the callers exclude d = -e_z).
Eigen::Matrix3d rotation_to_axis(const Eigen::Vector3d& d) {
  const double k = 1.0 / (1.0 + d(2));
  Eigen::Matrix3d r;
  r << 1.0 - k * d(0) * d(0), -k * d(0) * d(1), d(0), -k * d(0) * d(1), 1.0 - k * d(1) * d(1),
      d(1), -d(0), -d(1), d(2);
  return r;
}

// virtual_from_cam, whose optical axis is the mean ray; a status where no image plane sees
// every ray.
PnPStatus virtual_camera(const double* rays, std::int64_t n, Eigen::Matrix3d* out) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::int64_t i = 0; i < n; ++i) mean += pnp::unit_ray(rays, i);
  mean /= static_cast<double>(n);
  const double length = mean.norm();
  if (length < 1e-9) return PnPStatus::kRaysWholeSphere;
  const Eigen::Vector3d axis = mean / length;
  for (std::int64_t i = 0; i < n; ++i)
    if (pnp::unit_ray(rays, i).dot(axis) <= 1e-9) return PnPStatus::kRaysBeyondHemisphere;
  *out = rotation_to_axis(axis).transpose();
  return PnPStatus::kOk;
}

// Hartley normalization of 2-D points given by `at(i)`: centroid, scale sqrt(2) / mean distance
// and whether the spread exceeds kRtol of the largest |coordinate|.
struct Hartley {
  Eigen::Vector2d centroid;
  double scale;
  bool ok;
};

template <typename At>
Hartley hartley(const At& at, std::int64_t n) {
  Hartley h{Eigen::Vector2d::Zero(), 1.0, false};
  double largest = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector2d p = at(i);
    h.centroid += p;
    largest = std::max(largest, p.cwiseAbs().maxCoeff());
  }
  h.centroid /= static_cast<double>(n);
  double spread = 0.0;
  for (std::int64_t i = 0; i < n; ++i) spread += (at(i) - h.centroid).norm();
  spread /= static_cast<double>(n);
  h.ok = spread > kRtol * largest;
  h.scale = std::sqrt(2.0) / (h.ok ? spread : 1.0);
  return h;
}

double double_area(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  const Eigen::Vector2d ab = b - a, ac = c - a;
  return ab(0) * ac(1) - ab(1) * ac(0);
}

// homography_dlt (Hartley & Zisserman, alg. 4.2) of one problem: dst_from_src scaled to
// H[2, 2] = 1 (unit norm where that is near 0); false for a degenerate configuration.
template <typename Src, typename Dst>
bool homography_dlt(const Src& src, const Dst& dst, std::int64_t n, Eigen::Matrix3d* out) {
  const Hartley hs = hartley(src, n), hd = hartley(dst, n);
  bool valid = hs.ok && hd.ok;
  const auto rows = [&](std::int64_t i, Eigen::Matrix<double, 1, 9>* row_u,
                        Eigen::Matrix<double, 1, 9>* row_v) {
    const Eigen::Vector2d s = (src(i) - hs.centroid) * hs.scale;
    const Eigen::Vector2d d = (dst(i) - hd.centroid) * hd.scale;
    *row_u << -s(0), -s(1), -1.0, 0.0, 0.0, 0.0, d(0) * s(0), d(0) * s(1), d(0);
    *row_v << 0.0, 0.0, 0.0, -s(0), -s(1), -1.0, d(1) * s(0), d(1) * s(1), d(1);
  };
  Eigen::Matrix<double, 9, 9> normal = Eigen::Matrix<double, 9, 9>::Zero();
  Eigen::Matrix<double, 1, 9> row_u, row_v;
  for (std::int64_t i = 0; i < n; ++i) {
    rows(i, &row_u, &row_v);
    normal.noalias() += row_u.transpose() * row_u + row_v.transpose() * row_v;
  }
  auto space = pnp::null_space_from_normal<9>(normal);
  if (space.singular(7) < pnp::kNormalRatio * space.singular(0)) {
    pnp::StreamingR<9> system;  // near degenerate: the SVD of the system itself
    for (std::int64_t i = 0; i < n; ++i) {
      rows(i, &row_u, &row_v);
      system.add(row_u);
      system.add(row_v);
    }
    space = system.svd();
  }
  Eigen::Matrix3d h_n;
  for (int r = 0; r < 3; ++r) h_n.row(r) = space.v.col(8).segment<3>(3 * r).transpose();
  valid = valid && space.singular(7) > kRtol * space.singular(0);
  valid = valid && std::abs(h_n.determinant()) > kRtol / std::sqrt(27.0);
  if (n == 4) {
    constexpr int kTriples[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};
    for (const auto& t : kTriples) {
      const auto ns = [&](int i) { return Eigen::Vector2d((src(i) - hs.centroid) * hs.scale); };
      const auto nd = [&](int i) { return Eigen::Vector2d((dst(i) - hd.centroid) * hd.scale); };
      valid = valid && std::abs(double_area(ns(t[0]), ns(t[1]), ns(t[2]))) > kRtol;
      valid = valid && std::abs(double_area(nd(t[0]), nd(t[1]), nd(t[2]))) > kRtol;
    }
  }
  Eigen::Matrix3d t_src, t_dst_inv;
  t_src << hs.scale, 0.0, -hs.scale * hs.centroid(0), 0.0, hs.scale, -hs.scale * hs.centroid(1),
      0.0, 0.0, 1.0;
  t_dst_inv << 1.0 / hd.scale, 0.0, hd.centroid(0), 0.0, 1.0 / hd.scale, hd.centroid(1), 0.0,
      0.0, 1.0;
  const Eigen::Matrix3d h = t_dst_inv * h_n * t_src;
  const double norm = h.norm();
  const double h22 = h(2, 2);
  const double scale = std::abs(h22) > kRtol * norm ? h22 : (h22 < 0 ? -norm : norm);
  *out = h / scale;
  return valid;
}

// The closed-form homography from the square of side `side` (OpenCV's SOLVEPNP_IPPE_SQUARE
// corner order) to four image points; false when three of them are collinear.
bool square_homography(const Eigen::Matrix<double, 4, 2>& c, double side, Eigen::Matrix3d* out) {
  const double x0 = c(0, 0), y0 = c(0, 1), x1 = c(1, 0), y1 = c(1, 1);
  const double x2 = c(2, 0), y2 = c(2, 1), x3 = c(3, 0), y3 = c(3, 1);
  const double sx = x0 - x1 + x2 - x3, sy = y0 - y1 + y2 - y3;
  const double dx1 = x1 - x2, dx2 = x3 - x2, dy1 = y1 - y2, dy2 = y3 - y2;
  const double den = dx1 * dy2 - dx2 * dy1;
  const double largest = std::max(c.cwiseAbs().maxCoeff(), 1.0);
  if (std::abs(den) <= 1e-12 * largest * largest) return false;
  const double g = (sx * dy2 - dx2 * sy) / den;
  const double h = (dx1 * sy - sx * dy1) / den;
  Eigen::Matrix3d unit, to_unit;
  unit << x1 - x0 + g * x1, x3 - x0 + h * x3, x0, y1 - y0 + g * y1, y3 - y0 + h * y3, y0, g, h,
      1.0;
  // Marker (x, y) -> unit square (u, v): u = x / s + 1/2, v = -y / s + 1/2.
  to_unit << 1.0 / side, 0.0, 0.5, 0.0, -1.0 / side, 0.5, 0.0, 0.0, 1.0;
  *out = unit * to_unit;
  const double top = out->cwiseAbs().maxCoeff();
  return std::abs(out->determinant()) > 1e-12 * top * top * top;
}

// IPPE's two rotations from the homography at the plane origin, their translations, ranked.
// plane_xy(i): point i in the plane frame (plane_from_world = axes (world - centre)).
template <typename PlaneXY>
PnPSolution finish(const double* rays, const double* points, std::int64_t n,
                   const Eigen::Matrix3d& virt, const Eigen::Matrix3d& homography,
                   const PlaneXY& plane_xy, const Eigen::Vector3d& centre,
                   const Eigen::Matrix3d& axes) {
  PnPSolution out;
  const Eigen::Matrix3d h = homography / homography(2, 2);
  const Eigen::Vector2d v = h.block<2, 1>(0, 2);
  const Eigen::Matrix2d jac = h.topLeftCorner<2, 2>() - v * h.block<1, 2>(2, 0);
  const Eigen::Matrix3d rotation_v = rotation_to_axis(Eigen::Vector3d(v(0), v(1), 1.0) /
                                                      std::sqrt(1.0 + v.squaredNorm()));
  Eigen::Matrix<double, 2, 3> lift;
  lift << 1.0, 0.0, -v(0), 0.0, 1.0, -v(1);
  const Eigen::Matrix2d b_matrix = lift * rotation_v.leftCols<2>();
  const Eigen::Matrix2d a_matrix = b_matrix.partialPivLu().solve(jac);
  const double gamma = Eigen::JacobiSVD<Eigen::Matrix2d>(a_matrix).singularValues()(0);
  if (!(gamma > 0)) {
    out.status = PnPStatus::kDegenerateHomography;
    return out;
  }
  const Eigen::Matrix2d r22 = a_matrix / gamma;
  const Eigen::Matrix2d rest = Eigen::Matrix2d::Identity() - r22.transpose() * r22;
  Eigen::Vector2d b(std::sqrt(std::max(rest(0, 0), 0.0)), std::sqrt(std::max(rest(1, 1), 0.0)));
  if (rest(0, 1) < 0) b(1) = -b(1);
  Eigen::Matrix3d rotation_plane[2];
  for (int s = 0; s < 2; ++s) {
    const double sign = s == 0 ? 1.0 : -1.0;
    const Eigen::Vector3d col1(r22(0, 0), r22(1, 0), sign * b(0));
    const Eigen::Vector3d col2(r22(0, 1), r22(1, 1), sign * b(1));
    Eigen::Matrix3d m;
    m << col1, col2, col1.cross(col2);
    rotation_plane[s] = rotation_v * m;
  }
  // Least squares on the rays' lines: t = -(sum P_i)^-1 sum P_i R x_i, P_i = I - y_i y_i^T.
  Eigen::Matrix3d projector_sum = static_cast<double>(n) * Eigen::Matrix3d::Identity();
  Eigen::Vector3d rhs[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d ray_v = virt * pnp::unit_ray(rays, i);
    projector_sum.noalias() -= ray_v * ray_v.transpose();
    const Eigen::Vector2d xy = plane_xy(i);
    for (int s = 0; s < 2; ++s) {
      const Eigen::Vector3d rotated = rotation_plane[s].leftCols<2>() * xy;
      rhs[s] += rotated - ray_v * rotated.dot(ray_v);
    }
  }
  const Eigen::PartialPivLU<Eigen::Matrix3d> lu(projector_sum);
  pnp::Candidate candidates[2];
  for (int s = 0; s < 2; ++s) {
    const Eigen::Vector3d translation_v = -lu.solve(rhs[s]);
    // cam_from_world = cam_from_virtual virtual_from_plane plane_from_world.
    candidates[s].rotation = virt.transpose() * rotation_plane[s] * axes;
    candidates[s].translation = virt.transpose() * translation_v - candidates[s].rotation * centre;
  }
  return pnp::pick_candidate(rays, points, n, candidates, 2, true);
}

}  // namespace

PnPSolution ippe(const double* rays, const double* points, std::int64_t n) {
  PnPSolution out;
  const PlaneFrame frame = plane_frame(points, n);
  out.status = pnp::shape_status(shape_of(points, n, frame), true, false);
  if (out.status != PnPStatus::kOk) return out;
  Eigen::Matrix3d virt;
  out.status = virtual_camera(rays, n, &virt);
  if (out.status != PnPStatus::kOk) return out;
  const Eigen::Matrix<double, 2, 3> to_plane = frame.axes.topRows<2>();
  const auto plane_xy = [&](std::int64_t i) -> Eigen::Vector2d {
    return to_plane * (pnp::point_at(points, i) - frame.centre);
  };
  const auto image = [&](std::int64_t i) -> Eigen::Vector2d {
    const Eigen::Vector3d ray_v = virt * pnp::unit_ray(rays, i);
    return ray_v.head<2>() / ray_v(2);
  };
  Eigen::Matrix3d homography;
  if (!homography_dlt(plane_xy, image, n, &homography)) {
    out.status = PnPStatus::kDegenerateHomography;
    return out;
  }
  return finish(rays, points, n, virt, homography, plane_xy, frame.centre, frame.axes);
}

PnPSolution ippe_square(const double* rays, double square_length) {
  PnPSolution out;
  const double half = 0.5 * square_length;
  const double corners[12] = {-half, half, 0.0, half, half,  0.0,
                              half,  -half, 0.0, -half, -half, 0.0};
  Eigen::Matrix3d virt;
  out.status = virtual_camera(rays, 4, &virt);
  if (out.status != PnPStatus::kOk) return out;
  Eigen::Matrix<double, 4, 2> image;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d ray_v = virt * pnp::unit_ray(rays, i);
    image.row(i) = (ray_v.head<2>() / ray_v(2)).transpose();
  }
  Eigen::Matrix3d homography;
  if (!square_homography(image, square_length, &homography)) {
    out.status = PnPStatus::kDegenerateSquareImage;
    return out;
  }
  const auto plane_xy = [&](std::int64_t i) -> Eigen::Vector2d {
    return Eigen::Vector2d(corners[3 * i], corners[3 * i + 1]);
  };
  return finish(rays, corners, 4, virt, homography, plane_xy, Eigen::Vector3d::Zero(),
                Eigen::Matrix3d::Identity());
}

}  // namespace camgeo

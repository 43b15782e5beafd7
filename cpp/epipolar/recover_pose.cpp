#include "epipolar/recover_pose.h"

#include <Eigen/Dense>
#include <algorithm>
#include <memory>
#include <vector>

#include "triangulation/triangulate.h"
#include "triangulation/two_view_rays.h"

namespace camgeo {

void poses_from_essential(const double* essential, double* rotations, double* translations) {
  using Matrix = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  const Eigen::Map<const Matrix> e(essential);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(Eigen::Matrix3d(e),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU(), v = svd.matrixV();
  if (u.determinant() < 0) u = -u;
  if (v.determinant() < 0) v = -v;
  Eigen::Matrix3d w;
  w << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Matrix r1 = u * w * v.transpose(), r2 = u * w.transpose() * v.transpose();
  const Matrix* rs[4] = {&r1, &r1, &r2, &r2};
  for (int k = 0; k < 4; ++k) {
    std::copy(rs[k]->data(), rs[k]->data() + 9, rotations + 9 * k);
    const double sign = k % 2 == 0 ? 1.0 : -1.0;
    for (int i = 0; i < 3; ++i) translations[3 * k + i] = sign * u(i, 2);
  }
}

RecoveredPose recover_pose(const double* essential, const double* rays1, const double* rays2,
                           std::int64_t n, double* points, bool* in_front) {
  double rotations[36], translations[12];
  poses_from_essential(essential, rotations, translations);
  int best = 0;
  std::int64_t best_count = -1;
  std::unique_ptr<bool[]> valid(new bool[n > 0 ? n : 1]);
  for (int k = 0; k < 4; ++k) {
    triangulate_two_view_rays(rays1, rays2, n, rotations + 9 * k, translations + 3 * k,
                              kMidpoint, points, valid.get());
    const auto count = static_cast<std::int64_t>(std::count(valid.get(), valid.get() + n, true));
    if (count > best_count) {
      best = k;
      best_count = count;
    }
  }
  RecoveredPose out{};
  std::copy(rotations + 9 * best, rotations + 9 * best + 9, out.rotation);
  std::copy(translations + 3 * best, translations + 3 * best + 3, out.translation);
  triangulate_two_view_rays(rays1, rays2, n, out.rotation, out.translation, kLinear, points,
                            in_front);
  out.num_in_front = static_cast<std::int64_t>(std::count(in_front, in_front + n, true));
  return out;
}

}  // namespace camgeo

#include "pose/refine_pose.h"

#include <limits>

namespace camgeo {
namespace detail {

void pose_covariance(const PoseState& state, std::int64_t m, const RefineOptions& options,
                     double* covariance) {
  using Matrix6 = Eigen::Matrix<double, 6, 6>;
  const Eigen::Matrix<double, 6, 1> diagonal = state.hessian.diagonal();
  Eigen::Matrix<double, 6, 1> scale;
  for (int k = 0; k < 6; ++k) scale[k] = diagonal[k] > 0 ? 1.0 / std::sqrt(diagonal[k]) : 0.0;
  const Matrix6 scaled = scale.asDiagonal() * state.hessian * scale.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Matrix6> eigen(scaled);
  if (eigen.info() != Eigen::Success) return;
  const auto& values = eigen.eigenvalues();  // ascending
  const double bound = std::max(values[5], 0.0) * 6 * std::numeric_limits<double>::epsilon();
  for (int k = 0; k < 6; ++k) {
    if (!(values[k] > bound)) return;  // rank < 6: the pose is not determined
  }
  double sigma2;
  if (options.noise > 0) {
    sigma2 = options.noise * options.noise;
  } else {
    const std::int64_t dof = 2 * m - 6;
    if (dof <= 0) return;
    sigma2 = 2.0 * state.cost / static_cast<double>(dof);
  }
  const Matrix6 kept = scale.asDiagonal() * eigen.eigenvectors();
  const Matrix6 inverse = kept * values.cwiseInverse().asDiagonal() * kept.transpose();
  Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> result(covariance);
  result = sigma2 * inverse;
}

}  // namespace detail
}  // namespace camgeo

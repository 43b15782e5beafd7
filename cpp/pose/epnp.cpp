// EPnP: the camera pose from n >= 4 rays and world points, planar or not, in O(n).
//
// V. Lepetit, F. Moreno-Noguer and P. Fua, "EPnP: An Accurate O(n) Solution to the PnP
// Problem", IJCV 81(2), 2009, on rays: each point is an affine combination (alphas) of k
// control points (k = 4, or 3 for a planar target), whose camera coordinates lie in the
// null space of the 2n x 3k system (b1, b2 . sum_j alpha_ij c_j = 0 for the tangent basis
// b1, b2 of each ray). The null space of its normal matrix sum_i (alpha alpha^T) kron
// (I - y y^T) is accumulated in one pass; the betas of 1, 2 (3) and 4 kernel vectors come
// from the paper's linearizations, refined by Gauss-Newton on the control points' distances;
// each with both signs is a candidate, picked as camgeo.pose.solvers._common does.
#include <array>

#include <Eigen/LU>

#include "pose/pnp_common.h"

namespace camgeo {

namespace {

constexpr int kGaussNewtonSteps = 10;

template <int K>
using Kernel = std::array<Eigen::Matrix<double, K, 3>, K>;  // kernel[m]: K control points

template <int K>
constexpr int kPairs = K * (K - 1) / 2;

template <int K>
using Gram = std::array<Eigen::Matrix<double, K, K>, kPairs<K>>;

template <int K>
using Vec = Eigen::Matrix<double, K, 1>;

// Least squares with NumPy's lstsq cut-off (singular values <= eps max(rows, cols) s_max).
template <int Rows, int Cols>
Eigen::Matrix<double, Cols, 1> lstsq(const Eigen::Matrix<double, Rows, Cols>& a,
                                     const Eigen::Matrix<double, Rows, 1>& b) {
  Eigen::JacobiSVD<Eigen::Matrix<double, Rows, Cols>> svd(a,
                                                          Eigen::ComputeFullU | Eigen::ComputeFullV);
  svd.setThreshold(Eigen::NumTraits<double>::epsilon() * std::max(Rows, Cols));
  return svd.solve(b);
}

// The paper's closed-form betas for 1, 2 (and, non-planar, 3) kernel vectors, and (non-planar)
// the products beta_1 beta_a only (the original EPnP code's first approximation).
template <int K>
int initial_betas(const Gram<K>& gram, const Eigen::Matrix<double, kPairs<K>, 1>& rho,
                  std::array<Vec<K>, 4>& out) {
  constexpr int P = kPairs<K>;
  int num = 0;
  double num1 = 0.0, den1 = 0.0;
  for (int p = 0; p < P; ++p) {
    const double norm = std::sqrt(std::max(gram[p](0, 0), 0.0));
    num1 += norm * std::sqrt(rho(p));
    den1 += norm * norm;
  }
  out[num] = Vec<K>::Zero();
  out[num++](0) = num1 / std::max(den1, 1e-300);
  const auto products_of = [&](auto terms_count, int size) {
    constexpr int T = decltype(terms_count)::value;
    Eigen::Matrix<double, P, T> design;
    std::array<std::pair<int, int>, T> terms;
    int col = 0;
    for (int a = 0; a < size; ++a)
      for (int b = a; b < size; ++b) terms[col++] = {a, b};
    for (int t = 0; t < T; ++t)
      for (int p = 0; p < P; ++p)
        design(p, t) = gram[p](terms[t].first, terms[t].second) *
                       (terms[t].first == terms[t].second ? 1.0 : 2.0);
    const Eigen::Matrix<double, T, 1> products = lstsq<P, T>(design, rho);
    const auto index = [&](int a, int b) {
      for (int t = 0; t < T; ++t)
        if (terms[t].first == a && terms[t].second == b) return t;
      return 0;
    };
    Vec<K> beta = Vec<K>::Zero();
    beta(0) = std::sqrt(std::abs(products(index(0, 0))));
    for (int a = 1; a < size; ++a) {
      const double cross = products(index(0, a));
      const double sign = beta(0) > 0 ? static_cast<double>((cross > 0) - (cross < 0)) : 1.0;
      beta(a) = std::sqrt(std::abs(products(index(a, a)))) * sign;
    }
    return beta;
  };
  out[num++] = products_of(std::integral_constant<int, 3>{}, 2);
  if constexpr (K == 4) {
    out[num++] = products_of(std::integral_constant<int, 6>{}, 3);
    Eigen::Matrix<double, P, 4> design;
    for (int a = 0; a < 4; ++a)
      for (int p = 0; p < P; ++p) design(p, a) = gram[p](0, a) * (a == 0 ? 1.0 : 2.0);
    const Eigen::Vector4d products = lstsq<P, 4>(design, rho);
    const double beta1 = std::sqrt(std::abs(products(0)));
    Vec<K> beta;
    beta(0) = beta1;
    beta.template tail<3>() = products.tail<3>() / std::max(beta1, 1e-300);
    out[num++] = beta;
  }
  return num;
}

// Gauss-Newton on beta^T G_p beta = rho_p for every pair p (Lepetit et al., sec. 3.4): stops
// after a step below 1e-10 of the betas or where the normal matrix is singular.
template <int K>
Vec<K> gauss_newton(Vec<K> betas, const Gram<K>& gram,
                    const Eigen::Matrix<double, kPairs<K>, 1>& rho) {
  constexpr int P = kPairs<K>;
  for (int step_index = 0; step_index < kGaussNewtonSteps; ++step_index) {
    Eigen::Matrix<double, P, K> jacobian;
    for (int p = 0; p < P; ++p) jacobian.row(p) = 2.0 * (gram[p] * betas).transpose();
    const Eigen::Matrix<double, P, 1> residual = 0.5 * jacobian * betas - rho;
    const Eigen::Matrix<double, K, K> normal = jacobian.transpose() * jacobian;
    Eigen::PartialPivLU<Eigen::Matrix<double, K, K>> lu(normal);
    // NumPy's solve refuses an exactly singular matrix (a zero pivot).
    if ((lu.matrixLU().diagonal().array() == 0.0).any()) break;
    const Vec<K> step = lu.solve(-(jacobian.transpose() * residual));
    betas += step;
    if (step.norm() <= 1e-10 * std::max(betas.norm(), 1e-300)) break;
  }
  return betas;
}

template <int K>
PnPSolution solve(const double* rays, const double* points, std::int64_t n,
                  const PlaneFrame& frame) {
  constexpr int P = kPairs<K>;
  // Control points c_0 = centre, c_j = centre + spread_j axis_j; barycentric alphas.
  Eigen::Matrix<double, K, 3> control;
  control.row(0) = frame.centre.transpose();
  for (int j = 1; j < K; ++j)
    control.row(j) = (frame.centre + frame.spreads(j - 1) * frame.axes.row(j - 1).transpose())
                         .transpose();
  const auto alphas_of = [&](std::int64_t i) {
    Vec<K> alpha;
    const Eigen::Vector3d d = pnp::point_at(points, i) - frame.centre;
    double sum = 0.0;
    for (int j = 1; j < K; ++j) {
      alpha(j) = frame.axes.row(j - 1).dot(d) / frame.spreads(j - 1);
      sum += alpha(j);
    }
    alpha(0) = 1.0 - sum;
    return alpha;
  };
  Eigen::Matrix<double, 3 * K, 3 * K> normal = Eigen::Matrix<double, 3 * K, 3 * K>::Zero();
  Eigen::Matrix<double, K, K> alpha_products = Eigen::Matrix<double, K, K>::Zero();
  Vec<K> alpha_sum = Vec<K>::Zero();
  for (std::int64_t i = 0; i < n; ++i) {
    const Vec<K> alpha = alphas_of(i);
    const Eigen::Vector3d ray = pnp::unit_ray(rays, i);
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - ray * ray.transpose();
    const Eigen::Matrix<double, K, K> outer = alpha * alpha.transpose();
    alpha_products += outer;
    alpha_sum += alpha;
    for (int a = 0; a < K; ++a)
      for (int b = a; b < K; ++b) normal.template block<3, 3>(3 * a, 3 * b) += outer(a, b) * projector;
  }
  for (int a = 0; a < K; ++a)
    for (int b = 0; b < a; ++b)
      normal.template block<3, 3>(3 * a, 3 * b) = normal.template block<3, 3>(3 * b, 3 * a).transpose();
  const auto space = pnp::null_space_from_normal<3 * K>(normal);
  Kernel<K> kernel;  // kernel[m]: the m-th smallest singular vector, as K points
  for (int m = 0; m < K; ++m)
    for (int j = 0; j < K; ++j)
      kernel[m].row(j) = space.v.col(3 * K - 1 - m).template segment<3>(3 * j).transpose();

  Eigen::Matrix<double, P, 1> rho;
  Gram<K> gram;
  int p = 0;
  for (int a = 0; a < K; ++a) {
    for (int b = a + 1; b < K; ++b, ++p) {
      rho(p) = (control.row(a) - control.row(b)).squaredNorm();
      Eigen::Matrix<double, K, 3> diffs;
      for (int m = 0; m < K; ++m) diffs.row(m) = kernel[m].row(a) - kernel[m].row(b);
      gram[p] = diffs * diffs.transpose();
    }
  }
  // Absolute orientation from the control points alone: the centroids and cross-covariance
  // of the n point pairs are (mean alpha) C and C_cam^T W C, W the alphas' centred scatter.
  const double count = static_cast<double>(n);
  const Vec<K> mean_alpha = alpha_sum / count;
  const Eigen::Matrix<double, K, K> weights =
      alpha_products - count * mean_alpha * mean_alpha.transpose();
  const Eigen::Vector3d centre_world = control.transpose() * mean_alpha;
  std::array<Vec<K>, 4> starts;
  const int num_starts = initial_betas<K>(gram, rho, starts);
  std::array<pnp::Candidate, pnp::kMaxCandidates> candidates;
  int num = 0;
  for (int s = 0; s < num_starts; ++s) {
    const Vec<K> betas = gauss_newton<K>(starts[s], gram, rho);
    Eigen::Matrix<double, K, 3> control_cam = Eigen::Matrix<double, K, 3>::Zero();
    for (int m = 0; m < K; ++m) control_cam += betas(m) * kernel[m];
    const Eigen::Matrix3d cross = control_cam.transpose() * weights * control;
    const Eigen::Vector3d centre_cam = control_cam.transpose() * mean_alpha;
    for (const double sign : {1.0, -1.0}) {
      const Eigen::Matrix3d rotation = pnp::nearest_rotation(sign * cross);
      candidates[num++] = {rotation, sign * centre_cam - rotation * centre_world};
    }
  }
  return pnp::pick_candidate(rays, points, n, candidates.data(), num, false);
}

}  // namespace

PnPSolution epnp(const double* rays, const double* points, std::int64_t n) {
  const PlaneFrame frame = plane_frame(points, n);
  const PointShape shape = shape_of(points, n, frame);
  PnPSolution out;
  out.status = pnp::shape_status(shape, true, true);
  if (out.status != PnPStatus::kOk) return out;
  if (shape == PointShape::kPlanar) return solve<3>(rays, points, n, frame);
  return solve<4>(rays, points, n, frame);
}

}  // namespace camgeo

#include "epipolar/refine_essential.h"

#include <algorithm>
#include <cmath>

#include "epipolar/ray_terms.h"
#include "epipolar/small_linalg.h"

namespace camgeo::epipolar {

namespace {

// The signed Sampson residual of pair i: e / sqrt(max(den, 1e-300)).
inline double signed_sampson(const double* e, const double* rays1, const double* rays2,
                             std::int64_t i) {
  double alg, gradient;
  epipolar_terms(e, rays1 + 3 * i, rays2 + 3 * i, alg, gradient);
  const double den = gradient - 2.0 * alg * alg;
  return alg / std::sqrt(den > 1e-300 ? den : 1e-300);
}

double sampson_cost(const double* e, const double* rays1, const double* rays2, std::int64_t n,
                    const double* sqrt_weights) {
  double cost = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    const double r = signed_sampson(e, rays1, rays2, i) * sqrt_weights[i];
    cost += r * r;
  }
  return cost;
}

// J^T J (6, 6) and J^T r (6,) of the forward differences of models (7, 3, 3): the model,
// then its 6 perturbations.
void sampson_normal_equations(const double* models, const double* rays1, const double* rays2,
                              std::int64_t n, const double* sqrt_weights, double step,
                              double* jtj, double* g) {
  std::fill(jtj, jtj + 36, 0.0);
  std::fill(g, g + 6, 0.0);
  double jac[6];
  for (std::int64_t i = 0; i < n; ++i) {
    const double w = sqrt_weights[i];
    const double r = signed_sampson(models, rays1, rays2, i) * w;
    for (int k = 0; k < 6; ++k)
      jac[k] = (signed_sampson(models + 9 * (k + 1), rays1, rays2, i) * w - r) / step;
    for (int a = 0; a < 6; ++a) {
      g[a] += jac[a] * r;
      for (int b = a; b < 6; ++b) jtj[6 * a + b] += jac[a] * jac[b];
    }
  }
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < a; ++b) jtj[6 * a + b] = jtj[6 * b + a];
}

// Rodrigues, as estimators._so3_exp (its small-angle series below 1e-8 rad).
void so3_exp(double w0, double w1, double w2, double* out) {
  const double angle = std::sqrt(w0 * w0 + w1 * w1 + w2 * w2);
  double a, b;
  if (angle < 1e-8) {
    a = 1.0 - angle * angle / 6.0;
    b = 0.5 - angle * angle / 24.0;
  } else {
    a = std::sin(angle) / angle;
    b = (1.0 - std::cos(angle)) / (angle * angle);
  }
  const double k[9] = {0.0, -w2, w1, w2, 0.0, -w0, -w1, w0, 0.0};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double kk = k[3 * i] * k[j] + k[3 * i + 1] * k[3 + j] + k[3 * i + 2] * k[6 + j];
      out[3 * i + j] = (i == j ? 1.0 : 0.0) + a * k[3 * i + j] + b * kk;
    }
  }
}

// u diag(1, 1, 0) v^T / sqrt(2).
void essential_of(const double* u, const double* v, double* out) {
  const double c = 1.0 / std::sqrt(2.0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[3 * i + j] = (u[3 * i] * v[3 * j] + u[3 * i + 1] * v[3 * j + 1]) * c;
}

}  // namespace

void refine_essential_lm(double* u, double* v, const double* rays1, const double* rays2,
                         std::int64_t num_rays, const double* sqrt_weights,
                         const double* rot_steps, std::int64_t iterations, double step,
                         double damping, double* out) {
  double models[7 * 9], trial[9], rot_u[9], rot_v[9], jtj[36], g[6], system[36], delta[6];
  double nu[9], nv[9];
  essential_of(u, v, trial);
  double cost = sampson_cost(trial, rays1, rays2, num_rays, sqrt_weights);
  for (std::int64_t it = 0; it < iterations; ++it) {
    essential_of(u, v, models);
    for (int k = 0; k < 6; ++k) {
      matmul3(u, rot_steps + 18 * k, nu);
      matmul3(v, rot_steps + 18 * k + 9, nv);
      essential_of(nu, nv, models + 9 * (k + 1));
    }
    sampson_normal_equations(models, rays1, rays2, num_rays, sqrt_weights, step, jtj, g);
    bool improved = false;
    for (int attempt = 0; attempt < 4; ++attempt) {
      for (int a = 0; a < 6; ++a) {
        for (int c = 0; c < 6; ++c) system[6 * a + c] = jtj[6 * a + c];
        system[6 * a + a] += damping * (jtj[6 * a + a] + 1e-12);
      }
      if (!cholesky_solve(system, 6, g, delta)) {
        damping *= 10.0;
        continue;
      }
      so3_exp(delta[0], delta[1], delta[2], rot_u);
      so3_exp(delta[3], delta[4], delta[5], rot_v);
      matmul3(u, rot_u, nu);
      matmul3(v, rot_v, nv);
      essential_of(nu, nv, trial);
      const double new_cost = sampson_cost(trial, rays1, rays2, num_rays, sqrt_weights);
      if (new_cost < cost) {
        std::copy(nu, nu + 9, u);
        std::copy(nv, nv + 9, v);
        improved = cost - new_cost > 1e-10 * cost;
        cost = new_cost;
        damping *= 0.3;
        break;
      }
      damping *= 10.0;
    }
    if (!improved) break;
  }
  essential_of(u, v, out);
}

}  // namespace camgeo::epipolar

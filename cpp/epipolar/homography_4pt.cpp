#include "epipolar/homography_4pt.h"

#include <algorithm>
#include <cmath>

#include "epipolar/small_linalg.h"
#include "epipolar/tolerances.h"

namespace camgeo::epipolar {

namespace {

// Hartley-normalize 4 points p (4, 2) into out (4, 2); centroid, scale and whether the
// spread is above sqrt(eps) of the largest |coordinate|.
bool hartley4(const double* p, double* out, double& cx, double& cy, double& scale) {
  cx = 0.25 * (p[0] + p[2] + p[4] + p[6]);
  cy = 0.25 * (p[1] + p[3] + p[5] + p[7]);
  double spread = 0.0;
  double largest = 0.0;
  for (int i = 0; i < 4; ++i) {
    const double dx = p[2 * i] - cx, dy = p[2 * i + 1] - cy;
    spread += std::sqrt(dx * dx + dy * dy);
    largest = std::max(largest, std::max(std::abs(p[2 * i]), std::abs(p[2 * i + 1])));
  }
  spread *= 0.25;
  const bool ok = spread > kHomographyRtol * largest;
  scale = std::sqrt(2.0) / (ok ? spread : 1.0);
  for (int i = 0; i < 4; ++i) {
    out[2 * i] = (p[2 * i] - cx) * scale;
    out[2 * i + 1] = (p[2 * i + 1] - cy) * scale;
  }
  return ok;
}

// m (3, 3) with columns l_i p_i mapping e1, e2, e3, (1, 1, 1) to the 4 points p.
void basis_map(const double* p, double* m) {
  for (int i = 0; i < 3; ++i) {
    m[i] = p[2 * i];
    m[3 + i] = p[2 * i + 1];
    m[6 + i] = 1.0;
  }
  const double det = det3(m);
  double adj[9];
  adjugate3(m, adj);
  for (int i = 0; i < 3; ++i) {
    const double lam = (adj[3 * i] * p[6] + adj[3 * i + 1] * p[7] + adj[3 * i + 2]) / det;
    for (int r = 0; r < 3; ++r) m[3 * r + i] *= lam;
  }
}

// Whether three of the 4 normalized points are collinear (twice an area <= sqrt(eps)).
bool collinear(const double* p) {
  for (int a = 0; a < 4; ++a) {
    const int i = (a + 1) % 4, j = (a + 2) % 4, k = (a + 3) % 4;
    const double area = (p[2 * j] - p[2 * i]) * (p[2 * k + 1] - p[2 * i + 1]) -
                        (p[2 * j + 1] - p[2 * i + 1]) * (p[2 * k] - p[2 * i]);
    if (std::abs(area) <= kHomographyRtol) return true;
  }
  return false;
}

}  // namespace

void homography_4pt_batch(const double* src, const double* dst, std::int64_t num_samples,
                          double* out, bool* valid) {
  double ps[8], pd[8], ms[9], md[9], inv[9], hn[9], tmp[9];
  for (std::int64_t k = 0; k < num_samples; ++k) {
    double cxs, cys, ss, cxd, cyd, sd;
    const bool ok_s = hartley4(src + 8 * k, ps, cxs, cys, ss);
    const bool ok_d = hartley4(dst + 8 * k, pd, cxd, cyd, sd);
    bool ok = ok_s && ok_d && !collinear(ps) && !collinear(pd);
    double norm = 0.0;
    if (ok) {
      basis_map(ps, ms);
      basis_map(pd, md);
      adjugate3(ms, inv);  // ms^-1 up to scale
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          const double v = md[3 * i] * inv[j] + md[3 * i + 1] * inv[3 + j] +
                           md[3 * i + 2] * inv[6 + j];
          hn[3 * i + j] = v;
          norm += v * v;
        }
      }
      ok = norm > 0.0 && std::isfinite(norm);
    }
    if (ok) {
      norm = std::sqrt(norm);
      for (int i = 0; i < 9; ++i) hn[i] /= norm;
      ok = std::abs(det3(hn)) > kHomographyRtol / std::sqrt(27.0);
    }
    double* h = out + 9 * k;
    if (!ok) {
      for (int i = 0; i < 9; ++i) h[i] = i % 4 == 0 ? 1.0 : 0.0;
      valid[k] = false;
      continue;
    }
    // H = T_dst^-1 Hn T_src, T = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]].
    for (int i = 0; i < 3; ++i) {
      tmp[3 * i] = hn[3 * i] * ss;
      tmp[3 * i + 1] = hn[3 * i + 1] * ss;
      tmp[3 * i + 2] = hn[3 * i + 2] - ss * (hn[3 * i] * cxs + hn[3 * i + 1] * cys);
    }
    for (int j = 0; j < 3; ++j) {
      h[j] = tmp[j] / sd + cxd * tmp[6 + j];
      h[3 + j] = tmp[3 + j] / sd + cyd * tmp[6 + j];
      h[6 + j] = tmp[6 + j];
    }
    norm = 0.0;
    for (int i = 0; i < 9; ++i) norm += h[i] * h[i];
    norm = std::sqrt(norm);
    const double h22 = h[8];
    const double div = std::abs(h22) > kHomographyRtol * norm ? h22 : (h22 >= 0.0 ? norm : -norm);
    for (int i = 0; i < 9; ++i) h[i] /= div;
    valid[k] = true;
  }
}

}  // namespace camgeo::epipolar

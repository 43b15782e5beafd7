// Bindings of the epipolar room (camgeo._core.epipolar): the two-view minimal solvers,
// scores and refits of camgeo.epipolar.estimators, and find_homography and
// find_fundamental_matrix in one call. Shapes as the docstrings say, arrays C-contiguous
// float64 / int64 / bool, checked by the Python side.
#include <algorithm>
#include <vector>

#include "common/ndarray.h"
#include "epipolar/find_fundamental.h"
#include "epipolar/find_homography.h"
#include "epipolar/fundamental_7pt.h"
#include "epipolar/homography_4pt.h"
#include "epipolar/model_selection.h"
#include "epipolar/real_roots.h"
#include "epipolar/recover_pose.h"
#include "epipolar/refine_essential.h"
#include "epipolar/refit.h"
#include "epipolar/relpose_5pt.h"
#include "epipolar/scoring.h"
#include "camera/pinhole_rays.h"

namespace camgeo {

namespace {

using namespace camgeo::epipolar;

std::int64_t len(const CI64& a) { return static_cast<std::int64_t>(a.shape(0)); }

PairSet pairs(const CF64& data1, const CF64& data2, const CI64& indices,
              const bool* usable = nullptr, double scale = 1.0) {
  return {data1.data(), data2.data(), usable, scale, indices.data(), len(indices)};
}

using ScoreKernel = void (*)(const double*, std::int64_t, const PairSet&, double, double,
                             std::int64_t*, double*);
using ErrorKernel = void (*)(const double*, std::int64_t, const PairSet&, double*);

void bind_pixel_score(nb::module_& m, const char* name, ScoreKernel kernel, const char* doc) {
  m.def(
      name,
      [kernel](CF64 models, CF64 pixels1, CF64 pixels2, CI64 indices, double t2, double bound,
               I64 counts, F64 costs) {
        const PairSet p = pairs(pixels1, pixels2, indices);
        const std::int64_t num_models = static_cast<std::int64_t>(models.shape(0));
        nb::gil_scoped_release release;
        kernel(models.data(), num_models, p, t2, bound, counts.data(), costs.data());
      },
      nb::arg("models"), nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("indices"),
      nb::arg("t2"), nb::arg("bound"), nb::arg("counts"), nb::arg("costs"), doc);
}

void bind_pixel_errors(nb::module_& m, const char* name, ErrorKernel kernel, const char* doc) {
  m.def(
      name,
      [kernel](CF64 models, CF64 pixels1, CF64 pixels2, CI64 indices, F64 out) {
        const PairSet p = pairs(pixels1, pixels2, indices);
        const std::int64_t num_models = static_cast<std::int64_t>(models.shape(0));
        nb::gil_scoped_release release;
        kernel(models.data(), num_models, p, out.data());
      },
      nb::arg("models"), nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("indices"),
      nb::arg("out"), doc);
}

}  // namespace

void bind_epipolar(nb::module_& m) {
  m.def(
      "fundamental_7pt_batch",
      [](CF64 points1, CF64 points2, CI64 samples, CF64 t1, CF64 t2, F64 out, I64 counts) {
        nb::gil_scoped_release release;
        fundamental_7pt_batch(points1.data(), points2.data(), samples.data(), len(samples),
                              t1.data(), t2.data(), out.data(), counts.data());
      },
      nb::arg("points1"), nb::arg("points2"), nb::arg("samples"), nb::arg("t1"), nb::arg("t2"),
      nb::arg("out"), nb::arg("counts"),
      "Seven-point fundamentals out (S, 3, 3, 3) and counts (S,) of samples (S, 7) of indices\n"
      "into points1, points2 (N, 2), mapped by T2^T F T1 (t1, t2 (3, 3)), unit norm.");
  m.def(
      "homography_4pt_batch",
      [](CF64 src, CF64 dst, F64 out, Bool valid) {
        const std::int64_t s = static_cast<std::int64_t>(src.shape(0));
        nb::gil_scoped_release release;
        homography_4pt_batch(src.data(), dst.data(), s, out.data(), valid.data());
      },
      nb::arg("src"), nb::arg("dst"), nb::arg("out"), nb::arg("valid"),
      "Homographies out (S, 3, 3) (dst ~ H src) and valid (S,) of samples src, dst (S, 4, 2).");
  m.def(
      "relpose_5pt_batch",
      [](CF64 rays1, CF64 rays2, CF64 mix, F64 out, I64 counts) {
        const std::int64_t s = static_cast<std::int64_t>(rays1.shape(0));
        nb::gil_scoped_release release;
        relpose_5pt_batch(rays1.data(), rays2.data(), s, mix.data(), out.data(), counts.data());
      },
      nb::arg("rays1"), nb::arg("rays2"), nb::arg("mix"), nb::arg("out"), nb::arg("counts"),
      "Five-point essentials out (S, 10, 3, 3) and counts (S,) of ray samples (S, 5, 3);\n"
      "mix (4, 4) mixes the null-space basis.");

  bind_pixel_score(m, "sampson_score", sampson_score,
                   "Inlier counts (M,) and MSAC costs (M,) of fundamentals models (M, 3, 3)\n"
                   "on the pairs indices (n,) of pixels (N, 2): squared Sampson distances;\n"
                   "a finite bound stops each of fewer than 8 models where its cost reaches it.");
  bind_pixel_score(m, "transfer_score", transfer_score,
                   "Inlier counts (M,) and MSAC costs (M,) of homographies (M, 3, 3) on the\n"
                   "pairs indices (n,): squared transfer errors in image 2; bound as sampson_score.");
  bind_pixel_errors(m, "sampson_errors", sampson_errors,
                    "Squared Sampson distances out (M, n) of fundamentals (M, 3, 3) on indices (n,).");
  bind_pixel_errors(m, "transfer_errors", transfer_errors,
                    "Squared transfer errors out (M, n) of homographies (M, 3, 3) on indices (n,).");
  m.def(
      "ray_sampson_score",
      [](CF64 models, CF64 rays1, CF64 rays2, CBool usable, double scale, CI64 indices,
         double t2, double bound, I64 counts, F64 costs) {
        const PairSet p = pairs(rays1, rays2, indices, usable.data(), scale);
        const std::int64_t num_models = static_cast<std::int64_t>(models.shape(0));
        nb::gil_scoped_release release;
        ray_sampson_score(models.data(), num_models, p, t2, bound, counts.data(), costs.data());
      },
      nb::arg("models"), nb::arg("rays1"), nb::arg("rays2"), nb::arg("usable"), nb::arg("scale"),
      nb::arg("indices"), nb::arg("t2"), nb::arg("bound"), nb::arg("counts"), nb::arg("costs"),
      "Inlier counts (M,) and MSAC costs (M,) of essentials (M, 3, 3) on the pairs indices (n,)\n"
      "of rays (N, 3): ray Sampson errors times scale; usable (N,) False is an outlier.");
  m.def(
      "ray_sampson_errors",
      [](CF64 models, CF64 rays1, CF64 rays2, CBool usable, double scale, CI64 indices,
         F64 out) {
        const PairSet p = pairs(rays1, rays2, indices, usable.data(), scale);
        const std::int64_t num_models = static_cast<std::int64_t>(models.shape(0));
        nb::gil_scoped_release release;
        ray_sampson_errors(models.data(), num_models, p, out.data());
      },
      nb::arg("models"), nb::arg("rays1"), nb::arg("rays2"), nb::arg("usable"), nb::arg("scale"),
      nb::arg("indices"), nb::arg("out"),
      "Ray Sampson errors out (M, n) (times scale) of essentials (M, 3, 3) on indices (n,).");

  m.def(
      "fundamental_refit",
      [](CF64 pixels1, CF64 pixels2, CI64 indices, double rtol, F64 out) {
        nb::gil_scoped_release release;
        return fundamental_refit(pixels1.data(), pixels2.data(), indices.data(), len(indices),
                                 rtol, out.data());
      },
      nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("indices"), nb::arg("rtol"),
      nb::arg("out"),
      "Normalized 8-point fit out (3, 3) of the pairs indices (n >= 8) of pixels (N, 2);\n"
      "False when degenerate (second singular value below rtol of the largest).");
  m.def(
      "homography_refit",
      [](CF64 pixels1, CF64 pixels2, CI64 indices, F64 out) {
        nb::gil_scoped_release release;
        return homography_refit(pixels1.data(), pixels2.data(), indices.data(), len(indices),
                                out.data());
      },
      nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("indices"), nb::arg("out"),
      "Normalized DLT out (3, 3) of the pairs indices (n >= 4) of pixels (N, 2); validity.");
  m.def(
      "refine_essential_lm",
      [](F64 u, F64 v, CF64 rays1, CF64 rays2, CF64 sqrt_weights, CF64 rot_steps,
         std::int64_t iterations, double step, double damping, F64 out) {
        const std::int64_t n = static_cast<std::int64_t>(rays1.shape(0));
        nb::gil_scoped_release release;
        refine_essential_lm(u.data(), v.data(), rays1.data(), rays2.data(), n,
                            sqrt_weights.data(), rot_steps.data(), iterations, step, damping,
                            out.data());
      },
      nb::arg("u"), nb::arg("v"), nb::arg("rays1"), nb::arg("rays2"), nb::arg("sqrt_weights"),
      nb::arg("rot_steps"), nb::arg("iterations"), nb::arg("step"), nb::arg("damping"),
      nb::arg("out"),
      "Levenberg-Marquardt of E = u diag(1, 1, 0) v^T / sqrt(2) (u, v (3, 3), updated) on the\n"
      "signed Sampson errors of rays (N, 3) weighted by sqrt_weights (N,); rot_steps\n"
      "(6, 2, 3, 3). Writes E (3, 3) to out.");

  m.def(
      "find_homography",
      [](CF64 pixels1, CF64 pixels2, double threshold, double confidence,
         std::int64_t max_iterations, std::uint64_t seed, Bool mask, F64 model,
         Bool inlier_mask, F64 homography) {
        FindHomographyOptions options;
        options.threshold = threshold;
        options.confidence = confidence;
        options.max_iterations = max_iterations;
        options.seed = seed;
        const auto n = static_cast<std::int64_t>(pixels1.shape(0));
        FindHomographyReport r;
        {
          nb::gil_scoped_release release;
          r = find_homography(pixels1.data(), pixels2.data(), n, options);
          std::copy(r.ransac.mask.begin(), r.ransac.mask.end(), mask.data());
          std::copy(r.ransac.model.h, r.ransac.model.h + 9, model.data());
          std::copy(r.inlier_mask.begin(), r.inlier_mask.end(), inlier_mask.data());
          std::copy(r.homography.h, r.homography.h + 9, homography.data());
        }
        const auto& q = r.ransac;
        return nb::make_tuple(static_cast<int>(r.failure), r.distinct, r.total_distinct,
                              r.distinct_log10_nfa, r.p0, r.rms_error, q.found, q.num_inliers,
                              q.score, q.raw_inliers, q.drawn, q.num_models, q.num_degenerate,
                              q.num_rejected, q.num_lo, q.exhaustive, q.needed);
      },
      nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("threshold"), nb::arg("confidence"),
      nb::arg("max_iterations"), nb::arg("seed"), nb::arg("mask"), nb::arg("model"),
      nb::arg("inlier_mask"), nb::arg("homography"),
      "find_homography on pixels1, pixels2 (N, 2), N >= 4, finite (epipolar/find_homography.h):\n"
      "the threshold (px), confidence, most samples and a seed; fills mask (N,) and model\n"
      "(3, 3) (the search's inliers and best model), inlier_mask (N,) and homography (3, 3)\n"
      "(the final fit's, scaled; all False on failure). Returns\n"
      "(failure, distinct, total_distinct, distinct_log10_nfa, p0, rms_error, found,\n"
      "num_inliers, score, raw_inliers, drawn, num_models, num_degenerate, num_rejected,\n"
      "num_lo, exhaustive, needed).");

  m.def(
      "real_roots",
      [](CF64 poly, F64 roots) {
        const int n = static_cast<int>(poly.shape(0));
        if (n > kMaxCoefficients) return -1;
        return real_roots(poly.data(), n, roots.data(), static_cast<int>(roots.shape(0)));
      },
      nb::arg("poly"), nb::arg("roots"),
      "The real roots of poly (n <= 16, ascending coefficients) into roots, increasing; their\n"
      "count (-1 for n > 16). For tests.");
  m.def(
      "symmetric_eigh",
      [](CF64 a, F64 values, F64 vectors) {
        const int n = static_cast<int>(a.shape(0));
        if (n > 9) return false;
        symmetric_eigh(a.data(), n, values.data(), vectors.data());
        return true;
      },
      nb::arg("a"), nb::arg("values"), nb::arg("vectors"),
      "numpy.linalg.eigh of a symmetric a (n, n), n <= 9, by cyclic Jacobi: values (n,)\n"
      "ascending, vectors (n, n) by columns; False for n > 9. For tests.");

  // recover_relative_pose of one problem (epipolar/recover_pose.h).
  m.def(
      "recover_relative_pose",
      [](CF64 essential, CF64 pixels1, CF64 pixels2, F64 rays1, F64 rays2, CBool use,
         nb::handle intrinsics1, bool skew1, nb::handle intrinsics2, bool skew2, F64 points,
         Bool in_front, F64 rotation, F64 translation) {
        const std::int64_t n = static_cast<std::int64_t>(pixels1.shape(0));
        const auto lens_free = [n](nb::handle intrinsics, bool skew, const CF64& pixels,
                                   F64& rays) {
          if (intrinsics.is_none()) return;
          const CF64 k = nb::cast<CF64>(intrinsics);
          lens_free_rays(k.data(), skew, pixels.data(), n, rays.data());
        };
        lens_free(intrinsics1, skew1, pixels1, rays1);
        lens_free(intrinsics2, skew2, pixels2, rays2);
        RecoveredPose pose{};
        {
          nb::gil_scoped_release release;
          std::vector<std::int64_t> idx;
          for (std::int64_t i = 0; i < n; ++i) {
            if (use.data()[i]) idx.push_back(i);
          }
          const auto k = static_cast<std::int64_t>(idx.size());
          std::vector<double> y1(3 * k), y2(3 * k), x(3 * k);
          std::vector<char> front(k > 0 ? k : 1);
          for (std::int64_t q = 0; q < k; ++q) {
            std::copy(rays1.data() + 3 * idx[q], rays1.data() + 3 * idx[q] + 3, &y1[3 * q]);
            std::copy(rays2.data() + 3 * idx[q], rays2.data() + 3 * idx[q] + 3, &y2[3 * q]);
          }
          if (k > 0) {
            pose = recover_pose(essential.data(), y1.data(), y2.data(), k, x.data(),
                                reinterpret_cast<bool*>(front.data()));
          }
          std::fill(points.data(), points.data() + 3 * n, 0.0);
          std::fill(in_front.data(), in_front.data() + n, false);
          for (std::int64_t q = 0; q < k; ++q) {
            std::copy(&x[3 * q], &x[3 * q] + 3, points.data() + 3 * idx[q]);
            in_front.data()[idx[q]] = front[q] != 0;
          }
        }
        std::copy(pose.rotation, pose.rotation + 9, rotation.data());
        std::copy(pose.translation, pose.translation + 3, translation.data());
        return pose.num_in_front;
      },
      nb::arg("essential"), nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("rays1"),
      nb::arg("rays2"), nb::arg("use"), nb::arg("intrinsics1").none(), nb::arg("skew1"),
      nb::arg("intrinsics2").none(), nb::arg("skew2"), nb::arg("points"),
      nb::arg("in_front"), nb::arg("rotation"), nb::arg("translation"),
      "The number of pairs in front under the chosen pose: recover_relative_pose on the pairs\n"
      "`use` (N,) bool of rays1, rays2 (N, 3) (epipolar/recover_pose.h), essential (3, 3).\n"
      "intrinsics1/2 (5,) (fx, fy, cx, cy, skew) of a pinhole without distortion (with its\n"
      "skew flag) fill rays1/2 from pixels1/2 (N, 2) first; None: the rays are given. Writes\n"
      "points (N, 3) (0 where not in front), in_front (N,), rotation (3, 3), translation (3,).");
  m.def(
      "find_fundamental_matrix",
      [](CF64 pixels1, CF64 pixels2, double threshold, double confidence,
         std::int64_t max_iterations, double lo_threshold_factor, std::int64_t lo_inner_samples,
         double chance_probability, std::int64_t min_samples, std::uint64_t seed,
         F64 ransac_model, Bool ransac_mask, F64 fundamental, Bool mask) {
        const auto n = static_cast<std::int64_t>(pixels1.shape(0));
        FindFundamentalOptions options;
        options.threshold = threshold;
        options.confidence = confidence;
        options.max_iterations = max_iterations;
        options.lo_threshold_factor = lo_threshold_factor;
        options.lo_inner_samples = lo_inner_samples;
        options.chance_probability = chance_probability;
        options.min_samples = min_samples;
        options.seed = seed;
        FindFundamentalReport r;
        {
          nb::gil_scoped_release release;
          r = find_fundamental(pixels1.data(), pixels2.data(), n, options);
          std::copy(r.ransac.model.f, r.ransac.model.f + 9, ransac_model.data());
          std::copy(r.fundamental.f, r.fundamental.f + 9, fundamental.data());
          std::copy(r.ransac.mask.begin(), r.ransac.mask.end(), ransac_mask.data());
          std::copy(r.mask.begin(), r.mask.end(), mask.data());
        }
        const auto& q = r.ransac;
        const auto& h = r.planar;
        return nb::make_tuple(static_cast<int>(r.failure), r.distinct, r.total_distinct,
                              r.distinct_log10_nfa, h.close, h.gric_h, h.gric_f, h.sigma_sq,
                              q.found, q.num_inliers, q.score, q.raw_inliers, q.drawn,
                              q.num_models, q.num_degenerate, q.num_rejected, q.num_lo,
                              q.exhaustive, q.needed);
      },
      nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("threshold"), nb::arg("confidence"),
      nb::arg("max_iterations"), nb::arg("lo_threshold_factor"), nb::arg("lo_inner_samples"),
      nb::arg("chance_probability"), nb::arg("min_samples"), nb::arg("seed"),
      nb::arg("ransac_model"), nb::arg("ransac_mask"), nb::arg("fundamental"), nb::arg("mask"),
      "find_fundamental_matrix on pixels (N, 2), N >= 8, finite (epipolar/find_fundamental.h):\n"
      "the search, final fit, distinct pairs and planar test, drawing at least min_samples\n"
      "samples; fills the search's model (3, 3) and inliers (N,), the final F (3, 3) and its\n"
      "inliers (N,). Returns (failure, distinct, total_distinct, distinct_log10_nfa, close,\n"
      "gric_h, gric_f, sigma_sq, found, num_inliers, score, raw_inliers, drawn, num_models,\n"
      "num_degenerate, num_rejected, num_lo, exhaustive, needed): the failure code, the\n"
      "distinct counts, the planar vote (pairs voted on, GRICs, noise variance), the search's\n"
      "counts.");
  m.def(
      "homography_sampson_errors",
      [](CF64 h, CF64 pixels1, CF64 pixels2, F64 out) {
        const auto n = static_cast<std::int64_t>(pixels1.shape(0));
        nb::gil_scoped_release release;
        for (std::int64_t i = 0; i < n; ++i) {
          out.data()[i] =
              homography_sampson_error(h.data(), pixels1.data() + 2 * i, pixels2.data() + 2 * i);
        }
      },
      nb::arg("h"), nb::arg("pixels1"), nb::arg("pixels2"), nb::arg("out"),
      "Squared Sampson distances in R^4 out (N,) of pixels (N, 2) to x2 ~ H x1, H (3, 3)\n"
      "(epipolar/model_selection.h). For tests.");
  m.def(
      "noise_sigma_sq",
      [](CF64 errors_sq, double bound_sq) {
        const double* e = errors_sq.data();
        return noise_sigma_sq(std::vector<double>(e, e + errors_sq.shape(0)), bound_sq);
      },
      nb::arg("errors_sq"), nb::arg("bound_sq"),
      "The noise variance of squared Sampson distances errors_sq (n,) below bound_sq\n"
      "(epipolar/model_selection.h). For tests.");
  m.def(
      "select_planar",
      [](CF64 errors_f, CF64 errors_h, CBool close, double threshold, double sigma_sq, double p0,
         std::int64_t num_tests) {
        const std::vector<bool> use(close.data(), close.data() + close.shape(0));
        const PlanarVote v =
            select_planar(errors_f.data(), errors_h.data(), use, threshold, sigma_sq, p0, num_tests);
        return nb::make_tuple(v.planar, v.gric_h, v.gric_f);
      },
      nb::arg("errors_f"), nb::arg("errors_h"), nb::arg("close"), nb::arg("threshold"),
      nb::arg("sigma_sq"), nb::arg("p0"), nb::arg("num_tests"),
      "The GRIC vote of F against a homography (epipolar/model_selection.h) on squared\n"
      "distances (N,) and the pairs close (N,): (planar, gric_h, gric_f). For tests.");
}

}  // namespace camgeo

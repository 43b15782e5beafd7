// Bindings of the triangulation room (camgeo._core.triangulation).
//
// Each function keeps the name, arguments and results of the numba kernel it
// replaced (camgeo.triangulation._kernels, until the port). The bindings allocate the
// outputs (new NumPy arrays, returned without a copy) and release the GIL around the
// kernel. accept_steps updates its arrays in place (they must be C-contiguous of the
// right dtype: no silent copy).
#include <cstddef>
#include <cstdint>
#include <vector>

#include "camera/lens.h"

#include "common/ndarray.h"
#include "triangulation/accept_steps.h"
#include "triangulation/arrays.h"
#include "triangulation/damped_steps.h"
#include "triangulation/group_by_index.h"
#include "triangulation/normal_equations.h"
#include "triangulation/observation_checks.h"
#include "camera/pinhole_rays.h"
#include "triangulation/reduce_per_point.h"
#include "triangulation/to_cameras.h"
#include "triangulation/triangulate.h"
#include "triangulation/triangulate_problem.h"
#include "triangulation/two_view_rays.h"
#include "triangulation/two_view_valid.h"

namespace camgeo {

namespace {

template <typename A>
std::int64_t rows(const A& a) {
  return static_cast<std::int64_t>(a.shape(0));
}

using Vector = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu, nb::ndim<1>>;

// The lenses of camgeo.camera._lens.lens_spec tuples (kind, params, extras), one per camera;
// with rays, also each observation's lens-free ray (every camera is then a pinhole
// without distortion, extras[0] == 0).
std::vector<Lens> lenses_of(nb::handle specs, const CI64& image_idx, const CF64& pixels,
                            double* rays) {
  std::vector<Lens> lenses;
  std::vector<std::vector<double>> intrinsics;
  std::vector<bool> skew;
  for (nb::handle spec : specs) {
    const int kind = nb::cast<int>(spec[0]);
    const Vector params = nb::cast<Vector>(spec[1]);
    const Vector extras = nb::cast<Vector>(spec[2]);
    lenses.emplace_back(static_cast<Lens::Kind>(kind), params.data(),
                        static_cast<int>(params.shape(0)), extras.data(),
                        static_cast<int>(extras.shape(0)));
    if (rays != nullptr) {
      const bool has_skew = extras.data()[1] != 0;
      std::vector<double> k(5, 0.0);
      std::copy(params.data(), params.data() + (has_skew ? 5 : 4), k.begin());
      intrinsics.push_back(k);
      skew.push_back(has_skew);
    }
  }
  if (rays != nullptr) {
    for (std::int64_t k = 0; k < rows(image_idx); ++k) {
      const std::int64_t c = image_idx.data()[k];
      lens_free_rays(intrinsics[c].data(), skew[c], pixels.data() + 2 * k, 1, rays + 3 * k);
    }
  }
  return lenses;
}

}  // namespace

void bind_triangulation(nb::module_& m) {
  m.attr("OK") = static_cast<int>(kOk);
  m.attr("TOO_FEW_VIEWS") = static_cast<int>(kTooFewViews);
  m.attr("DEGENERATE") = static_cast<int>(kDegenerate);
  m.attr("METHOD_LINEAR") = static_cast<int>(kLinear);
  m.attr("METHOD_MIDPOINT") = static_cast<int>(kMidpoint);
  m.attr("METHOD_OPTIMAL") = static_cast<int>(kOptimal);

  m.def(
      "group_by_index",
      [](CI64 indices, std::int64_t count) {
        auto order = new_array<std::int64_t>({indices.shape(0)});
        auto offsets = new_array<std::int64_t>({static_cast<std::size_t>(count) + 1});
        {
          nb::gil_scoped_release release;
          group_by_index(indices.data(), rows(indices), count, order.data(), offsets.data());
        }
        return nb::make_tuple(order, offsets);
      },
      nb::arg("indices"), nb::arg("count"),
      "(order (M,), offsets (count + 1,)): a stable counting sort of indices (M,) in "
      "[0, count); order[offsets[j]:offsets[j + 1]] hold index j, increasing.");

  m.def(
      "triangulate",
      [](CF64 rays_cam, CBool usable, CI64 image_idx, CI64 order, CI64 offsets, CF64 rotations,
         CF64 centres, CF64 focal, int method) {
        const std::size_t num_points = offsets.shape(0) - 1;
        auto points = new_array<double>({num_points, 3});
        auto status = new_array<std::int8_t>({num_points});
        {
          nb::gil_scoped_release release;
          triangulate(rays_cam.data(), usable.data(), image_idx.data(), order.data(),
                      offsets.data(), static_cast<std::int64_t>(num_points), rotations.data(),
                      centres.data(), focal.data(), method, points.data(), status.data());
        }
        return nb::make_tuple(points, status);
      },
      nb::arg("rays_cam"), nb::arg("usable"), nb::arg("image_idx"), nb::arg("order"),
      nb::arg("offsets"), nb::arg("rotations"), nb::arg("centres"), nb::arg("focal"),
      nb::arg("method"),
      "(points (P, 3), status (P,) int8): rays_cam (M, 3) nonzero, usable (M,), image_idx "
      "(M,), order/offsets by point (group_by_index), rotations (C, 3, 3) cam_from_world, "
      "centres (C, 3), focal (C, 2); method METHOD_LINEAR/MIDPOINT/OPTIMAL. NaN where "
      "status is not OK.");

  m.def(
      "reduce_per_point",
      [](CI64 order, CI64 offsets, CBool used, CI64 image_idx, CF64 squared_error,
         CBool in_front, CF64 points, CF64 centres) {
        const std::size_t num_points = offsets.shape(0) - 1;
        auto rms = new_array<double>({num_points});
        auto worst = new_array<double>({num_points});
        auto front = new_array<bool>({num_points});
        auto angle = new_array<double>({num_points});
        {
          nb::gil_scoped_release release;
          reduce_per_point(order.data(), offsets.data(), static_cast<std::int64_t>(num_points),
                           used.data(), image_idx.data(), squared_error.data(),
                           in_front.data(), points.data(), centres.data(), rms.data(),
                           worst.data(), front.data(), angle.data());
        }
        return nb::make_tuple(rms, worst, front, angle);
      },
      nb::arg("order"), nb::arg("offsets"), nb::arg("used"), nb::arg("image_idx"),
      nb::arg("squared_error"), nb::arg("in_front"), nb::arg("points"), nb::arg("centres"),
      "(rms, worst, front, angle_deg), each (P,), over the used observations (M,) of each "
      "point (order/offsets by point); points (P, 3), centres (C, 3).");

  m.def(
      "to_cameras",
      [](CF64 points, CI64 point_idx, CI64 image_idx, CI64 obs, CF64 rotations,
         CF64 translations) {
        auto out = new_array<double>({obs.shape(0), 3});
        {
          nb::gil_scoped_release release;
          to_cameras(points.data(), point_idx.data(), image_idx.data(), obs.data(), rows(obs),
                     rotations.data(), translations.data(), out.data());
        }
        return out;
      },
      nb::arg("points"), nb::arg("point_idx"), nb::arg("image_idx"), nb::arg("obs"),
      nb::arg("rotations"), nb::arg("translations"),
      "R_c X + t_c (K, 3) for the observations obs (K,): points (P, 3), point_idx and "
      "image_idx (M,), rotations (C, 3, 3), translations (C, 3).");

  m.def(
      "observation_checks",
      [](CBool evaluated, CF64 residuals, CBool projected, CF64 rays, CF64 points_cam) {
        auto squared = new_array<double>({evaluated.shape(0)});
        auto front = new_array<bool>({evaluated.shape(0)});
        {
          nb::gil_scoped_release release;
          observation_checks(evaluated.data(), residuals.data(), projected.data(), rays.data(),
                             points_cam.data(), rows(evaluated), squared.data(), front.data());
        }
        return nb::make_tuple(squared, front);
      },
      nb::arg("evaluated"), nb::arg("residuals"), nb::arg("projected"), nb::arg("rays"),
      nb::arg("points_cam"),
      "(squared (M,), front (M,)): |residual|^2 (inf where not evaluated or not projected) "
      "and y . X_cam > 0; residuals (M, 2), rays and points_cam (M, 3).");

  m.def(
      "normal_equations",
      [](CI64 point_idx, CBool evaluated, CI64 image_idx, CF64 residuals, CBool projected,
         CF64 d_cam, CF64 rotations, std::int64_t size) {
        const std::size_t p = static_cast<std::size_t>(size);
        auto hessian = new_array<double>({p, 3, 3});
        auto gradient = new_array<double>({p, 3});
        auto cost = new_array<double>({p});
        {
          nb::gil_scoped_release release;
          normal_equations(point_idx.data(), evaluated.data(), image_idx.data(),
                           residuals.data(), projected.data(), d_cam.data(), rotations.data(),
                           rows(evaluated), size, hessian.data(), gradient.data(), cost.data());
        }
        return nb::make_tuple(hessian, gradient, cost);
      },
      nb::arg("point_idx"), nb::arg("evaluated"), nb::arg("image_idx"), nb::arg("residuals"),
      nb::arg("projected"), nb::arg("d_cam"), nb::arg("rotations"), nb::arg("size"),
      "(J^T J (P, 3, 3), J^T r (P, 3), sum |r|^2 (P,)) per point (P = size) over the "
      "evaluated observations (M,); d_cam (M, 2, 3), rotations (C, 3, 3).");

  m.def(
      "two_view_valid",
      [](CF64 points, CF64 y1, CF64 y2, CF64 rotation, CF64 translation, double parallel_sin) {
        auto valid = new_array<bool>({points.shape(0)});
        {
          nb::gil_scoped_release release;
          two_view_valid(points.data(), y1.data(), y2.data(), rows(points), rotation.data(),
                         translation.data(), parallel_sin, valid.data());
        }
        return valid;
      },
      nb::arg("points"), nb::arg("y1"), nb::arg("y2"), nb::arg("rotation"),
      nb::arg("translation"), nb::arg("parallel_sin"),
      "valid (N,): finite, rays not parallel, in front of both cameras; points, y1, y2 "
      "(N, 3), rotation (3, 3), translation (3,) of cam2_from_cam1.");

  m.def(
      "damped_steps",
      [](CF64 hessian, CF64 gradient, CF64 damping, CI64 idx) {
        auto steps = new_array<double>({idx.shape(0), 3});
        auto predicted = new_array<double>({idx.shape(0)});
        {
          nb::gil_scoped_release release;
          damped_steps(hessian.data(), gradient.data(), damping.data(), idx.data(), rows(idx),
                       steps.data(), predicted.data());
        }
        return nb::make_tuple(steps, predicted);
      },
      nb::arg("hessian"), nb::arg("gradient"), nb::arg("damping"), nb::arg("idx"),
      "(steps (K, 3), predicted (K,)): (H + lambda diag(H)) s = -g for the points idx "
      "(K,); hessian (P, 3, 3), gradient (P, 3), damping (P,).");

  m.def(
      "accept_steps",
      [](CI64 idx, CF64 steps, CF64 predicted, F64 points, F64 hessian, F64 gradient, F64 cost,
         CF64 new_hessian, CF64 new_gradient, CF64 new_cost, F64 damping, Bool active,
         double step_tol, double cost_tol, double damping_max) {
        nb::gil_scoped_release release;
        accept_steps(idx.data(), rows(idx), steps.data(), predicted.data(), points.data(),
                     hessian.data(), gradient.data(), cost.data(), new_hessian.data(),
                     new_gradient.data(), new_cost.data(), damping.data(), active.data(),
                     step_tol, cost_tol, damping_max);
      },
      nb::arg("idx"), nb::arg("steps"), nb::arg("predicted"), nb::arg("points").noconvert(),
      nb::arg("hessian").noconvert(), nb::arg("gradient").noconvert(),
      nb::arg("cost").noconvert(), nb::arg("new_hessian"), nb::arg("new_gradient"),
      nb::arg("new_cost"), nb::arg("damping").noconvert(), nb::arg("active").noconvert(),
      nb::arg("step_tol"), nb::arg("cost_tol"), nb::arg("damping_max"),
      "Take or refuse the steps (K, 3) of the points idx (K,), in place: points (P, 3), "
      "hessian (P, 3, 3), gradient (P, 3), cost, damping, active (P,).");
  m.def(
      "triangulate_problem",
      [](nb::handle lenses, CF64 rotations, CF64 translations, CF64 focal, CI64 point_idx,
         CI64 image_idx, CF64 pixels, nb::handle rays, nb::handle usable,
         std::int64_t num_points, int method, bool refine, std::int64_t max_iterations,
         double min_angle_deg, double max_error_px, double sigma_px) {
        const std::size_t m = image_idx.shape(0), p = static_cast<std::size_t>(num_points);
        std::vector<double> own_rays;
        std::vector<char> own_usable;
        const double* ray_data = nullptr;
        const bool* usable_data = nullptr;
        if (rays.is_none()) {
          own_rays.resize(3 * m);
          own_usable.assign(m, 1);
          ray_data = own_rays.data();
          usable_data = reinterpret_cast<const bool*>(own_usable.data());
        }
        const std::vector<Lens> lens_list =
            lenses_of(lenses, image_idx, pixels, rays.is_none() ? own_rays.data() : nullptr);
        CF64 given_rays;
        CBool given_usable;
        if (!rays.is_none()) {
          given_rays = nb::cast<CF64>(rays);
          given_usable = nb::cast<CBool>(usable);
          ray_data = given_rays.data();
          usable_data = given_usable.data();
        }
        auto points = new_array<double>({p, 3});
        auto status = new_array<std::int8_t>({p});
        auto rms = new_array<double>({p});
        auto worst = new_array<double>({p});
        auto angle = new_array<double>({p});
        auto front = new_array<bool>({p});
        auto views = new_array<std::int64_t>({p});
        nb::object covariance = nb::none();
        double* covariance_data = nullptr;
        if (sigma_px > 0.0) {
          auto c = new_array<double>({p, 3, 3});
          covariance_data = c.data();
          covariance = nb::cast(c);
        }
        TriangulationOptions options;
        options.method = method;
        options.refine = refine;
        options.max_iterations = max_iterations;
        options.min_angle_deg = min_angle_deg;
        options.max_error_px = max_error_px;
        options.sigma_px = sigma_px;
        const TriangulationOutputs out{points.data(), status.data(), rms.data(),
                                       worst.data(),  angle.data(),  front.data(),
                                       views.data(),  covariance_data};
        std::int64_t iterations = 0;
        {
          nb::gil_scoped_release release;
          iterations = triangulate_problem(
              lens_list, rotations.data(), translations.data(), focal.data(), point_idx.data(),
              image_idx.data(), pixels.data(), ray_data, usable_data,
              static_cast<std::int64_t>(m), num_points, options, out);
        }
        return nb::make_tuple(points, status, rms, worst, angle, front, views, covariance,
                              iterations);
      },
      nb::arg("lenses"), nb::arg("rotations"), nb::arg("translations"), nb::arg("focal"),
      nb::arg("point_idx"), nb::arg("image_idx"), nb::arg("pixels"), nb::arg("rays").none(),
      nb::arg("usable").none(), nb::arg("num_points"), nb::arg("method"), nb::arg("refine"),
      nb::arg("max_iterations"), nb::arg("min_angle_deg"), nb::arg("max_error_px"),
      nb::arg("sigma_px"),
      "triangulate_points of one problem (triangulation/triangulate_problem.h): lenses, one\n"
      "lens_spec tuple per camera; rotations (C, 3, 3), translations (C, 3) cam_from_world;\n"
      "focal (C, 2); point_idx, image_idx (M,); pixels (M, 2); rays (M, 3) and usable (M,)\n"
      "the unprojections, or None where every camera is a pinhole without distortion.\n"
      "max_error_px, sigma_px <= 0: none. Returns (points (P, 3), status, rms, worst,\n"
      "angle_deg, in_front, num_views (P,), covariance (P, 3, 3) or None, iterations).");

  m.def(
      "triangulate_two_view_rays",
      [](CF64 y1, CF64 y2, CF64 rotation, CF64 translation, int method) {
        auto points = new_array<double>({y1.shape(0), 3});
        auto valid = new_array<bool>({y1.shape(0)});
        {
          nb::gil_scoped_release release;
          triangulate_two_view_rays(y1.data(), y2.data(), rows(y1), rotation.data(),
                                    translation.data(), method, points.data(), valid.data());
        }
        return nb::make_tuple(points, valid);
      },
      nb::arg("y1"), nb::arg("y2"), nb::arg("rotation"), nb::arg("translation"),
      nb::arg("method"),
      "(points (N, 3), valid (N,)) of ray pairs y1, y2 (N, 3) under cam2_from_cam1's rotation\n"
      "(3, 3) and translation (3,) (triangulation/two_view_rays.h); 0 where not valid.");
}

}  // namespace camgeo

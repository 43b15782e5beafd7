// Bindings of the pose room (camgeo._core.pose).
#include <cmath>
#include <string_view>

#include <nanobind/stl/string_view.h>

#include "common/ndarray.h"
#include "camera/lens.h"
#include "common/small_arrays.h"
#include "pose/find_pose.h"
#include "pose/p3p.h"
#include "pose/pnp_solvers.h"
#include "pose/refine_pose.h"
#include "pose/sqpnp.h"

namespace camgeo {

namespace {

using Vector = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu, nb::ndim<1>>;

Lens make_lens(int kind, Vector params, Vector extras) {
  return Lens(static_cast<Lens::Kind>(kind), params.data(), static_cast<int>(params.shape(0)),
              extras.data(), static_cast<int>(extras.shape(0)));
}

nb::ndarray<nb::numpy, double> new_array(std::initializer_list<std::size_t> shape,
                                         const double* values) {
  std::size_t size = 1;
  for (std::size_t d : shape) size *= d;
  auto* data = new double[size];
  std::copy(values, values + size, data);
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::ndarray<nb::numpy, double>(data, shape, owner);
}

// One non-minimal solver ("epnp", "ippe", "ippe_square", "dlt") on unit or any nonzero rays
// (n, 3) and points (n, 3); ippe_square ignores the points and takes the side instead.
nb::object solve_pnp(std::string_view method, CF64 rays, CF64 points, double square_length) {
  const auto n = static_cast<std::int64_t>(rays.shape(0));
  PnPSolution solution;
  {
    nb::gil_scoped_release release;
    if (method == "epnp") {
      solution = epnp(rays.data(), points.data(), n);
    } else if (method == "ippe") {
      solution = ippe(rays.data(), points.data(), n);
    } else if (method == "ippe_square") {
      solution = ippe_square(rays.data(), square_length);
    } else {
      solution = dlt(rays.data(), points.data(), n);
    }
  }
  const Py_ssize_t k = solution.num_candidates;
  double *rotations = nullptr, *translations = nullptr, *errors = nullptr;
  nb::object r = nb::steal(new_f64({k, 3, 3}, &rotations));
  nb::object t = nb::steal(new_f64({k, 3}, &translations));
  nb::object e = nb::steal(new_f64({k}, &errors));
  if (!r.is_valid() || !t.is_valid() || !e.is_valid()) throw nb::python_error();
  for (Py_ssize_t c = 0; c < k; ++c) {
    const PnPCandidate& candidate = solution.candidates[c];
    for (int i = 0; i < 9; ++i) rotations[9 * c + i] = candidate.rotation[i];
    for (int i = 0; i < 3; ++i) translations[3 * c + i] = candidate.translation[i];
    errors[c] = candidate.rms_error_rad;
  }
  return nb::make_tuple(static_cast<int>(solution.status), solution.count, r, t, e);
}

}  // namespace

void bind_pose(nb::module_& m) {
  using Problems = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu,
                               nb::shape<-1, 3, 3>>;
  using Models = Array<double, nb::shape<-1, 4, 3, 4>>;
  using Valid = Array<bool, nb::shape<-1, 4>>;
  m.def(
      "p3p_batch",
      [](Problems rays, Problems points, Models models, Valid valid) {
        const auto num = static_cast<std::int64_t>(rays.shape(0));
        nb::gil_scoped_release release;
        p3p_batch(rays.data(), points.data(), num, models.data(), valid.data());
      },
      nb::arg("rays"), nb::arg("points"), nb::arg("models"), nb::arg("valid"),
      "Lambda Twist P3P on S problems: unit rays (S, 3, 3) and world points (S, 3, 3), one\n"
      "correspondence per row, fill models (S, 4, 3, 4), each [R | t] of cam_from_world, and\n"
      "valid (S, 4), which slots hold a solution (the others [I | 0]). Same S everywhere.");
  m.def(
      "refine_camera_pose",
      [](int kind, Vector params, Vector extras, CF64 points, CF64 pixels, Bool used,
         CF64 rotation, CF64 translation, int loss, double loss_scale, int max_iterations,
         double noise, F64 residuals) {
        const Lens lens = make_lens(kind, params, extras);
        RefineOptions options;
        options.loss = static_cast<LossKind>(loss);
        options.loss_scale = loss_scale;
        options.max_iterations = max_iterations;
        options.noise = noise;
        RefineOutcome out;
        bool all_in_front = true;
        std::int64_t m;
        {
          nb::gil_scoped_release release;
          m = refine_on_mask(lens, points.data(), pixels.data(),
                             static_cast<std::int64_t>(points.shape(0)), used.data(),
                             rotation.data(), translation.data(), options, &out,
                             residuals.data(), &all_in_front);
        }
        if (m < 3) return nb::make_tuple(m);
        double squares = 0.0;  // the RMS of the residual norms over the used points
        for (std::int64_t i = 0; i < 2 * static_cast<std::int64_t>(points.shape(0)); ++i) {
          squares += residuals.data()[i] * residuals.data()[i];
        }
        const double rms = std::sqrt(squares / static_cast<double>(m));
        return nb::make_tuple(m, new_array({3, 3}, out.rotation), new_array({3}, out.translation),
                              static_cast<int>(out.termination), out.num_iterations,
                              out.failed_at, out.jacobian_failed, out.solver_failed,
                              new_array({6, 6}, out.covariance), all_in_front, rms);
      },
      "refine_camera_pose on N points of one camera (kind, params, extras: camgeo.camera._lens):\n"
      "points (N, 3), pixels (N, 2), used (N,) bool (updated: the points behind the camera at\n"
      "the start are dropped), the start (3, 3) and (3,), the loss (its index in\n"
      "camgeo.optim.LOSSES), its scale, the most iterations and the pixel noise (<= 0:\n"
      "estimated); fills residuals (N, 2). Returns (m,) when fewer than 3 points are used, else\n"
      "(m, rotation, translation, termination, iterations, failed_at, jacobian_failed,\n"
      "solver_failed, covariance (6, 6), all_in_front, rms_error).");
  m.def("solve_pnp", &solve_pnp, nb::arg("method"), nb::arg("rays"), nb::arg("points"),
        nb::arg("square_length"),
        "A non-minimal PnP solver, method 'epnp', 'ippe', 'ippe_square' or 'dlt', on rays (n, 3)\n"
        "and world points (n, 3) (ippe_square: 4 rays, the points unused, the square's side):\n"
        "(status, count, rotations (k, 3, 3), translations (k, 3), rms errors (k,)) of the k\n"
        "candidates, best first, cam_from_world; status 0 when a pose was found, else the\n"
        "camgeo::PnPStatus of the failure and count the number its reason needs.");
  m.def(
      "find_camera_pose",
      [](int kind, Vector params, Vector extras, CF64 points, CF64 pixels, CF64 rays,
         CBool valid, int method, double threshold, double confidence,
         std::int64_t max_iterations, bool refine, int loss, double square_length,
         std::uint64_t seed, Bool ransac_mask, Bool inlier_mask) {
        const Lens lens = make_lens(kind, params, extras);
        const auto n = static_cast<std::int64_t>(points.shape(0));
        FindPoseOptions options;
        options.method = static_cast<PoseMethod>(method);
        options.threshold = threshold;
        options.confidence = confidence;
        options.max_iterations = max_iterations;
        options.refine = refine;
        options.loss = static_cast<LossKind>(loss);
        options.square_length = square_length;
        options.seed = seed;
        FindPoseReport r;
        {
          nb::gil_scoped_release release;
          r = find_pose(lens, points.data(), pixels.data(), rays.data(), valid.data(), n,
                        options);
          for (std::int64_t i = 0; i < n; ++i) {
            inlier_mask.data()[i] = r.inlier_mask[i];
            ransac_mask.data()[i] = r.ran_ransac && r.ransac.mask[i];
          }
        }
        const auto& q = r.ransac;
        nb::object ransac = nb::none();
        if (r.ran_ransac) {
          ransac = nb::make_tuple(q.found, new_array({3, 3}, q.model.rotation),
                                  new_array({3}, q.model.translation), q.num_inliers, q.score,
                                  q.raw_inliers, q.drawn, q.num_models, q.num_degenerate,
                                  q.num_rejected, q.num_lo, q.exhaustive, q.needed);
        }
        const auto k = static_cast<std::size_t>(r.num_poses);
        std::vector<double> rotations(9 * k), translations(3 * k), covariances(36 * k);
        for (std::size_t j = 0; j < k; ++j) {
          std::copy(r.poses[j].rotation, r.poses[j].rotation + 9, rotations.data() + 9 * j);
          std::copy(r.poses[j].translation, r.poses[j].translation + 3,
                    translations.data() + 3 * j);
          std::copy(r.covariances[j], r.covariances[j] + 36, covariances.data() + 36 * j);
        }
        return nb::make_tuple(
            static_cast<int>(r.failure), r.count, r.solver_status,
            static_cast<int>(r.used), r.planar, ransac, new_array({k, 3, 3}, rotations.data()),
            new_array({k, 3}, translations.data()), new_array({k}, r.errors),
            new_array({k, 6, 6}, covariances.data()), r.rms_error, r.log10_nfa);
      },
      "find_camera_pose on N correspondences of one camera (pose/find_pose.h): the lens\n"
      "(kind, params, extras), points (N, 3), pixels (N, 2), unit rays (N, 3) and valid (N,),\n"
      "the method code, threshold, confidence, most iterations, refine, the loss code, the\n"
      "square's side and a seed; fills ransac_mask and inlier_mask (N,). Returns (failure,\n"
      "count, solver_status, used, planar, ransac report or None, rotations (K, 3, 3),\n"
      "translations (K, 3), errors (K,), covariances (K, 6, 6), rms_error, log10_nfa).");

  // SQPnP on one problem (cpp/pose/sqpnp.h).
  using Rows = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu,
                           nb::shape<-1, 3>>;
  m.def(
      "sqpnp",
      [](Rows rays, Rows points, Array<double, nb::shape<3, 3>> rotation,
         Array<double, nb::shape<3>> translation) {
        const auto num = static_cast<std::int64_t>(rays.shape(0));
        double rms = 0.0;
        int status = 0;
        {
          nb::gil_scoped_release release;
          sqpnp(rays.data(), points.data(), num, rotation.data(), translation.data(), &rms,
                &status);
        }
        return nb::make_tuple(status, rms);
      },
      nb::arg("rays"), nb::arg("points"), nb::arg("rotation"), nb::arg("translation"),
      "SQPnP on one problem: nonzero rays (N, 3) and world points (N, 3), N >= 3, fill\n"
      "rotation (3, 3) and translation (3,) of cam_from_world; returns (status, rms_error_rad):\n"
      "status 0 on success, else the SqpnpStatus code of cpp/pose/sqpnp.h.");
}

}  // namespace camgeo

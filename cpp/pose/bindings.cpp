// Bindings of the pose room (camgeo._core.pose).
#include <string_view>

#include <nanobind/stl/string_view.h>

#include "common/ndarray.h"
#include "camera/lens.h"
#include "common/small_arrays.h"
#include "pose/p3p.h"
#include "pose/pnp_solvers.h"
#include "pose/refine_pose.h"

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
        return nb::make_tuple(m, new_array({3, 3}, out.rotation), new_array({3}, out.translation),
                              static_cast<int>(out.termination), out.num_iterations,
                              out.failed_at, out.jacobian_failed, out.solver_failed,
                              new_array({6, 6}, out.covariance), all_in_front);
      },
      "refine_camera_pose on N points of one camera (kind, params, extras: camgeo.camera._lens):\n"
      "points (N, 3), pixels (N, 2), used (N,) bool (updated: the points behind the camera at\n"
      "the start are dropped), the start (3, 3) and (3,), the loss (its index in\n"
      "camgeo.optim.LOSSES), its scale, the most iterations and the pixel noise (<= 0:\n"
      "estimated); fills residuals (N, 2). Returns (m,) when fewer than 3 points are used, else\n"
      "(m, rotation, translation, termination, iterations, failed_at, jacobian_failed,\n"
      "solver_failed, covariance (6, 6), all_in_front).");
  m.def("solve_pnp", &solve_pnp, nb::arg("method"), nb::arg("rays"), nb::arg("points"),
        nb::arg("square_length"),
        "A non-minimal PnP solver, method 'epnp', 'ippe', 'ippe_square' or 'dlt', on rays (n, 3)\n"
        "and world points (n, 3) (ippe_square: 4 rays, the points unused, the square's side):\n"
        "(status, count, rotations (k, 3, 3), translations (k, 3), rms errors (k,)) of the k\n"
        "candidates, best first, cam_from_world; status 0 when a pose was found, else the\n"
        "camgeo::PnPStatus of the failure and count the number its reason needs.");
}

}  // namespace camgeo

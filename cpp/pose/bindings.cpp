// Bindings of the pose room (camgeo._core.pose).
#include <string_view>

#include <nanobind/stl/string_view.h>

#include "common/ndarray.h"
#include "common/small_arrays.h"
#include "pose/p3p.h"
#include "pose/pnp_solvers.h"

namespace camgeo {

namespace {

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
  m.def("solve_pnp", &solve_pnp, nb::arg("method"), nb::arg("rays"), nb::arg("points"),
        nb::arg("square_length"),
        "A non-minimal PnP solver, method 'epnp', 'ippe', 'ippe_square' or 'dlt', on rays (n, 3)\n"
        "and world points (n, 3) (ippe_square: 4 rays, the points unused, the square's side):\n"
        "(status, count, rotations (k, 3, 3), translations (k, 3), rms errors (k,)) of the k\n"
        "candidates, best first, cam_from_world; status 0 when a pose was found, else the\n"
        "camgeo::PnPStatus of the failure and count the number its reason needs.");
}

}  // namespace camgeo

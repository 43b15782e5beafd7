// Bindings of the camera room (camgeo._core.camera).
#include <algorithm>

#include "camera/kannala_brandt.h"
#include "camera/kannala_brandt_limits.h"
#include "common/ndarray.h"

namespace camgeo {

namespace {

// --- Kannala-Brandt (camera/kannala_brandt.h) -------------------------------------------
void bind_kannala_brandt(nb::module_& m) {
  nb::class_<KannalaBrandt>(
      m, "KannalaBrandt",
      "One Kannala-Brandt model's kernels. KannalaBrandt(params (8,) or (9,) with skew, "
      "theta_max, radius_max, max_steps, tolerance, table_size). The maps write into "
      "C-contiguous float64 / bool arrays the caller allocates and return whether every "
      "input value was finite.")
      .def(
          "__init__",
          [](KannalaBrandt* self, CF64 params, double theta_max, double radius_max,
             int max_steps, double tolerance, int table_size) {
            new (self) KannalaBrandt(params.data(), static_cast<int>(params.shape(0)),
                                     theta_max, radius_max, max_steps, tolerance, table_size);
          },
          nb::arg("params"), nb::arg("theta_max"), nb::arg("radius_max"), nb::arg("max_steps"),
          nb::arg("tolerance"), nb::arg("table_size"))
      .def(
          "project",
          [](const KannalaBrandt& self, CF64 points, F64 pixels, Bool valid) {
            const std::int64_t n = static_cast<std::int64_t>(points.shape(0));
            nb::gil_scoped_release release;
            return self.project(points.data(), n, pixels.data(), valid.data());
          },
          nb::arg("points"), nb::arg("pixels"), nb::arg("valid"),
          "points (N, 3) -> pixels (N, 2), valid (N).")
      .def(
          "project_jacobians",
          [](const KannalaBrandt& self, CF64 points, F64 pixels, Bool valid, F64 d_points,
             F64 d_params) {
            const std::int64_t n = static_cast<std::int64_t>(points.shape(0));
            nb::gil_scoped_release release;
            return self.project_jacobians(points.data(), n, pixels.data(), valid.data(),
                                   d_points.data(), d_params.data());
          },
          nb::arg("points"), nb::arg("pixels"), nb::arg("valid"), nb::arg("d_points"),
          nb::arg("d_params"),
          "points (N, 3) -> pixels (N, 2), valid (N), d_points (N, 2, 3), d_params (N, 2, P).")
      .def(
          "distort",
          [](const KannalaBrandt& self, CF64 normalized, F64 distorted, Bool valid) {
            const std::int64_t n = static_cast<std::int64_t>(normalized.shape(0));
            nb::gil_scoped_release release;
            return self.distort(normalized.data(), n, distorted.data(), valid.data());
          },
          nb::arg("normalized"), nb::arg("distorted"), nb::arg("valid"),
          "normalized (N, 2) -> distorted (N, 2), valid (N).")
      .def(
          "unproject",
          [](KannalaBrandt& self, CF64 pixels, F64 rays, Bool valid) {
            if (!self.has_table()) self.build_table();  // once, under the GIL
            const std::int64_t n = static_cast<std::int64_t>(pixels.shape(0));
            nb::gil_scoped_release release;
            return self.unproject(pixels.data(), n, rays.data(), valid.data());
          },
          nb::arg("pixels"), nb::arg("rays"), nb::arg("valid"),
          "pixels (N, 2) -> unit rays (N, 3), valid (N).")
      .def(
          "undistort",
          [](KannalaBrandt& self, CF64 distorted, F64 normalized, Bool valid) {
            if (!self.has_table()) self.build_table();
            const std::int64_t n = static_cast<std::int64_t>(distorted.shape(0));
            nb::gil_scoped_release release;
            return self.undistort(distorted.data(), n, normalized.data(), valid.data());
          },
          nb::arg("distorted"), nb::arg("normalized"), nb::arg("valid"),
          "distorted (N, 2) -> normalized (N, 2), valid (N).")
      .def(
          "table",
          [](KannalaBrandt& self, F64 out) {
            if (!self.has_table()) self.build_table();
            std::copy(self.table().begin(), self.table().end(), out.data());
          },
          nb::arg("out"),
          "Writes the table of first guesses of the inverse (theta at distorted radii "
          "uniform on [0, radius_max]) into out (table_size,).");
  m.def(
      "kannala_brandt_limits",
      [](CF64 k, F64 theta_max, F64 radius_max) {
        kannala_brandt_limits(k.data(), static_cast<std::int64_t>(k.shape(0)), theta_max.data(),
                              radius_max.data());
      },
      nb::arg("k"), nb::arg("theta_max"), nb::arg("radius_max"),
      "k (M, 4) = k1..k4 -> theta_max (M,), the end of the monotone range of theta_d "
      "(pi when it never turns), and radius_max (M,) = theta_d(theta_max).");
}
// --- end Kannala-Brandt -----------------------------------------------------------------

}  // namespace

void bind_camera(nb::module_& m) { bind_kannala_brandt(m); }

}  // namespace camgeo

// Bindings of the camera room (camgeo._core.camera).
#include <algorithm>
#include <cmath>
#include <vector>

#include "camera/kannala_brandt.h"
#include "camera/kannala_brandt_limits.h"
#include "camera/lens.h"
#include "common/ndarray.h"
#include "common/small_arrays.h"

// Pinhole lens inversion and projection (camgeo.camera.models.pinhole).
#include "camera/pinhole_inverse.h"
#include "camera/pinhole_project.h"
#include "camera/pinhole_rays.h"

namespace camgeo {

namespace {

// Pinhole lens inversion ----------------------------------------------------------------

// The lens of the kernels' parameter arrays
// (pinhole._lens_arguments builds them).
PinholeLens pinhole_lens(const CF64& k, const CF64& tilt, const CBool& flags, const CF64& limits,
                         const CF64& table, const CF64& slope, const CI64& fallback) {
  PinholeLens lens;
  lens.k = k.data();
  lens.tilt = tilt.data();
  lens.has_tilt = flags.data()[0];
  lens.radial_only = flags.data()[1];
  lens.s_max = limits.data()[0];
  lens.q_max = limits.data()[1];
  lens.q_scale = limits.data()[2];
  lens.tol = limits.data()[3];
  lens.table = table.data();
  lens.slope = slope.data();
  lens.table_size = static_cast<std::int64_t>(table.shape(0));
  lens.bracket_steps = fallback.data()[0];
  lens.damped_steps = fallback.data()[1];
  lens.backtracks = fallback.data()[2];
  return lens;
}

void bind_pinhole(nb::module_& m) {
  m.def(
      "pinhole_unproject",
      [](CF64 pixels, CF64 intrinsics, CF64 k, CF64 tilt, CBool flags, CF64 limits, CF64 table,
         CF64 slope, CI64 fallback, F64 rays, Bool valid) {
        const PinholeLens lens = pinhole_lens(k, tilt, flags, limits, table, slope, fallback);
        const std::int64_t n = static_cast<std::int64_t>(pixels.shape(0));
        nb::gil_scoped_release release;
        pinhole_unproject(lens, intrinsics.data(), pixels.data(), n, rays.data(), valid.data());
      },
      nb::arg("pixels"), nb::arg("intrinsics"), nb::arg("k"), nb::arg("tilt"), nb::arg("flags"),
      nb::arg("limits"), nb::arg("table"), nb::arg("slope"), nb::arg("fallback"),
      nb::arg("rays"), nb::arg("valid"),
      "Unit rays (M, 3) and validity (M,) of pixels (M, 2) through a pinhole lens.\n\n"
      "intrinsics (5,) = (fx, fy, cx, cy, skew); k (14,) the coefficients (absent ones 0);\n"
      "tilt (6,) the tilt matrix's (a, b, c, d, e, g); flags (2,) bool = (has_tilt,\n"
      "radial_only); limits (4,) = (s_max, q_max, q_scale, tol); table, slope (T,) the\n"
      "inverse-radial table; fallback (3,) int64 = (bracket steps, damped steps,\n"
      "backtracks). Writes rays and valid.");
  m.def(
      "pinhole_undistort",
      [](CF64 distorted, CF64 k, CF64 tilt, CBool flags, CF64 limits, CF64 table, CF64 slope,
         CI64 fallback, F64 normalized, Bool valid) {
        const PinholeLens lens = pinhole_lens(k, tilt, flags, limits, table, slope, fallback);
        const std::int64_t n = static_cast<std::int64_t>(distorted.shape(0));
        nb::gil_scoped_release release;
        pinhole_undistort(lens, distorted.data(), n, normalized.data(), valid.data());
      },
      nb::arg("distorted"), nb::arg("k"), nb::arg("tilt"), nb::arg("flags"), nb::arg("limits"),
      nb::arg("table"), nb::arg("slope"), nb::arg("fallback"), nb::arg("normalized"),
      nb::arg("valid"),
      "Normalized points (M, 2) and validity (M,) of distorted normalized points (M, 2);\n"
      "the lens arguments as in pinhole_unproject. Writes normalized and valid.");
}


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

// Camera.project of one pinhole camera: arguments as Python objects, None unless they are
// float64 ndarrays of one camera's shapes (and finite, with check_finite), so that the
// caller's generic path raises its errors.
nb::object pinhole_project_single(nb::handle points, nb::handle rotation, nb::handle translation,
                                  nb::handle params, int num_distortion, bool has_skew,
                                  double s_max, nb::handle check) {
  const int truth = PyObject_IsTrue(check.ptr());
  if (truth < 0) throw nb::python_error();
  const Py_ssize_t size = (has_skew ? 5 : 4) + num_distortion;
  F64View p(points.ptr(), {-1, 3}), r(rotation.ptr(), {3, 3}), t(translation.ptr(), {3}),
      k(params.ptr(), {size});
  if (!p.ok() || !r.ok() || !t.ok() || !k.ok() || p.size(0) < 1 || p.size(0) > kFewPoints)
    return nb::none();
  if (truth && !(p.finite() && r.finite() && t.finite() && k.finite())) return nb::none();
  double R[9], T[3], values[19];
  for (int i = 0; i < 3; ++i) {
    T[i] = t(i);
    for (int j = 0; j < 3; ++j) R[3 * i + j] = r(i, j);
  }
  for (Py_ssize_t i = 0; i < size; ++i) values[i] = k(i);
  const PinholeProjection lens =
      pinhole_projection(values, num_distortion, has_skew, s_max, nullptr);
  const Py_ssize_t n = p.size(0);
  double* uv = nullptr;
  bool* valid = nullptr;
  PyObject* pixels = new_f64({n, 2}, &uv);
  if (pixels == nullptr) throw nb::python_error();
  nb::object pixels_obj = nb::steal(pixels);
  PyObject* mask = new_bool({n}, &valid);
  if (mask == nullptr) throw nb::python_error();
  nb::object mask_obj = nb::steal(mask);
  for (Py_ssize_t m = 0; m < n; ++m) {
    const double X = p(m, 0), Y = p(m, 1), Z = p(m, 2);
    double cam[3];
    for (int i = 0; i < 3; ++i)
      cam[i] = 0.0 + R[3 * i] * X + R[3 * i + 1] * Y + R[3 * i + 2] * Z + T[i];
    valid[m] = pinhole_project_point(lens, cam[0], cam[1], cam[2], &uv[2 * m], &uv[2 * m + 1]);
  }
  return nb::make_tuple(pixels_obj, mask_obj);
}

// Camera.backproject and PinholeModel.unproject of up to kFewPoints pixels through one
// float64 pinhole model: the lens arguments copied once (pinhole._lens_arguments), then
// one call per use. With distortion the rays are pinhole_unproject's, the kernel of the
// generic path; without, the generic path's formulas in its order of operations. The
// calls return None for any other arguments (or non-finite ones, with check_finite), so
// that the caller's generic path raises its errors.
class PinholeInverseFew {
 public:
  // intrinsics (5,) = (fx, fy, cx, cy, skew); lens None (no distortion) or the tuple
  // (k, tilt, flags, limits, table, slope, fallback) of pinhole_unproject's arguments.
  PinholeInverseFew(CF64 intrinsics, bool has_skew, nb::handle lens)
      : intrinsics_(intrinsics.data(), intrinsics.data() + 5), has_skew_(has_skew) {
    if (lens.is_none()) return;
    distorted_ = true;
    const auto copy = [](nb::handle item) {
      const CF64 array = nb::cast<CF64>(item);
      return std::vector<double>(array.data(), array.data() + array.size());
    };
    k_ = copy(lens[0]);
    tilt_ = copy(lens[1]);
    const CBool flags = nb::cast<CBool>(lens[2]);
    const CI64 fallback = nb::cast<CI64>(lens[6]);
    const std::vector<double> limits = copy(lens[3]);
    table_ = copy(lens[4]);
    slope_ = copy(lens[5]);
    lens_.k = k_.data();
    lens_.tilt = tilt_.data();
    lens_.has_tilt = flags.data()[0];
    lens_.radial_only = flags.data()[1];
    lens_.s_max = limits[0];
    lens_.q_max = limits[1];
    lens_.q_scale = limits[2];
    lens_.tol = limits[3];
    lens_.table = table_.data();
    lens_.slope = slope_.data();
    lens_.table_size = static_cast<std::int64_t>(table_.size());
    lens_.bracket_steps = fallback.data()[0];
    lens_.damped_steps = fallback.data()[1];
    lens_.backtracks = fallback.data()[2];
  }

  // (rays (N, 3), valid (N,)) of pixels (N, 2), 1 <= N <= kFewPoints, or None.
  nb::object unproject(nb::handle pixels, nb::handle check) const {
    const int truth = PyObject_IsTrue(check.ptr());
    if (truth < 0) throw nb::python_error();
    F64View p(pixels.ptr(), {-1, 2});
    if (!p.ok() || p.size(0) < 1 || p.size(0) > kFewPoints || (truth && !p.finite()))
      return nb::none();
    const Py_ssize_t n = p.size(0);
    double* rays = nullptr;
    bool* valid = nullptr;
    nb::object rays_obj = steal_checked(new_f64({n, 3}, &rays));
    nb::object valid_obj = steal_checked(new_bool({n}, &valid));
    rays_of(p, rays, valid);
    return nb::make_tuple(rays_obj, valid_obj);
  }

  // (origins (N, 3), directions (N, 3), valid (N,)) in the world of pixels (N, 2),
  // 1 <= N <= kFewPoints, through cam_from_world's rotation (3, 3) and translation (3,).
  nb::object backproject(nb::handle pixels, nb::handle rotation, nb::handle translation,
                         nb::handle check) const {
    const int truth = PyObject_IsTrue(check.ptr());
    if (truth < 0) throw nb::python_error();
    F64View p(pixels.ptr(), {-1, 2}), r(rotation.ptr(), {3, 3}), t(translation.ptr(), {3});
    if (!p.ok() || !r.ok() || !t.ok() || p.size(0) < 1 || p.size(0) > kFewPoints)
      return nb::none();
    if (truth && !(p.finite() && r.finite() && t.finite())) return nb::none();
    const Py_ssize_t n = p.size(0);
    double rays[3 * kFewPoints];
    double *origins = nullptr, *directions = nullptr;
    bool* valid = nullptr;
    nb::object origins_obj = steal_checked(new_f64({n, 3}, &origins));
    nb::object directions_obj = steal_checked(new_f64({n, 3}, &directions));
    nb::object valid_obj = steal_checked(new_bool({n}, &valid));
    rays_of(p, rays, valid);
    double R[9], center[3];
    for (int i = 0; i < 9; ++i) R[i] = r(i / 3, i % 3);
    // world_from_cam: directions R^T ray, the centre -R^T t.
    for (int j = 0; j < 3; ++j)
      center[j] = 0.0 + -(t(0) * R[j] + t(1) * R[3 + j] + t(2) * R[6 + j]);
    for (Py_ssize_t m = 0; m < n; ++m) {
      const double* ray = rays + 3 * m;
      for (int j = 0; j < 3; ++j) {
        directions[3 * m + j] = R[j] * ray[0] + R[3 + j] * ray[1] + R[6 + j] * ray[2];
        origins[3 * m + j] = center[j];
      }
    }
    return nb::make_tuple(origins_obj, directions_obj, valid_obj);
  }

 private:
  static nb::object steal_checked(PyObject* array) {
    if (array == nullptr) throw nb::python_error();
    return nb::steal(array);
  }

  void rays_of(const F64View& p, double* rays, bool* valid) const {
    const Py_ssize_t n = p.size(0);
    double uv[2 * kFewPoints];
    for (Py_ssize_t m = 0; m < n; ++m) {
      uv[2 * m] = p(m, 0);
      uv[2 * m + 1] = p(m, 1);
    }
    if (distorted_) {
      pinhole_unproject(lens_, intrinsics_.data(), uv, static_cast<std::int64_t>(n), rays, valid);
      return;
    }
    lens_free_rays(intrinsics_.data(), has_skew_, uv, static_cast<std::int64_t>(n), rays);
    for (Py_ssize_t m = 0; m < n; ++m) valid[m] = true;
  }

  std::vector<double> intrinsics_, k_, tilt_, table_, slope_;
  bool has_skew_;
  bool distorted_ = false;
  PinholeLens lens_{};
};

// camgeo::Lens over points (N, 3), for tests: (pixels (N, 2), valid (N,), d_points (N, 2, 3)).
nb::object lens_project(int kind, CF64 params, CF64 extras, CF64 points) {
  const Lens lens(static_cast<Lens::Kind>(kind), params.data(), static_cast<int>(params.size()),
                  extras.data(), static_cast<int>(extras.size()));
  const Py_ssize_t n = static_cast<Py_ssize_t>(points.shape(0));
  double *pixels = nullptr, *d_points = nullptr;
  bool* valid = nullptr;
  const auto steal = [](PyObject* array) {
    if (array == nullptr) throw nb::python_error();
    return nb::steal(array);
  };
  nb::object pixels_obj = steal(new_f64({n, 2}, &pixels));
  nb::object valid_obj = steal(new_bool({n}, &valid));
  nb::object d_points_obj = steal(new_f64({n, 2, 3}, &d_points));
  const double* p = points.data();
  for (Py_ssize_t i = 0; i < n; ++i) {
    valid[i] = lens.project(p + 3 * i, pixels + 2 * i, d_points + 6 * i);
  }
  return nb::make_tuple(pixels_obj, valid_obj, d_points_obj);
}

void bind_camera(nb::module_& m) {
  m.def("lens_project", &lens_project, nb::arg("kind"), nb::arg("params"), nb::arg("extras"),
        nb::arg("points"),
        "(pixels (N, 2), valid (N,), d_points (N, 2, 3)) of camera-frame points (N, 3) "
        "through camgeo::Lens (cpp/camera/lens.h): kind 0 pinhole, 1 Kannala-Brandt; params, "
        "extras as camgeo.camera._lens.lens_spec packs them.");
  m.def("pinhole_project_single", &pinhole_project_single, nb::arg("points_world").none(),
        nb::arg("rotation").none(), nb::arg("translation").none(), nb::arg("params").none(),
        nb::arg("num_distortion"), nb::arg("has_skew"), nb::arg("s_max"),
        nb::arg("check_finite").none(),
        "(pixels (N, 2), valid (N,)) of float64 world points (N, 3), 1 <= N <= 16, through one "
        "pinhole camera: cam_from_world's rotation (3, 3) and translation (3,), params (P,); "
        "s_max the valid disc (unused without distortion). None for any other arguments "
        "(or non-finite ones, with check_finite).");
  nb::class_<PinholeInverseFew>(
      m, "PinholeInverseFew",
      "Camera.backproject and PinholeModel.unproject of 1 to 16 float64 pixels (N, 2) "
      "through one pinhole model. PinholeInverseFew(intrinsics (5,), has_skew, lens): lens "
      "None without distortion, else the tuple (k, tilt, flags, limits, table, slope, "
      "fallback) of pinhole_unproject's arguments. The methods return None for any other "
      "arguments (or non-finite ones, with check_finite).")
      .def(nb::init<CF64, bool, nb::handle>(), nb::arg("intrinsics"), nb::arg("has_skew"),
           nb::arg("lens").none())
      .def("unproject", &PinholeInverseFew::unproject, nb::arg("pixels").none(),
           nb::arg("check_finite").none(), "(rays_cam (N, 3), valid (N,)), or None.")
      .def("backproject", &PinholeInverseFew::backproject, nb::arg("pixels").none(),
           nb::arg("rotation").none(), nb::arg("translation").none(),
           nb::arg("check_finite").none(),
           "(origins_world (N, 3), directions_world (N, 3), valid (N,)) through "
           "cam_from_world's rotation (3, 3) and translation (3,), or None.");
  bind_pinhole(m);
  bind_kannala_brandt(m);
}

}  // namespace camgeo

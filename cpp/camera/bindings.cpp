// Bindings of the camera room (camgeo._core.camera).
#include "common/ndarray.h"

// Pinhole lens inversion (camgeo.camera.models.pinhole).
#include "camera/pinhole_inverse.h"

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

}  // namespace

// End of the pinhole lens inversion -----------------------------------------------------

void bind_camera(nb::module_& m) { bind_pinhole(m); }

}  // namespace camgeo

// Bindings of the imaging room (camgeo._core.imaging).
#include "common/ndarray.h"
#include "imaging/undistortion_maps.h"

namespace camgeo {

namespace {

using F32 = Array<float>;

MapGrid map_grid(const CF64& a_u, const CF64& y_v, double skew_c, const CF64& rotation,
                 bool has_rotation, const CF64& intrinsics, const CF64& source_size) {
  MapGrid grid;
  grid.a_u = a_u.data();
  grid.y_v = y_v.data();
  grid.width = static_cast<std::int64_t>(a_u.shape(0));
  grid.height = static_cast<std::int64_t>(y_v.shape(0));
  grid.skew_c = skew_c;
  grid.rotation = has_rotation ? rotation.data() : nullptr;
  grid.intrinsics = intrinsics.data();
  grid.source_width = source_size.data()[0];
  grid.source_height = source_size.data()[1];
  return grid;
}

MapOut map_out(F32& out_x, F32& out_y, Bool& out_valid, Bool& out_in_image) {
  return MapOut{out_x.data(), out_y.data(), out_valid.data(), out_in_image.data()};
}

}  // namespace

void bind_imaging(nb::module_& m) {
  m.def(
      "pinhole_map",
      [](CF64 a_u, CF64 y_v, double skew_c, CF64 rotation, bool has_rotation, CF64 intrinsics,
         CF64 k, CF64 tilt, CBool flags, double s_max, CF64 source_size, F32 out_x, F32 out_y,
         Bool out_valid, Bool out_in_image) {
        const MapGrid grid =
            map_grid(a_u, y_v, skew_c, rotation, has_rotation, intrinsics, source_size);
        const MapOut out = map_out(out_x, out_y, out_valid, out_in_image);
        const bool* f = flags.data();
        nb::gil_scoped_release release;
        pinhole_map(grid, k.data(), tilt.data(), f[0], f[1], f[2], s_max, out);
      },
      nb::arg("a_u"), nb::arg("y_v"), nb::arg("skew_c"), nb::arg("rotation"),
      nb::arg("has_rotation"), nb::arg("intrinsics"), nb::arg("k"), nb::arg("tilt"),
      nb::arg("flags"), nb::arg("s_max"), nb::arg("source_size"), nb::arg("out_x"),
      nb::arg("out_y"), nb::arg("out_valid"), nb::arg("out_in_image"),
      "The map from an undistorted pinhole into OpenCV's pinhole model.\n\n"
      "a_u (W,), y_v (H,): the new camera's x = a_u[u] + skew_c * y, y = y_v[v];\n"
      "rotation (3, 3) src_cam_from_new_cam (used if has_rotation); intrinsics (5,) =\n"
      "(fx, fy, cx, cy, skew) and k (14,) the source's (absent coefficients 0); tilt (6,)\n"
      "the tilt matrix's (a, b, c, d, e, g); flags (3,) bool = (has_denominator, has_prism,\n"
      "has_tilt); s_max the valid disc; source_size (2,) = (width, height). Writes out_x,\n"
      "out_y (H, W) float32 and out_valid, out_in_image (H, W) bool.");
  m.def(
      "fisheye_map",
      [](CF64 a_u, CF64 y_v, double skew_c, CF64 rotation, bool has_rotation, CF64 intrinsics,
         CF64 k, double theta_max, CF64 source_size, F32 out_x, F32 out_y, Bool out_valid,
         Bool out_in_image) {
        const MapGrid grid =
            map_grid(a_u, y_v, skew_c, rotation, has_rotation, intrinsics, source_size);
        const MapOut out = map_out(out_x, out_y, out_valid, out_in_image);
        nb::gil_scoped_release release;
        fisheye_map(grid, k.data(), theta_max, out);
      },
      nb::arg("a_u"), nb::arg("y_v"), nb::arg("skew_c"), nb::arg("rotation"),
      nb::arg("has_rotation"), nb::arg("intrinsics"), nb::arg("k"), nb::arg("theta_max"),
      nb::arg("source_size"), nb::arg("out_x"), nb::arg("out_y"), nb::arg("out_valid"),
      nb::arg("out_in_image"),
      "The map from an undistorted pinhole into the Kannala-Brandt (OpenCV fisheye) model.\n\n"
      "As pinhole_map; k (4,) = (k1, k2, k3, k4), theta_max the source's angle from the\n"
      "axis where its field of view ends.");
}

}  // namespace camgeo

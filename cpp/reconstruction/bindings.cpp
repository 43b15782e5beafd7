// Bindings of the reconstruction room (camgeo._core.reconstruction): the bundle-adjustment
// reprojection kernels. camgeo/reconstruction/bundle.py checks the arguments.
#include "common/ndarray.h"
#include "reconstruction/pinhole_reprojection.h"

namespace camgeo {

namespace {

PinholeObservations observations(const CF64& points, const CF64& rotations,
                                 const CF64& translations, const CF64& params,
                                 const CI64& point_idx, const CI64& image_idx,
                                 const CF64& pixels) {
  return {points.data(),    rotations.data(), translations.data(),
          params.data(),    point_idx.data(), image_idx.data(),
          pixels.data(),    static_cast<std::int64_t>(point_idx.shape(0))};
}

}  // namespace

void bind_reconstruction(nb::module_& m) {
  m.attr("TIED_F") = kTiedF;
  m.def(
      "pinhole_residuals",
      [](CF64 points, CF64 rotations, CF64 translations, CF64 params, CI64 point_idx,
         CI64 image_idx, CF64 pixels, F64 out) {
        const auto obs = observations(points, rotations, translations, params, point_idx,
                                      image_idx, pixels);
        nb::gil_scoped_release release;
        pinhole_residuals(obs, out.data(), nullptr);
      },
      nb::arg("points"), nb::arg("rotations"), nb::arg("translations"), nb::arg("params"),
      nb::arg("point_idx"), nb::arg("image_idx"), nb::arg("pixels"), nb::arg("out").noconvert(),
      "Residuals out (M, 2) of points (P, 3) in cameras rotations (N, 3, 3), translations "
      "(N, 3), params (N, 16), for observations point_idx, image_idx (M,), pixels (M, 2).");
  m.def(
      "pinhole_residuals_and_depths",
      [](CF64 points, CF64 rotations, CF64 translations, CF64 params, CI64 point_idx,
         CI64 image_idx, CF64 pixels, F64 out, F64 depths) {
        const auto obs = observations(points, rotations, translations, params, point_idx,
                                      image_idx, pixels);
        nb::gil_scoped_release release;
        pinhole_residuals(obs, out.data(), depths.data());
      },
      nb::arg("points"), nb::arg("rotations"), nb::arg("translations"), nb::arg("params"),
      nb::arg("point_idx"), nb::arg("image_idx"), nb::arg("pixels"), nb::arg("out").noconvert(),
      nb::arg("depths").noconvert(),
      "As pinhole_residuals, and depths (M,): z of each observation's point in its camera.");
  m.def(
      "pinhole_reprojection",
      [](CF64 points, CF64 rotations, CF64 translations, CF64 params, CI64 point_idx,
         CI64 image_idx, CF64 pixels, CI64 refined, F64 residuals, F64 d_pose, F64 d_point,
         F64 d_intrinsics) {
        const auto obs = observations(points, rotations, translations, params, point_idx,
                                      image_idx, pixels);
        const std::int64_t num_refined = static_cast<std::int64_t>(refined.shape(0));
        nb::gil_scoped_release release;
        pinhole_reprojection(obs, refined.data(), num_refined, residuals.data(), d_pose.data(),
                             d_point.data(), d_intrinsics.data());
      },
      nb::arg("points"), nb::arg("rotations"), nb::arg("translations"), nb::arg("params"),
      nb::arg("point_idx"), nb::arg("image_idx"), nb::arg("pixels"), nb::arg("refined"),
      nb::arg("residuals").noconvert(), nb::arg("d_pose").noconvert(),
      nb::arg("d_point").noconvert(), nb::arg("d_intrinsics").noconvert(),
      "Residuals (M, 2) and Jacobians d_pose (M, 2, 6) (left step (v, omega)), d_point "
      "(M, 2, 3), d_intrinsics (M, 2, K) for refined (K,) parameter columns (TIED_F: f).");
}

}  // namespace camgeo

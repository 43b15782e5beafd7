// camgeo._core: one submodule per Python room, each bound in cpp/<room>/bindings.cpp.
#include <nanobind/nanobind.h>

#include "common/parallel.h"

namespace nb = nanobind;

namespace camgeo {
void bind_camera(nb::module_& m);
void bind_imaging(nb::module_& m);
void bind_robust(nb::module_& m);
void bind_pose(nb::module_& m);
void bind_epipolar(nb::module_& m);
void bind_triangulation(nb::module_& m);
void bind_optim(nb::module_& m);
void bind_reconstruction(nb::module_& m);
void bind_render(nb::module_& m);
}  // namespace camgeo

NB_MODULE(_core, m) {
  m.doc() = "camgeo's compiled kernels (C++17, Eigen); use them through camgeo._compiled.";
  m.def("num_threads", &camgeo::num_threads, "The number of threads of the splitting kernels.");
  m.def("set_num_threads", &camgeo::set_num_threads, nb::arg("n"),
        "Set the number of threads of the splitting kernels (>= 1).");
  auto camera = m.def_submodule("camera", "Camera-model kernels.");
  camgeo::bind_camera(camera);
  auto imaging = m.def_submodule("imaging", "Undistortion and resampling kernels.");
  camgeo::bind_imaging(imaging);
  auto robust = m.def_submodule("robust", "RANSAC sampling kernels.");
  camgeo::bind_robust(robust);
  auto pose = m.def_submodule("pose", "Absolute-pose solver kernels.");
  camgeo::bind_pose(pose);
  auto epipolar = m.def_submodule("epipolar", "Two-view solver and scoring kernels.");
  camgeo::bind_epipolar(epipolar);
  auto triangulation = m.def_submodule("triangulation", "Triangulation kernels.");
  camgeo::bind_triangulation(triangulation);
  auto optim = m.def_submodule("optim", "Least-squares assembly and Schur-complement kernels.");
  camgeo::bind_optim(optim);
  auto reconstruction = m.def_submodule("reconstruction", "Bundle-adjustment kernels.");
  camgeo::bind_reconstruction(reconstruction);
  auto render = m.def_submodule("render", "Ray-casting kernels of the mesh renderer.");
  camgeo::bind_render(render);
}

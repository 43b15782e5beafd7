// camgeo._core: one submodule per Python room, each bound in cpp/<room>/bindings.cpp.
#include <nanobind/nanobind.h>

#include "common/parallel.h"

namespace nb = nanobind;

namespace camgeo {
void bind_camera(nb::module_& m);
void bind_lie(nb::module_& m);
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
  struct Room {
    const char* name;
    const char* doc;
    void (*bind)(nb::module_&);
  };
  const Room rooms[] = {
      {"camera", "Camera-model kernels.", camgeo::bind_camera},
      {"lie", "Single-item kernels of rotations and poses.", camgeo::bind_lie},
      {"imaging", "Undistortion and resampling kernels.", camgeo::bind_imaging},
      {"robust", "RANSAC sampling kernels.", camgeo::bind_robust},
      {"pose", "Absolute-pose solver kernels.", camgeo::bind_pose},
      {"epipolar", "Two-view solver and scoring kernels.", camgeo::bind_epipolar},
      {"triangulation", "Triangulation kernels.", camgeo::bind_triangulation},
      {"optim", "Least-squares assembly and Schur-complement kernels.", camgeo::bind_optim},
      {"reconstruction", "Bundle-adjustment kernels.", camgeo::bind_reconstruction},
      {"render", "Ray-casting kernels of the mesh renderer.", camgeo::bind_render},
  };
  for (const Room& room : rooms) {
    nb::module_ sub = m.def_submodule(room.name, room.doc);
    room.bind(sub);
  }
}

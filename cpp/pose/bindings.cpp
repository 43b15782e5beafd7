// Bindings of the pose room (camgeo._core.pose).
#include "common/ndarray.h"
#include "pose/p3p.h"
#include "pose/sqpnp.h"

namespace camgeo {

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

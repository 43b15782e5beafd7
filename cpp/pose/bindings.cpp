// Bindings of the pose room (camgeo._core.pose).
#include "common/ndarray.h"

namespace camgeo {

void bind_pose(nb::module_& m) { (void)m; }

}  // namespace camgeo

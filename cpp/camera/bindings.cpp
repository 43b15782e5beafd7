// Bindings of the camera room (camgeo._core.camera).
#include "common/ndarray.h"

namespace camgeo {

void bind_camera(nb::module_& m) { (void)m; }

}  // namespace camgeo

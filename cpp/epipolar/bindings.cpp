// Bindings of the epipolar room (camgeo._core.epipolar).
#include "common/ndarray.h"

namespace camgeo {

void bind_epipolar(nb::module_& m) { (void)m; }

}  // namespace camgeo

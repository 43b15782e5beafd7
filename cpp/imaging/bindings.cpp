// Bindings of the imaging room (camgeo._core.imaging).
#include "common/ndarray.h"

namespace camgeo {

void bind_imaging(nb::module_& m) { (void)m; }

}  // namespace camgeo

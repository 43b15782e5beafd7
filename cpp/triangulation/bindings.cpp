// Bindings of the triangulation room (camgeo._core.triangulation).
#include "common/ndarray.h"

namespace camgeo {

void bind_triangulation(nb::module_& m) { (void)m; }

}  // namespace camgeo

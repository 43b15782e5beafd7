// Bindings of the render room (camgeo._core.render).
#include "common/ndarray.h"

namespace camgeo {

void bind_render(nb::module_& m) { (void)m; }

}  // namespace camgeo

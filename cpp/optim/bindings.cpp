// Bindings of the optim room (camgeo._core.optim).
#include "common/ndarray.h"

namespace camgeo {

void bind_optim(nb::module_& m) { (void)m; }

}  // namespace camgeo

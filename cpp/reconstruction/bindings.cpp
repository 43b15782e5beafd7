// Bindings of the reconstruction room (camgeo._core.reconstruction).
#include "common/ndarray.h"

namespace camgeo {

void bind_reconstruction(nb::module_& m) { (void)m; }

}  // namespace camgeo

// Bindings of the robust room (camgeo._core.robust).
#include "common/ndarray.h"
#include "robust/sampling.h"

namespace camgeo {

void bind_robust(nb::module_& m) {
  m.def(
      "shift_draws",
      [](CI64 draws, I64 samples) {
        const std::int64_t m_ = static_cast<std::int64_t>(draws.shape(0));
        const std::int64_t s = static_cast<std::int64_t>(draws.shape(1));
        nb::gil_scoped_release release;
        shift_draws(draws.data(), m_, s, samples.data());
      },
      nb::arg("draws"), nb::arg("samples"),
      "samples (S, m) from draws (m, S), draws[k] uniform in [0, N - k); m <= 64.");
}

}  // namespace camgeo

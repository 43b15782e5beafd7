// Arrays of the triangulation bindings: int8 status codes, and new NumPy arrays that the
// bindings allocate for a kernel's outputs (owned by a capsule, no copy on return).
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>

#include "common/ndarray.h"

namespace camgeo {

using I8 = Array<std::int8_t>;

// A new C-contiguous NumPy array of `shape`, uninitialized; call with the GIL held.
template <typename T>
nb::ndarray<nb::numpy, T, nb::c_contig> new_array(std::initializer_list<std::size_t> shape) {
  std::size_t size = 1;
  for (std::size_t s : shape) size *= s;
  T* data = new T[size > 0 ? size : 1];
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return nb::ndarray<nb::numpy, T, nb::c_contig>(data, shape, owner);
}

}  // namespace camgeo

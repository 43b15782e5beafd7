// The array types the bindings take and return: C-contiguous float64 / int64 / bool
// NumPy arrays on the CPU, passed without copies. The Python side has checked shapes
// and dtypes (camgeo/_compiled.py documents the contract); C++ trusts them.
#pragma once

#include <cstdint>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

namespace camgeo {

namespace nb = nanobind;

template <typename T, typename... Shape>
using Array = nb::ndarray<T, nb::numpy, nb::c_contig, nb::device::cpu, Shape...>;

using F64 = Array<double>;
using CF64 = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu>;
using I64 = Array<std::int64_t>;
using CI64 = nb::ndarray<const std::int64_t, nb::numpy, nb::c_contig, nb::device::cpu>;
using Bool = Array<bool>;
using CBool = nb::ndarray<const bool, nb::numpy, nb::c_contig, nb::device::cpu>;

}  // namespace camgeo

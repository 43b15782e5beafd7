// Small NumPy arrays read and made through the buffer protocol, for the single-item fast
// paths (one rotation, one pose, a few points), where nanobind's ndarray conversion would
// cost more than the maths. A view is valid only for an exact numpy.ndarray of float64
// with the expected shape (any strides); anything else leaves it invalid, and the binding
// then returns None so that the Python side takes its generic path, errors included.
#pragma once

#include <Python.h>

#include <cmath>
#include <cstring>
#include <initializer_list>

namespace camgeo {

// The most points a single-item fast path takes (Pose.apply, Camera.project); more take the
// generic path, whose vectorized product is as fast there and gives the same bits as before.
constexpr Py_ssize_t kFewPoints = 16;

// numpy.ndarray and numpy.empty, imported once (never released: they live as long as NumPy).
PyObject* numpy_attribute(const char* name);

// A read-only float64 view of an ndarray of rank `ndim`; a size of -1 in `shape` is free.
class F64View {
 public:
  F64View(PyObject* object, std::initializer_list<Py_ssize_t> shape);
  ~F64View();
  F64View(const F64View&) = delete;
  F64View& operator=(const F64View&) = delete;

  bool ok() const { return ok_; }
  Py_ssize_t size(int axis) const { return view_.shape[axis]; }
  double operator()(Py_ssize_t i) const { return *at(i * view_.strides[0]); }
  double operator()(Py_ssize_t i, Py_ssize_t j) const {
    return *at(i * view_.strides[0] + j * view_.strides[1]);
  }
  // Whether every element is finite (rank 1 or 2).
  bool finite() const;

 private:
  const double* at(Py_ssize_t offset) const {
    return reinterpret_cast<const double*>(static_cast<const char*>(view_.buf) + offset);
  }
  Py_buffer view_{};
  bool ok_ = false;
};

// A new C-contiguous float64 (or bool) ndarray of `shape` and its data; nullptr on failure
// (with the Python error set).
PyObject* new_f64(std::initializer_list<Py_ssize_t> shape, double** data);
PyObject* new_bool(std::initializer_list<Py_ssize_t> shape, bool** data);

}  // namespace camgeo

#include "common/small_arrays.h"

namespace camgeo {

PyObject* numpy_attribute(const char* name) {
  PyObject* numpy = PyImport_ImportModule("numpy");
  if (numpy == nullptr) return nullptr;
  PyObject* value = PyObject_GetAttrString(numpy, name);
  Py_DECREF(numpy);
  return value;
}

namespace {

PyObject* ndarray_type() {
  static PyObject* type = numpy_attribute("ndarray");
  return type;
}

PyObject* new_array(std::initializer_list<Py_ssize_t> shape, PyObject* dtype, void** data) {
  static PyObject* empty = numpy_attribute("empty");
  if (empty == nullptr || dtype == nullptr) return nullptr;
  PyObject* dims = PyTuple_New(static_cast<Py_ssize_t>(shape.size()));
  if (dims == nullptr) return nullptr;
  Py_ssize_t k = 0;
  for (Py_ssize_t n : shape) PyTuple_SET_ITEM(dims, k++, PyLong_FromSsize_t(n));
  PyObject* args[] = {dims, dtype};
  PyObject* array = PyObject_Vectorcall(empty, args, 2, nullptr);
  Py_DECREF(dims);
  if (array == nullptr) return nullptr;
  Py_buffer view;
  if (PyObject_GetBuffer(array, &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0) {
    Py_DECREF(array);
    return nullptr;
  }
  *data = view.buf;  // the array owns the memory; the pointer outlives the buffer request
  PyBuffer_Release(&view);
  return array;
}

}  // namespace

F64View::F64View(PyObject* object, std::initializer_list<Py_ssize_t> shape) {
  if (Py_TYPE(object) != reinterpret_cast<PyTypeObject*>(ndarray_type())) return;
  if (PyObject_GetBuffer(object, &view_, PyBUF_RECORDS_RO) != 0) {
    PyErr_Clear();
    return;
  }
  bool match = view_.itemsize == 8 && view_.format != nullptr &&
               std::strcmp(view_.format, "d") == 0 &&
               view_.ndim == static_cast<int>(shape.size());
  int axis = 0;
  for (Py_ssize_t n : shape) {
    if (!match) break;
    match = n < 0 || view_.shape[axis] == n;
    ++axis;
  }
  if (!match) {
    PyBuffer_Release(&view_);
    return;
  }
  ok_ = true;
}

F64View::~F64View() {
  if (ok_) PyBuffer_Release(&view_);
}

bool F64View::finite() const {
  const Py_ssize_t rows = view_.shape[0];
  const Py_ssize_t cols = view_.ndim == 2 ? view_.shape[1] : 1;
  bool all = true;
  for (Py_ssize_t i = 0; i < rows; ++i) {
    for (Py_ssize_t j = 0; j < cols; ++j) {
      const Py_ssize_t step = view_.ndim == 2 ? j * view_.strides[1] : 0;
      all = all && std::isfinite(*at(i * view_.strides[0] + step));
    }
  }
  return all;
}

PyObject* new_f64(std::initializer_list<Py_ssize_t> shape, double** data) {
  void* raw = nullptr;
  static PyObject* dtype = numpy_attribute("float64");
  PyObject* array = new_array(shape, dtype, &raw);
  *data = static_cast<double*>(raw);
  return array;
}

PyObject* new_bool(std::initializer_list<Py_ssize_t> shape, bool** data) {
  void* raw = nullptr;
  static PyObject* dtype = numpy_attribute("bool_");
  PyObject* array = new_array(shape, dtype, &raw);
  *data = static_cast<bool*>(raw);
  return array;
}

}  // namespace camgeo

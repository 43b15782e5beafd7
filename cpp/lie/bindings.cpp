// Bindings of the lie room (camgeo._core.lie): the single-item fast paths of so3 and Pose.
// Each takes Python objects as they are and returns None unless they are float64 NumPy
// arrays of one item's shape (and finite, where the generic path refuses NaN): the
// caller then takes its generic path, which raises the same errors as before.
#include <nanobind/nanobind.h>

#include "common/small_arrays.h"
#include "lie/single.h"

namespace camgeo {

namespace nb = nanobind;

namespace {

// so3.py's _TOLERANCE for float64.
constexpr double kRotationTolerance = 1e-6;

void read3(const F64View& v, double out[3]) {
  for (int i = 0; i < 3; ++i) out[i] = v(i);
}

void read33(const F64View& v, double out[9]) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[3 * i + j] = v(i, j);
}

nb::object steal(PyObject* array) {
  if (array == nullptr) throw nb::python_error();
  return nb::steal(array);
}

// A rotation vector: (3,), or OpenCV's (3, 1) column where `column` allows it.
bool read_vector(PyObject* object, bool column, double out[3], bool* finite) {
  F64View flat(object, {3});
  if (flat.ok()) {
    read3(flat, out);
    *finite = flat.finite();
    return true;
  }
  if (!column) return false;
  F64View col(object, {3, 1});
  if (!col.ok()) return false;
  for (int i = 0; i < 3; ++i) out[i] = col(i, 0);
  *finite = col.finite();
  return true;
}

nb::object exp(nb::handle rotvec) {
  double w[3];
  bool finite = false;
  if (!read_vector(rotvec.ptr(), false, w, &finite) || !finite) return nb::none();
  double* R = nullptr;
  nb::object out = steal(new_f64({3, 3}, &R));
  so3_exp(w, R);
  return out;
}

// The truth of a Python flag, as `if flag:` reads it.
bool truth(nb::handle flag) {
  const int value = PyObject_IsTrue(flag.ptr());
  if (value < 0) throw nb::python_error();
  return value != 0;
}

nb::object log(nb::handle matrix, nb::handle assume_valid) {
  F64View view(matrix.ptr(), {3, 3});
  if (!view.ok() || !view.finite()) return nb::none();
  double R[9];
  read33(view, R);
  if (!truth(assume_valid) && !so3_is_rotation(R, kRotationTolerance)) return nb::none();
  double* w = nullptr;
  nb::object out = steal(new_f64({3}, &w));
  so3_log(R, w);
  return out;
}

nb::object from_rvec_tvec(nb::handle rvec, nb::handle tvec) {
  double w[3], t[3];
  bool w_finite = false, t_finite = false;
  if (!read_vector(rvec.ptr(), true, w, &w_finite) || !w_finite) return nb::none();
  if (!read_vector(tvec.ptr(), true, t, &t_finite) || !t_finite) return nb::none();
  double *R = nullptr, *T = nullptr;
  nb::object rotation = steal(new_f64({3, 3}, &R));
  nb::object translation = steal(new_f64({3}, &T));
  so3_exp(w, R);
  for (int i = 0; i < 3; ++i) T[i] = t[i];
  return nb::make_tuple(rotation, translation);
}

// A single pose's rotation (3, 3) and translation (3,).
bool read_pose(nb::handle rotation, nb::handle translation, double R[9], double t[3],
               bool* finite) {
  F64View r(rotation.ptr(), {3, 3});
  F64View v(translation.ptr(), {3});
  if (!r.ok() || !v.ok()) return false;
  read33(r, R);
  read3(v, t);
  *finite = r.finite() && v.finite();
  return true;
}

// Products start from 0.0 as NumPy's matmul does, so that a zero comes out +0 as there.
nb::object compose(nb::handle r1, nb::handle t1, nb::handle r2, nb::handle t2) {
  double A[9], a[3], B[9], b[3];
  bool finite = false;
  if (!read_pose(r1, t1, A, a, &finite) || !read_pose(r2, t2, B, b, &finite)) return nb::none();
  double *R = nullptr, *T = nullptr;
  nb::object rotation = steal(new_f64({3, 3}, &R));
  nb::object translation = steal(new_f64({3}, &T));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j)
      R[3 * i + j] = 0.0 + A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    T[i] = 0.0 + A[3 * i] * b[0] + A[3 * i + 1] * b[1] + A[3 * i + 2] * b[2] + a[i];
  }
  return nb::make_tuple(rotation, translation);
}

nb::object inverse(nb::handle r, nb::handle t) {
  double A[9], a[3];
  bool finite = false;
  if (!read_pose(r, t, A, a, &finite)) return nb::none();
  double *R = nullptr, *T = nullptr;
  nb::object rotation = steal(new_f64({3, 3}, &R));
  nb::object translation = steal(new_f64({3}, &T));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R[3 * i + j] = A[3 * j + i];
    T[i] = -(0.0 + A[i] * a[0] + A[3 + i] * a[1] + A[6 + i] * a[2]);
  }
  return nb::make_tuple(rotation, translation);
}

nb::object apply(nb::handle r, nb::handle t, nb::handle points, nb::handle check) {
  const bool check_finite = truth(check);
  double A[9], a[3];
  bool finite = false;
  if (!read_pose(r, t, A, a, &finite) || (check_finite && !finite)) return nb::none();
  F64View p(points.ptr(), {-1, 3});
  if (!p.ok() || p.size(0) < 1 || p.size(0) > kFewPoints || (check_finite && !p.finite())) return nb::none();
  const Py_ssize_t n = p.size(0);
  double* out = nullptr;
  nb::object result = steal(new_f64({n, 3}, &out));
  for (Py_ssize_t k = 0; k < n; ++k) {
    const double x = p(k, 0), y = p(k, 1), z = p(k, 2);
    for (int i = 0; i < 3; ++i)
      out[3 * k + i] = 0.0 + A[3 * i] * x + A[3 * i + 1] * y + A[3 * i + 2] * z + a[i];
  }
  return result;
}

}  // namespace

void bind_lie(nb::module_& m) {
  m.def("exp", &exp, nb::arg("rotvec").none(),
        "so3.exp of one rotation vector, a float64 ndarray (3,): a new (3, 3) array, or None "
        "for any other argument or a non-finite one.");
  m.def("log", &log, nb::arg("matrix").none(), nb::arg("assume_valid").none(),
        "so3.log of one float64 ndarray (3, 3): a new (3,) array, or None for any other "
        "argument, a non-finite one or (unless assume_valid) one that is not a rotation.");
  m.def("from_rvec_tvec", &from_rvec_tvec, nb::arg("rvec").none(), nb::arg("tvec").none(),
        "(rotation (3, 3), translation (3,)) of Pose.from_rvec_tvec for float64 ndarrays (3,) "
        "or (3, 1), or None (another argument, or a non-finite one).");
  m.def("compose", &compose, nb::arg("r1").none(), nb::arg("t1").none(), nb::arg("r2").none(), nb::arg("t2").none(),
        "(r1 @ r2, r1 @ t2 + t1) of single float64 poses, or None for any other arguments.");
  m.def("inverse", &inverse, nb::arg("rotation").none(), nb::arg("translation").none(),
        "(R^T, -R^T t) of a single float64 pose, or None for any other arguments.");
  m.def("apply", &apply, nb::arg("rotation").none(), nb::arg("translation").none(), nb::arg("points").none(),
        nb::arg("check_finite").none(),
        "R @ p + t of float64 points (N, 3), 1 <= N <= 16, by a single float64 pose: a new (N, 3) "
        "array, or None for any other arguments (or non-finite ones, with check_finite).");
}

}  // namespace camgeo

// The Kannala-Brandt fisheye model (OpenCV's cv::fisheye, COLMAP's OPENCV_FISHEYE):
// projection with its Jacobians, and its inverse.
//
// Solves, for a point (x, y, z) in the camera frame:
//     theta = atan2(r, z), r = |(x, y)|,  theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8),
//     (xd, yd) = theta_d / r (x, y),  u = fx xd + skew yd + cx,  v = fy yd + cy;
// and, for a pixel, the unit ray whose projection it is: theta in [0, theta_max) with
// theta_d(theta) = |(xd, yd)| by Newton kept inside a bracket (bisection where a step
// would leave it), from a first guess interpolated in a table of the inverse, then one
// Newton step on m = theta / theta_d.
// J. Kannala and S. S. Brandt, "A generic camera model and calibration method for
// conventional, wide-angle, and fish-eye lenses", IEEE TPAMI 28(8), 2006.
//
// The same formulas, in the same order, as camgeo.camera.models.kannala_brandt's
// array-API path (its module docstring has the numerics: the series near the optical
// axis, the validity rules): the closed forms agree to the last bits of the math
// library's atan2 / sin / cos / tan, the inverse to rounding (each point stops its
// iteration on its own, not with its block).
//
// Preconditions (the Python side checks them): fx, fy > 0 (non-finite inputs are
// reported, see below, not refused); theta_max is
// the first root of d theta_d / d theta in (0, pi] (pi when none) and radius_max =
// theta_d(theta_max) > 0, as KannalaBrandtModel.max_angle / max_distorted_radius
// (camera/kannala_brandt_limits.h).
#pragma once

#include <cstdint>
#include <vector>

namespace camgeo {

// Two lanes of doubles and their comparison masks (GCC / Clang vector extensions: SSE2
// on x86-64, NEON on ARM), for the branch-free iteration of the inverse.
typedef double Pair __attribute__((vector_size(16)));
typedef std::int64_t Mask __attribute__((vector_size(16)));

// One model's projection, point by point: what KannalaBrandt's array maps and camgeo::Lens
// (camera/lens.h) run.
struct KannalaBrandtProjection {
  double fx, fy, cx, cy, skew;  // skew 0 without one
  bool has_skew;
  double k1, k2, k3, k4;
  double theta_max2;  // theta_max^2: valid below it

  // Pixel (2,) of the camera-frame point (x, y, z) and whether it is valid (theta <
  // theta_max, not on the negative optical axis or at the centre). Unless d_point is
  // nullptr, also d pixel / d point into d_point (2x3 row-major) and, unless pieces is
  // nullptr, (xd, yd, theta / r, theta^2) into pieces (4,), for the parameter derivatives.
  bool project(double x, double y, double z, double* pixel, double* d_point,
               double* pieces) const;
};

// The projection of params = fx, fy, cx, cy, [skew,] k1..k4 (num_params 8 or 9).
KannalaBrandtProjection kannala_brandt_projection(const double* params, int num_params,
                                                  double theta_max);

class KannalaBrandt {
 public:
  // params: fx, fy, cx, cy, [skew,] k1, k2, k3, k4 (num_params 8, or 9 with skew).
  // max_steps, tolerance: the Newton iteration's step limit and relative stopping step;
  // table_size >= 2: entries of the table of first guesses (built by build_table).
  KannalaBrandt(const double* params, int num_params, double theta_max, double radius_max,
                int max_steps, double tolerance, int table_size);

  // Each map returns whether every input value was finite (the outputs of a non-finite
  // input are meaningless but finite inputs elsewhere are unaffected).
  //
  // points (n, 3) -> pixels (n, 2), valid (n); with Jacobians also d_points (n, 2, 3)
  // and d_params (n, 2, num_params), row-major.
  bool project(const double* points, std::int64_t n, double* pixels, bool* valid) const;
  bool project_jacobians(const double* points, std::int64_t n, double* pixels, bool* valid,
                         double* d_points, double* d_params) const;
  // normalized (n, 2) on the plane z = 1 -> distorted normalized (n, 2), valid (n).
  bool distort(const double* normalized, std::int64_t n, double* distorted, bool* valid) const;

  // The inverse needs the table: build_table() once first (not thread-safe; call it
  // while holding the GIL).
  bool has_table() const { return !table_.empty(); }
  void build_table();
  const std::vector<double>& table() const { return table_; }
  int table_size() const { return table_size_; }
  // pixels (n, 2) -> unit rays (n, 3), valid (n): false at distorted radii >= radius_max
  // (the ray then points at theta_max in the pixel's direction).
  bool unproject(const double* pixels, std::int64_t n, double* rays, bool* valid) const;
  // distorted normalized (n, 2) -> normalized (n, 2), valid (n): also false for angles
  // of 90 degrees or more (the output is then the distorted point itself).
  bool undistort(const double* distorted, std::int64_t n, double* normalized, bool* valid) const;

 private:
  // Points the inverse processes together, in pairs (see kannala_brandt.cpp).
  static constexpr int kLanes = 8;
  static constexpr int kPairs = kLanes / 2;
  void theta_of_radius(const Pair* target, Pair* theta, Mask* active) const;
  void solve_angles(const Pair* xd, const Pair* yd, Pair* w, Pair* m, Mask* valid) const;
  template <typename Load, typename Store>
  bool invert(std::int64_t n, const Load& load, const Store& store) const;

  KannalaBrandtProjection projection_;
  double fx_, fy_, cx_, cy_, skew_;
  bool has_skew_;
  int num_params_;
  double k1_, k2_, k3_, k4_;
  double theta_max_, theta_max2_, radius_max_;
  int max_steps_;
  double tolerance_;
  int table_size_;
  std::vector<double> table_;
};

}  // namespace camgeo

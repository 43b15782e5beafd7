#include "render/setup_triangles.h"

#include <algorithm>
#include <cmath>

#include "common/parallel.h"
#include "render/tiles.h"

namespace camgeo::render {

namespace {

constexpr double kPi = 3.14159265358979323846;

void setup_one(const double* vertices, const std::int64_t* face, bool cull_backfaces,
               double* row, double* cone_row, std::int8_t* status) {
  const double* a = vertices + 3 * face[0];
  const double* b = vertices + 3 * face[1];
  const double* c = vertices + 3 * face[2];
  const double ax = a[0], ay = a[1], az = a[2];
  const double bx = b[0], by = b[1], bz = b[2];
  const double cx = c[0], cy = c[1], cz = c[2];
  // An edge shared by two triangles gives exactly opposite normals (the same products,
  // subtracted the other way round): a ray on it is claimed by both, beside it by one.
  const double n0x = by * cz - bz * cy, n0y = bz * cx - bx * cz, n0z = bx * cy - by * cx;
  const double n1x = cy * az - cz * ay, n1y = cz * ax - cx * az, n1z = cx * ay - cy * ax;
  const double n2x = ay * bz - az * by, n2y = az * bx - ax * bz, n2z = ax * by - ay * bx;
  const double e1x = bx - ax, e1y = by - ay, e1z = bz - az;
  const double e2x = cx - ax, e2y = cy - ay, e2z = cz - az;
  const double nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z,
               nz = e1x * e2y - e1y * e2x;
  const double d = ax * nx + ay * ny + az * nz;
  if (d == 0.0) {
    *status = kEdgeOn;
    return;
  }
  // D < 0: the camera is on the side the normal points to, it sees the front.
  if (cull_backfaces && d > 0.0) {
    *status = kCulled;
    return;
  }
  const double sign = d > 0.0 ? 1.0 : -1.0;
  row[0] = sign * n0x, row[1] = sign * n0y, row[2] = sign * n0z;
  row[3] = sign * n1x, row[4] = sign * n1y, row[5] = sign * n1z;
  row[6] = sign * n2x, row[7] = sign * n2y, row[8] = sign * n2z;
  row[9] = sign * nx, row[10] = sign * ny, row[11] = sign * nz;
  row[12] = std::abs(d);
  // The triangle's directions are the positive combinations of the vertex directions,
  // a spherical triangle, inside the cap around their mean that holds the vertices
  // while that cap is under a hemisphere; else the hemisphere around sign(D) n (every
  // point p of the plane has p . n = D).
  const double la = std::sqrt(ax * ax + ay * ay + az * az);
  const double lb = std::sqrt(bx * bx + by * by + bz * bz);
  const double lc = std::sqrt(cx * cx + cy * cy + cz * cz);
  double ux = ax / la + bx / lb + cx / lc;
  double uy = ay / la + by / lb + cy / lc;
  double uz = az / la + bz / lb + cz / lc;
  const double lu = std::sqrt(ux * ux + uy * uy + uz * uz);
  double alpha = 2.0 * kPi;
  if (lu > 1e-6) {
    ux = ux / lu, uy = uy / lu, uz = uz / lu;
    // Python's min/max: the first of equal values; lowest is never NaN here (la > 0).
    double lowest = (ux * ax + uy * ay + uz * az) / la;
    const double second = (ux * bx + uy * by + uz * bz) / lb;
    const double third = (ux * cx + uy * cy + uz * cz) / lc;
    if (second < lowest) lowest = second;
    if (third < lowest) lowest = third;
    const double clipped = std::min(1.0, std::max(-1.0, lowest));
    alpha = std::acos(clipped) + kConeMargin;
  }
  if (alpha >= 0.5 * kPi) {
    const double ln = std::sqrt(nx * nx + ny * ny + nz * nz);
    ux = sign * nx / ln, uy = sign * ny / ln, uz = sign * nz / ln;
    alpha = 0.5 * kPi + kConeMargin;
  }
  cone_row[0] = ux, cone_row[1] = uy, cone_row[2] = uz;
  cone_row[3] = alpha, cone_row[4] = std::cos(alpha), cone_row[5] = std::sin(alpha);
  *status = kActive;
}

}  // namespace

void setup_triangles(const double* vertices, const std::int64_t* faces, const bool* skip,
                     std::int64_t num_faces, bool cull_backfaces, double* tri, double* cone,
                     std::int8_t* status) {
  parallel_for(num_faces, 8192, [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t f = begin; f < end; ++f) {
      double* row = tri + f * kTriColumns;
      double* cone_row = cone + f * kConeColumns;
      if (skip[f]) {
        status[f] = kDegenerate;
      } else {
        setup_one(vertices, faces + 3 * f, cull_backfaces, row, cone_row, status + f);
      }
      if (status[f] != kActive) {
        std::fill(row, row + kTriColumns, 0.0);
        std::fill(cone_row, cone_row + kConeColumns, 0.0);
      }
    }
  });
}

}  // namespace camgeo::render

// Triangle set-up for ray casting from the camera centre: edge normals, plane normal,
// |D| and the bounding cone of directions of each triangle.
//
// For a triangle (v0, v1, v2) in the camera frame: n0 = v1 x v2, n1 = v2 x v0,
// n2 = v0 x v1, n = (v1 - v0) x (v2 - v0) and D = v0 . n = det(v0, v1, v2), all stored
// times sign(D) (tiles.h: the table row). A unit ray d then hits the triangle in front
// of the camera iff d . n_i >= 0 (i = 0, 1, 2) and S = d . n > 0, at t = |D| / S
// (watertight ray tracing's Plucker test, with the ray origin at 0). The cone (unit axis,
// half-angle alpha, cos alpha, sin alpha) holds the direction of every point of the
// triangle: the cap around the vertices' mean direction while it is under 90 degrees,
// else the hemisphere around sign(D) n.
//
// Preconditions: vertices (V, 3) finite; faces (F, 3) valid indices into them; tri
// (F, kTriColumns), cone (F, kConeColumns), status (F,) preallocated, C-contiguous.
// Rows of non-active triangles are zeros. Same formulas, same order as the NumPy
// reference (camgeo/render/_reference.py), so tables match it to the last bit.
#pragma once

#include <cstdint>

namespace camgeo::render {

void setup_triangles(const double* vertices, const std::int64_t* faces, const bool* skip,
                     std::int64_t num_faces, bool cull_backfaces, double* tri, double* cone,
                     std::int8_t* status);

}  // namespace camgeo::render

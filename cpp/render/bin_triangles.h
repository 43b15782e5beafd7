// Binning triangles into pixel tiles: the candidate triangles of every leaf tile, found by
// descending a quadtree of tile cones.
//
// nodes (M, 6) holds axis, half-angle theta, cos, sin of every node of a quadtree over the
// leaf tiles (level 0 the leaves, the last level one root; theta < 0: a node without any
// ray); level_offsets[l] is the first node of level l, whose grid is level_dims[l] =
// (nx, ny). A triangle goes to every leaf whose cone meets its own (two caps meet iff the
// angle between their axes is at most the sum of their half-angles): conservative, it
// may list a tile none of whose pixels it covers, it never misses one.
//
// Output: offsets (num_tiles + 1), the candidates of tile k are
// triangles[offsets[k]:offsets[k + 1]], in increasing triangle order (a stable counting
// sort of the (tile, triangle) pairs). Independent of the thread count: triangles are
// binned in fixed blocks whose pairs are merged in block order.
//
// Preconditions: cone (F, kConeColumns) and status (F,) from setup_triangles; a quadtree
// as camgeo/render/rays.py builds it (pixel_rays).
#pragma once

#include <cstdint>
#include <vector>

namespace camgeo::render {

void bin_triangles(const double* cone, const std::int8_t* status, std::int64_t num_faces,
                   const double* nodes, const std::int64_t* level_offsets,
                   const std::int64_t* level_dims, std::int64_t num_levels,
                   std::int64_t num_tiles, std::vector<std::int64_t>& offsets,
                   std::vector<std::int64_t>& triangles);

}  // namespace camgeo::render

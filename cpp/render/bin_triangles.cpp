#include "render/bin_triangles.h"

#include "render/interleaved.h"
#include "render/tiles.h"

namespace camgeo::render {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Triangles per binning block: the unit of work and of merging (not of thread count).
constexpr std::int64_t kBlock = 2048;

// Whether the cone of a tree node and the cone of a triangle share a direction:
// cos(angle) >= cos(theta + alpha) = c_t c_a - s_t s_a while theta + alpha < pi.
inline bool cones_meet(const double* node, const double* cone) {
  const double theta = node[3];
  if (theta < 0.0) return false;  // a node without any valid ray
  const double alpha = cone[3];
  if (theta + alpha >= kPi) return true;
  const double dot = node[0] * cone[0] + node[1] * cone[1] + node[2] * cone[2];
  return dot >= node[4] * cone[4] - node[5] * cone[5];
}

struct Pairs {
  std::vector<std::int64_t> tile;
  std::vector<std::int64_t> tri;
};

void bin_block(const double* cone, const std::int8_t* status, std::int64_t begin,
               std::int64_t end, const double* nodes, const std::int64_t* level_offsets,
               const std::int64_t* level_dims, std::int64_t num_levels, Pairs& pairs) {
  const std::int64_t root = num_levels - 1;
  // Depth-first: at most 3 siblings wait per level, plus the node taken.
  std::vector<std::int64_t> stack(3 * (4 * num_levels + 4));
  std::int64_t* stack_level = stack.data();
  std::int64_t* stack_i = stack_level + (4 * num_levels + 4);
  std::int64_t* stack_j = stack_i + (4 * num_levels + 4);
  const std::int64_t leaves_x = level_dims[0];
  for (std::int64_t f = begin; f < end; ++f) {
    if (status[f] != kActive) continue;
    const double* c = cone + f * kConeColumns;
    if (!cones_meet(nodes + level_offsets[root] * kConeColumns, c)) continue;
    stack_level[0] = root, stack_i[0] = 0, stack_j[0] = 0;
    std::int64_t top = 1;
    while (top > 0) {
      --top;
      const std::int64_t level = stack_level[top], i = stack_i[top], j = stack_j[top];
      if (level == 0) {
        pairs.tile.push_back(j * leaves_x + i);
        pairs.tri.push_back(f);
        continue;
      }
      const std::int64_t child = level - 1;
      const std::int64_t nx = level_dims[2 * child], ny = level_dims[2 * child + 1];
      for (std::int64_t dj = 0; dj < 2; ++dj) {
        const std::int64_t cj = 2 * j + dj;
        if (cj >= ny) continue;
        for (std::int64_t di = 0; di < 2; ++di) {
          const std::int64_t ci = 2 * i + di;
          if (ci >= nx) continue;
          const double* node = nodes + (level_offsets[child] + cj * nx + ci) * kConeColumns;
          if (cones_meet(node, c)) {
            stack_level[top] = child, stack_i[top] = ci, stack_j[top] = cj;
            ++top;
          }
        }
      }
    }
  }
}

}  // namespace

void bin_triangles(const double* cone, const std::int8_t* status, std::int64_t num_faces,
                   const double* nodes, const std::int64_t* level_offsets,
                   const std::int64_t* level_dims, std::int64_t num_levels,
                   std::int64_t num_tiles, std::vector<std::int64_t>& offsets,
                   std::vector<std::int64_t>& triangles) {
  const std::int64_t num_blocks = (num_faces + kBlock - 1) / kBlock;
  std::vector<Pairs> blocks(static_cast<std::size_t>(num_blocks));
  for_each_interleaved(num_blocks, 1, [&](std::int64_t b) {
    Pairs& pairs = blocks[static_cast<std::size_t>(b)];
    const std::int64_t begin = b * kBlock;
    const std::int64_t end = begin + kBlock < num_faces ? begin + kBlock : num_faces;
    pairs.tile.reserve(static_cast<std::size_t>(4 * (end - begin)));
    pairs.tri.reserve(static_cast<std::size_t>(4 * (end - begin)));
    bin_block(cone, status, begin, end, nodes, level_offsets, level_dims, num_levels, pairs);
  });
  // Counting sort by tile; stable over the blocks in order, so every tile's list keeps
  // the triangles in increasing order.
  offsets.assign(static_cast<std::size_t>(num_tiles + 1), 0);
  std::size_t count = 0;
  for (const Pairs& pairs : blocks) {
    for (const std::int64_t tile : pairs.tile) ++offsets[static_cast<std::size_t>(tile + 1)];
    count += pairs.tile.size();
  }
  for (std::int64_t k = 0; k < num_tiles; ++k) {
    offsets[static_cast<std::size_t>(k + 1)] += offsets[static_cast<std::size_t>(k)];
  }
  std::vector<std::int64_t> fill(offsets.begin(), offsets.end() - 1);
  triangles.resize(count);
  for (const Pairs& pairs : blocks) {
    const std::size_t n = pairs.tile.size();
    for (std::size_t k = 0; k < n; ++k) {
      const std::int64_t tile = pairs.tile[k];
      triangles[static_cast<std::size_t>(fill[static_cast<std::size_t>(tile)]++)] =
          pairs.tri[k];
    }
  }
}

}  // namespace camgeo::render

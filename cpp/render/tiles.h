// The renderer's shared layout: tiles of pixel rays, the per-triangle table, status codes.
//
// Rays are stored tile-major, structure of arrays: rays[tile, axis, pixel] (T, 3, P) for
// tiles of kTile x kTile pixels (P = 64), pixel p = row * kTile + col inside the tile,
// tile k = ty * tiles_x + tx. Pixels outside the image and pixels without a ray hold
// (0, 0, 0). A triangle's table row (kTriColumns float64) is sign(D) * (n0, n1, n2, n)
// then |D| (camgeo/render/raster.py explains the maths). These numbers are mirrored in
// camgeo/render/_reference.py (TILE, CONE_MARGIN, the status codes); a test checks it.
#pragma once

#include <cstdint>

namespace camgeo::render {

inline constexpr std::int64_t kTile = 8;
inline constexpr std::int64_t kTilePixels = kTile * kTile;

// Columns of the per-triangle table.
inline constexpr int kN0 = 0, kN1 = 3, kN2 = 6, kNN = 9, kAbsD = 12;
inline constexpr int kTriColumns = 13;
// Columns of a cone row: unit axis (3), half-angle, cos, sin.
inline constexpr int kConeColumns = 6;

// Triangle status codes (setup_triangles).
enum Status : std::int8_t { kActive = 0, kDegenerate = 1, kEdgeOn = 2, kCulled = 3 };

// Added to every cone half-angle (radians): acos of a dot product of unit vectors near 1
// is wrong by up to ~3e-8 rad for a few ulps of rounding; 1e-7 rad covers it.
inline constexpr double kConeMargin = 1e-7;

}  // namespace camgeo::render

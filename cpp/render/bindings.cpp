// Bindings of the render room (camgeo._core.render): the ray-casting kernels of the mesh
// renderer (camgeo/render/raster.py calls them; rays.py builds the tiles and the tree).
// Arrays are C-contiguous NumPy arrays of the documented shapes and dtypes; the Python
// side has checked them, C++ trusts them. Every kernel releases the GIL.
#include <cstdint>
#include <vector>

#include "common/ndarray.h"
#include "render/bin_triangles.h"
#include "render/setup_triangles.h"
#include "render/shade_face.h"
#include "render/shade_texture.h"
#include "render/shade_vertex.h"
#include "render/tiles.h"
#include "render/trace_tiles.h"

namespace camgeo {

namespace {

using I8 = Array<std::int8_t>;
using CI8 = nb::ndarray<const std::int8_t, nb::numpy, nb::c_contig, nb::device::cpu>;
using I32 = Array<std::int32_t>;
using CI32 = nb::ndarray<const std::int32_t, nb::numpy, nb::c_contig, nb::device::cpu>;
using AnyTexture = nb::ndarray<nb::numpy, nb::ro, nb::c_contig, nb::device::cpu, nb::ndim<3>>;
using Int64Vector = nb::ndarray<nb::numpy, std::int64_t, nb::ndim<1>>;

// A 1-D int64 NumPy array that owns the vector's buffer (moved, not copied).
Int64Vector to_numpy(std::vector<std::int64_t>&& values) {
  auto* owned = new std::vector<std::int64_t>(std::move(values));
  nb::capsule owner(owned, [](void* p) noexcept {
    delete static_cast<std::vector<std::int64_t>*>(p);
  });
  return Int64Vector(owned->data(), {owned->size()}, owner);
}

template <typename T>
void shade_texture_typed(CI32 mesh_id, CI32 triangle_id, CF64 weights, std::int32_t index,
                         CI64 faces, CF64 uv, const AnyTexture& texture, double scale,
                         F64 out) {
  const auto height = static_cast<std::int64_t>(mesh_id.shape(0));
  const auto width = static_cast<std::int64_t>(mesh_id.shape(1));
  nb::gil_scoped_release release;
  render::shade_texture<T>(mesh_id.data(), triangle_id.data(), weights.data(), height, width,
                           index, faces.data(), uv.data(), static_cast<const T*>(texture.data()),
                           static_cast<std::int64_t>(texture.shape(0)),
                           static_cast<std::int64_t>(texture.shape(1)),
                           static_cast<std::int64_t>(texture.shape(2)), scale, out.data());
}

}  // namespace

void bind_render(nb::module_& m) {
  m.attr("TILE") = render::kTile;
  m.attr("TRI_COLUMNS") = render::kTriColumns;
  m.attr("CONE_MARGIN") = render::kConeMargin;
  m.attr("ACTIVE") = static_cast<int>(render::kActive);
  m.attr("DEGENERATE") = static_cast<int>(render::kDegenerate);
  m.attr("EDGE_ON") = static_cast<int>(render::kEdgeOn);
  m.attr("CULLED") = static_cast<int>(render::kCulled);

  m.def(
      "setup_triangles",
      [](CF64 vertices_cam, CI64 faces, CBool skip, bool cull_backfaces, F64 tri, F64 cone,
         I8 status) {
        const auto num = static_cast<std::int64_t>(faces.shape(0));
        nb::gil_scoped_release release;
        render::setup_triangles(vertices_cam.data(), faces.data(), skip.data(), num,
                                cull_backfaces, tri.data(), cone.data(), status.data());
      },
      nb::arg("vertices_cam"), nb::arg("faces"), nb::arg("skip"), nb::arg("cull_backfaces"),
      nb::arg("tri"), nb::arg("cone"), nb::arg("status"),
      "Fills tri (F, 13) = sign(D) (n0, n1, n2, n), |D|; cone (F, 6) = axis, half-angle, cos, "
      "sin; status (F,) int8, from vertices_cam (V, 3), faces (F, 3) int64, skip (F,) bool.");

  m.def(
      "bin_triangles",
      [](CF64 cone, CI8 status, CF64 nodes, CI64 level_offsets, CI64 level_dims,
         std::int64_t num_tiles) {
        std::vector<std::int64_t> offsets, triangles;
        {
          nb::gil_scoped_release release;
          render::bin_triangles(cone.data(), status.data(),
                                static_cast<std::int64_t>(cone.shape(0)), nodes.data(),
                                level_offsets.data(), level_dims.data(),
                                static_cast<std::int64_t>(level_dims.shape(0)), num_tiles,
                                offsets, triangles);
        }
        return nb::make_tuple(to_numpy(std::move(offsets)), to_numpy(std::move(triangles)));
      },
      nb::arg("cone"), nb::arg("status"), nb::arg("nodes"), nb::arg("level_offsets"),
      nb::arg("level_dims"), nb::arg("num_tiles"),
      "(offsets (num_tiles + 1,), triangles) int64: the candidates of each leaf tile, from "
      "cone (F, 6), status (F,) int8 and the tile tree nodes (M, 6), level_offsets (L,), "
      "level_dims (L, 2).");

  m.def(
      "trace_tiles",
      [](CF64 rays, CI64 offsets, CI64 triangles, CF64 tri, CI64 owner, CI64 starts,
         std::int64_t tiles_x, bool headlight, double ambient, F64 distance, F64 depth,
         I32 mesh_id, I32 triangle_id, F64 weights, F64 light) {
        const render::TraceOutputs out{static_cast<std::int64_t>(distance.shape(0)),
                                       static_cast<std::int64_t>(distance.shape(1)),
                                       distance.data(),
                                       depth.data(),
                                       mesh_id.data(),
                                       triangle_id.data(),
                                       weights.data(),
                                       light.data()};
        const auto num_tiles = static_cast<std::int64_t>(rays.shape(0));
        nb::gil_scoped_release release;
        render::trace_tiles(rays.data(), num_tiles, offsets.data(), triangles.data(), tri.data(),
                            owner.data(), starts.data(), tiles_x, headlight, ambient, out);
      },
      nb::arg("rays"), nb::arg("offsets"), nb::arg("triangles"), nb::arg("tri"), nb::arg("owner"),
      nb::arg("starts"), nb::arg("tiles_x"), nb::arg("headlight"), nb::arg("ambient"),
      nb::arg("distance"), nb::arg("depth"), nb::arg("mesh_id"), nb::arg("triangle_id"),
      nb::arg("weights"), nb::arg("light"),
      "Nearest hits of rays (T, 3, 64) among each tile's candidates: fills distance, depth "
      "(H, W), mesh_id, triangle_id (H, W) int32, weights (H, W, 3) and, with headlight, "
      "light (H, W).");

  m.def(
      "shade_vertex",
      [](CI32 mesh_id, CI32 triangle_id, CF64 weights, std::int32_t index, CI64 faces,
         CF64 colors, F64 out) {
        const auto height = static_cast<std::int64_t>(mesh_id.shape(0));
        const auto width = static_cast<std::int64_t>(mesh_id.shape(1));
        const auto channels = static_cast<std::int64_t>(colors.shape(1));
        nb::gil_scoped_release release;
        render::shade_vertex(mesh_id.data(), triangle_id.data(), weights.data(), height, width,
                             index, faces.data(), colors.data(), channels, out.data());
      },
      nb::arg("mesh_id"), nb::arg("triangle_id"), nb::arg("weights"), nb::arg("index"),
      nb::arg("faces"), nb::arg("colors"), nb::arg("out"),
      "out (H, W, C) = barycentric mix of colors (V, C) where mesh_id == index.");

  m.def(
      "shade_face",
      [](CI32 mesh_id, CI32 triangle_id, std::int32_t index, CF64 colors, F64 out) {
        const auto height = static_cast<std::int64_t>(mesh_id.shape(0));
        const auto width = static_cast<std::int64_t>(mesh_id.shape(1));
        const auto channels = static_cast<std::int64_t>(colors.shape(1));
        nb::gil_scoped_release release;
        render::shade_face(mesh_id.data(), triangle_id.data(), height, width, index,
                           colors.data(), channels, out.data());
      },
      nb::arg("mesh_id"), nb::arg("triangle_id"), nb::arg("index"), nb::arg("colors"),
      nb::arg("out"), "out (H, W, C) = colors[triangle_id] (F, C) where mesh_id == index.");

  m.def(
      "shade_texture",
      [](CI32 mesh_id, CI32 triangle_id, CF64 weights, std::int32_t index, CI64 faces, CF64 uv,
         AnyTexture texture, double scale, F64 out) {
        const nb::dlpack::dtype dtype = texture.dtype();
        if (dtype == nb::dtype<std::uint8_t>()) {
          shade_texture_typed<std::uint8_t>(mesh_id, triangle_id, weights, index, faces, uv,
                                            texture, scale, out);
        } else if (dtype == nb::dtype<std::uint16_t>()) {
          shade_texture_typed<std::uint16_t>(mesh_id, triangle_id, weights, index, faces, uv,
                                             texture, scale, out);
        } else if (dtype == nb::dtype<float>()) {
          shade_texture_typed<float>(mesh_id, triangle_id, weights, index, faces, uv, texture,
                                     scale, out);
        } else if (dtype == nb::dtype<double>()) {
          shade_texture_typed<double>(mesh_id, triangle_id, weights, index, faces, uv, texture,
                                      scale, out);
        } else {
          return false;  // the caller converts other dtypes to float64 first
        }
        return true;
      },
      nb::arg("mesh_id"), nb::arg("triangle_id"), nb::arg("weights"), nb::arg("index"),
      nb::arg("faces"), nb::arg("uv"), nb::arg("texture"), nb::arg("scale"), nb::arg("out"),
      "out (H, W, C) = scale * bilinear texture (h, w, C) at the interpolated uv (V, 2), edge "
      "padding, where mesh_id == index. texture uint8, uint16, float32 or float64; returns "
      "False (and does nothing) for another dtype.");
}

}  // namespace camgeo

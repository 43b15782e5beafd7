"""The renderer's shared numbers: the tile size, the cone margin, the triangle status codes.

The compiled kernels (``cpp/render/tiles.h``) use the same values and expose them as
``camgeo._core.render.TILE`` and so on; ``tests/render/test_raster.py`` checks that
they agree. Kept here, in Python, so that importing the renderer loads no compiled code.
"""

from __future__ import annotations

#: Side of a tile in pixels (64 rays, three 512-byte rows per tile).
TILE = 8

#: Columns of the per-triangle table: sign(D) (n0, n1, n2, n), then |D|.
TRI_COLUMNS = 13

#: Columns of a cone (of a triangle or a tree node): unit axis, half-angle, cos, sin.
CONE_COLUMNS = 6

#: Triangle status codes (``setup_triangles``).
ACTIVE, DEGENERATE, EDGE_ON, CULLED = 0, 1, 2, 3

#: Added to every cone half-angle (radians). The half-angles come from ``acos`` of dot
#: products of unit vectors, which near 1 is wrong by up to ~3e-8 rad for a rounding error
#: of a few ulps in the dot product; 1e-7 rad covers it (5e-5 px at a focal length of 500 px).
CONE_MARGIN = 1e-7

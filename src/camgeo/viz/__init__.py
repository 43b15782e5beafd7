"""Pictures: captions and panels for images, and saving images and figures atomically.

Lives here: small helpers that examples, reports and the command line share
to show results, a frame's axes and points drawn through any camera, and 3D plots
of cameras (frustums) and points (``plot3d``).
Not here: image resampling (``camgeo.imaging``), rendering meshes
(``camgeo.render``), file formats of data (``camgeo.io``).
"""

from camgeo.viz.draw import draw_axes, draw_points
from camgeo.viz.images import caption, save_figure, save_image, side_by_side
from camgeo.viz.plot3d import camera_frustum, plot_cameras, plot_reconstruction

__all__ = [
    "camera_frustum",
    "caption",
    "draw_axes",
    "draw_points",
    "plot_cameras",
    "plot_reconstruction",
    "save_figure",
    "save_image",
    "side_by_side",
]

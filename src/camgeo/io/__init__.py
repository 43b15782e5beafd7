"""Reading and writing files: the atomic writer that every file writer in camgeo uses.

Not here: drawing (``viz/``) and the real-data locator (``testing/data.py``).
File formats (OpenCV YAML, COLMAP, BAL, JSON) join here as modules, written through it.
Only ``atomic`` is imported eagerly; the formats (``calibration_files``, ``bal``,
``colmap_model``) are imported on first use, so that ``from camgeo.io import atomic_write``
does not pull in ``camgeo.camera``, ``camgeo.lie`` or ``camgeo.reconstruction``.
"""

from camgeo._lazy import lazy_attributes
from camgeo.io.atomic import atomic_write, write_bytes_atomic, write_text_atomic

# Module -> names, imported on first access (PEP 562): the formats sit above the cameras
# (calibration files) and camgeo.reconstruction (BAL, COLMAP), which the lower layers
# that write files through camgeo.io must not load.
_LAZY = {
    "camgeo.io.calibration_files": (
        "CALIBRATION_SUFFIXES",
        "CalibrationFile",
        "load_camera",
        "save_camera",
    ),
    "camgeo.io.bal": ("read_bal", "write_bal"),
    "camgeo.io.colmap_model": ("read_colmap_model", "write_colmap_model"),
}
__getattr__, __dir__ = lazy_attributes("camgeo.io", _LAZY, globals())
del lazy_attributes


__all__ = [
    "atomic_write",
    "write_bytes_atomic",
    "write_text_atomic",
    "CALIBRATION_SUFFIXES",
    "CalibrationFile",
    "load_camera",
    "save_camera",
    "read_bal",
    "write_bal",
    "read_colmap_model",
    "write_colmap_model",
]

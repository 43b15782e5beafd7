"""Reading and writing files: the atomic writer that every file writer in camgeo uses.

Not here: drawing (``viz/``) and the real-data locator (``testing/data.py``).
File formats (OpenCV YAML, COLMAP, BAL, JSON) join here as modules, written through it.
The sparse-model formats (``bal``, ``colmap_model``) are imported on first use, so that
``from camgeo.io import atomic_write`` does not pull in ``camgeo.reconstruction``.
"""

import importlib

from camgeo.io.atomic import atomic_write, write_bytes_atomic, write_text_atomic
from camgeo.io.calibration_files import (
    CALIBRATION_SUFFIXES,
    CalibrationFile,
    load_camera,
    save_camera,
)

# Name -> module, imported on first access (PEP 562): these modules sit above
# camgeo.reconstruction, which lower layers must not import through camgeo.io.
_LAZY = {
    "read_bal": "camgeo.io.bal",
    "write_bal": "camgeo.io.bal",
    "read_colmap_model": "camgeo.io.colmap_model",
    "write_colmap_model": "camgeo.io.colmap_model",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'camgeo.io' has no attribute {name!r}")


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

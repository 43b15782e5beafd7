"""One BLAS thread for a block of code: ``SingleThreadedBlas``, ``with_one_blas_thread``.

Lives here because the optimizer, the Schur-complement solver and bundle
adjustment all want it, and it imports nothing of camgeo.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy

__all__ = ["SingleThreadedBlas", "with_one_blas_thread"]


class SingleThreadedBlas:
    """Run NumPy's and SciPy's OpenBLAS on one thread inside the block (no-op where not found).

    Why: the dense pieces of a bundle adjustment are small (reduced systems
    of at most ``SCHUR_DENSE_LIMIT`` columns, vectors of the parameters), and
    OpenBLAS's worker threads spin while other processes hold the cores:
    measured on a loaded 2-core machine, the Cholesky of 600 columns took up
    to 160 ms with two threads against 15 ms with one, and a dot product of
    15,000 numbers 15 ms. The heavy loops are compiled (``camgeo._core``) and run on
    one thread anyway. The previous counts are restored on exit (what
    threadpoolctl does, for these two libraries and one call).
    """

    _libs: list | None = None

    def __enter__(self):
        self.previous = []
        for _, get, set_ in self._libraries():
            count = get()
            if count != 1:
                set_(1)
                self.previous.append((set_, count))
        return self

    def __exit__(self, *exc):
        for set_, count in self.previous:
            set_(count)
        return False

    @classmethod
    def _libraries(cls):
        if cls._libs is None:
            cls._libs = []
            # only the first call looks for the OpenBLAS libraries
            import ctypes
            import glob
            import os

            folders = [os.path.dirname(module.__file__) + ".libs" for module in (np, scipy)]
            names = (
                ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                ("openblas_get_num_threads", "openblas_set_num_threads"),
            )
            for folder in folders:
                for path in glob.glob(os.path.join(folder, "lib*openblas*.so*")):
                    try:
                        lib = ctypes.CDLL(path)
                    except OSError:  # pragma: no cover - not loadable here
                        continue
                    for get, set_ in names:
                        if hasattr(lib, get) and hasattr(lib, set_):
                            cls._libs.append((lib, getattr(lib, get), getattr(lib, set_)))
                            break
        return cls._libs


def with_one_blas_thread(function):
    """Decorate ``function`` to run inside :class:`SingleThreadedBlas` (for the small dense
    solves of an optimizer: the 129 x 129 Cholesky of a 20-view calibration took 78 ms with
    OpenBLAS's two threads on a busy 2-core machine, and well under 1 ms on one)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with SingleThreadedBlas():
            return function(*args, **kwargs)

    return wrapper

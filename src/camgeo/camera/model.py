"""The interface every camera model implements: rays in the camera frame <-> pixels.

How to add a camera model (after COLMAP's ``sensor/models.h``):

1. Write ``camera/models/<name>.py``: a :class:`CameraModel` subclass with ``name``,
   ``param_names_for(...)`` and the hooks ``_project``, ``_project_jacobians``,
   ``_unproject``, ``_distort``, ``_undistort``; open it with the equations and the reference.
2. Decorate it with ``@register_model`` and add its COLMAP name to ``camera/colmap.py``.
3. Add it to ``tests/camera/test_models.py`` and ``benchmarks/bench_cameras.py``.
4. Add its row to the model table of ``docs/cameras.md``.

The spaces (``points_cam``, ``rays_cam``, the normalized plane, pixels) are in
docs/cameras.md, "The spaces"; the recipe in full in "Adding a camera model".
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_finite_params
from camgeo._validation import check_finite as _refuse_non_finite

__all__ = ["CameraModel"]


def intrinsics_from_K(K, skew: bool | None):
    """``(fx, fy, cx, cy, skew)`` of an intrinsic matrix ``K`` (..., 3, 3), each (...,).

    ``K`` must be ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``. ``skew``: None
    gives a skew only where ``K[0, 1]`` is not zero somewhere, True or False
    decide (False refuses a non-zero ``K[0, 1]``); the returned skew is None
    for a model without one. Raises ValueError for any other ``K``.
    """
    _, (K,), _ = as_float_arrays({"K": (K, "(..., 3, 3)")})
    values = np.asarray(_backend.to_numpy(K))
    if np.any(values[..., 1, 0] != 0) or np.any(values[..., 2, :] != np.array([0, 0, 1.0])):
        raise ValueError("K must have the form [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]")
    nonzero = bool(np.any(values[..., 0, 1] != 0))
    if skew is False and nonzero:
        raise ValueError("K has a non-zero K[0, 1] but skew=False")
    has_skew = nonzero if skew is None else skew
    skew_value = K[..., 0, 1] if has_skew else None
    return K[..., 0, 0], K[..., 1, 1], K[..., 0, 2], K[..., 1, 2], skew_value


class CameraModel:
    """Intrinsics of a central camera, as a flat parameter vector with names.

    A model holds ``params`` with shape ``(..., P)``: leading batch axes (one
    set of intrinsics per batch element) broadcast with the batch axes of the
    points or pixels given to it. The parameters are ``param_names`` in order;
    the first four are always ``fx, fy, cx, cy`` in pixels.

    Every method takes NumPy arrays or torch tensors and returns the backend,
    device and dtype it was given (float32 stays float32); the torch path is
    differentiable with respect to the points, the pixels and the parameters.
    """

    #: The registry key, e.g. ``"opencv"``; set by each subclass.
    name: ClassVar[str] = ""

    __slots__ = ("_params", "_param_names")
    __array_ufunc__ = None

    def __init__(self, params: Any, param_names: tuple[str, ...]):
        """Store ``params`` (..., P) named ``param_names``; subclasses validate values."""
        xp, (params,), _ = as_float_arrays({"params": (params, "(..., P)")}, check_finite=False)
        if params.shape[-1] != len(param_names):
            raise ValueError(
                f"params must have {len(param_names)} values ({', '.join(param_names)}) "
                f"for {type(self).__name__}; got {params.shape[-1]}"
            )
        check_finite_params("", params, param_names, xp)  # "fy must be finite; got nan"
        self._params = params
        self._param_names = tuple(param_names)

    # Parameters ---------------------------------------------------------------

    @property
    def params(self):
        """The parameter vector, shape (..., P), in the order of ``param_names``."""
        return self._params

    @property
    def param_names(self) -> tuple[str, ...]:
        """The names of the parameters, e.g. ``("fx", "fy", "cx", "cy", "k1", ...)``."""
        return self._param_names

    @property
    def num_params(self) -> int:
        return len(self._param_names)

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape: ``()`` for one set of intrinsics."""
        return tuple(self._params.shape[:-1])

    @property
    def dtype(self):
        return self._params.dtype

    def param(self, name: str):
        """One parameter by name, shape (...)."""
        try:
            index = self._param_names.index(name)
        except ValueError:
            raise ValueError(
                f"name must be one of {', '.join(self._param_names)}; got {name!r}"
            ) from None
        return self._params[..., index]

    @property
    def fx(self):
        return self._params[..., 0]

    @property
    def fy(self):
        return self._params[..., 1]

    @property
    def cx(self):
        return self._params[..., 2]

    @property
    def cy(self):
        return self._params[..., 3]

    @property
    def K(self):
        """The intrinsic matrix, shape (..., 3, 3), in pixels (skew included where modelled)."""
        xp = _backend.namespace(self._params)
        zero = xp.zeros_like(self.fx)
        one = xp.ones_like(self.fx)
        rows = [self.fx, self._skew(), self.cx, zero, self.fy, self.cy, zero, zero, one]
        return xp.reshape(xp.stack(rows, axis=-1), self.shape + (3, 3))

    def _skew(self):
        """The skew term K[0, 1]; zero unless the model has one."""
        xp = _backend.namespace(self._params)
        return xp.zeros_like(self.fx)

    def with_params(self, params: Any) -> CameraModel:
        """The same model (same structure) with other parameter values."""
        raise NotImplementedError

    def identity_key(self) -> tuple:
        """A hashable key, equal for models of one type with the same parameter names and
        values (compared in float64): what tells cameras that share intrinsics."""
        params = np.ascontiguousarray(_backend.to_numpy(self._params), dtype=np.float64)
        return (type(self), self._param_names, params.shape, params.tobytes())

    def __getitem__(self, index) -> CameraModel:
        if not self.shape:
            raise IndexError("an unbatched camera model cannot be indexed")
        index = index if isinstance(index, tuple) else (index,)
        return self.with_params(self._params[index + (..., slice(None))])

    def __repr__(self) -> str:
        if self.shape:
            return f"{type(self).__name__}(shape={self.shape}, params={list(self._param_names)})"
        values = _backend.to_numpy(self._params)
        text = ", ".join(
            f"{name}={value:.6g}" for name, value in zip(self._param_names, values, strict=True)
        )
        return f"{type(self).__name__}({text})"

    # The public maps ------------------------------------------------------------

    def _prepare(self, name: str, value: Any, spec: str, check_finite: bool):
        """Validate ``value`` beside the params: (xp, array, params shaped (..., 1, P))."""
        xp, (params, array), _ = as_float_arrays(
            {"params": (self._params, None), name: (value, spec)}, check_finite=False
        )
        if check_finite:  # a NaN parameter is named: "fx must be finite; got nan"
            check_finite_params("", params, self._param_names, xp)
            _refuse_non_finite(name, array, xp)
        return xp, array, params[..., None, :]

    def project(self, points_cam: Any, *, check_finite: bool = True):
        """Project camera-frame points to pixels.

        Parameters
        ----------
        points_cam : array_like, shape (..., N, 3)
            Points in the camera frame (x right, y down, z forward); any length unit.
            The batch axes broadcast with the model's.

        Returns
        -------
        pixels : array, shape broadcast(model.shape, points_cam.shape[:-2]) + (N, 2)
            Integer values are pixel centres; (0, 0) is the centre of the top-left pixel.
        valid : array of bool, same shape without the last axis
            False where the point lies outside the model's field of view (for
            a pinhole model z <= 0) or where its lens map is not invertible;
            those pixels hold finite placeholder values, never NaN.
        """
        xp, points, params = self._prepare("points_cam", points_cam, "(..., N, 3)", check_finite)
        return self._project(xp, points, params)

    def project_with_jacobians(self, points_cam: Any, *, check_finite: bool = True):
        """Pixels, validity and the analytic Jacobians of the projection.

        Returns
        -------
        pixels : (..., N, 2)
        valid : (..., N)
        d_pixels_d_points : (..., N, 2, 3)
            Derivative of each pixel with respect to its camera-frame point.
        d_pixels_d_params : (..., N, 2, P)
            Derivative of each pixel with respect to ``params`` (order of ``param_names``).
        """
        xp, points, params = self._prepare("points_cam", points_cam, "(..., N, 3)", check_finite)
        return self._project_jacobians(xp, points, params)

    def unproject(self, pixels: Any, *, check_finite: bool = True):
        """Unit rays in the camera frame through pixels.

        Parameters
        ----------
        pixels : array_like, shape (..., N, 2)
            (x, y) pixel coordinates; pixels outside the image are fine.

        Returns
        -------
        rays_cam : array, shape (..., N, 3)
            Unit vectors, so that ``project(rays_cam)`` gives back ``pixels``.
        valid : array of bool, shape (..., N)
            False where the lens map cannot be inverted (beyond the radius where
            the distortion folds over); those rays hold finite placeholder values.
        """
        xp, pixels, params = self._prepare("pixels", pixels, "(..., N, 2)", check_finite)
        return self._unproject(xp, pixels, params)

    def distort(self, normalized: Any, *, check_finite: bool = True):
        """Distorted normalized coordinates (..., N, 2) of points on the normalized plane z = 1.

        Returns ``(distorted, valid)``; pixels are ``K @ [distorted, 1]``.
        """
        xp, points, params = self._prepare("normalized", normalized, "(..., N, 2)", check_finite)
        return self._distort(xp, points, params)

    def undistort(self, distorted: Any, *, check_finite: bool = True):
        """Points on the normalized plane (..., N, 2) whose distortion is ``distorted``.

        Returns ``(normalized, valid)``; ``valid`` is False where the lens map
        is not invertible.
        """
        xp, points, params = self._prepare("distorted", distorted, "(..., N, 2)", check_finite)
        return self._undistort(xp, points, params)

    # Hooks for subclasses: arrays are validated, of one namespace, and ``params``
    # has shape (..., 1, P) so that ``params[..., i]`` broadcasts against (..., N).

    def _project(self, xp, points, params):
        raise NotImplementedError

    def _project_jacobians(self, xp, points, params):
        raise NotImplementedError

    def _unproject(self, xp, pixels, params):
        raise NotImplementedError

    def _distort(self, xp, normalized, params):
        raise NotImplementedError

    def _undistort(self, xp, distorted, params):
        raise NotImplementedError

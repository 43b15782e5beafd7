"""The Kannala-Brandt fisheye model, as OpenCV's ``cv2.fisheye`` defines it.

Equations (camera frame x right, y down, z forward; a point ``(x, y, z)``)::

    r = sqrt(x^2 + y^2),   theta = atan2(r, z)
    theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
    (xd, yd) = theta_d / r * (x, y),   u = fx xd + skew yd + cx,  v = fy yd + cy

Reference: Kannala and Brandt, "A generic camera model and calibration method for
conventional, wide-angle, and fish-eye lenses", IEEE TPAMI 28(8), 2006. Valid while
``theta_d`` increases (``theta < max_angle``); unlike ``cv2.fisheye`` it sees past 90 degrees.

See docs/cameras.md, "The Kannala-Brandt fisheye model".
"""

from __future__ import annotations

import math
from typing import Any

import array_api_compat
import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import as_float_arrays
from camgeo.camera.model import CameraModel, intrinsics_from_K
from camgeo.camera.registry import register_model

__all__ = ["KannalaBrandtModel"]

# Below this value of t^2 = (r / z)^2, theta / r and its derivative come from
# their series in t^2 (kept to t^6, so the first term left out is t^8 / 9,
# below 1.2e-17 relative); above it the closed forms have no cancellation
# worse than eps / t^2 <= 1e-12 relative, and that only in a derivative term
# that is multiplied by r^2.
_SERIES_T2 = 1e-4
# Below this value of theta^2, sin(theta)/theta, cos(theta) and tan(theta)/theta
# come from their series (first term left out below 3e-17 relative).
_SERIES_THETA2 = 1e-4
# The Newton iteration on the angle polynomial: at most this many steps
# (bisection halves the bracket at every fallback, so 60 reach rounding from
# any start), stopping once no step is above sqrt(eps) relative (the last,
# differentiable Newton step then lands at rounding: convergence is quadratic).
_MAX_NEWTON_STEPS = 60
# Entries of the per-model table of theta at distorted radii uniform on
# [0, theta_d(theta_max)] that gives Newton its first guess (16 kB, made once
# per model): for common lenses the interpolated guess is within about 1e-5
# of the root, which two Newton steps bring to rounding.
_TABLE_SIZE = 2048
# Points per block in NumPy (see _blocked): 32768 float64 values are 256 kB,
# so a block's temporaries stay in the caches.
_BLOCK = 32768
# The dtype of the arrays the compiled kernels take (native float64).
_FLOAT64 = np.dtype(np.float64)


def _stop_gradient(array):
    return array.detach() if _backend.is_torch(array) else array


def _poly(w, k1, k2, k3, k4):
    """1 + k1 w + k2 w^2 + k3 w^3 + k4 w^4 (w = theta^2): theta_d / theta."""
    return 1 + w * (k1 + w * (k2 + w * (k3 + w * k4)))


def _poly_dw(w, k1, k2, k3, k4):
    """d/dw of :func:`_poly`."""
    return k1 + w * (2 * k2 + w * (3 * k3 + w * (4 * k4)))


def _slope(w, k1, k2, k3, k4):
    """d theta_d / d theta = 1 + 3 k1 w + 5 k2 w^2 + 7 k3 w^3 + 9 k4 w^4 (w = theta^2)."""
    return 1 + w * (3 * k1 + w * (5 * k2 + w * (7 * k3 + w * (9 * k4))))


def _sinc_cos(xp, w):
    """sin(theta)/theta and cos(theta) as smooth functions of w = theta^2 >= 0."""
    small = w < _SERIES_THETA2
    theta = xp.sqrt(xp.where(small, xp.ones_like(w), w))
    sinc_series = 1 - w / 6 * (1 - w / 20 * (1 - w / 42))
    cos_series = 1 - w / 2 * (1 - w / 12 * (1 - w / 30))
    sinc = xp.where(small, sinc_series, xp.sin(theta) / theta)
    cos = xp.where(small, cos_series, xp.cos(theta))
    return sinc, cos


def _tanc(xp, w):
    """tan(theta)/theta as a smooth function of w = theta^2 in [0, (pi/2)^2)."""
    small = w < _SERIES_THETA2
    theta = xp.sqrt(xp.where(small, xp.ones_like(w), w))
    series = 1 + w * (1 / 3 + w * (2 / 15 + w * (17 / 315)))
    return xp.where(small, series, xp.tan(theta) / theta)


def _invert_theta_d(xp, target, k, hi, theta, active=None):
    """theta in [0, hi] with theta P(theta^2) = target, by Newton kept inside a bracket.

    ``theta_d`` increases on [0, hi] (hi <= theta_max), so the bracket [lo, hi]
    shrinks around the root at every step; a Newton step that would leave it
    (or a slope that is not positive) is replaced by bisection. Stops once no
    step is larger than sqrt(eps) relative: Newton converges quadratically, so
    the caller's last Newton step brings the angle to rounding. Points where
    ``active`` is False do not hold the iteration up. No gradients.
    """
    lo = xp.zeros_like(hi)
    theta = xp.clip(theta, lo, hi)
    tolerance = math.sqrt(float(xp.finfo(theta.dtype).eps))
    for _ in range(_MAX_NEWTON_STEPS):
        w = theta * theta
        residual = theta * _poly(w, *k) - target
        slope = _slope(w, *k)
        lo = xp.where(residual < 0, theta, lo)
        hi = xp.where(residual > 0, theta, hi)
        positive = slope > 0
        new = theta - residual / xp.where(positive, slope, xp.ones_like(slope))
        outside = ~positive | (new < lo) | (new > hi)
        new = xp.where(outside, (lo + hi) / 2, new)
        moving = xp.abs(new - theta) > tolerance * new
        theta = new
        if not bool(xp.any(moving if active is None else moving & active)):
            break
    return theta


def _blocked(xp, block, data, params, trailing):
    """``block(xp, data, params)`` over blocks of ``_BLOCK`` points (axis -2 of ``data``).

    NumPy evaluates the formulas one whole-array operation at a time, so a call
    on a million points streams some forty temporaries of 8 MB through memory;
    on blocks that fit in the cache the same operations run about twice as
    fast, with the same results: bit for bit for the closed forms, to the last
    bit for the inverse (whose iteration stops when its block has converged).
    torch runs in one piece (its graph and its devices do not gain from it).
    ``trailing`` is, for each output, the number of axes after its point axis.
    """
    count = data.shape[-2]
    if xp is not _backend.numpy_xp or count <= 2 * _BLOCK:
        return block(xp, data, params)
    pieces = [block(xp, data[..., i : i + _BLOCK, :], params) for i in range(0, count, _BLOCK)]
    return tuple(
        np.concatenate([piece[j] for piece in pieces], axis=-1 - after)
        for j, after in enumerate(trailing)
    )


def _run(kernel, data, shape, *more):
    """``kernel(flat, out, valid, *extra)`` on the points (..., N, D) of ``data``, flattened:
    ``((out, valid, *extra), finite)`` with ``out`` (..., N) + shape, ``valid`` (..., N),
    ``extra`` (..., N) + each of ``more``, and whether the kernel found every input finite."""
    batch = data.shape[:-1]
    if len(batch) != 1:
        data = data.reshape(-1, data.shape[-1])
    data = np.ascontiguousarray(data)
    count = data.shape[0]
    out = np.empty((count, *shape))
    valid = np.empty(count, dtype=bool)
    if more:
        extra = [np.empty((count, *trailing)) for trailing in more]
        finite = kernel(data, out, valid, *extra)
    else:
        extra = []
        finite = kernel(data, out, valid)
    if len(batch) != 1:
        out = out.reshape(batch + shape)
        valid = valid.reshape(batch)
        extra = [e.reshape(batch + t) for e, t in zip(extra, more, strict=True)]
    return (out, valid, *extra), finite


def _assemble(xp, shape, entries, like):
    """An array ``shape`` (..., R, C) of zeros with ``entries[(r, c)]`` (...) filled in.

    The entries are written into an (R, C, ...) array, one contiguous block
    each, whose axes are then moved to the end and laid out again in one
    copy: a third of the time of writing (or stacking) each entry with a
    stride of R * C elements, which makes a pass over all the memory per
    entry. torch records the writes, so the result stays differentiable.
    """
    rows, columns = shape[-2:]
    batch = tuple(shape[:-2])
    out = xp.zeros((rows, columns) + batch, dtype=like.dtype, device=array_api_compat.device(like))
    for (row, column), value in entries.items():
        out[row, column, ...] = value
    out = xp.permute_dims(out, tuple(range(2, 2 + len(batch))) + (0, 1))
    if _backend.is_torch(out):
        return out.contiguous()
    return np.ascontiguousarray(out)


@register_model
class KannalaBrandtModel(CameraModel):
    """OpenCV's fisheye (Kannala-Brandt) model: ``fx, fy, cx, cy, k1, k2, k3, k4``.

    Parameters
    ----------
    params : array_like, shape (..., 8), or (..., 9) with ``skew=True``
        ``fx, fy, cx, cy`` in pixels (principal point in camgeo's convention:
        (0, 0) is the centre of the top-left pixel), then the dimensionless
        ``k1, k2, k3, k4`` of ``theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)``.
        With ``skew=True`` the fifth value is ``skew``, the entry ``K[0, 1]`` in
        pixels (OpenCV's ``alpha`` times ``fx``).
    skew : bool
        Whether the model has a skew parameter (OpenCV's fisheye ``alpha``).

    The model is valid for angles from the optical axis below :attr:`max_angle`
    (see docs/cameras.md, "The Kannala-Brandt fisheye model"); a lens that sees
    past 90 degrees is modelled there too, unlike ``cv2.fisheye``.
    :meth:`distort` and :meth:`undistort` work on the normalized plane z = 1,
    which holds only the directions less than 90 degrees from the axis:
    ``undistort`` marks invalid the distorted points of directions at 90
    degrees or more.

    Examples
    --------
    >>> import numpy as np
    >>> model = KannalaBrandtModel.from_intrinsics(300.0, 300.0, 639.5, 479.5, (0.02, 0, 0, 0))
    >>> theta = np.radians([0.0, 60.0, 100.0])  # angles from the optical axis
    >>> points_cam = np.stack([np.sin(theta), 0 * theta, np.cos(theta)], axis=-1)
    >>> pixels, valid = model.project(points_cam)
    >>> pixels.round(3), valid
    (array([[ 639.5  ,  479.5  ],
           [ 960.55 ,  479.5  ],
           [1194.998,  479.5  ]]), array([ True,  True,  True]))
    >>> rays_cam, valid = model.unproject(pixels)
    >>> bool(np.allclose(rays_cam, points_cam)), bool(rays_cam[2, 2] < 0)
    (True, True)
    >>> float(model.max_angle)  # theta_d keeps increasing: all but straight behind
    3.14159...
    """

    name = "kannala_brandt"

    __slots__ = ("_has_skew", "_limits_cache", "_inverse_cache", "_kernel_cache", "_lens_spec")

    def __init__(self, params: Any, *, skew: bool = False):
        super().__init__(params, self.param_names_for(skew=skew))
        self._has_skew = bool(skew)
        self._limits_cache = None
        self._inverse_cache = None
        self._kernel_cache = None
        self._lens_spec = None  # camera/_lens.py's cache

    @staticmethod
    def param_names_for(*, skew: bool = False) -> tuple[str, ...]:
        """The parameter names of a model with (or without) skew."""
        head = ("fx", "fy", "cx", "cy") + (("skew",) if skew else ())
        return head + ("k1", "k2", "k3", "k4")

    @classmethod
    def from_intrinsics(
        cls, fx, fy, cx, cy, distortion=(0.0, 0.0, 0.0, 0.0), *, skew: Any = None
    ) -> KannalaBrandtModel:
        """A model from focal lengths, principal point (pixels) and ``k1..k4``, checked.

        Parameters
        ----------
        fx, fy, cx, cy : float or array_like, shape (...)
            Focal lengths (> 0) and principal point in pixels; batches broadcast.
        distortion : array_like, shape (..., 4)
            ``k1, k2, k3, k4``; the default (zeros) is the equidistant fisheye
            ``theta_d = theta``.
        skew : float or array_like, optional
            ``K[0, 1]`` in pixels (OpenCV's ``alpha * fx``); None (the default)
            makes a model without a skew parameter, any number (0 included) one with it.
        """
        xp, arrays, _ = as_float_arrays(
            {
                "fx": (fx, None),
                "fy": (fy, None),
                "cx": (cx, None),
                "cy": (cy, None),
                "distortion": (distortion, "(..., 4)"),
                **({} if skew is None else {"skew": (skew, None)}),
            }
        )
        fx, fy, cx, cy, distortion = arrays[:5]
        columns = [fx, fy, cx, cy] + ([arrays[5]] if skew is not None else [])
        batch = np.broadcast_shapes(*(tuple(c.shape) for c in columns), distortion.shape[:-1])
        pieces = [xp.broadcast_to(c, batch)[..., None] for c in columns]
        pieces.append(xp.broadcast_to(distortion, batch + (4,)))
        return cls(xp.concat(pieces, axis=-1), skew=skew is not None).validate()

    @classmethod
    def from_K(cls, K, distortion=(0.0, 0.0, 0.0, 0.0), *, skew: bool | None = None):
        """A model from ``cv2.fisheye`` intrinsics: ``K`` (..., 3, 3) and ``D`` (..., 4).

        OpenCV's pixel convention is camgeo's, so the values carry over as they
        are. ``K`` must be ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` (OpenCV's
        ``alpha`` is ``skew / fx``); ``skew``: None (default) gives the model a
        skew parameter only where ``K[0, 1]`` is not zero, True or False decide
        (False refuses a non-zero ``K[0, 1]``).
        """
        fx, fy, cx, cy, skew_value = intrinsics_from_K(K, skew)
        return cls.from_intrinsics(fx, fy, cx, cy, distortion, skew=skew_value)

    def to_opencv(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(K, D, alpha)`` for ``cv2.fisheye`` (an unbatched model): K (3, 3), D (4,).

        ``alpha = K[0, 1] / fx`` is what ``cv2.fisheye.projectPoints`` and
        ``distortPoints`` take beside ``K``.
        """
        if self.shape:
            raise ValueError(f"model must be unbatched for to_opencv; got shape {self.shape}")
        K = _backend.to_numpy(self.K).astype(np.float64)
        D = _backend.to_numpy(self.distortion).astype(np.float64)
        return K, D, float(K[0, 1] / K[0, 0])

    def validate(self) -> KannalaBrandtModel:
        """Refuse non-positive focal lengths (``ValueError`` naming ``fx`` or ``fy``); return self.

        Direct construction skips this check (the fast path); ``from_intrinsics``
        and ``create_camera`` call it.
        """
        for name, index in (("fx", 0), ("fy", 1)):
            values = np.asarray(_backend.to_numpy(self._params[..., index]))
            bad = ~(values > 0)
            if bad.any():
                where = tuple(int(i) for i in np.argwhere(bad)[0]) if values.ndim else ()
                at = f" at index {where}" if where else ""
                raise ValueError(f"{name} must be > 0; got {values[where]:g}{at}")
        return self

    def __getstate__(self):
        """Pickled and copied without its compiled kernels (made again on first use)."""
        state = super().__getstate__()
        attributes, slots = state if isinstance(state, tuple) else (state, {})
        return attributes, {**slots, "_kernel_cache": None}

    def with_params(self, params: Any) -> KannalaBrandtModel:
        return type(self)(params, skew=self._has_skew)

    @property
    def has_skew(self) -> bool:
        return self._has_skew

    @property
    def distortion(self):
        """``k1, k2, k3, k4``, shape (..., 4)."""
        return self._params[..., -4:]

    def _skew(self):
        if self._has_skew:
            return self._params[..., 4]
        return super()._skew()

    # The field of view ----------------------------------------------------------

    def _limits_numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta_max, theta_d(theta_max)) in float64 NumPy, shape ``self.shape``; cached.

        For every backend from the compiled ``kannala_brandt_limits``: the first root in
        (0, pi) of d theta_d / d theta (pi if none) from the eigenvalues of the companion
        matrix of the slope polynomial in 1 / theta^2, polished by Newton.
        """
        if self._limits_cache is None:
            k = np.ascontiguousarray(_backend.to_numpy(self.distortion), dtype=np.float64)
            theta_max = np.empty(k.shape[:-1])
            radius = np.empty(k.shape[:-1])
            _compiled.core("camera").kannala_brandt_limits(
                k.reshape(-1, 4), theta_max.reshape(-1), radius.reshape(-1)
            )
            self._limits_cache = (theta_max, radius)
        return self._limits_cache

    def _inverse_numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta_d(theta_max), the table of theta at radii uniform on [0, it]); cached."""
        if self._inverse_cache is None:
            theta_max, radius_max = self._limits_numpy()
            k = np.moveaxis(_backend.to_numpy(self.distortion).astype(np.float64), -1, 0)
            target = radius_max[..., None] * np.linspace(0.0, 1.0, _TABLE_SIZE)
            k = tuple(ki[..., None] for ki in k)
            hi = np.broadcast_to(theta_max[..., None], target.shape)
            theta = _invert_theta_d(_backend.numpy_xp, target, k, hi, np.minimum(target, hi))
            theta[..., -1] = theta_max  # theta_d(theta_max) is a double root there
            self._inverse_cache = (radius_max, theta)
        return self._inverse_cache

    @property
    def max_angle(self) -> np.ndarray:
        """Angle from the optical axis (radians, NumPy, shape (...)) where the view ends.

        The first root of ``d theta_d / d theta`` in (0, pi), or pi; points at
        this angle or beyond are outside the field of view. A bound computed
        once per model (float64), not differentiable.
        """
        return self._limits_numpy()[0].copy()

    @property
    def max_distorted_radius(self) -> np.ndarray:
        """``theta_d(max_angle)`` (NumPy, shape (...)): the distorted normalized radius
        (``|K^-1 px|``) from which on pixels cannot be unprojected."""
        return self._limits_numpy()[1].copy()

    def _as_params_array(self, value: np.ndarray, like):
        xp = _backend.namespace(like)
        device = like.device if _backend.is_torch(like) else None
        return _backend.convert(value, xp, like.dtype, device)

    def _as_index_array(self, value: np.ndarray, like):
        xp = _backend.namespace(like)
        if xp is _backend.numpy_xp:
            return value.astype(np.int64)
        # torch is optional (camgeo[torch]); a tensor argument means it is installed
        import torch

        return torch.as_tensor(value, dtype=torch.int64, device=like.device)

    def _limits(self, params):
        """theta_max, theta_d(theta_max) shaped (..., 1) to broadcast with (..., N)."""
        theta_max, radius = self._limits_numpy()
        shape = theta_max.shape + (1,)
        return (
            self._as_params_array(theta_max.reshape(shape), params),
            self._as_params_array(radius.reshape(shape), params),
        )

    def _split(self, params):
        fx, fy, cx, cy = (params[..., i] for i in range(4))
        skew = params[..., 4] if self._has_skew else None
        k1, k2, k3, k4 = (params[..., i] for i in range(-4, 0))
        return fx, fy, cx, cy, skew, (k1, k2, k3, k4)

    # The hooks: the compiled kernels (cpp/camera/kannala_brandt.h) serve float64 NumPy
    # calls on one set of intrinsics; the array-API path the rest, NumPy over blocks -------

    def _project(self, xp, points, params):
        kernel = self._kernel(xp, points)
        if kernel is not None:
            return _run(kernel.project, points, (2,))[0]
        return _blocked(xp, self._project_block, points, params, (1, 0))

    def _project_jacobians(self, xp, points, params):
        kernel = self._kernel(xp, points)
        if kernel is not None:
            shapes = ((2,), (2, 3), (2, self.num_params))
            return _run(kernel.project_jacobians, points, *shapes)[0]
        return _blocked(xp, self._project_jacobians_block, points, params, (1, 0, 2, 2))

    def _unproject(self, xp, pixels, params):
        kernel = self._kernel(xp, pixels)
        if kernel is not None:
            return _run(kernel.unproject, pixels, (3,))[0]
        return _blocked(xp, self._unproject_block, pixels, params, (1, 0))

    def _distort(self, xp, normalized, params):
        kernel = self._kernel(xp, normalized)
        if kernel is not None:
            return _run(kernel.distort, normalized, (2,))[0]
        return _blocked(xp, self._distort_block, normalized, params, (1, 0))

    def _undistort(self, xp, distorted, params):
        kernel = self._kernel(xp, distorted)
        if kernel is not None:
            return _run(kernel.undistort, distorted, (2,))[0]
        return _blocked(xp, self._undistort_block, distorted, params, (1, 0))

    def _kernel(self, xp, data):
        """The compiled kernels of this model (``camgeo._core.camera.KannalaBrandt``, made
        once) where they serve the call: float64 NumPy data and model, one set of
        intrinsics (the array-API path takes torch, float32 and batched models); else None."""
        params = self._params
        if (
            xp is not _backend.numpy_xp
            or data.dtype is not _FLOAT64
            or type(params) is not np.ndarray
            or params.dtype is not _FLOAT64
            or params.ndim != 1
        ):
            return None
        core = _compiled.fast_path("camera")
        if core is None:
            return None
        kernel = self._kernel_cache
        if kernel is None:
            theta_max, radius_max = self._limits_numpy()
            kernel = core.KannalaBrandt(
                np.ascontiguousarray(params),
                float(theta_max),
                float(radius_max),
                _MAX_NEWTON_STEPS,
                math.sqrt(float(np.finfo(np.float64).eps)),
                _TABLE_SIZE,
            )
            self._kernel_cache = kernel
        return kernel

    # The public maps: a float64 NumPy array on the kernels' model goes to them directly,
    # its shape checked here and its values by the kernel (which reports non-finite input);
    # anything else, and any input they refuse, takes CameraModel's checked path (and its
    # errors).

    def _direct(self, name, data, width, check_finite, *shapes):
        if (
            type(data) is not np.ndarray
            or data.dtype is not _FLOAT64
            or data.ndim < 2
            or data.shape[-1] != width
            or data.shape[-2] == 0
        ):
            return None
        kernel = self._kernel_cache
        if kernel is None or _compiled.fast_path("camera") is None:
            kernel = self._kernel(_backend.numpy_xp, data)
            if kernel is None:
                return None
        result, finite = _run(getattr(kernel, name), data, *shapes)
        return result if finite or not check_finite else None

    def project(self, points_cam: Any, *, check_finite: bool = True):
        result = self._direct("project", points_cam, 3, check_finite, (2,))
        if result is None:
            return super().project(points_cam, check_finite=check_finite)
        return result

    def project_with_jacobians(self, points_cam: Any, *, check_finite: bool = True):
        shapes = ((2,), (2, 3), (2, self.num_params))
        result = self._direct("project_jacobians", points_cam, 3, check_finite, *shapes)
        if result is None:
            return super().project_with_jacobians(points_cam, check_finite=check_finite)
        return result

    def unproject(self, pixels: Any, *, check_finite: bool = True):
        result = self._direct("unproject", pixels, 2, check_finite, (3,))
        if result is None:
            return super().unproject(pixels, check_finite=check_finite)
        return result

    def distort(self, normalized: Any, *, check_finite: bool = True):
        result = self._direct("distort", normalized, 2, check_finite, (2,))
        if result is None:
            return super().distort(normalized, check_finite=check_finite)
        return result

    def undistort(self, distorted: Any, *, check_finite: bool = True):
        result = self._direct("undistort", distorted, 2, check_finite, (2,))
        if result is None:
            return super().undistort(distorted, check_finite=check_finite)
        return result

    # Projection -------------------------------------------------------------------

    def _angles(self, xp, x, y, z, derivatives: bool):
        """theta / r, theta^2 and the pieces their derivatives need, safe at r = 0.

        Returns ``q = theta / r``, ``w = theta^2``, ``behind`` (true on the negative
        optical axis and at the camera centre, where theta is pi or undefined)
        and, with ``derivatives``, ``dq = dq / d(r^2)``, ``dw = dw / d(r^2)`` and
        ``rho2 = r^2 + z^2`` (set to 1 at the camera centre).
        """
        r2 = x * x + y * y
        z2 = z * z
        ones = xp.ones_like(r2)
        # Near the positive optical axis: series in u = t^2 = r^2 / z^2.
        small = (z > 0) & (r2 < _SERIES_T2 * z2)
        z_s = xp.where(small, z, ones)
        u = xp.where(small, r2, xp.zeros_like(r2)) / (z_s * z_s)
        a = 1 - u * (1 / 3 - u * (1 / 5 - u / 7))  # atan(t) / t
        # Elsewhere: the closed forms, on inputs kept away from r = 0.
        behind = (r2 == 0) & (z <= 0)
        r2_e = xp.where(small | (r2 == 0), ones, r2)
        r_e = xp.sqrt(r2_e)
        theta_e = xp.atan2(r_e, z)
        q_e = theta_e / r_e
        q = xp.where(small, a / z_s, q_e)
        w = xp.where(small, u * a * a, theta_e * theta_e)
        if not derivatives:
            return q, w, behind, None
        da = -1 / 3 + u * (2 / 5 - u * (3 / 7))  # d a / d u
        rho2_e = r2_e + z2
        dq = xp.where(small, da / (z_s * z_s * z_s), (z / rho2_e - q_e) / (2 * r2_e))
        dw = xp.where(small, (a * a + 2 * u * a * da) / (z_s * z_s), q_e * z / rho2_e)
        rho2 = r2 + z2
        rho2 = xp.where(rho2 > 0, rho2, ones)
        return q, w, behind, (dq, dw, rho2)

    def _distorted(self, xp, points, params, *, jacobians: bool):
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        fx, fy, cx, cy, skew, k = self._split(params)
        theta_max, _ = self._limits(params)
        q, w, behind, extra = self._angles(xp, x, y, z, jacobians)
        poly = _poly(w, *k)
        scale = q * poly  # theta_d / r
        xd, yd = scale * x, scale * y
        valid = (w < theta_max * theta_max) & ~behind
        if not jacobians:
            return xd, yd, valid, None
        # d scale / d(r^2) and d scale / dz (module docstring: scale = (theta/r) P(theta^2)).
        dq, dw, rho2 = extra
        scale_r2 = dq * poly + q * _poly_dw(w, *k) * dw
        scale_z = -_slope(w, *k) / rho2
        pieces = {"x": x, "y": y, "q": q, "w": w, "scale": scale}
        pieces.update(scale_r2=scale_r2, scale_z=scale_z)
        return xd, yd, valid, pieces

    def _project_block(self, xp, points, params):
        xd, yd, valid, _ = self._distorted(xp, points, params, jacobians=False)
        fx, fy, cx, cy, skew, _ = self._split(params)
        u = fx * xd + cx if skew is None else fx * xd + skew * yd + cx
        v = fy * yd + cy
        u, v = xp.broadcast_arrays(u, v)
        return xp.stack([u, v], axis=-1), xp.broadcast_to(valid, u.shape)

    def _project_jacobians_block(self, xp, points, params):
        xd, yd, valid, p = self._distorted(xp, points, params, jacobians=True)
        fx, fy, cx, cy, skew, _ = self._split(params)
        x, y, q, w, scale = p["x"], p["y"], p["q"], p["w"], p["scale"]
        u = fx * xd + cx if skew is None else fx * xd + skew * yd + cx
        v = fy * yd + cy
        u, v, xd, yd = xp.broadcast_arrays(u, v, xd, yd)
        shape = u.shape
        # Distorted coordinates with respect to the point.
        two_r2 = 2 * p["scale_r2"]
        dxd_dx = scale + two_r2 * x * x
        dxd_dy = two_r2 * x * y
        dyd_dy = scale + two_r2 * y * y
        dxd_dz = p["scale_z"] * x
        dyd_dz = p["scale_z"] * y
        du = [fx * dxd_dx, fx * dxd_dy, fx * dxd_dz]
        if skew is not None:
            du = [du[0] + skew * dxd_dy, du[1] + skew * dyd_dy, du[2] + skew * dyd_dz]
        dv = [fy * dxd_dy, fy * dyd_dy, fy * dyd_dz]
        entries = {(0, j): value for j, value in enumerate(du)}
        entries.update({(1, j): value for j, value in enumerate(dv)})
        d_points = _assemble(xp, shape + (2, 3), entries, u)
        # With respect to the parameters: d(xd, yd) / dk_i = q w^i (x, y).
        first = 5 if skew is not None else 4
        entries = {(0, 0): xd, (1, 1): yd, (0, 2): 1.0, (1, 3): 1.0}
        if skew is not None:
            entries[(0, 4)] = yd
        qw = q
        for i in range(4):
            qw = qw * w
            du_dk = fx * qw * x if skew is None else (fx * x + skew * y) * qw
            entries[(0, first + i)] = du_dk
            entries[(1, first + i)] = fy * qw * y
        d_params = _assemble(xp, shape + (2, self.num_params), entries, u)
        pixels = xp.stack([u, v], axis=-1)
        return pixels, xp.broadcast_to(valid, shape), d_points, d_params

    def _distort_block(self, xp, normalized, params):
        a, b = normalized[..., 0], normalized[..., 1]
        points = xp.stack([a, b, xp.ones_like(a)], axis=-1)
        xd, yd, valid, _ = self._distorted(xp, points, params, jacobians=False)
        xd, yd = xp.broadcast_arrays(xd, yd)
        return xp.stack([xd, yd], axis=-1), xp.broadcast_to(valid, xd.shape)

    # Unprojection -----------------------------------------------------------------

    def _initial_angle(self, xp, target, params):
        """A first guess of theta for distorted radii ``target`` (..., N): the inverse table
        of the model (see :func:`_inverse_tables`) interpolated linearly."""
        radius_max, table = self._inverse_numpy()
        count = table.shape[-1]
        step = (radius_max / (count - 1)).reshape(radius_max.shape + (1,))
        step = self._as_params_array(step, params)
        position = target / step
        index = xp.clip(xp.floor(position), 0, count - 2)
        fraction = position - index
        index = xp.astype(index, xp.int64)
        if table.shape[:-1]:
            offsets = np.arange(table[..., 0].size).reshape(table.shape[:-1] + (1,)) * count
            index = index + self._as_index_array(offsets, params)
        shape = index.shape
        flat_table = self._as_params_array(table.reshape(-1), params)
        flat_index = xp.reshape(index, (-1,))
        low = xp.reshape(xp.take(flat_table, flat_index), shape)
        high = xp.reshape(xp.take(flat_table, flat_index + 1), shape)
        return low + fraction * (high - low)

    def _solve_angle(self, xp, xd, yd, params):
        """theta^2 and m = theta / theta_d for distorted coordinates (xd, yd); valid mask.

        ``theta`` solves ``theta P(theta^2) = theta_d`` with ``theta_d = |(xd, yd)|``
        on ``[0, theta_max)``. Invalid points (``theta_d >= theta_d(theta_max)``)
        get the angle ``theta_max`` in their direction as a placeholder.
        """
        _, _, _, _, _, k = self._split(params)
        theta_max, radius_max = self._limits(params)
        rd2 = xd * xd + yd * yd
        # The iteration runs without gradients; one step with them follows.
        k0 = tuple(_stop_gradient(ki) for ki in k)
        radius = xp.sqrt(_stop_gradient(rd2))
        valid = radius < radius_max
        target = xp.minimum(radius, radius_max)
        hi = xp.broadcast_to(theta_max, target.shape)
        theta = self._initial_angle(xp, target, params)
        theta = _invert_theta_d(xp, target, k0, hi, theta, valid)
        # m = theta / theta_d = 1 / P(theta^2) at the root, with no division by theta_d;
        # the differentiable Newton step on g(m) = m P(m^2 rd2) - 1 brings in the
        # derivatives with respect to (xd, yd) and the k_i (and the last digits).
        m0 = 1 / _poly(theta * theta, *k0)
        w0 = m0 * m0 * rd2
        g = m0 * _poly(w0, *k) - 1
        slope = _slope(w0, *k)
        m = m0 - g / xp.where(slope > 0, slope, xp.ones_like(slope))
        # Placeholder for invalid points: the angle theta_max in their direction.
        radius_safe = xp.where(valid, xp.ones_like(radius), radius)
        m = xp.where(valid, m, theta_max / radius_safe)
        w = m * m * rd2
        return w, m, valid

    def _normalized_from_pixels(self, xp, pixels, params):
        fx, fy, cx, cy, skew, _ = self._split(params)
        yd = (pixels[..., 1] - cy) / fy
        if skew is None:
            xd = (pixels[..., 0] - cx) / fx
        else:
            xd = (pixels[..., 0] - cx - skew * yd) / fx
        return xp.broadcast_arrays(xd, yd)

    def _unproject_block(self, xp, pixels, params):
        xd, yd = self._normalized_from_pixels(xp, pixels, params)
        w, m, valid = self._solve_angle(xp, xd, yd, params)
        sinc, cos = _sinc_cos(xp, w)
        factor = sinc * m  # sin(theta) / theta_d
        rays = xp.stack([factor * xd, factor * yd, cos], axis=-1)
        return rays, valid

    def _undistort_block(self, xp, distorted, params):
        xd, yd = distorted[..., 0], distorted[..., 1]
        w, m, valid = self._solve_angle(xp, xd, yd, params)
        xd, yd, w, m = xp.broadcast_arrays(xd, yd, w, m)
        valid = valid & (w < (math.pi / 2) ** 2)
        # tan(theta) / theta_d; the placeholder of directions at 90 degrees or
        # more (not on the plane z = 1) is the distorted point itself.
        factor = xp.where(valid, _tanc(xp, xp.where(valid, w, xp.zeros_like(w))) * m, 1)
        return xp.stack([factor * xd, factor * yd], axis=-1), valid


# The public maps above only route the call: their documentation is CameraModel's.
for _name in ("project", "project_with_jacobians", "unproject", "distort", "undistort"):
    getattr(KannalaBrandtModel, _name).__doc__ = getattr(CameraModel, _name).__doc__
del _name

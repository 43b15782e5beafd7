"""One camera's intrinsics packed for the compiled whole-problem estimators.

``lens_spec(model)`` is ``(kind, params, extras)`` as ``camgeo::Lens`` takes them
(cpp/camera/lens.h: the pixel of a camera-frame point and its derivative, as the
model's ``project_with_jacobians`` computes them) for an unbatched NumPy float64
pinhole or Kannala-Brandt model; None for any other model, whose users take the
generic path through the model's own methods.
"""

from __future__ import annotations

import math

import numpy as np

from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel

__all__ = ["KANNALA_BRANDT", "PINHOLE", "lens_spec"]

#: ``camgeo::Lens::Kind`` values.
PINHOLE = 0
KANNALA_BRANDT = 1

# A model that is not served, cached as such (a falsy tuple).
_NOT_SERVED = ()


def lens_spec(model) -> tuple[int, np.ndarray, np.ndarray] | None:
    """``(kind, params, extras)`` of one float64 NumPy pinhole or Kannala-Brandt model, else None.

    Parameters
    ----------
    model : CameraModel
        Any camera model.

    Returns
    -------
    (kind, params, extras) or None
        ``kind``: :data:`PINHOLE` or :data:`KANNALA_BRANDT`. ``params`` (P,): the
        model's parameters. ``extras``: for a pinhole model (9,) = ``(num_distortion,
        has_skew, s_max, a, b, c, d, e, g)``, the valid disc ``x^2 + y^2 < s_max`` on
        the normalized plane (inf without distortion) and the tilt matrix's entries
        (zeros below 14 coefficients); for Kannala-Brandt (1,) = ``(max_angle,)``.
        Both arrays float64, C-contiguous and read-only. None for other model types
        (subclasses included), batched models and torch or float32 parameters.

    Notes
    -----
    Computed once per model and kept on it: a model's parameters are fixed once it
    is made (its valid disc and its compiled kernels are cached the same way).
    """
    kind = type(model)
    if kind is not PinholeModel and kind is not KannalaBrandtModel:
        return None
    spec = model._lens_spec
    if spec is None:
        spec = _pack(model)
        model._lens_spec = spec
    return spec or None


def _pack(model):
    params = model.params
    if type(params) is not np.ndarray or params.dtype != np.float64 or params.ndim != 1:
        return _NOT_SERVED
    params = _frozen(params)
    if type(model) is KannalaBrandtModel:
        theta_max = float(model._limits_numpy()[0])
        return KANNALA_BRANDT, params, _frozen(np.array([theta_max]))
    nd = model.num_distortion
    extras = np.zeros(9)
    extras[:3] = (nd, model.has_skew, float(model._get_limits().s_max[0]) if nd else math.inf)
    if nd == 14:
        # The entries as the projection computes them (NumPy's cos and sin, pinhole._Terms).
        tilt = model._terms(np, params[None, :]).tilt[:6]
        extras[3:] = [float(entry[0]) for entry in tilt]
    return PINHOLE, params, _frozen(extras)


def _frozen(array: np.ndarray) -> np.ndarray:
    copy = np.array(array, dtype=np.float64, order="C")
    copy.flags.writeable = False
    return copy

"""COLMAP's camera models where they coincide with camgeo's, and their parameter lists.

Seven of COLMAP's models (``src/colmap/sensor/models.h``) are camgeo models with some
parameters tied or zero: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV and
FULL_OPENCV are ``pinhole``, OPENCV_FISHEYE is ``kannala_brandt``. COLMAP puts the centre
of the top-left pixel at (0.5, 0.5), camgeo at (0, 0): ``cx_camgeo = cx_colmap - 0.5``
(and ``cy``), which the conversions here apply in both directions.

See docs/cameras.md, "COLMAP's camera models" (the table and the differences).
"""

from __future__ import annotations

from typing import Any

from camgeo import _backend
from camgeo._validation import as_float_arrays, check_choice, check_finite_params
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel

__all__ = ["COLMAP_MODELS", "COLMAP_MODEL_IDS", "model_from_colmap", "colmap_from_model"]

#: COLMAP model name -> its parameter names, in COLMAP's order; smallest first.
COLMAP_MODELS: dict[str, tuple[str, ...]] = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "OPENCV_FISHEYE": ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"),
    "FULL_OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
}

#: COLMAP's numeric model ids (``CameraModelId``, as in ``cameras.bin``).
COLMAP_MODEL_IDS: dict[str, int] = {
    "SIMPLE_PINHOLE": 0,
    "PINHOLE": 1,
    "SIMPLE_RADIAL": 2,
    "RADIAL": 3,
    "OPENCV": 4,
    "OPENCV_FISHEYE": 5,
    "FULL_OPENCV": 6,
}

# COLMAP's pixel (0, 0) is the corner of the top-left pixel, camgeo's its centre.
_HALF_PIXEL = 0.5

# The pinhole coefficients (OpenCV's order) each COLMAP model holds, by COLMAP name;
# the camgeo model has the first ``count`` of OpenCV's coefficients.
_PINHOLE_LAYOUT: dict[str, tuple[int, tuple[str, ...]]] = {
    "SIMPLE_PINHOLE": (0, ()),
    "PINHOLE": (0, ()),
    "SIMPLE_RADIAL": (4, ("k1",)),
    "RADIAL": (4, ("k1", "k2")),
    "OPENCV": (4, ("k1", "k2", "p1", "p2")),
    "FULL_OPENCV": (8, ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")),
}
_OPENCV_ORDER = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


def _check_name(name: Any) -> str:
    return check_choice("name", name, tuple(COLMAP_MODELS))


def model_from_colmap(name: str, params: Any) -> CameraModel:
    """The camgeo model of a COLMAP camera model and its parameter list.

    Parameters
    ----------
    name : str
        One of ``COLMAP_MODELS``: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL,
        RADIAL, OPENCV, OPENCV_FISHEYE, FULL_OPENCV.
    params : array_like, shape (..., P)
        COLMAP's parameters in COLMAP's order (``COLMAP_MODELS[name]``), with
        COLMAP's principal point (pixel centres at half-integers); focal
        lengths and principal point in pixels. Leading axes are batches.

    Returns
    -------
    CameraModel
        A :class:`PinholeModel` (0, 4 or 8 coefficients) or a
        :class:`KannalaBrandtModel`, with ``cx = cx_colmap - 0.5`` and
        ``cy = cy_colmap - 0.5``; in the backend and dtype of ``params``.

    Examples
    --------
    >>> model = model_from_colmap("SIMPLE_RADIAL", [500.0, 320.0, 240.0, -0.05])
    >>> model.param_names
    ('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2')
    >>> model.params.tolist()
    [500.0, 500.0, 319.5, 239.5, -0.05, 0.0, 0.0, 0.0]
    """
    name = _check_name(name)
    names = COLMAP_MODELS[name]
    xp, (params,), _ = as_float_arrays({"params": (params, "(..., P)")}, check_finite=False)
    if params.shape[-1] != len(names):
        raise ValueError(
            f"params must have {len(names)} values ({', '.join(names)}) for COLMAP's "
            f"{name}; got {params.shape[-1]}"
        )
    check_finite_params("", params, names, xp)
    values = {key: params[..., i] for i, key in enumerate(names)}
    if "f" in values:
        values["fx"] = values["fy"] = values["f"]
    if "k" in values:
        values["k1"] = values["k"]
    values["cx"] = values["cx"] - _HALF_PIXEL
    values["cy"] = values["cy"] - _HALF_PIXEL
    zero = xp.zeros_like(values["fx"])
    head = [values[key] for key in ("fx", "fy", "cx", "cy")]
    if name == "OPENCV_FISHEYE":
        columns = head + [values[key] for key in ("k1", "k2", "k3", "k4")]
        return KannalaBrandtModel(xp.stack(columns, axis=-1))
    count, _ = _PINHOLE_LAYOUT[name]
    columns = head + [values.get(key, zero) for key in _OPENCV_ORDER[:count]]
    return PinholeModel(xp.stack(columns, axis=-1), num_distortion=count)


def _values(model: CameraModel) -> dict[str, float]:
    """The unbatched model's parameters by name, as Python floats."""
    if model.shape:
        raise ValueError(
            f"model must be unbatched to make a COLMAP parameter list; got shape {model.shape}"
        )
    params = _backend.to_numpy(model.params).tolist()
    return dict(zip(model.param_names, (float(v) for v in params), strict=True))


def _obstacle(name: str, model: CameraModel, values: dict[str, float]) -> str | None:
    """Why COLMAP's ``name`` cannot represent ``model`` exactly, or None if it can."""
    kind = type(model).__name__
    if values.get("skew", 0.0) != 0.0:
        return f"COLMAP has no skew; the model has skew = {values['skew']:g}"
    if isinstance(model, KannalaBrandtModel):
        if name != "OPENCV_FISHEYE":
            return f"{name} is a perspective model and the model is a {kind} (OPENCV_FISHEYE)"
        return None
    if not isinstance(model, PinholeModel):
        return f"COLMAP's models do not include {kind}"
    if name == "OPENCV_FISHEYE":
        return f"OPENCV_FISHEYE is a fisheye model and the model is a {kind}"
    if "f" in COLMAP_MODELS[name] and values["fx"] != values["fy"]:
        fx, fy = values["fx"], values["fy"]
        return f"{name} has one focal length; the model has fx = {fx!r} != fy = {fy!r}"
    held = _PINHOLE_LAYOUT[name][1]
    for key in model.param_names[(5 if model.has_skew else 4) :]:
        if key not in held and values[key] != 0.0:
            return f"{name} has no {key}; the model has {key} = {values[key]:g}"
    return None


def colmap_from_model(model: CameraModel, name: str | None = None) -> tuple[str, list[float]]:
    """COLMAP's model name and parameter list for a camgeo model (unbatched).

    Parameters
    ----------
    model : CameraModel
        A :class:`PinholeModel` (no skew, no thin-prism or tilt terms) or a
        :class:`KannalaBrandtModel` (no skew).
    name : str, optional
        The COLMAP model to write. None chooses the smallest one that
        represents the model exactly (in the order of ``COLMAP_MODELS``: the
        first with the fewest parameters), e.g. SIMPLE_PINHOLE for a pinhole
        model with ``fx == fy`` and no distortion.

    Returns
    -------
    name : str
    params : list of float
        In COLMAP's order (``COLMAP_MODELS[name]``), with COLMAP's principal
        point ``cx_colmap = cx + 0.5``, ``cy_colmap = cy + 0.5``.

    Raises
    ------
    ValueError
        For an unknown ``name``, a batched model, or when ``name`` (or every
        COLMAP model, with ``name=None``) cannot represent the model exactly:
        the message says why, e.g. OPENCV for a model with ``k3 != 0`` or
        SIMPLE_PINHOLE for one with ``fx != fy``.

    Examples
    --------
    >>> from camgeo.camera.models.pinhole import PinholeModel
    >>> model = PinholeModel([600.0, 600.0, 319.5, 239.5, -0.1, 0.0, 0.0, 0.0])
    >>> colmap_from_model(model)
    ('SIMPLE_RADIAL', [600.0, 320.0, 240.0, -0.1])
    >>> colmap_from_model(model, "OPENCV")
    ('OPENCV', [600.0, 600.0, 320.0, 240.0, -0.1, 0.0, 0.0, 0.0])
    """
    if not isinstance(model, CameraModel):
        raise TypeError(f"model must be a CameraModel; got {type(model).__name__}")
    if name is not None:
        name = _check_name(name)
    values = _values(model)
    if name is None:
        reasons = {}
        for candidate in COLMAP_MODELS:
            reasons[candidate] = _obstacle(candidate, model, values)
            if reasons[candidate] is None:
                name = candidate
                break
        else:
            detail = "; ".join(f"{key}: {why}" for key, why in reasons.items())
            raise ValueError(f"model cannot be represented exactly by any COLMAP model ({detail})")
    else:
        reason = _obstacle(name, model, values)
        if reason is not None:
            raise ValueError(f"model cannot be represented exactly by COLMAP's {name}: {reason}")
    values["cx"] += _HALF_PIXEL
    values["cy"] += _HALF_PIXEL
    values["f"] = values["fx"]
    values["k"] = values.get("k1", 0.0)
    return name, [values.get(key, 0.0) for key in COLMAP_MODELS[name]]

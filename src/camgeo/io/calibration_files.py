"""Calibration files: a :class:`Camera` saved in OpenCV's FileStorage layout or in JSON.

The format follows the suffix: ``.yml``, ``.yaml`` and ``.xml`` are OpenCV's
FileStorage layout (what ``cv2.FileStorage`` and OpenCV's calibration samples write, so
each reads the other's files); ``.json`` is camgeo's layout (the model's registry name
and its named parameters). Doubles are written at full precision, so parameters survive
a round trip bit for bit. A malformed file is refused with its name and the field.

See docs/files.md, "Calibration files" (both layouts, field by field).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo.camera.camera import Camera, create_camera
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import DISTORTION_COUNTS, PinholeModel
from camgeo.camera.registry import MODELS, model_class
from camgeo.io.atomic import write_text_atomic
from camgeo.lie.se3 import Pose

__all__ = ["CalibrationFile", "save_camera", "load_camera", "CALIBRATION_SUFFIXES"]

#: Suffix -> format: ``"opencv"`` (FileStorage YAML or XML) or ``"json"`` (camgeo's layout).
CALIBRATION_SUFFIXES = {".yml": "opencv", ".yaml": "opencv", ".xml": "opencv", ".json": "json"}

_JSON_FORMAT = "camgeo.camera"
_JSON_VERSION = 1

# distortion_model values read as the pinhole model and as cv2.fisheye's model.
_PINHOLE_NAMES = ("pinhole", "plumb_bob", "rational_polynomial", "brown_conrady", "opencv")
_FISHEYE_NAMES = ("fisheye", "kannala_brandt", "equidistant")

# Fields of OpenCV's layout that save_camera writes; an ``extra`` key may not reuse them.
_OPENCV_FIELDS = (
    "image_width",
    "image_height",
    "distortion_model",
    "fisheye_model",
    "camera_matrix",
    "distortion_coefficients",
    "avg_reprojection_error",
    "per_view_reprojection_errors",
    "extrinsic_parameters",
    "cam_from_world_rotation",
    "cam_from_world_translation",
)
_JSON_FIELDS = (
    "format",
    "version",
    "model",
    "image_size",
    "params",
    "cam_from_world",
    "rms_px",
    "rms_per_view_px",
    "cams_from_target",
    "extra",
)


@dataclass
class CalibrationFile:
    """What :func:`load_camera` reads from a calibration file.

    Attributes
    ----------
    camera : Camera
        The camera: its model (NumPy float64 parameters), ``image_size`` and
        ``cam_from_world`` (the identity when the file has none).
    rms_px : float or None
        The overall RMS reprojection error in pixels (OpenCV's
        ``avg_reprojection_error``), when the file has one.
    rms_per_view_px : ndarray, shape (V,), or None
        Per-view RMS reprojection errors in pixels.
    cams_from_target : Pose or None
        Per-view poses, shape (V,), frames ``("cam", "target")``.
    extra : dict
        Every other field: strings, numbers, and (OpenCV layout) matrices as
        float64 arrays, or (JSON) any JSON value.
    path : Path
        The file read.
    """

    camera: Camera
    rms_px: float | None = None
    rms_per_view_px: np.ndarray | None = None
    cams_from_target: Pose | None = None
    extra: dict = field(default_factory=dict)
    path: Path | None = None


# Saving -------------------------------------------------------------------------------


def save_camera(
    path: str | os.PathLike,
    camera: Camera,
    *,
    rms_px: float | None = None,
    rms_per_view_px: Any = None,
    cams_from_target: Pose | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write a calibration file; the format follows the suffix (docs/files.md, "Calibration files").

    Parameters
    ----------
    path : str or os.PathLike
        ``.yml``, ``.yaml`` or ``.xml`` for OpenCV's FileStorage layout,
        ``.json`` for camgeo's. Written atomically: an existing file is
        replaced only once the whole new one is written.
    camera : Camera
        An unbatched camera. OpenCV's layout takes the ``"pinhole"`` model (0,
        4, 5, 8, 12 or 14 coefficients) and ``"kannala_brandt"`` (``cv2.fisheye``);
        JSON takes any registered model. A torch camera is written from its
        values.
    rms_px : float, optional
        The overall RMS reprojection error in pixels.
    rms_per_view_px : array_like, shape (V,), optional
        Per-view RMS errors in pixels.
    cams_from_target : Pose, optional
        Per-view poses, batch shape (V,) (``CalibrationResult.cams_from_target``).
    extra : mapping of str to value, optional
        More top-level fields: strings, ints, floats, bools and (OpenCV layout)
        numeric arrays of at most 2 axes; JSON takes any JSON value (arrays
        become lists). Keys may not reuse the layout's own fields.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        For an unknown suffix, a batched camera, a model the format cannot
        hold, or values that do not fit the layout.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from camgeo.camera import create_camera
    >>> camera = create_camera(fx=500.0, distortion=[-0.1, 0.01, 0.0, 0.0], image_size=(640, 480))
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     file = save_camera(pathlib.Path(folder) / "camera.yml", camera, rms_px=0.25)
    ...     loaded = load_camera(file)
    >>> loaded.camera.model.param_names, loaded.rms_px
    (('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2'), 0.25)
    """
    target = Path(os.fspath(path)) if isinstance(path, str | os.PathLike) else None
    if target is None:
        raise TypeError(f"path must be a str or os.PathLike; got {type(path).__name__}")
    kind = _format_of(target, "path")
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a Camera; got {type(camera).__name__}")
    if camera.shape:
        raise ValueError(f"camera must be unbatched; got shape {camera.shape}")
    if rms_px is not None:
        rms_px = _check_rms("rms_px", rms_px)
    per_view = None
    if rms_per_view_px is not None:
        per_view = np.asarray(_backend.to_numpy(rms_per_view_px), dtype=np.float64)
        if per_view.ndim != 1 or not np.all(np.isfinite(per_view)) or np.any(per_view < 0):
            raise ValueError(
                "rms_per_view_px must be a (V,) array of finite values >= 0; "
                f"got shape {per_view.shape}"
            )
    if cams_from_target is not None:
        if not isinstance(cams_from_target, Pose):
            raise TypeError(
                f"cams_from_target must be a Pose; got {type(cams_from_target).__name__}"
            )
        if len(cams_from_target.shape) != 1:
            raise ValueError(
                f"cams_from_target must have batch shape (V,); got {cams_from_target.shape}"
            )
    extra = {} if extra is None else dict(extra)
    reserved = _OPENCV_FIELDS if kind == "opencv" else _JSON_FIELDS
    for key in extra:
        if not isinstance(key, str) or not key:
            raise TypeError(f"extra keys must be non-empty strings; got {key!r}")
        if key in reserved:
            raise ValueError(f"extra must not reuse the layout's field {key!r}")
    if kind == "opencv":
        text = _opencv_text(target, camera, rms_px, per_view, cams_from_target, extra)
    else:
        text = _json_text(camera, rms_px, per_view, cams_from_target, extra)
    write_text_atomic(target, text)
    return target


def _format_of(path: Path, name: str) -> str:
    kind = CALIBRATION_SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise ValueError(
            f"{name} must end in one of {', '.join(CALIBRATION_SUFFIXES)}; got {os.fspath(path)!r}"
        )
    return kind


def _check_rms(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number; got {type(value).__name__}") from None
    if not math.isfinite(number) or number < 0:
        raise ValueError(f"{name} must be finite and >= 0; got {number:g}")
    return number


def _numpy(value: Any) -> np.ndarray:
    return np.asarray(_backend.to_numpy(value), dtype=np.float64)


def _opencv_parts(camera: Camera) -> tuple[str, np.ndarray, np.ndarray]:
    """(model name, K (3, 3), dist (N,)) of a pinhole or Kannala-Brandt camera."""
    model = camera.model
    if not isinstance(model, PinholeModel | KannalaBrandtModel):
        raise ValueError(
            "camera must have a 'pinhole' or 'kannala_brandt' model for OpenCV's layout "
            f"(any model goes to .json); got {model.name!r}"
        )
    name = "fisheye" if isinstance(model, KannalaBrandtModel) else "pinhole"
    return name, _numpy(model.K).copy(), _numpy(model.distortion).reshape(-1).copy()


def _is_identity(pose: Pose) -> bool:
    return bool(
        np.array_equal(_numpy(pose.rotation), np.eye(3)) and not np.any(_numpy(pose.translation))
    )


def _opencv_text(target, camera, rms_px, per_view, cams_from_target, extra) -> str:
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    name, K, dist = _opencv_parts(camera)
    xml = target.suffix.lower() == ".xml"
    layout = cv2.FILE_STORAGE_FORMAT_XML if xml else cv2.FILE_STORAGE_FORMAT_YAML_1_0
    flags = cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | layout
    storage = cv2.FileStorage(".xml" if xml else ".yml", flags)
    if camera.image_size is not None:
        storage.write("image_width", int(camera.image_size[0]))
        storage.write("image_height", int(camera.image_size[1]))
    storage.write("distortion_model", name)
    storage.write("fisheye_model", int(name == "fisheye"))
    storage.write("camera_matrix", K)
    # OpenCV writes its coefficients as a row (1 x N); an empty vector is a 0 x 0 matrix.
    storage.write("distortion_coefficients", dist.reshape(1, -1) if dist.size else np.zeros((0, 0)))
    if rms_px is not None:
        storage.write("avg_reprojection_error", float(rms_px))
    if per_view is not None:
        storage.write("per_view_reprojection_errors", per_view.reshape(-1, 1))
    if cams_from_target is not None:
        rvecs, tvecs = cams_from_target.to_rvec_tvec()
        storage.write(
            "extrinsic_parameters", np.concatenate([_numpy(rvecs), _numpy(tvecs)], axis=-1)
        )
    if not _is_identity(camera.cam_from_world):
        storage.write("cam_from_world_rotation", _numpy(camera.cam_from_world.rotation))
        storage.write(
            "cam_from_world_translation", _numpy(camera.cam_from_world.translation).reshape(3, 1)
        )
    for key, value in extra.items():
        _write_extra(storage, key, value)
    return storage.releaseAndGetString()


def _write_extra(storage, key: str, value: Any) -> None:
    if isinstance(value, str):
        storage.write(key, value)
    elif isinstance(value, bool | np.bool_):
        storage.write(key, int(value))
    elif isinstance(value, int | np.integer):
        storage.write(key, int(value))
    elif isinstance(value, float | np.floating):
        storage.write(key, float(value))
    else:
        try:
            array = np.asarray(_backend.to_numpy(value), dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(
                f"extra[{key!r}] must be a str, a number or a numeric array; "
                f"got {type(value).__name__}"
            ) from None
        if array.ndim > 2:
            raise ValueError(f"extra[{key!r}] must have at most 2 axes; got shape {array.shape}")
        storage.write(key, array.reshape(1, -1) if array.ndim < 2 else array)


def _pose_json(rotation: np.ndarray, translation: np.ndarray) -> dict:
    return {"rotation": rotation.tolist(), "translation": translation.tolist()}


def _json_value(key: str, value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray) or _backend.is_torch(value):
        return np.asarray(_backend.to_numpy(value)).tolist()
    return value


def _json_text(camera, rms_px, per_view, cams_from_target, extra) -> str:
    model = camera.model
    params = _numpy(model.params).reshape(-1)
    document: dict[str, Any] = {
        "format": _JSON_FORMAT,
        "version": _JSON_VERSION,
        "model": model.name,
        "image_size": None if camera.image_size is None else list(camera.image_size),
        "params": {n: float(v) for n, v in zip(model.param_names, params, strict=True)},
    }
    if not _is_identity(camera.cam_from_world):
        pose = camera.cam_from_world
        document["cam_from_world"] = _pose_json(_numpy(pose.rotation), _numpy(pose.translation))
    if rms_px is not None:
        document["rms_px"] = rms_px
    if per_view is not None:
        document["rms_per_view_px"] = per_view.tolist()
    if cams_from_target is not None:
        rotations = _numpy(cams_from_target.rotation)
        translations = _numpy(cams_from_target.translation)
        document["cams_from_target"] = [
            _pose_json(r, t) for r, t in zip(rotations, translations, strict=True)
        ]
    if extra:
        document["extra"] = {key: _json_value(key, value) for key, value in extra.items()}
    try:
        return json.dumps(document, indent=2, allow_nan=False) + "\n"
    except (TypeError, ValueError) as error:
        raise ValueError(f"extra must hold JSON values (no NaN or infinity): {error}") from None


# Loading ------------------------------------------------------------------------------


def load_camera(path: str | os.PathLike) -> CalibrationFile:
    """Read a calibration file written by :func:`save_camera`, OpenCV or its samples.

    Parameters
    ----------
    path : str or os.PathLike
        ``.yml``, ``.yaml``, ``.xml`` (OpenCV's FileStorage layout) or ``.json``
        (camgeo's layout; a FileStorage JSON file with a ``camera_matrix`` is
        read as OpenCV's layout).

    Returns
    -------
    CalibrationFile
        The camera (NumPy float64) and the file's other fields.

    Raises
    ------
    ValueError
        If the file cannot be parsed, or a field is missing or malformed (a
        matrix of the wrong shape, a non-numeric value, a focal length <= 0,
        a coefficient count that no model has, an unknown model name or
        parameter), or the camera fails :func:`camgeo.create_camera`'s checks
        (a principal point outside the image): the message starts with the
        file's name and names the field.
    FileNotFoundError
        If the file does not exist.

    Examples
    --------
    >>> from camgeo.testing import data_path
    >>> file = data_path("opencv-charuco", "tutorial_camera_charuco.yml")
    >>> if file.exists():
    ...     loaded = load_camera(file)
    ...     print(loaded.camera.image_size, loaded.camera.model.num_params)
    ... else:
    ...     print((640, 480), 9)
    (640, 480) 9
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike; got {type(path).__name__}")
    source = Path(os.fspath(path))
    kind = _format_of(source, "path")
    label = os.fspath(path)
    try:
        text = source.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{label}: not a text file (not UTF-8)") from None
    if kind == "json":
        try:
            document = json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"{label}: not valid JSON ({error})") from None
        if isinstance(document, dict) and "format" not in document and "camera_matrix" in document:
            result = _read_opencv(label, text)
        else:
            result = _read_json(label, document)
    else:
        result = _read_opencv(label, text)
    result.path = source
    return result


class _Fields:
    """Reads and checks the fields of one file, naming the file in every error."""

    def __init__(self, label: str):
        self.label = label

    def fail(self, field_name: str, message: str) -> ValueError:
        return ValueError(f"{self.label}: {field_name} {message}")


def _shape_text(shape) -> str:
    return "x".join(str(n) for n in shape) if len(shape) else "a scalar"


def _finite(fields: _Fields, name: str, array: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(array)):
        raise fields.fail(name, "must hold finite values; got NaN or infinity")
    return array


def _build_camera(fields: _Fields, name: str, values: dict, image_size, pose) -> Camera:
    """The camera of ``values`` (parameter name -> float) for model ``name``."""
    if name not in MODELS:
        raise fields.fail("model", f"must be one of {', '.join(sorted(MODELS))}; got {name!r}")
    cls = model_class(name)
    names = tuple(values)
    skew = "skew" in names
    if cls is PinholeModel:
        known = PinholeModel.param_names_for(max(DISTORTION_COUNTS), skew=True)
        required = PinholeModel.param_names_for(0, skew=skew)
    elif cls is KannalaBrandtModel:
        known = KannalaBrandtModel.param_names_for(skew=True)
        required = KannalaBrandtModel.param_names_for(skew=skew)
    else:
        known = required = cls.param_names_for()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise fields.fail(
            f"params.{unknown[0]}",
            f"is not a parameter of the {name!r} model (its parameters: {', '.join(known)})",
        )
    missing = [n for n in required if n not in values]
    if missing:
        raise fields.fail(
            f"params.{missing[0]}",
            f"is missing (the {name!r} model needs {', '.join(required)})",
        )
    for focal in ("fx", "fy"):
        if focal in values and not values[focal] > 0:
            raise fields.fail(focal, f"must be > 0; got {values[focal]:g}")
    if cls is PinholeModel:
        count = len(names) - (5 if skew else 4)
        if count not in DISTORTION_COUNTS:
            raise fields.fail(
                "params", f"must hold 0, 4, 5, 8, 12 or 14 distortion coefficients; got {count}"
            )
        expected = PinholeModel.param_names_for(count, skew=skew)
    elif cls is KannalaBrandtModel:
        expected = KannalaBrandtModel.param_names_for(skew=skew)
    else:
        expected = cls.param_names_for()
    if names != expected:
        raise fields.fail(
            "params",
            f"must be {', '.join(expected)} for the {name!r} model; got {', '.join(names)}",
        )
    params = np.array([values[n] for n in names], dtype=np.float64)
    if cls is PinholeModel:
        model: CameraModel = PinholeModel(params, num_distortion=count, skew=skew)
    elif cls is KannalaBrandtModel:
        model = KannalaBrandtModel(params, skew=skew)
    else:
        model = cls(params)
    try:  # the checks of create_camera, so that a file holds no camera it would refuse
        return create_camera(model, image_size=image_size, cam_from_world=pose)
    except ValueError as error:
        raise ValueError(f"{fields.label}: {error}") from None


def _image_size(fields: _Fields, width: Any, height: Any, names=("image_width", "image_height")):
    size = []
    for field_name, value in zip(names, (width, height), strict=True):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise fields.fail(field_name, f"must be a positive integer; got {value!r}")
        size.append(int(value))
    return tuple(size)


def _rotation(fields: _Fields, name: str, rotation: np.ndarray) -> np.ndarray:
    if rotation.shape[-2:] != (3, 3):
        raise fields.fail(name, f"must be a 3x3 matrix; got {_shape_text(rotation.shape)}")
    _finite(fields, name, rotation)
    gram = np.swapaxes(rotation, -1, -2) @ rotation
    if not np.allclose(gram, np.eye(3), atol=1e-6) or np.any(np.linalg.det(rotation) <= 0):
        raise fields.fail(name, "must be a rotation matrix (orthonormal, det +1)")
    return rotation


# OpenCV's layout -------------------------------------------------------------------------


def _matrix_problem(rows, cols, data) -> str:
    """Why OpenCV could not read an ``!!opencv-matrix`` node (its rows, cols and data nodes)."""
    if not (rows.isInt() and cols.isInt()):
        return "must be a numeric matrix; its rows and cols must be integers"
    if not data.isSeq():
        return "must be a numeric matrix; its data must be a sequence of numbers"
    values = [data.at(i) for i in range(data.size())]
    if not all(v.isInt() or v.isReal() for v in values):
        return "must be a numeric matrix; its data hold a non-numeric value"
    expected = int(rows.real()) * int(cols.real())
    if len(values) != expected:
        return (
            f"must be a numeric matrix; rows x cols = {int(rows.real())}x{int(cols.real())} "
            f"needs {expected} values but its data hold {len(values)}"
        )
    return "must be a numeric matrix; its dt or data are malformed"


class _OpenCVNodes:
    """The top-level nodes of an OpenCV FileStorage file, read as matrices and numbers.

    Every error names the file and the field, through :class:`_Fields`.
    """

    def __init__(self, label: str, text: str):
        # OpenCV loads on first use: it costs about 50 ms to import
        import cv2

        self.fields = _Fields(label)
        try:
            storage = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        except (cv2.error, SystemError) as error:
            detail = str(error.__cause__ or error).strip().splitlines()[-1]
            raise ValueError(
                f"{label}: not a readable OpenCV FileStorage file ({detail})"
            ) from None
        if not storage.isOpened():
            raise ValueError(f"{label}: not a readable OpenCV FileStorage file")
        try:
            root = storage.root(0)
            keys = tuple(root.keys()) if root.isMap() else ()
        except cv2.error:
            keys = ()
        if not keys:
            raise ValueError(f"{label}: empty OpenCV FileStorage file (no fields)")
        self._storage = storage  # the nodes are views into it: it must outlive them
        self.keys = keys
        self.nodes = {key: root.getNode(key) for key in keys}

    def fail(self, field_name: str, message: str) -> ValueError:
        return self.fields.fail(field_name, message)

    def matrix(self, name: str, *, required: bool) -> np.ndarray | None:
        """Field ``name`` as a 2-D float64 array (a number is 1x1, a sequence 1xN)."""
        node = self.nodes.get(name)
        if node is None:
            if required:
                raise self.fail(name, "is missing")
            return None
        if node.isInt() or node.isReal():
            return np.array([[node.real()]])
        if node.isSeq():
            values = [node.at(i) for i in range(node.size())]
            if not all(v.isInt() or v.isReal() for v in values):
                raise self.fail(name, "must be a numeric matrix; got a non-numeric sequence")
            return np.array([[v.real() for v in values]]).reshape(1, -1)
        if node.isMap():
            return self._opencv_matrix(name, node)
        kind = "a string" if node.isString() else "not a matrix"
        raise self.fail(name, f"must be a numeric matrix; got {kind}")

    def _opencv_matrix(self, name: str, node) -> np.ndarray:
        """An ``!!opencv-matrix`` node as a 2-D float64 array."""
        # OpenCV loads on first use (the constructor imported it already)
        import cv2

        try:
            value = node.mat()
        except cv2.error:
            value = None
        if value is None:
            # OpenCV reads an empty matrix (rows or cols 0, data []) as None.
            rows, cols, data = (node.getNode(k) for k in ("rows", "cols", "data"))
            empty = (
                rows.isInt()
                and cols.isInt()
                and 0 in (rows.real(), cols.real())
                and (data.isNone() or (data.isSeq() and data.size() == 0))
            )
            if not empty:
                raise self.fail(name, _matrix_problem(rows, cols, data))
            return np.zeros((0, 0))
        value = np.asarray(value, dtype=np.float64)
        return value if value.ndim == 2 else value.reshape(value.shape[0], -1)

    def integer(self, name: str) -> Any:
        """Field ``name`` as an int, or what it holds instead (for the error), or None."""
        node = self.nodes.get(name)
        if node is None:
            return None
        if node.isInt():
            return int(node.real())
        if node.isString():
            return node.string()
        return node.real() if node.isReal() else "a matrix or sequence"

    def number(self, name: str) -> float | None:
        """Field ``name`` as a float, or None if absent."""
        node = self.nodes.get(name)
        if node is None:
            return None
        if not (node.isInt() or node.isReal()):
            raise self.fail(name, "must be a number")
        return float(node.real())

    def scalar(self, key: str) -> Any:
        """Field ``key`` as a str, int, float or matrix; None for what is none of these."""
        node = self.nodes[key]
        if node.isString():
            return node.string()
        if node.isInt():
            return int(node.real())
        if node.isReal():
            return float(node.real())
        try:
            return self.matrix(key, required=True)
        except ValueError:
            return None  # a nested map or a mixed sequence: kept as present


def _read_opencv(label: str, text: str) -> CalibrationFile:
    reader = _OpenCVNodes(label, text)
    model_name = _opencv_model_name(reader)
    values = _opencv_params(reader, model_name)
    image_size = _opencv_image_size(reader)
    pose = _opencv_pose(reader)
    camera = _build_camera(reader.fields, model_name, values, image_size, pose)
    rms, per_view, poses = _opencv_views(reader)
    extra = {key: reader.scalar(key) for key in reader.keys if key not in _OPENCV_FIELDS}
    return CalibrationFile(camera, rms, per_view, poses, extra)


def _opencv_model_name(reader: _OpenCVNodes) -> str:
    """The model: distortion_model (a name) and fisheye_model (OpenCV's tutorial marker)."""
    model_name = None
    node = reader.nodes.get("distortion_model")
    if node is not None:
        given = node.string() if node.isString() else None
        if given is not None and given.lower() in _PINHOLE_NAMES:
            model_name = "pinhole"
        elif given is not None and given.lower() in _FISHEYE_NAMES:
            model_name = "kannala_brandt"
        else:
            raise reader.fail(
                "distortion_model",
                f"must be one of {', '.join(_PINHOLE_NAMES + _FISHEYE_NAMES)}; "
                f"got {given if given is not None else 'a non-string value'!r}",
            )
    marker = reader.integer("fisheye_model")
    if marker is not None:
        if marker not in (0, 1) or isinstance(marker, str | float):
            raise reader.fail("fisheye_model", f"must be 0 or 1; got {marker!r}")
        from_marker = "kannala_brandt" if marker == 1 else "pinhole"
        if model_name is not None and model_name != from_marker:
            raise reader.fail(
                "fisheye_model", f"is {marker} but distortion_model says {model_name!r}"
            )
        model_name = from_marker
    return model_name or "pinhole"


def _opencv_params(reader: _OpenCVNodes, model_name: str) -> dict:
    """The model's parameters (name -> float) from camera_matrix and distortion_coefficients."""
    fields = reader.fields
    K = reader.matrix("camera_matrix", required=True)
    if K.shape != (3, 3):
        raise fields.fail("camera_matrix", f"must be a 3x3 matrix; got {_shape_text(K.shape)}")
    _finite(fields, "camera_matrix", K)
    if K[1, 0] != 0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
        raise fields.fail(
            "camera_matrix",
            f"must have the form [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]; got rows "
            f"{K[1].tolist()} and {K[2].tolist()}",
        )
    dist = reader.matrix("distortion_coefficients", required=model_name == "kannala_brandt")
    if dist is None:
        dist = np.zeros((0, 0))
    if dist.size and 1 not in dist.shape:
        raise fields.fail(
            "distortion_coefficients", f"must be a 1xN or Nx1 matrix; got {_shape_text(dist.shape)}"
        )
    dist = _finite(fields, "distortion_coefficients", dist.reshape(-1))
    counts = (4,) if model_name == "kannala_brandt" else DISTORTION_COUNTS
    if dist.size not in counts:
        expected = ", ".join(str(c) for c in counts)
        raise fields.fail(
            "distortion_coefficients",
            f"must hold {expected} coefficients for the {model_name!r} model; got {dist.size}",
        )
    if model_name == "kannala_brandt":
        names = KannalaBrandtModel.param_names_for(skew=K[0, 1] != 0)
    else:
        names = PinholeModel.param_names_for(dist.size, skew=K[0, 1] != 0)
    head = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]] + ([K[0, 1]] if K[0, 1] != 0 else [])
    values = dict(zip(names, [float(v) for v in head] + dist.tolist(), strict=True))
    for focal, field_name in (("fx", "camera_matrix[0, 0]"), ("fy", "camera_matrix[1, 1]")):
        if not values[focal] > 0:
            raise fields.fail(field_name, f"({focal}) must be > 0; got {values[focal]:g}")
    return values


def _opencv_image_size(reader: _OpenCVNodes) -> tuple[int, int] | None:
    width, height = reader.integer("image_width"), reader.integer("image_height")
    if (width is None) != (height is None):
        missing = "image_height" if height is None else "image_width"
        raise reader.fail(missing, "is missing (image_width and image_height go together)")
    return None if width is None else _image_size(reader.fields, width, height)


def _opencv_pose(reader: _OpenCVNodes) -> Pose | None:
    """cam_from_world from cam_from_world_rotation and cam_from_world_translation, if given."""
    rotation = reader.matrix("cam_from_world_rotation", required=False)
    translation = reader.matrix(
        "cam_from_world_translation", required="cam_from_world_rotation" in reader.nodes
    )
    if rotation is None and translation is None:
        return None
    if rotation is None:
        raise reader.fail("cam_from_world_rotation", "is missing")
    rotation = _rotation(reader.fields, "cam_from_world_rotation", rotation)
    if translation.size != 3:
        raise reader.fail(
            "cam_from_world_translation",
            f"must be a 3x1 matrix; got {_shape_text(translation.shape)}",
        )
    translation = _finite(reader.fields, "cam_from_world_translation", translation.reshape(3))
    return Pose(rotation, translation, assume_valid=True)


def _opencv_views(reader: _OpenCVNodes):
    """rms_px, the per-view errors and the per-view cams_from_target (each None if absent)."""
    fields = reader.fields
    rms = reader.number("avg_reprojection_error")
    if rms is not None and not (math.isfinite(rms) and rms >= 0):
        raise fields.fail("avg_reprojection_error", f"must be finite and >= 0; got {rms:g}")
    per_view = reader.matrix("per_view_reprojection_errors", required=False)
    if per_view is not None:
        if per_view.size and 1 not in per_view.shape:
            raise fields.fail(
                "per_view_reprojection_errors",
                f"must be a Vx1 matrix; got {_shape_text(per_view.shape)}",
            )
        per_view = _finite(fields, "per_view_reprojection_errors", per_view.reshape(-1))
    poses = None
    extrinsics = reader.matrix("extrinsic_parameters", required=False)
    if extrinsics is not None:
        if extrinsics.ndim != 2 or extrinsics.shape[1] != 6:
            raise fields.fail(
                "extrinsic_parameters",
                f"must be a Vx6 matrix (rvec | tvec per view); got {_shape_text(extrinsics.shape)}",
            )
        _finite(fields, "extrinsic_parameters", extrinsics)
        poses = Pose.from_rvec_tvec(extrinsics[:, :3], extrinsics[:, 3:], frames=("cam", "target"))
        if per_view is not None and per_view.size != extrinsics.shape[0]:
            raise fields.fail(
                "per_view_reprojection_errors",
                f"must have one value per view of extrinsic_parameters "
                f"({extrinsics.shape[0]}); got {per_view.size}",
            )
    return rms, per_view, poses


# camgeo's JSON layout ------------------------------------------------------------------


def _json_number(fields: _Fields, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fields.fail(name, f"must be a number; got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise fields.fail(name, f"must be finite; got {value!r}")
    return number


def _json_array(fields: _Fields, name: str, value: Any, shape: tuple) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise fields.fail(name, f"must be a numeric array of shape {shape}") from None
    if isinstance(value, bool) or array.dtype == object:
        raise fields.fail(name, f"must be a numeric array of shape {shape}")
    flat = np.array(value, dtype=object).reshape(-1) if array.size else []
    if any(isinstance(v, bool) for v in flat):
        raise fields.fail(name, f"must be a numeric array of shape {shape}; got a bool")
    if len(array.shape) != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    ):
        wanted = "x".join("N" if s is None else str(s) for s in shape)
        raise fields.fail(name, f"must have shape {wanted}; got {_shape_text(array.shape)}")
    return _finite(fields, name, array)


def _json_pose(fields: _Fields, name: str, value: Any, frames=None) -> Pose:
    if not isinstance(value, dict) or set(value) != {"rotation", "translation"}:
        raise fields.fail(name, "must be an object with 'rotation' (3x3) and 'translation' (3)")
    rotation = _json_array(fields, f"{name}.rotation", value["rotation"], (3, 3))
    rotation = _rotation(fields, f"{name}.rotation", rotation)
    translation = _json_array(fields, f"{name}.translation", value["translation"], (3,))
    return Pose(rotation, translation, frames=frames, assume_valid=True)


def _read_json(label: str, document: Any) -> CalibrationFile:
    fields = _Fields(label)
    if not isinstance(document, dict):
        raise ValueError(f"{label}: must hold a JSON object; got {type(document).__name__}")
    if document.get("format") != _JSON_FORMAT:
        raise fields.fail("format", f"must be {_JSON_FORMAT!r}; got {document.get('format')!r}")
    version = document.get("version", _JSON_VERSION)
    if version != _JSON_VERSION or isinstance(version, bool):
        raise fields.fail("version", f"must be {_JSON_VERSION}; got {version!r}")
    unknown = [key for key in document if key not in _JSON_FIELDS]
    if unknown:
        raise fields.fail(unknown[0], f"is not a field of the layout ({', '.join(_JSON_FIELDS)})")
    if "model" not in document:
        raise fields.fail("model", "is missing")
    name = document["model"]
    if not isinstance(name, str):
        raise fields.fail("model", f"must be a model name (a string); got {name!r}")
    if "params" not in document:
        raise fields.fail("params", "is missing")
    params = document["params"]
    if not isinstance(params, dict) or not params:
        raise fields.fail("params", "must be an object of parameter name -> number")
    values = {key: _json_number(fields, f"params.{key}", v) for key, v in params.items()}
    size = document.get("image_size")
    image_size = None
    if size is not None:
        if not isinstance(size, list) or len(size) != 2:
            raise fields.fail("image_size", f"must be [width, height]; got {size!r}")
        image_size = _image_size(fields, *size, names=("image_size[0]", "image_size[1]"))
    pose = None
    if document.get("cam_from_world") is not None:
        pose = _json_pose(fields, "cam_from_world", document["cam_from_world"])
    camera = _build_camera(fields, name, values, image_size, pose)
    rms = None
    if document.get("rms_px") is not None:
        rms = _json_number(fields, "rms_px", document["rms_px"])
        if rms < 0:
            raise fields.fail("rms_px", f"must be >= 0; got {rms:g}")
    per_view = None
    if document.get("rms_per_view_px") is not None:
        per_view = _json_array(fields, "rms_per_view_px", document["rms_per_view_px"], (None,))
    poses = None
    if document.get("cams_from_target") is not None:
        entries = document["cams_from_target"]
        if not isinstance(entries, list) or not entries:
            raise fields.fail("cams_from_target", "must be a non-empty list of poses")
        parsed = [_json_pose(fields, f"cams_from_target[{i}]", e) for i, e in enumerate(entries)]
        poses = Pose(
            np.stack([_numpy(p.rotation) for p in parsed]),
            np.stack([_numpy(p.translation) for p in parsed]),
            frames=("cam", "target"),
            assume_valid=True,
        )
    extra = document.get("extra") or {}
    if not isinstance(extra, dict):
        raise fields.fail("extra", f"must be an object; got {type(extra).__name__}")
    return CalibrationFile(camera, rms, per_view, poses, dict(extra))

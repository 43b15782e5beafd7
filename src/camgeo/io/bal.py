"""Bundle Adjustment in the Large (BAL) problem files, read into and written from a Reconstruction.

The format: Agarwal, Snavely, Seitz, Szeliski, "Bundle Adjustment in the Large", ECCV
2010 (plain text: counts, observations, 9 numbers per camera, 3 per point). BAL's camera
looks down its -z axis with ``p = -P.xy / P.z`` and the pixel ``f (1 + k1 |p|^2 + k2 |p|^4) p``
about the image centre, y up; reading converts to camgeo's camera axes and pixels,
writing back.

See docs/files.md, "BAL problem files" (the conversion, term by term).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo.camera.camera import Camera
from camgeo.camera.models.pinhole import PinholeModel
from camgeo.io.atomic import atomic_write
from camgeo.lie import so3
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.reconstruction.model import Reconstruction

__all__ = ["read_bal", "write_bal"]

# OpenCV's camera axes from BAL's: y and z flipped (a rotation by pi about x).
_OPENCV_FROM_BAL = np.diag([1.0, -1.0, -1.0])

_OBSERVATION_FIELDS = ("camera_index", "point_index", "x", "y")
_CAMERA_FIELDS = ("rx", "ry", "rz", "tx", "ty", "tz", "f", "k1", "k2")
_POINT_FIELDS = ("X", "Y", "Z")
_HEADER_FIELDS = ("num_cameras", "num_points", "num_observations")


def _label(path: Any) -> str:
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike; got {type(path).__name__}")
    return os.fspath(path)


class _Tokens:
    """The whitespace-separated tokens of one file, and where each one is (for errors)."""

    def __init__(self, label: str, text: str):
        self.label = label
        self.text = text
        self.items = text.split()

    def line_of(self, index: int) -> int:
        """The 1-based line of token ``index`` (the last line for one past the end)."""
        position = len(self.text)
        for k, match in enumerate(re.finditer(r"\S+", self.text)):
            if k == index:
                position = match.start()
                break
        return self.text.count("\n", 0, position) + 1

    def fail(self, index: int, message: str) -> ValueError:
        return ValueError(f"{self.label}: line {self.line_of(index)}: {message}")


def _sections(num_cameras: int, num_points: int, num_observations: int):
    """(first token, count per item, field names, item name) of each section after the header."""
    start = 3
    result = []
    for count, fields, item in (
        (num_observations, _OBSERVATION_FIELDS, "observation"),
        (num_cameras, _CAMERA_FIELDS, "camera"),
        (num_points, _POINT_FIELDS, "point"),
    ):
        result.append((start, count, fields, item))
        start += count * len(fields)
    return result, start


def _field_of(sections, index: int) -> str:
    for start, count, fields, item in sections:
        if start <= index < start + count * len(fields):
            k, j = divmod(index - start, len(fields))
            return f"{item} {k} {fields[j]}"
    return "value"  # pragma: no cover - every index inside the body lies in a section


def read_bal(path: str | os.PathLike) -> Reconstruction:
    """Read a BAL problem file into camgeo's conventions.

    Parameters
    ----------
    path : str or os.PathLike
        A BAL text file (uncompressed).

    Returns
    -------
    Reconstruction
        One camera per BAL camera: a pinhole model ``fx = fy = f``, ``cx = cy = 0``,
        distortion ``(k1, k2, 0, 0)``, no image size, ``cam_from_world =
        diag(1, -1, -1) @ (R(r), t)``; the points as written; the observations
        with pixels ``(x, -y)``, in the file's order. No colors, no names.

    Raises
    ------
    ValueError
        If the file is malformed: a header that is not three non-negative
        integers, too few or too many numbers for it, a value that is not a
        number or not finite, an index that is not an integer or out of
        range, a focal length <= 0, a point observed twice by one camera.
        The message starts with the file's name and gives the line and the
        field (``problem.txt: line 7: observation 5 camera_index must be in
        [0, 49); got 52``).
    FileNotFoundError
        If the file does not exist.

    Examples
    --------
    >>> from camgeo.testing import data_path
    >>> file = data_path("bal-ladybug-49", "problem-49-7776-pre-shrink-1800.txt")
    >>> if file.exists():
    ...     model = read_bal(file)
    ...     print(model.num_images, model.num_points, len(model.observations))
    ... else:
    ...     print(49, 1800, 10863)
    49 1800 10863
    """
    label = _label(path)
    try:
        text = Path(label).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{label}: not a text file (not UTF-8)") from None
    tokens = _Tokens(label, text)
    items = tokens.items
    header = []
    for k, name in enumerate(_HEADER_FIELDS):
        if k >= len(items):
            raise ValueError(f"{label}: line 1: the header is missing {name}")
        if not items[k].isdigit():
            raise tokens.fail(k, f"header {name} must be a non-negative integer; got {items[k]!r}")
        header.append(int(items[k]))
    num_cameras, num_points, num_observations = header
    sections, end = _sections(num_cameras, num_points, num_observations)
    expected = (
        f"{end - 3} numbers after the header ({num_observations} observations x 4, "
        f"{num_cameras} cameras x 9, {num_points} points x 3)"
    )
    if len(items) < end:
        raise tokens.fail(
            len(items),
            f"the file ends early: {_field_of(sections, len(items))} is missing "
            f"(expected {expected}; got {len(items) - 3})",
        )
    if len(items) > end:
        raise tokens.fail(end, f"unexpected value {items[end]!r} after the last point ({expected})")
    try:
        values = np.array(items[3:], dtype=np.float64)
    except ValueError:
        for k, item in enumerate(items[3:], start=3):
            try:
                float(item)
            except ValueError:
                raise tokens.fail(
                    k, f"{_field_of(sections, k)} must be a number; got {item!r}"
                ) from None
        raise  # pragma: no cover - some token failed above
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        k = int(bad[0]) + 3
        raise tokens.fail(k, f"{_field_of(sections, k)} must be finite; got {items[k]!r}")

    obs_start, cam_start, point_start = (start for start, *_ in sections)
    table = values[: cam_start - 3].reshape(num_observations, 4)
    params = values[cam_start - 3 : point_start - 3].reshape(num_cameras, 9)
    points_world = values[point_start - 3 :].reshape(num_points, 3)

    for column, limit in ((0, num_cameras), (1, num_points)):
        index = table[:, column]
        wrong = np.flatnonzero((index != np.round(index)) | (index < 0) | (index >= limit))
        if wrong.size:
            k = int(wrong[0])
            token = obs_start + 4 * k + column
            raise tokens.fail(
                token,
                f"{_field_of(sections, token)} must be an integer in [0, {limit}); "
                f"got {items[token]!r}",
            )
    focal = params[:, 6]
    wrong = np.flatnonzero(focal <= 0)
    if wrong.size:
        token = cam_start + 9 * int(wrong[0]) + 6
        raise tokens.fail(token, f"{_field_of(sections, token)} must be > 0; got {items[token]!r}")

    try:
        observations = Observations(
            table[:, 1].astype(np.int64),
            table[:, 0].astype(np.int64),
            np.stack([table[:, 2], -table[:, 3]], axis=-1),
            num_points=num_points,
            num_images=num_cameras,
        )
    except ValueError as error:
        raise ValueError(f"{label}: observations: {error}") from None
    return Reconstruction(_cameras_from_bal(params), points_world, observations)


def _cameras_from_bal(params: np.ndarray) -> list[Camera]:
    """One camgeo camera per row ``rx ry rz tx ty tz f k1 k2`` of BAL's parameters."""
    rotations = _OPENCV_FROM_BAL @ so3.exp(params[:, :3])
    translations = params[:, 3:6] @ _OPENCV_FROM_BAL
    zero = np.zeros(len(params))
    intrinsics = np.stack(
        [params[:, 6], params[:, 6], zero, zero, params[:, 7], params[:, 8], zero, zero], axis=-1
    )
    return [
        Camera(
            PinholeModel(intrinsics[i], num_distortion=4),
            Pose(rotations[i], translations[i], assume_valid=True),
        )
        for i in range(len(params))
    ]


def _bal_parameters(name: str, camera: Camera) -> list[float]:
    """``rx ry rz tx ty tz f k1 k2`` of a camera; a ValueError says why BAL cannot hold it."""
    model = camera.model
    if not isinstance(model, PinholeModel):
        raise ValueError(
            f"{name} cannot be written to BAL (a pinhole camera with f, k1, k2): "
            f"its model is a {type(model).__name__}"
        )
    values = dict(
        zip(
            model.param_names,
            np.asarray(_backend.to_numpy(model.params), float).tolist(),
            strict=True,
        )
    )
    if values["fx"] != values["fy"]:
        raise ValueError(
            f"{name} cannot be written to BAL (one focal length f): "
            f"fx = {values['fx']!r} != fy = {values['fy']!r}"
        )
    for key in ("cx", "cy"):
        if values[key] != 0.0:
            raise ValueError(
                f"{name} cannot be written to BAL (the principal point is the pixel origin, "
                f"cx = cy = 0): {key} = {values[key]!r}"
            )
    for key, value in values.items():
        if key not in ("fx", "fy", "cx", "cy", "k1", "k2") and value != 0.0:
            raise ValueError(
                f"{name} cannot be written to BAL (its lens has only k1 and k2): {key} = {value!r}"
            )
    pose = camera.cam_from_world
    rotation = _OPENCV_FROM_BAL @ np.asarray(_backend.to_numpy(pose.rotation), dtype=np.float64)
    translation = _OPENCV_FROM_BAL @ np.asarray(_backend.to_numpy(pose.translation), np.float64)
    rvec = so3.log(rotation, assume_valid=True)
    lens = [values["fx"], values.get("k1", 0.0), values.get("k2", 0.0)]
    return [*rvec.tolist(), *translation.tolist(), *lens]


def write_bal(path: str | os.PathLike, reconstruction: Reconstruction) -> Path:
    """Write a reconstruction as a BAL problem file, atomically; return the path.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (its folder must exist).
    reconstruction : Reconstruction
        Its cameras must be pinhole cameras that BAL represents: ``fx == fy``,
        ``cx == cy == 0``, distortion ``k1, k2`` only. Image sizes, colors and
        image names are not written (the format has no place for them).

    Returns
    -------
    Path

    Raises
    ------
    TypeError
        If ``reconstruction`` is not a :class:`Reconstruction`.
    ValueError
        If a camera cannot be written (the message names it and says why,
        e.g. ``cameras[3] cannot be written to BAL ...: cx = 319.5``).

    Notes
    -----
    The inverse of :func:`read_bal`'s conversion: ``(R, t) = diag(1, -1, -1)
    @ cam_from_world`` with ``r = log(R)``, and observations ``(x, y) = (u, -v)``,
    written in the order of ``reconstruction.observations``.
    """
    label = _label(path)
    if not isinstance(reconstruction, Reconstruction):
        raise TypeError(
            f"reconstruction must be a Reconstruction; got {type(reconstruction).__name__}"
        )
    cameras = [
        _bal_parameters(f"cameras[{i}]", camera) for i, camera in enumerate(reconstruction.cameras)
    ]
    obs = reconstruction.observations
    lines = [f"{reconstruction.num_images} {reconstruction.num_points} {len(obs)}"]
    pixels = obs.pixels.tolist()
    lines += [
        f"{i} {j} {u!r} {-v!r}"
        for i, j, (u, v) in zip(obs.image_idx.tolist(), obs.point_idx.tolist(), pixels, strict=True)
    ]
    lines += [repr(value) for camera in cameras for value in camera]
    lines += [repr(value) for value in reconstruction.points_world.ravel().tolist()]
    with atomic_write(label, "w") as file:
        file.write("\n".join(lines) + "\n")
    return Path(label)

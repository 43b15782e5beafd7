"""COLMAP's text model (``cameras.txt``, ``images.txt``, ``points3D.txt``) as a Reconstruction.

The layout is COLMAP's (``colmap/scene/reconstruction_io.cc``). ``QW QX QY QZ TX TY TZ``
are the image's ``cam_from_world`` (Hamilton ``wxyz``); COLMAP's camera axes are
OpenCV's; COLMAP's pixel centres are at +0.5, so keypoints and principal points move by
half a pixel on reading and back on writing.

See docs/files.md, "COLMAP's text model".
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo.camera.camera import Camera, create_camera
from camgeo.camera.colmap import COLMAP_MODELS, colmap_from_model, model_from_colmap
from camgeo.io.atomic import write_text_atomic
from camgeo.lie.se3 import Pose
from camgeo.observations import Observations
from camgeo.reconstruction.model import Reconstruction

__all__ = ["COLMAP_MODEL_FILES", "read_colmap_model", "write_colmap_model"]

#: The files of COLMAP's text model, in the order they are written.
COLMAP_MODEL_FILES = ("cameras.txt", "images.txt", "points3D.txt")

# What a COLMAP model folder may hold of the model itself (text or binary, rigs and frames of
# newer versions): the writer replaces all of it, so that no stale file (COLMAP reads
# ``*.bin`` before ``*.txt``) describes the old model beside the new one.
_MODEL_ENTRIES = frozenset(
    f"{stem}.{suffix}"
    for stem in ("cameras", "images", "points3D", "rigs", "frames")
    for suffix in ("txt", "bin")
)

# COLMAP's pixel (0, 0) is the corner of the top-left pixel, camgeo's its centre.
_HALF_PIXEL = 0.5


def _folder(folder: Any) -> Path:
    if not isinstance(folder, str | os.PathLike):
        raise TypeError(f"folder must be a str or os.PathLike; got {type(folder).__name__}")
    return Path(os.fspath(folder))


class _File:
    """The data lines of one model file (comments and blank lines skipped), for errors too."""

    def __init__(self, path: Path):
        self.label = os.fspath(path)
        try:
            self.lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            raise ValueError(f"{self.label}: not a text file (not UTF-8)") from None

    def fail(self, number: int, message: str) -> ValueError:
        return ValueError(f"{self.label}: line {number}: {message}")

    def records(self):
        """(line number, tokens) of each line that is neither blank nor a comment."""
        for number, line in enumerate(self.lines, start=1):
            text = line.strip()
            if text and not text.startswith("#"):
                yield number, text.split()

    def numbers(self, number: int, tokens: list[str], fields: str, dtype=np.float64) -> np.ndarray:
        try:
            values = np.array(tokens, dtype=dtype)
        except (ValueError, OverflowError):
            bad = next(t for t in tokens if not _parses(t, dtype))
            raise self.fail(number, f"{fields} must be numbers; got {bad!r}") from None
        if dtype == np.float64 and not np.isfinite(values).all():
            raise self.fail(number, f"{fields} must be finite; got {' '.join(tokens)!r}")
        return values


def _parses(token: str, dtype) -> bool:
    try:
        np.array([token], dtype=dtype)
    except (ValueError, OverflowError):
        return False
    return True


def _integer(file: _File, number: int, token: str, field: str, minimum: int = 0) -> int:
    try:
        value = int(token)
    except ValueError:
        raise file.fail(number, f"{field} must be an integer; got {token!r}") from None
    if value < minimum:
        raise file.fail(number, f"{field} must be >= {minimum}; got {value}")
    return value


def _read_cameras(path: Path) -> dict[int, tuple[Any, tuple[int, int]]]:
    file = _File(path)
    cameras: dict[int, tuple[Any, tuple[int, int]]] = {}
    for number, tokens in file.records():
        if len(tokens) < 4:
            raise file.fail(number, f"must be CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]; got {tokens}")
        camera_id = _integer(file, number, tokens[0], "CAMERA_ID")
        if camera_id in cameras:
            raise file.fail(number, f"CAMERA_ID {camera_id} appears twice")
        name = tokens[1]
        if name not in COLMAP_MODELS:
            raise file.fail(
                number,
                f"MODEL must be one of {', '.join(COLMAP_MODELS)} (the models camgeo shares "
                f"with COLMAP); got {name!r}",
            )
        size = (
            _integer(file, number, tokens[2], "WIDTH", 1),
            _integer(file, number, tokens[3], "HEIGHT", 1),
        )
        params = file.numbers(number, tokens[4:], "PARAMS")
        try:
            model = model_from_colmap(name, params)
            create_camera(model, image_size=size)  # checks the values, names the bad one
        except ValueError as error:
            raise file.fail(number, f"PARAMS: {error}") from None
        cameras[camera_id] = (model, size)
    return cameras


def _read_points(path: Path):
    """The file, and in its order: point ids (P,), points (P, 3), colors (P, 3), tracks, lines."""
    file = _File(path)
    ids, points, colors, tracks, lines = [], [], [], [], []
    for number, tokens in file.records():
        if len(tokens) < 8 or (len(tokens) - 8) % 2:
            raise file.fail(
                number,
                "must be POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX) pairs; "
                f"got {len(tokens)} values",
            )
        ids.append(_integer(file, number, tokens[0], "POINT3D_ID"))
        points.append(file.numbers(number, tokens[1:4], "X Y Z"))
        color = [_integer(file, number, t, "R G B") for t in tokens[4:7]]
        if max(color) > 255:
            raise file.fail(number, f"R G B must lie in [0, 255]; got {color}")
        colors.append(color)
        file.numbers(number, tokens[7:8], "ERROR")
        tracks.append(file.numbers(number, tokens[8:], "TRACK", np.int64).reshape(-1, 2))
        lines.append(number)
    ids_array = np.asarray(ids, dtype=np.int64)
    unique, counts = np.unique(ids_array, return_counts=True)
    if np.any(counts > 1):
        twice = int(unique[np.argmax(counts > 1)])
        raise file.fail(
            lines[ids.index(twice, ids.index(twice) + 1)], f"POINT3D_ID {twice} appears twice"
        )
    return (
        file,
        ids_array,
        np.asarray(points, dtype=np.float64).reshape(-1, 3),
        np.asarray(colors, dtype=np.uint8).reshape(-1, 3),
        tracks,
        lines,
    )


def _read_images(path: Path, cameras: dict):
    """The file, and per image: (id, Camera, name, keypoints (K, 2), point ids (K,), line)."""
    file = _File(path)
    images = []
    seen: set[int] = set()
    number = 0
    lines = file.lines
    while number < len(lines):
        text = lines[number].strip()
        number += 1
        if not text or text.startswith("#"):
            continue
        tokens = text.split()
        if len(tokens) != 10:
            raise file.fail(
                number,
                "must be IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (a name without spaces); "
                f"got {len(tokens)} values",
            )
        image_id = _integer(file, number, tokens[0], "IMAGE_ID")
        if image_id in seen:
            raise file.fail(number, f"IMAGE_ID {image_id} appears twice")
        seen.add(image_id)
        pose = file.numbers(number, tokens[1:8], "QW QX QY QZ TX TY TZ")
        if not np.any(pose[:4]):
            raise file.fail(number, "QW QX QY QZ must not all be zero")
        camera_id = _integer(file, number, tokens[8], "CAMERA_ID")
        if camera_id not in cameras:
            raise file.fail(number, f"CAMERA_ID {camera_id} is not in cameras.txt")
        model, size = cameras[camera_id]
        camera = Camera(model, Pose.from_quat_wxyz(pose[:4], pose[4:]), size)
        # The keypoints are on the next line, which may be empty (or missing at the end).
        keypoint_line = number + 1
        entries = lines[number].split() if number < len(lines) else []
        number += 1
        if len(entries) % 3:
            raise file.fail(
                keypoint_line,
                f"POINTS2D must be (X, Y, POINT3D_ID) triples; got {len(entries)} values",
            )
        table = np.asarray(entries, dtype=object).reshape(-1, 3)
        keypoints = file.numbers(keypoint_line, table[:, :2].ravel().tolist(), "POINTS2D X Y")
        point_ids = file.numbers(keypoint_line, table[:, 2].tolist(), "POINT3D_ID", np.int64)
        images.append(
            (image_id, camera, tokens[9], keypoints.reshape(-1, 2), point_ids, keypoint_line)
        )
    return file, images


def read_colmap_model(folder: str | os.PathLike) -> Reconstruction:
    """Read COLMAP's text model (``cameras.txt``, ``images.txt``, ``points3D.txt``) of a folder.

    Parameters
    ----------
    folder : str or os.PathLike
        A folder holding the three files (as COLMAP's ``model_converter
        --output_type TXT`` or ``pycolmap.Reconstruction.write_text`` write them).

    Returns
    -------
    Reconstruction
        The images in ``IMAGE_ID`` order, each with its camera (camgeo's
        pixel convention: COLMAP's principal point and keypoints less half a
        pixel) and its ``cam_from_world``; the points in ``POINT3D_ID`` order
        with their colors; the observations are the keypoints that see a 3D
        point, in image order; ``image_names`` from ``NAME``.

    Raises
    ------
    FileNotFoundError
        If one of the three files is missing.
    ValueError
        If a file is malformed (a wrong number of values, a value that is not
        a number, an unknown camera model or one camgeo does not share, a
        camera or point id that is not defined, a track that disagrees with the
        keypoints of ``images.txt``): the message names the file and the line.
    """
    root = _folder(folder)
    cameras = _read_cameras(root / "cameras.txt")
    images_file, images = _read_images(root / "images.txt", cameras)
    points_file, point_ids, points_world, colors, tracks, point_lines = _read_points(
        root / "points3D.txt"
    )
    images.sort(key=lambda image: image[0])
    order = np.argsort(point_ids, kind="stable")
    sorted_ids = point_ids[order]

    image_idx, point_idx, pixels, keypoint_idx = [], [], [], []
    for i, (_, _, _, keypoints, ids, line) in enumerate(images):
        seen = np.flatnonzero(ids != -1)
        where = np.searchsorted(sorted_ids, ids[seen])
        where = np.minimum(where, max(len(sorted_ids) - 1, 0))
        known = sorted_ids[where] == ids[seen] if len(sorted_ids) else np.zeros(len(seen), bool)
        if not known.all():
            missing = int(ids[seen][np.argmin(known)])
            raise images_file.fail(line, f"POINT3D_ID {missing} is not in points3D.txt")
        image_idx.append(np.full(len(seen), i, dtype=np.int64))
        point_idx.append(where)
        pixels.append(keypoints[seen] - _HALF_PIXEL)
        keypoint_idx.append(seen)
    image_idx_all = np.concatenate(image_idx) if images else np.zeros(0, np.int64)
    point_idx_all = np.concatenate(point_idx) if images else np.zeros(0, np.int64)
    keypoint_idx_all = np.concatenate(keypoint_idx) if images else np.zeros(0, np.int64)
    _check_tracks(
        points_file,
        np.array([image[0] for image in images], dtype=np.int64),
        point_ids,
        tracks,
        point_lines,
        np.stack([point_idx_all, image_idx_all, keypoint_idx_all], axis=-1),
    )
    try:
        observations = Observations(
            point_idx_all,
            image_idx_all,
            np.concatenate(pixels) if images else np.zeros((0, 2)),
            num_points=len(point_ids),
            num_images=len(images),
        )
    except ValueError as error:
        raise ValueError(f"{images_file.label}: {error}") from None
    return Reconstruction(
        [image[1] for image in images],
        points_world[order],
        observations,
        point_colors=colors[order],
        image_names=[image[2] for image in images],
    )


def _check_tracks(file, image_ids, point_ids, tracks, lines, observed) -> None:
    """Every track of points3D.txt must list exactly the keypoints that images.txt assigns it.

    ``image_ids`` (I,) are the images' ids in reading order, ``point_ids`` (P,) the points'
    in the file's order, ``observed`` (M, 3) the rows (point index after sorting by id,
    image index, keypoint index) that images.txt gives.
    """
    image_order = np.argsort(image_ids)
    sorted_images = image_ids[image_order]
    rank = np.empty(len(point_ids), dtype=np.int64)
    rank[np.argsort(point_ids, kind="stable")] = np.arange(len(point_ids))
    lengths = np.array([len(track) for track in tracks], dtype=np.int64)
    elements = np.concatenate(tracks) if tracks else np.zeros((0, 2), np.int64)
    owner = np.repeat(np.arange(len(tracks)), lengths)
    where = np.minimum(np.searchsorted(sorted_images, elements[:, 0]), max(len(image_ids) - 1, 0))
    known = sorted_images[where] == elements[:, 0] if len(image_ids) else np.zeros(len(owner), bool)
    if not np.all(known):
        k = int(np.argmin(known))
        raise file.fail(
            lines[owner[k]], f"TRACK names IMAGE_ID {elements[k, 0]}, not in images.txt"
        )
    listed = np.stack([rank[owner], image_order[where], elements[:, 1]], axis=-1)
    a = observed[np.lexsort(observed.T[::-1])]
    b = listed[np.lexsort(listed.T[::-1])]
    if a.shape == b.shape and np.array_equal(a, b):
        return
    # Slow path, only for a file that disagrees: the first point whose track differs.
    for j in range(len(tracks)):
        mine = sorted(map(tuple, listed[owner == j, 1:].tolist()))
        theirs = sorted(map(tuple, observed[observed[:, 0] == rank[j], 1:].tolist()))
        if mine != theirs:
            raise file.fail(
                lines[j],
                f"TRACK of POINT3D_ID {point_ids[j]} disagrees with the keypoints of images.txt "
                f"that see it ({len(theirs)} there, {len(mine)} here)",
            )
    raise ValueError(f"{file.label}: tracks disagree with images.txt")  # pragma: no cover


def _numbers(values) -> str:
    return " ".join(repr(float(value)) for value in values)


def write_colmap_model(folder: str | os.PathLike, reconstruction: Reconstruction) -> Path:
    """Write COLMAP's text model of a reconstruction into ``folder``; return the folder.

    Parameters
    ----------
    folder : str or os.PathLike
        An existing folder, whose parent must be writable: the model in it
        (``cameras``, ``images``, ``points3D``, ``rigs`` and ``frames``, as
        ``.txt`` or ``.bin``) is replaced as a whole by the three text files,
        atomically (see Notes); its other entries are kept.
    reconstruction : Reconstruction
        Every camera needs an image size and a model COLMAP shares with
        camgeo (the smallest exact COLMAP model is chosen, e.g.
        SIMPLE_RADIAL); image names must be non-empty and without whitespace
        (``image_00000`` and so on when the reconstruction has none).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    TypeError
        If ``reconstruction`` is not a :class:`Reconstruction`.
    ValueError
        If a camera has no image size or no COLMAP model represents it
        exactly, or a name is unusable; nothing is written then.

    Notes
    -----
    Ids are numbered from 1 in the reconstruction's order; images with the
    same intrinsics and size share a COLMAP camera. Keypoints are the
    observations shifted by half a pixel (COLMAP's pixel centres lie at
    half-integers); ``ERROR`` is each point's mean reprojection error.

    The whole model is written into a hidden folder beside ``folder``
    (``.<name>.new-*``), which is then swapped in by renames: on a full disk
    or any other failure the old model stays as it was, and the hidden folder
    is removed. A crash during the swap itself (two renames) leaves the old
    folder whole as ``.<name>.old-*`` beside it.
    """
    root = _folder(folder)
    if not isinstance(reconstruction, Reconstruction):
        raise TypeError(
            f"reconstruction must be a Reconstruction; got {type(reconstruction).__name__}"
        )
    if not root.is_dir():
        raise FileNotFoundError(f"folder must be an existing folder; got {os.fspath(folder)}")
    names = _image_names(reconstruction)
    camera_lines, image_camera = _camera_lines(reconstruction)
    obs = reconstruction.observations
    by_image = np.argsort(obs.image_idx, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(obs.counts_per_image())])
    # The index of each observation among its image's keypoints (COLMAP's POINT2D_IDX).
    keypoint = np.empty(len(obs), dtype=np.int64)
    keypoint[by_image] = np.arange(len(obs)) - offsets[obs.image_idx[by_image]]
    image_lines = _image_lines(reconstruction, names, image_camera, by_image, offsets)
    point_lines = _point_lines(reconstruction, keypoint)
    num_images = reconstruction.num_images
    observed = int(np.count_nonzero(obs.track_lengths()))
    files = {
        "cameras.txt": [
            "# Camera list with one line of data per camera:",
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
            f"# Number of cameras: {len(camera_lines)}",
            *camera_lines,
        ],
        "images.txt": [
            "# Image list with two lines of data per image:",
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
            "#   POINTS2D[] as (X, Y, POINT3D_ID)",
            f"# Number of images: {num_images}, mean observations per image: "
            f"{len(obs) / num_images if num_images else 0:g}",
            *image_lines,
        ],
        "points3D.txt": [
            "# 3D point list with one line of data per point:",
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
            f"# Number of points: {reconstruction.num_points}, mean track length: "
            f"{len(obs) / observed if observed else 0:g}",
            *point_lines,
        ],
    }
    _replace_model(root, {name: "\n".join(lines) + "\n" for name, lines in files.items()})
    return root


def _image_names(reconstruction: Reconstruction) -> tuple[str, ...]:
    """The image names (``image_00000``, ... where there are none), checked for COLMAP."""
    names = reconstruction.image_names or tuple(
        f"image_{i:05d}" for i in range(reconstruction.num_images)
    )
    for i, name in enumerate(names):
        if not name or any(character.isspace() for character in name):
            raise ValueError(
                f"image_names[{i}] must be non-empty and without whitespace for COLMAP; "
                f"got {name!r}"
            )
    return names


def _camera_lines(reconstruction: Reconstruction) -> tuple[list[str], list[int]]:
    """The lines of cameras.txt (one per distinct camera) and each image's CAMERA_ID."""
    camera_ids: dict[tuple, int] = {}
    camera_lines, image_camera = [], []
    for i, camera in enumerate(reconstruction.cameras):
        if camera.image_size is None:
            raise ValueError(
                f"cameras[{i}] must have an image size for COLMAP's cameras.txt "
                "(WIDTH HEIGHT); got None"
            )
        try:
            model_name, params = colmap_from_model(camera.model)
        except ValueError as error:
            raise ValueError(f"cameras[{i}]: {error}") from None
        key = (model_name, tuple(params), camera.image_size)
        if key not in camera_ids:
            camera_ids[key] = len(camera_ids) + 1
            width, height = camera.image_size
            camera_lines.append(
                f"{camera_ids[key]} {model_name} {width} {height} {_numbers(params)}"
            )
        image_camera.append(camera_ids[key])
    return camera_lines, image_camera


def _image_lines(reconstruction, names, image_camera, by_image, offsets) -> list[str]:
    """The lines of images.txt: per image, its pose and camera, then its keypoints.

    ``by_image`` orders the observations by image; image ``i``'s are
    ``by_image[offsets[i]:offsets[i + 1]]``.
    """
    obs = reconstruction.observations
    image_lines = []
    for i, camera in enumerate(reconstruction.cameras):
        quat, translation = camera.cam_from_world.to_quat_wxyz()
        pose = [*_backend.to_numpy(quat).tolist(), *_backend.to_numpy(translation).tolist()]
        image_lines.append(f"{i + 1} {_numbers(pose)} {image_camera[i]} {names[i]}")
        rows = by_image[offsets[i] : offsets[i + 1]]
        keypoints = (obs.pixels[rows] + _HALF_PIXEL).tolist()
        image_lines.append(
            " ".join(
                f"{u!r} {v!r} {j + 1}"
                for (u, v), j in zip(keypoints, obs.point_idx[rows].tolist(), strict=True)
            )
        )
    return image_lines


def _point_lines(reconstruction: Reconstruction, keypoint: np.ndarray) -> list[str]:
    """The lines of points3D.txt; ``keypoint`` (M,) is each observation's POINT2D_IDX."""
    obs = reconstruction.observations
    errors, valid = reconstruction.reprojection_errors()
    by_point = np.argsort(obs.point_idx, kind="stable")
    point_offsets = np.concatenate([[0], np.cumsum(obs.track_lengths())])
    colors = (
        reconstruction.point_colors
        if reconstruction.point_colors is not None
        else np.zeros((reconstruction.num_points, 3), dtype=np.uint8)
    )
    point_lines = []
    for j, (point, color) in enumerate(
        zip(reconstruction.points_world.tolist(), colors.tolist(), strict=True)
    ):
        rows = by_point[point_offsets[j] : point_offsets[j + 1]]
        seen = rows[valid[rows]]
        error = float(np.mean(errors[seen])) if seen.size else -1.0
        track = " ".join(
            f"{i + 1} {k}"
            for i, k in zip(obs.image_idx[rows].tolist(), keypoint[rows].tolist(), strict=True)
        )
        point_lines.append(
            f"{j + 1} {_numbers(point)} {color[0]} {color[1]} {color[2]} {error!r} {track}".rstrip()
        )
    return point_lines


def _replace_model(root: Path, texts: dict[str, str]) -> None:
    """Swap a folder holding ``texts`` (file name -> text) in for ``root``, all or nothing.

    The new model is written whole into a hidden folder beside ``root`` first:
    a full disk or any other failure there leaves ``root`` as it was and the
    hidden folder removed. Then ``root`` is renamed aside, the new folder
    renamed into its place, the entries of the old folder that are not part
    of a COLMAP model moved over, and the old folder removed; renames take
    no space. A crash between the two renames leaves the old model whole in
    ``.<name>.old-*`` beside ``root``.
    """
    target = Path(os.path.realpath(root))
    parent = target.parent
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.new-"))
    try:
        for name in COLMAP_MODEL_FILES:
            write_text_atomic(staging / name, texts[name])
        os.chmod(staging, stat.S_IMODE(target.stat().st_mode))
        backup = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.old-"))
        os.rmdir(backup)  # a free name beside the target, for the old folder
        os.rename(target, backup)
        try:
            os.rename(staging, target)
        except BaseException:
            os.rename(backup, target)
            raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    for entry in backup.iterdir():
        if entry.name not in _MODEL_ENTRIES:
            os.rename(entry, target / entry.name)
    shutil.rmtree(backup, ignore_errors=True)
    with contextlib.suppress(OSError):
        fd = os.open(parent, os.O_RDONLY)
        try:
            os.fsync(fd)  # makes the renames durable
        finally:
            os.close(fd)

"""Finding a calibration target's corners in images, through OpenCV.

:func:`detect_corners` runs OpenCV's detectors (``cv2.findChessboardCornersSB``, then
``cv2.findChessboardCorners`` with ``cornerSubPix``; ``cv2.aruco.CharucoDetector`` for
ChArUco boards) and returns, per image, the ids and pixels of the corners found, in
camgeo's pixel convention (which is OpenCV's). An image where the target is not found,
or a file that cannot be read, is listed by name in the result.

See docs/calibration.md, "Detecting target corners".
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from camgeo._validation import check_choice, shape_error
from camgeo.calibration.targets import CharucoBoard, Chessboard

__all__ = ["ImageDetection", "Detections", "detect_corners", "DETECTORS"]

#: The chessboard detectors: ``"auto"`` tries ``"sb"`` first, then ``"classic"``.
DETECTORS = ("auto", "sb", "classic")

# cornerSubPix: a half window of 0.4 times the smallest corner spacing stays
# inside the squares around a corner (the next corner is a whole spacing
# away), capped at 11 (OpenCV's sample value) and at least 2 pixels.
_WINDOW_FRACTION = 0.4
_MAX_HALF_WINDOW = 11
_MIN_HALF_WINDOW = 2
# ChArUco boards: a half window of 0.75 times the white gap between a corner
# and the nearest marker edge keeps the marker out of the window (OpenCV's own
# window reaches it on boards with large markers seen small, which pulls the
# corners by up to a quarter pixel).
_GAP_FRACTION = 0.75
# cornerSubPix stopping criteria (OpenCV's calibration sample: 30 iterations,
# a move below 0.001 px).
_SUBPIX_ITERATIONS = 30
_SUBPIX_EPS = 1e-3


@dataclass(frozen=True, repr=False)
class ImageDetection:
    """What :func:`detect_corners` found in one image.

    Attributes
    ----------
    name : str
        The file name as given, or the name of an array (``"image 3"`` by default).
    status : {"found", "not_found", "unreadable"}
    ids : ndarray of int, shape (K,)
        Ids of the corners found (rows of ``target.points_target``), increasing
        for ChArUco boards, ``0 .. N - 1`` for a chessboard; empty unless found.
    pixels : ndarray, shape (K, 2)
        Their pixels, float64; integer coordinates are pixel centres, (0, 0)
        the centre of the top-left pixel.
    points_target : ndarray, shape (K, 3)
        The corners' positions in the target frame (z = 0).
    image_size : (int, int) or None
        ``(width, height)`` of the image; None where it could not be read.
    detector : str or None
        ``"sb"``, ``"classic"`` or ``"charuco"``: which OpenCV detector found them.
    message : str
        Why nothing was found or read, or what was found.
    """

    name: str
    status: str
    ids: np.ndarray
    pixels: np.ndarray
    points_target: np.ndarray
    image_size: tuple[int, int] | None
    detector: str | None
    message: str

    @property
    def found(self) -> bool:
        return self.status == "found"

    @property
    def num_corners(self) -> int:
        return len(self.ids)

    def __repr__(self) -> str:
        return f"ImageDetection({self.name!r}, {self.status}: {self.message})"


@dataclass(frozen=True, repr=False)
class Detections:
    """The result of :func:`detect_corners`: one :class:`ImageDetection` per image, in order.

    ``points_target``, ``pixels`` and ``ids`` are lists over the images where
    the target was found (the ``found`` ones), ready for
    :func:`~camgeo.calibration.calibrate_camera`; ``not_found`` and
    ``unreadable`` name the others. ``success`` is False, with a ``reason``,
    where the target was found in no image.
    """

    target: Chessboard | CharucoBoard
    images: tuple[ImageDetection, ...]

    @property
    def found(self) -> tuple[ImageDetection, ...]:
        return tuple(image for image in self.images if image.found)

    @property
    def names(self) -> list[str]:
        """Names of the images where the target was found (the views)."""
        return [image.name for image in self.found]

    @property
    def not_found(self) -> list[str]:
        """Names of the images that were read but where the target was not found."""
        return [image.name for image in self.images if image.status == "not_found"]

    @property
    def unreadable(self) -> list[str]:
        """Names of the files that could not be read."""
        return [image.name for image in self.images if image.status == "unreadable"]

    @property
    def points_target(self) -> list[np.ndarray]:
        return [image.points_target for image in self.found]

    @property
    def pixels(self) -> list[np.ndarray]:
        return [image.pixels for image in self.found]

    @property
    def ids(self) -> list[np.ndarray]:
        return [image.ids for image in self.found]

    @property
    def image_size(self) -> tuple[int, int] | None:
        """The ``(width, height)`` shared by the images where the target was found, else None."""
        sizes = {image.image_size for image in self.found}
        return sizes.pop() if len(sizes) == 1 else None

    @property
    def success(self) -> bool:
        return bool(self.found)

    @property
    def reason(self) -> str:
        if self.found:
            return ""
        if not self.images:
            return "no images were given"
        return f"the {self.target.kind} was found in none of the {len(self.images)} images"

    def __len__(self) -> int:
        return len(self.images)

    def __repr__(self) -> str:
        parts = [f"{len(self.found)} of {len(self.images)} images found"]
        if self.not_found:
            parts.append(f"not found: {', '.join(self.not_found)}")
        if self.unreadable:
            parts.append(f"unreadable: {', '.join(self.unreadable)}")
        return f"Detections({self.target!r}; {'; '.join(parts)})"


def _is_image_array(value: Any) -> bool:
    return isinstance(value, np.ndarray) and value.ndim in (2, 3)


def _as_items(images: Any) -> list:
    if isinstance(images, str | os.PathLike) or _is_image_array(images):
        return [images]
    if isinstance(images, np.ndarray):
        raise ValueError(
            f"images must be an image (H, W) or (H, W, C), or a list of images or paths; "
            f"got an array of shape {images.shape}"
        )
    if not isinstance(images, Iterable):
        raise TypeError(
            f"images must be a path, an image array or a list of them; got {type(images).__name__}"
        )
    return list(images)


def _gray(name: str, image: np.ndarray) -> np.ndarray:
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise shape_error(name, "(H, W) or (H, W, C) with C in 1, 3, 4", image)
    if image.dtype == np.uint8:
        gray = image
    elif image.dtype == np.uint16:
        gray = (image >> 8).astype(np.uint8)
    elif image.dtype.kind in "fiu":
        values = image.astype(np.float64)
        if not np.isfinite(values).all():
            raise ValueError(f"{name} must be finite; got NaN or infinite values")
        top = 1.0 if image.dtype.kind == "f" and values.max(initial=0.0) <= 1.0 else 255.0
        gray = np.clip(np.rint(values * (255.0 / top)), 0, 255).astype(np.uint8)
    else:
        raise TypeError(f"{name} must be a real-valued image; got dtype {image.dtype}")
    if gray.ndim == 3:
        if gray.shape[2] == 1:
            gray = gray[:, :, 0]
        else:
            code = cv2.COLOR_BGR2GRAY if gray.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            gray = cv2.cvtColor(np.ascontiguousarray(gray), code)
    return np.ascontiguousarray(gray)


def _read(path: Any) -> tuple[np.ndarray | None, str]:
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    text = os.fspath(path)
    if not os.path.exists(text):
        return None, "no such file"
    if os.path.isdir(text):
        return None, "a folder, not an image file"
    image = cv2.imread(text, cv2.IMREAD_GRAYSCALE)
    if image is None:
        return None, "not an image OpenCV can read"
    return image, ""


def _criteria():
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    return (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, _SUBPIX_ITERATIONS, _SUBPIX_EPS)


def _half_window(grid: np.ndarray) -> int:
    spacing = min(
        np.linalg.norm(np.diff(grid, axis=0), axis=-1).min(),
        np.linalg.norm(np.diff(grid, axis=1), axis=-1).min(),
    )
    half = int(_WINDOW_FRACTION * spacing)
    return int(np.clip(half, _MIN_HALF_WINDOW, _MAX_HALF_WINDOW))


def _parity_score(gray: np.ndarray, grid: np.ndarray) -> float:
    """Mean intensity of squares with i + j even minus those with i + j odd (inner squares).

    Negative where the corner order agrees with the target's colours (square
    ``(i, j)`` black where ``i + j`` is even). Each square is sampled by a
    patch a third of its size around the mean of its four corners.
    """
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    centres = (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:]) / 4
    side = min(
        np.linalg.norm(np.diff(grid, axis=0), axis=-1).mean(),
        np.linalg.norm(np.diff(grid, axis=1), axis=-1).mean(),
    )
    patch = max(1, int(side / 3))
    image = gray.astype(np.float32)
    values = np.array(
        [
            cv2.getRectSubPix(image, (patch, patch), (float(u), float(v))).mean()
            for u, v in centres.reshape(-1, 2)
        ]
    ).reshape(centres.shape[:2])
    j, i = np.mgrid[0 : centres.shape[0], 0 : centres.shape[1]]
    even = (i + j) % 2 == 0
    return float(values[even].mean() - values[~even].mean())


def _chessboard(gray, board: Chessboard, detector: str, refine_window: int | None):
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    cols, rows = board.inner_corners
    corners, used = None, None
    if detector in ("auto", "sb"):
        ok, found = cv2.findChessboardCornersSB(
            gray, (cols, rows), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
        if ok:
            corners, used = np.asarray(found, dtype=np.float64).reshape(-1, 2), "sb"
    if corners is None and detector in ("auto", "classic"):
        ok, found = cv2.findChessboardCorners(
            gray, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if ok:
            found = np.asarray(found, dtype=np.float32).reshape(-1, 1, 2)
            grid = found.reshape(rows, cols, 2).astype(np.float64)
            half = _half_window(grid) if refine_window is None else refine_window
            if half:
                found = cv2.cornerSubPix(gray, found, (half, half), (-1, -1), _criteria())
            corners, used = np.asarray(found, dtype=np.float64).reshape(-1, 2), "classic"
    if corners is None:
        return None
    if not board.half_turn_symmetric:
        if _parity_score(gray, corners.reshape(rows, cols, 2)) > 0:
            corners = corners[::-1].copy()
    return board.ids.copy(), corners, used, f"{len(corners)} corners"


def _charuco(gray, board: CharucoBoard, detector, min_corners: int, refine_window: int | None):
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    corners, ids, marker_corners, marker_ids = detector.detectBoard(gray)
    num_markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) == 0:
        hint = ""
        if num_markers >= 2 and board.squares[1] % 2 == 0:
            hint = (
                f" (is legacy={not board.legacy} the board's layout? boards made before "
                "OpenCV 4.6 or by calib.io need legacy=True)"
            )
        return None, f"{num_markers} markers but no ChArUco corner{hint}"
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    pixels = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    order = np.argsort(ids, kind="stable")
    ids, pixels = ids[order], pixels[order]
    if len(ids) < min_corners:
        return None, f"{len(ids)} ChArUco corners (fewer than min_corners={min_corners})"
    if board.opencv_board().checkCharucoCornersCollinear(ids.reshape(-1, 1).astype(np.int32)):
        return None, f"{len(ids)} ChArUco corners, all on one line"
    if refine_window is None and marker_corners is not None and len(marker_corners):
        # Keep the window inside the white gap between a corner and the markers
        # beside it, (square - marker) / 2 on the board, in pixels at the scale of
        # the smallest marker seen.
        quads = np.asarray(marker_corners, dtype=np.float64).reshape(-1, 4, 2)
        sides = np.linalg.norm(quads - np.roll(quads, 1, axis=1), axis=-1)
        gap_px = 0.5 * (board.square_size - board.marker_size) * sides.min() / board.marker_size
        refine_window = int(np.clip(_GAP_FRACTION * gap_px, _MIN_HALF_WINDOW, _MAX_HALF_WINDOW))
    if refine_window:  # None here: no marker to scale the window by; keep OpenCV's corners
        start = pixels.astype(np.float32).reshape(-1, 1, 2)
        refined = cv2.cornerSubPix(gray, start, (refine_window,) * 2, (-1, -1), _criteria())
        pixels = np.asarray(refined, dtype=np.float64).reshape(-1, 2)
    return (ids, pixels, "charuco", f"{len(ids)} corners from {num_markers} markers"), ""


def detect_corners(
    images: Any,
    target: Chessboard | CharucoBoard,
    *,
    names: Sequence[str] | None = None,
    detector: str = "auto",
    refine_window: int | None = None,
    min_corners: int = 4,
    progress: bool = False,
) -> Detections:
    """Find a target's corners in images or image files.

    Parameters
    ----------
    images : path, ndarray or sequence of them
        Image files (anything ``cv2.imread`` reads) or images: ``(H, W)``
        grayscale or ``(H, W, 3|4)`` colour (OpenCV's BGR order) arrays of
        uint8, uint16, or floats (in [0, 1] where none exceeds 1, else [0, 255]).
    target : Chessboard or CharucoBoard
        What to look for.
    names : sequence of str, optional
        Names for the images in the result; the paths themselves for files,
        ``"image 0"``, ``"image 1"``, ... for arrays by default.
    detector : {"auto", "sb", "classic"}
        Chessboards only: ``"sb"`` is ``cv2.findChessboardCornersSB``,
        ``"classic"`` ``cv2.findChessboardCorners`` with ``cv2.cornerSubPix``;
        ``"auto"`` tries the first, then the second.
    refine_window : int, optional
        The ``cv2.cornerSubPix`` half window (``winSize``) after the classic
        and ChArUco detectors; 0 keeps their corners. Default: from the
        corner spacing, within [2, 11] px (see the docs).
    min_corners : int
        ChArUco boards: fewer corners than this (>= 4) count as not found.
    progress : bool
        Show a progress bar (tqdm).

    Returns
    -------
    Detections
        One :class:`ImageDetection` per image, in the order given, with
        ``ids`` (K,), ``pixels`` (K, 2) in camgeo's pixel convention and
        ``points_target`` (K, 3); ``not_found`` and ``unreadable`` list the
        names of the others, and ``success`` is False where no image had the target.

    Raises
    ------
    TypeError
        For a target that is not a board, or an image that is neither a path
        nor an array.
    ValueError
        For an unknown ``detector``, ``names`` of another length than
        ``images``, ``min_corners < 4``, or an array of the wrong shape
        (an unreadable file is reported by name, not raised).

    Examples
    --------
    >>> from camgeo.calibration import Chessboard
    >>> board = Chessboard((9, 6), 0.02)
    >>> picture = board.render(pixels_per_square=30)
    >>> result = detect_corners([picture.image, np.full((100, 100), 255, np.uint8)], board)
    >>> result.names, result.not_found
    (['image 0'], ['image 1'])

    See docs/calibration.md, "detect_corners".
    """
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    if not isinstance(target, Chessboard | CharucoBoard):
        raise TypeError(
            f"target must be a Chessboard or a CharucoBoard; got {type(target).__name__}"
        )
    check_choice("detector", detector, DETECTORS)
    if refine_window is not None and (
        isinstance(refine_window, bool)
        or not isinstance(refine_window, int | np.integer)
        or refine_window < 0
    ):
        raise ValueError(f"refine_window must be an int >= 0; got {refine_window!r}")
    if isinstance(min_corners, bool) or not isinstance(min_corners, int) or min_corners < 4:
        raise ValueError(f"min_corners must be an int >= 4; got {min_corners!r}")
    items = _as_items(images)
    if names is not None:
        names = [str(name) for name in names]
        if len(names) != len(items):
            raise ValueError(f"names has {len(names)} entries but images has {len(items)}")
    for index, item in enumerate(items):
        if not (isinstance(item, str | os.PathLike) or isinstance(item, np.ndarray)):
            raise TypeError(
                f"images[{index}] must be a path or an image array; got {type(item).__name__}"
            )
    charuco = cv2.aruco.CharucoDetector(target.opencv_board()) if target.kind == "charuco" else None
    empty_ids = np.zeros(0, dtype=np.int64)
    empty_pixels = np.zeros((0, 2))
    empty_points = np.zeros((0, 3))
    iterator: Iterable = enumerate(items)
    if progress:
        # tqdm loads only when a progress bar is asked for
        from tqdm import tqdm

        iterator = tqdm(iterator, total=len(items), desc="detecting", unit="image")
    results = []
    for index, item in iterator:
        if names is not None:
            name = names[index]
        elif isinstance(item, str | os.PathLike):
            name = os.fspath(item)
        else:
            name = f"image {index}"
        if isinstance(item, np.ndarray):
            gray = _gray(f"images[{index}]", item)
            problem = ""
        else:
            gray, problem = _read(item)
        if gray is None:
            results.append(
                ImageDetection(
                    name, "unreadable", empty_ids, empty_pixels, empty_points, None, None, problem
                )
            )
            continue
        size = (int(gray.shape[1]), int(gray.shape[0]))
        if charuco is None:
            found = _chessboard(gray, target, detector, refine_window)
            why = "the chessboard was not found"
        else:
            found, why = _charuco(gray, target, charuco, min_corners, refine_window)
        if found is None:
            results.append(
                ImageDetection(
                    name, "not_found", empty_ids, empty_pixels, empty_points, size, None, why
                )
            )
            continue
        ids, pixels, used, message = found
        points = target.points_target[ids]
        results.append(ImageDetection(name, "found", ids, pixels, points, size, used, message))
    return Detections(target, tuple(results))

"""Calibration targets: a chessboard and a ChArUco board, their corners and printable images.

The board lies in the target plane z = 0, x to the right along its rows and y down its
columns (z into the board), in the unit of ``square_size``. :class:`Chessboard` corner
``k = row * cols + col`` lies at ``(col, row, 0) * square_size``, from the top-left
inner corner (OpenCV's object points); :class:`CharucoBoard` numbers corners as
OpenCV's ChArUco ids, from the board's outer top-left corner. Both render into a
:class:`TargetImage` that knows ``img_from_target``.

See docs/calibration.md, "Calibration targets" (colours, ids, half turns).
"""

from __future__ import annotations

import numbers
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from camgeo._validation import check_positive
from camgeo.io.atomic import write_bytes_atomic

__all__ = ["Chessboard", "CharucoBoard", "TargetImage", "ARUCO_DICTIONARIES"]

_METRES_PER_INCH = 0.0254
# The largest side of a rendered image, in pixels: beyond it a square size in
# the wrong unit (1.0 meaning "one square", read as one metre) would allocate
# gigabytes; the message says how to render such a board.
_MAX_RENDER_SIDE = 30000


def _aruco():
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    return cv2.aruco


def _dictionary_names() -> tuple[str, ...]:
    aruco = _aruco()
    names = sorted(
        name
        for name in dir(aruco)
        if name.startswith("DICT_")
        and isinstance(getattr(aruco, name), int)
        # OpenCV lists the AprilTag dictionaries twice (DICT_APRILTAG_36h11 and _36H11).
        and not (name.startswith("DICT_APRILTAG") and name != name.upper())
        and not (name.startswith("DICT_ARUCO_MIP") and name != name.upper())
    )
    return tuple(names)


#: The names of OpenCV's predefined ArUco dictionaries (``cv2.aruco.DICT_*``).
ARUCO_DICTIONARIES: tuple[str, ...] = _dictionary_names()


def _grid(name: str, value: Any, minimum: int) -> tuple[int, int]:
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(f"{name} must be two integers (cols, rows); got {value!r}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, numbers.Integral):
            raise TypeError(f"{name} must be two integers (cols, rows); got {value!r}")
        out.append(int(item))
    if min(out) < minimum:
        raise ValueError(f"{name} must have cols >= {minimum} and rows >= {minimum}; got {value!r}")
    return out[0], out[1]


@dataclass(frozen=True, repr=False)
class TargetImage:
    """A rendered target: the image, its DPI and where the target frame lies in it.

    Attributes
    ----------
    image : ndarray of uint8, shape (H, W)
        Black (0) and white (255), ready to print.
    dpi : float
        Dots per inch the image is meant to be printed at (written into the PNG).
    img_from_target : ndarray, shape (3, 3)
        The homography (here a scaling and a shift) from target-frame ``(x, y)``
        to the pixels of ``image``: integer coordinates are pixel centres,
        (0, 0) the centre of the top-left pixel.
    pixels_per_square : int
        The side of one square in pixels.
    """

    image: np.ndarray
    dpi: float
    img_from_target: np.ndarray
    pixels_per_square: int

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def square_size_printed_m(self) -> float:
        """The side of a square when printed at ``dpi``, in metres (pixel rounding included)."""
        return self.pixels_per_square / self.dpi * _METRES_PER_INCH

    def pixels_of(self, points_target: Any) -> np.ndarray:
        """Pixels (N, 2) in ``image`` of target-frame points (N, 2) or (N, 3) with z = 0."""
        points = np.asarray(points_target, dtype=np.float64)[..., :2]
        scale, offset = self.img_from_target[0, 0], self.img_from_target[:2, 2]
        return points * scale + offset

    def to_png(self) -> bytes:
        """The image as PNG bytes, with a ``pHYs`` chunk that records ``dpi``."""
        # OpenCV loads on first use: it costs about 50 ms to import
        import cv2

        ok, encoded = cv2.imencode(".png", self.image)
        if not ok:  # pragma: no cover - OpenCV encodes every uint8 image
            raise RuntimeError("cv2.imencode failed to encode the target image")
        return _with_dpi(encoded.tobytes(), self.dpi)

    def save_png(self, path: Any) -> Path:
        """Write the PNG (with its DPI) to ``path`` through the atomic writer; return the path."""
        return write_bytes_atomic(path, self.to_png())

    def __repr__(self) -> str:
        width, height = self.image_size
        return (
            f"TargetImage({width} x {height} px at {self.dpi:g} dpi, "
            f"{self.pixels_per_square} px per square)"
        )


def _with_dpi(png: bytes, dpi: float) -> bytes:
    """Insert a ``pHYs`` chunk (pixels per metre) after the IHDR chunk of a PNG."""
    per_metre = int(round(dpi / _METRES_PER_INCH))
    body = b"pHYs" + struct.pack(">IIB", per_metre, per_metre, 1)
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
    # 8 signature bytes, then IHDR: 4 length + 4 type + 13 data + 4 CRC.
    end_of_ihdr = 8 + 4 + 4 + 13 + 4
    return png[:end_of_ihdr] + chunk + png[end_of_ihdr:]


class _Target:
    """What both boards share: validated sizes, the corner table, rendering."""

    __slots__ = ("_square_size", "_points", "_ids")

    #: ``"chessboard"`` or ``"charuco"``.
    kind: str = ""

    @property
    def square_size(self) -> float:
        """The side of a square, in the target's length unit (metres for printing)."""
        return self._square_size

    @property
    def points_target(self) -> np.ndarray:
        """Corner positions (N, 3) in the target frame (z = 0), row ``k`` for id ``k``."""
        return self._points

    @property
    def ids(self) -> np.ndarray:
        """Corner ids (N,): ``0 .. N - 1``, the row of each corner in ``points_target``."""
        return self._ids

    @property
    def num_corners(self) -> int:
        return len(self._ids)

    @property
    def squares(self) -> tuple[int, int]:
        raise NotImplementedError

    def _offset_squares(self) -> float:
        """Where the target origin lies in the printed grid of squares, in squares."""
        raise NotImplementedError

    def _draw(self, width: int, height: int, square_px: int, margin_px: int) -> np.ndarray:
        raise NotImplementedError

    def render(
        self,
        dpi: float = 300.0,
        *,
        margin: float | None = None,
        pixels_per_square: int | None = None,
    ) -> TargetImage:
        """A printable image of the target.

        Parameters
        ----------
        dpi : float
            Print resolution: a square of ``square_size`` metres becomes
            ``round(square_size / 0.0254 * dpi)`` pixels.
        margin : float, optional
            White border around the squares, in the target's length unit
            (rounded to whole pixels); one square by default, which gives
            chessboard detectors the quiet zone they need.
        pixels_per_square : int, optional
            The side of a square in pixels, instead of what ``dpi`` gives (for
            a board whose size is not in metres, or for screens); ``dpi`` is
            then only recorded in the PNG.

        Returns
        -------
        TargetImage
            The image (H, W) uint8 and ``img_from_target``, which maps
            ``points_target`` onto the corners of the image exactly.

        Raises
        ------
        ValueError
            For a non-positive ``dpi`` or a negative ``margin``, a square of
            less than 4 pixels, or an image side beyond 30000 pixels (a square
            size that is not in metres: give ``pixels_per_square``).
        """
        dpi = check_positive("dpi", dpi)
        if pixels_per_square is None:
            square_px = int(round(self._square_size / _METRES_PER_INCH * dpi))
        else:
            if isinstance(pixels_per_square, bool) or not isinstance(
                pixels_per_square, numbers.Integral
            ):
                raise TypeError(
                    f"pixels_per_square must be an int; got {type(pixels_per_square).__name__}"
                )
            square_px = int(pixels_per_square)
        if square_px < 4:
            raise ValueError(
                f"pixels_per_square must be >= 4 (a square of {self._square_size:g} m at "
                f"{dpi:g} dpi); got {square_px}"
            )
        if margin is None:
            margin_px = square_px
        else:
            margin = float(margin)
            if not (np.isfinite(margin) and margin >= 0):
                raise ValueError(f"margin must be >= 0; got {margin:g}")
            margin_px = int(round(margin / self._square_size * square_px))
        cols, rows = self.squares
        width, height = cols * square_px + 2 * margin_px, rows * square_px + 2 * margin_px
        if max(width, height) > _MAX_RENDER_SIDE:
            raise ValueError(
                f"the rendered image would be {width} x {height} pixels (square_size "
                f"{self._square_size:g} read as metres at {dpi:g} dpi); give pixels_per_square "
                "for a board whose size is not in metres"
            )
        image = self._draw(width, height, square_px, margin_px)
        scale = square_px / self._square_size
        # Square edges fall between pixels: the first square starts at pixel
        # column margin_px, whose left edge is at u = margin_px - 0.5.
        shift = margin_px - 0.5 + self._offset_squares() * square_px
        img_from_target = np.array([[scale, 0.0, shift], [0.0, scale, shift], [0.0, 0.0, 1.0]])
        return TargetImage(image, dpi, img_from_target, square_px)

    def save_png(
        self,
        path: Any,
        dpi: float = 300.0,
        *,
        margin: float | None = None,
        pixels_per_square: int | None = None,
    ) -> Path:
        """Render (see :meth:`render`) and write a PNG that records ``dpi``, atomically."""
        return self.render(dpi, margin=margin, pixels_per_square=pixels_per_square).save_png(path)


class Chessboard(_Target):
    """A chessboard: ``inner_corners = (cols, rows)`` inner corners, squares of ``square_size``.

    Parameters
    ----------
    inner_corners : (int, int)
        Corners per row and rows of corners (what ``cv2.findChessboardCorners``
        calls the pattern size), each >= 2. The board has ``(cols + 1) x
        (rows + 1)`` squares.
    square_size : float
        Side of a square, > 0, in the length unit the calibration should use
        (metres for :meth:`render` to print at a DPI).

    Notes
    -----
    Corner id ``k = row * cols + col`` is at ``(col, row, 0) * square_size``
    (docs/calibration.md, "Calibration targets"). Choose ``cols + rows`` odd
    (9 x 6, 8 x 5) for ids that do not depend on the view: such a board
    changes colour under a half turn.

    Examples
    --------
    >>> board = Chessboard((9, 6), 0.025)
    >>> board.points_target.shape, board.points_target[10]
    ((54, 3), array([0.025, 0.025, 0.   ]))
    >>> board.render(dpi=100).image.shape  # 10 x 7 squares of 98 px, one square of margin
    (882, 1176)
    """

    kind = "chessboard"
    __slots__ = ("_inner",)

    def __init__(self, inner_corners: tuple[int, int], square_size: float):
        self._inner = _grid("inner_corners", inner_corners, 2)
        self._square_size = check_positive("square_size", square_size)
        cols, rows = self._inner
        row, col = np.divmod(np.arange(cols * rows), cols)
        points = np.stack([col, row, np.zeros_like(col)], axis=-1) * self._square_size
        points = points.astype(np.float64)
        points.flags.writeable = False
        self._points = points
        self._ids = np.arange(cols * rows)
        self._ids.flags.writeable = False

    @property
    def inner_corners(self) -> tuple[int, int]:
        """``(cols, rows)`` of inner corners."""
        return self._inner

    @property
    def squares(self) -> tuple[int, int]:
        """``(cols + 1, rows + 1)`` squares."""
        return self._inner[0] + 1, self._inner[1] + 1

    @property
    def half_turn_symmetric(self) -> bool:
        """True where a half turn leaves the board unchanged (``cols + rows`` even)."""
        return (self._inner[0] + self._inner[1]) % 2 == 0

    def _offset_squares(self) -> float:
        return 1.0

    def _draw(self, width, height, square_px, margin_px):
        cols, rows = self.squares
        image = np.full((height, width), 255, dtype=np.uint8)
        j, i = np.mgrid[0:rows, 0:cols]
        black = (i + j) % 2 == 0
        cells = np.where(black, 0, 255).astype(np.uint8)
        block = np.kron(cells, np.ones((square_px, square_px), dtype=np.uint8))
        image[
            margin_px : margin_px + rows * square_px, margin_px : margin_px + cols * square_px
        ] = block
        return image

    def __repr__(self) -> str:
        return f"Chessboard(inner_corners={self._inner}, square_size={self._square_size:g})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Chessboard)
            and self._inner == other._inner
            and self._square_size == other._square_size
        )

    def __hash__(self) -> int:
        return hash(("chessboard", self._inner, self._square_size))


class CharucoBoard(_Target):
    """A ChArUco board: a chessboard with ArUco markers in its white squares (OpenCV's).

    Parameters
    ----------
    squares : (int, int)
        Squares per row and rows of squares (``cv2.aruco.CharucoBoard``'s
        size), each >= 2; the board has ``(cols - 1) * (rows - 1)`` inner corners.
    square_size : float
        Side of a square, > 0 (metres for :meth:`render`).
    marker_size : float
        Side of a marker, in ``(0, square_size)``.
    dictionary : str or int
        An OpenCV predefined dictionary (``"DICT_6X6_250"``, see
        :data:`ARUCO_DICTIONARIES`) or its id; it must hold at least
        ``cols * rows // 2`` markers.
    legacy : bool
        The layout of boards generated before OpenCV 4.6 (and by calib.io)
        for an even number of rows: there the first square is white. Boards
        with an odd number of rows are the same in both layouts. A wrong
        value makes OpenCV find the markers but no corner.

    Notes
    -----
    Corner id ``k`` (OpenCV's ChArUco id) is at ``(k % (cols - 1) + 1,
    k // (cols - 1) + 1, 0) * square_size``; the origin is the outer
    top-left corner of the board (docs/calibration.md, "Calibration targets").

    Examples
    --------
    >>> board = CharucoBoard((5, 7), 0.04, 0.02)
    >>> board.num_corners, board.points_target[5]
    (24, array([0.08, 0.08, 0.  ]))
    >>> board
    CharucoBoard(squares=(5, 7), square_size=0.04, marker_size=0.02, dictionary='DICT_6X6_250')
    """

    kind = "charuco"
    __slots__ = ("_squares", "_marker_size", "_dictionary", "_legacy", "_cv_board")

    def __init__(
        self,
        squares: tuple[int, int],
        square_size: float,
        marker_size: float,
        dictionary: str | int = "DICT_6X6_250",
        legacy: bool = False,
    ):
        self._squares = _grid("squares", squares, 2)
        self._square_size = check_positive("square_size", square_size)
        self._marker_size = check_positive("marker_size", marker_size)
        if not self._marker_size < self._square_size:
            raise ValueError(
                f"marker_size must be < square_size ({self._square_size:g}); "
                f"got {self._marker_size:g}"
            )
        if not isinstance(legacy, bool):
            raise TypeError(f"legacy must be a bool; got {type(legacy).__name__}")
        self._legacy = legacy
        self._dictionary = _dictionary_name(dictionary)
        cols, rows = self._squares
        needed = cols * rows // 2
        available = self.aruco_dictionary().bytesList.shape[0]
        if needed > available:
            raise ValueError(
                f"dictionary must hold at least {needed} markers for {cols} x {rows} squares; "
                f"got {self._dictionary} with {available}"
            )
        row, col = np.divmod(np.arange((cols - 1) * (rows - 1)), cols - 1)
        points = np.stack([col + 1, row + 1, np.zeros_like(col)], axis=-1) * self._square_size
        points = points.astype(np.float64)
        points.flags.writeable = False
        self._points = points
        self._ids = np.arange(len(points))
        self._ids.flags.writeable = False
        self._cv_board = None

    @property
    def squares(self) -> tuple[int, int]:
        """``(cols, rows)`` of squares."""
        return self._squares

    @property
    def marker_size(self) -> float:
        return self._marker_size

    @property
    def dictionary(self) -> str:
        """The OpenCV dictionary's name, e.g. ``"DICT_6X6_250"``."""
        return self._dictionary

    @property
    def legacy(self) -> bool:
        return self._legacy

    def aruco_dictionary(self):
        """The ``cv2.aruco.Dictionary``."""
        aruco = _aruco()
        return aruco.getPredefinedDictionary(getattr(aruco, self._dictionary))

    def opencv_board(self):
        """The ``cv2.aruco.CharucoBoard`` of this board (made once, then shared)."""
        if self._cv_board is None:
            aruco = _aruco()
            board = aruco.CharucoBoard(
                self._squares, self._square_size, self._marker_size, self.aruco_dictionary()
            )
            if self._legacy:
                board.setLegacyPattern(True)
            self._cv_board = board
        return self._cv_board

    def _offset_squares(self) -> float:
        return 0.0

    def _draw(self, width, height, square_px, margin_px):
        # OpenCV centres the board in the image keeping its proportions; with the
        # image exactly the board plus twice the margin, squares start at margin_px.
        image = self.opencv_board().generateImage(
            (width, height), marginSize=margin_px, borderBits=1
        )
        return np.ascontiguousarray(image, dtype=np.uint8)

    def __repr__(self) -> str:
        legacy = ", legacy=True" if self._legacy else ""
        return (
            f"CharucoBoard(squares={self._squares}, square_size={self._square_size:g}, "
            f"marker_size={self._marker_size:g}, dictionary={self._dictionary!r}{legacy})"
        )

    def _key(self):
        return (self._squares, self._square_size, self._marker_size, self._dictionary, self._legacy)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CharucoBoard) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(("charuco",) + self._key())


def _dictionary_name(dictionary: Any) -> str:
    aruco = _aruco()
    if isinstance(dictionary, numbers.Integral) and not isinstance(dictionary, bool):
        for name in ARUCO_DICTIONARIES:
            if getattr(aruco, name) == int(dictionary):
                return name
        raise ValueError(
            f"dictionary must be one of OpenCV's predefined dictionary ids; got {int(dictionary)}"
        )
    if not isinstance(dictionary, str):
        raise TypeError(f"dictionary must be a name or an id; got {type(dictionary).__name__}")
    name = dictionary.strip().upper()
    if not name.startswith("DICT_"):
        name = "DICT_" + name
    if name not in ARUCO_DICTIONARIES:
        raise ValueError(
            f"dictionary must be one of {', '.join(ARUCO_DICTIONARIES)}; got {dictionary!r}"
        )
    return name

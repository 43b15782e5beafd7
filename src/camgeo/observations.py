"""Multi-view observations: which point is seen in which image, at which pixel.

Lives here: :class:`Observations`, the one structure that multi-view data
travels in (docs/architecture.md, "Multi-view data"): the
correspondence finder produces it, triangulation and bundle adjustment
consume it. It is NumPy-only bookkeeping. Does not live here: finding the
correspondences (``reconstruction/``), the 3D points and the cameras
themselves (triangulation, ``camera/``), and reading or writing files (``io/``).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from camgeo import _backend
from camgeo._validation import check_same_size, shape_error

__all__ = ["Observations", "check_observation_counts"]


def _to_numpy(name: str, value: Any, kind: str, spec: str) -> np.ndarray:
    if type(value) is np.ndarray:
        return value
    if isinstance(value, str | bytes) or value is None:
        raise TypeError(f"{name} must be {kind}; got {type(value).__name__}")
    try:
        return _backend.to_numpy(value)
    except ValueError:  # a ragged nested sequence
        raise shape_error(name, spec, "a ragged sequence") from None


def _as_index_array(name: str, value: Any) -> np.ndarray:
    """A 1-D int64 copy of ``value``; integer dtypes only (an empty array of any real dtype too).

    Floats are refused even when they hold integral values, so that nothing is
    silently truncated; bools are refused so that a mask is not read as indices.
    """
    array = _to_numpy(name, value, "an integer array", "(M,)")
    if array.ndim != 1:
        raise shape_error(name, "(M,)", array)
    empty_real = array.size == 0 and array.dtype.kind in "iuf"
    if array.dtype.kind not in "iu" and not empty_real:
        raise TypeError(f"{name} must be an integer array; got dtype {array.dtype}")
    if array.dtype.kind == "u" and array.size and array.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{name} must be < 2**63; got {array.max()}")
    result = array.astype(np.int64, copy=True)
    if not result.size or result.min() >= 0:
        return result
    negative = np.flatnonzero(result < 0)
    if negative.size:
        position = int(negative[0])
        raise ValueError(f"{name} must be >= 0; got {result[position]} at position {position}")
    return result


def _as_pixels(name: str, value: Any) -> np.ndarray:
    """A (M, 2) float64 copy of ``value``, finite; ``[]`` counts as (0, 2)."""
    array = _to_numpy(name, value, "a real-valued array", "(M, 2)")
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a real-valued array; got dtype {array.dtype}")
    if array.shape == (0,):
        array = array.reshape(0, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise shape_error(name, "(M, 2)", array)
    result = array.astype(np.float64, copy=True)
    if not np.isfinite(result).all():
        bad = int(np.count_nonzero(~np.isfinite(result)))
        raise ValueError(f"{name} must be finite; got {bad} NaN or infinite values")
    return result


def _as_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int; got {type(value).__name__}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0; got {value}")
    return int(value)


def _check_below(name: str, indices: np.ndarray, limit: int, limit_name: str) -> None:
    if not indices.size or indices.max() < limit:
        return
    above = np.flatnonzero(indices >= limit)
    if above.size:
        position = int(above[0])
        raise ValueError(
            f"{name} must be < {limit_name}={limit}; got {indices[position]} at position {position}"
        )


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _groups(indices: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(order, offsets): ``order[offsets[k]:offsets[k + 1]]`` are the positions with index k,
    in increasing position (a stable sort)."""
    order = np.argsort(indices, kind="stable")
    offsets = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(np.bincount(indices, minlength=count), out=offsets[1:])
    return _readonly(order), _readonly(offsets)


@dataclass(frozen=True, eq=False, repr=False)
class Observations:
    """Observations of 3D points in images: point ``point_idx[k]`` is seen in image
    ``image_idx[k]`` at pixel ``pixels[k]``.

    Parameters
    ----------
    point_idx : array_like of int, shape (M,)
        Index of the observed point, in ``[0, num_points)``.
    image_idx : array_like of int, shape (M,)
        Index of the image it is observed in, in ``[0, num_images)``.
    pixels : array_like, shape (M, 2)
        Where it is observed: ``(u, v)`` pixels, ``u`` right, ``v`` down,
        ``(0, 0)`` at the centre of the top-left pixel. Stored as float64.
    num_points : int, optional
        Number of points; by default ``max(point_idx) + 1`` (0 when M = 0).
    num_images : int, optional
        Number of images; by default ``max(image_idx) + 1`` (0 when M = 0).

    Attributes
    ----------
    point_idx, image_idx : ndarray of int64, shape (M,)
        Read-only copies of the indices.
    pixels : ndarray of float64, shape (M, 2)
        Read-only copy of the pixels.
    num_points, num_images : int
        As given, or inferred.

    Raises
    ------
    TypeError
        If an index array is not of an integer dtype (floats and bools are
        refused), ``pixels`` is not real-valued, or a count is not an int.
    ValueError
        If the shapes or lengths are wrong, an index is out of range, a pixel
        is not finite, or a (point, image) pair appears twice.

    Examples
    --------
    >>> obs = Observations.from_tracks([{0: (10.0, 20.0), 1: (12.0, 21.0)}, {1: (5.0, 5.0)}])
    >>> obs
    Observations(M=3, points=2, images=2, mean track length=1.50)
    >>> obs.track_lengths(), obs.counts_per_image()
    (array([2, 1]), array([1, 2]))

    See docs/reconstruction.md, "Observations".
    """

    point_idx: np.ndarray
    image_idx: np.ndarray
    pixels: np.ndarray
    num_points: int | None = None
    num_images: int | None = None

    def __post_init__(self) -> None:
        point_idx = _as_index_array("point_idx", self.point_idx)
        image_idx = _as_index_array("image_idx", self.image_idx)
        pixels = _as_pixels("pixels", self.pixels)
        if not point_idx.shape[0] == image_idx.shape[0] == pixels.shape[0]:
            check_same_size(
                {
                    "point_idx": {"M": point_idx.shape[0]},
                    "image_idx": {"M": image_idx.shape[0]},
                    "pixels": {"M": pixels.shape[0]},
                }
            )
        num_points = self._count("num_points", self.num_points, point_idx)
        num_images = self._count("num_images", self.num_images, image_idx)
        # An inferred count is above every index.
        if self.num_points is not None:
            _check_below("point_idx", point_idx, num_points, "num_points")
        if self.num_images is not None:
            _check_below("image_idx", image_idx, num_images, "num_images")
        self._check_unique(point_idx, image_idx, num_images)
        object.__setattr__(self, "point_idx", _readonly(point_idx))
        object.__setattr__(self, "image_idx", _readonly(image_idx))
        object.__setattr__(self, "pixels", _readonly(pixels))
        object.__setattr__(self, "num_points", num_points)
        object.__setattr__(self, "num_images", num_images)

    @staticmethod
    def _count(name: str, value: Any, indices: np.ndarray) -> int:
        if value is None:
            return int(indices.max()) + 1 if indices.size else 0
        return _as_count(name, value)

    @staticmethod
    def _check_unique(point_idx: np.ndarray, image_idx: np.ndarray, num_images: int) -> None:
        if point_idx.size < 2:
            return
        if point_idx.max() < 2**62 // max(num_images, 1):
            # The pairs as one key each (no overflow below that bound): sorted, a repeat is
            # a key equal to its neighbour.
            keys = point_idx * num_images + image_idx
            keys.sort()
            if not (keys[1:] == keys[:-1]).any():
                return
        # lexsort is stable: within one (point, image) pair the positions increase.
        order = np.lexsort((image_idx, point_idx))
        p, i = point_idx[order], image_idx[order]
        repeat = np.flatnonzero((p[1:] == p[:-1]) & (i[1:] == i[:-1])) + 1
        if repeat.size == 0:
            return
        # The earliest position that repeats an earlier pair, and that pair's first position.
        k = repeat[np.argmin(order[repeat])]
        start = k
        while start > 0 and p[start - 1] == p[k] and i[start - 1] == i[k]:
            start -= 1
        raise ValueError(
            "point_idx and image_idx must not repeat a (point, image) pair; "
            f"(point_idx={p[k]}, image_idx={i[k]}) appears at positions {order[start]} "
            f"and {order[k]}"
        )

    # --- conversions ---------------------------------------------------------------

    @classmethod
    def from_tracks(cls, tracks: Sequence[Any], num_images: int | None = None) -> Observations:
        """Build from one track per point; the point index is the track's position.

        Parameters
        ----------
        tracks : sequence, length num_points
            ``tracks[j]`` lists the observations of point ``j``, either as a
            mapping ``{image_idx: (u, v)}`` or as a sequence of
            ``(image_idx, u, v)`` triples. An empty track is a point that is
            never observed. ``image_idx`` must be an int (a NumPy integer
            serves; a float is refused, so a float ``(K, 3)`` array is too);
            ``(u, v)`` are pixels.
        num_images : int, optional
            Number of images; by default the largest image index + 1.

        Returns
        -------
        Observations
            With ``num_points = len(tracks)``, ordered by point, then as each
            track lists its observations.

        Raises
        ------
        TypeError
            If ``tracks`` or a track is not a sequence or mapping, or an image
            index is not an int.
        ValueError
            If an entry is not ``(image_idx, u, v)``, or the observations break
            the constructor's rules (a repeated image within a track).

        Examples
        --------
        >>> Observations.from_tracks([[(0, 1.0, 2.0), (2, 3.0, 4.0)]]).image_idx
        array([0, 2])
        """
        if isinstance(tracks, str | bytes | Mapping) or not isinstance(tracks, Sequence):
            raise TypeError(f"tracks must be a sequence of tracks; got {type(tracks).__name__}")
        point_idx: list[int] = []
        image_idx: list[int] = []
        pixels: list[Any] = []
        for j, track in enumerate(tracks):
            if isinstance(track, Mapping):
                entries = [(f"tracks[{j}][{image!r}]", image, uv) for image, uv in track.items()]
                for where, _, uv in entries:
                    if not _is_sized(uv) or len(uv) != 2:
                        raise ValueError(f"{where} must be a pixel (u, v); got {uv!r}")
            elif _is_sized(track):
                entries = []
                for k, entry in enumerate(track):
                    if not _is_sized(entry) or len(entry) != 3:
                        raise ValueError(
                            f"tracks[{j}][{k}] must be (image_idx, u, v); got {entry!r}"
                        )
                    entries.append((f"tracks[{j}][{k}]", entry[0], entry[1:]))
            else:
                raise TypeError(
                    f"tracks[{j}] must be a mapping {{image_idx: (u, v)}} or a sequence of "
                    f"(image_idx, u, v); got {type(track).__name__}"
                )
            for where, image, uv in entries:
                if isinstance(image, bool) or not isinstance(image, numbers.Integral):
                    raise TypeError(f"{where} image_idx must be an int; got {type(image).__name__}")
                point_idx.append(j)
                image_idx.append(int(image))
                pixels.append(tuple(uv))
        return cls(
            np.asarray(point_idx, dtype=np.int64),
            np.asarray(image_idx, dtype=np.int64),
            pixels,
            num_points=len(tracks),
            num_images=num_images,
        )

    def to_tracks(self) -> list[dict[int, tuple[float, float]]]:
        """One track per point: ``[{image_idx: (u, v)}, ...]``, of length ``num_points``.

        Returns
        -------
        list of dict of int to (float, float)
            ``tracks[j]`` maps each image that sees point ``j`` to its ``(u, v)``
            pixel, in the order of the observations; ``{}`` for an unobserved
            point. ``Observations.from_tracks(obs.to_tracks()) == obs``.

        Examples
        --------
        >>> Observations([1, 1], [0, 3], [[1.0, 2.0], [3.0, 4.0]]).to_tracks()
        [{}, {0: (1.0, 2.0), 3: (3.0, 4.0)}]
        """
        order, offsets = self._by_point
        images = self.image_idx[order].tolist()
        pixels = self.pixels[order].tolist()
        bounds = offsets.tolist()
        return [
            {image: (u, v) for image, (u, v) in zip(images[a:b], pixels[a:b], strict=True)}
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]

    @classmethod
    def from_per_image(
        cls, per_image: Sequence[Any], num_points: int | None = None
    ) -> Observations:
        """Build from what each image sees: ``per_image[i] = (point_idx, pixels)``.

        Parameters
        ----------
        per_image : sequence, length num_images
            ``per_image[i]`` is a pair ``(point_idx (K,), pixels (K, 2))`` for
            image ``i``: the integer indices of the points it sees and their
            ``(u, v)`` pixels. K may differ between images and may be 0.
        num_points : int, optional
            Number of points; by default the largest point index + 1.

        Returns
        -------
        Observations
            With ``num_images = len(per_image)``, ordered by image, then as
            each image lists its points.

        Raises
        ------
        TypeError
            If an entry is not a pair, or its indices are not integers.
        ValueError
            If an entry's shapes are wrong or its two lengths differ, a pixel
            is not finite, or a point appears twice in one image.

        Examples
        --------
        >>> obs = Observations.from_per_image([([0, 1], [[1.0, 2.0], [3.0, 4.0]]), ([], [])])
        >>> obs.num_images, obs.image_idx
        (2, array([0, 0]))
        """
        if isinstance(per_image, str | bytes | Mapping) or not isinstance(per_image, Sequence):
            raise TypeError(
                "per_image must be a sequence of (point_idx, pixels); "
                f"got {type(per_image).__name__}"
            )
        point_idx, pixels = [], []
        for i, entry in enumerate(per_image):
            if isinstance(entry, str | bytes) or not isinstance(entry, Sequence) or len(entry) != 2:
                raise TypeError(
                    f"per_image[{i}] must be a pair (point_idx, pixels); got {type(entry).__name__}"
                )
            indices = _as_index_array(f"per_image[{i}] point_idx", entry[0])
            image_pixels = _as_pixels(f"per_image[{i}] pixels", entry[1])
            check_same_size(
                {
                    f"per_image[{i}] point_idx": {"K": indices.shape[0]},
                    f"per_image[{i}] pixels": {"K": image_pixels.shape[0]},
                }
            )
            point_idx.append(indices)
            pixels.append(image_pixels)
        sizes = [len(indices) for indices in point_idx]
        return cls(
            np.concatenate(point_idx) if point_idx else np.zeros(0, dtype=np.int64),
            np.repeat(np.arange(len(per_image), dtype=np.int64), sizes),
            np.concatenate(pixels) if pixels else np.zeros((0, 2)),
            num_points=num_points,
            num_images=len(per_image),
        )

    def per_image(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """What each image sees: a list of length ``num_images`` of ``(point_idx, pixels)``.

        Returns
        -------
        list of (ndarray of int64 (K,), ndarray of float64 (K, 2))
            For image ``i``: the points it sees and their ``(u, v)`` pixels, in
            the order of the observations; empty arrays for an image that sees
            nothing. ``Observations.from_per_image(obs.per_image()) == obs``.

        Examples
        --------
        >>> Observations([0, 1], [1, 1], [[1.0, 2.0], [3.0, 4.0]]).per_image()[1][0]
        array([0, 1])
        """
        return [self.for_image(i) for i in range(self.num_images)]

    # --- queries -------------------------------------------------------------------

    def __len__(self) -> int:
        """M, the number of observations."""
        return int(self.point_idx.shape[0])

    @cached_property
    def _by_image(self) -> tuple[np.ndarray, np.ndarray]:
        return _groups(self.image_idx, self.num_images)

    @cached_property
    def _by_point(self) -> tuple[np.ndarray, np.ndarray]:
        return _groups(self.point_idx, self.num_points)

    def for_image(self, image_idx: int) -> tuple[np.ndarray, np.ndarray]:
        """The points that image ``image_idx`` sees.

        Parameters
        ----------
        image_idx : int
            In ``[0, num_images)``.

        Returns
        -------
        point_idx : ndarray of int64, shape (K,)
            The points it sees, in the order of the observations.
        pixels : ndarray of float64, shape (K, 2)
            Where: ``(u, v)`` pixels in that image.

        Raises
        ------
        TypeError
            If ``image_idx`` is not an int.
        ValueError
            If ``image_idx`` is out of range.

        Examples
        --------
        >>> Observations([0, 1, 1], [0, 0, 1], [[1.0, 1], [2, 2], [3, 3]]).for_image(0)[0]
        array([0, 1])
        """
        i = _check_item("image_idx", image_idx, self.num_images, "num_images")
        order, offsets = self._by_image
        rows = order[offsets[i] : offsets[i + 1]]
        return self.point_idx[rows], self.pixels[rows]

    def for_point(self, point_idx: int) -> tuple[np.ndarray, np.ndarray]:
        """The images that see point ``point_idx`` (its track).

        Parameters
        ----------
        point_idx : int
            In ``[0, num_points)``.

        Returns
        -------
        image_idx : ndarray of int64, shape (K,)
            The images that see it, in the order of the observations.
        pixels : ndarray of float64, shape (K, 2)
            Where: ``(u, v)`` pixels in each of those images.

        Raises
        ------
        TypeError
            If ``point_idx`` is not an int.
        ValueError
            If ``point_idx`` is out of range.

        Examples
        --------
        >>> Observations([0, 1, 1], [0, 0, 1], [[1.0, 1], [2, 2], [3, 3]]).for_point(1)[0]
        array([0, 1])
        """
        j = _check_item("point_idx", point_idx, self.num_points, "num_points")
        order, offsets = self._by_point
        rows = order[offsets[j] : offsets[j + 1]]
        return self.image_idx[rows], self.pixels[rows]

    def subset(self, mask_or_indices: Any) -> Observations:
        """The observations selected by a boolean mask or by positions.

        Parameters
        ----------
        mask_or_indices : array_like of bool, shape (M,), or of int, shape (K,)
            A mask over the observations (e.g. RANSAC inliers), or the
            positions to keep, in ``[0, M)``, in the order wanted (a position
            given twice would repeat a (point, image) pair and is refused).

        Returns
        -------
        Observations
            The selection, with the same ``num_points`` and ``num_images``.

        Raises
        ------
        TypeError
            If the selection is neither boolean nor integer.
        ValueError
            If a mask's length is not M, a position is out of range, or a
            position is repeated.

        Examples
        --------
        >>> obs = Observations([0, 1, 2], [0, 0, 1], [[1.0, 1], [2, 2], [3, 3]])
        >>> obs.subset([True, False, True]).point_idx, obs.subset([2, 0]).point_idx
        (array([0, 2]), array([2, 0]))
        """
        name = "mask_or_indices"
        selection = _backend.to_numpy(mask_or_indices)
        if selection.dtype == bool:
            if selection.ndim != 1:
                raise shape_error(name, "(M,)", selection)
            check_same_size({"observations": {"M": len(self)}, name: {"M": selection.shape[0]}})
            rows = np.flatnonzero(selection)
        else:
            rows = _as_index_array(name, selection)
            _check_below(name, rows, len(self), "M")
            counts = np.bincount(rows, minlength=len(self))
            if rows.size and counts.max() > 1:
                twice = int(np.argmax(counts > 1))
                raise ValueError(f"{name} must not repeat a position; got {twice} twice or more")
        return Observations(
            self.point_idx[rows],
            self.image_idx[rows],
            self.pixels[rows],
            num_points=self.num_points,
            num_images=self.num_images,
        )

    def track_lengths(self) -> np.ndarray:
        """The number of images that see each point: ndarray of int64, shape (num_points,).

        Examples
        --------
        >>> Observations([0, 0, 2], [0, 1, 1], [[1.0, 1], [2, 2], [3, 3]]).track_lengths()
        array([2, 0, 1])
        """
        return np.bincount(self.point_idx, minlength=self.num_points).astype(np.int64)

    def counts_per_image(self) -> np.ndarray:
        """The number of points each image sees: ndarray of int64, shape (num_images,).

        Examples
        --------
        >>> Observations([0, 0, 2], [0, 1, 1], [[1.0, 1], [2, 2], [3, 3]]).counts_per_image()
        array([1, 2])
        """
        return np.bincount(self.image_idx, minlength=self.num_images).astype(np.int64)

    def _canonical(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        order = np.lexsort((self.image_idx, self.point_idx))
        return self.point_idx[order], self.image_idx[order], self.pixels[order]

    def __eq__(self, other: object) -> bool:
        """Same counts and the same set of (point, image, pixel) observations, in any order."""
        if not isinstance(other, Observations):
            return NotImplemented
        if (self.num_points, self.num_images, len(self)) != (
            other.num_points,
            other.num_images,
            len(other),
        ):
            return False
        return all(
            np.array_equal(a, b) for a, b in zip(self._canonical(), other._canonical(), strict=True)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays: not hashable

    def __repr__(self) -> str:
        """M, the counts, and the mean track length over the points that are observed."""
        observed = int(np.count_nonzero(self.track_lengths()))
        mean = len(self) / observed if observed else 0.0
        return (
            f"Observations(M={len(self)}, points={self.num_points}, images={self.num_images}, "
            f"mean track length={mean:.2f})"
        )


def _is_sized(value: Any) -> bool:
    return isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes)


def _check_item(name: str, value: Any, count: int, count_name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int; got {type(value).__name__}")
    if not 0 <= value < count:
        raise ValueError(f"{name} must be in [0, {count_name}={count}); got {value}")
    return int(value)


def check_observation_counts(
    observations: Observations, *, num_points: int | None = None, num_images: int | None = None
) -> None:
    """Refuse ``observations`` whose counts disagree with the points and cameras given.

    A count that ``Observations`` inferred (``max(index) + 1``) may be smaller
    than the number of points or cameras (the last ones unobserved); any
    other count must equal it: ``observations.num_points=25 but points_world
    has 20 points``.
    """
    for attribute, indices, given, what in (
        ("num_points", observations.point_idx, num_points, "points_world has {} points"),
        ("num_images", observations.image_idx, num_images, "cameras has {} cameras"),
    ):
        count = getattr(observations, attribute)
        if given is None or count == given:
            continue
        inferred = int(indices.max()) + 1 if indices.size else 0
        if count == inferred and count < given:
            continue
        raise ValueError(
            f"observations.{attribute}={count} but {what.format(given)}; they must agree"
        )

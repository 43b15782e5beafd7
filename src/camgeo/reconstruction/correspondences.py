"""Correspondences across N images: features, ratio-test and mutual matching, geometric
verification, and tracks linked by union-find, returned as :class:`camgeo.Observations`.

Features come from OpenCV (SIFT by default, ORB as an option). A pair's
matches are verified with :func:`~camgeo.epipolar.find_fundamental_matrix`;
where that reports a planar scene or a pure rotation (F is not determined)
:func:`~camgeo.epipolar.find_homography` verifies them instead. Tracks: every
verified match is an edge between two keypoints; edges are merged in order of
descriptor distance (best first) with a union-find that refuses a merge that
would put two keypoints of one image in one track (a conflicting track is
split where its weakest link is), so that every track has at most one
observation per image.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from camgeo._results import Result
from camgeo._validation import as_rng, check_choice, check_positive, shape_error
from camgeo.epipolar.estimate import find_fundamental_matrix, find_homography
from camgeo.observations import Observations

__all__ = ["CorrespondenceResult", "find_image_correspondences"]


@dataclass(frozen=True, repr=False)
class CorrespondenceResult(Result):
    """Tracks across images and the pairwise matches they come from.

    Attributes
    ----------
    observations : Observations
        One row per (track, image): ``point_idx`` the track, ``image_idx``
        the image, ``pixels`` (x, y) the keypoint; tracks of length >= 2.
    keypoints : list of ndarray, shape (K_i, 2)
        Every image's keypoints (pixels).
    matches : dict of (i, j) -> ndarray of int, shape (M, 2)
        Verified matches of each pair ``i < j``: keypoint indices in image
        ``i`` and image ``j``.
    pair_reasons : dict of (i, j) -> str
        Why a pair has no verified matches ("" for the kept pairs).
    num_conflicts : int
        Matches left out of the tracks because they would have joined two
        keypoints of one image.
    success : bool
        At least one track was found.
    reason : str
        Why there is no track ("" when there is one).
    """

    observations: Observations
    keypoints: list
    matches: dict
    pair_reasons: dict = field(default_factory=dict)
    num_conflicts: int = 0

    @property
    def num_tracks(self) -> int:
        return int(self.observations.num_points)

    @property
    def success(self) -> bool:
        return self.num_tracks > 0

    @property
    def reason(self) -> str:
        if self.success:
            return ""
        return "no tracks: every match conflicts" if self.matches else "no pair of images matches"

    def track_lengths(self) -> np.ndarray:
        """Images per track, shape (num_tracks,)."""
        return np.bincount(self.observations.point_idx, minlength=self.num_tracks)

    def _repr_fields(self) -> str:
        lengths = self.track_lengths()
        return (
            f"images={len(self.keypoints)}, tracks={self.num_tracks}, "
            f"of 3+ views={int(np.count_nonzero(lengths >= 3))}, pairs={len(self.matches)}, "
            f"conflicts={self.num_conflicts}"
        )


def _gray(name, image):
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    array = np.asarray(image)
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] not in (1, 3, 4)):
        raise shape_error(name, "(H, W) or (H, W, C)", array)
    if array.dtype.kind in "ui":
        array = array.clip(0, 255).astype(np.uint8)
    elif array.dtype.kind == "f":  # floats in [0, 1]
        array = (np.clip(np.nan_to_num(array), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    elif array.dtype != np.uint8:
        raise TypeError(f"{name} must be a real-valued image; got dtype {array.dtype}")
    if array.ndim == 3:
        code = {1: None, 3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}[array.shape[2]]
        array = array[..., 0] if code is None else cv2.cvtColor(array, code)
    return np.ascontiguousarray(array)


def _match(desc1, desc2, norm, ratio, mutual):
    """Indices (M, 2) and distances (M,) of ratio-test (and mutual) matches 1 -> 2."""
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    if desc1 is None or desc2 is None or len(desc1) < 2 or len(desc2) < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    matcher = cv2.BFMatcher(norm)
    knn = matcher.knnMatch(desc1, desc2, k=2)
    pairs, dists = [], []
    for candidates in knn:
        if len(candidates) == 2 and candidates[0].distance < ratio * candidates[1].distance:
            pairs.append((candidates[0].queryIdx, candidates[0].trainIdx))
            dists.append(candidates[0].distance)
    pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    dists = np.array(dists, dtype=np.float64)
    if mutual and len(pairs):
        back = matcher.match(desc2, desc1)
        best_back = np.full(len(desc2), -1, dtype=np.int64)
        for m in back:
            best_back[m.queryIdx] = m.trainIdx
        keep = best_back[pairs[:, 1]] == pairs[:, 0]
        pairs, dists = pairs[keep], dists[keep]
    return pairs, dists


def find_image_correspondences(
    images: Any,
    *,
    features: str = "sift",
    max_features: int = 4000,
    ratio: float = 0.8,
    mutual: bool = True,
    verify: bool = True,
    threshold_px: float = 1.0,
    min_matches: int = 15,
    rng: Any = None,
) -> CorrespondenceResult:
    """Match N images pairwise and link the matches into tracks across them.

    Parameters
    ----------
    images : sequence of ndarray, each (H, W) or (H, W, C)
        Two or more images (BGR as OpenCV reads them, or gray); uint8, or
        floats scaled to [0, 1].
    features : {"sift", "orb"}
        OpenCV's SIFT (L2 matching) or ORB (Hamming matching).
    max_features : int
        Most keypoints per image.
    ratio : float
        Lowe's ratio test: the best match must be closer than ``ratio``
        times the second best, in (0, 1].
    mutual : bool
        Keep a match only if it is also the best match the other way.
    verify : bool
        Keep only the matches consistent with a fundamental matrix (or a
        homography, for a planar scene or a pure rotation) at
        ``threshold_px``.
    min_matches : int
        Pairs with fewer (verified) matches are dropped.
    rng : numpy.random.Generator, int or None
        For the RANSAC of the verification.

    Returns
    -------
    CorrespondenceResult
        Tracks as :class:`~camgeo.Observations` (one keypoint per image and
        track at most), the keypoints and the verified pairwise matches.

    Raises
    ------
    ValueError
        Fewer than two images, an image of the wrong shape, an unknown
        ``features``, ``ratio`` outside (0, 1], ``threshold_px <= 0``.

    Examples
    --------
    >>> from camgeo.testing.render_scenes import make_rendered_scene
    >>> scene = make_rendered_scene(0, num_views=3)
    >>> result = find_image_correspondences([view.image for view in scene.views], rng=0)
    >>> bool(result.num_tracks > 50 and (result.track_lengths() == 3).any())
    True
    """
    # OpenCV loads on first use: it costs about 50 ms to import
    import cv2

    images = list(images)
    if len(images) < 2:
        raise ValueError(f"images must hold at least 2 images; got {len(images)}")
    check_choice("features", features, ("sift", "orb"))
    if not 0.0 < float(ratio) <= 1.0:
        raise ValueError(f"ratio must be in (0, 1]; got {ratio}")
    threshold_px = check_positive("threshold_px", threshold_px)
    rng = as_rng(rng)
    grays = [_gray(f"images[{i}]", image) for i, image in enumerate(images)]
    if features == "sift":
        detector, norm = cv2.SIFT_create(nfeatures=int(max_features)), cv2.NORM_L2
    else:
        detector, norm = cv2.ORB_create(nfeatures=int(max_features)), cv2.NORM_HAMMING
    keypoints, descriptors = [], []
    for gray in grays:
        kps, desc = detector.detectAndCompute(gray, None)
        keypoints.append(np.array([kp.pt for kp in kps], dtype=np.float64).reshape(-1, 2))
        descriptors.append(desc)
    # OpenCV's keypoint coordinates put (0, 0) at the centre of the top-left pixel, as camgeo.
    matches, reasons, edges = {}, {}, []
    n = len(images)
    for i in range(n):
        for j in range(i + 1, n):
            pairs, dists = _match(descriptors[i], descriptors[j], norm, ratio, mutual)
            if verify and len(pairs) >= max(min_matches, 8):
                p1, p2 = keypoints[i][pairs[:, 0]], keypoints[j][pairs[:, 1]]
                fit = find_fundamental_matrix(p1, p2, threshold_px=threshold_px, rng=rng)
                if not fit.success and fit.degeneracy:
                    fit = find_homography(p1, p2, threshold_px=threshold_px, rng=rng)
                if fit.success:
                    pairs, dists = pairs[fit.inlier_mask], dists[fit.inlier_mask]
                else:
                    pairs, dists = pairs[:0], dists[:0]
                    reasons[(i, j)] = fit.reason
            if len(pairs) < min_matches:
                reasons.setdefault((i, j), f"{len(pairs)} matches; at least {min_matches} needed")
                continue
            matches[(i, j)] = pairs
            reasons[(i, j)] = ""
            edges.extend(
                (d, i, a, j, b) for d, (a, b) in zip(dists.tolist(), pairs.tolist(), strict=True)
            )
    observations, conflicts = _tracks(edges, keypoints, n)
    return CorrespondenceResult(observations, keypoints, matches, reasons, conflicts)


def _tracks(edges, keypoints, num_images):
    """Union-find over (image, keypoint) nodes, best edges first, one keypoint per image."""
    offsets = np.concatenate([[0], np.cumsum([len(k) for k in keypoints])])
    parent = list(range(int(offsets[-1])))
    images_of = {}  # root -> {image: keypoint node}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    conflicts = 0
    for _, i, a, j, b in sorted(edges):
        u, v = find(int(offsets[i]) + a), find(int(offsets[j]) + b)
        if u == v:
            continue
        su = images_of.get(u, {i: int(offsets[i]) + a})
        sv = images_of.get(v, {j: int(offsets[j]) + b})
        if su.keys() & sv.keys():
            conflicts += 1
            continue
        if len(su) < len(sv):
            u, v, su, sv = v, u, sv, su
        parent[v] = u
        su.update(sv)
        images_of[u] = su
        images_of.pop(v, None)
    point_idx, image_idx, pixels = [], [], []
    for track, members in enumerate(m for m in images_of.values() if len(m) >= 2):
        for image, node in sorted(members.items()):
            point_idx.append(track)
            image_idx.append(image)
            pixels.append(keypoints[image][node - int(offsets[image])])
    num_tracks = (point_idx[-1] + 1) if point_idx else 0
    observations = Observations(
        np.array(point_idx, dtype=np.int64),
        np.array(image_idx, dtype=np.int64),
        np.array(pixels, dtype=np.float64).reshape(-1, 2),
        num_points=num_tracks,
        num_images=num_images,
    )
    return observations, conflicts

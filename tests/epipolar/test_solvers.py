"""Minimal solvers, the PoseLib way: ground truth among the solutions, constraints, counts."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.epipolar import essential_from_pose, fundamental_7pt, fundamental_8pt, relpose_5pt
from camgeo.epipolar.solvers import essential_8pt, homography_4pt
from camgeo.epipolar.solvers._fundamental_7pt import MAX_SOLUTIONS as MAX_7PT
from camgeo.epipolar.solvers._relpose_5pt import MAX_SOLUTIONS as MAX_5PT
from camgeo.lie import Pose, so3


def _batch(rng, s, n, *, angle=0.3):
    """S random relative poses and n points in front of both cameras (rays)."""
    rotations = np.asarray(so3.exp(rng.normal(0.0, angle, (s, 3))))
    translations = rng.normal(size=(s, 3))
    translations /= np.linalg.norm(translations, axis=1, keepdims=True)
    points = rng.uniform(-1, 1, (s, n, 3)) + [0.0, 0.0, 6.0]
    points2 = np.einsum("sij,snj->sni", rotations, points) + translations[:, None]
    return rotations, translations, points, points2


def _unit(e):
    return e / np.linalg.norm(e, axis=(-2, -1), keepdims=True)


def _distance_up_to_sign(candidates, truth):
    return np.minimum(
        np.abs(candidates - truth).max(axis=(-2, -1)), np.abs(candidates + truth).max(axis=(-2, -1))
    )


def test_relpose_5pt_recovers_ground_truth_and_satisfies_constraints(rng):
    rotations, translations, points, points2 = _batch(rng, 300, 5)
    essentials, counts = relpose_5pt(points, points2)
    assert essentials.shape == (300, MAX_5PT, 3, 3) and counts.shape == (300,)
    assert counts.max() <= MAX_5PT and counts.min() >= 1
    truth = np.stack(
        [
            _unit(essential_from_pose(Pose(r, t)))
            for r, t in zip(rotations, translations, strict=True)
        ]
    )
    distance = _distance_up_to_sign(essentials, truth[:, None])
    distance[np.arange(MAX_5PT)[None] >= counts[:, None]] = np.inf
    assert np.quantile(distance.min(axis=1), 0.99) < 1e-8
    valid = np.arange(MAX_5PT)[None] < counts[:, None]
    e = essentials[valid]
    # Rounding grows with the conditioning of the sample: most solutions are exact to 1e-13,
    # the worst conditioned of 300 random samples to about 1e-9.
    det = np.abs(np.linalg.det(e))
    assert np.quantile(det, 0.9) < 1e-12 and np.quantile(det, 0.99) < 1e-10 and det.max() < 1e-7
    trace = np.trace(e @ np.swapaxes(e, -1, -2), axis1=-2, axis2=-1)
    cubic = 2 * e @ np.swapaxes(e, -1, -2) @ e - trace[:, None, None] * e
    assert np.quantile(np.abs(cubic).max(axis=(1, 2)), 0.9) < 1e-12
    assert np.abs(cubic).max() < 1e-7
    rows = np.einsum("sni,skij,snj->skn", points2, essentials, points)
    rows /= np.linalg.norm(points2, axis=-1)[:, None] * np.linalg.norm(points, axis=-1)[:, None]
    assert np.abs(rows[valid]).max() < 1e-7
    assert np.all(essentials[~valid] == 0)


def test_relpose_5pt_pure_translation_and_unbatched(rng):
    """Regression (issue 7): a pure translation made the Groebner elimination singular."""
    points = rng.uniform(-1, 1, (5, 3)) + [0.0, 0.0, 5.0]
    essentials, count = relpose_5pt(points, points + [1.0, 0.0, 0.0])
    assert essentials.shape == (MAX_5PT, 3, 3) and 1 <= count <= MAX_5PT
    truth = _unit(essential_from_pose(Pose(np.eye(3), [1.0, 0.0, 0.0])))
    assert _distance_up_to_sign(essentials[:count], truth).min() < 1e-9


def test_relpose_5pt_degenerate_samples_have_no_solution(rng):
    points = rng.uniform(-1, 1, (2, 5, 3)) + [0.0, 0.0, 5.0]
    points[0, 1] = points[0, 0]  # a repeated correspondence: rank-deficient system
    points[1] = points[1, :1]  # all five the same
    _, counts = relpose_5pt(points, points + [1.0, 0.0, 0.0])
    assert counts.tolist() == [0, 0]


def test_relpose_5pt_rejects_wrong_shapes():
    with pytest.raises(ValueError, match="rays1"):
        relpose_5pt(np.ones((4, 3)), np.ones((4, 3)))
    with pytest.raises(ValueError, match="rays2"):
        relpose_5pt(np.ones((2, 5, 3)), np.ones((3, 5, 3)))


def _pixels(points, f=500.0):
    return f * points[..., :2] / points[..., 2:] + 320.0


def test_fundamental_7pt_recovers_ground_truth_rank_2(rng):
    rotations, translations, points, points2 = _batch(rng, 300, 7)
    x1, x2 = points[..., :2] / points[..., 2:], points2[..., :2] / points2[..., 2:]
    fundamentals, counts = fundamental_7pt(x1, x2)
    assert fundamentals.shape == (300, MAX_7PT, 3, 3)
    assert counts.max() <= MAX_7PT and counts.min() >= 1
    truth = np.stack(
        [
            _unit(essential_from_pose(Pose(r, t)))
            for r, t in zip(rotations, translations, strict=True)
        ]
    )
    distance = _distance_up_to_sign(fundamentals, truth[:, None])
    distance[np.arange(MAX_7PT)[None] >= counts[:, None]] = np.inf
    assert np.quantile(distance.min(axis=1), 0.99) < 1e-7
    valid = np.arange(MAX_7PT)[None] < counts[:, None]
    sv = np.linalg.svd(fundamentals[valid], compute_uv=False)
    assert np.all(sv[:, 2] < 1e-10 * sv[:, 0])


def test_fundamental_8pt_recovers_ground_truth_with_and_without_noise(rng):
    rotations, translations, points, points2 = _batch(rng, 1, 50)
    p1, p2 = _pixels(points[0]), _pixels(points2[0])
    K = np.array([[500.0, 0, 320], [0, 500, 320], [0, 0, 1]])
    truth = _unit(
        np.linalg.inv(K).T
        @ essential_from_pose(Pose(rotations[0], translations[0]))
        @ np.linalg.inv(K)
    )
    fundamental, valid = fundamental_8pt(p1, p2)
    assert bool(valid)
    assert _distance_up_to_sign(fundamental, truth) < 1e-9
    assert np.linalg.matrix_rank(fundamental, tol=1e-12) == 2
    noisy, valid = fundamental_8pt(p1 + rng.normal(0, 0.3, p1.shape), p2)
    h1, h2 = np.c_[p1, np.ones(50)], np.c_[p2, np.ones(50)]
    from camgeo.epipolar import sampson_distance

    assert bool(valid) and np.median(sampson_distance(noisy, p1, p2)) < 0.5
    assert h1.shape == h2.shape


def test_fundamental_8pt_batched_and_planar_is_degenerate(rng):
    _, _, points, points2 = _batch(rng, 3, 12)
    fundamentals, valid = fundamental_8pt(_pixels(points), _pixels(points2))
    assert fundamentals.shape == (3, 3, 3) and valid.shape == (3,) and valid.all()
    planar = points.copy()
    planar[..., 2] = 6.0  # a fronto-parallel plane seen by camera 1
    planar2 = planar @ np.eye(3).T + [0.5, 0.0, 0.0]
    _, valid = fundamental_8pt(_pixels(planar[0]), _pixels(planar2[0]))
    assert not bool(valid)


def test_fundamental_solvers_reject_bad_shapes():
    with pytest.raises(ValueError, match="points1"):
        fundamental_7pt(np.ones((6, 2)), np.ones((6, 2)))
    with pytest.raises(ValueError, match="N >= 8"):
        fundamental_8pt(np.ones((7, 2)), np.ones((7, 2)))
    with pytest.raises(ValueError, match="points2"):
        fundamental_8pt(np.ones((9, 2)), np.ones((9, 3)))


def test_essential_8pt_recovers_ground_truth_and_planar_is_degenerate(rng):
    rotations, translations, points, points2 = _batch(rng, 20, 12)
    for k in range(20):
        essential, valid = essential_8pt(points[k], points2[k])
        truth = _unit(essential_from_pose(Pose(rotations[k], translations[k])))
        assert valid and _distance_up_to_sign(essential, truth) < 1e-9
        np.testing.assert_allclose(np.linalg.svd(essential, compute_uv=False),
                                   [0.5**0.5, 0.5**0.5, 0.0], atol=1e-12)  # fmt: skip
    flat = points[0].copy()
    flat[:, 2] = 6.0  # a plane: the null space is not 1-D
    moved = flat @ rotations[0].T + translations[0]
    assert not essential_8pt(flat, moved)[1]


def test_homography_4pt_recovers_ground_truth_batched_and_unbatched(rng):
    s = 200
    src = rng.uniform(0, 640, (s, 4, 2))
    truth = np.eye(3) + rng.normal(0.0, 0.05, (s, 3, 3)) * [
        [1, 1, 100],
        [1, 1, 100],
        [1e-4, 1e-4, 0],
    ]
    mapped = np.einsum("sij,snj->sni", truth, np.concatenate([src, np.ones((s, 4, 1))], axis=-1))
    dst = mapped[..., :2] / mapped[..., 2:]
    homographies, valid = homography_4pt(src, dst)
    assert homographies.shape == (s, 3, 3) and valid.shape == (s,) and valid.all()
    np.testing.assert_allclose(homographies, truth / truth[:, 2:, 2:], rtol=0, atol=1e-6)
    single, single_valid = homography_4pt(src[0], dst[0])
    assert single.shape == (3, 3) and bool(single_valid)
    np.testing.assert_array_equal(single, homographies[0])
    src[0, 2] = 0.5 * (src[0, 0] + src[0, 1])  # three collinear points
    assert not homography_4pt(src, dst)[1][0]


def test_homography_4pt_rejects_bad_shapes():
    with pytest.raises(ValueError, match="pixels1 must have shape"):
        homography_4pt(np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="pixels2 has S=2"):
        homography_4pt(np.zeros((3, 4, 2)), np.zeros((2, 4, 2)))

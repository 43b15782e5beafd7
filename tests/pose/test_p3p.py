"""P3P (Lambda Twist), tested as PoseLib tests minimal solvers.

The ground truth is among the solutions, every solution satisfies the
constraints (points on their rays, in front, distances preserved), and the
number of solutions is at most the documented maximum.
"""

from __future__ import annotations

import numpy as np
import pytest

import camgeo
from camgeo import Pose
from camgeo.pose import PoseSolutions, p3p
from camgeo.pose.solvers._p3p import MAX_SOLUTIONS, p3p_kernel
from camgeo.testing import random_pose


def _problems(rng, num, *, distance=6.0, spread=1.0):
    """Random P3P problems: poses, world points (S, 3, 3), unit rays (S, 3, 3)."""
    cam_from_world = random_pose(rng, (num,), translation_scale=0.5)
    rotation = np.asarray(cam_from_world.rotation)
    translation = np.asarray(cam_from_world.translation) + [0.0, 0.0, distance]
    points = rng.uniform(-spread, spread, (num, 3, 3))
    points_cam = np.einsum("sij,snj->sni", rotation, points) + translation[:, None]
    rays = points_cam / np.linalg.norm(points_cam, axis=-1, keepdims=True)
    return Pose(rotation, translation, assume_valid=True), points, rays


def _errors_to_truth(solutions: PoseSolutions, truth: Pose):
    """Per problem, the smallest rotation and translation error over its valid solutions."""
    rot = np.asarray(solutions.cam_from_world.rotation_angle_to(truth[:, None]))
    trans = np.asarray(solutions.cam_from_world.translation_distance_to(truth[:, None]))
    rot = np.where(solutions.valid, rot, np.inf)
    trans = np.where(solutions.valid, trans, np.inf)
    best = np.argmin(rot + trans, axis=1)
    pick = np.arange(len(best))
    return rot[pick, best], trans[pick, best]


def test_p3p_ground_truth_among_solutions(rng):
    truth, points, rays = _problems(rng, 2000)
    solutions = p3p(rays, points)
    rot, trans = _errors_to_truth(solutions, truth)
    # Noise-free: rounding for nearly every problem, 1e-6 for the worst-conditioned.
    assert np.median(rot) < 1e-13 and np.median(trans) < 1e-12
    assert np.quantile(rot, 0.99) < 1e-9
    assert np.all(rot < 1e-6) and np.all(trans < 1e-6)


def test_p3p_every_solution_satisfies_the_constraints(rng):
    _, points, rays = _problems(rng, 1000)
    solutions = p3p(rays, points)
    pose = solutions.cam_from_world
    rotation = np.asarray(pose.rotation)
    points_cam = np.einsum("skij,snj->skni", rotation, points)
    points_cam = points_cam + np.asarray(pose.translation)[:, :, None, :]
    valid = solutions.valid
    # On their rays and in front of the camera.
    along = np.sum(points_cam * rays[:, None], axis=-1)
    off = np.linalg.norm(np.cross(points_cam, rays[:, None]), axis=-1) / np.linalg.norm(
        points_cam, axis=-1
    )
    assert np.all(along[valid] > 0)
    assert np.all(off[valid] < 1e-7)
    # Rotations are rotations.
    gram = np.swapaxes(rotation, -1, -2) @ rotation
    assert np.all(np.abs(gram[valid] - np.eye(3)) < 1e-8)
    assert np.all(np.linalg.det(rotation[valid]) > 0)


def test_p3p_solution_count(rng):
    _, points, rays = _problems(rng, 3000)
    solutions = p3p(rays, points)
    counts = solutions.num_solutions
    assert counts.dtype.kind == "i"
    assert counts.min() >= 1 and counts.max() <= MAX_SOLUTIONS == 4
    # Problems with more than two real solutions do occur and are all found.
    assert np.count_nonzero(counts > 2) > 0
    # Valid solutions come first.
    np.testing.assert_array_equal(solutions.valid, np.arange(4) < counts[:, None])


def test_p3p_shapes_and_list(rng):
    truth, points, rays = _problems(rng, 6)
    single = p3p(rays[0], points[0])
    assert single.num_solutions.shape == ()
    assert single.cam_from_world.shape == (4,)
    assert single.matrices().shape == (4, 4, 4)
    poses = single.to_list()
    assert isinstance(poses, list) and len(poses) == int(single.num_solutions)
    assert all(pose.frames == ("cam", "world") and pose.shape == () for pose in poses)
    assert any(
        pose.allclose(truth[0].with_frames(("cam", "world")), rot_atol_rad=1e-9, trans_atol=1e-9)
        for pose in poses
    )
    batched = p3p(rays.reshape(2, 3, 3, 3), points.reshape(2, 3, 3, 3))
    assert batched.cam_from_world.shape == (2, 3, 4)
    assert batched.num_solutions.shape == (2, 3)
    np.testing.assert_array_equal(batched.num_solutions.ravel(), p3p(rays, points).num_solutions)
    with pytest.raises(ValueError, match="to_list needs an unbatched problem"):
        batched.to_list()


def test_p3p_rays_need_not_be_unit(rng):
    _, points, rays = _problems(rng, 50)
    scaled = rays * rng.uniform(0.1, 10.0, (50, 3, 1))
    np.testing.assert_allclose(
        p3p(scaled, points).matrices(), p3p(rays, points).matrices(), atol=1e-12
    )


def test_p3p_kernel_matches_public(rng):
    _, points, rays = _problems(rng, 200)
    models, valid = p3p_kernel(rays, points)
    solutions = p3p(rays, points)
    np.testing.assert_array_equal(valid.sum(axis=1), solutions.num_solutions)
    for s in range(200):
        kernel = models[s][valid[s]]
        public = np.asarray(solutions.matrices()[s][solutions.valid[s]])[:, :3]
        np.testing.assert_allclose(kernel, public, atol=0)


def test_p3p_torch_input(rng):
    torch = pytest.importorskip("torch")
    truth, points, rays = _problems(rng, 5)
    solutions = p3p(torch.tensor(rays), torch.tensor(points))
    assert isinstance(solutions.matrices(), np.ndarray)
    rot, _ = _errors_to_truth(solutions, truth)
    assert np.all(rot < 1e-9)


def test_p3p_collinear_points_have_no_solution(rng):
    _, points, rays = _problems(rng, 10)
    direction = rng.normal(size=(10, 1, 3))
    collinear = points[:, :1] + np.array([0.0, 0.5, 1.0])[None, :, None] * direction
    assert np.all(p3p(rays, collinear).num_solutions == 0)
    coincident = np.repeat(points[:, :1], 3, axis=1)
    assert np.all(p3p(rays, coincident).num_solutions == 0)


def test_p3p_far_and_near_problems(rng):
    """Scale does not matter: points 1e-3 or 1e3 units away are solved alike."""
    for scale in (1e-3, 1e3):
        truth, points, rays = _problems(rng, 300)
        truth_scaled = Pose(truth.rotation, np.asarray(truth.translation) * scale)
        rot, trans = _errors_to_truth(p3p(rays, points * scale), truth_scaled)
        assert np.quantile(rot, 0.99) < 1e-9
        assert np.quantile(trans / scale, 0.99) < 1e-9


def test_p3p_rejects_wrong_count(rng):
    _, points, rays = _problems(rng, 1)
    four = np.vstack([rays[0], rays[0][:1]])
    with pytest.raises(ValueError, match="p3p needs exactly 3 correspondences; got 4"):
        p3p(four, np.vstack([points[0], points[0][:1]]))
    with pytest.raises(ValueError, match="p3p needs exactly 3 correspondences; got 2"):
        p3p(rays[0][:2], points[0][:2])


def test_p3p_rejects_bad_input(rng):
    _, points, rays = _problems(rng, 2)
    with pytest.raises(ValueError, match=r"rays_cam must have shape \(\.\.\., N, 3\)"):
        p3p(rays[0][:, :2], points[0])
    with pytest.raises(ValueError, match="points_world has N=2 but rays_cam has N=3"):
        p3p(rays[0], points[0][:2])
    bad = points[0].copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="points_world must be finite"):
        p3p(rays[0], bad)
    with pytest.raises(ValueError, match="rays_cam must be nonzero directions"):
        p3p(np.vstack([rays[0][:2], np.zeros(3)]), points[0])
    with pytest.raises(ValueError, match="batch shape"):
        p3p(rays, points[:1])


def test_p3p_compiled_kernel_matches_the_vectorized_oracle(rng):
    """The C++ kernel and the array oracle give the same solutions in the same slots."""
    _, points, rays = _problems(rng, 3000)
    compiled_models, compiled_valid = p3p_kernel(rays, points)
    models, valid = _p3p_oracle(rays, points)
    np.testing.assert_array_equal(compiled_valid, valid)
    np.testing.assert_allclose(compiled_models[valid], models[valid], rtol=0, atol=1e-9)
    # The kernel's empty slots hold [I | 0].
    empty = compiled_models[~compiled_valid]
    np.testing.assert_array_equal(empty, np.broadcast_to(np.eye(3, 4), empty.shape))
    # Degenerate problems agree too.
    collinear = np.repeat(points[:5, :1], 3, axis=1)
    assert not _p3p_oracle(rays[:5], collinear)[1].any()
    assert not p3p_kernel(rays[:5], collinear)[1].any()


def test_p3p_kernel_same_on_any_number_of_threads(rng):
    """Large batches split over threads; the solutions do not depend on how many."""
    _, points, rays = _problems(rng, 5000)
    previous = camgeo.get_num_threads()
    try:
        camgeo.set_num_threads(1)
        one = p3p_kernel(rays, points)
        camgeo.set_num_threads(3)
        three = p3p_kernel(rays, points)
    finally:
        camgeo.set_num_threads(previous)
    np.testing.assert_array_equal(one[0], three[0])
    np.testing.assert_array_equal(one[1], three[1])


def test_p3p_kernel_empty_batch():
    models, valid = p3p_kernel(np.empty((0, 3, 3)), np.empty((0, 3, 3)))
    assert models.shape == (0, 4, 3, 4) and valid.shape == (0, 4)


# The oracle: Lambda Twist in array operations over the samples, the solver's former
# NumPy implementation (cpp/pose/p3p.cpp runs the same steps per sample) ---------------

# Relative residual of the distance equations above which a refined solution is dropped,
# sin^2 of the triangle's angle below which the points are collinear, Newton steps on the
# depths: the kernel's constants (cpp/pose/p3p.cpp).
_RESIDUAL_TOL = 1e-8
_COLLINEAR_TOL = 1e-20
_NEWTON_STEPS = 2


def _p3p_oracle(rays: np.ndarray, points: np.ndarray):
    """Lambda Twist in array operations over the samples: what ``p3p_kernel`` returns.

    Written on component arrays (``x[0], x[1], x[2]`` of shape (S,) or
    (S, 4)) so that each step is one pass over the samples.
    """
    s = rays.shape[0]
    r = rays.transpose(1, 2, 0)
    x = points.transpose(1, 2, 0)
    y1, y2, y3 = tuple(r[0]), tuple(r[1]), tuple(r[2])
    x1, x2, x3 = tuple(x[0]), tuple(x[1]), tuple(x[2])
    d12, d13, d23 = _sub(x1, x2), _sub(x1, x3), _sub(x2, x3)
    a12, a13, a23 = _dot(d12, d12), _dot(d13, d13), _dot(d23, d23)
    normal = _cross(d12, d13)
    area2 = _dot(normal, normal)
    ok = area2 > _COLLINEAR_TOL * a12 * a13
    # Distances of order 1: scale the squared distances by their mean.
    scale2 = np.where(ok, (a12 + a13 + a23) / 3.0, 1.0)
    a12, a13, a23 = a12 / scale2, a13 / scale2, a23 / scale2
    c12, c13, c23 = _dot(y1, y2), _dot(y1, y3), _dot(y2, y3)

    # D1 = a23 M12 - a12 M23 and D2 = a23 M13 - a13 M23 as (d00, d01, d02, d11, d12, d22),
    # with M12 = [[1, -c12, 0], [-c12, 1, 0], [0, 0, 0]] and so on.
    zero = np.zeros(s)
    d1 = (a23, -a23 * c12, zero, a23 - a12, a12 * c23, -a12)
    d2 = (a23, zero, -a23 * c13, -a13, a13 * c23, a23 - a13)
    # det(D1 + g D2) = k3 g^3 + k2 g^2 + k1 g + k0.
    k3, k0 = _det(d2), _det(d1)
    k2, k1 = _trace_adj(d2, d1), _trace_adj(d1, d2)
    # Solve for g in D1 + g D2 when |k3| >= |k0|, else for h in h D1 + D2 (the reversed
    # cubic), so that the leading coefficient is the larger end.
    forward = np.abs(k3) >= np.abs(k0)
    lead = np.where(forward, k3, k0)
    ok &= lead != 0
    lead = np.where(ok, lead, 1.0)
    roots, real = _cubic_roots(
        np.where(forward, k2, k1) / lead,
        np.where(forward, k1, k2) / lead,
        np.where(forward, k0, k3) / lead,
    )  # (S, 3)
    fwd = forward[:, None]
    alpha = np.where(fwd, 1.0, roots)
    beta = np.where(fwd, roots, 1.0)
    norm = np.maximum(np.abs(alpha), np.abs(beta))
    alpha, beta = alpha / norm, beta / norm
    # Of the real roots, the one whose D0 has eigenvalues of opposite signs closest in
    # magnitude: -s+ s- / (s+^2 + s-^2), from the trace and the principal minors (det = 0).
    d0_all = tuple(alpha * p[:, None] + beta * q[:, None] for p, q in zip(d1, d2, strict=True))
    trace = d0_all[0] + d0_all[3] + d0_all[5]
    minors = _principal_minors(d0_all)
    spread = trace * trace - 2.0 * minors
    quality = np.where(real & (spread > 0), -minors / np.where(spread > 0, spread, 1.0), -np.inf)
    pick = np.argmax(quality, axis=1)
    ok &= _select(quality, pick) > 0
    d0 = tuple(_select(entry, pick) for entry in d0_all)
    alpha, beta = _select(alpha, pick), _select(beta, pick)

    # D0 = s+ e+ e+^T + s- e- e-^T with s+ > 0 > s-, and its null vector v3.
    trace = d0[0] + d0[3] + d0[5]
    minors = _principal_minors(d0)
    root = np.sqrt(np.maximum(trace * trace - 4.0 * minors, 0.0))
    s_plus, s_minus = 0.5 * (trace + root), 0.5 * (trace - root)
    ok &= (s_plus > 0) & (s_minus < 0)
    v3 = _null_vector(d0)
    e_plus = _null_vector((d0[0] - s_plus, d0[1], d0[2], d0[3] - s_plus, d0[4], d0[5] - s_plus))
    e_minus = _cross(v3, e_plus)
    w_plus = np.sqrt(np.abs(s_plus))
    w_minus = np.sqrt(np.abs(s_minus))

    # Restrict a homogeneous quadric of the pencil to each plane, L = p v3 + q w: D1, or
    # D2 where D0 is mostly D1 (the one that dominates D0 nearly cancels on its planes).
    use_d1 = np.abs(beta) >= np.abs(alpha)
    quad = tuple(np.where(use_d1, p, q) for p, q in zip(d1, d2, strict=True))
    qa = _form(quad, v3, v3)
    directions = []
    plane_ok = []
    for sign in (-1.0, 1.0):
        # The planes sqrt(s+) e+ . L = -+ sqrt(-s-) e- . L; both contain v3.
        plane_normal = tuple(
            w_plus * e + sign * w_minus * f for e, f in zip(e_plus, e_minus, strict=True)
        )
        w = _normalized(_cross(plane_normal, v3))
        qb, qc = _form(quad, v3, w), _form(quad, w, w)
        disc = qb * qb - qa * qc
        size = np.maximum(np.maximum(np.abs(qa), np.abs(qc)), np.abs(qb))
        plane_ok += [disc >= -1e-12 * size * size] * 2
        sq = np.sqrt(np.maximum(disc, 0.0))
        r1 = -(qb + np.where(qb >= 0, sq, -sq))
        # The roots [p : q] = [r1 : qa] and [qc : r1].
        for p, q in ((r1, qa), (qc, r1)):
            directions.append(tuple(p * v + q * u for v, u in zip(v3, w, strict=True)))
    l1, l2, l3 = (np.stack([d[i] for d in directions], axis=1) for i in range(3))  # (S, 4)
    ok4 = ok[:, None] & np.stack(plane_ok, axis=1)
    flip = np.where(l1 + l2 + l3 < 0, -1.0, 1.0)
    l1, l2, l3 = l1 * flip, l2 * flip, l3 * flip
    c12, c13, c23 = c12[:, None], c13[:, None], c23[:, None]
    a12, a13, a23 = a12[:, None], a13[:, None], a23[:, None]
    # The scale from the sum of the three distance equations (a positive definite form).
    form = 2.0 * (l1 * l1 + l2 * l2 + l3 * l3 - c12 * l1 * l2 - c13 * l1 * l3 - c23 * l2 * l3)
    ok4 &= (form > 0) & (l1 > 0) & (l2 > 0) & (l3 > 0)
    k = np.sqrt((a12 + a13 + a23) / np.where(ok4, form, 1.0))
    l1, l2, l3 = (np.where(ok4, v * k, 1.0) for v in (l1, l2, l3))
    l1, l2, l3, residual = _refine_depths(l1, l2, l3, a12, a13, a23, c12, c13, c23)
    ok4 &= (l1 > 0) & (l2 > 0) & (l3 > 0) & (residual <= _RESIDUAL_TOL)

    # The pose: R = Y X^-1 with X = [d12, d13, n] (columns, n = d12 x d13), whose inverse
    # has the rows (d13 x n, n x d12, n) / |n|^2, and Y the same of the camera points.
    scale = np.sqrt(scale2)[:, None]
    p1 = tuple(l1 * scale * v[:, None] for v in y1)
    p2 = tuple(l2 * scale * v[:, None] for v in y2)
    p3 = tuple(l3 * scale * v[:, None] for v in y3)
    e12, e13 = _sub(p1, p2), _sub(p1, p3)
    e3 = _cross(e12, e13)
    inv_area = 1.0 / np.where(ok, area2, 1.0)
    rows = (_cross(d13, normal), _cross(normal, d12), normal)
    rows = tuple(tuple((v * inv_area)[:, None] for v in row) for row in rows)
    centre_world = tuple(((a + b + c) / 3.0)[:, None] for a, b, c in zip(x1, x2, x3, strict=True))
    models = np.empty((s, 4, 3, 4))
    for i in range(3):
        for j in range(3):
            models[:, :, i, j] = e12[i] * rows[0][j] + e13[i] * rows[1][j] + e3[i] * rows[2][j]
        centre_cam = (p1[i] + p2[i] + p3[i]) / 3.0
        models[:, :, i, 3] = centre_cam - (
            models[:, :, i, 0] * centre_world[0]
            + models[:, :, i, 1] * centre_world[1]
            + models[:, :, i, 2] * centre_world[2]
        )
    ok4 &= np.isfinite(models).all(axis=(2, 3))
    return models, ok4


# Helpers: vectors as tuples of component arrays ---------------------------------------------


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _normalized(a):
    length = np.sqrt(_dot(a, a))
    inv = 1.0 / np.where(length > 0, length, 1.0)
    return (a[0] * inv, a[1] * inv, a[2] * inv)


def _select(values, pick):
    """``values[s, pick[s]]`` for values (S, 3) and pick (S,) in {0, 1, 2}."""
    return np.where(pick == 0, values[:, 0], np.where(pick == 1, values[:, 1], values[:, 2]))


def _det(m):
    d00, d01, d02, d11, d12, d22 = m
    return (
        d00 * (d11 * d22 - d12 * d12)
        - d01 * (d01 * d22 - d12 * d02)
        + d02 * (d01 * d12 - d11 * d02)
    )


def _trace_adj(a, b):
    """trace(adj(A) B) for symmetric A, B given as their six entries."""
    a00, a01, a02, a11, a12, a22 = a
    b00, b01, b02, b11, b12, b22 = b
    off = (a02 * a12 - a01 * a22) * b01 + (a01 * a12 - a02 * a11) * b02
    off = off + (a01 * a02 - a00 * a12) * b12
    return (
        (a11 * a22 - a12 * a12) * b00
        + (a00 * a22 - a02 * a02) * b11
        + (a00 * a11 - a01 * a01) * b22
        + 2.0 * off
    )


def _principal_minors(m):
    d00, d01, d02, d11, d12, d22 = m
    return (d00 * d11 - d01 * d01) + (d00 * d22 - d02 * d02) + (d11 * d22 - d12 * d12)


def _null_vector(m):
    """The unit vector most nearly in the null space of a rank-2 symmetric matrix.

    The longest of the three cross products of its rows (the others may be
    short or zero where two rows are nearly parallel).
    """
    d00, d01, d02, d11, d12, d22 = m
    r0, r1, r2 = (d00, d01, d02), (d01, d11, d12), (d02, d12, d22)
    c01, c02, c12 = _cross(r0, r1), _cross(r0, r2), _cross(r1, r2)
    n01, n02, n12 = _dot(c01, c01), _dot(c02, c02), _dot(c12, c12)
    first = (n01 >= n02) & (n01 >= n12)
    second = ~first & (n02 >= n12)
    best = tuple(
        np.where(first, a, np.where(second, b, c)) for a, b, c in zip(c01, c02, c12, strict=True)
    )
    return _normalized(best)


def _form(m, u, v):
    """u^T M v for a symmetric M (six entries) and vectors u, v (component tuples)."""
    d00, d01, d02, d11, d12, d22 = m
    u0, u1, u2 = u
    v0, v1, v2 = v
    return (
        d00 * u0 * v0
        + d11 * u1 * v1
        + d22 * u2 * v2
        + d01 * (u0 * v1 + u1 * v0)
        + d02 * (u0 * v2 + u2 * v0)
        + d12 * (u1 * v2 + u2 * v1)
    )


def _cubic_roots(b, c, d):
    """Real roots of x^3 + b x^2 + c x + d (S,): roots (S, 3) and a mask of the real ones.

    Closed form (Cardano where one root is real, the trigonometric form where
    three are), then two Newton steps on the cubic, which remove the
    cancellation error of the closed form.
    """
    p = c - b * b / 3.0
    q = (2.0 * b * b * b - 9.0 * b * c) / 27.0 + d
    disc = 0.25 * q * q + p * p * p / 27.0
    one = disc > 0
    sq = np.sqrt(np.where(one, disc, 0.0))
    u = np.cbrt(-0.5 * q - np.where(q >= 0, sq, -sq))
    v = np.where(u != 0, -p / (3.0 * np.where(u != 0, u, 1.0)), 0.0)
    single = u + v
    r = np.sqrt(np.maximum(-p / 3.0, 0.0))
    r3 = np.where(r > 0, r * r * r, 1.0)
    phi = np.arccos(np.clip(-0.5 * q / r3, -1.0, 1.0)) / 3.0
    three = 2.0 * r[:, None] * np.cos(phi[:, None] - 2.0 * np.pi / 3.0 * np.arange(3))
    roots = np.where(one[:, None], single[:, None], three) - b[:, None] / 3.0
    real = np.ones(roots.shape, dtype=bool)
    real[:, 1:] = ~one[:, None]
    bb, cc, dd = b[:, None], c[:, None], d[:, None]
    for _ in range(2):
        f = ((roots + bb) * roots + cc) * roots + dd
        df = (3.0 * roots + 2.0 * bb) * roots + cc
        roots = roots - np.where(df != 0, f / np.where(df != 0, df, 1.0), 0.0)
    return roots, real & np.isfinite(roots)


def _refine_depths(l1, l2, l3, a12, a13, a23, c12, c13, c23):
    """Newton steps on the three distance equations; the depths and their relative residual."""
    for _ in range(_NEWTON_STEPS):
        r1 = l1 * (l1 - 2.0 * c12 * l2) + l2 * l2 - a12
        r2 = l1 * (l1 - 2.0 * c13 * l3) + l3 * l3 - a13
        r3 = l2 * (l2 - 2.0 * c23 * l3) + l3 * l3 - a23
        # Half the Jacobian, [[j11, j12, 0], [j21, 0, j23], [0, j32, j33]], inverted by its
        # adjugate.
        j11, j12 = l1 - c12 * l2, l2 - c12 * l1
        j21, j23 = l1 - c13 * l3, l3 - c13 * l1
        j32, j33 = l2 - c23 * l3, l3 - c23 * l2
        det = -j11 * j23 * j32 - j12 * j21 * j33
        inv = np.where(np.abs(det) > 1e-14, 0.5 / np.where(det != 0, det, 1.0), 0.0)
        l1 = l1 - (-j23 * j32 * r1 - j12 * j33 * r2 + j12 * j23 * r3) * inv
        l2 = l2 - (-j21 * j33 * r1 + j11 * j33 * r2 - j11 * j23 * r3) * inv
        l3 = l3 - (j21 * j32 * r1 - j11 * j32 * r2 - j12 * j21 * r3) * inv
    r1 = l1 * (l1 - 2.0 * c12 * l2) + l2 * l2 - a12
    r2 = l1 * (l1 - 2.0 * c13 * l3) + l3 * l3 - a13
    r3 = l2 * (l2 - 2.0 * c23 * l3) + l3 * l3 - a23
    total = a12 + a13 + a23
    residual = (np.abs(r1) + np.abs(r2) + np.abs(r3)) / np.where(total > 0, total, 1.0)
    return l1, l2, l3, np.where(total > 0, residual, np.inf)

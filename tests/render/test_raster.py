"""render_scene / render_mesh: exact depth through pinhole, distorted and fisheye cameras.

The ground truth is an independent Moller-Trumbore ray-triangle intersection
of every pixel ray with every triangle (NumPy, below), the ray-plane
intersection of an analytic plane, and the NumPy reference of the renderer
itself (``method="brute_force"``), which the compiled path must match bit for bit.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from camgeo import Pose
from camgeo.camera import Camera, create_camera
from camgeo.lie import so3
from camgeo.render import (
    Mesh,
    Rendering,
    box,
    pixel_rays,
    plane,
    random_texture,
    render_mesh,
    render_scene,
    sphere,
)
from camgeo.testing.cameras import example_fisheye_lens, folding_lens, strong_rational_lens
from camgeo.testing.scenes import look_at

FIELDS = ("color", "depth", "distance", "mask", "mesh_id", "triangle_id", "barycentric")


def moller_trumbore(rays, triangles):
    """Nearest hit of rays (P, 3) from the origin with triangles (F, 3, 3).

    Returns distance (P,) (inf where none), triangle (P,) (-1) and the
    barycentric (u, v) of the hit: the textbook algorithm, not the renderer's.
    """
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    best_t = np.full(len(rays), np.inf)
    best_f = np.full(len(rays), -1)
    best_uv = np.zeros((len(rays), 2))
    s = -v0  # origin - v0
    q = np.cross(s, e1)  # (F, 3): independent of the ray
    for start in range(0, len(rays), 512):
        d = rays[start : start + 512]
        p = np.cross(d[:, None, :], e2[None])
        det = np.einsum("pfk,fk->pf", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.einsum("fk,pfk->pf", s, p) / det
            v = np.einsum("pk,fk->pf", d, q) / det
            t = np.einsum("fk,fk->f", e2, q)[None, :] / det
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        t = np.where(hit, t, np.inf)
        nearest = np.argmin(t, axis=1)
        rows = np.arange(len(nearest))
        found = np.isfinite(t[rows, nearest])
        best_t[start : start + 512] = np.where(found, t[rows, nearest], np.inf)
        best_f[start : start + 512] = np.where(found, nearest, -1)
        best_uv[start : start + 512] = np.stack([u[rows, nearest], v[rows, nearest]], -1)
    return best_t, best_f, best_uv


def world_triangles(objects, camera):
    """All triangles (F, 3, 3) of the scene in the camera frame, in the renderer's order."""
    triangles = []
    for mesh, world_from_object in objects:
        cam_from_object = camera.cam_from_world @ world_from_object
        vertices = cam_from_object.apply(mesh.vertices)
        triangles.append(vertices[mesh.faces])
    return np.concatenate(triangles)


def small_cameras():
    """A pinhole, a strongly distorted (rational, 150 degrees) and a fisheye (248 degrees) one."""
    pinhole = create_camera(fx=130.0, image_size=(160, 120))
    lens, size = strong_rational_lens()
    rational = Camera(lens, None, size).scaled(1 / 12)
    fisheye_lens, fisheye_size = example_fisheye_lens()
    fisheye = Camera(fisheye_lens, None, fisheye_size).scaled(1 / 8)
    return {"pinhole": pinhole, "rational": rational, "fisheye": fisheye}


def scene_objects(rng, *, wide: bool):
    """A sphere, a box and a tilted plane in front; with ``wide`` also one beside and behind."""

    def pose(angle, translation):
        return Pose(so3.exp(rng.normal(size=3) * angle), translation)

    objects = [
        (sphere(0.6, segments=(16, 8)), pose(1.0, [0.4, 0.1, 2.5])),
        (box((0.6, 0.5, 0.7)), pose(1.0, [-0.7, -0.2, 3.0])),
        (plane(7.0, 5.0, segments=(3, 2)), pose(0.4, [0.0, 0.3, 4.5])),
    ]
    if wide:  # seen only past 90 degrees from the axis, by the fisheye
        objects.append((box((0.8, 0.8, 0.8)), pose(1.0, [2.5, 0.0, -0.6])))
    return objects


@pytest.fixture(scope="module")
def cameras():
    return small_cameras()


@pytest.mark.parametrize("name", ["pinhole", "rational", "fisheye"])
def test_render_scene_depth_is_the_exact_ray_triangle_intersection(name, cameras, rng):
    camera = cameras[name]
    objects = scene_objects(rng, wide=name == "fisheye")
    rendering = render_scene(camera, objects)
    rays = pixel_rays(camera).rays_cam.reshape(-1, 3)
    triangles = world_triangles(objects, camera)
    exact_t, exact_f, exact_uv = moller_trumbore(rays, triangles)
    distance = rendering.distance.reshape(-1)
    mask = rendering.mask.reshape(-1)
    both = mask & np.isfinite(exact_t)
    assert both.sum() > 0.08 * mask.size
    np.testing.assert_allclose(distance[both], exact_t[both], rtol=1e-9, atol=0)
    depth = rendering.depth.reshape(-1)
    np.testing.assert_allclose(depth[both], exact_t[both] * rays[both, 2], rtol=1e-9, atol=1e-12)
    # The two agree on coverage except where a ray grazes a triangle's edge to rounding.
    assert (mask != np.isfinite(exact_t)).sum() <= 3
    # Where they pick different triangles, the triangles meet at the hit (an edge, a tie).
    global_id = np.where(mask, rendering.triangle_id.reshape(-1), -1)
    offsets = np.cumsum([0] + [mesh.num_faces for mesh, _ in objects])
    global_id = np.where(mask, offsets[rendering.mesh_id.reshape(-1)] + global_id, -1)
    other = both & (global_id != exact_f)
    assert other.sum() <= 3
    if name == "fisheye":
        behind = mask & (rays[:, 2] < 0)
        assert behind.sum() > 20  # rays past 90 degrees hit the object beside the camera
        assert (depth[behind] < 0).all() and (distance[behind] > 0).all()


@pytest.mark.parametrize("name", ["pinhole", "rational", "fisheye"])
def test_render_mesh_depth_of_a_plane_matches_the_ray_plane_intersection(name, cameras, rng):
    camera = cameras[name]
    rotation = so3.exp(rng.normal(size=3) * 0.5)
    world_from_plane = Pose(rotation, [0.1, -0.2, 2.0])
    rendering = render_mesh(camera, plane(40.0, 40.0), world_from_plane)
    rays = pixel_rays(camera).rays_cam
    normal = rotation[:, 2]  # the plane z = 0 of the object, in the camera frame (= world)
    offset = normal @ world_from_plane.translation
    with np.errstate(divide="ignore"):
        expected = offset / (rays @ normal)
    front = expected > 0
    assert rendering.mask.sum() > 0.3 * rendering.mask.size
    assert not (rendering.mask & ~front).any()
    hit = rendering.mask
    np.testing.assert_allclose(rendering.distance[hit], expected[hit], rtol=1e-9, atol=0)
    # A point on the plane at every hit: the plane's equation holds for points_cam.
    residual = rendering.points_cam[hit] @ normal - offset
    assert np.abs(residual).max() < 1e-9 * np.abs(offset)


def test_render_mesh_sphere_silhouette_is_polygonal_not_a_circle():
    camera = create_camera(fx=200.0, image_size=(160, 120))
    mesh = sphere(1.0, segments=(10, 5))
    centre = np.array([0.0, 0.0, 3.0])
    rendering = render_mesh(camera, mesh, Pose(np.eye(3), centre))
    # Per-pixel brute force on the polygonal mesh.
    rays = pixel_rays(camera).rays_cam.reshape(-1, 3)
    exact_t, _, _ = moller_trumbore(rays, (mesh.vertices + centre)[mesh.faces])
    polygon_mask = np.isfinite(exact_t).reshape(rendering.mask.shape)
    np.testing.assert_array_equal(rendering.mask, polygon_mask)
    # The true sphere would cover the pixels whose ray passes within 1 of the centre.
    along = rays @ centre
    circle = (np.sum(centre**2) - along**2 <= 1.0).reshape(rendering.mask.shape)
    assert (circle & ~rendering.mask).sum() > 100  # the polygon lies inside the circle
    assert not (rendering.mask & ~circle).any()


def test_render_mesh_distortion_bends_edges_that_straight_rasterization_keeps():
    """Filling the projected corners of a square (what a pinhole rasterizer does) is wrong."""
    lens, size = strong_rational_lens()
    camera = Camera(lens, None, size).scaled(0.25)
    square = plane(3.0, 3.0)
    world_from_square = Pose(np.eye(3), [0.0, 0.0, 1.0])
    rendering = render_mesh(camera, square, world_from_square)
    corners, valid = camera.project(square.vertices + [0.0, 0.0, 1.0])
    assert valid.all()
    straight = np.zeros(rendering.mask.shape, np.uint8)
    order = np.array([0, 1, 3, 2])  # the plane's corners around the rectangle
    cv2.fillPoly(straight, [np.round(corners[order] * 16).astype(np.int32)], 1, shift=4)
    wrong = straight.astype(bool) != rendering.mask
    assert wrong.sum() > 0.05 * rendering.mask.sum()
    # The exact image of the square's edges: every rendered pixel's ray meets the square.
    points = rendering.points_cam[rendering.mask]
    assert np.all(np.abs(points[:, :2]) <= 1.5 + 1e-9)
    assert np.allclose(points[:, 2], 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["pinhole", "rational", "fisheye"])
@pytest.mark.parametrize("options", [{}, {"cull_backfaces": True, "shading": "headlight"}])
def test_render_scene_tiled_matches_the_numpy_reference(name, options, cameras, rng):
    camera = cameras[name]
    camera = Camera(camera.model, camera.cam_from_world, camera.image_size).scaled(0.5)
    objects = scene_objects(rng, wide=name == "fisheye")
    texture = random_texture((64, 48), rng=rng)
    objects[2] = (plane(7.0, 5.0, segments=(3, 2), texture=texture), objects[2][1])
    vertex_colors = rng.uniform(0, 1, (objects[0][0].num_vertices, 3))
    objects[0] = (
        Mesh(objects[0][0].vertices, objects[0][0].faces, vertex_colors=vertex_colors),
        objects[0][1],
    )
    tiled = render_scene(camera, objects, background=(0.1, 0.2, 0.3), **options)
    brute = render_scene(
        camera, objects, background=(0.1, 0.2, 0.3), method="brute_force", **options
    )
    for field in ("depth", "distance", "mask", "mesh_id", "triangle_id", "barycentric"):
        np.testing.assert_array_equal(getattr(tiled, field), getattr(brute, field), err_msg=field)
    np.testing.assert_allclose(tiled.color, brute.color, rtol=0, atol=1e-12)
    assert tiled.mask.any() and not tiled.mask.all()


@pytest.mark.parametrize("dtype", ["uint8", "uint16", "float32", "float64", "int32"])
def test_render_mesh_texture_of_any_dtype_matches_the_numpy_reference(dtype, rng):
    """The compiled shading reads uint8, uint16, float32 and float64 as they are (others as
    float64) and samples them as ``sample_image`` does in the reference."""
    camera = create_camera(fx=90.0, image_size=(64, 48))
    high = {"uint8": 255, "uint16": 65535, "int32": 1000}.get(dtype, 1)
    texture = (rng.uniform(0, high, (16, 12, 3))).astype(dtype)
    mesh = plane(3.0, 2.0, segments=(2, 2), texture=texture)
    colors = rng.uniform(0, 1, (mesh.num_vertices, 2)).astype(np.float32)
    pose = Pose(so3.exp([0.2, -0.3, 0.1]), [0.1, 0.0, 2.0])
    for item in (mesh, Mesh(mesh.vertices, mesh.faces, vertex_colors=colors)):
        tiled = render_mesh(camera, item, pose)
        brute = render_mesh(camera, item, pose, method="brute_force")
        assert tiled.mask.sum() > 500
        np.testing.assert_allclose(tiled.color, brute.color, rtol=0, atol=1e-12)


def test_render_scene_is_identical_for_any_thread_count(rng):
    """Tiles, triangle blocks and rows split over threads; each pixel is written by one."""
    import camgeo

    camera = create_camera(fx=150.0, image_size=(200, 150))
    ball = sphere(0.8, segments=(80, 40))
    colors = rng.uniform(0, 1, (ball.num_faces, 3))
    many = Mesh(ball.vertices, ball.faces, face_colors=colors)
    objects = scene_objects(rng, wide=False) + [(many, Pose(np.eye(3), [0.0, 0.0, 2.2]))]
    assert sum(mesh.num_faces for mesh, _ in objects) > 3 * 2048  # several binning blocks
    previous = camgeo.get_num_threads()
    renderings = []
    try:
        for threads in (1, 2, 3):
            camgeo.set_num_threads(threads)
            renderings.append(render_scene(camera, objects, shading="headlight"))
    finally:
        camgeo.set_num_threads(previous)
    for other in renderings[1:]:
        for field in FIELDS:
            np.testing.assert_array_equal(
                getattr(other, field), getattr(renderings[0], field), err_msg=field
            )
    assert renderings[0].mask.mean() > 0.3


def test_renderer_layout_constants_match_the_compiled_kernels():
    from camgeo import _compiled
    from camgeo.render import _layout

    kernels = _compiled.core("render")
    names = ("TILE", "TRI_COLUMNS", "CONE_MARGIN", "ACTIVE", "DEGENERATE", "EDGE_ON", "CULLED")
    for name in names:
        assert getattr(kernels, name) == getattr(_layout, name), name


def test_render_scene_z_buffers_between_meshes_in_any_order(rng):
    camera = create_camera(fx=100.0, image_size=(96, 72))
    near = (box(0.8), Pose(so3.exp(rng.normal(size=3)), [0.2, 0.0, 3.0]))
    far = (plane(6.0, 6.0, color=(0.0, 0.0, 1.0)), Pose(np.eye(3), [0.0, 0.0, 5.0]))
    inside = (sphere(0.3), Pose(np.eye(3), [0.2, 0.0, 3.0]))  # hidden inside the box
    first = render_scene(camera, [near, far, inside])
    second = render_scene(camera, [inside, far, near])
    np.testing.assert_array_equal(first.depth, second.depth)
    np.testing.assert_array_equal(first.color, second.color)
    mapping = np.array([2, 1, 0])
    np.testing.assert_array_equal(mapping[first.mesh_id[first.mask]], second.mesh_id[second.mask])
    assert not (first.mesh_id == 2).any()  # the sphere never shows
    assert {0, 1} <= set(np.unique(first.mesh_id).tolist())
    wall = first.mesh_id == 1
    np.testing.assert_allclose(first.depth[wall], 5.0, rtol=1e-12)
    assert (first.depth[first.mesh_id == 0] < 5.0).all()


def test_render_scene_background_color_and_image(rng):
    camera = create_camera(fx=50.0, image_size=(40, 30))
    objects = [(box(0.5), Pose(np.eye(3), [0.0, 0.0, 3.0]))]
    colored = render_scene(camera, objects, background=(0.2, 0.4, 0.6))
    np.testing.assert_array_equal(
        colored.color[~colored.mask], [[0.2, 0.4, 0.6]] * (~colored.mask).sum()
    )
    photo = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    with_photo = render_scene(camera, objects, background=photo)
    np.testing.assert_allclose(with_photo.color[~with_photo.mask], photo[~with_photo.mask] / 255)
    gray = render_scene(camera, objects, background=np.full((30, 40), 0.5))
    assert np.all(gray.color[~gray.mask] == 0.5)
    assert np.array_equal(colored.color[colored.mask], with_photo.color[with_photo.mask])


def test_render_mesh_texture_maps_texels_to_pixels_one_to_one(rng):
    """A fronto-parallel board whose texels fall on pixel centres renders as its texture."""
    width, height = 48, 36
    texture = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    distance = 2.0
    board = plane(1.2, 0.9, texture=texture)
    camera = create_camera(
        fx=distance * width / 1.2, fy=distance * height / 0.9, image_size=(width, height)
    )
    rendering = render_mesh(camera, board, Pose(np.eye(3), [0.0, 0.0, distance]))
    assert rendering.mask.all()
    np.testing.assert_allclose(rendering.color, texture / 255.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rendering.to_uint8(), texture)


def test_render_mesh_vertex_colors_follow_the_barycentric_weights_of_the_hit(rng):
    vertices = np.array([[-1.0, -1.0, 2.0], [1.5, -0.8, 3.0], [0.0, 1.2, 2.5]])
    mesh = Mesh(vertices, [[0, 1, 2]], vertex_colors=np.eye(3))
    camera = create_camera(fx=40.0, image_size=(64, 48))
    rendering = render_mesh(camera, mesh)
    hit = rendering.mask
    assert hit.sum() > 200
    weights = rendering.barycentric[hit]
    np.testing.assert_allclose(rendering.color[hit], weights, rtol=0, atol=1e-12)
    np.testing.assert_allclose(weights.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(weights @ vertices, rendering.points_cam[hit], rtol=0, atol=1e-12)
    assert (weights >= -1e-12).all()
    # points_cam lie on their pixels' rays: projecting gives back the pixel centres.
    rows, cols = np.nonzero(hit)
    pixels, valid = camera.project(rendering.points_cam[hit])
    assert valid.all()
    np.testing.assert_allclose(pixels, np.stack([cols, rows], -1), rtol=0, atol=1e-9)


def test_render_mesh_face_colors_and_backface_culling():
    camera = create_camera(fx=60.0, image_size=(48, 36))
    colors = np.eye(3)[[0, 1]]
    # Two triangles of a square facing the camera (-z) and away from it (+z), side by side.
    vertices = np.array(
        [
            [-1.0, -0.5, 3],
            [-0.1, -0.5, 3],
            [-1.0, 0.5, 3],
            [0.1, -0.5, 3],
            [1.0, -0.5, 3],
            [0.1, 0.5, 3],
        ]
    )
    faces = np.array([[0, 2, 1], [3, 4, 5]])  # first: normal -z (front), second: +z (back)
    mesh = Mesh(vertices, faces, face_colors=colors)
    both = render_mesh(camera, mesh)
    front_only = render_mesh(camera, mesh, cull_backfaces=True)
    assert set(np.unique(both.triangle_id[both.mask])) == {0, 1}
    assert set(np.unique(front_only.triangle_id[front_only.mask])) == {0}
    np.testing.assert_array_equal(
        both.color[both.triangle_id == 1], [[0.0, 1.0, 0.0]] * (both.triangle_id == 1).sum()
    )
    # A closed convex mesh looks the same with and without culling.
    cube = (box(1.0), Pose(so3.exp(np.array([0.3, 0.5, 0.1])), [0.0, 0.0, 4.0]))
    np.testing.assert_array_equal(
        render_scene(camera, [cube]).depth, render_scene(camera, [cube], cull_backfaces=True).depth
    )


def test_render_mesh_skips_and_counts_degenerate_triangles():
    base = box(1.0)
    vertices = np.concatenate([base.vertices, [[0.0, 0.0, -0.5], [0.2, 0.0, -0.5]]])
    faces = np.concatenate([base.faces, [[24, 25, 24], [0, 24, 24], [24, 25, 25]]])
    mesh = Mesh(vertices, faces)
    assert mesh.num_degenerate == 3
    camera = create_camera(fx=60.0, image_size=(48, 36))
    pose = Pose(np.eye(3), [0.0, 0.0, 3.0])
    plain = render_mesh(camera, Mesh(base.vertices, base.faces), pose)
    rendering = render_mesh(camera, mesh, pose)
    assert rendering.num_degenerate == 3 and plain.num_degenerate == 0
    np.testing.assert_array_equal(rendering.depth, plain.depth)
    np.testing.assert_array_equal(rendering.triangle_id, plain.triangle_id)
    brute = render_mesh(camera, mesh, pose, method="brute_force")
    assert brute.num_degenerate == 3
    np.testing.assert_array_equal(brute.depth, plain.depth)


def test_render_mesh_pixels_a_lens_cannot_unproject_show_the_background():
    lens, size = folding_lens()
    camera = Camera(lens, None, size).scaled(0.125)
    rendering = render_mesh(
        camera, plane(50.0, 50.0), Pose(np.eye(3), [0.0, 0.0, 1.0]), background=0.25
    )
    valid = pixel_rays(camera).valid
    assert (~valid).sum() > 100
    np.testing.assert_array_equal(rendering.mask, valid)
    assert np.all(rendering.color[~valid] == 0.25)


def test_render_mesh_shapes_and_dtypes():
    camera = create_camera(fx=30.0, image_size=(33, 17))
    rendering = render_mesh(camera, sphere(0.5, color=(1.0,)), Pose(np.eye(3), [0.0, 0.0, 2.0]))
    assert isinstance(rendering, Rendering)
    assert rendering.image_size == (33, 17)
    assert rendering.color.shape == (17, 33, 1) and rendering.color.dtype == np.float64
    assert rendering.depth.shape == rendering.distance.shape == rendering.mask.shape == (17, 33)
    assert rendering.mesh_id.dtype == rendering.triangle_id.dtype == np.int32
    assert rendering.barycentric.shape == (17, 33, 3)
    assert rendering.points_cam.shape == (17, 33, 3)
    assert np.all(rendering.mesh_id[~rendering.mask] == -1)
    assert np.all(rendering.triangle_id[~rendering.mask] == -1)
    assert np.all(rendering.depth[~rendering.mask] == 0)
    assert "covered=" in repr(rendering)


def test_render_mesh_moving_camera_reuses_the_rays(rng):
    camera = create_camera(fx=30.0, image_size=(35, 21))
    moved = Camera(
        camera.model, look_at([0.1, 0.2, -1.0], [0.0, 0.0, 3.0], up=[0, -1, 0]), camera.image_size
    )
    assert pixel_rays(camera) is pixel_rays(moved)
    other = create_camera(fx=31.0, image_size=(35, 21))
    assert pixel_rays(other) is not pixel_rays(camera)
    mesh = box(1.0)
    a = render_mesh(moved, mesh, Pose(np.eye(3), [0.0, 0.0, 3.0]))
    b = render_mesh(moved, mesh, Pose(np.eye(3), [0.0, 0.0, 3.0]), rays=pixel_rays(camera))
    np.testing.assert_array_equal(a.depth, b.depth)


def test_render_mesh_camera_pose_and_object_pose_compose():
    """An object at world_from_object = T, or a camera at cam_from_world = T: one picture."""
    camera = create_camera(fx=50.0, image_size=(40, 30))
    motion = Pose(so3.exp(np.array([0.1, -0.2, 0.3])), [0.2, -0.1, 3.0])
    mesh = box((0.8, 0.6, 0.4))
    moved_object = render_mesh(camera, mesh, motion)
    moved_camera = Camera(camera.model, motion, camera.image_size)
    direct = render_mesh(moved_camera, mesh)
    np.testing.assert_allclose(moved_object.depth, direct.depth, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(moved_object.mask, direct.mask)


@pytest.mark.torch
def test_render_mesh_takes_a_camera_with_torch_parameters():
    import torch

    from camgeo.camera import PinholeModel

    numpy_camera = create_camera(fx=50.0, image_size=(40, 30))
    model = PinholeModel(torch.tensor(np.asarray(numpy_camera.model.params)))
    camera = Camera(
        model,
        Pose(torch.eye(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64)),
        (40, 30),
    )
    pose = Pose(np.eye(3), [0.0, 0.0, 3.0])
    np.testing.assert_array_equal(
        render_mesh(camera, box(1.0), pose).depth, render_mesh(numpy_camera, box(1.0), pose).depth
    )


# Bad input ------------------------------------------------------------------------------


def test_render_mesh_rejects_bad_cameras():
    mesh = box(1.0)
    with pytest.raises(TypeError, match="camera must be a Camera"):
        render_mesh("camera", mesh)
    with pytest.raises(ValueError, match="camera must have an image_size"):
        render_mesh(create_camera(fx=10.0, cx=5.0, cy=5.0), mesh)
    batched = create_camera(fx=np.array([10.0, 20.0]), image_size=(8, 6))
    with pytest.raises(ValueError, match=r"camera must be one camera \(batch shape \(\)\)"):
        render_mesh(batched, mesh)


def test_render_mesh_rejects_a_pose_with_nan():
    camera = create_camera(fx=10.0, image_size=(8, 6))
    with pytest.raises(ValueError, match="translation must be finite"):
        Pose(np.eye(3), [np.nan, 0.0, 0.0])
    broken = Pose._trusted(np.eye(3), np.array([np.nan, 0.0, 0.0]), None)
    with pytest.raises(ValueError, match="world_from_object.translation must be finite; got 1 NaN"):
        render_mesh(camera, box(1.0), broken)
    with pytest.raises(ValueError, match=r"objects\[1\] world_from_object.translation must be"):
        render_scene(camera, [box(1.0), (box(1.0), broken)])
    with pytest.raises(ValueError, match="camera.cam_from_world.translation must be finite"):
        render_mesh(Camera(camera.model, broken, camera.image_size), box(1.0))


def test_render_scene_rejects_bad_objects_and_options():
    camera = create_camera(fx=10.0, image_size=(8, 6))
    with pytest.raises(ValueError, match="objects must hold at least one mesh; got 0"):
        render_scene(camera, [])
    with pytest.raises(TypeError, match="objects must be a sequence"):
        render_scene(camera, box(1.0))
    with pytest.raises(TypeError, match=r"objects\[0\] must be a Mesh or a \(Mesh, "):
        render_scene(camera, [(box(1.0), np.eye(4))])
    with pytest.raises(TypeError, match="mesh must be a Mesh"):
        render_mesh(camera, np.zeros((3, 3)))
    with pytest.raises(TypeError, match="world_from_object must be a Pose"):
        render_mesh(camera, box(1.0), np.eye(4))
    with pytest.raises(ValueError, match="same number of color channels; got"):
        render_scene(camera, [box(1.0), sphere(1.0, color=(0.5,))])
    with pytest.raises(ValueError, match="background must be a number, a color"):
        render_mesh(camera, box(1.0), background=np.zeros((5, 5, 3)))
    with pytest.raises(ValueError, match="background must be finite"):
        render_mesh(camera, box(1.0), background=np.nan)
    with pytest.raises(ValueError, match="shading must be one of"):
        render_mesh(camera, box(1.0), shading="phong")
    with pytest.raises(ValueError, match="method must be one of 'tiled', 'brute_force'"):
        render_mesh(camera, box(1.0), method="gpu")
    other = pixel_rays(create_camera(fx=10.0, image_size=(9, 6)))
    with pytest.raises(ValueError, match=r"rays must be for the camera's image_size \(8, 6\)"):
        render_mesh(camera, box(1.0), rays=other)
    with pytest.raises(TypeError, match="rays must be PixelRays"):
        render_mesh(camera, box(1.0), rays=np.zeros((6, 8, 3)))


@pytest.mark.parametrize("name", ["pinhole", "fisheye"])
def test_render_mesh_from_inside_a_room_every_ray_hits_a_wall_at_its_exit_distance(name, cameras):
    """Triangles around and behind the camera (bounded by half-spaces, not small cones)."""
    camera = cameras[name]
    half = np.array([2.0, 1.5, 3.0])
    centre = np.array([0.3, -0.2, 0.5])  # the camera at the origin, off the room's centre
    room = box(tuple(2 * half)).transformed(Pose(so3.exp(np.array([0.2, -0.3, 0.1])), centre))
    rendering = render_mesh(camera, room)
    tiled_mask = rendering.mask
    rays = pixel_rays(camera)
    np.testing.assert_array_equal(tiled_mask, rays.valid)
    # Exit distance from inside the (rotated) box: the nearest wall along each ray.
    rotation = so3.exp(np.array([0.2, -0.3, 0.1]))
    origin_box = rotation.T @ (-centre)
    directions_box = rays.rays_cam[rays.valid] @ rotation
    with np.errstate(divide="ignore"):
        exits = np.where(
            directions_box > 0,
            (half - origin_box) / directions_box,
            (-half - origin_box) / directions_box,
        )
    expected = np.min(np.where(directions_box != 0, exits, np.inf), axis=1)
    np.testing.assert_allclose(rendering.distance[rays.valid], expected, rtol=1e-9)
    brute = render_mesh(camera, room, method="brute_force")
    np.testing.assert_array_equal(rendering.distance, brute.distance)

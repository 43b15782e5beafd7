"""Rendering a 20,000-triangle textured mesh: camgeo's renderer against trimesh's ray caster.

The mesh is a textured UV sphere of 20,000 triangles (100 x 101 segments,
a 1024 x 512 texture) filling most of the view, rendered at 640x480 and
1920x1080 through a pinhole camera and through a Kannala-Brandt fisheye
(the lens of ``example_fisheye_lens``, 129 degrees from the axis at the
sides of the 640x480 image). camgeo's time is one ``render_mesh`` call on
``camgeo.get_num_threads()`` threads (the C++ kernels split the image's tiles),
colors, depth, distance, ids and barycentric weights included; the pixel rays
are computed once per camera beforehand (``pixel_rays``, cached), as a moving
camera reuses them.

The reference is trimesh's ray-mesh intersector (``trimesh.ray.ray_triangle``,
the default without Embree; it needs rtree) on the same rays: the camera
centre and ``Camera.backproject``'s directions, nearest hit only. It costs
about a millisecond per ray, so it is timed on an even subset of the rays
(every k-th pixel, about 3,000 rays) and its time scaled to all of them;
the reference column says so. Goal: under 100 ms at 640x480 and >= 10x
faster than the reference. Without trimesh or rtree installed the reference
columns read "-" (and its miss count -1); camgeo's row still runs.

Accuracy, for both: the largest relative error of the distance along the
ray against an independent Moller-Trumbore intersection of the subset's rays
with every triangle (NumPy, float64), and the number of subset rays whose
hit or miss disagrees with it, in the error column as ``rel. error
(misses)``: the error is the relative distance error; a miss count shows in
the unit.
"""

from __future__ import annotations

import numpy as np
from _harness import Row, median_time

from camgeo import Pose
from camgeo.camera import create_camera
from camgeo.render import mesh_to_trimesh, pixel_rays, random_texture, render_mesh, sphere

#: The Kannala-Brandt coefficients of ``camgeo.testing.cameras.example_fisheye_lens``.
FISHEYE_K = (-0.013, 0.042, -0.039, 0.0072)


def _cameras(quick: bool):
    sizes = [(160, 120)] if quick else [(640, 480), (1920, 1080)]
    cameras = []
    for width, height in sizes:
        scale = width / 640
        cameras.append(("pinhole", create_camera(fx=500.0 * scale, image_size=(width, height))))
        # 142.5 px per radian at 640 wide: half of example_fisheye_lens (1280 wide).
        fisheye = create_camera(
            "kannala_brandt", fx=142.5 * scale, image_size=(width, height), distortion=FISHEYE_K
        )
        cameras.append(("fisheye", fisheye))
    return cameras


def _moller_trumbore(origins, directions, triangles):
    """Distance (N,) to the nearest hit of each ray (inf where none), independently of both."""
    v0, e1, e2 = (
        triangles[:, 0],
        triangles[:, 1] - triangles[:, 0],
        triangles[:, 2] - triangles[:, 0],
    )
    best = np.full(len(origins), np.inf)
    for start in range(0, len(origins), 32):
        o, d = origins[start : start + 32], directions[start : start + 32]
        p = np.cross(d[:, None, :], e2[None])
        det = np.einsum("nfk,fk->nf", p, e1)
        s = o[:, None, :] - v0[None]
        q = np.cross(s, e1[None])
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.einsum("nfk,nfk->nf", s, p) / det
            v = np.einsum("nk,nfk->nf", d, q) / det
            t = np.einsum("fk,nfk->nf", e2, q) / det
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        best[start : start + 32] = np.where(hit, t, np.inf).min(axis=1)
    return best


def _errors(distance, truth) -> tuple[float, int]:
    if np.isnan(distance).all():
        return float("nan"), -1
    both = np.isfinite(distance) & np.isfinite(truth)
    misses = int((np.isfinite(distance) != np.isfinite(truth)).sum())
    error = float(np.max(np.abs(distance[both] - truth[both]) / truth[both])) if both.any() else 0.0
    return error, misses


def bench_render(quick: bool) -> list[Row]:
    """render_mesh (pinhole, fisheye; 640x480, 1920x1080) against trimesh on the same rays."""
    try:  # the reference needs the mesh extra and rtree; without them its column reads "-"
        import rtree  # noqa: F401
        import trimesh
    except ImportError:
        trimesh = None

    segments = (20, 11) if quick else (100, 101)
    texture = random_texture((256, 128) if quick else (1024, 512), rng=20240611)
    mesh = sphere(1.0, segments=segments, texture=texture)
    rows = []
    for kind, camera in _cameras(quick):
        ahead = 2.2 if kind == "pinhole" else 1.2
        world_from_object = Pose(np.eye(3), [0.0, 0.0, ahead])
        rays = pixel_rays(camera)
        rendering = render_mesh(camera, mesh, world_from_object, rays=rays)  # compiles, warms up

        def camgeo(camera=camera, world_from_object=world_from_object, rays=rays):
            return render_mesh(camera, mesh, world_from_object, rays=rays)

        camgeo_s = median_time(camgeo, quick=quick, repeat=15)

        width, height = camera.image_size
        count = width * height
        step = max(1, count // (300 if quick else 3000))
        subset = np.arange(step // 2, count, step)
        pixels = np.stack([subset % width, subset // width], axis=-1).astype(np.float64)
        origins, directions, valid = camera.backproject(pixels)
        origins, directions, subset = origins[valid], directions[valid], subset[valid]
        triangles = mesh.transformed(world_from_object)
        truth = _moller_trumbore(origins, directions, triangles.vertices[triangles.faces])
        reference_name = "trimesh ray_triangle: not installed (needs trimesh and rtree)"
        reference_s, reference_distance = float("nan"), np.full(len(subset), np.nan)
        if trimesh is not None:
            intersector = trimesh.ray.ray_triangle.RayMeshIntersector(mesh_to_trimesh(triangles))

            def reference(origins=origins, directions=directions, intersector=intersector):
                return intersector.intersects_id(
                    origins, directions, multiple_hits=False, return_locations=True
                )

            reference_s = median_time(reference, quick=quick, repeat=3, warmup=1)
            reference_s *= count / len(subset)
            _, ray, locations = reference()
            reference_distance = np.full(len(subset), np.inf)
            reference_distance[ray] = np.linalg.norm(locations - origins[ray], axis=-1)
            reference_name = (
                f"trimesh ray_triangle ({len(subset)} rays, x{count / len(subset):.0f})"
            )
        ours = np.where(rendering.mask.ravel()[subset], rendering.distance.ravel()[subset], np.inf)
        camgeo_error, camgeo_misses = _errors(ours, truth)
        reference_error, reference_misses = _errors(reference_distance, truth)
        rows.append(
            Row(
                operation=f"render_mesh {kind}, {mesh.num_faces} textured triangles",
                size=f"{width}x{height}, {rendering.mask.mean():.0%} covered",
                camgeo_s=camgeo_s,
                reference=reference_name,
                reference_s=reference_s,
                camgeo_error=camgeo_error,
                reference_error=reference_error,
                error_unit=f"max rel. range error (misses: {camgeo_misses} vs {reference_misses})",
            )
        )
    return rows


BENCHMARKS = [bench_render]

"""Correspondences across images: matches consistent with the true geometry, tracks, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.epipolar import (
    essential_from_pose,
    find_essential_matrix,
    fundamental_from_essential,
    sampson_distance,
)
from camgeo.reconstruction.correspondences import find_image_correspondences
from camgeo.testing import data_path
from camgeo.testing.render_scenes import make_rendered_scene
from camgeo.triangulation import triangulate_two_view

pytest.importorskip("cv2")


@pytest.fixture(scope="module")
def rendered():
    return make_rendered_scene(0, num_views=3)


def test_tracks_follow_the_true_geometry(rendered):
    views = rendered.views
    result = find_image_correspondences([v.image for v in views], rng=0)
    lengths = result.track_lengths()
    assert result.num_tracks > 50 and np.count_nonzero(lengths == 3) > 10
    obs = result.observations
    # One observation per image and track at most.
    keys = obs.point_idx * 10 + obs.image_idx
    assert len(np.unique(keys)) == len(keys)
    for (i, j), pairs in result.matches.items():
        cam_i, cam_j = views[i].camera, views[j].camera
        j_from_i = cam_j.cam_from_world @ cam_i.cam_from_world.inverse()
        K_i, K_j = np.asarray(cam_i.model.K), np.asarray(cam_j.model.K)
        f = fundamental_from_essential(essential_from_pose(j_from_i), K_i, K_j)
        d = sampson_distance(f, result.keypoints[i][pairs[:, 0]], result.keypoints[j][pairs[:, 1]])
        assert np.mean(d < 2.0) > 0.95, (i, j)
    assert "tracks=" in repr(result)


def test_orb_and_unverified_matching_run(rendered):
    images = [v.image for v in rendered.views[:2]]
    orb = find_image_correspondences(images, features="orb", rng=0)
    raw = find_image_correspondences(images, verify=False, mutual=False, rng=0)
    verified = find_image_correspondences(images, rng=0)
    assert orb.num_tracks > 0
    assert raw.num_tracks >= verified.num_tracks > 0


def test_find_image_correspondences_rejects_bad_input(rendered):
    image = rendered.views[0].image
    with pytest.raises(ValueError, match="images"):
        find_image_correspondences([image])
    with pytest.raises(ValueError, match="features"):
        find_image_correspondences([image, image], features="surf")
    with pytest.raises(ValueError, match="ratio"):
        find_image_correspondences([image, image], ratio=1.5)
    with pytest.raises(ValueError, match=r"images\[1\]"):
        find_image_correspondences([image, np.zeros((4, 4, 2))])


@pytest.mark.data("sagrada-familia-4view")
def test_sagrada_familia_tracks_span_three_views_and_triangulate():
    cv2 = pytest.importorskip("cv2")
    from camgeo import create_camera

    folder = data_path("sagrada-familia-4view")
    paths = sorted(folder.glob("*.jpg"))
    images = [cv2.imread(str(p)) for p in paths]
    result = find_image_correspondences(images, rng=0)
    lengths = result.track_lengths()
    assert np.count_nonzero(lengths >= 3) >= 100, result
    # Two-view triangulations of the first pair's tracks reproject within 2 px.
    height, width = images[0].shape[:2]
    camera = create_camera(fx=350.0, image_size=(width, height))
    pairs = result.matches[(0, 1)]
    p1, p2 = result.keypoints[0][pairs[:, 0]], result.keypoints[1][pairs[:, 1]]
    fit = find_essential_matrix(p1, p2, camera, threshold_px=2.0, rng=0)
    assert fit.success, fit.reason
    m = fit.inlier_mask
    rays1, _ = camera.model.unproject(p1[m])
    rays2, _ = camera.model.unproject(p2[m])
    points, valid = triangulate_two_view(rays1, rays2, fit.cam2_from_cam1)
    reproj1, _ = camera.model.project(points[valid])
    reproj2, _ = camera.model.project(np.asarray(fit.cam2_from_cam1.apply(points[valid])))
    err = np.maximum(np.linalg.norm(reproj1 - p1[m][valid], axis=1),
                     np.linalg.norm(reproj2 - p2[m][valid], axis=1))  # fmt: skip
    assert valid.mean() > 0.9 and np.median(err) < 2.0 and np.mean(err < 2.0) > 0.9

"""The depth-based warps' names before ``warp_view_*`` stay one release, and warn.

Issue 15 ("Names that read once"): ``warp_inverse``/``warp_forward`` sat beside the 2D
``warp_image_inverse``/``warp_image_forward``; the depth-based pair is now ``warp_view_*``.
"""

import numpy as np
import pytest

import camgeo.imaging
from camgeo.camera import create_camera
from camgeo.lie import Pose


@pytest.mark.parametrize(
    ("old", "new"),
    [("warp_inverse", "warp_view_inverse"), ("warp_forward", "warp_view_forward")],
)
def test_the_old_name_warns_and_gives_the_same_result(old, new):
    camera = create_camera(fx=10.0, image_size=(4, 3))
    image = np.arange(12.0).reshape(3, 4)
    depth = np.full((3, 4), 2.0)
    pose = Pose(np.eye(3), [0.2, 0.0, 0.0])
    expected = getattr(camgeo.imaging, new)(image, depth, camera, camera, pose, fill=-1.0)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*use camgeo.imaging.{new}"):
        warped, valid = getattr(camgeo.imaging, old)(image, depth, camera, camera, pose, fill=-1.0)
    np.testing.assert_array_equal(warped, expected[0])
    np.testing.assert_array_equal(valid, expected[1])
    assert not valid.all()  # the comparison covers the holes' fill too


def test_the_old_names_are_exported_beside_the_new():
    for old, new in (("warp_inverse", "warp_view_inverse"), ("warp_forward", "warp_view_forward")):
        assert old in camgeo.imaging.__all__ and new in camgeo.imaging.__all__
        assert getattr(camgeo.imaging, old).__wrapped__ is getattr(camgeo.imaging, new)

"""camgeo.testing.cameras.example_pinhole_lens: the fixed lens of the single-item path tests."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.camera.models.pinhole import DISTORTION_COUNTS
from camgeo.testing.cameras import EXAMPLE_COEFFICIENTS, example_pinhole_lens


@pytest.mark.parametrize("num_distortion", DISTORTION_COUNTS)
@pytest.mark.parametrize("skew", [False, True])
def test_example_pinhole_lens_takes_the_first_coefficients(num_distortion, skew):
    model, size = example_pinhole_lens(num_distortion, skew=skew, scale=2.0)
    assert size == (640, 480)
    assert model.num_distortion == num_distortion and model.has_skew == skew
    params = np.asarray(model.params)
    head = [500.0, 480.0, 320.0, 240.0] + ([1.5] if skew else [])
    np.testing.assert_array_equal(params[: len(head)], head)
    expected = 2.0 * np.asarray(EXAMPLE_COEFFICIENTS[:num_distortion])
    np.testing.assert_array_equal(params[len(head) :], expected)
    # The lens maps its principal point to itself and inverts its own projection.
    pixels = np.array([[320.0, 240.0], [400.0, 300.0]])
    rays, valid = model.unproject(pixels)
    back, ok = model.project(np.asarray(rays))
    assert np.asarray(valid).all() and np.asarray(ok).all()
    np.testing.assert_allclose(np.asarray(back), pixels, atol=1e-9)


def test_example_pinhole_lens_refuses_a_count_opencv_has_not():
    with pytest.raises(ValueError, match="num_distortion must be one of"):
        example_pinhole_lens(6)

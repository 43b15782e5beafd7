"""COLMAP camera model names and parameter lists <-> camgeo models, half-pixel shift included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from camgeo.camera.colmap import (
    COLMAP_MODEL_IDS,
    COLMAP_MODELS,
    colmap_from_model,
    model_from_colmap,
)
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import PinholeModel

_finite = {"allow_nan": False, "allow_infinity": False}

# Realistic ranges per COLMAP parameter: focal lengths and principal points in pixels.
RANGES = {
    "f": (50.0, 5000.0),
    "fx": (50.0, 5000.0),
    "fy": (50.0, 5000.0),
    "cx": (1.0, 4000.0),
    "cy": (1.0, 3000.0),
    "k": (-0.5, 0.5),
    "k1": (-0.5, 0.5),
    "k2": (-0.2, 0.2),
    "p1": (-0.01, 0.01),
    "p2": (-0.01, 0.01),
    "k3": (-0.1, 0.1),
    "k4": (-0.1, 0.1),
    "k5": (-0.05, 0.05),
    "k6": (-0.02, 0.02),
}


@st.composite
def colmap_cameras(draw, names=tuple(COLMAP_MODELS)):
    """(name, params) with every parameter in its realistic range, some exactly zero."""
    name = draw(st.sampled_from(names))
    params = []
    for key in COLMAP_MODELS[name]:
        low, high = RANGES[key]
        value = draw(st.floats(low, high, **_finite))
        if key not in ("f", "fx", "fy", "cx", "cy") and draw(st.booleans()):
            value = 0.0
        params.append(value)
    return name, params


def test_every_name_maps_to_the_expected_camgeo_parameters():
    f, fx, fy, cx, cy = 500.0, 510.0, 505.0, 320.25, 240.75
    k1, k2, p1, p2, k3, k4, k5, k6 = 0.1, -0.02, 1e-3, -2e-3, 0.01, 0.05, -0.01, 0.002
    cases = {
        "SIMPLE_PINHOLE": ([f, cx, cy], PinholeModel, [f, f, cx - 0.5, cy - 0.5]),
        "PINHOLE": ([fx, fy, cx, cy], PinholeModel, [fx, fy, cx - 0.5, cy - 0.5]),
        "SIMPLE_RADIAL": (
            [f, cx, cy, k1],
            PinholeModel,
            [f, f, cx - 0.5, cy - 0.5, k1, 0, 0, 0],
        ),
        "RADIAL": (
            [f, cx, cy, k1, k2],
            PinholeModel,
            [f, f, cx - 0.5, cy - 0.5, k1, k2, 0, 0],
        ),
        "OPENCV": (
            [fx, fy, cx, cy, k1, k2, p1, p2],
            PinholeModel,
            [fx, fy, cx - 0.5, cy - 0.5, k1, k2, p1, p2],
        ),
        "OPENCV_FISHEYE": (
            [fx, fy, cx, cy, k1, k2, k3, k4],
            KannalaBrandtModel,
            [fx, fy, cx - 0.5, cy - 0.5, k1, k2, k3, k4],
        ),
        "FULL_OPENCV": (
            [fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6],
            PinholeModel,
            [fx, fy, cx - 0.5, cy - 0.5, k1, k2, p1, p2, k3, k4, k5, k6],
        ),
    }
    assert set(cases) == set(COLMAP_MODELS) == set(COLMAP_MODEL_IDS)
    for name, (colmap_params, cls, expected) in cases.items():
        model = model_from_colmap(name, colmap_params)
        assert type(model) is cls, name
        assert not getattr(model, "has_skew", False)
        np.testing.assert_array_equal(model.params, expected, err_msg=name)
        assert colmap_from_model(model, name) == (name, colmap_params)


@given(colmap_cameras())
def test_round_trip_through_camgeo_is_exact(camera):
    name, params = camera
    model = model_from_colmap(name, params)
    assert colmap_from_model(model, name) == (name, params)
    # The smallest exact COLMAP model describes the same camgeo model.
    smallest, smallest_params = colmap_from_model(model)
    assert len(smallest_params) <= len(params)
    again = model_from_colmap(smallest, smallest_params)
    assert type(again) is type(model)
    wide = np.zeros(max(again.num_params, model.num_params))
    np.testing.assert_array_equal(
        np.concatenate([again.params, wide])[: wide.size],
        np.concatenate([model.params, wide])[: wide.size],
    )


@given(
    colmap_cameras(),
    st.floats(-1e4, 1e4, **_finite),
    st.floats(-1e4, 1e4, **_finite),
)
def test_round_trip_with_any_principal_point_is_within_rounding(camera, cx, cy):
    name, params = camera
    index = COLMAP_MODELS[name].index("cx")
    params[index : index + 2] = [cx, cy]
    model = model_from_colmap(name, params)
    _, back = colmap_from_model(model, name)
    np.testing.assert_allclose(back, params, rtol=1e-15, atol=1e-12)


def test_principal_point_shift_in_both_directions():
    model = PinholeModel([600.0, 600.0, 0.0, 0.0])
    assert colmap_from_model(model) == ("SIMPLE_PINHOLE", [600.0, 0.5, 0.5])
    back = model_from_colmap("PINHOLE", [600.0, 600.0, 0.5, 0.5])
    np.testing.assert_array_equal(back.params, [600.0, 600.0, 0.0, 0.0])
    # A COLMAP image of width W has its centre at W / 2; camgeo's at (W - 1) / 2.
    width, height = 640, 480
    centred = model_from_colmap("SIMPLE_PINHOLE", [500.0, width / 2, height / 2])
    np.testing.assert_array_equal(centred.params[2:], [(width - 1) / 2, (height - 1) / 2])


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        ([600.0, 600.0, 319.5, 239.5], "SIMPLE_PINHOLE"),
        ([600.0, 601.0, 319.5, 239.5], "PINHOLE"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0.0, 0.0, 0.0], "SIMPLE_RADIAL"),
        ([600.0, 600.0, 319.5, 239.5, 0.0, 0.0, 0.0, 0.0], "SIMPLE_PINHOLE"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0.01, 0.0, 0.0], "RADIAL"),
        ([600.0, 600.0, 319.5, 239.5, 0.0, 0.01, 0.0, 0.0], "RADIAL"),
        ([600.0, 601.0, 319.5, 239.5, 0.1, 0.0, 0.0, 0.0], "OPENCV"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0.0, 1e-3, 0.0], "OPENCV"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0.0, 0.0, 0.0, 0.0], "SIMPLE_RADIAL"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0.0, 0.0, 0.0, 0.01], "FULL_OPENCV"),
        ([600.0, 600.0, 319.5, 239.5, 0.1, 0, 0, 0, 0, 0.2, 0, 0], "FULL_OPENCV"),
        ([600.0, 600.0, 319.5, 239.5, 0.1] + [0.0] * 13, "SIMPLE_RADIAL"),
    ],
)
def test_smallest_exact_colmap_model_is_chosen(params, expected):
    name, colmap_params = colmap_from_model(PinholeModel(params))
    assert name == expected
    assert len(colmap_params) == len(COLMAP_MODELS[expected])


def test_fisheye_and_skew_free_models():
    fisheye = KannalaBrandtModel([300.0, 300.0, 639.5, 511.5, 0.01, 0.0, 0.0, 0.0])
    assert colmap_from_model(fisheye) == (
        "OPENCV_FISHEYE",
        [300.0, 300.0, 640.0, 512.0, 0.01, 0.0, 0.0, 0.0],
    )
    with_zero_skew = PinholeModel([600.0, 600.0, 319.5, 239.5, 0.0], skew=True)
    assert colmap_from_model(with_zero_skew) == ("SIMPLE_PINHOLE", [600.0, 320.0, 240.0])
    fisheye_zero_skew = KannalaBrandtModel(
        [300.0, 300.0, 639.5, 511.5, 0.0, 0.01, 0.0, 0.0, 0.0], skew=True
    )
    assert colmap_from_model(fisheye_zero_skew)[0] == "OPENCV_FISHEYE"


@pytest.mark.parametrize(
    ("model", "name", "message"),
    [
        (PinholeModel([600.0, 600.0, 1, 1, 0.1, 0, 0, 0, 0.01]), "OPENCV", "OPENCV has no k3"),
        (PinholeModel([600.0, 601.0, 1, 1]), "SIMPLE_PINHOLE", r"fx = 600.0 != fy = 601.0"),
        (PinholeModel([600.0, 600.0, 1, 1, 0, 0, 1e-3, 0]), "RADIAL", "RADIAL has no p1"),
        (PinholeModel([600.0, 600.0, 1, 1, 0, 0.1, 0, 0]), "SIMPLE_RADIAL", "has no k2"),
        (PinholeModel([600.0, 600.0, 1, 1, 0.1, 0, 0, 0]), "PINHOLE", "PINHOLE has no k1"),
        (PinholeModel([600.0, 600.0, 1, 1]), "OPENCV_FISHEYE", "OPENCV_FISHEYE is a fisheye"),
        (KannalaBrandtModel([3e2, 3e2, 1, 1, 0, 0, 0, 0]), "PINHOLE", "perspective model"),
        (PinholeModel([600.0, 600.0, 1, 1, 2.0], skew=True), "PINHOLE", "no skew"),
    ],
)
def test_rejects_a_colmap_model_that_cannot_represent_the_model(model, name, message):
    with pytest.raises(ValueError, match=f"by COLMAP's {name}: .*{message}"):
        colmap_from_model(model, name)


def test_rejects_models_no_colmap_model_represents():
    prism = PinholeModel([600.0, 600.0, 1, 1, 0.1, 0, 0, 0, 0, 0, 0, 0, 1e-3, 0, 0, 0])
    with pytest.raises(ValueError, match="any COLMAP model .*FULL_OPENCV: FULL_OPENCV has no s1"):
        colmap_from_model(prism)
    tilted = PinholeModel([600.0, 600.0, 1, 1] + [0.0] * 12 + [0.01, 0.0])
    with pytest.raises(ValueError, match="has no tau_x"):
        colmap_from_model(tilted)
    skewed = KannalaBrandtModel([3e2, 3e2, 1, 1, 1.5, 0, 0, 0, 0], skew=True)
    with pytest.raises(ValueError, match="COLMAP has no skew; the model has skew = 1.5"):
        colmap_from_model(skewed)
    batched = PinholeModel(np.ones((2, 4)))
    with pytest.raises(ValueError, match=r"model must be unbatched .* got shape \(2,\)"):
        colmap_from_model(batched)
    with pytest.raises(TypeError, match="model must be a CameraModel; got list"):
        colmap_from_model([600.0, 600.0, 1.0, 1.0])


def test_rejects_unknown_names_and_wrong_counts():
    known = "'SIMPLE_PINHOLE', 'PINHOLE', 'SIMPLE_RADIAL', 'RADIAL', 'OPENCV', 'OPENCV_FISHEYE'"
    with pytest.raises(ValueError, match=f"name must be one of {known}, 'FULL_OPENCV'; got 'FOV'"):
        model_from_colmap("FOV", [1.0, 2.0, 3.0, 4.0, 5.0])
    with pytest.raises(ValueError, match="name must be one of .*; got 'opencv'"):
        colmap_from_model(PinholeModel([1.0, 1.0, 0.0, 0.0]), "opencv")
    with pytest.raises(ValueError, match=r"params must have 3 values \(f, cx, cy\) for COLMAP's "):
        model_from_colmap("SIMPLE_PINHOLE", [500.0, 320.0, 240.0, 0.1])
    with pytest.raises(ValueError, match="params must have 12 values .* FULL_OPENCV; got 8"):
        model_from_colmap("FULL_OPENCV", np.ones(8))
    with pytest.raises(ValueError, match="fy must be finite; got nan"):
        model_from_colmap("PINHOLE", [500.0, np.nan, 320.0, 240.0])
    with pytest.raises(ValueError, match="params must have P >= 1"):
        model_from_colmap("PINHOLE", np.zeros(0))


def test_batched_parameter_lists_give_batched_models():
    params = np.array([[500.0, 320.0, 240.0, 0.1], [600.0, 330.0, 250.0, -0.1]])
    model = model_from_colmap("SIMPLE_RADIAL", params)
    assert model.shape == (2,)
    np.testing.assert_array_equal(model.params[1], [600.0, 600.0, 329.5, 249.5, -0.1, 0, 0, 0])
    assert colmap_from_model(model[1]) == ("SIMPLE_RADIAL", params[1].tolist())


@pytest.mark.torch
def test_torch_parameters_stay_torch_and_differentiable():
    torch = pytest.importorskip("torch")
    params = torch.tensor([300.0, 310.0, 640.0, 512.0, 0.01, 0.0, 0.0, 0.0], requires_grad=True)
    model = model_from_colmap("OPENCV_FISHEYE", params)
    assert isinstance(model.params, torch.Tensor) and model.params.dtype == torch.float32
    pixels, _ = model.project(torch.tensor([[0.0, 0.0, 1.0]]))
    pixels.sum().backward()
    np.testing.assert_allclose(params.grad.numpy(), [0, 0, 1, 1, 0, 0, 0, 0])
    np.testing.assert_allclose(pixels.detach().numpy(), [[639.5, 511.5]])
    name, back = colmap_from_model(model)
    assert name == "OPENCV_FISHEYE" and back == pytest.approx(params.tolist())

"""One result base: every ``*Result`` shares ``success``, ``reason``, truthiness and the
repr header through :class:`camgeo._results.Result` (issue 15, "One result base")."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil

import numpy as np
import pytest

import camgeo
from camgeo import create_camera
from camgeo._results import Result
from camgeo.lie import Pose
from camgeo.observations import Observations


@dataclasses.dataclass(frozen=True, repr=False)
class _Fit(Result):
    value: float
    success: bool
    reason: str = ""
    _cache: object = None


def test_truthiness_is_success():
    assert _Fit(1.0, True) and bool(_Fit(1.0, True)) is True
    assert not _Fit(1.0, False, "degenerate") and bool(_Fit(1.0, False, "x")) is False
    assert bool(_Fit(1.0, np.bool_(False), "x")) is False  # NumPy bools read the same


def test_repr_header_and_default_fields():
    assert repr(_Fit(1.5, True)) == "_Fit(success, value=1.5)"
    assert repr(_Fit(1.5, True, "converged")) == "_Fit(success: converged, value=1.5)"
    assert (
        repr(_Fit(1.5, False, "collinear points")) == "_Fit(failure: collinear points, value=1.5)"
    )
    assert repr(_Fit(1.5, False)) == "_Fit(failure, value=1.5)"


def _result_classes() -> dict[str, type]:
    """Every class named ``*Result`` defined in a camgeo module, found by importing them all."""
    found = {}
    for info in pkgutil.walk_packages(camgeo.__path__, "camgeo."):
        if info.name.rsplit(".", 1)[-1] == "__main__":
            continue
        module = importlib.import_module(info.name)
        for name, cls in inspect.getmembers(module, inspect.isclass):
            if name.endswith("Result") and cls.__module__ == module.__name__ and cls is not Result:
                found[name] = cls
    return found


def _pose():
    return Pose(np.eye(3), np.zeros(3))


def _observations(num_points):
    pixels = np.zeros((2 * num_points, 2))
    return Observations(
        np.repeat(np.arange(num_points), 2),
        np.tile([0, 1], num_points),
        pixels,
        num_points=num_points,
        num_images=2,
    )


def _mask(success):
    return np.array([success, True, False])


def _build(name: str, success: bool, reason: str):
    """A minimal instance of each result: what its repr reads, nothing more."""
    camera = create_camera(fx=500.0, image_size=(640, 480))
    pose = _pose() if success else None
    cls = RESULTS[name]
    if name == "LeastSquaresResult":
        return cls({"x": np.zeros(2)}, success, None, reason, 2.0, 1.0, 3, (), {}, 4, 2, 0.0)
    if name == "ReconstructionResult":
        registered, valid = np.array([success, True]), np.array([success])
        return cls(
            (camera, None),
            np.zeros((1, 3)),
            valid,
            _observations(1),
            registered,
            {},
            None,
            1.0,
            0.5,
            (),
            success,
            reason,
        )
    if name == "CorrespondenceResult":
        matches = {(0, 1): np.zeros((1, 2), dtype=int)} if success else {}
        return cls(_observations(1 if success else 0), [np.zeros((1, 2))] * 2, matches)
    if name == "BundleAdjustmentResult":
        empty = np.zeros(0, dtype=int)
        return cls(
            [camera],
            np.zeros((1, 3)),
            success,
            None,
            reason,
            2.0,
            1.0,
            1.5,
            1.0,
            np.zeros((2, 2)),
            np.ones(2, bool),
            empty,
            empty,
            empty,
            3,
            "first camera",
        )
    if name == "TriangulationResult":
        valid = np.array([success, False])
        status = np.array([0 if success else 1, 1], dtype=np.int8)
        nan = np.full(2, np.nan)
        return cls(
            np.zeros((2, 3)),
            valid,
            status,
            nan,
            nan,
            nan,
            valid,
            np.full(2, 2),
            None,
            "linear",
            False,
            0,
        )
    if name == "RansacResult":
        model = np.eye(3) if success else None
        return cls(model, _mask(success), 2, 1.0, 10, 10, 0, 0, 0, "confidence", success, reason)
    if name == "FundamentalResult":
        return cls(np.eye(3) if success else None, _mask(success), success, reason)
    if name == "HomographyResult":
        return cls(np.eye(3) if success else None, _mask(success), 0.5, success, reason)
    if name == "RelativePoseResult":
        return cls(pose, np.zeros((3, 3)), _mask(success), success, reason)
    if name == "EssentialResult":
        return cls(np.eye(3) if success else None, pose, _mask(success), success, reason)
    if name == "DemoResult":
        return cls(["cam", "tool_tip"], pose, *[np.zeros(2)] * 4, 0.0, np.zeros(3), 0.0, 0.0, None)
    if name == "CalibrationResult":
        return cls(
            camera if success else None,
            None,
            0.2,
            np.zeros(2),
            [],
            ("fx",),
            np.zeros(1),
            np.zeros((1, 1)),
            (),
            success,
            reason,
            (),
            None,
            None,
        )
    if name == "StereoCalibrationResult":
        return cls(
            pose,
            np.zeros((6, 6)),
            None,
            0.2,
            0.2,
            0.2,
            [],
            [],
            camera,
            camera,
            success,
            reason,
            None,
        )
    if name == "PnPResult":
        return cls(pose, success, reason)
    if name == "CameraPoseResult":
        return cls(
            pose, camera, _mask(success), 0.5, np.zeros((6, 6)), "p3p_ransac", success, reason
        )
    raise AssertionError(f"no sample of {name}: add one to _build")


RESULTS = _result_classes()
#: Results whose verdict is derived from their fields (the reason is theirs, not the sample's).
DERIVED = {"CorrespondenceResult", "TriangulationResult", "DemoResult"}
#: Results that cannot fail: a failed step raises instead.
NEVER_FAIL = {"DemoResult"}


def test_the_fifteen_results_are_found():
    assert len(RESULTS) >= 15 and {"RansacResult", "PnPResult", "DemoResult"} <= set(RESULTS)


@pytest.mark.parametrize("name", sorted(RESULTS))
def test_every_result_derives_from_the_base(name):
    cls = RESULTS[name]
    assert issubclass(cls, Result), f"{cls.__module__}.{name} does not derive from Result"
    assert dataclasses.is_dataclass(cls) and cls.__repr__ is Result.__repr__


CASES = [
    (name, success)
    for name in sorted(RESULTS)
    for success in (True, False)
    if success or name not in NEVER_FAIL
]


@pytest.mark.parametrize(("name", "success"), CASES)
def test_truthiness_and_repr_header(name, success):
    result = _build(name, success, "" if success else "too few inliers")
    assert bool(result) is success and bool(result.success) is success
    text = repr(result)
    if success:
        assert text.startswith(f"{name}(success")
        assert result.reason == "" or text.startswith(f"{name}(success: {result.reason}")
    else:
        assert result.reason and text.startswith(f"{name}(failure: {result.reason}")
        if name not in DERIVED:
            assert result.reason == "too few inliers"
    assert text.endswith(")")

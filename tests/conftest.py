"""Shared fixtures: backends, seeded generators, hypothesis profiles, the data marker."""

from __future__ import annotations

import hashlib
import importlib.util
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from camgeo import _compiled
from camgeo.testing.data import data_path

# Deterministic and bounded by default (as SciPy does); "randomized" for nightly runs:
# HYPOTHESIS_PROFILE=randomized pytest
settings.register_profile(
    "deterministic",
    derandomize=True,
    database=None,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.register_profile("randomized", max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

HAS_TORCH = importlib.util.find_spec("torch") is not None
BACKENDS = ["numpy", pytest.param("torch", marks=pytest.mark.torch)]

# Per-dtype tolerances for comparisons that should hold to rounding.
TOLERANCE = {"float64": 1e-12, "float32": 1e-5}


def pytest_configure(config):
    config.addinivalue_line("markers", "data(name): needs ../shared/data/<name>")


def pytest_runtest_setup(item):
    for mark in item.iter_markers(name="data"):
        for name in mark.args:
            if not data_path(name).exists():
                pytest.skip(f"missing data: {data_path(name)}")
    if item.get_closest_marker("torch") is not None and not HAS_TORCH:
        pytest.skip("missing library: torch")


@pytest.fixture(scope="module", params=["compiled", "generic"])
def estimator_path(request):
    """Run a module's tests on the estimators' compiled path, then on the generic one.

    ``pytestmark = pytest.mark.usefixtures("estimator_path")`` makes a module's bad-input
    and robustness tests hold for both: the generic path is the one inside
    ``camgeo._compiled.references()``.
    """
    if request.param == "generic":
        with _compiled.references():
            yield request.param
    else:
        yield request.param


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from the test id, so every test has its own stable seed."""
    digest = hashlib.sha256(request.node.nodeid.encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


class Backend:
    """Builds test inputs in one backend and reads results back as NumPy."""

    def __init__(self, name: str):
        self.name = name
        if name == "torch":
            import torch

            self.torch = torch

    def asarray(self, value, dtype="float64"):
        value = np.asarray(value, dtype=dtype)
        if self.name == "numpy":
            return value
        return self.torch.tensor(value)

    def to_numpy(self, value):
        if self.name == "torch":
            assert isinstance(value, self.torch.Tensor), type(value)
            return value.detach().cpu().numpy()
        assert isinstance(value, np.ndarray), type(value)
        return value


@pytest.fixture(params=BACKENDS)
def backend(request) -> Backend:
    """Runs a test once with NumPy inputs and once with torch inputs."""
    return Backend(request.param)

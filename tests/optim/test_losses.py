"""Robust losses: SciPy's values at scale 1 and with f_scale, derivatives, and make_loss."""

from __future__ import annotations

import numpy as np
import pytest

from camgeo.optim import LOSSES, HuberLoss, Loss, TrivialLoss, make_loss

# SciPy's rho_0(z) (scipy.optimize.least_squares, "loss"), written out.
SCIPY = {
    "linear": lambda z: z,
    "huber": lambda z: np.where(z <= 1, z, 2 * np.sqrt(z) - 1),
    "soft_l1": lambda z: 2 * (np.sqrt(1 + z) - 1),
    "cauchy": np.log1p,
    "arctan": np.arctan,
}


@pytest.mark.parametrize("name", list(LOSSES))
@pytest.mark.parametrize("scale", [1.0, 0.3, 4.0])
def test_loss_values_and_derivatives(name, scale):
    loss = make_loss(name, scale)
    s = np.concatenate([[0.0], np.geomspace(1e-4, 1e3, 40) * scale**2])
    rho, rho1, rho2 = loss.evaluate(s)
    if name in SCIPY:  # rho(s) = C^2 rho_0(s / C^2), SciPy's f_scale convention
        np.testing.assert_allclose(rho, scale**2 * SCIPY[name](s / scale**2), rtol=1e-13)
    assert rho[0] == 0.0 and rho1[0] == pytest.approx(1.0)
    assert np.all(np.diff(rho) >= 0) and np.all(rho1 >= 0)
    step = 1e-5 * (s + scale**2)  # central differences at a step relative to the scale
    kink = (np.abs(s - scale**2) < 2 * step) | (s == 0)  # joints, and one-sided at 0
    if name == "sigma_consensus":  # its weight has a square-root cusp at 0
        kink |= s < 1e-3 * scale**2
    upper, lower = loss.evaluate(s + step), loss.evaluate(np.maximum(s - step, 0.0))
    span = (s + step) - np.maximum(s - step, 0.0)
    np.testing.assert_allclose(((upper[0] - lower[0]) / span)[~kink], rho1[~kink], rtol=1e-5)
    np.testing.assert_allclose(
        ((upper[1] - lower[1]) / span)[~kink], rho2[~kink], rtol=1e-5, atol=1e-8 / scale**2
    )


def test_make_loss():
    assert isinstance(make_loss(None), TrivialLoss) and make_loss(None).is_trivial
    huber = HuberLoss(2.0)
    assert make_loss(huber) is huber and repr(huber) == "HuberLoss(scale=2)"
    with pytest.raises(ValueError, match="loss must be one of 'linear', 'huber'"):
        make_loss("l1")
    with pytest.raises(TypeError, match="loss must be a name"):
        make_loss(3)
    with pytest.raises(ValueError, match="loss_scale must be None"):
        make_loss(huber, 1.0)
    with pytest.raises(ValueError, match="scale must be > 0"):
        HuberLoss(-1.0)


def test_a_custom_convex_loss_uses_the_triggs_correction():
    """A loss with rho'' > 0 goes through the corrected Jacobian and still converges."""
    from camgeo.testing import optim_problems

    class Quartic(Loss):  # rho(s) = s + s^2 / 2: convex, rho'' = 1 > 0
        def evaluate(self, s):
            return s + 0.5 * s * s, 1.0 + s, np.ones_like(s)

    sample = optim_problems.curve_fit(0, noise=0.1, loss=Quartic())
    from camgeo.optim import solve_least_squares

    result = solve_least_squares(sample.problem)
    assert result.success, result.reason

    def gradient(coeffs):  # sum rho'(s) r dr/dx, zero at the minimum
        residuals, (jacobian,) = sample.problem.groups[0].function(coeffs)
        return ((1.0 + residuals**2) * residuals) @ jacobian

    start = gradient(sample.problem.blocks["coeffs"].value)
    assert np.max(np.abs(gradient(result.values["coeffs"]))) < 1e-7 * np.max(np.abs(start))

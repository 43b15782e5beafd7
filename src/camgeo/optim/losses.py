"""Robust losses: ``rho(s)`` of the squared norm ``s`` of one residual.

A group's cost is ``0.5 * sum_m rho(s_m)``, so a 2-vector residual is down-weighted as a
whole (as in Ceres). Every loss has a ``scale`` ``a`` > 0 in the unit of the residuals,
``rho(s) = a**2 * rho_0(s / a**2)``: SciPy's ``least_squares(loss=..., f_scale=a)``
convention and Ceres' ``HuberLoss(a)``.

See docs/optim.md, "Robust losses".
"""

from __future__ import annotations

import math

import numpy as np

from camgeo._validation import check_choice, check_positive

__all__ = [
    "Loss",
    "TrivialLoss",
    "HuberLoss",
    "SoftL1Loss",
    "CauchyLoss",
    "ArctanLoss",
    "TukeyLoss",
    "SigmaConsensusLoss",
    "LOSSES",
    "make_loss",
]


class Loss:
    """A robust loss ``rho`` of squared residual norms, with its scale ``a``.

    Subclasses implement :meth:`evaluate` (or :meth:`_unit` for a loss
    defined at scale 1, which ``evaluate`` rescales). ``rho`` must be
    increasing with ``rho(0) = 0`` and ``rho'(0) = 1`` so that small
    residuals count as in plain least squares.
    """

    name = "custom"

    def __init__(self, scale: float = 1.0):
        self.scale = check_positive("scale", scale)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(scale={self.scale:g})"

    @property
    def is_trivial(self) -> bool:
        return False

    def evaluate(self, s: np.ndarray):
        """``(rho, rho', rho'')`` at squared norms ``s`` (M,), each (M,).

        Derivatives are with respect to ``s``: ``rho'(s) = d rho / d s``.
        """
        a2 = self.scale * self.scale
        rho, rho1, rho2 = self._unit(s / a2)
        return a2 * rho, rho1, rho2 / a2

    def _unit(self, z: np.ndarray):
        raise NotImplementedError


class TrivialLoss(Loss):
    """``rho(s) = s``: plain least squares (its scale has no effect)."""

    name = "linear"

    @property
    def is_trivial(self) -> bool:
        return True

    def _unit(self, z):
        return z, np.ones_like(z), np.zeros_like(z)


class HuberLoss(Loss):
    """Huber: quadratic up to norm ``scale``, linear in the norm beyond."""

    name = "huber"

    def _unit(self, z):
        inlier = z <= 1.0
        root = np.sqrt(np.where(inlier, 1.0, z))
        rho = np.where(inlier, z, 2.0 * root - 1.0)
        rho1 = np.where(inlier, 1.0, 1.0 / root)
        rho2 = np.where(inlier, 0.0, -0.5 / (root * root * root))
        return rho, rho1, rho2


class SoftL1Loss(Loss):
    """Soft L1 (pseudo-Huber): ``2 (sqrt(1 + z) - 1)``."""

    name = "soft_l1"

    def _unit(self, z):
        root = np.sqrt(1.0 + z)
        return 2.0 * (root - 1.0), 1.0 / root, -0.5 / (root * root * root)


class CauchyLoss(Loss):
    """Cauchy (Lorentzian): ``log(1 + z)``."""

    name = "cauchy"

    def _unit(self, z):
        inverse = 1.0 / (1.0 + z)
        return np.log1p(z), inverse, -inverse * inverse


class ArctanLoss(Loss):
    """Arctan: ``arctan(z)``, bounded by ``pi / 2 * scale**2``."""

    name = "arctan"

    def _unit(self, z):
        inverse = 1.0 / (1.0 + z * z)
        return np.arctan(z), inverse, -2.0 * z * inverse * inverse


class TukeyLoss(Loss):
    """Tukey's biweight: residuals with norm beyond ``scale`` get no weight at all."""

    name = "tukey"

    def _unit(self, z):
        inlier = z <= 1.0
        rest = np.where(inlier, 1.0 - z, 0.0)
        rho = np.where(inlier, (1.0 - rest * rest * rest) / 3.0, 1.0 / 3.0)
        return rho, rest * rest, -2.0 * rest


class SigmaConsensusLoss(Loss):
    """MAGSAC++'s sigma-consensus (Barath et al., CVPR 2020): the noise marginalized out.

    The inlier noise sigma is unknown, uniform on ``(0, sigma_max]``, with ``scale`` the
    0.99 quantile of a 2D inlier's residual norm at ``sigma_max`` (``scale = k sigma_max``,
    ``k = sqrt(-2 ln 0.01)``). The weight ``rho'`` of a residual of norm ``r`` is its
    likelihood so marginalized over ``r``: ``(erf(c) - erf(c r / scale)) / erf(c)``,
    ``c = k / sqrt 2``; 1 at 0, falling to 0 at the scale, 0 beyond; ``rho`` its integral.
    """

    name = "sigma_consensus"

    def _unit(self, z):
        c = _SIGMA_C
        x = np.sqrt(np.clip(z, 0.0, 1.0))
        e = _erf(c * x)
        # int_0^x 2 v erf(c v) dv = x^2 erf(cx) - erf(cx) / (2 c^2) + x exp(-c^2 x^2) / (c sqrt(pi))
        integral = x * x * e - e / (2.0 * c * c) + x * np.exp(-c * c * x * x) / (c * _ROOT_PI)
        rho = (x * x * _ERF_C - integral) / _ERF_C
        # rho'' = -c exp(-c^2 z) / (sqrt(pi z) erf(c)) inside (a cusp: -inf at 0), 0 beyond.
        inside = (z > 0.0) & (z < 1.0)
        safe = np.where(inside, z, 1.0)
        rho2 = np.where(
            inside, -c * np.exp(-c * c * safe) / (_ROOT_PI * np.sqrt(safe) * _ERF_C), 0.0
        )
        rho2 = np.where(z == 0.0, -np.inf, rho2)
        return rho, (_ERF_C - e) / _ERF_C, rho2


_SIGMA_C = math.sqrt(-2.0 * math.log(0.01)) / math.sqrt(2.0)
_ERF_C = math.erf(_SIGMA_C)
_ROOT_PI = math.sqrt(math.pi)
_erf_scalar = np.frompyfunc(math.erf, 1, 1)


def _erf(x: np.ndarray) -> np.ndarray:
    """``erf`` elementwise (math.erf: NumPy has none and SciPy would be loaded for it)."""
    return np.asarray(_erf_scalar(x), dtype=np.float64)


#: The losses by name (SciPy's names where SciPy has the loss).
LOSSES = {
    cls.name: cls
    for cls in (
        TrivialLoss,
        HuberLoss,
        SoftL1Loss,
        CauchyLoss,
        ArctanLoss,
        TukeyLoss,
        SigmaConsensusLoss,
    )
}


def make_loss(loss: str | Loss | None, scale: float | None = None) -> Loss:
    """A :class:`Loss` from a name in :data:`LOSSES` and a scale (default 1), or a Loss itself.

    A Loss instance carries its own scale: giving ``scale`` beside it raises a ValueError.

    Examples
    --------
    >>> make_loss("huber", 2.0)
    HuberLoss(scale=2)
    >>> make_loss(None)
    TrivialLoss(scale=1)
    """
    if isinstance(loss, Loss):
        if scale is not None:
            raise ValueError(
                f"loss_scale must be None when loss is a Loss (it has scale {loss.scale:g}); "
                f"got {scale!r}"
            )
        return loss
    scale = 1.0 if scale is None else scale
    if loss is None:
        return TrivialLoss(scale)
    if isinstance(loss, str):
        return LOSSES[check_choice("loss", loss, tuple(LOSSES))](scale)
    raise TypeError(f"loss must be a name, a Loss or None; got {type(loss).__name__}")

"""The pinhole camera with OpenCV's whole distortion family (``cv2.projectPoints``).

Equations (camera frame x right, y down, z forward; a point ``(X, Y, Z)``)::

    x = X / Z,  y = Y / Z,  s = x^2 + y^2
    f  = (1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3)
    x" = x f + 2 p1 x y + p2 (s + 2 x^2) + s1 s + s2 s^2, y" likewise
    (xd, yd) = tilt(tau_x, tau_y) of (x", y"),   u = fx xd + skew yd + cx,  v = fy yd + cy

Coefficients in OpenCV's order (0, 4, 5, 8, 12 or 14 of them). References: Brown,
"Decentering distortion of lenses", 1966; OpenCV's calib3d documentation. Valid where
``Z > 0`` and the lens map is one-to-one (``r < r_max``); the masks say where.

See docs/cameras.md, "The pinhole model and OpenCV's distortion".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import as_float_arrays
from camgeo.camera.model import CameraModel, intrinsics_from_K
from camgeo.camera.registry import register_model

__all__ = ["PinholeModel", "DISTORTION_NAMES", "DISTORTION_COUNTS"]

#: OpenCV's distortion coefficients, in OpenCV's order.
DISTORTION_NAMES = (
    "k1",
    "k2",
    "p1",
    "p2",
    "k3",
    "k4",
    "k5",
    "k6",
    "s1",
    "s2",
    "s3",
    "s4",
    "tau_x",
    "tau_y",
)
#: The numbers of distortion coefficients OpenCV accepts.
DISTORTION_COUNTS = (0, 4, 5, 8, 12, 14)

# NumPy evaluates large inputs in blocks of this many points (see PinholeModel).
_BLOCK = 8192
# The initial-guess table of the inverse radial curve: _TABLE_SIZE nodes
# uniform in the squared distorted radius q on [0, q_top], where q_top is the
# squared radius of the fold or _TABLE_MAX_Q (a distorted radius of 8 focal
# lengths, beyond any image), whichever is smaller. Linear interpolation is
# good to 1e-6 to 1e-4 relative there (1e-4 on strong_rational_lens), so that
# two Newton steps reach rounding; the tables of one model take 128 KiB.
_TABLE_SIZE = 8192
_TABLE_MAX_Q = 64.0
# The table is resampled from the radial curve at this many radii.
_TABLE_SAMPLES = 32768
# A Newton result is accepted when the residual of the lens map is within
# _TOL_EPS * eps * (1 + |target|): 1.4e-14 in float64, 7.6e-6 in float32.
_TOL_EPS = 64.0
# Newton steps before the convergence check (radial: on c; 2-D: on p).
_RADIAL_STEPS = 2
_PLANE_STEPS = 2
# The fallbacks for the few pixels that have not converged after those steps.
_BRACKET_STEPS = 200
_DAMPED_STEPS = 60
_BACKTRACKS = 12
# A root of the validity polynomials counts as real when its imaginary part is
# below this, relative: a double root (a curve that touches zero) comes out of
# the companion-matrix eigenvalues split by ~sqrt(eps); counting a near-real
# pair as a root can only shrink the valid disc.
_REAL_ROOT_TOL = 1e-6


def _stop_gradient(array):
    return array.detach() if _backend.is_torch(array) else array


def _needs_grad(*arrays) -> bool:
    return any(getattr(array, "requires_grad", False) for array in arrays)


# The parameters of one call ----------------------------------------------------


class _Terms:
    """One call's parameters, unpacked: arrays that broadcast against (..., N), or None.

    A coefficient the model does not have is None, so that the formulas skip
    its work (``k3`` of a 4-coefficient model, the whole denominator below 8).
    """

    __slots__ = ("nd", "fx", "fy", "cx", "cy", "skew", *DISTORTION_NAMES, "tilt")

    def __init__(self, xp, params, nd: int, has_skew: bool):
        self.nd = nd
        self.fx = params[..., 0]
        self.fy = params[..., 1]
        self.cx = params[..., 2]
        self.cy = params[..., 3]
        self.skew = params[..., 4] if has_skew else None
        offset = 5 if has_skew else 4
        values = [params[..., offset + i] for i in range(nd)] + [None] * (14 - nd)
        (
            self.k1,
            self.k2,
            self.p1,
            self.p2,
            self.k3,
            self.k4,
            self.k5,
            self.k6,
            self.s1,
            self.s2,
            self.s3,
            self.s4,
            self.tau_x,
            self.tau_y,
        ) = values
        self.tilt = None
        if nd == 14:
            cos_x, sin_x = xp.cos(self.tau_x), xp.sin(self.tau_x)
            cos_y, sin_y = xp.cos(self.tau_y), xp.sin(self.tau_y)
            # Entries of T = [[a, 0, 0], [b, c, 0], [d, e, g]] and their sines/cosines.
            self.tilt = (
                cos_x,
                -sin_x * sin_y,
                cos_y,
                sin_y,
                -sin_x * cos_y,
                cos_x * cos_y,
                cos_x,
                sin_x,
                cos_y,
                sin_y,
            )

    def subset(self, xp, shape, mask) -> _Terms:
        """The same terms for the points ``mask`` selects out of ``shape``, as 1-D arrays."""
        new = object.__new__(_Terms)
        new.nd = self.nd
        for name in _Terms.__slots__[1:-1]:
            setattr(new, name, _select(xp, getattr(self, name), shape, mask))
        new.tilt = None
        return new


def _select(xp, value, shape, mask):
    """``value`` (broadcasting against ``shape``) at the points of ``mask``, 1-D or size 1."""
    if value is None:
        return None
    if math.prod(value.shape) == 1:
        return xp.reshape(value, (1,))
    return xp.broadcast_to(value, shape)[mask]


# The lens map on the normalized plane (before the tilt) ---------------------------


def _radial_factor(t: _Terms, s, derivative: bool):
    """``f(s)``, its derivative ``df/ds`` (or None) and ``1 / D`` (None without a denominator)."""
    if t.k3 is None:
        numerator = 1 + s * (t.k1 + s * t.k2)
        d_numerator = (t.k1 + 2 * t.k2 * s) if derivative else None
    else:
        numerator = 1 + s * (t.k1 + s * (t.k2 + s * t.k3))
        d_numerator = (t.k1 + s * (2 * t.k2 + 3 * t.k3 * s)) if derivative else None
    if t.k4 is None:
        return numerator, d_numerator, None
    inv_d = 1 / (1 + s * (t.k4 + s * (t.k5 + s * t.k6)))
    f = numerator * inv_d
    if not derivative:
        return f, None, inv_d
    d_denominator = t.k4 + s * (2 * t.k5 + 3 * t.k6 * s)
    return f, (d_numerator - f * d_denominator) * inv_d, inv_d


def _plane(t: _Terms, x, y, s, *, jacobian: bool = False):
    """``(x", y")`` and, with ``jacobian``, ``(J11, J12, J21, J22)`` and ``(f, df/ds, 1/D)``."""
    f, fp, inv_d = _radial_factor(t, s, jacobian)
    xy2 = 2 * x * y
    xpp = x * f + t.p1 * xy2 + t.p2 * (s + 2 * x * x)
    ypp = y * f + t.p1 * (s + 2 * y * y) + t.p2 * xy2
    if t.s1 is not None:
        xpp = xpp + s * (t.s1 + t.s2 * s)
        ypp = ypp + s * (t.s3 + t.s4 * s)
    if not jacobian:
        return xpp, ypp, None, None
    two_fp = 2 * fp
    cross = fp * xy2 + 2 * (t.p1 * x + t.p2 * y)
    j11 = f + two_fp * x * x + 2 * t.p1 * y + 6 * t.p2 * x
    j22 = f + two_fp * y * y + 6 * t.p1 * y + 2 * t.p2 * x
    j12 = cross
    j21 = cross
    if t.s1 is not None:
        q1 = 2 * t.s1 + 4 * t.s2 * s
        q3 = 2 * t.s3 + 4 * t.s4 * s
        j11 = j11 + q1 * x
        j12 = j12 + q1 * y
        j21 = j21 + q3 * x
        j22 = j22 + q3 * y
    return xpp, ypp, (j11, j12, j21, j22), (f, fp, inv_d)


def _plane_param_jacobian(t: _Terms, x, y, s, f, inv_d):
    """d(x", y") / d(k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4), pairs with None for 0."""
    xs = x * s if inv_d is None else x * s * inv_d
    ys = y * s if inv_d is None else y * s * inv_d
    xy2 = 2 * x * y
    pairs = [(xs, ys), (xs * s, ys * s), (xy2, s + 2 * y * y), (s + 2 * x * x, xy2)]
    if t.k3 is not None:
        pairs.append((xs * s * s, ys * s * s))
    if t.k4 is not None:
        xf, yf = -f * xs, -f * ys
        pairs += [(xf, yf), (xf * s, yf * s), (xf * s * s, yf * s * s)]
    if t.s1 is not None:
        s2 = s * s
        pairs += [(s, None), (s2, None), (None, s), (None, s2)]
    return pairs


# The tilted sensor ------------------------------------------------------------------


def _tilt(xp, t: _Terms, xpp, ypp):
    """``(xd, yd, 1 / W)``, ``1 / W`` set to 0 where ``W <= 0`` (xd = yd = 0 there)."""
    a, b, c, d, e, g = t.tilt[:6]
    w = d * xpp + e * ypp + g
    front = w > 0
    inv_w = xp.where(front, 1 / xp.where(front, w, 1.0), 0.0)
    return a * xpp * inv_w, (b * xpp + c * ypp) * inv_w, inv_w, front


def _untilt(xp, t: _Terms, xd, yd):
    """``(x", y")`` with ``T [x", y", 1] ~ [xd, yd, 1]`` and the mask ``W > 0``."""
    a, b, c, d, e, g = t.tilt[:6]
    m = xd / a
    n = (yd - b * m) / c
    denominator = 1 - d * m - e * n
    front = denominator > 0
    w = g / xp.where(front, denominator, 1.0)
    return w * m, w * n, front


def _tilt_jacobians(t: _Terms, xpp, ypp, xd, yd, inv_w):
    """d(xd, yd)/d(x", y") as (T11, T12, T21, T22) and d(xd, yd)/d(tau_x), d(tau_y)."""
    a, b, c, d, e, _, cos_x, sin_x, cos_y, sin_y = t.tilt
    tj = ((a - xd * d) * inv_w, -xd * e * inv_w, (b - yd * d) * inv_w, (c - yd * e) * inv_w)
    # d/d tau_x: da = -sin_x, db = -cos_x sin_y, dc = dd = 0, de = -cos_x cos_y, dg = -sin_x cos_y
    dw = -cos_x * cos_y * ypp - sin_x * cos_y
    d_tau_x = ((-sin_x * xpp - xd * dw) * inv_w, (-cos_x * sin_y * xpp - yd * dw) * inv_w)
    # d/d tau_y: da = 0, db = -sin_x cos_y, dc = -sin_y, dd = cos_y, de = sin_x sin_y,
    # dg = -cos_x sin_y
    dw = cos_y * xpp + sin_x * sin_y * ypp - cos_x * sin_y
    d_tau_y = (-xd * dw * inv_w, (-sin_x * cos_y * xpp - sin_y * ypp - yd * dw) * inv_w)
    return tj, d_tau_x, d_tau_y


# Once per model: the valid disc and the initial-guess table (NumPy, float64) -------------


def _first_positive_root(coefficients) -> float:
    """The smallest positive real root of a polynomial (ascending coefficients), or inf."""
    coefficients = np.asarray(coefficients, dtype=np.float64)
    nonzero = np.flatnonzero(coefficients)
    if nonzero.size == 0 or nonzero[-1] == 0:
        return math.inf
    coefficients = coefficients[: nonzero[-1] + 1]
    roots = np.roots(coefficients[::-1])
    real = roots[np.abs(roots.imag) <= _REAL_ROOT_TOL * np.maximum(1.0, np.abs(roots))].real
    real = real[real > 0]
    if real.size == 0:
        return math.inf
    root = float(real.min())
    # Polish on the polynomial itself (the eigenvalues are good to ~1e-15 relative for
    # a simple root; a double root only gets closer to where the curve touches zero).
    descending = coefficients[::-1]
    slope_coefficients = (coefficients[1:] * np.arange(1, coefficients.size))[::-1]
    for _ in range(3):
        slope = float(np.polyval(slope_coefficients, root))
        if slope == 0:
            break
        step = float(np.polyval(descending, root)) / slope
        if not abs(step) < 1e-6 * root:
            break
        root -= step
    return root


def _padded(coefficients, size):
    return np.concatenate([coefficients, np.zeros(max(0, size - coefficients.size))])


def _radial_curve(numerator, denominator, r):
    """g(r) = r N(r^2) / D(r^2) (NumPy, ascending coefficients)."""
    s = r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        return r * np.polyval(numerator[::-1], s) / np.polyval(denominator[::-1], s)


def _fold_radius(numerator, denominator, s_radial) -> float:
    """The distorted radius g(r_max) of the fold; inf without one or at a pole."""
    if not math.isfinite(s_radial):
        return math.inf
    rho = float(_radial_curve(numerator, denominator, math.sqrt(s_radial)))
    # at the denominator's pole the curve grows without bound
    return rho if math.isfinite(rho) and rho > 0 else math.inf


class _Limits:
    """Per batch element (flattened): the valid disc and the inverse-radial table.

    The disc (``s_max``, ``q_max``) costs a few polynomial roots per batch element
    and is computed at once; the table (``table``, ``slope``, ``q_scale``, about
    2 ms per element) only when an inversion first asks for it (:meth:`tables`).
    """

    __slots__ = (
        "s_max",
        "radius_max",
        "q_max",
        "radial_only",
        "table",
        "slope",
        "q_scale",
        "_curves",
    )

    def __init__(self, params: np.ndarray, nd: int, has_skew: bool):
        flat = params.reshape(-1, params.shape[-1])
        offset = 5 if has_skew else 4
        count = flat.shape[0]
        self.s_max = np.full(count, np.inf)
        self.q_max = np.full(count, np.inf)
        self.table = None
        self.slope = None
        self.q_scale = None
        self.radial_only = True
        self._curves = []
        if nd > 0:
            for i, row in enumerate(flat):
                coefficients = np.zeros(14)
                coefficients[:nd] = row[offset : offset + nd]
                self._fill(i, coefficients)
        self.radius_max = np.sqrt(self.s_max)

    def tables(self) -> _Limits:
        """Build the inverse-radial tables (once); return self."""
        if self.table is None:
            count = self.s_max.shape[0]
            self.table = np.ones((count, _TABLE_SIZE))
            self.slope = np.zeros((count, _TABLE_SIZE))
            self.q_scale = np.zeros(count)
            for i, curve in enumerate(self._curves):
                self._fill_table(i, *curve)
        return self

    def _fill(self, i: int, k: np.ndarray) -> None:
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = k[:12]
        numerator = np.array([1.0, k1, k2, k3])
        denominator = np.array([1.0, k4, k5, k6])
        # g'(r) = Q(s) / D(s)^2 with Q = N D + 2 s (N' D - N D'), s = r^2 (ascending
        # coefficients; np.convolve multiplies polynomials).
        d_numerator = np.array([k1, 2 * k2, 3 * k3])
        d_denominator = np.array([k4, 2 * k5, 3 * k6])
        q_poly = np.convolve(numerator, denominator)
        q_poly[1:] += 2 * (
            np.convolve(d_numerator, denominator) - np.convolve(numerator, d_denominator)
        )
        s_radial = min(_first_positive_root(q_poly), _first_positive_root(denominator))
        # The bound b(r) = c1 r + c3 r^3 on the norm of the tangential/prism Jacobian.
        a_lin = np.array([[6 * p2 + 2 * s1, 2 * p1], [2 * p1 + 2 * s3, 2 * p2]])
        b_lin = np.array([[2 * p1, 2 * p2 + 2 * s1], [2 * p2, 6 * p1 + 2 * s3]])
        gram = np.array(
            [
                [np.sum(a_lin * a_lin), np.sum(a_lin * b_lin)],
                [np.sum(a_lin * b_lin), np.sum(b_lin * b_lin)],
            ]
        )
        c1 = math.sqrt(max(np.linalg.eigvalsh(gram).max(), 0.0))
        c3 = 4 * math.hypot(s2, s4)
        if c1 == 0 and c3 == 0:
            s_safe = s_radial
        else:
            self.radial_only = False
            bound = np.array([0.0, c1, 0.0, c3])
            n_r = np.zeros(7)
            n_r[::2] = numerator
            d_r = np.zeros(7)
            d_r[::2] = denominator
            q_r = np.zeros(2 * len(q_poly) - 1)
            q_r[::2] = q_poly
            b_d = np.convolve(bound, d_r)
            b_dd = np.convolve(b_d, d_r)
            radius = min(
                _first_positive_root(d_r),
                _first_positive_root(_padded(n_r, b_d.size) - b_d),
                _first_positive_root(_padded(q_r, b_dd.size) - b_dd),
            )
            s_safe = min(radius * radius, s_radial)
        self.s_max[i] = s_safe
        rho_fold = _fold_radius(numerator, denominator, s_radial)
        if c1 == 0 and c3 == 0:
            self.q_max[i] = rho_fold * rho_fold
        self._curves.append((numerator, denominator, s_radial, rho_fold))

    def _fill_table(self, i, numerator, denominator, s_radial, rho_fold) -> None:
        def curve(r):
            return _radial_curve(numerator, denominator, r)

        r_fold = math.sqrt(s_radial)
        q_top = min(rho_fold * rho_fold, _TABLE_MAX_Q)
        rho_top = math.sqrt(q_top)
        if rho_fold * rho_fold <= _TABLE_MAX_Q:
            r_top = r_fold
        else:
            # The radius whose distorted radius is rho_top, by bisection on the monotone curve.
            high = 1.0
            while curve(high) < rho_top and high < r_fold and high < 1e12:
                high *= 2
            high = min(high, r_fold)
            low = 0.0
            for _ in range(200):
                middle = 0.5 * (low + high)
                if middle in (low, high):
                    break
                if curve(middle) < rho_top:
                    low = middle
                else:
                    high = middle
            r_top = low
            q_top = curve(r_top) ** 2
        radii = np.linspace(0.0, r_top, _TABLE_SAMPLES)
        rho = curve(radii)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(radii > 0, radii / np.where(rho > 0, rho, 1.0), 1.0)
        q_nodes = np.linspace(0.0, q_top, _TABLE_SIZE)
        values = np.interp(q_nodes, rho * rho, scale)
        self.table[i] = values
        self.slope[i, :-1] = np.diff(values)
        self.q_scale[i] = (_TABLE_SIZE - 1) / q_top if q_top > 0 else 0.0


# The model ----------------------------------------------------------------------------


@register_model
class PinholeModel(CameraModel):
    """Pinhole camera with OpenCV's distortion: 0, 4, 5, 8, 12 or 14 coefficients, optional skew.

    Parameters (``param_names``), in pixels for the first four:
    ``fx, fy, cx, cy``, then ``skew`` (``K[0, 1]``) when the model has it, then
    the distortion coefficients in OpenCV's order
    ``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]]`` (tilt angles in
    radians). The equations, the valid region and the undistortion are in the
    docs/cameras.md, "The pinhole model and OpenCV's distortion".

    Parameters
    ----------
    params : array_like, shape (..., P)
        The flat parameter vector (what optimizers work on); leading batch axes
        are batches of intrinsics that broadcast with the points' batch axes.
    num_distortion : int, optional
        The number of distortion coefficients, one of 0, 4, 5, 8, 12, 14;
        inferred from ``P`` when not given.
    skew : bool
        Whether ``params`` holds ``skew`` after ``cy``.

    Direct construction checks shapes, the coefficient count and finiteness
    only; :meth:`validate` also refuses non-positive focal lengths.

    Examples
    --------
    >>> import numpy as np
    >>> model = PinholeModel.from_intrinsics(800.0, 800.0, 319.5, 239.5, (-0.2, 0.05, 0, 0))
    >>> model.param_names
    ('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2')
    >>> pixels, valid = model.project(np.array([[0.1, -0.05, 1.0], [0.0, 0.0, -1.0]]))
    >>> np.round(pixels, 3)  # the point behind the camera: a placeholder, masked
    array([[399.301, 199.6  ],
           [319.5  , 239.5  ]])
    >>> valid
    array([ True, False])
    >>> rays, ok = model.unproject(pixels[:1])
    >>> np.round(rays / rays[..., 2:], 12), ok
    (array([[ 0.1 , -0.05,  1.  ]]), array([ True]))
    """

    name = "pinhole"

    __slots__ = (
        "_num_distortion",
        "_has_skew",
        "_limits",
        "_kernel_arguments",
        "_single",
        "_inverse",
        "_lens_spec",
    )

    def __init__(self, params: Any, *, num_distortion: int | None = None, skew: bool = False):
        if not isinstance(skew, bool):
            raise TypeError(f"skew must be a bool; got {type(skew).__name__}")
        # Finiteness is checked by CameraModel, which names the parameter.
        xp, (params,), _ = as_float_arrays({"params": (params, "(..., P)")}, check_finite=False)
        size = params.shape[-1]
        base = 5 if skew else 4
        if num_distortion is None:
            num_distortion = size - base
            if num_distortion not in DISTORTION_COUNTS:
                raise ValueError(
                    f"params must have {base} + 0, 4, 5, 8, 12 or 14 distortion coefficients "
                    f"({'fx, fy, cx, cy, skew' if skew else 'fx, fy, cx, cy'}, then "
                    f"k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]]); got {size} values"
                )
        elif (
            isinstance(num_distortion, bool)
            or not isinstance(num_distortion, int | np.integer)
            or int(num_distortion) not in DISTORTION_COUNTS
        ):
            raise ValueError(
                f"num_distortion must be one of 0, 4, 5, 8, 12, 14; got {num_distortion!r}"
            )
        num_distortion = int(num_distortion)
        super().__init__(params, self.param_names_for(num_distortion, skew=skew))
        self._num_distortion = num_distortion
        self._has_skew = skew
        self._limits = None
        self._kernel_arguments = None
        self._single = None
        self._inverse = None
        self._lens_spec = None  # camera/_lens.py's cache

    # Constructors --------------------------------------------------------------------

    @classmethod
    def param_names_for(cls, num_distortion: int = 0, *, skew: bool = False) -> tuple[str, ...]:
        """The parameter names of a model with ``num_distortion`` coefficients (and skew)."""
        if num_distortion not in DISTORTION_COUNTS:
            raise ValueError(
                f"num_distortion must be one of 0, 4, 5, 8, 12, 14; got {num_distortion!r}"
            )
        head = ("fx", "fy", "cx", "cy", "skew") if skew else ("fx", "fy", "cx", "cy")
        return head + DISTORTION_NAMES[:num_distortion]

    @classmethod
    def from_intrinsics(cls, fx, fy, cx, cy, distortion=(), skew: Any = None) -> PinholeModel:
        """A model from focal lengths, principal point (pixels) and OpenCV's coefficients.

        Parameters
        ----------
        fx, fy, cx, cy : float or array_like, shape (...)
            Focal lengths and principal point in pixels (batches broadcast).
        distortion : array_like, shape (..., D)
            OpenCV's coefficients, D one of 0, 4, 5, 8, 12, 14.
        skew : float or array_like, optional
            ``K[0, 1]`` in pixels; None (the default) makes a model without
            a skew parameter, any number (0 included) one with it.
        """
        xp, arrays, _ = as_float_arrays(
            {
                "fx": (fx, None),
                "fy": (fy, None),
                "cx": (cx, None),
                "cy": (cy, None),
                "distortion": (distortion, "(..., D)" if _has_size(distortion) else None),
                **({} if skew is None else {"skew": (skew, None)}),
            }
        )
        fx, fy, cx, cy, distortion = arrays[:5]
        if distortion.ndim == 0 or distortion.shape[-1] == 0:
            distortion = xp.reshape(distortion, (-1,))[:0]
        columns = [fx, fy, cx, cy] + ([arrays[5]] if skew is not None else [])
        batch = np.broadcast_shapes(*(tuple(c.shape) for c in columns), distortion.shape[:-1])
        pieces = [xp.broadcast_to(c, batch)[..., None] for c in columns]
        pieces.append(xp.broadcast_to(distortion, batch + (distortion.shape[-1],)))
        return cls(
            xp.concat(pieces, axis=-1),
            num_distortion=_distortion_count("distortion", distortion.shape[-1]),
            skew=skew is not None,
        )

    @classmethod
    def from_K(cls, K, distortion=(), *, skew: bool | None = None) -> PinholeModel:
        """A model from an intrinsic matrix ``K`` (..., 3, 3) and OpenCV's coefficients.

        ``K`` must be ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``. ``skew``:
        None (default) gives the model a skew parameter only when ``K[0, 1]``
        is not zero somewhere; True or False decide (False refuses a non-zero
        ``K[0, 1]``).
        """
        fx, fy, cx, cy, skew_value = intrinsics_from_K(K, skew)
        return cls.from_intrinsics(fx, fy, cx, cy, distortion, skew=skew_value)

    def with_params(self, params: Any) -> PinholeModel:
        """The same structure (coefficient count, skew) with other parameter values."""
        return PinholeModel(params, num_distortion=self._num_distortion, skew=self._has_skew)

    def validate(self) -> PinholeModel:
        """Refuse non-positive focal lengths (``ValueError`` naming ``fx`` or ``fy``); return self.

        Direct construction skips this check (the fast path); ``create_camera``
        calls it.
        """
        for name, index in (("fx", 0), ("fy", 1)):
            values = np.asarray(_backend.to_numpy(self._params[..., index]))
            bad = np.flatnonzero(~(values.reshape(-1) > 0))
            if bad.size:
                where = tuple(int(i) for i in np.unravel_index(bad[0], values.shape))
                at = f" at index {where}" if where else ""
                raise ValueError(f"{name} must be > 0; got {values.reshape(-1)[bad[0]]:g}{at}")
        return self

    # Properties ----------------------------------------------------------------------

    @property
    def num_distortion(self) -> int:
        """How many of OpenCV's coefficients the model has (0, 4, 5, 8, 12 or 14)."""
        return self._num_distortion

    @property
    def has_skew(self) -> bool:
        """Whether ``skew`` (``K[0, 1]``) is one of the parameters."""
        return self._has_skew

    @property
    def distortion(self):
        """OpenCV's distortion coefficients, shape (..., num_distortion), in OpenCV's order."""
        return self._params[..., (5 if self._has_skew else 4) :]

    @property
    def skew(self):
        """``K[0, 1]`` in pixels, shape (...); zeros when the model has no skew."""
        return self._skew()

    def _skew(self):
        if self._has_skew:
            return self._params[..., 4]
        return super()._skew()

    @property
    def max_normalized_radius(self) -> np.ndarray:
        """Radius on the normalized plane (..., NumPy) inside which the lens map is inverted.

        ``inf`` where the map is invertible everywhere; see docs/cameras.md,
        "The pinhole model and OpenCV's distortion".
        """
        return self._get_limits().radius_max.reshape(self.shape)

    @property
    def max_distorted_radius(self) -> np.ndarray:
        """For a radial lens: distorted normalized radius (..., NumPy) of the fold.

        Pixels at or beyond it (``|K^-1 px|`` before the tilt) cannot be
        unprojected; ``inf`` where there is no fold or where the lens has
        tangential or prism terms (whose fold is not a circle).
        """
        return np.sqrt(self._get_limits().q_max).reshape(self.shape)

    def _get_limits(self) -> _Limits:
        # The limits are functions of the parameters only, computed once per
        # model from ``self.params`` (the hooks are always called with those).
        if self._limits is None:
            self._limits = _Limits(
                np.asarray(_backend.to_numpy(self._params), dtype=np.float64),
                self._num_distortion,
                self._has_skew,
            )
        return self._limits

    def _limit(self, xp, name: str, like):
        """A per-batch-element limit as an array shaped (..., 1) in the call's namespace."""
        values = getattr(self._get_limits(), name).reshape(self.shape + (1,))
        return _backend.convert(values, xp, like.dtype, getattr(like, "device", None))

    def _single_lens(self):
        """``(num_distortion, has_skew, s_max)`` of one float64 NumPy model, else None.

        The arguments of the compiled single-camera projection (``Camera.project``);
        computed once, as the limits are.
        """
        if self._single is None:
            params = self._params
            if type(params) is not np.ndarray or params.dtype != np.float64 or params.ndim != 1:
                return None
            s_max = float(self._get_limits().s_max[0]) if self._num_distortion else math.inf
            self._single = (self._num_distortion, self._has_skew, s_max)
        return self._single

    def _single_inverse(self):
        """The compiled inversion of up to 16 pixels by one finite float64 model, else None.

        A ``camgeo._core.camera.PinholeInverseFew`` holding the kernel's lens arguments
        (``Camera.backproject``, ``unproject``); built once, as the limits are.
        """
        camera = _compiled.fast.camera
        if camera is None:
            return None
        if self._inverse is None:
            params = self._params
            if (
                type(params) is not np.ndarray
                or params.dtype != np.float64
                or params.ndim != 1
                or not np.isfinite(params).all()
            ):
                return None
            head = 5 if self._has_skew else 4
            intrinsics = np.zeros(5)
            intrinsics[:head] = params[:head]
            lens = self._lens_arguments()[1:] if self._num_distortion else None
            self._inverse = camera.PinholeInverseFew(intrinsics, self._has_skew, lens)
        return self._inverse

    def unproject(self, pixels: Any, *, check_finite: bool = True):
        inverse = self._single_inverse()
        if inverse is not None:
            result = inverse.unproject(pixels, check_finite)
            if result is not None:
                return result
        return super().unproject(pixels, check_finite=check_finite)

    def _terms(self, xp, params) -> _Terms:
        return _Terms(xp, params, self._num_distortion, self._has_skew)

    # Projection ----------------------------------------------------------------------
    #
    # NumPy evaluates more than _BLOCK points in blocks of _BLOCK along the N axis
    # (``_blocked``): the temporaries of a block stay in the cache and below the size
    # at which every new array costs page faults, which makes the formula 2-5 times
    # faster than on whole arrays. The maths is the same for every backend.

    def _masked_normalized(self, xp, points, s_max):
        """(x, y, s, valid): points outside the valid set moved to the principal point."""
        z = points[..., 2]
        valid = z > 0
        inv_z = 1 / xp.where(valid, z, 1.0)
        x = points[..., 0] * inv_z
        y = points[..., 1] * inv_z
        s = x * x + y * y
        if s_max is not None:
            valid = valid & (s < s_max)
        return (
            xp.where(valid, x, 0.0),
            xp.where(valid, y, 0.0),
            xp.where(valid, s, 0.0),
            valid,
            inv_z,
        )

    def _lens(self, xp, t, x, y, s, valid):
        """(xd, yd, valid) of masked normalized points."""
        if self._num_distortion == 0:
            return x, y, valid
        xpp, ypp, _, _ = _plane(t, x, y, s)
        if t.tilt is None:
            return xpp, ypp, valid
        xd, yd, _, front = _tilt(xp, t, xpp, ypp)
        return xd, yd, valid & front

    @staticmethod
    def _pixel_coordinates(t, xd, yd):
        u = t.fx * xd + t.cx if t.skew is None else t.fx * xd + t.skew * yd + t.cx
        return u, t.fy * yd + t.cy

    def _s_max(self, xp, params):
        return self._limit(xp, "s_max", params) if self._num_distortion else None

    def _project(self, xp, points, params):
        t = self._terms(xp, params)
        s_max = self._s_max(xp, params)

        def block(points, out):
            x, y, s, valid, _ = self._masked_normalized(xp, points, s_max)
            xd, yd, valid = self._lens(xp, t, x, y, s, valid)
            u, v = self._pixel_coordinates(t, xd, yd)
            if out is None:
                pixels = xp.stack(xp.broadcast_arrays(u, v), axis=-1)
                return pixels, xp.broadcast_to(valid, pixels.shape[:-1])
            out[0][..., 0] = u
            out[0][..., 1] = v
            out[1][...] = valid

        return _blocked(xp, block, points, params, ((2,), ()), (points.dtype, bool))

    def _distort(self, xp, normalized, params):
        t = self._terms(xp, params)
        x, y = normalized[..., 0], normalized[..., 1]
        shape = np.broadcast_shapes(tuple(x.shape), tuple(t.fx.shape))
        if self._num_distortion == 0:
            return xp.broadcast_to(normalized, shape + (2,)) + 0.0, xp.ones(shape, dtype=xp.bool)
        s = x * x + y * y
        valid = s < self._limit(xp, "s_max", params)
        x = xp.where(valid, x, 0.0)
        y = xp.where(valid, y, 0.0)
        xd, yd, valid = self._lens(xp, t, x, y, xp.where(valid, s, 0.0), valid)
        distorted = xp.stack(xp.broadcast_arrays(xd, yd), axis=-1)
        return distorted, xp.broadcast_to(valid, shape)

    def _project_jacobians(self, xp, points, params):
        t = self._terms(xp, params)
        s_max = self._s_max(xp, params)
        tails = ((2,), (), (2, 3), (2, self.num_params))
        dtypes = (points.dtype, bool, points.dtype, points.dtype)

        def block(points, out):
            return self._project_jacobians_block(xp, t, s_max, points, out)

        return _blocked(xp, block, points, params, tails, dtypes)

    def _project_jacobians_block(self, xp, t, s_max, points, out):
        nd = self._num_distortion
        x, y, s, valid, inv_z = self._masked_normalized(xp, points, s_max)
        shape = np.broadcast_shapes(tuple(x.shape), tuple(t.fx.shape))
        if nd == 0:
            xd, yd = x, y
            m11, m12, m21, m22 = 1.0, None, None, 1.0
            coefficient_pairs = []
        else:
            xpp, ypp, (j11, j12, j21, j22), (f, _, inv_d) = _plane(t, x, y, s, jacobian=True)
            coefficient_pairs = _plane_param_jacobian(t, x, y, s, f, inv_d)
            if t.tilt is None:
                xd, yd = xpp, ypp
                m11, m12, m21, m22 = j11, j12, j21, j22
            else:
                xd, yd, inv_w, w_front = _tilt(xp, t, xpp, ypp)
                valid = valid & w_front
                (t11, t12, t21, t22), d_tau_x, d_tau_y = _tilt_jacobians(t, xpp, ypp, xd, yd, inv_w)
                m11 = t11 * j11 + t12 * j21
                m12 = t11 * j12 + t12 * j22
                m21 = t21 * j11 + t22 * j21
                m22 = t21 * j12 + t22 * j22
                coefficient_pairs = [
                    _apply_2x2(t11, t12, t21, t22, dx, dy) for dx, dy in coefficient_pairs
                ]
                coefficient_pairs += [d_tau_x, d_tau_y]
        valid = xp.broadcast_to(valid, shape)
        mask = xp.astype(valid, x.dtype)
        # Masked points sit at the principal point (and, past a tilt's horizon, have
        # 1 / W = 0), where every distortion derivative is zero; the derivatives with
        # respect to the point and to (cx, cy) are zeroed through the mask.
        inv_z = inv_z * mask
        u, v = self._pixel_coordinates(t, xd, yd)

        # d pixels / d (x, y): A = [[fx, skew], [0, fy]] M, then through x = X / Z, y = Y / Z.
        a11 = _mul(t.fx, m11)
        a12 = _mul(t.fx, m12)
        a21 = _mul(t.fy, m21)
        a22 = _mul(t.fy, m22)
        if t.skew is not None:
            a11 = _add(a11, _mul(t.skew, m21))
            a12 = _add(a12, _mul(t.skew, m22))
        point_entries = []
        for b1, b2 in ((a11, a12), (a21, a22)):
            dx = _mul(b1, inv_z)
            dy = _mul(b2, inv_z)
            dz = _neg(_add(_mul(dx, x), _mul(dy, y)))
            point_entries += [dx, dy, dz]

        # d pixels / d params.
        row_u = [xd, None, mask, None]
        row_v = [None, yd, None, mask]
        if t.skew is not None:
            row_u.append(yd)
            row_v.append(None)
        for dxd, dyd in coefficient_pairs:
            du = _mul(t.fx, dxd)
            if t.skew is not None:
                du = _add(du, _mul(t.skew, dyd))
            row_u.append(du)
            row_v.append(_mul(t.fy, dyd))
        if out is None:
            pixels = xp.stack(xp.broadcast_arrays(u, v), axis=-1)
            d_points = _stack_entries(xp, point_entries, shape, x.dtype, (2, 3))
            d_params = _stack_entries(xp, row_u + row_v, shape, x.dtype, (2, self.num_params))
            return pixels, valid, d_points, d_params
        out[0][..., 0] = u
        out[0][..., 1] = v
        out[1][...] = valid
        _write_entries(out[2], point_entries, 3)
        _write_entries(out[3], row_u + row_v, self.num_params)

    # Unprojection --------------------------------------------------------------------

    def _unproject(self, xp, pixels, params):
        if self._kernel_serves(xp, params):
            return self._invert_compiled(pixels, rays=True)
        t = self._terms(xp, params)
        context = self._solver_context(xp, params)

        def block(pixels, out):
            yd = (pixels[..., 1] - t.cy) / t.fy
            if t.skew is None:
                xd = (pixels[..., 0] - t.cx) / t.fx
            else:
                xd = (pixels[..., 0] - t.cx - t.skew * yd) / t.fx
            x, y, valid = self._invert_lens(xp, t, xd, yd, params, context)
            inv_norm = 1 / xp.sqrt(x * x + y * y + 1)
            if out is None:
                return xp.stack([x * inv_norm, y * inv_norm, inv_norm], axis=-1), valid
            out[0][..., 0] = x * inv_norm
            out[0][..., 1] = y * inv_norm
            out[0][..., 2] = inv_norm
            out[1][...] = valid

        return _blocked(xp, block, pixels, params, ((3,), ()), (pixels.dtype, bool))

    def _undistort(self, xp, distorted, params):
        if self._kernel_serves(xp, params):
            return self._invert_compiled(distorted, rays=False)
        t = self._terms(xp, params)
        context = self._solver_context(xp, params)

        def block(distorted, out):
            x, y, valid = self._invert_lens(
                xp, t, distorted[..., 0], distorted[..., 1], params, context
            )
            if out is None:
                return xp.stack([x, y], axis=-1), valid
            out[0][..., 0] = x
            out[0][..., 1] = y
            out[1][...] = valid

        return _blocked(xp, block, distorted, params, ((2,), ()), (distorted.dtype, bool))

    def _kernel_serves(self, xp, params) -> bool:
        """Whether the compiled kernel serves this call: NumPy, float64, one set of intrinsics."""
        return (
            xp is _backend.numpy_xp
            and self._num_distortion > 0
            and params.dtype == np.float64
            and not self.shape
            and _compiled.fast_path("camera") is not None
        )

    def _invert_compiled(self, values, *, rays: bool):
        kernels = _compiled.core("camera")
        arguments = self._lens_arguments()
        flat = np.ascontiguousarray(values.reshape(-1, 2))
        valid = np.empty(flat.shape[0], dtype=bool)
        if rays:
            out = np.empty((flat.shape[0], 3))
            kernels.pinhole_unproject(flat, *arguments, out, valid)
        else:
            out = np.empty((flat.shape[0], 2))
            kernels.pinhole_undistort(flat, *arguments[1:], out, valid)
        return out.reshape(values.shape[:-1] + out.shape[-1:]), valid.reshape(values.shape[:-1])

    def _lens_arguments(self):
        """The compiled kernels' lens arguments of this unbatched model, built once."""
        if self._kernel_arguments is None:
            self._kernel_arguments = _lens_arguments(
                np.asarray(self._params, dtype=np.float64),
                self._num_distortion,
                self._has_skew,
                self._get_limits().tables(),
                _TOL_EPS * np.finfo(np.float64).eps,
                (_BRACKET_STEPS, _DAMPED_STEPS, _BACKTRACKS),
            )
        return self._kernel_arguments

    def _solver_context(self, xp, params):
        """What the solver needs besides the terms: detached terms, limits, the table."""
        if self._num_distortion == 0:
            return None
        limits = self._get_limits().tables()
        return (
            self._terms(xp, _stop_gradient(params)),
            limits,
            {name: self._limit(xp, name, params) for name in ("s_max", "q_max", "q_scale")},
            self._table(xp, params),
        )

    def _invert_lens(self, xp, t, xd, yd, params, context):
        """Points (x, y) on the normalized plane whose lens image is (xd, yd), and the mask."""
        shape = np.broadcast_shapes(tuple(xd.shape), tuple(t.fx.shape))
        xd = xp.broadcast_to(xd, shape)
        yd = xp.broadcast_to(yd, shape)
        if self._num_distortion == 0:
            return xd, yd, xp.ones(shape, dtype=xp.bool)
        if t.tilt is None:
            xpp, ypp, front = xd, yd, None
        else:
            xpp, ypp, front = _untilt(xp, t, xd, yd)
        detached, limits, lim, tables = context
        x, y, valid = _solve(
            xp, detached, limits, _stop_gradient(xpp), _stop_gradient(ypp), lim, tables
        )
        if front is not None:
            valid = valid & front
        x = xp.where(valid, x, 0.0)
        y = xp.where(valid, y, 0.0)
        if _needs_grad(params, xpp, ypp):
            # One Newton step with gradients: the implicit-function derivatives.
            s = x * x + y * y
            fx_, fy_, (j11, j12, j21, j22), _ = _plane(t, x, y, s, jacobian=True)
            rx = xp.where(valid, fx_ - xpp, 0.0)
            ry = xp.where(valid, fy_ - ypp, 0.0)
            inv_det = 1 / (j11 * j22 - j12 * j21)
            x = x - (j22 * rx - j12 * ry) * inv_det
            y = y - (j11 * ry - j21 * rx) * inv_det
        return x, y, valid

    def _table(self, xp, like):
        limits = self._get_limits().tables()
        device = getattr(like, "device", None)
        return (
            _backend.convert(limits.table.reshape(-1), xp, like.dtype, device),
            _backend.convert(limits.slope.reshape(-1), xp, like.dtype, device),
        )


# The compiled fast path (camgeo._core.camera, cpp/camera/pinhole_inverse.cpp) -------------


def _lens_arguments(model_params: np.ndarray, nd: int, has_skew: bool, limits, tol, fallback):
    """The kernels' parameter arrays for one unbatched model (float64).

    ``(intrinsics, k, tilt, flags, limits, table, slope, fallback)``: intrinsics (5,) =
    (fx, fy, cx, cy, skew); k (14,) the coefficients, absent ones zero (which leaves every
    formula exact: ``+ 0``, ``* 1``); tilt (6,) the entries (a, b, c, d, e, g) of the tilt
    matrix; flags (2,) bool = (has_tilt, radial_only); limits (4,) = (s_max, q_max,
    q_scale, tol); the inverse-radial table and its slopes; the fallbacks' step counts.
    """
    offset = 5 if has_skew else 4
    intrinsics = np.zeros(5)
    intrinsics[:4] = model_params[:4]
    if has_skew:
        intrinsics[4] = model_params[4]
    k = np.zeros(14)
    k[:nd] = model_params[offset : offset + nd]
    tilt = np.zeros(6)
    if nd == 14:
        cos_x, sin_x = math.cos(k[12]), math.sin(k[12])
        cos_y, sin_y = math.cos(k[13]), math.sin(k[13])
        tilt[:] = (cos_x, -sin_x * sin_y, cos_y, sin_y, -sin_x * cos_y, cos_x * cos_y)
    flags = np.array([nd == 14, limits.radial_only], dtype=bool)
    bounds = np.array([limits.s_max[0], limits.q_max[0], limits.q_scale[0], tol])
    return (
        intrinsics,
        k,
        tilt,
        flags,
        bounds,
        np.ascontiguousarray(limits.table[0]),
        np.ascontiguousarray(limits.slope[0]),
        np.asarray(fallback, dtype=np.int64),
    )


# The solver (no gradients) ---------------------------------------------------------------


def _solve(xp, t: _Terms, limits: _Limits, tx, ty, lim: dict, tables):
    """Newton on the lens map (before the tilt): points p with plane(p) = (tx, ty).

    ``t`` and the targets carry no gradients. Returns ``(x, y, valid)``.
    """
    shape = tuple(tx.shape)
    tol = _TOL_EPS * xp.finfo(tx.dtype).eps
    q = tx * tx + ty * ty
    c0 = _table_guess(xp, q, lim["q_scale"], tables, shape)
    if limits.radial_only:
        c = c0
        for _ in range(_RADIAL_STEPS):
            c = _radial_newton(t, c, q)
        ok = _radial_converged(t, c, q, tol) & (c * c * q < lim["s_max"])
        retry = ~ok & (q < lim["q_max"])
        if bool(xp.any(retry)):
            sub = t.subset(xp, shape, retry)
            c_sub, ok_sub = _radial_bracketed(
                xp, sub, c0[retry], q[retry], _select(xp, lim["s_max"], shape, retry), tol
            )
            c = xp.asarray(c, copy=True)
            ok = xp.asarray(ok, copy=True)
            c[retry] = c_sub
            ok[retry] = ok_sub
        return c * tx, c * ty, ok
    # Tangential or prism terms: remove them from the target to first order, take the
    # radial table again (the guess is then good to ~1e-5), then Newton on the 2-D map.
    dx, dy = _tangential(t, c0 * tx, c0 * ty)
    ux = tx - dx
    uy = ty - dy
    c = _table_guess(xp, ux * ux + uy * uy, lim["q_scale"], tables, shape)
    x = c * ux
    y = c * uy
    for _ in range(_PLANE_STEPS):
        x, y = _plane_newton(t, x, y, tx, ty)
    ok = _plane_converged(t, x, y, tx, ty, tol) & (x * x + y * y < lim["s_max"])
    retry = ~ok
    if bool(xp.any(retry)):
        sub = t.subset(xp, shape, retry)
        x_sub, y_sub, ok_sub = _plane_damped(
            xp,
            sub,
            (c0 * tx)[retry],
            (c0 * ty)[retry],
            tx[retry],
            ty[retry],
            _select(xp, lim["s_max"], shape, retry),
            tol,
        )
        x = xp.asarray(x, copy=True)
        y = xp.asarray(y, copy=True)
        ok = xp.asarray(ok, copy=True)
        x[retry] = x_sub
        y[retry] = y_sub
        ok[retry] = ok_sub
    return x, y, ok


def _tangential(t, x, y):
    """The tangential and thin-prism part of the lens map at (x, y)."""
    s = x * x + y * y
    xy2 = 2 * x * y
    dx = t.p1 * xy2 + t.p2 * (s + 2 * x * x)
    dy = t.p1 * (s + 2 * y * y) + t.p2 * xy2
    if t.s1 is not None:
        dx = dx + s * (t.s1 + t.s2 * s)
        dy = dy + s * (t.s3 + t.s4 * s)
    return dx, dy


def _table_guess(xp, q, q_scale, tables, shape):
    """The scale c = r / rho of the inverse radial curve at q = rho^2, from the table."""
    table, slope = tables
    position = xp.clip(q * q_scale, 0.0, float(_TABLE_SIZE - 1))
    index = xp.astype(position, xp.int64)
    index = xp.minimum(index, _TABLE_SIZE - 2)
    fraction = position - xp.astype(index, q.dtype)
    count = table.shape[0] // _TABLE_SIZE
    if count > 1:
        offsets = xp.arange(count, dtype=xp.int64) * _TABLE_SIZE
        index = index + xp.reshape(offsets, tuple(q_scale.shape))
    index = xp.reshape(xp.broadcast_to(index, shape), (-1,))
    value = xp.reshape(xp.take(table, index), shape)
    step = xp.reshape(xp.take(slope, index), shape)
    return value + fraction * step


def _radial_polys(t: _Terms, s):
    """N(s), N'(s), D(s), D'(s) (D, D' None without a denominator)."""
    if t.k3 is None:
        n = 1 + s * (t.k1 + s * t.k2)
        n_prime = t.k1 + 2 * t.k2 * s
    else:
        n = 1 + s * (t.k1 + s * (t.k2 + s * t.k3))
        n_prime = t.k1 + s * (2 * t.k2 + 3 * t.k3 * s)
    if t.k4 is None:
        return n, n_prime, None, None
    d = 1 + s * (t.k4 + s * (t.k5 + s * t.k6))
    d_prime = t.k4 + s * (2 * t.k5 + 3 * t.k6 * s)
    return n, n_prime, d, d_prime


def _radial_h(t, c, q):
    """h(c) = c N(c^2 q) - D(c^2 q) and dh/dc; the radial equation is h = 0."""
    s = c * c * q
    n, n_prime, d, d_prime = _radial_polys(t, s)
    if d is None:
        return c * n - 1, n + 2 * s * n_prime
    return c * n - d, n + 2 * s * n_prime - 2 * c * q * d_prime


def _radial_newton(t, c, q):
    h, h_prime = _radial_h(t, c, q)
    return c - h / h_prime


def _radial_converged(t, c, q, tol):
    """|c f(c^2 q) - 1| rho <= tol (1 + rho), in squares, without a square root."""
    s = c * c * q
    if t.k3 is None:
        n = 1 + s * (t.k1 + s * t.k2)
    else:
        n = 1 + s * (t.k1 + s * (t.k2 + s * t.k3))
    if t.k4 is None:
        h = c * n - 1
        return q * h * h <= (tol * tol) * (1 + q)
    d = 1 + s * (t.k4 + s * (t.k5 + s * t.k6))
    h = c * n - d
    return q * h * h <= (tol * tol) * (1 + q) * d * d


def _radial_bracketed(xp, t, c, q, s_max, tol):
    """Newton kept inside the bracket [0, r_max / rho] where h is monotone; bisection elsewhere."""
    rho = xp.sqrt(q)
    safe_rho = xp.where(rho > 0, rho, 1.0)
    # The bracket's top: r_max where the radial curve folds or has its pole, else a
    # radius found by doubling until the curve passes rho.
    radius_top = xp.where(xp.isfinite(s_max), xp.sqrt(xp.where(xp.isfinite(s_max), s_max, 1)), 1.0)
    finite_top = xp.isfinite(s_max)
    for _ in range(64):
        h, _ = _radial_h(t, radius_top / safe_rho, q)
        grow = ~finite_top & ~(h >= 0)
        if not bool(xp.any(grow)):
            break
        radius_top = xp.where(grow, 2 * radius_top, radius_top)
    low = xp.zeros_like(c)
    high = radius_top / safe_rho
    good = xp.isfinite(c) & (c > low) & (c < high)
    c = xp.where(good, c, 0.5 * (low + high))
    for step in range(_BRACKET_STEPS):
        h, h_prime = _radial_h(t, c, q)
        done = _radial_converged(t, c, q, tol)
        if bool(xp.all(done)):
            break
        low = xp.where(h < 0, c, low)
        high = xp.where(h > 0, c, high)
        newton = c - h / xp.where(h_prime != 0, h_prime, 1.0)
        use_newton = (h_prime != 0) & (newton > low) & (newton < high) & (step % 4 != 3)
        c = xp.where(done, c, xp.where(use_newton, newton, 0.5 * (low + high)))
    ok = _radial_converged(t, c, q, tol) & (c * c * q < s_max)
    return c, ok


def _plane_residual(t, x, y, tx, ty):
    xpp, ypp, _, _ = _plane(t, x, y, x * x + y * y)
    return xpp - tx, ypp - ty


def _plane_newton(t, x, y, tx, ty):
    xpp, ypp, (j11, j12, j21, j22), _ = _plane(t, x, y, x * x + y * y, jacobian=True)
    rx = xpp - tx
    ry = ypp - ty
    inv_det = 1 / (j11 * j22 - j12 * j21)
    return x - (j22 * rx - j12 * ry) * inv_det, y - (j11 * ry - j21 * rx) * inv_det


def _plane_converged(t, x, y, tx, ty, tol):
    rx, ry = _plane_residual(t, x, y, tx, ty)
    return rx * rx + ry * ry <= (tol * tol) * (1 + tx * tx + ty * ty)


def _plane_damped(xp, t, x, y, tx, ty, s_max, tol):
    """Newton with backtracking on the residual, from the radial guess (x, y)."""
    x = xp.where(xp.isfinite(x), x, 0.0)
    y = xp.where(xp.isfinite(y), y, 0.0)
    rx, ry = _plane_residual(t, x, y, tx, ty)
    cost = rx * rx + ry * ry
    bound = (tol * tol) * (1 + tx * tx + ty * ty)
    for _ in range(_DAMPED_STEPS):
        done = cost <= bound
        if bool(xp.all(done)):
            break
        xpp, ypp, (j11, j12, j21, j22), _ = _plane(t, x, y, x * x + y * y, jacobian=True)
        rx = xpp - tx
        ry = ypp - ty
        det = j11 * j22 - j12 * j21
        inv_det = 1 / xp.where(det != 0, det, 1.0)
        dx = (j22 * rx - j12 * ry) * inv_det
        dy = (j11 * ry - j21 * rx) * inv_det
        alpha = xp.ones_like(x)
        accepted = done
        for _ in range(_BACKTRACKS):
            nx = x - alpha * dx
            ny = y - alpha * dy
            ex, ey = _plane_residual(t, nx, ny, tx, ty)
            new_cost = ex * ex + ey * ey
            better = ~accepted & (new_cost < cost)
            x = xp.where(better, nx, x)
            y = xp.where(better, ny, y)
            cost = xp.where(better, new_cost, cost)
            accepted = accepted | better
            if bool(xp.all(accepted)):
                break
            alpha = 0.5 * alpha
        if not bool(xp.any(accepted & ~done)):
            break
    ok = (cost <= bound) & (x * x + y * y < s_max)
    return x, y, ok


# Small helpers for Jacobian entries that may be structurally zero (None) -----------------


def _mul(a, b):
    return None if a is None or b is None else a * b


def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _neg(a):
    return None if a is None else -a


def _apply_2x2(m11, m12, m21, m22, a, b):
    """[[m11, m12], [m21, m22]] @ (a, b) with None entries of (a, b) read as zero."""
    return _add(_mul(m11, a), _mul(m12, b)), _add(_mul(m21, a), _mul(m22, b))


def _stack_entries(xp, entries, shape, dtype, tail):
    """Entries (None = 0) broadcast to ``shape`` and stacked into ``shape + tail``."""
    zeros = None
    arrays = []
    for entry in entries:
        if entry is None:
            if zeros is None:
                zeros = xp.zeros(shape, dtype=dtype)
            arrays.append(zeros)
        else:
            arrays.append(xp.broadcast_to(entry, shape))
    return xp.reshape(xp.stack(arrays, axis=-1), shape + tail)


def _write_entries(out, entries, columns):
    """Write entries (None = 0, already zero in ``out``) into ``out`` (..., n, rows, columns)."""
    for index, entry in enumerate(entries):
        if entry is not None:
            out[..., index // columns, index % columns] = entry


def _blocked(xp, fn, array, params, tails, dtypes):
    """``fn(array, None)``, or for NumPy and large N ``fn`` on blocks of N writing into outputs.

    ``array`` is (..., N, C); the outputs have the broadcast batch shape, N, then
    ``tails``; ``fn(block, views)`` fills the views of its block.
    """
    n = array.shape[-2]
    if xp is not _backend.numpy_xp or n <= _BLOCK:
        return fn(array, None)
    batch = np.broadcast_shapes(tuple(array.shape[:-2]), tuple(params.shape[:-2]))
    outs = tuple(
        np.zeros(batch + (n,) + tail, dtype=dtype)
        for tail, dtype in zip(tails, dtypes, strict=True)
    )
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        views = tuple(
            out[(..., slice(start, stop)) + (slice(None),) * len(tail)]
            for out, tail in zip(outs, tails, strict=True)
        )
        fn(array[..., start:stop, :], views)
    return outs


def _has_size(value) -> bool:
    return np.size(value) > 0 if not _backend.is_torch(value) else value.numel() > 0


def _distortion_count(name: str, count: int) -> int:
    if count not in DISTORTION_COUNTS:
        raise ValueError(
            f"{name} must have 0, 4, 5, 8, 12 or 14 coefficients (OpenCV's "
            f"k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]]); got {count}"
        )
    return count

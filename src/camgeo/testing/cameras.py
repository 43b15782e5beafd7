"""Seeded camera generators for tests and benchmarks: realistic models and hard lenses.

Every generator returns ``(model, image_size)`` with ``image_size`` as
``(width, height)`` in pixels (camgeo's convention: pixel centres at integer
coordinates, the image spans ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``).

- :func:`random_pinhole_model`: a pinhole camera with OpenCV's distortion,
  drawn from realistic ranges per coefficient count, invertible over its image.
- :func:`strong_rational_lens`: a strong wide-angle rational lens (1920 x 1080,
  k1..k6) on which OpenCV's default ``cv2.undistortPoints`` is tens of pixels
  wrong, invertible over the whole image.
- :func:`folding_lens`: a radial lens whose map folds inside its image.
- :func:`example_pinhole_lens`: a fixed moderate lens at any OpenCV coefficient count.
"""

from __future__ import annotations

import numpy as np

from camgeo._validation import as_rng
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import DISTORTION_COUNTS, PinholeModel

__all__ = [
    "random_pinhole_model",
    "strong_rational_lens",
    "folding_lens",
    "example_pinhole_lens",
    "image_grid",
]

#: Moderate OpenCV coefficients in OpenCV's order: the first ``num_distortion`` of them
#: make :func:`example_pinhole_lens`.
EXAMPLE_COEFFICIENTS = (
    -0.3,  # k1
    0.12,  # k2
    1e-3,  # p1
    -2e-3,  # p2
    -0.02,  # k3
    0.05,  # k4
    0.01,  # k5
    -0.004,  # k6
    1e-3,  # s1
    -2e-4,  # s2
    5e-4,  # s3
    1e-4,  # s4
    0.02,  # tau_x
    -0.03,  # tau_y
)


def image_grid(image_size, step: float = 1.0, *, margin: float = 0.0) -> np.ndarray:
    """Pixels (M, 2) on a regular grid over the image, corners included.

    ``step`` is the spacing in pixels; ``margin`` extends the grid beyond the
    image by that many pixels on every side. Integer coordinates are pixel centres.
    """
    width, height = image_size
    us = np.arange(-margin, width - 1 + margin + 1e-9, step)
    vs = np.arange(-margin, height - 1 + margin + 1e-9, step)
    us = np.unique(np.append(us, width - 1 + margin))
    vs = np.unique(np.append(vs, height - 1 + margin))
    u, v = np.meshgrid(us, vs)
    return np.stack([u.ravel(), v.ravel()], axis=-1)


# Realistic ranges per coefficient (uniform in [low, high]), of the size calibrations of
# ordinary lenses come out with; strong wide-angle lenses are strong_rational_lens().
_RANGES = {
    "k1": (-0.35, 0.25),
    "k2": (-0.15, 0.15),
    "p1": (-2e-3, 2e-3),
    "p2": (-2e-3, 2e-3),
    "k3": (-0.05, 0.05),
    "k4": (-0.2, 0.2),
    "k5": (-0.08, 0.08),
    "k6": (-0.02, 0.02),
    "s1": (-2e-3, 2e-3),
    "s2": (-5e-4, 5e-4),
    "s3": (-2e-3, 2e-3),
    "s4": (-5e-4, 5e-4),
    "tau_x": (-0.05, 0.05),
    "tau_y": (-0.05, 0.05),
}


def random_pinhole_model(
    rng=None,
    num_distortion: int = 8,
    image_size: tuple[int, int] = (1280, 720),
    *,
    skew: bool = False,
    margin: float = 0.1,
) -> tuple[PinholeModel, tuple[int, int]]:
    """A random pinhole camera with OpenCV's distortion, invertible over its image.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
        The randomness (a seed makes it reproducible).
    num_distortion : int
        0, 4, 5, 8, 12 or 14 coefficients (OpenCV's order).
    image_size : (width, height)
        In pixels.
    skew : bool
        Give the model a skew parameter, drawn in [-2, 2] px.
    margin : float
        The lens map must be invertible over the image enlarged on every side by
        this fraction of its larger side (draws that fold earlier are redrawn).

    Returns
    -------
    model : PinholeModel
        ``fx`` in [0.6, 1.4] x width, ``fy`` within 3 % of ``fx``, the principal
        point within 3 % of the image centre, coefficients uniform in
        realistic ranges (k1 in [-0.35, 0.25], k2 in [-0.15, 0.15], p1, p2 in
        +-2e-3, k3 in +-0.05, k4..k6 in +-(0.2, 0.08, 0.02), s1, s3 in +-2e-3,
        s2, s4 in +-5e-4, tilt angles in +-0.05 rad).
    image_size : (width, height)

    Examples
    --------
    >>> model, size = random_pinhole_model(0, num_distortion=5)
    >>> model.param_names[4:], size
    (('k1', 'k2', 'p1', 'p2', 'k3'), (1280, 720))
    """
    if num_distortion not in DISTORTION_COUNTS:
        raise ValueError(
            f"num_distortion must be one of 0, 4, 5, 8, 12, 14; got {num_distortion!r}"
        )
    rng = as_rng(rng)
    width, height = image_size
    names = PinholeModel.param_names_for(num_distortion, skew=skew)[(5 if skew else 4) :]
    # The lens must be invertible on this grid (every 1/24 of the image, margin included).
    border = image_grid(image_size, max(width, height) / 24, margin=margin * max(width, height))

    def draw() -> PinholeModel:
        fx = rng.uniform(0.6, 1.4) * width
        fy = fx * rng.uniform(0.97, 1.03)
        cx = (width - 1) / 2 + rng.uniform(-0.03, 0.03) * width
        cy = (height - 1) / 2 + rng.uniform(-0.03, 0.03) * height
        coefficients = [rng.uniform(*_RANGES[name]) for name in names]
        return PinholeModel.from_intrinsics(
            fx, fy, cx, cy, coefficients, skew=rng.uniform(-2.0, 2.0) if skew else None
        )

    return _first_covering(draw, border, "invertible lens"), (width, height)


def _first_covering(draw, border: np.ndarray, what: str):
    """The first of up to 1000 models ``draw()`` that unprojects every pixel of ``border``."""
    for _ in range(1000):
        model = draw()
        _, valid = model.unproject(border)
        if valid.all():
            return model
    raise RuntimeError(f"no {what} in 1000 draws")  # pragma: no cover


def example_pinhole_lens(
    num_distortion: int = 5, *, skew: bool = False, scale: float = 1.0
) -> tuple[PinholeModel, tuple[int, int]]:
    """A fixed pinhole lens, 640 x 480: fx 500, fy 480, cx 320, cy 240 px.

    Parameters
    ----------
    num_distortion : int
        One of OpenCV's coefficient counts (0, 4, 5, 8, 12, 14): the first
        ``num_distortion`` of :data:`EXAMPLE_COEFFICIENTS`.
    skew : bool
        A skew of 1.5 px when True.
    scale : float
        A factor on every coefficient (3 makes a lens that folds near the corners).

    Returns
    -------
    (PinholeModel, (int, int))

    Raises
    ------
    ValueError
        ``num_distortion`` not one of OpenCV's counts (``PinholeModel``'s check).

    Examples
    --------
    >>> model, size = example_pinhole_lens(8, skew=True)
    >>> model.num_distortion, size
    (8, (640, 480))
    """
    head = [500.0, 480.0, 320.0, 240.0] + ([1.5] if skew else [])
    coefficients = [scale * c for c in EXAMPLE_COEFFICIENTS[:num_distortion]]
    model = PinholeModel(np.array(head + coefficients), num_distortion=num_distortion, skew=skew)
    return model, (640, 480)


def strong_rational_lens() -> tuple[PinholeModel, tuple[int, int]]:
    """A strong wide-angle lens with OpenCV's rational model, 1920 x 1080.

    ``fx = fy = 700`` px, the principal point at the image centre, and
    ``k1..k6 = 18, 9, 0.4 (k3), 18.8, 14, 1.6`` with small tangential terms
    ``p1 = 2e-4, p2 = -1e-4``: the image corners are 3.73 normalized units from
    the axis (75 degrees, a 150-degree diagonal field of view); the lens pulls
    them in from 2611 px to 1101 px from the principal point. The map is
    one-to-one with a positive Jacobian far beyond the image (its valid disc on
    the normalized plane reaches r = 177). OpenCV's ``cv2.undistortPoints``
    with its default 5 iterations is up to 23 px wrong at the corners and more
    than 1 px wrong on a third of the image (measured on OpenCV 5.1;
    ``benchmarks/bench_cameras.py`` reports it).

    Examples
    --------
    >>> model, (width, height) = strong_rational_lens()
    >>> model.num_distortion, width, height
    (8, 1920, 1080)
    """
    width, height = 1920, 1080
    model = PinholeModel.from_intrinsics(
        700.0,
        700.0,
        (width - 1) / 2,
        (height - 1) / 2,
        (18.0, 9.0, 2e-4, -1e-4, 0.4, 18.8, 14.0, 1.6),
    )
    return model, (width, height)


def folding_lens() -> tuple[PinholeModel, tuple[int, int]]:
    """A radial lens whose map folds inside its image, 1280 x 720.

    ``fx = fy = 600`` px, the principal point at the image centre,
    ``k1 = -0.45, k2 = 0.08`` (and ``p1 = p2 = 0``). The radial curve
    ``g(r) = r (1 - 0.45 r^2 + 0.08 r^4)`` turns at ``r_max = 1.0478`` on the
    normalized plane, where it reaches the distorted radius
    ``g(r_max) = 0.6312``: 379 px from the principal point, inside the image
    (its half-width is 640 px). Pixels farther out cannot be unprojected:
    they are the images of no point inside the fold (the curve falls to 0.589
    at r = 1.51 and rises again, so distorted radii between 0.589 and 0.631
    have three preimages and larger ones one, all but the first beyond the fold).

    Examples
    --------
    >>> model, size = folding_lens()
    >>> float(model.max_distorted_radius * 600) < 640
    True
    """
    width, height = 1280, 720
    model = PinholeModel.from_intrinsics(
        600.0, 600.0, (width - 1) / 2, (height - 1) / 2, (-0.45, 0.08, 0.0, 0.0)
    )
    return model, (width, height)


# Fisheye


__all__ += ["random_fisheye_model", "example_fisheye_lens"]

# Realistic ranges of the Kannala-Brandt coefficients (uniform in [low, high]), as
# OpenCV's fisheye calibrations of 150 to 220 degree lenses come out.
_FISHEYE_RANGES = {
    "k1": (-0.05, 0.05),
    "k2": (-0.02, 0.02),
    "k3": (-0.005, 0.005),
    "k4": (-0.001, 0.001),
}


def random_fisheye_model(
    rng=None, image_size: tuple[int, int] = (1280, 1024), *, skew: bool = False
):
    """A random Kannala-Brandt (OpenCV fisheye) camera, 75 to 110 degrees at the image sides.

    Parameters
    ----------
    rng : numpy.random.Generator, int or None
        The randomness (a seed makes it reproducible).
    image_size : (width, height)
        In pixels.
    skew : bool
        Give the model a skew parameter (``K[0, 1]``), drawn in [-2, 2] px.

    Returns
    -------
    model : KannalaBrandtModel
        ``fx`` such that the half-width of the image sees 75 to 110 degrees
        from the axis (``fx = (width / 2) / angle``), ``fy`` within 1 % of
        ``fx``, the principal point within 2 % of the image centre, ``k1..k4``
        uniform in +-(0.05, 0.02, 0.005, 0.001); every pixel of the image lies
        inside the field of view (draws that turn earlier are redrawn).
    image_size : (width, height)

    Examples
    --------
    >>> model, size = random_fisheye_model(0)
    >>> model.param_names, size
    (('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'k3', 'k4'), (1280, 1024))
    """
    rng = as_rng(rng)
    width, height = image_size
    border = image_grid(image_size, max(width, height) / 24)

    def draw() -> KannalaBrandtModel:
        fx = (width / 2) / np.radians(rng.uniform(75.0, 110.0))
        fy = fx * rng.uniform(0.99, 1.01)
        cx = (width - 1) / 2 + rng.uniform(-0.02, 0.02) * width
        cy = (height - 1) / 2 + rng.uniform(-0.02, 0.02) * height
        k = [rng.uniform(*_FISHEYE_RANGES[name]) for name in ("k1", "k2", "k3", "k4")]
        return KannalaBrandtModel.from_intrinsics(
            fx, fy, cx, cy, k, skew=rng.uniform(-2.0, 2.0) if skew else None
        )

    return _first_covering(draw, border, "fisheye lens covering its image"), (width, height)


def example_fisheye_lens():
    """A wide fisheye (Kannala-Brandt, OpenCV's fisheye model), 1280 x 1024.

    ``fx = 285.0``, ``fy = 285.3`` px, ``(cx, cy) = (641.2, 509.7)``,
    ``k1..k4 = -0.013, 0.042, -0.039, 0.0072``: the 90-degree circle has a
    radius of 405 px, so the image sees up to 112 degrees from the axis at the
    top and bottom edges, 119 at the sides and 124 in the corners (rays with
    ``z < 0``). The angle polynomial increases up to pi: the field of view ends
    only straight behind the camera. ``cv2.fisheye``, which computes the angle
    as ``atan(r / z)``, mirrors every point past 90 degrees.

    Examples
    --------
    >>> model, (width, height) = example_fisheye_lens()
    >>> rays, valid = model.unproject([[0.0, 0.0]])
    >>> bool(valid[0]), round(float(np.degrees(np.arccos(rays[0, 2]))), 1)
    (True, 124.1)
    """
    model = KannalaBrandtModel.from_intrinsics(
        285.0, 285.3, 641.2, 509.7, (-0.013, 0.042, -0.039, 0.0072)
    )
    return model, (1280, 1024)

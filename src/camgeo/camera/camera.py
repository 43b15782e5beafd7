"""A camera: a :class:`CameraModel` (intrinsics), its extrinsics ``cam_from_world`` and a size.

``Camera.project(points_world)`` is ``model.project(cam_from_world.apply(points_world))``;
``Camera.backproject(pixels)`` gives rays in the world (origins at the camera centre,
unit directions). Integer pixel coordinates are pixel centres. :meth:`Camera.scaled` and
:meth:`Camera.cropped` follow the pixel-centre rule. ``Camera(model, cam_from_world,
image_size)`` is the fast path and checks types and shapes only; :func:`create_camera`
validates every value and names the argument that is wrong.

See docs/cameras.md, "The Camera class", and "The spaces".
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from camgeo import _backend, _compiled
from camgeo._validation import (
    as_float_arrays,
    check_choice,
    check_finite_camera,
    check_finite_params,
    check_positive,
    shape_error,
)
from camgeo.camera.model import CameraModel
from camgeo.camera.models.kannala_brandt import KannalaBrandtModel
from camgeo.camera.models.pinhole import DISTORTION_COUNTS, DISTORTION_NAMES, PinholeModel
from camgeo.camera.registry import MODELS, model_class
from camgeo.lie.se3 import Pose

__all__ = ["Camera", "OpenCVCamera", "create_camera", "undistort_pixels"]

# The parameters that scale with the image: in pixels along u (fx, skew), along
# v (fy), and the principal point. Every other parameter of the registered
# models (OpenCV's distortion coefficients, k1..k4 of Kannala-Brandt) acts on
# normalized coordinates and is left as it is by scaling and cropping.
_SCALE_U = ("fx", "skew")
_SCALE_V = ("fy",)

_AXES = ("horizontal", "vertical", "diagonal")


class OpenCVCamera(NamedTuple):
    """A camera as OpenCV's functions take it (NumPy float64; see :meth:`Camera.to_opencv`).

    ``K`` (3, 3) in pixels, ``dist`` (N,) OpenCV's distortion coefficients,
    ``rvec`` (3,) and ``tvec`` (3,) the extrinsics ``cam_from_world``
    (``p_cam = Rodrigues(rvec) @ p_world + tvec``) and ``image_size``
    ``(width, height)`` or None. ``rvec`` comes from the rotation matrix, so it
    is the rotation vector of the same rotation with an angle in [0, pi] (to
    rounding, the ``rvec`` given to :meth:`Camera.from_opencv`). For
    ``cv2.fisheye`` pass ``alpha=result.alpha`` as well: its functions read
    the skew from ``alpha``, not from ``K[0, 1]``.
    """

    K: np.ndarray
    dist: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    image_size: tuple[int, int] | None

    @property
    def alpha(self) -> float:
        """OpenCV's fisheye skew ``alpha = K[0, 1] / K[0, 0]`` (0 for an unskewed camera)."""
        return float(self.K[0, 1] / self.K[0, 0])


class Camera:
    """A central camera: intrinsics (a :class:`CameraModel`), extrinsics and an image size.

    Parameters
    ----------
    model : CameraModel
        The intrinsics, parameters of shape (..., P); leading axes are a batch
        of intrinsics.
    cam_from_world : Pose, optional
        The extrinsics, mapping world coordinates to the camera frame
        (x right, y down, z forward): ``points_cam = cam_from_world.apply(points_world)``,
        what ``cv2.solvePnP`` and COLMAP return. Identity when not given (the
        camera frame is the world frame). Its batch shape broadcasts with the
        model's.
    image_size : (int, int), optional
        ``(width, height)`` in pixels, shared by every batch element; None when
        unknown (as in BAL files).

    Direct construction is the fast path: it checks types and batch shapes
    only. It skips what :func:`create_camera` validates: positive focal
    lengths (a negative ``fx`` projects a mirrored image), finite parameters
    and pose (a model checks its parameters when it is built, not again),
    the principal point inside the image. :meth:`validate` runs those checks
    on a camera made directly: ``Camera(model, pose, size).validate()``.

    Notes
    -----
    A camera is batched when its model or its pose is: ``camera.shape`` is the
    broadcast of the two batch shapes, ``camera[i]`` one element. Every method
    takes NumPy arrays or torch tensors and returns the backend, device and
    dtype of the call (float32 stays float32); on torch, ``project`` and
    ``backproject`` are differentiable with respect to the data, the model's
    parameters and the pose.

    Examples
    --------
    >>> import numpy as np
    >>> camera = create_camera(fx=500.0, image_size=(640, 480))
    >>> camera
    Camera(PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5), image_size=(640, 480), ...)
    >>> pixels, valid = camera.project(np.array([[0.1, 0.2, 2.0], [0.0, 0.0, -1.0]]))
    >>> pixels[valid]
    array([[344.5, 289.5]])
    >>> valid
    array([ True, False])
    """

    __slots__ = ("_model", "_cam_from_world", "_image_size", "_shape")
    __array_ufunc__ = None

    def __init__(
        self,
        model: CameraModel,
        cam_from_world: Pose | None = None,
        image_size: tuple[int, int] | None = None,
    ):
        if not isinstance(model, CameraModel):
            raise TypeError(f"model must be a CameraModel; got {type(model).__name__}")
        if cam_from_world is None:
            cam_from_world = Pose.identity(like=model.params)
        _check_pose(cam_from_world)
        self._model = model
        self._cam_from_world = cam_from_world
        self._image_size = _check_image_size(image_size)
        self._shape = _batch_shape(model.shape, cam_from_world.shape)

    @classmethod
    def _trusted(cls, model: CameraModel, cam_from_world: Pose, image_size) -> Camera:
        """A camera from parts already checked (the estimators' results: their own model,
        a pose they made, the image size of the Camera they were given)."""
        camera = cls.__new__(cls)
        camera._model = model
        camera._cam_from_world = cam_from_world
        camera._image_size = image_size
        camera._shape = _batch_shape(model.shape, cam_from_world.shape)
        return camera

    def validate(self) -> Camera:
        """Run :func:`create_camera`'s checks on this camera; return it unchanged.

        Refuses, with a ValueError naming what is wrong, a focal length <= 0,
        a NaN or infinite parameter or pose, and a principal point outside the
        image (when the image size is known): the checks that direct
        construction skips.

        Examples
        --------
        >>> from camgeo.camera import PinholeModel
        >>> Camera(PinholeModel([-500.0, 500.0, 319.5, 239.5])).validate()
        Traceback (most recent call last):
        ...
        ValueError: fx must be > 0; got -500
        """
        create_camera(self._model, image_size=self._image_size, cam_from_world=self._cam_from_world)
        return self

    # Properties -------------------------------------------------------------------

    @property
    def model(self) -> CameraModel:
        """The intrinsics, a :class:`CameraModel` with parameters (..., P)."""
        return self._model

    @property
    def cam_from_world(self) -> Pose:
        """The extrinsics: world coordinates -> camera frame."""
        return self._cam_from_world

    @property
    def world_from_cam(self) -> Pose:
        """The camera's pose in the world (the inverse of ``cam_from_world``)."""
        return self._cam_from_world.inverse()

    @property
    def image_size(self) -> tuple[int, int] | None:
        """``(width, height)`` in pixels, or None when unknown."""
        return self._image_size

    @property
    def width(self) -> int | None:
        return None if self._image_size is None else self._image_size[0]

    @property
    def height(self) -> int | None:
        return None if self._image_size is None else self._image_size[1]

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape: ``()`` for one camera; the broadcast of the model's and the pose's."""
        return self._shape

    @property
    def dtype(self):
        """The dtype of the model's parameters."""
        return self._model.dtype

    @property
    def K(self):
        """The intrinsic matrix, shape (..., 3, 3), in pixels (the model's ``K``)."""
        return self._model.K

    @property
    def center_world(self):
        """The camera centre in the world, shape (..., 3): ``-R^T t`` of ``cam_from_world``."""
        rotation, translation = self._cam_from_world.rotation, self._cam_from_world.translation
        # 0 - x rather than -x: no negative zeros for a camera at the origin.
        return 0.0 - (translation[..., None, :] @ rotation)[..., 0, :]

    def __len__(self) -> int:
        if not self._shape:
            raise TypeError("len() of an unbatched Camera")
        return self._shape[0]

    def __getitem__(self, index) -> Camera:
        """One element (or a slice) of a batched camera; model and pose are indexed together."""
        if not self._shape:
            raise IndexError("an unbatched Camera cannot be indexed")
        model = _broadcast_model(self._model, self._shape)[index]
        pose = _broadcast_pose(self._cam_from_world, self._shape)[index]
        return Camera(model, pose, self._image_size)

    def __repr__(self) -> str:
        pose = self._cam_from_world
        if not pose.shape and _is_identity(pose):
            pose_text = "identity"
        else:
            pose_text = repr(pose)
        head = f"shape={self._shape}, " if self._shape else ""
        return (
            f"Camera({head}{self._model!r}, image_size={self._image_size}, "
            f"cam_from_world={pose_text})"
        )

    # The maps between spaces --------------------------------------------------------

    def project(self, points_world: Any, *, check_finite: bool = True):
        """Project world points to pixels.

        Parameters
        ----------
        points_world : array_like, shape (..., N, 3)
            Points in the world frame; any length unit (that of the pose's
            translation). The batch axes broadcast with ``camera.shape``.
        check_finite : bool
            Refuse NaN and infinities in ``points_world`` (skip for speed on
            trusted data).

        Returns
        -------
        pixels : array, shape broadcast(camera.shape, points_world.shape[:-2]) + (N, 2)
            (x, y) pixel coordinates; integer values are pixel centres, (0, 0)
            is the centre of the top-left pixel. Pixels outside the image are
            returned as they are (see :meth:`in_image`).
        valid : array of bool, same shape without the last axis
            False where the point lies outside the model's field of view (for
            a pinhole camera: behind it, z <= 0 in the camera frame) or past
            the fold of its distortion; those pixels hold finite placeholders.

        Examples
        --------
        >>> import numpy as np
        >>> from camgeo import Pose
        >>> camera = create_camera(
        ...     fx=500.0, image_size=(640, 480), cam_from_world=Pose(np.eye(3), [0.0, 0.0, 2.0])
        ... )
        >>> camera.project(np.array([[0.2, 0.1, 0.0]]))[0]
        array([[369.5, 264.5]])
        """
        fast = self._project_single(points_world, check_finite)
        if fast is not None:
            return fast
        xp, (points, rotation, translation), _ = as_float_arrays(
            {
                "points_world": (points_world, "(..., N, 3)"),
                "cam_from_world.rotation": (self._cam_from_world.rotation, None),
                "cam_from_world.translation": (self._cam_from_world.translation, None),
            },
            check_finite=check_finite,
        )
        if check_finite:
            check_finite_params("", self._model.params, self._model.param_names)
        _check_batch("points_world", tuple(points.shape[:-2]), self._shape)
        # R @ p + t for row vectors, as (R @ P^T)^T: (3, 3) @ (3, N) is a faster product than
        # (N, 3) @ (3, 3) in NumPy (about 1.5x, and up to 5x while OpenBLAS threads compete).
        mT = xp.matrix_transpose
        points_cam = mT(rotation @ mT(points)) + translation[..., None, :]
        return self._model.project(points_cam, check_finite=False)

    def _project_single(self, points_world, check_finite):
        """``project`` of up to 16 points by one float64 pinhole camera in C++, else None.

        The kernel takes float64 ndarrays of one camera's shapes and finite values (with
        ``check_finite``) and returns None for anything else, so that the generic path
        raises its errors; it computes the same formulas.
        """
        model = self._model
        if type(model) is not PinholeModel or (camera := _compiled.fast.camera) is None:
            return None
        lens = model._single_lens()
        if lens is None:
            return None
        pose = self._cam_from_world
        return camera.pinhole_project_single(
            points_world, pose._rotation, pose._translation, model._params, *lens, check_finite
        )

    def backproject(self, pixels: Any, *, check_finite: bool = True):
        """Rays in the world through pixels: origins, unit directions and a validity mask.

        Parameters
        ----------
        pixels : array_like, shape (..., N, 2)
            (x, y) pixel coordinates (pixel centres at integers); pixels
            outside the image are fine. The batch axes broadcast with
            ``camera.shape``.
        check_finite : bool
            Refuse NaN and infinities in ``pixels``.

        Returns
        -------
        origins_world : array, shape broadcast(camera.shape, pixels.shape[:-2]) + (N, 3)
            The camera centre, repeated for every ray.
        directions_world : array, same shape
            Unit directions in the world frame: ``world_from_cam.rotate(rays_cam)``.
            ``camera.project(origins_world + d * directions_world)`` gives back
            ``pixels`` for every depth ``d > 0`` where ``valid``.
        valid : array of bool, shape (..., N)
            False where the lens map cannot be inverted (past the fold of the
            distortion); those rays hold finite placeholders.

        Examples
        --------
        >>> import numpy as np
        >>> camera = create_camera(fx=500.0, image_size=(640, 480))
        >>> origins, directions, valid = camera.backproject(np.array([[319.5, 239.5]]))
        >>> origins, directions, valid
        (array([[0., 0., 0.]]), array([[0., 0., 1.]]), array([ True]))
        """
        fast = self._backproject_single(pixels, check_finite)
        if fast is not None:
            return fast
        xp, (pixels, rotation, translation), _ = as_float_arrays(
            {
                "pixels": (pixels, "(..., N, 2)"),
                "cam_from_world.rotation": (self._cam_from_world.rotation, None),
                "cam_from_world.translation": (self._cam_from_world.translation, None),
            },
            check_finite=check_finite,
        )
        if check_finite:
            check_finite_params("", self._model.params, self._model.param_names)
        _check_batch("pixels", tuple(pixels.shape[:-2]), self._shape)
        rays_cam, valid = self._model.unproject(pixels, check_finite=False)
        dtype, device = rays_cam.dtype, getattr(rays_cam, "device", None)
        rotation = _backend.convert(rotation, xp, dtype, device)
        translation = _backend.convert(translation, xp, dtype, device)
        # world_from_cam rotates by R^T (as (R^T @ rays^T)^T, see project); the centre is -R^T t.
        mT = xp.matrix_transpose
        directions_world = mT(mT(rotation) @ mT(rays_cam))
        center = -(translation[..., None, :] @ rotation)
        origins_world = xp.zeros_like(directions_world) + center
        return origins_world, directions_world, valid

    def _backproject_single(self, pixels, check_finite):
        """``backproject`` of up to 16 pixels by one float64 pinhole camera in C++, else None.

        As ``_project_single``: None for anything else, so that the generic path raises its
        errors; the rays are the generic path's kernel's.
        """
        model = self._model
        if type(model) is not PinholeModel:
            return None
        inverse = model._single_inverse()
        if inverse is None:
            return None
        pose = self._cam_from_world
        return inverse.backproject(pixels, pose._rotation, pose._translation, check_finite)

    def in_image(self, pixels: Any):
        """Whether pixels lie inside the image, shape (..., N) bool.

        The image of ``(width, height)`` covers ``-0.5 <= u < width - 0.5`` and
        ``-0.5 <= v < height - 0.5`` (integer coordinates are pixel centres):
        every position inside is within half a pixel of a pixel centre, and
        rounding it (half up) gives the index of a pixel of the image.

        Parameters
        ----------
        pixels : array_like, shape (..., N, 2)
            (x, y) pixel coordinates.

        Raises
        ------
        ValueError
            If the camera's ``image_size`` is None, or ``pixels`` has the wrong shape.

        Examples
        --------
        >>> import numpy as np
        >>> camera = create_camera(fx=500.0, image_size=(640, 480))
        >>> camera.in_image(np.array([[-0.5, 0.0], [639.49, 479.0], [639.5, 0.0], [0.0, -0.6]]))
        array([ True,  True, False, False])
        """
        if self._image_size is None:
            raise ValueError("image_size must be known for in_image; got None")
        xp, (pixels,), _ = as_float_arrays({"pixels": (pixels, "(..., N, 2)")})
        width, height = self._image_size
        u, v = pixels[..., 0], pixels[..., 1]
        return (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)

    # New cameras for resampled images ---------------------------------------------------

    def scaled(self, factor: float | tuple[float, float]) -> Camera:
        """The camera of the image resized by ``factor`` (a number, or ``(sx, sy)``).

        With an image size, the new size is ``(round(width * sx), round(height * sy))``
        (to the nearest integer, halves up) and the intrinsics are those of an
        image resized to exactly that size, so with the factors
        ``new_width / width`` and ``new_height / height``: they equal ``sx, sy``
        whenever ``width * sx`` and ``height * sy`` are integers. Without an
        image size the factors are used as given.

        The resize is the one of ``cv2.resize``, PIL, and torch's ``interpolate``
        with ``align_corners=False``: it maps the image extent
        ``[-0.5, width - 0.5]`` onto the new one, so ``u' = (u + 0.5) s - 0.5``:
        ``fx' = sx fx``, ``skew' = sx skew``, ``cx' = (cx + 0.5) sx - 0.5``,
        ``fy' = sy fy``, ``cy' = (cy + 0.5) sy - 0.5``. Distortion coefficients
        act on normalized coordinates and stay as they are. The pose does not change.
        (``cv2.pyrDown`` keeps every other pixel instead, ``u = 2 u'``: its
        camera is ``cx' = cx / 2``, which this rule does not give.)

        Examples
        --------
        >>> camera = create_camera(fx=500.0, image_size=(640, 480))
        >>> half = camera.scaled(0.5)
        >>> half.image_size, [float(v) for v in half.model.params]
        ((320, 240), [250.0, 250.0, 159.5, 119.5])
        """
        sx, sy = _factors(factor)
        size = self._image_size
        if size is not None:
            new_size = (_rounded("width", size[0] * sx), _rounded("height", size[1] * sy))
            sx, sy = new_size[0] / size[0], new_size[1] / size[1]
            size = new_size
        return Camera(_scale_model(self._model, sx, sy), self._cam_from_world, size)

    def resized(self, image_size: tuple[int, int]) -> Camera:
        """The camera of the image resized to ``image_size`` ``(width, height)``.

        Needs the camera's own image size; the factors are ``new / old`` along
        each axis, with the pixel-centre rule of :meth:`scaled`.

        Examples
        --------
        >>> camera = create_camera(fx=500.0, image_size=(640, 480))
        >>> camera.resized((224, 224)).image_size
        (224, 224)
        """
        new_size = _check_image_size(image_size)
        if new_size is None:
            raise TypeError("image_size must be (width, height); got None")
        if self._image_size is None:
            raise ValueError("the camera's image_size must be known to resize; got None")
        sx = new_size[0] / self._image_size[0]
        sy = new_size[1] / self._image_size[1]
        return Camera(_scale_model(self._model, sx, sy), self._cam_from_world, new_size)

    def cropped(self, x0: int, y0: int, width: int, height: int) -> Camera:
        """The camera of the window ``image[y0:y0 + height, x0:x0 + width]``.

        Pixel ``(x0, y0)`` of this camera becomes ``(0, 0)``: ``cx' = cx - x0``,
        ``cy' = cy - y0``; focal lengths, skew, distortion and pose do not
        change, and the new image size is ``(width, height)``. The window may
        reach past the image (negative offsets pad).

        Examples
        --------
        >>> camera = create_camera(fx=500.0, image_size=(640, 480))
        >>> crop = camera.cropped(100, 40, 200, 100)
        >>> crop.image_size, float(crop.model.cx), float(crop.model.cy)
        ((200, 100), 219.5, 199.5)
        """
        for name, value in (("x0", x0), ("y0", y0)):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"{name} must be an integer pixel offset; got {value!r}")
        size = _check_image_size((width, height), name="(width, height)")
        model = _map_params(
            self._model,
            lambda name, value: (
                value - int(x0) if name == "cx" else (value - int(y0) if name == "cy" else value)
            ),
        )
        return Camera(model, self._cam_from_world, size)

    # Constructors ----------------------------------------------------------------------

    @classmethod
    def from_fov(
        cls,
        fov_rad: float | None = None,
        image_size: tuple[int, int] | None = None,
        *,
        fov_deg: float | None = None,
        axis: str = "horizontal",
        model: str = "pinhole",
        cam_from_world: Pose | None = None,
    ) -> Camera:
        """A camera with square pixels, centred, whose field of view is ``fov_rad`` along ``axis``.

        Parameters
        ----------
        fov_rad : float
            Full field of view in radians, from edge to edge of the image
            (the outer borders of the border pixels, ``-0.5`` to ``width - 0.5``).
        image_size : (int, int)
            ``(width, height)`` in pixels.
        fov_deg : float, optional
            The field of view in degrees instead (give exactly one of the two).
        axis : {"horizontal", "vertical", "diagonal"}
            Along which the field of view is measured: the width, the height or
            the diagonal of the image.
        model : {"pinhole", "kannala_brandt"}
            ``"pinhole"`` (no distortion): ``f = extent / (2 tan(fov / 2))``,
            ``fov`` in (0, pi). ``"kannala_brandt"`` with k1..k4 = 0, the
            equidistant fisheye: ``f = extent / fov``, ``fov`` in (0, 2 pi).
        cam_from_world : Pose, optional
            The extrinsics (identity when not given).

        Examples
        --------
        >>> import numpy as np
        >>> camera = Camera.from_fov(fov_deg=90.0, image_size=(640, 480))
        >>> float(camera.model.fx), float(camera.model.cx), float(camera.model.cy)
        (320.0, 319.5, 239.5)
        >>> edge = np.array([[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0]])  # 45 degrees left and right
        >>> camera.project(edge)[0][:, 0].round(9).tolist()
        [-0.5, 639.5]
        """
        if (fov_rad is None) == (fov_deg is None):
            raise TypeError("give exactly one of fov_rad and fov_deg")
        name = "fov_rad" if fov_deg is None else "fov_deg"
        fov = check_positive(name, fov_rad if fov_deg is None else fov_deg)
        if fov_deg is not None:
            fov = math.radians(fov)
        check_choice("axis", axis, _AXES)
        check_choice("model", model, ("pinhole", "kannala_brandt"))
        size = _check_image_size(image_size, required=True)
        width, height = size
        extent = {"horizontal": width, "vertical": height, "diagonal": math.hypot(width, height)}
        extent = extent[axis]
        if model == "pinhole":
            if fov >= math.pi:
                unit = "pi" if fov_deg is None else "180 degrees"
                raise ValueError(
                    f"{name} must be < {unit} for a pinhole camera; got {fov_rad or fov_deg:g}"
                )
            focal = extent / (2 * math.tan(fov / 2))
        else:
            if fov >= 2 * math.pi:
                unit = "2 pi" if fov_deg is None else "360 degrees"
                raise ValueError(f"{name} must be < {unit}; got {fov_rad or fov_deg:g}")
            focal = extent / fov
        return create_camera(model, fx=focal, image_size=size, cam_from_world=cam_from_world)

    @classmethod
    def from_focal_length_mm(
        cls,
        focal_mm: float,
        sensor_size_mm: float | tuple[float, float],
        image_size: tuple[int, int],
        *,
        cam_from_world: Pose | None = None,
    ) -> Camera:
        """A centred pinhole camera from a lens focal length and a sensor size in millimetres.

        Parameters
        ----------
        focal_mm : float
            The lens focal length in millimetres (as EXIF's ``FocalLength``).
        sensor_size_mm : float or (float, float)
            The sensor's ``(width_mm, height_mm)`` covered by the image, or its
            width alone (square pixels). A 35 mm equivalent focal length goes
            with ``(36.0, 24.0)``.
        image_size : (int, int)
            ``(width, height)`` in pixels.

        Notes
        -----
        ``fx = focal_mm * width / width_mm``, ``fy = focal_mm * height / height_mm``
        (pixels per millimetre times millimetres); the principal point is the
        image centre ``((width - 1) / 2, (height - 1) / 2)``.

        Examples
        --------
        >>> camera = Camera.from_focal_length_mm(4.0, (6.4, 4.8), image_size=(640, 480))
        >>> [float(v) for v in camera.model.params]
        [400.0, 400.0, 319.5, 239.5]
        """
        focal_mm = check_positive("focal_mm", focal_mm)
        size = _check_image_size(image_size, required=True)
        if isinstance(sensor_size_mm, numbers.Real):
            width_mm = check_positive("sensor_size_mm", sensor_size_mm)
            height_mm = width_mm * size[1] / size[0]
        else:
            values = tuple(sensor_size_mm)
            if len(values) != 2:
                raise ValueError(
                    f"sensor_size_mm must be a width or (width_mm, height_mm); got {values!r}"
                )
            width_mm = check_positive("sensor_size_mm[0]", values[0])
            height_mm = check_positive("sensor_size_mm[1]", values[1])
        return create_camera(
            "pinhole",
            fx=focal_mm * size[0] / width_mm,
            fy=focal_mm * size[1] / height_mm,
            image_size=size,
            cam_from_world=cam_from_world,
        )

    @classmethod
    def from_opencv(
        cls,
        K: Any,
        dist: Any = None,
        rvec: Any = None,
        tvec: Any = None,
        image_size: tuple[int, int] | None = None,
        *,
        fisheye: bool = False,
    ) -> Camera:
        """A camera from OpenCV's ``K, dist, rvec, tvec`` (what ``cv2.calibrateCamera`` returns).

        Parameters
        ----------
        K : array_like, shape (3, 3)
            ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels. OpenCV's pixel
            convention is camgeo's, so the values carry over as they are. For
            the pinhole model ``K[0, 1]`` must be 0 (``cv2.projectPoints`` ignores
            it); for the fisheye it is the skew ``alpha * fx``, as
            ``cv2.fisheye.calibrate`` writes it.
        dist : array_like, shape (N,), (1, N) or (N, 1), optional
            OpenCV's distortion coefficients: N in 0, 4, 5, 8, 12, 14 for the
            pinhole model (``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]]``),
            4 for the fisheye (``k1 k2 k3 k4``). None means no distortion.
        rvec, tvec : array_like, shape (3,), (3, 1) or (1, 3), optional
            The extrinsics ``cam_from_world`` (``Pose.from_rvec_tvec``); zero when not given.
        image_size : (int, int), optional
            ``(width, height)`` in pixels.
        fisheye : bool
            ``cv2.fisheye``'s model (:class:`KannalaBrandtModel`) instead of
            ``cv2``'s pinhole model (:class:`PinholeModel`).

        Examples
        --------
        >>> import numpy as np
        >>> K = np.array([[800.0, 0.0, 639.5], [0.0, 800.0, 359.5], [0.0, 0.0, 1.0]])
        >>> camera = Camera.from_opencv(K, [-0.1, 0.01, 0.0, 0.0], image_size=(1280, 720))
        >>> camera.model.param_names
        ('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2')
        >>> K2, dist, rvec, tvec, size = camera.to_opencv()
        >>> bool(np.array_equal(K2, K)), dist, size
        (True, array([-0.1 ,  0.01,  0.  ,  0.  ]), (1280, 720))
        """
        if not isinstance(fisheye, bool):
            raise TypeError(f"fisheye must be a bool; got {type(fisheye).__name__}")
        _, (K_np,), _ = as_float_arrays({"K": (K, "(3, 3)")}, xp=_backend.numpy_xp)
        if K_np[1, 0] != 0 or not np.array_equal(K_np[2], [0.0, 0.0, 1.0]):
            raise ValueError(
                "K must have the form [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]; "
                f"got rows {K_np[1].tolist()} and {K_np[2].tolist()}"
            )
        skew = None
        if K_np[0, 1] != 0:
            if not fisheye:
                raise ValueError(
                    f"K[0, 1] must be 0 for OpenCV's pinhole model, whose functions "
                    f"(cv2.projectPoints, cv2.undistortPoints) ignore it; got {K_np[0, 1]:g} "
                    "(a skewed camera is create_camera(..., skew=...))"
                )
            skew = K_np[0, 1]
        coefficients = _opencv_vector("dist", dist)
        if fisheye and coefficients.size != 4:
            raise ValueError(
                f"dist must have 4 coefficients (k1, k2, k3, k4) for the fisheye model; "
                f"got {coefficients.size}"
            )
        cam_from_world = None
        if rvec is not None or tvec is not None:
            rvec = np.zeros(3) if rvec is None else _opencv_vector("rvec", rvec, size=3)
            tvec = np.zeros(3) if tvec is None else _opencv_vector("tvec", tvec, size=3)
            as_float_arrays({"rvec": (rvec, None), "tvec": (tvec, None)})
            cam_from_world = Pose.from_rvec_tvec(rvec, tvec)
        return create_camera(
            "kannala_brandt" if fisheye else "pinhole",
            fx=K_np[0, 0],
            fy=K_np[1, 1],
            cx=K_np[0, 2],
            cy=K_np[1, 2],
            distortion=coefficients,
            skew=skew,
            image_size=image_size,
            cam_from_world=cam_from_world,
        )

    def to_opencv(self) -> OpenCVCamera:
        """``(K, dist, rvec, tvec, image_size)`` for OpenCV's functions (an unbatched camera).

        NumPy float64: ``K`` (3, 3), ``dist`` (N,) in OpenCV's order, ``rvec`` and
        ``tvec`` (3,) of ``cam_from_world``, ``image_size`` or None. Use them as
        ``cv2.projectPoints(points_world, rvec, tvec, K, dist)``, or for a
        fisheye camera ``cv2.fisheye.projectPoints(points_world[:, None], rvec,
        tvec, K, dist, alpha=result.alpha)``.

        Raises
        ------
        ValueError
            For a batched camera, a model other than ``"pinhole"`` and
            ``"kannala_brandt"``, or a pinhole camera with non-zero skew (OpenCV's
            pinhole functions ignore ``K[0, 1]``).
        """
        if self._shape:
            raise ValueError(f"to_opencv needs an unbatched camera; got shape {self._shape}")
        model = self._model
        if not isinstance(model, PinholeModel | KannalaBrandtModel):
            raise ValueError(
                f"to_opencv needs a 'pinhole' or 'kannala_brandt' model; got {type(model).__name__}"
            )
        K = np.asarray(_backend.to_numpy(model.K), dtype=np.float64).copy()
        if isinstance(model, PinholeModel) and K[0, 1] != 0:
            raise ValueError(
                f"skew must be 0 for OpenCV's pinhole model, whose functions ignore "
                f"K[0, 1]; got {K[0, 1]:g}"
            )
        dist = np.asarray(_backend.to_numpy(model.distortion), dtype=np.float64).copy()
        rvec, tvec = self._cam_from_world.to_rvec_tvec()
        return OpenCVCamera(
            K,
            dist,
            np.asarray(_backend.to_numpy(rvec), dtype=np.float64).copy(),
            np.asarray(_backend.to_numpy(tvec), dtype=np.float64).copy(),
            self._image_size,
        )


# The validating constructor -------------------------------------------------------------


def create_camera(
    model: str | CameraModel = "pinhole",
    *,
    image_size: tuple[int, int] | None = None,
    fx: Any = None,
    fy: Any = None,
    cx: Any = None,
    cy: Any = None,
    distortion: Any = None,
    skew: Any = None,
    cam_from_world: Pose | None = None,
) -> Camera:
    """A camera from its values, every one of them checked.

    Parameters
    ----------
    model : str or CameraModel
        A registry name (``"pinhole"``, ``"kannala_brandt"``), or an existing
        model to check (then no intrinsics keyword).
    image_size : (int, int), optional
        ``(width, height)`` in pixels, positive integers; None when unknown.
    fx, fy : float or array_like, shape (...)
        Focal lengths in pixels, > 0. ``fy`` defaults to ``fx`` (square pixels).
        Arrays make a batch of intrinsics (their shapes broadcast).
    cx, cy : float or array_like, shape (...)
        Principal point in pixels ((0, 0) the top-left pixel centre), inside
        the image. Default: ``((width - 1) / 2, (height - 1) / 2)``.
    distortion : array_like, shape (..., D), or mapping of str to float, optional
        The coefficients in the model's (OpenCV's) order, or some by name
        (``{"k1": -0.2}``, the others zero). None: no distortion.
    skew : float or array_like, optional
        ``K[0, 1]`` in pixels; None (default) makes a model without a skew parameter.
    cam_from_world : Pose, optional
        The extrinsics (identity when not given).

    Returns
    -------
    Camera

    Raises
    ------
    ValueError
        A focal length <= 0, a non-finite value, a wrong coefficient count
        or name, an unknown model, a principal point outside the image, or a
        missing ``fx`` (or ``cx, cy`` without an image size).
    TypeError
        An image size that is not two integers, a ``cam_from_world`` that is not a Pose.

    Examples
    --------
    >>> camera = create_camera("pinhole", fx=800.0, image_size=(1280, 720),
    ...                        distortion={"k1": -0.2, "k2": 0.05})
    >>> camera.model.param_names
    ('fx', 'fy', 'cx', 'cy', 'k1', 'k2', 'p1', 'p2')

    See docs/cameras.md, "create_camera".
    """
    size = _check_image_size(image_size)
    if cam_from_world is not None:
        _check_pose(cam_from_world)
        as_float_arrays(
            {
                "cam_from_world.rotation": (cam_from_world.rotation, None),
                "cam_from_world.translation": (cam_from_world.translation, None),
            }
        )
    if isinstance(model, CameraModel):
        given = [
            name
            for name, value in (
                ("fx", fx),
                ("fy", fy),
                ("cx", cx),
                ("cy", cy),
                ("distortion", distortion),
                ("skew", skew),
            )
            if value is not None
        ]
        if given:
            raise ValueError(
                f"{', '.join(given)} cannot be given with a CameraModel instance "
                f"(its params hold the intrinsics); got {type(model).__name__} and {given[0]}"
            )
        _check_model_values(model, size)
        return Camera(model, cam_from_world, size)
    if not isinstance(model, str):
        raise TypeError(f"model must be a model name or a CameraModel; got {type(model).__name__}")
    check_choice("model", model, tuple(sorted(MODELS)))
    cls = model_class(model)
    if fx is None:
        raise ValueError("fx must be given (the focal length in pixels); got None")
    if cx is None or cy is None:
        if size is None:
            missing = "cx" if cx is None else "cy"
            raise ValueError(
                f"{missing} must be given when image_size is None (there is no image "
                "centre to default to); got None"
            )
        cx = (size[0] - 1) / 2 if cx is None else cx
        cy = (size[1] - 1) / 2 if cy is None else cy
    fy = fx if fy is None else fy
    built = _build_model(cls, fx, fy, cx, cy, distortion, skew)
    _check_model_values(built, size)
    return Camera(built, cam_from_world, size)


def undistort_pixels(pixels: Any, camera: Camera | CameraModel, *, check_finite: bool = True):
    """Points on the normalized plane z = 1 whose projections are ``pixels``.

    Parameters
    ----------
    pixels : array_like, shape (..., N, 2)
        (x, y) pixel coordinates (pixel centres at integers); pixels outside
        the image are fine. The batch axes broadcast with the camera's.
    camera : Camera or CameraModel
        The camera whose lens to remove (its pose plays no part).
    check_finite : bool
        Refuse NaN and infinities in ``pixels``.

    Returns
    -------
    normalized : array, shape broadcast(camera.shape, pixels.shape[:-2]) + (N, 2)
        ``(x / z, y / z)`` of the camera-frame directions through the pixels;
        ``K @ [normalized, 1]`` are the pixels an undistorted camera with the
        same ``K`` would see.
    valid : array of bool, shape (..., N)
        False where the lens map cannot be inverted (past the fold of the
        distortion) and, for a fisheye, for directions 90 degrees or more from
        the axis (which do not meet the plane z = 1).

    Notes
    -----
    The pixels become distorted normalized coordinates through ``K^-1``
    (``yd = (v - cy) / fy``, ``xd = (u - cx - skew yd) / fx``), which the
    model's exact :meth:`CameraModel.undistort` inverts.

    Examples
    --------
    >>> import numpy as np
    >>> camera = create_camera(fx=500.0, image_size=(640, 480), distortion={"k1": -0.1})
    >>> normalized, valid = undistort_pixels(np.array([[319.5, 239.5], [569.5, 239.5]]), camera)
    >>> normalized.round(6), valid
    (array([[0.      , 0.      ],
           [0.513544, 0.      ]]), array([ True,  True]))
    >>> round(float(camera.model.project(np.array([[*normalized[1], 1.0]]))[0][0, 0]), 9)
    569.5
    """
    if isinstance(camera, Camera):
        model, shape = camera.model, camera.shape
    elif isinstance(camera, CameraModel):
        model, shape = camera, camera.shape
    else:
        raise TypeError(f"camera must be a Camera or a CameraModel; got {type(camera).__name__}")
    xp, (pixels, K), _ = as_float_arrays(
        {"pixels": (pixels, "(..., N, 2)"), "K": (model.K, None)}, check_finite=check_finite
    )
    _check_batch("pixels", tuple(pixels.shape[:-2]), shape)
    fx, skew, cx = K[..., None, 0, 0], K[..., None, 0, 1], K[..., None, 0, 2]
    fy, cy = K[..., None, 1, 1], K[..., None, 1, 2]
    yd = (pixels[..., 1] - cy) / fy
    xd = (pixels[..., 0] - cx - skew * yd) / fx
    distorted = xp.stack(xp.broadcast_arrays(xd, yd), axis=-1)
    return model.undistort(distorted, check_finite=False)


# Helpers ----------------------------------------------------------------------------------


def _check_pose(pose: Any) -> None:
    if not isinstance(pose, Pose):
        hint = " (use Pose.from_matrix for a 4x4 matrix)" if hasattr(pose, "shape") else ""
        raise TypeError(f"cam_from_world must be a Pose or None; got {type(pose).__name__}{hint}")
    frames = pose.frames
    if frames is not None and frames[0] == "world":
        raise ValueError(
            f"cam_from_world must map the world into the camera frame; got a pose named "
            f"{frames[0]}_from_{frames[1]} (pass its inverse)"
        )


def _check_image_size(value: Any, *, name: str = "image_size", required: bool = False):
    if value is None:
        if required:
            raise TypeError(f"{name} must be (width, height); got None")
        return None
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(f"{name} must be (width, height), two integers; got {value!r}")
    width, height = value
    for axis, size in (("width", width), ("height", height)):
        if isinstance(size, bool) or not isinstance(size, numbers.Integral):
            raise TypeError(
                f"{name} must be (width, height), two integers; got {axis} {size!r} "
                f"of type {type(size).__name__}"
            )
        if size <= 0:
            raise ValueError(f"{name} must be positive; got {axis} {int(size)}")
    return (int(width), int(height))


def _batch_shape(model_shape: tuple[int, ...], pose_shape: tuple[int, ...]) -> tuple[int, ...]:
    try:
        return tuple(np.broadcast_shapes(model_shape, pose_shape))
    except ValueError:
        raise ValueError(
            f"cam_from_world has batch shape {pose_shape} but model has batch shape "
            f"{model_shape}; they must broadcast"
        ) from None


def _check_batch(name: str, data_shape: tuple[int, ...], camera_shape: tuple[int, ...]) -> None:
    try:
        np.broadcast_shapes(data_shape, camera_shape)
    except ValueError:
        raise ValueError(
            f"{name} has batch shape {data_shape} but the camera has shape {camera_shape}; "
            "they must broadcast"
        ) from None


def _is_identity(pose: Pose) -> bool:
    rotation = _backend.to_numpy(pose.rotation)
    translation = _backend.to_numpy(pose.translation)
    return bool(np.array_equal(rotation, np.eye(3)) and not np.any(translation))


def _broadcast_model(model: CameraModel, shape: tuple[int, ...]) -> CameraModel:
    if model.shape == shape:
        return model
    xp = _backend.namespace(model.params)
    return model.with_params(xp.broadcast_to(model.params, shape + (model.num_params,)))


def _broadcast_pose(pose: Pose, shape: tuple[int, ...]) -> Pose:
    if pose.shape == shape:
        return pose
    xp = _backend.namespace(pose.translation)
    return Pose._trusted(
        xp.broadcast_to(pose.rotation, shape + (3, 3)),
        xp.broadcast_to(pose.translation, shape + (3,)),
        pose.frames,
    )


def _factors(factor: Any) -> tuple[float, float]:
    if isinstance(factor, numbers.Real):
        value = check_positive("factor", factor)
        return value, value
    values = tuple(factor) if hasattr(factor, "__len__") else ()
    if len(values) != 2:
        raise TypeError(f"factor must be a number or (sx, sy); got {factor!r}")
    return check_positive("factor[0]", values[0]), check_positive("factor[1]", values[1])


def _rounded(axis: str, value: float) -> int:
    size = math.floor(value + 0.5)
    if size < 1:
        raise ValueError(f"factor must leave at least one pixel; got {axis} {value:g}")
    return size


def _map_params(model: CameraModel, fn) -> CameraModel:
    """The model with every parameter column replaced by ``fn(name, column)``."""
    xp = _backend.namespace(model.params)
    params = model.params
    columns = [fn(name, params[..., i]) for i, name in enumerate(model.param_names)]
    return model.with_params(xp.stack(columns, axis=-1))


def _scale_model(model: CameraModel, sx: float, sy: float) -> CameraModel:
    def scale(name, value):
        if name in _SCALE_U:
            return value * sx
        if name in _SCALE_V:
            return value * sy
        if name == "cx":
            return (value + 0.5) * sx - 0.5
        if name == "cy":
            return (value + 0.5) * sy - 0.5
        return value

    return _map_params(model, scale)


def _opencv_vector(name: str, value: Any, size: int | None = None) -> np.ndarray:
    """OpenCV's (N,), (1, N) or (N, 1) vectors (None: empty) as a float64 (N,) array."""
    if value is None:
        return np.zeros(0)
    _, (array,), _ = as_float_arrays({name: (value, None)}, xp=_backend.numpy_xp)
    if array.ndim > 2 or (array.ndim == 2 and 1 not in array.shape):
        raise shape_error(name, "(N,), (1, N) or (N, 1)", array)
    array = array.reshape(-1)
    if size is not None and array.size != size:
        raise ValueError(f"{name} must have {size} values; got {array.size}")
    return array


def _distortion_vector(cls: type[CameraModel], distortion: Any):
    """The coefficients as (value, names) for ``cls``: an array (..., D), or from a mapping."""
    if cls is PinholeModel:
        names, counts = DISTORTION_NAMES, DISTORTION_COUNTS
    elif cls is KannalaBrandtModel:
        names, counts = ("k1", "k2", "k3", "k4"), (4,)
    else:
        names = tuple(n for n in cls.param_names_for() if n not in ("fx", "fy", "cx", "cy"))
        counts = (len(names),)
    if distortion is None:
        return np.zeros(counts[0]), counts
    if isinstance(distortion, Mapping):
        unknown = [key for key in distortion if key not in names]
        if unknown:
            raise ValueError(
                f"distortion must name coefficients of the {cls.name!r} model "
                f"({', '.join(names)}); got {unknown[0]!r}"
            )
        needed = max((names.index(key) + 1 for key in distortion), default=0)
        count = min(c for c in counts if c >= needed)
        xp, arrays, _ = as_float_arrays(
            {f"distortion[{key!r}]": (value, None) for key, value in distortion.items()}
        )
        values = dict(zip(distortion, arrays, strict=True))
        zero = (
            xp.zeros((), dtype=arrays[0].dtype, device=getattr(arrays[0], "device", None))
            if arrays
            else np.zeros(())
        )
        columns = [values.get(name, zero) for name in names[:count]]
        if not columns:
            return np.zeros(0), counts
        columns = xp.broadcast_arrays(*columns)
        return xp.stack(columns, axis=-1), counts
    return distortion, counts


def _listed(counts) -> str:
    """``(0, 4, 5)`` -> ``"0, 4 or 5"``."""
    words = [str(c) for c in counts]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _build_model(cls, fx, fy, cx, cy, distortion, skew) -> CameraModel:
    coefficients, counts = _distortion_vector(cls, distortion)
    arrays = {"fx": fx, "fy": fy, "cx": cx, "cy": cy}
    if skew is not None:
        arrays["skew"] = skew
    specs = {name: (value, None) for name, value in arrays.items()}
    specs["distortion"] = (coefficients, None)
    xp, values, _ = as_float_arrays(specs)
    values = dict(zip(specs, values, strict=True))
    coefficients = values.pop("distortion")
    if coefficients.ndim == 0:
        raise shape_error("distortion", f"(..., D) with D = {_listed(counts)}", "a scalar")
    count = coefficients.shape[-1]
    if count not in counts:
        expected = _listed(counts)
        raise ValueError(
            f"distortion must have {expected} coefficients for the {cls.name!r} model; got {count}"
        )
    for name in ("fx", "fy"):
        _check_positive_array(name, values[name])
    head = [values[name] for name in ("fx", "fy", "cx", "cy")]
    if skew is not None:
        head.append(values["skew"])
    batch = np.broadcast_shapes(*(tuple(v.shape) for v in head), tuple(coefficients.shape[:-1]))
    pieces = [xp.broadcast_to(v, batch)[..., None] for v in head]
    pieces.append(xp.broadcast_to(coefficients, batch + (count,)))
    params = xp.concat(pieces, axis=-1)
    if cls is PinholeModel:
        return PinholeModel(params, num_distortion=count, skew=skew is not None)
    return cls(params, skew=skew is not None)


def _first_bad(values: np.ndarray, bad: np.ndarray):
    """(value, " at index (i, ...)") of the first True of ``bad``, or None; scalars too."""
    if not bad.any():
        return None
    where = tuple(int(i) for i in np.argwhere(np.atleast_1d(bad))[0]) if bad.ndim else ()
    return values[where], f" at index {where}" if where else ""


def _check_positive_array(name: str, value) -> None:
    values = np.asarray(_backend.to_numpy(value))
    first = _first_bad(values, ~(values > 0))
    if first is not None:
        raise ValueError(f"{name} must be > 0; got {first[0]:g}{first[1]}")


def _check_model_values(model: CameraModel, size: tuple[int, int] | None) -> None:
    """Finite parameters, positive focal lengths, the principal point inside the image."""
    params = model.params
    as_float_arrays({"params": (params, None)}, check_finite=False)
    check_finite_params("", params, model.param_names)
    for name, index in (("fx", 0), ("fy", 1)):
        _check_positive_array(name, params[..., index])
    if size is None:
        return
    for name, index, extent in (("cx", 2, size[0]), ("cy", 3, size[1])):
        values = np.asarray(_backend.to_numpy(params[..., index]))
        first = _first_bad(values, (values < -0.5) | (values > extent - 0.5))
        if first is not None:
            axis = "width" if name == "cx" else "height"
            raise ValueError(
                f"{name} must lie in the image, [-0.5, {extent - 0.5:g}] for {axis} {extent}; "
                f"got {first[0]:g}{first[1]} (a camera whose principal point lies outside its "
                "image, e.g. a crop, can be built directly with Camera(model, ...))"
            )


def as_camera_list(
    name: str, cameras: Any, num_images: int | None = None, *, check_finite: bool = True
) -> list[Camera]:
    """The cameras of a multi-view call as a list of unbatched :class:`Camera`, one per image.

    ``cameras`` is a sequence of unbatched cameras or one camera batched over
    images (shape ``(num_images,)``). With ``num_images`` (the observations'
    image count), the number of cameras must match it. With ``check_finite``,
    a NaN or infinity is named by its element: ``cameras[1].fx must be
    finite; got nan``, ``cameras[2].cam_from_world.translation must be finite``.

    Examples
    --------
    >>> camera = create_camera(fx=500.0, image_size=(640, 480))
    >>> len(as_camera_list("cameras", [camera] * 3, num_images=3))
    3
    """
    if isinstance(cameras, Camera):
        if len(cameras.shape) != 1:
            raise ValueError(
                f"{name} must be a sequence of cameras or a camera batched over images, "
                f"shape (num_images,); got a camera of shape {cameras.shape}"
            )
        result = [cameras[i] for i in range(cameras.shape[0])]
    elif isinstance(cameras, str | bytes) or not hasattr(cameras, "__len__"):
        raise TypeError(f"{name} must be a sequence of Camera; got {type(cameras).__name__}")
    else:
        result = list(cameras)
        for i, camera in enumerate(result):
            if not isinstance(camera, Camera):
                raise TypeError(f"{name}[{i}] must be a Camera; got {type(camera).__name__}")
            if camera.shape != ():
                raise ValueError(
                    f"{name}[{i}] must be an unbatched camera; got one of shape {camera.shape}"
                )
    if num_images is not None and len(result) != num_images:
        raise ValueError(
            f"{name} must have one camera per image (num_images={num_images}); got {len(result)}"
        )
    if check_finite:
        for i, camera in enumerate(result):
            check_finite_camera(f"{name}[{i}]", camera)
    return result

"""Pinhole camera geometry of a corridor flight (plain numpy, float64, no Warp).

Frames
------
World (right-handed, the drone's flight frame, ROS REP 103 style):

* ``X`` along the corridor, from its entrance (``X = 0``) towards its end wall;
* ``Y`` across it, positive to the **left** when looking down ``+X``; the corridor's
  centre line is ``Y = 0``;
* ``Z`` up; the floor is ``Z = 0``.

Body (a :class:`Pose`): forward-left-up axes, rotated from the world by yaw about ``Z``,
then pitch about the new ``Y``, then roll about the new ``X`` (intrinsic Z-Y-X, as
``scipy.spatial.transform.Rotation.from_euler("ZYX", [yaw, pitch, roll])``). By the
right-hand rule: ``yaw > 0`` turns left, ``pitch > 0`` tilts the nose **down**,
``roll > 0`` lowers the right side. Angles are in radians.

Camera (OpenCV): ``x`` right, ``y`` down, ``z`` forward (the optical axis, along the body's
forward axis). Pixels: origin top-left, ``x`` right, ``y`` down, pixel centres at integer
coordinates, so the image spans ``[-0.5, w - 0.5] x [-0.5, h - 0.5]`` and the principal
point of a centred camera is ``((w - 1) / 2, (h - 1) / 2)``.

A world point ``X`` maps to camera coordinates ``R @ X + t`` with ``R = Pose.R`` (world to
camera) and ``t = -R @ C``, ``C`` the camera centre; its ideal pixel is
``K @ (R @ X + t)`` dehomogenised, and its observed pixel applies the radial distortion
``x_d = x_u (1 + k1 r^2 + k2 r^4)`` (OpenCV's model with ``p1 = p2 = k3 = 0``) on
normalised coordinates.

Lines are homogeneous ``(a, b, c)`` with ``a x + b y + c = 0`` and ``a^2 + b^2 = 1``, so
``a x + b y + c`` is the signed distance in pixels.

References
----------
The thesis, chapter 3 (the vanishing point of a corridor seen by the AR.Drone 2.0 front
camera) and chapter 5 (the camera angles ``pan = atan((vx - cx) / fx)``).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ._checks import MAX_POINT_PX as _MAX_POINT_PX  # noqa: E402

__all__ = [
    "ARDRONE2_HFOV_DEG",
    "CAM_FROM_BODY",
    "CORRIDOR_DIRECTION",
    "Camera",
    "Pose",
    "rotation_body_to_world",
    "line_through",
    "normalize_line",
    "intersect_lines",
    "dehomogenize",
    "point_line_distance",
    "camera_matrix",
    "FOCAL_RANGE_PX",
]

#: Horizontal field of view of the AR.Drone 2.0 front camera used by default, degrees.
ARDRONE2_HFOV_DEG = 92.0

#: Rotation taking body (forward, left, up) coordinates to OpenCV camera coordinates
#: (right, down, forward).
CAM_FROM_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
CAM_FROM_BODY.setflags(write=False)

#: The corridor's direction in the world frame.
CORRIDOR_DIRECTION = np.array([1.0, 0.0, 0.0])
CORRIDOR_DIRECTION.setflags(write=False)


def _real(value: Any, name: str) -> float:
    from ._checks import check_number  # (the one number check; an int beyond every float is named too)

    return check_number(value, name)


def _real_array(x: Any, name: str, want: str) -> np.ndarray:
    """``x`` as a float64 array of any shape, or a ValueError (ragged nesting) / TypeError
    (values that are not real numbers) naming ``name``; ``want`` says what was expected."""
    from ._checks import MAX_NESTING, nesting_depth

    if not isinstance(x, np.ndarray) and nesting_depth(x) > MAX_NESTING:  # (a sequence that holds itself)
        raise TypeError(f"`{name}` must be {want}; got a sequence nested more than {MAX_NESTING} deep {_short(x)}")
    try:
        a = np.asarray(x)
    except ValueError:  # ragged nesting
        raise ValueError(f"`{name}` must be {want}; got a ragged sequence {_short(x)}") from None
    if a.dtype.kind not in "iuf":
        what = want.removesuffix(" of real numbers")
        raise TypeError(f"`{name}` must be {what} of real numbers; got values of dtype {a.dtype} {_short(x)}")
    return a.astype(np.float64)


def _numbers(x: Any, name: str, want: str) -> np.ndarray:
    """``x`` as a finite float64 array, or a ValueError / TypeError naming ``name``."""
    if x is None or isinstance(x, (str, bytes, dict, set)):
        raise TypeError(f"`{name}` must be {want}; got {type(x).__name__} {_short(x)}")
    a = _real_array(x, name, want)
    if not np.isfinite(a).all():
        raise ValueError(f"`{name}` must hold finite values; got {_short(a.tolist())}")
    return a


def _pose(pose: Any) -> "Pose":
    """``pose``, checked to be a :class:`Pose` (its ``R`` and ``world_to_camera`` are read)."""
    if not isinstance(pose, Pose):
        raise TypeError(f"`pose` must be a vpaccel.Pose; got {type(pose).__name__} {_short(pose)}")
    return pose


def _vector(x: Any, name: str, n: int) -> np.ndarray:
    """A finite float64 ``n``-vector (any array of ``n`` numbers)."""
    a = _numbers(x, name, f"a {n}-vector").reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"`{name}` must be a {n}-vector; got shape {np.shape(x)}")
    return a


def _points(x: Any, name: str, dim: int) -> np.ndarray:
    a = _numbers(x, name, f"({dim},) or (N, {dim}) points")
    if a.ndim == 1 and a.shape[0] == dim:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"`{name}` must have shape ({dim},) or (N, {dim}); got shape {np.shape(x)}")
    return a


#: Focal lengths (and |skew|, |principal point|) accepted by :func:`camera_matrix`, pixels:
#: from a fisheye on a thumbnail to a long telephoto on an 8K sensor, with room on both sides.
FOCAL_RANGE_PX = (1e-3, 1e7)
#: The largest image side a Camera describes, pixels.
MAX_SIDE_PX = 10 ** 6
#: The largest distortion coefficient taken (real lenses: |k| of a few; OpenCV's rational
#: model tens): beyond it the polynomial is no lens.
MAX_DISTORTION = 1e3


def camera_matrix(camera: Any, name: str = "camera", *, required: bool = False) -> np.ndarray | None:
    """The checked 3x3 calibration matrix ``K`` (float64, a new array) of a ``camera=`` argument.

    Parameters
    ----------
    camera : None, Camera, object, array-like
        ``None`` (no intrinsics: returns None); a :class:`Camera` or any object with ``K``
        (an attribute or a method) or with ``fx, fy, cx, cy``; a 3x3 ``K``; ``(f, cx, cy)``;
        or ``(fx, fy, cx, cy)``, all in pixels.
    name : str
        The argument's name in error messages.
    required : bool
        None is refused (``TypeError``) instead of giving None.

    Returns
    -------
    (3, 3) float64 or None

    Raises
    ------
    TypeError
        Strings, mappings, sets, complex, boolean or non-numeric values.
    ValueError
        A wrong shape, NaN or infinite entries, a matrix that is not a calibration matrix
        (lower triangle not zero, last row not ``(0, 0, 1)``), focal lengths not in
        :data:`FOCAL_RANGE_PX`, or a principal point or skew beyond its upper end. Such a
        K is invertible with a bounded condition number, so no ``LinAlgError`` can follow.

    Examples
    --------
    >>> camera_matrix((500.0, 320.0, 180.0))[0]
    array([500.,   0., 320.])
    >>> camera_matrix("500,320,180")
    Traceback (most recent call last):
    ...
    TypeError: `camera` must be a Camera, a 3x3 K, (f, cx, cy) or (fx, fy, cx, cy) of real numbers; got str '500,320,180'
    """
    if camera is None:
        if required:
            raise TypeError(f"`{name}` must be a Camera, a 3x3 K, (f, cx, cy) or (fx, fy, cx, cy); got None")
        return None
    K = _as_k(_camera_values(camera, name), name)
    _check_k(K, name)
    return K


_CAMERA_FORMS = "a Camera, a 3x3 K, (f, cx, cy) or (fx, fy, cx, cy) of real numbers"


def _camera_values(camera: Any, name: str) -> np.ndarray:
    """The numbers of a camera argument as a float64 array (any shape), or a TypeError."""
    if hasattr(camera, "K"):
        camera = camera.K() if callable(camera.K) else camera.K
    elif all(hasattr(camera, k) for k in ("fx", "fy", "cx", "cy")):
        camera = [[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]]
    if isinstance(camera, (str, bytes, dict, set, frozenset)) or not hasattr(camera, "__len__") \
            and not isinstance(camera, np.ndarray):
        raise TypeError(f"`{name}` must be {_CAMERA_FORMS}; got {type(camera).__name__} {_short(camera)}")
    return _real_array(camera, name, _CAMERA_FORMS)


def _as_k(arr: np.ndarray, name: str) -> np.ndarray:
    if arr.shape == (3, 3):
        return arr.copy()
    if arr.shape == (3,):
        f, cx, cy = arr
        return np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]], np.float64)
    if arr.shape == (4,):
        fx, fy, cx, cy = arr
        return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)
    raise ValueError(f"`{name}` must be {_CAMERA_FORMS}; got shape {arr.shape}")


def _check_k(K: np.ndarray, name: str) -> None:
    if not np.isfinite(K).all():
        raise ValueError(f"`{name}` must hold finite values; got K = {_short(K.tolist())}")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(f"`{name}` must be a calibration matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                         f"(divide K by K[2, 2] if it is scaled); got K = {_short(K.tolist())}")
    lo, hi = FOCAL_RANGE_PX
    for label, v in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if not lo <= v <= hi:
            raise ValueError(f"`{name}` must have focal lengths in [{lo:g}, {hi:g}] px; got {label} = {v:g}")
    for label, v in (("skew", K[0, 1]), ("cx", K[0, 2]), ("cy", K[1, 2])):
        if abs(v) > hi:
            raise ValueError(f"`{name}` must have |{label}| <= {hi:g} px; got {v:g}")


def _short(x: Any, limit: int = 80) -> str:
    text = " ".join(repr(x).split())  # one line, whatever numpy's repr wraps
    return text if len(text) <= limit else text[: limit - 3] + "..."


def rotation_body_to_world(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)``: body (forward-left-up) to world, 3x3 float64."""
    yaw, pitch, roll = _real(yaw, "yaw"), _real(pitch, "pitch"), _real(roll, "roll")
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Pose:
    """Camera pose in the corridor's world frame (see the module notes for the frames).

    Parameters
    ----------
    x : float
        Distance along the corridor from its entrance, metres.
    y : float
        Lateral offset from the centre line, metres, positive to the left.
    z : float
        Height above the floor, metres.
    yaw, pitch, roll : float
        Radians; intrinsic Z-Y-X. ``yaw > 0`` looks left, ``pitch > 0`` looks down,
        ``roll > 0`` lowers the right side.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 1.0
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw", "pitch", "roll"):
            object.__setattr__(self, name, _real(getattr(self, name), name))

    @classmethod
    def from_degrees(cls, x=0.0, y=0.0, z=1.0, yaw=0.0, pitch=0.0, roll=0.0) -> "Pose":
        """A pose with its angles given in degrees."""
        return cls(x, y, z, math.radians(_real(yaw, "yaw")), math.radians(_real(pitch, "pitch")),
                   math.radians(_real(roll, "roll")))

    def replace(self, **changes) -> "Pose":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)

    @property
    def position(self) -> np.ndarray:
        """Camera centre ``C`` in the world, (3,) float64."""
        return np.array([self.x, self.y, self.z])

    @property
    def R_wb(self) -> np.ndarray:
        """Body to world rotation, 3x3."""
        return rotation_body_to_world(self.yaw, self.pitch, self.roll)

    @property
    def R(self) -> np.ndarray:
        """World to camera rotation (OpenCV camera axes), 3x3: ``X_cam = R @ (X - C)``."""
        return CAM_FROM_BODY @ self.R_wb.T

    @property
    def t(self) -> np.ndarray:
        """Translation of ``[R | t]``: ``-R @ C``."""
        return -self.R @ self.position

    @property
    def Rt(self) -> np.ndarray:
        """The 3x4 extrinsic matrix ``[R | t]``."""
        return np.hstack([self.R, self.t[:, None]])

    def world_to_camera(self, points: Any) -> np.ndarray:
        """World points (N, 3) to camera coordinates (N, 3)."""
        p = _points(points, "points", 3)
        return (p - self.position) @ self.R.T

    def camera_to_world(self, points: Any) -> np.ndarray:
        """Camera-frame points (N, 3) to world coordinates (N, 3)."""
        p = _points(points, "points", 3)
        return p @ self.R + self.position


@dataclass(frozen=True)
class Camera:
    """Intrinsics of a pinhole camera with optional radial distortion.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (pixel centres at integers: a centred camera has
        ``cx = (width - 1) / 2``).
    k1, k2 : float
        Radial distortion of OpenCV's model on normalised coordinates,
        ``x_d = x_u (1 + k1 r^2 + k2 r^4)``; ``dist`` gives OpenCV's 5-vector.

    Examples
    --------
    >>> cam = Camera.ardrone2(576, 324)
    >>> round(cam.hfov_deg, 6), cam.cx, cam.cy
    (92.0, 287.5, 161.5)
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TypeError(f"`{name}` must be an integer; got {type(v).__name__} {v!r}")
            if not 1 <= v <= MAX_SIDE_PX:
                raise ValueError(f"`{name}` must be in [1, {MAX_SIDE_PX}]; got {v}")
            object.__setattr__(self, name, int(v))
        for name in ("fx", "fy", "cx", "cy", "k1", "k2"):
            object.__setattr__(self, name, _real(getattr(self, name), name))
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0:
                raise ValueError(f"`{name}` must be > 0; got {getattr(self, name)}")
        for name in ("k1", "k2"):
            if abs(getattr(self, name)) > MAX_DISTORTION:
                raise ValueError(f"`{name}` must be within +-{MAX_DISTORTION:g}; got {getattr(self, name)}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float, *, k1: float = 0.0, k2: float = 0.0) -> "Camera":
        """Square pixels (``fx = fy``), centred principal point, horizontal FOV in degrees.

        The horizontal field of view spans the image's full width ``width`` pixels (from
        the left edge of pixel 0 to the right edge of the last pixel):
        ``fx = (width / 2) / tan(hfov / 2)``.
        """
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TypeError(f"`{name}` must be an integer; got {type(v).__name__} {v!r}")
            if not 1 <= v <= MAX_SIDE_PX:
                raise ValueError(f"`{name}` must be in [1, {MAX_SIDE_PX}]; got {v}")
        h = _real(hfov_deg, "hfov_deg")
        if not 1e-3 <= h < 180.0:  # (a smaller field of view's focal length exceeds FOCAL_RANGE_PX)
            raise ValueError(f"`hfov_deg` must be in [0.001, 180); got {h}")
        f = (width / 2.0) / math.tan(math.radians(h) / 2.0)
        return cls(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0, k1, k2)

    @classmethod
    def ardrone2(cls, width: int = 640, height: int | None = None, *, k1: float = 0.0, k2: float = 0.0) -> "Camera":
        """The AR.Drone 2.0 front camera: 92 degrees horizontal FOV, 16:9, any resolution.

        ``height`` defaults to ``round(width * 9 / 16)``. The thesis's code ran at 640x360
        (the 1280x720 sensor image resized); its GPU timings used 576x324.
        """
        if height is None:
            if isinstance(width, bool) or not isinstance(width, numbers.Integral):
                raise TypeError(f"`width` must be an integer; got {type(width).__name__} {width!r}")
            height = max(1, int(round(width * 9 / 16)))
        return cls.from_hfov(width, height, ARDRONE2_HFOV_DEG, k1=k1, k2=k2)

    def resized(self, width: int, height: int) -> "Camera":
        """The same camera imaging at another resolution (pixel-centre aware scaling)."""
        from ._checks import check_int

        width, height = (check_int(width, "width", lo=1, hi=MAX_SIDE_PX),
                         check_int(height, "height", lo=1, hi=MAX_SIDE_PX))
        sx, sy = width / self.width, height / self.height
        return Camera(int(width), int(height), self.fx * sx, self.fy * sy,
                      (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, self.k1, self.k2)

    # ------------------------------------------------------------------ properties
    @property
    def K(self) -> np.ndarray:
        """The 3x3 calibration matrix, float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """OpenCV distortion coefficients ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``, OpenCV's order."""
        return (self.width, self.height)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, numpy's order."""
        return (self.height, self.width)

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.fx))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fy))

    @property
    def distorted(self) -> bool:
        return self.k1 != 0.0 or self.k2 != 0.0

    # ------------------------------------------------------------------ distortion
    def distort(self, pixels: Any) -> np.ndarray:
        """Ideal (pinhole) pixel coordinates (N, 2) to observed (distorted) ones.

        Pixels so far out (around 1e75 radii) that ``r^5`` overflows come back unchanged:
        the lens model means nothing there, and a finite answer keeps a far VP usable.
        """
        p = _points(pixels, "pixels", 2)
        if not self.distorted:
            return p.copy()
        x = (p[:, 0] - self.cx) / self.fx
        y = (p[:, 1] - self.cy) / self.fy
        with np.errstate(over="ignore", invalid="ignore"):  # far pixels: handled below
            r2 = x * x + y * y
            s = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
            out = np.stack([x * s * self.fx + self.cx, y * s * self.fy + self.cy], axis=1)
        far = ~np.isfinite(out).all(axis=1)  # r^5 overflows: the model means nothing that far out
        out[far] = p[far]
        return out

    def fold_radius(self) -> float:
        """The normalised ideal radius where the distortion folds back (``inf`` if never).

        ``r_d = r (1 + k1 r^2 + k2 r^4)`` grows with ``r`` up to the first positive root of
        ``1 + 3 k1 r^2 + 5 k2 r^4``; beyond it, larger ideal radii look nearer the centre
        (a strong barrel lens's mirror image). Observed radii above ``r_d`` at the fold have
        no ideal point.
        """
        a, b = 5.0 * self.k2, 3.0 * self.k1  # 1 + b u + a u^2 = 0 in u = r^2
        if a == 0.0:
            roots = [-1.0 / b] if b < 0 else []
        else:
            disc = b * b - 4.0 * a
            roots = [] if disc < 0 else [(-b - s * math.sqrt(disc)) / (2.0 * a) for s in (1.0, -1.0)]
        roots = [u for u in roots if u > 0]
        return math.sqrt(min(roots)) if roots else math.inf

    def undistort(self, pixels: Any, *, iterations: int = 20) -> np.ndarray:
        """Observed pixel coordinates (N, 2) to ideal ones: Newton's method on the radius.

        The renderer uses the same inversion per sample (``kernels/render.py``). Pixels so
        far out that the polynomial overflows (as :meth:`distort`) come back unchanged.
        Pixels beyond the fold of the distortion (observed radii over the one at
        :meth:`fold_radius`: a strong barrel lens maps no ideal point there) come back as
        NaN.
        """
        from ._checks import check_int

        iterations = check_int(iterations, "iterations", lo=0, hi=1000)
        p = _points(pixels, "pixels", 2)
        if not self.distorted:
            return p.copy()
        xd = (p[:, 0] - self.cx) / self.fx
        yd = (p[:, 1] - self.cy) / self.fy
        rd = np.hypot(xd, yd)
        r = rd.copy()
        fold = self.fold_radius()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # far pixels: handled below
            for _ in range(iterations):
                r2 = r * r
                f = r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2) - rd
                df = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2
                r = r - f / df
                if fold < math.inf:  # stay on the branch that the observed radii come from
                    r = np.clip(r, 0.0, fold)
            scale = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
            out = np.stack([xd * scale * self.fx + self.cx, yd * scale * self.fy + self.cy], axis=1)
        if fold < math.inf:
            f2 = fold * fold
            out[~(rd <= fold * (1.0 + self.k1 * f2 + self.k2 * f2 * f2))] = np.nan  # no ideal point
            return out
        far = ~np.isfinite(out).all(axis=1)  # as in distort: far points pass unchanged
        out[far] = p[far]
        return out

    # ------------------------------------------------------------------ projection
    def project(self, points: Any, pose: Pose, *, distort: bool = True) -> np.ndarray:
        """World points (N, 3) to pixels (N, 2); points not in front of the camera give NaN.

        ``distort=False`` gives ideal pinhole pixels (``K [R | t] X`` dehomogenised).
        """
        pc = _pose(pose).world_to_camera(points)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = pc[:, 0] / pc[:, 2]
            y = pc[:, 1] / pc[:, 2]
        bad = ~(pc[:, 2] > 0)
        x[bad] = np.nan
        y[bad] = np.nan
        uv = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=1)
        return self.distort(uv) if distort and self.distorted else uv

    def project_h(self, points: Any, pose: Pose) -> np.ndarray:
        """Homogeneous ideal image points ``K [R | t] X`` (N, 3), not dehomogenised."""
        return _pose(pose).world_to_camera(points) @ self.K.T

    def vanishing_point_h(self, direction: Any, pose: Pose) -> np.ndarray:
        """Homogeneous vanishing point ``K R d`` of a world direction, (3,) float64.

        Its third coordinate is positive when ``d`` points in front of the camera, negative
        when behind (the image point is the same for ``d`` and ``-d``) and zero when ``d``
        is parallel to the image plane (a point at infinity of the image).
        """
        d = _vector(direction, "direction", 3)
        if not np.any(d):
            raise ValueError(f"`direction` must be a finite non-zero 3-vector; got {direction!r}")
        return self.K @ (_pose(pose).R @ d)

    def vanishing_point(self, direction: Any = CORRIDOR_DIRECTION, pose: Pose | None = None) -> np.ndarray:
        """Ideal pixel (x, y) of a direction's vanishing point; ``(inf, inf)``-like if at infinity.

        See :func:`dehomogenize` for the point-at-infinity case. The default direction is
        the corridor's (``+X``).
        """
        if pose is None:
            raise TypeError("`pose` is required")
        return dehomogenize(self.vanishing_point_h(direction, pose))

    def image_line(self, point: Any, direction: Any, pose: Pose) -> np.ndarray:
        """Ideal image line ``(a, b, c)`` of the 3-D line ``point + s * direction``.

        It is ``x0 x v`` with ``x0 = K [R | t] point`` and ``v = K R direction`` (the line's
        vanishing point), exact for any camera pose that is not on the 3-D line itself, even
        when ``point`` is behind the camera. Normalised as :func:`normalize_line`.
        """
        x0 = self.project_h(point, pose)[0]
        v = self.vanishing_point_h(direction, pose)
        return normalize_line(np.cross(x0, v))

    def pixel_rays(self, pixels: Any, pose: Pose) -> np.ndarray:
        """Unit world directions of the rays through observed pixels (N, 2) -> (N, 3)."""
        p = self.undistort(pixels) if self.distorted else _points(pixels, "pixels", 2)
        d = np.stack([(p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy, np.ones(len(p))], axis=1)
        d = d @ _pose(pose).R  # R^T d: camera -> world
        return d / np.linalg.norm(d, axis=1, keepdims=True)


# ---------------------------------------------------------------------- lines and points


def normalize_line(line: Any) -> np.ndarray:
    """Scale a homogeneous line so that ``a^2 + b^2 = 1`` and its sign is canonical.

    The sign makes ``a > 0`` (or ``b > 0`` when ``a == 0``); it flips only for lines
    through horizontal, which corridor boundaries seldom are. Raises ``ValueError`` for
    the line at infinity (``a = b = 0``).
    """
    l = _vector(line, "line", 3)
    m = max(abs(l[0]), abs(l[1]))
    if not m > 0:
        raise ValueError(f"`line` must have (a, b) != (0, 0); got {l!r}")
    if not abs(l[2]) / _MAX_POINT_PX <= m:  # (its normalised c would overflow: no image point is near it)
        raise ValueError(f"`line` must lie within {_MAX_POINT_PX:g} px of the origin; got {l!r}")
    if not 1e-150 < m < 1e150:  # (scaled first: (a, b) of 1e200 or 5e-324 normalise without over- or underflow)
        l = l / m
    l = l / math.hypot(l[0], l[1])
    if l[0] < 0 or (l[0] == 0 and l[1] < 0):
        l = -l
    return l


def line_through(p: Any, q: Any) -> np.ndarray:
    """The normalised line ``(a, b, c)`` through two image points (x, y)."""
    pp, qq = _vector(p, "p", 2), _vector(q, "q", 2)
    for name, v in (("p", pp), ("q", qq)):
        if np.abs(v).max() > _MAX_POINT_PX:  # (the cross product would overflow)
            raise ValueError(f"`{name}` must be within {_MAX_POINT_PX:g} px; got {v.tolist()}")
    if np.allclose(pp, qq, rtol=0, atol=0):
        raise ValueError(f"`p` and `q` must differ; both are {pp!r}")
    return normalize_line(np.cross([pp[0], pp[1], 1.0], [qq[0], qq[1], 1.0]))


def intersect_lines(l1: Any, l2: Any) -> np.ndarray:
    """Homogeneous intersection ``l1 x l2`` of two lines, (3,); see :func:`dehomogenize`.
    Lines with entries over 1e150 are scaled first (a homogeneous line's scale is free),
    so that the product cannot overflow."""
    a, b = _vector(l1, "l1", 3), _vector(l2, "l2", 3)
    a, b = (v / np.abs(v).max() if np.abs(v).max() > 1e150 else v for v in (a, b))
    return np.cross(a, b)


def dehomogenize(h: Any) -> np.ndarray:
    """``(x / w, y / w)`` of a homogeneous image point; a point at infinity (``w == 0``)
    gives ``inf`` with the sign of its direction (``nan`` for a zero component), as does a
    point whose coordinates are beyond every float."""
    h = _vector(h, "h", 3)
    if h[2] != 0.0:
        with np.errstate(over="ignore"):  # (beyond every float: at infinity, as w == 0)
            return h[:2] / h[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(h[:2] == 0.0, np.nan, np.sign(h[:2]) * np.inf)


def point_line_distance(points: Any, line: Any) -> np.ndarray:
    """Signed distances (N,) of points (N, 2) from a line (normalised inside)."""
    p = _points(points, "points", 2)
    if p.size and np.abs(p).max() > _MAX_POINT_PX:
        raise ValueError(f"`points` must be within {_MAX_POINT_PX:g} px")
    l = normalize_line(line)
    return p[:, 0] * l[0] + p[:, 1] * l[1] + l[2]

"""Readers for vanishing-point data sets: the York Urban Database (YUD).

Nothing here ships data: every reader takes the folder as an argument (for the project,
``../shared/data/yud-train``, the 51 training images). ``scipy`` is needed only to read
YUD's ``.mat`` files and is imported when a reader runs.

YUD (Denis, Elder and Estrada, ECCV 2008): per image ``<ID>/<ID>.jpg`` (640x480) and
``<ID>/<ID>GroundTruthVP_CamParams.mat`` whose ``vp`` columns are unit 3-D directions of
the three Manhattan vanishing points in camera coordinates with Y up; the folder's
``cameraParameters.mat`` holds ``focal`` (mm), ``pixelSize`` (mm) and ``pp`` (MATLAB's
1-based pixels). The pixel of direction ``d`` is ``K diag(1, -1, 1) d``.

Conventions: pixel coordinates, origin top-left, x right, y down, pixel centres at
integers (so the principal point is ``pp - 1``). Directions returned here are in the
image's camera frame (x right, y down, z forward), i.e. ``diag(1, -1, 1)`` applied.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import describe, real_array

__all__ = [
    "YUD_CORRIDORS",
    "YudImage",
    "yud_images",
    "yud_camera",
    "angular_error_deg",
]

#: Indoor, corridor-like photos of the training split (checked by eye; the data's README).
YUD_CORRIDORS = ("P1040788", "P1040801", "P1040811", "P1040826", "P1040853", "P1080033", "P1080092")

_FLIP = np.diag([1.0, -1.0, 1.0])


def _loadmat(path: str) -> dict:
    try:
        from scipy.io import loadmat
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("reading YUD's .mat files needs scipy: `pip install scipy`") from None
    try:
        return loadmat(path)
    except Exception as exc:  # (scipy's MatReadError, a cut file's ValueError, ...)
        raise ValueError(f"{path!r} is not a readable .mat file ({type(exc).__name__}: {exc})") from None


def _mat_field(m: dict, key: str, path: str, n: int) -> np.ndarray:
    """The first ``n`` values of field ``key`` of a loaded .mat file, finite reals."""
    if key not in m:
        raise ValueError(f"{path!r} has no field {key!r}")
    try:
        v = np.asarray(m[key])
        if np.iscomplexobj(v):
            raise TypeError
        v = v.astype(np.float64).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{path!r}: field {key!r} must hold real numbers; got {describe(m[key])}") from None
    if v.size < n or not np.isfinite(v[:n]).all():
        raise ValueError(f"{path!r}: field {key!r} must hold {n} finite values; got {v[:8].tolist()}")
    return v[:n]


@dataclass(frozen=True)
class YudImage:
    """One YUD image with its ground truth.

    Attributes
    ----------
    id : str
    path : str
        The JPEG.
    K : (3, 3) float64
        Intrinsics in 0-based pixels.
    directions : (3, 3) float64
        Columns: the three VP directions in the image's camera frame (y down), unit.
    vps_h : (3, 3) float64
        Columns: the VPs as homogeneous pixels ``K @ directions`` (unit columns).
    forward : int
        The column nearest the optical axis (largest |z|): a corridor detector's target.
    corridor : bool
        Listed in :data:`YUD_CORRIDORS`.
    """

    id: str
    path: str
    K: np.ndarray
    directions: np.ndarray
    vps_h: np.ndarray
    forward: int
    corridor: bool

    @property
    def forward_direction(self) -> np.ndarray:
        return self.directions[:, self.forward]

    @property
    def forward_vp(self) -> tuple | None:
        """The forward VP in pixels (None if at infinity, which YUD's forward one never is)."""
        X, Y, W = self.vps_h[:, self.forward]
        if abs(W) < 1e-12:
            return None
        return (float(X / W), float(Y / W))

    def load(self):
        """The image, BGR uint8 (``cv2.imread``)."""
        import cv2

        img = cv2.imread(self.path, cv2.IMREAD_COLOR)
        if img is None:
            raise OSError(f"cannot read image {self.path!r}")
        return img

    def error_deg(self, vp: Any) -> float:
        """Angular error in degrees of an estimate against the forward VP; ``inf`` for None."""
        if vp is None:
            return math.inf
        return angular_error_deg(vp, self.forward_direction, self.K)


def yud_camera(root: str) -> np.ndarray:
    """K from ``cameraParameters.mat`` in ``root``, principal point made 0-based.

    Raises ``TypeError`` for a ``root`` that is not a path, ``FileNotFoundError`` where
    the file is missing.
    """
    if not isinstance(root, (str, os.PathLike)):
        raise TypeError(f"`root` must be a path; got {describe(root)}")
    p = os.path.join(os.fspath(root), "cameraParameters.mat")
    if not os.path.isfile(p):
        raise FileNotFoundError(f"`root` must be a YUD folder with cameraParameters.mat; not found in {root!r}")
    from .camera import camera_matrix  # the one check of calibration matrices

    m = _loadmat(p)
    focal, pixel = _mat_field(m, "focal", p, 1)[0], _mat_field(m, "pixelSize", p, 1)[0]
    if not pixel > 0:
        raise ValueError(f"{p!r}: `pixelSize` must be > 0; got {pixel}")
    ppx, ppy = (float(t) - 1.0 for t in _mat_field(m, "pp", p, 2))
    K = np.array([[focal / pixel, 0.0, ppx], [0.0, focal / pixel, ppy], [0.0, 0.0, 1.0]])
    return camera_matrix(K, f"{p!r}: the camera", required=True)  # (the one check of calibration matrices)


def yud_images(root: str, *, ids: Any = None) -> list:
    """The images of a YUD folder with their ground truth, sorted by id.

    Parameters
    ----------
    root : str
        A folder of ``<ID>/`` subfolders and ``cameraParameters.mat``.
    ids : iterable of str, optional
        Only these; default all subfolders holding a ground-truth file.

    Returns
    -------
    list of YudImage

    Raises
    ------
    TypeError
        ``root`` is not a path, or ``ids`` not an iterable of str.
    FileNotFoundError
        ``root`` is not a folder, or has no ``cameraParameters.mat``.
    ValueError
        A .mat file that cannot be read, lacks a field or holds values that are no camera
        or no directions (the file is named).
    """
    if not isinstance(root, (str, os.PathLike)):
        raise TypeError(f"`root` must be a path; got {describe(root)}")
    if ids is not None:
        if isinstance(ids, (str, bytes, np.ndarray)) or not hasattr(ids, "__iter__"):
            raise TypeError(f"`ids` must be an iterable of str (image ids) or None; got {describe(ids)}")
        ids = list(ids)
        if not all(isinstance(i, str) for i in ids):
            raise TypeError(f"`ids` must hold str image ids; got {describe(ids)}")
    root = os.fspath(root)
    if not os.path.isdir(root):
        raise FileNotFoundError(f"`root` must be a YUD folder; {root!r} is not a directory")
    K = yud_camera(root)
    names = sorted(d for d in os.listdir(root) if os.path.isfile(os.path.join(root, d, f"{d}GroundTruthVP_CamParams.mat")))
    if ids is not None:
        want = set(ids)
        names = [d for d in names if d in want]
    out = []
    for d in names:
        path = os.path.join(root, d, f"{d}GroundTruthVP_CamParams.mat")
        m = _loadmat(path)
        vp = _mat_field(m, "vp", path, 9)
        if np.asarray(m["vp"]).shape != (3, 3):
            raise ValueError(f"{path!r}: field 'vp' must be 3x3 (three directions); got {np.asarray(m['vp']).shape}")
        dirs = _FLIP @ vp.reshape(3, 3)
        mx = np.abs(dirs).max(axis=0)
        if not (mx > 0).all():
            raise ValueError(f"{path!r}: field 'vp' must hold three non-zero directions; got {vp.tolist()}")
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(dirs, axis=0)
        if not np.isfinite(norms).all():  # (entries near 1e308: scaled first)
            dirs = dirs / mx
            norms = np.linalg.norm(dirs, axis=0)
        dirs = dirs / norms
        vh = K @ dirs
        vh = vh / np.linalg.norm(vh, axis=0)
        fwd = int(np.argmax(np.abs(dirs[2])))
        out.append(YudImage(d, os.path.join(root, d, f"{d}.jpg"), K, dirs, vh, fwd, d in YUD_CORRIDORS))
    return out


def angular_error_deg(vp: Any, direction: Any, K: Any) -> float:
    """Angle in degrees between ``K^-1 [u, v, 1]`` and a direction, sign ignored.

    ``vp`` is a pixel pair or a homogeneous triple (a VP at infinity); ``direction`` is in
    the image's camera frame (y down).
    """
    from .camera import camera_matrix  # the one check of calibration matrices

    p = real_array(vp, "vp", shape=((2,), (3,)), what="a pixel pair (u, v) or a homogeneous triple")
    if p.size == 3 and not np.any(p):
        raise ValueError("`vp` must not be (0, 0, 0)")
    p = np.append(p, 1.0) if p.size == 2 else p
    d = np.linalg.solve(camera_matrix(K, "K", required=True), p / np.abs(p).max())  # (the scale is free: no overflow)
    g = real_array(direction, "direction", shape=((3,),))
    if not np.any(g):
        raise ValueError("`direction` must not be (0, 0, 0)")
    g = g / np.abs(g).max()
    c = abs(float(d @ g)) / (float(np.linalg.norm(d)) * float(np.linalg.norm(g)))
    return math.degrees(math.acos(min(1.0, c)))

"""Vanishing-point detection: ``Detector`` (one frame shape, one device) and ``detect()``.

>>> import numpy as np, vpaccel
>>> frame = np.zeros((90, 160, 3), np.uint8)     # nothing to see
>>> vpaccel.detect(frame, backend="reference").vp is None
True
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _weights
from ._checks import check_choice, check_image
from .confidence import calibrate
from .devices import DeviceError, init, is_warp_array, resolve_device
from .stages import PRESETS, STAGES, Preset, State, _hough_buffers

__all__ = ["Detection", "Detector", "detect", "BACKENDS"]

BACKENDS = ("auto", "warp", "reference")


@dataclass(frozen=True)
class Detection:
    """What ``detect`` found in one frame (host numpy, input-image pixels).

    Attributes
    ----------
    vp : (float, float) or None
        The vanishing point; None when there is none or it lies at infinity.
    lines : (N, 3) float64
        Image lines ``a x + b y + c = 0`` with ``a^2 + b^2 = 1``. With a preset that
        fits segments (the default) these are the segments' lines.
    votes : (N,) int64
        Hough votes of each line, or the segment's edge-point count for segment presets.
    inliers : (N,) bool
        The lines that support ``vp``.
    confidence : float
        The probability that ``vp`` is within 3 px of the true VP at the working size
        (calibrated on renders; :mod:`vpaccel.confidence`); 0 without a VP.
    vp_h : (3,) float64 or None
        The VP in homogeneous coordinates (kept when it is at infinity).
    sigma_px : float or None
        One-sigma uncertainty of ``vp`` along its worst axis, input pixels (calibrated).
    preset, backend, device : str
        How it was computed.
    timings : dict
        Milliseconds per stage (only with ``profile=True``).
    segments : Segments or None
        The fitted segments (endpoints, lengths, residuals) for segment presets.
    """

    vp: tuple | None
    lines: np.ndarray
    votes: np.ndarray
    inliers: np.ndarray
    confidence: float
    vp_h: np.ndarray | None = None
    sigma_px: float | None = None
    preset: str = "default"
    backend: str = "reference"
    device: str = "cpu"
    timings: dict = field(default_factory=dict)
    segments: Any = None


def _camera_k(camera: Any) -> np.ndarray | None:
    """A 3x3 K from a K matrix, an object with ``K``, or (f, cx, cy) / (fx, fy, cx, cy)."""
    if camera is None:
        return None
    if hasattr(camera, "K"):
        camera = camera.K
    arr = np.asarray(camera, dtype=np.float64)
    if arr.shape == (3, 3):
        K = arr
    elif arr.shape == (3,):
        f, cx, cy = arr
        K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]], np.float64)
    elif arr.shape == (4,):
        fx, fy, cx, cy = arr
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)
    else:
        raise ValueError(f"`camera` must be a 3x3 K, (f, cx, cy) or (fx, fy, cx, cy); got shape {arr.shape}")
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError("`camera` must have finite values and positive focal lengths")
    return K


def _work_shape(h: int, w: int, p: Preset) -> tuple[int, int]:
    if p.work_width is not None:
        if w <= p.work_width:
            return h, w
        ww = p.work_width
    else:
        ww = max(1, int(round(w * p.r)))
    return max(1, int(round(h * ww / w))), ww


class Detector:
    """Detects the vanishing point in frames of one shape on one device.

    Parameters
    ----------
    shape : (H, W) or (H, W, C)
        Frame shape (C 3 for BGR, absent for gray), uint8 frames.
    device : None, "cpu", "cuda" or "cuda:N"
        Where the Warp backend runs (default: CUDA if present, else CPU).
    preset : {"default", "thesis"} or a :class:`vpaccel.stages.Preset`
    backend : {"auto", "warp", "reference"}
        ``"warp"``: the Warp kernels on ``device``. ``"reference"``: the OpenCV/numpy twins
        on the CPU. ``"auto"``: Warp on CUDA, the reference on a CPU-only device, since
        Warp's CPU backend runs each launch on one core and is far slower than OpenCV.
    camera : optional intrinsics (3x3 K, or (f, cx, cy) / (fx, fy, cx, cy)) in input pixels;
        the VP search then knows the optical axis (the forward direction).

    Notes
    -----
    The Warp backend allocates its buffers once, here, and then allocates no device memory
    per frame: the edge-point list holds a quarter of the working pixels (a frame with more
    edge pixels grows it to every pixel, once, and is redone), the accumulators, the
    candidate-peak tables and the segment tables are sized for the preset's ``max_lines``.
    Only the small count, peak and segment tables come back to the host (roadmap: one CUDA
    graph per frame).
    """

    def __init__(self, shape, *, device: Any = None, preset: Any = "default", backend: str = "auto",
                 camera: Any = None):
        if not isinstance(shape, (tuple, list)) or len(shape) not in (2, 3):
            raise TypeError(f"`shape` must be (H, W) or (H, W, C); got {shape!r}")
        shape = tuple(int(s) for s in shape)
        if min(shape[:2]) < 1 or (len(shape) == 3 and shape[2] not in (3, 4)):
            raise ValueError(f"`shape` must be (H, W) or (H, W, 3|4) with H, W >= 1; got {shape}")
        if isinstance(preset, str):
            preset = PRESETS[check_choice(preset, "preset", tuple(PRESETS))]
        elif not isinstance(preset, Preset):
            raise TypeError(f"`preset` must be one of {tuple(PRESETS)} or a Preset; got {type(preset).__name__}")
        backend = check_choice(backend, "backend", BACKENDS)
        self.shape = shape
        self.preset = preset
        self.K = _camera_k(camera)
        self.work_shape = _work_shape(shape[0], shape[1], preset)
        if backend == "reference":
            if device is not None and str(device) != "cpu":
                raise DeviceError(f"`backend`='reference' runs on the CPU; got `device`={device!r}")
            self.device = None
        else:
            self.device = resolve_device(device)
            if backend == "auto":
                backend = "warp" if self.device.is_cuda else "reference"
        self.backend = backend
        self._buffers = self._allocate() if backend == "warp" else {}
        self._lock = threading.Lock()

    # -- buffers ------------------------------------------------------------------------

    def _allocate(self) -> dict:
        wp = init()
        dev = self.device
        h, w = self.work_shape
        p = self.preset
        b: dict = {}
        c = self.shape[2] if len(self.shape) == 3 else 0
        b["frame"] = wp.empty(self.shape, dtype=wp.uint8, device=dev)
        if (h, w) != self.shape[:2]:
            b["small"] = wp.empty((h, w, c) if c else (h, w), dtype=wp.uint8, device=dev)
        for name in ("gray", "median", "denoised", "edges"):
            b[name] = wp.empty((h, w), dtype=wp.uint8, device=dev)
        b["tmp_i32"] = wp.empty((h, w), dtype=wp.int32, device=dev)
        for name in ("tmp_f32", "gx", "gy"):
            b[name] = wp.empty((h, w), dtype=wp.float32, device=dev)
        b["amax"] = wp.zeros(1, dtype=wp.float32, device=dev)
        b["gauss_q8"] = wp.array(_weights.gaussian_kernel_q8(max(p.gauss_ksize, 1)), dtype=wp.int32, device=dev)
        kx, ky = _weights.sobel_kernels(1, 0, 3)
        b["sobel_d"] = wp.array(kx.astype(np.float32), dtype=wp.float32, device=dev)
        b["sobel_s"] = wp.array(ky.astype(np.float32), dtype=wp.float32, device=dev)
        b.update(_hough_buffers(wp, dev, (h, w), p))  # points, accumulators, peak and segment tables
        return b

    # -- running ------------------------------------------------------------------------

    def _check_frame(self, frame: Any) -> None:
        info = check_image(frame, "frame", dtypes=(np.uint8,), channels=(1, 3, 4))
        if info.shape != self.shape:
            raise ValueError(f"`frame` must have this detector's shape {self.shape}; got {info.shape}")

    def run(self, frame: Any, *, upto: str | None = None, profile: bool = False) -> State:
        """Run the stages on ``frame`` (up to and including ``upto``); return the state.

        The state's ``data`` holds every stage's product (Warp arrays on the Warp backend).
        """
        self._check_frame(frame)
        st = State(self.preset, frame, self.work_shape, camera=self.K, device=self.device, buffers=self._buffers)
        warp = self.backend == "warp"
        if warp:
            buf = self._buffers["frame"]
            if is_warp_array(frame):
                if frame.device != self.device:
                    raise DeviceError(f"`frame` lives on {frame.device.alias} but the detector on {self.device.alias}")
                init().copy(buf, frame)
            else:
                buf.assign(frame)
        timings = st.data.setdefault("_timings", {})
        for s in STAGES:
            t0 = time.perf_counter()
            (s.warp if warp else s.reference)(st)
            if profile:
                if warp:
                    init().synchronize_device(self.device)
                timings[s.name] = (time.perf_counter() - t0) * 1e3
            if s.name == upto:
                break
        return st

    def detect(self, frame: Any, *, profile: bool = False) -> Detection:
        """Find the vanishing point in ``frame`` (uint8, this detector's shape)."""
        with self._lock:  # the buffers serve one frame at a time
            st = self.run(frame, profile=profile)
        est = st.data["vp"]
        lines = st.data["lines"]
        det = Detection(
            vp=est.vp, lines=lines.lines, votes=np.asarray(lines.votes, np.int64), inliers=est.inliers,
            confidence=float(est.confidence), vp_h=est.vp_h, sigma_px=est.sigma_px, preset=self.preset.name,
            backend=self.backend, device=self.device.alias if self.device is not None else "cpu",
            timings=dict(st.data["_timings"]), segments=st.data.get("segments"),
        )
        # confidence: P(VP within 3 working px), the same meaning for every preset (vpaccel.confidence)
        return calibrate(det, work_scale=self.work_shape[1] / self.shape[1], thesis=self.preset.vp == "thesis")

    __call__ = detect


_cache: OrderedDict = OrderedDict()
_cache_lock = threading.Lock()


def detect(image: Any, *, device: Any = None, preset: Any = "default", camera: Any = None,
           backend: str = "auto") -> Detection:
    """Find the vanishing point of a frame; a cached :class:`Detector` per shape and settings.

    Parameters
    ----------
    image : (H, W, 3) BGR or (H, W) gray uint8 array, numpy or Warp
    device : None, "cpu", "cuda" or "cuda:N"
    preset : {"default", "thesis"}
    camera : optional intrinsics (3x3 K, or (f, cx, cy) / (fx, fy, cx, cy))
    backend : {"auto", "warp", "reference"}; see :class:`Detector`

    Returns
    -------
    Detection
    """
    info = check_image(image, "image", dtypes=(np.uint8,), channels=(1, 3, 4))
    if device is None and is_warp_array(image):
        device = image.device
    K = _camera_k(camera)
    key = (info.shape, str(device), preset if isinstance(preset, str) else id(preset), backend,
           None if K is None else K.tobytes())
    with _cache_lock:
        det = _cache.get(key)
        if det is None:
            det = Detector(info.shape, device=device, preset=preset, backend=backend, camera=K)
            _cache[key] = det
            while len(_cache) > 8:
                _cache.popitem(last=False)
        else:
            _cache.move_to_end(key)
    return det.detect(image)

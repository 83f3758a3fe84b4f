"""Vanishing-point detection: ``Detector`` (one frame shape, one device) and ``detect()``.

>>> import numpy as np, vpaccel
>>> frame = np.zeros((90, 160, 3), np.uint8)     # nothing to see
>>> vpaccel.detect(frame, backend="reference").vp is None
True
"""

from __future__ import annotations

import os
import threading
import time
import warnings
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import CHANNEL_ORDERS, _np_dtype_of, check_choice, check_flag, check_int, describe, prepare_frame
from .camera import camera_matrix
from .confidence import VPQuality, _completed, _count_directions_batch, calibrate
from .core.hough import dual_geometry, polar_geometry
from .devices import (DeviceError, as_array, capture_gate, device_name, init, is_warp_array, resolve_device,
                      work_scope)
from .stages import PRESETS, STAGES, Preset, State, _vp

__all__ = ["Detection", "Detector", "PendingBatch", "PendingDetection", "detect", "BACKENDS", "SlowFrameWarning",
           "LensDistortionWarning", "LARGE_WORK_PIXELS", "POOL_SIZE"]

BACKENDS = ("auto", "warp", "reference")

#: A working frame larger than this (1280x720) gets a :class:`SlowFrameWarning`: the thesis
#: preset works at full resolution and takes seconds per 1-2 Mpx frame (20 ms at 576x324).
LARGE_WORK_PIXELS = 1280 * 720

#: Detectors that :func:`detect` keeps per shape and settings on the CPU path, so that
#: threads run frames side by side (OpenCV and Warp's CPU kernels release the GIL). CUDA
#: keeps one: its launches share one stream, so more would only hold more memory.
POOL_SIZE = max(1, min(4, os.cpu_count() or 1))

# Working-frame bytes per pixel that a detector may hold, both backends: the Warp buffers
# (4 uint8, 1 int32, 3 float32 planes = 20 B) plus the edge-point list grown to every pixel
# with its gradients (16 B), and headroom for the accumulators and OpenCV's temporaries.
_BYTES_PER_WORK_PIXEL = 48
_FIXED_BYTES = 16 << 20
_STAGE_NAMES = tuple(s.name for s in STAGES)
# Warp kernels index arrays with 32-bit integers
_MAX_ELEMENTS = 2**31 - 1


class SlowFrameWarning(UserWarning):
    """A preset works on a frame so large that each one takes seconds."""


class LensDistortionWarning(UserWarning):
    """A ``camera=`` with lens distortion: the detector uses its K only."""


@dataclass(frozen=True, eq=False)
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

    Two detections compare by identity (their arrays have no single truth value).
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

    def __repr__(self) -> str:
        vp = "None" if self.vp is None else f"({self.vp[0]:.2f}, {self.vp[1]:.2f})"
        sigma = "None" if self.sigma_px is None else f"{self.sigma_px:.3g}"
        return (f"Detection(vp={vp}, confidence={self.confidence:.3f}, sigma_px={sigma}, "
                f"lines={len(self.lines)}, inliers={int(np.count_nonzero(self.inliers))}, "
                f"preset={self.preset!r}, backend={self.backend!r}, device={self.device!r})")


def _work_shape(h: int, w: int, p: Preset) -> tuple[int, int]:
    if p.work_width is not None:
        if w <= p.work_width:
            return h, w
        ww = p.work_width
    else:
        ww = max(1, int(round(w * p.r)))
    return max(1, int(round(h * ww / w))), ww


def _check_shape(shape: Any) -> tuple:
    """(H, W) or (H, W, 3|4) from a ``shape=`` argument; (H, W, 1) is gray, (H, W)."""
    if isinstance(shape, np.ndarray) or is_warp_array(shape):
        raise TypeError(f"`shape` must be a tuple (H, W) or (H, W, C), not an image; got an array of shape "
                        f"{tuple(shape.shape)} (pass image.shape)")
    if not isinstance(shape, (tuple, list)) or len(shape) not in (2, 3):
        text = repr(shape)
        raise TypeError(f"`shape` must be a tuple (H, W) or (H, W, C); got {type(shape).__name__} "
                        f"{text if len(text) <= 60 else text[:57] + '...'}")
    dims = tuple(check_int(s, "shape") for s in shape)
    if min(dims[:2]) < 1 or (len(dims) == 3 and dims[2] not in (1, 3, 4)):
        raise ValueError(f"`shape` must be (H, W) or (H, W, 1|3|4) with H, W >= 1; got {dims}")
    return dims[:2] if len(dims) == 3 and dims[2] == 1 else dims


def _need_bytes(shape: tuple, work: tuple) -> int:
    frame = int(np.prod(shape))
    small = work[0] * work[1] * (shape[2] if len(shape) == 3 else 1) if work != shape[:2] else 0
    return _FIXED_BYTES + frame + small + _BYTES_PER_WORK_PIXEL * work[0] * work[1]


def _available_bytes(device: Any) -> int | None:
    """Free memory of a device (host memory for the CPU); None when it cannot be told."""
    if device is not None and getattr(device, "is_cuda", False):
        free = int(getattr(device, "free_memory", 0) or 0)
        return free or None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _largest_fit(shape: tuple, fits) -> str:
    """The largest frame of ``shape``'s aspect ratio (each side at least 1) for which
    ``fits(h, w)`` holds, as advice ``"frames up to about WxH fit"``; "" when none does."""
    h, w = shape[:2]
    if not fits(1, 1):
        return ""
    lo, hi = 0.0, 1.0
    for _ in range(64):  # (2**-64 of a 2**63 side is still a pixel)
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if fits(max(1, int(h * mid)), max(1, int(w * mid))) else (lo, mid)
    return f": frames up to about {max(1, int(w * lo))}x{max(1, int(h * lo))} (WxH) fit"


def _hough_fits(h: int, w: int, preset: Preset) -> str:
    """"" when the preset's Hough space holds the working frame of an HxW frame, else why not."""
    work = _work_shape(h, w, preset)
    from .core.hough import check_cells

    try:
        if preset.hough == "dual":
            g = dual_geometry(work, slope_steps=preset.slope_steps, intercept_step=preset.intercept_step)
            check_cells((g.shape(0), g.shape(1)), work)
        else:
            g = polar_geometry(work, rho=preset.rho, theta=preset.theta)
            check_cells(((g.numangle, g.numrho),), work)
    except ValueError as exc:
        return str(exc)
    return ""


def _check_hough_space(shape: tuple, preset: Preset) -> None:
    """Refuse up front a frame whose working size the preset's Hough space cannot take (a
    frame of an extreme aspect ratio overflows the dual space's int32 bins; a polar
    ``rho`` larger than a small frame leaves no distance bin), not at its first frame."""
    h, w = shape[:2]
    why = _hough_fits(h, w, preset)
    if why:
        work = _work_shape(h, w, preset)
        advice = _largest_fit(shape, lambda hh, ww: not _hough_fits(hh, ww, preset))
        raise ValueError(f"`shape` {shape} (a working frame of {work[1]}x{work[0]}) does not fit the Hough space of "
                         f"preset {preset.name!r} ({why}){advice}")


def _check_fits(shape: tuple, preset: Preset, device: Any, warp: bool) -> None:
    """Refuse, before anything is allocated, a frame shape that this device cannot hold."""
    h, w = shape[:2]
    where = device.alias if device is not None else "cpu"
    c = shape[2] if len(shape) == 3 else 1
    if warp and max(c, 2) * h * w > _MAX_ELEMENTS:  # the point list holds (x, y) per pixel
        raise ValueError(f"`shape` {shape} is too large for the Warp backend (32-bit indices)"
                         + _largest_fit(shape, lambda hh, ww: max(c, 2) * hh * ww <= _MAX_ELEMENTS))
    free = _available_bytes(device if warp else None)
    need = _need_bytes(shape, _work_shape(h, w, preset))
    if free is None or need <= free:
        return
    advice = _largest_fit(shape, lambda hh, ww: _need_bytes((hh, ww) + shape[2:], _work_shape(hh, ww, preset)) <= free)
    raise ValueError(f"`shape` {shape} needs about {need / 2**20:,.0f} MiB on {where} for preset "
                     f"{preset.name!r} but {free / 2**20:,.0f} MiB is free{advice or ': no frame of this shape fits'}")


def _warn_if_slow(shape: tuple, work: tuple, preset: Preset) -> None:
    if work[0] * work[1] <= LARGE_WORK_PIXELS:
        return
    # the working width that brings the working frame under the limit (the height follows)
    ww = int((LARGE_WORK_PIXELS * shape[1] / shape[0]) ** 0.5)
    if 8 <= ww < work[1]:
        advice = (f"give the preset a working size, e.g. preset=dataclasses.replace(vpaccel.stages.PRESETS"
                  f"[{preset.name!r}], work_width={ww})")
    else:  # a tall, narrow frame: `work_width` limits the width only
        advice = "a frame this narrow is not shrunk (`work_width` limits the width only): crop or resize it"
    warnings.warn(f"preset {preset.name!r} works on {work[1]}x{work[0]} pixels of a {shape[1]}x{shape[0]} frame: "
                  f"expect seconds per frame (about 20 ms at 576x324); {advice}", SlowFrameWarning, stacklevel=3)


class Detector:
    """Detects the vanishing point in frames of one shape on one device.

    Parameters
    ----------
    shape : (H, W), (H, W, 1) or (H, W, C)
        Frame shape: C 3 for BGR (4 for BGRA), (H, W) or (H, W, 1) for gray. Frames are
        uint8, or uint16 / float in [0, 1], converted as :func:`vpaccel._checks.prepare_frame`
        says.
    device : None, "cpu", "cuda" or "cuda:N"
        Where the Warp backend runs. None: CUDA if present and working (a detector that
        cannot be set up there falls back to the CPU with a ``RuntimeWarning``), else CPU.
    preset : {"default", "thesis"} or a :class:`vpaccel.stages.Preset`
    backend : {"auto", "warp", "reference"}
        ``"warp"``: the Warp kernels on ``device``. ``"reference"``: the OpenCV/numpy twins
        on the CPU. ``"auto"``: Warp on CUDA, the reference on a CPU-only device, since
        Warp's CPU backend runs each launch on one core and is far slower than OpenCV.
    camera : optional intrinsics in input pixels: a :class:`vpaccel.Camera`, a 3x3 K, or
        (f, cx, cy) / (fx, fy, cx, cy), checked by :func:`vpaccel.camera.camera_matrix`; the
        VP search then knows the optical axis (the forward direction). Presets whose VP rule
        is the thesis's (``preset.vp == "thesis"``, the ``"thesis"`` preset: the median of
        the lines' intersections) take no camera: it is checked and has no effect there.
    channel_order : {"bgr", "rgb"}
        Of colour frames (OpenCV gives BGR; scikit-image and PIL give RGB).
    graph : bool or None, optional
        Warp backend: capture the device part of a frame (image stages, compaction, Hough
        votes; for the default preset also the lines and fitted segments, up to the one
        read-back) once as a graph and replay it (default: on CUDA). ``profile=True`` and
        ``run(upto=...)`` run the stages one by one instead.
    batch_size : int
        Frames per graph of :meth:`detect_batch` (a workspace of that many frames; fewer
        where the device cannot hold that many).

    Raises
    ------
    ValueError
        Also for a shape that the device cannot hold (the message gives the size that fits).

    Warns
    -----
    SlowFrameWarning
        When the preset's working frame exceeds :data:`LARGE_WORK_PIXELS` (the thesis preset
        on 1-2 Mpx frames: seconds per frame).

    Notes
    -----
    The Warp backend allocates its buffers once, here, and then allocates no device memory
    per frame: the edge-point list holds a quarter of the working pixels (a frame with more
    edge pixels grows it to every pixel, once, and is redone), the accumulators, the
    candidate-peak tables and the segment tables are sized for the preset's ``max_lines``.
    For the default preset only the final segments and the VP's record come back to the
    host, once per frame (other presets: the count, peak and segment tables; with a camera
    the VP's Manhattan step runs on the host). :meth:`detect_batch` keeps, for the default
    preset, up to two workspaces of a batch of ``batch_size`` frames (each launch of its
    graph carries every frame of the batch), for other presets a workspace per frame (up
    to two sets of ``batch_size``), allocated on its first call.

    One detector serves one frame at a time: :meth:`detect` and :meth:`run` take its lock,
    so threads sharing a detector wait for each other. For frames side by side, give each
    thread its own detector, or call :func:`detect`, which keeps a small pool of them.
    """

    def __init__(self, shape, *, device: Any = None, preset: Any = "default", backend: str = "auto",
                 camera: Any = None, channel_order: str = "bgr", graph: bool | None = None, batch_size: int = 64):
        shape = _check_shape(shape)
        self._graph_option = None if graph is None else check_flag(graph, "graph")  # (bool("no") is True)
        self.batch_size = check_int(batch_size, "batch_size", lo=1)
        preset, self.K, backend, self.channel_order = check_options(
            preset=preset, camera=camera, backend=backend, channel_order=channel_order)
        preset = PRESETS[preset] if isinstance(preset, str) else preset
        self.shape = shape
        self.preset = preset
        self.work_shape = _work_shape(shape[0], shape[1], preset)
        _check_hough_space(shape, preset)
        self._lock = threading.Lock()
        self._pending = None  # a submitted frame whose host part has not run
        self._pending_batches: dict = {}  # workspace set -> a submitted batch whose host part has not run
        self._next_set = 0
        if backend == "reference":
            if device is not None and str(device) != "cpu":
                raise DeviceError(f"`backend`='reference' runs on the CPU; got `device`={describe(device)}")
            self._setup(None, backend)
        elif backend == "auto" and device_name(device) == "cpu":
            self._setup(None, backend)  # the twins: Warp is not even imported
        elif device is None:
            self._setup_default(backend)
        else:
            self._setup(resolve_device(device), backend)
        _warn_if_slow(shape, self.work_shape, preset)

    def _setup(self, device: Any, backend: str) -> None:
        """Pick the backend for ``device`` (None: the reference), check the size, allocate."""
        if backend == "auto":
            backend = "warp" if device is not None and device.is_cuda else "reference"
        warp = backend == "warp"
        _check_fits(self.shape, self.preset, device if warp else None, warp)
        self.device = device if warp else None
        self.backend = backend
        if warp:  # (a capture on the device must not meet the other threads' work there)
            self._lock = _GatedLock(device)
            with work_scope(device):  # (nor their allocations)
                self._buffers = self._allocate()
        else:
            self._buffers = None
        # the device part of a frame as one captured graph: CUDA only by default (on the CPU
        # device Warp's graphs work but save nothing; the tests switch them on there)
        opt = self._graph_option
        self.graph = warp and (self.device.is_cuda if opt is None else bool(opt))
        self._graph = None
        self._batch_ws: list = []  # detect_batch's workspaces and graphs, made on first use
        self._batch_buffer = None
        self._batch_graphs: dict = {}
        self._batched: dict = {}  # detect_batch's batched graphs by (set, chunk size)

    def _setup_default(self, backend: str) -> None:
        """``device=None``: the default device, and the CPU when a CUDA one does not work."""
        dev = resolve_device(None)
        if not dev.is_cuda:
            self._setup(dev, backend)
            return
        try:
            self._setup(dev, backend)
        except (RuntimeError, OSError, MemoryError, ValueError) as exc:  # driver, launch, memory
            warnings.warn(f"{dev.alias} could not take a {self.shape} detector ({type(exc).__name__}: {exc}); "
                          "using the CPU", RuntimeWarning, stacklevel=3)
            self._setup(resolve_device("cpu"), backend)

    def __repr__(self) -> str:
        return (f"Detector(shape={self.shape}, work_shape={self.work_shape}, preset={self.preset.name!r}, "
                f"backend={self.backend!r}, device={self.device_name!r}"
                + (", camera=K" if self.K is not None else "")
                + (f", channel_order={self.channel_order!r}" if self.channel_order != "bgr" else "") + ")")

    def __reduce_ex__(self, protocol):
        # (copy, deepcopy and pickle: a copy would share or lose the workspaces, graphs and lock)
        raise TypeError("a Detector cannot be copied or pickled (it holds device memory, captured graphs and a "
                        "lock): make one per process or thread from its shape, preset and camera, or use "
                        "vpaccel.processes.DetectorProcesses")

    @property
    def device_name(self) -> str:
        """Where the frames run: ``"cpu"`` or ``"cuda:N"``."""
        return self.device.alias if self.device is not None else "cpu"

    # -- buffers ------------------------------------------------------------------------

    def _allocate(self):
        from ._warp_stages import Workspace

        return Workspace.allocate(self.shape, self.work_shape, self.preset, self.device)

    # -- running ------------------------------------------------------------------------

    def _prepare(self, frame: Any) -> Any:
        """The frame as uint8 BGR of this detector's shape (numpy, or a Warp array on its device)."""
        frame = prepare_frame(as_array(frame, "frame"), "frame", channel_order=self.channel_order,
                              host=self.backend != "warp")
        shape = tuple(frame.shape)
        if shape != self.shape:
            raise ValueError(f"`frame` must have this detector's shape {self.shape}; got {shape}")
        if is_warp_array(frame) and frame.device != self.device:
            raise DeviceError(f"`frame` lives on {frame.device.alias} but the detector on {self.device.alias}")
        return frame

    def run(self, frame: Any, *, upto: str | None = None, profile: bool = False) -> State:
        """Run the stages on ``frame`` (up to and including ``upto``); return the state.

        The state's ``data`` holds every stage's product. On the Warp backend these are the
        detector's own buffers: they hold this frame until the next one starts on this
        detector (copy them first when other threads share it).
        """
        if upto is not None and (not isinstance(upto, str) or upto not in _STAGE_NAMES):
            raise (TypeError if not isinstance(upto, str) else ValueError)(
                f"`upto` must be None or one of {', '.join(map(repr, _STAGE_NAMES))}; got {describe(upto)}")
        profile = check_flag(profile, "profile")
        frame = self._prepare(frame)
        with self._lock:
            return self._run(frame, upto=upto, profile=profile)

    def _run(self, frame: Any, *, upto: str | None = None, profile: bool = False) -> State:
        self._complete_pending()
        st, stages = self._start(frame, upto=upto, profile=profile)
        return self._finish(st, stages, upto=upto, profile=profile)

    def _start(self, frame: Any, *, upto: str | None = None, profile: bool = False) -> tuple:
        """The frame uploaded and, on a captured graph, its device part queued (nothing waits);
        returns the state and the stages left to run."""
        st = State(self.preset, frame, self.work_shape, camera=self.K, device=self.device, buffers=self._buffers)
        st.data["_timings"] = {}
        warp = self.backend == "warp"
        if warp and self.graph and upto is None and not profile:
            return st, self._replay_device_part(st, frame)  # upload through pinned staging, then the graph
        if warp:
            self._upload(frame)
        return st, STAGES

    def _upload(self, frame: Any) -> None:
        """The frame into the workspace (a device copy for a Warp array)."""
        buf = self._buffers.frame
        if is_warp_array(frame):
            init().copy(buf, frame)
        else:
            buf.assign(frame)

    def _finish(self, st: State, stages: tuple, *, upto: str | None = None, profile: bool = False) -> State:
        warp = self.backend == "warp"
        timings = st.data["_timings"]
        for s in stages:
            t0 = time.perf_counter()
            (s.warp if warp else s.reference)(st)
            if profile:
                if warp:
                    init().synchronize_device(self.device)
                timings[s.name] = (time.perf_counter() - t0) * 1e3
            if s.name == upto:
                break
        return st

    def submit(self, frame: Any) -> "PendingDetection":
        """Start ``frame`` and return at once: a handle whose :meth:`~PendingDetection.result`
        gives the :class:`Detection`.

        On CUDA with a captured graph the upload and the frame's device part are queued
        (asynchronous) and the host part runs when the result is asked for, so the caller's
        own work (reading the next frame, the tracker, the controller) overlaps the GPU's.
        Elsewhere the frame runs here. One frame is on the device per detector: the next
        ``submit`` first reads the pending frame's segments back (freeing the workspace)
        and leaves its VP to its ``result()``, so that ``h1 = submit(f1); d0 = h0.result()``
        runs frame 0's VP on the host while frame 1 runs on the GPU (what
        :meth:`detect_batch` does); ``detect`` and ``run`` finish a pending frame first
        (its handle keeps the result).
        """
        frame = self._prepare(frame)
        with self._lock:
            self._release_pending()
            st, stages = self._start(frame)
            pending = PendingDetection(self, st, stages)
            if stages is STAGES:  # nothing asynchronous to wait for: finish now
                pending._complete()
            else:
                self._pending = pending
            return pending

    def _release_pending(self) -> None:
        """The pending frame's read-back, which frees the workspace for the next frame; its
        host-only stages (the VP) wait for its ``result()``, so they overlap the next
        frame's device part."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending._release()

    def _complete_pending(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending._complete()
        while self._pending_batches:  # (a batch's completion may run a frame, which comes here again)
            self._pending_batches.pop(next(iter(self._pending_batches)))._complete()

    def _replay_device_part(self, st: State, frame: Any) -> tuple:
        """The frame's device part from the captured graph (captured on the first frame, and
        again after the point list grew); returns the stages left to run on the host side."""
        from ._warp_stages import FrameGraph

        g = self._graph
        if g is not None and g.valid():
            g.upload(frame)
            g.replay(st)
        else:
            self._upload(frame)
            try:
                self._graph = FrameGraph(self._buffers, st)
            except Exception as exc:  # a driver or Warp build that cannot capture: stage by stage
                if "votes" not in st.data:
                    raise  # the device part itself failed, not the capture
                self.graph, self._graph = False, None
                warnings.warn(f"{self.device_name}: the frame's graph could not be captured ({type(exc).__name__}: "
                              f"{exc}); running the stages one by one", RuntimeWarning, stacklevel=4)
        return tuple(s for s in STAGES if s.name in ("Hough detection", "vanishing point"))

    def detect(self, frame: Any, *, profile: bool = False) -> Detection:
        """Find the vanishing point in ``frame`` (this detector's shape; see the class notes)."""
        profile = check_flag(profile, "profile")
        return self._detect_prepared(self._prepare(frame), profile)

    def _detect_prepared(self, frame: Any, profile: bool) -> Detection:
        """:meth:`detect` of a frame that :meth:`_prepare` gave (preparing it again would
        swap an RGB frame's channels back)."""
        with self._lock:  # the buffers serve one frame at a time
            st = self._run(frame, profile=profile)
            return self._detection(st.data)

    def _detection(self, data: dict, directions: int | None = None) -> Detection:
        """The host result of a finished state's products (``State.data``); ``directions``:
        the confidence's directions count of its VP and lines, where known."""
        est = data["vp"]
        lines = data["lines"]
        q = None
        if "quality_features" in est.info:  # (features computed on the device with the VP, completed here)
            qf = est.info["quality_features"]
            q = VPQuality(0.0, None, None, 0) if qf is None or est.vp is None else _completed(
                *qf, est.vp, lines.lines, self.work_shape[1] / self.shape[1], directions=directions)
        det = Detection(
            vp=est.vp, lines=lines.lines, votes=np.asarray(lines.votes, np.int64), inliers=est.inliers,
            confidence=float(est.confidence) if q is None else q.confidence, vp_h=est.vp_h,
            sigma_px=est.sigma_px if q is None else q.sigma_px, preset=self.preset.name, backend=self.backend,
            device=self.device_name, timings=dict(data["_timings"]), segments=data.get("segments"),
        )
        if q is not None:  # (what calibrate(det, quality=q) gives, without a second Detection)
            return det
        # confidence: P(VP within 3 working px), the same meaning for every preset (vpaccel.confidence)
        return calibrate(det, work_scale=self.work_shape[1] / self.shape[1], thesis=self.preset.vp == "thesis")

    def detect_batch(self, frames: Any, *, profile: bool = False) -> list[Detection]:
        """Detections of several frames of this detector's shape, in order.

        ``frames``: a (B, H, W[, C]) array (numpy, Warp, PyTorch, CuPy) or a sequence of
        frames. With a captured graph (the Warp backend on CUDA by default) up to
        :attr:`batch_size` frames run as one graph: one upload, one replay, then each
        frame's host part. For the default preset each launch of that graph carries all
        the frames (the same ~55 launches as one frame); other presets' graphs hold B
        independent branches (the frames side by side on the GPU). Longer batches run in
        chunks on two alternating workspaces, each chunk's host part beside the next
        chunk's device part. Elsewhere (and with ``profile=True``) the frames run one by
        one. The detections equal those of :meth:`detect` frame by frame.
        """
        frames, whole = self._batch_frames(frames)
        profile = check_flag(profile, "profile")
        if profile or not (self.backend == "warp" and self.graph) or not frames:
            return [self._detect_prepared(f, profile) for f in frames]  # (frames already prepared)
        with self._lock:
            return self._detect_batch_locked(frames, whole)

    def _detect_batch_locked(self, frames: list, whole: Any) -> list[Detection]:
        """:meth:`detect_batch` of prepared frames, with a graph, under the detector's lock."""
        from ._warp_stages import batched

        n = len(frames)
        self._complete_pending()
        step = min(n, self._batch_step(n))
        if batched(self.preset):  # a workspace of a chunk's frames; two, alternating, for more chunks
            sets = 1 if n <= step else 2
            return self._pipelined(frames, whole, step,
                                   lambda k, c, fs: (self._batched_graph(k % sets, step, c), fs),
                                   lambda pending: self._finish_batched(*pending))
        self._batch_workspaces(n if n <= step else 2 * step)  # (B branches: a workspace a frame)
        return self._pipelined(frames, whole, step, lambda k, c, fs: self._launch_batch(c, (k % 2) * step),
                               self._finish_batch)

    def submit_batch(self, frames: Any) -> "PendingBatch":
        """Start up to :attr:`batch_size` frames and return at once: a handle whose
        :meth:`~PendingBatch.result` gives their detections, in order (those of
        :meth:`detect_batch`).

        With a captured graph of the default preset's batched launches (the Warp backend on
        CUDA by default) the upload and the batch's device part are queued and its host
        part runs when the result is asked for. Batches alternate between two workspaces,
        so ``h1 = submit_batch(b1); d0 = h0.result()`` makes batch 0's detections while
        batch 1 runs on the GPU: the rate of a stream of batches (many cameras, one call
        per batch). A third batch first finishes the one on the workspace it takes (its
        handle keeps the result); :meth:`detect`, :meth:`detect_batch` and :meth:`run`
        finish every pending batch first. The frames are copied when they are submitted
        (through pinned memory, or by a device copy queued on the detector's stream), so
        the caller may reuse its buffers once this returns; the workspaces hold as many
        frames as the batch (a batch of another size captures them again). Elsewhere the
        frames run here."""
        frames, whole = self._batch_frames(frames)
        if len(frames) > self.batch_size:
            raise ValueError(f"`frames` must hold at most `batch_size` ({self.batch_size}) frames; got "
                             f"{len(frames)} (detect_batch takes any number)")
        from ._warp_stages import batched

        if not (frames and self.backend == "warp" and self.graph and batched(self.preset)):
            return PendingBatch(self, None, [self._detect_prepared(f, False) for f in frames])
        with self._lock:
            n = len(frames)  # a workspace of the frames given: two of them, fewer frames where they do not fit
            step = min(n, self._batch_step(2 * n))
            if n > step:
                return PendingBatch(self, None, self._detect_batch_locked(frames, whole))
            self._complete_pending_frame()
            slot, self._next_set = self._next_set, 1 - self._next_set
            older = self._pending_batches.pop(slot, None)
            if older is not None:  # (its workspace is the one this batch takes)
                older._complete()
            g = self._batched_graph(slot, step, whole if whole is not None else frames)
            pending = self._pending_batches[slot] = PendingBatch(self, (g, frames))
            return pending

    def _complete_pending_frame(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending._complete()

    @staticmethod
    def _pipelined(frames: list, whole: Any, step: int, launch, finish) -> list[Detection]:
        """The frames in chunks of ``step``: ``launch(k, chunk, frames)`` uploads chunk k
        (``whole``'s rows where the batch is one array) and queues its device part, and
        returns what ``finish`` turns into its detections; each chunk's host part runs
        beside the next chunk's device part."""
        out: list[Detection] = []
        pending = None
        for k, i in enumerate(range(0, len(frames), step)):
            j = min(len(frames), i + step)
            launched = launch(k, whole[i:j] if whole is not None else frames[i:j], frames[i:j])
            if pending is not None:
                out += finish(pending)  # beside this chunk's device part
            pending = launched
        return out + finish(pending)

    def _batched_graph(self, slot: int, chunk: int, frames: Any):
        """The graph of workspace set ``slot`` for chunks of ``chunk`` frames (captured on
        first use and after its point list grew; sets of other chunk sizes are dropped),
        ``frames`` uploaded and the device part queued."""
        from ._warp_stages import BatchedGraph, Workspace

        key = (slot, chunk)
        if any(k[1] != chunk for k in self._batched):
            self._batched.clear()
        g = self._batched.get(key)
        if g is not None and g.valid():
            g.upload(frames)
        else:
            ws = g.ws if g is not None else Workspace.allocate(self.shape, self.work_shape, self.preset, self.device,
                                                               batch=chunk)
            st = State(self.preset, frames[0], self.work_shape, camera=self.K, device=self.device)
            g = self._batched[key] = BatchedGraph(ws, st, frames)
        g.replay()
        return g

    def _finish_batched(self, g: Any, frames: list) -> list[Detection]:
        """Each frame's host part from the chunk's read-back; a frame whose edge pixels
        overflowed the batch's point list is run again alone (and the list grows)."""
        from ._warp_stages import read_batch

        datas, done = read_batch(g, len(frames)), {}
        for i, data in enumerate(datas):
            if data is None:  # again from its uploaded copy (the caller may have reused its buffer since)
                done[i] = self._detection(self._run(g.ws.frame[i]).data)
                continue
            data["_timings"] = {}
            if "device_vp" in data:  # (what _vp gives a state of these products)
                data["vp"] = data["device_vp"]
            else:
                st = State(self.preset, frames[i], self.work_shape, camera=self.K, device=self.device)
                st.data.update(data)
                _vp(st)
                datas[i] = st.data
        # the confidence's directions feature of the frames with device features, in one call
        dev = [i for i, d in enumerate(datas) if i not in done and d["vp"].vp is not None
               and d["vp"].info.get("quality_features")]
        counts = dict(zip(dev, _count_directions_batch([datas[i]["lines"].lines for i in dev],
                                                       [datas[i]["vp"].vp for i in dev],
                                                       self.work_shape[1] / self.shape[1])))
        out = [done[i] if i in done else self._detection(d, counts.get(i)) for i, d in enumerate(datas)]
        if done:
            g.ws.hough.grow()  # (the graph is then invalid: captured again for the next chunk)
        return out

    def _batch_step(self, n: int) -> int:
        """Frames per chunk: :attr:`batch_size`, fewer where the device cannot hold the
        workspaces (one chunk: n of them; more: two sets of a chunk each); at least one."""
        step = self.batch_size
        want = n if n <= step else 2 * step
        held = len(self._batch_ws) + sum(g.ws.batch for g in self._batched.values())  # frames' workspaces
        free = _available_bytes(self.device) if want > held else None
        if free is not None:
            need = _need_bytes(self.shape, self.work_shape) + int(np.prod(self.shape))
            fit = held + int(0.8 * free) // need
            if fit < want:
                step = max(1, min(step, fit // 2))
        return step

    def _batch_frames(self, frames: Any) -> tuple[Sequence, Any]:
        """The frames checked one by one (the rows of a uint8 array, all alike, by its
        first), and the batch as one array when it can be copied to the device in one go
        (uint8, contiguous, this detector's shape, BGR or gray)."""
        frames = as_array(frames, "frames")
        whole = prepared = None
        if isinstance(frames, np.ndarray) or is_warp_array(frames):
            dims = ", ".join(map(str, self.shape))
            gray = len(self.shape) == 2  # (B, H, W, 1) too, as detect takes (H, W, 1)
            rank_ok = frames.ndim == len(self.shape) + 1 or (gray and frames.ndim == 4 and frames.shape[3] == 1)
            rows_ok = rank_ok and (frames.shape[0] or tuple(frames.shape[1:]) in (
                (self.shape, (*self.shape, 1)) if gray else (self.shape,)))  # (an empty batch: no row to check)
            if not rows_ok:
                raise ValueError(f"`frames` must be (B, {dims}){f' or (B, {dims}, 1)' if gray else ''}; got shape "
                                 f"{tuple(frames.shape)}")
            whole = frames
            first = frames[0] if frames.shape[0] and _np_dtype_of(frames) == np.uint8 else None
            if first is not None and self._prepare(first) is first:  # rows alike: one checked, views made when read
                prepared = _FrameRows(frames)
            else:
                frames = [frames[i] for i in range(frames.shape[0])]
        elif not isinstance(frames, (list, tuple)):
            raise TypeError(f"`frames` must be an array of frames or a sequence of frames; got {type(frames).__name__}")
        if prepared is None:
            prepared = [self._prepare(f) for f in frames]
            if whole is not None and not all(p is f for p, f in zip(prepared, frames)):
                whole = None  # converted or reordered frame by frame: uploaded frame by frame
        if is_warp_array(whole) and (whole.device != self.device or not whole.is_contiguous):
            whole = None
        return prepared, whole

    def _launch_batch(self, frames: Any, first: int) -> list[State]:
        """Upload ``frames`` into the workspaces from ``first`` on and replay their graph
        (captured on first use, and again after a workspace's point list grew; the four
        used last are kept); returns the frames' states, their device part queued."""
        from ._warp_stages import BatchGraph

        n = len(frames)
        states = [State(self.preset, ws.frame, self.work_shape, camera=self.K, device=self.device, buffers=ws)
                  for ws in self._batch_ws[first:first + n]]
        for st in states:
            st.data["_timings"] = {}
        key = (first, n)
        g = self._batch_graphs.pop(key, None)
        if g is not None and g.valid():
            g.upload(frames)
        else:
            while len(self._batch_graphs) > 3:
                self._batch_graphs.pop(next(iter(self._batch_graphs)))
            g = BatchGraph([st.buffers for st in states], self._batch_buffer[first:first + n], states, frames)
        self._batch_graphs[key] = g
        g.replay(states)
        return states

    def _finish_batch(self, states: list[State]) -> list[Detection]:
        """The host part of a launched chunk (its read-back waits for that chunk only)."""
        stages = tuple(s for s in STAGES if s.name in ("Hough detection", "vanishing point"))
        return [self._detection(self._finish(st, stages).data) for st in states]

    def _batch_workspaces(self, n: int) -> None:
        """At least ``n`` workspaces whose frames are views of one device array."""
        if len(self._batch_ws) < n:
            wp = init()
            frames = wp.empty((n, *self.shape), dtype=wp.uint8, device=self.device)
            while len(self._batch_ws) < n:
                self._batch_ws.append(self._allocate())
            for i, ws in enumerate(self._batch_ws):
                ws.frame = frames[i]  # a chunk is one upload
            self._batch_buffer = frames
            self._batch_graphs.clear()  # they read the old frame array

    __call__ = detect


class _FrameRows(Sequence):
    """The frames of a (B, ...) batch array, each row's view made only when it is read (a
    Warp array's row costs ~10 us to make: most of a batched frame's host time)."""

    def __init__(self, batch: Any):
        self.batch = batch

    def __len__(self) -> int:
        return self.batch.shape[0]

    def __getitem__(self, i):
        if isinstance(i, slice):
            return _FrameRows(self.batch[i])
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return self.batch[i]


class _GatedLock:
    """The lock of a Warp detector: its own, then a shared hold of its device's capture gate
    (``devices.CaptureGate``: Warp detectors run frames side by side, and one of them
    captures a graph alone)."""

    def __init__(self, device: Any):
        self._own = threading.Lock()
        self._gate = capture_gate(device)

    def __enter__(self) -> "_GatedLock":
        self._own.acquire()
        try:
            self._gate.acquire_shared()
        except BaseException:
            self._own.release()
            raise
        return self

    def __exit__(self, *exc) -> bool:
        self._gate.release_shared()
        self._own.release()
        return False


class PendingDetection:
    """A frame started by :meth:`Detector.submit`; :meth:`result` gives its Detection."""

    def __init__(self, detector: Detector, st: State, stages: tuple):
        self._detector, self._st = detector, st
        # the stages that read the device (up to the Hough stage's read-back), then the host's
        cut = next((i + 1 for i, s in enumerate(stages) if s.name == "Hough detection"), len(stages))
        self._device_stages, self._host_stages = stages[:cut], stages[cut:]
        self._detection: Detection | None = None
        self._failed: BaseException | None = None  # a read-back that did not finish

    @property
    def done(self) -> bool:
        return self._detection is not None

    def _release(self) -> None:
        """Run the stages that read the workspace (under the detector's lock), once: if they
        fail (a Ctrl-C), the workspace then serves other frames and cannot be read again."""
        if self._device_stages:
            stages, self._device_stages = self._device_stages, ()
            try:
                self._detector._finish(self._st, stages)
            except BaseException as exc:
                self._failed = exc
                raise

    def _complete(self) -> None:
        if self._failed is not None:
            raise RuntimeError(f"this frame's read-back was interrupted ({type(self._failed).__name__}) and its "
                               "workspace has served other frames since: submit the frame again") from self._failed
        if self._detection is None:  # (under the detector's lock)
            det = self._detector
            self._release()
            self._detection = det._detection(det._finish(self._st, self._host_stages).data)
            self._st = None

    def result(self) -> Detection:
        """The detection (runs the host part now if it has not run yet)."""
        if self._detection is None:
            det = self._detector
            with det._lock:
                if det._pending is self:
                    det._pending = None
                self._complete()
        return self._detection


class PendingBatch:
    """Frames started by :meth:`Detector.submit_batch`; :meth:`result` gives their
    Detections, in order."""

    def __init__(self, detector: Detector, launched: tuple | None, detections: list | None = None):
        self._detector, self._launched, self._detections = detector, launched, detections

    @property
    def done(self) -> bool:
        return self._detections is not None

    def _complete(self) -> None:
        if self._detections is None:  # (under the detector's lock)
            self._detections = self._detector._finish_batched(*self._launched)
            self._launched = None

    def result(self) -> list[Detection]:
        """The detections (runs the batch's host part now if it has not run yet)."""
        if self._detections is None:
            det = self._detector
            with det._lock:
                for slot, pending in list(det._pending_batches.items()):
                    if pending is self:
                        del det._pending_batches[slot]
                self._complete()
        return self._detections


class _Pool:
    """Up to ``size`` detectors of one key, lent to one thread at a time."""

    def __init__(self, make, size: int):
        self._make, self.size = make, size
        self._idle: list = []
        self._made = 0
        self._cond = threading.Condition()

    def acquire(self) -> Detector:
        with self._cond:
            while not self._idle and self._made >= self.size:
                self._cond.wait()
            if self._idle:
                return self._idle.pop()
            self._made += 1
        try:  # set up outside the lock: a Warp detector allocates (and may compile)
            return self._make()
        except BaseException:
            with self._cond:
                self._made -= 1
                self._cond.notify()
            raise

    def release(self, det: Detector) -> None:
        with self._cond:
            self._idle.append(det)
            self._cond.notify()


_cache: OrderedDict = OrderedDict()  # key -> _Pool, least recently used first
_cache_lock = threading.Lock()
_MAX_KEYS = 8


def _pool_for(key: tuple, make, size: int) -> _Pool:
    with _cache_lock:
        pool = _cache.get(key)
        if pool is None:
            pool = _cache[key] = _Pool(make, size)
            while len(_cache) > _MAX_KEYS:
                _cache.popitem(last=False)  # lent detectors come back to the dropped pool, then go
        else:
            _cache.move_to_end(key)
        return pool


def detect(image: Any, *, device: Any = None, preset: Any = "default", camera: Any = None,
           backend: str = "auto", channel_order: str = "bgr") -> Detection:
    """Find the vanishing point of a frame, on a cached :class:`Detector` per shape and settings.

    Parameters
    ----------
    image : numpy, Warp, PyTorch, CuPy, or any array with DLPack or ``__cuda_array_interface__``
        (H, W, 3) BGR, (H, W, 4) BGRA, (H, W) or (H, W, 1) gray; uint8, uint16 (high byte
        kept) or float in [0, 1] (times 255, rounded); strided views are copied; device
        arrays are used where they are, without a copy (:func:`vpaccel.devices.as_array`).
    device : None, "cpu", "cuda" or "cuda:N"
        None: a Warp array's own device, else CUDA when it works, else the CPU.
    preset : {"default", "thesis"} or a Preset
    camera : optional intrinsics (a Camera, a 3x3 K, or (f, cx, cy) / (fx, fy, cx, cy));
        no effect with the thesis's VP rule (the ``"thesis"`` preset), see :class:`Detector`
    backend : {"auto", "warp", "reference"}; see :class:`Detector`
    channel_order : {"bgr", "rgb"}

    Returns
    -------
    Detection

    Notes
    -----
    Safe from several threads: each call borrows a detector of its key (shape, device,
    preset, backend, camera) from a pool of up to :data:`POOL_SIZE` on the CPU path (one on
    CUDA), so threads run frames side by side; the eight keys used last are kept.
    """
    frame = prepare_frame(as_array(image), "image", channel_order=channel_order)
    if device is None and is_warp_array(frame):
        device = frame.device
    preset, K, backend, _ = check_options(preset=preset, camera=camera, backend=backend, channel_order=channel_order)
    shape = tuple(frame.shape)
    key = (shape, str(device), preset, backend, None if K is None else K.tobytes())
    size = 1 if _on_cuda(device, backend) else POOL_SIZE

    def make() -> Detector:
        return Detector(shape, device=device, preset=preset, backend=backend, camera=K)

    pool = _pool_for(key, make, size)
    det = pool.acquire()
    try:
        return det.detect(frame)
    finally:
        pool.release(det)


def check_options(*, preset: Any, camera: Any, backend: Any, channel_order: Any) -> tuple:
    """The options of :func:`detect` and :class:`Detector`, checked (one rule for both and
    for :class:`vpaccel.processes.DetectorProcesses`).

    Returns
    -------
    (preset, K, backend, channel_order)
        ``preset`` a preset name (lower case) or the :class:`Preset` given, ``K`` the 3x3
        camera matrix or None, ``backend`` and ``channel_order`` in lower case.
    """
    if isinstance(preset, str):
        preset = check_choice(preset, "preset", tuple(PRESETS))
    elif not isinstance(preset, Preset):  # (before it goes into the pool's key)
        raise TypeError(f"`preset` must be one of {', '.join(map(repr, PRESETS))} or a Preset; got {describe(preset)}")
    K = camera_matrix(camera)
    if getattr(camera, "distorted", False) is True:  # (a vpaccel.Camera with k1 or k2)
        warnings.warn(f"`camera` has lens distortion (k1={camera.k1:g}, k2={camera.k2:g}); the detector uses its K "
                      "only, on the frames as they are: undistort them first for straight lines and a VP in the "
                      "camera's pinhole pixels (cv2.undistort(frame, camera.K, camera.dist))",
                      LensDistortionWarning, stacklevel=3)
    return (preset, K, check_choice(backend, "backend", BACKENDS),
            check_choice(channel_order, "channel_order", CHANNEL_ORDERS))


def _on_cuda(device: Any, backend: str) -> bool:
    if backend == "reference":
        return False
    if device is None:
        from .devices import default_device

        return default_device().startswith("cuda")
    return "cuda" in str(device).lower()

"""The Warp side of :data:`vpaccel.stages.STAGES`: each stage's kernels on a detector's
:class:`Workspace` (allocated once per shape, device and preset; no per-frame allocation
after the first frame, except that the edge-point list grows once if a frame overflows it).

Imported on the first Warp stage only (``vpaccel.stages`` itself imports no Warp code), so
that the OpenCV/numpy path never loads Warp. The Hough stage is the public ops' chain
(``vpaccel.stages._hough_stage``, the same call the twins make) given the workspace's
:class:`~vpaccel.hough.HoughWorkspace` and :class:`~vpaccel.segments.SegmentWorkspace`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _weights
from . import hough as _hough
from . import imgproc as _ops
from . import segments as _segments
from ._checks import describe
from ._hostcopy import copy_frames
from .devices import capture_launch, capture_scope, init, is_warp_array
from .stages import (SEGMENT_VP_ARGS, Preset, State, _hough_stage, _peak_args, _segments_of, _vp, on_device,
                     segment_options)

__all__ = ["STAGE_FUNCTIONS", "BatchGraph", "BatchedGraph", "FrameGraph", "Workspace", "batch_device_part", "batched"]

#: Edge-point capacity of a detector, as a share of the working pixels, by ``Preset.edges``:
#: thinned edges are a few percent of the pixels; the thesis's unthinned |gy| bands are
#: dense (31% on the long-lines frame of tests/test_detect.py) and cost 8 bytes a pixel
#: (points only, for the polar Hough). A frame with more edge pixels grows the list to
#: every pixel (once) and is redone, so that no point is lost (the public
#: ``compact_edges`` and ``hough_polar`` store every pixel).
_POINT_SHARE = {"nms": 0.25, "thesis": 1.0}


@dataclass(eq=False)
class Workspace:
    """The device arrays a Warp detector keeps for one frame shape, device and preset.

    ``frame`` the uploaded input; ``small`` the working-size frame (None when the input is
    at working size); ``gray``, ``median``, ``denoised``, ``edges`` uint8 working images;
    ``tmp_i32``/``tmp_f32`` the separable filters' intermediate rows; ``gx``, ``gy`` the
    float32 gradients; ``amax`` the thesis threshold's maximum; the Q8 Gaussian and the
    Sobel taps; the Hough and segment workspaces; the device VP's workspace (the default
    preset: segments on the device, the robust VP).
    """

    frame: Any
    small: Any
    gray: Any
    median: Any
    denoised: Any
    edges: Any
    tmp_i32: Any
    tmp_f32: Any
    gx: Any
    gy: Any
    amax: Any
    gauss_q8: Any
    sobel_d: Any
    sobel_s: Any
    hough: _hough.HoughWorkspace
    segments: _segments.SegmentWorkspace | None
    vp: Any = None
    batch: int | None = None

    @classmethod
    def allocate(cls, shape: tuple, work_shape: tuple, p: Preset, device, batch: int | None = None) -> "Workspace":
        """The arrays of one frame, or with ``batch=B`` of B frames for :class:`BatchedGraph`
        (every image and list with a leading batch axis; the sub-workspaces of ``batch`` B)."""
        wp = init()
        h, w = work_shape
        c = shape[2] if len(shape) == 3 else 0
        lead = () if batch is None else (batch,)

        def img(dtype=wp.uint8):
            return wp.empty((*lead, h, w), dtype=dtype, device=device)

        small = wp.empty((*lead, h, w, c) if c else (*lead, h, w), dtype=wp.uint8, device=device) \
            if (h, w) != shape[:2] else None
        kx, ky = _weights.sobel_kernels(1, 0, 3)
        dual = p.hough != "polar"
        nb = {} if batch is None else {"batch": batch}
        hough = _hough.HoughWorkspace.allocate(
            (h, w), device=device, method="dual" if dual else "polar", gradients=dual,
            capacity=max(1, int(math.ceil(_POINT_SHARE.get(p.edges, 1.0) * h * w))), slope_steps=p.slope_steps,
            intercept_step=p.intercept_step, rho=p.rho, theta=p.theta, max_lines=p.max_lines, **nb)
        seg = _segments.SegmentWorkspace.allocate((h, w), device=device, max_lines=p.max_lines, **nb) \
            if (dual and p.segments) else None
        vp = None
        if on_device(p, hough) and p.vp == "robust":
            from .vp_device import VPWorkspace

            vp = VPWorkspace.allocate(seg.capacity, device=device, **SEGMENT_VP_ARGS, **nb)
        return cls(wp.empty((*lead, *shape), dtype=wp.uint8, device=device), small, img(), img(), img(), img(),
                   img(wp.int32), img(wp.float32), img(wp.float32), img(wp.float32),
                   wp.zeros(1, dtype=wp.float32, device=device),
                   wp.array(_weights.gaussian_kernel_q8(max(p.gauss_ksize, 1)), dtype=wp.int32, device=device),
                   wp.array(kx.astype(np.float32), dtype=wp.float32, device=device),
                   wp.array(ky.astype(np.float32), dtype=wp.float32, device=device), hough, seg, vp, batch)


def hand_built_buffers(st: State) -> None:
    """``st.buffers`` for a State built by hand (not by a Detector): a workspace of its
    frame's shape on its device, the frame uploaded (a uint8 frame, as a Detector prepares)."""
    from .devices import resolve_device

    wp = init()
    frame = st.frame
    if not (frame.dtype == wp.uint8 if is_warp_array(frame) else getattr(frame, "dtype", None) == np.uint8):
        raise TypeError(f"`frame` of a State built by hand for the Warp stages must be uint8 (H, W) or (H, W, 3), "
                        f"as a Detector prepares it; got {describe(frame)}")
    ws = Workspace.allocate(tuple(frame.shape), st.work_shape, st.preset, resolve_device(st.device))
    if is_warp_array(frame):
        wp.copy(ws.frame, frame)
    else:
        ws.frame.assign(np.ascontiguousarray(frame))
    st.buffers = ws


def _resize_warp(st: State) -> None:
    b, d = st.buffers, st.data
    src = b.frame
    if src.shape[:2] != st.work_shape:
        _ops._launch_resize(src, b.small, "area")
        src = b.small
    d["small"] = src
    if src.ndim == 3:
        _ops._launch_gray(src, b.gray, 0)
        d["gray"] = b.gray
    else:
        d["gray"] = src


def _denoise_warp(st: State) -> None:
    p, b, d = st.preset, st.buffers, st.data
    src = d["gray"]
    if p.median_ksize:
        _ops._launch_median(src, b.median, p.median_ksize)
        src = b.median
    if p.gauss_ksize > 1:
        _ops._launch_gaussian_u8(src, b.tmp_i32, b.denoised, b.gauss_q8, b.gauss_q8, 4)
        src = b.denoised
    d["denoised"] = src


def _gradients_warp(st: State) -> None:
    b, d = st.buffers, st.data
    src = d["denoised"]
    _ops._launch_sep(src, b.tmp_f32, b.gx, b.sobel_d, b.sobel_s, 4, 0.0, 0.0)
    _ops._launch_sep(src, b.tmp_f32, b.gy, b.sobel_s, b.sobel_d, 4, 0.0, 0.0)
    d["gx"], d["gy"] = b.gx, b.gy


def _fusable(p: Preset) -> bool:
    """Denoise and gradients run as one kernel: a Q8 Gaussian alone (no median) then Sobel."""
    return p.median_ksize == 0 and p.gauss_ksize > 1


def _denoise_gradients_fused(st: State) -> None:
    """The "noise removal" and "image gradients" stages in one kernel (the same images, bit
    for bit: ``tests/test_fused.py``): the captured frame's way; the stages stay separate
    for the stage-by-stage tests and benchmarks."""
    b, d = st.buffers, st.data
    _ops._launch_blur_sobel(d["gray"], b.gauss_q8, 4, b.sobel_d, b.sobel_s, b.denoised, b.gx, b.gy)
    d["denoised"], d["gx"], d["gy"] = b.denoised, b.gx, b.gy


def _threshold_warp(st: State) -> None:
    p, b, d = st.preset, st.buffers, st.data
    if p.edges == "thesis":
        _ops._launch_thesis_edges(d["gy"], b.amax, b.edges, p.thesis_level)
    else:
        _ops._launch_nms_edges(d["gx"], d["gy"], b.edges, p.edge_threshold)
    d["edges"] = b.edges


def _hough_warp(st: State) -> None:
    """The public ops' chain on the detector's workspaces; without them (a state built by
    hand), the public ops allocate their own."""
    ws = st.buffers
    if ws is None:
        _hough_stage(st, _hough, _segments)  # Warp arrays in: every op runs on their device
        return
    redone = False
    while True:
        _hough_stage(st, _hough, _segments, ws.hough, ws.segments)
        if not ws.hough.overflowed:
            break
        ws.hough.grow()  # more edge pixels than the list holds: every pixel from now on, and redo
        for key in ("points", "votes", "pending", "pending_vp", "device_vp"):
            st.data.pop(key, None)
        redone = True
    if redone and "segments" in st.data and _vp_on_device(st):
        # the device VP of the redone segments now, while the workspace holds them: the VP
        # stage of a submitted frame runs after the next frame's device part (Detector.submit)
        est = _segments_vp(st)
        if est is not None:
            st.data["device_vp"] = est


def _hough_votes(st: State) -> None:
    """The device half of the Hough stage (compaction and votes into the workspace; for
    the default preset also the device lines and their segments, up to the read-back's
    queued copies; no host synchronisation on CUDA): what a captured graph ends with."""
    p, ws, d = st.preset, st.buffers, st.data
    if p.hough == "polar":
        d["votes"] = _hough.hough_polar(d["edges"], rho=p.rho, theta=p.theta, workspace=ws.hough)
        return
    pts = d["points"] = _hough.compact_edges(d["edges"], gx=d["gx"], gy=d["gy"], workspace=ws.hough)
    votes = d["votes"] = _hough.hough_dual(pts.points, st.work_shape, count=pts.count, grads=pts.grads,
                                           slope_steps=p.slope_steps, intercept_step=p.intercept_step,
                                           gate_deg=p.gate_deg, workspace=ws.hough)
    if on_device(p, ws.hough):  # on to the segments' read-back: the frame's one synchronisation
        dl = _hough.device_lines(votes, **_peak_args(p), workspace=ws.hough)
        d["pending"] = _segments_of(st, _segments, dl, pts, ws.segments, defer=True)
        if _vp_on_device(st):  # and the VP of those segments, read back with them
            pending = _segments_vp(st, defer=True)
            if pending is not None:
                d["pending_vp"] = pending


def _vp_on_device(st: State) -> bool:
    """The VP runs on the device: the robust VP of segments fitted on the device, without a
    camera (the Manhattan step with a camera runs on the host, vpaccel.vp.vp_robust)."""
    ws = st.buffers
    return ws is not None and ws.vp is not None and st.camera is None


def _segments_vp(st: State, defer: bool = False, batch: bool = False):
    """The device VP of the workspace's segments (``batch``: of every frame of a batched
    workspace, ``vp_device.segments_vp_batch``); if the device refuses its kernels (a
    launch error: the solve's block needs more resources than a device offers), the
    detector warns once and keeps the host VP from then on (None is returned)."""
    from .vp_device import segments_vp, segments_vp_batch

    ws = st.buffers
    args = dict(image_shape=st.frame.shape[:2], workspace=ws.vp, work_scale=st.work_shape[1] / st.frame.shape[1],
                **SEGMENT_VP_ARGS)
    try:
        return segments_vp_batch(ws.segments, **args) if batch else segments_vp(ws.segments, defer=defer, **args)
    except RuntimeError as exc:
        ws.vp = None
        warnings.warn(f"{ws.frame.device}: the VP could not run on the device ({exc}); it runs on the host",
                      RuntimeWarning, stacklevel=2)
        return None


def _vp_warp(st: State) -> None:
    """The VP stage: read back with the segments (a captured frame), run on the device (the
    segments of this frame are in the workspace), or the host's (:func:`vpaccel.stages._vp`)."""
    if "device_vp" not in st.data and "segments" in st.data and _vp_on_device(st):
        est = _segments_vp(st)
        if est is not None:
            st.data["vp"] = est
            return
    _vp(st)


#: The device part of a frame: the image stages, then (``_hough_votes``) compaction, votes
#: and, for the default preset, the device lines and segments up to their read-back.
_DEVICE_PART = ("image resizing", "noise removal", "image gradients", "thresholding")


def _staging(dst: Any) -> tuple:
    """Where host frames for ``dst`` (a uint8 device array) are written: a pinned twin on
    CUDA (copied over asynchronously), ``dst`` itself on the CPU; and its numpy view, made
    once (Warp's assign would build a temporary array every frame)."""
    if dst.device.is_cpu:
        return None, dst.numpy()
    staging = init().empty(dst.shape, dtype=init().uint8, device="cpu", pinned=True)
    return staging, staging.numpy()


def _upload_batch(dst: Any, staging: Any, host_view: np.ndarray, frames: Any) -> None:
    """``frames`` (n <= B: one (n, ...) array or a sequence of numpy or Warp frames on the
    device) into the first n frames of ``dst`` (B, ...), through ``staging`` (see
    :func:`_staging`): one copy where the frames are one array or all numpy."""
    wp = init()
    n, frame_size = len(frames), int(np.prod(dst.shape[1:]))
    if is_warp_array(frames):
        wp.copy(dst, frames, count=n * frame_size)
        return
    if isinstance(frames, np.ndarray) or all(isinstance(f, np.ndarray) for f in frames):
        if isinstance(frames, np.ndarray) and frames.shape == host_view[:n].shape:
            copy_frames([host_view[:n]], [frames])  # (a large batch in parts on the copy pool)
        else:
            copy_frames(host_view[:n], frames)
        if staging is not None:
            wp.copy(dst, staging, count=n * frame_size)
        return
    for i, f in enumerate(frames):  # numpy and device frames mixed: frame by frame
        if isinstance(f, np.ndarray):
            np.copyto(host_view[i], f)
            f = staging[i] if staging is not None else None
        if f is not None:
            wp.copy(dst[i], f)


class FrameGraph:
    """The device part of a frame -- the image stages, compaction and the Hough votes
    (about twenty launches) and, for the default preset, the device lines, the segments,
    their VP (without a camera) and the queued copies of the read-back (about 55 in all) --
    captured once as a graph
    (CUDA graph; Warp's CPU graphs on the CPU device, for the tests) and replayed for every
    later frame: one launch instead of dozens. The host frame goes through pinned staging
    memory (an asynchronous copy).

    The graph reads and writes only the workspace's arrays, so it stays valid until the
    workspace's point list grows (:meth:`valid` is then False and the detector captures
    again). The products (``gray`` ... ``edges``, ``points``, ``votes``, ``pending``,
    ``pending_vp``) are the workspace's arrays, a :class:`~vpaccel.segments.PendingSegments`
    and a :class:`~vpaccel.vp_device.PendingVP` reading the pinned read-back: every replay
    refreshes them in place.
    """

    def __init__(self, ws: Workspace, st: State):
        """Run the device part on ``st`` (its frame uploaded; this loads the kernels), then
        capture the same launches for the frames after it."""
        wp = init()
        self.ws = ws
        self.points = ws.hough.points
        dev = ws.frame.device
        self.staging, self._host_view = _staging(ws.frame)
        self._device_part(st)
        scratch = State(st.preset, st.frame, st.work_shape, camera=st.camera, device=st.device, buffers=ws)
        with capture_scope(dev), wp.ScopedCapture(device=dev, force_module_load=False) as cap:
            self._device_part(scratch)
        self.graph = cap.graph
        self.products = dict(scratch.data)

    @staticmethod
    def _device_part(st: State) -> None:
        fuse = _fusable(st.preset)
        for name in _DEVICE_PART:
            if fuse and name == "noise removal":
                _denoise_gradients_fused(st)
            elif not (fuse and name == "image gradients"):
                STAGE_FUNCTIONS[name](st)
        _hough_votes(st)

    def valid(self) -> bool:
        return self.ws.hough.points is self.points

    def upload(self, frame: Any) -> None:
        """The frame into the workspace (device arrays: a device copy; host: via pinned memory)."""
        wp = init()
        if not isinstance(frame, np.ndarray):
            wp.copy(self.ws.frame, frame)
            return
        copy_frames([self._host_view], [frame])  # (a large frame in parts on the copy pool)
        if self.staging is not None:
            wp.copy(self.ws.frame, self.staging)

    def replay(self, st: State) -> None:
        """Run the captured device part; ``st.data`` gets its products."""
        capture_launch(self.graph, self.ws.frame.device)
        st.data.update(self.products)


class BatchGraph:
    """The device parts of B frames of one shape in one captured graph: B workspaces (one
    per frame, their ``frame`` arrays views of one (B, ...) device array, so that the batch
    is one upload), each frame's launches on a stream of its own on CUDA (forked from the
    capturing stream and joined back), so that the graph has B independent branches that
    the GPU runs side by side: the latency-bound one-block kernels of one frame (the line
    merge, the VP's solve) overlap the other frames' work. On the CPU device the frames are
    captured one after the other (Warp's CPU graphs, for the tests).

    Like :class:`FrameGraph`, valid until a workspace's point list grows.
    """

    def __init__(self, workspaces: list, frames: Any, states: list, batch: Any):
        """Upload ``batch``, then capture the device parts of ``states`` (``states[i].buffers``
        is ``workspaces[i]``, whose ``frame`` is the view ``frames[i]``); the first state's
        device part runs before the capture (it loads the kernels)."""
        wp = init()
        dev = frames.device
        self.ws, self.frames = workspaces, frames
        self.points = [w.hough.points for w in workspaces]
        self.staging, self._host_view = _staging(frames)
        self.streams = [] if dev.is_cpu else [wp.Stream(dev) for _ in workspaces]
        self._event = None if dev.is_cpu else wp.Event(dev)
        self.upload(batch)
        FrameGraph._device_part(states[0])
        scratch = [State(s.preset, s.frame, s.work_shape, camera=s.camera, device=s.device, buffers=s.buffers)
                   for s in states]
        with capture_scope(dev), wp.ScopedCapture(device=dev, force_module_load=False) as cap:
            self._branches(scratch)
        self.graph = cap.graph
        self.products = [dict(s.data) for s in scratch]

    def _branches(self, states: list) -> None:
        if not self.streams:
            for st in states:
                FrameGraph._device_part(st)
            return
        wp = init()
        main = wp.get_stream(self.frames.device)
        for st, stream in zip(states, self.streams):
            with wp.ScopedStream(stream, sync_enter=True):  # the fork: waits for the capture's start
                FrameGraph._device_part(st)
        for stream in self.streams:  # the join: the capture ends after every branch
            main.wait_stream(stream)

    def valid(self) -> bool:
        return all(w.hough.points is p for w, p in zip(self.ws, self.points))

    def upload(self, frames: Any) -> None:
        """The B frames (one (B, ...) array or a sequence of frames, numpy or Warp arrays on
        this device) into the workspaces: one copy per batch where the frames are one array."""
        _upload_batch(self.frames, self.staging, self._host_view, frames)

    def replay(self, states: list) -> None:
        """Queue the captured device parts; each ``states[i].data`` gets frame i's products.
        On CUDA an event recorded after the graph is what each frame's read-back waits for
        (not the whole device: the next chunk's graph may be running by then)."""
        wp = init()
        capture_launch(self.graph, self.frames.device)
        if self.streams:
            event = wp.get_stream(self.frames.device).record_event(self._event)
            for w in self.ws:  # (the default preset's first read; others wait for the device)
                if w.segments is not None:
                    w.segments.mirror.event = event
        for st, products in zip(states, self.products):
            st.data.update(products)


class BatchedGraph:
    """The device part of B frames as one chain of batched launches (:func:`batch_device_part`
    on a workspace of ``batch`` B), captured once (a CUDA graph of ~55 nodes whatever B; a
    Warp CPU graph on the CPU device) and replayed for every later batch: one upload of the
    B frames through pinned memory, one replay, and per frame a host part that reads its
    rows of the batch's one read-back. Fewer frames than B run in the first slots (the
    rest compute what they last held, unread). Valid until the point list grows."""

    def __init__(self, ws: Workspace, st: State, frames: Any):
        """Upload ``frames`` (<= B), run the device part once (this loads the kernels), then
        capture it; ``st`` gives the preset and the camera (the device VP runs without one)."""
        wp = init()
        dev = ws.frame.device
        self.ws = ws
        self.points = ws.hough.points
        self.staging, self._host_view = _staging(ws.frame)
        self._event = None if dev.is_cpu else wp.Event(dev)
        self.upload(frames)
        vp = ws.vp is not None and st.camera is None
        batch_device_part(ws, st, vp)
        with capture_scope(dev), wp.ScopedCapture(device=dev, force_module_load=False) as cap:
            #: the frames' pending segments and VPs (None: the VP on the host), read per replay
            self.segments, self.vps = batch_device_part(ws, st, vp and ws.vp is not None)
        self.graph = cap.graph

    def valid(self) -> bool:
        return self.ws.hough.points is self.points

    def upload(self, frames: Any) -> None:
        """Frames 0..n-1 of the batch (one (n, ...) array or a sequence; numpy or Warp)."""
        _upload_batch(self.ws.frame, self.staging, self._host_view, frames)

    def replay(self) -> None:
        """Queue the captured device part; on CUDA the frames' read-backs wait for an event
        recorded after it (not for the device: the next chunk may run by then)."""
        wp = init()
        capture_launch(self.graph, self.ws.frame.device)
        if self._event is not None:
            event = wp.get_stream(self.ws.frame.device).record_event(self._event)
            self.ws.segments.mirror.event = event


def read_batch(g: BatchedGraph, n: int) -> list[dict | None]:
    """The products of frames 0..n-1 of the last replay of ``g``, one dict a frame
    (``segments``, ``lines`` and, with the VP on the device, ``device_vp``; the VPs of the
    batch made together, ``vp_device.estimates``), None for a frame whose edge pixels
    overflowed the point list (its segments are then incomplete). One wait for the replay,
    one read of the frames' segments and one of their VPs."""
    from .segments import results
    from .vp_device import estimates

    cap = g.ws.hough.capacity
    out = [None if p.total > cap else {"segments": segs, "lines": segs.as_lines()}
           for p, segs in zip(g.segments[:n], results(g.segments[:n]))]
    if g.vps is not None:
        for d, est in zip(out, estimates(g.vps[:n], wait=False)):
            if d is not None:
                d["device_vp"] = est
    return out


def batched(p: Preset) -> bool:
    """The preset's device part runs as one chain of batched launches (:class:`BatchedGraph`):
    the default preset's stages (a fused Q8 Gaussian and Sobel, thinned edges, gated dual
    votes, the device lines and their segments)."""
    return _fusable(p) and p.edges == "nms" and p.hough == "dual" and p.segments and not p.refine


def batch_device_part(ws: Workspace, st: State, vp: bool) -> tuple:
    """The device part of ``ws.batch`` frames (``ws`` from ``Workspace.allocate(...,
    batch=B)``, its ``frame`` uploaded; ``st`` a state of the batch's first frame, for the
    preset and the shapes): each step one launch (or a few) for all frames, the same
    kernels as a single frame's. The segments' and (with ``vp``) the device VP's
    read-backs are queued at the end: returns the frames' PendingSegments and PendingVP
    (None without ``vp``); capturable."""
    p = st.preset
    src = ws.frame
    if ws.small is not None:
        _ops._launch_resize(src, ws.small, "area", batched=True)
        src = ws.small
    if src.ndim == 4:
        _ops._launch_gray(src, ws.gray, 0, batched=True)
        src = ws.gray
    _ops._launch_blur_sobel(src, ws.gauss_q8, 4, ws.sobel_d, ws.sobel_s, ws.denoised, ws.gx, ws.gy, batched=True)
    _ops._launch_nms_edges(ws.gx, ws.gy, ws.edges, p.edge_threshold, batched=True)
    _hough._compact_batch(ws.hough, ws.edges, ws.gx, ws.gy)
    lines_args = _hough._device_lines_args(ws.hough, **_peak_args(p))
    _hough._votes_batch(ws.hough, _hough._gate_sin2(p.gate_deg), list_at=lines_args[0])  # (cells listed at t)
    dl = _hough._launch_device_lines(ws.hough, *lines_args)
    pts = _hough.EdgePoints(ws.hough.points, ws.hough.grads, ws.hough.counts)
    seg = _segments.device_segments(dl, pts, st.work_shape, workspace=ws.segments, **segment_options(st, ws.gx, ws.gy))
    if not vp or ws.vp is None:
        return seg, None
    batch_state = State(p, st.frame, st.work_shape, camera=None, device=st.device, buffers=ws)
    return seg, _segments_vp(batch_state, batch=True)


#: The Warp implementation of each stage of :data:`vpaccel.stages.STAGES`, by name.
STAGE_FUNCTIONS = {
    "image resizing": _resize_warp,
    "noise removal": _denoise_warp,
    "image gradients": _gradients_warp,
    "thresholding": _threshold_warp,
    "Hough detection": _hough_warp,
    "vanishing point": _vp_warp,
}

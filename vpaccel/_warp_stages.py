"""The Warp side of :data:`vpaccel.stages.STAGES`: each stage's launches on a detector's
preallocated buffers (no per-frame allocation after the first frame; the Hough stage's
point list grows once if a frame overflows it).

Imported on the first Warp stage only (``vpaccel.stages`` itself imports no Warp code), so
that the OpenCV/numpy path never loads Warp. The host steps between launches are the public
ops' own (``vpaccel.core``): peaks, lines, refinement fits and segment fits are computed
by the same functions the public ops call, with the same options
(:class:`~vpaccel.core.hough.PeakOptions`, ``RefineOptions``, ``PolarOptions``,
:class:`~vpaccel.core.segments.SegmentOptions`).
"""

from __future__ import annotations

import math

import numpy as np

from . import hough as _hough
from . import imgproc as _ops
from . import segments as _segments
from .core.hough import PeakOptions, PolarOptions, RefineOptions
from .core.segments import SegmentOptions
from .stages import Preset, State, _hough_stage

__all__ = ["STAGE_FUNCTIONS", "hough_buffers"]

_PEAK = PeakOptions()
_POLAR = PolarOptions()
_REFINE = RefineOptions()
_SEG = SegmentOptions()


def _resize_warp(st: State) -> None:
    b, d = st.buffers, st.data
    src = b["frame"]
    if src.shape[:2] != st.work_shape:
        _ops._launch_resize(src, b["small"], "area")
        src = b["small"]
    d["small"] = src
    if src.ndim == 3:
        _ops._launch_gray(src, b["gray"], 0)
        d["gray"] = b["gray"]
    else:
        d["gray"] = src


def _denoise_warp(st: State) -> None:
    p, b, d = st.preset, st.buffers, st.data
    src = d["gray"]
    if p.median_ksize:
        _ops._launch_median(src, b["median"], p.median_ksize)
        src = b["median"]
    if p.gauss_ksize > 1:
        _ops._launch_gaussian_u8(src, b["tmp_i32"], b["denoised"], b["gauss_q8"], b["gauss_q8"], 4)
        src = b["denoised"]
    d["denoised"] = src


def _gradients_warp(st: State) -> None:
    b, d = st.buffers, st.data
    src = d["denoised"]
    _ops._launch_sep(src, b["tmp_f32"], b["gx"], b["sobel_d"], b["sobel_s"], 4, 0.0, 0.0)
    _ops._launch_sep(src, b["tmp_f32"], b["gy"], b["sobel_s"], b["sobel_d"], 4, 0.0, 0.0)
    d["gx"], d["gy"] = b["gx"], b["gy"]


def _threshold_warp(st: State) -> None:
    p, b, d = st.preset, st.buffers, st.data
    if p.edges == "thesis":
        _ops._launch_thesis_edges(d["gy"], b["amax"], b["edges"], p.thesis_level)
    else:
        _ops._launch_nms_edges(d["gx"], d["gy"], b["edges"], p.edge_threshold)
    d["edges"] = b["edges"]


#: Edge-point capacity of a detector, as a share of the working pixels, by ``Preset.edges``:
#: thinned edges are a few percent of the pixels; the thesis's unthinned |gy| bands are
#: dense (31% on the long-lines frame of tests/test_detect.py) and cost 8 bytes a pixel
#: (points only, for the polar Hough). A frame with more edge pixels grows the list to
#: every pixel (once) and is redone, so that no point is lost (the public
#: ``compact_edges`` and ``hough_polar`` store every pixel).
_POINT_SHARE = {"nms": 0.25, "thesis": 1.0}


def _seg_args(p: Preset, lines, shape, scale):
    d = _SEG
    return _segments._check_segment_args(
        lines, shape, p.seg_distance, p.seg_angle_deg, d.bin_px, p.seg_max_gap, p.seg_min_length, p.seg_min_fill,
        d.max_runs, d.weights, d.weight_scale, d.min_support, d.merge_px, d.merge_deg, d.merge_overlap, scale)


def _point_buffers(wp, dev, capacity: int, with_grads: bool) -> dict:
    """The edge-point list of ``capacity`` points (and their gradients)."""
    b = {"points": wp.empty(capacity, dtype=wp.vec2i, device=dev)}
    if with_grads:
        b["grads"] = wp.empty(capacity, dtype=wp.vec2f, device=dev)
    return b


def hough_buffers(wp, dev, shape: tuple[int, int], p: Preset, capacity: int | None = None) -> dict:
    """Buffers of the Hough stage for a working image ``shape`` and preset ``p``.

    Edge points (``capacity``, default the ``_POINT_SHARE`` of the pixels for ``p.edges``), the run counts of
    the compaction, one int32 ``counts`` array (edge total, peaks of space 0, of space 1),
    the accumulators, the candidate-peak tables, and for segments / refinement the line
    tables sized for ``p.max_lines``. On CUDA, pinned host mirrors of what comes back.
    """
    h, w = shape
    ml = p.max_lines
    cap_pk = _PEAK.capacity
    if capacity is None:
        capacity = max(1, int(math.ceil(_POINT_SHARE.get(p.edges, 1.0) * h * w)))
    dual = p.hough != "polar"
    b = _point_buffers(wp, dev, capacity, dual)
    nrun = h * _hough._n_chunks(w)
    b["runc"] = wp.empty(nrun, dtype=wp.int32, device=dev)
    b["runo"] = wp.empty(nrun, dtype=wp.int32, device=dev)
    b["counts"] = wp.zeros(3, dtype=wp.int32, device=dev)
    host = {"counts": (3, wp.int32)}
    if dual:
        geo = _hough.dual_geometry(shape, slope_steps=p.slope_steps, intercept_step=p.intercept_step)
        b["geometry"] = geo
        spaces = (0, 1)
        for s in spaces:
            b[f"acc{s}"] = wp.zeros(geo.shape(s), dtype=wp.int32, device=dev)
    else:
        geo = _hough.polar_geometry(shape, rho=p.rho, theta=p.theta, min_theta=_POLAR.min_theta,
                                    max_theta=_POLAR.max_theta)
        b["geometry"] = geo
        _, tc, ts = geo.tables()
        b["tab_cos"] = wp.array(tc, dtype=wp.float32, device=dev)
        b["tab_sin"] = wp.array(ts, dtype=wp.float32, device=dev)
        spaces = (0,)
        b["acc0"] = wp.zeros((geo.numangle, geo.numrho), dtype=wp.int32, device=dev)
    for s in spaces:
        b[f"cells{s}"] = wp.empty(cap_pk, dtype=wp.vec2i, device=dev)
        b[f"pv{s}"] = wp.empty(cap_pk, dtype=wp.int32, device=dev)
        b[f"hood{s}"] = wp.empty((cap_pk, 9), dtype=wp.int32, device=dev)
        host.update({f"cells{s}": (cap_pk, wp.vec2i), f"pv{s}": (cap_pk, wp.int32),
                     f"hood{s}": ((cap_pk, 9), wp.int32)})
    if dual and p.refine:
        b["rlines"] = wp.empty(ml, dtype=wp.vec3d, device=dev)
        b["rmom"] = wp.empty((ml, 6), dtype=wp.int64, device=dev)
        host["rmom"] = ((ml, 6), wp.int64)
    if dual and p.segments:
        a = _seg_args(p, np.zeros((0, 3)), shape, 1.0)
        R = a.max_runs
        b["slines"] = wp.empty(ml, dtype=wp.vec3d, device=dev)
        b["st0"] = wp.empty(ml, dtype=wp.float64, device=dev)
        b["hist"] = wp.empty((ml, a.nbins), dtype=wp.int32, device=dev)
        b["runs"] = wp.empty((ml, R), dtype=wp.vec2i, device=dev)
        b["nruns"] = wp.empty(ml, dtype=wp.int32, device=dev)
        b["smom"] = wp.empty((ml * R, _segments._NMOM), dtype=wp.int64, device=dev)
        b["gdummy"] = wp.empty((1, 1), dtype=wp.float32, device=dev)
        host.update({"runs": ((ml, R), wp.vec2i), "nruns": (ml, wp.int32),
                     "smom": ((ml * R, _segments._NMOM), wp.int64)})
    b["host"] = {} if dev.is_cpu else {k: wp.empty(shp, dtype=dt, device="cpu", pinned=True)
                                        for k, (shp, dt) in host.items()}
    return b


def _fetch(b: dict, *items: tuple[str, int]) -> list[np.ndarray]:
    """The first ``n`` rows of each device buffer ``b[name]`` as host numpy copies; on CUDA
    through the preallocated pinned mirrors, with one synchronisation for all."""
    dev = b["counts"].device
    if dev.is_cpu:  # CPU arrays alias host memory: copy out before the next frame overwrites them
        return [b[k][:n].numpy().copy() for k, n in items]
    wp = _hough.wp
    for k, n in items:
        if n:
            wp.copy(b["host"][k][:n], b[k][:n])
    wp.synchronize_device(dev)
    return [b["host"][k][:n].numpy().copy() for k, n in items]


def _compact_warp(b: dict, d: dict, with_grads: bool):
    """Compaction into the point list; returns the launch size of the point kernels, or
    None when the list overflowed (known here on the CPU, whose launches are synchronous;
    on CUDA the caller checks the total with the peaks)."""
    pts = b["points"]
    total = b["counts"][0:1]
    _hough._launch_compact(d["edges"], d["gx"] if with_grads else None, d["gy"] if with_grads else None, b["runc"],
                           b["runo"], pts, b["grads"] if with_grads else None, total)
    if not pts.device.is_cpu:
        return pts.shape[0]  # threads past the device count return (as the public ops launch)
    n = int(total.numpy()[0])
    return None if n > pts.shape[0] else n


def _peaks_from(b: dict, s: int, n: int, k: int, how: str) -> _hough.Peaks:
    """``hough_peaks``'s host step on the candidate table of space ``s`` (``n`` found)."""
    shape = tuple(b[f"acc{s}"].shape)
    m = min(n, b[f"cells{s}"].shape[0])
    if m == 0:
        return _hough._finish_peaks(0, np.zeros((0, 2), np.int32), np.zeros(0, np.int32), np.zeros((0, 9), np.int32),
                                    k, how, shape)
    cells, pv, hood = _fetch(b, (f"cells{s}", m), (f"pv{s}", m), (f"hood{s}", m))
    return _hough._finish_peaks(n, cells, pv, hood, k, how, shape)


def _refine_warp(b: dict, lines: _hough.Lines, n_launch: int) -> _hough.Lines:
    """``refine_lines(lines, points, count, grads)`` with its defaults, on the buffers."""
    abc, votes, dist, ang, it, wmode, ws, ms, sc = _hough._check_refine_args(lines, *_REFINE, 1.0)
    cos2 = math.cos(math.radians(ang)) ** 2
    wscale = ws if wmode == "gradient" else 0.0
    L = abc.shape[0]
    support = np.zeros(L, np.int64)
    if L and n_launch:
        mom, wl = b["rmom"][:L], b["rlines"][:L]
        for _ in range(it):
            mom.zero_()
            wl.assign(abc)
            _hough._launch_line_moments(b["points"], b["grads"], True, b["counts"][0:1], wl, dist, cos2, wscale, mom,
                                        n_launch)
            abc, support = _hough._fit_moments(_fetch(b, ("rmom", L))[0], abc, ms)
    return _hough.Lines(_hough._scale_lines(abc, sc), votes, support)


def _segments_warp(st: State, lines: _hough.Lines, n_launch: int):
    """``line_segments(lines, points, ...)`` as the stage calls it, on the buffers."""
    p, b, d = st.preset, st.buffers, st.data
    a = _seg_args(p, lines, st.work_shape, st.scale)
    L = a.abc.shape[0]
    if L == 0:
        return _segments._empty()
    sub = p.seg_subpixel
    q = _segments.SUBPIXEL_STEPS if sub else 1
    R = a.max_runs
    t0 = _segments._origins(a.abc, a.shape, a.bin_px)
    wl, wt0 = b["slines"][:L], b["st0"][:L]
    wl.assign(a.abc)
    wt0.assign(t0)
    gxi, gyi = (d["gx"], d["gy"]) if sub else (b["gdummy"], b["gdummy"])
    wscale = a.weight_scale if a.wmode == "gradient" else 0.0
    _segments._launch_segments(b["points"], b["grads"], True, b["counts"][0:1], wl, wt0, a.tol, a.cos2, wscale,
                               a.bin_px, a.max_gap, a.min_bins, a.min_fill, _segments._moment_origin(a.shape), gxi,
                               gyi, sub, q, b["hist"][:L], b["runs"][:L], b["nruns"][:L], b["smom"][:L * R],
                               n_launch)
    mom, runs, nruns = _fetch(b, ("smom", L * R), ("runs", L), ("nruns", L))
    return _segments._finish(mom, runs.reshape(L, R, 2), nruns, a, t0, q)


def _hough_warp_once(st: State) -> bool:
    """One try of the stage on the buffers; False when the edge points overflowed."""
    p, b, d = st.preset, st.buffers, st.data
    t, r, k, _, how = _hough._check_peak_args(p.peak_threshold, p.peak_radius, p.max_lines, _PEAK.capacity,
                                              _PEAK.refine)
    dual = p.hough != "polar"
    spaces = (0, 1) if dual else (0,)
    b["counts"].zero_()
    for s in spaces:
        b[f"acc{s}"].zero_()
    n_launch = _compact_warp(b, d, dual)
    if n_launch is None:
        return False
    geo = b["geometry"]
    if dual:
        ml = p.max_lines
        k = 4 * ml  # hough_lines: 4 x max_lines peaks per space
        sin2 = _hough._gate_sin2(p.gate_deg)
        _hough._launch_dual(b["points"], b["counts"][0:1], geo, b["acc0"], b["acc1"], n_launch,
                            grads=b["grads"] if sin2 is not None else None, sin2=sin2)
    else:
        _hough._launch_polar(b["points"], b["counts"][0:1], b["tab_cos"], b["tab_sin"], geo.rho_offset, b["acc0"],
                             n_launch)
    for s in spaces:
        _hough._launch_peaks(b[f"acc{s}"], t, r, b["counts"][s + 1:s + 2], b[f"cells{s}"], b[f"pv{s}"], b[f"hood{s}"])
    counts = _fetch(b, ("counts", 3))[0]
    if counts[0] > b["points"].shape[0]:
        return False
    pk = [_peaks_from(b, s, int(counts[s + 1]), k, how) for s in spaces]
    if not dual:
        d["lines"] = _hough.lines_from_peaks(pk[0], geo, scale=st.scale, max_lines=p.max_lines)
        return True
    lines = _hough.lines_from_peaks(tuple(pk), geo, max_lines=ml)
    if p.refine:
        lines = (_refine_warp(b, lines, n_launch) if lines.lines.shape[0]
                 else _hough.Lines(lines.lines, lines.votes, np.zeros(0, np.int64)))
    scale = 1.0 if p.segments else st.scale
    lines = _hough.Lines(_hough._scale_lines(lines.lines, _hough._check_scale(scale)), lines.votes, lines.support)
    if p.segments:
        seg = _segments_warp(st, lines, n_launch)
        d["segments"] = seg
        lines = seg.as_lines()
    d["lines"] = lines
    return True


def _hough_warp(st: State) -> None:
    """The stage on the detector's buffers (``_hough_buffers``); without them (a state
    built by hand), the public ops, which allocate their own."""
    b = st.buffers
    if "counts" not in b:
        _hough_stage(st, _hough, _segments)  # Warp arrays in: every op runs on their device
        return
    while not _hough_warp_once(st):
        # more edge pixels than the list holds: hold every pixel from now on and redo
        h, w = st.work_shape
        b.update(_point_buffers(_hough.wp, b["points"].device, h * w, "grads" in b))


#: The Warp implementation of each stage of :data:`vpaccel.stages.STAGES`, by name.
STAGE_FUNCTIONS = {
    "image resizing": _resize_warp,
    "noise removal": _denoise_warp,
    "image gradients": _gradients_warp,
    "thresholding": _threshold_warp,
    "Hough detection": _hough_warp,
}

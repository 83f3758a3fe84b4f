"""The pipeline as a list of stages, shared by the detector, the tests and the benchmarks.

Stage names are the rows of the thesis's Table 7.1 (image resizing, noise removal, image
gradients, thresholding, Hough detection) plus the vanishing-point step. Each stage has
two implementations with the same inputs and outputs:

* ``warp(state)``: Warp kernels on the detector's device, writing into the detector's
  preallocated buffers (no per-frame allocation after the first frame; the Hough stage's
  point list grows once if a frame overflows it);
* ``reference(state)``: the OpenCV/numpy twins of :mod:`vpaccel.reference`, on the CPU.

A ``state`` is a :class:`State`: the frame, the preset, the per-frame products named by
``STAGE_OUTPUTS`` and, for Warp, the buffers. ``Detector`` runs the stages in order; a
test compares each stage's output between the two implementations; a benchmark times one
stage on a state prepared by the stages before it.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from . import hough as _hough
from . import imgproc as _ops
from . import reference as _ref
from . import segments as _segments
from .reference import hough as _ref_hough
from .reference import segments as _ref_segments
from .vp import vp_robust, vp_thesis

__all__ = ["Preset", "PRESETS", "Stage", "STAGES", "STAGE_OUTPUTS", "State", "stage"]


@dataclass(frozen=True)
class Preset:
    """Parameters of one pipeline.

    ``work_width``: frames wider than this are shrunk to it (INTER_AREA, aspect kept)
    before anything else, and lines and VP are reported in the input's pixels; ``r``
    multiplies the width instead (the thesis's resolution factor) when ``work_width`` is
    None. ``median_ksize`` 0 skips the median. ``edges`` is ``"thesis"`` (|gy|8u >= 10)
    or ``"nms"`` (|g| >= ``edge_threshold``, thinned). ``hough`` is ``"dual"`` (two
    Cartesian spaces, optional gradient gating) or ``"polar"`` (OpenCV's accumulator).
    ``segments`` (dual Hough only): the Hough lines are candidates, split into fitted
    segments by :func:`vpaccel.segments.line_segments` with the ``seg_*`` parameters
    (``seg_subpixel``: fits on sub-pixel edge positions), and the segments are the stage's
    lines (``votes`` their point counts). ``vp`` is ``"robust"`` or ``"thesis"``.
    """

    name: str
    work_width: int | None = 640
    r: float = 1.0
    median_ksize: int = 0
    gauss_ksize: int = 5
    edges: str = "nms"
    edge_threshold: float = 60.0
    thesis_level: int = 10
    hough: str = "dual"
    slope_steps: int = 256
    intercept_step: float = 1.0
    gate_deg: float | None = 4.0
    rho: float = 1.0
    theta: float = np.pi / 180
    peak_threshold: int = 25
    peak_radius: int = 2
    max_lines: int = 48
    refine: bool = True
    segments: bool = False
    seg_distance: float = 1.0
    seg_angle_deg: float = 6.0
    seg_max_gap: float = 3.0
    seg_min_length: float = 12.0
    seg_min_fill: float = 0.3
    seg_subpixel: bool = True
    vp: str = "robust"


PRESETS: dict[str, Preset] = {
    # Segments from up to 128 unrefined candidate lines (the segments are fitted anyway; the
    # refinement changed nothing measurable and cost 1.5 ms), fitted on sub-pixel edge
    # positions: bench/eval_accuracy.py, 60 renders at 576x324, VP error 0.73 -> 0.38 px
    # median, 2.0 -> 0.92 px p90; YUD 78% -> 94% within 3 degrees (corridor and near-axis
    # photos 100%). Pixel positions: 0.41 px / 1.12 px on the renders.
    "default": Preset("default", peak_threshold=15, max_lines=128, refine=False, segments=True),
    # The thesis's pipeline and parameters (THESIS-NOTES.md section 1): median 7, Gaussian
    # 9x9, Sobel, |gy|8u >= 10, Hough with rho 1 px, theta 1 degree, 250 votes; full
    # lines stand in for HoughLinesP's segments; the thesis's VP rule.
    "thesis": Preset(
        "thesis", work_width=None, r=1.0, median_ksize=7, gauss_ksize=9, edges="thesis",
        hough="polar", gate_deg=None, peak_threshold=250, peak_radius=2, max_lines=64, refine=False, vp="thesis",
    ),
}

#: What each stage adds to the state (by key); the tests compare these between backends.
STAGE_OUTPUTS = {
    "image resizing": ("small", "gray"),
    "noise removal": ("denoised",),
    "image gradients": ("gx", "gy"),
    "thresholding": ("edges",),
    "Hough detection": ("lines",),
    "vanishing point": ("vp",),
}


@dataclass
class State:
    """One frame in flight: the frame, the preset, the products of the stages so far.

    ``data`` maps a product name (``STAGE_OUTPUTS``) to numpy (reference) or Warp arrays
    (warp); ``lines`` and ``vp`` are host objects on both. ``buffers`` are the Warp
    detector's preallocated arrays (empty for the reference).
    """

    preset: Preset
    frame: Any
    work_shape: tuple[int, int]
    camera: Any = None
    device: Any = None
    buffers: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)

    @property
    def scale(self) -> tuple[float, float]:
        """Input pixels per working pixel, (x, y)."""
        h, w = self.frame.shape[:2]
        return (w / self.work_shape[1], h / self.work_shape[0])


@dataclass(frozen=True)
class Stage:
    name: str
    warp: Callable[[State], None]
    reference: Callable[[State], None]


# ----------------------------------------------------------------------------- image resizing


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


def _resize_ref(st: State) -> None:
    d = st.data
    src = st.frame
    if src.shape[:2] != st.work_shape:
        src = _ref.resize(src, (st.work_shape[1], st.work_shape[0]), interpolation="area")
    d["small"] = src
    d["gray"] = _ref.to_gray(src) if src.ndim == 3 else src


# ----------------------------------------------------------------------------- noise removal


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


def _denoise_ref(st: State) -> None:
    p, d = st.preset, st.data
    src = d["gray"]
    if p.median_ksize:
        src = _ref.median_blur(src, p.median_ksize)
    if p.gauss_ksize > 1:
        src = _ref.gaussian_blur(src, p.gauss_ksize, 0.0)
    d["denoised"] = src


# ----------------------------------------------------------------------------- image gradients


def _gradients_warp(st: State) -> None:
    b, d = st.buffers, st.data
    src = d["denoised"]
    _ops._launch_sep(src, b["tmp_f32"], b["gx"], b["sobel_d"], b["sobel_s"], 4, 0.0, 0.0)
    _ops._launch_sep(src, b["tmp_f32"], b["gy"], b["sobel_s"], b["sobel_d"], 4, 0.0, 0.0)
    d["gx"], d["gy"] = b["gx"], b["gy"]


def _gradients_ref(st: State) -> None:
    d = st.data
    d["gx"] = _ref.sobel(d["denoised"], dx=1, dy=0)
    d["gy"] = _ref.sobel(d["denoised"], dx=0, dy=1)


# ----------------------------------------------------------------------------- thresholding


def _threshold_warp(st: State) -> None:
    p, b, d = st.preset, st.buffers, st.data
    if p.edges == "thesis":
        _ops._launch_thesis_edges(d["gy"], b["amax"], b["edges"], p.thesis_level)
    else:
        _ops._launch_nms_edges(d["gx"], d["gy"], b["edges"], p.edge_threshold)
    d["edges"] = b["edges"]


def _threshold_ref(st: State) -> None:
    p, d = st.preset, st.data
    if p.edges == "thesis":
        d["edges"] = _ref.thesis_edges(d["gy"], level=p.thesis_level)
    else:
        d["edges"] = _ref.nms_edges(d["gx"], d["gy"], threshold=p.edge_threshold)


# ----------------------------------------------------------------------------- Hough detection


def _hough_stage(st: State, mod, seg_mod) -> None:
    p, d = st.preset, st.data
    if p.hough == "polar":
        polar = mod.hough_polar(d["edges"], rho=p.rho, theta=p.theta)
        peaks = mod.hough_peaks(polar.votes, threshold=p.peak_threshold, radius=p.peak_radius, max_peaks=p.max_lines)
        lines = mod.lines_from_peaks(peaks, polar.geometry, scale=st.scale, max_lines=p.max_lines)
    else:
        pts = mod.compact_edges(d["edges"], gx=d["gx"], gy=d["gy"])
        lines = mod.hough_lines(
            pts.points, st.work_shape, count=pts.count, grads=pts.grads, slope_steps=p.slope_steps,
            intercept_step=p.intercept_step, gate_deg=p.gate_deg, threshold=p.peak_threshold,
            radius=p.peak_radius, max_lines=p.max_lines, refine=p.refine, scale=1.0 if p.segments else st.scale,
        )
        if p.segments:
            # the Hough lines are candidates; their segments are the evidence
            seg = seg_mod.line_segments(
                lines, pts.points, st.work_shape, count=pts.count, grads=pts.grads, distance=p.seg_distance,
                max_angle_deg=p.seg_angle_deg, max_gap=p.seg_max_gap, min_length=p.seg_min_length,
                min_fill=p.seg_min_fill, gx=d["gx"] if p.seg_subpixel else None,
                gy=d["gy"] if p.seg_subpixel else None, scale=st.scale,
            )
            d["segments"] = seg
            lines = seg.as_lines()
    d["lines"] = lines


# The Warp side runs the ops' ``_launch_*`` functions on the detector's buffers
# (``_hough_buffers``) and repeats the host steps of the public ops it stands for
# (``compact_edges``, ``hough_lines``, ``hough_polar``, ``hough_peaks``, ``lines_from_peaks``,
# ``line_segments``) with those ops' default options, so that its results are theirs.


def _keyword_defaults(fn) -> dict:
    return {k: v.default for k, v in inspect.signature(fn).parameters.items() if v.kind is v.KEYWORD_ONLY}


_PEAK_DEFAULTS = _keyword_defaults(_hough.hough_peaks)
_POLAR_DEFAULTS = _keyword_defaults(_hough.hough_polar)
_REFINE_DEFAULTS = _keyword_defaults(_hough.refine_lines)
_SEG_DEFAULTS = _keyword_defaults(_segments.line_segments)
#: Edge-point capacity of a detector, as a share of the working pixels, by ``Preset.edges``:
#: thinned edges are a few percent of the pixels; the thesis's unthinned |gy| bands are
#: dense (31% on the long-lines frame of tests/test_detect.py) and cost 8 bytes a pixel
#: (points only, for the polar Hough). A frame with more edge pixels grows the list to
#: every pixel (once) and is redone, so that no point is lost (the public
#: ``compact_edges`` and ``hough_polar`` store every pixel).
_POINT_SHARE = {"nms": 0.25, "thesis": 1.0}


def _seg_args(p: Preset, lines, shape, scale):
    d = _SEG_DEFAULTS
    return _segments._check_segment_args(
        lines, shape, p.seg_distance, p.seg_angle_deg, d["bin_px"], p.seg_max_gap, p.seg_min_length, p.seg_min_fill,
        d["max_runs"], d["weights"], d["weight_scale"], d["min_support"], d["merge_px"], d["merge_deg"],
        d["merge_overlap"], scale)


def _point_buffers(wp, dev, capacity: int, with_grads: bool) -> dict:
    """The edge-point list of ``capacity`` points (and their gradients)."""
    b = {"points": wp.empty(capacity, dtype=wp.vec2i, device=dev)}
    if with_grads:
        b["grads"] = wp.empty(capacity, dtype=wp.vec2f, device=dev)
    return b


def _hough_buffers(wp, dev, shape: tuple[int, int], p: Preset, capacity: int | None = None) -> dict:
    """Buffers of the Hough stage for a working image ``shape`` and preset ``p``.

    Edge points (``capacity``, default the ``_POINT_SHARE`` of the pixels for ``p.edges``), the run counts of
    the compaction, one int32 ``counts`` array (edge total, peaks of space 0, of space 1),
    the accumulators, the candidate-peak tables, and for segments / refinement the line
    tables sized for ``p.max_lines``. On CUDA, pinned host mirrors of what comes back.
    """
    h, w = shape
    ml = p.max_lines
    cap_pk = _PEAK_DEFAULTS["capacity"]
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
        geo = _hough.polar_geometry(shape, rho=p.rho, theta=p.theta, min_theta=_POLAR_DEFAULTS["min_theta"],
                                    max_theta=_POLAR_DEFAULTS["max_theta"])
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
    r = _REFINE_DEFAULTS
    abc, votes, dist, ang, it, wmode, ws, ms, sc = _hough._check_refine_args(
        lines, r["distance"], r["max_angle_deg"], r["iterations"], r["weights"], r["weight_scale"],
        r["min_support"], 1.0)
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
    t, r, k, _, how = _hough._check_peak_args(p.peak_threshold, p.peak_radius, p.max_lines, _PEAK_DEFAULTS["capacity"],
                                              _PEAK_DEFAULTS["refine"])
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


def _hough_ref(st: State) -> None:
    _hough_stage(st, _ref_hough, _ref_segments)


# ----------------------------------------------------------------------------- vanishing point


def _vp(st: State) -> None:
    p, d = st.preset, st.data
    lines = d["lines"]
    h, w = st.frame.shape[:2]
    if p.vp == "thesis":
        d["vp"] = vp_thesis(lines.lines)
    elif "segments" in d:
        # a segment weighs the geometric mean of its length and its gradient support: length
        # alone trusts faint texture, support alone short strong edges (measured on renders,
        # pixel positions, length / support / mean: 0.50 / 0.38 / 0.42 px median; YUD
        # near-axis 100% / 94% / 100% within 3 degrees).
        # Candidate pairs from the 48 strongest (80 by default): the same VPs on renders and
        # YUD, and the worst frames (over 100 segments of floor tiles) 32 -> 13 ms on one core
        seg = d["segments"]
        d["vp"] = vp_robust(seg.lines, np.sqrt(seg.lengths * seg.weights), points=seg.midpoints,
                            camera=st.camera, image_shape=(h, w), max_pair_lines=48)
    else:
        # Hough votes weigh lines better than refinement support (measured: 0.73 vs 1.16 px median on
        # renders, 78% vs 65% of YUD within 3 degrees)
        d["vp"] = vp_robust(lines.lines, lines.votes,
                            camera=st.camera, image_shape=(h, w))


STAGES: tuple[Stage, ...] = (
    Stage("image resizing", _resize_warp, _resize_ref),
    Stage("noise removal", _denoise_warp, _denoise_ref),
    Stage("image gradients", _gradients_warp, _gradients_ref),
    Stage("thresholding", _threshold_warp, _threshold_ref),
    Stage("Hough detection", _hough_warp, _hough_ref),
    Stage("vanishing point", _vp, _vp),
)


def stage(name: str) -> Stage:
    """The stage of that name (a row of the thesis's Table 7.1, or "vanishing point")."""
    for s in STAGES:
        if s.name == name:
            return s
    raise ValueError(f"`name` must be one of {', '.join(repr(s.name) for s in STAGES)}; got {name!r}")

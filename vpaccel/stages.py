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

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from . import reference as _ref
from ._checks import FLOAT32_MAX, INT32_MAX, check_choice, check_flag, check_int, check_ksize, check_number, describe
from .core.hough import MAX_INTERCEPT_STEP, MAX_RHO, MAX_SLOPE_STEPS, MIN_RHO, MIN_THETA
from .core.segments import MAX_DISTANCE as MAX_SEG_DISTANCE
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

    def __post_init__(self):
        """Checked once, here, so that a bad preset fails when it is made, naming the field
        (not frames later inside a kernel). Every field is checked; choices are kept in
        lower case and flags as ``bool``. Limits that depend on the frame size (the Hough
        spaces' size) are checked when a :class:`vpaccel.Detector` is made."""
        if not isinstance(self.name, str):
            raise TypeError(f"`name` must be a non-empty string; got {describe(self.name)}")
        if not self.name:
            raise ValueError("`name` must be a non-empty string; got ''")
        if self.work_width is not None:
            check_int(self.work_width, "work_width", lo=8)
        check_number(self.r, "r", positive=True, hi=4.0)
        if check_int(self.median_ksize, "median_ksize", lo=0):
            check_ksize(self.median_ksize, "median_ksize", lo=3, hi=255)
        if check_int(self.gauss_ksize, "gauss_ksize", lo=0) > 1:
            check_ksize(self.gauss_ksize, "gauss_ksize", lo=3, hi=31)
        for name, choices in _PRESET_CHOICES.items():
            object.__setattr__(self, name, check_choice(getattr(self, name), name, choices))
        for name in ("refine", "segments", "seg_subpixel"):  # (bool("no") is True)
            object.__setattr__(self, name, check_flag(getattr(self, name), name))
        check_number(self.edge_threshold, "edge_threshold", positive=True, hi=FLOAT32_MAX)
        check_int(self.thesis_level, "thesis_level", lo=0, hi=255)
        check_int(self.slope_steps, "slope_steps", lo=1, hi=MAX_SLOPE_STEPS)
        check_number(self.intercept_step, "intercept_step", positive=True, hi=MAX_INTERCEPT_STEP)
        if self.gate_deg is not None:
            check_number(self.gate_deg, "gate_deg", positive=True, hi=90.0)
        check_number(self.rho, "rho", lo=MIN_RHO, hi=MAX_RHO)
        check_number(self.theta, "theta", lo=MIN_THETA, hi=float(np.pi))
        check_int(self.peak_threshold, "peak_threshold", lo=1, hi=INT32_MAX)
        check_int(self.peak_radius, "peak_radius", lo=0, hi=32)
        check_int(self.max_lines, "max_lines", lo=1, hi=4096)
        if self.segments and self.hough == "polar":
            raise ValueError("`segments` needs `hough`='dual' (segments split the dual-space lines)")
        check_number(self.seg_distance, "seg_distance", positive=True, hi=MAX_SEG_DISTANCE)
        check_number(self.seg_angle_deg, "seg_angle_deg", lo=0.0, hi=90.0)
        check_number(self.seg_max_gap, "seg_max_gap", lo=0.0)
        check_number(self.seg_min_length, "seg_min_length", lo=0.0)
        check_number(self.seg_min_fill, "seg_min_fill", lo=0.0, hi=1.0)


#: The preset's fields that take one of a few words.
_PRESET_CHOICES = {"edges": ("nms", "thesis"), "hough": ("dual", "polar"), "vp": ("robust", "thesis")}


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
    (warp); ``lines`` and ``vp`` are host objects on both. ``buffers`` is the Warp
    detector's :class:`vpaccel._warp_stages.Workspace` (None for the reference, and for a
    state built by hand: the Warp ops then allocate their own).
    """

    preset: Preset
    frame: Any
    work_shape: tuple[int, int]
    camera: Any = None
    device: Any = None
    buffers: Any = None
    data: dict = field(default_factory=dict)

    def __post_init__(self):
        # (cheap checks: a Detector makes a State for every frame)
        if isinstance(self.preset, str):
            self.preset = PRESETS[check_choice(self.preset, "preset", tuple(PRESETS))]
        elif not isinstance(self.preset, Preset):
            raise TypeError(f"`preset` must be a Preset or one of {', '.join(PRESETS)}; got {describe(self.preset)}")
        shape = getattr(self.frame, "shape", None)
        if not isinstance(shape, tuple) or len(shape) not in (2, 3):
            raise TypeError(f"`frame` must be an (H, W) or (H, W, C) numpy or Warp array; got {describe(self.frame)}")
        ws = self.work_shape
        if not isinstance(ws, tuple) or len(ws) != 2:
            raise TypeError(f"`work_shape` must be a tuple (H, W); got {describe(ws)}")
        self.work_shape = (check_int(ws[0], "work_shape[0]", lo=1), check_int(ws[1], "work_shape[1]", lo=1))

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


def _resize_ref(st: State) -> None:
    d = st.data
    src = st.frame
    if src.shape[:2] != st.work_shape:
        src = _ref.resize(src, (st.work_shape[1], st.work_shape[0]), interpolation="area")
    d["small"] = src
    d["gray"] = _ref.to_gray(src) if src.ndim == 3 else src


# ----------------------------------------------------------------------------- noise removal


def _denoise_ref(st: State) -> None:
    p, d = st.preset, st.data
    src = d["gray"]
    if p.median_ksize:
        src = _ref.median_blur(src, p.median_ksize)
    if p.gauss_ksize > 1:
        src = _ref.gaussian_blur(src, p.gauss_ksize, 0.0)
    d["denoised"] = src


# ----------------------------------------------------------------------------- image gradients


def _gradients_ref(st: State) -> None:
    d = st.data
    d["gx"] = _ref.sobel(d["denoised"], dx=1, dy=0)
    d["gy"] = _ref.sobel(d["denoised"], dx=0, dy=1)


# ----------------------------------------------------------------------------- thresholding


def _threshold_ref(st: State) -> None:
    p, d = st.preset, st.data
    if p.edges == "thesis":
        d["edges"] = _ref.thesis_edges(d["gy"], level=p.thesis_level)
    else:
        d["edges"] = _ref.nms_edges(d["gx"], d["gy"], threshold=p.edge_threshold)


# ----------------------------------------------------------------------------- Hough detection


def _hough_stage(st: State, mod, seg_mod, workspace=None, seg_workspace=None) -> None:
    """The stage as a chain of public ops of ``mod`` (``vpaccel.hough`` or its twin
    ``vpaccel.reference.hough``) and ``seg_mod``; the Warp detector passes its workspaces."""
    p, d = st.preset, st.data
    ws = {} if workspace is None else {"workspace": workspace}
    if p.hough == "polar":
        polar = d["votes"] if "votes" in d else mod.hough_polar(d["edges"], rho=p.rho, theta=p.theta, **ws)
        peaks = mod.hough_peaks(polar.votes, threshold=p.peak_threshold, radius=p.peak_radius, max_peaks=p.max_lines,
                                **ws)
        lines = mod.lines_from_peaks(peaks, polar.geometry, scale=st.scale, max_lines=p.max_lines)
    elif "pending" in d:  # a captured frame ran to the segments' read-back (vpaccel._warp_stages.FrameGraph)
        d["segments"] = d["pending"].result()
        if "pending_vp" in d:  # the device VP, queued after the segments: no second wait
            d["device_vp"] = d["pending_vp"].result(wait=False)
        lines = d["segments"].as_lines()
    else:
        pts = d["points"] if "points" in d else mod.compact_edges(d["edges"], gx=d["gx"], gy=d["gy"], **ws)
        dual = dict(slope_steps=p.slope_steps, intercept_step=p.intercept_step, gate_deg=p.gate_deg)
        if on_device(p, workspace):
            # candidate lines stay on the device for the segments: one read-back
            votes = d["votes"] if "votes" in d else mod.hough_dual(pts.points, st.work_shape, count=pts.count,
                                                                   grads=pts.grads, **dual, **ws)
            d["segments"] = _segments_of(st, seg_mod, mod.device_lines(votes, **_peak_args(p), workspace=workspace),
                                         pts, seg_workspace)
            d["lines"] = d["segments"].as_lines()
            return
        common = dict(count=pts.count, grads=pts.grads, refine=p.refine, scale=1.0 if p.segments else st.scale,
                      **_peak_args(p), **ws)
        if "votes" in d:  # voted already (the device part of a captured frame: vpaccel._warp_stages.FrameGraph)
            lines = mod.lines_from_votes(d["votes"], pts.points, **common)
        else:
            lines = mod.hough_lines(pts.points, st.work_shape, **dual, **common)
        if p.segments:
            # the Hough lines are candidates; their segments are the evidence
            d["segments"] = _segments_of(st, seg_mod, lines, pts, seg_workspace)
            lines = d["segments"].as_lines()
    d["lines"] = lines


def on_device(p: Preset, workspace) -> bool:
    """The Hough lines go from the votes to the segments on the device (Warp workspaces,
    segments of unrefined lines: the default preset)."""
    return workspace is not None and p.hough == "dual" and p.segments and not p.refine


def _peak_args(p: Preset) -> dict:
    return dict(threshold=p.peak_threshold, radius=p.peak_radius, max_lines=p.max_lines)


def _segments_of(st: State, seg_mod, lines, pts, seg_workspace, defer: bool = False):
    """The candidate lines' segments (``seg_mod.line_segments`` with the preset's options)."""
    d = st.data
    return seg_mod.line_segments(
        lines, pts.points, st.work_shape, count=pts.count, grads=pts.grads, **segment_options(st, d["gx"], d["gy"]),
        **({} if seg_workspace is None else {"workspace": seg_workspace}), **({"defer": True} if defer else {}))


def segment_options(st: State, gx: Any, gy: Any) -> dict:
    """The preset's segment options (``line_segments``' keywords; ``gx``/``gy`` passed on
    for sub-pixel positions only), for one frame or a batch."""
    p = st.preset
    return dict(distance=p.seg_distance, max_angle_deg=p.seg_angle_deg, max_gap=p.seg_max_gap,
                min_length=p.seg_min_length, min_fill=p.seg_min_fill, gx=gx if p.seg_subpixel else None,
                gy=gy if p.seg_subpixel else None, scale=st.scale)


def _hough_ref(st: State) -> None:
    _hough_stage(st, _ref_hough, _ref_segments)


# ----------------------------------------------------------------------------- vanishing point


#: The VP options for segments (vpaccel.vp.vp_robust on the host, vpaccel.vp_device.segments_vp
#: on the device): candidate pairs from the 48 strongest segments (see _vp).
SEGMENT_VP_ARGS = {"max_pair_lines": 48}


def _vp(st: State) -> None:
    p, d = st.preset, st.data
    if "device_vp" in d:  # the device VP, read back with the segments (vpaccel._warp_stages)
        d["vp"] = d["device_vp"]
        return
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
                            camera=st.camera, image_shape=(h, w), **SEGMENT_VP_ARGS)
    else:
        # Hough votes weigh lines better than refinement support (measured: 0.73 vs 1.16 px median on
        # renders, 78% vs 65% of YUD within 3 degrees)
        d["vp"] = vp_robust(lines.lines, lines.votes,
                            camera=st.camera, image_shape=(h, w))


def _on_warp(name: str) -> Callable[[State], None]:
    """Stage ``name``'s Warp implementation, imported on its first call (this module loads
    no Warp code, so the OpenCV/numpy path never imports Warp)."""

    def run(st: State) -> None:
        from ._warp_stages import STAGE_FUNCTIONS, hand_built_buffers

        if st.buffers is None:  # a state built by hand: the workspace a Detector would give it
            hand_built_buffers(st)
        STAGE_FUNCTIONS[name](st)

    run.__name__ = run.__qualname__ = f"warp[{name}]"
    return run


STAGES: tuple[Stage, ...] = (
    Stage("image resizing", _on_warp("image resizing"), _resize_ref),
    Stage("noise removal", _on_warp("noise removal"), _denoise_ref),
    Stage("image gradients", _on_warp("image gradients"), _gradients_ref),
    Stage("thresholding", _on_warp("thresholding"), _threshold_ref),
    Stage("Hough detection", _on_warp("Hough detection"), _hough_ref),
    Stage("vanishing point", _on_warp("vanishing point"), _vp),
)


def stage(name: str) -> Stage:
    """The stage of that name (a row of the thesis's Table 7.1, or "vanishing point")."""
    for s in STAGES:
        if s.name == name:
            return s
    raise ValueError(f"`name` must be one of {', '.join(repr(s.name) for s in STAGES)}; got {name!r}")

"""Line segments on Warp: the edge points of candidate lines split into contiguous runs.

The Hough stage gives infinite lines; a corridor's evidence is segments (skirting boards,
door frames, ceiling edges), and an infinite line often gathers points of several
collinear-ish structures and of texture. :func:`line_segments` turns candidate lines into
segments, each with its own fit, as LSD would give them:

1. every edge point counts on each candidate line where it is admissible (within
   ``distance`` pixels, gradient within ``max_angle_deg`` of the normal): its position
   along the line, quantised in ``bin_px`` bins, goes into a per-line occupancy histogram
   (one kernel, integer atomics);
2. each line's occupied bins form runs, broken by more than ``max_gap`` pixels without a
   point; runs shorter than ``min_length`` or sparser than ``min_fill`` are dropped (one
   kernel, a thread per line);
3. the points of each run give exact integer weighted moments (one kernel, int64
   atomics), from which the host fits each segment by weighted total least squares: its
   line, endpoints, length and residual. Given the gradient images, the points first move
   to sub-pixel positions (Devernay's parabola across the edge) and the moments are taken
   in fixed point: on renders this lowered the segments' RMS residual from 0.29 to 0.09 px
   and the VP error from 0.41 to 0.38 px median (0.57 to 0.44 px on another seed);
4. near-duplicate candidates (the Hough stage often gives two or three lines for one
   blurred edge, crossing it at small angles) give overlapping segments of one edge: the
   host keeps the strongest of each group (:func:`_dedupe`).

Why not give each point to its nearest candidate only: near-duplicate candidates then
split one edge into short pieces, each a digital straight run with a quantised angle
(measured on 60 renders in an early configuration: 0.81 / 2.1 px median / p90 VP error,
against 0.66 / 1.5 px with shared points and de-duplication).

Only the run table and the moments (lines x ``max_runs`` x 7 int64) cross to the host.
With the candidate lines on the device (:class:`~vpaccel.hough.DeviceLines`, from
:func:`vpaccel.hough.device_lines`) steps 3 and 4 run on the device too (``fit_runs``,
``cover``, ``write_segments`` in ``kernels/segments.py``, the host's operations in the same
order) and only the final segments cross, in the frame's one read-back; ``defer=True``
queues that read-back for a captured graph (:class:`PendingSegments`). The numpy twin of
the same name and signature is in :mod:`vpaccel.reference.segments`; both give the same
segments, bit for bit. ``_launch_segments`` takes ready Warp arrays and
only launches (no checks, no allocation, no host sync), for a ``Detector`` that reuses
buffers and captures CUDA graphs.

Conventions: images are HxW, origin top-left, x right, y down, pixel centres at integer
coordinates; points are ``(x, y)`` int32 pairs; lines are ``(a, b, c)`` with ``a x + b y +
c = 0``, ``a^2 + b^2 = 1`` (canonical: ``(a, b) = (cos t, sin t)``, ``t`` in ``[0, pi)``);
the position along a line is ``t = b x - a y`` (the direction ``(b, -a)``: left to right on a
near-horizontal line, upwards on a vertical one).

Bins, endpoints, moments
------------------------
Bin 0 of a line starts half a bin before the least ``t = b x - a y`` over the image
corners and there are ``ceil(hypot(W - 1, H - 1) / bin_px) + 2`` bins per line.
Endpoints are the outer edges of the run's first and last bins on the candidate line,
projected on the fitted line. Moments are int64 about the pixel ``((W - 1) // 2,
(H - 1) // 2)``, of positions in :data:`SUBPIXEL_STEPS` steps per pixel with ``gx``/``gy``
(whole pixels without); the fit, the de-duplication and the scaling (``L * max_runs``
small problems) run on the host in float64. Origin top-left, x right, y down, pixel centres
at integers.

Options of line_segments
------------------------
distance : float
    A point within ``distance`` pixels of a candidate line may join it (and may join
    several lines).
max_angle_deg : float
    With ``grads``: the point's gradient must be within this angle of the line's
    normal (either sign, so both flanks of a thin line count).
bin_px : float
    Bin width along a line, pixels, in [0.25, 16].
max_gap : float
    A stretch of more than ``max_gap`` pixels (``floor(max_gap / bin_px)`` bins)
    without a point ends a run.
min_length : float
    Shortest run kept, pixels (``ceil(min_length / bin_px)`` bins).
min_fill : float
    Least share of occupied bins in a run kept, in [0, 1].
max_runs : int
    Most segments per candidate line (the first by position are kept).
weights : {"gradient", "unit"}
    Fit weight of a point: ``rint(|g . n| * weight_scale)`` with ``n`` the candidate
    line's normal (points of weight 0 take no part), or 1. Without ``grads``: 1.
weight_scale : float
    Scale of the integer gradient weights (1 suits Sobel of 8-bit images).
min_support : int
    Least total weight of a segment kept.
merge_px, merge_deg, merge_overlap : float
    De-duplication: a segment within ``merge_deg`` degrees of a stronger one (more
    weight), both endpoints within ``merge_px`` pixels of its line and more than
    ``merge_overlap`` of its length beside it, is dropped. ``merge_px=0`` keeps all.

References
----------
Thesis, chapter 7.5 (the GPU Hough stage this follows; its ``HoughLinesP`` gave segments).
Grompone von Gioi et al., "LSD: a fast line segment detector with a false detection
control", IEEE TPAMI 32(4), 2010 (segments as the better evidence for vanishing points).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .core.segments import (  # noqa: F401  (the Warp-free half, shared with the numpy twins; re-exported)
    _NMOM,
    SUBPIXEL_STEPS,
    Segments,
    _check_gradient_images,
    _check_segment_args,
    _empty,
    _finish,
    _moment_origin,
    _origins,
    SegmentOptions,
    n_bins,
)
from ._checks import check_int, check_number
from .devices import (DeviceError, HostMirror, exclusive_scan, init, is_warp_array, packed_arrays, resolve_device,
                      scan_storage)
from .hough import DeviceLines, _check_points, _count_array, _device_of, _points_on

__all__ = ["SUBPIXEL_STEPS", "Segments", "SegmentWorkspace", "PendingSegments", "line_segments"]

wp = init()

from .kernels import segments as _ks  # noqa: E402  (Warp must be initialised quietly first)


def _launch_segments(points, grads, use_grad: bool, count, lines, t0, tol: float, cos2: float, weight_scale: float,
                     bin_px: float, max_gap: int, min_bins: int, min_fill: float, origin: tuple, gxi, gyi,
                     subpixel: bool, q: int, hist, runs, nruns, moments, n_launch: int) -> None:
    """The three segment launches on ready arrays.

    ``lines`` (L,) vec3d and ``t0`` (L,) float64 on the device; ``hist`` (L, nbins) int32
    and ``moments`` (L * R, 7) int64 are zeroed here (memsets, capturable); ``runs`` (L, R)
    vec2i and ``nruns`` (L,) int32 are written; ``origin`` is the integer ``(ox, oy)`` of
    the moments, taken in ``q`` steps per pixel; with ``subpixel`` the points' positions
    are refined on the gradient images ``gxi``, ``gyi`` (H, W) float32 (any 2-D float32
    arrays otherwise). ``grads`` may be any vec2f array when ``use_grad`` is False;
    ``weight_scale`` 0 means unit weights. ``n_launch`` threads run over the points
    (threads past the device ``count`` return). For buffers of a fixed size (a captured
    graph), pad ``lines`` with lines that meet no point, e.g. ``(0, 1, -1e9)``: they get
    no run and no segment.
    """
    hist.zero_()
    moments.zero_()
    L = lines.shape[0]
    if L == 0:
        return
    dev = points.device
    ug = 1 if use_grad else 0
    common = [float(tol), float(cos2), float(weight_scale), float(bin_px)]
    if n_launch > 0:
        wp.launch(_ks.occupancy, dim=n_launch, inputs=[points, grads, ug, count, lines, t0, *common],
                  outputs=[hist], device=dev)
    wp.launch(_ks.find_runs, dim=L, inputs=[hist, int(max_gap), int(min_bins), float(min_fill), runs.shape[1]],
              outputs=[runs, nruns], device=dev)
    if n_launch > 0:
        wp.launch(_ks.run_moments, dim=n_launch,
                  inputs=[points, grads, ug, count, lines, t0, *common, hist.shape[1], runs, nruns, int(origin[0]),
                          int(origin[1]), gxi, gyi, 1 if subpixel else 0, float(q)],
                  outputs=[moments], device=dev)


#: The output tables of the device fits (read back once a frame), their dtypes.
_OUT_TABLES = {"seg_lines": wp.vec3d, "seg_ends": wp.vec4d, "seg_len": wp.float64, "seg_cw": wp.vec2l,
               "seg_res": wp.float64, "seg_parent": wp.int32}


@dataclass(eq=False)
class _FitTables:
    """Device tables of the segment fits on the device, one row per run slot (``max_lines``
    x ``max_runs``): the valid flags and their scan, the dense list of valid slots, the
    kept flags and their scan, the fits, and the output segments (read back once)."""

    valid: Any
    offsets: Any
    dense: Any
    kept: Any
    kept_offsets: Any
    lines: Any
    ends: Any
    res: Any
    out_lines: Any
    out_ends: Any
    out_len: Any
    out_cw: Any
    out_res: Any
    out_parent: Any

    @classmethod
    def allocate(cls, n: int, device, out: dict) -> "_FitTables":
        """``out``: the output tables (views of the workspace's packed read-back)."""
        types = (wp.int32,) * 5 + (wp.vec3d, wp.vec4d, wp.float64)
        return cls(*(wp.empty(n, dtype=t, device=device) for t in types), *(out[k] for k in _OUT_TABLES))

    def read_back(self) -> dict:
        return {"seg_lines": self.out_lines, "seg_ends": self.out_ends, "seg_len": self.out_len,
                "seg_cw": self.out_cw, "seg_res": self.out_res, "seg_parent": self.out_parent}


@dataclass(eq=False)
class SegmentWorkspace:
    """Device arrays of :func:`line_segments` for one image shape, kept across frames:
    up to ``max_lines`` candidate lines of ``max_runs`` runs each, histograms of
    ``bin_px`` bins, pinned host mirrors for the run table and the moments. Create it
    with :meth:`allocate` and pass it as ``workspace=``."""

    shape: tuple
    bin_px: float
    lines: Any
    t0: Any
    hist: Any
    runs: Any
    nruns: Any
    moments: Any
    no_grads: Any
    no_image: Any
    mirror: HostMirror
    info: Any = None
    fits: _FitTables | None = None
    info_views: tuple = ()
    scan_tmp: Any = None
    packed: Any = None  # the allocation that ``info`` and the fits' output tables are views of

    def __post_init__(self):
        if self.info is not None:  # one-element views made once (a Warp slice costs tens of microseconds)
            self.info_views = tuple(self.info[i:i + 1] for i in range(self.info.shape[0]))

    @classmethod
    def allocate(cls, shape: Any, *, device: Any = None, max_lines: int = 64,
                 max_runs: int = SegmentOptions().max_runs, bin_px: float = SegmentOptions().bin_px
                 ) -> "SegmentWorkspace":
        h, w = (check_int(shape[0], "shape[0]", lo=1), check_int(shape[1], "shape[1]", lo=1))
        ml = check_int(max_lines, "max_lines", lo=1)
        mr = check_int(max_runs, "max_runs", lo=1, hi=256)
        bpx = check_number(bin_px, "bin_px", lo=0.25, hi=16.0)
        dev = resolve_device(device)
        runs = wp.empty((ml, mr), dtype=wp.vec2i, device=dev)
        nruns = wp.empty(ml, dtype=wp.int32, device=dev)
        moments = wp.empty((ml * mr, _NMOM), dtype=wp.int64, device=dev)
        lines, t0 = wp.empty(ml, dtype=wp.vec3d, device=dev), wp.empty(ml, dtype=wp.float64, device=dev)
        # info: the device lines' kept count, the edge total, the valid runs and the segments
        # written, read back with the segments: all of them one allocation, one copy a frame
        packed = packed_arrays({"info": (4, wp.int32), **{k: (ml * mr, t) for k, t in _OUT_TABLES.items()}}, dev)
        info = packed[1]["info"]
        fits = _FitTables.allocate(ml * mr, dev, packed[1])
        return cls((h, w), bpx, lines, t0, wp.empty((ml, n_bins((h, w), bpx)), dtype=wp.int32, device=dev), runs,
                   nruns, moments, wp.empty(1, dtype=wp.vec2f, device=dev),
                   wp.empty((1, 1), dtype=wp.float32, device=dev),
                   HostMirror({"runs": runs, "nruns": nruns, "moments": moments}, packed=packed),
                   info, fits, scan_tmp=scan_storage(ml * mr, dev), packed=packed[0])

    @property
    def device(self):
        return self.runs.device

    @property
    def max_lines(self) -> int:
        return self.runs.shape[0]

    @property
    def max_runs(self) -> int:
        return self.runs.shape[1]

    def check(self, a, n_lines: int, device) -> "SegmentWorkspace":
        """This workspace for checked arguments ``a`` and ``n_lines`` lines on ``device``."""
        if a.shape != self.shape or a.max_runs != self.max_runs or a.bin_px != self.bin_px:
            raise ValueError(f"`workspace` is for shape {self.shape}, max_runs {self.max_runs}, bin_px "
                             f"{self.bin_px}; the arguments give {a.shape}, {a.max_runs}, {a.bin_px}")
        if n_lines > self.max_lines:
            raise ValueError(f"`workspace` holds {self.max_lines} lines; got {n_lines}")
        if device != self.device:
            raise DeviceError(f"`workspace` lives on {self.device.alias} but the points on {device.alias}")
        return self


def line_segments(lines: Any, points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                  distance: float = 1.0, max_angle_deg: float = 6.0, bin_px: float = 1.0, max_gap: float = 3.0,
                  min_length: float = 12.0, min_fill: float = 0.3, max_runs: int = 16, weights: str = "gradient",
                  weight_scale: float = 1.0, min_support: int = 8, merge_px: float = 1.5, merge_deg: float = 2.0,
                  merge_overlap: float = 0.5, gx: Any = None, gy: Any = None, scale: Any = 1.0,
                  device: Any = None, workspace: SegmentWorkspace | None = None, defer: bool = False) -> Segments:
    """Split the edge points of candidate lines into segments and fit each one.

    Parameters
    ----------
    lines : (L, 3) float array of (a, b, c), Lines, or DeviceLines
        Candidate lines in the points' pixels (e.g. :func:`vpaccel.hough.hough_lines`, ``scale=1``);
        or :func:`vpaccel.hough.device_lines`' (with Warp ``points`` and ``workspace``): then
        the segments are fitted on the device and read back once.
    points : (N, 2) integer numpy array, ``wp.vec2i`` array, or EdgePoints
        Edge points (:func:`vpaccel.hough.compact_edges`), inside the image.
    shape : (H, W)
        Image shape of the points.
    count, grads
        As in :func:`vpaccel.hough.hough_dual` (taken from EdgePoints when given).
    distance, max_angle_deg, bin_px, max_gap, min_length, min_fill, max_runs, weights,
    weight_scale, min_support, merge_px, merge_deg, merge_overlap
        Which points join a line, the bins and runs, the fit weights, the segments kept and
        their de-duplication: each is described in this module's docstring, section
        "Options of line_segments".
    gx, gy : (H, W) float32 arrays, optional
        The points' gradient images (numpy, or Warp on the points' device): with them (and
        ``grads``) the fits use sub-pixel positions (the module docstring).
    scale : float or (sx, sy)
        Output pixels per point pixel, pixel centres mapped as ``cv2.resize`` maps them.
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : SegmentWorkspace, optional
        Run on its arrays (Warp ``points``; at most its ``max_lines`` lines) instead of
        allocating; the same segments.
    defer : bool
        With DeviceLines: return a :class:`PendingSegments` at once (its ``result()``).

    Returns
    -------
    Segments
        Host numpy, ordered by line then position; the same on every device and the twin.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[x, 20] for x in list(range(10, 40)) + list(range(60, 90))], np.int32)
    >>> seg = line_segments(np.array([[0.0, 1.0, -20.0]]), pts, (40, 100), device="cpu")
    >>> seg.endpoints.round(3).tolist(), seg.counts.tolist()
    ([[9.5, 20.0, 39.5, 20.0], [59.5, 20.0, 89.5, 20.0]], [30, 30])
    """
    dl = lines if isinstance(lines, DeviceLines) else None
    a = _check_segment_args(_NO_LINES if dl is not None else lines, shape, distance, max_angle_deg, bin_px, max_gap,
                            min_length, min_fill, max_runs, weights, weight_scale, min_support, merge_px, merge_deg,
                            merge_overlap, scale)
    if dl is not None and (workspace is None or not is_warp_array(getattr(points, "points", points))):
        raise ValueError("DeviceLines `lines` need Warp `points` and a SegmentWorkspace `workspace`")
    if dl is None and defer:
        raise ValueError("`defer=True` needs DeviceLines `lines` (vpaccel.hough.device_lines)")
    L = a.abc.shape[0] if dl is None else dl.max_lines
    g = _launch_inputs(a, L, points, count, grads, gx, gy, device, workspace)
    if L == 0:
        return _empty()
    ws, R = g.ws, a.max_runs
    if dl is None:
        t0 = _origins(a.abc, a.shape, a.bin_px)
        wl, wt0, hist, runs, nruns, mom = _line_arrays(ws, a, t0, g.device)
    else:
        wl, wt0, hist, runs, nruns, mom = _device_line_arrays(ws, dl, a)
    _launch_segments(g.points, g.grads, g.use_grad, g.count, wl, wt0, a.tol, a.cos2 if g.use_grad else 0.0,
                     g.weight_scale, a.bin_px, a.max_gap, a.min_bins, a.min_fill, _moment_origin(a.shape), g.gx, g.gy,
                     g.q > 1, g.q, hist, runs, nruns, mom, g.n_launch)
    if dl is not None:  # fitted on the device too: the segments are the one read-back
        _launch_fits(ws, wl, wt0, a, g.q, ws.info_views[0])
        pending = PendingSegments(ws, dl.workspace)
        return pending if defer else pending.result()
    # only the run table and the moments cross to the host
    if ws is not None:
        mom, runs, nruns = ws.mirror.fetch(("moments", L * R), ("runs", L), ("nruns", L))
    else:
        mom, runs, nruns = mom.numpy(), runs.numpy(), nruns.numpy()
    return _finish(mom, runs.reshape(L, R, 2), nruns, a, t0, g.q)


class _Inputs(NamedTuple):
    """The launch's inputs, checked and on the device."""

    device: Any
    points: Any
    grads: Any
    count: Any
    n_launch: int
    use_grad: bool
    weight_scale: float
    gx: Any
    gy: Any
    q: int
    ws: "SegmentWorkspace | None"


def _launch_inputs(a, L: int, points, count, grads, gx, gy, device, workspace) -> _Inputs:
    """Points, gradients, gradient images and workspace checked against the arguments ``a``
    and put on the points' device (gradient weights only with ``grads``; sub-pixel fits,
    ``q`` steps per pixel, only with the gradient images)."""
    pts, cnt, grd, on_warp = _check_points(points, count, grads, a.shape)
    io = _device_of(on_warp, pts, device)
    gxi, gyi = _check_gradient_images(gx, gy, a.shape, on_warp, io.device if on_warp else None)
    sub = gxi is not None
    if sub and grd is None:
        raise ValueError("`gx`/`gy` (sub-pixel positions) need `grads`")
    use_grad = grd is not None
    dev = io.device
    wpts, wgrd, n_launch = _points_on(dev, pts, cnt, grd, on_warp)
    ws = None if workspace is None else _as_segment_workspace(workspace).check(a, L, dev)
    if wgrd is None:
        wgrd = ws.no_grads if ws is not None else wp.empty(1, dtype=wp.vec2f, device=dev)
    if sub:
        gxi, gyi = io.put(gxi), io.put(gyi)
    else:
        gxi = gyi = ws.no_image if ws is not None else wp.empty((1, 1), dtype=wp.float32, device=dev)
    return _Inputs(dev, wpts, wgrd, _count_array(io, cnt), n_launch, use_grad,
                   a.weight_scale if (use_grad and a.wmode == "gradient") else 0.0, gxi, gyi,
                   SUBPIXEL_STEPS if sub else 1, ws)


#: A placeholder for the argument checks when the lines are on the device.
_NO_LINES = np.zeros((0, 3))


def _device_line_arrays(ws: SegmentWorkspace, dl: DeviceLines, a) -> tuple:
    """The launch's per-line arrays for device lines: the lines made canonical and their
    origins on the device (``max_lines`` of them, unused rows meeting no pixel)."""
    L, R = dl.max_lines, a.max_runs
    if L > ws.max_lines:
        raise ValueError(f"`workspace` holds {ws.max_lines} lines; the device lines have {L}")
    full = L == ws.max_lines  # (a Warp slice costs tens of microseconds: none for the usual case)
    wl, wt0 = (ws.lines, ws.t0) if full else (ws.lines[:L], ws.t0[:L])
    h, w = a.shape
    wp.launch(_ks.line_origins, dim=L, inputs=[dl.lines, float(w - 1), float(h - 1), float(a.bin_px)],
              outputs=[wl, wt0], device=ws.device)
    # the kept count and the edge total join the one read-back (one launch, not four nodes)
    wp.launch(_ks.start_info, dim=1, inputs=[dl.count, dl.workspace.count_views[0]], outputs=[ws.info], device=ws.device)
    if full:
        return wl, wt0, ws.hist, ws.runs, ws.nruns, ws.moments
    return wl, wt0, ws.hist[:L], ws.runs[:L], ws.nruns[:L], ws.moments[:L * R]


def _launch_fits(ws: SegmentWorkspace, wl, wt0, a, q: int, n_lines) -> None:
    """The host's ``_finish`` (fit, de-duplicate, scale) on the device, into the fit tables
    (``n_lines``: the device count of lines; capturable)."""
    ft, dev, n = ws.fits, ws.device, ws.runs.shape[0] * ws.runs.shape[1]
    ox, oy = _moment_origin(a.shape)
    wp.launch(_ks.fit_runs, dim=n, inputs=[ws.moments, ws.runs, ws.nruns, wl, wt0, n_lines, a.min_support, float(q),
                                           float(ox), float(oy), float(a.bin_px)],
              outputs=[ft.valid, ft.lines, ft.ends, ft.res], device=dev)
    exclusive_scan(ft.valid, ft.offsets, ws.scan_tmp)
    wp.launch(_ks.gather_valid, dim=n, inputs=[ft.valid, ft.offsets], outputs=[ft.dense, ws.info_views[2]],
              device=dev)
    dedupe = int(a.merge_px > 0)
    wp.launch(_ks.cover, dim=n, inputs=[ft.dense, ws.info_views[2], ft.lines, ft.ends, ws.moments, a.merge_cos,
                                        a.merge_px, a.merge_overlap, dedupe], outputs=[ft.kept], device=dev)
    exclusive_scan(ft.kept, ft.kept_offsets, ws.scan_tmp)
    sx, sy = a.scale
    wp.launch(_ks.write_segments, dim=n,
              inputs=[ft.dense, ft.kept, ft.kept_offsets, ws.runs.shape[1], ft.lines, ft.ends, ft.res, ws.moments,
                      float(sx), float(sy)],
              outputs=[ws.info_views[3], ft.out_lines, ft.out_ends, ft.out_len, ft.out_cw, ft.out_res,
                       ft.out_parent], device=dev)


class PendingSegments:
    """Segments of device lines, fitted on the device and their read-back queued (on CUDA)
    but not waited for: :meth:`result` synchronises once. A captured graph records the
    launches and copies; every replay refreshes what :meth:`result` reads, so it may be
    called once per replay."""

    def __init__(self, ws: SegmentWorkspace, hough_workspace):
        self.ws, self.hough_workspace = ws, hough_workspace
        rows = ws.runs.shape[0] * ws.runs.shape[1]
        self.items = (("info", 4), *((name, rows) for name in ws.fits.read_back()))
        ws.mirror.queue(*self.items)

    def result(self) -> Segments:
        """The segments (empty when the point list overflowed: ``workspace.overflowed`` of
        the Hough workspace is then True)."""
        info, = self.ws.mirror.read(self.items[0])
        hws = self.hough_workspace
        hws.total = int(info[1])
        n = int(info[3])
        if hws.overflowed or n == 0:
            return _empty()
        # only the n rows of the segments are copied out of the pinned tables
        lines, ends, lengths, cw, res, parent = self.ws.mirror.read(*((k, n) for k, _ in self.items[1:]), wait=False)
        cw = cw[:n].reshape(n, 2)
        return Segments(lines[:n].reshape(n, 3), ends[:n].reshape(n, 4), lengths[:n], cw[:, 0].astype(np.int64),
                        cw[:, 1].astype(np.int64), res[:n], parent[:n].astype(np.int64))


def _line_arrays(ws: SegmentWorkspace | None, a, t0: np.ndarray, dev) -> tuple:
    """The launch's per-line arrays (lines, origins, histograms, runs, run counts,
    moments): the workspace's first rows, or new ones without a workspace."""
    L, R = a.abc.shape[0], a.max_runs
    if ws is not None:
        wl, wt0 = ws.lines[:L], ws.t0[:L]
        wl.assign(a.abc)
        wt0.assign(t0)
        return wl, wt0, ws.hist[:L], ws.runs[:L], ws.nruns[:L], ws.moments[:L * R]
    return (wp.array(a.abc, dtype=wp.vec3d, device=dev), wp.array(t0, dtype=wp.float64, device=dev),
            wp.empty((L, a.nbins), dtype=wp.int32, device=dev), wp.empty((L, R), dtype=wp.vec2i, device=dev),
            wp.empty(L, dtype=wp.int32, device=dev), wp.empty((L * R, _NMOM), dtype=wp.int64, device=dev))


def _as_segment_workspace(ws: Any) -> SegmentWorkspace:
    if not isinstance(ws, SegmentWorkspace):
        raise TypeError(f"`workspace` must be a SegmentWorkspace; got {type(ws).__name__}")
    return ws

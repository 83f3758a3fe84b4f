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

Batches: the device kernels take every per-frame array with a leading frame axis, and a
:class:`SegmentWorkspace` of ``batch=B`` holds B frames' arrays (always with that axis; one
frame is a batch of one). :func:`device_segments` queues B frames' segments of device lines
in the launches of one frame (one graph node per launch for the whole batch), each frame's
segments those of :func:`line_segments` of that frame alone, bit for bit; the public op runs
its one frame through the same launches.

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

import inspect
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
from ._checks import check_int, check_number, describe
from .devices import (DeviceError, HostMirror, as_batch, exclusive_scan, init, is_warp_array, packed_arrays,
                      resolve_device, scan_storage)
from .hough import DeviceLines, EdgePoints, _check_points, _count_array, _device_of, _points_on

__all__ = ["SUBPIXEL_STEPS", "Segments", "SegmentWorkspace", "PendingSegments", "line_segments", "device_segments"]

wp = init()

from .kernels import segments as _ks  # noqa: E402  (Warp must be initialised quietly first)


def _launch_segments(points, grads, use_grad: bool, count, lines, t0, tol: float, cos2: float, weight_scale: float,
                     bin_px: float, max_gap: int, min_bins: int, min_fill: float, origin: tuple, gxi, gyi,
                     subpixel: bool, q: int, hist, runs, nruns, moments, n_launch: int) -> None:
    """The three segment launches on ready arrays, for a batch of B frames at once.

    Every per-frame array has the leading frame axis (one frame: a batch of one):
    ``points`` (B, N) vec2i, ``grads`` (B, N) vec2f, ``count`` (B, k) int32 (frame b's
    point count in ``count[b, 0]``), ``lines`` (B, L) vec3d and ``t0`` (B, L) float64 on
    the device; ``hist`` (B, L, nbins) int32 and ``moments`` (B, L * R, 7) int64 are zeroed
    here (one memset each, capturable); ``runs`` (B, L, R) vec2i and ``nruns`` (B, L) int32
    are written; ``origin`` is the integer ``(ox, oy)`` of the moments, taken in ``q`` steps
    per pixel; with ``subpixel`` the points' positions are refined on the gradient images
    ``gxi``, ``gyi`` (B, H, W) float32 (any 3-D float32 arrays of B frames otherwise).
    ``grads`` may be any (B, n) vec2f array when ``use_grad`` is False; ``weight_scale`` 0
    means unit weights. ``n_launch`` threads a frame run over the points (threads past the
    frame's device count return). For buffers of a fixed size (a captured graph), pad
    ``lines`` with lines that meet no point, e.g. ``(0, 1, -1e9)``: they get no run and no
    segment.
    """
    hist.zero_()
    moments.zero_()
    B, L = lines.shape
    if L == 0:
        return
    dev = points.device
    ug = 1 if use_grad else 0
    common = [float(tol), float(cos2), float(weight_scale), float(bin_px)]
    if n_launch > 0:
        wp.launch(_ks.occupancy, dim=(B, n_launch), inputs=[points, grads, ug, count, lines, t0, *common],
                  outputs=[hist], device=dev)
    wp.launch(_ks.find_runs, dim=(B, L), inputs=[hist, int(max_gap), int(min_bins), float(min_fill), runs.shape[2]],
              outputs=[runs, nruns], device=dev)
    if n_launch > 0:
        wp.launch(_ks.run_moments, dim=(B, n_launch),
                  inputs=[points, grads, ug, count, lines, t0, *common, hist.shape[2], runs, nruns, int(origin[0]),
                          int(origin[1]), gxi, gyi, 1 if subpixel else 0, float(q)],
                  outputs=[moments], device=dev)


#: The output tables of the device fits (read back once a frame), their dtypes.
_OUT_TABLES = {"seg_lines": wp.vec3d, "seg_ends": wp.vec4d, "seg_len": wp.float64, "seg_cw": wp.vec2l,
               "seg_res": wp.float64, "seg_parent": wp.int32}


@dataclass(eq=False)
class _FitTables:
    """Device tables of the segment fits on the device, for B frames of ``n`` run slots
    (``max_lines`` x ``max_runs``) each, all (B, n): the valid flags and their scan, the
    dense list of valid slots, the kept flags and their scan, the fits, and the output
    segments (read back once; views of the workspace's packed allocation). ``flat``: the
    (B * n,) views of the four scanned tables (valid, offsets, kept, kept_offsets), made
    once, for the one scan of the batch."""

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
    head: dict | None = None  # the first rows of the output tables, as read back (None: all rows)
    flat: tuple = ()

    def __post_init__(self):
        self.flat = tuple(a.flatten() for a in (self.valid, self.offsets, self.kept, self.kept_offsets))

    @classmethod
    def allocate(cls, n: int, batch: int, device, out: dict, head: dict | None = None) -> "_FitTables":
        """``out``: the output tables (views of the workspace's packed read-back, or with
        ``head`` arrays of their own, ``head`` then the read-back's views of their first rows)."""
        types = (wp.int32,) * 5 + (wp.vec3d, wp.vec4d, wp.float64)
        return cls(*(wp.empty((batch, n), dtype=t, device=device) for t in types), *(out[k] for k in _OUT_TABLES),
                   head=None if head is None else {k: head[k] for k in _OUT_TABLES})

    def read_back(self) -> dict:
        return {"seg_lines": self.out_lines, "seg_ends": self.out_ends, "seg_len": self.out_len,
                "seg_cw": self.out_cw, "seg_res": self.out_res, "seg_parent": self.out_parent}

    @property
    def head_rows(self) -> int:
        """The rows of each frame that the read-back holds (0: every row)."""
        return 0 if self.head is None else self.head["seg_lines"].shape[1]

    def head_args(self) -> list:
        """``write_segments``' head arguments: the rows and the tables (the output tables
        themselves and 0 rows when every row is read back)."""
        return [self.head_rows, *(self.read_back() if self.head is None else self.head).values()]


#: The segments of each frame of a CUDA batch that the batch's read-back copies (real
#: 576x324 photos have up to ~360; a frame's table holds max_lines x max_runs, 2,048 rows
#: by default, ~190 kB a frame): a frame with more reads the rest from the device.
HEAD_ROWS = 512


def _head_rows(head_rows: int | None, rows: int, batch: int, device) -> int:
    """The head's rows (0: the read-back copies every row)."""
    if head_rows is None:
        head_rows = HEAD_ROWS if batch > 1 and not device.is_cpu else 0
    head_rows = check_int(head_rows, "head_rows", lo=0)
    return head_rows if 0 < head_rows < rows else 0


@dataclass(eq=False)
class SegmentWorkspace:
    """Device arrays of :func:`line_segments` and :func:`device_segments` for one image
    shape and a batch of ``batch`` frames, kept across frames: up to ``max_lines``
    candidate lines of ``max_runs`` runs each, histograms of ``bin_px`` bins, the fit
    tables, pinned host mirrors for the read-backs. Create it with :meth:`allocate` and
    pass it as ``workspace=``.

    Every per-frame array has the leading frame axis, also for ``batch=1`` (B = ``batch``,
    ML = ``max_lines``, R = ``max_runs``, n = ML * R, nbins = :func:`n_bins` of the shape):
    ``lines`` (B, ML) vec3d, ``t0`` (B, ML) float64, ``hist`` (B, ML, nbins) int32, ``runs``
    (B, ML, R) vec2i, ``nruns`` (B, ML) int32, ``moments`` (B, n, 7) int64, ``no_grads``
    (B, 1) vec2f and ``no_image`` (B, 1, 1) float32 (stand-ins when there are no gradients);
    the fit tables ``fits`` (:class:`_FitTables`, all (B, n)); and the read-back, one
    allocation (``packed``) whose frame b is one contiguous block: ``info`` (B, 4) int32
    (columns ``kernels.segments.INFO_*``: the device lines' kept count, the edge total,
    the valid run slots, the segments written) and the output tables (:attr:`tables`)
    ``seg_lines`` (B, n) vec3d, ``seg_ends`` (B, n) vec4d (x0, y0, x1, y1), ``seg_len``
    (B, n) float64, ``seg_cw`` (B, n) vec2l (count, weight), ``seg_res`` (B, n) float64,
    ``seg_parent`` (B, n) int32, frame b's first ``info[b, 3]`` rows the segments. The
    mirror's ``runs``/``nruns``/``moments`` are frame 0's (the host-lines path). With a head
    (``head_rows``; a CUDA batch's default) the packed read-back holds ``info`` and the first
    ``head_rows`` rows of each output table (written beside the full tables, which are then
    arrays of their own): a batch copies ~a quarter of the bytes."""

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
    scan_tmp: Any = None
    packed: Any = None  # the allocation that ``info`` and the fits' output tables are views of

    @classmethod
    def allocate(cls, shape: Any, *, device: Any = None, max_lines: int = 64,
                 max_runs: int = SegmentOptions().max_runs, bin_px: float = SegmentOptions().bin_px,
                 batch: int = 1, head_rows: int | None = None) -> "SegmentWorkspace":
        """Arrays for ``batch`` frames of ``shape`` (H, W) on ``device`` (see the class).
        ``head_rows``: the segments of a frame that its read-back copies (a frame with more
        reads the rest from the device when asked for); default :data:`HEAD_ROWS` for a batch
        on CUDA, every row otherwise (0: every row)."""
        h, w = (check_int(shape[0], "shape[0]", lo=1), check_int(shape[1], "shape[1]", lo=1))
        ml = check_int(max_lines, "max_lines", lo=1)
        mr = check_int(max_runs, "max_runs", lo=1, hi=256)
        bpx = check_number(bin_px, "bin_px", lo=0.25, hi=16.0)
        B = check_int(batch, "batch", lo=1)
        dev = resolve_device(device)
        runs = wp.empty((B, ml, mr), dtype=wp.vec2i, device=dev)
        nruns = wp.empty((B, ml), dtype=wp.int32, device=dev)
        moments = wp.empty((B, ml * mr, _NMOM), dtype=wp.int64, device=dev)
        lines, t0 = wp.empty((B, ml), dtype=wp.vec3d, device=dev), wp.empty((B, ml), dtype=wp.float64, device=dev)
        # info: the device lines' kept count, the edge total, the valid runs and the segments
        # written, read back with the segments: all of them one allocation, one copy a batch;
        # of a CUDA batch only the first head_rows segments of each frame (the rest on demand)
        rows = ml * mr
        hr = _head_rows(head_rows, rows, B, dev)
        packed = packed_arrays({"info": (4, wp.int32), **{k: (hr or rows, t) for k, t in _OUT_TABLES.items()}}, dev,
                               batch=B)
        full = packed[1] if not hr else {k: wp.empty((B, rows), dtype=t, device=dev) for k, t in _OUT_TABLES.items()}
        fits = _FitTables.allocate(rows, B, dev, full, head=packed[1] if hr else None)
        hist = wp.empty((B, ml, n_bins((h, w), bpx)), dtype=wp.int32, device=dev)
        mirror = HostMirror({"runs": runs[0], "nruns": nruns[0], "moments": moments[0]}, packed=packed)
        return cls((h, w), bpx, lines, t0, hist, runs, nruns, moments, wp.empty((B, 1), dtype=wp.vec2f, device=dev),
                   wp.empty((B, 1, 1), dtype=wp.float32, device=dev), mirror, packed[1]["info"], fits,
                   scan_tmp=scan_storage(B * ml * mr, dev), packed=packed[0])

    @property
    def device(self):
        return self.runs.device

    @property
    def batch(self) -> int:
        """Frames of the batch (the leading axis of every per-frame array)."""
        return self.runs.shape[0]

    @property
    def max_lines(self) -> int:
        return self.runs.shape[1]

    @property
    def max_runs(self) -> int:
        return self.runs.shape[2]

    @property
    def capacity(self) -> int:
        """Rows of a frame's output tables: ``max_lines * max_runs`` (the most segments)."""
        return self.runs.shape[1] * self.runs.shape[2]

    @property
    def tables(self) -> dict:
        """The read-back tables by name, each (B, ...): ``info`` and the ``seg_*`` tables."""
        return {"info": self.info, **self.fits.read_back()}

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
    if dl is not None:  # fitted on the device too: the segments are the one read-back (a batch of one)
        pending, = _queue_device(g.ws, a, _as_frames(g), dl)
        return pending if defer else pending.result()
    return _host_line_segments(a, g)


def device_segments(lines: DeviceLines, points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                    gx: Any = None, gy: Any = None, workspace: SegmentWorkspace, **options: Any
                    ) -> tuple["PendingSegments", ...]:
    """The segments of B frames' device lines, all B frames queued at once: the batched
    form of :func:`line_segments` with DeviceLines and ``defer=True``.

    Every frame's work runs in the launches of one frame (each launch carries the B
    frames: 13 launches and memsets, and on CUDA one copy of the batch's read-back),
    with no host synchronisation and no allocation on the device, so a graph capture
    records it. Frame b's segments equal ``line_segments`` of frame b alone, bit for bit.

    Parameters
    ----------
    lines : DeviceLines
        :func:`vpaccel.hough.device_lines`' lines, ``lines`` (B, M) vec3d (or (M,) for one
        frame), ``count`` (B, k) int32 with frame b's kept count at ``[b, 0]`` (or (1,)),
        ``workspace.counts`` (B, k) int32 with the edge total at ``[b, 0]`` (or (3,)).
    points : (B, N) ``wp.vec2i`` Warp array, or EdgePoints of such arrays
        Frame b's edge points in row b (a (N,) array for one frame).
    shape : (H, W)
        Image shape of the points (every frame's).
    count : (B, k) int32 Warp array
        Frame b's point count at ``[b, 0]`` (e.g. the Hough workspace's counts); taken from
        EdgePoints when given.
    grads : (B, N) ``wp.vec2f`` Warp array, optional
        The points' gradients (weights and the angle test, as in :func:`line_segments`).
    gx, gy : (B, H, W) float32 Warp arrays, optional
        The frames' gradient images (sub-pixel positions; need ``grads``).
    workspace : SegmentWorkspace
        Of ``batch`` B, the shape, ``max_runs`` and ``bin_px`` of the options, at least the
        lines' ``max_lines`` lines, on the points' device.
    **options
        The options of :func:`line_segments` by keyword (``distance`` ... ``merge_overlap``,
        ``scale``; the module docstring), with its defaults.

    Returns
    -------
    tuple of B PendingSegments
        Frame b's ``result()`` (one synchronisation: after the first frame's, the others
        may pass ``wait=False``). The device tables are ``workspace.tables`` (the
        :class:`SegmentWorkspace` docstring).
    """
    a = _segment_options(shape, options)
    return _queue_device(_as_segment_workspace(workspace), a, _batch_inputs(a, workspace, points, count, grads, gx, gy),
                         lines)


#: The options of line_segments (its keywords after the data, before ``device``).
_OPTIONS = ("distance", "max_angle_deg", "bin_px", "max_gap", "min_length", "min_fill", "max_runs", "weights",
            "weight_scale", "min_support", "merge_px", "merge_deg", "merge_overlap", "scale")
#: Their defaults (line_segments' own: one place for them).
_DEFAULTS = {k: inspect.signature(line_segments).parameters[k].default for k in _OPTIONS}


def _segment_options(shape, options: dict):
    """The checked arguments of ``options`` (line_segments' keywords, its defaults)."""
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"unknown segment option(s) {', '.join(map(repr, unknown))}; the options are "
                        f"{', '.join(_OPTIONS)}")
    return _check_segment_args(_NO_LINES, shape, *(options.get(k, _DEFAULTS[k]) for k in _OPTIONS))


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
    return _Inputs(dev, wpts, wgrd, _count_array(io, cnt), n_launch, use_grad, _weight_scale(a, use_grad), gxi, gyi,
                   SUBPIXEL_STEPS if sub else 1, ws)


def _weight_scale(a, use_grad: bool) -> float:
    """The kernels' weight scale: the option with gradient weights (and ``grads``), else 0."""
    return a.weight_scale if (use_grad and a.wmode == "gradient") else 0.0


def _as_frames(g: _Inputs) -> _Inputs:
    """``g``'s per-frame arrays as batches of one (those of a workspace are batches already)."""
    return g._replace(points=as_batch(g.points, 1), grads=as_batch(g.grads, 1), count=as_batch(g.count, 1),
                      gx=as_batch(g.gx, 2), gy=as_batch(g.gy, 2))


def _batch_inputs(a, workspace, points, count, grads, gx, gy) -> _Inputs:
    """:func:`device_segments`' Warp inputs checked against the arguments ``a`` and the
    workspace (its batch, device), as (B, ...) arrays."""
    ws = _as_segment_workspace(workspace)
    if isinstance(points, EdgePoints):
        count = points.count if count is None else count
        grads = points.grads if grads is None else grads
        points = points.points
    if count is None:
        raise ValueError("`count` (the frames' point counts, (B, k) int32 on the device) is needed")
    pts = _frames(points, "points", 1, wp.vec2i, ws)
    ws.check(a, 0, pts.device)
    cnt = _frames(count, "count", 1, wp.int32, ws)
    grd = None if grads is None else _frames(grads, "grads", 1, wp.vec2f, ws)
    if grd is not None and grd.shape[1] < pts.shape[1]:
        raise ValueError(f"`grads` must be at least as long as `points` ({pts.shape[1]} a frame); got {grd.shape[1]}")
    if (gx is None) != (gy is None):
        raise ValueError("`gx` and `gy` must be given together (both or neither)")
    sub = gx is not None
    if sub and grd is None:
        raise ValueError("`gx`/`gy` (sub-pixel positions) need `grads`")
    gxi, gyi = (ws.no_image, ws.no_image) if not sub else (_frames(g, n, 2, wp.float32, ws) for g, n in
                                                            ((gx, "gx"), (gy, "gy")))
    if sub and (tuple(gxi.shape[1:]) != a.shape or tuple(gyi.shape[1:]) != a.shape):
        raise ValueError(f"`gx`/`gy` must be (B, H, W) images of `shape` {a.shape}; got {tuple(gxi.shape)} and "
                         f"{tuple(gyi.shape)}")
    n_launch = pts.shape[1]
    if pts.device.is_cpu and not pts.device.is_capturing:  # (CPU launches are synchronous: the counts are known)
        n_launch = min(int(cnt.numpy()[:, 0].max()), n_launch)
    return _Inputs(pts.device, pts, ws.no_grads if grd is None else grd, cnt, n_launch, grd is not None,
                   _weight_scale(a, grd is not None), gxi, gyi, SUBPIXEL_STEPS if sub else 1, ws)


def _frames(x, name: str, ndim: int, dtype, ws: SegmentWorkspace):
    """``x``, a Warp array of ``dtype`` of ``ndim`` dimensions a frame, as ``(B, ...)`` on the
    workspace's device, B its batch."""
    if not is_warp_array(x) or x.dtype != dtype or x.ndim not in (ndim, ndim + 1):
        raise TypeError(f"`{name}` must be a ({'B, ' if ndim == 1 else 'B, H, '}...) Warp array of "
                        f"{dtype.__name__}; got {describe(x)}")
    if x.device != ws.device:
        raise DeviceError(f"`{name}` lives on {x.device.alias} but `workspace` on {ws.device.alias}")
    xb = as_batch(x, ndim)
    if xb.shape[0] != ws.batch:
        raise ValueError(f"`{name}` holds {xb.shape[0]} frame(s); `workspace` is for a batch of {ws.batch}")
    return xb


#: A placeholder for the argument checks when the lines are on the device.
_NO_LINES = np.zeros((0, 3))


def _launch_frames(f: _Inputs, a, lines, t0, hist, runs, nruns, moments) -> None:
    """The three segment launches (:func:`_launch_segments`) of batched inputs ``f``."""
    _launch_segments(f.points, f.grads, f.use_grad, f.count, lines, t0, a.tol, a.cos2 if f.use_grad else 0.0,
                     f.weight_scale, a.bin_px, a.max_gap, a.min_bins, a.min_fill, _moment_origin(a.shape), f.gx, f.gy,
                     f.q > 1, f.q, hist, runs, nruns, moments, f.n_launch)


def _host_line_segments(a, g: _Inputs) -> Segments:
    """Segments of host lines: the launches on frame 0 (of the workspace, or new arrays),
    only the run table and the moments cross to the host, the fits run there."""
    L, R, ws = a.abc.shape[0], a.max_runs, g.ws
    t0 = _origins(a.abc, a.shape, a.bin_px)
    wl, wt0, hist, runs, nruns, mom = _line_arrays(ws, a, t0, g.device)
    _launch_frames(_as_frames(g), a, wl, wt0, hist, runs, nruns, mom)
    if ws is not None:
        mom, runs, nruns = ws.mirror.fetch(("moments", L * R), ("runs", L), ("nruns", L))
    else:
        mom, runs, nruns = mom.numpy()[0], runs.numpy()[0], nruns.numpy()[0]
    return _finish(mom, runs.reshape(L, R, 2), nruns, a, t0, g.q)


def _queue_device(ws: SegmentWorkspace, a, f: _Inputs, dl: DeviceLines) -> tuple["PendingSegments", ...]:
    """Segments of device lines for the batched inputs ``f`` (B = the workspace's batch):
    every launch, the fits and the read-back's queued copy; frame b's PendingSegments."""
    if not isinstance(dl, DeviceLines):
        raise TypeError(f"`lines` must be DeviceLines (vpaccel.hough.device_lines); got {type(dl).__name__}")
    if f.points.shape[0] != ws.batch:
        raise ValueError(f"`workspace` is for a batch of {ws.batch} frames; the points give {f.points.shape[0]} "
                         "(line_segments runs one frame: a workspace of batch 1, or device_segments)")
    wl, wt0, hist, runs, nruns, mom = _device_line_arrays(ws, dl, a)
    _launch_frames(f, a, wl, wt0, hist, runs, nruns, mom)
    _launch_fits(ws, wl, wt0, a, f.q)
    items = _read_items(ws)
    ws.mirror.queue(*items)  # the whole batch's read-back: one copy
    return tuple(PendingSegments(ws, dl.workspace, frame=b, queued=True) for b in range(ws.batch))


def _device_line_arrays(ws: SegmentWorkspace, dl: DeviceLines, a) -> tuple:
    """The launch's per-line arrays for device lines, all (B, ...): the lines made
    canonical and their origins on the device (``max_lines`` of them a frame, unused rows
    meeting no pixel), and the frames' ``info`` records started."""
    L, R, B = dl.max_lines, a.max_runs, ws.batch
    if L > ws.max_lines:
        raise ValueError(f"`workspace` holds {ws.max_lines} lines; the device lines have {L}")
    src, kept, edges = as_batch(dl.lines, 1), as_batch(dl.count, 1), as_batch(dl.workspace.counts, 1)
    if not src.shape[0] == kept.shape[0] == edges.shape[0] == B:
        raise ValueError(f"`lines` (DeviceLines) hold {src.shape[0]} frame(s) (counts of {kept.shape[0]}, edge "
                         f"totals of {edges.shape[0]}); `workspace` is for a batch of {B}")
    full = L == ws.max_lines  # (a Warp slice costs tens of microseconds: none for the usual case)
    wl, wt0 = (ws.lines, ws.t0) if full else (ws.lines[:, :L], ws.t0[:, :L])
    h, w = a.shape
    wp.launch(_ks.line_origins, dim=(B, L), inputs=[src, float(w - 1), float(h - 1), float(a.bin_px)],
              outputs=[wl, wt0], device=ws.device)
    # the kept count and the edge total join the one read-back (one launch, not four nodes)
    wp.launch(_ks.start_info, dim=B, inputs=[kept, edges], outputs=[ws.info], device=ws.device)
    if full:
        return wl, wt0, ws.hist, ws.runs, ws.nruns, ws.moments
    return wl, wt0, ws.hist[:, :L], ws.runs[:, :L], ws.nruns[:, :L], ws.moments[:, :L * R]


def _launch_fits(ws: SegmentWorkspace, wl, wt0, a, q: int) -> None:
    """The host's ``_finish`` (fit, de-duplicate, scale) on the device for the batch, into
    the fit tables (each frame's count of lines in ``ws.info[b, 0]``; capturable). The two
    scans run once over the flattened (B * n,) tables (the kernels take each frame's own
    offsets)."""
    ft, dev = ws.fits, ws.device
    dim = tuple(ft.valid.shape)
    valid, offsets, kept, kept_offsets = ft.flat
    ox, oy = _moment_origin(a.shape)
    wp.launch(_ks.fit_runs, dim=dim, inputs=[ws.moments, ws.runs, ws.nruns, wl, wt0, ws.info, a.min_support,
                                             float(q), float(ox), float(oy), float(a.bin_px)],
              outputs=[ft.valid, ft.lines, ft.ends, ft.res], device=dev)
    exclusive_scan(valid, offsets, ws.scan_tmp)
    wp.launch(_ks.gather_valid, dim=dim, inputs=[ft.valid, ft.offsets], outputs=[ft.dense, ws.info], device=dev)
    dedupe = int(a.merge_px > 0)
    wp.launch(_ks.cover, dim=dim, inputs=[ft.dense, ws.info, ft.lines, ft.ends, ws.moments, a.merge_cos,
                                          a.merge_px, a.merge_overlap, dedupe], outputs=[ft.kept], device=dev)
    exclusive_scan(kept, kept_offsets, ws.scan_tmp)
    sx, sy = a.scale
    wp.launch(_ks.write_segments, dim=dim,
              inputs=[ft.dense, ft.kept, ft.kept_offsets, ws.max_runs, ft.lines, ft.ends, ft.res, ws.moments,
                      float(sx), float(sy)],
              outputs=[ws.info, ft.out_lines, ft.out_ends, ft.out_len, ft.out_cw, ft.out_res, ft.out_parent,
                       *ft.head_args()], device=dev)


def _read_items(ws: SegmentWorkspace) -> tuple:
    """The read-back's ``(name, rows)`` items: ``info`` and the output tables."""
    return (("info", 4), *((name, ws.capacity) for name in ws.fits.read_back()))


class PendingSegments:
    """Segments of device lines, fitted on the device and their read-back queued (on CUDA)
    but not waited for: :meth:`result` synchronises once. A captured graph records the
    launches and copies; every replay refreshes what :meth:`result` reads, so it may be
    called once per replay. ``frame``: which frame of the workspace's batch this is
    (``queued``: the batch's read-back was queued already, by :func:`device_segments`);
    ``total``: the frame's edge total, once :meth:`result` has read it (-1 before)."""

    def __init__(self, ws: SegmentWorkspace, hough_workspace, frame: int = 0, *, queued: bool = False):
        self.ws, self.hough_workspace = ws, hough_workspace
        self.frame = check_int(frame, "frame", lo=0, hi=ws.batch - 1)
        self.total = -1
        self.items = _read_items(ws)
        if not queued:
            ws.mirror.queue(*self.items)

    def result(self, wait: bool = True) -> Segments:
        """The segments (empty when the point list overflowed: ``workspace.overflowed`` of
        the Hough workspace is then True). ``wait=False``: the caller has synchronised since
        the read-back ran (e.g. another frame's ``result()`` of the same batch, the same run
        or replay): no second wait (which, on CUDA, would wait for all the device's work)."""
        return results([self], wait=wait)[0]


def results(pending: list[PendingSegments], *, wait: bool = True) -> list[Segments]:
    """The segments of consecutive frames of one batch (``pending``: frames f, f + 1, ...
    of one workspace, in order) from one read of their counts and one of their tables (the
    rows of the most segments of a frame); each frame's arrays are views of those copies.
    :meth:`PendingSegments.result` is this for one frame; ``wait`` as there."""
    first = pending[0]
    ws, hws, n = first.ws, first.hough_workspace, len(pending)
    frames = slice(first.frame, first.frame + n)
    info, = ws.mirror.read_frames(first.items[0], frames=frames, wait=wait)
    totals, counts = info[:, _ks.INFO_EDGES].tolist(), info[:, _ks.INFO_SEGMENTS].tolist()
    for p, total in zip(pending, totals):
        p.total = total  # (each frame's edge total; the workspace keeps the last one's)
    hws.total = totals[-1]
    head = ws.fits.head_rows or ws.capacity
    m = min(head, max((c for c, t in zip(counts, totals) if t <= hws.capacity), default=0))
    if m == 0:
        return [_empty() for _ in pending]
    # only the first m rows of each frame's segments are copied out of the pinned tables
    lines, ends, lengths, cw, res, parent = ws.mirror.read_frames(*((k, m) for k, _ in first.items[1:]), frames=frames,
                                                                  wait=False)
    lines, ends, cw = lines.reshape(n, m, 3), ends.reshape(n, m, 4), cw.reshape(n, m, 2).astype(np.int64)
    parent = parent.astype(np.int64)
    return [_empty() if t > hws.capacity or c == 0 else
            _all_rows(ws, first.frame + i, c) if c > head else
            Segments(lines[i, :c], ends[i, :c], lengths[i, :c], cw[i, :c, 0], cw[i, :c, 1], res[i, :c], parent[i, :c])
            for i, (c, t) in enumerate(zip(counts, totals))]


def _all_rows(ws: SegmentWorkspace, frame: int, count: int) -> Segments:
    """Frame ``frame``'s ``count`` segments, more than its read-back's head: copied from the
    device's tables now (they hold the frame until its workspace runs again)."""
    lines, ends, lengths, cw, res, parent = (t[frame].numpy()[:count] for t in ws.fits.read_back().values())
    cw = cw.reshape(count, 2).astype(np.int64)
    return Segments(lines.reshape(count, 3), ends.reshape(count, 4), lengths, cw[:, 0], cw[:, 1], res,
                    parent.astype(np.int64))


def _line_arrays(ws: SegmentWorkspace | None, a, t0: np.ndarray, dev) -> tuple:
    """The launch's per-line arrays (lines, origins, histograms, runs, run counts,
    moments) as batches of one: the first rows of the workspace's frame 0, or new ones
    without a workspace."""
    L, R = a.abc.shape[0], a.max_runs
    if ws is not None:
        wl, wt0 = ws.lines[0][:L], ws.t0[0][:L]
        wl.assign(a.abc)
        wt0.assign(t0)
        return tuple(as_batch(x, x.ndim) for x in (wl, wt0, ws.hist[0][:L], ws.runs[0][:L], ws.nruns[0][:L],
                                                    ws.moments[0][:L * R]))
    return (wp.array(a.abc[None], dtype=wp.vec3d, device=dev), wp.array(t0[None], dtype=wp.float64, device=dev),
            wp.empty((1, L, a.nbins), dtype=wp.int32, device=dev), wp.empty((1, L, R), dtype=wp.vec2i, device=dev),
            wp.empty((1, L), dtype=wp.int32, device=dev), wp.empty((1, L * R, _NMOM), dtype=wp.int64, device=dev))


def _as_segment_workspace(ws: Any) -> SegmentWorkspace:
    if not isinstance(ws, SegmentWorkspace):
        raise TypeError(f"`workspace` must be a SegmentWorkspace; got {type(ws).__name__}")
    return ws

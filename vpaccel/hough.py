"""Hough detection on Warp: edge compaction, dual-space and polar voting, peaks, lines.

The thesis's "Hough detection" stage (chapter 7.5) as four device steps and a small host
step:

1. :func:`compact_edges` -- binary edge map (and optionally the gradient) to a dense list
   of edge points plus a count;
2. :func:`hough_dual` -- each point votes along a straight line in two Cartesian spaces,
   "shallow" lines ``y = m x + c`` and "steep" lines ``x = m y + c`` with ``|m| <= 1``
   (integer arithmetic, integer atomics, no trigonometry); :func:`hough_polar` is the
   standard ``(rho, theta)`` accumulator, vote for vote equal to OpenCV's ``HoughLines``;
3. :func:`hough_peaks` -- threshold, non-maximum suppression over a window, top-K, sub-bin
   refinement; only the small peak list leaves the device;
4. :func:`lines_from_peaks` -- peaks of both spaces merged into one list of image lines
   ``a x + b y + c = 0`` with ``a^2 + b^2 = 1``; :func:`refine_lines` fits each line by
   weighted total least squares to the edge points near it (moments on the device);
   :func:`hough_lines` chains the lot.

:func:`device_lines` does steps 3 and 4 (without refinement) on the device instead,
leaving the lines there for :func:`vpaccel.segments.line_segments` (``kernels/peaklines.py``;
the same lines, bit for bit): the default preset's path, with nothing read back before the
segments. On a workspace of ``batch`` B (``HoughWorkspace.allocate(..., batch=B)``),
:func:`_launch_device_lines` runs B frames' peaks and lines in the launches of one frame.

Each op checks its arguments, takes numpy or Warp input and returns numpy for numpy input
and Warp arrays for Warp input (points, accumulators); peaks and lines are small and are
always returned as numpy. Each op has a numpy twin of the same name and signature in
:mod:`vpaccel.reference.hough`. The ``_launch_*`` functions take ready Warp arrays and only
launch (no checks, no allocation, no host sync), for a ``Detector`` that reuses buffers
and captures CUDA graphs.

Conventions: images are HxW, origin top-left, x right, y down, pixel centres at integer
coordinates; points are ``(x, y)`` int32 pairs; lines are ``(a, b, c)`` with ``a x + b y +
c = 0``, ``(a, b) = (cos t, sin t)``, ``t`` in ``[0, pi)`` (OpenCV's ``theta``; ``c =
-rho``).

References
----------
Thesis, chapter 7.5 (compaction and dual-space voting on the GPU), eq. 3.4 (polar form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ._checks import check_choice, check_image, check_int, check_number
from .core.hough import (  # noqa: F401  (the Warp-free half, shared with the numpy twins; re-exported)
    COMPACT_CHUNK,
    MAX_ACCUMULATOR_CELLS,
    check_cells,
    DEFAULT_SLOPE_STEPS,
    OPS,
    DualGeometry,
    PeakOptions,
    PolarOptions,
    DualVotes,
    EdgePoints,
    Lines,
    Peaks,
    PolarGeometry,
    PolarVotes,
    _PEAK_REFINE,
    _WEIGHTS,
    _as_edges,
    _canonical,
    _check_peak_args,
    _check_points,
    _check_refine_args,
    _check_scale,
    _check_shape,
    _finish_peaks,
    _fit_moments,
    _gate_sin2,
    gate_band,
    _merge_lines,
    _n_chunks,
    _refine_offsets,
    _scale_lines,
    dual_geometry,
    lines_from_peaks,
    polar_geometry,
)
from .devices import (DeviceError, HostMirror, Io, as_batch, cpu_tile_scope, exclusive_scan, init, is_warp_array,
                      packed_arrays, resolve_device, scan_storage)

__all__ = [
    "DEFAULT_SLOPE_STEPS",
    "EdgePoints",
    "DualGeometry",
    "DualVotes",
    "PolarGeometry",
    "PolarVotes",
    "Peaks",
    "Lines",
    "HoughWorkspace",
    "DeviceLines",
    "device_lines",
    "lines_from_votes",
    *OPS,
]

wp = init()

from .kernels import compact as _kc  # noqa: E402  (Warp must be initialised quietly first)
from .kernels import hough as _kh  # noqa: E402
from .kernels import peaklines as _kl  # noqa: E402
from .kernels import peaks as _kp  # noqa: E402

assert _kc.CHUNK == COMPACT_CHUNK, "kernels.compact.CHUNK and core.hough.COMPACT_CHUNK must agree"


# ============================================================================ results


# ============================================================================ helpers


def _device_of(points_is_warp: bool, points: Any, device: Any):
    if points_is_warp:
        return Io.of(points, device, name="points")
    return Io.of(None, device)


def _launch_size(points, count) -> int:
    """Threads to launch for a Warp point list: the count when it is known on the host or
    cheap to read (the CPU device runs launches synchronously), else the capacity (CUDA:
    no host sync; threads past the device count return)."""
    if not is_warp_array(count):
        return min(int(count), points.shape[0])
    if points.device.is_cpu and not points.device.is_capturing:  # (a graph replays later frames)
        return min(int(count.numpy()[0]), points.shape[0])
    return points.shape[0]


def _points_on(device, pts, cnt, grd, on_warp: bool) -> tuple:
    """Checked points (and gradients) as Warp arrays on ``device`` with the launch size:
    Warp input as it is, numpy uploaded (one dummy row when empty)."""
    if on_warp:
        return pts, grd, _launch_size(pts, cnt)
    wpts = wp.array(pts.reshape(-1, 2) if cnt else np.zeros((1, 2), np.int32), dtype=wp.vec2i, device=device)
    wgrd = None
    if grd is not None:
        wgrd = wp.array(grd if cnt else np.zeros((1, 2), np.float32), dtype=wp.vec2f, device=device)
    return wpts, wgrd, cnt


def _count_array(io: Io, count: Any):
    if is_warp_array(count):
        return count
    return wp.array(np.array([count], np.int32), dtype=wp.int32, device=io.device)


# ============================================================================ workspace


@dataclass(eq=False)
class _LineTables:
    """Device tables of :func:`device_lines` for a batch of B frames of up to ``max_lines``
    (M) lines each (4 x that many ranked peaks per space), every array with the leading
    batch axis (also for B = 1): the ranked peaks' lines and votes of both spaces
    (``peak_lines`` (B, 8 M) ``wp.vec3d``, ``peak_votes`` (B, 8 M) int32), the merged order
    with each line's offset ``rc`` at the image centre and its merge state (``lines``,
    ``votes``, ``rc`` float64, ``state`` int32: (B, 8 M) each), the kept lines (the output:
    ``out_lines`` (B, M) ``wp.vec3d``, ``out_votes`` (B, M) int32) and the counters
    ``counts`` (B, 4) int32: ranked peaks of space 0 and 1, lines of both, lines kept.

    ``counts``, ``out_lines`` and ``out_votes`` are views of one allocation
    (:func:`vpaccel.devices.packed_arrays`, frame b's a block of it) read back by
    ``mirror`` in one copy for the batch. Made once: ``views``, the four (B, 1) columns of
    ``counts``; ``frame0``, frame 0's (M,) lines, (M,) votes and one-element kept count."""

    peak_lines: Any
    peak_votes: Any
    lines: Any
    votes: Any
    rc: Any
    state: Any
    out_lines: Any
    out_votes: Any
    counts: Any
    mirror: HostMirror
    views: tuple = ()
    frame0: tuple = ()

    def __post_init__(self):
        self.views = tuple(self.counts[:, i:i + 1] for i in range(4))
        self.frame0 = (self.out_lines[0], self.out_votes[0], self.counts[0][3:4])

    @classmethod
    def allocate(cls, max_lines: int, device, batch: int = 1) -> "_LineTables":
        n = 8 * max_lines

        def a(dtype):
            return wp.empty((batch, n), dtype=dtype, device=device)

        owner, out = packed_arrays({"merge_counts": (4, wp.int32), "merge_lines": (max_lines, wp.vec3d),
                                    "merge_votes": (max_lines, wp.int32)}, device, batch=batch)
        return cls(a(wp.vec3d), a(wp.int32), a(wp.vec3d), a(wp.int32), a(wp.float64), a(wp.int32),
                   out["merge_lines"], out["merge_votes"], out["merge_counts"], HostMirror({}, packed=(owner, out)))

    @property
    def max_lines(self) -> int:
        return self.out_lines.shape[1]

    @property
    def batch(self) -> int:
        return self.counts.shape[0]


@dataclass(eq=False)
class HoughWorkspace:
    """Device arrays of the Hough chain for one working-image shape, kept across frames.

    Passed as ``workspace=`` to :func:`compact_edges`, :func:`hough_dual`,
    :func:`hough_polar`, :func:`hough_peaks`, :func:`refine_lines` and :func:`hough_lines`,
    the ops write into these arrays instead of allocating (a ``Detector`` allocates one per
    shape, device and preset, so that a frame allocates nothing) and read back through
    pinned host mirrors in one synchronisation per step. Results are those of the same
    ops without a workspace, with one difference: the point list holds ``capacity``
    points; :attr:`overflowed` tells when a frame had more edge pixels (the caller then
    calls :meth:`grow` and runs the frame again; see ``vpaccel.stages``).

    Create it with :meth:`allocate`. ``counts`` is int32 (B, 1): per frame the edge-pixel
    total of the last compaction; ``total`` is the edge total as last read back (-1 until
    then); ``merge`` (dual space) the tables of :func:`device_lines`.

    **Batches.** Every array carries a leading batch axis of ``batch`` frames (B; also for
    B = 1), so that each launch of the chain carries all B frames (:func:`_compact_batch`,
    :func:`_votes_batch`, :func:`_launch_device_lines`): the point list ``points`` and
    ``grads`` (B, capacity), the compaction's run counts and offsets ``runc``/``runo``
    (B, runs), ``counts``, the accumulators ``acc`` (B, rows, bins), the candidate peaks
    ``cells`` (B, P) ``wp.vec2i``, ``pv`` (B, P) int32 and ``hood`` (B, P, 9) int32 per
    space (P the peak capacity), ``peak_counts`` (B, spaces) int32 (the candidates found
    per frame and space) and ``merge`` (:class:`_LineTables`, (B, ...)). The public ops
    take a workspace of one frame and use frame 0's views (``points0``, ``grads0``,
    ``acc0``, ``count_views``: made once).
    """

    shape: tuple
    geometry: Any
    points: Any
    grads: Any
    runc: Any
    runo: Any
    counts: Any
    acc: tuple
    cells: tuple
    pv: tuple
    hood: tuple
    tables: Any
    rlines: Any
    rmom: Any
    mirror: HostMirror
    count_views: tuple = ()
    total: int = -1
    merge: "_LineTables | None" = None
    scan_tmp: Any = None
    peak_counts: Any = None
    batch: int = 1
    listed: tuple = ()
    listed_counts: Any = None
    #: The threshold at which the last votes into ``acc`` listed cells (0: not listed).
    listed_at: int = 0

    def __post_init__(self):
        # views made once (a Warp slice costs tens of microseconds): frame 0's one-element
        # counters, every frame's counters as (B, 1) columns, frame 0's lists and votes
        self.count_views = (self.counts[0],)
        self.count_cols = (self.counts,)
        self.acc0 = tuple(a[0] for a in self.acc)
        self._list_views()

    def listed_for(self, space: int, threshold: int) -> tuple | None:
        """(list, counts) of the cells of ``acc[space]`` that reached ``threshold`` votes,
        when the last votes listed them at that threshold (:func:`_votes_batch`)."""
        if self.listed and threshold > 0 and self.listed_at == threshold:
            return self.listed[space], self.listed_counts
        return None

    def _list_views(self) -> None:
        self.points0 = self.points[0]
        self.grads0 = None if self.grads is None else self.grads[0]

    @classmethod
    def allocate(cls, shape: Any, *, device: Any = None, method: str = "dual", gradients: bool = True,
                 capacity: int | None = None, slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0,
                 rho: float = 1.0, theta: float = np.pi / 180, max_lines: int = 32,
                 peak_capacity: int = PeakOptions().capacity, batch: int = 1) -> "HoughWorkspace":
        """Arrays for images of ``shape`` (H, W) on ``device``.

        ``method`` "dual" (with the dual geometry of ``slope_steps``, ``intercept_step``,
        gradients kept with the points when ``gradients``) or "polar" (``rho``,
        ``theta``, points only); ``capacity`` points (default every pixel); candidate-peak
        tables of ``peak_capacity``; refinement tables for ``max_lines`` lines; every
        array for ``batch`` frames (see the class).
        """
        h, w = _check_shape(shape)
        nb = check_int(batch, "batch", lo=1, hi=65536)
        method = check_choice(method, "method", ("dual", "polar"))
        cap = h * w if capacity is None else check_int(capacity, "capacity", lo=1, hi=2**31 - 1)
        ml = check_int(max_lines, "max_lines", lo=1)
        pcap = check_int(peak_capacity, "peak_capacity", lo=1)
        dev = resolve_device(device)
        dual = method == "dual"
        if dual:
            geo = dual_geometry((h, w), slope_steps=slope_steps, intercept_step=intercept_step)
            acc = tuple(wp.zeros((nb, *geo.shape(s)), dtype=wp.int32, device=dev) for s in (0, 1))
            tables = None
        else:
            geo = polar_geometry((h, w), rho=rho, theta=theta, **PolarOptions()._asdict())
            acc = (wp.zeros((nb, geo.numangle, geo.numrho), dtype=wp.int32, device=dev),)
            tables = tuple(wp.array(t, dtype=wp.float32, device=dev) for t in geo.tables()[1:])
        nrun = h * _n_chunks(w)
        counts = wp.zeros((nb, 1), dtype=wp.int32, device=dev)
        cells = tuple(wp.empty((nb, pcap), dtype=wp.vec2i, device=dev) for _ in acc)
        pv = tuple(wp.empty((nb, pcap), dtype=wp.int32, device=dev) for _ in acc)
        hood = tuple(wp.empty((nb, pcap, 9), dtype=wp.int32, device=dev) for _ in acc)
        npk = wp.zeros((nb, len(acc)), dtype=wp.int32, device=dev)
        rlines = wp.empty(ml, dtype=wp.vec3d, device=dev) if dual else None
        rmom = wp.empty((ml, 6), dtype=wp.int64, device=dev) if dual else None
        merge = _LineTables.allocate(ml, dev, nb) if dual else None
        # the cells that reach the peak threshold, listed by the votes (dual: the chain's peaks)
        listed = tuple(wp.empty((nb, min(LIST_CAPACITY, int(np.prod(geo.shape(s))))), dtype=wp.vec2i, device=dev)
                       for s in (0, 1)) if dual else ()
        back = {"counts": counts, "peak_counts": npk, **({"rmom": rmom} if dual else {})}
        for s in range(len(acc)):  # (the host path's peaks: frame 0's tables)
            back.update({f"cells{s}": cells[s][0], f"pv{s}": pv[s][0], f"hood{s}": hood[s][0]})
        return cls((h, w), geo, wp.empty((nb, cap), dtype=wp.vec2i, device=dev),
                   wp.empty((nb, cap), dtype=wp.vec2f, device=dev) if (dual and gradients) else None,
                   wp.empty((nb, nrun), dtype=wp.int32, device=dev), wp.empty((nb, nrun), dtype=wp.int32, device=dev),
                   counts, acc, cells, pv, hood, tables, rlines, rmom, HostMirror(back), merge=merge,
                   scan_tmp=scan_storage(nb * nrun, dev), peak_counts=npk, batch=nb, listed=listed,
                   listed_counts=wp.zeros((nb, 2), dtype=wp.int32, device=dev) if dual else None)

    @property
    def device(self):
        return self.counts.device

    @property
    def capacity(self) -> int:
        return self.points.shape[1]

    @property
    def overflowed(self) -> bool:
        """The last frame had more edge pixels than the point list holds."""
        return self.total > self.capacity

    def grow(self, capacity: int | None = None) -> None:
        """Replace the point list by one of ``capacity`` points (default every pixel)."""
        h, w = self.shape
        cap = h * w if capacity is None else check_int(capacity, "capacity", lo=1, hi=2**31 - 1)
        self.points = wp.empty((self.batch, cap), dtype=wp.vec2i, device=self.device)
        if self.grads is not None:
            self.grads = wp.empty((self.batch, cap), dtype=wp.vec2f, device=self.device)
        self._list_views()

    def space_of(self, votes: Any) -> int:
        for s, (a, a0) in enumerate(zip(self.acc, self.acc0)):
            if votes is a or votes is a0:
                return s
        raise ValueError("`votes` must be an accumulator of this `workspace` (`workspace.acc[s]`)")


def _check_workspace(ws: Any, shape: tuple | None, device: Any, name: str = "workspace") -> HoughWorkspace:
    if not isinstance(ws, HoughWorkspace):
        raise TypeError(f"`{name}` must be a HoughWorkspace; got {type(ws).__name__}")
    if shape is not None and tuple(shape) != ws.shape:
        raise ValueError(f"`{name}` is for images of shape {ws.shape}; got {tuple(shape)}")
    if device is not None and resolve_device(device) != ws.device:
        raise DeviceError(f"`{name}` lives on {ws.device.alias} but `device` is {device!r}")
    return ws


def _on_workspace(x: Any, name: str, ws: HoughWorkspace):
    """``x`` as a Warp array on the workspace's device (numpy is uploaded)."""
    if is_warp_array(x):
        if x.device != ws.device:
            raise DeviceError(f"`{name}` lives on {x.device.alias} but `workspace` on {ws.device.alias}")
        return x
    return Io(ws.device, True).put(np.ascontiguousarray(x))


# ============================================================================ compaction


def _launch_compact(edges, gx, gy, counts, offsets, points, grads, total, scan_tmp=None, batched: bool = False) -> None:
    """Compaction launches on ready arrays (``counts``/``offsets``: H * ceil(W/32) int32;
    ``scan_tmp``: the scan's storage, :func:`vpaccel.devices.scan_storage`; ``total`` a
    one-element int32 array). ``batched``: every array with a leading batch axis (edges
    and gradients (B, H, W), counts/offsets (B, runs), points/grads (B, capacity), total
    (B, 1)): two launches and one scan for all frames."""
    if not batched:
        edges, counts, offsets, points, total = (as_batch(edges, 2), as_batch(counts, 1), as_batch(offsets, 1),
                                                 as_batch(points, 1), as_batch(total, 1))
        if grads is not None:
            gx, gy, grads = as_batch(gx, 2), as_batch(gy, 2), as_batch(grads, 1)
    nchunk = _n_chunks(edges.shape[2])
    dev = edges.device
    wp.launch(_kc.count_chunks, dim=counts.shape, inputs=[edges, nchunk], outputs=[counts], device=dev)
    # one scan of the whole batch: write_points subtracts each frame's first offset
    exclusive_scan(_flat(counts), _flat(offsets), scan_tmp)
    use_grad = grads is not None
    if not use_grad:
        gx, gy, grads = _no_gradients(dev)
    wp.launch(_kc.write_points, dim=counts.shape,
              inputs=[edges, gx, gy, int(use_grad), nchunk, counts, offsets, points.shape[1]],
              outputs=[points, grads, total], device=dev)


def _flat(a):
    """A contiguous (B, n) array as (B * n,) (a view; ``a`` itself when 1-d)."""
    return a if a.ndim == 1 else a.reshape((a.shape[0] * a.shape[1],))


_empty_gradients: dict = {}


def _no_gradients(device):
    """Empty (gx, gy, grads) placeholders for a compaction or dual votes without gradients,
    one set per device."""
    hit = _empty_gradients.get(device.alias)
    if hit is None:  # (a batch of one empty frame)
        hit = (wp.empty((1, 0, 0), dtype=wp.float32, device=device),
               wp.empty((1, 0, 0), dtype=wp.float32, device=device), wp.empty((1, 0), dtype=wp.vec2f, device=device))
        _empty_gradients[device.alias] = hit
    return hit


def _as_grad(g: Any, name: str, info, io: Io):
    if isinstance(g, np.ndarray):
        if g.shape != (info.h, info.w):
            raise ValueError(f"`{name}` must have the shape of `edges` {(info.h, info.w)}; got {g.shape}")
        if g.dtype.kind not in "iuf":
            raise TypeError(f"`{name}` must be a real array; got dtype {g.dtype}")
        g = np.ascontiguousarray(g, dtype=np.float32)
    gi = check_image(g, name, dtypes=(np.float32,))
    if (gi.h, gi.w) != (info.h, info.w):
        raise ValueError(f"`{name}` must have the shape of `edges` {(info.h, info.w)}; got {(gi.h, gi.w)}")
    if is_warp_array(g) and g.device != io.device:
        raise DeviceError(f"`{name}` lives on {g.device.alias} but `edges` on {io.device.alias}")
    return io.put(g)


def compact_edges(edges: Any, *, gx: Any = None, gy: Any = None, capacity: int | None = None,
                  device: Any = None, workspace: HoughWorkspace | None = None) -> EdgePoints:
    """Dense list of the edge pixels of a binary edge map, with their gradients if given.

    Parameters
    ----------
    edges : (H, W) uint8 (or bool numpy) array, numpy or Warp
        Edge map; every non-zero pixel is an edge.
    gx, gy : (H, W) float32 arrays, optional
        Gradient per pixel (for example ``cv2.Sobel``); both or neither. numpy input of
        another real dtype is converted to float32.
    capacity : int, optional
        Most points stored (default H * W, never overflows). With more edge pixels the
        list is cut at ``capacity`` and ``count`` still tells the true number.
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : HoughWorkspace, optional
        Write into its point list (its capacity) instead of allocating; the result is
        then always the workspace's Warp arrays (numpy input is uploaded), and on the CPU
        device ``workspace.total`` is the count at once.

    Returns
    -------
    EdgePoints
        ``(points, grads, count)``; see :class:`EdgePoints`. No edges is a normal result
        (``count == 0``).

    Notes
    -----
    Points are ``(x, y)``, x the column and y the row. The order is row-major on every
    device (equal to ``np.nonzero``): the kernels reserve each run of 32 pixels its slots
    by an exclusive scan of per-run counts instead of atomics, see
    :mod:`vpaccel.kernels.compact`.

    References
    ----------
    Thesis, chapter 7.5 (first kernel: edge pixels appended to an array).

    Examples
    --------
    >>> import numpy as np
    >>> e = np.zeros((3, 4), np.uint8); e[1, 2] = e[2, 0] = 255
    >>> compact_edges(e, device="cpu").points.tolist()
    [[2, 1], [0, 2]]
    """
    edges, info = _as_edges(edges)
    if (gx is None) != (gy is None):
        raise ValueError("`gx` and `gy` must be given together (both or neither)")
    if workspace is not None:
        return _compact_ws(edges, gx, gy, info, _check_workspace(workspace, (info.h, info.w), device))
    cap = info.h * info.w if capacity is None else check_int(capacity, "capacity", lo=1, hi=2**31 - 1)
    io = Io.of(edges, device, name="edges")
    src = io.put(edges)
    wgx = wgy = None
    if gx is not None:
        wgx = _as_grad(gx, "gx", info, io)
        wgy = _as_grad(gy, "gy", info, io)
    nrun = info.h * _n_chunks(info.w)
    counts = wp.empty(nrun, dtype=wp.int32, device=io.device)
    offsets = wp.empty(nrun, dtype=wp.int32, device=io.device)
    points = wp.empty(cap, dtype=wp.vec2i, device=io.device)
    grads = wp.empty(cap, dtype=wp.vec2f, device=io.device) if gx is not None else None
    total = wp.zeros(1, dtype=wp.int32, device=io.device)
    _launch_compact(src, wgx, wgy, counts, offsets, points, grads, total)
    if not io.host:
        return EdgePoints(points, grads, total)
    n = int(total.numpy()[0])
    m = min(n, cap)
    pts = points.numpy()[:m].reshape(m, 2)
    grd = grads.numpy()[:m].reshape(m, 2) if grads is not None else None
    return EdgePoints(pts, grd, n)


def _one_frame(ws: HoughWorkspace) -> HoughWorkspace:
    if ws.batch != 1:
        raise ValueError(f"`workspace` holds a batch of {ws.batch} frames; this op takes a workspace of one "
                         "(HoughWorkspace.allocate(..., batch=1))")
    return ws


def _compact_ws(edges, gx, gy, info, ws: HoughWorkspace) -> EdgePoints:
    """``compact_edges`` into a workspace of one frame (its counts are zeroed: a frame starts here)."""
    use_grad = gx is not None
    if use_grad and ws.grads is None:
        raise ValueError("`gx`/`gy` need a `workspace` that keeps gradients (allocate(..., gradients=True))")
    io = Io(ws.device, False)
    src = as_batch(_on_workspace(edges, "edges", _one_frame(ws)), 2)
    wgx = as_batch(_as_grad(gx, "gx", info, io), 2) if use_grad else None
    wgy = as_batch(_as_grad(gy, "gy", info, io), 2) if use_grad else None
    _compact_batch(ws, src, wgx, wgy)
    total = ws.count_views[0]
    # CPU launches are synchronous: the count is known now (not while capturing a graph)
    ws.total = int(total.numpy()[0]) if (ws.device.is_cpu and not ws.device.is_capturing) else -1
    return EdgePoints(ws.points0, ws.grads0 if use_grad else None, total)


def _compact_batch(ws: HoughWorkspace, edges, gx=None, gy=None) -> None:
    """The batched entry point of the compaction: ``edges`` (B, H, W) uint8 and, for a
    list with gradients, ``gx``/``gy`` (B, H, W) float32 Warp arrays on the workspace's
    device (B = ``ws.batch``) into ``ws.points``/``ws.grads`` (B, capacity), each frame's
    edge total in ``ws.counts[:, 0]`` (zeroed here with the other counters). Three
    launches and one scan whatever B; capturable (no synchronisation, no allocation)."""
    ws.counts.zero_()
    use_grad = gx is not None
    _launch_compact(edges, gx, gy, ws.runc, ws.runo, ws.points, ws.grads if use_grad else None, ws.count_cols[0],
                    ws.scan_tmp, batched=True)


# ============================================================================ voting


def _launch_dual(points, count, geo: DualGeometry, acc_shallow, acc_steep, n_launch: int, grads=None,
                 sin2=None, batched: bool = False, list_at: int = 0, listed: tuple = ()) -> None:
    """Dual-space vote on ready arrays (accumulators must be zeroed by the caller).
    ``batched``: points/grads (B, N), count (B, k) (each frame's first element), the
    accumulators (B, rows, bins): one launch for all frames. ``list_at`` > 0 (batched):
    the cells that reach ``list_at`` votes are listed in ``listed`` (the two spaces' (B, L)
    lists and their (B, 2) counts, zeroed by the caller)."""
    if n_launch <= 0:
        return
    if not batched:
        points, count, acc_shallow, acc_steep = (as_batch(points, 1), as_batch(count, 1), as_batch(acc_shallow, 2),
                                                 as_batch(acc_steep, 2))
        grads = None if grads is None else as_batch(grads, 1)
    stride = min(n_launch, _kh.VOTE_THREADS)
    dev = points.device
    gated = grads is not None
    margin, d, far = gate_band(geo.slopes, sin2) if gated else (-1, 0.0, 0.0)
    runs = _vote_runs(geo.slopes, margin, d, points.shape[0] * stride * 2)
    if not gated:
        grads = _no_gradients(dev)[2]
    if list_at <= 0:
        listed = _no_lists(dev)
    wp.launch(_kh.vote_dual, dim=(points.shape[0], stride, 2, runs),
              inputs=[points, grads, count, geo.slopes, geo.step, geo.centre(0), geo.centre(1), geo.offset(0),
                      geo.offset(1), int(gated), float(sin2) if gated else 0.0, margin, d, far, stride, runs,
                      max(int(list_at), 0)],
              outputs=[acc_shallow, acc_steep, *listed], device=dev)


#: Cells per space and frame that the chain's votes list as they reach the peak threshold
#: (corridor photos at 640 px: up to ~8,000; more: that frame's peak search scans the space).
LIST_CAPACITY = 16384
_empty_lists: dict = {}


def _no_lists(device) -> tuple:
    """Placeholders (shallow list, steep list, counts) for dual votes that list nothing."""
    hit = _empty_lists.get(device.alias)
    if hit is None:
        hit = _empty_lists[device.alias] = (wp.empty((1, 0), dtype=wp.vec2i, device=device),
                                            wp.empty((1, 0), dtype=wp.vec2i, device=device),
                                            wp.zeros((1, 2), dtype=wp.int32, device=device))
    return hit


#: Threads of a dual vote launch from which each (point, space) walks its gate's span alone.
_VOTE_BUSY = 1 << 17


def _vote_runs(slopes: int, margin: int, d: float, threads: int) -> int:
    """Threads per (point, space) of the dual vote, each taking every ``runs``-th run of
    ``RUN`` slopes of the point's span: all the runs of the widest span (the slopes within
    ``d`` of 45 degrees, padded), or one when the launch has threads enough (a batch)."""
    if margin < 0:
        widest = 2 * slopes + 1
    else:
        steep_end = math.ceil(slopes * (1.0 - math.tan(max(0.0, math.pi / 4 - 2 * d))))  # the span nearest 45 deg
        widest = min(2 * slopes + 1, steep_end + 2 * margin + 3)
        if threads >= _VOTE_BUSY:
            return 1
    return (widest + _kh.RUN - 1) // _kh.RUN


def hough_dual(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
               slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0,
               gate_deg: float | None = None, device: Any = None,
               workspace: HoughWorkspace | None = None) -> DualVotes:
    """Dual-space Hough votes: two Cartesian accumulators, no trigonometry.

    Parameters
    ----------
    points : (N, 2) integer numpy array of (x, y), a ``wp.vec2i`` array, or EdgePoints
        Edge points (from :func:`compact_edges`), inside the image.
    shape : (H, W)
        Image shape.
    count : int or one-element int32 Warp array, optional
        Number of valid points (default: all; taken from EdgePoints when given).
    grads : (N, 2) float32 array of (gx, gy), optional
        Gradients of the points; needed for ``gate_deg`` (taken from EdgePoints).
    slope_steps : int
        ``K``: slopes ``k / K``, ``k = -K..K``, in each space (2K + 1 rows).
    intercept_step : float
        Intercept bin width in pixels (rounded to a multiple of ``1 / K``).
    gate_deg : float, optional
        When given (and ``grads``), a point votes only for slopes within ``gate_deg``
        degrees of the line normal to its gradient, in each space (a point with a zero
        gradient votes for every slope). About ``gate_deg / 90`` of the votes remain;
        needs gradients that are normal to the edges (step edges, thinned edges), not
        those of the centre pixels of thin ridge lines.
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : HoughWorkspace, optional
        Vote into its accumulators (Warp ``points`` on its device; its geometry must be
        this one); the result holds them.

    Returns
    -------
    DualVotes
        ``shallow`` (2K + 1, n0) and ``steep`` (2K + 1, n1) int32 vote counts and their
        :class:`DualGeometry`. Row ``j`` is the slope ``(j - K) / K``; see the geometry for
        the intercepts.

    Notes
    -----
    The shallow space holds lines ``y = m x + c`` (within 45 degrees of horizontal), the
    steep space ``x = m y + c``; lines at exactly 45 degrees are in both. A point ``(u, v)``
    votes for ``c = v - (k / K) (u - u0)`` in bin ``floor((v K - k (u - u0) + off) / S)``
    (``S / K`` the intercept step; see :class:`DualGeometry`), integers only, so every
    device and numpy agree exactly.

    References
    ----------
    Thesis, chapter 7.5 (second kernel: dual-space voting).
    """
    shp = _check_shape(shape)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, shp)
    geo = dual_geometry(shp, slope_steps=slope_steps, intercept_step=intercept_step)
    sin2 = _gate_sin2(gate_deg)
    if sin2 is not None and grd is None:
        raise ValueError("`gate_deg` needs `grads` (the gradient of every point)")
    if workspace is not None:
        return _dual_ws(pts, cnt, grd, on_warp, geo, sin2, _check_workspace(workspace, shp, device))
    check_cells((geo.shape(0), geo.shape(1)), shp)
    io = _device_of(on_warp, pts, device)
    acc0 = wp.zeros(geo.shape(0), dtype=wp.int32, device=io.device)
    acc1 = wp.zeros(geo.shape(1), dtype=wp.int32, device=io.device)
    wpts, wgrd, n_launch = _points_on(io.device, pts, cnt, grd, on_warp)
    _launch_dual(wpts, _count_array(io, cnt), geo, acc0, acc1, n_launch,
                 grads=wgrd if sin2 is not None else None, sin2=sin2)
    if on_warp:
        return DualVotes(acc0, acc1, geo)
    return DualVotes(acc0.numpy(), acc1.numpy(), geo)


def _launch_polar(points, count, tab_cos, tab_sin, rho_offset: int, acc, n_launch: int) -> None:
    """Polar vote on ready arrays (``acc`` zeroed by the caller)."""
    if n_launch <= 0:
        return
    wp.launch(_kh.vote_polar, dim=(n_launch, (acc.shape[0] + _kh.RUN - 1) // _kh.RUN),
              inputs=[points, count, tab_cos, tab_sin, rho_offset], outputs=[acc], device=acc.device)


def _dual_ws(pts, cnt, grd, on_warp: bool, geo: DualGeometry, sin2, ws: HoughWorkspace) -> DualVotes:
    if not on_warp:
        raise TypeError("`points` with a `workspace` must be Warp arrays (from compact_edges(..., workspace=))")
    if ws.geometry != geo:
        raise ValueError(f"`workspace` holds the dual geometry {ws.geometry}; the arguments give {geo}")
    for acc in _one_frame(ws).acc:
        acc.zero_()
    ws.listed_at = 0
    _launch_dual(pts, _count_array(Io(ws.device, False), cnt), geo, ws.acc0[0], ws.acc0[1], _launch_size(pts, cnt),
                 grads=grd if sin2 is not None else None, sin2=sin2)
    return DualVotes(ws.acc0[0], ws.acc0[1], geo)


def _votes_batch(ws: HoughWorkspace, sin2=None, count=None, n_launch: int | None = None, list_at: int = 0) -> None:
    """The batched entry point of the dual votes: every frame's point list of ``ws``
    (after :func:`_compact_batch`; its count ``count``, default the frames' edge totals
    ``ws.counts[:, 0]``) into the zeroed accumulators ``ws.acc`` (B, rows, bins), gated
    by ``sin2`` (the squared sine of the gate, None: no gate) with the list's gradients.
    ``n_launch`` threads per frame (default the capacity: threads past a frame's count
    return). ``list_at`` > 0: the cells that reach it are listed for the peak search at
    that threshold (:meth:`HoughWorkspace.listed_for`). Three or four launches whatever
    B; capturable."""
    for acc in ws.acc:
        acc.zero_()
    ws.listed_at = max(int(list_at), 0)
    if ws.listed_at:
        ws.listed_counts.zero_()
    cnt = ws.count_cols[0] if count is None else as_batch(count, 1)
    _launch_dual(ws.points, cnt, ws.geometry, ws.acc[0], ws.acc[1], ws.capacity if n_launch is None else n_launch,
                 grads=ws.grads if sin2 is not None else None, sin2=sin2, batched=True, list_at=ws.listed_at,
                 listed=(*ws.listed, ws.listed_counts))


def hough_polar(edges: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                max_theta: float = np.pi, device: Any = None, workspace: HoughWorkspace | None = None) -> PolarVotes:
    """Standard polar Hough accumulator, vote for vote equal to OpenCV's ``HoughLines``.

    Parameters
    ----------
    edges : (H, W) uint8 (or bool numpy) array, numpy or Warp
        Edge map; every non-zero pixel votes.
    rho, theta, min_theta, max_theta : float
        As ``cv2.HoughLines`` (pixels, radians).
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : HoughWorkspace, optional
        Compact into its point list and vote into its accumulator (its geometry must be
        this one); the result holds it.

    Returns
    -------
    PolarVotes
        ``votes`` (numangle, numrho) int32 -- OpenCV's accumulator without its one-cell
        border -- and its :class:`PolarGeometry`. Row ``n`` is the angle
        ``min_theta + n theta`` (accumulated in float32 as OpenCV does), column ``r`` the
        distance ``(r - (numrho - 1) // 2) * rho``.

    Notes
    -----
    ``cv2.HoughLinesWithAccumulator(edges, rho, theta, t)`` returns the cells of this
    accumulator with more than ``t`` votes that beat their left and upper neighbours and
    equal-or-beat their right and lower ones, with these vote counts.

    References
    ----------
    Thesis, eq. 3.4 (``r = x cos t + y sin t``).
    """
    edges, info = _as_edges(edges)
    geo = polar_geometry((info.h, info.w), rho=rho, theta=theta, min_theta=min_theta, max_theta=max_theta)
    if workspace is not None:
        return _polar_ws(edges, geo, _check_workspace(workspace, (info.h, info.w), device))
    io = Io.of(edges, device, name="edges")
    _, tc, ts = geo.tables()
    tab_cos = wp.array(tc, dtype=wp.float32, device=io.device)
    tab_sin = wp.array(ts, dtype=wp.float32, device=io.device)
    check_cells(((geo.numangle, geo.numrho),), (info.h, info.w))
    acc = wp.zeros((geo.numangle, geo.numrho), dtype=wp.int32, device=io.device)
    # compact and vote on the device; only the accumulator comes back
    nrun = info.h * _n_chunks(info.w)
    counts = wp.empty(nrun, dtype=wp.int32, device=io.device)
    offsets = wp.empty(nrun, dtype=wp.int32, device=io.device)
    points = wp.empty(info.h * info.w, dtype=wp.vec2i, device=io.device)
    total = wp.zeros(1, dtype=wp.int32, device=io.device)
    _launch_compact(io.put(edges), None, None, counts, offsets, points, None, total)
    # numpy input syncs anyway and CPU launches are synchronous: size the launch by the
    # count; Warp input on CUDA launches for every pixel (threads past the count return)
    # and stays asynchronous
    n_launch = int(total.numpy()[0]) if (io.host or io.device.is_cpu) else points.shape[0]
    _launch_polar(points, total, tab_cos, tab_sin, geo.rho_offset, acc, n_launch)
    return PolarVotes(io.out(acc), geo)


def _polar_ws(edges, geo: PolarGeometry, ws: HoughWorkspace) -> PolarVotes:
    if ws.geometry != geo:
        raise ValueError(f"`workspace` holds the polar geometry {ws.geometry}; the arguments give {geo}")
    pts = _compact_ws(edges, None, None, None, ws)
    ws.acc[0].zero_()
    _launch_polar(pts.points, pts.count, ws.tables[0], ws.tables[1], geo.rho_offset, ws.acc0[0],
                  _launch_size(pts.points, pts.count))
    return PolarVotes(ws.acc0[0], geo)


# ============================================================================ peaks


def _launch_peaks(acc, threshold: int, radius: int, count, space: int, cells, votes, hood,
                  listed: tuple | None = None) -> None:
    """Peak search on ready arrays, every frame of a batch in one launch.

    ``acc`` (B, R, C) int32 accumulators of one space (or (R, C): one frame); ``count``
    (B, spaces) int32, zeroed by the caller, column ``space`` counting each frame's
    candidates; ``cells`` (B, P) ``wp.vec2i``, ``votes`` (B, P) int32 and ``hood``
    (B, P, 9) int32 the candidate tables of P rows. ``listed``: (list, counts) of the
    cells that reached ``threshold`` (:meth:`HoughWorkspace.listed_for`): only those are
    tested (the same candidates), and the whole space of a frame whose list overflowed."""
    acc = as_batch(acc, 2)
    tabs = [count, cells, votes, hood]
    if listed is None:
        wp.launch(_kp.find_peaks, dim=acc.shape, inputs=[acc, threshold, radius, space, cells.shape[1]],
                  outputs=tabs, device=acc.device)
        return
    cl, lc = listed
    wp.launch(_kp.find_listed_peaks, dim=cl.shape, inputs=[acc, cl, lc, threshold, radius, space, cells.shape[1]],
              outputs=tabs, device=acc.device)


def hough_peaks(votes: Any, *, threshold: int = 20, radius: int = 2, max_peaks: int = 64,
                capacity: int = 4096, refine: str = "parabola", device: Any = None,
                workspace: HoughWorkspace | None = None) -> Peaks:
    """Peaks of a Hough accumulator: threshold, non-maximum suppression, top-K, sub-bin.

    Parameters
    ----------
    votes : (R, C) int32 array, numpy or Warp
        An accumulator (a space of :func:`hough_dual`, or :func:`hough_polar`'s).
    threshold : int
        Fewest votes of a peak.
    radius : int
        Non-maximum suppression window ``(2 radius + 1)^2``; ties go to the first cell in
        raster order.
    max_peaks : int
        Top-K: the strongest peaks kept.
    capacity : int
        Device list size for candidate peaks (``count`` tells when it overflowed).
    refine : {"parabola", "centroid", "none"}
        Sub-bin refinement from the 3x3 neighbourhood: a parabola through the three cells
        on each axis (the default: more accurate on rendered edges, see the tests), or the
        vote-weighted centroid.
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : HoughWorkspace, optional
        ``votes`` is one of its accumulators: search it into the workspace's candidate
        tables (their ``capacity``) and read back through its host mirrors; also reads
        the last compaction's total into ``workspace.total``.

    Returns
    -------
    Peaks
        Host numpy, strongest first (ties by row, then column): equal on every device.

    Notes
    -----
    A peak has ``votes >= threshold`` and is the maximum of a square window; OpenCV's
    ``HoughLines`` keeps ``votes > threshold`` with a 4-neighbour test (reproduce it with
    ``threshold + 1`` and ``radius=1`` up to the window's corners). Only the candidate list
    (``capacity`` entries of 12 int32) is copied to the host.

    Examples
    --------
    >>> import numpy as np
    >>> acc = np.zeros((5, 7), np.int32); acc[2, 3] = 9; acc[2, 4] = 3
    >>> pk = hough_peaks(acc, threshold=5, device="cpu")
    >>> pk.cells.tolist(), pk.votes.tolist(), round(float(pk.cols[0]), 3)
    ([[2, 3]], [9], 3.1)
    """
    t, r, k, cap, how = _check_peak_args(threshold, radius, max_peaks, capacity, refine)
    if workspace is not None:
        ws = _check_workspace(workspace, None, device)
        return _peaks_ws(ws, (ws.space_of(votes),), t, r, k, how)[0]
    info = check_image(votes, "votes", dtypes=(np.int32,))
    io = Io.of(votes, device, name="votes")
    acc = io.put(votes)
    count = wp.zeros((1, 1), dtype=wp.int32, device=io.device)
    cells = wp.empty((1, cap), dtype=wp.vec2i, device=io.device)
    pv = wp.empty((1, cap), dtype=wp.int32, device=io.device)
    hood = wp.empty((1, cap, 9), dtype=wp.int32, device=io.device)
    _launch_peaks(acc, t, r, count, 0, cells, pv, hood)
    n = int(count.numpy()[0, 0])
    m = min(n, cap)
    if m == 0:
        return _finish_peaks(0, np.zeros((0, 2), np.int32), np.zeros(0, np.int32), np.zeros((0, 9), np.int32), k, how,
                             (info.h, info.w))
    # only the m candidates cross to the host
    return _finish_peaks(n, cells[0][:m].numpy(), pv[0][:m].numpy(), hood[0][:m].numpy(), k, how, (info.h, info.w))


#: Candidate-table rows read back with the counts, in the same synchronisation (corridor
#: frames have tens to a few hundred candidates per space; more are read in a second one).
PEAK_PREFETCH = 256


def _peaks_ws(ws: HoughWorkspace, spaces: tuple, t: int, r: int, k: int, how: str,
              stop_on_overflow: bool = False) -> list[Peaks] | None:
    """Peaks of the workspace's ``spaces`` (searched in every frame of its accumulators, read
    back for frame 0: the host path runs one frame): the counts (with the edge total) and
    the first :data:`PEAK_PREFETCH` rows of every candidate table in one read-back, the
    rest (rarely) in a second; None when ``stop_on_overflow`` and the point list
    overflowed."""
    ws.peak_counts.zero_()
    for s in spaces:
        _launch_peaks(ws.acc[s], t, r, ws.peak_counts, s, ws.cells[s], ws.pv[s], ws.hood[s], ws.listed_for(s, t))
    pre = min(PEAK_PREFETCH, ws.cells[0].shape[1])
    names = [[f"{name}{s}" for name in ("cells", "pv", "hood")] for s in spaces]
    counts, npk, *tabs = ws.mirror.fetch(("counts", 1), ("peak_counts", 1),
                                         *[(nm, pre) for group in names for nm in group])
    ws.total = _edge_total(counts, 0)
    if stop_on_overflow and ws.overflowed:
        return None
    found = [int(npk[0, s]) for s in spaces]
    m = [min(n, ws.cells[s].shape[1]) for n, s in zip(found, spaces)]
    if max(m) > pre:
        tabs = ws.mirror.fetch(*[(nm, ms) for ms, group in zip(m, names) for nm in group])
    return [_finish_peaks(n, *[tab[:ms] for tab in tabs[3 * i:3 * i + 3]], k, how, tuple(ws.acc[s].shape[-2:]))
            for i, (n, ms, s) in enumerate(zip(found, m, spaces))]


def _edge_total(counts: np.ndarray, frame: int) -> int:
    """Frame ``frame``'s edge total in the first rows read back of ``workspace.counts``
    ((B, 1); a 1-d row for one frame)."""
    return int(counts[frame, 0] if counts.ndim == 2 else counts[0])


class DeviceLines(NamedTuple):
    """Image lines left on the device by :func:`device_lines` (working-image pixels).

    Of a batch (:func:`_launch_device_lines`; B frames): ``lines`` (B, M) ``wp.vec3d`` and
    ``votes`` (B, M) int32, each frame's strongest first, M the workspace's ``max_lines``;
    ``count`` (B, 1) int32 (a strided column view): each frame's lines kept before
    ``max_lines`` cut them (frame b's first ``min(count[b, 0], max_lines)`` rows are lines,
    the rest meet no pixel). Of one frame (:func:`device_lines` on a workspace of batch
    1): frame 0's rows, ``lines`` (M,), ``votes`` (M,), ``count`` (1,) (what
    :func:`vpaccel.devices.as_batch` makes a batch of one again). ``max_lines`` the cut;
    ``workspace`` the HoughWorkspace (its ``counts`` hold the edge-pixel totals of the
    compaction they came from)."""

    lines: Any
    votes: Any
    count: Any
    max_lines: int
    workspace: Any


#: The most threads of the block that removes duplicate lines (kernels/peaklines.py
#: ``merge_block``; a thread per candidate line up to this, 2 x 4 x max_lines candidates):
#: it repeats its pass until every line is decided (3-8 passes on photos and renders,
#: bench/NOTES.md, session 3), in one launch; on the H100 the twelve launches of rounds it
#: replaces took 0.13 ms a frame.
MERGE_BLOCK = 1024
_HOW = {"none": 0, "centroid": 1, "parabola": 2}


def device_lines(votes: DualVotes, *, threshold: int = 20, radius: int = 2, max_lines: int = 32,
                 refine: str = "parabola", merge_deg: float = 1.0, merge_px: float = 2.0,
                 workspace: HoughWorkspace) -> DeviceLines:
    """The lines of :func:`lines_from_votes` (without refinement), left on the device.

    Peaks of both spaces (:func:`hough_peaks`: 4 x ``max_lines`` each), then their ranks,
    sub-bin positions and lines, the greedy duplicate removal of :func:`lines_from_peaks`
    (``merge_deg``, ``merge_px``) and the first ``max_lines`` kept lines, in
    ``workspace``'s tables: device kernels only, no host synchronisation, so that a
    captured graph can run from the votes to the segments (:func:`vpaccel.segments.line_segments`
    takes the result). The lines equal the host path's bit for bit (the tests compare them).

    Parameters
    ----------
    votes : DualVotes
        :func:`hough_dual`'s votes into ``workspace``.
    threshold, radius, refine
        As in :func:`hough_peaks`.
    max_lines : int
        At most the workspace's ``max_lines``.
    merge_deg, merge_px : float
        As in :func:`lines_from_peaks`.
    workspace : HoughWorkspace
        A dual-space workspace.

    Returns
    -------
    DeviceLines
        One frame's (M,) arrays for a workspace of batch 1, else the batch's (B, M).
    """
    ws = _check_workspace(workspace, None, None)
    if ws.merge is None:
        raise ValueError("`workspace` must be a dual-space HoughWorkspace (method='dual')")
    if not isinstance(votes, DualVotes) or votes.shallow is not ws.acc0[0] or votes.steep is not ws.acc0[1]:
        raise ValueError("`votes` must be the DualVotes of `workspace` (hough_dual(..., workspace=))")
    args = _device_lines_args(ws, threshold, radius, max_lines, refine, merge_deg, merge_px)
    dl = _launch_device_lines(ws, *args)
    return DeviceLines(*ws.merge.frame0, args[2], ws) if ws.merge.batch == 1 else dl


def _device_lines_args(ws: HoughWorkspace, threshold: int = 20, radius: int = 2, max_lines: int = 32,
                       refine: str = "parabola", merge_deg: float = 1.0, merge_px: float = 2.0) -> tuple:
    """:func:`device_lines`' options checked, as :func:`_launch_device_lines` takes them
    (``t, r, ml, how, cos_tol, merge_px``)."""
    ml = check_int(max_lines, "max_lines", lo=1, hi=ws.merge.max_lines)
    t, r, k, _, how = _check_peak_args(threshold, radius, 4 * ml, PeakOptions().capacity, refine)
    md = check_number(merge_deg, "merge_deg", lo=0.0)
    mp = check_number(merge_px, "merge_px", lo=0.0)
    return t, r, ml, _HOW[how], math.cos(math.radians(md)), mp


def _launch_device_lines(ws: HoughWorkspace, t: int, r: int, ml: int, how: int, cos_tol: float, merge_px: float,
                         acc: tuple | None = None) -> DeviceLines:
    """The launches of :func:`device_lines` for a batch of frames, on ready arrays
    (capturable: no host synchronisation, no allocation): the same launches for B frames
    as for one.

    Parameters
    ----------
    ws : HoughWorkspace
        A dual-space workspace of batch B (``HoughWorkspace.allocate(..., batch=B)``).
    t, r, ml : int
        Checked threshold, radius and ``max_lines`` (at most the workspace's).
    how : int
        Refinement, a value of ``_HOW``.
    cos_tol, merge_px : float
        The duplicate test: ``cos(merge_deg)`` and ``merge_px``.
    acc : (shallow, steep), optional
        The accumulators, each (B, R, C) int32 (or (R, C) when B = 1); default
        ``ws.acc``.

    Returns
    -------
    DeviceLines
        The batch's (B, M) lines and votes and (B, 1) kept counts (views of ``ws.merge``).
    """
    tb, geo, dev = ws.merge, ws.geometry, ws.device
    own = acc is None  # (the workspace's accumulators: their listed cells, when listed at t)
    acc = tuple(as_batch(a, 2) for a in (ws.acc if acc is None else acc))
    nb = tb.batch
    if any(a.shape[0] != nb for a in acc):
        raise ValueError(f"`acc` must hold the workspace's {nb} frames; got {[a.shape[0] for a in acc]}")
    k = 4 * ml
    n_all, kept = tb.views[2], tb.views[3]
    with cpu_tile_scope(dev):  # (a tile module: one thread at a time on Warp's CPU)
        ws.peak_counts.zero_()
        for s in (0, 1):
            _launch_peaks(acc[s], t, r, ws.peak_counts, s, ws.cells[s], ws.pv[s], ws.hood[s],
                          ws.listed_for(s, t) if own else None)
        for s in (0, 1):
            u0 = geo.centre(s)
            wp.launch(_kl.rank_peaks, dim=(nb, ws.cells[s].shape[1]),
                      inputs=[ws.peak_counts, ws.cells[s], ws.pv[s], ws.hood[s], s, k, how, *acc[s].shape[1:],
                              geo.slopes, geo.step, u0, geo._uv(s)[0] - 1 - u0],
                      outputs=[tb.counts, tb.peak_lines, tb.peak_votes], device=dev)
        cx, cy = (geo.width - 1) / 2.0, (geo.height - 1) / 2.0
        wp.launch(_kl.merge_order, dim=(nb, 2 * k), inputs=[tb.counts, tb.peak_lines, tb.peak_votes, k, cx, cy],
                  outputs=[n_all, tb.lines, tb.votes, tb.rc], device=dev)
        tb.state.zero_()
        kept.zero_()
        wp.launch_tiled(_kl.merge_block, dim=[nb], block_dim=min(MERGE_BLOCK, 32 * -(-2 * k // 32)), device=dev,
                        inputs=[n_all, tb.lines, tb.rc, cos_tol, merge_px, tb.state])
        wp.launch(_kl.pad_lines, dim=(nb, tb.max_lines), outputs=[tb.out_lines, tb.out_votes], device=dev)
        wp.launch(_kl.compact_kept, dim=(nb, 2 * k), inputs=[n_all, tb.lines, tb.votes, tb.state, ml],
                  outputs=[kept, tb.out_lines, tb.out_votes], device=dev)
    return DeviceLines(tb.out_lines, tb.out_votes, kept, ml, ws)


def _fetch_lines(ws: HoughWorkspace, ml: int, frame: int = 0) -> Lines | None:
    """Frame ``frame``'s lines of :func:`device_lines` read back (one synchronisation, with
    the edge total; the line tables' copy is the batch's); None when the point list
    overflowed."""
    tb = ws.merge
    tb.mirror.queue(("merge_counts", 4))  # (packed: all the tables in one copy)
    counts, = ws.mirror.fetch(("counts", min(frame + 1, ws.counts.shape[0])))
    merged, lines, votes = tb.mirror.read(("merge_counts", 4), ("merge_lines", ml), ("merge_votes", ml), wait=False,
                                          frame=frame)
    ws.total = _edge_total(counts, frame)
    if ws.overflowed:
        return None
    n = min(int(merged[3]), ml)
    return Lines(lines[:n].reshape(n, 3).astype(np.float64), votes[:n].astype(np.int64))


# ============================================================================ lines


def _launch_line_moments(points, grads, use_grad: bool, count, lines, tol: float, cos2: float, weight_scale: float,
                         moments, n_launch: int) -> None:
    """Line-support moments on ready arrays (``moments`` (L, 6) int64 zeroed by the caller;
    ``grads`` any wp.vec2f array when ``use_grad`` is False)."""
    if n_launch <= 0 or lines.shape[0] == 0:
        return
    wp.launch(_kp.line_moments, dim=n_launch,
              inputs=[points, grads, 1 if use_grad else 0, count, lines, float(tol), float(cos2), float(weight_scale)],
              outputs=[moments], device=points.device)


def refine_lines(lines: Any, points: Any, *, count: Any = None, grads: Any = None, distance: float = 2.0,
                 max_angle_deg: float = 20.0, iterations: int = 3, weights: str = "gradient",
                 weight_scale: float = 1.0, min_support: int = 8, scale: Any = 1.0, device: Any = None,
                 workspace: HoughWorkspace | None = None) -> Lines:
    """Fit each line by weighted total least squares to the edge points near it.

    Parameters
    ----------
    lines : (n, 3) float array of (a, b, c), or Lines
        Candidate lines in the points' pixel coordinates (for example
        :func:`lines_from_peaks` with ``scale=1``).
    points : (N, 2) integer numpy array, ``wp.vec2i`` array, or EdgePoints
        Edge points; ``count`` and ``grads`` as in :func:`hough_dual`.
    distance : float
        A point within ``distance`` pixels of the current line takes part. 2 covers both
        flanks of a thin (ridge) line, whose thresholded gradient gives two bands about
        2 px apart; a smaller value locks onto one flank.
    max_angle_deg : float
        With ``grads``, a point takes part only if its gradient is within this angle of
        the line normal (either sign: both sides of a ridge count).
    iterations : int
        Fits; each uses the points near the previous fit.
    weights : {"gradient", "unit"}
        Weight of a point: ``rint(|g . n| * weight_scale)`` (the gradient along the normal,
        which centres the fit on the edge's strongest response) or 1. Without ``grads``
        weights are 1.
    weight_scale : float
        Scale of the integer gradient weights (1 suits Sobel of 8-bit images; use a larger
        one for gradients of images in [0, 1]).
    min_support : int
        A line whose total weight is below this keeps its previous estimate.
    scale : float or (sx, sy)
        As :func:`lines_from_peaks`: scale of the returned lines (the fit is in the
        points' pixels).
    device : None, "cpu", "cuda" or "cuda:N"
    workspace : HoughWorkspace, optional
        Use its line and moment tables (up to its ``max_lines`` lines; Warp ``points``).

    Returns
    -------
    Lines
        Refined lines (canonical form, output pixels), the input votes (zeros for a plain
        array) and ``support``: the total weight fitted per line.

    Notes
    -----
    The moments are integer sums accumulated with int64 atomics (order-free), so CPU and
    CUDA give the same fit; the fit itself (L small problems) runs on the host.
    """
    abc, votes, d, a, it, wmode, ws, ms, sc = _check_refine_args(
        lines, distance, max_angle_deg, iterations, weights, weight_scale, min_support, scale)
    pts, cnt, grd, on_warp = _check_points(points, count, grads, None)
    io = _device_of(on_warp, pts, device)
    use_grad = grd is not None
    cos2 = math.cos(math.radians(a)) ** 2
    wscale = ws if (use_grad and wmode == "gradient") else 0.0
    wpts, wgrd, n_launch = _points_on(io.device, pts, cnt, grd, on_warp)
    wcnt = _count_array(io, cnt)
    L = abc.shape[0]
    support = np.zeros(L, np.int64)
    if workspace is not None:
        workspace = _check_workspace(workspace, None, device)
        if not on_warp or L > workspace.rlines.shape[0] or not use_grad:
            workspace = None  # not what the workspace was made for: the allocating path
    if L and n_launch:
        if workspace is not None:
            mom, wl, back = workspace.rmom[:L], workspace.rlines[:L], workspace.mirror
        else:
            mom, wl, back = (wp.empty((L, 6), dtype=wp.int64, device=io.device),
                             wp.empty(L, dtype=wp.vec3d, device=io.device), HostMirror({}))
        dummy = wgrd if use_grad else wp.empty(1, dtype=wp.vec2f, device=io.device)
        for _ in range(it):
            mom.zero_()
            wl.assign(abc)
            _launch_line_moments(wpts, dummy, use_grad, wcnt, wl, d, cos2 if use_grad else 0.0, wscale, mom, n_launch)
            abc, support = _fit_moments(back.fetch(("rmom", L))[0] if workspace is not None else mom.numpy(), abc, ms)
    return Lines(_scale_lines(abc, sc), votes, support)


# ============================================================================ chain


def hough_lines(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0, gate_deg: float | None = None,
                threshold: int = 20, radius: int = 2, max_lines: int = 32, refine: bool = True,
                scale: Any = 1.0, device: Any = None, workspace: HoughWorkspace | None = None) -> Lines:
    """Points to image lines: :func:`hough_dual`, :func:`hough_peaks` on both spaces,
    :func:`lines_from_peaks` and (``refine``) :func:`refine_lines`.

    Parameters are those of the steps; ``max_lines`` bounds the lines returned (4 x that
    many peaks per space are considered). Returns :class:`Lines` in output pixels
    (``scale``); with ``refine`` (the default) lines are refined on the points' pixels
    first and ``support`` is set.

    With ``workspace`` (``points`` from :func:`compact_edges` into the same workspace)
    every step runs on its arrays, with three read-backs before refinement (counts,
    candidate tables, and one per refinement pass); when the point list overflowed, the
    result is empty and ``workspace.overflowed`` is True (grow it and run the frame again).

    Examples
    --------
    >>> import numpy as np
    >>> e = np.zeros((60, 80), np.uint8); e[20, :] = 255  # the line y = 20
    >>> lines = hough_lines(compact_edges(e, device="cpu"), e.shape, threshold=40, device="cpu")
    >>> np.round(lines.lines, 6).tolist(), lines.votes.tolist()
    ([[0.0, 1.0, -20.0]], [80])
    """
    shp = _check_shape(shape)
    check_int(max_lines, "max_lines", lo=1)
    dual = hough_dual(points, shp, count=count, grads=grads, slope_steps=slope_steps,
                      intercept_step=intercept_step, gate_deg=gate_deg, device=device, workspace=workspace)
    return lines_from_votes(dual, points, count=count, grads=grads, threshold=threshold, radius=radius,
                            max_lines=max_lines, refine=refine, scale=scale, device=device, workspace=workspace)


def lines_from_votes(votes: DualVotes, points: Any, *, count: Any = None, grads: Any = None, threshold: int = 20,
                     radius: int = 2, max_lines: int = 32, refine: bool = True, scale: Any = 1.0, device: Any = None,
                     workspace: HoughWorkspace | None = None) -> Lines:
    """The second half of :func:`hough_lines`, from :func:`hough_dual`'s votes: peaks of
    both spaces (4 x ``max_lines`` each), :func:`lines_from_peaks`, and (``refine``)
    :func:`refine_lines` on ``points``. ``hough_lines = lines_from_votes(hough_dual(...))``;
    a captured CUDA graph runs :func:`hough_dual` and this runs after it.
    """
    if not isinstance(votes, DualVotes):
        raise TypeError(f"`votes` must be DualVotes (from hough_dual); got {type(votes).__name__}")
    ml = check_int(max_lines, "max_lines", lo=1)
    if workspace is None:
        pk = tuple(hough_peaks(acc, threshold=threshold, radius=radius, max_peaks=4 * ml, device=device)
                   for acc in (votes.shallow, votes.steep))
    else:
        ws = _check_workspace(workspace, None, device)
        if votes.shallow is not ws.acc0[0] or votes.steep is not ws.acc0[1]:
            raise ValueError("`votes` must be the accumulators of `workspace` (hough_dual(..., workspace=))")
        if not refine and ws.merge is not None and ml <= ws.merge.max_lines:
            # the lines on the device, one read-back
            device_lines(votes, threshold=threshold, radius=radius, max_lines=ml, refine=PeakOptions().refine,
                         workspace=ws)
            lines = _fetch_lines(ws, ml)
            if lines is None:
                return Lines(np.zeros((0, 3)), np.zeros(0, np.int64))
            return Lines(_scale_lines(lines.lines, _check_scale(scale)), lines.votes)
        t, r, k, _, how = _check_peak_args(threshold, radius, 4 * ml, PeakOptions().capacity, PeakOptions().refine)
        pk = _peaks_ws(ws, (0, 1), t, r, k, how, stop_on_overflow=True)
        if pk is None:
            return Lines(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64) if refine else None)
    lines = lines_from_peaks(tuple(pk), votes.geometry, max_lines=ml)
    if refine:
        lines = (refine_lines(lines, points, count=count, grads=grads, device=device, workspace=workspace)
                 if lines.lines.shape[0] else Lines(lines.lines, lines.votes, np.zeros(0, np.int64)))
    return Lines(_scale_lines(lines.lines, _check_scale(scale)), lines.votes, lines.support)

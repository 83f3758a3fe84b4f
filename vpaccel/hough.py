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
from .devices import DeviceError, Io, init, is_warp_array

__all__ = [
    "DEFAULT_SLOPE_STEPS",
    "EdgePoints",
    "DualGeometry",
    "DualVotes",
    "PolarGeometry",
    "PolarVotes",
    "Peaks",
    "Lines",
    "compact_edges",
    "dual_geometry",
    "polar_geometry",
    "hough_dual",
    "hough_polar",
    "hough_peaks",
    "lines_from_peaks",
    "refine_lines",
    "hough_lines",
]

wp = init()

from .kernels import compact as _kc  # noqa: E402  (Warp must be initialised quietly first)
from .kernels import hough as _kh  # noqa: E402
from .kernels import peaks as _kp  # noqa: E402

#: Default slope resolution ``K``: slopes ``k / K`` for ``k = -K..K`` in each dual space.
DEFAULT_SLOPE_STEPS = 256


# ============================================================================ results


class EdgePoints(NamedTuple):
    """Compacted edge points.

    For numpy input: ``points`` (n, 2) int32 ``(x, y)`` in row-major order, ``grads``
    (n, 2) float32 ``(gx, gy)`` or None, ``count`` the number of edge pixels (an int;
    ``count > len(points)`` means the capacity overflowed and the list was cut).
    For Warp input: ``points`` a ``wp.vec2i`` array of the full capacity, ``grads`` a
    ``wp.vec2f`` array or None, ``count`` a one-element int32 device array (no host sync).
    """

    points: Any
    grads: Any
    count: Any

    @property
    def overflow(self) -> bool:
        """True when there were more edge pixels than capacity (host sync on Warp)."""
        n = int(self.count.numpy()[0]) if is_warp_array(self.count) else int(self.count)
        return n > self.points.shape[0]


@dataclass(frozen=True)
class DualGeometry:
    """Bins of the two dual-space accumulators of an ``height`` x ``width`` image.

    Row ``j`` of either accumulator is the slope ``m = (j - slopes) / slopes``; column
    ``b`` is the intercept ``c = b * step / slopes - (U - 1 - u0)`` of ``v = m (u - u0) +
    c``, with ``(u, v) = (x, y)`` and ``U`` the width for the shallow space (lines ``y = m x
    + c'``) and ``(u, v) = (y, x)``, ``U`` the height for the steep one (``x = m y + c'``);
    ``u0 = (U - 1) // 2`` is the middle column (row).
    """

    height: int
    width: int
    slopes: int  # K
    step: int  # intercept step in units of 1/K pixel

    @property
    def n_slopes(self) -> int:
        return 2 * self.slopes + 1

    @property
    def intercept_step(self) -> float:
        """Intercept bin width in pixels (``step / slopes``)."""
        return self.step / self.slopes

    def _uv(self, space: int) -> tuple[int, int]:
        return (self.width, self.height) if space == 0 else (self.height, self.width)

    def centre(self, space: int) -> int:
        """Column ``u0`` (x for shallow, y for steep) at which intercepts are measured."""
        u, _ = self._uv(space)
        return (u - 1) // 2

    def offset(self, space: int) -> int:
        u, _ = self._uv(space)
        return (u - 1 - self.centre(space)) * self.slopes + self.step // 2

    def n_intercepts(self, space: int) -> int:
        u, v = self._uv(space)
        top = (v - 1) * self.slopes + (u - 1 - self.centre(space)) * self.slopes + self.offset(space)
        return top // self.step + 1

    def shape(self, space: int) -> tuple[int, int]:
        """Accumulator shape of space 0 (shallow) or 1 (steep)."""
        return (self.n_slopes, self.n_intercepts(space))

    def slope(self, row) -> np.ndarray:
        return (np.asarray(row, np.float64) - self.slopes) / self.slopes

    def intercept(self, space: int, col) -> np.ndarray:
        """Intercept ``c`` (at ``u = u0``) of (fractional) column ``col``."""
        u, _ = self._uv(space)
        return np.asarray(col, np.float64) * self.step / self.slopes - (u - 1 - self.centre(space))

    def lines(self, space: int, row, col) -> np.ndarray:
        """Image lines (n, 3) of (fractional) bins ``(row, col)`` of a space."""
        m = self.slope(row)
        c = self.intercept(space, col) - m * self.centre(space)
        one = np.ones_like(m)
        # shallow: m x - y + c = 0; steep: -x + m y + c = 0
        abc = np.stack([m, -one, c], axis=-1) if space == 0 else np.stack([-one, m, c], axis=-1)
        return _canonical(abc)


class DualVotes(NamedTuple):
    """The two dual-space accumulators (int32, ``geometry.shape(0)`` and ``.shape(1)``)."""

    shallow: Any
    steep: Any
    geometry: DualGeometry


@dataclass(frozen=True)
class PolarGeometry:
    """Bins of OpenCV's polar accumulator (``HoughLinesStandard``), without its border."""

    height: int
    width: int
    rho: float  # float32 value, as OpenCV uses it
    theta: float  # float32 value
    min_theta: float
    numangle: int
    numrho: int

    @property
    def rho_offset(self) -> int:
        return (self.numrho - 1) // 2

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """OpenCV's float32 ``(angles, tabCos, tabSin)`` (``cos/sin(angle) / rho``)."""
        irho = np.float32(1.0) / np.float32(self.rho)
        ang = np.float32(self.min_theta)
        step = np.float32(self.theta)
        angles = np.empty(self.numangle, np.float32)
        for n in range(self.numangle):  # OpenCV accumulates the angle in float32
            angles[n] = ang
            ang = np.float32(ang + step)
        a64 = angles.astype(np.float64)
        tab_cos = (np.cos(a64) * np.float64(irho)).astype(np.float32)
        tab_sin = (np.sin(a64) * np.float64(irho)).astype(np.float32)
        return angles, tab_cos, tab_sin

    def lines(self, row, col) -> np.ndarray:
        """Image lines (n, 3) of (fractional) bins ``(angle row, rho col)``."""
        angles, _, _ = self.tables()
        row = np.asarray(row, np.float64)
        t = float(self.min_theta) + row * float(self.theta)
        exact = np.isclose(row, np.round(row))
        t = np.where(exact, angles[np.clip(np.round(row).astype(int), 0, self.numangle - 1)], t)
        r = (np.asarray(col, np.float64) - self.rho_offset) * self.rho
        return _canonical(np.stack([np.cos(t), np.sin(t), -r], axis=-1))


class PolarVotes(NamedTuple):
    """The polar accumulator (numangle, numrho) int32 and its geometry."""

    votes: Any
    geometry: PolarGeometry


class Peaks(NamedTuple):
    """Peaks of one accumulator, host numpy, sorted by votes (descending), then cell.

    ``cells`` (n, 2) int (row, col); ``rows``/``cols`` (n,) float64 sub-bin positions;
    ``votes`` (n,) int64; ``count`` the number of peaks found before ``max_peaks`` (may
    exceed ``capacity``, in which case some peaks were dropped).
    """

    cells: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    votes: np.ndarray
    count: int


class Lines(NamedTuple):
    """Image lines, host numpy: ``lines`` (n, 3) float64 ``(a, b, c)``, ``a^2 + b^2 = 1``;
    ``votes`` (n,) int64 Hough votes; ``support`` (n,) int64 total refinement weight of the
    points fitted (None before :func:`refine_lines`)."""

    lines: np.ndarray
    votes: np.ndarray
    support: Any = None


# ============================================================================ helpers


def _canonical(abc: np.ndarray) -> np.ndarray:
    """Normalise (..., 3) lines to a^2 + b^2 = 1 with (a, b) = (cos t, sin t), t in [0, pi)."""
    abc = np.asarray(abc, np.float64)
    norm = np.hypot(abc[..., 0], abc[..., 1])
    out = abc / np.where(norm > 0, norm, 1.0)[..., None]
    flip = (out[..., 1] < 0) | ((out[..., 1] == 0) & (out[..., 0] < 0))
    out[flip] *= -1.0
    return out + 0.0  # no negative zeros


def _check_shape(shape: Any, name: str = "shape") -> tuple[int, int]:
    if not isinstance(shape, (tuple, list)) or len(shape) < 2:
        raise TypeError(f"`{name}` must be an image shape (H, W); got {shape!r}")
    return check_int(shape[0], f"{name}[0]", lo=1), check_int(shape[1], f"{name}[1]", lo=1)


def _check_scale(scale: Any) -> tuple[float, float]:
    if isinstance(scale, (tuple, list, np.ndarray)):
        vals = list(np.asarray(scale).ravel())
        if len(vals) != 2:
            raise ValueError(f"`scale` must be a number or a pair (sx, sy); got {scale!r}")
    else:
        vals = [scale, scale]
    sx, sy = (check_number(v, "scale") for v in vals)
    if sx <= 0 or sy <= 0:
        raise ValueError(f"`scale` must be positive; got {scale!r}")
    return sx, sy


def _scale_lines(abc: np.ndarray, scale: tuple[float, float]) -> np.ndarray:
    """Lines in an image resized by ``scale`` (original / resized) back to the original.

    Pixel centres map as ``cv2.resize`` maps them: ``X = (x + 0.5) * s - 0.5``.
    """
    sx, sy = scale
    if sx == 1.0 and sy == 1.0:
        return abc
    a, b, c = abc[..., 0], abc[..., 1], abc[..., 2]
    out = np.stack([a / sx, b / sy, c + a * (0.5 / sx - 0.5) + b * (0.5 / sy - 0.5)], axis=-1)
    return _canonical(out)


def _check_points(points: Any, count: Any, grads: Any, shape: tuple[int, int] | None):
    """Normalise (points, count, grads) to numpy or Warp; returns (pts, cnt, grd, warp?)."""
    if isinstance(points, EdgePoints):
        if count is None:
            count = points.count
        if grads is None:
            grads = points.grads
        points = points.points
    if is_warp_array(points):
        if points.dtype != wp.vec2i or points.ndim != 1:
            raise TypeError("`points` as a Warp array must be a 1-D wp.vec2i array; "
                            f"got ndim {points.ndim} dtype {points.dtype.__name__}")
        if grads is not None:
            if not is_warp_array(grads) or grads.dtype != wp.vec2f or grads.shape[0] < points.shape[0]:
                raise TypeError("`grads` with Warp `points` must be a wp.vec2f array at least as long as `points`")
            if grads.device != points.device:
                raise DeviceError(f"`grads` lives on {grads.device.alias} but `points` on {points.device.alias}")
        if is_warp_array(count):
            if count.dtype != wp.int32 or count.shape[0] < 1:
                raise TypeError("`count` as a Warp array must be int32 with one element")
            if count.device != points.device:
                raise DeviceError(f"`count` lives on {count.device.alias} but `points` on {points.device.alias}")
        elif count is None:
            count = points.shape[0]
        else:
            count = check_int(count, "count", lo=0)
        return points, count, grads, True
    if not isinstance(points, np.ndarray):
        raise TypeError("`points` must be an (N, 2) integer numpy array, a wp.vec2i array or EdgePoints; "
                        f"got {type(points).__name__}")
    if points.ndim != 2 or points.shape[1] != 2 or points.dtype.kind not in "iu":
        raise ValueError("`points` must be an (N, 2) integer array of (x, y); "
                         f"got shape {points.shape} and dtype {points.dtype}")
    n = points.shape[0]
    if count is None:
        count = n
    elif is_warp_array(count):
        raise TypeError("`count` must be an int when `points` is a numpy array")
    else:
        count = check_int(count, "count", lo=0, hi=n)
    pts = np.ascontiguousarray(points[:count], dtype=np.int32)
    if shape is not None and count:
        h, w = shape
        if pts[:, 0].min() < 0 or pts[:, 0].max() >= w or pts[:, 1].min() < 0 or pts[:, 1].max() >= h:
            raise ValueError(f"`points` must lie inside the image of `shape` {(h, w)} (0 <= x < {w}, 0 <= y < {h})")
    if grads is not None:
        grads = np.asarray(grads)
        if grads.ndim != 2 or grads.shape[1] != 2 or grads.shape[0] < count or grads.dtype.kind != "f":
            raise ValueError("`grads` must be an (N, 2) float array of (gx, gy) matching `points`; "
                             f"got shape {grads.shape} and dtype {grads.dtype}")
        grads = np.ascontiguousarray(grads[:count], dtype=np.float32)
        if not np.isfinite(grads).all():
            raise ValueError("`grads` must hold finite values")
    return pts, count, grads, False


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
    if points.device.is_cpu:
        return min(int(count.numpy()[0]), points.shape[0])
    return points.shape[0]


def _count_array(io: Io, count: Any):
    if is_warp_array(count):
        return count
    return wp.array(np.array([count], np.int32), dtype=wp.int32, device=io.device)


# ============================================================================ compaction


def _n_chunks(width: int) -> int:
    return (width + _kc.CHUNK - 1) // _kc.CHUNK


def _launch_compact(edges, gx, gy, counts, offsets, points, grads, total) -> None:
    """Compaction launches on ready arrays (``counts``/``offsets``: H * ceil(W/32) int32)."""
    nchunk = _n_chunks(edges.shape[1])
    dev = edges.device
    wp.launch(_kc.count_chunks, dim=counts.shape[0], inputs=[edges, nchunk], outputs=[counts], device=dev)
    wp.utils.array_scan(counts, offsets, inclusive=False)
    use_grad = grads is not None
    if not use_grad:
        gx, gy, grads = _no_gradients(dev)
    wp.launch(_kc.write_points, dim=counts.shape[0],
              inputs=[edges, gx, gy, int(use_grad), nchunk, counts, offsets, points.shape[0]],
              outputs=[points, grads, total], device=dev)


_empty_gradients: dict = {}


def _no_gradients(device):
    """Empty (gx, gy, grads) placeholders for a compaction without gradients, one set per device."""
    hit = _empty_gradients.get(device.alias)
    if hit is None:
        hit = (wp.empty((0, 0), dtype=wp.float32, device=device), wp.empty((0, 0), dtype=wp.float32, device=device),
               wp.empty(0, dtype=wp.vec2f, device=device))
        _empty_gradients[device.alias] = hit
    return hit


def _as_edges(edges: Any):
    if isinstance(edges, np.ndarray) and edges.dtype == np.bool_:
        edges = edges.view(np.uint8)
    info = check_image(edges, "edges", dtypes=(np.uint8,))
    return edges, info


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
                  device: Any = None) -> EdgePoints:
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
    cap = info.h * info.w if capacity is None else check_int(capacity, "capacity", lo=1)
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


# ============================================================================ voting


def dual_geometry(shape: Any, *, slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0) -> DualGeometry:
    """The :class:`DualGeometry` for an image ``shape`` (H, W) and the resolutions.

    ``intercept_step`` (pixels) is rounded to a multiple of ``1 / slope_steps`` (at least
    one such unit), so that every bin is an exact integer computation.
    """
    h, w = _check_shape(shape)
    k = check_int(slope_steps, "slope_steps", lo=1, hi=4096)
    dc = check_number(intercept_step, "intercept_step", positive=True)
    step = max(1, int(round(dc * k)))
    if (h + 2 * w) * k >= 2**31 - 1 or (w + 2 * h) * k >= 2**31 - 1:
        raise ValueError(f"`slope_steps`={k} is too large for an image of shape {(h, w)} (int32 bins)")
    return DualGeometry(h, w, k, step)


def _launch_dual(points, count, geo: DualGeometry, acc_shallow, acc_steep, n_launch: int, grads=None,
                 sin2=None) -> None:
    """Dual-space vote on ready arrays (accumulators must be zeroed by the caller)."""
    if n_launch <= 0:
        return
    dim = (n_launch, 2, (geo.n_slopes + _kh.RUN - 1) // _kh.RUN)
    dev = points.device
    if grads is None:
        wp.launch(_kh.vote_dual, dim=dim,
                  inputs=[points, count, geo.slopes, geo.step, geo.centre(0), geo.centre(1), geo.offset(0),
                          geo.offset(1)],
                  outputs=[acc_shallow, acc_steep], device=dev)
    else:
        wp.launch(_kh.vote_dual_gated, dim=dim,
                  inputs=[points, grads, count, geo.slopes, geo.step, geo.centre(0), geo.centre(1), geo.offset(0),
                          geo.offset(1), float(sin2)],
                  outputs=[acc_shallow, acc_steep], device=dev)


def _gate_sin2(gate_deg: Any) -> float | None:
    if gate_deg is None:
        return None
    g = check_number(gate_deg, "gate_deg")
    if not 0 < g <= 90:
        raise ValueError(f"`gate_deg` must be in (0, 90]; got {g}")
    return float(np.float32(math.sin(math.radians(g)) ** 2))


def hough_dual(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
               slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0,
               gate_deg: float | None = None, device: Any = None) -> DualVotes:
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
    io = _device_of(on_warp, pts, device)
    acc0 = wp.zeros(geo.shape(0), dtype=wp.int32, device=io.device)
    acc1 = wp.zeros(geo.shape(1), dtype=wp.int32, device=io.device)
    if on_warp:
        n_launch = _launch_size(pts, cnt)
        wpts, wgrd = pts, grd
    else:
        n_launch = cnt
        wpts = wp.array(pts.reshape(-1, 2) if cnt else np.zeros((1, 2), np.int32), dtype=wp.vec2i, device=io.device)
        wgrd = None
        if grd is not None:
            wgrd = wp.array(grd if cnt else np.zeros((1, 2), np.float32), dtype=wp.vec2f, device=io.device)
    _launch_dual(wpts, _count_array(io, cnt), geo, acc0, acc1, n_launch,
                 grads=wgrd if sin2 is not None else None, sin2=sin2)
    if on_warp:
        return DualVotes(acc0, acc1, geo)
    return DualVotes(acc0.numpy(), acc1.numpy(), geo)


def polar_geometry(shape: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                   max_theta: float = np.pi) -> PolarGeometry:
    """OpenCV's polar accumulator size for an image ``shape``: ``numangle`` x ``numrho``.

    ``numangle = floor((max_theta - min_theta) / theta) + 1``, less one when the last angle
    would repeat the first modulo pi; ``numrho = cvRound((2 (W + H) + 1) / rho)``.
    ``rho`` and ``theta`` are used as float32, as OpenCV does.
    """
    h, w = _check_shape(shape)
    r = check_number(rho, "rho")
    t = check_number(theta, "theta")
    lo = check_number(min_theta, "min_theta")
    hi = check_number(max_theta, "max_theta")
    if r <= 0:
        raise ValueError(f"`rho` must be > 0; got {r}")
    if t <= 0:
        raise ValueError(f"`theta` must be > 0; got {t}")
    if hi < lo:
        raise ValueError(f"`max_theta` must be >= `min_theta`; got {hi} < {lo}")
    r32 = float(np.float32(r))
    t32 = float(np.float32(t))
    numangle = math.floor((hi - lo) / t32) + 1
    if numangle > 1 and abs(math.pi - (numangle - 1) * t32) < t32 / 2:
        numangle -= 1
    numrho = int(np.rint(np.float32(2 * (w + h) + 1) / np.float32(r32)))
    if numangle * numrho > 2**28:
        raise ValueError(f"`rho`/`theta` give an accumulator of {numangle} x {numrho} cells; too large")
    return PolarGeometry(h, w, r32, t32, float(lo), int(numangle), int(numrho))


def _launch_polar(points, count, tab_cos, tab_sin, rho_offset: int, acc, n_launch: int) -> None:
    """Polar vote on ready arrays (``acc`` zeroed by the caller)."""
    if n_launch <= 0:
        return
    wp.launch(_kh.vote_polar, dim=(n_launch, (acc.shape[0] + _kh.RUN - 1) // _kh.RUN),
              inputs=[points, count, tab_cos, tab_sin, rho_offset], outputs=[acc], device=acc.device)


def hough_polar(edges: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                max_theta: float = np.pi, device: Any = None) -> PolarVotes:
    """Standard polar Hough accumulator, vote for vote equal to OpenCV's ``HoughLines``.

    Parameters
    ----------
    edges : (H, W) uint8 (or bool numpy) array, numpy or Warp
        Edge map; every non-zero pixel votes.
    rho, theta, min_theta, max_theta : float
        As ``cv2.HoughLines`` (pixels, radians).
    device : None, "cpu", "cuda" or "cuda:N"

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
    io = Io.of(edges, device, name="edges")
    _, tc, ts = geo.tables()
    tab_cos = wp.array(tc, dtype=wp.float32, device=io.device)
    tab_sin = wp.array(ts, dtype=wp.float32, device=io.device)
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


# ============================================================================ peaks


_PEAK_REFINE = ("centroid", "parabola", "none")


def _launch_peaks(acc, threshold: int, radius: int, count, cells, votes, hood) -> None:
    """Peak search on ready arrays (``count`` zeroed by the caller)."""
    wp.launch(_kp.find_peaks, dim=acc.shape, inputs=[acc, threshold, radius, cells.shape[0]],
              outputs=[count, cells, votes, hood], device=acc.device)


def _refine_offsets(hood: np.ndarray, how: str) -> tuple[np.ndarray, np.ndarray]:
    """Sub-bin (row, col) offsets in [-1, 1] from (n, 9) 3x3 neighbourhoods, float64."""
    h = hood.reshape(-1, 3, 3).astype(np.float64)
    if how == "none" or h.shape[0] == 0:
        z = np.zeros(h.shape[0])
        return z, z.copy()
    if how == "centroid":
        tot = h.sum(axis=(1, 2))
        tot = np.where(tot > 0, tot, 1.0)
        dr = (h[:, 2, :].sum(axis=1) - h[:, 0, :].sum(axis=1)) / tot
        dc = (h[:, :, 2].sum(axis=1) - h[:, :, 0].sum(axis=1)) / tot
        return dr, dc

    def para(lo, mid, hi):
        den = lo - 2.0 * mid + hi
        off = np.where(den < 0, 0.5 * (lo - hi) / np.where(den < 0, den, -1.0), 0.0)
        return np.clip(off, -0.5, 0.5)

    return para(h[:, 0, 1], h[:, 1, 1], h[:, 2, 1]), para(h[:, 1, 0], h[:, 1, 1], h[:, 1, 2])


def _finish_peaks(n: int, cells: np.ndarray, votes: np.ndarray, hood: np.ndarray, max_peaks: int, how: str,
                  shape: tuple[int, int]) -> Peaks:
    m = min(n, cells.shape[0])
    cells, votes, hood = cells[:m].reshape(m, 2).astype(np.int64), votes[:m].astype(np.int64), hood[:m]
    order = np.lexsort((cells[:, 1], cells[:, 0], -votes))[:max_peaks]
    cells, votes, hood = cells[order], votes[order], hood[order]
    dr, dc = _refine_offsets(hood, how)
    # on the accumulator's edge one neighbour is missing (not zero): no refinement across
    # it (a dual-space line at exactly 45 degrees would otherwise be pulled inwards)
    dr = np.where((cells[:, 0] == 0) | (cells[:, 0] == shape[0] - 1), 0.0, dr)
    dc = np.where((cells[:, 1] == 0) | (cells[:, 1] == shape[1] - 1), 0.0, dc)
    return Peaks(cells, cells[:, 0] + dr, cells[:, 1] + dc, votes, n)


def _check_peak_args(threshold, radius, max_peaks, capacity, refine):
    t = check_int(threshold, "threshold", lo=1)
    r = check_int(radius, "radius", lo=0, hi=32)
    k = check_int(max_peaks, "max_peaks", lo=1)
    cap = check_int(capacity, "capacity", lo=1)
    how = check_choice(refine, "refine", _PEAK_REFINE)
    return t, r, k, cap, how


def hough_peaks(votes: Any, *, threshold: int = 20, radius: int = 2, max_peaks: int = 64,
                capacity: int = 4096, refine: str = "parabola", device: Any = None) -> Peaks:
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
    info = check_image(votes, "votes", dtypes=(np.int32,))
    io = Io.of(votes, device, name="votes")
    acc = io.put(votes)
    count = wp.zeros(1, dtype=wp.int32, device=io.device)
    cells = wp.empty(cap, dtype=wp.vec2i, device=io.device)
    pv = wp.empty(cap, dtype=wp.int32, device=io.device)
    hood = wp.empty((cap, 9), dtype=wp.int32, device=io.device)
    _launch_peaks(acc, t, r, count, cells, pv, hood)
    n = int(count.numpy()[0])
    m = min(n, cap)
    if m == 0:
        return _finish_peaks(0, np.zeros((0, 2), np.int32), np.zeros(0, np.int32), np.zeros((0, 9), np.int32), k, how,
                             (info.h, info.w))
    # only the m candidates cross to the host
    return _finish_peaks(n, cells[:m].numpy(), pv[:m].numpy(), hood[:m].numpy(), k, how, (info.h, info.w))


# ============================================================================ lines


def _merge_lines(abc: np.ndarray, votes: np.ndarray, shape: tuple[int, int], merge_deg: float,
                 merge_px: float, max_lines: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Greedy duplicate removal, strongest first: drop a line whose angle is within
    ``merge_deg`` of a kept one and whose distance from the image centre differs by less
    than ``merge_px``. The duplicate tests of all pairs are evaluated at once and the greedy
    pass runs over Python integer bit sets (the loop form is in tests/test_cpu_path.py)."""
    if abc.shape[0] == 0:
        return abc, votes
    order = np.argsort(-votes, kind="stable")
    abc, votes = abc[order], votes[order]
    cx, cy = (shape[1] - 1) / 2.0, (shape[0] - 1) / 2.0
    rc = abc[:, 0] * cx + abc[:, 1] * cy + abc[:, 2]
    cos_tol = math.cos(math.radians(merge_deg))
    n = abc.shape[0]
    a, b = abc[:, 0], abc[:, 1]
    # dup[i, j]: line i duplicates the earlier line j (j < i), as the loop tests it
    dot = np.multiply.outer(a, a)
    dot += np.multiply.outer(b, b)  # a_j a_i + b_j b_i
    sign = np.where(dot < 0, -1.0, 1.0)
    dup = (np.abs(dot) >= cos_tol) & (np.abs(rc[None, :] - sign * rc[:, None]) < merge_px)
    dup &= np.tri(n, n, -1, dtype=bool)
    rows = [int.from_bytes(r.tobytes(), "little") for r in np.packbits(dup, axis=1, bitorder="little")]
    keep: list[int] = []
    kept = 0
    for i in range(n):
        if rows[i] & kept:
            continue
        keep.append(i)
        kept |= 1 << i
        if max_lines is not None and len(keep) >= max_lines:
            break
    kk = np.asarray(keep, dtype=np.int64)
    return abc[kk], votes[kk]


def lines_from_peaks(peaks: Any, geometry: Any, *, scale: Any = 1.0, max_lines: int | None = None,
                     merge_deg: float = 1.0, merge_px: float = 2.0) -> Lines:
    """Image lines ``a x + b y + c = 0`` from Hough peaks, merged over both dual spaces.

    Parameters
    ----------
    peaks : Peaks, or a pair (shallow Peaks, steep Peaks) for a :class:`DualGeometry`
    geometry : DualGeometry or PolarGeometry
    scale : float or (sx, sy)
        Size of the output image over the size of the Hough image: lines found on an image
        resized by ``1 / scale`` are returned in the original's pixels (pixel centres map
        as ``cv2.resize`` maps them, ``X = (x + 0.5) s - 0.5``).
    max_lines : int, optional
        Most lines returned (strongest first).
    merge_deg, merge_px : float
        A line within ``merge_deg`` degrees and ``merge_px`` pixels (distance from the image
        centre) of a stronger one is a duplicate (mainly lines near 45 degrees, seen by both
        dual spaces) and is dropped.

    Returns
    -------
    Lines
        ``lines`` (n, 3) float64 with ``a^2 + b^2 = 1`` and ``(a, b) = (cos t, sin t)``,
        ``t`` in ``[0, pi)``, in output-image pixels; ``votes`` (n,) int64.
    """
    sc = _check_scale(scale)
    md = check_number(merge_deg, "merge_deg", lo=0.0)
    mp = check_number(merge_px, "merge_px", lo=0.0)
    ml = None if max_lines is None else check_int(max_lines, "max_lines", lo=1)
    if isinstance(geometry, DualGeometry):
        if not (isinstance(peaks, (tuple, list)) and len(peaks) == 2 and all(isinstance(p, Peaks) for p in peaks)):
            raise TypeError("`peaks` must be a pair (shallow Peaks, steep Peaks) for a DualGeometry")
        parts = [geometry.lines(s, p.rows, p.cols) for s, p in enumerate(peaks)]
        votes = np.concatenate([p.votes for p in peaks]).astype(np.int64)
        abc = np.concatenate([x.reshape(-1, 3) for x in parts])
    elif isinstance(geometry, PolarGeometry):
        if not isinstance(peaks, Peaks):
            raise TypeError("`peaks` must be Peaks for a PolarGeometry")
        abc = geometry.lines(peaks.rows, peaks.cols).reshape(-1, 3)
        votes = peaks.votes.astype(np.int64)
    else:
        raise TypeError(f"`geometry` must be a DualGeometry or PolarGeometry; got {type(geometry).__name__}")
    abc, votes = _merge_lines(abc, votes, (geometry.height, geometry.width), md, mp, ml)
    return Lines(_scale_lines(abc, sc), votes)


def _fit_moments(mom: np.ndarray, prev: np.ndarray, min_support: int) -> tuple[np.ndarray, np.ndarray]:
    """Weighted total least squares lines from (L, 6) int64 moments; ``prev`` where too few."""
    m = mom.astype(np.float64)
    w = m[:, 0]
    ok = mom[:, 0] >= min_support
    ws = np.where(ok, w, 1.0)
    mx, my = m[:, 1] / ws, m[:, 2] / ws
    sxx = m[:, 3] / ws - mx * mx
    sxy = m[:, 4] / ws - mx * my
    syy = m[:, 5] / ws - my * my
    # normal = eigenvector of the smallest eigenvalue of [[sxx, sxy], [sxy, syy]]
    ang = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # direction of the line
    nx, ny = -np.sin(ang), np.cos(ang)
    same = nx * prev[:, 0] + ny * prev[:, 1]
    nx, ny = np.where(same < 0, -nx, nx), np.where(same < 0, -ny, ny)
    fit = np.stack([nx, ny, -(nx * mx + ny * my)], axis=1)
    out = np.where(ok[:, None], fit, prev)
    return _canonical(out), mom[:, 0].copy()


_WEIGHTS = ("gradient", "unit")


def _check_refine_args(lines, distance, max_angle_deg, iterations, weights, weight_scale, min_support, scale):
    votes = None
    if isinstance(lines, Lines):
        votes = lines.votes
        lines = lines.lines
    arr = np.asarray(lines, dtype=np.float64) if not is_warp_array(lines) else None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 3:
        got = getattr(lines, "shape", type(lines).__name__)
        raise ValueError(f"`lines` must be an (n, 3) array of (a, b, c) or Lines; got {got}")
    if not np.isfinite(arr).all():
        raise ValueError("`lines` must hold finite values")
    d = check_number(distance, "distance", positive=True)
    a = check_number(max_angle_deg, "max_angle_deg", lo=0.0, hi=90.0)
    it = check_int(iterations, "iterations", lo=1, hi=20)
    wmode = check_choice(weights, "weights", _WEIGHTS)
    ws = check_number(weight_scale, "weight_scale", positive=True)
    ms = check_int(min_support, "min_support", lo=1)
    sc = _check_scale(scale)
    if votes is None:
        votes = np.zeros(arr.shape[0], np.int64)
    return _canonical(arr), np.asarray(votes, np.int64), d, a, it, wmode, ws, ms, sc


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
                 weight_scale: float = 1.0, min_support: int = 8, scale: Any = 1.0, device: Any = None) -> Lines:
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
    if on_warp:
        n_launch = _launch_size(pts, cnt)
        wpts, wgrd = pts, grd
    else:
        n_launch = cnt
        wpts = wp.array(pts if cnt else np.zeros((1, 2), np.int32), dtype=wp.vec2i, device=io.device)
        wgrd = None
        if use_grad:
            wgrd = wp.array(grd if cnt else np.zeros((1, 2), np.float32), dtype=wp.vec2f, device=io.device)
    wcnt = _count_array(io, cnt)
    L = abc.shape[0]
    support = np.zeros(L, np.int64)
    if L and n_launch:
        mom = wp.zeros((L, 6), dtype=wp.int64, device=io.device)
        dummy = wp.empty(1, dtype=wp.vec2f, device=io.device)
        for _ in range(it):
            mom.zero_()
            wl = wp.array(abc, dtype=wp.vec3d, device=io.device)
            _launch_line_moments(wpts, wgrd if use_grad else dummy, use_grad, wcnt, wl, d, cos2 if use_grad else 0.0,
                                 wscale, mom, n_launch)
            abc, support = _fit_moments(mom.numpy(), abc, ms)
    return Lines(_scale_lines(abc, sc), votes, support)


# ============================================================================ chain


def hough_lines(points: Any, shape: Any, *, count: Any = None, grads: Any = None,
                slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0, gate_deg: float | None = None,
                threshold: int = 20, radius: int = 2, max_lines: int = 32, refine: bool = True,
                scale: Any = 1.0, device: Any = None) -> Lines:
    """Points to image lines: :func:`hough_dual`, :func:`hough_peaks` on both spaces,
    :func:`lines_from_peaks` and (``refine``) :func:`refine_lines`.

    Parameters are those of the steps; ``max_lines`` bounds the lines returned (4 x that
    many peaks per space are considered). Returns :class:`Lines` in output pixels
    (``scale``); with ``refine`` (the default) lines are refined on the points' pixels
    first and ``support`` is set.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.zeros((60, 80), np.uint8); e[20, :] = 255  # the line y = 20
    >>> lines = hough_lines(compact_edges(e, device="cpu"), e.shape, threshold=40, device="cpu")
    >>> np.round(lines.lines, 6).tolist(), lines.votes.tolist()
    ([[0.0, 1.0, -20.0]], [80])
    """
    shp = _check_shape(shape)
    ml = check_int(max_lines, "max_lines", lo=1)
    dual = hough_dual(points, shp, count=count, grads=grads, slope_steps=slope_steps,
                      intercept_step=intercept_step, gate_deg=gate_deg, device=device)
    pk = tuple(hough_peaks(acc, threshold=threshold, radius=radius, max_peaks=4 * ml, device=device)
               for acc in (dual.shallow, dual.steep))
    lines = lines_from_peaks(pk, dual.geometry, max_lines=ml)
    if refine:
        lines = (refine_lines(lines, points, count=count, grads=grads, device=device) if lines.lines.shape[0]
                 else Lines(lines.lines, lines.votes, np.zeros(0, np.int64)))
    return Lines(_scale_lines(lines.lines, _check_scale(scale)), lines.votes, lines.support)

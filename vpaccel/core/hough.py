"""Hough results, accumulator geometry and the host steps of peaks and lines (no Warp).

Shared by :mod:`vpaccel.hough` (Warp) and :mod:`vpaccel.reference.hough` (numpy); see
:mod:`vpaccel.hough` for the conventions.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._checks import FLOAT32_MAX, INT32_MAX, MAX_POINT_PX, check_choice, check_image, check_int, check_number, real_array
from ..devices import DeviceError, is_warp_array

#: The Hough ops, by name: the same names in vpaccel.hough (Warp) and vpaccel.reference.hough.
OPS = ("compact_edges", "dual_geometry", "polar_geometry", "hough_dual", "hough_polar", "hough_peaks",
       "lines_from_peaks", "refine_lines", "hough_lines")

class PeakOptions(NamedTuple):
    """Defaults of :func:`vpaccel.hough.hough_peaks` that a pipeline does not set per preset."""

    capacity: int = 4096
    refine: str = "parabola"


class PolarOptions(NamedTuple):
    """Defaults of :func:`vpaccel.hough.hough_polar`'s angle range."""

    min_theta: float = 0.0
    max_theta: float = math.pi


class RefineOptions(NamedTuple):
    """Defaults of :func:`vpaccel.hough.refine_lines` (the pipeline's refinement uses them)."""

    distance: float = 2.0
    max_angle_deg: float = 20.0
    iterations: int = 3
    weights: str = "gradient"
    weight_scale: float = 1.0
    min_support: int = 8


#: Pixels per compaction run (``vpaccel.kernels.compact.CHUNK``).
COMPACT_CHUNK = 32


#: Default slope resolution ``K``: slopes ``k / K`` for ``k = -K..K`` in each dual space.
DEFAULT_SLOPE_STEPS = 256

#: Limits of the Hough options that do not depend on the frame (checked by
#: :class:`vpaccel.stages.Preset` when made and by the geometry functions here).
MAX_SLOPE_STEPS = 4096
MAX_INTERCEPT_STEP = 1e6
MIN_RHO = 1e-3
#: Largest polar ``rho`` (pixels; taken as float32, as OpenCV does).
MAX_RHO = 1e6
MIN_THETA = 1e-6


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
        return _canonical(abc, hypot=False)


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


def _canonical(abc: np.ndarray, *, hypot: bool = True) -> np.ndarray:
    """Normalise (..., 3) lines to a^2 + b^2 = 1 with (a, b) = (cos t, sin t), t in [0, pi).

    ``hypot=False`` takes the norm as ``sqrt(a a + b b)`` (``hypot`` only where the squares
    over- or underflow), the operations the device lines of ``kernels/peaklines.py``
    evaluate, so that host and device agree bit for bit."""
    abc = np.asarray(abc, np.float64)
    if hypot:
        norm = np.hypot(abc[..., 0], abc[..., 1])
    else:
        norm = np.sqrt(abc[..., 0] * abc[..., 0] + abc[..., 1] * abc[..., 1])
        odd = ~np.isfinite(norm) | (norm < 1e-150)  # over- or underflow of the squares
        if odd.any():
            norm = np.where(odd, np.hypot(abc[..., 0], abc[..., 1]), norm)
    out = abc / np.where(norm > 0, norm, 1.0)[..., None]
    flip = (out[..., 1] < 0) | ((out[..., 1] == 0) & (out[..., 0] < 0))
    out[flip] *= -1.0
    return out + 0.0  # no negative zeros


def _check_shape(shape: Any, name: str = "shape") -> tuple[int, int]:
    if not isinstance(shape, (tuple, list)) or len(shape) < 2:
        raise TypeError(f"`{name}` must be an image shape (H, W); got {shape!r}")
    return check_int(shape[0], f"{name}[0]", lo=1), check_int(shape[1], f"{name}[1]", lo=1)


#: The most accumulator cells (int32) that one Hough op allocates: 1 GiB.
MAX_ACCUMULATOR_CELLS = 2 ** 28


def check_cells(shapes: tuple, image_shape: tuple) -> None:
    """Refuse accumulators of more than :data:`MAX_ACCUMULATOR_CELLS` cells, naming ``shape``."""
    cells = sum(int(np.prod(s, dtype=np.int64)) for s in shapes)
    if cells > MAX_ACCUMULATOR_CELLS:
        raise ValueError(f"`shape` {tuple(image_shape)} needs {cells} accumulator cells ({cells * 4 / 2**20:.0f} MiB), "
                         f"over the {MAX_ACCUMULATOR_CELLS} that one Hough op allocates "
                         "(vpaccel.core.hough.MAX_ACCUMULATOR_CELLS); vote at a working size")


def _check_scale(scale: Any) -> tuple[float, float]:
    if isinstance(scale, (tuple, list, np.ndarray)):
        vals = list(np.asarray(scale).ravel())
        if len(vals) != 2:
            raise ValueError(f"`scale` must be a number or a pair (sx, sy); got {scale!r}")
    else:
        vals = [scale, scale]
    sx, sy = (check_number(v, "scale", lo=1e-6, hi=1e6) for v in vals)  # (products with pixels stay finite)
    return sx, sy


def check_line_rows(arr: np.ndarray) -> np.ndarray:
    """``lines`` (n, 3) as the public ops take them: finite, (a, b) != (0, 0) and within
    MAX_POINT_PX of the origin (``|c| / max(|a|, |b|)``: a line farther out meets no image
    point, and its normalised ``c`` would overflow)."""
    if not np.isfinite(arr).all():
        raise ValueError("`lines` must hold finite values")
    if arr.shape[0]:
        m = np.abs(arr[:, :2]).max(axis=1)
        if (m == 0).any():
            raise ValueError("`lines` must have (a, b) != (0, 0) in every row")
        far = ~(np.abs(arr[:, 2]) / MAX_POINT_PX <= m)  # (divided: no overflow for any finite row)
        if far.any():
            raise ValueError(f"`lines` must lie within {MAX_POINT_PX:g} px of the origin (|c| / max(|a|, |b|)); "
                             f"row {int(np.argmax(far))} is {arr[int(np.argmax(far))].tolist()}")
    return arr


def _scale_lines(abc: np.ndarray, scale: tuple[float, float]) -> np.ndarray:
    """Lines in an image resized by ``scale`` (original / resized) back to the original.

    Pixel centres map as ``cv2.resize`` maps them: ``X = (x + 0.5) * s - 0.5``.
    """
    sx, sy = scale
    if sx == 1.0 and sy == 1.0:
        return abc
    a, b, c = abc[..., 0], abc[..., 1], abc[..., 2]
    out = np.stack([a / sx, b / sy, c + a * (0.5 / sx - 0.5) + b * (0.5 / sy - 0.5)], axis=-1)
    return _canonical(out, hypot=False)


def _check_points(points: Any, count: Any, grads: Any, shape: tuple[int, int] | None):
    """Normalise (points, count, grads) to numpy or Warp; returns (pts, cnt, grd, warp?)."""
    if isinstance(points, EdgePoints):
        if count is None:
            count = points.count
        if grads is None:
            grads = points.grads
        points = points.points
    if is_warp_array(points):
        wp = sys.modules["warp"]  # a Warp array exists, so Warp is imported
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
        grads = real_array(grads, "grads", finite=False, what="an (N, 2) float array of (gx, gy)") \
            if not isinstance(grads, np.ndarray) else grads
        if grads.ndim != 2 or grads.shape[1] != 2 or grads.shape[0] < count or grads.dtype.kind != "f":
            raise ValueError("`grads` must be an (N, 2) float array of (gx, gy) matching `points`; "
                             f"got shape {grads.shape} and dtype {grads.dtype}")
        grads = np.ascontiguousarray(grads[:count], dtype=np.float32)
        if not np.isfinite(grads).all():
            raise ValueError("`grads` must hold finite values")
    return pts, count, grads, False


def _n_chunks(width: int) -> int:
    return (width + COMPACT_CHUNK - 1) // COMPACT_CHUNK


def _as_edges(edges: Any):
    if isinstance(edges, np.ndarray) and edges.dtype == np.bool_:
        edges = edges.view(np.uint8)
    info = check_image(edges, "edges", dtypes=(np.uint8,))
    return edges, info


def dual_geometry(shape: Any, *, slope_steps: int = DEFAULT_SLOPE_STEPS, intercept_step: float = 1.0) -> DualGeometry:
    """The :class:`DualGeometry` for an image ``shape`` (H, W) and the resolutions.

    ``intercept_step`` (pixels) is rounded to a multiple of ``1 / slope_steps`` (at least
    one such unit), so that every bin is an exact integer computation.
    """
    h, w = _check_shape(shape)
    k = check_int(slope_steps, "slope_steps", lo=1, hi=MAX_SLOPE_STEPS)
    dc = check_number(intercept_step, "intercept_step", positive=True, hi=MAX_INTERCEPT_STEP)
    step = max(1, int(round(dc * k)))
    if (h + 2 * w) * k >= 2**31 - 1 or (w + 2 * h) * k >= 2**31 - 1:
        raise ValueError(f"`slope_steps`={k} is too large for an image of shape {(h, w)} (int32 bins)")
    return DualGeometry(h, w, k, step)


def _gate_sin2(gate_deg: Any) -> float | None:
    if gate_deg is None:
        return None
    g = check_number(gate_deg, "gate_deg")
    if not 0 < g <= 90:
        raise ValueError(f"`gate_deg` must be in (0, 90]; got {g}")
    return float(np.float32(math.sin(math.radians(g)) ** 2))


def gate_margin(slopes: int, sin2: float) -> int | None:
    """Slopes tested on either side of each analytic end of a point's gate interval.

    A slope ``m + 1`` or more steps (``>= (m + 1) / (2 K)`` rad of direction) from an end
    has ``|sin^2(delta) - cos^2(theta)| >= sin(delta) sin((m + 1) / (2 K)) >= 1e-4`` (theta:
    the angle between the gradient and the slope's direction), some 100 times the float32
    rounding of the gate (< 2e-6 of ``|g|^2 |(K, k)|^2``): the kernel's test cannot flip
    there, so such slopes pass inside the interval and fail outside it without a test.
    None when no margin gives that (a gate under about 0.006 degrees).
    """
    s = math.sqrt(sin2)
    if not 0.0 < s < 1.0 or 1e-4 / s >= 1.0:
        return None
    return max(2, math.ceil(2.0 * slopes * math.asin(1e-4 / s)) - 1)


#: Gates wider than this (radians) may pass two intervals of slopes: every slope is tested.
MAX_BANDED_GATE = math.radians(40.0) + 1e-6


def gate_band(slopes: int, sin2: float) -> tuple[int, float, float]:
    """The gated vote's interval rule for the kernel: ``(m, delta, far)``, the margin of
    :func:`gate_margin`, the gate's half-angle (radians, from the float32 ``sin2``) and the
    direction beyond which no slope of a space (+-45 degrees) can pass; ``m = -1``: test
    every slope (a gate under ~0.006 or over 40 degrees)."""
    m = gate_margin(slopes, sin2)
    d = math.asin(math.sqrt(sin2))
    if m is None or d > MAX_BANDED_GATE:
        return -1, 0.0, 0.0
    return m, d, math.pi / 4 + (m + 1) / (2.0 * slopes)


def polar_geometry(shape: Any, *, rho: float = 1.0, theta: float = np.pi / 180, min_theta: float = 0.0,
                   max_theta: float = np.pi) -> PolarGeometry:
    """OpenCV's polar accumulator size for an image ``shape``: ``numangle`` x ``numrho``.

    ``numangle = floor((max_theta - min_theta) / theta) + 1``, less one when the last angle
    would repeat the first modulo pi; ``numrho = cvRound((2 (W + H) + 1) / rho)``.
    ``rho`` and ``theta`` are used as float32, as OpenCV does.
    """
    h, w = _check_shape(shape)
    r = check_number(rho, "rho", hi=MAX_RHO)
    t = check_number(theta, "theta", hi=FLOAT32_MAX)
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
    if r32 < MIN_RHO or t32 < MIN_THETA or (hi - lo) / t32 > 2**28 or (2 * (w + h) + 1) / r32 > 2**28:
        raise ValueError(f"`rho`={r} / `theta`={t} give an accumulator too large to hold; use rho >= 1e-3 px and "
                         "theta >= 1e-6 rad")
    numangle = math.floor((hi - lo) / t32) + 1
    if numangle > 1 and abs(math.pi - (numangle - 1) * t32) < t32 / 2:
        numangle -= 1
    numrho = int(np.rint(np.float32(2 * (w + h) + 1) / np.float32(r32)))
    if numrho < 1:  # (an empty accumulator: no line could be found)
        raise ValueError(f"`rho`={r} is larger than the range of distances of an image of shape {(h, w)}: "
                         f"use rho <= {2 * (w + h) + 1} px (1 px is usual)")
    if numangle * numrho > 2**28:
        raise ValueError(f"`rho`/`theta` give an accumulator of {numangle} x {numrho} cells; too large")
    return PolarGeometry(h, w, r32, t32, float(lo), int(numangle), int(numrho))


_PEAK_REFINE = ("centroid", "parabola", "none")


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
    t = check_int(threshold, "threshold", lo=1, hi=INT32_MAX)
    r = check_int(radius, "radius", lo=0, hi=32)
    k = check_int(max_peaks, "max_peaks", lo=1, hi=INT32_MAX)
    cap = check_int(capacity, "capacity", lo=1, hi=2**31 - 1)
    how = check_choice(refine, "refine", _PEAK_REFINE)
    return t, r, k, cap, how


def _merge_lines(abc: np.ndarray, votes: np.ndarray, shape: tuple[int, int], merge_deg: float,
                 merge_px: float, max_lines: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Greedy duplicate removal, strongest first: drop a line whose angle is within
    ``merge_deg`` of a kept one and whose distance from the image centre differs by less
    than ``merge_px``; at most ``max_lines`` kept.

    A compiled loop over the kept lines (:func:`._merge_loops.merge_keep`; a cluttered photo
    has ~600-1000 candidates, of which the first ~150 decide the 128 kept). The device
    decides the same pass in rounds over the close pairs (``kernels/peaklines.py``); both
    give the plain loop's answer (tests/test_cpu_path.py)."""
    n = abc.shape[0]
    if n == 0:
        return abc, votes
    from . import _merge_loops

    order = np.argsort(-votes, kind="stable")
    abc, votes = abc[order], votes[order]
    cx, cy = (shape[1] - 1) / 2.0, (shape[0] - 1) / 2.0
    rc = abc[:, 0] * cx + abc[:, 1] * cy + abc[:, 2]
    kk = _merge_loops.merge_keep(np.ascontiguousarray(abc, np.float64), rc, math.cos(math.radians(merge_deg)),
                                 float(merge_px), n if max_lines is None else int(max_lines))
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
    arr = real_array(lines, "lines", finite=False, what="an (n, 3) array of (a, b, c) or Lines") \
        if not is_warp_array(lines) else None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 3:
        got = getattr(lines, "shape", type(lines).__name__)
        raise ValueError(f"`lines` must be an (n, 3) array of (a, b, c) or Lines; got {got}")
    check_line_rows(arr)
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

"""Vanishing-point tracking: the EKF of the thesis's chapter 4 and a proper default filter.

:class:`VPTracker` keeps the VP ``x = (vx, vy)`` (pixels) of a corridor from frame to frame
with Seo's nonlinear angle observation model: each kept line, with a point ``p`` on it,
measures an angle, and the filter predicts that angle as the direction from ``p`` to the
VP, ``h(x) = atan2(vy - py, vx - px)``, with the Jacobian
``H = [-(vy - py) / d^2, (vx - px) / d^2]``, ``d = |x - p|``.

Two modes:

``mode="thesis"``
    The thesis's ``EKF`` function (Appendix B) exactly: no process noise; per kept line the
    measured angle is the direction from the line's point to the frame's median-intersection
    VP ``m``; ``R = 0.01``, or ``((w / 3 * pi) mod (pi - 0.01))^2 + 0.01`` when
    ``w = |mx - vx| > 3``; the first five accepted updates of a frame need ``|y| < 1`` rad,
    later ones ``|y| < 0.2``; a rejected line resets ``P`` to ``1250 I``; a frame with no
    intersections keeps the state. Sequential scalar updates, ``P = (I - K H) P``.
``mode="default"``
    A filter that can be trusted: a random-walk motion model whose process noise is a
    density (px^2 per second, times the frame interval, so a frame-rate change does not
    retune it), optionally the IMU's yaw rate as a control input; the measured angle is the
    line's own direction, and the innovation is wrapped to ``(-pi/2, pi/2]`` (a line has no
    orientation); per-line noise from the segment length and distance; Mahalanobis gating
    of each line against the prior; the kept lines applied jointly (one scalar measurement
    per line, the same as sequential updates at one linearisation point), Huber-weighted,
    then reweighted once with Tukey's biweight on the residuals the update leaves
    (relinearised at the iterate, an iterated EKF step, when the update moved the VP by
    more than a pixel); the Joseph-form covariance update; no covariance reset on a bad
    line; predict-only frames when there are no lines; a covariance ceiling so that a long
    outage cannot make it unbounded; a robust (consensus) re-initialisation while the VP is
    unknown or lost; the normalised innovation squared of every kept line exposed as
    :attr:`nis`.

Coordinates: pixels, origin top-left, x right, y down, pixel centres at integers.

References
----------
Thesis, chapter 4 and Appendix B (``EKF``); K. Seo et al., vanishing point tracking with an
angle observation model (cited by the thesis as [27]); the API follows filterpy's
``ExtendedKalmanFilter`` (``predict``, ``update``, ``x_prior``, ``x_post``).

Examples
--------
>>> import numpy as np
>>> pts = np.array([[0.0, 0.0], [639.0, 0.0], [0.0, 359.0], [639.0, 359.0], [100.0, 359.0]])
>>> vp = np.array([400.0, 150.0])
>>> segs = np.hstack([pts, pts + 0.5 * (vp - pts)])         # segments pointing at the VP
>>> trk = VPTracker((360, 640))
>>> for _ in range(5):
...     u = trk.step(segs)
>>> [round(v, 3) for v in trk.vp]
[400.0, 150.0]
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import check_choice, check_int, check_number, check_sigma, describe, real_array

__all__ = ["VPTracker", "TrackUpdate", "TRACKER_MODES", "COORD_LIMIT", "RATE_LIMIT", "wrap_half_pi"]

TRACKER_MODES = ("default", "thesis")

#: Measured coordinates (segment end points, points on lines, a detection's VP) must lie
#: within +-this many pixels, and the state is held there: ten times the distance beyond
#: which :mod:`vpaccel.vp` reports a VP at infinity, and far below where squares overflow.
COORD_LIMIT = 1e8
#: The largest body rate (rad/s) :meth:`VPTracker.predict` takes, about 160 turns a second.
RATE_LIMIT = 1e3

_HALF_PI = 0.5 * math.pi
_SWAP = np.array([[-1.0], [1.0]])  # (dy, dx) -> (-dy, dx)


@dataclass(frozen=True)
class TrackUpdate:
    """The outcome of one :meth:`VPTracker.update`.

    Attributes
    ----------
    vp : (float, float)
        The posterior VP, pixels.
    vp_cov : (2, 2) ndarray
        Its covariance, px^2.
    used, rejected : int
        Lines applied and lines gated out.
    nis : tuple of float
        Normalised innovation squared ``y^2 / S`` of each applied line (against the prior);
        about chi-square with one degree of freedom when the filter is consistent. With
        ``measurement="vp"``, the one NIS of the point (two degrees of freedom), and
        ``used`` counts the detection's lines.
    measured : (float, float) or None
        The frame's own VP measurement when one was formed (the detection's VP, the
        thesis's median intersection, or the consensus initialisation), else None.
    """

    vp: tuple
    vp_cov: np.ndarray
    used: int
    rejected: int
    nis: tuple
    measured: tuple | None = None


def wrap_half_pi(angle):
    """Angles wrapped to ``(-pi/2, pi/2]`` (a line's direction is defined modulo pi); NaN
    for NaN and infinite angles."""
    a = real_array(angle, "angle", finite=False)
    with np.errstate(invalid="ignore"):
        w = _HALF_PI - np.mod(_HALF_PI - a, math.pi)
    return float(w) if w.ndim == 0 else w


# ----------------------------------------------------------------------------- measurements


class _Lines:
    """Lines of one frame as parallel arrays: unit lines, a point on each, its angle, length."""

    __slots__ = ("lines", "points", "angle", "length", "vp", "start", "segments", "sigma")

    def __init__(self, lines, points, length, vp=None, start=None, segments=False):
        self.lines = lines
        self.points = points
        self.angle = np.arctan2(-lines[:, 0], lines[:, 1])  # of the direction (b, -a)
        self.length = length
        self.vp = vp
        self.start = start  # thesis mode: the (x1, y1) of each line
        self.segments = segments  # length is a segment's length (else votes or unknown)
        self.sigma = None  # the detection's VP uncertainty, px


def _unit_rows(lines: np.ndarray, name: str) -> np.ndarray:
    n = np.hypot(lines[:, 0], lines[:, 1])
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        unit = lines / n[:, None]
    if not (np.all(n > 0) and np.isfinite(unit).all()):  # ((1e-310, 0, 1) lies beyond every float)
        raise ValueError(f"`{name}` lines must have (a, b) != (0, 0) and a finite distance from the origin")
    return unit


def _chords(lines: np.ndarray, shape: tuple) -> tuple:
    """Where each line crosses the image rectangle: both ends (N, 2) each, NaN if it misses."""
    h, w = shape
    a, b, c = lines[:, 0], lines[:, 1], lines[:, 2]
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    s = a * cx + b * cy + c
    foot = np.stack([cx - a * s, cy - b * s], axis=1)
    d = np.stack([b, -a], axis=1)
    lo = np.full(len(lines), -np.inf)
    hi = np.full(len(lines), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (low, high) in enumerate(((-0.5, w - 0.5), (-0.5, h - 0.5))):
            dk, fk = d[:, k], foot[:, k]
            t1, t2 = (low - fk) / dk, (high - fk) / dk
            par = dk == 0
            inside = (fk >= low) & (fk <= high)
            t1 = np.where(par, -np.inf, t1)
            t2 = np.where(par, np.inf, t2)
            # (a parallel line outside the band misses: min/max of (inf, -inf) would not say so)
            lo = np.where(par & ~inside, np.inf, np.maximum(lo, np.minimum(t1, t2)))
            hi = np.minimum(hi, np.maximum(t1, t2))
    miss = ~(hi > lo)
    lo, hi = np.where(miss, 0.0, lo), np.where(miss, 0.0, hi)  # (then NaN below, without inf * 0)
    p1 = foot + lo[:, None] * d
    p2 = foot + hi[:, None] * d
    p1[miss] = np.nan
    p2[miss] = np.nan
    return p1, p2


def _check_coords(values: np.ndarray, what: str) -> None:
    """Refuse coordinates beyond :data:`COORD_LIMIT` (their squares and cross products would
    overflow, and the state with them), and NaN."""
    if values.size and not float(np.abs(values).max()) <= COORD_LIMIT:
        raise ValueError(f"`measurement` {what} must lie within +-{COORD_LIMIT:g} px; got "
                         f"{float(np.abs(values).max()):g}")


def _from_array(arr: np.ndarray, shape: tuple, points: Any = None) -> _Lines:
    if arr.ndim != 2 or arr.shape[1] not in (3, 4) or not np.isfinite(arr).all():
        raise ValueError(f"`measurement` must be (N, 3) lines or (N, 4) segments of finite values; "
                         f"got shape {arr.shape}")
    if arr.shape[1] == 4:
        _check_coords(arr, "segment end points")
        p1, p2 = arr[:, :2], arr[:, 2:]
        length = np.hypot(*(p2 - p1).T)
        if not np.all(length > 0):
            raise ValueError("`measurement` segments must have two distinct end points")
        lines = _unit_rows(np.cross(np.c_[p1, np.ones(len(arr))], np.c_[p2, np.ones(len(arr))]), "measurement")
        return _Lines(lines, 0.5 * (p1 + p2), length, start=p1, segments=True)
    lines = _unit_rows(arr, "measurement")
    _check_coords(lines[:, 2], "lines' distances from the origin (c of unit (a, b, c))")
    if points is not None:
        pts = real_array(points, "measurement", finite=False)
        if pts.shape != (len(arr), 2) or not np.isfinite(pts).all():
            raise ValueError(f"`measurement` points must be finite (N, 2) = ({len(arr)}, 2); got {pts.shape}")
        _check_coords(pts, "points")
        return _Lines(lines, pts, np.full(len(arr), np.nan), start=pts)
    p1, p2 = _chords(lines, shape)
    ok = np.isfinite(p1[:, 0])
    lines, p1, p2 = lines[ok], p1[ok], p2[ok]
    # the thesis's (x1, y1) stands in as the left end of the line's chord (draw.line_endpoints' order)
    left = np.where((p1[:, 0] <= p2[:, 0])[:, None], p1, p2)
    return _Lines(lines, 0.5 * (p1 + p2), np.full(len(lines), np.nan), start=left)


def as_lines(measurement: Any, shape: tuple) -> _Lines | None:
    """Normalise a Detection, (N, 3) lines, (N, 4) segments or (lines, points) to ``_Lines``."""
    if measurement is None:
        return None
    if hasattr(measurement, "lines") and hasattr(measurement, "vp"):
        vp, seg = _detection_parts(measurement)
        if seg is not None and len(seg[0]):
            lines, ends, lengths = seg
            out = _Lines(lines, 0.5 * (ends[:, :2] + ends[:, 2:]), lengths, start=ends[:, :2], segments=True)
        else:
            ln = real_array(measurement.lines, "measurement", finite=False,
                            what="a Detection whose `lines` are (N, 3)")
            if ln.size and (ln.ndim != 2 or ln.shape[1] != 3):
                raise ValueError(f"`measurement` Detection's `lines` must be (N, 3); got shape {ln.shape}")
            ln = ln.reshape(-1, 3)
            out = _from_array(ln, shape) if len(ln) else _Lines(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0),
                                                               start=np.zeros((0, 2)))
            votes = np.asarray(getattr(measurement, "votes", []), np.float64)
            if len(votes) == len(ln) and len(ln) == len(out.lines):
                out.length = votes  # Hough votes of a full line: about its edge pixels
        out.vp = vp
        out.sigma = check_sigma(getattr(measurement, "sigma_px", None), "measurement` Detection's `sigma_px")
        return out
    if isinstance(measurement, tuple) and len(measurement) == 2:
        return _from_array(real_array(measurement[0], "measurement", finite=False), shape, points=measurement[1])
    arr = real_array(measurement, "measurement", finite=False, what="a Detection, (N, 3) lines or (N, 4) segments")
    if arr.size == 0:
        return _Lines(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0), start=np.zeros((0, 2)))
    return _from_array(arr, shape)


def _detection_parts(det: Any) -> tuple:
    """A Detection's VP (None or a finite point within :data:`COORD_LIMIT`) and its segments
    as (lines (N, 3), end points (N, 4), lengths (N,)) or None, checked: a hand-built or
    edited Detection must not steer the filter with a NaN VP or fail deep inside it."""
    vp = det.vp
    if vp is not None:
        try:
            vx, vy = (float(v) for v in vp)
        except (TypeError, ValueError, OverflowError):
            vx = vy = math.nan
        if not (abs(vx) <= COORD_LIMIT and abs(vy) <= COORD_LIMIT):  # (NaN fails too)
            if math.isfinite(vx) and math.isfinite(vy):
                _check_coords(np.array([vx, vy]), "VP")
            raise ValueError(f"`measurement` Detection's `vp` must be None or a finite (x, y); got {describe(vp)}")
        vp = (vx, vy)
    seg = getattr(det, "segments", None)
    if seg is None:
        return vp, None
    if not all(hasattr(seg, k) for k in ("lines", "endpoints", "lengths")):
        raise TypeError(f"`measurement` Detection's `segments` must be None or a vpaccel Segments (lines, "
                        f"endpoints, lengths); got {describe(seg)}")
    parts = (seg.lines, seg.endpoints, seg.lengths)
    if not all(isinstance(a, np.ndarray) and a.dtype == np.float64 for a in parts):  # (the detector's are)
        parts = tuple(real_array(a, "measurement", what=f"a Detection whose segments' `{k}` are an array")
                      for a, k in zip(parts, ("lines", "endpoints", "lengths")))
    lines, ends, lengths = parts
    n = len(lines) if lines.ndim else -1
    if lines.shape != (n, 3) or ends.shape != (n, 4) or lengths.shape != (n,):
        raise ValueError(f"`measurement` Detection's segments must have lines (N, 3), endpoints (N, 4) and "
                         f"lengths (N,); got shapes {lines.shape}, {ends.shape} and {lengths.shape}")
    if n and not (np.isfinite(lines).all() and np.isfinite(lengths).all()):
        raise ValueError("`measurement` Detection's segments must hold finite values; got NaN or infinite values")
    _check_coords(ends, "segment end points")
    return vp, parts


# ----------------------------------------------------------------------------- the tracker


def _image_shape(image_shape: Any) -> tuple:
    try:
        shp = tuple(image_shape)
    except TypeError:
        raise TypeError(f"`image_shape` must be (H, W); got {type(image_shape).__name__} {image_shape!r}") from None
    if len(shp) not in (2, 3) or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v > 0
                                         for v in shp[:2]):
        raise ValueError(f"`image_shape` must be (H, W) positive integers; got {image_shape!r}")
    return int(shp[0]), int(shp[1])


_DEFAULT_TUNING = {
    # process noise density, (fraction of the image width)^2 per second: the VP of a
    # hovering drone wanders by a few pixels a frame, a turn is followed through the yaw rate
    "q": 0.01 ** 2,
    # initial variance and covariance ceiling, (fraction of the width)^2
    "p0": 0.5 ** 2,
    # re-initialise from a consensus while the VP's standard deviation exceeds this fraction
    "reinit": 0.1,
    # angle noise: a floor for model error (rad) and the end-point noise of a segment (px):
    # a segment of length L measures its angle to 2 sigma_px^2 / L^2 (measured on renders
    # at 0.2 Mpx: about 0.15 px, so 0.25 leaves room for real sensors)
    "sigma_angle": 0.002,
    "sigma_px": 0.25,
    # a floor on a line's position error at the VP, px (sigma_perp / distance joins the angle noise)
    "sigma_perp": 1.0,
    # Mahalanobis gate on one line's NIS (chi-square, 1 dof: 9 is 3 sigma), and the Huber
    # threshold (in standard deviations) beyond which a gated line's weight falls off
    "gate": 9.0,
    "huber": 2.0,
    # Tukey's biweight (in standard deviations) on the residuals the first pass leaves:
    # measured on the rendered sweep at 0.2 Mpx, 0.56 -> 0.39 px RMS against Huber alone
    "tukey": 3.0,
    # lines whose point lies closer than this to the VP (px, and than 3 standard deviations
    # of the VP) carry no usable angle: the linearisation fails there
    "min_distance": 8.0,
    # an innovation beyond this (rad) is another direction's line whatever its NIS
    "max_innovation": 0.25,
    # frames in a row whose lines mostly disagree with the state before a re-initialisation
    "lost_after": 3,
    # passes per frame: the first gates and Huber-weighs, the later ones reweigh with Tukey
    # (and relinearise when the VP moved by more than a pixel); 1: Tukey on the prior alone
    "iterations": 2,
}

_THESIS_TUNING = {"p0": 1000.0, "reset": 1250.0, "r": 0.01, "gates": (1.0, 0.2), "first": 5,
                  "min_angle": 0.2, "max_angle": 1.3, "min_length": 20.0}


#: The range of each tuning value (the same for both modes where a key is in both): wide
#: enough for any corridor, narrow enough that squares and quotients stay finite; the
#: integer ones and the positive ones are named apart (``tukey`` 0 is off).
_TUNING_RANGE = {"p0": (1e-12, 1e12), "reset": (0.0, 1e12), "r": (1e-12, 1e6), "q": (0.0, 1e6), "reinit": (0.0, 1e3),
                 "sigma_angle": (0.0, 10.0), "sigma_px": (0.0, 1e6), "sigma_perp": (0.0, 1e6), "gate": (0.0, 1e6),
                 "huber": (1e-6, 1e6), "tukey": (0.0, 1e6), "min_distance": (0.0, 1e6), "max_innovation": (0.0, 10.0),
                 "min_angle": (0.0, 10.0), "max_angle": (0.0, 10.0), "min_length": (0.0, 1e6)}
_TUNING_INTEGERS = {"lost_after": (0, 10**6), "iterations": (1, 100), "first": (0, 10**6)}


def _check_tuning(key: str, value: Any) -> Any:
    """A tuning value checked, naming its key: within :data:`_TUNING_RANGE` (``tukey``: 0 or
    at least 1e-6), an integer where it counts (:data:`_TUNING_INTEGERS`), ``gates`` two
    NIS gates >= 0."""
    if key == "gates":
        g = real_array(value, "gates", shape=((2,),), what="two NIS gates (first frames, later)")
        if not ((g >= 0) & (g <= 1e6)).all():
            raise ValueError(f"`gates` must be two values in [0, 1e6]; got {g.tolist()}")
        return tuple(float(x) for x in g)
    if key in _TUNING_INTEGERS:
        lo, hi = _TUNING_INTEGERS[key]
        if isinstance(value, float) and value.is_integer() and abs(value) <= 2**53:  # (3.0 as 3)
            value = int(value)
        return check_int(value, key, lo=lo, hi=hi)
    lo, hi = _TUNING_RANGE[key]
    v = check_number(value, key, lo=lo if key != "tukey" else 0.0, hi=hi)
    if key == "tukey" and 0.0 < v < 1e-6:
        raise ValueError(f"`tukey` must be 0 (off) or in [1e-06, {hi:g}]; got {v}")
    return v


class VPTracker:
    """EKF of a corridor's vanishing point (see the module notes for the two modes).

    Parameters
    ----------
    image_shape : (H, W)
        Shape of the frames in the detection's pixels.
    mode : {"default", "thesis"}
    camera : vpaccel.Camera or (3, 3) K, optional
        Needed only for ``yaw_rate`` and ``pitch_rate`` (the intrinsics turn a body rate
        into a VP speed).
    dt : float
        Default frame interval, seconds.
    x0 : (2,) optional
        Initial VP; default the image centre ``((W - 1) / 2, (H - 1) / 2)``.
    measurement : {"lines", "vp"}
        Default mode: ``"lines"``, Seo's model, one angle measurement per line; ``"vp"``,
        the detection's own VP as one point measurement (covariance ``sigma_px^2 I``,
        chi-square gate at 2 dof), falling back to the lines when a frame has no VP or
        comes as bare lines. The detector's robust estimator weighs lines better than one
        angle model can, so at resolutions where it is precise ``"vp"`` tracks better
        (``bench/eval_sweep.py``).
    **tuning
        Default mode: ``q`` (process noise density, (fraction of the width)^2 per second),
        ``p0`` (initial variance and ceiling, (fraction of the width)^2), ``reinit``,
        ``sigma_angle`` (rad), ``sigma_px``, ``sigma_perp`` (px), ``gate`` (NIS), ``huber``,
        ``tukey`` (0: off), ``min_distance`` (px), ``max_innovation`` (rad), ``lost_after``
        (frames), ``iterations``. Thesis mode: ``p0`` (px^2, 1000), ``reset`` (1250), ``r`` (0.01),
        ``gates`` ((1.0, 0.2)), ``first`` (5), ``min_angle``, ``max_angle``, ``min_length``.

    Attributes
    ----------
    x : (2,) ndarray
        The state, the VP in pixels.
    P : (2, 2) ndarray
    x_prior, P_prior : after the last :meth:`predict`
    x_post, P_post : after the last :meth:`update`
    nis : list of float
        The normalised innovations squared of the last update's applied lines.
    """

    def __init__(self, image_shape, *, mode: str = "default", camera: Any = None, dt: float = 1 / 30,
                 x0: Any = None, measurement: str = "lines", **tuning):
        self.shape = _image_shape(image_shape)
        self.mode = check_choice(mode, "mode", TRACKER_MODES)
        self.measurement = check_choice(measurement, "measurement", ("lines", "vp"))
        self.dt = check_number(dt, "dt", positive=True)
        K = None if camera is None else _k_matrix(camera)
        self.fx = None if K is None else float(K[0, 0])
        self.fy = None if K is None else float(K[1, 1])
        self.cx = None if K is None else float(K[0, 2])
        self.cy = None if K is None else float(K[1, 2])
        base = dict(_THESIS_TUNING if self.mode == "thesis" else _DEFAULT_TUNING)
        for k, v in tuning.items():
            if k not in base:
                raise TypeError(f"unknown tuning option `{k}` for mode {self.mode!r}; valid: {', '.join(sorted(base))}")
            base[k] = _check_tuning(k, v)
        if self.mode == "default" and max(base["sigma_angle"], base["sigma_px"], base["sigma_perp"]) < 1e-9:
            raise ValueError("one of `sigma_angle`, `sigma_px`, `sigma_perp` must be >= 1e-9 (the lines' noise); "
                             f"got {base['sigma_angle']}, {base['sigma_px']}, {base['sigma_perp']}")
        self.tuning = base
        h, w = self.shape
        if x0 is None:
            x = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        else:
            x = real_array(x0, "x0", shape=((2,),), what="a finite (vx, vy)")
            if not float(np.max(np.abs(x))) <= COORD_LIMIT:
                raise ValueError(f"`x0` must lie within +-{COORD_LIMIT:g} px; got {tuple(x.tolist())}")
        if self.mode == "thesis":
            p0 = base["p0"]
        else:
            p0 = (base["p0"] * w) ** 2
        self._p0 = p0
        self.x = x.copy()
        self.P = np.eye(2) * p0
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self.nis: list[float] = []
        self.frames = 0
        self._misses = 0

    # ------------------------------------------------------------------ properties
    @property
    def vp(self) -> tuple:
        """The current VP estimate ``(vx, vy)``, pixels."""
        return float(self.x[0]), float(self.x[1])

    @property
    def vp_cov(self) -> np.ndarray:
        """The current VP covariance (2, 2), px^2."""
        return self.P.copy()

    @property
    def initialized(self) -> bool:
        """False while the VP is unknown (default mode re-initialises from a consensus)."""
        if self.mode == "thesis":
            return True
        lim = (self.tuning["reinit"] * self.shape[1]) ** 2
        return max(self.P[0, 0], self.P[1, 1]) <= lim

    # ------------------------------------------------------------------ predict
    def predict(self, dt: float | None = None, yaw_rate: float | None = None, *,
                pitch_rate: float | None = None) -> None:
        """Propagate the state by one frame.

        Parameters
        ----------
        dt : float, optional
            Seconds since the last frame (default the constructor's ``dt``).
        yaw_rate : float, optional
            The body's yaw rate, rad/s, positive turning left (``vpaccel.Pose``'s yaw): the
            VP moves right by ``fx (1 + u^2) yaw_rate dt``, ``u = (vx - cx) / fx``. Needs
            ``camera``. Ignored in thesis mode (the thesis has no control input).
        pitch_rate : float, optional
            The body's pitch rate, rad/s, positive nose down: the VP moves up by
            ``fy (1 + v^2) pitch_rate dt``, ``v = (vy - cy) / fy`` (small roll assumed).

        Raises
        ------
        ValueError
            A rate outside +-:data:`RATE_LIMIT` rad/s. (The VP is held within
            +-:data:`COORD_LIMIT` px, so the state stays finite over any run of rates.)
        """
        dt = self.dt if dt is None else check_number(dt, "dt", positive=True)
        rates = {name: None if rate is None else check_number(rate, name, lo=-RATE_LIMIT, hi=RATE_LIMIT)
                 for name, rate in (("yaw_rate", yaw_rate), ("pitch_rate", pitch_rate))}  # (checked in both modes)
        if self.mode == "default":
            for name, r in rates.items():
                if r is None:
                    continue
                if self.fx is None:
                    raise ValueError(f"`{name}` needs the tracker's `camera` (its focal length)")
                vx, vy = self.x.tolist()  # (Python floats overflow to inf quietly; _held holds it)
                if name == "yaw_rate":
                    u = (vx - self.cx) / self.fx
                    self.x = self._held(np.array([vx + self.fx * (1.0 + u * u) * r * dt, vy]))
                else:
                    v = (vy - self.cy) / self.fy
                    self.x = self._held(np.array([vx, vy - self.fy * (1.0 + v * v) * r * dt]))
            q = self.tuning["q"] * self.shape[1] ** 2 * dt
            P = self.P.copy()
            P[0, 0] += q
            P[1, 1] += q
            self.P = P
            if P[0, 0] > self._p0 or P[1, 1] > self._p0:
                self._ceiling()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def _held(self, x: np.ndarray) -> np.ndarray:
        """``x`` held within +-:data:`COORD_LIMIT` (a VP that far is as good as at infinity; an
        overflowing prediction stays where it was): the state stays finite whatever the rates."""
        if -COORD_LIMIT <= x[0] <= COORD_LIMIT and -COORD_LIMIT <= x[1] <= COORD_LIMIT:
            return x  # (the usual case, in a fraction of the clip's time)
        x = np.where(np.isnan(x), self.x, x)
        return np.clip(x, -COORD_LIMIT, COORD_LIMIT)

    def _ceiling(self) -> None:
        """Cap the variances at the initial one (a VP is never less known than 'somewhere')."""
        m = max(self.P[0, 0], self.P[1, 1])
        if not math.isfinite(m):  # (a huge `q` times `dt`)
            self.P = np.eye(2) * self._p0
        elif m > self._p0:
            self.P = self.P * (self._p0 / m)

    # ------------------------------------------------------------------ update
    def update(self, measurement: Any = None) -> TrackUpdate:
        """Correct the state with one frame's lines.

        Parameters
        ----------
        measurement : Detection, (N, 3) lines, (N, 4) segments, (lines, points) or None
            ``None`` or no lines: nothing to correct (the prediction stands). Segment end
            points, points and a Detection's VP must be finite and within
            +-:data:`COORD_LIMIT` px (else ``ValueError``); a Detection's ``segments`` must
            be None or a :class:`vpaccel.core.segments.Segments` (else ``TypeError``).

        Returns
        -------
        TrackUpdate
        """
        m = as_lines(measurement, self.shape)
        self.frames += 1
        if self.mode == "thesis":
            used, rej, nis, meas = self._update_thesis(m)
        else:
            used, rej, nis, meas = self._update_default(m)
        self.nis = list(nis)
        self.x = self._held(self.x)
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        return TrackUpdate(self.vp, self.P.copy(), used, rej, tuple(nis), meas)

    def step(self, measurement: Any = None, *, dt: float | None = None, yaw_rate: float | None = None,
             pitch_rate: float | None = None) -> TrackUpdate:
        """:meth:`predict` then :meth:`update`."""
        self.predict(dt, yaw_rate, pitch_rate=pitch_rate)
        return self.update(measurement)

    # ------------------------------------------------------------------ thesis
    def _thesis_kept(self, m: _Lines) -> np.ndarray:
        """The thesis's line filter: ``0.2 < |theta| < 1.3`` and, for segments, length > 20."""
        t = self.tuning
        theta = np.abs(wrap_half_pi(m.angle))
        keep = (theta > t["min_angle"]) & (theta < t["max_angle"])
        if m.segments:
            keep &= m.length > t["min_length"]
        return keep

    def _update_thesis(self, m: _Lines | None) -> tuple:
        if m is None or len(m.lines) == 0:
            return 0, 0, [], None
        keep = self._thesis_kept(m)
        meas = m.vp
        if meas is None:
            from .vp import vp_thesis
            meas = vp_thesis(m.lines[keep]).vp
        if meas is None:  # no intersections: the thesis keeps its state
            return 0, 0, [], None
        t = self.tuning
        mx, my = meas
        vx, vy = float(self.x[0]), float(self.x[1])
        (p00, p01), (p10, p11) = self.P.tolist()
        count = used = rej = 0
        nis = []
        for x1, y1 in m.start[keep].tolist():
            z = math.atan2(my - y1, mx - x1)
            y = z - math.atan2(vy - y1, vx - x1)
            d2 = (vx - x1) ** 2 + (vy - y1) ** 2
            if d2 < 1e-12:  # a segment that starts at the state: no direction to it, no information
                continue
            h0, h1 = -(vy - y1) / d2, (vx - x1) / d2
            w = abs(mx - vx)
            r = (math.fmod(w / 3.0 * math.pi, math.pi - 0.01)) ** 2 + t["r"] if w > 3 else t["r"]
            gate = t["gates"][0] if count < t["first"] else t["gates"][1]
            if abs(y) < gate:
                count += 1
                used += 1
                ph0, ph1 = p00 * h0 + p01 * h1, p10 * h0 + p11 * h1  # P H^T
                s = h0 * ph0 + h1 * ph1 + r
                k0, k1 = ph0 / s, ph1 / s
                nis.append(y * y / s)
                vx, vy = vx + k0 * y, vy + k1 * y
                # P = (I - K H) P, as the thesis writes it (not symmetrised, not Joseph)
                a00, a01, a10, a11 = 1 - k0 * h0, -k0 * h1, -k1 * h0, 1 - k1 * h1
                p00, p01, p10, p11 = (a00 * p00 + a01 * p10, a00 * p01 + a01 * p11,
                                      a10 * p00 + a11 * p10, a10 * p01 + a11 * p11)
            else:
                rej += 1
                p00, p01, p10, p11 = t["reset"], 0.0, 0.0, t["reset"]
        self.x = np.array([vx, vy])
        self.P = np.array([[p00, p01], [p10, p11]])
        return used, rej, nis, (float(mx), float(my))

    # ------------------------------------------------------------------ default
    def _noise(self, m: _Lines) -> np.ndarray:
        """Angle variance per line: a model floor plus the end points' ``2 sigma_px^2 / L^2``."""
        t = self.tuning
        L = np.where(np.isfinite(m.length) & (m.length > 1.0), m.length, 30.0)
        return t["sigma_angle"] ** 2 + 2.0 * t["sigma_px"] ** 2 / L ** 2

    def _consensus(self, m: _Lines, R: np.ndarray) -> tuple | None:
        """A VP hypothesis while none is known: the detection's, or the pairwise intersection
        of the longest lines that the most length-weighted lines point at."""
        if m.vp is not None and all(math.isfinite(v) for v in m.vp):
            return m.vp
        n = len(m.lines)
        if n < 2:
            return None
        idx = np.argsort(-np.where(np.isfinite(m.length), m.length, 0.0))[:24]
        L = m.lines[idx]
        i, j = np.triu_indices(len(idx), 1)
        v = np.cross(L[i], L[j])
        ok = np.abs(v[:, 2]) > 1e-9
        if not ok.any():
            return None
        c = v[ok, :2] / v[ok, 2:3]
        dx = c[:, None, 0] - m.points[None, :, 0]
        dy = c[:, None, 1] - m.points[None, :, 1]
        res = wrap_half_pi(np.arctan2(dy, dx) - m.angle[None, :])
        w = np.where(np.isfinite(m.length), m.length, 1.0)
        score = ((res ** 2 < self.tuning["gate"] * R[None, :]) * w[None, :]).sum(axis=1)
        best = c[int(np.argmax(score))]
        return float(best[0]), float(best[1])

    def _update_default(self, m: _Lines | None) -> tuple:
        if m is None or len(m.lines) == 0:
            return 0, 0, [], None
        R = self._noise(m)
        meas = None
        if not self.initialized or self._misses >= self.tuning["lost_after"]:
            meas = self._consensus(m, R)
            if meas is None:
                return 0, len(m.lines), [], None
            sig = m.sigma if m.sigma is not None else 0.02 * self.shape[1]
            self.x = self._held(np.array(meas, dtype=np.float64))  # (near-parallel lines meet far away)
            self.P = np.eye(2) * max(2.0 * sig, 1.0) ** 2
            self._misses = 0
        point = self.measurement == "vp" and m.vp is not None and m.sigma is not None and meas is None
        out = self._point(m) if point else self._iterated(m, R, meas)
        # lost: frames whose lines mostly disagree with the state, or whose detection's own VP
        # lies over 5 sigma away (the VP jumped during an outage, or a wrong lock); after
        # `lost_after` of them in a row, re-initialise
        enough = out[0] > 0 if point else out[0] >= max(2, 0.2 * len(m.lines))
        if enough and m.vp is not None and m.sigma is not None:
            (p00, p01), (_, p11) = self.P.tolist()
            s2 = m.sigma * m.sigma + 1.0
            a, b, c = p00 + s2, p01, p11 + s2
            ex, ey = m.vp[0] - self.x[0], m.vp[1] - self.x[1]
            enough = (c * ex * ex - 2 * b * ex * ey + a * ey * ey) / (a * c - b * b) < 25.0
        self._misses = 0 if enough else self._misses + 1
        return out

    def _point(self, m: _Lines) -> tuple:
        """The detection's VP as a point measurement: a 2x2 Kalman update, Joseph form."""
        (a, b), (_, c) = self.P.tolist()
        r = max(m.sigma, 0.1) ** 2
        ex, ey = m.vp[0] - float(self.x[0]), m.vp[1] - float(self.x[1])
        s00, s01, s11 = a + r, b, c + r
        det = s00 * s11 - s01 * s01
        nis = (s11 * ex * ex - 2 * s01 * ex * ey + s00 * ey * ey) / det
        if nis > 13.8:  # chi-square, 2 dof, 99.9 %
            return 0, len(m.lines), [], m.vp
        used = len(m.lines)
        # information form of the same update: J = I / r, g = e / r
        i00, i01, i11 = c / (a * c - b * b), -b / (a * c - b * b), a / (a * c - b * b)
        A00, A01, A11 = i00 + 1 / r, i01, i11 + 1 / r
        dA = A00 * A11 - A01 * A01
        q00, q01, q11 = A11 / dA, -A01 / dA, A00 / dA
        g0, g1 = ex / r, ey / r
        x0, x1 = float(self.x[0]) + q00 * g0 + q01 * g1, float(self.x[1]) + q01 * g0 + q11 * g1
        self._joseph(a, b, c, q00, q01, q11, 1 / r, 0.0, 1 / r)
        self.x = np.array([x0, x1])
        return max(used, 1), 0, [nis], m.vp

    def _joseph(self, a, b, c, q00, q01, q11, J00, J01, J11) -> None:
        """``P = (I - K H) P (I - K H)^T + K R K^T`` with ``K H = Pp J`` and ``K R K^T = Pp J Pp``,
        in Python floats: symmetric and positive by construction, unlike ``(I - K H) P``."""
        u00, u01 = q00 * J00 + q01 * J01, q00 * J01 + q01 * J11  # U = Pp J
        u10, u11 = q01 * J00 + q11 * J01, q01 * J01 + q11 * J11
        k00, k01, k10, k11 = 1.0 - u00, -u01, -u10, 1.0 - u11  # I - U
        t00, t01, t10, t11 = k00 * a + k01 * b, k00 * b + k01 * c, k10 * a + k11 * b, k10 * b + k11 * c
        m00, m11 = t00 * k00 + t01 * k01, t10 * k10 + t11 * k11
        m01 = 0.5 * ((t00 * k10 + t01 * k11) + (t10 * k00 + t11 * k01))
        n00, n11 = u00 * q00 + u01 * q01, u10 * q01 + u11 * q11
        n01 = 0.5 * ((u00 * q01 + u01 * q11) + (u10 * q00 + u11 * q01))
        self.P = np.array([[m00 + n00, m01 + n01], [m01 + n01, m11 + n11]])

    def _iterated(self, m: _Lines, R: np.ndarray, meas) -> tuple:
        """Gate every line against the prior, then iterate the joint update on the kept ones.

        Written for speed (about 45 numpy calls a frame on (2, N) arrays, the 2x2 algebra in
        Python floats): the tracker must cost well under 0.1 ms a frame (``bench/test_track.py``).
        """
        t = self.tuning
        (xp0, xp1) = self.x.tolist()
        P = self.P
        (a, b), (_, c) = P.tolist()
        pts = m.points.T  # (2, N)
        X = self.x[:, None] - pts  # rows dx, dy: from each line's point to the VP
        d2 = (X * X).sum(axis=0)
        dmin2 = max(t["min_distance"], 3.0 * math.sqrt(max(a, c))) ** 2
        far = d2 > dmin2
        d2 = np.maximum(d2, dmin2)  # the near lines are dropped below; keep their H finite
        H = X[::-1] * _SWAP / d2  # rows h0 = -dy / d^2, h1 = dx / d^2
        # wrapped to (-pi/2, pi/2): a line has no orientation (atan(tan()) is two ufunc calls)
        r = np.arctan(np.tan(m.angle - np.arctan2(X[1], X[0])))
        # a segment's position noise seen as an angle from the VP: near lines would
        # otherwise pin the VP to within a fraction of a pixel
        R = R + t["sigma_perp"] ** 2 / d2
        S = ((P @ H) * H).sum(axis=0) + R
        nis_all = r * r / S
        keep = far & (nis_all < t["gate"]) & (np.abs(r) < t["max_innovation"])
        idx = np.flatnonzero(keep)
        n_used = len(idx)
        if n_used == 0:
            return 0, len(R), [], meas
        R, H, yv, nis = R[idx], H[:, idx], r[idx], nis_all[idx]  # (np.vstack first costs more)
        pts, ang = pts[:, idx], m.angle[idx]
        iR = 1.0 / R
        tk = iR / t["tukey"] ** 2 if t["tukey"] > 0 else None
        if t["iterations"] <= 1 and tk is not None:
            w = np.maximum(0.0, 1.0 - nis / t["tukey"] ** 2) ** 2 * iR
        else:
            # Huber weights on the gated lines: one line inside the gate but off the
            # consensus cannot pull like a good one
            w = np.minimum(1.0, t["huber"] / np.sqrt(np.maximum(nis, 1e-300))) * iR
        det = a * c - b * b
        i00, i01, i11 = c / det, -b / det, a / det  # the prior's information
        x0, x1 = xp0, xp1
        for it in range(max(1, int(t["iterations"]))):
            if it:
                e = np.array([x0 - xp0, x1 - xp1])
                if abs(e[0]) + abs(e[1]) > 1.0:
                    # moved by more than a pixel (a transient): relinearise at the iterate
                    # (iterated EKF), innovations referred to the prior
                    X = np.array([[x0], [x1]]) - pts
                    H = X[::-1] * _SWAP / (X * X).sum(axis=0)
                    res = np.arctan(np.tan(ang - np.arctan2(X[1], X[0])))
                    yv = res + e @ H
                else:
                    # steady state: the same linearisation (the lines are >= min_distance
                    # away and the VP moved by a fraction of a pixel; relinearising costs
                    # twice the time for no measured gain), residuals left by the update
                    res = yv - e @ H
                if tk is not None:
                    # Tukey's redescending weights (IRLS): the lines the consensus leaves
                    # behind stop pulling (the gate decided on the prior alone)
                    w = np.square(np.maximum(0.0, 1.0 - res * res * tk)) * iR
            WH = H * w
            (J00, J01), (_, J11) = (WH @ H.T).tolist()
            g0, g1 = (WH @ yv).tolist()
            A00, A01, A11 = i00 + J00, i01 + J01, i11 + J11
            dA = A00 * A11 - A01 * A01
            q00, q01, q11 = A11 / dA, -A01 / dA, A00 / dA  # the posterior covariance
            x0, x1 = xp0 + q00 * g0 + q01 * g1, xp1 + q01 * g0 + q11 * g1
        self._joseph(a, b, c, q00, q01, q11, J00, J01, J11)
        self.x = np.array([x0, x1])
        return n_used, len(keep) - n_used, nis.tolist(), meas


def _k_matrix(camera: Any) -> np.ndarray:
    from .camera import camera_matrix  # the one check of ``camera=`` arguments

    return camera_matrix(camera, "camera")

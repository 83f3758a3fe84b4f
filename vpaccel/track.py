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
    orientation); per-line noise from the segment length; Mahalanobis gating of each line
    against the prior; the kept lines applied jointly (one scalar measurement per line, the
    same as sequential updates at one linearisation point) with one relinearisation
    (iterated EKF) and the Joseph-form covariance update; no covariance reset on a bad
    line; predict-only frames when there are no lines; a covariance ceiling so that a long
    outage cannot make it unbounded; a robust (consensus) re-initialisation while the VP is
    unknown; the normalised innovation squared of every kept line exposed as :attr:`nis`.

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

from ._checks import check_choice, check_number

__all__ = ["VPTracker", "TrackUpdate", "TRACKER_MODES", "wrap_half_pi"]

TRACKER_MODES = ("default", "thesis")

_HALF_PI = 0.5 * math.pi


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
        about chi-square with one degree of freedom when the filter is consistent.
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
    """Angles wrapped to ``(-pi/2, pi/2]`` (a line's direction is defined modulo pi)."""
    a = np.asarray(angle, dtype=np.float64)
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
    if not np.all(n > 0):
        raise ValueError(f"`{name}` lines must have (a, b) != (0, 0)")
    return lines / n[:, None]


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
            t1 = np.where(par, np.where(inside, -np.inf, np.inf), t1)
            t2 = np.where(par, np.where(inside, np.inf, -np.inf), t2)
            lo = np.maximum(lo, np.minimum(t1, t2))
            hi = np.minimum(hi, np.maximum(t1, t2))
    miss = ~(hi > lo)
    p1 = foot + lo[:, None] * d
    p2 = foot + hi[:, None] * d
    p1[miss] = np.nan
    p2[miss] = np.nan
    return p1, p2


def _from_array(arr: np.ndarray, shape: tuple, points: Any = None) -> _Lines:
    if arr.ndim != 2 or arr.shape[1] not in (3, 4) or not np.isfinite(arr).all():
        raise ValueError(f"`measurement` must be (N, 3) lines or (N, 4) segments of finite values; "
                         f"got shape {arr.shape}")
    if arr.shape[1] == 4:
        p1, p2 = arr[:, :2], arr[:, 2:]
        length = np.hypot(*(p2 - p1).T)
        if not np.all(length > 0):
            raise ValueError("`measurement` segments must have two distinct end points")
        lines = _unit_rows(np.cross(np.c_[p1, np.ones(len(arr))], np.c_[p2, np.ones(len(arr))]), "measurement")
        return _Lines(lines, 0.5 * (p1 + p2), length, start=p1, segments=True)
    lines = _unit_rows(arr, "measurement")
    if points is not None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape != (len(arr), 2) or not np.isfinite(pts).all():
            raise ValueError(f"`measurement` points must be finite (N, 2) = ({len(arr)}, 2); got {pts.shape}")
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
        seg = getattr(measurement, "segments", None)
        vp = measurement.vp
        if seg is not None and len(seg.lines):
            out = _Lines(np.asarray(seg.lines, np.float64), 0.5 * (seg.endpoints[:, :2] + seg.endpoints[:, 2:]),
                         np.asarray(seg.lengths, np.float64), start=np.asarray(seg.endpoints[:, :2], np.float64),
                         segments=True)
        else:
            ln = np.asarray(measurement.lines, np.float64).reshape(-1, 3)
            out = _from_array(ln, shape) if len(ln) else _Lines(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0),
                                                               start=np.zeros((0, 2)))
            votes = np.asarray(getattr(measurement, "votes", []), np.float64)
            if len(votes) == len(ln) and len(ln) == len(out.lines):
                out.length = votes  # Hough votes of a full line: about its edge pixels
        out.vp = None if vp is None else (float(vp[0]), float(vp[1]))
        sp = getattr(measurement, "sigma_px", None)
        out.sigma = None if sp is None or not math.isfinite(sp) else float(sp)
        return out
    if isinstance(measurement, tuple) and len(measurement) == 2:
        return _from_array(np.asarray(measurement[0], np.float64), shape, points=measurement[1])
    arr = np.asarray(measurement, dtype=np.float64)
    if arr.size == 0:
        return _Lines(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0), start=np.zeros((0, 2)))
    return _from_array(arr, shape)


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
    "q": 0.03 ** 2,
    # initial variance and covariance ceiling, (fraction of the width)^2
    "p0": 0.5 ** 2,
    # re-initialise from a consensus while the VP's standard deviation exceeds this fraction
    "reinit": 0.1,
    # angle noise: a floor for model error (rad) and the end-point noise of a segment (px)
    "sigma_angle": 0.01,
    "sigma_px": 1.0,
    # Mahalanobis gate on one line's NIS (chi-square, 1 dof: 9 is 3 sigma)
    "gate": 9.0,
    # lines whose point lies closer than this to the VP (px, and than 3 standard deviations
    # of the VP) carry no usable angle: the linearisation fails there
    "min_distance": 8.0,
    # an innovation beyond this (rad) is another direction's line whatever its NIS
    "max_innovation": 0.25,
    # iterated EKF: relinearisations per frame
    "iterations": 2,
}

_THESIS_TUNING = {"p0": 1000.0, "reset": 1250.0, "r": 0.01, "gates": (1.0, 0.2), "first": 5,
                  "min_angle": 0.2, "max_angle": 1.3, "min_length": 20.0}


class VPTracker:
    """EKF of a corridor's vanishing point (see the module notes for the two modes).

    Parameters
    ----------
    image_shape : (H, W)
        Shape of the frames in the detection's pixels.
    mode : {"default", "thesis"}
    camera : vpaccel.Camera or (3, 3) K, optional
        Needed only for ``yaw_rate`` (the focal length turns a yaw rate into a VP speed).
    dt : float
        Default frame interval, seconds.
    x0 : (2,) optional
        Initial VP; default the image centre ``((W - 1) / 2, (H - 1) / 2)``.
    **tuning
        Default mode: ``q`` (process noise density, (fraction of the width)^2 per second),
        ``p0`` (initial variance and ceiling, (fraction of the width)^2), ``reinit``,
        ``sigma_angle`` (rad), ``sigma_px``, ``gate`` (NIS), ``min_distance`` (px),
        ``max_innovation`` (rad), ``iterations``. Thesis mode: ``p0`` (px^2, 1000), ``reset`` (1250), ``r`` (0.01),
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
                 x0: Any = None, **tuning):
        self.shape = _image_shape(image_shape)
        self.mode = check_choice(mode, "mode", TRACKER_MODES)
        self.dt = check_number(dt, "dt", positive=True)
        self.fx = None if camera is None else float(_k_matrix(camera)[0, 0])
        base = dict(_THESIS_TUNING if self.mode == "thesis" else _DEFAULT_TUNING)
        for k, v in tuning.items():
            if k not in base:
                raise TypeError(f"unknown tuning option `{k}` for mode {self.mode!r}; valid: {', '.join(sorted(base))}")
            base[k] = v if k == "gates" else check_number(v, k, lo=0.0)
        self.tuning = base
        h, w = self.shape
        if x0 is None:
            x = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        else:
            x = np.asarray(x0, dtype=np.float64).reshape(-1)
            if x.shape != (2,) or not np.isfinite(x).all():
                raise ValueError(f"`x0` must be a finite (vx, vy); got {x0!r}")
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
    def predict(self, dt: float | None = None, yaw_rate: float | None = None) -> None:
        """Propagate the state by one frame.

        Parameters
        ----------
        dt : float, optional
            Seconds since the last frame (default the constructor's ``dt``).
        yaw_rate : float, optional
            The body's yaw rate, rad/s, positive turning left (``vpaccel.Pose``'s yaw): the
            VP moves right by ``fx (1 + u^2) yaw_rate dt``, ``u = (vx - cx) / fx``. Needs
            ``camera``. Ignored in thesis mode (the thesis has no control input).
        """
        dt = self.dt if dt is None else check_number(dt, "dt", positive=True)
        if self.mode == "default":
            if yaw_rate is not None:
                r = check_number(yaw_rate, "yaw_rate")
                if self.fx is None:
                    raise ValueError("`yaw_rate` needs the tracker's `camera` (its focal length)")
                u = (self.x[0] - (self.shape[1] - 1) / 2.0) / self.fx
                self.x = self.x + np.array([self.fx * (1.0 + u * u) * r * dt, 0.0])
            q = self.tuning["q"] * self.shape[1] ** 2 * dt
            self.P = self.P + np.eye(2) * q
            self._ceiling()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def _ceiling(self) -> None:
        """Cap the variances at the initial one (a VP is never less known than 'somewhere')."""
        m = max(self.P[0, 0], self.P[1, 1])
        if m > self._p0:
            self.P = self.P * (self._p0 / m)

    # ------------------------------------------------------------------ update
    def update(self, measurement: Any = None) -> TrackUpdate:
        """Correct the state with one frame's lines.

        Parameters
        ----------
        measurement : Detection, (N, 3) lines, (N, 4) segments, (lines, points) or None
            ``None`` or no lines: nothing to correct (the prediction stands).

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
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        return TrackUpdate(self.vp, self.P.copy(), used, rej, tuple(nis), meas)

    def step(self, measurement: Any = None, *, dt: float | None = None, yaw_rate: float | None = None) -> TrackUpdate:
        """:meth:`predict` then :meth:`update`."""
        self.predict(dt, yaw_rate)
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
        """Angle variance per line: model floor plus a fitted segment's 12 sigma^2 / L^3."""
        t = self.tuning
        L = np.where(np.isfinite(m.length) & (m.length > 1.0), m.length, 30.0)
        return t["sigma_angle"] ** 2 + 12.0 * t["sigma_px"] ** 2 / L ** 3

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
        if not self.initialized:
            meas = self._consensus(m, R)
            if meas is None:
                return 0, len(m.lines), [], None
            sig = m.sigma if m.sigma is not None else 0.02 * self.shape[1]
            self.x = np.array(meas, dtype=np.float64)
            self.P = np.eye(2) * max(2.0 * sig, 1.0) ** 2
        return self._iterated(m, R, meas)

    def _iterated(self, m: _Lines, R: np.ndarray, meas) -> tuple:
        t = self.tuning
        x_pr, P_pr = self.x.copy(), self.P.copy()
        px, py = m.points[:, 0], m.points[:, 1]
        (a, b), (_, c) = P_pr.tolist()
        Pi = _inv2(a, b, c)  # the prior's information matrix
        x = x_pr
        keep = None
        dmin2 = max(t["min_distance"], 3.0 * math.sqrt(max(a, c))) ** 2
        for it in range(max(1, int(t["iterations"]))):
            dx, dy = x[0] - px, x[1] - py
            d2 = dx * dx + dy * dy
            far = d2 > dmin2
            d2 = np.where(far, d2, 1.0)
            h0, h1 = -dy / d2, dx / d2
            # innovation at the linearisation point x, referred to the prior (iterated EKF)
            yv = wrap_half_pi(m.angle - np.arctan2(dy, dx)) + h0 * (x[0] - x_pr[0]) + h1 * (x[1] - x_pr[1])
            if keep is None:
                S = h0 * h0 * a + 2 * h0 * h1 * b + h1 * h1 * c + R
                nis_all = yv * yv / S
                keep = far & (nis_all < t["gate"]) & (np.abs(yv) < t["max_innovation"])
                if not keep.any():
                    return 0, int(len(R)), [], meas
            wv = keep / R
            J00, J01, J11 = (wv * h0 * h0).sum(), (wv * h0 * h1).sum(), (wv * h1 * h1).sum()
            g0, g1 = (wv * h0 * yv).sum(), (wv * h1 * yv).sum()
            Pp = _inv2(Pi[0, 0] + J00, Pi[0, 1] + J01, Pi[1, 1] + J11)
            x = x_pr + Pp @ np.array([g0, g1])
        J = np.array([[J00, J01], [J01, J11]])
        IKH = np.eye(2) - Pp @ J
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T, with K R K^T = Pp J Pp
        self.P = IKH @ P_pr @ IKH.T + Pp @ J @ Pp
        self.P = 0.5 * (self.P + self.P.T)
        self.x = x
        nis = nis_all[keep].tolist()
        return int(keep.sum()), int(len(R) - keep.sum()), nis, meas


def _inv2(a: float, b: float, c: float) -> np.ndarray:
    """Inverse of the symmetric 2x2 ``[[a, b], [b, c]]`` (a 2x2 by hand beats np.linalg here)."""
    det = a * c - b * b
    return np.array([[c, -b], [-b, a]]) / det


def _k_matrix(camera: Any) -> np.ndarray:
    K = getattr(camera, "K", camera)
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"`camera` must be a vpaccel.Camera or a 3x3 K with positive focal lengths; "
                         f"got {type(camera).__name__}")
    return K

"""A calibrated confidence for a vanishing point, the same meaning for every preset.

``confidence`` is the **probability that the VP lies within 3 pixels of the true one at the
detector's working size** (the frame as the pipeline sees it after its resize: at most 640
px wide for the default preset, the input size for the thesis preset). It is a logistic function of
the geometry of the lines that pass near the VP and of how many distinct directions they
have (collinear pieces of one line, or the two edges of a painted one, are one direction),
fitted by ``bench/calibrate_confidence.py`` on rendered corridors with imaging effects
(noise, blur, exposure, JPEG), each also with clutter drawn in and made photo-like
(texture, occluders, shadow, lens distortion), and on frames without a corridor
(:mod:`vpaccel.sim.negatives`: noise, texture, walls, random line clutter, frontal grids,
shapes), where any VP counts as an error; it is checked, never fitted, on the York Urban
photos. The README's tables compare it with the observed error. It is a probability for
frames like those: on the photos its mean is about right (0.34 predicted, 0.31 observed)
while some of its bins are off, on held-out frames without a corridor 2 % of the default
preset's get more than 0.5, and ``sigma_px`` is too small on photos (README, "Confidence").

``sigma_px`` is the one-sigma uncertainty of the VP along its worst axis, in input-image
pixels, from the covariance of a least-squares intersection of those lines, scaled by a
factor fitted on the same renders (so that errors spread as the covariance says).

Both come from public quantities only (``vp``, ``lines``, ``votes``, ``segments`` of a
:class:`vpaccel.Detection`, or a :class:`vpaccel.VPEstimate` and its lines), in plain numpy:
this module imports neither Warp nor OpenCV. On the Warp path the device computes the
first :data:`DEVICE_FEATURES` features with the VP and :func:`device_quality` adds the rest
(:func:`line_features`) on the host, the same function that :func:`features` calls.

>>> import numpy as np
>>> ang = np.radians([20, 50, 130, 160, 75, 105])
>>> vp = np.array([300.0, 160.0])
>>> lines = np.column_stack([np.sin(ang), -np.cos(ang), -(np.sin(ang) * vp[0] - np.cos(ang) * vp[1])])
>>> q = vp_quality(vp, lines, votes=np.full(6, 50), work_scale=1.0)
>>> q.n_support, round(q.confidence, 2) > 0.5
(6, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import check_choice, check_flag, check_number, describe, real_array

__all__ = ["TOLERANCE_PX", "MODEL", "DEVICE_FEATURES", "VPQuality", "vp_quality", "quality_of", "device_quality",
           "calibrate", "features", "line_features", "directions", "work_scale"]

#: The radius (working-size pixels) that ``confidence`` is the probability of being within.
TOLERANCE_PX = 3.0
# A line supports the VP when it passes within this many working pixels of it.
_SUPPORT_PX = 2.0
# Lines passing between _SUPPORT_PX and this many working pixels of the VP are near misses;
# their share of the frame's lines is a feature. Its fitted weight is positive: on the renders
# they are mostly lines of the same convergence just outside the strict support (short or
# slightly curved edges), which corroborate the VP. It was chosen on held-out renders and
# because photos show the same range of it as renders (no ground truth needed to check that).
_NEAR_PX = 10.0
# Residual floor (working pixels): a perfect fit of two lines is not a perfect VP.
_FLOOR_PX = 0.35
# Support lines whose directions differ by less than this (degrees) are one direction: the
# two edges of a painted line, a line broken into collinear segments by whatever crosses it
# (a grid), are one line through the VP, not independent evidence of it. Without this the
# crossing of two grid lines or of two or three spurious lines of noise looked like a VP
# (README, "Confidence"). 2 degrees: a 20 px segment's direction is good to about 1 degree.
_SAME_DIRECTION_DEG = 2.0
#: How many of :data:`MODEL`'s features the device computes (kernel ``quality_features``);
#: the rest (:func:`line_features`) the host adds, on both paths the same way.
DEVICE_FEATURES = 7

#: Logistic model: ``confidence = 1 / (1 + exp(-(w . features)))`` with the features of
#: :func:`features`. Fitted 2026-12-22 by ``python bench/calibrate_confidence.py --renders
#: 400 --negatives 480`` (400 renders, each as rendered, with clutter and photo-like, and 480
#: frames without a corridor, ``vpaccel.sim.negatives``, whose every VP counts as an error;
#: x 2 presets x with and without camera). ``directions`` (log1p of the support's distinct
#: directions) came with the negatives: README, "Confidence". ``sigma_factor`` (fitted on
#: the rendered and cluttered kinds only, which the negatives do not touch) is kept from the
#: fit of 2026-12-15 (0.7999; the same renders give 0.7979 today), so ``sigma_px`` is as it was.
MODEL = {
    "names": ("bias", "log_sigma", "log_support", "share", "conditioning", "thesis", "near_share", "directions"),
    "weights": (-10.3232, -0.9042, -0.2223, 3.3986, 1.4359, -3.2306, 7.4667, 4.7323),
    "sigma_factor": 0.7999,
}
_WEIGHTS = tuple(float(v) for v in MODEL["weights"])  # (made once: quality_of runs every frame)


@dataclass(frozen=True)
class VPQuality:
    """``confidence`` in [0, 1] (probability of an error under ``TOLERANCE_PX`` at the
    working size), ``sigma_px`` (input pixels, None without a VP), ``cov`` (2x2, input
    pixels squared, None without a VP), ``n_support`` lines within 2 working px."""

    confidence: float
    sigma_px: float | None
    cov: np.ndarray | None
    n_support: int


def work_scale(preset: Any, image_shape: tuple) -> float:
    """Working pixels per input pixel for ``preset`` (name or Preset) on ``image_shape``."""
    from .stages import PRESETS, Preset  # stdlib + numpy only; no Warp

    p = PRESETS[check_choice(preset, "preset", tuple(PRESETS))] if isinstance(preset, str) else preset
    if not isinstance(p, Preset):
        raise TypeError(f"`preset` must be one of {', '.join(map(repr, PRESETS))} or a Preset; got {describe(preset)}")
    shape = real_array(image_shape, "image_shape", what="(H, W) or (H, W, C)")
    if shape.ndim != 1 or len(shape) not in (2, 3) or not (shape[:2] >= 1).all() or (shape != np.round(shape)).any():
        raise ValueError(f"`image_shape` must be (H, W) or (H, W, C) positive integers; got {describe(image_shape)}")
    w = int(shape[1])
    if p.work_width is not None:
        return 1.0 if w <= p.work_width else p.work_width / w
    return max(1, int(round(w * p.r))) / w


def _unit(lines: np.ndarray) -> tuple:
    """The lines with a direction, scaled to unit normals, and which those are."""
    L = np.asarray(lines, np.float64).reshape(-1, 3)
    n = np.hypot(L[:, 0], L[:, 1])
    ok = n > 0
    return (L / n[:, None] if ok.all() else L[ok] / n[ok, None]), ok  # (the same numbers; no copy)


def _check_args(vp, lines, votes, work_scale) -> tuple:
    """The VP as a finite pair, ``lines`` as finite (N, 3), ``votes`` as finite (N,) >= 0."""
    v = real_array(vp, "vp", shape=((2,),), what="a finite (x, y)")
    L = real_array(lines, "lines", shape=((None, 3), (3,)), what="(N, 3) lines a x + b y + c = 0").reshape(-1, 3)
    if votes is not None:
        votes = real_array(votes, "votes", what=f"({len(L)},) line weights").reshape(-1)
        if votes.shape != (len(L),) or (votes < 0).any():
            raise ValueError(f"`votes` must be ({len(L)},) weights >= 0, one per line; got {describe(votes)}")
    ws = check_number(work_scale, "work_scale", lo=1e-6, hi=1e6)
    return (float(v[0]), float(v[1])), L, votes, ws


def _eig2(a: float, b: float, d: float) -> tuple[float, float]:
    """Eigenvalues (low, high) of the symmetric 2x2 matrix ``[[a, b], [b, d]]``."""
    half, rad = 0.5 * (a + d), math.hypot(0.5 * (a - d), b)
    return half - rad, half + rad


def _support(vp: tuple, L: np.ndarray, work_scale: float) -> tuple:
    """``(r, sup)``: the signed distances (working pixels) of unit lines ``L`` from ``vp``
    and which of them support it."""
    r = (L @ np.array([vp[0], vp[1], 1.0])) * work_scale
    return r, np.abs(r) < _SUPPORT_PX


def directions(normals: np.ndarray) -> int:
    """How many distinct directions (more than ``_SAME_DIRECTION_DEG`` apart) ``normals``
    ((n, 2) line normals, any length > 0) hold: sorted by angle modulo 180 degrees, a
    direction ends at every circular gap wider than that; 0 for no lines.

    >>> a = np.radians([10.0, 10.5, 11.0, 60.0, 179.5])
    >>> directions(np.column_stack([np.cos(a), np.sin(a)]))  # 179.5 and 10 are 10.5 apart
    3
    """
    N = real_array(normals, "normals", shape=((None, 2),), what="(n, 2) line normals").reshape(-1, 2)
    lines = np.column_stack([N, np.zeros(len(N))])  # lines through the origin: every one supports it
    return _count_directions(lines, (0.0, 0.0), 1.0)


def _count_directions(lines: np.ndarray, vp: tuple, work_scale: float) -> int:
    """:func:`directions` of the ``lines`` that support ``vp`` (one compiled pass)."""
    from ._confidence_loops import support_directions

    return int(support_directions(np.ascontiguousarray(lines, np.float64), float(vp[0]), float(vp[1]),
                                  float(work_scale), _SUPPORT_PX, math.radians(_SAME_DIRECTION_DEG)))


def _count_directions_batch(lines: list, vps: list, work_scale: float) -> list[int]:
    """:func:`_count_directions` of several frames (``lines``: each frame's (n, 3) array,
    ``vps`` its VP) in one compiled call: the same counts."""
    from ._confidence_loops import support_directions_batch

    starts = np.zeros(len(lines) + 1, np.int64)
    np.cumsum([len(x) for x in lines], out=starts[1:])
    out = np.zeros(len(lines), np.int64)
    if len(lines):
        support_directions_batch(np.ascontiguousarray(np.concatenate(lines), np.float64).reshape(-1, 3), starts,
                                 np.array(vps, np.float64).reshape(-1, 2), float(work_scale), _SUPPORT_PX,
                                 math.radians(_SAME_DIRECTION_DEG), out)
    return out.tolist()


def line_features(vp: tuple, lines: np.ndarray, work_scale: float) -> list:
    """The features after the first :data:`DEVICE_FEATURES` (computed on the host on both
    paths, from the frame's ``lines`` (n, 3) as found, in input pixels): ``log1p`` of the
    :func:`directions` of the lines within 2 working pixels of ``vp``."""
    vp, lines, _, work_scale = _check_args(vp, lines, None, work_scale)
    return _line_features(vp, lines, work_scale)


def _line_features(vp: tuple, lines: np.ndarray, work_scale: float) -> list:
    """:func:`line_features` of checked arguments (the detector's own: the checks would cost
    as much as the rest)."""
    return [math.log1p(_count_directions(lines, vp, work_scale))]


def features(vp, lines, votes=None, *, work_scale: float = 1.0, thesis: bool = False):
    """The model's feature vector for a VP and its frame's lines, with the support data.

    Returns ``(x, support_mask, cov)``: ``x`` as in ``MODEL["names"]``, ``cov`` the 2x2
    covariance (input pixels squared) of the least-squares intersection of the supporting
    lines (None with fewer than 2), before ``sigma_factor``.
    """
    vp, lines, votes, work_scale = _check_args(vp, lines, votes, work_scale)
    thesis = check_flag(thesis, "thesis")
    L, ok = _unit(lines)
    w = np.maximum((np.ones(len(ok)) if votes is None else votes)[ok], 0)
    if w.size and w.max() > 1e150:  # (only their shares count: scaled so that the sum cannot overflow)
        w = w / w.max()
    r, sup = _support(vp, L, work_scale)  # r: signed distances, working pixels
    n = int(sup.sum())
    share = float(w[sup].sum() / w.sum()) if w.sum() > 0 else 0.0
    near = float(((np.abs(r) >= _SUPPORT_PX) & (np.abs(r) < _NEAR_PX)).sum()) / max(1, len(r))
    cov = None
    sigma_w = 10.0  # working px: "unknown" for fewer than two lines
    cond = 0.0
    if n >= 2:
        N = L[sup, :2]
        a, b, d = float(N[:, 0] @ N[:, 0]), float(N[:, 0] @ N[:, 1]), float(N[:, 1] @ N[:, 1])
        lo, hi = _eig2(a, b, d)  # the normal matrix N^T N, in closed form (2x2)
        cond = math.sqrt(max(lo, 0.0) / hi) if hi > 0 else 0.0
        if lo > 1e-12:
            s2 = max(_FLOOR_PX ** 2, float((r[sup] ** 2).sum()) / max(1, n - 2))
            sigma_w = math.sqrt(s2 / lo)  # worst axis of s2 (N^T N)^-1
            cov = (s2 / (a * d - b * b) / work_scale ** 2) * np.array([[d, -b], [-b, a]])
    x = np.array([1.0, math.log(min(max(sigma_w, 1e-3), 1e3)), math.log1p(n), share, cond, float(thesis), near,
                  *_line_features(vp, lines, work_scale)])
    return x, sup, cov


def vp_quality(vp, lines, votes=None, *, work_scale: float = 1.0, thesis: bool = False,
               model: dict | None = None) -> VPQuality:
    """Calibrated confidence and uncertainty of ``vp`` given the frame's ``lines``.

    Parameters
    ----------
    vp : (x, y) or None
        The VP in input pixels.
    lines : (N, 3) array
        The frame's lines ``a x + b y + c = 0`` in input pixels (all of them, not only the
        inliers: the share of support is a feature).
    votes : (N,) array, optional
        Each line's weight (Hough votes or segment point counts); equal when None.
    work_scale : float
        Working pixels per input pixel (:func:`work_scale`).
    thesis : bool
        The VP came from the thesis's median-of-intersections rule.
    model : dict, optional
        Coefficients (default :data:`MODEL`).
    """
    if vp is None or not np.all(np.isfinite(real_array(vp, "vp", shape=((2,),), finite=False, what="(x, y) or None"))):
        return VPQuality(0.0, None, None, 0)
    x, sup, cov = features(vp, lines, votes, work_scale=work_scale, thesis=thesis)
    return quality_of(x, cov, int(sup.sum()), model=model)


def device_quality(x, cov, n_support: int, vp, lines, *, work_scale: float, model: dict | None = None) -> VPQuality:
    """:func:`quality_of` of the device's features (``x``: the first :data:`DEVICE_FEATURES`,
    ``cov``, ``n_support``: ``vpaccel.vp_device``'s ``info["quality_features"]``) completed
    by :func:`line_features` of ``vp`` and ``lines`` (those the device saw), as
    :func:`vp_quality` computes them; 0 without a VP."""
    if vp is None:
        return VPQuality(0.0, None, None, 0)
    vp, L, _, ws = _check_args(vp, lines, None, work_scale)
    return _completed(x, cov, n_support, vp, L, ws, model)


def _completed(x, cov, n_support: int, vp: tuple, lines: np.ndarray, work_scale: float,
               model: dict | None = None, directions: int | None = None) -> VPQuality:
    """:func:`device_quality` of checked arguments (the detector's own VP and lines: the
    checks would cost as much as the rest); ``directions``: their count, where known
    (``_count_directions_batch``)."""
    more = _line_features(vp, lines, work_scale) if directions is None else [math.log1p(directions)]
    return quality_of(list(x) + more, cov, n_support, model=model)


def _check_model(model: Any) -> dict:
    """A calibration ``model`` (as :data:`MODEL`): ``weights``, one finite number per
    feature, and a finite ``sigma_factor`` in (0, 1e6]."""
    if not isinstance(model, dict) or not {"weights", "sigma_factor"} <= set(model):
        raise TypeError(f"`model` must be a dict with 'weights' and 'sigma_factor' (as vpaccel.confidence.MODEL); "
                        f"got {describe(model)}")
    w = real_array(model["weights"], "model['weights']", shape=((len(_WEIGHTS),),),
                   what=f"{len(_WEIGHTS)} finite weights, one per feature")
    if np.abs(w).max() > 1e6:
        raise ValueError(f"`model['weights']` must be within 1e6; got {w.tolist()}")
    sf = check_number(model["sigma_factor"], "model['sigma_factor']", lo=0.0, hi=1e6)
    if sf <= 0:
        raise ValueError(f"`model['sigma_factor']` must be > 0; got {sf}")
    return {**model, "weights": w.tolist(), "sigma_factor": sf}


def quality_of(x: np.ndarray, cov: np.ndarray | None, n_support: int, *, model: dict | None = None) -> VPQuality:
    """The calibrated :class:`VPQuality` of a feature vector ``x`` and 2x2 covariance ``cov``
    (:func:`features`'s, or the device's: ``vpaccel.vp_device``; arrays or nested
    sequences, None without). In Python floats (a
    frame's handful of numbers: faster than numpy calls, and the same arithmetic for a
    frame alone and for each frame of a batch)."""
    m = MODEL if model is None else _check_model(model)
    w = _WEIGHTS if model is None else tuple(m["weights"])
    x = x if type(x) is list else real_array(x, "x", finite=False).ravel().tolist()
    if len(x) != len(w):
        raise ValueError(f"`x` must hold the model's {len(w)} features; got {len(x)}")
    z = 0.0
    for xj, wj in zip(x, w):
        z += xj * wj
    p = 1.0 / (1.0 + math.exp(-min(max(z, -40.0), 40.0)))
    if cov is None:
        return VPQuality(p, None, None, int(n_support))
    f2 = float(m["sigma_factor"]) ** 2
    (a, b), (_, d) = (cov if type(cov) is tuple else real_array(cov, "cov", shape=((2, 2),)).tolist())
    a, b, d = a * f2, b * f2, d * f2
    sigma = math.sqrt(max(_eig2(a, b, d)[1], 0.0))
    return VPQuality(p, sigma, np.array([[a, b], [b, d]]), int(n_support))


def calibrate(detection: Any, *, work_scale: float, thesis: bool | None = None, model: dict | None = None,
              quality: VPQuality | None = None):
    """``detection`` with its ``confidence`` and ``sigma_px`` replaced by the calibrated ones.

    ``work_scale``: working pixels per input pixel (:func:`work_scale`); ``thesis``: the VP
    came from the thesis's rule (default: the detection's preset is ``"thesis"``);
    ``quality``: computed already (on the device), used as it is.
    """
    import dataclasses

    if not (dataclasses.is_dataclass(detection) and all(hasattr(detection, a) for a in ("vp", "lines", "votes", "preset"))):
        raise TypeError(f"`detection` must be a Detection; got {describe(detection)}")
    if thesis is not None:
        thesis = check_flag(thesis, "thesis")
    q = quality if quality is not None else vp_quality(
        detection.vp, detection.lines, detection.votes, work_scale=work_scale,
        thesis=detection.preset == "thesis" if thesis is None else bool(thesis), model=model)
    return dataclasses.replace(detection, confidence=q.confidence, sigma_px=q.sigma_px)

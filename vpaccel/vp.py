"""Vanishing points from lines: the thesis's rule and a robust, accurate estimator.

Lines are a few dozen per frame, so this runs on the host in float64 whatever the
detector's device (numpy, and the compiled loops of :mod:`vpaccel._vp_loops` for the
consensus, the refinement and their sums): the same input gives the same answer on every
machine (no randomness; ties go to the lower index).

* :func:`vp_thesis` is the thesis's rule (chapter 3, Appendix B ``HoughDetect``): keep lines
  with 0.2 < |angle| < 1.3 rad, intersect consecutive lines, keep intersections with
  x >= 0 and y >= 0, take the median of x and the median of y.
* :func:`vp_robust` is the default: candidate intersections of all informative line pairs,
  vote-weighted consensus under a residual that mixes a pixel and an angular tolerance,
  then an iteratively reweighted least-squares refinement on the inlier lines. It works in
  homogeneous coordinates throughout, so a VP far outside the image or at infinity (parallel
  lines) is neither an overflow nor a NaN.

Conventions: pixel coordinates, origin top-left, x right, y down, pixel centres at
integers. A line is a row ``(a, b, c)`` of ``a x + b y + c = 0`` with ``a^2 + b^2 = 1``
(rows that are not unit-normal are normalised here). A segment is a row
``(x1, y1, x2, y2)``.

The robust estimator
--------------------
Method. Lines are normalised (centre and scale of the image, Hartley's conditioning),
every pair of the strongest lines gives a candidate ``l_i x l_j`` (homogeneous, so a
pair of parallel lines gives a point at infinity, not an overflow). Each candidate is
scored by the vote-weighted truncated-quadratic consensus ``sum_k w_k max(0, 1 -
(r_k / chi)^2)``; the best (ties: the lowest pair index) is refined by iteratively
reweighted least squares (Tukey weights) as the smallest right singular vector of the
stacked, weighted lines ``w_k l_k / s_k``, where ``s_k`` is the residual's scale at the
current estimate (computed as the smallest eigenvector of their 3x3 normal matrix). A
badly conditioned pair (near-parallel lines meeting far away) gives a badly placed candidate, which loses to a well-conditioned one with the same support
through the residuals themselves. Its inliers are then taken away and the next
dominant VP is found, ``n_vps`` times: a corridor's forward VP competes with the
vertical family (door edges) and the lateral one (end wall, door tops).

The forward VP. With ``camera`` (``manhattan=True``), Manhattan triplets are seeded by
every dominant VP and by the ``EXTRA_SEEDS`` best-supported candidate intersections (a
dominant VP takes its lines away, so a strong false crossing, a door frame's edge across a
floor boundary, can take the forward VP's lines before it is found): for each strong line
k, ``d2 = d1 x n_k`` (orthogonal to the seed direction ``d1``, on line k's interpretation
plane ``n_k = K^T l_k``) and ``d3 = d1 x d2``; a triplet scores the consensus of each line
with the best of its three VPs. A few lines often fit several triplets alike; an upright
camera decides (:func:`_break_tie`): a best triplet whose vertical member is tilted more
than ``MAX_TILT_DEG`` gives way to an upright one within ``TILTED_MARGIN`` of its score, and
of the triplets within ``TRIPLET_TIE`` of the best, those tilted within ``UPRIGHT_DEG`` of
the most upright compete by score. The member nearest the optical axis is the forward VP,
refined on its own lines. A member the triplet derived by orthogonality (seeded by the
vertical VP, whose tilt short nearly parallel lines measure poorly) gives way to a dominant
VP within ``SNAP_DEG`` with ``SNAP_GAIN`` times its support; with too few lines of its own,
to the best candidate within ``SNAP_DEG``, or else to the direction orthogonal to the other
two. Without ``camera``: the dominant VP in the forward region with a fair
share of support that lies nearest the image centre; failing that, the best candidate in
the region. A last fit uses every line that no other dominant VP claimed, then tightens
the inlier band to the inliers' own spread (adaptive scale).

Confidence is the product of the inlier vote share, a support term
``1 - exp(-(n - 2) / 2)`` for n inlier lines (two lines always meet) and a
conditioning term (the spread of the inlier lines' directions: near-parallel inliers
locate a VP poorly). ``sigma_px`` comes from the inverse normal matrix of the fit, scaled
by the residuals; ``sigma_angle`` divides it by the distance ``sqrt(f^2 + rho^2)`` of the
VP from the camera centre in pixels. Deterministic: no random sampling, ties broken by
index.

Pixel coordinates, origin top-left, x right, y down, pixel centres at integers.

Options of vp_robust
--------------------
sigma_px, sigma_deg : float
    The noise of a line near its evidence (pixels) and of its angle (degrees). A line
    is an inlier of VP ``v`` when its residual ``|l . v| / sqrt(W^2 sigma_px^2 +
    |v - W p|^2 sigma_theta^2)`` is under ``chi``: within ``chi * sigma_px`` pixels of a
    nearby VP, within ``chi * sigma_deg`` degrees of a far one.
chi : float
    Inlier threshold on that residual.
forward_deg, forward_radius : float
    The forward region (see ``target``).
max_pair_lines : int
    Candidate pairs come from the ``max_pair_lines`` lines with the most votes (all
    lines still vote); 80 lines give 3160 pairs.
n_vps : int
    How many dominant VPs are extracted one after the other (3: a Manhattan world).
forward_share : float
    Without a Manhattan answer, a dominant VP in the forward region counts as forward
    only with at least this share of the best in-region support.
orth_deg : float
    With ``camera``: a weaker in-region VP still counts when its direction is within
    this many degrees of orthogonal to one of the two strongest VPs (0: off).
manhattan : bool
    With ``camera`` and ``target="forward"``: choose the forward VP from the best
    Manhattan triplet (see Notes).
min_scale : float
    Adaptive scale: the inlier band tightens to the inliers' own spread, but not below
    this fraction of the prior (``sigma_px``, ``sigma_deg``).
min_inliers : int
    Fewer inlier lines than this gives ``vp=None``.
max_iter : int
    Refinement iterations (it usually converges in 3 to 6).

References
----------
The thesis (``shared/seed/thesis.txt``), chapter 3 and Appendix B (``HoughDetect``,
``intersection_library``). Hartley and Zisserman, *Multiple View Geometry*, 2nd ed.,
sections 2.2 (homogeneous lines and points) and 4.4 (normalisation).
"""

from __future__ import annotations

import math
import numbers
import operator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ._checks import MAX_POINT_PX, check_choice, check_number

__all__ = [
    "VPEstimate",
    "vp_thesis",
    "vp_robust",
    "segments_to_lines",
]

#: Coordinates beyond this many pixels from the image centre are reported as "at infinity"
#: (``vp=None``, ``at_infinity=True``, the direction kept in ``vp_h``).
MAX_COORD = 1e7

#: Candidate scores within this relative distance of the best are tied; the lowest pair
#: index wins (the host's and the device's sums round differently, ~1e-16 relative).
TIE_REL = 1e-9

#: IRLS stops when the weighted normal matrix has rank one (its middle eigenvalue under this
#: share of the largest): the lines of non-zero weight are copies of one line, and the
#: smallest eigenvector, any point of that line, is not defined.
RANK_REL = 1e-12

#: Manhattan triplets (with ``camera``): besides the dominant VPs, this many of the
#: best-supported candidate intersections seed them, each at least ``SEED_SEP_DEG`` degrees
#: from every seed before it (:meth:`_RobustVP.triplet_seeds`); their second member comes
#: from the ``EXTRA_SEED_LINES`` strongest lines (the dominant VPs': from all pair lines).
#: 24 instead of 48 lines changed no answer on the renders, YUD or the flight poses measured
#: (docs/readme-manhattan.md) and saves a sixth of the step's time.
EXTRA_SEEDS = 8
SEED_SEP_DEG = 3.0
EXTRA_SEED_LINES = 24
#: Triplets scoring within this fraction of the best are a tie, broken by the most upright
#: vertical member (within ``UPRIGHT_DEG``; :func:`_break_tie`).
TRIPLET_TIE = 0.05
UPRIGHT_DEG = 2.0
#: A triplet whose vertical member is tilted more than this from the image's vertical gives
#: way to an upright one scoring within ``TILTED_MARGIN`` of it (an upright camera: a drone,
#: a robot, a hand-held one; YUD's photos: at most 17 degrees).
MAX_TILT_DEG = 30.0
TILTED_MARGIN = 0.2
#: A triplet's forward member derived by orthogonality gives way to a VP within ``SNAP_DEG``
#: degrees of it with ``SNAP_GAIN`` times its support (:meth:`_RobustVP.locate_forward`).
SNAP_DEG = 6.0
SNAP_GAIN = 1.25

@dataclass(frozen=True)
class VPEstimate:
    """A vanishing point estimate.

    Attributes
    ----------
    vp : (float, float) or None
        The VP in pixels, or None when there is none (too few lines, no consensus) or when it
        lies at infinity.
    vp_h : (3,) float64 array or None
        The VP in homogeneous pixel coordinates ``(X, Y, W)``, unit norm, ``W >= 0``; set
        also when the VP is at infinity (then ``W`` is about 0 and ``(X, Y)`` its direction).
    inliers : (N,) bool array
        Which input lines support the VP.
    confidence : float
        In [0, 1]: 0 means "do not trust this", 1 a well-supported, well-conditioned VP.
    sigma_px : float or None
        One-sigma uncertainty of the VP along its worst axis, in pixels (finite VPs only).
    sigma_angle : float or None
        The same as an angle in radians seen from the camera (needs ``camera``).
    at_infinity : bool
        True when the VP is at (or numerically beyond ``MAX_COORD`` towards) infinity.
    method : str
        ``"thesis"`` or ``"robust"``.
    """

    vp: tuple | None
    vp_h: np.ndarray | None
    inliers: np.ndarray
    confidence: float
    sigma_px: float | None = None
    sigma_angle: float | None = None
    at_infinity: bool = False
    method: str = "robust"
    info: dict = field(default_factory=dict, compare=False, repr=False)

    def __bool__(self) -> bool:  # `if est:` reads "a finite VP was found"
        return self.vp is not None


# ----------------------------------------------------------------------------- checks


def _as_rows(x: Any, name: str, width: tuple) -> np.ndarray:
    """(N, k) finite float64 with k in ``width``; None or empty gives (0, width[0])."""
    if x is None:
        return np.zeros((0, width[0]))
    if isinstance(x, (list, tuple)) and len(x) == 0:
        return np.zeros((0, width[0]))
    if not isinstance(x, (np.ndarray, list, tuple)):
        raise TypeError(f"`{name}` must be an (N, {' or '.join(map(str, width))}) array; got {type(x).__name__}")
    try:
        a = np.asarray(x)
    except ValueError:  # a ragged sequence
        raise ValueError(f"`{name}` must be an (N, {' or '.join(map(str, width))}) array; got a ragged sequence") \
            from None
    if a.dtype.kind not in "fiu":
        raise TypeError(f"`{name}` must be a real (N, {' or '.join(map(str, width))}) array; got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[1] == 1:  # OpenCV 4 HoughLinesP / LSD give (N, 1, 4)
        a = a[:, 0]
    if a.size == 0:
        return np.zeros((0, a.shape[-1] if a.ndim == 2 and a.shape[-1] in width else width[0]))
    if a.ndim != 2 or a.shape[1] not in width:
        raise ValueError(f"`{name}` must be an (N, {' or '.join(map(str, width))}) array; got shape {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError(f"`{name}` must hold finite values; got NaN or infinite values")
    return a


def _votes(votes: Any, n: int) -> np.ndarray:
    if votes is None:
        return np.ones(n)
    if not isinstance(votes, (np.ndarray, list, tuple)):
        raise TypeError(f"`votes` must be an (N,) array of non-negative numbers; got {type(votes).__name__}")
    try:
        v = np.asarray(votes)
    except ValueError:  # a ragged sequence
        raise TypeError("`votes` must be an (N,) array of non-negative numbers; got a ragged sequence") from None
    if v.dtype.kind not in "fiu":
        raise TypeError(f"`votes` must be an (N,) array of non-negative numbers; got dtype {v.dtype}")
    v = v.astype(np.float64).reshape(-1) if v.ndim <= 2 and v.size == n else v
    if v.shape != (n,):
        raise ValueError(f"`votes` must have one entry per line, shape ({n},); got shape {np.shape(votes)}")
    if not np.isfinite(v).all() or (v < 0).any():
        raise ValueError("`votes` must be finite and non-negative")
    return v


def _pos(value: Any, name: str) -> float:
    # (at most 1e6: noise or thresholds beyond it mean nothing and overflow once squared)
    return check_number(value, name, positive=True, hi=1e6)


def _camera_matrix(camera: Any) -> np.ndarray | None:
    """K (3x3) of a ``camera=`` argument, checked as :func:`vpaccel.detect` checks it."""
    if camera is None:
        return None
    from .camera import camera_matrix

    return camera_matrix(camera)


def _image_shape(shape: Any) -> tuple | None:
    if shape is None:
        return None
    try:
        h, w = int(shape[0]), int(shape[1])
    except Exception:
        raise TypeError(f"`image_shape` must be (height, width, ...); got {shape!r}") from None
    if h <= 0 or w <= 0:
        raise ValueError(f"`image_shape` must be positive (height, width); got {shape!r}")
    return h, w


def segments_to_lines(segments: Any) -> np.ndarray:
    """Segments ``(x1, y1, x2, y2)`` to unit-normal lines ``(a, b, c)``.

    Degenerate (zero-length) segments give rows of zeros.

    Examples
    --------
    >>> segments_to_lines([[0, 0, 10, 0]]).round(6).tolist()
    [[0.0, 1.0, 0.0]]
    """
    s = _as_rows(segments, "segments", (4,))
    if s.size and np.abs(s).max() > MAX_POINT_PX:  # (their cross products would overflow)
        raise ValueError(f"`segments` must be within {MAX_POINT_PX:g} px")
    p1 = np.column_stack([s[:, :2], np.ones(len(s))])
    p2 = np.column_stack([s[:, 2:], np.ones(len(s))])
    l = np.cross(p1, p2)
    n = np.hypot(l[:, 0], l[:, 1])
    ok = n > 1e-12
    out = np.zeros_like(l)
    out[ok] = l[ok] / n[ok, None]
    return out


def _unit_lines(lines: np.ndarray) -> tuple:
    """Lines scaled to ``a^2 + b^2 = 1``, rows of zeros where ``(a, b)`` is about 0 or the
    line lies over :data:`MAX_POINT_PX` from the origin (no image point is near it), and
    which rows are lines."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # (far and huge rows: handled below)
        n = np.hypot(lines[:, 0], lines[:, 1])
        ok = n > 1e-12
        out = lines / np.where(ok, n, 1.0)[:, None]
        huge = np.isinf(n)  # ((a, b) near 1e308: hypot overflows; such rows are scaled first)
        if huge.any():
            s = lines[huge] / np.abs(lines[huge, :2]).max(axis=1)[:, None]
            out[huge] = s / np.hypot(s[:, 0], s[:, 1])[:, None]
    ok &= np.abs(out[:, 2]) <= MAX_POINT_PX  # (NaN and inf fail too)
    if not ok.all():
        out[~ok] = 0.0
    return out, ok


def _to_pixel_point(v: np.ndarray) -> tuple:
    """(X, Y, W) homogeneous pixel point (an array, or a list of Python floats) -> ((x, y) or
    None, at_infinity)."""
    X, Y, W = v.tolist() if isinstance(v, np.ndarray) else v
    if abs(W) * MAX_COORD > math.hypot(X, Y):
        return (X / W, Y / W), False
    return None, True


def _pixels_of(v: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    """A normalised homogeneous point (Hartley's ``centre``, ``scale``) in homogeneous pixels,
    unit norm, ``W >= 0``."""
    (c0, c1), (x, y, w) = centre.tolist(), v.tolist()
    return _canon_sign(np.array([scale * x + c0 * w, scale * y + c1 * w, w]))


def _canon_sign(v: np.ndarray) -> np.ndarray:
    """Unit norm and W >= 0 (or the first non-zero entry positive when W == 0)."""
    x, y, w = v.tolist()  # Python floats: numpy's arithmetic, without its per-call overhead
    n = math.sqrt(x * x + y * y + w * w)  # (v @ v of three entries: in order)
    x, y, w = x / n, y / n, w / n
    for t in (w, x, y):
        if t != 0:
            return np.array([x, y, w] if t > 0 else [-x, -y, -w])
    return np.array([x, y, w])


# ----------------------------------------------------------------------------- thesis


def vp_thesis(
    lines_or_segments: Any,
    *,
    min_angle: float = 0.2,
    max_angle: float = 1.3,
    min_length: float = 20.0,
    arithmetic: str = "float",
) -> VPEstimate:
    """The thesis's vanishing-point rule, exactly.

    Parameters
    ----------
    lines_or_segments : (N, 4) segments ``(x1, y1, x2, y2)`` or (N, 3) lines ``(a, b, c)``
        In the order the line detector gave them (the rule intersects *consecutive* lines).
    min_angle, max_angle : float
        Radians; a line is kept when ``min_angle < |theta| < max_angle``. For segments
        ``theta = atan2(y2 - y1, x2 - x1)`` in the given endpoint order, as the thesis does
        (so the same line can pass or fail with its endpoints swapped); for lines, theta is
        the line's angle to the x axis in [-pi/2, pi/2].
    min_length : float
        Segments must be longer than this (the thesis's ``l_mag > 20``; at resolution factor
        r the thesis still uses 20). Ignored for lines.
    arithmetic : {"float", "python2"}
        ``"float"``: float64 throughout. ``"python2"``: the integer semantics of the thesis's
        Python 2 listing, for segments only: each kept segment is extended to
        ``x1 +- 1000`` with ``int()`` truncation, lines and intersections are integer cross
        products, the "slopes differ" test and the division by W are Python 2 integer (floor)
        divisions, and the medians are truncated with ``int()``.

    Returns
    -------
    VPEstimate
        ``vp`` is ``(median x, median y)`` of the kept intersections, or None when none is
        kept; ``inliers`` marks the lines that passed the angle filter; ``confidence`` is
        ``k / (k + 2)`` for k kept intersections (the thesis has no confidence; this is ours).

    Notes
    -----
    Pixel coordinates, origin top-left, x right, y down. Only x >= 0 and y >= 0 are
    required of an intersection, as in the thesis (not that it lies in the image).

    References
    ----------
    Thesis, chapter 3 and Appendix B, ``HoughDetect`` and ``intersection_library``.

    Examples
    --------
    >>> segs = [[0, 0, 100, 100], [200, 0, 100, 100], [0, 50, 100, 100]]
    >>> [round(t, 6) for t in vp_thesis(segs).vp]
    [100.0, 100.0]
    """
    a = _as_rows(lines_or_segments, "lines_or_segments", (4, 3))
    mode = check_choice(arithmetic, "arithmetic", ("float", "python2"))
    lo, hi = check_number(min_angle, "min_angle"), check_number(max_angle, "max_angle")
    min_length = check_number(min_length, "min_length")
    n = len(a)
    kept = np.zeros(n, dtype=bool)
    if n == 0:
        return VPEstimate(None, None, kept, 0.0, method="thesis")
    is_seg = a.shape[1] == 4
    if mode == "python2" and not is_seg:
        raise ValueError("`arithmetic='python2'` needs segments (N, 4): the thesis's integer "
                         "arithmetic starts from segment end points; got lines (N, 3)")

    kept = _thesis_kept(a, is_seg, lo, hi, float(min_length))
    idx = np.flatnonzero(kept)
    if mode == "python2":
        xs, ys = _thesis_py2_intersections(a[idx])
    else:
        xs, ys = _thesis_float_intersections(a[idx], is_seg)
    k = len(xs)
    if k == 0:
        return VPEstimate(None, None, kept, 0.0, method="thesis", info={"n_intersections": 0})
    mx, my = float(np.median(xs)), float(np.median(ys))
    if mode == "python2":
        mx, my = float(int(mx)), float(int(my))
    vh = _canon_sign(np.array([mx, my, 1.0]))
    return VPEstimate((mx, my), vh, kept, k / (k + 2.0), method="thesis",
                      info={"n_intersections": k})


def _thesis_kept(a: np.ndarray, is_seg: bool, lo: float, hi: float, min_length: float) -> np.ndarray:
    """The thesis's line filter: lo < |angle| < hi (and, for segments, longer than
    ``min_length`` and not vertical: it skips x1 == x2 before taking the slope)."""
    if is_seg:
        dx, dy = a[:, 2] - a[:, 0], a[:, 3] - a[:, 1]
        theta = np.arctan2(dy, dx)
        return (dx != 0) & (np.abs(theta) > lo) & (np.abs(theta) < hi) & (np.hypot(dx, dy) > min_length)
    l, ok = _unit_lines(a)
    # direction (b, -a) turned so that dx >= 0: theta in [-pi/2, pi/2]
    dxl, dyl = l[:, 1], -l[:, 0]
    flip = dxl < 0
    theta = np.arctan2(np.where(flip, -dyl, dyl), np.where(flip, -dxl, dxl))
    return ok & (np.abs(theta) > lo) & (np.abs(theta) < hi)


def _thesis_float_intersections(a: np.ndarray, is_seg: bool) -> tuple[list, list]:
    """Intersections of consecutive kept lines with x >= 0 and y >= 0 (float arithmetic)."""
    L = segments_to_lines(a) if is_seg else _unit_lines(a)[0]
    xs: list = []
    ys: list = []
    for j in range(len(L) - 1):
        v = np.cross(L[j], L[j + 1])
        # "slopes differ" is exactly "W != 0" in float arithmetic
        if v[2] == 0 or not np.isfinite(v).all():
            continue
        p, _ = _to_pixel_point(v)
        if p is not None and p[0] >= 0 and p[1] >= 0:
            xs.append(p[0])
            ys.append(p[1])
    return xs, ys


def _thesis_py2_intersections(segs: np.ndarray) -> tuple:
    """Python 2 integer semantics of ``intersection_library`` over kept segments."""
    pts = []
    for x1, y1, x2, y2 in segs.tolist():
        theta = math.atan2(y2 - y1, x2 - x1)
        m = math.tan(theta)
        c = y1 - m * x1
        x3 = int(1000 + x1)
        y3 = int(m * x3 + c)
        x4 = int(x1 - 1000)
        y4 = int(m * x4 + c)
        pts.append((x3, y3, x4, y4))
    lines = []
    for x3, y3, x4, y4 in pts:  # l = (x3, y3, 1) x (x4, y4, 1), integer
        lines.append((y3 - y4, x4 - x3, x3 * y4 - x4 * y3))
    xs, ys = [], []
    for r, l in zip(lines[:-1], lines[1:]):
        # slope = -(a / b) with Python 2 integer division (floor); b = x4 - x3 = -2000 != 0
        rs, ls = -(r[0] // r[1]), -(l[0] // l[1])
        X = r[1] * l[2] - r[2] * l[1]
        Y = r[2] * l[0] - r[0] * l[2]
        W = r[0] * l[1] - r[1] * l[0]
        if W != 0 and ls != rs:
            x, y = X // W, Y // W  # numpy int64 floor division in Python 2
            if x >= 0 and y >= 0:
                xs.append(x)
                ys.append(y)
    return xs, ys


# ----------------------------------------------------------------------------- robust


def vp_robust(lines: Any, votes: Any = None, *, camera: Any = None, image_shape: Any = None, points: Any = None,
              target: str = "auto", sigma_px: float = 1.5, sigma_deg: float = 0.5, chi: float = 3.0,
              forward_deg: float = 60.0, forward_radius: float = 1.5, max_pair_lines: int = 80, n_vps: int = 3,
              forward_share: float = 0.3, orth_deg: float = 3.0, manhattan: bool = True, min_scale: float = 0.1,
              min_inliers: int = 2, max_iter: int = 20) -> VPEstimate:
    """A robust, accurate vanishing point from lines (the default estimator).

    Parameters
    ----------
    lines : (N, 3) array
        Lines ``a x + b y + c = 0`` in pixels (normalised here to ``a^2 + b^2 = 1``).
    votes : (N,) array, optional
        Non-negative weights, e.g. Hough votes or support lengths; default all 1.
    camera : 3x3 K, or an object with ``K`` or ``fx, fy, cx, cy``, optional
        Intrinsics: the "forward" search region becomes a cone of ``forward_deg`` around the
        optical axis, and ``sigma_angle`` is reported.
    image_shape : (height, width), optional
        Sets the normalisation and, without ``camera``, the forward region: a disc of
        ``forward_radius`` half-diagonals around the image centre.
    points : (N, 2) array, optional
        A point on each line where its evidence lies (e.g. segment midpoints); angular
        residuals are measured from it. Default: the foot of the perpendicular from the
        image centre (or from the centre of the lines when no shape is given).
    target : {"auto", "forward", "dominant"}
        ``"forward"``: the best-supported VP in the forward region (the corridor's; no VP at
        infinity); ``"dominant"``: anywhere, infinity included; ``"auto"``: forward when
        ``camera`` or ``image_shape`` is given.
    sigma_px, sigma_deg, chi, forward_deg, forward_radius, max_pair_lines, n_vps, forward_share,
    orth_deg, manhattan, min_scale, min_inliers, max_iter
        The method's tuning: noise model and inlier threshold, forward region, candidate
        pairs, dominant VPs, Manhattan triplets, adaptive scale, refinement; each is
        described in this module's docstring, section "Options of vp_robust".

    Returns
    -------
    VPEstimate
        ``info`` holds the chosen candidate pair, its score, the inlier count, the adaptive
        scale and the dominant VPs found (homogeneous, with their support).

    Notes
    -----
    The method step by step: this module's docstring, "The robust estimator" (references
    there). Deterministic: ties broken by index. Pixels: origin top-left, x right, y down.

    Examples
    --------
    >>> import numpy as np
    >>> vp = np.array([320.0, 200.0])
    >>> ang = np.radians([20, 50, 130, 160, 75])
    >>> lines = np.column_stack([np.sin(ang), -np.cos(ang), -(np.sin(ang) * vp[0] - np.cos(ang) * vp[1])])
    >>> est = vp_robust(lines, image_shape=(480, 640))
    >>> bool(np.allclose(est.vp, vp)), bool(est.inliers.all())
    (True, True)
    """
    o = _robust_options(sigma_px, sigma_deg, chi, forward_deg, forward_radius, max_pair_lines, n_vps,
                        forward_share, orth_deg, manhattan, min_scale, min_inliers, max_iter)
    L0 = _as_rows(lines, "lines", (3,))
    n = len(L0)
    w_all = _votes(votes, n)
    K = _camera_matrix(camera)
    shape = _image_shape(image_shape)
    P = None if points is None else _as_rows(points, "points", (2,))
    if P is not None and len(P) != n:
        raise ValueError(f"`points` must have one row per line, shape ({n}, 2); got shape {P.shape}")
    if not isinstance(target, str) or target.lower() not in ("auto", "forward", "dominant"):
        raise ValueError(f"`target` must be one of 'auto', 'forward', 'dominant'; got {target!r}")
    target = target.lower()
    if target == "auto":
        target = "forward" if (K is not None or shape is not None) else "dominant"
    if target == "forward" and K is None and shape is None:
        raise ValueError("`target` 'forward' needs `camera` or `image_shape` (where is forward?)")
    L, ok = _unit_lines(L0)
    ok &= w_all > 0
    est = _RobustVP(L, ok, w_all, P, K, shape, target, o).estimate() if np.count_nonzero(ok) >= 2 else None
    if est is None:  # (an estimate at infinity is falsy but kept)
        return VPEstimate(None, None, np.zeros(n, dtype=bool), 0.0, method="robust")
    return est


class _Options(NamedTuple):
    """``vp_robust``'s options, checked (angles in radians, cosines where they are used)."""

    s_px: float
    s_th: float
    chi: float
    fwd_cos: float
    fwd_r: float
    max_pair_lines: int
    n_vps: int
    share: float
    orth_deg: float
    manhattan: bool
    min_scale: float
    min_inliers: int
    max_iter: int


#: Checked options by their values (a detector passes the same ones every frame); at most
#: ``_OPTIONS_KEEP`` kept.
_OPTIONS: dict = {}
_OPTIONS_KEEP = 64


def _robust_options(sigma_px, sigma_deg, chi, forward_deg, forward_radius, max_pair_lines, n_vps, forward_share,
                    orth_deg, manhattan, min_scale, min_inliers, max_iter) -> _Options:
    args = (sigma_px, sigma_deg, chi, forward_deg, forward_radius, max_pair_lines, n_vps, forward_share, orth_deg,
            manhattan, min_scale, min_inliers, max_iter)
    key = tuple((type(a), a) for a in args)  # (1, 1.0 and True are different options)
    try:
        return _OPTIONS[key]
    except (KeyError, TypeError):  # new, or unhashable (then refused by the checks, or kept unhashed)
        pass
    o = _check_options(*args)
    if len(_OPTIONS) < _OPTIONS_KEEP:
        try:
            _OPTIONS[key] = o
        except TypeError:
            pass
    return o


def _check_options(sigma_px, sigma_deg, chi, forward_deg, forward_radius, max_pair_lines, n_vps, forward_share,
                   orth_deg, manhattan, min_scale, min_inliers, max_iter) -> _Options:
    for name, value in (("max_pair_lines", max_pair_lines), ("min_inliers", min_inliers)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 2:
            raise ValueError(f"`{name}` must be an integer >= 2; got {value!r}")
    return _Options(_pos(sigma_px, "sigma_px"), math.radians(_pos(sigma_deg, "sigma_deg")), _pos(chi, "chi"),
                    math.cos(math.radians(_pos(forward_deg, "forward_deg"))), _pos(forward_radius, "forward_radius"),
                    int(max_pair_lines), max(1, int(n_vps)), forward_share, orth_deg, bool(manhattan), min_scale,
                    int(min_inliers), operator.index(max_iter))  # (the compiled loops need an integer)


_LOOPS = None


def _loops():
    """:mod:`vpaccel._vp_loops`, imported on first use (``import vpaccel`` loads no numba)."""
    global _LOOPS
    if _LOOPS is None:
        from . import _vp_loops

        _LOOPS = _vp_loops
    return _LOOPS


def _manhattan_loops():
    """:mod:`vpaccel._manhattan_loops` (the Manhattan step's loops), imported on first use."""
    from . import _manhattan_loops

    return _manhattan_loops


_NOT_FINITE = "vp_robust: the weighted normal matrix of the refinement is not finite"


class _Dominant(NamedTuple):
    """A VP found on the lines: normalised homogeneous ``v``, the candidate pair it came
    from, its consensus score and its inlier lines."""

    v: np.ndarray
    pair: int
    score: float
    inliers: np.ndarray


class _RobustVP:
    """One call of :func:`vp_robust`: the normalised lines, the candidates and the method's
    named steps (see its Notes). Deterministic: no sampling, ties broken by index."""

    def __init__(self, L, ok, w_all, P, K, shape, target: str, o: _Options):
        self.L, self.ok, self.K, self.shape, self.target, self.o = L, ok, K, shape, target, o
        self.n = n = len(L)
        self.centre, self.scale = self._normalisation(L, ok, K, shape)
        self.Ln = Ln = L.copy()
        Ln[:, 2] = (L[:, :2] @ self.centre + L[:, 2]) / self.scale
        # a point on each line where its evidence lies: given, or the foot of the perpendicular
        self.Pn = (P - self.centre) / self.scale if P is not None else -Ln[:, 2:3] * Ln[:, :2]
        wts = np.where(ok, w_all, 0.0)
        self.wts = wts / wts.max()
        # The residual of line k at candidate V is (l_k . V) / sqrt(var_k(V)) with
        # var_k = (W s_px)^2 + |(X, Y) - W p_k|^2 s_th^2, a quadratic form in V that is linear in
        # the per-line constants (1, p_x, p_y, |p|^2); the compiled loops of vpaccel._vp_loops
        # take the lines and B_k = (p_x, p_y, |p|^2)
        self.loops = _loops()
        self.s_th2 = o.s_th * o.s_th
        self.s_pxn2 = (o.s_px / self.scale) ** 2
        Pn = self.Pn
        self.B = np.column_stack([Pn[:, 0], Pn[:, 1], Pn[:, 0] ** 2 + Pn[:, 1] ** 2])
        self.c_tukey = o.chi * 4.685 / 3.0
        self.score_wts = None  # the candidates' scores under wts (candidates())

    @staticmethod
    def _normalisation(L, ok, K, shape) -> tuple[np.ndarray, float]:
        """Centre and scale of Hartley's conditioning: u = (p - centre) / scale."""
        if shape is not None:
            h, w = shape
            return np.array([(w - 1) / 2.0, (h - 1) / 2.0]), max(h, w) / 2.0
        if K is not None:
            return K[:2, 2].copy(), float(K[0, 0])
        feet = -L[ok, 2:3] * L[ok, :2]
        centre = np.median(feet, axis=0)
        return centre, max(1.0, float(np.median(np.hypot(*(feet - centre).T))))

    # -- residuals ------------------------------------------------------------------------

    def residuals(self, v: np.ndarray) -> np.ndarray:
        """(3,) unit candidate -> (N,) normalised residuals."""
        return self.loops.residuals(v, self.Ln, self.B, self.s_th2, self.s_pxn2)

    def kernel(self, V: np.ndarray) -> np.ndarray:
        """(M, 3) unit candidates -> (M, N) consensus kernel ``max(0, 1 - (r / chi)^2)``
        (a transposed view: the loops store it by line)."""
        return self.loops.kernel_t(np.ascontiguousarray(V.T), self.Ln, self.B, self.s_th2, self.s_pxn2,
                                   self.o.chi, np.zeros(self.n))[0].T

    def support(self, r: np.ndarray, w: np.ndarray) -> float:
        """Consensus of residuals ``r`` under line weights ``w``."""
        return self.loops.support(r, w, self.o.chi)

    # -- candidates -----------------------------------------------------------------------

    def candidates(self) -> bool:
        """All pairs of the strongest lines, their intersections (unit, W >= 0) and, when it
        fits in memory, their consensus kernel against every line; False without any."""
        ok, wts, Ln = self.ok, self.wts, self.Ln
        cand = np.flatnonzero(ok)
        if len(cand) > self.o.max_pair_lines:
            order = np.lexsort((cand, -wts[cand]))  # most votes first, ties by index
            cand = np.sort(cand[order[:self.o.max_pair_lines]])
        self.V, self.ii, self.jj = self.loops.pairs(Ln, cand)
        if len(self.V) == 0:
            return False
        self.VT = np.ascontiguousarray(self.V.T)
        self.cand_lines = cand
        self.inside = self.in_region(self.V) if self.target == "forward" else None
        # the kernel of every candidate against every line, (N, M), when it fits in memory: the
        # scores under each set of weights are then a weighted sum of its rows; those under
        # the lines' own weights (the first dominant VP's, the seeds', the region's) come with it
        self.rho_t = None
        if len(self.V) * self.n <= 4_000_000:
            self.rho_t, self.score_wts = self.loops.kernel_t(self.VT, Ln, self.B, self.s_th2, self.s_pxn2,
                                                             self.o.chi, wts)
        else:
            self.score_wts = self.candidate_scores(wts)
        return True

    def best_candidate(self, w: np.ndarray, allowed: np.ndarray | None) -> tuple:
        """Index and score of the best candidate under line weights ``w``: the first (lowest
        pair index) whose score is within ``TIE_REL`` of the best, so that candidates of
        equal support (duplicated or exactly concurrent lines) are told apart by index and
        not by the rounding of their sums, which differs between the host and the device."""
        everywhere = np.zeros(0, dtype=bool)
        return self.loops.best_index(self.candidate_scores(w), everywhere if allowed is None else allowed, TIE_REL)

    def refine(self, v: np.ndarray, w: np.ndarray, s: float = 1.0, tol: float = 1e-10) -> np.ndarray:
        """IRLS with Tukey weights (residuals in units of ``s`` times the prior noise);
        residual scales from the current estimate; stops when a step moves the unit vector
        less than ``tol``.

        Each step is the smallest eigenvector of the 3x3 weighted normal matrix
        ``sum_k omega_k / s_k^2 l_k l_k^T`` (the smallest right singular vector of the stacked
        rows ``sqrt(omega_k) l_k / s_k``)."""
        ks = s * s * self.c_tukey * self.c_tukey  # var / k2: the same eigenvectors, a scaled matrix
        # (tol 1e-10 on a unit vector: far below a millionth of a pixel)
        v, finite = self.loops.refine(np.asarray(v, np.float64), w, self.Ln, self.B, self.s_th2, self.s_pxn2, ks,
                                      self.o.max_iter, tol, RANK_REL)
        if not finite:
            raise np.linalg.LinAlgError(_NOT_FINITE)
        return v

    # -- geometry of the forward region -----------------------------------------------------

    def in_region(self, V: np.ndarray) -> np.ndarray:
        return _forward_mask(V, self.K, self.centre, self.scale, self.o.fwd_cos, self.o.fwd_r, self.shape)

    def forward_ok(self, v: np.ndarray) -> bool:
        return self.target != "forward" or _forward_point(v, self.K, self.centre, self.scale, self.o.fwd_cos,
                                                          self.o.fwd_r, self.shape)

    def to_dir(self, Vn: np.ndarray) -> np.ndarray:
        """Normalised homogeneous points (M, 3) -> unit camera directions (M, 3)."""
        return _directions(Vn, self.K, self.centre, self.scale)

    def from_dir(self, D: np.ndarray) -> np.ndarray:
        """Unit camera directions (M, 3) -> normalised homogeneous points (M, 3), W >= 0."""
        return _manhattan_loops().from_camera_dirs(np.ascontiguousarray(D, np.float64), self.K, self.centre,
                                                   self.scale)

    def to_pixels(self, v: np.ndarray) -> np.ndarray:
        return _pixels_of(v, self.centre, self.scale)

    # -- the steps --------------------------------------------------------------------------

    def dominant_vps(self) -> None:
        """The dominant VPs one after the other, each taking its inlier lines away: a
        corridor's forward VP competes with the vertical family and the lateral one."""
        # refined to 1e-7 (~1e-4 px near the image): these take lines away and seed the
        # choice; the chosen VP is refitted to 1e-10 in final_fit
        V, pair, score, inl, finite = self.loops.dominant(
            self._rho(), self.VT, self.wts, self.score_wts, self.Ln, self.B, self.s_th2, self.s_pxn2, self.o.chi,
            self.c_tukey * self.c_tukey, self.o.n_vps, self.o.max_iter, 1e-7, TIE_REL, RANK_REL)
        if not finite:
            raise np.linalg.LinAlgError(_NOT_FINITE)
        self.found: list[_Dominant] = [_Dominant(V[f], int(pair[f]), float(score[f]), inl[f])
                                       for f in range(len(V))]

    def triplet_seeds(self) -> list:
        """Seeds of the Manhattan triplets, ``(v, pair)``: the dominant VPs, then the
        best-supported candidate intersections (consensus over all lines), each at least
        ``SEED_SEP_DEG`` from every seed before it.

        The dominant VPs alone are not enough: each takes its inlier lines away, so a strong
        false crossing (a door frame's long vertical edge, often in several collinear
        pieces, across a floor boundary) can take the lines of the true forward VP, which is
        then no dominant VP and seeds no triplet.
        """
        seeds = [(f.v, int(f.pair)) for f in self.found]
        if EXTRA_SEEDS <= 0:
            return seeds
        cos_sep = math.cos(math.radians(SEED_SEP_DEG))
        dirs = self.to_dir(np.array([v for v, _ in seeds]).reshape(-1, 3))
        extra = _manhattan_loops().seed_indices(self.candidate_scores(self.wts), self.cand_dirs(), dirs, cos_sep,
                                                EXTRA_SEEDS)
        return seeds + [(self.V[k], int(k)) for k in extra]

    def candidate_scores(self, w: np.ndarray) -> np.ndarray:
        """Consensus of every candidate under line weights ``w``."""
        if w is self.wts and self.score_wts is not None:
            return self.score_wts
        return self.loops.candidate_scores(self._rho(), self.VT, w, self.Ln, self.B, self.s_th2, self.s_pxn2,
                                           self.o.chi)

    def _rho(self) -> np.ndarray:
        """The stored (N, M) kernel, or an empty one where none is stored (many lines)."""
        return self.rho_t if self.rho_t is not None else np.zeros((0, 0))

    def cand_dirs(self) -> np.ndarray:
        """Unit camera directions of the candidates (computed once)."""
        if getattr(self, "_cand_dirs", None) is None:
            self._cand_dirs = self.to_dir(self.V)
        return self._cand_dirs

    def manhattan_triplet(self):
        """The best Manhattan triplet, ``(pair, d1, d2, d3)``, seeded by :meth:`triplet_seeds`.

        For a seed direction d1 and each strong line k, d2 = d1 x n_k (orthogonal to d1, on
        line k's interpretation plane, n_k = K^T l_k) and d3 = d1 x d2; the triplet's score
        is the vote-weighted consensus of each line with the best of its three VPs. Of the
        seeds' best triplets, those within ``TRIPLET_TIE`` of the best score are a tie (few
        lines fit several triplets alike), broken by :func:`_break_tie`.
        """
        c, s = self.centre, self.scale
        G = np.linalg.solve(self.K, np.array([[s, 0.0, c[0]], [0.0, s, c[1]], [0.0, 0.0, 1.0]]))
        Nk = np.linalg.solve(G.T, self.Ln.T).T  # interpretation-plane normals, G^-T l
        nn = np.linalg.norm(Nk, axis=1, keepdims=True)
        Nk = Nk / np.where(nn > 0, nn, 1.0)  # (rows of zeros: no line)
        seeds = self.triplet_seeds()
        S = np.array([v for v, _ in seeds])  # all seeds' candidate triplets at once
        D1 = self.to_dir(S)
        Nc = Nk[self.cand_lines]
        strong = np.ones(len(Nc), dtype=bool)
        if EXTRA_SEED_LINES < len(Nc):  # the extra seeds' d2 on the strongest lines only
            wc = self.wts[self.cand_lines]
            strong[np.lexsort((np.arange(len(wc)), -wc))[EXTRA_SEED_LINES:]] = False
        si, k, score, tilt, D2, D3 = _manhattan_loops().triplets(
            D1, np.ascontiguousarray(Nc), strong, len(self.found), np.ascontiguousarray(self.kernel(S)), self.wts,
            self.Ln, self.B, self.s_th2, self.s_pxn2, self.o.chi, self.K, self.centre, self.scale, MAX_TILT_DEG)
        if len(si) == 0:
            return None
        best = [(float(score[i]), seeds[si[i]][1], D1[si[i]], D2[si[i], k[i]], D3[si[i], k[i]]) for i in range(len(si))]
        return _break_tie(best, TRIPLET_TIE, tilt)[1:]

    def manhattan_forward(self):
        """The forward member of the best Manhattan triplet (the member nearest the optical
        axis), located on its own lines (:meth:`locate_forward`; orthogonal to the other two
        members when it has too few)."""
        triplet = self.manhattan_triplet()
        if triplet is None:
            return None
        pair, d1, d2, d3 = triplet
        Vt = self.from_dir(np.vstack([d1, d2, d3]))
        rho = self.kernel(Vt)  # (3, N)
        label = np.where(rho.max(axis=0) > 0, np.argmax(rho, axis=0), -1)
        # which member is forward is decided on the orthogonal triplet itself: a member
        # refined on two or three stray lines could wander anywhere, the triplet cannot
        f = int(np.argmax(np.abs(np.array([d1[2], d2[2], d3[2]]))))
        need = max(3, self.o.min_inliers)

        def member(j):
            wj = np.where(label == j, self.wts, 0.0)
            vj = self.refine(Vt[j].copy(), wj) if np.count_nonzero(wj > 0) >= need else Vt[j]
            rj = self.residuals(vj)
            return [vj, self.ok & (label == j) & (np.abs(rj) < self.o.chi), self.support(rj, wj)]

        mf = member(f)
        if f != 0:  # derived from the seed by orthogonality, not from lines of its own
            mf = self.locate_forward((d1, d2, d3)[f], (label == f) | (label < 0), mf, need)
        if mf[1].sum() < need:
            # too little support of its own: the direction orthogonal to the other two
            # (only then are the other two members needed)
            a, b = [member(j) for j in range(3) if j != f]
            if a[1].sum() >= need and b[1].sum() >= need:
                da, db = self.to_dir(np.vstack([a[0], b[0]]))
                mf[0] = self.from_dir(np.cross(da, db)[None] / np.linalg.norm(np.cross(da, db)))[0]
        return _Dominant(mf[0], int(pair), mf[2], mf[1])

    def locate_forward(self, d: np.ndarray, free: np.ndarray, mf: list, need: int) -> list:
        """The forward VP near the triplet's forward direction ``d``, ``[v, inliers,
        support]``: the member ``mf`` (refined from ``d`` on its own lines), unless a dominant
        VP within ``SNAP_DEG`` of ``d``, refined on the lines ``free`` of the other two
        members, has ``SNAP_GAIN`` times its support on those lines; a member with fewer
        than ``need`` inliers gives way to any better-supported one of those or of the best
        candidate intersection within ``SNAP_DEG``.

        The triplet places a member it derived by orthogonality only as well as its seed
        allows: seeded by the vertical VP (short, nearly parallel lines at a small pitch:
        its tilt is barely measured) the forward member lies a few degrees off, where its
        own lines do not reach, and its refinement finds a local fit of a few stray lines;
        the corridor's boundary lines, a dominant VP of their own, locate it themselves. A
        member that fits nearly as well as such a VP is kept: it is the one orthogonal to
        the other two.
        """
        w = np.where(free, self.wts, 0.0)
        cos_snap = math.cos(math.radians(SNAP_DEG))
        best = [mf[0], mf[1], self.support(self.residuals(mf[0]), w)]
        bar = best[2] * (SNAP_GAIN if best[1].sum() >= need else 1.0)
        starts = [g.v for g in self.found if abs(float(self.to_dir(g.v[None])[0] @ d)) >= cos_snap]
        if best[1].sum() < need:  # (not otherwise: with many lines, a photo's clutter wins there)
            cone = np.abs(self.cand_dirs() @ d) >= cos_snap
            if self.inside is not None:
                cone &= self.inside
            if cone.any():
                idx = np.flatnonzero(cone)
                starts.append(self.V[int(idx[int(np.argmax(self.candidate_scores(w)[idx]))])])
        for v0 in starts:
            v = self.refine(v0.copy(), w)
            if abs(float(self.to_dir(v[None])[0] @ d)) < cos_snap or not self.forward_ok(v):
                continue
            r = self.residuals(v)
            inl = self.ok & free & (np.abs(r) < self.o.chi)
            sup = self.support(r, w)
            if inl.sum() >= min(need, max(2, self.o.min_inliers)) and sup > bar + 1e-12:
                best, bar = [v, inl, sup], sup
        return best

    def choose_forward(self):
        return _choose_forward(self.found, self.K, self.centre, self.scale, self.o.fwd_cos, self.o.fwd_r,
                               self.shape, self.o.share, self.o.orth_deg)

    def best_in_region(self):
        if not self.inside.any():
            return None
        k, sc = self.best_candidate(self.wts, self.inside)
        if k < 0 or sc <= 0:
            return None
        v = self.refine(self.V[k].copy(), self.wts)
        return _Dominant(v, k, sc, self.ok & (np.abs(self.residuals(v)) < self.o.chi))

    def final_fit(self, chosen: _Dominant) -> tuple[np.ndarray, np.ndarray, float]:
        """The chosen VP refitted on every line that no other dominant VP claimed (lines an
        earlier VP took may support this one too; lines nearer another VP would bias it),
        then the adaptive scale: when the inliers fit much tighter than the prior noise, the
        inlier band tightens to match (never below ``min_scale`` of the prior, never
        looser), so that a stray line passing a few pixels off does not pull a precise VP.
        Returns ``(v, fit weights, scale)``."""
        claimed = np.zeros(self.n, dtype=bool)
        for f in self.found:
            if f is not chosen:
                claimed |= f.inliers
        w_fit = np.where(claimed & ~chosen.inliers, 0.0, self.wts)
        v = chosen.v
        v_fit = self.refine(v, w_fit)
        if self.forward_ok(v_fit):
            v = v_fit
        s_fit, chi = 1.0, self.o.chi
        eligible = self.ok & (w_fit > 0)
        for _ in range(2):
            m, med = self.loops.band_median(self.residuals(v), eligible, chi * s_fit)
            if m < 4:
                break
            s_new = min(max(1.4826 * med, self.o.min_scale), 1.0)
            if s_new >= s_fit * 0.95:
                break
            v_new = self.refine(v, w_fit, s_new)
            if not self.forward_ok(v_new):
                break
            v, s_fit = v_new, s_new
        return v, w_fit, s_fit

    def confidence(self, inl: np.ndarray) -> tuple[float, float, float]:
        """``(confidence, vote share, direction spread)`` of an inlier set (see Notes)."""
        w_in, w_ok, a, b, d = self.loops.confidence_sums(self.L, self.wts, self.ok, inl)
        share = float(w_in / w_ok)
        support = 1.0 - math.exp(-(int(np.count_nonzero(inl)) - 2) / 2.0)
        ev = self.loops.eigvalsh2(a, b, d)
        spread = math.sqrt(max(ev[0], 0.0) / ev[1]) if ev[1] > 0 else 0.0
        cond = min(1.0, spread / math.sin(math.radians(5.0)))
        return min(max(share * support * cond, 0.0), 1.0), share, spread  # (np.clip's, without its overhead)

    def uncertainty(self, vp: tuple, inl: np.ndarray, r: np.ndarray, s_fit: float) -> tuple:
        """``(sigma_px, sigma_angle)`` from the inverse normal matrix, scaled by the residuals."""
        o, K = self.o, self.K
        x, y = vp
        a, b, d, rss = self.loops.uncertainty_sums(self.L, self.Pn, inl, r, x, y, self.centre, self.scale,
                                                   o.s_px ** 2, o.s_th)
        evh = self.loops.eigvalsh2(a, b, d)
        if evh[0] <= 0:
            return None, None
        s2 = max(s_fit ** 2, rss / max(1, int(np.count_nonzero(inl)) - 2))
        sig_px = float(math.sqrt(s2 / evh[0]))
        if K is None:
            return sig_px, None
        return sig_px, sig_px / math.hypot(K[0, 0], math.hypot(x - K[0, 2], y - K[1, 2]))

    def finish(self, chosen: _Dominant) -> VPEstimate | None:
        """The estimate from a chosen VP, or None when it does not hold up."""
        v, w_fit, s_fit = self.final_fit(chosen)
        r = self.residuals(v)
        inl = self.ok & (np.abs(r) < self.o.chi * s_fit)
        n_in = int(inl.sum())
        if n_in < self.o.min_inliers:
            return None
        vp_h = self.to_pixels(v)
        vp, at_inf = _to_pixel_point(vp_h)
        if self.target == "forward" and (vp is None or not self.forward_ok(v)):
            return None
        conf, share, spread = self.confidence(inl)
        sig_px, sig_ang = self.uncertainty(vp, inl, r, s_fit) if vp is not None else (None, None)
        others = [(self.to_pixels(f.v), f.score) for f in self.found]
        pair = (int(self.ii[chosen.pair]), int(self.jj[chosen.pair]))
        return VPEstimate(vp, vp_h, inl, conf, sig_px, sig_ang, at_inf, "robust",
                          info={"score": chosen.score, "pair": pair, "n_inliers": n_in, "share": share,
                                "spread": spread, "scale": s_fit, "dominant": others})

    def estimate(self) -> VPEstimate | None:
        """Candidates, dominant VPs, then the first strategy whose choice holds up."""
        if not self.candidates():
            return None
        self.dominant_vps()
        if self.target == "dominant":
            strategies = [lambda: self.found[0] if self.found else None]
        else:
            use_manhattan = self.K is not None and self.o.manhattan and self.found
            strategies = ([self.manhattan_forward] if use_manhattan else []) + [self.choose_forward,
                                                                                  self.best_in_region]
        for strategy in strategies:
            chosen = strategy()
            if chosen is not None:
                est = self.finish(chosen)
                if est is not None:
                    return est
        return None


def _tilts(D1: np.ndarray, D2: np.ndarray, D3: np.ndarray) -> np.ndarray:
    """Degrees from the camera's y axis of the vertical members of triplets ``(D1, D2, D3)``
    (arrays of unit directions that broadcast to ``(..., 3)``): of the two members other than
    the forward one (largest ``|z|``), the one of largest ``|y|``."""
    A = np.abs(np.stack(np.broadcast_arrays(D1, D2, D3), axis=-2))  # (..., member, xyz)
    Y = np.where(np.arange(3) == np.argmax(A[..., 2], axis=-1)[..., None], -1.0, A[..., 1])
    return np.degrees(np.arccos(np.minimum(1.0, Y.max(axis=-1))))


def _break_tie(triplets: list, tie: float, tilt: np.ndarray | None = None):
    """The most plausible of ``(score, pair, d1, d2, d3)`` triplets for an upright camera.

    A camera is held, or flown, nearly upright, while its heading against the corridor is
    free; a few lines often fit a triplet tilted by tens of degrees as well as the right
    one (a door frame's edge and a floor boundary explain each other's lines). So: when
    the best-scoring triplet's vertical member is tilted more than ``MAX_TILT_DEG``
    (:func:`_tilts`), the upright ones scoring within ``TILTED_MARGIN`` of it compete in
    its place; of the competitors within ``tie`` (a fraction) of their best score, those
    within ``UPRIGHT_DEG`` of the most upright one's tilt; of them, the best score (ties
    by order). ``tilt``: the triplets' :func:`_tilts`, where known.
    """
    score = np.array([t[0] for t in triplets])
    if tilt is None:
        tilt = _tilts(*(np.array([t[j] for t in triplets]) for j in (2, 3, 4)))
    pool = (tilt <= MAX_TILT_DEG) & (score >= (1.0 - TILTED_MARGIN) * score.max())
    if not pool.any():
        pool[:] = True
    pool &= score >= (1.0 - tie) * score[pool].max()
    pool &= tilt <= tilt[pool].min() + UPRIGHT_DEG
    return triplets[int(np.argmax(np.where(pool, score, -np.inf)))]


def _forward_point(v, K, centre, scale, fwd_cos, fwd_r, shape) -> bool:
    """Whether one normalised candidate ``v`` lies in the forward region (:func:`_forward_mask`)."""
    if K is not None:
        return bool(_forward_mask(v[None], K, centre, scale, fwd_cos, fwd_r, shape)[0])
    return _loops().point_in_disc(v, centre, scale, *_disc(shape, fwd_r))


def _directions(V, K, centre, scale) -> np.ndarray:
    """Unit camera directions (M, 3) of normalised homogeneous points ``V`` (M, 3)."""
    return _manhattan_loops().camera_dirs(np.ascontiguousarray(V, np.float64), K, centre, scale)


def _direction(v, K, centre, scale) -> np.ndarray:
    return _directions(v[None], K, centre, scale)[0]


def _choose_forward(found, K, centre, scale, fwd_cos, fwd_r, shape, share, orth_deg):
    """The forward VP among the dominant ones: inside the forward region, supported (a
    ``share`` of the best in-region support, or, with K, orthogonal within ``orth_deg`` to
    one of the two best-supported VPs: a Manhattan partner), nearest the optical axis."""
    ins = [f for f in found if _forward_point(f[0], K, centre, scale, fwd_cos, fwd_r, shape)]
    if not ins:
        return None
    top = max(f[2] for f in ins)
    keep = [f for f in ins if f[2] >= share * top]
    if K is not None and orth_deg > 0:
        strong = sorted(found, key=lambda f: -f[2])[:2]
        tol = math.sin(math.radians(orth_deg))
        for f in ins:
            if any(f is k for k in keep):
                continue
            d = _direction(f[0], K, centre, scale)
            if any(g is not f and abs(float(d @ _direction(g[0], K, centre, scale))) < tol for g in strong):
                keep.append(f)
    return min(keep, key=lambda f: (_axis_cost(f[0], K, centre, scale), f[1]))


def _axis_cost(v, K, centre, scale) -> float:
    """Angle to the optical axis (with K) or normalised distance to the centre of a VP."""
    if K is not None:
        return math.acos(min(1.0, abs(float(_direction(v, K, centre, scale)[2]))))
    X = scale * v[0] + centre[0] * v[2]
    Y = scale * v[1] + centre[1] * v[2]
    W = v[2]
    if abs(W) < 1e-15:
        return math.inf
    return math.hypot(X / W - centre[0], Y / W - centre[1]) / scale


def _forward_mask(V, K, centre, scale, fwd_cos, fwd_r, shape) -> np.ndarray:
    """Which normalised candidates lie in the forward region."""
    if K is not None:
        return _manhattan_loops().in_cone(np.ascontiguousarray(V, np.float64), K, centre, scale, fwd_cos)
    return _loops().in_disc(V, centre, scale, *_disc(shape, fwd_r))


def _disc(shape, fwd_r) -> tuple:
    """The forward region without a camera: its centre (the image's) and radius (``fwd_r``
    half-diagonals), pixels."""
    h, w = shape
    return ((w - 1) / 2.0, (h - 1) / 2.0), fwd_r * (0.5 * math.hypot(h, w))

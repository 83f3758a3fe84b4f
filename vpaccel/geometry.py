"""Corridor geometry from one frame: heading and pitch from the VP, offset and height from
the corridor's boundary lines.

A pure sideways translation does not move a vanishing point (it depends on the rotation
only), so the lateral offset cannot come from the VP. It comes from the four boundary lines
(floor-wall and ceiling-wall edges, all parallel to the corridor): once the VP fixes the
camera's rotation ``R`` relative to the corridor, each image line ``l`` back-projects to the
plane through the camera with world normal ``n = R^T K^T l``; that plane cuts the
corridor's cross-section (the plane ``X = const`` through the camera) along the direction
``u = (-n_z, n_y)``, and for a boundary edge at ``(Y_e, Z_e)`` that direction points from the
camera ``(y, z)`` to the edge: ``(Y_e - y) u_z - (Z_e - z) u_y = 0``. This is linear in
``y``, ``z`` and the corridor height ``H`` (``Z_e = H`` for the ceiling edges), in units of
the corridor width ``W`` (``Y_e = +-W / 2``): two edges on opposite walls fix ``y / W``, three
or four are solved by least squares. A known width gives metres, a known altitude or
ceiling height adds a constraint (one edge is then enough).

Which line is which edge: a candidate must pass through the VP; its cross-section direction
``u`` puts it in one of four quadrants (floor or ceiling, left or right wall). Parallel lines
of one quadrant (a skirting board's top edge, door bottoms and tops, floor seams, ceiling
lights) are told apart by a joint choice over the quadrants: every combination (a quadrant
may also be missing) is solved at once and scored by the length of its lines, the edges it
explains (floor edges more than ceiling edges), its misfit, a skirting-board rule and
whether the solution is a possible camera position (off the walls, above the floor, under
a ceiling of a corridor's height); a previous pose (``prior=``) adds continuity. See
:func:`_choose` for the score.

The thesis's own method (chapter 3) is here too, for comparison:
:func:`calibrate_vp_offset` fits pixels of VP displacement per metre of lateral offset
from a calibration sweep, and :class:`VPOffsetCalibration` applies it.

Frames and signs as :mod:`vpaccel.camera`: world X along the corridor, Y to the left, Z up;
``heading`` is the camera's yaw relative to the corridor axis (positive looking left, the VP
then lies right of the principal point), ``pitch`` positive nose down (the VP above it).

References
----------
Thesis, chapter 3 (the VP's displacement per centimetre of lateral motion) and chapter 5
(camera angles from the VP); Hartley and Zisserman, *Multiple View Geometry*, 8.6
(vanishing points and the back-projected plane of an image line, ``K^T l``).
"""

from __future__ import annotations

import itertools
import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import MAX_POINT_PX, MAX_SIGMA_PX, check_number, check_point, check_sigma, describe, real_array
from .camera import CAM_FROM_BODY, MAX_DISTORTION, Camera, Pose, camera_matrix
from .vp import MAX_COORD

__all__ = [
    "CorridorPose",
    "BoundaryLine",
    "VPOffsetCalibration",
    "corridor_pose",
    "classify_boundaries",
    "rotation_from_vp",
    "undistort_segments",
    "undistort_points",
    "calibrate_vp_offset",
    "QUADRANTS",
]

#: Quadrant names of the cross-section, in :data:`vpaccel.sim.LINE_NAMES` order.
QUADRANTS = ("floor_left", "floor_right", "ceiling_left", "ceiling_right")


@dataclass(frozen=True)
class CorridorPose:
    """The camera's pose relative to the corridor, from one frame.

    Attributes
    ----------
    heading, pitch : float
        Radians, the camera's yaw and pitch relative to the corridor axis (signs as
        ``vpaccel.Pose``: heading > 0 looks left, pitch > 0 looks down).
    offset_ratio : float or None
        Lateral offset from the centre line over the corridor width, positive to the left
        (0.5 is the left wall); None when the lines seen do not fix it.
    offset, height : float or None
        Metres (only with a known ``width``): the lateral offset and the camera's height
        above the floor.
    heading_std, pitch_std, offset_ratio_std, offset_std, height_std : float or None
        One-sigma uncertainties, same units.
    vp : (float, float)
        The VP used, ideal (undistorted) pixels.
    lines : dict
        The boundary lines used, ``{quadrant name: (3,) ideal image line}``.
    ceiling : float or None
        The corridor height the fit found (metres with ``width``, else in widths).
    residual : float or None
        RMS misfit of the edge equations (width units) when they are redundant.
    """

    heading: float
    pitch: float
    offset_ratio: float | None
    offset: float | None
    height: float | None
    heading_std: float
    pitch_std: float
    offset_ratio_std: float | None
    offset_std: float | None
    height_std: float | None
    vp: tuple
    lines: dict | None = None
    ceiling: float | None = None
    residual: float | None = None


@dataclass(frozen=True)
class BoundaryLine:
    """A candidate boundary edge: lines through the VP merged by their cross-section angle.

    ``beta`` is ``atan2(u_z, u_y)`` of the cross-section direction (radians), ``u`` its unit
    vector, ``line`` the ideal image line through the VP, ``length`` the summed segment
    length (px), ``sigma`` the standard deviation of ``beta`` (rad).
    """

    quadrant: str
    beta: float
    u: tuple
    line: np.ndarray
    length: float
    sigma: float


# ----------------------------------------------------------------------------- intrinsics


def _intrinsics(camera: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """(K, dist or None) from a Camera, a 3x3 K, or a (K, dist) pair."""
    if isinstance(camera, Camera):
        return camera.K, (camera.dist if camera.distorted else None)
    dist = None
    if isinstance(camera, tuple) and len(camera) == 2:
        camera, dist = camera
    K = camera_matrix(camera, "camera", required=True)
    return K, _distortion(dist, "camera")


def _distortion(dist: Any, name: str) -> np.ndarray | None:
    """OpenCV's distortion coefficients, checked; None for none (or all zero)."""
    if dist is None:
        return None
    d = real_array(dist, name, what="OpenCV's 4, 5, 8, 12 or 14 distortion coefficients").reshape(-1)
    if d.size not in (4, 5, 8, 12, 14):
        raise ValueError(f"`{name}` distortion must be OpenCV's 4, 5, 8, 12 or 14 coefficients; got {d.size}")
    if np.abs(d).max() > MAX_DISTORTION:
        raise ValueError(f"`{name}` distortion coefficients must be within +-{MAX_DISTORTION:g}; got {d.tolist()}")
    return d if d.any() else None


#: Pixels farther than this from the principal point are returned as they are by
#: :func:`undistort_points`: the distortion polynomial means nothing there (OpenCV's
#: iteration diverges to inf), and a VP that far is one near infinity either way.
FAR_PX = 1e8


def _beyond_radial(dist: np.ndarray) -> bool:
    """Whether OpenCV coefficients ``dist`` hold more than the radial k1, k2."""
    return bool(np.any(dist[2:]))


#: cv2.undistortPoints' stopping rule here: 200 iterations or a step under 1e-12 (normalised units).
_UNDISTORT_CRITERIA = (3, 200, 1e-12)  # (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, ...)


def undistort_points(points: Any, K: np.ndarray, dist: np.ndarray | None) -> np.ndarray:
    """Observed pixels (N, 2) to ideal pinhole pixels with OpenCV's full distortion model
    (points beyond :data:`FAR_PX` from the principal point unchanged)."""
    p = real_array(points, "points", what="(N, 2) pixels")
    if p.size % 2 or (p.ndim > 1 and p.shape[-1] != 2):
        raise ValueError(f"`points` must be (N, 2) pixels; got shape {p.shape}")
    p = p.reshape(-1, 2)
    K = camera_matrix(K, "K")
    dist = _distortion(dist, "dist")
    if dist is None or len(p) == 0 or K is None:
        return p.copy()
    if not _beyond_radial(dist):  # radial k1, k2 only: the Camera's inversion (one model, its fold check)
        cam = Camera(1, 1, K[0, 0], K[1, 1], K[0, 2], K[1, 2], float(dist[0]), float(dist[1]))
        return cam.undistort(p, iterations=100)
    import cv2

    out = p.copy()
    near = np.hypot(p[:, 0] - K[0, 2], p[:, 1] - K[1, 2]) <= FAR_PX
    if near.any():
        # to convergence: OpenCV's default of 5 iterations leaves corner pixels of an ordinary
        # lens (k1 = -0.3, k2 = 0.1, 300 px focal length) ~19 px off
        out[near] = cv2.undistortPoints(p[near].reshape(-1, 1, 2), K, dist, None, None, K, _UNDISTORT_CRITERIA
                                        ).reshape(-1, 2)
    return out


def undistort_segments(segments: Any, camera: Any) -> np.ndarray:
    """Segments (N, 4) of the observed image to ideal pixels (lines, not images, undistorted).

    A straight edge images as a curve under distortion; its segment's end points and middle
    are undistorted and the returned ends lie on the best line through the three.
    """
    K, dist = _intrinsics(camera)
    s = real_array(segments, "segments", what="(N, 4) segments x1, y1, x2, y2")
    if s.size % 4 or (s.ndim > 1 and s.shape[-1] != 4):
        raise ValueError(f"`segments` must be (N, 4) segments x1, y1, x2, y2; got shape {s.shape}")
    s = s.reshape(-1, 4)
    if dist is None or len(s) == 0:
        return s.copy()
    pts = np.concatenate([s[:, :2], 0.5 * (s[:, :2] + s[:, 2:]), s[:, 2:]])
    u = undistort_points(pts, K, dist).reshape(3, -1, 2)
    c = u.mean(axis=0)
    d = u[2] - u[0]
    d /= np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    t0 = ((u[0] - c) * d).sum(axis=1)
    t2 = ((u[2] - c) * d).sum(axis=1)
    return np.hstack([c + t0[:, None] * d, c + t2[:, None] * d])


# ----------------------------------------------------------------------------- rotation


def rotation_from_vp(vp: Any, K: np.ndarray, *, roll: float = 0.0) -> tuple[float, float, np.ndarray]:
    """Heading, pitch and the world-to-camera rotation that put the corridor's VP at ``vp``.

    Parameters
    ----------
    vp : (2,) ideal pixels
    K : (3, 3)
    roll : float
        The camera's roll (radians, from the IMU; a VP alone cannot tell it).

    Returns
    -------
    heading, pitch : float
    R : (3, 3) ndarray
        ``vpaccel.Pose(yaw=heading, pitch=pitch, roll=roll).R``; ``K R (1, 0, 0)`` is
        parallel to ``(vx, vy, 1)``.
    """
    vx, vy = check_point(vp, "vp")
    K = camera_matrix(K, "K", required=True)
    roll = check_number(roll, "roll")
    d = np.linalg.solve(K, np.array([vx, vy, 1.0]))
    d /= np.linalg.norm(d)
    cr, sr = math.cos(roll), math.sin(roll)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    b = rx @ (CAM_FROM_BODY.T @ d)  # (cos p cos h, -sin h, sin p cos h)
    heading = math.atan2(-b[1], math.hypot(b[0], b[2]))
    pitch = math.atan2(b[2], b[0])
    return heading, pitch, Pose(yaw=heading, pitch=pitch, roll=roll).R


# ----------------------------------------------------------------------------- classification


def _segments_of(detection: Any) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) segments and (N,) lengths of a Detection, segments array or (N, 3) lines."""
    seg = getattr(detection, "segments", None)
    if seg is not None:
        if not (hasattr(seg, "endpoints") and hasattr(seg, "lengths")):  # (a hand-built Detection)
            raise TypeError(f"`detection`'s `segments` must be None or a vpaccel Segments (endpoints, lengths); "
                            f"got {describe(seg)}")
        e = np.asarray(seg.endpoints, np.float64).reshape(-1, 4)
        return e, np.asarray(seg.lengths, np.float64).reshape(-1)
    if hasattr(detection, "lines") and hasattr(detection, "vp"):
        # a full-line preset (the thesis's): no extents, so heading and pitch only
        return np.zeros((0, 4)), np.zeros(0)
    lines = detection
    arr = np.asarray(lines, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 4:
        return arr, np.hypot(arr[:, 2] - arr[:, 0], arr[:, 3] - arr[:, 1])
    if arr.size == 0:
        return np.zeros((0, 4)), np.zeros(0)
    raise ValueError("`detection` must carry segments (a Detection of a segment preset, or (N, 4) end points); "
                     f"full lines give no extent to classify; got {type(detection).__name__} of shape {arr.shape}")


def classify_boundaries(segments: np.ndarray, lengths: np.ndarray, vp: tuple, K: np.ndarray, R: np.ndarray, *,
                        vp_sigma: float = 1.0, tol_deg: float = 1.5, merge_deg: float = 0.6,
                        sigma_px: float = 1.0) -> list[BoundaryLine]:
    """Segments that pass through the VP, merged by cross-section angle, with their quadrant.

    Parameters
    ----------
    segments : (N, 4) ideal pixels
    lengths : (N,)
    vp : (2,) ideal pixels
    K, R : intrinsics and world-to-camera rotation (:func:`rotation_from_vp`)
    vp_sigma : float
        The VP's uncertainty, px: widens the through-the-VP test.
    tol_deg : float
        How far (degrees, seen from the segment) a segment may point beside the VP.
    merge_deg : float
        Candidates closer than this in cross-section angle are one edge.
    sigma_px : float
        Position noise of a segment's points, px.

    Returns
    -------
    list of BoundaryLine, longest first.
    """
    segments, lengths, v, K, R = _boundary_args(segments, lengths, vp, K, R)
    vp_sigma = check_number(vp_sigma, "vp_sigma", lo=0.0, hi=1e6)
    tol_deg = check_number(tol_deg, "tol_deg", lo=0.0, hi=89.0)
    merge_deg = check_number(merge_deg, "merge_deg", lo=0.0, hi=180.0)
    sigma_px = check_number(sigma_px, "sigma_px", lo=0.0, hi=1e6)
    if len(segments) == 0:
        return []
    p1, p2 = segments[:, :2], segments[:, 2:]
    mid = 0.5 * (p1 + p2)
    d1, d2 = np.hypot(*(p1 - v).T), np.hypot(*(p2 - v).T)
    far = np.where((d1 >= d2)[:, None], p1, p2)
    dfar, dnear = np.maximum(d1, d2), np.minimum(d1, d2)
    dirs = (p2 - p1) / np.maximum(lengths, 1e-9)[:, None]
    to_vp = v - mid
    dmid = np.hypot(*to_vp.T)
    perp = np.abs(dirs[:, 0] * to_vp[:, 1] - dirs[:, 1] * to_vp[:, 0])  # VP's distance from the line
    # the VP's own uncertainty widens the test, by at most 2 px: an uncertain VP (a tracker
    # after frames without lines) would otherwise let every line near it in
    ok = (perp <= math.tan(math.radians(tol_deg)) * dmid + 2.0 * min(vp_sigma, 1.0)) & (dfar - dnear > 0.5 * lengths) & (dmid > 10.0)
    if not ok.any():
        return []
    far, dfar, L = far[ok], dfar[ok], lengths[ok]
    Kinv = np.linalg.inv(K)
    # the line re-anchored through the VP: the VP and the far end fix it best
    lines = np.cross(np.c_[far, np.ones(len(far))], np.array([v[0], v[1], 1.0]))
    lines /= np.hypot(lines[:, 0], lines[:, 1])[:, None]
    n_w = (lines @ K) @ R  # rows: (K^T l)^T R = (R^T K^T l)^T
    u = np.stack([-n_w[:, 2], n_w[:, 1]], axis=1)
    ray = (np.c_[far, np.ones(len(far))] @ Kinv.T) @ R  # rows: R^T K^-1 p
    flip = (u[:, 0] * ray[:, 1] + u[:, 1] * ray[:, 2]) < 0
    u[flip] *= -1
    u /= np.maximum(np.hypot(u[:, 0], u[:, 1]), 1e-15)[:, None]
    beta = np.arctan2(u[:, 1], u[:, 0])
    # beta's noise: the segment's points (sigma / sqrt(L)) over the lever from the VP,
    # mapped through d(beta)/d(image angle) measured by turning the line about the VP
    sig_img = np.hypot(sigma_px / np.sqrt(np.maximum(L, 1.0)) / dfar, vp_sigma / dfar)
    gain = _beta_gain(far, v, K, R, beta)
    sig_beta = np.maximum(np.abs(gain) * sig_img, 1e-6)
    return _merge(beta, u, lines, L, sig_beta, math.radians(merge_deg))


def _boundary_args(segments, lengths, vp, K, R) -> tuple:
    """:func:`classify_boundaries`' arrays, checked: finite, of matching lengths."""
    seg = real_array(segments, "segments", shape=((None, 4),))
    if seg.size and np.abs(seg).max() > MAX_POINT_PX:
        raise ValueError(f"`segments` must be within {MAX_POINT_PX:g} px")
    L = real_array(lengths, "lengths", shape=((len(seg),),), what=f"({len(seg)},) lengths, one per segment")
    if (L < 0).any():
        raise ValueError("`lengths` must be >= 0")
    K = camera_matrix(K, "K", required=True)
    R = real_array(R, "R", shape=((3, 3),))
    if np.abs(R).max() > 1.0 + 1e-6 or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):  # (entries of a rotation: <= 1)
        raise ValueError("`R` must be a rotation matrix (R R^T = I)")
    return seg, L, np.array(check_point(vp, "vp")), K, R


def _beta_gain(far: np.ndarray, v: np.ndarray, K: np.ndarray, R: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """d(beta) / d(image angle of the line about the VP), by a small turn of the far end."""
    eps = 1e-4
    r = far - v
    c, s = math.cos(eps), math.sin(eps)
    far2 = v + np.stack([c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1]], axis=1)
    l2 = np.cross(np.c_[far2, np.ones(len(far2))], np.array([v[0], v[1], 1.0]))
    n2 = (l2 @ K) @ R
    b2 = np.arctan2(n2[:, 1], -n2[:, 2])
    db = np.mod(b2 - beta + math.pi / 2, math.pi) - math.pi / 2
    return db / eps


def _merge(beta, u, lines, L, sig, merge) -> list[BoundaryLine]:
    order = np.argsort(-L)
    groups: list[list[int]] = []
    for i in order:
        for g in groups:
            if abs(beta[i] - beta[g[0]]) < merge:
                g.append(i)
                break
        else:
            groups.append([i])
    out = []
    for g in groups:
        g = np.asarray(g)
        w = L[g] / sig[g] ** 2
        b = float(np.sum(w * beta[g]) / np.sum(w))
        uu = (math.cos(b), math.sin(b))
        q = ("floor" if uu[1] < 0 else "ceiling") + ("_left" if uu[0] > 0 else "_right")
        s = float(1.0 / math.sqrt(np.sum(1.0 / sig[g] ** 2)))
        out.append(BoundaryLine(q, b, uu, lines[g[0]].copy(), float(L[g].sum()), s))
    return out


# ----------------------------------------------------------------------------- the solve

_EDGE_Y = {"floor_left": 0.5, "floor_right": -0.5, "ceiling_left": 0.5, "ceiling_right": -0.5}


@dataclass
class _Fit:
    params: np.ndarray  # (y, z, H) in widths (H NaN when not fitted)
    cov: np.ndarray
    identifiable: np.ndarray  # (3,) bool
    residual: float | None
    rms: float


def _solve(chosen: list[BoundaryLine], *, z_known=None, h_known=None, rho=None) -> _Fit | None:
    """Least squares of ``(Y_e - y) u_z - (Z_e - z) u_y = 0`` over the chosen edges.

    Unknowns (y, z, H) in corridor widths; each row is weighted by the distance it spans
    (``rho`` times the angle noise is its error in widths). Known z or H enter as rows.
    """
    rows, rhs, sig = [], [], []
    for e in chosen:
        uy, uz = e.u
        ceil = e.quadrant.startswith("ceiling")
        rows.append([-uz, uy, -uy if ceil else 0.0])
        rhs.append(-_EDGE_Y[e.quadrant] * uz)
        r = 1.0 if rho is None else rho.get(e.quadrant, 1.0)
        sig.append(max(r * e.sigma, 1e-6))
    for val, col in ((z_known, 1), (h_known, 2)):
        if val is not None:
            row = [0.0, 0.0, 0.0]
            row[col] = 1.0
            rows.append(row)
            rhs.append(val[0])
            sig.append(max(val[1], 1e-6))
    if not rows:
        return None
    A, b, s = np.array(rows), np.array(rhs), np.array(sig)
    Aw, bw = A / s[:, None], b / s
    _, S, Vt = np.linalg.svd(Aw, full_matrices=True)  # Vt (3, 3): its last rows span the null space
    rank = int(np.sum(S > 1e-9 * max(S[0], 1e-300)))
    if rank == 0:
        return None
    x = np.linalg.pinv(Aw, rcond=1e-9) @ bw  # the minimum-norm solution
    cov = np.linalg.pinv(Aw.T @ Aw, rcond=1e-12)
    null = Vt[rank:]
    ident = np.all(np.abs(null) < 1e-6, axis=0) if len(null) else np.ones(3, bool)
    res = Aw @ x - bw
    dof = len(b) - rank
    residual = float(np.sqrt(np.mean((A @ x - b) ** 2))) if dof > 0 else None
    return _Fit(x, cov, ident, residual, float(np.sum(res ** 2)))


def _rows(c: BoundaryLine) -> tuple[list, float]:
    """One edge's equation ``(Y_e - y) u_z - (Z_e - z) u_y = 0`` as a row over (y, z, H)."""
    uy, uz = c.u
    return [-uz, uy, -uy if c.quadrant.startswith("ceiling") else 0.0], -_EDGE_Y[c.quadrant] * uz


def _batch_solve(per: dict, combos: np.ndarray, z_known, h_known):
    """Weighted least squares of every combination at once (batched SVD, M x 6 x 3).

    Returns the solutions (M, 3), their identifiability (M, 3), chi-square (M,) and the
    number of edges (M,).
    """
    M = len(combos)
    A = np.zeros((M, 6, 3))
    B = np.zeros((M, 6))
    for k, q in enumerate(QUADRANTS):
        if not per[q]:
            continue
        rows = np.array([_rows(c)[0] for c in per[q]] + [[0.0, 0.0, 0.0]])
        rhs = np.array([_rows(c)[1] for c in per[q]] + [0.0])
        sig = np.array([max(c.sigma, 1e-6) for c in per[q]] + [1.0])
        idx = combos[:, k]  # -1 (no edge) picks the zero row
        A[:, k] = rows[idx] / sig[idx, None]
        B[:, k] = rhs[idx] / sig[idx]
    for k, (val, col) in enumerate(((z_known, 1), (h_known, 2))):
        if val is not None:
            A[:, 4 + k, col] = 1.0 / max(val[1], 1e-6)
            B[:, 4 + k] = val[0] / max(val[1], 1e-6)
    U, S, Vt = np.linalg.svd(A, full_matrices=True)
    big = S > 1e-9 * np.maximum(S[:, :1], 1e-300)
    Sinv = np.where(big, 1.0 / np.where(big, S, 1.0), 0.0)
    x = np.einsum("mji,mj->mi", Vt, Sinv * np.einsum("mji,mj->mi", U[:, :, :3], B))
    null = ~big  # rows of Vt beyond the rank span the null space
    ident = ~np.any(null[:, :, None] & (np.abs(Vt) > 1e-6), axis=1)
    res = np.einsum("mij,mj->mi", A, x) - B
    return x, ident, (res * res).sum(axis=1)


def _skirting_terms(per: dict, combos: np.ndarray, x: np.ndarray, band) -> tuple[np.ndarray, np.ndarray]:
    """Skirting boards, for every combination: (floor edges with a parallel line just below
    them, the length of the lines just above its floor edges).

    A skirting board's top edge and the floor edge under it both pass through the VP and
    fit the rectangle equally well (the floor seems raised by the board's height), so the
    geometry alone cannot tell them apart; of two wall lines a board's height (5-20 cm)
    apart, the lower is the floor's edge, and the board's top, often the stronger edge (dark
    against a light wall), is evidence for the edge under it. "Just above / below" is
    judged twice: in the combination's geometry (the other line's ray meets the wall's plane
    ``band`` widths above or below the floor), or, when that geometry is itself off, as a
    line within 5 degrees in the cross-section, farther from or nearer to straight down.
    """
    M = len(combos)
    below, above = np.zeros(M), np.zeros(M)
    for k, q in enumerate(QUADRANTS[:2]):
        cs = per[q]
        if len(cs) < 2:
            continue
        n = len(cs)
        down = np.array([abs(c.beta + math.pi / 2) for c in cs])
        tilt = down[None, :] - down[:, None]  # [c, o] > 0: o farther from straight down than c
        t_up = (tilt > 0) & (tilt < math.radians(5.0))
        t_dn = (tilt < 0) & (tilt > -math.radians(5.0))
        L = np.array([c.length for c in cs])
        u0 = np.array([c.u[0] for c in cs])
        slope = np.where(np.abs(u0) > 1e-9, np.array([c.u[1] for c in cs]) / np.where(np.abs(u0) > 1e-9, u0, 1.0), np.nan)
        sel = combos[:, k]
        has = sel >= 0
        ci = np.where(has, sel, 0)
        zh = x[:, 1:2] + (_EDGE_Y[q] - x[:, 0:1]) * slope[None, :]  # (M, n): where o meets c's wall
        with np.errstate(invalid="ignore"):
            b_up = (zh > band[0]) & (zh < band[1])
            b_dn = (zh > -band[1]) & (zh < -band[0])
        other = np.arange(n)[None, :] != ci[:, None]
        up = (b_up | t_up[ci]) & other & has[:, None]
        dn = (b_dn | t_dn[ci]) & ~up & other & has[:, None] & (L[None, :] >= 0.15 * L[ci][:, None])
        below += dn.any(axis=1)
        above += np.where(up, L[None, :], 0.0).max(axis=1)
    return below, above


def _choose(cands: list[BoundaryLine], *, z_known, h_known, prior, band, h_range, margin=0.0,
            max_per_quadrant: int = 4, misfit: float = 0.1, skirting: float = 0.5, per_line: float = 0.1):
    """The combination of at most one candidate per quadrant that scores best.

    Every combination (up to 5^4) is solved at once (:func:`_batch_solve`), those that put
    the camera outside the corridor (``margin`` widths off the walls), under the floor, over
    the ceiling or under a ceiling outside ``h_range`` are dropped, and the rest are scored:
    the share of the candidates' length it uses, plus ``per_line`` per edge (1.25 times that
    for a floor edge, 0.75 for a ceiling edge: ceilings carry lights, vents and T-bars
    parallel to the corridor that pose as their edges), minus ``misfit`` times the
    chi-square of its redundant equations, minus ``skirting`` per floor edge that has a
    parallel line just below it, plus the share of the skirting tops just above its floor
    edges (:func:`_skirting_terms`), minus ``misfit`` times the squared distance (capped at
    3), in standard deviations, of the offset from the ``prior`` one. Combinations of three
    edges fit exactly, so for them the evidence terms and the prior decide.
    """
    per = {q: [c for c in cands if c.quadrant == q][:max_per_quadrant] for q in QUADRANTS}
    combos = np.array(list(itertools.product(*[range(-1, len(per[q])) for q in QUADRANTS])))[1:]  # not "none at all"
    if len(combos) == 0:
        return None
    x, ident, chi2 = _batch_solve(per, combos, z_known, h_known)
    y, z, H = x.T
    ok = ident[:, 0] & (np.abs(y) < 0.5 - margin)
    ok &= ~ident[:, 1] | (z > 0)
    ok &= ~(ident[:, 1] & ident[:, 2]) | (H > z)
    ok &= ~ident[:, 2] | ((H > h_range[0]) & (H < h_range[1]))
    if not ok.any():
        return None
    total = sum(c.length for c in cands) or 1.0
    lengths = np.zeros(len(combos))
    n_floor = np.zeros(len(combos))
    n_all = np.zeros(len(combos))
    for k, q in enumerate(QUADRANTS):
        L = np.array([c.length for c in per[q]] + [0.0])
        lengths += L[combos[:, k]]
        present = combos[:, k] >= 0
        n_all += present
        if q.startswith("floor"):
            n_floor += present
    below, above = _skirting_terms(per, combos, x, band)
    # every edge explained is evidence beyond its length (a short true corner against a
    # long parallel distractor)
    score = ((lengths + above) / total + per_line * (1.25 * n_floor + 0.75 * (n_all - n_floor))
             - misfit * chi2 - skirting * below)
    if prior is not None:
        py, ps = prior
        # capped at 3 sigma: strong evidence in the frame may overrule a stale prior
        score -= misfit * np.minimum(((y - py) / ps) ** 2, 9.0)
    score = np.where(ok, score, -np.inf)
    best = combos[int(np.argmax(score))]
    chosen = [per[q][i] for q, i in zip(QUADRANTS, best) if i >= 0]
    fit = _solve(chosen, z_known=z_known, h_known=h_known)
    return None if fit is None else (chosen, fit)


def _vp_of(detection: Any, vp: Any, K: np.ndarray, dist) -> tuple | None:
    if vp is None:
        vp = getattr(detection, "vp", None)
        if vp is None:
            return None
    v = real_array(vp, "vp", shape=((2,),), finite=False, what="(vx, vy)")
    if not np.isfinite(v).all():
        return None
    v = undistort_points(v, K, dist)[0]
    if not np.isfinite(v).all():  # (beyond the lens's fold: no ideal point)
        return None
    return float(v[0]), float(v[1])


def _vp_covariance(detection: Any, vp_cov: Any) -> np.ndarray:
    if vp_cov is not None:
        c = real_array(vp_cov, "vp_cov", shape=((2, 2),), what="a finite (2, 2) covariance")
        if np.abs(c).max() > MAX_SIGMA_PX ** 2:
            raise ValueError(f"`vp_cov` must be within {MAX_SIGMA_PX ** 2:g} px^2; got {c.tolist()}")
        return 0.5 * (c + c.T)
    s = check_sigma(getattr(detection, "sigma_px", None), "detection` `sigma_px")
    s = 1.0 if s is None else max(s, 0.25)
    return np.eye(2) * s * s


def _angles_std(vp: tuple, K: np.ndarray, roll: float, cov: np.ndarray) -> tuple[float, float]:
    eps = 0.5
    J = np.zeros((2, 2))
    for k in range(2):
        a = list(vp)
        b = list(vp)
        a[k] += eps
        b[k] -= eps
        ha, pa, _ = rotation_from_vp(a, K, roll=roll)
        hb, pb, _ = rotation_from_vp(b, K, roll=roll)
        J[:, k] = [(ha - hb) / (2 * eps), (pa - pb) / (2 * eps)]
    C = J @ cov @ J.T
    return math.sqrt(max(C[0, 0], 0.0)), math.sqrt(max(C[1, 1], 0.0))


def corridor_pose(detection: Any, camera: Any, *, width: float | None = None, vp: Any = None, vp_cov: Any = None,
                  roll: float = 0.0, altitude: float | None = None, altitude_std: float = 0.05,
                  ceiling_height: float | None = None, prior: CorridorPose | None = None,
                  prior_std: float = 0.05, margin: float | None = None) -> CorridorPose | None:
    """Heading, pitch, lateral offset and height of the camera in a corridor, from one frame.

    Parameters
    ----------
    detection : Detection, or (N, 4) segments
        Observed pixels (lens-distorted where the camera is); the segments are undistorted
        here (lines, not images). A Detection's ``vp`` and ``sigma_px`` are used unless
        ``vp`` / ``vp_cov`` are given. A Detection of a full-line preset (``"thesis"``)
        has no segment extents: it gives heading and pitch, and no offset.
    camera : vpaccel.Camera, (3, 3) K, or (K, dist) with OpenCV distortion coefficients
        From a field of view: ``vpaccel.Camera.from_hfov(w, h, hfov_deg)``.
    width : float, optional
        Corridor width, metres: gives ``offset`` and ``height`` in metres.
    vp : (2,), optional
        The VP to use (a tracked one, :attr:`vpaccel.track.VPTracker.vp`), observed pixels.
    vp_cov : (2, 2), optional
        Its covariance (:attr:`~vpaccel.track.VPTracker.vp_cov`).
    roll : float
        The camera's roll from the IMU, radians (default level).
    altitude, altitude_std : float, optional
        A measured height above the floor (metres, needs ``width``), e.g. the ultrasonic
        altimeter, and its standard deviation: lets one boundary line fix the offset.
    ceiling_height : float, optional
        The corridor's height (metres, needs ``width``), when known.
    prior : CorridorPose, optional
        The previous frame's pose: among ambiguous line choices the one nearer to it wins.
    prior_std : float
        How far (in corridor widths) the offset may move between frames for ``prior``.
    margin : float, optional
        The camera keeps this far from the walls (metres with ``width``, else widths):
        solutions closer are not considered. Default 0.1 m (0.07 widths): a drone's camera
        sits at least half the drone's width from a wall, and a line pair that puts it
        nearer is a ceiling light or floor seam taken for an edge.

    Returns
    -------
    CorridorPose or None
        None when there is no finite VP (in front of the camera). ``offset_ratio`` and the
        metric fields are None when the boundary lines seen do not determine them.
    """
    K, dist = _intrinsics(camera)
    W = None if width is None else check_number(width, "width", positive=True)
    roll = check_number(roll, "roll")
    for name, val in (("altitude", altitude), ("ceiling_height", ceiling_height)):
        if val is not None and W is None:
            raise ValueError(f"`{name}` needs `width` (it is in metres)")
    v = _vp_of(detection, vp, K, dist)
    if v is None:
        return None
    cov = _vp_covariance(detection, vp_cov)
    heading, pitch, R = rotation_from_vp(v, K, roll=roll)
    h_std, p_std = _angles_std(v, K, roll, cov)
    segs, lengths = _segments_of(detection)
    segs = undistort_segments(segs, (K, dist))
    seen = np.isfinite(segs).all(axis=1)  # (segments beyond the lens's fold have no ideal line)
    segs, lengths = segs[seen], lengths[seen]
    vp_sigma = math.sqrt(max(np.linalg.eigvalsh(cov)[-1], 0.0))
    cands = classify_boundaries(segs, lengths, v, K, R, vp_sigma=vp_sigma)
    opts = _choice_options(W, altitude, altitude_std, ceiling_height, prior, prior_std, margin)
    z_known, h_known = opts["z_known"], opts["h_known"]
    best = _choose(cands, **opts)
    base = dict(heading=heading, pitch=pitch, heading_std=h_std, pitch_std=p_std, vp=v)
    if best is None:
        return CorridorPose(offset_ratio=None, offset=None, height=None, offset_ratio_std=None, offset_std=None,
                            height_std=None, **base)
    chosen, fit = best
    fit, cov_p = _with_vp_uncertainty(chosen, fit, segs, lengths, v, cov, K, roll, z_known, h_known)
    return _pose_of(chosen, fit, cov_p, W, base)


def _choice_options(W, altitude, altitude_std, ceiling_height, prior, prior_std, margin) -> dict:
    """The keyword arguments of :func:`_choose`, in corridor widths."""
    z_known = None if altitude is None else (check_number(altitude, "altitude") / W,
                                             check_number(altitude_std, "altitude_std", positive=True) / W)
    h_known = None if ceiling_height is None else (check_number(ceiling_height, "ceiling_height", positive=True) / W,
                                                   0.01 / W)
    pr = None
    if prior is not None and prior.offset_ratio is not None:
        pr = (prior.offset_ratio, check_number(prior_std, "prior_std", positive=True))
    band = (0.03 / W, 0.2 / W) if W is not None else (0.02, 0.13)  # skirting boards, in widths
    # corridors are 1.9 to 4.5 m high (or 0.8 to 3.5 widths when the width is not known): a
    # wider range lets ceiling lights (parallel lines inside the ceiling) pose as its edges
    h_range = (1.9 / W, 4.5 / W) if W is not None else (0.8, 3.5)
    if margin is None:
        m = 0.1 / W if W is not None else 0.07
    else:
        m = check_number(margin, "margin", lo=0.0) / (W if W is not None else 1.0)
    return dict(z_known=z_known, h_known=h_known, prior=pr, band=band, h_range=h_range, margin=m)


def _pose_of(chosen, fit, cov_p, W, base) -> CorridorPose:
    """The CorridorPose of a fit (widths) in metres when the width is known."""
    y, z, H = fit.params
    sy, sz, sH = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
    zi, Hi = bool(fit.identifiable[1]), bool(fit.identifiable[2])
    scale = W
    return CorridorPose(
        offset_ratio=float(y), offset=None if scale is None else float(y * scale),
        height=None if scale is None or not zi else float(z * scale),
        offset_ratio_std=float(sy), offset_std=None if scale is None else float(sy * scale),
        height_std=None if scale is None or not zi else float(sz * scale),
        lines={c.quadrant: c.line for c in chosen},
        ceiling=None if not Hi else float(H * (scale or 1.0)), residual=fit.residual, **base)


def _with_vp_uncertainty(chosen, fit, segs, lengths, v, cov, K, roll, z_known, h_known):
    """Scale the line-noise covariance by the distances, and add the VP's part by re-solving
    with the VP moved (the same edges, re-derived through the moved VP)."""
    y, z, H = fit.params
    rho = {}
    for c in chosen:
        zz = z if not c.quadrant.startswith("ceiling") else (H - z if np.isfinite(H) else 1.0)
        rho[c.quadrant] = math.hypot(0.5, abs(zz) if np.isfinite(zz) else 1.0)
    fit = _solve(chosen, z_known=z_known, h_known=h_known, rho=rho) or fit
    J = np.zeros((3, 2))
    eps = 0.5
    for k in range(2):
        out = []
        for sgn in (1.0, -1.0):
            vv = list(v)
            vv[k] += sgn * eps
            _, _, R2 = rotation_from_vp(vv, K, roll=roll)
            moved = _reclassify(chosen, segs, lengths, vv, K, R2)
            f2 = _solve(moved, z_known=z_known, h_known=h_known, rho=rho) if moved else None
            out.append(f2.params if f2 is not None else fit.params)
        J[:, k] = (np.nan_to_num(out[0]) - np.nan_to_num(out[1])) / (2 * eps)
    return fit, fit.cov + J @ cov @ J.T


def _reclassify(chosen, segs, lengths, vv, K, R2):
    """The chosen edges' cross-section directions seen through a moved VP."""
    out = []
    for c in chosen:
        # a point far along the chosen line stands for its segments
        a, b, cc = c.line
        d = np.array([b, -a])
        p = np.asarray(vv) + 200.0 * d
        ray = R2.T @ np.linalg.solve(K, np.array([p[0], p[1], 1.0]))
        ray_m = R2.T @ np.linalg.solve(K, np.array([vv[0] - 200.0 * d[0], vv[1] - 200.0 * d[1], 1.0]))
        # pick the side of the line on the edge's quadrant
        for r in (ray, ray_m):
            u = np.array([r[1], r[2]])
            if np.dot(u, c.u) > 0:
                break
        n = np.hypot(*u)
        if n == 0:
            continue
        u = u / n
        out.append(BoundaryLine(c.quadrant, math.atan2(u[1], u[0]), (float(u[0]), float(u[1])), c.line, c.length,
                                c.sigma))
    return out


# ----------------------------------------------------------------------------- the thesis's method


#: :func:`calibrate_vp_offset`'s range of offsets (metres) and their least span: a corridor
#: is metres wide, and a sweep of offsets closer than a micrometre calibrates nothing.
MAX_OFFSET_M = 1e4
MIN_OFFSET_SPAN_M = 1e-6


@dataclass(frozen=True)
class VPOffsetCalibration:
    """The thesis's offset from the VP (chapter 3): ``offset = (vx - vx0) / px_per_m``.

    Attributes
    ----------
    px_per_m : float
        VP displacement per metre of lateral camera motion (the thesis: 3 px per cm at
        1.2 Mpx, about 1 px per cm at 0.5 Mpx). Its sign carries the direction.
    vx0 : float
        The VP's x at the centre line, pixels.
    residual_std : float
        RMS misfit of the calibration, metres.
    n : int
        Calibration samples.
    """

    px_per_m: float
    vx0: float
    residual_std: float
    n: int

    def offset(self, vp: Any) -> float:
        """Lateral offset (metres, + left) of a VP ``(vx, vy)`` or of ``vx`` alone."""
        if isinstance(vp, numbers.Real) and not isinstance(vp, bool):
            vx = check_number(vp, "vp", lo=-MAX_POINT_PX, hi=MAX_POINT_PX)
        else:
            vx = check_point(vp, "vp")[0]
        if self.px_per_m == 0:
            raise ValueError("the calibration has px_per_m = 0 (the VP did not move): it cannot give an offset")
        return (vx - self.vx0) / self.px_per_m


def calibrate_vp_offset(vp_x: Any, offsets: Any) -> VPOffsetCalibration:
    """Fit the thesis's cm-per-pixel factor from a calibration sweep.

    Parameters
    ----------
    vp_x : (N,) float
        The measured (or tracked) VP's x at each calibration position, pixels.
    offsets : (N,) float
        The known lateral offsets there, metres (+ left).

    Returns
    -------
    VPOffsetCalibration
        Least squares of ``vx = vx0 + px_per_m * offset``.

    Notes
    -----
    The thesis moved the camera sideways by known distances and read the VP's shift. A pure
    translation does not move a true vanishing point, so what this calibrates is whatever
    the measured VP does with the offset (line-selection bias, small rotations); on an ideal
    sweep ``px_per_m`` is about 0 and the factor is meaningless (``offset`` then raises).
    A VP that moves by less than rounding over the sweep (a constant ``vp_x``) gives
    ``px_per_m = 0`` exactly, and then ``residual_std`` is the RMS of the offsets about
    their mean (a calibration that cannot tell them apart misses each by that much).
    Pairs with a NaN or infinite value are left out; the finite ones must lie within
    ``+-MAX_COORD`` px (:data:`vpaccel.vp.MAX_COORD`: a VP beyond is at infinity) and
    ``+-MAX_OFFSET_M`` metres, and the offsets must span at least ``MIN_OFFSET_SPAN_M``.
    """
    x = real_array(vp_x, "vp_x", finite=False).reshape(-1)
    o = real_array(offsets, "offsets", finite=False).reshape(-1)
    if x.shape != o.shape or len(x) < 2:
        raise ValueError(f"`vp_x` and `offsets` must be two equal-length sequences of >= 2 values; got {x.shape} "
                         f"and {o.shape}")
    ok = np.isfinite(x) & np.isfinite(o)
    x, o = x[ok], o[ok]
    for name, v, lim, unit in (("vp_x", x, MAX_COORD, "px"), ("offsets", o, MAX_OFFSET_M, "m")):
        if v.size and np.max(np.abs(v)) > lim:  # (their products would overflow: residual_std = inf)
            raise ValueError(f"`{name}` must lie within +-{lim:g} {unit}; got {float(np.max(np.abs(v))):g}")
    if len(x) < 2 or np.ptp(o) < MIN_OFFSET_SPAN_M:
        raise ValueError(f"`offsets` must hold at least two finite values (with finite `vp_x`) at least "
                         f"{MIN_OFFSET_SPAN_M:g} m apart; got {len(x)} spanning {np.ptp(o) if len(x) else 0.0:g} m")
    A = np.c_[np.ones(len(o)), o]
    (vx0, k), *_ = np.linalg.lstsq(A, x, rcond=None)
    if abs(k) * np.ptp(o) <= 1e-9 * max(1.0, float(np.max(np.abs(x)))):  # the VP did not move
        return VPOffsetCalibration(0.0, float(np.mean(x)), float(np.sqrt(np.mean((o - o.mean()) ** 2))), len(x))
    res = x - A @ np.array([vx0, k])
    rs = float(np.sqrt(np.mean(res ** 2)) / abs(k))
    return VPOffsetCalibration(float(k), float(vx0), rs, len(x))

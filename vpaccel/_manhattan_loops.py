"""Compiled loops of :func:`vpaccel.vp.vp_robust` with a camera (numba): the camera
directions of normalised points and back, the forward cone, and the Manhattan step's
triplets: their seeds, and every seed's candidate triplets scored against every line with
the tilt of their vertical member, without the (seeds x lines x lines) arrays that numpy
needed.

Imported with :mod:`vpaccel._vp_loops` on first use. ``K`` is a calibration matrix as
:func:`vpaccel.camera.camera_matrix` gives it (upper triangular, last row ``(0, 0, 1)``):
``K^-1`` is applied by back substitution. The arithmetic is numpy's of the code these
loops replaced, in the order written, except for the steps numpy handed to LAPACK and BLAS
(the solve with K, the products ``K d`` and ``D d``) and the sums that its ``sum`` blocked
(a triplet's score over the lines): those run in order here, without fused multiply-adds,
and differ from numpy's in the last bits (about 1e-16 relative). The decisions (a seed's
separation, a line's use, the best triplet) are the same but where two values tie within
those bits; a VP refined from a member that moved by a last bit stops within the
refinement's tolerance (1e-10 on the unit vector) of where it stopped before: up to ~1e-8
px near the image (a hostile run of 5,540 detections with odd cameras and poses: 16 beyond
1e-9 px, the largest 1e-7; README, speed section, "With a camera").
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from ._vp_loops import _variance_form

__all__ = ["camera_dirs", "from_camera_dirs", "in_cone", "seed_indices", "triplets"]


@njit(error_model="numpy")
def _dir_of(v0, v1, v2, K, c0, c1, scale):
    """The unit camera direction ``K^-1 p`` of the normalised point ``v`` (pixels ``p = (s X
    + c_x W, s Y + c_y W, W)``)."""
    z = v2
    y = ((scale * v1 + c1 * v2) - K[1, 2] * z) / K[1, 1]
    x = ((scale * v0 + c0 * v2) - K[0, 2] * z - K[0, 1] * y) / K[0, 0]
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n


@njit(error_model="numpy")
def _point_of(d0, d1, d2, K, c0, c1, scale):
    """The normalised homogeneous point (unit, W >= 0) of the camera direction ``d``."""
    X = K[0, 0] * d0 + K[0, 1] * d1 + K[0, 2] * d2
    Y = K[1, 1] * d1 + K[1, 2] * d2
    W = d2
    a, b = (X - c0 * W) / scale, (Y - c1 * W) / scale
    n = math.sqrt(a * a + b * b + W * W)
    sign = -1.0 if W / n < 0.0 else 1.0
    return sign * (a / n), sign * (b / n), sign * (W / n)


@njit(error_model="numpy")
def _map_rows(X, K, centre, scale, to_dirs):
    """:func:`_dir_of` (``to_dirs``) or :func:`_point_of` of every row of the (M, 3) ``X``."""
    out = np.empty((X.shape[0], 3))
    for q in range(X.shape[0]):
        if to_dirs:
            out[q, 0], out[q, 1], out[q, 2] = _dir_of(X[q, 0], X[q, 1], X[q, 2], K, centre[0], centre[1], scale)
        else:
            out[q, 0], out[q, 1], out[q, 2] = _point_of(X[q, 0], X[q, 1], X[q, 2], K, centre[0], centre[1], scale)
    return out


@njit(error_model="numpy")
def camera_dirs(V, K, centre, scale):
    """(M, 3) unit camera directions of the (M, 3) normalised homogeneous points ``V``."""
    return _map_rows(V, K, centre, scale, True)


@njit(error_model="numpy")
def in_cone(V, K, centre, scale, cos_min):
    """Which of the (M, 3) normalised points ``V`` have a camera direction within
    ``acos(cos_min)`` of the optical axis (``|z|`` of the unit direction ``>= cos_min``)."""
    out = np.empty(V.shape[0], np.bool_)
    for q in range(V.shape[0]):
        out[q] = abs(_dir_of(V[q, 0], V[q, 1], V[q, 2], K, centre[0], centre[1], scale)[2]) >= cos_min
    return out


@njit(error_model="numpy")
def from_camera_dirs(D, K, centre, scale):
    """(M, 3) normalised homogeneous points (unit, W >= 0) of the (M, 3) directions ``D``."""
    return _map_rows(D, K, centre, scale, False)


@njit(error_model="numpy")
def _separate(alive, D, d0, d1, d2, cos_sep):
    for q in range(D.shape[0]):
        if alive[q] and not abs(D[q, 0] * d0 + D[q, 1] * d1 + D[q, 2] * d2) < cos_sep:
            alive[q] = False


@njit(error_model="numpy")
def seed_indices(score, D, seed_dirs, cos_sep, extra):
    """The candidates that seed triplets besides the dominant VPs (directions ``seed_dirs``):
    up to ``extra`` of the best-scoring (the first of equal scores), each at least
    ``acos(cos_sep)`` from every seed before it (``D``: the candidates' directions)."""
    alive = score > 0.0
    for s in range(seed_dirs.shape[0]):
        _separate(alive, D, seed_dirs[s, 0], seed_dirs[s, 1], seed_dirs[s, 2], cos_sep)
    out = np.empty(extra, np.int64)
    n = 0
    for _ in range(extra):
        k = -1
        for q in range(score.shape[0]):
            if alive[q] and (k < 0 or score[q] > score[k]):
                k = q
        if k < 0:
            break
        out[n] = k
        n += 1
        _separate(alive, D, D[k, 0], D[k, 1], D[k, 2], cos_sep)
    return out[:n]


@njit(error_model="numpy")
def _tilt(a0, a1, a2):
    """Degrees from the camera's y axis of a triplet's vertical member (members ``a0..a2``:
    unit directions): of the two that are not forward (the first of largest ``|z|``), the
    one of largest ``|y|``."""
    f = 0
    if abs(a1[2]) > abs(a0[2]):
        f = 1
    if abs(a2[2]) > max(abs(a0[2]), abs(a1[2])):
        f = 2
    y = -1.0
    if f != 0:
        y = max(y, abs(a0[1]))
    if f != 1:
        y = max(y, abs(a1[1]))
    if f != 2:
        y = max(y, abs(a2[1]))
    return math.degrees(math.acos(min(1.0, y)))


@njit(error_model="numpy")
def _kernel_at(v, q, Ln, B, chi2, j):
    """Line ``j``'s consensus kernel at ``v`` (``q``: its variance form), as ``kernel_t``."""
    num = v[0] * Ln[j, 0] + v[1] * Ln[j, 1] + v[2] * Ln[j, 2]
    t = 1.0 - (num * num) / ((q[0] + q[1] * B[j, 0] + q[2] * B[j, 1] + q[3] * B[j, 2]) * chi2)
    return t if t > 0.0 else 0.0


@njit(error_model="numpy")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(error_model="numpy")
def triplets(D1, Nc, strong, n_found, rho1, wts, Ln, B, s_th2, s_pxn2, chi, K, centre, scale, max_tilt):
    """Every seed's candidate triplets: for seed direction ``D1[s]`` and pair line k
    (normal ``Nc[k]``; the dominant VPs' seeds, the first ``n_found``, use every line, the
    others only the ``strong`` ones), ``d2 = d1 x n_k`` (made unit; none where ``|d1 x
    n_k| <= 1e-6``) and ``d3 = d1 x d2``, scored by ``sum_j w_j max(rho_j(d1), rho_j(d2),
    rho_j(d3))`` (``rho1``: the seeds' kernel, (S, N)). Of each seed its best triplet and,
    where that one's vertical member is tilted more than ``max_tilt`` degrees, its best
    upright one. Returns ``(seed, line, score, tilt)`` of those, and ``(D2, D3)``."""
    S, M, n = D1.shape[0], Nc.shape[0], Ln.shape[0]
    chi2 = chi * chi
    D2 = np.zeros((S, M, 3))
    D3 = np.zeros((S, M, 3))
    out_s, out_k = np.empty(2 * S, np.int64), np.empty(2 * S, np.int64)
    out_score, out_tilt = np.empty(2 * S), np.empty(2 * S)
    score = np.empty(M)
    tilt = np.empty(M)
    used = np.zeros(M, np.bool_)
    m = 0
    for s in range(S):
        d1 = (D1[s, 0], D1[s, 1], D1[s, 2])
        for k in range(M):
            c0, c1, c2 = _cross(d1[0], d1[1], d1[2], Nc[k, 0], Nc[k, 1], Nc[k, 2])
            n2 = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            used[k] = n2 > 1e-6 and (s < n_found or strong[k])
            score[k] = -1.0
            if not used[k]:
                continue
            d2 = (c0 / n2, c1 / n2, c2 / n2)
            d3 = _cross(d1[0], d1[1], d1[2], d2[0], d2[1], d2[2])
            for i in range(3):
                D2[s, k, i], D3[s, k, i] = d2[i], d3[i]
            v2 = _point_of(d2[0], d2[1], d2[2], K, centre[0], centre[1], scale)
            v3 = _point_of(d3[0], d3[1], d3[2], K, centre[0], centre[1], scale)
            q2 = _variance_form(v2[0], v2[1], v2[2], s_th2, s_pxn2, 1.0)
            q3 = _variance_form(v3[0], v3[1], v3[2], s_th2, s_pxn2, 1.0)
            acc = 0.0
            for j in range(n):
                best = max(max(_kernel_at(v2, q2, Ln, B, chi2, j), _kernel_at(v3, q3, Ln, B, chi2, j)), rho1[s, j])
                acc += best * wts[j]
            score[k] = acc
            tilt[k] = _tilt(d1, d2, d3)
        top = up = -1
        for k in range(M):
            if used[k]:
                if top < 0 or score[k] > score[top]:
                    top = k
                if tilt[k] <= max_tilt and (up < 0 or score[k] > score[up]):
                    up = k
        if top < 0:
            continue
        out_s[m], out_k[m], out_score[m], out_tilt[m] = s, top, score[top], tilt[top]
        m += 1
        if tilt[top] > max_tilt and up >= 0:  # (a tilted best may give way to an upright one)
            out_s[m], out_k[m], out_score[m], out_tilt[m] = s, up, score[up], tilt[up]
            m += 1
    return out_s[:m], out_k[:m], out_score[:m], out_tilt[:m], D2, D3

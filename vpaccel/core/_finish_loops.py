"""Compiled loops of the segments' host finishing step (numba, see :mod:`vpaccel._jit`): the
fits of the runs and the de-duplication, one segment (pair) at a time, with the float64
operations of ``kernels/segments.py`` in their order.

Imported by :func:`vpaccel.core.segments._fit_runs` and :func:`vpaccel.core.segments._dedupe`
on their first call (never by ``import vpaccel``).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = ["fit_runs", "dedupe_keep"]


@njit
def _fmax(a, b):
    """``np.maximum`` of two numbers (no NaN): ``a`` where ``a >= b`` (so signed zeros
    come out as numpy gives them)."""
    return a if a >= b else b


@njit
def _fmin(a, b):
    """``np.minimum`` of two numbers (no NaN)."""
    return a if a <= b else b


@njit
def fit_direction(sxx, sxy, syy):
    """(cos a, sin a) of the covariance's major axis, ``tan 2a = 2 sxy / (sxx - syy)``, up
    to sign, without trigonometry: the half angle of ``(d, e)`` is the angle of ``(r + d,
    e)``, or of ``(e, r - d)`` when ``d < 0`` (no cancellation either way); ``(1, 0)`` for
    an isotropic spread (``kernels/segments.py``'s ``fit_direction``)."""
    d = sxx - syy
    e = 2.0 * sxy
    r = math.sqrt(d * d + e * e)
    u, v = (r + d, e) if d >= 0.0 else (e, r - d)
    n = math.sqrt(u * u + v * v)
    if n > 0.0:
        return u / n, v / n
    return 1.0, 0.0


@njit
def canonical(a, b, c):
    """``vpaccel.core.hough._canonical(hypot=False)`` of one line: ``a^2 + b^2 = 1`` with
    ``b > 0`` (or ``b = 0 < a``), no negative zeros."""
    norm = math.sqrt(a * a + b * b)
    if not math.isfinite(norm) or norm < 1e-150:  # over- or underflow of the squares
        norm = math.hypot(a, b)
    if not norm > 0:
        norm = 1.0
    a, b, c = a / norm, b / norm, c / norm
    if b < 0 or (b == 0 and a < 0):
        a, b, c = a * -1.0, b * -1.0, c * -1.0
    return a + 0.0, b + 0.0, c + 0.0


@njit
def fit_runs(mom, runs, nruns, abc, t0, bin_px, min_support, q, ox, oy):
    """The segments of the runs with ``min_support`` weight and two points: each run's
    total least-squares line from its moments (``q`` steps per pixel about ``(ox,
    oy)``), its endpoints (the outer edges of its first and last bins on the candidate
    line, projected on the fit), length and weighted RMS residual. Returns lines (n, 3),
    endpoints (n, 4), lengths, counts, weights, residuals and parents, in run order."""
    L, R = runs.shape[0], runs.shape[1]
    rows = np.empty(L * R, np.int64)
    n = 0
    for li in range(L):
        for s in range(min(nruns[li], R)):
            row = li * R + s
            if mom[row, 1] >= min_support and mom[row, 0] >= 2:
                rows[n] = row
                n += 1
    lines, ends, lengths = np.empty((n, 3)), np.empty((n, 4)), np.empty(n)
    counts, weights, resid, parents = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n, np.int64)
    for j in range(n):
        row = rows[j]
        li, s = row // R, row % R
        wt = np.float64(mom[row, 1])
        mx, my = np.float64(mom[row, 2]) / wt, np.float64(mom[row, 3]) / wt
        sxx = np.float64(mom[row, 4]) / wt - mx * mx
        sxy = np.float64(mom[row, 5]) / wt - mx * my
        syy = np.float64(mom[row, 6]) / wt - my * my
        if q != 1:  # back to pixels (the direction does not depend on the scale)
            mx, my, sxx, sxy, syy = mx / q, my / q, sxx / (q * q), sxy / (q * q), syy / (q * q)
        cs, sn = fit_direction(sxx, sxy, syy)
        nx, ny = -sn, cs
        pa, pb, pc = abc[li, 0], abc[li, 1], abc[li, 2]
        if nx * pa + ny * pb < 0:
            nx, ny = -nx, -ny
        fc = -(nx * (mx + ox) + ny * (my + oy))
        d = sxx - syy
        lam = 0.5 * (sxx + syy - math.sqrt(d * d + 4.0 * sxy * sxy))
        resid[j] = math.sqrt(_fmax(lam, 0.0))
        for e in range(2):
            t = t0[li] + (np.float64(runs[li, s, 0]) if e == 0 else np.float64(runs[li, s, 1]) + 1.0) * bin_px
            x, y = -pc * pa + t * pb, -pc * pb - t * pa
            dd = nx * x + ny * y + fc
            ends[j, 2 * e], ends[j, 2 * e + 1] = x - dd * nx, y - dd * ny
        lines[j, 0], lines[j, 1], lines[j, 2] = canonical(nx, ny, fc)
        dx, dy = ends[j, 2] - ends[j, 0], ends[j, 3] - ends[j, 1]
        lengths[j] = math.sqrt(dx * dx + dy * dy)
        counts[j], weights[j], parents[j] = mom[row, 0], mom[row, 1], li
    return lines, ends, lengths, counts, weights, resid, parents


@njit
def _covers(a, b, c, k0x, k0y, k1x, k1y, i0x, i0y, i1x, i1y, px, overlap):
    """Whether the line ``(a, b, c)`` of segment k (endpoints ``k0``, ``k1``) holds both
    endpoints of segment i within ``px`` and more than ``overlap`` of i's extent (along
    k's direction ``(b, -a)``) lies inside k's. (Scalars: a jitted call with array
    arguments costs the arrays' reference counts, in a loop of pairs most of the time.)"""
    if not abs(a * i0x + b * i0y + c) <= px:
        return False
    if not abs(a * i1x + b * i1y + c) <= px:
        return False
    k0, k1 = b * k0x - a * k0y, b * k1x - a * k1y
    i0, i1 = b * i0x - a * i0y, b * i1x - a * i1y
    inter = _fmin(_fmax(k0, k1), _fmax(i0, i1)) - _fmax(_fmin(k0, k1), _fmin(i0, i1))
    return inter > overlap * abs(i1 - i0)


@njit
def dedupe_keep(Ln, E, w, cos_min, px, overlap):
    """The segments that no stronger one covers: more weight, ties to the lower index;
    within ``acos(cos_min)`` of its direction and :func:`_covers`. Every pair's outcome
    counts (a segment covered by a dropped one is dropped too).

    Only pairs of directions within the window can pass: the lines sorted by the angle
    of their normals (in ``[0, pi]``, canonical lines), each pair within the window a
    hair wider (the exact test follows) once, across ``pi`` too. Windows of ``pi / 4``
    and more: every pair.
    """
    n = Ln.shape[0]
    half = math.acos(min(1.0, cos_min)) + 1e-6
    th = np.zeros(n)  # all pairs within the window (the wide windows)
    if half < math.pi / 4:
        for i in range(n):
            th[i] = math.atan2(Ln[i, 1], Ln[i, 0])
    o = np.argsort(th, kind="mergesort")
    th, L, P, wo = th[o], Ln[o], E[o], w[o]  # in the window's order (o: the segments' own indices)
    drop = np.zeros(n, np.bool_)
    for p in range(n):
        for qq in range(p + 1, p + n):  # ahead up to the window's end, then across pi
            q = qq if qq < n else qq - n
            if (th[q] if qq < n else th[q] + math.pi) - th[p] > half:
                break
            if (wo[q] > wo[p]) | ((wo[q] == wo[p]) & (o[q] < o[p])):  # s, the stronger, may cover t
                s, t = q, p
            else:
                s, t = p, q
            if not drop[t]:
                if abs(L[s, 0] * L[t, 0] + L[s, 1] * L[t, 1]) >= cos_min:
                    if _covers(L[s, 0], L[s, 1], L[s, 2], P[s, 0], P[s, 1], P[s, 2], P[s, 3], P[t, 0], P[t, 1],
                               P[t, 2], P[t, 3], px, overlap):
                        drop[t] = True
    keep = np.ones(n, np.bool_)
    keep[o[drop]] = False
    return keep

"""Compiled loops of the numpy twins' dual Hough (numba, :mod:`vpaccel._jit`).

Imported by :mod:`vpaccel.reference.hough` on first use, so that ``import vpaccel`` never
imports numba. Integer work only (the gate's look-up, vote counting, the window rule of the
peaks): the results are those of the integer formulas the twins document, bit for bit, in
any order of evaluation.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit


@njit
def gate_intervals(gu, gv, codes, K, gmax):
    """Each entry's passing slopes ``klo..khi`` from the gate's look-up table ``codes``.

    ``codes[|g_u| (gmax + 1) + |g_v|]`` is ``(klo + K) << 16 | (khi + K + 1)`` for the
    gradient ``(|g_u|, |g_v|)``, or negative where not filled; the signs come from the
    gate's symmetry (``(g_u, -g_v)`` passes the negatives of ``(g_u, g_v)``'s slopes).

    Returns
    -------
    fits : bool
        False when a gradient is not an integer of at most ``gmax`` (then nothing else is
        filled: the table does not apply).
    klo, khi : (n,) int64
        The intervals (garbage at the misses).
    miss : (m,) int64
        Entries whose table cell is not filled, ascending.
    """
    n = gu.size
    klo = np.empty(n, np.int64)
    khi = np.empty(n, np.int64)
    miss = np.empty(n, np.int64)
    m = 0
    w = gmax + 1
    for i in range(n):
        u, v = gu[i], gv[i]
        au, av = abs(u), abs(v)
        if not (au <= gmax and av <= gmax):  # NaN and infinities too
            return False, klo, khi, miss[:0]
        iu, iv = int(au), int(av)
        if iu != au or iv != av:  # not integers
            return False, klo, khi, miss[:0]
        c = codes[iu * w + iv]
        if c < 0:
            miss[m] = i
            m += 1
            continue
        lo = (c >> 16) - K
        hi = (c & 0xFFFF) - (K + 1)
        if (u < 0) != (v < 0) and u != 0 and v != 0:
            lo, hi = -hi, -lo
        klo[i] = lo
        khi[i] = hi
    return True, klo, khi, miss[:m]


@njit
def count_votes(row, vq, klo, khi, W, K, S, pad, cp0, cp1, base1, off0, off1, u00, u01, acc):
    """Add every vote of the (point, space) entries into the padded accumulators ``acc``
    (both spaces end to end, :func:`vpaccel.reference.hough._layout`); returns
    the number of votes.

    Entry ``i`` votes for the slopes ``k = klo[i] .. khi[i]``: table row ``j = k + K``,
    intercept ``(off - k du) // S + vq[i]`` with ``du = u - u0``, where ``u = row[i]``
    (``< W``: the shallow space) or ``row[i] - W`` (the steep space), the bin formula of the
    table, evaluated here in int64 (the floor division by a shift when ``S`` is a power
    of two). The cells are indexed unsigned (no negative-index wraparound in the loop);
    nothing else is read from the counts while counting (a test of each new count costs
    half the loop's time again). An entry whose votes would leave the layout raises
    ``IndexError`` (checked at its two ends).
    """
    shift = 0
    while (1 << shift) < S:
        shift += 1
    if (1 << shift) != S:
        shift = -1  # not a power of two: floor division
    total = 0
    for i in range(row.size):
        lo, hi = klo[i], khi[i]
        if hi < lo:
            continue
        total += hi - lo + 1
        u = row[i]
        if u < W:
            du, base, cp, off = u - u00, 0, cp0, off0
        else:
            du, base, cp, off = u - W - u01, base1, cp1, off1
        num = off - lo * du  # off - k du, k = lo first
        # the column is linear in k: both ends in the layout keep every vote in it (no
        # bounds checks in the loop below)
        end = off - hi * du
        c0 = pad + vq[i] + ((num >> shift) if shift >= 0 else num // S)
        c1 = pad + vq[i] + ((end >> shift) if shift >= 0 else end // S)
        if lo < -K or hi > K or min(c0, c1) < 0 or max(c0, c1) >= cp:
            raise IndexError("a vote outside the accumulators")
        cell = base + (lo + K + pad) * cp + pad + vq[i]  # the row's first cell and the vote's v K / S
        for _ in range(hi - lo + 1):
            acc[np.uint64(cell + ((num >> shift) if shift >= 0 else num // S))] += 1
            num -= du
            cell += cp
    return total


_BLOCK = 64  # cells of the threshold scan's blocks


@njit
def cells_over(acc, t, cap):
    """The cells of ``acc`` with at least ``t`` votes, ascending (int64), of which there
    are at most ``cap``: blocks of ``_BLOCK`` cells by their maximum (a vectorised pass),
    the cells of the blocks that reach ``t`` without branches."""
    n = acc.size
    over = np.empty(cap + 1, np.int64)
    m = 0
    for b in range(0, n, _BLOCK):
        e = min(b + _BLOCK, n)
        blk = acc[b:e]
        mx = blk[0]
        for q in range(e - b):
            v = blk[q]
            mx = v if v > mx else mx
        if mx >= t:
            for q in range(e - b):
                over[m] = b + q  # kept only where the cell counts
                m += blk[q] >= t
    return over[:m].copy()


@njit
def window_peaks(acc, at, cp, r, cap):
    """The kernel's window rule on the candidate cells ``at`` (flat, ascending: raster
    order) of one padded accumulator in ``acc`` with rows of ``cp`` cells and at least
    ``max(r, 1)`` cells of zero border: a cell is a peak when no cell of its ``(2 r + 1)^2``
    window before it in raster order has as many votes and none after it has more.

    Returns ``(n, cells, votes, hood)``: the number of peaks ``n``, and for the first
    ``min(n, cap)`` of them (raster order) their flat cells, votes (int32) and 3x3
    neighbourhoods (int32, row by row).
    """
    keep = np.empty(at.size, np.int64)
    n = 0
    for p in range(at.size):
        c = at[p]
        v = acc[c]
        # the four direct neighbours first: most candidates fall to one of them
        if r > 0 and (acc[c - 1] >= v or acc[c - cp] >= v or acc[c + 1] > v or acc[c + cp] > v):
            continue
        ok = True
        for dr in range(-r, r + 1):
            row = c + dr * cp
            for dc in range(-r, r + 1):
                w = acc[row + dc]
                if w > v or (w == v and (dr < 0 or (dr == 0 and dc < 0))):  # never the cell itself
                    ok = False
                    break
            if not ok:
                break
        if ok:
            keep[n] = c
            n += 1
    m = min(n, cap)
    cells = keep[:m].copy()
    votes = np.empty(m, np.int32)
    hood = np.empty((m, 9), np.int32)
    for p in range(m):
        c = cells[p]
        votes[p] = acc[c]
        for a in range(3):
            for b in range(3):
                hood[p, 3 * a + b] = acc[c + (a - 1) * cp + b - 1]
    return n, cells, votes, hood

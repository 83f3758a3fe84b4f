"""The compiled loops of the numpy twins' dual Hough (``vpaccel/reference/_hough_loops.py``)
against references written here: every (point, slope) through the kernel's float32 gate
and the kernel's integer bin formula (no table, no intervals), the window rule cell by cell,
and the gate's look-up table against the intervals it is filled from."""

import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.reference.hough as rh
from vpaccel.reference import _hough_loops as hl


def _gate_all(gu, gv, K, sin2):
    """The kernel's float32 gate on every slope (n, 2K+1)."""
    kf = np.arange(-K, K + 1).astype(np.float32)[None, :]
    gu, gv = gu[:, None], gv[:, None]
    big = np.float32(K)
    t = gu * big + gv * kf
    return ~(t * t > np.float32(sin2) * ((gu * gu + gv * gv) * (big * big + kf * kf)))


def _brute_counts(pts, grads, geo, pad, gate):
    """Padded counts of both spaces laid end to end: every passing (point, slope) in the
    bin ``(v K + off - (u - u0) k) // S`` of row ``k + K`` (the kernel's formula)."""
    K, S = geo.slopes, geo.step
    sin2 = vh._gate_sin2(gate)
    k = np.arange(-K, K + 1, dtype=np.int64)
    out = []
    for s in (0, 1):
        (R, C), cp = geo.shape(s), geo.shape(s)[1] + 2 * pad
        u, v = (pts[:, 0], pts[:, 1]) if s == 0 else (pts[:, 1], pts[:, 0])
        if grads is None:
            ok = np.ones((u.size, 2 * K + 1), bool)
        else:
            ok = _gate_all(grads[:, s], grads[:, 1 - s], K, sin2)  # (g_u, g_v)
        num = v.astype(np.int64)[:, None] * K + geo.offset(s) - (u.astype(np.int64)[:, None] - geo.centre(s)) * k
        b = num // S
        assert not ok.any() or (b[ok].min() >= 0 and b[ok].max() < C)
        flat = (k + K + pad)[None, :] * cp + pad + b
        out.append(np.bincount(flat[ok], minlength=(R + 2 * pad) * cp))
    return np.concatenate(out)


def _points(rng, n, shape, kind="sobel"):
    h, w = shape
    pts = np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1).astype(np.int32)
    if kind == "sobel":
        g = rng.integers(-1020, 1021, (n, 2))
        g[rng.random(n) < 0.1] = 0  # zero gradients (pass every slope) and axis-aligned ones
        g[rng.random(n) < 0.1, 0] = 0
    else:  # few directions: many votes per cell, ties
        g = rng.integers(-3, 4, (n, 2)) * 100
    return pts, g.astype(np.float32)


def _count(pts, grads, geo, pad, gate, t):
    return rh._counted(pts, grads, geo, pad, vh._gate_sin2(gate), gate, t)


@pytest.mark.parametrize("K, step", [(256, 1.0), (64, 0.25), (6, 0.5), (7, 1.0)])  # S = K, 16, 3 (odd), K odd
@pytest.mark.parametrize("gate", [4.0, 30.0, 60.0, None])
def test_counts_and_listed_cells_equal_every_vote_binned(rng, K, step, gate):
    shape = (37, 53)
    geo = vh.dual_geometry(shape, slope_steps=K, intercept_step=step)
    assert rh._layout(geo, 2) is not None
    for kind in ("sobel", "few"):
        pts, grads = _points(rng, 300, shape, kind)
        g = None if gate is None else grads
        want = _brute_counts(pts, g, geo, 2, gate)
        for t in (1, 3, 12, 10**6):
            acc, at = _count(pts, g, geo, 2, gate, t)
            assert acc.dtype == np.int16
            np.testing.assert_array_equal(acc, want, err_msg=f"{kind} t={t}")
            np.testing.assert_array_equal(at, np.flatnonzero(want >= t))
        assert want.max() >= 3


@pytest.mark.parametrize("shape", [(324, 576), (576, 324)])
def test_counts_of_the_default_geometry(rng, shape):
    """The detector's geometry (K = S = 256, pad 2): far from the centre too."""
    geo = vh.dual_geometry(shape)
    pts, grads = _points(rng, 1500, shape)
    want = _brute_counts(pts, grads, geo, 2, 4.0)
    acc, at = _count(pts, grads, geo, 2, 4.0, 2)
    np.testing.assert_array_equal(acc, want)
    np.testing.assert_array_equal(at, np.flatnonzero(want >= 2))


@pytest.mark.parametrize("pts", [np.zeros((0, 2), np.int32), np.array([[0, 0]], np.int32),
                                 np.array([[0, 0], [52, 0], [0, 36], [52, 36], [26, 18]], np.int32)],
                         ids=["none", "one", "corners"])
def test_counts_of_no_one_and_corner_points(rng, pts):
    geo = vh.dual_geometry((37, 53), slope_steps=32)
    grads = rng.integers(-50, 51, (pts.shape[0], 2)).astype(np.float32)
    for gate in (4.0, None):
        g = None if gate is None else grads
        want = _brute_counts(pts, g, geo, 1, gate)
        acc, at = _count(pts, g, geo, 1, gate, 1)
        np.testing.assert_array_equal(acc, want)
        np.testing.assert_array_equal(at, np.flatnonzero(want >= 1))
    assert _count(pts, None, geo, 1, None, 0)[1].size == 0  # t < 1: nothing listed


def test_votes_outside_the_accumulators_raise():
    """Intervals past the slopes or columns past the layout (no input of the twins makes
    them) raise instead of writing outside the counts."""
    geo = vh.dual_geometry((37, 53), slope_steps=32)
    pad, K = 1, geo.slopes
    (R0, C0), (R1, C1) = geo.shape(0), geo.shape(1)
    cp0, cp1 = C0 + 2 * pad, C1 + 2 * pad
    n0 = (R0 + 2 * pad) * cp0
    acc = np.zeros(n0 + (R1 + 2 * pad) * cp1, np.int16)
    one = np.ones(1, np.int64)

    def count(u, v, lo, hi):
        return hl.count_votes(one * u, (one * v).astype(np.int32), one * lo, one * hi, geo.width, K, geo.step, pad,
                              cp0, cp1, n0, geo.offset(0), geo.offset(1), geo.centre(0), geo.centre(1), acc)

    assert count(5, 7, -K, K) == 2 * K + 1
    for args in ((5, 7, -K - 1, 0), (5, 7, 0, K + 1), (5, 10**6, 0, 0), (5, -10**6, 0, 0), (10**6, 7, -K, K)):
        with pytest.raises(IndexError):
            count(*args)


def test_int32_counts_from_32768_points():
    """A cell may get more votes than int16 holds: int32 counts from 2^15 points."""
    n = 40000
    pts = np.stack([np.arange(n) % 500, np.full(n, 7)], axis=1).astype(np.int32)  # all on one row
    grads = np.tile(np.array([[0.0, 300.0]], np.float32), (n, 1))  # normal to it: slope 0 passes
    geo = vh.dual_geometry((20, 500), slope_steps=16)
    acc, at = _count(pts, grads, geo, 1, 4.0, 20000)
    want = _brute_counts(pts, grads, geo, 1, 4.0)
    assert acc.dtype == np.int32 and want.max() == n
    np.testing.assert_array_equal(acc, want)
    np.testing.assert_array_equal(at, np.flatnonzero(want >= 20000))


def test_extra_gate_pairs_are_counted_as_one_slope_entries(rng, monkeypatch):
    """The gate's extra (point, slope) pairs (none from Sobel gradients) are counted beside
    the intervals, and listed when they make a cell reach the threshold: here the last
    slope of every other interval moved there."""
    geo = vh.dual_geometry((37, 53), slope_steps=64)
    pts, grads = _points(rng, 400, (37, 53), "few")
    want = _brute_counts(pts, grads, geo, 2, 4.0)
    real = rh._gate_lookup

    def split(gu, gv, K, sin2, gate_deg):
        klo, khi, pi, pk = real(gu, gv, K, sin2, gate_deg)
        moved = np.flatnonzero(khi >= klo)[::2]
        pk2 = khi[moved].copy()
        khi = khi.copy()
        khi[moved] -= 1
        return klo, khi, np.concatenate([pi, moved]), np.concatenate([pk, pk2])

    monkeypatch.setattr(rh, "_gate_lookup", split)
    acc, at = _count(pts, grads, geo, 2, 4.0, 5)
    np.testing.assert_array_equal(acc, want)
    np.testing.assert_array_equal(at, np.flatnonzero(want >= 5))


def _brute_window(acc, t, r):
    """Cells (raster order) of the kernel's window rule, cell by cell: none before it in
    raster order with as many votes, none after it with more (outside never blocks)."""
    R, C = acc.shape
    out = []
    for i in range(R):
        for j in range(C):
            v = acc[i, j]
            if v < t:
                continue
            ok = True
            for dr in range(-r, r + 1):
                for dc in range(-r, r + 1):
                    ii, jj = i + dr, j + dc
                    if (dr, dc) == (0, 0) or not (0 <= ii < R and 0 <= jj < C):
                        continue
                    before = dr < 0 or (dr == 0 and dc < 0)
                    ok &= not (acc[ii, jj] > v or (acc[ii, jj] == v and before))
            if ok:
                out.append((i, j))
    return out


def _hood(acc, i, j):
    R, C = acc.shape
    return [acc[a, b] if 0 <= a < R and 0 <= b < C else 0 for a in (i - 1, i, i + 1) for b in (j - 1, j, j + 1)]


@pytest.mark.parametrize("r", [0, 1, 2, 3])
@pytest.mark.parametrize("kind", ["ties", "smooth", "empty"])
def test_window_peaks_equal_the_rule_cell_by_cell(rng, r, kind):
    R, C = 23, 31
    if kind == "ties":  # plateaus and equal neighbours everywhere
        acc = rng.integers(0, 4, (R, C))
    elif kind == "smooth":
        acc = np.rint(20 * np.abs(np.sin(np.arange(R)[:, None] / 3.0) * np.cos(np.arange(C) / 4.0))).astype(int)
        acc[0, 0] = acc[-1, -1] = acc[0, -1] = 99  # peaks in the corners
    else:
        acc = np.zeros((R, C), int)
    for dtype in (np.int16, np.int32, np.int64):
        a = acc.astype(dtype)
        pad = max(r, 1)
        buf = np.zeros((R + 2 * pad, C + 2 * pad), dtype)
        buf[pad:-pad, pad:-pad] = a
        flat = buf.ravel()
        for t in (1, 2, 3):
            want = _brute_window(a, t, r)
            for cap in (10**6, 5):
                n, cells, votes, hood = hl.window_peaks(flat, np.flatnonzero(flat >= t), C + 2 * pad, r, cap)
                assert n == len(want)
                rows, cols = np.divmod(cells, C + 2 * pad)
                assert list(zip(rows - pad, cols - pad)) == want[:cap]
                np.testing.assert_array_equal(votes, [a[i, j] for i, j in want[:cap]])
                np.testing.assert_array_equal(hood.reshape(-1, 9), np.reshape([_hood(a, i, j) for i, j in want[:cap]],
                                                                                (-1, 9)))
            assert votes.dtype == np.int32 and hood.dtype == np.int32


@pytest.mark.parametrize("r", [0, 2])
def test_hough_peaks_order_count_and_capacity(rng, r):
    """The public op on the loop: peaks by votes then cell, ``count`` all of them, the
    first ``capacity`` in raster order kept (the device's rule when they fit)."""
    acc = rng.integers(0, 30, (40, 50)).astype(np.int32)
    want = _brute_window(acc, 10, r)
    for cap, k in ((4096, 10**4), (4096, 7), (9, 10**4)):
        p = rh.hough_peaks(acc, threshold=10, radius=r, max_peaks=k, capacity=cap, refine="none")
        kept = sorted(want[:cap], key=lambda c: (-acc[c], c))[:k]
        assert p.count == len(want)
        np.testing.assert_array_equal(p.cells, np.reshape(kept, (-1, 2)))
        np.testing.assert_array_equal(p.votes, [acc[c] for c in kept])


def test_gate_intervals_fits_misses_and_signs():
    """The look-up loop: integer gradients up to the table's bound only (else the table
    does not apply), unfilled cells listed, signs by the gate's symmetry, -0 as 0."""
    K, gate = 64, 4.0
    sin2 = vh._gate_sin2(gate)
    codes, _ = rh._gate_table(K, sin2, gate)
    g = np.array([[3, 40], [-3, 40], [3, -40], [-3, -40], [0, 40], [-0.0, 40], [40, -0.0], [0, 0]], np.float32)
    rh._gate_lookup(g[:, 0], g[:, 1], K, sin2, gate)  # fill their cells
    fits, klo, khi, miss = hl.gate_intervals(g[:, 0], g[:, 1], codes, K, rh._GATE_MAX)
    assert fits and miss.size == 0
    wlo, whi, pi, _ = rh._gate_ranges(g[:, 0], g[:, 1], K, sin2, gate)
    assert pi.size == 0
    empty = whi < wlo
    np.testing.assert_array_equal(klo[~empty], wlo[~empty])
    np.testing.assert_array_equal(khi[~empty], whi[~empty])
    assert (khi[empty] < klo[empty]).all()
    for bad in (1020.5, 1021.0, np.nan, np.inf, -2000.0):
        gb = np.array([1.0, 2.0, bad], np.float32)
        assert not hl.gate_intervals(gb, gb[::-1].copy(), codes, K, rh._GATE_MAX)[0]
    blank = np.full_like(codes, -1)
    fits, _, _, miss = hl.gate_intervals(g[:, 0], g[:, 1], blank, K, rh._GATE_MAX)
    assert fits and miss.tolist() == list(range(len(g)))


def test_hough_loops_are_compiled_on_first_use_only():
    """``import vpaccel.reference`` loads no numba; the twins' first dual vote does."""
    import subprocess
    import sys

    code = ("import sys, numpy as np, vpaccel.reference as r; assert 'numba' not in sys.modules; "
            "r.hough_dual(np.array([[1, 2]], np.int32), (8, 8)); assert 'numba' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)

"""Hough voting, peaks and lines against references the kernels did not write.

* polar votes: OpenCV's ``cv2.HoughLinesWithAccumulator`` (exact, vote for vote);
* dual-space votes: a float64 numpy reference written here, in pixels (exact);
* the numpy twins in ``vpaccel.reference.hough`` (exact, including gating and moments);
* lines: analytic ground truth (rendered step edges and ``cv2.line`` antialiased lines).
"""

import cv2
import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.reference.hough as rh

H, W = 324, 576


# ============================================================================ helpers


def _random_edges(rng, shape, density):
    return ((rng.random(shape) < density) * 255).astype(np.uint8)


def _opencv_peaks(acc, threshold):
    """OpenCV's findLocalMaximums + sort on a borderless accumulator: (n, r, votes)."""
    na, nr = acc.shape
    p = np.zeros((na + 2, nr + 2), np.int64)
    p[1:-1, 1:-1] = acc
    c = p[1:-1, 1:-1]
    m = (c > threshold) & (c > p[1:-1, :-2]) & (c >= p[1:-1, 2:]) & (c > p[:-2, 1:-1]) & (c >= p[2:, 1:-1])
    n, r = np.nonzero(m)
    base = (n + 1) * (nr + 2) + r + 1
    order = np.lexsort((base, -c[n, r]))
    return n[order], r[order], c[n, r][order]


def _cv_lines_as_bins(out, geo, rho, min_theta):
    """cv2 (rho, theta, votes) rows back to (angle row, rho column, votes)."""
    out = np.zeros((0, 3), np.float32) if out is None else out.reshape(-1, 3)
    n = np.rint((out[:, 1] - np.float32(min_theta)) / np.float32(geo.theta)).astype(int)
    # OpenCV >= 4.13 decodes rho as (r - (numrho-1)/2) * rho with integer division, older
    # releases with (numrho - 1) * 0.5: floor(... + 1e-3) maps both back to the column
    r = np.floor(out[:, 0] / np.float32(rho) + (geo.numrho - 1) / 2 + 1e-3).astype(int)
    return n, r, out[:, 2].astype(np.int64)


def _border_points(p, q, shape=(H, W)):
    h, w = shape
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = q - p
    ts = []
    for axis, lim in ((0, 0), (0, w - 1), (1, 0), (1, h - 1)):
        if abs(d[axis]) > 1e-12:
            t = (lim - p[axis]) / d[axis]
            pt = p + t * d
            if -1e-9 <= pt[0] <= w - 1 + 1e-9 and -1e-9 <= pt[1] <= h - 1 + 1e-9:
                ts.append(t)
    return p + min(ts) * d, p + max(ts) * d


def _line_error(abc, p, q, shape=(H, W)):
    """Largest distance from ``abc`` of the true line's two points on the image border."""
    a, b = _border_points(p, q, shape)
    return max(abs(abc[0] * a[0] + abc[1] * a[1] + abc[2]), abs(abc[0] * b[0] + abc[1] * b[1] + abc[2]))


def _errors(lines, truth, shape=(H, W)):
    return np.array([min(_line_error(l, p, q, shape) for l in lines.lines) for p, q in truth])


def _random_line(rng, shape=(H, W)):
    h, w = shape
    ang = rng.uniform(0, np.pi)
    c = np.array([rng.uniform(0.25, 0.75) * w, rng.uniform(0.25, 0.75) * h])
    d = np.array([np.cos(ang), np.sin(ang)])
    # endpoints on a 1/16 px grid, as cv2.line(..., shift=4) draws them
    return np.round((c - 2000 * d) * 16) / 16, np.round((c + 2000 * d) * 16) / 16


def _step_scene(rng, n=4, shape=(H, W)):
    """Half-planes added with exact area coverage (8x8 supersampling, pixel centres at
    integers): step edges along known lines."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    offs = (np.arange(8) + 0.5) / 8 - 0.5
    img = np.full(shape, 40.0)
    truth = []
    for _ in range(n):
        p, q = _random_line(rng, shape)
        d = (q - p) / np.linalg.norm(q - p)
        nx, ny = -d[1], d[0]
        cov = np.zeros(shape)
        for oy in offs:
            for ox in offs:
                cov += (xx + ox - p[0]) * nx + (yy + oy - p[1]) * ny > 0
        img += 30.0 * cov / 64.0
        truth.append((p, q))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), truth


def _ridge_scene(rng, n=5, shape=(H, W)):
    img = np.full(shape, 40, np.uint8)
    truth = []
    for _ in range(n):
        p, q = _random_line(rng, shape)
        cv2.line(img, tuple((p * 16).astype(int)), tuple((q * 16).astype(int)), 200, 1, cv2.LINE_AA, 4)
        truth.append((p, q))
    return img, truth


def _sobel(img):
    return cv2.Sobel(img, cv2.CV_32F, 1, 0), cv2.Sobel(img, cv2.CV_32F, 0, 1)


def _detect(mod, edges, gx, gy, *, gate=None, refine=False, device=None, threshold=60, max_lines=12):
    kw = {} if mod is rh else {"device": device}
    ep = mod.compact_edges(edges, gx=gx, gy=gy, **kw)
    dual = mod.hough_dual(ep, edges.shape, gate_deg=gate, **kw)
    pk = tuple(mod.hough_peaks(a, threshold=threshold, max_peaks=48, **kw) for a in (dual.shallow, dual.steep))
    lines = vh.lines_from_peaks(pk, dual.geometry, max_lines=max_lines)
    if refine:
        lines = mod.refine_lines(lines, ep, **kw)
    return lines, ep, dual


# ============================================================================ polar


POLAR_CASES = [
    ((323, 577), 0.05, 1.0, np.pi / 180),
    ((323, 577), 0.01, 0.5, np.pi / 360),
    ((100, 57), 0.2, 2.0, np.pi / 90),
    ((64, 64), 0.1, 1.5, 0.013),
    ((1, 40), 0.3, 1.0, np.pi / 180),
    ((33, 1), 0.3, 1.0, np.pi / 180),
]


@pytest.mark.parametrize("shape,density,rho,theta", POLAR_CASES,
                         ids=[f"{c[0][0]}x{c[0][1]}-rho{c[2]}-t{c[3]:.4f}" for c in POLAR_CASES])
def test_polar_votes_equal_opencv(device, rng, shape, density, rho, theta):
    edges = _random_edges(rng, shape, density)
    pv = vh.hough_polar(edges, rho=rho, theta=theta, device=device)
    geo = pv.geometry
    assert pv.votes.shape == (geo.numangle, geo.numrho) and pv.votes.dtype == np.int32
    assert pv.votes.sum() == np.count_nonzero(edges) * geo.numangle  # every vote lands
    # threshold 0: OpenCV returns every local maximum of its accumulator with its votes
    want = _cv_lines_as_bins(cv2.HoughLinesWithAccumulator(edges, rho, theta, 0), geo, rho, 0.0)
    got = _opencv_peaks(pv.votes, 0)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_polar_min_max_theta_equal_opencv(device, rng):
    edges = _random_edges(rng, (120, 160), 0.05)
    lo, hi = 0.3, 2.1
    pv = vh.hough_polar(edges, min_theta=lo, max_theta=hi, device=device)
    want = _cv_lines_as_bins(cv2.HoughLinesWithAccumulator(edges, 1, np.pi / 180, 0, min_theta=lo, max_theta=hi),
                             pv.geometry, 1.0, lo)
    got = _opencv_peaks(pv.votes, 0)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_polar_twin_equals_warp(device, rng):
    edges = _random_edges(rng, (323, 577), 0.03)
    np.testing.assert_array_equal(vh.hough_polar(edges, device=device).votes, rh.hough_polar(edges).votes)


def test_polar_no_edges(device):
    pv = vh.hough_polar(np.zeros((30, 40), np.uint8), device=device)
    assert pv.votes.sum() == 0
    out = cv2.HoughLinesWithAccumulator(np.zeros((30, 40), np.uint8), 1, np.pi / 180, 0)
    assert out is None or out.size == 0
    pk = vh.hough_peaks(pv.votes, threshold=1, device=device)
    assert pk.count == 0 and vh.lines_from_peaks(pk, pv.geometry).lines.shape == (0, 3)


def test_polar_lines_decode_drawn_line(device):
    edges = np.zeros((100, 120), np.uint8)
    cv2.line(edges, (0, 30), (119, 30), 255, 1)  # y = 30: theta = pi/2, rho = 30
    pv = vh.hough_polar(edges, device=device)
    pk = vh.hough_peaks(pv.votes, threshold=50, max_peaks=1, refine="none", device=device)
    lines = vh.lines_from_peaks(pk, pv.geometry)
    np.testing.assert_allclose(lines.lines[0], [0.0, 1.0, -30.0], atol=1e-5)  # float32 angle, as OpenCV
    assert lines.votes[0] == 120


# ============================================================================ dual space


def _dual_float64(points, shape, K, dc):
    """Votes in pixels, float64: c = v - (k/K)(u - u0), bin = floor((c - c_min)/dc + 1/2).

    Exact for K a power of two and dc = 1 (every value is a dyadic rational)."""
    h, w = shape
    out = []
    for u, v, U in ((points[:, 0], points[:, 1], w), (points[:, 1], points[:, 0], h)):
        u0 = (U - 1) // 2
        m = np.arange(-K, K + 1, dtype=np.float64) / K
        c = v[:, None].astype(np.float64) - m[None, :] * (u[:, None].astype(np.float64) - u0)
        cmin = -(U - 1 - u0)
        b = np.floor((c - cmin) / dc + 0.5).astype(np.int64)
        nb = int(np.floor(((h if U == w else w) - 1 + (U - 1 - u0) - cmin) / dc + 0.5)) + 1
        acc = np.zeros((2 * K + 1, nb), np.int64)
        np.add.at(acc, (np.broadcast_to(np.arange(2 * K + 1), b.shape), b), 1)
        out.append(acc)
    return out


@pytest.mark.parametrize("shape", [(323, 577), (1, 1), (7, 300), (300, 7)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_dual_votes_equal_float64_reference(device, rng, shape):
    edges = _random_edges(rng, shape, 0.01 if shape[0] * shape[1] > 10000 else 0.5)
    ep = vh.compact_edges(edges, device=device)
    dv = vh.hough_dual(ep, shape, slope_steps=64, intercept_step=1.0, device=device)
    ref = _dual_float64(ep.points, shape, 64, 1.0)
    assert dv.shallow.shape == ref[0].shape and dv.steep.shape == ref[1].shape
    np.testing.assert_array_equal(dv.shallow, ref[0])
    np.testing.assert_array_equal(dv.steep, ref[1])


@pytest.mark.parametrize("K,dc", [(100, 1.0), (37, 0.5), (256, 2.0)])
def test_dual_votes_equal_twin(device, rng, K, dc):
    edges = _random_edges(rng, (120, 200), 0.02)
    ep = vh.compact_edges(edges, device=device)
    a = vh.hough_dual(ep, edges.shape, slope_steps=K, intercept_step=dc, device=device)
    b = rh.hough_dual(ep, edges.shape, slope_steps=K, intercept_step=dc)
    assert a.geometry == b.geometry
    np.testing.assert_array_equal(a.shallow, b.shallow)
    np.testing.assert_array_equal(a.steep, b.steep)
    assert a.shallow.sum() == a.steep.sum() == ep.count * (2 * K + 1)


def test_dual_bins_are_the_line(device):
    """Points of y = x / 4 + 10 all vote in the cell of slope 1/4, intercept 10 (pixels).

    Width 201: the intercept is measured at the middle column x = 100, where this line has
    y = 35, a bin centre."""
    edges = np.zeros((70, 201), np.uint8)
    xs = np.arange(0, 200, 4)
    edges[xs // 4 + 10, xs] = 255
    dv = vh.hough_dual(vh.compact_edges(edges, device=device), edges.shape, slope_steps=128, device=device)
    j, b = np.unravel_index(np.argmax(dv.shallow), dv.shallow.shape)
    geo = dv.geometry
    assert dv.shallow.max() == xs.size
    assert geo.slope(j) == 0.25
    np.testing.assert_allclose(geo.lines(0, j, b), [-0.25, 1.0, -10.0] / np.hypot(0.25, 1.0), atol=1e-12)


@pytest.mark.parametrize("gate", [3.0, 10.0, 60.0])
def test_dual_gated_equals_twin_and_saves_votes(device, rng, gate):
    img, _ = _step_scene(rng, n=3, shape=(120, 200))
    img = cv2.add(img, rng.integers(0, 20, img.shape).astype(np.uint8))
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 60).astype(np.uint8)
    ep = vh.compact_edges(edges, gx=gx, gy=gy, device=device)
    full = rh.hough_dual(ep, edges.shape, slope_steps=64)
    a = vh.hough_dual(ep, edges.shape, slope_steps=64, gate_deg=gate, device=device)
    b = rh.hough_dual(ep, edges.shape, slope_steps=64, gate_deg=gate)
    np.testing.assert_array_equal(a.shallow, b.shallow)
    np.testing.assert_array_equal(a.steep, b.steep)
    assert (a.shallow <= full.shallow).all() and (a.steep <= full.steep).all()
    frac = (a.shallow.sum() + a.steep.sum()) / (full.shallow.sum() + full.steep.sum())
    assert frac < {3.0: 0.06, 10.0: 0.15, 60.0: 0.8}[gate]


def test_dual_gate_keeps_a_points_own_line(device):
    """A point votes for the slope normal to its gradient (exactly representable here)."""
    pts = np.array([[50, 20]], np.int32)
    grads = np.array([[-1.0, 4.0]], np.float32)  # normal to lines of slope 1/4
    dv = vh.hough_dual(pts, (60, 100), grads=grads, slope_steps=64, gate_deg=1.0, device=device)
    rows = np.nonzero(dv.shallow.sum(axis=1))[0]
    assert 64 + 16 in rows and rows.size <= 5
    assert dv.steep.sum() == 0


def test_dual_warp_in_with_device_count(device, rng):
    import warp as wp

    edges = _random_edges(rng, (80, 90), 0.05)
    wep = vh.compact_edges(wp.array(edges, dtype=wp.uint8, device=device), capacity=80 * 90, device=device)
    dv = vh.hough_dual(wep, edges.shape, slope_steps=32, device=device)
    assert isinstance(dv.shallow, wp.array)
    ref = rh.hough_dual(rh.compact_edges(edges), edges.shape, slope_steps=32)
    np.testing.assert_array_equal(dv.shallow.numpy(), ref.shallow)
    np.testing.assert_array_equal(dv.steep.numpy(), ref.steep)


@pytest.mark.parametrize("gate", [None, 10.0])
def test_dual_votes_of_more_points_than_vote_threads_equal_twin(device, rng, gate):
    """More points than ``VOTE_THREADS``: each thread of the vote loops over several points
    (t, t + stride, ...); the votes are still every point's."""
    from vpaccel.kernels import hough as kh

    n = 3 * kh.VOTE_THREADS + 17
    pts = np.stack([rng.integers(0, 400, n), rng.integers(0, 300, n)], axis=1).astype(np.int32)
    grads = rng.normal(size=(n, 2)).astype(np.float32)
    a = vh.hough_dual(pts, (300, 400), grads=grads, slope_steps=32, gate_deg=gate, device=device)
    b = rh.hough_dual(pts, (300, 400), grads=grads, slope_steps=32, gate_deg=gate)
    np.testing.assert_array_equal(a.shallow, b.shallow)
    np.testing.assert_array_equal(a.steep, b.steep)
    if gate is None:
        assert a.shallow.sum() == n * 65


def test_dual_no_points(device):
    dv = vh.hough_dual(np.zeros((0, 2), np.int32), (30, 40), device=device)
    assert dv.shallow.sum() == 0 and dv.steep.sum() == 0
    assert dv.shallow.shape == dv.geometry.shape(0)


def test_dual_count_limits_points(device, rng):
    pts = np.stack([rng.integers(0, 40, 50), rng.integers(0, 30, 50)], axis=1).astype(np.int32)
    a = vh.hough_dual(pts, (30, 40), count=20, slope_steps=16, device=device)
    b = rh.hough_dual(pts[:20], (30, 40), slope_steps=16)
    np.testing.assert_array_equal(a.shallow, b.shallow)


# ============================================================================ peaks


def test_peaks_equal_twin_with_plateaus(device, rng):
    acc = rng.integers(0, 6, (60, 90)).astype(np.int32)  # many ties
    acc[10, 10:13] = 40  # a plateau: one peak, the first cell
    acc[30, 50] = 35
    for how in ("parabola", "centroid", "none"):
        a = vh.hough_peaks(acc, threshold=4, radius=2, max_peaks=1000, refine=how, device=device)
        b = rh.hough_peaks(acc, threshold=4, radius=2, max_peaks=1000, refine=how)
        assert a.count == b.count
        np.testing.assert_array_equal(a.cells, b.cells)
        np.testing.assert_array_equal(a.votes, b.votes)
        np.testing.assert_array_equal(a.rows, b.rows)
        np.testing.assert_array_equal(a.cols, b.cols)
    top = vh.hough_peaks(acc, threshold=4, max_peaks=2, device=device)
    np.testing.assert_array_equal(top.cells, [[10, 10], [30, 50]])
    np.testing.assert_array_equal(top.votes, [40, 35])


def test_peaks_are_window_maxima(device, rng):
    acc = cv2.GaussianBlur(rng.integers(0, 100, (80, 120)).astype(np.float32), (0, 0), 2).astype(np.int32)
    pk = vh.hough_peaks(acc, threshold=1, radius=3, max_peaks=10000, device=device)
    assert pk.count > 0
    for (r, c), v in zip(pk.cells, pk.votes):
        win = acc[max(r - 3, 0):r + 4, max(c - 3, 0):c + 4]
        assert v == win.max() == acc[r, c]
    assert (np.diff(pk.votes) <= 0).all()  # strongest first


def test_peaks_subbin_parabola_exact_on_quadratic(device):
    acc = np.zeros((9, 9), np.int32)
    r0, c0 = 4.3, 3.8
    for i in range(3, 6):
        for j in range(2, 6):
            acc[i, j] = int(round(1000 - 40 * (i - r0) ** 2 - 40 * (j - c0) ** 2))
    pk = vh.hough_peaks(acc, threshold=100, max_peaks=1, device=device)
    assert abs(pk.rows[0] - r0) < 0.01 and abs(pk.cols[0] - c0) < 0.01


def test_peaks_none_and_overflow(device, rng):
    assert vh.hough_peaks(np.zeros((10, 10), np.int32), threshold=1, device=device).cells.shape == (0, 2)
    acc = np.zeros((40, 40), np.int32)
    acc[::4, ::4] = 9
    pk = vh.hough_peaks(acc, threshold=1, radius=1, capacity=10, max_peaks=1000, device=device)
    assert pk.count == 100 and pk.cells.shape == (10, 2)


# ============================================================================ lines


def test_lines_recover_step_edges(device, rng):
    img, truth = _step_scene(rng, n=4)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 40).astype(np.uint8)
    raw, _, _ = _detect(vh, edges, gx, gy, device=device)
    err = _errors(raw, truth)
    assert err.max() < 0.5, err
    refined = vh.refine_lines(raw, vh.compact_edges(edges, gx=gx, gy=gy, device=device), device=device)
    err_r = _errors(refined, truth)
    assert err_r.max() < 0.06, err_r
    assert np.allclose(np.hypot(refined.lines[:, 0], refined.lines[:, 1]), 1.0)


def test_lines_recover_antialiased_cv2_lines(device, rng):
    img, truth = _ridge_scene(rng, n=5)
    gx, gy = _sobel(img)
    # edge map = the drawn pixels: their Hough peaks are the lines
    raw, _, _ = _detect(vh, (img > 90).astype(np.uint8), gx, gy, device=device)
    err = _errors(raw, truth)
    assert err.max() < 0.5, err
    # thresholded gradient: two flanks 2 px apart per line; refinement centres on the ridge
    edges = (np.hypot(gx, gy) > 0.25 * np.hypot(gx, gy).max()).astype(np.uint8)
    raw2, ep, _ = _detect(vh, edges, gx, gy, device=device)
    refined = vh.refine_lines(raw2, ep, device=device)
    err_r = _errors(refined, truth)
    assert err_r.max() < 0.25, err_r
    assert np.median(err_r) < 0.1


def test_lines_with_gating_still_accurate(device, rng):
    img, truth = _step_scene(rng, n=3)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 40).astype(np.uint8)
    lines, _, _ = _detect(vh, edges, gx, gy, gate=5.0, refine=True, device=device)
    assert _errors(lines, truth).max() < 0.06


def test_refine_equals_twin(device, rng):
    img, _ = _ridge_scene(rng, n=4)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 100).astype(np.uint8)
    ep = rh.compact_edges(edges, gx=gx, gy=gy)
    lines = rh.hough_lines(ep, edges.shape, refine=False, max_lines=8, threshold=60)
    for weights in ("gradient", "unit"):
        a = vh.refine_lines(lines, ep, weights=weights, device=device)
        b = rh.refine_lines(lines, ep, weights=weights)
        np.testing.assert_array_equal(a.support, b.support)
        np.testing.assert_array_equal(a.lines, b.lines)
    # without gradients: unit weights, no gate
    a = vh.refine_lines(lines.lines, ep.points, device=device)
    b = rh.refine_lines(lines.lines, ep.points)
    np.testing.assert_array_equal(a.lines, b.lines)


def test_hough_lines_chain_equals_twin(device, rng):
    img, truth = _step_scene(rng, n=3)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 40).astype(np.uint8)
    a = vh.hough_lines(vh.compact_edges(edges, gx=gx, gy=gy, device=device), edges.shape, gate_deg=8.0,
                       threshold=60, max_lines=8, device=device)
    b = rh.hough_lines(rh.compact_edges(edges, gx=gx, gy=gy), edges.shape, gate_deg=8.0, threshold=60, max_lines=8)
    np.testing.assert_array_equal(a.lines, b.lines)
    np.testing.assert_array_equal(a.votes, b.votes)
    assert _errors(a, truth).max() < 0.06


def test_warp_arrays_through_the_chain(device, rng):
    """Warp edge map and gradients in: device point list and count, Warp accumulators,
    host lines equal to the numpy chain's."""
    import warp as wp

    img, _ = _step_scene(rng, n=3, shape=(120, 200))
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 40).astype(np.uint8)
    put = lambda a, t: wp.array(a, dtype=t, device=device)  # noqa: E731
    wep = vh.compact_edges(put(edges, wp.uint8), gx=put(gx, wp.float32), gy=put(gy, wp.float32),
                           capacity=4000, device=device)
    pv = vh.hough_polar(put(edges, wp.uint8), device=device)
    assert isinstance(pv.votes, wp.array)
    np.testing.assert_array_equal(pv.votes.numpy(), rh.hough_polar(edges).votes)
    a = vh.hough_lines(wep, edges.shape, gate_deg=6.0, threshold=40, max_lines=6, device=device)
    ep = rh.compact_edges(edges, gx=gx, gy=gy)
    b = rh.hough_lines(ep, edges.shape, gate_deg=6.0, threshold=40, max_lines=6)
    np.testing.assert_array_equal(a.lines, b.lines)
    np.testing.assert_array_equal(a.support, b.support)


def test_merge_removes_45_degree_duplicate(device):
    edges = np.zeros((300, 300), np.uint8)
    idx = np.arange(300)
    edges[idx, idx] = 255  # y = x: slope 1 in both spaces
    dv = vh.hough_dual(vh.compact_edges(edges, device=device), edges.shape, device=device)
    assert dv.shallow.max() == dv.steep.max() == 300  # seen by both spaces
    lines = vh.hough_lines(vh.compact_edges(edges, device=device), edges.shape, threshold=50, refine=False,
                           device=device)
    assert lines.lines.shape[0] == 1 and lines.votes[0] == 300
    assert _errors(lines, [((0.0, 0.0), (299.0, 299.0))], edges.shape).max() < 0.5


def test_scale_maps_lines_to_the_original_image(rng):
    """A line found on a 1/2-size image, scaled back, passes through the mapped points."""
    small = vh.Lines(np.array([[0.6, 0.8, -30.0]]), np.array([5]))
    x = np.array([3.0, 40.0])
    y = (30.0 - 0.6 * x) / 0.8
    geo = vh.dual_geometry((50, 60))
    pk = vh.Peaks(np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), 0)
    assert vh.lines_from_peaks((pk, pk), geo, scale=2.0).lines.shape == (0, 3)
    big = vh.refine_lines(small, np.zeros((0, 2), np.int32), scale=(2.0, 2.0)).lines[0]
    X, Y = (x + 0.5) * 2 - 0.5, (y + 0.5) * 2 - 0.5
    np.testing.assert_allclose(big[0] * X + big[1] * Y + big[2], 0.0, atol=1e-12)


def test_no_edges_and_noise_only_are_normal(device, rng):
    zero = np.zeros((H, W), np.uint8)
    ep = vh.compact_edges(zero, gx=zero.astype(np.float32), gy=zero.astype(np.float32), device=device)
    lines = vh.hough_lines(ep, zero.shape, gate_deg=5.0, device=device)
    assert lines.lines.shape == (0, 3) and lines.votes.shape == (0,)
    noise = rng.integers(0, 256, (H, W)).astype(np.uint8)
    gx, gy = _sobel(noise)
    edges = (np.hypot(gx, gy) > 500).astype(np.uint8)
    ep = vh.compact_edges(edges, gx=gx, gy=gy, device=device)
    lines = vh.hough_lines(ep, edges.shape, gate_deg=5.0, threshold=20, device=device)
    assert np.isfinite(lines.lines).all() and np.isfinite(lines.support).all()
    assert np.allclose(np.hypot(lines.lines[:, 0], lines.lines[:, 1]), 1.0)


def test_cpu_equals_cuda_lines(cuda_device, rng):
    img, _ = _step_scene(rng, n=4)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 40).astype(np.uint8)
    out = []
    for dev in ("cpu", cuda_device):
        ep = vh.compact_edges(edges, gx=gx, gy=gy, device=dev)
        out.append((vh.hough_dual(ep, edges.shape, gate_deg=5.0, device=dev), vh.hough_polar(edges, device=dev),
                    vh.hough_lines(ep, edges.shape, gate_deg=5.0, threshold=60, device=dev)))
    (d0, p0, l0), (d1, p1, l1) = out
    np.testing.assert_array_equal(d0.shallow, d1.shallow)
    np.testing.assert_array_equal(d0.steep, d1.steep)
    np.testing.assert_array_equal(p0.votes, p1.votes)
    np.testing.assert_array_equal(l0.lines, l1.lines)
    np.testing.assert_array_equal(l0.support, l1.support)


# ============================================================================ bad input


def test_bad_points_shape():
    with pytest.raises(ValueError, match="`points`"):
        vh.hough_dual(np.zeros((5, 3), np.int32), (10, 10), device="cpu")


def test_bad_points_dtype():
    with pytest.raises(ValueError, match="`points`"):
        vh.hough_dual(np.zeros((5, 2), np.float32), (10, 10), device="cpu")


def test_bad_points_type():
    with pytest.raises(TypeError, match="`points`"):
        vh.hough_dual([[1, 2]], (10, 10), device="cpu")


def test_bad_points_outside_image():
    with pytest.raises(ValueError, match="`points`"):
        vh.hough_dual(np.array([[10, 2]], np.int32), (10, 10), device="cpu")


def test_bad_shape():
    with pytest.raises(TypeError, match="`shape`"):
        vh.hough_dual(np.zeros((0, 2), np.int32), 10, device="cpu")
    with pytest.raises(ValueError, match="`shape"):
        vh.hough_dual(np.zeros((0, 2), np.int32), (0, 10), device="cpu")


def test_bad_count():
    with pytest.raises(ValueError, match="`count`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), count=4, device="cpu")


def test_bad_gate_without_grads():
    with pytest.raises(ValueError, match="`gate_deg`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), gate_deg=5.0, device="cpu")


def test_bad_gate_value():
    with pytest.raises(ValueError, match="`gate_deg`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), grads=np.zeros((3, 2), np.float32), gate_deg=0.0,
                      device="cpu")


def test_bad_grads_shape():
    with pytest.raises(ValueError, match="`grads`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), grads=np.zeros((2, 2), np.float32), device="cpu")


def test_bad_slope_steps():
    with pytest.raises(ValueError, match="`slope_steps`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), slope_steps=0, device="cpu")
    with pytest.raises(TypeError, match="`slope_steps`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), slope_steps=2.5, device="cpu")


def test_bad_intercept_step():
    with pytest.raises(ValueError, match="`intercept_step`"):
        vh.hough_dual(np.zeros((3, 2), np.int32), (10, 10), intercept_step=-1.0, device="cpu")


def test_bad_polar_rho_theta():
    with pytest.raises(ValueError, match="`rho`"):
        vh.hough_polar(np.zeros((5, 5), np.uint8), rho=0.0, device="cpu")
    with pytest.raises(ValueError, match="`theta`"):
        vh.hough_polar(np.zeros((5, 5), np.uint8), theta=-0.1, device="cpu")
    with pytest.raises(ValueError, match="`max_theta`"):
        vh.hough_polar(np.zeros((5, 5), np.uint8), min_theta=1.0, max_theta=0.5, device="cpu")


def test_bad_polar_edges():
    with pytest.raises(TypeError, match="`edges`"):
        vh.hough_polar(np.zeros((5, 5), np.float32), device="cpu")


def test_bad_peaks_args():
    acc = np.zeros((5, 5), np.int32)
    with pytest.raises(ValueError, match="`threshold`"):
        vh.hough_peaks(acc, threshold=0, device="cpu")
    with pytest.raises(ValueError, match="`refine`"):
        vh.hough_peaks(acc, refine="gauss", device="cpu")
    with pytest.raises(ValueError, match="`radius`"):
        vh.hough_peaks(acc, radius=-1, device="cpu")
    with pytest.raises(TypeError, match="`votes`"):
        vh.hough_peaks(acc.astype(np.float32), device="cpu")


def test_bad_lines_from_peaks():
    geo = vh.dual_geometry((10, 10))
    pk = vh.hough_peaks(np.zeros((5, 5), np.int32), device="cpu")
    with pytest.raises(TypeError, match="`peaks`"):
        vh.lines_from_peaks(pk, geo)
    with pytest.raises(TypeError, match="`geometry`"):
        vh.lines_from_peaks(pk, "dual")
    with pytest.raises(ValueError, match="`scale`"):
        vh.lines_from_peaks((pk, pk), geo, scale=-1.0)


def test_bad_refine_args():
    pts = np.zeros((3, 2), np.int32)
    with pytest.raises(ValueError, match="`lines`"):
        vh.refine_lines(np.zeros((2, 2)), pts, device="cpu")
    with pytest.raises(ValueError, match="`lines`"):
        vh.refine_lines(np.full((1, 3), np.nan), pts, device="cpu")
    with pytest.raises(ValueError, match="`distance`"):
        vh.refine_lines(np.array([[1.0, 0.0, -1.0]]), pts, distance=0.0, device="cpu")
    with pytest.raises(ValueError, match="`weights`"):
        vh.refine_lines(np.array([[1.0, 0.0, -1.0]]), pts, weights="huber", device="cpu")
    with pytest.raises(ValueError, match="`iterations`"):
        vh.refine_lines(np.array([[1.0, 0.0, -1.0]]), pts, iterations=0, device="cpu")

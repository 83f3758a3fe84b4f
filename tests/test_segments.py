"""Line segments against references the kernels did not write.

* a brute-force float64 numpy reference written here (every point against every line, runs
  by a Python scan, moments by plain sums, the fit by ``numpy.linalg.eigh``);
* the vectorised numpy twin ``vpaccel.reference.segments`` (exact, field for field);
* analytic ground truth: segments drawn with known endpoints, gaps and lengths.
"""

import math

import cv2
import numpy as np
import pytest

import vpaccel.hough as vh
import vpaccel.reference.hough as rh
import vpaccel.reference.segments as rs
import vpaccel.segments as vs
import vpaccel.core.segments

H, W = 180, 320


# ============================================================================ helpers


def _sobel(img):
    return (cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3))


def _scene(rng, shape=(H, W), n=6):
    """Random filled polygons (step edges) on a mid-gray image, blurred a little."""
    img = np.full(shape, 110, np.uint8)
    for _ in range(n):
        c = rng.uniform([20, 20], [shape[1] - 20, shape[0] - 20])
        k = int(rng.integers(3, 6))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(15, 70, k)
        poly = np.stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)], 1).round().astype(np.int32)
        cv2.fillPoly(img, [poly], int(rng.integers(0, 256)))
    return cv2.GaussianBlur(img, (5, 5), 0)


def _edges_and_lines(rng, shape=(H, W), n=6, max_lines=40):
    img = _scene(rng, shape, n)
    gx, gy = _sobel(img)
    edges = (np.hypot(gx, gy) > 60).astype(np.uint8)
    ep = rh.compact_edges(edges, gx=gx, gy=gy)
    lines = rh.hough_lines(ep, shape, gate_deg=4.0, threshold=15, max_lines=max_lines, refine=False)
    return edges, gx, gy, ep, lines


def _assert_equal(a, b):
    assert isinstance(a, vs.Segments) and isinstance(b, vs.Segments)
    for name in vs.Segments._fields:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def _subpixel_points(pts, grads, gx, gy):
    """Devernay's positions, written here: the parabola of np.hypot(gx, gy) at the point
    and its neighbours along x (|gx| >= |gy|) or y, vertex within half a pixel."""
    mag = np.hypot(gx.astype(np.float64), gy.astype(np.float64))
    h, w = mag.shape
    out = pts.astype(np.float64).copy()
    for j, (x, y) in enumerate(pts):
        ax = abs(float(grads[j, 0])) >= abs(float(grads[j, 1]))
        if (ax and 0 < x < w - 1) or (not ax and 0 < y < h - 1):
            mm, m0, mp = (mag[y, x - 1], mag[y, x], mag[y, x + 1]) if ax else (mag[y - 1, x], mag[y, x], mag[y + 1, x])
            den = mm - 2 * m0 + mp
            if den < 0:
                out[j, 0 if ax else 1] += min(0.5, max(-0.5, 0.5 * (mm - mp) / den))
    return out


def _brute(lines, pts, grads, shape, *, distance=1.0, max_angle_deg=6.0, bin_px=1.0, max_gap=3.0, min_length=12.0,
           min_fill=0.3, max_runs=16, min_support=8, unit=False, fit_pts=None):
    """Every (line, point) pair in float64, runs by a Python scan: (line, start, end, count,
    weight, fitted line) per kept run, no de-duplication; fits on ``fit_pts`` (default the
    points)."""
    h, w = shape
    gap = int(math.floor(max_gap / bin_px + 1e-9))
    min_bins = max(1, int(math.ceil(min_length / bin_px - 1e-9)))
    nb = int(math.ceil(math.hypot(w - 1, h - 1) / bin_px)) + 2
    cos2 = math.cos(math.radians(max_angle_deg)) ** 2
    x, y = pts[:, 0].astype(np.float64), pts[:, 1].astype(np.float64)
    out = []
    for li, (a, b, c) in enumerate(vh._canonical(lines)):
        corners = [b * cx - a * cy for cx, cy in ((0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1))]
        t0 = min(corners) - 0.5 * bin_px
        ok = np.abs(a * x + b * y + c) <= distance
        wt = np.ones(len(pts), np.int64)
        if grads is not None:
            g = grads.astype(np.float64)
            gn = g[:, 0] * a + g[:, 1] * b
            ok &= gn * gn >= cos2 * (g[:, 0] ** 2 + g[:, 1] ** 2)
            if not unit:
                wt = np.rint(np.abs(gn)).astype(np.int64)
                ok &= wt > 0
        bins = np.clip(np.floor((b * x - a * y - t0) / bin_px).astype(np.int64), 0, nb - 1)
        occ = sorted(set(bins[ok].tolist()))
        runs, cur = [], None
        for k in occ:
            if cur is not None and k - cur[1] > gap + 1:
                runs.append(cur)
                cur = None
            cur = [k, k, 1] if cur is None else [cur[0], k, cur[2] + 1]
        if cur is not None:
            runs.append(cur)
        kept = [r for r in runs if r[1] - r[0] + 1 >= min_bins and r[2] >= min_fill * (r[1] - r[0] + 1)][:max_runs]
        for s, e, _ in kept:
            m = ok & (bins >= s) & (bins <= e)
            ww = wt[m].astype(np.float64)
            if ww.sum() < min_support or m.sum() < 2:
                continue
            px, py = (x[m], y[m]) if fit_pts is None else (fit_pts[m, 0], fit_pts[m, 1])
            mx, my = np.average(px, weights=ww), np.average(py, weights=ww)
            cov = np.cov(np.stack([px - mx, py - my]), aweights=ww, bias=True)
            nrm = np.linalg.eigh(cov)[1][:, 0]
            out.append((li, s, e, int(m.sum()), int(wt[m].sum()), vh._canonical(
                np.array([nrm[0], nrm[1], -(nrm[0] * mx + nrm[1] * my)]))))
    return out


# ============================================================================ references


@pytest.mark.parametrize("opts", [
    {},
    {"distance": 2.5, "max_angle_deg": 15.0},
    {"bin_px": 2.0, "max_gap": 0.0, "min_fill": 0.8},
    {"bin_px": 0.5, "min_length": 4.0, "max_runs": 2},
    {"weights": "unit"},
])
def test_equals_brute_force_reference(device, rng, opts):
    """Counts, weights, runs and fits equal a brute-force float64 reference written here."""
    edges, gx, gy, ep, lines = _edges_and_lines(rng)
    assert lines.lines.shape[0] >= 10
    seg = vs.line_segments(lines, ep, edges.shape, merge_px=0.0, device=device, **opts)
    bo = {k: v for k, v in opts.items() if k != "weights"}
    ref = _brute(lines.lines, ep.points, ep.grads, edges.shape, unit=opts.get("weights") == "unit", **bo)
    assert len(ref) >= 10 and seg.lines.shape[0] == len(ref)
    np.testing.assert_array_equal(seg.parents, [r[0] for r in ref])
    np.testing.assert_array_equal(seg.counts, [r[3] for r in ref])
    np.testing.assert_array_equal(seg.weights, [r[4] for r in ref])
    np.testing.assert_allclose(seg.lines, np.stack([r[5] for r in ref]), atol=1e-9)
    bpx = opts.get("bin_px", 1.0)
    np.testing.assert_allclose(seg.lengths, [(r[2] - r[1] + 1) * bpx for r in ref], rtol=0.05)


@pytest.mark.parametrize("opts", [
    {},
    {"distance": 2.5, "max_angle_deg": 20.0, "merge_px": 0.0},
    {"bin_px": 3.0, "max_gap": 7.0, "min_fill": 0.0, "max_runs": 1},
    {"weights": "unit", "merge_overlap": 0.0, "merge_deg": 10.0},
    {"scale": (1.6, 2.0)},
    {"subpixel": True},
    {"subpixel": True, "weights": "unit", "scale": 0.5, "bin_px": 2.0},
])
def test_warp_equals_twin(device, rng, opts):
    edges, gx, gy, ep, lines = _edges_and_lines(rng)
    opts = dict(opts)
    if opts.pop("subpixel", False):
        opts.update(gx=gx, gy=gy)
    a = vs.line_segments(lines, ep, edges.shape, device=device, **opts)
    b = rs.line_segments(lines, ep, edges.shape, **opts)
    assert a.lines.shape[0] >= 5
    _assert_equal(a, b)


def test_subpixel_fits_equal_brute_force(device, rng):
    """With the gradient images, the fits equal a float64 fit of sub-pixel positions
    computed here (to the op's 1/64-pixel fixed point), and on thinned edges (the
    detector's) they are straighter."""
    from vpaccel.reference import nms_edges

    img = _scene(rng, (H, W), 6)
    gx, gy = _sobel(img)
    edges = nms_edges(gx, gy, threshold=60)
    ep = rh.compact_edges(edges, gx=gx, gy=gy)
    lines = rh.hough_lines(ep, edges.shape, gate_deg=4.0, threshold=15, max_lines=40, refine=False)
    seg = vs.line_segments(lines, ep, edges.shape, gx=gx, gy=gy, merge_px=0.0, device=device)
    sub = _subpixel_points(ep.points, ep.grads, gx, gy)
    ref = _brute(lines.lines, ep.points, ep.grads, edges.shape, fit_pts=sub)
    assert len(ref) >= 10 and seg.lines.shape[0] == len(ref)
    np.testing.assert_array_equal(seg.counts, [r[3] for r in ref])
    got, want = seg.lines, np.stack([r[5] for r in ref])
    mid = seg.midpoints
    # same line: directions within 1e-3 rad, offsets at the midpoint within 0.01 px
    assert np.abs(got[:, 0] * want[:, 1] - got[:, 1] * want[:, 0]).max() < 1e-3
    assert np.abs(want[:, 0] * mid[:, 0] + want[:, 1] * mid[:, 1] + want[:, 2]).max() < 0.01
    plain = vs.line_segments(lines, ep, edges.shape, merge_px=0.0, device=device)
    assert np.median(seg.residuals) < 0.6 * np.median(plain.residuals)


def test_warp_equals_twin_without_gradients(device, rng):
    edges, _, _, ep, lines = _edges_and_lines(rng)
    a = vs.line_segments(lines.lines, ep.points, edges.shape, device=device)
    b = rs.line_segments(lines.lines, ep.points, edges.shape)
    assert a.lines.shape[0] >= 5
    _assert_equal(a, b)


def test_warp_equals_twin_on_random_points_and_lines(device, rng):
    """Lines through corners and borders, axis-aligned and 45-degree lines, points on
    the border, duplicate points, zero gradients: every branch of the twin's band walk."""
    shape = (61, 97)
    n = 3000
    pts = np.stack([rng.integers(0, shape[1], n), rng.integers(0, shape[0], n)], 1).astype(np.int32)
    pts[:40] = pts[40:80]  # duplicates count twice in the kernels
    pts[80:100, 0] = 0
    pts[100:120, 1] = shape[0] - 1
    ang = rng.uniform(0, 2 * np.pi, n)
    grads = (np.stack([np.cos(ang), np.sin(ang)], 1) * rng.uniform(20, 300, (n, 1))).astype(np.float32)
    grads[120:140] = 0.0
    th = np.concatenate([[0.0, np.pi / 2, np.pi / 4, 3 * np.pi / 4], rng.uniform(0, np.pi, 36)])
    through = np.concatenate([[[0, 0], [96, 60], [0, 60], [96, 0]], rng.uniform([0, 0], [96, 60], (36, 2))])
    lines = np.stack([np.cos(th), np.sin(th), -(np.cos(th) * through[:, 0] + np.sin(th) * through[:, 1])], 1)
    for opts in ({"max_angle_deg": 90.0, "min_length": 2.0}, {"weights": "unit", "max_angle_deg": 90.0,
                                                              "distance": 3.0, "min_length": 3.0}):
        a = vs.line_segments(lines, pts, shape, grads=grads, device=device, **opts)
        b = rs.line_segments(lines, pts, shape, grads=grads, **opts)
        assert a.lines.shape[0] >= 20
        _assert_equal(a, b)


def test_warp_arrays_in(device, rng):
    """Device points, gradients and count (from the Warp compaction) give the host result."""
    import warp as wp

    edges, gx, gy, ep, lines = _edges_and_lines(rng)
    put = lambda x, t: wp.array(x, dtype=t, device=device)  # noqa: E731
    wep = vh.compact_edges(put(edges, wp.uint8), gx=put(gx, wp.float32), gy=put(gy, wp.float32), device=device)
    a = vs.line_segments(lines, wep, edges.shape, device=device)
    _assert_equal(a, rs.line_segments(lines, ep, edges.shape))
    a = vs.line_segments(lines, wep, edges.shape, gx=put(gx, wp.float32), gy=put(gy, wp.float32), device=device)
    _assert_equal(a, rs.line_segments(lines, ep, edges.shape, gx=gx, gy=gy))


def test_cpu_equals_cuda(cuda_device, rng):
    edges, gx, gy, ep, lines = _edges_and_lines(rng)
    _assert_equal(vs.line_segments(lines, ep, edges.shape, device="cpu"),
                  vs.line_segments(lines, ep, edges.shape, device=cuda_device))
    _assert_equal(vs.line_segments(lines, ep, edges.shape, gx=gx, gy=gy, device="cpu"),
                  vs.line_segments(lines, ep, edges.shape, gx=gx, gy=gy, device=cuda_device))


# ============================================================================ ground truth


def _drawn(shape, segs, thickness=1):
    """Dark bars with known long edges: thinned edge points (the detector's NMS edges)."""
    from vpaccel.reference import nms_edges

    img = np.full(shape, 200, np.uint8)
    for (x1, y1, x2, y2) in segs:
        cv2.line(img, (x1, y1), (x2, y2), 40, thickness, cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (5, 5), 0)
    gx, gy = _sobel(img)
    return rh.compact_edges(nms_edges(gx, gy, threshold=60), gx=gx, gy=gy)


def test_recovers_drawn_segments(device):
    """A thick bar's two long edges: two segments, each parallel to the bar within 0.05
    degree, the two symmetric about its axis within 0.1 px, endpoints within 3 px of the
    bar's ends along it (the blur and the round caps move them)."""
    shape = (200, 300)
    x1, y1, x2, y2 = 40, 50, 260, 130
    ep = _drawn(shape, [(x1, y1, x2, y2)], thickness=9)
    lines = rh.hough_lines(ep, shape, gate_deg=4.0, threshold=30, max_lines=8, refine=False)
    seg = vs.line_segments(lines, ep, shape, device=device)
    d = np.array([x2 - x1, y2 - y1], np.float64)
    d /= np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    assert seg.lines.shape[0] == 2, seg.lengths
    offs = []
    for ln, e in zip(seg.lines, seg.endpoints):
        assert math.degrees(math.acos(min(1.0, abs(ln[:2] @ nrm)))) < 0.05
        offs.append(np.sign(ln[:2] @ nrm) * (ln[:2] @ np.array([x1, y1], np.float64) + ln[2]))
        ends = sorted([e[:2] @ d, e[2:] @ d])
        assert abs(ends[0] - np.array([x1, y1]) @ d) < 3 and abs(ends[1] - np.array([x2, y2]) @ d) < 3
    assert 4.5 < abs(offs[0]) < 7 and abs(offs[0] + offs[1]) < 0.1, offs


def test_subpixel_recovers_a_slanted_step_edge(device):
    """A step edge at a known slant and offset (area-sampled, then blurred): with sub-pixel
    positions the line is within 0.005 px of the truth along its length (0.02 px seen
    without them)."""
    from vpaccel.reference import nms_edges

    shape = (160, 240)
    ang = math.radians(7.0)  # normal of the edge
    n = np.array([math.cos(ang), math.sin(ang)])
    c = -(n @ np.array([120.3, 80.0]))
    ss = 8  # supersampled step image, area-averaged: the true edge is the line n . p + c = 0
    yy, xx = np.mgrid[0:shape[0] * ss, 0:shape[1] * ss]
    big = np.where(n[0] * ((xx + 0.5) / ss - 0.5) + n[1] * ((yy + 0.5) / ss - 0.5) + c > 0, 200.0, 50.0)
    img = big.reshape(shape[0], ss, shape[1], ss).mean(axis=(1, 3))
    img = cv2.GaussianBlur(img.astype(np.float32), (5, 5), 0)
    gx, gy = _sobel(img)
    ep = rh.compact_edges(nms_edges(gx, gy, threshold=60), gx=gx, gy=gy)
    lines = rh.hough_lines(ep, shape, gate_deg=4.0, threshold=40, max_lines=4, refine=False)
    for kw, tol in (({"gx": gx, "gy": gy}, 0.005), ({}, 0.05)):
        seg = vs.line_segments(lines, ep, shape, min_length=40.0, device=device, **kw)
        assert seg.lines.shape[0] == 1
        ln = seg.lines[0]
        for p in seg.endpoints[0].reshape(2, 2):  # the fit at its ends, against the truth
            q = p - (ln[:2] @ p + ln[2]) * ln[:2]
            assert abs(n @ q + c) < tol, (kw.keys(), n @ q + c)


def test_gaps_split_and_min_length_drops():
    """Points on y = 20 with a 3-pixel gap (joined), a 4-pixel gap (split), a short run."""
    xs = list(range(10, 40)) + list(range(43, 70)) + list(range(75, 100)) + list(range(120, 128))
    pts = np.array([[x, 20] for x in xs], np.int32)
    line = np.array([[0.0, 1.0, -20.0]])
    seg = vs.line_segments(line, pts, (40, 140), max_gap=3.0, min_length=12.0, device="cpu")
    np.testing.assert_allclose(seg.endpoints, [[9.5, 20, 69.5, 20], [74.5, 20, 99.5, 20]], atol=1e-12)
    np.testing.assert_array_equal(seg.counts, [57, 25])
    np.testing.assert_allclose(seg.lengths, [60.0, 25.0])
    np.testing.assert_allclose(seg.residuals, 0.0, atol=1e-9)
    np.testing.assert_allclose(seg.midpoints, [[39.5, 20], [87.0, 20]])
    _assert_equal(seg, rs.line_segments(line, pts, (40, 140), max_gap=3.0, min_length=12.0))
    # a sparse run fails min_fill
    sparse = np.array([[x, 20] for x in range(10, 60, 3)], np.int32)
    assert vs.line_segments(line, sparse, (40, 140), min_fill=0.5, device="cpu").lines.shape[0] == 0
    assert vs.line_segments(line, sparse, (40, 140), min_fill=0.3, device="cpu").lines.shape[0] == 1


def test_duplicate_candidates_give_one_segment(device):
    """Two candidates 0.5 degree apart on one edge: both see it, de-duplication keeps one;
    with ``merge_px=0`` both stay."""
    shape = (100, 200)
    pts = np.array([[x, 50] for x in range(20, 180)], np.int32)
    grads = np.tile(np.array([[0.0, 100.0]], np.float32), (len(pts), 1))
    t = math.radians(0.5)
    lines = np.array([[0.0, 1.0, -50.0], [-math.sin(t), math.cos(t), -(math.cos(t) * 50 - math.sin(t) * 100)]])
    seg = vs.line_segments(lines, pts, shape, grads=grads, device=device)
    assert seg.lines.shape[0] == 1 and seg.parents[0] == 0 and seg.counts[0] == 160
    np.testing.assert_allclose(seg.lines[0], [0.0, 1.0, -50.0], atol=1e-12)
    both = vs.line_segments(lines, pts, shape, grads=grads, merge_px=0.0, device=device)
    assert both.lines.shape[0] == 2
    np.testing.assert_allclose(both.lines, np.tile([0.0, 1.0, -50.0], (2, 1)), atol=1e-12)  # refitted
    _assert_equal(seg, rs.line_segments(lines, pts, shape, grads=grads))


@pytest.mark.parametrize("n", [60, 400])  # the dense and the sorted pair search
def test_dedupe_equals_brute_force(rng, n):
    """The de-duplication against a plain double loop over segment pairs, on bundles of
    near-parallel segments (hundreds in one direction, as the verticals of a photo)."""
    shape = (300, 400)
    a = vpaccel.core.segments._check_segment_args(np.zeros((1, 3)) + [0, 1, 0], shape, 1.0, 6.0, 1.0, 3.0, 12.0, 0.3, 16, "gradient",
                               1.0, 8, 1.5, 2.0, 0.5, 1.0)
    th = np.where(rng.random(n) < 0.5, rng.normal(0.0, 0.01, n) % np.pi, rng.uniform(0, np.pi, n))
    th[:5] = [0.0, np.pi - 1e-17, 1e-17, np.pi / 2, np.pi - 0.01]
    mid = rng.uniform([0, 0], [399, 299], (n, 2))
    mid[n // 2:] = mid[: n - n // 2] + rng.normal(0, 0.7, (n - n // 2, 2))  # close pairs
    nrm = np.stack([np.cos(th), np.sin(th)], 1)
    half = rng.uniform(5, 60, n)[:, None] * np.stack([nrm[:, 1], -nrm[:, 0]], 1)
    ends = np.concatenate([mid - half, mid + half], 1)
    lines = np.concatenate([nrm, -(nrm * mid).sum(1, keepdims=True)], 1)
    seg = vs.Segments(lines, ends, 2 * np.hypot(*half.T), np.full(n, 10, np.int64), rng.integers(50, 60, n),
                      np.zeros(n), np.arange(n))
    keep = np.ones(n, bool)
    for k in range(n):
        for i in range(n):
            lk, ek, ei = lines[k], ends[k], ends[i]
            if k == i or abs(lk[0] * lines[i, 0] + lk[1] * lines[i, 1]) < a.merge_cos:
                continue
            if not (seg.weights[k] > seg.weights[i] or (seg.weights[k] == seg.weights[i] and k < i)):
                continue
            if max(abs(lk[0] * ei[0] + lk[1] * ei[1] + lk[2]), abs(lk[0] * ei[2] + lk[1] * ei[3] + lk[2])) > 1.5:
                continue
            u = np.array([lk[1], -lk[0]])
            k0, k1, i0, i1 = ek[:2] @ u, ek[2:] @ u, ei[:2] @ u, ei[2:] @ u
            if min(max(k0, k1), max(i0, i1)) - max(min(k0, k1), min(i0, i1)) > 0.5 * abs(i1 - i0):
                keep[i] = False
    out = vpaccel.core.segments._dedupe(seg, a)
    assert 0 < (~keep).sum() < n
    np.testing.assert_array_equal(out.parents, np.flatnonzero(keep))


def test_gradient_gate_and_weights(device):
    """A point whose gradient is off the normal takes no part; weights are |g . n|."""
    pts = np.array([[x, 10] for x in range(0, 30)], np.int32)
    grads = np.tile(np.array([[0.0, -50.0]], np.float32), (30, 1))
    grads[::3] = [50.0, 0.0]  # along the line: gated out
    line = np.array([[0.0, 1.0, -10.0]])
    seg = vs.line_segments(line, pts, (20, 40), grads=grads, max_gap=2.0, device=device)
    assert seg.counts.tolist() == [20] and seg.weights.tolist() == [20 * 50]
    unit = vs.line_segments(line, pts, (20, 40), grads=grads, max_gap=2.0, weights="unit", device=device)
    assert unit.weights.tolist() == [20]


def test_as_lines_and_scale(device):
    pts = np.array([[x, 20] for x in range(10, 60)], np.int32)
    line = np.array([[0.0, 1.0, -20.0]])
    seg = vs.line_segments(line, pts, (40, 100), scale=2.0, device=device)
    # pixel centres map as cv2.resize maps them: X = (x + 0.5) * 2 - 0.5
    np.testing.assert_allclose(seg.endpoints, [[19.5, 40.5, 119.5, 40.5]], atol=1e-12)
    np.testing.assert_allclose(seg.lines, [[0.0, 1.0, -40.5]], atol=1e-12)
    np.testing.assert_allclose(seg.lengths, [100.0])
    ln = seg.as_lines()
    assert isinstance(ln, vh.Lines) and ln.votes.tolist() == [50] and ln.support.tolist() == [50]


def test_empty_inputs(device):
    pts = np.array([[5, 5], [6, 5]], np.int32)
    for lines, p in ((np.zeros((0, 3)), pts), (np.array([[0.0, 1.0, -5.0]]), np.zeros((0, 2), np.int32)),
                     (np.array([[1.0, 0.0, -30.0]]), pts)):
        for mod in (vs, rs):
            seg = mod.line_segments(lines, p, (20, 40), device=device)
            assert seg.lines.shape == (0, 3) and seg.endpoints.shape == (0, 4) and seg.counts.dtype == np.int64


def test_detector_stage_uses_segments():
    """The default preset's Hough stage gives segments; their lines are the stage's lines."""
    from vpaccel.detector import Detector

    img = cv2.cvtColor(_scene(np.random.default_rng(5), n=8), cv2.COLOR_GRAY2BGR)
    st = Detector(img.shape, backend="reference").run(img, upto="Hough detection")
    seg = st.data["segments"]
    assert isinstance(seg, vs.Segments) and seg.lines.shape[0] > 0
    np.testing.assert_array_equal(st.data["lines"].lines, seg.lines)


# ============================================================================ bad input


def _ok():
    return np.array([[0.0, 1.0, -5.0]]), np.array([[1, 5], [2, 5]], np.int32), (20, 30)


@pytest.mark.parametrize("mod", [vs, rs], ids=["warp", "twin"])
@pytest.mark.parametrize("kw, exc, name", [
    ({"distance": 0.0}, ValueError, "distance"),
    ({"max_angle_deg": 91.0}, ValueError, "max_angle_deg"),
    ({"bin_px": 0.1}, ValueError, "bin_px"),
    ({"max_gap": -1.0}, ValueError, "max_gap"),
    ({"min_length": -1.0}, ValueError, "min_length"),
    ({"min_fill": 1.5}, ValueError, "min_fill"),
    ({"max_runs": 0}, ValueError, "max_runs"),
    ({"max_runs": 2.0}, TypeError, "max_runs"),
    ({"weights": "area"}, ValueError, "weights"),
    ({"weight_scale": 0.0}, ValueError, "weight_scale"),
    ({"min_support": 0}, ValueError, "min_support"),
    ({"merge_deg": 100.0}, ValueError, "merge_deg"),
    ({"merge_overlap": 2.0}, ValueError, "merge_overlap"),
    ({"merge_px": -1.0}, ValueError, "merge_px"),
    ({"scale": -1.0}, ValueError, "scale"),
    ({"distance": "1"}, TypeError, "distance"),
])
def test_bad_options(mod, kw, exc, name):
    lines, pts, shape = _ok()
    with pytest.raises(exc, match=f"`{name}`"):
        mod.line_segments(lines, pts, shape, **kw)


@pytest.mark.parametrize("mod", [vs, rs], ids=["warp", "twin"])
def test_bad_lines(mod):
    _, pts, shape = _ok()
    for bad in (np.zeros((2, 2)), np.array([[np.nan, 1.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), "lines"):
        with pytest.raises(ValueError, match="`lines`"):
            mod.line_segments(bad, pts, shape)


def test_bad_warp_lines():
    import warp as wp

    _, pts, shape = _ok()
    with pytest.raises(TypeError, match="`lines`"):
        vs.line_segments(wp.zeros(3, dtype=wp.float64, device="cpu"), pts, shape)


@pytest.mark.parametrize("mod", [vs, rs], ids=["warp", "twin"])
def test_bad_points_and_shape(mod):
    lines, pts, shape = _ok()
    with pytest.raises(ValueError, match="`points`"):
        mod.line_segments(lines, np.zeros((3, 3), np.int32), shape)
    with pytest.raises(ValueError, match="`points` must lie inside"):
        mod.line_segments(lines, np.array([[40, 5]], np.int32), shape)
    with pytest.raises(ValueError, match="`grads`"):
        mod.line_segments(lines, pts, shape, grads=np.zeros((1, 2), np.float32))
    with pytest.raises(TypeError, match="`shape`"):
        mod.line_segments(lines, pts, 20)
    with pytest.raises(ValueError, match=r"`shape\[0\]`"):
        mod.line_segments(lines, pts, (0, 30))


@pytest.mark.parametrize("mod", [vs, rs], ids=["warp", "twin"])
def test_bad_gradient_images(mod):
    lines, pts, shape = _ok()
    grads = np.ones((2, 2), np.float32)
    g = np.zeros(shape, np.float32)
    with pytest.raises(ValueError, match="`gx` and `gy`"):
        mod.line_segments(lines, pts, shape, grads=grads, gx=g)
    with pytest.raises(ValueError, match="`gx`"):
        mod.line_segments(lines, pts, shape, grads=grads, gx=np.zeros((3, 3), np.float32), gy=g)
    with pytest.raises(TypeError, match="`gy`"):
        mod.line_segments(lines, pts, shape, grads=grads, gx=g, gy=g.astype(np.float64))
    with pytest.raises(ValueError, match="`grads`"):
        mod.line_segments(lines, pts, shape, gx=g, gy=g)
    with pytest.raises(ValueError, match="`gx`"):
        mod.line_segments(lines, pts, shape, grads=grads, gx=np.full(shape, np.nan, np.float32), gy=g)


def test_bad_warp_gradient_images_with_numpy_points():
    import warp as wp

    lines, pts, shape = _ok()
    g = wp.zeros(shape, dtype=wp.float32, device="cpu")
    with pytest.raises(TypeError, match="`gx`"):
        vs.line_segments(lines, pts, shape, grads=np.ones((2, 2), np.float32), gx=g, gy=g)


def test_twin_refuses_warp_points():
    import warp as wp

    lines, pts, shape = _ok()
    with pytest.raises(TypeError, match="`points`"):
        rs.line_segments(lines, wp.array(pts, dtype=wp.vec2i, device="cpu"), shape)


@pytest.mark.parametrize("nbins", [1, 7, 8, 9, 64, 701])
def test_find_runs_kernel_equals_the_twins_runs(device, rng, nbins):
    """The kernel's walk (8 bins loaded at a time, then the rest) against the twin's
    compiled runs (one line at a time), on random occupancy of every density, gaps and run
    limits."""
    import warp as wp

    from vpaccel.kernels import segments as ks
    from vpaccel.reference._segment_loops import line_runs

    L = 12
    for max_gap, min_bins, min_fill, max_runs in ((0, 1, 0.0, 16), (2, 3, 0.5, 4), (5, 1, 0.9, 1)):
        dens = rng.uniform(0.0, 1.0, size=(L, 1))
        hist = (rng.random((L, nbins)) < dens) * rng.integers(1, 5, size=(L, nbins))
        hist[0] = 0
        hist[1] = 1
        want_runs, want_n = np.zeros((L, max_runs, 2), np.int32), np.zeros(L, np.int32)
        for li in range(L):
            on = np.flatnonzero(hist[li])
            want_n[li] = line_runs(on, on.size, max_gap, min_bins, min_fill, want_runs[li], np.empty(nbins, np.int64))
        runs = wp.zeros((1, L, max_runs), dtype=wp.vec2i, device=device)  # (a batch of one frame)
        nruns = wp.zeros((1, L), dtype=wp.int32, device=device)
        wp.launch(ks.find_runs, dim=(1, L), inputs=[wp.array(hist[None].astype(np.int32), dtype=wp.int32,
                                                             device=device), max_gap, min_bins, float(min_fill),
                                                    max_runs],
                  outputs=[runs, nruns], device=device)
        got_n = nruns.numpy()[0]
        assert np.array_equal(got_n, want_n)
        got = runs.numpy()[0]
        for li in range(L):
            assert np.array_equal(got[li, :got_n[li]], want_runs[li, :got_n[li]])

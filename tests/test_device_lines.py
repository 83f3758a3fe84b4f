"""Lines from the votes to the segments on the device (vpaccel.hough.device_lines, DeviceLines
into vpaccel.segments.line_segments): bit for bit the host path's lines and segments, the
detector's result unchanged, one read-back; the duplicate removal's one-thread rest alone
equals the greedy pass; misuse is refused by name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel import hough as H
from vpaccel import segments as S
from vpaccel.core.hough import _merge_lines
from vpaccel.devices import init
from vpaccel.reference import hough as RH
from vpaccel.reference import segments as RS


def _corridor(seed: int, size=(576, 324)):
    from vpaccel.sim.render import Camera, Corridor, Pose, render

    cam = Camera.ardrone2(size[0], size[1])
    pose = Pose(x=1.5 + 0.3 * seed, y=0.15 * (seed % 3 - 1), z=1.1, yaw=0.08 * (seed % 5 - 2), pitch=0.03, roll=0.02)
    return render(Corridor(seed=seed), cam, pose, device="cpu", supersample=1).image


def _lines_image(seed: int):
    """Many long lines at every angle (near-45-degree ones are seen by both dual spaces,
    close parallel pairs give chains of duplicates) plus texture."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((240, 320), 90, np.uint8)
    for _ in range(40):
        x0, y0, x1, y1 = (int(v) for v in rng.integers(-50, 370, 4))
        cv2.line(img, (x0, y0), (x1, y1), int(rng.integers(0, 255)), int(rng.integers(1, 3)))
    for k in range(6):  # a fan of nearly equal lines: duplicates of duplicates
        cv2.line(img, (0, 100 + k), (319, 140 + 2 * k), 250, 1)
    img[180:230, 20:120] = rng.integers(0, 255, (50, 100), dtype=np.uint8)
    return img


def _edges(gray):
    import cv2

    g = cv2.GaussianBlur(gray, (5, 5), 0)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1)
    return ((np.hypot(gx, gy) > 60) * 255).astype(np.uint8), gx, gy


@pytest.fixture(scope="module")
def scenes():
    import cv2

    out = [_lines_image(s) for s in (1, 2)]
    out += [cv2.cvtColor(_corridor(s), cv2.COLOR_BGR2GRAY) for s in (3, 4)]
    return [_edges(g) for g in out]


def _on(device, *arrays):
    wp = init()
    return [wp.array(a, device=device) for a in arrays]


def _votes(ws, e, x, y, gate=4.0):
    pts = H.compact_edges(e, gx=x, gy=y, workspace=ws)
    return pts, H.hough_dual(pts.points, ws.shape, count=pts.count, grads=pts.grads, gate_deg=gate, workspace=ws)


@pytest.mark.parametrize("max_lines, threshold, refine", [(16, 15, "parabola"), (64, 10, "centroid"),
                                                          (128, 15, "none"), (4, 30, "parabola")])
def test_device_lines_equal_the_host_path_bit_for_bit(device, scenes, max_lines, threshold, refine):
    for edges, gx, gy in scenes:
        ws = H.HoughWorkspace.allocate(edges.shape, device=device, max_lines=128)
        pts, votes = _votes(ws, *_on(device, edges, gx, gy))
        # the host path: peaks of both spaces read back, then sorted, refined and merged in numpy
        pk = tuple(H.hough_peaks(acc, threshold=threshold, radius=2, max_peaks=4 * max_lines, refine=refine)
                   for acc in (votes.shallow, votes.steep))
        want = H.lines_from_peaks(pk, votes.geometry, max_lines=max_lines)
        dl = H.device_lines(votes, threshold=threshold, radius=2, max_lines=max_lines, refine=refine, workspace=ws)
        got = H._fetch_lines(ws, max_lines)
        assert got is not None and len(want.lines) > 0
        assert np.array_equal(got.lines, want.lines), np.abs(got.lines - want.lines).max()
        assert np.array_equal(got.votes, want.votes)
        # rows past the kept lines meet no pixel (the segment kernels find nothing on them)
        n = int(dl.count.numpy()[0])
        pad = dl.lines.numpy()[min(n, max_lines):]
        assert np.all(pad[:, 2] == -1e9)


def _merged(edges, gx, gy):
    """The merge tables of a many-candidate frame (threshold 10, radius 1) and their line count."""
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=128)
    _, votes = _votes(ws, *_on("cpu", edges, gx, gy))
    H.device_lines(votes, threshold=10, radius=1, max_lines=128, workspace=ws)
    return ws.merge, int(ws.merge.counts.numpy()[0, 2])  # (frame 0 of the tables' batch axis)


def test_device_lines_merge_duplicates_like_the_greedy_pass(scenes):
    """Frames whose candidates include duplicates: some lines are dropped, as the host drops them."""
    tb, n_all = _merged(*scenes[0])
    state = tb.state.numpy()[0, :n_all]
    assert (state == 2).sum() > 0 and (state == 1).sum() > 0 and (state == 0).sum() == 0


@pytest.mark.parametrize("block_dim", [1, 32, 256])
def test_the_merge_block_from_all_undecided_is_the_greedy_pass(scenes, monkeypatch, block_dim):
    """Every line undecided, the block's threads sharing out the lines (Warp's cooperative
    CPU blocks interleave them at each round's barrier, as a GPU block would run them):
    the host's greedy answer."""
    from vpaccel.kernels import peaklines as K

    wp = init()
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    for edges, gx, gy in scenes[:2]:
        tb, n_all = _merged(edges, gx, gy)
        lines, lv = tb.lines.numpy()[0, :n_all].copy(), tb.votes.numpy()[0, :n_all].copy()
        tb.state.zero_()
        cos_tol = math.cos(math.radians(1.0))
        wp.launch_tiled(K.merge_block, dim=[1], block_dim=block_dim, device="cpu",
                        inputs=[tb.views[2], tb.lines, tb.rc, cos_tol, 2.0, tb.state])
        state = tb.state.numpy()[0, :n_all]
        assert (state != 0).all()
        want, _ = _merge_lines(lines, lv.astype(np.int64), edges.shape, 1.0, 2.0, None)
        assert np.array_equal(lines[state == 1], want)


def test_segments_of_device_lines_equal_the_twins(device, scenes):
    """DeviceLines into line_segments (one read-back) against the numpy twins' chain."""
    for edges, gx, gy in scenes:
        ws = H.HoughWorkspace.allocate(edges.shape, device=device, max_lines=128)
        sws = S.SegmentWorkspace.allocate(edges.shape, device=device, max_lines=128)
        e, x, y = _on(device, edges, gx, gy)
        pts, votes = _votes(ws, e, x, y)
        dl = H.device_lines(votes, threshold=15, radius=2, max_lines=128, workspace=ws)
        got = S.line_segments(dl, pts.points, edges.shape, count=pts.count, grads=pts.grads, gx=x, gy=y,
                              workspace=sws, scale=(1.5, 1.25))
        assert not ws.overflowed and ws.total > 0
        rp = RH.compact_edges(edges, gx=gx, gy=gy)
        cand = RH.hough_lines(rp.points, edges.shape, count=rp.count, grads=rp.grads, gate_deg=4.0, threshold=15,
                              radius=2, max_lines=128, refine=False)
        want = RS.line_segments(cand, rp.points, edges.shape, count=rp.count, grads=rp.grads, gx=gx, gy=gy,
                                scale=(1.5, 1.25))
        assert len(want.lines) > 0
        for name, a, b in zip(want._fields, got, want):
            assert np.array_equal(a, b), name


def test_deferred_segments_are_read_after_the_launches(scenes):
    edges, gx, gy = scenes[2]
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=64)
    sws = S.SegmentWorkspace.allocate(edges.shape, device="cpu", max_lines=64)
    e, x, y = _on("cpu", edges, gx, gy)
    pts, votes = _votes(ws, e, x, y)
    dl = H.device_lines(votes, threshold=15, max_lines=64, workspace=ws)
    kw = dict(count=pts.count, grads=pts.grads, workspace=sws)
    pending = S.line_segments(dl, pts.points, edges.shape, defer=True, **kw)
    assert isinstance(pending, S.PendingSegments)
    first = pending.result()
    again = pending.result()  # read twice: the same (a replayed graph refreshes what it reads)
    direct = S.line_segments(dl, pts.points, edges.shape, **kw)
    assert len(first.lines) > 0
    for a, b, c in zip(first, again, direct):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_an_overflowed_point_list_gives_no_segments_and_says_so(scenes):
    edges, gx, gy = scenes[0]
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=32, capacity=50)
    sws = S.SegmentWorkspace.allocate(edges.shape, device="cpu", max_lines=32)
    pts, votes = _votes(ws, *_on("cpu", edges, gx, gy))
    dl = H.device_lines(votes, max_lines=32, workspace=ws)
    seg = S.line_segments(dl, pts.points, edges.shape, count=pts.count, grads=pts.grads, workspace=sws)
    assert ws.overflowed and len(seg.lines) == 0


def test_device_lines_misuse_is_refused_by_name(scenes):
    edges, gx, gy = scenes[0]
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=16)
    pts, votes = _votes(ws, *_on("cpu", edges, gx, gy))
    with pytest.raises(ValueError, match="max_lines"):
        H.device_lines(votes, max_lines=17, workspace=ws)
    other = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=16)
    with pytest.raises(ValueError, match="votes"):
        H.device_lines(votes, workspace=other)
    polar = H.HoughWorkspace.allocate(edges.shape, device="cpu", method="polar")
    with pytest.raises(ValueError, match="dual"):
        H.device_lines(votes, workspace=polar)
    with pytest.raises(TypeError, match="workspace"):
        H.device_lines(votes, workspace=None)
    dl = H.device_lines(votes, max_lines=16, workspace=ws)
    with pytest.raises(ValueError, match="DeviceLines"):
        S.line_segments(dl, np.zeros((3, 2), np.int32), edges.shape)
    with pytest.raises(ValueError, match="defer"):
        S.line_segments(np.array([[0.0, 1.0, -5.0]]), pts.points, edges.shape, defer=True)


@pytest.mark.parametrize("graph", [False, True])
def test_detector_default_preset_equals_the_twins(device, graph, monkeypatch):
    """The whole frame with the lines on the device: the same lines and VP as the
    OpenCV/numpy backend (graph: the device part replayed, read back once)."""
    import vpaccel

    calls = []
    real = H.device_lines
    monkeypatch.setattr(H, "device_lines", lambda *a, **k: calls.append(1) or real(*a, **k))
    frames = [_corridor(s) for s in (5, 6, 7)]
    warp = vpaccel.Detector(frames[0].shape, backend="warp", device=device, graph=graph)
    ref = vpaccel.Detector(frames[0].shape, backend="reference")
    for f in frames + frames[:1]:
        a, b = warp.detect(f), ref.detect(f)
        if device == "cpu":
            assert np.array_equal(a.lines, b.lines) and np.array_equal(a.votes, b.votes)
        else:  # CUDA: the same lines (the segment fits' float64 sums may round differently)
            assert a.lines.shape == b.lines.shape and np.allclose(a.lines, b.lines, rtol=0, atol=1e-9)
            assert np.array_equal(a.votes, b.votes)
        assert a.vp is not None and np.allclose(a.vp, b.vp, rtol=0, atol=1e-6 if device != "cpu" else 1e-9)
    # the device path ran (captured once with a graph, else every frame)
    assert len(calls) == (2 if graph else 4)


def test_a_replayed_frame_reads_back_once(monkeypatch):
    """Issue 8's "one host synchronisation per frame at most": with the graph, a frame after
    the first makes one read-back (the segments' HostMirror.read, then the device VP's without
    a second wait) and no other wait on the
    device (counted on Warp's CPU graphs; on CUDA the same calls are the only synchronisations)."""
    import vpaccel
    from vpaccel.devices import HostMirror

    wp = init()
    frames = [_corridor(s) for s in (8, 9)]
    det = vpaccel.Detector(frames[0].shape, backend="warp", device="cpu", graph=True)
    det.detect(frames[0])  # captures the graph
    counts = {"read": 0, "fetch": 0, "sync": 0, "numpy": 0}

    def counting(name, fn):
        def wrapped(*a, **k):
            counts[name] += k.get("wait", True)  # (a read that waits; the VP's comes after the segments')
            return fn(*a, **k)
        return wrapped

    monkeypatch.setattr(HostMirror, "read", counting("read", HostMirror.read))
    monkeypatch.setattr(HostMirror, "fetch", counting("fetch", HostMirror.fetch))
    monkeypatch.setattr(wp, "synchronize_device", counting("sync", wp.synchronize_device))
    monkeypatch.setattr(wp, "synchronize", counting("sync", wp.synchronize))
    monkeypatch.setattr(wp.array, "numpy", counting("numpy", wp.array.numpy))
    for f in frames:
        counts.update(read=0, fetch=0, sync=0, numpy=0)
        d = det.detect(f)
        assert d.vp is not None
        assert counts == {"read": 1, "fetch": 0, "sync": 0, "numpy": 0}, counts


# ----------------------------------------------------------------------------- property: any edge map

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def _edge_maps(draw):
    """Edge maps from blank to dense: shapes with sides 1 to 200, drawn lines at any angle,
    sprinkled noise; gradients from the drawn image."""
    import cv2

    h = draw(st.integers(1, 120))
    w = draw(st.integers(1, 200))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    img = np.full((h, w), 100, np.uint8)
    for _ in range(draw(st.integers(0, 30))):
        x0, x1 = (int(v) for v in rng.integers(-20, w + 20, 2))
        y0, y1 = (int(v) for v in rng.integers(-20, h + 20, 2))
        cv2.line(img, (x0, y0), (x1, y1), int(rng.integers(0, 256)), int(rng.integers(1, 3)))
    density = draw(st.sampled_from([0.0, 0.0, 0.01, 0.2]))
    noise = rng.random((h, w)) < density
    img[noise] = rng.integers(0, 256, int(noise.sum()), dtype=np.uint8)
    return _edges(img)


@settings(max_examples=int(__import__("os").environ.get("VPACCEL_PROPERTY_EXAMPLES", "6")) * 3, deadline=None,
          derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(maps=_edge_maps(), max_lines=st.sampled_from([1, 3, 16, 64]), threshold=st.integers(1, 40),
       radius=st.integers(0, 3), refine=st.sampled_from(["parabola", "centroid", "none"]),
       merge_px=st.sampled_from([0.0, 1.5]))
def test_any_edge_map_gives_the_host_lines_and_segments(maps, max_lines, threshold, radius, refine, merge_px):
    edges, gx, gy = maps
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=64)
    sws = S.SegmentWorkspace.allocate(edges.shape, device="cpu", max_lines=64)
    e, x, y = _on("cpu", edges, gx, gy)
    pts, votes = _votes(ws, e, x, y)
    pk = tuple(H.hough_peaks(acc, threshold=threshold, radius=radius, max_peaks=4 * max_lines, refine=refine)
               for acc in (votes.shallow, votes.steep))
    want = H.lines_from_peaks(pk, votes.geometry, max_lines=max_lines)
    dl = H.device_lines(votes, threshold=threshold, radius=radius, max_lines=max_lines, refine=refine, workspace=ws)
    got = H._fetch_lines(ws, max_lines)
    assert np.array_equal(got.lines, want.lines) and np.array_equal(got.votes, want.votes)
    seg = S.line_segments(dl, pts.points, edges.shape, count=pts.count, grads=pts.grads, gx=x, gy=y,
                          merge_px=merge_px, workspace=sws)
    host = S.line_segments(want.lines, pts.points, edges.shape, count=pts.count, grads=pts.grads, gx=x, gy=y,
                           merge_px=merge_px) if len(want.lines) else S._empty()
    for name, a, b in zip(host._fields, seg, host):
        assert np.array_equal(a, b), name

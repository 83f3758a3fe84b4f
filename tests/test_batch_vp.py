"""The batch axis of the device VP (vpaccel.vp_device, the contract of issue 8): B frames
through the batched entry points (``device_vp_batch``, ``segments_vp_batch``) equal B
separate single-frame calls exactly -- the record bit for bit, the inliers, confidence,
``sigma_px`` and the confidence features -- in the launches of one frame, captured too;
a bad ``batch`` and mismatched batches are refused by name."""

from __future__ import annotations

import types

import numpy as np
import pytest

from test_vp_device import SHAPE, _scene

B = 3


def _same_estimate(a, b):
    """Two estimates of the same frame, exactly (the reference: the single-frame call)."""
    assert (a.vp is None) == (b.vp is None)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert a.confidence == b.confidence and a.sigma_px == b.sigma_px
    if a.vp is not None:
        np.testing.assert_array_equal(a.vp, b.vp)
        np.testing.assert_array_equal(a.vp_h, b.vp_h)
    for key in ("score", "pair", "n_inliers", "share", "spread", "scale"):
        assert a.info.get(key) == b.info.get(key), key
    assert len(a.info.get("dominant", ())) == len(b.info.get("dominant", ()))
    if "quality_features" in a.info or "quality_features" in b.info:
        assert a.info["quality_features"] == b.info["quality_features"]  # (x, cov, n_support): Python floats


def _line_sets(seed: int):
    rng = np.random.default_rng(seed)
    return [_scene(rng)[:3] for _ in range(B)]


def _stack(device, sets, rows: int):
    """Frames' (lines, votes, points) as (B, rows) Warp arrays (padded with junk that the
    counts leave out) and their (B,) int32 counts."""
    import warp as wp

    rng = np.random.default_rng(99)
    out = []
    for k, dtype in ((3, wp.vec3d), (1, wp.float64), (2, wp.vec2d)):
        a = rng.normal(size=(len(sets), rows, k)) * 100.0
        for b, s in enumerate(sets):
            a[b, :len(s[0])] = np.reshape(s[len(out)], (-1, k))
        out.append(wp.array(a[..., 0] if k == 1 else a, dtype=dtype, device=device))
    out.append(wp.array([len(s[0]) for s in sets], dtype=wp.int32, device=device))
    return out


def _records(ws):
    return ws.rec.numpy().copy()


@pytest.mark.parametrize("batch", [1, B])
def test_device_vp_batch_equals_single_frames(device, batch):
    from vpaccel.vp_device import VPWorkspace, device_vp, device_vp_batch

    sets = _line_sets(5 + batch)[:batch]
    one = VPWorkspace.allocate(128, device=device, max_pair_lines=24)
    want, want_rec = [], []
    for L, votes, P in sets:
        want.append(device_vp(L, votes, points=P, image_shape=SHAPE, workspace=one, max_pair_lines=24))
        want_rec.append(_records(one)[0])
    assert sum(w.vp is not None for w in want) >= batch - 1
    ws = VPWorkspace.allocate(128, device=device, max_pair_lines=24, batch=batch)
    assert ws.batch == batch and ws.rec.shape[0] == batch and ws.rho.shape[0] == batch
    pending = device_vp_batch(*_stack(device, sets, 100), image_shape=SHAPE, workspace=ws, max_pair_lines=24)
    assert [p.frame for p in pending] == list(range(batch))
    got = [p.result() for p in pending]
    rec = _records(ws)
    for b in range(batch):
        np.testing.assert_array_equal(rec[b], want_rec[b])
        _same_estimate(got[b], want[b])


@pytest.mark.parametrize("block_dim", [32, 128])
def test_a_block_a_frame_with_cooperative_blocks(monkeypatch, block_dim):
    """Warp's cooperative CPU blocks (many threads a block, as on a GPU): the solve's B
    blocks, one a frame, each give that frame's single-frame answer."""
    import warp as wp

    from vpaccel import vp_device
    from vpaccel.vp_device import VPWorkspace, device_vp, device_vp_batch

    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    monkeypatch.setattr(vp_device, "BLOCK_DIM", block_dim)
    sets = _line_sets(30 + block_dim)
    one = VPWorkspace.allocate(128, device="cpu", max_pair_lines=24)
    want = [device_vp(L, votes, points=P, image_shape=SHAPE, workspace=one, max_pair_lines=24)
            for L, votes, P in sets]
    ws = VPWorkspace.allocate(128, device="cpu", max_pair_lines=24, batch=B)
    pending = device_vp_batch(*_stack("cpu", sets, 100), image_shape=SHAPE, workspace=ws, max_pair_lines=24)
    for p, w in zip(pending, want):
        _same_estimate(p.result(), w)


def _segment_frames(device):
    """Three rendered corridors' device segments (one frame at a time): each frame's
    segment workspace, single-frame segments_vp (the reference: estimate, record,
    confidence features) and its upstream arrays (shape, points, gx, gy, lines, Hough
    workspace)."""
    import cv2
    import warp as wp

    from vpaccel import hough as H
    from vpaccel import segments as S
    from vpaccel.vp_device import VPWorkspace, segments_vp

    from test_device_lines import _corridor, _edges

    frames = []
    for seed in (1, 4, 7):
        gray = cv2.cvtColor(_corridor(seed), cv2.COLOR_BGR2GRAY)
        e, gx, gy = _edges(gray)
        hws = H.HoughWorkspace.allocate(e.shape, device=device, method="dual", gradients=True, max_lines=48)
        sws = S.SegmentWorkspace.allocate(e.shape, device=device, max_lines=48)
        vws = VPWorkspace.allocate(sws.fits.out_lines.shape[-1], device=device, max_pair_lines=48)
        pts = H.compact_edges(e, gx=gx, gy=gy, workspace=hws)
        votes = H.hough_dual(pts.points, e.shape, count=pts.count, grads=pts.grads, gate_deg=4.0, workspace=hws)
        dl = H.device_lines(votes, threshold=25, radius=2, max_lines=48, workspace=hws)
        S.line_segments(dl, pts.points, e.shape, count=pts.count, grads=pts.grads, gx=gx, gy=gy, workspace=sws)
        est = segments_vp(sws, image_shape=e.shape, workspace=vws, max_pair_lines=48, work_scale=0.5)
        upstream = (e.shape, pts, *(wp.array(g, dtype=wp.float32, device=device) for g in (gx, gy)), dl, hws)
        frames.append((sws, est, _records(vws)[0], vws.quality.numpy()[0].copy(), upstream))
    return frames


def _stacked_tables(device, sws_list):
    """The frames' segment tables stacked as (B, ...) views of one batched packed
    allocation (the layout of a batched SegmentWorkspace), in a namespace like one."""
    import warp as wp

    from vpaccel.devices import as_batch, packed_arrays

    ft0 = sws_list[0].fits
    names = ("out_lines", "out_ends", "out_len", "out_cw")
    specs = {"info": (4, wp.int32), **{k: (getattr(ft0, k).shape[-1], getattr(ft0, k).dtype) for k in names}}
    owner, views = packed_arrays(specs, device, batch=len(sws_list))
    for b, sws in enumerate(sws_list):
        for k in specs:
            src = sws.info if k == "info" else getattr(sws.fits, k)
            wp.copy(views[k][b], as_batch(src, 1)[0])
    fits = types.SimpleNamespace(**{k: views[k] for k in names})
    return types.SimpleNamespace(info=views["info"], fits=fits, owner=owner)


@pytest.fixture(scope="module")
def segment_frames():
    return _segment_frames("cpu")


def test_segments_vp_batch_equals_single_frames(segment_frames):
    """Three corridors' segments in one batch: each frame's record, estimate and
    confidence features exactly those of its own segments_vp."""
    from vpaccel.vp_device import VPWorkspace, segments_vp_batch

    tables = _stacked_tables("cpu", [f[0] for f in segment_frames])
    h, w = SHAPE
    ws = VPWorkspace.allocate(tables.fits.out_lines.shape[1], device="cpu", max_pair_lines=48, batch=B)
    pending = segments_vp_batch(tables, image_shape=(h, w), workspace=ws, max_pair_lines=48, work_scale=0.5)
    rec, quality = _records(ws), ws.quality.numpy()
    for b, (_sws, want, want_rec, want_q, _up) in enumerate(segment_frames):
        assert want.vp is not None
        np.testing.assert_array_equal(rec[b], want_rec)
        np.testing.assert_array_equal(quality[b], want_q)
        _same_estimate(pending[b].result(), want)


def test_segments_vp_batch_of_one_takes_per_frame_and_batched_tables(segment_frames):
    """A batch of one: a per-frame SegmentWorkspace (its (N,) tables) and the same tables
    as (1, N) views give the single-frame answer."""
    from vpaccel.vp_device import VPWorkspace, segments_vp, segments_vp_batch

    sws, want, want_rec, *_ = segment_frames[1]
    ws = VPWorkspace.allocate(sws.fits.out_lines.shape[-1], device="cpu", max_pair_lines=48)
    one = _stacked_tables("cpu", [sws])
    for src in (sws, one):
        (p,) = segments_vp_batch(src, image_shape=SHAPE, workspace=ws, max_pair_lines=48, work_scale=0.5)
        _same_estimate(p.result(), want)
        np.testing.assert_array_equal(_records(ws)[0], want_rec)
        _same_estimate(segments_vp(src, image_shape=SHAPE, workspace=ws, max_pair_lines=48, work_scale=0.5), want)


def test_the_batched_segments_feed_the_batched_vp(segment_frames):
    """The chain of the batch: the three corridors' lines through the batched segments
    (vpaccel.segments.device_segments, a SegmentWorkspace of batch 3), its (3, ...) tables
    straight into segments_vp_batch: each frame's single-frame VP exactly."""
    from vpaccel import segments as S
    from vpaccel.vp_device import VPWorkspace, segments_vp_batch

    if not hasattr(S, "device_segments"):
        pytest.skip("the batched device segments (vpaccel.segments.device_segments) are not here yet")
    from test_batch_segments import _batch

    shape, points, grads, counts, gx, gy, dl = _batch([f[4] for f in segment_frames])
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=48, batch=B)
    S.device_segments(dl, points, shape, count=counts, grads=grads, gx=gx, gy=gy, workspace=sws)
    ws = VPWorkspace.allocate(sws.fits.out_lines.shape[-1], device="cpu", max_pair_lines=48, batch=B)
    pending = segments_vp_batch(sws, image_shape=shape, workspace=ws, max_pair_lines=48, work_scale=0.5)
    rec = _records(ws)
    for b, (_sws, want, want_rec, _q, _up) in enumerate(segment_frames):
        np.testing.assert_array_equal(rec[b], want_rec)
        _same_estimate(pending[b].result(), want)


def _count_calls(monkeypatch):
    """Counts of Warp launches (plain and tiled), scans, memsets and copies made from here on."""
    import warp as wp

    from vpaccel import vp_device

    counts = {"launch": 0, "launch_tiled": 0, "scan": 0, "copy": 0, "zero": 0}

    def counting(name, fn):
        def wrapped(*a, **k):
            counts[name] += 1
            return fn(*a, **k)
        return wrapped

    for name in ("launch", "launch_tiled", "copy"):
        monkeypatch.setattr(wp, name, counting(name, getattr(wp, name)))
    monkeypatch.setattr(vp_device, "exclusive_scan", counting("scan", vp_device.exclusive_scan))
    monkeypatch.setattr(wp.array, "zero_", counting("zero", wp.array.zero_))
    return counts


def test_the_launches_do_not_grow_with_the_batch(segment_frames, monkeypatch):
    """The same launches, scans, memsets and copies for 1 frame and for 3."""
    from vpaccel.vp_device import VPWorkspace, device_vp_batch, segments_vp_batch

    sets = _line_sets(7)
    seen = {}
    for batch in (1, B):
        tables = _stacked_tables("cpu", [f[0] for f in segment_frames][:batch])
        ws = VPWorkspace.allocate(tables.fits.out_lines.shape[1], device="cpu", max_pair_lines=48, batch=batch)
        inputs = _stack("cpu", sets[:batch], 100)
        counts = _count_calls(monkeypatch)
        segments_vp_batch(tables, image_shape=SHAPE, workspace=ws, max_pair_lines=48, work_scale=0.5)
        device_vp_batch(*inputs, image_shape=SHAPE, workspace=ws, max_pair_lines=48)
        seen[batch] = dict(counts)
        monkeypatch.undo()
    assert seen[1] == seen[B]
    assert seen[1]["launch"] == 11 and seen[1]["launch_tiled"] == 3 and seen[1]["scan"] == 2


def test_a_captured_batch_replays_new_frames(monkeypatch):
    """The batched entry point captured once as a (Warp CPU) graph: replays of new line
    sets written into the same input arrays give each frame's single-frame answer."""
    import warp as wp

    from vpaccel.devices import capture_launch
    from vpaccel.vp_device import VPWorkspace, device_vp, device_vp_batch

    one = VPWorkspace.allocate(128, device="cpu", max_pair_lines=24)
    ws = VPWorkspace.allocate(128, device="cpu", max_pair_lines=24, batch=B)
    inputs = _stack("cpu", _line_sets(1), 100)
    device_vp_batch(*inputs, image_shape=SHAPE, workspace=ws, max_pair_lines=24)  # loads the kernels
    with wp.ScopedCapture(device="cpu", force_module_load=False) as cap:
        pending = device_vp_batch(*inputs, image_shape=SHAPE, workspace=ws, max_pair_lines=24)
    for seed in (2, 3):
        sets = _line_sets(seed)
        for dst, src in zip(inputs, _stack("cpu", sets, 100)):
            wp.copy(dst, src)
        capture_launch(cap.graph, ws.device)
        for b, (L, votes, P) in enumerate(sets):
            want = device_vp(L, votes, points=P, image_shape=SHAPE, workspace=one, max_pair_lines=24)
            _same_estimate(pending[b].result(), want)


@pytest.mark.parametrize("bad, error", [(0, ValueError), (-1, ValueError), (1.5, TypeError), ("2", TypeError),
                                        (True, TypeError), (None, TypeError)])
def test_a_bad_batch_is_refused_by_name(bad, error):
    from vpaccel.vp_device import VPWorkspace

    with pytest.raises(error, match="batch"):
        VPWorkspace.allocate(16, device="cpu", batch=bad)


def test_mismatched_batches_are_refused_by_name(segment_frames):
    import warp as wp

    from vpaccel.vp_device import VPWorkspace, device_vp, device_vp_batch, segments_vp, segments_vp_batch

    sws = segment_frames[0][0]
    ws3 = VPWorkspace.allocate(sws.fits.out_lines.shape[-1], device="cpu", max_pair_lines=48, batch=B)
    L, votes, P = _line_sets(4)[0]
    with pytest.raises(ValueError, match="batch 3: device_vp runs one frame"):
        device_vp(L, votes, points=P, image_shape=SHAPE, workspace=ws3)
    with pytest.raises(ValueError, match="batch 3: segments_vp runs one frame"):
        segments_vp(sws, image_shape=SHAPE, workspace=ws3)
    with pytest.raises(ValueError, match="batch 3; the segments' tables are of batch 1"):
        segments_vp_batch(sws, image_shape=SHAPE, workspace=ws3)
    lines, w, pts, counts = _stack("cpu", _line_sets(4), 100)
    ws1 = VPWorkspace.allocate(64, device="cpu", max_pair_lines=48)
    with pytest.raises(ValueError, match=r"`lines` must have shape \(1, 100\)"):
        device_vp_batch(lines, w, pts, counts, image_shape=SHAPE, workspace=ws1)
    with pytest.raises(ValueError, match="holds 1 to 64"):
        device_vp_batch(lines[:1], w[:1], pts[:1], counts[:1], image_shape=SHAPE, workspace=ws1)
    ws3 = VPWorkspace.allocate(128, device="cpu", max_pair_lines=48, batch=B)
    with pytest.raises(TypeError, match="`points` must be a"):
        device_vp_batch(lines, w, w, counts, image_shape=SHAPE, workspace=ws3)
    with pytest.raises(TypeError, match="`counts` must be"):
        device_vp_batch(lines, w, pts, counts.reshape((1, B)), image_shape=SHAPE, workspace=ws3)
    with pytest.raises(TypeError, match="`counts` must be"):
        device_vp_batch(lines, w, pts, wp.zeros(B, dtype=wp.int64), image_shape=SHAPE, workspace=ws3)
    with pytest.raises(TypeError, match="camera"):
        device_vp_batch(lines, w, pts, counts, image_shape=SHAPE, workspace=ws3, camera=np.eye(3))


def test_counts_beyond_the_rows_are_clamped():
    """A count above the arrays' N rows counts N lines (each frame's row as Warp inputs
    to device_vp: the reference), a negative one none."""
    import warp as wp

    from vpaccel.vp_device import VPWorkspace, device_vp, device_vp_batch

    lines, votes, points, _ = _stack("cpu", _line_sets(12), 40)  # rows past a frame's lines: junk
    ws = VPWorkspace.allocate(64, device="cpu", max_pair_lines=24, batch=B)
    counts = wp.array([500, -3, 40], dtype=wp.int32, device="cpu")
    got = [p.result() for p in device_vp_batch(lines, votes, points, counts, image_shape=SHAPE, workspace=ws,
                                               max_pair_lines=24)]
    one = VPWorkspace.allocate(64, device="cpu", max_pair_lines=24)
    for b in (0, 2):
        want = device_vp(lines[b], votes[b], points=points[b], image_shape=SHAPE, workspace=one, max_pair_lines=24)
        assert want.inliers.shape == (40,)
        _same_estimate(got[b], want)
    assert got[1].vp is None and got[1].inliers.shape == (0,)

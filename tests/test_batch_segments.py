"""The batch axis of the device segments (vpaccel.segments.device_segments, BATCH-CONTRACT.md):
B different frames stacked into (B, ...) upstream arrays give, frame by frame, the segments of
the single-frame line_segments bit for bit, in the same launches as one frame; bad batches
and mismatched inputs are refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel import hough as H
from vpaccel import segments as S
from vpaccel.devices import init

from test_device_lines import _corridor, _edges, _on, _votes

SEEDS = (1, 4, 7)
MAX_LINES = 48
SCALE = (1.5, 1.25)


class _BatchHough:
    """What the segments read of a batch's Hough workspace: the (B, 3) counts (edge total
    at [b, 0]), the point capacity and the last frame's total (set by ``result()``)."""

    def __init__(self, counts, capacity: int):
        self.counts, self.capacity, self.total = counts, capacity, -1

    @property
    def overflowed(self) -> bool:
        return self.total > self.capacity


def _stack(rows, dtype):
    """(B, ...) Warp array of the per-frame Warp arrays ``rows`` (equal shapes), on the CPU."""
    wp = init()
    return wp.array(np.stack([r.numpy() for r in rows]), dtype=dtype, device="cpu")


@pytest.fixture(scope="module")
def frames():
    """Three rendered corridors' edge points, gradient images and device lines, each from
    its own Hough workspace (on the CPU device)."""
    import cv2

    out = []
    for seed in SEEDS:
        edges, gx, gy = _edges(cv2.cvtColor(_corridor(seed), cv2.COLOR_BGR2GRAY))
        hws = H.HoughWorkspace.allocate(edges.shape, device="cpu", max_lines=MAX_LINES)
        e, x, y = _on("cpu", edges, gx, gy)
        pts, votes = _votes(hws, e, x, y)
        dl = H.device_lines(votes, threshold=15, radius=2, max_lines=MAX_LINES, workspace=hws)
        assert not hws.overflowed
        out.append((edges.shape, pts, x, y, dl, hws))
    return out


def _batch(frames, with_grads: bool = True):
    """The frames stacked into the batched upstream arrays: points, grads, counts, gx, gy,
    and DeviceLines of (B, M) lines, (B, 1) kept counts and (B, 1) edge counts."""
    wp = init()
    shape = frames[0][0]
    points = _stack([f[1].points for f in frames], wp.vec2i)
    grads = _stack([f[1].grads for f in frames], wp.vec2f) if with_grads else None
    counts = _stack([f[5].count_views[0] for f in frames], wp.int32)  # (B, 1): the edge totals
    gx = _stack([f[2] for f in frames], wp.float32) if with_grads else None
    gy = _stack([f[3] for f in frames], wp.float32) if with_grads else None
    dls = [f[4] for f in frames]
    dl = H.DeviceLines(_stack([d.lines for d in dls], wp.vec3d), _stack([d.votes for d in dls], wp.int32),
                       _stack([d.count for d in dls], wp.int32), dls[0].max_lines,
                       _BatchHough(counts, frames[0][5].capacity))
    return shape, points, grads, counts, gx, gy, dl


def _single(frame, with_grads: bool = True, **kw):
    shape, pts, x, y, dl, _ = frame
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES)
    if not with_grads:
        return S.line_segments(dl, pts.points, shape, count=pts.count, workspace=sws, **kw)
    return S.line_segments(dl, pts.points, shape, count=pts.count, grads=pts.grads, gx=x, gy=y, workspace=sws, **kw)


def _assert_same(got, want):
    for name, a, b in zip(want._fields, got, want):
        assert a.dtype == b.dtype and np.array_equal(a, b), name


@pytest.mark.parametrize("with_grads", [True, False])
def test_a_batch_of_three_frames_equals_three_single_frames(frames, with_grads):
    shape, points, grads, counts, gx, gy, dl = _batch(frames, with_grads)
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=len(frames))
    pend = S.device_segments(dl, points, shape, count=counts, grads=grads, gx=gx, gy=gy, workspace=sws, scale=SCALE)
    assert len(pend) == len(frames) and [p.frame for p in pend] == [0, 1, 2]
    got = [p.result(wait=b == 0) for b, p in enumerate(pend)]
    for b, frame in enumerate(frames):
        want = _single(frame, with_grads, scale=SCALE)
        assert len(want.lines) > 0
        _assert_same(got[b], want)
    # the frames differ (so that a mix-up of frames would show)
    assert all(not np.array_equal(got[0].endpoints, g.endpoints) for g in got[1:])
    # the batched tables: frame b's first info[b, 3] rows are its segments
    info = sws.info.numpy()
    assert sws.info.shape == (3, 4) and sws.fits.out_lines.shape == (3, sws.capacity)
    for b in range(3):
        assert info[b, 3] == len(got[b].lines)
        assert np.array_equal(sws.fits.out_ends.numpy()[b, :info[b, 3]], got[b].endpoints)


def test_a_workspace_of_more_lines_than_the_device_lines_gives_the_same(frames):
    """The workspace's first rows of every frame (strided views of the batch) when the
    device lines are fewer than its ``max_lines``."""
    shape, points, grads, counts, gx, gy, dl = _batch(frames)
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES + 16, batch=3)
    pend = S.device_segments(dl, points, shape, count=counts, grads=grads, gx=gx, gy=gy, workspace=sws)
    for p, frame in zip(pend, frames):
        _assert_same(p.result(), _single(frame))
        assert p.total == frame[5].total > 0  # the frame's edge total


def test_a_batch_of_one_through_device_segments_equals_line_segments(frames):
    """Per-frame upstream arrays (no batch axis) are a batch of one."""
    shape, pts, x, y, dl, hws = frames[1]
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES)
    pending, = S.device_segments(dl, pts, shape, grads=pts.grads, gx=x, gy=y, workspace=sws, scale=SCALE,
                                 distance=1.5, min_length=10.0)
    _assert_same(pending.result(), _single(frames[1], scale=SCALE, distance=1.5, min_length=10.0))


def _launches(monkeypatch, run) -> int:
    """Launches, memsets and scans that ``run()`` makes in vpaccel.segments."""
    wp = init()
    calls = []
    launch, scan, zero = wp.launch, S.exclusive_scan, wp.array.zero_
    monkeypatch.setattr(wp, "launch", lambda *a, **k: (calls.append("launch"), launch(*a, **k))[1])
    monkeypatch.setattr(S, "exclusive_scan", lambda *a, **k: (calls.append("scan"), scan(*a, **k))[1])
    monkeypatch.setattr(wp.array, "zero_", lambda self: (calls.append("zero"), zero(self))[1])
    run()
    monkeypatch.undo()
    return len(calls)


def test_the_launches_do_not_grow_with_the_batch(frames, monkeypatch):
    shape, points, grads, counts, gx, gy, dl = _batch(frames)
    sws3 = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=3)
    sws1 = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES)
    pts, x, y, dl1 = frames[0][1], frames[0][2], frames[0][3], frames[0][4]
    n3 = _launches(monkeypatch, lambda: S.device_segments(dl, points, shape, count=counts, grads=grads, gx=gx, gy=gy,
                                                          workspace=sws3))
    n1 = _launches(monkeypatch, lambda: S.device_segments(dl1, pts, shape, grads=pts.grads, gx=x, gy=y,
                                                          workspace=sws1))
    assert n3 == n1 == 13  # 9 launches, 2 memsets, 2 scans


@pytest.mark.parametrize("batch, exc", [(0, ValueError), (-1, ValueError), (1.5, TypeError), ("2", TypeError),
                                        (True, TypeError)])
def test_a_bad_batch_is_refused_by_name(batch, exc):
    with pytest.raises(exc, match="batch"):
        S.SegmentWorkspace.allocate((40, 60), device="cpu", batch=batch)


def test_mismatched_batches_are_refused_by_name(frames):
    shape, points, grads, counts, gx, gy, dl = _batch(frames)
    kw = dict(count=counts, grads=grads, gx=gx, gy=gy)
    sws2 = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=2)
    with pytest.raises(ValueError, match="`points` holds 3 frame"):
        S.device_segments(dl, points, shape, workspace=sws2, **kw)
    sws3 = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=3)
    with pytest.raises(ValueError, match="DeviceLines"):
        S.device_segments(frames[0][4], points, shape, workspace=sws3, **kw)
    with pytest.raises(ValueError, match="`gx`"):
        S.device_segments(dl, points, shape, workspace=sws3, **{**kw, "gx": frames[0][2]})
    with pytest.raises(TypeError, match="`count`"):
        S.device_segments(dl, points, shape, workspace=sws3, **{**kw, "count": np.zeros((3, 1), np.int32)})
    with pytest.raises(TypeError, match="distnce"):
        S.device_segments(dl, points, shape, workspace=sws3, distnce=2.0, **kw)
    with pytest.raises(ValueError, match="batch"):  # the single-frame op runs one frame
        pts = frames[0][1]
        S.line_segments(frames[0][4], pts.points, shape, count=pts.count, workspace=sws3)
    with pytest.raises(ValueError, match="frame"):
        S.PendingSegments(sws3, dl.workspace, frame=3)


def test_a_captured_batch_replays_to_the_same_segments(frames):
    """Capturable: a CPU graph of the batch (no host synchronisation inside) replays to the
    segments of the direct run."""
    wp = init()
    shape, points, grads, counts, gx, gy, dl = _batch(frames)
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=3)
    kw = dict(count=counts, grads=grads, gx=gx, gy=gy, workspace=sws, scale=SCALE)
    direct = [p.result() for p in S.device_segments(dl, points, shape, **kw)]
    sws.packed.zero_()
    with wp.ScopedCapture(device="cpu") as cap:
        pend = S.device_segments(dl, points, shape, **kw)
    assert (sws.info.numpy()[:, 3] == 0).all()  # recorded, not run
    wp.capture_launch(cap.graph)
    for p, want in zip(pend, direct):
        _assert_same(p.result(), want)


@pytest.mark.parametrize("head", ["1", "5", "40", "middle", "max", "max+1", "1e6"])
def test_a_read_back_of_the_first_rows_gives_every_segment(frames, head):
    """A batch's read-back copies only each frame's first ``head_rows`` segments (the
    default on CUDA: ``HEAD_ROWS``); a frame with more reads the rest from the device's
    tables: the same segments as the full read-back, frame by frame, for heads under, at
    and over the frames' counts; and the head is what the read-back holds."""
    shape, points, grads, counts, gx, gy, dl = _batch(frames)
    kw = dict(count=counts, grads=grads, gx=gx, gy=gy, scale=SCALE)
    full = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=3)
    want = [p.result() for p in S.device_segments(dl, points, shape, workspace=full, **kw)]
    counts_ = sorted(len(w.lines) for w in want)
    assert counts_[0] > 40 and counts_[0] < counts_[2]  # heads of 1, 5 and 40 rows cut every frame, "middle" some
    head_rows = {"middle": counts_[2] - 1, "max": counts_[2], "max+1": counts_[2] + 1}.get(head) or int(float(head))
    sws = S.SegmentWorkspace.allocate(shape, device="cpu", max_lines=MAX_LINES, batch=3, head_rows=head_rows)
    got = [p.result(wait=b == 0) for b, p in enumerate(S.device_segments(dl, points, shape, workspace=sws, **kw))]
    for g, w in zip(got, want):
        _assert_same(g, w)
    rows = head_rows if head_rows < sws.capacity else sws.capacity
    assert sws.mirror.arrays["seg_ends"].shape == (3, rows)
    for b, w in enumerate(want):
        n = min(rows, len(w.lines))
        assert np.array_equal(sws.mirror.arrays["seg_ends"].numpy()[b, :n], w.endpoints[:n])


def test_head_rows_is_checked_by_name():
    with pytest.raises(ValueError, match="`head_rows`"):
        S.SegmentWorkspace.allocate((40, 60), device="cpu", batch=2, head_rows=-1)
    with pytest.raises(TypeError, match="`head_rows`"):
        S.SegmentWorkspace.allocate((40, 60), device="cpu", batch=2, head_rows=2.5)
    assert S.SegmentWorkspace.allocate((40, 60), device="cpu", batch=2).fits.head is None  # (CPU: every row)

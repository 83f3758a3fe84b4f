"""``Detector.detect_batch`` with a captured graph: for the default preset B frames' device
parts as one chain of batched launches (``BatchedGraph``: one workspace of batch B), for
other presets B workspaces as B branches of one graph (``BatchGraph``), replayed for every
later batch; the detections equal ``detect`` frame by frame on every device present,
through chunks, mixed inputs, conversions, a point-list growth, and without allocating
after the capture."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detector
from vpaccel.sim import Corridor, render_frame

SHAPE = (144, 256, 3)


@pytest.fixture(scope="module")
def frames():
    cam = Camera.ardrone2(SHAPE[1], SHAPE[0])
    poses = [Pose(x=1.0 + i, y=0.1 * (i % 3 - 1), z=1.1, yaw=0.1 * (i % 5 - 2)) for i in range(5)]
    return [render_frame(Corridor(seed=3 + i), cam, p, device="cpu", supersample=1).image for i, p in enumerate(poses)]


@pytest.fixture(scope="module")
def want(frames):
    plain = Detector(SHAPE, device="cpu", backend="warp", graph=False)
    return [plain.detect(f) for f in frames]


def _same(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert np.array_equal(a.lines, b.lines) and np.array_equal(a.votes, b.votes)
        assert a.vp == b.vp and a.confidence == b.confidence and a.sigma_px == b.sigma_px


def test_batches_equal_frame_by_frame_in_chunks(device, frames, want):
    """Five frames in chunks of two on two alternating workspaces of a batch of two (0-1,
    2-3, then 4 in the first again, its second slot unread): one graph each, replayed
    again."""
    if device != "cpu":  # CUDA and the CPU give the same lines and VP: compare with CUDA's own
        plain = Detector(SHAPE, device=device, backend="warp", graph=False)
        want = [plain.detect(f) for f in frames]
    det = Detector(SHAPE, device=device, backend="warp", graph=True, batch_size=2)
    for _ in range(2):
        _same(det.detect_batch(np.stack(frames)), want)
    assert sorted(det._batched) == [(0, 2), (1, 2)] and det._batch_ws == []
    assert all(g.valid() and g.ws.batch == 2 for g in det._batched.values())


def test_other_presets_run_as_branches_of_one_graph(frames):
    """A preset without batched launches (the thesis's) keeps a workspace per frame and
    captures their device parts as branches of one graph (BatchGraph)."""
    small = [f[:72, :128] for f in frames[:3]]
    plain = Detector(small[0].shape, device="cpu", backend="warp", preset="thesis", graph=False)
    det = Detector(small[0].shape, device="cpu", backend="warp", preset="thesis", graph=True, batch_size=2)
    for _ in range(2):
        _same(det.detect_batch(small), [plain.detect(f) for f in small])
    assert sorted(det._batch_graphs) == [(0, 2), (2, 1)] and len(det._batch_ws) == 4 and det._batched == {}


def test_one_replay_per_batch_then_each_frames_host_part(monkeypatch, frames, want):
    """With a camera the VP (the Manhattan step) runs on the host after the batch's one
    replay; without one the VP is in the graph and no host VP runs."""
    from vpaccel import stages
    from vpaccel._warp_stages import BatchedGraph

    for cam in (Camera.ardrone2(SHAPE[1], SHAPE[0]).K, None):
        ref = want if cam is None else [Detector(SHAPE, device="cpu", backend="warp", graph=False, camera=cam)
                                        .detect(f) for f in frames]
        det = Detector(SHAPE, device="cpu", backend="warp", graph=True, camera=cam)
        det.detect_batch(frames)  # captures
        log = []
        replay, vp = BatchedGraph.replay, stages.vp_robust
        monkeypatch.setattr(BatchedGraph, "replay", lambda self: (log.append("replay"), replay(self))[1])
        monkeypatch.setattr(stages, "vp_robust", lambda *a, **k: (log.append("vp"), vp(*a, **k))[1])
        _same(det.detect_batch(frames), ref)
        assert log == ["replay"] + (["vp"] * len(frames) if cam is not None else []), log
        monkeypatch.undo()


def test_each_chunks_host_part_runs_beside_the_next_chunks_device_part(monkeypatch, frames, want):
    from vpaccel._warp_stages import BatchedGraph

    det = Detector(SHAPE, device="cpu", backend="warp", graph=True, batch_size=2)
    log = []
    replay, finish = BatchedGraph.replay, Detector._finish_batched
    monkeypatch.setattr(BatchedGraph, "replay", lambda self: (log.append(f"device {self.ws.batch}"), replay(self))[1])
    monkeypatch.setattr(Detector, "_finish_batched",
                        lambda self, g, fs: (log.append(f"host {len(fs)}"), finish(self, g, fs))[1])
    _same(det.detect_batch(frames), want)
    assert log == ["device 2", "device 2", "host 2", "device 2", "host 2", "host 1"], log


def test_mixed_and_converted_frames(device, frames, want):
    """A list of numpy and Warp frames, RGB frames and float frames: uploaded frame by frame."""
    import warp as wp

    if device != "cpu":
        plain = Detector(SHAPE, device=device, backend="warp", graph=False)
        want = [plain.detect(f) for f in frames]
    det = Detector(SHAPE, device=device, backend="warp", graph=True)
    mixed = [wp.array(f, dtype=wp.uint8, device=device) if i % 2 else f for i, f in enumerate(frames)]
    _same(det.detect_batch(mixed), want)
    _same(det.detect_batch(wp.array(np.stack(frames), dtype=wp.uint8, device=device)), want)
    rgb = Detector(SHAPE, device=device, backend="warp", graph=True, channel_order="rgb")
    _same(rgb.detect_batch(np.stack(frames)[..., ::-1]), want)
    _same(det.detect_batch(np.stack(frames).astype(np.float32) / 255.0), want)


def test_a_batch_frame_that_overflows_grows_and_recaptures(frames, want):
    """Frames whose edge pixels overflow the batch's point list are run again alone; the
    list then grows and the next batch captures its graph again."""
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    _same(det.detect_batch(frames[:3]), want[:3])
    g = det._batched[0, 3]
    g.ws.hough.grow(16)  # every frame of the next batch overflows: each is redone alone
    assert not g.valid()
    _same(det.detect_batch(frames[:3]), want[:3])
    _same(det.detect_batch(frames[:3]), want[:3])
    assert det._batched[0, 3] is not g and det._batched[0, 3].valid()
    h, w = det.work_shape
    assert det._batched[0, 3].ws.hough.capacity == h * w


def test_a_batch_of_overflowed_and_fitting_frames_reads_each_right(frames, want):
    """A point list that holds some frames' edge pixels and not others' (and a blank frame
    of no segments): the fitting frames are read from the batch's one read-back (the
    tables' rows of the most segments of a fitting frame), the others are redone alone."""
    blank = np.zeros(SHAPE, np.uint8)
    mixed = [frames[0], blank, *frames[1:]]
    want = [want[0], Detector(SHAPE, device="cpu", backend="warp", graph=False).detect(blank), *want[1:]]
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    _same(det.detect_batch(mixed), want)
    g = det._batched[0, len(mixed)]
    totals = [p.total for p in g.segments[:len(mixed)]]
    cap = sorted(totals)[len(totals) // 2]  # the blank frame and others fit, the rest overflow
    assert totals[1] == 0 and 1 <= sum(t > cap for t in totals) <= len(totals) - 2
    g.ws.hough.grow(cap)
    _same(det.detect_batch(mixed), want)
    h, w = det.work_shape
    assert det._batched[0, len(mixed)].ws.hough.capacity == h * w  # (grown again after the overflow)


def test_replayed_batches_allocate_nothing(monkeypatch, frames):
    from test_detect import _AllocCounter

    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    det.detect_batch(frames)  # compiles, captures
    counter = _AllocCounter(monkeypatch, "cpu")
    det.detect_batch(frames)
    det.detect_batch(np.stack(frames))
    assert counter.n == 0, f"{counter.n} Warp allocations in two replayed batches"


def test_batch_and_single_frames_interleave(frames, want):
    """A batch's workspaces are its own: single frames, submitted frames and batches mix."""
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    h = det.submit(frames[4])
    _same(det.detect_batch(frames[:2]), want[:2])
    _same([h.result(), det.detect(frames[3])], [want[4], want[3]])
    _same(det.detect_batch(frames[2:4]), want[2:4])


def test_empty_and_bad_batches(frames):
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    assert det.detect_batch([]) == []
    with pytest.raises(ValueError, match="`frames` must be"):
        det.detect_batch(frames[0])
    with pytest.raises(ValueError, match="`frame` must have this detector's shape"):
        det.detect_batch([frames[0], frames[0][:, :100]])
    with pytest.raises(TypeError, match="`frames` must be"):
        det.detect_batch(7)
    assert det._batch_graphs == {} and det._batched == {}
    for bad, err in ((0, ValueError), (2.0, TypeError), (True, TypeError)):
        with pytest.raises(err, match="`batch_size`"):
            Detector(SHAPE, device="cpu", backend="warp", batch_size=bad)


def test_a_batch_larger_than_the_device_holds_runs_in_chunks_that_fit(monkeypatch, frames, want):
    from vpaccel import detector

    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    one = detector._need_bytes(det.shape, det.work_shape) + int(np.prod(det.shape))
    monkeypatch.setattr(detector, "_available_bytes", lambda device: int(2.6 * one / 0.8))
    _same(det.detect_batch(frames), want)  # room for two frames: chunks of one, alternating
    assert sorted(det._batched) == [(0, 1), (1, 1)]


@pytest.mark.parametrize("shape", [(648, 1152, 3), (400, 720, 3), (270, 720)], ids=["2x", "1.25x", "gray 1.25x"])
def test_frames_larger_than_the_working_size_are_resized_in_the_batch(shape):
    """Frames wider than the working width shrink on the device, all B in one launch (the
    2x2 and the general area kernels; colour and gray): the same detections as ``detect``."""
    cam = Camera.ardrone2(shape[1], shape[0])
    frames = [render_frame(Corridor(seed=7 + i), cam, Pose(x=1.5 + i, z=1.1, yaw=0.05 * i), device="cpu",
                           supersample=1).image for i in range(2)]
    if len(shape) == 2:
        frames = [f.mean(axis=2).astype(np.uint8) for f in frames]
    plain = Detector(shape, device="cpu", backend="warp", graph=False)
    det = Detector(shape, device="cpu", backend="warp", graph=True)
    assert det.work_shape != shape[:2]
    _same(det.detect_batch(np.stack(frames)), [plain.detect(f) for f in frames])


def test_a_device_that_refuses_the_batch_vp_kernels_falls_back_to_the_host(monkeypatch, frames):
    """A launch error of the batched device VP: one warning, then the host VP for every
    frame of the batch, the same answers as ``detect`` with the host VP."""
    from vpaccel import vp_device

    def refuse(*a, **k):
        raise RuntimeError("too many resources requested for launch")

    monkeypatch.setattr(vp_device, "segments_vp_batch", refuse)
    monkeypatch.setattr(vp_device, "segments_vp", refuse)
    plain = Detector(SHAPE, device="cpu", backend="warp", graph=False)
    with pytest.warns(RuntimeWarning, match="VP could not run on the device"):
        want = [plain.detect(f) for f in frames[:3]]
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    with pytest.warns(RuntimeWarning, match="VP could not run on the device"):
        _same(det.detect_batch(frames[:3]), want)
    g = det._batched[0, 3]
    assert g.ws.vp is None and g.vps is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no second warning: the host VP from now on
        _same(det.detect_batch(frames[:3]), want)


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("order", ["bgr", "rgb"])
def test_regression_every_batch_path_honours_channel_order(frames, order, channels):
    """Regression (hostile s7 #1): off the captured-graph path (the reference backend, Warp
    with ``graph=False``, ``profile=True``) ``detect_batch`` prepared its frames twice, so
    an RGB(A) frame's channels were swapped back and it was read as BGR. Every path, on a
    list and on one array, must equal ``detect`` frame by frame, and the BGR answer."""
    bgr = [f if channels == 3 else np.dstack([f, np.full(f.shape[:2], 200, np.uint8)]) for f in frames[:2]]
    given = [np.ascontiguousarray(f[..., [2, 1, 0, 3][:channels]]) if order == "rgb" else f for f in bgr]
    shape = bgr[0].shape
    paths = [(dict(backend="reference"), False), (dict(backend="warp", device="cpu", graph=False), False),
             (dict(backend="warp", device="cpu", graph=True), False), (dict(backend="warp", device="cpu", graph=True), True)]
    truth = {}
    for kw, profile in paths:
        kind = kw["backend"]
        if kind not in truth:  # the BGR frames on a BGR detector of this backend
            truth[kind] = [Detector(shape, **kw).detect(f) for f in bgr]
        det = Detector(shape, channel_order=order, **kw)
        single = [det.detect(f, profile=profile) for f in given]
        _same(single, truth[kind])
        _same(det.detect_batch(given, profile=profile), single)
        _same(det.detect_batch(np.stack(given), profile=profile), single)


def test_submitted_batches_equal_detect_and_alternate_workspaces(device, frames, want):
    """``submit_batch``: each handle's detections are ``detect``'s; batches alternate
    between two workspaces, a third finishes the first one's (its handle keeps them), and
    ``detect`` / ``detect_batch`` finish what is pending."""
    if device != "cpu":
        plain = Detector(SHAPE, device=device, backend="warp", graph=False)
        want = [plain.detect(f) for f in frames]
    det = Detector(SHAPE, device=device, backend="warp", graph=True, batch_size=2)
    chunks = [frames[0:2], frames[2:4], frames[4:5], frames[1:3]]
    wants = [want[0:2], want[2:4], want[4:5], want[1:3]]
    h0 = det.submit_batch(np.stack(chunks[0]))
    h1 = det.submit_batch(chunks[1])
    assert not h0.done and not h1.done and sorted(det._pending_batches) == [0, 1]
    _same(h0.result(), wants[0])  # (batch 1 still pending: the stream's order)
    h2 = det.submit_batch(chunks[2])  # back on the first workspace
    h3 = det.submit_batch(chunks[3])  # takes batch 1's workspace: batch 1 is finished first
    assert h1.done and not h3.done
    _same(h1.result(), wants[1])
    _same([det.detect(frames[0])], want[:1])  # finishes batches 2 and 3 first
    assert h2.done and h3.done and det._pending_batches == {}
    _same(h2.result(), wants[2])
    _same(h3.result(), wants[3])
    assert h3.result() is h3.result()
    h4 = det.submit_batch(chunks[0])
    _same(det.detect_batch(frames), want)
    _same(h4.result(), wants[0])


def test_submit_batch_elsewhere_runs_at_once_and_refuses_too_many(frames):
    ref = Detector(SHAPE, device="cpu", backend="reference", batch_size=2)
    h = ref.submit_batch(frames[:2])
    assert h.done
    _same(h.result(), [ref.detect(f) for f in frames[:2]])
    with pytest.raises(ValueError, match=r"at most `batch_size` \(2\) frames; got 3"):
        ref.submit_batch(frames[:3])
    assert ref.submit_batch([]).result() == []


def test_a_submitted_batch_that_overflows_beside_a_submitted_frame(frames, want):
    """A submitted batch whose frames overflow the point list is redone frame by frame when
    its result is read, while a frame submitted alone is pending on the detector's own
    workspace: both handles give ``detect``'s detections."""
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True, batch_size=3)
    _same(det.submit_batch(frames[:3]).result(), want[:3])  # on the first workspace
    det._batched[0, 3].ws.hough.grow(16)  # every frame of its next batch overflows
    hb = det.submit_batch(frames[1:4])  # the second workspace: fits
    hb0 = det.submit_batch(frames[2:5])  # the first: overflows
    hf = det.submit(frames[4])
    assert sorted(det._pending_batches) == [0, 1]
    _same(hb0.result(), want[2:5])
    h, w = det.work_shape
    assert det._batched[0, 3].ws.hough.capacity == h * w  # (it overflowed, and the list grew)
    _same([hf.result()], want[4:5])
    _same(hb.result(), want[1:4])


def test_a_submitted_batch_is_its_frames_as_submitted_and_sized_by_them(frames, want):
    """The caller's buffers may be reused once ``submit_batch`` returns: a frame that
    overflows the point list is redone from its uploaded copy, not from the caller's array
    as it is at ``result()`` (before: the next frame's detection, silently). The workspace
    holds the frames given, not ``batch_size`` of them (before: 9.6 GB for 2 frames with
    ``batch_size=1000``)."""
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True, batch_size=64)
    bufs = np.stack(frames[:2]).copy()
    det.submit_batch(bufs).result()
    g = det._batched[0, 2]
    assert g.ws.batch == 2
    g.ws.hough.grow(16)  # its next batch overflows: both frames are redone alone
    det.submit_batch(np.zeros((2, *SHAPE), np.uint8)).result()  # (the other workspace, the same size)
    handle = det.submit_batch(bufs)
    bufs[:] = frames[3]  # the next capture, into the same buffers
    _same(handle.result(), want[:2])
    h, w = det.work_shape
    assert det._batched[0, 2].ws.hough.capacity == h * w  # (it did overflow, and its list grew)


def test_a_batch_read_back_of_a_few_rows_a_frame_reads_the_rest_from_the_device(device, monkeypatch, frames, want):
    """A batch's read-back copies each frame's first segments only (``segments.HEAD_ROWS``
    on CUDA); here 8 a frame, on every device, so that every frame has more and reads the
    rest from the device's tables: the detections of ``detect``, segments and all."""
    from vpaccel import segments as S

    if device != "cpu":
        plain = Detector(SHAPE, device=device, backend="warp", graph=False)
        want = [plain.detect(f) for f in frames]
    monkeypatch.setattr(S, "_head_rows", lambda head_rows, rows, batch, dev: 8 if batch > 1 else 0)
    det = Detector(SHAPE, device=device, backend="warp", graph=True, batch_size=5)
    got = det.detect_batch(np.stack(frames))
    _same(got, want)
    (g,) = det._batched.values()
    assert g.ws.segments.fits.head is not None and g.ws.segments.mirror.arrays["seg_ends"].shape == (5, 8)
    for a, b in zip(got, want):
        assert len(b.segments.lengths) > 8
        assert all(np.array_equal(x, y) for x, y in zip(a.segments, b.segments))

"""The device part of a frame captured once as a graph and replayed (CUDA by default; on
the CPU device here through Warp's CPU graphs): the same lines and VP as the stages run
one by one, frame after frame, through a point-list growth and on every device present."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detector
from vpaccel.sim import Corridor, render_frame
from vpaccel.stages import PRESETS, Preset

SHAPE = (144, 256, 3)
PRESET_CASES = [PRESETS["default"], PRESETS["thesis"], Preset("refined", work_width=200, peak_threshold=15,
                                                               refine=True)]


@pytest.fixture(scope="module")
def frames():
    cam = Camera.ardrone2(SHAPE[1], SHAPE[0])
    poses = [Pose(x=2.0, y=0.2, z=1.1, yaw=0.1), Pose(x=4.0, y=-0.3, z=1.3, yaw=-0.2, pitch=0.05),
             Pose(x=1.0, y=0.1, z=0.9, yaw=0.25, roll=0.05)]
    return [render_frame(Corridor(seed=3 + i), cam, p, device="cpu", supersample=1).image for i, p in enumerate(poses)]


def _same(a, b):
    assert np.array_equal(a.lines, b.lines) and np.array_equal(a.votes, b.votes)
    assert a.vp == b.vp and a.confidence == b.confidence


@pytest.mark.parametrize("preset", PRESET_CASES, ids=lambda p: p.name)
def test_replayed_frames_equal_stage_by_stage(device, frames, preset):
    plain = Detector(SHAPE, device=device, preset=preset, backend="warp", graph=False)
    graphed = Detector(SHAPE, device=device, preset=preset, backend="warp", graph=True)
    for frame in frames + frames[::-1]:
        _same(graphed.detect(frame), plain.detect(frame))
    assert graphed._graph is not None and graphed._graph.valid()


def test_graph_is_captured_again_after_the_point_list_grows(device, frames):
    plain = Detector(SHAPE, device=device, backend="warp", graph=False)
    graphed = Detector(SHAPE, device=device, backend="warp", graph=True)
    _same(graphed.detect(frames[0]), plain.detect(frames[0]))
    first = graphed._graph
    graphed._buffers.hough.grow(16)  # the next frame overflows: grows again, redoes, recaptures
    assert not first.valid()
    for frame in frames:
        _same(graphed.detect(frame), plain.detect(frame))
    assert graphed._graph is not first and graphed._graph.valid()
    h, w = graphed.work_shape
    assert graphed._buffers.hough.capacity == h * w


def test_profile_and_upto_run_stage_by_stage(frames):
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    st = det.run(frames[0], upto="thresholding")
    assert "edges" in st.data and "lines" not in st.data and det._graph is None
    d = det.detect(frames[0], profile=True)
    assert set(d.timings) >= {"image resizing", "Hough detection", "vanishing point"} and det._graph is None


def test_replayed_frames_allocate_nothing(monkeypatch, frames):
    """After the frame that captures the graph, a frame allocates no Warp memory at all."""
    from test_detect import _AllocCounter

    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    det.detect(frames[0])  # compiles, captures
    counter = _AllocCounter(monkeypatch, "cpu")
    for frame in frames + frames:
        det.detect(frame)
    assert counter.n == 0, f"{counter.n} Warp allocations in {2 * len(frames)} replayed frames"


def test_warp_array_frames_and_batches_replay_too(device, frames):
    import warp as wp

    plain = Detector(SHAPE, device=device, backend="warp", graph=False)
    graphed = Detector(SHAPE, device=device, backend="warp", graph=True)
    on_dev = [wp.array(f, dtype=wp.uint8, device=device) for f in frames]
    for f, w in zip(frames, on_dev):
        _same(graphed.detect(w), plain.detect(f))
    for a, b in zip(graphed.detect_batch(on_dev), plain.detect_batch(np.stack(frames))):
        _same(a, b)


def test_submit_returns_a_handle_read_later(device, frames):
    plain = Detector(SHAPE, device=device, backend="warp", graph=False)
    det = Detector(SHAPE, device=device, backend="warp", graph=True)
    want = [plain.detect(f) for f in frames]
    h0 = det.submit(frames[0])  # (captures the graph: runs at once)
    h1 = det.submit(frames[1])  # reads frame 0 back first (its VP waits for its result), then queues frame 1
    assert not h0.done and h0._st.data.get("segments") is not None
    _same(h1.result(), want[1])
    _same(h0.result(), want[0])
    h2 = det.submit(frames[2])
    _same(det.detect(frames[0]), want[0])  # a detect finishes the pending frame first
    assert h2.done
    _same(h2.result(), want[2])


def test_submit_on_the_cpu_path_runs_at_once(frames):
    det = Detector(SHAPE, backend="reference")
    h = det.submit(frames[0])
    assert h.done and h.result().vp == det.detect(frames[0]).vp


def test_a_capture_that_fails_falls_back_to_stage_by_stage(monkeypatch, frames):
    import warp as wp

    class Refused:
        def __init__(self, *a, **k):
            pass

        def __enter__(self):
            raise RuntimeError("graph capture is not supported here")

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(wp, "ScopedCapture", Refused)
    plain = Detector(SHAPE, device="cpu", backend="warp", graph=False)
    det = Detector(SHAPE, device="cpu", backend="warp", graph=True)
    with pytest.warns(RuntimeWarning, match="could not be captured.*one by one"):
        _same(det.detect(frames[0]), plain.detect(frames[0]))
    assert det.graph is False
    _same(det.detect(frames[1]), plain.detect(frames[1]))

"""Warp detectors used from several threads at once, each with its own detector, their
first frames' graphs captured at the same moment: every answer that of a detector used
alone. A capture records the other threads' work on its device (Warp's CPU capture is
process-wide; a CUDA capture takes what is queued on its stream, the device's), so the
detectors and the renderer hold their device's capture gate shared for each frame and a
capture holds it alone (``vpaccel.devices.CaptureGate``); the CUDA variant runs where CUDA
is."""

import threading

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detector
from vpaccel.sim import Corridor, render_frame

W, H = 96, 54


def _frames(n=6):
    cam = Camera.ardrone2(W, H)
    return np.stack([render_frame(Corridor(seed=20 + i), cam, Pose(x=1.0 + 0.5 * i, z=1.2, yaw=0.04 * i),
                                  supersample=1).image for i in range(n)])


def _run(ts, timeout=10.0) -> None:
    """Start the threads, then wait for each (up to ``timeout`` seconds)."""
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout)


def _side_by_side(device: str, threads: int = 3):
    frames = _frames()
    want = [Detector((H, W, 3), backend="warp", device=device, graph=False).detect(f) for f in frames]
    start = threading.Barrier(threads)
    errors, got = [], {}

    def work(k):
        try:
            det = Detector((H, W, 3), backend="warp", device=device, graph=True, batch_size=2 + k)
            start.wait()  # the first captures of every thread at once
            out = det.detect_batch(frames) + [det.detect(f) for f in frames]
            out += det.submit_batch(frames[: 2 + k]).result()
            got[k] = out
        except Exception as exc:  # noqa: BLE001 - reported below with its thread
            errors.append((k, repr(exc)))

    ts = [threading.Thread(target=work, args=(k,), daemon=True) for k in range(threads)]
    _run(ts, 600)
    assert not any(t.is_alive() for t in ts), "a thread hung"
    assert not errors, errors
    for k, out in got.items():
        ref = want + want + want[: 2 + k]
        for i, (a, b) in enumerate(zip(out, ref)):
            assert a.vp == b.vp and np.array_equal(a.lines, b.lines) and a.confidence == b.confidence, (k, i)
    assert len(got) == threads


def test_warp_cpu_detectors_in_threads():
    _side_by_side("cpu")


def test_warp_cuda_detectors_in_threads(cuda_device):
    _side_by_side(str(cuda_device))


def test_the_capture_gate_shares_and_excludes():
    from vpaccel.devices import CaptureGate

    gate = CaptureGate()
    inside, log = threading.Barrier(2, timeout=5), []

    def reader(k):
        gate.acquire_shared()
        try:
            inside.wait()  # two readers in at once (a lock would break the barrier)
            log.append(("read", k))
        finally:
            gate.release_shared()

    _run([threading.Thread(target=reader, args=(k,), daemon=True) for k in range(2)])
    assert sorted(log) == [("read", 0), ("read", 1)]
    log.clear()

    # a capture waits for the other thread's frame; the capturing thread's own hold is set aside
    held, released = threading.Event(), threading.Event()

    def other_frame():
        gate.acquire_shared()
        held.set()
        released.wait(5)
        log.append("other frame ends")
        gate.release_shared()

    def capturing_frame():
        held.wait(5)
        gate.acquire_shared()  # this thread's own frame
        threading.Timer(0.3, released.set).start()
        with gate.exclusive():
            log.append("capture")
            gate.acquire_shared()  # (a shared hold inside its own capture does not wait)
            gate.release_shared()
        gate.release_shared()

    ts = [threading.Thread(target=other_frame, daemon=True), threading.Thread(target=capturing_frame, daemon=True)]
    _run(ts)
    assert not any(t.is_alive() for t in ts), "the capture waited for its own thread's frame"
    assert log == ["other frame ends", "capture"]


def test_two_threads_capturing_from_their_frames_take_turns():
    from vpaccel.devices import CaptureGate

    gate, order = CaptureGate(), []
    both_in = threading.Barrier(2, timeout=5)

    def frame(k):
        gate.acquire_shared()
        try:
            both_in.wait()  # both hold the gate shared, then both want to capture
            with gate.exclusive():
                order.append(("start", k))
                order.append(("end", k))
        finally:
            gate.release_shared()

    ts = [threading.Thread(target=frame, args=(k,), daemon=True) for k in range(2)]
    _run(ts)
    assert not any(t.is_alive() for t in ts), "the two captures waited on each other"
    assert [o[0] for o in order] == ["start", "end", "start", "end"]


def test_rendering_on_the_cpu_waits_for_a_cpu_capture():
    """The renderer's Warp CPU launches wait for another thread's CPU graph capture (Warp
    would record them into that graph, or refuse them): a frame rendered while a capture is
    open comes after it, and is the frame rendered alone."""
    import warp as wp

    from vpaccel.devices import capture_scope
    from vpaccel.sim import Renderer

    cam = Camera.ardrone2(W, H)
    renderer = Renderer(cam, device="cpu", supersample=1)
    pose = Pose(x=1.5, z=1.2, yaw=0.02)
    want = renderer.render(Corridor(seed=4), pose).image
    opened, close, got, errors = threading.Event(), threading.Event(), [], []
    buf = wp.zeros(16, dtype=wp.float32, device="cpu")

    def capture():
        with capture_scope(wp.get_device("cpu")), wp.ScopedCapture(device="cpu", force_module_load=False):
            buf.fill_(1.0)
            opened.set()
            close.wait(10)

    def render():
        opened.wait(10)
        try:
            got.append(renderer.render(Corridor(seed=4), pose).image)
        except Exception as exc:  # noqa: BLE001
            errors.append(repr(exc))

    ts = [threading.Thread(target=capture, daemon=True), threading.Thread(target=render, daemon=True)]
    for t in ts:
        t.start()
    opened.wait(10)
    ts[1].join(1.0)
    assert ts[1].is_alive() and not got, "the render ran inside another thread's capture"
    close.set()
    for t in ts:
        t.join(30)
    assert not errors, errors
    assert len(got) == 1 and np.array_equal(got[0], want)


def test_a_capture_is_not_starved_by_frames_in_other_threads():
    """Threads running frames back to back hold the gate shared without a gap; a waiting
    capture holds new frames back, so a new detector's first frame gets in."""
    f = _frames(1)[0]
    stop, counts = threading.Event(), [0, 0]

    def frames(k):
        d = Detector((H, W, 3), backend="warp", device="cpu", graph=False)
        while not stop.is_set():
            d.detect(f)
            counts[k] += 1

    ts = [threading.Thread(target=frames, args=(k,), daemon=True) for k in range(2)]
    for t in ts:
        t.start()
    done = threading.Event()

    def first():
        Detector((H, W, 3), backend="warp", device="cpu", graph=True).detect(f)
        done.set()

    try:
        while sum(counts) < 4:
            threading.Event().wait(0.05)
        c = threading.Thread(target=first, daemon=True)
        c.start()
        c.join(30)
        assert done.is_set(), "the capture waited behind the other threads' frames"
    finally:
        stop.set()
        for t in ts:
            t.join(30)


def test_an_interrupted_capture_wait_gives_its_holds_back():
    from vpaccel.devices import CaptureGate

    gate = CaptureGate()
    gate.acquire_shared()  # this thread's frame
    held, release = threading.Event(), threading.Event()

    def other():
        gate.acquire_shared()
        held.set()
        release.wait(10)
        gate.release_shared()

    t = threading.Thread(target=other, daemon=True)
    t.start()
    held.wait(5)
    wait = gate._cond.wait

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    gate._cond.wait = interrupted
    with pytest.raises(KeyboardInterrupt):
        with gate.exclusive():
            pytest.fail("captured while another thread held the gate")
    gate._cond.wait = wait
    assert (gate._readers, gate._writer, gate._waiting) == (2, None, 0)
    release.set()
    t.join(5)
    gate.release_shared()
    assert gate._readers == 0
    with gate.exclusive():  # and the gate works on
        assert gate._writer == threading.get_ident()


def test_detectors_made_while_another_thread_captures():
    """Warp allocations during another thread's CPU capture corrupted Warp's bookkeeping
    (glibc aborts in a hostile run): a detector's allocation holds the gate shared."""
    f = _frames(1)[0]
    stop, errors, made = threading.Event(), [], [0]

    def make():
        try:
            while not stop.is_set():
                Detector((H, W, 3), backend="warp", device="cpu", graph=False)
                made[0] += 1
        except Exception as exc:  # noqa: BLE001
            errors.append(repr(exc))

    t = threading.Thread(target=make, daemon=True)
    t.start()
    try:
        want = Detector((H, W, 3), backend="warp", device="cpu", graph=False).detect(f)
        for _ in range(6):  # each a capture
            got = Detector((H, W, 3), backend="warp", device="cpu", graph=True).detect(f)
            assert got.vp == want.vp and np.array_equal(got.lines, want.lines)
    finally:
        stop.set()
        t.join(30)
    assert not errors, errors
    assert made[0] > 0


def test_an_interrupted_read_back_is_not_a_later_frames_answer(monkeypatch):
    """A Ctrl-C in a pending frame's read-back (run by the next submit) left its handle to
    read the workspace later, when it held another frame: a wrong answer, silently. The
    handle now says so."""
    frames = _frames(3)
    det = Detector((H, W, 3), backend="warp", device="cpu", graph=True)
    det.detect(frames[2])
    h0 = det.submit(frames[0])
    finish, once = Detector._finish, [True]

    def interrupted(self, *a, **k):
        if once[0]:
            once[0] = False
            raise KeyboardInterrupt
        return finish(self, *a, **k)

    monkeypatch.setattr(Detector, "_finish", interrupted)
    with pytest.raises(KeyboardInterrupt):
        det.submit(frames[1])  # (its first step: frame 0's read-back)
    monkeypatch.setattr(Detector, "_finish", finish)
    det.detect(frames[2])
    with pytest.raises(RuntimeError, match="submit the frame again"):
        h0.result()
    want = Detector((H, W, 3), backend="warp", device="cpu", graph=False).detect(frames[0])
    again = det.submit(frames[0]).result()
    assert again.vp == want.vp and np.array_equal(again.lines, want.lines)

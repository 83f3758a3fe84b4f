"""Turns (``vpaccel.reference._turns``): the CPU path's frames take turns for their Python.

What must hold whatever the scheduling: one thread in turn at a time; the turn given up
around long native calls and while waiting for a detector or a detector's lock (never a
deadlock, with more threads than the pool has detectors, or several on one ``Detector``);
nothing changes a result (turns on or off, 1 or 8 threads: the same answers, bit for bit);
the twins called directly, outside a frame, never wait. Speed is measured in
``bench/test_pool.py``, not here.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

import vpaccel
from vpaccel import reference as R
from vpaccel.detector import POOL_SIZE, Detector
from vpaccel.reference import _turns as T


def _frame(seed: int, shape=(120, 200, 3)) -> np.ndarray:
    """Lines through a point on a textured floor (OpenCV drawing, not vpaccel)."""
    rng = np.random.default_rng(seed)
    img = np.full(shape, 40, np.uint8) + rng.integers(0, 6, shape, dtype=np.uint8)
    vp = (int(rng.integers(60, 140)), int(rng.integers(30, 80)))
    for a in np.linspace(0.4, 2 * np.pi - 0.4, 7) + rng.uniform(-0.1, 0.1, 7):
        p = (int(vp[0] + 800 * np.cos(a)), int(vp[1] + 800 * np.sin(a)))
        cv2.line(img, vp, p, (230, 230, 230), 2, cv2.LINE_AA)
    return img


@pytest.fixture(scope="module")
def frames():
    return [_frame(s) for s in range(6)]


def _key(d) -> tuple:
    """Everything a detection says, exactly (bytes of the arrays)."""
    def exact(v):
        return None if v is None else (np.asarray(v).dtype.str, np.asarray(v).shape, np.asarray(v).tobytes())

    return tuple(exact(v) for v in (d.vp, d.lines, d.votes, d.inliers, d.confidence, d.sigma_px, d.vp_h))


def _run_threads(fn, items, n: int) -> list:
    out, errors = [None] * len(items), []

    def work(k):
        try:
            for i in range(k, len(items), n):
                out[i] = fn(items[i])
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    ts = [threading.Thread(target=work, args=(k,)) for k in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in ts), "threads still running: a deadlock"
    assert not errors, errors
    return out


@pytest.mark.parametrize("n_threads", [2, 8])
def test_threads_give_the_serial_answers_bit_for_bit(frames, n_threads):
    """More threads than the pool's detectors (8 > POOL_SIZE): those waiting for a detector
    wait out of turn, and every answer equals the serial one exactly."""
    items = frames * 4
    want = [_key(vpaccel.detect(f, backend="reference")) for f in items]
    got = _run_threads(lambda f: _key(vpaccel.detect(f, backend="reference")), items, n_threads)
    assert got == want


def test_one_shared_detector_from_threads(frames):
    """Several threads on one Detector: its lock is waited for out of turn (no deadlock)."""
    det = Detector(frames[0].shape, backend="reference")
    items = frames * 3
    want = [_key(det.detect(f)) for f in items]
    assert _run_threads(lambda f: _key(det.detect(f)), items, 4) == want
    # run() and submit() too, mixed with detect()
    calls = [det.detect, lambda f: det.submit(f).result(), lambda f: det.run(f) and det.detect(f)]
    got = _run_threads(lambda i: _key(calls[i % 3](items[i])), list(range(len(items))), 3)
    assert got == want


def test_turns_off_changes_nothing(frames):
    want = [_key(vpaccel.detect(f, backend="reference")) for f in frames]
    old = T.set_enabled(False)
    try:
        assert [_key(vpaccel.detect(f, backend="reference")) for f in frames] == want
        assert _run_threads(lambda f: _key(vpaccel.detect(f, backend="reference")), frames, 2) == want
    finally:
        T.set_enabled(old)
    with pytest.raises(TypeError, match="`flag`"):
        T.set_enabled(1)


def test_one_thread_in_turn_at_a_time(frames, monkeypatch):
    """Every stage of the twins runs in turn and no two threads are in turn at once."""
    inside, most, lock = [0], [0], threading.Lock()
    seen = []
    orig = R.hough.lines_from_peaks

    def watched(*args, **kwargs):  # Python of the Hough stage: must run in turn
        seen.append(T.holds_turn())
        with lock:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        try:
            return orig(*args, **kwargs)
        finally:
            with lock:
                inside[0] -= 1

    monkeypatch.setattr(R.hough, "lines_from_peaks", watched)
    _run_threads(lambda f: vpaccel.detect(f, backend="reference"), frames * 4, 4)
    assert seen and all(seen) and most[0] == 1


def test_native_calls_run_out_of_turn(frames, monkeypatch):
    """A long native call gives the turn up: another thread takes it meanwhile."""
    took = threading.Event()
    orig = R.imgproc.cv2.GaussianBlur
    state = {"checked": False}

    def slow_blur(*args, **kwargs):
        if not state["checked"] and threading.current_thread().name == "first":
            state["checked"] = True
            assert not T.holds_turn()
            # the turn is free now: another thread can take it (within the timeout)
            other = threading.Thread(target=lambda: (T._TURN.acquire(), took.set(), T._TURN.release()))
            other.start()
            other.join(timeout=10)
        return orig(*args, **kwargs)

    monkeypatch.setattr(R.imgproc.cv2, "GaussianBlur", slow_blur)
    t = threading.Thread(target=lambda: vpaccel.detect(frames[0], backend="reference"), name="first")
    t.start()
    t.join(timeout=30)
    assert state["checked"] and took.is_set()


def test_twins_outside_a_frame_never_take_the_turn(frames):
    """Direct calls of the twins from a thread: no turn taken, none needed (they run while
    another thread holds it)."""
    gray = cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY)
    done = threading.Event()
    T._TURN.acquire()  # as if another thread's frame were in turn
    try:
        def direct():
            g = R.gaussian_blur(gray, 5)
            gx, gy = R.sobel(g, dx=1, dy=0), R.sobel(g, dx=0, dy=1)
            e = R.nms_edges(gx, gy, threshold=40.0)
            R.compact_edges(e, gx=gx, gy=gy)
            done.set()

        t = threading.Thread(target=direct)
        t.start()
        t.join(timeout=30)
        assert done.is_set()
    finally:
        T._TURN.release()


def test_frame_turn_is_reentrant_and_released_on_errors():
    assert not T.holds_turn()
    with T.frame_turn():
        assert T.holds_turn()
        with T.frame_turn():
            assert T.holds_turn()
            with T.native():
                assert not T.holds_turn()
            assert T.holds_turn()
        assert T.holds_turn()
    assert not T.holds_turn() and not T._TURN.locked()
    with pytest.raises(ZeroDivisionError):
        with T.frame_turn():
            T.released(lambda: 1 / 0)
    assert not T.holds_turn() and not T._TURN.locked()
    assert T.released(divmod, 7, 2) == (3, 1)  # outside a frame: a plain call


def test_bad_frames_from_threads_release_the_turn(frames):
    """A refused input inside a turn leaves the turn free for the next frame."""
    with pytest.raises((TypeError, ValueError)):
        vpaccel.detect(np.zeros((10, 10, 2), np.uint8), backend="reference")
    assert not T._TURN.locked()
    assert vpaccel.detect(frames[0], backend="reference") is not None


@pytest.mark.skipif(POOL_SIZE < 2, reason="a pool of one detector on a one-CPU machine")
def test_warp_frames_run_out_of_turn(frames, monkeypatch):
    """Warp's CPU frames hold no turn (their kernels release the GIL)."""
    pytest.importorskip("warp")
    seen = []
    orig = Detector._run

    def run(self, *args, **kwargs):
        seen.append(T.holds_turn())
        return orig(self, *args, **kwargs)

    monkeypatch.setattr(Detector, "_run", run)
    vpaccel.detect(frames[0], backend="warp", device="cpu")
    assert seen == [False]


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork here")
def test_a_child_forked_while_a_thread_is_in_turn_can_detect(frames):
    import os

    held, done = threading.Event(), threading.Event()

    def in_turn():
        with T.frame_turn():
            held.set()
            done.wait(30)

    t = threading.Thread(target=in_turn)
    t.start()
    try:
        assert held.wait(10)
        pid = os.fork()
        if pid == 0:  # the child: that thread does not exist here; its turn must not either
            import signal

            signal.alarm(20)  # a deadlock ends the child (SIGALRM), not the test run
            try:
                ok = vpaccel.detect(frames[0], backend="reference") is not None and not T._TURN.locked()
            finally:
                os._exit(0 if ok else 3)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
    finally:
        done.set()
        t.join()

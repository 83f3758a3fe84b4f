"""Host copies into staging memory (``vpaccel._hostcopy``): equal to ``np.copyto`` whether
they run in the calling thread or in parts on the copy pool, errors raised, and the
detector's uploads through it unchanged in their results."""

import threading
import time
import warnings

import numpy as np
import pytest

from vpaccel import _hostcopy


@pytest.fixture
def small_parts(monkeypatch):
    """Parts of 4 KiB from 16 KiB on: the pool's path for test-sized frames."""
    monkeypatch.setattr(_hostcopy, "PARALLEL_BYTES", 16 << 10)
    monkeypatch.setattr(_hostcopy, "PART_BYTES", 4 << 10)


def _spy(monkeypatch) -> set:
    """The names of the threads that run copies."""
    names, inner = set(), _hostcopy._copy_all

    def copy_all(pairs):
        names.add(threading.current_thread().name)
        inner(pairs)

    monkeypatch.setattr(_hostcopy, "_copy_all", copy_all)
    return names


@pytest.mark.parametrize("shape", [(97, 131, 3), (5, 40, 61), (3,), (1, 2000, 3)])
def test_one_frame_in_parts_equals_copyto(small_parts, monkeypatch, rng, shape):
    src = rng.integers(0, 256, shape, dtype=np.uint8)
    dst = np.zeros_like(src)
    names = _spy(monkeypatch)
    _hostcopy.copy_frames([dst], [src])
    np.testing.assert_array_equal(dst, src)
    if src.nbytes >= 16 << 10 and shape[0] >= 2:
        assert any(n.startswith("vpaccel-copy") for n in names) or _hostcopy.os.cpu_count() == 1


def test_frames_in_groups_equal_copyto(small_parts, monkeypatch, rng):
    srcs = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(9)]
    dsts = np.zeros((9, 60, 80, 3), np.uint8)
    names = _spy(monkeypatch)
    _hostcopy.copy_frames(dsts, srcs)
    np.testing.assert_array_equal(dsts, np.stack(srcs))
    assert len(names) >= min(2, _hostcopy.os.cpu_count())


def test_small_copies_stay_in_the_calling_thread(monkeypatch, rng):
    def no_pool():
        raise AssertionError("a small copy reached the copy pool")

    monkeypatch.setattr(_hostcopy, "_executor", no_pool)
    src = rng.integers(0, 256, (324, 576, 3), dtype=np.uint8)  # 0.56 MB: below PARALLEL_BYTES
    dst = np.empty_like(src)
    _hostcopy.copy_frames([dst], [src])
    np.testing.assert_array_equal(dst, src)
    dsts = np.zeros((4, 324, 576, 3), np.uint8)  # 2.2 MB in four frames
    _hostcopy.copy_frames(dsts, [src] * 4)
    np.testing.assert_array_equal(dsts, np.broadcast_to(src, dsts.shape))


def test_broadcasting_and_errors_as_copyto(small_parts, rng):
    src = rng.integers(0, 256, (200, 100, 1), dtype=np.uint8)
    dst = np.zeros((200, 100, 3), np.uint8)
    _hostcopy.copy_frames([dst], [src])  # (broadcast: copied whole, as np.copyto does)
    np.testing.assert_array_equal(dst, np.broadcast_to(src, dst.shape))
    with pytest.raises(ValueError):
        _hostcopy.copy_frames([np.zeros((200, 100, 3), np.uint8)], [np.zeros((100, 100, 3), np.uint8)])
    bad = [np.zeros((50, 100, 3), np.uint8) for _ in range(6)]
    with pytest.raises(ValueError):  # one frame of a group of the pool's does not fit
        _hostcopy.copy_frames(bad, bad[:5] + [np.zeros((10, 100, 3), np.uint8)])


def test_detect_batch_through_the_pool_equals_detect(small_parts, monkeypatch, rng):
    """The Warp CPU graph's batch upload in parts gives the detections of ``detect``."""
    from vpaccel.camera import Camera, Pose
    from vpaccel.detector import Detector
    from vpaccel.sim import Corridor, render_frame

    cam = Camera.ardrone2(160, 90)
    frames = np.stack([render_frame(Corridor(seed=3 + i), cam, Pose(x=1.0 + i, z=1.2, yaw=0.05 * i),
                                    supersample=1).image for i in range(3)])
    names = _spy(monkeypatch)
    det = Detector(frames.shape[1:], backend="warp", device="cpu", graph=True)
    got = det.detect_batch(frames) + [det.detect(f) for f in frames]
    want = [Detector(frames.shape[1:], backend="warp", device="cpu", graph=False).detect(f) for f in frames]
    for a, b in zip(got, want + want):
        assert a.vp == b.vp and np.array_equal(a.lines, b.lines)
    assert any(n.startswith("vpaccel-copy") for n in names) or _hostcopy.os.cpu_count() == 1


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork on this platform")
def test_a_forked_child_makes_its_own_pool(small_parts, rng):
    """The parent's pool threads do not exist in a forked child: its copies must not wait
    on them (they would wait for ever)."""
    import os

    src = rng.integers(0, 256, (200, 100, 3), dtype=np.uint8)
    dst = np.zeros_like(src)
    _hostcopy.copy_frames([dst], [src])  # the parent's pool exists now, its threads idle
    assert _hostcopy._pool is not None or _hostcopy._THREADS == 1
    r, w = os.pipe()
    with warnings.catch_warnings():  # (Python 3.12 warns of fork in a threaded process: the case under test)
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:  # the child: copy through the pool, report, leave at once
        try:
            out = np.zeros_like(src)
            _hostcopy.copy_frames([out], [src])
            os.write(w, b"ok" if np.array_equal(out, src) else b"no")
        finally:
            os._exit(0)
    os.close(w)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        pytest.fail("the forked child's copy hung on the parent's pool")
    assert os.read(r, 2) == b"ok"
    os.close(r)


def test_overlapping_and_non_array_sources_as_copyto(small_parts):
    a = np.arange(6000, dtype=np.uint8).reshape(200, 30)
    want = a.copy()
    np.copyto(want, want[::-1])
    _hostcopy.copy_frames([a], [a[::-1]])  # (overlap: numpy's own copy, not parts)
    np.testing.assert_array_equal(a, want)
    d = np.zeros((200, 100), np.uint8)
    _hostcopy.copy_frames([d], [9])
    assert (d == 9).all()


def test_copies_after_the_pool_refuses_work(small_parts, monkeypatch, rng):
    """At interpreter shutdown the pool takes no new work: the calling thread copies it all."""
    class Closed:
        def submit(self, *a, **k):
            raise RuntimeError("cannot schedule new futures after shutdown")

    monkeypatch.setattr(_hostcopy, "_executor", lambda: Closed())
    src = rng.integers(0, 256, (300, 100, 3), dtype=np.uint8)
    dst = np.zeros_like(src)
    _hostcopy.copy_frames([dst], [src])
    np.testing.assert_array_equal(dst, src)

"""``vpaccel.processes.DetectorProcesses``: worker processes give the answers of
:func:`vpaccel.detect` in process, from several threads, and refuse bad input the same way."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import vpaccel
from vpaccel.camera import Camera, Pose
from vpaccel.processes import DetectorProcesses
from vpaccel.sim import Corridor, render_frame


@pytest.fixture(scope="module")
def frames():
    cam = Camera.ardrone2(320, 180)
    out = [render_frame(Corridor(seed=s), cam, Pose(x=2.0, y=0.1 * s, z=1.2, yaw=0.05 * s), device="cpu").image
           for s in range(4)]
    return out + [np.zeros((180, 320, 3), np.uint8)]


@pytest.fixture(scope="module")
def pool():
    with DetectorProcesses(processes=2, backend="reference") as p:
        yield p


def _same(a, b):
    assert (a.vp is None) == (b.vp is None)
    if a.vp is not None:
        assert a.vp == b.vp  # the same computation: bit for bit
        np.testing.assert_array_equal(a.lines, b.lines)
        assert a.confidence == b.confidence


def test_answers_equal_detect_in_process(pool, frames):
    want = [vpaccel.detect(f, backend="reference") for f in frames]
    got = list(pool.map(frames))
    assert len(got) == len(frames) and pool.processes == 2
    for a, b in zip(got, want):
        _same(a, b)
    assert sum(d.vp is not None for d in got) >= 3


def test_threads_share_the_workers(pool, frames):
    want = [vpaccel.detect(f, backend="reference") for f in frames]
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(pool.detect, frames * 3))
    for a, b in zip(got, want * 3):
        _same(a, b)


def test_other_shapes_and_gray_frames(pool, frames):
    big = np.ascontiguousarray(np.concatenate([frames[0], frames[1]], axis=1))  # a larger buffer
    gray = frames[2][:, :, 1].copy()
    for f in (big, gray, frames[0][::2, ::2]):
        _same(pool.detect(f), vpaccel.detect(f, backend="reference"))


def test_bad_input_is_refused_as_in_process(pool):
    for bad in (np.zeros((10, 10, 2), np.uint8), "frame.png", np.zeros((0, 5), np.uint8)):
        with pytest.raises((TypeError, ValueError)) as e_in:
            vpaccel.detect(bad, backend="reference")
        with pytest.raises(type(e_in.value), match="image"):
            pool.detect(bad)
    assert pool.detect(np.zeros((30, 40), np.uint8)).vp is None  # the workers survive


def test_options_are_checked():
    with pytest.raises(ValueError, match="device"):
        DetectorProcesses(processes=1, device="cuda")
    with pytest.raises(TypeError, match="unexpected"):
        DetectorProcesses(processes=1, colour="red")
    with pytest.raises((TypeError, ValueError), match="processes"):
        DetectorProcesses(processes=0)


def test_close_ends_the_workers(frames):
    p = DetectorProcesses(processes=1, preset="default")
    procs = [w for w, _ in p._workers]
    _same(p.detect(frames[0]), vpaccel.detect(frames[0]))
    p.close()
    p.close()
    assert not any(w.is_alive() for w in procs)
    with pytest.raises(RuntimeError, match="closed"):
        p.detect(frames[0])

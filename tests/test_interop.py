"""Arrays of other libraries go in without a copy: DLPack (CPU here; CUDA where present),
PyTorch (where installed), ``__cuda_array_interface__`` (CUDA); and ``detect_batch``."""

from __future__ import annotations

import numpy as np
import pytest

import vpaccel
from vpaccel.detector import Detector
from vpaccel.devices import as_array


class DLPackOnly:
    """An array that offers nothing but the DLPack protocol (as JAX or CuPy would)."""

    def __init__(self, a: np.ndarray):
        self._a = a

    def __dlpack__(self, **kw):
        return self._a.__dlpack__(**kw)

    def __dlpack_device__(self):
        return self._a.__dlpack_device__()


@pytest.fixture(scope="module")
def frame():
    from vpaccel.camera import Camera, Pose
    from vpaccel.sim import Corridor, render_frame

    return render_frame(Corridor(seed=3), Camera.ardrone2(256, 144), Pose(x=2.0, y=0.2, z=1.1, yaw=0.1),
                        device="cpu", supersample=1).image


def test_dlpack_cpu_array_is_shared_not_copied(frame):
    out = as_array(DLPackOnly(frame))
    assert isinstance(out, np.ndarray) and np.shares_memory(out, frame)


def test_detect_takes_a_dlpack_array(frame):
    ref = vpaccel.detect(frame, backend="reference")
    got = vpaccel.detect(DLPackOnly(frame), backend="reference")
    assert got.vp == ref.vp and np.array_equal(got.lines, ref.lines)


def test_torch_cpu_tensor(frame):
    torch = pytest.importorskip("torch")
    t = torch.from_numpy(frame)
    out = as_array(t)
    assert isinstance(out, np.ndarray) and np.shares_memory(out, frame)
    assert vpaccel.detect(t, backend="reference").vp == vpaccel.detect(frame, backend="reference").vp


@pytest.mark.cuda
def test_torch_and_cupy_cuda_arrays_stay_on_the_device(frame):
    if not vpaccel.cuda_devices():
        pytest.skip("no CUDA device present")
    import warp as wp

    ref = vpaccel.detect(frame, device="cuda")
    torch = pytest.importorskip("torch")
    t = torch.from_numpy(frame).cuda()
    w = as_array(t)
    assert isinstance(w, wp.array) and w.ptr == t.data_ptr()
    got = vpaccel.detect(t)
    assert got.backend == "warp" and got.vp == ref.vp
    cupy = pytest.importorskip("cupy")
    c = cupy.asarray(frame)
    w = as_array(c)
    assert isinstance(w, wp.array) and w.ptr == c.data.ptr
    assert vpaccel.detect(c).vp == ref.vp


def test_detect_batch_equals_detect_per_frame(frame):
    det = Detector(frame.shape, backend="reference")
    frames = np.stack([frame, frame[::-1].copy(), np.zeros_like(frame)])
    out = det.detect_batch(frames)
    assert [d.vp for d in out] == [det.detect(f).vp for f in frames]
    assert [d.vp for d in det.detect_batch(list(frames))] == [d.vp for d in out]


def test_detect_batch_bad_input(frame):
    det = Detector(frame.shape, backend="reference")
    with pytest.raises(ValueError, match="`frames` must be"):
        det.detect_batch(frame)
    with pytest.raises(TypeError, match="`frames` must be"):
        det.detect_batch(42)

"""``Detector.detect_batch`` (B frames' device parts as one captured graph of B branches)
against the same frames one by one, frames per second: pytest-benchmark group ``batch``.

Cases: on CUDA (where present) 576x324 frames, B = 1, 16, 64, frames on the device and
from numpy; on Warp's CPU device (graphs on, for the smoke run of CI) one small case.
Each case times one batch call and then checks every detection against ``detect``'s.
``extra_info["fps"]`` is B over the median. The same numbers as a table:
``python bench/batch_time.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detector
from vpaccel.sim import Corridor, render_frame


def _cases():
    from vpaccel.devices import cuda_devices

    cases = [("cpu", "160x90", 4, "numpy")]
    for dev in cuda_devices()[:1]:
        cases += [(dev, "576x324", b, src) for b in (1, 16, 64) for src in ("device", "numpy")]
    return cases


def pytest_generate_tests(metafunc):
    if "batch_case" in metafunc.fixturenames:
        cases = _cases()
        metafunc.parametrize("batch_case", cases, ids=["-".join(map(str, c)) for c in cases])


def _frames(device: str, size: str, n: int) -> np.ndarray:
    w, h = (int(v) for v in size.split("x"))
    cam = Camera.ardrone2(w, h)
    made = [render_frame(Corridor(seed=11 + i), cam, Pose(x=1.5 + 0.4 * i, y=0.25 * np.sin(i), z=1.2,
                                                          yaw=0.12 * np.cos(1.7 * i)),
                         device=device, supersample=1).image for i in range(min(n, 16))]
    return np.stack([made[i % len(made)] for i in range(n)])


def test_detect_batch(benchmark, batch_case):
    import warp as wp

    device, size, b, source = batch_case
    host = _frames(device, size, b)
    frames = host if source == "numpy" else wp.array(host, dtype=wp.uint8, device=device)
    det = Detector(host.shape[1:], device=device, backend="warp", graph=True, batch_size=b)
    det.detect_batch(frames)  # compiles, captures

    def run():
        out = det.detect_batch(frames)
        wp.synchronize_device(device)
        return out

    benchmark.group = "batch"
    got = benchmark.pedantic(run, rounds=5 if device == "cpu" else 30, iterations=1, warmup_rounds=1)
    benchmark.extra_info.update({"device": device, "size": size, "batch": b, "source": source})
    if benchmark.stats is not None:
        benchmark.extra_info["fps"] = b / benchmark.stats.stats.median
    single = Detector(host.shape[1:], device=device, backend="warp", graph=True)
    for d, f in zip(got, host):
        want = single.detect(f)
        assert d.vp == want.vp and np.array_equal(d.lines, want.lines)

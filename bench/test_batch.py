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
from batch_time import _frames  # (bench/ is on the path: pytest puts the test file's folder there)

from vpaccel.detector import Detector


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


def test_detect_batch(benchmark, batch_case):
    import warp as wp

    device, size, b, source = batch_case
    w, h = (int(v) for v in size.split("x"))
    host = _frames(w, h, b, device)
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

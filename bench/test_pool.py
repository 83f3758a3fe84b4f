"""Threads on the CPU path: :func:`vpaccel.detect`'s detector pool against one shared detector.

Each case runs one batch of ``BATCH`` rendered 576x324 corridor frames (default preset,
``backend="reference"``, the path ``auto`` takes on a CPU-only machine) from ``threads``
Python threads:

* ``pool``: every thread calls ``vpaccel.detect(frame)``, which lends each thread its own
  detector of the shape (up to :data:`vpaccel.detector.POOL_SIZE`), so frames run side by side;
* ``shared``: every thread calls one ``Detector.detect``, which serves one frame at a time
  (its lock), the behaviour ``detect()`` had before the pool.

OpenCV runs one thread per call here (``cv2.setNumThreads(1)``, restored afterwards) so that
the speed-up measured is the pool's, not OpenCV's own parallel loops. The benchmark's
``extra_info`` holds ms per frame; every batch's VPs are checked against a serial run.

    pytest bench/test_pool.py --benchmark-group-by=param:mode --benchmark-columns=median,iqr
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

BATCH = 16
HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture(scope="module")
def frames():
    sys.path.insert(0, HERE)
    from eval_accuracy import render_frames

    fr, why = render_frames(8, seed=7, supersample=1, device="cpu")
    if why:
        pytest.skip(why)
    imgs = [f.image for f in fr]
    return (imgs * (BATCH // len(imgs) + 1))[:BATCH]


@pytest.fixture(scope="module")
def one_cv_thread():
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    yield
    cv2.setNumThreads(before)


@pytest.mark.parametrize("threads", [1, 2, 4])
@pytest.mark.parametrize("mode", ["pool", "shared"])
def test_threads(benchmark, frames, one_cv_thread, mode, threads):
    import vpaccel

    want = [vpaccel.detect(f, backend="reference").vp for f in frames]  # also fills the pool's first detector
    shared = vpaccel.Detector(frames[0].shape, backend="reference")
    call = (lambda f: vpaccel.detect(f, backend="reference")) if mode == "pool" else shared.detect
    with ThreadPoolExecutor(threads) as ex:
        list(ex.map(call, frames))  # warm-up: the pool makes its detectors

        def batch():
            return [d.vp for d in ex.map(call, frames)]

        got = benchmark.pedantic(batch, rounds=5 if benchmark.enabled else 1, iterations=1, warmup_rounds=0)
    benchmark.group = "threads"
    if benchmark.enabled:
        benchmark.extra_info["ms_per_frame"] = round(benchmark.stats.stats.median * 1e3 / BATCH, 2)
    benchmark.extra_info.update({"batch": BATCH, "threads": threads, "mode": mode, "cpu_count": os.cpu_count()})
    assert len(got) == BATCH
    for g, w in zip(got, want):
        assert (g is None) == (w is None) and (g is None or np.allclose(g, w, atol=1e-9))

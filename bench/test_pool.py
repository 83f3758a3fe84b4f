"""Threads on the CPU path: :func:`vpaccel.detect`'s detector pool against one shared detector.

Each case runs one batch of ``BATCH`` rendered 576x324 corridor frames (default preset,
``backend="reference"``, the path ``auto`` takes on a CPU-only machine) from ``threads``
Python threads:

* ``pool``: every thread calls ``vpaccel.detect(frame)``, which lends each thread its own
  detector of the shape (up to :data:`vpaccel.detector.POOL_SIZE`), so frames run side by side;
* ``shared``: every thread calls one ``Detector.detect``, which serves one frame at a time
  (its lock), the behaviour ``detect()`` had before the pool;
* ``test_processes``: :class:`vpaccel.processes.DetectorProcesses` with 1 and 2 worker
  processes (no GIL shared between frames).

OpenCV runs one thread per call here (``cv2.setNumThreads(1)``, restored afterwards) so that
the speed-up measured is the pool's, not OpenCV's own parallel loops. The benchmark's
``extra_info`` holds ms per frame; every batch's VPs are checked against a serial run.

    pytest bench/test_pool.py --benchmark-group-by=param:mode --benchmark-columns=median,iqr

Run as a script it prints frames/s side by side in one process (the modes interleaved, round
after round, so that a change in the machine's load hits them alike), the load average before
and after, and the share of a frame's time during which the GIL is free (a pure-Python counter
thread's rate beside one detecting thread, against its rate alone; meaningful only where the
counter has a core of its own):

    python bench/test_pool.py --seconds 3 --rounds 5
    python bench/test_pool.py --frames DIR --processes   # real photos; worker processes too
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

BATCH = 16
HERE = os.path.dirname(os.path.abspath(__file__))


def _frames(folder: str | None = None) -> tuple[list, str | None]:
    """``BATCH`` frames: 8 renders repeated, or the first ``BATCH`` images of ``folder``."""
    if folder:
        import glob

        import cv2

        names = sorted(glob.glob(os.path.join(folder, "*.png")) + glob.glob(os.path.join(folder, "*.jpg")))
        imgs = [cv2.imread(f) for f in names[:BATCH]]
        shapes = {im.shape for im in imgs}
        return imgs, (None if imgs and len(shapes) == 1 else f"{folder}: no images, or of several shapes")
    sys.path.insert(0, HERE)
    from eval_accuracy import render_frames

    fr, why = render_frames(8, seed=7, supersample=1, device="cpu")
    imgs = [f.image for f in fr]
    return (imgs * (BATCH // max(1, len(imgs)) + 1))[:BATCH], why


@pytest.fixture(scope="module")
def frames():
    imgs, why = _frames()
    if why:
        pytest.skip(why)
    return imgs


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


@pytest.mark.parametrize("workers", [1, 2])
def test_processes(benchmark, frames, workers):
    """The same batch through :class:`vpaccel.processes.DetectorProcesses` (``workers``
    spawned processes, fed from as many threads)."""
    import vpaccel
    from vpaccel.processes import DetectorProcesses

    want = [vpaccel.detect(f, backend="reference").vp for f in frames]
    with DetectorProcesses(processes=workers, backend="reference") as pool, ThreadPoolExecutor(workers) as ex:
        list(ex.map(pool.detect, frames))  # warm-up: each worker makes its detector

        def batch():
            return [d.vp for d in ex.map(pool.detect, frames)]

        got = benchmark.pedantic(batch, rounds=5 if benchmark.enabled else 1, iterations=1, warmup_rounds=0)
    benchmark.group = "threads"
    if benchmark.enabled:
        benchmark.extra_info["ms_per_frame"] = round(benchmark.stats.stats.median * 1e3 / BATCH, 2)
    benchmark.extra_info.update({"batch": BATCH, "workers": workers, "mode": "processes", "cpu_count": os.cpu_count()})
    assert got == want


# ---- frames/s, side by side (python bench/test_pool.py) ----

def _fps(call, frames, threads: int, seconds: float) -> float:
    """Frames per second of ``call`` over ``frames`` from ``threads`` threads for ``seconds``."""
    done = [0] * threads
    stop = time.perf_counter() + seconds

    def worker(i: int) -> None:
        k = i
        while time.perf_counter() < stop:
            call(frames[k % len(frames)])
            k += threads
            done[i] += 1

    ts = [threading.Thread(target=worker, args=(i,)) for i in range(threads)]
    t0 = time.perf_counter()
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return sum(done) / (time.perf_counter() - t0)


def _wakeup_latencies(seconds: float, beside=None) -> np.ndarray:
    """Seconds by which 0.3 ms sleeps of this thread overshoot, alone or while another thread
    runs ``beside()`` in a loop: a wake-up must take the GIL, so it is late when the other
    thread holds it (in Python code) and on time when it is inside a call that released it."""
    stop, lat = threading.Event(), []
    other = None
    if beside is not None:
        other = threading.Thread(target=lambda: [beside() for _ in iter(stop.is_set, True)])
        other.start()
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        time.sleep(3e-4)
        lat.append(time.perf_counter() - t0 - 3e-4)
    stop.set()
    if other is not None:
        other.join()
    return np.array(lat)


def _gil_free_share(seconds: float, call, frames) -> float:
    """Share of wake-ups beside a detecting thread as prompt as 95% of those alone: a sampled
    estimate of the share of a frame's time with the GIL released (OpenCV, large numpy calls)."""
    frame = iter(frames * 10**6)
    alone = _wakeup_latencies(seconds / 2)
    beside = _wakeup_latencies(seconds / 2, beside=lambda: call(next(frame)))
    return float(np.mean(beside <= np.percentile(alone, 95)))


def main(argv=None) -> int:
    import cv2
    import vpaccel

    ap = argparse.ArgumentParser(description="frames/s of detect() from 1 and 2 threads, side by side")
    ap.add_argument("--seconds", type=float, default=3.0, help="per mode and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cv-threads", type=int, default=1, help="cv2.setNumThreads during the run")
    ap.add_argument("--backend", default="reference", choices=("reference", "warp"),
                    help="warp: Warp's CPU backend (device cpu)")
    ap.add_argument("--frames", help="time the images of this folder (one shape) instead of renders")
    ap.add_argument("--processes", action="store_true",
                    help="also vpaccel.processes.DetectorProcesses with 1 and 2 workers")
    args = ap.parse_args(argv)
    opts = {"backend": args.backend, "device": "cpu" if args.backend == "warp" else None}
    frames, why = _frames(args.frames)
    if why:
        raise SystemExit(f"test_pool: {why}")
    cv2.setNumThreads(args.cv_threads)
    want = [vpaccel.detect(f, **opts).vp for f in frames]
    shared = vpaccel.Detector(frames[0].shape, **opts)
    pooled = lambda f: vpaccel.detect(f, **opts)  # noqa: E731
    with ThreadPoolExecutor(2) as ex:  # the pool makes its second detector; answers checked
        got = list(ex.map(lambda f: pooled(f).vp, frames))
    assert all((g is None) == (w is None) and (g is None or np.allclose(g, w)) for g, w in zip(got, want))
    # The machine's own ceiling at the same moment: a loop that holds no GIL at all (one
    # OpenCV blur of a 1080p frame per call, into a buffer of the thread's own: a fresh 2 MB
    # output per call would be mapped and faulted in each time, and page faults of one
    # process's threads take turns) from 1 and 2 threads.
    big = np.random.default_rng(0).integers(0, 256, (1080, 1920), np.uint8)
    local = threading.local()

    def blur(_frame) -> None:
        if not hasattr(local, "out"):
            local.out = np.empty_like(big)
        cv2.GaussianBlur(big, (9, 9), 2.0, dst=local.out)

    modes = {"pool, 1 thread": (pooled, 1), "pool, 2 threads": (pooled, 2),
             "one Detector, 2 threads": (shared.detect, 2),
             "GIL-free blur, 1 thread": (blur, 1), "GIL-free blur, 2 threads": (blur, 2)}
    workers = []
    if args.processes:
        from vpaccel.processes import DetectorProcesses

        for n in (1, 2):
            w = DetectorProcesses(processes=n, **opts)
            got = list(w.map(frames))
            assert all((g.vp is None) == (x is None) and (g.vp is None or g.vp == x) for g, x in zip(got, want))
            workers.append(w)
            modes[f"processes, {n}"] = (w.detect, n)
    load0 = os.getloadavg()
    fps = {m: [] for m in modes}
    free = []
    for _ in range(args.rounds):
        for m, (call, n) in modes.items():
            fps[m].append(_fps(call, frames, n, args.seconds))
        free.append(_gil_free_share(args.seconds, pooled, frames))
    load1 = os.getloadavg()
    for w in workers:
        w.close()
    print(f"{os.cpu_count()} CPUs; load average {load0[0]:.2f} before, {load1[0]:.2f} after; "
          f"backend {args.backend}, {len(frames)} frames {frames[0].shape[1]}x{frames[0].shape[0]}, "
          f"cv2 threads {args.cv_threads}, "
          f"{args.rounds} rounds x {args.seconds:g} s per mode")
    med = {m: statistics.median(v) for m, v in fps.items()}
    for m, v in fps.items():
        unit = "blurs" if "blur" in m else "frames"
        print(f"  {m:26s} {med[m]:7.1f} {unit}/s (rounds: {', '.join(f'{x:.1f}' for x in v)})")
    print(f"  2 threads / 1 thread: pool {med['pool, 2 threads'] / med['pool, 1 thread']:.2f}x, "
          f"GIL-free blur {med['GIL-free blur, 2 threads'] / med['GIL-free blur, 1 thread']:.2f}x "
          f"(what this machine gives two threads now); pool / one Detector at 2 threads: "
          f"{med['pool, 2 threads'] / med['one Detector, 2 threads']:.2f}x")
    if args.processes:
        print(f"  2 worker processes / 1 thread in process: {med['processes, 2'] / med['pool, 1 thread']:.2f}x; "
              f"1 worker / in process: {med['processes, 1'] / med['pool, 1 thread']:.2f}x (its transfers)")
    print(f"  GIL released during a frame (sampled by a waking thread): {statistics.median(free):.2f} "
          f"(rounds: {', '.join(f'{x:.2f}' for x in free)}); the most 2 threads can give with that "
          f"share held: {1 / (1 - statistics.median(free) / 2):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

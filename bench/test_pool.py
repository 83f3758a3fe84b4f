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

Run as a script it prints frames/s side by side in one process (the modes interleaved, round
after round, so that a change in the machine's load hits them alike): the pool from 1 and 2
threads with turns (``vpaccel/reference/_turns.py``) and without, one shared detector, and the
machine's ceiling at the same moment (GIL-free OpenCV blurs from 1 and 2 threads); per round
the ratios of 2 threads to 1 (only rounds whose ceiling is >= 1.8x say anything about
threads), the cores kept busy, the load average, and a sampled share of a frame's time with
the GIL free (a waking thread's promptness beside a detecting thread):

    python bench/test_pool.py --seconds 2 --rounds 5
    python bench/test_pool.py --turns        # one thread: ms in turn / out of turn, per stage and call site
"""

from __future__ import annotations

import argparse
import dataclasses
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


def _frames() -> tuple[list, str | None]:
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


# ---- frames/s, side by side (python bench/test_pool.py) ----

def _fps(call, frames, threads: int, seconds: float, busy: list | None = None) -> float:
    """Frames per second of ``call`` over ``frames`` from ``threads`` threads for ``seconds``
    (``busy``: appends the cores kept busy, the process's CPU time over the wall time)."""
    done = [0] * threads
    stop = time.perf_counter() + seconds

    def worker(i: int) -> None:
        k = i
        while time.perf_counter() < stop:
            call(frames[k % len(frames)])
            k += threads
            done[i] += 1

    ts = [threading.Thread(target=worker, args=(i,)) for i in range(threads)]
    t0, c0 = time.perf_counter(), time.process_time()
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wall = time.perf_counter() - t0
    if busy is not None:
        busy.append((time.process_time() - c0) / wall)
    return sum(done) / wall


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


class _TurnClock:
    """Times the calls that give the turn up, per call site and per stage (one thread)."""

    def __init__(self):
        self.ms: dict = {}  # call site -> seconds
        self.calls: dict = {}
        self.stage_ms: dict = {}  # stage -> (seconds, of which out of turn)
        self.stage = "outside the stages"

    def add(self, site: str, dt: float) -> None:
        self.ms[site] = self.ms.get(site, 0.0) + dt
        self.calls[site] = self.calls.get(site, 0) + 1
        tot, out = self.stage_ms.get(self.stage, (0.0, 0.0))
        self.stage_ms[self.stage] = (tot, out + dt)

    def released(self, real):
        def timed(fn, /, *args, **kwargs):
            owner = getattr(fn, "__self__", None)  # a method's object; None for OpenCV's functions
            owner = getattr(fn, "__module__", None) or ("cv2" if owner is None else type(owner).__name__)
            t0 = time.perf_counter()
            try:
                return real(fn, *args, **kwargs)
            finally:
                self.add(f"{owner}.{getattr(fn, '__name__', fn)}", time.perf_counter() - t0)
        return timed

    def native(self, base):
        clock = self

        class Native(base):  # the image ops: a block around one OpenCV call
            __slots__ = ("t0", "site")

            def __enter__(self):
                self.site, self.t0 = f"cv2 in {sys._getframe(1).f_code.co_name}", time.perf_counter()
                return super().__enter__()

            def __exit__(self, *exc):
                clock.add(self.site, time.perf_counter() - self.t0)
                return super().__exit__(*exc)
        return Native

    def stage_fn(self, stage):
        def run(st):
            outer, self.stage = self.stage, stage.name
            t0 = time.perf_counter()
            try:
                stage.reference(st)
            finally:
                tot, out = self.stage_ms.get(stage.name, (0.0, 0.0))
                self.stage_ms[stage.name] = (tot + time.perf_counter() - t0, out)
                self.stage = outer
        return dataclasses.replace(stage, reference=run)


def turn_shares(frames, call, n_frames: int = 160) -> dict:
    """Milliseconds per frame, one thread: ``frame``, ``in turn`` (Python and short numpy
    calls: one thread at a time whatever the threads), ``out of turn`` (the long native
    calls), ``sites`` (call site -> (ms, calls) per frame) and ``stages`` (stage -> (ms, of
    which out of turn)). ``frame / in turn`` is the most any number of threads can give."""
    import vpaccel.detector as D
    import vpaccel.reference as R
    from vpaccel.reference import _turns as T

    clock = _TurnClock()
    mods = tuple(m for m in (R.imgproc, R.hough, R.segments) if hasattr(m, "released"))
    saved = [m.released for m in mods], T._Native, D.STAGES
    for m in mods:
        m.released = clock.released(T.released)
    T._Native = clock.native(T._Native)
    D.STAGES = tuple(clock.stage_fn(s) for s in D.STAGES)
    try:
        for f in frames:
            call(f)  # warm
        clock.__init__()
        t0 = time.perf_counter()
        for k in range(n_frames):
            call(frames[k % len(frames)])
        frame = time.perf_counter() - t0
    finally:
        for m, r in zip(mods, saved[0]):
            m.released = r
        T._Native, D.STAGES = saved[1], saved[2]
    per = 1e3 / n_frames
    native = sum(clock.ms.values()) * per
    sites = {k: (v * per, clock.calls[k] / n_frames) for k, v in sorted(clock.ms.items(), key=lambda kv: -kv[1])}
    return {"frame": frame * per, "in turn": frame * per - native, "out of turn": native, "sites": sites,
            "stages": {k: (a * per, b * per) for k, (a, b) in clock.stage_ms.items()}}


def _print_shares(sh: dict) -> None:
    print(f"ms per frame, one thread (load average {os.getloadavg()[0]:.2f}): frame {sh['frame']:.3f}, "
          f"in turn {sh['in turn']:.3f}, out of turn {sh['out of turn']:.3f} in "
          f"{sum(n for _, n in sh['sites'].values()):.0f} calls; the most threads can give: "
          f"{sh['frame'] / sh['in turn']:.2f}x")
    print("  per stage: ms, of which out of turn, in turn")
    for k, (tot, out) in sh["stages"].items():
        print(f"    {tot:7.3f} {out:7.3f} {tot - out:7.3f}  {k}")
    print("  per call site out of turn:")
    for k, (v, n) in sh["sites"].items():
        print(f"    {v:7.3f} ms in {n:4.1f} calls ({1e3 * v / n:6.1f} us each)  {k}")


def main(argv=None) -> int:
    import cv2
    import vpaccel
    from vpaccel.reference._turns import set_enabled

    ap = argparse.ArgumentParser(description="frames/s of detect() from 1 and 2 threads, side by side")
    ap.add_argument("--seconds", type=float, default=3.0, help="per mode and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cv-threads", type=int, default=1, help="cv2.setNumThreads during the run")
    ap.add_argument("--backend", default="reference", choices=("reference", "warp"),
                    help="warp: Warp's CPU backend (device cpu)")
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="sys.setswitchinterval during the run (seconds; Python's default 0.005)")
    ap.add_argument("--turns", action="store_true",
                    help="only the time per frame in turn and out of turn (one thread), per call site")
    args = ap.parse_args(argv)
    opts = {"backend": args.backend, "device": "cpu" if args.backend == "warp" else None}
    frames, why = _frames()
    if why:
        raise SystemExit(f"test_pool: {why}")
    cv2.setNumThreads(args.cv_threads)
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    if args.turns:
        _print_shares(turn_shares(frames, lambda f: vpaccel.detect(f, **opts)))
        return 0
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

    def untimed(f):  # the pool with turns off (vpaccel.reference._turns): the GIL alone
        old = set_enabled(False)
        try:
            return pooled(f)
        finally:
            set_enabled(old)

    modes = {"pool, 1 thread": (pooled, 1), "pool, 2 threads": (pooled, 2),
             "no turns, 1 thread": (untimed, 1), "no turns, 2 threads": (untimed, 2),
             "one Detector, 2 threads": (shared.detect, 2),
             "GIL-free blur, 1 thread": (blur, 1), "GIL-free blur, 2 threads": (blur, 2)}
    _report(args, frames, modes, pooled)
    return 0


def _report(args, frames, modes: dict, pooled) -> None:
    """Run the modes round after round (interleaved) and print frames/s, the per-round ratios
    of 2 threads to 1, the cores kept busy and the GIL-free share of a frame."""
    load0 = os.getloadavg()
    fps = {m: [] for m in modes}
    busy = {m: [] for m in modes}
    free = []
    for _ in range(args.rounds):
        for m, (call, n) in modes.items():
            fps[m].append(_fps(call, frames, n, args.seconds, busy[m]))
        free.append(_gil_free_share(args.seconds, pooled, frames))
    load1 = os.getloadavg()
    print(f"{os.cpu_count()} CPUs; load average {load0[0]:.2f} before, {load1[0]:.2f} after; "
          f"backend {args.backend}, {len(frames)} frames {frames[0].shape[1]}x{frames[0].shape[0]}, "
          f"cv2 threads {args.cv_threads}, switch interval {sys.getswitchinterval() * 1e3:g} ms, "
          f"{args.rounds} rounds x {args.seconds:g} s per mode")
    med = {m: statistics.median(v) for m, v in fps.items()}
    for m, v in fps.items():
        unit = "blurs" if "blur" in m else "frames"
        print(f"  {m:26s} {med[m]:7.1f} {unit}/s, cores busy {statistics.median(busy[m]):.2f} "
              f"(rounds: {', '.join(f'{x:.1f}' for x in v)})")

    def ratio(two: str, one: str) -> list:  # per round: the modes ran seconds apart
        return [b / a for a, b in zip(fps[one], fps[two])]

    pool, plain = ratio("pool, 2 threads", "pool, 1 thread"), ratio("no turns, 2 threads", "no turns, 1 thread")
    blur = ratio("GIL-free blur, 2 threads", "GIL-free blur, 1 thread")
    fmt = lambda v: f"{statistics.median(v):.2f}x (rounds: {', '.join(f'{x:.2f}' for x in v)})"  # noqa: E731
    print(f"  2 threads / 1 thread, median of the rounds' ratios: pool {fmt(pool)}; turns off {fmt(plain)}; "
          f"GIL-free blur {fmt(blur)} (what this machine gives two threads now)")
    calm = [p for p, b in zip(pool, blur) if b >= 1.8]
    print(f"  rounds with the blur ceiling >= 1.8x: {len(calm)} of {len(pool)}"
          + (f", pool 2/1 there: {fmt(calm)}" if calm else " (inconclusive: the machine was busy)"))
    print(f"  pool / one Detector at 2 threads: {med['pool, 2 threads'] / med['one Detector, 2 threads']:.2f}x; "
          f"1 thread, turns / no turns: {med['pool, 1 thread'] / med['no turns, 1 thread']:.3f}")
    print(f"  GIL released during a frame (sampled by a waking thread): {statistics.median(free):.2f} "
          f"(rounds: {', '.join(f'{x:.2f}' for x in free)})")


if __name__ == "__main__":
    sys.exit(main())

"""CPU time per frame of the CPU path (``backend="reference"``, one core), its vote counting
modes side by side in one process, frame by frame.

Modes, interleaved per frame (so that the load of a shared machine hits them alike):

* ``before``: the twins' Hough module of another file (``--baseline-hough F.py``, e.g.
  ``git show REV:vpaccel/reference/hough.py > F.py``), only if given;
* ``numpy``: the package's twins (votes sorted, or counted by ``np.bincount`` when many);
* ``warp votes``: the same with :mod:`vpaccel.cpu_votes` enabled (Warp CPU kernel).

Per frame and mode the smallest ``time.process_time`` of ``--repeat`` calls of
``Detector.detect``; the table gives the median over the frames, frames per second of CPU
time (1000 / median ms), p90, and the median of the per-frame ratios against ``numpy``.
Every mode's VP is checked equal to ``numpy``'s (bit for bit).

    OPENBLAS_NUM_THREADS=1 python bench/cpu_speed.py FOLDER [FOLDER ...] [--baseline-hough F.py]
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import statistics
import sys
import time

import numpy as np


def _images(folder: str) -> list:
    import cv2

    if os.path.isdir(os.path.join(folder, os.listdir(folder)[0])):  # YUD: one folder per photo
        names = sorted(glob.glob(os.path.join(folder, "*", "*.jpg")))
    else:
        names = sorted(glob.glob(os.path.join(folder, "*.png")) + glob.glob(os.path.join(folder, "*.jpg")))
    return [cv2.imread(f) for f in names]


def _baseline(path: str):
    """Another file's twins as ``vpaccel.reference._baseline_hough`` (its relative imports
    resolve in the package)."""
    spec = importlib.util.spec_from_file_location("vpaccel.reference._baseline_hough", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _cpu_ms(call, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        call()
        best = min(best, time.process_time() - t0)
    return best * 1e3


def run_folder(folder: str, modes: dict, repeat: int) -> dict:
    """Per mode, the CPU ms of every frame of ``folder``."""
    import vpaccel
    import vpaccel.stages as stages

    imgs = _images(folder)
    out = {m: [] for m in modes}
    dets = {}
    for im in imgs:
        det = dets.setdefault(im.shape, vpaccel.Detector(im.shape, backend="reference"))
        want = None
        for m, setup in modes.items():
            setup()
            det.detect(im)  # warm: caches of the geometry, gate table rows
            vp = det.detect(im).vp
            want = vp if want is None else want
            assert vp == want, f"{m}: a different VP on a frame of {folder}"
            out[m].append(_cpu_ms(lambda: det.detect(im), repeat))
    modes[next(iter(modes))]()  # leave the first mode's setup
    stages._ref_hough = __import__("vpaccel.reference.hough", fromlist=["hough"])
    return out


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--baseline-hough", help="another vpaccel/reference/hough.py, timed as 'before'")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-warp", action="store_true", help="without the 'warp votes' mode")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    import vpaccel.cpu_votes as cpu_votes
    import vpaccel.reference.hough as ref_hough
    import vpaccel.stages as stages

    modes = {}
    if args.baseline_hough:
        old = _baseline(args.baseline_hough)

        def before():
            cpu_votes.disable()
            stages._ref_hough = old

        modes["before"] = before

    def numpy_mode():
        cpu_votes.disable()
        stages._ref_hough = ref_hough

    modes["numpy"] = numpy_mode
    if not args.no_warp:
        def warp_mode():
            cpu_votes.enable()
            stages._ref_hough = ref_hough

        modes["warp votes"] = warp_mode
    print(f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; OPENBLAS_NUM_THREADS "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; cv2 threads 1; CPU ms per frame, "
          f"best of {args.repeat} calls, modes interleaved per frame")
    print("| frames | mode | median ms | frames/s (CPU) | p90 ms | vs numpy (median of per-frame ratios) |")
    print("|---|---|---:|---:|---:|---:|")
    for folder in args.folders:
        res = run_folder(folder, dict(modes), args.repeat)
        base = np.array(res["numpy"])
        for m, v in res.items():
            v = np.array(v)
            med = statistics.median(v)
            print(f"| {os.path.basename(folder.rstrip('/'))} ({len(v)}) | {m} | {med:.2f} | {1e3 / med:.0f} | "
                  f"{np.percentile(v, 90):.2f} | {np.median(v / base):.3f} |")
        sys.stdout.flush()
    cpu_votes.disable()
    return 0


if __name__ == "__main__":
    sys.exit(main())

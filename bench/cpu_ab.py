"""A/B speed of the CPU path (``backend="reference"``, preset ``default``, one core): the
package against a baseline copy of it, alternating frame by frame in one process.

The baseline is a copy of the ``vpaccel`` package of another commit, loaded as the
module ``vpaccel_base`` (the package imports itself relatively)::

    mkdir -p /tmp/base && git archive REV vpaccel | tar -x -C /tmp/base
    OPENBLAS_NUM_THREADS=1 python bench/cpu_ab.py /tmp/base/vpaccel FOLDER [FOLDER ...] [--crop169]
        [--rounds 5] [--camera F,CX,CY]

Per frame, ``--rounds`` rounds each time both detectors once (the order alternating),
and the frame's time of each is the smallest (``time.perf_counter``, ms); the table gives
the median and p90 over the frames, frames per second of the medians, and the median of
the per-frame ratios new / baseline (the figure that a shared machine's load hits least).
``--crop169`` times each photo's 16:9 cut at 576x324 (``bench/cpu_equal.py``) instead of
the photo itself. Every frame's VP must be equal in both (bit for bit; with ``--tol PX``,
within ``PX`` pixels, and a VP in both or in neither). ``--camera``: the frames' camera
(``bench/cpu_equal.py``'s; the VP's Manhattan step runs).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cpu_equal import frames, parse_camera  # noqa: E402


def load_baseline(path: str):
    """The package copy at ``path`` (a ``vpaccel`` folder) as the module ``vpaccel_base``."""
    spec = importlib.util.spec_from_file_location("vpaccel_base", os.path.join(path, "__init__.py"),
                                                  submodule_search_locations=[path])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["vpaccel_base"] = mod
    spec.loader.exec_module(mod)
    return mod


def time_pair(dets, img, rounds: int) -> tuple[list, list]:
    """Smallest ms of each detector over ``rounds`` alternating rounds, and their VPs."""
    best = [float("inf")] * len(dets)
    vps = [d.detect(img).vp for d in dets]  # warm (gate table rows, caches)
    for r in range(rounds):
        order = range(len(dets)) if r % 2 == 0 else reversed(range(len(dets)))
        for i in order:
            t = time.perf_counter()
            dets[i].detect(img)
            best[i] = min(best[i], time.perf_counter() - t)
    return [b * 1e3 for b in best], vps


def same_vp(a, b, tol: float | None) -> bool:
    """Equal VPs (bit for bit, or within ``tol`` pixels), or None in both."""
    if tol is None or a is None or b is None:
        return a == b
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= tol


def run(folders, crop169: bool, rounds: int, base, tol: float | None = None, camera=None) -> np.ndarray:
    """(frames, 2) ms of (baseline, package) per frame of ``folders``."""
    import vpaccel

    mods = (base, vpaccel)
    out, dets = [], {}
    for key, img, K in frames(folders, crop169, camera):
        if crop169 and "@" not in key and img.shape[1] * 9 != img.shape[0] * 16:
            continue  # the cut only
        pair = dets.setdefault((img.shape, None if K is None else K.tobytes()),
                               [m.Detector(img.shape, backend="reference", camera=K) for m in mods])
        ms, vps = time_pair(pair, img, rounds)
        if not same_vp(vps[0], vps[1], tol):
            raise SystemExit(f"{key}: VP {vps[1]} differs from the baseline's {vps[0]}")
        out.append(ms)
    return np.array(out)


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("baseline", help="a copy of the vpaccel package folder of another commit")
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--crop169", action="store_true", help="the photos' 16:9 cut at 576x324")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--tol", type=float, default=None, help="VPs may differ by this many pixels (default: none)")
    ap.add_argument("--camera", default=None, help="F,CX,CY: the frames' camera (bench/cpu_equal.py)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    base = load_baseline(os.path.abspath(args.baseline))
    load0 = os.getloadavg()[0]
    ms = run(args.folders, args.crop169, args.rounds, base, args.tol, parse_camera(ap, args.camera))
    print(f"{len(ms)} frames of {', '.join(args.folders)}{' (16:9 cut, 576x324)' if args.crop169 else ''}; "
          f"load {load0:.2f} -> {os.getloadavg()[0]:.2f}; best of {args.rounds} alternating rounds per frame")
    print("| code | median ms | frames/s | p90 ms |")
    print("|---|---:|---:|---:|")
    for name, col in (("baseline", ms[:, 0]), ("package", ms[:, 1])):
        med = float(np.median(col))
        print(f"| {name} | {med:.2f} | {1e3 / med:.0f} | {np.percentile(col, 90):.2f} |")
    print(f"new / baseline, median of per-frame ratios: {np.median(ms[:, 1] / ms[:, 0]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

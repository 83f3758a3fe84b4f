"""A/B of ``vp_robust`` alone: the package against a baseline copy, on the VP inputs of the
CPU path's frames, compared within a tolerance and timed alternating call by call.

The inputs are those ``Detector.detect`` (``backend="reference"``, preset ``default``) passes
to ``vp_robust`` on each frame of the folders (``bench/cpu_equal.py``'s frames: with
``--crop169`` the photos' 16:9 cut at 576x324 as well as the photos). The baseline is a copy
of the ``vpaccel`` package of another commit (``bench/cpu_ab.py``)::

    mkdir -p /tmp/base && git archive REV vpaccel | tar -x -C /tmp/base
    OPENBLAS_NUM_THREADS=1 python bench/vp_ab.py /tmp/base/vpaccel FOLDER [FOLDER ...] [--crop169]
        [--rounds 7] [--tol 1e-9] [--rtol 1e-12] [--cut-only] [--camera F,CX,CY]

With ``--camera`` (``cpu_equal.py``'s) the frames run with that camera: the Manhattan step.

Per call, both estimates must agree: a VP in both or in neither, the VP (pixels) within
``--tol``, ``vp_h`` within ``--tol``, the same inliers, the same chosen candidate pair, the
same number of dominant VPs, confidence, ``sigma_px`` and the candidate's score within
``--rtol`` (relative). Exits 1 on any disagreement. The time of each is the smallest of
``--rounds`` alternating rounds (ms); the table gives medians, p90 and the median of the
per-call ratios new / baseline.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cpu_ab import load_baseline  # noqa: E402
from cpu_equal import frames, parse_camera  # noqa: E402


def vp_inputs(folders, crop169: bool, cut_only: bool, camera=None) -> list:
    """``(frame, args, kwargs)`` of every ``vp_robust`` call of the CPU path on the frames."""
    import vpaccel
    import vpaccel.stages as stages

    calls, dets, key = [], {}, None
    orig = stages.vp_robust

    def record(*a, **k):
        calls.append((key, a, k))
        return orig(*a, **k)

    stages.vp_robust = record
    try:
        for key, img, K in frames(folders, crop169, camera):
            if cut_only and "@" not in key:
                continue
            det = dets.setdefault((img.shape, None if K is None else K.tobytes()),
                                  vpaccel.Detector(img.shape, backend="reference", camera=K))
            det.detect(img)
    finally:
        stages.vp_robust = orig
    return calls


def _rel(a, b) -> float:
    return abs(a - b) / max(abs(a), np.finfo(np.float64).tiny)


def differences(old, new) -> tuple[list, dict]:
    """What disagrees between two VPEstimates (beyond the tolerances' quantities), and the
    differences of the quantities the tolerances apply to."""
    bad, d = [], {}
    if (old.vp is None) != (new.vp is None) or (old.vp_h is None) != (new.vp_h is None):
        return ["VP in one only"], d
    if not np.array_equal(old.inliers, new.inliers):
        bad.append("inliers")
    for k in ("pair", "n_inliers"):
        if old.info.get(k) != new.info.get(k):
            bad.append(k)
    if len(old.info.get("dominant", [])) != len(new.info.get("dominant", [])):
        bad.append("number of dominant VPs")
    if old.vp is not None:
        d["vp"] = float(np.max(np.abs(np.subtract(old.vp, new.vp))))
    if old.vp_h is not None:
        d["vp_h"] = float(np.max(np.abs(old.vp_h - new.vp_h)))
    d["confidence"] = _rel(old.confidence, new.confidence)
    if (old.sigma_px is None) != (new.sigma_px is None):
        bad.append("sigma in one only")
    elif old.sigma_px is not None:
        d["sigma"] = _rel(old.sigma_px, new.sigma_px)
    if "score" in old.info:
        d["score"] = _rel(old.info["score"], new.info["score"])
    return bad, d


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("baseline", help="a copy of the vpaccel package folder of another commit")
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--crop169", action="store_true", help="also the photos' 16:9 cut at 576x324")
    ap.add_argument("--cut-only", action="store_true", help="with --crop169: the cuts only")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--camera", default=None, help="F,CX,CY: the frames' camera (bench/cpu_equal.py)")
    ap.add_argument("--tol", type=float, default=1e-9, help="VP and vp_h, absolute (pixels)")
    ap.add_argument("--rtol", type=float, default=1e-12, help="confidence, sigma_px, score, relative")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    base = importlib.import_module(load_baseline(os.path.abspath(args.baseline)).__name__ + ".vp")
    import vpaccel.vp as new

    fns = (base.vp_robust, new.vp_robust)
    calls = vp_inputs(args.folders, args.crop169, args.cut_only, parse_camera(ap, args.camera))
    load0 = os.getloadavg()[0]
    ms, worst, n_bad = [], {}, 0
    for key, a, k in calls:
        est = [f(*a, **k) for f in fns]  # (also the warm-up)
        bad, d = differences(*est)
        bad += [q for q, v in d.items() if v > (args.tol if q in ("vp", "vp_h") else args.rtol)]
        for q, v in d.items():
            worst[q] = max(worst.get(q, 0.0), v)
        if bad:
            n_bad += 1
            print(f"DIFFERENT: {key}: {', '.join(bad)}")
        best = [np.inf, np.inf]
        for r in range(args.rounds):
            for i in ((0, 1) if r % 2 == 0 else (1, 0)):
                t = time.perf_counter()
                fns[i](*a, **k)
                best[i] = min(best[i], time.perf_counter() - t)
        ms.append([b * 1e3 for b in best])
    ms = np.array(ms)
    print(f"{len(ms)} vp_robust calls of {', '.join(args.folders)}{' (with 16:9 cuts)' if args.crop169 else ''}; "
          f"load {load0:.2f} -> {os.getloadavg()[0]:.2f}; best of {args.rounds} alternating rounds per call")
    print("| code | median ms | p90 ms |")
    print("|---|---:|---:|")
    for name, col in (("baseline", ms[:, 0]), ("package", ms[:, 1])):
        print(f"| {name} | {np.median(col):.3f} | {np.percentile(col, 90):.3f} |")
    print(f"new / baseline, median of per-call ratios: {np.median(ms[:, 1] / ms[:, 0]):.3f}")
    print("largest differences:", ", ".join(f"{q} {v:.3g}{'' if q in ('vp', 'vp_h') else ' (relative)'}"
                                            for q, v in sorted(worst.items())))
    print(f"{n_bad} of {len(ms)} calls disagree")
    return 1 if n_bad else 0


if __name__ == "__main__":
    sys.exit(main())

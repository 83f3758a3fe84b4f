"""Profile the CPU fast path (backend "reference") of ``vpaccel.detect`` on one core.

Renders corridor frames at 576x324, runs the reference detector with
``cv2.setNumThreads(1)`` and prints the median milliseconds per stage, then the steps
inside "Hough detection" (compaction, dual voting, peaks of both spaces, lines, refinement)
and the thresholding twin ``nms_edges``.

Usage: ``python bench/profile_cpu_path.py [--runs N] [--blocks B] [--seeds 2 3 ...]``.
Every number is the smallest of ``B`` medians of ``N`` runs (a shared machine is noisy:
the minimum of medians is the most repeatable figure). One core: OpenCV's threads and
OpenBLAS's are set to 1 (the latter before numpy loads).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from vpaccel.camera import Camera, Pose  # noqa: E402
from vpaccel.detect import Detector  # noqa: E402
from vpaccel.reference import hough as RH  # noqa: E402
from vpaccel.reference import imgproc as RI  # noqa: E402
from vpaccel.sim import Corridor, render_frame  # noqa: E402

POSES = (Pose(x=2.5, y=0.2, z=1.2, yaw=0.1, pitch=0.05), Pose(x=5.0, y=-0.3, z=1.0, yaw=-0.15, pitch=0.0),
         Pose(x=1.0, y=0.4, z=1.5, yaw=0.25, pitch=-0.05))


BLOCKS = 5


def median_ms(fn, runs: int) -> float:
    """Smallest of BLOCKS medians of `runs` calls, in ms."""
    fn()
    best = float("inf")
    for _ in range(BLOCKS):
        ts = []
        for _ in range(runs):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        best = min(best, float(np.median(ts)))
    return best * 1e3


def profile_frame(image: np.ndarray, runs: int) -> dict[str, float]:
    det = Detector(image.shape, backend="reference")
    p = det.preset
    for _ in range(3):
        det.detect(image, profile=True)
    out: dict[str, float] = {}
    wall = float("inf")
    for _ in range(BLOCKS):
        per: dict[str, list[float]] = {}
        tot = []
        for _ in range(runs):
            t = time.perf_counter()
            d = det.detect(image, profile=True)
            tot.append(time.perf_counter() - t)
            for k, v in d.timings.items():
                per.setdefault(k, []).append(v)
        for k, v in per.items():
            out[k] = min(out.get(k, float("inf")), float(np.median(v)))
        wall = min(wall, float(np.median(tot)) * 1e3)
    out["detect (wall)"] = wall
    st = det.run(image, upto="thresholding")
    gx, gy, edges = st.data["gx"], st.data["gy"], st.data["edges"]
    shape = st.work_shape
    out["  nms_edges"] = median_ms(lambda: RI.nms_edges(gx, gy, threshold=p.edge_threshold), runs)
    pts = RH.compact_edges(edges, gx=gx, gy=gy)
    out["  points"] = pts.count
    out["  compact"] = median_ms(lambda: RH.compact_edges(edges, gx=gx, gy=gy), runs)

    def dual():
        return RH.hough_dual(pts.points, shape, grads=pts.grads, slope_steps=p.slope_steps,
                             intercept_step=p.intercept_step, gate_deg=p.gate_deg)

    dv = dual()
    out["  hough_dual"] = median_ms(dual, runs)

    def peaks():
        return tuple(RH.hough_peaks(a, threshold=p.peak_threshold, radius=p.peak_radius, max_peaks=4 * p.max_lines)
                     for a in (dv.shallow, dv.steep))

    pk = peaks()
    out["  hough_peaks x2"] = median_ms(peaks, runs)
    lines = RH.lines_from_peaks(pk, dv.geometry, max_lines=p.max_lines)
    out["  lines_from_peaks"] = median_ms(lambda: RH.lines_from_peaks(pk, dv.geometry, max_lines=p.max_lines), runs)
    out["  refine_lines"] = median_ms(lambda: RH.refine_lines(lines, pts.points, grads=pts.grads), runs)
    out["  lines"] = lines.lines.shape[0]

    def chain():
        return RH.hough_lines(pts.points, shape, count=pts.count, grads=pts.grads, slope_steps=p.slope_steps,
                              intercept_step=p.intercept_step, gate_deg=p.gate_deg, threshold=p.peak_threshold,
                              radius=p.peak_radius, max_lines=p.max_lines, refine=p.refine, scale=st.scale)

    out["  hough_lines (chain)"] = median_ms(chain, runs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[2])
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    global BLOCKS
    BLOCKS = a.blocks
    cv2.setNumThreads(a.threads)
    cam = Camera.ardrone2(576, 324)
    for s in a.seeds:
        for pose in POSES[:1] if len(a.seeds) == 1 else POSES:
            f = render_frame(Corridor(seed=s), cam, pose, device="cpu")
            res = profile_frame(f.image, a.runs)
            print(f"seed {s} pose {pose}")
            for k, v in res.items():
                print(f"  {k:26s} {v:8.3f}" if isinstance(v, float) else f"  {k:26s} {v:8d}")


if __name__ == "__main__":
    main()

"""Profile the CPU fast path (backend "reference") of ``vpaccel.detect`` on one core.

Renders corridor frames at 576x324 (clean, or with ``--effects`` the imaging effects of
frames the project did not render: sensor noise, defocus or motion blur, JPEG), or reads
them from a folder (``--frames``: image files, or one sub-folder per photo as the YUD
photos; ``--crop169`` times each photo's centred 16:9 cut at 576x324), runs the
reference detector and prints the milliseconds per stage and of the whole ``detect``,
then the steps of the stages this script watches: the thresholding twin ``nms_edges``,
and inside "Hough detection" the compaction, dual voting, peaks of both spaces, lines,
refinement, the stage's ``hough_lines`` call and (when the preset has them) the line
segments. With several frames the table gives the median and the 90th percentile over
the frames.

Usage::

    python bench/profile_cpu_path.py [--runs N] [--blocks B] [--seeds 2 5] [--all-poses]
        [--effects] [--frames DIR [--crop169]] [--per-frame] [--quick]
        [--preset default|thesis|legacy] [--baseline-hough F.py] [--baseline-imgproc F.py]
        [--baseline-segments F.py] [--interleave]

The frames of ``bench/eval_accuracy.py`` (60 renders with random noise, blur, vignetting,
exposure and JPEG) are written with ``python bench/eval_accuracy.py - --renders 60
--methods vpaccel-default --save-renders DIR``; ``--frames DIR --quick`` then times only
``detect`` and its stages on each. ``--interleave`` (with a ``--baseline-*``) times the
baseline and the package twins alternately, frame by frame in one process, and prints
both and the median of the per-frame ratios: the comparison to trust on a shared machine,
where two runs one after the other can differ by more than the change.

Every number is the smallest of ``B`` medians of ``N`` runs: on a shared machine the
minimum of medians is the most repeatable figure. One core: OpenCV's threads and
OpenBLAS's are set to 1 (the latter before numpy loads). ``--baseline-*`` load another
version of ``vpaccel/reference/hough.py`` / ``imgproc.py`` (e.g. ``git show
c0d4904:vpaccel/reference/hough.py > /tmp/h.py``) in place of the package's, for
before/after tables on the same machine. ``legacy`` is the default preset of 2026-12-12
07:50 (peaks >= 25 votes, 48 lines, refined, no segments).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import importlib.util  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import vpaccel.reference as _ref  # noqa: E402
import vpaccel.stages as _stages  # noqa: E402
from vpaccel.camera import Camera, Pose  # noqa: E402
from vpaccel.detector import Detector  # noqa: E402
from vpaccel.reference import hough as RH  # noqa: E402
from vpaccel.reference import imgproc as RI  # noqa: E402
from vpaccel.sim import Corridor, render_frame  # noqa: E402
from vpaccel.sim.effects import Effects  # noqa: E402
from vpaccel.stages import PRESETS, Preset  # noqa: E402

POSES = (Pose(x=2.5, y=0.2, z=1.2, yaw=0.1, pitch=0.05), Pose(x=5.0, y=-0.3, z=1.0, yaw=-0.15, pitch=0.0),
         Pose(x=1.0, y=0.4, z=1.5, yaw=0.25, pitch=-0.05))

#: Imaging effects of ``--effects``, one per pose (cycled): noise, blur and JPEG as in frames
#: from real cameras (the ranges of bench/eval_accuracy.py's renders).
EFFECTS = (Effects(noise_sigma=5.0, noise_seed=1, defocus_sigma=0.8, jpeg_quality=70),
           Effects(noise_sigma=8.0, noise_seed=2, motion_length=3.0, motion_angle=30.0, jpeg_quality=50),
           Effects(noise_sigma=2.0, noise_seed=3, defocus_sigma=1.5, vignette=0.3, jpeg_quality=85))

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


def _load(path: str, name: str):
    """A module from a file, as a sibling of vpaccel.reference's modules (relative imports work)."""
    spec = importlib.util.spec_from_file_location(f"vpaccel.reference.{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _preset(name: str) -> Preset:
    if name == "legacy":
        return dataclasses.replace(PRESETS["default"], name="legacy", peak_threshold=25, max_lines=48, refine=True,
                                   **({"segments": False} if hasattr(PRESETS["default"], "segments") else {}))
    return PRESETS[name]


def profile_frame(image: np.ndarray, runs: int, preset: Preset, RH=RH, RI=RI, RS=None,
                  quick: bool = False) -> dict[str, float]:
    """Milliseconds of ``detect``, of its stages and (unless ``quick``) of the steps watched."""
    det = _DETECTORS.get((image.shape, preset))
    if det is None:
        det = _DETECTORS[(image.shape, preset)] = Detector(image.shape, backend="reference", preset=preset)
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
    if quick:
        return out
    st = det.run(image, upto="thresholding")
    gx, gy, edges = st.data["gx"], st.data["gy"], st.data["edges"]
    shape = st.work_shape
    if p.edges == "nms":
        out["  nms_edges"] = median_ms(lambda: RI.nms_edges(gx, gy, threshold=p.edge_threshold), runs)
    if p.hough != "dual":
        return out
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
    out["  refine_lines" + ("" if p.refine else " (off)")] = median_ms(
        lambda: RH.refine_lines(lines, pts.points, grads=pts.grads), runs)
    out["  lines"] = lines.lines.shape[0]
    segments = getattr(p, "segments", False)

    def chain():  # the stage's call (vpaccel/stages.py, _hough_stage)
        return RH.hough_lines(pts.points, shape, count=pts.count, grads=pts.grads, slope_steps=p.slope_steps,
                              intercept_step=p.intercept_step, gate_deg=p.gate_deg, threshold=p.peak_threshold,
                              radius=p.peak_radius, max_lines=p.max_lines, refine=p.refine,
                              scale=1.0 if segments else st.scale)

    out["  hough_lines (chain)"] = median_ms(chain, runs)
    if segments:
        if RS is None:
            from vpaccel.reference import segments as RS

        cand = chain()
        out["  line_segments"] = median_ms(lambda: RS.line_segments(
            cand, pts.points, shape, count=pts.count, grads=pts.grads, distance=p.seg_distance,
            max_angle_deg=p.seg_angle_deg, max_gap=p.seg_max_gap, min_length=p.seg_min_length,
            min_fill=p.seg_min_fill, scale=st.scale,
            **({"gx": gx, "gy": gy} if getattr(p, "seg_subpixel", False) else {})), runs)
    return out


_DETECTORS: dict = {}


def _frames(a) -> list[tuple[str, np.ndarray]]:
    """(name, BGR image) of the frames to time."""
    if a.frames:
        from cpu_equal import frames  # bench/: YUD-style folders too, and the 16:9 cuts

        got = [(n, im) for n, im, _ in frames([a.frames], a.crop169) if not a.crop169 or "@" in n]
        if not got:
            raise SystemExit(f"no .png/.jpg frames in {a.frames!r}")
        return got[:a.limit]
    cam = Camera.ardrone2(576, 324)
    out = []
    for s in a.seeds:
        for i, pose in enumerate(POSES if a.all_poses else POSES[:1]):
            fx = EFFECTS[(i + s) % len(EFFECTS)] if a.effects else None
            f = render_frame(Corridor(seed=s), cam, pose, effects=fx, device="cpu")
            out.append((f"seed {s} pose {pose}" + (f" {fx}" if fx else ""), f.image))
    return out


def _summary(results: list[dict]) -> None:
    """Median and 90th percentile over the frames of every key."""
    print(f"over {len(results)} frames: {'median':>8s} {'p90':>8s} {'max':>8s}")
    for k in results[0]:
        v = np.array([r.get(k, np.nan) for r in results], dtype=np.float64)
        print(f"  {k:28s} {np.nanmedian(v):8.3f} {np.nanpercentile(v, 90):8.3f} {np.nanmax(v):8.3f}")


def _install(rh, ri, rs) -> None:
    """The twins the detector's reference stages call (``vpaccel.stages``' module names)."""
    _stages._ref_hough = rh
    _ref.nms_edges = ri.nms_edges
    if rs is not None:
        _stages._ref_segments = rs


def interleaved(frames, preset: Preset, runs: int, before: tuple, after: tuple) -> None:
    """Per stage and frame the smallest of BLOCKS medians of ``runs`` calls, ``before`` and
    ``after`` (each (hough, imgproc, segments) modules) alternating block by block."""
    det = Detector(frames[0][1].shape, backend="reference", preset=preset)
    res: list[list[dict]] = [[], []]
    for _, image in frames:
        best: list[dict] = [{}, {}]
        for v in (0, 1):
            _install(*(before, after)[v])
            for _ in range(3):
                det.detect(image)
        for _ in range(BLOCKS):
            for v in (0, 1):
                _install(*(before, after)[v])
                per: dict[str, list[float]] = {}
                for _ in range(runs):
                    t = time.perf_counter()
                    d = det.detect(image, profile=True)
                    per.setdefault("detect (wall)", []).append((time.perf_counter() - t) * 1e3)
                    for k, x in d.timings.items():
                        per.setdefault(k, []).append(x)
                for k, x in per.items():
                    best[v][k] = min(best[v].get(k, float("inf")), float(np.median(x)))
        res[0].append(best[0])
        res[1].append(best[1])
    _install(*after)
    print(f"over {len(frames)} frames (ms): {'before':>8s} {'after':>8s} {'p90 bef':>8s} {'p90 aft':>8s} "
          f"{'after/before':>12s}")
    for k in res[0][0]:
        a = np.array([r[k] for r in res[0]])
        b = np.array([r[k] for r in res[1]])
        print(f"  {k:26s} {np.median(a):8.3f} {np.median(b):8.3f} {np.percentile(a, 90):8.3f} "
              f"{np.percentile(b, 90):8.3f} {np.median(b / a):12.3f}")


def main() -> None:
    global BLOCKS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[2])
    ap.add_argument("--all-poses", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--preset", default="default", choices=sorted(PRESETS) + ["legacy"])
    ap.add_argument("--baseline-hough", help="another vpaccel/reference/hough.py to time instead")
    ap.add_argument("--baseline-imgproc", help="another vpaccel/reference/imgproc.py (its nms_edges) instead")
    ap.add_argument("--baseline-segments", help="another vpaccel/reference/segments.py to time instead")
    ap.add_argument("--effects", action="store_true", help="render with noise, blur and JPEG (EFFECTS)")
    ap.add_argument("--frames", help="time the images of this folder instead of rendering")
    ap.add_argument("--limit", type=int, default=None, help="only the first N frames of --frames")
    ap.add_argument("--crop169", action="store_true",
                    help="with --frames: each photo's centred 16:9 cut at 576x324 (bench/cpu_equal.py)")
    ap.add_argument("--quick", action="store_true", help="only detect and its stages (no steps)")
    ap.add_argument("--per-frame", action="store_true", help="print every frame's table too")
    ap.add_argument("--interleave", action="store_true",
                    help="baseline and package twins alternately per frame (needs a --baseline-*)")
    a = ap.parse_args()
    BLOCKS = a.blocks
    cv2.setNumThreads(a.threads)
    rh, ri = RH, RI
    if a.baseline_hough:
        rh = _load(a.baseline_hough, "_baseline_hough")
        _stages._ref_hough = rh
    if a.baseline_imgproc:
        ri = _load(a.baseline_imgproc, "_baseline_imgproc")
        _ref.nms_edges = ri.nms_edges
    rs = None
    if a.baseline_segments:
        rs = _load(a.baseline_segments, "_baseline_segments")
        _stages._ref_segments = rs
    preset = _preset(a.preset)
    if a.interleave:
        if not (a.baseline_hough or a.baseline_imgproc or a.baseline_segments):
            ap.error("--interleave needs --baseline-hough, --baseline-imgproc or --baseline-segments")
        from vpaccel.reference import segments as pkg_rs

        print(f"preset {preset.name}; before: {a.baseline_hough}, {a.baseline_imgproc}, {a.baseline_segments} "
              f"(package where none); after: the package; cv2 threads {cv2.getNumThreads()}; "
              f"OPENBLAS_NUM_THREADS {os.environ.get('OPENBLAS_NUM_THREADS')}")
        interleaved(_frames(a), preset, a.runs, (rh, ri, rs or pkg_rs), (RH, RI, pkg_rs))
        return
    print(f"preset {preset.name}; hough twin {a.baseline_hough or 'package'}; nms twin "
          f"{a.baseline_imgproc or 'package'}; segments twin {a.baseline_segments or 'package'}; "
          f"cv2 threads {cv2.getNumThreads()}; OPENBLAS_NUM_THREADS {os.environ.get('OPENBLAS_NUM_THREADS')}")
    results = []
    for name, image in _frames(a):
        res = profile_frame(image, a.runs, preset, rh, ri, rs, quick=a.quick)
        results.append(res)
        if a.per_frame or len(results) == 1 and not a.frames:
            print(name)
            for k, v in res.items():
                print(f"  {k:28s} {v:8.3f}" if isinstance(v, float) else f"  {k:28s} {v:8d}")
    if len(results) > 1:
        _summary(results)


if __name__ == "__main__":
    main()

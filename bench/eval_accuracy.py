#!/usr/bin/env python
"""Accuracy of vanishing-point methods, side by side on the same frames.

Usage::

    python bench/eval_accuracy.py ../shared/data/yud-train [--renders 40] \\
        [--methods thesis-opencv,lu-vp-detect,vpaccel-default,vpaccel-thesis] \\
        [--out results.json] [--markdown [FILE]]

Two data sets:

* **YUD** (the folder given, e.g. ``../shared/data/yud-train``; ``-`` skips it): the share of
  images whose forward VP (the ground-truth VP nearest the optical axis) is estimated within
  1, 3, 5 and 10 degrees (angle between ``K^-1 [u, v, 1]`` and the true direction, sign
  ignored; no VP counts as a failure), all images, the corridor photos (the data's README
  lists them) and the photos whose forward VP lies within ``--near-deg`` (20) degrees of the
  optical axis, separately. Every method is given YUD's intrinsics where it takes them.
* **Renders** (``--renders N``, when ``vpaccel.sim.render`` exists): N frames of corridors
  from a fixed seeded set of poses (yaw, pitch, roll, lateral offset, height) and imaging
  effects, at 576x324 by default, with exact ground truth: error in pixels and degrees
  (median and 90th percentile over the frames where the method gave a VP), misses (no VP,
  or an error over ``--miss-px``), mean ms per frame.

Methods (``--methods``, comma separated, or ``all``):

``thesis-opencv``
    :func:`vpaccel.reference.thesis.thesis_pipeline`, the thesis's pipeline as written, on
    OpenCV (``r = 1`` on the frame as given). ``thesis-opencv-positional`` runs the listing's
    literal positional ``HoughLinesP`` call (``minLineLength=2, maxLineGap=0``).
``ref-lsd-robust``, ``ref-hough-robust``
    :func:`vpaccel.vp.vp_robust` on OpenCV lines (LSD segments; the thesis's edges and
    ``HoughLinesP``): the estimator apart from vpaccel's own line detector.
``lu-vp-detect``
    The public peer (LSD + RANSAC), run in its own environment ``.venv-peers`` (make it with
    ``bash bench/peers/setup_lu_vp_detect.sh``) through ``bench/peers/lu_vp_adapter.py``;
    given the true focal length and principal point; seed 0.
``vpaccel-default``, ``vpaccel-thesis``
    ``vpaccel.detect(image, preset=..., camera=K)``, when that exists (skipped with a note
    otherwise); one warm-up call per frame shape runs outside the timed calls.

Methods are a registry (:data:`METHODS`): a new one is a function from a list of
:class:`Frame` to a list of :class:`Result`. Timings are single-process wall time on this
machine (OpenCV with one thread), stated with the results.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


@dataclass
class Frame:
    """One frame to evaluate: the image (BGR uint8) and its ground truth."""

    id: str
    image: np.ndarray
    K: np.ndarray | None
    gt_px: tuple | None  # forward VP, pixels
    gt_dir: np.ndarray | None  # forward direction, camera frame (y down)
    group: str  # "yud", "render"
    tags: tuple = ()
    path: str | None = None  # a file holding the image (for methods that read files)


@dataclass
class Result:
    vp: Any  # (x, y), or None
    ms: float | None
    note: str | None = None


@dataclass
class Method:
    name: str
    run: Callable[[list], list]
    available: Callable[[], tuple] = lambda: (True, "")
    doc: str = ""


class Unavailable(Exception):
    pass


# ----------------------------------------------------------------------------- methods


def _timed(fn, frames) -> list:
    out = []
    for f in frames:
        t0 = time.perf_counter()
        try:
            vp = fn(f)
            note = None
        except Exception as exc:  # a method that raises has missed that frame
            vp, note = None, f"{type(exc).__name__}: {exc}"
        ms = (time.perf_counter() - t0) * 1e3
        if vp is not None:
            vp = (float(vp[0]), float(vp[1]))
            if not (math.isfinite(vp[0]) and math.isfinite(vp[1])):
                vp, note = None, "non-finite VP"
        out.append(Result(vp, ms, note))
    return out


def _thesis(call: str):
    def run(frames):
        from vpaccel.reference.thesis import thesis_pipeline

        return _timed(lambda f: thesis_pipeline(f.image, hough_call=call).vp, frames)

    return run


def _camera_kwargs(f: Frame) -> dict:
    if f.K is not None:
        return {"camera": f.K, "image_shape": f.image.shape[:2]}
    return {"image_shape": f.image.shape[:2]}


def _ref_lsd_robust(frames):
    import cv2

    from vpaccel.vp import segments_to_lines, vp_robust

    lsd = cv2.createLineSegmentDetector(0)

    def one(f):
        gray = cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)
        segs = lsd.detect(gray)[0]
        if segs is None:
            return None
        segs = np.asarray(segs, np.float64).reshape(-1, 4)
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        keep = length >= 0.03 * max(f.image.shape[:2])
        segs, length = segs[keep], length[keep]
        if len(segs) < 2:
            return None
        mid = 0.5 * (segs[:, :2] + segs[:, 2:])
        est = vp_robust(segments_to_lines(segs), length, points=mid, **_camera_kwargs(f))
        return est.vp

    return _timed(one, frames)


def _ref_hough_robust(frames):
    import cv2

    from vpaccel.reference.thesis import thesis_direction_image
    from vpaccel.vp import segments_to_lines, vp_robust

    def one(f):
        gray = cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)
        edges = thesis_direction_image(gray)
        segs = cv2.HoughLinesP(edges, 1, np.pi / 180, 250, minLineLength=100, maxLineGap=2)
        if segs is None:
            return None
        segs = np.asarray(segs, np.float64).reshape(-1, 4)
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        mid = 0.5 * (segs[:, :2] + segs[:, 2:])
        return vp_robust(segments_to_lines(segs), length, points=mid, **_camera_kwargs(f)).vp

    return _timed(one, frames)


def _peer_python() -> str | None:
    env = os.environ.get("VPACCEL_PEER_PYTHON")
    cands = [env] if env else []
    cands += [os.path.join(ROOT, ".venv-peers", "bin", "python"),
              os.path.join(ROOT, ".venv-peers", "Scripts", "python.exe")]
    for c in cands:
        if c and os.path.isfile(c):
            return c
    return None


def _peer_available():
    py = _peer_python()
    if py is None:
        return False, "no .venv-peers: run `bash bench/peers/setup_lu_vp_detect.sh`"
    return True, py


def _lu_vp_detect(frames):
    import cv2

    py = _peer_python()
    if py is None:
        raise Unavailable("no .venv-peers")
    with tempfile.TemporaryDirectory(prefix="vpaccel-peer-") as tmp:
        items = []
        for i, f in enumerate(frames):
            path = f.path
            if path is None:
                path = os.path.join(tmp, f"{i:05d}.png")
                cv2.imwrite(path, f.image)
            item = {"path": path}
            if f.K is not None:
                item["focal"] = float(f.K[0, 0])
                item["pp"] = [float(f.K[0, 2]), float(f.K[1, 2])]
            items.append(item)
        spec = os.path.join(tmp, "spec.json")
        with open(spec, "w") as fh:
            json.dump({"images": items, "seed": 0, "length_thresh": 30, "threads": 1}, fh)
        proc = subprocess.run([py, os.path.join(HERE, "peers", "lu_vp_adapter.py"), spec],
                              capture_output=True, text=True, check=False)
        recs = [json.loads(l) for l in proc.stdout.splitlines() if l.startswith("{")]
        if len(recs) != len(frames):
            raise RuntimeError(f"lu-vp-detect adapter gave {len(recs)} of {len(frames)} results; "
                               f"stderr: {proc.stderr[-2000:]}")
    return [Result(tuple(r["vp"]) if r["vp"] is not None else None, r["ms"], r["error"]) for r in recs]


def _detect_module():
    import importlib

    try:
        # the module, not the function `vpaccel.detect` that the package exports
        d = importlib.import_module("vpaccel.detector")
    except ImportError as exc:
        return None, f"vpaccel.detector not importable ({exc})"
    return d, ""


def _vpaccel(preset: str):
    def available():
        d, why = _detect_module()
        return (d is not None and hasattr(d, "detect")), why or ("" if hasattr(d, "detect") else "no detect()")

    def run(frames):
        d, why = _detect_module()
        if d is None:
            raise Unavailable(why)
        out = []
        for f in frames:
            # warm-up (compilation, buffers) outside the timed call, once per shape
            key = f.image.shape
            if key not in run._warm:
                _call_detect(d, f, preset)
                run._warm.add(key)
            out.extend(_timed(lambda fr: _vp_of(_call_detect(d, fr, preset)), [f]))
        return out

    run._warm = set()
    return run, available


def _call_detect(d, f: Frame, preset: str):
    kw = {"preset": preset}
    if f.K is not None:
        try:
            return d.detect(f.image, camera=f.K, **kw)
        except TypeError:
            pass
    return d.detect(f.image, **kw)


def _vp_of(det) -> Any:
    if det is None:
        return None
    vp = getattr(det, "vp", det)
    if vp is None:
        return None
    if hasattr(vp, "vp") and not isinstance(vp, (tuple, list, np.ndarray)):
        vp = vp.vp
    if vp is None:
        return None
    vp = np.asarray(vp, dtype=np.float64).reshape(-1)
    return (vp[0], vp[1]) if vp.size >= 2 else None


def _registry() -> dict:
    reg = {}
    for name, fn, doc in (
        ("thesis-opencv", _thesis("keywords"), "thesis pipeline as written (OpenCV HoughLinesP)"),
        ("thesis-opencv-positional", _thesis("positional"), "same, with the listing's literal positional HoughLinesP call"),
        ("ref-lsd-robust", _ref_lsd_robust, "OpenCV LSD segments + vpaccel.vp.vp_robust"),
        ("ref-hough-robust", _ref_hough_robust, "thesis edges + cv2.HoughLinesP + vpaccel.vp.vp_robust"),
    ):
        reg[name] = Method(name, fn, doc=doc)
    reg["lu-vp-detect"] = Method("lu-vp-detect", _lu_vp_detect, _peer_available, "public peer: LSD + RANSAC (own venv)")
    for preset in ("default", "thesis"):
        run, avail = _vpaccel(preset)
        reg[f"vpaccel-{preset}"] = Method(f"vpaccel-{preset}", run, avail, f"vpaccel.detect(preset={preset!r})")
    return reg


METHODS = _registry()
DEFAULT_METHODS = ("thesis-opencv", "lu-vp-detect", "vpaccel-default", "vpaccel-thesis")


# ----------------------------------------------------------------------------- data


def yud_frames(root: str, limit: int | None = None, near_deg: float = 20.0) -> list:
    import cv2

    from vpaccel.datasets import yud_images

    frames = []
    for item in yud_images(root)[:limit]:
        img = cv2.imread(item.path, cv2.IMREAD_COLOR)
        if img is None:
            raise OSError(f"cannot read {item.path}")
        axis = math.degrees(math.acos(min(1.0, abs(float(item.forward_direction[2])))))
        tags = (("corridor",) if item.corridor else ()) + (("near_axis",) if axis <= near_deg else ())
        frames.append(Frame(item.id, img, item.K, item.forward_vp, item.forward_direction, "yud", tags, item.path))
    return frames


def render_frames(n: int, *, width: int = 576, height: int = 324, seed: int = 2026, supersample: int = 3,
                  device: str | None = None) -> tuple:
    """``n`` rendered corridor frames with exact ground truth, or ([], why) without a renderer.

    Poses (position along and across the corridor, height, yaw, pitch, roll), corridors
    (materials seed, width) and imaging effects (exposure, noise, defocus, motion blur,
    vignetting, JPEG) all come from one seeded generator: the same set on every run.
    """
    try:
        from vpaccel.camera import Camera, Pose
        from vpaccel.sim.effects import Effects
        from vpaccel.sim.render import Corridor, render
    except ImportError as exc:
        return [], f"no renderer ({exc})"
    rng = np.random.default_rng(seed)
    cam = Camera.ardrone2(width, height)
    frames = []
    for i in range(n):
        cw = float(rng.uniform(1.3, 2.4))
        corridor = Corridor(width=cw, height=float(rng.uniform(2.3, 3.0)), seed=int(rng.integers(0, 2**31 - 1)))
        pose = Pose.from_degrees(
            x=float(rng.uniform(0.5, 10.0)), y=float(rng.uniform(-0.35, 0.35)) * cw,
            z=float(rng.uniform(0.5, 1.9)), yaw=float(rng.uniform(-25, 25)), pitch=float(rng.uniform(-10, 10)),
            roll=float(rng.uniform(-8, 8)))
        effects = Effects(
            exposure=float(np.exp(rng.uniform(np.log(0.5), np.log(1.6)))),
            vignette=float(rng.uniform(0.0, 0.4)),
            noise_sigma=float(rng.choice([0.0, 2.0, 5.0, 8.0])), noise_seed=i,
            defocus_sigma=float(rng.choice([0.0, 0.0, 0.8, 1.5])),
            motion_length=float(rng.choice([0.0, 0.0, 3.0, 6.0])), motion_angle=float(rng.uniform(0, 180)),
            jpeg_quality=None if rng.random() < 0.5 else int(rng.integers(40, 95)))
        try:
            fr = render(corridor, cam, pose, effects=effects, device=device, supersample=supersample)
        except Exception as exc:
            return frames, f"render failed: {type(exc).__name__}: {exc}"
        gt = np.asarray(fr.truth.vp_distorted, dtype=np.float64)
        d = np.linalg.solve(cam.K, fr.truth.vp_h)
        tags = tuple(k for k, on in (("noise", effects.noise_sigma > 0), ("defocus", effects.defocus_sigma > 0),
                                     ("motion", effects.motion_length > 0), ("jpeg", effects.jpeg_quality is not None))
                     if on)
        frames.append(Frame(f"render-{i:03d}", np.ascontiguousarray(np.asarray(fr.image)[..., :3]), cam.K,
                            (float(gt[0]), float(gt[1])), d / np.linalg.norm(d), "render", tags))
    return frames, ""


# ----------------------------------------------------------------------------- scoring


def _px_err(vp, gt) -> float:
    if vp is None or gt is None:
        return math.inf
    return float(math.hypot(vp[0] - gt[0], vp[1] - gt[1]))


def _deg_err(vp, f: Frame) -> float:
    if vp is None or f.gt_dir is None or f.K is None:
        return math.inf
    from vpaccel.datasets import angular_error_deg

    return angular_error_deg(vp, f.gt_dir, f.K)


def score_yud(frames, results) -> dict:
    def share(sel):
        errs = np.array([_deg_err(r.vp, f) for f, r in zip(frames, results) if sel(f)])
        if len(errs) == 0:
            return None
        d = {f"within_{t}deg": float(np.mean(errs <= t)) for t in (1, 3, 5, 10)}
        d["n"] = int(len(errs))
        d["none"] = int(np.sum(~np.isfinite(errs)))
        d["median_deg"] = float(np.median(errs))
        return d

    ms = [r.ms for r in results if r.ms is not None]
    return {"all": share(lambda f: True), "corridor": share(lambda f: "corridor" in f.tags),
            "near_axis": share(lambda f: "near_axis" in f.tags),
            "ms_mean": float(np.mean(ms)) if ms else None,
            "per_image": {f.id: {"vp": r.vp, "deg": _deg_err(r.vp, f), "note": r.note} for f, r in zip(frames, results)}}


def score_renders(frames, results, miss_px: float) -> dict:
    px = np.array([_px_err(r.vp, f.gt_px) for f, r in zip(frames, results)])
    deg = np.array([_deg_err(r.vp, f) for f, r in zip(frames, results)])
    found = np.isfinite(px)
    ms = [r.ms for r in results if r.ms is not None]

    def q(a, p):
        a = a[np.isfinite(a)]
        return float(np.percentile(a, p)) if len(a) else None

    return {"n": int(len(px)), "none": int((~found).sum()), "misses": int((~found).sum() + (px[found] > miss_px).sum()),
            "median_px": q(px, 50), "p90_px": q(px, 90), "median_deg": q(deg, 50), "p90_deg": q(deg, 90),
            "ms_mean": float(np.mean(ms)) if ms else None,
            "per_frame": {f.id: {"vp": r.vp, "gt": f.gt_px, "px": float(e), "note": r.note}
                          for f, r, e in zip(frames, results, px)}}


# ----------------------------------------------------------------------------- report


def _fmt(v, spec="{:.2f}"):
    return "n/a" if v is None else (spec.format(v) if math.isfinite(v) else "inf")


def markdown(report: dict) -> str:
    lines = []
    m = report["machine"]
    lines.append(f"Machine: {m['platform']}, {m['cpus']} CPUs, Python {m['python']}, OpenCV {m['opencv']}, "
                 f"numpy {m['numpy']}; commit {m['commit']}. Timings: one process, OpenCV 1 thread.")
    lines.append("")
    if report.get("renders"):
        rd = report["renders"]
        lines.append(f"Rendered corridors ({rd['n_frames']} frames, {rd['size']}, seed {rd['seed']}; "
                     f"miss = no VP or error > {rd['miss_px']} px):")
        lines.append("")
        lines.append("| method | median px | p90 px | median deg | p90 deg | misses | ms/frame |")
        lines.append("|---|---|---|---|---|---|---|")
        for name, s in rd["methods"].items():
            if "skipped" in s:
                lines.append(f"| {name} | skipped: {s['skipped']} | | | | | |")
                continue
            lines.append(f"| {name} | {_fmt(s['median_px'])} | {_fmt(s['p90_px'])} | {_fmt(s['median_deg'])} | "
                         f"{_fmt(s['p90_deg'])} | {s['misses']}/{s['n']} | {_fmt(s['ms_mean'], '{:.1f}')} |")
        lines.append("")
    if report.get("renders_note"):
        lines.append(f"Rendered corridors: not run ({report['renders_note']}).")
        lines.append("")
    if report.get("yud"):
        y = report["yud"]
        lines.append(f"YUD ({y['path_name']}, {y['n_frames']} images; forward VP = ground-truth VP nearest the "
                     f"optical axis; near_axis = forward VP within {y['near_deg']:g} deg of the axis; share of "
                     "images within the angle; no VP counts as a failure):")
        lines.append("")
        lines.append("| method | set | <= 1 deg | <= 3 deg | <= 5 deg | <= 10 deg | median deg | no VP | ms/frame |")
        lines.append("|---|---|---|---|---|---|---|---|---|")
        for name, s in y["methods"].items():
            if "skipped" in s:
                lines.append(f"| {name} | skipped: {s['skipped']} | | | | | | | |")
                continue
            for part in ("all", "corridor", "near_axis"):
                d = s[part]
                if d is None:
                    continue
                pc = lambda v: f"{100 * v:.0f}%"  # noqa: E731
                lines.append(f"| {name} | {part} ({d['n']}) | {pc(d['within_1deg'])} | {pc(d['within_3deg'])} | "
                             f"{pc(d['within_5deg'])} | {pc(d['within_10deg'])} | {_fmt(d['median_deg'])} | "
                             f"{d['none']} | {_fmt(s['ms_mean'], '{:.1f}') if part == 'all' else ''} |")
        lines.append("")
    for note in report.get("notes", []):
        lines.append(f"- {note}")
    return "\n".join(lines) + "\n"


def _machine() -> dict:
    import cv2

    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip() or "unknown"
    except OSError:
        commit = "unknown"
    return {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "opencv": cv2.__version__, "numpy": np.__version__,
            "commit": commit}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("data", help="YUD folder (e.g. ../shared/data/yud-train), or '-' for none")
    ap.add_argument("--renders", type=int, default=0, help="number of rendered frames (0: none)")
    ap.add_argument("--size", default="576x324", help="render size WxH")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the render poses and effects")
    ap.add_argument("--supersample", type=int, default=3, help="renderer rays per pixel: n x n")
    ap.add_argument("--render-device", default=None, help="device of the renderer (default: vpaccel's)")
    ap.add_argument("--save-renders", default=None, help="write the rendered frames as PNG into this folder")
    ap.add_argument("--miss-px", type=float, default=20.0, help="render error counted as a miss")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                    help=f"comma separated, or 'all'; known: {', '.join(METHODS)}")
    ap.add_argument("--near-deg", type=float, default=20.0,
                    help="YUD subset 'near_axis': forward VP within this angle of the optical axis")
    ap.add_argument("--limit", type=int, default=None, help="only the first N YUD images")
    ap.add_argument("--out", default=None, help="write the full results (per frame) as JSON here")
    ap.add_argument("--markdown", nargs="?", const="-", default=None,
                    help="print the Markdown table (or write it to the file given)")
    args = ap.parse_args(argv)

    import cv2

    cv2.setNumThreads(1)
    names = list(METHODS) if args.methods == "all" else [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [n for n in names if n not in METHODS]
    if unknown:
        ap.error(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(METHODS)}")
    report: dict = {"machine": _machine(), "notes": []}

    sets = []
    if args.data != "-":
        if not os.path.isdir(args.data):
            ap.error(f"data folder {args.data!r} does not exist")
        fr = yud_frames(args.data, args.limit, args.near_deg)
        report["yud"] = {"path_name": os.path.basename(os.path.normpath(args.data)), "n_frames": len(fr),
                         "near_deg": args.near_deg, "methods": {}}
        sets.append(("yud", fr))
    if args.renders > 0:
        w, h = (int(t) for t in args.size.lower().split("x"))
        fr, why = render_frames(args.renders, width=w, height=h, seed=args.seed, supersample=args.supersample,
                                device=args.render_device)
        if fr and args.save_renders:
            os.makedirs(args.save_renders, exist_ok=True)
            for f in fr:
                cv2.imwrite(os.path.join(args.save_renders, f"{f.id}.png"), f.image)
        if fr:
            report["renders"] = {"n_frames": len(fr), "size": f"{w}x{h}", "seed": args.seed,
                                 "miss_px": args.miss_px, "methods": {}}
            sets.append(("renders", fr))
        if why:
            report["renders_note"] = why
            print(f"renders: {why}", file=sys.stderr)

    for name in names:
        m = METHODS[name]
        ok, why = m.available()
        for key, frames in sets:
            if not ok:
                report[key]["methods"][name] = {"skipped": why}
                continue
            t0 = time.perf_counter()
            try:
                res = m.run(frames)
            except Unavailable as exc:
                report[key]["methods"][name] = {"skipped": str(exc)}
                continue
            sc = score_yud(frames, res) if key == "yud" else score_renders(frames, res, args.miss_px)
            report[key]["methods"][name] = sc
            print(f"{key}: {name}: done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        if not ok:
            report["notes"].append(f"{name} skipped: {why}")

    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    md = markdown(report)
    if args.markdown in (None, "-"):
        sys.stdout.write(md)
    else:
        with open(args.markdown, "w") as fh:
            fh.write(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())

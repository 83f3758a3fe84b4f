"""The ``vpaccel`` command: ``demo`` (built-in corridor), ``detect`` (your images, video or
camera), ``info`` (devices and versions).

``main(argv=None) -> int``; every subcommand has ``--json`` for machine-readable output.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

__all__ = ["main"]


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: CUDA if present, else cpu)")
    p.add_argument("--preset", default="default", choices=["default", "thesis"], help="pipeline preset")
    p.add_argument("--backend", default="auto", choices=["auto", "warp", "reference"],
                   help="auto: Warp on CUDA, the OpenCV/numpy twins on a CPU")
    p.add_argument("--json", action="store_true", help="print one JSON object per frame")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vpaccel", description="Vanishing-point detection for corridor flight.",
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="render a corridor sweep with exact ground truth and detect its VP",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    _common(d)
    d.add_argument("--frames", type=int, default=9, help="frames of the thesis's sideways sweep")
    d.add_argument("--size", default="576x324", help="frame size WxH")
    d.add_argument("--seed", type=int, default=0, help="corridor texture seed")
    d.add_argument("--out", default=None, help="write the first frame with its detection to this PNG")
    t = sub.add_parser("detect", help="detect the VP in an image, a folder, a video or a camera",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    _common(t)
    t.add_argument("source", help="image file, folder of images, video file, or camera index")
    t.add_argument("--camera", default=None, help="intrinsics f,cx,cy or fx,fy,cx,cy in pixels")
    t.add_argument("--out", default=None, help="folder for annotated frames (PNG)")
    t.add_argument("--max-frames", type=int, default=0, help="stop after this many frames (0: all)")
    sub.add_parser("info", help="devices and versions")
    b = sub.add_parser("bench", help="time every stage on the backends present; print the thesis-style tables",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    b.add_argument("--full", action="store_true",
                   help="every size of Table 4.1, 576x324, 1080p and 4K; Warp CPU up to 0.45 Mpx")
    b.add_argument("--sizes", default=argparse.SUPPRESS, help="comma-separated working sizes WxH (default: "
                   "576x324,1280x720; with --full all)")
    b.add_argument("--backends", default=argparse.SUPPRESS,
                   help="comma-separated subset of opencv-1t,opencv-mt,warp-cpu,warp-cuda (default: those "
                   "present; Warp CPU only at 0.2 Mpx and below unless --full)")
    b.add_argument("--presets", default="thesis,default", help="comma-separated presets")
    b.add_argument("--stages", default=argparse.SUPPRESS,
                   help="comma-separated stage names (underscores for spaces) and/or detect (default: all)")
    b.add_argument("--time", type=float, default=argparse.SUPPRESS,
                   help="seconds of timed rounds per case (default 0.15; 0.3 with --full)")
    b.add_argument("--link-ms", type=float, default=50.0, help="radio link time for eq. 5.1's safe speed")
    b.add_argument("--out", default=None, help="also write the records and machine facts to this JSON file")
    b.add_argument("--json", action="store_true", help="print JSON (records, machine, safe speeds) instead of Markdown")
    return ap


def _record(name, det, ms, truth=None) -> dict:
    rec = {"frame": name, "vp": None if det.vp is None else [round(float(v), 3) for v in det.vp],
           "confidence": round(det.confidence, 3), "lines": int(len(det.lines)), "inliers": int(det.inliers.sum()),
           "ms": round(ms, 2), "backend": det.backend, "device": det.device, "preset": det.preset}
    if truth is not None:
        rec["truth"] = [round(float(v), 3) for v in truth]
        rec["error_px"] = None if det.vp is None else round(float(np.hypot(*(np.array(det.vp) - truth))), 3)
    return rec


def _line(rec: dict) -> str:
    vp = "none" if rec["vp"] is None else f"({rec['vp'][0]:8.2f}, {rec['vp'][1]:8.2f})"
    s = f"{rec['frame']:>16s}  vp {vp}  conf {rec['confidence']:.2f}  lines {rec['lines']:3d}  {rec['ms']:7.2f} ms"
    if "truth" in rec:
        err = "miss" if rec["error_px"] is None else f"{rec['error_px']:.2f} px"
        s += f"  truth ({rec['truth'][0]:8.2f}, {rec['truth'][1]:8.2f})  error {err}"
    return s


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"vpaccel: --size must be WxH, e.g. 576x324; got {text!r}")
    if w < 16 or h < 16:
        raise SystemExit(f"vpaccel: --size must be at least 16x16; got {text!r}")
    return w, h


def _demo(args) -> int:
    from .camera import Camera
    from .detector import Detector
    from .draw import draw_detection
    from .sim import Corridor, render_sequence, sideways_sweep

    w, h = _size(args.size)
    corridor = Corridor(seed=args.seed)
    camera = Camera.ardrone2(w, h)
    poses = sideways_sweep(corridor, n_frames=max(1, args.frames))
    det = Detector((h, w, 3), device=args.device, preset=args.preset, backend=args.backend)
    errs, first = [], None
    for i, frame in enumerate(render_sequence(corridor, camera, poses, device=args.device)):
        det.detect(frame.image)  # warm-up (kernel compilation) stays out of the timing
        t0 = time.perf_counter()
        d = det.detect(frame.image)
        ms = (time.perf_counter() - t0) * 1e3
        rec = _record(f"sweep:{i}", d, ms, frame.truth.vp)
        errs.append(np.inf if rec["error_px"] is None else rec["error_px"])
        print(json.dumps(rec) if args.json else _line(rec))
        if first is None:
            first = draw_detection(frame.image, d, truth_vp=frame.truth.vp, truth_lines=frame.truth.lines)
    e = np.array(errs)
    summary = {"frames": len(e), "median_error_px": float(np.median(e)), "max_error_px": float(e.max()),
               "misses": int(np.isinf(e).sum()), "backend": det.backend,
               "device": det.device.alias if det.device is not None else "cpu"}
    print(json.dumps({"summary": summary}) if args.json else
          f"{summary['frames']} frames: median error {summary['median_error_px']:.2f} px, "
          f"max {summary['max_error_px']:.2f} px, misses {summary['misses']} ({det.backend} on {summary['device']})")
    if args.out:
        import cv2

        cv2.imwrite(args.out, first)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _camera_arg(text):
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise SystemExit(f"vpaccel: --camera must be f,cx,cy or fx,fy,cx,cy; got {text!r}")
    if len(vals) not in (3, 4):
        raise SystemExit(f"vpaccel: --camera must be f,cx,cy or fx,fy,cx,cy; got {text!r}")
    return vals


def _detect(args) -> int:
    import os

    import cv2

    from .detector import detect
    from .draw import draw_detection
    from .io import frames_from

    camera = _camera_arg(args.camera)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
    try:
        for i, (name, frame) in enumerate(frames_from(args.source)):
            if args.max_frames and i >= args.max_frames:
                break
            t0 = time.perf_counter()
            d = detect(frame, device=args.device, preset=args.preset, camera=camera, backend=args.backend)
            rec = _record(name, d, (time.perf_counter() - t0) * 1e3)
            print(json.dumps(rec) if args.json else _line(rec), flush=True)
            if args.out:
                stem = name.replace(":", "_").rsplit(".", 1)[0]
                cv2.imwrite(os.path.join(args.out, f"{stem}.png"), draw_detection(frame, d))
    except ValueError as e:
        print(f"vpaccel: {e}", file=sys.stderr)
        return 2
    return 0


def _info(args) -> int:
    import platform

    import cv2
    import warp as wp

    from . import __version__
    from .devices import cuda_devices, default_device, init

    init()
    info = {"vpaccel": __version__, "python": platform.python_version(), "warp": wp.__version__,
            "opencv": cv2.__version__, "numpy": np.__version__, "cuda_devices": cuda_devices(),
            "default_device": default_device(), "cpu": platform.processor() or platform.machine()}
    print(json.dumps(info, indent=2))
    return 0


def _bench(args) -> int:
    from . import bench as B
    from .stages import PRESETS

    for name in ("sizes", "backends", "stages", "time"):  # SUPPRESSed defaults (documented in --help)
        if not hasattr(args, name):
            setattr(args, name, None)

    def items(text):
        return [t.strip() for t in str(text).split(",") if t.strip()]

    try:
        sizes = items(args.sizes) if args.sizes else (list(B.SIZES) if args.full else ["576x324", "1280x720"])
        for s in sizes:
            B.parse_size(s)
    except ValueError as e:
        raise SystemExit(f"vpaccel: --sizes: {e}")
    present = B.available_backends()
    backends = items(args.backends) if args.backends else present
    for name, got, valid in (("--backends", backends, B.BACKENDS), ("--presets", items(args.presets), tuple(PRESETS)),
                             ("--stages", [t.replace("_", " ") for t in items(args.stages or "")], B.case_names())):
        bad = [g for g in got if g not in valid]
        if bad:
            raise SystemExit(f"vpaccel: {name} must be among {', '.join(valid)}; got {', '.join(bad)}")
    missing = [b for b in backends if b not in present]
    if missing:
        raise SystemExit(f"vpaccel: --backends: {', '.join(missing)} not available on this machine "
                         f"(present: {', '.join(present)})")
    stages = [t.replace("_", " ") for t in items(args.stages)] if args.stages else None
    cases = B.grid(sizes, backends, items(args.presets), stages,
                   warp_cpu_max_mpx=B.WARP_CPU_MAX_MPX if args.full else 0.2)
    budget = args.time if args.time is not None else (0.3 if args.full else 0.15)
    if budget <= 0:
        raise SystemExit(f"vpaccel: --time must be positive; got {budget}")

    def budget_for(key):  # Warp's CPU backend (one core) gets a few rounds only
        return budget if key[2] != "warp-cpu" or args.full else min(budget, 0.05)

    def progress(i, n, key, rec, err):
        what = f"{key[0]} {key[1]} {key[2]} {key[3]}"
        res = f"FAILED: {err}" if err else f"{rec.median_ms:10.3f} ms (x{rec.rounds})"
        print(f"[{i:3d}/{n}] {what:52s} {res}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    machine = B.machine_info()
    records, failures = B.run_cases(cases, budget_s=budget, budget_for=budget_for, progress=progress)
    machine["wall_s"] = round(time.perf_counter() - t0, 1)
    command = "vpaccel bench" + (" --full" if args.full else "")
    safe = []
    for r in records:
        if r.stage == B.DETECT:
            t = r.median_ms / 1e3
            safe.append({"preset": r.preset, "size": r.size, "backend": r.backend, "frame_ms": round(r.median_ms, 3),
                         "v_max_link_m_s": round(B.safe_speed(t, args.link_ms / 1e3), 3),
                         "v_max_onboard_m_s": round(B.safe_speed(t), 3)})
    blob = {"machine": machine, "command": command, "records": [r.as_dict() for r in records], "safe_speed": safe,
            "link_ms": args.link_ms, "failures": [{"case": list(k), "error": e} for k, e in failures]}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(blob, f, indent=1)
    if args.json:
        print(json.dumps(blob))
    else:
        notes = [f"{len(records)} cases in {machine['wall_s']} s; Warp CPU at "
                 f"{B.WARP_CPU_MAX_MPX if args.full else 0.2} Mpx and below"]
        print(B.report_markdown(records, machine, title=f"vpaccel bench on {machine['cpu']}"
                                + ("" if machine["gpu"] == "none" else f" + {machine['gpu'].split(' (')[0]}"),
                                command=command, notes=notes, link_s=args.link_ms / 1e3), end="")
    for key, err in failures:
        print(f"vpaccel: check failed: {' '.join(key)}: {err}", file=sys.stderr)
    return 1 if failures else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return {"demo": _demo, "detect": _detect, "info": _info, "bench": _bench}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())

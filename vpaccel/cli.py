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
    from .detect import Detector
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

    from .detect import detect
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


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return {"demo": _demo, "detect": _detect, "info": _info}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())

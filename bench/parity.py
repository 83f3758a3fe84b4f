#!/usr/bin/env python
"""Parity: the same rendered frames on the CPU and on CUDA give the same answer.

Usage (the H100 run of issue 12, item 6)::

    python bench/parity.py --frames 1000 --json parity-h100.json --md parity-h100.md
    python bench/parity.py --frames 50 --cpu warp --presets default     # Warp's CPU backend

For every frame (``bench/eval_accuracy.render_frames``: rendered corridors with noise,
blur, vignetting and JPEG, fixed seed) and preset, the stages run on the CPU (``--cpu
reference``: the OpenCV/numpy twins, what ``backend="auto"`` runs on a CPU-only machine;
``--cpu warp``: Warp's CPU backend) and with Warp on ``--cuda``, and each stage's product
(``vpaccel.stages.STAGE_OUTPUTS``) is compared:

* image stages (resized frame, gray, denoised, gradients, edges): bit for bit;
* lines: the same number, the same votes, coefficients within ``--line-tol`` (1e-6);
* VP: both None, or within ``--vp-tol`` px (1e-3), inliers equal.

Prints a Markdown summary (counts per stage, largest differences, first differing frames)
and writes JSON with ``--json``. Exit status 0 when every frame agrees, 1 otherwise.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:  # the bench folder's helpers, also when this file is imported
    sys.path.insert(0, HERE)
from _emit import add_output_options, emit  # noqa: E402


def host(x):
    return x if isinstance(x, np.ndarray) or not hasattr(x, "numpy") else x.numpy()


def compare_state(a: dict, b: dict, line_tol: float, vp_tol: float) -> dict:
    """Per product key: None when equal, else a short reason; plus the VP and line differences."""
    from vpaccel.stages import STAGE_OUTPUTS

    out, vp_d, line_d = {}, 0.0, 0.0
    for keys in STAGE_OUTPUTS.values():
        for key in keys:
            x, y = a[key], b[key]
            if key == "lines":
                why, line_d = _lines(x, y, line_tol)
            elif key == "vp":
                why, vp_d = _vp(x, y, vp_tol)
            else:
                x, y = host(x), host(y)
                why = None if x.shape == y.shape and np.array_equal(x, y) else (
                    f"shape {x.shape} vs {y.shape}" if x.shape != y.shape else
                    f"{int(np.count_nonzero(x != y))} pixels differ")
            out[key] = why
    return {"why": out, "vp_diff": vp_d, "line_diff": line_d}


def _lines(x, y, tol: float):
    if x.lines.shape != y.lines.shape:
        return f"{len(x.lines)} vs {len(y.lines)} lines", float("inf")
    d = float(np.abs(x.lines - y.lines).max(initial=0.0))
    if not np.array_equal(np.asarray(x.votes), np.asarray(y.votes)):
        return "votes differ", d
    return (None if d <= tol else f"coefficients differ by {d:.3g}"), d


def _vp(x, y, tol: float):
    if (x.vp is None) != (y.vp is None):
        return "VP None on one side", float("inf")
    if x.vp is None:
        return None, 0.0
    d = float(np.hypot(x.vp[0] - y.vp[0], x.vp[1] - y.vp[1]))
    if d > tol:
        return f"VP differs by {d:.3g} px", d
    if not np.array_equal(x.inliers, y.inliers):
        return "inliers differ", d
    return None, d


def run(args) -> dict:
    import vpaccel

    sys.path.insert(0, HERE)
    from eval_accuracy import render_frames

    w, h = (int(v) for v in args.size.lower().split("x"))
    t0 = time.perf_counter()
    frames, why = render_frames(args.frames, width=w, height=h, seed=args.seed, device=args.cuda)
    if why:
        raise SystemExit(f"parity: {why}")
    t_render = time.perf_counter() - t0
    cuda = vpaccel.resolve_device(args.cuda)
    res = {"presets": {}, "render_s": round(t_render, 1)}
    for preset in args.presets.split(","):
        dets = {}
        stats = {"frames": 0, "equal": 0, "vp_found": 0, "max_vp_diff": 0.0, "max_line_diff": 0.0,
                 "by_key": {}, "first_differences": []}
        for f in frames:
            key = (f.image.shape, f.K.tobytes())
            if key not in dets:
                cpu_kw = {"backend": "reference"} if args.cpu == "reference" else {"backend": "warp", "device": "cpu"}
                dets[key] = (vpaccel.Detector(f.image.shape, preset=preset, camera=f.K, **cpu_kw),
                             vpaccel.Detector(f.image.shape, preset=preset, camera=f.K, backend="warp", device=cuda))
            a = dets[key][0].run(f.image).data
            b = dets[key][1].run(f.image).data
            c = compare_state(a, b, args.line_tol, args.vp_tol)
            stats["frames"] += 1
            stats["vp_found"] += a["vp"].vp is not None
            bad = {k: v for k, v in c["why"].items() if v}
            stats["equal"] += not bad
            for k in c["why"]:
                stats["by_key"].setdefault(k, 0)
                stats["by_key"][k] += bool(c["why"][k])
            for k in ("vp_diff", "line_diff"):
                if np.isfinite(c[k]):
                    stats["max_" + k] = max(stats["max_" + k], c[k])
            if bad and len(stats["first_differences"]) < 10:
                stats["first_differences"].append({"frame": f.id, **bad})
        res["presets"][preset] = stats
    res["seconds"] = round(time.perf_counter() - t0, 1)
    res["ok"] = all(s["equal"] == s["frames"] for s in res["presets"].values())
    res.update({
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python bench/parity.py " + " ".join(sys.argv[1:]),
        "host": platform.node(), "cpu_side": args.cpu, "cuda": cuda.alias, "gpu": getattr(cuda, "name", None),
        "size": args.size, "seed": args.seed, "vp_tol_px": args.vp_tol, "line_tol": args.line_tol,
    })
    return res


def markdown(r: dict) -> str:
    lines = [f"Parity {r['date']}, `{r['command']}`: CPU side `{r['cpu_side']}` against Warp on {r['cuda']} "
             f"({r['gpu']}), {r['size']}, seed {r['seed']}; VP tolerance {r['vp_tol_px']} px.", "",
             "| preset | frames | all stages equal | with a VP | largest VP difference (px) | largest line "
             "difference | differing frames per product |", "|---|---|---|---|---|---|---|"]
    for name, s in r["presets"].items():
        per = ", ".join(f"{k} {v}" for k, v in s["by_key"].items() if v) or "none"
        lines.append(f"| {name} | {s['frames']} | {s['equal']} | {s['vp_found']} | {s['max_vp_diff']:.3g} | "
                     f"{s['max_line_diff']:.3g} | {per} |")
    for name, s in r["presets"].items():
        for d in s["first_differences"]:
            lines.append(f"- {name} {d}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--presets", default="default,thesis")
    ap.add_argument("--cpu", default="reference", choices=("reference", "warp"), help="the CPU side")
    ap.add_argument("--cuda", default="cuda", help="the CUDA device")
    ap.add_argument("--size", default="576x324", help="frame size WxH")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--vp-tol", type=float, default=1e-3)
    ap.add_argument("--line-tol", type=float, default=1e-6)
    add_output_options(ap)
    args = ap.parse_args(argv)
    r = run(args)
    emit(r, markdown(r), json_path=args.json, md_path=args.md)
    return 0 if r["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())

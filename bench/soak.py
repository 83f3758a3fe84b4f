#!/usr/bin/env python
"""Soak: one detector over many frames; host and device memory must stay flat.

Usage (the H100 run of issue 12, item 6; about 1,000,000 x 1.5 ms on CUDA)::

    python bench/soak.py --frames 1000000 --device cuda --json soak-h100.json --md soak-h100.md
    python bench/soak.py --frames 20000 --device cpu --backend reference   # the CPU path
    python bench/soak.py --frames 1000000 --device cuda --api batch --batch 128 --on-device   # batches

A few rendered corridors (``bench/eval_accuracy.render_frames``, fixed seed) are cycled
through one :class:`vpaccel.Detector` (or :func:`vpaccel.detect` with ``--api detect``,
which borrows from its pool). Every ``--every`` frames it records the process's resident
memory (``/proc/self/statm``), and on CUDA the device's used memory (``total - free``) and
Warp's memory-pool use. Each frame's VP is compared with that frame's first answer: any
change is counted (``changed``), since the same frame must give the same answer however
long the run.

"Flat" means: after the warm-up checkpoint (the first ``--every`` frames: compilation,
first allocations), host memory grows by at most ``--host-tol-mb`` and device memory by at
most ``--device-tol-mb``. Exit status 0 when flat and no answer changed, 1 otherwise.
The summary goes to stdout as Markdown, and as JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:  # the bench folder's helpers, also when this file is imported
    sys.path.insert(0, HERE)
from _emit import add_output_options, emit  # noqa: E402


def rss_mb() -> float:
    """Resident memory of this process in MiB (Linux), else the peak from ``resource``."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def device_mb(device) -> dict:
    """Used device memory (total - free) and Warp's memory-pool use, MiB; {} on the CPU."""
    if device is None or not getattr(device, "is_cuda", False):
        return {}
    import warp as wp

    out = {"device_used_mb": (device.total_memory - device.free_memory) / 2**20}
    try:
        out["mempool_mb"] = wp.get_mempool_used_mem_current(device) / 2**20
    except Exception:  # no memory pool on this device or Warp release
        pass
    return out


def frames_for(n: int, width: int, height: int, seed: int) -> list:
    sys.path.insert(0, HERE)
    from eval_accuracy import render_frames

    frames, why = render_frames(n, width=width, height=height, seed=seed, supersample=1)
    if why:
        raise SystemExit(f"soak: cannot render frames: {why}")
    return [f.image for f in frames]


def _same(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and a == b)


def soak(args) -> dict:
    import vpaccel
    from vpaccel.devices import init

    w, h = (int(v) for v in args.size.lower().split("x"))
    images = frames_for(args.distinct, w, h, args.seed)
    step = args.batch if args.api == "batch" else 1
    if args.api in ("detector", "batch"):
        det = vpaccel.Detector(images[0].shape, device=args.device, preset=args.preset, backend=args.backend,
                               batch_size=min(step, args.chunk))
        device = det.device
        if args.api == "batch":  # one (B, H, W, 3) array of the frames cycled, B frames a call
            batch = np.stack([images[i % len(images)] for i in range(step)])
            if args.on_device:
                batch = init().array(batch, dtype=init().uint8, device=device)

            def run(i):
                return det.detect_batch(batch)
        else:
            def run(i):
                return [det.detect(images[i % len(images)])]
    else:
        def run(i):
            return [vpaccel.detect(images[i % len(images)], device=args.device, preset=args.preset,
                                   backend=args.backend)]
        device = None if args.backend == "reference" else vpaccel.resolve_device(args.device)
    if device is not None and getattr(device, "is_cuda", False):
        init()
    first = [None] * len(images)
    seen = [False] * len(images)
    changed = misses = 0
    points = []
    t0 = time.perf_counter()
    done = 0
    while done < args.frames:
        for j, d in enumerate(run(done)[:args.frames - done]):
            k = (done + j) % len(images) if args.api != "batch" else j % len(images)
            vp = d.vp
            if vp is None:
                misses += 1
            if not seen[k]:
                first[k], seen[k] = vp, True
            elif not _same(vp, first[k]):
                changed += 1
        before, done = done, min(args.frames, done + step)
        if done // args.every > before // args.every or done == args.frames:
            if device is not None and getattr(device, "is_cuda", False):
                init().synchronize_device(device)
            pt = {"frame": done, "s": round(time.perf_counter() - t0, 3), "rss_mb": round(rss_mb(), 2)}
            pt.update({k2: round(v, 2) for k2, v in device_mb(device).items()})
            points.append(pt)
            if args.progress:
                print(json.dumps(pt), file=sys.stderr, flush=True)
    return summarize(args, points, changed, misses, device)


def summarize(args, points: list, changed: int, misses: int, device) -> dict:
    base = points[0]
    end = points[-1]
    half = points[len(points) // 2]
    out = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python bench/soak.py " + " ".join(sys.argv[1:]),
        "host": platform.node(), "python": platform.python_version(),
        "device": getattr(device, "alias", "cpu") if device is not None else "cpu",
        "gpu": getattr(device, "name", None) if device is not None and getattr(device, "is_cuda", False) else None,
        "backend": args.backend, "preset": args.preset, "size": args.size, "api": args.api,
        "frames": end["frame"], "distinct_frames": args.distinct, "seconds": end["s"],
        "fps": round(end["frame"] / end["s"], 1) if end["s"] else None,
        "misses": misses, "changed": changed,
        "rss_mb_after_warmup": base["rss_mb"], "rss_mb_end": end["rss_mb"],
        "rss_mb_growth": round(end["rss_mb"] - base["rss_mb"], 2),
        "rss_mb_growth_last_half": round(end["rss_mb"] - half["rss_mb"], 2),
    }
    for key in ("device_used_mb", "mempool_mb"):
        if key in base:
            out[f"{key}_after_warmup"] = base[key]
            out[f"{key}_end"] = end[key]
            out[f"{key}_growth"] = round(end[key] - base[key], 2)
    flat = out["rss_mb_growth"] <= args.host_tol_mb and all(
        out.get(f"{k}_growth", 0.0) <= args.device_tol_mb for k in ("device_used_mb", "mempool_mb"))
    out["flat"] = bool(flat)
    out["ok"] = bool(flat and changed == 0)
    out["checkpoints"] = points
    return out


def markdown(s: dict) -> str:
    rows = [
        ("date", s["date"]), ("command", f"`{s['command']}`"), ("device", f"{s['device']} {s['gpu'] or ''}".strip()),
        ("backend / preset / size / api", f"{s['backend']} / {s['preset']} / {s['size']} / {s['api']}"),
        ("frames (distinct)", f"{s['frames']:,} ({s['distinct_frames']})"),
        ("time, fps", f"{s['seconds']:.1f} s, {s['fps']}"),
        ("VP misses, changed answers", f"{s['misses']:,}, {s['changed']}"),
        ("host RSS after warm-up -> end", f"{s['rss_mb_after_warmup']:.1f} -> {s['rss_mb_end']:.1f} MiB "
                                          f"({s['rss_mb_growth']:+.2f}; last half {s['rss_mb_growth_last_half']:+.2f})"),
    ]
    for key, label in (("device_used_mb", "device used"), ("mempool_mb", "Warp memory pool")):
        if f"{key}_end" in s:
            rows.append((f"{label} after warm-up -> end", f"{s[key + '_after_warmup']:.1f} -> {s[key + '_end']:.1f} "
                                                          f"MiB ({s[key + '_growth']:+.2f})"))
    rows.append(("flat, same answers", f"{'yes' if s['flat'] else 'NO'}, {'yes' if s['changed'] == 0 else 'NO'}"))
    return "| soak | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--backend", default="warp", choices=("warp", "reference", "auto"))
    ap.add_argument("--preset", default="default")
    ap.add_argument("--size", default="576x324", help="frame size WxH")
    ap.add_argument("--api", default="detector", choices=("detector", "detect", "batch"),
                    help="Detector.detect per frame, vpaccel.detect, or Detector.detect_batch of --batch frames")
    ap.add_argument("--batch", type=int, default=64, help="frames per detect_batch call (--api batch)")
    ap.add_argument("--chunk", type=int, default=64, help="the detector's batch_size (--api batch)")
    ap.add_argument("--on-device", action="store_true", help="--api batch: the frames as one device array")
    ap.add_argument("--distinct", type=int, default=8, help="rendered frames cycled through")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--every", type=int, default=10_000, help="frames between memory checkpoints")
    ap.add_argument("--host-tol-mb", type=float, default=8.0)
    ap.add_argument("--device-tol-mb", type=float, default=2.0)
    add_output_options(ap, json_help="write the summary (with every checkpoint) here")
    ap.add_argument("--progress", action="store_true", help="print each checkpoint to stderr")
    args = ap.parse_args(argv)
    if min(args.frames, args.every, args.distinct, args.batch, args.chunk) < 1:
        ap.error("--frames, --every, --distinct, --batch and --chunk must be >= 1")
    if args.backend == "reference":
        args.device = None
    s = soak(args)
    emit(s, markdown(s), json_path=args.json, md_path=args.md)
    return 0 if s["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())

"""Time the robust VP on the device (vpaccel.vp_device.segments_vp) against the host's
vp_robust on the same segments of rendered corridors, side by side in one run.

    python bench/vp_device_time.py --device cuda --reps 50 [--json out.json]

Per corridor render (576x324, default preset's Hough and segments on the device): the host
VP (the segments read back, ``vp_robust``), the device VP launched one kernel at a time
(launch + read-back), and the device VP's launches captured as a CUDA graph and replayed
(replay + read-back). Medians in ms; the VPs' largest difference in px.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _median_ms(fn, reps: int) -> float:
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(t))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 4, 7])
    ap.add_argument("--block-dims", type=int, nargs="*", default=[],
                    help="also time the solve with these threads a block (vpaccel.vp_device.BLOCK_DIM)")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import cv2
    import warp as wp
    from test_device_lines import _corridor, _edges

    from vpaccel import hough as H
    from vpaccel import segments as S
    from vpaccel import vp_device
    from vpaccel.vp import vp_robust
    from vpaccel.vp_device import VPWorkspace, segments_vp

    rows = []
    for seed in a.seeds:
        e, gx, gy = _edges(cv2.cvtColor(_corridor(seed), cv2.COLOR_BGR2GRAY))
        shape = e.shape
        dev = a.device
        hws = H.HoughWorkspace.allocate(shape, device=dev, method="dual", gradients=True, max_lines=48)
        sws = S.SegmentWorkspace.allocate(shape, device=dev, max_lines=48)
        vws = VPWorkspace.allocate(sws.capacity, device=dev, max_pair_lines=48)
        wgx, wgy = (wp.array(g, dtype=wp.float32, device=dev) for g in (gx, gy))
        pts = H.compact_edges(wp.array(e, dtype=wp.uint8, device=dev), gx=wgx, gy=wgy, workspace=hws)
        votes = H.hough_dual(pts.points, shape, count=pts.count, grads=pts.grads, gate_deg=4.0, workspace=hws)
        dl = H.device_lines(votes, threshold=25, radius=2, max_lines=48, workspace=hws)
        seg = S.line_segments(dl, pts.points, shape, count=pts.count, grads=pts.grads, gx=wgx, gy=wgy,
                              workspace=sws)
        args = dict(image_shape=shape, max_pair_lines=48)

        def host():
            return vp_robust(seg.lines, np.sqrt(seg.lengths * seg.weights), points=seg.midpoints, **args)

        def device():
            return segments_vp(sws, workspace=vws, **args)

        row = {"seed": seed, "segments": len(seg.lines), "host_ms": _median_ms(host, a.reps),
               "device_ms": _median_ms(device, a.reps), "block_dim": vp_device.BLOCK_DIM}
        default_dim = vp_device.BLOCK_DIM
        for bd in a.block_dims:  # launch + read-back with another block size (compiles once each)
            vp_device.BLOCK_DIM = bd
            row[f"device_ms_block{bd}"] = _median_ms(device, a.reps)
        vp_device.BLOCK_DIM = default_dim
        d = device()
        h = host()
        row["diff_px"] = float(np.hypot(*np.subtract(h.vp, d.vp))) if h.vp and d.vp else None
        if not wp.get_device(dev).is_cpu:
            with wp.ScopedCapture(device=dev) as cap:
                pending = segments_vp(sws, workspace=vws, defer=True, **args)

            def replay():
                wp.capture_launch(cap.graph)
                return pending.result()

            row["graph_ms"] = _median_ms(replay, a.reps)
            wp.synchronize_device(dev)
            t0 = time.perf_counter()
            for _ in range(a.reps):
                wp.capture_launch(cap.graph)
            wp.synchronize_device(dev)
            row["graph_device_ms"] = (time.perf_counter() - t0) * 1e3 / a.reps  # back to back, no read-back
        rows.append(row)
        print(json.dumps(row), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"device": a.device, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

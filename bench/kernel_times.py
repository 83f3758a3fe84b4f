"""Device time of a detector frame, kernel by kernel (Warp's CUDA activity timing).

    python bench/kernel_times.py [--size 576x324] [--frames 10] [--top 22] [--batch B] [--vp-block-dim N]
        [--strip-rows N] [--edge-rows N] [--json out.json]

A `Detector(graph=False)` (launches one by one, so that each kernel, memset and copy is
timed on its own) runs ``--frames`` frames of a rendered corridor, already on the device,
between ``wp.timing_begin(cuda_filter=wp.TIMING_ALL)`` and ``wp.timing_end()``; prints the
device milliseconds per frame of each item, largest first. It is how the H100 run of
2026-12-15 found what holds the frame back (`bench/NOTES.md`; `bench/device_quick.sh`
runs it). With ``--batch B`` it times instead the batched device part of ``detect_batch``
(``vpaccel._warp_stages.batch_device_part`` on a workspace of B frames, launched without a
graph): each item's device time per batch of B frames. CUDA only.
"""

from __future__ import annotations

import argparse
import collections
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="576x324")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--top", type=int, default=22)
    ap.add_argument("--preset", default="default")
    ap.add_argument("--batch", type=int, default=0, help="time the batched device part of B frames")
    ap.add_argument("--vp-block-dim", type=int, default=0,
                    help="threads of the device VP's one-block kernels (vp_device.BLOCK_DIM; 0: the default)")
    ap.add_argument("--strip-rows", type=int, default=-1,
                    help="rows a thread of blur_sobel_strip walks on CUDA (imgproc.STRIP_ROWS; 0: blur_q8 + sobel3)")
    ap.add_argument("--edge-rows", type=int, default=0,
                    help="rows a thread of blur_sobel_strip_edges walks on CUDA (imgproc.EDGE_STRIP_ROWS)")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import vpaccel.imgproc as ops

    if a.strip_rows >= 0:
        ops.STRIP_ROWS["cuda"] = a.strip_rows
    if a.edge_rows > 0:
        ops.EDGE_STRIP_ROWS["cuda"] = a.edge_rows
    if a.vp_block_dim:
        import vpaccel.vp_device as vd

        vd.BLOCK_DIM = a.vp_block_dim
    from vpaccel.camera import Camera, Pose
    from vpaccel.detector import Detector
    from vpaccel.devices import cuda_devices, init
    from vpaccel.sim import Corridor, render_frame

    if not cuda_devices():
        print("kernel_times: no CUDA device (Warp's activity timing is CUDA only)")
        return 2
    wp = init()
    w, h = (int(v) for v in a.size.split("x"))
    frame = render_frame(Corridor(seed=5), Camera.ardrone2(w, h), Pose(x=3.0, y=0.2, z=1.2, yaw=0.08),
                         device="cuda", supersample=1).image
    on_dev = wp.array(frame, dtype=wp.uint8, device="cuda")
    det = Detector(frame.shape, device="cuda", preset=a.preset, backend="warp", graph=False)
    run = (lambda: det.detect(on_dev)) if not a.batch else _batch_part(det, frame, a.batch)
    for _ in range(5):  # compile, allocate, settle
        run()
    wp.synchronize()
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    for _ in range(a.frames):
        run()
    results = wp.timing_end()
    total, count = collections.defaultdict(float), collections.Counter()
    for r in results:
        # "forward kernel vp_solve_b37b4305": the kernel without its module hash
        name = r.name.rsplit("_", 1)[0] if r.name.startswith("forward kernel") else r.name
        total[name] += r.elapsed
        count[name] += 1
    rows = sorted(total.items(), key=lambda kv: -kv[1])
    what = f"a batch of {a.batch} frames" if a.batch else "a frame"
    print(f"{a.size}, preset {a.preset}: {sum(total.values()) / a.frames:.4f} ms of device work {what}")
    for name, ms in rows[:a.top]:
        print(f"{ms / a.frames:8.4f} ms  x{count[name] // a.frames:<3d} {name}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"size": a.size, "preset": a.preset, "frames": a.frames,
                       "ms_per_frame": {k: v / a.frames for k, v in rows},
                       "launches_per_frame": {k: count[k] // a.frames for k, _ in rows}}, f, indent=1)
    return 0


def _batch_part(det, frame, batch: int):
    """The batched device part of ``batch`` copies of ``frame`` on ``det``'s device (a
    callable launching it once)."""
    import numpy as np

    from vpaccel._warp_stages import Workspace, batch_device_part
    from vpaccel.stages import State

    ws = Workspace.allocate(det.shape, det.work_shape, det.preset, det.device, batch=batch)
    ws.frame.assign(np.stack([frame] * batch))
    st = State(det.preset, frame, det.work_shape, camera=None, device=det.device)
    return lambda: batch_device_part(ws, st, True)


if __name__ == "__main__":
    raise SystemExit(main())

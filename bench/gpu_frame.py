"""Frame times of the Warp detector on a GPU, in the layout of issue 8's goal table.

For each working size: the whole ``Detector.detect`` with the frame already on the device
(a Warp array) and from a numpy frame on the host (upload and result included), with the
device part captured as a graph and without, and (side by side) with the lines and the
segment fits on the host, the design before they moved to the device; the numpy frame's host copy
into pinned memory in one thread (``vpaccel._hostcopy`` splits large ones over threads); the
frame with the renderer's camera (the VP's Manhattan step on the host); 64 frames back to back (frames per second);
and the per-stage split (``profile=True``: a synchronisation after every stage, so the
sum is above the frame time). Frames are rendered corridors at the working size (no
resize), preset ``default`` unless ``--preset``. Medians of ``--reps`` calls after a
warm-up. Prints Markdown; ``--json PATH`` writes the numbers.

Usage (on the device machine, see bench/device_run.sh)::

    OPENBLAS_NUM_THREADS=1 python bench/gpu_frame.py [--sizes 576x324,1920x1080,3840x2160]
        [--preset default] [--reps 200] [--json out.json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from vpaccel.camera import Camera, Pose  # noqa: E402
from vpaccel.detector import Detector  # noqa: E402
from vpaccel.devices import init  # noqa: E402
from vpaccel.sim import Corridor, render_frame  # noqa: E402


def _median_ms(fn, reps: int, sync) -> float:
    fn()
    sync()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        sync()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


@contextlib.contextmanager
def _host_vp():
    """The VP on the host (the segments read back, then vp_robust): the design of the
    previous session, for an A/B in the same run."""
    from vpaccel import _warp_stages

    saved = _warp_stages._vp_on_device
    _warp_stages._vp_on_device = lambda st: False
    try:
        yield
    finally:
        _warp_stages._vp_on_device = saved


@contextlib.contextmanager
def _serial_copy():
    """Host copies into pinned memory in the calling thread only (as before session 12)."""
    from vpaccel import _hostcopy

    saved, _hostcopy.PARALLEL_BYTES = _hostcopy.PARALLEL_BYTES, 1 << 62
    try:
        yield
    finally:
        _hostcopy.PARALLEL_BYTES = saved


@contextlib.contextmanager
def _host_lines():
    """The Hough lines and the segment fits on the host (two read-backs a frame): the
    design before the lines moved to the device, for an A/B in the same run."""
    from vpaccel import _warp_stages, stages

    saved = stages.on_device
    stages.on_device = _warp_stages.on_device = lambda p, workspace: False
    try:
        yield
    finally:
        stages.on_device = _warp_stages.on_device = saved


def measure(size: str, preset: str, reps: int, device: str) -> dict:
    wp = init()
    w, h = (int(v) for v in size.split("x"))
    cam = Camera.ardrone2(w, h)
    frame = render_frame(Corridor(seed=5), cam, Pose(x=3.0, y=0.2, z=1.2, yaw=0.08), device=device,
                         supersample=1).image
    on_dev = wp.array(frame, dtype=wp.uint8, device=device)
    sync = (lambda: wp.synchronize_device(device))
    row: dict = {"size": size, "preset": preset}
    for graph in (True, False):
        det = Detector(frame.shape, device=device, preset=preset, backend="warp", graph=graph)
        tag = "graph" if graph else "nograph"
        row[f"device_frame_ms_{tag}"] = _median_ms(lambda: det.detect(on_dev), reps, sync)
        row[f"host_frame_ms_{tag}"] = _median_ms(lambda: det.detect(frame), reps, sync)
    with _host_vp():  # the previous design, side by side: the VP on the host
        det = Detector(frame.shape, device=device, preset=preset, backend="warp", graph=True)
        row["host_frame_ms_graph_host_vp"] = _median_ms(lambda: det.detect(frame), reps, sync)
        row["device_frame_ms_graph_host_vp"] = _median_ms(lambda: det.detect(on_dev), reps, sync)
    with _serial_copy():  # the host copy in one thread, side by side
        det = Detector(frame.shape, device=device, preset=preset, backend="warp", graph=True)
        row["host_frame_ms_graph_serial_copy"] = _median_ms(lambda: det.detect(frame), reps, sync)
    det = Detector(frame.shape, device=device, preset=preset, backend="warp", graph=True, camera=cam.K)
    row["device_frame_ms_graph_camera"] = _median_ms(lambda: det.detect(on_dev), reps, sync)
    row["host_frame_ms_graph_camera"] = _median_ms(lambda: det.detect(frame), reps, sync)
    with _host_lines():  # the design before: lines and segment fits on the host
        det = Detector(frame.shape, device=device, preset=preset, backend="warp", graph=True)
        row["host_frame_ms_graph_host_lines"] = _median_ms(lambda: det.detect(frame), reps, sync)
    det = Detector(frame.shape, device=device, preset=preset, backend="warp")
    batch = [on_dev] * 64
    t = _median_ms(lambda: det.detect_batch(batch), max(3, reps // 32), sync)
    row["batch64_fps"] = 64e3 / t
    prof = [det.detect(on_dev, profile=True).timings for _ in range(max(5, reps // 4))]
    row["stages_ms"] = {k: statistics.median(p[k] for p in prof) for k in prof[0]}
    vp = det.detect(on_dev).vp
    row["vp"] = None if vp is None else [round(float(v), 3) for v in vp]
    return row


def markdown(rows: list[dict], card: str) -> str:
    nan = float("nan")  # (the columns an older run's JSON lacks)
    out = [f"Card: {card}. Medians; `detect` returns a host `Detection` (one read-back of the results).", "",
           "| working size | frame on the device, graph (ms) | same, no graph (ms) | numpy frame, graph (ms) "
           "| numpy frame, no graph (ms) | device frame, graph, VP on the host (ms) | numpy frame, graph, VP on "
           "the host (ms) | numpy frame, graph, lines on the host (ms) | numpy frame, graph, host copy in one "
           "thread (ms) | device frame, graph, with a camera (ms) | numpy frame, graph, with a camera (ms) "
           "| 64 frames back to back (fps) |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['size']} | {r['device_frame_ms_graph']:.3f} | {r['device_frame_ms_nograph']:.3f} | "
                   f"{r['host_frame_ms_graph']:.3f} | {r['host_frame_ms_nograph']:.3f} | "
                   f"{r['device_frame_ms_graph_host_vp']:.3f} | {r['host_frame_ms_graph_host_vp']:.3f} | "
                   f"{r['host_frame_ms_graph_host_lines']:.3f} | {r.get('host_frame_ms_graph_serial_copy', nan):.3f} | "
                   f"{r.get('device_frame_ms_graph_camera', nan):.3f} | {r.get('host_frame_ms_graph_camera', nan):.3f} | "
                   f"{r['batch64_fps']:.0f} |")
    out += ["", "Per stage (`profile=True`, a synchronisation after each stage), ms:", ""]
    names = list(rows[0]["stages_ms"])
    out.append("| working size | " + " | ".join(names) + " |")
    out.append("|---|" + "---:|" * len(names))
    for r in rows:
        out.append(f"| {r['size']} | " + " | ".join(f"{r['stages_ms'][n]:.3f}" for n in names) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="576x324,1920x1080,3840x2160")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    wp = init()
    card = wp.get_device(a.device).name
    rows = [measure(s, a.preset, a.reps, a.device) for s in a.sizes.split(",")]
    print(markdown(rows, card))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"card": card, "warp": wp.__version__, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

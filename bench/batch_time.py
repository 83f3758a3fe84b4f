"""Batches on the GPU: ``Detector.detect_batch`` (B frames' device parts in one captured
graph whose launches carry all B frames) against the designs before it, in frames per second.

For each working size and batch size B: B distinct rendered corridors as one (B, H, W, 3)
array on the device (Warp) and on the host (numpy); the batch's graph replay alone (the
device part of B frames and the read-back; no upload, no host part); the same B frames as
two chunks of B/2 (the first chunk's host part beside the second's device part); the
design of 2026-12-15 (B branches of per-frame launches in one graph, ``BatchGraph``);
frames one after the other through one workspace (``submit`` pipelining frame i's host
part beside frame i + 1's device part); ``detect`` frame by frame; and a stream of 8 B
frames in one call (chunks of B on two workspaces, each chunk's host part beside the next
one's device part: the rate of a server of many cameras), and the same stream as 8 calls of
``submit_batch``, each batch read after the next one is queued. Checks that every
batch detection equals ``detect``'s. Medians of ``--reps`` batches after a warm-up. Prints
Markdown; ``--json PATH`` writes the numbers.

Usage (on the device machine, see bench/device_run.sh)::

    OPENBLAS_NUM_THREADS=1 python bench/batch_time.py [--sizes 576x324,1920x1080]
        [--batches 1,8,32,64] [--reps 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from vpaccel.camera import Camera, Pose  # noqa: E402
from vpaccel.detector import Detector  # noqa: E402
from vpaccel.devices import init  # noqa: E402
from vpaccel.sim import Corridor, render_frame  # noqa: E402

from gpu_frame import _median_ms, _serial_copy  # noqa: E402  (bench/ is on the path: run as a script or from bench/test_batch.py)


def _median_s(fn, reps: int, sync) -> float:
    return _median_ms(fn, reps, sync) / 1e3


def _frames(w: int, h: int, n: int, device: str, distinct: int = 16) -> np.ndarray:
    """``n`` frames: ``distinct`` rendered corridors (on ``device``), cycled."""
    cam = Camera.ardrone2(w, h)
    made = [render_frame(Corridor(seed=11 + i), cam, Pose(x=1.5 + 0.4 * i, y=0.25 * np.sin(i), z=1.2,
                                                          yaw=0.12 * np.cos(1.7 * i)),
                         device=device, supersample=1).image for i in range(min(n, distinct))]
    return np.stack([made[i % len(made)] for i in range(n)])


def _one_by_one(det: Detector, frames) -> list:
    """The design before batches: frames through one workspace, pipelined by ``submit``."""
    out, prev = [], None
    for f in frames:
        handle = det.submit(f)
        if prev is not None:
            out.append(prev.result())
        prev = handle
    return out + [prev.result()]


def _submitted(det: Detector, frames, b: int, n: int) -> list:
    """``n`` frames as calls of ``submit_batch`` of ``b`` frames, each batch's result read
    after the next one is submitted (a server's loop over its cameras' batches)."""
    out, prev = [], None
    for i in range(0, n, b):
        handle = det.submit_batch(frames[i:i + b])
        if prev is not None:
            out += prev.result()
        prev = handle
    return out + prev.result()


@contextlib.contextmanager
def _branches():
    """``detect_batch`` as B branches of per-frame launches (``BatchGraph``) meanwhile."""
    from vpaccel import _warp_stages

    batched, _warp_stages.batched = _warp_stages.batched, (lambda p: False)
    try:
        yield
    finally:
        _warp_stages.batched = batched


def _serial(fn):
    """``fn()`` with the host copies into pinned memory in one thread (as before session 12)."""
    with _serial_copy():
        return fn()


#: Chunks of B frames in the stream column.
STREAM = 8


def measure(size: str, batches: list[int], reps: int, device: str) -> list[dict]:
    wp = init()
    w, h = (int(v) for v in size.split("x"))
    host = _frames(w, h, STREAM * max(batches), device)
    dev = wp.array(host, dtype=wp.uint8, device=device)
    sync = (lambda: wp.synchronize_device(device))
    single = Detector(host.shape[1:], device=device, backend="warp", graph=True)
    want = [single.detect(f) for f in host[:16]] * (len(host) // 16 + 1)
    rows = []
    for b in batches:
        det = Detector(host.shape[1:], device=device, backend="warp", graph=True, batch_size=b)
        got = det.detect_batch(dev[:b])
        same = all(a.vp == c.vp and np.array_equal(a.lines, c.lines) for a, c in zip(got, want[:b]))
        g = det._batched[0, b]
        row = {"size": size, "batch": b, "equal_to_detect": same,
               "device_fps": b / _median_s(lambda: det.detect_batch(dev[:b]), reps, sync),
               "host_fps": b / _median_s(lambda: det.detect_batch(host[:b]), reps, sync),
               "host_fps_serial_copy": _serial(lambda: b / _median_s(lambda: det.detect_batch(host[:b]), reps, sync)),
               "replay_only_fps": b / _median_s(lambda: wp.capture_launch(g.graph), reps, sync),
               "one_by_one_fps": b / _median_s(lambda: _one_by_one(single, [dev[i] for i in range(b)]), reps, sync),
               "detect_fps": b / _median_s(lambda: [single.detect(dev[i]) for i in range(b)], reps, sync)}
        with _branches():  # the design before: B branches of per-frame launches
            old = Detector(host.shape[1:], device=device, backend="warp", graph=True, batch_size=b)
            got = old.detect_batch(dev[:b])
            row["equal_to_detect"] &= all(a.vp == c.vp for a, c in zip(got, want[:b]))
            row["branches_fps"] = b / _median_s(lambda: old.detect_batch(dev[:b]), reps, sync)
            del old
        if b >= 2:  # the same B frames as two chunks of B/2: the first's host part beside the second's device part
            halves = Detector(host.shape[1:], device=device, backend="warp", graph=True, batch_size=b // 2)
            got = halves.detect_batch(dev[:b])
            row["equal_to_detect"] &= all(a.vp == c.vp for a, c in zip(got, want[:b]))
            row["two_chunks_fps"] = b / _median_s(lambda: halves.detect_batch(dev[:b]), reps, sync)
            del halves
        # a stream: STREAM chunks of B in one call (two workspaces, each chunk's host part
        # beside the next one's device part): the rate that a server of many cameras sees
        n = STREAM * b
        got = det.detect_batch(dev[:n])
        row["equal_to_detect"] &= all(a.vp == c.vp for a, c in zip(got, want[:n]))
        row["stream_fps"] = n / _median_s(lambda: det.detect_batch(dev[:n]), max(2, reps // 2), sync)
        # the same stream as one call a batch: submit_batch, the previous batch read meanwhile
        # (absent before session 9: a run of an older tree leaves the column empty)
        if hasattr(det, "submit_batch"):
            got = _submitted(det, dev, b, n)
            row["equal_to_detect"] &= all(a.vp == c.vp for a, c in zip(got, want[:n]))
            row["submitted_fps"] = n / _median_s(lambda: _submitted(det, dev, b, n), max(2, reps // 2), sync)
        rows.append(row)
        del det, g
    return rows


def markdown(rows: list[dict], card: str) -> str:
    out = [f"Card: {card}. Frames per second, medians; preset `default`; distinct rendered corridors.", "",
           "| working size | B | batch, frames on the device | batch, numpy frames | the same, host copy in one "
           "thread | graph replay alone "
           "| two chunks of B/2, overlapped, frames on the device | B branches (2026-12-15), frames on the device "
           "| one by one, pipelined | `detect` frame by frame | a stream of 8 B frames in chunks of B "
           "| 8 calls of `submit_batch` | equal to `detect` |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        out.append(f"| {r['size']} | {r['batch']} | {r['device_fps']:.0f} | {r['host_fps']:.0f} | "
                   f"{r.get('host_fps_serial_copy', float('nan')):.0f} | "
                   f"{r['replay_only_fps']:.0f} | {r.get('two_chunks_fps', float('nan')):.0f} | "
                   f"{r['branches_fps']:.0f} | {r['one_by_one_fps']:.0f} | {r['detect_fps']:.0f} | "
                   f"{r.get('stream_fps', float('nan')):.0f} | {r.get('submitted_fps', float('nan')):.0f} | "
                   f"{'yes' if r['equal_to_detect'] else 'NO'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="576x324,1920x1080")
    ap.add_argument("--batches", default="1,8,32,64")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    wp = init()
    card = wp.get_device(a.device).name
    batches = [int(b) for b in a.batches.split(",")]
    rows = [r for s in a.sizes.split(",") for r in measure(s, batches, a.reps, a.device)]
    print(markdown(rows, card))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"card": card, "warp": wp.__version__, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

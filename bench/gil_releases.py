"""How often, and for how long, a frame of the CPU path releases the GIL (Linux ``perf``).

Puts uprobes on libpython's ``PyEval_SaveThread`` / ``PyEval_RestoreThread`` (what numpy's
and OpenCV's GIL releases call), runs ``--frames`` rendered 576x324 frames through
``vpaccel.detect`` (backend "reference", one thread) under ``perf record``, and prints the
releases per frame by duration: the short ones (a few microseconds, most of them) give a
second thread nothing but a hand-over; only the long ones let frames overlap (the
README's reliability section, threads). Needs ``perf`` and the right to add uprobes (root, or
``perf_event_paranoid`` <= 1 with tracefs access); each probe adds about 1-2 us, so the
durations are upper bounds and the frame is slower than unprobed.

    python bench/gil_releases.py --frames 200
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CHILD = """
import sys, time
sys.path.insert(0, {here!r})
import cv2
cv2.setNumThreads(1)
import vpaccel
from test_pool import _frames
frames, why = _frames()
if why:
    raise SystemExit(why)
for f in frames:
    vpaccel.detect(f, backend="reference")
t0 = time.perf_counter()
for k in range({n}):
    vpaccel.detect(frames[k % len(frames)], backend="reference")
print("WINDOW", time.perf_counter() - t0, flush=True)
"""
BINS = (0, 2, 5, 10, 20, 50, 100, 200, float("inf"))


def _libpython() -> str:
    """The file holding libpython's code: the shared library, else the interpreter itself."""
    lib = os.path.join(sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("LDLIBRARY") or "")
    return os.path.realpath(lib if os.path.isfile(lib) else sys.executable)


def _durations(script_out: str, window: float) -> np.ndarray:
    """Microseconds of each release (a save followed by its restore) in the timed window."""
    t, save = [], []
    for line in script_out.splitlines():
        parts = line.split()
        if len(parts) < 3 or "probe_" not in parts[2]:
            continue
        t.append(float(parts[1].rstrip(":")))
        save.append("SaveThread" in parts[2])
    t, save = np.array(t), np.array(save)
    keep = t >= t[-1] - window
    t, save = t[keep], save[keep]
    pair = np.flatnonzero(save[:-1] & ~save[1:])  # one thread: a save, then its restore
    return (t[pair + 1] - t[pair]) * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args(argv)
    if shutil.which("perf") is None:
        raise SystemExit("gil_releases: needs Linux perf")
    lib = _libpython()
    group = "probe_" + os.path.basename(lib).split(".")[0].replace("-", "_")
    events, added = [], []
    for fn in ("PyEval_SaveThread", "PyEval_RestoreThread"):
        if subprocess.run(["perf", "probe", "-q", "-x", lib, fn], capture_output=True).returncode == 0:
            added.append(f"{group}:{fn}")  # (an existing probe of that name is used as it is)
        events += ["-e", f"{group}:{fn}"]
    try:
        d, window = _record(events, args.frames)
    finally:
        for ev in added:
            subprocess.run(["perf", "probe", "-q", "-d", ev], capture_output=True)
    n = args.frames
    print(f"{n} frames, {1e3 * window / n:.2f} ms per frame probed; {d.size / n:.0f} GIL releases per frame, "
          f"{d.sum() / (1e3 * n):.2f} ms released ({d.sum() / (1e6 * window):.2f} of the frame)")
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        m = (d >= lo) & (d < hi)
        print(f"  {lo:>4g}-{hi:<4g} us: {m.sum() / n:6.1f} per frame, {d[m].sum() / (1e3 * n):6.3f} ms")
    return 0


def _record(events: list, frames: int) -> tuple:
    """perf record of the child's frames: the release durations (us) and the timed window (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        run = subprocess.run(["perf", "record", "-q", *events, "-o", data, sys.executable, "-c",
                              CHILD.format(here=HERE, n=frames)], capture_output=True, text=True)
        window = next((float(x.split()[1]) for x in run.stdout.splitlines() if x.startswith("WINDOW")), None)
        if run.returncode or window is None:
            raise SystemExit(f"gil_releases: perf record failed ({run.returncode}): {run.stderr[-800:]}")
        out = subprocess.run(["perf", "script", "-i", data, "-F", "tid,time,event"], capture_output=True,
                             text=True).stdout
    return _durations(out, window), window


if __name__ == "__main__":
    sys.exit(main())

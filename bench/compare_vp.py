#!/usr/bin/env python
"""`vpaccel.vp.vp_robust` against an older revision of itself: same answers, and how fast.

Usage::

    python bench/compare_vp.py [--rev 5e0ce83] [--yud /work/shared/data/yud-train] \\
        [--renders 60] [--seed 2026] [--backend reference] [--cache PATH | --no-cache] [--repeat 5]

The inputs are the exact ``vp_robust`` calls of the detector's VP stage (``vpaccel.stages._vp``
is intercepted): rendered corridors (``bench/eval_accuracy.render_frames``, 576x324, each
run with its camera K, again with ``camera=None`` and again with neither ``points`` nor
``max_pair_lines``, as the VP stage calls it on Hough lines) and the YUD photos (at their size, with
K). The old function is loaded from ``git show REV:vpaccel/vp.py``. Equal means: both VPs None
or within 1e-6 px, identical inliers, confidence within 1e-9. Timings: median over the calls
of the best of ``--repeat`` runs, one thread (``OPENBLAS_NUM_THREADS=1``, ``cv2.setNumThreads(1)``).

The captured calls are cached as a pickle in the user's cache folder
(``$XDG_CACHE_HOME/vpaccel`` or ``~/.cache/vpaccel``, mode 0700, one file per set of inputs);
unpickling runs code, so a cache file is read only when it and its folder belong to this
user and nobody else can write them (never from a shared temporary folder).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import importlib.util
import pickle
import stat
import subprocess
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def capture(yud: str | None, n_renders: int, *, seed: int = 2026, backend: str = "reference") -> list:
    """The VP stage's ``vp_robust`` calls as (name, args, kwargs)."""
    import vpaccel.stages as stages
    from vpaccel.detector import Detector

    sys.path.insert(0, HERE)
    from eval_accuracy import render_frames

    calls = []
    real = stages.vp_robust

    def spy(*a, **kw):
        calls.append((a, kw))
        return real(*a, **kw)

    stages.vp_robust = spy
    out = []
    try:
        frames = []
        if n_renders:
            fr, why = render_frames(n_renders, seed=seed, device="cpu")
            if why:
                print("renders:", why, file=sys.stderr)
            frames += [(f.id, f.image, f.K) for f in fr]
        if yud and yud != "-":
            from vpaccel.datasets import yud_camera, yud_images
            K = yud_camera(yud)
            for im in yud_images(yud):
                frames.append((f"yud-{im.id}", im.load(), K))
        dets = {}
        for name, img, K in frames:
            key = (img.shape, None if K is None else tuple(np.asarray(K).ravel()))
            if key not in dets:
                dets[key] = Detector(img.shape, backend=backend, camera=K)
            calls.clear()
            dets[key].run(img)
            for a, kw in calls:
                out.append((name, a, kw))
                if name.startswith("render"):
                    out.append((name + "-noK", a, {**kw, "camera": None}))
                    # the Hough-lines call of the VP stage: no points, 80 pair lines
                    out.append((name + "-noP", a, {k: v for k, v in kw.items() if k not in ("points", "max_pair_lines")}))
    finally:
        stages.vp_robust = real
    return out


def cache_folder() -> str:
    """The user's own cache folder for vpaccel (``$XDG_CACHE_HOME/vpaccel``, ``~/.cache/vpaccel``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "vpaccel")


def default_cache_path(yud: str | None, renders: int, seed: int, backend: str) -> str:
    """One cache file per set of inputs, so that other options never read a stale one."""
    tag = f"{os.path.basename(os.path.normpath(yud)) if yud and yud != '-' else 'noyud'}-r{renders}-s{seed}-{backend}"
    return os.path.join(cache_folder(), f"compare_vp-{tag}.pkl")


def _private(path: str, *, folder: bool = False) -> str | None:
    """Why ``path`` may not be trusted (None: owned by this user, writable by nobody else)."""
    st = os.stat(path) if folder else os.lstat(path)  # the file itself must not be a link
    if not (stat.S_ISDIR(st.st_mode) if folder else stat.S_ISREG(st.st_mode)):
        return "not a folder" if folder else "not a regular file"
    if st.st_uid != os.getuid():
        return f"owned by uid {st.st_uid}, not {os.getuid()}"
    if st.st_mode & 0o022:
        return f"writable by group or others (mode {st.st_mode & 0o777:o})"
    return None


def read_cache(path: str):
    """The cached calls at ``path``, or None when there are none or they cannot be trusted."""
    if not os.path.exists(path):
        return None
    why = _private(path) or _private(os.path.dirname(os.path.abspath(path)), folder=True)
    if why:
        print(f"compare_vp: not reading cache {path}: {why}", file=sys.stderr)
        return None
    with open(path, "rb") as fh:
        return pickle.load(fh)


def write_cache(path: str, calls) -> None:
    """Write the calls at ``path``, readable and writable by this user only."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, mode=0o700, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(calls, fh)
    os.replace(tmp, path)


def load_old(rev: str):
    src = subprocess.run(["git", "show", f"{rev}:vpaccel/vp.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    path = f"/tmp/vp_old_{rev}.py"
    with open(path, "w") as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location("vp_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["vp_old"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def same(a, b) -> tuple:
    if (a.vp is None) != (b.vp is None):
        return False, "vp None on one side"
    d = 0.0 if a.vp is None else float(np.hypot(a.vp[0] - b.vp[0], a.vp[1] - b.vp[1]))
    if d > 1e-6:
        return False, f"vp differs by {d:.3g} px"
    if a.inliers.shape != b.inliers.shape or not np.array_equal(a.inliers, b.inliers):
        return False, "inliers differ"
    if abs(a.confidence - b.confidence) > 1e-9:
        return False, f"confidence differs by {abs(a.confidence - b.confidence):.3g}"
    return True, f"{d:.2g}"


def best_ms(fn, repeat: int) -> float:
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t) * 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rev", default="5e0ce83", help="git revision of the old vpaccel/vp.py")
    ap.add_argument("--yud", default="/work/shared/data/yud-train")
    ap.add_argument("--renders", type=int, default=60)
    ap.add_argument("--seed", type=int, default=2026, help="seed of the render poses and effects")
    ap.add_argument("--backend", default="reference", help="detector backend that makes the lines")
    ap.add_argument("--cache", default=None,
                    help="pickle of the captured calls (default: one per input set in the user's cache folder)")
    ap.add_argument("--no-cache", action="store_true", help="capture the calls again and write no cache")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    path = None if args.no_cache else (args.cache or default_cache_path(args.yud, args.renders, args.seed,
                                                                         args.backend))
    calls = read_cache(path) if path else None
    if calls is None:
        calls = capture(args.yud, args.renders, seed=args.seed, backend=args.backend)
        if path:
            write_cache(path, calls)
    from vpaccel.vp import vp_robust as new
    old = load_old(args.rev).vp_robust

    bad, t_old, t_new, maxd, n_none = [], {}, {}, 0.0, 0
    for name, a, kw in calls:
        eo, en = old(*a, **kw), new(*a, **kw)
        ok, why = same(eo, en)
        if en.vp is None:
            n_none += 1
        if not ok:
            bad.append((name, why))
        elif en.vp is not None:
            maxd = max(maxd, float(np.hypot(eo.vp[0] - en.vp[0], eo.vp[1] - en.vp[1])))
        group = "yud" if name.startswith("yud") else "render" + next((t for t in ("-noK", "-noP") if name.endswith(t)), "-K")
        t_old.setdefault(group, []).append(best_ms(lambda: old(*a, **kw), args.repeat))
        t_new.setdefault(group, []).append(best_ms(lambda: new(*a, **kw), args.repeat))
    print(f"{len(calls)} calls ({n_none} without a VP): {len(calls) - len(bad)} equal, {len(bad)} differ; "
          f"largest VP difference among equal {maxd:.3g} px")
    for name, why in bad:
        print(f"  DIFFERS {name}: {why}")
    print(f"{'set':<12} {'calls':>5} {'old ms (median)':>16} {'new ms (median)':>16} {'speed-up':>9}")
    allo, alln = [], []
    for g in t_old:
        o, n_ = np.median(t_old[g]), np.median(t_new[g])
        allo += t_old[g]
        alln += t_new[g]
        print(f"{g:<12} {len(t_old[g]):>5} {o:>16.3f} {n_:>16.3f} {o / n_:>8.2f}x")
    o, n_ = np.median(allo), np.median(alln)
    print(f"{'all':<12} {len(allo):>5} {o:>16.3f} {n_:>16.3f} {o / n_:>8.2f}x")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

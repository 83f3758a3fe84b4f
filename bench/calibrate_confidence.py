#!/usr/bin/env python
"""Fit and check :data:`vpaccel.confidence.MODEL`: P(VP error < 3 px at the working size).

Usage::

    python bench/calibrate_confidence.py [--renders 400] [--check 300] \\
        [--yud ../shared/data/yud-train] [--markdown FILE]

1. ``--renders`` corridor frames (576x324, poses and imaging effects from
   ``bench/eval_accuracy.render_frames``: exposure, vignetting, noise, defocus, motion blur,
   JPEG), seeds 1000 + 20 k, each as rendered and with clutter drawn in (5-40 distractor
   segments, 0-5 near-vertical edges and, in 70 % of frames, a second family of 3-8 lines
   through another point, of random grey, as doors, posters, cables and side corridors give
   a real corridor: without them every render is easy and the fit trusts photos too much), are
   run through both presets, with and without the camera intrinsics (the CLI's usual case
   has none): eight samples per rendered frame.
2. A logistic regression (Newton's method, small L2 penalty, numpy) of "error under 3
   working pixels" on :func:`vpaccel.confidence.features` gives the weights; the sigma factor
   makes the median of error / sigma over the frames within 10 px equal to the Rayleigh
   median (1.1774): errors then spread as the covariance says.
3. The fit is checked on ``--check`` other renders (seeds 5000 + 20 k) and on the York Urban
   photos (``--yud``; skipped when absent): a reliability table (confidence bin, frames, mean
   confidence, observed share within 3 px, median error) for the README.

It prints the ``MODEL`` dict to paste into ``vpaccel/confidence.py`` and the tables.
Single process, CPU (OpenCV twins), a few minutes for the default sizes.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

BINS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 0.97, 1.0001)
RAYLEIGH_MEDIAN = math.sqrt(2 * math.log(2))


def _samples(frames):
    """(features, error in working px, covariance) for every frame, preset and camera case."""
    import vpaccel
    from vpaccel.confidence import features, work_scale

    rows = []
    for f in frames:
        for preset in ("default", "thesis"):
            for K in (None, f.K):
                d = vpaccel.detect(f.image, preset=preset, camera=K, backend="reference")
                sc = work_scale(preset, f.image.shape)
                if d.vp is None:
                    rows.append((None, math.inf, None, preset))
                    continue
                x, _, cov = features(d.vp, d.lines, d.votes, work_scale=sc, thesis=preset == "thesis")
                err = float(np.hypot(d.vp[0] - f.gt_px[0], d.vp[1] - f.gt_px[1])) * sc
                rows.append((x, err, cov, preset))
    return rows


def clutter(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``image`` with distractor segments, near-vertical edges and a second line family drawn in."""
    import cv2

    h, w = image.shape[:2]
    img = image.copy()
    for _ in range(int(rng.integers(5, 40))):
        x, y, n, a = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(15, 150), rng.uniform(0, math.pi)
        g = int(rng.integers(0, 256))
        cv2.line(img, (int(x), int(y)), (int(x + n * math.cos(a)), int(y + n * math.sin(a))), (g, g, g),
                 int(rng.integers(1, 3)), cv2.LINE_AA)
    for _ in range(int(rng.integers(0, 6))):
        x, y0, n, g = rng.uniform(0, w), rng.uniform(0, h / 2), rng.uniform(40, h), int(rng.integers(0, 256))
        cv2.line(img, (int(x), int(y0)), (int(x + rng.normal(0, 3)), int(y0 + n)), (g, g, g),
                 int(rng.integers(1, 4)), cv2.LINE_AA)
    if rng.random() < 0.7:  # a second family of lines through another point (a side corridor, a door)
        p = np.array([rng.uniform(-0.5 * w, 1.5 * w), rng.uniform(-0.5 * h, 1.5 * h)])
        for _ in range(int(rng.integers(3, 9))):
            a = rng.uniform(0, math.pi)
            d = np.array([math.cos(a), math.sin(a)])
            t0, t1 = sorted(rng.uniform(-1.2 * w, 1.2 * w, 2))
            if t1 - t0 < 30:
                continue
            g = int(rng.integers(0, 256))
            cv2.line(img, _ipt(p + t0 * d), _ipt(p + t1 * d), (g, g, g), int(rng.integers(1, 3)), cv2.LINE_AA)
    return img


def _ipt(p) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def render_set(n: int, seed0: int):
    """``n`` renders, each also with clutter (seeded by ``seed0``): 2 n frames."""
    import dataclasses

    from eval_accuracy import render_frames

    rng = np.random.default_rng(seed0)
    frames = []
    for k in range(0, n, 20):
        got, why = render_frames(min(20, n - k), seed=seed0 + k, device="cpu")
        if why:
            raise SystemExit(f"calibrate_confidence: renders failed: {why}")
        for f in got:
            frames += [f, dataclasses.replace(f, id=f"{f.id}-clutter", image=clutter(f.image, rng))]
    return frames


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2) -> np.ndarray:
    w = np.zeros(X.shape[1])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-X @ w))
        g = X.T @ (p - y) + l2 * w
        H = (X * (p * (1 - p))[:, None]).T @ X + l2 * np.eye(len(w))
        step = np.linalg.solve(H, g)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def fit(rows) -> dict:
    from vpaccel.confidence import MODEL, TOLERANCE_PX

    ok = [r for r in rows if r[0] is not None]
    X = np.array([r[0] for r in ok])
    y = np.array([r[1] < TOLERANCE_PX for r in ok], float)
    w = fit_logistic(X, y)
    ratios = [r[1] / math.sqrt(np.linalg.eigvalsh(r[2])[-1]) for r in ok if r[2] is not None and r[1] < 10]
    factor = float(np.median(ratios) / RAYLEIGH_MEDIAN) if ratios else 1.0
    return {"names": MODEL["names"], "weights": tuple(round(float(v), 4) for v in w),
            "sigma_factor": round(factor, 4)}


def reliability(rows, model) -> list:
    """Rows of (bin, frames, mean confidence, share within 3 px, median error px); a miss
    (no VP) has confidence 0 and counts as outside."""
    from vpaccel.confidence import TOLERANCE_PX

    w = np.asarray(model["weights"])
    p = np.array([0.0 if r[0] is None else 1 / (1 + math.exp(-float(w @ r[0]))) for r in rows])
    e = np.array([r[1] for r in rows])
    out = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        m = (p >= lo) & (p < hi)
        if m.any():
            out.append((f"{lo:.2f}-{min(hi, 1.0):.2f}", int(m.sum()), float(p[m].mean()),
                        float((e[m] < TOLERANCE_PX).mean()), float(np.median(e[m]))))
    out.append(("all", len(p), float(p.mean()), float((e < TOLERANCE_PX).mean()), float(np.median(e))))
    return out


def table(title: str, rows) -> str:
    lines = [f"**{title}**", "", "| confidence | samples | mean confidence | within 3 px | median error (px) |",
             "|---|---:|---:|---:|---:|"]
    for b, n, mp, obs, med in rows:
        lines.append(f"| {b} | {n} | {mp:.3f} | {obs:.3f} | {'miss' if math.isinf(med) else f'{med:.2f}'} |")
    return "\n".join(lines) + "\n"


def yud_set(root: str):
    import cv2

    from eval_accuracy import Frame
    from vpaccel.datasets import yud_images

    frames = []
    for item in yud_images(root):
        img = cv2.imread(item.path, cv2.IMREAD_COLOR)
        frames.append(Frame(item.id, img, item.K, tuple(item.forward_vp), item.forward_direction, "yud", (), item.path))
    return frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--renders", type=int, default=400, help="calibration renders (each also with clutter)")
    ap.add_argument("--check", type=int, default=300, help="held-out renders")
    ap.add_argument("--yud", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "yud-train"))
    ap.add_argument("--markdown", default=None, help="also write the tables to this file")
    a = ap.parse_args(argv)
    train = _samples(render_set(a.renders, 1000))
    model = fit(train)
    print("MODEL =", model)
    parts = [f"Fitted {datetime.date.today()} on {a.renders} renders x (as rendered, with clutter) x 2 presets x "
             "(with, without camera), "
             f"{platform.processor() or platform.machine()}, `python bench/calibrate_confidence.py "
             f"--renders {a.renders} --check {a.check}`.\n",
             table(f"Renders, held out ({a.check} frames x 2 x 4)",
                   reliability(_samples(render_set(a.check, 5000)), model))]
    if a.yud and os.path.isdir(a.yud):
        yud = _samples(yud_set(a.yud))
        parts.append(table("York Urban photos (51 x 4; ground truth: the forward VP)", reliability(yud, model)))
        for preset in ("default", "thesis"):
            parts.append(table(f"York Urban, {preset} preset", reliability([r for r in yud if r[3] == preset], model)))
    text = "\n".join(parts)
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

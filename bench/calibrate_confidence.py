#!/usr/bin/env python
"""Fit and check :data:`vpaccel.confidence.MODEL`: P(VP error < 3 px at the working size).

Usage::

    python bench/calibrate_confidence.py [--renders 400] [--check 300] \\
        [--negatives 480] [--negatives-check 240] [--yud ../shared/data/yud-train] [--markdown FILE]

1. ``--renders`` corridor frames (576x324, poses and imaging effects from
   ``bench/eval_accuracy.render_frames``: exposure, vignetting, noise, defocus, motion blur,
   JPEG), seeds 1000 + 20 k, each in three kinds (:data:`KINDS`): as rendered; with clutter
   drawn in (5-40 distractor segments, 0-5 near-vertical edges and, in 70 % of frames, a
   second family of 3-8 lines through another point, of random grey, as doors, posters,
   cables and side corridors give a real corridor); and photo-like (:func:`photo_like`: the
   clutter, then band-limited texture over part of the frame, occluders and a soft shadow, a
   radial lens distortion with the ground truth moved exactly, a JPEG round trip, each by
   chance). Without the harder kinds every render is easy and the fit trusts photos too
   much. Each is run through both presets, with and without the camera intrinsics (the
   CLI's usual case has none): twelve samples per rendered frame.
   ``--negatives`` frames without a corridor (:mod:`vpaccel.sim.negatives`: noise, texture,
   walls, random line clutter, frontal grids, shapes, some JPEG'd; seed 1, every kind in
   turn), with and without the AR.Drone camera, through both presets: a VP found there is
   an error (none is right), so each is a "not within 3 px" sample.
2. A logistic regression (Newton's method, small L2 penalty, numpy) of "error under 3
   working pixels" on :func:`vpaccel.confidence.features` gives the weights; the sigma factor
   makes the median of error / sigma over the frames within 10 px equal to the Rayleigh
   median (1.1774): errors then spread as the covariance says.
3. The fit is checked on ``--check`` other renders (seeds 5000 + 20 k), kind by kind, and on
   the York Urban photos (``--yud``; skipped when absent), which are never fitted on (no
   weight, feature or effect was chosen by them): mean confidence against the observed share
   within 3 px, the log loss, and a reliability table (confidence bin, samples, mean
   confidence, observed share within 3 px, median error) for the README; and on
   ``--negatives-check`` other negative frames (seed 2): by kind and preset, the share with
   a VP and with a confidence above 0.5 and 0.8 (0 is right).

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
    """(features, error in working px, covariance, preset) for every frame, preset and camera
    case; the error is infinite without a VP and for every VP of a negative frame."""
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
                # a negative frame (no ground truth) has no right VP: any VP is an error
                err = math.inf if f.gt_px is None else float(np.hypot(d.vp[0] - f.gt_px[0], d.vp[1] - f.gt_px[1])) * sc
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


def lens(image: np.ndarray, gt, K: np.ndarray, k1: float):
    """``image`` through a radial lens distortion ``k1``, zoomed so that the frame stays
    filled (a barrel lens sees wider): returns (image, ground truth, camera of the result).

    The ground truth moves exactly: the ideal VP's normalised coordinates through the same
    distortion. The detector (which has no lens model) meets curved lines, as in a photo.
    """
    import cv2

    from vpaccel.camera import Camera

    h, w = image.shape[:2]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    r0 = math.hypot(max(cx, w - 1 - cx) / fx, max(cy, h - 1 - cy) / fy)  # the frame's corner
    zoom = 1.0 / (1.0 + k1 * r0 * r0) if k1 < 0 else 1.0
    out_cam = Camera(w, h, fx * zoom, fy * zoom, cx, cy, k1, 0.0)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = out_cam.undistort(np.column_stack([u.ravel(), v.ravel()]))
    src_x = (cx + (ideal[:, 0] - cx) / zoom).reshape(h, w).astype(np.float32)
    src_y = (cy + (ideal[:, 1] - cy) / zoom).reshape(h, w).astype(np.float32)
    out = cv2.remap(image, src_x, src_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    ideal_gt = np.array([[cx + (gt[0] - cx) * zoom, cy + (gt[1] - cy) * zoom]])
    g = out_cam.distort(ideal_gt)[0]
    return out, (float(g[0]), float(g[1])), out_cam


def _texture(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Band-limited noise (foliage, brick, carpet, print) over a random part of the frame."""
    import cv2

    h, w = image.shape[:2]
    scale = float(rng.choice([1.5, 3.0, 6.0]))
    noise = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), scale)
    noise *= float(rng.uniform(10, 45)) / (noise.std() + 1e-6)
    if rng.random() < 0.5:  # hard-edged blobs rather than soft shading
        noise = np.sign(noise) * float(rng.uniform(8, 30))
    a = rng.uniform(0, 2 * math.pi)
    x, y = np.meshgrid(np.arange(w) - rng.uniform(0, w), np.arange(h) - rng.uniform(0, h))
    mask = (x * math.cos(a) + y * math.sin(a)) > 0  # a half-plane: one wall, the ground, a tree
    out = image.astype(np.float32) + (noise * mask)[..., None]
    return np.clip(out, 0, 255).astype(np.uint8)


def _occluders(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """1-3 filled shapes of random grey (people, furniture, cars, pillars) and a soft shadow."""
    import cv2

    h, w = image.shape[:2]
    img = image.copy()
    for _ in range(int(rng.integers(1, 4))):
        g = int(rng.integers(0, 256))
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        if rng.random() < 0.5:
            axes = (int(rng.uniform(0.03, 0.15) * w), int(rng.uniform(0.1, 0.4) * h))
            cv2.ellipse(img, c, axes, float(rng.uniform(-20, 20)), 0, 360, (g, g, g), -1, cv2.LINE_AA)
        else:
            d = (int(rng.uniform(0.03, 0.2) * w), int(rng.uniform(0.05, 0.5) * h))
            cv2.rectangle(img, c, (c[0] + d[0], c[1] + d[1]), (g, g, g), -1, cv2.LINE_AA)
    if rng.random() < 0.6:  # a shadow or a bright patch with a soft edge across the frame
        a = rng.uniform(0, 2 * math.pi)
        x, y = np.meshgrid(np.arange(w) - rng.uniform(0, w), np.arange(h) - rng.uniform(0, h))
        t = 1.0 / (1.0 + np.exp(-(x * math.cos(a) + y * math.sin(a)) / rng.uniform(2, 30)))
        f = 1.0 + (rng.uniform(0.35, 1.6) - 1.0) * t
        img = np.clip(img.astype(np.float32) * f[..., None], 0, 255).astype(np.uint8)
    return img


def photo_like(frame, rng: np.random.Generator):
    """A render made harder in the ways a photo is: clutter (:func:`clutter`), texture over
    part of the frame, occluders and a shadow, a lens distortion and a JPEG round trip, each
    with its own chance. Returns a frame with the moved ground truth and camera."""
    import dataclasses

    from vpaccel.sim.effects import jpeg_roundtrip

    img = clutter(frame.image, rng)
    if rng.random() < 0.6:
        img = _texture(img, rng)
    if rng.random() < 0.6:
        img = _occluders(img, rng)
    gt, K = frame.gt_px, frame.K
    if rng.random() < 0.8:
        img, gt, cam = lens(img, gt, K, float(rng.uniform(-0.15, 0.03)))
        K = cam.K
    if rng.random() < 0.5:
        img = jpeg_roundtrip(img, int(rng.integers(40, 95)))
    return dataclasses.replace(frame, id=f"{frame.id}-photo", image=img, gt_px=gt, K=K,
                               tags=frame.tags + ("photo-like",))


#: The kinds of sample each render gives: as rendered, with clutter, photo-like.
KINDS = ("rendered", "clutter", "photo-like")


def render_set(n: int, seed0: int, kinds=KINDS):
    """``n`` renders, each in every one of ``kinds`` (seeded by ``seed0``): ``n * len(kinds)`` frames."""
    import dataclasses

    from eval_accuracy import render_frames

    rng = np.random.default_rng(seed0)
    frames = []
    for k in range(0, n, 20):
        got, why = render_frames(min(20, n - k), seed=seed0 + k, device="cpu")
        if why:
            raise SystemExit(f"calibrate_confidence: renders failed: {why}")
        for f in got:
            # every kind draws from rng, so a frame's clutter does not depend on `kinds`
            made = {"rendered": f,
                    "clutter": dataclasses.replace(f, id=f"{f.id}-clutter", image=clutter(f.image, rng)),
                    "photo-like": photo_like(f, rng)}
            frames += [made[kind] for kind in kinds]
    return frames


def negative_set(n: int, seed: int):
    """``n`` frames without a corridor (:func:`vpaccel.sim.negatives.negative_frames`, 576x324)
    as :class:`eval_accuracy.Frame` with no ground truth (``group`` the kind) and the
    AR.Drone camera, so that :func:`_samples` runs them with and without it."""
    from eval_accuracy import Frame
    from vpaccel.camera import Camera
    from vpaccel.sim.negatives import negative_frames

    K = Camera.ardrone2(576, 324).K
    return [Frame(f.id, f.image, K, None, None, f.kind, f.tags) for f in negative_frames(n, seed)]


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


def _sigma_ratios(rows) -> np.ndarray:
    """Error / unscaled sigma (worst axis) of the samples found within 10 px."""
    return np.array([r[1] / math.sqrt(np.linalg.eigvalsh(r[2])[-1]) for r in rows
                     if r[0] is not None and r[2] is not None and r[1] < 10])


def fit(rows, sigma_rows=None) -> dict:
    """The logistic weights from ``rows``; the sigma factor from ``sigma_rows`` (default
    ``rows``): the median of error / sigma there made the Rayleigh median."""
    from vpaccel.confidence import MODEL, TOLERANCE_PX

    ok = [r for r in rows if r[0] is not None]
    X = np.array([r[0] for r in ok])
    y = np.array([r[1] < TOLERANCE_PX for r in ok], float)
    w = fit_logistic(X, y)
    ratios = _sigma_ratios(rows if sigma_rows is None else sigma_rows)
    factor = float(np.median(ratios) / RAYLEIGH_MEDIAN) if len(ratios) else 1.0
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


def _probabilities(rows, model) -> np.ndarray:
    w = np.asarray(model["weights"])
    return np.array([0.0 if r[0] is None else 1 / (1 + math.exp(-float(w @ r[0]))) for r in rows])


def summary_table(title: str, groups: dict, model) -> str:
    """One row per group of samples: mean confidence against the observed share within 3 px,
    and the log loss (lower is better; 0.69 is a coin)."""
    from vpaccel.confidence import TOLERANCE_PX

    lines = [f"**{title}**", "", "| samples | n | mean confidence | within 3 px | log loss |",
             "|---|---:|---:|---:|---:|"]
    for name, rows in groups.items():
        if not rows:
            continue
        p = np.clip(_probabilities(rows, model), 1e-6, 1 - 1e-6)
        y = np.array([r[1] < TOLERANCE_PX for r in rows], float)
        ll = float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))
        lines.append(f"| {name} | {len(rows)} | {p.mean():.3f} | {y.mean():.3f} | {ll:.3f} |")
    return "\n".join(lines) + "\n"


def sigma_table(title: str, groups: dict, model) -> str:
    """How errors spread against ``sigma_px`` (samples within 10 px): the median of error /
    sigma over the Rayleigh median (1.00: as stated) and the share within 2 sigma (0.86)."""
    lines = [f"**{title}**", "", "| samples | found within 10 px | median error / sigma (1.00 = as stated) "
             "| within 2 sigma (0.86 = as stated) |", "|---|---:|---:|---:|"]
    for name, rows in groups.items():
        q = _sigma_ratios(rows) / model["sigma_factor"]
        if len(q):
            lines.append(f"| {name} | {len(q)} | {np.median(q) / RAYLEIGH_MEDIAN:.2f} | {(q < 2).mean():.2f} |")
    return "\n".join(lines) + "\n"


def negative_table(title: str, frames, rows, model) -> str:
    """Negative frames by kind and preset: the share with a VP, with a confidence above 0.5
    and 0.8, and the mean confidence (0 is right everywhere)."""
    p = _probabilities(rows, model)
    found = np.array([r[0] is not None for r in rows])
    kind = np.repeat([f.group for f in frames], 4)  # four samples a frame (_samples)
    preset = np.array([r[3] for r in rows])
    lines = [f"**{title}**", "", "| kind | preset | samples | with a VP | confidence > 0.5 | > 0.8 | mean confidence |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for pr in ("default", "thesis"):
        for k in sorted(set(kind)) + ["all"]:
            m = (preset == pr) & ((kind == k) | (k == "all"))
            if m.any():
                lines.append(f"| {k} | {pr} | {int(m.sum())} | {found[m].mean():.3f} | {(p[m] > 0.5).mean():.3f} | "
                             f"{(p[m] > 0.8).mean():.3f} | {p[m].mean():.3f} |")
    return "\n".join(lines) + "\n"


def _by_kind(frames, rows) -> dict:
    """``rows`` (four per frame, in :func:`_samples` order) grouped by the frame's kind."""
    kind = [next((k for k in KINDS[1:] if f.id.endswith("-" + k.split("-")[0])), KINDS[0]) for f in frames]
    groups = {k: [] for k in KINDS}
    for i, r in enumerate(rows):
        groups[kind[i // 4]].append(r)
    return {**groups, "all": list(rows)}


def _fit_model(a) -> dict:
    """The model fitted on ``a.renders`` renders and ``a.negatives`` negative frames."""
    train_frames = render_set(a.renders, 1000)
    train = _samples(train_frames)
    # sigma_px is scaled on the renders as rendered and with clutter only (as before the
    # photo-like kind came): the tracker weighs each VP by it, and the harder kinds are
    # reported below rather than folded in.
    kinds = _by_kind(train_frames, train)
    negatives = _samples(negative_set(a.negatives, 1))
    return fit(train + negatives, kinds["rendered"] + kinds["clutter"])


def _check_tables(a, model) -> list:
    """The held-out tables of ``model``: renders, negative frames, York Urban."""
    check_frames = render_set(a.check, 5000)
    check = _samples(check_frames)
    neg_frames = negative_set(a.negatives_check, 2)
    parts = [summary_table(f"Held-out renders ({a.check} x {len(KINDS)} kinds x 2 presets x 2)",
                           _by_kind(check_frames, check), model),
             table("Held-out renders, every kind", reliability(check, model)),
             sigma_table("sigma_px, held-out renders, default preset",
                         {k: [r for r in v if r[3] == "default"] for k, v in _by_kind(check_frames, check).items()},
                         model),
             negative_table(f"Held-out frames without a corridor ({a.negatives_check} x 2 presets x 2)",
                            neg_frames, _samples(neg_frames), model)]
    if a.yud and os.path.isdir(a.yud):  # a check only: nothing is fitted on the photos
        yud = _samples(yud_set(a.yud))
        groups = {f"York Urban, {p} preset": [r for r in yud if r[3] == p] for p in ("default", "thesis")}
        parts.append(summary_table("York Urban photos, held out (51 x 2 presets x 2)", groups, model))
        parts.append(table("York Urban, default preset", reliability(groups["York Urban, default preset"], model)))
        parts.append(sigma_table("sigma_px, York Urban", {"York Urban, default preset":
                                                         groups["York Urban, default preset"]}, model))
    return parts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--renders", type=int, default=400, help="calibration renders (each in every kind)")
    ap.add_argument("--check", type=int, default=300, help="held-out renders")
    ap.add_argument("--negatives", type=int, default=480, help="frames without a corridor to fit on (seed 1)")
    ap.add_argument("--negatives-check", type=int, default=240, help="held-out frames without a corridor (seed 2)")
    ap.add_argument("--no-fit", action="store_true", help="check the current MODEL only (nothing is fitted)")
    ap.add_argument("--yud", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "yud-train"))
    ap.add_argument("--markdown", default=None, help="also write the tables to this file")
    a = ap.parse_args(argv)
    from vpaccel.confidence import MODEL

    model = MODEL if a.no_fit else _fit_model(a)
    print("MODEL =", model)
    how = (f"The current MODEL checked {datetime.date.today()}" if a.no_fit else
           f"Fitted {datetime.date.today()} on {a.renders} renders x ({', '.join(KINDS)}) and {a.negatives} "
           "frames without a corridor, x 2 presets x (with, without camera)")
    cmd = " --no-fit" if a.no_fit else f" --renders {a.renders} --negatives {a.negatives}"
    text = "\n".join([f"{how}, {platform.processor() or platform.machine()}, `python bench/calibrate_confidence.py"
                      f"{cmd} --check {a.check} --negatives-check {a.negatives_check}`.\n", *_check_tables(a, model)])
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

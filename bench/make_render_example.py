"""Make ``docs/render_example.png``: rendered corridor frames with their ground truth drawn.

Top: a clean frame (seed 1) with the four floor/ceiling-wall boundary lines (the visible
parts, from the ground truth's segments) and the vanishing point. Bottom: the thesis's
illumination problem and camera effects on another corridor (exposure, noise, motion blur,
glare of the lights, JPEG). Also prints the CPU time per 576x324 frame.

Usage: ``python bench/make_render_example.py [--out docs/render_example.png] [--device cpu]``
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import cv2
import numpy as np

from vpaccel.camera import Camera, Pose
from vpaccel.sim import LINE_NAMES, Corridor, Effects, Renderer

COLOURS = {"floor_left": (0, 200, 255), "floor_right": (0, 255, 0), "ceiling_left": (255, 160, 0),
           "ceiling_right": (255, 0, 255)}


def draw_truth(frame, scale=4):
    """The ground truth drawn with sub-pixel precision (cv2 shift = 2 bits)."""
    img = frame.image.copy()
    t = frame.truth
    h, w = img.shape[:2]
    s = 1 << 2

    def pt(p):  # pixel centre convention: integer coordinates are pixel centres
        return int(round(p[0] * s)), int(round(p[1] * s))

    for name, seg in zip(LINE_NAMES, t.segments):
        if not np.isfinite(seg).all():
            continue
        ok, p0, p1 = cv2.clipLine((0, 0, w * s, h * s), pt(seg[0]), pt(seg[1]))
        if ok:
            cv2.line(img, p0, p1, COLOURS[name], 1, cv2.LINE_AA, shift=2)
    if np.isfinite(t.vp).all():
        c = pt(t.vp)
        cv2.circle(img, c, 5 * s, (0, 0, 255), 1, cv2.LINE_AA, shift=2)
        cv2.line(img, (c[0] - 10 * s, c[1]), (c[0] + 10 * s, c[1]), (0, 0, 255), 1, cv2.LINE_AA, shift=2)
        cv2.line(img, (c[0], c[1] - 10 * s), (c[0], c[1] + 10 * s), (0, 0, 255), 1, cv2.LINE_AA, shift=2)
    return img


def label(img, text, scale=0.45):
    out = img.copy()
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    box = out[4:th + base + 10, 4:tw + 14]
    box[:] = (box * 0.35).astype(np.uint8)
    cv2.putText(out, text, (9, th + 8), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/render_example.png")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args(argv)

    cam = Camera.ardrone2(576, 324)
    r = Renderer(cam, device=args.device, supersample=3)
    cor = Corridor(seed=1, length=40.0)
    pose = Pose(x=3.5, y=0.25, z=1.05, yaw=0.06, pitch=0.02, roll=-0.03)
    main_frame = r.render(cor, pose)
    vp = main_frame.truth.vp
    top = label(draw_truth(main_frame), f"seed 1, y = +25 cm, yaw 3.4 deg: VP ({vp[0]:.2f}, {vp[1]:.2f})")

    cor2 = Corridor(seed=4, length=40.0)
    p2 = Pose(x=2.0, y=-0.2, z=1.2, yaw=-0.04, pitch=-0.06)
    panels = [
        ("exposure 0.45", Effects(exposure=0.45)),
        ("exposure 2.2 + glare", Effects(exposure=2.2, bloom=0.6, bloom_sigma=10.0)),
        ("noise 8 + motion blur 9 px", Effects(noise_sigma=8.0, motion_length=9.0, motion_angle=20.0)),
        ("defocus 2 px + JPEG q=15", Effects(defocus_sigma=2.0, jpeg_quality=15)),
    ]
    small = []
    for text, eff in panels:
        img = r.render(cor2, p2, effects=eff).image
        small.append(label(cv2.resize(img, (288, 162), interpolation=cv2.INTER_AREA), text))
    bottom = np.vstack([np.hstack(small[:2]), np.hstack(small[2:])])
    sheet = np.vstack([top, np.full((4, 576, 3), 255, np.uint8), bottom])
    cv2.imwrite(args.out, sheet)
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")

    # timing: one kernel launch per frame, compiled and warmed up above
    times = {}
    for ss in (1, 2, 3):
        rr = Renderer(cam, device=args.device, supersample=ss)
        rr.render(cor, pose)
        ts = []
        for i in range(args.repeats):
            t0 = time.perf_counter()
            rr.render(cor, pose.replace(x=3.5 + 0.1 * i))
            ts.append(time.perf_counter() - t0)
        times[ss] = ts
        print(f"576x324, {args.device}, supersample {ss} ({ss * ss} rays/px): median {statistics.median(ts) * 1e3:.1f} ms, "
              f"min {min(ts) * 1e3:.1f}, max {max(ts) * 1e3:.1f} (n={len(ts)})")
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python
"""The thesis's sideways sweep (figure 4.2), measured: lateral-offset, height, VP and heading
errors of the raw per-frame measurement, the default tracker and the thesis mode.

Usage::

    python bench/eval_sweep.py [--sizes 596x336,298x168] [--frames 121] [--device cpu]
                               [--noise 2] [--jpeg 85] [--cache /tmp/vpaccel-sweep] [--json FILE]

Prints a Markdown table per frame size. The sweep: ``vpaccel.sim.sideways_sweep`` in the
default ``Corridor()`` (1.5 m wide, 2.5 m high, seed 0: tiles, doors, skirting boards,
ceiling lights), 3 m from the entrance at 1 m height, centre -> left 0.6 m -> centre ->
right 0.6 m, the AR.Drone 2.0 camera (92 degrees) at the given size; sensor noise
(``--noise`` grey levels) and a JPEG round trip (``--jpeg``) as a video link would add.

Columns (all from ``vpaccel.detect``'s default preset on the CPU reference backend, unless
said):

``raw``
    Per frame, no memory: the detection's own VP, :func:`vpaccel.geometry.corridor_pose`
    with ``width=1.5``.
``tracker``
    :class:`vpaccel.track.VPTracker` (default mode) on the detections; the tracked VP and
    the previous frame's pose (``prior=``) into ``corridor_pose``.
``tracker (vp)``
    The same with ``measurement="vp"``: the detection's own VP as a point measurement
    instead of one angle per line.
``thesis``
    The thesis's method end to end: the ``thesis`` preset's detection, the thesis-mode EKF,
    and the offset from the VP's displacement times a cm-per-pixel factor calibrated, as in
    the thesis, on a separate calibration sweep of 13 known positions
    (:func:`vpaccel.geometry.calibrate_vp_offset`).
``thesis EKF + lines``
    The thesis-mode EKF on the default detections, its VP into ``corridor_pose``: what the
    thesis's filter gives with this project's geometry.

Heading error is ``|heading - 0|`` (the sweep is at zero yaw); the VP error is the distance
to the renderer's exact VP. A second table per size follows a forward flight
(``vpaccel.sim.forward_flight``: lateral drift, heading drift, attitude wobble), where the VP
moves: raw, the default tracker, the tracker fed the true body rates as an IMU would
(``yaw_rate``, ``pitch_rate``), and the thesis's filter. Frames where a method gives no offset count as misses (left out
of the RMS, listed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import sys
import time

import numpy as np

WIDTH = 1.5  # metres, the thesis's corridor (``--width``)
SEED = 0  # the corridor's materials (``--seed``)


def _corridor():
    from vpaccel.sim import Corridor

    return Corridor(width=WIDTH, seed=SEED)


def _size(text):
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def render(size, poses, *, device, noise, jpeg, cache, tag):
    """Frames of ``poses`` at ``size`` (cached as .npz under ``cache``) and their truths."""
    from vpaccel.camera import Camera
    from vpaccel.sim import Effects, ground_truth, render_sequence

    cam = Camera.ardrone2(*size)
    cor = _corridor()
    key = hashlib.sha1(repr((size, [tuple(vars(p).values()) for p in poses], noise, jpeg)
                            + ((WIDTH, SEED) if (WIDTH, SEED) != (1.5, 0) else ())).encode()).hexdigest()[:12]
    path = None if not cache else os.path.join(cache, f"{tag}_{size[0]}x{size[1]}_{key}.npz")
    truths = [ground_truth(cor, cam, p) for p in poses]
    if path and os.path.exists(path):
        return np.load(path)["images"], truths, cam

    def eff(i, pose):
        return Effects(noise_sigma=noise, noise_seed=i + 1, jpeg_quality=jpeg)

    images = np.stack([f.image for f in render_sequence(cor, cam, poses, effects=eff, device=device)])
    if path:
        os.makedirs(cache, exist_ok=True)
        np.savez_compressed(path, images=images)
    return images, truths, cam


def detect_all(images, cam, preset):
    from vpaccel.detector import Detector

    det = Detector(images.shape[1:], preset=preset, backend="reference", camera=cam.K)
    return [det.detect(im) for im in images]


def run_raw(dets, cam):
    from vpaccel.geometry import corridor_pose

    return [corridor_pose(d, cam, width=WIDTH) for d in dets], [d.vp for d in dets], sum(d.vp is not None for d in dets)


def run_tracked(dets, cam, mode, measurement="lines"):
    from vpaccel.geometry import corridor_pose
    from vpaccel.track import VPTracker

    trk = VPTracker(cam.shape, mode=mode, camera=cam, measurement=measurement)
    poses, vps, prior, n = [], [], None, 0
    for d in dets:
        u = trk.step(d)
        n += u.used > 0
        p = corridor_pose(d, cam, width=WIDTH, vp=u.vp, vp_cov=u.vp_cov, prior=prior)
        prior = p if p is not None and p.offset is not None else prior
        poses.append(p)
        vps.append(u.vp)
    return poses, vps, n


def run_thesis(dets, cam, calib):
    """Thesis EKF on the thesis preset; offset = VP displacement / calibrated px per metre."""
    from vpaccel.geometry import rotation_from_vp
    from vpaccel.track import VPTracker

    trk = VPTracker(cam.shape, mode="thesis")
    offsets, vps, headings, n = [], [], [], 0
    for d in dets:
        u = trk.step(d)
        n += u.used > 0
        vps.append(u.vp)
        headings.append(rotation_from_vp(u.vp, cam.K)[0])
        # no calibration without a VP that moves (the thesis preset finding no lines)
        offsets.append(calib.offset(u.vp) if abs(calib.px_per_m) > 1e-6 else None)
    if n == 0:  # the filter never updated: its "VP" is its starting point, not a measurement
        vps = headings = [None] * len(dets)
    return offsets, vps, headings, n


def calibrate(size, args):
    """The thesis's calibration: the thesis pipeline's tracked VP at 13 known offsets."""
    from vpaccel.geometry import calibrate_vp_offset
    from vpaccel.sim import sideways_sweep
    from vpaccel.track import VPTracker

    poses = sideways_sweep(_corridor(), n_frames=13, waypoints=(-1.0, 1.0))
    images, truths, cam = render(size, poses, device=args.device, noise=args.noise, jpeg=args.jpeg,
                                 cache=args.cache, tag="calib")
    dets = detect_all(images, cam, "thesis")
    vx = []
    for d in dets:  # the thesis settles its filter at each position (30 frames of the same view)
        trk = VPTracker(cam.shape, mode="thesis")
        for _ in range(30):
            u = trk.step(d)
        vx.append(u.vp[0])
    return calibrate_vp_offset(vx, [p.y for p in poses])


def _stats(err):
    e = np.asarray([v for v in err if v is not None and np.isfinite(v)], dtype=np.float64)
    if len(e) == 0:
        return math.nan, math.nan
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def evaluate(size, args) -> dict:
    from vpaccel.sim import sideways_sweep

    poses = sideways_sweep(_corridor(), n_frames=args.frames)
    t0 = time.time()
    images, truths, cam = render(size, poses, device=args.device, noise=args.noise, jpeg=args.jpeg,
                                 cache=args.cache, tag="sweep")
    t_render = time.time() - t0
    dets = detect_all(images, cam, "default")
    dets_thesis = detect_all(images, cam, "thesis")
    calib = calibrate(size, args)
    true_y = np.array([p.y for p in poses])
    true_z = np.array([p.z for p in poses])
    true_vp = np.array([t.vp for t in truths])
    cols = {}
    for name, (pp, vps, n) in (("raw", run_raw(dets, cam)), ("tracker", run_tracked(dets, cam, "default")),
                               ("tracker (vp)", run_tracked(dets, cam, "default", "vp")),
                               ("thesis EKF + lines", run_tracked(dets, cam, "thesis"))):
        off = [None if p is None or p.offset is None else p.offset for p in pp]
        hgt = [None if p is None or p.height is None else p.height for p in pp]
        hd = [None if p is None else math.degrees(p.heading) for p in pp]
        cols[name] = _column(off, hgt, hd, vps, true_y, true_z, true_vp)
        cols[name]["measured"] = n
    off, vps, hd, n = run_thesis(dets_thesis, cam, calib)
    cols["thesis"] = _column(off, [None] * len(off), [None if h is None else math.degrees(h) for h in hd], vps,
                             true_y, true_z, true_vp)
    cols["thesis"]["measured"] = n
    cols["thesis"]["px_per_cm"] = calib.px_per_m / 100.0
    return {"size": f"{size[0]}x{size[1]}", "mpx": size[0] * size[1] / 1e6, "frames": len(poses),
            "render_s": round(t_render, 1), "columns": cols}


def _column(off, hgt, hd, vps, true_y, true_z, true_vp) -> dict:
    n = len(true_y)
    oe = [None if off[i] is None else 100.0 * (off[i] - true_y[i]) for i in range(n)]
    he = [None if hgt[i] is None else 100.0 * (hgt[i] - true_z[i]) for i in range(n)]
    ve = [None if vps[i] is None else float(np.hypot(*(np.asarray(vps[i]) - true_vp[i]))) for i in range(n)]
    hde = [None if hd[i] is None else abs(hd[i]) for i in range(n)]
    o_rms, o_max = _stats(oe)
    z_rms, z_max = _stats(he)
    v_rms, v_max = _stats(ve)
    h_rms, h_max = _stats(hde)
    return {"offset_rms_cm": o_rms, "offset_max_cm": o_max, "height_rms_cm": z_rms, "height_max_cm": z_max,
            "vp_rms_px": v_rms, "vp_max_px": v_max, "heading_rms_deg": h_rms, "heading_max_deg": h_max,
            "offset_misses": sum(v is None for v in oe), "offset_err_cm": oe}


def markdown(res: dict) -> str:
    cols = ["raw", "tracker", "tracker (vp)", "thesis", "thesis EKF + lines"]
    c = res["columns"]

    def f(v, nd=2):
        return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"

    rows = [
        ("frames with a VP measurement", "measured"),
        ("lateral offset RMS (cm)", "offset_rms_cm"), ("lateral offset max (cm)", "offset_max_cm"),
        ("frames without an offset", "offset_misses"),
        ("height RMS (cm)", "height_rms_cm"), ("height max (cm)", "height_max_cm"),
        ("VP error RMS (px)", "vp_rms_px"), ("VP error max (px)", "vp_max_px"),
        ("heading error RMS (deg)", "heading_rms_deg"), ("heading error max (deg)", "heading_max_deg"),
    ]
    out = [f"**{res['size']} ({res['mpx']:.2f} Mpx), {res['frames']} frames**", "",
           "| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for label, key in rows:
        vals = [str(c[k][key]) if key in ("offset_misses", "measured") else f(c[k][key], 3 if "deg" in key else 2)
                for k in cols]
        out.append(f"| {label} | " + " | ".join(vals) + " |")
    out.append("")
    if c["thesis"]["measured"]:
        out.append(f"Thesis calibration: {f(c['thesis']['px_per_cm'], 3)} px of VP shift per cm of offset.")
    else:
        out.append("The thesis preset found no lines at this size (its Hough threshold of 250 votes): no VP, no offset.")
    return "\n".join(out)


def flight(size, args) -> str:
    """A forward flight (moving VP): where a filter earns its keep, with and without the IMU."""
    from vpaccel.geometry import corridor_pose
    from vpaccel.sim import forward_flight
    from vpaccel.track import VPTracker

    poses = forward_flight(_corridor(), start=2.0, distance=3.0, speed=0.5, fps=30, drift=0.1, yaw_rate=0.05,
                           wobble=0.02, seed=3)
    images, truths, cam = render(size, poses, device=args.device, noise=args.noise, jpeg=args.jpeg,
                                 cache=args.cache, tag="flight")
    dets = detect_all(images, cam, "default")
    true_vp = np.array([t.vp for t in truths])
    yaw_rate = np.gradient([p.yaw for p in poses], 1 / 30)
    pitch_rate = np.gradient([p.pitch for p in poses], 1 / 30)
    rows = []
    for name in ("raw", "tracker", "tracker + IMU rates", "tracker (vp)", "tracker (vp) + IMU rates", "thesis EKF"):
        trk = VPTracker(cam.shape, camera=cam, mode="thesis" if name == "thesis EKF" else "default",
                        measurement="vp" if "(vp)" in name else "lines")
        ev, eo, eh, prior = [], [], [], None
        for i, d in enumerate(dets):
            if name == "raw":
                vp, cov = d.vp, None
            else:
                kw = dict(yaw_rate=yaw_rate[i], pitch_rate=pitch_rate[i]) if "IMU" in name else {}
                u = trk.step(d, **kw)
                vp, cov = u.vp, u.vp_cov
            r = corridor_pose(d, cam, width=WIDTH, vp=vp, vp_cov=cov, roll=poses[i].roll, prior=prior)
            prior = r if name != "raw" and r is not None and r.offset is not None else prior
            ev.append(None if vp is None else float(np.hypot(*(np.asarray(vp) - true_vp[i]))))
            eo.append(None if r is None or r.offset is None else 100 * (r.offset - poses[i].y))
            eh.append(None if r is None else math.degrees(abs(r.heading - poses[i].yaw)))
        (vr, vm), (orr, om), (hr, hm) = _stats(ev), _stats(eo), _stats(eh)
        rows.append(f"| {name} | {vr:.2f} / {vm:.2f} | {orr:.2f} / {om:.2f} | {sum(v is None for v in eo)} | "
                    f"{hr:.3f} / {hm:.3f} |")
    return "\n".join([f"**Forward flight, {size[0]}x{size[1]}: {len(poses)} frames at 30 fps, 0.5 m/s, lateral drift "
                      "0.1 m/s, heading drift 0.05 rad/s, attitude wobble 0.02 rad**", "",
                      "| | VP error RMS / max (px) | offset RMS / max (cm) | frames without an offset | "
                      "heading error RMS / max (deg) |", "|---|---|---|---|---|"] + rows)


def _yud_truth(img):
    """Heading, pitch, roll (vpaccel.Pose's ZYX) of a YUD photo from its Manhattan frame:
    the corridor axis is the forward VP's direction, up the one nearest the image's -y."""
    from scipy.spatial.transform import Rotation

    from vpaccel.camera import CAM_FROM_BODY

    D = img.directions
    fwd = D[:, img.forward] * np.sign(D[2, img.forward])
    others = [k for k in range(3) if k != img.forward]
    k_up = max(others, key=lambda k: abs(D[1, k]))
    up = D[:, k_up] * -np.sign(D[1, k_up])  # camera y points down
    up = up - fwd * (fwd @ up)
    up /= np.linalg.norm(up)
    left = np.cross(up, fwd)
    R = np.stack([fwd, left, up], axis=1)  # world (corridor) axes in camera coordinates
    R_wb = (CAM_FROM_BODY.T @ R).T
    yaw, pitch, roll = Rotation.from_matrix(R_wb).as_euler("ZYX")
    return yaw, pitch, roll


def yud_check(root: str) -> str:
    """Heading and pitch from the detected VP on YUD photos, against their ground truth."""
    import vpaccel
    from vpaccel.datasets import yud_images
    from vpaccel.geometry import rotation_from_vp

    rows = []
    for img in yud_images(root):
        h_t, p_t, r_t = _yud_truth(img)
        # the geometry itself on real intrinsics: the true VP gives the true angles
        h_g, p_g, _ = rotation_from_vp(img.forward_vp, img.K, roll=r_t)
        d = vpaccel.detect(img.load(), backend="reference", camera=img.K)
        if d.vp is None:
            rows.append((img, math.inf, math.inf, math.inf, abs(h_g - h_t), abs(p_g - p_t), r_t))
            continue
        h_e, p_e, _ = rotation_from_vp(d.vp, img.K, roll=r_t)  # roll from the IMU
        h_0, p_0, _ = rotation_from_vp(d.vp, img.K, roll=0.0)  # roll unknown, assumed level
        rows.append((img, abs(h_e - h_t), abs(p_e - p_t), max(abs(h_0 - h_t), abs(p_0 - p_t)),
                     abs(h_g - h_t), abs(p_g - p_t), r_t))

    def summary(sel, label):
        if not sel:
            return f"| {label} | 0 | | | | | |"
        he = np.degrees([r[1] for r in sel])
        pe = np.degrees([r[2] for r in sel])
        ze = np.degrees([r[3] for r in sel])
        both = np.maximum(he, pe)
        return (f"| {label} | {len(sel)} | {np.median(he):.2f} | {np.median(pe):.2f} | "
                f"{100 * np.mean(both < 0.5):.0f} % | {100 * np.mean(both < 2.0):.0f} % | {100 * np.mean(ze < 0.5):.0f} % |")

    near = [r for r in rows if math.degrees(math.acos(min(1.0, abs(r[0].forward_direction[2])))) < 20]
    geo = max(max(r[4], r[5]) for r in rows)
    out = ["**YUD training photos (real camera, ground-truth Manhattan frames)**", "",
           "| images | n | heading err median (deg) | pitch err median (deg) | both < 0.5 deg | both < 2 deg "
           "| both < 0.5 deg, roll assumed 0 |", "|---|---|---|---|---|---|---|",
           summary([r for r in rows if r[0].corridor], "corridor photos"),
           summary(near, "forward VP within 20 deg of the axis"), summary(rows, "all"), "",
           f"Heading and pitch from the true VP against the true frame (the geometry alone, roll given): "
           f"largest difference {math.degrees(geo):.1e} deg. Roll from the ground truth stands in for the "
           f"AR.Drone's IMU; median |roll| of the photos {np.degrees(np.median([abs(r[6]) for r in rows])):.2f} deg."]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="596x336,298x168", help="frame sizes WxH (0.2 and 0.05 Mpx)")
    ap.add_argument("--frames", type=int, default=121)
    ap.add_argument("--device", default="cpu", help="render device")
    ap.add_argument("--noise", type=float, default=2.0, help="sensor noise, grey levels")
    ap.add_argument("--jpeg", type=int, default=85, help="JPEG quality (0: off)")
    ap.add_argument("--cache", default="/tmp/vpaccel-sweep", help="folder for rendered frames ('' : none)")
    ap.add_argument("--no-flight", action="store_true", help="skip the forward-flight table")
    ap.add_argument("--seed", type=int, default=0, help="corridor seed (colours, tiles, doors, lights, skirting)")
    ap.add_argument("--width", type=float, default=1.5, help="corridor width, metres (the sweep's amplitude follows)")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    ap.add_argument("--yud", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "yud-train"),
                    help="YUD folder for the heading/pitch check on real photos ('-': skip)")
    args = ap.parse_args(argv)
    args.jpeg = None if not args.jpeg else args.jpeg
    global WIDTH, SEED
    WIDTH, SEED = args.width, args.seed
    results = []
    print(f"Sideways sweep, corridor seed {SEED}, {WIDTH} m wide, {args.frames} frames, noise {args.noise} grey levels, "
          f"JPEG {args.jpeg}; "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}\n")
    for s in args.sizes.split(","):
        res = evaluate(_size(s), args)
        results.append(res)
        print(markdown(res), "\n", flush=True)
    if not args.no_flight:
        for sz in args.sizes.split(","):
            print(flight(_size(sz), args), "\n", flush=True)
    if args.yud != "-" and os.path.isdir(args.yud):
        print(yud_check(args.yud), "\n", flush=True)
    elif args.yud != "-":
        print(f"(YUD not found at {args.yud}: the real-photo check is skipped)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Render the wrong-VP poses of the flight diagnosis and show what the robust VP did there.

The poses (``bench/results/fly-wrong-vp-poses-2026-12-15.json``) are frames of the thesis's
corridor (15 m, T-junction, image noise sigma 2) where ``detect`` missed the renderer's exact
VP by over 0.05 rad. This script renders each at its pose, detects with the default preset
(unscaled, as recorded; ``--scaled`` for the flights' scaled preset at 256x144) and prints
the error (radians: the larger of the heading and pitch errors), the confidence, and with
``--why`` the dominant VPs, the Manhattan triplet and the strategy that chose the answer.

``--sweep`` instead runs the same poses as the recording (41 per corridor seed, x 1-11 m)
for seeds ``--seeds`` and sizes ``--sizes`` and counts wrong frames and confident wrong
frames (error over 0.05 rad with confidence over 0.2), the held-out check of a change.

    python bench/manhattan_frames.py                       # the 31 recorded frames
    python bench/manhattan_frames.py --why --only 0        # one frame, with the reasons
    python bench/manhattan_frames.py --sweep --seeds 0-11 --sizes 256x144,576x324
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

POSES = Path(__file__).parent / "results" / "fly-wrong-vp-poses-2026-12-15.json"


def sweep_poses(seed: int) -> list:
    """The 41 poses of corridor ``seed`` along x 1-11 m (tests/test_flight.py's draw)."""
    rng = np.random.default_rng(seed)
    out = []
    for k, x in enumerate(np.arange(1.0, 11.01, 0.25)):
        out.append(dict(seed=seed, k=k, x=float(x), y=float(rng.uniform(-0.3, 0.3)), z=float(rng.uniform(0.9, 1.1)),
                        yaw=float(rng.uniform(-0.1, 0.1)), pitch=float(rng.uniform(-0.05, 0.05))))
    return out


class Scene:
    """Renderer, detector and corridors for one frame size (cached per seed)."""

    def __init__(self, w: int, h: int, scaled: bool):
        from vpaccel.camera import Camera
        from vpaccel.detector import Detector
        from vpaccel.sim import Renderer
        from vpaccel.sim._frontend import detector_preset

        self.cam = Camera.ardrone2(w, h)
        self.ren = Renderer(self.cam, device="cpu", supersample=1)
        preset = detector_preset("default", w) if scaled else "default"
        self.det = Detector((h, w, 3), device="cpu", preset=preset, camera=self.cam)
        self._cors: dict = {}

    def cor(self, seed: int, preset: str = "thesis"):
        from vpaccel.sim.world import corridor_preset

        if (seed, preset) not in self._cors:
            self._cors[seed, preset] = corridor_preset(preset, seed=seed, length=15.0, junction="t")
        return self._cors[seed, preset]

    def frame(self, p: dict):
        """(image, true VP) at pose ``p``."""
        from vpaccel.camera import Pose
        from vpaccel.sim import Effects, ground_truth

        pose = Pose(x=p["x"], y=p["y"], z=p["z"], yaw=p["yaw"], pitch=p["pitch"])
        cor = self.cor(p["seed"], p.get("corridor", "thesis"))
        img = self.ren.render(cor, pose, effects=Effects(noise_sigma=2.0, noise_seed=p["k"])).image
        return img, np.asarray(ground_truth(cor, self.cam, pose).vp, dtype=float)

    def error(self, vp, vt) -> float:
        """Larger of the heading and pitch errors (rad); inf without a VP."""
        if vp is None:
            return math.inf
        c = self.cam
        pan = abs(math.atan((vp[0] - c.cx) / c.fx) - math.atan((vt[0] - c.cx) / c.fx))
        tilt = abs(math.atan((vp[1] - c.cy) / c.fy) - math.atan((vt[1] - c.cy) / c.fy))
        return max(pan, tilt)


def why(scene: Scene, det, vt) -> None:
    """The robust estimator's steps on this detection's segments, as the default preset
    calls it (``vpaccel.stages``: segment weights ``sqrt(length * support)``, midpoints,
    48 pair lines; every other option at ``vp_robust``'s default)."""
    import inspect

    from vpaccel import vp as V

    seg = det.segments
    defaults = {k: p.default for k, p in inspect.signature(V.vp_robust).parameters.items()
                if p.default is not inspect.Parameter.empty}
    defaults["max_pair_lines"] = 48
    names = ("sigma_px", "sigma_deg", "chi", "forward_deg", "forward_radius", "max_pair_lines", "n_vps",
             "forward_share", "orth_deg", "manhattan", "min_scale", "min_inliers", "max_iter")
    o = V._robust_options(*(defaults[k] for k in names))
    L, ok = V._unit_lines(np.asarray(seg.lines, float))
    votes = np.sqrt(seg.lengths * seg.weights)
    r = V._RobustVP(L, ok, votes, seg.midpoints, scene.cam.K, (scene.cam.height, scene.cam.width), "forward", o)
    r.candidates()
    r.dominant_vps()

    def px(v):
        return np.round(V._to_pixel_point(r.to_pixels(v))[0] or (np.inf, np.inf), 1)

    print(f"  true VP {np.round(vt, 1)}; {int(ok.sum())} lines")
    for i, f in enumerate(r.found):
        d = r.to_dir(f.v[None])[0]
        print(f"  dominant {i}: {px(f.v)} score {f.score:.2f} n_in {int(f.inliers.sum())} dir {np.round(d, 3)}")
    t = r.manhattan_triplet()
    if t is not None:
        D = np.vstack(t[1:])
        f = int(np.argmax(np.abs(D[:, 2])))
        tilt = float(V._tilts(D[0], D[1], D[2]))
        print(f"  triplet: pair {t[0]}, forward member {px(r.from_dir(D[f][None])[0])} "
              f"({'the seed' if f == 0 else 'derived'}), vertical tilted {tilt:.1f} deg")
    for name in ("manhattan_forward", "choose_forward", "best_in_region"):
        c = getattr(r, name)()
        if c is None:
            print(f"  {name}: None")
            continue
        est = r.finish(c)
        print(f"  {name}: chosen {px(c.v)} n_in {int(c.inliers.sum())} -> "
              f"{None if est is None else np.round(est.vp, 1)}")
    print("  (the estimate is the first of these that holds up)")


def run_frames(rows: list, args) -> list:
    scenes: dict = {}
    out = []
    for i, p in enumerate(rows):
        w, h = map(int, p["res"].split("x"))
        if (w, h) not in scenes:
            scenes[w, h] = Scene(w, h, args.scaled)
        sc = scenes[w, h]
        img, vt = sc.frame(p)
        d = sc.det.detect(img)
        err = sc.error(d.vp, vt)
        px = math.inf if d.vp is None else float(math.hypot(d.vp[0] - vt[0], d.vp[1] - vt[1]))
        out.append(dict(p, err_now=err, px_now=px, conf_now=float(d.confidence),
                        vp_now=None if d.vp is None else [float(t) for t in d.vp], vt_now=[float(t) for t in vt]))
        if not args.quiet:
            vp = None if d.vp is None else np.round(d.vp, 1).tolist()
            was = f"was {p['err_rad']:.3f}/{p['conf']:.2f}" if "err_rad" in p else ""
            print(f"{i:2d} {p['res']} {p.get('corridor', 'thesis')} seed {p['seed']} k {p['k']:2d} x {p['x']:5.2f}: "
                  f"err {err:.3f} rad conf {d.confidence:.2f} vp {vp} vt {np.round(vt, 1).tolist()} {was}")
        if args.why:
            why(sc, d, vt)
    return out


def summary(out: list) -> str:
    n = len(out)
    wrong = [o for o in out if o["err_now"] > 0.05]
    conf_wrong = [o for o in wrong if o["conf_now"] > 0.2]
    return f"{n} frames: {len(wrong)} wrong (> 0.05 rad), {len(conf_wrong)} of them with confidence > 0.2"


def _seeds(s: str) -> list:
    if "-" in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(t) for t in s.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scaled", action="store_true", help="the flights' scaled preset below 461 px")
    ap.add_argument("--why", action="store_true")
    ap.add_argument("--only", type=str, default=None, help="comma-separated row indices")
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--seeds", default="0-5")
    ap.add_argument("--sizes", default="256x144")
    ap.add_argument("--corridors", default="thesis", help="--sweep: comma-separated corridor presets")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    os.environ.setdefault("VPACCEL_KERNEL_CACHE", "/tmp/warp-cache")
    if args.sweep:
        rows = [dict(p, res=r, corridor=c) for r in args.sizes.split(",") for c in args.corridors.split(",")
                for s in _seeds(args.seeds) for p in sweep_poses(s)]
    else:
        rows = json.loads(POSES.read_text())
    if args.only:
        rows = [rows[int(i)] for i in args.only.split(",")]
    out = run_frames(rows, args)
    for res, cor in sorted({(o["res"], o.get("corridor", "thesis")) for o in out}):
        print(res, cor, summary([o for o in out if o["res"] == res and o.get("corridor", "thesis") == cor]))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

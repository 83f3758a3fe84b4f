"""The thesis's flight tables, reproduced in the simulator, as Markdown.

One command runs everything and prints Markdown (machine, date, command and seeds on top)::

    python bench/fly_tables.py                          # all tables, CPU-sized defaults
    python bench/fly_tables.py --device cuda --jobs 8   # the full sizes on a GPU machine
    python bench/fly_tables.py --tables 6.1 --quick     # one table, short

Tables (``--tables``, comma-separated; default all):

``6.1``
    Table 6.1: 15 m and 25 m at 0.3 m/s, max |x| error (to the desired ``[0.3 t, 0, 1, 0]``)
    and max |y| (to the centre line), the thesis's controller and ours, no gusts; ``--seeds``
    runs per row (the row shows the worst run and the mean).
``4.1``
    Table 4.1: at its six resolutions (0.8 to 0.025 Mpx, 16:9), the lateral-offset error (cm)
    of the corridor geometry with the frame's own VP measurement and with the tracker's VP,
    the VP error (px), and the update rate (Hz) measured here (detect + track per frame),
    over the thesis's sideways sweep (centre, left, centre, right; 1.5 m corridor).
``speed``
    The speed sweep: for each controller and for the measured CPU and GPU frame times
    (latency = frame time + the 50 ms link; frames dropped while the pipeline is busy),
    the fastest speed at which ``--sweep-runs`` seeded runs with gusts all reach the end
    without a wall contact, next to eq. 5.1's prediction for the same frame time.
``goals``
    The issue's goals: 25 m at 0.3 m/s max |y| < 0.10 m, 25 m at 1.0 m/s < 0.20 m (ours),
    and ``--goal-runs`` seeded runs with gusts at 0.5 m/s without a wall contact.

Frame times: the CPU time is ``detect`` on a rendered 576x324 frame (Table 7.1's size)
with the OpenCV/numpy backend on one thread, measured here; the GPU time is the same on
CUDA when ``--device cuda`` (else ``--gpu-ms``, printed as given). The flights themselves
render and detect at ``--resolution`` (small on a CPU, so that they finish); the frame
time enters as latency and dropped frames, as in eq. 5.1.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import sys
import time
import numpy as np

SPEEDS = (0.3, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)
THESIS_6_1 = {15.0: (0.84, 0.42), 25.0: (0.94, 0.51)}
CONTROLLERS = ("thesis", "default")


# ----------------------------------------------------------------------------- running flights


def _run_one(kw: dict) -> dict:
    from vpaccel.sim.flight import fly

    t0 = time.perf_counter()
    s = fly(**kw).summary
    s["wall_s"] = round(time.perf_counter() - t0, 1)
    return s


class Runner:
    """Runs flights (a process pool with ``jobs`` > 1) and reports each on stderr."""

    def __init__(self, jobs: int, base: dict, verbose: bool = True):
        self.jobs, self.base, self.verbose = jobs, base, verbose
        self.n = 0
        self._cache: dict[str, dict] = {}  # a flight is a pure function of its settings
        self._pool = mp.get_context("spawn").Pool(jobs) if jobs > 1 else None

    def __call__(self, configs: list[dict]) -> list[dict]:
        kws = [{k: v for k, v in {**self.base, **c}.items() if v is not None} for c in configs]
        keys = [json.dumps(kw, sort_keys=True, default=str) for kw in kws]
        todo = [kw for kw, k in zip(kws, keys) if k not in self._cache]
        it = self._pool.imap(_run_one, todo) if self._pool else map(_run_one, todo)
        for kw, s in zip(todo, it):
            self.n += 1
            if self.verbose:
                print(f"  [{self.n}] {kw['controller']:7s} {kw['distance']:5.1f} m {kw['speed']:4.2f} m/s "
                      f"seed {kw['seed']:4d} lat {kw.get('latency_ms', 60):6.1f} ms: {s['ended']:9s} "
                      f"max|y| {s['max_abs_y_m']:.3f} max|x| {s['max_abs_x_m']:.3f} ({s['wall_s']} s)",
                      file=sys.stderr, flush=True)
            self._cache[json.dumps(kw, sort_keys=True, default=str)] = s
        return [self._cache[k] for k in keys]

    def close(self):
        if self._pool:
            self._pool.close()
            self._pool.join()


# ----------------------------------------------------------------------------- Table 6.1


def table_6_1(run: Runner, seeds: list[int], distances=(15.0, 25.0)) -> tuple[str, list]:
    """Rows per distance: the thesis's numbers, then each controller in calm air (as the
    thesis's Gazebo world) and with the default drift (the hovering AR.Drone's slide and
    yaw drift), no gusts."""
    from vpaccel.sim.world import Disturbances

    rows, raw = [], []
    for d in distances:
        tx, ty = THESIS_6_1.get(d, (math.nan, math.nan))
        rows.append(f"| {d:g} | 0.3 | thesis (Gazebo, chapter 6) | — | {tx:.2f} | {ty:.2f} | — | — | — |")
        for air, dist in (("calm", Disturbances.calm()), ("drift", None)):
            for c in CONTROLLERS:
                res = run([dict(distance=d, speed=0.3, controller=c, seed=s, disturbances=dist) for s in seeds])
                raw += res
                ok = sum(r["reached_end"] and not r["wall_contact"] for r in res)
                name = "thesis's law (Appendix B)" if c == "thesis" else "ours (position control)"
                cells = [_worst_mean([r[k] for r in res]) for k in ("max_abs_x_m", "max_abs_y_m", "rms_y_m")]
                ends = ", ".join(sorted({r["ended"] for r in res}))
                rows.append(f"| {d:g} | 0.3 | {name} | {air} | {' | '.join(cells)} | {ok}/{len(res)} ({ends}) | "
                            f"{', '.join(map(str, seeds))} |")
    head = ["| X desired (m) | speed (m/s) | controller | air | max \\|x error\\| (m) | max \\|y error\\| (m) "
            "| rms y (m) | reached the end, no contact | seeds |", "|---:|---:|---|---|---:|---:|---:|---|---|"]
    return "\n".join(head + rows), raw


def _worst_mean(v: list[float]) -> str:
    return f"{max(v):.3f}" if len(v) == 1 else f"{max(v):.3f} (mean {np.mean(v):.3f})"


# ----------------------------------------------------------------------------- Table 4.1


def table_4_1(device, backend: str, frames: int, seed: int) -> tuple[str, list]:
    from vpaccel.bench import THESIS_TABLE_4_1

    rows, raw = [], []
    for mpx, (hz_t, err_t) in THESIS_TABLE_4_1.items():
        r = sweep_errors(mpx, device=device, backend=backend, frames=frames, seed=seed)
        raw.append(r)
        rows.append(f"| {mpx:g} | {r['size']} | {hz_t:g} | {err_t:g} | {r['hz']:.1f} | {_cm(r['meas_cm'])} | "
                    f"{_cm(r['track_cm'])} | {r['meas_px']:.2f} | {r['track_px']:.2f} | {r['meas_missing']} |")
    head = ["| Mpx | size | thesis Hz | thesis error (cm) | Hz here (detect + track) | offset error, measurement (cm) "
            "| offset error, tracker (cm) | VP error, measurement (px) | VP error, tracker (px) | frames without "
            "an offset (measurement) |", "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    return "\n".join(head + rows), raw


def _cm(v: float) -> str:
    return "—" if not np.isfinite(v) else f"{v:.1f}"


def sweep_errors(mpx: float, *, device, backend: str, frames: int, seed: int) -> dict:
    """The thesis's sideways sweep at one resolution: offset and VP errors, update rate."""
    from vpaccel.camera import Camera
    from vpaccel.detector import Detector
    from vpaccel.geometry import corridor_pose
    from vpaccel.sim import Effects, Renderer, ground_truth, sideways_sweep
    from vpaccel.sim.flight import parse_resolution
    from vpaccel.sim.world import corridor_preset
    from vpaccel.track import VPTracker

    w, h = parse_resolution(mpx)
    cam = Camera.ardrone2(w, h)
    cor = corridor_preset("thesis", seed=seed, length=30.0)
    # the sweep with a heading wobble of +-0.1 rad (the VP moves, as in a flight; the tracker must follow)
    poses = [p.replace(yaw=0.1 * math.sin(4 * math.pi * k / max(frames - 1, 1)))
             for k, p in enumerate(sideways_sweep(cor, x=3.0, z=1.0, n_frames=frames,
                                                  waypoints=(0.0, 1.0, 0.0, -1.0, 0.0)))]
    ren = Renderer(cam, device=device, supersample=1)
    det = Detector((h, w, 3), device=device, backend=backend, camera=cam)
    trk = VPTracker((h, w), camera=cam, dt=1 / 30)
    out = {k: [] for k in ("meas_cm", "track_cm", "meas_px", "track_px", "ms")}
    missing = 0
    for k, pose in enumerate(poses):
        img = ren.render(cor, pose, effects=Effects(noise_sigma=2.0, noise_seed=seed * 7919 + k)).image
        t0 = time.perf_counter()
        d = det.detect(img)
        trk.step(d)
        ms = 1e3 * (time.perf_counter() - t0)
        out["ms"].append(ms)
        vp_true = ground_truth(cor, cam, pose).vp
        cp_m = corridor_pose(d, cam, width=cor.width) if d.vp is not None else None
        cp_t = corridor_pose(d, cam, width=cor.width, vp=trk.vp, vp_cov=trk.vp_cov)
        if cp_m is None or cp_m.offset is None:
            missing += 1
        else:
            out["meas_cm"].append(100 * abs(cp_m.offset - pose.y))
        if cp_t is not None and cp_t.offset is not None:
            out["track_cm"].append(100 * abs(cp_t.offset - pose.y))
        if d.vp is not None:
            out["meas_px"].append(float(np.hypot(*(np.asarray(d.vp) - vp_true))))
        out["track_px"].append(float(np.hypot(*(np.asarray(trk.vp) - vp_true))))
    med = {k: float(np.median(v)) if v else math.nan for k, v in out.items()}
    return {"mpx": mpx, "size": f"{w}x{h}", "hz": 1e3 / med["ms"], "meas_cm": float(np.mean(out["meas_cm"]))
            if out["meas_cm"] else math.nan, "track_cm": float(np.mean(out["track_cm"])) if out["track_cm"] else
            math.nan, "meas_px": med["meas_px"], "track_px": med["track_px"], "meas_missing": missing,
            "frames": frames}


# ----------------------------------------------------------------------------- frame times, speed sweep


def frame_ms(device, backend: str, preset: str = "default", n: int = 20) -> float:
    """Median ``detect`` time (ms) of rendered 576x324 frames, warmed up."""
    from vpaccel.camera import Camera, Pose
    from vpaccel.detector import Detector
    from vpaccel.sim import Effects, Renderer
    from vpaccel.sim.world import corridor_preset

    cam = Camera.ardrone2(576, 324)
    ren = Renderer(cam, device=device, supersample=1)
    det = Detector((324, 576, 3), device=device, backend=backend, preset=preset, camera=cam)
    cor = corridor_preset("thesis", seed=1)
    imgs = [ren.render(cor, Pose(x=2.0 + 0.2 * i, y=0.05 * math.sin(i), z=1.0, yaw=0.02 * math.cos(i)),
                       effects=Effects(noise_sigma=2.0, noise_seed=i)).image for i in range(n)]
    det.detect(imgs[0])
    ts = []
    for img in imgs:
        t0 = time.perf_counter()
        det.detect(img)
        ts.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(ts))


def speed_sweep(run: Runner, times: dict, *, runs: int, distance: float, link_ms: float,
                speeds=SPEEDS) -> tuple[str, list]:
    """Per frame time and controller, speeds in increasing order until one fails.

    ``speeds`` is one sequence for both controllers or a dict ``{controller: sequence}``
    (a grid that starts near the known edge saves the slow, long runs below it).
    """
    from vpaccel.bench import safe_speed

    grids = speeds if isinstance(speeds, dict) else dict.fromkeys(CONTROLLERS, speeds)

    rows, raw = [], []
    for label, ms in times.items():
        pred = safe_speed(ms / 1e3, link_ms / 1e3)
        for c in CONTROLLERS:
            best, tried = None, []
            for v in sorted(grids[c]):
                res = run([dict(distance=distance, speed=v, controller=c, seed=1000 + s, gusts=True,
                                latency_ms=ms + link_ms, frame_ms=ms) for s in range(runs)])
                raw += res
                ok = sum(r["reached_end"] and not r["wall_contact"] for r in res)
                tried.append(f"{v:g}: {ok}/{runs}")
                if ok < runs:
                    break
                best = v
            rows.append(f"| {label} | {ms:.2f} | {ms + link_ms:.1f} | {c} | {'none' if best is None else f'{best:g}'} "
                        f"| {pred:.2f} | {'; '.join(tried)} |")
    head = [f"| frame time | ms | latency (ms, + {link_ms:g} link) | controller | fastest speed, all {runs} runs "
            "reach the end (m/s) | eq. 5.1 (m/s) | runs passing per speed |", "|---|---:|---:|---|---:|---:|---|"]
    return "\n".join(head + rows), raw


def goals(run: Runner, *, goal_runs: int, goal_distance: float) -> tuple[str, list]:
    a = run([dict(distance=25.0, speed=0.3, controller="default", seed=0)])[0]
    b = run([dict(distance=25.0, speed=1.0, controller="default", seed=0)])[0]
    c = run([dict(distance=goal_distance, speed=0.5, controller="default", gusts=True, seed=2000 + s)
             for s in range(goal_runs)])
    contacts = sum(r["wall_contact"] for r in c)
    ends = sum(r["reached_end"] for r in c)
    worst = max(r["max_abs_y_m"] for r in c)
    lines = ["| goal | result | met |", "|---|---|---|",
             f"| 25 m at 0.3 m/s, max \\|y\\| < 0.10 m | {a['max_abs_y_m']:.3f} m (seed 0, {a['ended']}) | "
             f"{_yes(a['max_abs_y_m'] < 0.10 and a['reached_end'])} |",
             f"| 25 m at 1.0 m/s, max \\|y\\| < 0.20 m | {b['max_abs_y_m']:.3f} m (seed 0, {b['ended']}) | "
             f"{_yes(b['max_abs_y_m'] < 0.20 and b['reached_end'])} |",
             f"| {goal_runs} runs of {goal_distance:g} m at 0.5 m/s with gusts, no wall contact | {contacts} contacts, "
             f"{ends}/{goal_runs} reached the end, worst max \\|y\\| {worst:.3f} m (seeds 2000-{2000 + goal_runs - 1}) | "
             f"{_yes(contacts == 0 and goal_runs >= 100)}{'' if goal_runs >= 100 else ' (fewer than 100 runs)'} |"]
    return "\n".join(lines), [a, b] + c


def _speeds(text: str) -> tuple[float, ...]:
    try:
        v = tuple(float(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise SystemExit(f"fly_tables: speeds must be comma-separated numbers (m/s); got {text!r}") from None
    if not v or min(v) <= 0:
        raise SystemExit(f"fly_tables: speeds must be > 0 m/s; got {text!r}")
    return v


def _yes(v: bool) -> str:
    return "yes" if v else "no"


# ----------------------------------------------------------------------------- main


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--tables", default="6.1,4.1,speed,goals", help="comma-separated: 6.1, 4.1, speed, goals")
    ap.add_argument("--device", default="cpu", help="renderer and detector device: cpu or cuda")
    ap.add_argument("--backend", default="auto", help="detector backend (auto: Warp on CUDA, OpenCV twins on a CPU)")
    ap.add_argument("--resolution", default=None, help="flight resolution WxH (default 256x144 on a CPU, 576x324 on CUDA)")
    ap.add_argument("--jobs", type=int, default=1, help="flights in parallel (processes)")
    ap.add_argument("--seeds", type=int, default=1, help="Table 6.1 runs per row (seeds S..S+N-1)")
    ap.add_argument("--first-seed", type=int, default=0, help="Table 6.1's first seed S (to add seeds to a run)")
    ap.add_argument("--distances", default="15,25", help="Table 6.1's distances, m")
    ap.add_argument("--sweep-runs", type=int, default=20, help="seeded runs per speed in the speed sweep")
    ap.add_argument("--sweep-distance", type=float, default=10.0, help="metres per speed-sweep run")
    ap.add_argument("--goal-runs", type=int, default=100, help="seeded gusty runs at 0.5 m/s for the contact goal")
    ap.add_argument("--goal-distance", type=float, default=10.0, help="metres per goal run")
    ap.add_argument("--sweep-frames", type=int, default=61, help="frames of Table 4.1's sideways sweep")
    ap.add_argument("--speeds", default=",".join(f"{v:g}" for v in SPEEDS),
                    help="speed-sweep grid (m/s, comma-separated), both controllers")
    ap.add_argument("--speeds-thesis", default=None, help="speed-sweep grid for the thesis's controller (else --speeds)")
    ap.add_argument("--speeds-default", default=None, help="speed-sweep grid for ours (else --speeds)")
    ap.add_argument("--link-ms", type=float, default=50.0, help="radio link time (eq. 5.1's 50 ms Wi-Fi)")
    ap.add_argument("--cpu-ms", type=float, default=None, help="CPU frame time (default: measured here)")
    ap.add_argument("--gpu-ms", type=float, default=None,
                    help="GPU frame time when not measured (no --device cuda); default: the README's H100 'detect', "
                    "default preset, 576x324: 6.69 ms")
    ap.add_argument("--quick", action="store_true", help="small everything (a smoke run)")
    ap.add_argument("--json", default=None, help="also write every run's summary to this JSON file")
    return ap


def _quick(args) -> None:
    args.seeds, args.sweep_runs, args.sweep_distance = 1, 2, 3.0
    args.goal_runs, args.goal_distance, args.sweep_frames = 3, 3.0, 9


def _header(args, machine: dict, argv: list[str]) -> str:
    return "\n".join([
        f"# vpaccel flight tables ({machine['date']})", "",
        f"- machine: {machine['cpu']} ({machine['cpu_count']} CPUs), GPU: {machine['gpu']}; Warp {machine['warp']}, "
        f"OpenCV {machine['opencv']}, commit {machine['commit']}",
        f"- command: `python bench/fly_tables.py {' '.join(argv)}`",
        f"- flights: {args.resolution}, renderer {args.device} (1 ray per pixel), detector backend {args.backend}, "
        f"preset {_preset_name(args.resolution)}, "
        "linear dynamics (eqs. 5.8-5.11, LinearModel.thesis()), 30 Hz camera, T-junction 4 m past the goal", ""])


def _preset_name(resolution: str) -> str:
    from vpaccel.sim._frontend import detector_preset
    from vpaccel.sim.flight import parse_resolution

    p = detector_preset("default", parse_resolution(resolution)[0])
    if isinstance(p, str):
        return p
    return (f"{p.name} (default scaled: peak {p.peak_threshold}, segment {p.seg_min_length:.1f} px, "
            f"blur {p.gauss_ksize}x{p.gauss_ksize}, edges {p.edge_threshold:g})")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    if args.quick:
        _quick(args)
    from vpaccel.bench import machine_info

    on_cuda = str(args.device).startswith("cuda")
    args.resolution = args.resolution or ("576x324" if on_cuda else "256x144")
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    bad = set(tables) - {"6.1", "4.1", "speed", "goals"}
    if bad:
        raise SystemExit(f"fly_tables: unknown --tables {sorted(bad)}")
    print(_header(args, machine_info(), argv))
    base = dict(resolution=args.resolution, device=args.device, backend=args.backend)
    if args.jobs > 1:  # compile the kernels once, here, before the workers load them from the cache
        _run_one({**base, "distance": 0.2, "speed": 0.5, "controller": "default", "seed": 0})
    run = Runner(args.jobs, base)
    raw: dict = {}
    try:
        raw = _tables(args, tables, run, on_cuda)
    finally:
        run.close()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(raw, f, indent=1, default=str)
    return 0


def _tables(args, tables: list[str], run: Runner, on_cuda: bool) -> dict:
    raw = {}
    t0 = time.perf_counter()
    if "6.1" in tables:
        dists = (5.0,) if args.quick else tuple(float(v) for v in args.distances.split(","))
        md, raw["6.1"] = table_6_1(run, list(range(args.first_seed, args.first_seed + args.seeds)), dists)
        print(f"## Table 6.1: position error of the simulated AR.Drone\n\n{md}\n", flush=True)
    if "4.1" in tables:
        md, raw["4.1"] = table_4_1(args.device, args.backend, args.sweep_frames, seed=3)
        print(f"## Table 4.1: error and update rate by resolution (sideways sweep, {args.sweep_frames} frames)\n\n"
              f"{md}\n", flush=True)
    if "speed" in tables:
        times = {"CPU (OpenCV twins, 1 thread), 576x324": args.cpu_ms if args.cpu_ms is not None
                 else frame_ms("cpu", "reference")}
        if on_cuda:
            times["GPU (Warp CUDA), 576x324"] = frame_ms(args.device, "warp")
        else:
            times["GPU (H100, README's measurement), 576x324"] = 6.69 if args.gpu_ms is None else args.gpu_ms
        grids = {c: _speeds(getattr(args, f"speeds_{c}") or args.speeds) for c in CONTROLLERS}
        md, raw["speed"] = speed_sweep(run, times, runs=args.sweep_runs, distance=args.sweep_distance,
                                       link_ms=args.link_ms, speeds=grids)
        print(f"## Speed sweep: {args.sweep_runs} seeded runs of {args.sweep_distance:g} m with gusts per speed "
              f"(seeds 1000-{1000 + args.sweep_runs - 1})\n\n{md}\n", flush=True)
        raw["frame_ms"] = times
    if "goals" in tables:
        md, raw["goals"] = goals(run, goal_runs=args.goal_runs, goal_distance=args.goal_distance)
        print(f"## Goals\n\n{md}\n", flush=True)
    print(f"_{run.n} flights in {time.perf_counter() - t0:.0f} s._")
    return raw


if __name__ == "__main__":
    sys.exit(main())

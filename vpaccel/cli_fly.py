"""``vpaccel fly``: one closed-loop flight of the simulated AR.Drone 2.0 down a rendered corridor.

Registered by :mod:`vpaccel.cli` (``HELP``, ``add_arguments``, ``run``); the common
options ``--json``, ``-q``, ``--device``, ``--backend``, ``--preset`` come from there.
Prints the run's errors (Table 6.1's max |x| and |y|), writes the per-frame log
(``flight.csv``), the summary (``summary.json``) and, with matplotlib, the plots
(``trajectory.png``, ``vp.png``) into ``--out DIR``; with ``--json`` the last line of
stdout is the summary as one JSON object. A Ctrl-C (or SIGTERM) ends the flight after the
frame in hand, with no summary and nothing written (exit 130, or 143).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["HELP", "add_arguments", "run"]

HELP = "fly the simulated AR.Drone down a rendered corridor: render, detect, track, control, dynamics"

# FlightConfig field -> the option that sets it (error messages name the option)
_OPTIONS = {
    "distance": "--distance", "speed": "--speed", "controller": "--controller", "resolution": "--resolution",
    "latency_ms": "--latency-ms", "frame_ms": "--frame-ms", "seed": "--seed", "dynamics": "--dynamics",
    "corridor": "--corridor", "junction": "--junction", "end_gap": "--end-gap", "supersample": "--supersample", "preset": "--preset",
    "backend": "--backend", "device": "--device", "gusts": "--gusts", "max_time_s": "--max-time",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``vpaccel fly`` (the common ones are cli.py's)."""
    parser.add_argument("--distance", type=float, default=5.0, help="metres to fly (Table 6.1: 15 and 25)")
    parser.add_argument("--speed", type=float, default=0.3, help="desired forward speed, m/s")
    parser.add_argument("--controller", default="default", choices=["default", "thesis"],
                        help="ours (position control on the corridor geometry) or the thesis's VP steering")
    parser.add_argument("--resolution", default="256x144",
                        help="camera and detection size WxH, or megapixels (16:9); small sizes keep CPU runs fast")
    parser.add_argument("--latency-ms", type=float, default=60.0,
                        help="camera-to-command latency: image time + link time (eq. 5.1)")
    parser.add_argument("--frame-ms", type=float, default=0.0,
                        help="image-processing time; frames arriving while busy are dropped (0: every frame)")
    parser.add_argument("--gusts", action="store_true", help="wind gusts (0.3 m/s, 2 s) on top of the drift")
    parser.add_argument("--seed", type=int, default=0, help="seeds everything random; same seed, same flight")
    parser.add_argument("--dynamics", default="linear", choices=["linear", "newton-euler"],
                        help="the thesis's linear model (eqs. 5.8-5.11) or Newton-Euler (eqs. 5.2-5.7)")
    parser.add_argument("--corridor", default="thesis", help="corridor preset: thesis, office, narrow, dim, plain")
    parser.add_argument("--junction", default="t", choices=["t", "left", "right", "none"],
                        help="what ends the corridor (--end-gap past the goal)")
    parser.add_argument("--end-gap", type=float, default=4.0,
                        help="metres from the goal to the junction; negative: the goal lies in the cross corridor")
    parser.add_argument("--supersample", type=int, default=1, help="renderer rays per pixel, squared")
    parser.add_argument("--max-time", type=float, default=None, help="simulated seconds before giving up")
    parser.add_argument("--out", default=None, help="folder for flight.csv, summary.json and the PNG plots")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--force", action="store_true", help="overwrite the files of an earlier flight in --out")


#: What ``--out DIR`` receives (the plots only with matplotlib and without --no-plots).
_FILES = ("flight.csv", "summary.json", "trajectory.png", "vp.png")


def _check_out(args):
    """``--out`` checked before the flight, as ``detect`` checks it: a folder, whose files
    of an earlier flight are refused unless ``--force``."""
    from pathlib import Path

    from .cli import out_option
    from .io import check_out

    out = out_option(args)
    if out is None:
        return None
    check_out(out, [])  # the name itself (empty, too long) before it is looked at
    if Path(out).exists() and not Path(out).is_dir():
        raise ValueError(f"`--out` {out!r} is a file, not a folder")
    files = [Path(out) / f for f in (_FILES if not args.no_plots else _FILES[:2])]
    return check_out(out, files, force=bool(getattr(args, "force", False)))


def _config(args: argparse.Namespace):
    from .sim.flight import FlightConfig

    kw = dict(distance=args.distance, speed=args.speed, controller=args.controller, resolution=args.resolution,
              latency_ms=args.latency_ms, frame_ms=args.frame_ms, gusts=bool(args.gusts), seed=args.seed,
              dynamics=args.dynamics, corridor=args.corridor, end_gap=args.end_gap,
              junction=None if args.junction == "none" else args.junction, supersample=args.supersample,
              max_time_s=args.max_time, device=getattr(args, "device", None),
              backend=getattr(args, "backend", None) or "auto", preset=getattr(args, "preset", None) or "default")
    try:
        return FlightConfig(**kw)
    except (ValueError, TypeError) as e:
        msg = str(e)
        for name, opt in _OPTIONS.items():
            msg = msg.replace(f"`{name}`", f"{opt}")
        raise type(e)(msg) from None


class _Progress:
    """One self-overwriting line on a terminal (stderr), every few frames."""

    def __init__(self, goal_x: float, start_x: float, enabled: bool):
        self.goal, self.start, self.enabled = goal_x, start_x, enabled

    def __call__(self, k: int, row: dict) -> None:
        if not self.enabled or k % 6:
            return
        done = min(max((row["x_m"] - self.start) / (self.goal - self.start), 0.0), 1.0)
        bar = "#" * int(done * 30)
        sys.stderr.write(f"\r[{bar:30s}] {100 * done:5.1f}%  x {row['x_m']:6.2f} m  y {row['y_m']:+.3f} m  "
                         f"t {row['t_s']:6.1f} s  frame {k}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _write_outputs(result, out: str, plots: bool) -> list[str]:
    from pathlib import Path

    from .cli import json_text

    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    written = [str(result.write_csv(d / "flight.csv"))]
    with open(d / "summary.json", "w") as f:
        f.write(json_text({"summary": result.summary, "config": result.config.to_dict()}, indent=1) + "\n")
    written.append(str(d / "summary.json"))
    if plots:
        from .sim.plots import have_matplotlib, plot_flight

        if have_matplotlib():
            written += [str(p) for p in plot_flight(result, d)]
        else:
            print("vpaccel fly: plots skipped, matplotlib is not installed (pip install 'vpaccel[plot]')",
                  file=sys.stderr)
    return written


def run(args: argparse.Namespace) -> int:
    """Fly one run; print the errors (or the JSON summary) and write the outputs."""
    from .sim.flight import Flight

    from .cli import SlowStart, json_text, plural, stop_of

    config = _config(args)
    out = _check_out(args)
    quiet = bool(getattr(args, "quiet", False))
    as_json = bool(getattr(args, "json", False))
    bar = _Progress(config.goal_x, config.start_x, enabled=sys.stderr.isatty() and not quiet)
    if not quiet and getattr(args, "verbose", 0) >= 1:
        from .cli import device_words

        print(f"vpaccel fly: {device_words(config.device)}; backend {config.backend}, preset {config.preset}, "
              f"{config.resolution[0]}x{config.resolution[1]}", file=sys.stderr, flush=True)
    stop = stop_of(args)
    seen = [0]
    slow = SlowStart(quiet).__enter__()  # (ends at the first frame's progress, or with the run)

    def progress(k: int, row: dict) -> None:
        if k == 0:
            slow.__exit__()
        seen[0] = k + 1
        stop.armed = True  # after the first frame (and the first compiles): stop at a frame's end
        bar(k, row)
        if stop.requested:  # a flight cut short has no result: stop at this frame's end
            raise KeyboardInterrupt

    try:
        result = Flight(config).run(progress=progress)
    except KeyboardInterrupt:
        if not stop.requested:
            raise
        cut = f"flight cut short after {plural(seen[0], 'frame')}; nothing written"
        print(f"\nvpaccel fly: {stop.notice(cut)}",
              file=sys.stderr, flush=True)
        return stop.code
    finally:
        slow.__exit__()
        stop.armed = False
        bar.close()
    written = _write_outputs(result, out, not args.no_plots) if out is not None else []
    s = result.summary
    if not as_json:
        print(f"{s['controller']} controller, {s['dynamics']} dynamics, {s['distance_m']} m at {s['speed_mps']} m/s, "
              f"{s['resolution']}, latency {s['latency_ms']} ms, gusts {'on' if s['gusts'] else 'off'}, seed {s['seed']}")
        print(f"  ended: {s['ended']} after {s['flight_time_s']} s, {s['frames']} frames, x reached {s['x_reached_m']} m")
        print(f"  max |x error| {s['max_abs_x_m']:.3f} m   max |y| {s['max_abs_y_m']:.3f} m   rms y {s['rms_y_m']:.3f} m")
        print(f"  VP error (median): measurement {s['vp_meas_err_px']} px, tracker {s['vp_track_err_px']} px; "
              f"ms per frame: render {s['render_ms']}, detect {s['detect_ms']}")
        for p in written:
            print(f"  wrote {p}")
    else:
        print(json_text(s))
    return 0

"""``vpaccel track SOURCE``: per frame the measured and tracked VP, heading, offset, height.

Registered by ``vpaccel/cli.py``'s subcommand table, which adds the common options
(``--json``, ``-q``, ``-v``, ``--debug``, ``--device``, ``--backend``, ``--preset``); this
module adds its own. Nothing heavy is imported at module level.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

__all__ = ["HELP", "add_arguments", "run"]

HELP = "track the vanishing point through a video or image folder: VP, heading, offset, height"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``track`` subcommand's own options."""
    parser.add_argument("source", help="image file, folder of images, video file, or camera index")
    parser.add_argument("--mode", default="default", choices=["default", "thesis"],
                        help="tracker: a proper EKF (default) or the thesis's exactly")
    parser.add_argument("--camera", default=None, metavar="F,CX,CY",
                        help="intrinsics f,cx,cy or fx,fy,cx,cy in pixels (default: from --hfov)")
    parser.add_argument("--hfov", type=float, default=92.0,
                        help="horizontal field of view in degrees when --camera is not given (AR.Drone 2.0: 92)")
    parser.add_argument("--dist", default=None, metavar="K1,K2[,P1,P2[,K3]]",
                        help="OpenCV distortion coefficients (lines are undistorted, not images)")
    parser.add_argument("--width", type=float, default=None,
                        help="corridor width in metres: offset and height in metres (else the offset ratio only)")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate of the source (for the filter's dt)")
    parser.add_argument("--out", default=None, help="write an overlay video here (.avi, .mp4 or .mkv)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out (never the input)")
    parser.add_argument("--max-frames", type=int, default=0, help="stop after this many frames (0: all)")


def _floats(text, option: str, sizes: tuple) -> list | None:
    if text is None:
        return None
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise ValueError(f"`{option}` must be comma-separated numbers; got {text!r}") from None
    if len(vals) not in sizes or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"`{option}` must hold {' or '.join(map(str, sizes))} finite numbers; got {text!r}")
    return vals


def _camera(args, shape):
    """(K, dist) for frames of ``shape``; a Camera from the FOV when no K is given."""
    import numpy as np

    from .camera import Camera

    h, w = shape[:2]
    vals = _floats(getattr(args, "camera", None), "--camera", (3, 4))
    if vals is None:
        hfov = float(args.hfov)
        if not 1e-3 <= hfov < 180:  # (Camera.from_hfov's range)
            raise ValueError(f"`--hfov` must be in [0.001, 180) degrees; got {hfov}")
        K = Camera.from_hfov(w, h, hfov).K
    else:
        fx, fy, cx, cy = (vals[0], vals[0], vals[1], vals[2]) if len(vals) == 3 else vals
        if fx <= 0 or fy <= 0:
            raise ValueError(f"`--camera` focal lengths must be > 0; got {args.camera!r}")
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    dist = _floats(getattr(args, "dist", None), "--dist", (2, 4, 5))
    if dist is not None:
        dist = np.array((dist + [0.0, 0.0, 0.0])[:5])
    return K, dist


def _check(args) -> None:
    if args.fps is None or not 1e-3 <= args.fps <= 1e4:  # inf would make the filter's dt 0, 5e-324 inf
        raise ValueError(f"`--fps` must be in [0.001, 10000] frames per second; got {args.fps}")
    if args.width is not None and not (math.isfinite(args.width) and args.width > 0):
        raise ValueError(f"`--width` must be a finite number > 0 metres; got {args.width}")
    if args.max_frames is None or args.max_frames < 0:
        raise ValueError(f"`--max-frames` must be >= 0; got {args.max_frames}")
    if args.out is not None and not str(args.out).lower().endswith((".avi", ".mp4", ".mkv")):
        raise ValueError(f"`--out` must end in .avi, .mp4 or .mkv; got {args.out!r}")


def _rnd(v, nd=3):
    return None if v is None else round(float(v), nd)


def _record(name, det, upd, pose, ms, tracked: bool = True) -> dict:
    rec = {
        "frame": name,
        "measured_vp": None if det.vp is None else [_rnd(v) for v in det.vp],
        "tracked_vp": [_rnd(v) for v in upd.vp] if tracked else None,  # (None: nothing measured yet)
        "lines": int(len(det.lines)), "used": upd.used, "rejected": upd.rejected,
        "heading_deg": None, "pitch_deg": None, "offset_ratio": None, "offset_m": None, "height_m": None,
        "ms": round(ms, 2),
    }
    if pose is not None:
        rec.update(heading_deg=_rnd(math.degrees(pose.heading)), pitch_deg=_rnd(math.degrees(pose.pitch)),
                   offset_ratio=_rnd(pose.offset_ratio, 4), offset_m=_rnd(pose.offset, 4),
                   height_m=_rnd(pose.height, 4))
    return rec


def _text(rec: dict) -> str:
    from .cli import printable

    def f(v, fmt):
        return "   --" if v is None else format(v, fmt)

    m = rec["measured_vp"]
    ms = "      none      " if m is None else f"({m[0]:7.1f},{m[1]:7.1f})"
    t = rec["tracked_vp"]
    ts = "      none      " if t is None else f"({t[0]:7.1f},{t[1]:7.1f})"
    return (f"{printable(rec['frame']):>16s}  measured {ms}  tracked {ts}  "
            f"heading {f(rec['heading_deg'], '6.2f')} deg  offset {f(rec['offset_ratio'], '6.3f')} W"
            f" {f(rec['offset_m'], '6.3f')} m  height {f(rec['height_m'], '5.2f')} m  {rec['ms']:6.1f} ms")


def _overlay(frame, det, upd, pose, K, dist):
    """The frame with the detection, the measured (yellow) and tracked (green) VP and text."""
    import cv2
    import numpy as np

    from .draw import draw_detection

    out = draw_detection(frame, det)
    h, w = out.shape[:2]
    tv = upd.vp
    if all(math.isfinite(v) and abs(v) < 1e5 for v in tv):
        cv2.circle(out, (int(round(tv[0])), int(round(tv[1]))), max(4, w // 60), (0, 255, 0), 2, cv2.LINE_AA)
    if pose is not None and pose.lines:
        from .draw import line_endpoints

        for line in pose.lines.values():
            ends = line_endpoints(line, w, h)  # ideal pixels; close enough to draw for small distortion
            if ends is not None:
                p1, p2 = ((int(round(x)), int(round(y))) for x, y in ends)
                cv2.line(out, p1, p2, (255, 0, 255), 2, cv2.LINE_AA)
    if pose is not None:
        txt = f"heading {math.degrees(pose.heading):+.1f} deg"
        if pose.offset_ratio is not None:
            txt += f"  offset {pose.offset_ratio:+.3f} W" + ("" if pose.offset is None else f" {pose.offset:+.2f} m")
        if pose.height is not None:
            txt += f"  height {pose.height:.2f} m"
        cv2.putText(out, txt, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, txt, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.ascontiguousarray(out)


def run(args: argparse.Namespace) -> int:
    """Run ``vpaccel track``; returns the exit code (user mistakes raise ValueError).

    A Ctrl-C (or SIGTERM) stops the run after the frame in hand: the ``--out`` video is
    closed with every frame reported, and ``vpaccel`` exits 130 (143).
    """
    _check(args)
    from .cli import out_option, plural, stop_of
    from .io import check_out, expand_sources

    sources = expand_sources([args.source])  # ValueError (exit 2) before anything opens
    if out_option(args) is not None:  # as ``detect``: never the input, an existing file only with --force
        check_out(args.out, force=bool(getattr(args, "force", False)), sources=sources)
    run_ = _Run(args, sources)
    stop = stop_of(args)
    try:
        run_.frames(stop)
    except KeyboardInterrupt:  # a second Ctrl-C: still close the video
        if not stop.requested:
            raise
    finally:
        stop.armed = False
        if run_.writer is not None:
            run_.writer.release()
    if stop.requested:
        done = plural(run_.n + run_.damaged, "frame")
        print(f"vpaccel track: {stop.notice(f'stopped after {done}')}", file=sys.stderr,
              flush=True)
    elif run_.n == 0 and not run_.damaged:  # damaged or unreachable input is exit 1, as in ``detect``
        raise ValueError(f"`source` {args.source!r} gave no frames")
    if args.out and not run_.quiet and run_.n:
        print(f"wrote {args.out} ({plural(run_.n, 'frame')})", file=sys.stderr)
    return 1 if run_.damaged else 0  # as ``detect``: damaged input is exit 1, its good frames kept


class _Run:
    """One ``vpaccel track`` run: the detector, tracker and writer, made at the first frame."""

    def __init__(self, args, sources=None):
        self.args, self.sources = args, sources
        self.as_json = bool(getattr(args, "json", False))
        self.quiet = bool(getattr(args, "q", False) or getattr(args, "quiet", False))
        self.preset = getattr(args, "preset", None) or "default"
        self.det = self.tracker = self.K = self.dist = self.writer = self.shape = self.pose = None
        self.n = self.damaged = 0

    def frames(self, stop) -> None:
        """Every frame of the source, until it ends, ``--max-frames`` or a stop."""
        from .cli import json_text, printable
        from .io import iter_frames

        for i, fr in enumerate(iter_frames(self.sources or [self.args.source])):
            if stop.requested or (self.args.max_frames and i >= self.args.max_frames):
                return
            if not fr.ok:  # damaged or unreadable: named, skipped, never tracked as clean
                self.damaged += 1
                print(f"vpaccel track: {printable(fr.name)}: {fr.damaged}; skipped", file=sys.stderr)
                if self.as_json:
                    print(json_text({"frame": fr.name, "damaged": fr.damaged, "skipped": True}), flush=True)
                continue
            self.one(fr.name, fr.image, stop)

    def _setup(self, frame) -> None:
        from .detector import Detector
        from .track import VPTracker

        a = self.args
        self.shape = frame.shape
        self.K, self.dist = _camera(a, frame.shape)
        try:
            self.det = Detector(frame.shape, device=getattr(a, "device", None), preset=self.preset,
                                backend=getattr(a, "backend", None) or "auto", camera=self.K)
            self.tracker = VPTracker(frame.shape[:2], mode=a.mode, camera=self.K, dt=1.0 / a.fps)
        except ValueError as exc:  # a camera the library refuses: name the option that made it
            if not str(exc).startswith("`camera`"):
                raise
            opt = f"--camera {a.camera}" if a.camera is not None else f"--hfov {a.hfov}"
            raise ValueError(f"`{opt}` gives a camera that cannot be used for {frame.shape[1]}x{frame.shape[0]} "
                             f"frames ({str(exc)[len('`camera` '):]})") from None
        if not self.quiet and getattr(a, "verbose", 0) >= 1:
            from .cli import device_words

            d = self.det
            print(f"vpaccel track: {device_words(getattr(a, 'device', None))}; detector for {frame.shape[1]}x"
                  f"{frame.shape[0]}: {d.backend} backend on {d.device.alias if d.device is not None else 'cpu'}, "
                  f"working size {d.work_shape[1]}x{d.work_shape[0]}, tracker {a.mode}", file=sys.stderr, flush=True)

    def one(self, name: str, frame, stop) -> None:
        """Detect, track, report and write one frame."""
        from .cli import json_text

        a = self.args
        t0 = time.perf_counter()
        first = self.det is None
        if first:
            self._setup(frame)
        elif frame.shape != self.shape:
            raise ValueError(f"`source` frames must all have one size; frame {name} is {frame.shape}")
        from .cli import SlowStart

        with SlowStart(self.quiet or not first):  # (only a first frame can compile)
            det = self.det.detect(frame)
        stop.armed = True  # detections flow: a Ctrl-C now ends the run after this frame's outputs
        upd = self.tracker.step(det)
        cam = self.K if self.dist is None else (self.K, self.dist)
        # no pose from a tracker that has measured nothing yet (its VP is the prior guess)
        tracked = self.tracker.initialized
        self.pose = _pose(det, cam, a.width, upd, self.pose, a.fps) if tracked else None
        ms = (time.perf_counter() - t0) * 1e3
        rec = _record(name, det, upd, self.pose, ms, tracked)
        if self.as_json:
            print(json_text(rec), flush=True)
        elif not self.quiet:
            print(_text(rec), flush=True)
        if a.out:
            self.writer = self.writer or _open_writer(a.out, a.fps, frame.shape)
            self.writer.write(_overlay(frame, det, upd, self.pose, self.K, self.dist))
        self.n += 1


def _open_writer(path, fps, shape):
    import cv2

    from pathlib import Path

    code = {".avi": "MJPG", ".mp4": "mp4v", ".mkv": "MJPG"}[str(path).lower()[-4:]]
    Path(path).parent.mkdir(parents=True, exist_ok=True)  # as ``detect``: missing folders are made
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*code), float(fps), (shape[1], shape[0]))
    if not w.isOpened():
        raise OSError(f"OpenCV cannot open a {code} video writer for `--out` {path!r}")
    return w


def _pose(det, cam, width, upd, prior, fps):
    from .geometry import corridor_pose

    # the previous frame's offset as a prior: a drone moves sideways at up to ~1.5 m/s
    # (in widths of the corridor; 0.05 when the width is not known)
    std = 0.05 if width is None else max(0.05, 1.5 / fps / width)
    return corridor_pose(det, cam, width=width, vp=upd.vp, vp_cov=upd.vp_cov, prior=prior, prior_std=std)

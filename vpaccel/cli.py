"""The ``vpaccel`` command: ``demo``, ``detect``, ``info``, ``bench`` (and ``track`` and
``fly`` where those modules are installed).

``main(argv=None) -> int``. Exit codes: 0 success; 1 a runtime failure (a file or stream that
could not be read, a damaged frame, a failed write); 2 a usage error (a bad option value,
a missing input); 130 interrupted (Ctrl-C, SIGINT), 143 stopped by SIGTERM. A user mistake
ends in one line on stderr that names the argument; ``--debug`` shows the traceback. A closed
pipe (``| head``) ends quietly.

Ctrl-C (or SIGTERM) once frames flow stops the run after the frame in hand: its outputs
are closed (the ``--out`` video holds every frame reported), the summary is printed, and
the exit status is 130 (143). Before the first frame is done, while a live stream sends
nothing, and on a second Ctrl-C, the command stops at once (:class:`Stop`).

Nothing heavy is imported here at module level (no Warp, no OpenCV, no detector): each
subcommand imports what it needs when it runs, so ``vpaccel --help`` answers at once.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from typing import Callable, Sequence

from . import __version__

__all__ = ["main", "COMMANDS", "COMMON_OPTIONS", "Stop", "stop_of", "device_words", "json_text", "out_option", "plural",
           "printable"]

PRESETS = ("default", "thesis")  # kept equal to vpaccel.stages.PRESETS (a test checks)
BACKENDS = ("auto", "warp", "reference")


class UsageError(ValueError):
    """A user mistake found while running (exit 2)."""


# ----------------------------------------------------------------------------- output helpers


def json_text(obj, *, indent: int | None = None) -> str:
    """``obj`` as strict JSON (one line unless ``indent``): every command's ``--json`` line
    and JSON file. A number that is not finite (a miss's infinite error, a NaN) becomes
    ``null``, since ``Infinity`` and ``NaN`` are not JSON (jq and strict parsers refuse them)."""
    return json.dumps(_finite(obj), indent=indent, allow_nan=False, default=str)


def _finite(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 frame"``, ``"2 frames"``: a count and its noun (``many``: an irregular plural)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def printable(text: str) -> str:
    """``text`` for a text line: control characters (a newline in a file name) escaped as
    Python writes them, so that one frame stays one line; other characters, accents
    included, as they are."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def out_option(args, option: str = "out") -> str | None:
    """The value of ``--out`` (or another path option), None when not given; an empty
    value (an unset ``$VAR``) is a usage error naming the option, never "no output"."""
    value = getattr(args, option, None)
    if value is not None and not str(value).strip():
        raise UsageError(f"`--{option.replace('_', '-')}` must not be empty; got {value!r}")
    return value


# ----------------------------------------------------------------------------- argument types


def _type(fn: Callable, what: str) -> Callable:
    def conv(text):
        try:
            return fn(text)
        except (ValueError, TypeError) as exc:
            raise argparse.ArgumentTypeError(f"{what}; got {text!r}" + (f" ({exc})" if str(exc) else "")) from None
    conv.__name__ = what
    return conv


def _int_at_least(lo: int) -> Callable:
    def conv(text: str) -> int:
        v = int(text)
        if v < lo:
            raise ValueError("")
        return v
    return conv


def _positive_float(text: str) -> float:
    v = float(text)
    if not v > 0 or v == float("inf"):
        raise ValueError("")
    return v


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise ValueError("each side 16..8192")
    return w, h


def _camera(text: str) -> list[float]:
    vals = [float(v) for v in text.split(",")]
    if len(vals) not in (3, 4) or not all(v == v and abs(v) != float("inf") for v in vals):
        raise ValueError("")
    return vals


def _device(text: str) -> str:
    t = text.strip().lower()
    if t == "cpu" or t == "cuda" or (t.startswith("cuda:") and t[5:].isdigit()):
        return t
    raise ValueError("")


positive_int = _type(_int_at_least(1), "must be a whole number >= 1")
frames_type = _type(_int_at_least(2), "must be a whole number >= 2 (a sweep has two ends)")
positive_float = _type(_positive_float, "must be a number > 0")
size_type = _type(_size, "must be WxH, e.g. 576x324")
camera_type = _type(_camera, "must be f,cx,cy or fx,fy,cx,cy in pixels")
device_type = _type(_device, "must be cpu, cuda or cuda:N")


class _Help(argparse.RawDescriptionHelpFormatter):
    """Appends "(default: X)" once, only where the help does not already say it."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h.lower() or action.default in (None, False, argparse.SUPPRESS) or not action.option_strings:
            return h
        return f"{h} (default: {action.default})"


# ----------------------------------------------------------------------------- option table


COMMON_OPTIONS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    "json": lambda p: p.add_argument("--json", action="store_true", help="print one JSON object per line"),
    "quiet": lambda p: p.add_argument("-q", "--quiet", action="store_true",
                                      help="no progress bar and no per-frame lines: the summary, damaged "
                                      "input and errors only"),
    "verbose": lambda p: p.add_argument("-v", "--verbose", action="count", default=0,
                                        help="say what runs where (-vv: per-stage times)"),
    "debug": lambda p: p.add_argument("--debug", action="store_true", help="show the traceback of an error"),
    "device": lambda p: p.add_argument("--device", type=device_type, default=None,
                                       help="cpu, cuda or cuda:N (default: CUDA if present, else cpu)"),
    "backend": lambda p: p.add_argument("--backend", default="auto", choices=BACKENDS,
                                        help="auto: Warp on CUDA, the OpenCV/numpy twins on a CPU"),
    "preset": lambda p: p.add_argument("--preset", default="default", choices=PRESETS, help="pipeline preset"),
}
_ALL = tuple(COMMON_OPTIONS)


def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=frames_type, default=9, help="frames of the thesis's sideways sweep")
    p.add_argument("--size", type=size_type, default=(576, 324), metavar="WxH", help="frame size (default: 576x324)")
    p.add_argument("--seed", type=int, default=0, help="corridor texture seed")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="write the annotated sweep: a video (.mp4, .avi, ...) or the first frame as an image "
                   "(.png, .jpg)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")


def _detect_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("sources", nargs="+", metavar="SOURCE",
                   help="image, folder (recursive), glob, video, URL (tcp://, rtsp://, http://; the AR.Drone 2.0: "
                   "tcp://192.168.1.1:5555), camera index (0) or device (/dev/video0); - reads paths from stdin")
    p.add_argument("--camera", type=camera_type, default=None, metavar="F,CX,CY",
                   help="intrinsics f,cx,cy or fx,fy,cx,cy in pixels")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="a video file (.mp4, .avi, .mkv, .mov, .webm: codec from the extension) for every frame; "
                   "or a folder: one annotated PNG per image, one .mp4 per video")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--show", action="store_true", help="show each annotated frame in a window (q or Esc stops)")
    p.add_argument("--max-frames", type=positive_int, default=None, metavar="N", help="stop after N frames in all")
    p.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                   help="seconds a network stream may take to open or to send a frame")
    p.add_argument("--strict", action="store_true", help="stop at the first damaged frame or unreadable file")


def _bench_args(b: argparse.ArgumentParser) -> None:
    b.add_argument("--full", action="store_true",
                   help="every size of Table 4.1, 576x324, 1080p and 4K; Warp CPU up to 0.45 Mpx")
    b.add_argument("--sizes", default=None, help="comma-separated working sizes WxH (default: 576x324,1280x720; "
                   "with --full all)")
    b.add_argument("--backends", default=None, help="comma-separated subset of opencv-1t,opencv-mt,warp-cpu,"
                   "warp-cuda (default: those present; Warp CPU only at 0.2 Mpx and below unless --full)")
    b.add_argument("--presets", default="thesis,default", help="comma-separated presets")
    b.add_argument("--stages", default=None, help="comma-separated stage names (underscores for spaces) and/or "
                   "detect (default: all)")
    b.add_argument("--time", type=positive_float, default=None,
                   help="seconds of timed rounds per case (default: 0.15; 0.3 with --full)")
    b.add_argument("--link-ms", type=positive_float, default=50.0, help="radio link time for eq. 5.1's safe speed")
    b.add_argument("--out", default=None, help="also write the records and machine facts to this JSON file")
    b.add_argument("--force", action="store_true", help="overwrite an existing --out file")


#: name -> (help, add_arguments, run, common options it takes). Each ``run`` imports what it
#: needs only when called; ``track`` and ``fly`` come from their own modules (``_PLUGINS``).
COMMANDS: dict[str, tuple] = {
    "demo": ("render a corridor sweep with exact ground truth and detect its VP", _demo_args,
             lambda a: _demo(a), _ALL),
    "detect": ("detect the VP in images, folders, videos, streams or cameras", _detect_args,
               lambda a: _detect(a), _ALL),
    "info": ("devices, versions and installation checks (JSON)", None, lambda a: _info(a),
             ("json", "debug", "verbose")),
    "bench": ("time every stage on the backends present; print the thesis-style tables", _bench_args,
              lambda a: _bench(a), ("json", "debug", "quiet")),
}
_PLUGINS = {"track": "vpaccel.cli_track", "fly": "vpaccel.cli_fly"}


def _plugins() -> dict:
    """``track`` and ``fly``: registered only when their module exists and imports."""
    found = {}
    for name, mod in _PLUGINS.items():
        try:
            if importlib.util.find_spec(mod) is None:
                continue
            m = importlib.import_module(mod)
            found[name] = (m.HELP, m.add_arguments, m.run, tuple(getattr(m, "COMMON", _ALL)))
        except Exception:  # a module of another branch that does not import yet: leave it out
            continue
    return found


_EXIT_CODES = ("exit codes: 0 ok, 1 runtime failure or damaged input, 2 usage error, 130 interrupted (Ctrl-C: "
               "{stop}), 143 SIGTERM (the same)")
_STOPS = {"": "the run stops after the frame in hand, closes its outputs and prints its summary",
          "fly": "the flight is cut short after the frame in hand; nothing is written",
          "bench": "the run stops after the case in hand and reports the cases done", "info": "stops at once"}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vpaccel", formatter_class=_Help,
                                 description="Vanishing-point detection for corridor flight (NVIDIA Warp, OpenCV).",
                                 epilog=_EXIT_CODES.format(stop=_STOPS[""]))
    ap.add_argument("--version", action="version", version=f"vpaccel {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    for name, (help_, add, run, common) in {**COMMANDS, **_plugins()}.items():
        p = sub.add_parser(name, help=help_, description=help_, formatter_class=_Help,
                           epilog=_EXIT_CODES.format(stop=_STOPS.get(name, _STOPS[""])))
        for opt in common:
            COMMON_OPTIONS[opt](p)
        if add is not None:
            add(p)
        p.set_defaults(_run=run)
    return ap


# ----------------------------------------------------------------------------- interrupts


class Stop:
    """What a SIGINT (Ctrl-C) or a SIGTERM asks of the running command.

    The first signal sets :attr:`signum`. Once a command's first frame is done (it sets
    :attr:`armed`) that is all it does: the loop ends after the frame in hand, closes its
    outputs and prints its summary, and :func:`main` exits ``128 + signum`` (130, or 143
    for SIGTERM). Before that (imports, setup, the first frame with Warp's first compile,
    which may take a minute), while the loop waits on a live stream that sends nothing
    (``vpaccel.io``'s interruptible reads), and on a second signal, the handler raises
    ``KeyboardInterrupt`` at once; the command still closes what it opened and sums up.

    A flag and not an exception inside the loop: an exception raised between two bytecodes
    may land in a finaliser (an array's ``__del__``), where Python prints and drops it and
    the run goes on. Signals that the parent process set to be ignored stay ignored, as for
    any program: a job started with ``&`` by a shell without job control (a script) or by
    ``nohup`` inherits SIGINT ignored; SIGTERM still stops it the same way.
    """

    def __init__(self):
        self.signum: int | None = None
        self.armed = False
        self._old: dict = {}

    def __enter__(self) -> "Stop":
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) in (signal.default_int_handler, signal.SIG_DFL):
                    self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> bool:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        self.armed = False
        return False

    def _handle(self, signum, frame) -> None:
        first = self.signum is None
        if first:
            self.signum = signum
        if not first or not self.armed or _waiting_on_stream():
            raise KeyboardInterrupt

    @property
    def requested(self) -> bool:
        """A signal came: the frame loop ends after the frame in hand."""
        return self.signum is not None

    @property
    def code(self) -> int:
        """The exit status: 128 + the signal's number (130 for SIGINT)."""
        return 128 + int(self.signum or signal.SIGINT)

    def notice(self, what: str) -> str:
        """The stderr line of a stop: which signal, and what was done."""
        name = "Ctrl-C" if self.signum in (None, signal.SIGINT) else signal.Signals(self.signum).name
        return f"interrupted ({name}): {what}"


def _waiting_on_stream() -> bool:
    """The main thread waits in ``vpaccel.io`` for a live stream's frame (no import here:
    this runs inside a signal handler)."""
    io = sys.modules.get(f"{__package__}.io")
    return bool(getattr(io, "_main_waits", 0))


def stop_of(args) -> Stop:
    """The :class:`Stop` that :func:`main` gave the command (an inert one otherwise, when a
    command's ``run`` is called directly)."""
    stop = getattr(args, "_stop", None)
    return stop if isinstance(stop, Stop) else Stop()


# ----------------------------------------------------------------------------- main


def _say(args, text: str, *, level: int = 0) -> None:
    """A notice on stderr: level 0 unless --quiet, level n with -v n times."""
    if getattr(args, "quiet", False) or getattr(args, "verbose", 0) < level:
        return
    print(f"vpaccel: {text}", file=sys.stderr, flush=True)


#: A first frame slower than this (seconds) gets a notice: it compiles the Warp kernels and
#: the CPU loops, once per machine (cached on disk after: README, "The price is numba's start").
SLOW_START_S = 3.0


class SlowStart:
    """A context for a detector's first frame: when it takes over :data:`SLOW_START_S`, one
    notice on stderr (unless ``quiet``) says why, while it runs; nothing for a fast one."""

    def __init__(self, quiet: bool, what: str = "the first frame"):
        text = (f"vpaccel: {what} compiles vpaccel's kernels and CPU loops: about 30-60 s, once per "
                f"machine (cached after)")
        self._timer = None if quiet else threading.Timer(SLOW_START_S, _notice, (text,))

    def __enter__(self) -> "SlowStart":
        if self._timer is not None:
            self._timer.daemon = True
            self._timer.start()
        return self

    def __exit__(self, *exc) -> bool:
        if self._timer is not None:
            self._timer.cancel()
        return False


def _notice(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def device_words(device: str | None) -> str:
    """``--device`` in words for ``-v``: the one given, or what ``device=None`` picks and why
    (``device cpu (auto: no CUDA driver or device on this machine)``)."""
    if device:
        return f"device {device}"
    from .devices import default_device_choice

    try:
        dev, why = default_device_choice()
    except (ValueError, TypeError) as exc:  # a bad $VPACCEL_DEVICE: the run itself will say so
        return f"device auto ({exc})"
    return f"device {dev} (auto: {why})"


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library warning (an unwritable kernel cache, a huge frame on the thesis preset) as
    one ``vpaccel: warning:`` line, without the source line Python shows."""
    try:
        print(f"vpaccel: warning: {message}", file=sys.stderr if file is None else file, flush=True)
    except (OSError, ValueError):
        pass


def _error(args, cmd: str | None, text: str, code: int) -> int:
    if getattr(args, "debug", False):
        import traceback

        traceback.print_exc()
    where = f"vpaccel {cmd}" if cmd else "vpaccel"
    hint = "" if getattr(args, "debug", False) or code == 2 else " (--debug shows the traceback)"
    print(f"{where}: error: {text}{hint}", file=sys.stderr, flush=True)
    return code


def _quiet_pipe() -> None:
    """stdout's reader went away: point stdout at /dev/null so the exit flush is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _open_streams() -> None:
    """A closed stdout or stderr (a service started with ``>&-``; Python then has None
    there) writes to the null device: what would go there is dropped, the run goes on."""
    for name in ("stdout", "stderr"):
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "w"))  # noqa: SIM115 - for the process's life


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vpaccel`` command; return its exit code."""
    _open_streams()
    # OpenCV's own pixel limit for every decoder, vpaccel.io.MAX_IMAGE_PIXELS (2**28), unless
    # the environment sets one: OpenCV reads it when cv2 is imported, which the command has
    # not done yet (a library caller's process keeps its own)
    os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(2**28))
    args = None
    stop = Stop()
    try:
        with stop, warnings.catch_warnings():  # first: a Ctrl-C while the parser imports track and fly is ours too
            args = build_parser().parse_args(argv)
            args._stop = stop
            if not getattr(args, "debug", False):  # --debug: Python's own form, with the source line
                warnings.showwarning = _one_line_warning
            code = args._run(args)
        sys.stdout.flush()
        return stop.code if stop.requested else int(code or 0)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help and --version 0
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else _error(args, None, exc.code, 2))
    except KeyboardInterrupt:
        print(f"\nvpaccel: {stop.notice('stopped at once')}", file=sys.stderr, flush=True)
        return stop.code
    except BrokenPipeError:
        _quiet_pipe()
        return 0
    except (ValueError, TypeError) as exc:  # DeviceError and the library's argument checks
        return _error(args, getattr(args, "cmd", None), str(exc), 2)
    except OSError as exc:
        return _error(args, getattr(args, "cmd", None), f"{exc.strerror or exc}"
                      + (f": {exc.filename}" if getattr(exc, "filename", None) else ""), 1)
    except Exception as exc:  # noqa: BLE001 - last resort: one line, not a traceback
        kind = type(exc).__qualname__ if type(exc).__module__ == "builtins" else \
            f"{type(exc).__module__}.{type(exc).__qualname__}"  # "cv2.error", not "error: error:"
        return _error(args, getattr(args, "cmd", None), f"{kind}: {' '.join(str(exc).split())}", 1)


def _detect_fn(args, say: Callable | None = None) -> Callable:
    """``image -> Detection`` with one :class:`Detector` per frame shape (a folder of mixed
    sizes keeps each warm); with ``-vv`` the per-stage times go to stderr."""
    from .detector import Detector

    detectors: dict = {}
    profile = getattr(args, "verbose", 0) >= 2 and say is not None

    def run(image):
        det = detectors.get(image.shape)
        first = det is None
        if first:
            det = detectors[image.shape] = Detector(image.shape, device=args.device, preset=args.preset,
                                                    backend=args.backend, camera=args.camera)
            if say is not None:
                where = det.device.alias if det.device is not None else "cpu"
                say(f"detector for {image.shape[1]}x{image.shape[0]}: {det.backend} backend on {where}, "
                    f"working size {det.work_shape[1]}x{det.work_shape[0]}", level=1)
        with SlowStart(getattr(args, "quiet", False) or not (first and len(detectors) == 1)):
            d = det.detect(image, profile=profile)
        if profile:
            say("  ".join(f"{k} {v:.2f}" for k, v in d.timings.items()) + " ms", level=2)
        return d
    return run


# ----------------------------------------------------------------------------- demo


def _demo(args) -> int:
    from .camera import Camera
    from .detector import Detector
    from .io import FrameWriter
    from .sim import Corridor, sideways_sweep

    import numpy as np

    w, h = args.size
    out = out_option(args)
    writer = FrameWriter.plan(out, force=args.force, single_image=True, fps=10.0) if out is not None else None
    corridor = Corridor(seed=args.seed)
    camera = Camera.ardrone2(w, h)
    poses = sideways_sweep(corridor, n_frames=args.frames)
    det = Detector((h, w, 3), device=args.device, preset=args.preset, backend=args.backend)
    _say(args, f"{device_words(args.device)}; {det.backend} backend on "
         f"{det.device.alias if det.device is not None else 'cpu'}, preset {args.preset}", level=1)
    stop = stop_of(args)
    errs: list = []
    try:
        _demo_frames(args, det, corridor, camera, poses, writer, errs, stop)
    except KeyboardInterrupt:  # a second Ctrl-C: the frames so far are still closed and summed up
        if not stop.requested:
            raise
    finally:
        stop.armed = False
        for path in writer.close() if writer is not None else []:
            _say(args, f"wrote {path}")
    if stop.requested:
        print(f"vpaccel: {stop.notice(f'stopped after {len(errs)} of {args.frames} frames')}", file=sys.stderr,
              flush=True)
        if not errs:
            return 0
    e = np.array(errs)
    summary = {"frames": len(e), "median_error_px": _r(np.median(e)), "max_error_px": _r(e.max()),
               "misses": int(np.isinf(e).sum()), "backend": det.backend,
               "device": det.device.alias if det.device is not None else "cpu"}

    def px(v):  # an infinite error is a miss: no number to print
        return f"{v:.2f} px" if math.isfinite(v) else "none (misses)"

    print(json_text({"summary": summary}) if args.json else
          f"{summary['frames']} frames: median error {px(summary['median_error_px'])}, "
          f"max {px(summary['max_error_px'])}, misses {summary['misses']} ({det.backend} on {summary['device']})",
          flush=True)
    return 0


def _demo_frames(args, det, corridor, camera, poses, writer, errs: list, stop: Stop) -> None:
    """Render, detect, report and write each frame of the sweep (its error into ``errs``)
    until the sweep ends or a stop is asked for."""
    import numpy as np

    from .draw import draw_detection
    from .sim import render_sequence

    for i, frame in enumerate(render_sequence(corridor, camera, poses, device=args.device)):
        if stop.requested:
            return
        with SlowStart(getattr(args, "quiet", False) or i > 0):
            det.detect(frame.image)  # warm-up (kernel compilation) stays out of the timing
        t0 = time.perf_counter()
        d = det.detect(frame.image)
        ms = (time.perf_counter() - t0) * 1e3
        stop.armed = True  # detections flow: a Ctrl-C now ends the sweep after this frame's outputs
        rec = _record(f"sweep:{i}", d, ms, truth=frame.truth.vp)
        errs.append(np.inf if rec["error_px"] is None else rec["error_px"])
        if not args.quiet or args.json:
            print(json_text(rec) if args.json else _text_line(rec), flush=True)
        if writer is not None:
            writer.write(0, draw_detection(frame.image, d, truth_vp=frame.truth.vp, truth_lines=frame.truth.lines,
                                           ms=ms, label=f"sweep frame {i}"), name=f"sweep:{i}")


# ----------------------------------------------------------------------------- detect


def _r(v, nd=3):
    return None if v is None else round(float(v), nd)


def _record(name, det, ms, *, truth=None, frame=None) -> dict:
    """One frame's JSON object: the VP, its calibrated confidence and sigma_px, timing."""
    rec = {"frame": name}
    if frame is not None:
        rec.update(source=frame.source, index=frame.index, time_s=_r(frame.time_s, 4))
    rec.update(vp=None if det.vp is None else [_r(v) for v in det.vp], sigma_px=_r(det.sigma_px),
               confidence=_r(det.confidence), lines=int(len(det.lines)), inliers=int(det.inliers.sum()),
               ms=_r(ms, 2), backend=det.backend, device=det.device, preset=det.preset)
    if truth is not None:
        import numpy as np

        rec["truth"] = [_r(v) for v in truth]
        rec["error_px"] = None if det.vp is None else _r(np.hypot(det.vp[0] - truth[0], det.vp[1] - truth[1]))
    return rec


def _text_line(rec: dict) -> str:
    vp = "none" if rec["vp"] is None else f"({rec['vp'][0]:8.2f}, {rec['vp'][1]:8.2f})"
    sig = f" +-{rec['sigma_px']:5.2f} px" if rec.get("sigma_px") is not None else " " * 11
    s = f"{printable(rec['frame']):>16s}  vp {vp}{sig}  conf {rec['confidence']:.2f}  lines {rec['lines']:3d}  {rec['ms']:7.2f} ms"
    if "truth" in rec:
        err = "miss" if rec["error_px"] is None else f"{rec['error_px']:.2f} px"
        s += f"  truth ({rec['truth'][0]:8.2f}, {rec['truth'][1]:8.2f})  error {err}"
    return s


def _gui_available() -> bool:
    import cv2

    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GUI:"):
            return line.split(":", 1)[1].strip().upper() != "NONE"
    return True


class _Window:
    """``--show``: a live OpenCV window, or a UsageError that says how to get one."""

    def __init__(self):
        import cv2

        if not _gui_available():
            raise UsageError("--show needs OpenCV with windows, and this one is a headless build: "
                             "pip uninstall -y opencv-python-headless opencv-python && pip install opencv-python "
                             "(the README's 'Choosing the OpenCV build'); or write the frames with --out")
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise UsageError("--show needs a display, and DISPLAY is not set (ssh -X, or --out to a file instead)")
        cv2.namedWindow("vpaccel", cv2.WINDOW_NORMAL)

    def show(self, image) -> bool:
        """Show ``image``; False when the user pressed q or Esc."""
        import cv2

        cv2.imshow("vpaccel", image)
        return (cv2.waitKey(1) & 0xFF) not in (ord("q"), 27)

    def close(self) -> None:
        import cv2

        cv2.destroyAllWindows()


class _Progress:
    """A tqdm bar on stderr when it is a terminal (and tqdm is installed); per-frame lines
    go through it so that they do not tear the bar."""

    def __init__(self, args, sources):
        self.bar = None
        if args.quiet or not sys.stderr.isatty():
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        from .io import frame_count

        counts = [frame_count(s) for s in sources] if len(sources) <= 1000 else [None]
        total = None if any(c is None for c in counts) else sum(counts)
        if args.max_frames is not None and total is not None:
            total = min(total, args.max_frames)
        self.bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)

    def line(self, text: str) -> None:
        if self.bar is not None and sys.stdout.isatty():
            self.bar.write(text, file=sys.stdout)
        else:
            print(text, flush=True)

    def step(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class DetectRun:
    """``vpaccel detect``: every frame of every source detected, reported and written."""

    def __init__(self, args, detect_fn: Callable, *, say: Callable):
        from .io import FrameWriter, expand_sources

        self.args, self.detect_fn, self.say = args, detect_fn, say
        self.sources = expand_sources(args.sources)  # ValueError (exit 2) before anything opens
        out = out_option(args)
        self.writer = FrameWriter.plan(out, force=args.force, sources=self.sources) if out is not None else None
        self.window = _Window() if args.show else None
        self.ms: list = []
        self.n_vp = self.n_miss = self.n_damaged = 0
        self.stop = stop_of(args)

    def run(self) -> int:
        from .io import iter_frames

        a = self.args
        self.say(f"{len(self.sources)} source(s); preset {a.preset}, backend {a.backend}, "
                 f"{device_words(a.device)}", level=1)
        bar = _Progress(a, self.sources)
        t0 = time.perf_counter()
        stopped = ""
        stop = self.stop
        try:
            for n, frame in enumerate(iter_frames(self.sources, timeout_s=a.timeout)):
                if stop.requested or (a.max_frames is not None and n >= a.max_frames):
                    break
                more = self._one(frame, bar)
                bar.step()
                if not more:
                    stopped = "stopped at the first damaged frame (--strict)" if a.strict else "window closed"
                    break
        except KeyboardInterrupt:  # a live stream that sent nothing, or a second Ctrl-C
            if not stop.requested:
                raise
        finally:
            stop.armed = False
            bar.close()
            written = self.writer.close() if self.writer is not None else []
            if self.window is not None:
                self.window.close()
        if len(written) > 3:
            self.say(f"wrote {len(written)} files under {self.args.out}")
        else:
            for path in written:
                self.say(f"wrote {path}")
        if stop.requested:
            n = len(self.ms) + self.n_damaged
            print(f"vpaccel: {stop.notice('stopped after ' + plural(n, 'frame'))}",
                  file=sys.stderr, flush=True)  # even with -q
        elif stopped:
            self.say(stopped)
        self._summary(time.perf_counter() - t0)
        return 1 if self.n_damaged else 0

    def _one(self, frame, bar) -> bool:
        """Detect, report and write one frame; False to stop the run."""
        a = self.args
        if not frame.ok:
            self.n_damaged += 1
            where = frame.source if frame.index < 0 or frame.kind == "image" else f"{frame.source} frame {frame.index}"
            what = "cannot read" if frame.index < 0 else "damaged"
            print(f"vpaccel: {what}: {printable(where)}: {frame.damaged}; skipped", file=sys.stderr,
                  flush=True)  # even with -q
            if a.json:
                bar.line(json_text({"frame": frame.name, "source": frame.source, "index": frame.index,
                                     "damaged": frame.damaged, "skipped": True}))
            return not a.strict
        t0 = time.perf_counter()
        det = self.detect_fn(frame.image)
        ms = (time.perf_counter() - t0) * 1e3
        self.stop.armed = True  # detections flow: a Ctrl-C now ends the run after this frame's outputs
        self.ms.append(ms)
        if det.vp is None:
            self.n_miss += 1
        else:
            self.n_vp += 1
        rec = _record(frame.name, det, ms, frame=frame)
        if a.json:
            bar.line(json_text(rec))
        elif not a.quiet:
            bar.line(_text_line(rec))
        if self.writer is None and self.window is None:
            return True
        from .draw import draw_detection

        img = draw_detection(frame.image, det, time_s=frame.time_s, ms=ms, label=frame.name)
        if self.writer is not None:
            self.writer.write(frame.source, img, name=frame.name, fps=frame.fps)
        return self.window is None or self.window.show(img)

    def _summary(self, wall: float) -> None:
        import numpy as np

        done = len(self.ms)
        s = {"frames": done + self.n_damaged, "detected": done, "with_vp": self.n_vp, "misses": self.n_miss,
             "damaged": self.n_damaged, "median_ms": _r(np.median(self.ms), 2) if done else None,
             "fps": _r(done / wall, 1) if done and wall > 0 else None, "wall_s": _r(wall, 2)}
        if self.args.json:
            print(json_text({"summary": s}), flush=True)
            return
        med = f"; median {s['median_ms']:.2f} ms per frame, {s['fps']:.1f} fps" if done else ""
        print(f"{plural(s['frames'], 'frame')}: {self.n_vp} with a VP, {plural(self.n_miss, 'miss', 'misses')}, "
              f"{self.n_damaged} damaged or unreadable (skipped){med}",
              flush=True)


def _detect(args) -> int:
    def say(text, level=0):
        _say(args, text, level=level)

    return DetectRun(args, _detect_fn(args, say), say=say).run()


# ----------------------------------------------------------------------------- info


def _opencv_distributions() -> list[str]:
    from importlib import metadata

    names = ("opencv-python", "opencv-python-headless", "opencv-contrib-python", "opencv-contrib-python-headless")
    found = []
    for n in names:
        try:
            found.append(f"{n}=={metadata.version(n)}")
        except metadata.PackageNotFoundError:
            continue
    return found


def _info(args) -> int:
    import platform

    import cv2
    import numpy as np

    from .devices import cuda_devices, default_device

    dists = _opencv_distributions()
    gui = "GUI:                           NONE" not in cv2.getBuildInformation()
    info = {"vpaccel": __version__, "python": platform.python_version(), "opencv": cv2.__version__,
            "opencv_distributions": dists, "opencv_gui": gui, "numpy": np.__version__,
            "cpu": platform.processor() or platform.machine()}
    try:
        import warp as wp

        info["warp"] = wp.__version__
        info["cuda_devices"] = cuda_devices()
    except Exception as exc:  # noqa: BLE001 - info reports what is broken instead of dying of it
        info["warp"] = f"error: {exc}"
        info["cuda_devices"] = []
    try:
        info["default_device"] = str(default_device())
    except (ValueError, RuntimeError) as exc:
        info["default_device"] = None
        print(f"vpaccel info: warning: {exc} (check VPACCEL_DEVICE)", file=sys.stderr)
    print(json_text(info))  # one object on one line, as every --json output
    if len(dists) > 1:
        print(f"vpaccel info: warning: {len(dists)} OpenCV distributions are installed ({', '.join(dists)}); they "
              "overwrite each other's cv2 folder. Keep one: pip uninstall -y "
              + " ".join(d.split("==")[0] for d in dists)
              + " && pip install opencv-python (with windows, for --show) or opencv-python-headless", file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------- bench


def _items(text) -> list[str]:
    return [t.strip() for t in str(text).split(",") if t.strip()]


def _listed(args, option: str) -> list[str] | None:
    """A comma-separated option's items, None when not given; an empty list (``''``, an
    unset ``$VAR``) is a usage error, never "all"."""
    text = getattr(args, option)
    if text is None:
        return None
    items = _items(text)
    if not items:
        raise UsageError(f"--{option} must name at least one item; got {text!r} (leave it out for the default)")
    return items


def _bench_cases(args, B, PRESETS_):
    sizes, backends, presets, stages = (_listed(args, o) for o in ("sizes", "backends", "presets", "stages"))
    sizes = sizes or (list(B.SIZES) if args.full else ["576x324", "1280x720"])
    for s in sizes:
        try:
            w, h = B.parse_size(s)
        except ValueError as e:
            raise UsageError(f"--sizes: {e}") from None
        if w < 128 or h < 72:  # (smaller renders hold too few pixels for the checks of every case's result)
            raise UsageError(f"--sizes: each size must be at least 128x72 (the benchmark's corridor frames); got {s}")
    if getattr(args, "link_ms", 50.0) > 1e5:
        raise UsageError(f"--link-ms must be at most 1e5 ms; got {args.link_ms:g}")
    if getattr(args, "time", None) is not None and args.time > 3600:
        raise UsageError(f"--time must be at most 3600 s a case; got {args.time:g}")
    present = B.available_backends()
    backends = backends or present
    stages = None if stages is None else [t.replace("_", " ") for t in stages]
    for name, got, valid in (("--backends", backends, B.BACKENDS), ("--presets", presets, tuple(PRESETS_)),
                             ("--stages", stages or [], B.case_names())):
        bad = [g for g in got if g not in valid]
        if bad:
            raise UsageError(f"{name} must be among {', '.join(valid)}; got {', '.join(bad)}")
    missing = [b for b in backends if b not in present]
    if missing:
        raise UsageError(f"--backends: {', '.join(missing)} not available on this machine "
                         f"(present: {', '.join(present)})")
    return B.grid(sizes, backends, presets, stages,
                  warp_cpu_max_mpx=B.WARP_CPU_MAX_MPX if args.full else 0.2)


class _Stopped(Exception):
    """Raised from a progress callback to end a library loop where a stop was asked for."""


def _bench_run(args, B, cases, budget, budget_for) -> tuple[list, list, int]:
    """``B.run_cases`` with a progress line per case; a Ctrl-C ends it after the case in
    hand with the records so far. Returns (records, failures, cases done)."""
    stop = stop_of(args)
    seen: list = []

    def progress(i, n, key, rec, err):
        seen.append((key, rec, err))
        stop.armed = True  # after the first case (and its compiles): stop after the case in hand
        if not args.quiet:
            res = f"FAILED: {err}" if err else f"{rec.median_ms:10.3f} ms (x{rec.rounds})"
            print(f"[{i:3d}/{n}] {' '.join(key):52s} {res}", file=sys.stderr, flush=True)
        if stop.requested:
            raise _Stopped

    try:
        records, failures = B.run_cases(cases, budget_s=budget, budget_for=budget_for, progress=progress)
    except (_Stopped, KeyboardInterrupt):
        if not stop.requested:
            raise
        records = [rec for _, rec, err in seen if err is None]
        failures = [(key, err) for key, _, err in seen if err is not None]
        print(f"vpaccel bench: {stop.notice(f'stopped after {len(seen)} of {len(cases)} cases')}",
              file=sys.stderr, flush=True)
    finally:
        stop.armed = False
    return records, failures, len(seen)


def _bench(args) -> int:
    from . import bench as B
    from .io import check_out
    from .stages import PRESETS as PRESETS_

    out = out_option(args)
    if out is not None:  # before the run: an existing file (without --force), a folder that cannot be written
        check_out(out, force=bool(getattr(args, "force", False)))
    cases = _bench_cases(args, B, PRESETS_)
    budget = args.time if args.time is not None else (0.3 if args.full else 0.15)

    def budget_for(key):  # Warp's CPU backend (one core) gets a few rounds only
        return budget if key[2] != "warp-cpu" or args.full else min(budget, 0.05)

    t0 = time.perf_counter()
    machine = B.machine_info()
    records, failures, done = _bench_run(args, B, cases, budget, budget_for)
    machine["wall_s"] = round(time.perf_counter() - t0, 1)
    command = "vpaccel bench" + (" --full" if args.full else "")
    if done < len(cases):
        command += f" (interrupted after {done} of {len(cases)} cases)"
    safe = [{"preset": r.preset, "size": r.size, "backend": r.backend, "frame_ms": round(r.median_ms, 3),
             "v_max_link_m_s": round(B.safe_speed(r.median_ms / 1e3, args.link_ms / 1e3), 3),
             "v_max_onboard_m_s": round(B.safe_speed(r.median_ms / 1e3), 3)} for r in records if r.stage == B.DETECT]
    blob = {"machine": machine, "command": command, "records": [r.as_dict() for r in records], "safe_speed": safe,
            "link_ms": args.link_ms, "failures": [{"case": list(k), "error": e} for k, e in failures]}
    if out is not None:
        with open(out, "w") as f:
            f.write(json_text(blob, indent=1) + "\n")
    if args.json:
        print(json_text(blob))
    else:
        notes = [f"{len(records)} cases in {machine['wall_s']} s; Warp CPU at "
                 f"{B.WARP_CPU_MAX_MPX if args.full else 0.2} Mpx and below"]
        title = f"vpaccel bench on {machine['cpu']}" + ("" if machine["gpu"] == "none" else
                                                        f" + {machine['gpu'].split(' (')[0]}")
        print(B.report_markdown(records, machine, title=title, command=command, notes=notes,
                                link_s=args.link_ms / 1e3), end="")
    for key, err in failures:
        print(f"vpaccel bench: check failed: {' '.join(key)}: {err}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

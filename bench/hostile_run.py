"""A hostile run of vpaccel: every public entry point, the CLI, threads, devices, environment.

Written as a user who did not write the tests would try the package: each public function,
class and method is called with its documented arguments and then with each argument
replaced, one at a time, by hostile values (wrong types, shapes and dtypes, NaN/inf, empty,
huge, views, read-only, negative strides, 0-d, lists, strings, None, options out of range);
the command line is run as a subprocess on missing, empty, truncated and mislabelled files,
FIFOs, bad options, unwritable outputs, SIGINT and a closed pipe; entry points are called
from four threads at once against their one-thread answers; damaged JPEG/PNG files must be
named damaged; the device and the environment are bent.

Each answer is classed:

* ``result``: a valid result (a VP ``None`` or finite, a confidence in [0, 1], finite
  commands and poses, ...);
* ``ValueError`` / ``TypeError``: raised with a one-line message that names an argument in
  backticks (the project's convention);
* anything else is a **defect**: another exception type, a ValueError/TypeError naming no
  argument, an invalid result, a hang, a CLI traceback or a wrong exit code, a damaged frame
  reported as clean, a threaded answer unlike the serial one.

Run::

    python bench/hostile_run.py                 # everything (about 2-4 minutes on a CPU)
    python bench/hostile_run.py --only api      # or cli, threads, integrity, device, env
    python bench/hostile_run.py --json out.json # also the table and defects as JSON

A defect's text ends with ``[at file:line function]``, the innermost frame of vpaccel's own
code that the exception passed: who is to fix it. Run as root, the unreadable-file and
read-only-folder cases run their commands as uid 65534 (``setpriv``), since root may read
and write anything.

The exit status is 1 when a defect was found. The summary table lists, per entry point, the
inputs tried and how they were answered.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import inspect
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
YUD = os.environ.get("VPACCEL_YUD", str(ROOT.parent / "shared" / "data" / "yud-train"))

OUTCOMES: dict = defaultdict(Counter)  # entry point -> answer -> count
DEFECTS: list = []  # (section, entry point, input, answer)
CALL_TIMEOUT_S = 20.0


class Hang(Exception):
    pass


def _where(exc: BaseException) -> str:
    """The innermost frame of vpaccel's own code that the exception passed: who to fix."""
    import traceback

    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "/vpaccel/" in f.filename.replace(os.sep, "/")]
    if not frames:
        return ""
    f = frames[-1]
    return f" [at {Path(f.filename).parent.name}/{Path(f.filename).name}:{f.lineno} {f.name}]"


def _defect(section: str, entry: str, what: str, answer: str) -> None:
    head, at, tail = answer.partition(" [at ")
    DEFECTS.append((section, entry, what, " ".join(head.split())[:240] + (at + tail if at else "")))
    OUTCOMES[entry]["DEFECT"] += 1


def _named(exc: BaseException) -> bool:
    """One line naming an argument in backticks (``shape``, ``camera[2]``, ``Effects.gamma``)."""
    msg = str(exc).strip()
    return bool(re.search(r"`-{0,2}[A-Za-z_][^`\n]*`", msg)) and "\n" not in msg


@contextlib.contextmanager
def _alarm(seconds: float):
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(*_):
        raise Hang(f"no answer in {seconds:g} s")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# ----------------------------------------------------------------------------- validity


def _finite(x) -> bool:
    try:
        return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))
    except (TypeError, ValueError):
        return False


def invalid(out: Any, *, finite_arrays: bool = False, depth: int = 0) -> str | None:
    """Why ``out`` is not a valid result, or None. Checks the fields every result type
    documents: ``vp`` None or finite, ``confidence`` in [0, 1], ``sigma_px`` None or finite
    and >= 0, every field of a Command, TrackUpdate and CorridorPose finite where set."""
    if depth > 3 or out is None:
        return None
    name = type(out).__name__
    if hasattr(out, "vp") and not callable(getattr(type(out), "vp", None)):
        try:
            vp = out.vp
        except Exception as exc:  # a property that raises on a valid object
            return f"{name}.vp raised {type(exc).__name__}: {exc}"
        if vp is not None and (len(vp) != 2 or not _finite(vp)):
            return f"{name}.vp = {vp!r}"
    if hasattr(out, "confidence"):
        c = out.confidence
        if c is not None and not (isinstance(c, (float, int, np.floating)) and 0.0 <= c <= 1.0):
            return f"{name}.confidence = {c!r}"
    if hasattr(out, "sigma_px"):
        s = out.sigma_px
        if s is not None and not (_finite(s) and s >= 0):
            return f"{name}.sigma_px = {s!r}"
    if name in ("Command", "TrackUpdate", "CorridorPose", "VPOffsetCalibration", "Pose", "LinearModel"):
        for f in dataclasses.fields(out):
            v = getattr(out, f.name)
            if v is None or isinstance(v, (str, bool, dict)) or f.name in ("fits", "nis", "residual_std"):
                continue
            if not _finite(v):
                return f"{name}.{f.name} = {v!r}"
    if finite_arrays and isinstance(out, np.ndarray) and out.dtype.kind in "fc" and not _finite(out):
        return f"non-finite array out, shape {out.shape}"
    if isinstance(out, (tuple, list)) and len(out) <= 8:
        for item in out:
            why = invalid(item, finite_arrays=finite_arrays, depth=depth + 1)
            if why:
                return why
    return None


def answer(section: str, entry: str, what: str, call: Callable[[], Any], *,
           check: Callable[[Any], str | None] | None = None, finite_arrays: bool = False, accept: tuple = ()) -> Any:
    """Call, class the answer, record it; return the result (or None). ``accept``: further
    exception types the entry point documents (counted by name when they name an argument)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with _alarm(CALL_TIMEOUT_S):
                out = call()
    except (ValueError, TypeError) as exc:
        if _named(exc):
            OUTCOMES[entry]["TypeError" if isinstance(exc, TypeError) else "ValueError"] += 1
        else:
            _defect(section, entry, what, f"{type(exc).__name__} naming no argument: {exc}{_where(exc)}")
        return None
    except Hang as exc:
        _defect(section, entry, what, f"hang: {exc}")
        return None
    except accept as exc:
        if _named(exc):
            OUTCOMES[entry][type(exc).__name__] += 1
        else:
            _defect(section, entry, what, f"{type(exc).__name__} naming no argument: {exc}{_where(exc)}")
        return None
    except Exception as exc:  # noqa: BLE001 - classing every other answer is the point
        _defect(section, entry, what, f"{type(exc).__module__}.{type(exc).__name__}: {exc}{_where(exc)}")
        return None
    why = invalid(out, finite_arrays=finite_arrays) or (check(out) if check else None)
    if why:
        _defect(section, entry, what, f"invalid result: {why}")
        return None
    OUTCOMES[entry]["result"] += 1
    return out


# ----------------------------------------------------------------------------- hostile values


class _Weird:
    def __repr__(self):
        return "<object>"


def _scalar_pool() -> list:
    return [
        ("None", None), ("'x'", "x"), ("''", ""), ("-1", -1), ("0", 0), ("True", True), ("False", False),
        ("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf), ("1e300", 1e300), ("-1e300", -1e300),
        ("10**30", 10 ** 30), ("1j", 1j), ("[1]", [1]), ("(1, 2)", (1, 2)), ("np.nan", np.float64("nan")),
        ("np.int64(3)", np.int64(3)), ("array([1., 2.])", np.array([1.0, 2.0])), ("object()", _Weird()),
        ("b'x'", b"x"), ("{}", {}),
    ]


def _array_pool() -> list:
    return [
        ("None", None), ("'abc'", "abc"), ("3", 3), ("nan", math.nan), ("True", True), ("[]", []),
        ("[[1, 2], [3, 4]]", [[1, 2], [3, 4]]), ("0-d array", np.array(5.0)), ("empty (0,)", np.zeros((0,))),
        ("empty (0, 0)", np.zeros((0, 0))), ("empty (0, 4)", np.zeros((0, 4))), ("5-d", np.zeros((2,) * 5)),
        ("object()", _Weird()), ("{}", {}), ("ragged list", [[1, 2], [3]]),
    ]


def _array_variants(base: np.ndarray) -> list:
    """The base array bent: dtypes, values, layouts; the same shape where possible."""
    out = []
    for dt in (bool, np.float16, np.int64, object, np.complex128, np.uint16, np.int8, np.float32):
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the casts overflow on purpose
                out.append((f"astype({np.dtype(dt).name})", base.astype(dt)))
        except (TypeError, ValueError):
            pass
    if base.size:
        f = base.astype(np.float64)
        one_nan = f.copy()
        one_nan.flat[base.size // 2] = np.nan
        out += [("all NaN", np.full(base.shape, np.nan)), ("one NaN", one_nan), ("all inf", np.full(base.shape, np.inf)),
                ("1e300", np.full(base.shape, 1e300)), ("negated", -f), ("times 1e9", f * 1e9), ("zeros", np.zeros_like(base)),
                ("constant 255", np.full_like(base, 255))]
    ro = base.copy()
    ro.flags.writeable = False
    out += [("read-only", ro), ("negative strides", base[::-1]), ("non-contiguous", np.repeat(base, 2, axis=0)[::2]),
            ("fortran order", np.asfortranarray(base)), ("as list", base.tolist()), ("as tuple", tuple(map(tuple, base)) if base.ndim == 2 else tuple(base.tolist())),
            ("first row only", base[:1]), ("empty slice", base[:0]), ("extra axis", base[None]), ("flattened", base.ravel()),
            ("transposed", base.T)]
    if base.ndim >= 2 and base.shape[-1] > 1:
        out.append(("last column dropped", base[..., :-1]))
    if base.dtype == np.uint8 and base.ndim in (2, 3) and min(base.shape[:2]) > 8:  # an image: its extremes
        c = base.shape[2:]
        rng = np.random.default_rng(3)
        out += [(f"shape {sh}", rng.integers(0, 256, sh + c, dtype=np.uint8)) for sh in ((1, 1), (1, 3000), (3000, 1), (2, 2), (7, 5))]
        out += [("HxWx1", base[..., :1]), ("HxWx2", base[..., :2]) if base.ndim == 3 else ("HxWx1 of gray", base[..., None]),
                ("HxWx4", np.dstack([base] + [base[..., :1]] * (4 - base.shape[2])) if base.ndim == 3 else base[..., None].repeat(4, 2)),
                ("1500x2000 noise", rng.integers(0, 256, (1500, 2000) + c, dtype=np.uint8))]
    if base.ndim in (2, 3) and base.dtype.kind in "uif" and base.size:  # the documented device input
        from vpaccel.devices import init

        wp = init()
        out += [("Warp array (cpu)", wp.array(np.ascontiguousarray(base), device="cpu")),
                ("Warp array, float64", wp.array(np.ascontiguousarray(base, dtype=np.float64), device="cpu"))]
    return out


def _variants(base: Any) -> list:
    if isinstance(base, np.ndarray):
        return _array_variants(base) + _array_pool()
    if isinstance(base, bool):
        return _scalar_pool() + [("not base", not base), ("'yes'", "yes")]
    if isinstance(base, (int, float)) and not isinstance(base, bool):
        return _scalar_pool() + [("-base", -base), ("base*1e9", base * 1e9), ("float(base)+0.5", float(base) + 0.5)]
    if isinstance(base, str):
        return _scalar_pool() + [("upper", base.upper()), ("' ' + base", " " + base), ("'nonsense'", "nonsense")]
    if isinstance(base, tuple) and all(isinstance(v, (int, float)) for v in base):
        arr = np.asarray(base, dtype=float)
        return _scalar_pool() + [("nan tuple", tuple([math.nan] * len(base))), ("short tuple", base[:-1]),
                                 ("long tuple", base + base[-1:]), ("negative tuple", tuple(-arr)),
                                 ("zero tuple", (0,) * len(base)), ("string tuple", tuple(map(str, base)))]
    return _scalar_pool() + _array_pool()[5:]


# ----------------------------------------------------------------------------- the API specs


def converging_frame(*args, **kwargs) -> np.ndarray:
    """Bright lines through ``vp`` on a dark textured floor: the test suite's frame
    (``tests/test_reliability.py``), one definition for both."""
    if str(ROOT / "tests") not in sys.path:
        sys.path.insert(0, str(ROOT / "tests"))
    from test_reliability import converging_frame as frame

    return frame(*args, **kwargs)


@dataclasses.dataclass
class Spec:
    """One entry point: ``fn(*args, **kwargs)`` with good values, each then bent."""

    entry: str
    fn: Callable
    args: list  # [(name, good value)]
    kwargs: dict
    finite_arrays: bool = False
    check: Callable | None = None
    bend: tuple | None = None  # names to bend (default: all)
    accept: tuple = ()  # documented exception types beyond ValueError and TypeError


def _base_objects() -> dict:
    import vpaccel as v
    from vpaccel import sim

    img = converging_frame()
    gray = v.to_gray(img)
    gx, gy = v.sobel(gray), v.sobel(gray, dx=0, dy=1)
    edges = v.thesis_edges(gy)
    ep = v.compact_edges(edges, gx=gx, gy=gy)
    pts = np.ascontiguousarray(ep.points[: ep.count])
    grads = np.ascontiguousarray(ep.grads[: ep.count])
    lines = v.hough_lines(pts, gray.shape, grads=grads)
    segs = v.line_segments(lines.lines, pts, gray.shape, grads=grads)
    polar = v.hough_polar(edges)
    peaks = v.hough_peaks(polar.votes)
    det = v.detect(img)
    cam = v.Camera.from_hfov(200, 120, 92.0)
    corridor = sim.corridor_preset("thesis")
    return dict(img=img, gray=gray, gx=gx, gy=gy, edges=edges, pts=pts, grads=grads, lines=lines, segs=segs,
                polar=polar, peaks=peaks, det=det, cam=cam, K=cam.K if hasattr(cam, "K") else v.camera.camera_matrix(cam),
                corridor=corridor)


def _specs(b: dict) -> list:
    """Every entry point with good arguments: the front door and the ops, the front end,
    the helpers and the simulation, the methods of the value types."""
    return _door_specs(b) + _front_end_specs(b) + _helper_specs(b) + _method_specs(b)


def _method_specs(b: dict) -> list:
    import vpaccel as v
    from vpaccel import sim as S

    cam, cor = b["cam"], b["corridor"]
    pose = v.Pose(x=3.0, y=0.1, z=1.0, yaw=0.05)
    dcam = v.Camera.from_hfov(200, 120, 92.0, k1=-0.1, k2=0.01)
    px = np.array([[10.0, 20.0], [150.0, 90.0]])
    drone = S.LinearDrone()
    return [
        Spec("Camera.ardrone2", v.Camera.ardrone2, [("width", 320), ("height", 180)], dict(k1=0.0, k2=0.0)),
        Spec("Camera.distort", lambda pixels: dcam.distort(pixels), [("pixels", px)], {}, finite_arrays=True),
        Spec("Camera.undistort", lambda pixels, **k: dcam.undistort(pixels, **k), [("pixels", px)], dict(iterations=20),
             finite_arrays=True),
        Spec("Camera.image_line", lambda point, direction, pose: cam.image_line(point, direction, pose),
             [("point", np.array([0.0, 0.75, 0.0])), ("direction", np.array([1.0, 0.0, 0.0])), ("pose", pose)], {},
             finite_arrays=True),
        Spec("Camera.pixel_rays", lambda pixels, pose: cam.pixel_rays(pixels, pose), [("pixels", px), ("pose", pose)], {},
             finite_arrays=True),
        Spec("Camera.project_h", lambda points, pose: cam.project_h(points, pose),
             [("points", np.array([[8.0, 0.2, 1.0]])), ("pose", pose)], {}),
        Spec("Camera.resized", lambda width, height: cam.resized(width, height), [("width", 100), ("height", 60)], {}),
        Spec("Camera.vanishing_point", lambda direction, pose: cam.vanishing_point(direction, pose),
             [("direction", np.array([1.0, 0.0, 0.0])), ("pose", pose)], {}),
        Spec("Pose.from_degrees", v.Pose.from_degrees, [("x", 1.0), ("y", 0.0), ("z", 1.0), ("yaw", 10.0), ("pitch", 0.0),
                                                        ("roll", 0.0)], {}),
        Spec("Pose.camera_to_world", lambda points: pose.camera_to_world(points), [("points", np.array([[0.1, 0.2, 3.0]]))],
             {}, finite_arrays=True),
        Spec("Pose.world_to_camera", lambda points: pose.world_to_camera(points), [("points", np.array([[5.0, 0.2, 1.0]]))],
             {}, finite_arrays=True),
        Spec("Pose.replace", lambda **k: pose.replace(**k), [], dict(x=2.0, yaw=0.1)),
        Spec("Corridor.contains", lambda pose, **k: cor.contains(pose, **k), [("pose", pose)], dict(margin=0.0)),
        Spec("Corridor.replace", lambda **k: cor.replace(**k), [], dict(width=2.0, seed=3)),
        Spec("Effects.replace", lambda **k: S.Effects().replace(**k), [], dict(gamma=2.0, noise_sigma=1.0)),
        Spec("Disturbances.sampler", lambda **k: next(S.Disturbances().sampler(**k)), [], dict(seed=0, dt=0.03)),
        Spec("NewtonEulerDrone", S.NewtonEulerDrone, [], dict(model=None, limits=None)),
        Spec("LinearDrone.initial_state", lambda **k: drone.initial_state(**k), [], dict(x=1.0, y=0.0, z=1.0, yaw=0.0),
             finite_arrays=True),
        Spec("LinearDrone.pose", lambda s, u: drone.pose(s, u), [("s", drone.initial_state(x=1.0, y=0.0, z=1.0)),
                                                                ("u", np.zeros(4))], {}),
    ]


def _door_specs(b: dict) -> list:
    import vpaccel as v
    from vpaccel import imgproc as I

    img, gray, gx, gy, edges = b["img"], b["gray"], b["gx"], b["gy"], b["edges"]
    pts, grads, lines, segs, cam = b["pts"], b["grads"], b["lines"], b["segs"], b["cam"]
    shape, seg_arr = gray.shape, np.asarray(segs.endpoints)
    small = np.ascontiguousarray(img[:40, :64])
    pose = v.Pose(x=3.0, y=0.0, z=1.0)
    return [
        # the front door
        Spec("detect", v.detect, [("image", img)], dict(backend="reference", preset="default", camera=None,
                                                        channel_order="bgr", device=None)),
        Spec("detect[warp]", v.detect, [("image", small)], dict(backend="warp", preset="default", camera=cam,
                                                              device="cpu")),
        Spec("detect[thesis]", v.detect, [("image", small)], dict(preset="thesis", backend="reference")),
        Spec("Detector", v.Detector, [("shape", img.shape)], dict(backend="reference", preset="default",
                                                                  camera=None, channel_order="bgr", graph=None)),
        Spec("Detector.detect", lambda frame, **k: v.Detector(img.shape, backend="reference").detect(frame, **k),
             [("frame", img)], dict(profile=False)),
        Spec("Detector.run", lambda frame, **k: v.Detector(small.shape, backend="warp", device="cpu").run(frame, **k),
             [("frame", small)], dict(upto=None, profile=False)),
        Spec("Detector.submit+result", lambda frame: v.Detector(img.shape, backend="reference").submit(frame).result(),
             [("frame", img)], {}),
        Spec("Detector.detect_batch", lambda frames, **k: v.Detector(img.shape, backend="reference").detect_batch(frames, **k),
             [("frames", [img, img])], dict(profile=False), bend=("frames",)),
        Spec("resolve_device", v.resolve_device, [("device", "cpu")], dict(like=None)),
        Spec("Camera", v.Camera, [("width", 200), ("height", 120), ("fx", 100.0), ("fy", 100.0), ("cx", 100.0),
                                  ("cy", 60.0), ("k1", 0.0), ("k2", 0.0)], {}),
        Spec("Camera.from_hfov", v.Camera.from_hfov, [("width", 200), ("height", 120), ("hfov_deg", 92.0)], {}),
        Spec("Camera.project", lambda points, pose=pose: cam.project(points, pose), [("points", np.array([[8.0, 0.2, 1.0], [9.0, -0.3, 1.5]]))], {}),
        Spec("Pose", v.Pose, [("x", 1.0), ("y", 0.0), ("z", 1.0), ("yaw", 0.0), ("pitch", 0.0), ("roll", 0.0)], {}),
        # ops
        Spec("to_gray", I.to_gray, [("image", img)], dict(order="bgr", device=None)),
        Spec("resize", I.resize, [("image", gray), ("dsize", (100, 60))], dict(interpolation="area")),
        Spec("median_blur", I.median_blur, [("image", gray), ("ksize", 3)], {}),
        Spec("gaussian_blur", I.gaussian_blur, [("image", gray), ("ksize", 5), ("sigma", 1.0)], dict(sigma_y=0.0, border="reflect101")),
        Spec("filter2d", I.filter2d, [("image", gray), ("kernel", np.ones((3, 3), np.float32) / 9)], dict(border="reflect101", border_value=0.0)),
        Spec("sep_filter2d", I.sep_filter2d, [("image", gray), ("kx", np.ones(3, np.float32) / 3), ("ky", np.ones(3, np.float32) / 3)], {}),
        Spec("sobel", I.sobel, [("image", gray)], dict(dx=1, dy=0, ksize=3, border="reflect101")),
        Spec("magnitude", I.magnitude, [("gx", gx), ("gy", gy)], {}),
        Spec("direction", I.direction, [("gx", gx), ("gy", gy)], dict(degrees=False)),
        Spec("scale_abs_u8", I.scale_abs_u8, [("gradient", gx)], {}),
        Spec("nms_edges", I.nms_edges, [("gx", gx), ("gy", gy)], dict(threshold=40.0)),
        Spec("thesis_edges", I.thesis_edges, [("gy", gy)], dict(level=10)),
        Spec("threshold", I.threshold, [("image", gray), ("thresh", 100.0), ("maxval", 255.0)], dict(kind="binary")),
        Spec("otsu_threshold", I.otsu_threshold, [("image", gray)], {}),
        Spec("compact_edges", v.compact_edges, [("edges", edges)], dict(gx=gx, gy=gy, capacity=None)),
        Spec("dual_geometry", v.dual_geometry, [("shape", shape)], dict(slope_steps=256, intercept_step=1.0)),
        Spec("polar_geometry", v.polar_geometry, [("shape", shape)], dict(rho=1.0, theta=0.02, min_theta=0.0, max_theta=3.0)),
        Spec("hough_dual", v.hough_dual, [("points", pts), ("shape", shape)], dict(grads=grads, slope_steps=256, intercept_step=1.0, gate_deg=None)),
        Spec("hough_lines", v.hough_lines, [("points", pts), ("shape", shape)], dict(grads=grads, threshold=20, radius=2)),
        Spec("hough_polar", v.hough_polar, [("edges", edges)], dict(rho=1.0, theta=0.02)),
        Spec("hough_peaks", v.hough_peaks, [("votes", b["polar"].votes)], dict(threshold=20, radius=2, max_peaks=64, capacity=4096, refine="parabola")),
        Spec("lines_from_peaks", v.lines_from_peaks, [("peaks", b["peaks"]), ("geometry", b["polar"].geometry)], dict(scale=1.0, max_lines=None, merge_deg=1.0, merge_px=2.0)),
        Spec("refine_lines", v.refine_lines, [("lines", lines.lines), ("points", pts)], dict(grads=grads, distance=2.0, max_angle_deg=20.0, iterations=3)),
        Spec("line_segments", v.line_segments, [("lines", lines.lines), ("points", pts), ("shape", shape)], dict(grads=grads, distance=1.0, max_angle_deg=6.0, bin_px=1.0, max_gap=3.0)),
        Spec("segments_to_lines", v.segments_to_lines, [("segments", seg_arr)], {}),
        Spec("vp_robust", v.vp_robust, [("lines", segs.lines), ("votes", segs.weights)], dict(camera=None, image_shape=shape, target="auto", sigma_px=1.5, sigma_deg=0.5)),
        Spec("vp_thesis", v.vp_thesis, [("lines_or_segments", seg_arr)], dict(min_angle=0.2, max_angle=1.3, min_length=20.0, arithmetic="float")),
    ]


def _front_end_specs(b: dict) -> list:
    import vpaccel as v
    from vpaccel import camera as C, control as K, geometry as G, track as T

    det, cam, pts, segs = b["det"], b["cam"], b["pts"], b["segs"]
    shape, seg_arr, K3 = b["gray"].shape, np.asarray(b["segs"].endpoints), np.asarray(b["K"], float)
    return [
        Spec("VPTracker", T.VPTracker, [("image_shape", shape)], dict(mode="default", camera=None, dt=1 / 30, x0=None, measurement="lines")),
        Spec("VPTracker.step", lambda measurement, **k: T.VPTracker(shape, camera=cam).step(measurement, **k), [("measurement", det)], dict(dt=1 / 30, yaw_rate=0.0, pitch_rate=0.0)),
        Spec("VPTracker.step[thesis]", lambda measurement, **k: T.VPTracker(shape, mode="thesis").step(measurement, **k), [("measurement", det)], dict(dt=1 / 30)),
        Spec("VPTracker.update", lambda measurement: T.VPTracker(shape, x0=(100.0, 50.0)).update(measurement), [("measurement", det)], {}),
        Spec("VPTracker.predict", lambda dt, yaw_rate, **k: T.VPTracker(shape, camera=cam, x0=(100.0, 50.0)).predict(dt, yaw_rate, **k), [("dt", 0.03), ("yaw_rate", 0.1)], dict(pitch_rate=0.0)),
        Spec("wrap_half_pi", T.wrap_half_pi, [("angle", 2.0)], {}, finite_arrays=True),
        Spec("corridor_pose", G.corridor_pose, [("detection", det), ("camera", cam)], dict(width=1.5, vp=None, vp_cov=None, roll=0.0, altitude=1.0, altitude_std=0.05)),
        Spec("rotation_from_vp", G.rotation_from_vp, [("vp", det.vp), ("K", K3)], dict(roll=0.0), finite_arrays=True),
        Spec("undistort_points", G.undistort_points, [("points", pts[:20].astype(float)), ("K", K3), ("dist", np.array([0.1, 0.01, 0, 0]))], {}, finite_arrays=True),
        Spec("undistort_segments", G.undistort_segments, [("segments", seg_arr), ("camera", cam)], {}, finite_arrays=True),
        Spec("calibrate_vp_offset", G.calibrate_vp_offset, [("vp_x", np.array([90.0, 100.0, 110.0, 120.0])), ("offsets", np.array([-0.3, -0.1, 0.1, 0.3]))], {}),
        Spec("classify_boundaries", lambda segments, lengths, vp, K, R, **k: G.classify_boundaries(segments, lengths, vp, K, R, **k),
             [("segments", seg_arr), ("lengths", np.asarray(segs.lengths)), ("vp", det.vp), ("K", K3), ("R", np.eye(3))], dict(vp_sigma=1.0, tol_deg=1.5)),
        Spec("Command", K.Command, [("roll", 0.0), ("pitch", 0.1), ("vz", 0.0), ("yaw_rate", 0.0), ("land", False)], {}),
        Spec("Limits", K.Limits, [("max_tilt", 0.21), ("max_vz", 0.7), ("max_yaw_rate", 1.75)], {}),
        Spec("ThesisController", K.ThesisController, [], dict(yaw_gain=0.02, pan_offset_deg=-0.5, forward=0.1, altitude_target_m=1.0, kp=0.05, kd=0.9, vz_limit=0.2, land_lines=10)),
        Spec("ThesisController.update", lambda **k: K.ThesisController().update(**k), [], dict(vp=det.vp, camera=cam, altitude_m=1.0, lines_seen=12, dt=0.03)),
        Spec("PositionController.update", lambda **k: K.PositionController().update(**k), [],
             dict(pose=G.corridor_pose(det, cam, width=1.5, altitude=1.0), velocity_body=np.array([0.3, 0.0, 0.0, 0.0]), altitude_m=1.0, dt=0.03)),
        Spec("LateralFusion.update", lambda **k: K.LateralFusion().update(**k), [], dict(vy=0.1, dt=0.03, y_vp=0.2, y_vp_std=0.1), finite_arrays=True),
        Spec("LinearModel", K.LinearModel, [("ka", (2.1, 2.1, 2.8, 8.75)), ("kb", (0.5, 0.5, 4.0, 5.0))], {}),
        Spec("LinearModel.step", lambda vv, u, dt: K.LinearModel().step(vv, u, dt), [("v", np.zeros(4)), ("u", np.array([0.1, 0, 0, 0])), ("dt", 0.03)], {}, finite_arrays=True),
        Spec("identify", K.identify, [("commands", np.random.default_rng(1).uniform(-1, 1, (200, 4))),
                                      ("velocities", np.cumsum(np.random.default_rng(2).normal(0, 0.01, (200, 4)), 0)), ("dt", 0.03)], {}),
        # camera helpers
        Spec("camera_matrix", C.camera_matrix, [("camera", cam)], {}, finite_arrays=True),
        Spec("line_through", C.line_through, [("p", np.array([1.0, 2.0])), ("q", np.array([5.0, 7.0]))], {}, finite_arrays=True),
        Spec("normalize_line", C.normalize_line, [("line", np.array([1.0, 2.0, 3.0]))], {}, finite_arrays=True),
        Spec("intersect_lines", C.intersect_lines, [("l1", np.array([1.0, 0.0, -5.0])), ("l2", np.array([0.0, 1.0, -3.0]))], {}, finite_arrays=True),
        Spec("dehomogenize", C.dehomogenize, [("h", np.array([2.0, 4.0, 2.0]))], {}),  # w = 0 gives inf: documented
        Spec("point_line_distance", C.point_line_distance, [("points", np.array([[1.0, 2.0], [3.0, 4.0]])), ("line", np.array([1.0, 0.0, -5.0]))], {}, finite_arrays=True),
        Spec("rotation_body_to_world", C.rotation_body_to_world, [("yaw", 0.1), ("pitch", 0.0), ("roll", 0.0)], {}, finite_arrays=True),
    ]


def _helper_specs(b: dict) -> list:
    import vpaccel as v
    from vpaccel import confidence as Q, datasets as D, draw as W, io as IO, sim as S
    from vpaccel.sim import flight as F

    img, det, cam, segs, cor = b["img"], b["det"], b["cam"], b["segs"], b["corridor"]
    pose = v.Pose(x=3.0, y=0.0, z=1.0)
    return [
        Spec("vp_quality", Q.vp_quality, [("vp", det.vp), ("lines", segs.lines), ("votes", segs.weights)], dict(work_scale=1.0, thesis=False)),
        Spec("confidence.features", Q.features, [("vp", det.vp), ("lines", segs.lines), ("votes", segs.weights)], dict(work_scale=1.0), finite_arrays=True),
        Spec("confidence.calibrate", Q.calibrate, [("detection", det)], dict(work_scale=1.0, thesis=None)),
        Spec("confidence.work_scale", Q.work_scale, [("preset", "default"), ("image_shape", img.shape)], {}),
        Spec("draw_detection", W.draw_detection, [("image", img), ("detection", det)], dict(truth_vp=(110.0, 50.0), time_s=1.0, ms=3.0, label="x", legend=True)),
        Spec("draw_legend", W.draw_legend, [("out", img.copy()), ("lines", ["a", "b"])], dict(avoid=None)),
        Spec("legend_lines", W.legend_lines, [("detection", det)], dict(time_s=1.0, ms=3.0, label="x")),
        Spec("line_endpoints", W.line_endpoints, [("line", np.array([1.0, 1.0, -100.0])), ("width", 200), ("height", 120)], {}),
        # io
        Spec("expand_sources", IO.expand_sources, [("items", [str(ROOT / "README.md")])], dict(stdin=None)),
        Spec("read_image", lambda path: IO.read_image(path), [("path", str(ROOT / "README.md"))], {}),
        Spec("iter_frames", lambda sources, **k: list(IO.iter_frames(sources, **k)), [("sources", [str(ROOT / "README.md")])], dict(timeout_s=1.0, max_frames=3)),
        Spec("FrameWriter.plan", lambda out, **k: IO.FrameWriter.plan(out, **k), [("out", str(Path(tempfile.gettempdir()) / "hostile-out.png"))], dict(force=True, single_image=True, fps=30.0)),
        Spec("FrameWriter.write[video]", lambda source, image, **k: _write_once("hostile-out.avi", source, image, **k),
             [("source", "src"), ("image", img)], dict(name="f", fps=10.0)),
        Spec("FrameWriter.write[folder]", lambda source, image, **k: _write_once("hostile-out-dir", source, image, **k),
             [("source", "src"), ("image", img)], dict(name="f", fps=None)),
        # sim
        Spec("Corridor", S.Corridor, [], dict(width=1.5, height=2.5, length=30.0, seed=0, textured=True, lights=True, doors=True)),
        Spec("corridor_preset", S.corridor_preset, [("name", "thesis")], {}),
        Spec("Effects", S.Effects, [], dict(exposure=1.0, gain=1.0, gamma=2.2, vignette=0.0, noise_sigma=0.0, defocus_sigma=0.0, motion_length=0.0)),
        Spec("render_frame", S.render_frame, [("corridor", cor), ("camera", v.Camera.from_hfov(64, 36, 92.0)), ("pose", pose)], dict(supersample=1, device="cpu", output="numpy")),
        Spec("Renderer", S.Renderer, [("camera", v.Camera.from_hfov(64, 36, 92.0))], dict(device="cpu", supersample=1)),
        Spec("ground_truth", S.ground_truth, [("corridor", cor), ("camera", cam), ("pose", pose)], dict(near=0.01)),
        Spec("forward_flight", lambda **k: list(S.forward_flight(**k)), [], dict(start=1.0, distance=0.5, speed=0.5, fps=10.0, z=1.0)),
        Spec("sideways_sweep", lambda **k: list(S.sideways_sweep(**k)), [], dict(x=3.0, z=1.0, n_frames=5)),
        Spec("exposure_schedule", S.exposure_schedule, [("n_frames", 20)], dict(seed=0, low=0.5, high=1.8, step_every=30.0), finite_arrays=True),
        Spec("gaussian_weights", S.gaussian_weights, [("sigma", 1.5)], {}, finite_arrays=True),
        Spec("jpeg_roundtrip", S.jpeg_roundtrip, [("image", img), ("quality", 80)], {}),
        Spec("write_video", lambda frames, path, fps: S.write_video(frames, path, fps), [("frames", [img, img]), ("path", str(Path(tempfile.gettempdir()) / "hostile.avi")), ("fps", 10.0)], {}),
        Spec("parse_resolution", F.parse_resolution, [("value", "256x144")], {}),
        Spec("FlightConfig", F.FlightConfig, [], dict(distance=1.0, speed=0.3, controller="default", resolution=(96, 54), latency_ms=60.0, seed=0, dynamics="linear")),
        Spec("LinearDrone", S.LinearDrone, [], dict(model=None, limits=None)),
        Spec("Sensors.model", lambda **k: S.Sensors().model(**k), [], dict(seed=0, fps=30.0, n_frames=100)),
        # datasets
        Spec("yud_images", D.yud_images, [("root", YUD)], dict(ids=None), accept=(FileNotFoundError,)),
        Spec("yud_camera", D.yud_camera, [("root", YUD)], {}, accept=(FileNotFoundError,)),
        Spec("angular_error_deg", D.angular_error_deg, [("vp", (300.0, 250.0)), ("direction", np.array([0.0, 0.0, 1.0])), ("K", np.array([[674.9, 0, 307.6], [0, 674.9, 251.5], [0, 0, 1]]))], {}, finite_arrays=True),
    ]


def _write_once(out: str, source: Any, image: Any, **kw) -> list:
    """A fresh FrameWriter (in the temporary folder) that writes one frame, then closes."""
    from vpaccel import io as IO

    w = IO.FrameWriter.plan(str(Path(tempfile.gettempdir()) / out), force=True, single_image=True)
    try:
        w.write(source, image, **kw)
    finally:
        written = w.close()
    return written


def _call_with(spec: Spec, name: str, value: Any) -> Callable[[], Any]:
    args = [value if n == name else good for n, good in spec.args]
    kwargs = {k: (value if k == name else good) for k, good in spec.kwargs.items()}
    return lambda: spec.fn(*args, **kwargs)


def run_api(quick: bool) -> None:
    base = _base_objects()
    for spec in _specs(base):
        t0 = time.perf_counter()
        good = answer("api", spec.entry, "documented arguments", _call_with(spec, "", None),
                      finite_arrays=spec.finite_arrays, check=spec.check, accept=spec.accept)
        if good is None and not OUTCOMES[spec.entry]["result"]:
            if spec.entry.startswith("yud_") and not Path(YUD).is_dir():
                continue  # no data set here (a clean clone): its documented FileNotFoundError, not a defect
            DEFECTS.append(("api", spec.entry, "documented arguments", "no result for the good call"))
        names = [n for n, _ in spec.args] + list(spec.kwargs)
        for name in spec.bend or names:
            good_value = dict(spec.args).get(name, spec.kwargs.get(name))
            pool = _variants(good_value)
            if quick:
                pool = pool[::3]
            for label, value in pool:
                answer("api", spec.entry, f"{name}={label}", _call_with(spec, name, value),
                       finite_arrays=spec.finite_arrays, check=spec.check, accept=spec.accept)
        print(f"  api {spec.entry:28s} {sum(OUTCOMES[spec.entry].values()):5d} inputs  {time.perf_counter() - t0:6.2f} s",
              file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- the command line


def _fixtures(d: Path) -> dict:
    """Good, empty, truncated, bit-flipped and mislabelled inputs in ``d``."""
    import cv2

    img = converging_frame((144, 256, 3), vp=(130.0, 60.0))
    cv2.imwrite(str(d / "good.png"), img)
    cv2.imwrite(str(d / "good.jpg"), img)
    for name, fourcc in (("good.avi", "MJPG"), ("good.mp4", "mp4v")):
        vw = cv2.VideoWriter(str(d / name), cv2.VideoWriter_fourcc(*fourcc), 10.0, (256, 144))
        for k in range(30):
            vw.write(np.roll(img, k, axis=1))
        vw.release()
    vw = cv2.VideoWriter(str(d / "long.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (256, 144))
    for k in range(600):
        vw.write(np.roll(img, k, axis=1))
    vw.release()
    for name in ("good.png", "good.jpg", "good.avi", "good.mp4"):
        data = (d / name).read_bytes()
        stem, suf = name.split(".")
        (d / f"half.{suf}").write_bytes(data[: len(data) // 2])
        (d / f"cut90.{suf}").write_bytes(data[: len(data) * 9 // 10])
        (d / f"empty.{suf}").write_bytes(b"")
        (d / f"text.{suf}").write_text("this is not an image\n")
        flipped = bytearray(data)  # bytes inside the coded data changed, the file's end intact
        rng = np.random.default_rng(7)
        for i in rng.integers(len(data) // 3, 2 * len(data) // 3, 12):
            flipped[i] ^= 0x5A
        (d / f"flipped.{suf}").write_bytes(bytes(flipped))
    (d / "emptydir").mkdir()
    (d / "textdir").mkdir()
    (d / "textdir" / "notes.jpg").write_text("text\n")
    (d / "mixed").mkdir()
    cv2.imwrite(str(d / "mixed" / "a.png"), img)
    (d / "mixed" / "b.jpg").write_bytes((d / "half.jpg").read_bytes())
    cv2.imwrite(str(d / "mixed" / "c.png"), img)
    (d / "locked.png").write_bytes((d / "good.png").read_bytes())
    os.chmod(d / "locked.png", 0)
    os.mkfifo(d / "fifo.jpg")
    os.symlink("loop2.png", d / "loop1.png")
    os.symlink("loop1.png", d / "loop2.png")
    os.symlink("/dev/zero", d / "zero.jpg")
    (d / "rodir").mkdir()
    os.chmod(d / "rodir", 0o555)
    return {"img": img}


def _vpaccel(args: list, *, cwd: Path, env: dict | None = None, user: str | None = None, timeout: float = 120,
             stdin: str | None = None) -> tuple[int, str, str]:
    cmd = [sys.executable, "-m", "vpaccel", *args]
    if user and os.geteuid() == 0:  # root reads and writes anything: be nobody (others already are)
        cmd = ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups", *cmd]
    e = dict(os.environ, **(env or {}))
    try:
        p = subprocess.run(cmd, cwd=cwd, env=e, capture_output=True, text=True, timeout=timeout, input=stdin)
    except subprocess.TimeoutExpired:
        return -9, "", f"hang: no exit in {timeout:g} s"
    return p.returncode, p.stdout, p.stderr


def _cli_verdict(rc: int, out: str, err: str, want: str) -> str | None:
    """Why a CLI answer is wrong, or None. ``want``: ok | error | damaged | any."""
    if "Traceback" in err or "Traceback" in out:
        last = [ln for ln in err.splitlines() if ln.strip()][-1:] or ["?"]
        return f"traceback: {last[0][:160]}"
    if rc == -9:
        return err
    errors = [ln for ln in err.splitlines() if "error" in ln.lower() and not ln.startswith("usage")]
    if want == "ok" and rc != 0:
        return f"exit {rc} for a good run: {(errors or err.splitlines() or ['(nothing on stderr)'])[-1][:160]}"
    if want == "error":
        if rc not in (1, 2):
            return f"exit {rc}, wanted 1 or 2 (stdout {out[-120:]!r})"
        if not errors:
            return f"exit {rc} without an error line (stderr {err[-160:]!r})"
    if want == "damaged":
        if rc != 1:
            return f"exit {rc} for damaged input, wanted 1 (stderr {err[-160:]!r})"
        rows = [json.loads(ln) for ln in out.splitlines() if ln.startswith("{")]
        frames = [r for r in rows if "damaged" in r and "frames" not in r]
        if frames and not any(r.get("damaged") for r in frames):
            return f"damaged input reported clean: {frames[:2]}"
        if not frames and "damaged" not in err + out:
            return "damaged input not named"
    return None


def _cli_cases(d: Path) -> list:
    """(entry, args, want, extra) for every command."""
    det, trk, fly, demo, bench = ["detect", "--json", "-q"], ["track", "--json", "-q"], ["fly", "-q"], ["demo", "-q"], ["bench", "-q"]
    cases = [("vpaccel", [], "error"), ("vpaccel", ["--help"], "ok"), ("vpaccel", ["--version"], "ok"),
             ("vpaccel", ["nonsense"], "error"), ("info", ["info"], "ok"), ("info", ["info", "--json"], "ok")]
    cases += [(c, [c, "--help"], "ok") for c in ("demo", "detect", "info", "bench", "track", "fly")]
    good = ["good.png", "good.jpg", "good.avi", "good.mp4", "mixed/a.png", "mixed/[ac].png", "emptydir/../good.png"]
    cases += [("detect", det + [g], "ok") for g in good]
    bad_in = ["missing.png", "emptydir", "nomatch*.png", "-", "/dev/video9", "loop1.png", "a" * 300 + ".png"]
    cases += [("detect", det + ["--timeout", "2", b], "error") for b in bad_in]
    cases += [("detect --out", det + ["--out", "nodir/sub/x.mp4", "--force", "good.png"], "ok")]
    for suf in ("png", "jpg", "avi", "mp4"):
        cases += [("detect", det + [f"{k}.{suf}"], "damaged") for k in ("half", "cut90", "empty", "text", "flipped")]
    cases += [("detect", det + ["--timeout", "2", b], "damaged") for b in ("textdir", "7", "tcp://127.0.0.1:9", "fifo.jpg",
                                                                        "zero.jpg")]
    cases += [("detect", det + ["mixed"], "damaged"), ("detect", det + ["--strict", "mixed"], "damaged"),
              ("detect", det + ["good.png", "half.jpg", "good.jpg"], "damaged")]
    cams = ["abc", "1,2", "nan,100,50", "0,100,50", "-5,100,50", "1e400,100,50", "inf,1,2", "", "1,,2",
            "100,50,30,20,10", "100,100,1e9,50", "100,100,nan,50", "1e-300,100,50", "100,-100,128,72"]
    cases += [("detect --camera", det + ["--camera", c, "good.png"], "error") for c in cams]
    cases += [("detect --camera", det + ["--camera", "200,128,72", "good.png"], "ok")]
    opts = [["--max-frames", "-1"], ["--max-frames", "abc"], ["--max-frames", "1e3"], ["--timeout", "-1"],
            ["--timeout", "nan"], ["--timeout", "0"], ["--device", "cuda"], ["--device", "cuda:7"], ["--device", "gpu9"],
            ["--device", ""], ["--preset", "bogus"], ["--backend", "bogus"], ["--out", "/proc/x.png"],
            ["--out", "x.xyz"], ["--out", "good.jpg"], ["--out", "/dev/null/x.png"]]
    cases += [("detect " + o[0], det + o + ["good.png"], "error") for o in opts]
    cases += [("detect --max-frames", det + ["--max-frames", "0", "good.png"], "any"),
              ("detect --out", det + ["--out", str(d / "outdir"), "--force", "good.png", "good.avi"], "ok"),
              ("detect --out", det + ["--out", str(d / "o.avi"), "--force", "good.avi"], "ok"),
              ("detect --device", det + ["--device", "cpu", "--backend", "warp", "good.png"], "ok"),
              ("detect -", det + ["-"], "ok", {"stdin": "good.png\nmixed/a.png\n"}),
              ("detect -", det + ["-"], "error", {"stdin": "good.png\nmissing.png\n\n"}),
              ("detect -", det + ["-"], "error", {"stdin": (d / "good.png").read_bytes().decode("latin-1")})]
    cases += [("demo", demo + o, "error") for o in (["--frames", "0"], ["--frames", "-1"], ["--frames", "abc"],
              ["--size", "0x0"], ["--size", "abc"], ["--size", "-5x5"], ["--size", "99999x99999"], ["--seed", "abc"],
              ["--out", "/proc/x.png"], ["--out", "x.xyz"], ["--device", "cuda:7"])]
    cases += [("demo", demo + ["--frames", "2", "--size", "96x54"], "ok"),
              ("demo", demo + ["--frames", "1", "--size", "1x1"], "any"),
              ("demo", demo + ["--frames", "2", "--size", "96x54", "--seed", "-1"], "any")]
    cases += [("track", trk + ["good.avi"], "ok"), ("track", trk + ["mixed"], "damaged"), ("track", trk + ["half.avi"], "damaged")]
    cases += [("track", trk + o + ["good.avi"], "error") for o in (
        ["--hfov", "0"], ["--hfov", "180"], ["--hfov", "nan"], ["--hfov", "-5"], ["--fps", "0"], ["--fps", "-1"],
        ["--fps", "nan"], ["--dist", "a,b"], ["--dist", "nan,0"], ["--width", "0"], ["--width", "-1"], ["--width", "nan"],
        ["--max-frames", "-1"], ["--camera", "0,1,1"], ["--out", "/proc/x.avi"], ["--out", "x.xyz"], ["--mode", "bogus"])]
    cases += [("track", trk + ["missing.avi"], "error"), ("track", trk + ["emptydir"], "error"), ("track", trk + ["7"], "error")]
    cases += [("fly", fly + ["--resolution", "64x36", "--distance", "0.3"] + o, "error") for o in (
        ["--distance", "-1"], ["--distance", "nan"], ["--speed", "0"], ["--speed", "-1"], ["--resolution", "0x0"],
        ["--resolution", "abc"], ["--latency-ms", "-1"], ["--supersample", "0"], ["--corridor", "bogus"],
        ["--end-gap", "nan"], ["--max-time", "0"], ["--max-time", "-1"], ["--out", "/proc/x"], ["--frame-ms", "nan"],
        ["--seed", "abc"])]
    cases += [("fly", fly + ["--resolution", "64x36", "--distance", "0.3", "--no-plots", "--out", str(d / "flyout")], "ok")]
    cases += [("bench", bench + o, "error") for o in (["--sizes", "0x0"], ["--sizes", "abc"], ["--backends", "bogus"],
              ["--time", "-1"], ["--time", "nan"], ["--stages", "bogus"], ["--out", "/proc/x.json"], ["--presets", "x"])]
    cases += [("bench", bench + ["--sizes", "256x144", "--backends", "opencv-1t", "--presets", "default", "--stages",
                                 "detect", "--time", "0.01"], "ok")]
    return cases


def run_cli(quick: bool) -> None:
    with tempfile.TemporaryDirectory(prefix="vpaccel-hostile-") as tmp:
        d = Path(tmp)
        _fixtures(d)
        cases = _cli_cases(d)
        if quick:
            cases = cases[::2]
        for case in cases:
            entry, args, want = case[:3]
            extra = case[3] if len(case) > 3 else {}
            rc, out, err = _vpaccel(args, cwd=d, stdin=extra.get("stdin"))
            why = _cli_verdict(rc, out, err, want)
            label = "cli " + entry.split()[0]
            if why:
                _defect("cli", label, " ".join(args), why)
            else:
                OUTCOMES[label][{"ok": "result", "any": "result", "error": "usage/input error", "damaged": "damaged named"}[want]] += 1
        _cli_special(d)


def _cli_special(d: Path) -> None:
    """Unreadable files (as nobody), SIGINT mid-run, a pipe closed early."""
    os.chmod(d, 0o755)
    rc, out, err = _vpaccel(["detect", "--json", "-q", "locked.png", "good.png"], cwd=d, user="65534")
    why = _cli_verdict(rc, out, err, "damaged")
    (_defect("cli", "cli detect", "unreadable file (as nobody)", why) if why else OUTCOMES["cli detect"].update(["damaged named"]))
    for args in (["detect", "--json", "long.avi"], ["track", "--json", "long.avi", "--out", "t.avi"],
                 ["detect", "--json", "long.avi", "--out", "d.mp4", "--force"]):
        _sigint(d, args, wait_line=True)
    for args in (["demo", "--frames", "400", "--size", "256x144"], ["fly", "--resolution", "256x144", "--distance", "25",
                                                                  "--no-plots"], ["bench", "--time", "2"]):
        _sigint(d, args, wait_line=False)
    # stdout closed early: no traceback, quiet end
    for args in (["detect", "--json", "long.avi"], ["detect", "good.png", "mixed", "good.avi"], ["info", "--json"],
                 ["track", "--json", "good.avi"], ["--help"]):
        p = subprocess.run(f"{sys.executable} -m vpaccel {' '.join(args)} | head -c 20 >/dev/null; echo ${{PIPESTATUS[0]}}",
                           shell=True, executable="/bin/bash", cwd=d, capture_output=True, text=True, timeout=120)
        rc = int(p.stdout.strip().splitlines()[-1])
        if "Traceback" in p.stderr or "Broken pipe" in p.stderr or rc not in (0, 1, 141):
            _defect("cli", "cli " + args[0], " ".join(args) + " | head", f"exit {rc}: {p.stderr.strip().splitlines()[-1:]}")
        else:
            OUTCOMES["cli " + args[0]]["closed pipe: quiet"] += 1


@contextlib.contextmanager
def _sigint_deliverable():
    """Children started inside get SIGINT with its default action, whatever this process got.

    A process inherits ignored signals and its signal mask. A job started with ``&`` by a
    shell without job control (a script, ``cmd | tee log &``) has SIGINT ignored, and so has
    every child it starts: Python then installs no KeyboardInterrupt handler, and the SIGINT
    the test sends is dropped (the run goes on to its end, exit 0, or past the timeout). The
    full run of 2026-12-15 20:27 met exactly that: all six SIGINT cases. Here SIGINT gets a
    handler for the moment of the fork (a handled signal is reset to its default by exec),
    and is unblocked.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)
    blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    if old == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if blocked:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])
    try:
        yield
    finally:
        if blocked:
            signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGINT])
        if old == signal.SIG_IGN:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _sigint(d: Path, args: list, *, wait_line: bool) -> None:
    """SIGINT in the middle of a run: exit 130, the lines so far flushed, no traceback."""
    with _sigint_deliverable():
        p = subprocess.Popen([sys.executable, "-m", "vpaccel", *args], cwd=d, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    first = p.stdout.readline() if wait_line else ""
    time.sleep(0.3 if wait_line else 4.0)
    ended_first = p.poll() is not None  # then exit 0 would be right: the harness was late
    p.send_signal(signal.SIGINT)
    try:
        rest, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        rest, err = p.communicate()
        err = "hang after SIGINT " + err
    lines = [ln for ln in (first + rest).splitlines() if ln.startswith("{")]
    bad = None
    summary = [json.loads(ln)["summary"] for ln in lines if ln.startswith('{"summary"')]
    if ended_first:
        bad = f"the run ended (exit {p.returncode}) before the SIGINT was sent: this case's input is too short"
    elif "Traceback" in err or "hang" in err:
        bad = f"traceback or hang after SIGINT: {err.splitlines()[-1:]}"
    elif p.returncode != 130:
        bad = f"exit {p.returncode} after SIGINT, wanted 130"
    elif wait_line and (not lines or any(json.loads(ln) is None for ln in lines)):
        bad = "no JSON lines flushed before SIGINT"
    elif args[0] == "detect" and (len(summary) != 1 or summary[0]["frames"] != len(lines) - 1):
        bad = f"no summary, or one that does not count the {len(lines) - 1} frames reported, after SIGINT: {summary}"
    elif "--out" in args:
        import cv2

        cap, n = cv2.VideoCapture(str(d / args[args.index("--out") + 1])), 0
        while cap.read()[0]:
            n += 1
        if n < len(lines) - 1:  # the writer closed: what was detected is in the video
            bad = f"--out holds {n} frames after SIGINT, {len(lines)} were detected"
    entry = "cli " + args[0]
    (_defect("cli", entry, "SIGINT mid-run: " + " ".join(args), bad) if bad else OUTCOMES[entry].update(["SIGINT: 130"]))


# ----------------------------------------------------------------------------- threads


def _same(a: Any, b: Any) -> bool:
    """Equal results: Detection-like objects field by field, arrays exactly."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
                   if f.name not in ("ms", "times", "timings", "profile"))
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    if hasattr(a, "__dict__") and not isinstance(a, type):
        return _same(vars(a), vars(b))
    return a == b


def threads_agree(fn: Callable[[Any], Any], items: list, *, n_threads: int = 4, rounds: int = 3,
                  timeout: float = 120.0) -> tuple[list, list, bool]:
    """``fn`` on every item from ``n_threads`` threads at once (each starting at its own
    item), each answer against one thread's (:func:`_same`). Returns the indices of the
    wrong answers, the errors raised (as text) and whether a thread hung past ``timeout``
    seconds. The serial run's own error propagates. (tests/test_hostile.py uses it too.)"""
    serial = [fn(x) for x in items]
    barrier = threading.Barrier(n_threads)
    wrong, errors = [], []

    def work(t: int) -> None:
        order = list(range(len(items)))[t % len(items):] + list(range(len(items)))[: t % len(items)]
        barrier.wait()
        for _ in range(rounds):
            for i in order:
                try:
                    got = fn(items[i])
                except Exception as exc:  # noqa: BLE001
                    errors.append(f"{type(exc).__name__}: {exc}{_where(exc)}")
                    continue
                if not _same(got, serial[i]):
                    wrong.append(i)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(n_threads)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout)
    return wrong, errors, any(th.is_alive() for th in threads)


def _threaded(entry: str, items: list, fn: Callable[[Any], Any], *, n_threads: int = 4, rounds: int = 3) -> None:
    """:func:`threads_agree`, its outcome recorded as defects of ``entry``."""
    try:
        wrong, errors, hung = threads_agree(fn, items, n_threads=n_threads, rounds=rounds)
    except Exception as exc:  # noqa: BLE001
        _defect("threads", entry, "serial run", f"{type(exc).__name__}: {exc}{_where(exc)}")
        return
    n = n_threads * rounds * len(items)
    if hung:
        _defect("threads", entry, f"{n_threads} threads", "hang: a thread did not finish in 120 s")
    if errors:
        _defect("threads", entry, f"{n_threads} threads", f"{len(errors)} of {n} calls raised: {errors[0]}")
    if wrong:
        _defect("threads", entry, f"{n_threads} threads", f"{len(wrong)} of {n} answers unlike the serial one")
    OUTCOMES[entry]["same as serial"] += n - len(wrong) - len(errors)


_FIRST_USE = """
import sys, threading, numpy as np
sys.path.insert(0, {bench!r})
import hostile_run as H, vpaccel
frames = [H.converging_frame((96, 160, 3), vp=(60.0 + 9 * k, 40.0), seed=k) for k in range(4)]
out = [None] * 4
def go(i):
    out[i] = vpaccel.detect(frames[i], backend="warp", device="cpu").vp
ts = [threading.Thread(target=go, args=(i,)) for i in range(4)]
[t.start() for t in ts]; [t.join() for t in ts]
ref = [vpaccel.detect(f, backend="warp", device="cpu").vp for f in frames]
print("same" if out == ref else f"different: {{out}} vs {{ref}}")
"""


def _first_use_from_threads() -> None:
    """Warp's first use (module load, kernels from the cache) from four threads at once, in a
    fresh process: the answers against one thread's."""
    entry = "threads first Warp use"
    # -X faulthandler: a crash (it was seen once, exit -11, on a loaded machine) names its frames
    code = _FIRST_USE.format(bench=str(Path(__file__).parent))
    p = subprocess.run([sys.executable, "-X", "faulthandler", "-c", code], capture_output=True, text=True, timeout=600)
    if p.returncode != 0 or p.stdout.strip() != "same":
        crash = re.split(r"\n(?=Thread 0x|Current thread 0x)", p.stderr)
        where = [c for c in crash if c.startswith("Current thread")][:1] or [p.stderr.strip().splitlines()[-1:]]
        _defect("threads", entry, "4 threads in a fresh process",
                f"exit {p.returncode}: {p.stdout.strip()[-200:]} {' / '.join(str(where[0]).splitlines()[:6])}")
    else:
        OUTCOMES[entry]["same as serial"] += 4


def _submit_orders(frames: list, dets: list) -> None:
    """One detector, frames submitted before earlier results are read, results read in
    reverse order and after other calls: each result is its own frame's."""
    import vpaccel as v

    entry = "Detector.submit orders"
    for backend, dev in (("reference", None), ("warp", "cpu")):
        if backend == "warp":  # (the device VP equals the host's to ~1e-13 px, not bit for bit)
            serial = v.Detector(frames[0].shape, backend=backend, device=dev)
            dets = [serial.detect(f) for f in frames]
        d = v.Detector(frames[0].shape, backend=backend, device=dev)
        pend = [d.submit(f) for f in frames[:3]]
        mid = d.detect(frames[3])
        got = [p.result() for p in reversed(pend)][::-1] + [mid, d.submit(frames[4]).result()]
        for i, g in enumerate(got):
            if _same(g.vp, dets[i].vp) and g.confidence == dets[i].confidence:
                OUTCOMES[entry]["same as serial"] += 1
            else:
                _defect("threads", entry, f"{backend}: frame {i}", f"vp {g.vp} for {dets[i].vp}")


def run_threads(quick: bool) -> None:
    import cv2
    import vpaccel as v
    from vpaccel import control as K, geometry as G, io as IO, sim as S, track as T

    _first_use_from_threads()
    frames = [converging_frame((96, 160, 3), vp=(60.0 + 9 * k, 40.0 + 3 * k), seed=k) for k in range(6)]
    cam = v.Camera.from_hfov(160, 96, 92.0)
    _threaded("threads detect[reference]", frames, lambda f: v.detect(f, backend="reference"))
    _threaded("threads detect[thesis, camera]", frames, lambda f: v.detect(f, backend="reference", preset="thesis",
                                                                          camera=(150.0, 80.0, 48.0)), rounds=2)
    _threaded("threads detect[rgb, gray, float]", [frames[0], frames[1][..., 0].copy(), frames[2] / 255.0],
              lambda f: v.detect(f, backend="reference", channel_order="rgb"), rounds=2)
    _threaded("threads detect[warp cpu]", frames[:3], lambda f: v.detect(f, backend="warp", device="cpu"), rounds=1)
    shapes = [converging_frame((40 + 8 * k, 64 + 8 * k, 3), seed=k) for k in range(10)]  # > the pool's 8 keys
    _threaded("threads detect[10 shapes]", shapes, lambda f: v.detect(f, backend="reference"), rounds=2)
    for backend, dev in (("reference", None), ("warp", "cpu")):
        shared = v.Detector(frames[0].shape, backend=backend, device=dev)
        fs = frames if backend == "reference" else frames[:3]
        r = 3 if backend == "reference" else 1
        _threaded(f"threads Detector.detect[{backend}]", fs, shared.detect, rounds=r)
        _threaded(f"threads Detector.run[{backend}]", fs, lambda f, d=shared: d._detection(d.run(f).data), rounds=r)
        _threaded(f"threads Detector.submit[{backend}]", fs, lambda f, d=shared: d.submit(f).result(), rounds=r)
        _threaded(f"threads Detector.detect_batch[{backend}]", [fs[:2], fs[1:3]], shared.detect_batch, rounds=r)
    dets = [v.detect(f) for f in frames]
    _submit_orders(frames, dets)

    def track(mode):
        def go(_):
            t = T.VPTracker((96, 160), mode=mode, camera=cam)
            return [t.step(d, dt=1 / 30, yaw_rate=0.01).vp for d in dets]
        return go

    for mode in ("default", "thesis"):
        _threaded(f"threads VPTracker[{mode}]", [0, 1], track(mode))
    _threaded("threads corridor_pose", dets, lambda d: G.corridor_pose(d, cam, width=1.5, altitude=1.0))
    _threaded("threads ThesisController", dets, lambda d: K.ThesisController().update(
        vp=d.vp, camera=cam, altitude_m=1.0, lines_seen=len(d.lines), dt=0.03))
    gray = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames[:3]]
    _threaded("threads imgproc[warp cpu]", gray, lambda g: v.thesis_edges(v.sobel(v.median_blur(g, 3, device="cpu"),
                                                                                  dx=0, dy=1, device="cpu"), device="cpu"), rounds=2)
    cor, small = S.corridor_preset("thesis"), v.Camera.from_hfov(64, 36, 92.0)
    poses = [v.Pose(x=2.0 + k, y=0.1 * k, z=1.0) for k in range(3)]
    _threaded("threads render_frame", poses, lambda p: S.render_frame(cor, small, p, supersample=1, device="cpu").image, rounds=1)
    rend = S.Renderer(small, device="cpu", supersample=1)
    _threaded("threads Renderer.render (shared)", poses, lambda p: rend.render(cor, p).image.copy(), rounds=2)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _fixtures(d)
        files = [str(d / n) for n in ("good.jpg", "half.jpg", "good.png", "half.png", "flipped.jpg", "cut90.jpg")]
        _threaded("threads read_image", files, lambda p: IO.read_image(p)[1] is None, rounds=4)
        _threaded("threads iter_frames", [[f] for f in files] + [[str(d / "half.avi")], [str(d / "good.avi")]],
                  lambda srcs: [fr.damaged is None for fr in IO.iter_frames(srcs)], rounds=2)


# ----------------------------------------------------------------------------- integrity


def _corruptions(data: bytes, rng) -> dict:
    L = len(data)
    noise = bytes(rng.integers(0, 256, 1024, dtype=np.uint8))
    return {"cut at 1/2": data[: L // 2], "cut at 9/10": data[: L * 9 // 10], "cut 2 bytes": data[:-2],
            "1 KB zeroed": data[: L // 2] + b"\0" * 1024 + data[L // 2 + 1024:],
            "1 KB noise": data[: L // 2] + noise + data[L // 2 + 1024:], "1 KB deleted": data[: L // 2] + data[L // 2 + 1024:],
            "1 KB repeated": data[: L // 2] + data[L // 2 - 1024:], "header byte flipped": data[:20] + bytes([data[20] ^ 0xFF]) + data[21:],
            "empty": b"", "text": b"not an image\n"}


def run_integrity(quick: bool) -> None:
    """Damaged image files: every decoded frame that differs from the clean decode must be
    marked damaged. Bit flips inside a JPEG's coded data are counted apart: JPEG has no
    checksum, so a flip that leaves valid Huffman codes decodes without a complaint."""
    import cv2
    from vpaccel import io as IO

    img = converging_frame((288, 512, 3), vp=(260.0, 120.0))
    rng = np.random.default_rng(11)
    with tempfile.TemporaryDirectory() as tmp:
        for ext in (".jpg", ".png"):
            ok, buf = cv2.imencode(ext, img)
            data, ref = buf.tobytes(), cv2.imdecode(buf, cv2.IMREAD_COLOR)
            for kind, bad in _corruptions(data, rng).items():
                path = Path(tmp) / f"x{ext}"
                path.write_bytes(bad)
                im, why = IO.read_image(path)
                entry = f"integrity {ext[1:]}"
                if why is None and (im is None or not np.array_equal(im, ref)):
                    _defect("integrity", entry, kind, "a damaged file decoded as clean")
                else:
                    OUTCOMES[entry]["damaged named"] += 1
            flips = {"named": 0, "clean, pixels differ": 0, "clean, pixels same": 0}
            for seed in range(60 if quick else 200):
                r = np.random.default_rng(seed)
                b = bytearray(data)
                for i in r.integers(len(data) // 4, len(data) - 10, int(r.integers(1, 4))):
                    b[i] ^= int(r.integers(1, 256))
                path = Path(tmp) / f"f{ext}"
                path.write_bytes(bytes(b))
                im, why = IO.read_image(path)
                flips["named" if why else "clean, pixels same" if im is not None and np.array_equal(im, ref)
                      else "clean, pixels differ"] += 1
            FLIPS[ext[1:]] = flips
        for name, fourcc in (("v.avi", "MJPG"), ("v.mp4", "mp4v")):
            FLIPS[name[2:]] = _video_flips(Path(tmp) / name, fourcc, img, 8 if quick else 20)


def _video_flips(path: Path, fourcc: str, img: np.ndarray, n: int) -> dict:
    """Videos with 3 random bytes changed: each frame that differs from the clean decode,
    named damaged or decoded clean ("clean, pixels differ": no complaint before it)."""
    import cv2
    from vpaccel import io as IO

    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10.0, (img.shape[1], img.shape[0]))
    for k in range(30):
        vw.write(np.roll(img, 5 * k, axis=1))
    vw.release()
    ref = [f.image for f in IO.iter_frames([str(path)])]
    data, out = path.read_bytes(), {"named": 0, "clean, pixels differ": 0, "clean, pixels same": 0}
    bad = path.with_name("f" + path.name)
    for seed in range(n):
        r = np.random.default_rng(seed)
        b = bytearray(data)
        for i in r.integers(len(data) // 10, len(data) - 100, 3):
            b[i] ^= int(r.integers(1, 256))
        bad.write_bytes(bytes(b))
        for f, g in zip(IO.iter_frames([str(bad)]), ref):
            if f.image is not None and not np.array_equal(f.image, g):
                out["named" if f.damaged else "clean, pixels differ"] += 1
    return out


FLIPS: dict = {}  # format -> outcomes of 1-3 random byte flips in the coded data (a known limit)


# ----------------------------------------------------------------------------- devices, environment


def run_device(quick: bool) -> None:
    import vpaccel as v
    from vpaccel import sim as S

    img = converging_frame((72, 128, 3))
    g = img[..., 0].copy()
    devices = [("None", None), ("'cpu'", "cpu"), ("'cuda'", "cuda"), ("'cuda:0'", "cuda:0"), ("'cuda:7'", "cuda:7"),
               ("'garbage'", "garbage"), ("''", ""), ("'CPU'", "CPU"), ("'cpu:0'", "cpu:0"), ("0", 0), ("-1", -1),
               ("1.5", 1.5), ("True", True), ("['cpu']", ["cpu"]), ("b'cpu'", b"cpu")]
    calls = {
        "device resolve_device": lambda dv: v.resolve_device(dv),
        "device detect": lambda dv: v.detect(img, device=dv),
        "device detect[warp]": lambda dv: v.detect(img, device=dv, backend="warp"),
        "device Detector": lambda dv: v.Detector(img.shape, device=dv, backend="warp").detect(img),
        "device median_blur": lambda dv: v.median_blur(g, 3, device=dv),
        "device compact_edges": lambda dv: v.compact_edges(g > 100, device=dv),
        "device render_frame": lambda dv: S.render_frame(S.corridor_preset("thesis"), v.Camera.from_hfov(32, 18, 92.0),
                                                         v.Pose(x=2.0), supersample=1, device=dv),
    }
    for entry, fn in calls.items():
        for label, dv in devices:
            answer("device", entry, f"device={label}", lambda fn=fn, dv=dv: fn(dv))
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _fixtures(d)
        for val in ("cuda", "cuda:7", "garbage", "cpu"):
            for args in (["info"], ["detect", "-q", "good.png"]):
                rc, out, err = _vpaccel(args, cwd=d, env={"VPACCEL_DEVICE": val})
                want = "ok" if val == "cpu" or args == ["info"] else "error"
                why = _cli_verdict(rc, out, err, want)
                entry = "device VPACCEL_DEVICE"
                (_defect("device", entry, f"VPACCEL_DEVICE={val} vpaccel {' '.join(args)}", why) if why
                 else OUTCOMES[entry].update(["result" if want == "ok" else "usage/input error"]))


def _cache_fallback_verdict(err: str, *, must_warn: bool) -> str | None:
    """An unwritable kernel cache: one ``vpaccel: warning:`` line naming the temporary
    folder used instead, and that folder gone once the process has ended."""
    said = [ln for ln in err.splitlines() if "kernel cache" in ln and "cannot be written" in ln]
    if not said:
        return "an unwritable kernel cache without a warning" if must_warn else None
    if len(said) != 1 or not said[0].startswith("vpaccel: warning: "):
        return f"the cache warning is not one `vpaccel: warning:` line: {said}"
    m = re.search(r"using '([^']+)'", said[0])
    if m is None or os.path.exists(m.group(1)):
        return f"the temporary kernel cache outlived its process: {m.group(1) if m else said[0]}"
    return None


def run_env(quick: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _fixtures(d)
        os.chmod(d, 0o755)
        (d / "afile").write_text("x")
        warp_run = ["detect", "-q", "--backend", "warp", "--device", "cpu", str(d / "good.png")]
        cases = [
            ("env VPACCEL_KERNEL_CACHE", warp_run, {"VPACCEL_KERNEL_CACHE": "/proc/vpaccel-cache"}, None, d, "ok"),
            ("env VPACCEL_KERNEL_CACHE", warp_run, {"VPACCEL_KERNEL_CACHE": str(d / "afile")}, None, d, "ok"),
            ("env VPACCEL_KERNEL_CACHE", warp_run, {"VPACCEL_KERNEL_CACHE": str(d / "rodir" / "c")}, "65534", d, "ok"),
            ("env VPACCEL_KERNEL_CACHE", warp_run, {"VPACCEL_KERNEL_CACHE": ""}, "65534", d, "ok"),
            ("env HOME", warp_run, {"HOME": "/nonexistent", "VPACCEL_KERNEL_CACHE": ""}, "65534", d, "ok"),
            ("env HOME", warp_run, {"HOME": "/root", "VPACCEL_KERNEL_CACHE": "", "XDG_CACHE_HOME": ""}, "65534", d, "ok"),
            ("env HOME", ["info"], {"HOME": "/nonexistent"}, "65534", d, "ok"),
            ("env read-only cwd", warp_run, {"VPACCEL_KERNEL_CACHE": ""}, "65534", d / "rodir", "ok"),
            ("env read-only cwd", ["detect", "-q", str(d / "good.png")], {}, "65534", d / "rodir", "ok"),
            ("env read-only cwd", ["demo", "-q", "--frames", "1", "--size", "96x54", "--out", "x.png"], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["fly", "-q", "--resolution", "64x36", "--distance", "0.3", "--out", "f"], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["detect", "-q", "--out", "o", str(d / "good.png")], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["detect", "-q", "--out", "x.png", str(d / "good.png")], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["detect", "-q", "--out", "x.mp4", str(d / "good.avi")], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["track", "-q", "--out", "x.avi", str(d / "good.avi")], {}, "65534", d / "rodir", "error"),
            ("env read-only cwd", ["bench", "-q", "--sizes", "256x144", "--backends", "opencv-1t", "--presets", "default",
                                   "--stages", "detect", "--time", "0.01", "--out", "b.json"], {}, "65534", d / "rodir", "error"),
        ]
        for k, (entry, args, env, user, cwd, want) in enumerate(cases):
            rc, out, err = _vpaccel(args, cwd=cwd, env=env, user=user)
            why = _cli_verdict(rc, out, err, want) or _cache_fallback_verdict(err, must_warn=k < 3)
            what = " ".join(f"{k}={v!r}" for k, v in env.items()) + (" as nobody " if user else " ") + "vpaccel " + " ".join(args)
            (_defect("env", entry, what, why) if why else OUTCOMES[entry].update(["result" if want == "ok" else "usage/input error"]))
        p = subprocess.run([sys.executable, "-c", "import vpaccel, sys; print('warp' in sys.modules)"], cwd=d / "rodir",
                           capture_output=True, text=True)
        if p.stdout.strip() != "False":
            _defect("env", "env import", "import vpaccel", f"imports Warp or fails: {p.stdout} {p.stderr[-200:]}")
        else:
            OUTCOMES["env import"]["result"] += 1


# ----------------------------------------------------------------------------- the report


SECTIONS: dict = {"api": run_api, "cli": run_cli, "threads": run_threads, "integrity": run_integrity,
                  "device": run_device, "env": run_env}


def table() -> str:
    kinds = ["result", "ValueError", "TypeError", "usage/input error", "damaged named", "same as serial", "other", "DEFECT"]
    rows = ["| entry point | inputs | " + " | ".join(kinds) + " |", "|---|---:|" + "---:|" * len(kinds)]
    for c in OUTCOMES.values():
        c["other"] = sum(n for k, n in c.items() if k not in kinds)
    for entry, c in OUTCOMES.items():
        rows.append(f"| `{entry}` | {sum(c[k] for k in kinds)} | " + " | ".join(str(c.get(k, 0)) for k in kinds) + " |")
    tot = Counter()
    for c in OUTCOMES.values():
        tot.update(c)
    rows.append(f"| **all {len(OUTCOMES)}** | {sum(tot[k] for k in kinds)} | " + " | ".join(str(tot.get(k, 0)) for k in kinds) + " |")
    return "\n".join(rows)


def _inputs() -> int:
    """Inputs answered so far, over every entry point (``other`` is the table's own sum)."""
    return sum(n for c in OUTCOMES.values() for k, n in c.items() if k != "other")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections: " + ",".join(SECTIONS))
    ap.add_argument("--quick", action="store_true", help="a third of the bent values per argument")
    ap.add_argument("--json", help="write the table and the defects to this JSON file")
    ap.add_argument("--max-defects", type=int, default=60, help="defects printed (all go to --json)")
    args = ap.parse_args(argv)
    os.environ.setdefault("VPACCEL_KERNEL_CACHE", str(Path(tempfile.gettempdir()) / "vpaccel-hostile-cache"))
    t0 = time.perf_counter()
    sections = {}
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        print("note: this run inherited SIGINT ignored (a background job); the SIGINT cases restore it for their "
              "children", file=sys.stderr, flush=True)
    for name in args.only.split(","):
        print(f"== {name}", file=sys.stderr, flush=True)
        before, n_def, t1 = _inputs(), len(DEFECTS), time.perf_counter()
        SECTIONS[name](args.quick)
        sections[name] = {"inputs": _inputs() - before, "defects": len(DEFECTS) - n_def,
                          "seconds": round(time.perf_counter() - t1, 1)}
    print(table())
    print("\n| section | inputs | defects | seconds |\n|---|---:|---:|---:|")
    for name, c in sections.items():
        print(f"| {name} | {c['inputs']} | {c['defects']} | {c['seconds']} |")
    print(f"\n{len(DEFECTS)} defects in {time.perf_counter() - t0:.0f} s"
          f" ({time.strftime('%Y-%m-%d %H:%M')}, `python bench/hostile_run.py {' '.join(argv or sys.argv[1:])}`)")
    for d in DEFECTS[: args.max_defects]:
        print(" - [%s] %s (%s): %s" % d)
    for fmt, c in FLIPS.items():
        if fmt in ("avi", "mp4"):
            print(f"byte flips: 3 random bytes changed in {fmt.upper()} videos: of the frames that differ, {c['named']} named "
                  f"damaged, {c['clean, pixels differ']} decoded clean (no decoder complaint since the last intra frame: a known limit)")
            continue
        n = sum(c.values())
        print(f"byte flips: 1-3 random bytes changed in a {fmt.upper()}'s coded data, {n} files: {c['named']} named damaged, "
              f"{c['clean, pixels differ']} decoded clean with changed pixels"
              + (" (a known limit: JPEG has no checksum)" if c["clean, pixels differ"] else " (its CRCs catch them)"))
    if args.json:
        Path(args.json).write_text(json.dumps({"outcomes": {k: dict(v) for k, v in OUTCOMES.items()},
                                               "defects": DEFECTS, "byte_flips": FLIPS, "sections": sections},
                                              indent=1))
    return 1 if DEFECTS else 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmarks of the pipeline: cases, timing, machine facts, thesis-style tables, eq. 5.1.

Shared by the pytest-benchmark suite in ``bench/``, its report script
(``bench/report.py``) and ``vpaccel bench``, so that all three time the same thing and
print the same tables.

A *case* is one (preset, size, backend, stage) combination: a stage of
:data:`vpaccel.stages.STAGES`, or ``"detect"`` for the whole ``Detector.detect``. Its
state is prepared outside the timed region by a full ``Detector.run`` on a rendered
corridor frame (which also compiles and warms up every kernel), the timed callable runs
the one stage on that state (and, on CUDA, synchronises the device inside the timing),
and its ``check()`` verifies the product afterwards.

Sizes are *working* sizes, the image the stages after resizing process, as in the
thesis's tables. The frame given to the detector is the working size divided by 0.9
(640x360 for 576x324: the thesis's camera frame and resolution factor ``r = 0.9``,
THESIS-NOTES.md sections 1 and 5), so "image resizing" always resizes.

Backends:

``opencv-1t``
    The OpenCV/numpy twins (``Stage.reference``) with ``cv2.setNumThreads(1)``: the
    thesis's baseline (one CPU thread).
``opencv-mt``
    The same with OpenCV's default thread count (all cores). The numpy parts (Hough
    voting, VP) are single-threaded in both.
``warp-cpu``
    The Warp kernels on Warp's CPU backend (one core per launch).
``warp-cuda``
    The Warp kernels on the first CUDA device, synchronised inside the timed region.

References
----------
The thesis's Table 7.1 (per stage at 576x324, CPU vs GPU), Table 4.1 (update rate by
resolution) and eq. 5.1 (safe corridor speed); THESIS-NOTES.md sections 4 and 5.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import math
import os
import platform
import subprocess
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

__all__ = [
    "BACKENDS",
    "BACKEND_LABELS",
    "DETECT",
    "INPUT_FACTOR",
    "SIZES",
    "THESIS_SIZE",
    "TABLE_4_1_SIZES",
    "THESIS_TABLE_7_1",
    "THESIS_TABLE_7_1_TOTAL",
    "THESIS_TABLE_4_1",
    "THESIS_SAFE_SPEED",
    "SAFE_SPEED_NOTE",
    "WARP_CPU_MAX_MPX",
    "Size",
    "Case",
    "Record",
    "Workbench",
    "available_backends",
    "case_names",
    "grid",
    "input_size",
    "parse_size",
    "bench_preset",
    "opencv_threads",
    "rounds_for",
    "measure",
    "run_cases",
    "machine_info",
    "safe_speed",
    "records_from_pytest_json",
    "stage_table",
    "rate_table",
    "safe_speed_table",
    "report_markdown",
]

# ============================================================================ sizes


@dataclass(frozen=True)
class Size:
    """A working size (width x height) and what it stands for."""

    width: int
    height: int
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.width}x{self.height}"

    @property
    def mpx(self) -> float:
        return self.width * self.height / 1e6


#: The thesis's Table 7.1 size (640x360 camera frames resized by r = 0.9).
THESIS_SIZE = "576x324"

#: Table 4.1's resolutions (Mpx) at 16:9, widths rounded to multiples of 16.
TABLE_4_1_SIZES: dict[float, str] = {
    0.8: "1200x675", 0.4: "848x477", 0.2: "592x333", 0.1: "416x234", 0.05: "304x171", 0.025: "208x117",
}

SIZES: dict[str, Size] = {
    "576x324": Size(576, 324, "Table 7.1"),
    **{lab: Size(*map(int, lab.split("x")), f"{mpx} Mpx (Table 4.1)") for mpx, lab in TABLE_4_1_SIZES.items()},
    "1920x1080": Size(1920, 1080, "1080p"),
    "3840x2160": Size(3840, 2160, "4K"),
}

#: Working size / input size: the thesis's resolution factor (640x360 -> 576x324).
INPUT_FACTOR = 0.9

#: Warp's CPU backend runs each launch on one core: the full grid times it only up to
#: this many working megapixels (576x324 and Table 4.1's 0.4 Mpx and below).
WARP_CPU_MAX_MPX = 0.45


#: The largest side :func:`parse_size` takes (the CLI's ``--size`` takes the same).
MAX_SIDE = 8192


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)``; ValueError naming the argument otherwise."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"`size` must be WxH, e.g. 576x324; got {text!r}") from None
    if w < 16 or h < 16:
        raise ValueError(f"`size` must be at least 16x16; got {text!r}")
    if w > MAX_SIDE or h > MAX_SIDE:  # refused before a case allocates 37 GB and fails in Warp
        raise ValueError(f"`size` sides must be at most {MAX_SIDE} (4K is 3840x2160); got {text!r}")
    return w, h


def _size(label: str) -> Size:
    if label in SIZES:
        return SIZES[label]
    w, h = parse_size(label)
    return Size(w, h)


def input_size(width: int, height: int) -> tuple[int, int]:
    """The frame size (W, H) given to the detector for a working size (``/ INPUT_FACTOR``)."""
    from ._checks import check_int

    width, height = check_int(width, "width", lo=1, hi=MAX_SIDE), check_int(height, "height", lo=1, hi=MAX_SIDE)
    return int(round(width / INPUT_FACTOR)), int(round(height / INPUT_FACTOR))


# ============================================================================ backends and grid

BACKENDS = ("opencv-1t", "opencv-mt", "warp-cpu", "warp-cuda")
BACKEND_LABELS = {
    "opencv-1t": "OpenCV, 1 thread",
    "opencv-mt": "OpenCV, all threads",
    "warp-cpu": "Warp CPU",
    "warp-cuda": "Warp CUDA",
}
#: The whole ``Detector.detect`` (frame upload, every stage, results to the host).
DETECT = "detect"


def _stage_names() -> list[str]:
    from .stages import STAGES

    return [s.name for s in STAGES]


def case_names() -> list[str]:
    """Every stage name of :data:`vpaccel.stages.STAGES`, then ``"detect"``."""
    return _stage_names() + [DETECT]


def available_backends() -> list[str]:
    """The backends this machine can run (``warp-cuda`` only where CUDA is present)."""
    from .devices import cuda_devices

    return [b for b in BACKENDS if b != "warp-cuda" or cuda_devices()]


def grid(sizes: Iterable[str], backends: Iterable[str], presets: Iterable[str], stages: Iterable[str] | None = None,
         *, warp_cpu_max_mpx: float | None = WARP_CPU_MAX_MPX) -> list[tuple[str, str, str, str]]:
    """The (preset, size, backend, stage) cases, Warp CPU dropped above ``warp_cpu_max_mpx``."""
    from ._checks import check_member
    from .stages import PRESETS

    stages = list(case_names() if stages is None else stages)
    backends, presets = list(backends), list(presets)
    for b in backends:
        check_member(b, "backends", BACKENDS)
    for p in presets:
        check_member(p, "presets", tuple(PRESETS))
    for st in stages:
        check_member(st, "stages", case_names())
    out = []
    for preset in presets:
        for size in sizes:
            mpx = _size(size).mpx
            for backend in backends:
                if backend == "warp-cpu" and warp_cpu_max_mpx is not None and mpx > warp_cpu_max_mpx:
                    continue
                for st in stages:
                    out.append((preset, size, backend, st))
    return out


def bench_preset(preset: Any, width: int):
    """``preset`` (a name or Preset) working at ``width`` (the frame is shrunk to it)."""
    from .stages import PRESETS, Preset

    from ._checks import check_choice, check_int

    p = PRESETS[check_choice(preset, "preset", tuple(PRESETS))] if isinstance(preset, str) else preset
    width = check_int(width, "width", lo=16, hi=MAX_SIDE)
    if not isinstance(p, Preset):
        raise TypeError(f"`preset` must be one of {tuple(PRESETS)} or a Preset; got {type(preset).__name__}")
    return dataclasses.replace(p, work_width=int(width), r=1.0)


@contextlib.contextmanager
def opencv_threads(n: int | None):
    """Run the block with ``cv2.setNumThreads(n)`` (None: leave as is); restore after."""
    import cv2

    if n is None:
        yield
        return
    old = cv2.getNumThreads()
    cv2.setNumThreads(int(n))
    try:
        yield
    finally:
        cv2.setNumThreads(old)


def _default_threads() -> int:
    import cv2

    return int(cv2.getNumThreads())


_ALL_THREADS = None  # OpenCV's default thread count, read once before anyone changes it


def _all_threads() -> int:
    global _ALL_THREADS
    if _ALL_THREADS is None:
        _ALL_THREADS = _default_threads()
    return _ALL_THREADS


# ============================================================================ cases


@dataclass
class Case:
    """One benchmark: ``fn()`` is the timed call, ``check()`` verifies its product after.

    ``threads`` is the OpenCV thread count to run both under (None for Warp); ``info`` goes
    into pytest-benchmark's ``extra_info`` and the records.
    """

    preset: str
    size: str
    backend: str
    stage: str
    fn: Callable[[], Any]
    check: Callable[[], None]
    threads: int | None = None
    info: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.preset} {self.size} {self.backend} {self.stage}"

    def context(self):
        return opencv_threads(self.threads)


def _host(x: Any) -> Any:
    return x.numpy() if hasattr(x, "numpy") and not isinstance(x, np.ndarray) else x


def _supersample(w: int, h: int) -> int:
    """Renderer supersampling: 3 (as the tests) up to 0.5 Mpx, 2 up to 2.5 Mpx, then 1."""
    mpx = w * h / 1e6
    return 3 if mpx <= 0.5 else 2 if mpx <= 2.5 else 1


#: The benchmark view: off the centre line, low and turned a little, so the VP is not the
#: image centre; the thesis preset's VP rule finds it within 3 % of the width from 576x324 up.
_POSE = dict(x=3.0, y=-0.1, z=1.2, yaw=-0.03, pitch=0.0, roll=0.0)


def _expects_vp(preset: str, work_w: int) -> bool:
    """The thesis preset's 250-vote threshold finds few or no lines below 576 px wide."""
    return preset != "thesis" or work_w >= 576


def _vp_tolerance(preset: str, input_w: int, work_w: int) -> float:
    """How far (input pixels) the VP may be from the truth for the check to pass: 3 % of
    the width for the default preset; 5 % for the thesis's median-of-intersections rule
    (25 % below 576 px, where it sees two or three lines)."""
    if preset != "thesis":
        return 0.03 * input_w
    return (0.05 if work_w >= 576 else 0.25) * input_w


class Workbench:
    """Frames, detectors and prepared states for benchmark cases, made once and cached.

    Parameters
    ----------
    render_device : None or str
        Where frames are rendered (default: CUDA if present, else the CPU).
    seed : int
        Corridor seed.
    """

    def __init__(self, *, render_device: Any = None, seed: int = 0):
        self.render_device = render_device
        self.seed = seed
        self._frames: dict = {}
        self._dets: dict = {}
        self._states: dict = {}
        _all_threads()

    # -- ingredients ------------------------------------------------------------------

    def frame(self, size: str):
        """The rendered corridor frame (input size) for a working size; cached."""
        if size not in self._frames:
            from .camera import Camera, Pose
            from .devices import default_device
            from .sim import Corridor, render_frame

            s = _size(size)
            w, h = input_size(s.width, s.height)
            dev = self.render_device or default_device()
            self._frames[size] = render_frame(Corridor(seed=self.seed), Camera.ardrone2(w, h), Pose(**_POSE),
                                              device=dev, supersample=_supersample(w, h))
        return self._frames[size]

    def detector(self, preset: str, size: str, backend: str):
        key = (preset, size, "reference" if backend.startswith("opencv") else backend)
        if key not in self._dets:
            from .detector import Detector

            fr = self.frame(size)
            p = bench_preset(preset, _size(size).width)
            if key[2] == "reference":
                det = Detector(fr.image.shape, preset=p, backend="reference", camera=fr.truth.K)
            else:
                dev = "cpu" if backend == "warp-cpu" else "cuda"
                det = Detector(fr.image.shape, device=dev, preset=p, backend="warp", camera=fr.truth.K)
            self._dets[key] = det
        return self._dets[key]

    def state(self, preset: str, size: str, backend: str):
        """A state after every stage (compiles and warms up every kernel on the way)."""
        key = (preset, size, "reference" if backend.startswith("opencv") else backend)
        if key not in self._states:
            det = self.detector(preset, size, backend)
            with opencv_threads(_all_threads() if key[2] == "reference" else None):
                st = det.run(self.frame(size).image)
                if det.device is not None:
                    from .devices import init

                    init().synchronize_device(det.device)
            self._states[key] = st
        return self._states[key]

    # -- cases ------------------------------------------------------------------------

    def case(self, preset: str, size: str, backend: str, stage: str) -> Case:
        """The :class:`Case` of one (preset, size, backend, stage); ``stage`` may be "detect"."""
        from ._checks import check_member

        check_member(backend, "backend", BACKENDS)
        check_member(stage, "stage", case_names())
        if backend == "warp-cuda" and "warp-cuda" not in available_backends():
            raise ValueError("`backend`='warp-cuda' needs a CUDA device; none is present")
        det = self.detector(preset, size, backend)
        st = self.state(preset, size, backend)
        fr = self.frame(size)
        ref = backend.startswith("opencv")
        threads = (1 if backend == "opencv-1t" else _all_threads()) if ref else None
        other_threads = (_all_threads() if backend == "opencv-1t" else 1) if ref else None
        sync = _syncer(det)
        s = _size(size)
        info = {
            "preset": preset, "size": size, "stage": stage, "backend": backend,
            "backend_label": BACKEND_LABELS[backend],
            "work": [det.work_shape[1], det.work_shape[0]], "input": [fr.image.shape[1], fr.image.shape[0]],
            "mpx": round(s.mpx, 4), "opencv_threads": threads,
            "device": "cpu" if det.device is None else det.device.alias,
        }
        if stage == DETECT:
            image = fr.image
            if hasattr(image, "numpy") and not isinstance(image, np.ndarray):
                image = image.numpy()

            def fn():
                out = det.detect(image)
                sync()
                return out

            holder: dict = {}

            def timed():
                holder["det"] = fn()

            def check():
                d = holder.get("det") or fn()
                ref_vp = self.state(preset, size, "opencv-1t").data["vp"].vp
                _check_vp(d.vp, fr, preset, det.work_shape[1], f"{preset} {size} {backend} detect")
                if not ref:
                    assert (d.vp is None) == (ref_vp is None), f"{backend} detect VP {d.vp}, the reference's {ref_vp}"
                if not ref and ref_vp is not None and d.vp is not None:
                    err = math.hypot(d.vp[0] - ref_vp[0], d.vp[1] - ref_vp[1])
                    assert err < 0.5, f"{backend} detect VP {d.vp} is {err:.3f} px from the reference's {ref_vp}"

            return Case(preset, size, backend, stage, timed, check, threads, info)

        from .stages import STAGE_OUTPUTS, stage as get_stage

        stg = get_stage(stage)
        impl = stg.reference if ref else stg.warp

        def fn():
            impl(st)
            sync()

        def check():
            label = f"{preset} {size} {backend} {stage}"
            # The same stage by the reference, on host copies of this state's inputs (for the
            # OpenCV backends: at the other thread count, so that 1 and N threads must agree).
            twin = _host_copy(st)
            with opencv_threads(other_threads):
                stg.reference(twin)
            for key in STAGE_OUTPUTS[stage]:
                _compare(key, st.data[key], twin.data[key], label)
            _sanity(stage, st, fr, preset, det.work_shape, label)

        return Case(preset, size, backend, stage, fn, check, threads, info)


def _syncer(det) -> Callable[[], None]:
    if det.device is not None and det.device.is_cuda:
        from .devices import init

        wp = init()
        dev = det.device
        return lambda: wp.synchronize_device(dev)
    return lambda: None


def _host_copy(st):
    from .stages import State

    data = {k: _host(v) for k, v in st.data.items() if k != "_timings"}
    data = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in data.items()}
    frame = _host(st.frame)
    return State(st.preset, frame, st.work_shape, camera=st.camera, device=None, buffers=None, data=data)


def _compare(key: str, got: Any, want: Any, label: str) -> None:
    """The stage's product against the reference on the same inputs.

    Tolerances catch wrong results without failing a benchmark on one rounding difference;
    ``tests/`` asserts the exact agreement.
    """
    if key == "lines":
        n, m = len(got.lines), len(want.lines)
        assert abs(n - m) <= max(1, m // 20), f"{label}: {n} lines, the reference {m}"
        if m:
            if n == 0:
                raise AssertionError(f"{label}: no lines, the reference {m}")
            a, b = np.asarray(got.lines, np.float64), np.asarray(want.lines, np.float64)
            # every reference line has a twin: normals within 0.5 degree, offsets within 1 px
            cosang = np.abs(b[:, :2] @ a[:, :2].T)
            same_dir = cosang > math.cos(math.radians(0.5))
            sign = np.sign(b[:, :2] @ a[:, :2].T)
            dc = np.abs(b[:, 2:3] - sign * a[:, 2][None, :])
            matched = (same_dir & (dc < 1.0)).any(axis=1)
            assert matched.mean() >= 0.9, f"{label}: {int((~matched).sum())} of {m} reference lines unmatched"
        return
    if key == "vp":
        assert (got.vp is None) == (want.vp is None), f"{label}: VP {got.vp} vs reference {want.vp}"
        if got.vp is not None:
            err = math.hypot(got.vp[0] - want.vp[0], got.vp[1] - want.vp[1])
            assert err < 0.5, f"{label}: VP {got.vp} is {err:.3f} px from the reference's {want.vp}"
        return
    a, b = np.asarray(_host(got)), np.asarray(_host(want))
    assert a.shape == b.shape, f"{label}: {key} has shape {a.shape}, the reference {b.shape}"
    assert a.dtype == b.dtype, f"{label}: {key} has dtype {a.dtype}, the reference {b.dtype}"
    if a.dtype == np.uint8:
        diff = np.abs(a.astype(np.int16) - b.astype(np.int16))
        frac = float((diff > 0).mean()) if diff.size else 0.0
        if key == "edges":
            assert frac <= 1e-3, f"{label}: {key} differs from the reference at {frac:.2%} of the pixels"
        else:
            assert diff.max(initial=0) <= 1 and frac <= 1e-3, (
                f"{label}: {key} differs from the reference by up to {diff.max(initial=0)} at {frac:.2%} of the pixels")
    else:
        scale = float(np.abs(b).max(initial=0.0)) or 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-4 * scale, err_msg=f"{label}: {key}")


def _check_vp(vp, fr, preset: str, work_w: int, label: str) -> None:
    truth = np.asarray(fr.truth.vp, np.float64)
    w = fr.image.shape[1]
    if vp is None:
        assert not _expects_vp(preset, work_w), f"{label}: no VP found (truth {truth})"
        return
    err = float(np.hypot(*(np.asarray(vp) - truth)))
    tol = _vp_tolerance(preset, w, work_w)
    assert err <= tol, f"{label}: VP {vp} is {err:.1f} px from the truth {tuple(truth)} (tolerance {tol:.1f})"


def _sanity(stage: str, st, fr, preset: str, work_shape: tuple, label: str) -> None:
    """Plausibility of a stage's product on a rendered corridor (never zeros or noise)."""
    d = st.data
    if stage == "image resizing":
        g = np.asarray(_host(d["gray"]))
        assert g.shape == tuple(work_shape), f"{label}: gray shape {g.shape}, expected {work_shape}"
        assert g.std() > 5, f"{label}: the gray frame is flat (std {g.std():.2f})"
    elif stage == "noise removal":
        g = np.asarray(_host(d["denoised"]))
        assert g.shape == tuple(work_shape) and g.std() > 2, f"{label}: denoised frame is flat or misshapen"
        if st.preset.median_ksize or st.preset.gauss_ksize > 1:
            assert not np.array_equal(g, _host(d["gray"])), f"{label}: noise removal changed nothing"
    elif stage == "image gradients":
        for k in ("gx", "gy"):
            g = np.asarray(_host(d[k]))
            assert g.shape == tuple(work_shape) and np.abs(g).max() > 10, f"{label}: {k} is flat or misshapen"
    elif stage == "thresholding":
        e = np.asarray(_host(d["edges"]))
        frac = float((e > 0).mean())
        assert 0.002 < frac < 0.5, f"{label}: {frac:.2%} of the pixels are edges"
    elif stage == "Hough detection":
        n = len(d["lines"].lines)
        if _expects_vp(preset, work_shape[1]):
            assert n >= 2, f"{label}: {n} lines found"
    elif stage == "vanishing point":
        _check_vp(d["vp"].vp, fr, preset, work_shape[1], label)


# ============================================================================ timing


def rounds_for(seconds_per_call: float, budget_s: float, *, min_rounds: int = 3, max_rounds: int = 1000) -> int:
    """Rounds that fill ``budget_s`` at ``seconds_per_call``, within [min_rounds, max_rounds]."""
    from ._checks import check_int, check_number

    seconds_per_call = check_number(seconds_per_call, "seconds_per_call", lo=0.0, hi=1e9)
    budget_s = check_number(budget_s, "budget_s", lo=0.0, hi=1e9)
    min_rounds = check_int(min_rounds, "min_rounds", lo=1, hi=10**9)
    max_rounds = check_int(max_rounds, "max_rounds", lo=min_rounds, hi=10**9)
    if seconds_per_call < 1e-12:  # (no time measured: as many rounds as allowed)
        return max_rounds
    return int(max(min_rounds, min(max_rounds, math.floor(budget_s / seconds_per_call + 1e-9))))


def _stats(times_s: Sequence[float]) -> dict:
    t = np.asarray(times_s, np.float64) * 1e3
    q1, q3 = np.percentile(t, [25, 75]) if len(t) > 1 else (t[0], t[0])
    return {"median_ms": float(np.median(t)), "iqr_ms": float(q3 - q1), "min_ms": float(t.min()),
            "max_ms": float(t.max()), "mean_ms": float(t.mean()),
            "stddev_ms": float(t.std(ddof=1)) if len(t) > 1 else 0.0, "rounds": int(len(t))}


def measure(case: Case, *, budget_s: float = 0.5, min_rounds: int | None = None, max_rounds: int = 200,
            check: bool = True) -> "Record":
    """Time ``case`` (one warm-up call, then rounds filling ``budget_s``), check, return a Record.

    ``min_rounds`` defaults to 5 for calls under 50 ms and 3 otherwise (as ``bench/``).
    """
    with case.context():
        t0 = time.perf_counter()
        case.fn()  # warm-up, outside the timing; also the estimate of one call
        est = time.perf_counter() - t0
        if min_rounds is None:
            min_rounds = 5 if est < 0.05 else 3
        times = []
        for _ in range(rounds_for(est, budget_s, min_rounds=min_rounds, max_rounds=max_rounds)):
            t0 = time.perf_counter()
            case.fn()
            times.append(time.perf_counter() - t0)
        if check:
            case.check()
    return Record(**_record_keys(case.info), **_stats(times))


def run_cases(cases: Iterable[tuple[str, str, str, str]], *, budget_s: float = 0.15,
              workbench: "Workbench | None" = None, budget_for: Callable[[tuple], float] | None = None,
              progress: Callable[[int, int, tuple, "Record | None", str | None], None] | None = None,
              ) -> tuple[list["Record"], list[tuple[tuple, str]]]:
    """Measure and check each (preset, size, backend, stage); return (records, failures).

    A failed check keeps the case out of the records and lists it in ``failures`` with its
    message; ``progress(i, n, key, record, error)`` is called after each case.
    """
    cases = list(cases)
    wb = workbench or Workbench()
    recs, fails = [], []
    for i, key in enumerate(cases, 1):
        rec, err = None, None
        try:
            rec = measure(wb.case(*key), budget_s=budget_for(key) if budget_for else budget_s)
            recs.append(rec)
        except AssertionError as e:
            err = str(e).splitlines()[0] if str(e) else "check failed"
            err = err.removeprefix(f"{' '.join(map(str, key))}: ")  # (the case goes with it, once)
            fails.append((key, err))
        if progress is not None:
            progress(i, len(cases), key, rec, err)
    return recs, fails


# ============================================================================ records


@dataclass
class Record:
    """One measured case (times in ms)."""

    preset: str
    size: str
    backend: str
    stage: str
    median_ms: float
    iqr_ms: float = 0.0
    min_ms: float = 0.0
    max_ms: float = 0.0
    mean_ms: float = 0.0
    stddev_ms: float = 0.0
    rounds: int = 0
    work: tuple | None = None
    opencv_threads: int | None = None

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["work"] = list(self.work) if self.work is not None else None
        return d


def _record_keys(info: dict) -> dict:
    return {"preset": info["preset"], "size": info["size"], "backend": info["backend"], "stage": info["stage"],
            "work": tuple(info["work"]) if info.get("work") else None, "opencv_threads": info.get("opencv_threads")}


def records_from_pytest_json(data: dict) -> tuple[list[Record], dict]:
    """pytest-benchmark's JSON -> (records, machine). Benchmarks without our extra_info are skipped."""
    if not isinstance(data, dict):
        raise TypeError(f"`data` must be pytest-benchmark's JSON as a dict; got {type(data).__name__}")
    recs = []
    machine = dict((data.get("machine_info") or {}).get("vpaccel") or {})
    for b in data.get("benchmarks", []):
        info = b.get("extra_info") or {}
        if not {"preset", "size", "backend", "stage"} <= set(info):
            continue
        s = b.get("stats") or {}
        if not s or "median" not in s:
            continue
        recs.append(Record(**_record_keys(info), median_ms=s["median"] * 1e3, iqr_ms=s.get("iqr", 0.0) * 1e3,
                           min_ms=s.get("min", 0.0) * 1e3, max_ms=s.get("max", 0.0) * 1e3,
                           mean_ms=s.get("mean", 0.0) * 1e3, stddev_ms=s.get("stddev", 0.0) * 1e3,
                           rounds=int(s.get("rounds", 0))))
        if not machine and isinstance(info.get("machine"), dict):
            machine = dict(info["machine"])
    if "datetime" in data and "date" not in machine:
        machine["date"] = data["datetime"]
    ci = data.get("commit_info") or {}
    if ci.get("id") and machine.get("commit") in (None, "unknown"):
        machine["commit"] = ci["id"][:12] + ("-dirty" if ci.get("dirty") else "")
    return recs, machine


# ============================================================================ machine


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    if platform.system() == "Darwin":
        try:
            return subprocess.run(["sysctl", "-n", "machdep.cpu.brand_string"], capture_output=True, text=True,
                                  timeout=5).stdout.strip() or platform.processor()
        except (OSError, subprocess.SubprocessError):
            pass
    return platform.processor() or platform.machine()


def _commit() -> str:
    env = os.environ.get("VPACCEL_COMMIT")
    if env:
        return env
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "-C", root, "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=5)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_info() -> dict:
    """Machine, CPU, GPU, library versions and commit (``$VPACCEL_COMMIT`` overrides git)."""
    import cv2

    from .devices import cuda_devices, init

    wp = init()
    gpus = []
    for alias in cuda_devices():
        d = wp.get_device(alias)
        gpus.append(f"{d.name} ({d.arch // 10}.{d.arch % 10}, {d.sm_count} SMs, {d.total_memory / 2**30:.0f} GiB)")
    driver = None
    try:
        from warp._src.context import runtime

        dv = getattr(runtime, "driver_version", None)
        driver = ".".join(map(str, dv)) if dv else None
    except Exception:  # an internal of Warp; the facts above do not depend on it
        driver = None
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:
        cpus = os.cpu_count() or 1
    from . import __version__

    return {
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "host": platform.node(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": cpus,
        "gpu": "; ".join(gpus) if gpus else "none",
        "cuda_driver": driver,
        "python": platform.python_version(),
        "vpaccel": __version__,
        "warp": wp.__version__,
        "opencv": cv2.__version__,
        "opencv_threads": _all_threads(),
        "numpy": np.__version__,
        "commit": _commit(),
    }


# ============================================================================ eq. 5.1


def safe_speed(t_image_s: float, t_link_s: float = 0.0, *, corridor_width: float = 1.50,
               drone_width: float = 0.55, error: float = 0.05, drift_deg_s: float = 20.0,
               cycles: float = 10.0) -> float:
    """The thesis's safe corridor speed, eq. 5.1, in m/s.

    ``v_max = (W_C / 2 - W_D / 2 - Y_M) / sin(omega * dT)``, ``dT = cycles * (t_image +
    t_link)``.

    Parameters
    ----------
    t_image_s : float
        Image-processing time per frame, seconds.
    t_link_s : float
        Radio link time per frame (the thesis's 50 ms Wi-Fi); 0 for on-board processing.
    corridor_width, drone_width, error : float
        ``W_C`` 1.50 m, ``W_D`` 0.55 m, ``Y_M`` 0.05 m (the thesis's numbers).
    drift_deg_s : float
        ``omega``, the maximum heading drift rate, 20 degrees per second.
    cycles : float
        The thesis's factor 10: the interval between control commands is ten frame periods.

    Returns
    -------
    float
        The margin in metres divided by ``sin(omega dT)``, as m/s (see Notes).

    Notes
    -----
    The thesis (chapter 5.3) computes, with ``dT = 10 (t_image + t_link)``:
    80 ms + 50 ms -> dT 1.3 s -> 0.97 m/s ("1 m/s"); 11.43 ms + 50 ms -> 0.6143 s ->
    2.00 m/s ("about 2 m/s"); 30.21 ms on board -> 0.3021 s (printed as 300.21 ms) ->
    4.04 m/s ("about 4 m/s"). This function reproduces those numbers.

    Units: the right-hand side is a length (margin over a sine). It is a speed when read
    as "flying at ``v`` with a heading error ``omega dT``, the sideways drift
    ``v sin(omega dT)`` over one second stays within the 0.425 m margin": the thesis's
    formula carries an implicit one-second horizon, kept here so that its results
    reproduce (and stated wherever the value is printed).

    References
    ----------
    The thesis, eq. 5.1 (THESIS-NOTES.md section 4).

    Examples
    --------
    >>> round(safe_speed(0.080, 0.050), 2), round(safe_speed(0.01143, 0.050), 2), round(safe_speed(0.03021), 2)
    (0.97, 2.0, 4.04)
    """
    from ._checks import check_number

    for name, v in (("t_image_s", t_image_s), ("t_link_s", t_link_s)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            raise ValueError(f"`{name}` must be a finite time >= 0 in seconds; got {v!r}")
    corridor_width = check_number(corridor_width, "corridor_width", lo=0.0, hi=1e3)
    drone_width = check_number(drone_width, "drone_width", lo=0.0, hi=1e3)
    error = check_number(error, "error", lo=0.0, hi=1e3)
    drift_deg_s = check_number(drift_deg_s, "drift_deg_s", lo=0.0, hi=1e6)
    cycles = check_number(cycles, "cycles", lo=0.0, hi=1e6)
    margin = corridor_width / 2 - drone_width / 2 - error
    if margin <= 0:
        raise ValueError(f"the lateral margin W_C/2 - W_D/2 - Y_M must be positive; got {margin:.3f} m")
    angle = math.radians(drift_deg_s) * cycles * (t_image_s + t_link_s)
    if angle <= 0:
        return math.inf
    return margin / math.sin(min(angle, math.pi / 2))


# ============================================================================ thesis numbers

#: Table 7.1 (576x324): stage -> (CPU ms, GPU ms, speed-up as printed). CPU: Intel i7
#: 1.73 GHz, one thread, Python/OpenCV; GPU: GeForce GTX 970M, CUDA.
THESIS_TABLE_7_1: dict[str, tuple[float, float, float]] = {
    "image resizing": (12.35, 1.58, 8),
    "noise removal": (9.66, 3.3, 9),
    "image gradients": (16.67, 5.6, 9),
    "thresholding": (15.54, 5.04, 3),
    "Hough detection": (64.21, 2.64, 25),
}
#: Table 7.1's totals as stated in the text (122 ms, 18 ms, 7x).
THESIS_TABLE_7_1_TOTAL = (122.0, 18.0, 7)

#: Table 4.1: Mpx -> (update rate Hz, error cm); one CPU core, Python.
THESIS_TABLE_4_1: dict[float, tuple[float, float]] = {
    0.8: (1.55, 4.01), 0.4: (4.33, 4.4), 0.2: (12.5, 5.21), 0.1: (18.87, 10.42), 0.05: (25.64, 26.72),
    0.025: (28.57, 77.5),
}

#: Chapter 5.3's inputs to eq. 5.1 and its quoted results: (what, t_image s, t_link s, m/s).
THESIS_SAFE_SPEED = (
    ("thesis: off-board CPU (2.5 GHz Ivy Bridge) + Wi-Fi", 0.080, 0.050, 1.0),
    ("thesis: off-board GPU (GTX 970M) + Wi-Fi", 0.01143, 0.050, 2.0),
    ("thesis: on-board GPU (Jetson TX2)", 0.03021, 0.0, 4.0),
)


# ============================================================================ tables


def _fmt_ms(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    if v >= 100:
        return f"{v:.0f}"
    if v >= 10:
        return f"{v:.1f}"
    if v >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def _fmt_x(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.0f}×" if v >= 10 else f"{v:.1f}×" if v >= 1 else f"{v:.2f}×"


def _fmt_hz(v: float | None) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.0f}" if v >= 100 else f"{v:.1f}" if v >= 10 else f"{v:.2f}"


def _index(records: Iterable[Record]) -> dict:
    return {(r.preset, r.size, r.backend, r.stage): r for r in records}


def _present(records: Sequence[Record], attr: str, order: Sequence[str] | None = None) -> list[str]:
    seen = []
    for r in records:
        v = getattr(r, attr)
        if v not in seen:
            seen.append(v)
    if order is not None:
        seen.sort(key=lambda v: order.index(v) if v in order else len(order))
    return seen


def _sizes_order(labels: Iterable[str]) -> list[str]:
    """Largest first, as the thesis's Table 4.1."""
    return sorted(labels, key=lambda s: -_size(s).mpx)


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _threads_label(backend: str, machine: dict) -> str:
    if backend == "opencv-mt" and machine.get("opencv_threads"):
        return f"OpenCV, {machine['opencv_threads']} threads"
    return BACKEND_LABELS.get(backend, backend)


def stage_table(records: Sequence[Record], preset: str, size: str, *, machine: dict | None = None,
                thesis: bool | None = None) -> str:
    """Table 7.1's layout for one preset and size: per stage, each backend's median ms, and
    in brackets its speed-up against OpenCV on one thread and on all threads.

    ``thesis`` (default: for the ``thesis`` preset at 576x324) adds the thesis's CPU, GPU and
    speed-up columns. Rows: the stages, their total, and the whole ``detect``.
    """
    machine = machine or {}
    if thesis is None:
        thesis = size == THESIS_SIZE and preset == "thesis"
    idx = _index(records)
    backends = [b for b in BACKENDS if any(k[0] == preset and k[1] == size and k[2] == b for k in idx)]
    stages = [s for s in case_names() if any(k[0] == preset and k[1] == size and k[3] == s for k in idx)]
    head = ["stage"]
    if thesis:
        head += ["thesis CPU (ms)", "thesis GPU (ms)", "thesis speed-up"]
    head += [f"{_threads_label(b, machine)} (ms)" for b in backends]
    lines = [_row(head), _row(["---"] + ["---:"] * (len(head) - 1))]

    def med(b, s):
        r = idx.get((preset, size, b, s))
        return None if r is None else r.median_ms

    def cell(b, v1, vm, v):
        if v is None:
            return "—"
        txt = _fmt_ms(v)
        ups = []
        if b != "opencv-1t" and v1 is not None:
            ups.append(_fmt_x(v1 / v))
        if b not in ("opencv-1t", "opencv-mt") and vm is not None:
            ups.append(_fmt_x(vm / v))
        return f"{txt} ({', '.join(ups)})" if ups else txt

    pipeline = [s for s in stages if s != DETECT]
    rows = [(s, {b: med(b, s) for b in backends}) for s in pipeline]
    if pipeline:
        totals = {}
        for b in backends:
            vals = [med(b, s) for s in pipeline]
            totals[b] = sum(vals) if all(v is not None for v in vals) else None
        rows.append(("total of the stages", totals))
    if DETECT in stages:
        rows.append(("whole `detect`", {b: med(b, DETECT) for b in backends}))
    for name, vals in rows:
        cells = [name]
        if thesis:
            if name in THESIS_TABLE_7_1:
                c, g, x = THESIS_TABLE_7_1[name]
                cells += [_fmt_ms(c), _fmt_ms(g), f"{x}×"]
            elif name == "total of the stages":
                c, g, x = THESIS_TABLE_7_1_TOTAL
                cells += [_fmt_ms(c), _fmt_ms(g), f"{x}×"]
            else:
                cells += ["—", "—", "—"]
        v1, vm = vals.get("opencv-1t"), vals.get("opencv-mt")
        cells += [cell(b, v1, vm, vals[b]) for b in backends]
        lines.append(_row(cells))
    return "\n".join(lines)


def rate_table(records: Sequence[Record], preset: str, *, machine: dict | None = None) -> str:
    """Table 4.1's layout: update rate (Hz, 1000 / median ``detect`` ms) by resolution, each
    backend, beside the thesis's rate (one CPU core, Python) where the resolution is its."""
    machine = machine or {}
    idx = _index(records)
    sizes = _sizes_order({k[1] for k in idx if k[0] == preset and k[3] == DETECT})
    backends = [b for b in BACKENDS if any(k[0] == preset and k[2] == b and k[3] == DETECT for k in idx)]
    mpx_of = {lab: mpx for mpx, lab in TABLE_4_1_SIZES.items()}
    head = ["Mpx", "working size", "thesis (Hz)"] + [f"{_threads_label(b, machine)} (Hz)" for b in backends]
    lines = [_row(head), _row(["---:", "---", "---:"] + ["---:"] * len(backends))]
    for s in sizes:
        mpx = mpx_of.get(s)
        cells = [f"{mpx}" if mpx is not None else f"{_size(s).mpx:.2f}", s,
                 _fmt_hz(THESIS_TABLE_4_1[mpx][0]) if mpx is not None else "—"]
        for b in backends:
            r = idx.get((preset, s, b, DETECT))
            cells.append("—" if r is None or r.median_ms <= 0 else _fmt_hz(1e3 / r.median_ms))
        lines.append(_row(cells))
    return "\n".join(lines)


def _safe_size(records: Sequence[Record], preset: str) -> str | None:
    """576x324 when measured, else the smallest size with a ``detect`` record."""
    sizes = {r.size for r in records if r.preset == preset and r.stage == DETECT}
    if not sizes:
        return None
    return THESIS_SIZE if THESIS_SIZE in sizes else min(sizes, key=lambda s: _size(s).mpx)


def safe_speed_table(records: Sequence[Record], presets: Sequence[str] | None = None, *,
                     machine: dict | None = None, link_s: float = 0.050) -> str:
    """Eq. 5.1 for each backend's median ``detect`` time (576x324, else the smallest size
    measured), with a ``link_s`` radio link and on board (no link), below the thesis's cases."""
    machine = machine or {}
    idx = _index(records)
    if presets is None:
        presets = _present(records, "preset", ["thesis", "default"])
    head = ["image processing", "frame (ms)", f"v_max, {link_s * 1e3:.0f} ms link (m/s)",
            "v_max, on board, no link (m/s)"]
    lines = [_row(head), _row(["---", "---:", "---:", "---:"])]
    for what, t_img, t_link, quoted in THESIS_SAFE_SPEED:
        v = f"{safe_speed(t_img, t_link):.2f} (quoted: {quoted:g})"
        lines.append(_row([what, _fmt_ms(t_img * 1e3), v if t_link else "—", "—" if t_link else v]))
    for preset in presets:
        size = _safe_size(records, preset)
        for b in BACKENDS:
            r = idx.get((preset, size, b, DETECT))
            if r is None:
                continue
            t = r.median_ms / 1e3
            lines.append(_row([f"vpaccel `{preset}` {size}, {_threads_label(b, machine)}", _fmt_ms(r.median_ms),
                               f"{safe_speed(t, link_s):.2f}", f"{safe_speed(t):.2f}"]))
    return "\n".join(lines)


#: Printed under every eq. 5.1 table.
SAFE_SPEED_NOTE = (
    "v_max = (W_C/2 - W_D/2 - Y_M) / sin(omega dT), dT = 10 (t_image + t_link); W_C 1.50 m, W_D 0.55 m, "
    "Y_M 0.05 m, omega 20 deg/s (thesis chapter 5.3): the speed whose sideways drift v sin(omega dT) over "
    "one second stays within the 0.425 m margin (the formula's implicit one-second horizon, kept so that the "
    "thesis's three results reproduce).")


def _machine_lines(machine: dict) -> list[str]:
    if not machine:
        return []
    m = machine
    gpu = m.get("gpu") or "none"
    if m.get("cuda_driver") and gpu != "none":
        gpu += f", driver {m['cuda_driver']}"
    return [
        f"- Date: {m.get('date', '?')}; commit `{m.get('commit', '?')}`",
        f"- CPU: {m.get('cpu', '?')} ({m.get('cpu_count', '?')} cores seen); GPU: {gpu}",
        f"- Warp {m.get('warp', '?')}, OpenCV {m.get('opencv', '?')} "
        f"({m.get('opencv_threads', '?')} threads by default), "
        f"numpy {m.get('numpy', '?')}, Python {m.get('python', '?')}; {m.get('platform', '?')}",
    ]


def report_markdown(records: Sequence[Record], machine: dict | None = None, *, title: str | None = None,
                    command: str | None = None, sizes: Iterable[str] | None = None, notes: Iterable[str] = (),
                    link_s: float = 0.050) -> str:
    """The thesis-style tables in Markdown: per stage at each size (Table 7.1's layout, the
    thesis's columns at 576x324), the update rate by resolution (Table 4.1's), and eq. 5.1.

    ``sizes`` limits the per-stage tables (default: every size measured).
    """
    machine = machine or {}
    out = [f"## {title}" if title else "## vpaccel benchmarks", ""]
    out += _machine_lines(machine)
    if command:
        out.append(f"- Command: `{command}`")
    out += [f"- {n}" for n in notes]
    out.append("")
    presets = _present(records, "preset", ["thesis", "default"])
    stage_sizes = [s for s in _present(records, "size") if sizes is None or s in set(sizes)]
    stage_sizes.sort(key=lambda s: (s != THESIS_SIZE, -_size(s).mpx))
    out += [
        "Medians of the timed rounds. In brackets: the speed-up against OpenCV on one thread "
        "(the thesis's baseline) and, for Warp, against OpenCV on all threads. The working size is the "
        "image the stages process; frames come in at working size / 0.9 (640x360 for 576x324, the thesis's "
        "r = 0.9), so image resizing always resizes. \"—\": not run (Warp's CPU backend, one core per "
        "launch, runs at small sizes only).",
        "",
    ]
    for preset in presets:
        for s in stage_sizes:
            if not any(r.preset == preset and r.size == s for r in records):
                continue
            tag = "Table 7.1 layout, " if s == THESIS_SIZE and preset == "thesis" else ""
            out += [f"### Per stage, preset `{preset}`, {s} ({tag}{_size(s).mpx:.3g} Mpx)", "",
                    stage_table(records, preset, s, machine=machine), ""]
    if any(r.stage == DETECT for r in records):
        for preset in presets:
            if any(r.preset == preset and r.stage == DETECT for r in records):
                out += [f"### Update rate by resolution, preset `{preset}` (Table 4.1 layout)", "",
                        rate_table(records, preset, machine=machine), ""]
        out += ["Update rate: 1000 / the median of the whole `detect` in ms. Thesis column: Table 4.1 (its "
                "pipeline, Python, one CPU core), at its six resolutions.", ""]
        out += ["### Safe corridor speed (eq. 5.1)", "",
                safe_speed_table(records, presets, machine=machine, link_s=link_s), "",
                SAFE_SPEED_NOTE, ""]
    if "thesis" in presets and any(r.size == THESIS_SIZE for r in records):
        out += ["Thesis columns: Table 7.1 (Intel i7 1.73 GHz, one thread, Python + OpenCV; GeForce GTX 970M), "
                "speed-ups as printed (its milliseconds give 7.8, 2.9, 3.0, 3.1, 24 and 6.8). Its stages ran "
                "`medianBlur`/`GaussianBlur`/`Sobel`/`HoughLinesP`; ours are the `thesis` preset's twins "
                "(numpy Hough accumulator) and Warp kernels.", ""]
    return "\n".join(out).rstrip() + "\n"

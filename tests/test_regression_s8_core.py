"""Regression tests for the hostile s8 report's defects D5, D6, D7, D10, D11, D12
(``/work/hostile-s8/REPORT.md``): each test names its defect and failed before the fix."""

from __future__ import annotations

import numpy as np
import pytest

import vpaccel
from vpaccel import devices


# ----------------------------------------------------------------------------- D6


class _CudaInterface:
    """A CuPy/Numba-like object: CUDA memory through ``__cuda_array_interface__``."""

    def __init__(self, cai):
        self.__cuda_array_interface__ = cai


class _DLPack:
    """A DLPack producer whose ``__dlpack_device__`` says what we want."""

    def __init__(self, dev, fail=None):
        self._a, self._dev, self._fail = np.zeros((32, 32), np.uint8), dev, fail

    def __dlpack__(self, **kw):
        if self._fail is not None:
            raise self._fail
        return self._a.__dlpack__(**kw)

    def __dlpack_device__(self):
        return self._dev


class _FakeTensor:
    """A class of module ``torch`` without torch.Tensor's attributes."""

    __module__ = "torch"
    device = "cpu"

    def numpy(self):
        return np.zeros((32, 32), np.uint8)


_CAI = {"shape": (32, 32), "typestr": "|u1", "data": (0, False), "version": 3}


@pytest.mark.parametrize("obj", [_CudaInterface(_CAI), _DLPack((2, 0))], ids=["cuda_array_interface", "dlpack"])
def test_regression_cuda_memory_without_cuda_is_a_device_error(monkeypatch, obj):
    """Hostile s8 D6: CUDA memory on a machine without CUDA raised RuntimeError (CAI) or
    IndexError (DLPack device 2) instead of DeviceError naming `image`."""
    monkeypatch.setattr(devices, "cuda_devices", lambda: [])
    with pytest.raises(vpaccel.DeviceError, match=r"`image` is CUDA memory .*CUDA is not available"):
        vpaccel.detect(obj, backend="reference")


@pytest.mark.parametrize("obj", [
    _CudaInterface({}), _CudaInterface(None), _DLPack(("x", 0)), _DLPack(None), _DLPack((99, 0)),
    _DLPack((1, 0), fail=RuntimeError("boom")), _FakeTensor()],
    ids=["cai-empty", "cai-none", "dl-str", "dl-none", "dl-type99", "dl-raises", "fake-torch"])
def test_regression_malformed_array_protocols_are_type_errors(obj):
    """Hostile s8 D6: malformed array-protocol objects (and a fake torch object) raised
    ValueError/TypeError without a name, RuntimeError or AttributeError; now a TypeError
    naming the argument."""
    with pytest.raises(TypeError, match=r"`image`"):
        vpaccel.detect(obj, backend="reference")
    with pytest.raises(TypeError, match=r"`frame`"):
        vpaccel.Detector((32, 32), backend="reference").detect(obj)


# ----------------------------------------------------------------------------- D10

# field -> (a value of a wrong type, a value of the right type out of range; None: no range)
_PRESET_BAD = {
    "name": (5, ""), "work_width": ("640", 4), "r": ("1", 5.0), "median_ksize": ("5", 4),
    "gauss_ksize": ("5", 33), "edges": (1, "canny"), "edge_threshold": ("60", 0.0), "thesis_level": ("10", 256),
    "hough": (None, "cartesian"), "slope_steps": (256.0, 0), "intercept_step": ("1", 1e9),
    "gate_deg": ("4", 91.0), "rho": ("1", 0.0), "theta": ("0.01", 4.0), "peak_threshold": (15.0, 0),
    "peak_radius": ("2", 33), "max_lines": ("48", 0), "refine": ("no", None), "segments": ("no", None),
    "seg_distance": ("1", float("nan")), "seg_angle_deg": ("6", 91.0), "seg_max_gap": ("3", -1.0),
    "seg_min_length": ("12", float("inf")), "seg_min_fill": ("0.3", 1.5), "seg_subpixel": ("no", None),
    "vp": (0, "median"),
}


def test_regression_every_preset_field_is_checked_when_made():
    """Hostile s8 D10: Preset fields were not all checked when made (``gauss_ksize='5'`` an
    unnamed TypeError, ``refine='no'`` taken as True, ``intercept_step=1e9`` refused only at
    the first frame). Every field, from ``dataclasses.fields``: a new field without an entry
    here (and a check) fails this test."""
    import dataclasses

    from vpaccel.stages import PRESETS, Preset

    assert {f.name for f in dataclasses.fields(Preset)} == set(_PRESET_BAD)
    base = PRESETS["default"]
    for field, (wrong_type, out_of_range) in _PRESET_BAD.items():
        for value, error in ((wrong_type, TypeError), (out_of_range, ValueError)):
            if value is None and error is ValueError:
                continue
            with pytest.raises(error, match=f"`{field}`"):
                dataclasses.replace(base, **{field: value})


def test_regression_preset_choices_and_flags_are_normalised():
    """Hostile s8 D10: ``Preset`` keeps its words in lower case and its flags as bool."""
    import dataclasses

    from vpaccel.stages import PRESETS

    p = dataclasses.replace(PRESETS["thesis"], edges="THESIS", refine=np.bool_(True))
    assert p.edges == "thesis" and p.refine is True


# ----------------------------------------------------------------------------- D7


def _advised_size(text: str) -> tuple[int, int]:
    import re

    m = re.search(r"frames up to about (\d+)x(\d+)", text)
    assert m, text
    return int(m.group(1)), int(m.group(2))


@pytest.mark.filterwarnings("ignore::UserWarning")  # (the advised size is a slow one)
@pytest.mark.parametrize("shape", [(9_000_000, 1), (300_000_000, 1), (2**40, 3)])
def test_regression_tall_frame_is_refused_up_front(shape):
    """Hostile s8 D7: a 9,000,000x1 frame passed the size check and failed at its first
    frame naming `slope_steps`; now refused when the detector is made, naming `shape`, with
    a frame size that fits (positive sides) that is itself accepted."""
    with pytest.raises(ValueError, match=r"`shape`.*Hough space") as e:
        vpaccel.Detector(shape, backend="reference")
    w, h = _advised_size(str(e.value))
    assert w >= 1 and h >= 1
    vpaccel.Detector((h, w), backend="reference")


def test_regression_tall_frame_detect_refused_before_work():
    """Hostile s8 D7: ``vpaccel.detect`` of a 9e6x1 frame worked 1.3 s before failing."""
    with pytest.raises(ValueError, match=r"`shape` \(9000000, 1\)"):
        vpaccel.detect(np.zeros((9_000_000, 1), np.uint8), backend="reference")


def test_regression_polar_rho_too_large_for_frame_is_refused_up_front():
    """Hostile s8 D10/D7: thesis ``rho=1e6`` was accepted and the first frame failed with
    "`votes` must not be empty"; now the detector refuses it, naming `rho`."""
    import dataclasses

    from vpaccel.stages import PRESETS

    with pytest.raises(ValueError, match=r"`shape` \(64, 64\).*`rho`"):
        vpaccel.Detector((64, 64), preset=dataclasses.replace(PRESETS["thesis"], rho=1e6), backend="reference")


def test_regression_warp_limit_message_gives_a_valid_size():
    """Hostile s8 D7 and s7 N7: the Warp 32-bit limit said "frames up to about 0x1518500249"
    (and "0x70368744161280" for (2**63, 2)); the size advised now has positive sides."""
    from vpaccel.detector import _MAX_ELEMENTS, _check_fits
    from vpaccel.stages import PRESETS

    for shape in [(2**31, 1), (2**63, 2), (1, 2**33), (46341, 46341)]:
        with pytest.raises(ValueError, match=r"32-bit") as e:
            _check_fits(shape, PRESETS["default"], None, True)
        w, h = _advised_size(str(e.value))
        assert w >= 1 and h >= 1 and 2 * w * h <= _MAX_ELEMENTS


def test_regression_slow_frame_advice_changes_something():
    """Hostile s8 D7: the SlowFrameWarning advised ``work_width=640``, the default's own
    value (a tall frame is never shrunk); the advice is now a width that shrinks the frame,
    or says that a narrow frame is not shrunk."""
    from vpaccel.detector import SlowFrameWarning

    with pytest.warns(SlowFrameWarning, match=r"not shrunk"):
        vpaccel.Detector((250_000, 4), backend="reference")
    with pytest.raises(ValueError, match="accumulator cells"):  # (its Hough space would need 16 GB: refused)
        vpaccel.Detector((4_000_000, 1), backend="reference")
    with pytest.warns(SlowFrameWarning, match=r"work_width=1280\)"):
        vpaccel.Detector((1080, 1920, 3), preset="thesis", backend="reference")


# ----------------------------------------------------------------------------- D5


def test_regression_processes_replace_a_dead_worker():
    """Hostile s8 D5: a killed DetectorProcesses worker stayed in the pool and every second
    call raised BrokenPipeError for ever; now it is replaced and every call answers."""
    import os
    import signal

    from vpaccel.processes import DetectorProcesses

    f = np.zeros((64, 64, 3), np.uint8)
    with DetectorProcesses(processes=2, backend="reference") as pool:
        old = pool._workers[0][0]
        os.kill(old.pid, signal.SIGKILL)
        old.join(timeout=10)
        for _ in range(6):
            assert pool.detect(f).vp is None
        assert pool.processes == 2 and all(p.is_alive() for p, _ in pool._workers)
        assert old not in [p for p, _ in pool._workers]


def test_regression_processes_frame_in_flight_on_a_dying_worker():
    """Hostile s8 D5: the frame a worker held when it died gets a WorkerDiedError (not a
    hang, not a BrokenPipeError), and the pool goes on with a fresh worker."""
    import os
    import signal
    import threading

    from vpaccel.processes import DetectorProcesses, WorkerDiedError

    big = np.random.default_rng(5).integers(0, 256, (1500, 2000), np.uint8)
    with DetectorProcesses(processes=1, backend="reference", preset="thesis") as pool:
        pid = pool._workers[0][0].pid
        killer = threading.Timer(0.5, os.kill, (pid, signal.SIGKILL))
        killer.start()
        with pytest.raises(WorkerDiedError, match=r"signal 9.*replaced"):
            pool.detect(big)
        killer.join()
        assert pool.detect(np.zeros((64, 64), np.uint8)).vp is None
        assert pool._workers[0][0].pid != pid


@pytest.mark.parametrize("options, error, name", [
    (dict(preset="nope"), ValueError, "preset"), (dict(camera="x"), TypeError, "camera"),
    (dict(backend="gpu"), ValueError, "backend"), (dict(channel_order="bgra"), ValueError, "channel_order")])
def test_regression_processes_check_options_when_made(options, error, name):
    """Hostile s8 D5: bad options were accepted when the pool was made (each frame failed)."""
    from vpaccel.processes import DetectorProcesses

    with pytest.raises((TypeError, ValueError), match=f"`{name}`"):
        DetectorProcesses(processes=1, **options)


def test_regression_processes_refuse_non_frames_like_detect():
    """Hostile s8 D5: a generator or a lambda gave pickling errors (TypeError "cannot pickle",
    AttributeError), not the `image` error of vpaccel.detect."""
    from vpaccel.processes import DetectorProcesses

    with DetectorProcesses(processes=1, backend="reference") as pool:
        for bad in ((x for x in range(3)), lambda: 0):
            with pytest.raises(TypeError, match="`image`"):
                pool.detect(bad)
        assert pool.detect(np.zeros((30, 40), np.uint8)).vp is None


# ----------------------------------------------------------------------------- D11


@pytest.mark.parametrize("value, match", [("garbage", r"`\$VPACCEL_DEVICE` must be .*got 'garbage'"),
                                          ("cuda:7", r"`\$VPACCEL_DEVICE`='cuda:7'")])
def test_regression_bad_env_device_is_named(monkeypatch, value, match):
    """Hostile s8 D11: a bad ``$VPACCEL_DEVICE`` was reported as a bad `device` argument
    that the user never gave; the message now names the variable and its value."""
    if value.startswith("cuda") and "cuda:7" in devices.cuda_devices():
        pytest.skip("this machine has a cuda:7")
    monkeypatch.setenv("VPACCEL_DEVICE", value)
    with pytest.raises(ValueError, match=match):
        vpaccel.detect(np.zeros((32, 32), np.uint8))
    with pytest.raises(ValueError, match=match):
        devices.default_device()


def _run_cli(*args, env=None, cwd=None):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "vpaccel", *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})}, cwd=cwd)


def test_regression_cli_cuda_without_cuda_is_one_line(tmp_path):
    """Hostile s8 D11: ``--device cuda`` without CUDA printed Warp's start-up lines ("CUDA
    driver not found", a kernel-cache warning) before the one-line error."""
    import cv2

    if devices.cuda_driver_devices():
        pytest.skip("a CUDA driver is present")
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((40, 60, 3), np.uint8))
    r = _run_cli("detect", str(tmp_path / "a.png"), "--device", "cuda")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["vpaccel detect: error: `device`='cuda' asks for CUDA, but no CUDA "
                                             "device is present on this machine"], r.stderr


# ----------------------------------------------------------------------------- D12


def test_regression_track_width_inf_names_the_option(tmp_path):
    """Hostile s8 D12: ``vpaccel track v.avi --width inf`` said "`width` must be finite" (the
    API's name), while ``--width 0`` named `--width`."""
    import cv2

    vw = cv2.VideoWriter(str(tmp_path / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 40))
    for _ in range(3):
        vw.write(np.zeros((40, 64, 3), np.uint8))
    vw.release()
    for value in ("inf", "nan", "0"):
        r = _run_cli("track", str(tmp_path / "v.avi"), "--width", value)
        assert r.returncode == 2 and "`--width` must be a finite number > 0 metres" in r.stderr, r.stderr
        assert "`width`" not in r.stderr


def test_regression_bench_failure_names_the_case_once(monkeypatch):
    """Hostile s8 D12: ``vpaccel bench`` printed "check failed: default 32x18 warp-cpu Hough
    detection: default 32x18 warp-cpu Hough detection: 1 lines found"."""
    from vpaccel import bench

    key = ("default", "32x18", "warp-cpu", "Hough detection")

    def failing(case, **kw):
        raise AssertionError(f"{' '.join(key)}: 1 lines found")

    monkeypatch.setattr(bench, "measure", failing)
    wb = type("Bench", (), {"case": lambda self, *k: k})()
    _, fails = bench.run_cases([key], workbench=wb)
    assert fails == [(key, "1 lines found")]


def test_regression_counts_are_singular_for_one():
    """Hostile s8 D12: the ``track`` stop line said "stopped after 1 frames"; every count of
    the CLI now goes through one rule."""
    from vpaccel.cli import plural

    assert plural(1, "frame") == "1 frame" and plural(2, "frame") == "2 frames"
    assert plural(0, "miss", "misses") == "0 misses" and plural(1, "miss", "misses") == "1 miss"

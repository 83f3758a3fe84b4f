"""Regression tests of issue 12's failures and the array conventions of issue 11 (item 5).

Each test named ``test_regression_*`` failed before the fix it names (issue 12, "What
failed", items 1, 2, 3, 4, 6, 7; item 5's array side). Frames are drawn with OpenCV: lines
through a known vanishing point, so the expected answer does not come from vpaccel.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import stat
import threading
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

import vpaccel
from vpaccel.camera import camera_matrix
from vpaccel.detector import POOL_SIZE, Detector, SlowFrameWarning

D = importlib.import_module("vpaccel.detector")  # the module, not the function of that name
ROOT = Path(__file__).resolve().parents[1]


def converging_frame(shape=(120, 200, 3), vp=(110.0, 50.0), n=7, seed=0) -> np.ndarray:
    """Bright lines from far outside the frame through ``vp`` on a dark textured floor."""
    rng = np.random.default_rng(seed)
    img = np.full(shape, 40, np.uint8)
    img += rng.integers(0, 6, shape, dtype=np.uint8)
    r = 4 * max(shape[:2])
    for a in np.linspace(0.35, 2 * np.pi - 0.35, n) + rng.uniform(-0.1, 0.1, n):
        p = (int(round(vp[0] + r * np.cos(a))), int(round(vp[1] + r * np.sin(a))))
        cv2.line(img, (int(round(vp[0])), int(round(vp[1]))), p, (230,) * 3 if len(shape) == 3 else 230, 2,
                 cv2.LINE_AA)
    return img


@pytest.fixture(scope="module")
def frame():
    return converging_frame()


def _same(a, b, atol=1e-9):
    assert (a.vp is None) == (b.vp is None)
    if a.vp is not None:
        np.testing.assert_allclose(a.vp, b.vp, atol=atol)
    np.testing.assert_allclose(a.lines, b.lines, atol=atol)
    assert a.confidence == pytest.approx(b.confidence, abs=atol)


def test_the_drawn_frame_has_its_vp(frame):
    det = vpaccel.detect(frame, backend="reference")
    assert det.vp is not None and np.hypot(det.vp[0] - 110, det.vp[1] - 50) < 2.0


# ----------------------------------------------------------------------------- 1. Warp arrays


@pytest.mark.parametrize("backend", ["reference", "auto"])
def test_regression_warp_array_with_the_reference_backend(backend, frame):
    """Regression (issue 12, 1): a Warp array ended in cv2.error inside OpenCV."""
    wp = pytest.importorskip("warp")
    blank = vpaccel.detect(wp.array(np.zeros((20, 43), np.uint8), device="cpu"), backend=backend)
    assert blank.vp is None and blank.confidence == 0.0
    got = vpaccel.detect(wp.array(frame, device="cpu"), backend=backend)
    _same(got, vpaccel.detect(frame, backend="reference"))


# ----------------------------------------------------------------------------- 2. cameras


BAD_CAMERAS = [
    ("154,160,90", TypeError), ({"f": 154, "cx": 160, "cy": 90}, TypeError), (154.0, TypeError),
    ({154, 160, 90}, TypeError), (b"abc", TypeError), (np.eye(3, dtype=complex) * 100, TypeError),
    ([[100, 0, 50], [0, 100, 30], [0, 0, 1j]], TypeError), (np.array(["1", "2", "3"]), TypeError),
    (np.ones((3, 3), bool), TypeError), ([[1, 2], [3]], ValueError), (np.eye(2), ValueError),
    (np.zeros((3, 3)), ValueError), (np.ones((3, 3)), ValueError),  # singular
    ([[100, 0, 50], [0, 100, 30], [0, 0, -1]], ValueError),  # K[2, 2] < 0
    ([[100, 0, 50], [0, 100, 30], [0, 0, 2]], ValueError),  # scaled
    ([[100, 0, 50], [0, 100, 30], [0.1, 0, 1]], ValueError),  # last row
    ([[100, 0, 50], [5, 100, 30], [0, 0, 1]], ValueError),  # lower triangle
    ((1e300, 100, 60), ValueError), ((100, 1e300, 100, 60), ValueError), ((1e-300, 100, 60), ValueError),
    ((-100, 100, 60), ValueError), ((100, 1e300, 60), ValueError), ((np.nan, 100, 60), ValueError),
    ((np.inf, 100, 60), ValueError), ((100, 50), ValueError), (np.zeros((3, 3, 1)), ValueError),
]


@pytest.mark.parametrize("camera,err", BAD_CAMERAS, ids=[f"{i}" for i in range(len(BAD_CAMERAS))])
def test_regression_bad_cameras_are_refused_by_name(frame, camera, err):
    """Regression (issue 12, 2): LinAlgError on frames with lines, unnamed errors for strings
    and dicts, and negative K[2, 2], a wrong last row, 1e300 focal lengths, complex values
    accepted."""
    with pytest.raises(err, match="`camera`"):
        camera_matrix(camera)
    with pytest.raises(err, match="`camera`"):
        vpaccel.detect(frame, camera=camera, backend="reference")
    with pytest.raises(err, match="`camera`"):
        Detector(frame.shape, camera=camera, backend="reference")


@pytest.mark.parametrize("camera", [
    vpaccel.Camera.ardrone2(200, 120), (120.0, 99.5, 59.5), (120, 118, 99.5, 59.5),
    [[120.0, 0.5, 99.5], [0.0, 118.0, 59.5], [0.0, 0.0, 1.0]], np.array([[120, 0, 99], [0, 120, 59], [0, 0, 1]]),
])
def test_good_cameras_are_accepted(frame, camera):
    K = camera_matrix(camera)
    assert K.shape == (3, 3) and K.dtype == np.float64 and K[2].tolist() == [0, 0, 1]
    det = vpaccel.detect(frame, camera=camera, backend="reference")
    assert det.vp is not None and np.hypot(det.vp[0] - 110, det.vp[1] - 50) < 2.0


# ----------------------------------------------------------------------------- 3. threads


def _frames(n, shape=(72, 128, 3)):
    rng = np.random.default_rng(5)
    return [converging_frame(shape, (rng.uniform(20, 108), rng.uniform(10, 62)), seed=i) for i in range(n)]


def _threads(fn, items, n_threads=4):
    out, errors = [None] * len(items), []

    def work(k):
        try:
            for i in range(k, len(items), n_threads):
                out[i] = fn(items[i])
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    ts = [threading.Thread(target=work, args=(k,)) for k in range(n_threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors, errors
    return out


def test_regression_one_warp_detector_run_from_threads():
    """Regression (issue 12, 3): ``Detector.run`` took no lock; four threads on one Warp
    detector gave 79 wrong VPs of 80."""
    frames = _frames(24)
    det = Detector(frames[0].shape, backend="warp", device="cpu")
    want = [det.run(f).data["vp"].vp for f in frames]
    got = _threads(lambda f: det.run(f).data["vp"].vp, frames)
    assert sum(w is not None for w in want) >= 20
    for g, w in zip(got, want):
        assert (g is None) == (w is None) and (g is None or np.allclose(g, w, atol=1e-9))


@pytest.mark.parametrize("backend", ["reference", "warp"])
def test_detect_from_threads_equals_serial(backend):
    frames = _frames(24)
    want = [vpaccel.detect(f, backend=backend, device=None if backend == "reference" else "cpu") for f in frames]
    got = _threads(lambda f: vpaccel.detect(f, backend=backend, device=None if backend == "reference" else "cpu"),
                   frames)
    for g, w in zip(got, want):
        _same(g, w)


@pytest.mark.parametrize("backend,graph", [("reference", None), ("warp", None), ("warp", True)])
def test_submit_and_detect_batch_from_threads_equal_serial(backend, graph):
    """Issue 12, Deliver 4 (every public entry point): ``Detector.submit`` / ``result`` and
    ``Detector.detect_batch`` (with a graph: the batch graphs) on one shared detector from
    four threads give the serial answers."""
    frames = _frames(12)
    dev = "cpu" if backend == "warp" else None
    det = Detector(frames[0].shape, backend=backend, device=dev, graph=graph)
    want = [det.detect(f) for f in frames]
    for g, w in zip(_threads(lambda f: det.submit(f).result(), frames), want):
        _same(g, w)
    pairs = [frames[i:i + 2] for i in range(0, len(frames), 2)]
    got = _threads(det.detect_batch, pairs)
    for k, batch in enumerate(got):
        for g, w in zip(batch, want[2 * k:2 * k + 2]):
            _same(g, w)


def test_warp_cpu_detectors_of_their_own_in_four_threads_equal_serial():
    """Four Warp CPU detectors side by side (the device VP's and the line merge's tile
    kernels in every frame): Warp's CPU tile modules are serialised
    (``vpaccel.devices.cpu_tile_scope``); without that, three or four threads crashed the
    process (segfaults, "tile shared-memory allocation exceeds the 256 KiB arena")."""
    from vpaccel.vp_device import VPWorkspace, device_vp

    frames = _frames(16)
    dets = [Detector(frames[0].shape, backend="warp", device="cpu") for _ in range(4)]
    want = [dets[0].detect(f) for f in frames]
    # (_threads gives item i to thread i % 4: each detector serves one thread)
    got = _threads(lambda i: dets[i % 4].detect(frames[i]), list(range(len(frames))))
    for g, w in zip(got, want):
        _same(g, w)
    lines = [d.lines for d in want if len(d.lines) >= 2]
    ws = [VPWorkspace.allocate(256, device="cpu") for _ in range(4)]
    serial = [device_vp(ln, image_shape=frames[0].shape[:2], workspace=ws[0]).vp for ln in lines]
    calls = list(range(240))  # (the crash needed a few hundred launches side by side)
    para = _threads(lambda i: device_vp(lines[i % len(lines)], image_shape=frames[0].shape[:2],
                                        workspace=ws[i % 4]).vp, calls)
    assert para == [serial[i % len(lines)] for i in calls]


def test_the_pool_lends_distinct_detectors_up_to_its_size():
    made = []
    pool = D._Pool(lambda: made.append(object()) or made[-1], 2)
    a, b = pool.acquire(), pool.acquire()
    assert a is not b and len(made) == 2
    got = []
    t = threading.Thread(target=lambda: got.append(pool.acquire()))
    t.start()
    t.join(0.2)
    assert t.is_alive() and not got  # the third waits for a detector to come back
    pool.release(a)
    t.join(5)
    assert got == [a] and len(made) == 2


@pytest.mark.skipif(POOL_SIZE < 2, reason="a pool of one detector on a one-CPU machine")
@pytest.mark.parametrize("backend", ["reference", "warp"])
def test_detect_runs_same_shape_frames_side_by_side(backend, frame, monkeypatch):
    """No lock is held across a whole frame: two threads calling ``vpaccel.detect`` with the
    same key are inside a detector's frame at the same time (each waits for the other there;
    a lock around the frame would break the barrier after its timeout)."""
    dev = "cpu" if backend == "warp" else None
    vpaccel.detect(frame, backend=backend, device=dev)  # the pool's first detector, compiled
    barrier = threading.Barrier(2, timeout=10)
    run = Detector._run

    def meeting_run(self, *args, **kwargs):
        barrier.wait()
        return run(self, *args, **kwargs)

    monkeypatch.setattr(Detector, "_run", meeting_run)
    got = _threads(lambda f: vpaccel.detect(f, backend=backend, device=dev), [frame, frame], n_threads=2)
    _same(got[0], got[1])


def test_detect_keeps_a_pool_per_key(frame):
    vpaccel.detect(frame, backend="reference")
    pools = [p for k, p in D._cache.items() if k[0] == frame.shape and k[3] == "reference" and k[4] is None]
    assert len(pools) == 1 and pools[0].size == POOL_SIZE


# ----------------------------------------------------------------------------- 4. gray (H, W, 1)


@pytest.mark.parametrize("backend", ["reference", "warp"])
def test_regression_gray_hw1_on_both_backends(backend, frame):
    """Regression (issue 12, 4): (H, W, 1) was refused by one backend (naming the wrong
    dtypes) and `Detector((h, w, 1))` refused the shape."""
    gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    want = vpaccel.detect(gray, backend="reference")
    assert want.vp is not None
    dev = "cpu" if backend == "warp" else None
    _same(vpaccel.detect(gray[:, :, None], backend=backend, device=dev), want, atol=1e-6)
    det = Detector(gray.shape + (1,), backend=backend, device=dev)
    assert det.shape == gray.shape
    _same(det.detect(gray[:, :, None]), want, atol=1e-6)
    _same(det.detect(gray), want, atol=1e-6)
    # a strided (H, W, 1) view: every other column of a wider frame
    wide = np.repeat(gray, 2, axis=1)[:, ::2, None]
    _same(det.detect(wide), want, atol=1e-6)


# ----------------------------------------------------------------------------- 5. corrupt arrays


CORRUPT = [
    (np.full((30, 40), np.nan, np.float32), ValueError, "NaN"),
    (np.full((30, 40, 3), np.inf, np.float64), ValueError, "infinite"),
    (np.full((30, 40), -np.inf, np.float16), ValueError, "infinite"),
    (np.full((30, 40), 1.5, np.float32), ValueError, r"\[0, 1\]"),
    (np.full((30, 40), -0.01, np.float64), ValueError, r"\[0, 1\]"),
    (np.zeros((30, 40), np.int32), TypeError, "dtype"),
    (np.zeros((30, 40), np.int8), TypeError, "dtype"),
    (np.zeros((30, 40), bool), TypeError, "dtype"),
    (np.zeros((30, 40), complex), TypeError, "dtype"),
    (np.zeros((30, 40), object), TypeError, "dtype"),
    (np.zeros((30, 40, 2), np.uint8), ValueError, "shape"),
    (np.zeros((30, 40, 5), np.uint8), ValueError, "shape"),
    (np.zeros((3, 30, 40, 3), np.uint8), ValueError, "shape"),
    (np.zeros((0, 40), np.uint8), ValueError, "empty"),
    (np.zeros(40, np.uint8), ValueError, "shape"),
    ([[0, 1], [2, 3]], TypeError, "array"),
    ("frame.png", TypeError, "array"),
    (None, TypeError, "array"),
]


@pytest.mark.parametrize("image,err,what", CORRUPT, ids=[f"{i}" for i in range(len(CORRUPT))])
def test_corrupt_arrays_are_refused_by_name(image, err, what):
    """Issue 12, 5 (array side): damaged values are refused, never detected in."""
    with pytest.raises(err, match=f"`image`.*{what}|{what}.*`image`"):
        vpaccel.detect(image, backend="reference")


def test_nan_in_one_pixel_is_refused(frame):
    img = frame.astype(np.float32) / 255
    img[7, 9, 1] = np.nan
    with pytest.raises(ValueError, match="`image`.*NaN"):
        vpaccel.detect(img)
    with pytest.raises(ValueError, match="`frame`.*NaN"):
        Detector(img.shape, backend="reference").detect(img)


# ----------------------------------------------------------------------------- issue 11, 5: conventions


def test_uint16_and_float_frames_are_converted(frame):
    want = vpaccel.detect(frame, backend="reference")
    u16 = frame.astype(np.uint16) * 257  # 0..255 onto 0..65535; x >> 8 gives it back
    _same(vpaccel.detect(u16, backend="reference"), want)
    for dt in (np.float16, np.float32, np.float64):
        f = frame.astype(dt) / dt(255)
        _same(vpaccel.detect(f, backend="reference"), want)
    assert np.array_equal(vpaccel._checks.prepare_frame(np.array([[0.0, 0.5, 1.0, 0.002]])), [[0, 128, 255, 1]])
    assert np.array_equal(vpaccel._checks.prepare_frame(np.array([[0, 255, 256, 65535]], np.uint16)), [[0, 0, 1, 255]])


def test_strided_views_are_copied(frame):
    want = vpaccel.detect(frame, backend="reference")
    mirrored = frame[:, ::-1]  # negative strides
    assert not mirrored.flags.c_contiguous
    _same(vpaccel.detect(mirrored, backend="reference"),
          vpaccel.detect(np.ascontiguousarray(mirrored), backend="reference"))
    assert abs(vpaccel.detect(mirrored, backend="reference").vp[0] - (199 - want.vp[0])) < 0.5
    big = np.zeros((240, 400, 3), np.uint8)
    big[50:170, 100:300] = frame
    _same(vpaccel.detect(big[50:170, 100:300], backend="reference"), want)  # a crop
    planar = np.ascontiguousarray(frame.transpose(2, 0, 1)).transpose(1, 2, 0)  # channel-last view
    _same(vpaccel.detect(planar, backend="reference"), want)


@pytest.mark.parametrize("backend", ["reference", "warp"])
def test_rgb_flag(backend, frame):
    rgb = np.ascontiguousarray(frame[:, :, ::-1])
    rgb[:60, :, 0] = 200  # colour that tells the orders apart (red in RGB)
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    dev = "cpu" if backend == "warp" else None
    want = vpaccel.detect(bgr, backend=backend, device=dev)
    _same(vpaccel.detect(rgb, backend=backend, device=dev, channel_order="rgb"), want)
    _same(Detector(rgb.shape, backend=backend, device=dev, channel_order="RGB").detect(rgb), want)
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    _same(vpaccel.detect(rgba, backend=backend, device=dev, channel_order="rgb"),
          vpaccel.detect(np.dstack([bgr, rgba[:, :, 3]]), backend=backend, device=dev))
    with pytest.raises(ValueError, match="`channel_order`"):
        vpaccel.detect(rgb, channel_order="hsv")


def test_short_reprs(frame):
    det = vpaccel.detect(frame, backend="reference")
    text = repr(det)
    assert text.startswith("Detection(vp=(") and "confidence=" in text and len(text) < 200
    assert "array" not in text
    d = Detector(frame.shape, backend="reference")
    assert repr(d) == ("Detector(shape=(120, 200, 3), work_shape=(120, 200), preset='default', "
                       "backend='reference', device='cpu')")


def test_detector_of_an_image_is_a_short_type_error(frame):
    with pytest.raises(TypeError, match=r"`shape`.*image\.shape") as e:
        Detector(frame)
    assert len(str(e.value)) < 200
    wp = pytest.importorskip("warp")
    with pytest.raises(TypeError, match=r"`shape`") as e:
        Detector(wp.array(frame, device="cpu"))
    assert len(str(e.value)) < 200
    with pytest.raises(TypeError, match=r"`shape`"):
        Detector(list(range(1000)))
    with pytest.raises(TypeError, match=r"`shape`"):
        Detector((120.5, 200))


# ----------------------------------------------------------------------------- 6. sizes


def test_regression_thesis_preset_warns_on_huge_frames():
    """Regression (issue 12, 6): the thesis preset took 4-7 s per 1-2 Mpx frame without a word."""
    with pytest.warns(SlowFrameWarning, match="work_width"):
        Detector((1440, 2560, 3), preset="thesis", backend="reference")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Detector((1440, 2560, 3), preset="default", backend="reference")  # works at 640 wide
        Detector((360, 640, 3), preset="thesis", backend="reference")


def test_a_frame_too_large_for_warp_indices_is_refused_up_front():
    with pytest.raises(ValueError, match=r"`shape`.*fit") as e:
        Detector((60000, 60000, 3), backend="warp", device="cpu")
    w, h = (int(v) for v in str(e.value).rsplit("about ", 1)[1].split()[0].split("x"))
    assert 3 * w * h <= 2**31 and abs(w - h) <= 1


def test_a_frame_too_large_for_memory_is_refused_with_the_size_that_fits(monkeypatch):
    monkeypatch.setattr(D, "_available_bytes", lambda device: 200 << 20)
    with pytest.raises(ValueError, match=r"`shape`.*MiB.*frames up to about") as e:
        Detector((8000, 8000, 3), preset="thesis", backend="reference")
    w, h = (int(v) for v in str(e.value).rsplit("about ", 1)[1].split()[0].split("x"))
    need = D._need_bytes((h, w, 3), (h, w))
    assert need <= 200 << 20 < D._need_bytes((h + 20, w + 20, 3), (h + 20, w + 20))
    Detector((h, w, 3), preset="default", backend="reference")  # the size named fits


# ----------------------------------------------------------------------------- device=None


def test_device_none_falls_back_to_the_cpu_when_cuda_fails(monkeypatch, frame):
    class FakeCuda:
        is_cuda, alias = True, "cuda:0"

    monkeypatch.setattr(D, "resolve_device", lambda d=None: FakeCuda() if d is None else
                        importlib.import_module("vpaccel.devices").resolve_device(d))
    # (a machine whose driver reports a GPU: the default device is CUDA, not the twins' CPU)
    monkeypatch.setattr(D, "device_name", lambda d=None, like=None: "cuda:0" if d is None else str(d))

    def broken(self):
        raise RuntimeError("CUDA error 999: unknown error")

    monkeypatch.setattr(Detector, "_allocate", broken)
    with pytest.warns(RuntimeWarning, match="cuda:0.*CUDA error 999.*using the CPU"):
        det = Detector(frame.shape)
    assert det.backend == "reference" and det.device_name == "cpu"
    assert det.detect(frame).device == "cpu"
    with pytest.raises(RuntimeError, match="CUDA error"):  # asked for by name: no fallback
        Detector(frame.shape, device="cpu", backend="warp")


# ----------------------------------------------------------------------------- 7. the pickle cache


def _compare_vp():
    spec = importlib.util.spec_from_file_location("compare_vp", ROOT / "bench" / "compare_vp.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_regression_compare_vp_cache_is_private(tmp_path, monkeypatch):
    """Regression (issue 12, 7): bench/compare_vp.py unpickled /tmp/vp_inputs.pkl, a path any
    user could have written."""
    cv = _compare_vp()
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    path = cv.default_cache_path("/data/yud-train", 60, 2026, "reference")
    assert path.startswith(str(tmp_path / "cache" / "vpaccel")) and not path.startswith("/tmp/vp_inputs")
    assert "/tmp/vp_inputs.pkl" not in (ROOT / "bench" / "compare_vp.py").read_text()
    cv.write_cache(path, [("a", (1,), {})])
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o700
    assert cv.read_cache(path) == [("a", (1,), {})]
    os.chmod(path, 0o666)  # anyone could have replaced it: not read
    assert cv.read_cache(path) is None
    os.chmod(path, 0o600)
    os.chmod(os.path.dirname(path), 0o777)
    assert cv.read_cache(path) is None
    os.chmod(os.path.dirname(path), 0o700)
    link = os.path.join(os.path.dirname(path), "link.pkl")
    os.symlink(path, link)
    assert cv.read_cache(link) is None


# ----------------------------------------------------------------------------- long runs

LONG = os.environ.get("VPACCEL_LONG", "") == "1"
SOAK_FRAMES = int(os.environ.get("VPACCEL_SOAK_FRAMES", "10000" if LONG else "1000"))


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="reads /proc/self/statm (Linux)")
@pytest.mark.parametrize("api", ["Detector", "detect"])
def test_soak_on_the_cpu_memory_stays_flat(api):
    """``VPACCEL_SOAK_FRAMES`` frames (10,000 with ``VPACCEL_LONG=1``; 1,000 in the default,
    shortened run) through one detector on the CPU path: resident memory after the first
    tenth grows by less than 2 MiB, and every frame gives the same answer each time round."""
    rng = np.random.default_rng(11)
    frames = [converging_frame((60, 96, 3), (rng.uniform(10, 86), rng.uniform(5, 55)), seed=i) for i in range(8)]
    det = Detector(frames[0].shape, backend="reference")
    run = det.detect if api == "Detector" else (lambda f: vpaccel.detect(f, backend="reference"))
    first = [run(f).vp for f in frames]
    assert sum(v is not None for v in first) >= 6
    warm = max(SOAK_FRAMES // 10, 100)
    base = None
    for i in range(SOAK_FRAMES):
        vp = run(frames[i % 8]).vp
        assert vp == first[i % 8], f"frame {i}: {vp} != {first[i % 8]}"
        if i + 1 == warm:
            base = _rss_mb()
    growth = _rss_mb() - base
    assert growth < 2.0, f"resident memory grew {growth:.2f} MiB over {SOAK_FRAMES - warm} frames"

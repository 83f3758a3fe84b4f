"""Property-based tests (hypothesis) of every public function, ``detect`` and ``Detector``.

Inputs are drawn as a hostile user would pass them: shapes with sides 1, odd and even
(1xN, Nx1), eight dtypes, 0-5 channels, strided, Fortran-ordered, reversed and cropped
views, Warp arrays, constant / noise / drawn-lines / NaN / inf values, cameras valid,
singular, NaN, of the wrong shape or type, both backends and every device present. Each
call must either return a valid result (a VP None or finite, confidence in [0, 1], arrays
of the documented shape without NaN) or raise ``ValueError`` / ``TypeError`` whose message
names one of the function's arguments in backticks. Anything else fails the test.

Profiles
--------
* default run: ``VPACCEL_PROPERTY_EXAMPLES`` examples per test (default 6; a few seconds
  in all, small frames);
* ``slow`` marker: the same properties on larger frames with every preset, backend and
  device; ``VPACCEL_SLOW_EXAMPLES`` examples per test (default 25, the shortened form
  that CI runs; the long run, 2000 per test, is ``VPACCEL_LONG=1 pytest -m slow``).

``VPACCEL_PROPERTY_REPORT=path.json`` writes how the inputs were answered (per function:
results, ValueError, TypeError) at the end of the module, for the README's figures.
"""

from __future__ import annotations

import collections
import inspect
import json
import math
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpaccel
import vpaccel.reference as ref
from vpaccel import camera as cam_mod
from vpaccel.detector import Detection, Detector

EXAMPLES = int(os.environ.get("VPACCEL_PROPERTY_EXAMPLES", "6"))
SLOW_EXAMPLES = int(os.environ.get("VPACCEL_SLOW_EXAMPLES", "2000" if os.environ.get("VPACCEL_LONG") == "1" else "25"))
_COMMON = dict(deadline=None, derandomize=True, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much, HealthCheck.function_scoped_fixture])
FAST = settings(max_examples=EXAMPLES, **_COMMON)
SLOW = settings(max_examples=SLOW_EXAMPLES, **_COMMON)

# eight dtypes (uint8 repeated: most inputs should reach the pipeline)
DTYPES = (np.uint8, np.uint8, np.uint8, np.uint16, np.int8, np.int16, np.int32, np.float16, np.float32, np.float64, np.bool_)
CHANNELS = (None, None, 0, 1, 2, 3, 3, 4, 5)  # None: a 2-D array (repeats: drawn more often)
VALUES = ("constant", "noise", "lines", "unit", "nan", "inf", "huge")
LAYOUTS = ("c", "fortran", "strided", "reversed", "crop", "warp")
OUTCOMES: dict = collections.defaultdict(collections.Counter)


# ----------------------------------------------------------------------------- strategies


def _values(kind: str, shape: tuple, dtype, rng) -> np.ndarray:
    dt = np.dtype(dtype)
    if kind == "constant":
        a = np.full(shape, rng.integers(0, 2) if dt == np.bool_ else rng.integers(0, 256), dtype=np.float64)
    elif kind == "unit":
        a = rng.random(shape)
    elif kind == "lines":
        import cv2

        g = np.full(shape[:2], 40, np.uint8)
        h, w = shape[:2]
        vx, vy = rng.uniform(-w, 2 * w), rng.uniform(-h, 2 * h)
        for a in rng.uniform(0, 2 * np.pi, 6):
            cv2.line(g, (int(vx), int(vy)), (int(vx + 4 * (w + h) * np.cos(a)), int(vy + 4 * (w + h) * np.sin(a))),
                     230, int(rng.integers(1, 4)))
        a = (g[..., None] if len(shape) == 3 else g).astype(np.float64) * np.ones(shape)
        if dt.kind == "f":
            a /= 255.0
    elif kind == "huge":
        a = rng.uniform(-3e38, 3e38, shape) if dt.kind == "f" else rng.integers(-2**62, 2**62, shape).astype(float)
    else:
        a = rng.uniform(0, 256, shape)
    if dt.kind == "f" and kind in ("nan", "inf") and a.size:
        idx = tuple(rng.integers(0, s) for s in shape)
        a[idx] = np.nan if kind == "nan" else -np.inf * rng.choice([-1, 1])
    if dt.kind in "iub":
        info = np.iinfo(dt) if dt.kind != "b" else None
        a = np.clip(np.nan_to_num(a), info.min, info.max) if info else a > 127
    with np.errstate(over="ignore", invalid="ignore"):
        return a.astype(dt)


def _layout(a: np.ndarray, layout: str, device: str):
    if layout == "fortran":
        return np.asfortranarray(a)
    if layout == "strided":
        return np.repeat(a, 2, axis=1)[:, ::2]
    if layout == "reversed":
        return np.ascontiguousarray(a[::-1, ::-1])[::-1, ::-1]
    if layout == "crop":
        pad = [(1, 2), (2, 1)] + [(0, 0)] * (a.ndim - 2)
        return np.pad(a, pad)[1:-2, 2:-1]
    if layout == "warp" and a.dtype != np.bool_ and a.size and (a.ndim < 3 or a.shape[2] > 0):
        from vpaccel.devices import init

        return init().array(a, device=device)
    return a


@st.composite
def images(draw, max_side=40, dtypes=DTYPES, channels=CHANNELS, values=VALUES, layouts=LAYOUTS, device="cpu"):
    """A hostile image: any side from 1 (1xN, Nx1), any dtype, channels and layout."""
    side = st.one_of(st.just(1), st.integers(1, 6), st.integers(1, max_side))
    h, w = draw(side), draw(side)
    c = draw(st.sampled_from(channels))
    shape = (h, w) if c is None else (h, w, c)
    dtype = draw(st.sampled_from(dtypes))
    kind = draw(st.sampled_from(values))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return _layout(_values(kind, shape, dtype, rng), draw(st.sampled_from(layouts)), device)


def mixed_images(max_side=40, device="cpu"):
    """Half hostile, half the dtypes and layouts that the ops take (so that results are checked too)."""
    return st.one_of(images(max_side, device=device),
                     images(max_side, dtypes=(np.uint8, np.float32, np.int32), channels=(None, 3),
                            values=("constant", "noise", "lines", "unit"), layouts=("c", "warp"), device=device))


def good_frames(max_side=40):
    """Frames detect must take: uint8 BGR / gray (H, W) of any side, drawn lines or noise."""
    return images(max_side, dtypes=(np.uint8,), channels=(None, 3), values=("constant", "noise", "lines"),
                  layouts=("c",))


GOOD_CAMERAS = st.one_of(
    st.none(),
    st.tuples(st.floats(1, 1e4), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    st.builds(lambda f, g, x, y: [[f, 0.0, x], [0.0, g, y], [0.0, 0.0, 1.0]],
              st.floats(0.5, 1e4), st.floats(0.5, 1e4), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    st.builds(lambda w, h, fov: vpaccel.Camera.from_hfov(w, h, fov), st.integers(1, 800), st.integers(1, 800),
              st.floats(1, 179)),
)
BAD_CAMERAS = st.one_of(
    st.just(np.zeros((3, 3))), st.just(np.ones((3, 3))), st.just(np.full((3, 3), np.nan)),
    st.just([[100, 0, 50], [0, 100, 30], [0, 0, -1]]), st.just(np.eye(3) * (1 + 1j)),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=10),
    st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(), st.floats()),
    st.text(max_size=12), st.dictionaries(st.text(max_size=3), st.floats(), max_size=3),
    st.integers(), st.floats(), st.binary(max_size=4),
    st.builds(lambda n: np.eye(n), st.integers(0, 5)),
)
CAMERAS = st.one_of(GOOD_CAMERAS, BAD_CAMERAS)

# ----------------------------------------------------------------------------- the verdict


def _named(exc: Exception, names) -> bool:
    """The message names an argument in backticks (``shape`` or ``shape[0]``), on one line."""
    msg = str(exc)
    return bool(re.search(r"`(%s)(\[\d+\])?`" % "|".join(map(re.escape, names)), msg)) and "\n" not in msg.strip()


#: Errors of functions outside this helper's files that name no argument, found by these
#: tests and reported to their owner; each is counted as "known" until it is fixed (then
#: remove its entry: the test fails again if it comes back).
KNOWN: dict = {
    # (label pattern: (exception type pattern, message pattern)) for findings not fixed yet; empty now
}


def _known(label: str, exc: BaseException) -> bool:
    return any(re.fullmatch(pat, label) and re.fullmatch(kind, type(exc).__name__) and re.search(msg, str(exc))
               for pat, (kind, msg) in KNOWN.items())


def answer(fn, *args, names=None, label=None, **kw):
    """Call ``fn``: its result, or None after a ValueError/TypeError that names an argument
    (``names``: default the parameters of ``fn``). Every other exception fails."""
    label = label or getattr(fn, "__qualname__", str(fn))
    names = names or tuple(inspect.signature(fn).parameters)
    try:
        out = fn(*args, **kw)
    except Exception as exc:
        if not (isinstance(exc, (ValueError, TypeError)) and _named(exc, names)) and _known(label, exc):
            OUTCOMES[label]["known " + type(exc).__name__] += 1
            return None
        if not isinstance(exc, (ValueError, TypeError)):
            raise
        assert _named(exc, names), f"{label}: {type(exc).__name__} names none of {names}: {exc}"
        OUTCOMES[label][type(exc).__name__] += 1
        return None
    OUTCOMES[label]["result"] += 1
    return out


def host(x):
    return x if isinstance(x, np.ndarray) or not hasattr(x, "numpy") else x.numpy()


def valid_array(out, like_hw=None, *, no_nan=True):
    a = host(out)
    assert isinstance(a, np.ndarray), type(a)
    if like_hw is not None:
        assert a.shape[:2] == tuple(like_hw), (a.shape, like_hw)
    if no_nan and a.dtype.kind == "f":
        assert not np.isnan(a).any()


def valid_estimate(est):
    assert est.vp is None or (len(est.vp) == 2 and all(math.isfinite(v) for v in est.vp)), est.vp
    assert math.isfinite(est.confidence) and 0.0 <= est.confidence <= 1.0, est.confidence
    assert est.sigma_px is None or (math.isfinite(est.sigma_px) and est.sigma_px >= 0), est.sigma_px


def valid_detection(det, shape):
    assert isinstance(det, Detection)
    valid_estimate(det)
    n = len(det.lines)
    assert det.lines.shape == (n, 3) and det.votes.shape == (n,) and det.inliers.shape == (n,)
    assert np.isfinite(det.lines).all()
    if n:
        np.testing.assert_allclose(np.hypot(det.lines[:, 0], det.lines[:, 1]), 1.0, atol=1e-6)
    assert len(repr(det)) < 300


def _hw(img):
    return tuple(img.shape[:2])


def _finite_input(img) -> bool:
    a = host(img)
    return a.dtype.kind != "f" or (np.isfinite(a).all() and np.abs(a).max(initial=0) < 1e30)


# ----------------------------------------------------------------------------- detect / Detector


DETECT_NAMES = ("image", "camera", "device", "preset", "backend", "channel_order", "frame", "shape")


def check_detect(img, camera, backend, device, preset, order):
    dev = None if backend == "reference" else device
    det = answer(vpaccel.detect, img, camera=camera, backend=backend, device=dev, preset=preset,
                 channel_order=order, names=DETECT_NAMES)
    if det is not None:
        valid_detection(det, _hw(img))


def check_detector(img, camera, backend, device, preset):
    dev = None if backend == "reference" else device
    shape = tuple(img.shape)
    d = answer(Detector, shape, camera=camera, backend=backend, device=dev, preset=preset, names=DETECT_NAMES)
    if d is None:
        return
    assert len(repr(d)) < 200
    for frame in (img, img):  # twice: buffers reused
        det = answer(d.detect, frame, names=DETECT_NAMES)
        if det is not None:
            valid_detection(det, _hw(img))


@FAST
@given(img=mixed_images(), camera=st.one_of(GOOD_CAMERAS, CAMERAS), backend=st.sampled_from(["reference", "warp", "auto"]),
       order=st.sampled_from(["bgr", "rgb"]))
def test_detect_answers_every_input(img, camera, backend, order):
    check_detect(img, camera, backend, "cpu", "default", order)


@FAST
@given(img=mixed_images(), camera=GOOD_CAMERAS, backend=st.sampled_from(["reference", "warp"]))
def test_detector_answers_every_input(img, camera, backend):
    check_detector(img, camera, backend, "cpu", "default")


@FAST
@given(frame=good_frames(), camera=GOOD_CAMERAS)
def test_good_frames_give_results_and_backends_agree(frame, camera):
    """uint8 frames of any size are answered with a result, the same on both backends."""
    a = vpaccel.detect(frame, camera=camera, backend="reference")
    b = vpaccel.detect(frame, camera=camera, backend="warp", device="cpu")
    valid_detection(a, _hw(frame))
    valid_detection(b, _hw(frame))
    assert (a.vp is None) == (b.vp is None)
    if a.vp is not None:
        np.testing.assert_allclose(a.vp, b.vp, atol=1e-6)
    np.testing.assert_allclose(a.lines, b.lines, atol=1e-6)


@FAST
@given(shape=st.one_of(st.tuples(st.integers(-3, 50), st.integers(-3, 50)),
                       st.tuples(st.integers(-1, 50), st.integers(-1, 50), st.integers(-1, 6)),
                       st.lists(st.integers(1, 9), max_size=5), st.text(max_size=5), st.none(), st.floats(),
                       st.tuples(st.floats(allow_nan=True), st.floats(allow_nan=True)), st.just(np.zeros((9, 9)))),
       preset=st.one_of(st.sampled_from(["default", "thesis", "fast", "DEFAULT"]), st.integers(), st.none()),
       backend=st.one_of(st.sampled_from(["auto", "warp", "reference", "torch"]), st.none()),
       device=st.one_of(st.none(), st.sampled_from(["cpu", "cuda", "cuda:7", "gpu", ""]), st.integers()))
def test_detector_options(shape, preset, backend, device):
    d = answer(Detector, shape, preset=preset, backend=backend, device=device, names=DETECT_NAMES)
    if d is not None:
        assert len(repr(d)) < 200


# ----------------------------------------------------------------------------- image ops, both backends

KSIZES = st.sampled_from([-1, 0, 1, 2, 3, 5, 7, 31, 33])
IMAGE_OPS = {
    "to_gray": lambda m, img, k, d: m.to_gray(img, **d),
    "median_blur": lambda m, img, k, d: m.median_blur(img, k, **d),
    "gaussian_blur": lambda m, img, k, d: m.gaussian_blur(img, k, **d),
    "sobel": lambda m, img, k, d: m.sobel(img, dx=1, dy=0, ksize=k, **d),
    "filter2d": lambda m, img, k, d: m.filter2d(img, np.ones((3, 3), np.float32) / 9, **d),
    "sep_filter2d": lambda m, img, k, d: m.sep_filter2d(img, [1, 2, 1], [1, 0, -1], **d),
    "resize": lambda m, img, k, d: m.resize(img, (max(k, 0) + 1, 3), **d),
    "threshold": lambda m, img, k, d: m.threshold(img, 100.0, **d),
    "otsu_threshold": lambda m, img, k, d: m.otsu_threshold(img, **d),
    "scale_abs_u8": lambda m, img, k, d: m.scale_abs_u8(img, **d),
    "thesis_edges": lambda m, img, k, d: m.thesis_edges(img, level=k, **d),
    "nms_edges": lambda m, img, k, d: m.nms_edges(img, img, **d),
    "magnitude": lambda m, img, k, d: m.magnitude(img, img, **d),
    "direction": lambda m, img, k, d: m.direction(img, img, **d),
    "compact_edges": lambda m, img, k, d: m.compact_edges(img, **d),
    "hough_polar": lambda m, img, k, d: m.hough_polar(img, **d),
    "hough_peaks": lambda m, img, k, d: m.hough_peaks(img, radius=max(k, 0), **d),
}
OP_NAMES = ("image", "ksize", "kernel", "kx", "ky", "dsize", "thresh", "gradient", "gy", "gx", "level", "edges",
            "votes", "radius", "device", "sigma")


def check_op(name, side, img, k, device):
    mod = vpaccel if side == "warp" else ref
    kw = {"device": device} if side == "warp" else {}
    out = answer(lambda: IMAGE_OPS[name](mod, img, k, kw), names=OP_NAMES,
                 label=name if side == "warp" else f"reference.{name}")
    if out is None or name == "otsu_threshold":
        if out is not None:
            assert math.isfinite(out)
        return
    if name in ("compact_edges",):
        n = int(host(out.count)[0]) if not np.isscalar(out.count) and host(out.count).ndim else int(out.count)
        assert 0 <= n <= img.shape[0] * img.shape[1]
        return
    if name in ("hough_polar",):
        valid_array(out.votes)
        return
    if name == "hough_peaks":
        return
    valid_array(out, None if name == "resize" else _hw(img), no_nan=_finite_input(img))


@FAST
@given(name=st.sampled_from(sorted(IMAGE_OPS)), side=st.sampled_from(["warp", "reference"]), img=mixed_images(),
       k=KSIZES)
def test_image_ops_answer_every_input(name, side, img, k):
    check_op(name, side, img, k, "cpu")


# ----------------------------------------------------------------------------- points, lines, VP

POINT_NAMES = ("points", "shape", "count", "grads", "lines", "votes", "peaks", "geometry", "segments", "scale",
               "capacity", "slope_steps", "threshold", "max_lines", "device")


@st.composite
def point_sets(draw):
    h, w = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    n = draw(st.integers(0, 60))
    dtype = draw(st.sampled_from([np.int32, np.int64, np.int16, np.float32, np.float64, np.uint8]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    lo, hi = draw(st.sampled_from([(0, 1), (-1, 2)]))  # inside the image, or partly outside
    pts = np.stack([rng.integers(lo * w, max(hi * w, 1), n), rng.integers(lo * h, max(hi * h, 1), n)], axis=1)
    shape = draw(st.sampled_from([(h, w), (h, w, 3), (0, w), (h,), "hw"]))
    return pts.astype(dtype), shape


LINES = st.one_of(
    st.builds(lambda n, seed: np.random.default_rng(seed).normal(size=(n, 3)) * [1, 1, 50], st.integers(0, 40),
              st.integers(0, 2**32 - 1)),
    st.lists(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 3), max_size=12).map(
        lambda v: np.array(v, dtype=np.float64).reshape(-1, 3)),
    st.just(np.zeros((5, 3))), st.just(np.zeros((4, 2))), st.just([[1, 0, -3]] * 6), st.text(max_size=4),
)


def check_points(pts, shape, device):
    votes = answer(vpaccel.hough_dual, pts, shape, device=device, names=POINT_NAMES)
    if votes is not None:
        valid_array(votes.votes if hasattr(votes, "votes") else votes[0])
    lines = answer(vpaccel.hough_lines, pts, shape, threshold=2, device=device, names=POINT_NAMES)
    if lines is not None:
        assert np.isfinite(lines.lines).all() and len(lines.votes) == len(lines.lines)
    rl = answer(ref.hough_lines, pts, shape, threshold=2, names=POINT_NAMES)
    if lines is not None and rl is not None:
        np.testing.assert_allclose(lines.lines, rl.lines, atol=1e-6)
        assert np.array_equal(lines.votes, rl.votes)
    cand = lines.lines if lines is not None and len(lines.lines) else np.array([[1.0, 0.0, -2.0]])
    seg = answer(vpaccel.line_segments, cand, pts, shape, min_length=2, min_support=2, device=device,
                 names=POINT_NAMES)
    if seg is not None:
        assert np.isfinite(seg.lines).all() and np.isfinite(seg.endpoints).all()
        out = answer(vpaccel.segments_to_lines, seg.endpoints, names=POINT_NAMES)
        assert out is not None and out.shape == (len(seg.lines), 3) and np.isfinite(out).all()
        answer(vpaccel.segments_to_lines, seg, names=POINT_NAMES)  # the tuple itself: refused
    rf = answer(vpaccel.refine_lines, cand, pts, min_support=2, device=device, names=POINT_NAMES)
    if rf is not None:
        assert np.isfinite(rf.lines).all()


@FAST
@given(ps=point_sets())
def test_point_ops_answer_every_input(ps):
    check_points(*ps, "cpu")


def check_vp(lines, votes, camera, image_shape, target):
    names = ("lines", "votes", "camera", "image_shape", "points", "target", "lines_or_segments")
    est = answer(vpaccel.vp_robust, lines, votes, camera=camera, image_shape=image_shape, target=target, names=names)
    if est is not None:
        valid_estimate(est)
        assert len(est.inliers) == len(np.asarray(lines).reshape(-1, 3))
    est = answer(vpaccel.vp_thesis, lines, names=names)
    if est is not None:
        valid_estimate(est)


@FAST
@given(lines=LINES, votes=st.one_of(st.none(), st.sampled_from(["w", -1.0, 3])), camera=CAMERAS,
       image_shape=st.one_of(st.none(), st.tuples(st.integers(-2, 500), st.integers(-2, 500)), st.text(max_size=3)),
       target=st.sampled_from(["auto", "forward", "dominant", "nowhere"]))
def test_vp_answers_every_input(lines, votes, camera, image_shape, target):
    if isinstance(votes, (int, float)) and not isinstance(lines, str):
        votes = np.full(len(np.asarray(lines).reshape(-1, 3)) if np.asarray(lines).size % 3 == 0 else 1, votes)
    check_vp(lines, votes, camera, image_shape, target)


@FAST
@given(shape=st.one_of(st.tuples(st.integers(-2, 3000), st.integers(-2, 3000)), st.text(max_size=3), st.none(),
                       st.tuples(st.floats(allow_nan=True), st.floats())),
       steps=st.integers(-2, 600), step=st.floats(allow_nan=True, allow_infinity=True))
def test_geometries(shape, steps, step):
    g = answer(vpaccel.dual_geometry, shape, slope_steps=steps, intercept_step=step,
               names=("shape", "slope_steps", "intercept_step"))
    p = answer(vpaccel.polar_geometry, shape, rho=step if step == step else 1.0,
               names=("shape", "rho", "theta", "min_theta", "max_theta"))
    for geo in (g, p):
        if geo is not None:
            assert repr(geo)


# ----------------------------------------------------------------------------- camera geometry

REALS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.text(max_size=2),
                  st.none(), st.booleans(), st.complex_numbers(max_magnitude=10))
SMALL = st.floats(-10, 10)


@FAST
@given(w=st.one_of(st.integers(-2, 5000), REALS), h=st.one_of(st.integers(-2, 5000), REALS),
       f=st.one_of(st.floats(0.5, 1e4), REALS), c=REALS, k1=st.one_of(st.just(0.0), SMALL))
def test_camera_construction(w, h, f, c, k1):
    names = ("width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "hfov_deg")
    cam = answer(vpaccel.Camera, w, h, f, f, c, c, k1, names=names)
    if cam is not None:
        lo, hi = cam_mod.FOCAL_RANGE_PX
        if all(abs(v) <= hi for v in (cam.cx, cam.cy)) and lo <= cam.fx <= hi:
            assert np.array_equal(cam_mod.camera_matrix(cam), cam.K)
        else:  # a Camera with absurd numbers is refused as a `camera=` argument
            with pytest.raises(ValueError, match="`camera`"):
                cam_mod.camera_matrix(cam)
    answer(vpaccel.Camera.from_hfov, w, h, f, names=names)
    answer(vpaccel.Camera.ardrone2, w, names=names)


@FAST
@given(cam=GOOD_CAMERAS.filter(lambda c: isinstance(c, vpaccel.Camera)), pose=st.tuples(*[SMALL] * 6),
       pts=st.lists(st.tuples(*[st.floats(-50, 50)] * 3), max_size=8))
def test_camera_projection(cam, pose, pts):
    p = vpaccel.Pose(*pose)
    uv = cam.project(np.array(pts).reshape(-1, 3), p)
    assert uv.shape == (len(pts), 2)
    vp = answer(cam.vanishing_point, (1.0, 0.0, 0.0), p, names=("direction", "pose"))
    assert vp is not None and vp.shape == (2,)
    back = cam.pixel_rays(np.zeros((1, 2)), p)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), 1.0)


@FAST
@given(camera=CAMERAS)
def test_camera_matrix_answers_every_input(camera):
    K = answer(cam_mod.camera_matrix, camera)
    if K is not None:
        assert K.shape == (3, 3) and np.isfinite(K).all() and K[2].tolist() == [0.0, 0.0, 1.0]
        assert np.linalg.cond(K) < 1e20


VECS = st.one_of(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 3), st.tuples(SMALL, SMALL, SMALL),
                 st.tuples(SMALL, SMALL), st.lists(SMALL, max_size=5), st.text(max_size=3), st.none())


@FAST
@given(a=VECS, b=VECS, pts=st.one_of(st.lists(st.tuples(SMALL, SMALL), max_size=5), VECS),
       angles=st.tuples(*[st.one_of(SMALL, REALS)] * 3))
def test_line_geometry_answers_every_input(a, b, pts, angles):
    names = ("line", "p", "q", "l1", "l2", "h", "points", "yaw", "pitch", "roll")
    for fn, args in ((cam_mod.normalize_line, (a,)), (cam_mod.line_through, (a[:2] if isinstance(a, tuple) else a, b)),
                     (cam_mod.intersect_lines, (a, b)), (cam_mod.dehomogenize, (a,)),
                     (cam_mod.point_line_distance, (pts, a)), (cam_mod.rotation_body_to_world, angles)):
        out = answer(fn, *args, names=names)
        if out is not None:
            out = np.asarray(out)
            # dehomogenize gives inf (nan for a zero component) at infinity, as documented; finite
            # values near 1e308 may overflow to inf elsewhere, but nothing finite turns into NaN
            if fn is not cam_mod.dehomogenize:
                assert not np.isnan(out).any(), (fn.__name__, args, out)


# ----------------------------------------------------------------------------- devices


@FAST
@given(device=st.one_of(st.none(), st.text(max_size=8), st.sampled_from(["cpu", "CPU", " cuda ", "cuda:0", "cuda:x"]),
                        st.integers(), st.floats()))
def test_resolve_device(device):
    d = answer(vpaccel.resolve_device, device)
    if d is not None:
        assert d.alias in vpaccel.cuda_devices() + ["cpu"]
    assert vpaccel.default_device() in vpaccel.cuda_devices() + ["cpu"]


# ----------------------------------------------------------------------------- the slow tier


@pytest.mark.slow
@SLOW
@given(data=st.data(), camera=st.one_of(GOOD_CAMERAS, CAMERAS), backend=st.sampled_from(["reference", "warp", "auto"]),
       preset=st.sampled_from(["default", "thesis"]), order=st.sampled_from(["bgr", "rgb"]))
def test_slow_detect_answers_every_input(device, data, camera, backend, preset, order):
    img = data.draw(mixed_images(max_side=160, device=device))
    check_detect(img, camera, backend, device, preset, order)


@pytest.mark.slow
@SLOW
@given(data=st.data(), camera=GOOD_CAMERAS, backend=st.sampled_from(["reference", "warp"]),
       preset=st.sampled_from(["default", "thesis"]))
def test_slow_detector_answers_every_input(device, data, camera, backend, preset):
    img = data.draw(mixed_images(max_side=160, device=device))
    check_detector(img, camera, backend, device, preset)


@pytest.mark.slow
@SLOW
@given(data=st.data(), name=st.sampled_from(sorted(IMAGE_OPS)), side=st.sampled_from(["warp", "reference"]), k=KSIZES)
def test_slow_image_ops_answer_every_input(device, data, name, side, k):
    img = data.draw(mixed_images(max_side=120, device=device))
    check_op(name, side, img, k, device)


@pytest.mark.slow
@SLOW
@given(ps=point_sets())
def test_slow_point_ops_answer_every_input(device, ps):
    check_points(*ps, device)


@pytest.mark.slow
@SLOW
@given(frame=images(max_side=200, dtypes=(np.uint8,), channels=(None, 3), values=("noise", "lines"), layouts=("c",)),
       preset=st.sampled_from(["default", "thesis"]), camera=GOOD_CAMERAS)
def test_slow_backends_agree(frame, preset, camera):
    a = vpaccel.detect(frame, camera=camera, backend="reference", preset=preset)
    b = vpaccel.detect(frame, camera=camera, backend="warp", device="cpu", preset=preset)
    assert (a.vp is None) == (b.vp is None)
    if a.vp is not None:
        np.testing.assert_allclose(a.vp, b.vp, atol=1e-6)
    np.testing.assert_allclose(a.lines, b.lines, atol=1e-6)


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    path = os.environ.get("VPACCEL_PROPERTY_REPORT")
    if path:
        with open(path, "w") as fh:
            json.dump({k: dict(v) for k, v in sorted(OUTCOMES.items())}, fh, indent=1)


def test_the_verdict_catches_unnamed_errors():
    """The checker itself: an error that names no argument, or another type, fails."""
    def bad(image):
        raise ValueError("something went wrong")

    def crash(image):
        raise ZeroDivisionError("x")

    with pytest.raises(AssertionError, match="names none"):
        answer(bad, 1)
    with pytest.raises(ZeroDivisionError):
        answer(crash, 1)
    assert answer(lambda image: (_ for _ in ()).throw(TypeError("`image` must be")), 1) is None
    assert re.search("`image`", "`image` must")

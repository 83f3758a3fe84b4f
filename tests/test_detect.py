"""The detector: every stage on Warp against its OpenCV/numpy twin, the API, the edge cases."""

import numpy as np
import pytest

import vpaccel
from vpaccel.camera import Camera, Pose
from vpaccel.detector import Detection, Detector
from vpaccel.sim.render import Corridor, render
from vpaccel.stages import PRESETS, STAGE_OUTPUTS, STAGES, Preset

SHAPE = (144, 256, 3)


@pytest.fixture(scope="module")
def corridor_frame():
    cam = Camera.ardrone2(SHAPE[1], SHAPE[0])
    return render(Corridor(seed=3), cam, Pose(x=2.0, y=0.2, z=1.1, yaw=0.1, pitch=0.05, roll=0.03),
                  device="cpu", supersample=2)


def _host(x):
    return x.numpy() if hasattr(x, "numpy") and not isinstance(x, np.ndarray) else x


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_stage_equals_its_twin(device, corridor_frame, preset):
    """Warp on `device` and the OpenCV/numpy reference agree stage by stage."""
    frame = corridor_frame.image
    warp = Detector(SHAPE, device=device, preset=preset, backend="warp").run(frame)
    ref = Detector(SHAPE, preset=preset, backend="reference").run(frame)
    for stage in STAGES:
        for key in STAGE_OUTPUTS[stage.name]:
            a, b = warp.data[key], ref.data[key]
            if key == "lines":
                assert a.lines.shape == b.lines.shape, stage.name
                np.testing.assert_allclose(a.lines, b.lines, atol=1e-6, err_msg=stage.name)
                assert np.array_equal(a.votes, b.votes), stage.name
            elif key == "vp":
                assert (a.vp is None) == (b.vp is None)
                if a.vp is not None:
                    np.testing.assert_allclose(a.vp, b.vp, atol=1e-6)
            else:
                assert np.array_equal(_host(a), _host(b)), f"{stage.name}: {key}"


def test_detect_finds_the_rendered_vp(corridor_frame):
    det = vpaccel.detect(corridor_frame.image)
    assert isinstance(det, Detection)
    assert det.vp is not None and det.confidence > 0.1
    assert np.hypot(*(np.array(det.vp) - corridor_frame.truth.vp)) < 2.0
    n = len(det.lines)
    assert det.lines.shape == (n, 3) and det.votes.shape == (n,) and det.inliers.shape == (n,)
    np.testing.assert_allclose(np.hypot(det.lines[:, 0], det.lines[:, 1]), 1.0, atol=1e-9)


def test_detect_reuses_a_cached_detector(corridor_frame):
    import importlib

    D = importlib.import_module("vpaccel.detector")  # the module, not the function of that name
    vpaccel.detect(corridor_frame.image)
    n = len(D._cache)
    vpaccel.detect(corridor_frame.image)
    assert len(D._cache) == n


def test_backends_agree(corridor_frame):
    a = vpaccel.detect(corridor_frame.image, backend="reference")
    b = vpaccel.detect(corridor_frame.image, backend="warp", device="cpu")
    assert b.backend == "warp" and a.backend == "reference"
    np.testing.assert_allclose(a.vp, b.vp, atol=1e-6)


def test_cpu_and_cuda_agree(cuda_device, corridor_frame):
    a = vpaccel.detect(corridor_frame.image, backend="warp", device="cpu")
    b = vpaccel.detect(corridor_frame.image, backend="warp", device=cuda_device)
    np.testing.assert_allclose(a.lines, b.lines, atol=1e-6)
    np.testing.assert_allclose(a.vp, b.vp, atol=1e-6)


def test_gray_frames(corridor_frame):
    import cv2

    gray = cv2.cvtColor(corridor_frame.image, cv2.COLOR_BGR2GRAY)
    det = vpaccel.detect(gray)
    assert det.vp is not None


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("kind", ["blank", "noise", "one line", "parallel"])
def test_degenerate_frames_do_not_fail(rng, preset, kind):
    import cv2

    img = np.full((120, 200, 3), 90, np.uint8)
    if kind == "noise":
        img = rng.integers(0, 256, img.shape, dtype=np.uint8)
    elif kind == "one line":
        cv2.line(img, (10, 20), (190, 100), (255, 255, 255), 2)
    elif kind == "parallel":
        for y in range(10, 120, 25):
            cv2.line(img, (0, y), (199, y + 30), (255, 255, 255), 2)
    det = vpaccel.detect(img, preset=preset)
    assert det.vp is None or det.confidence < 0.5
    assert np.isfinite(det.confidence)
    assert np.isfinite(det.lines).all()


def test_camera_intrinsics_are_accepted(corridor_frame):
    cam = Camera.ardrone2(SHAPE[1], SHAPE[0])
    a = vpaccel.detect(corridor_frame.image, camera=cam.K)
    b = vpaccel.detect(corridor_frame.image, camera=(cam.fx, cam.cx, cam.cy))
    assert a.vp is not None and b.vp is not None


def test_bad_frames():
    det = Detector((40, 60, 3), backend="reference")
    with pytest.raises(ValueError, match=r"`frame` must have this detector's shape"):
        det.detect(np.zeros((40, 61, 3), np.uint8))
    with pytest.raises(TypeError, match=r"`frame`.*int32"):
        det.detect(np.zeros((40, 60, 3), np.int32))
    with pytest.raises(TypeError, match="`image`"):
        vpaccel.detect("frame.png")
    with pytest.raises(ValueError, match="`upto`.*'thresholding'"):
        det.run(np.zeros((40, 60, 3), np.uint8), upto="edges")
    st = det.run(np.zeros((40, 60, 3), np.uint8), upto="thresholding")
    assert "edges" in st.data and "lines" not in st.data


def test_bad_options():
    with pytest.raises(ValueError, match="`preset`"):
        Detector((40, 60, 3), preset="fast")
    with pytest.raises(ValueError, match="`backend`"):
        Detector((40, 60, 3), backend="torch")
    with pytest.raises(ValueError, match="`camera`"):
        Detector((40, 60, 3), camera=np.eye(2))
    with pytest.raises(ValueError, match="`shape`"):
        Detector((0, 60, 3))
    with pytest.raises(vpaccel.DeviceError, match="reference"):
        Detector((40, 60, 3), backend="reference", device="cuda")


def test_regression_graph_is_checked_as_a_flag():
    """Regression (hostile s7 #12): ``graph="no"`` was taken as ``bool("no") == True``."""
    for bad in ("no", "False", 1, 0.0):
        with pytest.raises(TypeError, match="`graph` must be True or False; got"):
            Detector((40, 60, 3), backend="warp", device="cpu", graph=bad)
    assert Detector((40, 60, 3), backend="warp", device="cpu", graph=np.bool_(False)).graph is False
    assert Detector((40, 60, 3), backend="warp", device="cpu", graph=None).graph is False  # (CPU default)


@pytest.mark.parametrize("backend", ["reference", "warp"])
def test_regression_gray_batches_and_big_endian_frames(corridor_frame, backend):
    """Regression (hostile s7 #12): a gray ``Detector((H, W, 1))`` refused a (B, H, W, 1)
    batch array but took a list of the same frames; ``detect`` refused big-endian frames
    (``>u2``, ``>f4``) that ``detect_batch`` of their stack took. Both take both now, with
    the answers of the native uint8 frames."""
    import cv2

    kw = dict(backend=backend) if backend == "reference" else dict(backend=backend, device="cpu", graph=True)
    g1 = cv2.cvtColor(corridor_frame.image, cv2.COLOR_BGR2GRAY)[:, :, None]
    gray = Detector(g1.shape, **kw)
    want = gray.detect(g1)
    got = gray.detect_batch(np.stack([g1, g1])) + gray.detect_batch([g1, g1]) + gray.detect_batch(np.stack([g1[..., 0]]))
    assert all(d.vp == want.vp and np.array_equal(d.lines, want.lines) for d in got)
    with pytest.raises(ValueError, match=r"`frames` must be \(B, 144, 256\) or \(B, 144, 256, 1\); got shape"):
        gray.detect_batch(np.stack([g1, g1])[..., [0, 0]])
    f = corridor_frame.image
    det = Detector(f.shape, **kw)
    want = det.detect(f)
    for big in ((f.astype(np.uint16) * 257).astype(">u2"), (f / 255.0).astype(">f4"), (f / 255.0).astype(">f8")):
        assert not big.dtype.isnative
        for d in [det.detect(big), vpaccel.detect(big, **{k: v for k, v in kw.items() if k != "graph"}),
                  *det.detect_batch([big, big]), *det.detect_batch(np.stack([big]).astype(big.dtype))]:
            assert d.vp == want.vp and np.array_equal(d.lines, want.lines)


# ----------------------------------------------------------------------------- buffer reuse


def _lines_frame():
    """Long straight edges: lines for both presets (the thesis's 250 votes included)."""
    import cv2

    img = np.full(SHAPE, 70, np.uint8)
    for y0, y1 in ((20, 60), (120, 80), (10, 140)):
        cv2.line(img, (0, y0), (255, y1), (230, 230, 230), 3)
    cv2.line(img, (0, 100), (255, 100), (20, 20, 20), 5)
    return img


def _public_hough(st):
    """The Hough stage through the public ops (which allocate their own arrays) on the
    products of ``st``'s earlier stages."""
    from vpaccel import hough, segments
    from vpaccel.stages import State, _hough_stage

    fresh = State(st.preset, st.frame, st.work_shape, camera=st.camera, device=st.device, data=dict(st.data))
    for key in ("segments", "points", "votes"):  # (the last two: a captured graph's device part)
        fresh.data.pop(key, None)
    _hough_stage(fresh, hough, segments)
    return fresh.data


def _assert_same_hough(got, want):
    assert np.array_equal(got["lines"].lines, want["lines"].lines)
    assert np.array_equal(got["lines"].votes, want["lines"].votes)
    assert ("segments" in got) == ("segments" in want)
    if "segments" in want:
        for a, b in zip(got["segments"], want["segments"]):
            assert np.array_equal(a, b)


class _AllocCounter:
    """Counts device and host allocations through Warp's allocators (``wp.empty``,
    ``wp.zeros``, ``wp.array`` copies, ``.numpy()`` of device arrays all go through them)."""

    def __init__(self, monkeypatch, device):
        import warp as wp

        self.n = 0
        devs = [wp.get_device(device), wp.get_device("cpu")]
        allocs = {}
        for d in devs:
            for pinned in (False, True):
                try:
                    a = d.get_allocator(pinned=pinned)
                except Exception:  # no pinned memory without a CUDA driver
                    continue
                if a is not None:
                    allocs[id(a)] = a
        for a in allocs.values():
            monkeypatch.setattr(a, "allocate", self._wrap(a.allocate))

    def _wrap(self, fn):
        def allocate(*args, **kw):
            self.n += 1
            return fn(*args, **kw)

        return allocate


# the two presets, and the host steps they skip: refinement, pixel (not sub-pixel) segments,
# a resized frame (lines scaled back to the input's pixels)
BUFFER_PRESETS = [PRESETS[k] for k in sorted(PRESETS)] + [
    Preset("refined", work_width=200, peak_threshold=15, refine=True),
    Preset("pixel segments", work_width=200, peak_threshold=15, max_lines=32, refine=True, segments=True,
           seg_subpixel=False),
]


@pytest.mark.parametrize("preset", BUFFER_PRESETS, ids=lambda p: p.name)
def test_hough_reuses_its_buffers(monkeypatch, device, corridor_frame, preset):
    """Two frames, twice each, on one detector: the Hough stage on the detector's buffers
    equals the public ops on fresh arrays every time, and no frame after the first
    allocates any memory through Warp."""
    frames = [corridor_frame.image, _lines_frame()]
    det = Detector(SHAPE, device=device, preset=preset, backend="warp")
    det.detect(frames[0])  # first frame: compiles and warms up
    counter = _AllocCounter(monkeypatch, device)
    found = []
    for frame in frames + frames:
        before = counter.n
        det.detect(frame)
        assert counter.n == before, "a frame allocated Warp memory"
        st = det.run(frame)
        monkeypatch.undo()  # the public ops allocate
        _assert_same_hough(st.data, _public_hough(st))
        found.append(len(st.data["lines"].lines))
        counter = _AllocCounter(monkeypatch, device)
    assert found[1] > 0  # the lines frame has lines on both presets
    assert found[:2] == found[2:]


@pytest.mark.parametrize("preset", BUFFER_PRESETS, ids=lambda p: p.name)
def test_hough_point_overflow_grows_the_list(device, corridor_frame, preset):
    """A frame with more edge pixels than the point list holds is redone with a list of
    every pixel: the results are the public ops' (which never cut the list)."""
    det = Detector(SHAPE, device=device, preset=preset, backend="warp")
    det._buffers.hough.grow(16)
    st = det.run(_lines_frame())
    n_edges = int(np.count_nonzero(st.data["edges"].numpy()))
    assert n_edges > 16
    h, w = det.work_shape
    assert det._buffers.hough.points.shape[1] == h * w  # (batch, capacity)
    _assert_same_hough(st.data, _public_hough(st))
    assert len(st.data["lines"].lines) > 0

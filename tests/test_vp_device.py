"""The robust VP on the device (vpaccel.vp_device): the host estimator's VP (within 1e-6 px),
inliers, confidence and sigma_px on synthetic line sets with exact ground truth and on the
segments of rendered corridors, on every device present and with Warp's cooperative CPU
blocks (many threads a block, as on a GPU); misuse refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel.confidence import device_quality, vp_quality
from vpaccel.vp import vp_robust

SHAPE = (324, 576)


def _line(angle: float, through) -> list:
    a, b = np.sin(angle), -np.cos(angle)
    return [a, b, -(a * through[0] + b * through[1])]


def _scene(rng, n_vp=(4, 30), n_vert=(0, 15), n_clutter=(0, 30)):
    """Lines through a VP (0.7 px noise), near-vertical lines, clutter; votes; a point on
    each line. Returns (lines, votes, points, vp)."""
    h, w = SHAPE
    vp = np.array([rng.uniform(100, w - 100), rng.uniform(60, h - 60)])
    rows = [_line(rng.uniform(0, np.pi), vp + rng.normal(0, 0.7, 2)) for _ in range(rng.integers(*n_vp))]
    rows += [_line(np.pi / 2 + rng.normal(0, 0.01), (rng.uniform(0, w), rng.uniform(0, h)))
             for _ in range(rng.integers(*n_vert))]
    rows += [_line(rng.uniform(0, np.pi), rng.uniform((0, 0), (w, h))) for _ in range(rng.integers(*n_clutter))]
    L = np.array(rows)
    P = rng.uniform((0, 0), (w, h), (len(L), 2))
    P -= ((P * L[:, :2]).sum(1) + L[:, 2])[:, None] * L[:, :2]  # onto the lines
    return L, rng.uniform(1, 50, len(L)).round(), P, vp


def _assert_same(a, b, tol_px=1e-6):
    assert (a.vp is None) == (b.vp is None)
    assert a.inliers.shape == b.inliers.shape
    if a.vp is None:
        return
    assert np.hypot(*np.subtract(a.vp, b.vp)) < tol_px
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert a.confidence == pytest.approx(b.confidence, abs=1e-9)
    assert (a.sigma_px is None) == (b.sigma_px is None)
    if a.sigma_px is not None:
        assert a.sigma_px == pytest.approx(b.sigma_px, rel=1e-6)
    for key in ("n_inliers", "share", "spread", "scale"):
        assert a.info[key] == pytest.approx(b.info[key], rel=1e-9, abs=1e-12), key
    assert len(a.info["dominant"]) == len(b.info["dominant"])


@pytest.fixture(scope="module")
def workspaces():
    from vpaccel.vp_device import VPWorkspace

    cache = {}

    def get(device):
        if device not in cache:
            cache[device] = VPWorkspace.allocate(256, device=device, max_pair_lines=48)
        return cache[device]

    return get


def test_device_vp_equals_the_host_estimator(device, workspaces):
    from vpaccel.vp_device import device_vp

    rng = np.random.default_rng(5)
    found = 0
    for _ in range(40):
        L, votes, P, vp = _scene(rng)
        host = vp_robust(L, votes, points=P, image_shape=SHAPE, max_pair_lines=48)
        dev = device_vp(L, votes, points=P, image_shape=SHAPE, workspace=workspaces(device), max_pair_lines=48)
        _assert_same(host, dev)
        found += dev.vp is not None and np.hypot(*np.subtract(dev.vp, vp)) < 2.0
    assert found >= 30  # and it is the true VP (exact ground truth), not only the host's answer


def test_more_lines_than_the_consensus_threads_give_the_host_estimate(device):
    """More lines than ``RHO_LINES``: each consensus thread loops over several lines."""
    from vpaccel.kernels import vp as kv
    from vpaccel.vp_device import VPWorkspace, device_vp

    rng = np.random.default_rng(8)
    ws = VPWorkspace.allocate(3 * kv.RHO_LINES, device=device, max_pair_lines=48)
    for _ in range(3):
        L, votes, P, vp = _scene(rng, n_vp=(300, 400), n_clutter=(300, 360))
        assert len(L) > 2 * kv.RHO_LINES
        host = vp_robust(L, votes, points=P, image_shape=SHAPE, max_pair_lines=48)
        _assert_same(host, device_vp(L, votes, points=P, image_shape=SHAPE, workspace=ws, max_pair_lines=48))
        assert host.vp is not None and np.hypot(*np.subtract(host.vp, vp)) < 2.0


@pytest.mark.parametrize("options", [dict(), dict(n_vps=1, chi=2.0), dict(min_inliers=6, forward_radius=0.4),
                                     dict(sigma_px=3.0, sigma_deg=1.0, min_scale=0.5, forward_share=0.9)])
def test_device_vp_follows_the_options(device, workspaces, options):
    from vpaccel.vp_device import device_vp

    rng = np.random.default_rng(11)
    for _ in range(10):
        L, votes, P, _ = _scene(rng)
        host = vp_robust(L, votes, points=P, image_shape=SHAPE, max_pair_lines=48, **options)
        _assert_same(host, device_vp(L, votes, points=P, image_shape=SHAPE, workspace=workspaces(device),
                                     max_pair_lines=48, **options))


def test_default_points_and_votes_and_few_lines(device, workspaces):
    from vpaccel.vp_device import device_vp

    ws = workspaces(device)
    rng = np.random.default_rng(3)
    L, _, _, _ = _scene(rng, n_clutter=(0, 3))
    _assert_same(vp_robust(L, image_shape=SHAPE, max_pair_lines=48), device_vp(L, image_shape=SHAPE, workspace=ws))
    for n in (0, 1):  # fewer than two lines: no VP, one inlier flag per line
        est = device_vp(L[:n], image_shape=SHAPE, workspace=ws)
        assert est.vp is None and est.inliers.shape == (n,) and est.confidence == 0.0
    par = np.array([[0.0, 1.0, -10.0 * k] for k in range(1, 6)])  # parallel: the VP at infinity, not forward
    _assert_same(vp_robust(par, image_shape=SHAPE), device_vp(par, image_shape=SHAPE, workspace=ws))


@pytest.mark.parametrize("block_dim", [32, 128])
def test_many_threads_a_block_give_the_same_vp(workspaces, monkeypatch, block_dim):
    """Warp's cooperative CPU blocks run the solve with BLOCK_DIM threads sharing out the
    lines and pairs, as on a GPU (fewer lines than threads, and more): the same VP as one
    thread and as the host."""
    import warp as wp

    from vpaccel import vp_device
    from vpaccel.vp_device import VPWorkspace, device_vp

    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    monkeypatch.setattr(vp_device, "BLOCK_DIM", block_dim)
    ws = VPWorkspace.allocate(128, device="cpu", max_pair_lines=24)
    rng = np.random.default_rng(8 + block_dim)
    for _ in range(3):
        L, votes, P, _ = _scene(rng, n_vp=(6, 40), n_clutter=(5, 50))
        host = vp_robust(L, votes, points=P, image_shape=SHAPE, max_pair_lines=24)
        _assert_same(host, device_vp(L, votes, points=P, image_shape=SHAPE, workspace=ws, max_pair_lines=24))


def test_the_smallest_eigenvector_matches_lapack():
    import warp as wp

    from vpaccel.kernels import vp as kv

    @wp.kernel
    def eig(m: wp.array(dtype=wp.mat33d), out: wp.array(dtype=wp.vec3d)):
        i = wp.tid()
        e, _frame, _mid, _hi = kv.smallest_eigvec(m[i], wp.identity(3, dtype=wp.float64))
        out[i] = e

    rng = np.random.default_rng(0)
    A = rng.normal(size=(200, 3, 3))
    M = A @ A.transpose(0, 2, 1)
    for i in range(50):  # near-singular, as the IRLS normal matrix of nearly concurrent lines
        Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        M[i] = Q @ np.diag([3.0, 10.0 ** rng.uniform(-3, 1), 10.0 ** rng.uniform(-12, -6)]) @ Q.T
    out = wp.zeros(len(M), dtype=wp.vec3d, device="cpu")
    wp.launch(eig, dim=len(M), inputs=[wp.array(M, dtype=wp.mat33d, device="cpu")], outputs=[out], device="cpu")
    ref = np.linalg.eigh(M)[1][:, :, 0]
    got = out.numpy()
    assert np.abs(np.abs((ref * got).sum(1)) - 1.0).max() < 1e-12


def test_segments_vp_on_rendered_corridors_equals_the_host(device):
    """The detector's inputs: segments of device lines, never read back for the VP."""
    from vpaccel import hough as H
    from vpaccel import segments as S
    from vpaccel.vp_device import VPWorkspace, segments_vp

    from test_device_lines import _corridor, _edges

    import cv2

    for seed in (1, 4, 7):
        gray = cv2.cvtColor(_corridor(seed), cv2.COLOR_BGR2GRAY)
        e, gx, gy = _edges(gray)
        h, w = e.shape
        hws = H.HoughWorkspace.allocate((h, w), device=device, method="dual", gradients=True, max_lines=48)
        sws = S.SegmentWorkspace.allocate((h, w), device=device, max_lines=48)
        vws = VPWorkspace.allocate(sws.fits.out_lines.shape[-1], device=device, max_pair_lines=48)
        pts = H.compact_edges(e, gx=gx, gy=gy, workspace=hws)
        votes = H.hough_dual(pts.points, (h, w), count=pts.count, grads=pts.grads, gate_deg=4.0, workspace=hws)
        dl = H.device_lines(votes, threshold=25, radius=2, max_lines=48, workspace=hws)
        seg = S.line_segments(dl, pts.points, (h, w), count=pts.count, grads=pts.grads, gx=gx, gy=gy,
                              workspace=sws)
        host = vp_robust(seg.lines, np.sqrt(seg.lengths * seg.weights), points=seg.midpoints, image_shape=(h, w),
                         max_pair_lines=48)
        dev = segments_vp(sws, image_shape=(h, w), workspace=vws, max_pair_lines=48, work_scale=0.5)
        assert host.vp is not None
        _assert_same(host, dev)
        # the calibrated confidence from features computed on the device
        want = vp_quality(host.vp, seg.lines, seg.counts, work_scale=0.5)
        got = device_quality(*dev.info["quality_features"], dev.vp, seg.lines, work_scale=0.5)
        assert got.n_support == want.n_support and got.confidence == pytest.approx(want.confidence, abs=1e-9)
        assert got.sigma_px == pytest.approx(want.sigma_px, rel=1e-9)
        np.testing.assert_allclose(got.cov, want.cov, rtol=1e-9)


def test_device_vp_misuse_is_refused_by_name(workspaces):
    from vpaccel.vp_device import VPWorkspace, device_vp

    ws = workspaces("cpu")
    L = np.array([[1.0, 0.0, -5.0], [0.0, 1.0, -7.0], [0.6, 0.8, -3.0]])
    with pytest.raises(TypeError, match="workspace"):
        device_vp(L, image_shape=SHAPE, workspace=None)
    with pytest.raises(ValueError, match="image_shape"):
        device_vp(L, image_shape=None, workspace=ws)
    with pytest.raises(TypeError, match="camera"):
        device_vp(L, image_shape=SHAPE, workspace=ws, camera=np.eye(3))
    with pytest.raises(ValueError, match="max_pair_lines"):
        device_vp(L, image_shape=SHAPE, workspace=ws, max_pair_lines=80)  # the workspace's 48
    with pytest.raises(ValueError, match="holds 256"):
        device_vp(np.tile(L, (100, 1)), image_shape=SHAPE, workspace=ws)
    with pytest.raises(ValueError, match="points"):
        device_vp(L, image_shape=SHAPE, points=np.zeros((2, 2)), workspace=ws)
    with pytest.raises(ValueError, match="votes"):
        device_vp(L, [1.0, -1.0, 2.0], image_shape=SHAPE, workspace=ws)
    with pytest.raises(ValueError, match="capacity"):
        VPWorkspace.allocate(1, device="cpu")


def test_detector_frames_with_cooperative_blocks_equal_the_twins(monkeypatch):
    """The default detector's captured frame (Warp CPU graph) with the solve's block of
    threads, as on a GPU: the OpenCV/numpy twins' VP."""
    import warp as wp

    import vpaccel
    from test_device_lines import _corridor

    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    frames = [_corridor(s) for s in (2, 5)]
    det = vpaccel.Detector(frames[0].shape, backend="warp", device="cpu", graph=True)
    ref = vpaccel.Detector(frames[0].shape, backend="reference")
    for f in frames + frames[:1]:  # the first frame captures, the others replay
        a, b = det.detect(f), ref.detect(f)
        assert a.vp is not None and np.allclose(a.vp, b.vp, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.inliers, b.inliers)
        assert a.confidence == pytest.approx(b.confidence, abs=1e-9)


def test_a_device_that_refuses_the_vp_kernels_falls_back_to_the_host(monkeypatch):
    """A launch error of the device VP (a device without the solve's resources): one
    warning, then the host VP, the same answer as the twins."""
    import vpaccel
    from vpaccel import vp_device
    from test_device_lines import _corridor

    def refuse(*a, **k):
        raise RuntimeError("too many resources requested for launch")

    monkeypatch.setattr(vp_device, "segments_vp", refuse)
    frames = [_corridor(s) for s in (3, 4)]
    ref = vpaccel.Detector(frames[0].shape, backend="reference")
    for graph in (True, False):
        det = vpaccel.Detector(frames[0].shape, backend="warp", device="cpu", graph=graph)
        with pytest.warns(RuntimeWarning, match="VP could not run on the device"):
            a = det.detect(frames[0])
        assert det._buffers.vp is None
        b = det.detect(frames[1])  # no second warning: the host VP from now on
        for got, f in ((a, frames[0]), (b, frames[1])):
            assert np.allclose(got.vp, ref.detect(f).vp, rtol=0, atol=1e-9)


def test_warp_inputs_stay_on_the_device(device, workspaces):
    """Lines, votes and points as Warp arrays on the workspace's device (both layouts): the
    numpy inputs' estimate, with no read-back of the inputs."""
    import warp as wp

    from vpaccel.vp_device import device_vp

    ws = workspaces(device)
    rng = np.random.default_rng(21)
    L, votes, P, _ = _scene(rng)
    want = device_vp(L, votes, points=P, image_shape=SHAPE, workspace=ws)
    for lay in ("vec", "rows"):
        wl = wp.array(L, dtype=wp.vec3d if lay == "vec" else wp.float64, device=device)
        wpnt = wp.array(P, dtype=wp.vec2d if lay == "vec" else wp.float64, device=device)
        got = device_vp(wl, wp.array(votes, dtype=wp.float64, device=device), points=wpnt, image_shape=SHAPE,
                        workspace=ws)
        _assert_same(want, got, tol_px=0.0 + 1e-12)
    with pytest.raises(TypeError, match="points"):
        device_vp(wl, wp.array(votes, dtype=wp.float64, device=device), points=P, image_shape=SHAPE, workspace=ws)
    with pytest.raises(TypeError, match="votes"):
        device_vp(wl, wp.array(votes, dtype=wp.float32, device=device), points=wpnt, image_shape=SHAPE,
                  workspace=ws)
    with pytest.raises(ValueError, match="one row per line"):
        device_vp(wl, wp.array(votes[:-1], dtype=wp.float64, device=device), points=wpnt, image_shape=SHAPE,
                  workspace=ws)


# ----------------------------------------------------------------------------- property: any line set

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def _line_sets(draw):
    """Line sets from empty to 80 lines: exactly concurrent families (exact ties between
    pairs), parallel families (VPs at infinity), duplicated lines, horizontal and vertical
    lines, clutter; integer votes with zeros; points on the lines or none."""
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    h, w = SHAPE
    rows = []
    for _ in range(draw(st.integers(0, 3))):  # concurrent families, exact or noisy
        vp = rng.uniform((-200, -200), (w + 200, h + 200))
        noise = draw(st.sampled_from([0.0, 0.0, 0.5, 2.0]))
        rows += [_line(rng.uniform(0, np.pi), vp + rng.normal(0, noise, 2) if noise else vp)
                 for _ in range(draw(st.integers(2, 20)))]
    for _ in range(draw(st.integers(0, 2))):  # parallel families
        ang = draw(st.sampled_from([0.0, np.pi / 2, float(rng.uniform(0, np.pi))]))
        rows += [_line(ang, rng.uniform((0, 0), (w, h))) for _ in range(draw(st.integers(2, 8)))]
    rows += [_line(rng.uniform(0, np.pi), rng.uniform((0, 0), (w, h))) for _ in range(draw(st.integers(0, 20)))]
    L = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if len(L) and draw(st.booleans()):  # duplicates
        L = np.vstack([L, L[rng.integers(0, len(L), draw(st.integers(1, 5)))]])
    L = L[:80]
    votes = rng.integers(0, 50, len(L)).astype(np.float64) if draw(st.booleans()) else None
    P = None
    if draw(st.booleans()) and len(L):
        P = rng.uniform((0, 0), (w, h), (len(L), 2))
        P -= ((P * L[:, :2]).sum(1) + L[:, 2])[:, None] * L[:, :2]
    return L, votes, P


@settings(max_examples=int(__import__("os").environ.get("VPACCEL_PROPERTY_EXAMPLES", "6")) * 10, deadline=None,
          derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(case=_line_sets())
def test_any_line_set_gives_the_host_estimate(case, workspaces):
    from vpaccel.vp_device import device_vp

    L, votes, P = case
    host = vp_robust(L, votes, points=P, image_shape=SHAPE, max_pair_lines=48)
    dev = device_vp(L, votes, points=P, image_shape=SHAPE, workspace=workspaces("cpu"))
    _assert_same(host, dev, tol_px=1e-6)


def test_the_device_defaults_are_vp_robusts():
    """device_vp's option defaults are vp_robust's (written out once more in vp_device: a
    change to one must reach the other)."""
    import inspect

    from vpaccel import vp_device

    sig = inspect.signature(vp_robust).parameters
    assert vp_device._DEFAULTS == {k: sig[k].default for k in vp_device._DEFAULTS}
    assert set(vp_device._OPTIONS) - {"max_pair_lines"} <= set(vp_device._DEFAULTS)


def test_a_batch_of_points_in_pixels_equals_the_host_estimators_conversion():
    """``vp_device._pixel_points`` (a batch's VPs and dominant VPs in one go) gives what the
    host estimator's ``_pixels_of`` gives each point, bit for bit: finite points, points at
    infinity (W = 0) with either sign, X = 0 at infinity, negative W."""
    from vpaccel.vp import _pixels_of
    from vpaccel.vp_device import _pixel_points

    rng = np.random.default_rng(7)
    v = rng.normal(size=(40, 4, 3))
    v[:5, :, 2] = 0.0  # at infinity
    v[5:8, :, :2] = 0.0  # on the axis (only W)
    v[8:10, :, 0] = 0.0
    v[8:10, :, 2] = 0.0  # at infinity along Y
    v[10:14] *= -1.0
    centre, scale = (288.25, 161.5), 0.003125
    got = _pixel_points(v, centre, scale)
    want = np.array([[_pixels_of(p, np.array(centre), scale) for p in row] for row in v])
    np.testing.assert_array_equal(got, want)
    assert np.all(got[..., 2] >= 0)

"""The public Hough and segment ops with a workspace (preallocated arrays, pinned read-back)
give what they give without one, on every device present; misuse is refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from vpaccel import hough as H
from vpaccel import segments as S
from vpaccel.devices import DeviceError, init


@pytest.fixture(scope="module")
def images():
    """Edges and gradients of a frame with long lines, a textured patch and a blank band."""
    import cv2

    rng = np.random.default_rng(11)
    img = np.full((120, 200), 60, np.uint8)
    for (x0, y0, x1, y1) in ((0, 10, 199, 70), (0, 110, 199, 30), (40, 0, 90, 119), (0, 60, 199, 62)):
        cv2.line(img, (x0, y0), (x1, y1), 220, 2)
    img[80:110, 120:180] = rng.integers(0, 255, (30, 60), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (5, 5), 0)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1)
    edges = ((np.hypot(gx, gy) > 60) * 255).astype(np.uint8)
    return edges, gx, gy


def _dev(a, device):
    wp = init()
    return wp.array(a, device=device)


def _host(x):
    return x.numpy() if hasattr(x, "numpy") and not isinstance(x, np.ndarray) else x


@pytest.mark.parametrize("capacity, prefetch", [(None, H.PEAK_PREFETCH), (64, H.PEAK_PREFETCH), (None, 1)])
def test_dual_chain_equals_the_allocating_ops(device, images, capacity, prefetch, monkeypatch):
    """(prefetch 1: the candidate tables need the second read-back)"""
    monkeypatch.setattr(H, "PEAK_PREFETCH", prefetch)
    edges, gx, gy = images
    ws = H.HoughWorkspace.allocate(edges.shape, device=device, capacity=capacity, max_lines=16)
    e, x, y = (_dev(a, device) for a in images)
    pts = H.compact_edges(e, gx=x, gy=y, workspace=ws)
    ref = H.compact_edges(e, gx=x, gy=y)
    n = int(ref.count.numpy()[0])
    assert pts.points is ws.points0 and int(pts.count.numpy()[0]) == n
    m = min(n, ws.capacity)
    assert np.array_equal(pts.points.numpy()[:m], ref.points.numpy()[:m])
    kw = dict(threshold=15, radius=2, max_lines=16, gate_deg=4.0, refine=True)
    got = H.hough_lines(pts.points, edges.shape, count=pts.count, grads=pts.grads, workspace=ws, **kw)
    if capacity is not None and n > capacity:  # the list overflowed: empty, flagged, and it grows
        assert ws.overflowed and len(got.lines) == 0
        ws.grow()
        pts = H.compact_edges(e, gx=x, gy=y, workspace=ws)
        got = H.hough_lines(pts.points, edges.shape, count=pts.count, grads=pts.grads, workspace=ws, **kw)
    assert not ws.overflowed and ws.total == n
    want = H.hough_lines(ref.points, edges.shape, count=ref.count, grads=ref.grads, **kw)
    assert len(want.lines) > 3
    for a, b in zip(got, want):
        assert np.array_equal(a, b)
    seg_ws = S.SegmentWorkspace.allocate(edges.shape, device=device, max_lines=16)
    skw = dict(gx=x, gy=y, scale=1.0)
    sg = S.line_segments(got, pts.points, edges.shape, count=pts.count, grads=pts.grads, workspace=seg_ws, **skw)
    sw = S.line_segments(want, ref.points, edges.shape, count=ref.count, grads=ref.grads, **skw)
    assert len(sw.lines) > 3
    for a, b in zip(sg, sw):
        assert np.array_equal(a, b)


def test_votes_and_peaks_land_in_the_workspace(device, images):
    edges = images[0]
    ws = H.HoughWorkspace.allocate(edges.shape, device=device)
    pts = H.compact_edges(_dev(edges, device), workspace=ws)
    votes = H.hough_dual(pts.points, edges.shape, count=pts.count, workspace=ws)
    assert votes.shallow is ws.acc0[0] and votes.steep is ws.acc0[1]
    ref = H.hough_dual(np.argwhere(edges)[:, ::-1].astype(np.int32), edges.shape, device=device)
    assert np.array_equal(votes.shallow.numpy(), ref.shallow) and np.array_equal(votes.steep.numpy(), ref.steep)
    for s, acc in enumerate(votes[:2]):
        got = H.hough_peaks(acc, threshold=20, workspace=ws)
        want = H.hough_peaks(_host(acc), threshold=20, device=device)
        for a, b in zip(got, want):
            assert np.array_equal(a, b)
    lines = H.lines_from_votes(votes, pts.points, count=pts.count, threshold=20, max_lines=8, refine=False,
                               workspace=ws)
    want = H.hough_lines(pts.points, edges.shape, count=pts.count, threshold=20, max_lines=8, refine=False)
    assert np.array_equal(lines.lines, want.lines) and len(lines.lines) > 0


def test_polar_in_a_workspace(device, images):
    edges = images[0]
    ws = H.HoughWorkspace.allocate(edges.shape, device=device, method="polar")
    got = H.hough_polar(_dev(edges, device), workspace=ws)
    want = H.hough_polar(edges, device=device)
    assert got.votes is ws.acc0[0] and np.array_equal(got.votes.numpy(), want.votes)
    pk = H.hough_peaks(got.votes, threshold=40, workspace=ws)
    assert np.array_equal(pk.cells, H.hough_peaks(want.votes, threshold=40, device=device).cells)
    assert ws.total == int(np.count_nonzero(edges))


def test_misuse_is_refused_by_name(images):
    edges, gx, gy = images
    ws = H.HoughWorkspace.allocate(edges.shape, device="cpu", gradients=False)
    with pytest.raises(TypeError, match="`workspace` must be a HoughWorkspace"):
        H.compact_edges(edges, workspace=object())
    with pytest.raises(ValueError, match="`workspace` is for images of shape"):
        H.compact_edges(edges[:-1], workspace=ws)
    with pytest.raises(ValueError, match="keeps gradients"):
        H.compact_edges(edges, gx=gx, gy=gy, workspace=ws)
    pts = H.compact_edges(edges, workspace=ws)
    with pytest.raises(TypeError, match="`points` with a `workspace` must be Warp"):
        H.hough_dual(np.zeros((3, 2), np.int32), edges.shape, workspace=ws)
    with pytest.raises(ValueError, match="dual geometry"):
        H.hough_dual(pts.points, edges.shape, count=pts.count, slope_steps=64, workspace=ws)
    with pytest.raises(ValueError, match="an accumulator of this `workspace`"):
        H.hough_peaks(np.zeros((5, 5), np.int32), workspace=ws)
    with pytest.raises(ValueError, match="polar geometry"):
        H.hough_polar(edges, workspace=H.HoughWorkspace.allocate(edges.shape, device="cpu", method="polar",
                                                                  rho=2.0), rho=1.0)
    with pytest.raises(ValueError, match="`method`"):
        H.HoughWorkspace.allocate(edges.shape, method="probabilistic")
    seg_ws = S.SegmentWorkspace.allocate(edges.shape, device="cpu", max_lines=2)
    lines = np.array([[0.0, 1.0, -10.0], [0.0, 1.0, -20.0], [1.0, 0.0, -30.0]])
    with pytest.raises(ValueError, match="holds 2 lines"):
        S.line_segments(lines, pts.points, edges.shape, count=pts.count, workspace=seg_ws)
    with pytest.raises(TypeError, match="SegmentWorkspace"):
        S.line_segments(lines, pts.points, edges.shape, count=pts.count, workspace=ws)


@pytest.mark.cuda
def test_workspace_on_another_device_is_refused(images, cuda_device):
    edges = images[0]
    ws = H.HoughWorkspace.allocate(edges.shape, device=cuda_device)
    with pytest.raises(DeviceError):
        H.compact_edges(_dev(edges, "cpu"), workspace=ws)


def test_packed_arrays_are_disjoint_aligned_zeroed_views_read_back_together(device):
    """``devices.packed_arrays``: each view starts on 16 bytes, none overlaps another, all
    start zeroed and live in the owner; a HostMirror of them reads what kernels wrote."""
    import warp as wp

    from vpaccel.devices import HostMirror, packed_arrays

    specs = {"a": (3, wp.int32), "b": (5, wp.vec3d), "c": ((4, 2), wp.float32), "d": (1, wp.int64)}
    owner, views = packed_arrays(specs, device)
    spans = []
    for name, (shape, dtype) in specs.items():
        v = views[name]
        assert v.dtype == dtype and v.shape == ((shape,) if isinstance(shape, int) else shape)
        off = v.ptr - owner.ptr
        size = v.size * wp.types.type_size_in_bytes(dtype)
        assert off % 16 == 0 and 0 <= off and off + size <= owner.shape[0]
        spans.append((off, off + size))
        assert not v.numpy().any()
    spans.sort()
    assert all(e <= s for (_, e), (s, _) in zip(spans, spans[1:]))
    views["a"].fill_(7)
    views["c"].fill_(1.5)
    mirror = HostMirror({}, packed=(owner, views))
    a, c, b = mirror.fetch(("a", 3), ("c", 4), ("b", 5))
    assert a.tolist() == [7, 7, 7] and np.all(c == 1.5) and not b.any()

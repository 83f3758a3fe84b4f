"""Frames without a corridor (vpaccel.sim.negatives) and the confidence on them.

The generator is checked for determinism and for what it promises to draw (isotropic
noise and texture, parallel families for the grids); the ``directions`` feature against
an independent float64 count (the connected components of "within 2 degrees"); the
device path's completion of the features against the host's; and, as a regression test
of the fit, that held-out negative frames (seed 3: neither the fit's seed 1 nor the
check's seed 2) get a low confidence. Before the negatives were fitted on, 19 % of such
frames got a confidence above 0.5 on the default preset (README, "Confidence").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel.confidence import (DEVICE_FEATURES, MODEL, calibrate, device_quality, directions, features,
                                quality_of, vp_quality, work_scale)
from vpaccel.sim.negatives import NEGATIVE_KINDS, negative_frame, negative_frames

SMALL = (72, 128)


def _components(angles_deg: np.ndarray, tol_deg: float = 2.0) -> int:
    """Connected components of "directions within ``tol_deg`` (modulo 180)", by union-find
    over every pair: an independent count of distinct directions."""
    n = len(angles_deg)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            d = abs(angles_deg[i] - angles_deg[j]) % 180.0
            if min(d, 180.0 - d) <= tol_deg:
                parent[root(i)] = root(j)
    return len({root(i) for i in range(n)})


def test_generator_is_deterministic_and_cycles_the_kinds():
    a, b = negative_frames(16, 5, shape=SMALL), negative_frames(16, 5, shape=SMALL)
    assert [f.kind for f in a] == list(NEGATIVE_KINDS) * 2
    for f, g in zip(a, b):
        assert f.id == g.id and f.tags == g.tags and np.array_equal(f.image, g.image)
        assert f.image.shape == SMALL + (3,) and f.image.dtype == np.uint8
    other = negative_frames(16, 6, shape=SMALL)
    assert not any(np.array_equal(f.image, g.image) for f, g in zip(a, other))
    assert np.array_equal(negative_frame(5, 9, shape=SMALL).image, a[9].image)  # (seed, index) alone decides
    assert negative_frame(5, 0, shape=SMALL, kind="grid").kind == "grid"
    assert any("jpeg" in f.tags for f in a) and not all("jpeg" in f.tags for f in a)
    with pytest.raises(ValueError, match="kind"):
        negative_frame(5, 0, kind="corridor")
    with pytest.raises(TypeError, match="seed"):
        negative_frame(1.5, 0)


def _gradients(img: np.ndarray) -> tuple:
    """Central differences of the first channel, float64, without the 2 px border."""
    g = img[..., 0].astype(np.float64)
    gx, gy = np.zeros_like(g), np.zeros_like(g)
    gx[:, 1:-1], gy[1:-1] = (g[:, 2:] - g[:, :-2]) / 2, (g[2:] - g[:-2]) / 2
    return gx[2:-2, 2:-2], gy[2:-2, 2:-2]


@pytest.mark.parametrize("kind", ["gaussian-noise", "uniform-noise", "blurred-noise", "fractal", "wall"])
def test_noise_and_texture_have_no_dominant_direction(kind):
    """The structure tensor of the whole frame is nearly isotropic: no family of edges."""
    for i in range(4):
        gx, gy = _gradients(negative_frame(11, i, kind=kind).image)
        a, b, d = (gx * gx).mean(), (gx * gy).mean(), (gy * gy).mean()
        lo, hi = np.linalg.eigvalsh(np.array([[a, b], [b, d]]))
        assert lo / hi > 0.75, (kind, i, lo / hi)


def test_grids_are_parallel_families():
    """A grid's edges run in two directions 90 degrees apart (vanishing points at infinity):
    most of the coherent gradient energy (local structure tensor, orientation modulo 90
    degrees) lies within 4 degrees of one direction (0.1 for edges of any direction)."""
    import cv2

    for i in range(8):
        g = negative_frame(11, i, kind="grid").image[..., 0].astype(np.float64)
        gx, gy = cv2.Sobel(g, cv2.CV_64F, 1, 0), cv2.Sobel(g, cv2.CV_64F, 0, 1)
        a, b, d = (cv2.GaussianBlur(v, (0, 0), 1.5) for v in (gx * gx, gx * gy, gy * gy))
        energy, rad = (a + d) / 2, np.hypot((a - d) / 2, b)
        edge = (rad > 0.8 * energy) & (energy > 0.05 * energy.max())  # coherent: an edge, not a corner
        ang = (0.5 * np.degrees(np.arctan2(2 * b, a - d)))[edge] % 90.0
        hist = np.bincount(ang.astype(int) % 90, weights=energy[edge], minlength=90)
        peak = int(np.argmax(hist))
        near = sum(hist[(peak + k) % 90] for k in range(-4, 5)) / hist.sum()
        assert near > 0.6, (i, near)


def test_directions_against_an_independent_count(rng):
    for n in (0, 1, 2, 5, 30):
        for _ in range(20):
            ang = rng.uniform(0, 360, n)
            if n and rng.random() < 0.5:  # near-copies: broken and doubled edges
                ang = np.concatenate([ang, ang[: n // 2 + 1] + rng.normal(0, 0.7, n // 2 + 1)])
            normals = np.column_stack([np.cos(np.radians(ang)), np.sin(np.radians(ang))]) * rng.uniform(0.5, 2)
            assert directions(normals) == _components(ang), ang
    edge = np.radians([0.5, 179.0, 90.0])  # 0.5 and 179 are 1.5 degrees apart modulo 180
    assert directions(np.column_stack([np.cos(edge), np.sin(edge)])) == 2


def _lines_through(vp, angles_deg, offsets=None):
    a = np.radians(angles_deg)
    n = np.column_stack([np.sin(a), -np.cos(a)])
    c = -(n @ np.asarray(vp, float)) + (0 if offsets is None else offsets)
    return np.column_stack([n, c])


def test_feature_counts_directions_of_the_support_only():
    """Ten collinear segments on two lines through the VP (two grid lines crossing) are two
    directions; lines that miss the VP by more than 2 working px do not count."""
    names = list(MODEL["names"])
    vp = (200.0, 120.0)
    crossing = _lines_through(vp, [30] * 5 + [120] * 5, np.linspace(-0.3, 0.3, 10))
    far = _lines_through(vp, [60, 75, 150], np.array([5.0, -8.0, 30.0]))
    L = np.vstack([crossing, far])
    x, sup, _ = features(vp, L, np.full(len(L), 40))
    assert sup.sum() == 10 and x[names.index("directions")] == pytest.approx(math.log1p(2))
    d = np.abs(L @ np.array([vp[0], vp[1], 1.0])) / np.hypot(L[:, 0], L[:, 1])  # float64, independently
    assert x[-1] == pytest.approx(math.log1p(_components(np.degrees(np.arctan2(L[d < 2, 1], L[d < 2, 0])))))
    spread = _lines_through(vp, [15, 35, 60, 80, 100, 125, 150, 170])
    y, _, _ = features(vp, spread, np.full(8, 40))
    assert y[-1] == pytest.approx(math.log1p(8))
    assert vp_quality(vp, spread, np.full(8, 40)).confidence > vp_quality(vp, L, np.full(len(L), 40)).confidence


def test_device_completion_equals_the_host_features(rng):
    """``device_quality`` (the device's first features, completed on the host) gives what
    ``vp_quality`` gives; a model of the wrong length is refused."""
    vp = np.array([260.0, 150.0])
    L = _lines_through(vp, rng.uniform(0, 180, 12), rng.normal(0, 1.5, 12))
    L = np.vstack([L, rng.normal(size=(20, 3)) * [1, 1, 300]])
    votes = rng.integers(5, 200, len(L))
    for ws in (1.0, 0.5):
        x, sup, cov = features(vp, L, votes, work_scale=ws)
        want = vp_quality(vp, L, votes, work_scale=ws)
        got = device_quality(x[:DEVICE_FEATURES].tolist(), cov, int(sup.sum()), tuple(vp), L, work_scale=ws)
        assert got.confidence == pytest.approx(want.confidence, abs=1e-12) and got.n_support == want.n_support
        assert got.sigma_px == pytest.approx(want.sigma_px, rel=1e-12)
    assert device_quality(x[:DEVICE_FEATURES], cov, 3, None, L, work_scale=1.0).confidence == 0.0
    with pytest.raises(ValueError, match="features"):
        quality_of(x[:DEVICE_FEATURES], cov, 3)


def test_held_out_negative_frames_get_a_low_confidence():
    """A regression test of the fit: 2 frames of every kind (seed 3), both presets, with and
    without the camera: every confidence under 0.5, the mean under 0.1."""
    import vpaccel
    from vpaccel.camera import Camera

    K = Camera.ardrone2(576, 324).K
    conf = []
    for f in negative_frames(2 * len(NEGATIVE_KINDS), 3):
        for preset in ("default", "thesis"):
            for cam in (None, K):
                d = vpaccel.detect(f.image, preset=preset, camera=cam, backend="reference")
                assert d.vp is None or d.confidence < 0.5, (f.id, preset, cam is None, d.confidence)
                conf.append(d.confidence)
    assert np.mean(conf) < 0.1, np.mean(conf)


def test_warp_path_gives_the_host_confidence(monkeypatch):
    """On Warp's CPU device the default preset's confidence comes from the device's
    features completed on the host; it equals the host's calibration of the same lines."""
    import vpaccel
    import vpaccel.detector as D
    from vpaccel.camera import Camera, Pose
    from vpaccel.sim import Corridor, render_frame

    calls = []
    real = D._completed  # (the detector's call of device_quality's body)
    monkeypatch.setattr(D, "_completed", lambda *a, **k: calls.append(1) or real(*a, **k))
    h, w = SMALL
    frame = render_frame(Corridor(seed=3), Camera.ardrone2(w, h), Pose(x=3.0, z=1.0), device="cpu")
    images = [np.ascontiguousarray(np.asarray(frame.image)[..., :3])]
    images += [negative_frame(4, i, shape=SMALL).image for i in (2, 5, 7)]  # texture, clutter, shapes
    det = vpaccel.Detector(SMALL + (3,), backend="warp", device="cpu")
    found = 0
    for img in images:
        d = det.detect(img)
        host = calibrate(d, work_scale=work_scale("default", img.shape))
        assert d.confidence == pytest.approx(host.confidence, abs=1e-9)
        assert (d.sigma_px is None) == (host.sigma_px is None)
        if d.sigma_px is not None:
            assert d.sigma_px == pytest.approx(host.sigma_px, rel=1e-9)
        found += d.vp is not None
    assert found >= 2 and len(calls) >= found

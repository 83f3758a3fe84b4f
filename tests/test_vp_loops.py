"""``vpaccel._vp_loops``, the compiled loops of ``vp_robust``, against the numpy code they
replaced (kept here as the reference) or independent float64 references: equal bit for bit
where the arithmetic is the same, within a few ulps where only the order of a sum differs."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba")

from vpaccel import _vp_loops as lp  # noqa: E402
from vpaccel.vp import RANK_REL, TIE_REL  # noqa: E402

S_TH2, S_PXN2, CHI = math.radians(0.5) ** 2, (1.5 / 288.0) ** 2, 3.0


def _lines(rng, n, vp=(0.1, -0.05)):
    """Normalised unit lines, most of them through ``vp``, and their evidence points."""
    ang = rng.uniform(0, np.pi, n)
    a, b = np.sin(ang), -np.cos(ang)
    c = -(a * vp[0] + b * vp[1]) + rng.normal(0, 1e-3, n) * (rng.uniform(size=n) < 0.7)
    c[rng.uniform(size=n) > 0.7] = rng.uniform(-1, 1)
    Ln = np.column_stack([a, b, c])
    P = -Ln[:, 2:3] * Ln[:, :2] + rng.normal(0, 0.2, (n, 1)) * np.column_stack([b, -a])
    return Ln, P, np.column_stack([P[:, 0], P[:, 1], P[:, 0] ** 2 + P[:, 1] ** 2])


def _forms_ref(V, k=1.0):
    """The numpy variance forms of candidates V (M, 3): (M, 4)."""
    X, Y, W = V[:, 0], V[:, 1], V[:, 2]
    tw = -2.0 * S_TH2 * W
    return np.column_stack([k * (S_TH2 * (X * X + Y * Y) + S_PXN2 * W * W), k * (tw * X), k * (tw * Y),
                            k * (S_TH2 * W * W)])


def _num_var_ref(V, Ln, B, k=1.0):
    Q = _forms_ref(V, k)
    return V @ Ln.T, Q[:, :1] + Q[:, 1:] @ B.T


def _unit(rng, m):
    V = rng.normal(size=(m, 3))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    return V * np.where(V[:, 2:3] < 0, -1.0, 1.0)


@pytest.fixture
def rng():
    return np.random.default_rng(8)


def test_kernel_residuals_support_match_numpy(rng):
    Ln, _, B = _lines(rng, 57)
    V = _unit(rng, 203)
    rho, _ = lp.kernel_t(np.ascontiguousarray(V.T), Ln, B, S_TH2, S_PXN2, CHI, np.zeros(57))
    num, var = _num_var_ref(V, Ln, B)
    ref = np.maximum(1.0 - num * num / (var * CHI * CHI), 0.0)
    np.testing.assert_allclose(rho, ref.T, rtol=0, atol=1e-13)
    assert rho.shape == (57, 203) and (rho >= 0).all() and (rho <= 1).all()
    for v in V[:5]:
        r = lp.residuals(v, Ln, B, S_TH2, S_PXN2)
        n1, v1 = _num_var_ref(v[None], Ln, B)
        np.testing.assert_allclose(r, (n1 / np.sqrt(v1))[0], rtol=1e-13, atol=1e-15)
        w = rng.uniform(size=57)
        t = 1.0 - (r / CHI) ** 2
        expect = 0.0
        for wk, tk in zip(w.tolist(), t.tolist()):  # the sequential sum, Python floats
            expect += wk * max(tk, 0.0)
        assert lp.support(r, w, CHI) == expect


def test_scores_sum_lines_in_order_and_skip_zero_weights(rng):
    Ln, _, B = _lines(rng, 40)
    VT = np.ascontiguousarray(_unit(rng, 77).T)
    w = rng.uniform(size=40)
    w[::3] = 0.0
    rho, with_rho = lp.kernel_t(VT, Ln, B, S_TH2, S_PXN2, CHI, w)
    expect = np.zeros(77)
    for j in range(40):
        expect = expect + rho[j] * w[j]  # line by line, elementwise: the same order
    got = lp.scores(rho, w)
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(with_rho, got)  # summed with the kernel: the same sums
    np.testing.assert_allclose(got, w @ rho, rtol=1e-13)
    # computed on the way: the same sums bit for bit
    np.testing.assert_array_equal(lp.scores_direct(VT, w, Ln, B, S_TH2, S_PXN2, CHI), got)
    np.testing.assert_array_equal(lp.candidate_scores(np.zeros((0, 0)), VT, w, Ln, B, S_TH2, S_PXN2, CHI), got)
    np.testing.assert_array_equal(lp.scores(rho, np.zeros(40)), np.zeros(77))


def _pairs_ref(Ln, cand):
    """vp_robust's numpy code for the candidates (before the loops)."""
    ii, jj = np.triu_indices(len(cand), k=1)
    ii, jj = cand[ii], cand[jj]
    V = np.cross(Ln[ii], Ln[jj])
    nv = np.linalg.norm(V, axis=1)
    good = nv > 1e-12
    V, ii, jj, nv = V[good], ii[good], jj[good], nv[good]
    V = V / nv[:, None]
    return V * np.where(V[:, 2:3] < 0, -1.0, 1.0), ii, jj


@pytest.mark.parametrize("n", [0, 1, 2, 3, 30])
def test_pairs_equal_numpy_bit_for_bit(rng, n):
    Ln, _, _ = _lines(rng, max(n, 1))
    Ln = Ln[:n]
    if n == 30:
        Ln[7] = Ln[3]  # identical lines: no point
        Ln[9, :2] = [0.0, 1.0]
        Ln[11] = [0.0, 1.0, 0.5]  # parallel to line 9: a point at infinity (W = 0)
    cand = np.arange(n)[::2] if n == 30 else np.arange(n)
    got, want = lp.pairs(Ln, cand), _pairs_ref(Ln, cand)
    for g, w in zip(got, want):
        assert g.shape == w.shape
        np.testing.assert_array_equal(g, w)
    if n == 30:
        full = lp.pairs(Ln, np.arange(n))
        assert not ((full[1] == 3) & (full[2] == 7)).any()


def test_in_disc_equals_hypot_test(rng):
    centre, scale, c, radius = np.array([287.5, 161.5]), 288.0, (287.5, 161.5), 496.0
    V = _unit(rng, 5000) * np.array([1.0, 1.0, 0.2])
    V[:10, 2] = 0.0  # at infinity
    V[10:20, 2] = 1e-300  # nearly so
    # on the border: (dx, dy) of length radius * W exactly
    ang = rng.uniform(0, 2 * np.pi, 200)
    W = rng.uniform(0.1, 1.0, 200)
    V[20:220] = np.column_stack([radius * W * np.cos(ang) / scale, radius * W * np.sin(ang) / scale, W])
    X = scale * V[:, 0] + centre[0] * V[:, 2]
    Y = scale * V[:, 1] + centre[1] * V[:, 2]
    want = np.hypot(X - c[0] * V[:, 2], Y - c[1] * V[:, 2]) <= radius * V[:, 2]
    got = lp.in_disc(V, centre, scale, c, radius)
    np.testing.assert_array_equal(got, want)
    assert want[20:220].any() and not want[20:220].all()  # the border cases go both ways
    assert lp.in_disc(np.zeros((0, 3)), centre, scale, c, radius).shape == (0,)


def _best_ref(score, allowed):
    if allowed is not None:
        score = np.where(allowed, score, -1.0)
    top = float(score.max())
    if top < 0:
        return -1, -1.0
    k = int(np.argmax(score >= top - TIE_REL * abs(top)))
    return k, float(score[k])


def test_best_index_ties_and_masks(rng):
    s = rng.uniform(size=50)
    s[[5, 17, 30]] = 2.0
    s[17] = 2.0 * (1 - 0.5 * TIE_REL)  # tied with 5 and 30
    everywhere = np.zeros(0, dtype=bool)
    assert lp.best_index(s, everywhere, TIE_REL) == _best_ref(s, None) == (5, 2.0)
    allowed = np.ones(50, dtype=bool)
    allowed[5] = False
    assert lp.best_index(s, allowed, TIE_REL) == _best_ref(s, allowed)
    assert lp.best_index(s, allowed, TIE_REL)[0] == 17
    assert lp.best_index(s, np.zeros(50, dtype=bool), TIE_REL) == (-1, -1.0)
    assert lp.best_index(np.zeros(4), everywhere, TIE_REL) == _best_ref(np.zeros(4), None) == (0, 0.0)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 6, 40])
def test_band_median_equals_numpy_median(rng, n):
    r = rng.normal(size=max(n, 1) * 2)
    eligible = np.zeros(len(r), dtype=bool)
    eligible[:n] = True
    cur = eligible & (np.abs(r) < 1.5)
    m, med = lp.band_median(r, eligible, 1.5)
    assert m == int(cur.sum())
    assert med == (float(np.median(np.abs(r[cur]))) if m else 0.0)


def test_eigvalsh2_equals_lapack_bit_for_bit(rng):
    mats = [rng.normal(size=(2, 2)) for _ in range(300)]
    mats = [m @ m.T for m in mats] + [m @ m.T * 1e-8 for m in mats[:20]]
    d = rng.uniform(size=(30, 2))
    mats += [np.array([[x * x, x * y], [x * y, y * y]]) * (1 + 1e-12) for x, y in d]  # nearly singular
    mats += [np.diag([2.0, 1.0]), np.zeros((2, 2)), np.array([[1.0, 1e-30], [1e-30, 1.0]]), np.eye(2)]
    for m in mats:
        m = np.array([[m[0, 0], m[1, 0]], [m[1, 0], m[1, 1]]])  # the lower triangle, as eigvalsh reads it
        assert lp.eigvalsh2(m[0, 0], m[1, 0], m[1, 1]) == tuple(np.linalg.eigvalsh(m).tolist()), m


def test_confidence_and_uncertainty_sums_match_numpy(rng):
    Ln, P, _ = _lines(rng, 60)
    w = rng.uniform(size=60)
    ok = w > 0.1
    inl = ok & (rng.uniform(size=60) < 0.5)
    w_in, w_ok, a, b, d = lp.confidence_sums(Ln, w, ok, inl)
    nrm = Ln[inl, :2]
    np.testing.assert_allclose([w_in, w_ok], [w[inl].sum(), w[ok].sum()], rtol=1e-14)
    np.testing.assert_allclose([[a, b], [b, d]], (nrm * w[inl, None]).T @ nrm, rtol=1e-13)
    r = rng.normal(size=60)
    centre, scale, s_px2, s_th = np.array([287.5, 161.5]), 288.0, 1.5 ** 2, math.radians(0.5)
    a, b, d, rss = lp.uncertainty_sums(Ln, P, inl, r, 300.0, 150.0, centre, scale, s_px2, s_th)
    Lk = np.hypot(*(np.array([300.0, 150.0]) - (P * scale + centre)[inl]).T)
    var = s_px2 + (Lk * s_th) ** 2
    np.testing.assert_allclose([[a, b], [b, d]], (nrm / var[:, None]).T @ nrm, rtol=1e-13)
    np.testing.assert_allclose(rss, (r[inl] ** 2).sum(), rtol=1e-14)
    assert lp.confidence_sums(Ln, w, ok, np.zeros(60, dtype=bool))[::2] == (0.0, 0.0, 0.0)


def _refine_ref(v, w, Ln, B, ks, max_iter=20, tol=1e-10):
    """vp_robust's numpy IRLS (before the loops)."""
    O = (Ln[:, :, None] * Ln[:, None, :]).reshape(len(Ln), 9)
    v = np.array(v, np.float64)
    for _ in range(max_iter):
        num, var = _num_var_ref(v[None], Ln, B, ks)
        t = np.maximum(1.0 - num[0] * num[0] / var[0], 0.0) ** 2 * w
        if np.count_nonzero(t) < 2:
            break
        ev, vec = np.linalg.eigh((t / var[0] @ O).reshape(3, 3))
        if ev[1] <= RANK_REL * ev[2]:
            break
        e = vec[:, 0] if vec[:, 0] @ v >= 0 else -vec[:, 0]
        step = np.linalg.norm(e - v)
        v = e
        if step < tol:
            break
    return v


def test_refine_matches_the_numpy_irls(rng):
    ks = (CHI * 4.685 / 3.0) ** 2
    for trial in range(20):
        Ln, _, B = _lines(rng, 30 + trial, vp=tuple(rng.uniform(-0.5, 0.5, 2)))
        w = rng.uniform(0.1, 1.0, len(Ln))
        v0 = np.cross(Ln[0], Ln[1])
        v0 = v0 / np.linalg.norm(v0) * (1 if v0[2] >= 0 else -1)
        got, finite = lp.refine(v0, w, Ln, B, S_TH2, S_PXN2, ks, 20, 1e-10, RANK_REL)
        assert finite
        want = _refine_ref(v0, w, Ln, B, ks)
        assert np.abs(got - want).max() < 1e-11


def test_refine_edge_cases(rng):
    ks = (CHI * 4.685 / 3.0) ** 2
    Ln, _, B = _lines(rng, 10)
    v0 = np.array([0.1, -0.05, 1.0]) / math.sqrt(1.0125)
    one = np.zeros(10)
    one[3] = 1.0  # one line of non-zero weight: no step
    assert lp.refine(v0, one, Ln, B, S_TH2, S_PXN2, ks, 20, 1e-10, RANK_REL)[0].tolist() == v0.tolist()
    dup = np.repeat(Ln[:1], 10, axis=0)  # copies of one line: rank one, no point to move to
    assert lp.refine(v0, np.ones(10), dup, B, S_TH2, S_PXN2, ks, 20, 1e-10, RANK_REL)[0].tolist() == v0.tolist()
    assert lp.refine(v0, np.zeros(10), Ln, B, S_TH2, S_PXN2, ks, 0, 1e-10, RANK_REL)[0].tolist() == v0.tolist()
    inf = np.ones(10)
    inf[2] = np.inf
    assert not lp.refine(v0, inf, Ln, B, S_TH2, S_PXN2, ks, 20, 1e-10, RANK_REL)[1]


def test_smallest_eigvec_matches_lapack(rng):
    for m in [rng.normal(size=(3, 3)) for _ in range(100)] + [np.diag([3.0, 1.0, 2.0]), np.eye(3)]:
        m = m @ m.T
        vec = np.eye(3)
        k, lo, hi = lp._smallest_eigvec(m.copy(), vec)
        ev, evec = np.linalg.eigh(m)
        np.testing.assert_allclose([ev[0], lo, hi], [m @ vec[:, k] @ vec[:, k], ev[1], ev[2]], rtol=1e-12,
                                   atol=1e-14 * ev[2])
        if ev[1] - ev[0] > 1e-6 * ev[2]:
            assert abs(abs(vec[:, k] @ evec[:, 0]) - 1.0) < 1e-12
        np.testing.assert_allclose(vec.T @ vec, np.eye(3), atol=1e-14)


def test_dominant_is_the_pieces_in_sequence(rng):
    Ln, _, B = _lines(rng, 50)
    wts = rng.uniform(0.2, 1.0, 50)
    V, _, _ = lp.pairs(Ln, np.arange(20))
    VT = np.ascontiguousarray(V.T)
    rho, s0 = lp.kernel_t(VT, Ln, B, S_TH2, S_PXN2, CHI, wts)
    ks = (CHI * 4.685 / 3.0) ** 2
    Vd, pair, score, inl, finite = lp.dominant(rho, VT, wts, s0, Ln, B, S_TH2, S_PXN2, CHI, ks, 3, 20, 1e-7,
                                               TIE_REL, RANK_REL)
    assert finite and 1 <= len(Vd) <= 3
    w_left = wts.copy()
    for f in range(len(Vd)):
        k, _ = lp.best_index(lp.scores(rho, w_left), np.zeros(0, dtype=bool), TIE_REL)
        v, _ = lp.refine(V[k].copy(), w_left, Ln, B, S_TH2, S_PXN2, ks, 20, 1e-7, RANK_REL)
        r = lp.residuals(v, Ln, B, S_TH2, S_PXN2)
        assert pair[f] == k and Vd[f].tolist() == v.tolist() and score[f] == lp.support(r, wts, CHI)
        np.testing.assert_array_equal(inl[f], (np.abs(r) < CHI) & (w_left > 0))
        w_left = np.where(inl[f], 0.0, w_left)
    # the same without a stored kernel
    again = lp.dominant(np.zeros((0, 0)), VT, wts, s0, Ln, B, S_TH2, S_PXN2, CHI, ks, 3, 20, 1e-7, TIE_REL,
                        RANK_REL)
    for a, b in zip(again, (Vd, pair, score, inl, finite)):
        np.testing.assert_array_equal(a, b)


def test_unit_lines_equal_the_masked_division(rng):
    from vpaccel.vp import _unit_lines

    L = rng.normal(size=(200, 3))
    L[::7, :2] = 0.0
    L[::11, :2] = 1e-13  # below the threshold: a row of zeros
    for lines in (L, L[1:3], L[:0]):
        n = np.hypot(lines[:, 0], lines[:, 1])
        ok = n > 1e-12
        want = np.zeros_like(lines)
        want[ok] = lines[ok] / n[ok, None]
        got, got_ok = _unit_lines(lines)
        assert got.tobytes() == want.tobytes() and np.array_equal(got_ok, ok)

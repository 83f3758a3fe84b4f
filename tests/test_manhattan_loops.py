"""The compiled loops of the Manhattan step (``vpaccel._manhattan_loops``) against the numpy
code they replaced (written out here, float64), on random inputs and on the state of
``vp_robust`` on rendered corridors: directions to 1e-15, the same seeds, the same
triplets (seed, line), their scores to 1e-13 relative, their tilts to 1e-9 degrees."""

import math

import numpy as np
import pytest

from vpaccel import _manhattan_loops as ml
from vpaccel import vp as V
from vpaccel.camera import Camera, Pose


def _K(rng):
    f = rng.uniform(200, 900)
    return np.array([[f, rng.uniform(-2, 2), rng.uniform(100, 400)], [0.0, f * rng.uniform(0.9, 1.1),
                                                                      rng.uniform(80, 300)], [0.0, 0.0, 1.0]])


def _unit_rows(rng, n):
    X = rng.normal(size=(n, 3))
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def _to_dir_numpy(Vn, K, c, s):
    Vp = np.column_stack([s * Vn[:, 0] + c[0] * Vn[:, 2], s * Vn[:, 1] + c[1] * Vn[:, 2], Vn[:, 2]])
    D = np.linalg.solve(K, Vp.T).T
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def _from_dir_numpy(D, K, c, s):
    Vp = (K @ D.T).T
    Vn = np.column_stack([(Vp[:, 0] - c[0] * Vp[:, 2]) / s, (Vp[:, 1] - c[1] * Vp[:, 2]) / s, Vp[:, 2]])
    Vn = Vn / np.linalg.norm(Vn, axis=1, keepdims=True)
    return Vn * np.where(Vn[:, 2:3] < 0, -1.0, 1.0)


@pytest.mark.parametrize("seed", range(5))
def test_directions_match_numpy(seed):
    rng = np.random.default_rng(seed)
    K, c, s = _K(rng), rng.uniform(100, 300, 2), rng.uniform(100, 400)
    Vn = _unit_rows(rng, 200)
    Vn[:5, 2] = 0.0  # points at infinity
    Vn /= np.linalg.norm(Vn, axis=1, keepdims=True)
    D = ml.camera_dirs(Vn, K, c, s)
    np.testing.assert_allclose(D, _to_dir_numpy(Vn, K, c, s), rtol=0, atol=2e-15)
    P = ml.from_camera_dirs(D, K, c, s)
    np.testing.assert_allclose(P, _from_dir_numpy(D, K, c, s), rtol=0, atol=2e-15)
    assert (P[:, 2] >= 0).all()
    # the round trip gives the point back, up to its sign (W >= 0)
    np.testing.assert_allclose(np.abs(P @ Vn.T).diagonal(), 1.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_forward_cone_matches_numpy(seed):
    rng = np.random.default_rng(50 + seed)
    K, c, s = _K(rng), rng.uniform(100, 300, 2), rng.uniform(100, 400)
    Vn = _unit_rows(rng, 500)
    cos_min = math.cos(math.radians(rng.uniform(10, 60)))
    D = np.linalg.solve(K, np.vstack([s * Vn[:, 0] + c[0] * Vn[:, 2], s * Vn[:, 1] + c[1] * Vn[:, 2], Vn[:, 2]])).T
    want = np.abs(D[:, 2]) / np.linalg.norm(D, axis=1) >= cos_min
    assert 0 < want.sum() < len(want)
    np.testing.assert_array_equal(ml.in_cone(Vn, K, c, s, cos_min), want)


def _seeds_numpy(score, D, seed_dirs, cos_sep, extra):
    alive = score > 0
    for d in seed_dirs:
        alive &= np.abs(D @ d) < cos_sep
    out = []
    for _ in range(extra):
        if not alive.any():
            break
        k = int(np.argmax(np.where(alive, score, -1.0)))
        out.append(k)
        alive &= np.abs(D @ D[k]) < cos_sep
    return out


@pytest.mark.parametrize("seed", range(8))
def test_seed_indices_match_numpy(seed):
    rng = np.random.default_rng(100 + seed)
    D = _unit_rows(rng, 400)
    score = np.where(rng.random(400) < 0.2, 0.0, rng.random(400))
    score[rng.integers(0, 400, 5)] = score.max()  # ties: the first index wins
    seed_dirs = _unit_rows(rng, 3)
    cos_sep = math.cos(math.radians(rng.uniform(2, 30)))
    got = ml.seed_indices(score, D, seed_dirs, cos_sep, 8).tolist()
    assert got == _seeds_numpy(score, D, seed_dirs, cos_sep, 8)
    assert len(got) > 0


def _kernel(V3, Ln, B, s_th2, s_pxn2, chi):
    from vpaccel._vp_loops import kernel_t

    return kernel_t(np.ascontiguousarray(V3.T), Ln, B, s_th2, s_pxn2, chi, np.zeros(len(Ln)))[0].T


def _triplets_numpy(D1, Nc, strong, n_found, rho1, wts, Ln, B, s_th2, s_pxn2, chi, K, c, s):
    """The numpy code of ``manhattan_triplet`` that the loops replaced (its (S, M) arrays):
    ``(seed, line, score, tilt, d2, d3)`` of each seed's best and best upright triplet."""
    D2 = np.cross(D1[:, None, :], Nc[None, :, :])
    n2 = np.linalg.norm(D2, axis=2)
    use = n2 > 1e-6
    use[n_found:, ~strong] = False
    D2 = D2 / np.where(use, n2, 1.0)[:, :, None]
    D3 = np.cross(D1[:, None, :], D2)
    si_, k_ = np.nonzero(use)
    u = len(si_)
    R = _kernel(_from_dir_numpy(np.vstack([D2[si_, k_], D3[si_, k_]]), K, c, s), Ln, B, s_th2, s_pxn2, chi)
    score = np.full(use.shape, -1.0)
    score[si_, k_] = (np.maximum(np.maximum(R[:u], R[u:]), rho1[si_]) * wts).sum(axis=1)
    tilt = V._tilts(D1[:, None, :], D2, D3)
    upright = tilt <= V.MAX_TILT_DEG
    out = []
    for si in range(len(D1)):
        if not use[si].any():
            continue
        ks = [int(np.argmax(score[si]))]
        if not upright[si, ks[0]] and (upright[si] & use[si]).any():
            ks.append(int(np.argmax(np.where(upright[si] & use[si], score[si], -1.0))))
        out += [(si, k, score[si, k], tilt[si, k], D2[si, k], D3[si, k]) for k in ks]
    return out


def _check_triplets(args) -> int:
    """The loops' triplets of ``args`` equal numpy's; returns how many seeds had a tilted best."""
    want = _triplets_numpy(*args)
    si, k, score, tilt, D2, D3 = ml.triplets(*args, V.MAX_TILT_DEG)
    assert [(w[0], w[1]) for w in want] == list(zip(si.tolist(), k.tolist()))
    np.testing.assert_allclose(score, [w[2] for w in want], rtol=1e-13)
    np.testing.assert_allclose(tilt, [w[3] for w in want], rtol=0, atol=1e-9)
    for i, w in enumerate(want):
        np.testing.assert_allclose(D2[si[i], k[i]], w[4], atol=1e-15)
        np.testing.assert_allclose(D3[si[i], k[i]], w[5], atol=1e-15)
    return len(want) - len(set(si.tolist()))


@pytest.mark.parametrize("seed", range(6))
def test_triplets_match_numpy_random(seed):
    rng = np.random.default_rng(200 + seed)
    K, c, s = _K(rng), rng.uniform(100, 300, 2), rng.uniform(100, 400)
    n, S = 60, 9
    Ln = _unit_rows(rng, n)
    P = rng.normal(scale=0.5, size=(n, 2))
    B = np.column_stack([P[:, 0], P[:, 1], (P ** 2).sum(axis=1)])
    D1 = _unit_rows(rng, S)
    D1[0] = np.cross(D1[1], D1[2]) / np.linalg.norm(np.cross(D1[1], D1[2]))
    Nc = np.ascontiguousarray(Ln[rng.permutation(n)[:40]])
    Nc[3] = D1[4]  # d1 x n = 0: no triplet on that line for seed 4
    args = (D1, Nc, rng.random(40) < 0.6, 3, None, rng.random(n), Ln, B, 0.02 ** 2, (1.5 / s) ** 2, 3.0, K, c, s)
    rho1 = np.ascontiguousarray(_kernel(_from_dir_numpy(D1, K, c, s), Ln, B, *args[8:11]))
    args = args[:4] + (rho1,) + args[5:]
    assert _check_triplets(args) >= 1  # random seeds: some seed's best triplet is tilted


def _robust_states():
    """``_RobustVP`` states (dominant VPs found) of ``vp_robust`` with a camera on rendered
    corridors, each with its triplets' seeds, as ``manhattan_triplet`` sees them."""
    from vpaccel.detector import Detector
    from vpaccel.sim import Corridor, render_frame

    cam = Camera.ardrone2(320, 180)
    det = Detector((180, 320, 3), backend="reference", camera=cam.K)
    states = []
    orig = V._RobustVP.manhattan_triplet

    def keep(self):
        states.append(self)
        return orig(self)

    V._RobustVP.manhattan_triplet = keep
    try:
        for i in range(6):
            pose = Pose(x=1.5 + 0.7 * i, y=0.3 * math.sin(i), z=1.1, yaw=0.2 * math.cos(1.3 * i), pitch=0.03 * i)
            det.detect(render_frame(Corridor(seed=5 + i), cam, pose, supersample=1).image)
    finally:
        V._RobustVP.manhattan_triplet = orig
    return states


def test_triplets_match_numpy_on_renders():
    states = _robust_states()
    assert len(states) >= 5
    for r in states:
        S = np.array([v for v, _ in r.triplet_seeds()])
        D1 = r.to_dir(S)
        G = np.linalg.solve(r.K, np.array([[r.scale, 0.0, r.centre[0]], [0.0, r.scale, r.centre[1]], [0, 0, 1.0]]))
        Nk = np.linalg.solve(G.T, r.Ln.T).T
        Nc = np.ascontiguousarray((Nk / np.linalg.norm(Nk, axis=1, keepdims=True))[r.cand_lines])
        strong = np.random.default_rng(len(Nc)).random(len(Nc)) < 0.5
        _check_triplets((D1, Nc, strong, len(r.found), np.ascontiguousarray(r.kernel(S)), r.wts, r.Ln, r.B, r.s_th2,
                         r.s_pxn2, r.o.chi, r.K, r.centre, r.scale))


def test_seeds_of_a_state_match_numpy():
    for r in _robust_states():
        dirs = r.to_dir(np.array([f.v for f in r.found]))
        want = _seeds_numpy(r.candidate_scores(r.wts), r.cand_dirs(), dirs, math.cos(math.radians(V.SEED_SEP_DEG)),
                            V.EXTRA_SEEDS)
        assert [k for _, k in r.triplet_seeds()[len(r.found):]] == want

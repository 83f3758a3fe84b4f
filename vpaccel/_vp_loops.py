"""Compiled loops of :func:`vpaccel.vp.vp_robust` (numba): the candidate intersections, their
consensus kernel, scores and tie rule, residuals, supports, the IRLS refinement, the dominant
VPs, the forward disc, the adaptive scale's median and the sums of the confidence and sigma.

Imported by :mod:`vpaccel.vp` on first use (``import vpaccel`` loads no numba). The line
constants are those of ``_RobustVP``: ``Ln`` (N, 3) normalised unit lines and ``B`` (N, 3)
the terms ``(p_x, p_y, |p|^2)`` of the point ``p`` where each line's evidence lies, so that
line k's residual variance at a candidate ``v`` is ``q(v) . (1, B[k])``
(:func:`_variance_form`).

The arithmetic of each line's term is numpy's of the code these loops replaced; the sums
(the normal matrix, the scores, the supports) are sequential over the lines, where numpy's
matrix products and ``sum`` blocked them, and the smallest eigenvector of the 3x3 normal
matrix comes from cyclic Jacobi rotations (``kernels/vp.py``'s ``smallest_eigvec``), not
LAPACK: the results differ from numpy's in the last bits only (about 1e-16 relative). The
candidate pairs, the forward disc's decisions, the tie rule, the median and the 2x2
eigenvalues (:func:`eigvalsh2`, LAPACK's own formula) are numpy's bit for bit.
Compiled with numpy's error model (a division by zero gives inf or NaN, as numpy's did, and
no test for it stops the loops over candidates from vectorising).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["kernel_t", "scores", "scores_direct", "candidate_scores", "residuals", "support", "refine", "pairs",
           "point_in_disc", "in_disc", "best_index", "dominant", "band_median", "eigvalsh2", "confidence_sums",
           "uncertainty_sums"]


@njit(error_model="numpy")
def _variance_form(v0, v1, v2, s_th2, s_pxn2, k):
    """``k`` times the quadratic form ``q(v)`` of the residual variance: line k's variance
    at ``v`` is ``q . (1, p_x, p_y, |p|^2)`` = ``(W s_px)^2 + |(X, Y) - W p|^2 s_th^2``
    (:func:`_variance`)."""
    tw = -2.0 * s_th2 * v2
    return (k * (s_th2 * (v0 * v0 + v1 * v1) + s_pxn2 * v2 * v2), k * (tw * v0), k * (tw * v1),
            k * (s_th2 * v2 * v2))


@njit(error_model="numpy")
def _variance(q0, q1, q2, q3, B, j):
    """Line ``j``'s variance under the form ``q`` (:func:`_variance_form`)."""
    return q0 + q1 * B[j, 0] + q2 * B[j, 1] + q3 * B[j, 2]


@njit(error_model="numpy")
def _forms(VT, s_th2, s_pxn2):
    """(4, M) variance forms of the (3, M) candidates ``VT``."""
    m = VT.shape[1]
    QT = np.empty((4, m))
    for q in range(m):
        QT[0, q], QT[1, q], QT[2, q], QT[3, q] = _variance_form(VT[0, q], VT[1, q], VT[2, q], s_th2, s_pxn2, 1.0)
    return QT


@njit(error_model="numpy")
def kernel_t(VT, Ln, B, s_th2, s_pxn2, chi, w):
    """(N, M) consensus kernel ``max(0, 1 - (r / chi)^2)`` of the (3, M) unit candidates
    ``VT`` against every line (lines as rows: the scores then vectorise over candidates),
    and the candidates' scores under line weights ``w`` (:func:`scores`, summed while each
    row is in cache)."""
    m, n = VT.shape[1], Ln.shape[0]
    QT = _forms(VT, s_th2, s_pxn2)
    chi2 = chi * chi
    out = np.empty((n, m))
    score = np.zeros(m)
    for j in range(n):
        l0, l1, l2 = Ln[j, 0], Ln[j, 1], Ln[j, 2]
        b1, b2, b3 = B[j, 0], B[j, 1], B[j, 2]
        for q in range(m):
            num = VT[0, q] * l0 + VT[1, q] * l1 + VT[2, q] * l2
            var = QT[0, q] + QT[1, q] * b1 + QT[2, q] * b2 + QT[3, q] * b3
            t = 1.0 - (num * num) / (var * chi2)
            out[j, q] = t if t > 0.0 else 0.0
        wj = w[j]
        if wj != 0.0:
            for q in range(m):
                score[q] += out[j, q] * wj
    return out, score


@njit(error_model="numpy")
def scores(rho_t, w):
    """(M,) consensus scores ``sum_k w_k rho[k, q]`` of an (N, M) kernel, summed over the
    lines in order (lines of zero weight add nothing and are skipped)."""
    n, m = rho_t.shape
    out = np.zeros(m)
    for j in range(n):
        wj = w[j]
        if wj == 0.0:
            continue
        for q in range(m):
            out[q] += rho_t[j, q] * wj
    return out


@njit(error_model="numpy")
def scores_direct(VT, w, Ln, B, s_th2, s_pxn2, chi):
    """:func:`scores` of :func:`kernel_t` without storing the kernel (many lines): the same
    arithmetic, the same order."""
    m, n = VT.shape[1], Ln.shape[0]
    QT = _forms(VT, s_th2, s_pxn2)
    chi2 = chi * chi
    out = np.zeros(m)
    for j in range(n):
        wj = w[j]
        if wj == 0.0:
            continue
        l0, l1, l2 = Ln[j, 0], Ln[j, 1], Ln[j, 2]
        b1, b2, b3 = B[j, 0], B[j, 1], B[j, 2]
        for q in range(m):
            num = VT[0, q] * l0 + VT[1, q] * l1 + VT[2, q] * l2
            var = QT[0, q] + QT[1, q] * b1 + QT[2, q] * b2 + QT[3, q] * b3
            t = 1.0 - (num * num) / (var * chi2)
            out[q] += (t if t > 0.0 else 0.0) * wj
    return out


@njit(error_model="numpy")
def residuals(v, Ln, B, s_th2, s_pxn2):
    """(N,) normalised residuals ``(l . v) / sqrt(var)`` of the unit candidate ``v``."""
    q0, q1, q2, q3 = _variance_form(v[0], v[1], v[2], s_th2, s_pxn2, 1.0)
    n = Ln.shape[0]
    r = np.empty(n)
    for j in range(n):
        num = v[0] * Ln[j, 0] + v[1] * Ln[j, 1] + v[2] * Ln[j, 2]
        var = _variance(q0, q1, q2, q3, B, j)
        r[j] = num / math.sqrt(var)
    return r


@njit(error_model="numpy")
def support(r, w, chi):
    """Consensus ``sum_k w_k max(0, 1 - (r_k / chi)^2)`` of residuals ``r``."""
    acc = 0.0
    for j in range(r.shape[0]):
        t = r[j] / chi
        t = 1.0 - t * t
        acc += w[j] * (t if t > 0.0 else 0.0)
    return acc


@njit(error_model="numpy")
def _rotate(a, vec, i, j):
    """One Jacobi rotation zeroing ``a[i, j]`` of the symmetric ``a``: ``a <- J^T a J``,
    ``vec <- vec J`` (in place)."""
    aij = a[i, j]
    if aij == 0.0:
        return
    theta = (a[j, j] - a[i, i]) / (2.0 * aij)
    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / math.sqrt(t * t + 1.0)
    s = t * c
    for r in range(3):
        ai, aj = a[r, i], a[r, j]
        a[r, i], a[r, j] = c * ai - s * aj, s * ai + c * aj
    for r in range(3):
        ai, aj = a[i, r], a[j, r]
        a[i, r], a[j, r] = c * ai - s * aj, s * ai + c * aj
    a[i, j] = a[j, i] = 0.0
    for r in range(3):
        vi, vj = vec[r, i], vec[r, j]
        vec[r, i], vec[r, j] = c * vi - s * vj, s * vi + c * vj


@njit(error_model="numpy")
def _smallest_eigvec(m, vec):
    """Index of the smallest eigenvalue of the symmetric 3x3 ``m`` and the middle and
    largest eigenvalues, by cyclic Jacobi rotations started from the orthonormal ``vec``
    (the previous step's eigenvectors: the matrix is then nearly diagonal); ``vec`` becomes
    the eigenvectors (columns)."""
    a = _congruence(m, vec)
    for _sweep in range(24):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        diag = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= 1e-36 * diag or off == 0.0:
            break
        _rotate(a, vec, 0, 1)
        _rotate(a, vec, 0, 2)
        _rotate(a, vec, 1, 2)
    d0, d1, d2 = a[0, 0], a[1, 1], a[2, 2]
    if d0 <= d1 and d0 <= d2:
        return 0, min(d1, d2), max(d1, d2)
    if d1 <= d2:
        return 1, min(d0, d2), max(d0, d2)
    return 2, min(d0, d1), max(d0, d1)


@njit(error_model="numpy")
def _congruence(m, vec):
    """``vec^T m vec`` of 3x3 arrays."""
    mv = np.zeros((3, 3))
    for r in range(3):
        for c in range(3):
            mv[r, c] = m[r, 0] * vec[0, c] + m[r, 1] * vec[1, c] + m[r, 2] * vec[2, c]
    a = np.zeros((3, 3))
    for r in range(3):
        for c in range(3):
            a[r, c] = vec[0, r] * mv[0, c] + vec[1, r] * mv[1, c] + vec[2, r] * mv[2, c]
    return a


@njit(error_model="numpy")
def _normal_matrix(v0, v1, v2, w, Ln, B, s_th2, s_pxn2, ks, m):
    """The Tukey-weighted normal matrix ``sum_k omega_k / s_k^2 l_k l_k^T`` at ``v`` into
    ``m`` (3x3); returns how many lines have a non-zero weight and whether the matrix is
    finite. ``ks`` scales the variances (``1 / k^2`` of Tukey's constant: the same
    eigenvectors)."""
    q0, q1, q2, q3 = _variance_form(v0, v1, v2, s_th2, s_pxn2, ks)
    m00 = m01 = m02 = m11 = m12 = m22 = 0.0
    count = 0
    for j in range(Ln.shape[0]):
        l0, l1, l2 = Ln[j, 0], Ln[j, 1], Ln[j, 2]
        num = v0 * l0 + v1 * l1 + v2 * l2
        var = _variance(q0, q1, q2, q3, B, j)
        t = 1.0 - (num * num) / var
        if t <= 0.0:  # (NaN goes on: it makes the matrix non-finite)
            continue
        t = t * t * w[j]  # omega, the Tukey weight
        if t == 0.0:
            continue
        count += 1
        t /= var
        m00 += t * (l0 * l0)
        m01 += t * (l0 * l1)
        m02 += t * (l0 * l2)
        m11 += t * (l1 * l1)
        m12 += t * (l1 * l2)
        m22 += t * (l2 * l2)
    m[0, 0], m[1, 1], m[2, 2] = m00, m11, m22
    m[0, 1] = m[1, 0] = m01
    m[0, 2] = m[2, 0] = m02
    m[1, 2] = m[2, 1] = m12
    finite = (math.isfinite(m00) and math.isfinite(m01) and math.isfinite(m02) and math.isfinite(m11)
              and math.isfinite(m12) and math.isfinite(m22))
    return count, finite


@njit(error_model="numpy")
def refine(v, w, Ln, B, s_th2, s_pxn2, ks, max_iter, tol, rank_rel):
    """IRLS of :meth:`vpaccel.vp._RobustVP.refine` from the unit candidate ``v``; returns
    ``(v, ok)``, ``ok`` False when a normal matrix was not finite (then ``v`` is the last
    finite estimate)."""
    out = np.empty(3)
    out[0], out[1], out[2] = v0, v1, v2 = v[0], v[1], v[2]
    m = np.empty((3, 3))
    vec = np.zeros((3, 3))
    vec[0, 0] = vec[1, 1] = vec[2, 2] = 1.0
    for _ in range(max_iter):
        count, finite = _normal_matrix(v0, v1, v2, w, Ln, B, s_th2, s_pxn2, ks, m)
        if count < 2:
            break
        if not finite:
            return out, False
        k, lo, hi = _smallest_eigvec(m, vec)
        if lo <= rank_rel * hi:
            break  # the weighted lines are one line (duplicates): no point to move to
        e0, e1, e2 = vec[0, k], vec[1, k], vec[2, k]
        if e0 * v0 + e1 * v1 + e2 * v2 < 0:
            e0, e1, e2 = -e0, -e1, -e2
        step = math.sqrt((e0 - v0) ** 2 + (e1 - v1) ** 2 + (e2 - v2) ** 2)
        out[0], out[1], out[2] = v0, v1, v2 = e0, e1, e2
        if step < tol:
            break
    return out, True


@njit(error_model="numpy")
def pairs(Ln, cand):
    """The candidate intersections of all pairs ``i < j`` of the lines ``cand`` (sorted
    indices into ``Ln``): ``(V, ii, jj)``, ``V`` (M, 3) the unit cross products with
    ``W >= 0``, of the pairs whose cross product is longer than 1e-12 (identical lines give
    no point), in the order of ``np.triu_indices``."""
    c = cand.shape[0]
    m = c * (c - 1) // 2
    V = np.empty((m, 3))
    ii = np.empty(m, np.int64)
    jj = np.empty(m, np.int64)
    k = 0
    for a in range(c):
        i = cand[a]
        a0, a1, a2 = Ln[i, 0], Ln[i, 1], Ln[i, 2]
        for b in range(a + 1, c):
            j = cand[b]
            b0, b1, b2 = Ln[j, 0], Ln[j, 1], Ln[j, 2]
            x = a1 * b2 - a2 * b1
            y = a2 * b0 - a0 * b2
            z = a0 * b1 - a1 * b0
            nv = math.sqrt(x * x + y * y + z * z)
            if not nv > 1e-12:
                continue
            x, y, z = x / nv, y / nv, z / nv
            if z < 0.0:
                x, y, z = -x, -y, -z
            V[k, 0], V[k, 1], V[k, 2] = x, y, z
            ii[k], jj[k] = i, j
            k += 1
    return V[:k], ii[:k], jj[:k]


@njit(error_model="numpy")
def point_in_disc(v, centre, scale, c, radius):
    """Whether the normalised homogeneous point ``v``, in pixels ``(scale x + centre W,
    scale y + centre W, W)``, lies within ``radius`` pixels of the pixel ``c`` (a pair;
    ``W >= 0``: none at infinity)."""
    W = v[2]
    dx = (scale * v[0] + centre[0] * W) - c[0] * W
    dy = (scale * v[1] + centre[1] * W) - c[1] * W
    rw = radius * W
    # hypot(dx, dy) <= rw, decided on the squares (a tenth of hypot's time) where they are
    # far from overflow and underflow and further apart than their rounding
    d2, r2 = dx * dx + dy * dy, rw * rw
    if rw > 0.0 and 1e-290 < r2 < 1e290 and d2 < 1e290:
        if d2 < r2 * (1.0 - 1e-9):
            return True
        if d2 > r2 * (1.0 + 1e-9):
            return False
    return math.hypot(dx, dy) <= rw


@njit(error_model="numpy")
def in_disc(V, centre, scale, c, radius):
    """:func:`point_in_disc` of each row of ``V`` (M, 3)."""
    out = np.empty(V.shape[0], np.bool_)
    for q in range(V.shape[0]):
        out[q] = point_in_disc(V[q], centre, scale, c, radius)
    return out


@njit(error_model="numpy")
def best_index(score, allowed, tie_rel):
    """Index and score of the best of ``score`` where ``allowed`` (an empty ``allowed``:
    everywhere): the first within ``tie_rel`` (relative) of the best; ``(-1, -1.0)`` when
    none is allowed or every allowed score is negative."""
    top = -1.0
    for q in range(score.shape[0]):
        s = score[q] if allowed.shape[0] == 0 or allowed[q] else -1.0
        if s > top:
            top = s
    if top < 0.0:
        return -1, -1.0
    floor = top - tie_rel * abs(top)
    for q in range(score.shape[0]):
        if (allowed.shape[0] == 0 or allowed[q]) and score[q] >= floor:
            return q, score[q]
    return -1, -1.0


@njit(error_model="numpy")
def candidate_scores(rho_t, VT, w, Ln, B, s_th2, s_pxn2, chi):
    """Consensus scores of the candidates ``VT`` under line weights ``w``: from the stored
    kernel ``rho_t`` (N, M), or, when it is empty (too many lines to store it), computed
    on the way (the same sums)."""
    if rho_t.shape[0] == 0:
        return scores_direct(VT, w, Ln, B, s_th2, s_pxn2, chi)
    return scores(rho_t, w)


@njit(error_model="numpy")
def dominant(rho_t, VT, wts, score_wts, Ln, B, s_th2, s_pxn2, chi, ks, n_vps, max_iter, tol, tie_rel, rank_rel):
    """The dominant VPs one after the other (:meth:`vpaccel.vp._RobustVP.dominant_vps`):
    the best candidate under the weights left, refined (:func:`refine`, variances scaled by
    ``ks``, to ``tol``), its inlier lines (``|r| < chi`` among those left) taken away;
    ``score_wts``: the candidates' scores under ``wts`` (the first VP's). Returns ``(V, pair, score, inliers, finite)`` of the ``k <= n_vps`` found, ``score`` their
    support under ``wts``; ``finite`` False when a refinement met a non-finite matrix."""
    n = Ln.shape[0]
    V = np.zeros((n_vps, 3))
    pair = np.zeros(n_vps, np.int64)
    score = np.zeros(n_vps)
    inl = np.zeros((n_vps, n), np.bool_)
    w_left = wts.copy()
    everywhere = np.zeros(0, np.bool_)
    k_found = 0
    for f in range(n_vps):
        left = 0
        for j in range(n):
            left += w_left[j] > 0
        if left < 2:
            break
        score_left = score_wts if f == 0 else candidate_scores(rho_t, VT, w_left, Ln, B, s_th2, s_pxn2, chi)
        k, sc = best_index(score_left, everywhere, tie_rel)
        if k < 0 or sc <= 0:
            break
        v, finite = refine(VT[:, k].copy(), w_left, Ln, B, s_th2, s_pxn2, ks, max_iter, tol, rank_rel)
        if not finite:
            return V[:k_found], pair[:k_found], score[:k_found], inl[:k_found], False
        r = residuals(v, Ln, B, s_th2, s_pxn2)
        for j in range(n):
            inl[f, j] = abs(r[j]) < chi and w_left[j] > 0
            if inl[f, j]:
                w_left[j] = 0.0
        V[f], pair[f], score[f] = v, k, support(r, wts, chi)
        k_found += 1
    return V[:k_found], pair[:k_found], score[:k_found], inl[:k_found], True


@njit(error_model="numpy")
def band_median(r, eligible, band):
    """How many of the lines ``eligible`` have ``|r| < band``, and the median of their
    ``|r|`` (0.0 when none)."""
    a = np.empty(r.shape[0])
    m = 0
    for j in range(r.shape[0]):
        x = abs(r[j])
        if eligible[j] and x < band:
            i = m  # insertion sort: a few dozen lines
            while i > 0 and a[i - 1] > x:
                a[i] = a[i - 1]
                i -= 1
            a[i] = x
            m += 1
    if m == 0:
        return 0, 0.0
    h = m // 2
    return m, a[h] if m % 2 else (a[h - 1] + a[h]) / 2.0


@njit(error_model="numpy")
def eigvalsh2(a, b, d):
    """Eigenvalues ``(lo, hi)`` of the symmetric 2x2 ``[[a, b], [b, d]]``, by LAPACK's
    ``dlae2`` (what ``np.linalg.eigvalsh`` does for 2x2: ``dsyevd`` -> ``dsterf`` ->
    ``dlae2``, after ``dsterf``'s two tests for a negligible ``b``)."""
    eps = 1.1102230246251565e-16  # dlamch("E")
    if abs(b) <= (math.sqrt(abs(a)) * math.sqrt(abs(d))) * eps or b * b <= eps * eps * abs(a * d):
        return min(a, d), max(a, d)  # dsterf splits the matrix: its diagonal
    sm, df, tb = a + d, a - d, b + b
    adf, ab = abs(df), abs(tb)
    acmx, acmn = (a, d) if abs(a) > abs(d) else (d, a)
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * math.sqrt(2.0)
    if sm == 0.0:
        return -0.5 * rt, 0.5 * rt
    rt1 = 0.5 * (sm - rt) if sm < 0.0 else 0.5 * (sm + rt)
    rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    return min(rt1, rt2), max(rt1, rt2)


@njit(error_model="numpy")
def confidence_sums(L, wts, ok, inl):
    """``(sum of wts[inl], sum of wts[ok], a, b, d)``: the inlier lines' vote-weighted
    normal matrix ``[[a, b], [b, d]]`` of their unit normals ``L[:, :2]``."""
    w_in = w_ok = a = b = d = 0.0
    for k in range(L.shape[0]):
        if ok[k]:
            w_ok += wts[k]
        if inl[k]:
            w = wts[k]
            nx, ny = L[k, 0], L[k, 1]
            w_in += w
            a += (nx * w) * nx
            b += (ny * w) * nx
            d += (ny * w) * ny
    return w_in, w_ok, a, b, d


@njit(error_model="numpy")
def uncertainty_sums(L, Pn, inl, r, pv0, pv1, centre, scale, s_px2, s_th):
    """``(a, b, d, rss)``: the inlier lines' normal matrix ``[[a, b], [b, d]]`` of their
    unit normals over their variances at the VP ``(pv0, pv1)`` (pixels), and the sum of
    their squared residuals ``r``."""
    a = b = d = rss = 0.0
    for k in range(L.shape[0]):
        if inl[k]:
            lk = math.hypot(pv0 - (Pn[k, 0] * scale + centre[0]), pv1 - (Pn[k, 1] * scale + centre[1])) * s_th
            var = s_px2 + lk * lk
            nx, ny = L[k, 0], L[k, 1]
            a += (nx / var) * nx
            b += (ny / var) * nx
            d += (ny / var) * ny
            rss += r[k] * r[k]
    return a, b, d, rss

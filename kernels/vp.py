"""The robust vanishing point on the device (see :func:`vpaccel.vp_device.device_vp`).

The same method as the host's :func:`vpaccel.vp.vp_robust` with a forward region around
the image centre (``image_shape``, no camera), step for step in float64:

1. ``vp_prepare`` (one thread per line): unit lines, Hartley's normalisation, the point
   of each line's evidence, the weights, and which lines count (``ok``).
2. ``vp_rank`` (one thread per line): the line's rank in the host's order for candidate
   pairs (weight descending, then index), by counting; the strongest one gives the
   weights' maximum. ``vp_candidates`` scatters the first ``max_pair_lines`` in index
   order (after a scan of the selection flags) and normalises the weights.
3. ``vp_pairs`` (one thread per pair ``i < j`` of the candidates, in ``np.triu_indices``
   order): the pair's intersection (unit, ``W >= 0``) and whether it lies in the forward
   region; ``vp_rho`` (a thread per pair and ``RHO_LINES`` lines): the consensus kernel
   ``max(0, 1 - (r / chi)^2)`` of every line at every candidate.
4. ``vp_solve`` (one block a frame, ``wp.launch_tiled``): the dominant VPs one after the other
   (scores ``rho @ w``, the first maximum, IRLS with Tukey weights, inliers), the forward
   choice, the final fit with the adaptive scale (a median by rank counting), inliers,
   confidence and ``sigma_px``, into a small record read back with the segments. Threads
   own lines ``j = t, t + nt, ...`` (``nt`` threads a block) and pairs the same way; block reductions
   (``wp.tile_sum`` of per-thread partials) give every thread the same totals, so that
   every thread takes the same branch and computes the same VP, and they are the
   barriers between a step that writes per-line values and one that reads all of them.
5. ``quality_features`` (one block a frame): the calibrated confidence's features of that VP on
   the segments (``vpaccel.confidence.features``), so that the host only applies the
   logistic model.

Every kernel takes a batch of frames (contract of issue 8): each per-frame array has a
leading batch axis (``array2d`` (B, n), ``rho`` ``array3d`` (B, n, pairs)), the first launch
index is the frame (``b, j = wp.tid()`` for launch dims ``(B, n)``; the tiled kernels run
one block a frame, ``launch_tiled(dim=[B])``, ``b, t = wp.tid()``), and the bodies work on
in-kernel views of frame ``b``'s rows taken at the top. A single frame is a batch of one.
Parameters (``VPParams``) are the same for every frame.

The smallest eigenvector of the 3x3 IRLS normal matrix comes from cyclic Jacobi
rotations (the host uses LAPACK), and block sums add in another order than numpy: the
VP equals the host's to about 1e-9 px, not bit for bit (issue 8 asks 1e-3 px).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

#: Fields of the result record (float64), by index.
R_STATUS = wp.constant(0)  # 1: a VP; 0: none
R_V = wp.constant(1)  # 3 entries: the VP, normalised homogeneous
R_SCORE = wp.constant(4)
R_PAIR_I = wp.constant(5)
R_PAIR_J = wp.constant(6)
R_N_IN = wp.constant(7)
R_SHARE = wp.constant(8)
R_SPREAD = wp.constant(9)
R_CONF = wp.constant(10)
R_SCALE = wp.constant(11)
R_SIGMA = wp.constant(12)  # -1: none
R_N_FOUND = wp.constant(13)
R_FOUND = wp.constant(14)  # 4 entries per dominant VP: v (3) and its score
RECORD = 14  # + 4 * n_vps
#: Line threads of ``vp_rho`` per frame and pair at most (each loops over lines t, t + stride, ...).
RHO_LINES = 256

BIG = wp.constant(2147483647)
TIE_REL = wp.constant(wp.float64(1e-9))  # vpaccel.vp.TIE_REL
RANK_REL = wp.constant(wp.float64(1e-12))  # vpaccel.vp.RANK_REL


@wp.struct
class VPParams:
    cx: wp.float64  # centre of the normalisation and of the forward disc
    cy: wp.float64
    scale: wp.float64
    s_px: wp.float64
    s_th: wp.float64
    s_th2: wp.float64
    s_pxn2: wp.float64  # (sigma_px / scale)^2
    chi: wp.float64
    c_tukey: wp.float64
    fwd: wp.float64  # forward_radius x the half diagonal, pixels
    share: wp.float64
    min_scale: wp.float64
    min_inliers: int
    max_iter: int
    n_vps: int
    max_pair_lines: int


@wp.func
def _num_var(v: wp.vec3d, ln: wp.vec3d, b: wp.vec4d, s_th2: wp.float64, s_pxn2: wp.float64, k: wp.float64):
    # the host's _single: the numerator l . v and k times its variance
    tw = wp.float64(-2.0) * s_th2 * v[2]
    q = wp.vec4d(k * (s_th2 * (v[0] * v[0] + v[1] * v[1]) + s_pxn2 * v[2] * v[2]), k * (tw * v[0]),
                 k * (tw * v[1]), k * (s_th2 * v[2] * v[2]))
    return wp.dot(v, ln), wp.dot(q, b)


@wp.func
def _rho(v: wp.vec3d, ln: wp.vec3d, b: wp.vec4d, p: VPParams) -> wp.float64:
    num, var = _num_var(v, ln, b, p.s_th2, p.s_pxn2, wp.float64(1.0))
    t = (num * num) / (var * (p.chi * p.chi))
    return wp.max(wp.float64(1.0) - t, wp.float64(0.0))


@wp.func
def _residual(v: wp.vec3d, ln: wp.vec3d, b: wp.vec4d, p: VPParams) -> wp.float64:
    num, var = _num_var(v, ln, b, p.s_th2, p.s_pxn2, wp.float64(1.0))
    return num / wp.sqrt(var)


@wp.func
def _in_region(v: wp.vec3d, p: VPParams) -> bool:
    # the host's _forward_mask without a camera: within fwd pixels of the centre (W >= 0)
    X = p.scale * v[0] + p.cx * v[2]
    Y = p.scale * v[1] + p.cy * v[2]
    dx = X - p.cx * v[2]
    dy = Y - p.cy * v[2]
    return wp.sqrt(dx * dx + dy * dy) <= p.fwd * v[2]


@wp.func
def _axis_cost(v: wp.vec3d, p: VPParams) -> wp.float64:
    X = p.scale * v[0] + p.cx * v[2]
    Y = p.scale * v[1] + p.cy * v[2]
    W = v[2]
    if wp.abs(W) < wp.float64(1e-15):
        return wp.float64(1e300)
    dx = X / W - p.cx
    dy = Y / W - p.cy
    return wp.sqrt(dx * dx + dy * dy) / p.scale


@wp.func
def _rotate(a: wp.mat33d, vec: wp.mat33d, i: int, j: int):
    # one Jacobi rotation zeroing a[i, j] (symmetric a): a <- J^T a J, vec <- vec J
    aij = a[i, j]
    if aij == wp.float64(0.0):
        return a, vec
    theta = (a[j, j] - a[i, i]) / (wp.float64(2.0) * aij)
    t = wp.float64(1.0) / (wp.abs(theta) + wp.sqrt(theta * theta + wp.float64(1.0)))
    if theta < wp.float64(0.0):
        t = -t
    c = wp.float64(1.0) / wp.sqrt(t * t + wp.float64(1.0))
    s = t * c
    J = wp.identity(3, dtype=wp.float64)
    J[i, i] = c
    J[j, j] = c
    J[i, j] = s
    J[j, i] = -s
    return wp.transpose(J) * a * J, vec * J


@wp.func
def smallest_eigvec(m: wp.mat33d, start: wp.mat33d):
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix by cyclic Jacobi
    rotations, started from the orthonormal ``start`` (the previous IRLS step's eigenvectors:
    the matrix is then nearly diagonal and one or two sweeps suffice); returns the vector,
    the eigenvectors, and the middle and largest eigenvalues."""
    vec = start
    a = wp.transpose(vec) * m * vec
    for _sweep in range(24):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        diag = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= wp.float64(1e-36) * diag or off == wp.float64(0.0):
            break
        a, vec = _rotate(a, vec, 0, 1)
        a, vec = _rotate(a, vec, 0, 2)
        a, vec = _rotate(a, vec, 1, 2)
    k = int(0)
    if a[1, 1] < a[k, k]:
        k = 1
    if a[2, 2] < a[k, k]:
        k = 2
    # the other two eigenvalues, for the rank test of the caller
    lo = wp.float64(0.0)
    hi = wp.float64(0.0)
    if k == 0:
        lo = wp.min(a[1, 1], a[2, 2])
        hi = wp.max(a[1, 1], a[2, 2])
    elif k == 1:
        lo = wp.min(a[0, 0], a[2, 2])
        hi = wp.max(a[0, 0], a[2, 2])
    else:
        lo = wp.min(a[0, 0], a[1, 1])
        hi = wp.max(a[0, 0], a[1, 1])
    return wp.vec3d(vec[0, k], vec[1, k], vec[2, k]), vec, lo, hi


@wp.kernel
def segment_inputs(info_b: wp.array2d(dtype=wp.int32), slot: int, seg_lines_b: wp.array2d(dtype=wp.vec3d),
                   seg_ends_b: wp.array2d(dtype=wp.vec4d), seg_len_b: wp.array2d(dtype=wp.float64),
                   seg_cw_b: wp.array2d(dtype=wp.vec2l), n_out_b: wp.array2d(dtype=wp.int32),
                   lines_b: wp.array2d(dtype=wp.vec3d), votes_b: wp.array2d(dtype=wp.float64),
                   points_b: wp.array2d(dtype=wp.vec2d)):
    # the detector's VP inputs from the device segments: the segment lines, votes
    # sqrt(length x fit weight), points the midpoints (vpaccel.stages._vp); frame b's
    # segment count is info_b[b, slot]
    b, j = wp.tid()
    count = info_b[b]
    seg_lines = seg_lines_b[b]
    seg_ends = seg_ends_b[b]
    seg_len = seg_len_b[b]
    seg_cw = seg_cw_b[b]
    n_out = n_out_b[b]
    lines = lines_b[b]
    votes = votes_b[b]
    points = points_b[b]
    if j == 0:
        n_out[0] = count[slot]
    if j >= count[slot]:
        return
    e = seg_ends[j]
    lines[j] = seg_lines[j]
    votes[j] = wp.sqrt(seg_len[j] * wp.float64(seg_cw[j][1]))
    half = wp.float64(0.5)
    points[j] = wp.vec2d(half * (e[0] + e[2]), half * (e[1] + e[3]))


@wp.kernel
def vp_prepare(count_b: wp.array2d(dtype=wp.int32), lines_b: wp.array2d(dtype=wp.vec3d),
               votes_b: wp.array2d(dtype=wp.float64), points_b: wp.array2d(dtype=wp.vec2d), p: VPParams,
               unit_b: wp.array2d(dtype=wp.vec3d), ln_b: wp.array2d(dtype=wp.vec3d),
               basis_b: wp.array2d(dtype=wp.vec4d), w_raw_b: wp.array2d(dtype=wp.float64),
               ok_b: wp.array2d(dtype=wp.int32), n_out_b: wp.array2d(dtype=wp.int32)):
    # n_out: the line count that the kernels after this one read (and the read-back):
    # count within [0, the rows of the inputs] (the same array as count where the inputs
    # are the workspace's: thread 0 then writes the value every thread reads)
    b, j = wp.tid()
    count = count_b[b]
    lines = lines_b[b]
    votes = votes_b[b]
    points = points_b[b]
    unit = unit_b[b]
    ln = ln_b[b]
    basis = basis_b[b]
    w_raw = w_raw_b[b]
    ok = ok_b[b]
    n = wp.max(wp.min(count[0], lines.shape[0]), 0)
    if j == 0:
        n_out_b[b, 0] = n
    zero = wp.float64(0.0)
    if j >= n:
        ok[j] = 0
        w_raw[j] = zero
        return
    l = lines[j]
    nn = wp.sqrt(l[0] * l[0] + l[1] * l[1])
    w = votes[j]
    good = nn > wp.float64(1e-12) and w > zero and wp.isfinite(w) and wp.isfinite(nn) and wp.isfinite(l[2])
    u = wp.vec3d(zero, zero, zero)
    if nn > wp.float64(1e-12):
        u = l / nn
    unit[j] = u
    ln[j] = wp.vec3d(u[0], u[1], (u[0] * p.cx + u[1] * p.cy + u[2]) / p.scale)
    q = points[j]
    px = (q[0] - p.cx) / p.scale
    py = (q[1] - p.cy) / p.scale
    basis[j] = wp.vec4d(wp.float64(1.0), px, py, px * px + py * py)
    if good:
        ok[j] = 1
        w_raw[j] = w
    else:
        ok[j] = 0
        w_raw[j] = zero


@wp.kernel
def vp_rank(count_b: wp.array2d(dtype=wp.int32), ok_b: wp.array2d(dtype=wp.int32),
            w_raw_b: wp.array2d(dtype=wp.float64), max_pair_lines: int, sel_b: wp.array2d(dtype=wp.int32),
            meta_b: wp.array2d(dtype=wp.int32), w_max_b: wp.array2d(dtype=wp.float64)):
    # meta: [0] lines that count, [1] candidate lines
    b, j = wp.tid()
    count = count_b[b]
    ok = ok_b[b]
    w_raw = w_raw_b[b]
    sel = sel_b[b]
    meta = meta_b[b]
    w_max = w_max_b[b]
    sel[j] = 0
    n = count[0]
    if j >= n or ok[j] == 0:
        return
    wp.atomic_add(meta, 0, 1)
    wj = w_raw[j]
    rank = int(0)
    for k in range(n):
        if ok[k] != 0:
            wk = w_raw[k]
            if wk > wj or (wk == wj and k < j):
                rank += 1
    if rank == 0:
        w_max[0] = wj
    if rank < max_pair_lines:
        sel[j] = 1
        wp.atomic_add(meta, 1, 1)


@wp.kernel
def vp_candidates(count_b: wp.array2d(dtype=wp.int32), sel_b: wp.array2d(dtype=wp.int32),
                  offsets_b: wp.array2d(dtype=wp.int32), w_raw_b: wp.array2d(dtype=wp.float64),
                  w_max_b: wp.array2d(dtype=wp.float64), cand_b: wp.array2d(dtype=wp.int32),
                  wts_b: wp.array2d(dtype=wp.float64)):
    # offsets: one exclusive scan of all frames' selection flags (flattened): frame b's own
    # offsets are offsets[b, j] - offsets[b, 0]
    b, j = wp.tid()
    count = count_b[b]
    sel = sel_b[b]
    offsets = offsets_b[b]
    w_raw = w_raw_b[b]
    w_max = w_max_b[b]
    cand = cand_b[b]
    wts = wts_b[b]
    if j >= count[0]:
        wts[j] = wp.float64(0.0)
        return
    wts[j] = w_raw[j] / w_max[0]  # zero where the line does not count
    if sel[j] != 0:
        cand[offsets[j] - offsets[0]] = j


@wp.kernel
def vp_pairs(meta_b: wp.array2d(dtype=wp.int32), cand_b: wp.array2d(dtype=wp.int32),
             ln_b: wp.array2d(dtype=wp.vec3d), p: VPParams, V_b: wp.array2d(dtype=wp.vec3d),
             good_b: wp.array2d(dtype=wp.int32), inside_b: wp.array2d(dtype=wp.int32),
             pair_b: wp.array2d(dtype=wp.vec2i)):
    # pair q of the candidates in np.triu_indices(m, k=1) order
    f, q = wp.tid()  # (f: the frame; b is the pair's second candidate)
    meta = meta_b[f]
    cand = cand_b[f]
    ln = ln_b[f]
    V = V_b[f]
    good = good_b[f]
    inside = inside_b[f]
    pair = pair_b[f]
    good[q] = 0
    inside[q] = 0
    m = meta[1]
    if q >= m * (m - 1) // 2:
        return
    a = int(0)
    while (a + 1) * (2 * m - a - 2) // 2 <= q:
        a += 1
    b = q - a * (2 * m - a - 1) // 2 + a + 1
    i = cand[a]
    j = cand[b]
    x = ln[i]
    y = ln[j]
    c = wp.vec3d(x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
    nv = wp.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    if not (nv > wp.float64(1e-12)):
        return  # identical lines give no point
    c = c / nv
    if c[2] < wp.float64(0.0):
        c = -c
    V[q] = c
    good[q] = 1
    pair[q] = wp.vec2i(i, j)
    if _in_region(c, p):
        inside[q] = 1


@wp.kernel
def vp_rho(count_b: wp.array2d(dtype=wp.int32), good_b: wp.array2d(dtype=wp.int32),
           V_b: wp.array2d(dtype=wp.vec3d), ln_b: wp.array2d(dtype=wp.vec3d), basis_b: wp.array2d(dtype=wp.vec4d),
           p: VPParams, stride: int, rho_b: wp.array3d(dtype=wp.float64)):
    # launch dim (B, stride, pairs): thread (t, q) fills rho[j, q] for the lines j = t,
    # t + stride, ... below the count (the threads of a warp read neighbouring pairs of one
    # line; a launch sized by the capacity stays small)
    b, t, q = wp.tid()
    count = count_b[b]
    good = good_b[b]
    V = V_b[b]
    ln = ln_b[b]
    basis = basis_b[b]
    rho = rho_b[b]
    if good[q] == 0:
        return
    j = t
    while j < count[0]:
        rho[j, q] = _rho(V[q], ln[j], basis[j], p)
        j += stride


# ----------------------------------------------------------------------------- the solve


@wp.func
def _bsum(x: wp.float64) -> wp.float64:
    return wp.tile_extract(wp.tile_sum(wp.tile(x)), 0)


@wp.func
def _bsum_i(x: int) -> int:
    return wp.tile_extract(wp.tile_sum(wp.tile(x)), 0)


@wp.func
def _best_pair(t: int, nt: int, n: int, n_pairs: int, good: wp.array(dtype=wp.int32),
               inside: wp.array(dtype=wp.int32), only_inside: int, rho: wp.array2d(dtype=wp.float64),
               w: wp.array(dtype=wp.float64), score: wp.array(dtype=wp.float64)):
    # the host's best_candidate: scores rho @ w, then the first candidate (lowest pair
    # index) within TIE_REL of the best
    best = wp.float64(-1.0)
    q = t
    while q < n_pairs:
        s = wp.float64(-1.0)
        if good[q] != 0 and (only_inside == 0 or inside[q] != 0):
            s = wp.float64(0.0)
            for j in range(n):
                s += rho[j, q] * w[j]
        score[q] = s  # (read back below by this thread only)
        best = wp.max(best, s)
        q += nt
    top = wp.tile_extract(wp.tile_max(wp.tile(best)), 0)
    mine = BIG
    if top >= wp.float64(0.0):
        floor = top - TIE_REL * wp.abs(top)
        q = t
        while q < n_pairs and mine == BIG:
            if score[q] >= floor:
                mine = q
            q += nt
    k = wp.tile_extract(wp.tile_min(wp.tile(mine)), 0)
    sc = wp.float64(-1.0)
    if k != BIG:
        sc = score[k]  # (written by its owner before the reductions above: a barrier)
    return k, sc


@wp.func
def _refine(v0: wp.vec3d, t: int, nt: int, n: int, w: wp.array(dtype=wp.float64), ln: wp.array(dtype=wp.vec3d),
            basis: wp.array(dtype=wp.vec4d), p: VPParams, s: wp.float64, tol: wp.float64) -> wp.vec3d:
    # the host's refine: IRLS with Tukey weights, each step the smallest eigenvector of the
    # weighted normal matrix
    ks = s * s * p.c_tukey * p.c_tukey
    v = v0
    frame = wp.identity(3, dtype=wp.float64)
    for _it in range(p.max_iter):
        # one block reduction a step: the normal matrix, with the count of lines of non-zero
        # weight in its slot [1, 0] (the matrix is symmetric: [1, 0] is [0, 1])
        m = wp.mat33d()
        j = t
        while j < n:
            num, var = _num_var(v, ln[j], basis[j], p.s_th2, p.s_pxn2, ks)
            u = wp.max(wp.float64(1.0) - (num * num) / var, wp.float64(0.0))
            u = u * u * w[j]
            if u != wp.float64(0.0):
                l = ln[j]
                o = (u / var) * wp.outer(l, l)
                o[1, 0] = wp.float64(1.0)
                m += o
            j += nt
        m = wp.tile_extract(wp.tile_sum(wp.tile(m, preserve_type=True)), 0)
        if m[1, 0] < wp.float64(1.5):  # fewer than two lines of non-zero weight
            break
        m[1, 0] = m[0, 1]
        e, frame, lam_mid, lam_max = smallest_eigvec(m, frame)
        if not (wp.isfinite(e[0]) and wp.isfinite(e[1]) and wp.isfinite(e[2])):
            break
        if lam_mid <= RANK_REL * lam_max:
            break  # the weighted lines are one line (duplicates): no point to move to
        if wp.dot(e, v) < wp.float64(0.0):
            e = -e
        step = wp.length(e - v)
        v = e
        if step < tol:
            break
    return v


@wp.func
def _support(v: wp.vec3d, t: int, nt: int, n: int, w: wp.array(dtype=wp.float64), ln: wp.array(dtype=wp.vec3d),
             basis: wp.array(dtype=wp.vec4d), p: VPParams) -> wp.float64:
    acc = wp.float64(0.0)
    j = t
    while j < n:
        r = _residual(v, ln[j], basis[j], p) / p.chi
        acc += w[j] * wp.max(wp.float64(1.0) - r * r, wp.float64(0.0))
        j += nt
    return _bsum(acc)


@wp.func
def _median_abs(t: int, nt: int, n: int, a: wp.array(dtype=wp.float64), m: int) -> wp.float64:
    # median of the entries a[j] >= 0 (m of them; the others are -1), by rank counting
    hi = wp.float64(-1.0)
    lo = wp.float64(-1.0)
    j = t
    while j < n:
        aj = a[j]
        if aj >= wp.float64(0.0):
            rank = int(0)
            for k in range(n):
                ak = a[k]
                if ak >= wp.float64(0.0) and (ak < aj or (ak == aj and k < j)):
                    rank += 1
            if rank == m // 2:
                hi = aj
            if rank == m // 2 - 1:
                lo = aj
        j += nt
    hi = wp.tile_extract(wp.tile_max(wp.tile(hi)), 0)
    if m % 2 == 1:
        return hi
    lo = wp.tile_extract(wp.tile_max(wp.tile(lo)), 0)
    return (lo + hi) / wp.float64(2.0)


@wp.func
def _forward_choice(rec: wp.array(dtype=wp.float64), n_found: int, found_pair: wp.array(dtype=wp.int32),
                    p: VPParams) -> int:
    # the host's _choose_forward without a camera: in the region, a share of the best
    # in-region support, nearest the centre (ties: the lower pair)
    top = wp.float64(-1.0)
    for f in range(n_found):
        vf = wp.vec3d(rec[R_FOUND + 4 * f], rec[R_FOUND + 4 * f + 1], rec[R_FOUND + 4 * f + 2])
        if _in_region(vf, p):
            top = wp.max(top, rec[R_FOUND + 4 * f + 3])
    if top < wp.float64(0.0):
        return -1
    best = int(-1)
    best_pair = BIG
    best_cost = wp.float64(0.0)
    for f in range(n_found):
        vf = wp.vec3d(rec[R_FOUND + 4 * f], rec[R_FOUND + 4 * f + 1], rec[R_FOUND + 4 * f + 2])
        if _in_region(vf, p) and rec[R_FOUND + 4 * f + 3] >= p.share * top:
            c = _axis_cost(vf, p)
            # (Warp evaluates both sides of `or`: no index that may be -1 here)
            if best < 0 or c < best_cost or (c == best_cost and found_pair[f] < best_pair):
                best = f
                best_pair = found_pair[f]
                best_cost = c
    return best


@wp.func
def _final_fit(v0: wp.vec3d, t: int, nt: int, n: int, ok: wp.array(dtype=wp.int32), w_fit: wp.array(dtype=wp.float64),
               absr: wp.array(dtype=wp.float64), ln: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec4d),
               p: VPParams):
    # the host's final_fit after the fit weights: refit, then the adaptive scale
    v = v0
    v_fit = _refine(v, t, nt, n, w_fit, ln, basis, p, wp.float64(1.0), wp.float64(1e-10))
    if _in_region(v_fit, p):
        v = v_fit
    s_fit = wp.float64(1.0)
    for _round in range(2):
        cur = int(0)
        j = t
        while j < n:
            r = _residual(v, ln[j], basis[j], p)
            absr[j] = wp.float64(-1.0)
            if ok[j] != 0 and w_fit[j] > wp.float64(0.0) and wp.abs(r) < p.chi * s_fit:
                absr[j] = wp.abs(r)
                cur += 1
            j += nt
        m = _bsum_i(cur)  # (also the barrier before every thread reads absr)
        if m < 4:
            break
        med = _median_abs(t, nt, n, absr, m)
        s_new = wp.min(wp.max(wp.float64(1.4826) * med, p.min_scale), wp.float64(1.0))
        if s_new >= s_fit * wp.float64(0.95):
            break
        v_new = _refine(v, t, nt, n, w_fit, ln, basis, p, s_new, wp.float64(1e-10))
        if not _in_region(v_new, p):
            break
        v = v_new
        s_fit = s_new
    return v, s_fit


@wp.func
def _sym2_eig(a: wp.float64, b: wp.float64, d: wp.float64):
    # eigenvalues (lo, hi) of [[a, b], [b, d]]
    h = wp.float64(0.5) * (a + d)
    r = wp.sqrt(wp.float64(0.25) * (a - d) * (a - d) + b * b)
    return h - r, h + r


@wp.func
def _inlier_sums(v: wp.vec3d, x: wp.float64, y: wp.float64, s_fit: wp.float64, t: int, nt: int, n: int,
                 ok: wp.array(dtype=wp.int32), wts: wp.array(dtype=wp.float64), unit: wp.array(dtype=wp.vec3d),
                 ln: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec4d), points: wp.array(dtype=wp.vec2d),
                 p: VPParams, inl: wp.array(dtype=wp.int32)) -> wp.mat33d:
    # the inlier flags, and in one block reduction the sums of confidence() and
    # uncertainty(), as rows: the weighted normals' moments (a, b, d), the normals' moments
    # over their variances, (inlier weight, weight of all lines that count, squared
    # residuals); the inlier count is summed apart from the flags (_count_inliers)
    m = wp.mat33d()
    j = t
    while j < n:
        r = _residual(v, ln[j], basis[j], p)
        inl[j] = 0
        if ok[j] != 0:
            m[2, 1] = m[2, 1] + wts[j]
            if wp.abs(r) < p.chi * s_fit:
                inl[j] = 1
                wj = wts[j]
                u = unit[j]
                q = points[j]
                dx = x - q[0]
                dy = y - q[1]
                var = p.s_px * p.s_px + (dx * dx + dy * dy) * p.s_th2
                m += wp.mat33d(wj * u[0] * u[0], wj * u[0] * u[1], wj * u[1] * u[1],
                               u[0] * u[0] / var, u[0] * u[1] / var, u[1] * u[1] / var,
                               wj, wp.float64(0.0), r * r)
        j += nt
    return wp.tile_extract(wp.tile_sum(wp.tile(m, preserve_type=True)), 0)


@wp.func
def _count_inliers(t: int, nt: int, n: int, inl: wp.array(dtype=wp.int32)) -> int:
    c = int(0)
    j = t
    while j < n:
        c += inl[j]
        j += nt
    return _bsum_i(c)


@wp.func
def _finish(v0: wp.vec3d, t: int, nt: int, n: int, ok: wp.array(dtype=wp.int32), wts: wp.array(dtype=wp.float64),
            w_fit: wp.array(dtype=wp.float64), absr: wp.array(dtype=wp.float64), unit: wp.array(dtype=wp.vec3d),
            ln: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec4d), points: wp.array(dtype=wp.vec2d),
            p: VPParams, inl: wp.array(dtype=wp.int32), rec: wp.array(dtype=wp.float64)) -> bool:
    # the host's finish: final fit, inliers, the VP in pixels, confidence and sigma_px
    v, s_fit = _final_fit(v0, t, nt, n, ok, w_fit, absr, ln, basis, p)
    X = p.scale * v[0] + p.cx * v[2]
    Y = p.scale * v[1] + p.cy * v[2]
    # the host's to_pixels, _to_pixel_point (1e7: vp.MAX_COORD)
    finite = wp.abs(v[2]) * wp.float64(1e7) > wp.sqrt(X * X + Y * Y)
    x = wp.float64(0.0)
    y = wp.float64(0.0)
    if finite:
        x = X / v[2]
        y = Y / v[2]
    m = _inlier_sums(v, x, y, s_fit, t, nt, n, ok, wts, unit, ln, basis, points, p, inl)
    n_in = _count_inliers(t, nt, n, inl)
    if n_in < p.min_inliers or not finite or not _in_region(v, p):
        return False
    if t == 0:
        share = m[2, 0] / m[2, 1]
        support = wp.float64(1.0) - wp.exp(-wp.float64(n_in - 2) / wp.float64(2.0))
        e0, e1 = _sym2_eig(m[0, 0], m[0, 1], m[0, 2])
        spread = wp.float64(0.0)
        if e1 > wp.float64(0.0):
            spread = wp.sqrt(wp.max(e0, wp.float64(0.0)) / e1)
        cond = wp.min(wp.float64(1.0), spread / wp.sin(wp.float64(0.08726646259971647)))  # 5 degrees
        rec[R_STATUS] = wp.float64(1.0)
        rec[R_V] = v[0]
        rec[R_V + 1] = v[1]
        rec[R_V + 2] = v[2]
        rec[R_N_IN] = wp.float64(n_in)
        rec[R_SHARE] = share
        rec[R_SPREAD] = spread
        rec[R_CONF] = wp.clamp(share * support * cond, wp.float64(0.0), wp.float64(1.0))
        rec[R_SCALE] = s_fit
        h0, _h1 = _sym2_eig(m[1, 0], m[1, 1], m[1, 2])
        rec[R_SIGMA] = wp.float64(-1.0)
        if h0 > wp.float64(0.0):
            s2 = wp.max(s_fit * s_fit, m[2, 2] / wp.float64(wp.max(1, n_in - 2)))
            rec[R_SIGMA] = wp.sqrt(s2 / h0)
    return True


@wp.func
def _dominant_vps(t: int, nt: int, n: int, n_pairs: int, p: VPParams, wts: wp.array(dtype=wp.float64),
                  ln: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec4d), V: wp.array(dtype=wp.vec3d),
                  good: wp.array(dtype=wp.int32), inside: wp.array(dtype=wp.int32), rho: wp.array2d(dtype=wp.float64),
                  w_left: wp.array(dtype=wp.float64), label: wp.array(dtype=wp.int32),
                  found_pair: wp.array(dtype=wp.int32), rec: wp.array(dtype=wp.float64),
                  score: wp.array(dtype=wp.float64)) -> int:
    # the host's dominant_vps: each VP takes its inlier lines away (label: which VP took a line)
    n_found = int(0)
    for _round in range(p.n_vps):
        left = int(0)
        j = t
        while j < n:
            if w_left[j] > wp.float64(0.0):
                left += 1
            j += nt
        if _bsum_i(left) < 2:
            break
        k, sc = _best_pair(t, nt, n, n_pairs, good, inside, 0, rho, w_left, score)
        if k == BIG or not (sc > wp.float64(0.0)):
            break
        v = _refine(V[k], t, nt, n, w_left, ln, basis, p, wp.float64(1.0), wp.float64(1e-7))
        sup = _support(v, t, nt, n, wts, ln, basis, p)
        j = t
        while j < n:
            if wp.abs(_residual(v, ln[j], basis[j], p)) < p.chi and w_left[j] > wp.float64(0.0):
                label[j] = n_found
                w_left[j] = wp.float64(0.0)
            j += nt
        if t == 0:
            rec[R_FOUND + 4 * n_found] = v[0]
            rec[R_FOUND + 4 * n_found + 1] = v[1]
            rec[R_FOUND + 4 * n_found + 2] = v[2]
            rec[R_FOUND + 4 * n_found + 3] = sup
            found_pair[n_found] = k
        n_found += 1
        _bsum_i(0)  # barrier: the record and the labels before anyone reads them
    return n_found


@wp.func
def _fit_weights(v: wp.vec3d, chosen: int, t: int, nt: int, n: int, p: VPParams, ok: wp.array(dtype=wp.int32),
                 wts: wp.array(dtype=wp.float64), ln: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec4d),
                 label: wp.array(dtype=wp.int32), w_fit: wp.array(dtype=wp.float64)):
    # the host's final_fit weights: zero for a line that another dominant VP claimed and the
    # chosen one (dominant VP `chosen`, or -1: a candidate at v) does not hold
    j = t
    while j < n:
        w_fit[j] = wts[j]
        if label[j] >= 0 and label[j] != chosen:
            if chosen >= 0 or not (ok[j] != 0 and wp.abs(_residual(v, ln[j], basis[j], p)) < p.chi):
                w_fit[j] = wp.float64(0.0)
        j += nt


@wp.kernel
def vp_solve(count_b: wp.array2d(dtype=wp.int32), meta_b: wp.array2d(dtype=wp.int32), n_pairs: int, p: VPParams,
             ok_b: wp.array2d(dtype=wp.int32), wts_b: wp.array2d(dtype=wp.float64),
             unit_b: wp.array2d(dtype=wp.vec3d), ln_b: wp.array2d(dtype=wp.vec3d),
             basis_b: wp.array2d(dtype=wp.vec4d), points_b: wp.array2d(dtype=wp.vec2d),
             V_b: wp.array2d(dtype=wp.vec3d), good_b: wp.array2d(dtype=wp.int32),
             inside_b: wp.array2d(dtype=wp.int32), pair_b: wp.array2d(dtype=wp.vec2i),
             rho_b: wp.array3d(dtype=wp.float64), w_left_b: wp.array2d(dtype=wp.float64),
             w_fit_b: wp.array2d(dtype=wp.float64), label_b: wp.array2d(dtype=wp.int32),
             absr_b: wp.array2d(dtype=wp.float64), found_pair_b: wp.array2d(dtype=wp.int32),
             inl_b: wp.array2d(dtype=wp.int32), rec_b: wp.array2d(dtype=wp.float64),
             score_b: wp.array2d(dtype=wp.float64)):
    # one block a frame: launch_tiled(dim=[B]) gives (block = frame b, thread t of the block)
    b, t = wp.tid()
    count = count_b[b]
    meta = meta_b[b]
    ok = ok_b[b]
    wts = wts_b[b]
    unit = unit_b[b]
    ln = ln_b[b]
    basis = basis_b[b]
    points = points_b[b]
    V = V_b[b]
    good = good_b[b]
    inside = inside_b[b]
    pair = pair_b[b]
    rho = rho_b[b]
    w_left = w_left_b[b]
    w_fit = w_fit_b[b]
    label = label_b[b]
    absr = absr_b[b]
    found_pair = found_pair_b[b]
    inl = inl_b[b]
    rec = rec_b[b]
    score = score_b[b]
    nt = wp.block_dim()
    n = count[0]
    if t == 0:
        for i in range(RECORD + 4 * p.n_vps):
            rec[i] = wp.float64(0.0)
        rec[R_SIGMA] = wp.float64(-1.0)
    j = t
    while j < n:
        w_left[j] = wts[j]
        label[j] = -1
        inl[j] = 0
        j += nt
    if meta[0] < 2 or _bsum_i(0) != 0:  # (the sum: a barrier after the writes above)
        return
    n_found = _dominant_vps(t, nt, n, n_pairs, p, wts, ln, basis, V, good, inside, rho, w_left, label, found_pair,
                            rec, score)
    if t == 0:
        rec[R_N_FOUND] = wp.float64(n_found)
    # the forward choice among the dominant VPs, else the best candidate in the region
    for strategy in range(2):
        k = int(-1)
        sc = wp.float64(0.0)
        v = wp.vec3d()
        chosen = int(-1)
        if strategy == 0:
            chosen = _forward_choice(rec, n_found, found_pair, p)
            if chosen >= 0:
                k = found_pair[chosen]
                sc = rec[R_FOUND + 4 * chosen + 3]
                v = wp.vec3d(rec[R_FOUND + 4 * chosen], rec[R_FOUND + 4 * chosen + 1], rec[R_FOUND + 4 * chosen + 2])
        else:
            k, sc = _best_pair(t, nt, n, n_pairs, good, inside, 1, rho, wts, score)
            if k == BIG or not (sc > wp.float64(0.0)):
                k = -1
            else:
                v = _refine(V[k], t, nt, n, wts, ln, basis, p, wp.float64(1.0), wp.float64(1e-10))
        if k < 0:
            continue
        _fit_weights(v, chosen, t, nt, n, p, ok, wts, ln, basis, label, w_fit)
        if _finish(v, t, nt, n, ok, wts, w_fit, absr, unit, ln, basis, points, p, inl, rec):
            if t == 0:
                rec[R_SCORE] = sc
                rec[R_PAIR_I] = wp.float64(pair[k][0])
                rec[R_PAIR_J] = wp.float64(pair[k][1])
            return


# ----------------------------------------------------------------------------- confidence

#: Fields of the confidence features (float64), by index: the model's feature vector
#: (vpaccel.confidence.MODEL["names"], 7 entries), the covariance [[a, b], [b, d]] of the
#: supporting lines' intersection (input pixels squared, before the model's factor; NaN
#: without), the count of supporting lines (-1: no VP).
Q_X = wp.constant(0)
Q_COV = wp.constant(7)
Q_N = wp.constant(10)
QUALITY = 11


@wp.func
def _support_sums(vx: wp.float64, vy: wp.float64, t: int, nt: int, n: int, unit: wp.array(dtype=wp.vec3d),
                  seg_cw: wp.array(dtype=wp.vec2l), work_scale: wp.float64, support_px: wp.float64,
                  near_px: wp.float64) -> wp.mat33d:
    # one block reduction, as rows: the supporting normals' moments (a, b, d); (supporting
    # weight, all weight, squared residuals); (supporting, near and all lines: counts)
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    m = wp.mat33d()
    j = t
    while j < n:
        u = unit[j]
        if u[0] != zero or u[1] != zero:
            w = wp.max(wp.float64(seg_cw[j][0]), zero)
            r = (u[0] * vx + u[1] * vy + u[2]) * work_scale
            if wp.abs(r) < support_px:
                m += wp.mat33d(u[0] * u[0], u[0] * u[1], u[1] * u[1], w, w, r * r, one, zero, one)
            elif wp.abs(r) < near_px:
                m += wp.mat33d(zero, zero, zero, zero, w, zero, zero, one, one)
            else:
                m += wp.mat33d(zero, zero, zero, zero, w, zero, zero, zero, one)
        j += nt
    return wp.tile_extract(wp.tile_sum(wp.tile(m, preserve_type=True)), 0)


@wp.kernel
def quality_features(count_b: wp.array2d(dtype=wp.int32), unit_b: wp.array2d(dtype=wp.vec3d),
                     seg_cw_b: wp.array2d(dtype=wp.vec2l), rec_b: wp.array2d(dtype=wp.float64), p: VPParams,
                     work_scale: wp.float64, support_px: wp.float64, near_px: wp.float64, floor_px: wp.float64,
                     out_b: wp.array2d(dtype=wp.float64)):
    # vpaccel.confidence.features of the VP in `rec` and the segments (votes: their point
    # counts), thesis = 0; one block a frame (f: the frame; b is a moment below)
    f, t = wp.tid()
    count = count_b[f]
    unit = unit_b[f]
    seg_cw = seg_cw_b[f]
    rec = rec_b[f]
    out = out_b[f]
    v = wp.vec3d(rec[R_V], rec[R_V + 1], rec[R_V + 2])
    found = rec[R_STATUS] != wp.float64(0.0)
    vx = wp.float64(0.0)
    vy = wp.float64(0.0)
    if found:
        vx = (p.scale * v[0] + p.cx * v[2]) / v[2]
        vy = (p.scale * v[1] + p.cy * v[2]) / v[2]
    m = _support_sums(vx, vy, t, wp.block_dim(), count[0], unit, seg_cw, work_scale, support_px, near_px)
    if t != 0:
        return
    zero = wp.float64(0.0)
    for i in range(3):
        out[Q_COV + i] = wp.float64(wp.nan)
    if not found:
        out[Q_N] = wp.float64(-1.0)
        return
    a = m[0, 0]
    b = m[0, 1]
    d = m[0, 2]
    n_sup = int(m[2, 0])
    share = zero
    if m[1, 1] > zero:
        share = m[1, 0] / m[1, 1]
    sigma_w = wp.float64(10.0)  # working px: "unknown" for fewer than two lines
    cond = zero
    if n_sup >= 2:
        lo, hi = _sym2_eig(a, b, d)
        if hi > zero:
            cond = wp.sqrt(wp.max(lo, zero) / hi)
        if lo > wp.float64(1e-12):
            s2 = wp.max(floor_px * floor_px, m[1, 2] / wp.float64(wp.max(1, n_sup - 2)))
            sigma_w = wp.sqrt(s2 / lo)
            k = s2 / (a * d - b * b) / (work_scale * work_scale)
            out[Q_COV] = k * d
            out[Q_COV + 1] = -k * b
            out[Q_COV + 2] = k * a
    out[Q_X] = wp.float64(1.0)
    out[Q_X + 1] = wp.log(wp.min(wp.max(sigma_w, wp.float64(1e-3)), wp.float64(1e3)))
    out[Q_X + 2] = wp.log(wp.float64(1.0) + wp.float64(n_sup))
    out[Q_X + 3] = share
    out[Q_X + 4] = cond
    out[Q_X + 5] = zero
    out[Q_X + 6] = m[2, 1] / wp.max(wp.float64(1.0), m[2, 2])
    out[Q_N] = wp.float64(n_sup)

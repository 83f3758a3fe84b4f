"""Hough peaks to image lines on the device: top-K, sub-bin refinement, dual-space lines,
greedy duplicate removal, compaction (see :func:`vpaccel.hough.device_lines`).

The host path (``vpaccel.core.hough``: ``_finish_peaks``, ``DualGeometry.lines``,
``_canonical``, ``_merge_lines``) sorts, refines and merges a few hundred candidate peaks on
the host; these kernels compute the same lines, operation for operation in float64 (compiled
without FMA contraction), so that a frame needs no host round trip between the votes and
the segments, and the lines equal the host's bit for bit.

1. ``rank_peaks`` (one thread per candidate of one space): the candidate's rank in the
   host's order (votes descending, then row, then column; cells are unique, so the rank is
   a permutation) by counting the candidates before it; the first ``k`` are refined (the
   parabola or centroid of the 3x3 neighbourhood, no refinement across the accumulator's
   edge) and turned into canonical lines at their rank.
2. ``merge_order`` (one thread per ranked line of both spaces): the line's place in the
   stable order by votes of the two lists one after the other, which is the host's
   ``argsort(-votes, kind="stable")``; also its offset ``rc`` at the image centre.
3. ``merge_block`` (one block, its threads sharing out the lines): line ``i`` is dropped
   when a kept earlier line duplicates it, kept when every earlier duplicate is dropped,
   and stays undecided otherwise. Decisions are final once made (they depend only on
   earlier, decided lines), so any interleaving of threads gives the greedy pass's answer;
   the block repeats its pass until nothing is undecided (a chain of duplicates is decided
   one link a round; 3-8 rounds on photos and renders; on Warp's CPU backend one thread
   runs in order and one round decides everything).
4. ``compact_kept``: the kept lines in order into the output, the first ``max_lines``;
   slots past them hold a line that meets no pixel.

Batched (the batch axis of the device chain): every per-frame array has a leading axis of
B frames, the batch index is the first launch index (``b, i = wp.tid()``; ``merge_block``
runs one block per frame), and each kernel takes frame b's 1-d views at its top, so the
bodies are those of one frame. Counters are (B, k) (``kn``: ranked peaks of space 0 and 1,
lines of both, lines kept; ``n_all``/``n_kept`` (B, 1) columns of it). A single frame is a
batch of one.
"""

import warp as wp

wp.set_module_options({"enable_backward": False, "fuse_fp": False})

UNDECIDED = wp.constant(0)
KEEP = wp.constant(1)
DROP = wp.constant(2)


@wp.func
def _before(va: int, ra: int, ca: int, vb: int, rb: int, cb: int) -> bool:
    # candidate a comes before b: more votes, then the lower row, then the lower column
    if va != vb:
        return va > vb
    if ra != rb:
        return ra < rb
    return ca < cb


@wp.func
def _parabola(lo: wp.float64, mid: wp.float64, hi: wp.float64) -> wp.float64:
    den = lo - wp.float64(2.0) * mid + hi
    if den < wp.float64(0.0):
        off = wp.float64(0.5) * (lo - hi) / den
        return wp.clamp(off, wp.float64(-0.5), wp.float64(0.5))
    return wp.float64(0.0)


@wp.func
def _hood(hood: wp.array2d(dtype=wp.int32), i: int, r: int, c: int) -> wp.float64:
    return wp.float64(hood[i, r * 3 + c])


@wp.func
def _offsets(hood: wp.array2d(dtype=wp.int32), i: int, how: int) -> wp.vec2d:
    # how: 0 none, 1 centroid, 2 parabola (the host's _refine_offsets)
    if how == 1:
        tot = wp.float64(0.0)
        for t in range(9):
            tot += wp.float64(hood[i, t])
        if not (tot > wp.float64(0.0)):
            tot = wp.float64(1.0)
        r2 = _hood(hood, i, 2, 0) + _hood(hood, i, 2, 1) + _hood(hood, i, 2, 2)
        r0 = _hood(hood, i, 0, 0) + _hood(hood, i, 0, 1) + _hood(hood, i, 0, 2)
        c2 = _hood(hood, i, 0, 2) + _hood(hood, i, 1, 2) + _hood(hood, i, 2, 2)
        c0 = _hood(hood, i, 0, 0) + _hood(hood, i, 1, 0) + _hood(hood, i, 2, 0)
        return wp.vec2d((r2 - r0) / tot, (c2 - c0) / tot)
    if how == 2:
        return wp.vec2d(_parabola(_hood(hood, i, 0, 1), _hood(hood, i, 1, 1), _hood(hood, i, 2, 1)),
                        _parabola(_hood(hood, i, 1, 0), _hood(hood, i, 1, 1), _hood(hood, i, 1, 2)))
    return wp.vec2d(wp.float64(0.0), wp.float64(0.0))


@wp.func
def canonical(a: wp.float64, b: wp.float64, c: wp.float64) -> wp.vec3d:
    """a^2 + b^2 = 1, (a, b) = (cos t, sin t) with t in [0, pi): the host's _canonical."""
    norm = wp.sqrt(a * a + b * b)
    if not (norm > wp.float64(0.0)):
        norm = wp.float64(1.0)
    a = a / norm
    b = b / norm
    c = c / norm
    if b < wp.float64(0.0) or (b == wp.float64(0.0) and a < wp.float64(0.0)):
        a = -a
        b = -b
        c = -c
    # no negative zeros (the host adds 0.0)
    return wp.vec3d(a + wp.float64(0.0), b + wp.float64(0.0), c + wp.float64(0.0))


@wp.kernel
def rank_peaks(
    count_b: wp.array2d(dtype=wp.int32),
    cells_b: wp.array2d(dtype=wp.vec2i),
    votes_b: wp.array2d(dtype=wp.int32),
    hood_b: wp.array3d(dtype=wp.int32),
    space: int,
    k: int,
    how: int,
    rows: int,
    cols: int,
    slopes: int,
    step: int,
    centre: int,
    span: int,
    kn_b: wp.array2d(dtype=wp.int32),
    out_lines_b: wp.array2d(dtype=wp.vec3d),
    out_votes_b: wp.array2d(dtype=wp.int32),
):
    b, i = wp.tid()
    count = count_b[b]
    cells = cells_b[b]
    votes = votes_b[b]
    hood = hood_b[b]
    kn = kn_b[b]
    out_lines = out_lines_b[b]
    out_votes = out_votes_b[b]
    n = wp.min(count[space], cells.shape[0])
    if i == 0:
        kn[space] = wp.min(n, k)
    if i >= n:
        return
    v = votes[i]
    ci = cells[i]
    rank = int(0)
    for j in range(n):
        cj = cells[j]
        if _before(votes[j], cj[0], cj[1], v, ci[0], ci[1]):
            rank += 1
    if rank >= k:
        return
    off = _offsets(hood, i, how)
    dr = off[0]
    dc = off[1]
    if ci[0] == 0 or ci[0] == rows - 1:
        dr = wp.float64(0.0)
    if ci[1] == 0 or ci[1] == cols - 1:
        dc = wp.float64(0.0)
    row = wp.float64(ci[0]) + dr
    col = wp.float64(ci[1]) + dc
    # DualGeometry.lines: slope m of the row, intercept c at u0 of the column, then the line
    # through (u0, c) with that slope; span = U - 1 - u0
    m = (row - wp.float64(slopes)) / wp.float64(slopes)
    icpt = col * wp.float64(step) / wp.float64(slopes) - wp.float64(span)
    c = icpt - m * wp.float64(centre)
    line = wp.vec3d()
    if space == 0:
        line = canonical(m, wp.float64(-1.0), c)
    else:
        line = canonical(wp.float64(-1.0), m, c)
    out_lines[space * k + rank] = line
    out_votes[space * k + rank] = v


@wp.kernel
def merge_order(
    kn_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    votes_b: wp.array2d(dtype=wp.int32),
    k: int,
    cx: wp.float64,
    cy: wp.float64,
    n_all_b: wp.array2d(dtype=wp.int32),
    out_lines_b: wp.array2d(dtype=wp.vec3d),
    out_votes_b: wp.array2d(dtype=wp.int32),
    out_rc_b: wp.array2d(dtype=wp.float64),
):
    b, t = wp.tid()
    kn = kn_b[b]
    lines = lines_b[b]
    votes = votes_b[b]
    n_all = n_all_b[b]
    out_lines = out_lines_b[b]
    out_votes = out_votes_b[b]
    out_rc = out_rc_b[b]
    s = t // k
    p = t - s * k
    if t == 0:
        n_all[0] = kn[0] + kn[1]
    if p >= kn[s]:
        return
    v = votes[t]
    o = 1 - s
    rank = p
    for q in range(kn[o]):
        w = votes[o * k + q]
        if w > v or (s == 1 and w == v):
            rank += 1
    ln = lines[t]
    out_lines[rank] = ln
    out_votes[rank] = v
    out_rc[rank] = ln[0] * cx + ln[1] * cy + ln[2]


@wp.func
def _duplicates(lines: wp.array(dtype=wp.vec3d), rc: wp.array(dtype=wp.float64), j: int, i: int,
                cos_tol: wp.float64, merge_px: wp.float64) -> bool:
    # line i duplicates the earlier line j (the host's _merge_lines, evaluated the same way)
    lj = lines[j]
    li = lines[i]
    dot = lj[0] * li[0]
    dot = dot + lj[1] * li[1]
    sign = wp.float64(1.0)
    if dot < wp.float64(0.0):
        sign = wp.float64(-1.0)
    return wp.abs(dot) >= cos_tol and wp.abs(rc[j] - sign * rc[i]) < merge_px


@wp.func
def _decide(lines: wp.array(dtype=wp.vec3d), rc: wp.array(dtype=wp.float64), state: wp.array(dtype=wp.int32),
            i: int, cos_tol: wp.float64, merge_px: wp.float64) -> int:
    undecided = int(0)
    for j in range(i):
        sj = state[j]
        if sj != DROP and _duplicates(lines, rc, j, i, cos_tol, merge_px):
            if sj == KEEP:
                return DROP
            undecided = 1
    if undecided != 0:
        return UNDECIDED
    return KEEP


@wp.kernel
def merge_block(
    n_all_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    rc_b: wp.array2d(dtype=wp.float64),
    cos_tol: wp.float64,
    merge_px: wp.float64,
    state_b: wp.array2d(dtype=wp.int32),
):
    # one block per frame (wp.launch_tiled, dim [B]: block b, lane t): rounds until every
    # line is decided, each round a pass of the block's threads over the undecided lines,
    # then a block reduction of the lines still undecided (also the barrier between rounds).
    # The lowest undecided line has every earlier line decided, so each round decides at
    # least one: it ends. (Every thread of a block loops the same rounds: the reduction's
    # result is the block's.)
    b, t = wp.tid()
    n_all = n_all_b[b]
    lines = lines_b[b]
    rc = rc_b[b]
    state = state_b[b]
    nt = wp.block_dim()
    n = n_all[0]
    left = int(1)
    while left > 0:
        c = int(0)
        i = t
        while i < n:
            if state[i] == UNDECIDED:
                d = _decide(lines, rc, state, i, cos_tol, merge_px)
                state[i] = d
                if d == UNDECIDED:
                    c += 1
            i += nt
        left = wp.tile_extract(wp.tile_sum(wp.tile(c)), 0)


@wp.kernel
def compact_kept(
    n_all_b: wp.array2d(dtype=wp.int32),
    lines_b: wp.array2d(dtype=wp.vec3d),
    votes_b: wp.array2d(dtype=wp.int32),
    state_b: wp.array2d(dtype=wp.int32),
    max_lines: int,
    n_kept_b: wp.array2d(dtype=wp.int32),
    out_lines_b: wp.array2d(dtype=wp.vec3d),
    out_votes_b: wp.array2d(dtype=wp.int32),
):
    b, i = wp.tid()
    n_all = n_all_b[b]
    lines = lines_b[b]
    votes = votes_b[b]
    state = state_b[b]
    n_kept = n_kept_b[b]
    out_lines = out_lines_b[b]
    out_votes = out_votes_b[b]
    if i >= n_all[0] or state[i] != KEEP:
        return
    wp.atomic_add(n_kept, 0, 1)
    rank = int(0)
    for j in range(i):
        if state[j] == KEEP:
            rank += 1
    if rank < max_lines:
        out_lines[rank] = lines[i]
        out_votes[rank] = votes[i]


@wp.kernel
def pad_lines(out_lines_b: wp.array2d(dtype=wp.vec3d), out_votes_b: wp.array2d(dtype=wp.int32)):
    # a line that meets no pixel: the segment kernels find no point on it
    b, i = wp.tid()
    out_lines = out_lines_b[b]
    out_votes = out_votes_b[b]
    out_lines[i] = wp.vec3d(wp.float64(0.0), wp.float64(1.0), wp.float64(-1.0e9))
    out_votes[i] = 0

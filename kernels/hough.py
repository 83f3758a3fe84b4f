"""Hough voting kernels: dual-space (two Cartesian accumulators) and polar (OpenCV's).

Thesis 7.5, second kernel. Every kernel reads a compacted point list (see
``kernels/compact.py``) and the number of valid points from a one-element device array,
so that a launch sized for the list's capacity can be captured into a CUDA graph; threads
beyond the count return at once.

Dual space (thesis 7.5): with slopes ``m_k = k / K`` (``k = -K..K``), a point ``(u, v)``
votes in row ``k`` for the intercept ``c = v - m_k (u - u0)``, measured at the image's
middle column ``u0`` (so that a slope error spreads a line's votes symmetrically about its
peak, which keeps sub-bin refinement unbiased); ``c K = v K - k (u - u0)`` is an integer,
so the bin ``floor((v K - k (u - u0) + off) / S)`` is exact integer arithmetic on every
device and in numpy (``S / K`` is the intercept step in pixels, ``off`` makes the
numerator non-negative and centres the bins). The "shallow" space (lines within 45 degrees
of horizontal, ``y = m x + c``) uses ``(u, v) = (x, y)``; the "steep" one (``x = m y + c``)
is the same computation on swapped coordinates. No trigonometry, integer atomics.

Gradient gating (optional): a point votes only for the slopes whose direction ``(K, k)`` is
within ``delta`` of the line through it that is normal to its gradient ``g``, i.e.
``(g . (K, k))^2 <= sin^2(delta) |g|^2 (K^2 + k^2)``, evaluated in float32.

Polar: OpenCV's ``HoughLinesStandard`` vote, ``r = cvRound(x * cos_n + y * sin_n) +
(numrho - 1) / 2`` with OpenCV's float32 tables built on the host. The float32 arithmetic
must be IEEE-exact, un-fused, for the bins to equal OpenCV's (and numpy's) bit for bit:
this module therefore compiles with ``fuse_fp=False`` (no FMA contraction, on CPU and
CUDA). ``wp.rint`` rounds half to even, as ``cvRound`` does.
"""

import warp as wp

wp.set_module_options({"enable_backward": False, "fuse_fp": False})

# Angles (polar) or slopes (dual) per thread. Launches are sized for the point list's
# capacity (graph capture: the count stays on the device), so most threads may find no
# point and return; looping over a run of bins per thread keeps those idle threads 32x
# fewer than one thread per (point, bin), at the same work per point.
RUN = wp.constant(32)
#: Threads per frame (and space and run of slopes) of the dual votes at most; each loops
#: over the points ``t, t + VOTE_THREADS, ...``: a captured graph launches for the point
#: list's capacity (a quarter of the pixels), of which a few percent are edge points.
VOTE_THREADS = 4096


@wp.func
def _n_valid(points: wp.array(dtype=wp.vec2i), count: wp.array(dtype=wp.int32)) -> int:
    return wp.min(count[0], points.shape[0])


@wp.kernel
def vote_polar(
    points: wp.array(dtype=wp.vec2i),
    count: wp.array(dtype=wp.int32),
    tab_cos: wp.array(dtype=wp.float32),
    tab_sin: wp.array(dtype=wp.float32),
    rho_offset: int,
    acc: wp.array2d(dtype=wp.int32),
):
    i, chunk = wp.tid()
    if i >= _n_valid(points, count):
        return
    p = points[i]
    x = float(p[0])
    y = float(p[1])
    n0 = chunk * RUN
    for n in range(n0, wp.min(n0 + RUN, acc.shape[0])):
        r = int(wp.rint(x * tab_cos[n] + y * tab_sin[n])) + rho_offset
        if r >= 0 and r < acc.shape[1]:
            wp.atomic_add(acc, n, r, 1)


@wp.func
def _dual_bin(u: int, v: int, k: int, slopes: int, step: int, centre: int, offset: int) -> int:
    # c K = v K - k (u - centre), shifted non-negative: floor division equals C division.
    return (v * slopes - k * (u - centre) + offset) // step


@wp.func
def _vote(acc: wp.array2d(dtype=wp.int32), j: int, b: int, at: int, listed: wp.array(dtype=wp.vec2i),
          listed_count: wp.array(dtype=wp.int32), space: int):
    # a vote; with ``at`` > 0 the cell is listed when its count reaches ``at`` (each cell
    # once: its votes are increments of one), so that the peak search reads only those
    if b >= 0 and b < acc.shape[1]:  # points outside the image must not write out of bounds
        if wp.atomic_add(acc, j, b, 1) + 1 == at:
            slot = wp.atomic_add(listed_count, space, 1)
            if slot < listed.shape[0]:
                listed[slot] = wp.vec2i(j, b)


@wp.func
def _vote_in(space: int, acc_shallow: wp.array2d(dtype=wp.int32), acc_steep: wp.array2d(dtype=wp.int32), j: int,
             b: int, at: int, listed_shallow: wp.array(dtype=wp.vec2i), listed_steep: wp.array(dtype=wp.vec2i),
             listed_count: wp.array(dtype=wp.int32)):
    if space == 0:
        _vote(acc_shallow, j, b, at, listed_shallow, listed_count, 0)
    else:
        _vote(acc_steep, j, b, at, listed_steep, listed_count, 1)


@wp.func
def _gate(gu: float, gv: float, k: int, slopes: int, sin2: float) -> bool:
    # |g . (K, k)|^2 <= sin^2(delta) |g|^2 |(K, k)|^2, float32, un-fused (numpy replays it)
    kf = float(k)
    big = float(slopes)
    t = gu * big + gv * kf
    return not (t * t > sin2 * ((gu * gu + gv * gv) * (big * big + kf * kf)))


@wp.func
def _gate_span(gu: float, gv: float, slopes: int, margin: int, d: wp.float64, far: wp.float64) -> wp.vec2i:
    # The slopes k that a point's gate may pass, lo..hi (empty: lo > hi): the analytic
    # interval of the directions within ``d`` of the line normal to (gu, gv), padded by
    # ``margin`` slopes each side (vpaccel.core.hough.gate_margin: outside the padding the
    # float32 gate cannot pass). Every slope for a zero gradient, for gradients whose
    # float32 squares could under- or overflow (NaN and inf included: the comparisons
    # fail), and when ``margin`` < 0. The same rule as the numpy twin's ``_gate_ranges``.
    if margin < 0 or (gu == 0.0 and gv == 0.0):
        return wp.vec2i(-slopes, slopes)
    amax = wp.max(wp.abs(gu), wp.abs(gv))
    if not (amax >= 1.0e-10 and amax <= 1.0e15):
        return wp.vec2i(-slopes, slopes)
    half_pi = wp.float64(1.5707963267948966)
    q = wp.float64(0.7853981633974483)
    phi = wp.atan2(wp.float64(gu), -wp.float64(gv))  # the line normal to g, (-pi, pi]
    if phi > half_pi:
        phi = phi - wp.float64(2.0) * half_pi
    elif phi <= -half_pi:
        phi = phi + wp.float64(2.0) * half_pi
    if phi - d > far or phi + d < -far:
        return wp.vec2i(1, 0)
    big = wp.float64(slopes)
    lo = int(wp.floor(big * wp.tan(wp.clamp(phi - d, -q, q)))) - margin
    hi = int(wp.ceil(big * wp.tan(wp.clamp(phi + d, -q, q)))) + margin
    return wp.vec2i(wp.max(lo, -slopes), wp.min(hi, slopes))


@wp.kernel
def vote_dual(
    points_b: wp.array2d(dtype=wp.vec2i),
    grads_b: wp.array2d(dtype=wp.vec2f),
    count_b: wp.array2d(dtype=wp.int32),
    slopes: int,
    step: int,
    centre_shallow: int,
    centre_steep: int,
    offset_shallow: int,
    offset_steep: int,
    gated: int,
    sin2: wp.float32,
    margin: int,
    gate_d: wp.float64,
    gate_far: wp.float64,
    stride: int,
    runs: int,
    list_at: int,
    acc_shallow_b: wp.array3d(dtype=wp.int32),
    acc_steep_b: wp.array3d(dtype=wp.int32),
    listed_shallow_b: wp.array2d(dtype=wp.vec2i),
    listed_steep_b: wp.array2d(dtype=wp.vec2i),
    listed_count_b: wp.array2d(dtype=wp.int32),
):
    # batched: frame f's points (B, N), count (B, k) (its first element) and accumulators
    # (B, 2K + 1, n); launch dim (B, stride, 2, runs): thread (t, space, r) votes for the
    # points t, t + stride, ... below the count (a launch sized by a capacity stays small),
    # in the runs of RUN slopes r, r + runs, ... of the point's span. Without ``gated`` the
    # span is every slope and ``grads_b`` is not read (a placeholder of one empty frame);
    # with it, the span is the gate's padded interval (_gate_span) and each of its slopes
    # is tested by the float32 gate, so that the votes equal those of testing every slope.
    # With ``list_at`` > 0 each cell that reaches ``list_at`` votes is appended to its
    # space's list (``listed_*_b`` (B, L), counted in ``listed_count_b`` (B, 2), also past
    # L: the peak search then scans the frame's whole space); 0: no lists (placeholders).
    f, t, space, run = wp.tid()
    points = points_b[f]
    n = _n_valid(points, count_b[f])
    fg = int(0)  # (the placeholders' one frame: no gradients, no lists)
    if gated != 0:
        fg = f
    fl = int(0)
    if list_at > 0:
        fl = f
    grads = grads_b[fg]
    acc_shallow = acc_shallow_b[f]
    acc_steep = acc_steep_b[f]
    listed_shallow = listed_shallow_b[fl]
    listed_steep = listed_steep_b[fl]
    listed_count = listed_count_b[fl]
    centre = centre_shallow
    offset = offset_shallow
    if space != 0:
        centre = centre_steep
        offset = offset_steep
    i = t
    while i < n:
        p = points[i]
        u = p[space]  # (the steep space is the shallow one on swapped coordinates)
        v = p[1 - space]
        gu = float(0.0)
        gv = float(0.0)
        span = wp.vec2i(-slopes, slopes)
        if gated != 0:
            g = grads[i]
            gu = g[space]
            gv = g[1 - space]
            span = _gate_span(gu, gv, slopes, margin, gate_d, gate_far)
        j0 = span[0] + run * RUN
        while j0 <= span[1]:
            for k in range(j0, wp.min(j0 + RUN, span[1] + 1)):
                if gated == 0 or _gate(gu, gv, k, slopes, sin2):
                    b = _dual_bin(u, v, k, slopes, step, centre, offset)
                    _vote_in(space, acc_shallow, acc_steep, k + slopes, b, list_at, listed_shallow, listed_steep,
                             listed_count)
            j0 += runs * RUN
        i += stride

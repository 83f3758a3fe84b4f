"""Edge-pixel compaction kernels: binary edge map -> dense list of edge coordinates.

Thesis 7.5, first kernel. Three launches, no atomics:

1. ``count_chunks``: one thread per run of ``CHUNK`` consecutive pixels of a row counts
   the edge pixels of its run into ``counts``;
2. an exclusive scan of ``counts`` (``wp.utils.array_scan``, CUB on CUDA) gives each run
   its first slot -- one reservation per run, the role the thesis's per-block shared-memory
   list plays;
3. ``write_points`` / ``write_points_grad``: each thread writes its run's points from its
   slot on and the last thread writes the total.

Why not one ``atomic_add`` per pixel or per block: a scan-based reservation is
deterministic and keeps row-major order on every device (CPU and CUDA give the same list
as ``np.nonzero``, in the same order), so the float reductions done later over the list
(line refinement) are reproducible bit for bit, and the kernels capture into a CUDA graph.
Writes past ``capacity`` are dropped; the total is still counted so the caller sees the
overflow.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

# Pixels per thread. 32 keeps the per-run counts array small (1/32 of the image) and one
# run's reads within one or two cache lines.
CHUNK = wp.constant(32)



@wp.func
def point_and_gradient(points: wp.array(dtype=wp.vec2i), grads: wp.array(dtype=wp.vec2f), use_grad: int, i: int):
    """Point ``i`` of a compacted list as float64 (x, y, gx, gy); the gradient is zero
    unless ``use_grad`` (the list was compacted with gradients)."""
    p = points[i]
    gx = wp.float64(0.0)
    gy = wp.float64(0.0)
    if use_grad != 0:
        g = grads[i]
        gx = wp.float64(g[0])
        gy = wp.float64(g[1])
    return wp.float64(p[0]), wp.float64(p[1]), gx, gy


@wp.kernel
def count_chunks(edges_b: wp.array3d(dtype=wp.uint8), nchunk: int, counts_b: wp.array2d(dtype=wp.int32)):
    """The edge pixels of each run of ``CHUNK`` pixels of a row. Batched: ``edges_b``
    (B, H, W), ``counts_b`` (B, H * nchunk), launch dim (B, H * nchunk)."""
    f, tid = wp.tid()
    edges = edges_b[f]
    counts = counts_b[f]
    y = tid // nchunk
    x0 = (tid - y * nchunk) * CHUNK
    x1 = wp.min(x0 + CHUNK, edges.shape[1])
    n = int(0)
    for x in range(x0, x1):
        if edges[y, x] != wp.uint8(0):
            n += 1
    counts[tid] = n


@wp.kernel
def write_points(
    edges_b: wp.array3d(dtype=wp.uint8),
    gx_b: wp.array3d(dtype=wp.float32),
    gy_b: wp.array3d(dtype=wp.float32),
    use_grad: int,
    nchunk: int,
    counts_b: wp.array2d(dtype=wp.int32),
    offsets_b: wp.array2d(dtype=wp.int32),
    capacity: int,
    points_b: wp.array2d(dtype=wp.vec2i),
    grads_b: wp.array2d(dtype=wp.vec2f),
    total_b: wp.array2d(dtype=wp.int32),
):
    """Each run writes its points from its offset; with ``use_grad`` also (gx, gy) per point
    (else ``gx``, ``gy`` and ``grads`` may be empty, one row for every frame). Slots past
    ``capacity`` are counted in ``total`` but not written.

    Batched: frame ``f`` of every array, launch dim (B, H * nchunk); ``offsets_b`` is the
    exclusive scan of the whole (B, runs) ``counts_b`` (one scan for the batch), so a
    frame's slots start at its first offset."""
    f, tid = wp.tid()
    edges = edges_b[f]
    counts = counts_b[f]
    offsets = offsets_b[f]
    points = points_b[f]
    total = total_b[f]
    g = int(0)  # the gradient arrays may be placeholders of one frame without use_grad
    if use_grad != 0:
        g = f
    gx = gx_b[g]
    gy = gy_b[g]
    grads = grads_b[g]
    slot = offsets[tid] - offsets[0]
    if tid == counts.shape[0] - 1:
        total[0] = slot + counts[tid]
    if counts[tid] == 0:
        return
    y = tid // nchunk
    x0 = (tid - y * nchunk) * CHUNK
    x1 = wp.min(x0 + CHUNK, edges.shape[1])
    for x in range(x0, x1):
        if edges[y, x] != wp.uint8(0):
            if slot < capacity:
                points[slot] = wp.vec2i(x, y)
                if use_grad != 0:
                    grads[slot] = wp.vec2f(gx[y, x], gy[y, x])
            slot += 1

"""The CPU path's gated dual-space votes counted by a compiled Warp kernel (an option).

The OpenCV/numpy twins (``backend="reference"``) build every vote's flat bin in numpy and
count them (a sort, or ``np.bincount`` when they are many): some 5-6 passes over ~0.6-0.9
million votes on a real 576x324-640x480 photo. Here one Warp CPU kernel walks each
(point, space) entry's slope interval and adds its votes into int32 accumulators: the same
integer bins (the twins' bin table plus ``v K / S``), so the same counts, peaks, lines,
segments and VP bit for bit. The kernel is compiled C++ called through ctypes, which
releases the GIL for its length (threads of a pool overlap there).

It is off by default: :func:`enable` installs it for the whole process (every
``backend="reference"`` detector, and :func:`vpaccel.reference.hough_lines`), :func:`disable`
removes it. ``import vpaccel`` and the twins stay Warp-free: Warp is imported by
:func:`enable` only, and :mod:`vpaccel.reference` never imports this module.

>>> import vpaccel.cpu_votes as cv
>>> cv.enabled()
False
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["enable", "disable", "enabled"]

_lock = threading.Lock()
_kernel = None
_CHUNK = 256  # (point, space) entries per kernel thread


def _build_kernel():
    """The vote kernels, int16 and int32 counts (Warp imported and initialised here, once)."""
    from . import devices

    wp = devices.init()

    def make(dtype, name):
        def vote_intervals(table: wp.array(dtype=wp.int32), row: wp.array(dtype=wp.int32),
                           klo: wp.array(dtype=wp.int32), khi: wp.array(dtype=wp.int32),
                           vq: wp.array(dtype=wp.int32), n: int, chunk: int, J: int, K: int, t: int,
                           acc: wp.array(dtype=dtype), over: wp.array(dtype=wp.int32),
                           n_over: wp.array(dtype=wp.int32)):
            # entry i votes for slopes klo..khi: bins table[row J + K + k] + v K / S; a cell
            # is listed in `over` when its count reaches t (once: counts only grow). A thread
            # takes `chunk` entries (a CPU thread's start costs about as much as 20 votes).
            first = wp.tid() * chunk
            for i in range(first, wp.min(first + chunk, n)):
                b = row[i] * J + K
                q = vq[i]
                for j in range(b + klo[i], b + khi[i] + 1):
                    c = table[j] + q
                    x = int(acc[c]) + 1
                    acc[c] = dtype(x)  # CPU launches run their threads one after another
                    if x == t:
                        m = n_over[0]
                        over[m] = c
                        n_over[0] = m + 1

        return wp.kernel(vote_intervals, name=name, enable_backward=False, module="unique")

    return wp, {np.int16: make(wp.int16, "vpaccel_cpu_votes16"), np.int32: make(wp.int32, "vpaccel_cpu_votes32")}


def _count(table: np.ndarray, row: np.ndarray, vq: np.ndarray, klo: np.ndarray, khi: np.ndarray, J: int, K: int,
           ncell: int, t: int) -> tuple[np.ndarray, np.ndarray]:
    """The counter :mod:`vpaccel.reference.hough` calls: the counts of ``ncell`` cells
    (int16 when fewer than 2^15 points: a cell has at most one vote per point) and the
    cells with at least ``t`` votes, sorted."""
    wp, kernels = _kernel
    n = row.size
    dtype = np.int16 if n < 2**16 else np.int32  # n entries: n / 2 points
    acc = np.zeros(ncell, dtype)
    total = int(np.maximum(khi - klo + 1, 0).sum())
    over = np.empty(max(1, min(ncell, total // max(t, 1) + 1)), np.int32)
    n_over = np.zeros(1, np.int32)
    if n and total:
        # int32 is exact: the table's indices are below (W + H)(2K + 1) < 2^22 and its bins below 2^31
        ints = [np.ascontiguousarray(a, dtype=np.int32) for a in (table, row, klo, khi, vq)]
        arrs = [wp.array(a, dtype=wp.int32, device="cpu", copy=False) for a in ints]
        wdt = wp.int16 if dtype is np.int16 else wp.int32
        wp.launch(kernels[dtype], dim=(n + _CHUNK - 1) // _CHUNK, device="cpu",
                  inputs=arrs + [n, _CHUNK, int(J), int(K), int(t), wp.array(acc, dtype=wdt, device="cpu", copy=False),
                                 wp.array(over, dtype=wp.int32, device="cpu", copy=False),
                                 wp.array(n_over, dtype=wp.int32, device="cpu", copy=False)])
    cells = over[:int(n_over[0])].astype(np.int64)
    cells.sort()
    return acc, cells


def enable() -> None:
    """Count the CPU path's gated dual-space votes with the Warp CPU kernel (imports Warp;
    its first call compiles the kernel into Warp's kernel cache, about 2 s once)."""
    global _kernel
    from .reference import hough as _ref

    with _lock:
        if _kernel is None:
            _kernel = _build_kernel()
        _ref._COUNTER = _count


def disable() -> None:
    """Back to numpy's counting (the default)."""
    from .reference import hough as _ref

    with _lock:
        _ref._COUNTER = None


def enabled() -> bool:
    """Whether the Warp CPU kernel counts the votes."""
    from .reference import hough as _ref

    return _ref._COUNTER is _count

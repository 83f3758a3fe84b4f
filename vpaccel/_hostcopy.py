"""Host copies of frames into staging memory, split over threads where they are large.

A host frame reaches the GPU through pinned memory: one host copy, then an asynchronous
upload. On the H100 machine the upload is fast (a 4K BGR frame, 25 MB, in 0.56 ms from
pinned memory) and the single-threaded copy is not (~4 ms: a 4K frame from numpy took 5.8
ms against 1.1 on the device, session 11). ``np.copyto`` releases the GIL, so the parts of
a large copy run side by side on the host's cores. Small copies (a 576x324 frame, 0.56 MB)
stay in the calling thread: a pool's dispatch costs more than they do.
"""

from __future__ import annotations

import os
import threading
from typing import Sequence

import numpy as np

__all__ = ["copy_frames", "PARALLEL_BYTES", "PART_BYTES", "MAX_THREADS"]

#: Copies of at least this many bytes in all are split over threads (a 4K BGR frame is
#: 24.9 MB, 1080p 6.2 MB, a batch of 64 frames of 576x324 35.8 MB). On the project's 2-core
#: sandbox a split copy gained from 25 MB on (2.47 -> 1.64 ms) and lost at 6 MB (0.24 ->
#: 0.40 ms); the H100 machine's 16 cores are not measured yet.
PARALLEL_BYTES = 8 << 20
#: The least bytes of one part (fewer, larger parts for smaller copies).
PART_BYTES = 2 << 20
#: The most threads of the copy pool (memory bandwidth, not cores, bounds a copy; read at import).
MAX_THREADS = 8

_THREADS = max(1, min(MAX_THREADS, os.cpu_count() or 1))
_pool = None
_pool_lock = threading.Lock()


def _executor():
    """The process's copy pool (made on first use; its threads wait idle between copies)."""
    global _pool
    with _pool_lock:
        if _pool is None:
            from concurrent.futures import ThreadPoolExecutor

            _pool = ThreadPoolExecutor(_THREADS, thread_name_prefix="vpaccel-copy")
        return _pool


def _forget_pool() -> None:
    """In a forked child: the parent's pool threads do not exist there (work queued on its
    pool would wait for ever); the child makes its own on first use."""
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _copy_all(pairs: list) -> None:
    for dst, src in pairs:
        np.copyto(dst, src)


def _parts(dst: np.ndarray, src: np.ndarray, k: int) -> list:
    """``(dst, src)`` cut into ``k`` parts along the first axis (the rows of a frame, or the
    frames of a batch)."""
    cuts = np.linspace(0, dst.shape[0], k + 1).astype(int)
    return [(dst[a:b], src[a:b]) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _separate(pairs: list) -> bool:
    """Every pair two arrays that do not share memory (a split copy of overlapping arrays
    would not be numpy's)."""
    return all(isinstance(s, np.ndarray) and isinstance(d, np.ndarray) and not np.may_share_memory(d, s)
               for d, s in pairs)


def copy_frames(dsts: Sequence[np.ndarray], srcs: Sequence[np.ndarray]) -> None:
    """``np.copyto(d, s)`` for each pair (numpy arrays, the same shape each, or ``s``
    broadcasting to ``d``): in the calling thread when they are small (or share memory, or
    a source is not an array), else in parts on the copy pool (the calling thread copying
    the last part; all of them once the interpreter shuts down), back when all are done."""
    if len(dsts) == 1 and dsts[0].nbytes < PARALLEL_BYTES:  # (a frame's usual case: no list, no sums)
        np.copyto(dsts[0], srcs[0])
        return
    pairs = list(zip(dsts, srcs))
    total = sum(d.nbytes for d, _ in pairs)
    k = min(_THREADS, total // PART_BYTES)
    if total < PARALLEL_BYTES or k < 2 or not _separate(pairs):
        _copy_all(pairs)  # (np.copyto's own handling of overlap and of non-array sources)
        return
    if len(pairs) == 1:  # one large frame: its rows in k parts
        d, s = pairs[0]
        groups = [[p] for p in _parts(d, s, k)] if d.ndim and d.shape == s.shape and d.shape[0] >= k else [pairs]
    else:  # several frames: k groups of consecutive frames
        cuts = np.linspace(0, len(pairs), min(k, len(pairs)) + 1).astype(int)
        groups = [pairs[a:b] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
    if len(groups) == 1:
        _copy_all(groups[0])
        return
    futures = []
    try:
        pool = _executor()
        for g in groups[:-1]:
            futures.append(pool.submit(_copy_all, g))
    except RuntimeError:  # (the interpreter is shutting down: no new threads, no new work for the pool)
        pass
    try:
        for g in groups[len(futures):]:
            _copy_all(g)
    finally:
        for f in futures:
            f.result()  # (a failed part's exception is raised here, after every part has ended)

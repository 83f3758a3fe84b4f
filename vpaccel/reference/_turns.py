"""Turns: how frames of the OpenCV/numpy path share the interpreter between threads.

A frame of the twins (576x324, 6.2 ms on this project's 2-core machine) releases the GIL
some 650 times, nearly all for a few microseconds (small numpy calls), a dozen times for
long (the OpenCV image ops, the whole-image numpy calls of the thresholding, the gathers
and the sort of the Hough votes). Left to the GIL, a second thread that waits for it is
woken when it is released but mostly finds it taken again (waking takes longer than those
releases last), and gets it only at a long release, which then leaves the first thread
waiting for it: measured, two threads gave 0.85-0.90x of one. Here a frame runs holding a
*turn* (one process-wide lock) and gives it up only around the long native calls
(:func:`released`, :func:`native`), where another thread's frame runs its Python
meanwhile; a thread waiting for the turn sleeps on the lock, not on the GIL.

The Python of a frame still runs one thread at a time: ``bench/test_pool.py --turns``
prints how much of a frame that is (4.7 of 6.2 ms at 576x324, so at most 1.31x from any
number of threads), ``bench/test_pool.py`` what two threads give (``docs/readme-threads.md``).

Only a thread inside :func:`frame_turn` (a :class:`vpaccel.Detector` frame on the
reference backend) ever waits, and it waits for nothing else while in turn (the detector
pool and a detector's lock are waited for out of turn): :func:`native` and
:func:`released` do nothing elsewhere, so a direct call of a twin from any thread runs as
before. Nothing here changes what is computed.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["frame_turn", "native", "released", "holds_turn", "set_enabled"]

_TURN = threading.Lock()
_LOCAL = threading.local()
# on a free-threaded Python (3.13t, the GIL off) frames run their Python side by side: no turns
_ENABLED = bool(getattr(sys, "_is_gil_enabled", lambda: True)())


def _after_fork() -> None:
    """A child forked while some thread was in turn starts with a free turn (that thread
    does not exist in the child)."""
    global _TURN, _LOCAL
    _TURN, _LOCAL = threading.Lock(), threading.local()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)


def set_enabled(flag: bool) -> bool:
    """Switch turns on or off (on by default where Python has a GIL) for frames started
    from now; returns the previous setting. Off, a frame's threads share the GIL alone, as
    before turns (``bench/test_pool.py`` compares the two in one process)."""
    global _ENABLED
    if not isinstance(flag, bool):
        raise TypeError(f"`flag` must be a bool; got {type(flag).__name__}")
    old, _ENABLED = _ENABLED, flag
    return old


def holds_turn() -> bool:
    """Whether the calling thread runs a frame in turn now."""
    return getattr(_LOCAL, "held", False)


class _FrameTurn:
    """The calling thread's frame holds the turn (re-entrant: an inner one does nothing)."""

    __slots__ = ("_outer",)

    def __enter__(self) -> None:
        self._outer = _ENABLED and not getattr(_LOCAL, "held", False)
        if self._outer:
            _TURN.acquire()
            _LOCAL.held = True

    def __exit__(self, *exc) -> None:
        if self._outer and getattr(_LOCAL, "held", False):  # (not when an interrupt hit a take-back)
            _LOCAL.held = False
            _TURN.release()


class _Native:
    """Give up the turn (when held) for a long call that releases the GIL, take it back after."""

    __slots__ = ("_gave",)

    def __enter__(self) -> None:
        self._gave = getattr(_LOCAL, "held", False)
        if self._gave:
            _LOCAL.held = False
            _TURN.release()

    def __exit__(self, *exc) -> None:
        if self._gave:
            _TURN.acquire()
            _LOCAL.held = True


def frame_turn() -> _FrameTurn:
    """Context manager: run a frame in turn with the other threads' frames."""
    return _FrameTurn()


def native() -> _Native:
    """Context manager around a long GIL-free call (or a block of them): another thread's
    frame may run its Python meanwhile. Does nothing outside :func:`frame_turn`."""
    return _Native()


def released(fn, /, *args, **kwargs):
    """``fn(*args, **kwargs)``, one long GIL-free call, with the turn given up meanwhile.

    One call, not a block: a thread out of turn needs the GIL again after each call of a
    block, and gets it only when the thread in turn releases it for long (its own next
    long call, when the turn is free and both threads run native code, the turn idle)."""
    if not getattr(_LOCAL, "held", False):
        return fn(*args, **kwargs)
    _LOCAL.held = False
    _TURN.release()
    try:
        return fn(*args, **kwargs)
    finally:
        _TURN.acquire()
        _LOCAL.held = True

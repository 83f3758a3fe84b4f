"""Compiled loops of the CPU path (numba), for the work that numpy can only do in many
passes over large arrays (vote counting, band walks, small iterative fits).

Loops live in modules of their own that the twins import on first use, so that ``import
vpaccel`` never imports numba (about 0.3 s). Each loop is compiled on its first call and
cached on disk beside its module (numba's own cache; where that folder cannot be written,
numba's user-wide cache). Where no cache can be written at all, the loop is compiled for
this process only, with one warning. Loops release the GIL (``nogil``), so threads running
several detectors overlap in them.

Loops are compiled without ``fastmath``: IEEE arithmetic in the order written, no fused
multiply-adds, so that a loop can equal the numpy code it replaces bit for bit.
"""

from __future__ import annotations

import warnings

__all__ = ["njit"]

_warned = False


def njit(fn=None, **options):
    """``numba.njit`` with ``cache=True`` and ``nogil=True`` (``options`` override them):
    as ``@njit`` or ``@njit(...)``. A loop whose cache cannot be written compiles uncached,
    with one ``RuntimeWarning`` a process."""
    if fn is None:
        return lambda f: njit(f, **options)
    import numba

    opts = {"cache": True, "nogil": True, **options}
    try:
        return numba.njit(**opts)(fn)
    except RuntimeError as e:  # numba: "cannot cache function ...: no locator available"
        if not opts.get("cache") or "cache" not in str(e):
            raise
        global _warned
        if not _warned:
            _warned = True
            warnings.warn(f"compiled CPU loops cannot be cached ({e}); they are compiled in every process "
                          f"(set NUMBA_CACHE_DIR to a writable folder to keep them)", RuntimeWarning, stacklevel=2)
        return numba.njit(**{**opts, "cache": False})(fn)

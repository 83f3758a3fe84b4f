"""``vpaccel._jit.njit``: compiled CPU loops, cached, GIL-free, and compiled uncached (one
warning) where numba can write no cache."""

from __future__ import annotations

import threading
import warnings

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from vpaccel import _jit  # noqa: E402


def _cumulative(x):
    out = np.empty_like(x)
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
        out[i] = s
    return out


def test_njit_loop_equals_sequential_float64_sum():
    f = _jit.njit(_cumulative, cache=False)
    x = np.random.default_rng(3).normal(size=1001)
    expect = np.empty_like(x)
    s = 0.0
    for i, v in enumerate(x.tolist()):  # Python floats: IEEE doubles in the same order
        s += v
        expect[i] = s
    np.testing.assert_array_equal(f(x), expect)
    assert f.targetoptions.get("nogil") is True


def test_njit_as_decorator_with_options():
    @_jit.njit(cache=False, nogil=False)
    def twice(x):
        return 2 * x

    assert twice(21) == 42
    assert twice.targetoptions.get("nogil") is False


def test_unwritable_cache_compiles_uncached_with_one_warning(monkeypatch):
    real = numba.njit

    def njit(**opts):
        if opts.get("cache"):
            raise RuntimeError("cannot cache function '_cumulative': no locator available for file 'x.py'")
        return real(**opts)

    monkeypatch.setattr(numba, "njit", njit)
    monkeypatch.setattr(_jit, "_warned", False)
    with pytest.warns(RuntimeWarning, match="cannot be cached"):
        f = _jit.njit(_cumulative)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = _jit.njit(_cumulative)  # (one warning a process)
    x = np.arange(5.0)
    np.testing.assert_array_equal(f(x), [0, 1, 3, 6, 10])
    np.testing.assert_array_equal(g(x), f(x))


def test_other_compile_errors_are_not_hidden(monkeypatch):
    def njit(**opts):
        raise RuntimeError("something else")

    monkeypatch.setattr(numba, "njit", njit)
    with pytest.raises(RuntimeError, match="something else"):
        _jit.njit(_cumulative)


def test_threads_share_one_compiled_loop():
    f = _jit.njit(_cumulative, cache=False)
    xs = [np.random.default_rng(i).normal(size=50_000) for i in range(4)]
    want = [f(x) for x in xs]
    got = [None] * 4

    def run(i):
        got[i] = f(xs[i])

    ts = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)

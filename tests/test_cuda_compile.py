"""Every kernel module compiles to CUDA (sm_90, the H100's), on machines without a GPU too.

Warp's CPU backend runs the same kernels in the other tests, but CUDA code generation
differs (tiles and block reductions, atomics, shared memory): compiling each module ahead
of time with NVRTC (bundled with Warp) catches a kernel that would fail only on the GPU.
Skipped where NVRTC is not available."""

from __future__ import annotations

import importlib

import pytest

# (kernels/border.py holds only functions, compiled into the modules that use them)
MODULES = ("color", "compact", "edges", "filters", "gradients", "hough", "median", "peaklines", "peaks",
           "render", "resize", "segments", "threshold", "vp")


@pytest.fixture(scope="module")
def wp():
    from vpaccel.devices import init

    return init()


@pytest.mark.parametrize("name", MODULES)
def test_kernel_module_compiles_for_sm90(wp, name, tmp_path):
    import vpaccel.hough  # noqa: F401  (imports vpaccel.kernels with Warp initialised)

    module = importlib.import_module(f"vpaccel.kernels.{name}")
    try:
        out = wp.compile_aot_module(module, arch=90, module_dir=tmp_path)
    except RuntimeError as exc:
        if "NVRTC" in str(exc) or "nvrtc" in str(exc):
            pytest.skip(f"NVRTC unavailable: {exc}")
        raise
    assert out and all(p.stat().st_size > 0 for p in out)

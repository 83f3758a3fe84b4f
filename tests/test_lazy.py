"""Import discipline: ``import vpaccel`` loads neither Warp nor OpenCV nor numba, the OpenCV/numpy
twins never import Warp, and the Warp side's host steps use the public ops' defaults."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap

import pytest

import vpaccel


def _run(code: str, **env) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter, from a folder outside the checkout (the installed
    package, not the source tree, is imported)."""
    import tempfile

    with tempfile.TemporaryDirectory() as cwd:
        return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                              env={**os.environ, **env}, timeout=120, cwd=cwd)


def test_import_loads_no_warp_no_cv2_no_numba_and_prints_nothing():
    r = _run("""
        import sys, vpaccel
        print(sorted(m for m in ("warp", "cv2", "numba") if m in sys.modules))
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    assert r.stderr == ""


def test_public_names_resolve_lazily():
    assert callable(vpaccel.detect) and vpaccel.detect.__name__ == "detect"
    assert vpaccel.Detector.__name__ == "Detector"
    assert set(vpaccel.__all__) <= set(dir(vpaccel))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        vpaccel.nope  # noqa: B018


@pytest.mark.skipif(vpaccel.cuda_devices() != [], reason="a CUDA machine runs the Warp backend by default")
def test_reference_path_never_imports_warp():
    r = _run("""
        import sys
        import numpy as np
        import vpaccel, vpaccel.reference, vpaccel.reference.thesis
        img = np.zeros((60, 80, 3), np.uint8)
        img[:, 40] = 255
        det = vpaccel.detect(img)
        vpaccel.reference.sobel(img[..., 0].copy())
        print(det.backend, "warp" in sys.modules)
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["reference", "False"]
    assert "CUDA" not in r.stderr


def test_twin_modules_import_no_warp_code():
    r = _run("""
        import sys
        import vpaccel.reference, vpaccel.stages, vpaccel.vp, vpaccel.core.hough, vpaccel.core.segments
        print([m for m in sys.modules if m == "warp" or m.startswith(("vpaccel.kernels", "vpaccel.hough",
               "vpaccel.segments", "vpaccel.imgproc", "vpaccel._warp_stages"))])
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def _keyword_defaults(fn) -> dict:
    return {k: p.default for k, p in inspect.signature(fn).parameters.items() if p.kind is p.KEYWORD_ONLY}


@pytest.mark.parametrize("module", ["vpaccel.hough", "vpaccel.reference.hough"])
def test_option_objects_are_the_public_defaults(module):
    """The pipeline's option objects (what the detector passes) equal the defaults of the
    public ops on both sides, so that the detector's results are the ops' results."""
    import importlib

    from vpaccel.core.hough import PeakOptions, PolarOptions, RefineOptions

    m = importlib.import_module(module)
    for fn, opts in ((m.hough_peaks, PeakOptions()), (m.hough_polar, PolarOptions()),
                     (m.refine_lines, RefineOptions())):
        d = _keyword_defaults(fn)
        assert {k: d[k] for k in opts._fields} == opts._asdict(), fn.__qualname__


@pytest.mark.parametrize("module", ["vpaccel.segments", "vpaccel.reference.segments"])
def test_segment_options_are_the_public_defaults(module):
    import importlib

    from vpaccel.core.segments import SegmentOptions

    d = _keyword_defaults(importlib.import_module(module).line_segments)
    opts = SegmentOptions()
    assert {k: d[k] for k in opts._fields} == opts._asdict()


def test_unwritable_kernel_cache_falls_back_with_a_warning(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    r = _run("""
        import warnings
        warnings.simplefilter("always")
        import numpy as np, vpaccel
        out = vpaccel.to_gray(np.zeros((4, 5, 3), np.uint8), device="cpu")
        print(out.shape)
    """, VPACCEL_KERNEL_CACHE=str(blocker / "cache"))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "(4, 5)"
    assert "cannot be written" in r.stderr and "vpaccel-warp-cache-" in r.stderr


def test_cuda_driver_probe_agrees_with_warp():
    from vpaccel.devices import cuda_driver_devices

    n = cuda_driver_devices()
    assert isinstance(n, int) and n >= 0
    if n == 0:
        assert vpaccel.cuda_devices() == []


def test_regression_warp_initialised_first_keeps_its_kernel_cache(tmp_path):
    """Regression (hostile review s7 #9): with Warp initialised by the caller first, vpaccel
    set ``wp.config.kernel_cache_dir`` again afterwards, so that later kernels went to the
    root of ``$VPACCEL_KERNEL_CACHE`` (and every later process warned about artifacts of
    another Warp version)."""
    own = os.environ.get("VPACCEL_KERNEL_CACHE")  # the suite's warm cache (or Warp's default)
    other = tmp_path / "other-cache"
    r = _run(f"""
        import warp as wp
        own = {own!r}
        if own:
            wp.config.kernel_cache_dir = own
        wp.config.quiet = True
        wp.init()
        before = wp.config.kernel_cache_dir
        import numpy as np, vpaccel
        vpaccel.detect(np.zeros((36, 64, 3), np.uint8), backend="warp", device="cpu")
        print(before == wp.config.kernel_cache_dir)
    """, VPACCEL_KERNEL_CACHE=str(other))
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[-1] == "True"
    assert not other.exists() or not any(other.iterdir())

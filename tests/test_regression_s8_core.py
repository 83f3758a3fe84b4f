"""Regression tests for the hostile s8 report's defects D5, D6, D7, D10, D11, D12
(``/work/hostile-s8/REPORT.md``): each test names its defect and failed before the fix."""

from __future__ import annotations

import numpy as np
import pytest

import vpaccel
from vpaccel import devices


# ----------------------------------------------------------------------------- D6


class _CudaInterface:
    """A CuPy/Numba-like object: CUDA memory through ``__cuda_array_interface__``."""

    def __init__(self, cai):
        self.__cuda_array_interface__ = cai


class _DLPack:
    """A DLPack producer whose ``__dlpack_device__`` says what we want."""

    def __init__(self, dev, fail=None):
        self._a, self._dev, self._fail = np.zeros((32, 32), np.uint8), dev, fail

    def __dlpack__(self, **kw):
        if self._fail is not None:
            raise self._fail
        return self._a.__dlpack__(**kw)

    def __dlpack_device__(self):
        return self._dev


class _FakeTensor:
    """A class of module ``torch`` without torch.Tensor's attributes."""

    __module__ = "torch"
    device = "cpu"

    def numpy(self):
        return np.zeros((32, 32), np.uint8)


_CAI = {"shape": (32, 32), "typestr": "|u1", "data": (0, False), "version": 3}


@pytest.mark.parametrize("obj", [_CudaInterface(_CAI), _DLPack((2, 0))], ids=["cuda_array_interface", "dlpack"])
def test_regression_cuda_memory_without_cuda_is_a_device_error(monkeypatch, obj):
    """Hostile s8 D6: CUDA memory on a machine without CUDA raised RuntimeError (CAI) or
    IndexError (DLPack device 2) instead of DeviceError naming `image`."""
    monkeypatch.setattr(devices, "cuda_devices", lambda: [])
    with pytest.raises(vpaccel.DeviceError, match=r"`image` is CUDA memory .*CUDA is not available"):
        vpaccel.detect(obj, backend="reference")


@pytest.mark.parametrize("obj", [
    _CudaInterface({}), _CudaInterface(None), _DLPack(("x", 0)), _DLPack(None), _DLPack((99, 0)),
    _DLPack((1, 0), fail=RuntimeError("boom")), _FakeTensor()],
    ids=["cai-empty", "cai-none", "dl-str", "dl-none", "dl-type99", "dl-raises", "fake-torch"])
def test_regression_malformed_array_protocols_are_type_errors(obj):
    """Hostile s8 D6: malformed array-protocol objects (and a fake torch object) raised
    ValueError/TypeError without a name, RuntimeError or AttributeError; now a TypeError
    naming the argument."""
    with pytest.raises(TypeError, match=r"`image`"):
        vpaccel.detect(obj, backend="reference")
    with pytest.raises(TypeError, match=r"`frame`"):
        vpaccel.Detector((32, 32), backend="reference").detect(obj)

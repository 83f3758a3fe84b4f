"""Shared fixtures: the devices present (CPU always, CUDA when there), seeded generators.

No GPU work happens at import or collection time: devices are listed lazily in
``pytest_generate_tests`` only through Warp's device query, and arrays are made in tests.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

# `pytest` in a checkout where vpaccel is not installed: test the checkout itself (its
# kernels/ folder is mapped to vpaccel.kernels by vpaccel/_layout.py). An installed vpaccel,
# editable or not, is left to be the one tested.
if importlib.util.find_spec("vpaccel") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _devices():
    from vpaccel.devices import cuda_devices

    return ["cpu"] + cuda_devices()[:1]


def pytest_generate_tests(metafunc):
    if "device" in metafunc.fixturenames:
        devs = _devices()
        metafunc.parametrize(
            "device", devs, ids=devs, scope="session",
        )


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name, so every test is reproducible alone."""
    return np.random.default_rng(_stable_seed(request.node.nodeid))


def _stable_seed(text: str) -> int:
    import zlib

    return zlib.crc32(text.encode())


@pytest.fixture(scope="session")
def cuda_device():
    from vpaccel.devices import cuda_devices

    devs = cuda_devices()
    if not devs:
        pytest.skip("no CUDA device present")
    return devs[0]

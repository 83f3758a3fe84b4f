"""Issue 12, Deliver 7 (environment faults): an unwritable kernel cache falls back to a
temporary one with a warning (one line in the CLI, the folder removed at exit); ``device=None``
picks CUDA when it works and the CPU otherwise, and ``-v`` says which and why, on every
command that detects."""

import json
import os
import re
import subprocess
import sys
import textwrap
import warnings

import cv2
import numpy as np
import pytest

from vpaccel import cli, devices


@pytest.fixture
def no_env_device(monkeypatch):
    monkeypatch.delenv(devices.DEVICE_ENV, raising=False)


@pytest.mark.parametrize("driver,usable,want,why", [
    (0, [], "cpu", "no CUDA driver"),
    (2, [], "cpu", "reports 2 device(s), but Warp cannot use CUDA"),
    (2, ["cuda:0", "cuda:1"], "cuda:0", "CUDA works (2 device(s))"),
])
def test_default_device_is_cuda_when_it_works_else_the_cpu(monkeypatch, no_env_device, driver, usable, want, why):
    monkeypatch.setattr(devices, "_driver_count", driver)
    monkeypatch.setattr(devices, "cuda_devices", lambda: list(usable))
    dev, said = devices.default_device_choice()
    assert dev == want and why in said
    assert devices.default_device() == want
    assert cli.device_words(None) == f"device {want} (auto: {said})"


def test_vpaccel_device_overrides_and_is_named(monkeypatch):
    monkeypatch.setenv(devices.DEVICE_ENV, "CPU")
    assert devices.default_device_choice() == ("cpu", "$VPACCEL_DEVICE=CPU")
    assert cli.device_words("cuda:1") == "device cuda:1"


def test_verbose_says_the_device_picked_on_every_detecting_command(tmp_path, no_env_device):
    img = np.full((60, 100, 3), 80, np.uint8)
    for x in (0, 30, 70, 99):
        cv2.line(img, (50, 20), (x, 59), (255, 255, 255), 2)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    want = devices.default_device()
    runs = {"detect": ["detect", "a.png", "-v"], "track": ["track", "a.png", "-v"],
            "fly": ["fly", "--distance", "0.3", "--resolution", "64x36", "-v"]}
    for name, args in runs.items():
        r = subprocess.run([sys.executable, "-m", "vpaccel", *args], cwd=tmp_path, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, (name, r.stderr)
        assert re.search(rf"device {re.escape(want)} \(auto: [^)]+\)", r.stderr), (name, r.stderr)
    rec = json.loads(subprocess.run([sys.executable, "-m", "vpaccel", "detect", "a.png", "--json"], cwd=tmp_path,
                                    capture_output=True, text=True, timeout=300).stdout.splitlines()[0])
    assert rec["device"] == want


def test_unwritable_cache_falls_back_to_a_folder_removed_at_exit(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    code = textwrap.dedent("""
        import re, warnings
        import numpy as np, vpaccel
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            out = vpaccel.to_gray(np.zeros((4, 5, 3), np.uint8), device="cpu")
        msg = " ".join(str(w.message) for w in got)
        print(out.shape, re.search(r"using '([^']+)'", msg).group(1))
    """)
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, devices.KERNEL_CACHE_ENV: str(blocker / "cache")})
    assert r.returncode == 0, r.stderr
    shape, fallback = r.stdout.split(") ")
    assert shape == "(4, 5" and "vpaccel-warp-cache-" in fallback
    assert not os.path.exists(fallback.strip()), "the fallback cache outlived its process"


def test_library_warnings_are_one_line_in_the_cli(monkeypatch, capsys):
    def warn(args):
        warnings.warn("Warp's kernel cache '/x' cannot be written; using '/tmp/y'", RuntimeWarning, stacklevel=2)
        return 0

    monkeypatch.setitem(cli.COMMANDS, "warns", ("a test command", None, warn, ("debug",)))
    before = warnings.showwarning
    assert cli.main(["warns"]) == 0
    err = capsys.readouterr().err
    assert err == "vpaccel: warning: Warp's kernel cache '/x' cannot be written; using '/tmp/y'\n"
    assert warnings.showwarning is before  # main() leaves the process's warning display as it was

"""The ``vpaccel`` command, run as a subprocess with small inputs (as a user would)."""

import json
import subprocess
import sys

import cv2
import numpy as np


def _run(*args, cwd):
    # Run outside the checkout, so that the installed package is what is tested.
    return subprocess.run([sys.executable, "-m", "vpaccel", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_demo_json(tmp_path):
    out = tmp_path / "demo.png"
    r = _run("demo", "--frames", "3", "--size", "256x144", "--json", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    recs = [json.loads(line) for line in r.stdout.splitlines()]
    frames, summary = recs[:-1], recs[-1]["summary"]
    assert len(frames) == 3 and summary["frames"] == 3
    for rec in frames:
        assert rec["vp"] is not None and rec["error_px"] < 5.0
    assert cv2.imread(str(out)).shape == (144, 256, 3)


def test_detect_on_a_folder(tmp_path):
    img = np.full((120, 200, 3), 80, np.uint8)
    for x in (0, 60, 140, 199):  # four lines through (100, 50)
        cv2.line(img, (100, 50), (x, 119), (255, 255, 255), 2, cv2.LINE_AA)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    r = _run("detect", str(tmp_path), "--json", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rec = json.loads(r.stdout.splitlines()[0])
    assert rec["frame"] == "a.png" and rec["vp"] is not None
    assert np.hypot(rec["vp"][0] - 100, rec["vp"][1] - 50) < 3.0
    assert (tmp_path / "out" / "a.png").exists()


def test_detect_missing_source_is_a_clear_error(tmp_path):
    r = _run("detect", str(tmp_path / "nope.png"), cwd=tmp_path)
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_info(tmp_path):
    r = _run("info", cwd=tmp_path)
    assert r.returncode == 0
    info = json.loads(r.stdout)
    assert "warp" in info and "cuda_devices" in info

"""The command line's notice for a slow first frame (the kernels and CPU loops compiling on a
machine's first run): said once on stderr while it runs, never for a fast frame, never
with --quiet; the same for `detect`, `track` and `demo`."""

import time

import cv2
import numpy as np
import pytest

from vpaccel import cli
from vpaccel.detector import Detector

NOTICE = "compiles vpaccel's kernels and CPU loops"


@pytest.fixture
def slow_first_frame(monkeypatch):
    """The first ``detect`` of the process takes 0.5 s; the notice's threshold is 0.1 s."""
    monkeypatch.setattr(cli, "SLOW_START_S", 0.1)
    calls, inner = [], Detector.detect

    def detect(self, frame, **kw):
        calls.append(1)
        if len(calls) == 1:
            time.sleep(0.5)
        return inner(self, frame, **kw)

    monkeypatch.setattr(Detector, "detect", detect)
    return calls


def _images(tmp_path, n=3):
    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        img = np.full((90, 160, 3), 70, np.uint8) + rng.integers(0, 8, (90, 160, 1), dtype=np.uint8)
        for x in (0, 50, 110, 159):
            cv2.line(img, (80 + i, 40), (x, 89), (250, 250, 250), 2)
        paths.append(tmp_path / f"f{i}.png")
        cv2.imwrite(str(paths[-1]), img)
    return paths


@pytest.mark.parametrize("cmd", ["detect", "track"])
def test_a_slow_first_frame_is_explained_once(tmp_path, capsys, slow_first_frame, cmd):
    _images(tmp_path)  # (a folder: one source for both commands)
    assert cli.main([cmd, str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert err.count(NOTICE) == 1, err
    assert len(slow_first_frame) == 3


def test_the_demo_explains_its_slow_first_frame(capsys, slow_first_frame):
    assert cli.main(["demo", "--frames", "2", "--size", "160x90"]) == 0
    assert capsys.readouterr().err.count(NOTICE) == 1


@pytest.mark.parametrize("cmd", ["detect", "track"])
def test_quiet_and_fast_first_frames_say_nothing(tmp_path, capsys, monkeypatch, slow_first_frame, cmd):
    _images(tmp_path)
    assert cli.main([cmd, "-q", str(tmp_path)]) == 0
    assert NOTICE not in capsys.readouterr().err
    monkeypatch.setattr(cli, "SLOW_START_S", 30.0)  # now the first frame is fast enough
    slow_first_frame.clear()
    assert cli.main([cmd, str(tmp_path)]) == 0
    assert NOTICE not in capsys.readouterr().err


def test_the_notice_comes_while_the_frame_runs(capsys, monkeypatch):
    monkeypatch.setattr(cli, "SLOW_START_S", 0.05)
    with cli.SlowStart(False):
        time.sleep(0.4)
        assert NOTICE in capsys.readouterr().err  # (said during the frame, not after it)
    with cli.SlowStart(False):
        pass
    time.sleep(0.2)
    assert NOTICE not in capsys.readouterr().err  # a fast frame's timer is cancelled


def test_fly_explains_its_slow_first_frame_and_nothing_after(capsys, slow_first_frame):
    from vpaccel import cli_fly
    from vpaccel.cli import build_parser

    short = ["--distance", "0.6", "--speed", "0.5", "--resolution", "160x90", "--device", "cpu", "--seed", "7"]
    assert cli_fly.run(build_parser().parse_args(["fly", *short])) == 0
    assert capsys.readouterr().err.count(NOTICE) == 1
    slow_first_frame.clear()  # a slow first frame again, but -q
    assert cli_fly.run(build_parser().parse_args(["fly", "-q", *short])) == 0
    assert NOTICE not in capsys.readouterr().err

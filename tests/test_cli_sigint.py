"""Ctrl-C and SIGTERM during a ``vpaccel`` run (issue 12, the SIGINT cases of the hostile run).

The promise (README, ``vpaccel --help``): a SIGINT stops the run after the frame in hand,
closes the outputs (the ``--out`` video holds every frame reported), prints the summary and
exits 130; SIGTERM does the same with 143. Signals that the parent set to be ignored stay
ignored. Each subprocess test sends its signal after a line the command printed, on an input
far longer than the run can finish meanwhile, so the timing cannot decide the outcome.
"""

import json
import signal
import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest

from vpaccel import cli

N_FRAMES = 3000  # ~1-2 ms a frame at 64x40: seconds of run left when the signal comes


@pytest.fixture(scope="module")
def long_video(tmp_path_factory):
    path = tmp_path_factory.mktemp("sigint") / "long.avi"
    base = np.full((40, 64, 3), 70, np.uint8)
    for x in (0, 20, 44, 63):
        cv2.line(base, (32, 12), (x, 39), (255, 255, 255), 1, cv2.LINE_AA)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 40))
    for k in range(N_FRAMES):
        vw.write(np.roll(base, k % 9 - 4, axis=1))
    vw.release()
    return path


def _start(args, cwd, *, ignore_sigint=False):
    """``python -m vpaccel ARGS``; with ``ignore_sigint`` started as a background job of a
    script is: SIGINT ignored before exec, so Python installs no KeyboardInterrupt handler."""
    cmd = [sys.executable, "-m", "vpaccel", *args]
    if ignore_sigint:
        cmd = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
               "os.execv(sys.executable, sys.argv[1:])", *cmd]
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _frames_in(path) -> int:
    cap, n = cv2.VideoCapture(str(path)), 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def _ended(p, first: str):
    out, err = p.communicate(timeout=120)
    recs = [json.loads(ln) for ln in (first + out).splitlines() if ln.startswith("{")]
    frames = [r for r in recs if "summary" not in r]
    summaries = [r["summary"] for r in recs if "summary" in r]
    return frames, summaries, err


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_video_stops_after_the_frame_closes_the_video_and_sums_up(tmp_path, long_video, sig, code):
    """Before: KeyboardInterrupt wherever it landed, no summary; SIGTERM killed the process
    (exit -15) with the annotated video never closed."""
    p = _start(["detect", "--json", str(long_video), "--out", str(tmp_path / "out.avi")], tmp_path)
    first = p.stdout.readline()
    assert first.startswith('{"frame"'), first + p.stderr.read()
    p.send_signal(sig)
    frames, summaries, err = _ended(p, first)
    assert p.returncode == code, err
    assert "Traceback" not in err and "interrupted" in err, err
    assert 1 <= len(frames) < N_FRAMES
    assert len(summaries) == 1 and summaries[0]["frames"] == summaries[0]["detected"] == len(frames)
    assert _frames_in(tmp_path / "out.avi") == len(frames)


def test_an_ignored_sigint_stays_ignored_and_sigterm_still_stops(tmp_path, long_video):
    """A job started with ``&`` by a script inherits SIGINT ignored (the hostile run of
    20:27 was one): the command keeps that, as every program does, and SIGTERM stops it."""
    p = _start(["detect", "--json", str(long_video)], tmp_path, ignore_sigint=True)
    first = p.stdout.readline()
    p.send_signal(signal.SIGINT)
    later = [p.stdout.readline() for _ in range(3)]  # it goes on
    assert all(ln.startswith('{"frame"') for ln in later), later
    p.send_signal(signal.SIGTERM)
    frames, summaries, err = _ended(p, first + "".join(later))
    assert p.returncode == 143 and "Traceback" not in err, err
    assert len(summaries) == 1 and summaries[0]["frames"] == len(frames) < N_FRAMES


def test_track_stops_after_the_frame_with_its_video_closed(tmp_path, long_video):
    p = _start(["track", "--json", str(long_video), "--out", str(tmp_path / "t.avi")], tmp_path)
    first = p.stdout.readline()
    p.send_signal(signal.SIGINT)
    frames, _, err = _ended(p, first)
    assert p.returncode == 130 and "Traceback" not in err and "interrupted" in err, err
    assert 1 <= len(frames) < N_FRAMES and _frames_in(tmp_path / "t.avi") == len(frames)


# ----------------------------------------------------------------------------- Stop, in process


@pytest.fixture
def stop():
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are set in the main thread only")
    with cli.Stop() as s:
        yield s


def test_stop_in_a_frame_loop_only_sets_the_flag(stop):
    """Inside the loop a signal is a flag, so no exception can land in a finaliser."""
    stop.armed = True
    signal.raise_signal(signal.SIGINT)
    assert stop.requested and stop.code == 130


def test_stop_outside_a_loop_and_a_second_signal_raise(stop):
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)  # setup: nothing to finish, stop at once
    stop.armed = True
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)  # the second one
    assert stop.notice("x") == "interrupted (Ctrl-C): x"


def test_stop_while_waiting_on_a_stream_raises(stop, monkeypatch):
    from vpaccel import io

    monkeypatch.setattr(io, "_main_waits", 1)
    stop.armed = True
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGTERM)
    assert stop.code == 143


def test_stop_keeps_what_the_parent_chose_and_restores_handlers():
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are set in the main thread only")
    before = signal.getsignal(signal.SIGINT)
    old_term = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with cli.Stop():
            assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
            assert signal.getsignal(signal.SIGINT) is not before
        assert signal.getsignal(signal.SIGINT) is before
    finally:
        signal.signal(signal.SIGTERM, old_term)


def test_help_states_what_a_ctrl_c_does(capsys):
    assert cli.main(["detect", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert ("130 interrupted (Ctrl-C: the run stops after the frame in hand, closes its outputs and prints its "
            "summary), 143 SIGTERM (the same)") in text

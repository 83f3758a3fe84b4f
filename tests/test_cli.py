"""The ``vpaccel`` command, run as a subprocess with small inputs, as a user would.

Every failure that issue 11 lists has a test here: exit codes (0 ok, 1 runtime or damaged
input, 2 usage, 130 Ctrl-C), one line on stderr and never a traceback, damaged frames and
files named and skipped, annotated output written and read back.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _command() -> list:
    """The installed console script; else ``python -m vpaccel`` on the checkout."""
    script = Path(sys.executable).with_name("vpaccel")
    if script.exists():
        return [str(script)]
    found = shutil.which("vpaccel")
    return [found] if found else [sys.executable, "-m", "vpaccel"]


def _env(**extra):
    env = dict(os.environ)
    if _command()[0] == sys.executable:
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def run(*args, cwd, stdin=None, env=None, timeout=300):
    # Run outside the checkout, so that the installed package is what is tested.
    return subprocess.run(_command() + [str(a) for a in args], capture_output=True, text=True, cwd=cwd,
                          input=stdin, env=_env(**(env or {})), timeout=timeout)


def assert_one_line_error(r, *words):
    assert "Traceback" not in r.stderr, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, r.stderr
    for w in words:
        assert w in errors[0], errors[0]


def corridor_image(vp=(100, 50), w=200, h=120, seed=0) -> np.ndarray:
    """Four bright lines through ``vp`` on a textured grey background."""
    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), 80, np.uint8) + rng.integers(0, 6, (h, w, 1), dtype=np.uint8)
    for x in (0, 0.3 * w, 0.7 * w, w - 1):
        cv2.line(img, (int(vp[0]), int(vp[1])), (int(x), h - 1), (255, 255, 255), 2, cv2.LINE_AA)
    return img


def write_video(path, n=12, size=(200, 120), fourcc="MJPG", fps=10.0):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert vw.isOpened()
    for i in range(n):
        vw.write(corridor_image((80 + 3 * i, 50), *size, seed=i))
    vw.release()
    return path


def records(stdout):
    recs = [json.loads(line) for line in stdout.splitlines() if line.strip()]
    return [r for r in recs if "summary" not in r], recs[-1]["summary"]


# ----------------------------------------------------------------------------- conventions


def test_version_and_help(tmp_path):
    r = run("--version", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip().startswith("vpaccel ")
    r = run("detect", "--help", cwd=tmp_path)
    assert r.returncode == 0
    for opt in ("--out", "--show", "--strict", "--timeout", "--json", "-q", "-v", "--debug"):
        assert opt in r.stdout
    assert r.stdout.count("(default: 10.0)") == 1  # --timeout's default said once
    assert "(default: None)" not in r.stdout and "(default: False)" not in r.stdout


def test_demo_json_and_video(tmp_path):
    out = tmp_path / "missing_dir" / "demo.mp4"  # parent folders are made
    r = run("demo", "--frames", "3", "--size", "256x144", "--json", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    frames, summary = records(r.stdout)
    assert len(frames) == 3 and summary["frames"] == 3
    for rec in frames:
        assert rec["vp"] is not None and rec["error_px"] < 5.0
        assert 0.0 <= rec["confidence"] <= 1.0 and rec["sigma_px"] > 0
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (256, 144)


def test_demo_png_into_missing_folder(tmp_path):
    out = tmp_path / "a" / "b" / "x.png"
    r = run("demo", "--frames", "2", "--size", "128x72", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert cv2.imread(str(out)).shape == (72, 128, 3)


@pytest.mark.parametrize("args, words", [
    (("demo", "--frames", "0"), ("--frames", ">= 2")),
    (("demo", "--size", "12"), ("--size", "WxH")),
    (("detect", "x.png", "--max-frames", "-1"), ("--max-frames",)),
    (("detect", "x.png", "--camera", "1,2"), ("--camera",)),
    (("detect", "x.png", "--timeout", "0"), ("--timeout",)),
    (("detect", "nope.png"), ("nope.png", "does not exist")),
    (("detect", "/dev/video97"), ("/dev/video97",)),
    (("detect", "nothing*.jpg"), ("matches no",)),
    (("demo", "--device", "gpu"), ("--device",)),
])
def test_usage_errors_exit_2_in_one_line(tmp_path, args, words):
    r = run(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    assert any(all(w in ln for w in words) for ln in r.stderr.splitlines()), r.stderr


def test_cuda_without_cuda_is_a_usage_error(tmp_path):
    from vpaccel.devices import cuda_devices

    if cuda_devices():
        pytest.skip("this machine has CUDA")
    r = run("demo", "--frames", "2", "--size", "64x36", "--device", "cuda", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "cuda")
    r = run("info", cwd=tmp_path, env={"VPACCEL_DEVICE": "cuda"})
    assert r.returncode == 0 and "Traceback" not in r.stderr and "warning" in r.stderr
    assert json.loads(r.stdout)["default_device"] is None


def test_debug_shows_the_traceback(tmp_path):
    r = run("detect", "nope.png", "--debug", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" in r.stderr


def test_out_checks(tmp_path):
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), corridor_image())
    r = run("detect", img, "--out", tmp_path / "x.xyz", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "--out", "unknown extension")
    (tmp_path / "taken.mp4").write_bytes(b"")
    r = run("detect", img, "--out", tmp_path / "taken.mp4", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "--out", "exists", "--force")
    r = run("detect", img, img, "--out", tmp_path / "one.png", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "--out", "folder")
    r = run("detect", img, "--out", tmp_path / "taken.mp4", "--force", cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_show_without_gui_says_how(tmp_path):
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), corridor_image())
    if "GUI:                           NONE" not in cv2.getBuildInformation():
        pytest.skip("this OpenCV has a GUI")
    r = run("detect", img, "--show", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "--show", "opencv-python")


# ----------------------------------------------------------------------------- sources


def test_folder_recursive_sorted_with_a_broken_file(tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    cv2.imwrite(str(src / "b.png"), corridor_image((100, 50)))
    cv2.imwrite(str(src / "sub" / "a.jpg"), corridor_image((90, 45)))
    cv2.imwrite(str(src / "a.png"), corridor_image((110, 55)))
    (src / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    (src / "notes.txt").write_text("not an image")
    r = run("detect", src, "--json", "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 1, r.stderr  # a damaged file is a runtime failure; the rest is kept
    frames, summary = records(r.stdout)
    assert [f["frame"] for f in frames] == ["a.png", "b.png", "broken.png", "sub/a.jpg"]
    bad = frames[2]
    assert bad["damaged"] and bad["skipped"] and bad["source"].endswith("broken.png")
    assert summary == {**summary, "frames": 4, "detected": 3, "damaged": 1}
    for f, vp in zip([frames[0], frames[1], frames[3]], [(110, 55), (100, 50), (90, 45)]):
        assert np.hypot(f["vp"][0] - vp[0], f["vp"][1] - vp[1]) < 3.0
    assert "broken.png" in r.stderr and "skipped" in r.stderr and "Traceback" not in r.stderr
    out = sorted(p.relative_to(tmp_path / "out").as_posix() for p in (tmp_path / "out").rglob("*.png"))
    assert out == ["a.png", "b.png", "sub/a.png"]


def test_strict_stops_at_the_first_damaged(tmp_path):
    (tmp_path / "a_bad.jpg").write_bytes(b"\xff\xd8\xff\xe0 cut")
    cv2.imwrite(str(tmp_path / "b.png"), corridor_image())
    r = run("detect", tmp_path, "--json", "--strict", cwd=tmp_path)
    assert r.returncode == 1
    frames, summary = records(r.stdout)
    assert len(frames) == 1 and frames[0]["damaged"] and summary["detected"] == 0
    assert "--strict" in r.stderr


def test_truncated_jpeg_is_damaged_not_a_vp(tmp_path):
    good = tmp_path / "good.jpg"
    cv2.imwrite(str(good), corridor_image(), [cv2.IMWRITE_JPEG_QUALITY, 95])
    data = good.read_bytes()
    (tmp_path / "half.jpg").write_bytes(data[: len(data) // 2])
    r = run("detect", good, tmp_path / "half.jpg", "--json", cwd=tmp_path)
    assert r.returncode == 1
    frames, summary = records(r.stdout)
    assert frames[0]["vp"] is not None and "damaged" not in frames[0]
    assert frames[1]["damaged"] and "vp" not in frames[1]
    assert summary["damaged"] == 1


def test_several_paths_globs_and_stdin(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), corridor_image(seed=i))
    r = run("detect", str(tmp_path / "f*.png"), tmp_path / "f0.png", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    frames, _ = records(r.stdout)
    assert [Path(f["source"]).name for f in frames] == ["f0.png", "f1.png", "f2.png", "f0.png"]
    listing = "\n".join(str(tmp_path / f"f{i}.png") for i in (2, 1)) + "\n"
    r = run("detect", "-", "--json", cwd=tmp_path, stdin=listing)
    assert r.returncode == 0, r.stderr
    assert [Path(f["source"]).name for f in records(r.stdout)[0]] == ["f2.png", "f1.png"]


def test_video_in_annotated_video_out(tmp_path):
    src = write_video(tmp_path / "clip.avi", n=12)
    out = tmp_path / "annotated.mp4"
    r = run("detect", src, "--json", "--out", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    frames, summary = records(r.stdout)
    assert summary["frames"] == 12 and summary["damaged"] == 0
    assert [f["index"] for f in frames] == list(range(12))
    assert frames[5]["time_s"] == pytest.approx(0.5, abs=1e-3)
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    ok, first = cap.read()
    assert ok and first.shape == (120, 200, 3)
    orig = cv2.VideoCapture(str(src)).read()[1]
    # The overlay: the legend darkens a corner away from the VP, the VP cross is yellow.
    corners = [(slice(2, 10), slice(2, 40)), (slice(2, 10), slice(-40, -2)), (slice(-10, -2), slice(2, 40))]
    assert any(first[c].mean() < orig[c].mean() - 15 for c in corners)
    x, y = (int(round(v)) for v in frames[0]["vp"])
    patch = first[max(0, y - 4):y + 5, max(0, x - 4):x + 5].reshape(-1, 3).astype(int)
    assert ((patch[:, 1] > 180) & (patch[:, 2] > 180) & (patch[:, 0] < 120)).any()


def test_quiet_verbose_and_max_frames(tmp_path):
    src = write_video(tmp_path / "clip.avi", n=8)
    r = run("detect", src, "--max-frames", "3", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [r.stdout.strip()] and r.stdout.startswith("3 frames: ")
    r = run("detect", src, "--max-frames", "2", "-vv", cwd=tmp_path)
    assert r.returncode == 0 and len(r.stdout.splitlines()) == 3  # two frames and the summary
    assert "detector for 200x120" in r.stderr and "Hough detection" in r.stderr


def test_summary_line_and_verbose_device(tmp_path):
    """Issue 11, Deliver 2 and issue 12, Deliver 7: the text summary says frames, misses,
    median time and fps; ``-v`` says which backend and device the detector runs on (the one
    ``device=None`` picked), the same as the JSON's ``device``."""
    import re

    img = tmp_path / "a.png"
    cv2.imwrite(str(img), corridor_image())
    r = run("detect", img, img, "-v", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"2 frames: 2 with a VP, 0 misses, 0 damaged or unreadable \(skipped\); "
                        r"median [0-9.]+ ms per frame, [0-9.]+ fps", last), last
    said = re.search(r"detector for 200x120: (\w+) backend on (\S+),", r.stderr)
    assert said, r.stderr
    rec = records(run("detect", img, "--json", cwd=tmp_path).stdout)[0][0]
    assert (rec["backend"], rec["device"]) == said.groups()


def test_commands_that_need_no_kernel_leave_warp_alone(tmp_path):
    """Issue 11, Deliver 6: Warp is not initialised until a kernel is needed, so its CUDA
    warning (and its start-up lines) never appear on a command that launches none."""
    import re

    from vpaccel.devices import cuda_devices

    img = tmp_path / "a.png"
    cv2.imwrite(str(img), corridor_image())
    commands = [("--help",), ("detect", "--help"), ("detect", img, "--backend", "reference")]
    if not cuda_devices():  # without CUDA, auto runs the OpenCV twins and `info` needs no Warp
        commands += [("detect", img), ("info",)]
    for args in commands:
        r = run(*args, cwd=tmp_path)
        assert r.returncode == 0, (args, r.stderr)
        # Warp's own lines: "Warp 1.x.y initialized:", "Warp CUDA warning: ...", "Warp UserWarning: ..."
        said = re.findall(r"^Warp (?:\d|CUDA|\w*Warning).*", r.stdout + r.stderr, re.M)
        assert not said, (args, said)


def test_progress_bar_on_a_terminal(tmp_path):
    pytest.importorskip("tqdm")
    import pty

    src = write_video(tmp_path / "clip.avi", n=6)
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()  # stderr is a terminal, stdout a pipe
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a new pty is 0 columns wide
    p = subprocess.Popen(_command() + ["detect", str(src)], cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                         stderr=slave)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        err += chunk
    out = p.communicate(timeout=120)[0].decode()
    os.close(master)
    assert p.returncode == 0
    assert b"/6" in err and b"frame" in err  # tqdm: "3/6 [00:00<00:00, 9.8frame/s]"
    assert len(out.splitlines()) == 7  # the per-frame lines are not torn by the bar


def test_truncated_video_is_noticed(tmp_path):
    src = write_video(tmp_path / "clip.avi", n=30)
    data = src.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    r = run("detect", cut, "--json", cwd=tmp_path)
    assert r.returncode == 1
    frames, summary = records(r.stdout)
    good = [f for f in frames if "damaged" not in f]
    bad = [f for f in frames if "damaged" in f]
    assert 5 < len(good) < 20 and bad
    assert any("of the 30 frames" in f["damaged"] for f in bad)
    assert summary["damaged"] == len(bad) and summary["detected"] == len(good)
    assert "ended after" in r.stderr and "Traceback" not in r.stderr


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_refused_url_ends_with_a_clear_error(tmp_path):
    url = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.perf_counter()
    r = run("detect", url, "--timeout", "3", cwd=tmp_path, timeout=60)
    assert r.returncode == 1 and time.perf_counter() - t0 < 30
    assert "Traceback" not in r.stderr
    line = [ln for ln in r.stderr.splitlines() if url in ln]
    assert line and "connect" in line[0], r.stderr


class _SilentServer:
    """Accepts TCP connections on 127.0.0.1 and never sends a byte (a stream that hangs)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.conns, self.stop = [], False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        deadline = time.monotonic() + 120  # bounded, stops by itself
        while not self.stop and time.monotonic() < deadline:
            try:
                self.conns.append(self.sock.accept()[0])
            except OSError:
                continue

    def close(self):
        self.stop = True
        self.thread.join(2)
        for c in self.conns:
            c.close()
        self.sock.close()


def test_unanswering_url_times_out(tmp_path):
    srv = _SilentServer()
    try:
        t0 = time.perf_counter()
        r = run("detect", f"tcp://127.0.0.1:{srv.port}", "--timeout", "1.5", cwd=tmp_path, timeout=60)
        took = time.perf_counter() - t0
    finally:
        srv.close()
    assert r.returncode == 1 and took < 30
    assert "no answer within 1.5 s" in r.stderr and "Traceback" not in r.stderr


def test_ctrl_c_exits_130(tmp_path):
    srv = _SilentServer()
    try:
        p = subprocess.Popen(_command() + ["detect", f"tcp://127.0.0.1:{srv.port}", "--timeout", "60"], cwd=tmp_path,
                             env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while not srv.conns and time.monotonic() < deadline:  # it is now blocked in the open
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        srv.close()
    assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err


def test_closed_pipe_is_quiet(tmp_path):
    for i in range(40):
        cv2.imwrite(str(tmp_path / f"f{i:02d}.png"), corridor_image(seed=i, w=64, h=40))
    p = subprocess.Popen(_command() + ["detect", str(tmp_path), "--json"], cwd=tmp_path, env=_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = p.stdout.readline()
    p.stdout.close()  # as `| head -1` does
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert json.loads(first)["frame"] == "f00.png"
    assert p.returncode == 0 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_info(tmp_path):
    r = run("info", cwd=tmp_path)
    assert r.returncode == 0
    info = json.loads(r.stdout)
    assert "warp" in info and "cuda_devices" in info and info["opencv_distributions"]
    assert (len(info["opencv_distributions"]) > 1) == ("OpenCV distributions" in r.stderr)


def test_info_warns_about_two_opencv_distributions(monkeypatch, capsys):
    from vpaccel import cli

    two = ["opencv-python==5.1.0", "opencv-python-headless==5.1.0"]
    monkeypatch.setattr(cli, "_opencv_distributions", lambda: two)
    assert cli.main(["info"]) == 0
    err = capsys.readouterr().err
    assert "2 OpenCV distributions" in err and "pip uninstall -y opencv-python opencv-python-headless" in err


def test_common_options_table_matches_the_library():
    from vpaccel import cli
    from vpaccel.stages import PRESETS

    assert set(cli.PRESETS) == set(PRESETS)
    parser = cli.build_parser()
    args = parser.parse_args(["detect", "x.png", "-q", "-vv", "--device", "CUDA:0", "--camera", "500,320,240"])
    assert args.quiet and args.verbose == 2 and args.device == "cuda:0" and args.camera == [500.0, 320.0, 240.0]


# ----------------------------------------------------------------------------- regressions (hostile s7)


def _strict_json(line):
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(line, parse_constant=refuse)


def test_regression_demo_json_has_no_infinity(tmp_path):
    """Regression (hostile s7 #7): a sweep that misses every frame wrote Infinity."""
    r = run("demo", "--size", "16x16", "--frames", "3", "--json", "--backend", "reference", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = _strict_json(r.stdout.splitlines()[-1])["summary"]
    assert s["misses"] == 3 and s["median_error_px"] is None and s["max_error_px"] is None
    r = run("demo", "--size", "16x16", "--frames", "3", "--backend", "reference", "-q", cwd=tmp_path)
    assert r.returncode == 0 and "inf" not in r.stdout, r.stdout


def test_regression_info_json_is_one_line(tmp_path):
    """Regression (hostile s7 #7): `info --json` printed one object over 14 lines."""
    r = run("info", "--json", cwd=tmp_path)
    assert r.returncode == 0 and len(r.stdout.splitlines()) == 1
    assert "warp" in _strict_json(r.stdout)


def test_regression_json_text_writes_null_for_non_finite():
    """Regression (hostile s7 #7): the one helper of every --json output."""
    from vpaccel.cli import json_text

    text = json_text({"a": float("inf"), "b": [float("nan"), 1.5, (-float("inf"),)], "c": "x"})
    assert _strict_json(text) == {"a": None, "b": [None, 1.5, [None]], "c": "x"} and "\n" not in text


@pytest.mark.parametrize("args, words", [
    (("detect", ""), ("`source`", "empty")),
    (("detect", "{img}", "--out", ""), ("--out", "empty")),
    (("demo", "--out", ""), ("--out", "empty")),
    (("bench", "--backends", ""), ("--backends",)),
    (("bench", "--stages", " , "), ("--stages",)),
    (("bench", "--sizes", ""), ("--sizes",)),
    (("bench", "--out", ""), ("--out", "empty")),
])
def test_regression_empty_values_are_usage_errors(tmp_path, args, words):
    """Regression (hostile s7 #8): '' meant the current folder, no output or "all"."""
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), corridor_image())
    r = run(*[str(a).format(img=img) for a in args], cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert_one_line_error(r, *words)


def test_regression_huge_header_is_named_and_the_run_goes_on(tmp_path):
    """Regression (hostile s7 #3): a PNG whose header claims 100000x100000 stopped the run
    with an unnamed two-line cv2.error."""
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    good, huge = tmp_path / "a.png", tmp_path / "huge.png"
    cv2.imwrite(str(good), corridor_image())
    huge.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))
    r = run("detect", good, huge, good, "--json", "--backend", "reference", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "error:" not in r.stderr, r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if "huge.png" in ln]
    assert "damaged" in line and "skipped" in line
    frames, summary = records(r.stdout)
    assert summary["frames"] == 3 and summary["detected"] == 2 and summary["damaged"] == 1


def test_regression_detect_out_hard_link_to_its_input(tmp_path):
    """Regression (hostile s7 #2): --force overwrote the input through a hard link."""
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), corridor_image())
    (tmp_path / "hard.png").hardlink_to(good)
    before = good.read_bytes()
    r = run("detect", tmp_path / "hard.png", "--out", good, "--force", cwd=tmp_path)
    assert r.returncode == 2
    assert_one_line_error(r, "--out", "own input")
    assert good.read_bytes() == before


def test_regression_bench_sizes_and_out_checked_up_front(tmp_path):
    """Regression (hostile s7 #11): --sizes 99999x99999 died in Warp's allocator, and
    --out /proc/b.json failed only after every case had run."""
    r = run("bench", "--sizes", "99999x99999", "--backends", "opencv-1t", cwd=tmp_path)
    assert r.returncode == 2 and "[  1/" not in r.stderr
    assert_one_line_error(r, "--sizes", "99999x99999")
    if Path("/proc/self").is_dir():
        r = run("bench", "--out", "/proc/b.json", cwd=tmp_path)
        assert r.returncode == 2 and "[  1/" not in r.stderr
        assert_one_line_error(r, "--out", "/proc")


def test_regression_newline_in_a_file_name_stays_one_line(tmp_path):
    """Regression (hostile s7 #11/#12): a newline in a file name split the text line."""
    d = tmp_path / "nl"
    d.mkdir()
    cv2.imwrite(str(d / "new\nline.png"), corridor_image())
    r = run("detect", d, "--backend", "reference", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (line, summary) = r.stdout.splitlines()
    assert "new\\nline.png" in line and " vp " in line and summary.startswith("1 frame")


def test_regression_bench_out_refuses_an_existing_file_without_force(tmp_path):
    """Regression (hostile retest s7, N2): ``bench --out FILE`` overwrote any existing file
    (a video became a JSON file), and bench had no --force."""
    keep = tmp_path / "keep.avi"
    keep.write_bytes(b"not json: a video")
    r = run("bench", "--out", keep, "--sizes", "128x72", "--backends", "opencv-1t", "--presets", "default",
            "--stages", "detect", "--time", "0.01", cwd=tmp_path)
    assert r.returncode == 2 and "[  1/" not in r.stderr
    assert_one_line_error(r, "--out", "exists", "--force")
    assert keep.read_bytes() == b"not json: a video"
    r = run("bench", "--out", keep, "--force", "--sizes", "256x144", "--backends", "opencv-1t", "--presets", "default",
            "--stages", "image_gradients", "--time", "0.01", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-800:]
    assert json.loads(keep.read_text())


def test_regression_out_fifo_and_dash_are_usage_errors(tmp_path):
    """Regression (hostile s8 D4, D12): ``detect --out FIFO --force`` blocked in the open of
    the FIFO (a SIGTERM did not stop it), and ``--out -`` wrote a folder named ``-``. Both
    are usage errors now (exit 2), naming ``--out``, before any frame."""
    cv2.imwrite(str(tmp_path / "good.png"), corridor_image())
    os.mkfifo(tmp_path / "out.png")
    r = run("detect", "good.png", "--out", "out.png", "--force", cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert_one_line_error(r, "`--out`", "not a regular file")
    r = run("detect", "good.png", "--out", "-", cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and not (tmp_path / "-").exists()
    assert_one_line_error(r, "`--out` '-'")

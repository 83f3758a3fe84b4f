"""``vpaccel track``: run() on rendered frames, with the parser the cli branch builds."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from vpaccel import cli_track


class _Parser:
    """``vpaccel track``'s arguments as the real command line parses them (cli.build_parser),
    on the OpenCV backend."""

    @staticmethod
    def parse_args(argv):
        from vpaccel.cli import build_parser

        return build_parser().parse_args(["track", *argv, "--backend", "reference"])


def _parser() -> _Parser:
    return _Parser()


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    pytest.importorskip("warp")
    import cv2

    from vpaccel.camera import Camera
    from vpaccel.sim import Corridor, render_sequence, sideways_sweep

    cam = Camera.ardrone2(320, 180)
    cor = Corridor()
    poses = sideways_sweep(cor, n_frames=5)
    folder = tmp_path_factory.mktemp("sweep")
    truths = []
    for f in render_sequence(cor, cam, poses, device="cpu", supersample=2):
        cv2.imwrite(str(folder / f"{f.index:03d}.png"), f.image)
        truths.append(f.truth)
    return folder, truths


def test_help_and_light_import():
    assert isinstance(cli_track.HELP, str) and cli_track.HELP
    code = ("import sys, vpaccel; before = set(sys.modules); import vpaccel.cli_track; "
            "new = set(sys.modules) - before; "
            "bad = [m for m in new if m.split('.')[0] in ('warp', 'cv2')]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_json_lines_per_frame(frames, capsys):
    folder, truths = frames
    # the frames are 0.6 m apart: a 2 fps "video" of the sweep
    args = _parser().parse_args([str(folder), "--json", "--width", "1.5", "--fps", "2"])
    assert cli_track.run(args) == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["frame"] for r in recs] == [f"{i:03d}.png" for i in range(5)]
    for r, t in zip(recs, truths):
        assert set(r) >= {"measured_vp", "tracked_vp", "heading_deg", "pitch_deg", "offset_ratio", "offset_m",
                          "height_m", "used", "rejected"}
        assert np.hypot(*(np.array(r["tracked_vp"]) - t.vp)) < 3.0
        assert abs(r["heading_deg"]) < 1.0
    offsets = [r["offset_m"] for r in recs]
    found = [(o, t.pose.y) for o, t in zip(offsets, truths) if o is not None]
    assert len(found) >= 4
    # plumbing, not accuracy (bench/eval_sweep.py measures that): most frames within 5 cm
    errs = sorted(abs(o - y) for o, y in found)
    assert errs[len(errs) // 2] < 0.05 and errs[2] < 0.05


def test_text_output_and_overlay_video(frames, capsys, tmp_path):
    import cv2

    folder, _ = frames
    out = tmp_path / "overlay.avi"
    args = _parser().parse_args([str(folder), "--out", str(out), "--mode", "thesis", "--max-frames", "3"])
    assert cli_track.run(args) == 0
    text = capsys.readouterr().out.splitlines()
    assert len(text) == 3 and "tracked" in text[0] and "heading" in text[0]
    cap = cv2.VideoCapture(str(out))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 3


def test_camera_options(frames, capsys):
    folder, truths = frames
    K = truths[0].K
    args = _parser().parse_args([str(folder), "--json", "--camera", f"{K[0, 0]},{K[0, 2]},{K[1, 2]}",
                                 "--dist", "0,0", "--max-frames", "1"])
    assert cli_track.run(args) == 0
    rec = json.loads(capsys.readouterr().out.splitlines()[0])
    assert rec["offset_m"] is None and rec["offset_ratio"] is not None  # no width: the ratio only
    assert math.isfinite(rec["heading_deg"])


@pytest.mark.parametrize("argv, match", [
    (["--fps", "0"], "--fps"),
    (["--width", "-1"], "--width"),
    (["--camera", "1,2"], "--camera"),
    (["--camera", "a,b,c"], "--camera"),
    (["--dist", "1,2,3"], "--dist"),
    (["--out", "x.gif"], "--out"),
    (["--max-frames", "-1"], "--max-frames"),
    (["--hfov", "190"], "--hfov"),
])
def test_user_mistakes_raise_value_errors(frames, argv, match):
    folder, _ = frames
    args = _parser().parse_args([str(folder)] + argv)
    with pytest.raises(ValueError, match=match):
        cli_track.run(args)


def test_missing_source(tmp_path):
    args = _parser().parse_args([str(tmp_path / "nope.mp4")])
    with pytest.raises(ValueError, match="source"):
        cli_track.run(args)


# ----------------------------------------------------------------------------- regressions (hostile s7)


def _avi(path, frames_folder, n=3):
    import cv2

    imgs = [cv2.imread(str(p)) for p in sorted(frames_folder.glob("*.png"))[:n]]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, imgs[0].shape[1::-1])
    for im in imgs:
        vw.write(im)
    vw.release()
    return path


def test_regression_out_is_never_the_input_and_needs_force(frames, tmp_path, capsys):
    """Regression (hostile s7 #2): `track IN --out IN` overwrote the input while reading
    it, and any existing --out was overwritten without --force."""
    folder, _ = frames
    src = _avi(tmp_path / "in.avi", folder)
    before = src.read_bytes()
    (tmp_path / "link.avi").symlink_to(src)
    (tmp_path / "hard.avi").hardlink_to(src)
    for out in ("in.avi", "link.avi", "hard.avi"):
        args = _parser().parse_args([str(src), "--out", str(tmp_path / out), "--force", "-q"])
        with pytest.raises(ValueError, match="--out.*own input"):
            cli_track.run(args)
    assert src.read_bytes() == before
    other = tmp_path / "other.avi"
    other.write_bytes(b"mine")
    with pytest.raises(ValueError, match="--out.*exists.*--force"):
        cli_track.run(_parser().parse_args([str(src), "--out", str(other), "-q"]))
    assert other.read_bytes() == b"mine"
    assert cli_track.run(_parser().parse_args([str(src), "--out", str(other), "--force", "-q"])) == 0
    assert other.read_bytes() != b"mine"
    deep = tmp_path / "new" / "dir" / "o.avi"  # missing folders are made, as in ``detect``
    assert cli_track.run(_parser().parse_args([str(src), "--out", str(deep), "-q"])) == 0 and deep.stat().st_size


def test_regression_empty_source_and_out(frames):
    """Regression (hostile s7 #8): '' as the source meant the current folder."""
    folder, _ = frames
    with pytest.raises(ValueError, match="`source` must not be empty"):
        cli_track.run(_parser().parse_args([""]))
    with pytest.raises(ValueError, match="--out"):
        cli_track.run(_parser().parse_args([str(folder), "--out", ""]))


def test_regression_exit_codes_and_options_named(frames, tmp_path, capsys):
    """Regression (hostile s7 #11): damaged input exited 2 ("gave no frames"), not 1 as in
    ``detect``; --fps inf named `dt`, --hfov 179.9999 named `camera`; --out /proc/t.avi
    failed only after the run; a newline in a file name split the frame's text line."""
    import shutil

    folder, _ = frames
    bad = tmp_path / "trunc.avi"
    bad.write_bytes(b"RIFF\x00\x01\x00\x00AVI LIST" + b"\x00" * 64)
    assert cli_track.run(_parser().parse_args([str(bad), "-q"])) == 1
    assert "trunc.avi" in capsys.readouterr().err
    for argv, words in ((["--fps", "inf"], "`--fps`"), (["--hfov", "179.9999"], "`--hfov 179.9999`"),
                        (["--hfov", "1e-9"], "`--hfov` must be in \\[0.001, 180\\) degrees; got 1e-09")):
        with pytest.raises(ValueError, match=words):
            cli_track.run(_parser().parse_args([str(folder), "-q", *argv]))
    if __import__("os").path.isdir("/proc/self"):
        with pytest.raises(ValueError, match="--out.*cannot write"):
            cli_track.run(_parser().parse_args([str(folder), "-q", "--out", "/proc/t.avi"]))
        assert capsys.readouterr().out == ""  # refused before the first frame
    nl = tmp_path / "nl"
    nl.mkdir()
    shutil.copy(sorted(folder.glob("*.png"))[0], nl / "new\nline.png")
    assert cli_track.run(_parser().parse_args([str(nl)])) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert "new\\nline.png" in line and "tracked" in line


def test_regression_no_heading_before_anything_was_measured(frames, tmp_path, capsys):
    """Regression (hostile retest s7, N4): on frames with no VP the tracker's prior guess
    (the image centre, sigma ~144 px) was reported as a tracked VP with heading -0.00 deg:
    "straight ahead" for a controller reading --json."""
    import cv2

    folder, truths = frames
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for i in range(3):  # flat frames first, then the corridor
        cv2.imwrite(str(mixed / f"a{i}.png"), np.full((180, 320, 3), 128, np.uint8))
    src = sorted(folder.glob("*.png"))[0]
    (mixed / "b0.png").write_bytes(src.read_bytes())
    args = _parser().parse_args([str(mixed), "--json", "--width", "1.5", "--fps", "2"])
    assert cli_track.run(args) == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    for r in recs[:3]:
        assert r["measured_vp"] is None and r["tracked_vp"] is None
        assert r["heading_deg"] is None and r["pitch_deg"] is None and r["offset_m"] is None
    assert recs[3]["tracked_vp"] is not None and recs[3]["heading_deg"] is not None
    args = _parser().parse_args([str(mixed), "--width", "1.5", "--fps", "2"])
    assert cli_track.run(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "tracked       none" in lines[0] and "heading    -- deg" in lines[0]

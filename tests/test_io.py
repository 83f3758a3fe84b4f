"""Frame sources and writers (vpaccel.io): expansion, integrity of decoded frames, outputs."""

import io as _io
import os
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from vpaccel.io import FrameWriter, Source, expand_sources, frame_count, iter_frames, read_image


def _img(seed=0, h=48, w=64):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _video(path, n, fourcc="MJPG", fps=10.0, size=(64, 48)):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    for i in range(n):
        vw.write(np.roll(_img(1, size[1], size[0]), 3 * i, axis=1))
    vw.release()
    return path


# ----------------------------------------------------------------------------- expansion


def test_folder_is_recursive_sorted_and_skips_hidden(tmp_path):
    (tmp_path / "b" / "c").mkdir(parents=True)
    (tmp_path / ".git").mkdir()
    for rel in ("z.png", "b/y.jpg", "b/c/x.png", "a.png", ".git/h.png", "._a.png", "b/readme.txt"):
        p = tmp_path / rel
        if p.suffix == ".txt":
            p.write_text("x")
        else:
            cv2.imwrite(str(p), _img())
    got = [s.name for s in expand_sources([tmp_path])]
    assert got == ["a.png", "b/c/x.png", "b/y.jpg", "z.png"]


def test_kinds_urls_cameras_and_globs(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), _img())
    _video(tmp_path / "v.avi", 3)
    got = expand_sources(["tcp://192.168.1.1:5555", "rtsp://cam/x", "0", 2, str(tmp_path / "*.*")])
    assert [(s.kind, s.target) for s in got[:4]] == [("stream", "tcp://192.168.1.1:5555"), ("stream", "rtsp://cam/x"),
                                                     ("camera", 0), ("camera", 2)]
    assert [(s.kind, Path(s.target).name) for s in got[4:]] == [("image", "a.png"), ("video", "v.avi")]


def test_stdin_lists_paths(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), _img())
    cv2.imwrite(str(tmp_path / "b.png"), _img())
    got = expand_sources(["-"], stdin=_io.StringIO(f"{tmp_path / 'b.png'}\n\n{tmp_path / 'a.png'}\n"))
    assert [s.name for s in got] == ["b.png", "a.png"]


def test_missing_inputs_are_named_together(tmp_path):
    with pytest.raises(ValueError) as e:
        expand_sources([str(tmp_path / "nope.png"), str(tmp_path / "n*.jpg"), "/dev/video93"])
    msg = str(e.value)
    assert "nope.png" in msg and "does not exist" in msg and "matches no" in msg and "/dev/video93" in msg
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no images"):
        expand_sources([str(tmp_path / "empty")])
    with pytest.raises(ValueError, match="no inputs"):
        expand_sources(["-"], stdin=_io.StringIO(""))


# ----------------------------------------------------------------------------- integrity


def test_clean_images_are_clean(tmp_path):
    for ext in (".png", ".jpg", ".bmp", ".tif"):
        p = tmp_path / f"a{ext}"
        cv2.imwrite(str(p), _img())
        img, why = read_image(p)
        assert why is None and img.shape == (48, 64, 3), ext


@pytest.mark.parametrize("keep", [0.5, 0.9, -2])
def test_cut_jpeg_is_damaged(tmp_path, keep):
    p = tmp_path / "a.jpg"
    cv2.imwrite(str(p), _img(3, 240, 320), [cv2.IMWRITE_JPEG_QUALITY, 90])
    data = p.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: int(len(data) * keep)] if keep > 0 else data[:keep])
    img, why = read_image(cut)
    assert why is not None and "end-of-image" in why


def test_phone_trailers_after_the_jpeg_are_not_damage(tmp_path):
    p = tmp_path / "a.jpg"
    cv2.imwrite(str(p), _img(3, 60, 80))
    data = p.read_bytes()
    for name, trailer in (("motion.jpg", b"\x00\x00\x00\x18ftypmp42" + bytes(200)), ("seft.jpg", b"xyz" * 9 + b"SEFT")):
        (tmp_path / name).write_bytes(data + trailer)
        img, why = read_image(tmp_path / name)
        assert why is None and img.shape == (60, 80, 3), name


def test_cut_png_and_garbage_are_damaged(tmp_path):
    p = tmp_path / "a.png"
    cv2.imwrite(str(p), _img())
    data = p.read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.png").write_bytes(b"hello")
    (tmp_path / "empty.png").write_bytes(b"")
    for name in ("cut.png", "junk.png", "empty.png"):
        img, why = read_image(tmp_path / name)
        assert img is None and why, name
    frames = list(iter_frames([str(tmp_path)]))
    assert [(f.name, f.ok) for f in frames] == [("a.png", True), ("cut.png", False), ("empty.png", False),
                                                ("junk.png", False)]


def test_video_frames_times_and_rate(tmp_path):
    v = _video(tmp_path / "v.avi", 7, fps=20.0)
    frames = list(iter_frames([str(v)]))
    assert [f.index for f in frames] == list(range(7)) and all(f.ok for f in frames)
    assert [f.time_s for f in frames[:3]] == pytest.approx([0.0, 0.05, 0.1])
    assert frames[0].fps == pytest.approx(20.0) and frames[0].kind == "video"
    assert frame_count(Source("video", str(v), "v.avi")) == 7
    assert [f.index for f in iter_frames([str(v)], max_frames=3)] == [0, 1, 2]


@pytest.mark.parametrize("fourcc, ext", [("MJPG", ".avi"), ("XVID", ".avi")])
def test_cut_video_is_noticed(tmp_path, fourcc, ext):
    v = _video(tmp_path / f"v{ext}", 30, fourcc=fourcc, size=(160, 120))
    data = v.read_bytes()
    cut = tmp_path / f"cut{ext}"
    cut.write_bytes(data[: len(data) // 2])
    frames = list(iter_frames([str(cut)]))
    clean = [f for f in frames if f.ok]
    bad = [f for f in frames if not f.ok]
    assert 0 < len(clean) < 29
    assert bad[-1].image is None and "of the 30 frames" in bad[-1].damaged
    # the last frame read before the cut is not passed off as clean
    assert frames[-2].damaged is not None


def test_cut_mp4_cannot_open(tmp_path):
    v = _video(tmp_path / "v.mp4", 10, fourcc="mp4v")
    data = v.read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 2])
    (f,) = iter_frames([str(tmp_path / "cut.mp4")])
    assert f.image is None and f.index == -1 and "cannot be opened" in f.damaged


def test_camera_that_is_absent(tmp_path):
    (f,) = iter_frames([Source("camera", 37, "camera37")])
    assert f.image is None and "camera" in f.damaged


# ----------------------------------------------------------------------------- writers


def test_writer_plans(tmp_path):
    srcs = [Source("image", "/x/a.png", "a.png"), Source("image", "/y/a.png", "sub/a.png"),
            Source("image", "/z/a.jpg", "a.jpg"), Source("video", "/v/clip.avi", "clip.avi")]
    w = FrameWriter.plan(tmp_path / "out", sources=srcs)
    assert w.mode == "folder"
    names = sorted(p.relative_to(tmp_path / "out").as_posix() for p in w.targets.values())
    assert names == ["a-2.png", "a.png", "clip.mp4", "sub/a.png"]  # unique names
    assert FrameWriter.plan(tmp_path / "o.mkv").mode == "video"
    assert FrameWriter.plan(tmp_path / "o.png", sources=srcs[:1]).mode == "image"
    with pytest.raises(ValueError, match="--out.*several frames"):
        FrameWriter.plan(tmp_path / "o.png", sources=srcs)
    with pytest.raises(ValueError, match="unknown extension"):
        FrameWriter.plan(tmp_path / "o.gif2")
    (tmp_path / "o.avi").write_bytes(b"")
    with pytest.raises(ValueError, match="exists.*--force"):
        FrameWriter.plan(tmp_path / "o.avi")
    assert FrameWriter.plan(tmp_path / "o.avi", force=True).mode == "video"
    with pytest.raises(ValueError, match="own input"):
        FrameWriter.plan(tmp_path / "o.avi", force=True, sources=[Source("video", str(tmp_path / "o.avi"), "o.avi")])


@pytest.mark.parametrize("ext", [".mp4", ".avi", ".mkv", ".mov"])
def test_video_writer_round_trip(tmp_path, ext):
    w = FrameWriter.plan(tmp_path / f"o{ext}", fps=12.0)
    for i in range(5):
        w.write("s", _img(i), name=f"s:{i}")
    w.write("s", _img(9, 30, 40), name="s:5")  # another size: resized to the first one's
    assert w.close() == [str(tmp_path / f"o{ext}")]
    cap = cv2.VideoCapture(str(tmp_path / f"o{ext}"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6 and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(12.0)


def test_unwritable_output_is_an_oserror(tmp_path):
    out = tmp_path / "sub"
    w = FrameWriter.plan(out / "x.png", single_image=True)
    out.write_text("a file where a folder should be, made after the plan")
    with pytest.raises(OSError):
        w.write("s", _img(), name="s")


def test_regression_unwritable_output_is_refused_before_the_run(tmp_path):
    """Regression (hostile s7 #11): /proc/x and a file where a folder should be failed
    only at the first write, after the run."""
    (tmp_path / "file").write_text("a file where a folder should be")
    with pytest.raises(ValueError, match="--out.*not a folder"):
        FrameWriter.plan(tmp_path / "file" / "x.png", single_image=True)
    if Path("/proc/self").is_dir():
        with pytest.raises(ValueError, match="--out.*cannot write in '/proc'"):
            FrameWriter.plan("/proc/x.mp4")
    with pytest.raises(ValueError, match="`path` must not contain a NUL byte"):
        read_image("a\x00b")


# ----------------------------------------------------------------------------- regressions (hostile s7)


def _huge_png(path, side=100000):
    """A 74-byte PNG whose IHDR claims side x side pixels (over CV_IO_MAX_IMAGE_PIXELS)."""
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))
    return path


def test_regression_huge_header_is_damaged_not_a_cv2_error(tmp_path, monkeypatch):
    """Regression (hostile s7 #3): cv2.error escaped read_image and iter_frames."""
    import vpaccel.io as vio

    huge = _huge_png(tmp_path / "b.png")
    cv2.imwrite(str(tmp_path / "a.png"), _img())
    cv2.imwrite(str(tmp_path / "c.png"), _img(1))
    img, why = read_image(huge)  # refused by its header (vpaccel.io.MAX_IMAGE_PIXELS)
    assert img is None and "100000x100000" in why and "\n" not in why
    with monkeypatch.context() as m:  # past that: OpenCV's own refusal, as a damaged file
        m.setattr(vio, "MAX_IMAGE_PIXELS", 10 ** 12)
        img, why = read_image(huge)
        assert img is None and "not decodable" in why and "CV_IO_MAX_IMAGE_PIXELS" in why and "\n" not in why
    got = [(f.name, f.ok) for f in iter_frames([str(tmp_path)])]
    assert got == [("a.png", True), ("b.png", False), ("c.png", True)]  # the run goes on


def test_regression_closed_writer_refuses_to_write(tmp_path):
    """Regression (hostile s7 #10): write() after close() reopened and truncated the video."""
    w = FrameWriter.plan(tmp_path / "o.avi")
    for i in range(4):
        w.write("s", _img(i), name=f"s:{i}")
    assert w.close() == [str(tmp_path / "o.avi")]
    with pytest.raises(ValueError, match="closed"):
        w.write("s", _img(), name="s:4")
    assert w.close() == [str(tmp_path / "o.avi")]
    assert int(cv2.VideoCapture(str(tmp_path / "o.avi")).get(cv2.CAP_PROP_FRAME_COUNT)) == 4


def test_regression_empty_source_and_out_are_refused(tmp_path):
    """Regression (hostile s7 #8): '' meant the current folder; FrameWriter.plan('') was taken."""
    for items in ([""], "", ["  "], [str(tmp_path), ""]):
        with pytest.raises(ValueError, match="`source` must not be empty"):
            expand_sources(items)
    with pytest.raises(ValueError, match="`--out` must not be empty"):
        FrameWriter.plan("")


def test_regression_out_that_is_a_hard_link_to_an_input(tmp_path):
    """Regression (hostile s7 #2): the own-input check compared paths, not inodes."""
    from vpaccel.io import check_out

    good = tmp_path / "good.png"
    cv2.imwrite(str(good), _img())
    (tmp_path / "hard.png").hardlink_to(good)
    (src,) = expand_sources([str(tmp_path / "hard.png")])
    with pytest.raises(ValueError, match="own input"):
        FrameWriter.plan(good, force=True, sources=[src])
    with pytest.raises(ValueError, match="own input"):
        check_out(tmp_path / "x", [tmp_path / "x" / "a.csv", good], force=True, sources=[src])
    with pytest.raises(ValueError, match="exists.*--force"):
        check_out(good, sources=[])
    assert check_out(good, force=True, sources=[]) == good


def test_regression_names_that_are_not_utf8_are_refused_not_a_crash(tmp_path):
    """Regression (hostile retest s7, N1): OpenCV crashes the process (SIGSEGV) when
    ``VideoCapture``/``VideoWriter``/``imwrite`` get a name that is not UTF-8 (Python's
    surrogate-escaped bytes). Run in a child process: the old code dies there, not here."""
    import os
    import subprocess
    import sys
    import textwrap

    folder = os.fsencode(str(tmp_path))
    _video(os.fsdecode(folder + b"/a.avi"), 3)
    os.rename(folder + b"/a.avi", folder + b"/vid\xfe.avi")
    cv2.imwrite(str(tmp_path / "b.png"), _img())
    code = textwrap.dedent(f"""
        import os
        from vpaccel.io import check_out, frame_count, iter_frames, expand_sources
        folder = {str(tmp_path)!r}
        got = [(f.name, f.ok, f.damaged) for f in iter_frames([folder])]
        print(repr(got))
        print(frame_count(expand_sources([os.fsdecode(os.fsencode(folder) + b"/vid\\xfe.avi")])[0]))
        try:
            check_out(os.fsdecode(os.fsencode(folder) + b"/out\\xff.png"))
        except ValueError as e:
            print("refused:", e)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    frames_line, count_line, refused = r.stdout.strip().splitlines()
    got = eval(frames_line)  # noqa: S307 (our own repr of (str, bool, str|None) tuples)
    assert ("b.png", True, None) in [(n, ok, err) for n, ok, err in got]
    bad = [g for g in got if not g[1]]
    assert len(bad) == 1 and "not UTF-8" in bad[0][2]
    assert count_line == "None"
    assert refused.startswith("refused: `--out`") and "not a UTF-8 name" in refused


def test_regression_folder_writer_refuses_existing_files_of_unplanned_sources(tmp_path):
    """Regression (hostile retest s7, N3): in folder mode a frame of a source not planned
    for (``vpaccel demo --out FOLDER``) overwrote an existing file (or a symlink's target)
    without ``force``."""
    (tmp_path / "sweep_0.png").write_bytes(b"keep")
    (tmp_path / "target.txt").write_bytes(b"keep too")
    (tmp_path / "sweep_1.png").symlink_to(tmp_path / "target.txt")
    w = FrameWriter.plan(tmp_path)
    for name in ("sweep_0", "sweep_1"):
        with pytest.raises(ValueError, match=r"`--out`.*exists.*--force"):
            w.write("render", _img(), name=name)
    w.write("render", _img(), name="sweep_2")  # a free name is written
    assert (tmp_path / "sweep_0.png").read_bytes() == b"keep"
    assert (tmp_path / "target.txt").read_bytes() == b"keep too"
    w.close()
    forced = FrameWriter.plan(tmp_path, force=True)
    forced.write("render", _img(), name="sweep_0")
    forced.close()
    assert cv2.imread(str(tmp_path / "sweep_0.png")) is not None
    assert (tmp_path / "sweep_2.png").exists()


def test_regression_an_output_that_cannot_be_opened_names_out(tmp_path):
    """Regression (hostile retest s7, N6): a 1x1 first frame into an .mp4 failed with a
    message that did not name ``--out`` (nor the size that OpenCV refused)."""
    w = FrameWriter.plan(tmp_path / "v.mp4", sources=None)
    try:
        w.write("x", np.zeros((1, 1, 3), np.uint8), name="x:0")
    except OSError as e:
        assert str(e).startswith("`--out`") and "1x1" in str(e) and "v.mp4" in str(e)
    else:
        pytest.skip("this OpenCV/FFmpeg build writes 1x1 MPEG-4 frames: no failure to name")
    finally:
        w.close()


def _jpeg_claiming(path, w, h):
    """A small real JPEG whose frame header (SOF0) is rewritten to claim ``w`` x ``h``."""
    data = bytearray(cv2.imencode(".jpg", _img(3, 36, 64))[1].tobytes())
    i = data.find(b"\xff\xc0")
    data[i + 5:i + 7], data[i + 7:i + 9] = h.to_bytes(2, "big"), w.to_bytes(2, "big")
    Path(path).write_bytes(bytes(data))
    return path


def test_declared_size_reads_png_and_jpeg_headers(tmp_path):
    from vpaccel.io import declared_size

    for shape in ((36, 64), (7, 9, 3), (1, 1000)):
        img = np.zeros(shape, np.uint8)
        for ext in (".png", ".jpg"):
            assert declared_size(cv2.imencode(ext, img)[1]) == (shape[1], shape[0]), (shape, ext)
    # an EXIF block (its own SOI/SOF-like bytes inside) before the frame header is skipped
    jpg = cv2.imencode(".jpg", np.zeros((20, 30), np.uint8))[1].tobytes()
    app1 = b"\xff\xe1" + (2 + 12).to_bytes(2, "big") + b"Exif\x00\x00\xff\xc0\x00\x11\x08\x00"
    assert declared_size(jpg[:2] + app1 + jpg[2:]) == (30, 20)
    assert declared_size(cv2.imencode(".bmp", np.zeros((5, 5), np.uint8))[1]) == (5, 5)
    assert declared_size(b"\xff\xd8\xff\xda") is None and declared_size(b"") is None


def test_regression_huge_jpeg_header_is_refused_before_decoding(tmp_path, monkeypatch):
    """Regression (hostile retest s7, N8): a 29 kB JPEG claiming 30000x30000 (under
    OpenCV's own pixel limit) was decoded in full, 5 GB and 8 s, before it was called
    damaged. Its header is now read first; cv2.imdecode is never called for it."""
    import vpaccel.io as vio

    huge = _jpeg_claiming(tmp_path / "huge.jpg", 30000, 30000)
    calls = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda *a: calls.append(1) or real(*a))
    img, why = read_image(huge)
    assert img is None and "30000x30000" in why and "MAX_IMAGE_PIXELS" in why and not calls
    ok = _jpeg_claiming(tmp_path / "ok.jpg", 64, 36)  # the same bytes, the true size: decoded
    img, why = read_image(ok)
    assert img is not None and img.shape == (36, 64, 3) and why is None and calls
    monkeypatch.setattr(vio, "MAX_IMAGE_PIXELS", 64 * 36 - 1)
    assert read_image(ok)[0] is None


def test_regression_out_folder_in_the_way_and_long_names_refused_up_front(tmp_path):
    """Regression (hostile retest s7, N6): a folder where an output file goes (with
    --force) and a name over 255 bytes failed only at the first frame's write, the
    latter with OSError's words that did not name --out."""
    from vpaccel.io import check_out

    (tmp_path / "o" / "good.png").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "good.png"), _img())
    src = expand_sources([str(tmp_path / "good.png")])
    with pytest.raises(ValueError, match="`--out`: .*good.png' is a folder"):
        FrameWriter.plan(tmp_path / "o", force=True, sources=src)
    for out in (tmp_path / ("x" * 300 + ".png"), tmp_path / ("y" * 300) / "a.mp4", tmp_path / ("z" * 300)):
        with pytest.raises(ValueError, match=r"`--out`: the name .* bytes long, over the \d+"):
            FrameWriter.plan(out, sources=src)
    with pytest.raises(ValueError, match="bytes long"):
        check_out(tmp_path / ("w" * 256), [])
    assert check_out(tmp_path / ("v" * 200 + ".png"), []).name.startswith("v")  # long but allowed


def test_regression_second_frame_into_one_image_is_an_error(tmp_path):
    """Regression (hostile retest s7): a second frame written to a single-image --out was
    dropped without a word. For one image source it is an error; planned with
    ``single_image=True`` (demo's preview) the first frame is kept, as documented."""
    cv2.imwrite(str(tmp_path / "in.png"), _img())
    w = FrameWriter.plan(tmp_path / "o.png", sources=expand_sources([str(tmp_path / "in.png")]))
    w.write("a", _img(1), name="a")
    with pytest.raises(ValueError, match="one image and holds a frame already"):
        w.write("a", _img(2), name="b")
    assert w.close() == [str(tmp_path / "o.png")]
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "o.png")), _img(1))
    w = FrameWriter.plan(tmp_path / "p.png", single_image=True)
    for i in range(3):
        w.write("a", _img(i), name=f"a:{i}")
    assert w.close() == [str(tmp_path / "p.png")]
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "p.png")), _img(0))


# ----------------------------------------------------------------------------- stderr of other threads


def test_regression_other_threads_stderr_is_neither_damage_nor_lost(tmp_path, capfd):
    """Regression (hostile s8 D2): the decoder tap redirects fd 2, one per process, around
    each decode; another thread's stderr output in that window (a log line, vpaccel's own
    SlowFrameWarning) became a clean frame's "damage" and never reached the terminal. Only
    decoder lines are a complaint now; every other line is written on to the real stderr."""
    import sys
    import threading
    import warnings

    from vpaccel.detector import SlowFrameWarning

    good = tmp_path / "good.png"
    cv2.imwrite(str(good), _img(2, 120, 160))
    cv2.imwrite(str(tmp_path / "a.jpg"), _img(3, 240, 320), [cv2.IMWRITE_JPEG_QUALITY, 90])
    data = (tmp_path / "a.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: int(len(data) * 0.7)])
    slow = warnings.formatwarning(SlowFrameWarning("preset 'thesis' works on 1920x1084 pixels"),
                                  SlowFrameWarning, "x.py", 1)
    stop, sent = threading.Event(), []

    def log():
        k = 0
        while not stop.is_set() or k < 30:
            line = f"app: battery {k}%\n"
            if k % 3 == 0:
                os.write(2, line.encode())
            elif k % 3 == 1:
                sys.__stderr__.write(line)
                sys.__stderr__.flush()
            else:
                line = slow
                os.write(2, line.encode())
            sent.append(line)
            k += 1
            time.sleep(0.0005)

    t = threading.Thread(target=log)
    t.start()
    try:
        clean = [read_image(good)[1] for _ in range(60)]
        cut = [read_image(tmp_path / "cut.jpg")[1] for _ in range(5)]
        frames = [f.damaged for f in iter_frames([str(good)] * 20)]
    finally:
        stop.set()
        t.join()
    assert clean == [None] * 60 and frames == [None] * 20
    assert all(why is not None and "app:" not in why and "Warning" not in why for why in cut)
    err = capfd.readouterr().err
    # each one, whole (a line written during a decode comes out when the decode ends, so a
    # line written just after it may come first)
    assert sorted(ln + "\n" for ln in err.splitlines() if ln.startswith("app:")) == \
        sorted(ln for ln in sent if ln.startswith("app:"))
    assert err.count(slow) == sent.count(slow)


def test_regression_nested_tap_in_one_thread_keeps_both_captures():
    """Regression (hostile s8 D2): a tapped call made inside another call of the same tap
    (one thread) truncated the outer capture; each now gets its own."""
    from vpaccel.io import _StderrTap

    tap = _StderrTap()
    try:
        def inner():
            os.write(2, b"libpng warning: inner\n")
            return tap.call(os.write, 2, b"libpng warning: nested\n")[1]

        nested, outer = tap.call(inner)
    finally:
        tap.close()
    assert nested == "libpng warning: nested" and outer == "libpng warning: inner"


def _with_thumbnail(jpeg: bytes, thumb: bytes) -> bytes:
    """``jpeg`` with an APP1 (EXIF-like) segment after SOI that holds ``thumb``, a whole JPEG."""
    body = b"Exif\x00\x00" + thumb
    return jpeg[:2] + b"\xff\xe1" + (len(body) + 2).to_bytes(2, "big") + body + jpeg[2:]


def test_regression_jpeg_with_bytes_after_its_end_is_complete(tmp_path):
    """Regression (hostile s8 D9): a complete JPEG with bytes after its end-of-image marker
    was called truncated and skipped (only phone trailers were let pass). The file is now
    complete when an EOI follows the main image's scan; an EXIF thumbnail's EOI, inside
    APP1 before that scan, still does not make a cut file complete."""
    data = cv2.imencode(".jpg", _img(3, 120, 160))[1].tobytes()
    thumb = cv2.imencode(".jpg", _img(4, 16, 16))[1].tobytes()
    for k, trailer in enumerate((b"\x00\x01 trailer written by some camera tool" * 4, b"\xff\xd8junk", bytes(3000))):
        p = tmp_path / f"t{k}.jpg"
        p.write_bytes(_with_thumbnail(data, thumb) + trailer)
        img, why = read_image(p)
        assert why is None and img.shape == (120, 160, 3), k
    for keep in (0.3, 0.8, -2):
        cut = _with_thumbnail(data, thumb)
        p = tmp_path / f"cut{keep}.jpg"
        p.write_bytes(cut[: int(len(cut) * keep)] if keep > 0 else cut[:keep])
        assert "end-of-image" in (read_image(p)[1] or ""), keep


# ----------------------------------------------------------------------------- headers of other formats


def _encodings(shape):
    """``(label, bytes)`` of one image of ``shape`` (H, W) in every format vpaccel reads
    whose header declares its size (WebP lossy without and with alpha, lossless)."""
    g = np.random.default_rng(shape[0]).integers(0, 256, shape, dtype=np.uint8)
    c, a = np.dstack([g, g[::-1], 255 - g]), np.dstack([g, g, g, g[::-1]])
    cases = [(".tif", c, []), (".tif", g, [cv2.IMWRITE_TIFF_COMPRESSION, 1]), (".webp", c, [cv2.IMWRITE_WEBP_QUALITY, 90]),
             (".webp", a, [cv2.IMWRITE_WEBP_QUALITY, 90]), (".webp", c, [cv2.IMWRITE_WEBP_QUALITY, 101]),
             (".bmp", c, []), (".bmp", g, []), (".ppm", c, []), (".pgm", g, []), (".pbm", g, []),
             (".pgm", g.astype(np.uint16) * 200, [])]
    return [(f"{ext}{img.shape}{p}", cv2.imencode(ext, img, p)[1].tobytes()) for ext, img, p in cases]


def test_regression_declared_size_reads_tiff_webp_bmp_and_pnm(tmp_path):
    """Regression (hostile s8 D8): only PNG and JPEG headers were read, so MAX_IMAGE_PIXELS
    did not hold for TIFF, WebP, BMP or PNM. Each is read now, against OpenCV's encoder."""
    from vpaccel.io import declared_size

    for shape in ((36, 64), (7, 9), (1, 1000), (333, 17)):
        for label, data in _encodings(shape):
            assert declared_size(data) == (shape[1], shape[0]), label
    assert declared_size(b"P3\n# a comment\n 7\t5 255\n0 0 0") == (7, 5)
    assert declared_size(b"P6\n12") is None and declared_size(b"II*\x00\x08") is None


def _tiff_claiming(w, h, order="little", kind=3):
    size = {3: 2, 4: 4}[kind]
    u = lambda v, n: v.to_bytes(n, order)  # noqa: E731
    entry = lambda tag, v: u(tag, 2) + u(kind, 2) + u(1, 4) + u(v, size) + bytes(4 - size)  # noqa: E731
    return (b"II*\x00" if order == "little" else b"MM\x00*") + u(8, 4) + u(2, 2) + entry(256, w) + entry(257, h) + bytes(4)


def _huge_headers():
    riff = lambda chunk, body: b"RIFF" + (4 + 8 + len(body)).to_bytes(4, "little") + b"WEBP" + chunk + \
        len(body).to_bytes(4, "little") + body  # noqa: E731
    vp8x = b"\x00" * 4 + (20000 - 1).to_bytes(3, "little") + (30000 - 1).to_bytes(3, "little")
    bmp = (b"BM" + (54 + 64).to_bytes(4, "little") + bytes(4) + (54).to_bytes(4, "little") + (40).to_bytes(4, "little")
           + (20000).to_bytes(4, "little") + (-20000).to_bytes(4, "little", signed=True) + (1).to_bytes(2, "little")
           + (24).to_bytes(2, "little") + bytes(24) + bytes(64))
    return {"tiff-le-short": _tiff_claiming(17000, 17000), "tiff-be-short": _tiff_claiming(17000, 17000, "big"),
            "tiff-le-long": _tiff_claiming(70000, 9000, kind=4), "tiff-be-long": _tiff_claiming(70000, 9000, "big", 4),
            "webp-vp8x": riff(b"VP8X", vp8x), "bmp-top-down": bmp, "ppm": b"P6\n# big\n20000 20000\n255\n" + bytes(64),
            "pgm": b"P5 17000 17000 65535\n" + bytes(64)}


def test_regression_huge_headers_of_other_formats_are_not_decoded(tmp_path, monkeypatch):
    """Regression (hostile s8 D8): a 763 kB TIFF decoded to 17000x17000 pixels (1.6 GB)
    although MAX_IMAGE_PIXELS is 2**28. TIFF, WebP, BMP and PNM headers over the limit are
    now refused before cv2.imdecode is called."""
    import vpaccel.io as vio

    calls = []
    monkeypatch.setattr(cv2, "imdecode", lambda *a: calls.append(1))
    for label, data in _huge_headers().items():
        p = tmp_path / f"{label}.bin"
        p.write_bytes(data)
        img, why = read_image(p)
        assert img is None and "MAX_IMAGE_PIXELS" in (why or "") and not calls, (label, why)
    monkeypatch.setattr(vio, "MAX_IMAGE_PIXELS", 36 * 64 - 1)  # VP8 and VP8L stop at 16383x16383, under 2**28
    for label, data in _encodings((36, 64)):
        (tmp_path / "x").write_bytes(data)
        assert "MAX_IMAGE_PIXELS" in (read_image(tmp_path / "x")[1] or "") and not calls, label


@pytest.mark.parametrize("keep", [0.5, 0.9, 0.99, -1])
@pytest.mark.parametrize("decoder", ["opencv", "silent"])
def test_regression_files_shorter_than_their_header_are_damaged(tmp_path, monkeypatch, keep, decoder):
    """Regression (hostile s8 D1): a damaged WebP decoded without a word from libwebp and
    was read as a clean frame, and BMP, PNM and TIFF decoders may be as silent (``silent``:
    a decoder that fills in what is missing and says nothing). A file shorter than its
    header declares (RIFF size, pixel rows, samples, strips) is named cut, whatever the
    decoder says."""
    if decoder == "silent":
        monkeypatch.setattr(cv2, "imdecode", lambda *a: np.zeros((120, 160, 3), np.uint8))
    for label, data in _encodings((120, 160)):
        p = tmp_path / "cut"
        p.write_bytes(data[: int(len(data) * keep)] if keep > 0 else data[:keep])
        img, why = read_image(p)
        assert why is not None, label
        assert "its header declares (truncated file)" in why or (img is None and "not decodable" in why), (label, why)


# ----------------------------------------------------------------------------- FIFOs


def _within(seconds, fn, unblock):
    """``fn()`` in a thread; fails (after ``unblock()`` frees the thread) if it takes longer."""
    import threading

    box = {}
    t = threading.Thread(target=lambda: box.update(result=fn()), daemon=True)
    t.start()
    t.join(seconds)
    if t.is_alive():
        unblock()
        t.join(10)
        pytest.fail(f"still blocked after {seconds} s")
    return box["result"]


def _unblock_fifo(path):
    """Open the FIFO ``path`` for writing and close it, so that a reader blocked on it goes on."""
    def unblock():
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass
    return unblock


def test_regression_fifo_video_source_is_refused_not_a_hang(tmp_path):
    """Regression (hostile s8 D3): a FIFO named like a video, in a source folder or given
    directly, blocked ``detect``/``track`` for ever in FFmpeg's open (Ctrl-C and SIGTERM
    did not stop it). A video source that is not a regular file is now named and skipped,
    as an image already was; a camera device path is still opened as a camera."""
    cv2.imwrite(str(tmp_path / "good.png"), _img())
    fifo = tmp_path / "cam.mp4"
    os.mkfifo(fifo)
    sources = expand_sources([str(tmp_path)])
    assert [s.kind for s in sources] == ["video", "image"]
    frames = _within(20, lambda: list(iter_frames(sources)), _unblock_fifo(fifo))
    assert "not a regular file" in frames[0].damaged and frames[0].image is None and frames[1].ok
    direct = expand_sources([str(fifo)])
    assert _within(20, lambda: frame_count(direct[0]), _unblock_fifo(fifo)) is None
    assert "not a regular file" in _within(20, lambda: next(iter_frames(direct)).damaged, _unblock_fifo(fifo))
    dev = expand_sources(["/dev/null"])  # a device path is a camera (as /dev/video0): not refused as a file
    assert dev[0].kind == "camera"
    assert "not a regular file" not in next(iter_frames(dev)).damaged


def test_regression_out_fifo_is_refused_even_with_force(tmp_path):
    """Regression (hostile s8 D4): ``--out`` naming an existing FIFO with ``--force`` blocked
    in the open (a SIGTERM did not stop it). ``check_out`` refuses a FIFO, socket or device
    whatever ``force`` says, naming ``--out``."""
    from vpaccel.io import check_out

    cv2.imwrite(str(tmp_path / "in.png"), _img())
    for name in ("out.png", "out.mp4"):
        os.mkfifo(tmp_path / name)
        for force in (False, True):
            with pytest.raises(ValueError, match=r"`--out`.*not a regular file"):
                FrameWriter.plan(tmp_path / name, force=force, sources=expand_sources([str(tmp_path / "in.png")]))
    (tmp_path / "dir").mkdir()
    os.mkfifo(tmp_path / "dir" / "in.png")  # a folder's target
    with pytest.raises(ValueError, match=r"`--out`.*not a regular file"):
        FrameWriter.plan(tmp_path / "dir", force=True, sources=expand_sources([str(tmp_path / "in.png")]))
    with pytest.raises(ValueError, match=r"`--track-out`.*not a regular file"):
        check_out(tmp_path / "out.png", force=True, option="--track-out")


def test_regression_out_dash_and_an_input_given_twice_are_refused(tmp_path):
    """Regression (hostile s8 D12): ``--out -`` made a folder named ``-`` (for a source,
    ``-`` is stdin), and an input given twice into an ``--out`` folder wrote its one output
    twice. Both are refused up front, naming ``--out``; a folder named ``-`` is ``./-``."""
    from vpaccel.io import check_out

    cv2.imwrite(str(tmp_path / "good.png"), _img())
    with pytest.raises(ValueError, match=r"`--out` '-' is not an output"):
        check_out("-")
    twice = expand_sources([str(tmp_path / "good.png"), str(tmp_path / "." / "good.png")])
    with pytest.raises(ValueError, match=r"`--out` folder .* given twice"):
        FrameWriter.plan(tmp_path / "out", sources=twice)
    assert FrameWriter.plan(tmp_path / "out.mp4", sources=twice).mode == "video"  # one video takes both
    assert FrameWriter.plan(str(tmp_path / "-"), sources=twice[:1]).mode == "folder"


def test_regression_a_write_that_lands_after_the_capture_was_read_is_passed_on(capfd):
    """Regression (hostile s8 D2): a write another thread began while fd 2 still pointed
    into the capture can end after the capture was read; the next call's truncation lost
    it. What came in late is passed on to stderr, at the next call or at close."""
    from vpaccel.io import _StderrTap

    tap = _StderrTap()
    try:
        tap.call(os.write, 2, b"app: during\n")
        os.write(tap._file.fileno(), b"app: late one\n")  # as the late write lands
        tap.call(len, b"")
        os.write(tap._file.fileno(), b"app: late two\n")
    finally:
        tap.close()
    err = capfd.readouterr().err
    assert err.count("app: during\n") == 1 and "app: late one\n" in err and "app: late two\n" in err

"""Regression tests for the third hostile review's defects (session 9, 2026-12-22; the
tester's report in the README, reliability section): each test names its defect and
failed before the fix."""

from __future__ import annotations

import dataclasses
import math
import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path
import warnings

import cv2
import numpy as np
import pytest

import vpaccel
from vpaccel import io as vio
from vpaccel.camera import Camera, Pose
from vpaccel.sim import Corridor, render_frame
from vpaccel.stages import PRESETS


def _in_child(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter with 3 GiB of address space: a defect that eats
    memory ends in a MemoryError there, not in the machine's OOM killer."""
    head = "import resource\nresource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
    return subprocess.run([sys.executable, "-c", head + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": os.getcwd()})


# ----------------------------------------------------------------------------- a sequence that holds itself


def test_a_self_nesting_sequence_is_refused_by_name_without_numpy_walking_it():
    """A camera (or any array argument) that is a sequence holding itself: numpy's shape
    discovery took all the memory there was (the OOM killer ended the process); now a
    TypeError naming the argument, before numpy sees it."""
    run = _in_child("""
        import numpy as np, vpaccel
        from vpaccel.camera import camera_matrix
        from vpaccel._checks import real_array
        class Deep:
            def __len__(self): return 1
            def __getitem__(self, i):
                if i: raise IndexError(i)
                return self
        for f in (lambda: camera_matrix(Deep()), lambda: real_array(Deep(), "x"),
                  lambda: real_array(Deep(), "lines", shape=((None, 3),)),
                  lambda: vpaccel.detect(np.zeros((48, 64), np.uint8), camera=Deep())):
            try:
                f()
                print("accepted")
            except TypeError as e:
                print("TypeError", e)
    """)
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.split("\n")[:4]
    cam = "TypeError `camera` must be a Camera, a 3x3 K, (f, cx, cy) or (fx, fy, cx, cy) of real numbers; "
    for line, start in zip(lines, [cam, "TypeError `x` must be an array of real numbers; ",
                                   "TypeError `lines` must be a (N, 3) array of real numbers; ", cam]):
        assert line.startswith(start) and "nested more than" in line, line


def test_nested_lists_of_the_usual_depths_still_pass():
    from vpaccel._checks import nesting_depth, real_array

    assert nesting_depth([[1, 2, 3], [4, 5, 6]]) == 2 and nesting_depth([]) == 1 and nesting_depth(3.0) == 0
    assert real_array([[1, 2, 3]], "x", shape=((None, 3),)).shape == (1, 3)
    assert vpaccel.camera.camera_matrix([[500, 0, 10], [0, 500, 10], [0, 0, 1]])[0, 0] == 500.0


# ----------------------------------------------------------------------------- headers over MAX_IMAGE_PIXELS

_W = _H = 18000  # 324 Mpx: over vpaccel's 2**28, under OpenCV's default 2**30


def _hostile_files() -> dict:
    small = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    app = b"".join(b"\xff\xef" + struct.pack(">H", 65535) + bytes(65533) for _ in range(17))  # 1.1 MB of APP15
    jpg = small[:2] + app + small[2:]
    i = jpg.find(b"\xff\xc0")
    jpg = jpg[:i + 5] + struct.pack(">HH", _H, _W) + jpg[i + 9:]
    gif = b"GIF89a" + struct.pack("<HH", 16, 16) + b"\x80\x00\x00" + bytes(3) + b"\xff" * 3
    gif += b"," + struct.pack("<HHHH", 0, 0, _W, _H) + b"\x00\x02\x02\x44\x01\x00;"  # an image beyond the screen
    return {"app_segments.jpg": jpg, "huge.gif": gif,
            "huge.ras": struct.pack(">8I", 0x59A66A95, _W, _H, 8, 10, 1, 0, 0) + bytes(10),
            "huge.pfm": b"Pf\n%d %d\n-1.0\n" % (_W, _H) + bytes(16),
            "huge.pam": b"P7\nWIDTH %d\nHEIGHT %d\nDEPTH 3\nMAXVAL 255\nTUPLTYPE RGB\nENDHDR\n" % (_W, _H) + bytes(9)}


@pytest.mark.parametrize("name", sorted(_hostile_files()))
def test_headers_over_the_limit_are_named_before_decoding(tmp_path, name):
    """A JPEG whose frame header comes after 1 MiB of other segments, and GIF, Sun
    raster, PFM and PAM headers, that declare 18000x18000 pixels: decoded before (up to
    1.3 GB of memory), now named damaged without a decode."""
    raw = _hostile_files()[name]
    assert vio.declared_size(raw) == (_W, _H)
    p = tmp_path / name
    p.write_bytes(raw)
    img, damaged = vio.read_image(p)
    assert img is None and "over vpaccel's limit" in damaged


@pytest.mark.parametrize("ext", [".pfm", ".pam", ".ras", ".gif"])
def test_the_newly_read_headers_of_clean_files_pass(tmp_path, ext):
    img = np.random.default_rng(3).integers(0, 255, (37, 53, 3)).astype(np.uint8)
    p = str(tmp_path / f"clean{ext}")
    assert cv2.imwrite(p, img.astype(np.float32) / 255 if ext == ".pfm" else img)
    raw = Path(p).read_bytes()
    assert vio.declared_size(raw) == (53, 37)
    got, damaged = vio.read_image(p)
    assert damaged is None and got.shape == (37, 53, 3)
    if ext == ".pfm":  # its header gives the file's length: a cut one is named so
        cut = tmp_path / "cut.pfm"
        cut.write_bytes(raw[:len(raw) // 2])
        assert "truncated file" in vio.read_image(cut)[1]


def _huge_jpeg2000() -> bytes:
    b = cv2.imencode(".jp2", np.full((64, 64, 3), 128, np.uint8))[1].tobytes()
    i = b.find(b"\xff\x51")  # SIZ: Xsiz, Ysiz at +6, the tile size at +22
    b = b[:i + 6] + struct.pack(">II", 16000, 16000) + b[i + 14:]
    b = b[:i + 22] + struct.pack(">II", 16000, 16000) + b[i + 30:]
    j = b.find(b"ihdr")
    return b[:j + 4] + struct.pack(">II", 16000, 16000) + b[j + 12:]


def test_more_hostile_headers_of_the_second_retest(tmp_path):
    """A JPEG with one stray byte between two segments (libjpeg skips it, with a warning)
    hid its frame header; a JPEG 2000 of 16000x16000, under 2**28 pixels, took 3.8 GB (its
    decoder holds ~15 bytes a pixel); Radiance HDR and AVIF headers were not read."""
    jpg = cv2.imencode(".jpg", np.full((64, 64, 3), 128, np.uint8))[1].tobytes()
    k = jpg.find(b"\xff\xc0")
    jpg = jpg[:k + 5] + struct.pack(">HH", 20000, 20000) + jpg[k + 9:]
    k = jpg.find(b"\xff\xdb")
    hdr = cv2.imencode(".hdr", np.ones((8, 8, 3), np.float32))[1].tobytes().replace(b"-Y 8 +X 8", b"-Y 9000 +X 40000")
    avif = cv2.imencode(".avif", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
    k2 = avif.find(b"ispe")
    avif = avif[:k2 + 8] + struct.pack(">II", 40000, 9000) + avif[k2 + 16:]
    cases = {"junk.jpg": (jpg[:k] + b"\x00" + jpg[k:], (20000, 20000)), "big.jp2": (_huge_jpeg2000(), (16000, 16000)),
             "big.hdr": (hdr, (40000, 9000)), "big.avif": (avif, (40000, 9000))}
    for name, (raw, size) in cases.items():
        assert vio.declared_size(raw) == size, name
        p = tmp_path / name
        p.write_bytes(raw)
        img, damaged = vio.read_image(p)
        assert img is None and "over vpaccel's limit" in damaged, (name, damaged)
    assert "/ 5 for JPEG 2000" in vio.read_image(tmp_path / "big.jp2")[1]


@pytest.mark.parametrize("ext", [".jp2", ".hdr", ".avif"])
def test_clean_jpeg2000_hdr_and_avif_pass(tmp_path, ext):
    img = np.random.default_rng(5).integers(0, 255, (37, 53, 3)).astype(np.uint8)
    raw = cv2.imencode(ext, img.astype(np.float32) / 255 if ext == ".hdr" else img)[1].tobytes()
    assert vio.declared_size(raw) == (53, 37)
    (tmp_path / f"c{ext}").write_bytes(raw)
    got, damaged = vio.read_image(tmp_path / f"c{ext}")
    assert damaged is None and got.shape == (37, 53, 3)


# ----------------------------------------------------------------------------- preset values the kernels wrap


@pytest.fixture(scope="module")
def frame():
    cam = Camera.ardrone2(160, 90)
    return render_frame(Corridor(seed=4), cam, Pose(x=2.0, y=0.1, z=1.2, yaw=0.05), device="cpu", supersample=1).image


def test_a_peak_threshold_beyond_int32_is_refused_by_name(frame):
    """``peak_threshold=2**31`` wrapped in the Warp kernels' int32 (lines found) while the
    twins found none; now refused when the preset is made, and by ``hough_peaks``."""
    with pytest.raises(ValueError, match="`peak_threshold` must be in \\[1, 2147483647\\]"):
        dataclasses.replace(PRESETS["default"], peak_threshold=2**31)
    top = dataclasses.replace(PRESETS["default"], peak_threshold=2**31 - 1)
    got = [vpaccel.detect(frame, preset=top, backend=b, device="cpu") for b in ("reference", "warp")]
    assert [len(d.lines) for d in got] == [0, 0]
    with pytest.raises(ValueError, match="`threshold`"):
        vpaccel.hough.hough_peaks(np.zeros((5, 5), np.int32), threshold=2**31, device="cpu")


@pytest.mark.parametrize("field, value", [("seg_max_gap", 1e12), ("seg_max_gap", 1e19), ("seg_min_length", 1e15),
                                          ("seg_min_length", 1e39)])
def test_huge_segment_gaps_and_lengths_give_one_answer(frame, field, value):
    """A gap or a least length beyond any line's bins: before, the twins raised a bare
    OverflowError and the Warp kernels wrapped (59 lines with a least length of 1e39);
    now both take them as no limit / no segment, the same answer."""
    p = dataclasses.replace(PRESETS["default"], **{field: value})
    ref, warp = (vpaccel.detect(frame, preset=p, backend=b, device="cpu") for b in ("reference", "warp"))
    assert np.array_equal(ref.lines, warp.lines)
    assert (ref.vp is None) == (warp.vp is None) and (ref.vp is None or np.allclose(ref.vp, warp.vp, rtol=0, atol=1e-9))
    base = vpaccel.detect(frame, backend="reference", device="cpu")
    if field == "seg_min_length":
        assert len(ref.lines) == 0
    else:
        assert len(ref.lines) >= len(base.lines) > 0


def test_values_beyond_float32_are_refused_by_name_not_by_a_cast_warning():
    """``edge_threshold=1e300`` or a polar ``rho=1e300`` made numpy warn "overflow encountered
    in cast" inside vpaccel (an error under ``-W error``); now refused by name."""
    import vpaccel.hough
    import vpaccel.imgproc
    import vpaccel.reference.imgproc

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="`edge_threshold` must be <= 3.40"):
            dataclasses.replace(PRESETS["default"], edge_threshold=1e300)
        with pytest.raises(ValueError, match=r"`rho` must be in \[0.001, 1e\+06\]"):
            dataclasses.replace(PRESETS["thesis"], rho=1e300)
        with pytest.raises(ValueError, match=r"`rho` must be <= 1000000.0; got 1e\+300"):
            vpaccel.hough.polar_geometry((10, 10), rho=1e300)
        for nms in (vpaccel.imgproc.nms_edges, vpaccel.reference.imgproc.nms_edges):
            with pytest.raises(ValueError, match="`threshold` must be in"):
                nms(np.zeros((4, 4), np.float32), np.zeros((4, 4), np.float32), threshold=1e300)


def test_a_segment_distance_over_its_limit_is_refused_by_name():
    """``seg_distance=1e4`` took 27 s and 12.9 GB in the twins (their band index pads the
    frame by the distance); 1e5 a MemoryError. Now refused, naming the field."""
    from vpaccel.reference import segments as twins
    from vpaccel.segments import line_segments

    with pytest.raises(ValueError, match="`seg_distance` must be <= 100"):
        dataclasses.replace(PRESETS["default"], seg_distance=1e4)
    for f in (line_segments, twins.line_segments):
        with pytest.raises(ValueError, match="`distance` must be <= 100"):
            f(np.array([[0.0, 1.0, -5.0]]), np.zeros((0, 2), np.int32), (10, 10), distance=1e4)
    assert dataclasses.replace(PRESETS["default"], seg_distance=100.0).seg_distance == 100.0


# ----------------------------------------------------------------------------- cameras, the command line, io


def test_a_camera_with_lens_distortion_is_not_dropped_without_a_word(frame):
    """``camera=Camera(..., k1=-0.3)``: the distortion was dropped silently (the same answer
    for k1 = 0, -0.3, +0.5); now a LensDistortionWarning says that K alone is used."""
    from vpaccel.detector import LensDistortionWarning

    h, w = frame.shape[:2]
    bent = Camera(w, h, 150.0, 150.0, w / 2, h / 2, k1=-0.3)
    with pytest.warns(LensDistortionWarning, match="k1=-0.3, k2=0.*undistort"):
        vpaccel.detect(frame, camera=bent)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vpaccel.detect(frame, camera=dataclasses.replace(bent, k1=0.0))  # no distortion: no word


def test_a_camera_index_beyond_a_c_int_is_a_usage_error():
    """``vpaccel detect 2147483648`` passed OpenCV's four-line overload error on as the
    frame's damage (exit 1); now a one-line usage error naming the source (exit 2)."""
    with pytest.raises(ValueError, match=r"camera index must be in \[0, 2147483647\]; got 2147483648"):
        vio.expand_sources(["2147483648"])
    with pytest.raises(ValueError, match="got -1"):
        vio.expand_sources([-1])
    assert vio.expand_sources(["7"])[0].target == 7
    with pytest.raises(ValueError, match="does not exist"):
        vio.expand_sources(["\u00b2"])  # (a digit to str.isdigit, not to int())


def test_a_closed_stdout_does_not_end_the_run_in_an_internal_error(tmp_path):
    """``vpaccel detect IMG >&-`` (a service without stdout) ended with "AttributeError:
    'NoneType' object has no attribute 'flush'", exit 1, after the work; now the output
    that has nowhere to go is dropped and the run ends as it would (exit 0)."""
    img = tmp_path / "f.png"
    cv2.imwrite(str(img), np.zeros((40, 60, 3), np.uint8))
    code = "import sys; sys.stdout = None; from vpaccel.cli import main; sys.exit(main(['detect', sys.argv[1]]))"
    run = subprocess.run([sys.executable, "-c", code, str(img)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert run.returncode == 0 and "Error" not in run.stderr, run.stderr


def test_declared_size_names_its_argument():
    for bad in ("abc", 1.5, None, np.zeros(4, np.float32)):
        with pytest.raises(TypeError, match="`data` must be the bytes of an image file"):
            vio.declared_size(bad)
    assert vio.declared_size(bytearray(cv2.imencode(".png", np.zeros((3, 5), np.uint8))[1].tobytes())) == (5, 3)


# ----------------------------------------------------------------------------- resize


@pytest.mark.parametrize("ssize", [10, 26, 100])
def test_resize_equals_opencv_at_every_size_where_d_times_scale_is_whole(ssize):
    """INTER_AREA enlarging 100 -> 104 or 130 px differed from OpenCV in whole rows and
    columns (up to 249 grey levels; then the backends' lines and VPs differed under a
    preset with r > 1): the table took ``ssize / dsize`` for OpenCV's ``1. / (dsize /
    ssize)``, which differ in the last bit where ``d * scale`` is a whole number. Every
    size from a fifth to 2.5 times, both axes, both interpolations, uint8, to the
    precision that ``resize`` promises (float32 images are not promised OpenCV's bits)."""
    from vpaccel.imgproc import resize

    rng = np.random.default_rng(ssize)
    x = rng.integers(0, 256, (3, ssize), dtype=np.uint8)
    for img in (x,):
        for dsize in range(max(1, ssize // 5), int(2.5 * ssize) + 1):
            for how, flag in (("area", cv2.INTER_AREA), ("linear", cv2.INTER_LINEAR)):
                for src, size in ((img, (dsize, 3)), (np.ascontiguousarray(img.T), (3, dsize))):
                    want = cv2.resize(src, size, interpolation=flag)
                    got = np.asarray(resize(src, size, interpolation=how, device="cpu"))
                    msg = f"{src.shape} -> {size} {how} {src.dtype}"
                    if how == "area" and dsize < ssize:  # shrinking: float32 sums, within one level
                        assert np.abs(got.astype(int) - want).max() <= 1, msg
                    else:  # uint8 linear, enlarging area: OpenCV's Q11 fixed point, bit for bit
                        np.testing.assert_array_equal(got, want, err_msg=msg)


def test_the_command_gives_opencv_vpaccels_pixel_limit_before_it_imports_cv2(tmp_path):
    """OpenCV reads ``OPENCV_IO_MAX_IMAGE_PIXELS`` when cv2 is imported: the command sets it
    (to vpaccel.io.MAX_IMAGE_PIXELS) first, so that a header that vpaccel cannot read (here:
    every header, by a stub) still meets that limit in OpenCV's decoders."""
    jpg = cv2.imencode(".jpg", np.full((64, 64, 3), 128, np.uint8))[1].tobytes()
    k = jpg.find(b"\xff\xc0")
    p = tmp_path / "huge.jpg"
    p.write_bytes(jpg[:k + 5] + struct.pack(">HH", 20000, 20000) + jpg[k + 9:])  # 400 Mpx < OpenCV's 2**30
    run = _in_child(f"""
        import os, sys
        from vpaccel import cli
        cli.main(["info"])  # (the first command of the process: cv2 not imported yet)
        from vpaccel import io as vio
        vio._declared = lambda raw: None  # as for a format whose header vpaccel does not read
        assert os.environ["OPENCV_IO_MAX_IMAGE_PIXELS"] == str(vio.MAX_IMAGE_PIXELS)
        print(vio.read_image({str(p)!r}))
    """)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "(None, \"not decodable as an image (its header declares a size above OpenCV's limit" in run.stdout


@pytest.mark.parametrize("kind", [8, 9, 16])
def test_tiff_sizes_of_other_integer_types_are_read(kind):
    """ImageWidth/ImageLength typed SSHORT, SLONG or LONG8, which libtiff reads: the header
    check read only SHORT and LONG, so a 20000x20000 deflate TIFF of 389 kB was decoded."""
    side = 30000 if kind == 8 else 20000  # (SSHORT: at most 32767)
    ents = [(256, kind, side), (257, kind, side), (258, 3, 8), (262, 3, 1), (273, 4, 0), (277, 3, 1), (279, 4, 10)]
    n = len(ents)
    out, after = b"", 8 + 2 + 12 * n + 4  # LONG8 values (8 bytes) are stored past the IFD
    extra = b""
    for tag, k, v in ents:
        if k == 16:
            out += struct.pack("<HHII", tag, k, 1, after + len(extra))
            extra += struct.pack("<Q", v)
        else:
            out += struct.pack({3: "<HHIHxx", 4: "<HHII", 8: "<HHIhxx", 9: "<HHIi"}[k], tag, k, 1, v)
    raw = b"II*\x00" + struct.pack("<IH", 8, n) + out + struct.pack("<I", 0) + extra + bytes(10)
    assert vio.declared_size(raw) == (side, side)


# ----------------------------------------------------------------------------- the third retest (G2, G3)


def _bmp36(w: int, h: int) -> bytes:
    pal, data = bytes([0, 0, 200, 0]) * 256, b"\x00\x01"  # RLE8: "end of bitmap" at once
    head = struct.pack("<IiiHHIIiiI", 36, w, h, 1, 8, 1, len(data), 2835, 2835, 256)
    off = 14 + 36 + len(pal)
    return b"BM" + struct.pack("<IHHI", off + len(data), 0, 0, off) + head + pal + data


def _hdr(w: int, h: int, sep: str = " ", sign: str = "", pad: int = 0) -> bytes:
    return (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n" + b"# pad\n" * pad + b"\n"
            + f"-Y{sep}{sign}{h}{sep}+X{sep}{sign}{w}\n".encode() + b"\x80" * 4 * w * h)


def _jp2_with_xml(side: int, pad: int) -> bytes:
    b = cv2.imencode(".jp2", np.full((64, 64, 3), 128, np.uint8))[1].tobytes()
    i = b.find(b"\xff\x51")
    b = b[:i + 6] + struct.pack(">II", side, side) + b[i + 14:]
    b = b[:i + 22] + struct.pack(">II", side, side) + b[i + 30:]
    j = b.find(b"ihdr")
    b = b[:j + 4] + struct.pack(">II", side, side) + b[j + 12:]
    k = b.find(b"jp2h") - 4  # a top-level XML box before the header box
    xml = b"<x>" + b" " * pad + b"</x>"
    return b[:k] + struct.pack(">I", 8 + len(xml)) + b"xml " + xml + b[k:]


def test_header_forms_that_opencv_reads_are_read_too():
    """A BMP info header of 36-39 bytes, a PNM comment over 4 kB, a Radiance size line with
    tabs or signs or after a header over 64 kB, a JPEG 2000 whose size comes after a 70 kB
    box: OpenCV decodes each, and declared_size gave None (a 1,076-byte BMP was decoded as a
    clean 17000x17000 frame at 1.7 GB)."""
    forms = {"bmp36": _bmp36(64, 48), "hdr tabs": _hdr(64, 48, "\t"), "hdr signs": _hdr(64, 48, " ", "+"),
             "hdr 72 kB": _hdr(64, 48, pad=12000), "pgm comment": b"P5\n#" + b"x" * 5000 + b"\n64 48\n255\n" + bytes(3072),
             "jp2 xml": _jp2_with_xml(64, 70000)}
    for name, raw in forms.items():
        assert cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR).shape == (48 if name != "jp2 xml" else 64,
                                                                                      64, 3), name
        assert vio.declared_size(raw) == ((64, 48) if name != "jp2 xml" else (64, 64)), name
    assert vio.declared_size(_bmp36(17000, 17000)) == (17000, 17000)
    assert vio.declared_size(_jp2_with_xml(9000, 70000)) == (9000, 9000)


def test_image_files_of_other_names_are_read_as_images(tmp_path):
    """``vpaccel detect x.jp2`` opened the file with FFmpeg as a video, past read_image's
    header check (a 244-byte 16000x16000 JPEG 2000 took 2.9 GB): every image suffix of
    OpenCV is an image, and a file of unknown suffix whose bytes are an image format's is
    one too; other files are still tried as videos."""
    for name, raw in (("a.jp2", _jp2_with_xml(64, 0)), ("b.dat", _bmp36(8, 8)), ("c.hdr", _hdr(4, 4)),
                      ("d.bin", b"RIFF\x00\x00\x00\x00AVI LIST")):
        (tmp_path / name).write_bytes(raw)
    kinds = {s.name: s.kind for s in vio.expand_sources([str(tmp_path / n) for n in ("a.jp2", "b.dat", "c.hdr", "d.bin")])}
    assert kinds == {"a.jp2": "image", "b.dat": "image", "c.hdr": "image", "d.bin": "video"}
    (tmp_path / "big.jp2").write_bytes(_jp2_with_xml(9000, 0))
    frames = list(vio.iter_frames(vio.expand_sources([str(tmp_path / "big.jp2")])))
    assert len(frames) == 1 and frames[0].image is None and "over vpaccel's limit" in frames[0].damaged


def test_a_complete_jpeg_with_stray_bytes_or_a_reserved_marker_is_not_called_cut(tmp_path):
    """Both are damaged, but they have their end-of-image marker: the reason was "truncated
    file" (the segment walk stopped early); now the decoder's (or "not decodable")."""
    jpg = cv2.imencode(".jpg", np.random.default_rng(2).integers(0, 255, (64, 64, 3)).astype(np.uint8))[1].tobytes()
    k = jpg.find(b"\xff\xdb")
    for name, raw in (("stray.jpg", jpg[:k] + b"\x00\x00" + jpg[k:]), ("reserved.jpg", jpg[:k] + b"\xff\x02\x00\x04ab" + jpg[k:])):
        (tmp_path / name).write_bytes(raw)
        damaged = vio.read_image(tmp_path / name)[1]
        assert damaged and "truncated" not in damaged, (name, damaged)
    (tmp_path / "cut.jpg").write_bytes(jpg[:len(jpg) // 2])
    assert "truncated file" in vio.read_image(tmp_path / "cut.jpg")[1]


# ----------------------------------------------------------------------------- the fourth retest (H1, H2)


@pytest.mark.parametrize("name", ["big.avi", "big.mp4", "big.mjpeg"])
def test_an_image_under_a_video_name_meets_the_pixel_limit(tmp_path, name):
    """A JPEG 2000 (or JPEG) named .avi or .mp4 went to FFmpeg, past read_image's header
    check: a 244-byte file declaring 9000x9000 was decoded (1.3 GB) and passed as a clean
    frame. A video file whose first bytes are an image's is checked the same way."""
    if name.endswith(".mjpeg"):
        jpg = cv2.imencode(".jpg", np.full((64, 64, 3), 128, np.uint8))[1].tobytes()
        k = jpg.find(b"\xff\xc0")
        raw = jpg[:k + 5] + struct.pack(">HH", 20000, 20000) + jpg[k + 9:]
    else:
        raw = _jp2_with_xml(9000, 0)
    (tmp_path / name).write_bytes(raw)
    src = vio.expand_sources([str(tmp_path / name)])
    assert src[0].kind == "video"
    frames = list(vio.iter_frames(src))
    assert len(frames) == 1 and frames[0].image is None and "over vpaccel's limit" in frames[0].damaged


def test_damage_in_a_stateful_intra_codec_lasts_to_the_end(tmp_path):
    """FFV1 calls every frame intra but carries its coder's state between key frames: after
    a slice CRC error every later frame decoded differently from the intact file, and all
    but the next one passed as clean. Now every frame after the error is named."""
    cam = Camera.ardrone2(160, 120)
    frames = [render_frame(Corridor(seed=s), cam, Pose(x=1.0 + s, z=1.2), device="cpu", supersample=1).image
              for s in range(8)]
    clean = tmp_path / "clean.mkv"
    w = cv2.VideoWriter(str(clean), cv2.VideoWriter_fourcc(*"FFV1"), 10, (160, 120))
    if not w.isOpened():
        pytest.skip("this OpenCV writes no FFV1")
    for f in frames:
        w.write(f)
    w.release()
    raw = bytearray(clean.read_bytes())
    at = int(len(raw) * 0.2)
    raw[at:at + 200] = bytes(200)
    bad = tmp_path / "bad.mkv"
    bad.write_bytes(bytes(raw))
    intact = [f.image for f in vio.iter_frames([str(clean)])]
    got = list(vio.iter_frames([str(bad)]))
    first = next(i for i, f in enumerate(got) if f.damaged)
    assert all(f.damaged for f in got[first:])
    changed = [i for i, f in enumerate(got) if f.image is not None and not np.array_equal(f.image, intact[i])]
    assert changed and all(got[i].damaged for i in changed)


def test_a_radiance_size_is_read_as_opencvs_sscanf_stores_it():
    """``-Y -4294950296 +X 17000``: vpaccel read a negative height (never over the limit),
    OpenCV's ``sscanf("%d")`` wraps it to 17000 and decoded 289 Mpx of floats."""
    hdr = _hdr(64, 48).replace(b"-Y 48 +X 64", b"-Y -4294967248 +X 64")
    assert cv2.imdecode(np.frombuffer(hdr, np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)
    assert vio.declared_size(hdr) == (64, 48)
    big = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X 17000\n" % (17000 - 2**32)
    assert vio.declared_size(big) == (17000, 17000)
    assert "over vpaccel's limit" in vio._over_limit(big)


@pytest.mark.parametrize("key, value", [("p0", 1e200), ("p0", 0), ("reinit", 1e200), ("sigma_angle", 1e200),
                                        ("tukey", 1e-300), ("huber", 1e300), ("iterations", 1e6),
                                        ("iterations", 2.5), ("lost_after", -1), ("gates", "x")])
def test_tracker_tuning_is_checked_when_the_tracker_is_made(key, value):
    """Each tuning value had only ``>= 0``: OverflowError, ZeroDivisionError or numpy warnings
    at the first step, ``iterations=1e6`` 20 s a frame (1e300: for ever)."""
    from vpaccel.track import VPTracker

    mode = "thesis" if key == "gates" else "default"
    with pytest.raises((ValueError, TypeError), match=f"`{key}`"):
        VPTracker((120, 160), mode=mode, **{key: value})
    VPTracker((120, 160), iterations=3.0, tukey=0, lost_after=5)  # (the usual forms pass)


def test_controller_and_tracker_inputs_are_named():
    """A degenerate measurement line, a wrong `fusion` or `target`, an overflowing target, a
    huge odometry noise and 1e300-scale identification data ended in a RuntimeWarning, an
    OverflowError or an AttributeError; now each is a ValueError/TypeError naming it."""
    from vpaccel.control import LateralFusion, PositionController, Target, identify
    from vpaccel.track import VPTracker

    step = dict(pose=None, velocity_body=(0.1, 0, 0, 0), altitude_m=1.0, dt=1 / 30)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="`measurement` lines"):
            VPTracker((120, 160)).update(np.array([[1e-300, 1e-300, 1], [1e-310, 0, 1]]))
        with pytest.raises(ValueError, match="`odom_std`"):
            LateralFusion(odom_std=1e200)
        with pytest.raises(TypeError, match="`fusion`"):
            PositionController(fusion="x")
        with pytest.raises(TypeError, match="`target`"):
            PositionController().update(**step, target="x")
        with pytest.raises(ValueError, match="`target`"):
            PositionController().update(**step, target=Target.cruise(1e300, speed=1e300))
        rng = np.random.default_rng(0)
        with pytest.raises(ValueError, match="`commands` and `velocities` must be within 1e6"):
            identify(rng.random((50, 4)) * 1e300, rng.random((50, 4)) * 1e300, 0.1)
        assert PositionController().update(**step, target=Target.cruise(2.0)) is not None


# ----------------------------------------------------------------------------- the fifth retest (I1-I5)


def test_numbers_beyond_every_float_and_below_every_scale_are_named():
    """``10**400`` gave OverflowError from ``float()`` in every number check; 5e-324 passed
    "> 0" and divided by zero (``work_scale``, ``hfov_deg``); complex features warned."""
    from vpaccel import confidence
    from vpaccel._checks import check_number, real_array

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="`x` must be a finite number; got an integer too large"):
            check_number(10**400, "x")
        with pytest.raises(ValueError, match="integer too large for a float"):
            real_array([1, 10**400], "v")
        with pytest.raises(ValueError, match="`width`|`fx`|`cx`"):
            Camera(64, 48, 10**400, 50.0, 32.0, 24.0)
        with pytest.raises(ValueError, match="`hfov_deg`"):
            Camera.from_hfov(64, 48, 5e-324)
        lines = np.array([[1.0, 0.0, -10.0], [0.0, 1.0, -10.0], [1.0, 1.0, -20.0]])
        for f in (lambda: confidence.vp_quality((10.0, 10.0), lines, work_scale=5e-324),
                  lambda: confidence.line_features((10.0, 10.0), lines, 5e-324)):
            with pytest.raises(ValueError, match="`work_scale`"):
                f()
        with pytest.raises((TypeError, ValueError), match="`lines`"):
            confidence.line_features((10.0, 10.0), "lines", 1.0)
        with pytest.raises(TypeError, match="`x`"):
            confidence.quality_of(np.ones(8) * (1 + 1j), None, 3)
        assert confidence.line_features((10.0, 10.0), lines, 1.0) == [math.log1p(3)]


def test_a_tracker_without_line_noise_and_huge_control_inputs_are_refused():
    """All three line-noise terms 0: the first update divided by zero (a VP of NaN without
    -W error); huge gains, altitudes, velocities and intervals overflowed in the control law."""
    from vpaccel.control import LinearModel, PositionController, identify
    from vpaccel.track import VPTracker

    with pytest.raises(ValueError, match="`sigma_angle`, `sigma_px`, `sigma_perp`"):
        VPTracker((120, 160), sigma_angle=0, sigma_px=0, sigma_perp=0)
    with pytest.raises(ValueError, match="`ka`"):
        LinearModel(ka=(1e300, 1, 1, 1))
    step = dict(pose=None, velocity_body=(0.1, 0, 0, 0), altitude_m=1.0, dt=1 / 30)
    for change, name in ((dict(altitude_m=1e300), "altitude_m"), (dict(velocity_body=(1e300, 0, 0, 0)), "velocity_body"),
                         (dict(dt=1e300), "dt")):
        with pytest.raises(ValueError, match=f"`{name}`"):
            PositionController().update(**{**step, **change})
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="`dt`"):
        identify(rng.random((20, 4)), rng.random((20, 4)), 1e300)


def test_geometry_of_points_beyond_every_scale_is_named_not_overflowed():
    """I5: a VP or segments at 1e308 px overflowed inside ``rotation_from_vp``,
    ``angular_error_deg`` and ``classify_boundaries`` (RuntimeWarning, then NaN or a wrong
    class); a rotation of huge entries passed ``R R^T = I`` as inf; a pose of height 1e308
    reached the control law."""
    import types

    from vpaccel.control import PositionController
    from vpaccel.datasets import angular_error_deg
    from vpaccel.geometry import classify_boundaries, rotation_from_vp

    K = Camera.from_hfov(160, 120, 60.0).K
    seg = np.array([[0.0, 0.0, 50.0, 50.0], [10.0, 100.0, 60.0, 60.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="`vp` must be within 1e\\+12 px"):
            rotation_from_vp((1e308, 1e308), K)
        with pytest.raises(ValueError, match="`segments` must be within"):
            classify_boundaries(seg * 1e306, np.ones(2), (80.0, 60.0), K, np.eye(3))
        with pytest.raises(ValueError, match="`R` must be a rotation"):
            classify_boundaries(seg, np.ones(2), (80.0, 60.0), K, np.full((3, 3), 1e200))
        # a homogeneous VP's scale is free: huge and tiny scales give the same angle, no overflow
        d = (0.1, -0.05, 1.0)
        a = angular_error_deg((1e307, 2e306, 1e307), d, K)
        assert math.isfinite(a) and a == pytest.approx(angular_error_deg((1.0, 0.2, 1.0), d, K), abs=1e-9)
        assert angular_error_deg((80.0, 60.0), (1e308, 0.0, 1e308), K) == pytest.approx(
            angular_error_deg((80.0, 60.0), (1.0, 0.0, 1.0), K), abs=1e-9)
        pose = types.SimpleNamespace(height=1e308, offset=0.0, offset_std=0.1, heading=0.0)
        with pytest.raises(ValueError, match="`pose.height`"):
            PositionController().update(pose=pose, velocity_body=(0.1, 0, 0, 0), altitude_m=None, dt=1 / 30)
        yaw, pitch, R = rotation_from_vp((K[0, 2], K[1, 2]), K)
        assert abs(yaw) < 1e-12 and abs(pitch) < 1e-12 and np.allclose(R @ R.T, np.eye(3))
        ctl = PositionController()
        with pytest.raises(ValueError, match="`pose.height`"):
            ctl.update(pose=pose, velocity_body=(0.1, 0, 0, 0), altitude_m=None, dt=1 / 30)
        assert ctl.t == 0.0 and ctl.x == 0.0  # a refused call changes nothing


# ----------------------------------------------------------------------------- the sixth review (session 10, J1-J7)


def test_control_and_simulation_values_beyond_their_ranges_are_named():
    """J1, J6, J7: ``Command(roll=10**400)`` gave OverflowError; ``forward_flight`` with a
    speed or fps of 5e-324 overflowed (OverflowError, RuntimeWarning), drift and yaw rates of
    1e308 ended in a NaN pose naming `y`; ``Limits``, ``Environment`` and ``Airframe`` kept
    NaN and inf (``physical`` gave NaN); an array as a mode, junction or dynamics name
    gave numpy's ambiguous-truth ValueError."""
    from vpaccel import control, sim
    from vpaccel.sim.dynamics import Airframe, Environment, make_dynamics
    from vpaccel.sim.flight import FlightConfig

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for field in ("roll", "pitch", "vz", "yaw_rate"):
            with pytest.raises(ValueError, match=f"`{field}` must be a finite number; got an integer too large"):
                control.Command(**{field: -(10**400)})
        for kw, name in ((dict(speed=5e-324), "speed"), (dict(fps=5e-324), "fps"), (dict(drift=1e308), "drift"),
                         (dict(yaw_rate=1e308), "yaw_rate"), (dict(speed=1e-6, fps=1e4), "distance")):
            with pytest.raises(ValueError, match=f"`{name}`"):
                sim.forward_flight(**kw)
        for make, name in ((lambda: control.Limits(max_tilt=float("nan")), "max_tilt"),
                           (lambda: control.Limits(max_vz=-1.0), "max_vz"),
                           (lambda: Environment(wind=(float("inf"), 0.0, 0.0)), "wind"),
                           (lambda: Environment(yaw_bias=1e300), "yaw_bias"),
                           (lambda: Airframe(mass=0.0), "mass")):
            with pytest.raises(ValueError, match=f"`{name}`"):
                make()
        arr = np.array([1.0, 2.0])
        for make, name in ((lambda: control.LateralFusion(mode=arr), "mode"), (lambda: sim.Corridor(junction=arr),
                                                                                "junction"),
                           (lambda: make_dynamics(name=arr), "dynamics"),
                           (lambda: FlightConfig(junction=arr), "junction")):
            with pytest.raises(TypeError, match=f"`{name}` must be one of"):
                make()
        assert control.Limits().physical(control.Command(roll=0.5))["roll"] == pytest.approx(0.105)
        assert Environment(wind=np.array([1.0, 0.0, 0.0])).wind == (1.0, 0.0, 0.0)
        assert len(sim.forward_flight(distance=1.0)) == 61


def test_a_tracker_given_extreme_detection_fields_names_them(frame):
    """J3: a Detection whose ``sigma_px`` was 1e300 or 10**400 overflowed inside the tracker,
    a ``vp`` of 10**400 gave OverflowError, a string ``sigma_px`` a bare TypeError."""
    from vpaccel.track import VPTracker

    d = vpaccel.detect(frame)
    assert d.vp is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for mode, meas in (("default", "lines"), ("default", "vp"), ("thesis", "lines")):
            make = (lambda: VPTracker(frame.shape[:2], mode=mode, measurement=meas)) if mode == "default" else \
                (lambda: VPTracker(frame.shape[:2], mode=mode))
            for sp in (1e300, 10**400, float("inf"), float("nan")):  # no information: as if unknown
                est = make().step(dataclasses.replace(d, sigma_px=sp))
                assert est.vp is not None and all(math.isfinite(v) for v in est.vp)
            with pytest.raises(ValueError, match="`vp` must be None or a finite"):
                make().step(dataclasses.replace(d, vp=(10**400, 1.0)))
            with pytest.raises(TypeError, match="`sigma_px` must be None or a real number"):
                make().step(dataclasses.replace(d, sigma_px="abc"))
            with pytest.raises(ValueError, match="`sigma_px` must be >= 0"):
                make().step(dataclasses.replace(d, sigma_px=-1.0))


def test_io_edges_of_the_sixth_review(tmp_path):
    """J2: a 20 GB sparse file named .jpg was read whole (MemoryError under a limit, the OOM
    killer without one): now refused by its size before it is read. J4: ``frame_count`` of a
    path gave AttributeError. J5: ``FrameWriter(fps=inf)`` hung at the first write."""
    import pathlib

    big = tmp_path / "big.jpg"
    with open(big, "wb") as f:
        f.truncate(vio.MAX_IMAGE_PIXELS * vio.MAX_FILE_BYTES_PER_PIXEL + 1)  # sparse: no disk
    img, why = vio.read_image(big)
    assert img is None and "not read" in why and "MAX_IMAGE_PIXELS" in why
    with pytest.raises(ValueError, match="`fps`"):
        vio.FrameWriter("video", pathlib.Path(tmp_path / "t.mp4"), {}, float("inf"), force=True)
    with pytest.raises(ValueError, match="`fps`"):
        vio.FrameWriter("video", pathlib.Path(tmp_path / "t.mp4"), {}, 0.0, force=True)
    with pytest.raises(TypeError, match="`mode`"):
        vio.FrameWriter(np.array([1]), pathlib.Path(tmp_path / "t.mp4"), {}, 30.0)
    png = tmp_path / "a.png"
    cv2.imwrite(str(png), np.zeros((8, 8, 3), np.uint8))
    assert vio.frame_count(str(png)) == 1 and vio.frame_count(png) == 1
    with pytest.raises(TypeError, match="`source`"):
        vio.frame_count(3.5)
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(ValueError, match="`source` must name one"):
        vio.frame_count(str(tmp_path))


def test_a_detector_refuses_to_be_copied_or_pickled_by_name():
    """N3 of the sixth review: deepcopy and pickle gave "cannot pickle '_thread.lock' object";
    copy.copy made a second detector sharing the first one's workspaces."""
    import copy
    import pickle

    from vpaccel.detector import Detector

    det = Detector((48, 64, 3))
    for f in (copy.copy, copy.deepcopy, pickle.dumps):
        with pytest.raises(TypeError, match="a Detector cannot be copied or pickled"):
            f(det)


@pytest.mark.parametrize("k1, k2", [(-0.3, 0.1), (-0.05, 0.0), (0.2, 0.05), (0.1, -0.02)])
def test_undistorted_points_reach_the_ideal_pixels_to_the_corners(k1, k2):
    """N2 of the sixth review: ``geometry.undistort_points`` stopped after OpenCV's default
    five iterations: a corner pixel of an ordinary barrel lens (k1 = -0.3, k2 = 0.1) came back
    ~19 px off. Ideal pixels over the whole frame, distorted by the model (``Camera.distort``),
    now come back within 1e-6 px."""
    from vpaccel.geometry import undistort_points

    cam = Camera(640, 480, 300.0, 300.0, 320.0, 240.0, k1=k1, k2=k2)
    obs = np.stack(np.meshgrid(np.linspace(0, 639, 9), np.linspace(0, 479, 7)), -1).reshape(-1, 2)
    ideal = cam.undistort(obs, iterations=500)  # observed pixels of the frame, and their ideal pixels
    assert np.isfinite(ideal).all() and np.abs(cam.distort(ideal) - obs).max() < 1e-6
    np.testing.assert_allclose(undistort_points(obs, cam.K, cam.dist), ideal, atol=1e-6)


# ----------------------------------------------------------------------------- the seventh review (session 10, K1-K14)


def test_thesis_tracker_with_a_segment_starting_at_the_state():
    """K1: a kept segment that starts exactly at the state divided by zero."""
    from vpaccel.track import VPTracker

    t = VPTracker((100, 100), mode="thesis", x0=(10, 10))
    est = t.update(np.array([[10, 10, 60, 40], [10, 10, 40, 60.0]]))
    assert est is not None and np.isfinite(t.x).all()


def test_lines_far_beyond_the_image_and_huge_weights_do_not_overflow():
    """K2-K5: a line 1e160 px away ended vp_robust in LinAlgError; votes of 1e308 gave a NaN
    confidence; camera helpers and segments_to_lines overflowed to inf; line_segments and
    refine_lines took a scale of 1e308 and lines of a 5e-324 normal."""
    from vpaccel import camera as Cm
    from vpaccel.confidence import vp_quality
    from vpaccel.core.hough import check_line_rows
    from vpaccel.vp import segments_to_lines, vp_robust

    ang = np.radians([20, 50, 130, 160, 75])
    good = np.column_stack([np.sin(ang), -np.cos(ang), -(np.sin(ang) * 320.0 - np.cos(ang) * 200.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        want = vp_robust(good, image_shape=(480, 640)).vp
        for extra in ([[1.0, 0.0, -1e160]], [[1.7e308, 1.7e308, 1.0]]):
            assert vp_robust(np.vstack([good, extra]), image_shape=(480, 640)).vp == pytest.approx(want, abs=1e-9)
        assert vp_robust(good * 1e200, image_shape=(480, 640)).vp == pytest.approx(want, abs=1e-9)
        assert vp_robust(np.vstack([good, [[0.0, 0.0, 1.0]]]), camera=(500, 320, 240)).vp == pytest.approx(want,
                                                                                                           abs=1e-6)
        q = vp_quality((320.0, 200.0), good, np.full(5, 1e308))
        assert 0 <= q.confidence <= 1 and q.confidence == vp_quality((320.0, 200.0), good, np.ones(5)).confidence
        with pytest.raises(ValueError, match="`line` must lie within"):
            Cm.normalize_line((5e-324, 0, 1))
        assert np.allclose(Cm.normalize_line((1e200, 1e200, 0.0)), [2 ** -0.5, 2 ** -0.5, 0.0])
        assert np.isfinite(Cm.intersect_lines((1e200, 1, 1), (1, 1e200, 1))).all()
        assert np.isinf(Cm.dehomogenize((1e200, 1, 1e-200))[0])  # beyond every float: at infinity
        with pytest.raises(ValueError, match="`q` must be within"):
            Cm.line_through((0, 0), (1e200, 1))
        with pytest.raises(ValueError, match="`segments` must be within"):
            segments_to_lines(np.array([[0, 0, 1e200, 1e200]]))
        with pytest.raises(ValueError, match="`lines` must lie within"):
            check_line_rows(np.array([[5e-324, 0.0, 1.0]]))
        from vpaccel.core.hough import _check_scale

        with pytest.raises(ValueError, match="`scale`"):
            _check_scale(1e308)


def test_calibration_sizes_and_huge_accumulators_are_named(tmp_path):
    """K6, K8, K10: VPOffsetCalibration.offset checked nothing; Camera.resized and
    line_endpoints overflowed on 10**400; hough_dual allocated 4 GB for five points."""
    from vpaccel import hough as H
    from vpaccel.draw import line_endpoints
    from vpaccel.geometry import calibrate_vp_offset
    from vpaccel.reference import hough as RH

    c = calibrate_vp_offset([100, 110, 120], [0, 0.5, 1.0])
    assert c.offset(110) == pytest.approx(0.5) and c.offset((110, 5)) == pytest.approx(0.5)
    for bad, exc in (([], ValueError), (10**400, ValueError), ("abc", TypeError), (None, TypeError),
                     (np.inf, ValueError), ([[1, 2], [3, 4]], ValueError)):
        with pytest.raises(exc, match="`vp`"):
            c.offset(bad)
    with pytest.raises(ValueError, match="`width`"):
        Camera.from_hfov(640, 480, 60).resized(10**400, 3)
    with pytest.raises(ValueError, match="`width`"):
        line_endpoints((1, 1, -50), 10**400, 2)
    for mod in (H, RH):
        with pytest.raises(ValueError, match="`shape` .* accumulator cells"):
            mod.hough_dual(np.zeros((5, 2), np.int32), (10**6, 10**6))


def test_doctored_yud_folders_are_named(tmp_path):
    """K7: a YUD folder without `focal`, with pixelSize 0, NaN or negative focal lengths, a
    cut .mat file or zero directions gave KeyError, ZeroDivisionError, MatReadError, NaN or
    a negative K."""
    sio = pytest.importorskip("scipy.io")
    from vpaccel.datasets import yud_images

    good = dict(focal=np.array([[6.05]]), pixelSize=np.array([[0.009]]), pp=np.array([[307.5, 251.5]]))
    for change, words in ((dict(focal=None), "no field 'focal'"), (dict(pixelSize=np.array([[0.0]])), "pixelSize"),
                          (dict(focal=np.array([[np.nan]])), "finite"), (dict(focal=np.array([[-5.0]])), "camera"),
                          (dict(pp=np.array([[1.0]])), "'pp' must hold 2")):
        root = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        (root / "X1").mkdir(parents=True)
        fields = {k: v for k, v in {**good, **change}.items() if v is not None}
        sio.savemat(root / "cameraParameters.mat", fields)
        sio.savemat(root / "X1" / "X1GroundTruthVP_CamParams.mat", dict(vp=np.eye(3)))
        with pytest.raises(ValueError, match=words):
            yud_images(root)
    root = tmp_path / "cut"
    (root / "X1").mkdir(parents=True)
    sio.savemat(root / "cameraParameters.mat", good)
    for vp, words in ((np.zeros((3, 3)), "non-zero directions"), (np.ones((2, 3)), "9 finite values"), (np.ones((3, 4)), "3x3")):
        sio.savemat(root / "X1" / "X1GroundTruthVP_CamParams.mat", dict(vp=vp))
        with pytest.raises(ValueError, match=words):
            yud_images(root)
    (root / "X1" / "X1GroundTruthVP_CamParams.mat").write_bytes(b"MATLAB 5.0 MAT-file" + b"\0" * 20)
    with pytest.raises(ValueError, match="not a readable .mat file"):
        yud_images(root)
    sio.savemat(root / "X1" / "X1GroundTruthVP_CamParams.mat", dict(vp=np.eye(3)))
    (im,) = yud_images(root)
    assert np.isfinite(im.K).all() and im.K[0, 0] > 0


def test_simulator_amplitudes_logs_and_models_are_named(tmp_path):
    """K9, K11-K13: a Detection's sigma_px of 10**400 crashed corridor_pose and draw_detection;
    exposure_schedule(flicker=1e3) gave inf and 0 factors, forward_flight(wobble=1e300)
    tumbling poses; read_csv of an empty file gave IndexError; vp_quality(model={}) KeyError."""
    from vpaccel import sim
    from vpaccel.confidence import MODEL, vp_quality
    from vpaccel.draw import draw_detection
    from vpaccel.geometry import corridor_pose
    from vpaccel.sim.flight import read_csv

    cam = Camera.ardrone2(160, 90)
    img = render_frame(Corridor(seed=4), cam, Pose(x=2.0, y=0.1, z=1.2, yaw=0.05), device="cpu", supersample=1).image
    d = vpaccel.detect(img)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for sp in (10**400, 1e300):
            corridor_pose(dataclasses.replace(d, sigma_px=sp), cam)
            draw_detection(img, dataclasses.replace(d, sigma_px=sp))
        with pytest.raises(ValueError, match="`sigma_px` must be >= 0"):
            corridor_pose(dataclasses.replace(d, sigma_px=-1.0), cam)
        for kw in (dict(flicker=1e3), dict(drift=1e300), dict(high=1e300)):
            with pytest.raises(ValueError, match=f"`{next(iter(kw))}`"):
                sim.exposure_schedule(6, **kw)
        with pytest.raises(ValueError, match="`wobble`"):
            sim.forward_flight(wobble=1e300)
        (tmp_path / "e.csv").write_text("")
        (tmp_path / "r.csv").write_text("a,b\n1,2\n3\n")
        (tmp_path / "x.csv").write_text("a,b\n1,x\n")
        for name, words in (("e.csv", "no header"), ("r.csv", "row 3 has 1 cells"), ("x.csv", "not a number")):
            with pytest.raises(ValueError, match=words):
                read_csv(tmp_path / name)
        lines = np.array([[1.0, 0.0, -10.0], [0.0, 1.0, -10.0], [1.0, 1.0, -20.0]])
        for model, exc in (({}, TypeError), ({"weights": [1.0], "sigma_factor": 1.0}, ValueError),
                           ({**MODEL, "sigma_factor": 1e308}, ValueError), ({**MODEL, "sigma_factor": np.nan}, ValueError)):
            with pytest.raises(exc, match="`model"):
                vp_quality((10.0, 10.0), lines, model=model)
        a, b = vp_quality((10.0, 10.0), lines, model=MODEL), vp_quality((10.0, 10.0), lines)
        assert (a.confidence, a.sigma_px) == (b.confidence, b.sigma_px)


# ----------------------------------------------------------------------------- the eighth review (session 10, L1-L5)


def test_the_eighth_reviews_calibration_identification_and_presets():
    """L1: calibrate_vp_offset overflowed in np.ptp before its range check; L4: a Warp
    Detector of a preset whose Hough space needs 18 GB raised Warp's RuntimeError from its
    allocator (the reference one was made and failed every frame); L5: identify of tiny
    data gave NaN R^2 and infinite standard errors without a word."""
    from vpaccel.control import identify
    from vpaccel.detector import Detector
    from vpaccel.geometry import calibrate_vp_offset

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="`offsets` must lie within"):
            calibrate_vp_offset([1, 2, 3], [0, 1e308, -1e308])
        with pytest.raises(ValueError, match="at least two finite"):
            calibrate_vp_offset([np.nan, np.nan], [0.0, 1.0])
        p = dataclasses.replace(PRESETS["default"], slope_steps=4096, intercept_step=1e-3)
        for backend in ("warp", "reference"):
            with pytest.raises(ValueError, match="accumulator cells"):
                Detector((240, 320, 3), backend=backend, device="cpu", preset=p)
        rng = np.random.default_rng(0)
        U = rng.uniform(-1, 1, (200, 4))
        V = np.cumsum(U, 0) * 0.01
        want = identify(U, V, 0.05).fits[0]
        for f in (1e-160, 1e-300):
            got = identify(U * f, V * f, 0.05).fits[0]
            assert got.k_a == pytest.approx(want.k_a, rel=1e-12) and got.r2 == pytest.approx(want.r2, rel=1e-12)
            assert all(math.isfinite(s) for s in got.std) and got.rms == pytest.approx(want.rms * f, rel=1e-12)
        with pytest.raises(ValueError, match="excite"):
            identify(U * 0, V * 0, 0.05)


def test_a_state_built_by_hand_runs_every_stage_and_is_checked(frame):
    """L2, L3: a State built by hand (its docstring: "the Warp ops then allocate their own")
    ended every Warp stage in AttributeError; a preset given by name or a list frame ended
    the reference stages in AttributeError."""
    from vpaccel.stages import STAGES, State

    a = State(PRESETS["default"], frame, frame.shape[:2], device="cpu")
    b = State("default", frame, frame.shape[:2])
    for s in STAGES:
        s.warp(a)
        s.reference(b)
    assert np.array_equal(a.data["edges"].numpy(), b.data["edges"])
    assert a.data["vp"].vp == pytest.approx(b.data["vp"].vp, abs=1e-3)
    for make, exc, name in ((lambda: State(3, frame, (90, 160)), TypeError, "preset"),
                            (lambda: State("nope", frame, (90, 160)), ValueError, "preset"),
                            (lambda: State("default", [[0] * 20] * 20, (20, 20)), TypeError, "frame"),
                            (lambda: State("default", frame, (0, 5)), ValueError, "work_shape"),
                            (lambda: State("default", frame, [90, 160]), TypeError, "work_shape")):
        with pytest.raises(exc, match=f"`{name}"):
            make()
    with pytest.raises(TypeError, match="must be uint8"):
        STAGES[0].warp(State("default", frame.astype(np.float32), frame.shape[:2], device="cpu"))


# ----------------------------------------------------------------------------- the ninth review (session 10, M1-M9)


def test_the_ninth_reviews_control_flight_and_lens_edges():
    """M1: tiny commands beside ordinary velocities warned (sqrt of a negative variance) and
    were refused for a false reason; M2: a flight of 1e308 m or at 5e-324 m/s raised
    OverflowError; M3: distortion coefficients of 1e308 were taken and undistorted points
    disagreed with Camera.undistort beyond the lens's fold; M7: wrap_half_pi(inf) warned."""
    from vpaccel.control import identify
    from vpaccel.geometry import undistort_points
    from vpaccel.sim.flight import Flight, FlightConfig
    from vpaccel.track import wrap_half_pi

    rng = np.random.default_rng(0)
    u, v = rng.standard_normal((50, 4)), rng.standard_normal((50, 4))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for f in (1e-200, 1e-310, 5e-324):
            with pytest.raises(ValueError, match="`commands` of axis 0 stay within"):
                identify(u * f, v, 0.03)
        for kw in (dict(distance=1e308), dict(speed=5e-324), dict(max_time_s=1e308), dict(distance=1e7)):
            with pytest.raises(ValueError, match="may last .* over the"):
                Flight(FlightConfig(**kw))
        with pytest.raises(ValueError, match="`k1` must be within"):
            Camera(640, 480, 500.0, 500.0, 319.5, 239.5, k1=1e308)
        K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
        with pytest.raises(ValueError, match="distortion coefficients must be within"):
            undistort_points([[345.8, 274.2]], K, np.array([1e308, 1e308, 0, 0, 0]))
        p = np.array([[345.8, 274.2], [600.0, 400.0], [10.0, 10.0]])
        for k1, k2 in ((-1e3, 0.0), (1e3, -1e3), (-0.3, 0.1)):  # radial only: one model, NaN beyond its fold
            cam = Camera(640, 480, 500.0, 500.0, 319.5, 239.5, k1=k1, k2=k2)
            a, b = undistort_points(p, K, cam.dist), cam.undistort(p, iterations=500)
            assert np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a[~np.isnan(a)], b[~np.isnan(b)])
        assert math.isnan(wrap_half_pi(float("inf")))


def test_the_ninth_reviews_simulator_and_bench_helpers():
    """M4-M6, M8, M9: SensorModel, integrate and the bench helpers checked nothing
    (AttributeError, IndexError, OverflowError, NaN and inf speeds); negative_frames(10**19)
    ran for ever; ground_truth(near=1e-100) lost visible end points; as_batch of numpy
    raised AttributeError."""
    from vpaccel import bench as B
    from vpaccel.devices import as_batch
    from vpaccel.sim import negatives
    from vpaccel.sim.dynamics import LinearDrone, integrate
    from vpaccel.sim.render import ground_truth
    from vpaccel.sim.sensors import SensorModel, Sensors
    from vpaccel.control import Command

    with pytest.raises(TypeError, match="`sensors`"):
        SensorModel(0, seed=0, fps=30.0, n_frames=10)
    sm = SensorModel(Sensors(), seed=0, fps=30.0, n_frames=10)
    for call, exc, name in ((lambda: sm.velocity(0), ValueError, "v_body"), (lambda: sm.effects(float("nan")), TypeError, "k"),
                            (lambda: sm.altitude(float("nan")), ValueError, "z"), (lambda: sm.roll(float("inf")), ValueError,
                                                                                   "angle"),
                            (lambda: sm.altitude("x"), TypeError, "z"), (lambda: sm.altitude(10**19), ValueError, "z")):
        with pytest.raises(exc, match=f"`{name}`"):
            call()
    assert len(sm.velocity((0.3, 0.0, 0.0, 0.0))) == 3
    ld = LinearDrone()
    s0 = ld.initial_state(x=0.0, y=0.0, z=1.0)
    cmds = [(0.0, Command())]
    for call, exc, name in ((lambda: integrate(0, s0, 0.0, 0.1, cmds), TypeError, "dynamics"),
                            (lambda: integrate(ld, [1, 2], 0.0, 0.1, cmds), ValueError, "state"),
                            (lambda: integrate(ld, s0, 10**19, 0.1, cmds), ValueError, "t0"),
                            (lambda: integrate(ld, s0, 0.0, 1e308, cmds), ValueError, "t1"),
                            (lambda: integrate(ld, s0, 0.0, -np.inf, cmds), ValueError, "t1"),
                            (lambda: integrate(ld, s0, 0.0, 0.1, np.float32(np.nan)), TypeError, "commands")):
        with pytest.raises(exc, match=f"`{name}`"):
            call()
    for call, exc, name in ((lambda: B.input_size(float("inf"), 360), TypeError, "width"),
                            (lambda: B.input_size(-1, -5), ValueError, "width"),
                            (lambda: B.rounds_for(0.1, 1e308), ValueError, "budget_s"),
                            (lambda: B.rounds_for(0.1, 1.0, min_rounds=-5), ValueError, "min_rounds"),
                            (lambda: B.safe_speed(0.1, corridor_width=float("nan")), ValueError, "corridor_width"),
                            (lambda: B.safe_speed(0.1, drift_deg_s=-20), ValueError, "drift_deg_s"),
                            (lambda: B.bench_preset("x", 640), ValueError, "preset"),
                            (lambda: B.records_from_pytest_json(None), TypeError, "data"),
                            (lambda: B.grid(["640x360"], ["nosuch"], ["default"]), ValueError, "backends"),
                            (lambda: negatives.negative_frames(10**19, 0), ValueError, "n"),
                            (lambda: as_batch(np.zeros((2, 4, 4), np.uint8), 3), TypeError, "a")):
        with pytest.raises(exc, match=f"`{name}`"):
            call()
    assert B.rounds_for(5e-324, 1.0) == 1000 and B.safe_speed(0.080, 0.050) == pytest.approx(0.97, abs=0.01)
    with pytest.raises(ValueError, match="`near`"):
        ground_truth(Corridor(), Camera(64, 36, 50.0, 50.0, 32.0, 18.0), Pose(x=1.0), near=1e-100)


def test_lines_of_huge_normals_are_checked_without_overflow():
    """The far-line checks divide rather than multiply: a row of 1e308 everywhere (a line
    through (-1, 0)) passes under -W error; one whose c / max(|a|, |b|) exceeds 1e12 does not."""
    from vpaccel import camera as Cm
    from vpaccel.core.hough import check_line_rows

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_line_rows(np.array([[1e308, 1e308, 1e308]]))
        assert np.allclose(Cm.normalize_line((1e308, 1e308, 1e308)), [2 ** -0.5] * 3)
        with pytest.raises(ValueError, match="`lines` must lie within"):
            check_line_rows(np.array([[1.0, 0.0, 1e13]]))

"""Frame sources: image files, folders, globs, videos, cameras and network streams.

Everything that ``cv2.VideoCapture`` opens is a source: video files, URLs (``tcp://``,
``rtsp://``, ``http://``, ...; the AR.Drone 2.0's own stream is ``tcp://192.168.1.1:5555``),
camera indices (``0``) and device paths (``/dev/video0``). Images (by suffix) are decoded
with ``cv2.imdecode``; folders are searched recursively, in sorted order; a pattern with
``*``, ``?`` or ``[`` that names no file is expanded as a glob (``**`` included).

Integrity: a frame is yielded with ``damaged`` set (and, where nothing could be decoded,
``image=None``) when the decoder complained (libjpeg's "Premature end of JPEG file",
FFmpeg's "overread", "ac-tex damaged", ...: their messages on the process's standard error
are captured around each decode; other lines written there meanwhile, by other threads, are
passed on unchanged), when a JPEG lacks its end-of-image marker, when a file is shorter
than its header declares, or when a video
file ends before the frame count its container declares (``CAP_PROP_FRAME_COUNT``: then
the last frame read is marked too, since a cut file usually ends inside it, and one more
record names the frames that are missing). A damaged frame is never passed off as clean.

>>> import numpy as np, cv2, tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> ok = cv2.imwrite(str(d / "a.png"), np.zeros((8, 8, 3), np.uint8))
>>> [(f.name, f.image.shape, f.damaged) for f in iter_frames([str(d)])]
[('a.png', (8, 8, 3), None)]
"""

from __future__ import annotations

import dataclasses
import glob
import os
import re
import stat
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from ._checks import INT32_MAX, check_flag, check_int, check_member, check_number, describe

__all__ = [
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "ARDRONE2_STREAM",
    "Frame",
    "Source",
    "FOURCC",
    "FrameWriter",
    "WRITE_IMAGE_SUFFIXES",
    "check_out",
    "expand_sources",
    "frame_count",
    "iter_frames",
    "read_image",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".dib", ".tif", ".tiff", ".webp", ".pbm", ".pgm", ".ppm",
                  ".pnm", ".pxm", ".pam", ".pfm", ".sr", ".ras", ".hdr", ".pic", ".jp2", ".j2k", ".jpf", ".jpx", ".gif",
                  ".avif")
VIDEO_SUFFIXES = (".avi", ".mp4", ".m4v", ".mov", ".mkv", ".webm", ".mpg", ".mpeg", ".ts", ".flv", ".wmv",
                  ".h264", ".264", ".mjpg", ".mjpeg", ".ogv", ".3gp")
#: The AR.Drone 2.0's front-camera stream (PaVE-framed H.264 on TCP port 5555; FFmpeg reads it).
ARDRONE2_STREAM = "tcp://192.168.1.1:5555"
# Containers whose frame count is exact (written in the header or index); others estimate it
# from duration and rate, so a short read there is only flagged when clearly short.
_EXACT_COUNT = (".avi", ".mp4", ".m4v", ".mov", ".3gp")
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")
_GLOB = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class Frame:
    """One frame of a source, or the report of one that could not be read.

    Attributes
    ----------
    image : (H, W, 3) uint8 BGR ndarray or None
        None when nothing could be decoded (then ``damaged`` says why).
    source : str
        The path, URL or ``camera<N>`` it came from.
    index : int
        Frame index within its source (0 for an image file).
    name : str
        ``"relative/path.png"`` for images, ``"clip.avi:17"`` for video frames.
    time_s : float or None
        Timestamp in the stream (``CAP_PROP_POS_MSEC``), None for images.
    damaged : str or None
        Why this frame is not clean (decoder complaint, truncation, unreadable file); None
        for a clean frame.
    fps : float or None
        The source's frame rate (``CAP_PROP_FPS``) for videos and streams, when known.
    kind : str
        The source's kind: ``"image"``, ``"video"``, ``"stream"`` or ``"camera"``.
    """

    image: np.ndarray | None
    source: str
    index: int
    name: str
    time_s: float | None = None
    damaged: str | None = None
    fps: float | None = None
    kind: str = "image"

    @property
    def ok(self) -> bool:
        """True for a clean, decoded frame."""
        return self.damaged is None and self.image is not None


@dataclass(frozen=True)
class Source:
    """One input after expansion: ``kind`` is ``"image"``, ``"video"``, ``"stream"`` (URL)
    or ``"camera"``; ``target`` what is opened (a path, URL or camera index); ``name`` the
    label of its frames; ``group`` the folder or pattern it came from (for output names)."""

    kind: str
    target: Any
    name: str
    group: str | None = None

    @property
    def live(self) -> bool:
        return self.kind in ("stream", "camera")


# ----------------------------------------------------------------------------- expansion


def expand_sources(items: Sequence[str | os.PathLike | int], *, stdin: Iterable[str] | None = None) -> list[Source]:
    """Turn command-line inputs into a list of :class:`Source`.

    Parameters
    ----------
    items : sequence of str, path or int
        Paths (files or folders, searched recursively), globs, URLs, camera indices,
        device paths, or ``"-"``: read one input per line from ``stdin``.
    stdin : iterable of str, optional
        Where ``"-"`` reads from (default ``sys.stdin``).

    Raises
    ------
    ValueError
        Naming every input that does not exist, matches nothing or holds no frames, and an
        empty input (``''``: the current folder is ``'.'``); before anything is opened, so
        that a typo costs nothing.
    """
    if isinstance(items, (str, os.PathLike, int)) and not isinstance(items, bool):
        items = [items]
    if not isinstance(items, (list, tuple)):
        raise TypeError(f"`source` must be a path, URL, camera index or a list of them; got {describe(items)}")
    for item in items:
        if isinstance(item, bool) or not isinstance(item, (str, os.PathLike, int)):
            raise TypeError(f"`source` items must be paths, URLs or camera indices (str, path or int); got {describe(item)}")
        if not isinstance(item, int) and not os.fspath(item).strip():  # an unset $VAR: never "the current folder"
            raise ValueError(f"`source` must not be empty; got {os.fspath(item)!r} (for the current folder, give '.')")
    out: list[Source] = []
    bad: list[str] = []
    for item in items:
        if isinstance(item, str) and item == "-":
            src = sys.stdin if stdin is None else stdin
            if src is None:  # the process was started with its stdin closed
                raise ValueError("`source` '-' reads paths from stdin, but stdin is closed")
            lines = [ln.strip() for ln in src]
            out += expand_sources([ln for ln in lines if ln and ln != "-"]) if any(lines) else []
            continue
        try:
            out += _expand_one(item)
        except ValueError as exc:
            bad.append(str(exc))
    if bad:  # all of them, up to a screenful (binary junk on stdin is thousands of "paths")
        more = f"; and {len(bad) - _MAX_NAMED} more" if len(bad) > _MAX_NAMED else ""
        raise ValueError("; ".join(b if len(b) <= 300 else b[:297] + "..." for b in bad[:_MAX_NAMED]) + more)
    if not out:
        raise ValueError("`source`: no inputs given (stdin gave no paths)" if items else "`source`: no inputs given")
    return out


_MAX_NAMED = 5  # inputs named in one error message


def _expand_one(item: str | os.PathLike | int) -> list[Source]:
    try:
        return _expand_path(item)
    except OSError as exc:  # a name too long, a folder that cannot be listed, ...
        raise ValueError(f"`source` {_short_name(item)}: {exc.strerror or exc}") from None


def _short_name(item: Any) -> str:
    text = repr(os.fspath(item)) if isinstance(item, (str, os.PathLike)) else repr(item)
    return text if len(text) <= 80 else text[:77] + "..."


_DIGITS = re.compile(r"[0-9]+")


def _expand_path(item: str | os.PathLike | int) -> list[Source]:
    if isinstance(item, int) or (isinstance(item, str) and _DIGITS.fullmatch(item)):
        index = int(item)
        if not 0 <= index <= INT32_MAX:  # (OpenCV's index is a C int)
            raise ValueError(f"`source` camera index must be in [0, {INT32_MAX}]; got {index}")
        return [Source("camera", index, f"camera{index}")]
    text = os.fspath(item)
    if _URL.match(text):  # kept verbatim: Path() would collapse the `//`
        return [Source("stream", text, text)]
    path = Path(text)
    if path.is_dir():
        files = _folder_files(path)
        if not files:
            raise ValueError(f"`source` folder {text!r} holds no images or videos "
                             f"({', '.join(IMAGE_SUFFIXES + VIDEO_SUFFIXES)})")
        return [_file_source(p, p.relative_to(path).as_posix(), group=text) for p in files]
    if path.exists():
        if text.startswith("/dev/"):
            return [Source("camera", text, path.name)]
        return [_file_source(path, path.name)]
    if text.startswith("/dev/video"):
        raise ValueError(f"`source` {text!r}: no such camera device (is it plugged in? `ls /dev/video*`)")
    if _GLOB.search(text):
        hits = sorted(Path(p) for p in glob.glob(text, recursive=True))
        files = [p for p in hits if p.is_file() and _suffix_kind(p)] + [q for p in hits if p.is_dir()
                                                                       for q in _folder_files(p)]
        if not files:
            raise ValueError(f"`source` pattern {text!r} matches no image or video")
        return [_file_source(p, p.as_posix(), group=text) for p in files]
    raise ValueError(f"`source` {text!r} does not exist (give an image, video, folder, glob, URL or camera index)")


def _suffix_kind(path: Path) -> str | None:
    s = path.suffix.lower()
    return "image" if s in IMAGE_SUFFIXES else "video" if s in VIDEO_SUFFIXES else None


def _folder_files(folder: Path) -> list[Path]:
    """Images and videos below ``folder``, recursively, sorted by relative path; hidden
    files and folders (``.git``, ``._x.jpg``) are skipped."""
    found = []
    for root, dirs, names in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for n in names:
            p = Path(root, n)
            if not n.startswith(".") and _suffix_kind(p):
                found.append(p)
    return sorted(found, key=lambda p: p.relative_to(folder).parts)


def _file_source(path: Path, name: str, group: str | None = None) -> Source:
    # A file of unknown suffix is an image when its first bytes are an image format's that
    # read_image checks (a JPEG 2000 named x.dat would otherwise reach FFmpeg unchecked),
    # else it is tried as a video: that is what VideoCapture opens.
    kind = _suffix_kind(path)
    if kind is None and _image_bytes(path):
        kind = "image"
    return Source("image" if kind == "image" else "video", str(path), name, group)


def _image_bytes(path: Path) -> bool:
    """Whether a regular file starts as one of the image formats that :func:`declared_size`
    reads (:data:`_IMAGE_START`); False for what cannot be read."""
    try:
        if not _regular(path):
            return False
        with open(path, "rb") as f:
            return _IMAGE_START.match(f.read(16)) is not None
    except OSError:
        return False


#: The first bytes of PNG, JPEG, TIFF, WebP (not other RIFF: AVI), BMP, PNM/PAM/PFM, GIF, Sun
#: raster, JPEG 2000 (JP2 or bare), Radiance HDR and AVIF files.
_IMAGE_START = re.compile(rb"\x89PNG|\xff\xd8\xff|II\*\x00|MM\x00\*|RIFF....WEBP|BM....\x00\x00\x00\x00|P[1-7Ff]\s|"
                          rb"GIF8[79]a|\x59\xa6\x6a\x95|\x00\x00\x00\x0cjP  |\xff\x4f\xff\x51|#\?(?:RADIANCE|RGBE)|"
                          rb"....ftypavi[fs]", re.S)


# ----------------------------------------------------------------------------- decoder complaints


#: File descriptor 2 is one per process: two taps redirecting it at once would swap their
#: captures (a thread's "Premature end of JPEG file" read as another's) or restore each
#: other's saved descriptor, passing a damaged frame off as clean. Every tapped call holds
#: this lock (re-entrant: a nested call of the same thread gets a capture of its own).
_FD2_LOCK = threading.RLock()

#: The lines that decoders write to stderr, and only those, are a frame's complaint; any
#: other line captured during a decode (another thread's log, a Python warning) is passed
#: on to the real stderr. libjpeg's warnings (``jerror.h``), libpng's, OpenCV's log lines
#: of its image and video I/O (``loadsave.cpp``, ``grfmt_*.cpp``, ``cap_*.cpp``: libtiff's
#: complaints come through OpenCV's ``grfmt_tiff.cpp``), FFmpeg's ``[h264 @ 0x...]``.
_DECODER_LINE = re.compile(
    r"^(Corrupt JPEG data|Premature end of JPEG file|Invalid JPEG file structure|Invalid SOS parameters"
    r"|Inconsistent progression sequence|Application transferred too|Not a JPEG file|Bogus |Unsupported JPEG"
    r"|Unsupported marker|Unknown Adobe color transform|Quantization table|Huffman table|JPEG datastream"
    r"|Empty JPEG image|Maximum supported image dimension|Sampling factors|Warning: (unknown JFIF|thumbnail)"
    r"|libpng (warning|error)|TIFF\w*: "
    r"|\[\s*(WARN|ERROR|INFO|DEBUG)[^\]]*\][^\n]*(imgcodecs|videoio|loadsave|grfmt_|bitstrm|exif|cap_|cap\.cpp"
    r"|backend_plugin|container_avi|plugin_)"
    r"|\[[\w,.:-]+ @ 0x[0-9a-f]+\]|\s+Last message repeated)")


def _split_capture(raw: bytes) -> tuple[str, bytes]:
    """Split what fd 2 received during a tapped call into the decoders' lines (decoded
    text) and everything else (the bytes as written, in order, for the real stderr). A
    blank line right after a decoder's line is the decoder's (OpenCV ends errors so)."""
    said, other, theirs = [], [], False
    for line in raw.splitlines(keepends=True):
        text = line.decode("utf-8", "replace").rstrip("\r\n")
        if _DECODER_LINE.match(text) or (theirs and not text.strip()):
            said.append(text)
            theirs = True
        else:
            other.append(line)
            theirs = False
    return "\n".join(said), b"".join(other)


class _StderrTap:
    """Captures what C libraries (libjpeg, libpng, FFmpeg, OpenCV's log) write to file
    descriptor 2 during a call: their warnings are how a damaged frame shows itself.

    The descriptor is redirected only for the duration of :meth:`call` (one decode), and
    of what it received there only the decoders' lines (:data:`_DECODER_LINE`) are kept:
    every other line (another thread's log, a warning) is written on to the real stderr
    after the call, unchanged and in order, so that no line of the application is lost or
    taken for damage. Where fd 2 cannot be redirected (no such descriptor), calls run
    untapped and nothing is captured. Tapped calls of all threads take turns
    (:data:`_FD2_LOCK`): decodes from several threads are serialised, so that each one's
    complaints are its own.
    """

    def __init__(self):
        self._file = None
        self._busy = False
        self._read = 0  # bytes of the last capture read and sorted
        try:
            self._file = tempfile.TemporaryFile()
            os.fstat(2)
        except OSError:
            self._file = None

    def call(self, fn, *args, interruptible: bool = False) -> tuple[Any, str]:
        """``fn(*args)`` and the decoder lines it wrote to fd 2. ``interruptible``: run it in
        a worker thread, so that Ctrl-C stops a blocking open or read of a stream at once
        (the C call cannot be interrupted; it is left to finish, or to time out, on its own)."""
        run = _interruptibly if interruptible else (lambda f, *a: f(*a))
        if self._file is None:
            return run(fn, *args), ""
        with _FD2_LOCK:
            if self._busy:  # nested in this thread: its own capture, not a truncation of ours
                inner = _StderrTap()
                try:
                    return inner.call(fn, *args, interruptible=interruptible)
                finally:
                    inner.close()
            self._busy = True
            try:
                return self._tapped(run, fn, args)
            finally:
                self._busy = False

    def _tapped(self, run, fn, args) -> tuple[Any, str]:
        fd = self._file.fileno()
        self._pass_late()
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        try:
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):
            pass
        saved = os.dup(2)
        try:
            os.dup2(fd, 2)
            try:
                result = run(fn, *args)
            finally:
                os.dup2(saved, 2)
        finally:
            os.close(saved)
            raw = _read_all(fd)
            self._read = len(raw)
            said, other = _split_capture(raw)
            _write_all(2, other)  # other threads' lines, also when the call raised (Ctrl-C)
        return result, said

    def _pass_late(self) -> None:
        """Pass on what came into the capture after it was read: a write another thread
        began while fd 2 still pointed here ends after the restore."""
        fd = self._file.fileno()
        if os.fstat(fd).st_size > self._read:
            _write_all(2, _split_capture(_read_all(fd)[self._read:])[1])
        self._read = 0

    def close(self) -> None:
        if self._file is not None:
            with _FD2_LOCK:
                self._pass_late()
            self._file.close()
            self._file = None


def _read_all(fd: int) -> bytes:
    os.lseek(fd, 0, os.SEEK_SET)
    chunks = []
    while chunk := os.read(fd, 1 << 16):
        chunks.append(chunk)
    return b"".join(chunks)


def _write_all(fd: int, data: bytes) -> None:
    """Write ``data`` to ``fd``; a closed or full stderr loses it, as it would have anyway."""
    try:
        while data:
            data = data[os.write(fd, data):]
    except OSError:
        pass


#: How many times the main thread is waiting in :func:`_interruptibly` (0 or 1): a signal
#: handler that defers Ctrl-C to the end of a frame (``vpaccel.cli.Stop``) reads it to stop at
#: once instead while a live stream sends nothing.
_main_waits = 0


def _interruptibly(fn, *args):
    global _main_waits
    box: dict = {}

    def work():
        try:
            box["result"] = fn(*args)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            box["error"] = exc

    t = threading.Thread(target=work, name="vpaccel-capture", daemon=True)
    t.start()
    main = threading.current_thread() is threading.main_thread()
    _main_waits += main
    try:
        while t.is_alive():
            t.join(0.05)  # a timed join lets KeyboardInterrupt through
    finally:
        _main_waits -= main
    if "error" in box:
        raise box["error"]
    return box["result"]


_OPENCV_PREFIX = re.compile(r"^\[\s*(WARN|ERROR|INFO)[^\]]*\]\s*(global\s+\S+\s+)?")
_FFMPEG_PREFIX = re.compile(r"^\[(\w[\w,.-]*) @ 0x[0-9a-f]+\]\s*")


def _complaint(text: str) -> str:
    """A one-line digest of captured decoder output: ``"mjpeg: overread 8; ..."``."""
    parts = []
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        m = _FFMPEG_PREFIX.match(line)
        line = f"{m.group(1)}: {line[m.end():]}" if m else _OPENCV_PREFIX.sub("", line)
        if line and line not in parts:
            parts.append(line)
    digest = "; ".join(parts)
    return digest if len(digest) <= 240 else digest[:237] + "..."


# ----------------------------------------------------------------------------- images


def _jpeg_truncated(raw: bytes) -> bool:
    """A JPEG (starts with SOI ``FF D8``) without an EOI marker ``FF D9`` after the start of
    its main image's scan: cut. The EOI of an EXIF thumbnail lies inside APP1, before that
    scan, so it does not count; bytes after the EOI (a phone's motion-photo MP4 or ``SEFT``
    block, a tool's trailer) are not damage (the decoder's complaints still are)."""
    if len(raw) < 4 or raw[:2] != b"\xff\xd8":
        return False
    last, scan = 2, None
    for m, _, end in _jpeg_segments(raw):
        last, scan = end, (end if m == 0xDA else scan)
    # in the scan's entropy-coded data an FF byte is stuffed (FF 00): FF D9 there is the EOI;
    # without a scan (the walk stopped at a marker libjpeg does not take): an EOI after that
    return raw.find(b"\xff\xd9", last if scan is None else scan) < 0


#: Largest image (pixels) that :func:`read_image` decodes: 2**28 (268 Mpx, 0.8 GB as BGR;
#: a 200 Mpx phone photo passes). A file whose header declares more is named damaged before
#: any decoding (a 29 kB JPEG that claims 30000x30000 would take 5 GB; OpenCV's own limit,
#: ``CV_IO_MAX_IMAGE_PIXELS``, is 2**30).
MAX_IMAGE_PIXELS = 2 ** 28
#: JPEG 2000's decoder (OpenJPEG) takes ~15 bytes a pixel: its images may have a fifth.
JPEG2000_PIXEL_SHARE = 5
#: Bytes a pixel that the largest image file of MAX_IMAGE_PIXELS may take (four float32
#: channels: a PFM or TIFF): a larger file is named damaged before it is read.
MAX_FILE_BYTES_PER_PIXEL = 16
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # frame headers; not DHT, JPG, DAC


def _jpeg_segments(raw: bytes) -> Iterator[tuple[int, int, int]]:
    """``(marker, start, end)`` of each marker segment of a JPEG, from the one after SOI up
    to and including the first SOS (start of scan; its ``end`` is where the scan's data
    begins). Bytes between segments that are no marker are skipped to the next marker, as
    libjpeg does (a frame header after them is still the frame's); stops at a reserved
    marker (which libjpeg refuses) or at the end of ``raw``."""
    i = 2
    while i + 4 <= len(raw):
        if raw[i] != 0xFF:  # bytes that are no marker: libjpeg skips them to the next FF (with a warning)
            i = raw.find(b"\xff", i)
            if i < 0:
                return
            continue
        m = raw[i + 1]
        if m == 0xFF:  # fill byte
            i += 1
            continue
        if m == 0x00:  # FF 00 is no marker either: libjpeg looks on
            i += 2
            continue
        if 0x02 <= m <= 0xBF:  # a reserved marker: libjpeg stops there too ("Unsupported marker type")
            return
        end = i + 2 if (m == 0x01 or 0xD0 <= m <= 0xD8) else i + 2 + int.from_bytes(raw[i + 2:i + 4], "big")
        if end > len(raw):
            return
        yield m, i, end
        if m == 0xDA:
            return
        i = end


def declared_size(data: bytes | np.ndarray) -> tuple[int, int] | None:
    """``(width, height)`` that an image file's header declares: PNG (IHDR), JPEG (frame
    header), TIFF (first IFD, either byte order), WebP (VP8, VP8L, VP8X), BMP, PNM
    (PBM/PGM/PPM), PFM, PAM, GIF (the screen or its first image), Sun raster, JPEG 2000,
    Radiance HDR and AVIF: every raster format that vpaccel's OpenCV decodes; None for other
    formats or a header that cannot be read."""
    found = _declared(_as_bytes(data))
    return None if found is None else found[:2]


def _as_bytes(data: bytes | np.ndarray) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, (bytearray, memoryview)):
        return bytes(data)
    if isinstance(data, np.ndarray) and data.dtype == np.uint8:
        return np.ascontiguousarray(data).tobytes()
    raise TypeError(f"`data` must be the bytes of an image file (bytes, bytearray or a uint8 array); "
                    f"got {describe(data)}")


def _declared(raw: bytes) -> tuple[int, int, int | None] | None:
    """``(width, height, end)`` from an image's header; ``end`` is the least length the
    header implies the file has (pixel data, strips, chunk sizes), None where it does not
    say (PNG, JPEG, ASCII PNM: their ends are checked otherwise, or not at all)."""
    parse = next((p for magic, p in _HEADERS if raw.startswith(magic)), None)
    if parse is None and raw[4:8] == b"ftyp":  # ISOBMFF: a box size, then the file type
        parse = _isobmff_header
    try:
        return None if parse is None else parse(raw)
    except (IndexError, ValueError):  # a header cut short: the decoder names it
        return None


def _u(raw: bytes, at: int, n: int, order: str = "little") -> int:
    if at + n > len(raw):
        raise IndexError(at)
    return int.from_bytes(raw[at:at + n], order)


def _png_header(raw: bytes) -> tuple[int, int, None] | None:
    if raw[12:16] != b"IHDR":
        return None
    return _u(raw, 16, 4, "big"), _u(raw, 20, 4, "big"), None


def _jpeg_header(raw: bytes) -> tuple[int, int, None] | None:
    for m, i, end in _jpeg_segments(raw):  # (however many segments come before the frame header)
        if m in _JPEG_SOF and end >= i + 9:
            return _u(raw, i + 7, 2, "big"), _u(raw, i + 5, 2, "big"), None
    return None


#: Bytes per value of each TIFF field type (BYTE, ASCII, SHORT, LONG, RATIONAL, SBYTE,
#: UNDEFINED, SSHORT, SLONG, SRATIONAL, FLOAT, DOUBLE, LONG8, SLONG8, IFD8).
_TIFF_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 16: 8, 17: 8, 18: 8}
#: The integer types that libtiff reads a size or an offset from (BYTE, SHORT, LONG, their
#: signed forms, LONG8, SLONG8, IFD8); signed values are read as unsigned (a negative size
#: is then over any limit).
_TIFF_INTEGERS = frozenset({1, 3, 4, 6, 8, 9, 16, 17, 18})


def _tiff_header(raw: bytes) -> tuple[int, int, int] | None:
    """Width and height of the first IFD, and the end of what it points at: its strips or
    tiles, and its values stored outside it (an IFD past the end of the file: its end)."""
    order = "little" if raw[:2] == b"II" else "big"
    ifd = _u(raw, 4, 4, order)
    if ifd + 2 > len(raw):
        return 0, 0, ifd + 2
    n = _u(raw, ifd, 2, order)
    end = ifd + 6 + 12 * n  # the entries and the next IFD's offset
    if end > len(raw):
        return 0, 0, end
    tags: dict = {}
    for e in range(ifd + 2, ifd + 2 + 12 * n, 12):
        tag, kind, count = _u(raw, e, 2, order), _u(raw, e + 2, 2, order), _u(raw, e + 4, 4, order)
        size = _TIFF_SIZES.get(kind, 0)
        at = e + 8 if count * size <= 4 else _u(raw, e + 8, 4, order)
        end = max(end, at + count * size)
        if tag in (256, 257, 273, 279, 324, 325) and kind in _TIFF_INTEGERS and at + count * size <= len(raw):
            tags[tag] = [_u(raw, at + k * size, size, order) for k in range(count)]
    if 256 not in tags or 257 not in tags:
        return None
    starts, counts = tags.get(273) or tags.get(324) or [], tags.get(279) or tags.get(325) or []
    return tags[256][0], tags[257][0], max([end] + [o + c for o, c in zip(starts, counts)])


def _webp_header(raw: bytes) -> tuple[int, int, int] | None:
    if raw[8:12] != b"WEBP":
        return None
    end, chunk = 8 + _u(raw, 4, 4), raw[12:16]
    if chunk == b"VP8 " and raw[23:26] == b"\x9d\x01\x2a":
        return _u(raw, 26, 2) & 0x3FFF, _u(raw, 28, 2) & 0x3FFF, end
    if chunk == b"VP8L" and raw[20:21] == b"\x2f":
        bits = _u(raw, 21, 4)
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1, end
    if chunk == b"VP8X":
        return _u(raw, 24, 3) + 1, _u(raw, 27, 3) + 1, end
    return None


def _bmp_header(raw: bytes) -> tuple[int, int, int | None] | None:
    """BITMAPINFOHEADER and its later and shorter forms (36+ bytes, as OpenCV reads them; a
    negative height is a top-down image) or the OS/2 core header (12). Uncompressed pixels
    end at their offset plus the rows (each padded to 4 bytes); a compressed (RLE) file
    ends at the size it declares."""
    offset, header = _u(raw, 10, 4), _u(raw, 14, 4)
    if header == 12:
        w, h, bpp, compression = _u(raw, 18, 2), _u(raw, 20, 2), _u(raw, 24, 2), 0
    elif header >= 36:
        w, h = _u(raw, 18, 4), abs(int.from_bytes(raw[22:26], "little", signed=True))
        bpp, compression = _u(raw, 28, 2), _u(raw, 30, 4)
    else:
        return None
    if compression in (0, 3, 6):  # BI_RGB, BI_BITFIELDS, BI_ALPHABITFIELDS
        return w, h, offset + (w * bpp + 31) // 32 * 4 * h
    return w, h, _u(raw, 2, 4) or None


_PNM_FIELD = re.compile(rb"(?:\s|#[^\n\r]*[\n\r])*(\d+)")


def _pnm_header(raw: bytes) -> tuple[int, int, int | None] | None:
    """PBM/PGM/PPM (P1-P6): width, height, maxval in ASCII after the magic, comments
    allowed; binary pixels (P4-P6) follow one whitespace byte."""
    kind = raw[1:2]
    if kind not in b"123456" or not kind:
        return None
    fields, at = [], 2
    for _ in range(2 if kind in b"14" else 3):
        m = _PNM_FIELD.match(raw, at)  # (comments and spaces of any length, as OpenCV skips them)
        if m is None:
            return None
        fields.append(int(m.group(1)))
        at = m.end()
    w, h = fields[:2]
    if kind in b"123":
        return w, h, None
    per_row = (w + 7) // 8 if kind == b"4" else w * (3 if kind == b"6" else 1) * (2 if fields[2] > 255 else 1)
    return w, h, at + 1 + per_row * h


def _pfm_header(raw: bytes) -> tuple[int, int, int] | None:
    """PFM (``PF`` colour, ``Pf`` grey): width, height, then the scale (a real number);
    float32 samples follow one whitespace byte."""
    m = _PFM_FIELDS.match(raw, 2, 2 + 4096)
    if m is None:
        return None
    w, h = int(m.group(1)), int(m.group(2))
    return w, h, m.end() + 1 + w * h * 4 * (3 if raw[1:2] == b"F" else 1)


def _pam_header(raw: bytes) -> tuple[int, int, None] | None:
    """PAM (``P7``): ``WIDTH`` and ``HEIGHT`` lines before ``ENDHDR``."""
    head = raw[:raw.find(b"ENDHDR", 0, 4096)]
    w, h = (re.search(rb"(?m)^\s*" + key + rb"\s+(\d+)", head) for key in (b"WIDTH", b"HEIGHT"))
    return (int(w.group(1)), int(h.group(1)), None) if w and h else None


def _gif_header(raw: bytes) -> tuple[int, int, None] | None:
    """GIF: the logical screen, or the first image where it reaches further."""
    w, h = _u(raw, 6, 2), _u(raw, 8, 2)
    at = 13 + (3 << ((raw[10] & 7) + 1) if raw[10] & 0x80 else 0)  # past the global colour table
    while at < len(raw) and raw[at] == 0x21:  # extension blocks before the first image
        at += 2
        while at < len(raw) and raw[at]:
            at += raw[at] + 1
        at += 1
    if at < len(raw) and raw[at] == 0x2C:  # image descriptor: left, top, width, height
        w = max(w, _u(raw, at + 1, 2) + _u(raw, at + 5, 2))
        h = max(h, _u(raw, at + 3, 2) + _u(raw, at + 7, 2))
    return w, h, None


def _ras_header(raw: bytes) -> tuple[int, int, None]:
    """Sun raster: width and height, big-endian, after the magic."""
    return _u(raw, 4, 4, "big"), _u(raw, 8, 4, "big"), None


def _j2k_header(raw: bytes) -> tuple[int, int, None] | None:
    """JPEG 2000: the codestream's SIZ segment (the image area less its offset), bare or in
    a JP2's ``jp2c`` box, found by walking the boxes (however long those before it are);
    the larger of it and the ``ihdr`` box of ``jp2h``."""
    if raw.startswith(b"\xff\x4f\xff\x51"):
        return _siz(raw, 0)
    sizes = []
    for kind, start, end in _jp2_boxes(raw, 0, len(raw)):
        if kind == b"jp2c" and raw.startswith(b"\xff\x4f\xff\x51", start):
            sizes.append(_siz(raw, start))
        elif kind == b"jp2h":
            sizes += [(_u(raw, s + 4, 4, "big"), _u(raw, s, 4, "big"), None)
                      for k, s, _ in _jp2_boxes(raw, start, end) if k == b"ihdr"]
    return max(sizes, key=lambda wh: wh[0] * wh[1]) if sizes else None


def _siz(raw: bytes, at: int) -> tuple[int, int, None]:
    """The image area of the SIZ segment after the SOC marker at ``at``."""
    return _u(raw, at + 8, 4, "big") - _u(raw, at + 16, 4, "big"), \
        _u(raw, at + 12, 4, "big") - _u(raw, at + 20, 4, "big"), None


def _jp2_boxes(raw: bytes, at: int, stop: int) -> Iterator[tuple[bytes, int, int]]:
    """``(type, content start, end)`` of the JP2 boxes from ``at`` to ``stop``."""
    while at + 8 <= stop:
        size, kind, head = _u(raw, at, 4, "big"), raw[at + 4:at + 8], 8
        if size == 1:  # a 64-bit size follows
            size, head = _u(raw, at + 8, 8, "big"), 16
        elif size == 0:  # to the end
            size = stop - at
        if size < head:
            return
        yield kind, at + head, min(at + size, stop)
        at += size


def _hdr_header(raw: bytes) -> tuple[int, int, None] | None:
    """Radiance HDR: the line after the header's first blank line, read as OpenCV's reader
    does (``sscanf(line, "-Y %d +X %d")``: any spaces or tabs, signed numbers)."""
    blank = raw.find(b"\n\n")
    m = None if blank < 0 else _HDR_SIZE.match(raw, blank + 2)
    return None if m is None else (_c_int(m.group(2)), _c_int(m.group(1)), None)


def _c_int(digits: bytes) -> int:
    """A number as ``sscanf("%d")`` stores it in a C int on glibc: read as a 64-bit long
    (saturated), then wrapped to 32 bits (-4294950296 is 17000)."""
    v = min(max(int(digits), -2**63), 2**63 - 1)
    return (v + 2**31) % 2**32 - 2**31


def _isobmff_header(raw: bytes) -> tuple[int, int, None] | None:
    """AVIF (HEIF): the largest ``ispe`` (image spatial extents) property in its first 64 kB."""
    sizes, at = [], raw.find(b"ispe", 0, 1 << 16)
    while at >= 0:
        sizes.append((_u(raw, at + 8, 4, "big"), _u(raw, at + 12, 4, "big")))
        at = raw.find(b"ispe", at + 4, 1 << 16)
    return (*max(sizes, key=lambda wh: wh[0] * wh[1]), None) if sizes else None


_PFM_FIELDS = re.compile(rb"\s+(\d+)\s+(\d+)\s+[-+0-9.eE]+")
_HDR_SIZE = re.compile(rb"-Y\s*([-+]?\d+)\s*\+X\s*([-+]?\d+)")
_JPEG2000 = (b"\x00\x00\x00\x0cjP  \r\n\x87\n", b"\xff\x4f\xff\x51")

_HEADERS = ((b"\x89PNG\r\n\x1a\n", _png_header), (b"\xff\xd8", _jpeg_header), (b"II*\x00", _tiff_header),
            (b"MM\x00*", _tiff_header), (b"RIFF", _webp_header), (b"BM", _bmp_header), (b"PF", _pfm_header),
            (b"Pf", _pfm_header), (b"P7", _pam_header), (b"P", _pnm_header), (b"GIF87a", _gif_header),
            (b"GIF89a", _gif_header), (b"\x59\xa6\x6a\x95", _ras_header), *((m, _j2k_header) for m in _JPEG2000),
            (b"#?RADIANCE", _hdr_header), (b"#?RGBE", _hdr_header))


_NOT_REGULAR = "not a regular file (a FIFO, device or socket)"


def _regular(path: str | os.PathLike) -> bool:
    """Whether ``path`` (links followed) is a regular file: a FIFO, socket or device would
    block its open or read until a writer comes, beyond the reach of Ctrl-C (FFmpeg's open
    of a FIFO named ``cam.mp4`` too). Raises OSError where it cannot be looked at."""
    return stat.S_ISREG(os.stat(path).st_mode)


def read_image(path: str | os.PathLike, *, tap: _StderrTap | None = None) -> tuple[np.ndarray | None, str | None]:
    """Decode an image file as BGR uint8; return ``(image, damaged)``.

    ``damaged`` is None for a clean decode, else the reason: unreadable, not a regular file,
    not decodable, decoder complaints (a cut JPEG decodes to a grey-filled frame with
    libjpeg's "Premature end of JPEG file"), a JPEG without an end-of-image marker after its
    scan, a file shorter than its header declares (BMP, PNM, TIFF, WebP), or a header that
    declares more than :data:`MAX_IMAGE_PIXELS` (not decoded; see :func:`declared_size`).
    A partly decoded image is returned with its reason, never as clean. Bytes changed
    inside a file of the right length pass where the format has no checksum (JPEG, WebP,
    BMP, PNM, TIFF) and the decoder does not complain.
    """
    import cv2

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {describe(path)}")
    if "\0" in os.fsdecode(path):
        raise ValueError(f"`path` must not contain a NUL byte; got {os.fsdecode(path)!r}")
    try:
        if not _regular(path):  # a FIFO would block the read forever
            return None, _NOT_REGULAR + "; not read"
        with open(path, "rb") as f:
            size, most = os.fstat(f.fileno()).st_size, MAX_IMAGE_PIXELS * MAX_FILE_BYTES_PER_PIXEL
            if size > most:
                return None, (f"a file of {size} bytes, over the {most} that an image of vpaccel's limit of "
                              f"{MAX_IMAGE_PIXELS} pixels may take (vpaccel.io.MAX_IMAGE_PIXELS): not read")
            raw = f.read()
    except OSError as exc:
        return None, f"cannot be read: {exc.strerror or exc}"
    except MemoryError:
        return None, "cannot be read: not enough memory for the file"
    if not raw:
        return None, "empty file"
    header = _declared(raw)
    over = _over_limit(raw, header)
    if over:
        return None, over
    own = tap is None
    tap = _StderrTap() if own else tap
    try:
        img, said = tap.call(cv2.imdecode, np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    except cv2.error as exc:  # a header OpenCV refuses (a 74-byte PNG that claims 100000x100000)
        return None, f"not decodable as an image ({_cv_reason(exc)})"
    finally:
        if own:
            tap.close()
    said = _complaint(said)
    cut = _cut(raw, header)
    if cut:
        return img, cut + (f"; {said}" if said else "")
    if img is None:
        return None, "not decodable as an image" + (f" ({said})" if said else "")
    return img, f"decoder: {said}" if said else None


def _over_limit(raw: bytes, header: tuple | None = None) -> str | None:
    """Why ``raw``'s header (:func:`_declared`'s, given or read here) is not decoded: more
    pixels than :data:`MAX_IMAGE_PIXELS` (a fifth of it for JPEG 2000); None when it is not."""
    header = _declared(raw) if header is None else header
    share = JPEG2000_PIXEL_SHARE if raw.startswith(_JPEG2000) else 1
    if header is None or abs(header[0] * header[1]) <= MAX_IMAGE_PIXELS // share:  # (a negative side: no smaller)
        return None
    limit = "" if share == 1 else f" / {share} for JPEG 2000, whose decoder takes ~15 bytes a pixel"
    return (f"its header declares {header[0]}x{header[1]} pixels, over vpaccel's limit of {MAX_IMAGE_PIXELS // share} "
            f"(vpaccel.io.MAX_IMAGE_PIXELS{limit}): damaged or hostile file; not decoded")


def _cut(raw: bytes, header: tuple[int, int, int | None] | None) -> str | None:
    """Why ``raw`` is a cut file, or None: a JPEG without its end-of-image marker, or a
    file shorter than its header declares (a BMP's pixel rows, a PNM's samples, a WebP's
    RIFF size, a TIFF's strips). The decoders of these formats may say nothing."""
    if _jpeg_truncated(raw):
        return "JPEG ends without its end-of-image marker (truncated file)"
    if header is not None and header[2] is not None and header[2] > len(raw):
        return f"file ends after {len(raw)} bytes, before the {header[2]} its header declares (truncated file)"
    return None


def _cv_reason(exc: Exception) -> str:
    """A ``cv2.error`` in a few words, on one line: the failed check, not OpenCV's file path."""
    err = str(getattr(exc, "err", "") or "").strip()
    if "CV_IO_MAX_IMAGE_PIXELS" in err or "CV_IO_MAX_IMAGE_WIDTH" in err or "CV_IO_MAX_IMAGE_HEIGHT" in err:
        return "its header declares a size above OpenCV's limit, CV_IO_MAX_IMAGE_PIXELS: damaged or hostile file"
    text = err or " ".join(str(exc).split())
    return "OpenCV: " + (text if len(text) <= 160 else text[:157] + "...")


# ----------------------------------------------------------------------------- iteration


def iter_frames(sources: Sequence[Source] | Sequence[str], *, timeout_s: float = 10.0,
                max_frames: int | None = None) -> Iterator[Frame]:
    """Yield every :class:`Frame` of ``sources`` in order, damaged ones included.

    Parameters
    ----------
    sources : list of :class:`Source`, or inputs for :func:`expand_sources`
    timeout_s : float
        How long a network stream may take to open and to deliver each frame before it is
        given up (FFmpeg's interrupt callback, ``CAP_PROP_OPEN_TIMEOUT_MSEC`` and
        ``CAP_PROP_READ_TIMEOUT_MSEC``).
    max_frames : int, optional
        Stop each video or stream after this many frames.

    Notes
    -----
    A source that cannot be opened at all gives one record with ``image=None`` and
    ``index=-1``; the iteration goes on with the next source.
    """
    # ~24 days: OpenCV takes the timeouts as int32 milliseconds
    timeout_s = check_number(timeout_s, "timeout_s", positive=True, hi=2e6)
    max_frames = None if max_frames is None else check_int(max_frames, "max_frames", lo=0)
    if isinstance(sources, (str, os.PathLike, Source)):
        sources = [sources]
    if not isinstance(sources, (list, tuple)):
        raise TypeError(f"`sources` must be a list of Source or of inputs for expand_sources; got {describe(sources)}")
    if sources and not all(isinstance(x, Source) for x in sources):
        sources = expand_sources(list(sources))
    tap = _StderrTap()
    try:
        for src in sources:
            if src.kind == "image":
                img, why = read_image(src.target, tap=tap)
                yield Frame(img, src.target, 0, src.name, None, why)
            else:
                yield from _video_frames(src, tap, timeout_s, max_frames)
    finally:
        tap.close()


def _open_capture(src: Source, tap: _StderrTap, timeout_s: float):
    import cv2

    ms = int(max(1.0, timeout_s * 1000))
    # one decoding thread: FFmpeg's frame threads log a damaged frame's complaint while
    # later frames are read, or between reads (untapped), so that frames decoded from it
    # passed as clean (2026-12-22: 4-10 of ~30 changed frames, varying from run to run)
    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms, cv2.CAP_PROP_N_THREADS, 1]
    api = cv2.CAP_FFMPEG if src.kind == "stream" else cv2.CAP_ANY
    if isinstance(src.target, str) and not opencv_name(src.target):
        return None, "cannot be opened (its name is not UTF-8, which OpenCV cannot open; rename it)"
    if src.kind == "video":  # a file; cameras (/dev/video0) and streams are opened as they are
        try:
            if not _regular(src.target):
                return None, _NOT_REGULAR + "; not opened"
            with open(src.target, "rb") as f:
                head = f.read(1 << 20)
        except OSError as exc:
            return None, f"cannot be opened: {exc.strerror or exc}"
        over = _over_limit(head) if _IMAGE_START.match(head) else None  # an image (or MJPEG) under a video's name:
        if over:                                                           # FFmpeg decodes it past read_image's check
            return None, over
    try:
        cap, said = tap.call(cv2.VideoCapture, src.target, api, params, interruptible=src.live)
    except cv2.error as exc:
        return None, f"cannot be opened ({_cv_reason(exc)})"
    if cap.isOpened():
        return cap, None
    said = _complaint(said)
    said = ", ".join(s for s in said.split("; ") if "can't be used to capture by name" not in s) or said
    if src.kind == "stream":
        if "timeout" in said.lower():
            why = f"no answer within {timeout_s:g} s (--timeout); is the stream running and reachable?"
        else:
            why = f"cannot connect ({said or 'FFmpeg could not open it'})"
    elif src.kind == "camera":
        why = f"camera cannot be opened ({said or 'busy, absent, or no permission'})"
    else:
        why = f"cannot be opened as a video ({said or 'unknown format or damaged file'})"
    cap.release()
    return None, why


def _video_frames(src: Source, tap: _StderrTap, timeout_s: float, max_frames: int | None) -> Iterator[Frame]:
    import cv2

    cap, why = _open_capture(src, tap, timeout_s)
    if cap is None:
        yield Frame(None, str(src.target), -1, src.name, None, why, kind=src.kind)
        return
    try:
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if not src.live else 0
        fps = cap.get(cv2.CAP_PROP_FPS)
        fps = float(fps) if 0 < fps < 1000 else None
        pending: Frame | None = None  # one frame of look-ahead: a short read damages the last one
        code = int(cap.get(cv2.CAP_PROP_FOURCC)) & 0xFFFFFFFF
        i, said, damage = 0, "", _Damage(src.name, code.to_bytes(4, "little").decode("latin-1"))
        while max_frames is None or i < max_frames:
            try:
                ok, said = tap.call(cap.read, interruptible=src.live)
            except cv2.error as exc:  # a frame header OpenCV refuses: the source ends here, named
                said, ok = f"decoder: {_cv_reason(exc)}", (False, None)
            ok, img = ok
            said = _complaint(said)
            if not ok:
                break
            if pending is not None:
                yield pending
            t = cap.get(cv2.CAP_PROP_POS_MSEC)
            pending = Frame(img, str(src.target), i, f"{src.name}:{i}", round(t / 1e3, 6) if t >= 0 else None,
                            damage.of(i, said, cap.get(cv2.CAP_PROP_FRAME_TYPE)), fps, src.kind)
            i += 1
        yield from _finish(src, pending, i, count, said, limited=max_frames is not None and i >= max_frames)
    finally:
        cap.release()


_PREDICTED = (80.0, 66.0)  # CAP_PROP_FRAME_TYPE of P and B frames: ord("P"), ord("B")
#: FourCCs of codecs whose "intra" frames depend on earlier ones (FFV1; FFmpeg's HuffYUV).
_STATEFUL_CODECS = frozenset({"FFV1", "FFVH", "HFYU"})


class _Damage:
    """Which frames of one video carry a decoder error's damage.

    A P or B frame is decoded from earlier frames: after a decoder error, the frames up to
    the next intra (I) frame show its damage, so they are damaged too. Decoders may hold a
    frame back (MPEG-4 part 2 reports an error while the frame before it is read), so the
    frame after a complaint is damaged whatever its type; on intra-only codecs (MJPEG)
    that costs one clean frame per error. Codecs that give no frame types (0) stop there.
    Measured on 20 MPEG-4 files (30 frames, three bytes changed each): 226 of the 278
    changed frames are named (18 when only the complaining frames were); the other 52
    decoded without any complaint before them.

    Some codecs call every frame intra but carry their coder's state from frame to frame
    between key frames, which OpenCV does not tell (FFV1, FFmpeg's HuffYUV with adaptive
    tables): after an error there, every later frame of the stream is damaged.
    """

    def __init__(self, name: str, fourcc: str = ""):
        self.name, self.hurt, self.carried = name, None, fourcc.upper() in _STATEFUL_CODECS

    def of(self, i: int, said: str, frame_type: float) -> str | None:
        if said:
            self.hurt = i if self.hurt is None or not self.carried else self.hurt
            return f"decoder: {said}"
        if self.hurt is not None and (self.carried or frame_type in _PREDICTED or i == self.hurt + 1):
            return f"decoded from damaged frames (decoder error at {self.name}:{self.hurt})"
        self.hurt = None
        return None


def _finish(src: Source, last: Frame | None, n: int, count: int, said: str, *, limited: bool) -> Iterator[Frame]:
    """The last frame and what the end of the stream tells: a short read, a failed read."""
    short = not limited and count > 0 and n < count
    if short and Path(str(src.target)).suffix.lower() not in _EXACT_COUNT:
        short = n < count - max(2, round(0.02 * count))  # counts estimated from the duration
    if last is not None:
        if short and last.damaged is None:
            last = dataclasses.replace(last, damaged=f"last frame before the video ended early ({n} of {count} "
                                                     "frames read)")
        yield last
    if short:
        yield Frame(None, str(src.target), n, f"{src.name}:{n}", None, kind=src.kind, damaged=
                    f"video ended after {n} of the {count} frames its container declares "
                    f"(frames {n}..{count - 1} missing: truncated file?)" + (f"; {said}" if said else ""))
    elif n == 0 and not limited:
        yield Frame(None, str(src.target), 0, f"{src.name}:0", None, "gave no frames" + (f" ({said})" if said else ""),
                    kind=src.kind)
    elif said and not limited:
        yield Frame(None, str(src.target), n, f"{src.name}:{n}", None, f"stream stopped: {said}", kind=src.kind)


# ----------------------------------------------------------------------------- writers

WRITE_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
#: Codec for each video extension (all in opencv-python's FFmpeg).
FOURCC = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "XVID", ".webm": "VP80"}


class FrameWriter:
    """Writes annotated frames to one video file, one image file, or a folder.

    Make it with :meth:`plan`, which checks the output path before anything runs. Modes:

    ``"video"`` (``out`` ends in a :data:`FOURCC` extension)
        every frame goes into one video, codec from the extension, at the first source's
        frame rate; frames of another size are resized to the first one's.
    ``"image"`` (``out`` ends in an image extension)
        one image: allowed for a single image source, whose one frame it takes (a second
        frame is an error), or with ``single_image=True``, where it keeps the first frame
        of many (the ``demo`` command's preview).
    ``"folder"`` (anything else without an extension, or an existing folder)
        one PNG per input image, named after its path below the folder it came from, and
        one ``.mp4`` per video or stream; clashing names get ``-2``, ``-3``; an input given
        twice is an error (its output would be written twice).

    Existing files are an error unless ``force``; missing parent folders are created.
    """

    def __init__(self, mode: str, out: Path, targets: dict, fps: float, force: bool = False,
                 first_only: bool = False):
        mode = check_member(mode, "mode", ("video", "image", "folder"))
        fps = check_number(fps, "fps", lo=1e-3, hi=1e4)  # (plan's and write's range)
        self.mode, self.out, self.targets, self.fps, self.force = mode, out, targets, fps, force
        self.first_only = first_only
        self._videos: dict = {}
        self._sizes: dict = {}
        self._written: list = []
        self._taken = {p for p in targets.values()}
        self._closed = False

    @classmethod
    def plan(cls, out: str | os.PathLike, *, force: bool = False, sources: Sequence[Source] | None = None,
             single_image: bool = False, fps: float = 30.0) -> "FrameWriter":
        """Check ``out`` (the ``--out`` option) and decide where every source's frames go.

        Raises ``ValueError`` naming ``--out`` for an unknown extension, an image file for
        several frames, files that exist (without ``force``), or, for a folder, an input
        given twice.
        """
        if not isinstance(out, (str, os.PathLike)):
            raise TypeError(f"`--out` must be a path; got {describe(out)}")
        force, single_image = check_flag(force, "force"), check_flag(single_image, "single_image")
        fps = check_number(fps, "fps", lo=1e-3, hi=1e4)
        path = check_out(out, [], sources=sources)  # the empty path and the type; the files below
        suffix = path.suffix.lower()
        if suffix in FOURCC and not path.is_dir():
            mode, targets = "video", {}
        elif suffix in WRITE_IMAGE_SUFFIXES and not path.is_dir():
            if not single_image and (sources is None or len(sources) != 1 or sources[0].kind != "image"):
                raise ValueError(f"`--out` {str(path)!r} is one image, but the input has several frames: give a "
                                 f"folder or a video file ({', '.join(FOURCC)})")
            mode, targets = "image", {}
        elif suffix and not path.is_dir() and not suffix[1:].isdigit():
            raise ValueError(f"`--out` {str(path)!r}: unknown extension {suffix!r}; give a folder, a video "
                             f"({', '.join(FOURCC)}) or an image ({', '.join(WRITE_IMAGE_SUFFIXES)})")
        else:
            if path.exists() and not path.is_dir():
                raise ValueError(f"`--out` {str(path)!r} is a file, not a folder")
            mode, targets = "folder", _folder_targets(path, sources or [])
        check_out(path, [path] if mode != "folder" else list(targets.values()), force=force, sources=sources)
        return cls(mode, path, targets, fps, force, first_only=single_image)

    def write(self, source: str, image: np.ndarray, *, name: str, fps: float | None = None) -> None:
        """Add one annotated frame of ``source`` (its target string) named ``name``.

        ``image``: uint8 (H, W), (H, W, 3) BGR or (H, W, 4) BGRA, not empty; a video gets
        it as BGR (resized to the video's first frame size).

        Raises
        ------
        ValueError
            After :meth:`close` (the finished files are never reopened), a bad ``image``, or
            a second frame for one image (unless planned with ``single_image=True``).
        """
        import cv2

        if self._closed:  # reopening would truncate the finished video
            raise ValueError(f"this FrameWriter for {str(self.out)!r} is closed; plan a new one to write more")
        if not isinstance(name, str):
            raise TypeError(f"`name` must be a str; got {describe(name)}")
        try:
            hash(source)  # the key of its output
        except TypeError:
            raise TypeError(f"`source` must be its source's target (a str or int); got {describe(source)}") from None
        if fps is not None:
            fps = check_number(fps, "fps", lo=1e-3, hi=1e4)
        want = "`image` must be a uint8 numpy array (H, W), (H, W, 3) or (H, W, 4), not empty"
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
            raise TypeError(f"{want}; got {describe(image)}")
        if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (3, 4)) or 0 in image.shape:
            raise ValueError(f"{want}; got shape {image.shape}")
        if self.mode == "image":
            if self._written and not self.first_only:  # silently dropped, it would be lost
                raise ValueError(f"`--out` {str(self.out)!r} is one image and holds a frame already; plan a "
                                 "folder or a video for several frames")
            if not self._written:
                self._imwrite(self.out, image)
            return
        if self.mode == "folder" and (source not in self.targets or self.targets[source].suffix == ".png"):
            target = self.targets.get(source)
            if target is None:  # a source not planned for: its name is checked now
                target = check_out(self._unique(self.out / (_safe_name(name) + ".png")), force=self.force)
            self._imwrite(target, image)
            return
        key = "all" if self.mode == "video" else source
        if image.ndim == 2 or image.shape[2] == 4:  # a video takes BGR
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR if image.ndim == 2 else cv2.COLOR_BGRA2BGR)
        vw = self._videos.get(key)
        if vw is None:
            target = self.out if self.mode == "video" else self.targets[source]
            vw = self._videos[key] = self._open_video(target, image.shape[1], image.shape[0], fps or self.fps)
            self._sizes[key] = (image.shape[1], image.shape[0])
        if (image.shape[1], image.shape[0]) != self._sizes[key]:
            image = cv2.resize(image, self._sizes[key], interpolation=cv2.INTER_AREA)
        vw.write(np.ascontiguousarray(image))

    def close(self) -> list[str]:
        """Finish the videos; return every path written. Writing after this is an error;
        closing again returns the same paths."""
        self._closed = True
        for vw in self._videos.values():
            vw.release()
        self._videos.clear()
        return [str(p) for p in self._written]

    def _unique(self, p: Path) -> Path:
        base, k = p, 2
        while p in self._taken:
            p = base.with_name(f"{base.stem}-{k}{base.suffix}")
            k += 1
        self._taken.add(p)
        return p

    def _imwrite(self, path: Path, image: np.ndarray) -> None:
        import cv2

        path.parent.mkdir(parents=True, exist_ok=True)
        if not opencv_name(path) or not cv2.imwrite(str(path), image):
            raise OSError(f"`--out`: could not write the image {str(path)!r}")
        self._written.append(path)

    def _open_video(self, path: Path, w: int, h: int, fps: float):
        import cv2

        path.parent.mkdir(parents=True, exist_ok=True)
        code = FOURCC[path.suffix.lower()]
        if not opencv_name(path):
            raise OSError(f"`--out`: could not open {ascii(str(path))} for writing: not a UTF-8 name")
        tap = _StderrTap()  # FFmpeg's chatter about tags it remaps is not the user's business
        try:
            vw, _ = tap.call(cv2.VideoWriter, str(path), cv2.VideoWriter_fourcc(*code), float(fps), (w, h))
        finally:
            tap.close()
        if not vw.isOpened():
            raise OSError(f"`--out`: could not open {str(path)!r} for writing with codec {code} at {w}x{h} "
                          f"(the first frame's size)")
        self._written.append(path)
        return vw


def check_out(out: str | os.PathLike, files: Sequence[Path] | None = None, *, force: bool = False,
              sources: Sequence[Source] | None = None, option: str = "--out") -> Path:
    """Check an output path before anything runs; return it as a :class:`Path`.

    The one rule of every command's ``--out`` (``detect``, ``demo``, ``track``, ``fly``):
    an empty path is refused, a file that is one of the inputs is refused (compared by
    device and inode, so that a symlink or a hard link to an input is caught too), an
    existing file is refused unless ``force``, a FIFO, socket or device always, and so is a folder that cannot be written
    (before the run, not after it).

    Parameters
    ----------
    out : str or os.PathLike
        The option's value.
    files : sequence of Path, optional
        The files that will be written (a folder's contents); default ``[out]``.
    force : bool
        Overwrite existing files (never an input).
    sources : sequence of :class:`Source`, optional
        The inputs; live ones (streams, cameras) are not files.
    option : str
        The option named in the messages.

    Raises
    ------
    TypeError
        ``out`` is not a path.
    ValueError
        Naming ``option``: an empty path, an input, existing files without ``force``, a
        FIFO, socket or device (even with ``force``), or a folder that cannot be written.
    """
    if not isinstance(out, (str, os.PathLike)):
        raise TypeError(f"`{option}` must be a path; got {describe(out)}")
    if not os.fspath(out):
        raise ValueError(f"`{option}` must not be empty; got ''")
    if isinstance(out, str) and out == "-":  # for a source, '-' is stdin; a Path('-') is a name
        raise ValueError(f"`{option}` '-' is not an output (frames are not written to stdout); give a file or "
                         "folder name (for a folder named '-': './-')")
    path = Path(os.fspath(out))
    files = [path] if files is None else list(files)
    bad = [p for p in files if not opencv_name(p)]
    if bad:
        raise ValueError(f"`{option}`: {ascii(str(bad[0]))} is not a UTF-8 name, which OpenCV cannot write; "
                         f"choose another name")
    inputs = {_inode(str(s.target)) for s in sources or [] if not s.live} - {None}
    mine = [p for p in files if _inode(p) in inputs]
    if mine:
        raise ValueError(f"`{option}` would overwrite its own input {str(mine[0])!r}; choose another name or folder")
    for p in [path, *files]:
        _check_name_lengths(p, option)
    folders = [p for p in files if p.is_dir()]
    if folders:  # --force overwrites files, never a folder (the write would fail mid-run)
        raise ValueError(f"`{option}`: {str(folders[0])!r} is a folder where a file is to be written; "
                         "move it or choose another name")
    odd = [p for p in files if os.path.exists(p) and not _regular(p)]
    if odd:  # --force or not: the open of a FIFO waits for a reader, beyond the reach of signals
        raise ValueError(f"`{option}`: {str(odd[0])!r} is {_NOT_REGULAR}, where a file is to be written; "
                         "choose another name")
    clash = [p for p in files if os.path.lexists(p)]
    if clash and not force:
        raise ValueError(f"`{option}`: {str(clash[0])!r} exists" + (f" (and {len(clash) - 1} more)" if len(clash) > 1
                                                                     else "") + "; pass --force to overwrite")
    for folder in {p.parent for p in files}:
        _check_writable(folder, option)
    return path


def _check_name_lengths(path: Path, option: str) -> None:
    """Refuse, before a run, a path with a part longer than its file system allows (255
    bytes on most), which would fail only at the first frame's write."""
    base = path
    while not os.path.lexists(base) and base != base.parent:
        base = base.parent
    try:
        limit = os.pathconf(base if base.is_dir() else base.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    for part in path.parts:
        if len(os.fsencode(part)) > limit:
            raise ValueError(f"`{option}`: the name {part[:40]!r}... is {len(os.fsencode(part))} bytes long, over "
                             f"the {limit} its file system allows; choose a shorter name")


def _check_writable(folder: Path, option: str) -> None:
    """Refuse, before a run, an output folder that cannot be made or written (``/proc``,
    a read-only mount, a file where a folder should be): its nearest existing ancestor
    must be a folder that takes a new file (tried: root may write where ``os.access``
    says so, yet ``/proc`` refuses)."""
    base = folder
    while not os.path.lexists(base) and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"`{option}`: {str(base)!r} is not a folder, so {str(folder)!r} cannot be made")
    try:
        tempfile.TemporaryFile(dir=base).close()
    except OSError as exc:
        raise ValueError(f"`{option}`: cannot write in {str(base)!r} ({exc.strerror or exc})") from None


def opencv_name(path: str | os.PathLike) -> bool:
    """Whether OpenCV can be given ``path`` by name: its C++ side takes UTF-8, and a name
    that is not (undecodable bytes, kept by Python as lone surrogates) crashes the process
    inside ``cv2.VideoCapture``/``VideoWriter``/``imwrite``."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _inode(path: str | os.PathLike) -> tuple[int, int] | None:
    """(device, inode) of the file ``path`` names (links followed), None if there is none."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def _safe_name(name: str) -> str:
    """A relative file path from a frame or source name (no ``..``, no absolute part)."""
    parts = [p for p in re.split(r"[\\/]+", name.replace(":", "_")) if p not in ("", ".", "..")]
    return "/".join(parts) or "frame"


def _folder_targets(folder: Path, sources: Sequence[Source]) -> dict:
    targets: dict = {}
    taken: set = set()
    for s in sources:
        key = str(s.target)
        if key in targets:  # its frames would be written over its own output
            raise ValueError(f"`--out` folder {str(folder)!r}: the input {key!r} is given twice, so its output "
                             f"{str(targets[key])!r} would be written twice; give each input once")
        stem = _safe_name(s.name)
        stem = stem.rsplit(".", 1)[0] if "." in stem.rsplit("/", 1)[-1] else stem
        p = folder / (stem + (".png" if s.kind == "image" else ".mp4"))
        base, k = p, 2
        while p in taken:
            p = base.with_name(f"{base.stem}-{k}{base.suffix}")
            k += 1
        taken.add(p)
        targets[key] = p
    return targets


def frame_count(source: Source | str | os.PathLike) -> int | None:
    """The number of frames ``source`` declares (1 for an image), None when unknown.
    ``source``: a :class:`Source`, or one input for :func:`expand_sources` that names one."""
    if isinstance(source, (str, os.PathLike)):
        found = expand_sources([source])
        if len(found) != 1:
            raise ValueError(f"`source` must name one image, video or stream; {os.fsdecode(source)!r} gives "
                             f"{len(found)}")
        source = found[0]
    if not isinstance(source, Source):
        raise TypeError(f"`source` must be a Source or a path; got {describe(source)}")
    if source.kind == "image":
        return 1
    if source.live:
        return None
    if not opencv_name(str(source.target)):
        return None
    try:
        if not _regular(source.target):  # its open would block (a FIFO); iter_frames names it
            return None
    except OSError:
        return None
    import cv2

    tap = _StderrTap()
    try:
        cap, _ = tap.call(cv2.VideoCapture, str(source.target))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
        cap.release()
    finally:
        tap.close()
    return n if n > 0 else None

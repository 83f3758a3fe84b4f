"""Frame sources: an image file, a folder of images, a video file or a camera index."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

__all__ = ["IMAGE_SUFFIXES", "frames_from"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def frames_from(source: str | os.PathLike | int) -> Iterator[tuple[str, np.ndarray]]:
    """Yield ``(name, BGR uint8 frame)`` from a source.

    ``source``: an image file, a folder (its images in name order), a video file, or a
    camera index (an int, or a string of digits) opened with ``cv2.VideoCapture``.
    Raises ``ValueError`` naming the source when it cannot be read.
    """
    if isinstance(source, int) or (isinstance(source, str) and source.isdigit()):
        yield from _video(int(source), f"camera{int(source)}")
        return
    path = Path(source)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise ValueError(f"`source` folder {str(path)!r} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        for p in files:
            yield p.name, _image(p)
        return
    if not path.exists():
        raise ValueError(f"`source` {str(path)!r} does not exist")
    if path.suffix.lower() in IMAGE_SUFFIXES:
        yield path.name, _image(path)
        return
    yield from _video(str(path), path.name)


def _image(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"`source` {str(path)!r} could not be read as an image")
    return img


def _video(src, name: str) -> Iterator[tuple[str, np.ndarray]]:
    cap = cv2.VideoCapture(src)
    if not cap.isOpened():
        raise ValueError(f"`source` {src!r} could not be opened as a video or camera")
    i = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield f"{name}:{i}", frame
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise ValueError(f"`source` {src!r} gave no frames")

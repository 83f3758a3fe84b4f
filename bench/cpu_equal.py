"""Snapshot every detection of the CPU path, or compare it with a snapshot, bit for bit.

For each frame of the folders given (YUD-style folders of one sub-folder per photo, or
folders of ``.png``/``.jpg`` frames) and for each frame set, ``Detector.detect`` with
``backend="reference"`` (preset ``default``); with ``--crop169`` each photo is also cut to
16:9 (the middle 640x360 rows of a 640x480 photo, generally the centred 16:9 band) and
resized to 576x324 with ``INTER_AREA`` (the issue's frame size; the frames are made in
memory, never written). Saved per frame: the VP, ``vp_h``, lines, votes, inliers,
confidence, ``sigma_px`` and the segments' arrays. ``--camera F,CX,CY`` (pixels of the
frames as read) runs every frame with that camera (the VP's Manhattan step), the 16:9 cut
with the same camera cut and scaled.

    OPENBLAS_NUM_THREADS=1 python bench/cpu_equal.py save SNAP.npz FOLDER [FOLDER ...] [--crop169]
    OPENBLAS_NUM_THREADS=1 python bench/cpu_equal.py check SNAP.npz FOLDER [FOLDER ...] [--crop169]
        [--camera F,CX,CY]

``check`` prints the frames whose outputs differ in any bit (NaN equal to NaN) and exits
1 if there is one. With ``--tol PX`` the VP (``vp``, ``vp_h``) may differ by up to ``PX``
and ``confidence``, ``sigma_px`` by ``--rtol`` relative (default 1e-12), NaN where NaN (the
same frames without a VP); every other array still bit for bit. ``check`` then prints the
largest differences over the frames.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys

import numpy as np


def frames(folders, crop169: bool, camera=None):
    """(name, BGR image, K or None) of every frame of ``folders``, and its 16:9 576x324 cut;
    ``camera``: (f, cx, cy) of the frames as read."""
    import cv2

    for folder in folders:
        sub = [d for d in sorted(os.listdir(folder)) if os.path.isdir(os.path.join(folder, d))]
        if sub:
            names = [f for d in sub for f in sorted(glob.glob(os.path.join(folder, d, "*.jpg")))]
        else:
            names = sorted(glob.glob(os.path.join(folder, "*.png")) + glob.glob(os.path.join(folder, "*.jpg")))
        for f in names:
            img = cv2.imread(f)
            key = os.path.basename(f)
            yield key, img, None if camera is None else _k(*camera)
            if crop169 and img.shape[1] * 9 != img.shape[0] * 16:
                yield key + "@576x324", crop_169(img), None if camera is None else crop_169_camera(camera, img.shape)


def crop_169(img: np.ndarray, size=(576, 324)) -> np.ndarray:
    """The centred 16:9 band of ``img`` resized to ``size`` (w, h) by ``INTER_AREA``."""
    import cv2

    h, w = img.shape[:2]
    if w * 9 < h * 16:
        hh = w * 9 // 16
        img = img[(h - hh) // 2:(h - hh) // 2 + hh]
    else:
        ww = h * 16 // 9
        img = img[:, (w - ww) // 2:(w - ww) // 2 + ww]
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA)


def _k(f: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def crop_169_camera(camera, shape, size=(576, 324)) -> np.ndarray:
    """K of :func:`crop_169`'s frame of an image of ``shape`` taken with ``camera`` (f, cx,
    cy): the band's offset, then the resize's scale (pixel centres: x' = (x + 0.5) s - 0.5)."""
    f, cx, cy = camera
    h, w = shape[:2]
    x0, y0, ww = (0, (h - w * 9 // 16) // 2, w) if w * 9 < h * 16 else ((w - h * 16 // 9) // 2, 0, h * 16 // 9)
    s = size[0] / ww
    return _k(f * s, (cx - x0 + 0.5) * s - 0.5, (cy - y0 + 0.5) * s - 0.5)


def fields(det) -> dict:
    """The arrays of a Detection to compare (every result, no timings)."""
    out = {"vp": np.array(det.vp if det.vp is not None else (np.nan, np.nan), np.float64),
           "vp_h": np.array(det.vp_h if det.vp_h is not None else (np.nan,) * 3, np.float64),
           "lines": det.lines, "votes": det.votes, "inliers": det.inliers,
           "confidence": np.float64(det.confidence),
           "sigma": np.float64(np.nan if det.sigma_px is None else det.sigma_px)}
    seg = det.segments
    if seg is not None:
        for name, v in seg._asdict().items():
            out["seg." + name] = np.asarray(v)
    return out


def snapshot(folders, crop169: bool, camera=None) -> dict:
    import cv2

    import vpaccel

    cv2.setNumThreads(1)
    res, dets = {}, {}
    for key, img, K in frames(folders, crop169, camera):
        key_k = (img.shape, None if K is None else K.tobytes())
        det = dets.setdefault(key_k, vpaccel.Detector(img.shape, backend="reference", camera=K))
        for name, v in fields(det.detect(img)).items():
            res[f"{key}|numpy|{name}"] = np.asarray(v)  # ("numpy": the key of older snapshots)
    return res


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape, dtype and bits (NaN equal to NaN of the same bits)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


#: The results that ``--tol`` (absolute, pixels) and ``--rtol`` (relative) apply to.
TOL_ABS = ("vp", "vp_h")
TOL_REL = ("confidence", "sigma")


def close(a: np.ndarray, b: np.ndarray, tol: float, rel: bool) -> tuple[bool, float]:
    """Within ``tol`` (absolute, or relative to ``|a|``), NaN where NaN, and the difference."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False, np.inf
    d = np.abs(a - b)[~np.isnan(a)]
    if rel:
        d = d / np.maximum(np.abs(a[~np.isnan(a)]), np.finfo(np.float64).tiny)
    dmax = float(d.max()) if d.size else 0.0
    return dmax <= tol, dmax


def compare(old: dict, res: dict, tol: float | None, rtol: float) -> tuple[list, dict]:
    """The (frame, mode) keys whose results differ, and the largest difference of each result
    that ``tol`` applies to (with ``tol``)."""
    bad, worst = set(), {}
    for k in set(old) | set(res):
        name = k.rsplit("|", 1)[1]
        if k not in old or k not in res:
            ok = False
        elif tol is not None and name in TOL_ABS + TOL_REL:
            ok, d = close(old[k], res[k], tol if name in TOL_ABS else rtol, name in TOL_REL)
            worst[name] = max(worst.get(name, 0.0), d)
        else:
            ok = same(old[k], res[k])
        if not ok:
            bad.add(k.rsplit("|", 1)[0])
    return sorted(bad), worst


def parse_camera(ap: argparse.ArgumentParser, text: str | None) -> tuple | None:
    """``--camera F,CX,CY`` as three floats (None without)."""
    if text is None:
        return None
    try:
        camera = tuple(float(v) for v in text.split(","))
    except ValueError:
        camera = ()
    if len(camera) != 3:
        ap.error(f"--camera must be F,CX,CY; got {text!r}")
    return camera


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("save", "check"))
    ap.add_argument("snapshot")
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--crop169", action="store_true", help="also the 16:9 cut of each photo at 576x324")
    ap.add_argument("--camera", default=None, help="F,CX,CY: the frames' camera (pixels of the frames as read)")
    ap.add_argument("--tol", type=float, default=None, help="check: the VP may differ by this many pixels")
    ap.add_argument("--rtol", type=float, default=1e-12, help="check with --tol: confidence, sigma_px relative")
    args = ap.parse_args(argv)
    res = snapshot(args.folders, args.crop169, parse_camera(ap, args.camera))
    nframes = len({k.split("|")[0] for k in res})
    if args.what == "save":
        np.savez_compressed(args.snapshot, **res)
        print(f"saved {len(res)} arrays of {nframes} frames to {args.snapshot}")
        return 0
    old = dict(np.load(args.snapshot))
    bad, worst = compare(old, res, args.tol, args.rtol)
    for k in bad:
        print("DIFFERENT:", k)
    if worst:
        print("largest differences:", ", ".join(f"{k} {v:.3g}{' (relative)' if k in TOL_REL else ''}"
                                                for k, v in sorted(worst.items())))
    print(f"{nframes} frames, {len(res)} arrays: {len(bad)} (frame, mode) results differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

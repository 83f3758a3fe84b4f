"""Run the public peer ``lu-vp-detect`` over images and print its VPs as JSON lines.

Runs inside the peer's own environment (``bench/peers/setup_lu_vp_detect.sh`` makes
``.venv-peers/``), never the project's: it imports nothing from vpaccel.

Input (stdin, or the file named by the first argument), JSON::

    {"images": [{"path": "a.jpg", "focal": 674.9, "pp": [306.5, 250.5]}, ...],
     "length_thresh": 30, "seed": 0}

``focal`` and ``pp`` are optional (the peer's defaults are 1500 px and the image centre).
Output, one JSON object per image on stdout::

    {"path": ..., "vp": [x, y] or null, "vps_2d": [[x, y] x 3], "vps_3d": [[x, y, z] x 3],
     "forward": k, "ms": t, "error": null or "message"}

``vp`` is the peer's VP whose 3-D direction is nearest the optical axis (largest |z|), the
same rule that picks YUD's forward VP; ``ms`` is the time of ``find_vps`` alone (the image is
read before the clock starts).

OpenCV 5 returns LSD's segments as (N, 4) where the peer (written for OpenCV 4) expects
(N, 1, 4) and takes ``lines[:, 0]``: this adapter wraps ``cv2.createLineSegmentDetector`` so
that ``detect`` gives (N, 1, 4) again (and an empty (0, 1, 4) for no segment). The peer's
files are not touched.
"""

from __future__ import annotations

import json
import sys
import time

import cv2
import numpy as np


class _LSDShape:
    """An LSD whose ``detect`` returns OpenCV 4's (N, 1, 4) float32 segments."""

    def __init__(self, lsd):
        self._lsd = lsd

    def detect(self, image, *args, **kwargs):
        out = list(self._lsd.detect(image, *args, **kwargs))
        lines = out[0]
        lines = np.zeros((0, 1, 4), np.float32) if lines is None else np.asarray(lines, np.float32).reshape(-1, 1, 4)
        out[0] = lines
        return tuple(out)

    def __getattr__(self, name):
        return getattr(self._lsd, name)


def _patch_cv2() -> None:
    create = cv2.createLineSegmentDetector
    if getattr(create, "_vpaccel_wrapped", False):
        return

    def wrapped(*args, **kwargs):
        return _LSDShape(create(*args, **kwargs))

    wrapped._vpaccel_wrapped = True
    cv2.createLineSegmentDetector = wrapped


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    spec = json.load(open(argv[0]) if argv else sys.stdin)
    _patch_cv2()
    from lu_vp_detect import VPDetection  # after the patch: the peer looks cv2 up at call time

    length_thresh = float(spec.get("length_thresh", 30))
    seed = spec.get("seed", 0)
    cv2.setNumThreads(int(spec.get("threads", 1)))
    for item in spec["images"]:
        rec = {"path": item["path"], "vp": None, "vps_2d": None, "vps_3d": None, "forward": None,
               "ms": None, "error": None}
        try:
            img = cv2.imread(item["path"], cv2.IMREAD_COLOR)
            if img is None:
                raise OSError(f"cannot read {item['path']!r}")
            kw = {"length_thresh": length_thresh, "seed": seed}
            if item.get("focal") is not None:
                kw["focal_length"] = float(item["focal"])
            if item.get("pp") is not None:
                kw["principal_point"] = np.array(item["pp"], dtype=np.float64)
            vd = VPDetection(**kw)
            t0 = time.perf_counter()
            vps = vd.find_vps(img)
            rec["ms"] = (time.perf_counter() - t0) * 1e3
            v2 = np.asarray(vd.vps_2D, dtype=np.float64)
            v3 = np.asarray(vps, dtype=np.float64)
            k = int(np.argmax(np.abs(v3[:, 2])))
            rec.update(vps_2d=v2.tolist(), vps_3d=v3.tolist(), forward=k)
            if np.isfinite(v2[k]).all():
                rec["vp"] = v2[k].tolist()
        except Exception as exc:  # one bad image must not end the run
            rec["error"] = f"{type(exc).__name__}: {exc}"
        print(json.dumps(rec), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

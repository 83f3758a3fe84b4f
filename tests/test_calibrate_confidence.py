"""bench/calibrate_confidence.py's photo-like kind of render, against the renderer's own
exact ground truth: the lens distortion applied to a render must move the VP where the
renderer puts it for a camera with that lens, and give the same picture."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
import calibrate_confidence as C  # noqa: E402
from eval_accuracy import render_frames  # noqa: E402

while str(BENCH) in sys.path:
    sys.path.remove(str(BENCH))

W, H = 192, 108


def _render(camera, pose):
    from vpaccel.sim.render import Corridor, render

    return render(Corridor(width=1.8, height=2.6, seed=3), camera, pose, device="cpu", supersample=2)


@pytest.mark.parametrize("k1", [-0.12, 0.03])
def test_lens_moves_the_vp_where_the_renderer_puts_it(k1):
    from vpaccel.camera import Camera, Pose

    pose = Pose.from_degrees(x=3.0, y=0.2, z=1.2, yaw=9.0, pitch=-4.0, roll=3.0)
    cam = Camera.ardrone2(W, H)
    plain = _render(cam, pose)
    img, gt, out_cam = C.lens(np.ascontiguousarray(plain.image[..., :3]), tuple(plain.truth.vp_distorted), cam.K, k1)
    assert out_cam.k1 == k1 and (k1 >= 0 or out_cam.fx > cam.fx)  # a barrel lens is zoomed to fill the frame
    truth = _render(out_cam, pose)  # the renderer's own lens model for that camera
    np.testing.assert_allclose(gt, truth.truth.vp_distorted, atol=1e-6)
    ref = np.asarray(truth.image[..., :3], np.float64)
    diff = np.abs(img.astype(np.float64) - ref)[4:-4, 4:-4]  # the border is reflected, not seen
    assert np.median(diff) < 2.0 and diff.mean() < 4.0, (np.median(diff), diff.mean())


def test_photo_like_keeps_the_frame_and_moves_only_what_it_says():
    frames, why = render_frames(2, width=W, height=H, seed=11, supersample=1, device="cpu")
    if why:
        pytest.skip(why)
    rng = np.random.default_rng(0)
    for f in frames:
        g = C.photo_like(f, rng)
        assert g.image.shape == f.image.shape and g.image.dtype == np.uint8
        assert g.id.endswith("-photo") and "photo-like" in g.tags
        assert np.all(np.isfinite(g.gt_px)) and g.K.shape == (3, 3)



def test_negative_samples_are_errors_and_tabled_by_kind():
    """Every sample of a frame without a corridor is "not within 3 px" (an infinite error),
    with its VP or without; the table has a row per kind and preset and the shares agree."""
    from vpaccel.confidence import MODEL
    from vpaccel.sim.negatives import NEGATIVE_KINDS

    frames = C.negative_set(8, 1)
    assert [f.group for f in frames] == list(NEGATIVE_KINDS)
    assert all(f.gt_px is None and f.K.shape == (3, 3) for f in frames)
    rows = C._samples(frames)
    assert len(rows) == 4 * len(frames) and all(np.isinf(r[1]) for r in rows)
    text = C.negative_table("t", frames, rows, MODEL)
    body = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(body) == 2 * (len(frames) + 1)  # each kind once a preset, and "all"
    found = np.mean([r[0] is not None for r in rows if r[3] == "default"])
    assert [b for b in body if b[0] == "| all" and b[1] == "default"][0][3] == f"{found:.3f}"

"""Presets are checked once, when made: a bad field fails there, naming the field."""

import dataclasses

import pytest

from vpaccel.stages import PRESETS, Preset


@pytest.mark.parametrize("field, value, err", [
    ("edges", "canny", ValueError), ("hough", "probabilistic", ValueError), ("vp", "median", ValueError),
    ("max_lines", 0, ValueError), ("max_lines", 2.5, TypeError), ("gauss_ksize", 4, ValueError),
    ("median_ksize", 2, ValueError), ("r", -1.0, ValueError), ("gate_deg", 120.0, ValueError),
    ("peak_threshold", 0, ValueError), ("seg_min_fill", 1.5, ValueError), ("work_width", 0, ValueError),
    ("edge_threshold", float("nan"), ValueError), ("name", "", ValueError),
])
def test_bad_field_is_named(field, value, err):
    with pytest.raises(err, match=f"`{field}`"):
        dataclasses.replace(PRESETS["default"], **{field: value})


def test_segments_need_the_dual_hough():
    with pytest.raises(ValueError, match="`segments`"):
        Preset("x", hough="polar", segments=True)


def test_the_shipped_presets_and_their_variants_are_valid():
    for p in PRESETS.values():
        assert dataclasses.replace(p, name=p.name + "-copy") != p
    assert Preset("off", median_ksize=0, gauss_ksize=1, gate_deg=None).gate_deg is None


def test_regression_thesis_level_0_backends_agree_on_a_flat_frame():
    """Regression (hostile s7 #5): a valid preset with ``thesis_level=0`` gave 62 lines and
    a VP on the reference backend and nothing on Warp for a uniform grey frame."""
    import numpy as np

    import vpaccel

    p = dataclasses.replace(PRESETS["thesis"], thesis_level=0)
    flat = np.full((324, 576, 3), 128, np.uint8)
    ref = vpaccel.detect(flat, preset=p, backend="reference")
    warp = vpaccel.detect(flat, preset=p, backend="warp", device="cpu")
    assert ref.vp is None and warp.vp is None and len(ref.lines) == len(warp.lines) == 0

"""The benchmark harness's arithmetic and tables (``vpaccel.bench``), eq. 5.1, ``vpaccel bench``.

No test here asserts a time: tables are built from made-up records, and the timed code
runs only to check that its checks can fail.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from vpaccel import bench as B
from vpaccel.bench import Record

# ----------------------------------------------------------------------------- eq. 5.1


def test_safe_speed_reproduces_the_thesis():
    """Chapter 5.3: margin 0.75 - 0.275 - 0.05 = 0.425 m; dT = 10 (t_img + t_link).

    80 + 50 ms -> 1.3 s -> 26 deg, sin 0.43837 -> 0.96950 ("1 m/s");
    11.43 + 50 ms -> 0.6143 s -> 12.286 deg, sin 0.21279 -> 1.99726 ("about 2 m/s");
    30.21 ms on board -> 0.3021 s -> 6.042 deg, sin 0.10526 -> 4.03772 ("about 4 m/s").
    """
    assert B.safe_speed(0.080, 0.050) == pytest.approx(0.96950, rel=1e-4)
    assert B.safe_speed(0.01143, 0.050) == pytest.approx(1.99726, rel=1e-4)
    assert B.safe_speed(0.03021) == pytest.approx(4.03772, rel=1e-4)
    for _, t_img, t_link, quoted in B.THESIS_SAFE_SPEED:
        assert round(B.safe_speed(t_img, t_link)) == quoted


def test_safe_speed_parameters():
    # 10 ms + 50 ms link: dT 0.6 s -> 12 deg; a 2 m corridor: margin 1 - 0.275 - 0.05 = 0.675 m
    assert B.safe_speed(0.010, 0.050, corridor_width=2.0) == pytest.approx(0.675 / math.sin(math.radians(12)))
    # one command per frame instead of ten: 60 ms -> 1.2 deg
    assert B.safe_speed(0.010, 0.050, cycles=1) == pytest.approx(0.425 / math.sin(math.radians(1.2)))
    assert B.safe_speed(0.0) == math.inf
    # the drift angle is capped at 90 degrees (sin would fall again): the margin itself
    assert B.safe_speed(10.0) == pytest.approx(0.425)
    assert B.safe_speed(0.01) > B.safe_speed(0.02) > B.safe_speed(0.02, 0.05)


@pytest.mark.parametrize("args, name", [((-0.01,), "t_image_s"), ((float("nan"),), "t_image_s"),
                                        ((0.01, -1.0), "t_link_s"), (("10 ms",), "t_image_s")])
def test_safe_speed_bad_times(args, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        B.safe_speed(*args)


def test_safe_speed_no_margin():
    with pytest.raises(ValueError, match="margin"):
        B.safe_speed(0.01, corridor_width=0.6)


# ----------------------------------------------------------------------------- sizes and grid


def test_sizes():
    assert B.SIZES[B.THESIS_SIZE].label == "576x324"
    assert list(B.TABLE_4_1_SIZES) == [0.8, 0.4, 0.2, 0.1, 0.05, 0.025]
    for mpx, label in B.TABLE_4_1_SIZES.items():
        s = B.SIZES[label]
        assert abs(s.mpx - mpx) / mpx < 0.05  # within 5 % of the thesis's megapixels
        assert s.width % 16 == 0 and abs(s.width / s.height - 16 / 9) < 0.01
    assert {"1920x1080", "3840x2160"} <= set(B.SIZES)
    assert B.parse_size("640x360") == (640, 360)
    for bad in ("640", "ax3", "8x8"):
        with pytest.raises(ValueError, match="`size`"):
            B.parse_size(bad)


@pytest.mark.parametrize("label", list(B.SIZES))
def test_input_frames_shrink_to_the_working_size(label):
    """Each frame is working size / 0.9, and the preset's resize brings it back exactly."""
    from vpaccel.detector import _work_shape

    s = B.SIZES[label]
    w_in, h_in = B.input_size(s.width, s.height)
    assert w_in > s.width and h_in > s.height
    for preset in ("thesis", "default"):
        assert _work_shape(h_in, w_in, B.bench_preset(preset, s.width)) == (s.height, s.width)
    if label == "576x324":
        assert (w_in, h_in) == (640, 360)  # the thesis's camera frame


def test_grid_drops_warp_cpu_at_large_sizes():
    cases = B.grid(["576x324", "1920x1080"], ["opencv-1t", "warp-cpu"], ["thesis"], ["noise removal", "detect"])
    assert ("thesis", "576x324", "warp-cpu", "noise removal") in cases
    assert not any(c[1] == "1920x1080" and c[2] == "warp-cpu" for c in cases)
    assert len(cases) == 2 + 2 + 2  # 576: both backends, 1080p: OpenCV only
    assert len(B.grid(["1920x1080"], ["warp-cpu"], ["thesis"], None, warp_cpu_max_mpx=None)) == len(B.case_names())
    assert B.case_names()[-1] == "detect" and B.case_names()[0] == "image resizing"


def test_rounds_for():
    assert B.rounds_for(0.1, 1.0) == 10
    assert B.rounds_for(2.0, 1.0) == 3  # at least min_rounds
    assert B.rounds_for(1e-7, 1.0, max_rounds=500) == 500
    assert B.rounds_for(0.0, 1.0) == 1000


# ----------------------------------------------------------------------------- tables


def _rec(preset, size, backend, stage, ms):
    return Record(preset, size, backend, stage, median_ms=ms, rounds=5)


STAGES = ["image resizing", "noise removal", "image gradients", "thresholding", "Hough detection", "vanishing point"]


def _records(preset="thesis", size="576x324"):
    ms = {"opencv-1t": [10.0, 8.0, 4.0, 2.0, 60.0, 1.0, 90.0],
          "opencv-mt": [5.0, 4.0, 2.0, 2.0, 60.0, 1.0, 80.0],
          "warp-cuda": [0.5, 0.25, 0.2, 0.1, 2.0, 1.0, 5.0]}
    return [_rec(preset, size, b, s, v[i]) for b, v in ms.items() for i, s in enumerate(STAGES + ["detect"])]


def _table_rows(md):
    return [[c.strip() for c in line.strip("|").split("|")] for line in md.splitlines()[2:]]


def test_stage_table_values_and_speedups():
    md = B.stage_table(_records(), "thesis", "576x324", machine={"opencv_threads": 8})
    head = md.splitlines()[0]
    assert "thesis CPU (ms)" in head and "OpenCV, 1 thread (ms)" in head and "OpenCV, 8 threads (ms)" in head
    rows = {r[0]: r for r in _table_rows(md)}
    # columns: stage, thesis CPU, GPU, speed-up, 1 thread, 8 threads, CUDA
    assert rows["image resizing"][1:4] == ["12.3", "1.58", "8×"]
    assert rows["image resizing"][4:] == ["10.0", "5.00 (2.0×)", "0.5 (20×, 10×)"]
    assert rows["noise removal"][6] == "0.25 (32×, 16×)"
    assert rows["vanishing point"][1:4] == ["—", "—", "—"]
    # totals: 10+8+4+2+60+1 = 85; 5+4+2+2+60+1 = 74; 0.5+0.25+0.2+0.1+2+1 = 4.05
    assert rows["total of the stages"][1:4] == ["122", "18.0", "7×"]
    assert rows["total of the stages"][4:] == ["85.0", "74.0 (1.1×)", "4.05 (21×, 18×)"]
    assert rows["whole `detect`"][4:] == ["90.0", "80.0 (1.1×)", "5.00 (18×, 16×)"]
    assert len(rows) == 8


def test_stage_table_without_thesis_columns_elsewhere():
    recs = _records("default", "1920x1080")
    md = B.stage_table(recs, "default", "1920x1080")
    assert "thesis" not in md.splitlines()[0]
    assert "thesis" not in B.stage_table(_records("default"), "default", "576x324").splitlines()[0]


def test_stage_table_missing_cells():
    recs = [r for r in _records() if not (r.backend == "warp-cuda" and r.stage == "Hough detection")]
    rows = {r[0]: r for r in _table_rows(B.stage_table(recs, "thesis", "576x324"))}
    assert rows["Hough detection"][6] == "—"
    assert rows["total of the stages"][6] == "—"  # a total of an incomplete column is not given


def test_rate_table():
    recs = [_rec("thesis", "1200x675", "opencv-1t", "detect", 500.0),
            _rec("thesis", "208x117", "opencv-1t", "detect", 25.0),
            _rec("thesis", "1920x1080", "opencv-1t", "detect", 1000.0),
            _rec("thesis", "208x117", "warp-cuda", "detect", 2.0)]
    rows = _table_rows(B.rate_table(recs, "thesis"))
    assert [r[1] for r in rows] == ["1920x1080", "1200x675", "208x117"]  # largest first
    assert rows[0] == ["2.07", "1920x1080", "—", "1.00", "—"]
    assert rows[1] == ["0.8", "1200x675", "1.55", "2.00", "—"]  # thesis: 1.55 Hz at 0.8 Mpx
    assert rows[2] == ["0.025", "208x117", "28.6", "40.0", "500"]


def test_safe_speed_table():
    md = B.safe_speed_table(_records(), ["thesis"], link_s=0.050)
    rows = _table_rows(md)
    assert rows[0][2] == "0.97 (quoted: 1)" and rows[1][2] == "2.00 (quoted: 2)" and rows[2][3] == "4.04 (quoted: 4)"
    cuda = [r for r in rows if "Warp CUDA" in r[0]][0]
    assert cuda[1] == "5.00"  # the detect median
    assert cuda[2] == f"{B.safe_speed(0.005, 0.050):.2f}" and cuda[3] == f"{B.safe_speed(0.005):.2f}"


def test_report_markdown():
    recs = _records() + _records("default", "1920x1080")
    md = B.report_markdown(recs, {"cpu": "Test CPU", "gpu": "none", "date": "2026-01-01", "commit": "abc"},
                           title="T", command="pytest bench/", notes=["noisy"])
    assert md.startswith("## T\n")
    for text in ("Test CPU", "`pytest bench/`", "- noisy", "### Per stage, preset `thesis`, 576x324 (Table 7.1",
                 "### Per stage, preset `default`, 1920x1080", "### Update rate by resolution, preset `thesis`",
                 "### Safe corridor speed (eq. 5.1)", B.SAFE_SPEED_NOTE):
        assert text in md
    assert md.index("preset `thesis`, 576x324") < md.index("preset `default`, 1920x1080")
    only = B.report_markdown(recs, sizes=["576x324"])
    assert "1920x1080 (" not in only.split("### Update rate")[0]


def test_records_from_pytest_json():
    data = {
        "machine_info": {"vpaccel": {"cpu": "X", "commit": "unknown"}},
        "commit_info": {"id": "0123456789abcdef", "dirty": True},
        "datetime": "2026-12-12T08:00:00",
        "benchmarks": [
            {"extra_info": {"preset": "thesis", "size": "576x324", "backend": "opencv-1t", "stage": "noise removal",
                            "work": [576, 324], "opencv_threads": 1},
             "stats": {"median": 0.0123, "iqr": 0.001, "min": 0.012, "max": 0.02, "mean": 0.013, "stddev": 0.002,
                       "rounds": 9}},
            {"extra_info": {}, "stats": {"median": 1.0}},  # not ours
            {"extra_info": {"preset": "thesis", "size": "576x324", "backend": "warp-cpu", "stage": "detect"},
             "stats": None},  # --benchmark-disable: no stats
        ],
    }
    recs, machine = B.records_from_pytest_json(data)
    assert len(recs) == 1
    r = recs[0]
    assert (r.preset, r.size, r.backend, r.stage) == ("thesis", "576x324", "opencv-1t", "noise removal")
    assert r.median_ms == pytest.approx(12.3) and r.iqr_ms == pytest.approx(1.0) and r.rounds == 9
    assert r.work == (576, 324) and r.opencv_threads == 1
    assert machine["cpu"] == "X" and machine["commit"] == "0123456789ab-dirty" and machine["date"].startswith("2026")
    assert json.loads(json.dumps(r.as_dict()))["median_ms"] == pytest.approx(12.3)


def test_report_script(tmp_path):
    """bench/report.py on a made-up pytest-benchmark JSON writes the tables."""
    import pathlib

    script = pathlib.Path(__file__).resolve().parents[1] / "bench" / "report.py"
    if not script.exists():
        pytest.skip("bench/report.py is not in this checkout")
    bm = [{"extra_info": {"preset": r.preset, "size": r.size, "backend": r.backend, "stage": r.stage},
           "stats": {"median": r.median_ms / 1e3}} for r in _records()]
    src = tmp_path / "b.json"
    src.write_text(json.dumps({"machine_info": {"vpaccel": {"cpu": "Y", "gpu": "none"}}, "benchmarks": bm}))
    out = tmp_path / "b.md"
    r = subprocess.run([sys.executable, str(script), str(src), "--out", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "| image resizing | 12.3 | 1.58 | 8× | 10.0 | 5.00 (2.0×) | 0.5 (20×, 10×) |" in out.read_text()
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "nope.json")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "`json`" in r.stderr


# ----------------------------------------------------------------------------- the checks check


@pytest.fixture(scope="module")
def workbench():
    return B.Workbench(render_device="cpu")


def test_checks_catch_wrong_products(workbench):
    """A case's check passes on its own product and fails on a corrupted one."""
    case = workbench.case("default", "208x117", "opencv-1t", "thresholding")
    with case.context():
        case.fn()
        case.check()
        st = workbench.state("default", "208x117", "opencv-1t")
        good = st.data["edges"].copy()
        try:
            st.data["edges"][:] = 0
            with pytest.raises(AssertionError, match="edges"):
                case.check()
        finally:
            st.data["edges"] = good


def test_vp_check_uses_the_truth(workbench):
    case = workbench.case("default", "208x117", "opencv-mt", "vanishing point")
    case.fn()
    case.check()
    st = workbench.state("default", "208x117", "opencv-mt")
    est = st.data["vp"]
    truth = workbench.frame("208x117").truth.vp
    assert np.hypot(*(np.array(est.vp) - truth)) < 0.03 * 231
    import dataclasses

    try:  # the twin recomputes the same wrong-free VP, so only the truth test can catch this
        st.data["vp"] = dataclasses.replace(est, vp=(est.vp[0] + 40.0, est.vp[1]))
        with pytest.raises(AssertionError, match="VP"):
            case.check()
    finally:
        st.data["vp"] = est


def test_bad_case_arguments(workbench):
    with pytest.raises(ValueError, match="`backend`"):
        workbench.case("default", "208x117", "opencv-2t", "detect")
    with pytest.raises(ValueError, match="`stage`"):
        workbench.case("default", "208x117", "opencv-1t", "edges")


# ----------------------------------------------------------------------------- vpaccel bench


def test_cli_bench_json(tmp_path):
    """`vpaccel bench` on one small size and one backend: records, safe speeds, no failures."""
    r = subprocess.run([sys.executable, "-m", "vpaccel", "bench", "--sizes", "208x117", "--backends", "opencv-1t",
                        "--presets", "default", "--stages", "thresholding,detect", "--time", "0.01", "--json",
                        "--out", str(tmp_path / "b.json")], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    blob = json.loads(r.stdout)
    assert [(x["stage"], x["backend"]) for x in blob["records"]] == [("thresholding", "opencv-1t"),
                                                                      ("detect", "opencv-1t")]
    assert blob["failures"] == [] and blob["machine"]["warp"]
    s = blob["safe_speed"][0]
    assert s["v_max_onboard_m_s"] == pytest.approx(B.safe_speed(s["frame_ms"] / 1e3), rel=1e-3)
    assert json.loads((tmp_path / "b.json").read_text())["records"] == blob["records"]


def test_cli_bench_bad_arguments(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vpaccel", "bench", "--backends", "opencv-2t"], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120)
    assert r.returncode != 0 and "--backends" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vpaccel", "bench", "--sizes", "12x"], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120)
    assert r.returncode != 0 and "--sizes" in r.stderr

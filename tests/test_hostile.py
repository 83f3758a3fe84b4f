"""Regression tests of the hostile run (``bench/hostile_run.py``, 2026-12-15).

Each test here failed before the fix it names: the run called every public entry point with
bent arguments, ran the CLI on broken input, and called entry points from four threads at
once. What it found in files other than this fix's are ``xfail(strict=True)`` tests at the
end (they pass, and so fail here, once their owner fixes them).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

import vpaccel
from vpaccel import camera as C, confidence as Q, control as K, datasets as D, draw as W, geometry as G
from vpaccel import io as IO, track as T
from vpaccel._checks import check_flag, check_point, describe, real_array

ROOT = Path(__file__).resolve().parents[1]


def _hostile():
    """A fresh bench/hostile_run.py module (its tables start empty)."""
    spec = importlib.util.spec_from_file_location("hostile_run", ROOT / "bench" / "hostile_run.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["hostile_run"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def frame():
    return _hostile().converging_frame()


@pytest.fixture(scope="module")
def det(frame):
    return vpaccel.detect(frame, backend="reference")


@pytest.fixture(scope="module")
def cam():
    return vpaccel.Camera.from_hfov(200, 120, 92.0)


def _named(exc: BaseException) -> bool:
    msg = str(exc).strip()
    return bool(re.search(r"`-{0,2}[A-Za-z_][^`\n]*`", msg)) and "\n" not in msg


# ----------------------------------------------------------------------------- threads


def _threads_agree(fn, items, rounds=8):
    """The harness's own check (bench/hostile_run.py ``threads_agree``): the wrong answers'
    count and the errors of four threads against one."""
    wrong, errors, hung = _hostile().threads_agree(fn, items, n_threads=4, rounds=rounds, timeout=60.0)
    assert not hung, "a thread did not finish in 60 s"
    return len(wrong), errors


@pytest.fixture(scope="module")
def broken_files(tmp_path_factory, frame):
    d = tmp_path_factory.mktemp("broken")
    cv2.imwrite(str(d / "good.jpg"), frame)
    cv2.imwrite(str(d / "good.png"), frame)
    for name in ("good.jpg", "good.png"):
        data = (d / name).read_bytes()
        (d / ("half" + name[4:])).write_bytes(data[: len(data) // 2])
    return d


def test_regression_decodes_from_threads_keep_their_own_complaints(broken_files):
    """Regression: the decoder-complaint tap redirects fd 2, one per process; two threads
    decoding at once swapped their captures, so a cut JPEG came back clean (11 of 96 answers
    wrong in the hostile run). Tapped calls now take turns."""
    files = [str(broken_files / n) for n in ("good.jpg", "half.jpg", "good.png", "half.png")]
    wrong, errors = _threads_agree(lambda p: IO.read_image(p)[1] is None, files, rounds=12)
    assert not errors and wrong == 0


def test_regression_one_renderer_from_threads():
    """Regression: ``Renderer.render`` (and ``render_frame``, whose renderers are cached)
    shares its device buffers between calls; four threads got each other's frames (13 of 24
    wrong). A renderer now renders one frame at a time."""
    from vpaccel import sim

    cor, small = sim.corridor_preset("thesis"), vpaccel.Camera.from_hfov(48, 27, 92.0)
    rend = sim.Renderer(small, device="cpu", supersample=1)
    poses = [vpaccel.Pose(x=2.0 + k, y=0.15 * k, z=1.0 + 0.1 * k) for k in range(3)]
    wrong, errors = _threads_agree(lambda p: rend.render(cor, p).image, poses, rounds=3)
    assert not errors and wrong == 0
    wrong, errors = _threads_agree(lambda p: sim.render_frame(cor, small, p, supersample=1, device="cpu").image,
                                   poses, rounds=2)
    assert not errors and wrong == 0


# ----------------------------------------------------------------------------- input integrity


def test_regression_a_fifo_named_like_an_image_is_reported_not_read(tmp_path):
    """Regression: ``vpaccel detect folder`` with a FIFO ``x.jpg`` in it blocked forever in
    the read. It is now a damaged input, at once."""
    fifo = tmp_path / "x.jpg"
    os.mkfifo(fifo)
    box = {}
    t = threading.Thread(target=lambda: box.setdefault("r", IO.read_image(fifo)), daemon=True)
    t.start()
    t.join(5)
    if t.is_alive():  # unblock the read so that the thread can end
        with open(fifo, "wb"):
            pass
        pytest.fail("read_image blocked on a FIFO")
    img, why = box["r"]
    assert img is None and "not a regular file" in why
    frames = list(IO.iter_frames([str(tmp_path)]))
    assert len(frames) == 1 and not frames[0].ok


def _cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "vpaccel", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def test_regression_track_exits_1_on_damaged_input(tmp_path, frame):
    """Regression: ``vpaccel track`` skipped a cut frame but exited 0, where ``detect`` (and
    the documented exit codes) give 1 for damaged input; its --json output did not name it."""
    vw = cv2.VideoWriter(str(tmp_path / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, frame.shape[1::-1])
    for k in range(12):
        vw.write(np.roll(frame, k, axis=1))
    vw.release()
    data = (tmp_path / "v.avi").read_bytes()
    (tmp_path / "half.avi").write_bytes(data[: len(data) // 2])
    good = _cli(["track", "--json", "-q", "v.avi"], tmp_path)
    assert good.returncode == 0, good.stderr
    p = _cli(["track", "--json", "-q", "half.avi"], tmp_path)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    rows = [json.loads(ln) for ln in p.stdout.splitlines()]
    assert any(r.get("damaged") for r in rows) and any("tracked_vp" in r for r in rows)


def test_regression_stdin_closed_or_binary(tmp_path, frame):
    """Regression: ``vpaccel detect -`` with stdin closed said "'NoneType' object is not
    iterable"; with binary junk on stdin its error line ran to tens of kilobytes."""
    p = subprocess.run([sys.executable, "-m", "vpaccel", "detect", "-q", "-"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=60, stdin=subprocess.DEVNULL, preexec_fn=lambda: os.close(0))
    assert p.returncode == 2 and "stdin is closed" in p.stderr and "Traceback" not in p.stderr
    ok, buf = cv2.imencode(".png", frame)
    p = subprocess.run([sys.executable, "-m", "vpaccel", "detect", "-q", "-"], cwd=tmp_path, capture_output=True,
                       timeout=60, input=buf.tobytes())
    err = p.stderr.decode("utf-8", "replace")
    assert p.returncode == 2 and len(err) < 3000 and "more" in err and "Traceback" not in err


def test_regression_a_name_too_long_is_a_named_error():
    """Regression: a path longer than the system's name limit raised OSError from
    ``expand_sources`` (exit 1 "File name too long" in the CLI) instead of naming `source`."""
    with pytest.raises(ValueError, match="`source`.*too long"):
        IO.expand_sources(["a" * 300 + ".png"])



_IGNORING_SIGINT = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                    "os.execv(sys.executable, sys.argv[1:])")  # as `cmd &` in a script starts cmd


def test_regression_the_sigint_cases_of_a_background_run(tmp_path):
    """Regression: the full run of 20:27, started as a background job, had SIGINT ignored,
    and so had every CLI it started: all six SIGINT cases ran on (exit 0, or past the 30 s
    wait) and were reported as CLI defects. The harness now gives its children a SIGINT
    they can receive, and the case here stops with 130 as it does in the foreground."""
    img = np.full((72, 128, 3), 70, np.uint8)
    cv2.line(img, (64, 20), (0, 71), (255, 255, 255), 2)
    vw = cv2.VideoWriter(str(tmp_path / "long.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (128, 72))
    for k in range(1500):  # seconds of run: far more than the 0.3 s the case waits
        vw.write(np.roll(img, k % 7, axis=1))
    vw.release()
    script = textwrap.dedent(f"""
        import importlib.util, json, subprocess, sys
        from pathlib import Path
        spec = importlib.util.spec_from_file_location("hostile_run", {str(ROOT / "bench" / "hostile_run.py")!r})
        H = importlib.util.module_from_spec(spec)
        sys.modules["hostile_run"] = H
        spec.loader.exec_module(H)
        H._sigint(Path({str(tmp_path)!r}), ["detect", "--json", "long.avi"], wait_line=True)
        with H._sigint_deliverable():
            child = subprocess.run([sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT))"],
                                   capture_output=True, text=True).stdout.strip()
        print(json.dumps({{"defects": H.DEFECTS, "outcomes": H.OUTCOMES, "child": child}}))
    """)
    p = subprocess.run([sys.executable, "-c", _IGNORING_SIGINT, sys.executable, "-c", script], cwd=tmp_path,
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.splitlines()[-1])
    assert got["defects"] == [] and got["outcomes"]["cli detect"] == {"SIGINT: 130": 1}, got
    assert got["child"] == "<built-in function default_int_handler>"

# ----------------------------------------------------------------------------- named errors


def _pose(det, cam):
    return G.corridor_pose(det, cam, width=1.5, altitude=1.0)


# (label, call, exception type, argument the message must name): each raised something
# else before (numpy's "could not convert string to float", "unhashable type", an
# AttributeError, cv2.error, MemoryError, OverflowError, ...), or passed NaN on.
CASES = [
    ("Command(land=nan)", lambda d, c: K.Command(land=float("nan")), TypeError, "land"),
    ("ThesisController(land_lines='x')", lambda d, c: K.ThesisController(land_lines="x"), TypeError, "land_lines"),
    ("ThesisController.update(lines_seen=None)", lambda d, c: K.ThesisController().update(
        vp=d.vp, camera=c, altitude_m=1.0, lines_seen=None), TypeError, "lines_seen"),
    ("ThesisController.update(vp='x')", lambda d, c: K.ThesisController().update(
        vp="x", camera=c, altitude_m=1.0, lines_seen=3), TypeError, "vp"),
    ("LinearModel(ka=None)", lambda d, c: K.LinearModel(ka=None), TypeError, "ka"),
    ("LinearModel.step(dt=None)", lambda d, c: K.LinearModel().step(np.zeros(4), np.zeros(4), None), TypeError, "dt"),
    ("LinearModel.step(v=NaN)", lambda d, c: K.LinearModel().step(np.full(4, np.nan), np.zeros(4), 0.1),
     ValueError, "v"),
    ("identify(commands=None)", lambda d, c: K.identify(None, np.zeros((9, 4)), 0.1), TypeError, "commands"),
    ("LateralFusion.update(y_vp_std=1e300)", lambda d, c: K.LateralFusion().update(vy=0.0, dt=0.1, y_vp=0.0,
                                                                                  y_vp_std=1e300), ValueError, "y_vp_std"),
    ("PositionController.update(pose='x')", lambda d, c: K.PositionController().update(
        pose="x", velocity_body=np.zeros(4), altitude_m=1.0, dt=0.03), TypeError, "pose"),
    ("wrap_half_pi('x')", lambda d, c: T.wrap_half_pi("x"), TypeError, "angle"),
    ("VPTracker(x0='x')", lambda d, c: T.VPTracker((120, 200), x0="x"), TypeError, "x0"),
    ("VPTracker(camera='x')", lambda d, c: T.VPTracker((120, 200), camera="x"), TypeError, "camera"),
    ("VPTracker.step('x')", lambda d, c: T.VPTracker((120, 200)).step("x"), TypeError, "measurement"),
    ("rotation_from_vp(vp=None)", lambda d, c: G.rotation_from_vp(None, c.K), TypeError, "vp"),
    ("classify_boundaries(segments=None)", lambda d, c: G.classify_boundaries(None, np.zeros(0), d.vp, c.K, np.eye(3)),
     TypeError, "segments"),
    ("classify_boundaries(vp_sigma=inf)", lambda d, c: G.classify_boundaries(
        d.segments.endpoints, d.segments.lengths, d.vp, c.K, np.eye(3), vp_sigma=float("inf")), ValueError, "vp_sigma"),
    ("undistort_points(points=None)", lambda d, c: G.undistort_points(None, c.K, None), TypeError, "points"),
    ("undistort_points(K=list of str)", lambda d, c: G.undistort_points(np.zeros((2, 2)), [["a"] * 3] * 3,
                                                                        np.array([0.1, 0, 0, 0])), TypeError, "K"),
    ("corridor_pose(camera='x')", lambda d, c: G.corridor_pose(d, "x"), TypeError, "camera"),
    ("corridor_pose(vp_cov='x')", lambda d, c: G.corridor_pose(d, c, vp_cov="x"), TypeError, "vp_cov"),
    ("calibrate_vp_offset(vp_x='abc')", lambda d, c: G.calibrate_vp_offset("abc", [0.0, 1.0]), TypeError, "vp_x"),
    ("vp_quality(votes=float16 overflow)", lambda d, c: Q.vp_quality(d.vp, d.lines, np.full(len(d.lines), np.inf)),
     ValueError, "votes"),
    ("vp_quality(vp=np.int64(3))", lambda d, c: Q.vp_quality(np.int64(3), d.lines), ValueError, "vp"),
    ("vp_quality(work_scale=0)", lambda d, c: Q.vp_quality(d.vp, d.lines, work_scale=0), ValueError, "work_scale"),
    ("vp_quality(thesis=nan)", lambda d, c: Q.vp_quality(d.vp, d.lines, thesis=float("nan")), TypeError, "thesis"),
    ("work_scale(preset='x')", lambda d, c: Q.work_scale("x", (120, 200)), ValueError, "preset"),
    ("work_scale(image_shape=None)", lambda d, c: Q.work_scale("default", None), TypeError, "image_shape"),
    ("calibrate(detection=None)", lambda d, c: Q.calibrate(None, work_scale=1.0), TypeError, "detection"),
    ("draw_legend(out=negative strides)", lambda d, c: W.draw_legend(np.zeros((40, 60, 3), np.uint8)[::-1], ["a"]),
     ValueError, "out"),
    ("draw_detection(image=None)", lambda d, c: W.draw_detection(None, d), TypeError, "image"),
    ("draw_detection(detection=None)", lambda d, c: W.draw_detection(np.zeros((40, 60, 3), np.uint8), None),
     TypeError, "detection"),
    ("line_endpoints(line=None)", lambda d, c: W.line_endpoints(None, 10, 10), TypeError, "line"),
    ("legend_lines(label=3)", lambda d, c: W.legend_lines(d, label=3), TypeError, "label"),
    ("expand_sources(None)", lambda d, c: IO.expand_sources(None), TypeError, "source"),
    ("read_image(None)", lambda d, c: IO.read_image(None), TypeError, "path"),
    ("iter_frames(timeout_s=1e300)", lambda d, c: list(IO.iter_frames([str(ROOT / "README.md")], timeout_s=1e300)),
     ValueError, "timeout_s"),
    ("iter_frames(sources=3)", lambda d, c: list(IO.iter_frames(3)), TypeError, "sources"),
    ("FrameWriter.plan(out=None)", lambda d, c: IO.FrameWriter.plan(None), TypeError, "--out"),
    ("FrameWriter.write(image=None)", lambda d, c: IO.FrameWriter.plan(str(ROOT / "no-such-dir" / "x.avi")).write(
        "s", None, name="f"), TypeError, "image"),
    ("FrameWriter.write(image=empty)", lambda d, c: IO.FrameWriter.plan(str(ROOT / "no-such-dir" / "x.avi")).write(
        "s", np.zeros((0, 0, 3), np.uint8), name="f"), ValueError, "image"),
    ("angular_error_deg(vp='x')", lambda d, c: D.angular_error_deg("x", np.array([0, 0, 1.0]), c.K), TypeError, "vp"),
    ("angular_error_deg(direction=0)", lambda d, c: D.angular_error_deg((1.0, 2.0), np.zeros(3), c.K), ValueError,
     "direction"),
    ("yud_images(ids=0)", lambda d, c: D.yud_images(str(ROOT), ids=0), TypeError, "ids"),
    ("yud_camera(root=None)", lambda d, c: D.yud_camera(None), TypeError, "root"),
    ("Camera.resized(width=nan)", lambda d, c: c.resized(float("nan"), 10), TypeError, "width"),
    ("Camera.undistort(iterations=10**30)", lambda d, c: C.Camera.from_hfov(64, 36, 90.0, k1=-0.1).undistort(
        [[1.0, 2.0]], iterations=10 ** 30), ValueError, "iterations"),
    ("Camera.project_h(pose='x')", lambda d, c: c.project_h([[8.0, 0.0, 1.0]], "x"), TypeError, "pose"),
    ("Camera.vanishing_point(pose='x')", lambda d, c: c.vanishing_point(np.array([1.0, 0, 0]), "x"), TypeError, "pose"),
    ("Camera.pixel_rays(pose=None)", lambda d, c: c.pixel_rays([[1.0, 2.0]], None), TypeError, "pose"),
]


def _sim_cases():
    from vpaccel import sim
    from vpaccel.sim import dynamics

    img = np.zeros((8, 8, 3), np.uint8)
    cor, cam = sim.corridor_preset("thesis"), vpaccel.Camera.from_hfov(32, 18, 92.0)
    return [
        ("gaussian_weights(1e9)", lambda: sim.gaussian_weights(1e9), ValueError, "sigma"),
        ("jpeg_roundtrip(empty)", lambda: sim.jpeg_roundtrip(img[:0], 80), ValueError, "image"),
        ("forward_flight(fps=1e9)", lambda: sim.forward_flight(fps=1e9), ValueError, "fps"),
        ("forward_flight(speed=1e-9)", lambda: sim.forward_flight(speed=1e-9), ValueError, "speed"),
        ("forward_flight(speed=1e-5)", lambda: sim.forward_flight(speed=1e-5), ValueError, "distance"),
        ("exposure_schedule(10**30)", lambda: sim.exposure_schedule(10 ** 30), ValueError, "n_frames"),
        ("sideways_sweep(x=None)", lambda: sim.sideways_sweep(x=None), TypeError, "x"),
        ("write_video(frames=None)", lambda: sim.write_video(None, "/tmp/x.avi"), TypeError, "frames"),
        ("write_video(path=None)", lambda: sim.write_video([img], None), TypeError, "path"),
        ("write_video(frames=[1])", lambda: sim.write_video([1], "/tmp/vpaccel-hostile-test.avi"), TypeError, "frames"),
        ("ground_truth(near=None)", lambda: sim.ground_truth(cor, cam, vpaccel.Pose(x=2.0), near=None), TypeError, "near"),
        ("corridor_preset([1])", lambda: sim.corridor_preset([1]), TypeError, "name"),
        ("render_frame(supersample=[1])", lambda: sim.render_frame(cor, cam, vpaccel.Pose(x=2.0), supersample=[1],
                                                                   device="cpu"), TypeError, "supersample"),
        ("render_frame(output=array)", lambda: sim.Renderer(cam, device="cpu", supersample=1).render(
            cor, vpaccel.Pose(x=2.0), output=np.array([1.0, 2.0])), TypeError, "output"),
        ("LinearDrone(limits=5-d)", lambda: dynamics.LinearDrone(limits=np.zeros((2,) * 5)), TypeError, "limits"),
        ("NewtonEulerDrone(model='x')", lambda: dynamics.NewtonEulerDrone(model="x"), TypeError, "model"),
        ("LinearDrone.initial_state(x='x')", lambda: dynamics.LinearDrone().initial_state(x="x", y=0, z=1), TypeError, "x"),
        ("LinearDrone.pose(s=[1])", lambda: dynamics.LinearDrone().pose([1.0], np.zeros(4)), ValueError, "s"),
        ("LinearDrone.pose(u='abc')", lambda: dynamics.LinearDrone().pose(np.zeros(8), "abc"), TypeError, "command"),
        ("Corridor.contains(pose=None)", lambda: cor.contains(None), TypeError, "pose"),
        ("fly(bogus=1)", lambda: sim.fly(bogus=1), TypeError, "bogus"),
        ("Flight(config, distance=1)", lambda: sim.Flight(sim.FlightConfig(), distance=1.0), TypeError, "config"),
        ("Flight.run(progress=3)", lambda: sim.Flight(sim.FlightConfig(distance=0.3, resolution=(64, 36))).run(progress=3),
         TypeError, "progress"),
    ]


@pytest.mark.parametrize("label, call, kind, arg", CASES, ids=[c[0] for c in CASES])
def test_regression_bad_arguments_are_named(label, call, kind, arg, det, cam):
    """Regression: each of these raised an exception naming no argument (or another type)."""
    with pytest.raises(kind) as e:
        call(det, cam)
    assert _named(e.value) and f"`{arg}" in str(e.value), str(e.value)


@pytest.mark.parametrize("i", range(22), ids=lambda i: f"sim{i}")
def test_regression_bad_simulation_arguments_are_named(i):
    """Regression: as above, for vpaccel.sim (MemoryError, numpy's size errors, a
    multi-line array repr, unhashable keys, AttributeError)."""
    label, call, kind, arg = _sim_cases()[i]
    with pytest.raises(kind) as e:
        call()
    assert _named(e.value) and f"`{arg}" in str(e.value), f"{label}: {e.value}"


def test_regression_far_points_stay_finite_under_undistortion(cam):
    """Regression: a point 1e300 px away (a VP near infinity) came back inf from OpenCV's
    undistortion; beyond FAR_PX points now pass unchanged, near ones as before."""
    dist = np.array([0.1, 0.01, 0.0, 0.0])
    p = np.array([[1e300, 5.0], [100.0, 60.0], [150.0, 20.0]])
    out = G.undistort_points(p, cam.K, dist)
    assert np.isfinite(out).all() and out[0, 0] == 1e300
    assert np.allclose(out[1:], cv2.undistortPoints(p[1:].reshape(-1, 1, 2), cam.K, dist, P=cam.K).reshape(-1, 2))


def test_regression_distortion_of_far_pixels_stays_finite():
    """Regression: ``Camera.distort``/``undistort`` of a pixel 1e300 away gave inf (r^5
    overflows); such pixels now pass unchanged, near ones as before."""
    cam = C.Camera.from_hfov(64, 36, 90.0, k1=-0.1, k2=0.01)
    p = np.array([[1e300, 3.0], [10.0, 12.0]])
    for f in (cam.distort, cam.undistort):
        out = f(p)
        assert np.isfinite(out).all() and out[0, 0] == 1e300 and not np.allclose(out[1], p[1])
    assert np.allclose(cam.undistort(cam.distort(p[1:])), p[1:], atol=1e-6)


def test_regression_messages_are_one_line():
    """Regression: a bad array argument printed the whole array (many lines) in its error."""
    from vpaccel._checks import check_int

    with pytest.raises(TypeError) as e:
        check_int(np.zeros((2,) * 5), "capacity")
    assert "\n" not in str(e.value) and "shape (2, 2, 2, 2, 2)" in str(e.value)
    assert describe("x" * 500).endswith("...") and len(describe("x" * 500)) < 80


def test_checks_helpers():
    assert real_array([[1, 2]], "a", shape=((None, 2),)).dtype == np.float64
    for bad, kind in (("x", TypeError), ([[1, 2], [3]], TypeError), (np.array([1j]), TypeError),
                      (np.array([True]), TypeError), (np.zeros((2, 3)), ValueError), ([np.nan, 1.0], ValueError)):
        with pytest.raises(kind, match="`a`"):
            real_array(bad, "a", shape=((None, 2), (2,)))
    assert check_point(np.array([1, 2]), "p") == (1.0, 2.0) and check_point(None, "p", optional=True) is None
    assert check_flag(np.bool_(True), "f") is True
    with pytest.raises(TypeError, match="`f`"):
        check_flag(np.array([1, 2]), "f")


def test_documented_arguments_still_work(det, cam, frame):
    """The checks refuse nothing that was documented: lists, tuples, numpy scalars."""
    assert K.Command(roll=np.float32(0.5), land=np.bool_(False)).land is False
    assert K.LinearModel(ka=[2.1, 2.1, 2.8, 8.75]).ka[0] == 2.1
    t = T.VPTracker((120, 200), x0=[100, 50], camera=cam)
    assert np.isfinite(t.step(det, dt=1 / 30, yaw_rate=0.01).vp).all()
    assert np.isfinite(T.VPTracker((120, 200)).step(np.asarray(det.lines).tolist()).vp).all()
    assert 0 <= Q.vp_quality(list(det.vp), det.lines.tolist(), det.votes.tolist()).confidence <= 1
    from vpaccel.stages import PRESETS

    assert Q.work_scale(PRESETS["default"], [120, 200]) > 0 and Q.work_scale("thesis", np.array([120, 200, 3])) > 0
    out = W.draw_detection(frame, det, truth_vp=(float("nan"), 1.0))
    assert out.shape == frame.shape
    assert G.rotation_from_vp(list(det.vp), cam.K.tolist())[2].shape == (3, 3)
    assert [s.kind for s in IO.expand_sources((str(ROOT / "README.md"), 0))][1:] == ["camera"]


# ----------------------------------------------------------------------------- others' defects


OTHERS = [
    ("detector.py detect: unhashable preset", lambda f: vpaccel.detect(f, preset=[1]),
     "detect() puts `preset` into the pool key before checking it: TypeError 'unhashable type'. "
     "Fix: refuse a preset that is neither a str nor a Preset before the key (check_choice / isinstance)."),
    ("detector.py Detector.run: upto=array", lambda f: vpaccel.Detector(f.shape, backend="reference").run(
        f, upto=np.array([1.0, 2.0])),
     "`upto not in _STAGE_NAMES` on an array raises numpy's ambiguity error. Fix: check_text(upto, 'upto', optional=True) first."),
    ("detector.py Detector.detect: profile=array", lambda f: vpaccel.Detector(f.shape, backend="reference").detect(
        f, profile=np.array([1.0, 2.0])),
     "`if profile:` on an array. Fix: profile = check_flag(profile, 'profile')."),
    ("detector.py Detector: device repr", lambda f: vpaccel.Detector(f.shape, backend="reference",
                                                                     device=np.zeros((2,) * 5)),
     "DeviceError prints `device`={device!r}, a multi-line array. Fix: describe(device) from _checks."),
    ("hough.py compact_edges: capacity=10**30", lambda f: vpaccel.compact_edges(f[..., 0] > 100, capacity=10 ** 30),
     "check_int(capacity) has no upper bound; Warp then raises its own ValueError about int32 shapes. "
     "Fix: check_int(capacity, 'capacity', lo=1, hi=2**31 - 1) (also hough_peaks' capacity)."),
    ("core/hough.py hough_dual: ragged grads", lambda f: vpaccel.hough_dual(np.zeros((2, 2), np.int32), (10, 10),
                                                                            grads=[[1, 2], [3]]),
     "np.asarray(grads) on a ragged list raises numpy's inhomogeneous-shape ValueError. Fix: _checks.real_array."),
    ("core/hough.py refine_lines: lines='abc'", lambda f: vpaccel.refine_lines("abc", np.zeros((2, 2), np.int32)),
     "np.asarray(lines, float64) on a str: 'could not convert string to float'. Fix: _checks.real_array."),
    ("core/imgproc.py sep_filter2d: kx='abc'", lambda f: vpaccel.sep_filter2d(f[..., 0].copy(), "abc", [1.0]),
     "_kernel_1d: np.asarray(k, float64) on a str. Fix: _checks.real_array(k, name)."),
    ("imgproc.py filter2d: kernel='abc'", lambda f: vpaccel.filter2d(f[..., 0].copy(), "abc"),
     "np.asarray(kernel, float64) on a str. Fix: _checks.real_array(kernel, 'kernel')."),
    ("core/imgproc.py gaussian_blur: ksize=array", lambda f: vpaccel.gaussian_blur(f[..., 0].copy(), np.array([1.0, 2.0])),
     "_gaussian_ksizes compares an array ksize with 0 (`if kw == 0`). Fix: check the (w, h) pair's items first."),
    ("imgproc.py gaussian_blur: border=array", lambda f: vpaccel.gaussian_blur(f[..., 0].copy(), 3,
                                                                                 border=np.array([1.0, 2.0])),
     "`if border != 'constant'` before the border is checked. Fix: check_choice(border, 'border', ...) first."),
    ("core/segments.py line_segments: ragged lines", lambda f: vpaccel.line_segments(
        [[1, 2], [3]], np.zeros((2, 2), np.int32), (10, 10)),
     "np.asarray(lines) on a ragged list. Fix: _checks.real_array."),
    ("vp.py vp_thesis: min_angle=None", lambda f: vpaccel.vp_thesis(np.zeros((2, 4)), min_angle=None),
     "float(min_angle) (and float(min_length)): 'float() argument must be ...'. Fix: check_number(min_angle, 'min_angle')."),
    ("vp.py vp_thesis: arithmetic=array", lambda f: vpaccel.vp_thesis(np.zeros((2, 4)), arithmetic=np.array([1.0, 2.0])),
     "`mode not in (...)` on an array. Fix: check_choice(arithmetic, 'arithmetic', ('float', 'python2'))."),
    ("vp.py vp_robust: ragged votes", lambda f: vpaccel.vp_robust(np.array([[1.0, 0, -5], [0, 1.0, -3]]), [[1, 2], [3]]),
     "_votes: np.asarray(votes) on a ragged list. Fix: _checks.real_array(votes, 'votes')."),
    ("vp.py vp_robust: sigma_px=1e300", lambda f: vpaccel.vp_robust(np.array([[1.0, 0, -5], [0, 1.0, -3], [1, 1, -8.0]]),
                                                                   sigma_px=1e300),
     "(s_px / scale) ** 2 overflows: OverflowError. Fix: check_number(sigma_px, 'sigma_px', positive=True, hi=1e6)."),
]


@pytest.mark.parametrize("label, call", [pytest.param(o[0], o[1]) for o in OTHERS], ids=[o[0] for o in OTHERS])
def test_defects_in_files_of_others(label, call, frame):
    """Found by the hostile run in files the helper who wrote it did not own, and fixed by
    their owner the same session: each raises a ValueError/TypeError naming its argument
    (the third entry of each row says what it did before, and the fix)."""
    try:
        call(frame)
    except (ValueError, TypeError) as exc:
        assert _named(exc), f"{label}: {type(exc).__name__} naming no argument: {exc}"


# ----------------------------------------------------------------------------- the run itself


#: Where the hostile run's remaining API defects are (files of others, listed above).
OTHERS_FILES = ("vpaccel/detector.py", "vpaccel/hough.py", "vpaccel/vp.py", "vpaccel/imgproc.py",
                "core/hough.py", "core/imgproc.py", "core/segments.py")


@pytest.mark.slow
def test_slow_hostile_api_run_finds_nothing_in_the_fixed_files():
    """The hostile run's API section (about 11,000 inputs, a few seconds): every defect it
    still finds is in a file of another owner (and has its xfail test above)."""
    h = _hostile()
    h.run_api(quick=False)
    mine = [d for d in h.DEFECTS if not any(f"[at {f}" in d[3] for f in OTHERS_FILES)]
    assert not mine, mine[:10]


@pytest.mark.slow
def test_slow_hostile_threads_run_agrees_with_one_thread():
    """The hostile run's threads section: every entry point from four threads at once gives
    the one-thread answers."""
    h = _hostile()
    h.run_threads(quick=True)
    assert not h.DEFECTS, h.DEFECTS


_IMPORT_RACE = """
import sys, threading
from vpaccel.devices import is_warp_array
errors, done = [], threading.Event()
def probe():
    while not done.is_set():
        try:
            is_warp_array(object())
        except Exception as exc:
            errors.append(repr(exc))
            return
t = threading.Thread(target=probe)
t.start()
import warp  # another thread imports Warp meanwhile
done.set()
t.join()
print(errors[:1] or "ok")
"""


def test_regression_warp_half_imported_by_another_thread():
    """Regression: ``is_warp_array`` read ``sys.modules["warp"].array`` while another thread
    was importing Warp: AttributeError on a half-made module. A first ``detect`` from four
    threads at once (Warp backend) lost three of its four frames that way."""
    p = subprocess.run([sys.executable, "-c", _IMPORT_RACE], capture_output=True, text=True, timeout=120)
    assert p.stdout.strip() == "ok", p.stdout + p.stderr[-500:]


def test_regression_frames_decoded_from_a_damaged_frame_are_damaged(tmp_path, frame):
    """Regression: in an inter-frame video (MPEG-4), the decoder complains once, at the
    frame with the error, and the P frames decoded from it up to the next I frame came back
    clean though their pixels were wrong (207 of 258 such frames in the hostile run). They
    are now damaged too; a clean file stays clean."""
    path = tmp_path / "v.mp4"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, frame.shape[1::-1])
    for k in range(30):
        vw.write(np.roll(frame, 3 * k, axis=1))
    vw.release()
    clean = list(IO.iter_frames([str(path)]))
    assert len(clean) == 30 and all(f.ok for f in clean)
    data = path.read_bytes()
    named = missed = 0
    for seed in range(3):
        r = np.random.default_rng(seed)
        b = bytearray(data)
        for i in r.integers(len(data) // 10, len(data) - 100, 3):
            b[i] ^= int(r.integers(1, 256))
        (tmp_path / "f.mp4").write_bytes(bytes(b))
        seen = False
        for f, ref in zip(IO.iter_frames([str(tmp_path / "f.mp4")]), clean):
            seen = seen or f.damaged is not None
            if seen and f.image is not None and not np.array_equal(f.image, ref.image):
                named += f.damaged is not None
                missed += f.damaged is None
    # FFmpeg decodes with one thread (vpaccel.io._open_capture), so that a complaint comes
    # during the read of the frame it is about: every changed frame is named. Before the fix
    # most of them passed (207 of 258 in the hostile run); with FFmpeg's frame threads 4-10
    # of ~30 still did, a different number every run (2026-12-22).
    assert named > 10 and missed == 0, (named, missed)

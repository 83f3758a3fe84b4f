"""Short closed-loop flights on the CPU (a metre or two, low resolution): the drone stays in
the corridor, and the log holds what it claims (exact ground truth of the logged poses,
the latency of the commands, dropped frames, determinism per seed, the CSV)."""

import math

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.sim import ground_truth
from vpaccel.sim.flight import LOG_COLUMNS, Flight, FlightConfig, fly, parse_resolution, read_csv
from vpaccel.sim.world import Disturbances

SMALL = dict(resolution=(256, 144), distance=1.5, speed=0.5, device="cpu")


@pytest.fixture(scope="module")
def flight():
    f = Flight(FlightConfig(seed=3, **SMALL))
    return f, f.run()


def test_short_flight_reaches_the_end_in_the_corridor(flight):
    _, r = flight
    s = r.summary
    assert s["reached_end"] and not s["wall_contact"] and s["ended"] == "goal"
    assert s["max_abs_y_m"] < 0.2
    assert r.log["x_m"][-1] == pytest.approx(2.5, abs=1e-6)  # the goal event's state
    assert s["frames"] == len(r.log["t_s"]) and s["seed"] == 3
    assert s["vp_track_err_px"] < 3.0


def test_log_columns_and_clock(flight):
    _, r = flight
    n = len(r.log["t_s"])
    assert set(r.log) == set(LOG_COLUMNS)
    assert all(len(v) == n for v in r.log.values())
    np.testing.assert_allclose(np.diff(r.log["t_s"][:-1]), 1 / 30, atol=1e-12)
    np.testing.assert_array_equal(r.log["frame"], np.arange(n))
    t = r.log["t_s"]
    np.testing.assert_allclose(r.log["x_des_m"], 1.0 + 0.5 * t, atol=1e-12)
    assert (r.log["processed"][:-1] == 1).all()  # frame_ms 0: every frame; the last row is the end state
    y = r.log["y_m"]
    assert r.summary["rms_y_m"] == pytest.approx(math.sqrt(np.mean(y * y)), abs=1e-4)
    assert r.summary["max_abs_y_m"] == pytest.approx(np.abs(y).max(), abs=1e-4)


def test_logged_truth_is_the_renderers_exact_answer(flight):
    f, r = flight
    L = r.log
    for k in (0, len(L["t_s"]) // 2, len(L["t_s"]) - 2):
        pose = Pose(x=L["x_m"][k], y=L["y_m"][k], z=L["z_m"][k], yaw=L["yaw_rad"][k], pitch=L["pitch_rad"][k],
                    roll=L["roll_rad"][k])
        vp = ground_truth(f.corridor, f.camera, pose).vp
        np.testing.assert_allclose([L["vp_true_x"][k], L["vp_true_y"][k]], vp, atol=1e-9)


def test_commands_arrive_after_the_latency(flight):
    """60 ms at 30 Hz: the command of frame k is in force from frame k + 2 on."""
    _, r = flight
    L = r.log
    n = len(L["t_s"]) - 1
    for name in ("roll", "pitch", "vz", "yaw_rate"):
        np.testing.assert_array_equal(L[f"applied_{name}"][2:n], L[f"cmd_{name}"][:n - 2])
        assert (L[f"applied_{name}"][:2] == 0).all()


def test_csv_round_trip(flight, tmp_path):
    _, r = flight
    got = read_csv(r.write_csv(tmp_path / "f.csv"))
    assert list(got) == list(LOG_COLUMNS)
    for c in LOG_COLUMNS:
        np.testing.assert_allclose(got[c], r.log[c], rtol=1e-5, atol=1e-9, equal_nan=True, err_msg=c)


def test_deterministic_per_seed(flight):
    _, r = flight
    again = fly(seed=3, **SMALL)
    other = fly(seed=4, **{**SMALL, "distance": 0.4})
    for c in LOG_COLUMNS:
        if not c.endswith("_ms"):
            np.testing.assert_array_equal(again.log[c], r.log[c], err_msg=c)
    assert not np.array_equal(other.log["y_m"], r.log["y_m"][:len(other.log["y_m"])])


def test_busy_pipeline_drops_frames():
    r = fly(seed=1, frame_ms=80.0, latency_ms=130.0, max_time_s=1.0, **{**SMALL, "distance": 5.0})
    p = r.log["processed"][:30]
    np.testing.assert_array_equal(np.flatnonzero(p), np.arange(0, 30, 3))  # 80 ms: every third frame
    assert np.isnan(r.log["cmd_pitch"][1]) and np.isnan(r.log["vp_meas_x"][1])
    assert r.summary["ended"] == "timeout" and not r.summary["reached_end"]


def test_wall_contact_ends_the_run():
    """Heading 0.5 rad off the axis with the commands 3 s late: the delayed corrections
    overshoot into a wall; the run ends on the contact, the drone's edge at the wall."""
    r = fly(seed=2, start_yaw=0.5, latency_ms=3000.0, **{**SMALL, "distance": 5.0})
    s = r.summary
    assert s["wall_contact"] and s["ended"] == "wall" and not s["reached_end"]
    assert abs(r.log["y_m"][-1]) == pytest.approx(0.75 - 0.275, abs=1e-6)
    assert (np.abs(r.log["y_m"][:-1]) < 0.475).all()


def test_back_wall_contact_ends_the_run():
    """A gust pushes a slow drone that starts near the corridor's closed start back into it:
    a contact (the drone's edge at the back wall), not a camera outside the corridor."""
    r = fly(seed=1, controller="thesis", gusts=True, start_x=0.35, max_time_s=4.0, **{**SMALL, "speed": 0.2})
    s = r.summary
    assert s["wall_contact"] and s["ended"] == "wall" and not s["reached_end"]
    assert r.log["x_m"][-1] == pytest.approx(0.275, abs=1e-6)
    assert (r.log["x_m"][:-1] > 0.275).all()
    with pytest.raises(ValueError, match="start_x"):
        FlightConfig(start_x=0.2)


def test_thesis_controller_and_newton_euler_stay_in_the_corridor():
    for kw in (dict(controller="thesis"), dict(dynamics="newton-euler", gusts=True)):
        r = fly(seed=5, **SMALL, **kw)
        assert r.summary["reached_end"] and not r.summary["wall_contact"], kw
        assert r.summary["max_abs_y_m"] < 0.3, kw
    assert np.nanmax(np.abs(r.log["wind_x_mps"])) > 0.01  # the gusts blew


def test_lines_run_out_at_a_junction():
    """The goal lies past the opening of a T-junction: the boundary lines end, the drone lands."""
    r = fly(seed=1, resolution=(256, 144), distance=5.0, speed=0.5, end_gap=-0.8, device="cpu")
    s = r.summary
    assert s["ended"] == "lines_out" and not s["wall_contact"] and not s["reached_end"], s
    assert (r.log["support"][-30:] < 3).all()  # a second of too few lines that agree with the tracker
    # where the camera loses the floor and ceiling edges (about 2.5 m before the opening at 5.2 m),
    # short of the far wall
    assert 5.2 - 2.5 < r.log["x_m"][-1] < 5.2 + 1.5 - 0.275
    assert r.summary["max_abs_y_m"] < 0.3


def test_config_errors_name_the_option():
    with pytest.raises(ValueError, match="`distance`"):
        FlightConfig(distance=-1.0)
    with pytest.raises(ValueError, match="`controller`"):
        FlightConfig(controller="pid")
    with pytest.raises(ValueError, match="`latency_ms`"):
        FlightConfig(latency_ms=10.0, frame_ms=50.0)
    with pytest.raises(TypeError, match="`gusts`"):
        FlightConfig(gusts=1)
    with pytest.raises(ValueError, match="`resolution`"):
        FlightConfig(resolution="big")
    with pytest.raises(TypeError, match="`disturbances`"):
        FlightConfig(disturbances={"gust_sigma": 1.0})
    with pytest.raises(ValueError, match="`end_gap`"):
        FlightConfig(end_gap=-0.5, junction=None)
    assert parse_resolution("320x180") == (320, 180)
    assert parse_resolution(0.2) == (592, 333) and parse_resolution(0.025) == (208, 117)  # Table 4.1 sizes
    assert FlightConfig(disturbances=Disturbances.calm()).to_dict()["disturbances"]["gust_sigma"] == 0.0
    assert Camera.ardrone2(*parse_resolution("256x144")).hfov_deg == pytest.approx(92.0)


def test_gyro_gate_undoes_a_jump_without_a_turn():
    from types import SimpleNamespace

    from vpaccel.sim._frontend import FrontEnd

    cam = Camera.ardrone2(256, 144)
    fe = FrontEnd("default", camera=cam, corridor_width=1.5, altitude=1.0, speed=0.3, goal_x=5.0, start_x=1.0,
                  dt=1 / 30)
    trk = SimpleNamespace(x=np.array([cam.cx, 71.5]), P=np.eye(2), x_prior=None, P_prior=np.eye(2) * 2)
    fe.tracker = trk

    def frame(vp_x, yaw_rate):
        trk.x_prior, trk.x = trk.x.copy(), np.array([vp_x, 71.5])
        return fe._gyro_gate(yaw_rate, 1 / 30)

    assert not frame(cam.cx, 0.0)  # the first frame sets the heading
    assert frame(cam.cx + 60.0, 0.0) and trk.x[0] == cam.cx  # a 0.4 rad jump, the gyro still: undone
    np.testing.assert_array_equal(trk.P, np.eye(2) * 2)
    assert not frame(cam.cx + cam.fx * math.tan(0.01), 0.3)  # a real turn of 0.01 rad in a frame
    for _ in range(70):  # a disagreement that lasts 2 s is accepted
        if not frame(cam.cx + 60.0, 0.0):
            break
    assert trk.x[0] == cam.cx + 60.0


def test_detector_preset_scales_the_default_to_small_frames():
    from vpaccel.sim._frontend import detector_preset
    from vpaccel.stages import PRESETS

    assert detector_preset("default", 576) == "default" and detector_preset("thesis", 256) == "thesis"
    p, d = detector_preset("default", 256), PRESETS["default"]
    assert p.peak_threshold == 7 and p.seg_min_length == pytest.approx(12 * 256 / 576)
    assert p.gauss_ksize == 3 and p.edge_threshold == 30.0
    assert (p.vp, p.segments, p.max_lines) == (d.vp, d.segments, d.max_lines)


def test_small_frame_preset_finds_the_corridor_vp_past_doors():
    """At 256x144 along the thesis's corridor (doors on both walls), the scaled preset's VP
    gives the heading and pitch to 0.05 rad of the renderer's exact VP in nearly every frame
    (the unscaled default preset: in about 9 of 10; its misses sit on door frames)."""
    from vpaccel.detector import Detector
    from vpaccel.sim import Effects, Renderer
    from vpaccel.sim._frontend import detector_preset
    from vpaccel.sim.world import corridor_preset

    cam = Camera.ardrone2(256, 144)
    ren = Renderer(cam, device="cpu", supersample=1)
    det = Detector((144, 256, 3), device="cpu", preset=detector_preset("default", 256), camera=cam)
    bad = n = 0
    for seed in (0, 2, 4):
        cor = corridor_preset("thesis", seed=seed, length=15.0, junction="t")
        rng = np.random.default_rng(seed)
        for k, x in enumerate(np.arange(1.0, 11.01, 0.25)):
            pose = Pose(x=float(x), y=float(rng.uniform(-0.3, 0.3)), z=float(rng.uniform(0.9, 1.1)),
                        yaw=float(rng.uniform(-0.1, 0.1)), pitch=float(rng.uniform(-0.05, 0.05)))
            d = det.detect(ren.render(cor, pose, effects=Effects(noise_sigma=2.0, noise_seed=k)).image)
            vt = ground_truth(cor, cam, pose).vp
            n += 1
            if d.vp is None:
                bad += 1
                continue
            pan = [math.atan((v - cam.cx) / cam.fx) for v in (d.vp[0], vt[0])]
            tilt = [math.atan((v - cam.cy) / cam.fy) for v in (d.vp[1], vt[1])]
            bad += max(abs(pan[0] - pan[1]), abs(tilt[0] - tilt[1])) > 0.05
    assert n == 123 and bad <= 2, bad

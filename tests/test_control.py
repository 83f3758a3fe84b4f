"""Controllers and the linear model: the thesis's flight law, PD with feed-forward, identification."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel.camera import Camera
from vpaccel.control import (ARDRONE2_LIMITS, Command, LateralFusion, LinearModel, PositionController, Target,
                             ThesisController, identify)
from vpaccel.geometry import CorridorPose

CAM = Camera.ardrone2(640, 360)


def test_command_clips_and_limits():
    c = Command(roll=2.0, pitch=-3.0, vz=0.5, yaw_rate=-0.25)
    assert (c.roll, c.pitch, c.vz, c.yaw_rate) == (1.0, -1.0, 0.5, -0.25)
    assert ARDRONE2_LIMITS.max_tilt == 0.21 and ARDRONE2_LIMITS.max_vz == 0.7 and ARDRONE2_LIMITS.max_yaw_rate == 1.75
    ph = ARDRONE2_LIMITS.physical(c)
    assert ph["roll"] == pytest.approx(0.21) and ph["vz"] == pytest.approx(0.35)
    with pytest.raises(ValueError, match="`roll` must be finite"):
        Command(roll=float("nan"))
    with pytest.raises(TypeError, match="`roll`"):
        Command(roll="0.5")


def test_thesis_flight_law_matches_the_listing():
    """Appendix B: yaw = 0.02 (-0.5 - pan_deg); (roll, pitch) = R(pan) (0, 0.1); altitude PD."""
    ctl = ThesisController()
    vp = (CAM.cx + 100.0, CAM.cy)
    pan = math.degrees(math.atan(100.0 / CAM.fx))
    c1 = ctl.update(vp=vp, camera=CAM, altitude_m=0.95, lines_seen=30, dt=1 / 30)
    assert c1.yaw_rate == pytest.approx(0.02 * (-0.5 - pan))
    assert c1.roll == pytest.approx(-0.1 * math.sin(math.radians(pan)))
    assert c1.pitch == pytest.approx(0.1 * math.cos(math.radians(pan)))
    # first cycle: past_altd = 0 as in the listing, so the D term saturates the clip
    assert c1.vz == pytest.approx(-0.2)
    c2 = ctl.update(vp=vp, camera=CAM, altitude_m=0.94, lines_seen=30, dt=1 / 30)
    assert c2.vz == pytest.approx(0.05 * (1000 - 940) / 100 + 0.9 * (950 - 940) / 100)
    c3 = ctl.update(vp=vp, camera=CAM, altitude_m=0.80, lines_seen=30, dt=1 / 30)
    assert c3.vz == pytest.approx(0.2)  # clipped at +-0.2
    # a VP right of the centre: turn right (negative yaw rate, counter-clockwise positive)
    assert c2.yaw_rate < 0


def test_thesis_landing_rule():
    ctl = ThesisController(land_after=3)
    for _ in range(4):
        c = ctl.update(vp=(CAM.cx, CAM.cy), camera=CAM, altitude_m=1.0, lines_seen=5, dt=0.03)
        assert not c.land
    c = ctl.update(vp=(CAM.cx, CAM.cy), camera=CAM, altitude_m=1.0, lines_seen=5, dt=0.03)
    assert c.land and (c.roll, c.pitch, c.vz, c.yaw_rate) == (0, 0, 0, 0)
    assert ctl.update(vp=(CAM.cx, CAM.cy), camera=CAM, altitude_m=1.0, lines_seen=50, dt=0.03).land


def test_linear_model_step_is_the_exact_ode_solution():
    m = LinearModel.thesis()
    v0, u, dt = np.array([0.2, -0.1, 0.0, 0.3]), np.array([0.5, -0.2, 0.3, -1.0]), 0.05
    ka, kb = np.array(m.ka), np.array(m.kb)
    exact = ka * u / kb + (v0 - ka * u / kb) * np.exp(-kb * dt)
    assert np.allclose(m.step(v0, u, dt), exact)
    # Euler with tiny steps agrees
    v = v0.copy()
    for _ in range(5000):
        v = v + m.accel(v, u) * (dt / 5000)
    assert np.allclose(v, exact, atol=1e-5)
    assert np.allclose(m.command(m.accel(v0, u), v0), u)
    assert len(m.K) == 8


def _simulate(model, U, dt, rng, noise):
    V = np.zeros_like(U)
    for i in range(1, len(U)):
        V[i] = model.step(V[i - 1], U[i - 1], dt)
    return V + rng.normal(0.0, noise, V.shape)


def test_identify_recovers_known_constants_from_noisy_logs():
    rng = np.random.default_rng(0)
    true = LinearModel(ka=(1.8, 2.4, 3.0, 7.0), kb=(0.4, 0.7, 3.5, 4.0))
    dt = 1 / 30
    U = np.repeat(rng.uniform(-1, 1, (120, 4)), 15, axis=0)  # a command held 0.5 s at a time
    V = _simulate(true, U, dt, rng, noise=0.003)
    fit = identify(U, V, dt)
    assert np.allclose(fit.ka, true.ka, rtol=0.05)
    assert np.allclose(fit.kb, true.kb, rtol=0.08)
    assert all(f.r2 > 0.8 and f.rms > 0 and f.n == len(U) - 2 for f in fit.fits)
    # the residual RMS is about the acceleration noise of central differences of the velocity noise
    assert fit.fits[0].rms == pytest.approx(0.003 / dt / math.sqrt(2), rel=0.3)
    # the same from Command objects and from sample times
    cmds = [Command(roll=u[1], pitch=u[0], vz=u[2], yaw_rate=u[3]) for u in U]
    fit2 = identify(cmds, V, np.arange(len(U)) * dt)
    assert np.allclose(fit2.K, fit.K)


def test_identify_rejects_bad_logs():
    with pytest.raises(ValueError, match="commands"):
        identify(np.zeros((10, 3)), np.zeros((10, 3)), 0.1)
    with pytest.raises(ValueError, match="excite"):
        identify(np.zeros((50, 4)), np.zeros((50, 4)), 0.1)
    with pytest.raises(ValueError, match="dt"):
        identify(np.ones((10, 4)), np.ones((10, 4)), np.zeros(10))


def _pose(y, heading=0.0, std=0.02):
    return CorridorPose(heading=heading, pitch=0.0, offset_ratio=y / 1.5, offset=y, height=None, heading_std=0.001,
                        pitch_std=0.001, offset_ratio_std=std / 1.5, offset_std=std, height_std=None, vp=(0.0, 0.0))


def _fly(target, steps, dt=1 / 30, y0=0.0, z0=1.0, model=None):
    """The PD loop on the linear model: the body frame is the corridor frame (heading 0)."""
    model = model or LinearModel.thesis()
    ctl = PositionController(model, fusion=LateralFusion(y0=y0, p0=0.01))
    v = np.zeros(4)
    pos = np.array([0.0, y0, z0, 0.0])
    ys, zs = [], []
    for _ in range(steps):
        cmd = ctl.update(pose=_pose(pos[1], pos[3]), velocity_body=v, altitude_m=pos[2], dt=dt, target=target)
        u = cmd.as_array()
        v_new = model.step(v, u, dt)
        pos = pos + 0.5 * (v + v_new) * dt
        v = v_new
        ys.append(pos[1])
        zs.append(pos[2])
    return np.array(ys), np.array(zs), ctl


def test_pd_loop_reaches_a_lateral_step_within_the_overshoot():
    """A 0.3 m step sideways and a 0.5 m climb: settled within 5 s, overshoot under 10 %."""
    ys, zs, _ = _fly(Target(x=0.0, y=0.3, z=1.5), steps=300)
    assert abs(ys[-1] - 0.3) < 0.01 and abs(zs[-1] - 1.5) < 0.01
    assert ys.max() - 0.3 < 0.1 * 0.3
    assert zs.max() - 1.5 < 0.1 * 0.5
    t_settle = np.flatnonzero(np.abs(ys - 0.3) > 0.02 * 0.3)
    assert t_settle.size == 0 or t_settle[-1] / 30 < 5.0


def test_feed_forward_follows_a_cruise_without_lag():
    """The thesis's [0.5 t, 0, 1, 0]: with feed-forward the along-corridor error stays small."""
    model = LinearModel.thesis()
    ctl = PositionController(model)
    v, x, dt = np.zeros(4), 0.0, 1 / 30
    errs = []
    for k in range(600):
        t = (k + 1) * dt
        cmd = ctl.update(pose=_pose(0.0), velocity_body=v, altitude_m=1.0, dt=dt)
        v_new = model.step(v, cmd.as_array(), dt)
        x += 0.5 * (v[0] + v_new[0]) * dt
        v = v_new
        errs.append(0.5 * t - x)
    assert abs(errs[-1]) < 0.02 and max(abs(e) for e in errs[300:]) < 0.02


def test_lateral_fusion_thesis_weight_and_kalman():
    f = LateralFusion(mode="thesis")
    assert f.update(vy=0.0, dt=0.1, y_vp=1.0) == pytest.approx(0.9)  # y = 0.1 y_odom + 0.9 y_vp
    k = LateralFusion(y0=0.0, p0=1e-6, odom_std=0.01)
    assert k.update(vy=0.0, dt=0.1, y_vp=1.0, y_vp_std=10.0) < 0.01  # a poor vision offset barely moves it
    k2 = LateralFusion(y0=0.0, p0=1.0)
    assert k2.update(vy=0.0, dt=0.1, y_vp=1.0, y_vp_std=0.01) == pytest.approx(1.0, abs=1e-3)
    assert k2.update(vy=0.5, dt=0.2) == pytest.approx(1.1, abs=1e-3)  # no vision: odometry
    with pytest.raises(ValueError, match="mode"):
        LateralFusion(mode="average")


def test_position_controller_arguments():
    with pytest.raises(TypeError, match="model"):
        PositionController(model="fast")
    with pytest.raises(ValueError, match="kp"):
        PositionController(kp=(1, 2, 3))
    ctl = PositionController()
    with pytest.raises(ValueError, match="velocity_body"):
        ctl.update(pose=None, velocity_body=(0, 0), altitude_m=1.0, dt=0.1)
    with pytest.raises(ValueError, match="dt"):
        ctl.update(pose=None, velocity_body=(0, 0, 0, 0), altitude_m=1.0, dt=0.0)
    c = ctl.update(pose=None, velocity_body=(0, 0, 0, 0), altitude_m=1.0, dt=0.1)
    assert isinstance(c, Command) and all(-1 <= v <= 1 for v in (c.roll, c.pitch, c.vz, c.yaw_rate))

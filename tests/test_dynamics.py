"""The simulated AR.Drone's dynamics against analytic solutions: the linear model's step
responses (eqs. 5.8-5.11), Newton-Euler's hover and steady states (eqs. 5.2-5.7), piecewise
commands and terminal events of the integrator, the disturbance processes."""

import math

import numpy as np
import pytest

from vpaccel.sim.dynamics import GRAVITY, Environment, LinearDrone, NewtonEulerDrone, integrate, make_dynamics
from vpaccel.sim.world import Disturbances

LIMITS = {"max_tilt": 0.21, "max_vz": 0.7, "max_yaw_rate": 1.75}  # the AR.Drone 2.0 defaults


class Model:
    """A per-axis linear model dv/dt = K_a u - K_b v written out here (the reference)."""

    def __init__(self, ka, kb):
        self.ka, self.kb = np.asarray(ka, float), np.asarray(kb, float)

    def accel(self, v, u):
        return self.ka * np.asarray(u, float) - self.kb * np.asarray(v, float)


KA, KB = (2.0, 1.8, 1.4, 3.5), (0.55, 0.5, 2.0, 2.0)
MODEL = Model(KA, KB)


def step_v(ka, kb, u, t):
    return ka / kb * u * (1 - np.exp(-kb * t))


def step_x(ka, kb, u, t):
    return ka / kb * u * (t - (1 - np.exp(-kb * t)) / kb)


# command index (roll, pitch, vz, yaw_rate) -> model axis, state index of the velocity, of the position
AXES = {"forward": (1, 0, 4, 0), "lateral": (0, 1, 5, 1), "climb": (2, 2, 6, 2), "yaw": (3, 3, 7, 3)}


@pytest.mark.parametrize("axis", list(AXES))
def test_linear_step_response_is_analytic(axis):
    ci, mi, vi, pi = AXES[axis]
    dyn = LinearDrone(MODEL, limits=LIMITS)
    u = np.zeros(4)
    u[ci] = 0.6
    s0 = dyn.initial_state(x=1.0, y=0.0, z=1.0)
    for t in (0.1, 0.7, 2.5):
        s = integrate(dyn, s0, 0.0, t, [(0.0, u)]).state
        assert s[vi] == pytest.approx(step_v(KA[mi], KB[mi], 0.6, t), abs=1e-6)
        assert s[pi] - s0[pi] == pytest.approx(step_x(KA[mi], KB[mi], 0.6, t), abs=1e-6)


def test_linear_command_switch_is_exact():
    """A command arriving mid-interval (latency): the two-piece analytic solution."""
    dyn = LinearDrone(MODEL, limits=LIMITS)
    ka, kb = KA[0], KB[0]
    s = integrate(dyn, dyn.initial_state(x=0.0, y=0.0, z=1.0), 0.0, 2.0,
                  [(0.0, [0, 0.5, 0, 0]), (0.8, [0, -0.2, 0, 0])]).state
    v1 = step_v(ka, kb, 0.5, 0.8)
    v_inf = ka / kb * -0.2
    expect = v_inf + (v1 - v_inf) * math.exp(-kb * 1.2)
    assert s[4] == pytest.approx(expect, abs=1e-6)


def test_linear_wind_sets_the_steady_velocity():
    dyn = LinearDrone(MODEL, limits=LIMITS)
    env = Environment(wind=(0.0, 0.2, 0.0), drift=(0.0, 0.05, 0.0))
    s = integrate(dyn, dyn.initial_state(x=0.0, y=0.0, z=1.0), 0.0, 30.0, [(0.0, [0, 0.1, 0, 0])], env).state
    assert s[4] == pytest.approx(KA[0] / KB[0] * 0.1, abs=1e-5)
    assert s[5] == pytest.approx(0.25, abs=1e-5)


def test_linear_heading_rotates_the_path():
    """Flying forward with a fixed heading psi moves along (cos psi, sin psi)."""
    dyn = LinearDrone(MODEL, limits=LIMITS)
    s0 = dyn.initial_state(x=0.0, y=0.0, z=1.0, yaw=0.3)
    s = integrate(dyn, s0, 0.0, 3.0, [(0.0, [0, 0.4, 0, 0])]).state
    d = step_x(KA[0], KB[0], 0.4, 3.0)
    assert s[:2] == pytest.approx([d * math.cos(0.3), d * math.sin(0.3)], abs=1e-6)


def test_newton_euler_hovers_in_place():
    dyn = NewtonEulerDrone(MODEL, limits=LIMITS)
    s0 = dyn.initial_state(x=2.0, y=0.1, z=1.0, yaw=0.2)
    s = integrate(dyn, s0, 0.0, 5.0, [(0.0, [0, 0, 0, 0])]).state
    np.testing.assert_allclose(s, s0, atol=1e-9)


def test_newton_euler_steady_forward_speed_and_tilt():
    """Pitch command u: tilt u * max_tilt, speed g tan(tilt) / K_b (thrust holds the height)."""
    dyn = NewtonEulerDrone(MODEL, limits=LIMITS)
    s = integrate(dyn, dyn.initial_state(x=0.0, y=0.0, z=1.0), 0.0, 25.0, [(0.0, [0, 0.5, 0, 0])]).state
    tilt = 0.5 * 0.21
    assert s[7] == pytest.approx(tilt, abs=1e-6)
    assert s[3] == pytest.approx(GRAVITY * math.tan(tilt) / KB[0], rel=1e-4)
    assert s[2] == pytest.approx(1.0, abs=1e-4)  # height held while tilting


def test_newton_euler_lateral_climb_and_yaw_rates():
    dyn = NewtonEulerDrone(MODEL, limits=LIMITS)
    s = integrate(dyn, dyn.initial_state(x=0.0, y=0.0, z=1.0), 0.0, 25.0, [(0.0, [0.3, 0, 0.5, 0.2])]).state
    assert s[11] == pytest.approx(0.2 * 1.75, rel=1e-5)  # yaw rate
    assert s[5] == pytest.approx(0.5 * 0.7, rel=1e-5)  # climb rate
    # steady state of a turning, drag-damped body in its heading frame:
    # 0 = -K_bx vx + r vy,  0 = a - K_by vy - r vx,  a = g tan(roll)
    a, r = GRAVITY * math.tan(0.3 * 0.21), 0.2 * 1.75
    vy = a * KB[0] / (KB[0] * KB[1] + r * r)
    np.testing.assert_allclose(dyn.velocity_body(s)[:2], [r * vy / KB[0], vy], rtol=1e-5)


def test_newton_euler_agrees_with_the_linear_model_for_small_commands():
    """With K_a = g max_tilt (small-angle thrust), the two models give nearly the same path."""
    model = Model((GRAVITY * 0.21, GRAVITY * 0.21, 0.7 * 2.0, 1.75 * 10.0), (0.55, 0.5, 2.0, 10.0))
    lin, ne = LinearDrone(model, limits=LIMITS), NewtonEulerDrone(model, limits=LIMITS)
    cmds = [(0.0, [0.1, 0.2, 0, 0]), (1.5, [-0.1, 0.1, 0, 0])]
    a = integrate(lin, lin.initial_state(x=0, y=0, z=1), 0.0, 4.0, cmds).state
    b = integrate(ne, ne.initial_state(x=0, y=0, z=1), 0.0, 4.0, cmds).state
    assert np.abs(a[:2] - b[:2]).max() < 0.05  # the attitude loop's lag, ~0.1 s at ~0.5 m/s
    assert abs(a[0]) > 0.5


def test_wall_event_stops_at_the_analytic_time():
    dyn = LinearDrone(MODEL, limits=LIMITS)
    s0 = dyn.initial_state(x=0.0, y=0.0, z=1.0)
    seg = integrate(dyn, s0, 0.0, 10.0, [(0.0, [0.5, 0, 0, 0])], events={"wall": lambda t, s: 0.3 - abs(s[1])})
    assert seg.event == "wall"
    assert step_x(KA[1], KB[1], 0.5, seg.t) == pytest.approx(0.3, abs=1e-6)
    assert seg.state[1] == pytest.approx(0.3, abs=1e-6)


def test_yaw_bias_drifts_the_heading():
    dyn = LinearDrone(MODEL, limits=LIMITS)
    env = Environment(yaw_bias=math.radians(2.0))
    s = integrate(dyn, dyn.initial_state(x=0, y=0, z=1), 0.0, 20.0, [(0.0, [0, 0, 0, 0])], env).state
    # steady yaw rate K_a,yaw / K_b,yaw * bias / max_yaw_rate
    assert s[7] == pytest.approx(KA[3] / KB[3] * math.radians(2.0) / 1.75, rel=1e-5)


def test_disturbances_are_seeded_and_have_their_sigma():
    d = Disturbances(gust_sigma=0.3, gust_tau=0.5, drift_sigma=0.0, yaw_drift_deg_s=1.0)
    a = [e.wind for _, e in zip(range(50), d.sampler(seed=4, dt=0.1))]
    b = [e.wind for _, e in zip(range(50), d.sampler(seed=4, dt=0.1))]
    c = [e.wind for _, e in zip(range(50), d.sampler(seed=5, dt=0.1))]
    assert a == b and a != c
    w = np.array([e.wind for _, e in zip(range(20000), d.sampler(seed=1, dt=0.1))])
    assert w[:, 0].std() == pytest.approx(0.3, rel=0.1)
    lag = int(0.5 / 0.1)  # autocorrelation exp(-1) at one time constant
    r = np.corrcoef(w[:-lag, 0], w[lag:, 0])[0, 1]
    assert r == pytest.approx(math.exp(-1), abs=0.06)
    assert abs(next(d.sampler(seed=1, dt=0.1)).yaw_bias) == pytest.approx(math.radians(1.0))
    calm = next(Disturbances.calm().sampler(seed=1, dt=0.1))
    assert calm.wind == (0.0, 0.0, 0.0) and calm.drift == (0.0, 0.0, 0.0) and calm.yaw_bias == 0.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="`dynamics`"):
        make_dynamics("quadratic", model=MODEL, limits=LIMITS)
    with pytest.raises(TypeError, match="`model`"):
        LinearDrone(object(), limits=LIMITS)
    with pytest.raises(ValueError, match="`model`"):
        LinearDrone(Model(KA, (0.5, 0.0, 1.0, 1.0)), limits=LIMITS)
    with pytest.raises(TypeError, match="`limits`"):
        LinearDrone(MODEL, limits={"max_tilt": 0.2})
    dyn = LinearDrone(MODEL, limits=LIMITS)
    with pytest.raises(ValueError, match="`command`"):
        integrate(dyn, dyn.initial_state(x=0, y=0, z=1), 0.0, 1.0, [(0.0, [0, 0, 0])])
    with pytest.raises(ValueError, match="`commands`"):
        integrate(dyn, dyn.initial_state(x=0, y=0, z=1), 0.0, 1.0, [(0.5, [0, 0, 0, 0])])
    with pytest.raises(ValueError, match="`gust_sigma`"):
        Disturbances(gust_sigma=-1.0)
    with pytest.raises(ValueError, match="`gust_tau`"):
        Disturbances(gust_tau=0.0)

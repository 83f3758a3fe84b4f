"""AR.Drone 2.0 dynamics behind its attitude-stabilised command interface.

Two models of the same drone, both driven by the normalised commands of
:class:`vpaccel.control.Command` (``roll``, ``pitch``, ``vz``, ``yaw_rate``, each in [-1, 1]):

- :class:`LinearDrone`, the thesis's identified model (eqs. 5.8-5.11): per axis
  ``dv/dt = K_a u - K_b v`` in the body frame, for the forward and lateral speeds, the
  climb rate and the yaw rate. It is :class:`vpaccel.control.LinearModel` itself, so the
  model a user identifies with :func:`vpaccel.control.identify` is the model that flies.
- :class:`NewtonEulerDrone`, the rigid-body model of eqs. 5.2-5.7 (thrust along the body's
  up axis, three torques) with the firmware's inner loops modelled as PD attitude loops,
  a proportional yaw-rate loop and a climb-rate loop, and linear drag. Its drag and climb
  gains are the linear model's ``K_b``, so the two agree where the linear model is valid
  (small tilts, slow manoeuvres).

Both see the same :class:`Environment` over an integration interval: the wind (gusts) and
the drift (a slowly wandering velocity the drone's own stabiliser slides with: the
"accumulation of measurement errors" of chapter 5.3) enter through the drag, the yaw drift
as a bias of the yaw rate. Integration is scipy's :func:`scipy.integrate.solve_ivp`
(RK45, relative tolerance 1e-7) between command changes, with terminal events for the
corridor's walls and the goal (:func:`integrate`).

Frames (as :mod:`vpaccel.camera`): world X along the corridor, Y left, Z up; the body
frame is forward-left-up; ``pitch > 0`` is nose down (accelerates forward), ``roll > 0``
lowers the right side (accelerates to the right, -Y), ``yaw > 0`` turns left. Commands
follow ardrone_autonomy's ``cmd_vel``: ``pitch > 0`` flies forward, ``roll > 0`` flies
left, ``vz > 0`` climbs, ``yaw_rate > 0`` turns left.

References
----------
The thesis, chapter 5.4, eqs. 5.2-5.13; THESIS-NOTES.md section 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..camera import Pose, rotation_body_to_world

__all__ = [
    "GRAVITY",
    "DYNAMICS",
    "Environment",
    "LinearDrone",
    "NewtonEulerDrone",
    "Segment",
    "integrate",
    "make_dynamics",
]

GRAVITY = 9.81
#: Names accepted by :func:`make_dynamics`.
DYNAMICS = ("linear", "newton-euler")


@dataclass(frozen=True)
class Environment:
    """What acts on the drone over one integration interval (held constant over it).

    Attributes
    ----------
    wind : (3,) float
        Air velocity in the world frame, m/s (gusts).
    drift : (3,) float
        The velocity (world frame, m/s) the drone's stabiliser slides with when it holds
        "zero": an error of its onboard velocity estimate. Enters like wind.
    yaw_bias : float
        Added to the commanded yaw rate, rad/s (gyro drift).
    """

    wind: tuple = (0.0, 0.0, 0.0)
    drift: tuple = (0.0, 0.0, 0.0)
    yaw_bias: float = 0.0

    def __post_init__(self):
        from .._checks import check_number, real_array

        for name in ("wind", "drift"):
            v = real_array(getattr(self, name), name, shape=((3,),), what="3 finite values (m/s, world frame)")
            if np.abs(v).max() > 1e3:
                raise ValueError(f"`{name}` must be within 1e3 m/s; got {v.tolist()}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        object.__setattr__(self, "yaw_bias", check_number(self.yaw_bias, "yaw_bias", lo=-100.0, hi=100.0))

    @property
    def air(self) -> np.ndarray:
        """Wind plus drift: the velocity the drag relaxes the drone towards, world frame."""
        return np.asarray(self.wind, np.float64) + np.asarray(self.drift, np.float64)


CALM = Environment()


def _command_vector(command: Any) -> np.ndarray:
    """(roll, pitch, vz, yaw_rate) of a Command, clipped to [-1, 1]."""
    if hasattr(command, "roll"):
        u = np.array([command.roll, command.pitch, command.vz, command.yaw_rate], np.float64)
    else:
        from .._checks import real_array

        u = real_array(command, "command", finite=False, what="a Command or 4 numbers (roll, pitch, vz, yaw_rate)").reshape(-1)
        if u.shape != (4,):
            raise ValueError(f"`command` must be a Command or 4 numbers (roll, pitch, vz, yaw_rate); got shape {u.shape}")
    if not np.isfinite(u).all():
        raise ValueError(f"`command` must be finite; got {u.tolist()}")
    return np.clip(u, -1.0, 1.0)


def _start(x: Any, y: Any, z: Any, yaw: Any) -> tuple:
    """A start position and heading, each a finite real number."""
    from .._checks import check_number

    return tuple(check_number(v, n) for v, n in ((x, "x"), (y, "y"), (z, "z"), (yaw, "yaw")))


def _state(s: Any, n: int) -> np.ndarray:
    """A finite state vector of ``n`` values (what ``initial_state`` gives)."""
    from .._checks import real_array

    return real_array(s, "s", shape=((n,),), what=f"a finite state of {n} values (from initial_state)")


def _limits(limits: Any) -> tuple[float, float, float]:
    """(max tilt rad, max climb m/s, max yaw rate rad/s) from ARDRONE2_LIMITS-like objects."""
    if limits is None:
        from ..control import ARDRONE2_LIMITS

        limits = ARDRONE2_LIMITS
    get = limits.get if isinstance(limits, dict) else lambda k, d=None: getattr(limits, k, d)
    tilt = get("max_tilt") or get("euler_angle_max") or get("tilt")
    vz = get("max_vz") or get("control_vz_max") or get("vz")
    yaw = get("max_yaw_rate") or get("control_yaw") or get("yaw_rate")
    if None in (tilt, vz, yaw):
        from .._checks import describe

        raise TypeError(f"`limits` must give the max tilt, vertical speed and yaw rate; got {describe(limits)}")
    return float(tilt), float(vz), float(yaw)


def _gains(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """(K_a, K_b) per axis (forward, lateral, climb, yaw) of a LinearModel.

    Read back through ``model.accel`` itself (the contract's one method), so that any
    parametrisation of the model gives the same numbers: ``accel(0, e_i) = K_a``,
    ``accel(e_i, 0) = -K_b``.
    """
    if not callable(getattr(model, "accel", None)):
        raise TypeError(f"`model` must be a vpaccel.control.LinearModel (with `accel`); got {type(model).__name__}")
    eye = np.eye(4)
    zero = np.zeros(4)
    ka = np.array([float(np.asarray(model.accel(zero, eye[i]), np.float64).reshape(-1)[i]) for i in range(4)])
    kb = np.array([-float(np.asarray(model.accel(eye[i], zero), np.float64).reshape(-1)[i]) for i in range(4)])
    if not (np.isfinite(ka).all() and np.isfinite(kb).all()) or (kb <= 0).any():
        raise ValueError(f"`model` must have finite gains and positive damping K_b; got K_a={ka}, K_b={kb}")
    return ka, kb


def _default_model() -> Any:
    from ..control import LinearModel

    return LinearModel.thesis()


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


class LinearDrone:
    """The thesis's linear model (eqs. 5.8-5.11) as a simulated drone.

    State ``s = (x, y, z, yaw, v_forward, v_left, v_up, yaw_rate)``: world position, heading
    and the body-frame velocities of the model. Per axis ``dv/dt = K_a u - K_b (v - a)``
    with ``a`` the air velocity (wind plus drift) in the body frame (zero for the climb and
    yaw axes); the body frame turns with the heading, so the transport term ``-r x v``
    keeps the world velocity when only the heading changes (the thesis neglects it; it
    matters only while turning).

    The model has no attitude; the camera's pitch and roll are the tilt that produces the
    model's thrust acceleration ``K_a u``: ``pitch = atan(K_a,x u_pitch / g)``,
    ``roll = -atan(K_a,y u_roll / g)``.

    Parameters
    ----------
    model : vpaccel.control.LinearModel or None
        None: ``LinearModel.thesis()``.
    limits : ARDRONE2_LIMITS-like or None
        Only the yaw-rate limit is used (to express the yaw drift as a command offset).
    """

    name = "linear"
    size = 8

    def __init__(self, model: Any = None, *, limits: Any = None):
        self.model = _default_model() if model is None else model
        if not hasattr(self.model, "accel"):
            raise TypeError(f"`model` must be a vpaccel.control.LinearModel; got {type(self.model).__name__}")
        self.ka, self.kb = _gains(self.model)
        self.max_tilt, self.max_vz, self.max_yaw_rate = _limits(limits)

    def initial_state(self, *, x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
        x, y, z, yaw = _start(x, y, z, yaw)
        return np.array([x, y, z, yaw, 0.0, 0.0, 0.0, 0.0], np.float64)

    def derivative(self, t: float, s: np.ndarray, u: np.ndarray, env: Environment) -> np.ndarray:
        """ds/dt for the command vector ``u`` = (roll, pitch, vz, yaw_rate)."""
        psi = s[3]
        rot = _rz(psi)
        air = rot.T @ env.air[:2]
        v = np.array([s[4] - air[0], s[5] - air[1], s[6], s[7]])
        cmd = np.array([u[1], u[0], u[2], u[3] + env.yaw_bias / self.max_yaw_rate])
        acc = np.asarray(self.model.accel(v, cmd), np.float64).reshape(4)
        r = s[7]
        vw = rot @ s[4:6]
        return np.array([vw[0], vw[1], s[6], r, acc[0] + r * s[5], acc[1] - r * s[4], acc[2], acc[3]])

    def position(self, s: np.ndarray) -> np.ndarray:
        return s[:3]

    def velocity_body(self, s: np.ndarray) -> np.ndarray:
        """(forward, left, up) velocity in the body frame, m/s."""
        return s[4:7].copy()

    def yaw_rate(self, s: np.ndarray) -> float:
        return float(s[7])

    def attitude(self, s: np.ndarray, u: Any) -> tuple[float, float, float]:
        """(yaw, pitch, roll) of the body, radians, under the command ``u`` in force."""
        u = _command_vector(u)
        return (float(s[3]), math.atan(self.ka[0] * u[1] / GRAVITY), -math.atan(self.ka[1] * u[0] / GRAVITY))

    def pose(self, s: np.ndarray, u: np.ndarray) -> Pose:
        s = _state(s, 8)
        yaw, pitch, roll = self.attitude(s, u)
        return Pose(x=float(s[0]), y=float(s[1]), z=float(s[2]), yaw=yaw, pitch=pitch, roll=roll)


@dataclass(frozen=True)
class Airframe:
    """Mass properties and inner-loop gains of :class:`NewtonEulerDrone`.

    Mass 0.42 kg (AR.Drone 2.0 with its indoor hull, Parrot's figure); moments of inertia
    of the order published for the AR.Drone (e.g. the TUM simulator's URDF); the inner
    loops settle the attitude in about 0.2 s as the AR.Drone's firmware does (its attitude
    step responses, chapter 5's references).
    """

    mass: float = 0.42
    ixx: float = 2.2e-3
    iyy: float = 2.9e-3
    izz: float = 5.3e-3
    attitude_omega: float = 20.0  # natural frequency of the attitude loops, rad/s
    attitude_zeta: float = 0.9  # their damping ratio
    yaw_gain: float = 10.0  # 1/s, yaw-rate loop (before the model's K_b,yaw is matched)

    def __post_init__(self):
        from .._checks import check_number

        for name in ("mass", "ixx", "iyy", "izz", "attitude_omega", "attitude_zeta", "yaw_gain"):
            v = check_number(getattr(self, name), name, lo=0.0, hi=1e4)
            if v < 1e-9:
                raise ValueError(f"`{name}` must be >= 1e-9; got {v}")
            object.__setattr__(self, name, v)


class NewtonEulerDrone:
    """The quadrotor rigid-body model (eqs. 5.2-5.7) under the firmware's inner loops.

    State ``s = (x, y, z, vx, vy, vz, roll, pitch, yaw, roll', pitch', yaw')``: world position
    and velocity, Z-Y-X Euler angles (the camera's conventions) and their rates.

    Translation: ``m a = R(yaw, pitch, roll) e_z u1 - m g e_z - m D (v - v_air)`` with
    ``D`` the linear drag (the linear model's ``K_b`` for forward and lateral motion, in
    the body's heading frame; none vertically, where the climb loop acts). Rotation:
    ``Ixx roll'' = u2 + (Iyy - Izz) pitch' yaw'``, ``Iyy pitch'' = u3 + (Izz - Ixx) roll' yaw'``,
    ``Izz yaw'' = u4`` (eqs. 5.5-5.7; the thesis prints ``pitch' yaw'`` in both of the first
    two, a typo of the standard form used here).

    Inner loops (the firmware): the commanded tilt is ``u * max_tilt`` (pitch forward,
    roll to the left lowers the left side: ``roll_d = -u_roll max_tilt``), held by PD
    torques that cancel the gyroscopic terms; the yaw rate by a proportional torque; the
    climb rate by the thrust, ``u1 = m (g + K_b,z (vz_d - vz)) / (cos roll cos pitch)``
    with ``vz_d = u_vz max_vz``.

    Parameters
    ----------
    model : vpaccel.control.LinearModel or None
        Supplies the drag and the climb and yaw loop gains (``K_b``); None:
        ``LinearModel.thesis()``.
    limits : ARDRONE2_LIMITS-like or None
    airframe : Airframe or None
    """

    name = "newton-euler"
    size = 12

    def __init__(self, model: Any = None, *, limits: Any = None, airframe: Airframe | None = None):
        self.model = _default_model() if model is None else model
        self.ka, self.kb = _gains(self.model)
        self.max_tilt, self.max_vz, self.max_yaw_rate = _limits(limits)
        self.airframe = airframe if airframe is not None else Airframe()
        if not isinstance(self.airframe, Airframe):
            raise TypeError(f"`airframe` must be an Airframe; got {type(self.airframe).__name__}")

    def initial_state(self, *, x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
        x, y, z, yaw = _start(x, y, z, yaw)
        s = np.zeros(12)
        s[:3] = (x, y, z)
        s[8] = yaw
        return s

    def _torques(self, s: np.ndarray, u: np.ndarray, env: Environment) -> np.ndarray:
        af = self.airframe
        w, z = af.attitude_omega, af.attitude_zeta
        roll_d, pitch_d = -u[0] * self.max_tilt, u[1] * self.max_tilt
        yaw_rate_d = u[3] * self.max_yaw_rate + env.yaw_bias
        dr, dp, dy = s[9], s[10], s[11]
        u2 = af.ixx * (w * w * (roll_d - s[6]) - 2 * z * w * dr) - (af.iyy - af.izz) * dp * dy
        u3 = af.iyy * (w * w * (pitch_d - s[7]) - 2 * z * w * dp) - (af.izz - af.ixx) * dr * dy
        u4 = af.izz * af.yaw_gain * (yaw_rate_d - dy)
        return np.array([u2, u3, u4])

    def derivative(self, t: float, s: np.ndarray, u: np.ndarray, env: Environment) -> np.ndarray:
        af = self.airframe
        roll, pitch, yaw = s[6], s[7], s[8]
        R = rotation_body_to_world(yaw, pitch, roll)
        cc = max(math.cos(roll) * math.cos(pitch), 0.2)
        u1 = af.mass * (GRAVITY + self.kb[2] * (u[2] * self.max_vz - s[5])) / cc
        rot = _rz(yaw)
        v_rel = rot.T @ (s[3:5] - env.air[:2])  # heading frame
        drag = rot @ (-self.kb[:2] * v_rel)
        acc = R[:, 2] * (u1 / af.mass) - np.array([0.0, 0.0, GRAVITY])
        acc[:2] += drag
        tau = self._torques(s, u, env)
        dr, dp, dy = s[9], s[10], s[11]
        ang = np.array([
            (tau[0] + (af.iyy - af.izz) * dp * dy) / af.ixx,
            (tau[1] + (af.izz - af.ixx) * dr * dy) / af.iyy,
            tau[2] / af.izz,
        ])
        return np.concatenate([s[3:6], acc, s[9:12], ang])

    def position(self, s: np.ndarray) -> np.ndarray:
        return s[:3]

    def velocity_body(self, s: np.ndarray) -> np.ndarray:
        """(forward, left, up) velocity in the heading frame (what navdata's vx, vy report), m/s."""
        v = np.empty(3)
        v[:2] = _rz(s[8]).T @ s[3:5]
        v[2] = s[5]
        return v

    def yaw_rate(self, s: np.ndarray) -> float:
        return float(s[11])

    def attitude(self, s: np.ndarray, u: np.ndarray) -> tuple[float, float, float]:
        return float(s[8]), float(s[7]), float(s[6])

    def pose(self, s: np.ndarray, u: np.ndarray) -> Pose:
        s = _state(s, 12)
        return Pose(x=float(s[0]), y=float(s[1]), z=float(s[2]), yaw=float(s[8]), pitch=float(s[7]),
                    roll=float(s[6]))


def make_dynamics(name: str = "linear", *, model: Any = None, limits: Any = None):
    """A :class:`LinearDrone` or a :class:`NewtonEulerDrone` by name (see :data:`DYNAMICS`)."""
    from .._checks import check_member

    check_member(name, "dynamics", DYNAMICS)
    if name == "linear":
        return LinearDrone(model, limits=limits)
    if name == "newton-euler":
        return NewtonEulerDrone(model, limits=limits)
    raise ValueError(f"`dynamics` must be one of {DYNAMICS}; got {name!r}")


@dataclass(frozen=True)
class Segment:
    """The result of :func:`integrate`: the state at ``t``, and the event that stopped it."""

    t: float
    state: np.ndarray
    event: str | None  # name of the terminal event that ended the interval early, or None


def integrate(dynamics, state: np.ndarray, t0: float, t1: float, commands: Sequence[tuple[float, Any]],
              env: Environment = CALM, *, events: dict[str, Callable] | None = None,
              rtol: float = 1e-7, atol: float = 1e-9) -> Segment:
    """Integrate the dynamics from ``t0`` to ``t1`` with piecewise-constant commands.

    Parameters
    ----------
    dynamics : LinearDrone or NewtonEulerDrone
    state : (dynamics.size,) float64
    t0, t1 : float
        Seconds, ``t1 >= t0``.
    commands : sequence of (t_start, command)
        Sorted by time; the first must start at or before ``t0``. Each command holds until
        the next one's start: the interval is integrated in pieces at those times, so a
        command change (a delayed command arriving) is never smoothed over.
    env : Environment
    events : dict name -> g(t, s)
        Terminal events (``g`` crossing zero ends the interval), e.g. a wall contact.
    rtol, atol : float
        Tolerances of scipy's RK45.

    Returns
    -------
    Segment
    """
    from scipy.integrate import solve_ivp

    from .._checks import check_number, real_array

    if not (hasattr(dynamics, "derivative") and hasattr(dynamics, "size")):
        raise TypeError(f"`dynamics` must be a LinearDrone or NewtonEulerDrone; got {type(dynamics).__name__}")
    state = real_array(state, "state", shape=((dynamics.size,),), what=f"({dynamics.size},) finite state values")
    t0 = check_number(t0, "t0", lo=-1e9, hi=1e9)
    t1 = check_number(t1, "t1", lo=t0, hi=t0 + 1e6)  # (seconds: one interval of a flight)
    if not isinstance(commands, (list, tuple)) or not all(isinstance(c, tuple) and len(c) == 2 for c in commands):
        raise TypeError(f"`commands` must be a sequence of (t_start, command) pairs; got {type(commands).__name__}")
    if not commands or commands[0][0] > t0 + 1e-12:
        raise ValueError(f"`commands` must start at or before t0={t0}; got {[c[0] for c in commands][:3]}")
    names = list(events or {})
    fns = []
    for name in names:
        g = events[name]
        fn = lambda t, s, g=g: g(t, s)  # noqa: E731
        fn.terminal = True
        fns.append(fn)
    s = np.asarray(state, np.float64).copy()
    for i, (start, command) in enumerate(commands):
        end = commands[i + 1][0] if i + 1 < len(commands) else t1
        a, b = max(start, t0), min(end, t1)
        if b <= a:
            continue
        u = _command_vector(command)
        sol = solve_ivp(lambda t, y: dynamics.derivative(t, y, u, env), (a, b), s, method="RK45",
                        rtol=rtol, atol=atol, events=fns or None)
        if sol.status < 0:
            raise RuntimeError(f"the integration failed at t={sol.t[-1]:.3f}: {sol.message}")
        s = sol.y[:, -1].copy()
        if sol.status == 1:
            hit = next(k for k, te in enumerate(sol.t_events) if len(te))
            return Segment(float(sol.t[-1]), s, names[hit])
    return Segment(float(t1), s, None)

"""Flight control of the corridor drone: the thesis's flight law, a position controller on
the linear model of chapter 5, and identification of that model.

Commands are AR.Drone-style, normalised to ``[-1, 1]`` (:class:`Command`: roll, pitch,
vertical speed, yaw rate); :data:`ARDRONE2_LIMITS` maps them to physical units (the
firmware's defaults: ``euler_angle_max`` 0.21 rad, ``control_vz_max`` 0.7 m/s,
``control_yaw`` 1.75 rad/s).

Sign conventions (ardrone_autonomy's ``cmd_vel``, and ``vpaccel.Pose``'s body axes
forward-left-up): ``pitch > 0`` flies forward (+x body), ``roll > 0`` flies left (+y),
``vz > 0`` climbs, ``yaw_rate > 0`` turns left.

* :class:`ThesisController`: Appendix B's ``height_control`` listing: yaw rate
  ``0.02 (-0.5 - pan_deg)``, a forward pitch of 0.1 rotated by the pan angle into roll and
  pitch, the altitude PD ``0.05 (1000 - altd) / 100 + 0.9 (altd_prev - altd) / 100``
  clipped to +-0.2 (altitude in mm, target 1 m), landing when fewer than 10 lines are seen
  after 1000 cycles.
* :class:`LinearModel`: ``dv/dt = K_a u - K_b v`` per axis (eqs. 5.8-5.11), shared with the
  simulator; :func:`identify` fits it by least squares (eqs. 5.12, 5.13).
* :class:`PositionController`: chapter 5's PD with feed-forward on that model,
  ``v = a_des + Kp e + Kd de`` and ``U = f1^-1 (v + f2 Xdot)`` (eqs. 5.19-5.22), with the
  lateral position fused from the vision estimate and odometry (:class:`LateralFusion`).

References
----------
Thesis, chapter 5 and Appendix B; Parrot AR.Drone 2.0 SDK (configuration defaults).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import check_flag, check_int, check_member, check_number, check_point, describe, real_array

__all__ = [
    "Command",
    "Limits",
    "ARDRONE2_LIMITS",
    "ThesisController",
    "LinearModel",
    "AxisFit",
    "identify",
    "PositionController",
    "LateralFusion",
    "Target",
    "AXES",
]

#: Axis order of :class:`LinearModel` and of :func:`identify`'s columns.
AXES = ("x", "y", "z", "yaw")


def _clip1(v: float) -> float:
    return max(-1.0, min(1.0, float(v)))


@dataclass(frozen=True)
class Command:
    """A normalised command, each field clipped to ``[-1, 1]``.

    roll (> 0 flies left), pitch (> 0 flies forward), vz (> 0 climbs), yaw_rate (> 0 turns
    left). Multiply by :class:`Limits` for radians, m/s and rad/s.
    """

    roll: float = 0.0
    pitch: float = 0.0
    vz: float = 0.0
    yaw_rate: float = 0.0
    land: bool = False

    def __post_init__(self):
        for name in ("roll", "pitch", "vz", "yaw_rate"):
            object.__setattr__(self, name, _clip1(check_number(getattr(self, name), name)))
        object.__setattr__(self, "land", check_flag(self.land, "land"))

    def as_array(self) -> np.ndarray:
        """``(pitch, roll, vz, yaw_rate)``: the command on the model's axes x, y, z, yaw."""
        return np.array([self.pitch, self.roll, self.vz, self.yaw_rate])


@dataclass(frozen=True)
class Limits:
    """Physical meaning of a command of 1: maximum tilt (rad), climb rate (m/s), yaw rate (rad/s)."""

    max_tilt: float = 0.21
    max_vz: float = 0.7
    max_yaw_rate: float = 1.75

    def __post_init__(self):
        for name, hi in (("max_tilt", math.pi / 2), ("max_vz", 100.0), ("max_yaw_rate", 100.0)):
            v = check_number(getattr(self, name), name, lo=0.0, hi=hi)
            if v <= 0:
                raise ValueError(f"`{name}` must be > 0; got {v}")
            object.__setattr__(self, name, v)

    def physical(self, cmd: Command) -> dict:
        """A command in physical units: roll and pitch angles, climb rate, yaw rate."""
        return {"roll": cmd.roll * self.max_tilt, "pitch": cmd.pitch * self.max_tilt,
                "vz": cmd.vz * self.max_vz, "yaw_rate": cmd.yaw_rate * self.max_yaw_rate}


#: The AR.Drone 2.0 firmware defaults (``euler_angle_max``, ``control_vz_max``, ``control_yaw``).
ARDRONE2_LIMITS = Limits()


def _pan_tilt(vp: Any, camera: Any) -> tuple[float, float]:
    """The camera angles of the VP, ``atan((vx - cx) / fx)`` and ``atan((vy - cy) / fy)``."""
    from .camera import camera_matrix  # the one check of ``camera=`` arguments

    K = camera_matrix(camera, "camera", required=True)
    v = check_point(vp, "vp")
    return math.atan((v[0] - K[0, 2]) / K[0, 0]), math.atan((v[1] - K[1, 2]) / K[1, 1])


class ThesisController:
    """The thesis's flight law (Appendix B, ``height_control``), in its own units.

    Parameters
    ----------
    yaw_gain : float
        Per degree of pan (0.02).
    pan_offset_deg : float
        The desired pan (the listing's -0.5 degrees, a camera-mounting trim).
    forward : float
        The forward pitch command before it is rotated by the pan (0.1).
    altitude_target_m : float
        1.0 (the listing's 1000 mm).
    kp, kd : float
        Altitude PD gains per 100 mm (0.05 and 0.9); ``kd`` multiplies the change of the
        altitude since the last call (the listing's cycle, not a derivative in seconds).
    vz_limit : float
        0.2.
    land_lines, land_after : int
        Land when fewer than ``land_lines`` (10) lines are seen after ``land_after`` (1000)
        cycles.

    Notes
    -----
    The listing rotates ``(roll, pitch) = (0, 0.1)`` by the pan angle with
    ``[[cos, -sin], [sin, cos]]``: ``roll = -0.1 sin(pan)``, ``pitch = 0.1 cos(pan)``.
    """

    def __init__(self, *, yaw_gain: float = 0.02, pan_offset_deg: float = -0.5, forward: float = 0.1,
                 altitude_target_m: float = 1.0, kp: float = 0.05, kd: float = 0.9, vz_limit: float = 0.2,
                 land_lines: int = 10, land_after: int = 1000):
        self.yaw_gain = check_number(yaw_gain, "yaw_gain")
        self.pan_offset_deg = check_number(pan_offset_deg, "pan_offset_deg")
        self.forward = check_number(forward, "forward", lo=-1.0, hi=1.0)
        self.altitude_target_m = check_number(altitude_target_m, "altitude_target_m", lo=0.0)
        self.kp = check_number(kp, "kp")
        self.kd = check_number(kd, "kd")
        self.vz_limit = check_number(vz_limit, "vz_limit", lo=0.0, hi=1.0)
        self.land_lines = check_int(land_lines, "land_lines", lo=0)
        self.land_after = check_int(land_after, "land_after", lo=0)
        self.count = 0
        self.past_altd = 0.0  # the listing starts from past_altd = 0
        self.landed = False

    def update(self, *, vp: Any, camera: Any, altitude_m: float, lines_seen: int, dt: float | None = None) -> Command:
        """One control cycle.

        Parameters
        ----------
        vp : (vx, vy)
            The tracked VP, pixels of the camera ``camera`` describes.
        camera : vpaccel.Camera or 3x3 K
        altitude_m : float
            The ultrasonic altitude, metres.
        lines_seen : int
            Lines the detector kept this frame.
        dt : float, optional
            Unused: the thesis's law is per cycle (kept for a common signature).

        Returns
        -------
        Command
            ``land=True`` once the landing rule fires (then all zero).
        """
        alt = check_number(altitude_m, "altitude_m")
        pan, _ = _pan_tilt(vp, camera)
        pan_deg = math.degrees(pan)
        yaw = self.yaw_gain * (self.pan_offset_deg - pan_deg)
        pr = math.radians(pan_deg)
        roll = -math.sin(pr) * self.forward  # [[c, -s], [s, c]] @ (0, forward)
        pitch = math.cos(pr) * self.forward
        altd = alt * 1000.0
        target = self.altitude_target_m * 1000.0
        vz = self.kp * (target - altd) / 100.0 + self.kd * (self.past_altd - altd) / 100.0
        vz = max(min(vz, self.vz_limit), -self.vz_limit)
        land = check_int(lines_seen, "lines_seen", lo=0) < self.land_lines and self.count > self.land_after
        self.count += 1
        self.past_altd = altd
        if land or self.landed:
            self.landed = True
            return Command(0.0, 0.0, 0.0, 0.0, land=True)
        # the listing's yaw command is counter-clockwise positive (ardrone_autonomy), as ours
        return Command(roll=roll, pitch=pitch, vz=vz, yaw_rate=yaw)


# ----------------------------------------------------------------------------- the linear model


@dataclass(frozen=True)
class AxisFit:
    """One axis of :func:`identify`: ``dv/dt = k_a u - k_b v``, with its residuals."""

    k_a: float
    k_b: float
    rms: float  # residual RMS of the acceleration fit, units/s^2
    r2: float  # fraction of the acceleration's variance explained
    std: tuple = (math.nan, math.nan)  # standard errors of (k_a, k_b)
    n: int = 0


@dataclass(frozen=True)
class LinearModel:
    """The thesis's per-axis linear model of the AR.Drone (eqs. 5.8-5.11).

    ``dv_i/dt = K_a,i u_i - K_b,i v_i`` for i in x (forward, command pitch), y (left,
    command roll), z (up, command vz), yaw (rate, command yaw_rate): ``K1..K8`` are
    ``(ka[0], kb[0], ka[1], kb[1], ...)``. Velocities in the body frame, m/s and rad/s.

    Attributes
    ----------
    ka, kb : (4,) tuple of float
    fits : tuple of AxisFit or None
        The identification behind it, when :func:`identify` made it.
    """

    ka: tuple = (2.1, 2.1, 2.8, 8.75)
    kb: tuple = (0.5, 0.5, 4.0, 5.0)
    fits: tuple | None = field(default=None, compare=False)

    def __post_init__(self):
        for name in ("ka", "kb"):
            v = real_array(getattr(self, name), name, shape=((4,),), what="4 finite values (x, y, z, yaw)")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        if not all(1e-6 <= abs(k) <= 1e6 for k in self.ka):
            raise ValueError(f"`ka` must be in 1e-6..1e6 in size on every axis (the controller inverts it); got {self.ka}")
        if not all(abs(k) <= 1e6 for k in self.kb):
            raise ValueError(f"`kb` must be within 1e6 on every axis; got {self.kb}")

    @classmethod
    def thesis(cls) -> "LinearModel":
        """Documented defaults (the thesis fits K1..K8 but prints no values).

        x, y: a full command tilts 0.21 rad, ``g tan(0.21) = 2.1 m/s^2``, with a linear drag
        of 0.5 /s (a top speed near 4 m/s, the AR.Drone's order); z: the firmware tracks
        ``0.7 u`` m/s with a 0.25 s lag (``K5 = 2.8, K6 = 4``); yaw: ``1.75 u`` rad/s with a
        0.2 s lag (``K7 = 8.75, K8 = 5``).
        """
        return cls()

    @property
    def K(self) -> tuple:
        """``(K1, ..., K8)``."""
        return tuple(v for pair in zip(self.ka, self.kb) for v in pair)

    def accel(self, v: Any, u: Any) -> np.ndarray:
        """``dv/dt`` for velocities ``v`` (..., 4) and commands ``u`` (..., 4)."""
        v, u = _axes4(v, "v"), _axes4(u, "u")
        return np.asarray(self.ka) * u - np.asarray(self.kb) * v

    def step(self, v: Any, u: Any, dt: float) -> np.ndarray:
        """Velocities after ``dt`` seconds of constant ``u`` (the exact solution of the ODE)."""
        v = _axes4(v, "v")
        u = np.clip(_axes4(u, "u"), -1.0, 1.0)
        dt = check_number(dt, "dt", lo=0.0)
        ka, kb = np.asarray(self.ka), np.asarray(self.kb)
        e = np.exp(-kb * dt)
        # (ka u / kb) (1 - e) is the steady state approached; kb = 0 integrates ka u
        with np.errstate(divide="ignore", invalid="ignore"):
            ss = np.where(kb != 0, ka * u / np.where(kb != 0, kb, 1.0) * (1 - e), ka * u * dt)
        return v * e + ss

    def command(self, accel: Any, v: Any) -> np.ndarray:
        """``U = f1^-1 (a + f2 v)`` (eq. 5.22): the command that gives acceleration ``a``."""
        a, v = _axes4(accel, "accel"), _axes4(v, "v")
        return (a + np.asarray(self.kb) * v) / np.asarray(self.ka)


def _axes4(x: Any, name: str) -> np.ndarray:
    """Finite values on the model's 4 axes: (4,) or (..., 4)."""
    a = real_array(x, name, what="(..., 4) values on the axes x, y, z, yaw")
    if a.ndim == 0 or a.shape[-1] != 4:
        raise ValueError(f"`{name}` must end in 4 axes (x, y, z, yaw); got shape {a.shape}")
    return a


def _accelerations(vel: np.ndarray, dt: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central-difference accelerations at the interior samples, with the velocities there."""
    if np.ndim(dt) == 0:
        t = np.arange(len(vel)) * check_number(dt, "dt", lo=1e-9, hi=1e6)
    else:
        t = real_array(dt, "dt").reshape(-1)
        if t.shape != (len(vel),) or not np.all(np.diff(t) >= 1e-9) or np.abs(t).max() > 1e12:
            raise ValueError(f"`dt` must be a positive interval or ({len(vel)},) increasing times; got {np.shape(dt)}")
    a = (vel[2:] - vel[:-2]) / (t[2:] - t[:-2])[:, None]
    return a, vel[1:-1], np.arange(1, len(vel) - 1)


def identify(commands: Any, velocities: Any, dt: Any) -> LinearModel:
    """Fit ``K1..K8`` of :class:`LinearModel` by least squares (eqs. 5.12, 5.13).

    Parameters
    ----------
    commands : (N, 4) array, or a sequence of :class:`Command`
        The commands applied, in the model's axis order (pitch, roll, vz, yaw_rate).
    velocities : (N, 4)
        The measured body velocities (vx, vy, vz, yaw rate) at the same samples.
    dt : float or (N,)
        The sample interval, or the sample times, seconds.

    Returns
    -------
    LinearModel
        With ``fits`` holding each axis's residual RMS, R^2 and standard errors.

    Notes
    -----
    The accelerations are central differences of the velocities, and the model's right-hand
    side is averaged over the same two intervals (the command held between samples), which
    keeps the fit free of the half-sample bias of forward differences.
    """
    if isinstance(commands, (list, tuple)) and commands and isinstance(commands[0], Command):
        commands = [c.as_array() for c in commands]
    U = real_array(commands, "commands", finite=False)
    V = real_array(velocities, "velocities", finite=False)
    if U.ndim != 2 or U.shape[1] != 4 or V.shape != U.shape:
        raise ValueError(f"`commands` and `velocities` must both be (N, 4); got {U.shape} and {V.shape}")
    if len(U) < 5 or not (np.isfinite(U).all() and np.isfinite(V).all()):
        raise ValueError(f"`commands` and `velocities` must hold >= 5 finite samples; got {len(U)}")
    if np.abs(U).max() > 1e6 or np.abs(V).max() > 1e6:  # (their least-squares products must stay finite)
        raise ValueError("`commands` and `velocities` must be within 1e6 (commands in [-1, 1], m/s and rad/s); "
                         f"got up to {max(np.abs(U).max(), np.abs(V).max()):g}")
    cu, cv = np.abs(U).max(axis=0), np.abs(V).max(axis=0)
    small = (cu > 0) & (cu < 1e-9 * np.maximum(cv, 1e-300))  # (commands live in [-1, 1])
    if small.any():
        k = int(np.argmax(small))
        raise ValueError(f"`commands` of axis {k} stay within {cu[k]:.3g}, under 1e-9 of its velocities' "
                         f"{cv[k]:.3g}: no gain can be told from them (commands are in [-1, 1])")
    c = max(float(cu.max()), float(cv.max()))
    scale = 1.0
    if 0 < c < 1e-100:  # (tiny data: scaled up so that their squares do not underflow; the gains are scale-free)
        scale, U, V = c, U / c, V / c
    a, _, idx = _accelerations(V, dt)
    # the mean of the right-hand side over [t-1, t+1]: commands held from sample i to i+1
    u_m = 0.5 * (U[idx - 1] + U[idx])
    v_m = 0.25 * (V[idx - 1] + 2 * V[idx] + V[idx + 1])
    ka, kb, fits = [], [], []
    for k in range(4):
        A = np.c_[u_m[:, k], -v_m[:, k]]
        coef, *_ = np.linalg.lstsq(A, a[:, k], rcond=None)
        res = a[:, k] - A @ coef
        dof = max(len(res) - 2, 1)
        s2 = float(res @ res) / dof
        try:
            d = np.diag(s2 * np.linalg.inv(A.T @ A))
            std = tuple(float(np.sqrt(v)) if v >= 0 else math.inf for v in d)  # (< 0: too ill-conditioned)
        except np.linalg.LinAlgError:
            std = (math.inf, math.inf)
        var = float(np.var(a[:, k]))
        r2 = 1.0 - float(np.mean(res ** 2)) / var if var > 0 else math.nan
        ka.append(float(coef[0]))
        kb.append(float(coef[1]))
        fits.append(AxisFit(float(coef[0]), float(coef[1]), float(np.sqrt(np.mean(res ** 2))) * scale, r2, std,
                            len(res)))
    if any(abs(k) < 1e-9 for k in ka):
        raise ValueError("`commands` must excite every axis (a fitted K_a is 0: that axis was never commanded)")
    return LinearModel(tuple(ka), tuple(kb), tuple(fits))


# ----------------------------------------------------------------------------- position control


@dataclass(frozen=True)
class Target:
    """A desired state: position (m, along the corridor x, lateral y, height z), heading
    (rad), their rates and the feed-forward accelerations."""

    x: float = 0.0
    y: float = 0.0
    z: float = 1.0
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    yaw_rate: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    az: float = 0.0
    yaw_acc: float = 0.0

    @classmethod
    def cruise(cls, t: float, *, speed: float = 0.5, y: float = 0.0, z: float = 1.0) -> "Target":
        """The thesis's trajectory ``[0.5 t, 0, 1, 0]``: forward at ``speed`` on the centre line."""
        return cls(x=speed * t, y=y, z=z, vx=speed)


def _check_target(target: Any) -> None:
    """A :class:`Target` whose every field is finite and within 1e6 (metres, radians and
    their rates): the control law's products of them stay finite."""
    if not isinstance(target, Target):
        raise TypeError(f"`target` must be a Target or None; got {describe(target)}")
    bad = {k: v for k, v in dataclasses.asdict(target).items()
           if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= 1e6)}
    if bad:
        raise ValueError(f"`target` must hold finite numbers within 1e6; got {bad}")


class LateralFusion:
    """The lateral position from odometry and the vision estimate (eq. 5.15, and better).

    ``mode="thesis"``: ``y = w y_odom + (1 - w) y_vp`` with ``w = 0.1``, the thesis's fixed
    weight. ``mode="kalman"`` (default): a one-state Kalman filter that integrates the
    odometry's velocity (its error grows as a random walk, ``odom_std`` m/s per sqrt(s))
    and corrects with each vision offset by its own standard deviation: the weight then
    follows the two uncertainties instead of a constant, and a frame without a vision
    estimate (lines missing) falls back to odometry instead of to a stale number.
    """

    def __init__(self, *, mode: str = "kalman", weight: float = 0.1, odom_std: float = 0.05, y0: float = 0.0,
                 p0: float = 1.0):
        self.mode = check_member(mode, "mode", ("kalman", "thesis"))
        self.weight = check_number(weight, "weight", lo=0.0, hi=1.0)
        self.odom_std = check_number(odom_std, "odom_std", lo=0.0, hi=1e6)  # m/s per sqrt(s): squared below
        self.y = check_number(y0, "y0", lo=-1e6, hi=1e6)
        self.p = check_number(p0, "p0", lo=0.0, hi=1e12)

    def update(self, *, vy: float, dt: float, y_vp: float | None = None, y_vp_std: float | None = None) -> float:
        """Advance by the odometry's lateral velocity ``vy`` (world frame, m/s) and fuse ``y_vp``."""
        self.y += check_number(vy, "vy", lo=-1e6, hi=1e6) * check_number(dt, "dt", lo=0.0, hi=1e6)
        self.p += self.odom_std ** 2 * dt
        if y_vp is None:
            return self.y
        y_vp = check_number(y_vp, "y_vp", lo=-1e6, hi=1e6)
        if self.mode == "thesis":
            self.y = self.weight * self.y + (1.0 - self.weight) * y_vp
            return self.y
        r = 0.05 ** 2 if y_vp_std is None else max(check_number(y_vp_std, "y_vp_std", lo=0.0, hi=1e6), 1e-4) ** 2
        k = self.p / (self.p + r)
        self.y += k * (y_vp - self.y)
        self.p *= 1.0 - k
        return self.y


class PositionController:
    """Chapter 5's position controller: PD with feed-forward on the linear model.

    Per axis ``a_cmd = a_des + Kp e + Kd de`` (eq. 5.20, ``e = target - state``), then
    ``U = f1^-1 (a_cmd + f2 v)`` (eq. 5.22) with the model's ``K_a`` (f1) and ``K_b`` (f2),
    clipped to ``[-1, 1]``. The world-frame x/y errors are turned into the body frame by the
    heading from the vision (``pose.heading``, relative to the corridor).

    Parameters
    ----------
    model : LinearModel
        Default :meth:`LinearModel.thesis`.
    kp, kd : (4,) gains for x, y, z, yaw (1/s^2, 1/s)
    fusion : LateralFusion, optional
        How the lateral position is formed (default a Kalman fusion).
    """

    def __init__(self, model: LinearModel | None = None, *, kp: Any = (1.0, 2.0, 2.0, 4.0),
                 kd: Any = (1.6, 2.4, 2.5, 3.0), fusion: LateralFusion | None = None):
        self.model = LinearModel.thesis() if model is None else model
        if not isinstance(self.model, LinearModel):
            raise TypeError(f"`model` must be a LinearModel; got {type(model).__name__}")
        self.kp = real_array(kp, "kp").reshape(-1)
        self.kd = real_array(kd, "kd").reshape(-1)
        if self.kp.shape != (4,) or self.kd.shape != (4,) or (self.kp <= 0).any() or (self.kd < 0).any():
            raise ValueError("`kp` must be 4 gains > 0 and `kd` 4 gains >= 0 (x, y, z, yaw)")
        if fusion is not None and not isinstance(fusion, LateralFusion):
            raise TypeError(f"`fusion` must be a LateralFusion or None; got {describe(fusion)}")
        self.fusion = LateralFusion() if fusion is None else fusion
        self.x = 0.0  # along-corridor position from odometry
        self.t = 0.0

    def update(self, *, pose: Any, velocity_body: Any, altitude_m: float | None, dt: float,
               target: Target | None = None) -> Command:
        """One control step.

        Parameters
        ----------
        pose : CorridorPose or None
            The vision's heading and lateral offset (metres; None or an offset of None
            leaves odometry alone for this frame).
        velocity_body : (4,)
            Odometry: body velocities vx (forward), vy (left), vz (up), m/s, and yaw rate.
        altitude_m : float or None
            Height above the floor (the ultrasonic altimeter); None: the vision's height.
        dt : float
            Seconds since the last call.
        target : Target, optional
            Default :meth:`Target.cruise` at the running time.

        Returns
        -------
        Command
        """
        dt = check_number(dt, "dt", lo=1e-9, hi=1e6)
        v = real_array(velocity_body, "velocity_body", shape=((4,),), what="4 finite values (vx, vy, vz, yaw rate)")
        if np.abs(v).max() > 1e6:
            raise ValueError(f"`velocity_body` must be within 1e6 (m/s, rad/s); got {v.tolist()}")
        if pose is not None and not hasattr(pose, "heading"):
            raise TypeError(f"`pose` must be a CorridorPose (with `heading`) or None; got {describe(pose)}")
        z = altitude_m if altitude_m is not None else (getattr(pose, "height", None) if pose is not None else None)
        if z is not None:  # (checked before any state changes)
            z = check_number(z, "altitude_m" if altitude_m is not None else "pose.height", lo=-1e6, hi=1e6)
        if target is not None:
            _check_target(target)
        self.t += dt
        tgt = Target.cruise(self.t) if target is None else target
        heading = 0.0 if pose is None else check_number(pose.heading, "pose.heading")
        c, s = math.cos(heading), math.sin(heading)
        vw = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])  # body to corridor frame
        self.x += vw[0] * dt
        y_vp = None if pose is None else getattr(pose, "offset", None)
        y_std = None if pose is None else getattr(pose, "offset_std", None)
        y = self.fusion.update(vy=vw[1], dt=dt, y_vp=y_vp, y_vp_std=y_std)
        z = tgt.z if z is None else z
        e = np.array([tgt.x - self.x, tgt.y - y, tgt.z - z, _wrap(tgt.yaw - heading)])
        de = np.array([tgt.vx - vw[0], tgt.vy - vw[1], tgt.vz - v[2], tgt.yaw_rate - v[3]])
        a_w = np.array([tgt.ax, tgt.ay, tgt.az, tgt.yaw_acc]) + self.kp * e + self.kd * de
        # the x/y accelerations back into the body frame
        a_b = np.array([c * a_w[0] + s * a_w[1], -s * a_w[0] + c * a_w[1], a_w[2], a_w[3]])
        u = self.model.command(a_b, v)
        return Command(roll=u[1], pitch=u[0], vz=u[2], yaw_rate=u[3])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi

"""Closed-loop corridor flight: render -> detect -> track -> geometry -> control -> dynamics.

One :class:`Flight` flies the simulated AR.Drone 2.0 down a rendered corridor at the
camera's 30 Hz: each frame is rendered at the drone's true pose, the real detector
(:class:`vpaccel.Detector`), tracker (:class:`vpaccel.track.VPTracker`), corridor geometry
(:func:`vpaccel.geometry.corridor_pose`) and a controller of :mod:`vpaccel.control`
turn it into a command, which reaches the drone ``latency_ms`` later and is held until the
next one arrives; the dynamics (:mod:`vpaccel.sim.dynamics`) are integrated by scipy
between command changes. Everything random (gusts, drift, sensor noise, exposure, image
noise, corridor materials) is drawn from ``seed``, and the simulated clock never reads
the wall clock, so a seed gives the same flight on every machine; the measured stage
times are logged beside it.

>>> from vpaccel.sim.flight import FlightConfig, Flight
>>> r = Flight(FlightConfig(distance=0.5, speed=0.3, resolution=(64, 36), seed=1)).run()  # doctest: +SKIP
>>> r.summary["reached_end"], r.summary["wall_contact"]  # doctest: +SKIP
(True, False)

References
----------
The thesis, chapters 5 and 6 (the position controller, the Gazebo flights of Table 6.1,
the trajectory [0.3 t, 0, 1, 0]); eq. 5.1 (latency = image time + link time).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .._checks import check_choice, check_int, check_member, check_number
from . import _frontend
from .dynamics import DYNAMICS, Environment, integrate, make_dynamics
from .sensors import FPS, Sensors
from .world import CORRIDOR_PRESETS, JUNCTIONS, Disturbances, corridor_preset

__all__ = ["CONTROLLERS", "LOG_COLUMNS", "Flight", "FlightConfig", "FlightResult", "fly", "parse_resolution"]

#: Controllers of ``--controller``: the thesis's VP-steering flight code, and ours.
CONTROLLERS = _frontend.CONTROLLERS

#: Columns of the per-frame log (CSV header order) and what each holds.
LOG_COLUMNS: dict[str, str] = {
    "frame": "frame index (30 Hz)",
    "t_s": "simulated time of the frame, s",
    "x_m": "true position along the corridor, m",
    "y_m": "true lateral offset from the centre line, m (+ left)",
    "z_m": "true height, m",
    "yaw_rad": "true heading relative to the corridor axis, rad (+ left)",
    "pitch_rad": "true pitch (camera), rad (+ nose down)",
    "roll_rad": "true roll (camera), rad (+ right side down)",
    "vx_mps": "true forward body velocity, m/s",
    "vy_mps": "true left body velocity, m/s",
    "x_des_m": "desired position along the corridor (start + speed t), m",
    "vp_true_x": "exact vanishing point (renderer's ground truth), px",
    "vp_true_y": "",
    "vp_meas_x": "VP measured by the detector this frame, px (NaN: none or not processed)",
    "vp_meas_y": "",
    "vp_track_x": "VP of the tracker after this frame, px",
    "vp_track_y": "",
    "processed": "1 when the pipeline took this frame (0: busy with an earlier one)",
    "tracker_resets": "restarts of the tracker by the loop's watchdog so far (see vpaccel.sim._frontend)",
    "gated": "1 when the gyro gate undid this frame's tracker update (the VP jumped, the drone did not turn)",
    "lines": "lines the detector found",
    "inliers": "lines supporting its VP",
    "support": "lines supporting the tracked VP (the tracker's applied lines; thesis: the inliers); the landing rule's count",
    "confidence": "detector confidence, 0..1",
    "heading_est_rad": "heading estimated from the VP, rad",
    "offset_est_m": "lateral offset estimated by the geometry, m (NaN: none)",
    "alt_meas_m": "ultrasonic altitude, m",
    "vx_meas_mps": "navdata forward velocity (biased, noisy), m/s",
    "vy_meas_mps": "navdata left velocity, m/s",
    "cmd_roll": "command computed from this frame (NaN when not processed), [-1, 1]",
    "cmd_pitch": "",
    "cmd_vz": "",
    "cmd_yaw_rate": "",
    "applied_roll": "command in force on the drone at the frame's time",
    "applied_pitch": "",
    "applied_vz": "",
    "applied_yaw_rate": "",
    "wind_x_mps": "wind (gust) along X over the next frame interval, m/s",
    "wind_y_mps": "wind along Y, m/s",
    "drift_y_mps": "hovering drift velocity along Y, m/s",
    "render_ms": "wall time of the render, ms",
    "detect_ms": "wall time of detect, ms",
    "track_ms": "wall time of tracker + geometry, ms",
    "control_ms": "wall time of the controller, ms",
    "dynamics_ms": "wall time of the integration, ms",
}

_ENDED = ("goal", "wall", "lines_out", "timeout")


def parse_resolution(value: Any) -> tuple[int, int]:
    """``"WxH"``, ``(W, H)`` or a megapixel count (16:9, as Table 4.1's sizes) -> (W, H)."""
    if isinstance(value, str):
        v = value.lower().strip()
        if "x" in v:
            try:
                w, h = (int(p) for p in v.split("x"))
            except ValueError:
                raise ValueError(f"`resolution` must be WxH or megapixels; got {value!r}") from None
            return parse_resolution((w, h))
        try:
            return parse_resolution(float(v))
        except ValueError:
            raise ValueError(f"`resolution` must be WxH or megapixels; got {value!r}") from None
    if isinstance(value, (tuple, list)) and len(value) == 2:
        w, h = (check_int(int(x) if isinstance(x, np.integer) else x, "resolution", lo=16, hi=8192) for x in value)
        return w, h
    mp = check_number(value, "resolution", lo=0.001, hi=40.0)
    w = max(16, int(round(math.sqrt(mp * 1e6 * 16 / 9) / 16)) * 16)  # vpaccel.bench.TABLE_4_1_SIZES' rule
    return w, int(round(w * 9 / 16))


#: The longest flight, seconds of simulated time (9 million frames at 30 fps).
MAX_FLIGHT_S = 3e5


@dataclass(frozen=True)
class FlightConfig:
    """One flight's settings (all keyword; validated here).

    Parameters
    ----------
    distance : float
        Metres to fly from ``start_x``; reaching ``start_x + distance`` ends the run.
    speed : float
        Desired forward speed, m/s (the desired trajectory is ``start_x + speed t``).
    controller : {"default", "thesis"}
    resolution : (W, H), "WxH" or megapixels
        Camera (and detection) resolution; the AR.Drone's 92 degree field of view.
    latency_ms : float
        Camera-to-command latency: image processing plus the radio link (eq. 5.1).
    frame_ms : float
        Image-processing time that keeps the pipeline busy: frames that arrive while it
        works are dropped (0: every frame is processed). The latency includes it.
    gusts : bool
        Wind gusts (``Disturbances.gusty()``) on top of the drift.
    seed : int
    dynamics : {"linear", "newton-euler"}
    corridor : str
        A preset of :data:`vpaccel.sim.world.CORRIDOR_PRESETS`.
    junction : {"t", "left", "right", None}
        What lies ``end_gap`` metres past the goal.
    end_gap : float
        Metres from the goal to the junction (or the closed end wall). The boundary lines
        run out about 2.5 m before a junction (the camera's field of view no longer reaches
        the floor and ceiling edges): 4 m keeps them in view up to the goal; a negative
        gap puts the goal inside the cross corridor, so that a run ends with the lines
        running out (``ended == "lines_out"``) or at the far wall.
    start_x, altitude : float
        Start position along the corridor (from its closed start; at least the drone's half
        width, 0.275 m: closer is a contact with the back wall) and flight height (the
        thesis flew at 1 m).
    start_y, start_yaw : float
        Initial lateral offset (m) and heading (rad).
    device : str or None
        Where the renderer (and the Warp detector) run; None: CUDA when present.
    backend : {"auto", "warp", "reference"}
        Detector backend.
    preset : str
        Detector preset; ``"default"`` is scaled to frames narrower than 461 px
        (:func:`vpaccel.sim._frontend.detector_preset`: its thresholds are in pixels).
    supersample : int
        Rays per pixel of the renderer, squared (1 keeps CPU runs fast).
    disturbances, sensors : optional overrides.
    max_time_s : float or None
        Ends the run (``timeout``); None: three times the nominal flight time + 10 s.
    """

    distance: float = 5.0
    speed: float = 0.3
    controller: str = "default"
    resolution: Any = (256, 144)
    latency_ms: float = 60.0
    frame_ms: float = 0.0
    gusts: bool = False
    seed: int = 0
    dynamics: str = "linear"
    corridor: str = "thesis"
    junction: str | None = "t"
    end_gap: float = 4.0
    start_x: float = 1.0
    start_y: float = 0.0
    start_yaw: float = 0.0
    altitude: float = 1.0
    device: Any = None
    backend: str = "auto"
    preset: str = "default"
    supersample: int = 1
    disturbances: Disturbances | None = None
    sensors: Sensors | None = None
    max_time_s: float | None = None

    def __post_init__(self):
        s = object.__setattr__
        s(self, "distance", check_number(self.distance, "distance", lo=0.0, positive=True))
        s(self, "speed", check_number(self.speed, "speed", lo=0.0, hi=5.0, positive=True))
        s(self, "controller", check_choice(self.controller, "controller", CONTROLLERS))
        s(self, "resolution", parse_resolution(self.resolution))
        s(self, "latency_ms", check_number(self.latency_ms, "latency_ms", lo=0.0, hi=5000.0))
        s(self, "frame_ms", check_number(self.frame_ms, "frame_ms", lo=0.0, hi=5000.0))
        if self.frame_ms > self.latency_ms:
            raise ValueError(f"`latency_ms` ({self.latency_ms}) must include `frame_ms` ({self.frame_ms})")
        if not isinstance(self.gusts, bool):
            raise TypeError(f"`gusts` must be a bool; got {type(self.gusts).__name__}")
        s(self, "seed", check_int(self.seed, "seed", lo=0, hi=2**31 - 1))
        s(self, "dynamics", check_choice(self.dynamics, "dynamics", DYNAMICS))
        s(self, "corridor", check_choice(self.corridor, "corridor", tuple(CORRIDOR_PRESETS)))
        s(self, "start_x", check_number(self.start_x, "start_x", lo=_frontend.DRONE_HALF_WIDTH, positive=True))
        s(self, "altitude", check_number(self.altitude, "altitude", lo=0.0, positive=True))
        s(self, "junction", check_member(self.junction, "junction", JUNCTIONS))
        s(self, "end_gap", check_number(self.end_gap, "end_gap", lo=-1.0 if self.junction else 0.3))
        s(self, "start_y", check_number(self.start_y, "start_y"))
        s(self, "start_yaw", check_number(self.start_yaw, "start_yaw", lo=-1.0, hi=1.0))
        s(self, "supersample", check_int(self.supersample, "supersample", lo=1, hi=8))
        if self.max_time_s is not None:
            s(self, "max_time_s", check_number(self.max_time_s, "max_time_s", positive=True))
        t = self.max_time_s if self.max_time_s is not None else 3.0 * self.distance / self.speed + 10.0
        if not t <= MAX_FLIGHT_S:  # (the sensors' and the log's frames are counted up front)
            raise ValueError(f"a flight of `distance` {self.distance:g} m at `speed` {self.speed:g} m/s"
                             + (f" and `max_time_s` {self.max_time_s:g}" if self.max_time_s is not None else "")
                             + f" may last {t:g} s, over the {MAX_FLIGHT_S:g} s a flight may take "
                               f"({MAX_FLIGHT_S * FPS:g} frames at {FPS:g} fps): fly less far or faster, or set a "
                               "shorter max_time_s")
        for name, cls in (("disturbances", Disturbances), ("sensors", Sensors)):
            v = getattr(self, name)
            if v is not None and not isinstance(v, cls):
                raise TypeError(f"`{name}` must be a {cls.__name__} or None; got {type(v).__name__}")

    @property
    def goal_x(self) -> float:
        return self.start_x + self.distance

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["resolution"] = f"{self.resolution[0]}x{self.resolution[1]}"
        for name in ("disturbances", "sensors"):
            if d[name] is not None:
                d[name] = asdict(d[name])
        return d


@dataclass
class FlightResult:
    """A flown run: its settings, the per-frame log (columns of :data:`LOG_COLUMNS`) and
    the summary (``max_abs_x_m``, ``max_abs_y_m``, ``rms_y_m``, ``reached_end``,
    ``wall_contact``, ``frames``, ``seed``, ...)."""

    config: FlightConfig
    log: dict[str, np.ndarray]
    summary: dict = field(default_factory=dict)

    def write_csv(self, path: str | Path) -> Path:
        """Write the log as CSV (one row per frame, :data:`LOG_COLUMNS` order)."""
        path = Path(path)
        cols = list(LOG_COLUMNS)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            data = np.column_stack([self.log[c].astype(np.float64) for c in cols])
            ints = {"frame", "processed", "lines", "inliers", "support", "tracker_resets", "gated"}
            for row in data:
                w.writerow([str(int(v)) if c in ints else (f"{v:.6g}" if np.isfinite(v) else "nan")
                            for c, v in zip(cols, row)])
        return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A log written by :meth:`FlightResult.write_csv`, as float64 columns."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or not rows[0]:
        raise ValueError(f"`path` {str(path)!r} holds no header row: not a flight log")
    head = rows[0]
    bad = next((i for i, r in enumerate(rows[1:], 2) if len(r) != len(head)), None)
    if bad is not None:
        raise ValueError(f"`path` {str(path)!r}: row {bad} has {len(rows[bad - 1])} cells, the header {len(head)}")
    try:
        body = np.array(rows[1:], dtype=np.float64).reshape(-1, len(head))
    except ValueError as exc:
        raise ValueError(f"`path` {str(path)!r} holds a cell that is not a number ({exc})") from None
    return {c: body[:, i] for i, c in enumerate(head)}


_NAN4 = (math.nan,) * 4


class Flight:
    """One closed-loop flight (see the module notes). Build, then :meth:`run`.

    Parameters
    ----------
    config : FlightConfig
        Or keyword arguments of one.
    """

    def __init__(self, config: FlightConfig | None = None, **kwargs):
        if config is None:
            config = _config(kwargs)
        elif kwargs:
            raise TypeError(f"give either `config` or keyword arguments, not both; got `config` and {', '.join(kwargs)}")
        if not isinstance(config, FlightConfig):
            raise TypeError(f"`config` must be a FlightConfig; got {type(config).__name__}")
        self.config = c = config
        self.dt = 1.0 / FPS
        self.corridor = corridor_preset(c.corridor, length=c.goal_x + c.end_gap, seed=c.seed % 10_000,
                                        junction=c.junction)
        self._build_camera_and_pipeline()
        self.dynamics = make_dynamics(c.dynamics)
        dist = c.disturbances or (Disturbances.gusty() if c.gusts else Disturbances())
        self.env = dist.sampler(seed=c.seed, dt=self.dt)
        self.max_time = c.max_time_s if c.max_time_s is not None else 3.0 * c.distance / c.speed + 10.0
        self.n_max = int(math.ceil(self.max_time * FPS)) + 1
        self.sensors = (c.sensors or Sensors()).model(seed=c.seed, fps=FPS, n_frames=self.n_max)
        self.state = self.dynamics.initial_state(x=c.start_x, y=c.start_y, z=c.altitude, yaw=c.start_yaw)

    def _build_camera_and_pipeline(self) -> None:
        from ..camera import Camera
        from ..detector import Detector
        from .render import Renderer

        c = self.config
        w, h = c.resolution
        self.camera = Camera.ardrone2(w, h)
        self.renderer = Renderer(self.camera, device=c.device, supersample=c.supersample)
        self.detector = Detector((h, w, 3), device=c.device, preset=_frontend.detector_preset(c.preset, w),
                                 backend=c.backend, camera=self.camera)
        # on CUDA the frame stays on the device from the renderer to the Warp detector
        same = self.detector.device is not None and self.detector.device == self.renderer.device
        self._image_output = "warp" if self.detector.backend == "warp" and same and self.renderer.device.is_cuda \
            else "numpy"
        self.frontend = _frontend.FrontEnd(c.controller, camera=self.camera, corridor_width=self.corridor.width,
                                           altitude=c.altitude, speed=c.speed, goal_x=c.goal_x,
                                           start_x=c.start_x, dt=self.dt)

    # ------------------------------------------------------------------ one frame
    def _events(self) -> dict[str, Callable]:
        c, cor, dyn = self.config, self.corridor, self.dynamics
        margin = _frontend.DRONE_HALF_WIDTH
        far = cor.length - margin if cor.cross_box is None else cor.cross_box[1] - margin
        hw = cor.width / 2 - margin
        return {
            "wall": lambda t, s: hw - abs(dyn.position(s)[1]) if dyn.position(s)[0] <= cor.length else 1.0,
            "floor": lambda t, s: dyn.position(s)[2] - 0.05,
            "ceiling": lambda t, s: cor.height - 0.1 - dyn.position(s)[2],
            "far_wall": lambda t, s: far - dyn.position(s)[0],
            # the corridor's closed start: a gust can push a slow drone back past its start
            "back_wall": lambda t, s: dyn.position(s)[0] - margin,
            "goal": lambda t, s: c.goal_x - dyn.position(s)[0],
        }

    def _perceive(self, k: int, t: float, row: dict) -> Any:
        """Sensors and vision of frame ``k``: fills ``row``; returns the command or None."""
        dyn, s = self.dynamics, self.state
        pose = dyn.pose(s, self._applied)
        t0 = time.perf_counter()
        frame = self.renderer.render(self.corridor, pose, effects=self.sensors.effects(k), index=k,
                                     output=self._image_output)
        row["render_ms"] = 1e3 * (time.perf_counter() - t0)
        row["vp_true_x"], row["vp_true_y"] = (float(v) for v in frame.truth.vp)
        alt = self.sensors.altitude(float(dyn.position(s)[2]))
        vmeas = self.sensors.velocity(dyn.velocity_body(s))
        yaw_rate = self.sensors.yaw_rate(dyn.yaw_rate(s))
        row["alt_meas_m"], row["vx_meas_mps"], row["vy_meas_mps"] = alt, float(vmeas[0]), float(vmeas[1])
        if t + 1e-9 < self._busy_until:
            row["processed"] = 0
            return None
        self._busy_until = t + self.config.frame_ms / 1e3
        row["processed"] = 1
        t0 = time.perf_counter()
        det = self.detector.detect(frame.image)
        row["detect_ms"] = 1e3 * (time.perf_counter() - t0)
        _, pitch, roll = dyn.attitude(s, self._applied)
        out = self.frontend.step(det, t=t, altitude=alt, velocity=vmeas, yaw_rate=yaw_rate,
                                 roll=self.sensors.roll(roll), pitch=self.sensors.roll(pitch))
        row.update(out.log)
        return out.command

    def _advance(self, t: float) -> tuple[Environment, Any]:
        """Integrate from ``t`` over one frame with the commands that arrive in it."""
        env = next(self.env)
        t1 = t + self.dt
        cmds = [(t, self._applied)]
        while self._queue and self._queue[0][0] <= t1:
            ta, cmd = self._queue.pop(0)
            if ta <= t:
                cmds = [(t, cmd)]
            else:
                cmds.append((ta, cmd))
        t0 = time.perf_counter()
        seg = integrate(self.dynamics, self.state, t, t1, cmds, env, events=self._event_fns)
        self._dyn_ms = 1e3 * (time.perf_counter() - t0)
        self.state = seg.state
        self._applied = cmds[-1][1] if seg.event is None else self._applied_at(cmds, seg.t)
        return env, seg

    @staticmethod
    def _applied_at(cmds, t):
        return [c for ta, c in cmds if ta <= t][-1]

    def _row(self, k: int, t: float) -> dict:
        dyn, s = self.dynamics, self.state
        yaw, pitch, roll = dyn.attitude(s, self._applied)
        p, v = dyn.position(s), dyn.velocity_body(s)
        c = self.config
        row = dict.fromkeys(LOG_COLUMNS, math.nan)
        row.update(frame=k, t_s=t, x_m=p[0], y_m=p[1], z_m=p[2], yaw_rad=yaw, pitch_rad=pitch, roll_rad=roll,
                   vx_mps=v[0], vy_mps=v[1], x_des_m=c.start_x + c.speed * t, lines=0, inliers=0, support=0,
                   tracker_resets=self.frontend.resets, gated=0)
        a = self._applied
        row.update(applied_roll=a.roll, applied_pitch=a.pitch, applied_vz=a.vz, applied_yaw_rate=a.yaw_rate)
        return row

    # ------------------------------------------------------------------ the run
    def run(self, progress: Callable[[int, dict], None] | None = None) -> FlightResult:
        """Fly until the goal, a wall contact, the lines running out, or the time limit.

        Parameters
        ----------
        progress : callable(frame_index, row) or None
            Called after every frame (``row`` is that frame's log entry).
        """
        if progress is not None and not callable(progress):
            raise TypeError(f"`progress` must be a callable(frame_index, row) or None; got {type(progress).__name__}")
        self._applied = _frontend.hover()
        self._queue: list = []
        self._busy_until = 0.0
        self._event_fns = self._events()
        rows, ended = [], "timeout"
        for k in range(self.n_max):
            t = k * self.dt
            row = self._row(k, t)
            cmd = self._perceive(k, t, row)
            if cmd is not None:
                row.update(cmd_roll=cmd.roll, cmd_pitch=cmd.pitch, cmd_vz=cmd.vz, cmd_yaw_rate=cmd.yaw_rate)
                self._queue.append((t + self.config.latency_ms / 1e3, cmd))
            env, seg = self._advance(t)
            row.update(wind_x_mps=env.wind[0], wind_y_mps=env.wind[1], drift_y_mps=env.drift[1],
                       dynamics_ms=self._dyn_ms)
            rows.append(row)
            if progress is not None:
                progress(k, row)
            if seg.event is not None:
                ended = "goal" if seg.event == "goal" else "wall"
                rows.append(self._final_row(k + 1, seg.t))
                break
            if self.frontend.landed:
                ended = "lines_out"
                break
        return self._result(rows, ended)

    def _final_row(self, k: int, t: float) -> dict:
        """The state where the run ended (an event inside the last interval)."""
        row = self._row(k, t)
        row["processed"] = 0
        return row

    def _result(self, rows: list[dict], ended: str) -> FlightResult:
        log = {c: np.array([r[c] for r in rows], np.float64) for c in LOG_COLUMNS}
        return FlightResult(self.config, log, summarize(log, self.config, ended, self.corridor))


def summarize(log: dict[str, np.ndarray], config: FlightConfig, ended: str, corridor: Any = None) -> dict:
    """The run's summary: the errors of Table 6.1 and how the run ended.

    ``max_abs_x_m`` is the largest ``|x - x_des|`` (x_des = start + speed t, the thesis's
    desired trajectory; the run ends when the drone crosses the goal),
    ``max_abs_y_m`` and ``rms_y_m`` the lateral offset from the centre line, over every
    logged frame (the last row is the state where the run ended).
    """
    if ended not in _ENDED:
        raise ValueError(f"`ended` must be one of {_ENDED}; got {ended!r}")
    y = log["y_m"]
    ex = log["x_m"] - log["x_des_m"]
    proc = log["processed"] == 1

    def med(name, mask=proc):
        v = log[name][mask]
        v = v[np.isfinite(v)]
        return round(float(np.median(v)), 3) if v.size else None

    def vp_err(prefix):
        e = np.hypot(log[f"{prefix}_x"] - log["vp_true_x"], log[f"{prefix}_y"] - log["vp_true_y"])[proc]
        e = e[np.isfinite(e)]
        return round(float(np.median(e)), 3) if e.size else None

    t_end = float(log["t_s"][-1])
    return {
        "max_abs_x_m": round(float(np.max(np.abs(ex))), 4),
        "max_abs_y_m": round(float(np.max(np.abs(y))), 4),
        "rms_y_m": round(float(np.sqrt(np.mean(y * y))), 4),
        "reached_end": ended == "goal",
        "wall_contact": ended == "wall",
        "ended": ended,
        "frames": int(len(y)),
        "seed": config.seed,
        "distance_m": config.distance,
        "speed_mps": config.speed,
        "controller": config.controller,
        "dynamics": config.dynamics,
        "resolution": f"{config.resolution[0]}x{config.resolution[1]}",
        "latency_ms": config.latency_ms,
        "gusts": config.gusts,
        "flight_time_s": round(t_end, 3),
        "x_reached_m": round(float(log["x_m"][-1]), 3),
        "vp_meas_err_px": vp_err("vp_meas"),
        "vp_track_err_px": vp_err("vp_track"),
        "tracker_resets": int(log["tracker_resets"][-1]),
        "gated_frames": int(np.nansum(log["gated"])),
        "render_ms": med("render_ms", np.ones_like(proc)),
        "detect_ms": med("detect_ms"),
        "track_ms": med("track_ms"),
        "control_ms": med("control_ms"),
        "dynamics_ms": med("dynamics_ms", np.ones_like(proc)),
    }


def fly(**kwargs) -> FlightResult:
    """Fly one run with :class:`FlightConfig` keyword arguments; returns its result."""
    return Flight(_config(kwargs)).run()


def _config(kwargs: dict) -> FlightConfig:
    """A FlightConfig of keyword arguments; an unknown one is named with the valid ones."""
    import dataclasses

    known = {f.name for f in dataclasses.fields(FlightConfig)}
    unknown = [k for k in kwargs if k not in known]
    if unknown:
        raise TypeError(f"`{unknown[0]}` is not an option of FlightConfig; valid: {', '.join(sorted(known))}")
    return FlightConfig(**kwargs)

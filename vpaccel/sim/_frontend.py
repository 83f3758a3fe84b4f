"""The flight loop's use of the front end (tracker, geometry, controllers) of branch front.

Kept in one place so that the loop (:mod:`vpaccel.sim.flight`) does not depend on how the
front end spells its options: :class:`FrontEnd` turns a :class:`vpaccel.Detection` and the
navdata of one frame into a command and the log entries of the estimates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = ["CONTROLLERS", "DRONE_HALF_WIDTH", "FrontEnd", "Step", "detector_preset", "hover"]

#: ``--controller`` choices: ours (position control on the corridor geometry) and the thesis's.
CONTROLLERS = ("default", "thesis")
#: Half the AR.Drone 2.0's width with its indoor hull (the thesis's W_D = 55 cm): a wall
#: contact is the centre coming this close to a wall.
DRONE_HALF_WIDTH = 0.275


#: The frame width (px) at which the detector's default preset was tuned (bench/eval_accuracy.py's
#: 576x324 renders); its thresholds in pixels and votes are scaled below it.
PRESET_WIDTH = 576


def detector_preset(name: str, width: int):
    """The detector preset a flight uses at ``width`` px: ``name`` itself, except the default
    preset on frames narrower than 0.8 of :data:`PRESET_WIDTH`, which gets its pixel-sized
    thresholds scaled to the frame.

    Why: the default preset's thresholds are counts of pixels (a Hough peak needs 15 edge
    points, a segment 12 px) and a 5x5 blur, chosen at 576x324. At 256x144 a corridor
    boundary line has about 0.44 times the edge points, so the detector keeps only one to
    three of the four boundary lines, while a door frame close to the camera stays a long
    vertical line (often two door edges merged into one of 100-150 votes); the robust VP
    then wins at the door frame's crossing with one or two nearly parallel boundary lines
    (and a lintel), away from the corridor's VP. On the renders of the thesis's corridor,
    heading error over 0.05 rad: 28 of 246 frames at 256x144 with the default preset, 3 at
    576x324, 1 with this scaling at 256x144 (held-out seeds of the thesis, office, narrow
    and dim corridors: 134 of 984 -> 24; ``tests/test_flight.py`` checks it against the
    renderer's truth).
    Scaled: peak threshold and segment length by ``s = width / 576``; the blur to 3x3 (a 5x5
    blur at 0.44 scale smooths over about 2.3 of the 576 frame's pixels); the edge
    threshold by ``s`` but not below 30 (a thin feature loses contrast when it covers less
    than a pixel; measured, not derived).

    Returns the preset's name or a :class:`vpaccel.stages.Preset`.
    """
    from ..stages import PRESETS

    if name != "default" or width >= 0.8 * PRESET_WIDTH:
        return name
    s = width / PRESET_WIDTH
    p = PRESETS["default"]
    return replace(p, name=f"default@{width}px", peak_threshold=max(4, round(p.peak_threshold * s)),
                   seg_min_length=max(3.0, p.seg_min_length * s), gauss_ksize=3,
                   edge_threshold=max(30.0, p.edge_threshold * s))


def hover():
    """The all-zero command (the AR.Drone hovers)."""
    from ..control import Command

    return Command(roll=0.0, pitch=0.0, vz=0.0, yaw_rate=0.0)


@dataclass(frozen=True)
class Step:
    command: Any
    log: dict


class FrontEnd:
    """Tracker + geometry + controller for one flight.

    Parameters
    ----------
    controller : {"default", "thesis"}
    camera : vpaccel.Camera
    corridor_width : float
        Known corridor width (m), for the metric lateral offset.
    altitude : float
        Desired height, m.
    speed : float
        Desired forward speed, m/s.
    goal_x, start_x : float
        The run's goal and start along the corridor (odometry starts at ``start_x``).
    dt : float
        Camera period, s.
    min_lines : int
        Fewer lines supporting the tracked VP (the thesis's controller: the detection's
        inliers) than this, for ``lines_out_s`` seconds in a row, lands the
        drone (the thesis lands when it sees fewer than 10 lines).
    lines_out_s : float
    watch_px, watch_frames : float, int
        The tracker watchdog (default tracker only): when the detector's VP, supported by at
        least ``min_lines`` lines, lies farther than ``max(watch_px, 4 sigma)`` from the
        tracker's in ``watch_frames`` of the last ``watch_frames + 3`` processed frames, and
        those detections lie within ``watch_px`` of their median (one point, seen again and
        again) and near the horizon's row that the IMU's pitch gives, the tracker has locked
        onto something else (it then gates the right lines out) and is restarted there; so it
        is at once when its own VP leaves that row and the frame's VP lies on it. Counted in
        the log's ``tracker_resets``.
    gate_rad, resync_s : float
        The gyro gate (default tracker only, :meth:`_gyro_gate`): the IMU's yaw rate is part
        of the thesis's state vector (eq. 5.14); a VP that jumps without a turn is undone.
    """

    def __init__(self, controller: str, *, camera, corridor_width: float, altitude: float, speed: float,
                 goal_x: float, start_x: float, dt: float, min_lines: int = 3, lines_out_s: float = 1.0,
                 watch_px: float = 12.0, watch_frames: int = 7, gate_rad: float = 0.05, resync_s: float = 2.0):
        from ..track import VPTracker

        if controller not in CONTROLLERS:
            raise ValueError(f"`controller` must be one of {CONTROLLERS}; got {controller!r}")
        self.name = controller
        self.camera = camera
        self.width = corridor_width
        self.altitude = altitude
        self.speed = speed
        self.goal_x = goal_x
        self.dt = dt
        # the thesis's controller flies with the thesis's EKF, ours with the default tracker
        self.tracker = VPTracker((camera.height, camera.width), mode=controller, camera=camera, dt=dt)
        self.start_x = start_x
        self._prior = None
        self.t_start = None
        self.t_last = None
        self.min_lines = min_lines
        self.lines_out_frames = max(1, int(round(lines_out_s / dt)))
        self._few = 0
        self.landed = False
        self.controller = self._make_controller()
        self.watch_px, self.watch_frames = watch_px, watch_frames
        self._disagree: list = []
        self._pitch_prev = None
        self.gate_rad, self.resync_s = gate_rad, resync_s
        # a resync takes a VP inside the image only (where the lines have run out, the
        # tracker's VP wanders off it)
        self._half_fov = math.atan(0.5 * camera.width / camera.fx)
        self._psi = None  # the heading held by the gyro (pan angle of the tracked VP), rad
        self._bad_s = 0.0
        self.resets = 0

    def _make_controller(self):
        from .. import control

        model = control.LinearModel.thesis()
        if self.name == "thesis":
            # the listing's forward pitch (0.1) scaled so that the model's steady speed is `speed`
            # and its landing rule (fewer than 10 lines after 1000 cycles) counted in our
            # detector's lines, which are fitted segments, fewer than HoughLinesP's pieces
            return control.ThesisController(forward=min(self.speed * model.kb[0] / model.ka[0], 1.0),
                                            altitude_target_m=self.altitude, land_lines=self.min_lines)
        return control.PositionController(model)

    def target(self, t: float):
        """The desired state at ``t`` s after the start: ``[start + speed t, 0, altitude, 0]``
        (the thesis's ``[0.3 t, 0, 1, 0]``). It does not stop at the goal: the odometry that
        the controller integrates drifts, and the run ends where the drone really crosses it."""
        from ..control import Target

        return Target(x=self.speed * t, y=0.0, z=self.altitude, vx=self.speed)

    def step(self, det, *, t: float, altitude: float, velocity: np.ndarray, yaw_rate: float,
             roll: float = 0.0, pitch: float | None = None) -> Step:
        """One processed frame: track, estimate the pose, control.

        ``velocity`` is navdata's (forward, left, up) body velocity, ``yaw_rate`` the gyro's,
        ``roll`` and ``pitch`` the IMU's (rad; the pitch places the VP's row for the watchdog).
        """
        from ..geometry import corridor_pose

        dt = self.dt if self.t_last is None else max(t - self.t_last, 1e-6)
        self.t_start = t if self.t_start is None else self.t_start
        self.t_last = t
        log: dict = {}
        t0 = time.perf_counter()
        # the gyro's rates move the VP in the default tracker's prediction; the pitch rate is the
        # IMU's pitch change over the frame (the linear model's tilt steps with the command)
        pitch_rate = None
        if pitch is not None and self._pitch_prev is not None:
            pitch_rate = (pitch - self._pitch_prev) / dt
        self._pitch_prev = pitch
        gated = False
        if self.name == "default":
            upd = self.tracker.step(det, dt=dt, yaw_rate=yaw_rate, pitch_rate=pitch_rate)
            gated = self._gyro_gate(yaw_rate, dt)
            self._watchdog(det, pitch)
            # the lines that agree with the tracked VP (none in a frame the gyro undid)
            support = 0 if gated else int(upd.used)
        else:
            self.tracker.step(det, dt=dt)
        vp = self.tracker.vp
        cp = None
        if np.isfinite(vp).all():
            cp = corridor_pose(det, self.camera, width=self.width, vp=vp, vp_cov=self.tracker.vp_cov, roll=roll,
                               altitude=altitude, prior=self._prior)
        if cp is not None and gated:  # this frame's lines disagree with the gyro: no offset from them
            cp = replace(cp, offset=None, offset_ratio=None, offset_std=None, offset_ratio_std=None)
        if cp is not None and cp.offset is not None:
            self._prior = cp
        log["gated"] = int(gated)
        log["track_ms"] = 1e3 * (time.perf_counter() - t0)
        n_in = int(np.count_nonzero(det.inliers)) if det.vp is not None else 0
        if self.name != "default":
            support = n_in
        log.update(lines=len(det.lines), inliers=n_in, support=support, confidence=det.confidence,
                   vp_track_x=vp[0], vp_track_y=vp[1], tracker_resets=self.resets)
        if det.vp is not None:
            log["vp_meas_x"], log["vp_meas_y"] = (float(v) for v in det.vp)
        if cp is not None:
            log["heading_est_rad"] = cp.heading
            log["offset_est_m"] = cp.offset if cp.offset is not None else math.nan
        t0 = time.perf_counter()
        cmd = self._control(cp, vp, altitude, velocity, yaw_rate, dt, len(det.lines), support, t - self.t_start)
        log["control_ms"] = 1e3 * (time.perf_counter() - t0)
        if getattr(cmd, "land", False):
            self.landed = True
        return Step(cmd, log)

    def _gyro_gate(self, yaw_rate: float, dt: float) -> bool:
        """Hold the tracker to the gyro: a VP whose heading jumps away from the gyro-propagated
        heading by more than ``gate_rad`` in one frame (the drone did not turn) is undone
        (the tracker goes back to its prior, which the gyro moved), until the vision has
        disagreed for ``resync_s`` seconds in a row. Returns True for a rejected frame."""
        cam = self.camera
        pan = math.atan((self.tracker.x[0] - cam.cx) / cam.fx)
        if self._psi is None:
            self._psi = pan
            return False
        pred = self._psi + yaw_rate * dt
        if abs(pan - pred) <= self.gate_rad:
            self._psi, self._bad_s = pred + 0.5 * (pan - pred), 0.0
            return False
        if self._bad_s >= self.resync_s and abs(pan) < self._half_fov:
            self._psi, self._bad_s = pan, 0.0
            return False
        self.tracker.x, self.tracker.P = self.tracker.x_prior.copy(), self.tracker.P_prior.copy()
        self._psi = pred
        self._bad_s += dt
        return True

    def _watchdog(self, det, pitch: float | None) -> None:
        if self.name != "default":
            return  # the thesis's EKF runs as the thesis wrote it
        n_in = int(np.count_nonzero(det.inliers)) if det.vp is not None else 0
        if n_in < self.min_lines:
            return
        sigma = math.sqrt(max(float(np.linalg.eigvalsh(self.tracker.P)[-1]), 0.0))
        vp = np.array(det.vp, np.float64)
        off = float(np.hypot(*(vp - self.tracker.x)))
        self._disagree = (self._disagree + [(vp, off > max(self.watch_px, 4.0 * sigma))])[-(self.watch_frames + 3):]
        pts = np.array([p for p, _ in self._disagree])
        disagree = np.array([d for _, d in self._disagree])
        plausible = np.ones(len(pts), bool)
        tracker_off_horizon = False
        if pitch is not None:
            # a corridor's VP lies on the horizon, whose row the IMU's pitch gives (pitch > 0
            # looks down, the horizon rises): a point far off it is no corridor VP
            row = self.camera.cy - self.camera.fy * math.tan(pitch)
            tol = max(self.watch_px, 0.08 * self.camera.height)
            plausible = np.abs(pts[:, 1] - row) < tol
            tracker_off_horizon = abs(self.tracker.x[1] - row) > tol
        if tracker_off_horizon and plausible[-1]:
            self._restart(det, pts[-1])
            return
        if not plausible.any():
            return
        # a restart needs the detections that disagree to agree with each other (a VP the
        # camera keeps seeing); a detector that jumps between wrong points must not win
        med = np.median(pts[plausible], axis=0)
        close = plausible & (np.hypot(*(pts - med).T) < self.watch_px)
        if int(np.count_nonzero(close & disagree)) >= self.watch_frames:
            self._restart(det, pts[close][-1])

    def _restart(self, det, vp) -> None:
        from ..track import VPTracker

        cam = self.camera
        self.tracker = VPTracker((cam.height, cam.width), mode=self.name, camera=cam, dt=self.dt, x0=tuple(vp))
        self.tracker.update(det)
        self._disagree = []
        self._psi = None  # the gyro-held heading follows the restarted tracker
        self.resets += 1

    def _lines_out(self, n_in: int, t_run: float) -> bool:
        """Our landing rule: fewer than ``min_lines`` lines that support the tracked VP (the
        tracker's applied lines; the detector's inliers would count a wrong VP's lines, which
        the far wall of a junction gives) for ``lines_out_s``."""
        self._few = self._few + 1 if n_in < self.min_lines else 0
        return self._few >= self.lines_out_frames and t_run > 1.0

    def _control(self, cp, vp, altitude, velocity, yaw_rate, dt, n_lines, n_in, t_run):
        from ..control import Command

        if self.name == "thesis":
            return self.controller.update(vp=vp, camera=self.camera, altitude_m=altitude, lines_seen=n_lines, dt=dt)
        if self._lines_out(n_in, t_run):
            return Command(0.0, 0.0, 0.0, 0.0, land=True)
        v = np.array([velocity[0], velocity[1], velocity[2], yaw_rate], np.float64)
        return self.controller.update(pose=cp, velocity_body=v, altitude_m=altitude, dt=dt, target=self.target(t_run))

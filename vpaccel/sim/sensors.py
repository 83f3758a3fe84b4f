"""The AR.Drone 2.0's sensors as the flight loop sees them: camera, ultrasonic altimeter,
body velocities (navdata ``vx``, ``vy``), yaw rate.

>>> from vpaccel.sim.sensors import Sensors
>>> s = Sensors().model(seed=1, fps=30.0)
>>> round(s.altitude(1.0), 1), s.effects(0).noise_sigma
(1.0, 2.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .._checks import check_int, check_number, real_array
from .effects import Effects

__all__ = ["FPS", "Sensors", "SensorModel"]

#: The AR.Drone 2.0 front camera's frame rate (its 720p/360p stream), frames per second.
FPS = 30.0


@dataclass(frozen=True)
class Sensors:
    """Noise and bias of the drone's sensors.

    Parameters
    ----------
    altitude_sigma : float
        Ultrasonic altimeter noise, m (navdata ``altd`` comes in mm).
    velocity_sigma : float
        White noise of the body velocities, m/s.
    velocity_bias : float
        Standard deviation of their initial bias, m/s, per axis.
    velocity_bias_walk : float
        Random walk of that bias, m/s per sqrt(s) (the optical-flow odometry wanders).
    gyro_sigma : float
        Yaw-rate noise, rad/s.
    attitude_sigma : float
        Noise of the IMU's roll and pitch, rad.
    image_noise : float
        Sensor noise of the camera, grey levels (one sigma, ``Effects.noise_sigma``).
    exposure_changes : bool
        Auto-exposure steps, drift and flicker (``vpaccel.sim.exposure_schedule``).
    """

    altitude_sigma: float = 0.01
    velocity_sigma: float = 0.02
    velocity_bias: float = 0.03
    velocity_bias_walk: float = 0.005
    gyro_sigma: float = 0.005
    attitude_sigma: float = 0.003
    image_noise: float = 2.0
    exposure_changes: bool = True

    def __post_init__(self):
        for f in fields(self):
            if f.name == "exposure_changes":
                if not isinstance(self.exposure_changes, bool):
                    raise TypeError(f"`exposure_changes` must be a bool; got {type(self.exposure_changes).__name__}")
                continue
            object.__setattr__(self, f.name, check_number(getattr(self, f.name), f.name, lo=0.0))

    @classmethod
    def ideal(cls) -> "Sensors":
        """Noise-free sensors and a constant exposure (for tests that isolate the dynamics)."""
        return cls(altitude_sigma=0.0, velocity_sigma=0.0, velocity_bias=0.0, velocity_bias_walk=0.0, gyro_sigma=0.0,
                   attitude_sigma=0.0, image_noise=0.0, exposure_changes=False)

    def model(self, *, seed: int, fps: float = FPS, n_frames: int = 100_000) -> "SensorModel":
        return SensorModel(self, seed=seed, fps=fps, n_frames=n_frames)


class SensorModel:
    """The seeded sensor streams of one flight (call in frame order)."""

    def __init__(self, sensors: Sensors, *, seed: int, fps: float, n_frames: int):
        if not isinstance(sensors, Sensors):
            raise TypeError(f"`sensors` must be a Sensors; got {type(sensors).__name__}")
        self.sensors = sensors
        self.seed = check_int(seed, "seed", lo=0)
        self.dt = 1.0 / check_number(fps, "fps", lo=1e-3, hi=1e4)
        self._rng = np.random.default_rng([self.seed, 0x5E5])
        self._bias = self._rng.standard_normal(2) * sensors.velocity_bias
        self._n = check_int(n_frames, "n_frames", lo=1)
        self._exposure = None
        if sensors.exposure_changes:
            from .paths import exposure_schedule

            # gentler than the schedule's defaults: an indoor camera in an evenly lit corridor
            self._exposure = exposure_schedule(self._n, seed=self.seed, low=0.7, high=1.4, step_every=90.0)

    def altitude(self, z: float) -> float:
        """Ultrasonic height above the floor, m, rounded to navdata's mm."""
        s = self.sensors
        z = check_number(z, "z", lo=-1e6, hi=1e6)
        return round(z + s.altitude_sigma * float(self._rng.standard_normal()), 3)

    def velocity(self, v_body) -> np.ndarray:
        """Measured (forward, left, up) body velocity, m/s: truth + noise, and a bias that
        walks on the horizontal axes (the optical-flow odometry)."""
        s = self.sensors
        self._bias = self._bias + s.velocity_bias_walk * math.sqrt(self.dt) * self._rng.standard_normal(2)
        v = real_array(v_body, "v_body", what="the body velocity (forward, left, up, ...)").reshape(-1)
        if v.size < 3:
            raise ValueError(f"`v_body` must hold at least (forward, left, up); got {v.size} values")
        if np.abs(v).max() > 1e6:
            raise ValueError(f"`v_body` must be within 1e6 m/s; got {v.tolist()}")
        v = v[:3] + s.velocity_sigma * self._rng.standard_normal(3)
        v[:2] += self._bias
        return v

    @property
    def velocity_bias_now(self) -> np.ndarray:
        return self._bias.copy()

    def yaw_rate(self, r: float) -> float:
        r = check_number(r, "r", lo=-1e6, hi=1e6)
        return float(r + self.sensors.gyro_sigma * self._rng.standard_normal())

    def roll(self, angle: float) -> float:
        """The IMU's roll or pitch, rad."""
        angle = check_number(angle, "angle", lo=-1e6, hi=1e6)
        return float(angle + self.sensors.attitude_sigma * self._rng.standard_normal())

    def effects(self, k: int) -> Effects:
        """The camera's imaging effects of frame ``k``: exposure and noise (seeded per frame)."""
        k = check_int(k, "k", lo=0)
        exposure = 1.0 if self._exposure is None else float(self._exposure[min(k, self._n - 1)])
        return Effects(exposure=exposure, noise_sigma=self.sensors.image_noise,
                       noise_seed=(self.seed * 1_000_003 + k) % (2**31 - 1))

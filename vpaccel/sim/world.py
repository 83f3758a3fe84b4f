"""The flight world: corridor presets and the air's disturbances (gusts, drift).

>>> from vpaccel.sim.world import corridor_preset, Disturbances
>>> corridor_preset("thesis", length=12.0, junction="t").width
1.5
>>> env = Disturbances.gusty().sampler(seed=3, dt=1 / 30)
>>> e0 = next(env); len(e0.wind), abs(e0.yaw_bias) < 0.1
(3, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterator

import numpy as np

from .._checks import check_int, check_number
from .dynamics import Environment

__all__ = ["CORRIDOR_PRESETS", "Disturbances", "corridor_preset"]

#: :attr:`vpaccel.sim.Corridor.junction` values: a closed end, a T-junction, a turn left or right.
JUNCTIONS = (None, "t", "left", "right")

#: Corridor presets: keyword arguments of :class:`vpaccel.sim.Corridor`. "thesis" is the
#: thesis's 150 cm corridor (chapter 3's sweep, chapter 6's Gazebo world); "office" a
#: common 2 m office corridor; "narrow" 1.2 m; "dim" the thesis corridor with a third of
#: its lights off and weaker panels; "plain" untextured walls (few edges besides the
#: boundaries).
CORRIDOR_PRESETS: dict[str, dict] = {
    "thesis": dict(width=1.5, height=2.5),
    "office": dict(width=2.0, height=2.7),
    "narrow": dict(width=1.2, height=2.4),
    "dim": dict(width=1.5, height=2.5, lights_off=0.35, light_intensity=0.6),
    "plain": dict(width=1.5, height=2.5, textured=False, doors=False),
}


def corridor_preset(name: str = "thesis", **overrides):
    """A :class:`vpaccel.sim.Corridor` from :data:`CORRIDOR_PRESETS`, with overrides
    (``length``, ``seed``, ``junction``, ...)."""
    from .render import Corridor

    from .._checks import check_choice

    name = check_choice(name, "name", tuple(CORRIDOR_PRESETS))
    return Corridor(**{**CORRIDOR_PRESETS[name], **overrides})


@dataclass(frozen=True)
class Disturbances:
    """Seeded disturbances of a flight: wind gusts, the hovering drift, the yaw drift.

    Gusts and drift are Ornstein-Uhlenbeck processes per horizontal world axis (and the
    gusts, at a third of the strength, vertically), sampled exactly at the camera's
    period and held over it (their time constants are seconds, the period 33 ms).

    Parameters
    ----------
    gust_sigma : float
        Standard deviation of the wind, m/s (0: calm).
    gust_tau : float
        Its correlation time, s.
    drift_sigma : float
        Standard deviation of the drift velocity, m/s: the slow sideways slide of a
        hovering AR.Drone whose velocity estimate wanders (chapter 5.3).
    drift_tau : float
        Its correlation time, s (slow).
    yaw_drift_deg_s : float
        Magnitude of the yaw-rate bias (gyro drift), degrees per second; its sign is seeded.
    """

    gust_sigma: float = 0.0
    gust_tau: float = 2.0
    drift_sigma: float = 0.03
    drift_tau: float = 20.0
    yaw_drift_deg_s: float = 0.5

    def __post_init__(self):
        for f in fields(self):
            v = check_number(getattr(self, f.name), f.name, lo=0.0)
            if f.name.endswith("tau") and v <= 0:
                raise ValueError(f"`{f.name}` must be > 0; got {v}")
            object.__setattr__(self, f.name, v)

    @classmethod
    def calm(cls) -> "Disturbances":
        """No wind, no drift, no yaw drift."""
        return cls(gust_sigma=0.0, drift_sigma=0.0, yaw_drift_deg_s=0.0)

    @classmethod
    def gusty(cls) -> "Disturbances":
        """The gusts of ``vpaccel fly --gusts``: 0.3 m/s wind with 2 s correlation, over the
        default drift (an open door, air conditioning; the AR.Drone's 0.42 kg feel it)."""
        return cls(gust_sigma=0.3)

    def sampler(self, *, seed: int, dt: float) -> Iterator[Environment]:
        """Environments for consecutive intervals of ``dt`` seconds (an endless iterator)."""
        seed = check_int(seed, "seed", lo=0)
        dt = check_number(dt, "dt", lo=0.0)
        rng = np.random.default_rng([seed, 0xA1])
        sig = np.array([self.gust_sigma, self.gust_sigma, self.gust_sigma / 3])
        wind = rng.standard_normal(3) * sig
        drift = rng.standard_normal(3) * np.array([self.drift_sigma, self.drift_sigma, 0.0])
        yaw_bias = math.radians(self.yaw_drift_deg_s) * (1.0 if rng.random() < 0.5 else -1.0)
        aw, ad = math.exp(-dt / self.gust_tau), math.exp(-dt / self.drift_tau)
        bw, bd = math.sqrt(1 - aw * aw), math.sqrt(1 - ad * ad)
        while True:
            yield Environment(wind=tuple(wind), drift=tuple(drift), yaw_bias=yaw_bias)
            wind = aw * wind + bw * sig * rng.standard_normal(3)
            drift = ad * drift + bd * np.array([self.drift_sigma, self.drift_sigma, 0.0]) * rng.standard_normal(3)

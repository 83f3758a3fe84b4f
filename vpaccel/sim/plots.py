"""PNG plots of a flight log (matplotlib, the optional extra ``vpaccel[plot]``).

- :func:`plot_trajectory`: the drone's path relative to the corridor's centre line, as the
  thesis's figures 5.4, 6.7 and 6.8 (X along the corridor, Y lateral), with the walls and
  the wall-contact margin;
- :func:`plot_vp`: the VP's x coordinate over time, the detector's measurement against the
  tracker and the exact ground truth, as figures 4.2-4.5.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["have_matplotlib", "plot_flight", "plot_trajectory", "plot_vp"]


def have_matplotlib() -> bool:
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'vpaccel[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(log: dict, path: str | Path, *, corridor_width: float, half_width: float = 0.275,
                    title: str | None = None) -> Path:
    """The XY trajectory relative to the corridor centre (figures 5.4, 6.7, 6.8)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.2), dpi=110)
    x, y = log["x_m"], log["y_m"]
    hw = corridor_width / 2
    ax.axhspan(hw - half_width, hw, color="0.85", lw=0)
    ax.axhspan(-hw, -hw + half_width, color="0.85", lw=0, label="contact zone (drone half-width)")
    ax.axhline(hw, color="k", lw=1.5)
    ax.axhline(-hw, color="k", lw=1.5)
    ax.axhline(0.0, color="0.5", lw=0.8, ls="--", label="centre line")
    ax.plot(x, y, color="tab:red", lw=1.4, label="drone (true)")
    off = log.get("offset_est_m")
    if off is not None and np.isfinite(off).any():
        ax.plot(x, off, color="tab:blue", lw=0.6, alpha=0.6, label="offset estimate")
    ax.set_xlabel("X along the corridor (m)")
    ax.set_ylabel("Y from the centre (m)")
    ax.set_ylim(-hw * 1.1, hw * 1.1)
    ax.set_title(title or "Trajectory relative to the centre of the corridor")
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_vp(log: dict, path: str | Path, *, title: str | None = None) -> Path:
    """The VP's x and y over time: measurement, tracker, ground truth (figures 4.2-4.5)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), dpi=110, sharex=True)
    t = log["t_s"]
    for ax, c in zip(axes, ("x", "y")):
        ax.plot(t, log[f"vp_meas_{c}"], ".", ms=2, color="tab:blue", label="measurement")
        ax.plot(t, log[f"vp_track_{c}"], "-", lw=1.2, color="tab:green", label="tracker")
        ax.plot(t, log[f"vp_true_{c}"], "-", lw=0.8, color="k", alpha=0.7, label="ground truth")
        ax.set_ylabel(f"VP {c} (px)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(title or "Vanishing point: measurement vs tracker")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_flight(result: Any, out_dir: str | Path) -> list[Path]:
    """Both plots of a :class:`~vpaccel.sim.flight.FlightResult` into ``out_dir``."""
    out = Path(out_dir)
    s = result.summary
    title = (f"{s['controller']} controller, {s['distance_m']} m at {s['speed_mps']} m/s, seed {s['seed']}: "
             f"max |y| {s['max_abs_y_m']:.3f} m")
    from .world import corridor_preset

    width = corridor_preset(result.config.corridor).width
    return [plot_trajectory(result.log, out / "trajectory.png", corridor_width=width, title=title),
            plot_vp(result.log, out / "vp.png")]

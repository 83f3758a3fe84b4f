"""Simulation: the ground-truth corridor renderer, imaging effects, camera paths, frames
without a corridor (:mod:`vpaccel.sim.negatives`), and the closed-loop flight of a
simulated AR.Drone 2.0 (dynamics, disturbances, sensors).

Names load on first use, so that ``import vpaccel.sim.dynamics`` (plain numpy and scipy)
does not start Warp; the renderer's names import Warp when first touched.

>>> from vpaccel.camera import Camera, Pose
>>> from vpaccel.sim import Corridor, render_frame
>>> frame = render_frame(Corridor(seed=1), Camera.ardrone2(64, 36), Pose(x=2.0, z=1.0), device="cpu")
>>> frame.image.shape, frame.truth.lines.shape
((36, 64, 3), (4, 3))
"""

from __future__ import annotations

import importlib

# name -> (submodule, attribute); ``vpaccel.sim.render`` stays the module, its ``render``
# function is ``render_frame`` here.
_EXPORTS = {
    "JUNCTIONS": ("render", "JUNCTIONS"),
    "LINE_NAMES": ("render", "LINE_NAMES"),
    "Corridor": ("render", "Corridor"),
    "Frame": ("render", "Frame"),
    "GroundTruth": ("render", "GroundTruth"),
    "Renderer": ("render", "Renderer"),
    "boundary_edges": ("render", "boundary_edges"),
    "ground_truth": ("render", "ground_truth"),
    "render_frame": ("render", "render"),
    "Effects": ("effects", "Effects"),
    "gaussian_weights": ("effects", "gaussian_weights"),
    "jpeg_roundtrip": ("effects", "jpeg_roundtrip"),
    "exposure_schedule": ("paths", "exposure_schedule"),
    "forward_flight": ("paths", "forward_flight"),
    "render_sequence": ("paths", "render_sequence"),
    "sideways_sweep": ("paths", "sideways_sweep"),
    "write_video": ("paths", "write_video"),
    "NEGATIVE_KINDS": ("negatives", "NEGATIVE_KINDS"),
    "negative_frame": ("negatives", "negative_frame"),
    "negative_frames": ("negatives", "negative_frames"),
    "CORRIDOR_PRESETS": ("world", "CORRIDOR_PRESETS"),
    "Disturbances": ("world", "Disturbances"),
    "corridor_preset": ("world", "corridor_preset"),
    "LinearDrone": ("dynamics", "LinearDrone"),
    "NewtonEulerDrone": ("dynamics", "NewtonEulerDrone"),
    "Sensors": ("sensors", "Sensors"),
    "Flight": ("flight", "Flight"),
    "FlightConfig": ("flight", "FlightConfig"),
    "FlightResult": ("flight", "FlightResult"),
    "fly": ("flight", "fly"),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'vpaccel.sim' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))

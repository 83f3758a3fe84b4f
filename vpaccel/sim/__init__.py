"""Simulation: the ground-truth corridor renderer, imaging effects and camera paths.

>>> from vpaccel.camera import Camera, Pose
>>> from vpaccel.sim import Corridor, render_frame
>>> frame = render_frame(Corridor(seed=1), Camera.ardrone2(64, 36), Pose(x=2.0, z=1.0), device="cpu")
>>> frame.image.shape, frame.truth.lines.shape
((36, 64, 3), (4, 3))
"""

from .effects import Effects, gaussian_weights, jpeg_roundtrip
from .paths import exposure_schedule, forward_flight, render_sequence, sideways_sweep, write_video
from .render import LINE_NAMES, Corridor, Frame, GroundTruth, Renderer, boundary_edges, ground_truth
from .render import render as render_frame

# ``vpaccel.sim.render`` stays the module; its ``render`` function is ``render_frame`` here.

__all__ = [
    "LINE_NAMES",
    "Corridor",
    "Effects",
    "Frame",
    "GroundTruth",
    "Renderer",
    "boundary_edges",
    "exposure_schedule",
    "forward_flight",
    "gaussian_weights",
    "ground_truth",
    "jpeg_roundtrip",
    "render_frame",
    "render_sequence",
    "sideways_sweep",
    "write_video",
]

"""Camera paths through a corridor, rendered sequences and video files.

* :func:`sideways_sweep`: the thesis's test sequence (chapter 4, figure 4.2): the camera at
  a fixed distance along the corridor moves sideways, centre -> left -> centre -> right.
* :func:`forward_flight`: flying down the corridor at a constant speed with lateral drift,
  a slow heading drift and a smooth wobble of the attitude (seeded).
* :func:`exposure_schedule`: per-frame exposures for the thesis's illumination problem
  (auto-exposure steps, slow drifts, flicker), to feed ``Effects(exposure=...)``.
* :func:`render_sequence`: an iterator of :class:`~vpaccel.sim.render.Frame` over a path,
  one :class:`~vpaccel.sim.render.Renderer` (buffers allocated once).
* :func:`write_video`: frames to a video file with OpenCV (MJPG in ``.avi``, mp4v in
  ``.mp4``).

Poses use the world frame of :mod:`vpaccel.camera` (X along the corridor, Y to the left,
Z up; radians).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import cv2
import numpy as np

from .._checks import check_int, check_number, describe, real_array
from ..camera import Camera, Pose
from .effects import Effects
from .render import Corridor, Frame, Renderer

__all__ = ["sideways_sweep", "forward_flight", "exposure_schedule", "render_sequence", "write_video"]


def _corridor(corridor: Any) -> Corridor:
    if corridor is None:
        return Corridor()
    if not isinstance(corridor, Corridor):
        raise TypeError(f"`corridor` must be a vpaccel.sim.Corridor or None; got {type(corridor).__name__}")
    return corridor


#: The most poses one path may hold (a day at 30 fps is 2.6 million): more is a typo, and
#: would otherwise end in numpy's MemoryError.
MAX_POSES = 10_000_000


def _pose_count(dist: float, speed: float, fps: float) -> int:
    steps = dist / speed * fps
    if not steps <= MAX_POSES - 1:  # (as a float first: a tiny speed or a huge fps gives inf)
        raise ValueError(f"`distance` / `speed` * `fps` must give at most {MAX_POSES} poses; got {steps + 1:g} "
                         f"({dist:g} m at {speed:g} m/s and {fps:g} fps)")
    return int(math.ceil(steps)) + 1


def sideways_sweep(
    corridor: Corridor | None = None,
    *,
    x: float = 3.0,
    z: float = 1.0,
    amplitude: float | None = None,
    n_frames: int = 121,
    waypoints: Sequence[float] = (0.0, 1.0, 0.0, -1.0),
    yaw: float = 0.0,
    pitch: float = 0.0,
    roll: float = 0.0,
) -> list[Pose]:
    """The thesis's sideways sweep: centre -> left -> centre -> right at a fixed distance.

    Parameters
    ----------
    corridor : Corridor or None
        Its width bounds the sweep (default ``Corridor()``, 1.5 m wide).
    x, z : float
        Distance along the corridor and height of the camera, metres.
    amplitude : float or None
        Lateral excursion, metres; default ``width / 2 - 0.15`` (0.6 m in the thesis's
        corridor).
    n_frames : int
        Number of poses (>= 2), spread evenly in time over the legs.
    waypoints : sequence of float
        Lateral positions in units of ``amplitude`` (positive: left), joined by straight
        legs at constant speed; append ``0.0`` to come back to the centre.
    yaw, pitch, roll : float
        Fixed attitude, radians.

    Returns
    -------
    list of Pose
    """
    cor = _corridor(corridor)
    n = check_int(n_frames, "n_frames", lo=2, hi=MAX_POSES)
    x, z = check_number(x, "x"), check_number(z, "z")
    yaw, pitch, roll = check_number(yaw, "yaw"), check_number(pitch, "pitch"), check_number(roll, "roll")
    amp = cor.width / 2 - 0.15 if amplitude is None else check_number(amplitude, "amplitude", lo=0.0)
    if amp >= cor.width / 2:
        raise ValueError(f"`amplitude` must be < width / 2 = {cor.width / 2}; got {amp}")
    wps = real_array(waypoints, "waypoints", finite=False).reshape(-1)
    if wps.size < 2 or not np.isfinite(wps).all() or np.abs(wps).max() > 1:
        raise ValueError(f"`waypoints` must hold >= 2 values in [-1, 1]; got {describe(waypoints)}")
    s = np.linspace(0.0, len(wps) - 1, n)
    ys = amp * np.interp(s, np.arange(len(wps)), wps)
    poses = [Pose(float(x), float(y), float(z), yaw, pitch, roll) for y in ys]
    for p in (poses[0], poses[int(np.argmax(np.abs(ys)))]):
        if not cor.contains(p):
            raise ValueError(f"`x` and `z` must put the camera inside the corridor; got x={x}, z={z}")
    return poses


def forward_flight(
    corridor: Corridor | None = None,
    *,
    start: float = 1.0,
    distance: float | None = None,
    speed: float = 0.5,
    fps: float = 30.0,
    z: float = 1.0,
    y0: float = 0.0,
    drift: float = 0.05,
    yaw0: float = 0.0,
    yaw_rate: float = 0.0,
    wobble: float = 0.01,
    seed: int = 0,
    margin: float = 0.3,
) -> list[Pose]:
    """A forward flight down the corridor with drift.

    Parameters
    ----------
    corridor : Corridor or None
    start : float
        Starting distance along the corridor, metres.
    distance : float or None
        Length of the flight; default: to 2 m before the end wall.
    speed : float
        Forward speed, m/s (the thesis flew at 0.3 to 0.7 m/s).
    fps : float
        Frames per second (the AR.Drone streams 30).
    z, y0, yaw0 : float
        Starting height, lateral offset (m) and heading (rad).
    drift : float
        Lateral drift speed, m/s (positive: left); the path bounces off ``margin``
        metres from the walls.
    yaw_rate : float
        Heading drift, rad/s.
    wobble : float
        Amplitude (rad) of a smooth attitude wobble (sum of three sines per angle,
        0.2..1.5 Hz, phases from ``seed``), and a tenth of it in metres on the height.
    seed : int
    margin : float
        Closest approach to a wall, metres.

    Returns
    -------
    list of Pose
        ``ceil(distance / speed * fps) + 1`` poses, ``1 / fps`` seconds apart.
    """
    cor = _corridor(corridor)
    start, dist, speed, fps, lim = _flight_limits(cor, start, distance, speed, fps, margin)
    for name, v, hi in (("z", z, 1e6), ("y0", y0, 1e6), ("drift", drift, 1e3), ("yaw0", yaw0, 1e6),
                        ("yaw_rate", yaw_rate, 1e3)):  # (m, m/s, rad, rad/s: products with t stay finite)
        check_number(v, name, lo=-hi, hi=hi)
    wobble = check_number(wobble, "wobble", lo=0.0, hi=0.5)  # (rad: an attitude wobble, not a tumble)
    seed = check_int(seed, "seed", lo=0)
    n = _pose_count(dist, speed, fps)
    t = np.arange(n) / fps
    rng = np.random.default_rng([seed, 0xF11E])
    freqs = rng.uniform(0.2, 1.5, size=(4, 3))
    phases = rng.uniform(0, 2 * np.pi, size=(4, 3))

    def wob(i):
        return wobble / 3 * np.sin(2 * np.pi * freqs[i][:, None] * t[None, :] + phases[i][:, None]).sum(axis=0)

    xs = np.minimum(start + speed * t, start + dist)
    # lateral drift reflected at +-lim (a triangle wave), so the camera stays inside
    raw = y0 + drift * t
    period = 4 * lim
    ph = np.mod(raw + lim, period)
    ys = np.where(ph < 2 * lim, ph - lim, 3 * lim - ph)
    zs = np.clip(z + 0.1 * wob(3), 0.05, cor.height - 0.05)
    yaw = yaw0 + yaw_rate * t + wob(0)
    pitch, roll = wob(1), wob(2)
    return [Pose(float(xs[i]), float(ys[i]), float(zs[i]), float(yaw[i]), float(pitch[i]), float(roll[i]))
            for i in range(n)]


def _flight_limits(cor: Corridor, start, distance, speed, fps, margin) -> tuple:
    """``forward_flight``'s checked start, distance, speed, fps and lateral limit (m)."""
    start = check_number(start, "start", lo=0.0)
    speed = check_number(speed, "speed", lo=1e-6, hi=1e3)
    fps = check_number(fps, "fps", lo=1e-3, hi=1e4)
    dist = cor.length - 2.0 - start if distance is None else check_number(distance, "distance", lo=0.0)
    if start + dist >= cor.length or dist <= 0:
        raise ValueError(f"`start` + `distance` must lie inside the corridor (0, {cor.length}); got {start} + {dist}")
    margin = check_number(margin, "margin", lo=0.0)
    lim = cor.width / 2 - margin
    if lim <= 0:
        raise ValueError(f"`margin` must be < width / 2 = {cor.width / 2}; got {margin}")
    return start, dist, speed, fps, lim


def exposure_schedule(
    n_frames: int,
    *,
    seed: int = 0,
    low: float = 0.5,
    high: float = 1.8,
    step_every: float = 30.0,
    drift: float = 0.2,
    flicker: float = 0.03,
) -> np.ndarray:
    """Per-frame exposure factors of a camera under changing illumination.

    A product of three seeded parts: steps (an auto-exposure that jumps to a new level in
    ``[low, high]`` on average every ``step_every`` frames), a slow sinusoidal drift of
    relative amplitude ``drift``, and frame-to-frame flicker (log-normal, ``flicker``).

    Returns
    -------
    (n_frames,) float64, every value > 0.

    Examples
    --------
    >>> e = exposure_schedule(90, seed=1)
    >>> e.shape, bool((e > 0).all())
    ((90,), True)
    """
    n = check_int(n_frames, "n_frames", lo=1, hi=MAX_POSES)
    seed = check_int(seed, "seed", lo=0)
    low = check_number(low, "low", lo=0.0, hi=1e3)  # (exposure factors: 1 is the scene as rendered)
    high = check_number(high, "high", lo=0.0, hi=1e3)
    if not 0 < low <= high:
        raise ValueError(f"`low` and `high` must satisfy 0 < low <= high; got {low}, {high}")
    step_every = check_number(step_every, "step_every", lo=1.0)
    drift = check_number(drift, "drift", lo=0.0, hi=10.0)  # (relative; the factor is kept >= 0.05)
    flicker = check_number(flicker, "flicker", lo=0.0, hi=2.0)  # (log-normal sigma: e^(2 x 4) at most)
    rng = np.random.default_rng([seed, 0xE4B0])
    jumps = rng.random(n) < 1.0 / step_every
    jumps[0] = True
    levels = np.exp(rng.uniform(np.log(low), np.log(high), size=n))
    level = levels[np.maximum.accumulate(np.where(jumps, np.arange(n), 0))]
    t = np.arange(n)
    slow = 1.0 + drift * np.sin(2 * np.pi * t / max(4.0 * step_every, 8.0) + rng.uniform(0, 2 * np.pi))
    return level * np.maximum(slow, 0.05) * np.exp(flicker * rng.standard_normal(n))


def render_sequence(
    corridor: Corridor,
    camera: Camera,
    poses: Iterable[Pose],
    *,
    effects: Effects | Sequence[Effects] | Callable[[int, Pose], Effects] | None = None,
    device: Any = None,
    supersample: int = 3,
    output: str = "numpy",
    video: str | os.PathLike | None = None,
    fps: float = 30.0,
) -> Iterator[Frame]:
    """Render a path frame by frame (lazily), reusing one :class:`Renderer`.

    Parameters
    ----------
    corridor : Corridor
    camera : Camera
    poses : iterable of Pose
    effects : Effects, sequence of Effects, callable ``(index, pose) -> Effects`` or None
        One set for all frames, one per frame, or computed per frame (e.g. an exposure
        that changes over time, see :func:`exposure_schedule`, or a noise seed per frame).
    device : None, "cpu", "cuda" or "cuda:N"
    supersample : int
    output : {"numpy", "warp"}
    video : str, path or None
        Also write the frames to this video file as they are rendered (see
        :func:`write_video`); the file is closed when the iterator ends or is closed.
    fps : float
        Frame rate of ``video``.

    Yields
    ------
    Frame
        With ``index`` counting from 0.

    Examples
    --------
    >>> from vpaccel.camera import Camera
    >>> frames = render_sequence(Corridor(), Camera.ardrone2(32, 18), sideways_sweep(n_frames=4),
    ...                          device="cpu", supersample=1)
    >>> [round(f.pose.y, 3) for f in frames]
    [0.0, 0.6, 0.0, -0.6]
    """
    if not isinstance(corridor, Corridor):
        raise TypeError(f"`corridor` must be a vpaccel.sim.Corridor; got {type(corridor).__name__}")
    renderer = Renderer(camera, device=device, supersample=supersample)
    if effects is not None and not isinstance(effects, Effects) and not callable(effects):
        effects = list(effects)
    writer = _Writer(video, fps) if video is not None else None
    try:
        for i, pose in enumerate(poses):
            if effects is None or isinstance(effects, Effects):
                eff = effects
            elif callable(effects):
                eff = effects(i, pose)
            else:
                if i >= len(effects):
                    raise ValueError(f"`effects` holds {len(effects)} entries, fewer than the poses")
                eff = effects[i]
            frame = renderer.render(corridor, pose, effects=eff, output=output, index=i)
            if writer is not None:
                writer.write(frame)
            yield frame
    finally:
        if writer is not None:
            writer.close()


_FOURCC = {".avi": "MJPG", ".mp4": "mp4v", ".mkv": "MJPG"}


class _Writer:
    """cv2.VideoWriter opened at the first frame, with checked arguments."""

    def __init__(self, path: str | os.PathLike, fps: float, fourcc: str | None = None):
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"`path` must be a str or os.PathLike; got {describe(path)}")
        self.path = os.fspath(path)
        ext = os.path.splitext(self.path)[1].lower()
        code = fourcc if fourcc is not None else _FOURCC.get(ext)
        if code is None:
            raise ValueError(f"`path` must end in one of {', '.join(sorted(_FOURCC))} (or pass `fourcc`); got {self.path!r}")
        if not isinstance(code, str) or len(code) != 4:
            raise ValueError(f"`fourcc` must be a four-character string; got {code!r}")
        fps = check_number(fps, "fps", lo=0.0)
        if fps <= 0:
            raise ValueError(f"`fps` must be > 0; got {fps}")
        self.code, self.fps = code, fps
        self.writer = None
        self.size = None
        self.count = 0

    def write(self, f: Any) -> None:
        img = f.image if isinstance(f, Frame) else f
        if not isinstance(img, np.ndarray):
            if not hasattr(img, "numpy"):
                raise TypeError(f"`frames` must hold Frames or BGR uint8 (H, W, 3) arrays; got {describe(img)}")
            img = img.numpy()
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise TypeError(f"`frames` must hold BGR uint8 (H, W, 3) images; got {img.dtype} {img.shape}")
        if self.writer is None:
            self.size = (img.shape[1], img.shape[0])
            self.writer = cv2.VideoWriter(self.path, cv2.VideoWriter_fourcc(*self.code), self.fps, self.size)
            if not self.writer.isOpened():
                raise ValueError(f"OpenCV cannot open a {self.code!r} writer for `path` {self.path!r}")
        elif (img.shape[1], img.shape[0]) != self.size:
            raise ValueError(f"`frames` must all be {self.size[0]}x{self.size[1]}; frame {self.count} is "
                             f"{img.shape[1]}x{img.shape[0]}")
        self.writer.write(np.ascontiguousarray(img))
        self.count += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None


def write_video(frames: Iterable[Any], path: str | os.PathLike, fps: float = 30.0, *, fourcc: str | None = None) -> int:
    """Write frames (``Frame`` objects or BGR uint8 arrays) to a video file with OpenCV.

    Parameters
    ----------
    frames : iterable of Frame or (H, W, 3) uint8 arrays
        All of one size (numpy or Warp arrays).
    path : str or path
        ``.avi`` (MJPG), ``.mp4`` (mp4v) or ``.mkv`` (MJPG) unless ``fourcc`` says otherwise.
    fps : float
    fourcc : str or None
        A four-character codec code.

    Returns
    -------
    int
        The number of frames written.
    """
    w = _Writer(path, fps, fourcc)
    if isinstance(frames, (str, bytes, np.ndarray)) or not hasattr(frames, "__iter__"):
        raise TypeError(f"`frames` must be an iterable of Frames or (H, W, 3) uint8 arrays; got {describe(frames)}")
    try:
        for f in frames:
            w.write(f)
    finally:
        w.close()
    return w.count

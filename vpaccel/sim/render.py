"""Ground-truth corridor renderer: a box corridor ray-cast by one Warp kernel per frame.

A :class:`Corridor` (dimensions, seed, material options) seen by a
:class:`~vpaccel.camera.Camera` at a :class:`~vpaccel.camera.Pose` renders to a
:class:`Frame`: a BGR uint8 image and its exact :class:`GroundTruth` (the corridor's
vanishing point, the four floor/ceiling-wall boundary lines, the pose, ``K`` and the
distortion), computed analytically in float64 by :mod:`vpaccel.camera`.

The corridor: floor tiles with grout (plain or chequered, per-tile shade, speckle, an
optional gloss that mirrors the lights), painted walls with doors in frames (wood or
painted leaves, handles), skirting boards, a ceiling of acoustic tiles on a T-bar grid
with emissive light panels along the centre line, an end wall with a double door.
Ambient light darkens near the inner corners (a closed-form ambient occlusion).
Colours, tile sizes, door positions and light spacing vary with ``seed``. Shading is
Lambertian under the panels (cosine-weighted inverse-square) plus ambient, and falls off
with the distance from the camera.

Frames: see :mod:`vpaccel.camera` (world X along the corridor from its entrance, Y to the
left, Z up; OpenCV camera; pixel centres at integers). The end wall is at
``X = length``, the entrance wall at ``X = 0``, walls at ``Y = +-width / 2``.

References
----------
The thesis's flights and its sweep test ran in a 150 cm wide corridor (chapter 3) and in
Gazebo (chapter 6); this renderer replaces Gazebo's camera with one whose answer is exact.
"""

from __future__ import annotations

import math
import numbers
import threading
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .._checks import check_choice, check_int, check_member, check_number
from ..camera import CORRIDOR_DIRECTION, Camera, Pose, dehomogenize, normalize_line
from ..devices import init, is_warp_array, resolve_device, work_scope
from .effects import Effects, _check_effects, gaussian_weights, jpeg_roundtrip

__all__ = [
    "JUNCTIONS",
    "LINE_NAMES",
    "Corridor",
    "GroundTruth",
    "Frame",
    "Renderer",
    "render",
    "ground_truth",
    "boundary_edges",
]

wp = init()

from ..kernels import render as _kr  # noqa: E402  (Warp must be initialised quietly first)

#: Order of :attr:`GroundTruth.lines`: the floor-wall and ceiling-wall boundaries, "left"
#: being the wall at ``Y = +width / 2`` (on the left when looking down the corridor).
LINE_NAMES = ("floor_left", "floor_right", "ceiling_left", "ceiling_right")

_MAX_DOORS = 256

from .world import JUNCTIONS  # noqa: E402  (Warp-free: the flight configuration checks it too)


def _srgb(*c: float) -> tuple[float, float, float]:
    """An sRGB-ish 0..255 colour as linear albedo (gamma 2.2)."""
    return tuple((v / 255.0) ** 2.2 for v in c)


_WALLS = [_srgb(236, 233, 224), _srgb(226, 219, 192), _srgb(206, 216, 200), _srgb(200, 210, 221),
          _srgb(231, 221, 206), _srgb(214, 206, 186)]
_FLOORS = [_srgb(192, 187, 177), _srgb(162, 152, 137), _srgb(128, 128, 133), _srgb(202, 196, 186),
           _srgb(156, 122, 96)]
_SKIRTS = [_srgb(62, 57, 52), _srgb(96, 72, 50), _srgb(42, 42, 46), _srgb(124, 119, 112)]
_WOOD_DOORS = [_srgb(142, 96, 60), _srgb(164, 122, 82), _srgb(112, 76, 46)]
_PAINT_DOORS = [_srgb(72, 92, 124), _srgb(182, 182, 176), _srgb(124, 44, 42), _srgb(96, 110, 90)]
_FRAMES = [_srgb(205, 205, 205), _srgb(112, 112, 118), _srgb(72, 62, 52)]
_CEILINGS = [_srgb(236, 236, 231), _srgb(226, 226, 220)]
_TBARS = [_srgb(205, 205, 205), _srgb(172, 172, 172)]
_LIGHTS = [(1.0, 0.96, 0.88), (0.94, 0.97, 1.0), (1.0, 1.0, 1.0)]


def _real(v: Any, name: str, lo: float | None = None, *, strict: bool = False) -> float:
    x = check_number(v, name, lo=lo)
    if strict and lo is not None and x <= lo:
        raise ValueError(f"`{name}` must be > {lo}; got {x}")
    return x


@dataclass(frozen=True)
class Corridor:
    """A straight box corridor and the seed of its materials.

    Parameters
    ----------
    width, height, length : float
        Metres. The thesis's corridor is 1.5 m wide.
    seed : int
        Varies colours, tile size and pattern, door positions, light spacing, noise.
    textured : bool
        False gives flat, untextured surfaces (one albedo per face, no doors, skirting or
        corner darkening; lights still shade), for edge-position tests.
    lights : bool
        Ceiling light panels (emissive, and the main illumination); False leaves ambient.
    doors : bool
        Doors in frames on both walls and a double door in the end wall.
    light_spacing, door_spacing, tile_size, gloss : float or None
        Override the seeded values (metres; gloss is the floor's mirror reflectance of
        the panels, 0..1).
    light_intensity : float
        Scales the panels' emission and the light they cast.
    lights_off : float
        Fraction (0..1) of the panels that are off, chosen by the seed: uneven lighting.
    ambient : float
        Irradiance that reaches every surface (indirect light).
    falloff : float
        Distance from the camera (metres) at which shading is halved,
        ``1 / (1 + (d / falloff)^2)``; 0 turns the falloff off.
    junction : {None, "t", "left", "right"}
        None: a closed end wall at ``X = length``. Otherwise the end is open onto a cross
        corridor ``junction_width`` deep (along X) running to both sides (a T-junction) or
        to one side (a turn): there the corridor's four boundary lines end, as they do in
        a real corridor, and a vanishing-point follower runs out of lines.
    junction_width : float or None
        Depth of the cross corridor along X; None: ``width``.
    arm_length : float
        How far the cross corridor reaches beyond the side wall on each open side, metres.

    Notes
    -----
    The ground truth is the same with and without a junction: the boundaries run from
    ``X = 0`` to ``X = length``, where the side walls end.
    """

    width: float = 1.5
    height: float = 2.5
    length: float = 30.0
    seed: int = 0
    textured: bool = True
    lights: bool = True
    doors: bool = True
    light_spacing: float | None = None
    door_spacing: float | None = None
    tile_size: float | None = None
    gloss: float | None = None
    light_intensity: float = 1.0
    lights_off: float = 0.0
    ambient: float = 0.22
    falloff: float = 30.0
    junction: str | None = None
    junction_width: float | None = None
    arm_length: float = 4.0

    def __post_init__(self):
        for name in ("width", "height", "length"):
            object.__setattr__(self, name, _real(getattr(self, name), name, 0.0, strict=True))
        object.__setattr__(self, "seed", check_int(self.seed, "seed", lo=0, hi=2**31 - 1))
        for name in ("textured", "lights", "doors"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"`{name}` must be a bool; got {type(getattr(self, name)).__name__}")
        for name in ("light_spacing", "door_spacing", "tile_size"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _real(v, name, 0.05, strict=True))
        if self.gloss is not None:
            g = _real(self.gloss, "gloss", 0.0)
            if g > 1.0:
                raise ValueError(f"`gloss` must be in [0, 1]; got {g}")
            object.__setattr__(self, "gloss", g)
        lo = _real(self.lights_off, "lights_off", 0.0)
        if lo > 1.0:
            raise ValueError(f"`lights_off` must be in [0, 1]; got {lo}")
        object.__setattr__(self, "lights_off", lo)
        for name in ("light_intensity", "ambient", "falloff"):
            object.__setattr__(self, name, _real(getattr(self, name), name, 0.0))
        check_member(self.junction, "junction", JUNCTIONS)
        if self.junction_width is not None:
            object.__setattr__(self, "junction_width", _real(self.junction_width, "junction_width", 0.0, strict=True))
        object.__setattr__(self, "arm_length", _real(self.arm_length, "arm_length", 0.0, strict=True))

    @property
    def cross_box(self) -> tuple[float, float, float, float] | None:
        """The cross corridor ``(x0, x1, y0, y1)`` of a junction, None without one."""
        if self.junction is None:
            return None
        hw = self.width / 2
        depth = self.junction_width if self.junction_width is not None else self.width
        y0 = -hw if self.junction == "left" else -hw - self.arm_length
        y1 = hw if self.junction == "right" else hw + self.arm_length
        return self.length, self.length + depth, y0, y1

    def replace(self, **changes) -> "Corridor":
        return replace(self, **changes)

    def contains(self, pose: Pose, margin: float = 0.0) -> bool:
        """Whether the camera centre is inside the corridor (with a junction: the main or the
        cross corridor) by at least ``margin`` metres."""
        if not isinstance(pose, Pose):
            raise TypeError(f"`pose` must be a vpaccel.Pose; got {type(pose).__name__}")
        margin = check_number(margin, "margin", lo=0.0)
        if not margin < pose.z < self.height - margin:
            return False
        x, y, hw = pose.x, pose.y, self.width / 2
        if self.junction is None:
            return margin < x < self.length - margin and abs(y) < hw - margin
        if margin < x <= self.length and abs(y) < hw - margin:
            return True
        x0, x1, y0, y1 = self.cross_box
        return (x0 <= x < x1 - margin and y0 + margin < y < y1 - margin
                and (abs(y) < hw - margin or x > x0 + margin))

    def materials(self) -> dict:
        """The seeded material and layout parameters (a plain dict; what the kernel gets)."""
        rng = np.random.default_rng([self.seed, 0x5EED])
        pick = lambda seq: seq[int(rng.integers(len(seq)))]  # noqa: E731
        W, H, L = self.width, self.height, self.length
        m: dict[str, Any] = {}
        m["wall_c"] = pick(_WALLS)
        m["end_c"] = tuple(0.92 * c for c in m["wall_c"])
        floor = pick(_FLOORS)
        m["floor_a"] = floor
        m["checker"] = int(rng.random() < 0.4)
        m["floor_b"] = tuple(c * float(rng.uniform(0.45, 0.7)) for c in floor) if m["checker"] else floor
        m["grout_c"] = tuple(c * 0.45 for c in floor) if rng.random() < 0.6 else _srgb(205, 200, 192)
        m["tile"] = self.tile_size if self.tile_size is not None else float(pick([0.3, 0.4, 0.5, 0.6]))
        m["grout"] = float(rng.uniform(0.0025, 0.0045))
        m["tile_off_x"] = float(rng.uniform(0, m["tile"]))
        m["tile_off_y"] = float(rng.uniform(0, m["tile"])) if rng.random() < 0.5 else m["tile"] / 2 + W / 2
        m["tile_var"] = float(rng.uniform(0.04, 0.14))
        m["speckle"] = float(rng.uniform(0.1, 0.35))
        m["gloss"] = self.gloss if self.gloss is not None else float(rng.uniform(0.0, 0.1))
        m["wall_noise"] = float(rng.uniform(0.03, 0.08))
        m["skirt_h"] = float(rng.uniform(0.07, 0.13))
        m["skirt_c"] = pick(_SKIRTS)
        m["wood"] = int(rng.random() < 0.5)
        m["door_c"] = pick(_WOOD_DOORS) if m["wood"] else pick(_PAINT_DOORS)
        m["frame_c"] = pick(_FRAMES)
        m["handle_c"] = _srgb(150, 150, 155) if rng.random() < 0.5 else _srgb(40, 40, 40)
        m["frame_w"] = float(rng.uniform(0.045, 0.08))
        door_h = min(2.05, 0.86 * H)
        doors = []
        spacing = self.door_spacing if self.door_spacing is not None else float(rng.uniform(3.0, 6.0))
        if self.doors:
            for side in (1, -1):
                x = 1.2 + float(rng.uniform(0.0, spacing))
                while True:
                    dw = float(rng.uniform(0.8, 1.0))
                    if x + dw > L - 1.2 or len(doors) >= _MAX_DOORS:
                        break
                    doors.append((float(side), x, x + dw, door_h))
                    x += dw + spacing * float(rng.uniform(0.6, 1.4))
        m["doors"] = sorted(doors, key=lambda d: d[1])  # the kernel stops at the first door past a point
        m["end_door_w"] = min(1.3, 0.7 * W) if self.doors and self.junction is None else 0.0
        m["end_door_h"] = door_h
        m["ceil_c"] = pick(_CEILINGS)
        m["tbar_c"] = pick(_TBARS)
        m["ceil_tile"] = 0.6
        m["tbar_w"] = 0.024
        ls = self.light_spacing if self.light_spacing is not None else float(rng.uniform(2.4, 3.6))
        x0 = float(rng.uniform(0.8, 0.8 + ls))
        n = int(math.floor((L - 0.8 - x0) / ls)) + 1 if self.lights and x0 < L - 0.8 else 0
        m["light_x0"], m["light_dx"], m["light_n"] = x0, ls, max(n, 0)
        m["light_len"] = min(1.2, 0.8 * ls)
        m["light_wid"] = min(float(pick([0.3, 0.6])), 0.6 * W)
        lc = pick(_LIGHTS)
        m["lights_off"] = self.lights_off
        m["light_c"] = tuple(2.6 * self.light_intensity * c for c in lc)
        m["light_i"] = 0.5 * self.light_intensity * H * H * (3.0 / ls)
        m["ambient"] = self.ambient
        m["ceil_bounce"] = 0.12 * self.light_intensity if self.lights else 0.0
        m["falloff"] = self.falloff
        return m


def boundary_edges(corridor: Corridor) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four 3-D boundary edges as (point, direction), in :data:`LINE_NAMES` order."""
    hw, h = corridor.width / 2.0, corridor.height
    return [(np.array([0.0, y, z]), CORRIDOR_DIRECTION.copy()) for z in (0.0, h) for y in (hw, -hw)]


@dataclass(frozen=True)
class GroundTruth:
    """The exact answer of a rendered frame (float64, ideal pinhole pixels).

    Attributes
    ----------
    vp : (2,) float64
        The corridor's vanishing point ``K R (1, 0, 0)`` in ideal (undistorted) pixels; it
        may lie outside the image; ``inf`` (signed) when the corridor is parallel to the
        image plane.
    vp_h : (3,) float64
        The same point, homogeneous (third coordinate > 0 when the corridor's far end is
        in front of the camera).
    vp_distorted : (2,) float64
        ``vp`` through the lens distortion (equal to ``vp`` without distortion), where the
        rendered lines meet for small distortion.
    lines : (4, 3) float64
        Ideal image lines ``(a, b, c)``, ``a^2 + b^2 = 1``, of the four boundaries in
        :data:`LINE_NAMES` order: ``a x + b y + c`` is the signed distance in pixels.
        With distortion they are the lines of the undistorted image (the rendered edges are
        their curved images; see ``Camera.distort``).
    segments : (4, 2, 2) float64
        Ideal pixel end points of the part of each boundary (``0 <= X <= length``) in front
        of the camera (``depth >= near``), the nearer end first when looking down the
        corridor, the end-wall corner second; NaN where no part is in front. Not clipped
        to the image (``cv2.clipLine`` does that).
    pose : Pose
    K : (3, 3) float64
    dist : (5,) float64
        OpenCV distortion coefficients.
    camera : Camera
    """

    vp: np.ndarray
    vp_h: np.ndarray
    vp_distorted: np.ndarray
    lines: np.ndarray
    segments: np.ndarray
    pose: Pose
    K: np.ndarray
    dist: np.ndarray
    camera: Camera

    @property
    def horizon(self) -> np.ndarray:
        """The horizon: the ideal image line ``(a, b, c)`` where every horizontal direction
        vanishes (the floor's vanishing line ``K^-T R (0, 0, 1)``); the VP lies on it."""
        return normalize_line(np.linalg.solve(self.K.T, self.pose.R @ np.array([0.0, 0.0, 1.0])))

    @property
    def vp_ahead(self) -> bool:
        """True when the corridor's direction ``+X`` points in front of the camera."""
        return bool(self.vp_h[2] > 0)

    def line(self, name: str) -> np.ndarray:
        """One boundary line by name (see :data:`LINE_NAMES`)."""
        check_member(name, "name", LINE_NAMES)
        return self.lines[LINE_NAMES.index(name)]


def ground_truth(corridor: Corridor, camera: Camera, pose: Pose, *, near: float = 0.01) -> GroundTruth:
    """The exact :class:`GroundTruth` of a view, without rendering it."""
    _check_scene(corridor, camera, pose)
    near = check_number(near, "near", lo=1e-9, hi=1e6)  # (metres: a clip plane, not a rounding error)
    vp_h = camera.vanishing_point_h(CORRIDOR_DIRECTION, pose)
    vp = dehomogenize(vp_h)
    vp_d = camera.distort(vp)[0] if camera.distorted and np.isfinite(vp).all() else vp.copy()
    lines = np.empty((4, 3))
    segs = np.full((4, 2, 2), np.nan)
    zc = pose.R[2]  # depth of X: zc . (X - C)
    for i, (p0, d) in enumerate(boundary_edges(corridor)):
        lines[i] = camera.image_line(p0, d, pose)
        # depth along the edge is linear in s (X = p0 + s d, s in [0, length])
        a, b = float(zc @ (p0 - pose.position)), float(zc @ d)
        lo, hi = 0.0, corridor.length
        if b > 0:
            lo = max(lo, (near - a) / b)
        elif b < 0:
            hi = min(hi, (near - a) / b)
        elif a < near:
            continue
        if lo < hi:
            pts = np.stack([p0 + lo * d, p0 + hi * d])
            segs[i] = camera.project(pts, pose, distort=False)
    return GroundTruth(vp=vp, vp_h=vp_h, vp_distorted=vp_d, lines=lines, segments=segs, pose=pose,
                       K=camera.K, dist=camera.dist, camera=camera)


@dataclass
class Frame:
    """A rendered image and its ground truth.

    Attributes
    ----------
    image : (H, W, 3) uint8, numpy or Warp array
        BGR (OpenCV's order).
    truth : GroundTruth
    index : int
        Position in a sequence (0 for a single frame).
    effects : Effects
        The effects it was rendered with.
    """

    image: Any
    truth: GroundTruth
    index: int = 0
    effects: Effects = field(default_factory=Effects)

    @property
    def pose(self) -> Pose:
        return self.truth.pose


def _check_scene(corridor: Any, camera: Any, pose: Any) -> None:
    if not isinstance(corridor, Corridor):
        raise TypeError(f"`corridor` must be a vpaccel.sim.Corridor; got {type(corridor).__name__}")
    if not isinstance(camera, Camera):
        raise TypeError(f"`camera` must be a vpaccel.camera.Camera; got {type(camera).__name__}")
    if not isinstance(pose, Pose):
        raise TypeError(f"`pose` must be a vpaccel.camera.Pose; got {type(pose).__name__}")
    if not corridor.contains(pose):
        raise ValueError(
            f"`pose` must put the camera inside the corridor (0 < x < {corridor.length}, "
            f"|y| < {corridor.width / 2}, 0 < z < {corridor.height}); got x={pose.x}, y={pose.y}, z={pose.z}"
        )


class Renderer:
    """Renders frames of one camera (size, intrinsics) on one device, reusing its buffers.

    Parameters
    ----------
    camera : Camera or None
        None: ``Camera.ardrone2()`` (640x360, 92 degrees horizontal FOV).
    device : None, "cpu", "cuda" or "cuda:N"
        None: :func:`vpaccel.devices.default_device`.
    supersample : int
        ``n`` gives ``n * n`` rays per pixel on a rotated grid (1..8); 3 by default, which
        gives 9 distinct sample rows and columns per pixel: edge positions measured from
        the anti-aliased coverage come out unbiased (mean error below 0.01 px, single
        columns within 0.2 px, in ``tests/test_render.py``).

    Notes
    -----
    Without optical effects a frame is one kernel launch (``render_bgr8``: rays, shading,
    exposure, tone curve, noise, BGR uint8); motion blur, defocus and bloom add a few
    launches on the same device (float32 linear buffers allocated once, by
    :meth:`prepare`); JPEG runs on the host. :func:`_launch_render` only launches. The
    pose travels by value in the ``View`` struct, so a captured CUDA graph would replay
    its pose: launch per frame instead (one launch costs ~17 us on an H100).
    Images returned as numpy are copies; ``output="warp"`` returns a new device array
    unless ``out`` is given.

    Timing (576x324, Warp CPU backend, one core of a 2-core x86 VM, Warp 1.19): about
    45 ms per frame at ``supersample=1``, 125 ms at 2, 290 ms at 3 (the default).

    Examples
    --------
    >>> from vpaccel.camera import Camera, Pose
    >>> r = Renderer(Camera.ardrone2(64, 36), device="cpu", supersample=1)
    >>> f = r.render(Corridor(), Pose(x=1.0, z=1.2))
    >>> f.image.shape, f.image.dtype
    ((36, 64, 3), dtype('uint8'))
    """

    def __init__(self, camera: Camera | None = None, *, device: Any = None, supersample: int = 3):
        if camera is None:
            camera = Camera.ardrone2()
        if not isinstance(camera, Camera):
            raise TypeError(f"`camera` must be a vpaccel.camera.Camera; got {type(camera).__name__}")
        self.camera = camera
        self.device = resolve_device(device)
        self.supersample = check_int(supersample, "supersample", lo=1, hi=8)
        h, w = camera.height, camera.width
        with work_scope(self.device):  # (no allocation during another thread's capture)
            self._u8 = wp.empty((h, w, 3), dtype=wp.uint8, device=self.device)
        self._lin = None
        self._tmp = None
        self._tmp2 = None
        self._scene_key = None
        self._scene = None
        self._weights: dict[float, Any] = {}
        # one set of device buffers: frames rendered from several threads take turns
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ state
    def scene(self, corridor: Corridor):
        """The kernel's ``Scene`` struct for a corridor (cached for the last one)."""
        if corridor is self._scene_key or corridor == self._scene_key:
            return self._scene
        m = corridor.materials()
        s = _kr.Scene()
        f64 = np.float64
        s.width, s.height, s.length = f64(corridor.width), f64(corridor.height), f64(corridor.length)
        s.seed = corridor.seed
        s.textured = int(corridor.textured)
        for name in ("tile", "grout", "tile_off_x", "tile_off_y", "skirt_h", "frame_w", "end_door_w",
                     "end_door_h", "ceil_tile", "tbar_w", "light_x0", "light_dx", "light_len", "light_wid"):
            setattr(s, name, f64(m[name]))
        for name in ("checker", "wood", "light_n"):
            setattr(s, name, int(m[name]))
        for name in ("tile_var", "speckle", "gloss", "wall_noise", "light_i", "ambient", "ceil_bounce", "falloff",
                     "lights_off"):
            setattr(s, name, float(m[name]))
        for name in ("floor_a", "floor_b", "grout_c", "wall_c", "skirt_c", "door_c", "frame_c", "handle_c",
                     "end_c", "ceil_c", "tbar_c", "light_c"):
            setattr(s, name, wp.vec3(*[float(c) for c in m[name]]))
        doors = np.array(m["doors"], dtype=np.float64).reshape(-1, 4)
        s.n_doors = len(doors)
        box = corridor.cross_box
        s.junction = 0 if box is None else 1 + JUNCTIONS[1:].index(corridor.junction)
        x1, y0, y1 = (corridor.length, 0.0, 0.0) if box is None else box[1:]
        s.jx1, s.jy0, s.jy1 = f64(x1), f64(y0), f64(y1)
        s.doors = wp.array(doors if len(doors) else np.zeros((1, 4)), dtype=wp.vec4d, device=self.device)
        self._scene_key, self._scene = corridor, s
        return s

    def view(self, pose: Pose, effects: Effects):
        """The kernel's ``View`` struct for a pose and the sensor part of the effects."""
        cam = self.camera
        v = _kr.View()
        f64 = np.float64
        v.fx, v.fy, v.cx, v.cy = f64(cam.fx), f64(cam.fy), f64(cam.cx), f64(cam.cy)
        v.k1, v.k2 = f64(cam.k1), f64(cam.k2)
        v.R_wc = wp.mat33d(*pose.R.T.reshape(-1).tolist())
        v.C = wp.vec3d(pose.x, pose.y, pose.z)
        v.ss = self.supersample
        v.exposure = float(effects.exposure)
        v.vignette = float(effects.vignette)
        v.gain = float(effects.gain)
        v.inv_gamma = float(1.0 / effects.gamma)
        v.noise = float(effects.noise_sigma)
        v.noise_seed = int(effects.noise_seed)
        return v

    def prepare(self, effects: Effects | None = None) -> "_Buffers":
        """Allocate (once) what ``effects`` needs: float buffers for the optical stages and
        the Gaussian taps of its blurs. Then :func:`_launch_render` allocates nothing."""
        eff = _check_effects(effects)
        if eff.optical and self._lin is None:
            shape = (self.camera.height, self.camera.width, 3)
            self._lin = wp.empty(shape, dtype=wp.float32, device=self.device)
            self._tmp = wp.empty(shape, dtype=wp.float32, device=self.device)
            self._tmp2 = wp.empty(shape, dtype=wp.float32, device=self.device)
        return _Buffers(self._lin, self._tmp, self._tmp2,
                        self._gauss(eff.defocus_sigma) if eff.defocus_sigma > 0 else None,
                        self._gauss(eff.bloom_sigma) if eff.bloom > 0 else None)

    def _gauss(self, sigma: float):
        w = self._weights.get(sigma)
        if w is None:
            if len(self._weights) > 32:
                self._weights.clear()
            w = wp.array(gaussian_weights(sigma), dtype=wp.float32, device=self.device)
            self._weights[sigma] = w
        return w

    def render(self, corridor: Corridor, pose: Pose, *, effects: Effects | None = None,
               output: str = "numpy", out: Any = None, index: int = 0) -> Frame:
        """Render one frame.

        Parameters
        ----------
        corridor : Corridor
        pose : Pose
            Must put the camera inside the corridor.
        effects : Effects or None
            None: no effects (exposure 1, gamma 2.2, no noise).
        output : {"numpy", "warp"}
            Return the image as a numpy array (a copy) or as a Warp array on the device.
        out : Warp array (H, W, 3) uint8 on the device, optional
            Write the image there (``output`` is then "warp").
        index : int
            Stored in the frame (sequences number their frames).

        Returns
        -------
        Frame
        """
        truth = ground_truth(corridor, self.camera, pose)
        eff = _check_effects(effects)
        output = check_choice(output, "output", ("numpy", "warp"))
        index = check_int(index, "index")
        h, w = self.camera.height, self.camera.width
        if out is not None:
            if not is_warp_array(out) or out.dtype != wp.uint8 or tuple(out.shape) != (h, w, 3):
                raise TypeError(f"`out` must be a Warp uint8 array of shape ({h}, {w}, 3); got "
                                f"{type(out).__name__} {getattr(out, 'shape', None)}")
            if out.device != self.device:
                raise ValueError(f"`out` lives on {out.device.alias} but the renderer on {self.device.alias}")
            output = "warp"
        # the scene, the buffers and ``_u8`` are shared until the copy out; no other thread's
        # graph capture on the device meanwhile (it would record these launches)
        with self._lock, work_scope(self.device):
            return self._render(corridor, pose, eff, truth, output, out, index)

    def _render(self, corridor, pose, eff, truth, output, out, index) -> Frame:
        target = out if out is not None else self._u8
        _launch_render(self.scene(corridor), self.view(pose, eff), eff, self.prepare(eff), target)
        if eff.jpeg_quality is not None:
            img = jpeg_roundtrip(np.ascontiguousarray(target.numpy()), eff.jpeg_quality)
            if output == "numpy":
                return Frame(img, truth, index, eff)
            wp.copy(target, wp.array(img, dtype=wp.uint8, device=self.device))
        if output == "numpy":
            img = target.numpy()
            return Frame(img.copy() if self.device.is_cpu else img, truth, index, eff)
        return Frame(target if out is not None else wp.clone(target), truth, index, eff)


@dataclass
class _Buffers:
    lin: Any
    tmp: Any
    tmp2: Any
    defocus: Any  # Gaussian taps (device array) or None
    bloom: Any


def _launch_render(scene, view, effects: Effects, bufs: _Buffers, out) -> None:
    """Launch one frame's kernels into ``out`` ((H, W, 3) uint8 on the device): no checks,
    no allocation, no host sync (so a CUDA graph can capture it). ``bufs`` comes from
    :meth:`Renderer.prepare` for these ``effects``."""
    h, w = out.shape[0], out.shape[1]
    dev = out.device
    if not effects.optical:
        wp.launch(_kr.render_bgr8, dim=(h, w), inputs=[scene, view], outputs=[out], device=dev)
        return
    lin, tmp, tmp2 = bufs.lin, bufs.tmp, bufs.tmp2
    wp.launch(_kr.render_linear, dim=(h, w), inputs=[scene, view], outputs=[lin], device=dev)
    if effects.motion_length > 0:
        dx, dy = effects.motion_vector
        taps = max(2, int(math.ceil(effects.motion_length * 2)) + 1)
        wp.launch(_kr.motion_blur, dim=(h, w, 3), inputs=[lin, float(dx), float(dy), taps], outputs=[tmp], device=dev)
        lin, tmp = tmp, lin
    if effects.defocus_sigma > 0:
        r = (bufs.defocus.shape[0] - 1) // 2
        wp.launch(_kr.blur_rows, dim=(h, w, 3), inputs=[lin, bufs.defocus, r], outputs=[tmp], device=dev)
        wp.launch(_kr.blur_cols, dim=(h, w, 3), inputs=[tmp, bufs.defocus, r], outputs=[lin], device=dev)
    if effects.bloom > 0:
        r = (bufs.bloom.shape[0] - 1) // 2
        wp.launch(_kr.bright_pass, dim=(h, w, 3), inputs=[lin, float(effects.bloom_threshold)], outputs=[tmp], device=dev)
        wp.launch(_kr.blur_rows, dim=(h, w, 3), inputs=[tmp, bufs.bloom, r], outputs=[tmp2], device=dev)
        wp.launch(_kr.blur_cols, dim=(h, w, 3), inputs=[tmp2, bufs.bloom, r], outputs=[tmp], device=dev)
        wp.launch(_kr.add_scaled, dim=(h, w, 3), inputs=[lin, tmp, float(effects.bloom)], device=dev)
    wp.launch(_kr.finish_bgr8, dim=(h, w), inputs=[view, lin], outputs=[out], device=dev)


_cache: dict = {}
_cache_lock = threading.Lock()


def render(corridor: Corridor, camera: Camera | None, pose: Pose, *, effects: Effects | None = None,
           device: Any = None, supersample: int = 3, output: str = "numpy") -> Frame:
    """Render one frame of ``corridor`` seen by ``camera`` at ``pose`` (see :class:`Renderer`).

    A convenience over a :class:`Renderer` cached per (camera, device, supersample).

    Parameters
    ----------
    corridor : Corridor
    camera : Camera or None
        None: ``Camera.ardrone2()`` (640x360).
    pose : Pose
    effects : Effects or None
    device : None, "cpu", "cuda" or "cuda:N"
    supersample : int
        ``n * n`` rays per pixel.
    output : {"numpy", "warp"}

    Returns
    -------
    Frame
        ``image`` BGR uint8 (H, W, 3), ``truth`` a :class:`GroundTruth`.

    Notes
    -----
    Pixel coordinates: origin top-left, x right, y down, pixel centres at integers.

    Examples
    --------
    >>> from vpaccel.camera import Camera, Pose
    >>> f = render(Corridor(), Camera.ardrone2(64, 36), Pose(x=1.0, z=1.2), device="cpu", supersample=1)
    >>> [round(float(v), 6) for v in f.truth.vp]
    [31.5, 17.5]
    """
    if camera is None:
        camera = Camera.ardrone2()
    _check_scene(corridor, camera, pose)
    dev = resolve_device(device)
    key = (camera, dev.alias, check_int(supersample, "supersample", lo=1, hi=8))
    with _cache_lock:  # one renderer per key, also when threads ask for it at once
        r = _cache.get(key)
        if r is None:
            r = Renderer(camera, device=dev, supersample=supersample)
            if len(_cache) > 8:
                _cache.clear()
            _cache[key] = r
    return r.render(corridor, pose, effects=effects, output=output)


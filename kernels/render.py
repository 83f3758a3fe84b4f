"""Ray-casting corridor renderer and imaging effects (Warp device code only).

One thread per pixel casts ``ss * ss`` rays (a rotated grid with the n-rooks property:
every sample has its own x and its own y offset, and the set is point-symmetric about the
pixel centre, so anti-aliased edges are not biased) into a box corridor and averages
their linear radiance. Geometry and texture coordinates are float64, so that CPU and CUDA
decide every texture cell and every edge alike; shading is float32.

World frame (see ``vpaccel/camera.py``): X along the corridor (entrance wall ``X = 0``, end
wall ``X = length``), Y to the left (walls ``Y = +-width / 2``), Z up (floor ``Z = 0``,
ceiling ``Z = height``). Pixel centres are at integer coordinates. Radial distortion
(OpenCV ``k1``, ``k2``) is rendered exactly in the forward sense: each sample's observed
normalised coordinate is undistorted by Newton's method on the radius (12 steps) and the
undistorted ray is cast.

Shading: albedo x (direct light of the ceiling panels, cosine-weighted and softened
inverse-square, + ambient darkened near the inner corners) + emission (lit panels, and
their blurred mirror image in a glossy floor), times ``1 / (1 + (d / falloff)^2)`` of the
camera distance ``d``. Every texture is a pure function of the hit point and the seed
(integer hashing, value noise), so frames are deterministic and identical on CPU and CUDA.

Face codes: 0 left wall (+Y), 1 right wall (-Y), 2 floor, 3 ceiling, 4 end wall,
5 entrance wall; with a junction (``Scene.junction`` > 0) the end wall is open and a cross
corridor ``length <= X <= jx1``, ``jy0 <= Y <= jy1`` continues it: 6 its far wall
(``X = jx1``), 7 its near wall (``X = length``, beside the opening), 8 and 9 the ends of
its arms (``Y = jy1``, ``Y = jy0``). A ray leaving one box through the opening continues
in the other, so the camera may be in either.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

F64_ZERO = wp.constant(wp.float64(0.0))
F64_HALF = wp.constant(wp.float64(0.5))
F64_ONE = wp.constant(wp.float64(1.0))
F64_BIG = wp.constant(wp.float64(1.0e30))
UNDISTORT_STEPS = wp.constant(12)
HASH_M1 = wp.constant(wp.uint32(0x7FEB352D))
HASH_M2 = wp.constant(wp.uint32(0x846CA68B))
HASH_GOLDEN = wp.constant(wp.uint32(0x9E3779B9))
# Softening of the inverse-square law (m^2): the panels are about a metre across, not points.
LIGHT_SOFT = wp.constant(0.6)
# Blur (m) of the lights' mirror image in a glossy floor.
GLOSS_BLUR = wp.constant(0.2)
# Reach (m) of the darkening of indirect light in the corners.
AO_RADIUS = wp.constant(0.3)
# Lights farther than this many spacings along X do not light a point (with a linear taper
# over the last spacing, so that the cut leaves no step).
LIGHT_REACH = wp.constant(4)


@wp.struct
class Scene:
    width: wp.float64
    height: wp.float64
    length: wp.float64
    seed: int
    textured: int
    # floor tiles
    tile: wp.float64
    grout: wp.float64  # half the grout width, metres
    tile_off_x: wp.float64
    tile_off_y: wp.float64
    checker: int
    tile_var: wp.float32
    speckle: wp.float32
    gloss: wp.float32
    floor_a: wp.vec3
    floor_b: wp.vec3
    grout_c: wp.vec3
    # walls, skirting, doors
    wall_c: wp.vec3
    wall_noise: wp.float32
    skirt_h: wp.float64
    skirt_c: wp.vec3
    door_c: wp.vec3
    frame_c: wp.vec3
    handle_c: wp.vec3
    frame_w: wp.float64
    wood: int
    doors: wp.array(dtype=wp.vec4d)  # (side +1 left / -1 right, x0, x1, door height), sorted by x0
    n_doors: int
    end_c: wp.vec3
    end_door_w: wp.float64
    end_door_h: wp.float64
    # ceiling and lights
    ceil_c: wp.vec3
    tbar_c: wp.vec3
    ceil_tile: wp.float64
    tbar_w: wp.float64
    light_x0: wp.float64
    light_dx: wp.float64
    light_n: int
    light_len: wp.float64
    light_wid: wp.float64
    lights_off: wp.float32  # fraction of panels that are off (chosen by hashing their index)
    light_c: wp.vec3  # emitted radiance of a panel
    light_i: wp.float32  # illuminance coefficient of one panel
    ambient: wp.float32
    ceil_bounce: wp.float32
    falloff: wp.float32  # distance (m) at which the camera-distance falloff halves; 0: off
    # junction at the end: 0 none (closed end wall), 1 T, 2 turn left (+Y), 3 turn right
    junction: int
    jx1: wp.float64  # far wall of the cross corridor
    jy0: wp.float64  # its arms' ends (jy0 = -width / 2 for a left turn)
    jy1: wp.float64


@wp.struct
class View:
    fx: wp.float64
    fy: wp.float64
    cx: wp.float64
    cy: wp.float64
    k1: wp.float64
    k2: wp.float64
    R_wc: wp.mat33d  # camera -> world rotation (the transpose of Pose.R)
    C: wp.vec3d  # camera centre
    ss: int  # ss x ss samples per pixel
    exposure: wp.float32
    vignette: wp.float32
    gain: wp.float32
    inv_gamma: wp.float32
    noise: wp.float32  # sigma, grey levels
    noise_seed: int


# ----------------------------------------------------------------------------- hashing


@wp.func
def hash_u32(x: wp.uint32) -> wp.uint32:
    # "lowbias32" (C. Wellons): integer-only, so CPU and CUDA agree bit for bit.
    x = x ^ (x >> wp.uint32(16))
    x = x * HASH_M1
    x = x ^ (x >> wp.uint32(15))
    x = x * HASH_M2
    x = x ^ (x >> wp.uint32(16))
    return x


@wp.func
def hash3(i: int, j: int, k: int) -> float:
    """Uniform in [0, 1) from three integers."""
    h = hash_u32(wp.uint32(i) + hash_u32(wp.uint32(j) + hash_u32(wp.uint32(k) + HASH_GOLDEN)))
    return float(h >> wp.uint32(8)) * (1.0 / 16777216.0)


@wp.func
def vnoise(x: wp.float64, y: wp.float64, s: int) -> float:
    """Smooth value noise in [0, 1), one cell per unit."""
    fx = wp.floor(x)
    fy = wp.floor(y)
    ix = int(fx)
    iy = int(fy)
    tx = float(x - fx)
    ty = float(y - fy)
    tx = tx * tx * (3.0 - 2.0 * tx)
    ty = ty * ty * (3.0 - 2.0 * ty)
    a = hash3(ix, iy, s)
    b = hash3(ix + 1, iy, s)
    c = hash3(ix, iy + 1, s)
    d = hash3(ix + 1, iy + 1, s)
    return wp.lerp(wp.lerp(a, b, tx), wp.lerp(c, d, tx), ty)


@wp.func
def fbm(x: wp.float64, y: wp.float64, s: int) -> float:
    """Three octaves of value noise, in [0, 1)."""
    two = wp.float64(2.03)
    v = 0.5 * vnoise(x, y, s)
    v += 0.25 * vnoise(x * two, y * two, s + 17)
    v += 0.125 * vnoise(x * two * two, y * two * two, s + 31)
    return v * (1.0 / 0.875)


# ----------------------------------------------------------------------------- geometry


@wp.func
def sample_offset(s: int, n: int) -> wp.vec2d:
    """Offset of sample ``s`` of ``n * n`` from the pixel centre: an n x n grid rotated by
    atan(1/n) and scaled so that the n^2 x (and y) offsets are equally spaced by 1/n^2."""
    i = s % n
    j = s // n
    half = wp.float64(n - 1) * F64_HALF
    ci = wp.float64(i) - half
    cj = wp.float64(j) - half
    nn = wp.float64(n * n)
    return wp.vec2d((wp.float64(n) * ci - cj) / nn, (ci + wp.float64(n) * cj) / nn)


@wp.func
def undistort_scale(rd: wp.float64, k1: wp.float64, k2: wp.float64) -> wp.float64:
    """r_u / r_d for the observed normalised radius r_d (Newton on r (1 + k1 r^2 + k2 r^4))."""
    if rd <= F64_ZERO:
        return F64_ONE
    r = rd
    for _it in range(UNDISTORT_STEPS):
        r2 = r * r
        f = r * (F64_ONE + k1 * r2 + k2 * r2 * r2) - rd
        df = F64_ONE + wp.float64(3.0) * k1 * r2 + wp.float64(5.0) * k2 * r2 * r2
        if df > wp.float64(1.0e-9):
            r = r - f / df
    return r / rd


@wp.func
def light_on(scene: Scene, k: int) -> float:
    """1 if panel ``k`` is lit, 0 if it is one of the ``lights_off`` fraction."""
    if scene.lights_off > 0.0 and hash3(k, scene.seed, 4242) < scene.lights_off:
        return 0.0
    return 1.0


@wp.func
def light_panel(scene: Scene, x: wp.float64, y: wp.float64, margin: wp.float64) -> int:
    """1 if (x, y) on the ceiling lies in a lit light panel grown by ``margin``, 2 if in an
    unlit one, else 0."""
    if scene.light_n <= 0:
        return 0
    k = int(wp.floor((x - scene.light_x0) / scene.light_dx + F64_HALF))
    if k < 0 or k >= scene.light_n:
        return 0
    lx = scene.light_x0 + wp.float64(k) * scene.light_dx
    if wp.abs(x - lx) <= scene.light_len * F64_HALF + margin and wp.abs(y) <= scene.light_wid * F64_HALF + margin:
        if light_on(scene, k) > 0.0:
            return 1
        return 2
    return 0


@wp.func
def panel_soft(scene: Scene, x: wp.float64, y: wp.float64) -> float:
    """1 inside the nearest light panel, falling off as a Gaussian of the distance outside
    it (a blurred mirror image of the panels)."""
    if scene.light_n <= 0:
        return 0.0
    k = int(wp.floor((x - scene.light_x0) / scene.light_dx + F64_HALF))
    k = wp.clamp(k, 0, scene.light_n - 1)
    lx = scene.light_x0 + wp.float64(k) * scene.light_dx
    ox = wp.max(float(wp.abs(x - lx) - scene.light_len * F64_HALF), 0.0)
    oy = wp.max(float(wp.abs(y) - scene.light_wid * F64_HALF), 0.0)
    return light_on(scene, k) * wp.exp(-(ox * ox + oy * oy) / (GLOSS_BLUR * GLOSS_BLUR))


@wp.func
def illuminance(scene: Scene, p: wp.vec3, n: wp.vec3) -> float:
    """Direct irradiance from the ceiling panels (downward Lambertian emitters)."""
    e = float(0.0)
    if scene.light_n <= 0:
        return e
    x0 = float(scene.light_x0)
    dx = float(scene.light_dx)
    lz = float(scene.height) - 0.01
    k0 = int(wp.floor((p[0] - x0) / dx + 0.5))
    for k in range(k0 - LIGHT_REACH - 1, k0 + LIGHT_REACH + 2):
        if k >= 0 and k < scene.light_n:
            lx = x0 + float(k) * dx
            taper = wp.clamp(float(LIGHT_REACH) + 0.5 - wp.abs(lx - p[0]) / dx, 0.0, 1.0)
            l = wp.vec3(lx, 0.0, lz) - p
            r2 = wp.dot(l, l)
            r = wp.sqrt(r2)
            cos_s = wp.dot(n, l) / r
            cos_l = (lz - p[2]) / r
            if cos_s > 0.0 and cos_l > 0.0 and taper > 0.0 and light_on(scene, k) > 0.0:
                e += scene.light_i * cos_s * cos_l / (r2 + LIGHT_SOFT) * taper
    return e


@wp.func
def corner_occlusion(scene: Scene, face: int, p: wp.vec3) -> float:
    """1 - 0.5 * sum(exp(-d / AO_RADIUS)) over the faces meeting this one, ``d`` the distance
    to their corner: half the hemisphere is hidden right at a right-angled corner. Off for
    untextured (flat) scenes, whose faces stay uniform. With a junction the main corridor's
    end is open (no corner there) and the cross corridor's box gives the corners of its
    faces."""
    if scene.textured == 0:
        return 1.0
    h = float(scene.height)
    x0 = float(0.0)
    x1 = float(scene.length)
    y0 = -float(scene.width) * 0.5
    y1 = float(scene.width) * 0.5
    open_lo = float(0.0)  # 1 where a box face along X is an opening, not a wall
    open_hi = float(0.0)
    if scene.junction != 0:
        if face >= 6 or float(p[0]) > x1:
            x0 = x1
            x1 = float(scene.jx1)
            y0 = float(scene.jy0)
            y1 = float(scene.jy1)
            open_lo = 1.0
        else:
            open_hi = 1.0
    a = float(0.0)
    ex = (1.0 - open_hi) * wp.exp(-(x1 - p[0]) / AO_RADIUS) + (1.0 - open_lo) * wp.exp(-(p[0] - x0) / AO_RADIUS)
    ey = wp.exp(-(y1 - p[1]) / AO_RADIUS) + wp.exp(-(p[1] - y0) / AO_RADIUS)
    ez = wp.exp(-p[2] / AO_RADIUS) + wp.exp(-(h - p[2]) / AO_RADIUS)
    if face <= 1 or face >= 8:
        a = ez + ex
    elif face <= 3:
        a = ey + ex
    else:
        a = ey + ez
    return wp.max(1.0 - 0.5 * a, 0.2)


@wp.func
def wall_albedo(scene: Scene, side: int, a: wp.float64, b: wp.float64) -> wp.vec3:
    """Albedo of a side wall at (a, b) = (X along the corridor, Z up)."""
    if scene.textured == 0:
        return scene.wall_c
    s = scene.seed * 7 + side * 3
    fw = scene.frame_w
    for i in range(scene.n_doors):
        dd = scene.doors[i]
        if dd[1] - fw > a:
            break  # doors are sorted by their start along X
        if int(dd[0]) == side:
            if a >= dd[1] - fw and a <= dd[2] + fw and b <= dd[3] + fw:
                if a >= dd[1] and a <= dd[2] and b <= dd[3]:
                    # the door leaf
                    c = scene.door_c * (1.0 + 0.1 * (hash3(i, side, scene.seed) - 0.5))
                    if scene.wood != 0:
                        g = fbm(a * wp.float64(40.0), b * wp.float64(1.5), s + i)
                        c = c * (0.85 + 0.3 * g)
                    else:
                        c = c * (0.97 + 0.06 * vnoise(a * wp.float64(30.0), b * wp.float64(30.0), s + i))
                    hx = dd[2] - wp.float64(0.09)
                    if hash3(i, 5, scene.seed) < 0.5:
                        hx = dd[1] + wp.float64(0.05)
                    if a >= hx and a <= hx + wp.float64(0.04) and b >= wp.float64(0.98) and b <= wp.float64(1.06):
                        c = scene.handle_c
                    return c
                return scene.frame_c
    if b <= scene.skirt_h:
        return scene.skirt_c * (0.95 + 0.1 * vnoise(a * wp.float64(20.0), b * wp.float64(20.0), s + 101))
    g = 1.0 + scene.wall_noise * (fbm(a * wp.float64(3.0), b * wp.float64(3.0), s + 7) - 0.5)
    g = g + 0.5 * scene.wall_noise * (vnoise(a * wp.float64(90.0), b * wp.float64(90.0), s + 9) - 0.5)
    return scene.wall_c * g


@wp.func
def end_albedo(scene: Scene, face: int, a: wp.float64, b: wp.float64) -> wp.vec3:
    """Albedo of an end wall at (a, b) = (Y across, Z up)."""
    if scene.textured == 0:
        return scene.end_c
    s = scene.seed * 11 + face
    hw = scene.end_door_w * F64_HALF
    fw = scene.frame_w
    if face == 4 and hw > F64_ZERO:
        if wp.abs(a) <= hw + fw and b <= scene.end_door_h + fw:
            if wp.abs(a) <= hw and b <= scene.end_door_h:
                c = scene.door_c
                if wp.abs(a) < wp.float64(0.006):
                    c = scene.frame_c * 0.6  # the gap of a double door
                if wp.abs(wp.abs(a) - wp.float64(0.06)) < wp.float64(0.02) and wp.abs(b - wp.float64(1.0)) < wp.float64(0.1):
                    c = scene.handle_c
                return c * (0.95 + 0.1 * vnoise(a * wp.float64(30.0), b * wp.float64(30.0), s))
            return scene.frame_c
    if b <= scene.skirt_h:
        return scene.skirt_c
    return scene.end_c * (1.0 + scene.wall_noise * (fbm(a * wp.float64(3.0), b * wp.float64(3.0), s + 3) - 0.5))


@wp.func
def floor_albedo(scene: Scene, x: wp.float64, y: wp.float64) -> wp.vec3:
    if scene.textured == 0:
        return scene.floor_a
    u = x + scene.tile_off_x
    w = y + scene.tile_off_y
    cu = wp.floor(u / scene.tile)
    cw = wp.floor(w / scene.tile)
    fu = u - cu * scene.tile
    fw = w - cw * scene.tile
    g = scene.grout
    if fu < g or fu > scene.tile - g or fw < g or fw > scene.tile - g:
        return scene.grout_c * (0.9 + 0.2 * vnoise(x * wp.float64(60.0), y * wp.float64(60.0), scene.seed + 5))
    iu = int(cu)
    iw = int(cw)
    c = scene.floor_a
    if scene.checker != 0 and ((iu + iw) & 1) == 1:
        c = scene.floor_b
    c = c * (1.0 + scene.tile_var * (hash3(iu, iw, scene.seed + 77) - 0.5))
    sp = fbm(x * wp.float64(25.0), y * wp.float64(25.0), scene.seed + 13 + iu * 5 + iw)
    c = c * (1.0 + scene.speckle * (sp - 0.5))
    return c


@wp.func
def ceiling_albedo(scene: Scene, x: wp.float64, y: wp.float64) -> wp.vec3:
    if scene.textured == 0:
        return scene.ceil_c
    u = x - scene.light_x0 + scene.ceil_tile * F64_HALF
    w = y + scene.ceil_tile * F64_HALF
    fu = u - wp.floor(u / scene.ceil_tile) * scene.ceil_tile
    fw = w - wp.floor(w / scene.ceil_tile) * scene.ceil_tile
    t = scene.tbar_w * F64_HALF
    if fu < t or fu > scene.ceil_tile - t or fw < t or fw > scene.ceil_tile - t:
        return scene.tbar_c
    return scene.ceil_c * (0.94 + 0.12 * fbm(x * wp.float64(40.0), y * wp.float64(40.0), scene.seed + 3))


@wp.func
def box_exit(o: wp.vec3d, d: wp.vec3d, x0: wp.float64, x1: wp.float64, y0: wp.float64, y1: wp.float64,
             h: wp.float64) -> wp.vec2d:
    """(t, face) where the ray o + t d leaves the box through one of the planes it moves
    towards (face codes 0..5 as the main corridor's); o inside the box, or outside it but
    on a ray that is inside before it leaves. Face -1: the ray does not move."""
    t = F64_BIG
    face = wp.float64(-1.0)
    if d[1] > F64_ZERO:
        tt = (y1 - o[1]) / d[1]
        if tt < t:
            t = tt
            face = wp.float64(0.0)
    if d[1] < F64_ZERO:
        tt = (y0 - o[1]) / d[1]
        if tt < t:
            t = tt
            face = wp.float64(1.0)
    if d[2] < F64_ZERO:
        tt = -o[2] / d[2]
        if tt < t:
            t = tt
            face = wp.float64(2.0)
    if d[2] > F64_ZERO:
        tt = (h - o[2]) / d[2]
        if tt < t:
            t = tt
            face = wp.float64(3.0)
    if d[0] > F64_ZERO:
        tt = (x1 - o[0]) / d[0]
        if tt < t:
            t = tt
            face = wp.float64(4.0)
    if d[0] < F64_ZERO:
        tt = (x0 - o[0]) / d[0]
        if tt < t:
            t = tt
            face = wp.float64(5.0)
    return wp.vec2d(t, face)


@wp.func
def cross_face(f: int) -> int:
    """A face code of the cross corridor's box (0..5 as from :func:`box_exit`) as a scene face."""
    if f == 0:
        return 8
    if f == 1:
        return 9
    if f == 4:
        return 6
    if f == 5:
        return 7
    return f


@wp.func
def hit(scene: Scene, o: wp.vec3d, d: wp.vec3d) -> wp.vec2d:
    """(t, scene face) of the first surface along the ray: the main corridor's box, and with a
    junction the cross corridor's box, a ray passing the opening at X = length continuing
    from one into the other."""
    hw = scene.width * F64_HALF
    L = scene.length
    if scene.junction == 0 or o[0] <= L:
        r = box_exit(o, d, F64_ZERO, L, -hw, hw, scene.height)
        if scene.junction == 0 or int(r[1]) != 4:
            return r
        q = box_exit(o, d, L, scene.jx1, scene.jy0, scene.jy1, scene.height)
        return wp.vec2d(q[0], wp.float64(cross_face(int(q[1]))))
    q = box_exit(o, d, L, scene.jx1, scene.jy0, scene.jy1, scene.height)
    f = int(q[1])
    if f == 5:
        py = o[1] + q[0] * d[1]
        if wp.abs(py) <= hw:
            return box_exit(o, d, F64_ZERO, L, -hw, hw, scene.height)
    return wp.vec2d(q[0], wp.float64(cross_face(f)))


@wp.func
def face_normal(face: int) -> wp.vec3:
    if face == 0 or face == 8:
        return wp.vec3(0.0, -1.0, 0.0)
    if face == 1 or face == 9:
        return wp.vec3(0.0, 1.0, 0.0)
    if face == 2:
        return wp.vec3(0.0, 0.0, 1.0)
    if face == 3:
        return wp.vec3(0.0, 0.0, -1.0)
    if face == 4 or face == 6:
        return wp.vec3(-1.0, 0.0, 0.0)
    return wp.vec3(1.0, 0.0, 0.0)


@wp.func
def trace(scene: Scene, o: wp.vec3d, d: wp.vec3d) -> wp.vec3:
    """Linear radiance seen along the ray o + t d (o inside the corridor)."""
    r = hit(scene, o, d)
    t = r[0]
    face = int(r[1])
    if face < 0:
        return wp.vec3(0.0, 0.0, 0.0)
    p = o + t * d
    pf = wp.vec3(float(p[0]), float(p[1]), float(p[2]))
    n = face_normal(face)
    alb = wp.vec3(0.0, 0.0, 0.0)
    emit = wp.vec3(0.0, 0.0, 0.0)
    extra = float(0.0)
    if face == 0:
        alb = wall_albedo(scene, 1, p[0], p[2])
    elif face == 1:
        alb = wall_albedo(scene, -1, p[0], p[2])
    elif face == 2:
        alb = floor_albedo(scene, p[0], p[1])
        if scene.gloss > 0.0 and scene.textured != 0:
            # mirror image of the light panels in a glossy floor
            if d[2] < F64_ZERO:
                s = scene.height / (-d[2])
                qx = p[0] + s * d[0]
                qy = p[1] + s * d[1]
                if qx > F64_ZERO and qx < scene.length and wp.abs(qy) < scene.width * F64_HALF:
                    emit = scene.light_c * (scene.gloss * panel_soft(scene, qx, qy))
    elif face == 3:
        extra = scene.ceil_bounce
        lp = light_panel(scene, p[0], p[1], F64_ZERO)
        if lp == 1:
            emit = scene.light_c
            alb = wp.vec3(0.0, 0.0, 0.0)
        elif lp == 2:
            alb = wp.vec3(0.45, 0.45, 0.45)  # an unlit diffuser
        elif light_panel(scene, p[0], p[1], wp.float64(0.025)) != 0 and scene.textured != 0:
            alb = scene.tbar_c
        else:
            alb = ceiling_albedo(scene, p[0], p[1])
    elif face == 4 or face == 5 or face == 6:
        alb = end_albedo(scene, face, p[1], p[2])  # only face 4 has the double door
    elif face == 7:
        alb = wall_albedo(scene, 2, p[1], p[2])  # side codes other than +-1 have no doors
    else:
        alb = wall_albedo(scene, face - 5, p[0], p[2])
    # indirect light is occluded near the corridor's inner corners (ambient occlusion);
    # direct light is not (every panel sees every point of the box)
    e = illuminance(scene, pf, n) + (scene.ambient + extra) * corner_occlusion(scene, face, pf)
    rad = alb * e + emit
    if scene.falloff > 0.0:
        dist = float(t * wp.length(d)) / scene.falloff
        rad = rad / (1.0 + dist * dist)
    return rad


@wp.func
def pixel_radiance(scene: Scene, view: View, u: int, v: int) -> wp.vec3:
    acc = wp.vec3(0.0, 0.0, 0.0)
    ns = view.ss * view.ss
    for s in range(ns):
        off = sample_offset(s, view.ss)
        xd = (wp.float64(u) + off[0] - view.cx) / view.fx
        yd = (wp.float64(v) + off[1] - view.cy) / view.fy
        if view.k1 != F64_ZERO or view.k2 != F64_ZERO:
            sc = undistort_scale(wp.sqrt(xd * xd + yd * yd), view.k1, view.k2)
            xd = xd * sc
            yd = yd * sc
        d = view.R_wc * wp.vec3d(xd, yd, F64_ONE)
        acc += trace(scene, view.C, d)
    acc = acc * (view.exposure / float(ns))
    if view.vignette > 0.0:
        rx = float((wp.float64(u) - view.cx) / view.fx)
        ry = float((wp.float64(v) - view.cy) / view.fy)
        acc = acc / (1.0 + view.vignette * (rx * rx + ry * ry))
    return acc


@wp.func
def encode(view: View, c: float, state: wp.uint32) -> wp.uint8:
    """Linear value -> gamma-encoded, gained, noisy, rounded grey level."""
    g = 255.0 * view.gain * wp.pow(wp.max(c, 0.0), view.inv_gamma)
    if view.noise > 0.0:
        g += view.noise * wp.randn(state)
    return wp.uint8(wp.clamp(wp.floor(g + 0.5), 0.0, 255.0))


@wp.func
def write_bgr(view: View, rgb: wp.vec3, out: wp.array3d(dtype=wp.uint8), v: int, u: int):
    state = wp.rand_init(view.noise_seed, v * out.shape[1] + u)
    out[v, u, 2] = encode(view, rgb[0], state)
    state = wp.rand_init(view.noise_seed, v * out.shape[1] + u + out.shape[0] * out.shape[1])
    out[v, u, 1] = encode(view, rgb[1], state)
    state = wp.rand_init(view.noise_seed, v * out.shape[1] + u + 2 * out.shape[0] * out.shape[1])
    out[v, u, 0] = encode(view, rgb[2], state)


# ----------------------------------------------------------------------------- kernels


@wp.kernel
def render_bgr8(scene: Scene, view: View, out: wp.array3d(dtype=wp.uint8)):
    """The whole frame in one launch: rays, shading, exposure, gamma, noise, BGR uint8."""
    v, u = wp.tid()
    write_bgr(view, pixel_radiance(scene, view, u, v), out, v, u)


@wp.kernel
def render_linear(scene: Scene, view: View, out: wp.array3d(dtype=wp.float32)):
    """Linear (exposed, vignetted) radiance, RGB float32, for the optical effects."""
    v, u = wp.tid()
    c = pixel_radiance(scene, view, u, v)
    out[v, u, 0] = c[0]
    out[v, u, 1] = c[1]
    out[v, u, 2] = c[2]


@wp.kernel
def finish_bgr8(view: View, src: wp.array3d(dtype=wp.float32), out: wp.array3d(dtype=wp.uint8)):
    """Linear RGB float32 -> gamma, gain, noise, BGR uint8 (the tail of ``render_bgr8``)."""
    v, u = wp.tid()
    write_bgr(view, wp.vec3(src[v, u, 0], src[v, u, 1], src[v, u, 2]), out, v, u)


@wp.kernel
def blur_rows(src: wp.array3d(dtype=wp.float32), weights: wp.array(dtype=wp.float32), radius: int,
              dst: wp.array3d(dtype=wp.float32)):
    """Horizontal 1-D filter, replicated border."""
    y, x, c = wp.tid()
    w = src.shape[1]
    acc = float(0.0)
    for k in range(-radius, radius + 1):
        acc += weights[k + radius] * src[y, wp.clamp(x + k, 0, w - 1), c]
    dst[y, x, c] = acc


@wp.kernel
def blur_cols(src: wp.array3d(dtype=wp.float32), weights: wp.array(dtype=wp.float32), radius: int,
              dst: wp.array3d(dtype=wp.float32)):
    """Vertical 1-D filter, replicated border."""
    y, x, c = wp.tid()
    h = src.shape[0]
    acc = float(0.0)
    for k in range(-radius, radius + 1):
        acc += weights[k + radius] * src[wp.clamp(y + k, 0, h - 1), x, c]
    dst[y, x, c] = acc


@wp.func
def bilinear(src: wp.array3d(dtype=wp.float32), x: float, y: float, c: int) -> float:
    h = src.shape[0]
    w = src.shape[1]
    x = wp.clamp(x, 0.0, float(w - 1))
    y = wp.clamp(y, 0.0, float(h - 1))
    x0 = int(wp.floor(x))
    y0 = int(wp.floor(y))
    x1 = wp.min(x0 + 1, w - 1)
    y1 = wp.min(y0 + 1, h - 1)
    tx = x - float(x0)
    ty = y - float(y0)
    top = wp.lerp(src[y0, x0, c], src[y0, x1, c], tx)
    bot = wp.lerp(src[y1, x0, c], src[y1, x1, c], tx)
    return wp.lerp(top, bot, ty)


@wp.kernel
def motion_blur(src: wp.array3d(dtype=wp.float32), dx: float, dy: float, taps: int,
                dst: wp.array3d(dtype=wp.float32)):
    """Mean over ``taps`` bilinear samples on the segment centre +- (dx, dy) / 2 (centred,
    so that blur does not shift edges)."""
    y, x, c = wp.tid()
    acc = float(0.0)
    for i in range(taps):
        f = 0.0
        if taps > 1:
            f = float(i) / float(taps - 1) - 0.5
        acc += bilinear(src, float(x) + f * dx, float(y) + f * dy, c)
    dst[y, x, c] = acc / float(taps)


@wp.kernel
def bright_pass(src: wp.array3d(dtype=wp.float32), threshold: float, dst: wp.array3d(dtype=wp.float32)):
    y, x, c = wp.tid()
    dst[y, x, c] = wp.max(src[y, x, c] - threshold, 0.0)


@wp.kernel
def add_scaled(dst: wp.array3d(dtype=wp.float32), src: wp.array3d(dtype=wp.float32), scale: float):
    y, x, c = wp.tid()
    dst[y, x, c] = dst[y, x, c] + scale * src[y, x, c]

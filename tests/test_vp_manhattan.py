"""The forward VP with a camera (the Manhattan step of :func:`vpaccel.vp.vp_robust`) near
corridor ends, T-junctions and door frames.

Frames rendered at the poses of the flight diagnosis (``bench/results/fly-wrong-vp-poses-
2026-12-15.json``: the thesis's corridor, 15 m with a T-junction, image noise sigma 2, the
detector's default preset unscaled), where ``detect`` found a VP 0.14-0.8 rad off, often with
confidence 0.4-0.96: now within 3 px of the renderer's exact VP, or a confidence under 0.2
(``bench/manhattan_frames.py`` shows the steps). And the same failure built from exact lines.
"""

import math

import numpy as np
import pytest

from vpaccel.camera import Camera, Pose
from vpaccel.vp import vp_robust

#: (size, corridor seed, frame index k = noise seed, x, y, z, yaw, pitch) of the 31 frames.
POSES = [
    ("256x144", 0, 27, 7.75, -0.2756935732869392, 1.0464012391313122, 0.02287464938979933, -0.047163463488647896),
    ("256x144", 0, 28, 8.0, 0.1315318636960442, 0.9031983459047144, 0.051590200471285624, 0.001275872326207808),
    ("256x144", 0, 29, 8.25, 0.25746253247820367, 0.913216499344815, 0.06826345592247665, -0.04333099912328986),
    ("256x144", 0, 33, 9.25, 0.18582646554766663, 1.0120951904012372, -0.0423157571137579, -0.008710365731910731),
    ("256x144", 0, 34, 9.5, 0.19087258258254625, 1.0253012924839509, 0.09181552853948846, -0.013059558890831914),
    ("256x144", 0, 35, 9.75, 0.031566906312772314, 1.0187848403226338, 0.069658241655012, -0.03545264618134683),
    ("256x144", 0, 36, 10.0, -0.056093797951124014, 1.0819917923324596, -0.09138662228635917, 0.0322706280181502),
    ("256x144", 0, 39, 10.75, 0.2662808561652545, 0.9253634204522496, 0.07295565908015483, -0.04405358483996616),
    ("256x144", 0, 40, 11.0, -0.07153769501346635, 0.9859548122357153, -0.002230090633307147, 0.04764623219360446),
    ("256x144", 1, 0, 1.0, 0.00709297482015403, 1.0900927392651871, -0.07116807745607326, 0.04486494471372439),
    ("256x144", 1, 23, 6.75, -0.06224630266980813, 0.9011649190215962, -0.047501057449979706, -0.007881118577104475),
    ("256x144", 2, 37, 10.25, -0.2294246382729122, 1.093556966032746, 0.08878215328541739, -0.025533990430736654),
    ("256x144", 2, 38, 10.5, 0.08446911570115845, 0.9720195065532172, 0.0394646689011168, -0.04130838998522466),
    ("256x144", 2, 39, 10.75, -0.018020471876143862, 1.0176981607380189, 0.025295147184936556, 0.019279547417156317),
    ("256x144", 3, 7, 2.75, -0.28179239540251727, 1.0413930191311247, -0.02515123330430584, -0.04091472864957422),
    ("256x144", 3, 18, 5.5, 0.1722196282732626, 1.057983495217711, -0.08918124842580695, -0.013071369390558009),
    ("256x144", 3, 38, 10.5, -0.22438868909093362, 0.9830329225766707, 0.03363148820679404, 0.03847149824854089),
    ("256x144", 3, 40, 11.0, -0.2681821950849469, 1.0176586311711584, -0.06521773012234128, 0.026783026216542882),
    ("256x144", 4, 11, 3.75, -0.08291096405885448, 0.934145963889255, -0.05572966802884256, 0.04625074113263784),
    ("256x144", 4, 12, 4.0, 0.2305338309790687, 0.9764583652389559, 0.04789464862700879, -0.04580319628187295),
    ("256x144", 4, 15, 4.75, -0.00018435568080199527, 1.0911957860037453, 0.08063911767014761, -0.01049894897398651),
    ("256x144", 4, 16, 5.0, -0.11558524816257865, 1.0614095872270077, -0.0785056820261437, -0.010781108630338002),
    ("256x144", 4, 19, 5.75, -0.2571490667548701, 1.0400174641045627, 0.005345091193211277, 0.020464786444001543),
    ("256x144", 4, 28, 8.0, 0.24426830958395368, 1.062507925995636, 0.06432067735226477, 0.013114986305561016),
    ("256x144", 4, 30, 8.5, -0.081732944946562, 1.010111892707267, 0.0697089676255972, -0.015859350793624404),
    ("256x144", 5, 7, 2.75, 0.22331728081460095, 0.9037034435340422, 0.041499113467435456, -0.04988003164131714),
    ("256x144", 5, 34, 9.5, 0.06056842164017817, 1.0772150322860707, -0.03009923846543376, -0.013359520109361776),
    ("256x144", 5, 36, 10.0, -0.07457997511217304, 1.0413548408947846, -0.03167319800516602, 0.032400179864284284),
    ("576x324", 0, 27, 7.75, -0.2756935732869392, 1.0464012391313122, 0.02287464938979933, -0.047163463488647896),
    ("576x324", 5, 4, 2.0, -0.0645572013991331, 0.9986046037463485, 0.03533787036621322, -0.043919728704194395),
    ("576x324", 5, 32, 9.0, 0.11838808941528067, 0.9011425379855836, -0.09218689334883712, -0.03509616891844505),
]


@pytest.fixture(scope="module")
def detections():
    """``(pixel error, confidence)`` of ``detect`` on each frame of :data:`POSES` against the
    renderer's exact VP (rendered once for the module)."""
    from vpaccel.detector import Detector
    from vpaccel.sim import Effects, Renderer, ground_truth
    from vpaccel.sim.world import corridor_preset

    out, tools, cors = [], {}, {}
    for res, seed, k, x, y, z, yaw, pitch in POSES:
        w, h = map(int, res.split("x"))
        if res not in tools:
            cam = Camera.ardrone2(w, h)
            tools[res] = (cam, Renderer(cam, device="cpu", supersample=1),
                          Detector((h, w, 3), device="cpu", preset="default", camera=cam))
        cam, ren, det = tools[res]
        if seed not in cors:
            cors[seed] = corridor_preset("thesis", seed=seed, length=15.0, junction="t")
        pose = Pose(x=x, y=y, z=z, yaw=yaw, pitch=pitch)
        d = det.detect(ren.render(cors[seed], pose, effects=Effects(noise_sigma=2.0, noise_seed=k)).image)
        vt = ground_truth(cors[seed], cam, pose).vp
        px = math.inf if d.vp is None else math.hypot(d.vp[0] - vt[0], d.vp[1] - vt[1])
        out.append((px, d.confidence))
    return out


@pytest.mark.parametrize("i", range(len(POSES)), ids=[f"{p[0]}-s{p[1]}-k{p[2]}" for p in POSES])
def test_flight_frames_forward_vp_right_or_not_trusted(detections, i):
    px, conf = detections[i]
    assert px < 3.0 or conf < 0.2, (POSES[i], px, conf)


def test_most_flight_frames_are_right(detections):
    """Not only untrusted: at most 2 of the 31 frames miss the VP by 3 px (their confidence is
    under 0.2: the test above); before, all 31 missed it by 0.05 rad or more."""
    assert sum(px >= 3.0 for px, _ in detections) <= 2


# ----------------------------------------------------------------------------- exact lines


def _line(p, q):
    l = np.cross([p[0], p[1], 1.0], [q[0], q[1], 1.0])
    return l / math.hypot(l[0], l[1])


def _door_edge_scene():
    """Exact lines of an upright camera in a corridor (256x144, the AR.Drone's lens): the
    four floor-boundary segments (two per side, a skirting's two edges), a door frame's
    near vertical edge in six collinear pieces (strong: it crosses the whole image), two far
    verticals and two horizontal far-wall edges. The door edge crosses the left floor
    boundary's extension far from the VP: the greedy dominant VPs find that crossing first
    and it takes the left boundary's lines."""
    cam = Camera.ardrone2(256, 144)
    K = cam.K

    def vp_of(d):
        v = K @ np.asarray(d, float)
        return v[:2] / v[2]

    fwd, vert, lat = vp_of([0.03, 0.05, 1.0]), vp_of([0.0, 1.0, -0.05]), vp_of([1.0, 0.0, -0.03])
    lines, votes, pts = [], [], []

    def seg(p, q, w):
        lines.append(_line(p, q))
        votes.append(w)
        pts.append(((p[0] + q[0]) / 2, (p[1] + q[1]) / 2))

    def toward(p, v, length, w):
        d = np.asarray(v) - np.asarray(p)
        seg(tuple(p), tuple(np.asarray(p) + length * d / np.linalg.norm(d)), w)

    for x0, y0 in [(40.0, 143.0), (42.0, 141.0), (230.0, 143.0), (228.0, 141.0)]:
        seg((x0, y0), (x0 + 0.55 * (fwd[0] - x0), y0 + 0.55 * (fwd[1] - y0)), 40.0)
    for j in range(6):
        toward((200.0, 5.0 + 22 * j), vert, 17.0, 45.0)
    toward((100.0, 50.0), vert, 50.0, 20.0)
    toward((160.0, 55.0), vert, 40.0, 20.0)
    toward((110.0, 50.0), lat, 40.0, 20.0)
    toward((110.0, 98.0), lat, 40.0, 20.0)
    return K, np.array(lines), np.array(votes), np.array(pts), fwd


def test_door_edge_crossing_does_not_take_the_forward_vp():
    K, lines, votes, pts, fwd = _door_edge_scene()
    est = vp_robust(lines, votes, points=pts, camera=K, image_shape=(144, 256), max_pair_lines=48)
    # the crossing is the first dominant VP, far up at the door edge
    first = est.info["dominant"][0][0]
    assert math.hypot(first[0] / first[2] - fwd[0], first[1] / first[2] - fwd[1]) > 50
    assert est.vp is not None and math.hypot(est.vp[0] - fwd[0], est.vp[1] - fwd[1]) < 1e-6
    assert est.inliers[:4].all() and not est.inliers[4:].any()
    again = vp_robust(lines, votes, points=pts, camera=K, image_shape=(144, 256), max_pair_lines=48)
    assert again.vp == est.vp  # deterministic


# ----------------------------------------------------------------------------- tie-break


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    i, j = [a for a in range(3) if a != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _triplet(score, R, pair=0):
    return (score, pair, R[:, 2], R[:, 0], R[:, 1])  # forward, lateral, vertical


def test_tie_goes_to_the_upright_triplet_not_to_the_heading():
    from vpaccel.vp import TRIPLET_TIE, _break_tie

    level, pitched = _triplet(1.0, np.eye(3), 0), _triplet(1.0, _rot(0, 35.0), 1)
    assert _break_tie([pitched, level], TRIPLET_TIE)[1] == 0
    assert _break_tie([level, pitched], TRIPLET_TIE)[1] == 0
    # a few degrees of pitch decide a tie...
    assert _break_tie([_triplet(1.0, _rot(0, 6.0), 1), _triplet(0.99, _rot(0, 1.0), 2)], TRIPLET_TIE)[1] == 2
    # ...the heading does not: yawed 25 degrees and upright, the better score wins
    yawed = _triplet(1.0, _rot(1, 25.0), 3)
    assert _break_tie([_triplet(0.997, np.eye(3), 0), yawed], TRIPLET_TIE)[1] == 3


def test_tilted_best_gives_way_only_to_a_close_upright_triplet():
    from vpaccel.vp import MAX_TILT_DEG, TILTED_MARGIN, TRIPLET_TIE, _break_tie

    tilted = _triplet(1.0, _rot(0, MAX_TILT_DEG + 10.0), 1)
    close = _triplet(1.0 - 0.5 * TILTED_MARGIN, np.eye(3), 0)
    far = _triplet(1.0 - 1.5 * TILTED_MARGIN, np.eye(3), 2)
    assert _break_tie([tilted, close], TRIPLET_TIE)[1] == 0
    assert _break_tie([tilted, far], TRIPLET_TIE)[1] == 1
    assert _break_tie([tilted], TRIPLET_TIE)[1] == 1  # alone, a tilted camera is still served

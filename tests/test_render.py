"""The corridor renderer: exact ground truth against an independent projection (scipy
rotations + cv2.projectPoints + an SVD line fit), rendered edges where the truth says,
determinism per seed, CPU vs CUDA, each imaging effect, sequences and video files."""

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vpaccel.camera import Camera, Pose
from vpaccel.sim import (
    LINE_NAMES,
    Corridor,
    Effects,
    Renderer,
    exposure_schedule,
    forward_flight,
    ground_truth,
    jpeg_roundtrip,
    render_frame,
    render_sequence,
    sideways_sweep,
    write_video,
)

FLAT = Corridor(textured=False, lights=False, falloff=0.0, ambient=1.0, seed=8)  # good wall contrast
LINEAR = Effects(gamma=1.0)
# dark enough that even the light panels (emitted radiance 2.6) stay below white
UNCLIPPED = Effects(gamma=1.0, exposure=0.35)


def random_pose(rng, corridor=Corridor(), spread=0.25):
    return Pose(
        x=float(rng.uniform(0.5, corridor.length - 5)),
        y=float(rng.uniform(-0.6, 0.6) * corridor.width / 1.5),
        z=float(rng.uniform(0.2, corridor.height - 0.2)),
        yaw=float(rng.uniform(-spread, spread)),
        pitch=float(rng.uniform(-spread, spread)),
        roll=float(rng.uniform(-spread, spread)),
    )


def independent_projection(cam, pose, pts, dist=False):
    """K [R | t] with R from scipy's Z-Y-X Euler angles, through cv2.projectPoints."""
    r_wb = Rotation.from_euler("ZYX", [pose.yaw, pose.pitch, pose.roll]).as_matrix()
    r = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], float) @ r_wb.T
    t = -r @ np.array([pose.x, pose.y, pose.z])
    k = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]], float)
    d = np.array([cam.k1, cam.k2, 0, 0, 0], float) if dist else np.zeros(5)
    uv, _ = cv2.projectPoints(np.asarray(pts, float).reshape(-1, 1, 3), cv2.Rodrigues(r)[0], t, k, d)
    return uv.reshape(-1, 2), (np.asarray(pts, float) - [pose.x, pose.y, pose.z]) @ r.T


def edge_points(corridor, pose, name, n=200, dist=False, cam=None):
    """Projections of points sampled on a boundary edge in front of the camera."""
    hw = corridor.width / 2
    y = hw if name.endswith("left") else -hw
    z = 0.0 if name.startswith("floor") else corridor.height
    xs = np.linspace(0.0, corridor.length, n)
    pts = np.stack([xs, np.full(n, y), np.full(n, z)], axis=1)
    uv, pc = independent_projection(cam, pose, pts, dist=dist)
    return uv[pc[:, 2] > 0.05]


def fit_line(uv):
    """Total-least-squares line (a, b, c), a^2 + b^2 = 1, by SVD."""
    m = uv.mean(axis=0)
    _, _, vt = np.linalg.svd(uv - m)
    n = vt[1]
    return np.array([n[0], n[1], -n @ m])


def same_line(l1, l2):
    s = 1.0 if np.dot(l1[:2], l2[:2]) > 0 else -1.0
    return np.abs(l1 - s * l2).max()


# ----------------------------------------------------------------------------- exact ground truth


@pytest.mark.parametrize("width,height", [(576, 324), (1280, 720), (97, 55)])
def test_ground_truth_is_exact(rng, width, height):
    cam = Camera.ardrone2(width, height)
    cor = Corridor(width=1.5, height=2.5, length=30.0)
    for _ in range(10):
        pose = random_pose(rng, cor)
        gt = ground_truth(cor, cam, pose)
        np.testing.assert_array_equal(gt.K, cam.K)
        fitted = []
        for name, line in zip(LINE_NAMES, gt.lines):
            assert line[0] ** 2 + line[1] ** 2 == pytest.approx(1.0, abs=1e-14)
            uv = edge_points(cor, pose, name, cam=cam)
            # every independently projected edge point lies on the stated line
            assert np.abs(uv @ line[:2] + line[2]).max() < 1e-6
            fl = fit_line(uv)
            fitted.append(fl)
            scale = max(1.0, np.abs(uv).max())
            assert same_line(fl, line) * scale < 1e-6
        # the VP is where the independently projected edges meet
        for i, j in ((0, 1), (0, 2), (1, 3), (2, 3)):
            h = np.cross(fitted[i], fitted[j])
            np.testing.assert_allclose(h[:2] / h[2], gt.vp, atol=1e-6, rtol=1e-9)
        # and the limit of far points along the corridor
        far, _ = independent_projection(cam, pose, [[pose.x + 1e8, pose.y, pose.z]])
        np.testing.assert_allclose(far[0], gt.vp, atol=1e-4)
        assert gt.vp_ahead
        # the horizon holds the VP and the vanishing point of the lateral direction
        side = cam.vanishing_point_h([0.0, 1.0, 0.0], pose)
        assert abs(gt.horizon @ [*gt.vp, 1.0]) < 1e-6
        assert abs(gt.horizon @ side) / abs(side[2]) < 1e-6 * max(1.0, abs(side[0] / side[2]) / 1e3)


def test_ground_truth_segments(rng):
    cam = Camera.ardrone2(576, 324)
    cor = Corridor(length=20.0)
    pose = random_pose(rng, cor)
    gt = ground_truth(cor, cam, pose)
    for name, line, seg in zip(LINE_NAMES, gt.lines, gt.segments):
        assert np.abs(seg @ line[:2] + line[2]).max() < 1e-8
        far = edge_points(cor, pose, name, n=2, cam=cam)[-1]  # the point on the end wall
        np.testing.assert_allclose(seg[1], far, atol=1e-8)


def test_ground_truth_with_distortion():
    cam = Camera.ardrone2(320, 180, k1=-0.2, k2=0.04)
    pose = Pose(x=3.0, y=0.2, z=1.1, yaw=0.15, pitch=-0.05, roll=0.03)
    gt = ground_truth(Corridor(), cam, pose)
    np.testing.assert_allclose(gt.vp_distorted, cam.distort(gt.vp)[0])
    np.testing.assert_allclose(gt.dist, [-0.2, 0.04, 0, 0, 0])
    # lines are those of the ideal (undistorted) image
    ideal = ground_truth(Corridor(), Camera.ardrone2(320, 180), pose)
    np.testing.assert_allclose(gt.lines, ideal.lines, atol=1e-12)


def test_vp_outside_image_and_looking_back():
    cam = Camera.ardrone2(160, 90)
    gt = ground_truth(Corridor(), cam, Pose(x=5.0, z=1.0, yaw=0.9))
    assert gt.vp[0] > cam.width  # looking left puts the corridor right of the image
    back = ground_truth(Corridor(), cam, Pose(x=5.0, z=1.0, yaw=math.pi))
    assert not back.vp_ahead
    np.testing.assert_allclose(back.vp, [cam.cx, cam.cy], atol=1e-9)


# ----------------------------------------------------------------------------- rendered edges


def clip_segment(seg, w, h):
    """The part of a segment inside [0, w - 1] x [0, h - 1] (Liang-Barsky)."""
    p0, d = seg[0], seg[1] - seg[0]
    lo, hi = 0.0, 1.0
    for k, top in ((0, w - 1), (1, h - 1)):
        if d[k] == 0:
            if not 0 <= p0[k] <= top:
                return p0, p0
            continue
        a, b = (0 - p0[k]) / d[k], (top - p0[k]) / d[k]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return (p0 + lo * d, p0 + hi * d) if lo < hi else (p0, p0)


def crossings(img, gt, idx, curve=None, skip=30, half=8, min_contrast=25):
    """Sub-pixel positions where the boundary crosses scan columns (or rows), measured from
    anti-aliased coverage: in a profile across an edge between two flat colours s and e,
    sum((v - s) / (e - s)) counts the pixels on the e side. Returns measured - true."""
    a, b, c = gt.lines[idx]
    p0, p1 = gt.segments[idx]
    h, w = img.shape
    horiz = abs(b) > abs(a)
    errs = []
    for i in range(w if horiz else h):
        if curve is None:
            t = -(a * i + c) / b if horiz else -(b * i + c) / a
        else:  # a distorted boundary: interpolate its densely projected points
            cu, cv = (curve[:, 0], curve[:, 1]) if horiz else (curve[:, 1], curve[:, 0])
            order = np.argsort(cu)
            if not cu.min() < i < cu.max():
                continue
            t = np.interp(i, cu[order], cv[order])
        if not half + 2 < t < (h if horiz else w) - half - 3:
            continue
        x, y = (i, t) if horiz else (t, i)
        if math.hypot(x - gt.vp_distorted[0], y - gt.vp_distorted[1]) < skip:
            continue
        seg_len = np.linalg.norm(p1 - p0)
        s = np.dot([x - p0[0], y - p0[1]], p1 - p0) / seg_len
        if curve is None and not 3 < s < seg_len - 3:
            continue  # beyond the visible part of the edge (or at its corner with the end wall)
        k0, k1 = int(round(t)) - half, int(round(t)) + half
        prof = img[k0:k1 + 1, i] if horiz else img[i, k0:k1 + 1]
        st, en = prof[0], prof[-1]
        if abs(en - st) < min_contrast:
            continue
        frac = (prof - st) / (en - st)
        if (frac < -0.02).any() or (frac > 1.02).any():
            continue  # another edge in the profile
        errs.append((k1 + 0.5) - frac.sum() - t)
    return np.array(errs)


def test_rendered_edges_lie_on_the_true_lines(device, rng):
    """Edges of a flat-shaded corridor sit on the ground-truth lines to sub-pixel accuracy
    (this also pins the pixel-centre convention: a half-pixel shift would show as 0.5)."""
    cam = Camera.ardrone2(320, 180)
    r = Renderer(cam, device=device, supersample=3)
    n_checked = 0
    for _ in range(3):
        pose = random_pose(rng, FLAT, spread=0.15)
        pose = pose.replace(z=float(np.clip(pose.z, 0.6, 1.9)), y=float(np.clip(pose.y, -0.45, 0.45)))
        f = r.render(FLAT, pose, effects=LINEAR)
        img = f.image[..., 1].astype(np.float64)
        for k in range(4):
            e = crossings(img, f.truth, k)
            if len(e) < 15:
                continue
            n_checked += 1
            assert abs(e.mean()) < 0.02, (LINE_NAMES[k], e.mean())
            assert np.abs(e).max() < 0.3, (LINE_NAMES[k], np.abs(e).max())
    assert n_checked >= 6


def test_rendered_edges_with_distortion(device):
    cam = Camera.ardrone2(320, 180, k1=-0.18, k2=0.03)
    r = Renderer(cam, device=device, supersample=3)
    pose = Pose(x=3.0, y=0.15, z=1.0, yaw=0.08, pitch=0.04, roll=-0.05)
    f = r.render(FLAT, pose, effects=LINEAR)
    img = f.image[..., 1].astype(np.float64)
    checked = 0
    for k, name in enumerate(LINE_NAMES):
        curve = edge_points(FLAT, pose, name, n=4000, dist=True, cam=cam)
        e = crossings(img, f.truth, k, curve=curve)
        if len(e) < 15:
            continue
        checked += 1
        assert abs(e.mean()) < 0.03 and np.abs(e).max() < 0.35, (name, e.mean(), np.abs(e).max())
    assert checked >= 3


def test_textured_frame_has_edges_on_the_true_lines(rng):
    cam = Camera.ardrone2(320, 180)
    r = Renderer(cam, device="cpu", supersample=2)
    for seed in (0, 1, 2, 5):
        cor = Corridor(seed=seed)
        pose = Pose(x=float(rng.uniform(1, 8)), y=float(rng.uniform(-0.3, 0.3)), z=float(rng.uniform(0.8, 1.5)),
                    yaw=float(rng.uniform(-0.1, 0.1)))
        f = r.render(cor, pose)
        g = cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY).astype(np.float32)
        mag = np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1))
        on = []
        for seg in f.truth.segments:
            p0, p1 = clip_segment(seg, cam.width, cam.height)
            for s in np.linspace(0.02, 0.98, 200):
                x, y = p0 + s * (p1 - p0)
                if 2 <= x < cam.width - 2 and 2 <= y < cam.height - 2 and math.hypot(*(np.array([x, y]) - f.truth.vp)) > 25:
                    on.append(mag[int(round(y)) - 1:int(round(y)) + 2, int(round(x)) - 1:int(round(x)) + 2].max())
        assert len(on) > 100
        assert np.median(on) > 4 * np.median(mag), seed


# ----------------------------------------------------------------------------- determinism, devices


def test_deterministic_per_seed_and_seeds_differ():
    cam = Camera.ardrone2(160, 90)
    pose = Pose(x=2.5, y=0.1, z=1.2)
    a = render_frame(Corridor(seed=4), cam, pose, device="cpu", supersample=2).image
    b = render_frame(Corridor(seed=9), cam, pose, device="cpu", supersample=2).image
    c = render_frame(Corridor(seed=4), cam, pose, device="cpu", supersample=2).image
    np.testing.assert_array_equal(a, c)
    assert np.abs(a.astype(int) - b).mean() > 5
    assert a.shape == (90, 160, 3) and a.dtype == np.uint8


def test_warp_output_matches_numpy(device):
    import warp as wp

    cam = Camera.ardrone2(96, 54)
    r = Renderer(cam, device=device, supersample=2)
    pose = Pose(x=2.0, z=1.0)
    n = r.render(Corridor(seed=2), pose).image
    f = r.render(Corridor(seed=2), pose, output="warp")
    assert isinstance(f.image, wp.array) and f.image.device == r.device
    np.testing.assert_array_equal(f.image.numpy(), n)
    out = wp.zeros((54, 96, 3), dtype=wp.uint8, device=r.device)
    g = r.render(Corridor(seed=2), pose, out=out)
    assert g.image is out
    np.testing.assert_array_equal(out.numpy(), n)
    # numpy frames are copies: a later render does not change an earlier frame
    r.render(Corridor(seed=7), pose)
    np.testing.assert_array_equal(r.render(Corridor(seed=2), pose).image, n)


@pytest.mark.parametrize(
    "effects",
    [None, Effects(noise_sigma=4.0, noise_seed=3, exposure=1.4, vignette=0.3),
     Effects(defocus_sigma=1.5, motion_length=5.0, motion_angle=30.0, bloom=0.5)],
    ids=["plain", "sensor", "optics"],
)
def test_cpu_and_cuda_agree(cuda_device, effects):
    cam = Camera.ardrone2(576, 324, k1=-0.05)
    pose = Pose(x=3.0, y=-0.2, z=1.1, yaw=0.05, pitch=-0.03, roll=0.02)
    cor = Corridor(seed=11)
    a = Renderer(cam, device="cpu").render(cor, pose, effects=effects).image.astype(int)
    b = Renderer(cam, device=cuda_device).render(cor, pose, effects=effects).image.astype(int)
    assert np.abs(a - b).max() <= 1


# ----------------------------------------------------------------------------- effects


@pytest.fixture(scope="module")
def fx_renderer():
    return Renderer(Camera.ardrone2(192, 108), device="cpu", supersample=2)


FX_POSE = Pose(x=2.0, y=0.1, z=1.2, yaw=0.05)
FX_COR = Corridor(seed=1)


def test_gain_and_exposure_scale_linearly(fx_renderer):
    r = fx_renderer
    base = r.render(FX_COR, FX_POSE, effects=Effects(gamma=1.0)).image.astype(int)
    for eff in (Effects(gamma=1.0, gain=2.0), Effects(gamma=1.0, exposure=2.0)):
        img = r.render(FX_COR, FX_POSE, effects=eff).image.astype(int)
        ok = base < 120
        assert ok.mean() > 0.3
        assert np.abs(img[ok] - 2 * base[ok]).max() <= 1
        assert (img[base >= 128] == 255).all()  # saturates, never wraps
    # through the default tone curve (gamma 2.2) exposure 2 is a factor 2 ** (1 / 2.2)
    b22 = r.render(FX_COR, FX_POSE).image.astype(float)
    e22 = r.render(FX_COR, FX_POSE, effects=Effects(exposure=2.0)).image.astype(float)
    ok = (b22 > 20) & (b22 < 170)
    assert np.abs(e22[ok] - b22[ok] * 2 ** (1 / 2.2)).max() <= 2.0
    dark = r.render(FX_COR, FX_POSE, effects=Effects(exposure=0.25)).image
    assert dark.mean() < 0.6 * b22.mean()


def test_lights_overexpose(fx_renderer):
    img = fx_renderer.render(FX_COR, FX_POSE.replace(pitch=-0.3)).image
    assert (img.min(axis=2) == 255).mean() > 0.002  # the panels clip to white
    bright = fx_renderer.render(FX_COR, FX_POSE.replace(pitch=-0.3), effects=Effects(exposure=3.0)).image
    assert (bright.min(axis=2) == 255).mean() > 3 * (img.min(axis=2) == 255).mean()


def test_noise_has_the_stated_sigma(fx_renderer):
    r = fx_renderer
    clean = r.render(FX_COR, FX_POSE).image.astype(float)
    noisy = r.render(FX_COR, FX_POSE, effects=Effects(noise_sigma=6.0, noise_seed=1)).image.astype(float)
    again = r.render(FX_COR, FX_POSE, effects=Effects(noise_sigma=6.0, noise_seed=1)).image
    other = r.render(FX_COR, FX_POSE, effects=Effects(noise_sigma=6.0, noise_seed=2)).image
    np.testing.assert_array_equal(noisy, again)
    assert (other != again).mean() > 0.5
    ok = (clean > 30) & (clean < 225)
    d = (noisy - clean)[ok]
    assert d.std() == pytest.approx(6.0, rel=0.04)
    assert abs(d.mean()) < 0.1
    # independent per pixel and channel
    dd = noisy - clean
    assert abs(np.corrcoef(dd[:, :-1, 0].ravel(), dd[:, 1:, 0].ravel())[0, 1]) < 0.05
    assert abs(np.corrcoef(dd[..., 0].ravel(), dd[..., 1].ravel())[0, 1]) < 0.05


def test_defocus_equals_opencv_gaussian_blur(fx_renderer):
    r = fx_renderer
    sharp = r.render(FX_COR, FX_POSE, effects=UNCLIPPED).image.astype(np.float32)
    assert sharp.max() < 255  # nothing clipped, so blurring the 8-bit image is the reference
    for sigma in (0.8, 2.0):
        blurred = r.render(FX_COR, FX_POSE, effects=UNCLIPPED.replace(defocus_sigma=sigma)).image.astype(np.float32)
        k = 2 * int(math.ceil(3 * sigma)) + 1
        ref = cv2.GaussianBlur(sharp, (k, k), sigma, borderType=cv2.BORDER_REPLICATE)
        # blur(L) rounded vs blur(round(L)): at most 1 grey level apart
        assert np.abs(blurred - ref).max() <= 1.0 + 1e-3


def test_motion_blur_equals_a_centred_line_average(fx_renderer):
    r = fx_renderer
    sharp = r.render(FX_COR, FX_POSE, effects=UNCLIPPED).image.astype(np.float64)
    assert sharp.max() < 255
    length = 6.0
    img = r.render(FX_COR, FX_POSE, effects=UNCLIPPED.replace(motion_length=length)).image.astype(np.float64)
    taps = int(math.ceil(2 * length)) + 1
    xs = np.arange(sharp.shape[1], dtype=np.float64)
    ref = np.zeros_like(sharp)
    for f in np.linspace(-0.5, 0.5, taps):
        for y in range(sharp.shape[0]):
            for ch in range(3):
                ref[y, :, ch] += np.interp(xs + f * length, xs, sharp[y, :, ch])  # np.interp replicates ends
    ref /= taps
    assert np.abs(img - ref).max() <= 1.0 + 1e-6
    # vertical smear: rows change, columns of a vertical edge do not
    vert = r.render(FX_COR, FX_POSE, effects=UNCLIPPED.replace(motion_length=length, motion_angle=90.0)).image.astype(float)
    gx = lambda a: np.abs(np.diff(a, axis=1)).mean()  # noqa: E731
    gy = lambda a: np.abs(np.diff(a, axis=0)).mean()  # noqa: E731
    assert gy(vert) < 0.7 * gy(sharp) and gx(vert) > 0.8 * gx(sharp)


def test_bloom_glows_around_the_lights(fx_renderer):
    r = fx_renderer
    pose = FX_POSE.replace(pitch=-0.3)
    base = r.render(FX_COR, pose).image.astype(int)
    glow = r.render(FX_COR, pose, effects=Effects(bloom=1.0, bloom_sigma=4.0)).image.astype(int)
    assert (glow >= base - 1).all()
    assert (glow - base).max() > 20
    # the glow is near the panels: pixels far from any saturated pixel are unchanged
    sat = (base.min(axis=2) == 255).astype(np.uint8)
    far = cv2.dilate(sat, np.ones((61, 61), np.uint8)) == 0
    assert far.any() and np.abs(glow - base)[far].max() <= 1


def test_bloom_equals_opencv_reference(fx_renderer):
    r = fx_renderer
    pose = FX_POSE.replace(pitch=-0.3)
    sharp = r.render(FX_COR, pose, effects=UNCLIPPED).image.astype(np.float32) / 255.0
    assert sharp.max() < 1.0
    eff = UNCLIPPED.replace(bloom=0.5, bloom_threshold=0.5, bloom_sigma=3.0)
    got = r.render(FX_COR, pose, effects=eff).image.astype(np.float32)
    k = 2 * int(math.ceil(3 * 3.0)) + 1
    glow = cv2.GaussianBlur(np.maximum(sharp - 0.5, 0), (k, k), 3.0, borderType=cv2.BORDER_REPLICATE)
    ref = np.clip(255.0 * (sharp + 0.5 * glow), 0, 255)
    assert np.abs(got - ref).max() <= 1.5
    assert (got - 255.0 * sharp).max() > 10  # and the glow is there


def test_optical_path_matches_fused_path(fx_renderer):
    """With an optical stage that changes nothing (bloom above every value), the multi-
    launch path (linear buffer -> finish kernel) gives the one-launch frame exactly."""
    r = fx_renderer
    for eff in (Effects(), Effects(noise_sigma=3.0, noise_seed=5, exposure=1.3, vignette=0.2, gain=0.9)):
        fused = r.render(FX_COR, FX_POSE, effects=eff).image
        split = r.render(FX_COR, FX_POSE, effects=eff.replace(bloom=1.0, bloom_threshold=1e6)).image
        np.testing.assert_array_equal(split, fused)


def test_jpeg_and_vignette(fx_renderer):
    r = fx_renderer
    clean = r.render(FX_COR, FX_POSE).image
    j = r.render(FX_COR, FX_POSE, effects=Effects(jpeg_quality=30)).image
    np.testing.assert_array_equal(j, jpeg_roundtrip(clean, 30))
    err30 = np.abs(j.astype(int) - clean).mean()
    err95 = np.abs(r.render(FX_COR, FX_POSE, effects=Effects(jpeg_quality=95)).image.astype(int) - clean).mean()
    assert 0 < err95 < err30
    v = r.render(FX_COR, FX_POSE, effects=Effects(vignette=0.8, gamma=1.0)).image.astype(float)
    c = r.render(FX_COR, FX_POSE, effects=Effects(gamma=1.0)).image.astype(float)
    cam = r.camera
    rr = ((cam.width - 1) / 2 / cam.fx) ** 2 + ((cam.height - 1) / 2 / cam.fy) ** 2
    corner = c[0, 0] > 20
    np.testing.assert_allclose(v[0, 0][corner], c[0, 0][corner] / (1 + 0.8 * rr), atol=1.0)
    np.testing.assert_allclose(v[54, 96], c[54, 96] / (1 + 0.8 * ((96 - cam.cx) / cam.fx) ** 2 + 0.8 * ((54 - cam.cy) / cam.fy) ** 2), atol=1.0)


def test_tiny_images_with_every_effect():
    eff = Effects(defocus_sigma=2.0, motion_length=3.0, bloom=0.5, jpeg_quality=50, noise_sigma=1.0, vignette=0.2)
    for w, h in ((1, 1), (3, 2), (1, 7)):
        f = render_frame(Corridor(), Camera.from_hfov(w, h, 92.0), Pose(x=2.0, z=1.0), device="cpu", effects=eff)
        assert f.image.shape == (h, w, 3) and f.image.dtype == np.uint8


def test_ardrone2_look(fx_renderer):
    clean = fx_renderer.render(FX_COR, FX_POSE).image.astype(int)
    look = fx_renderer.render(FX_COR, FX_POSE, effects=Effects.ardrone2(noise_seed=1))
    assert look.effects.jpeg_quality == 75
    assert 1.0 < np.abs(look.image.astype(int) - clean).mean() < 8.0


# ----------------------------------------------------------------------------- sequences


def test_sideways_sweep_path():
    poses = sideways_sweep(Corridor(width=1.5), x=4.0, z=1.1, n_frames=13)
    ys = np.array([p.y for p in poses])
    np.testing.assert_allclose(ys[[0, 4, 8, 12]], [0, 0.6, 0, -0.6], atol=1e-12)
    assert all(p.x == 4.0 and p.z == 1.1 for p in poses)
    back = sideways_sweep(n_frames=17, waypoints=(0, 1, 0, -1, 0), amplitude=0.5)
    assert back[-1].y == 0.0 and min(p.y for p in back) == -0.5


def test_forward_flight_path():
    cor = Corridor(length=20.0)
    poses = forward_flight(cor, start=1.0, distance=5.0, speed=0.5, fps=10.0, drift=0.2, seed=3)
    assert len(poses) == 101
    xs = np.array([p.x for p in poses])
    np.testing.assert_allclose(np.diff(xs), 0.05, atol=1e-12)
    assert all(abs(p.y) <= 0.75 - 0.3 + 1e-12 and cor.contains(p) for p in poses)
    assert max(abs(p.roll) for p in poses) > 0 and max(abs(p.yaw) for p in poses) < 0.05
    assert forward_flight(cor, seed=3, distance=5.0) == forward_flight(cor, seed=3, distance=5.0)


def test_exposure_schedule():
    e = exposure_schedule(300, seed=2, low=0.5, high=2.0, step_every=30, drift=0.0, flicker=0.0)
    assert e.shape == (300,) and e.min() >= 0.5 - 1e-12 and e.max() <= 2.0 + 1e-12
    assert 3 <= len(np.unique(e)) <= 30  # piecewise constant: a few auto-exposure steps
    np.testing.assert_array_equal(e, exposure_schedule(300, seed=2, low=0.5, high=2.0, drift=0.0, flicker=0.0))
    f = exposure_schedule(300, seed=2, flicker=0.05, drift=0.0)
    r = np.diff(np.log(f))
    assert 0.03 < np.median(np.abs(r)) < 0.1
    with pytest.raises(ValueError, match="`low` and `high`"):
        exposure_schedule(10, low=2.0, high=1.0)


def test_lights_off_darkens_the_corridor():
    cam = Camera.ardrone2(160, 90)
    pose = Pose(x=2.0, z=1.2, pitch=-0.1)
    on = render_frame(Corridor(seed=3), cam, pose, device="cpu", supersample=1).image
    half = render_frame(Corridor(seed=3, lights_off=0.5), cam, pose, device="cpu", supersample=1).image
    off = render_frame(Corridor(seed=3, lights_off=1.0), cam, pose, device="cpu", supersample=1).image
    assert on.mean() > half.mean() > off.mean()
    assert (off == 255).sum() == 0 and (on.min(axis=2) == 255).sum() > 0


def test_render_sequence_and_video(tmp_path):
    cam = Camera.ardrone2(64, 36)
    cor = Corridor(seed=2)
    poses = sideways_sweep(cor, n_frames=6)
    frames = list(render_sequence(cor, cam, poses, effects=lambda i, p: Effects(exposure=1 + 0.1 * i),
                                  device="cpu", supersample=1))
    assert [f.index for f in frames] == list(range(6))
    assert [f.pose for f in frames] == poses
    assert frames[3].effects.exposure == pytest.approx(1.3)
    np.testing.assert_array_equal(
        frames[5].image, render_frame(cor, cam, poses[5], effects=Effects(exposure=1.5), device="cpu", supersample=1).image)
    for ext in (".avi", ".mp4"):
        path = tmp_path / f"sweep{ext}"
        assert write_video(frames, path, fps=10) == 6
        cap = cv2.VideoCapture(str(path))
        got = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            got.append(img)
        cap.release()
        assert len(got) == 6 and got[0].shape == (36, 64, 3)
        assert np.abs(got[2].astype(int) - frames[2].image).mean() < 12
    # written on request while iterating
    path = tmp_path / "live.avi"
    again = list(render_sequence(cor, cam, poses[:3], device="cpu", supersample=1, video=path, fps=5))
    cap = cv2.VideoCapture(str(path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3 and len(again) == 3
    cap.release()


# ----------------------------------------------------------------------------- bad arguments


@pytest.mark.parametrize(
    "kwargs,exc,name",
    [
        (dict(width=-1.0), ValueError, "width"),
        (dict(length=0.0), ValueError, "length"),
        (dict(seed=1.5), TypeError, "seed"),
        (dict(seed=-1), ValueError, "seed"),
        (dict(textured=1), TypeError, "textured"),
        (dict(gloss=2.0), ValueError, "gloss"),
        (dict(light_spacing=0.0), ValueError, "light_spacing"),
        (dict(lights_off=1.5), ValueError, "lights_off"),
    ],
)
def test_corridor_bad_arguments(kwargs, exc, name):
    with pytest.raises(exc, match=f"`{name}`"):
        Corridor(**kwargs)


@pytest.mark.parametrize(
    "kwargs,exc,name",
    [
        (dict(noise_sigma=-1.0), ValueError, "noise_sigma"),
        (dict(exposure=0.0), ValueError, "exposure"),
        (dict(jpeg_quality=0), ValueError, "jpeg_quality"),
        (dict(jpeg_quality=50.0), TypeError, "jpeg_quality"),
        (dict(gain="2"), TypeError, "gain"),
        (dict(defocus_sigma=float("nan")), ValueError, "defocus_sigma"),
    ],
)
def test_effects_bad_arguments(kwargs, exc, name):
    with pytest.raises(exc, match=f"`{name}`"):
        Effects(**kwargs)


def test_render_bad_arguments(tmp_path):
    cam = Camera.ardrone2(32, 18)
    with pytest.raises(ValueError, match="`pose`"):
        render_frame(Corridor(), cam, Pose(x=-1.0), device="cpu")
    with pytest.raises(ValueError, match="`pose`"):
        render_frame(Corridor(width=1.5), cam, Pose(x=1.0, y=0.8), device="cpu")
    with pytest.raises(TypeError, match="`camera`"):
        render_frame(Corridor(), "cam", Pose(x=1.0), device="cpu")
    with pytest.raises(TypeError, match="`corridor`"):
        render_frame(None, cam, Pose(x=1.0), device="cpu")
    with pytest.raises(TypeError, match="`effects`"):
        render_frame(Corridor(), cam, Pose(x=1.0), device="cpu", effects={"gain": 2})
    with pytest.raises(ValueError, match="`supersample`"):
        Renderer(cam, device="cpu", supersample=0)
    r = Renderer(cam, device="cpu", supersample=1)
    with pytest.raises(ValueError, match="`output`"):
        r.render(Corridor(), Pose(x=1.0), output="png")
    with pytest.raises(TypeError, match="`out`"):
        r.render(Corridor(), Pose(x=1.0), out=np.zeros((18, 32, 3), np.uint8))
    with pytest.raises(ValueError, match="`path`"):
        write_video([np.zeros((18, 32, 3), np.uint8)], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="`frames`"):
        write_video([np.zeros((18, 32, 3), np.uint8), np.zeros((10, 32, 3), np.uint8)], tmp_path / "x.avi")
    with pytest.raises(ValueError, match="`amplitude`"):
        sideways_sweep(Corridor(width=1.5), amplitude=0.8)
    with pytest.raises(ValueError, match="`speed`"):
        forward_flight(speed=0.0)


# ----------------------------------------------------------------------------- junctions

FACE_CLASS = {0: "wall_c", 1: "wall_c", 7: "wall_c", 8: "wall_c", 9: "wall_c", 2: "floor_a", 3: "ceil_c",
              4: "end_c", 5: "end_c", 6: "end_c"}


def _box_exit(o, d, x0, x1, y0, y1, h):
    """Vectorised exit (t, face 0..5) of rays o + t d from a box, numpy float64 (the reference)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cand = np.stack([
            np.where(d[:, 1] > 0, (y1 - o[1]) / d[:, 1], np.inf), np.where(d[:, 1] < 0, (y0 - o[1]) / d[:, 1], np.inf),
            np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf), np.where(d[:, 2] > 0, (h - o[2]) / d[:, 2], np.inf),
            np.where(d[:, 0] > 0, (x1 - o[0]) / d[:, 0], np.inf), np.where(d[:, 0] < 0, (x0 - o[0]) / d[:, 0], np.inf),
        ], axis=1)
    return cand.min(axis=1), cand.argmin(axis=1)


def expected_faces(cor, cam, pose):
    """The scene face (0..9) each pixel centre sees, traced here through the two boxes."""
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    d = cam.pixel_rays(np.stack([u.ravel(), v.ravel()], axis=1).astype(float), pose)
    o, hw, H = pose.position, cor.width / 2, cor.height
    a = (0.0, cor.length, -hw, hw, H)
    b = (*cor.cross_box, H) if cor.junction else None
    to_cross = np.array([8, 9, 2, 3, 6, 7])
    if pose.x <= cor.length:
        t, f = _box_exit(o, d, *a)
        if b is not None:
            tb, fb = _box_exit(o, d, *b)
            f = np.where(f == 4, to_cross[fb], f)
    else:
        tb, fb = _box_exit(o, d, *b)
        y_at = o[1] + tb * d[:, 1]
        ta, fa = _box_exit(o, d, *a)
        f = np.where((fb == 5) & (np.abs(y_at) <= hw), fa, to_cross[fb])
    return f.reshape(cam.height, cam.width)


def _flat_colours(cor):
    m = cor.materials()
    enc = lambda c: np.floor(255.0 * np.power(np.float32(c), np.float32(1 / 2.2)) + 0.5)  # noqa: E731
    return {k: enc(np.array(m[k], np.float32))[::-1] for k in ("wall_c", "floor_a", "ceil_c", "end_c")}


JUNCTION_VIEWS = [
    ("t", Pose(x=5.0, y=0.2, z=1.1, yaw=0.1)),
    ("left", Pose(x=6.2, y=-0.3, z=0.9, yaw=0.35, pitch=0.05)),
    ("right", Pose(x=7.0, y=0.4, z=1.4, yaw=-0.5, pitch=-0.1, roll=0.05)),
    ("t", Pose(x=8.8, y=1.5, z=1.0, yaw=math.pi - 0.4)),  # inside the cross corridor, looking back
    ("left", Pose(x=8.6, y=0.1, z=1.2, yaw=2.0)),
]


@pytest.mark.parametrize("junction,pose", JUNCTION_VIEWS)
def test_junction_faces_are_where_the_reference_trace_says(junction, pose):
    """Every pixel of a flat corridor with a junction shows the albedo of the face that an
    independent numpy trace through the two boxes finds (one ray per pixel, at its centre)."""
    cor = FLAT.replace(length=8.0, junction=junction, arm_length=3.0)
    assert cor.contains(pose)
    cam = Camera.ardrone2(160, 90)
    img = Renderer(cam, device="cpu", supersample=1).render(cor, pose).image.astype(float)
    faces = expected_faces(cor, cam, pose)
    colours = _flat_colours(cor)
    want = np.zeros_like(img)
    for f, name in FACE_CLASS.items():
        want[faces == f] = colours[name]
    bad = np.abs(img - want).max(axis=2) > 1
    assert bad.sum() <= 2, bad.sum()  # ties at a face boundary may go either way
    seen = set(np.unique(faces).tolist())
    assert seen & {6, 7, 8, 9} or pose.x > cor.length  # the cross corridor is in view


def test_junction_leaves_the_rest_of_the_frame_and_the_truth_alone():
    cam = Camera.ardrone2(160, 90)
    pose = Pose(x=4.0, y=-0.2, z=1.0, yaw=-0.05)
    closed, open_ = FLAT.replace(length=8.0), FLAT.replace(length=8.0, junction="t")
    r = Renderer(cam, device="cpu", supersample=1)
    a, b = r.render(closed, pose), r.render(open_, pose)
    through = expected_faces(closed, cam, pose) == 4  # pixels that see the closed end wall
    np.testing.assert_array_equal(a.image[~through], b.image[~through])
    assert (np.abs(a.image.astype(int) - b.image)[through].max(axis=1) > 1).sum() > 20
    for name in ("vp", "lines", "segments"):
        np.testing.assert_array_equal(getattr(a.truth, name), getattr(b.truth, name))


def test_textured_junction_renders_and_contains():
    cor = Corridor(seed=3, length=6.0, junction="right", arm_length=2.0)
    x0, x1, y0, y1 = cor.cross_box
    assert (x0, y1) == (6.0, 0.75) and y0 == pytest.approx(-2.75) and x1 == pytest.approx(7.5)
    assert cor.contains(Pose(x=6.5, y=-2.0, z=1.0)) and not cor.contains(Pose(x=6.5, y=2.0, z=1.0))
    assert not cor.contains(Pose(x=7.6, y=0.0, z=1.0)) and not Corridor(length=6.0).contains(Pose(x=6.5, z=1.0))
    f = render_frame(cor, Camera.ardrone2(64, 36), Pose(x=6.5, y=-1.0, z=1.0, yaw=-1.2), device="cpu", supersample=1)
    assert f.image.std() > 3
    with pytest.raises(ValueError, match="`junction`"):
        Corridor(junction="x")
    with pytest.raises(ValueError, match="`arm_length`"):
        Corridor(junction="t", arm_length=0.0)

"""The robust vanishing point on the device: :func:`vpaccel.vp.vp_robust` as Warp kernels.

:func:`device_vp` is ``vp_robust`` with ``image_shape`` and no camera (the forward region
a disc around the image centre), run by the kernels of ``kernels/vp.py`` on the lines'
device: normalisation and weights per line, the candidate lines by rank counting, the
candidate pairs and their consensus kernel against every line, then one block that finds
the dominant VPs, chooses the forward one, refits it with the adaptive scale and writes a
record of a few hundred bytes (the VP, its inliers, confidence, ``sigma_px``, the dominant
VPs). Only that record crosses to the host; ``defer=True`` queues its copy (for a captured
graph) and returns a :class:`PendingVP`.

The detector's default preset runs it on the segments of the frame on the device
(:func:`segments_vp`): the whole frame is then one graph and one read-back.

It equals the host estimator to within about 1e-9 px (the sums of a block add in another
order, and the 3x3 eigenvectors come from Jacobi rotations rather than LAPACK), tested in
``tests/test_vp_device.py``; with ``camera`` (the Manhattan step) the host estimator runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import check_int
from .devices import (HostMirror, cpu_tile_scope, exclusive_scan, init, is_warp_array, packed_arrays,
                      resolve_device, scan_storage)
from .vp import VPEstimate, _as_rows, _image_shape, _robust_options, _pixels_of, _to_pixel_point, _votes

__all__ = ["VPWorkspace", "PendingVP", "device_vp", "segments_vp"]

wp = init()

from .kernels import vp as _kv  # noqa: E402  (Warp must be initialised quietly first)

#: Threads of the block that solves a frame's VP (``vp_solve``): lines and pairs are shared
#: out among them, and each IRLS step is one block reduction.
BLOCK_DIM = 128


@dataclass(eq=False)
class VPWorkspace:
    """Device arrays of :func:`device_vp` for up to ``capacity`` lines, candidate pairs of
    up to ``max_pair_lines`` lines and up to ``n_vps`` dominant VPs, kept across frames
    (about ``capacity x max_pair_lines^2 / 2`` float64 of consensus kernel). Create it with
    :meth:`allocate` and pass it as ``workspace=``."""

    max_pair_lines: int
    n_vps: int
    count: Any
    lines: Any
    votes: Any
    points: Any
    per_line: dict
    per_pair: dict
    rho: Any
    meta: Any
    w_max: Any
    found_pair: Any
    rec: Any
    mirror: HostMirror
    quality: Any = None
    scan_tmp: Any = None
    packed: Any = None  # the allocation that the read-back arrays (rec, inl, count, quality) are views of

    @classmethod
    def allocate(cls, capacity: int, *, device: Any = None, max_pair_lines: int = 48,
                 n_vps: int = 3) -> "VPWorkspace":
        n = check_int(capacity, "capacity", lo=2, hi=2**20)
        m = check_int(max_pair_lines, "max_pair_lines", lo=2)
        k = check_int(n_vps, "n_vps", lo=1, hi=16)
        dev = resolve_device(device)
        pairs = m * (m - 1) // 2
        f64, i32 = wp.float64, wp.int32
        # what is read back (the record, the inlier flags, the line count, the confidence's
        # features): one allocation, one copy
        packed = packed_arrays({"rec": (_kv.RECORD + 4 * k, f64), "inl": (n, i32), "count": (1, i32),
                                "quality": (_kv.QUALITY, f64)}, dev)
        out = packed[1]
        per_line = {name: wp.zeros(n, dtype=t, device=dev) for name, t in (
            ("unit", wp.vec3d), ("ln", wp.vec3d), ("basis", wp.vec4d), ("w_raw", f64), ("ok", i32),
            ("sel", i32), ("offsets", i32), ("cand", i32), ("wts", f64), ("w_left", f64), ("w_fit", f64),
            ("label", i32), ("absr", f64))}
        per_line["inl"] = out["inl"]
        per_pair = {name: wp.zeros(pairs, dtype=t, device=dev) for name, t in (
            ("V", wp.vec3d), ("good", i32), ("inside", i32), ("pair", wp.vec2i), ("score", f64))}
        return cls(m, k, out["count"], wp.zeros(n, dtype=wp.vec3d, device=dev), wp.zeros(n, dtype=f64, device=dev),
                   wp.zeros(n, dtype=wp.vec2d, device=dev), per_line, per_pair,
                   wp.zeros((n, pairs), dtype=f64, device=dev), wp.zeros(2, dtype=i32, device=dev),
                   wp.zeros(1, dtype=f64, device=dev), wp.zeros(k, dtype=i32, device=dev), out["rec"],
                   HostMirror({}, packed=packed), out["quality"], scan_storage(n, dev), packed[0])

    @property
    def capacity(self) -> int:
        return self.lines.shape[0]

    @property
    def device(self):
        return self.lines.device


class _Setup:
    """The checked options of one call and the kernels' parameter struct."""

    def __init__(self, image_shape: Any, ws: VPWorkspace, options: dict):
        shape = _image_shape(image_shape)
        if shape is None:
            raise ValueError("`image_shape` is required: the forward region is a disc around the image centre")
        o = _robust_options(**{**_DEFAULTS, "max_pair_lines": ws.max_pair_lines, **options})
        if o.max_pair_lines > ws.max_pair_lines or o.n_vps > ws.n_vps:
            raise ValueError(f"`max_pair_lines` and `n_vps` may be at most the workspace's {ws.max_pair_lines} and "
                             f"{ws.n_vps}; got {o.max_pair_lines} and {o.n_vps}")
        h, w = shape
        self.centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        self.scale = max(h, w) / 2.0
        p = _kv.VPParams()
        p.cx, p.cy, p.scale = float(self.centre[0]), float(self.centre[1]), float(self.scale)
        p.s_px, p.s_th = o.s_px, o.s_th
        p.s_th2, p.s_pxn2 = o.s_th * o.s_th, (o.s_px / self.scale) ** 2
        p.chi, p.c_tukey = o.chi, o.chi * 4.685 / 3.0
        p.fwd = o.fwd_r * 0.5 * math.hypot(h, w)
        p.share, p.min_scale = float(o.share), float(o.min_scale)
        p.min_inliers, p.max_iter, p.n_vps, p.max_pair_lines = o.min_inliers, int(o.max_iter), o.n_vps, \
            o.max_pair_lines
        self.params = p


#: vp_robust's defaults for the options device_vp takes (the others need a camera).
_DEFAULTS = dict(sigma_px=1.5, sigma_deg=0.5, chi=3.0, forward_deg=60.0, forward_radius=1.5,
                 n_vps=3, forward_share=0.3, orth_deg=3.0, manhattan=True, min_scale=0.1, min_inliers=2,
                 max_iter=20)
_OPTIONS = ("sigma_px", "sigma_deg", "chi", "forward_radius", "max_pair_lines", "n_vps", "forward_share",
            "min_scale", "min_inliers", "max_iter")


def _launch(ws: VPWorkspace, s: _Setup, lines, votes, points, count) -> None:
    """The kernels on ready arrays (``count``: a one-element device array); no checks, no
    allocation, no host synchronisation: capturable."""
    with cpu_tile_scope(ws.device):  # (Warp's CPU tile modules: one thread at a time)
        L, P = ws.per_line, ws.per_pair
        n, dev, p = ws.capacity, ws.device, s.params
        n_pairs = P["V"].shape[0]
        ws.meta.zero_()
        wp.launch(_kv.vp_prepare, dim=n, inputs=[count, lines, votes, points, p],
                  outputs=[L["unit"], L["ln"], L["basis"], L["w_raw"], L["ok"]], device=dev)
        wp.launch(_kv.vp_rank, dim=n, inputs=[count, L["ok"], L["w_raw"], p.max_pair_lines],
                  outputs=[L["sel"], ws.meta, ws.w_max], device=dev)
        exclusive_scan(L["sel"], L["offsets"], ws.scan_tmp)
        wp.launch(_kv.vp_candidates, dim=n, inputs=[count, L["sel"], L["offsets"], L["w_raw"], ws.w_max],
                  outputs=[L["cand"], L["wts"]], device=dev)
        wp.launch(_kv.vp_pairs, dim=n_pairs, inputs=[ws.meta, L["cand"], L["ln"], p],
                  outputs=[P["V"], P["good"], P["inside"], P["pair"]], device=dev)
        wp.launch(_kv.vp_rho, dim=(n, n_pairs), inputs=[count, P["good"], P["V"], L["ln"], L["basis"], p],
                  outputs=[ws.rho], device=dev)
        wp.launch_tiled(_kv.vp_solve, dim=[1], block_dim=BLOCK_DIM, device=dev, inputs=[
            count, ws.meta, n_pairs, p, L["ok"], L["wts"], L["unit"], L["ln"], L["basis"], points, P["V"], P["good"],
            P["inside"], P["pair"], ws.rho, L["w_left"], L["w_fit"], L["label"], L["absr"], ws.found_pair, L["inl"],
            ws.rec, P["score"]])


class PendingVP:
    """A device VP whose record's copy is queued (on CUDA) but not waited for: :meth:`result`
    synchronises once (nothing more when the frame's segments were read back already). A
    captured graph records the launches and copies; every replay refreshes what
    :meth:`result` reads."""

    def __init__(self, ws: VPWorkspace, setup: _Setup, quality: bool = False):
        self.ws, self.setup = ws, setup
        self.items = (("rec", ws.rec.shape[0]), ("inl", ws.capacity), ("count", 1)) + \
            ((("quality", _kv.QUALITY),) if quality else ())
        ws.mirror.queue(*self.items)

    def result(self, *, wait: bool = True) -> VPEstimate:
        """The estimate (``wait=False``: the device was synchronised after this VP's copies
        were queued, as by the frame's segment read-back queued before them)."""
        rec, inl, count, *q = self.ws.mirror.read(*self.items, wait=wait)
        est = _estimate(rec, inl[:int(count[0])].astype(bool), self.setup)
        if q:
            est.info["quality"] = _quality(q[0])
        return est


def _quality(f: np.ndarray):
    """The calibrated confidence of the device's features (vpaccel.confidence.quality_of)."""
    from .confidence import VPQuality, quality_of

    if f[_kv.Q_N] < 0:
        return VPQuality(0.0, None, None, 0)
    a, b, d = f[_kv.Q_COV:_kv.Q_COV + 3]
    cov = None if np.isnan(a) else np.array([[a, b], [b, d]])
    return quality_of(f[_kv.Q_X:_kv.Q_X + 7].copy(), cov, int(f[_kv.Q_N]))


def _estimate(rec: np.ndarray, inliers: np.ndarray, s: _Setup) -> VPEstimate:
    """The host's VPEstimate of a device record (the same fields as vp_robust's)."""
    if rec[_kv.R_STATUS] == 0:
        return VPEstimate(None, None, np.zeros(len(inliers), dtype=bool), 0.0, method="robust")
    vp_h = _pixels_of(rec[1:4], s.centre, s.scale)
    vp, at_inf = _to_pixel_point(vp_h)
    n_found = int(rec[_kv.R_N_FOUND])
    found = rec[_kv.RECORD:_kv.RECORD + 4 * n_found].reshape(n_found, 4)
    sigma = float(rec[_kv.R_SIGMA])
    info = {"score": float(rec[_kv.R_SCORE]), "pair": (int(rec[_kv.R_PAIR_I]), int(rec[_kv.R_PAIR_J])),
            "n_inliers": int(rec[_kv.R_N_IN]), "share": float(rec[_kv.R_SHARE]),
            "spread": float(rec[_kv.R_SPREAD]), "scale": float(rec[_kv.R_SCALE]),
            "dominant": [(_pixels_of(f[:3], s.centre, s.scale), float(f[3])) for f in found]}
    return VPEstimate(vp, vp_h, inliers, float(rec[_kv.R_CONF]), sigma if sigma >= 0 else None, None, at_inf,
                      "robust", info=info)


def device_vp(lines: Any, votes: Any = None, *, image_shape: Any, points: Any = None, workspace: VPWorkspace,
              defer: bool = False, **options: Any) -> VPEstimate | PendingVP:
    """:func:`vpaccel.vp.vp_robust` (``image_shape`` given, no camera) on the device.

    Parameters
    ----------
    lines, votes, points : arrays
        As for ``vp_robust``: (N, 3) lines, (N,) votes (default all 1), (N, 2) points of
        their evidence (default: the feet of the perpendiculars from the image centre);
        numpy (checked as ``vp_robust`` checks them), or all three Warp arrays on the
        workspace's device (vec3d / float64 / vec2d, or (N, 3) and (N, 2) float64; copied
        device to device, never read back); N up to ``workspace.capacity``.
    image_shape : (height, width)
        Sets the normalisation and the forward region.
    workspace : VPWorkspace
        The device arrays (and the device the VP runs on).
    defer : bool
        Return a :class:`PendingVP` with the read-back queued, not waited for.
    **options
        ``vp_robust``'s ``sigma_px``, ``sigma_deg``, ``chi``, ``forward_radius``,
        ``max_pair_lines`` (up to the workspace's, and by default the workspace's rather
        than ``vp_robust``'s 80), ``n_vps`` (up to the workspace's),
        ``forward_share``, ``min_scale``, ``min_inliers``, ``max_iter``.

    Returns
    -------
    VPEstimate or PendingVP
        The estimate (``sigma_angle`` None: no camera), or its pending read-back.
    """
    ws = _as_workspace(workspace)
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"device_vp() got unexpected options {', '.join(map(repr, unknown))}; it takes "
                        f"{', '.join(_OPTIONS)} (a camera needs vpaccel.vp.vp_robust)")
    s = _Setup(image_shape, ws, options)
    if is_warp_array(lines):
        _put_device_inputs(ws, lines, votes, points)
    else:
        _put_host_inputs(ws, s, lines, votes, points)
    _launch(ws, s, ws.lines, ws.votes, ws.points, ws.count)
    pending = PendingVP(ws, s)
    return pending if defer else pending.result()


def _put_host_inputs(ws: VPWorkspace, s: _Setup, lines, votes, points) -> None:
    """Checked numpy inputs into the workspace (the checks of vp_robust)."""
    for name, x in (("votes", votes), ("points", points)):
        if is_warp_array(x):
            raise TypeError(f"`{name}` must be numpy like `lines` (or all three Warp arrays); got a Warp array")
    L = _as_rows(lines, "lines", (3,))
    n = len(L)
    if n > ws.capacity:
        raise ValueError(f"`lines` has {n} rows; the workspace holds {ws.capacity}")
    w = _votes(votes, n)
    if points is None:
        u = L / np.maximum(np.hypot(L[:, 0], L[:, 1]), 1e-300)[:, None]
        P = s.centre - (u[:, :2] @ s.centre + u[:, 2])[:, None] * u[:, :2]  # feet from the centre
    else:
        P = _as_rows(points, "points", (2,))
        if len(P) != n:
            raise ValueError(f"`points` must have one row per line, shape ({n}, 2); got shape {P.shape}")
    for dst, src in ((ws.lines, L), (ws.votes, w), (ws.points, P)):
        if n:
            dst[:n].assign(np.ascontiguousarray(src))
    ws.count.assign(np.array([n], dtype=np.int32))


def _put_device_inputs(ws: VPWorkspace, lines, votes, points) -> None:
    """Warp inputs on the workspace's device, copied there device to device: ``lines`` (N,)
    vec3d or (N, 3) float64, ``votes`` (N,) float64, ``points`` (N,) vec2d or (N, 2) float64
    (votes and points required: no host step to default them). Values are not inspected
    (that would read them back): lines of zero normal or non-positive or non-finite votes
    do not count, as on the host."""
    wp = init()
    specs = (("lines", lines, wp.vec3d, 3, ws.lines), ("votes", votes, wp.float64, 1, ws.votes),
             ("points", points, wp.vec2d, 2, ws.points))
    n = None
    for name, x, vec, k, dst in specs:
        if not is_warp_array(x):
            raise TypeError(f"`{name}` must be a Warp array like `lines`; got {type(x).__name__}")
        if x.device != ws.device:
            raise ValueError(f"`{name}` must be on the workspace's device {ws.device}; got {x.device}")
        flat = x.dtype == vec or (k == 1 and x.ndim == 1 and x.dtype == wp.float64)
        rows = x.ndim == 2 and x.shape[1] == k and x.dtype == wp.float64
        if not (flat and x.ndim == 1) and not rows:
            raise TypeError(f"`{name}` must be a Warp array of {vec.__name__} or (N, {k}) float64; got dtype "
                            f"{getattr(x.dtype, '__name__', x.dtype)} and shape {tuple(x.shape)}")
        if n is not None and x.shape[0] != n:
            raise ValueError(f"`{name}` must have one row per line ({n}); got {x.shape[0]}")
        n = x.shape[0]
        if n > ws.capacity:
            raise ValueError(f"`{name}` has {n} rows; the workspace holds {ws.capacity}")
        if n and not x.is_contiguous:
            raise ValueError(f"`{name}` must be contiguous")
        if n:
            src = x if flat else wp.array(ptr=x.ptr, dtype=vec, shape=(n,), device=x.device, copy=False)
            wp.copy(dst, src, count=n)
    ws.count.fill_(n)


def segments_vp(seg_workspace: Any, *, image_shape: Any, workspace: VPWorkspace, defer: bool = False,
                work_scale: float | None = None, **options: Any) -> VPEstimate | PendingVP:
    """The detector's VP of the segments fitted on the device (a
    :class:`~vpaccel.segments.SegmentWorkspace` after ``line_segments`` of device lines):
    ``vp_robust(seg.lines, sqrt(seg.lengths * seg.weights), points=seg.midpoints,
    image_shape=image_shape, **options)`` without the segments leaving the device.
    Capturable (no checks past the first, no allocation, no host synchronisation).

    ``work_scale`` (working pixels per input pixel): also the calibrated confidence of the
    VP on the segments, ``vpaccel.confidence.vp_quality(vp, seg.lines, seg.counts,
    work_scale=work_scale)`` with its features computed on the device, in the estimate's
    ``info["quality"]``."""
    ws = _as_workspace(workspace)
    s = _Setup(image_shape, ws, options)
    ft = seg_workspace.fits
    if ft.out_lines.shape[0] > ws.capacity or ft.out_lines.device != ws.device:
        raise ValueError(f"`workspace` holds {ws.capacity} lines on {ws.device}; the segments are "
                         f"{ft.out_lines.shape[0]} rows on {ft.out_lines.device}")
    with cpu_tile_scope(ws.device):  # (Warp's CPU tile modules: one thread at a time)
        wp.launch(_kv.segment_inputs, dim=ft.out_lines.shape[0],
                  inputs=[seg_workspace.info, 3, ft.out_lines, ft.out_ends, ft.out_len, ft.out_cw],
                  outputs=[ws.count, ws.lines, ws.votes, ws.points], device=ws.device)
        _launch(ws, s, ws.lines, ws.votes, ws.points, ws.count)
        if work_scale is not None:
            from .confidence import _FLOOR_PX, _NEAR_PX, _SUPPORT_PX

            wp.launch_tiled(_kv.quality_features, dim=[1], block_dim=BLOCK_DIM, device=ws.device, inputs=[
                ws.count, ws.per_line["unit"], ft.out_cw, ws.rec, s.params, float(work_scale), _SUPPORT_PX,
                _NEAR_PX, _FLOOR_PX, ws.quality])
    pending = PendingVP(ws, s, quality=work_scale is not None)
    return pending if defer else pending.result()


def _as_workspace(ws: Any) -> VPWorkspace:
    if not isinstance(ws, VPWorkspace):
        raise TypeError(f"`workspace` must be a VPWorkspace; got {type(ws).__name__}")
    return ws

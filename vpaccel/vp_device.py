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

Batches: a :class:`VPWorkspace` of ``batch=B`` holds B frames (every per-frame array has
the leading batch axis, also for one frame), and :func:`segments_vp_batch` and
:func:`device_vp_batch` queue all B frames' VPs in the launches of one frame, with one
read-back copy for the batch and a :class:`PendingVP` per frame (``frame=b``). The
single-frame ops run a batch of one through them.

It equals the host estimator to within about 1e-9 px (the sums of a block add in another
order, and the 3x3 eigenvectors come from Jacobi rotations rather than LAPACK), tested in
``tests/test_vp_device.py``; with ``camera`` (the Manhattan step) the host estimator runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import check_int
from .devices import (HostMirror, as_batch, cpu_tile_scope, exclusive_scan, init, is_warp_array, packed_arrays,
                      resolve_device, scan_storage)
from .confidence import DEVICE_FEATURES as _DEVICE_FEATURES
from .vp import VPEstimate, _as_rows, _image_shape, _robust_options, _to_pixel_point, _votes

__all__ = ["VPWorkspace", "PendingVP", "device_vp", "device_vp_batch", "segments_vp", "segments_vp_batch"]

wp = init()

from .kernels import vp as _kv  # noqa: E402  (Warp must be initialised quietly first)

#: Threads of the block that solves a frame's VP (``vp_solve``): lines and pairs are shared
#: out among them, and each IRLS step is one block reduction.
BLOCK_DIM = 128


@dataclass(eq=False)
class VPWorkspace:
    """Device arrays of :func:`device_vp` for a batch of ``batch`` frames (one, for the
    single-frame ops), each of up to ``capacity`` lines, candidate pairs of up to
    ``max_pair_lines`` lines and up to ``n_vps`` dominant VPs, kept across frames (about
    ``batch x capacity x max_pair_lines^2 / 2`` float64 of consensus kernel). Create it
    with :meth:`allocate` and pass it as ``workspace=``.

    Every per-frame array has a leading batch axis, also for ``batch=1``: ``lines``,
    ``votes``, ``points`` and the ``per_line`` arrays (B, capacity), the ``per_pair``
    arrays (B, pairs), ``rho`` (B, capacity, pairs), ``meta`` (B, 2), ``w_max`` (B, 1),
    ``found_pair`` (B, n_vps). The read-back -- ``rec`` (B, RECORD + 4 n_vps), ``inl``
    (B, capacity), ``count`` (B, 1), ``quality`` (B, QUALITY) -- are views of one
    allocation (``packed``, frame b's tables one block: ``packed_arrays(batch=B)``) that
    ``mirror`` copies back in one copy for the whole batch."""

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
    scan: tuple = ()  # (B * capacity,) views of per_line["sel"] and per_line["offsets"]: one scan a batch
    views: dict = field(default_factory=dict)  # batch-of-one views of upstream per-frame arrays, made once

    @classmethod
    def allocate(cls, capacity: int, *, device: Any = None, max_pair_lines: int = 48,
                 n_vps: int = 3, batch: int = 1) -> "VPWorkspace":
        """Allocate for ``batch`` frames (an int >= 1) of up to ``capacity`` lines."""
        n = check_int(capacity, "capacity", lo=2, hi=2**20)
        m = check_int(max_pair_lines, "max_pair_lines", lo=2)
        k = check_int(n_vps, "n_vps", lo=1, hi=16)
        B = check_int(batch, "batch", lo=1, hi=2**16)
        dev = resolve_device(device)
        pairs = m * (m - 1) // 2
        f64, i32 = wp.float64, wp.int32
        # what is read back (the record, the inlier flags, the line count, the confidence's
        # features): one allocation, one copy for the batch
        packed = packed_arrays({"rec": (_kv.RECORD + 4 * k, f64), "inl": (n, i32), "count": (1, i32),
                                "quality": (_kv.QUALITY, f64)}, dev, batch=B)
        out = packed[1]

        def zeros(shape, dtype):
            return wp.zeros((B, *shape), dtype=dtype, device=dev)

        per_line = {name: zeros((n,), t) for name, t in (
            ("unit", wp.vec3d), ("ln", wp.vec3d), ("basis", wp.vec4d), ("w_raw", f64), ("ok", i32),
            ("sel", i32), ("offsets", i32), ("cand", i32), ("wts", f64), ("w_left", f64), ("w_fit", f64),
            ("label", i32), ("absr", f64))}
        per_line["inl"] = out["inl"]
        per_pair = {name: zeros((pairs,), t) for name, t in (
            ("V", wp.vec3d), ("good", i32), ("inside", i32), ("pair", wp.vec2i), ("score", f64))}
        scan = tuple(per_line[name].flatten() for name in ("sel", "offsets"))
        return cls(m, k, out["count"], zeros((n,), wp.vec3d), zeros((n,), f64), zeros((n,), wp.vec2d), per_line,
                   per_pair, zeros((n, pairs), f64), zeros((2,), i32), zeros((1,), f64), zeros((k,), i32),
                   out["rec"], HostMirror({}, packed=packed), out["quality"], scan_storage(B * n, dev), packed[0],
                   scan)

    @property
    def batch(self) -> int:
        """Frames of the batch (the leading axis of every per-frame array)."""
        return self.lines.shape[0]

    @property
    def capacity(self) -> int:
        return self.lines.shape[1]

    @property
    def device(self):
        return self.lines.device

    def batched(self, a: Any, ndim: int) -> Any:
        """``devices.as_batch(a, ndim)``, the view of a per-frame array made once per array."""
        if a.ndim == ndim + 1:
            return a
        key = (a.ptr, tuple(a.shape), tuple(a.strides), a.dtype)
        view = self.views.get(key)
        if view is None:
            if len(self.views) > 64:  # (arrays come and go: keep the memo small)
                self.views.clear()
            view = self.views[key] = as_batch(a, ndim)
        return view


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
    """The kernels on ready (B, N) arrays of the batch (``count``: (B, 1) int32, clamped
    to [0, N] into ``ws.count``), in the same launches for any B; no checks, no
    allocation, no host synchronisation: capturable."""
    with cpu_tile_scope(ws.device):  # (Warp's CPU tile modules: one thread at a time)
        L, P = ws.per_line, ws.per_pair
        B, n, dev, p = ws.batch, ws.capacity, ws.device, s.params
        n_pairs = P["V"].shape[1]
        ws.meta.zero_()
        wp.launch(_kv.vp_prepare, dim=(B, n), inputs=[count, lines, votes, points, p],
                  outputs=[L["unit"], L["ln"], L["basis"], L["w_raw"], L["ok"], ws.count], device=dev)
        wp.launch(_kv.vp_rank, dim=(B, n), inputs=[ws.count, L["ok"], L["w_raw"], p.max_pair_lines],
                  outputs=[L["sel"], ws.meta, ws.w_max], device=dev)
        exclusive_scan(ws.scan[0], ws.scan[1], ws.scan_tmp)  # all frames' flags at once
        wp.launch(_kv.vp_candidates, dim=(B, n), inputs=[ws.count, L["sel"], L["offsets"], L["w_raw"], ws.w_max],
                  outputs=[L["cand"], L["wts"]], device=dev)
        wp.launch(_kv.vp_pairs, dim=(B, n_pairs), inputs=[ws.meta, L["cand"], L["ln"], p],
                  outputs=[P["V"], P["good"], P["inside"], P["pair"]], device=dev)
        stride = min(n, _kv.RHO_LINES)
        wp.launch(_kv.vp_rho, dim=(B, stride, n_pairs),
                  inputs=[ws.count, P["good"], P["V"], L["ln"], L["basis"], p, stride],
                  outputs=[ws.rho], device=dev)
        wp.launch_tiled(_kv.vp_solve, dim=[B], block_dim=BLOCK_DIM, device=dev, inputs=[
            ws.count, ws.meta, n_pairs, p, L["ok"], L["wts"], L["unit"], L["ln"], L["basis"], points, P["V"],
            P["good"], P["inside"], P["pair"], ws.rho, L["w_left"], L["w_fit"], L["label"], L["absr"], ws.found_pair,
            L["inl"], ws.rec, P["score"]])


class PendingVP:
    """A device VP whose record's copy is queued (on CUDA) but not waited for: :meth:`result`
    synchronises once (nothing more when the frame's segments were read back already). A
    captured graph records the launches and copies; every replay refreshes what
    :meth:`result` reads. ``frame``: which frame of the workspace's batch this is (the
    batch's read-back is one copy, queued once: ``queue=False`` for the other frames')."""

    def __init__(self, ws: VPWorkspace, setup: _Setup, quality: bool = False, frame: int = 0, *,
                 queue: bool = True):
        self.ws, self.setup, self.frame = ws, setup, frame
        self.items = (("rec", ws.rec.shape[1]), ("inl", ws.capacity), ("count", 1)) + \
            ((("quality", _kv.QUALITY),) if quality else ())
        if queue:
            ws.mirror.queue(*self.items)

    def result(self, *, wait: bool = True) -> VPEstimate:
        """The estimate (``wait=False``: the device was synchronised after this VP's copies
        were queued, as by the frame's segment read-back queued before them)."""
        return estimates([self], wait=wait)[0]


def estimates(pending: list, *, wait: bool = True) -> list[VPEstimate]:
    """The estimates of consecutive frames of one batch (``pending``: :class:`PendingVP` of
    one workspace and setup, frames f, f + 1, ... in order) from one read of the batch's
    records. ``PendingVP.result`` is this for one frame (the same arithmetic a frame)."""
    first = pending[0]
    s, f0, n = first.setup, first.frame, len(pending)
    rec, inl, count, *q = first.ws.mirror.read_frames(*first.items, frames=slice(f0, f0 + n), wait=wait)
    # every frame's VP and dominant VPs (record columns 1-3, then RECORD + 4 k) in pixels, in one go
    k = (rec.shape[1] - _kv.RECORD) // 4
    pts = _pixel_points(np.concatenate([rec[:, None, 1:4], rec[:, _kv.RECORD:].reshape(n, k, 4)[..., :3]], axis=1),
                        (float(s.centre[0]), float(s.centre[1])), s.scale)
    # (one conversion of the batch's arrays, views and Python lists a frame)
    recs, ptl, inl, counts = rec.tolist(), pts.tolist(), inl.astype(bool), count[:, 0].tolist()
    feats = q[0].tolist() if q else None
    out = []
    for i in range(n):
        est = _estimate(recs[i], pts[i], ptl[i][0], inl[i, :counts[i]])
        if feats is not None:
            est.info["quality_features"] = _quality_features(feats[i])
        out.append(est)
    return out


def _pending(ws: VPWorkspace, s: _Setup, quality: bool = False) -> list[PendingVP]:
    """The batch's read-back queued (one copy) and a :class:`PendingVP` for each frame."""
    return [PendingVP(ws, s, quality, b, queue=b == 0) for b in range(ws.batch)]


def _quality_features(f: list) -> tuple | None:
    """The device's confidence features of a frame (its row of the batch's features, as
    Python floats), ``(x, cov, n_support)`` (None without a VP), for
    ``vpaccel.confidence.device_quality`` to complete with the host's."""
    if f[_kv.Q_N] < 0:
        return None
    a, b, d = f[_kv.Q_COV:_kv.Q_COV + 3]
    cov = None if math.isnan(a) else ((a, b), (b, d))
    return f[_kv.Q_X:_kv.Q_X + _DEVICE_FEATURES], cov, int(f[_kv.Q_N])


def _pixel_points(v: np.ndarray, centre: tuple, scale: float) -> np.ndarray:
    """Normalised homogeneous points ``v`` (..., 3) (Hartley's ``centre``, ``scale``) as
    homogeneous pixels of unit norm, W >= 0 (the first non-zero of X, Y positive when W ==
    0): what ``vpaccel.vp._pixels_of`` gives a point (the same arithmetic, bit for bit), for
    a batch's points at once. (Rows of frames without a VP hold anything: unread.)"""
    with np.errstate(all="ignore"):
        X, Y, W = scale * v[..., 0] + centre[0] * v[..., 2], scale * v[..., 1] + centre[1] * v[..., 2], v[..., 2]
        norm = np.sqrt(X * X + Y * Y + W * W)
        p = np.stack([X / norm, Y / norm, W / norm], axis=-1)
    lead = np.where(p[..., 2] != 0, p[..., 2], np.where(p[..., 0] != 0, p[..., 0], p[..., 1]))
    p[lead < 0] *= -1.0
    return p


def _estimate(r: list, pts: np.ndarray, vp_h: list, inliers: np.ndarray) -> VPEstimate:
    """The host's VPEstimate of a device record ``r`` (its row of the batch's records, as
    Python floats; the same fields as vp_robust's); ``pts``: its VP and dominant VPs in
    pixels (``_pixel_points`` of columns 1-3 and RECORD + 4 k), ``vp_h`` the first as a list."""
    if r[_kv.R_STATUS] == 0:
        return VPEstimate(None, None, np.zeros(len(inliers), dtype=bool), 0.0, method="robust")
    vp, at_inf = _to_pixel_point(vp_h)
    n_found = int(r[_kv.R_N_FOUND])
    sigma = r[_kv.R_SIGMA]
    info = {"score": r[_kv.R_SCORE], "pair": (int(r[_kv.R_PAIR_I]), int(r[_kv.R_PAIR_J])),
            "n_inliers": int(r[_kv.R_N_IN]), "share": r[_kv.R_SHARE], "spread": r[_kv.R_SPREAD],
            "scale": r[_kv.R_SCALE], "dominant": [(pts[1 + k], r[_kv.RECORD + 4 * k + 3]) for k in range(n_found)]}
    return VPEstimate(vp, pts[0], inliers, r[_kv.R_CONF], sigma if sigma >= 0 else None, None, at_inf,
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
        The device arrays (and the device the VP runs on); of batch 1 (a batch of frames:
        :func:`device_vp_batch`).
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
    ws = _single_frame(workspace, "device_vp", "device_vp_batch")
    _check_options(options, "device_vp")
    s = _Setup(image_shape, ws, options)
    if is_warp_array(lines):
        _put_device_inputs(ws, lines, votes, points)
    else:
        _put_host_inputs(ws, s, lines, votes, points)
    pending = _queue_lines(ws, s, ws.lines, ws.votes, ws.points, ws.count)[0]
    return pending if defer else pending.result()


def device_vp_batch(lines: Any, votes: Any, points: Any, counts: Any, *, image_shape: Any, workspace: VPWorkspace,
                    **options: Any) -> list[PendingVP]:
    """:func:`device_vp` of a batch of B frames' device lines at once: the same launches as
    one frame (each carries all B frames) and one read-back copy for the batch, queued, not
    waited for. Capturable (no allocation, no host synchronisation; the checks look at
    shapes and dtypes only).

    Parameters
    ----------
    lines, votes, points : Warp arrays
        (B, N) ``vec3d`` lines, (B, N) ``float64`` votes and (B, N) ``vec2d`` points of
        every frame (frame b's in row b, its first ``counts[b]`` entries), on the
        workspace's device; N up to ``workspace.capacity``. Lines of zero normal or votes
        not positive and finite do not count, as on the host. Not copied: the kernels read
        them, and a captured graph reads them again at every replay.
    counts : Warp array
        (B,) or (B, 1) ``int32``: each frame's line count (at most N; a larger one counts
        as N, a negative one as 0).
    image_shape : (height, width)
        Of every frame of the batch.
    workspace : VPWorkspace
        Allocated with ``batch=B``.
    **options
        :func:`device_vp`'s, the same for every frame.

    Returns
    -------
    list of PendingVP
        Frame b's pending estimate at index b (``frame=b``); ``result()`` of any one
        synchronises once.
    """
    ws = _as_workspace(workspace)
    _check_options(options, "device_vp_batch")
    s = _Setup(image_shape, ws, options)
    L, w, P, c = _batch_line_inputs(ws, lines, votes, points, counts)
    return _queue_lines(ws, s, L, w, P, c)


def _queue_lines(ws: VPWorkspace, s: _Setup, lines, votes, points, count) -> list[PendingVP]:
    """The batch's VP kernels on ready (B, N) line arrays and its read-back queued."""
    _launch(ws, s, lines, votes, points, count)
    return _pending(ws, s)


def _check_options(options: dict, fn: str) -> None:
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"{fn}() got unexpected options {', '.join(map(repr, unknown))}; it takes "
                        f"{', '.join(_OPTIONS)} (a camera needs vpaccel.vp.vp_robust)")


def _batch_line_inputs(ws: VPWorkspace, lines, votes, points, counts) -> tuple:
    """The checked (B, N) inputs of :func:`device_vp_batch` and the counts as (B, 1)."""
    B = ws.batch
    specs = (("lines", lines, wp.vec3d), ("votes", votes, wp.float64), ("points", points, wp.vec2d))
    for name, x, dtype in specs:
        if not is_warp_array(x) or x.dtype != dtype or x.ndim != 2:
            raise TypeError(f"`{name}` must be a (B, N) Warp array of {dtype.__name__}; got {_describe(x)}")
        if x.device != ws.device:
            raise ValueError(f"`{name}` must be on the workspace's device {ws.device}; got {x.device}")
        if tuple(x.shape) != (B, lines.shape[1]):
            raise ValueError(f"`{name}` must have shape ({B}, {lines.shape[1]}) (the workspace's batch, and "
                             f"`lines`' rows); got {tuple(x.shape)}")
    if not 1 <= lines.shape[1] <= ws.capacity:
        raise ValueError(f"`lines` has {lines.shape[1]} rows a frame; the workspace holds 1 to {ws.capacity}")
    if not is_warp_array(counts) or counts.dtype != wp.int32 or tuple(counts.shape) not in ((B,), (B, 1)):
        raise TypeError(f"`counts` must be a ({B},) or ({B}, 1) Warp array of int32; got {_describe(counts)}")
    if counts.device != ws.device:
        raise ValueError(f"`counts` must be on the workspace's device {ws.device}; got {counts.device}")
    if counts.ndim == 1:
        counts = wp.array(ptr=counts.ptr, dtype=wp.int32, shape=(B, 1), strides=(counts.strides[0], 4),
                          device=counts.device)
    return lines, votes, points, counts


def _describe(x: Any) -> str:
    if is_warp_array(x):
        return f"dtype {getattr(x.dtype, '__name__', x.dtype)} and shape {tuple(x.shape)}"
    return type(x).__name__


def _put_host_inputs(ws: VPWorkspace, s: _Setup, lines, votes, points) -> None:
    """Checked numpy inputs into the workspace's frame 0 (the checks of vp_robust)."""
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
            dst[0, :n].assign(np.ascontiguousarray(src))
    ws.count.fill_(n)


def _put_device_inputs(ws: VPWorkspace, lines, votes, points) -> None:
    """Warp inputs on the workspace's device, copied into its frame 0 device to device:
    ``lines`` (N,) vec3d or (N, 3) float64, ``votes`` (N,) float64, ``points`` (N,) vec2d or
    (N, 2) float64 (votes and points required: no host step to default them). Values are
    not inspected (that would read them back): lines of zero normal or non-positive or
    non-finite votes do not count, as on the host."""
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
            wp.copy(dst[0], src, count=n)
    ws.count.fill_(n)


def segments_vp(seg_workspace: Any, *, image_shape: Any, workspace: VPWorkspace, defer: bool = False,
                work_scale: float | None = None, **options: Any) -> VPEstimate | PendingVP:
    """The detector's VP of the segments fitted on the device (a
    :class:`~vpaccel.segments.SegmentWorkspace` after ``line_segments`` of device lines):
    ``vp_robust(seg.lines, sqrt(seg.lengths * seg.weights), points=seg.midpoints,
    image_shape=image_shape, **options)`` without the segments leaving the device.
    Capturable (no checks past the first, no allocation, no host synchronisation).
    ``workspace`` is of batch 1 (a batch of frames: :func:`segments_vp_batch`).

    ``work_scale`` (working pixels per input pixel): also the calibrated confidence's
    features of the VP on the segments, computed on the device, in the estimate's
    ``info["quality_features"]`` (None without a VP):
    ``vpaccel.confidence.device_quality(*info["quality_features"], vp, seg.lines,
    work_scale=work_scale)`` equals ``vp_quality(vp, seg.lines, seg.counts,
    work_scale=work_scale)``."""
    ws = _single_frame(workspace, "segments_vp", "segments_vp_batch")
    pending = segments_vp_batch(seg_workspace, image_shape=image_shape, workspace=ws, work_scale=work_scale,
                                **options)[0]
    return pending if defer else pending.result()


def segments_vp_batch(seg_workspace: Any, *, image_shape: Any, workspace: VPWorkspace,
                      work_scale: float | None = None, **options: Any) -> list[PendingVP]:
    """:func:`segments_vp` of a batch of B frames' device segments at once: the same
    launches as one frame (each carries all B frames) and one read-back copy for the batch,
    queued, not waited for. Capturable (no allocation, no host synchronisation; the checks
    look at shapes only).

    Parameters
    ----------
    seg_workspace : SegmentWorkspace
        Its output tables ``fits.out_lines`` (vec3d), ``fits.out_ends`` (vec4d),
        ``fits.out_len`` (float64), ``fits.out_cw`` (vec2l), each (B, N) -- or (N,) for
        one frame -- and ``info`` (B, 4) or (4,) int32 with frame b's segment count in
        ``info[b, 3]``; on the workspace's device, N up to ``workspace.capacity``.
    image_shape : (height, width)
        Of every frame of the batch.
    workspace : VPWorkspace
        Allocated with ``batch=B``.
    work_scale : float, optional
        As for :func:`segments_vp`: also each frame's calibrated confidence features.
    **options
        :func:`device_vp`'s, the same for every frame.

    Returns
    -------
    list of PendingVP
        Frame b's pending estimate at index b (``frame=b``); ``result()`` of any one
        synchronises once.
    """
    ws = _as_workspace(workspace)
    s = _Setup(image_shape, ws, options)
    info, seg_lines, seg_ends, seg_len, seg_cw = _segment_tables(ws, seg_workspace)
    with cpu_tile_scope(ws.device):  # (Warp's CPU tile modules: one thread at a time)
        wp.launch(_kv.segment_inputs, dim=seg_lines.shape, inputs=[info, 3, seg_lines, seg_ends, seg_len, seg_cw],
                  outputs=[ws.count, ws.lines, ws.votes, ws.points], device=ws.device)
        _launch(ws, s, ws.lines, ws.votes, ws.points, ws.count)
        if work_scale is not None:
            from .confidence import _FLOOR_PX, _NEAR_PX, _SUPPORT_PX

            wp.launch_tiled(_kv.quality_features, dim=[ws.batch], block_dim=BLOCK_DIM, device=ws.device, inputs=[
                ws.count, ws.per_line["unit"], seg_cw, ws.rec, s.params, float(work_scale), _SUPPORT_PX,
                _NEAR_PX, _FLOOR_PX, ws.quality])
    return _pending(ws, s, quality=work_scale is not None)


def _segment_tables(ws: VPWorkspace, seg: Any) -> tuple:
    """A segment workspace's count table and output tables as (B, ...) views, checked
    against the VP workspace (batch, rows, device)."""
    ft = seg.fits
    info = ws.batched(seg.info, 1)
    tables = [ws.batched(a, 1) for a in (ft.out_lines, ft.out_ends, ft.out_len, ft.out_cw)]
    B, n = tables[0].shape
    if n > ws.capacity or tables[0].device != ws.device:
        raise ValueError(f"`workspace` holds {ws.capacity} lines on {ws.device}; the segments are "
                         f"{n} rows on {tables[0].device}")
    if B != ws.batch or info.shape[0] != B:
        raise ValueError(f"`workspace` is of batch {ws.batch}; the segments' tables are of batch {B} "
                         f"(`info` {info.shape[0]})")
    return (info, *tables)


def _single_frame(ws: Any, fn: str, batched: str) -> VPWorkspace:
    """The workspace of a single-frame op: a VPWorkspace of batch 1."""
    ws = _as_workspace(ws)
    if ws.batch != 1:
        raise ValueError(f"`workspace` is of batch {ws.batch}: {fn} runs one frame (a batch: {batched})")
    return ws


def _as_workspace(ws: Any) -> VPWorkspace:
    if not isinstance(ws, VPWorkspace):
        raise TypeError(f"`workspace` must be a VPWorkspace; got {type(ws).__name__}")
    return ws

"""The batch axis of the device lines (vpaccel.hough._launch_device_lines on a workspace of
batch B, kernels/peaks.py find_peaks and kernels/peaklines.py): B frames' accumulators
through the batched launches give each frame's lines of the single-frame op
(device_lines on that frame alone) bit for bit, in the same launches for B = 3 as for
B = 1; a bad ``batch`` is refused by name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpaccel import hough as H
from vpaccel.devices import init

from test_device_lines import _corridor, _edges, _lines_image, _on, _votes

COS = math.cos(math.radians(1.0))


@pytest.fixture(scope="module")
def frames():
    """Three different frames of one shape: two corridors and one of many lines (chains of
    duplicates for the merge), as edge maps with gradients."""
    import cv2

    grays = [cv2.cvtColor(_corridor(s, size=(320, 240)), cv2.COLOR_BGR2GRAY) for s in (3, 11)]
    grays.append(_lines_image(2))
    return [_edges(g) for g in grays]


def _single(device, maps, max_lines, threshold, refine):
    """The reference: each frame alone through the public ops (compaction, votes,
    device_lines), its accumulators and every table the device lines leave, as numpy."""
    out = []
    for edges, gx, gy in maps:
        ws = H.HoughWorkspace.allocate(edges.shape, device=device, max_lines=max_lines)
        _, votes = _votes(ws, *_on(device, edges, gx, gy))
        dl = H.device_lines(votes, threshold=threshold, radius=2, max_lines=max_lines, refine=refine, workspace=ws)
        assert dl.lines.shape == (max_lines,) and dl.count.shape == (1,)  # one frame's arrays
        out.append({"acc": (votes.shallow.numpy(), votes.steep.numpy()), **_tables(dl, 0),
                    "fetched": H._fetch_lines(ws, max_lines)})
    return out


def _tables(dl, b):
    """Frame ``b``'s results and merge tables (as far as they are written) of DeviceLines ``dl``."""
    tb = dl.workspace.merge
    counts = tb.counts.numpy()[b].copy()
    n = int(counts[2])
    out = {"lines": _row(dl.lines, b), "votes": _row(dl.votes, b), "count": dl.count.numpy().reshape(-1)[b],
           "counts": counts, "peaks": dl.workspace.peak_counts.numpy()[b], "merged": tb.lines.numpy()[b, :n],
           "rc": tb.rc.numpy()[b, :n], "state": tb.state.numpy()[b, :n]}
    return {k: np.array(v) for k, v in out.items()}  # (copies: CPU arrays' numpy() are views)


def _row(a, b):
    """Frame ``b``'s row of a (B, M) array, or a one-frame (M,) array."""
    x = a.numpy()
    return x[b] if a.ndim == 2 else x


def _stacked(device, refs, max_lines, frames):
    """A workspace of batch B and the B frames' accumulators stacked into (B, R, C) arrays."""
    wp = init()
    ws = H.HoughWorkspace.allocate(frames[0][0].shape, device=device, max_lines=max_lines, batch=len(refs))
    acc = tuple(wp.array(np.stack([r["acc"][s] for r in refs]), dtype=wp.int32, device=device) for s in (0, 1))
    return ws, acc


def _batch(device, refs, max_lines, threshold, refine, frames):
    """The frames through the batched launches."""
    ws, acc = _stacked(device, refs, max_lines, frames)
    return ws, H._launch_device_lines(ws, threshold, 2, max_lines, H._HOW[refine], COS, 2.0, acc=acc)


@pytest.mark.parametrize("max_lines, threshold, refine", [(16, 15, "parabola"), (64, 10, "centroid"),
                                                          (4, 30, "none")])
def test_a_batch_of_three_equals_three_single_frames_bit_for_bit(device, frames, max_lines, threshold, refine):
    refs = _single(device, frames, max_lines, threshold, refine)
    ws, dl = _batch(device, refs, max_lines, threshold, refine, frames)
    B = len(refs)
    assert dl.lines.shape == (B, max_lines) and dl.votes.shape == (B, max_lines) and dl.count.shape == (B, 1)
    assert dl.max_lines == max_lines and dl.workspace is ws
    assert len({int(r["counts"][2]) for r in refs}) == len(refs)  # the frames differ
    for b, want in enumerate(refs):
        got = _tables(dl, b)
        for name in ("lines", "votes", "count", "counts", "peaks", "merged", "rc", "state"):
            assert np.array_equal(got[name], want[name]), (b, name)
        fetched = H._fetch_lines(ws, max_lines, frame=b)
        assert len(fetched.lines) > 0
        assert np.array_equal(fetched.lines, want["fetched"].lines) and np.array_equal(fetched.votes,
                                                                                      want["fetched"].votes)


@pytest.mark.parametrize("list_capacity", [None, 4000, 3])
@pytest.mark.parametrize("threshold", [15, 40])
def test_peaks_of_the_listed_cells_equal_the_scan_of_the_spaces(device, frames, monkeypatch, list_capacity,
                                                                 threshold):
    """The chain's votes list the cells that reach the peak threshold, and the peak search
    tests only those (``find_listed_peaks``), or scans the spaces of a frame whose list
    overflowed (forced here by a smaller ``LIST_CAPACITY``: 4000
    overflows some frames' spaces, 3 all): the
    tables of the single-frame op that scans every cell, bit for bit."""
    if list_capacity is not None:
        monkeypatch.setattr(H, "LIST_CAPACITY", list_capacity)  # (3: each thread scans a third of a space)
    refs = _single(device, frames, 32, threshold, "parabola")
    wp = init()
    ws = H.HoughWorkspace.allocate(frames[0][0].shape, device=device, max_lines=32, batch=len(frames))
    edges, gx, gy = (wp.array(np.stack([f[i] for f in frames]), device=device) for i in range(3))
    H._compact_batch(ws, edges, gx, gy)
    H._votes_batch(ws, H._gate_sin2(4.0), list_at=threshold)
    assert ws.listed_for(0, threshold) is not None and ws.listed_for(0, threshold + 1) is None
    listed = ws.listed_counts.numpy()
    for b, want in enumerate(refs):  # every cell with `threshold` votes listed, once
        assert listed[b].tolist() == [int((a >= threshold).sum()) for a in want["acc"]]
    cap = ws.listed[0].shape[1]
    assert {None: not (listed > cap).any(), 3: (listed > cap).all()}.get(list_capacity, True)
    dl = H._launch_device_lines(ws, threshold, 2, 32, H._HOW["parabola"], COS, 2.0)
    for b, want in enumerate(refs):
        got = _tables(dl, b)
        for name in ("lines", "votes", "count", "counts", "peaks", "merged", "rc", "state"):
            assert np.array_equal(got[name], want[name]), (b, name)
        for s in (0, 1):
            if listed[b, s] <= cap:
                cells = {tuple(c) for c in ws.listed[s].numpy()[b, :listed[b, s]]}
                assert cells == {tuple(c) for c in np.argwhere(want["acc"][s] >= threshold)}


def test_a_batch_of_one_takes_per_frame_accumulators(device, frames):
    """B = 1 through the batched entry point with (R, C) accumulators (made a batch of one
    by ``as_batch``): the public op's lines."""
    refs = _single(device, frames[2:], 32, 15, "parabola")
    wp = init()
    ws = H.HoughWorkspace.allocate(frames[2][0].shape, device=device, max_lines=32)
    acc = tuple(wp.array(refs[0]["acc"][s], dtype=wp.int32, device=device) for s in (0, 1))
    dl = H._launch_device_lines(ws, 15, 2, 32, H._HOW["parabola"], COS, 2.0, acc=acc)
    got = _tables(dl, 0)
    for name in ("lines", "votes", "count", "counts", "state"):
        assert np.array_equal(got[name], refs[0][name]), name


def _launches(monkeypatch, run) -> dict:
    """Kernel launches, tiled launches and memsets (``array.zero_``) that ``run()`` makes."""
    wp = init()
    n = {"launch": 0, "tiled": 0, "zero": 0}

    def counting(name, fn):
        def wrapped(*a, **k):
            n[name] += 1
            return fn(*a, **k)
        return wrapped

    with monkeypatch.context() as m:
        m.setattr(wp, "launch", counting("launch", wp.launch))
        m.setattr(wp, "launch_tiled", counting("tiled", wp.launch_tiled))
        m.setattr(wp.array, "zero_", counting("zero", wp.array.zero_))
        run()
    return n


def test_the_launches_do_not_grow_with_the_batch(monkeypatch, frames):
    refs = _single("cpu", frames, 16, 15, "parabola")
    counts = []
    for some in (refs[:1], refs):
        ws, acc = _stacked("cpu", some, 16, frames)
        counts.append(_launches(monkeypatch, lambda: H._launch_device_lines(ws, 15, 2, 16, 2, COS, 2.0, acc=acc)))
    one, three = counts
    # find_peaks and rank_peaks per space, merge_order, pad_lines, compact_kept; the merge
    # block; the peak counts, merge states and kept counts zeroed
    assert one == three == {"launch": 7, "tiled": 1, "zero": 3}, counts


@pytest.mark.parametrize("block_dim", [1, 32])
def test_the_merge_blocks_of_a_batch_are_each_frames_greedy_pass(monkeypatch, frames, block_dim):
    """One block per frame, every line undecided, the blocks' threads interleaved at each
    round's barrier (Warp's cooperative CPU blocks): each frame's greedy answer, as the
    batched launches decided it."""
    from vpaccel.kernels import peaklines as K

    wp = init()
    refs = _single("cpu", frames, 64, 10, "parabola")
    ws, dl = _batch("cpu", refs, 64, 10, "parabola", frames)
    tb = ws.merge
    tb.state.zero_()
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    wp.launch_tiled(K.merge_block, dim=[len(refs)], block_dim=block_dim, device="cpu",
                    inputs=[tb.views[2], tb.lines, tb.rc, COS, 2.0, tb.state])
    for b, want in enumerate(refs):
        state = tb.state.numpy()[b, :int(want["counts"][2])]
        assert (state != 0).all() and (state == 2).any()
        assert np.array_equal(state, want["state"]), b


@pytest.mark.parametrize("bad, err", [(0, ValueError), (-1, ValueError), (1.5, TypeError), ("2", TypeError),
                                      (True, TypeError)])
def test_a_bad_batch_is_refused_by_name(bad, err):
    with pytest.raises(err, match="batch"):
        H.HoughWorkspace.allocate((40, 60), device="cpu", batch=bad)


def test_accumulators_of_another_batch_are_refused_by_name():
    wp = init()
    ws = H.HoughWorkspace.allocate((40, 60), device="cpu", batch=2)
    acc = tuple(wp.zeros((3, *ws.geometry.shape(s)), dtype=wp.int32, device="cpu") for s in (0, 1))
    with pytest.raises(ValueError, match="acc"):
        H._launch_device_lines(ws, 15, 2, 8, 2, COS, 2.0, acc=acc)
    assert ws.batch == 2 and ws.merge.batch == 2 and ws.cells[0].shape[0] == 2

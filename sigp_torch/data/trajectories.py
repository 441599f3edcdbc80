"""Cutting ``frame ped x y`` recordings (``recordings.py``) into windows (``windows.py``).

Two window kinds are produced from the same frame grid (``frame_step`` frame ids per
time step, ``obs_len`` observed + ``pred_len`` future steps, ``T = obs_len + pred_len``):

* **focal windows** (:func:`focal_windows`): one per (agent, start) pair where the agent
  is observed at every one of the ``T`` frames. Index 0 is that focal agent; every other
  agent observed at *any* of the ``T`` frames follows as a neighbour, nearest first
  (see :func:`focal_windows`), with a per-step mask for partial tracks.
* **scene windows** (:func:`scene_windows`): one per start frame at which at least one
  agent is complete; every agent observed in the window is listed (complete agents
  first), with a ``complete`` flag so each complete agent can play the robot in turn.

Padded or unobserved entries are always 0 with ``mask == False`` (never NaN).
Every candidate that is not kept is counted, with its reason, in a
:class:`WindowSummary`; nothing is dropped silently.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from .recordings import (  # noqa: F401  (re-exported: the names of this module before the split)
    ETH_TRUE_DT, FRAME_STEP, NOMINAL_DT, REJECT_GAP, REJECT_NO_COMPLETE, REJECT_TOO_SHORT, REJECT_TRACK_ENDS,
    Recording, _as_recordings, load_recording, load_recordings, scene_of, time_step)

__all__ = [
    "NOMINAL_DT",
    "ETH_TRUE_DT",
    "FRAME_STEP",
    "Recording",
    "Window",
    "WindowBatch",
    "WindowSummary",
    "TrajectoryWindows",
    "load_recording",
    "load_recordings",
    "scene_of",
    "time_step",
    "focal_windows",
    "scene_windows",
    "collate_windows",
    "REJECT_TOO_SHORT",
    "REJECT_GAP",
    "REJECT_TRACK_ENDS",
    "REJECT_NO_COMPLETE",
]

from .windows import Window, WindowBatch, WindowSummary, collate_windows  # noqa: F401,E402


class _Grid:
    """Dense (ped, step) layout of one recording on its frame grid."""

    def __init__(self, rec: Recording, frame_step: int, seq_len: int, stride: int = 1):
        if frame_step <= 0:
            raise ValueError(f"frame_step must be positive, got {frame_step}")
        f0 = int(rec.frames.min())
        off = rec.frames - f0
        bad = np.flatnonzero(off % frame_step)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"{rec.path}, line {int(rec.line_numbers[i])}: frame id {int(rec.frames[i])} "
                f"is not on the grid {f0} + k*{frame_step} of this file"
            )
        self.rec = rec
        self.name = rec.name
        self.scene = rec.scene
        self.path = str(rec.path)
        self.f0 = f0
        self.step = frame_step
        g = self._compressed_steps(off // frame_step, seq_len, stride)
        self.num_steps = int(g.max()) + 1
        self.peds, p = np.unique(rec.ped_ids, return_inverse=True)
        n_p, n_g = self.peds.shape[0], self.num_steps
        self.present = np.zeros((n_p, n_g), dtype=bool)
        self.present[p, g] = True
        self.pos = np.zeros((n_p, n_g, 2), dtype=np.float64)
        self.pos[p, g] = rec.positions
        # counts of observations in [s, s + T) and in [s, last_p + 1)
        cs = np.zeros((n_p, n_g + seq_len + 1), dtype=np.int64)
        np.cumsum(self.present, axis=1, out=cs[:, 1 : n_g + 1])
        cs[:, n_g + 1 :] = cs[:, n_g : n_g + 1]
        self.cs = cs
        self.n_obs = cs[:, n_g]
        self.last = n_g - 1 - np.argmax(self.present[:, ::-1], axis=1)

    def _compressed_steps(self, steps: np.ndarray, seq_len: int, stride: int) -> np.ndarray:
        """Grid steps with long empty stretches shortened, so that memory follows the rows,
        not the frame range (a file with a huge frame gap would allocate frames x people).

        A stretch of ``e`` steps in which nobody is present becomes ``c`` steps,
        ``seq_len <= c < seq_len + stride`` with ``c = e (mod stride)``: no window fits
        in it either way, every window reaching into it is rejected for the same
        reason, and the strided start times keep their phase, so the windows and
        the summary are those of the full grid. ``frame_of_step`` maps the
        compressed steps back to frame ids.
        """
        occupied = np.unique(steps)
        empty = np.diff(occupied) - 1
        long_ = empty > seq_len + stride
        short = np.where(long_, empty - stride * ((empty - seq_len) // stride), empty)
        new_occ = np.concatenate(([0], np.cumsum(short + 1))).astype(np.int64)
        frame_of = np.empty(int(new_occ[-1]) + 1, dtype=np.int64)
        # every compressed step: the frame of its occupied step plus the steps after it
        owner = np.searchsorted(new_occ, np.arange(frame_of.shape[0]), side="right") - 1
        frame_of[:] = self.f0 + self.step * (occupied[owner] + (np.arange(frame_of.shape[0]) - new_occ[owner]))
        self.frame_of_step = frame_of
        return new_occ[np.searchsorted(occupied, steps)]


def _frames_of(grid: _Grid, s: int, seq_len: int) -> np.ndarray:
    return grid.frame_of_step[s + np.arange(seq_len, dtype=np.int64)]


class TrajectoryWindows(torch.utils.data.Dataset):
    """Lazily materialised windows (a map-style ``Dataset`` of :class:`Window`).

    Build it with :func:`focal_windows` or :func:`scene_windows`. ``summary`` holds the
    :class:`WindowSummary`; ``collate`` is :func:`collate_windows`.
    """

    collate = staticmethod(collate_windows)

    def __init__(self, grids, index, *, kind, obs_len, pred_len, max_neighbours, dtype,
                 true_eth_time, summary):
        self._grids: list[_Grid] = grids
        self._index: np.ndarray = index  # (N, 3): grid idx, start step, focal ped idx (-1 for scene)
        self.kind = kind
        self.obs_len = obs_len
        self.pred_len = pred_len
        self.max_neighbours = max_neighbours
        self.dtype = dtype
        self.true_eth_time = true_eth_time
        self.summary: WindowSummary = summary
        t = obs_len + pred_len
        steps = np.arange(t)
        # ranking key of the steps: distance to the last observed step, earlier on ties
        self._step_key = np.abs(steps - (obs_len - 1)) * 2 + (steps > obs_len - 1)
        self._dts = [time_step(g.scene, true_eth_time) for g in grids]

    @property
    def recordings(self) -> list[Recording]:
        return [g.rec for g in self._grids]

    def __len__(self) -> int:
        return int(self._index.shape[0])

    def __iter__(self) -> Iterator[Window]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Window:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"window index {i} out of range ({n})")
        gi, s, focal = (int(v) for v in self._index[i])
        grid = self._grids[gi]
        t = self.obs_len + self.pred_len
        cnt = grid.cs[:, s + t] - grid.cs[:, s]
        if self.kind == "focal":
            agents = self._neighbour_order(grid, s, focal, cnt)
        else:
            complete = np.flatnonzero(cnt == t)
            partial = np.flatnonzero((cnt > 0) & (cnt < t))
            agents = np.concatenate([complete, partial])
        return self._make(gi, s, agents, cnt)

    def _neighbour_order(self, grid: _Grid, s: int, focal: int, cnt: np.ndarray) -> np.ndarray:
        t = self.obs_len + self.pred_len
        others = np.flatnonzero(cnt > 0)
        others = others[others != focal]
        if others.size:
            to = self.obs_len - 1
            pres = grid.present[others, s : s + t]
            # step used for ranking: the last observed step if present there, otherwise
            # the observed step nearest to it (earlier one on ties)
            ref = np.argmin(np.where(pres, self._step_key, 4 * t), axis=1)
            p_n = grid.pos[others, s + ref]
            p_f = grid.pos[focal, s + ref]
            d = np.linalg.norm(p_n - p_f, axis=1)
            absent = ~pres[:, to]
            order = np.lexsort((grid.peds[others], d, absent))
            others = others[order]
            if self.max_neighbours is not None:
                others = others[: self.max_neighbours]
        return np.concatenate([[focal], others]).astype(np.int64)

    def _make(self, gi: int, s: int, agents: np.ndarray, cnt: np.ndarray) -> Window:
        t = self.obs_len + self.pred_len
        grid = self._grids[gi]
        return Window(
            positions=torch.from_numpy(grid.pos[agents, s : s + t]).to(self.dtype),
            mask=torch.from_numpy(grid.present[agents, s : s + t].copy()),
            ped_ids=torch.from_numpy(grid.peds[agents].copy()),
            complete=torch.from_numpy(cnt[agents] == t),
            frames=torch.from_numpy(_frames_of(grid, s, t)),
            scene=grid.scene,
            recording=grid.name,
            path=grid.path,
            start_frame=int(grid.frame_of_step[s]),
            obs_len=self.obs_len,
            pred_len=self.pred_len,
            dt=self._dts[gi],
            kind=self.kind,
        )

    def windows(self) -> list[Window]:
        """All windows as a list (materialises everything)."""
        return list(self)

    def __repr__(self) -> str:
        return f"TrajectoryWindows({self.summary})"


def _build(source, obs_len, pred_len, frame_step, stride, kind, max_neighbours, dtype,
           true_eth_time) -> TrajectoryWindows:
    if obs_len < 1 or pred_len < 0:
        raise ValueError(f"need obs_len >= 1 and pred_len >= 0, got {obs_len}, {pred_len}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if max_neighbours is not None and max_neighbours < 0:
        raise ValueError(f"max_neighbours must be >= 0 or None, got {max_neighbours}")
    recs = _as_recordings(source)
    t = obs_len + pred_len
    grids = [_Grid(r, frame_step, t, stride) for r in recs]
    reasons = (
        [REJECT_TOO_SHORT, REJECT_GAP, REJECT_TRACK_ENDS] if kind == "focal" else [REJECT_NO_COMPLETE]
    )
    rejected = dict.fromkeys(reasons, 0)
    per_rec: dict[str, dict[str, int]] = {}
    index_parts = []
    slots = complete_total = dropped = capped = candidates = 0
    for gi, g in enumerate(grids):
        starts = np.arange(0, g.num_steps, stride)
        pres_s = g.present[:, starts]  # (P, S) candidate pairs
        cnt = g.cs[:, starts + t] - g.cs[:, starts]  # obs in window
        complete = cnt == t
        anyp = cnt > 0
        n_any = anyp.sum(axis=0)  # agents listed per start
        n_complete = complete.sum(axis=0)
        d = {"windows": 0, "candidates": 0, **dict.fromkeys(reasons, 0)}
        if kind == "focal":
            cand = pres_s
            kept = cand & complete
            rej = cand & ~complete
            short = rej & (g.n_obs[:, None] < t)
            end = np.minimum(starts[None, :] + t, g.last[:, None] + 1)
            idx_p = np.arange(g.peds.shape[0])[:, None]
            in_track = g.cs[idx_p, end] - g.cs[:, starts]
            gap = rej & ~short & (in_track < end - starts[None, :])
            ends = rej & ~short & ~gap
            d[REJECT_TOO_SHORT] = int(short.sum())
            d[REJECT_GAP] = int(gap.sum())
            d[REJECT_TRACK_ENDS] = int(ends.sum())
            s_idx, p_idx = np.nonzero(kept.T)  # ordered by start, then ped id
            d["candidates"] = int(cand.sum())
            d["windows"] = int(kept.sum())
            n_neigh = n_any[s_idx] - 1
            if max_neighbours is not None:
                over = np.maximum(n_neigh - max_neighbours, 0)
                dropped += int(over.sum())
                capped += int((over > 0).sum())
                n_neigh = np.minimum(n_neigh, max_neighbours)
            slots += int((n_neigh + 1).sum())
            # complete agents listed per window: all complete ones without a cap; with a
            # cap it depends on which neighbours are kept, so those windows are ranked
            if max_neighbours is None:
                complete_total += int(n_complete[s_idx].sum())
            else:
                complete_total += _count_complete_capped(g, starts, s_idx, p_idx, obs_len, t,
                                                         max_neighbours)
            index_parts.append(
                np.stack([np.full_like(p_idx, gi), starts[s_idx], p_idx], axis=1)
            )
        else:
            cand = pres_s.any(axis=0)
            kept = cand & (n_complete > 0)
            d["candidates"] = int(cand.sum())
            d["windows"] = int(kept.sum())
            d[REJECT_NO_COMPLETE] = int((cand & ~kept).sum())
            slots += int(n_any[kept].sum())
            complete_total += int(n_complete[kept].sum())
            ks = starts[kept]
            index_parts.append(np.stack([np.full_like(ks, gi), ks, np.full_like(ks, -1)], axis=1))
        candidates += d["candidates"]
        for r in reasons:
            rejected[r] += d[r]
        key = g.rec.name
        if key in per_rec:  # same stem from two folders
            key = str(g.rec.path)
        per_rec[key] = d
    index = (
        np.concatenate(index_parts).astype(np.int64) if index_parts else np.zeros((0, 3), np.int64)
    )
    summary = WindowSummary(
        kind=kind,
        obs_len=obs_len,
        pred_len=pred_len,
        frame_step=frame_step,
        stride=stride,
        max_neighbours=max_neighbours if kind == "focal" else None,
        num_recordings=len(grids),
        num_windows=int(index.shape[0]),
        candidates=candidates,
        rejected=rejected,
        agent_slots=slots,
        complete_agents=complete_total,
        neighbours_dropped=dropped,
        windows_capped=capped,
        per_recording=per_rec,
    )
    summary.check()
    return TrajectoryWindows(
        grids,
        index,
        kind=kind,
        obs_len=obs_len,
        pred_len=pred_len,
        max_neighbours=max_neighbours if kind == "focal" else None,
        dtype=dtype,
        true_eth_time=true_eth_time,
        summary=summary,
    )


def _count_complete_capped(g, starts, s_idx, p_idx, obs_len, t, max_neighbours) -> int:
    ds = TrajectoryWindows([g], None, kind="focal", obs_len=obs_len, pred_len=t - obs_len,
                           max_neighbours=max_neighbours, dtype=torch.float64,
                           true_eth_time=False, summary=None)
    total = 0
    for si, pi in zip(s_idx, p_idx):
        s = int(starts[si])
        cnt = g.cs[:, s + t] - g.cs[:, s]
        agents = ds._neighbour_order(g, s, int(pi), cnt)
        total += int((cnt[agents] == t).sum())
    return total


def focal_windows(
    source,
    obs_len: int = 8,
    pred_len: int = 12,
    *,
    frame_step: int = FRAME_STEP,
    stride: int = 1,
    max_neighbours: int | None = None,
    dtype: torch.dtype = torch.float32,
    true_eth_time: bool = False,
) -> TrajectoryWindows:
    """Focal-agent windows (strict protocol).

    Args:
        source: a :class:`Recording`, a list of them, or path(s) of files/directories.
        obs_len, pred_len: observed and future steps (``T = obs_len + pred_len``).
        frame_step: frame ids per step (10 for ETH/UCY). All frame ids of a file must lie
            on ``first_frame + k * frame_step`` (else ``ValueError``).
        stride: start frames are ``first_frame + k * stride * frame_step``.
        max_neighbours: keep at most this many neighbours (nearest first); the dropped
            ones are counted in the summary.
        dtype: dtype of ``positions``.
        true_eth_time: ``dt`` of eth windows = 0.667 s instead of the nominal 0.4 s.

    A window exists for each (agent, start) pair where the agent is observed at all ``T``
    steps. Neighbours are all other agents observed at any of the ``T`` steps, ordered
    by: observed at the last observed step (``obs_len - 1``) first; then distance to the
    focal agent at that step (for agents not observed there: at their observed step
    nearest to it, the earlier one on ties); then ped id. Windows are ordered by
    recording, start frame, focal ped id.
    """
    return _build(source, obs_len, pred_len, frame_step, stride, "focal", max_neighbours,
                  dtype, true_eth_time)


def scene_windows(
    source,
    obs_len: int = 8,
    pred_len: int = 12,
    *,
    frame_step: int = FRAME_STEP,
    stride: int = 1,
    dtype: torch.dtype = torch.float32,
    true_eth_time: bool = False,
) -> TrajectoryWindows:
    """Scene windows: one per start frame with at least one complete agent.

    Every agent observed at any of the ``T`` steps is listed: complete agents first
    (by ped id), then partial ones (by ped id), with ``complete`` flags. Start frames
    (on the stride grid) at which somebody is observed but nobody is complete are
    counted as ``no_complete_agent``. Arguments as in :func:`focal_windows`.
    """
    return _build(source, obs_len, pred_len, frame_step, stride, "scene", None, dtype,
                  true_eth_time)

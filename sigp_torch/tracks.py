"""Tracker input: people tracks at any rate -> the planner's histories.

A robot's people tracker reports positions at its own rate (10 Hz, irregular,
with ids that appear and vanish); the planner reads ``history`` positions
``dt`` apart per person, aligned so that the last column is "now"
(``SIGPConfig.dt``, ``SIGPConfig.history``). ``TrackBuffer`` keeps the recent
observations of every id and resamples them::

    buf = TrackBuffer(dt=0.4, history=8)
    buf.update(t, ids, positions)          # every tracker message (t in s)
    peds_history, peds_mask, ids = buf.scene(now)
    out = planner.plan(robot_history, goal, peds_history, peds_mask)

A tracker that also measures people's sizes passes ``radii`` to ``update``;
``buf.radius(ids, default)`` gives each id's latest radius for
``plan(..., peds_radius=...)``.

At each query time ``now - (history - 1 - j) * dt`` a person's position is the
linear interpolation of the two observations around it, when they are at most
``max_gap`` seconds apart; an exact observation is used as is
(``resample.interpolate_track``, the rule ``data.bags`` resamples recordings by). Query times
before a person's first or after their last observation are masked (nothing
is extrapolated), so an id that vanishes becomes masked step by step and is
dropped once no query time of the window sees it. Observations older than
the window are forgotten (memory stays proportional to the window).
"""
from bisect import bisect_left
from typing import Dict, Hashable, List, Optional, Sequence, Tuple

import math

import numpy as np
import torch

from .resample import interpolate_track

__all__ = ["TrackBuffer"]


class TrackBuffer:
    """Recent tracks of people, resampled at the planner's step (see the module docstring).

    Args:
        dt: planner step (s), ``SIGPConfig.dt``.
        history: positions per person, ``SIGPConfig.history``.
        max_gap: longest gap (s) between two observations of one id that is
            interpolated across (default ``1.5 * dt``); a query time inside a
            longer gap is masked unless it hits an observation exactly.
        dtype: dtype of the returned history (float64: map coordinates keep
            their precision; the planner shifts to its local frame first).
    """

    def __init__(self, dt: float = 0.4, history: int = 8, max_gap: Optional[float] = None,
                 dtype: torch.dtype = torch.float64) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"TrackBuffer: dt must be a finite number > 0 (s), got {dt!r}")
        if isinstance(history, bool) or not isinstance(history, int) or history < 1:
            raise ValueError(f"TrackBuffer: history must be an integer >= 1, got {history!r}")
        gap = 1.5 * float(dt) if max_gap is None else max_gap
        if not (isinstance(gap, (int, float)) and math.isfinite(gap) and gap > 0):
            raise ValueError(f"TrackBuffer: max_gap must be a finite number > 0 (s), got {max_gap!r}")
        self.dt = float(dt)
        self.history = int(history)
        self.max_gap = float(gap)
        self.dtype = dtype
        self._times: Dict[Hashable, List[float]] = {}
        self._xy: Dict[Hashable, List[Tuple[float, float]]] = {}
        self._order: List[Hashable] = []  # ids in order of first appearance
        self._radius: Dict[Hashable, float] = {}  # the latest radius each id was reported with
        self.last_time: Optional[float] = None

    @property
    def window(self) -> float:
        """Seconds between the oldest and the newest query time."""
        return (self.history - 1) * self.dt

    def update(self, t: float, ids: Sequence[Hashable], positions, radii=None) -> None:
        """Add one tracker message: time ``t`` (s, strictly after the previous
        update's), ``ids`` (``k`` distinct hashable ids) and ``positions`` ``(k, 2)``
        (m). An id missing from a message is simply not observed at ``t``.
        ``radii`` ``(k,)`` (m, optional): each id's body radius as measured now
        (``radius`` reads the latest)."""
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f"TrackBuffer.update: t must be a finite number of seconds, got {t!r}")
        t = float(t)
        if self.last_time is not None and not t > self.last_time:
            what = "repeats" if t == self.last_time else "is before"
            raise ValueError(f"TrackBuffer.update: t={t!r} {what} the previous update's time {self.last_time!r}; "
                             f"messages must arrive in time order (drop or reorder them first)")
        ids = list(ids)
        pos = torch.as_tensor(positions, dtype=torch.float64)
        if pos.numel() == 0 and not ids:
            pos = pos.reshape(0, 2)
        if pos.dim() != 2 or pos.shape[-1] != 2 or pos.shape[0] != len(ids):
            raise ValueError(f"TrackBuffer.update: positions must have shape ({len(ids)}, 2) for {len(ids)} ids, "
                             f"got {tuple(pos.shape)}")
        if len(set(ids)) != len(ids):
            seen = set()
            dup = next(i for i in ids if i in seen or seen.add(i))
            raise ValueError(f"TrackBuffer.update: id {dup!r} appears twice in the message at t={t!r}")
        bad = ~torch.isfinite(pos).all(-1)
        if bool(bad.any()):
            i = int(torch.nonzero(bad)[0])
            raise ValueError(f"TrackBuffer.update: position of id {ids[i]!r} at t={t!r} is not finite "
                             f"({pos[i].tolist()}); leave the id out of the message instead")
        rad: Optional[List[float]] = None
        if radii is not None:
            given = torch.as_tensor(radii, dtype=torch.float64)
            r = given.reshape(-1)
            if r.shape[0] != len(ids):
                raise ValueError(f"TrackBuffer.update: radii must have shape ({len(ids)},) for {len(ids)} ids, "
                                 f"got {tuple(given.shape)}")
            bad = ~(torch.isfinite(r) & (r >= 0))
            if bool(bad.any()):
                i = int(torch.nonzero(bad)[0])
                raise ValueError(f"TrackBuffer.update: radius of id {ids[i]!r} at t={t!r} is {float(r[i])!r}; "
                                 f"expected a finite radius >= 0 (m)")
            rad = r.tolist()
        for i, pid in enumerate(ids):
            if pid not in self._times:
                self._times[pid] = []
                self._xy[pid] = []
                self._order.append(pid)
            self._times[pid].append(t)
            self._xy[pid].append((float(pos[i, 0]), float(pos[i, 1])))
            if rad is not None:
                self._radius[pid] = rad[i]
        self.last_time = t
        self._forget(t - self.window - self.max_gap)

    def _forget(self, before: float) -> None:
        """Drop observations older than ``before`` (keeping one for interpolation) and empty ids."""
        for pid in list(self._order):
            ts = self._times[pid]
            cut = bisect_left(ts, before) - 1
            if cut > 0:
                del ts[:cut]
                del self._xy[pid][:cut]
            if ts[-1] < before:
                del self._times[pid], self._xy[pid]
                self._radius.pop(pid, None)
                self._order.remove(pid)

    def scene(self, now: Optional[float] = None) -> Tuple[torch.Tensor, torch.Tensor, List[Hashable]]:
        """``peds_history (n, history, 2)``, ``peds_mask (n, history)`` and the ``n`` ids
        (in order of first appearance) of everybody observed within the window
        ending at ``now`` (default: the last update's time; at most ``max_gap``
        earlier, since older observations are forgotten; later: people are
        masked past their last observation)."""
        if now is None:
            now = self.last_time if self.last_time is not None else 0.0
        if isinstance(now, bool) or not isinstance(now, (int, float)) or not math.isfinite(now):
            raise ValueError(f"TrackBuffer.scene: now must be a finite number of seconds, got {now!r}")
        if self.last_time is not None and now < self.last_time - self.max_gap:
            raise ValueError(f"TrackBuffer.scene: now={now!r} is more than max_gap ({self.max_gap} s) before the "
                             f"last update ({self.last_time!r}); the buffer keeps only the window before its "
                             f"newest message")
        m = self.history
        times = [float(now) - (m - 1 - j) * self.dt for j in range(m)]
        rows, masks, ids = [], [], []
        for pid in self._order:
            vals, ok = interpolate_track(np.asarray(self._times[pid]), np.asarray(self._xy[pid]), np.asarray(times),
                                         self.max_gap, tol=1e-9)
            if not ok.any():
                continue
            rows.append(vals)
            masks.append(ok)
            ids.append(pid)
        hist = torch.from_numpy(np.asarray(rows, dtype=np.float64).reshape(len(ids), m, 2)).to(self.dtype)
        mask = torch.from_numpy(np.asarray(masks, dtype=bool).reshape(len(ids), m))
        return hist, mask, ids

    def radius(self, ids: Sequence[Hashable], default: float) -> torch.Tensor:
        """``(n,)``: the latest radius (m) reported for each of ``ids`` (``scene``'s),
        ``default`` (e.g. ``SIGPConfig.ped_radius``) for an id never reported with one."""
        return torch.tensor([self._radius.get(pid, float(default)) for pid in ids], dtype=self.dtype)

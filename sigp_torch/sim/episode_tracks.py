"""The people's tracks of simulated episodes as ``frame ped x y`` files.

``sigp simulate --tracks DIR`` writes ``DIR/<scenario>_seed<seed>_<planner>_<index>.txt``
per episode: the true positions of the simulated people (not the robot, not the noisy
observations the planner sees), resampled at 0.4 s as in ETH/UCY (frame
``10 k`` at ``k * 0.4`` s after the episode's first state), tab-separated, so
that ``sigp evaluate --data DIR`` scores a crowd model's predictions on the
simulated people and ``training`` can learn from them like any recording.

Resampling is linear between two consecutive states of the simulation (its
own ``dt``) and never extrapolates; a person who leaves the scene and comes
back (``humans_present`` false in between) gets a new id for every unbroken
presence, as the multisite conversions do for gaps. Ids count from 1 in order
of first appearance (then simulation index).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..data.bags import resample_tracks
from ..data.recordings import FRAME_STEP, NOMINAL_DT

__all__ = ["PERIOD", "FRAME_STEP", "episode_tracks", "write_episode_tracks", "tracks_file_name"]

#: Time between two rows of a track (s), as in ETH/UCY (the recordings' nominal step; the
#: frame number steps by ``FRAME_STEP`` per row).
PERIOD = NOMINAL_DT


def _runs(present: np.ndarray) -> Sequence[tuple[int, int]]:
    """``(first, last)`` state indices of each unbroken run of ``True`` in ``present (S + 1,)``."""
    runs = []
    start = None
    for k, p in enumerate(present):
        if p and start is None:
            start = k
        if not p and start is not None:
            runs.append((start, k - 1))
            start = None
    if start is not None:
        runs.append((start, len(present) - 1))
    return runs


def episode_tracks(humans_pos: np.ndarray, humans_present: np.ndarray, dt: float,
                   period: float = PERIOD) -> np.ndarray:
    """Rows ``(frame, ped, x, y)`` ``(R, 4)`` of the people of one episode, sorted by
    frame then ped.

    Args:
        humans_pos: ``(S + 1, n, 2)`` positions at the states (state ``k`` at ``k * dt``).
        humans_present: ``(S + 1, n)`` bool, True where the person is in the scene.
        dt: the simulation step (s); period: the resampling step (s).

    Each unbroken presence is one track of ``data.bags.resample_tracks`` (the
    resampler of recorded bags: linear between states, never across a gap, never
    extrapolated), then numbered in order of first frame, then simulation index.
    """
    if not (dt > 0 and period > 0):
        raise ValueError(f"episode_tracks: dt and period must be > 0, got {dt} and {period}")
    pos = np.asarray(humans_pos, dtype=np.float64)
    present = np.asarray(humans_present, dtype=bool)
    times, runs, points, person = [], [], [], []  # per presence: state times (ns), run id, positions; its person
    for i in range(pos.shape[1]):
        for first, last in _runs(present[:, i]):
            k = np.arange(first, last + 1)
            times.append(np.round(k * dt * 1e9).astype(np.int64))
            runs.append(np.full(k.size, len(person)))
            points.append(pos[first:last + 1, i])
            person.append(i)
    if not person:
        return np.zeros((0, 4))
    try:
        frames, ids, xy = resample_tracks(np.concatenate(times), np.concatenate(runs), np.concatenate(points),
                                          dt=period, max_gap=1.5 * dt, frame_step=FRAME_STEP, what="episode")
    except ValueError:  # no presence covers a grid time (the run ids make every time stamp unique)
        return np.zeros((0, 4))
    # rows are sorted by frame, so a run's first row is its first frame
    seen, first_row = np.unique(ids, return_index=True)
    rank = np.lexsort((np.asarray(person)[seen], frames[first_row]))
    new_id = np.empty(len(person), dtype=np.int64)
    new_id[seen[rank]] = np.arange(1, seen.size + 1)
    out = np.column_stack((frames, new_id[ids], xy)).astype(np.float64)
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def tracks_file_name(planner: str, index: int, run: str | None = None) -> str:
    """``<run>_<planner>_<index>.txt`` (``<planner>_<index>.txt`` without ``run``).

    ``run`` names the run (``sigp simulate``: ``<scenario>_seed<seed>``), so that
    the files of two runs never share a name: a checkpoint's training files and
    the data it is evaluated on are told apart by name (``data.provenance``). Characters
    other than letters, digits, ``.``, ``_`` and ``-`` in ``run`` become ``_``."""
    if not run:
        return f"{planner}_{index}.txt"
    safe = "".join(c if c.isascii() and (c.isalnum() or c in "._-") else "_" for c in run)
    return f"{safe}_{planner}_{index}.txt"


def write_episode_tracks(results: dict[str, list], out_dir: Path | str, period: float = PERIOD,
                         run: str | None = None) -> list[Path]:
    """One tracks file per episode (``tracks_file_name`` with ``run``) in ``out_dir``;
    an episode with no one in it is skipped. Returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for planner, rs in results.items():
        for r in rs:
            rows = episode_tracks(r.humans_pos, r.humans_present, float(r.dt), period)
            if rows.shape[0] == 0:
                continue
            path = out / tracks_file_name(planner, r.index, run)
            with open(path, "w", encoding="utf-8") as f:
                for frame, ped, x, y in rows:
                    f.write(f"{int(frame)}\t{int(ped)}\t{x:.3f}\t{y:.3f}\n")
            paths.append(path)
    return paths

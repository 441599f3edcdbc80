"""Recorded-crowd replay: ``frame ped x y`` files, tracks, interpolation.

A file has one row per (frame, pedestrian), whitespace separated, four
numbers (ids may be written as floats, e.g. ``780.0 1.0 1.41 -5.68``). Blank
lines are skipped; any other row that is not four finite numbers stops the
load with a ``ValueError`` naming the file and the line.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .scenarios import EpisodeLayout, Replay

__all__ = [
    "Track",
    "Recording",
    "parse_recording",
    "load_recording",
    "track_positions",
    "sample_replay_episode",
]


@dataclass(frozen=True)
class Track:
    ped_id: int
    frames: np.ndarray  # (k,) float frame ids, increasing
    xy: np.ndarray  # (k, 2)

    def path_length(self) -> float:
        return float(np.linalg.norm(np.diff(self.xy, axis=0), axis=1).sum()) if len(self.xy) > 1 else 0.0


@dataclass(frozen=True)
class Recording:
    path: str
    tracks: tuple[Track, ...]

    @property
    def stem(self) -> str:
        return Path(self.path).stem


def _parse_rows(path: str) -> np.ndarray:
    """Row-by-row parser with precise errors (``file:line``)."""
    rows: list[tuple[float, float, float, float]] = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            parts = text.split()
            if len(parts) != 4:
                raise ValueError(
                    f"{path}:{lineno}: expected 4 whitespace-separated numbers "
                    f"(frame ped x y), got {len(parts)} fields: {text!r}"
                )
            try:
                vals = tuple(float(p) for p in parts)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: not a number in row {text!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"{path}:{lineno}: non-finite value in row {text!r}")
            if not (vals[0].is_integer() and vals[1].is_integer()):
                raise ValueError(f"{path}:{lineno}: frame and ped ids must be integers, got {text!r}")
            rows.append(vals)  # type: ignore[arg-type]
    return np.asarray(rows, dtype=float).reshape(-1, 4)


def parse_recording(path: os.PathLike | str) -> Recording:
    """Parse one ``frame ped x y`` file into per-person tracks (sorted by frame).

    A malformed row raises ``ValueError("FILE:LINE: ...")``.
    """
    path = str(path)
    arr = None
    try:  # fast path; any problem falls back to the precise row-by-row parser
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fast = np.loadtxt(path, dtype=float, ndmin=2)
        if (
            fast.shape[1] == 4
            and np.all(np.isfinite(fast))
            and np.all(fast[:, :2] == np.round(fast[:, :2]))
        ):
            arr = fast
    except ValueError:
        pass
    if arr is None or arr.size == 0:
        arr = _parse_rows(path)
    if arr.shape[0] == 0:
        return Recording(path, ())
    tracks = []
    for pid in np.unique(arr[:, 1]):
        sel = arr[arr[:, 1] == pid]
        sel = sel[np.argsort(sel[:, 0], kind="stable")]
        if np.any(np.diff(sel[:, 0]) == 0):
            dup = sel[np.argmax(np.diff(sel[:, 0]) == 0), 0]
            raise ValueError(f"{path}: ped {int(pid)} has two rows at frame {int(dup)}")
        tracks.append(Track(int(pid), sel[:, 0].copy(), sel[:, 2:4].copy()))
    return Recording(path, tuple(tracks))


@lru_cache(maxsize=64)
def _cached(path: str, mtime_ns: int, size: int) -> Recording:
    return parse_recording(path)


def load_recording(path: os.PathLike | str) -> Recording:
    """:func:`parse_recording` with a per-process cache keyed by path and mtime."""
    st = os.stat(path)
    return _cached(str(path), st.st_mtime_ns, st.st_size)


def track_positions(
    tracks: list[tuple[np.ndarray, np.ndarray]], times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of recorded tracks at ``times``.

    ``tracks``: ``(t (k,), xy (k, 2))`` pairs. Returns ``pos (S, n, 2)`` (0
    where absent) and ``present (S, n)``: a person is present from their first
    to their last recorded time (inclusive, with a tiny tolerance) and linearly
    interpolated in between.
    """
    times = np.asarray(times, float)
    S, n = times.shape[0], len(tracks)
    pos = np.zeros((S, n, 2))
    present = np.zeros((S, n), dtype=bool)
    eps = 1e-9
    for i, (t, xy) in enumerate(tracks):
        inside = (times >= t[0] - eps) & (times <= t[-1] + eps)
        if not inside.any():
            continue
        tt = np.clip(times[inside], t[0], t[-1])
        pos[inside, i, 0] = np.interp(tt, t, xy[:, 0])
        pos[inside, i, 1] = np.interp(tt, t, xy[:, 1])
        present[inside, i] = True
    return pos, present


def _frame_dt(scn: "Replay", rec: Recording) -> float:
    return float(scn.frame_dt_overrides.get(rec.stem, scn.frame_dt))


def _recordings(scn: "Replay") -> list[Recording]:
    d = Path(scn.resolved_data_dir)
    if not d.is_dir():
        raise FileNotFoundError(f"replay data_dir not found: {d}")
    paths: set[Path] = set()
    for pattern in scn.files:
        paths.update(p for p in d.glob(pattern) if p.is_file())
    if scn.file is not None:
        paths = {p for p in paths if p.name == scn.file or p.stem == scn.file}
        if not paths:
            raise ValueError(f"replay file {scn.file!r} not found in {d} (patterns {list(scn.files)})")
    if not paths:
        raise ValueError(f"no replay files in {d} matching {list(scn.files)}")
    return [load_recording(p) for p in sorted(paths)]


_ELIGIBLE_CACHE: dict[tuple, tuple[Recording, list[int]]] = {}


def _eligible(scn: "Replay", rec: Recording) -> list[int]:
    """Indices of the tracks of ``rec`` that may play the robot (cached)."""
    key = (
        rec.path, _frame_dt(scn, rec), scn.frame_step, scn.ped_id, scn.min_duration,
        scn.min_path_length, scn.min_neighbors, scn.start_clearance,
    )
    hit = _ELIGIBLE_CACHE.get(key)
    if hit is None or hit[0] is not rec:  # a re-parsed file is a new Recording
        hit = _ELIGIBLE_CACHE[key] = (rec, _eligible_uncached(scn, rec))
    return hit[1]


def _eligible_uncached(scn: "Replay", rec: Recording) -> list[int]:
    fdt = _frame_dt(scn, rec)
    step = scn.frame_step
    out = []
    starts = np.array([tr.frames[0] for tr in rec.tracks])
    ends = np.array([tr.frames[-1] for tr in rec.tracks])
    for i, tr in enumerate(rec.tracks):
        if scn.ped_id is not None and tr.ped_id != scn.ped_id:
            continue
        duration = (tr.frames[-1] - tr.frames[0]) / step * fdt
        if duration < scn.min_duration or tr.path_length() < scn.min_path_length:
            continue
        overlap = (starts <= tr.frames[-1]) & (ends >= tr.frames[0])
        overlap[i] = False
        if int(overlap.sum()) < scn.min_neighbors:
            continue
        # Nobody within start_clearance of the start at the first frame.
        f0 = tr.frames[0]
        crowded = False
        for j in np.flatnonzero(overlap):
            other = rec.tracks[j]
            k = np.flatnonzero(other.frames == f0)
            if k.size and float(np.hypot(*(other.xy[k[0]] - tr.xy[0]))) < scn.start_clearance:
                crowded = True
                break
        if crowded:
            continue
        out.append(i)
    return out


def sample_replay_episode(scn: "Replay", rng: np.random.Generator) -> "EpisodeLayout":
    from .scenarios import EpisodeLayout

    recs = _recordings(scn)
    candidates = [(r, i) for r in recs for i in _eligible(scn, r)]
    if not candidates:
        raise ValueError(
            f"replay: no pedestrian in {scn.resolved_data_dir} satisfies min_duration="
            f"{scn.min_duration}, min_path_length={scn.min_path_length}, "
            f"min_neighbors={scn.min_neighbors}, start_clearance={scn.start_clearance}"
            + (f", ped_id={scn.ped_id}" if scn.ped_id is not None else "")
        )
    rec, ego_idx = candidates[int(rng.integers(len(candidates)))]
    ego = rec.tracks[ego_idx]
    fdt = _frame_dt(scn, rec)
    duration = (ego.frames[-1] - ego.frames[0]) / scn.frame_step * fdt
    time_limit = min(scn.time_limit, max(scn.min_time_limit, scn.time_limit_factor * duration))
    f0 = ego.frames[0]
    f_end = f0 + time_limit / fdt * scn.frame_step
    tracks = []
    ids = []
    for j, tr in enumerate(rec.tracks):
        if j == ego_idx or tr.frames[-1] < f0 or tr.frames[0] > f_end:
            continue
        t = (tr.frames - f0) / scn.frame_step * fdt
        tracks.append((t, tr.xy.copy()))
        ids.append(tr.ped_id)
    n = len(tracks)
    return EpisodeLayout(
        robot_start=ego.xy[0].copy(),
        robot_goal=ego.xy[-1].copy(),
        human_starts=np.array([xy[0] for _, xy in tracks]).reshape(n, 2),
        human_goals=np.array([xy[-1] for _, xy in tracks]).reshape(n, 2),
        human_radii=np.full(n, scn.human_radius, float),
        human_pref_speeds=np.full(n, scn.human_pref_speed, float),
        time_limit=float(time_limit),
        tracks=tracks,
        info={
            "file": rec.stem,
            "ego_ped_id": ego.ped_id,
            "ego_duration": float(duration),
            "ego_path_length": ego.path_length(),
            "ped_ids": ids,
            "frame_dt": fdt,
        },
    )

"""Recorded-crowd replay: the ``replay`` scenario kind (:class:`Replay`),
``frame ped x y`` files, tracks, episode sampling and the replaced person's
own track (the ``human`` baseline). Built on :mod:`.scenario_base`
(:func:`track_positions` is defined there and re-exported here).

A file has one row per (frame, pedestrian), whitespace separated, four
numbers (ids may be written as floats, e.g. ``780.0 1.0 1.41 -5.68``). Files
are read by the project's loader, :func:`sigp_torch.data.load_recording`:
blank lines are skipped; any other row that is not four finite numbers with
integer ids, or a repeated (frame, ped) pair, stops the load with a
``ValueError`` naming the file and the line. A file without rows has no tracks.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import ClassVar, Optional

import numpy as np

from .scenario_base import EpisodeLayout, Scenario, track_positions

__all__ = [
    "Replay",
    "Track",
    "Recording",
    "parse_recording",
    "load_recording",
    "track_positions",
    "sample_replay_episode",
    "reference_states",
    "human_episode",
]


def _default_replay_dir() -> str:
    env = os.environ.get("SIGP_ETH_UCY_DIR")
    if env:
        return env
    # the recordings vendored in the package (no machine-specific fallback)
    return str(Path(__file__).resolve().parents[1] / "data" / "eth_ucy" / "raw" / "all_data")


@dataclass(frozen=True)
class Replay(Scenario):
    """The robot replaces one pedestrian of a recorded ETH/UCY scene.

    Start = that person's first recorded position, goal = their last. The other
    people follow their recorded tracks (non-reactive, linearly interpolated
    from the recording's frames to the simulation's dt; absent before their
    first and after their last frame). The time limit is
    ``min(time_limit, max(min_time_limit, time_limit_factor * duration))`` with
    ``duration`` the replaced person's recorded duration.

    ``data_dir``: any directory of ``frame ped x y`` files (``None``: the
    vendored copy in ``sigp_torch/data/eth_ucy/raw/all_data``; env
    ``SIGP_ETH_UCY_DIR`` wins).
    ``frame_dt_overrides`` maps a file stem to its true seconds per
    ``frame_step`` frame ids (biwi_eth's file runs 10/6 too fast at 0.4 s).

    ``safe_start`` (default on): a drawn person whose episode has someone
    else's recorded path within the radius sum of the start during the first
    second is replaced by another draw among the remaining eligible people
    (``info["spawn_redraws"]`` counts the redraws), so no episode is
    unwinnable (:mod:`~sigp_torch.sim.unwinnable`); ``false`` gives the old
    episodes. The replaced person's own track is ``layout.reference`` (the
    ``human`` baseline row).
    """

    kind: ClassVar[str] = "replay"

    data_dir: Optional[str] = None
    files: tuple[str, ...] = ("*.txt",)
    frame_step: float = 10.0
    frame_dt: float = 0.4
    frame_dt_overrides: dict[str, float] = field(default_factory=dict)
    file: Optional[str] = None  # restrict to one file (stem or name)
    ped_id: Optional[int] = None  # restrict to one person (with ``file``)
    min_duration: float = 8.0
    min_path_length: float = 4.0
    min_neighbors: int = 1
    start_clearance: float = 1.0  # nobody within this of the start at t=0
    time_limit_factor: float = 2.0
    min_time_limit: float = 10.0
    safe_start: bool = True

    @property
    def reactive(self) -> bool:
        return False

    @property
    def resolved_data_dir(self) -> str:
        return self.data_dir if self.data_dir else _default_replay_dir()

    def sample(self, rng: np.random.Generator) -> EpisodeLayout:
        return sample_replay_episode(self, rng)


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


def parse_recording(path: os.PathLike | str) -> Recording:
    """Parse one ``frame ped x y`` file into per-person tracks (sorted by ped
    id, each by frame) with :func:`sigp_torch.data.load_recording`.

    A malformed row raises ``ValueError("FILE, line N: ...")``.
    """
    from ..data import load_recording as _load_rows

    path = str(path)
    with open(path, encoding="utf-8") as fh:
        if not any(line.strip() for line in fh):
            return Recording(path, ())
    rows = _load_rows(path)  # sorted by (frame, ped); duplicates rejected
    order = np.argsort(rows.ped_ids, kind="stable")  # keeps frames ascending per person
    peds = rows.ped_ids[order]
    frames = rows.frames[order].astype(float)
    xy = rows.positions[order]
    cuts = np.flatnonzero(np.diff(peds)) + 1
    tracks = tuple(
        Track(int(peds[a]), frames[a:b].copy(), xy[a:b].copy())
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(peds)])
    )
    return Recording(path, tracks)


@lru_cache(maxsize=64)
def _cached(path: str, mtime_ns: int, size: int) -> Recording:
    return parse_recording(path)


def load_recording(path: os.PathLike | str) -> Recording:
    """:func:`parse_recording` with a per-process cache keyed by path and mtime."""
    st = os.stat(path)
    return _cached(str(path), st.st_mtime_ns, st.st_size)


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


def _episode_layout(scn: "Replay", rec: Recording, ego_idx: int) -> "EpisodeLayout":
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
        reference=((ego.frames - f0) / scn.frame_step * fdt, ego.xy.copy()),
    )


def sample_replay_episode(scn: "Replay", rng: np.random.Generator) -> "EpisodeLayout":
    """Draw an eligible person uniformly (one ``rng.integers`` call) and build
    their episode. With ``scn.safe_start``, a draw whose start someone else's
    track reaches (radius sum) within the first second is replaced by a draw
    among the people not tried yet."""
    recs = _recordings(scn)
    candidates = [(r, i) for r in recs for i in _eligible(scn, r)]
    if not candidates:
        raise ValueError(
            f"replay: no pedestrian in {scn.resolved_data_dir} satisfies min_duration="
            f"{scn.min_duration}, min_path_length={scn.min_path_length}, "
            f"min_neighbors={scn.min_neighbors}, start_clearance={scn.start_clearance}"
            + (f", ped_id={scn.ped_id}" if scn.ped_id is not None else "")
        )
    pick = int(rng.integers(len(candidates)))
    layout = _episode_layout(scn, *candidates[pick])
    if not scn.safe_start:
        return layout
    from .unwinnable import check_layout

    remaining: list[int] = []
    redraws = 0
    while check_layout(scn, layout, visible=False).threatened:
        if redraws == 0:
            remaining = list(range(len(candidates)))
        remaining.remove(pick)
        if not remaining:
            raise ValueError(
                f"replay: every eligible pedestrian in {scn.resolved_data_dir} has someone reaching their "
                "start within the first second (safe_start: false keeps them)"
            )
        pick = remaining[int(rng.integers(len(remaining)))]
        layout = _episode_layout(scn, *candidates[pick])
        redraws += 1
    if redraws:
        layout.info["spawn_redraws"] = redraws
    return layout


def reference_states(scn, layout: "EpisodeLayout") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The replaced person at the simulation's states, with everybody else.

    States ``k = 0 .. S``, ``S = min(ceil(D / dt), ceil(time_limit / dt))``
    with ``D`` the person's recorded duration: their track linearly
    interpolated at ``k * dt`` (held at its last point after ``D``), and the
    other people at the same times (:func:`track_positions`). Returns
    ``pos (S + 1, 2)``, ``others (S + 1, n, 2)``, ``present (S + 1, n)``.
    """
    if layout.reference is None:
        raise ValueError("layout has no reference track (only replay episodes have one)")
    t, xy = (np.asarray(a, float) for a in layout.reference)
    if t.ndim != 1 or xy.shape != (t.shape[0], 2) or t.shape[0] < 1:
        raise ValueError(f"layout.reference must be (times (k,), xy (k, 2)), got {t.shape}, {xy.shape}")
    dt = float(scn.dt)
    S = min(int(math.ceil((t[-1] - t[0]) / dt - 1e-9)), int(math.ceil(layout.time_limit / dt - 1e-9)))
    times = t[0] + np.arange(S + 1) * dt
    tt = np.clip(times, t[0], t[-1])
    pos = np.stack([np.interp(tt, t, xy[:, 0]), np.interp(tt, t, xy[:, 1])], axis=1)
    others, present = track_positions(layout.tracks or [], times)
    return pos, others, present


def human_episode(scn, layout: "EpisodeLayout"):
    """Metrics of the replaced person's own recorded walk (the ``human`` row).

    The same :func:`~sigp_torch.sim.metrics.episode_metrics` as the robot's,
    on :func:`reference_states`, against the same other people, with the
    robot's radius, goal (the person's last point), goal tolerance, preferred
    speed and time limit; the walk is evaluated to the goal even after a
    collision (``stop_at_collision=False``: the person did walk on).
    Returns ``(metrics, positions (S + 1, 2), reference_length)``:
    ``reference_length`` is the path length up to the first state within the
    goal tolerance (the denominator of every row's path length ratio), NaN if
    the person does not get there within the time limit.
    """
    from .metrics import episode_metrics, path_ratio

    pos, others, present = reference_states(scn, layout)
    m = episode_metrics(
        pos, others, scn.dt, layout.robot_goal,
        robot_radius=scn.robot.radius, human_radii=layout.human_radii,
        pref_speed=scn.robot.preferred_speed, goal_tolerance=scn.tolerance,
        time_limit=layout.time_limit, present=present, stop_at_collision=False,
    )
    at_goal = np.flatnonzero(np.linalg.norm(pos - np.asarray(layout.robot_goal, float), axis=1) < scn.tolerance)
    if at_goal.size:
        seg = np.linalg.norm(np.diff(pos[: at_goal[0] + 1], axis=0), axis=1)
        ref = float(seg.sum())
    else:
        ref = math.nan
    m.path_ratio = path_ratio(m, ref)
    return m, pos, ref

"""Loading ``frame ped x y`` trajectory files and cutting them into windows.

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

import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import numpy as np
import torch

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

PathLike = Union[str, os.PathLike]

#: Frame ids per annotation step in the ETH/UCY files.
FRAME_STEP = 10
#: Nominal time per step (10 frame ids) used by the benchmark, seconds.
NOMINAL_DT = 0.4
#: Actual time per row step of ``biwi_eth`` (resampled from a 6-frame-id grid), seconds.
ETH_TRUE_DT = 0.4 * 10.0 / 6.0

#: Rejection reasons of (agent, start) candidates.
REJECT_TOO_SHORT = "track_too_short"  # the agent's whole track has fewer than T observations
REJECT_GAP = "gap_in_track"  # the agent is missing at a step inside the window, before its track ends
REJECT_TRACK_ENDS = "track_ends_in_window"  # the agent's track (or the recording) ends inside the window
#: Rejection reason of scene-window start frames.
REJECT_NO_COMPLETE = "no_complete_agent"

_SCENES = {
    "biwi_eth": "eth",
    "biwi_hotel": "hotel",
    "crowds_zara01": "zara1",
    "crowds_zara02": "zara2",
    "crowds_zara03": "zara3",
    "students001": "univ",
    "students003": "univ",
    "uni_examples": "uni_examples",
}


def _base_recording(stem: str) -> str:
    for suffix in ("_train", "_val"):
        if stem.endswith(suffix):
            return stem[: -len(suffix)]
    return stem


def scene_of(name: str) -> str:
    """Scene label of a recording or file name (``biwi_eth_train.txt`` -> ``eth``).

    ``students001``/``students003`` -> ``univ``; ``crowds_zaraNN`` -> ``zaraN``;
    ``uni_examples`` keeps its own label (it is train/val data even in the univ fold).
    Unknown names map to their base name (``_train``/``_val`` stripped).
    """
    stem = Path(name).name
    if stem.endswith(".txt"):
        stem = stem[:-4]
    base = _base_recording(stem)
    return _SCENES.get(base, base)


def time_step(scene: str, true_eth_time: bool = False) -> float:
    """Seconds per step (10 frame ids) for ``scene``.

    The benchmark convention is 0.4 s everywhere. With ``true_eth_time`` the ETH
    scene (``biwi_eth``, resampled from a 6-frame-id grid) gets its real interval
    of 0.667 s; see the data README.
    """
    if true_eth_time and scene == "eth":
        return ETH_TRUE_DT
    return NOMINAL_DT


# --------------------------------------------------------------------------- loading


@dataclass(frozen=True, eq=False)
class Recording:
    """One ``frame ped x y`` file. Rows are sorted by (frame, ped).

    Attributes:
        path: the file.
        frames: ``(N,)`` int64 frame ids.
        ped_ids: ``(N,)`` int64 pedestrian ids (unique within this file only).
        positions: ``(N, 2)`` float64 metres.
        line_numbers: ``(N,)`` int64, 1-based line of each row in the file.
    """

    path: Path
    frames: np.ndarray
    ped_ids: np.ndarray
    positions: np.ndarray
    line_numbers: np.ndarray

    @property
    def name(self) -> str:
        """File stem, e.g. ``biwi_eth_train``."""
        return self.path.stem

    @property
    def recording(self) -> str:
        """Base recording name, e.g. ``biwi_eth`` for ``biwi_eth_train.txt``."""
        return _base_recording(self.path.stem)

    @property
    def scene(self) -> str:
        return scene_of(self.path.stem)

    @property
    def num_rows(self) -> int:
        return int(self.frames.shape[0])

    @property
    def num_peds(self) -> int:
        return int(np.unique(self.ped_ids).shape[0])

    @property
    def frame_range(self) -> tuple[int, int]:
        return int(self.frames.min()), int(self.frames.max())

    def unique_frames(self) -> np.ndarray:
        return np.unique(self.frames)

    def unique_peds(self) -> np.ndarray:
        return np.unique(self.ped_ids)

    def track(self, ped_id: int) -> tuple[np.ndarray, np.ndarray]:
        """``(frames (n,), positions (n, 2))`` of one pedestrian, sorted by frame."""
        sel = self.ped_ids == ped_id
        if not sel.any():
            raise KeyError(f"{self.path}: no pedestrian with id {ped_id}")
        return self.frames[sel], self.positions[sel]

    @classmethod
    def from_arrays(cls, frames, ped_ids, positions, path: PathLike = "<arrays>") -> "Recording":
        """Build a recording from ``(N,)`` integer frames/ped ids and ``(N, 2)`` positions.

        The same checks as :func:`load_recording` apply ("line" = 1-based row number).
        """
        f = np.asarray(frames)
        p = np.asarray(ped_ids)
        pos = np.asarray(positions, dtype=np.float64)
        if f.ndim != 1 or p.shape != f.shape or pos.shape != (f.shape[0], 2) or f.size == 0:
            raise ValueError(
                f"{path}: need frames (N,), ped_ids (N,), positions (N, 2) with N > 0; got "
                f"{f.shape}, {p.shape}, {pos.shape}"
            )
        for name, arr in (("frame id", f), ("ped id", p)):
            arr_f = arr.astype(np.float64)
            bad = np.flatnonzero(~np.isfinite(arr_f) | (arr_f != np.floor(arr_f)))
            if bad.size:
                raise ValueError(f"{path}, line {bad[0] + 1}: {name} {arr[bad[0]]!r} is not an integer")
        bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
        if bad.size:
            raise ValueError(f"{path}, line {bad[0] + 1}: position {pos[bad[0]]} is not finite")
        ln = np.arange(1, f.shape[0] + 1, dtype=np.int64)
        return _make_recording(Path(path), f.astype(np.int64), p.astype(np.int64), pos.copy(), ln)

    def as_tensors(self, dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
        """``frames``, ``ped_ids`` (int64) and ``positions`` (``dtype``) as torch tensors."""
        return {
            "frames": torch.from_numpy(self.frames.copy()),
            "ped_ids": torch.from_numpy(self.ped_ids.copy()),
            "positions": torch.from_numpy(self.positions.copy()).to(dtype),
        }

    def __repr__(self) -> str:
        lo, hi = self.frame_range
        return (
            f"Recording({self.name!r}, rows={self.num_rows}, peds={self.num_peds}, "
            f"frames={lo}..{hi})"
        )


def _parse_int(token: str, what: str, where: str) -> int:
    try:
        value = float(token)
    except ValueError:
        raise ValueError(f"{where}: {what} {token!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {what} {token!r} is not finite")
    if value != math.floor(value):
        raise ValueError(f"{where}: {what} {token!r} is not an integer")
    return int(value)


def _parse_float(token: str, what: str, where: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise ValueError(f"{where}: {what} {token!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {what} {token!r} is not finite")
    return value


def load_recording(path: PathLike) -> Recording:
    """Read one ``frame ped x y`` file (tab- or space-separated; ids may be floats).

    Blank lines are ignored. Every other line must have exactly four numeric, finite
    columns, with integer-valued frame and ped ids; a (frame, ped) pair may occur once.
    Any violation raises ``ValueError`` whose message starts with ``"<path>, line <n>:"``.
    A file without data rows also raises ``ValueError``.
    """
    path = Path(path)
    frames: list[int] = []
    peds: list[int] = []
    xy: list[tuple[float, float]] = []
    lines: list[int] = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            tokens = line.split()
            if not tokens:
                continue
            where = f"{path}, line {lineno}"
            if len(tokens) != 4:
                raise ValueError(
                    f"{where}: expected 4 columns (frame ped x y), got {len(tokens)}: {line.rstrip()!r}"
                )
            frames.append(_parse_int(tokens[0], "frame id", where))
            peds.append(_parse_int(tokens[1], "ped id", where))
            xy.append((_parse_float(tokens[2], "x", where), _parse_float(tokens[3], "y", where)))
            lines.append(lineno)
    if not frames:
        raise ValueError(f"{path}: no data rows")
    return _make_recording(
        path,
        np.asarray(frames, dtype=np.int64),
        np.asarray(peds, dtype=np.int64),
        np.asarray(xy, dtype=np.float64).reshape(-1, 2),
        np.asarray(lines, dtype=np.int64),
    )


def _make_recording(path: Path, f, p, pos, ln) -> Recording:
    order = np.lexsort((p, f))  # by frame, then ped
    f, p, pos, ln = f[order], p[order], pos[order], ln[order]
    dup = np.flatnonzero((f[1:] == f[:-1]) & (p[1:] == p[:-1]))
    if dup.size:
        a, b = sorted((int(ln[dup[0]]), int(ln[dup[0] + 1])))
        raise ValueError(
            f"{path}, line {b}: duplicated (frame, ped) = ({f[dup[0]]}, {p[dup[0]]}), "
            f"first seen on line {a}"
        )
    for arr in (f, p, pos, ln):
        arr.setflags(write=False)
    return Recording(path=path, frames=f, ped_ids=p, positions=pos, line_numbers=ln)


def _expand_paths(paths: PathLike | Iterable[PathLike]) -> list[Path]:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out: list[Path] = []
    for item in paths:
        item = Path(item)
        if item.is_dir():
            found = sorted(q for q in item.glob("*.txt") if q.is_file())
            if not found:
                raise ValueError(f"{item}: directory holds no .txt files")
            out.extend(found)
        elif item.is_file():
            out.append(item)
        else:
            raise FileNotFoundError(f"{item}: no such file or directory")
    return out


def load_recordings(paths: PathLike | Iterable[PathLike]) -> list[Recording]:
    """Load a file, a directory (all ``*.txt`` in it, sorted by name), or a list of these."""
    return [load_recording(p) for p in _expand_paths(paths)]


def _as_recordings(source) -> list[Recording]:
    if isinstance(source, Recording):
        return [source]
    if isinstance(source, (str, os.PathLike)):
        return load_recordings(source)
    items = list(source)
    if all(isinstance(r, Recording) for r in items):
        return items
    out: list[Recording] = []
    for r in items:
        out.extend(_as_recordings(r))
    return out


# --------------------------------------------------------------------------- windows


@dataclass
class Window:
    """One window of ``T = obs_len + pred_len`` steps.

    Attributes:
        positions: ``(A, T, 2)``; 0 where not observed.
        mask: ``(A, T)`` bool, True where observed.
        ped_ids: ``(A,)`` int64 ids (within ``path``).
        complete: ``(A,)`` bool, agent observed at all ``T`` steps.
        frames: ``(T,)`` int64 frame ids of the steps.
        scene, recording, path: where it comes from (``scene_of``, file stem, file).
        start_frame: frame id of step 0.
        obs_len, pred_len: split of the ``T`` steps.
        dt: seconds per step.
        kind: ``"focal"`` (index 0 is the focal agent) or ``"scene"``.
    """

    positions: torch.Tensor
    mask: torch.Tensor
    ped_ids: torch.Tensor
    complete: torch.Tensor
    frames: torch.Tensor
    scene: str
    recording: str
    path: str
    start_frame: int
    obs_len: int
    pred_len: int
    dt: float
    kind: str

    @property
    def num_agents(self) -> int:
        return int(self.positions.shape[0])

    @property
    def seq_len(self) -> int:
        return self.obs_len + self.pred_len

    @property
    def obs(self) -> torch.Tensor:
        return self.positions[:, : self.obs_len]

    @property
    def fut(self) -> torch.Tensor:
        return self.positions[:, self.obs_len :]

    @property
    def obs_mask(self) -> torch.Tensor:
        return self.mask[:, : self.obs_len]

    @property
    def fut_mask(self) -> torch.Tensor:
        return self.mask[:, self.obs_len :]

    @property
    def last_obs_frame(self) -> int:
        return int(self.frames[self.obs_len - 1])


@dataclass
class WindowBatch:
    """Padded batch of windows: ``B`` windows, up to ``A`` agents each.

    ``positions (B, A, T, 2)``, ``mask (B, A, T)``, ``agent_mask (B, A)`` (real agent
    vs padding), ``complete (B, A)``, ``ped_ids (B, A)`` (-1 for padding),
    ``frames (B, T)``, ``start_frames (B,)``, ``dt (B,)``. Padding is 0 / False.
    """

    positions: torch.Tensor
    mask: torch.Tensor
    agent_mask: torch.Tensor
    complete: torch.Tensor
    ped_ids: torch.Tensor
    frames: torch.Tensor
    start_frames: torch.Tensor
    dt: torch.Tensor
    scenes: list[str]
    recordings: list[str]
    paths: list[str]
    obs_len: int
    pred_len: int
    kind: str

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def obs(self) -> torch.Tensor:
        return self.positions[:, :, : self.obs_len]

    @property
    def fut(self) -> torch.Tensor:
        return self.positions[:, :, self.obs_len :]

    @property
    def obs_mask(self) -> torch.Tensor:
        return self.mask[:, :, : self.obs_len]

    @property
    def fut_mask(self) -> torch.Tensor:
        return self.mask[:, :, self.obs_len :]

    def to(self, *args, **kwargs) -> "WindowBatch":
        """Move/cast the tensors (``positions``/``dt`` take dtype casts; masks and ids only move)."""
        out = {}
        for name in ("positions", "dt"):
            out[name] = getattr(self, name).to(*args, **kwargs)
        device = out["positions"].device
        for name in ("mask", "agent_mask", "complete", "ped_ids", "frames", "start_frames"):
            out[name] = getattr(self, name).to(device)
        return WindowBatch(
            **out,
            scenes=self.scenes,
            recordings=self.recordings,
            paths=self.paths,
            obs_len=self.obs_len,
            pred_len=self.pred_len,
            kind=self.kind,
        )


def collate_windows(windows: Sequence[Window], max_agents: int | None = None) -> WindowBatch:
    """Pad windows into a :class:`WindowBatch` (usable as a ``DataLoader`` ``collate_fn``).

    ``max_agents`` fixes the agent dimension (must be >= the largest window); by
    default it is the largest window in the batch.
    """
    if len(windows) == 0:
        raise ValueError("collate_windows: empty batch")
    w0 = windows[0]
    for w in windows:
        if (w.obs_len, w.pred_len, w.kind) != (w0.obs_len, w0.pred_len, w0.kind):
            raise ValueError(
                "collate_windows: windows differ in obs_len/pred_len/kind: "
                f"{(w0.obs_len, w0.pred_len, w0.kind)} vs {(w.obs_len, w.pred_len, w.kind)}"
            )
    a_max = max(w.num_agents for w in windows)
    if max_agents is not None:
        if max_agents < a_max:
            raise ValueError(f"collate_windows: max_agents={max_agents} < largest window ({a_max})")
        a_max = max_agents
    b, t = len(windows), w0.seq_len
    dtype = w0.positions.dtype
    positions = torch.zeros(b, a_max, t, 2, dtype=dtype)
    mask = torch.zeros(b, a_max, t, dtype=torch.bool)
    agent_mask = torch.zeros(b, a_max, dtype=torch.bool)
    complete = torch.zeros(b, a_max, dtype=torch.bool)
    ped_ids = torch.full((b, a_max), -1, dtype=torch.int64)
    for i, w in enumerate(windows):
        a = w.num_agents
        positions[i, :a] = w.positions
        mask[i, :a] = w.mask
        agent_mask[i, :a] = True
        complete[i, :a] = w.complete
        ped_ids[i, :a] = w.ped_ids
    return WindowBatch(
        positions=positions,
        mask=mask,
        agent_mask=agent_mask,
        complete=complete,
        ped_ids=ped_ids,
        frames=torch.stack([w.frames for w in windows]),
        start_frames=torch.tensor([w.start_frame for w in windows], dtype=torch.int64),
        dt=torch.tensor([w.dt for w in windows], dtype=dtype),
        scenes=[w.scene for w in windows],
        recordings=[w.recording for w in windows],
        paths=[w.path for w in windows],
        obs_len=w0.obs_len,
        pred_len=w0.pred_len,
        kind=w0.kind,
    )


@dataclass
class WindowSummary:
    """What a window builder kept and rejected.

    For ``kind == "focal"`` a candidate is an (agent, start) pair: a start frame on the
    stride grid at which the agent is observed. For ``kind == "scene"`` a candidate is
    a start frame on the stride grid at which at least one agent is observed.
    ``candidates == num_windows + sum(rejected.values())`` always holds (per recording too).

    Attributes:
        rejected: reason -> count (reasons: ``track_too_short``, ``gap_in_track``,
            ``track_ends_in_window`` for focal; ``no_complete_agent`` for scene).
        agent_slots: total number of agents listed over all kept windows (focal included).
        complete_agents: total number of complete agents over all kept windows (for
            scene windows at the same stride this equals the number of focal windows).
        neighbours_dropped: neighbours left out by ``max_neighbours`` (0 without a cap).
        windows_capped: windows from which ``max_neighbours`` dropped somebody.
        per_recording: file stem -> ``{"windows", "candidates", <reason>...}``.
    """

    kind: str
    obs_len: int
    pred_len: int
    frame_step: int
    stride: int
    max_neighbours: int | None
    num_recordings: int
    num_windows: int
    candidates: int
    rejected: dict[str, int]
    agent_slots: int
    complete_agents: int
    neighbours_dropped: int
    windows_capped: int
    per_recording: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def num_rejected(self) -> int:
        return int(sum(self.rejected.values()))

    def check(self) -> None:
        """Raise ``AssertionError`` if the counts do not add up."""
        assert self.candidates == self.num_windows + self.num_rejected, self
        for name, d in self.per_recording.items():
            rej = sum(v for k, v in d.items() if k not in ("windows", "candidates"))
            assert d["candidates"] == d["windows"] + rej, (name, d)
        assert sum(d["windows"] for d in self.per_recording.values()) == self.num_windows

    def __str__(self) -> str:
        rej = ", ".join(f"{k}={v}" for k, v in self.rejected.items()) or "none"
        s = (
            f"{self.kind} windows obs={self.obs_len} pred={self.pred_len} "
            f"(frame_step={self.frame_step}, stride={self.stride}) over {self.num_recordings} "
            f"recording(s): kept {self.num_windows} of {self.candidates} candidates; "
            f"rejected: {rej}; agents listed {self.agent_slots} "
            f"({self.complete_agents} complete)"
        )
        if self.max_neighbours is not None:
            s += (
                f"; max_neighbours={self.max_neighbours} dropped {self.neighbours_dropped} "
                f"neighbour(s) from {self.windows_capped} window(s)"
            )
        return s


class _Grid:
    """Dense (ped, step) layout of one recording on its frame grid."""

    def __init__(self, rec: Recording, frame_step: int, seq_len: int):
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
        g = off // frame_step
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


def _frames_of(grid: _Grid, s: int, seq_len: int) -> np.ndarray:
    return grid.f0 + grid.step * (s + np.arange(seq_len, dtype=np.int64))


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
            start_frame=grid.f0 + grid.step * s,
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
    grids = [_Grid(r, frame_step, t) for r in recs]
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

"""Window types: one training/evaluation window of agents' positions, a padded batch of
them (``collate_windows``) and the account of what was kept and rejected (``WindowSummary``).

Padded or unobserved entries are always 0 with ``mask == False`` (never NaN).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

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

    def describe(self) -> str:
        """One line: windows kept of the candidates, and the rejected ones by reason."""
        why = ", ".join(f"{n} {reason.replace('_', ' ')}" for reason, n in self.rejected.items())
        return (f"windows: {self.num_windows} kept of {self.candidates} candidates (stride {self.stride}, "
                f"{self.num_recordings} recordings); rejected: {why}")

    def counts(self) -> dict:
        """Kept, candidates and rejected-by-reason counts as plain data (JSON)."""
        return {"kept": int(self.num_windows), "candidates": int(self.candidates),
                "rejected": {k: int(v) for k, v in self.rejected.items()}, "stride": int(self.stride)}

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

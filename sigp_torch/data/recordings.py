"""Loading ``frame ped x y`` trajectory files: the one parser of the package.

``load_recording(path)`` reads one whitespace-separated file (frame id, agent
id, x, y per row) into a :class:`Recording` (per-agent tracks on the frame
grid); ``load_recordings`` many files or folders. Bad rows raise a
``ValueError`` naming the file, line and column. The ETH/UCY time steps
(``NOMINAL_DT``, ``ETH_TRUE_DT``) and scene names (``scene_of``) live here too.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np
import torch

PathLike = Union[str, os.PathLike]

#: Frame ids per annotation step in the ETH/UCY files.
FRAME_STEP = 10
#: Nominal time per step (10 frame ids) used by the benchmark, seconds.
NOMINAL_DT = 0.4
#: Actual time per row step of ``biwi_eth`` (resampled from a 6-frame-id grid), seconds.
ETH_TRUE_DT = 0.4 * 10.0 / 6.0

#: Largest magnitude float32 holds: coordinates beyond it are refused when read (they would become inf).
FLOAT32_MAX = 3.4028234663852886e38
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
        bad = np.flatnonzero((np.abs(pos) > FLOAT32_MAX).any(axis=1))
        if bad.size:
            raise ValueError(f"{path}, line {bad[0] + 1}: position {pos[bad[0]]} is beyond float32's range")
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
    value = _parse_float(token, what, where)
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
    if abs(value) > FLOAT32_MAX:
        raise ValueError(f"{where}: {what} {token!r} is beyond float32's range (|v| <= {FLOAT32_MAX:.4g})")
    return value


def _lines(fh, path: Path):
    """``(line number, text)`` of a binary file read as UTF-8 line by line; another
    encoding is a ``ValueError`` naming the first line that is not UTF-8."""
    for lineno, raw in enumerate(fh, start=1):
        try:
            yield lineno, raw.decode("utf-8-sig" if lineno == 1 else "utf-8")  # a leading BOM is dropped
        except UnicodeDecodeError as err:
            raise ValueError(f"{path}, line {lineno}: not UTF-8 text (byte 0x{raw[err.start]:02x}); "
                             f"save the file as UTF-8 or plain ASCII") from None


def load_recording(path: PathLike) -> Recording:
    """Read one ``frame ped x y`` file (tab-, space-, comma- or semicolon-separated; ids may be floats).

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
    with open(path, "rb") as fh:
        for lineno, line in _lines(fh, path):
            tokens = line.replace(",", " ").replace(";", " ").split()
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
            if not found:  # a folder of dataset folders (e.g. multisite/<name>/*.txt): all of them, by path
                found = sorted(q for q in item.rglob("*.txt") if q.is_file()
                               and not any(part.startswith(".") for part in q.relative_to(item).parts))
            if not found:
                raise ValueError(f"{item}: directory holds no .txt files (nor do its subfolders)")
            out.extend(found)
        elif item.is_file():
            out.append(item)
        else:
            raise FileNotFoundError(f"{item}: no such file or directory")
    return out


def load_recordings(paths: PathLike | Iterable[PathLike]) -> list[Recording]:
    """Load a file, a directory (all ``*.txt`` in it, sorted by name; if it has none, all ``*.txt``
    in its subfolders, sorted by path), or a list of these."""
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

"""Focal windows for training (LightningDataModule): an ETH/UCY fold and/or
more folders of ``frame ped x y`` files (e.g. the multisite datasets)."""
import math
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from sigp_torch.data import Recording, collate_windows, focal_windows, get_split, load_recordings
from sigp_torch.data.provenance import data_name
from sigp_torch.resources import multisite_dir

#: Folder names whose data may not go into a committed (shareable) checkpoint:
#: the Stanford Drone Dataset is CC BY-NC-SA 3.0 (see the multisite README).
NONCOMMERCIAL = ("sdd",)


class WindowList(Dataset):
    """A fixed list of ``Window`` s (optionally an evenly strided subset)."""

    def __init__(self, windows: Any, limit: Optional[int] = None) -> None:
        n = len(windows)
        if limit is not None and 0 < limit < n:
            idx = torch.linspace(0, n - 1, limit).round().long().unique().tolist()
        else:
            idx = list(range(n))
        self.windows = [windows[i] for i in idx]

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> Any:
        return self.windows[i]


class EpochSubsetSampler(Sampler):
    """A fresh random subset of ``num_samples`` indices every epoch.

    Deterministic given ``seed`` and the number of epochs drawn so far, so that
    all DDP processes draw the same subset (Lightning's
    ``DistributedSamplerWrapper`` then splits it between them).
    """

    def __init__(self, size: int, num_samples: int, seed: int = 0) -> None:
        self.size = int(size)
        self.num_samples = min(int(num_samples), self.size)
        self.seed = int(seed)
        self._draws = 0

    def __len__(self) -> int:
        return self.num_samples

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 100003 + self._draws)
        self._draws += 1
        return iter(torch.randperm(self.size, generator=g)[: self.num_samples].tolist())


def collate_batch(windows: Sequence[Any]) -> Dict[str, torch.Tensor]:
    """Windows -> ``positions (B, A, T, 2)``, ``mask (B, A, T)``, ``agent_mask (B, A)``, ``complete (B, A)``."""
    wb = collate_windows(list(windows))
    return {"positions": wb.positions, "mask": wb.mask, "agent_mask": wb.agent_mask, "complete": wb.complete}


def temporal_parts(rec: Recording, val_fraction: float) -> Tuple[Optional[Recording], Optional[Recording]]:
    """The earlier ``1 - val_fraction`` of a recording's frame range (train) and
    the rest (val), as ETH/UCY's ``_train`` / ``_val`` parts; an empty part is ``None``."""
    f = rec.frames
    lo, hi = int(f.min()), int(f.max())
    cut = lo + (1.0 - float(val_fraction)) * (hi - lo + 1)
    out = []
    for sel in (f < cut, f >= cut):
        idx = np.flatnonzero(sel)
        out.append(Recording.from_arrays(f[idx], rec.ped_ids[idx], rec.positions[idx], rec.path) if idx.size else None)
    return out[0], out[1]


class ETHUCYDataModule(pl.LightningDataModule):
    """Focal windows of a leave-one-out fold (or ``"all"``), plus more data folders.

    In each window the focal agent (index 0) plays the robot and its
    ``max_neighbours`` nearest neighbours the crowd; every pedestrian is the
    focal agent of its own windows, so each takes the robot's role in turn.

    Sources: the ETH/UCY ``split`` (its ``train`` / ``val`` parts; ``None``:
    no ETH/UCY) and each folder of ``data_dirs`` (all ``*.txt`` in it or, if
    none, in its subfolders; the first ``1 - val_fraction`` of every
    recording's frames is training data, the rest validation data).

    Args:
        split: ``eth``, ``hotel``, ``univ``, ``zara1``, ``zara2``, ``all`` or ``None``.
        obs_len, pred_len: observed and predicted steps.
        max_neighbours: crowd size cap (nearest first).
        batch_size, val_batch_size: windows per batch.
        train_windows_per_epoch: draw this many training windows at random
            every epoch (default: all, shuffled).
        max_train_windows, max_val_windows: keep at most this many windows
            in all, shared evenly by the sources: each keeps an evenly strided
            subset of at most ``ceil(max / number of sources)`` (so that one
            large dataset does not crowd out the others; a smaller source's
            unused share is not passed on; with one source: as before).
        num_workers: DataLoader workers.
        seed: seed of the per-epoch subsets.
        data_root: folder of the raw ETH/UCY parts (default: the vendored data).
        data_dirs: more folders of ``frame ped x y`` files (0.4 s steps, 10
            frame ids apart), each one source; relative to ``data_dirs_root``.
        data_dirs_root: base folder of ``data_dirs`` (e.g. ``.../multisite``);
            names in the checkpoint's ``meta["train_files"]`` start with its name.
            Default: ``sigp_torch.resources.multisite_dir()`` (``$SIGP_MULTISITE_DIR``,
            else ``shared/data/multisite`` beside the repository).
        val_fraction: share of each ``data_dirs`` recording's frames used for validation.
        val_by_file: ``data_dirs`` folders (by name) whose validation part is
            every ``round(1 / val_fraction)``-th file instead (for sets of short
            clips, which a cut in time would leave too short for a window).
        allow_noncommercial: allow folders named in ``NONCOMMERCIAL`` (SDD);
            off by default, as such a checkpoint may not be committed or shared
            under this project's terms.
    """

    def __init__(self, split: Optional[str] = "zara1", obs_len: int = 8, pred_len: int = 12,
                 max_neighbours: int = 8, batch_size: int = 32, val_batch_size: int = 64,
                 train_windows_per_epoch: Optional[int] = None, max_train_windows: Optional[int] = None,
                 max_val_windows: Optional[int] = 2048, num_workers: int = 0, seed: int = 0,
                 data_root: Optional[str] = None, data_dirs: Optional[List[str]] = None,
                 data_dirs_root: Optional[str] = None, val_fraction: float = 0.2,
                 val_by_file: Optional[List[str]] = None, allow_noncommercial: bool = False) -> None:
        super().__init__()
        self.save_hyperparameters()
        if split is None and not data_dirs:
            raise ValueError("ETHUCYDataModule: no data (split is None and data_dirs is empty)")
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"ETHUCYDataModule: val_fraction must be in [0, 1), got {val_fraction}")
        self.train_set: Optional[WindowList] = None
        self.val_set: Optional[WindowList] = None
        self._files: Dict[str, List[str]] = {}
        self._recordings: Dict[str, List[Recording]] = {}

    def _root(self) -> Optional[Path]:
        """The base folder of ``data_dirs`` (``data_dirs_root``, else ``resources.multisite_dir()``)."""
        if self.hparams.data_dirs_root:
            return Path(self.hparams.data_dirs_root)
        return multisite_dir() if self.hparams.data_dirs else None

    def _dirs(self) -> List[Path]:
        root = self._root()
        return [root / d if root is not None else Path(d) for d in (self.hparams.data_dirs or [])]

    def _read(self, d: Path) -> List[Recording]:
        """The recordings of folder ``d`` (read once), refusing ``NONCOMMERCIAL`` folders."""
        if str(d) not in self._recordings:
            recs = load_recordings(d)
            for r in recs:
                parts = [q.lower() for q in r.path.resolve().relative_to(d.resolve().parent).parts]
                bad = [q for q in NONCOMMERCIAL if q in parts]
                if bad and not self.hparams.allow_noncommercial:
                    raise ValueError(f"ETHUCYDataModule: {r.path} ({bad[0]}) is licensed for non-commercial use only "
                                     "(CC BY-NC-SA); set allow_noncommercial=true to train on it anyway (never "
                                     "commit that model)")
            self._recordings[str(d)] = recs
        return self._recordings[str(d)]

    def sources(self, part: str) -> List[Tuple[str, List[Any]]]:
        """``(name, recordings or files)`` of each source for ``part`` (``train`` / ``val``)."""
        h = self.hparams
        out: List[Tuple[str, List[Any]]] = []
        if h.split is not None:
            out.append(("eth_ucy", list(get_split(h.split, h.data_root)[part])))
        by_file = set(h.val_by_file or [])
        for d in self._dirs():
            recs = self._read(d)
            if d.name in by_file:  # every k-th file (by name) is validation data
                k = max(2, int(round(1.0 / h.val_fraction))) if h.val_fraction > 0 else 0
                val = [k > 0 and i % k == k - 1 for i in range(len(recs))]
                out.append((d.name, [r for r, v in zip(recs, val) if v == (part == "val")]))
                continue
            pieces = [temporal_parts(rec, h.val_fraction)[0 if part == "train" else 1] for rec in recs]
            out.append((d.name, [r for r in pieces if r is not None]))
        return out

    def _load(self, part: str, limit: Optional[int]) -> "WindowList":
        h = self.hparams
        sources = self.sources(part)
        per = None if limit is None else int(math.ceil(limit / max(1, len(sources))))
        root = self._root()
        files: List[str] = []
        windows: List[Any] = []
        for _, items in sources:
            if not items:
                continue
            files += [data_name(getattr(r, "path", r), root) for r in items]
            ds = focal_windows(items, h.obs_len, h.pred_len, max_neighbours=h.max_neighbours)
            windows += WindowList(ds, per).windows
        self._files[part] = files
        return WindowList(windows)

    @property
    def train_files(self) -> List[str]:
        """Names (``provenance.data_name``) of the training files (after ``setup``)."""
        return list(self._files.get("train", []))

    @property
    def val_files(self) -> List[str]:
        """Names of the validation files (after ``setup``)."""
        return list(self._files.get("val", []))

    def provenance(self) -> Dict[str, Any]:
        """What the exported checkpoint's ``meta`` records about the data."""
        h = self.hparams
        return {"train_files": self.train_files, "val_files": self.val_files,
                "data_dirs": [str(d) for d in (h.data_dirs or [])], "val_fraction": float(h.val_fraction),
                "val_by_file": [str(d) for d in (h.val_by_file or [])]}

    def setup(self, stage: Optional[str] = None) -> None:
        h = self.hparams
        if stage in (None, "fit") and self.train_set is None:
            self.train_set = self._load("train", h.max_train_windows)
        if stage in (None, "fit", "validate") and self.val_set is None:
            self.val_set = self._load("val", h.max_val_windows)

    def train_dataloader(self) -> DataLoader:
        h = self.hparams
        assert self.train_set is not None
        if h.train_windows_per_epoch:
            sampler = EpochSubsetSampler(len(self.train_set), h.train_windows_per_epoch, h.seed)
            return DataLoader(self.train_set, batch_size=h.batch_size, sampler=sampler, collate_fn=collate_batch,
                              num_workers=h.num_workers, drop_last=True)
        return DataLoader(self.train_set, batch_size=h.batch_size, shuffle=True, collate_fn=collate_batch,
                          num_workers=h.num_workers, drop_last=True)

    def val_dataloader(self) -> DataLoader:
        h = self.hparams
        assert self.val_set is not None
        return DataLoader(self.val_set, batch_size=h.val_batch_size, shuffle=False, collate_fn=collate_batch,
                          num_workers=h.num_workers)

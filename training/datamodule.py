"""ETH/UCY focal windows for training (LightningDataModule)."""
from typing import Any, Dict, Iterator, List, Optional, Sequence

import lightning.pytorch as pl
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from sigp_torch.data import collate_windows, load_split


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


class ETHUCYDataModule(pl.LightningDataModule):
    """Focal windows of a leave-one-out fold (or ``"all"``).

    In each window the focal agent (index 0) plays the robot and its
    ``max_neighbours`` nearest neighbours the crowd; every pedestrian is the
    focal agent of its own windows, so each takes the robot's role in turn.

    Args:
        split: ``eth``, ``hotel``, ``univ``, ``zara1``, ``zara2`` or ``all``.
        obs_len, pred_len: observed and predicted steps.
        max_neighbours: crowd size cap (nearest first).
        batch_size, val_batch_size: windows per batch.
        train_windows_per_epoch: draw this many training windows at random
            every epoch (default: all, shuffled).
        max_train_windows, max_val_windows: keep an evenly strided subset.
        num_workers: DataLoader workers.
        seed: seed of the per-epoch subsets.
        data_root: folder of the raw parts (default: the vendored data).
    """

    def __init__(self, split: str = "zara1", obs_len: int = 8, pred_len: int = 12, max_neighbours: int = 8,
                 batch_size: int = 32, val_batch_size: int = 64, train_windows_per_epoch: Optional[int] = None,
                 max_train_windows: Optional[int] = None, max_val_windows: Optional[int] = 2048,
                 num_workers: int = 0, seed: int = 0, data_root: Optional[str] = None) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.train_set: Optional[WindowList] = None
        self.val_set: Optional[WindowList] = None

    def _load(self, part: str, limit: Optional[int]) -> WindowList:
        h = self.hparams
        ds = load_split(h.split, part, h.obs_len, h.pred_len, kind="focal", max_neighbours=h.max_neighbours,
                        root=h.data_root)
        return WindowList(ds, limit)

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

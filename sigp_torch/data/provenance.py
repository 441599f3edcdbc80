"""Which data a checkpoint was fitted on, and whether an evaluation reuses it.

Training writes the names of its files into the checkpoint's ``meta``
(``meta["train_files"]``, ``meta["val_files"]``; see ``training/cli.py``):
names relative to a data folder, never machine paths (:func:`data_name`), e.g.
``eth_ucy/raw/train/biwi_eth_train.txt`` (the vendored ETH/UCY files) or
``multisite/gc/grand_central_first30min.txt``.

:func:`train_overlap` compares them with the files of an evaluation. Two files
overlap when they hold the same *recording* (:func:`recording_of`): the file
stem without the ``_train`` / ``_val`` suffix of ETH/UCY's temporal parts, so
``crowds_zara01_train.txt`` (the first 80 % of the recording) overlaps
``crowds_zara01.txt`` (all of it) wherever either file lies. The comparison is
by name only: a recording renamed or cut up under another name is not found,
and two different recordings with the same stem are reported (a false alarm
names both files, so it is easy to judge).

Checkpoints exported before these keys existed record only their split
(``meta["split"]``: a leave-one-out scene or ``"all"``). Their files are then
inferred as that split's ``train`` and ``val`` parts of the vendored ETH/UCY data
(``get_split(meta["split"])``, which is how ``training/datamodule.py`` built
them); ``source`` in the result says so.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path, PurePosixPath
from typing import Any, Optional, Union

from .recordings import _base_recording
from .splits import DATA_DIR, get_split

PathLike = Union[str, os.PathLike]

__all__ = ["data_name", "names", "recording_of", "checkpoint_data_files", "train_overlap"]


def data_name(path: PathLike, root: Optional[PathLike] = None) -> str:
    """Machine-independent name of a data file (POSIX separators).

    Relative to ``root``'s parent when the file lies under ``root`` (so the
    root folder's own name comes first: ``multisite/gc/x.txt`` for root
    ``.../multisite``), else relative to the vendored data folder's parent
    (``eth_ucy/raw/...``), else the file's path from its last folder named
    ``multisite`` or ``eth_ucy``, else its last two components."""
    p = Path(path).resolve()
    bases = [Path(root).resolve()] if root is not None else []
    bases.append(DATA_DIR)
    for base in bases:
        try:
            return PurePosixPath(base.name, *p.relative_to(base).parts).as_posix()
        except ValueError:
            pass
    parts = p.parts
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] in ("multisite", "eth_ucy"):
            return PurePosixPath(*parts[i:]).as_posix()
    return PurePosixPath(*parts[-2:]).as_posix()


def recording_of(name: PathLike) -> str:
    """The recording a file holds: its stem without ``_train`` / ``_val``."""
    stem = PurePosixPath(str(name).replace("\\", "/")).name
    if stem.endswith(".txt"):
        stem = stem[:-4]
    return _base_recording(stem)


def checkpoint_data_files(meta: dict[str, Any]) -> tuple[list[str], str]:
    """The data files a checkpoint saw in training (train and val parts) and
    where that list comes from: ``"listed in its meta"`` (recorded at export) or
    ``"inferred from split 'S'"`` (:mod:`this module <sigp_torch.data.provenance>`'s
    rule for older checkpoints); ``([], "unknown")`` when neither is there."""
    files = [str(f) for key in ("train_files", "val_files") for f in (meta.get(key) or [])]
    if meta.get("train_files"):
        return files, "listed in its meta"
    split = meta.get("split")
    if split not in (None, "", "None"):
        try:
            parts = get_split(str(split))
        except (KeyError, FileNotFoundError, ValueError):
            return [], "unknown"
        return [data_name(p) for part in ("train", "val") for p in parts[part]], f"inferred from split {split!r}"
    return [], "unknown"


def train_overlap(meta: dict[str, Any], evaluated: Iterable[PathLike]) -> Optional[dict[str, Any]]:
    """``None`` if no evaluated file holds a recording the checkpoint was
    trained or validated on; else ``{"warning": one line, "recordings": [...],
    "train_files": [...], "evaluated_files": [...], "source": ...}``."""
    seen, source = checkpoint_data_files(meta)
    by_rec: dict[str, list[str]] = {}
    for f in seen:
        by_rec.setdefault(recording_of(f), []).append(f)
    ev = sorted({data_name(p) for p in evaluated})
    recs = {recording_of(e) for e in ev}
    hits = sorted(recs & set(by_rec))
    if not hits:
        return None
    train = sorted(f for r in hits for f in by_rec[r])
    ev_hit = [e for e in ev if recording_of(e) in hits]
    shown = ", ".join(hits[:6]) + (f" and {len(hits) - 6} more" if len(hits) > 6 else "")
    warning = (f"warning: the checkpoint was trained or validated on {len(hits)} of the {len(recs)} evaluated "
               f"recordings ({shown}; its files: {source}): these results are not held out")
    return {"warning": warning, "recordings": hits, "train_files": train, "evaluated_files": ev_hit,
            "source": source}


def names(paths: Sequence[PathLike], root: Optional[PathLike] = None) -> list[str]:
    """:func:`data_name` of each path, in order."""
    return [data_name(p, root) for p in paths]

"""ETH/UCY leave-one-out splits, rebuilt from the vendored raw parts.

For scene S: ``test`` = the full recording(s) of S (``raw/all_data``); ``train`` /
``val`` = the ``_train`` / ``_val`` parts of every other recording (``raw/train``,
``raw/val``). This reproduces the benchmark's ``<scene>/{train,val,test}`` folders
file for file. ``all_recordings_split`` trains on the ``_train`` parts of all eight
recordings and validates on all ``_val`` parts (no test part).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Union

from .trajectories import TrajectoryWindows, focal_windows, scene_windows

__all__ = [
    "DATA_DIR",
    "RAW_DIR",
    "RECORDINGS",
    "LOO_SCENES",
    "SPLITS",
    "PARTS",
    "raw_file",
    "loo_split",
    "all_recordings_split",
    "get_split",
    "load_split",
]

#: Folder of the vendored ETH/UCY data.
class UnknownName(ValueError, KeyError):
    """An unknown split, scene, recording or part (a ``ValueError`` for the CLIs' one-line
    errors, a ``KeyError`` for lookups); its message prints without quotes."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


DATA_DIR = Path(__file__).resolve().parent / "eth_ucy"
RAW_DIR = DATA_DIR / "raw"

#: The eight recordings, in the order used everywhere here.
RECORDINGS = (
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
)

#: Leave-one-out scene -> its test recordings.
LOO_SCENES: dict[str, tuple[str, ...]] = {
    "eth": ("biwi_eth",),
    "hotel": ("biwi_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}

#: Names accepted by :func:`get_split`.
SPLITS = (*LOO_SCENES, "all")
PARTS = ("train", "val", "test")

PathLike = Union[str, os.PathLike]


def raw_file(recording: str, part: str, root: PathLike | None = None) -> Path:
    """Path of ``recording``'s ``part`` (``"train"``, ``"val"`` or ``"all"``) file."""
    raw = Path(root) if root is not None else RAW_DIR
    if recording not in RECORDINGS:
        raise UnknownName(f"unknown recording {recording!r}; known: {', '.join(RECORDINGS)}")
    if part == "all":
        return raw / "all_data" / f"{recording}.txt"
    if part in ("train", "val"):
        return raw / part / f"{recording}_{part}.txt"
    raise UnknownName(f"unknown part {part!r}; use 'train', 'val' or 'all'")


def _check(paths: list[Path]) -> list[Path]:
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: vendored ETH/UCY file missing")
    return paths


def loo_split(scene: str, root: PathLike | None = None) -> dict[str, list[Path]]:
    """Leave-one-out split of ``scene`` (eth, hotel, univ, zara1, zara2).

    Returns ``{"train": [...], "val": [...], "test": [...]}`` lists of file paths
    (sorted by recording name), under ``root`` (default: the vendored ``raw`` folder).
    """
    if scene not in LOO_SCENES:
        raise UnknownName(f"unknown scene {scene!r}; known: {', '.join(LOO_SCENES)}")
    held_out = LOO_SCENES[scene]
    others = [r for r in RECORDINGS if r not in held_out]
    return {
        "train": _check([raw_file(r, "train", root) for r in others]),
        "val": _check([raw_file(r, "val", root) for r in others]),
        "test": _check([raw_file(r, "all", root) for r in held_out]),
    }


def all_recordings_split(root: PathLike | None = None) -> dict[str, list[Path]]:
    """Train on every ``_train`` part, validate on every ``_val`` part; ``test`` is empty."""
    return {
        "train": _check([raw_file(r, "train", root) for r in RECORDINGS]),
        "val": _check([raw_file(r, "val", root) for r in RECORDINGS]),
        "test": [],
    }


def get_split(name: str, root: PathLike | None = None) -> dict[str, list[Path]]:
    """:func:`loo_split` for a scene name, :func:`all_recordings_split` for ``"all"``."""
    if name == "all":
        return all_recordings_split(root)
    return loo_split(name, root)


def load_split(
    name: str,
    part: str,
    obs_len: int = 8,
    pred_len: int = 12,
    *,
    kind: str = "focal",
    root: PathLike | None = None,
    **kwargs,
) -> TrajectoryWindows:
    """Windows of one part (``train``/``val``/``test``) of split ``name``.

    ``kind`` is ``"focal"`` (:func:`focal_windows`) or ``"scene"``
    (:func:`scene_windows`); ``kwargs`` go to that function.
    """
    if part not in PARTS:
        raise UnknownName(f"unknown part {part!r}; use one of {PARTS}")
    files = get_split(name, root)[part]
    if not files:
        raise ValueError(f"split {name!r} has no {part!r} files")
    if kind == "focal":
        return focal_windows(files, obs_len, pred_len, **kwargs)
    if kind == "scene":
        return scene_windows(files, obs_len, pred_len, **kwargs)
    raise ValueError(f"kind must be 'focal' or 'scene', got {kind!r}")


"""Check output paths before long work starts (``simulate --json/--plot``,
``demo --out``, ``export --out``, the training export).

Both checks create the missing parent folders (the command would create them
at the end anyway) and raise :class:`OutputPathError` (a ``ValueError``) with
a one-line message naming the option, the path and the reason. They leave no
file behind: the write test uses a throw-away file.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Union

__all__ = ["OutputPathError", "check_output_dir", "check_output_file"]

PathLike = Union[str, "os.PathLike[str]"]


class OutputPathError(ValueError):
    """An output path that cannot be created or written."""


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _make_dir(what: str, folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"{what}: cannot create directory {folder}: a file is in the way")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"{what}: cannot create directory {folder}: {_reason(err)}") from None


def _probe_dir(what: str, folder: Path) -> None:
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".sigp-write-test-"):
            pass
    except OSError as err:
        raise OutputPathError(f"{what}: cannot write in directory {folder}: {_reason(err)}") from None


def check_output_dir(path: PathLike, what: str = "output directory") -> Path:
    """Create ``path`` (and parents) if needed and check a file can be written in it."""
    folder = Path(path)
    _make_dir(what, folder)
    _probe_dir(what, folder)
    return folder


def check_output_file(path: PathLike, what: str = "output file") -> Path:
    """Check that ``path`` can be written (its folder is created if needed); an
    existing file is opened for writing without being changed."""
    target = Path(path)
    if target.is_dir():
        raise OutputPathError(f"{what}: {target} is a directory, not a file")
    _make_dir(what, target.parent)
    if target.exists():
        try:
            with open(target, "r+b"):
                pass
        except OSError as err:
            raise OutputPathError(f"{what}: cannot write {target}: {_reason(err)}") from None
    else:
        _probe_dir(what, target.parent)
    return target

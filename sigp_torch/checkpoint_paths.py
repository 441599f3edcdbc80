"""Which file a checkpoint argument means: ``None`` or ``"default"`` the shipped
default (``$SIGP_DEFAULT_CHECKPOINT`` if set), a shipped checkpoint's bare name
(``"zara1"``, ``"sim_crowdnav_pp"``) that one unless a file of that name is in the
working directory, anything else the path itself. ``checkpoint_format`` reads and
writes through ``checkpoint_path``."""
import os
from pathlib import Path
from typing import List, Optional, Union

from .resources import bundled, bundled_file, bundled_names

__all__ = ["DEFAULT_NAME", "checkpoint_path", "default_checkpoint_path", "shipped_checkpoint_names", "shipped_name"]

DEFAULT_NAME = "default.pt"

PathLike = Union[str, "os.PathLike[str]"]


def default_checkpoint_path() -> Path:
    """The shipped default checkpoint.

    ``$SIGP_DEFAULT_CHECKPOINT`` if set, else ``default.pt`` of the shipped
    checkpoints (``sigp_torch.resources.bundled("checkpoints")``: the
    repository's ``checkpoints/`` or the wheel's package data).
    """
    env = os.environ.get("SIGP_DEFAULT_CHECKPOINT")
    if env:
        if not Path(env).is_file():
            raise FileNotFoundError(f"$SIGP_DEFAULT_CHECKPOINT={env}: no such file")
        return Path(env)
    return bundled_file("checkpoints", DEFAULT_NAME)


def shipped_checkpoint_names() -> List[str]:
    """The names of the shipped checkpoints (``checkpoints/<name>.pt``), sorted; ``[]``
    when this installation has none."""
    return bundled_names("checkpoints", None, ".pt")


def shipped_name(path: Optional[PathLike]) -> Optional[str]:
    """The shipped checkpoint ``path`` names, if it is a bare name (no folder part, not even
    ``./``) of one (``shipped_checkpoint_names``) and no file of that name is in the working
    directory; else ``None``. ``None`` and ``"default"`` are not names here (``checkpoint_path``)."""
    if path is None:
        return None
    text = str(path)
    seps = {"/", "\\", os.sep} | ({os.altsep} if os.altsep else set())
    if text == "default" or any(c in text for c in seps) or Path(text).is_file():
        return None
    return text if text in shipped_checkpoint_names() else None


def checkpoint_path(path: Optional[PathLike]) -> Path:
    """The file of ``path``: ``None`` or ``"default"`` the shipped default (``default_checkpoint_path``:
    ``$SIGP_DEFAULT_CHECKPOINT`` if set), whatever is in the working directory; a shipped
    checkpoint's bare name (``shipped_name``, e.g. ``"zara1"``) that checkpoint, unless a file of
    that name is in the working directory; else ``path`` itself."""
    if path is None or str(path) == "default":
        return default_checkpoint_path()
    name = shipped_name(path)
    if name is not None:
        return bundled("checkpoints") / f"{name}.pt"
    return Path(path)

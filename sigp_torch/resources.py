"""Where the shipped files are: checkpoints, scenario and training configs, robot profiles.

The repository keeps them at its top level (``checkpoints/``, ``configs/``);
a wheel carries them as package data inside ``sigp_torch/`` (pyproject maps
the two folders to ``sigp_torch.checkpoints`` and ``sigp_torch.configs``).
``bundled(kind)`` finds them the same way in a wheel install, an editable
install and a source checkout, relative to this file: no machine's absolute
path is ever used. Environment variables override single lookups where
documented (``$SIGP_DEFAULT_CHECKPOINT``, ``$SIGP_SCENARIO_DIR``).
"""
import os
from pathlib import Path
from typing import List, Optional

__all__ = ["bundled", "bundled_file", "bundled_names", "multisite_dir", "KINDS"]

#: The shipped folders (relative to the repository root or the installed package).
KINDS = ("checkpoints", "configs")


def _candidates(kind: str) -> List[Path]:
    here = Path(__file__).resolve().parent
    # wheel: site-packages/sigp_torch/<kind>; checkout / editable: <repo>/<kind>
    return [here / kind, here.parent / kind]


def bundled(kind: str, sub: Optional[str] = None) -> Path:
    """The shipped folder ``kind`` (``"checkpoints"`` or ``"configs"``), or its sub-folder ``sub``.

    Raises ``FileNotFoundError`` naming the places looked at.
    """
    if kind not in KINDS:
        raise ValueError(f"bundled: kind must be one of {KINDS}, got {kind!r}")
    tried = []
    for c in _candidates(kind):
        d = c / sub if sub else c
        tried.append(d)
        if d.is_dir():
            return d
    raise FileNotFoundError(f"the shipped folder {kind}{'/' + sub if sub else ''} is missing from this "
                            f"installation; looked in: {', '.join(str(t) for t in tried)}")


def bundled_file(kind: str, relative: str) -> Path:
    """A shipped file, e.g. ``bundled_file("configs", "robots/default.yaml")``."""
    p = bundled(kind) / relative
    if not p.is_file():
        raise FileNotFoundError(f"the shipped file {kind}/{relative} is missing from this installation ({p})")
    return p


def bundled_names(kind: str, sub: Optional[str], suffix: str) -> List[str]:
    """The names (stems) of the shipped files ``kind/sub/*<suffix>``, sorted; ``[]`` when this
    installation lacks the folder (e.g. ``bundled_names("checkpoints", None, ".pt")``)."""
    try:
        folder = bundled(kind, sub)
    except FileNotFoundError:
        return []
    return sorted(p.stem for p in folder.glob(f"*{suffix}"))


def multisite_dir() -> Optional[Path]:
    """The multisite datasets' folder (``frame ped x y`` files, one sub-folder per dataset):
    ``$SIGP_MULTISITE_DIR`` if set, else ``shared/data/multisite`` beside the repository
    (``<repo>/../shared/data/multisite``) when it exists; ``None`` otherwise (not shipped)."""
    env = os.environ.get("SIGP_MULTISITE_DIR")
    if env:
        return Path(env)
    d = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "multisite"
    return d if d.is_dir() else None

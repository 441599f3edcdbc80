"""Planner checkpoints: plain tensors plus the config, never a pickled module.

The file format and its checks are ``checkpoint_format``; this module binds
them to ``SIGPPlanner`` (it imports the planner; the planner imports only the
format module, so there is no import cycle).

``load_planner(path)`` rebuilds the ``SIGPPlanner``; ``load_planner(None)``
loads the shipped default (``default_checkpoint_path()``). ``load_crowd_model``
takes only the learned *crowd* model (pedestrian kernel, flexibility scales,
intention proposer) and puts it on a planner whose robot side is the caller's
(the checkpoints are fitted with pedestrians in the robot's role, whose robot
side does not describe a robot).
"""
from pathlib import Path
from typing import Any, Dict, Optional

from . import checkpoint_format as _fmt
from .checkpoint_format import (CROWD_FIELDS, DEFAULT_NAME, FORMAT, LEGACY_CONFIG_VALUES, MAGNITUDE_LIMIT,
                                NAVIGATION_FIELDS, NAVIGATION_KEY, POSITIVE_RANGE, VERSION, PathLike, build_proposer,
                                default_checkpoint_path, navigation_settings, planner_to_dict, proposer_spec,
                                save_planner, stored_config, upgrade_checkpoint, with_navigation_settings)
from .config import SIGPConfig
from .planner import SIGPPlanner

__all__ = ["CROWD_FIELDS", "DEFAULT_NAME", "FORMAT", "LEGACY_CONFIG_VALUES", "MAGNITUDE_LIMIT", "NAVIGATION_FIELDS",
           "NAVIGATION_KEY", "POSITIVE_RANGE", "VERSION", "PathLike", "build_proposer", "default_checkpoint_path",
           "load_crowd_model", "load_planner", "navigation_settings", "planner_from_dict", "planner_to_dict",
           "proposer_spec", "read_checkpoint", "save_navigation_settings", "save_planner", "stored_config",
           "upgrade_checkpoint", "validate_checkpoint", "with_navigation_settings"]


def read_checkpoint(path: Optional[PathLike] = None) -> Dict[str, Any]:
    """The checkpoint ``dict`` (``weights_only=True``), checked against ``SIGPPlanner``
    (``checkpoint_format.read_checkpoint``); ``None`` or ``"default"``: the shipped default; a
    shipped checkpoint's name (``"zara1"``): that one."""
    return _fmt.read_checkpoint(path, SIGPPlanner)


def validate_checkpoint(data: Any, source: str = "checkpoint") -> SIGPConfig:
    """``checkpoint_format.validate_checkpoint`` for a ``SIGPPlanner``: returns the config or
    raises a ``ValueError`` naming ``source`` and the first problem."""
    return _fmt.validate_checkpoint(data, SIGPPlanner, source)


def planner_from_dict(data: Dict[str, Any], **config_changes: Any) -> SIGPPlanner:
    """Rebuild a planner from a checkpoint ``dict``; ``config_changes`` replace config fields.
    A parameter the changed config no longer fits is an error naming it (never dropped)."""
    return _fmt.planner_from_dict(data, SIGPPlanner, **config_changes)


def load_planner(path: Optional[PathLike] = None, **config_changes: Any) -> SIGPPlanner:
    """Load a ``SIGPPlanner`` from a checkpoint written by ``save_planner`` (``None``: the
    shipped default); ``config_changes`` (``SIGPConfig`` fields) are applied to the stored
    config before the weights are loaded, e.g. ``load_planner(p, max_speed=1.0)``."""
    return _fmt.load_planner(path, SIGPPlanner, **config_changes)


def load_crowd_model(path: Optional[PathLike] = None, config: Optional[SIGPConfig] = None,
                     navigation: bool = True, **config_changes: Any) -> SIGPPlanner:
    """A ``SIGPPlanner`` with a checkpoint's learned crowd model and a robot side of your own
    (``config``, default ``SIGPConfig()``, then the checkpoint's navigation settings unless
    ``navigation=False``, then ``config_changes``); see ``checkpoint_format.load_crowd_model``.
    ``path=None``: the shipped default checkpoint."""
    return _fmt.load_crowd_model(path, SIGPPlanner, config, navigation, **config_changes)


def save_navigation_settings(path: PathLike, out: Optional[PathLike] = None, note: Optional[str] = None,
                             **settings: Any) -> Path:
    """Store the navigation settings tuned with the crowd model of the checkpoint ``path``
    (``InferenceConfig`` fields, e.g. ``max_collision_prob=0.3``; they replace all stored
    ones; none: clear them) in its ``meta`` and write it to ``out`` (default: ``path``).
    ``note``: how they were chosen (kept as ``meta["navigation_note"]``; without one a
    stored note is removed). The tensors and config are unchanged. Returns the written path.
    A shipped checkpoint given by name (``"zara1"``) needs ``out``: the shipped files are
    rewritten only when named by their path (or ``None`` / ``"default"``, the default)."""
    if out is None and _fmt.shipped_name(path) is not None:
        raise ValueError(f"save_navigation_settings: {str(path)!r} is a shipped checkpoint's name; pass out=... "
                         "to write a copy")
    data = with_navigation_settings(read_checkpoint(path), note=note, source=str(path or "the default checkpoint"),
                                    **settings)
    # what is written must load (weights_only, validated) before it replaces anything
    return _fmt.write_checkpoint(data, out if out is not None else _fmt.checkpoint_path(path), check=read_checkpoint)

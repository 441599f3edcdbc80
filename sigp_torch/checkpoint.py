"""Planner checkpoints: plain tensors plus the config, never a pickled module.

A checkpoint is a ``dict`` that ``torch.load(path, weights_only=True)`` reads:

* ``format``: ``"sigp-torch/planner"``, ``version``: 1;
* ``config``: ``SIGPConfig.to_dict()`` (plain lists, numbers and strings);
* ``proposer``: ``{"name": "heuristic" | "learned", "kwargs": {...}}``;
* ``state_dict``: the planner's parameters and buffers as tensors;
* ``meta``: free-form plain data (fold, training time, validation NLL, ...).

``load_planner(path)`` rebuilds the ``SIGPPlanner``; ``load_planner(None)``
loads the shipped default (``default_checkpoint_path()``).
"""
import os
from pathlib import Path
from typing import Any, Dict, Optional, Union

import torch
from torch import nn

from .bases import HeuristicProposer
from .config import SIGPConfig
from .planner import SIGPPlanner

FORMAT = "sigp-torch/planner"
VERSION = 1
DEFAULT_NAME = "default.pt"

PathLike = Union[str, "os.PathLike[str]"]


def default_checkpoint_path() -> Path:
    """The shipped default checkpoint.

    Looked up, in order: ``$SIGP_DEFAULT_CHECKPOINT``; ``checkpoints/default.pt``
    inside the installed package (package data); ``checkpoints/default.pt`` at
    the repository root (next to the ``sigp_torch`` folder).
    """
    env = os.environ.get("SIGP_DEFAULT_CHECKPOINT")
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve().parent
    candidates += [here / "checkpoints" / DEFAULT_NAME, here.parent / "checkpoints" / DEFAULT_NAME]
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError("no default sIGP checkpoint found; looked for: "
                            + ", ".join(str(c) for c in candidates))


def proposer_spec(proposer: nn.Module) -> Dict[str, Any]:
    """Plain description of a proposer (``build_proposer`` inverts it)."""
    if isinstance(proposer, HeuristicProposer):
        return {"name": "heuristic", "kwargs": {}}
    spec = getattr(proposer, "spec", None)
    if spec is None:
        raise TypeError(f"cannot save a proposer of type {type(proposer).__name__}: it has no .spec()")
    return spec()


def build_proposer(spec: Dict[str, Any], config: SIGPConfig) -> nn.Module:
    """The proposer of ``spec`` (``proposer_spec``'s output) in ``config``'s dtype."""
    name = spec.get("name")
    if name == "heuristic":
        return HeuristicProposer(torch.tensor(config.ped_intents, dtype=config.torch_dtype))
    if name == "learned":
        from .learn import LearnedProposer

        return LearnedProposer(**dict(spec.get("kwargs", {}))).to(config.torch_dtype)
    raise ValueError(f"unknown proposer {name!r} in checkpoint (known: 'heuristic', 'learned')")


def planner_to_dict(planner: SIGPPlanner, meta: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The checkpoint ``dict`` of ``planner`` (tensors detached, on the CPU).

    The config's flexibility scales are set to the learned ones, so that the
    config alone describes the model.
    """
    cfg = planner.config
    d = cfg.to_dict()
    with torch.no_grad():
        d["ped_flex_scales"] = [float(v) for v in planner.ped_flex()]
        d["robot_flex_scales"] = [float(v) for v in planner.robot_flex()]
    state = {k: v.detach().cpu().clone() for k, v in planner.state_dict().items()}
    return {"format": FORMAT, "version": VERSION, "config": d, "proposer": proposer_spec(planner.proposer),
            "state_dict": state, "meta": dict(meta or {})}


def save_planner(planner: SIGPPlanner, path: PathLike, meta: Optional[Dict[str, Any]] = None) -> Path:
    """Write ``planner`` to ``path`` (folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = planner_to_dict(planner, meta)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: Optional[PathLike] = None) -> Dict[str, Any]:
    """The checkpoint ``dict`` (``weights_only=True``); ``None``: the shipped default."""
    p = default_checkpoint_path() if path is None else Path(path)
    data = torch.load(p, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{p}: not a sigp-torch planner checkpoint (format {FORMAT!r})")
    if int(data.get("version", 0)) > VERSION:
        raise ValueError(f"{p}: checkpoint version {data.get('version')} is newer than this sigp-torch ({VERSION})")
    return data


def planner_from_dict(data: Dict[str, Any], **config_changes: Any) -> SIGPPlanner:
    """Rebuild a planner from a checkpoint ``dict``; ``config_changes`` replace config fields
    (parameters whose shape no longer fits are left at their defaults)."""
    cfg = SIGPConfig.from_dict({**data["config"], **config_changes})
    planner = SIGPPlanner(cfg, proposer=build_proposer(data["proposer"], cfg))
    state = data["state_dict"]
    own = planner.state_dict()
    if config_changes:
        state = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
        planner.load_state_dict(state, strict=False)
    else:
        missing, unexpected = planner.load_state_dict(state, strict=False)
        if unexpected or [k for k in missing if k in dict(planner.named_parameters())]:
            raise ValueError(f"checkpoint does not fit the planner: missing {missing}, unexpected {unexpected}")
    planner.to(cfg.torch_dtype)
    planner.eval()
    return planner


def load_planner(path: Optional[PathLike] = None, **config_changes: Any) -> SIGPPlanner:
    """Load a ``SIGPPlanner`` from a checkpoint written by ``save_planner``.

    ``path=None`` loads the shipped default (``default_checkpoint_path()``).
    ``config_changes`` (``SIGPConfig`` fields) are applied to the stored
    config before the weights are loaded, e.g. ``load_planner(p, max_speed=1.0)``.
    """
    return planner_from_dict(read_checkpoint(path), **config_changes)

"""Planner checkpoints: plain tensors plus the config, never a pickled module.

A checkpoint is a ``dict`` that ``torch.load(path, weights_only=True)`` reads:

* ``format``: ``"sigp-torch/planner"``, ``version``: 1;
* ``config``: ``SIGPConfig.to_dict()`` (plain lists, numbers and strings);
* ``proposer``: ``{"name": "heuristic" | "learned", "kwargs": {...}}``;
* ``state_dict``: the planner's parameters and buffers as tensors;
* ``meta``: free-form plain data (fold, training time, validation NLL, ...).

``load_planner(path)`` rebuilds the ``SIGPPlanner``; ``load_planner(None)``
loads the shipped default (``default_checkpoint_path()``). ``load_crowd_model``
takes only the learned *crowd* model (pedestrian kernel, flexibility scales,
intention proposer) and puts it on a planner whose robot side is the caller's
(the checkpoints are fitted with pedestrians in the robot's role, whose robot
side does not describe a robot).
"""
import dataclasses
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

#: SIGPConfig fields that belong to the crowd model (taken from the checkpoint
#: by ``load_crowd_model``); every other field describes the robot and the
#: planner's own settings.
CROWD_FIELDS = ("dt", "horizon", "history", "ped_intents", "ped_flex_scales", "ped_goal_noise")
#: Parameters and buffers of the crowd model (state-dict key prefixes).
CROWD_PREFIXES = ("ped_kernel.", "raw_ped_flex", "ped_flex_logits", "proposer.")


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
        return HeuristicProposer(torch.tensor(config.ped_intent_table, dtype=config.torch_dtype))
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
    """The checkpoint ``dict`` (``weights_only=True``); ``None`` or ``"default"``: the shipped default."""
    p = default_checkpoint_path() if path is None or str(path) == "default" else Path(path)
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


def load_crowd_model(path: Optional[PathLike] = None, config: Optional[SIGPConfig] = None,
                     **config_changes: Any) -> SIGPPlanner:
    """A planner with a checkpoint's learned crowd model and a robot side of your own.

    The crowd model is the checkpoint's pedestrian kernel, flexibility scales
    and their log-prior, intention proposer and the ``CROWD_FIELDS`` of its
    config. Everything else (robot kernel, robot bases, radii, margin, speed
    limit, interaction weight, selection, dtype) comes from ``config``
    (default ``SIGPConfig()``), then ``config_changes``, which may also
    override crowd fields that do not change a parameter's shape
    (e.g. ``ped_goal_noise``). Overriding ``ped_flex_scales`` keeps those
    scales (with a uniform prior over them) instead of the learned ones.

    ``path=None``: the shipped default checkpoint.
    """
    data = read_checkpoint(path)
    stored = SIGPConfig.from_dict(data["config"])
    base = config if config is not None else SIGPConfig()
    cfg = dataclasses.replace(base, **{f: getattr(stored, f) for f in CROWD_FIELDS})
    cfg = dataclasses.replace(cfg, **config_changes)
    planner = SIGPPlanner(cfg, proposer=build_proposer(data["proposer"], cfg))
    own = planner.state_dict()
    prefixes = CROWD_PREFIXES
    if "ped_flex_scales" in config_changes:
        prefixes = tuple(p for p in prefixes if p not in ("raw_ped_flex", "ped_flex_logits"))
    state = {k: v for k, v in data["state_dict"].items() if k.startswith(prefixes)}
    bad = sorted(k for k, v in state.items() if k not in own or own[k].shape != v.shape)
    if bad:
        raise ValueError(f"load_crowd_model: the crowd model of {path or 'the default checkpoint'} does not fit "
                         f"this config ({', '.join(bad)}); do not change the crowd fields' shapes")
    missing = sorted(k for k in own if k.startswith(prefixes) and k not in state
                     and k in dict(planner.named_parameters()))
    if missing:
        raise ValueError(f"load_crowd_model: checkpoint lacks crowd parameters {missing}")
    planner.load_state_dict(state, strict=False)
    planner.to(cfg.torch_dtype)
    planner.eval()
    return planner

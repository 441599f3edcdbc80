"""The planner checkpoint file format: plain tensors plus the config, never a pickled module.

A checkpoint is a ``dict`` that ``torch.load(path, weights_only=True)`` reads:

* ``format``: ``"sigp-torch/planner"``, ``version``: ``VERSION`` (2; version 1 files are upgraded on load);
* ``config``: ``SIGPConfig.to_dict()`` (plain lists, numbers and strings);
* ``proposer``: ``{"name": "heuristic" | "learned", "kwargs": {...}}``;
* ``state_dict``: the planner's parameters and buffers as tensors;
* ``meta``: free-form plain data (fold, training time, validation NLL, ...), and
  optionally ``meta["navigation"]``: inference settings (``InferenceConfig``
  fields, e.g. ``max_collision_prob``) tuned in navigation *with this crowd
  model*; ``load_crowd_model`` applies them unless the caller sets the field
  (``NAVIGATION_KEY``, ``navigation_settings``).

This module reads, checks, upgrades and writes that format and rebuilds a
planner of a class it is given (``planner_cls``, a ``SIGPPlanner`` or
subclass): it does not import the planner, so that ``planner.py`` can use it
(``SIGPPlanner.from_checkpoint``) without an import cycle. ``checkpoint.py``
binds these functions to ``SIGPPlanner``: use that module's
``load_planner`` / ``load_crowd_model`` / ``read_checkpoint``.
"""
import dataclasses
import os
import zipfile
from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Type, Union

import torch
from torch import nn

from .bases import HeuristicProposer
from .config import CrowdModelConfig, InferenceConfig, SIGPConfig
from .crowd_model import CROWD_MODULE, upgrade_state_keys
from .proposer import LearnedProposer
from .checkpoint_paths import (DEFAULT_NAME, checkpoint_path, default_checkpoint_path,  # noqa: F401
                               shipped_checkpoint_names, shipped_name)

FORMAT = "sigp-torch/planner"
VERSION = 2  # 2: the crowd model is the ``crowd.*`` sub-module (version 1 keys are renamed on load)

PathLike = Union[str, "os.PathLike[str]"]

#: SIGPConfig fields that belong to the crowd model (``CrowdModelConfig``, taken
#: from the checkpoint by ``load_crowd_model``); every other field describes the
#: robot and the planner's own settings.
CROWD_FIELDS = tuple(f.name for f in dataclasses.fields(CrowdModelConfig))

#: ``meta`` key of the navigation settings tuned with a checkpoint's crowd model.
NAVIGATION_KEY = "navigation"
#: The fields ``meta["navigation"]`` may set: the inference part of the config only
#: (never the robot's body or limits, which belong to the robot, nor the crowd model).
NAVIGATION_FIELDS = tuple(f.name for f in dataclasses.fields(InferenceConfig))

#: Config fields added after checkpoints were first written, with the value that
#: reproduces a checkpoint written before them (its config does not name them):
#: such a model was fitted and measured without re-timed robot bases or escapes
#: (and without the shortening re-timing, ``robot_retime_min``).
LEGACY_CONFIG_VALUES = {"robot_retime": 0, "escape_headings": 0, "robot_retime_min": 1.0}


def stored_config(config: Dict[str, Any], **config_changes: Any) -> SIGPConfig:
    """The ``SIGPConfig`` of a checkpoint's ``config`` dict: a field it does not name
    takes ``LEGACY_CONFIG_VALUES``' value if listed there (else the default), then
    ``config_changes`` apply."""
    legacy = {k: v for k, v in LEGACY_CONFIG_VALUES.items() if k not in config}
    return SIGPConfig.from_dict({**legacy, **config, **config_changes})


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
        return LearnedProposer(**dict(spec.get("kwargs", {}))).to(config.torch_dtype)
    raise ValueError(f"unknown proposer {name!r} in checkpoint (known: 'heuristic', 'learned')")


#: Crowd config fields that are the crowd kernel's initial values (its raw parameter, behind a softplus;
#: the kernel's accessor of the value is the leaf's name without ``raw_``).
KERNEL_CONFIG_FIELDS = {"ped_noise_scale": "raw_noise_scale", "ped_acceleration": "raw_acceleration"}

#: The config fields ``planner_to_dict`` writes with the trained values of the parameters
#: they initialise (so a saved config differs from the training config in exactly these).
LEARNED_CONFIG_FIELDS = ("ped_flex_scales", "robot_flex_scales", "ped_speed_offset") + tuple(KERNEL_CONFIG_FIELDS)


def planner_to_dict(planner: nn.Module, meta: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The checkpoint ``dict`` of ``planner`` (tensors detached, on the CPU).

    The config's flexibility scales, tracking noise (and speed offset,
    ``ped_speed_flex``) are set to the learned ones, so that the config alone
    describes the model.
    """
    cfg = planner.config
    d = cfg.to_dict()
    with torch.no_grad():
        d["ped_flex_scales"] = [float(v) for v in planner.ped_flex()]
        d["robot_flex_scales"] = [float(v) for v in planner.robot_flex()]
        offset = planner.crowd.speed_offset()
        if offset.numel():  # the learned offset of the speed-dependent flexibility
            d["ped_speed_offset"] = float(offset[0])
        for field, leaf in KERNEL_CONFIG_FIELDS.items():  # the learned tracking noise and acceleration
            d[field] = float(getattr(planner.crowd.kernel, leaf.removeprefix("raw_"))())  # the kernel's accessor
    state = {k: v.detach().cpu().clone() for k, v in planner.state_dict().items()}
    return {"format": FORMAT, "version": VERSION, "config": d, "proposer": proposer_spec(planner.proposer),
            "state_dict": state, "meta": dict(meta or {})}


def save_planner(planner: nn.Module, path: PathLike, meta: Optional[Dict[str, Any]] = None) -> Path:
    """Write ``planner`` to ``path`` (folders created); returns the path."""
    return write_checkpoint(planner_to_dict(planner, meta), path)


def write_checkpoint(data: Dict[str, Any], path: PathLike, check=None) -> Path:
    """Write the checkpoint ``dict`` to ``path`` (folders created) through a temporary file that
    replaces ``path`` only when complete; ``check(tmp)``, if given, reads the temporary file
    first, and what it raises leaves ``path`` untouched. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    if check is not None:
        try:
            check(tmp)
        except BaseException:
            tmp.unlink()
            raise
    os.replace(tmp, path)
    return path


def _archive_kind(path: Path) -> Optional[str]:
    """``"torchscript"`` or ``"export"`` for an exported planner (zip files with code),
    ``"zip"`` for another zip file, ``None`` for anything else."""
    if not zipfile.is_zipfile(path):
        return None
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (zipfile.BadZipFile, OSError):
        return "zip"
    if any("/code/" in n or n.endswith("constants.pkl") for n in names):
        return "torchscript"
    if any(n.endswith("/models/model.json") or n.endswith("/archive_format") for n in names):
        return "export"
    return "zip"


def _describe(kind: Optional[str]) -> str:
    """Why a file of ``_archive_kind`` ``kind`` is not a checkpoint (never torch's advice to unpickle code)."""
    if kind == "torchscript":
        return ("is an exported TorchScript planner (sigp export), not a checkpoint: "
                "load it with sigp_torch.export.load(path) or torch.jit.load(path)")
    if kind == "export":
        return ("is a torch.export program (sigp export --format export), not a checkpoint: "
                "load it with sigp_torch.export.load(path)")
    if kind == "zip":
        return "is a torch file holding objects other than tensors and plain data (a checkpoint never pickles code)"
    return "is not a torch checkpoint file (truncated, or another format)"


def read_checkpoint(path: Optional[PathLike], planner_cls: Type[nn.Module]) -> Dict[str, Any]:
    """The checkpoint ``dict`` (``weights_only=True``), validated (``validate_checkpoint``);
    ``None`` or ``"default"``: the shipped default; a shipped checkpoint's name: that one
    (``checkpoint_path``). Every problem is a ``ValueError`` naming the
    file and what is wrong (``FileNotFoundError`` for a missing file)."""
    p = checkpoint_path(path)
    if not p.is_file():
        names = shipped_checkpoint_names()
        hint = f" (the shipped ones, by name: {', '.join(names)})" if names else ""
        raise FileNotFoundError(f"checkpoint {p}: no such file{hint}")
    kind = _archive_kind(p)
    if kind in ("torchscript", "export"):  # torch.load would hand a TorchScript archive to torch.jit.load
        raise ValueError(f"checkpoint {p}: {_describe(kind)}")
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - torch raises many types here; all mean "not a checkpoint"
        raise ValueError(f"checkpoint {p}: {_describe(kind)}") from None
    data = upgrade_checkpoint(data)
    validate_checkpoint(data, planner_cls, str(p))
    return data


def upgrade_checkpoint(data: Any) -> Any:
    """A checkpoint ``dict`` of an older format version in the current one (a new
    dict; the argument is not changed): version 1's crowd-model keys
    (``ped_kernel.*``, ``raw_ped_flex``, ``ped_flex_logits``, ``proposer.*``) become
    ``crowd.*``; a config written before ``ped_noise_scale`` / ``ped_acceleration``
    existed gets the value of its kernel (``crowd.kernel.raw_noise_scale`` /
    ``raw_acceleration``), so that config and model agree.
    Anything that is not a checkpoint ``dict`` is returned as it is."""
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("state_dict"), dict):
        return data
    if data.get("version") == 1:
        data = {**data, "version": VERSION, "state_dict": upgrade_state_keys(data["state_dict"])}
    for field, leaf in KERNEL_CONFIG_FIELDS.items():
        config = data.get("config")
        raw = data["state_dict"].get(CROWD_MODULE + ".kernel." + leaf)
        if isinstance(config, dict) and field not in config and isinstance(raw, torch.Tensor) \
                and raw.is_floating_point() and raw.numel() == 1 and bool(torch.isfinite(raw).all()):
            value = float(torch.nn.functional.softplus(raw.detach().double()))
            data = {**data, "config": {**config, field: value}}
    return data


def _finite_tensor(key: str, v: Any, source: str) -> None:
    if not isinstance(v, torch.Tensor):
        raise ValueError(f"{source}: state_dict[{key!r}] is a {type(v).__name__}, not a tensor")
    if not v.is_floating_point():
        raise ValueError(f"{source}: state_dict[{key!r}] has dtype {v.dtype}, expected floating point")
    if not bool(torch.isfinite(v).all()):
        raise ValueError(f"{source}: state_dict[{key!r}] holds non-finite values (NaN or inf)")


def _expected_shapes(cfg: SIGPConfig, spec: Dict[str, Any], planner_cls: Type[nn.Module],
                     source: str) -> Dict[str, Tuple[int, ...]]:
    """The state_dict shapes of the ``planner_cls`` that ``cfg`` + ``spec`` describe, without building
    its proposer."""
    name = spec.get("name")
    if name == "heuristic":
        proposer: Dict[str, Tuple[int, ...]] = {}
    elif name == "learned":
        kwargs = spec.get("kwargs", {})
        if not isinstance(kwargs, dict):
            raise ValueError(f"{source}: proposer kwargs must be a mapping")
        for k, v in kwargs.items():
            want = LearnedProposer.KWARG_TYPES.get(k)
            if want is None:
                raise ValueError(f"{source}: unknown proposer argument {k!r} (known: "
                                 f"{', '.join(LearnedProposer.KWARG_TYPES)})")
            ok = isinstance(v, bool) if want is bool else (isinstance(v, (int, float)) and not isinstance(v, bool)
                                                           and (want is float or isinstance(v, int)))
            if not ok:
                raise ValueError(f"{source}: proposer argument {k} must be {want.__name__}, got {v!r}")
            limit = LearnedProposer.SIZE_LIMITS.get(k)
            if limit is not None and not 1 <= v <= limit:
                raise ValueError(f"{source}: proposer argument {k}={v} is outside 1..{limit}")
        proposer = LearnedProposer.state_shapes(**kwargs)
    else:
        raise ValueError(f"{source}: unknown proposer {name!r} (known: 'heuristic', 'learned')")
    prefix = f"{CROWD_MODULE}.proposer."
    shapes = {k: tuple(v.shape) for k, v in planner_cls(cfg).state_dict().items() if not k.startswith(prefix)}
    shapes.update({prefix + k: v for k, v in proposer.items()})
    return shapes


#: softplus-constrained parameters (``raw_*``) must give values in this range (m, s, m/s^2 ...).
POSITIVE_RANGE = (1e-6, 1e4)
#: every other tensor's magnitude bound (logits, network weights).
MAGNITUDE_LIMIT = 1e6


def validate_checkpoint(data: Any, planner_cls: Type[nn.Module], source: str = "checkpoint") -> SIGPConfig:
    """Check a checkpoint ``dict`` before anything is built from it: format and
    version, every config field's type and value, the proposer's declared sizes
    (bounded, and equal to its tensors' shapes), and every tensor (present,
    expected shape (that of a ``planner_cls`` of the config), finite, constrained
    values in range). Returns the config;
    raises a ``ValueError`` naming ``source`` and the first problem."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{source}: not a sigp-torch planner checkpoint (format {FORMAT!r})")
    version = data.get("version", 0)
    if not isinstance(version, int) or version > VERSION:
        raise ValueError(f"{source}: checkpoint version {version!r} is newer than this sigp-torch ({VERSION})")
    for key, kind in (("config", dict), ("proposer", dict), ("state_dict", dict)):
        if not isinstance(data.get(key), kind):
            raise ValueError(f"{source}: missing or malformed {key!r}")
    if "meta" in data and not isinstance(data["meta"], dict):
        raise ValueError(f"{source}: 'meta' must be a mapping")
    navigation_settings(data, source)
    try:
        cfg = stored_config(data["config"])
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: bad config: {err}") from None
    expected = _expected_shapes(cfg, data["proposer"], planner_cls, source)
    state = data["state_dict"]
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise ValueError(f"{source}: state_dict does not fit its config: "
                         + "; ".join(x for x in (f"missing {missing}" if missing else "",
                                                 f"unexpected {unexpected}" if unexpected else "") if x))
    for key, want in expected.items():
        v = state[key]
        _finite_tensor(key, v, source)
        if tuple(v.shape) != tuple(want):
            raise ValueError(f"{source}: state_dict[{key!r}] has shape {tuple(v.shape)}, its config "
                             f"expects {tuple(want)}")
        leaf = key.rsplit(".", 1)[-1]
        if leaf.startswith("raw_"):
            val = torch.nn.functional.softplus(v.double())
            lo, hi = POSITIVE_RANGE
            if bool(((val < lo) | (val > hi)).any()):
                raise ValueError(f"{source}: state_dict[{key!r}] gives {leaf[4:]} = {val.flatten().tolist()}, "
                                 f"outside [{lo:g}, {hi:g}]")
        elif v.numel() and float(v.abs().max()) > MAGNITUDE_LIMIT:
            raise ValueError(f"{source}: state_dict[{key!r}] holds values of magnitude "
                             f"{float(v.abs().max()):.3g} (> {MAGNITUDE_LIMIT:g})")
    return cfg


#: Crowd config fields that set a learned parameter's value (the crowd model's state-dict
#: keys they initialise): ``load_crowd_model`` given one keeps the given value instead of the
#: stored one (flexibility scales with a uniform prior over them), so config and model agree.
VALUE_FIELDS = {"ped_flex_scales": ("raw_flex", "flex_logits"), "ped_speed_offset": ("raw_speed_offset",),
                **{f: ("kernel." + leaf,) for f, leaf in KERNEL_CONFIG_FIELDS.items()}}
#: The robot-side config fields that set a planner parameter's value (its state-dict keys).
ROBOT_VALUE_FIELDS = {"robot_flex_scales": ("raw_robot_flex", "robot_flex_logits")}


def value_keys(changes: Any) -> set:
    """The planner state-dict keys whose values the config fields ``changes`` set
    (``VALUE_FIELDS`` under ``crowd.``, ``ROBOT_VALUE_FIELDS``): a planner rebuilt
    with those fields changed takes these parameters from the new config."""
    keys = {CROWD_MODULE + "." + k for f in changes for k in VALUE_FIELDS.get(f, ())}
    return keys | {k for f in changes for k in ROBOT_VALUE_FIELDS.get(f, ())}


def navigation_settings(data: Dict[str, Any], source: str = "checkpoint") -> Dict[str, Any]:
    """The navigation settings stored with a checkpoint's crowd model (``meta["navigation"]``:
    ``InferenceConfig`` fields and values, e.g. ``{"max_collision_prob": 0.3}``; ``{}`` if none),
    each value as ``SIGPConfig`` holds it (a numpy number as a float). Each field must be one of
    ``NAVIGATION_FIELDS`` with a value ``SIGPConfig`` accepts; else a ``ValueError`` naming
    ``source`` and the field."""
    nav = (data.get("meta") or {}).get(NAVIGATION_KEY, {})
    if not isinstance(nav, dict):
        raise ValueError(f"{source}: meta[{NAVIGATION_KEY!r}] must be a mapping of config fields")
    out = {}
    for key, value in nav.items():
        if key not in NAVIGATION_FIELDS:
            raise ValueError(f"{source}: meta[{NAVIGATION_KEY!r}] sets {key!r}, which is not an inference "
                             f"setting (allowed: {', '.join(NAVIGATION_FIELDS)})")
        try:
            out[key] = getattr(SIGPConfig.from_dict({key: value}), key)
        except (ValueError, TypeError) as err:
            raise ValueError(f"{source}: meta[{NAVIGATION_KEY!r}][{key!r}] = {value!r}: {err}") from None
    return out


def with_navigation_settings(data: Dict[str, Any], note: Optional[str] = None, source: str = "checkpoint",
                             **settings: Any) -> Dict[str, Any]:
    """A copy of the checkpoint ``dict`` whose ``meta["navigation"]`` holds ``settings``
    (``InferenceConfig`` fields; they replace any stored ones, all of them) as the values
    ``SIGPConfig`` holds (``navigation_settings``: a numpy number becomes a float, so the file
    stays ``weights_only`` loadable), and ``meta["navigation_note"]`` = ``note`` (how they were
    chosen; ``None`` removes a stored note, which described the old settings). Errors name
    ``source``."""
    plain = navigation_settings({"meta": {NAVIGATION_KEY: dict(settings)}}, source)
    meta = {k: v for k, v in (data.get("meta") or {}).items() if k != "navigation_note"}
    meta[NAVIGATION_KEY] = plain
    if note is not None:
        meta["navigation_note"] = str(note)
    return {**data, "meta": meta}


def planner_from_dict(data: Dict[str, Any], planner_cls: Type[nn.Module], **config_changes: Any) -> Any:
    """Rebuild a ``planner_cls`` from a checkpoint ``dict``; ``config_changes`` replace config fields.
    A parameter the changed config no longer fits is an error naming it (never dropped)."""
    data = upgrade_checkpoint(data)
    cfg = stored_config(data["config"], **config_changes)
    planner = planner_cls(cfg, proposer=build_proposer(data["proposer"], cfg))
    state = data["state_dict"]
    own = planner.state_dict()
    params = dict(planner.named_parameters())
    missing = sorted(k for k in own if k not in state and k in params)
    unexpected = sorted(k for k in state if k not in own)
    misfit = sorted(f"{k} {tuple(state[k].shape)} -> {tuple(own[k].shape)}" for k in state
                    if k in own and own[k].shape != state[k].shape)
    if missing or unexpected or misfit:
        why = "; ".join(x for x in (f"missing {missing}" if missing else "",
                                    f"unexpected {unexpected}" if unexpected else "",
                                    f"shape changed: {', '.join(misfit)}" if misfit else "") if x)
        hint = f" after the config changes {sorted(config_changes)}" if config_changes else ""
        raise ValueError(f"checkpoint does not fit the planner{hint}: {why}")
    planner.load_state_dict({**own, **state})  # strict; a buffer the file lacks keeps its config value
    planner.to(cfg.torch_dtype)
    planner.eval()
    return planner


def load_planner(path: Optional[PathLike], planner_cls: Type[nn.Module], **config_changes: Any) -> Any:
    """Load a ``planner_cls`` from a checkpoint written by ``save_planner``.

    ``path=None`` loads the shipped default (``default_checkpoint_path()``).
    ``config_changes`` (``SIGPConfig`` fields) are applied to the stored
    config before the weights are loaded, e.g. ``load_planner(p, max_speed=1.0)``.
    """
    return planner_from_dict(read_checkpoint(path, planner_cls), planner_cls, **config_changes)


def load_crowd_model(path: Optional[PathLike], planner_cls: Type[nn.Module], config: Optional[SIGPConfig] = None,
                     navigation: bool = True, **config_changes: Any) -> Any:
    """A planner with a checkpoint's learned crowd model and a robot side of your own.

    The crowd model is the checkpoint's ``crowd`` sub-module (``CrowdModel``:
    pedestrian kernel, flexibility scales and their log-prior, intention
    proposer) and the crowd part of its config (``CrowdModelConfig``,
    ``CROWD_FIELDS``). Everything else (robot kernel, robot bases, radii, margin, speed
    limit, interaction weight, selection, dtype) comes from ``config``
    (default ``SIGPConfig()``), then ``config_changes``, which may also
    override crowd fields that do not change a parameter's shape
    (e.g. ``ped_goal_noise``). Overriding ``ped_flex_scales`` keeps those
    scales (with a uniform prior over them) instead of the learned ones, and
    ``ped_speed_offset`` that offset (``VALUE_FIELDS``); overriding
    ``ped_intents`` replaces the learned proposer by the heuristic one of
    those intentions.

    ``navigation=True`` (the default) also applies the inference settings tuned
    with this crowd model (``navigation_settings``, e.g. the contact limit that
    matches its calibration) over ``config``; a field named in
    ``config_changes`` keeps the caller's value. ``navigation=False``: ``config``'s.

    ``path=None``: the shipped default checkpoint.
    """
    data = read_checkpoint(path, planner_cls)
    stored = stored_config(data["config"])
    base = config if config is not None else SIGPConfig()
    tuned = navigation_settings(data, str(path or "the default checkpoint")) if navigation else {}
    cfg = dataclasses.replace(base.with_part(stored.part("crowd")), **{**tuned, **config_changes})
    # given intentions ask for the heuristic proposer of them (as ``SIGPPlanner.replace``): a
    # learned proposer would ignore them
    heuristic = "ped_intents" in config_changes
    planner = planner_cls(cfg, proposer=None if heuristic else build_proposer(data["proposer"], cfg))
    prefix = CROWD_MODULE + "."
    state = {k[len(prefix):]: v for k, v in data["state_dict"].items() if k.startswith(prefix)}
    own = planner.crowd.state_dict()
    if heuristic:
        state = {k: v for k, v in state.items() if not k.startswith("proposer.")}
        state.update({k: v for k, v in own.items() if k.startswith("proposer.")})
    # given scales (with a uniform prior over them) or offset: the fresh model's values
    state.update({k: own[k] for f in config_changes for k in VALUE_FIELDS.get(f, ()) if k in own})
    bad = sorted(prefix + k for k, v in state.items() if k not in own or own[k].shape != v.shape)
    if bad:
        raise ValueError(f"load_crowd_model: the crowd model of {path or 'the default checkpoint'} does not fit "
                         f"this config ({', '.join(bad)}); do not change the crowd fields' shapes")
    missing = sorted(prefix + k for k in own if k not in state)
    if missing:
        raise ValueError(f"load_crowd_model: checkpoint lacks crowd parameters {missing}")
    planner.crowd.load_state_dict(state)  # strict: exactly the crowd model, nothing else of the planner
    planner.to(cfg.torch_dtype)
    planner.eval()
    return planner
